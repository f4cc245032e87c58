//! Woltring's GCVSPL (Adv. Eng. Softw. 8:104–113, 1986): natural splines of odd degree
//! `2m − 1` with knots at the data, smoothed by `p·∫(s^{(m)})²`, the smoothing parameter chosen
//! by one of four criteria. This is what OpenSim's `GCVSpline` runs (through Simbody's
//! `SplineFitter`, itself a port of the Fortran): `GCVSplineSet(5, storage)` is
//! [`GcvSpline::fit`] with degree 5 and [`GcvCriterion::ErrorVariance`]`(0.0)` for each column.
//!
//! The algorithm is ported step by step (banded B-spline basis at the knots, the penalty's
//! divided-difference matrix, banded LDLᵀ solve, trace of the influence matrix from the band of
//! the inverse, golden-section search on `p`) so that the result agrees with OpenSim to rounding.

use crate::error::{check_count, check_increasing, check_len, Result, SignalError};

/// How the smoothing parameter `p` is chosen (GCVSPL's `MD` = 1…4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GcvCriterion {
    /// `p` given (MD = 1). `0` interpolates.
    SmoothingParameter(f64),
    /// Minimise the generalized cross-validation function (MD = 2).
    GeneralizedCrossValidation,
    /// Minimise the predicted mean squared error for a known error variance (MD = 3).
    /// OpenSim's `GCVSplineSet` uses `0.0`: the search drives `p` to GCVSPL's floor and the
    /// spline interpolates the data (to a relative `1e-15` regularisation).
    ErrorVariance(f64),
    /// Match the given number of degrees of freedom of the fit, `trace` of the influence
    /// matrix (MD = 4), between 0 and `n − m`.
    DegreesOfFreedom(f64),
}

/// Statistics GCVSPL reports for the final fit (its `WK(1..6)`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GcvStats {
    /// Generalized cross-validation value.
    pub gcv: f64,
    /// Mean squared residual.
    pub mean_squared_residual: f64,
    /// Estimated degrees of freedom of the residual (trace of `I − A`).
    pub residual_dof: f64,
    /// The smoothing parameter used (0 at the lower floor).
    pub smoothing_parameter: f64,
    /// Estimated true mean squared error.
    pub mean_squared_error: f64,
    /// Estimated error variance.
    pub error_variance: f64,
}

/// Relative floor/ceiling of `p·el` in GCVSPL (its `EPS`).
const EPS: f64 = 1e-15;
/// Upper stop of the bracketing search on `p` (GCVSPL's `.999999999999999D15`).
const P_CEILING: f64 = 1e15 - 0.125;
/// Golden ratio of the section search, as written in GCVSPL.
const GOLDEN: f64 = 1.618033983;

/// A fitted GCVSPL spline: value and derivatives of any order at any time.
#[derive(Debug, Clone, PartialEq)]
pub struct GcvSpline {
    half_order: usize,
    x: Vec<f64>,
    coefficients: Vec<f64>,
    stats: GcvStats,
}

/// `(2m+1) × n` band, entry `(l, i)` for `l ∈ −m..=m`, `i ∈ 1..=n` (GCVSPL's 1-based column).
struct Band {
    half: isize,
    rows: usize,
    data: Vec<f64>,
}

impl Band {
    fn new(half: usize, n: usize) -> Self {
        Self {
            half: half as isize,
            rows: 2 * half + 1,
            data: vec![0.0; (2 * half + 1) * n],
        }
    }
    #[inline]
    fn idx(&self, l: isize, i: isize) -> usize {
        (l + self.half) as usize + (i - 1) as usize * self.rows
    }
    #[inline]
    fn get(&self, l: isize, i: isize) -> f64 {
        self.data[self.idx(l, i)]
    }
    #[inline]
    fn set(&mut self, l: isize, i: isize, v: f64) {
        let k = self.idx(l, i);
        self.data[k] = v;
    }
}

