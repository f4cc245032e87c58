//! Evaluation of the NLP's functions: every point's user functions, in f64 or in forward-mode
//! `Dual<LANES>` passes over its colour groups, evaluated in parallel into fixed slots; then the
//! rows, the objective and the Jacobian assembled from them in a fixed order, so the results do
//! not depend on the thread count. The values and Jacobian of the last point are cached, and
//! the best iterate is tracked.

use super::layout::{Dims, Kind, KindFn};
use super::{Transcribed, D};
use crate::nlp::Nlp;
use crate::problem::{DynamicsForm, Endpoints, OcpFunctions, Point};
use crate::OcpError;
use spatial::Scalar;
use std::sync::Mutex;
use std::time::Instant;

/// Per-thread scratch: inputs and outputs in f64 and dual form.
pub(super) struct Workspace {
    pub(super) z: Vec<f64>,
    pub(super) zd: Vec<D>,
    pub(super) out: Vec<f64>,
    pub(super) outd: Vec<D>,
}

/// Point results in fixed slots (per kind: values, Jacobian nonzeros, a finite flag).
pub(super) struct Buffers {
    pub(super) vals: Vec<Vec<f64>>,
    pub(super) jac: Vec<Vec<f64>>,
    pub(super) finite: Vec<Vec<bool>>,
}

/// A user function evaluated on its own (each has its own colouring, so a dense integrand row
/// does not multiply the dual passes of the dynamics).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Block {
    Dynamics,
    Integrand,
    Path,
    Mayer,
    Boundary,
}

/// The blocks of a kind with their output ranges (start, length); empty blocks omitted.
pub(super) fn blocks(d: &Dims, func: KindFn) -> Vec<(Block, usize, usize)> {
    let mut v = Vec::new();
    let mut push = |b: Block, len: usize| {
        let start = v.iter().map(|(_, _, l): &(Block, usize, usize)| l).sum();
        if len > 0 {
            v.push((b, start, len));
        }
    };
    match func {
        KindFn::Node { dynamics, path } => {
            if dynamics {
                push(Block::Dynamics, d.nx + if d.implicit { d.nres } else { 0 });
                push(Block::Integrand, d.nl);
            }
            if path {
                push(Block::Path, d.nc);
            }
        }
        KindFn::Endpoints => {
            push(Block::Mayer, d.nm);
            push(Block::Boundary, d.nb);
        }
    }
    v
}

/// Evaluates one block of a point with inputs `z` into `out` (the block's rows), NaN-prefilled
/// so an unwritten row is reported.
pub(super) fn eval_block<T: Scalar, F: OcpFunctions>(
    f: &F,
    d: &Dims,
    func: KindFn,
    block: Block,
    tau: f64,
    z: &[T],
    out: &mut [T],
) {
    for o in out.iter_mut() {
        *o = T::from_f64(f64::NAN);
    }
    let nx = d.nx;
    match func {
        KindFn::Node { dynamics, .. } => {
            let x = &z[..nx];
            let u = &z[nx..nx + d.nu];
            let mut k = nx + d.nu;
            let xd: &[T] = if dynamics && d.implicit {
                k += d.implicit_states.len();
                &z[nx + d.nu..k]
            } else {
                &[]
            };
            let p = &z[k..k + d.np];
            let tf = if d.tf_free {
                z[k + d.np]
            } else {
                T::from_f64(d.tf_fixed)
            };
            let t = (tf - d.t0) * tau + d.t0;
            match block {
                Block::Dynamics if d.implicit => {
                    // F = ẋ: the variables for implicit states, `explicit_dynamics` for the rest
                    // (their slots stay NaN until written); the residuals then see all of ẋ.
                    let (xdot, residuals) = out.split_at_mut(nx);
                    for (k, &s) in d.implicit_states.iter().enumerate() {
                        xdot[s] = xd[k];
                    }
                    if d.implicit_states.len() < nx {
                        f.explicit_dynamics(
                            &Point {
                                t,
                                tau,
                                x,
                                xdot: &[],
                                u,
                                p,
                            },
                            xdot,
                        );
                    }
                    f.dynamics(
                        &Point {
                            t,
                            tau,
                            x,
                            xdot,
                            u,
                            p,
                        },
                        residuals,
                    );
                }
                Block::Dynamics => f.dynamics(
                    &Point {
                        t,
                        tau,
                        x,
                        xdot: &[],
                        u,
                        p,
                    },
                    out,
                ),
                Block::Integrand => f.integrand(
                    &Point {
                        t,
                        tau,
                        x,
                        xdot: &[],
                        u,
                        p,
                    },
                    out,
                ),
                Block::Path => f.path(
                    &Point {
                        t,
                        tau,
                        x,
                        xdot: &[],
                        u,
                        p,
                    },
                    out,
                ),
                Block::Mayer | Block::Boundary => {}
            }
        }
        KindFn::Endpoints => {
            let nu = d.nu;
            let p0 = 2 * nx + 2 * nu;
            let tf = if d.tf_free {
                z[p0 + d.np]
            } else {
                T::from_f64(d.tf_fixed)
            };
            let ends = Endpoints {
                t0: T::from_f64(d.t0),
                tf,
                x0: &z[..nx],
                xf: &z[nx..2 * nx],
                u0: &z[2 * nx..2 * nx + nu],
                uf: &z[2 * nx + nu..p0],
                p: &z[p0..p0 + d.np],
            };
            match block {
                Block::Mayer => f.mayer(&ends, out),
                Block::Boundary => f.boundary(&ends, out),
                _ => {}
            }
        }
    }
}

