//! Causal filtering (transposed direct form II, as `lfilter`/`sosfilt`) and zero-lag
//! forward–backward filtering with MATLAB/scipy `filtfilt` padding: odd reflection about the
//! end samples, and initial conditions from `lfilter_zi` scaled by the first sample of each pass.

use crate::butterworth::Sos;
use crate::error::{check_count, check_finite, Result, SignalError};

/// How `filtfilt` extends the signal before the two passes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Padding {
    /// MATLAB's `filtfilt`: odd reflection of `3·(nfilt − 1)` samples, `nfilt` the number of
    /// transfer-function coefficients (`3 × order` for one Butterworth design).
    Matlab,
    /// Odd reflection (`2·x₀ − x_k`) of the given number of samples (scipy's `padlen`).
    Odd(usize),
    /// No extension (initial conditions still from `lfilter_zi`).
    None,
}

impl Padding {
    fn len(self, order: usize) -> usize {
        match self {
            Padding::Matlab => 3 * order,
            Padding::Odd(n) => n,
            Padding::None => 0,
        }
    }
}

/// Odd extension by `pad` samples at each end: `2·x₀ − x[pad..1]`, `x`, `2·x_{n−1} − x[n−2..]`
/// (scipy `odd_ext`, OpenSim `Signal::Pad`). Needs `pad < x.len()`.
pub fn odd_extension(x: &[f64], pad: usize) -> Result<Vec<f64>> {
    check_count("an odd extension", pad + 1, x.len())?;
    let n = x.len();
    let mut out = Vec::with_capacity(n + 2 * pad);
    out.extend((1..=pad).rev().map(|k| 2.0 * x[0] - x[k]));
    out.extend_from_slice(x);
    out.extend((1..=pad).map(|k| 2.0 * x[n - 1] - x[n - 1 - k]));
    Ok(out)
}

/// Normalise `(b, a)` by `a[0]` and zero-pad both to a common length.
fn normalise(b: &[f64], a: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    if a.is_empty() || b.is_empty() || a[0] == 0.0 {
        return Err(SignalError::InvalidParameter {
            name: "filter coefficient a[0]",
            value: a.first().copied().unwrap_or(0.0),
            reason: "must be non-zero",
        });
    }
    check_finite(b)?;
    check_finite(a)?;
    let n = a.len().max(b.len());
    let mut bn = vec![0.0; n];
    let mut an = vec![0.0; n];
    for (i, v) in b.iter().enumerate() {
        bn[i] = v / a[0];
    }
    for (i, v) in a.iter().enumerate() {
        an[i] = v / a[0];
    }
    Ok((bn, an))
}

/// Causal IIR filter `a·y = b·x` with initial state `zi` (length `max(len a, len b) − 1`, or
/// empty for rest), transposed direct form II like scipy `lfilter`.
pub fn lfilter(b: &[f64], a: &[f64], x: &[f64], zi: &[f64]) -> Result<Vec<f64>> {
    let (b, a) = normalise(b, a)?;
    let nz = b.len() - 1;
    let mut z = vec![0.0; nz];
    if !zi.is_empty() {
        crate::error::check_len("lfilter initial state", nz, zi.len())?;
        z.copy_from_slice(zi);
    }
    Ok(x.iter()
        .map(|&xn| {
            let yn = b[0] * xn + z.first().copied().unwrap_or(0.0);
            for i in 0..nz {
                let next = if i + 1 < nz { z[i + 1] } else { 0.0 };
                z[i] = b[i + 1] * xn - a[i + 1] * yn + next;
            }
            yn
        })
        .collect())
}

/// Steady-state initial state of [`lfilter`] for a unit step (scipy `lfilter_zi`): solves
/// `(I − Aᵀ) zi = b[1..] − a[1..]·b₀` with `A` the companion matrix of `a`.
pub fn lfilter_zi(b: &[f64], a: &[f64]) -> Result<Vec<f64>> {
    let (b, a) = normalise(b, a)?;
    let n = b.len() - 1;
    // Direct recurrence of the transposed form in steady state with x = y = gain:
    // z_i = Σ_{j>i} (b_j − a_j·g), g = Σb / Σa.
    let sa: f64 = a.iter().sum();
    if sa == 0.0 {
        return Err(SignalError::Singular {
            what: "lfilter_zi",
            index: 0,
        });
    }
    let g = b.iter().sum::<f64>() / sa;
    let mut zi = vec![0.0; n];
    let mut acc = 0.0;
    for i in (0..n).rev() {
        acc += b[i + 1] - a[i + 1] * g;
        zi[i] = acc;
    }
    Ok(zi)
}

