//! Polynomial approximation of muscle–tendon lengths and moment arms (Falisse et al. 2019,
//! PredSim; ref. 23 of the 2022 paper).
//!
//! Per muscle, the length is a polynomial in the coordinates the path spans, with every monomial
//! of total degree ≤ p in the scaled coordinates x_i = (q_i − offset_i)/scale_i (scaling keeps the
//! least-squares problem well conditioned up to p = 9). Moment arms are the exact negative partial
//! derivatives of that polynomial, so length, speed and moment arms are consistent. The
//! coefficients fit, in one least-squares problem, the exact lengths and moment arms at sampled
//! poses; p grows from 1 until the RMS errors are below the tolerances (0.5 mm length, 2 mm
//! moment arms) or p reaches 9, when the best order is kept and the muscle is flagged
//! unconverged. Paths with `ConditionalPathPoint`s jump where a point switches (in the sprint
//! model: 22 and 43 mm for `vas_med_r` at knee −1.21 and −1.78 rad), which no polynomial fits.

use super::{path_geometry, MusclePaths, PathGeometry, PathWorkspace};
use crate::multibody::{CoordId, ForceElement, Model};
use serde::{Deserialize, Serialize};
use spatial::Scalar;
use std::path::Path;

/// Most coordinates one polynomial may span (stack buffers in [`MusclePolynomial::eval`]).
pub const MAX_POLYNOMIAL_COORDINATES: usize = 8;
/// Highest order tried.
pub const MAX_POLYNOMIAL_ORDER: usize = 9;

#[derive(Debug, thiserror::Error)]
pub enum PolynomialError {
    #[error("muscle `{muscle}` spans {count} coordinates; at most {MAX_POLYNOMIAL_COORDINATES} are supported")]
    TooManyCoordinates { muscle: String, count: usize },
    #[error("coordinate `{coordinate}`: sampling range [{lo}, {hi}] is empty or not finite")]
    BadRange {
        coordinate: String,
        lo: f64,
        hi: f64,
    },
    #[error("fit settings: {0}")]
    BadSettings(String),
    #[error("`{path}`: {message}")]
    BadFile { path: String, message: String },
    #[error("failed to read `{path}`: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// Settings of [`fit_polynomials`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PolynomialFitSettings {
    /// Poses sampled uniformly (seeded) in the coordinate ranges.
    pub samples: usize,
    pub max_order: usize,
    /// RMS length error to reach (m).
    pub length_tolerance: f64,
    /// RMS moment-arm error to reach (m).
    pub moment_arm_tolerance: f64,
    pub seed: u64,
}

impl Default for PolynomialFitSettings {
    fn default() -> Self {
        Self {
            samples: 1500,
            max_order: MAX_POLYNOMIAL_ORDER,
            length_tolerance: 0.5e-3,
            moment_arm_tolerance: 2e-3,
            seed: 0,
        }
    }
}

/// One muscle's fitted polynomial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MusclePolynomial {
    pub muscle: String,
    /// OpenSim coordinate names, in the order of the exponents.
    pub coordinates: Vec<String>,
    /// x_i = (q_i − offset_i)/scale_i.
    pub offset: Vec<f64>,
    pub scale: Vec<f64>,
    pub order: usize,
    /// Exponent of each coordinate, one row per monomial.
    pub exponents: Vec<Vec<u8>>,
    pub coefficients: Vec<f64>,
    /// RMS errors against the exact path at the fit samples (m).
    pub rms_length_error: f64,
    pub rms_moment_arm_error: f64,
    /// Largest errors at the fit samples (m).
    pub max_length_error: f64,
    pub max_moment_arm_error: f64,
    /// `false` when `max_order` was reached without meeting the tolerances.
    pub converged: bool,
    #[serde(skip)]
    coordinate_ids: Vec<CoordId>,
}

/// The polynomials of a model's muscles, stored as JSON next to the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolynomialSet {
    /// The model file's name (informative).
    pub model: String,
    /// Sampling range of every coordinate used, `[name, lo, hi]` (rad or m).
    pub ranges: Vec<(String, f64, f64)>,
    pub settings: PolynomialFitSettings,
    pub muscles: Vec<MusclePolynomial>,
}