/// Evaluates every block of a point.
pub(super) fn eval_point<T: Scalar, F: OcpFunctions>(
    f: &F,
    d: &Dims,
    func: KindFn,
    blocks: &[(Block, usize, usize)],
    tau: f64,
    z: &[T],
    out: &mut [T],
) {
    for &(b, start, len) in blocks {
        eval_block(f, d, func, b, tau, z, &mut out[start..start + len]);
    }
}

/// Inputs and outputs per point of a kind.
pub(super) fn kind_sizes(d: &Dims, func: KindFn) -> (usize, usize) {
    let tf = usize::from(d.tf_free);
    match func {
        KindFn::Node { dynamics, path } => {
            let xd = if dynamics && d.implicit {
                d.implicit_states.len()
            } else {
                0
            };
            let dyn_out = if dynamics {
                d.nx + if d.implicit { d.nres } else { 0 } + d.nl
            } else {
                0
            };
            let path_out = if path { d.nc } else { 0 };
            (d.nx + d.nu + xd + d.np + tf, dyn_out + path_out)
        }
        KindFn::Endpoints => (2 * d.nx + 2 * d.nu + d.np + tf, d.nm + d.nb),
    }
}

/// The thread pool for point evaluation (`threads`, 0: one per core) and one workspace per
/// thread, plus one for the calling thread, sized for the largest kind.
pub(super) fn workers(
    threads: usize,
    kinds: &[Kind],
) -> Result<(rayon::ThreadPool, Vec<Mutex<Workspace>>), OcpError> {
    let threads = if threads == 0 {
        std::thread::available_parallelism()
            .map(|v| v.get())
            .unwrap_or(1)
    } else {
        threads
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| OcpError::BadSettings(format!("cannot start {threads} threads: {e}")))?;
    let max_in = kinds.iter().map(|k| k.n_in).max().unwrap_or(0);
    let max_out = kinds.iter().map(|k| k.n_out).max().unwrap_or(0);
    let workspaces = (0..=threads)
        .map(|_| {
            Mutex::new(Workspace {
                z: vec![0.0; max_in],
                zd: vec![D::default(); max_in],
                out: vec![0.0; max_out],
                outd: vec![D::default(); max_out],
            })
        })
        .collect();
    Ok((pool, workspaces))
}

