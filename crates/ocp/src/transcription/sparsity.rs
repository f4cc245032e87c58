//! Sparsity of the per-point Jacobians, detected by sampling dual Jacobians at random points
//! and coloured so that one dual pass yields a colour group's columns; then the NLP Jacobian's
//! pattern and the scatter targets of every contribution.
//!
//! The NLP's functions are sums of point-local outputs (one per collocation point or endpoint)
//! times constants or (t_f − t₀), plus constant linear terms, so the Jacobian is assembled from
//! per-point Jacobians. Columns are coloured greedily, largest first, so no two in a group
//! share a row; each user function is coloured on its own, so a dense integrand row does not
//! multiply the passes over the expensive dynamics.

use super::evaluation::eval_point;
use super::layout::Kind;
use super::{Transcribed, D, LANES};
use crate::problem::OcpFunctions;
use std::collections::HashMap;

/// SplitMix64: a tiny deterministic generator for sparsity sampling.
pub(super) struct SplitMix(pub(super) u64);
impl SplitMix {
    pub(super) fn next_unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Sample `sample` of `samples` for sparsity detection: a point of the kind spread over its
/// points, and its inputs drawn uniformly in their bounds `(xl, xu)`, or within `range` of the
/// guess `x0` when unbounded.
pub(super) fn sparsity_sample(
    kind: &Kind,
    sample: usize,
    samples: usize,
    rng: &mut SplitMix,
    (xl, xu, x0): (&[f64], &[f64], &[f64]),
    range: &[f64],
) -> (usize, Vec<f64>) {
    let npts = kind.num_points();
    let pt = if samples == 1 {
        npts / 2
    } else {
        sample * (npts - 1) / (samples - 1)
    };
    let n_in = kind.n_in;
    let vals = (0..n_in)
        .map(|i| {
            let j = kind.inputs[pt * n_in + i] as usize;
            let r = rng.next_unit();
            if xl[j].is_finite() && xu[j].is_finite() {
                xl[j] + r * (xu[j] - xl[j])
            } else {
                x0[j] + (2.0 * r - 1.0) * range[j]
            }
        })
        .collect();
    (pt, vals)
}

impl<F: OcpFunctions> Transcribed<'_, F> {
    /// Dense dual Jacobians of each kind at `sparsity_samples` random points (inputs drawn in
    /// the variables' bounds, or around the guess when unbounded); a nonzero anywhere is a
    /// structural nonzero. The derivative lanes are seeded with NaN rather than 1: NaN survives
    /// multiplication by zero, so a dependence whose derivative happens to vanish at the sample
    /// (a contact force that underflows to exactly 0 far above the ground, a saturated smooth
    /// step) is still seen; only value-based branches can hide one. Then greedy column
    /// colouring.
    pub(super) fn detect_sparsity(&mut self, xl: &[f64], xu: &[f64], x0: &[f64]) {
        let mut rng = SplitMix(0x5EED);
        let dims = &self.dims;
        for kind in &mut self.kinds {
            let (n_in, n_out) = (kind.n_in, kind.n_out);
            let mut nonzero = vec![false; n_in * n_out];
            let mut z = vec![D::default(); n_in];
            let mut out = vec![D::default(); n_out];
            for sample in 0..self.settings.sparsity_samples {
                let (pt, vals) = sparsity_sample(
                    kind,
                    sample,
                    self.settings.sparsity_samples,
                    &mut rng,
                    (xl, xu, x0),
                    &self.range,
                );
                for chunk in 0..n_in.div_ceil(LANES) {
                    for (i, zi) in z.iter_mut().enumerate() {
                        *zi = D::constant(vals[i]);
                        if i / LANES == chunk {
                            zi.eps[i % LANES] = f64::NAN;
                        }
                    }
                    eval_point(
                        self.functions,
                        dims,
                        kind.func,
                        &kind.blocks,
                        kind.tau[pt],
                        &z,
                        &mut out,
                    );
                    for (o, od) in out.iter().enumerate() {
                        for lane in 0..LANES {
                            let col = chunk * LANES + lane;
                            // NaN compares unequal to 0: a propagated seed is a nonzero.
                            if col < n_in && od.eps[lane] != 0.0 {
                                nonzero[o * n_in + col] = true;
                            }
                        }
                    }
                }
            }
            // Sorted by (row, col); colour columns.
            let mut row_start = vec![0u32];
            let mut col_rows: Vec<Vec<u32>> = vec![vec![]; n_in];
            for o in 0..n_out {
                for c in 0..n_in {
                    if nonzero[o * n_in + c] {
                        kind.nz_row.push(o as u32);
                        kind.nz_col.push(c as u32);
                        col_rows[c].push(o as u32);
                    }
                }
                row_start.push(kind.nz_row.len() as u32);
            }
            kind.row_start = row_start;
            colour_columns(kind, &col_rows);
        }
    }