/// Every exponent vector of `n` variables with total degree ≤ `order`, graded order.
fn monomials(n: usize, order: usize) -> Vec<Vec<u8>> {
    fn rec(n: usize, left: usize, cur: &mut Vec<u8>, out: &mut Vec<Vec<u8>>) {
        if cur.len() == n {
            out.push(cur.clone());
            return;
        }
        for e in 0..=left {
            cur.push(e as u8);
            rec(n, left - e, cur, out);
            cur.pop();
        }
    }
    let mut out = Vec::new();
    rec(n, order, &mut Vec::with_capacity(n), &mut out);
    out.sort_by_key(|e| e.iter().map(|&x| x as usize).sum::<usize>());
    out
}

impl MusclePolynomial {
    /// Check a polynomial read from a file against itself and `model`; the coordinates' ids.
    fn resolve(&self, model: &Model) -> Result<Vec<CoordId>, String> {
        let is_muscle =
            |f: &ForceElement| matches!(f, ForceElement::Muscle(s) if s.name == self.muscle);
        if !model.forces.iter().any(is_muscle) {
            return Err("the model has no muscle of this name".into());
        }
        let n = self.coordinates.len();
        if n > MAX_POLYNOMIAL_COORDINATES {
            return Err(format!(
                "`coordinates` has {n} entries; at most {MAX_POLYNOMIAL_COORDINATES} are supported"
            ));
        }
        for (key, len) in [("offset", self.offset.len()), ("scale", self.scale.len())] {
            if len != n {
                return Err(format!("`{key}` has {len} entries for {n} coordinates"));
            }
        }
        if self.order > MAX_POLYNOMIAL_ORDER {
            return Err(format!(
                "`order` is {}; at most {MAX_POLYNOMIAL_ORDER} is supported",
                self.order
            ));
        }
        if self.exponents.len() != self.coefficients.len() {
            return Err(format!(
                "`exponents` has {} rows but `coefficients` {} entries",
                self.exponents.len(),
                self.coefficients.len()
            ));
        }
        for (k, e) in self.exponents.iter().enumerate() {
            if e.len() != n {
                return Err(format!(
                    "`exponents[{k}]` has {} entries for {n} coordinates",
                    e.len()
                ));
            }
            let degree: usize = e.iter().map(|&x| x as usize).sum();
            if degree > self.order {
                return Err(format!(
                    "`exponents[{k}]` has degree {degree}, above `order` {}",
                    self.order
                ));
            }
        }
        if let Some(k) = self.scale.iter().position(|v| *v == 0.0) {
            return Err(format!("`scale[{k}]` is zero"));
        }
        self.coordinates
            .iter()
            .map(|c| {
                model
                    .coordinate_id(c)
                    .ok_or_else(|| format!("coordinate `{c}` is not in the model"))
            })
            .collect()
    }

    /// The model coordinates, resolved (after a fit or [`PolynomialSet::read_json`]).
    pub fn coordinate_ids(&self) -> &[CoordId] {
        &self.coordinate_ids
    }

    /// Length at the full coordinate vector `q` (dim nq); writes the moment arms −∂l/∂q_k about
    /// [`Self::coordinate_ids`] into `moment_arms` (len ≥ number of coordinates).
    #[inline]
    pub fn eval<T: Scalar>(&self, q: &[T], moment_arms: &mut [T]) -> T {
        let n = self.coordinate_ids.len();
        let mut pw = [[T::zero(); MAX_POLYNOMIAL_ORDER + 1]; MAX_POLYNOMIAL_COORDINATES];
        let mut dx_dq = [0.0; MAX_POLYNOMIAL_COORDINATES];
        for i in 0..n {
            let x = (q[self.coordinate_ids[i].0] - self.offset[i]) / self.scale[i];
            dx_dq[i] = 1.0 / self.scale[i];
            pw[i][0] = T::one();
            for e in 1..=self.order {
                pw[i][e] = pw[i][e - 1] * x;
            }
        }
        let mut length = T::zero();
        let mut grad = [T::zero(); MAX_POLYNOMIAL_COORDINATES];
        // Per monomial: prefix/suffix products give the value and all n partials in O(n).
        let mut prefix = [T::zero(); MAX_POLYNOMIAL_COORDINATES + 1];
        let mut suffix = [T::zero(); MAX_POLYNOMIAL_COORDINATES + 1];
        for (exps, &c) in self.exponents.iter().zip(&self.coefficients) {
            prefix[0] = T::from_f64(c);
            for i in 0..n {
                prefix[i + 1] = prefix[i] * pw[i][exps[i] as usize];
            }
            length += prefix[n];
            suffix[n] = T::one();
            for i in (0..n).rev() {
                suffix[i] = suffix[i + 1] * pw[i][exps[i] as usize];
            }
            for k in 0..n {
                let ek = exps[k] as usize;
                if ek != 0 {
                    grad[k] += prefix[k] * suffix[k + 1] * pw[k][ek - 1] * ek as f64;
                }
            }
        }
        for k in 0..n {
            moment_arms[k] = -(grad[k] * dx_dq[k]);
        }
        length
    }
}