/// Cascade of sections with per-section states `zi` (`[s][0..2]`, or empty for rest).
pub fn sosfilt(sos: &[Sos], x: &[f64], zi: &[[f64; 2]]) -> Result<Vec<f64>> {
    check_sos(sos)?;
    let mut z: Vec<[f64; 2]> = if zi.is_empty() {
        vec![[0.0; 2]; sos.len()]
    } else {
        crate::error::check_len("sosfilt initial states", sos.len(), zi.len())?;
        zi.to_vec()
    };
    Ok(x.iter()
        .map(|&xn| {
            let mut v = xn;
            for (s, zs) in sos.iter().zip(z.iter_mut()) {
                let y = s[0] * v + zs[0];
                zs[0] = s[1] * v - s[4] * y + zs[1];
                zs[1] = s[2] * v - s[5] * y;
                v = y;
            }
            v
        })
        .collect())
}

fn check_sos(sos: &[Sos]) -> Result<()> {
    for s in sos {
        check_finite(s)?;
        if s[3] != 1.0 {
            return Err(SignalError::InvalidParameter {
                name: "section coefficient a0",
                value: s[3],
                reason: "sections must be normalised (a0 = 1)",
            });
        }
    }
    Ok(())
}

/// Steady-state section states for a unit step (scipy `sosfilt_zi`).
pub fn sosfilt_zi(sos: &[Sos]) -> Result<Vec<[f64; 2]>> {
    check_sos(sos)?;
    let mut scale = 1.0;
    let mut out = Vec::with_capacity(sos.len());
    for s in sos {
        let zi = lfilter_zi(&s[..3], &s[3..])?;
        out.push([zi[0] * scale, zi[1] * scale]);
        scale *= (s[0] + s[1] + s[2]) / (s[3] + s[4] + s[5]);
    }
    Ok(out)
}

/// Order of a `(b, a)` filter (number of states).
fn ba_order(b: &[f64], a: &[f64]) -> usize {
    a.len().max(b.len()).saturating_sub(1)
}

/// Zero-lag forward–backward filtering with transfer-function coefficients (MATLAB/scipy
/// `filtfilt`). The output magnitude response is `|H|²` and its phase is zero.
pub fn filtfilt(b: &[f64], a: &[f64], x: &[f64], padding: Padding) -> Result<Vec<f64>> {
    check_finite(x)?;
    let pad = padding.len(ba_order(b, a));
    check_count("filtfilt (more samples than the padding)", pad + 1, x.len())?;
    let ext = odd_extension(x, pad)?;
    let zi = lfilter_zi(b, a)?;
    let scaled = |s: f64| zi.iter().map(|z| z * s).collect::<Vec<_>>();
    let mut y = lfilter(b, a, &ext, &scaled(ext[0]))?;
    y.reverse();
    let mut y = lfilter(b, a, &y, &scaled(y[0]))?;
    y.reverse();
    Ok(y[pad..pad + x.len()].to_vec())
}

/// Zero-lag forward–backward filtering with second-order sections (scipy `sosfiltfilt`);
/// numerically robust at any order. [`Padding::Matlab`] pads `3 × order` samples.
pub fn filtfilt_sos(sos: &[Sos], x: &[f64], padding: Padding) -> Result<Vec<f64>> {
    check_finite(x)?;
    // Order of the cascade: 2 per section less the first-order factors (scipy's count).
    let b2_zero = sos.iter().filter(|s| s[2] == 0.0).count();
    let a2_zero = sos.iter().filter(|s| s[5] == 0.0).count();
    let order = 2 * sos.len() - b2_zero.min(a2_zero);
    let pad = padding.len(order);
    check_count("filtfilt (more samples than the padding)", pad + 1, x.len())?;
    let ext = odd_extension(x, pad)?;
    let zi = sosfilt_zi(sos)?;
    let scaled = |s: f64| zi.iter().map(|z| [z[0] * s, z[1] * s]).collect::<Vec<_>>();
    let mut y = sosfilt(sos, &ext, &scaled(ext[0]))?;
    y.reverse();
    let mut y = sosfilt(sos, &y, &scaled(y[0]))?;
    y.reverse();
    Ok(y[pad..pad + x.len()].to_vec())
}

