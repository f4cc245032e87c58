//! Generic optimal control by direct collocation (knows nothing of biomechanics).
//!
//! An [`OcpProblem`] (variables, bounds in physical units, constraints, objective terms) plus
//! user functions ([`OcpFunctions`], written once over [`spatial::Scalar`]) is transcribed
//! ([`Transcribed`]: trapezoidal or flipped Legendre–Gauss–Radau of any degree) into a scaled,
//! sparse NLP with exact derivatives from dual numbers, and solved by an [`NlpSolver`]
//! ([`IpoptSolver`]). [`solve`] does all of it and returns a [`Solution`] with `.sto` tables
//! and a JSON summary. The `add_*` methods return typed handles ([`StateId`], [`ControlId`],
//! [`ParameterId`], ...) through which a solution is read ([`Solution::state`]).
//!
//! ```no_run
//! use ocp::{solve, Bounds, FinalTime, Guess, IpoptSolver, NoProgress, OcpFunctions,
//!           OcpProblem, OcpSettings, Point, Endpoints, SolveControl, Transcription};
//! use spatial::Scalar;
//!
//! /// Minimum-time double integrator: ẋ = v, v̇ = u, |u| ≤ 1, from rest at 0 to rest at 1.
//! struct DoubleIntegrator;
//! impl OcpFunctions for DoubleIntegrator {
//!     fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
//!         out[0] = pt.x[1];
//!         out[1] = pt.u[0];
//!     }
//!     fn mayer<T: Scalar>(&self, ends: &Endpoints<'_, T>, out: &mut [T]) {
//!         out[0] = ends.tf;
//!     }
//! }
//!
//! let mut p = OcpProblem::new(0.0, FinalTime::Free { bounds: Bounds::new(0.1, 10.0), guess: 1.0 });
//! p.add_state("x", Bounds::new(-10.0, 10.0), Bounds::fixed(0.0), Bounds::fixed(1.0));
//! let v = p.add_state("v", Bounds::new(-10.0, 10.0), Bounds::fixed(0.0), Bounds::fixed(0.0));
//! let u = p.add_control("u", Bounds::new(-1.0, 1.0));
//! p.add_endpoint_term("final_time");
//! let settings = OcpSettings { transcription: Transcription::Radau { degree: 3 }, intervals: 30, ..Default::default() };
//! let mut progress = NoProgress;
//! let control = SolveControl { progress: &mut progress, stop: Some(ocp::interrupt::sigint_flag()) };
//! let solution = solve(&p, &DoubleIntegrator, &Guess::default(), &settings,
//!                      &mut IpoptSolver::default(), control).expect("solved");
//! assert!((solution.final_time - 2.0).abs() < 1e-3); // t_f = 2√(d/u_max)
//! let (speed, force) = (solution.state(v), solution.control(u)); // read through the handles
//! assert!(speed.iter().all(|s| *s >= -1e-6) && force[0] > 0.99);
//! solution.write(std::path::Path::new("out"), "double_integrator").expect("written");
//! ```
//!
//! Choices: Hessian by IPOPT's limited-memory quasi-Newton (the papers' choice, the default)
//! or exact ([`HessianMode::Exact`]: reverse sweeps over a tape of dual numbers,
//! [`spatial::tape`], per point kind with its own detected and coloured pattern; optionally
//! after [`OcpSettings::limited_memory_iterations`] limited-memory iterations, or as soon as
//! they are nearly feasible, [`OcpSettings::hand_over_infeasibility`], warm-started or restarted
//! from the best iterate, [`HandOver`]);
//! Hermite–Simpson is not provided; dynamics explicit, implicit or semi-implicit
//! ([`DynamicsForm::Implicit`]'s `explicit` list: q̇ = v and first-order muscle dynamics need
//! no ẋ variables, only q̈ do, as in the 2022 paper); path constraints at every node
//! (trapezoidal) or at interval starts (Radau, as the paper); Radau controls are constant per
//! interval (the paper's choice; it makes the scheme second order on controlled problems, fifth
//! order on uncontrolled ones at degree 3, see the tests); derivatives by `Dual<16>` passes
//! over coloured columns, each user function (dynamics, integrand, path, endpoint) coloured on
//! its own. Ctrl-C through [`interrupt::sigint_flag`] (a `signal(2)` handler setting an atomic
//! flag, no new dependency) or any caller-owned `AtomicBool` in [`SolveControl::stop`]. IPOPT
//! solves in one process are serialised (Debian's sequential MUMPS is not reentrant).

