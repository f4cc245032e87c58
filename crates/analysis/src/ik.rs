//! Inverse kinematics: OpenSim's `InverseKinematicsTool` problem, solved frame by frame with a
//! bounded Levenberg–Marquardt method and analytic Jacobians.
//!
//! Per frame (OpenSim's `InverseKinematicsSolver`/`AssemblySolver` objective):
//! `min_q Σᵢ wᵢ ‖xᵢ(q) − xᵢ^exp‖² + Σⱼ wⱼ (qⱼ − qⱼ^target)²` subject to the ranges of clamped
//! coordinates, with locked coordinates held at their default value and
//! `CoordinateCouplerConstraint`s (`q_dep = f(q_ind)`) eliminated when `constraint_weight` is
//! infinite, or added as the penalty `w_c (q_dep − f(q_ind))²` otherwise. Markers whose
//! observation is missing (NaN) in a frame are left out of that frame; every frame is warm
//! started from the previous one's solution.
//!
//! Marker errors are reported as OpenSim does (`InverseKinematicsTool::run`): unweighted squared
//! distances, a missing marker counting as zero error, `marker_error_RMS = √(Σ eᵢ² / n_m)` over
//! all `n_m` markers in use and `marker_error_max = maxᵢ eᵢ`.
//!
//! Jacobians: for joints whose generalized speeds are `q̇` (CustomJoint and the joints stored
//! as one) the column of coordinate `c` for a station `p` is `∂p/∂q_c = v_c + ω_c × p` from the
//! motion subspace the position pass already computes (`Data::motion_subspace`); otherwise they
//! come from 8-wide dual numbers through the same forward kinematics, in column chunks.

use model::multibody::{
    forward_kinematics_position, station_position, BodyId, CoordId, Data, Function, JointKind,
    Model,
};
use osim::setup::{
    read_tool_setup, CoordinateTarget, IkTask, IkTaskKind, InverseKinematicsSetup, ToolSetup,
};
use osim::table::{read_table_with, write_sto, Table, TableError, TableReadSettings};
use osim::trc::{read_trc, LengthUnit, MarkerTable, TrcError};
use spatial::{Dual, Scalar, Vec3};
use std::path::{Path, PathBuf};

/// Width of the dual numbers of the fallback Jacobian.
const DUAL_WIDTH: usize = 8;

/// Errors of inverse kinematics, naming the file, marker, coordinate or frame at fault.
#[derive(Debug, thiserror::Error)]
pub enum IkError {
    #[error(transparent)]
    Model(#[from] osim::model_reader::ModelError),
    #[error(transparent)]
    Trc(#[from] TrcError),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    SetupFile(#[from] osim::setup::SetupError),
    #[error("setup: {0}")]
    Setup(String),
    #[error("marker `{marker}` of the IK tasks is not in the marker file `{file}`")]
    MissingMarkerColumn { marker: String, file: String },
    #[error("coordinate task `{coordinate}`: {what}")]
    CoordinateTask { coordinate: String, what: String },
    #[error("constraint `{constraint}`: {what}")]
    Constraint { constraint: String, what: String },
    #[error("no marker of the model is in the marker file `{file}` (or no marker task applies)")]
    NoMarkers { file: String },
    #[error("frame {frame} (t = {time} s): {present} markers present give {equations} equations for {unknowns} free coordinates")]
    TooFewMarkers {
        frame: usize,
        time: f64,
        present: usize,
        equations: usize,
        unknowns: usize,
    },
    #[error("marker file `{file}` (units `{units}`): the markers span {ratio:.3}× the model's markers; the Units header is probably wrong")]
    UnitMismatch {
        file: String,
        units: String,
        ratio: f64,
    },
    #[error(
        "time range {start}–{end} s has no frame of the marker file `{file}` ({first}–{last} s)"
    )]
    EmptyTimeRange {
        file: String,
        start: f64,
        end: f64,
        first: f64,
        last: f64,
    },
    #[error("IK settings: {0}")]
    Settings(String),
    #[error("failed to write `{path}`: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// How Jacobians are computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum IkJacobian {
    /// Motion subspace when every joint has `u = q̇`, dual numbers otherwise.
    #[default]
    Auto,
    /// Always dual numbers (for checking and comparison).
    Dual,
}

/// Solver settings.
#[derive(Clone, Debug, PartialEq)]
pub struct IkSettings {
    /// OpenSim's `accuracy`: a frame has converged when the largest coordinate step is below it
    /// (rad or m).
    pub accuracy: f64,
    /// OpenSim's `constraint_weight`; `f64::INFINITY` enforces coupler constraints exactly.
    pub constraint_weight: f64,
    /// Levenberg–Marquardt iterations per frame (the first frame gets 10×: it starts from the
    /// model's default pose).
    pub max_iterations: usize,
    /// Experimental/model marker-spread ratio beyond which the units are declared wrong.
    pub unit_ratio_limit: f64,
    pub jacobian: IkJacobian,
}

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings {
            accuracy: 1e-5,
            constraint_weight: f64::INFINITY,
            max_iterations: 100,
            unit_ratio_limit: 3.0,
            jacobian: IkJacobian::Auto,
        }
    }
}

impl IkSettings {
    pub fn validate(&self) -> Result<(), IkError> {
        if !(self.accuracy > 0.0 && self.accuracy.is_finite()) {
            return Err(IkError::Settings(format!(
                "accuracy {} must be positive",
                self.accuracy
            )));
        }
        if self.constraint_weight.is_nan() || self.constraint_weight <= 0.0 {
            return Err(IkError::Settings(format!(
                "constraint_weight {} must be positive (Inf = exact)",
                self.constraint_weight
            )));
        }
        if self.max_iterations == 0 {
            return Err(IkError::Settings(
                "max_iterations must be at least 1".into(),
            ));
        }
        if self.unit_ratio_limit.is_nan() || self.unit_ratio_limit <= 1.0 {
            return Err(IkError::Settings(format!(
                "unit_ratio_limit {} must exceed 1",
                self.unit_ratio_limit
            )));
        }
        Ok(())
    }
}

/// A marker goal in use: model station and marker-table column.
#[derive(Clone, Debug)]
struct MarkerGoal {
    name: String,
    body: BodyId,
    location: Vec3<f64>,
    column: usize,
    weight: f64,
}

#[derive(Clone, Debug)]
enum Target {
    Constant(f64),
    /// One value per marker frame (SI).
    Series(Vec<f64>),
}

#[derive(Clone, Debug)]
struct CoordinateGoal {
    coordinate: CoordId,
    weight: f64,
    target: Target,
}

#[derive(Clone, Debug)]
struct Coupler {
    dependent: CoordId,
    independent: CoordId,
    function: Function,
}

/// How a coordinate's value is set.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Role {
    Free(usize),
    Locked(f64),
    /// Index into `couplers` (eliminated: exact constraint).
    Dependent(usize),
}

/// The bound IK problem: model, markers in use with their data columns, coordinate goals,
/// variables and bounds. Built once by [`IkProblem::new`], solved by [`IkProblem::solve`].
#[derive(Debug)]
pub struct IkProblem<'m> {
    model: &'m Model,
    markers: Vec<MarkerGoal>,
    coordinate_goals: Vec<CoordinateGoal>,
    couplers: Vec<Coupler>,
    /// Couplers enforced by penalty (finite constraint weight).
    penalised: Vec<Coupler>,
    constraint_weight: f64,
    roles: Vec<Role>,
    /// Coordinate of each variable.
    variables: Vec<CoordId>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// Per body: the coordinates that move it (its joint and all ancestors' joints).
    body_coordinates: Vec<Vec<CoordId>>,
    use_motion_subspace: bool,
    /// Task markers not in the model (OpenSim ignores them too).
    pub ignored_tasks: Vec<String>,
}

/// Per-frame marker errors, as OpenSim's `_ik_marker_errors.sto` columns.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerErrors {
    pub total_squared_error: f64,
    pub marker_error_rms: f64,
    pub marker_error_max: f64,
    /// Index into [`IkResult::marker_names`] of the worst marker.
    pub worst_marker: Option<usize>,
}

/// IK of a trial.
#[derive(Clone, Debug, PartialEq)]
pub struct IkResult {
    /// All model coordinates, model order (the `.mot` columns).
    pub coordinate_names: Vec<String>,
    /// `true` for rotational coordinates (written in degrees).
    pub rotational: Vec<bool>,
    pub time: Vec<f64>,
    /// `q[frame][coordinate]`, SI (rad, m).
    pub q: Vec<Vec<f64>>,
    /// Markers in use, in marker-file order.
    pub marker_names: Vec<String>,
    pub errors: Vec<MarkerErrors>,
    /// Levenberg–Marquardt iterations per frame.
    pub iterations: Vec<usize>,
    /// Frames (indices into `time`) that reached `max_iterations` without converging.
    pub unconverged: Vec<usize>,
    /// Task markers absent from the model, ignored as OpenSim ignores them.
    pub ignored_tasks: Vec<String>,
}

