//! B-splines of any degree (de Boor): interpolation (not-a-knot knots, MATLAB `spline` for
//! degree 3), weighted least squares on a chosen knot sequence with an optional
//! second-difference penalty on the coefficients (P-splines, Eilers & Marx 1996), and exact
//! derivatives of any order evaluated on any time grid — the tracking targets of the 2022 paper
//! (positions and their analytic velocities and accelerations on the collocation grid).

use crate::error::{check_count, check_finite, check_increasing, check_len, Result, SignalError};

/// A spline `s(t) = Σ c_i B_{i,k}(t)` of degree `k` on a clamped knot vector.
#[derive(Debug, Clone, PartialEq)]
pub struct BSpline {
    degree: usize,
    knots: Vec<f64>,
    coefficients: Vec<f64>,
}

impl BSpline {
    /// A spline from its parts: `knots` non-decreasing with `len = coefficients.len() + degree + 1`.
    pub fn new(degree: usize, knots: Vec<f64>, coefficients: Vec<f64>) -> Result<Self> {
        check_len(
            "B-spline knots",
            coefficients.len() + degree + 1,
            knots.len(),
        )?;
        check_count("B-spline coefficients", degree + 1, coefficients.len())?;
        check_finite(&knots)?;
        check_finite(&coefficients)?;
        if let Some(i) = knots.windows(2).position(|w| w[1] < w[0]) {
            return Err(SignalError::NotIncreasing {
                index: i + 1,
                previous: knots[i],
                value: knots[i + 1],
            });
        }
        Ok(Self {
            degree,
            knots,
            coefficients,
        })
    }

    /// Interpolating spline of odd `degree` through `(x, y)` with not-a-knot end conditions:
    /// knots at the data except the `(degree−1)/2` nearest each end (for degree 3 this is
    /// MATLAB's `spline` and scipy's `CubicSpline(bc_type='not-a-knot')`).
    pub fn interpolate(x: &[f64], y: &[f64], degree: usize) -> Result<Self> {
        if degree.is_multiple_of(2) {
            return Err(SignalError::InvalidParameter {
                name: "interpolation degree",
                value: degree as f64,
                reason: "not-a-knot interpolation takes an odd degree",
            });
        }
        check_len("interpolated values", x.len(), y.len())?;
        check_count("an interpolating B-spline", degree + 1, x.len())?;
        check_increasing(x)?;
        check_finite(y)?;
        let n = x.len();
        let k = degree;
        let skip = k.div_ceil(2);
        let mut knots = vec![x[0]; k + 1];
        knots.extend_from_slice(&x[skip..n - skip]);
        knots.extend(std::iter::repeat_n(x[n - 1], k + 1));
        // Collocation matrix: row i holds B_{j}(x_i) for the k+1 B-splines alive at x_i.
        // It is totally positive at these (Schoenberg–Whitney) points, so Gaussian
        // elimination without pivoting is stable (de Boor 1977).
        let mut band = BandMatrix::new(n, k, k);
        let mut work = vec![0.0; k + 1];
        for (i, &xi) in x.iter().enumerate() {
            let span = find_span(&knots, k, n, xi);
            basis_values(&knots, k, span, xi, &mut work);
            for (r, v) in work.iter().enumerate() {
                band.set(i, span - k + r, *v);
            }
        }
        let c = band.solve_no_pivot(y)?;
        Self::new(k, knots, c)
    }