/// Zero-lag Butterworth filtering of a uniformly sampled signal with MATLAB padding: the
/// one-call form for kinematics and GRF (`filter.order` is per pass; see [`crate::Butterworth`]).
pub fn zero_lag(filter: &crate::Butterworth, x: &[f64]) -> Result<Vec<f64>> {
    filtfilt_sos(&filter.sos()?, x, Padding::Matlab)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Butterworth;
    use std::f64::consts::PI;

    /// A sine at the cut-off comes out of the forward–backward filter scaled by |H(f_c)|² = 0.5
    /// with zero phase: checked on the middle of a 20 s record (end transients decay within a
    /// few cycles), tolerance 1e-6 of the amplitude.
    #[test]
    fn forward_backward_response_at_cutoff_is_squared_magnitude() {
        let fs = 250.0;
        for order in [2, 4, 6] {
            let f = Butterworth::lowpass(order, 20.0, fs);
            let n = 5000;
            let x: Vec<f64> = (0..n)
                .map(|i| (2.0 * PI * 20.0 * i as f64 / fs).sin())
                .collect();
            let y = filtfilt_sos(&f.sos().unwrap(), &x, Padding::Matlab).unwrap();
            let want = f.forward_backward_magnitude(20.0).unwrap();
            assert!((want - 0.5).abs() < 1e-12);
            for i in 2000..3000 {
                assert!((y[i] - want * x[i]).abs() < 1e-6, "order {order} i {i}");
            }
        }
    }

    /// Unit DC gain and zero phase: constants pass unchanged everywhere (odd padding and
    /// `lfilter_zi` start both passes in steady state), ramps pass unchanged away from the ends
    /// (a zero-phase filter with unit DC gain adds no lag). Tolerance 1e-9 of the signal scale.
    #[test]
    fn constants_and_ramps_pass_unchanged() {
        let f = Butterworth::lowpass(4, 6.0, 60.0);
        let (b, a) = f.ba().unwrap();
        let sos = f.sos().unwrap();
        let c = vec![3.0; 100];
        let ramp: Vec<f64> = (0..200).map(|i| 3.0 + 0.25 * i as f64).collect();
        let yc = filtfilt_sos(&sos, &c, Padding::Matlab).unwrap();
        let yc2 = filtfilt(&b, &a, &c, Padding::Matlab).unwrap();
        for i in 0..c.len() {
            assert!((yc[i] - 3.0).abs() < 1e-9 * 3.0);
            assert!((yc2[i] - 3.0).abs() < 1e-9 * 3.0);
        }
        let yr = filtfilt_sos(&sos, &ramp, Padding::Matlab).unwrap();
        for i in 80..120 {
            assert!(
                (yr[i] - ramp[i]).abs() < 1e-9 * 50.0,
                "{i}: {} vs {}",
                yr[i],
                ramp[i]
            );
        }
    }

    #[test]
    fn lfilter_zi_is_the_step_steady_state() {
        let (b, a) = Butterworth::lowpass(3, 10.0, 100.0).ba().unwrap();
        let zi = lfilter_zi(&b, &a).unwrap();
        let y = lfilter(&b, &a, &[1.0; 20], &zi).unwrap();
        for v in y {
            assert!((v - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_input_is_named() {
        let f = Butterworth::lowpass(2, 6.0, 60.0).sos().unwrap();
        let mut x = vec![1.0; 50];
        x[17] = f64::NAN;
        assert!(matches!(
            filtfilt_sos(&f, &x, Padding::Matlab),
            Err(SignalError::NotFinite { index: 17, .. })
        ));
        assert!(matches!(
            filtfilt_sos(&f, &[1.0; 6], Padding::Matlab),
            Err(SignalError::TooFewSamples { .. })
        ));
    }
}