/// Householder least squares min ‖A c − b‖ (A column-major, rows × cols, rows ≥ cols). Columns
/// whose pivot falls below 1e-12 of the largest get a zero coefficient.
fn least_squares(a: &mut [f64], b: &mut [f64], rows: usize, cols: usize) -> Vec<f64> {
    let mut diag = vec![0.0; cols];
    for k in 0..cols {
        let col = &mut a[k * rows..(k + 1) * rows];
        let norm = col[k..].iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm == 0.0 {
            diag[k] = 0.0;
            continue;
        }
        let alpha = if col[k] > 0.0 { -norm } else { norm };
        col[k] -= alpha;
        let vnorm2: f64 = col[k..].iter().map(|x| x * x).sum();
        diag[k] = alpha;
        if vnorm2 == 0.0 {
            continue;
        }
        let (left, right) = a.split_at_mut((k + 1) * rows);
        let v = &left[k * rows + k..(k + 1) * rows];
        for j in 0..cols - k - 1 {
            let cj = &mut right[j * rows + k..(j + 1) * rows];
            let s: f64 = v.iter().zip(cj.iter()).map(|(x, y)| x * y).sum::<f64>() * 2.0 / vnorm2;
            for (y, x) in cj.iter_mut().zip(v) {
                *y -= s * x;
            }
        }
        let s: f64 = v.iter().zip(&b[k..]).map(|(x, y)| x * y).sum::<f64>() * 2.0 / vnorm2;
        for (y, x) in b[k..].iter_mut().zip(v) {
            *y -= s * x;
        }
    }
    let largest = diag.iter().fold(0.0_f64, |m, d| m.max(d.abs()));
    let mut c = vec![0.0; cols];
    for k in (0..cols).rev() {
        if diag[k].abs() <= 1e-12 * largest {
            continue;
        }
        let mut s = b[k];
        for j in k + 1..cols {
            s -= a[j * rows + k] * c[j];
        }
        c[k] = s / diag[k];
    }
    c
}

/// SplitMix64: a small seeded generator for reproducible samples.
struct SplitMix(u64);
impl SplitMix {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Sampling ranges that cover a motion: each coordinate's [min, max] over `frames` widened by
/// `margin` × its span on both sides, kept inside the model's coordinate range. For the sprint
/// fit, use the whole 0–10 m trial (`study2_p02_s_01_lowIK.mot`) with margin 0.1: the
/// simulations move near the measured motion, and the margin leaves room for the predictive
/// changes of technique.
pub fn ranges_covering_motion(model: &Model, frames: &[Vec<f64>], margin: f64) -> Vec<[f64; 2]> {
    (0..model.nq())
        .map(|i| {
            let (lo, hi) = frames
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), f| {
                    (lo.min(f[i]), hi.max(f[i]))
                });
            let r = model.coordinates[i].range;
            if !lo.is_finite() {
                return r;
            }
            let span = (hi - lo).max(1e-3);
            [
                (lo - margin * span).max(r[0]),
                (hi + margin * span).min(r[1]),
            ]
        })
        .collect()
}