// Index loops over parallel arrays (rows, columns, lanes) read as the equations they implement.
#![allow(clippy::needless_range_loop)]

pub mod collocation;
pub mod interrupt;
mod ipopt;
mod nlp;
mod problem;
pub mod process;
mod solution;
mod transcription;
pub mod workspace;

pub use ipopt::{IpoptSettings, IpoptSolver, IpoptValue};
pub use nlp::{
    IterationInfo, Nlp, NlpResult, NlpSolver, NoProgress, ProgressSink, SolveControl, SolveStatus,
    Start,
};
pub use problem::{
    BoundaryId, Bounds, ConstraintInfo, ControlId, DynamicsForm, EndpointTermId, Endpoints,
    FinalTime, Guess, IntegralId, OcpFunctions, OcpProblem, ParameterId, PathId, Point, StateId,
    StateInfo, VariableInfo,
};
pub use solution::{Solution, SolveTiming, Table};
pub use transcription::{
    EvalTiming, HandOver, HessianCheck, HessianMode, OcpSettings, RowViolation, Transcribed,
    Transcription, LANES, RESTART_MU,
};
pub use workspace::{with_thread_workspace, WorkspaceId};

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Errors of problem binding, transcription and solving.
#[derive(Debug, thiserror::Error)]
pub enum OcpError {
    #[error("inconsistent bounds on {variable}: lower {lower} > upper {upper} (or NaN)")]
    InconsistentBounds {
        variable: String,
        lower: f64,
        upper: f64,
    },
    #[error("initial guess of {variable} at t = {time} is {value}, outside its bounds [{lower}, {upper}]")]
    GuessOutsideBounds {
        variable: String,
        time: f64,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error("bad initial guess: {0}")]
    BadGuess(String),
    #[error("bad problem: {0}")]
    BadProblem(String),
    #[error("bad settings: {0}")]
    BadSettings(String),
    #[error("non-finite value {context}: {what}")]
    NonFinite { what: String, context: String },
    #[error("IPOPT rejected option `{name}` = {value}")]
    IpoptOption { name: String, value: String },
    #[error("IPOPT: {0}")]
    Ipopt(String),
    /// The solver stopped without converging; the partial solution (best iterate) is attached.
    #[error("not solved: {status:?} after {} iterations (partial solution attached){}", partial.iterations,
        partial.non_finite.as_ref().map(|w| format!("; last non-finite evaluation: {w}")).unwrap_or_default())]
    NotSolved {
        status: SolveStatus,
        partial: Box<Solution>,
    },
    #[error("cannot write `{path}`: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A solution table that could not be written (the error names the file or the table).
    #[error(transparent)]
    Table(#[from] table::TableError),
}

