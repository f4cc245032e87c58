//! The exact Hessian of the NLP's Lagrangian (`OcpSettings::hessian = Exact`).
//!
//! The Lagrangian `σ f + λᵀ g` is, like the Jacobian, a sum of point-local parts: every output
//! term `coef · (t_f − t₀)^d · v(z)` of a row contributes with the row's multiplier (times its
//! scale) as weight, and linear terms contribute nothing. So per point the Hessian is that of
//! one weighted sum of the point's outputs, `Σₒ wₒ vₒ(z)`, with respect to the point's inputs,
//! plus, for terms multiplied by the duration, the cross terms `w · coef · ∂v/∂zⱼ` between
//! `t_f` and each input (twice that on the diagonal when `zⱼ` is `t_f` itself).
//!
//! Per point Hessians come from reverse sweeps over a tape of dual values
//! ([`spatial::tape`]): one sweep yields `∇²L · S` for a seed matrix `S` of `TAPE_LANES`
//! columns. The pattern is detected once per point kind from sweeps with NaN seeds at random
//! points (as the Jacobian's), symmetrised, and its columns are coloured greedily so that no
//! two columns of one colour share a row; a colour is then one seed column, and each nonzero
//! is read directly from its row in its column's colour. The cost per point is the number of
//! colours over `TAPE_LANES` sweeps, each a small multiple of one dual evaluation.

use super::{eval_point, sparsity_sample, Kind, Transcribed, D};
use crate::problem::OcpFunctions;
use spatial::tape::{self, Rev, TAPE_LANES};
use spatial::Scalar;
use std::cell::RefCell;

// The tape's values are the transcription's duals (`D`).
const _: () = assert!(super::LANES == TAPE_LANES);

/// Flag in a Hessian target: a local off-diagonal entry lands on a global diagonal (the same
/// variable appears twice among a point's inputs), so it counts twice.
const TWICE: u32 = 1 << 31;

/// No seed lane: the input is not seeded in a sweep.
const UNSEEDED: u8 = u8::MAX;

/// One reverse sweep: per input its seed lane (or `UNSEEDED`), and the nonzeros it yields with
/// the lane to read each from.
type Sweep = (Vec<u8>, Vec<(u32, u8)>);

/// One point kind's Hessian pattern and its sweeps.
pub(super) struct KindHessian {
    /// Local lower-triangle nonzeros (row ≥ column, input indices).
    row: Vec<u32>,
    col: Vec<u32>,
    sweeps: Vec<Sweep>,
}

/// The NLP's Hessian: pattern, scatter targets and buffers.
pub(super) struct Hessian {
    kinds: Vec<KindHessian>,
    rows: Vec<u32>,
    cols: Vec<u32>,
    /// Per kind: per point × local nonzero, the index into `rows`/`cols` (maybe `TWICE`).
    targets: Vec<Vec<u32>>,
    /// Per duration-multiplied output term and its Jacobian nonzero, in visiting order.
    duration_targets: Vec<u32>,
    /// Per kind: per point × output, the weight of the output in the Lagrangian.
    weights: Vec<Vec<f64>>,
    /// Per kind: per point × local nonzero, the local Hessian.
    values: Vec<Vec<f64>>,
}

thread_local! {
    static ADJOINTS: RefCell<Vec<D>> = const { RefCell::new(Vec::new()) };
}

/// Evaluates the weighted outputs of one point on the tape with inputs `z` seeded by `seed`
/// (per input: lane value to place), sweeps back, and calls `read` with the adjoints of the
/// inputs' nodes.
fn sweep<F: OcpFunctions>(
    tr: &Transcribed<'_, F>,
    kind: &Kind,
    pt: usize,
    z: &[f64],
    seed: impl Fn(usize, &mut D),
    weights: impl Fn(usize) -> f64,
    mut read: impl FnMut(&[u32], &[D]),
) {
    tape::clear();
    let inputs: Vec<Rev> = z
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let mut d = D::constant(v);
            seed(i, &mut d);
            tape::input(d)
        })
        .collect();
    let mut out = vec![Rev::default(); kind.n_out];
    eval_point(
        tr.functions,
        &tr.dims,
        kind.func,
        &kind.blocks,
        kind.tau[pt],
        &inputs,
        &mut out,
    );
    let weighted: Vec<(Rev, f64)> = out
        .iter()
        .enumerate()
        .filter_map(|(o, &v)| {
            let w = weights(o);
            (w != 0.0).then_some((v, w))
        })
        .collect();
    let nodes: Vec<u32> = inputs.iter().map(|r| r.node()).collect();
    ADJOINTS.with(|a| {
        let mut adj = a.borrow_mut();
        tape::adjoints(&weighted, &mut adj);
        read(&nodes, &adj);
    });
}

