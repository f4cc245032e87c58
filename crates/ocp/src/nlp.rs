//! The nonlinear program seen by a solver, and the solver abstraction (Moco's problem/solver
//! split): a transcription implements [`Nlp`], a back end such as [`crate::IpoptSolver`]
//! implements [`NlpSolver`].

use serde::Serialize;
use std::sync::atomic::AtomicBool;

/// A smooth NLP: minimise f(x) subject to g_l ≤ g(x) ≤ g_u, x_l ≤ x ≤ x_u, with a sparse
/// constraint Jacobian whose structure is fixed. Evaluations return `false` when the point
/// cannot be evaluated (a NaN from a user function); the solver then backtracks.
pub trait Nlp {
    fn num_variables(&self) -> usize;
    fn num_constraints(&self) -> usize;
    /// Variable bounds `(lower, upper)`, each of length `n`; infinite means unbounded.
    fn variable_bounds(&self) -> (&[f64], &[f64]);
    /// Constraint bounds `(lower, upper)`, each of length `m`.
    fn constraint_bounds(&self) -> (&[f64], &[f64]);
    /// The (row, column) pairs of the Jacobian nonzeros, no duplicates.
    fn jacobian_structure(&self) -> (&[u32], &[u32]);
    /// The factor the objective was multiplied by (so progress reports physical units).
    fn objective_scale(&self) -> f64 {
        1.0
    }
    fn eval_f(&mut self, x: &[f64]) -> Option<f64>;
    fn eval_grad_f(&mut self, x: &[f64], grad: &mut [f64]) -> bool;
    fn eval_g(&mut self, x: &[f64], g: &mut [f64]) -> bool;
    /// Jacobian values in the order of [`Nlp::jacobian_structure`].
    fn eval_jac_g(&mut self, x: &[f64], values: &mut [f64]) -> bool;
    /// The (row, column) pairs, row ≥ column, of the Lagrangian Hessian's lower triangle, no
    /// duplicates; `None` when the NLP has no Hessian (the solver then approximates it).
    fn hessian_structure(&self) -> Option<(&[u32], &[u32])> {
        None
    }
    /// The Hessian of `obj_factor · f(x) + Σ λᵢ gᵢ(x)` in the order of
    /// [`Nlp::hessian_structure`].
    fn eval_h(
        &mut self,
        _x: &[f64],
        _obj_factor: f64,
        _lambda: &[f64],
        _values: &mut [f64],
    ) -> bool {
        false
    }
}

/// Solver outcome in words (IPOPT's `ApplicationReturnStatus`, Clarabel-style tiers).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum SolveStatus {
    Solved,
    SolvedToAcceptableLevel,
    Infeasible,
    SearchDirectionTooSmall,
    Diverging,
    UserRequestedStop,
    FeasiblePointFound,
    MaxIterations,
    MaxTime,
    RestorationFailed,
    ErrorInStepComputation,
    NotEnoughDegreesOfFreedom,
    InvalidProblemDefinition,
    InvalidOption,
    InvalidNumberDetected,
    InternalError,
}

impl SolveStatus {
    /// `true` for the converged tiers (solved, or solved to IPOPT's acceptable tolerances).
    pub fn is_converged(self) -> bool {
        matches!(self, Self::Solved | Self::SolvedToAcceptableLevel)
    }
}

/// One solver iteration, streamed to a [`ProgressSink`].
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct IterationInfo {
    pub iteration: usize,
    /// Objective in physical units (unscaled).
    pub objective: f64,
    /// Primal infeasibility (of the scaled NLP, as IPOPT reports it).
    pub primal_infeasibility: f64,
    pub dual_infeasibility: f64,
    /// Barrier parameter μ.
    pub mu: f64,
    /// `true` inside IPOPT's restoration phase.
    pub restoration: bool,
    /// Wall time since the solve started, seconds.
    pub elapsed_s: f64,
}

/// Receives progress; the library never prints. Closures `FnMut(&IterationInfo)` are sinks.
pub trait ProgressSink {
    fn iteration(&mut self, info: &IterationInfo);
}

impl<F: FnMut(&IterationInfo)> ProgressSink for F {
    fn iteration(&mut self, info: &IterationInfo) {
        self(info)
    }
}

/// A sink that discards everything.
pub struct NoProgress;
impl ProgressSink for NoProgress {
    fn iteration(&mut self, _: &IterationInfo) {}
}

/// What a solver returns: the final iterate and multipliers, whatever the status.
#[derive(Clone, Debug)]
pub struct NlpResult {
    pub status: SolveStatus,
    pub x: Vec<f64>,
    /// Constraint multipliers (IPOPT's sign convention: L = f + λᵀg).
    pub lambda: Vec<f64>,
    pub objective: f64,
    pub iterations: usize,
    /// Bound multipliers of the variables' lower and upper bounds.
    pub z_lower: Vec<f64>,
    pub z_upper: Vec<f64>,
    /// The barrier parameter at the last iteration (NaN if none ran).
    pub mu: f64,
}

/// How a solve starts from its primal point.
#[derive(Clone, Debug, Default)]
pub enum Start {
    /// The back end's own initial multipliers and barrier parameter.
    #[default]
    Cold,
    /// A previous solve's multipliers and barrier parameter ([`NlpResult`]'s `lambda`,
    /// `z_lower`, `z_upper`, `mu`), the primal point barely pushed off its bounds.
    Warm {
        lambda: Vec<f64>,
        z_lower: Vec<f64>,
        z_upper: Vec<f64>,
        mu: f64,
    },
    /// Near a solution, without multipliers: the back end estimates them itself (IPOPT: least
    /// squares for the constraints' multipliers), the barrier parameter starts at `mu` and the
    /// primal point is barely pushed off its bounds, so the first iterations neither leave the
    /// point nor trust multipliers of another Hessian approximation.
    Near { mu: f64 },
}

impl Start {
    /// A warm start from `from`'s dual point and barrier parameter.
    pub fn warm(from: &NlpResult) -> Self {
        Start::Warm {
            lambda: from.lambda.clone(),
            z_lower: from.z_lower.clone(),
            z_upper: from.z_upper.clone(),
            mu: from.mu,
        }
    }
}

/// Per-solve controls passed by the caller: where progress goes and a stop flag (set by a
/// Ctrl-C handler, see [`crate::interrupt`], or by any other thread).
pub struct SolveControl<'a> {
    pub progress: &'a mut dyn ProgressSink,
    pub stop: Option<&'a AtomicBool>,
}

/// A back end that solves an [`Nlp`] from a starting point.
pub trait NlpSolver {
    /// Error for problems the back end rejects before iterating (bad option, setup failure).
    fn solve(
        &mut self,
        nlp: &mut dyn Nlp,
        x0: &[f64],
        control: SolveControl<'_>,
    ) -> Result<NlpResult, crate::OcpError>;
    /// How the next solves start ([`Start`]). Back ends that cannot warm start ignore it.
    fn set_start(&mut self, _start: Start) {}
    /// Stop the next solves after `max` iterations with [`SolveStatus::MaxIterations`]
    /// (`None`: the back end's own limit).
    fn limit_iterations(&mut self, _max: Option<usize>) {}
}
