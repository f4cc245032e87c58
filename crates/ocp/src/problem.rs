//! The problem description (what to solve, Moco's `MocoProblem`): variables with bounds in
//! physical units, the dynamics form, constraints and objective terms, and the user functions
//! ([`OcpFunctions`]) written once over [`Scalar`].

use crate::OcpError;
use serde::{Deserialize, Serialize};
use spatial::Scalar;
use std::collections::BTreeMap;

/// A closed interval; infinite ends mean unbounded.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub lower: f64,
    pub upper: f64,
}

impl Bounds {
    pub const FREE: Bounds = Bounds {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
    };
    pub fn new(lower: f64, upper: f64) -> Self {
        Self { lower, upper }
    }
    pub fn fixed(value: f64) -> Self {
        Self::new(value, value)
    }
    pub fn is_finite(&self) -> bool {
        self.lower.is_finite() && self.upper.is_finite()
    }
    pub fn contains(&self, v: f64) -> bool {
        v >= self.lower && v <= self.upper
    }
    /// The intersection (initial/final bounds tighten phase bounds, as in Moco).
    pub fn intersect(&self, o: &Bounds) -> Bounds {
        Bounds::new(self.lower.max(o.lower), self.upper.min(o.upper))
    }
    /// A default guess: the midpoint if bounded, else 0 moved into the interval.
    pub fn default_guess(&self) -> f64 {
        if self.is_finite() {
            0.5 * (self.lower + self.upper)
        } else {
            0f64.clamp(self.lower.min(self.upper), self.upper.max(self.lower))
        }
    }
}

/// A state: phase bounds, optional initial and final bounds, optional scale (else from bounds).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StateInfo {
    pub name: String,
    pub bounds: Bounds,
    pub initial: Bounds,
    pub final_: Bounds,
    /// Scaling r of x = r·x̃ in the NLP; `None`: the half-range of finite bounds, else 1.
    pub scale: Option<f64>,
}

/// A control or static parameter.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VariableInfo {
    pub name: String,
    pub bounds: Bounds,
    /// As [`StateInfo::scale`].
    pub scale: Option<f64>,
}

/// A named constraint row with bounds (equality when lower == upper).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ConstraintInfo {
    pub name: String,
    pub bounds: Bounds,
}

/// How the dynamics are given.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum DynamicsForm {
    /// ẋ = f(x, u, p, t): [`OcpFunctions::dynamics`] writes ẋ.
    Explicit,
    /// f(x, ẋ, u, p, t) = 0, semi-implicit: for every state not listed in `explicit`, ẋ is a
    /// variable at each collocation point (bounds from `state_derivative_bounds`, one entry per
    /// state, entries of explicit states unused; e.g. accelerations as in the 2022 paper);
    /// [`OcpFunctions::explicit_dynamics`] gives ẋ of the `explicit` states (q̇ = v, activation
    /// dynamics), which then need no variables; [`OcpFunctions::dynamics`] writes the `residuals`
    /// (names and bounds; usually equalities at 0) and sees the full ẋ.
    Implicit {
        state_derivative_bounds: Vec<Bounds>,
        residuals: Vec<ConstraintInfo>,
        explicit: Vec<usize>,
    },
}

/// Final time: fixed, or free within bounds (the initial time is fixed).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub enum FinalTime {
    Fixed(f64),
    Free { bounds: Bounds, guess: f64 },
}

/// Declares a handle type: a `Copy` newtype over a position in one of [`OcpProblem`]'s lists,
/// made only by the matching `add_*` method.
macro_rules! handle {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub struct $name(usize);

        impl $name {
            /// The position in the problem's list (and so the column in the solution's table).
            pub fn index(self) -> usize {
                self.0
            }
        }
    };
}

handle! {
    /// A state of an [`OcpProblem`], from [`OcpProblem::add_state`]; the position in `x` and
    /// the column of [`crate::Solution::states`].
    StateId
}
handle! {
    /// A control of an [`OcpProblem`], from [`OcpProblem::add_control`]; the position in `u`
    /// and the column of [`crate::Solution::controls`].
    ControlId
}
handle! {
    /// A static parameter of an [`OcpProblem`], from [`OcpProblem::add_parameter`]; the
    /// position in `p` and in [`crate::Solution::parameters`].
    ParameterId
}
handle! {
    /// A path constraint of an [`OcpProblem`], from [`OcpProblem::add_path_constraint`]; the
    /// row [`OcpFunctions::path`] writes.
    PathId
}
handle! {
    /// A boundary constraint of an [`OcpProblem`], from
    /// [`OcpProblem::add_boundary_constraint`]; the row [`OcpFunctions::boundary`] writes.
    BoundaryId
}
handle! {
    /// A Lagrange term of an [`OcpProblem`], from [`OcpProblem::add_integral`]; the row
    /// [`OcpFunctions::integrand`] writes.
    IntegralId
}
handle! {
    /// A Mayer term of an [`OcpProblem`], from [`OcpProblem::add_endpoint_term`]; the row
    /// [`OcpFunctions::mayer`] writes.
    EndpointTermId
}