    /// Weighted least-squares fit on the given knot vector (clamped: first and last knot
    /// repeated `degree + 1` times), minimising `Σ w_i (y_i − s(x_i))² + λ Σ (Δ²c_j)²`.
    /// `smoothing = λ = 0` is plain least squares; it needs data in every knot span
    /// (Schoenberg–Whitney), otherwise the normal equations are singular.
    pub fn least_squares(
        x: &[f64],
        y: &[f64],
        weights: Option<&[f64]>,
        degree: usize,
        knots: Vec<f64>,
        smoothing: f64,
    ) -> Result<Self> {
        check_len("fitted values", x.len(), y.len())?;
        check_finite(x)?;
        check_finite(y)?;
        if !(smoothing >= 0.0 && smoothing.is_finite()) {
            return Err(SignalError::InvalidParameter {
                name: "smoothing",
                value: smoothing,
                reason: "must be finite and non-negative",
            });
        }
        let k = degree;
        let nc = knots.len().saturating_sub(k + 1);
        check_count("B-spline coefficients", k + 1, nc)?;
        let (a, b) = (knots[k], knots[nc]);
        if let Some(i) = x.iter().position(|&v| v < a || v > b) {
            return Err(SignalError::OutsideRange {
                t: x[i],
                start: a,
                end: b,
            });
        }
        if let Some(w) = weights {
            check_len("fit weights", x.len(), w.len())?;
            if let Some(i) = w.iter().position(|v| !(*v >= 0.0 && v.is_finite())) {
                return Err(SignalError::InvalidParameter {
                    name: "fit weight",
                    value: w[i],
                    reason: "weights must be finite and non-negative",
                });
            }
        }
        let half = k.max(2);
        let mut normal = SymBand::new(nc, half);
        let mut rhs = vec![0.0; nc];
        let mut work = vec![0.0; k + 1];
        for (i, (&xi, &yi)) in x.iter().zip(y).enumerate() {
            let w = weights.map_or(1.0, |w| w[i]);
            let span = find_span(&knots, k, nc, xi);
            basis_values(&knots, k, span, xi, &mut work);
            for r in 0..=k {
                let jr = span - k + r;
                rhs[jr] += w * work[r] * yi;
                for s in r..=k {
                    normal.add(jr, span - k + s, w * work[r] * work[s]);
                }
            }
        }
        if smoothing > 0.0 && nc >= 3 {
            // DᵀD for second differences (1, −2, 1).
            for j in 0..nc - 2 {
                let d = [1.0, -2.0, 1.0];
                for r in 0..3 {
                    for s in r..3 {
                        normal.add(j + r, j + s, smoothing * d[r] * d[s]);
                    }
                }
            }
        }
        let c = normal.cholesky_solve(&rhs)?;
        Self::new(k, knots, c)
    }

    /// Least squares with `pieces` equal knot spans over `[x₀, x_{n−1}]` (see
    /// [`BSpline::least_squares`]).
    pub fn fit_uniform(
        x: &[f64],
        y: &[f64],
        degree: usize,
        pieces: usize,
        smoothing: f64,
    ) -> Result<Self> {
        check_count("data for a B-spline fit", 2, x.len())?;
        let knots = uniform_knots(x[0], x[x.len() - 1], pieces, degree)?;
        Self::least_squares(x, y, None, degree, knots, smoothing)
    }

    /// Degree `k`.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// The knot vector.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// The coefficients.
    pub fn coefficients(&self) -> &[f64] {
        &self.coefficients
    }

    /// Start and end of the domain.
    pub fn domain(&self) -> (f64, f64) {
        (self.knots[self.degree], self.knots[self.coefficients.len()])
    }

    /// Value at `t` (de Boor); outside the domain the end polynomial pieces continue.
    pub fn value(&self, t: f64) -> f64 {
        let k = self.degree;
        let n = self.coefficients.len();
        let span = find_span(&self.knots, k, n, t);
        let mut d: Vec<f64> = (0..=k).map(|j| self.coefficients[span - k + j]).collect();
        for r in 1..=k {
            for j in (r..=k).rev() {
                let i = span - k + j;
                let denom = self.knots[i + k + 1 - r] - self.knots[i];
                let alpha = if denom > 0.0 {
                    (t - self.knots[i]) / denom
                } else {
                    0.0
                };
                d[j] = (1.0 - alpha) * d[j - 1] + alpha * d[j];
            }
        }
        d[k]
    }