/// Greedy colouring of the columns of a symmetric pattern (`adjacent[c]`: the rows of column
/// `c`), largest first, so that no two columns of one colour share a row.
fn colour(adjacent: &[Vec<u32>]) -> Vec<usize> {
    let n = adjacent.len();
    let mut order: Vec<usize> = (0..n).filter(|&c| !adjacent[c].is_empty()).collect();
    let reach: Vec<usize> = (0..n)
        .map(|c| {
            adjacent[c]
                .iter()
                .map(|&r| adjacent[r as usize].len())
                .sum()
        })
        .collect();
    order.sort_by(|&a, &b| reach[b].cmp(&reach[a]).then(a.cmp(&b)));
    let mut colour = vec![usize::MAX; n];
    let mut forbidden: Vec<usize> = Vec::new();
    for &c in &order {
        forbidden.clear();
        for &r in &adjacent[c] {
            for &c2 in &adjacent[r as usize] {
                if colour[c2 as usize] != usize::MAX {
                    forbidden.push(colour[c2 as usize]);
                }
            }
        }
        forbidden.sort_unstable();
        forbidden.dedup();
        colour[c] = forbidden
            .iter()
            .enumerate()
            .find(|&(k, &f)| k != f)
            .map_or(forbidden.len(), |(k, _)| k);
    }
    colour
}