/// Scratch of the solver, sized once.
struct Workspace {
    data: Data<f64>,
    data_dual: Data<Dual<DUAL_WIDTH>>,
    q: Vec<f64>,
    q_dual: Vec<Dual<DUAL_WIDTH>>,
    /// ∂q/∂x per coordinate: (variable, derivative).
    dq_dx: Vec<Vec<(usize, f64)>>,
    /// Marker positions and ∂p/∂q (marker-major, nq columns).
    positions: Vec<Vec3<f64>>,
    dp_dq: Vec<Vec3<f64>>,
    /// ∂p/∂x of one marker.
    dp_dx: Vec<Vec3<f64>>,
    hessian: Vec<f64>,
    gradient: Vec<f64>,
    system: Vec<f64>,
    rhs: Vec<f64>,
    free: Vec<usize>,
    trial: Vec<f64>,
}

impl<'m> IkProblem<'m> {
    /// Binds tasks to a model and marker data (metres).
    ///
    /// `tasks = None` uses every model marker found in the data with weight 1. With tasks, the
    /// applied marker tasks must all be in the marker data ([`IkError::MissingMarkerColumn`]);
    /// tasks naming markers the model lacks are ignored and listed in `ignored_tasks`.
    /// `coordinate_data` (SI, e.g. from a `coordinate_file`) feeds `from_file` coordinate tasks,
    /// interpolated linearly to the marker times.
    pub fn new(
        model: &'m Model,
        markers: &MarkerTable,
        marker_file: &str,
        tasks: Option<&[IkTask]>,
        coordinate_data: Option<&Table>,
        settings: &IkSettings,
    ) -> Result<Self, IkError> {
        settings.validate()?;
        let mut goals = Vec::new();
        let mut coordinate_goals = Vec::new();
        let mut ignored = Vec::new();
        match tasks {
            None => {
                for (column, name) in markers.marker_names.iter().enumerate() {
                    if let Some(m) = model.markers.iter().find(|m| &m.name == name) {
                        goals.push(MarkerGoal {
                            name: name.clone(),
                            body: m.body,
                            location: m.location,
                            column,
                            weight: 1.0,
                        });
                    }
                }
            }
            Some(tasks) => {
                for task in tasks.iter().filter(|t| t.apply) {
                    if !(task.weight >= 0.0 && task.weight.is_finite()) {
                        return Err(IkError::Setup(format!(
                            "task `{}` has weight {}",
                            task.name, task.weight
                        )));
                    }
                    match &task.kind {
                        IkTaskKind::Marker => {
                            let Some(m) = model.markers.iter().find(|m| m.name == task.name) else {
                                ignored.push(task.name.clone());
                                continue;
                            };
                            let column = markers.marker_index(&task.name).ok_or_else(|| {
                                IkError::MissingMarkerColumn {
                                    marker: task.name.clone(),
                                    file: marker_file.to_string(),
                                }
                            })?;
                            goals.push(MarkerGoal {
                                name: task.name.clone(),
                                body: m.body,
                                location: m.location,
                                column,
                                weight: task.weight,
                            });
                        }
                        IkTaskKind::Coordinate(target) => {
                            coordinate_goals.push(coordinate_goal(
                                model,
                                task,
                                target,
                                markers,
                                coordinate_data,
                            )?);
                        }
                    }
                }
                // OpenSim orders the markers in use as in the marker file.
                goals.sort_by_key(|g| g.column);
            }
        }
        if goals.is_empty() {
            return Err(IkError::NoMarkers {
                file: marker_file.to_string(),
            });
        }

        let nq = model.nq();
        let mut roles: Vec<Option<Role>> = vec![None; nq];
        for (i, c) in model.coordinates.iter().enumerate() {
            if c.locked {
                roles[i] = Some(Role::Locked(c.default_value));
            }
        }
        let mut couplers = Vec::new();
        let mut penalised = Vec::new();
        for found in model.couplers() {
            let c = found.map_err(|(name, count)| IkError::Constraint {
                constraint: name.to_string(),
                what: format!("{count} independent coordinates; only one is supported"),
            })?;
            let (name, dependent) = (c.name, &c.dependent);
            let coupler = Coupler {
                dependent: c.dependent,
                independent: c.independent,
                function: c.function.clone(),
            };
            if settings.constraint_weight.is_infinite() {
                if roles[dependent.0].is_some() {
                    return Err(IkError::Constraint {
                        constraint: name.to_string(),
                        what: format!(
                            "dependent coordinate `{}` is locked or already coupled",
                            model.coordinates[dependent.0].name
                        ),
                    });
                }
                roles[dependent.0] = Some(Role::Dependent(couplers.len()));
                couplers.push(coupler);
            } else {
                penalised.push(coupler);
            }
        }
        let mut variables = Vec::new();
        let mut lower = Vec::new();
        let mut upper = Vec::new();
        let roles: Vec<Role> = roles
            .into_iter()
            .enumerate()
            .map(|(i, r)| {
                r.unwrap_or_else(|| {
                    let c = &model.coordinates[i];
                    let (lo, hi) = if c.clamped {
                        (c.range[0], c.range[1])
                    } else {
                        (f64::NEG_INFINITY, f64::INFINITY)
                    };
                    variables.push(CoordId(i));
                    lower.push(lo);
                    upper.push(hi);
                    Role::Free(variables.len() - 1)
                })
            })
            .collect();

        let mut body_coordinates = vec![Vec::new(); model.bodies.len()];
        for (b, coords) in body_coordinates.iter_mut().enumerate() {
            let mut body = b;
            while let Some(j) = model.bodies[body].joint {
                let joint = &model.joints[j.0];
                coords.extend(joint.coordinates.iter().copied());
                body = joint.parent.0;
            }
        }
        let use_motion_subspace = settings.jacobian == IkJacobian::Auto
            && model
                .joints
                .iter()
                .all(|j| matches!(j.kind, JointKind::Spatial(_) | JointKind::Weld));

        Ok(IkProblem {
            model,
            markers: goals,
            coordinate_goals,
            couplers,
            penalised,
            constraint_weight: settings.constraint_weight,
            roles,
            variables,
            lower,
            upper,
            body_coordinates,
            use_motion_subspace,
            ignored_tasks: ignored,
        })
    }

    /// Number of free variables.
    pub fn n_variables(&self) -> usize {
        self.variables.len()
    }

    /// Names of the markers in use, in marker-file order.
    pub fn marker_names(&self) -> Vec<String> {
        self.markers.iter().map(|m| m.name.clone()).collect()
    }

    fn workspace(&self) -> Workspace {
        let nq = self.model.nq();
        let nx = self.variables.len();
        let nm = self.markers.len();
        Workspace {
            data: Data::new(self.model),
            data_dual: Data::new(self.model),
            q: vec![0.0; nq],
            q_dual: vec![Dual::constant(0.0); nq],
            dq_dx: vec![Vec::with_capacity(2); nq],
            positions: vec![Vec3::zero(); nm],
            dp_dq: vec![Vec3::zero(); nm * nq],
            dp_dx: vec![Vec3::zero(); nx],
            hessian: vec![0.0; nx * nx],
            gradient: vec![0.0; nx],
            system: vec![0.0; nx * nx],
            rhs: vec![0.0; nx],
            free: Vec::with_capacity(nx),
            trial: vec![0.0; nx],
        }
    }

    /// Full coordinate vector from the variables (locked, coupled filled in) and, if asked,
    /// ∂q/∂x.
    fn expand(&self, x: &[f64], ws: &mut Workspace, derivatives: bool) {
        for (i, role) in self.roles.iter().enumerate() {
            match *role {
                Role::Free(v) => ws.q[i] = x[v],
                Role::Locked(value) => ws.q[i] = value,
                Role::Dependent(_) => {}
            }
            if derivatives {
                ws.dq_dx[i].clear();
                if let Role::Free(v) = *role {
                    ws.dq_dx[i].push((v, 1.0));
                }
            }
        }
        // Couplers in model order; an independent coordinate that is itself dependent must
        // come from an earlier coupler.
        for k in 0..self.couplers.len() {
            let c = &self.couplers[k];
            let (value, slope, _) = c.function.eval(ws.q[c.independent.0]);
            ws.q[c.dependent.0] = value;
            if derivatives {
                let mut chain = std::mem::take(&mut ws.dq_dx[c.dependent.0]);
                chain.clear();
                chain.extend(
                    ws.dq_dx[c.independent.0]
                        .iter()
                        .map(|&(v, d)| (v, d * slope)),
                );
                ws.dq_dx[c.dependent.0] = chain;
            }
        }
    }

    /// Marker positions (and ∂p/∂q) at `ws.q`.
    fn marker_kinematics(&self, ws: &mut Workspace, derivatives: bool) {
        let nq = self.model.nq();
        if !derivatives || self.use_motion_subspace {
            forward_kinematics_position(self.model, &mut ws.data, &ws.q);
            for (k, m) in self.markers.iter().enumerate() {
                let p = station_position(&ws.data, m.body, &m.location);
                ws.positions[k] = p;
                if derivatives {
                    let row = &mut ws.dp_dq[k * nq..(k + 1) * nq];
                    row.fill(Vec3::zero());
                    for &c in &self.body_coordinates[m.body.0] {
                        let s = &ws.data.motion_subspace[c.0];
                        row[c.0] = s.linear + s.angular.cross(&p);
                    }
                }
            }
            return;
        }
        for start in (0..nq).step_by(DUAL_WIDTH) {
            let end = (start + DUAL_WIDTH).min(nq);
            for (i, qd) in ws.q_dual.iter_mut().enumerate() {
                *qd = if (start..end).contains(&i) {
                    Dual::variable(ws.q[i], i - start)
                } else {
                    Dual::constant(ws.q[i])
                };
            }
            forward_kinematics_position(self.model, &mut ws.data_dual, &ws.q_dual);
            for (k, m) in self.markers.iter().enumerate() {
                let p = station_position(&ws.data_dual, m.body, &Vec3::from_f64(m.location));
                ws.positions[k] = p.re();
                for c in start..end {
                    ws.dp_dq[k * nq + c] =
                        Vec3::new(p.x.eps[c - start], p.y.eps[c - start], p.z.eps[c - start]);
                }
            }
        }
    }