impl GcvSpline {
    /// Fit a spline of odd `degree` (1, 3, 5, 7: half order `m = (degree+1)/2`) to `(x, y)`
    /// with unit weights. Needs strictly increasing finite `x`, finite `y`, and `n ≥ 2m`.
    pub fn fit(degree: usize, x: &[f64], y: &[f64], criterion: GcvCriterion) -> Result<Self> {
        Self::fit_weighted(degree, x, y, None, criterion)
    }

    /// As [`GcvSpline::fit`] with positive relative weights `w` (inverse error variances).
    pub fn fit_weighted(
        degree: usize,
        x: &[f64],
        y: &[f64],
        w: Option<&[f64]>,
        criterion: GcvCriterion,
    ) -> Result<Self> {
        if degree.is_multiple_of(2) {
            return Err(SignalError::InvalidParameter {
                name: "spline degree",
                value: degree as f64,
                reason: "GCVSPL degrees are positive and odd",
            });
        }
        let m = degree.div_ceil(2);
        let n = x.len();
        check_len("spline values", n, y.len())?;
        check_count("a GCVSPL spline (2 × half order)", 2 * m, n)?;
        check_increasing(x)?;
        crate::error::check_finite(y)?;
        let weights = match w {
            Some(w) => {
                check_len("spline weights", n, w.len())?;
                if let Some(i) = w.iter().position(|v| !(*v > 0.0 && v.is_finite())) {
                    return Err(SignalError::InvalidParameter {
                        name: "spline weight",
                        value: w[i],
                        reason: "weights must be positive",
                    });
                }
                w.to_vec()
            }
            None => vec![1.0; n],
        };
        let bad = |name, value| {
            Err(SignalError::InvalidParameter {
                name,
                value,
                reason: "out of range for this criterion",
            })
        };
        match criterion {
            GcvCriterion::SmoothingParameter(p) if p.is_nan() || p < 0.0 => {
                return bad("smoothing parameter", p)
            }
            GcvCriterion::ErrorVariance(v) if v.is_nan() || v < 0.0 => {
                return bad("error variance", v)
            }
            GcvCriterion::DegreesOfFreedom(d) if d.is_nan() || d < 0.0 || d > (n - m) as f64 => {
                return bad("degrees of freedom", d)
            }
            _ => {}
        }
        let mut fitter = Fitter::new(m, x, y, &weights, criterion);
        let coefficients = fitter.solve();
        Ok(Self {
            half_order: m,
            x: x.to_vec(),
            coefficients,
            stats: fitter.stats,
        })
    }

    /// Degree `2m − 1`.
    pub fn degree(&self) -> usize {
        2 * self.half_order - 1
    }

    /// The knots (the data abscissae).
    pub fn knots(&self) -> &[f64] {
        &self.x
    }

    /// GCVSPL's statistics of the fit.
    pub fn stats(&self) -> GcvStats {
        self.stats
    }

    /// Value at `t` (outside the knots the end polynomials of the natural spline continue).
    pub fn value(&self, t: f64) -> f64 {
        self.derivative(0, t)
    }

    /// Derivative of order `order` at `t` (GCVSPL's `SPLDER`); zero for `order ≥ 2m`.
    pub fn derivative(&self, order: usize, t: f64) -> f64 {
        let n = self.x.len();
        let guess = if self.x[n - 1] > self.x[0] {
            ((n as f64 * (t - self.x[0]) / (self.x[n - 1] - self.x[0])).ceil()).clamp(0.0, n as f64)
                as usize
        } else {
            1
        };
        splder(
            order,
            self.half_order,
            t,
            &self.x,
            &self.coefficients,
            guess,
        )
    }
}

/// Working arrays of one GCVSPL fit.
struct Fitter<'a> {
    m: usize,
    n: usize,
    y: &'a [f64],
    w: &'a [f64],
    criterion: GcvCriterion,
    basis: Band,
    penalty: Band,
    system: Band,
    el: f64,
    c: Vec<f64>,
    stats: GcvStats,
}

