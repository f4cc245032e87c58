//! Direct collocation: the [`OcpProblem`] becomes a sparse NLP ([`Transcribed`], an [`Nlp`]).
//!
//! Layout. Trapezoidal (2018 abstract): states, controls (and ẋ if implicit) at the N + 1 mesh
//! nodes; defects x_{k+1} − x_k − (h_k/2)(F_k + F_{k+1}) = 0; path constraints and implicit
//! residuals at every node; integrals by the trapezoid rule. Flipped Radau of degree d (2022
//! paper, eq. 1.1–1.10): states at each interval start and its d collocation points, the last of
//! which is the next interval's start (continuity holds by construction, one shared variable,
//! instead of a separate equality); controls constant per interval; defects
//! Σ_m D_jm x_m − h_i F_j = 0 and implicit residuals at the collocation points; path constraints
//! at interval starts (not at the final time, as in the paper); integrals by the Radau weights.
//! F is ẋ = f(x, u, p, t) (explicit), or per state either the ẋ variable (implicit states) or
//! `explicit_dynamics` (semi-implicit). h_i = Δτ_i (t_f − t₀).
//!
//! Derivatives. The NLP's functions are sums of point-local outputs (one per collocation point
//! or endpoint) times constants or (t_f − t₀), plus constant linear terms, so the Jacobian is
//! assembled from per-point Jacobians. Those are exact, from forward-mode `Dual<LANES>` passes
//! over colour groups of the point's input columns (sparsity detected once from dense dual
//! Jacobians at random points, columns coloured greedily, largest first, so no two in a group
//! share a row; each user function is coloured and differentiated on its own, so a dense
//! integrand row does not multiply the passes over the expensive dynamics).
//! Points are evaluated in parallel into fixed slots; assembly runs in a fixed order, so the
//! results do not depend on the thread count.
//!
//! Scaling (internal): each variable x = c + r·x̃ with c, r the midpoint and half-range of its
//! bounds (1 when unbounded), so bounded variables live in [−1, 1], or c = 0 and r the user's
//! scale where one is given (a scale of 1 leaves the variable unscaled); defect rows are
//! divided by their state's r (Betts); other rows and the objective are scaled down so their
//! largest gradient at the initial guess is at most 100 (IPOPT's `nlp_scaling_max_gradient`).

use crate::collocation::Collocation;
use crate::nlp::Nlp;
use crate::problem::{
    Bounds, DynamicsForm, Endpoints, FinalTime, Guess, OcpFunctions, OcpProblem, Point,
};
use crate::OcpError;
use serde::{Deserialize, Serialize};
use spatial::{Dual, Scalar};
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::Instant;

mod hessian;
pub use hessian::HessianCheck;

/// Dual-number width: derivative directions per pass.
pub const LANES: usize = 16;
type D = Dual<LANES>;

/// Largest scaled gradient allowed after row/objective scaling (IPOPT's default
/// `nlp_scaling_max_gradient`).
const MAX_SCALED_GRADIENT: f64 = 100.0;

/// Transcription scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Transcription {
    Trapezoidal,
    /// Flipped Legendre–Gauss–Radau with `degree` collocation points per interval.
    Radau {
        degree: usize,
    },
}

/// Transcription settings (flat, documented, defaults via `Default`; Clarabel-style).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct OcpSettings {
    pub transcription: Transcription,
    /// Number of mesh intervals N.
    pub intervals: usize,
    /// Optional mesh in normalised time: N + 1 increasing values from 0 to 1 (uniform if absent).
    pub mesh: Option<Vec<f64>>,
    /// Worker threads for point evaluation (0: one per core).
    pub threads: usize,
    /// Scale non-defect constraint rows by their gradient at the guess (defects always by state).
    pub scale_constraints: bool,
    /// Scale the objective by its gradient at the guess.
    pub scale_objective: bool,
    /// Random points at which per-point sparsity is detected.
    pub sparsity_samples: usize,
    /// Second derivatives for the solver: IPOPT's limited-memory quasi-Newton approximation
    /// (the papers' choice) or the exact Hessian of the Lagrangian.
    pub hessian: HessianMode,
    /// With the exact Hessian: first this many iterations with the limited-memory one, then the
    /// exact one, warm-started from there (0: exact from the start). Far from the solution
    /// the exact Hessian of a contact-rich problem is strongly indefinite, and IPOPT's
    /// regularisation of it shortens the steps; near it, Newton steps converge fast. The
    /// solver's own iteration limit (IPOPT's `max_iter`) applies to each of the two solves.
    pub limited_memory_iterations: usize,
    /// With the exact Hessian and `limited_memory_iterations > 0`: hand over earlier, once
    /// [`crate::HAND_OVER_RUN`] consecutive limited-memory iterations have a primal
    /// infeasibility (of the scaled NLP, as IPOPT reports it) at or below this (0: only at
    /// `limited_memory_iterations`). Newton steps converge fast from a nearly feasible point
    /// and make things worse from a far one, where the Hessian's curvature along the contact
    /// constraints, weighted by large multipliers, is strongly indefinite; the iteration at which
    /// a limited-memory solve becomes nearly feasible differs from problem to problem and
    /// from machine to machine, so a fixed count is either late or too early.
    pub hand_over_infeasibility: f64,
}

/// Where the NLP's second derivatives come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HessianMode {
    /// IPOPT's limited-memory BFGS update from gradients.
    #[default]
    LimitedMemory,
    /// The exact Hessian from reverse sweeps over the model functions' tape (`hessian` module
    /// of the transcription): fewer iterations, each with a Hessian evaluation and a denser
    /// factorisation.
    Exact,
}

impl Default for OcpSettings {
    fn default() -> Self {
        Self {
            transcription: Transcription::Radau { degree: 3 },
            intervals: 50,
            mesh: None,
            threads: 0,
            scale_constraints: true,
            scale_objective: true,
            sparsity_samples: 3,
            hessian: HessianMode::LimitedMemory,
            limited_memory_iterations: 0,
            hand_over_infeasibility: 0.0,
        }
    }
}