impl<F: OcpFunctions> Transcribed<'_, F> {
    /// Detects every kind's Hessian pattern at the points the Jacobian's was detected from,
    /// colours it, and lays out the NLP's lower-triangle pattern and scatter targets.
    pub(super) fn build_hessian(&mut self, xl: &[f64], xu: &[f64], x0: &[f64]) {
        let mut rng = super::SplitMix(0x4E55_1A11);
        let samples = self.settings.sparsity_samples;
        let mut kinds = Vec::with_capacity(self.kinds.len());
        for kind in &self.kinds {
            let n_in = kind.n_in;
            let mut nonzero = vec![false; n_in * n_in];
            for sample in 0..samples {
                let (pt, z) =
                    sparsity_sample(kind, sample, samples, &mut rng, (xl, xu, x0), &self.range);
                for chunk in 0..n_in.div_ceil(TAPE_LANES) {
                    // NaN seeds survive multiplication by zero (see `detect_sparsity`).
                    let seed = |i: usize, d: &mut D| {
                        if i / TAPE_LANES == chunk {
                            d.eps[i % TAPE_LANES] = f64::NAN;
                        }
                    };
                    sweep(
                        self,
                        kind,
                        pt,
                        &z,
                        seed,
                        |_| 1.0,
                        |nodes, adj| {
                            for (i, &node) in nodes.iter().enumerate() {
                                let a = &adj[node as usize];
                                for lane in 0..TAPE_LANES {
                                    let j = chunk * TAPE_LANES + lane;
                                    if j < n_in && a.eps[lane] != 0.0 {
                                        nonzero[i * n_in + j] = true;
                                        nonzero[j * n_in + i] = true;
                                    }
                                }
                            }
                        },
                    );
                }
            }
            let adjacent: Vec<Vec<u32>> = (0..n_in)
                .map(|c| {
                    (0..n_in)
                        .filter(|&r| nonzero[r * n_in + c])
                        .map(|r| r as u32)
                        .collect()
                })
                .collect();
            let colours = colour(&adjacent);
            let n_colours = colours
                .iter()
                .filter(|&&c| c != usize::MAX)
                .map(|&c| c + 1)
                .max()
                .unwrap_or(0);
            let mut sweeps: Vec<Sweep> =
                vec![(vec![UNSEEDED; n_in], vec![]); n_colours.div_ceil(TAPE_LANES)];
            for (c, &k) in colours.iter().enumerate() {
                if k != usize::MAX {
                    sweeps[k / TAPE_LANES].0[c] = (k % TAPE_LANES) as u8;
                }
            }
            let (mut row, mut col) = (Vec::new(), Vec::new());
            for r in 0..n_in {
                for c in 0..=r {
                    if nonzero[r * n_in + c] {
                        let k = colours[c];
                        sweeps[k / TAPE_LANES]
                            .1
                            .push((row.len() as u32, (k % TAPE_LANES) as u8));
                        row.push(r as u32);
                        col.push(c as u32);
                    }
                }
            }
            kinds.push(KindHessian { row, col, sweeps });
        }

        // The NLP pattern: every point's entries, then t_f against the inputs of every output
        // multiplied by the duration.
        let key = |a: u32, b: u32| -> u64 {
            let (r, c) = if a >= b { (a, b) } else { (b, a) };
            (u64::from(r) << 32) | u64::from(c)
        };
        let mut keys: Vec<u64> = Vec::new();
        for (kind, kh) in self.kinds.iter().zip(&kinds) {
            for pt in 0..kind.num_points() {
                let inputs = &kind.inputs[pt * kind.n_in..(pt + 1) * kind.n_in];
                for (&r, &c) in kh.row.iter().zip(&kh.col) {
                    keys.push(key(inputs[r as usize], inputs[c as usize]));
                }
            }
        }
        let duration_pairs: Vec<u64> = match self.layout.tf_var {
            Some(tf) => self
                .outs
                .iter()
                .filter(|t| t.duration)
                .flat_map(|t| {
                    let k = &self.kinds[t.kind as usize];
                    let (a, b) = (
                        k.row_start[t.out as usize] as usize,
                        k.row_start[t.out as usize + 1] as usize,
                    );
                    let base = t.point as usize * k.n_in;
                    (a..b).map(move |nz| key(tf, k.inputs[base + k.nz_col[nz] as usize]))
                })
                .collect(),
            None => vec![],
        };
        keys.extend_from_slice(&duration_pairs);
        keys.sort_unstable();
        keys.dedup();
        let find = |k: u64| keys.binary_search(&k).map_or(0, |i| i as u32);
        let targets = self
            .kinds
            .iter()
            .zip(&kinds)
            .map(|(kind, kh)| {
                let mut t = Vec::with_capacity(kind.num_points() * kh.row.len());
                for pt in 0..kind.num_points() {
                    let inputs = &kind.inputs[pt * kind.n_in..(pt + 1) * kind.n_in];
                    for (&r, &c) in kh.row.iter().zip(&kh.col) {
                        let (a, b) = (inputs[r as usize], inputs[c as usize]);
                        let twice = if a == b && r != c { TWICE } else { 0 };
                        t.push(find(key(a, b)) | twice);
                    }
                }
                t
            })
            .collect();
        let duration_targets = duration_pairs
            .iter()
            .map(|&k| {
                let twice = if k >> 32 == k & 0xFFFF_FFFF { TWICE } else { 0 };
                find(k) | twice
            })
            .collect();
        let rows = keys.iter().map(|&k| (k >> 32) as u32).collect();
        let cols = keys.iter().map(|&k| (k & 0xFFFF_FFFF) as u32).collect();
        let weights = self
            .kinds
            .iter()
            .map(|k| vec![0.0; k.num_points() * k.n_out])
            .collect();
        let values = self
            .kinds
            .iter()
            .zip(&kinds)
            .map(|(k, kh)| vec![0.0; k.num_points() * kh.row.len()])
            .collect();
        self.hessian = Some(Hessian {
            kinds,
            rows,
            cols,
            targets,
            duration_targets,
            weights,
            values,
        });
    }

    pub(super) fn hessian_pattern(&self) -> Option<(&[u32], &[u32])> {
        self.hessian
            .as_ref()
            .map(|h| (h.rows.as_slice(), h.cols.as_slice()))
    }

    /// Per point kind, the exact Hessian's local lower-triangle nonzeros and reverse sweeps
    /// (empty with the limited-memory Hessian), for reports and benchmarks.
    pub fn hessian_point_structure(&self) -> Vec<(usize, usize)> {
        self.hessian.as_ref().map_or(vec![], |h| {
            h.kinds
                .iter()
                .map(|k| (k.row.len(), k.sweeps.len()))
                .collect()
        })
    }

    /// The scaled Hessian of `obj_factor · f + λᵀ g` at the scaled point `x` into `out`.
    pub(super) fn evaluate_hessian(
        &mut self,
        x: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        out: &mut [f64],
    ) -> bool {
        // The duration cross terms need the point Jacobians at x.
        if !self.ensure_jacobian(x) {
            return false;
        }
        let start = std::time::Instant::now();
        self.set_physical(x);
        let Some(mut h) = self.hessian.take() else {
            return false;
        };
        let m = self.layout.rows.len();
        let dur = self.duration();
        let row_weight = |r: usize| {
            if r < m {
                lambda[r] * self.row_scale[r]
            } else {
                obj_factor * self.objective_scale
            }
        };
        for w in &mut h.weights {
            w.fill(0.0);
        }
        for t in &self.outs {
            let k = &self.kinds[t.kind as usize];
            let c = if t.duration { t.coef * dur } else { t.coef };
            h.weights[t.kind as usize][t.point as usize * k.n_out + t.out as usize] +=
                row_weight(t.row as usize) * c;
        }
        let ok = {
            let this = &*self;
            let (hk, weights, values) = (&h.kinds, &h.weights, &mut h.values);
            this.pool.install(|| {
                use rayon::prelude::*;
                let mut ok = true;
                for (ki, kind) in this.kinds.iter().enumerate() {
                    let kh = &hk[ki];
                    let nnz = kh.row.len();
                    if nnz == 0 {
                        continue;
                    }
                    let (n_in, n_out) = (kind.n_in, kind.n_out);
                    let w = &weights[ki];
                    ok &= values[ki]
                        .par_chunks_mut(nnz)
                        .enumerate()
                        .map(|(pt, hv)| {
                            let z: Vec<f64> = (0..n_in)
                                .map(|i| this.x_phys[kind.inputs[pt * n_in + i] as usize])
                                .collect();
                            let wp = &w[pt * n_out..(pt + 1) * n_out];
                            for (lane_of, yields) in &kh.sweeps {
                                let seed = |i: usize, d: &mut D| {
                                    if lane_of[i] != UNSEEDED {
                                        d.eps[lane_of[i] as usize] = 1.0;
                                    }
                                };
                                sweep(
                                    this,
                                    kind,
                                    pt,
                                    &z,
                                    seed,
                                    |o| wp[o],
                                    |nodes, adj| {
                                        for &(nz, lane) in yields {
                                            let r = kh.row[nz as usize] as usize;
                                            hv[nz as usize] =
                                                adj[nodes[r] as usize].eps[lane as usize];
                                        }
                                    },
                                );
                            }
                            hv.iter().all(|v| v.is_finite())
                        })
                        .reduce(|| true, |a, b| a && b);
                }
                ok
            })
        };
        if ok {
            out.fill(0.0);
            let add = |out: &mut [f64], target: u32, v: f64| {
                let (i, f) = if target & TWICE != 0 {
                    ((target & !TWICE) as usize, 2.0)
                } else {
                    (target as usize, 1.0)
                };
                out[i] += f * v;
            };
            for (ki, t) in h.targets.iter().enumerate() {
                for (&target, &v) in t.iter().zip(&h.values[ki]) {
                    add(out, target, v);
                }
            }
            let mut it = h.duration_targets.iter();
            for t in self.outs.iter().filter(|t| t.duration) {
                if self.layout.tf_var.is_none() {
                    break;
                }
                let k = &self.kinds[t.kind as usize];
                let (a, b) = (
                    k.row_start[t.out as usize] as usize,
                    k.row_start[t.out as usize + 1] as usize,
                );
                let wc = row_weight(t.row as usize) * t.coef;
                let jac = &self.buffers.jac[t.kind as usize][t.point as usize * k.nnz()..];
                for nz in a..b {
                    if let Some(&target) = it.next() {
                        add(out, target, wc * jac[nz]);
                    }
                }
            }
            for (k, v) in out.iter_mut().enumerate() {
                *v *= self.range[h.rows[k] as usize] * self.range[h.cols[k] as usize];
            }
        }
        self.hessian = Some(h);
        self.timing.hessian_s += start.elapsed().as_secs_f64();
        self.timing.hessian_evaluations += 1;
        ok
    }
}

