//! Direct collocation: the [`OcpProblem`] becomes a sparse NLP ([`Transcribed`], an [`Nlp`](crate::Nlp)).
//!
//! [`Transcribed::new`] runs the transcription's steps in order, one concern per file:
//! - `layout`: where every NLP variable and constraint row lives, the variables' bounds and
//!   starting values, the point kinds and their inputs;
//! - `scheme`: the mesh, the trapezoidal or flipped-Radau coefficients, and the rows they give
//!   (defects, residuals, path and boundary constraints) with the objective's quadrature;
//! - `sparsity`: the per-point Jacobian patterns, detected by sampling, coloured into dual
//!   passes, and the NLP Jacobian's pattern;
//! - `scaling`: variables to [−1, 1], Betts's defect scaling and gradient-based row and
//!   objective scaling;
//! - `evaluation`: the points evaluated in parallel, rows, objective and Jacobian assembled
//!   from them (the [`Nlp`](crate::Nlp) implementation);
//! - `hessian`: the exact Hessian of the Lagrangian (`HessianMode::Exact`).
//!
//! Trapezoidal (2018 abstract): states, controls (and ẋ if implicit) at the N + 1 mesh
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
//! Scaling (internal): bounded variables live in [−1, 1] and defect rows are divided by their
//! state's range (Betts); other rows and the objective are scaled down so their largest
//! gradient at the initial guess is at most 100 (IPOPT's `nlp_scaling_max_gradient`).

use crate::problem::{DynamicsForm, Guess, OcpFunctions, OcpProblem};
use crate::OcpError;
use evaluation::{Buffers, Workspace};
use layout::{Dims, Kind, KindFn, Layout, PointPlacement, RowCat, VarCat, VariableValues};
use scheme::{LinTerm, OutTerm, Rows, Scheme};
use serde::{Deserialize, Serialize};
use spatial::Dual;
use std::sync::Mutex;

mod evaluation;
mod hessian;
mod layout;
mod scaling;
mod scheme;
mod sparsity;

use evaluation::eval_point;
pub use hessian::HessianCheck;
pub(crate) use layout::RowGroup;
use sparsity::{sparsity_sample, SplitMix};

/// Dual-number width: derivative directions per pass.
pub const LANES: usize = 16;
type D = Dual<LANES>;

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
    /// exact one, started as [`OcpSettings::hand_over`] says (0: exact from the start). Far
    /// from the solution the exact Hessian of a contact-rich problem is strongly indefinite, and IPOPT's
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
    /// How the exact phase starts from the limited-memory one.
    pub hand_over: HandOver,
}

/// How the exact-Hessian phase of [`OcpSettings::limited_memory_iterations`] starts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HandOver {
    /// From the last limited-memory iterate, with its multipliers and barrier parameter.
    #[default]
    Warm,
    /// From the best limited-memory iterate (the one a stopped solve would write), with the
    /// solver's own multiplier estimates and a small barrier parameter
    /// ([`crate::Start::Near`] at [`RESTART_MU`]). A limited-memory solve of the contact-rich
    /// tracking problems can stall near its optimum: its dual infeasibility swings from one
    /// iteration to the next while the objective barely moves, so its last iterate and its
    /// multipliers are a poor start for Newton steps, and the best iterate with fresh
    /// multipliers is a good one.
    Restart,
}