    /// The NLP Jacobian pattern (deduplicated) and the scatter targets of every contribution,
    /// in the order [`Self::assemble_jacobian`] visits them.
    pub(super) fn build_structure(&mut self) {
        let m = self.layout.rows.len() as u32;
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for l in &self.lins {
            pairs.push((l.row, l.var));
        }
        for t in &self.outs {
            let k = &self.kinds[t.kind as usize];
            let base = t.point as usize * k.n_in;
            let (a, b) = (
                k.row_start[t.out as usize] as usize,
                k.row_start[t.out as usize + 1] as usize,
            );
            for nz in a..b {
                pairs.push((t.row, k.inputs[base + k.nz_col[nz] as usize]));
            }
            if t.duration {
                if let Some(tf) = self.layout.tf_var {
                    pairs.push((t.row, tf));
                }
            }
        }
        let mut index: HashMap<(u32, u32), u32> = HashMap::new();
        let n = self.layout.vars.len() as u32;
        for &(r, c) in &pairs {
            if r < m && !index.contains_key(&(r, c)) {
                index.insert((r, c), self.jac_rows.len() as u32);
                self.jac_rows.push(r);
                self.jac_cols.push(c);
            }
        }
        let nnz = self.jac_rows.len() as u32;
        self.targets = pairs
            .iter()
            .map(|&(r, c)| if r < m { index[&(r, c)] } else { nnz + c })
            .collect();
        self.jac_all = vec![0.0; (nnz + n) as usize];
    }
}

/// Colours `kind`'s columns block by block (`col_rows`: the rows of each column) and lays out
/// its dual passes: a pass seeds up to `LANES` colours, and each nonzero is read from its
/// column's lane.
fn colour_columns(kind: &mut Kind, col_rows: &[Vec<u32>]) {
    let n_in = kind.n_in;
    // Greedy colouring per block, columns in largest-first order (most row-sharing
    // neighbours first), which comes close to the max-row-length lower bound here.
    kind.nz_lane = vec![0; kind.nz_row.len()];
    for (bi, &(_, start, len)) in kind.blocks.clone().iter().enumerate() {
        let in_block = |r: u32| (start..start + len).contains(&(r as usize));
        let rows_of = |c: usize| col_rows[c].iter().copied().filter(|&r| in_block(r));
        let reach: Vec<usize> = (0..n_in)
            .map(|c| {
                rows_of(c)
                    .map(|r| (kind.row_start[r as usize + 1] - kind.row_start[r as usize]) as usize)
                    .sum()
            })
            .collect();
        let mut order: Vec<usize> = (0..n_in).filter(|&c| reach[c] > 0).collect();
        order.sort_by(|&a, &b| reach[b].cmp(&reach[a]).then(a.cmp(&b)));
        let mut colour = vec![usize::MAX; n_in];
        let mut forbidden: Vec<usize> = Vec::new();
        for &c in &order {
            forbidden.clear();
            for r in rows_of(c) {
                let (a, b) = (
                    kind.row_start[r as usize] as usize,
                    kind.row_start[r as usize + 1] as usize,
                );
                for &c2 in &kind.nz_col[a..b] {
                    let col2 = colour[c2 as usize];
                    if col2 != usize::MAX {
                        forbidden.push(col2);
                    }
                }
            }
            forbidden.sort_unstable();
            let mut k = 0;
            for &f in &forbidden {
                if f == k {
                    k += 1;
                } else if f > k {
                    break;
                }
            }
            colour[c] = k;
        }
        let n_colours = colour
            .iter()
            .filter(|&&c| c != usize::MAX)
            .map(|&c| c + 1)
            .max()
            .unwrap_or(0);
        let first = kind.passes.len();
        kind.passes
            .extend((0..n_colours.div_ceil(LANES)).map(|_| (bi, vec![], vec![])));
        for (c, &col) in colour.iter().enumerate() {
            if col != usize::MAX {
                kind.passes[first + col / LANES]
                    .1
                    .push((c as u32, (col % LANES) as u8));
            }
        }
        let (a, b) = (
            kind.row_start[start] as usize,
            kind.row_start[start + len] as usize,
        );
        for nz in a..b {
            let col = colour[kind.nz_col[nz] as usize];
            kind.nz_lane[nz] = (col % LANES) as u8;
            kind.passes[first + col / LANES].2.push(nz as u32);
        }
    }
}
