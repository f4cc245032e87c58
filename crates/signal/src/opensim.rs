//! OpenSim's own signal processing, reproduced exactly: `Signal::Pad`, `Signal::LowpassIIR`
//! (3rd-order Butterworth run forward and backward), `Storage::pad`/`lowpassIIR`/`resample`,
//! and the coordinate pipeline of `InverseDynamicsTool::run` (OpenSim 4.x):
//!
//! 1. if a cut-off is given: `pad(size/2)` by odd reflection (time column too), then
//!    `lowpassIIR(f_c)`, which first resamples at the smallest time step with quintic
//!    GCV splines when the steps are not uniform to machine precision (text files never are);
//! 2. degrees → radians for rotational coordinates (the caller's `scale`);
//! 3. `GCVSplineSet(5, storage)`: an interpolating natural quintic spline per column
//!    ([`GcvCriterion::ErrorVariance`]`(0)`), whose 1st and 2nd derivatives are the speeds and
//!    accelerations;
//! 4. the tool then evaluates at the (padded, resampled) storage's times inside its time range.
//!
//! One deliberate difference: OpenSim silently lowers a cut-off at or above Nyquist to 0.49 fs;
//! here that is an error.

use crate::error::{check_count, check_finite, check_increasing, check_len, Result, SignalError};
use crate::gcv::{GcvCriterion, GcvSpline};
use std::f64::consts::PI;

/// Odd reflection by `pad` samples at both ends, preserving value and slope at the ends
/// (`Signal::Pad`: `2·x₀ − x_k` before, `2·x_{n−1} − x_{n−1−k}` after). Needs `pad < x.len()`.
pub fn pad(x: &[f64], pad: usize) -> Result<Vec<f64>> {
    crate::filtfilt::odd_extension(x, pad)
}

/// OpenSim's `Signal::LowpassIIR`: 3rd-order Butterworth (bilinear with pre-warping
/// `ω_a = tan(π f_c T)`), applied forward then backward, the first three outputs of each pass
/// set to the inputs (OpenSim's start-up; padding beforehand keeps that away from the data).
/// `dt` is the sampling interval in seconds; needs at least 4 samples.
pub fn lowpass_iir(dt: f64, cutoff_hz: f64, x: &[f64]) -> Result<Vec<f64>> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(SignalError::InvalidParameter {
            name: "sampling interval (s)",
            value: dt,
            reason: "must be positive",
        });
    }
    if !(cutoff_hz.is_finite() && cutoff_hz > 0.0) {
        return Err(SignalError::InvalidParameter {
            name: "cut-off (Hz)",
            value: cutoff_hz,
            reason: "must be positive",
        });
    }
    if cutoff_hz >= 0.5 / dt {
        return Err(SignalError::CutoffAboveNyquist {
            cutoff_hz,
            nyquist_hz: 0.5 / dt,
        });
    }
    check_count("OpenSim's lowpassIIR", 4, x.len())?;
    check_finite(x)?;
    let wa = (2.0 * PI * cutoff_hz * dt / 2.0).tan();
    let (wa2, wa3) = (wa * wa, wa * wa * wa);
    let denom = (wa + 1.0) * (wa * wa + wa + 1.0);
    let num = [
        wa3 / denom,
        3.0 * wa3 / denom,
        3.0 * wa3 / denom,
        wa3 / denom,
    ];
    let den = [
        1.0,
        (3.0 * wa3 + 2.0 * wa2 - 2.0 * wa - 3.0) / denom,
        (3.0 * wa3 - 2.0 * wa2 - 2.0 * wa + 3.0) / denom,
        (wa - 1.0) * (wa2 - wa + 1.0) / denom,
    ];
    let pass = |s: &[f64]| {
        let mut f = s.to_vec();
        for i in 3..s.len() {
            f[i] = num[0] * s[i] + num[1] * s[i - 1] + num[2] * s[i - 2] + num[3] * s[i - 3]
                - den[1] * f[i - 1]
                - den[2] * f[i - 2]
                - den[3] * f[i - 3];
        }
        f
    };
    let mut r = pass(x);
    r.reverse();
    let mut f = pass(&r);
    f.reverse();
    Ok(f)
}

/// Smallest step between consecutive times (`Storage::getMinTimeStep`).
pub fn min_time_step(t: &[f64]) -> f64 {
    t.windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min)
}