/// The barrier parameter at which a [`HandOver::Restart`] starts: below the tolerances the
/// studies solve to, so the restart does not pull a nearly optimal point back to the interior.
pub const RESTART_MU: f64 = 1e-6;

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
            hand_over: HandOver::Warm,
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
    /// Where every variable and row lives, and the times of the points.
    layout: Layout,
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
        let dims = Dims::new(problem, guess)?;
        let scheme = Scheme::new(settings);
        let (layout, points) = Layout::place_variables(&dims, &scheme);
        let values = layout.bounds_and_guess(problem, guess, &dims)?;
        let mut tr = Self::assemble(problem, functions, settings, dims, scheme, layout, points)?;
        tr.start_from(&values);
        tr.detect_sparsity(&values.xl, &values.xu, &values.x0);
        tr.allocate_buffers();
        tr.build_structure();
        if settings.hessian == HessianMode::Exact {
            tr.build_hessian(&values.xl, &values.xu, &values.x0);
        }
        tr.scale_bounds_and_start(&values);
        tr.compute_scaling()?;
        Ok(tr)
    }

    /// Builds the point kinds and the scheme's rows on the layout, starts the evaluation
    /// threads, and gathers everything into a transcription whose sparsity, buffers and
    /// scaling are still to be computed.
    fn assemble(
        problem: &OcpProblem,
        functions: &'f F,
        settings: &OcpSettings,
        dims: Dims,
        scheme: Scheme,
        mut layout: Layout,
        points: PointPlacement,
    ) -> Result<Self, OcpError> {
        let (kinds, kind_ids) = points.into_kinds(&dims, &layout, &scheme);
        let Rows {
            rows,
            gl,
            gu,
            lins,
            outs,
            objective_term,
        } = scheme.constraint_rows(problem, &dims, &layout, kind_ids);
        layout.rows = rows;
        let (pool, workspaces) = evaluation::workers(settings.threads, &kinds)?;
        let m = layout.rows.len();
        Ok(Self {
            functions,
            problem: problem.clone(),
            dims,
            settings: settings.clone(),
            layout,
            center: vec![],
            range: vec![],
            xl: vec![],
            xu: vec![],
            gl,
            gu,
            row_scale: vec![1.0; m],
            objective_scale: 1.0,
            kinds,
            lins,
            outs,
            out_objective_term: objective_term,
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
            x_phys: vec![],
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
        })
    }

    /// Takes the variables' scaling centres and ranges, and the guess as the physical point,
    /// from `values` (sparsity detection samples around it).
    fn start_from(&mut self, values: &VariableValues) {
        self.center = values.center.clone();
        self.range = values.range.clone();
        self.x_phys = values.x0.clone();
    }

    /// Offers the exact Hessian (built with `HessianMode::Exact`) to the solver, or withholds
    /// it so the solver approximates it.
    pub fn offer_hessian(&mut self, on: bool) {
        self.offer_hessian = on;
    }

    /// The scaled starting point.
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
        let mut v: Vec<(usize, f64)> = (0..self.layout.rows.len())
            .map(|r| (r, self.row_violation(r).max(0.0)))
            .filter(|&(_, e)| e > 0.0)
            .collect();
        v.sort_by(|a, b| b.1.total_cmp(&a.1));
        v.truncate(count);
        let (t0, duration) = (self.dims.t0, self.duration());
        let at = |tau: f64| t0 + tau * duration;
        v.into_iter()
            .map(|(r, scaled)| {
                let (constraint, time) = match self.layout.rows[r] {
                    RowCat::Defect { state, at: k } => (
                        format!("defect of `{}`", self.problem.states[state as usize].name),
                        Some(at(self.layout.defect_tau[k as usize])),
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
                            Some(at(self.layout.dyn_tau[point as usize])),
                        )
                    }
                    RowCat::Path { constraint, point } => {
                        let taus = if self.layout.path_tau.is_empty() {
                            &self.layout.dyn_tau
                        } else {
                            &self.layout.path_tau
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

    pub(crate) fn layout(&self) -> &Layout {
        &self.layout
    }

    /// A variable's description ("state `x` at t = 0.25").
    pub fn variable_name(&self, j: usize) -> String {
        let p = &self.problem;
        let t = |tau: f64| self.dims.t0 + tau * (self.dims.tf_fixed - self.dims.t0);
        match self.layout.vars[j] {
            VarCat::State { state, node } => format!(
                "state `{}` at node {node} (t ≈ {:.6})",
                p.states[state as usize].name,
                t(self.layout.node_tau[node as usize])
            ),
            VarCat::Control { control, at } => format!(
                "control `{}` at {at} (t ≈ {:.6})",
                p.controls[control as usize].name,
                t(self.layout.control_tau[at as usize])
            ),
            VarCat::Derivative { state, point } => format!(
                "derivative of state `{}` at point {point} (t ≈ {:.6})",
                p.states[state as usize].name,
                t(self.layout.dyn_tau[point as usize])
            ),
            VarCat::Parameter(k) => format!("parameter `{}`", p.parameters[k as usize].name),
            VarCat::FinalTime => "final time".into(),
        }
    }

    /// A constraint row's description.
    pub fn constraint_name(&self, r: usize) -> String {
        let p = &self.problem;
        match self.layout.rows[r] {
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