impl<'a> Fitter<'a> {
    fn new(m: usize, x: &'a [f64], y: &'a [f64], w: &'a [f64], criterion: GcvCriterion) -> Self {
        let n = x.len();
        let (basis, bl) = basis(m, x);
        let (penalty, el) = prep(m, x, w);
        Self {
            m,
            n,
            y,
            w,
            criterion,
            basis,
            penalty,
            system: Band::new(m, n),
            el: el / bl,
            c: vec![0.0; n],
            stats: GcvStats::default(),
        }
    }

    /// GCVSPL's driver: bracket the criterion's minimum by doubling/halving `p`, then
    /// golden-section search, then the final fit.
    fn solve(&mut self) -> Vec<f64> {
        let mut r1;
        if let GcvCriterion::SmoothingParameter(p) = self.criterion {
            r1 = p;
        } else {
            r1 = 1.0 / self.el;
            let mut r2 = r1 * 2.0;
            let mut gf2 = self.splc(r2);
            let mut done = false;
            loop {
                let gf1 = self.splc(r1);
                if gf1 > gf2 {
                    break;
                }
                if self.stats.smoothing_parameter <= 0.0 {
                    done = true;
                    break;
                }
                r2 = r1;
                gf2 = gf1;
                r1 /= 2.0;
            }
            if !done {
                let mut r3 = r2 * 2.0;
                loop {
                    let gf3 = self.splc(r3);
                    if gf3 > gf2 {
                        r2 = r3;
                        break;
                    }
                    if self.stats.smoothing_parameter >= P_CEILING {
                        done = true;
                        break;
                    }
                    r2 = r3;
                    gf2 = gf3;
                    r3 *= 2.0;
                }
            }
            if !done {
                let mut alpha = (r2 - r1) / GOLDEN;
                let mut r4 = r1 + alpha;
                let mut r3 = r2 - alpha;
                let mut gf3 = self.splc(r3);
                let mut gf4 = self.splc(r4);
                loop {
                    if gf3 <= gf4 {
                        r2 = r4;
                        let err = (r2 - r1) / (r1 + r2);
                        if err * err + 1.0 == 1.0 || err <= 1e-6 {
                            break;
                        }
                        r4 = r3;
                        gf4 = gf3;
                        alpha /= GOLDEN;
                        r3 = r2 - alpha;
                        gf3 = self.splc(r3);
                    } else {
                        r1 = r3;
                        let err = (r2 - r1) / (r1 + r2);
                        if err * err + 1.0 == 1.0 || err <= 1e-6 {
                            break;
                        }
                        r3 = r4;
                        gf3 = gf4;
                        alpha /= GOLDEN;
                        r4 = r1 + alpha;
                        gf4 = self.splc(r4);
                    }
                }
                r1 = (r1 + r2) * 0.5;
            }
        }
        self.splc(r1);
        self.c.clone()
    }

    /// Fit for one `p` and return the criterion (GCVSPL's `SPLC`).
    fn splc(&mut self, p: f64) -> f64 {
        let (m, n) = (self.m as isize, self.n as isize);
        let mut dp = p;
        self.stats.smoothing_parameter = p;
        let pel = p * self.el;
        if pel < EPS {
            dp = EPS / self.el;
            self.stats.smoothing_parameter = 0.0;
        }
        if pel * EPS > 1.0 {
            dp = 1.0 / (self.el * EPS);
            self.stats.smoothing_parameter = dp;
        }
        for i in 1..=n {
            let km = -m.min(i - 1);
            let kp = m.min(n - i);
            for l in km..=kp {
                let v = if l.abs() == m {
                    dp * self.penalty.get(l, i)
                } else {
                    self.basis.get(l, i) + dp * self.penalty.get(l, i)
                };
                self.system.set(l, i, v);
            }
        }
        bandet(&mut self.system, m, n);
        bansol(&self.system, self.y, &mut self.c, m, n);
        let trace = trinv(&self.penalty, &mut self.system, m, n) * dp;
        let trn = trace / n as f64;
        let mut esn = 0.0;
        for i in 1..=n {
            let mut dt = -self.y[(i - 1) as usize];
            let km = -(m - 1).min(i - 1);
            let kp = (m - 1).min(n - i);
            for l in km..=kp {
                dt += self.basis.get(l, i) * self.c[(i + l - 1) as usize];
            }
            esn += dt * dt * self.w[(i - 1) as usize];
        }
        esn /= n as f64;
        let s = &mut self.stats;
        s.residual_dof = trace;
        s.error_variance = esn / trn;
        s.gcv = s.error_variance / trn;
        s.mean_squared_residual = esn;
        match self.criterion {
            GcvCriterion::ErrorVariance(val) => {
                s.mean_squared_error = esn - val * (trn * 2.0 - 1.0);
                s.mean_squared_error
            }
            GcvCriterion::SmoothingParameter(_) => {
                s.mean_squared_error = s.error_variance - esn;
                0.0
            }
            GcvCriterion::GeneralizedCrossValidation => {
                s.mean_squared_error = s.error_variance - esn;
                s.gcv
            }
            GcvCriterion::DegreesOfFreedom(val) => {
                s.mean_squared_error = s.error_variance - esn;
                (trace - val).abs()
            }
        }
    }
}