    /// Objective at `x` for marker frame `frame`; with `derivatives`, also the Gauss–Newton
    /// Hessian `JᵀWJ` and gradient `JᵀW r` (of half the objective) in `ws`.
    fn evaluate(
        &self,
        frame: usize,
        observed: &[[f64; 3]],
        x: &[f64],
        ws: &mut Workspace,
        derivatives: bool,
    ) -> f64 {
        let nq = self.model.nq();
        let nx = self.variables.len();
        self.expand(x, ws, derivatives);
        self.marker_kinematics(ws, derivatives);
        if derivatives {
            ws.hessian.fill(0.0);
            ws.gradient.fill(0.0);
        }
        let mut cost = 0.0;
        for (k, m) in self.markers.iter().enumerate() {
            let o = observed[m.column];
            if !(o[0].is_finite() && o[1].is_finite() && o[2].is_finite()) || m.weight == 0.0 {
                continue;
            }
            let e = ws.positions[k] - Vec3::new(o[0], o[1], o[2]);
            cost += m.weight * e.norm_squared();
            if !derivatives {
                continue;
            }
            ws.dp_dx.fill(Vec3::zero());
            for c in 0..nq {
                let col = ws.dp_dq[k * nq + c];
                if col == Vec3::zero() {
                    continue;
                }
                for &(v, d) in &ws.dq_dx[c] {
                    ws.dp_dx[v] += col.scale(d);
                }
            }
            for i in 0..nx {
                let ji = ws.dp_dx[i];
                if ji == Vec3::zero() {
                    continue;
                }
                ws.gradient[i] += m.weight * ji.dot(&e);
                for j in i..nx {
                    ws.hessian[i * nx + j] += m.weight * ji.dot(&ws.dp_dx[j]);
                }
            }
        }
        for g in &self.coordinate_goals {
            let target = match &g.target {
                Target::Constant(v) => *v,
                Target::Series(s) => s[frame],
            };
            let r = ws.q[g.coordinate.0] - target;
            cost += g.weight * r * r;
            if derivatives {
                for &(v, d) in &ws.dq_dx[g.coordinate.0] {
                    ws.gradient[v] += g.weight * d * r;
                    for &(v2, d2) in &ws.dq_dx[g.coordinate.0] {
                        if v2 >= v {
                            ws.hessian[v * nx + v2] += g.weight * d * d2;
                        }
                    }
                }
            }
        }
        for c in &self.penalised {
            let (value, slope, _) = c.function.eval(ws.q[c.independent.0]);
            let r = ws.q[c.dependent.0] - value;
            cost += self.constraint_weight * r * r;
            if derivatives {
                // Residual r = q_dep − f(q_ind): ∂r/∂x = ∂q_dep/∂x − f′·∂q_ind/∂x.
                let w = self.constraint_weight;
                let dep = &ws.dq_dx[c.dependent.0];
                let ind = &ws.dq_dx[c.independent.0];
                let row = || {
                    dep.iter()
                        .copied()
                        .chain(ind.iter().map(|&(v, d)| (v, -slope * d)))
                };
                for (v, d) in row() {
                    ws.gradient[v] += w * d * r;
                    for (v2, d2) in row() {
                        if v2 >= v {
                            ws.hessian[v * nx + v2] += w * d * d2;
                        }
                    }
                }
            }
        }
        if derivatives {
            for i in 0..nx {
                for j in 0..i {
                    ws.hessian[i * nx + j] = ws.hessian[j * nx + i];
                }
            }
        }
        cost
    }

    /// Solves one frame from the warm start `x` (overwritten); returns (iterations, converged).
    fn solve_frame(
        &self,
        frame: usize,
        observed: &[[f64; 3]],
        x: &mut [f64],
        ws: &mut Workspace,
        accuracy: f64,
        max_iterations: usize,
    ) -> (usize, bool) {
        let nx = x.len();
        for (i, xi) in x.iter_mut().enumerate() {
            *xi = xi.clamp(self.lower[i], self.upper[i]);
        }
        let mut cost = self.evaluate(frame, observed, x, ws, true);
        let mut lambda = 1e-3;
        let mut iterations = 0;
        while iterations < max_iterations {
            iterations += 1;
            // Active bounds: at a bound with the descent direction pointing out of the box.
            ws.free.clear();
            for (i, &xi) in x.iter().enumerate() {
                let g = ws.gradient[i];
                let at_lower = xi <= self.lower[i] && g > 0.0;
                let at_upper = xi >= self.upper[i] && g < 0.0;
                if !(at_lower || at_upper) {
                    ws.free.push(i);
                }
            }
            let nf = ws.free.len();
            if nf == 0 {
                return (iterations, true);
            }
            let mut accepted = false;
            while !accepted {
                for (a, &i) in ws.free.iter().enumerate() {
                    for (b, &j) in ws.free.iter().enumerate() {
                        ws.system[a * nf + b] = ws.hessian[i * nx + j];
                    }
                    // Marquardt scaling plus a floor for coordinates no marker sees.
                    ws.system[a * nf + a] += lambda * (ws.hessian[i * nx + i] + 1e-6);
                    ws.rhs[a] = -ws.gradient[i];
                }
                if spatial::linalg::cholesky_solve(&mut ws.system[..nf * nf], nf, &mut ws.rhs[..nf])
                    .is_err()
                {
                    lambda *= 10.0;
                    if lambda > 1e12 {
                        return (iterations, false);
                    }
                    continue;
                }
                ws.trial.copy_from_slice(x);
                for (a, &i) in ws.free.iter().enumerate() {
                    ws.trial[i] = (x[i] + ws.rhs[a]).clamp(self.lower[i], self.upper[i]);
                }
                let step = ws
                    .trial
                    .iter()
                    .zip(x.iter())
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let trial = std::mem::take(&mut ws.trial);
                let trial_cost = self.evaluate(frame, observed, &trial, ws, false);
                ws.trial = trial;
                if trial_cost <= cost {
                    x.copy_from_slice(&ws.trial);
                    cost = self.evaluate(frame, observed, x, ws, true);
                    lambda = (lambda * 0.3).max(1e-9);
                    accepted = true;
                    if step < accuracy {
                        return (iterations, true);
                    }
                } else {
                    if step < accuracy * 1e-3 {
                        // No decrease even for a negligible step: at a minimum to rounding.
                        self.evaluate(frame, observed, x, ws, true);
                        return (iterations, true);
                    }
                    lambda *= 10.0;
                    if lambda > 1e12 {
                        return (iterations, false);
                    }
                }
            }
        }
        (iterations, false)
    }

    /// OpenSim's marker errors at the full coordinate vector `q` for marker frame `observed`.
    pub fn marker_errors(&self, q: &[f64], observed: &[[f64; 3]]) -> MarkerErrors {
        self.marker_errors_with(&mut Data::new(self.model), q, observed)
    }

    fn marker_errors_with(
        &self,
        data: &mut Data<f64>,
        q: &[f64],
        observed: &[[f64; 3]],
    ) -> MarkerErrors {
        forward_kinematics_position(self.model, data, q);
        let mut total = 0.0;
        let mut max = 0.0;
        let mut worst = None;
        for (k, m) in self.markers.iter().enumerate() {
            let o = observed[m.column];
            if !(o[0].is_finite() && o[1].is_finite() && o[2].is_finite()) {
                continue;
            }
            let e2 = (station_position(data, m.body, &m.location) - Vec3::new(o[0], o[1], o[2]))
                .norm_squared();
            total += e2;
            if e2 > max {
                max = e2;
                worst = Some(k);
            }
        }
        MarkerErrors {
            total_squared_error: total,
            marker_error_rms: (total / self.markers.len() as f64).sqrt(),
            marker_error_max: max.sqrt(),
            worst_marker: worst,
        }
    }