/// Transcribes `problem` with `settings`, solves it with `solver` from `guess`, and returns the
/// solution in physical units. A solver that stops without converging gives
/// [`OcpError::NotSolved`] carrying the best iterate as a partial solution.
pub fn solve<F: OcpFunctions>(
    problem: &OcpProblem,
    functions: &F,
    guess: &Guess,
    settings: &OcpSettings,
    solver: &mut dyn NlpSolver,
    control: SolveControl<'_>,
) -> Result<Solution, OcpError> {
    let start = Instant::now();
    let mut tr = Transcribed::new(problem, functions, guess, settings)?;
    let x0 = tr.initial_point().to_vec();
    let switch = settings.hessian == HessianMode::Exact && settings.limited_memory_iterations > 0;
    let mut exact_from = None;
    let result = if switch {
        let SolveControl { progress, stop } = control;
        tr.offer_hessian(false);
        solver.limit_iterations(Some(settings.limited_memory_iterations));
        let mut last_elapsed = 0.0;
        let mut hand_over = HandOverWatch::new(settings.hand_over_infeasibility);
        let first_stop = AtomicBool::new(false);
        let mut recorded = |info: &IterationInfo| {
            last_elapsed = info.elapsed_s;
            progress.iteration(info);
            let asked = stop.is_some_and(|s| s.load(Ordering::Relaxed));
            if asked || hand_over.observe(info) {
                first_stop.store(true, Ordering::Relaxed);
            }
        };
        let first = solver.solve(
            &mut tr,
            &x0,
            SolveControl {
                progress: &mut recorded,
                stop: Some(&first_stop),
            },
        );
        solver.limit_iterations(None);
        let first = first?;
        // Only the limit set here or the infeasibility criterion hands over: a solve that
        // converged, failed, was stopped or ran into the solver's own iteration limit first
        // ends there.
        let stopped = stop.is_some_and(|s| s.load(Ordering::Relaxed));
        let handed_over = match first.status {
            SolveStatus::MaxIterations => first.iterations >= settings.limited_memory_iterations,
            SolveStatus::UserRequestedStop => hand_over.met,
            _ => false,
        };
        if !handed_over || stopped {
            first
        } else {
            tr.offer_hessian(true);
            let from = match settings.hand_over {
                HandOver::Warm => {
                    solver.set_start(Start::warm(&first));
                    first.x.clone()
                }
                HandOver::Restart => {
                    solver.set_start(Start::Near { mu: RESTART_MU });
                    tr.best_iterate().unwrap_or(&first.x).to_vec()
                }
            };
            let offset = first.iterations;
            exact_from = Some(offset);
            // The second solve continues the first's iteration count and clock.
            let mut shifted = |info: &IterationInfo| {
                let mut i = *info;
                i.iteration += offset;
                i.elapsed_s += last_elapsed;
                progress.iteration(&i);
            };
            let second = solver.solve(
                &mut tr,
                &from,
                SolveControl {
                    progress: &mut shifted,
                    stop,
                },
            );
            solver.set_start(Start::Cold);
            let mut second = second?;
            second.iterations += offset;
            second
        }
    } else {
        solver.solve(&mut tr, &x0, control)?
    };
    let mut solution = Solution::from_result(&mut tr, &result, start.elapsed().as_secs_f64());
    solution.exact_hessian_from = exact_from;
    if result.status.is_converged() {
        Ok(solution)
    } else {
        Err(OcpError::NotSolved {
            status: result.status,
            partial: Box::new(solution),
        })
    }
}

/// The limited-memory phase's hand-over test ([`OcpSettings::hand_over_infeasibility`]): met
/// once [`HAND_OVER_RUN`] consecutive iterations, outside IPOPT's restoration phase, have a
/// primal infeasibility at or below the threshold. A run, not one iterate, because the
/// limited-memory iterates of the contact problems swing by orders of magnitude from one
/// iteration to the next, and a Newton phase started from a single lucky iterate inherits the
/// swing.
struct HandOverWatch {
    threshold: f64,
    run: usize,
    met: bool,
}

/// Consecutive nearly feasible iterations that [`HandOverWatch`] asks for.
pub const HAND_OVER_RUN: usize = 5;

impl HandOverWatch {
    fn new(threshold: f64) -> Self {
        Self {
            threshold,
            run: 0,
            met: false,
        }
    }

    /// Records one iteration; `true` once the test is met.
    fn observe(&mut self, info: &IterationInfo) -> bool {
        if self.threshold > 0.0 && !info.restoration && info.primal_infeasibility <= self.threshold
        {
            self.run += 1;
        } else {
            self.run = 0;
        }
        self.met |= self.run >= HAND_OVER_RUN;
        self.met
    }
}