/// 1-based read of the knots.
#[inline]
fn at(x: &[f64], i: isize) -> f64 {
    x[(i - 1) as usize]
}

/// The `(2m−1)`-band of the normalised B-spline basis evaluated at the knots (GCVSPL `BASIS`),
/// and its mean absolute row sum `bl` used to scale `p`.
fn basis(m: usize, x: &[f64]) -> (Band, f64) {
    let n = x.len() as isize;
    let mm = m as isize;
    // Stored with half-width m (one unused band each side) so all bands share one layout.
    let mut b = Band::new(m, x.len());
    if m == 1 {
        for i in 1..=n {
            b.set(0, i, 1.0);
        }
        return (b, 1.0);
    }
    let mm1 = mm - 1;
    let mp1 = mm + 1;
    let m2 = 2 * mm;
    // q(j), j ∈ −(m−1)..=m.
    let mut q = vec![0.0; 2 * m + 1];
    let qi = |j: isize| (j + mm1) as usize;
    for l in 1..=n {
        q.iter_mut().for_each(|v| *v = 0.0);
        q[qi(mm1)] = 1.0;
        if l != 1 && l != n {
            q[qi(mm1)] = 1.0 / (at(x, l + 1) - at(x, l - 1));
        }
        let arg = at(x, l);
        for i in 3..=m2 {
            let mut ir = mp1 - i;
            let mut v = q[qi(ir)];
            if l < i {
                for j in (l + 1)..=i {
                    let u = v;
                    v = q[qi(ir + 1)];
                    q[qi(ir)] = u + (at(x, j) - arg) * v;
                    ir += 1;
                }
            }
            let j1 = (l - i + 1).max(1);
            let j2 = (l - 1).min(n - i);
            if j1 <= j2 {
                if i < m2 {
                    for j in j1..=j2 {
                        let y = at(x, i + j);
                        let u = v;
                        v = q[qi(ir + 1)];
                        q[qi(ir)] = u + (v - u) * (y - arg) / (y - at(x, j));
                        ir += 1;
                    }
                } else {
                    for j in j1..=j2 {
                        let u = v;
                        v = q[qi(ir + 1)];
                        q[qi(ir)] = (arg - at(x, j)) * u + (at(x, i + j) - arg) * v;
                        ir += 1;
                    }
                }
            }
            let nmip1 = n - i + 1;
            if nmip1 < l {
                for j in nmip1..=(l - 1) {
                    let u = v;
                    v = q[qi(ir + 1)];
                    q[qi(ir)] = (arg - at(x, j)) * u + v;
                    ir += 1;
                }
            }
        }
        for j in -mm1..=mm1 {
            b.set(j, l, q[qi(j)]);
        }
    }
    for i in 1..=mm1 {
        for k in i..=mm1 {
            b.set(-k, i, 0.0);
            b.set(k, n + 1 - i, 0.0);
        }
    }
    let mut bl = 0.0;
    for i in 1..=n {
        for k in -mm1..=mm1 {
            bl += b.get(k, i).abs();
        }
    }
    (b, bl / n as f64)
}