impl OcpSettings {
    pub fn validate(&self) -> Result<(), OcpError> {
        let bad = |m: String| Err(OcpError::BadSettings(m));
        if self.intervals == 0 {
            return bad("intervals must be at least 1".into());
        }
        if let Transcription::Radau { degree } = self.transcription {
            if !(1..=20).contains(&degree) {
                return bad(format!("Radau degree {degree} outside 1..=20"));
            }
        }
        if let Some(mesh) = &self.mesh {
            let ok = mesh.len() == self.intervals + 1
                && mesh.first() == Some(&0.0)
                && mesh.last() == Some(&1.0)
                && mesh.windows(2).all(|w| w[1] > w[0]);
            if !ok {
                return bad(format!(
                    "mesh must be {} strictly increasing values from 0 to 1",
                    self.intervals + 1
                ));
            }
        }
        if self.sparsity_samples == 0 {
            return bad("sparsity_samples must be at least 1".into());
        }
        if !(self.hand_over_infeasibility >= 0.0 && self.hand_over_infeasibility.is_finite()) {
            return bad(format!(
                "hand_over_infeasibility must be a finite number at or above 0, not {}",
                self.hand_over_infeasibility
            ));
        }
        Ok(())
    }
}

/// What one point kind evaluates.
#[derive(Clone, Copy, Debug, PartialEq)]
enum KindFn {
    /// A mesh/collocation point: dynamics (F, residuals, integrands) and/or path constraints.
    Node { dynamics: bool, path: bool },
    /// The phase ends: Mayer terms and boundary constraints.
    Endpoints,
}

/// Problem dimensions used by the evaluators.
#[derive(Clone, Debug)]
struct Dims {
    /// Implicit form: the states whose ẋ are NLP variables (the others are explicit).
    implicit_states: Vec<usize>,
    nx: usize,
    nu: usize,
    np: usize,
    nres: usize,
    nl: usize,
    nc: usize,
    nm: usize,
    nb: usize,
    implicit: bool,
    tf_free: bool,
    t0: f64,
    tf_fixed: f64,
}

/// One dual pass: block index, (column, lane) seeds, nonzeros yielded.
type Pass = (usize, Vec<(u32, u8)>, Vec<u32>);

/// A class of points sharing layout, sparsity and colouring.
struct Kind {
    func: KindFn,
    n_in: usize,
    n_out: usize,
    /// Local sparsity, sorted by (row, col).
    nz_row: Vec<u32>,
    nz_col: Vec<u32>,
    nz_lane: Vec<u8>,
    /// CSR offsets of nonzeros by output row (n_out + 1).
    row_start: Vec<u32>,
    /// The user functions evaluated, with output ranges.
    blocks: Vec<(Block, usize, usize)>,
    /// Per dual pass: the block (index into `blocks`), (column, lane) seeds, the nonzeros it
    /// yields. A block's first pass also yields its values.
    passes: Vec<Pass>,
    /// Per point: NLP variable of each input (n_in per point).
    inputs: Vec<u32>,
    /// Per point: normalised time τ.
    tau: Vec<f64>,
    /// Per point: a label for messages ("collocation point 2 of interval 5").
    labels: Vec<String>,
}

impl Kind {
    fn num_points(&self) -> usize {
        self.tau.len()
    }
    fn nnz(&self) -> usize {
        self.nz_row.len()
    }
}

/// `rows[r] += coef · x[var]`.
#[derive(Clone, Copy, Debug)]
struct LinTerm {
    row: u32,
    var: u32,
    coef: f64,
}

/// `rows[r] += coef · (t_f − t₀)^{duration} · output(kind, point, out)`.
#[derive(Clone, Copy, Debug)]
struct OutTerm {
    row: u32,
    kind: u16,
    duration: bool,
    point: u32,
    out: u32,
    coef: f64,
}

/// What an NLP variable is (for names, bounds, the solution tables).
#[derive(Clone, Copy, Debug, PartialEq)]
enum VarCat {
    State { state: u32, node: u32 },
    Control { control: u32, at: u32 },
    Derivative { state: u32, point: u32 },
    Parameter(u32),
    FinalTime,
}

/// What a constraint row is.
#[derive(Clone, Copy, Debug, PartialEq)]
enum RowCat {
    Defect { state: u32, at: u32 },
    Residual { residual: u32, point: u32 },
    Path { constraint: u32, point: u32 },
    Boundary(u32),
}

/// Collects constraint rows and terms during layout.
#[derive(Default)]
struct RowBuilder {
    rows: Vec<RowCat>,
    gl: Vec<f64>,
    gu: Vec<f64>,
    lins: Vec<LinTerm>,
    outs: Vec<OutTerm>,
    objective_term: Vec<usize>,
}

impl RowBuilder {
    fn row(&mut self, cat: RowCat, b: Bounds) -> u32 {
        self.rows.push(cat);
        self.gl.push(b.lower);
        self.gu.push(b.upper);
        (self.rows.len() - 1) as u32
    }
    /// A constraint output term (not an objective term).
    fn out(&mut self, t: OutTerm) {
        self.outs.push(t);
        self.objective_term.push(usize::MAX);
    }
}

/// Per-thread scratch: inputs and outputs in f64 and dual form.
struct Workspace {
    z: Vec<f64>,
    zd: Vec<D>,
    out: Vec<f64>,
    outd: Vec<D>,
}

/// Point results in fixed slots (per kind: values, Jacobian nonzeros, a finite flag).
struct Buffers {
    vals: Vec<Vec<f64>>,
    jac: Vec<Vec<f64>>,
    finite: Vec<Vec<bool>>,
}

/// Time spent in evaluations, seconds, and call counts.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct EvalTiming {
    pub function_s: f64,
    pub derivative_s: f64,
    pub function_evaluations: usize,
    pub derivative_evaluations: usize,
    pub hessian_s: f64,
    pub hessian_evaluations: usize,
}