    /// Checks that the experimental markers' spread matches the model's (units), at the first
    /// frame with at least two markers present, against the model's default pose.
    fn check_units(
        &self,
        markers: &MarkerTable,
        frames: &[usize],
        file: &str,
        limit: f64,
    ) -> Result<(), IkError> {
        let mut data = Data::<f64>::new(self.model);
        forward_kinematics_position(self.model, &mut data, &self.model.default_q());
        for &f in frames {
            let present: Vec<usize> = (0..self.markers.len())
                .filter(|&k| {
                    markers.positions[f][self.markers[k].column]
                        .iter()
                        .all(|v| v.is_finite())
                })
                .collect();
            if present.len() < 2 {
                continue;
            }
            let spread = |pts: &[Vec3<f64>]| {
                let mut lo = pts[0];
                let mut hi = pts[0];
                for p in pts {
                    for a in 0..3 {
                        lo[a] = lo[a].min(p[a]);
                        hi[a] = hi[a].max(p[a]);
                    }
                }
                (hi - lo).norm()
            };
            let exp: Vec<Vec3<f64>> = present
                .iter()
                .map(|&k| {
                    let o = markers.positions[f][self.markers[k].column];
                    Vec3::new(o[0], o[1], o[2])
                })
                .collect();
            let model: Vec<Vec3<f64>> = present
                .iter()
                .map(|&k| station_position(&data, self.markers[k].body, &self.markers[k].location))
                .collect();
            let (se, sm) = (spread(&exp), spread(&model));
            if sm > 0.0 {
                let ratio = se / sm;
                if ratio > limit || ratio < 1.0 / limit {
                    return Err(IkError::UnitMismatch {
                        file: file.to_string(),
                        units: markers.units.as_str().to_string(),
                        ratio,
                    });
                }
            }
            return Ok(());
        }
        Ok(())
    }

    /// Solves the frames `frames` (indices into `markers`, metres) in order, each warm started
    /// from the previous one; the first from the model's default pose.
    pub fn solve(
        &self,
        markers: &MarkerTable,
        frames: &[usize],
        marker_file: &str,
        settings: &IkSettings,
        progress: &mut dyn FnMut(usize, usize),
    ) -> Result<IkResult, IkError> {
        self.check_units(markers, frames, marker_file, settings.unit_ratio_limit)?;
        let nx = self.variables.len();
        let mut ws = self.workspace();
        let default_q = self.model.default_q();
        let mut x: Vec<f64> = self.variables.iter().map(|c| default_q[c.0]).collect();
        let coordinate_equations = self.coordinate_goals.len() + self.penalised.len();
        let mut result = IkResult {
            coordinate_names: self
                .model
                .coordinates
                .iter()
                .map(|c| c.name.clone())
                .collect(),
            rotational: self
                .model
                .coordinates
                .iter()
                .map(|c| c.motion_type.is_rotational())
                .collect(),
            time: Vec::with_capacity(frames.len()),
            q: Vec::with_capacity(frames.len()),
            marker_names: self.marker_names(),
            errors: Vec::with_capacity(frames.len()),
            iterations: Vec::with_capacity(frames.len()),
            unconverged: Vec::new(),
            ignored_tasks: self.ignored_tasks.clone(),
        };
        for (n, &f) in frames.iter().enumerate() {
            let observed = &markers.positions[f];
            let present = self
                .markers
                .iter()
                .filter(|m| observed[m.column].iter().all(|v| v.is_finite()))
                .count();
            let equations = 3 * present + coordinate_equations;
            if equations < nx {
                return Err(IkError::TooFewMarkers {
                    frame: markers
                        .frame_numbers
                        .get(f)
                        .map(|&v| v as usize)
                        .unwrap_or(f + 1),
                    time: markers.time[f],
                    present,
                    equations,
                    unknowns: nx,
                });
            }
            let max_iterations = if n == 0 {
                settings.max_iterations * 10
            } else {
                settings.max_iterations
            };
            let (iterations, converged) = self.solve_frame(
                f,
                observed,
                &mut x,
                &mut ws,
                settings.accuracy,
                max_iterations,
            );
            self.expand(&x, &mut ws, false);
            let q = ws.q.clone();
            result
                .errors
                .push(self.marker_errors_with(&mut ws.data, &q, observed));
            result.q.push(q);
            result.time.push(markers.time[f]);
            result.iterations.push(iterations);
            if !converged {
                result.unconverged.push(n);
            }
            progress(n + 1, frames.len());
        }
        Ok(result)
    }
}

fn coordinate_goal(
    model: &Model,
    task: &IkTask,
    target: &CoordinateTarget,
    markers: &MarkerTable,
    coordinate_data: Option<&Table>,
) -> Result<CoordinateGoal, IkError> {
    let bad = |what: String| IkError::CoordinateTask {
        coordinate: task.name.clone(),
        what,
    };
    let coordinate = model
        .coordinate_id(&task.name)
        .ok_or_else(|| bad("no such coordinate in the model".into()))?;
    let target = match target {
        CoordinateTarget::DefaultValue => {
            Target::Constant(model.coordinates[coordinate.0].default_value)
        }
        // OpenSim uses `value` as is (model units: rad or m).
        CoordinateTarget::ManualValue(v) => Target::Constant(*v),
        CoordinateTarget::FromFile => {
            let table = coordinate_data
                .ok_or_else(|| bad("value_type from_file but no coordinate_file".into()))?;
            let c = table
                .column_index(&task.name)
                .ok_or_else(|| bad(format!("no column in coordinate file `{}`", table.name)))?;
            let series = markers
                .time
                .iter()
                .map(|&t| {
                    table
                        .interpolate_linear(c, t)
                        .ok_or_else(|| bad(format!("coordinate file does not cover t = {t} s")))
                })
                .collect::<Result<Vec<f64>, _>>()?;
            Target::Series(series)
        }
    };
    Ok(CoordinateGoal {
        coordinate,
        weight: task.weight,
        target,
    })
}

/// Frames of `markers` inside `range` as OpenSim picks them: from the row nearest the start to
/// the row nearest the end, after clamping the range to the data's.
pub fn frames_in_range(
    markers: &MarkerTable,
    range: Option<(f64, f64)>,
    file: &str,
) -> Result<Vec<usize>, IkError> {
    let n = markers.n_frames();
    if n == 0 {
        return Err(IkError::EmptyTimeRange {
            file: file.to_string(),
            start: range.map_or(0.0, |r| r.0),
            end: range.map_or(0.0, |r| r.1),
            first: f64::NAN,
            last: f64::NAN,
        });
    }
    let (first, last) = (markers.time[0], markers.time[n - 1]);
    let Some((a, b)) = range else {
        return Ok((0..n).collect());
    };
    let (start, end) = (a.max(first), b.min(last));
    if start > end {
        return Err(IkError::EmptyTimeRange {
            file: file.to_string(),
            start: a,
            end: b,
            first,
            last,
        });
    }
    let nearest = |t: f64| {
        (0..n)
            .min_by(|&i, &j| {
                (markers.time[i] - t)
                    .abs()
                    .total_cmp(&(markers.time[j] - t).abs())
            })
            .unwrap_or(0)
    };
    Ok((nearest(start)..=nearest(end)).collect())
}

/// A ready-to-run IK job (from a setup file or CLI flags).
#[derive(Clone, Debug, PartialEq)]
pub struct IkRun {
    pub model_file: PathBuf,
    pub marker_file: PathBuf,
    /// `None`: every model marker in the marker file, weight 1.
    pub tasks: Option<Vec<IkTask>>,
    pub coordinate_file: Option<PathBuf>,
    pub time_range: Option<(f64, f64)>,
    /// The `.mot` to write; the marker errors go beside it ([`marker_errors_path`]).
    pub output_motion_file: PathBuf,
    pub settings: IkSettings,
}

impl IkRun {
    /// From an `InverseKinematicsTool` setup (paths already resolved against the setup's folder).
    /// `model_file`/`marker_file`/`output_motion_file` override the setup's (e.g. a setup whose
    /// relative paths assume another folder layout).
    pub fn from_setup(
        setup: &InverseKinematicsSetup,
        model_file: Option<PathBuf>,
        marker_file: Option<PathBuf>,
        output_motion_file: Option<PathBuf>,
    ) -> Result<Self, IkError> {
        let need = |p: Option<PathBuf>, what: &str| {
            p.ok_or_else(|| IkError::Setup(format!("no {what} given")))
        };
        Ok(IkRun {
            model_file: need(
                model_file.or_else(|| setup.model_file.clone()),
                "model_file",
            )?,
            marker_file: need(
                marker_file.or_else(|| setup.marker_file.clone()),
                "marker_file",
            )?,
            tasks: Some(setup.tasks.clone()),
            coordinate_file: setup.coordinate_file.clone(),
            time_range: setup.time_range,
            output_motion_file: need(
                output_motion_file.or_else(|| setup.output_motion_file.clone()),
                "output_motion_file",
            )?,
            settings: IkSettings {
                accuracy: setup.accuracy,
                constraint_weight: setup.constraint_weight,
                ..IkSettings::default()
            },
        })
    }

    /// `sprintsim run-tool Setup_IK.xml`: the setup's own files and settings.
    pub fn from_setup_file(path: &Path) -> Result<Self, IkError> {
        match read_tool_setup(path)? {
            ToolSetup::InverseKinematics(setup) => Self::from_setup(&setup, None, None, None),
            ToolSetup::InverseDynamics(_) => Err(IkError::Setup(format!(
                "`{}` holds an InverseDynamicsTool, not an InverseKinematicsTool",
                path.display()
            ))),
        }
    }