/// The `(2m+1)`-band of the penalty's divided-difference weights, divided by the data weights
/// (GCVSPL `PREP`), and its mean absolute value `el`.
fn prep(m: usize, x: &[f64], w: &[f64]) -> (Band, f64) {
    let n = x.len() as isize;
    let mm = m as isize;
    let mut we = Band::new(m, x.len());
    let m2 = 2 * mm;
    let mp1 = mm + 1;
    let m2m1 = m2 - 1;
    let m2p1 = m2 + 1;
    let nm = n - mm;
    let mut f1: f64 = -1.0;
    if mm != 1 {
        for i in 2..=mm {
            f1 = -f1 * i as f64;
        }
        for i in mp1..=m2m1 {
            f1 *= i as f64;
        }
    }
    // GCVSPL walks the band as one flat 1-based array.
    let flat = &mut we.data;
    let mut i1 = 1;
    let mut i2 = mm;
    let mut jm = mp1;
    for j in 1..=n {
        let mut inc = m2p1;
        let f;
        if j > nm {
            f1 = -f1;
            f = f1;
        } else if j < mp1 {
            inc = 1;
            f = f1;
        } else {
            f = f1 * (at(x, j + mm) - at(x, j - mm));
        }
        if j > mp1 {
            i1 += 1;
        }
        if i2 < n {
            i2 += 1;
        }
        let mut jj = jm;
        let mut ff = f;
        let y = at(x, i1);
        let i1p1 = i1 + 1;
        for i in i1p1..=i2 {
            ff /= y - at(x, i);
        }
        flat[(jj - 1) as usize] = ff;
        jj += m2;
        let i2m1 = i2 - 1;
        if i1p1 <= i2m1 {
            for l in i1p1..=i2m1 {
                ff = f;
                let y = at(x, l);
                for i in i1..=(l - 1) {
                    ff /= y - at(x, i);
                }
                for i in (l + 1)..=i2 {
                    ff /= y - at(x, i);
                }
                flat[(jj - 1) as usize] = ff;
                jj += m2;
            }
        }
        ff = f;
        let y = at(x, i2);
        for i in i1..=i2m1 {
            ff /= y - at(x, i);
        }
        flat[(jj - 1) as usize] = ff;
        jm += inc;
    }
    let mut kl = 1;
    let n2m = m2p1 * n + 1;
    for i in 1..=mm {
        let ku = kl + mm - i;
        for k in kl..=ku {
            flat[(k - 1) as usize] = 0.0;
            flat[(n2m - k - 1) as usize] = 0.0;
        }
        kl += m2p1;
    }
    let mut el = 0.0;
    let mut jj = 0usize;
    for wi in w.iter().take(x.len()) {
        for _ in 0..m2p1 {
            flat[jj] /= wi;
            el += flat[jj].abs();
            jj += 1;
        }
    }
    (we, el / n as f64)
}

/// In-place LDLᵀ-like decomposition of the band (GCVSPL `BANDET`, no pivoting: the system
/// is symmetric positive definite up to the basis' total positivity).
fn bandet(e: &mut Band, m: isize, n: isize) {
    for i in 1..=n {
        let mut di = e.get(0, i);
        let mi = m.min(i - 1);
        if mi >= 1 {
            for k in 1..=mi {
                di -= e.get(-k, i) * e.get(k, i - k);
            }
            e.set(0, i, di);
        }
        let lm = m.min(n - i);
        if lm >= 1 {
            for l in 1..=lm {
                let mut dl = e.get(-l, i + l);
                let km = (m - l).min(i - 1);
                if km >= 1 {
                    let mut du = e.get(l, i);
                    for k in 1..=km {
                        du -= e.get(-k, i) * e.get(l + k, i - k);
                        dl -= e.get(-l - k, l + i) * e.get(k, i - k);
                    }
                    e.set(l, i, du);
                }
                e.set(-l, i + l, dl / di);
            }
        }
    }
}