impl<'f, F: OcpFunctions> Transcribed<'f, F> {
    /// The fixed result slots of every point (values, Jacobian nonzeros, finite flag), sized
    /// from the detected sparsity.
    pub(super) fn allocate_buffers(&mut self) {
        self.buffers = Buffers {
            vals: self
                .kinds
                .iter()
                .map(|k| vec![0.0; k.num_points() * k.n_out])
                .collect(),
            jac: self
                .kinds
                .iter()
                .map(|k| vec![0.0; k.num_points() * k.nnz()])
                .collect(),
            finite: self
                .kinds
                .iter()
                .map(|k| vec![true; k.num_points()])
                .collect(),
        };
    }

    /// The phase's duration t_f − t₀ at the current physical point.
    pub(super) fn duration(&self) -> f64 {
        let tf = match self.layout.tf_var {
            Some(j) => self.x_phys[j as usize],
            None => self.dims.tf_fixed,
        };
        tf - self.dims.t0
    }

    /// Evaluates every point (values, and Jacobians if `derivatives`) in parallel into the
    /// fixed slots of `buffers`. Returns false if any output is non-finite.
    pub(super) fn evaluate_points(&mut self, derivatives: bool) -> bool {
        let f = self.functions;
        let dims = &self.dims;
        let kinds = &self.kinds;
        let workspaces = &self.workspaces;
        let x = &self.x_phys;
        let buffers = &mut self.buffers;
        self.pool.install(|| {
            use rayon::prelude::*;
            for (ki, kind) in kinds.iter().enumerate() {
                let (n_in, n_out, nnz) = (kind.n_in, kind.n_out, kind.nnz());
                let vals = &mut buffers.vals[ki];
                let jac = &mut buffers.jac[ki];
                let finite = &mut buffers.finite[ki];
                let task = |pt: usize, v: &mut [f64], jv: &mut [f64], ok: &mut bool| {
                    let slot = rayon::current_thread_index()
                        .unwrap_or(0)
                        .min(workspaces.len() - 1);
                    let mut guard = workspaces[slot].lock().unwrap_or_else(|e| e.into_inner());
                    let ws = &mut *guard;
                    for i in 0..n_in {
                        ws.z[i] = x[kind.inputs[pt * n_in + i] as usize];
                    }
                    let tau = kind.tau[pt];
                    let mut fin = true;
                    if derivatives {
                        let mut done = [false; 8];
                        for (bi, seeds, nzs) in &kind.passes {
                            let (_, start, len) = kind.blocks[*bi];
                            for i in 0..n_in {
                                ws.zd[i] = D::constant(ws.z[i]);
                            }
                            for &(c, lane) in seeds {
                                ws.zd[c as usize].eps[lane as usize] = 1.0;
                            }
                            let block = kind.blocks[*bi].0;
                            eval_block(
                                f,
                                dims,
                                kind.func,
                                block,
                                tau,
                                &ws.zd[..n_in],
                                &mut ws.outd[start..start + len],
                            );
                            if !done[*bi] {
                                done[*bi] = true;
                                for o in start..start + len {
                                    v[o] = ws.outd[o].re;
                                }
                            }
                            for &nz in nzs {
                                let nz = nz as usize;
                                let d = ws.outd[kind.nz_row[nz] as usize].eps
                                    [kind.nz_lane[nz] as usize];
                                fin &= d.is_finite();
                                jv[nz] = d;
                            }
                        }
                        // Blocks without nonzeros (constant outputs) still need their values.
                        for (bi, &(block, start, len)) in kind.blocks.iter().enumerate() {
                            if !done[bi] {
                                eval_block(
                                    f,
                                    dims,
                                    kind.func,
                                    block,
                                    tau,
                                    &ws.z[..n_in],
                                    &mut ws.out[start..start + len],
                                );
                                v[start..start + len].copy_from_slice(&ws.out[start..start + len]);
                            }
                        }
                    } else {
                        eval_point(
                            f,
                            dims,
                            kind.func,
                            &kind.blocks,
                            tau,
                            &ws.z[..n_in],
                            &mut ws.out[..n_out],
                        );
                        v.copy_from_slice(&ws.out[..n_out]);
                    }
                    fin &= v.iter().all(|a| a.is_finite());
                    *ok = fin;
                };
                let npts = kind.num_points();
                if nnz == 0 || !derivatives {
                    vals.par_chunks_mut(n_out.max(1))
                        .zip(finite.par_iter_mut())
                        .enumerate()
                        .for_each(|(pt, (v, ok))| task(pt, &mut v[..n_out], &mut [], ok));
                    if n_out == 0 {
                        finite.iter_mut().for_each(|o| *o = true);
                    }
                } else {
                    vals.par_chunks_mut(n_out)
                        .zip(jac.par_chunks_mut(nnz))
                        .zip(finite.par_iter_mut())
                        .enumerate()
                        .for_each(|(pt, ((v, jv), ok))| task(pt, v, jv, ok));
                }
                debug_assert_eq!(finite.len(), npts);
            }
        });
        let all = self.buffers.finite.iter().all(|f| f.iter().all(|&b| b));
        if !all {
            self.last_non_finite = Some(self.describe_non_finite(derivatives));
        }
        all
    }