    /// A run without a setup file: every model marker found in the marker file with weight 1,
    /// all frames, default settings.
    pub fn new(model_file: PathBuf, marker_file: PathBuf, output_motion_file: PathBuf) -> Self {
        IkRun {
            model_file,
            marker_file,
            tasks: None,
            coordinate_file: None,
            time_range: None,
            output_motion_file,
            settings: IkSettings::default(),
        }
    }
}

/// `<motion stem>_marker_errors.sto` beside `motion`.
pub fn marker_errors_path(motion: &Path) -> PathBuf {
    let stem = motion
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    motion.with_file_name(format!("{stem}_marker_errors.sto"))
}

/// Reads a marker file and converts it to metres.
pub fn read_markers_in_metres(path: &Path) -> Result<MarkerTable, IkError> {
    let mut t = read_trc(path)?;
    t.convert_units(LengthUnit::Metres);
    Ok(t)
}

/// Reads a coordinate table and converts rotational coordinates to radians when the header
/// says `inDegrees=yes`.
pub fn read_coordinates_si(model: &Model, path: &Path) -> Result<Table, IkError> {
    let mut t = read_table_with(path, &TableReadSettings::default())?;
    to_si(model, &mut t);
    Ok(t)
}

fn to_si(model: &Model, t: &mut Table) {
    if t.in_degrees == Some(true) {
        for c in 0..t.n_columns() {
            let rotational = model
                .coordinate_id(&t.column_labels[c])
                .is_some_and(|id| model.coordinates[id.0].motion_type.is_rotational());
            if rotational {
                t.scale_column(c, std::f64::consts::PI / 180.0);
            }
        }
        t.in_degrees = Some(false);
    }
}

/// What [`solve_ik`] works on: a model and marker data in memory (metres).
#[derive(Clone, Copy, Debug)]
pub struct IkInput<'a> {
    pub model: &'a Model,
    pub markers: &'a MarkerTable,
    /// The marker file's name, for messages.
    pub marker_file: &'a str,
    /// `None`: every model marker in the data, weight 1.
    pub tasks: Option<&'a [IkTask]>,
    /// Coordinate values (SI) for `from_file` coordinate tasks.
    pub coordinate_data: Option<&'a Table>,
    /// OpenSim's `time_range`; `None` = all frames.
    pub time_range: Option<(f64, f64)>,
}

/// Runs IK on a model and marker data already in memory.
pub fn solve_ik(
    input: &IkInput,
    settings: &IkSettings,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<IkResult, IkError> {
    let problem = IkProblem::new(
        input.model,
        input.markers,
        input.marker_file,
        input.tasks,
        input.coordinate_data,
        settings,
    )?;
    let frames = frames_in_range(input.markers, input.time_range, input.marker_file)?;
    problem.solve(
        input.markers,
        &frames,
        input.marker_file,
        settings,
        progress,
    )
}

/// Reads the files of `run`, solves, and writes the motion and its marker errors (atomically).
pub fn run_ik(run: &IkRun, progress: &mut dyn FnMut(usize, usize)) -> Result<IkResult, IkError> {
    let model = osim::model_reader::read_model(&run.model_file)?;
    let result = solve_run(run, &model, progress)?;
    result.write(&run.output_motion_file)?;
    Ok(result)
}

/// Solves `run` on a model already read (its `model_file` is not read): reads its marker and
/// coordinate files and solves, writing nothing. Errors reading the coordinate file are
/// [`IkError::Table`]; those of the marker file [`IkError::Trc`].
pub fn solve_run(
    run: &IkRun,
    model: &Model,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<IkResult, IkError> {
    let markers = read_markers_in_metres(&run.marker_file)?;
    let coordinates = match &run.coordinate_file {
        Some(p) => Some(read_coordinates_si(model, p)?),
        None => None,
    };
    let file = run.marker_file.display().to_string();
    solve_ik(
        &IkInput {
            model,
            markers: &markers,
            marker_file: &file,
            tasks: run.tasks.as_deref(),
            coordinate_data: coordinates.as_ref(),
            time_range: run.time_range,
        },
        &run.settings,
        progress,
    )
}

impl IkResult {
    /// The motion as OpenSim writes it: `Coordinates`, `inDegrees=yes`, rotational coordinates
    /// in degrees, model coordinate order.
    pub fn motion_table(&self) -> Table {
        let mut t = Table::new("Coordinates", self.coordinate_names.clone());
        t.in_degrees = Some(true);
        t.metadata.push((
            String::new(),
            "Units are S.I. units (second, meters, Newtons, ...)".into(),
        ));
        t.metadata
            .push((String::new(), "Angles are in degrees.".into()));
        for (time, q) in self.time.iter().zip(&self.q) {
            t.time.push(*time);
            t.data.push(
                q.iter()
                    .zip(&self.rotational)
                    .map(|(&v, &rot)| if rot { v.to_degrees() } else { v })
                    .collect(),
            );
        }
        t
    }

    /// OpenSim's `Model Marker Errors from IK` table.
    pub fn marker_error_table(&self) -> Table {
        let mut t = Table::new(
            "Model Marker Errors from IK",
            vec![
                "total_squared_error".into(),
                "marker_error_RMS".into(),
                "marker_error_max".into(),
            ],
        );
        t.in_degrees = Some(false);
        for (time, e) in self.time.iter().zip(&self.errors) {
            t.time.push(*time);
            t.data.push(vec![
                e.total_squared_error,
                e.marker_error_rms,
                e.marker_error_max,
            ]);
        }
        t
    }

    /// Writes the motion to `motion` and the marker errors beside it; returns the errors' path.
    pub fn write(&self, motion: &Path) -> Result<PathBuf, IkError> {
        if let Some(dir) = motion.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| IkError::Write {
                path: dir.to_path_buf(),
                source,
            })?;
        }
        write_sto(motion, &self.motion_table())?;
        let errors = marker_errors_path(motion);
        write_sto(&errors, &self.marker_error_table())?;
        Ok(errors)
    }

    /// Mean over frames of `marker_error_RMS` (m).
    pub fn mean_rms(&self) -> f64 {
        self.errors.iter().map(|e| e.marker_error_rms).sum::<f64>()
            / self.errors.len().max(1) as f64
    }
}

/// Coordinates of a motion table (any `inDegrees`) on the model's coordinate order, SI; a
/// coordinate the table lacks takes its default value.
pub fn motion_to_q(model: &Model, motion: &Table) -> Vec<Vec<f64>> {
    let mut t = motion.clone();
    to_si(model, &mut t);
    let columns: Vec<Option<usize>> = model
        .coordinates
        .iter()
        .map(|c| t.column_index(&c.name))
        .collect();
    t.data
        .iter()
        .map(|row| {
            columns
                .iter()
                .zip(&model.coordinates)
                .map(|(c, coord)| c.map_or(coord.default_value, |c| row[c]))
                .collect()
        })
        .collect()
}

/// Timing of [`bench_ik`].
#[derive(Clone, Debug, PartialEq)]
pub struct IkBench {
    pub frames: usize,
    pub markers: usize,
    pub variables: usize,
    pub seconds: f64,
    pub mean_iterations: f64,
    pub mean_rms: f64,
}