/// The transcribed NLP (scaled), ready for an [`crate::NlpSolver`].
pub struct Transcribed<'f, F: OcpFunctions> {
    functions: &'f F,
    problem: OcpProblem,
    dims: Dims,
    settings: OcpSettings,
    /// State-node normalised times, dynamic-point (F) times, control times.
    pub(crate) node_tau: Vec<f64>,
    pub(crate) control_tau: Vec<f64>,
    pub(crate) dyn_tau: Vec<f64>,
    pub(crate) path_tau: Vec<f64>,
    pub(crate) defect_tau: Vec<f64>,
    x_node: Vec<u32>,
    u_at: Vec<u32>,
    xd_at: Vec<u32>,
    p_start: u32,
    tf_var: Option<u32>,
    vars: Vec<VarCat>,
    rows: Vec<RowCat>,
    center: Vec<f64>,
    range: Vec<f64>,
    xl: Vec<f64>,
    xu: Vec<f64>,
    gl: Vec<f64>,
    gu: Vec<f64>,
    row_scale: Vec<f64>,
    objective_scale: f64,
    kinds: Vec<Kind>,
    lins: Vec<LinTerm>,
    outs: Vec<OutTerm>,
    /// Index of the objective term each output term feeds (usize::MAX: a constraint).
    out_objective_term: Vec<usize>,
    targets: Vec<u32>,
    jac_rows: Vec<u32>,
    jac_cols: Vec<u32>,
    jac_factor: Vec<f64>,
    pool: rayon::ThreadPool,
    workspaces: Vec<Mutex<Workspace>>,
    buffers: Buffers,
    x_phys: Vec<f64>,
    rows_phys: Vec<f64>,
    jac_all: Vec<f64>,
    cached_x: Vec<f64>,
    values_ok: Option<bool>,
    jac_ok: Option<bool>,
    x0_scaled: Vec<f64>,
    pub(crate) timing: EvalTiming,
    best: Option<(f64, f64, Vec<f64>)>,
    /// The last non-finite evaluation, described.
    pub(crate) last_non_finite: Option<String>,
    /// The exact Hessian's pattern and buffers (`HessianMode::Exact` only).
    hessian: Option<hessian::Hessian>,
    /// Whether the solver is offered the exact Hessian ([`Transcribed::offer_hessian`]).
    offer_hessian: bool,
}