    /// Names the first non-finite output (fixed order: kind, point, output, input).
    pub(super) fn describe_non_finite(&self, derivatives: bool) -> String {
        for (ki, kind) in self.kinds.iter().enumerate() {
            for pt in 0..kind.num_points() {
                if self.buffers.finite[ki][pt] {
                    continue;
                }
                let t = self.dims.t0 + kind.tau[pt] * self.duration();
                let v = &self.buffers.vals[ki][pt * kind.n_out..(pt + 1) * kind.n_out];
                if let Some(o) = v.iter().position(|a| !a.is_finite()) {
                    return format!(
                        "{} = {} at {} (t = {t:.6})",
                        self.output_name(kind.func, o),
                        v[o],
                        kind.labels[pt]
                    );
                }
                if derivatives {
                    let jv = &self.buffers.jac[ki][pt * kind.nnz()..(pt + 1) * kind.nnz()];
                    if let Some(nz) = jv.iter().position(|a| !a.is_finite()) {
                        let var = kind.inputs[pt * kind.n_in + kind.nz_col[nz] as usize];
                        return format!(
                            "derivative of {} with respect to {} is {} at {} (t = {t:.6})",
                            self.output_name(kind.func, kind.nz_row[nz] as usize),
                            self.variable_name(var as usize),
                            jv[nz],
                            kind.labels[pt]
                        );
                    }
                }
            }
        }
        "a non-finite value".into()
    }

    pub(super) fn output_name(&self, func: KindFn, o: usize) -> String {
        let p = &self.problem;
        let d = &self.dims;
        match func {
            KindFn::Node { dynamics, .. } => {
                let mut o = o;
                if dynamics {
                    if o < d.nx {
                        return if d.implicit && d.implicit_states.contains(&o) {
                            format!("derivative of state `{}`", p.states[o].name)
                        } else {
                            format!("dynamics of state `{}`", p.states[o].name)
                        };
                    }
                    o -= d.nx;
                    if d.implicit {
                        if o < d.nres {
                            if let DynamicsForm::Implicit { residuals, .. } = &p.dynamics {
                                return format!("dynamics residual `{}`", residuals[o].name);
                            }
                        }
                        o -= d.nres;
                    }
                    if o < d.nl {
                        return format!("integrand `{}`", p.integrals[o]);
                    }
                    o -= d.nl;
                }
                format!("path constraint `{}`", p.path[o].name)
            }
            KindFn::Endpoints => {
                if o < d.nm {
                    format!("endpoint term `{}`", p.endpoint_terms[o])
                } else {
                    format!("boundary constraint `{}`", p.boundary[o - d.nm].name)
                }
            }
        }
    }

    /// Physical constraint rows (and the objective in the last slot) from the point values.
    pub(super) fn assemble_rows(&mut self) {
        let dur = self.duration();
        let rows = &mut self.rows_phys;
        rows.fill(0.0);
        for l in &self.lins {
            rows[l.row as usize] += l.coef * self.x_phys[l.var as usize];
        }
        for t in &self.outs {
            let k = &self.kinds[t.kind as usize];
            let v = self.buffers.vals[t.kind as usize][t.point as usize * k.n_out + t.out as usize];
            let c = if t.duration { t.coef * dur } else { t.coef };
            rows[t.row as usize] += c * v;
        }
    }