/// Fit every path's polynomial over `ranges` (one `[lo, hi]` per coordinate, dim nq; only the
/// spanned coordinates are sampled, the others stay at `model.default_q()`).
pub fn fit_polynomials(
    model: &Model,
    paths: &MusclePaths,
    ranges: &[[f64; 2]],
    settings: &PolynomialFitSettings,
    model_name: &str,
) -> Result<PolynomialSet, PolynomialError> {
    if ranges.len() != model.nq() {
        return Err(PolynomialError::BadSettings(format!(
            "{} ranges given for {} coordinates",
            ranges.len(),
            model.nq()
        )));
    }
    if settings.samples < 10 || settings.max_order == 0 || settings.max_order > MAX_POLYNOMIAL_ORDER
    {
        return Err(PolynomialError::BadSettings(format!(
            "need samples ≥ 10 and 1 ≤ max_order ≤ {MAX_POLYNOMIAL_ORDER}"
        )));
    }
    let mut used: Vec<CoordId> = paths
        .paths
        .iter()
        .flat_map(|p| p.coordinates.iter().copied())
        .collect();
    used.sort_unstable();
    used.dedup();
    for c in &used {
        let [lo, hi] = ranges[c.0];
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(PolynomialError::BadRange {
                coordinate: model.coordinates[c.0].name.clone(),
                lo,
                hi,
            });
        }
    }
    for p in &paths.paths {
        if p.coordinates.len() > MAX_POLYNOMIAL_COORDINATES {
            return Err(PolynomialError::TooManyCoordinates {
                muscle: p.name.clone(),
                count: p.coordinates.len(),
            });
        }
    }
    // Exact geometry at the samples.
    let mut rng = SplitMix(settings.seed);
    let default_q = model.default_q();
    let zero = vec![0.0; model.nq()];
    let mut ws = PathWorkspace::new(model, paths);
    let mut samples_q = Vec::with_capacity(settings.samples);
    let mut exact = Vec::with_capacity(settings.samples);
    for _ in 0..settings.samples {
        let mut q = default_q.clone();
        for c in &used {
            let [lo, hi] = ranges[c.0];
            q[c.0] = lo + (hi - lo) * rng.next_f64();
        }
        let mut g = PathGeometry::new(paths);
        path_geometry(model, paths, &mut ws, &q, &zero, &mut g);
        samples_q.push(q);
        exact.push(g);
    }
    let mut muscles = Vec::with_capacity(paths.paths.len());
    for (m, path) in paths.paths.iter().enumerate() {
        let n = path.coordinates.len();
        let offset: Vec<f64> = path
            .coordinates
            .iter()
            .map(|c| 0.5 * (ranges[c.0][0] + ranges[c.0][1]))
            .collect();
        let scale: Vec<f64> = path
            .coordinates
            .iter()
            .map(|c| 0.5 * (ranges[c.0][1] - ranges[c.0][0]))
            .collect();
        let mut best: Option<MusclePolynomial> = None;
        for order in 1..=settings.max_order {
            let exponents = monomials(n, order);
            let cols = exponents.len();
            let rows = settings.samples * (1 + n);
            if rows < cols {
                break;
            }
            let mut a = vec![0.0; rows * cols];
            let mut b = vec![0.0; rows];
            for (s, q) in samples_q.iter().enumerate() {
                let x: Vec<f64> = (0..n)
                    .map(|i| (q[path.coordinates[i].0] - offset[i]) / scale[i])
                    .collect();
                let base = s * (1 + n);
                b[base] = exact[s].length[m];
                for k in 0..n {
                    b[base + 1 + k] = exact[s].moment_arm[m][k];
                }
                for (t, e) in exponents.iter().enumerate() {
                    let col = &mut a[t * rows..(t + 1) * rows];
                    col[base] = (0..n).map(|i| x[i].powi(e[i] as i32)).product();
                    for k in 0..n {
                        if e[k] == 0 {
                            continue;
                        }
                        let d: f64 = (0..n)
                            .map(|i| {
                                if i == k {
                                    e[i] as f64 * x[i].powi(e[i] as i32 - 1)
                                } else {
                                    x[i].powi(e[i] as i32)
                                }
                            })
                            .product();
                        col[base + 1 + k] = -d / scale[k];
                    }
                }
            }
            let coefficients = least_squares(&mut a, &mut b, rows, cols);
            let mut poly = MusclePolynomial {
                muscle: path.name.clone(),
                coordinates: path
                    .coordinates
                    .iter()
                    .map(|c| model.coordinates[c.0].name.clone())
                    .collect(),
                offset: offset.clone(),
                scale: scale.clone(),
                order,
                exponents,
                coefficients,
                rms_length_error: 0.0,
                rms_moment_arm_error: 0.0,
                max_length_error: 0.0,
                max_moment_arm_error: 0.0,
                converged: false,
                coordinate_ids: path.coordinates.clone(),
            };
            let (mut sl, mut sm, mut ml, mut mm) = (0.0, 0.0, 0.0_f64, 0.0_f64);
            let mut arms = [0.0; MAX_POLYNOMIAL_COORDINATES];
            for (s, q) in samples_q.iter().enumerate() {
                let l = poly.eval(q, &mut arms);
                let el = l - exact[s].length[m];
                sl += el * el;
                ml = ml.max(el.abs());
                for (a, x) in arms.iter().zip(&exact[s].moment_arm[m]) {
                    let e = a - x;
                    sm += e * e;
                    mm = mm.max(e.abs());
                }
            }
            let ns = settings.samples as f64;
            poly.rms_length_error = (sl / ns).sqrt();
            poly.rms_moment_arm_error = if n > 0 {
                (sm / (ns * n as f64)).sqrt()
            } else {
                0.0
            };
            poly.max_length_error = ml;
            poly.max_moment_arm_error = mm;
            poly.converged = poly.rms_length_error < settings.length_tolerance
                && poly.rms_moment_arm_error < settings.moment_arm_tolerance;
            let done = poly.converged;
            // Without convergence keep the order with the smallest error relative to the
            // tolerances (a higher order is not always better across a path discontinuity).
            let score = |p: &MusclePolynomial| {
                (p.rms_length_error / settings.length_tolerance)
                    .max(p.rms_moment_arm_error / settings.moment_arm_tolerance)
            };
            if done || best.as_ref().is_none_or(|b| score(&poly) < score(b)) {
                best = Some(poly);
            }
            if done {
                break;
            }
        }
        if let Some(p) = best {
            muscles.push(p);
        }
    }
    Ok(PolynomialSet {
        model: model_name.to_string(),
        ranges: used
            .iter()
            .map(|c| {
                (
                    model.coordinates[c.0].name.clone(),
                    ranges[c.0][0],
                    ranges[c.0][1],
                )
            })
            .collect(),
        settings: settings.clone(),
        muscles,
    })
}