/// The result of [`Transcribed::check_hessian_along`].
#[derive(Clone, Debug)]
pub struct HessianCheck {
    /// Largest |(H d)ᵢ − fdᵢ| over the variables.
    pub worst_error: f64,
    /// Largest |fdᵢ|, the scale to judge it by.
    pub largest: f64,
    /// The variable where the worst error is.
    pub variable: String,
    pub exact: f64,
    pub finite_difference: f64,
}

impl<F: OcpFunctions> Transcribed<'_, F> {
    /// Compares the exact Hessian of `sigma · f + λᵀ g` at the scaled point `x` along the
    /// direction `d` with central differences of the Lagrangian's gradient, step `h`:
    /// `(∇L(x + h d) − ∇L(x − h d)) / 2h`. `None` if an evaluation fails or there is no
    /// exact Hessian.
    pub fn check_hessian_along(
        &mut self,
        x: &[f64],
        sigma: f64,
        lambda: &[f64],
        d: &[f64],
        h: f64,
    ) -> Option<HessianCheck> {
        use crate::nlp::Nlp;
        let n = self.layout.vars.len();
        let (hr, hc) = {
            let (r, c) = self.hessian_pattern()?;
            (r.to_vec(), c.to_vec())
        };
        let mut hv = vec![0.0; hr.len()];
        if !self.evaluate_hessian(x, sigma, lambda, &mut hv) {
            return None;
        }
        let mut hd = vec![0.0; n];
        for k in 0..hr.len() {
            let (r, c) = (hr[k] as usize, hc[k] as usize);
            hd[r] += hv[k] * d[c];
            if r != c {
                hd[c] += hv[k] * d[r];
            }
        }
        let (jr, jc) = (self.jac_rows.clone(), self.jac_cols.clone());
        let gradient = |tr: &mut Self, s: f64| -> Option<Vec<f64>> {
            let xs: Vec<f64> = x.iter().zip(d).map(|(a, b)| a + s * b).collect();
            let mut g = vec![0.0; n];
            let mut jv = vec![0.0; jr.len()];
            if !(tr.eval_grad_f(&xs, &mut g) && tr.eval_jac_g(&xs, &mut jv)) {
                return None;
            }
            g.iter_mut().for_each(|v| *v *= sigma);
            for k in 0..jr.len() {
                g[jc[k] as usize] += lambda[jr[k] as usize] * jv[k];
            }
            Some(g)
        };
        let (gp, gm) = (gradient(self, h)?, gradient(self, -h)?);
        let mut check = HessianCheck {
            worst_error: 0.0,
            largest: 0.0,
            variable: String::new(),
            exact: 0.0,
            finite_difference: 0.0,
        };
        let mut at = 0;
        for j in 0..n {
            let fd = (gp[j] - gm[j]) / (2.0 * h);
            check.largest = check.largest.max(fd.abs());
            let e = (hd[j] - fd).abs();
            if e > check.worst_error {
                (check.worst_error, check.exact, check.finite_difference, at) = (e, hd[j], fd, j);
            }
        }
        check.variable = self.variable_name(at);
        Some(check)
    }
}