    /// Physical Jacobian nonzeros and objective gradient from the point Jacobians.
    pub(super) fn assemble_jacobian(&mut self) {
        let dur = self.duration();
        let tf_free = self.layout.tf_var.is_some();
        let jall = &mut self.jac_all;
        jall.fill(0.0);
        let mut it = self.targets.iter();
        for l in &self.lins {
            if let Some(&t) = it.next() {
                jall[t as usize] += l.coef;
            }
        }
        for t in &self.outs {
            let k = &self.kinds[t.kind as usize];
            let ki = t.kind as usize;
            let base = t.point as usize * k.nnz();
            let c = if t.duration { t.coef * dur } else { t.coef };
            let (a, b) = (
                k.row_start[t.out as usize] as usize,
                k.row_start[t.out as usize + 1] as usize,
            );
            let jac = &self.buffers.jac[ki];
            for nz in a..b {
                if let Some(&tg) = it.next() {
                    jall[tg as usize] += c * jac[base + nz];
                }
            }
            if t.duration && tf_free {
                if let Some(&tg) = it.next() {
                    jall[tg as usize] +=
                        t.coef * self.buffers.vals[ki][t.point as usize * k.n_out + t.out as usize];
                }
            }
        }
    }

    /// Forget cached values and Jacobian when IPOPT asks at a new point.
    pub(super) fn note_point(&mut self, x: &[f64]) {
        if self.cached_x.as_slice() != x {
            self.cached_x.clear();
            self.cached_x.extend_from_slice(x);
            self.values_ok = None;
            self.jac_ok = None;
        }
    }

    pub(super) fn ensure_values(&mut self, x: &[f64]) -> bool {
        self.note_point(x);
        if let Some(ok) = self.values_ok {
            return ok;
        }
        let start = Instant::now();
        self.set_physical(x);
        let ok = self.evaluate_points(false);
        if ok {
            self.assemble_rows();
            self.track_best(x);
        }
        self.values_ok = Some(ok);
        self.timing.function_s += start.elapsed().as_secs_f64();
        self.timing.function_evaluations += 1;
        ok
    }

    pub(super) fn ensure_jacobian(&mut self, x: &[f64]) -> bool {
        self.note_point(x);
        if let Some(ok) = self.jac_ok {
            return ok;
        }
        let start = Instant::now();
        self.set_physical(x);
        let ok = self.evaluate_points(true);
        if ok {
            // The dual passes also produced the values.
            self.assemble_rows();
            self.assemble_jacobian();
            if self.values_ok.is_none() {
                self.track_best(x);
                self.values_ok = Some(true);
            }
        }
        self.jac_ok = Some(ok);
        self.timing.derivative_s += start.elapsed().as_secs_f64();
        self.timing.derivative_evaluations += 1;
        ok
    }

    /// Keeps the best iterate seen ([`better_iterate`]).
    pub(super) fn track_best(&mut self, x: &[f64]) {
        let viol = self.violation();
        let obj = self.rows_phys[self.layout.rows.len()];
        let better = match &self.best {
            None => true,
            Some((bv, bo, _)) => better_iterate((viol, obj), (*bv, *bo)),
        };
        if better {
            match &mut self.best {
                Some((bv, bo, bx)) => {
                    *bv = viol;
                    *bo = obj;
                    bx.copy_from_slice(x);
                }
                None => self.best = Some((viol, obj, x.to_vec())),
            }
        }
    }

    /// Max scaled bound violation of the current rows.
    pub(super) fn violation(&self) -> f64 {
        (0..self.layout.rows.len())
            .map(|r| self.row_violation(r))
            .fold(0.0, f64::max)
    }

    /// Scaled bound violation of row `r` (negative inside its bounds).
    pub(super) fn row_violation(&self, r: usize) -> f64 {
        let g = self.rows_phys[r] * self.row_scale[r];
        (self.gl[r] - g).max(g - self.gu[r])
    }
}