/// SplitMix64: a tiny deterministic generator for sparsity sampling.
struct SplitMix(u64);
impl SplitMix {
    fn next_unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A user function evaluated on its own (each has its own colouring, so a dense integrand row
/// does not multiply the dual passes of the dynamics).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Block {
    Dynamics,
    Integrand,
    Path,
    Mayer,
    Boundary,
}

/// The blocks of a kind with their output ranges (start, length); empty blocks omitted.
fn blocks(d: &Dims, func: KindFn) -> Vec<(Block, usize, usize)> {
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
fn eval_block<T: Scalar, F: OcpFunctions>(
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
fn eval_point<T: Scalar, F: OcpFunctions>(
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

/// Sample `sample` of `samples` for sparsity detection: a point of the kind spread over its
/// points, and its inputs drawn uniformly in their bounds `(xl, xu)`, or within `range` of the
/// guess `x0` when unbounded.
fn sparsity_sample(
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

fn kind_sizes(d: &Dims, func: KindFn) -> (usize, usize) {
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

impl<'f, F: OcpFunctions> Transcribed<'f, F> {
    /// Binds and checks the problem, lays out the NLP, detects sparsity, evaluates the guess
    /// (a non-finite value there is an error naming point and output) and computes the scaling.
    pub fn new(
        problem: &OcpProblem,
        functions: &'f F,
        guess: &Guess,
        settings: &OcpSettings,
    ) -> Result<Self, OcpError> {
        problem.validate()?;
        settings.validate()?;
        guess.validate()?;
        let (tf_free, tf_fixed, tf_bounds, tf_guess) = match problem.final_time {
            FinalTime::Fixed(tf) => (false, tf, Bounds::fixed(tf), tf),
            FinalTime::Free { bounds, guess: g } => {
                let g = guess.final_time.unwrap_or(g);
                (true, g, bounds, g)
            }
        };
        let (nres, res_bounds, xd_bounds, implicit_states): (
            usize,
            Vec<Bounds>,
            Vec<Bounds>,
            Vec<usize>,
        ) = match &problem.dynamics {
            DynamicsForm::Explicit => (0, vec![], vec![], vec![]),
            DynamicsForm::Implicit {
                state_derivative_bounds,
                residuals,
                explicit,
            } => (
                residuals.len(),
                residuals.iter().map(|r| r.bounds).collect(),
                state_derivative_bounds.clone(),
                (0..problem.states.len())
                    .filter(|s| !explicit.contains(s))
                    .collect(),
            ),
        };
        let dims = Dims {
            implicit_states: implicit_states.clone(),
            nx: problem.states.len(),
            nu: problem.controls.len(),
            np: problem.parameters.len(),
            nres,
            nl: problem.integrals.len(),
            nc: problem.path.len(),
            nm: problem.endpoint_terms.len(),
            nb: problem.boundary.len(),
            implicit: problem.is_implicit(),
            tf_free,
            t0: problem.initial_time,
            tf_fixed,
        };
        if dims.nx == 0 {
            return Err(OcpError::BadProblem("the problem has no states".into()));
        }
        let n_int = settings.intervals;
        let mesh: Vec<f64> = match &settings.mesh {
            Some(m) => m.clone(),
            None => (0..=n_int).map(|i| i as f64 / n_int as f64).collect(),
        };

        // ---- variables
        let mut vars: Vec<VarCat> = Vec::new();
        let mut alloc = |cat_fn: &dyn Fn(u32) -> VarCat, count: usize| -> u32 {
            let start = vars.len() as u32;
            for i in 0..count {
                vars.push(cat_fn(i as u32));
            }
            start
        };
        let (nx, nu) = (dims.nx, dims.nu);
        let mut x_node = Vec::new();
        let mut u_at = Vec::new();
        let mut xd_at = Vec::new();
        let mut node_tau = Vec::new();
        let mut control_tau = Vec::new();
        let mut dyn_tau = Vec::new();
        let mut dyn_node = Vec::new();
        let mut dyn_control = Vec::new();
        let mut dyn_label = Vec::new();
        let mut path_tau = Vec::new();
        let mut path_node = Vec::new();
        let mut path_control = Vec::new();
        let mut path_label = Vec::new();
        let mut defect_tau = Vec::new();
        let radau = match settings.transcription {
            Transcription::Trapezoidal => None,
            Transcription::Radau { degree } => Some(Collocation::flipped_radau(degree)),
        };
        match &radau {
            None => {
                for (k, &tau) in mesh.iter().enumerate() {
                    let q = k as u32;
                    x_node.push(alloc(&|s| VarCat::State { state: s, node: q }, nx));
                    u_at.push(alloc(&|c| VarCat::Control { control: c, at: q }, nu));
                    let di = dyn_tau.len() as u32;
                    if dims.implicit {
                        let states = &implicit_states;
                        xd_at.push(alloc(
                            &|k| VarCat::Derivative {
                                state: states[k as usize] as u32,
                                point: di,
                            },
                            states.len(),
                        ));
                    }
                    node_tau.push(tau);
                    control_tau.push(tau);
                    dyn_tau.push(tau);
                    dyn_node.push(k);
                    dyn_control.push(k);
                    dyn_label.push(format!("mesh node {k}"));
                    if k < n_int {
                        defect_tau.push(tau);
                    }
                }
            }
            Some(c) => {
                let deg = c.nodes.len() - 1;
                for i in 0..n_int {
                    let h = mesh[i + 1] - mesh[i];
                    let q0 = node_tau.len() as u32;
                    x_node.push(alloc(&|s| VarCat::State { state: s, node: q0 }, nx));
                    node_tau.push(mesh[i]);
                    u_at.push(alloc(
                        &|cc| VarCat::Control {
                            control: cc,
                            at: i as u32,
                        },
                        nu,
                    ));
                    control_tau.push(mesh[i]);
                    path_tau.push(mesh[i]);
                    path_node.push(q0 as usize);
                    path_control.push(i);
                    path_label.push(format!("start of interval {i}"));
                    for j in 1..=deg {
                        let tau = if j == deg {
                            mesh[i + 1]
                        } else {
                            mesh[i] + h * c.nodes[j]
                        };
                        let di = dyn_tau.len() as u32;
                        if dims.implicit {
                            let states = &implicit_states;
                            xd_at.push(alloc(
                                &|k| VarCat::Derivative {
                                    state: states[k as usize] as u32,
                                    point: di,
                                },
                                states.len(),
                            ));
                        }
                        let q = node_tau.len() as u32;
                        if j < deg || i == n_int - 1 {
                            x_node.push(alloc(&|s| VarCat::State { state: s, node: q }, nx));
                            node_tau.push(tau);
                        }
                        // The end point of interval i is node (i+1)·deg, the next start.
                        dyn_node.push(i * deg + j);
                        dyn_control.push(i);
                        dyn_tau.push(tau);
                        defect_tau.push(tau);
                        dyn_label.push(format!("collocation point {j} of interval {i}"));
                    }
                }
            }
        }
        let np = dims.np;
        let p_start = alloc(&VarCat::Parameter, np);
        let tf_var = if tf_free {
            Some(alloc(&|_| VarCat::FinalTime, 1))
        } else {
            None
        };
        let n = vars.len();
        let last_node = node_tau.len() - 1;

        // ---- bounds, scaling centres/ranges, guess
        let mut xl = vec![0.0; n];
        let mut xu = vec![0.0; n];
        let mut center = vec![0.0; n];
        let mut range = vec![1.0; n];
        let mut x0 = vec![0.0; n];
        let scale_of = |phase: &Bounds, user: Option<f64>| -> (f64, f64) {
            if let Some(r) = user {
                (0.0, r)
            } else if phase.is_finite() && phase.upper > phase.lower {
                (
                    0.5 * (phase.lower + phase.upper),
                    0.5 * (phase.upper - phase.lower),
                )
            } else if phase.is_finite() {
                (phase.lower, 1.0)
            } else {
                (0.0, 1.0)
            }
        };
        let duration_guess = tf_guess - problem.initial_time;
        for (j, cat) in vars.iter().enumerate() {
            let (bounds, phase, user, name, tau, g): (
                Bounds,
                Bounds,
                Option<f64>,
                String,
                f64,
                Option<f64>,
            ) = match *cat {
                VarCat::State { state, node } => {
                    let s = &problem.states[state as usize];
                    let mut b = s.bounds;
                    if node == 0 {
                        b = b.intersect(&s.initial);
                    }
                    if node as usize == last_node {
                        b = b.intersect(&s.final_);
                    }
                    let tau = node_tau[node as usize];
                    (
                        b,
                        s.bounds,
                        s.scale,
                        format!("state `{}`", s.name),
                        tau,
                        guess.sample(&s.name, tau),
                    )
                }
                VarCat::Control { control, at } => {
                    let c = &problem.controls[control as usize];
                    let tau = control_tau[at as usize];
                    (
                        c.bounds,
                        c.bounds,
                        c.scale,
                        format!("control `{}`", c.name),
                        tau,
                        guess.sample(&c.name, tau),
                    )
                }
                VarCat::Derivative { state, point } => {
                    let s = &problem.states[state as usize];
                    let b = xd_bounds[state as usize];
                    let tau = dyn_tau[point as usize];
                    let explicit = guess.sample(&Guess::derivative_column(&s.name), tau);
                    // Without a column, the slope of the state guess, moved into the bounds.
                    let derived = || {
                        let dt = 1e-4;
                        let a = guess.sample(&s.name, (tau - dt).max(0.0))?;
                        let c = guess.sample(&s.name, (tau + dt).min(1.0))?;
                        let width = (tau + dt).min(1.0) - (tau - dt).max(0.0);
                        Some(((c - a) / (width * duration_guess)).clamp(b.lower, b.upper))
                    };
                    let g = explicit.or_else(derived);
                    (
                        b,
                        b,
                        None,
                        format!("derivative of state `{}`", s.name),
                        tau,
                        g,
                    )
                }
                VarCat::Parameter(p) => {
                    let v = &problem.parameters[p as usize];
                    (
                        v.bounds,
                        v.bounds,
                        v.scale,
                        format!("parameter `{}`", v.name),
                        0.0,
                        guess.parameters.get(&v.name).copied(),
                    )
                }
                VarCat::FinalTime => (
                    tf_bounds,
                    tf_bounds,
                    None,
                    "final time".into(),
                    1.0,
                    Some(tf_guess),
                ),
            };
            xl[j] = bounds.lower;
            xu[j] = bounds.upper;
            let (c, r) = scale_of(&phase, user);
            center[j] = c;
            range[j] = r;
            let value = g.unwrap_or_else(|| bounds.default_guess());
            // A guess on a bound may come back from the table's interpolation a rounding error
            // outside it: put such values on the bound, reject real excursions.
            let slack = 1e-12 * (1.0 + value.abs());
            let value = if value < bounds.lower && value >= bounds.lower - slack {
                bounds.lower
            } else if value > bounds.upper && value <= bounds.upper + slack {
                bounds.upper
            } else {
                value
            };
            if !bounds.contains(value) {
                return Err(OcpError::GuessOutsideBounds {
                    variable: name,
                    time: problem.initial_time + tau * duration_guess,
                    value,
                    lower: bounds.lower,
                    upper: bounds.upper,
                });
            }
            x0[j] = value;
        }

        // ---- point kinds and their inputs
        let tf_in: Vec<u32> = tf_var.into_iter().collect();
        let params: Vec<u32> = (0..np as u32).map(|k| p_start + k).collect();
        let node_inputs = |q: usize, c: usize, xd: Option<usize>| -> Vec<u32> {
            let mut v: Vec<u32> = (0..nx as u32).map(|s| x_node[q] + s).collect();
            v.extend((0..nu as u32).map(|k| u_at[c] + k));
            if let Some(di) = xd {
                v.extend((0..implicit_states.len() as u32).map(|k| xd_at[di] + k));
            }
            v.extend(&params);
            v.extend(&tf_in);
            v
        };
        let mut kinds: Vec<Kind> = Vec::new();
        let new_kind = |func: KindFn| -> Kind {
            let (n_in, n_out) = kind_sizes(&dims, func);
            Kind {
                func,
                n_in,
                n_out,
                nz_row: vec![],
                nz_col: vec![],
                nz_lane: vec![],
                row_start: vec![],
                blocks: blocks(&dims, func),
                passes: vec![],
                inputs: vec![],
                tau: vec![],
                labels: vec![],
            }
        };
        let trap = radau.is_none();
        let mut dyn_kind = new_kind(KindFn::Node {
            dynamics: true,
            path: trap && dims.nc > 0,
        });
        for (di, &tau) in dyn_tau.iter().enumerate() {
            let xd = dims.implicit.then_some(di);
            dyn_kind
                .inputs
                .extend(node_inputs(dyn_node[di], dyn_control[di], xd));
            dyn_kind.tau.push(tau);
            dyn_kind.labels.push(dyn_label[di].clone());
        }
        kinds.push(dyn_kind);
        const DYN: u16 = 0;
        let path_kind_id: Option<u16> = if !trap && dims.nc > 0 {
            let mut k = new_kind(KindFn::Node {
                dynamics: false,
                path: true,
            });
            for (pi, &tau) in path_tau.iter().enumerate() {
                k.inputs
                    .extend(node_inputs(path_node[pi], path_control[pi], None));
                k.tau.push(tau);
                k.labels.push(path_label[pi].clone());
            }
            kinds.push(k);
            Some(1)
        } else {
            None
        };
        let mut ends = new_kind(KindFn::Endpoints);
        ends.inputs.extend((0..nx as u32).map(|s| x_node[0] + s));
        ends.inputs
            .extend((0..nx as u32).map(|s| x_node[last_node] + s));
        let last_control = u_at.len() - 1;
        ends.inputs.extend((0..nu as u32).map(|k| u_at[0] + k));
        ends.inputs
            .extend((0..nu as u32).map(|k| u_at[last_control] + k));
        ends.inputs.extend(&params);
        ends.inputs.extend(&tf_in);
        ends.tau.push(1.0);
        ends.labels.push("the endpoints".into());
        kinds.push(ends);
        let end_kind = (kinds.len() - 1) as u16;

        // ---- constraint rows and terms
        let mut rb = RowBuilder::default();
        let res_off = nx as u32;
        let integrand_off = (nx + if dims.implicit { nres } else { 0 }) as u32;
        let dyn_path_off = integrand_off + dims.nl as u32;
        // Objective terms are collected first and given row m once m is known.
        let mut objective: Vec<(OutTerm, usize)> = Vec::new();
        let integrand = |point: usize, l: usize, coef: f64| {
            let t = OutTerm {
                row: 0,
                kind: DYN,
                duration: true,
                point: point as u32,
                out: integrand_off + l as u32,
                coef,
            };
            (t, l)
        };
        let residuals = |rb: &mut RowBuilder, di: usize| {
            if dims.implicit {
                for (r, b) in res_bounds.iter().enumerate() {
                    let row = rb.row(
                        RowCat::Residual {
                            residual: r as u32,
                            point: di as u32,
                        },
                        *b,
                    );
                    rb.out(OutTerm {
                        row,
                        kind: DYN,
                        duration: false,
                        point: di as u32,
                        out: res_off + r as u32,
                        coef: 1.0,
                    });
                }
            }
        };
        match &radau {
            None => {
                for k in 0..=n_int {
                    residuals(&mut rb, k);
                    for c in 0..dims.nc {
                        let row = rb.row(
                            RowCat::Path {
                                constraint: c as u32,
                                point: k as u32,
                            },
                            problem.path[c].bounds,
                        );
                        rb.out(OutTerm {
                            row,
                            kind: DYN,
                            duration: false,
                            point: k as u32,
                            out: dyn_path_off + c as u32,
                            coef: 1.0,
                        });
                    }
                    let before = if k > 0 { mesh[k] - mesh[k - 1] } else { 0.0 };
                    let after = if k < n_int {
                        mesh[k + 1] - mesh[k]
                    } else {
                        0.0
                    };
                    for l in 0..dims.nl {
                        objective.push(integrand(k, l, 0.5 * (before + after)));
                    }
                    if k < n_int {
                        for s in 0..nx {
                            let row = rb.row(
                                RowCat::Defect {
                                    state: s as u32,
                                    at: k as u32,
                                },
                                Bounds::fixed(0.0),
                            );
                            rb.lins.push(LinTerm {
                                row,
                                var: x_node[k + 1] + s as u32,
                                coef: 1.0,
                            });
                            rb.lins.push(LinTerm {
                                row,
                                var: x_node[k] + s as u32,
                                coef: -1.0,
                            });
                            for pt in [k, k + 1] {
                                rb.out(OutTerm {
                                    row,
                                    kind: DYN,
                                    duration: true,
                                    point: pt as u32,
                                    out: s as u32,
                                    coef: -0.5 * after,
                                });
                            }
                        }
                    }
                }
            }
            Some(c) => {
                let deg = c.nodes.len() - 1;
                for i in 0..n_int {
                    let h = mesh[i + 1] - mesh[i];
                    if let Some(pk) = path_kind_id {
                        for cc in 0..dims.nc {
                            let row = rb.row(
                                RowCat::Path {
                                    constraint: cc as u32,
                                    point: i as u32,
                                },
                                problem.path[cc].bounds,
                            );
                            rb.out(OutTerm {
                                row,
                                kind: pk,
                                duration: false,
                                point: i as u32,
                                out: cc as u32,
                                coef: 1.0,
                            });
                        }
                    }
                    for j in 1..=deg {
                        let di = i * deg + j - 1;
                        for s in 0..nx {
                            let row = rb.row(
                                RowCat::Defect {
                                    state: s as u32,
                                    at: di as u32,
                                },
                                Bounds::fixed(0.0),
                            );
                            for m in 0..=deg {
                                rb.lins.push(LinTerm {
                                    row,
                                    var: x_node[i * deg + m] + s as u32,
                                    coef: c.diff[j - 1][m],
                                });
                            }
                            rb.out(OutTerm {
                                row,
                                kind: DYN,
                                duration: true,
                                point: di as u32,
                                out: s as u32,
                                coef: -h,
                            });
                        }
                        residuals(&mut rb, di);
                        for l in 0..dims.nl {
                            objective.push(integrand(di, l, h * c.weights[j - 1]));
                        }
                    }
                }
            }
        }
        for b in 0..dims.nb {
            let row = rb.row(RowCat::Boundary(b as u32), problem.boundary[b].bounds);
            rb.out(OutTerm {
                row,
                kind: end_kind,
                duration: false,
                point: 0,
                out: (dims.nm + b) as u32,
                coef: 1.0,
            });
        }
        let m = rb.rows.len() as u32;
        for (mut t, l) in objective {
            t.row = m;
            rb.outs.push(t);
            rb.objective_term.push(l);
        }
        for k in 0..dims.nm {
            rb.outs.push(OutTerm {
                row: m,
                kind: end_kind,
                duration: false,
                point: 0,
                out: k as u32,
                coef: 1.0,
            });
            rb.objective_term.push(dims.nl + k);
        }
        let RowBuilder {
            rows,
            gl,
            gu,
            lins,
            outs,
            objective_term: objective_terms_of,
        } = rb;

        let threads = if settings.threads == 0 {
            std::thread::available_parallelism()
                .map(|v| v.get())
                .unwrap_or(1)
        } else {
            settings.threads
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

        let m = m as usize;
        let mut tr = Self {
            functions,
            problem: problem.clone(),
            dims,
            settings: settings.clone(),
            node_tau,
            control_tau,
            dyn_tau,
            path_tau,
            defect_tau,
            x_node,
            u_at,
            xd_at,
            p_start,
            tf_var,
            vars,
            rows,
            center,
            range,
            xl: vec![],
            xu: vec![],
            gl,
            gu,
            row_scale: vec![1.0; m],
            objective_scale: 1.0,
            kinds,
            lins,
            outs,
            out_objective_term: objective_terms_of,
            targets: vec![],
            jac_rows: vec![],
            jac_cols: vec![],
            jac_factor: vec![],
            pool,
            workspaces,
            buffers: Buffers {
                vals: vec![],
                jac: vec![],
                finite: vec![],
            },
            x_phys: x0.clone(),
            rows_phys: vec![0.0; m + 1],
            jac_all: vec![],
            cached_x: vec![],
            values_ok: None,
            jac_ok: None,
            x0_scaled: vec![],
            timing: EvalTiming::default(),
            best: None,
            last_non_finite: None,
            hessian: None,
            offer_hessian: true,
        };
        tr.detect_sparsity(&xl, &xu, &x0);
        tr.build_structure();
        if settings.hessian == HessianMode::Exact {
            tr.build_hessian(&xl, &xu, &x0);
        }
        // Scaled bounds and starting point.
        tr.xl = (0..n)
            .map(|j| (xl[j] - tr.center[j]) / tr.range[j])
            .collect();
        tr.xu = (0..n)
            .map(|j| (xu[j] - tr.center[j]) / tr.range[j])
            .collect();
        tr.x0_scaled = (0..n)
            .map(|j| (x0[j] - tr.center[j]) / tr.range[j])
            .collect();
        tr.compute_scaling()?;
        Ok(tr)
    }

    /// Dense dual Jacobians of each kind at `sparsity_samples` random points (inputs drawn in
    /// the variables' bounds, or around the guess when unbounded); a nonzero anywhere is a
    /// structural nonzero. The derivative lanes are seeded with NaN rather than 1: NaN survives
    /// multiplication by zero, so a dependence whose derivative happens to vanish at the sample
    /// (a contact force that underflows to exactly 0 far above the ground, a saturated smooth
    /// step) is still seen; only value-based branches can hide one. Then greedy column
    /// colouring.
    fn detect_sparsity(&mut self, xl: &[f64], xu: &[f64], x0: &[f64]) {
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
            // Greedy colouring per block, columns in largest-first order (most row-sharing
            // neighbours first), which comes close to the max-row-length lower bound here.
            kind.nz_lane = vec![0; kind.nz_row.len()];
            for (bi, &(_, start, len)) in kind.blocks.clone().iter().enumerate() {
                let in_block = |r: u32| (start..start + len).contains(&(r as usize));
                let rows_of = |c: usize| col_rows[c].iter().copied().filter(|&r| in_block(r));
                let reach: Vec<usize> = (0..n_in)
                    .map(|c| {
                        rows_of(c)
                            .map(|r| {
                                (kind.row_start[r as usize + 1] - kind.row_start[r as usize])
                                    as usize
                            })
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

    /// The NLP Jacobian pattern (deduplicated) and the scatter targets of every contribution,
    /// in the order [`Self::assemble_jacobian`] visits them.
    fn build_structure(&mut self) {
        let m = self.rows.len() as u32;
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
                if let Some(tf) = self.tf_var {
                    pairs.push((t.row, tf));
                }
            }
        }
        let mut index: HashMap<(u32, u32), u32> = HashMap::new();
        let n = self.vars.len() as u32;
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

    fn set_physical(&mut self, x: &[f64]) {
        for j in 0..x.len() {
            self.x_phys[j] = self.center[j] + self.range[j] * x[j];
        }
    }

    fn duration(&self) -> f64 {
        let tf = match self.tf_var {
            Some(j) => self.x_phys[j as usize],
            None => self.dims.tf_fixed,
        };
        tf - self.dims.t0
    }

    /// Evaluates every point (values, and Jacobians if `derivatives`) in parallel into the
    /// fixed slots of `buffers`. Returns false if any output is non-finite.
    fn evaluate_points(&mut self, derivatives: bool) -> bool {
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
    fn describe_non_finite(&self, derivatives: bool) -> String {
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

    fn output_name(&self, func: KindFn, o: usize) -> String {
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

    /// A variable's description ("state `x` at t = 0.25").
    pub fn variable_name(&self, j: usize) -> String {
        let p = &self.problem;
        let t = |tau: f64| self.dims.t0 + tau * (self.dims.tf_fixed - self.dims.t0);
        match self.vars[j] {
            VarCat::State { state, node } => format!(
                "state `{}` at node {node} (t ≈ {:.6})",
                p.states[state as usize].name,
                t(self.node_tau[node as usize])
            ),
            VarCat::Control { control, at } => format!(
                "control `{}` at {at} (t ≈ {:.6})",
                p.controls[control as usize].name,
                t(self.control_tau[at as usize])
            ),
            VarCat::Derivative { state, point } => format!(
                "derivative of state `{}` at point {point} (t ≈ {:.6})",
                p.states[state as usize].name,
                t(self.dyn_tau[point as usize])
            ),
            VarCat::Parameter(k) => format!("parameter `{}`", p.parameters[k as usize].name),
            VarCat::FinalTime => "final time".into(),
        }
    }

    /// A constraint row's description.
    pub fn constraint_name(&self, r: usize) -> String {
        let p = &self.problem;
        match self.rows[r] {
            RowCat::Defect { state, at } => format!(
                "defect of state `{}` at {at}",
                p.states[state as usize].name
            ),
            RowCat::Residual { residual, point } => match &p.dynamics {
                DynamicsForm::Implicit { residuals, .. } => format!(
                    "dynamics residual `{}` at point {point}",
                    residuals[residual as usize].name
                ),
                DynamicsForm::Explicit => String::new(),
            },
            RowCat::Path { constraint, point } => format!(
                "path constraint `{}` at {point}",
                p.path[constraint as usize].name
            ),
            RowCat::Boundary(b) => format!("boundary constraint `{}`", p.boundary[b as usize].name),
        }
    }

    /// Physical constraint rows (and the objective in the last slot) from the point values.
    fn assemble_rows(&mut self) {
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
    fn assemble_jacobian(&mut self) {
        let dur = self.duration();
        let tf_free = self.tf_var.is_some();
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
    fn note_point(&mut self, x: &[f64]) {
        if self.cached_x.as_slice() != x {
            self.cached_x.clear();
            self.cached_x.extend_from_slice(x);
            self.values_ok = None;
            self.jac_ok = None;
        }
    }

    fn ensure_values(&mut self, x: &[f64]) -> bool {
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

    fn ensure_jacobian(&mut self, x: &[f64]) -> bool {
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

    /// Keeps the best iterate seen: smallest scaled constraint violation, then (among
    /// points within 1e-6 of feasibility) the lowest objective.
    fn track_best(&mut self, x: &[f64]) {
        let viol = self.violation();
        let obj = self.rows_phys[self.rows.len()];
        const FEASIBLE: f64 = 1e-6;
        let better = match &self.best {
            None => true,
            Some((bv, bo, _)) => {
                if viol <= FEASIBLE && *bv <= FEASIBLE {
                    obj < *bo
                } else {
                    viol < *bv
                }
            }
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
    fn violation(&self) -> f64 {
        (0..self.rows.len())
            .map(|r| self.row_violation(r))
            .fold(0.0, f64::max)
    }

    /// Scaled bound violation of row `r` (negative inside its bounds).
    fn row_violation(&self, r: usize) -> f64 {
        let g = self.rows_phys[r] * self.row_scale[r];
        (self.gl[r] - g).max(g - self.gu[r])
    }

    /// Row and objective scale factors from the Jacobian at the initial guess; a non-finite
    /// value there is an error naming the point and output.
    fn compute_scaling(&mut self) -> Result<(), OcpError> {
        let x0 = self.x0_scaled.clone();
        self.set_physical(&x0);
        if !self.evaluate_points(true) {
            return Err(OcpError::NonFinite {
                what: self.last_non_finite.clone().unwrap_or_default(),
                context: "at the initial guess".into(),
            });
        }
        self.assemble_rows();
        self.assemble_jacobian();
        let m = self.rows.len();
        let n = self.vars.len();
        let nnz = self.jac_rows.len();
        let mut row_max = vec![0.0f64; m];
        for k in 0..nnz {
            let (r, c) = (self.jac_rows[k] as usize, self.jac_cols[k] as usize);
            row_max[r] = row_max[r].max((self.jac_all[k] * self.range[c]).abs());
        }
        for r in 0..m {
            self.row_scale[r] = match self.rows[r] {
                RowCat::Defect { state, .. } => {
                    let j = self.x_node[0] as usize + state as usize;
                    1.0 / self.range[j]
                }
                _ if self.settings.scale_constraints && row_max[r] > MAX_SCALED_GRADIENT => {
                    MAX_SCALED_GRADIENT / row_max[r]
                }
                _ => 1.0,
            };
        }
        let gmax = (0..n)
            .map(|j| (self.jac_all[nnz + j] * self.range[j]).abs())
            .fold(0.0, f64::max);
        self.objective_scale = if self.settings.scale_objective && gmax > MAX_SCALED_GRADIENT {
            MAX_SCALED_GRADIENT / gmax
        } else {
            1.0
        };
        self.jac_factor = (0..nnz)
            .map(|k| {
                self.row_scale[self.jac_rows[k] as usize] * self.range[self.jac_cols[k] as usize]
            })
            .collect();
        self.gl = (0..m).map(|r| self.gl[r] * self.row_scale[r]).collect();
        self.gu = (0..m).map(|r| self.gu[r] * self.row_scale[r]).collect();
        self.best = None;
        self.cached_x.clear();
        self.values_ok = None;
        self.jac_ok = None;
        self.timing = EvalTiming::default();
        Ok(())
    }

    /// The scaled starting point.
    /// Offers the exact Hessian (built with `HessianMode::Exact`) to the solver, or withholds
    /// it so the solver approximates it.
    pub fn offer_hessian(&mut self, on: bool) {
        self.offer_hessian = on;
    }

    pub fn initial_point(&self) -> &[f64] {
        &self.x0_scaled
    }

    /// The `count` constraint rows most violated at scaled `x`, largest first, each named by
    /// its state, residual, path or boundary constraint and timed by its point (IPOPT's
    /// `inf_pr` is the largest scaled one). Empty when `x` cannot be evaluated.
    pub fn largest_violations(&mut self, x: &[f64], count: usize) -> Vec<RowViolation> {
        if !self.ensure_values(x) {
            return Vec::new();
        }
        let mut v: Vec<(usize, f64)> = (0..self.rows.len())
            .map(|r| (r, self.row_violation(r).max(0.0)))
            .filter(|&(_, e)| e > 0.0)
            .collect();
        v.sort_by(|a, b| b.1.total_cmp(&a.1));
        v.truncate(count);
        let (t0, duration) = (self.dims.t0, self.duration());
        let at = |tau: f64| t0 + tau * duration;
        v.into_iter()
            .map(|(r, scaled)| {
                let (constraint, time) = match self.rows[r] {
                    RowCat::Defect { state, at: k } => (
                        format!("defect of `{}`", self.problem.states[state as usize].name),
                        Some(at(self.defect_tau[k as usize])),
                    ),
                    RowCat::Residual { residual, point } => {
                        let name = match &self.problem.dynamics {
                            DynamicsForm::Implicit { residuals, .. } => {
                                residuals[residual as usize].name.clone()
                            }
                            DynamicsForm::Explicit => residual.to_string(),
                        };
                        (
                            format!("residual `{name}`"),
                            Some(at(self.dyn_tau[point as usize])),
                        )
                    }
                    RowCat::Path { constraint, point } => {
                        let taus = if self.path_tau.is_empty() {
                            &self.dyn_tau
                        } else {
                            &self.path_tau
                        };
                        (
                            format!("path `{}`", self.problem.path[constraint as usize].name),
                            Some(at(taus[point as usize])),
                        )
                    }
                    RowCat::Boundary(b) => (
                        format!("boundary `{}`", self.problem.boundary[b as usize].name),
                        None,
                    ),
                };
                RowViolation {
                    constraint,
                    time,
                    scaled,
                    physical: scaled / self.row_scale[r],
                }
            })
            .collect()
    }

    /// The best iterate seen (scaled), if any evaluation succeeded.
    pub fn best_iterate(&self) -> Option<&[f64]> {
        self.best.as_ref().map(|(_, _, x)| x.as_slice())
    }

    pub fn timing(&self) -> EvalTiming {
        self.timing
    }

    pub(crate) fn problem(&self) -> &OcpProblem {
        &self.problem
    }

    /// Physical values of all variables at scaled `x`.
    pub fn physical(&self, x: &[f64]) -> Vec<f64> {
        (0..x.len())
            .map(|j| self.center[j] + self.range[j] * x[j])
            .collect()
    }

    /// Objective terms (integrals then endpoint terms, physical units) at scaled `x`.
    pub fn objective_terms(&mut self, x: &[f64]) -> Option<Vec<f64>> {
        if !self.ensure_values(x) {
            return None;
        }
        let dur = self.duration();
        let mut terms = vec![0.0; self.dims.nl + self.dims.nm];
        for (t, &term) in self.outs.iter().zip(&self.out_objective_term) {
            if term != usize::MAX {
                let k = &self.kinds[t.kind as usize];
                let v =
                    self.buffers.vals[t.kind as usize][t.point as usize * k.n_out + t.out as usize];
                terms[term] += if t.duration { t.coef * dur } else { t.coef } * v;
            }
        }
        Some(terms)
    }

    /// Physical multipliers of the constraint rows, from the solver's scaled multipliers.
    pub(crate) fn physical_multipliers(&self, lambda: &[f64]) -> Vec<f64> {
        (0..lambda.len())
            .map(|r| lambda[r] * self.row_scale[r] / self.objective_scale)
            .collect()
    }

    /// Dimensions of the per-point Jacobians: (kind label, points, inputs, outputs, nonzeros,
    /// dual passes), for reports and benchmarks.
    pub fn point_structure(&self) -> Vec<(String, usize, usize, usize, usize, usize)> {
        self.kinds
            .iter()
            .map(|k| {
                let label = match k.func {
                    KindFn::Node {
                        dynamics: true,
                        path: true,
                    } => "dynamics+path",
                    KindFn::Node { dynamics: true, .. } => "dynamics",
                    KindFn::Node { .. } => "path",
                    KindFn::Endpoints => "endpoints",
                };
                (
                    label.to_string(),
                    k.num_points(),
                    k.n_in,
                    k.n_out,
                    k.nnz(),
                    k.passes.len(),
                )
            })
            .collect()
    }

    pub(crate) fn layout(&self) -> Layout<'_> {
        Layout {
            x_node: &self.x_node,
            u_at: &self.u_at,
            xd_at: &self.xd_at,
            p_start: self.p_start as usize,
            tf_var: self.tf_var.map(|v| v as usize),
            rows: &self.rows,
        }
    }
}

/// A violated constraint row, named ([`Transcribed::largest_violations`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RowViolation {
    /// What the row is: ``defect of `q` ``, ``path `name` ``, ``residual `name` ``,
    /// ``boundary `name` ``.
    pub constraint: String,
    /// The time of the row's point (s); `None` for a boundary constraint.
    pub time: Option<f64>,
    /// The violation in the NLP's scaled units.
    pub scaled: f64,
    /// The violation in the row's physical units.
    pub physical: f64,
}

/// Where things live in the NLP (for building the solution tables).
pub(crate) struct Layout<'a> {
    pub x_node: &'a [u32],
    pub u_at: &'a [u32],
    pub xd_at: &'a [u32],
    pub p_start: usize,
    pub tf_var: Option<usize>,
    rows: &'a [RowCat],
}

/// A row's group for the multiplier tables.
pub(crate) enum RowGroup {
    Defect { state: usize, at: usize },
    Residual { residual: usize, point: usize },
    Path { constraint: usize, point: usize },
    Boundary(usize),
}

impl Layout<'_> {
    pub fn row_group(&self, r: usize) -> RowGroup {
        match self.rows[r] {
            RowCat::Defect { state, at } => RowGroup::Defect {
                state: state as usize,
                at: at as usize,
            },
            RowCat::Residual { residual, point } => RowGroup::Residual {
                residual: residual as usize,
                point: point as usize,
            },
            RowCat::Path { constraint, point } => RowGroup::Path {
                constraint: constraint as usize,
                point: point as usize,
            },
            RowCat::Boundary(b) => RowGroup::Boundary(b as usize),
        }
    }
}

impl<F: OcpFunctions> Nlp for Transcribed<'_, F> {
    fn num_variables(&self) -> usize {
        self.vars.len()
    }
    fn num_constraints(&self) -> usize {
        self.rows.len()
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
        Some(self.objective_scale * self.rows_phys[self.rows.len()])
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
