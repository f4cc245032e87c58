//! Digital Butterworth design exactly as MATLAB's / scipy's `butter(N, Wn)`: analog prototype
//! poles on the unit circle, frequency pre-warping `Ω = 2 fs tan(π f_c / fs)`, low-pass→low-pass
//! (or →high-pass) transform, bilinear transform, then second-order sections paired and ordered
//! like scipy's `zpk2sos` (most damped section first, overall gain in the first section).

use crate::error::{Result, SignalError};
use std::f64::consts::PI;

/// Pass band of the filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Band {
    Lowpass,
    Highpass,
}

/// One second-order section `(b0 + b1 z⁻¹ + b2 z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²)`, stored as scipy
/// stores a row of `sos`: `[b0, b1, b2, a0, a1, a2]` with `a0 = 1`.
pub type Sos = [f64; 6];

/// A digital Butterworth filter of any order.
///
/// **What "4th-order 20 Hz applied forward and backward" means.** The papers (and the README of
/// the sprint data) say the kinematics and GRF were filtered with "a fourth-order low-pass
/// Butterworth filter with a 20 Hz cut-off" applied forward and backward. The authors' MATLAB
/// (`processIKoutput` in `nicos1993/SprintingSimulations`) calls `butter(2, 20/(fs/2))` and
/// `filtfilt`: a 2nd-order design run twice, i.e. a 4th-order zero-lag filter whose magnitude
/// is `|H|² = 1/(1 + (Ω/Ω_c)⁸)`, so 20 Hz is its −6 dB point (`|H|² = 0.5`), not −3 dB.
/// [`Butterworth::papers_kinematics_filter`] builds exactly that. A single-pass design of order
/// `N` used forward–backward has order `2N` and the cut-off at −6 dB; if the −3 dB point of the
/// *combined* response is wanted at `cutoff_hz`, set [`Butterworth::forward_backward_correction`]
/// (off by default): the design cut-off is then moved so that `|H_fb(f_c)| = 1/√2`, i.e.
/// `tan(π f_d / fs) = tan(π f_c / fs) / (√2 − 1)^{1/(2N)}` (Winter's correction, with the
/// pre-warping kept exact).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Butterworth {
    /// Order `N` of one pass (number of poles), ≥ 1.
    pub order: usize,
    /// Cut-off `f_c` in Hz: the −3 dB point of one pass (see the type's doc for the correction).
    pub cutoff_hz: f64,
    /// Sampling rate `fs` in Hz.
    pub sample_rate_hz: f64,
    /// Low- or high-pass.
    pub band: Band,
    /// Move the design cut-off so the forward–backward response is −3 dB at `cutoff_hz`.
    pub forward_backward_correction: bool,
}

impl Butterworth {
    /// A low-pass design, without the forward–backward correction.
    pub fn lowpass(order: usize, cutoff_hz: f64, sample_rate_hz: f64) -> Self {
        Self {
            order,
            cutoff_hz,
            sample_rate_hz,
            band: Band::Lowpass,
            forward_backward_correction: false,
        }
    }

    /// A high-pass design, without the forward–backward correction.
    pub fn highpass(order: usize, cutoff_hz: f64, sample_rate_hz: f64) -> Self {
        Self {
            band: Band::Highpass,
            ..Self::lowpass(order, cutoff_hz, sample_rate_hz)
        }
    }

    /// The filter of the 2022 paper's kinematics and GRF (see the type's doc): `butter(2, 20 Hz)`
    /// at the given sampling rate, to be used with [`crate::filtfilt_sos`] (4th order overall).
    pub fn papers_kinematics_filter(sample_rate_hz: f64) -> Self {
        Self::lowpass(2, 20.0, sample_rate_hz)
    }