/// An optimal control problem in physical units (serialisable; functions supplied separately).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct OcpProblem {
    pub initial_time: f64,
    pub final_time: FinalTime,
    pub states: Vec<StateInfo>,
    pub controls: Vec<VariableInfo>,
    pub parameters: Vec<VariableInfo>,
    pub dynamics: DynamicsForm,
    /// Path constraints (written by [`OcpFunctions::path`]).
    pub path: Vec<ConstraintInfo>,
    /// Boundary constraints on (t0, tf, x(t0), x(tf), p) (written by [`OcpFunctions::boundary`]).
    pub boundary: Vec<ConstraintInfo>,
    /// Names of the Lagrange terms ∫ L_i dt (written by [`OcpFunctions::integrand`]).
    pub integrals: Vec<String>,
    /// Names of the Mayer terms (written by [`OcpFunctions::mayer`]).
    pub endpoint_terms: Vec<String>,
}

impl OcpProblem {
    pub fn new(initial_time: f64, final_time: FinalTime) -> Self {
        Self {
            initial_time,
            final_time,
            states: Vec::new(),
            controls: Vec::new(),
            parameters: Vec::new(),
            dynamics: DynamicsForm::Explicit,
            path: Vec::new(),
            boundary: Vec::new(),
            integrals: Vec::new(),
            endpoint_terms: Vec::new(),
        }
    }
    /// Adds a state with phase bounds, initial and final bounds; returns its handle.
    pub fn add_state(
        &mut self,
        name: &str,
        bounds: Bounds,
        initial: Bounds,
        final_: Bounds,
    ) -> StateId {
        self.states.push(StateInfo {
            name: name.into(),
            bounds,
            initial,
            final_,
            scale: None,
        });
        StateId(self.states.len() - 1)
    }
    /// Adds a control with its bounds; returns its handle.
    pub fn add_control(&mut self, name: &str, bounds: Bounds) -> ControlId {
        self.controls.push(VariableInfo {
            name: name.into(),
            bounds,
            scale: None,
        });
        ControlId(self.controls.len() - 1)
    }
    /// Adds a static parameter with its bounds; returns its handle.
    pub fn add_parameter(&mut self, name: &str, bounds: Bounds) -> ParameterId {
        self.parameters.push(VariableInfo {
            name: name.into(),
            bounds,
            scale: None,
        });
        ParameterId(self.parameters.len() - 1)
    }
    /// Adds a path constraint row with its bounds; returns its handle.
    pub fn add_path_constraint(&mut self, name: &str, bounds: Bounds) -> PathId {
        self.path.push(ConstraintInfo {
            name: name.into(),
            bounds,
        });
        PathId(self.path.len() - 1)
    }
    /// Adds a boundary constraint row with its bounds; returns its handle.
    pub fn add_boundary_constraint(&mut self, name: &str, bounds: Bounds) -> BoundaryId {
        self.boundary.push(ConstraintInfo {
            name: name.into(),
            bounds,
        });
        BoundaryId(self.boundary.len() - 1)
    }
    /// Adds a Lagrange term; returns its handle.
    pub fn add_integral(&mut self, name: &str) -> IntegralId {
        self.integrals.push(name.into());
        IntegralId(self.integrals.len() - 1)
    }
    /// Adds a Mayer term; returns its handle.
    pub fn add_endpoint_term(&mut self, name: &str) -> EndpointTermId {
        self.endpoint_terms.push(name.into());
        EndpointTermId(self.endpoint_terms.len() - 1)
    }
    pub fn num_states(&self) -> usize {
        self.states.len()
    }
    pub fn is_implicit(&self) -> bool {
        matches!(self.dynamics, DynamicsForm::Implicit { .. })
    }
    /// Number of rows [`OcpFunctions::dynamics`] writes: n_x either way.
    pub fn num_dynamics_outputs(&self) -> usize {
        match &self.dynamics {
            DynamicsForm::Explicit => self.states.len(),
            DynamicsForm::Implicit { residuals, .. } => residuals.len(),
        }
    }