/// OpenSim's `Storage::resample(dt, 5)`: a quintic GCV spline (error variance 0) per column,
/// sampled from the first time by repeated addition of `dt` while `≤` the last time
/// (`GCVSplineSet::constructStorage`). Returns the new times and columns.
pub fn resample_like_opensim(
    t: &[f64],
    columns: &[Vec<f64>],
    dt: f64,
) -> Result<(Vec<f64>, Vec<Vec<f64>>)> {
    check_increasing(t)?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(SignalError::InvalidParameter {
            name: "resampling step (s)",
            value: dt,
            reason: "must be positive",
        });
    }
    let (t0, t1) = (t[0], t[t.len() - 1]);
    let mut times = Vec::new();
    let mut x = t0;
    while x <= t1 {
        times.push(x);
        x += dt;
    }
    let mut out = Vec::with_capacity(columns.len());
    for c in columns {
        let s = GcvSpline::fit(5, t, c, GcvCriterion::ErrorVariance(0.0))?;
        out.push(times.iter().map(|&x| s.value(x)).collect());
    }
    Ok((times, out))
}

/// `Storage::pad(size/2)` followed by `Storage::lowpassIIR(f_c)` on a table given as a time
/// column and data columns: odd-reflection padding of times and data, resampling at the
/// smallest time step (quintic GCV interpolation) unless the steps are uniform to machine
/// precision, then [`lowpass_iir`] per column. Returns the processed times and columns.
pub fn pad_and_lowpass(
    times: &[f64],
    columns: &[Vec<f64>],
    cutoff_hz: f64,
) -> Result<(Vec<f64>, Vec<Vec<f64>>)> {
    check_increasing(times)?;
    for (j, c) in columns.iter().enumerate() {
        check_len("data column", times.len(), c.len()).map_err(|e| e.in_column(j))?;
        check_finite(c).map_err(|e| e.in_column(j))?;
    }
    let mut t = times.to_vec();
    let mut cols: Vec<Vec<f64>> = columns.to_vec();
    let n_pad = t.len() / 2;
    if n_pad > 0 {
        t = pad(&t, n_pad)?;
        for c in &mut cols {
            *c = pad(c, n_pad)?;
        }
    }
    let dt = min_time_step(&t);
    if dt < f64::EPSILON {
        return Err(SignalError::NotIncreasing {
            index: 0,
            previous: t[0],
            value: t[0],
        });
    }
    // `Storage::lowpassIIR` resamples unless the steps are uniform to machine precision.
    let avg = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    if avg - dt > f64::EPSILON {
        let (rt, rc) = resample_like_opensim(&t, &cols, dt)?;
        t = rt;
        cols = rc;
    }
    check_count("OpenSim's lowpassIIR", 4, t.len())?;
    for (j, c) in cols.iter_mut().enumerate() {
        *c = lowpass_iir(dt, cutoff_hz, c).map_err(|e| e.in_column(j))?;
    }
    Ok((t, cols))
}

/// Coordinates as OpenSim's inverse-dynamics tool sees them: one interpolating quintic GCV
/// spline per column over the processed time grid.
#[derive(Debug, Clone)]
pub struct IdToolKinematics {
    /// Times of the processed storage (padded and possibly resampled): the tool reports
    /// results at those of them inside its time range.
    pub times: Vec<f64>,
    /// One spline per input column, in SI units after `scale`.
    pub splines: Vec<GcvSpline>,
}

impl IdToolKinematics {
    /// Coordinate value `q` of column `column` at `t`.
    pub fn q(&self, column: usize, t: f64) -> f64 {
        self.splines[column].value(t)
    }
    /// Speed `u = dq/dt`.
    pub fn u(&self, column: usize, t: f64) -> f64 {
        self.splines[column].derivative(1, t)
    }
    /// Acceleration `u̇ = d²q/dt²`.
    pub fn udot(&self, column: usize, t: f64) -> f64 {
        self.splines[column].derivative(2, t)
    }
    /// Times of the processed storage within `[t0, t1]` the way the tool picks them
    /// (`findIndex`: from the last row at or before `t0` to the last row at or before `t1`).
    pub fn output_times(&self, t0: f64, t1: f64) -> Vec<f64> {
        let find = |t: f64| {
            self.times
                .iter()
                .position(|&x| t < x)
                .unwrap_or(self.times.len())
                .saturating_sub(1)
        };
        let first = self.times[0];
        let last = self.times[self.times.len() - 1];
        let (start, end) = (find(t0.max(first)), find(t1.min(last)));
        self.times[start..=end].to_vec()
    }
}