    /// Check order, rates and cut-off (`0 < f_c < fs/2`).
    pub fn validate(&self) -> Result<()> {
        if self.order == 0 {
            return Err(SignalError::InvalidParameter {
                name: "filter order",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(SignalError::InvalidParameter {
                name: "sample rate (Hz)",
                value: self.sample_rate_hz,
                reason: "must be positive",
            });
        }
        if !(self.cutoff_hz.is_finite() && self.cutoff_hz > 0.0) {
            return Err(SignalError::InvalidParameter {
                name: "cut-off (Hz)",
                value: self.cutoff_hz,
                reason: "must be positive",
            });
        }
        let nyquist_hz = 0.5 * self.sample_rate_hz;
        if self.cutoff_hz >= nyquist_hz {
            return Err(SignalError::CutoffAboveNyquist {
                cutoff_hz: self.cutoff_hz,
                nyquist_hz,
            });
        }
        Ok(())
    }

    /// The cut-off actually put into the design, in Hz (differs from `cutoff_hz` only with the
    /// forward–backward correction).
    pub fn design_cutoff_hz(&self) -> Result<f64> {
        self.validate()?;
        if !self.forward_backward_correction {
            return Ok(self.cutoff_hz);
        }
        let fs = self.sample_rate_hz;
        let c = (2f64.sqrt() - 1.0).powf(1.0 / (2.0 * self.order as f64));
        let warped = (PI * self.cutoff_hz / fs).tan();
        let design = match self.band {
            Band::Lowpass => warped / c,
            Band::Highpass => warped * c,
        };
        let f = design.atan() * fs / PI;
        if f >= 0.5 * fs {
            return Err(SignalError::CutoffAboveNyquist {
                cutoff_hz: f,
                nyquist_hz: 0.5 * fs,
            });
        }
        Ok(f)
    }

    /// Digital zeros, poles and gain (scipy `butter(..., output='zpk')`).
    fn zpk(&self) -> Result<(Vec<Complex>, Vec<Complex>, f64)> {
        let n = self.order;
        let wn = self.design_cutoff_hz()? / (0.5 * self.sample_rate_hz);
        // Pre-warp with scipy's convention fs = 2: Ω = 2·fs·tan(π Wn / fs).
        let fs = 2.0;
        let warped = 2.0 * fs * (PI * wn / fs).tan();
        // Analog prototype (scipy `buttap`): p = −exp(iπ m / 2N), m = −N+1, −N+3, …, N−1.
        let proto: Vec<Complex> = (0..n)
            .map(|i| {
                let m = -(n as f64) + 1.0 + 2.0 * i as f64;
                let theta = PI * m / (2.0 * n as f64);
                Complex::new(-theta.cos(), -theta.sin())
            })
            .collect();
        let (z_analog, p_analog, k_analog) = match self.band {
            Band::Lowpass => (
                Vec::new(),
                proto.iter().map(|p| p.scale(warped)).collect::<Vec<_>>(),
                warped.powi(n as i32),
            ),
            Band::Highpass => {
                let p: Vec<Complex> = proto
                    .iter()
                    .map(|p| Complex::real(warped).div(*p))
                    .collect();
                // k · real(prod(−z) / prod(−p)) with no finite analog zeros in the prototype.
                let mut prod = Complex::real(1.0);
                for q in &proto {
                    prod = prod.mul(q.neg());
                }
                (
                    vec![Complex::real(0.0); n],
                    p,
                    Complex::real(1.0).div(prod).re,
                )
            }
        };
        // Bilinear transform (scipy `bilinear_zpk`), fs2 = 2·fs.
        let fs2 = Complex::real(2.0 * fs);
        let z: Vec<Complex> = z_analog
            .iter()
            .map(|z| fs2.add(*z).div(fs2.sub(*z)))
            .chain(std::iter::repeat_n(Complex::real(-1.0), n - z_analog.len()))
            .collect();
        let p: Vec<Complex> = p_analog
            .iter()
            .map(|p| fs2.add(*p).div(fs2.sub(*p)))
            .collect();
        let mut num = Complex::real(1.0);
        for za in &z_analog {
            num = num.mul(fs2.sub(*za));
        }
        let mut den = Complex::real(1.0);
        for pa in &p_analog {
            den = den.mul(fs2.sub(*pa));
        }
        let k = k_analog * num.div(den).re;
        Ok((z, p, k))
    }

    /// Transfer-function coefficients `(b, a)` with `a[0] = 1` (scipy `butter(N, Wn)`).
    /// Prefer [`Butterworth::sos`] for filtering at high order: `(b, a)` loses precision.
    pub fn ba(&self) -> Result<(Vec<f64>, Vec<f64>)> {
        let (z, p, k) = self.zpk()?;
        let b = poly(&z).into_iter().map(|c| c * k).collect();
        Ok((b, poly(&p)))
    }

    /// Second-order sections, paired, ordered and scaled as scipy's
    /// `butter(..., output='sos')` (`zpk2sos`, pairing "nearest").
    pub fn sos(&self) -> Result<Vec<Sos>> {
        let (z, p, k) = self.zpk()?;
        Ok(zpk2sos(z, p, k))
    }

    /// Single-pass magnitude `|H(e^{iω})|` at frequency `f_hz` (from the sections).
    pub fn magnitude(&self, f_hz: f64) -> Result<f64> {
        Ok(sos_magnitude(&self.sos()?, f_hz / self.sample_rate_hz))
    }

    /// Magnitude of the zero-lag forward–backward filter at `f_hz`: `|H|²`, phase zero.
    pub fn forward_backward_magnitude(&self, f_hz: f64) -> Result<f64> {
        Ok(self.magnitude(f_hz)?.powi(2))
    }
}

fn is_real(c: Complex) -> bool {
    c.im.abs() <= 100.0 * f64::EPSILON * c.abs()
}

/// Index of the element of `from` nearest `to` among those that are real.
fn nearest_real(from: &[Complex], to: Complex) -> usize {
    let mut best: Option<(usize, f64)> = None;
    for (i, c) in from.iter().enumerate() {
        if is_real(*c) {
            let d = c.sub(to).abs();
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((i, d));
            }
        }
    }
    best.map_or(0, |(i, _)| i)
}

/// scipy's `zpk2sos` with pairing "nearest" for filters whose zeros are all real (every
/// Butterworth): repeatedly take the pole nearest the unit circle, pair it with the nearest
/// zero (and a second real pole/zero as needed), then reverse so the section nearest the unit
/// circle comes last, and put the gain in the first section.
fn zpk2sos(mut z: Vec<Complex>, p: Vec<Complex>, k: f64) -> Vec<Sos> {
    let n_sections = p.len().div_ceil(2);
    let mut complex: Vec<Complex> = p
        .iter()
        .copied()
        .filter(|c| !is_real(*c) && c.im > 0.0)
        .collect();
    complex.sort_by(|a, b| a.re.total_cmp(&b.re));
    let mut reals: Vec<Complex> = p
        .iter()
        .copied()
        .filter(|c| is_real(*c))
        .map(|c| Complex::real(c.re))
        .collect();
    if p.len() % 2 == 1 {
        reals.push(Complex::real(0.0));
        z.push(Complex::real(0.0));
    }
    reals.sort_by(|a, b| a.re.total_cmp(&b.re));
    let mut p: Vec<Complex> = complex.into_iter().chain(reals).collect();
    let mut sections: Vec<([Complex; 2], [Complex; 2])> = Vec::with_capacity(n_sections);
    let worst = |p: &[Complex]| {
        let mut best = 0;
        for (i, c) in p.iter().enumerate() {
            if (1.0 - c.abs()).abs() < (1.0 - p[best].abs()).abs() {
                best = i;
            }
        }
        best
    };
    for _ in 0..n_sections {
        let p1 = p.remove(worst(&p));
        let (p2, z1, z2);
        if is_real(p1) && !p.iter().any(|c| is_real(*c)) {
            z1 = z.remove(nearest_real(&z, p1));
            p2 = Complex::real(0.0);
            z2 = Complex::real(0.0);
        } else {
            let mut zi = 0;
            for (i, c) in z.iter().enumerate() {
                if c.sub(p1).abs() < z[zi].sub(p1).abs() {
                    zi = i;
                }
            }
            z1 = z.remove(zi);
            if !is_real(p1) {
                p2 = Complex::new(p1.re, -p1.im);
                z2 = z.remove(nearest_real(&z, p1));
            } else {
                let mut pi = None;
                for (i, c) in p.iter().enumerate() {
                    if is_real(*c)
                        && pi
                            .is_none_or(|j: usize| (c.abs() - 1.0).abs() < (p[j].abs() - 1.0).abs())
                    {
                        pi = Some(i);
                    }
                }
                let pi = pi.unwrap_or(0);
                p2 = p[pi];
                z2 = z.remove(nearest_real(&z, p2));
                p.remove(pi);
            }
        }
        sections.push(([p1, p2], [z1, z2]));
    }
    sections.reverse();
    sections
        .iter()
        .enumerate()
        .map(|(i, (ps, zs))| {
            let g = if i == 0 { k } else { 1.0 };
            let b = poly(zs);
            let a = poly(ps);
            [g * b[0], g * b[1], g * b[2], a[0], a[1], a[2]]
        })
        .collect()
}

/// `|H(e^{2πi·f_norm})|` of a cascade of sections, `f_norm` in cycles per sample.
pub fn sos_magnitude(sos: &[Sos], f_norm: f64) -> f64 {
    let w = 2.0 * PI * f_norm;
    let z1 = Complex::new(w.cos(), -w.sin());
    let z2 = z1.mul(z1);
    sos.iter()
        .map(|s| {
            let num = Complex::real(s[0]).add(z1.scale(s[1])).add(z2.scale(s[2]));
            let den = Complex::real(s[3]).add(z1.scale(s[4])).add(z2.scale(s[5]));
            num.abs() / den.abs()
        })
        .product()
}

/// Real coefficients of `∏ (x − r_i)`, highest power first (numpy `poly`).
fn poly(roots: &[Complex]) -> Vec<f64> {
    let mut c = vec![Complex::real(1.0)];
    for r in roots {
        let mut next = vec![Complex::real(0.0); c.len() + 1];
        for (i, ci) in c.iter().enumerate() {
            next[i] = next[i].add(*ci);
            next[i + 1] = next[i + 1].sub(ci.mul(*r));
        }
        c = next;
    }
    c.into_iter().map(|v| v.re).collect()
}

/// The few complex operations the design needs.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Complex {
    re: f64,
    im: f64,
}