impl<F: OcpFunctions> Transcribed<'_, F> {
    /// [`Transcribed::check_hessian_along`] (step 1e-6) along `directions` random directions,
    /// at a point within `noise` (scaled units, clamped to the bounds) of the starting point,
    /// with random multipliers in [−1, 1] and σ = 0.5, all from a fixed xorshift sequence
    /// seeded by `seed`. Returns the check with the largest relative error.
    pub fn check_hessian_near_start(
        &mut self,
        noise: f64,
        directions: usize,
        seed: u64,
    ) -> Option<HessianCheck> {
        let mut state = seed | 1;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        let (xl, xu) = (self.xl.clone(), self.xu.clone());
        let x: Vec<f64> = (0..xl.len())
            .map(|j| (self.x0_scaled[j] + noise * next()).clamp(xl[j], xu[j]))
            .collect();
        let lambda: Vec<f64> = (0..self.layout.rows.len()).map(|_| next()).collect();
        let mut worst: Option<HessianCheck> = None;
        for _ in 0..directions {
            let d: Vec<f64> = (0..xl.len())
                .map(|j| if xl[j] == xu[j] { 0.0 } else { next() })
                .collect();
            let c = self.check_hessian_along(&x, 0.5, &lambda, &d, 1e-6)?;
            let ratio = |c: &HessianCheck| c.worst_error / c.largest.max(f64::MIN_POSITIVE);
            if worst.as_ref().is_none_or(|w| ratio(&c) > ratio(w)) {
                worst = Some(c);
            }
        }
        worst
    }
}