/// Forward and back substitution with the decomposed band (GCVSPL `BANSOL`).
fn bansol(e: &Band, y: &[f64], c: &mut [f64], m: isize, n: isize) {
    let ci = |i: isize| (i - 1) as usize;
    c[0] = y[0];
    for i in 2..=n {
        let mi = m.min(i - 1);
        let mut d = y[ci(i)];
        for l in 1..=mi {
            d -= e.get(-l, i) * c[ci(i - l)];
        }
        c[ci(i)] = d;
    }
    c[ci(n)] /= e.get(0, n);
    for i in (1..n).rev() {
        let mi = m.min(n - i);
        let mut d = c[ci(i)];
        for l in 1..=mi {
            d -= e.get(l, i) * c[ci(i + l)];
        }
        c[ci(i)] = d / e.get(0, i);
    }
}

/// The central bands of the inverse of the decomposed system, and `trace(B·E⁻¹)` with `B` the
/// penalty band (GCVSPL `TRINV`); uses column `n` (upper) and column 1 (lower) as scratch.
fn trinv(b: &Band, e: &mut Band, m: isize, n: isize) -> f64 {
    let v = 1.0 / e.get(0, n);
    e.set(0, n, v);
    for i in (1..n).rev() {
        let mi = m.min(n - i);
        let mut dd = 1.0 / e.get(0, i);
        for k in 1..=mi {
            let a = e.get(k, i) * dd;
            e.set(k, n, a);
            let bb = e.get(-k, k + i);
            e.set(-k, 1, bb);
        }
        dd += dd;
        for j in (1..=mi).rev() {
            let mut du = 0.0;
            let mut dl = 0.0;
            for k in 1..=mi {
                du -= e.get(k, n) * e.get(j - k, i + k);
                dl -= e.get(-k, 1) * e.get(k - j, i + j);
            }
            e.set(j, i, du);
            e.set(-j, j + i, dl);
            dd -= e.get(j, n) * dl + e.get(-j, 1) * du;
        }
        e.set(0, i, dd * 0.5);
    }
    let mut dd = 0.0;
    for i in 1..=n {
        let mn = -m.min(i - 1);
        let mp = m.min(n - i);
        for k in mn..=mp {
            dd += b.get(k, i) * e.get(-k, k + i);
        }
    }
    for k in 1..=m {
        e.set(k, n, 0.0);
        e.set(-k, 1, 0.0);
    }
    dd
}

/// Interval containing `t`: `l` with `x_l ≤ t < x_{l+1}` (1-based), 0 before the first knot,
/// `n` from the last on (GCVSPL `SEARCH`, starting from the guess `l`).
fn search(x: &[f64], t: f64, mut l: isize) -> isize {
    let n = x.len() as isize;
    if t < at(x, 1) {
        return 0;
    }
    if t >= at(x, n) {
        return n;
    }
    l = l.max(1);
    if l >= n {
        l = n - 1;
    }
    let (mut il, mut iu);
    if t >= at(x, l) {
        if t < at(x, l + 1) {
            return l;
        }
        l += 1;
        if t < at(x, l + 1) {
            return l;
        }
        il = l + 1;
        iu = n;
    } else {
        l -= 1;
        if t >= at(x, l) {
            return l;
        }
        il = 1;
        iu = l;
    }
    loop {
        l = (il + iu) / 2;
        if iu - il <= 1 {
            return l;
        }
        if t < at(x, l) {
            iu = l;
        } else {
            il = l;
        }
    }
}