impl Complex {
    fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }
    fn real(re: f64) -> Self {
        Self { re, im: 0.0 }
    }
    fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.im + o.im)
    }
    fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.im - o.im)
    }
    fn neg(self) -> Self {
        Self::new(-self.re, -self.im)
    }
    fn mul(self, o: Self) -> Self {
        Self::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
    fn scale(self, s: f64) -> Self {
        Self::new(self.re * s, self.im * s)
    }
    fn div(self, o: Self) -> Self {
        let d = o.re * o.re + o.im * o.im;
        Self::new(
            (self.re * o.re + self.im * o.im) / d,
            (self.im * o.re - self.re * o.im) / d,
        )
    }
    fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Butterworth filter is −3 dB at its cut-off: |H(f_c)|² = 1/2 exactly (bilinear design
    /// with pre-warping maps f_c onto Ω_c), for any order, low- and high-pass. Tolerance 1e-12:
    /// the design is a few dozen floating-point operations.
    #[test]
    fn half_power_at_cutoff_any_order() {
        for order in 1..=10 {
            for band in [Band::Lowpass, Band::Highpass] {
                let f = Butterworth {
                    band,
                    ..Butterworth::lowpass(order, 20.0, 250.0)
                };
                let m = f.magnitude(20.0).unwrap();
                assert!((m * m - 0.5).abs() < 1e-12, "order {order} {band:?}: {m}");
                let dc = f.magnitude(0.0).unwrap();
                let nyq = f.magnitude(125.0).unwrap();
                let (pass, stop) = match band {
                    Band::Lowpass => (dc, nyq),
                    Band::Highpass => (nyq, dc),
                };
                assert!((pass - 1.0).abs() < 1e-12, "pass band gain {pass}");
                assert!(stop < 1e-12, "stop band gain {stop}");
            }
        }
    }

    /// Forward–backward at the cut-off is |H|² = 0.5 (−6 dB); with the correction it is 1/√2.
    #[test]
    fn forward_backward_correction_moves_the_half_power_point() {
        let plain = Butterworth::lowpass(2, 20.0, 250.0);
        assert!((plain.forward_backward_magnitude(20.0).unwrap() - 0.5).abs() < 1e-12);
        let corrected = Butterworth {
            forward_backward_correction: true,
            ..plain
        };
        let g = corrected.forward_backward_magnitude(20.0).unwrap();
        assert!((g - 0.5f64.sqrt()).abs() < 1e-12, "{g}");
        assert!(corrected.design_cutoff_hz().unwrap() > 20.0);
    }

    /// (b, a) and the sections describe the same filter: equal response at many frequencies.
    #[test]
    fn ba_and_sos_agree() {
        for order in 1..=8 {
            let f = Butterworth::lowpass(order, 12.0, 100.0);
            let (b, a) = f.ba().unwrap();
            let sos = f.sos().unwrap();
            for i in 0..50 {
                let fn_ = 0.5 * i as f64 / 50.0;
                let w = 2.0 * PI * fn_;
                let mut num = Complex::real(0.0);
                let mut den = Complex::real(0.0);
                for (k, (bk, ak)) in b.iter().zip(&a).enumerate() {
                    let zk = Complex::new((w * k as f64).cos(), -(w * k as f64).sin());
                    num = num.add(zk.scale(*bk));
                    den = den.add(zk.scale(*ak));
                }
                let m_ba = num.abs() / den.abs();
                let m_sos = sos_magnitude(&sos, fn_);
                assert!((m_ba - m_sos).abs() < 1e-10, "order {order} f {fn_}");
            }
        }
    }

    #[test]
    fn bad_designs_are_rejected() {
        assert!(matches!(
            Butterworth::lowpass(4, 125.0, 250.0).sos(),
            Err(SignalError::CutoffAboveNyquist { .. })
        ));
        assert!(matches!(
            Butterworth::lowpass(0, 10.0, 250.0).ba(),
            Err(SignalError::InvalidParameter { .. })
        ));
        assert!(Butterworth::lowpass(2, -1.0, 250.0).validate().is_err());
    }
}