    /// The derivative of order `order` as a spline of degree `k − order` (zero spline beyond
    /// the degree): `c'_i = k (c_{i+1} − c_i) / (t_{i+k+1} − t_{i+1})`.
    pub fn derivative_spline(&self, order: usize) -> BSpline {
        let mut s = self.clone();
        for _ in 0..order {
            if s.degree == 0 {
                let n = s.coefficients.len();
                return BSpline {
                    degree: 0,
                    knots: s.knots.clone(),
                    coefficients: vec![0.0; n],
                };
            }
            let k = s.degree;
            let n = s.coefficients.len();
            let c: Vec<f64> = (0..n - 1)
                .map(|i| {
                    let dt = s.knots[i + k + 1] - s.knots[i + 1];
                    if dt > 0.0 {
                        k as f64 * (s.coefficients[i + 1] - s.coefficients[i]) / dt
                    } else {
                        0.0
                    }
                })
                .collect();
            s = BSpline {
                degree: k - 1,
                knots: s.knots[1..s.knots.len() - 1].to_vec(),
                coefficients: c,
            };
        }
        s
    }

    /// Derivative of order `order` at `t`.
    pub fn derivative(&self, order: usize, t: f64) -> f64 {
        self.derivative_spline(order).value(t)
    }

    /// Values, first and second derivatives on a time grid (the tracking targets' q, q̇, q̈).
    pub fn evaluate_with_derivatives(&self, times: &[f64]) -> [Vec<f64>; 3] {
        let d1 = self.derivative_spline(1);
        let d2 = self.derivative_spline(2);
        [
            times.iter().map(|&t| self.value(t)).collect(),
            times.iter().map(|&t| d1.value(t)).collect(),
            times.iter().map(|&t| d2.value(t)).collect(),
        ]
    }
}

/// Clamped knots with `pieces` equal spans on `[a, b]`.
pub fn uniform_knots(a: f64, b: f64, pieces: usize, degree: usize) -> Result<Vec<f64>> {
    if pieces == 0 || b.partial_cmp(&a) != Some(std::cmp::Ordering::Greater) {
        return Err(SignalError::InvalidParameter {
            name: "knot pieces",
            value: pieces as f64,
            reason: "need at least one piece on a non-empty interval",
        });
    }
    let mut k = vec![a; degree + 1];
    k.extend((1..pieces).map(|i| a + (b - a) * i as f64 / pieces as f64));
    k.extend(std::iter::repeat_n(b, degree + 1));
    Ok(k)
}