/// Benchmark for `sprintsim bench`: synthesises `frames` marker frames from `motion` (an IK
/// `.mot`, e.g. the 250 Hz sprint; played forth and back when shorter than `frames`) through
/// the model's forward kinematics for every model marker, with a deterministic ±5 mm
/// perturbation per marker coordinate so the fit is not exact, then times [`IkProblem::solve`]
/// on them (first frame from the default pose, as in a user's run).
pub fn bench_ik(
    model: &Model,
    motion: &Table,
    frames: usize,
    settings: &IkSettings,
) -> Result<IkBench, IkError> {
    let q = motion_to_q(model, motion);
    if q.len() < 2 {
        return Err(IkError::Settings(
            "the benchmark motion needs at least two rows".into(),
        ));
    }
    let dt = motion.time[1] - motion.time[0];
    let period = 2 * (q.len() - 1);
    let names: Vec<String> = model.markers.iter().map(|m| m.name.clone()).collect();
    let mut table = MarkerTable::new(names, LengthUnit::Metres, 1.0 / dt);
    let mut data = Data::<f64>::new(model);
    let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut noise = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed as f64 / u64::MAX as f64 - 0.5) * 0.01
    };
    for f in 0..frames {
        let r = f % period;
        let row = if r < q.len() { r } else { period - r };
        forward_kinematics_position(model, &mut data, &q[row]);
        let positions = model
            .markers
            .iter()
            .map(|m| {
                let p = station_position(&data, m.body, &m.location);
                [p.x + noise(), p.y + noise(), p.z + noise()]
            })
            .collect();
        table.positions.push(positions);
        table.time.push(motion.time[0] + f as f64 * dt);
        table.frame_numbers.push(f as i64 + 1);
    }
    let problem = IkProblem::new(model, &table, "synthetic", None, None, settings)?;
    let all: Vec<usize> = (0..frames).collect();
    let start = std::time::Instant::now();
    let result = problem.solve(&table, &all, "synthetic", settings, &mut |_, _| {})?;
    let seconds = start.elapsed().as_secs_f64();
    Ok(IkBench {
        frames,
        markers: problem.markers.len(),
        variables: problem.n_variables(),
        seconds,
        mean_iterations: result.iterations.iter().sum::<usize>() as f64 / frames.max(1) as f64,
        mean_rms: result.mean_rms(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::multibody::{
        Body, Constraint, Coordinate, Joint, JointId, Marker, SpatialTransform, TransformAxis,
    };
    use spatial::{Mat3, Transform};

    fn v(x: f64, y: f64, z: f64) -> Vec3<f64> {
        Vec3::new(x, y, z)
    }

    fn axis(a: Vec3<f64>, c: Option<usize>, function: Function) -> TransformAxis {
        TransformAxis {
            axis: a.normalize(),
            coordinate: c.map(CoordId),
            multivariate: None,
            function,
        }
    }

    fn identity() -> Function {
        Function::Linear {
            slope: 1.0,
            intercept: 0.0,
        }
    }

    fn constant() -> Function {
        Function::Constant(0.0)
    }

    /// A leg: 6-DOF CustomJoint pelvis (rotations z, x, y; translations x, y, z), a 2-DOF hip,
    /// a knee whose translation is a polynomial of its angle, an ankle with a clamped range, a
    /// locked subtalar, and `toe_q` coupled to the ankle by a `CoordinateCouplerConstraint`;
    /// optionally a Ball-jointed "arm" (u ≠ q̇: the dual-number Jacobian path). Three or four
    /// markers per segment.
    fn leg(with_ball: bool) -> Model {
        let mut m = Model::with_ground("leg", v(0.0, -9.80665, 0.0));
        let add = |m: &mut Model,
                   name: &str,
                   parent: usize,
                   coords: &[(&str, model::multibody::MotionType, [f64; 2], bool, bool)],
                   offset: Vec3<f64>,
                   kind: &dyn Fn(&[usize]) -> JointKind| {
            let b = m.bodies.len();
            let j = m.joints.len();
            let first = m.coordinates.len();
            let ids: Vec<usize> = (first..first + coords.len()).collect();
            for (name, motion_type, range, clamped, locked) in coords {
                m.coordinates.push(Coordinate {
                    name: name.to_string(),
                    motion_type: *motion_type,
                    default_value: if *locked { 0.1 } else { 0.0 },
                    default_speed_value: 0.0,
                    range: *range,
                    clamped: *clamped,
                    locked: *locked,
                    joint: JointId(j),
                });
            }
            m.bodies.push(Body {
                name: name.into(),
                mass: 1.0,
                mass_center: Vec3::zero(),
                inertia: Mat3::symmetric(0.1, 0.1, 0.1, 0.0, 0.0, 0.0),
                joint: Some(JointId(j)),
            });
            m.joints.push(Joint {
                name: format!("{name}_joint"),
                type_name: "CustomJoint".into(),
                parent: BodyId(parent),
                child: BodyId(b),
                parent_from_joint: Transform::new(
                    Mat3::from_body_fixed_xyz(0.05, -0.1, 0.2),
                    offset,
                ),
                child_from_joint: Transform::new(
                    Mat3::from_body_fixed_xyz(-0.05, 0.1, 0.05),
                    v(0.01, 0.02, -0.01),
                ),
                reversed: false,
                kind: kind(&ids),
                coordinates: ids.iter().map(|&c| CoordId(c)).collect(),
            });
            b
        };
        use model::multibody::MotionType::{Rotational as R, Translational as T};
        let big = [-10.0, 10.0];
        let pelvis = add(
            &mut m,
            "pelvis",
            0,
            &[
                ("pelvis_tilt", R, big, false, false),
                ("pelvis_list", R, big, false, false),
                ("pelvis_rotation", R, big, false, false),
                ("pelvis_tx", T, big, false, false),
                ("pelvis_ty", T, big, false, false),
                ("pelvis_tz", T, big, false, false),
            ],
            Vec3::zero(),
            &|c| {
                JointKind::Spatial(SpatialTransform {
                    rotations: [
                        axis(v(0.0, 0.0, 1.0), Some(c[0]), identity()),
                        axis(v(1.0, 0.0, 0.0), Some(c[1]), identity()),
                        axis(v(0.0, 1.0, 0.0), Some(c[2]), identity()),
                    ],
                    translations: [
                        axis(v(1.0, 0.0, 0.0), Some(c[3]), identity()),
                        axis(v(0.0, 1.0, 0.0), Some(c[4]), identity()),
                        axis(v(0.0, 0.0, 1.0), Some(c[5]), identity()),
                    ],
                })
            },
        );
        let femur = add(
            &mut m,
            "femur",
            pelvis,
            &[
                ("hip_flexion", R, [-1.0, 2.0], true, false),
                ("hip_adduction", R, [-1.0, 1.0], true, false),
            ],
            v(-0.07, -0.07, 0.08),
            &|c| {
                JointKind::Spatial(SpatialTransform {
                    rotations: [
                        axis(v(0.0, 0.0, 1.0), Some(c[0]), identity()),
                        axis(v(1.0, 0.0, 0.0), Some(c[1]), identity()),
                        axis(v(0.0, 1.0, 0.0), None, constant()),
                    ],
                    translations: [
                        axis(v(1.0, 0.0, 0.0), None, constant()),
                        axis(v(0.0, 1.0, 0.0), None, constant()),
                        axis(v(0.0, 0.0, 1.0), None, constant()),
                    ],
                })
            },
        );
        let tibia = add(
            &mut m,
            "tibia",
            femur,
            &[("knee_angle", R, [-2.0, 0.2], true, false)],
            v(0.0, -0.4, 0.0),
            &|c| {
                JointKind::Spatial(SpatialTransform {
                    rotations: [
                        axis(v(0.0, 0.0, 1.0), Some(c[0]), identity()),
                        axis(v(1.0, 0.0, 0.0), None, constant()),
                        axis(v(0.0, 1.0, 0.0), None, constant()),
                    ],
                    translations: [
                        axis(
                            v(1.0, 0.0, 0.0),
                            Some(c[0]),
                            Function::Polynomial(vec![0.003, -0.004, 0.002]),
                        ),
                        axis(
                            v(0.0, 1.0, 0.0),
                            Some(c[0]),
                            Function::Polynomial(vec![0.01, 0.0, -0.005]),
                        ),
                        axis(v(0.0, 0.0, 1.0), None, constant()),
                    ],
                })
            },
        );
        let talus = add(
            &mut m,
            "talus",
            tibia,
            &[("ankle_angle", R, [-0.7, 0.5], true, false)],
            v(0.0, -0.43, 0.0),
            &|c| {
                JointKind::Spatial(SpatialTransform {
                    rotations: [
                        axis(v(-0.1, -0.17, 0.98), Some(c[0]), identity()),
                        axis(v(1.0, 0.0, 0.0), None, constant()),
                        axis(v(0.0, 1.0, 0.0), None, constant()),
                    ],
                    translations: [
                        axis(v(1.0, 0.0, 0.0), None, constant()),
                        axis(v(0.0, 1.0, 0.0), None, constant()),
                        axis(v(0.0, 0.0, 1.0), None, constant()),
                    ],
                })
            },
        );
        let calcn = add(
            &mut m,
            "calcn",
            talus,
            &[("subtalar_angle", R, [-0.5, 0.5], true, true)],
            v(-0.05, -0.04, 0.01),
            &|c| {
                JointKind::Spatial(SpatialTransform {
                    rotations: [
                        axis(v(0.78, 0.6, -0.15), Some(c[0]), identity()),
                        axis(v(0.0, 1.0, 0.0), None, constant()),
                        axis(v(0.0, 0.0, 1.0), None, constant()),
                    ],
                    translations: [
                        axis(v(1.0, 0.0, 0.0), None, constant()),
                        axis(v(0.0, 1.0, 0.0), None, constant()),
                        axis(v(0.0, 0.0, 1.0), None, constant()),
                    ],
                })
            },
        );
        let toes = add(
            &mut m,
            "toes",
            calcn,
            &[("toe_q", R, [-1.0, 1.0], false, false)],
            v(0.18, -0.002, 0.001),
            &|c| {
                JointKind::Spatial(SpatialTransform {
                    rotations: [
                        axis(v(0.58, 0.0, -0.81), Some(c[0]), identity()),
                        axis(v(0.0, 1.0, 0.0), None, constant()),
                        axis(v(0.0, 0.0, 1.0), None, constant()),
                    ],
                    translations: [
                        axis(v(1.0, 0.0, 0.0), None, constant()),
                        axis(v(0.0, 1.0, 0.0), None, constant()),
                        axis(v(0.0, 0.0, 1.0), None, constant()),
                    ],
                })
            },
        );
        m.constraints.push(Constraint::CoordinateCoupler {
            name: "toe_follows_ankle".into(),
            independent: vec![CoordId(9)],
            dependent: CoordId(11),
            function: Function::Polynomial(vec![0.3, 0.5, 0.02]),
            enabled: true,
        });
        let mut bodies = vec![
            (
                pelvis,
                vec![
                    v(0.02, 0.03, 0.12),
                    v(0.02, 0.03, -0.12),
                    v(-0.15, 0.05, 0.0),
                    v(-0.05, 0.1, 0.05),
                ],
            ),
            (
                femur,
                vec![
                    v(0.05, -0.1, 0.05),
                    v(0.0, -0.25, 0.06),
                    v(-0.04, -0.2, -0.02),
                ],
            ),
            (
                tibia,
                vec![
                    v(0.04, -0.1, 0.04),
                    v(0.0, -0.3, 0.05),
                    v(-0.03, -0.2, -0.03),
                ],
            ),
            (
                calcn,
                vec![
                    v(-0.02, 0.02, 0.0),
                    v(0.12, 0.03, 0.04),
                    v(0.1, 0.02, -0.03),
                ],
            ),
            (toes, vec![v(0.05, 0.0, 0.0), v(0.04, 0.01, 0.03)]),
        ];
        if with_ball {
            let arm = add(
                &mut m,
                "humerus",
                pelvis,
                &[
                    ("arm_x", R, big, false, false),
                    ("arm_y", R, big, false, false),
                    ("arm_z", R, big, false, false),
                ],
                v(0.0, 0.4, 0.15),
                &|_| JointKind::Ball,
            );
            bodies.push((
                arm,
                vec![
                    v(0.03, -0.1, 0.0),
                    v(0.0, -0.25, 0.04),
                    v(-0.03, -0.2, -0.03),
                ],
            ));
        }
        for (body, stations) in bodies {
            for (k, s) in stations.into_iter().enumerate() {
                m.markers.push(Marker {
                    name: format!("{}_{k}", m.bodies[body].name),
                    body: BodyId(body),
                    location: s,
                    fixed: false,
                });
            }
        }
        m.validate().unwrap();
        m
    }

    /// A pose within every range, with the coupler satisfied and the locked coordinate at its
    /// default.
    fn pose(model: &Model, phase: f64) -> Vec<f64> {
        let mut q = vec![0.0; model.nq()];
        let base = [
            0.1, -0.05, 0.3, 0.8, 0.95, -0.1, 0.4, 0.1, -0.6, 0.2, 0.1, 0.0,
        ];
        for (i, b) in base.iter().enumerate() {
            q[i] = b + 0.05 * (phase + i as f64).sin();
        }
        q[10] = 0.1;
        let Constraint::CoordinateCoupler { function, .. } = &model.constraints[0];
        q[11] = function.eval(q[9]).0;
        for (i, qi) in q.iter_mut().enumerate().skip(12) {
            *qi = 0.3 * (phase + i as f64).cos();
        }
        q
    }

    fn synthetic_markers(model: &Model, poses: &[Vec<f64>], dt: f64) -> MarkerTable {
        let mut t = MarkerTable::new(
            model.markers.iter().map(|m| m.name.clone()).collect(),
            LengthUnit::Metres,
            1.0 / dt,
        );
        let mut data = Data::<f64>::new(model);
        for (f, q) in poses.iter().enumerate() {
            forward_kinematics_position(model, &mut data, q);
            t.positions.push(
                model
                    .markers
                    .iter()
                    .map(|m| station_position(&data, m.body, &m.location).to_array())
                    .collect(),
            );
            t.time.push(f as f64 * dt);
            t.frame_numbers.push(f as i64 + 1);
        }
        t
    }

    /// The solver's gradient (½∂cost/∂x) equals central finite differences of the cost
    /// (step 1e-6, tolerance 1e-6 relative to the gradient's scale: truncation error O(h²) on a
    /// cost of order 1), for the motion-subspace and the dual-number Jacobians, with couplers
    /// eliminated and penalised, and the two Jacobians agree to 1e-12.
    #[test]
    fn gradients_match_finite_differences() {
        for with_ball in [false, true] {
            let model = leg(with_ball);
            let markers = synthetic_markers(&model, &[pose(&model, 0.3)], 0.01);
            // Observations displaced so that residuals are non-zero.
            let observed: Vec<[f64; 3]> = markers.positions[0]
                .iter()
                .enumerate()
                .map(|(k, p)| {
                    [
                        p[0] + 0.01 * (k as f64).sin(),
                        p[1] - 0.02,
                        p[2] + 0.005 * k as f64,
                    ]
                })
                .collect();
            for (weight, jacobian) in [
                (f64::INFINITY, IkJacobian::Auto),
                (f64::INFINITY, IkJacobian::Dual),
                (50.0, IkJacobian::Auto),
            ] {
                let settings = IkSettings {
                    constraint_weight: weight,
                    jacobian,
                    ..IkSettings::default()
                };
                let tasks: Vec<IkTask> = model
                    .markers
                    .iter()
                    .enumerate()
                    .map(|(k, m)| IkTask {
                        name: m.name.clone(),
                        apply: true,
                        weight: 1.0 + k as f64,
                        kind: IkTaskKind::Marker,
                    })
                    .chain([IkTask {
                        name: "hip_adduction".into(),
                        apply: true,
                        weight: 3.0,
                        kind: IkTaskKind::Coordinate(CoordinateTarget::ManualValue(0.05)),
                    }])
                    .collect();
                let p =
                    IkProblem::new(&model, &markers, "synthetic", Some(&tasks), None, &settings)
                        .unwrap();
                assert_eq!(
                    p.use_motion_subspace,
                    !with_ball && jacobian == IkJacobian::Auto
                );
                let mut ws = p.workspace();
                let x: Vec<f64> = p
                    .variables
                    .iter()
                    .enumerate()
                    .map(|(i, _)| 0.2 * (i as f64 * 0.7).sin())
                    .collect();
                p.evaluate(0, &observed, &x, &mut ws, true);
                let g = ws.gradient.clone();
                let scale = g.iter().fold(0.0f64, |a, b| a.max(b.abs()));
                let h = 1e-6;
                for i in 0..x.len() {
                    let mut xp = x.clone();
                    xp[i] += h;
                    let mut xm = x.clone();
                    xm[i] -= h;
                    let fd = (p.evaluate(0, &observed, &xp, &mut ws, false)
                        - p.evaluate(0, &observed, &xm, &mut ws, false))
                        / (4.0 * h);
                    assert!(
                        (fd - g[i]).abs() < 1e-6 * scale.max(1.0),
                        "ball {with_ball} {jacobian:?} w {weight}: variable {} ∂ = {} vs FD {}",
                        model.coordinates[p.variables[i].0].name,
                        g[i],
                        fd
                    );
                }
                if !with_ball && jacobian == IkJacobian::Auto && weight.is_infinite() {
                    let dual = IkProblem::new(
                        &model,
                        &markers,
                        "synthetic",
                        Some(&tasks),
                        None,
                        &IkSettings {
                            jacobian: IkJacobian::Dual,
                            ..settings.clone()
                        },
                    )
                    .unwrap();
                    let mut wd = dual.workspace();
                    dual.evaluate(0, &observed, &x, &mut wd, true);
                    for (a, b) in ws.hessian.iter().zip(&wd.hessian) {
                        assert!(
                            (a - b).abs() < 1e-12 * (1.0 + a.abs()),
                            "motion subspace {a} vs dual {b}"
                        );
                    }
                }
            }
        }
    }

    /// Exact synthetic markers are fitted exactly: recovered coordinates within 1e-7 (rad, m)
    /// and marker RMS below 1e-8 m, over a moving sequence with warm starts, with the locked
    /// coordinate at its default and the coupler satisfied; with gaps (NaN) in three markers on
    /// some frames the same holds (the remaining markers still determine the pose).
    #[test]
    fn recovers_the_pose_of_exact_markers_with_gaps() {
        let model = leg(true);
        let poses: Vec<Vec<f64>> = (0..20).map(|f| pose(&model, 0.1 * f as f64)).collect();
        let mut markers = synthetic_markers(&model, &poses, 0.01);
        for f in (3..20).step_by(4) {
            for m in [1, 5, 9] {
                markers.positions[f][m] = [f64::NAN; 3];
            }
        }
        let settings = IkSettings {
            accuracy: 1e-10,
            ..IkSettings::default()
        };
        let r = solve_ik(
            &IkInput {
                model: &model,
                markers: &markers,
                marker_file: "synthetic",
                tasks: None,
                coordinate_data: None,
                time_range: None,
            },
            &settings,
            &mut |_, _| {},
        )
        .unwrap();
        assert!(r.unconverged.is_empty(), "{:?}", r.iterations);
        for (f, q) in r.q.iter().enumerate() {
            for (c, (a, b)) in q.iter().zip(&poses[f]).enumerate() {
                assert!(
                    (a - b).abs() < 1e-7,
                    "frame {f} {}: {a} vs {b}",
                    model.coordinates[c].name
                );
            }
            assert!(
                r.errors[f].marker_error_rms < 1e-8,
                "frame {f}: {:?}",
                r.errors[f]
            );
        }
        assert_eq!(r.q[0][10], 0.1, "locked subtalar held at its default");
    }

    /// A marker set that pulls a clamped coordinate past its range ends at the bound (exactly,
    /// by projection), and the marker errors follow OpenSim's definitions.
    #[test]
    fn bounds_hold_and_errors_are_opensim_s() {
        let model = leg(false);
        let mut q = pose(&model, 0.0);
        q[9] = -1.0; // ankle_angle, range [−0.7, 0.5]
        q[11] = match &model.constraints[0] {
            Constraint::CoordinateCoupler { function, .. } => function.eval(q[9]).0,
        };
        let markers = synthetic_markers(&model, &[q.clone()], 0.01);
        let r = solve_ik(
            &IkInput {
                model: &model,
                markers: &markers,
                marker_file: "synthetic",
                tasks: None,
                coordinate_data: None,
                time_range: None,
            },
            &IkSettings::default(),
            &mut |_, _| {},
        )
        .unwrap();
        assert_eq!(r.q[0][9], -0.7, "ankle at its lower bound");
        let p = IkProblem::new(
            &model,
            &markers,
            "synthetic",
            None,
            None,
            &IkSettings::default(),
        )
        .unwrap();
        let e = p.marker_errors(&r.q[0], &markers.positions[0]);
        assert_eq!(e, r.errors[0]);
        // By hand: unweighted squared distances over all markers in use.
        let mut data = Data::<f64>::new(&model);
        forward_kinematics_position(&model, &mut data, &r.q[0]);
        let sq: Vec<f64> = model
            .markers
            .iter()
            .enumerate()
            .map(|(k, m)| {
                let o = markers.positions[0][k];
                (station_position(&data, m.body, &m.location) - Vec3::new(o[0], o[1], o[2]))
                    .norm_squared()
            })
            .collect();
        let total: f64 = sq.iter().sum();
        assert!((e.total_squared_error - total).abs() < 1e-15);
        assert!((e.marker_error_rms - (total / sq.len() as f64).sqrt()).abs() < 1e-15);
        assert!(
            (e.marker_error_max - sq.iter().fold(0.0f64, |a, &b| a.max(b)).sqrt()).abs() < 1e-15
        );
        assert!(e.marker_error_max > 1e-3, "the bound keeps a visible error");
    }

    #[test]
    fn bad_input_is_reported() {
        let model = leg(false);
        let poses: Vec<Vec<f64>> = (0..3).map(|f| pose(&model, f as f64)).collect();
        let markers = synthetic_markers(&model, &poses, 0.01);
        // A task marker absent from the marker data.
        let tasks = vec![IkTask {
            name: "pelvis_0".into(),
            apply: true,
            weight: 1.0,
            kind: IkTaskKind::Marker,
        }];
        let mut renamed = markers.clone();
        renamed.marker_names[0] = "R.ASIS".into();
        let e = solve_ik(
            &IkInput {
                model: &model,
                markers: &renamed,
                marker_file: "trial.trc",
                tasks: Some(&tasks),
                coordinate_data: None,
                time_range: None,
            },
            &IkSettings::default(),
            &mut |_, _| {},
        )
        .unwrap_err();
        assert!(
            matches!(&e, IkError::MissingMarkerColumn { marker, file } if marker == "pelvis_0" && file == "trial.trc"),
            "{e}"
        );
        // Too few markers on frame 2.
        let mut gappy = markers.clone();
        for p in gappy.positions[1].iter_mut().skip(3) {
            *p = [f64::NAN; 3];
        }
        let e = solve_ik(
            &IkInput {
                model: &model,
                markers: &gappy,
                marker_file: "trial.trc",
                tasks: None,
                coordinate_data: None,
                time_range: None,
            },
            &IkSettings::default(),
            &mut |_, _| {},
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                IkError::TooFewMarkers {
                    frame: 2,
                    present: 3,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("t = 0.01"), "{e}");
        // Millimetre data declared as metres.
        let mut mm = markers.clone();
        for f in mm.positions.iter_mut() {
            for p in f.iter_mut() {
                for c in p.iter_mut() {
                    *c *= 1000.0;
                }
            }
        }
        let e = solve_ik(
            &IkInput {
                model: &model,
                markers: &mm,
                marker_file: "trial.trc",
                tasks: None,
                coordinate_data: None,
                time_range: None,
            },
            &IkSettings::default(),
            &mut |_, _| {},
        )
        .unwrap_err();
        assert!(matches!(e, IkError::UnitMismatch { .. }), "{e}");
        // No marker in common.
        let mut none = markers.clone();
        none.marker_names = (0..none.n_markers()).map(|i| format!("x{i}")).collect();
        assert!(matches!(
            solve_ik(
                &IkInput {
                    model: &model,
                    markers: &none,
                    marker_file: "t",
                    tasks: None,
                    coordinate_data: None,
                    time_range: None
                },
                &IkSettings::default(),
                &mut |_, _| {},
            ),
            Err(IkError::NoMarkers { .. })
        ));
        assert!(IkSettings {
            accuracy: 0.0,
            ..IkSettings::default()
        }
        .validate()
        .is_err());
    }

    /// Coordinate tasks: a heavily weighted (1e8) `from_file` target is followed to 1e-6 rad
    /// on every frame (linear interpolation of the file to the marker times), and a
    /// `default_value` task pulls its coordinate to the model default.
    #[test]
    fn coordinate_tasks_follow_their_targets() {
        let model = leg(false);
        let poses: Vec<Vec<f64>> = (0..5).map(|f| pose(&model, 0.2 * f as f64)).collect();
        let markers = synthetic_markers(&model, &poses, 0.01);
        let mut file = Table::new("coordinates", vec!["hip_adduction".into()]);
        for (k, t) in [-0.005, 0.1].iter().enumerate() {
            file.time.push(*t);
            file.data.push(vec![0.2 + 0.5 * k as f64]);
        }
        let mut tasks: Vec<IkTask> = model
            .markers
            .iter()
            .map(|m| IkTask {
                name: m.name.clone(),
                apply: true,
                weight: 1.0,
                kind: IkTaskKind::Marker,
            })
            .collect();
        tasks.push(IkTask {
            name: "hip_adduction".into(),
            apply: true,
            weight: 1e8,
            kind: IkTaskKind::Coordinate(CoordinateTarget::FromFile),
        });
        tasks.push(IkTask {
            name: "hip_flexion".into(),
            apply: true,
            weight: 1e8,
            kind: IkTaskKind::Coordinate(CoordinateTarget::DefaultValue),
        });
        let input = IkInput {
            model: &model,
            markers: &markers,
            marker_file: "synthetic",
            tasks: Some(&tasks),
            coordinate_data: Some(&file),
            time_range: None,
        };
        let r = solve_ik(&input, &IkSettings::default(), &mut |_, _| {}).unwrap();
        for (f, q) in r.q.iter().enumerate() {
            let target = 0.2 + 0.5 * (markers.time[f] + 0.005) / 0.105;
            assert!(
                (q[7] - target).abs() < 1e-6,
                "frame {f}: {} vs {target}",
                q[7]
            );
            assert!(q[6].abs() < 1e-6, "frame {f}: hip_flexion {}", q[6]);
        }
        let missing = IkInput {
            coordinate_data: None,
            ..input
        };
        let e = solve_ik(&missing, &IkSettings::default(), &mut |_, _| {}).unwrap_err();
        assert!(e.to_string().contains("hip_adduction"), "{e}");
    }

    /// OpenSim's frame choice: nearest rows to the (clamped) range ends.
    #[test]
    fn frames_follow_opensim_s_time_range() {
        let model = leg(false);
        let poses: Vec<Vec<f64>> = (0..10).map(|f| pose(&model, f as f64)).collect();
        let markers = synthetic_markers(&model, &poses, 0.01);
        assert_eq!(
            frames_in_range(&markers, Some((0.021, 0.056)), "t").unwrap(),
            (2..=6).collect::<Vec<_>>()
        );
        assert_eq!(
            frames_in_range(&markers, Some((-1.0, 5.0)), "t")
                .unwrap()
                .len(),
            10
        );
        assert!(matches!(
            frames_in_range(&markers, Some((2.0, 3.0)), "t"),
            Err(IkError::EmptyTimeRange { .. })
        ));
    }

    /// The written files read back with OpenSim's layout: degrees for rotational coordinates
    /// only, `inDegrees=yes`, and the marker-error columns.
    #[test]
    fn writes_opensim_files() {
        let model = leg(false);
        let markers = synthetic_markers(&model, &[pose(&model, 0.0), pose(&model, 0.1)], 0.01);
        let r = solve_ik(
            &IkInput {
                model: &model,
                markers: &markers,
                marker_file: "synthetic",
                tasks: None,
                coordinate_data: None,
                time_range: None,
            },
            &IkSettings::default(),
            &mut |_, _| {},
        )
        .unwrap();
        let dir = std::env::temp_dir().join(format!("sprintsim-ik-{}", std::process::id()));
        let motion = dir.join("out").join("trial_ik.mot");
        let errors = r.write(&motion).unwrap();
        assert_eq!(errors, dir.join("out").join("trial_ik_marker_errors.sto"));
        let t = osim::table::read_table(&motion).unwrap();
        assert_eq!(t.in_degrees, Some(true));
        let tilt = t.column_index("pelvis_tilt").unwrap();
        let tx = t.column_index("pelvis_tx").unwrap();
        assert!((t.data[1][tilt] - r.q[1][0].to_degrees()).abs() < 1e-9);
        assert!((t.data[1][tx] - r.q[1][3]).abs() < 1e-12);
        assert_eq!(motion_to_q(&model, &t)[1].len(), model.nq());
        let e = osim::table::read_table(&errors).unwrap();
        assert_eq!(
            e.column_labels,
            [
                "total_squared_error",
                "marker_error_RMS",
                "marker_error_max"
            ]
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