impl PolynomialSet {
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("polynomial set serialises")
    }

    /// Parse a set and resolve its coordinate names against `model`. Errors name `origin` and,
    /// for malformed JSON, serde_json's line and column; for a bad entry, the muscle, its index
    /// in `muscles` and the key: a muscle or coordinate the model does not have, arrays whose
    /// lengths disagree with `coordinates`, exponents above `order`, a zero scale. JSON has no
    /// NaN or infinity, and serde_json rejects a number that overflows (`1e999`) as out of
    /// range, with its line and column, so every number read is finite.
    pub fn from_json(text: &str, origin: &str, model: &Model) -> Result<Self, PolynomialError> {
        let mut set: Self = serde_json::from_str(text).map_err(|e| PolynomialError::BadFile {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        for (i, m) in set.muscles.iter_mut().enumerate() {
            m.coordinate_ids = m
                .resolve(model)
                .map_err(|message| PolynomialError::BadFile {
                    path: origin.to_string(),
                    message: format!("`muscles[{i}]` (`{}`): {message}", m.muscle),
                })?;
        }
        Ok(set)
    }

    pub fn read_json(path: &Path, model: &Model) -> Result<Self, PolynomialError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| PolynomialError::Io {
            path: p.clone(),
            source,
        })?;
        Self::from_json(&text, &p, model)
    }

    /// The fit-quality table: one line per muscle (errors in mm).
    pub fn fit_quality_table(&self) -> String {
        let mut s = String::from(
            "muscle,coordinates,order,terms,rms_length_mm,max_length_mm,rms_moment_arm_mm,max_moment_arm_mm,converged\n",
        );
        for m in &self.muscles {
            s += &format!(
                "{},{},{},{},{:.4},{:.4},{:.4},{:.4},{}\n",
                m.muscle,
                m.coordinates.join(" "),
                m.order,
                m.coefficients.len(),
                m.rms_length_error * 1e3,
                m.max_length_error * 1e3,
                m.rms_moment_arm_error * 1e3,
                m.max_moment_arm_error * 1e3,
                m.converged
            );
        }
        s
    }

    /// Lengths, speeds (l̇ = −Σ r_k q̇_k) and moment arms of every muscle from the polynomials, in
    /// the layout of [`PathGeometry`] (`out` from [`PolynomialSet::geometry_buffer`]).
    pub fn geometry(&self, q: &[f64], qdot: &[f64], out: &mut PathGeometry) {
        for (m, p) in self.muscles.iter().enumerate() {
            let arms = &mut out.moment_arm[m];
            out.length[m] = p.eval(q, arms);
            out.speed[m] = -p
                .coordinate_ids
                .iter()
                .zip(arms.iter())
                .map(|(c, r)| r * qdot[c.0])
                .sum::<f64>();
        }
    }

    pub fn geometry_buffer(&self) -> PathGeometry {
        PathGeometry {
            length: vec![0.0; self.muscles.len()],
            speed: vec![0.0; self.muscles.len()],
            moment_arm: self
                .muscles
                .iter()
                .map(|p| vec![0.0; p.coordinates.len()])
                .collect(),
        }
    }
}