impl<F: OcpFunctions> Nlp for Transcribed<'_, F> {
    fn num_variables(&self) -> usize {
        self.layout.vars.len()
    }
    fn num_constraints(&self) -> usize {
        self.layout.rows.len()
    }
    fn variable_bounds(&self) -> (&[f64], &[f64]) {
        (&self.xl, &self.xu)
    }
    fn constraint_bounds(&self) -> (&[f64], &[f64]) {
        (&self.gl, &self.gu)
    }
    fn jacobian_structure(&self) -> (&[u32], &[u32]) {
        (&self.jac_rows, &self.jac_cols)
    }
    fn objective_scale(&self) -> f64 {
        self.objective_scale
    }
    fn eval_f(&mut self, x: &[f64]) -> Option<f64> {
        if !self.ensure_values(x) {
            return None;
        }
        Some(self.objective_scale * self.rows_phys[self.layout.rows.len()])
    }
    fn eval_grad_f(&mut self, x: &[f64], grad: &mut [f64]) -> bool {
        if !self.ensure_jacobian(x) {
            return false;
        }
        let nnz = self.jac_rows.len();
        for (j, g) in grad.iter_mut().enumerate() {
            *g = self.objective_scale * self.jac_all[nnz + j] * self.range[j];
        }
        true
    }
    fn eval_g(&mut self, x: &[f64], g: &mut [f64]) -> bool {
        if !self.ensure_values(x) {
            return false;
        }
        for (r, gr) in g.iter_mut().enumerate() {
            *gr = self.rows_phys[r] * self.row_scale[r];
        }
        true
    }
    fn eval_jac_g(&mut self, x: &[f64], values: &mut [f64]) -> bool {
        if !self.ensure_jacobian(x) {
            return false;
        }
        for (k, v) in values.iter_mut().enumerate() {
            *v = self.jac_all[k] * self.jac_factor[k];
        }
        true
    }
    fn hessian_structure(&self) -> Option<(&[u32], &[u32])> {
        self.hessian_pattern().filter(|_| self.offer_hessian)
    }
    fn eval_h(&mut self, x: &[f64], obj_factor: f64, lambda: &[f64], values: &mut [f64]) -> bool {
        self.evaluate_hessian(x, obj_factor, lambda, values)
    }
}

/// Scaled constraint violation within which a point counts as feasible for the best iterate:
/// IPOPT's default `constr_viol_tol`.
const BEST_ITERATE_FEASIBLE: f64 = 1e-4;

/// Whether a point (violation, objective) beats the best so far: among points within
/// [`BEST_ITERATE_FEASIBLE`], the lower objective; otherwise the smaller violation. A stricter
/// threshold keeps, from a long solve whose iterates hover near feasibility, an early point
/// with a far higher objective.
fn better_iterate(candidate: (f64, f64), best: (f64, f64)) -> bool {
    let feasible = |v: f64| v <= BEST_ITERATE_FEASIBLE;
    match (feasible(candidate.0), feasible(best.0)) {
        (true, true) => candidate.1 < best.1,
        (true, false) => true,
        (false, true) => false,
        (false, false) => candidate.0 < best.0,
    }
}

#[cfg(test)]
mod tests {
    use super::better_iterate;

    #[test]
    fn the_best_iterate_is_the_lowest_objective_among_nearly_feasible_points() {
        // Both within IPOPT's default constraint tolerance: the objective decides.
        assert!(better_iterate((5e-5, 0.47), (2e-6, 0.99)));
        assert!(!better_iterate((2e-6, 0.99), (5e-5, 0.47)));
        // A feasible point beats an infeasible one whatever their objectives.
        assert!(better_iterate((1e-4, 10.0), (2e-4, 0.1)));
        assert!(!better_iterate((2e-4, 0.1), (1e-4, 10.0)));
        // Neither feasible: the smaller violation.
        assert!(better_iterate((1e-3, 5.0), (1e-2, 0.1)));
        assert!(!better_iterate((1e-2, 0.1), (1e-3, 5.0)));
    }
}