/// Span index `μ ∈ [k, n−1]` with `t_μ ≤ t < t_{μ+1}` (the last span for `t` at or past the end).
fn find_span(knots: &[f64], k: usize, n: usize, t: f64) -> usize {
    if t >= knots[n] {
        return n - 1;
    }
    if t <= knots[k] {
        return k;
    }
    let (mut lo, mut hi) = (k, n);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if t < knots[mid] {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    lo
}

/// The `k+1` non-zero basis functions at `t` in span `μ` (Cox–de Boor, de Boor's BSPLVB).
fn basis_values(knots: &[f64], k: usize, span: usize, t: f64, out: &mut [f64]) {
    out[0] = 1.0;
    let mut left = vec![0.0; k + 1];
    let mut right = vec![0.0; k + 1];
    for j in 1..=k {
        left[j] = t - knots[span + 1 - j];
        right[j] = knots[span + j] - t;
        let mut saved = 0.0;
        for r in 0..j {
            let denom = right[r + 1] + left[j - r];
            let temp = if denom != 0.0 { out[r] / denom } else { 0.0 };
            out[r] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        out[j] = saved;
    }
}

/// A general band matrix with `kl` sub- and `ku` super-diagonals.
struct BandMatrix {
    n: usize,
    kl: usize,
    ku: usize,
    data: Vec<f64>,
}

#[allow(clippy::needless_range_loop)]
impl BandMatrix {
    fn new(n: usize, kl: usize, ku: usize) -> Self {
        Self {
            n,
            kl,
            ku,
            data: vec![0.0; n * (kl + ku + 1)],
        }
    }
    fn idx(&self, i: usize, j: usize) -> usize {
        i * (self.kl + self.ku + 1) + (j + self.kl - i)
    }
    fn get(&self, i: usize, j: usize) -> f64 {
        if j + self.kl < i || j > i + self.ku {
            0.0
        } else {
            self.data[self.idx(i, j)]
        }
    }
    fn set(&mut self, i: usize, j: usize, v: f64) {
        let k = self.idx(i, j);
        self.data[k] = v;
    }

    /// Gaussian elimination without pivoting (fine for totally positive collocation matrices).
    fn solve_no_pivot(mut self, rhs: &[f64]) -> Result<Vec<f64>> {
        let n = self.n;
        let mut b = rhs.to_vec();
        for p in 0..n {
            let piv = self.get(p, p);
            if piv.abs() < f64::MIN_POSITIVE || !piv.is_finite() {
                return Err(SignalError::Singular {
                    what: "B-spline collocation",
                    index: p,
                });
            }
            for i in (p + 1)..(p + self.kl + 1).min(n) {
                let f = self.get(i, p) / piv;
                if f == 0.0 {
                    continue;
                }
                for j in p..(p + self.ku + 1).min(n) {
                    let v = self.get(i, j) - f * self.get(p, j);
                    if j + self.kl >= i && j <= i + self.ku {
                        self.set(i, j, v);
                    }
                }
                b[i] -= f * b[p];
            }
        }
        let mut x = vec![0.0; n];
        for i in (0..n).rev() {
            let mut s = b[i];
            for j in (i + 1)..(i + self.ku + 1).min(n) {
                s -= self.get(i, j) * x[j];
            }
            x[i] = s / self.get(i, i);
        }
        Ok(x)
    }
}

/// Symmetric band matrix (upper half stored) with half-bandwidth `w`.
struct SymBand {
    n: usize,
    w: usize,
    data: Vec<f64>,
}

#[allow(clippy::needless_range_loop)]
impl SymBand {
    fn new(n: usize, w: usize) -> Self {
        Self {
            n,
            w,
            data: vec![0.0; n * (w + 1)],
        }
    }
    fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        self.data[i * (self.w + 1) + (j - i)] += v;
    }

    /// Banded Cholesky `LLᵀ` and solve.
    fn cholesky_solve(mut self, rhs: &[f64]) -> Result<Vec<f64>> {
        let (n, w) = (self.n, self.w);
        let at = |i: usize, d: usize| i * (w + 1) + d;
        for i in 0..n {
            for d in 0..=w.min(n - 1 - i) {
                let j = i + d;
                let mut s = self.data[at(i, d)];
                for k in i.saturating_sub(w).max(j.saturating_sub(w))..i {
                    s -= self.data[at(k, i - k)] * self.data[at(k, j - k)];
                }
                if d == 0 {
                    if s.is_nan() || s <= 0.0 || !s.is_finite() {
                        return Err(SignalError::Singular {
                            what: "B-spline least-squares normal equations",
                            index: i,
                        });
                    }
                    self.data[at(i, 0)] = s.sqrt();
                } else {
                    self.data[at(i, d)] = s / self.data[at(i, 0)];
                }
            }
        }
        let mut y = rhs.to_vec();
        for i in 0..n {
            let mut s = y[i];
            for k in i.saturating_sub(w)..i {
                s -= self.data[at(k, i - k)] * y[k];
            }
            y[i] = s / self.data[at(i, 0)];
        }
        for i in (0..n).rev() {
            let mut s = y[i];
            for j in (i + 1)..(i + w + 1).min(n) {
                s -= self.data[at(i, j - i)] * y[j];
            }
            y[i] = s / self.data[at(i, 0)];
        }
        Ok(y)
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    /// Interpolation reproduces the data (1e-12) and, being not-a-knot cubic, reproduces any
    /// cubic exactly with its derivatives (1e-9).
    #[test]
    fn interpolation_reproduces_cubics() {
        let x: Vec<f64> = (0..25)
            .map(|i| 0.004 * i as f64 + 0.001 * (i % 3) as f64)
            .collect();
        let p = |t: f64| 2.0 - t + 3.0 * t * t - 40.0 * t * t * t;
        let y: Vec<f64> = x.iter().map(|&t| p(t)).collect();
        let s = BSpline::interpolate(&x, &y, 3).unwrap();
        for (xi, yi) in x.iter().zip(&y) {
            assert!((s.value(*xi) - yi).abs() < 1e-12);
        }
        for i in 0..60 {
            let t = x[0] + (x[24] - x[0]) * i as f64 / 59.0;
            assert!((s.value(t) - p(t)).abs() < 1e-9);
            assert!((s.derivative(1, t) - (-1.0 + 6.0 * t - 120.0 * t * t)).abs() < 1e-7);
            assert!((s.derivative(2, t) - (6.0 - 240.0 * t)).abs() < 1e-5);
        }
    }

    /// Analytic derivatives agree with central differences of the spline (step 1e-6,
    /// tolerance 1e-6 relative to the derivative scale) for degrees 3 and 5.
    #[test]
    fn derivatives_match_finite_differences() {
        let x: Vec<f64> = (0..50).map(|i| 0.01 * i as f64).collect();
        let y: Vec<f64> = x.iter().map(|&t| (7.0 * t).sin()).collect();
        for degree in [3, 5] {
            let s = BSpline::interpolate(&x, &y, degree).unwrap();
            let d1 = s.derivative_spline(1);
            for i in 1..48 {
                let t = x[i] + 0.0033;
                let h = 1e-6;
                let fd = (s.value(t + h) - s.value(t - h)) / (2.0 * h);
                assert!((fd - d1.value(t)).abs() < 1e-6 * 7.0, "deg {degree} t {t}");
                let fd2 = (d1.value(t + h) - d1.value(t - h)) / (2.0 * h);
                assert!((fd2 - s.derivative(2, t)).abs() < 1e-4 * 49.0);
            }
        }
    }

    /// Least squares on a spline space containing the data's function reproduces it exactly
    /// (1e-10); the second-difference penalty removes noise without biasing its null space.
    #[test]
    fn least_squares_and_penalty() {
        let x: Vec<f64> = (0..200).map(|i| i as f64 / 199.0).collect();
        let y: Vec<f64> = x.iter().map(|&t| t * t * t - t).collect();
        let s = BSpline::fit_uniform(&x, &y, 3, 7, 0.0).unwrap();
        for (xi, yi) in x.iter().zip(&y) {
            assert!((s.value(*xi) - yi).abs() < 1e-10);
        }
        // The penalty's null space: coefficients linear in the index. Data from such a spline
        // plus alternating noise are fitted better with the penalty than without.
        let knots = uniform_knots(0.0, 1.0, 20, 3).unwrap();
        let truth = BSpline::new(3, knots, (0..23).map(|j| 0.1 * j as f64).collect()).unwrap();
        let line: Vec<f64> = x.iter().map(|&t| truth.value(t)).collect();
        let noisy: Vec<f64> = line
            .iter()
            .enumerate()
            .map(|(i, v)| v + if i % 2 == 0 { 0.1 } else { -0.1 })
            .collect();
        let rough = BSpline::fit_uniform(&x, &noisy, 3, 20, 0.0).unwrap();
        let smooth = BSpline::fit_uniform(&x, &noisy, 3, 20, 1e3).unwrap();
        let err = |s: &BSpline| -> f64 {
            x.iter()
                .zip(&line)
                .map(|(xi, yi)| (s.value(*xi) - yi).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        assert!(
            err(&smooth) < 0.5 * err(&rough),
            "{} vs {}",
            err(&smooth),
            err(&rough)
        );
    }

    #[test]
    fn bad_input_is_rejected() {
        assert!(BSpline::interpolate(&[0.0, 1.0, 2.0], &[0.0, 1.0, 2.0], 3).is_err());
        assert!(BSpline::interpolate(&[0.0, 1.0, 1.0, 2.0, 3.0], &[0.0; 5], 3).is_err());
        assert!(matches!(
            BSpline::interpolate(&[0.0, 1.0, 2.0, 3.0], &[0.0, f64::NAN, 0.0, 0.0], 3),
            Err(SignalError::NotFinite { index: 1, .. })
        ));
        // Knot spans without data: singular normal equations, reported.
        let x = [0.0, 0.01, 0.02, 0.98, 0.99, 1.0];
        assert!(matches!(
            BSpline::fit_uniform(&x, &[0.0; 6], 3, 10, 0.0),
            Err(SignalError::Singular { .. })
        ));
    }
}