    /// Checks bounds: every lower ≤ upper, no NaN, initial/final bounds meet the phase bounds,
    /// dimensions consistent.
    pub fn validate(&self) -> Result<(), OcpError> {
        let check = |kind: &str, name: &str, b: &Bounds| -> Result<(), OcpError> {
            if b.lower.is_nan() || b.upper.is_nan() || b.lower > b.upper {
                return Err(OcpError::InconsistentBounds {
                    variable: format!("{kind} `{name}`"),
                    lower: b.lower,
                    upper: b.upper,
                });
            }
            Ok(())
        };
        if !self.initial_time.is_finite() {
            return Err(OcpError::BadProblem("initial time is not finite".into()));
        }
        match self.final_time {
            FinalTime::Fixed(tf) => {
                if tf.is_nan() || tf <= self.initial_time {
                    return Err(OcpError::BadProblem(format!(
                        "final time {tf} is not after initial time {}",
                        self.initial_time
                    )));
                }
            }
            FinalTime::Free { bounds, guess } => {
                check("final time", "tf", &bounds)?;
                if bounds.lower <= self.initial_time || !bounds.upper.is_finite() {
                    return Err(OcpError::BadProblem(format!(
                        "free final time bounds [{}, {}] must be finite and after the initial time {}",
                        bounds.lower, bounds.upper, self.initial_time
                    )));
                }
                if !bounds.contains(guess) {
                    return Err(OcpError::GuessOutsideBounds {
                        variable: "final time".into(),
                        time: guess,
                        value: guess,
                        lower: bounds.lower,
                        upper: bounds.upper,
                    });
                }
            }
        }
        for s in &self.states {
            check("state", &s.name, &s.bounds)?;
            check("initial bound of state", &s.name, &s.initial)?;
            check("final bound of state", &s.name, &s.final_)?;
            check(
                "initial bound (within phase bounds) of state",
                &s.name,
                &s.bounds.intersect(&s.initial),
            )?;
            check(
                "final bound (within phase bounds) of state",
                &s.name,
                &s.bounds.intersect(&s.final_),
            )?;
        }
        for c in &self.controls {
            check("control", &c.name, &c.bounds)?;
        }
        for p in &self.parameters {
            check("parameter", &p.name, &p.bounds)?;
        }
        for c in self.path.iter().chain(&self.boundary) {
            check("constraint", &c.name, &c.bounds)?;
        }
        if let DynamicsForm::Implicit {
            state_derivative_bounds,
            residuals,
            explicit,
        } = &self.dynamics
        {
            let mut seen = vec![false; self.states.len()];
            for &s in explicit {
                if s >= self.states.len() || std::mem::replace(&mut seen[s], true) {
                    return Err(OcpError::BadProblem(format!(
                        "implicit dynamics: explicit state index {s} is out of range or repeated"
                    )));
                }
            }
            if state_derivative_bounds.len() != self.states.len() {
                return Err(OcpError::BadProblem(format!(
                    "implicit dynamics: {} state-derivative bounds for {} states",
                    state_derivative_bounds.len(),
                    self.states.len()
                )));
            }
            for (k, (s, b)) in self.states.iter().zip(state_derivative_bounds).enumerate() {
                if !explicit.contains(&k) {
                    check("derivative of state", &s.name, b)?;
                }
            }
            for c in residuals {
                check("dynamics residual", &c.name, &c.bounds)?;
            }
        }
        let scales = self.states.iter().map(|s| (&s.name, s.scale)).chain(
            self.controls
                .iter()
                .chain(&self.parameters)
                .map(|v| (&v.name, v.scale)),
        );
        for (name, scale) in scales {
            if let Some(sc) = scale {
                if !(sc > 0.0 && sc.is_finite()) {
                    return Err(OcpError::BadProblem(format!(
                        "scale {sc} of `{name}` must be positive"
                    )));
                }
            }
        }
        Ok(())
    }
}

/// The values at one collocation point handed to user functions. `xdot` is non-empty only in
/// [`OcpFunctions::dynamics`] of an implicit problem.
pub struct Point<'a, T> {
    pub t: T,
    /// The point's normalised time τ ∈ [0, 1] (t = t0 + τ (tf − t0)): with a free final time,
    /// the same τ is the same mesh point whatever tf is.
    pub tau: f64,
    pub x: &'a [T],
    pub xdot: &'a [T],
    pub u: &'a [T],
    pub p: &'a [T],
}