/// The coordinate processing of OpenSim's `InverseDynamicsTool` (module doc, steps 1–3).
///
/// `columns[j]` are samples at `times` in file units; `scale[j]` converts them to SI
/// (`π/180` for a rotational coordinate of an `inDegrees=yes` file, else 1), applied after
/// filtering as OpenSim does. `lowpass_hz = None` is OpenSim's `-1` (no padding, no filter).
/// Columns are processed independently: a caller may split them across threads.
pub fn id_tool_kinematics(
    times: &[f64],
    columns: &[Vec<f64>],
    scale: &[f64],
    lowpass_hz: Option<f64>,
) -> Result<IdToolKinematics> {
    check_len("column scale factors", columns.len(), scale.len())?;
    check_increasing(times)?;
    for (j, c) in columns.iter().enumerate() {
        check_len("coordinate column", times.len(), c.len()).map_err(|e| e.in_column(j))?;
        check_finite(c).map_err(|e| e.in_column(j))?;
    }
    let (t, cols) = match lowpass_hz {
        Some(fc) => pad_and_lowpass(times, columns, fc)?,
        None => (times.to_vec(), columns.to_vec()),
    };
    let splines = cols
        .iter()
        .zip(scale)
        .enumerate()
        .map(|(j, (c, s))| {
            let y: Vec<f64> = c.iter().map(|v| v * s).collect();
            GcvSpline::fit(5, &t, &y, GcvCriterion::ErrorVariance(0.0)).map_err(|e| e.in_column(j))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(IdToolKinematics { times: t, splines })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// OpenSim's IIR is a 3rd-order Butterworth run twice: a sine at the cut-off comes out at
    /// |H|² = 0.5 of its amplitude in the middle of a long record (tolerance 1e-4: OpenSim's
    /// start-up transient, not padded here, has decayed by then).
    #[test]
    fn lowpass_iir_halves_a_sine_at_cutoff() {
        let dt = 1.0 / 60.0;
        let x: Vec<f64> = (0..3000)
            .map(|i| (2.0 * PI * 6.0 * i as f64 * dt).sin())
            .collect();
        let y = lowpass_iir(dt, 6.0, &x).unwrap();
        for i in 1000..2000 {
            assert!((y[i] - 0.5 * x[i]).abs() < 1e-4, "{i}");
        }
    }

    /// OpenSim's coefficients are those of a 3rd-order Butterworth (bilinear, pre-warped): at
    /// several frequencies the steady-state gain of the forward–backward pass equals |H₃(f)|²
    /// of this crate's design (tolerance 1e-4, the decayed start-up transient).
    #[test]
    fn lowpass_iir_is_a_third_order_butterworth() {
        let fs = 60.0;
        let design = crate::Butterworth::lowpass(3, 6.0, fs);
        for f in [1.5, 3.0, 9.0, 12.0] {
            let x: Vec<f64> = (0..4000)
                .map(|i| (2.0 * PI * f * i as f64 / fs).cos())
                .collect();
            let y = lowpass_iir(1.0 / fs, 6.0, &x).unwrap();
            let g = design.forward_backward_magnitude(f).unwrap();
            for i in 1500..2500 {
                assert!((y[i] - g * x[i]).abs() < 1e-4, "f {f} i {i}");
            }
        }
    }

    #[test]
    fn pad_reflects_and_negates() {
        let p = pad(&[1.0, 2.0, 4.0, 7.0], 2).unwrap();
        assert_eq!(p, vec![-2.0, 0.0, 1.0, 2.0, 4.0, 7.0, 10.0, 12.0]);
        assert!(pad(&[1.0, 2.0], 2).is_err());
    }

    /// Resampling a quadratic sampled unevenly: the grid is t0 + k·dt up to the last time and
    /// the quintic interpolant reproduces the quadratic (1e-10).
    #[test]
    fn resampling_grid_and_values() {
        let t = [0.0, 0.1, 0.25, 0.3, 0.42, 0.5, 0.61, 0.7];
        let q = |x: f64| 1.0 + x - 2.0 * x * x;
        let y: Vec<f64> = t.iter().map(|&x| q(x)).collect();
        let (rt, rc) = resample_like_opensim(&t, &[y], 0.1).unwrap();
        assert_eq!(rt.len(), 8);
        for (k, x) in rt.iter().enumerate() {
            assert!((x - 0.1 * k as f64).abs() < 1e-12);
            assert!((rc[0][k] - q(*x)).abs() < 1e-10);
        }
    }

    #[test]
    fn bad_column_is_named_by_index() {
        let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.01).collect();
        let good = vec![0.0; 20];
        let mut bad = vec![0.0; 20];
        bad[7] = f64::NAN;
        let err = id_tool_kinematics(&t, &[good, bad], &[1.0, 1.0], Some(6.0)).unwrap_err();
        match err {
            SignalError::InColumn { column: 1, source } => {
                assert!(matches!(*source, SignalError::NotFinite { index: 7, .. }))
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn bad_cutoff_is_an_error() {
        assert!(matches!(
            lowpass_iir(0.01, 60.0, &[0.0; 10]),
            Err(SignalError::CutoffAboveNyquist { .. })
        ));
        assert!(matches!(
            lowpass_iir(0.01, 6.0, &[0.0; 3]),
            Err(SignalError::TooFewSamples { .. })
        ));
    }
}