/// Time one collocation-point evaluation: every polynomial's length, speed and moment arms, then
/// every muscle's Hill residual (eq. 1.6) with its derivatives with respect to
/// (a, l_MT, v_MT, F̃T, dF̃T/dt) by `Dual<5>`. `muscles[m]` pairs with `set.muscles[m]`.
/// Returns seconds per evaluation averaged over `calls` (for `sprintsim bench`).
pub fn bench_polynomial_muscles(
    model: &Model,
    set: &PolynomialSet,
    muscles: &[crate::muscle::DeGrooteMuscle],
    calls: usize,
) -> f64 {
    use spatial::Dual;
    let q = model.default_q();
    let qdot = vec![0.5; model.nq()];
    let mut g = set.geometry_buffer();
    let mut residuals = vec![Dual::<5>::constant(0.0); muscles.len()];
    let calls = calls.max(1);
    let start = std::time::Instant::now();
    for _ in 0..calls {
        set.geometry(&q, &qdot, &mut g);
        for (m, muscle) in muscles.iter().enumerate().take(set.muscles.len()) {
            residuals[m] = crate::muscle::hill_equilibrium_residual(
                muscle,
                Dual::variable(0.5, 0),
                Dual::variable(g.length[m], 1),
                Dual::variable(g.speed[m], 2),
                Dual::variable(0.5, 3),
                Dual::variable(0.1, 4),
            );
        }
        std::hint::black_box(&residuals);
    }
    start.elapsed().as_secs_f64() / calls as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monomial_count_is_binomial() {
        // C(n + p, p) monomials of total degree ≤ p.
        assert_eq!(monomials(1, 9).len(), 10);
        assert_eq!(monomials(3, 4).len(), 35);
        assert_eq!(monomials(4, 9).len(), 715);
        assert_eq!(monomials(0, 3).len(), 1);
    }

    /// Least squares recovers an exact cubic's coefficients (to 1e-10) from overdetermined data.
    #[test]
    fn least_squares_recovers_cubic() {
        let rows = 30;
        let coef = [0.3, -1.2, 0.7, 2.0];
        let mut a = vec![0.0; rows * 4];
        let mut b = vec![0.0; rows];
        for r in 0..rows {
            let x = -1.0 + 2.0 * r as f64 / (rows - 1) as f64;
            for k in 0..4 {
                a[k * rows + r] = x.powi(k as i32);
            }
            b[r] = (0..4).map(|k| coef[k] * x.powi(k as i32)).sum();
        }
        let c = least_squares(&mut a, &mut b, rows, 4);
        for k in 0..4 {
            assert!((c[k] - coef[k]).abs() < 1e-10, "{c:?}");
        }
    }
}