/// Derivative `ider` of the spline at `t` (GCVSPL `SPLDER`).
fn splder(ider: usize, m: usize, t: f64, x: &[f64], c: &[f64], guess: usize) -> f64 {
    let n = x.len() as isize;
    let mm = m as isize;
    let ider = ider as isize;
    let m2 = 2 * mm;
    let k = m2 - ider;
    if k < 1 {
        return 0.0;
    }
    let l = search(x, t, guess as isize);
    // q(1..=2m), 1-based.
    let mut q = vec![0.0; 2 * m + 2];
    let qi = |j: isize| j as usize;
    let tt = t;
    let mp1 = mm + 1;
    let npm = n + mm;
    let m2m1 = m2 - 1;
    let k1 = k - 1;
    let nk = n - k;
    let lk = l - k;
    let lk1 = lk + 1;
    let mut jl = l + 1;
    let ju = l + m2;
    let mut ii = n - m2;
    let mut ml = -l;
    for j in jl..=ju {
        q[qi(j + ml)] = if j >= mp1 && j <= npm {
            c[(j - mm - 1) as usize]
        } else {
            0.0
        };
    }
    if ider > 0 {
        jl -= m2;
        ml += m2;
        for i in 1..=ider {
            jl += 1;
            ii += 1;
            let j1 = jl.max(1);
            let j2 = l.min(ii);
            let mi = m2 - i;
            let mut j = j2 + 1;
            if j1 <= j2 {
                for _ in j1..=j2 {
                    j -= 1;
                    let jm = ml + j;
                    q[qi(jm)] = (q[qi(jm)] - q[qi(jm - 1)]) / (at(x, j + mi) - at(x, j));
                }
            }
            if jl >= 1 {
                continue;
            }
            let i1 = i + 1;
            let mut j = ml + 1;
            if i1 <= ml {
                for _ in i1..=ml {
                    j -= 1;
                    q[qi(j)] = -q[qi(j - 1)];
                }
            }
        }
        for j in 1..=k {
            q[qi(j)] = q[qi(j + ider)];
        }
    }
    if k1 >= 1 {
        for i in 1..=k1 {
            let nki = nk + i;
            let mut ir = k;
            let mut jj = l;
            let ki = k - i;
            let nki1 = nki + 1;
            if l >= nki1 {
                for _ in nki1..=l {
                    q[qi(ir)] = q[qi(ir - 1)] + (tt - at(x, jj)) * q[qi(ir)];
                    jj -= 1;
                    ir -= 1;
                }
            }
            let lk1i = lk1 + i;
            let j1 = lk1i.max(1);
            let j2 = l.min(nki);
            if j1 <= j2 {
                for _ in j1..=j2 {
                    let xjki = at(x, jj + ki);
                    let z = q[qi(ir)];
                    q[qi(ir)] = z + (xjki - tt) * (q[qi(ir - 1)] - z) / (xjki - at(x, jj));
                    ir -= 1;
                    jj -= 1;
                }
            }
            if lk1i <= 0 {
                jj = ki;
                let lk1i1 = 1 - lk1i;
                for _ in 1..=lk1i1 {
                    q[qi(ir)] += (at(x, jj) - tt) * q[qi(ir - 1)];
                    jj -= 1;
                    ir -= 1;
                }
            }
        }
    }
    let mut z = q[qi(k)];
    if ider > 0 {
        for j in k..=m2m1 {
            z *= j as f64;
        }
    }
    z
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    fn samples(n: usize, f: impl Fn(f64) -> f64) -> (Vec<f64>, Vec<f64>) {
        let x: Vec<f64> = (0..n).map(|i| 0.02 * i as f64).collect();
        let y = x.iter().map(|&t| f(t)).collect();
        (x, y)
    }

    /// With OpenSim's setting (error variance 0) the quintic spline interpolates: residuals at
    /// the knots below 1e-9 of the signal amplitude. The search ends at GCVSPL's floor
    /// (`p·el` ~ 1e-15) or, when rounding makes the residual non-monotone there, inside it.
    #[test]
    fn zero_error_variance_interpolates() {
        let (x, y) = samples(80, |t| (3.0 * t).sin() + 0.3 * (11.0 * t).cos());
        let s = GcvSpline::fit(5, &x, &y, GcvCriterion::ErrorVariance(0.0)).unwrap();
        for (xi, yi) in x.iter().zip(&y) {
            assert!((s.value(*xi) - yi).abs() < 1e-9, "{xi}");
        }
        assert!(s.stats().smoothing_parameter < 1e-12);
    }

    /// A natural quintic interpolant reproduces polynomials of degree ≤ m−1 = 2 exactly, and its
    /// derivatives are those of the polynomial (1e-8, from rounding in the divided differences).
    #[test]
    fn reproduces_quadratics_with_derivatives() {
        let (x, y) = samples(30, |t| 1.0 - 2.0 * t + 0.5 * t * t);
        let s = GcvSpline::fit(5, &x, &y, GcvCriterion::ErrorVariance(0.0)).unwrap();
        for i in 0..100 {
            let t = 0.58 * i as f64 / 99.0;
            assert!((s.value(t) - (1.0 - 2.0 * t + 0.5 * t * t)).abs() < 1e-9);
            assert!((s.derivative(1, t) - (-2.0 + t)).abs() < 1e-7, "{t}");
            assert!((s.derivative(2, t) - 1.0).abs() < 1e-5, "{t}");
            assert_eq!(s.derivative(6, t), 0.0);
        }
    }

    /// Derivatives of a smooth signal sampled at 50 Hz: the quintic interpolant's 1st and 2nd
    /// derivatives match the analytic ones in the interior to the interpolation error
    /// (h⁶-accurate values; 1e-5 and 1e-3 relative), and agree with central differences of the
    /// spline itself (step 1e-5, error ~1e-8).
    #[test]
    fn derivatives_match_analytic_and_finite_differences() {
        let f = |t: f64| (2.0 * t).sin();
        let (x, y) = samples(100, f);
        let s = GcvSpline::fit(5, &x, &y, GcvCriterion::ErrorVariance(0.0)).unwrap();
        for i in 10..90 {
            let t = x[i] + 0.007;
            assert!((s.derivative(1, t) - 2.0 * (2.0 * t).cos()).abs() < 1e-5 * 2.0);
            assert!((s.derivative(2, t) + 4.0 * (2.0 * t).sin()).abs() < 1e-3 * 4.0);
            let h = 1e-5;
            let fd = (s.value(t + h) - s.value(t - h)) / (2.0 * h);
            assert!((fd - s.derivative(1, t)).abs() < 1e-7);
            let fd2 = (s.derivative(1, t + h) - s.derivative(1, t - h)) / (2.0 * h);
            assert!((fd2 - s.derivative(2, t)).abs() < 1e-5);
        }
    }

    /// GCV on noisy data smooths: the fit is closer to the truth than the data are.
    #[test]
    fn gcv_smooths_noise() {
        let truth = |t: f64| (2.0 * t).sin();
        let (x, mut y) = samples(200, truth);
        let mut state = 12345u64;
        for v in &mut y {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            *v += 0.05 * (((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5);
        }
        let s = GcvSpline::fit(5, &x, &y, GcvCriterion::GeneralizedCrossValidation).unwrap();
        let err_fit: f64 = x.iter().map(|&t| (s.value(t) - truth(t)).powi(2)).sum();
        let err_data: f64 = x.iter().zip(&y).map(|(&t, v)| (v - truth(t)).powi(2)).sum();
        assert!(err_fit < 0.3 * err_data, "{err_fit} vs {err_data}");
        assert!(s.stats().smoothing_parameter > 0.0);
    }

    #[test]
    fn bad_input_is_rejected() {
        let (x, y) = samples(5, |t| t);
        assert!(matches!(
            GcvSpline::fit(5, &x, &y, GcvCriterion::ErrorVariance(0.0)),
            Err(SignalError::TooFewSamples { .. })
        ));
        assert!(GcvSpline::fit(4, &x, &y, GcvCriterion::ErrorVariance(0.0)).is_err());
        let (mut x, y) = samples(10, |t| t);
        x[4] = x[3];
        assert!(matches!(
            GcvSpline::fit(3, &x, &y, GcvCriterion::ErrorVariance(0.0)),
            Err(SignalError::NotIncreasing { index: 4, .. })
        ));
    }
}