/// The values at the phase ends handed to [`OcpFunctions::mayer`] and [`OcpFunctions::boundary`].
/// `u0` and `uf` are the controls of the first and last mesh node (trapezoidal) or of the first
/// and last interval (Radau, where controls are constant per interval), so that boundary
/// constraints can pair controls as well as states (Moco's `MocoPeriodicityGoal::addControlPair`).
pub struct Endpoints<'a, T> {
    pub t0: T,
    pub tf: T,
    pub x0: &'a [T],
    pub xf: &'a [T],
    pub u0: &'a [T],
    pub uf: &'a [T],
    pub p: &'a [T],
}

/// The user's model functions, written once over the scalar; the engine instantiates them with
/// `f64` (values) and `Dual<N>` (exact derivatives). They must overwrite every output row, must
/// not allocate in the hot path if speed matters, and must be pure (same inputs, same outputs).
pub trait OcpFunctions: Sync {
    /// Explicit form: writes ẋ (n_x rows). Implicit form: writes the residual rows (`pt.xdot`
    /// holds ẋ of every state).
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]);
    /// Semi-implicit problems: writes `xdot[s]` for each state `s` in
    /// [`DynamicsForm::Implicit`]'s `explicit` list, leaving the other entries (the ẋ variables)
    /// untouched (`pt.xdot` is empty).
    fn explicit_dynamics<T: Scalar>(&self, _pt: &Point<'_, T>, _xdot: &mut [T]) {}
    /// Path constraints (evaluated where the transcription places them; `pt.xdot` is empty).
    fn path<T: Scalar>(&self, _pt: &Point<'_, T>, _out: &mut [T]) {}
    /// Lagrange integrands, one per [`OcpProblem::integrals`] (`pt.xdot` is empty).
    fn integrand<T: Scalar>(&self, _pt: &Point<'_, T>, _out: &mut [T]) {}
    /// Mayer terms, one per [`OcpProblem::endpoint_terms`].
    fn mayer<T: Scalar>(&self, _ends: &Endpoints<'_, T>, _out: &mut [T]) {}
    /// Boundary constraints, one per [`OcpProblem::boundary`].
    fn boundary<T: Scalar>(&self, _ends: &Endpoints<'_, T>, _out: &mut [T]) {}
}

/// An initial guess: a table over time (columns by state/control/state-derivative name, linear
/// interpolation in normalised time τ = (t − t₀)/(t_last − t₀) so a guess also serves a free final
/// time), parameters by name, and the final time. Anything absent defaults to the midpoint of
/// its bounds (0 when unbounded).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Guess {
    pub time: Vec<f64>,
    pub columns: BTreeMap<String, Vec<f64>>,
    pub parameters: BTreeMap<String, f64>,
    pub final_time: Option<f64>,
}

impl Guess {
    /// Column name used for the guess of ẋ of state `name` in implicit problems.
    pub fn derivative_column(name: &str) -> String {
        format!("{name}_dot")
    }
    /// Interpolated value of `column` at normalised time `tau`, if the column exists.
    pub(crate) fn sample(&self, column: &str, tau: f64) -> Option<f64> {
        let values = self.columns.get(column)?;
        let (t0, t1) = (*self.time.first()?, *self.time.last()?);
        if self.time.len() == 1 || t1 <= t0 {
            return values.first().copied();
        }
        let t = t0 + tau * (t1 - t0);
        let k = self
            .time
            .partition_point(|&ti| ti <= t)
            .clamp(1, self.time.len() - 1);
        let (ta, tb) = (self.time[k - 1], self.time[k]);
        let w = if tb > ta {
            ((t - ta) / (tb - ta)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        Some(values[k - 1] * (1.0 - w) + values[k] * w)
    }
    /// Checks the table's shape (column lengths equal the time column, times non-decreasing).
    pub(crate) fn validate(&self) -> Result<(), OcpError> {
        if self.time.iter().any(|t| t.is_nan()) || self.time.windows(2).any(|w| w[1] < w[0]) {
            return Err(OcpError::BadGuess(
                "guess time column is not non-decreasing".into(),
            ));
        }
        for (name, col) in &self.columns {
            if col.len() != self.time.len() {
                return Err(OcpError::BadGuess(format!(
                    "guess column `{name}` has {} rows, the time column {}",
                    col.len(),
                    self.time.len()
                )));
            }
            if self.time.is_empty() {
                return Err(OcpError::BadGuess(format!(
                    "guess column `{name}` without a time column"
                )));
            }
        }
        Ok(())
    }
}
