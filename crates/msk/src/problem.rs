//! [`MskProblem`]: an [`MskModel`], goals and bounds as one [`OcpProblem`] with one
//! [`OcpFunctions`] implementation (the 2022 paper's implicit formulation, Table 1; see the
//! crate doc). Every name is OpenSim's: states `<coordinate>`, `<coordinate>_u`,
//! `<muscle>_tendon_force` (F̃T), `<muscle>_activation`; controls `<actuator>`,
//! `<coordinate>_accel` (u_v̇), `<muscle>_tendon_force_rate`, `<muscle>_activation_rate`,
//! `grf_<sphere or foot>_<x|y|z>`; path rows `dynamics_<coordinate>`, `hill_<muscle>`,
//! `deactivation_<muscle>`, `activation_<muscle>`, `contact_grf_<sphere or foot>_<axis>`;
//! static parameters those of [`crate::FootContact::parameter_names`].

use crate::contact::GrfControls;
use crate::goals::{Goal, GoalMode, Signal};
use crate::layout::Counts;
use crate::periodicity::{EndVariable, Periodicity};
use crate::{Block, DynamicsForm, Layout, MskError, MskModel, Reference};
use model::multibody::{forward_dynamics, forward_kinematics, rnea, Data, ExternalWrench};
use model::muscle::{activation_dynamics_constraints, hill_equilibrium_residual};
use model::path::ActivePathPoint;
use ocp::{Bounds, Endpoints, FinalTime, Guess, OcpFunctions, OcpProblem, Point};
use spatial::{Scalar, Vec3};

/// Bounds of named variables: an exact name wins over a pattern, a pattern over the layer's
/// default (Moco's precedence). A pattern is `prefix*`, `*suffix` or `*` (the first matching
/// pattern, in insertion order, applies).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BoundsRules {
    exact: Vec<(String, Bounds)>,
    patterns: Vec<(String, Bounds)>,
}

impl BoundsRules {
    pub fn set(&mut self, name: &str, bounds: Bounds) -> &mut Self {
        self.exact.retain(|(n, _)| n != name);
        self.exact.push((name.to_string(), bounds));
        self
    }
    pub fn set_pattern(&mut self, pattern: &str, bounds: Bounds) -> &mut Self {
        self.patterns.push((pattern.to_string(), bounds));
        self
    }
    /// The bounds of `name`: exact rule, else first matching pattern, else `default`.
    pub fn resolve(&self, name: &str, default: Bounds) -> Bounds {
        if let Some((_, b)) = self.exact.iter().find(|(n, _)| n == name) {
            return *b;
        }
        let matches = |p: &str| match (p.strip_prefix('*'), p.strip_suffix('*')) {
            (Some(""), _) => true,
            (Some(suffix), _) => name.ends_with(suffix),
            (None, Some(prefix)) => name.starts_with(prefix),
            (None, None) => p == name,
        };
        self.patterns
            .iter()
            .find(|(p, _)| matches(p))
            .map(|(_, b)| *b)
            .unwrap_or(default)
    }
}

/// The groups of path constraints, for the report of constraint violations by group.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathGroup {
    SkeletalDynamics,
    HillEquilibrium,
    Deactivation,
    Activation,
    GrfConsistency,
}

impl PathGroup {
    pub const ALL: [PathGroup; 5] = [
        PathGroup::SkeletalDynamics,
        PathGroup::HillEquilibrium,
        PathGroup::Deactivation,
        PathGroup::Activation,
        PathGroup::GrfConsistency,
    ];
    pub fn key(self) -> &'static str {
        match self {
            PathGroup::SkeletalDynamics => "skeletal_dynamics",
            PathGroup::HillEquilibrium => "hill_equilibrium",
            PathGroup::Deactivation => "activation_dynamics_lower",
            PathGroup::Activation => "activation_dynamics_upper",
            PathGroup::GrfConsistency => "grf_consistency",
        }
    }
    pub fn block(self, l: &Layout) -> Block {
        match self {
            PathGroup::SkeletalDynamics => l.skeletal,
            PathGroup::HillEquilibrium => l.hill,
            PathGroup::Deactivation => l.deactivation,
            PathGroup::Activation => l.activation_bound,
            PathGroup::GrfConsistency => l.grf_consistency,
        }
    }
}

/// Which clock the reference's times are on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ReferenceClock {
    /// Times in seconds: a point at time t reads the row at t (tracking of data).
    #[default]
    Absolute,
    /// Times are normalised τ ∈ [0, 1]: a point reads the row at its τ, so that a problem with a
    /// free final time tracks another solution mesh point by mesh point (the 2022 paper's
    /// predictive simulations track the tracking solution's moments, eq. 10).
    Normalised,
}

/// Per-thread evaluation scratch, one per scalar type.
struct Workspace<T> {
    data: Data<T>,
    ext: Vec<ExternalWrench<T>>,
    feet: Vec<Vec3<T>>,
    tau: Vec<T>,
    arms: Vec<T>,
    points: Vec<ActivePathPoint<T>>,
}

/// The problem: model, layout, reference, goals, and the variables' names and bounds.
pub struct MskProblem {
    pub model: MskModel,
    pub layout: Layout,
    pub reference: Reference,
    pub goals: Vec<Goal>,
    pub initial_time: f64,
    pub final_time: FinalTime,
    pub reference_clock: ReferenceClock,
    pub state_names: Vec<String>,
    pub control_names: Vec<String>,
    pub path_names: Vec<String>,
    /// The static parameters (free contact parameters), with bounds and initial values.
    pub parameter_names: Vec<String>,
    parameter_bounds: Vec<Bounds>,
    initial_parameters: Vec<f64>,
    state_bounds: Vec<Bounds>,
    initial_bounds: Vec<Bounds>,
    final_bounds: Vec<Bounds>,
    control_bounds: Vec<Bounds>,
    path_bounds: Vec<Bounds>,
    /// The foot of each GRF point (x, y, z of [`Layout::grf`] each), and the number of feet.
    grf_point_foot: Vec<usize>,
    n_feet: usize,
    /// (goal, term) of each integral, in order.
    integrals: Vec<(usize, usize)>,
    needs_net_moments: bool,
    /// Some goal reads the contact model's forces at the state ([`GrfControls::None`]).
    needs_contact_forces: bool,
    /// The periodicity boundary constraints, in order.
    pub periodicity: Vec<Periodicity>,
    /// Leave every state and control unscaled in the NLP (scale 1; OpenSim Moco's
    /// `scale_variables_using_bounds = false`) instead of the engine's scaling by bounds.
    pub unscaled_variables: bool,
    id: ocp::WorkspaceId,
}

impl MskProblem {
    /// The layout and names of `model`, default bounds overridden by `rules` (states and
    /// controls by name; `initial:<name>` and `final:<name>` for a state's end bounds). Goals
    /// are added with [`MskProblem::add_goal`]; their reference columns must already be in
    /// `reference`.
    pub fn new(
        model: MskModel,
        reference: Reference,
        initial_time: f64,
        final_time: FinalTime,
        rules: &BoundsRules,
    ) -> Result<Self, MskError> {
        let nq = model.nq();
        let nm = model.muscles.len();
        let implicit = model.dynamics == DynamicsForm::Implicit;
        if !implicit && nm > 0 {
            return Err(MskError::Muscle {
                muscle: model.muscles[0].muscle.name.clone(),
                message: "the explicit skeletal dynamics take rigid-tendon path muscles only \
                          (the compliant muscles' states have no explicit form here)"
                    .into(),
            });
        }
        let n_feet = model.contact.as_ref().map_or(0, |c| c.feet.len());
        let grf_points: Vec<(String, usize)> = model.contact.as_ref().map_or(Vec::new(), |c| {
            c.grf_points()
                .into_iter()
                .map(|(n, f)| (n.to_string(), f))
                .collect()
        });
        let layout = Layout::new(Counts {
            nq,
            muscles: nm,
            path_muscles: model.path_muscles.len(),
            actuators: model.actuators.len(),
            grf_points: grf_points.len(),
            implicit,
        });
        let coords: Vec<&str> = model
            .multibody
            .coordinates
            .iter()
            .map(|c| c.name.as_str())
            .collect();
        let muscles: Vec<&str> = model
            .muscles
            .iter()
            .map(|m| m.muscle.name.as_str())
            .collect();
        let settings = &model.muscle_settings;
        let (tau_a, tau_d) = (
            settings.activation_time_constant,
            settings.deactivation_time_constant,
        );

        let mut state_names = Vec::with_capacity(layout.n_states);
        let mut state_defaults = Vec::with_capacity(layout.n_states);
        for c in &coords {
            state_names.push(c.to_string());
            state_defaults.push(Bounds::FREE);
        }
        for c in &coords {
            state_names.push(format!("{c}_u"));
            state_defaults.push(Bounds::FREE);
        }
        // F̃T, a: the authors' bounds (their code: F̃T ∈ [0, 5], a ∈ [0, 1]).
        for m in &muscles {
            state_names.push(format!("{m}_tendon_force"));
            state_defaults.push(Bounds::new(0.0, 5.0));
        }
        for m in &muscles {
            state_names.push(format!("{m}_activation"));
            state_defaults.push(Bounds::new(0.0, 1.0));
        }
        // A path muscle's activation and excitation share its control bounds (Moco's
        // `bound_activation_from_excitation`).
        for m in &model.path_muscles {
            state_names.push(format!("{}_activation", m.muscle.name));
            state_defaults.push(Bounds::new(
                m.activation.min_control,
                m.activation.max_control,
            ));
        }
        let mut control_names = Vec::with_capacity(layout.n_controls);
        let mut control_defaults = Vec::with_capacity(layout.n_controls);
        for m in &model.path_muscles {
            control_names.push(m.muscle.name.clone());
            control_defaults.push(Bounds::new(
                m.activation.min_control,
                m.activation.max_control,
            ));
        }
        for a in &model.actuators {
            control_names.push(a.name.clone());
            control_defaults.push(Bounds::new(a.min_control, a.max_control));
        }
        for c in coords.iter().take(layout.acceleration.len) {
            control_names.push(format!("{c}_accel"));
            control_defaults.push(Bounds::FREE);
        }
        // u_F̃T ∈ ±100 s⁻¹ (the authors' scale), u_ȧ ∈ [−1/τd, 1/τa] (eq. 1.7–1.8 at a = 1, 0).
        for m in &muscles {
            control_names.push(format!("{m}_tendon_force_rate"));
            control_defaults.push(Bounds::new(-100.0, 100.0));
        }
        for m in &muscles {
            control_names.push(format!("{m}_activation_rate"));
            control_defaults.push(Bounds::new(-1.0 / tau_d, 1.0 / tau_a));
        }
        for (f, _) in &grf_points {
            for axis in ["x", "y", "z"] {
                control_names.push(format!("grf_{f}_{axis}"));
                control_defaults.push(Bounds::FREE);
            }
        }
        let mut path_names = Vec::with_capacity(layout.n_path);
        let mut path_bounds = Vec::with_capacity(layout.n_path);
        for c in coords.iter().take(layout.skeletal.len) {
            path_names.push(format!("dynamics_{c}"));
            path_bounds.push(Bounds::fixed(0.0));
        }
        for m in &muscles {
            path_names.push(format!("hill_{m}"));
            path_bounds.push(Bounds::fixed(0.0));
        }
        for m in &muscles {
            path_names.push(format!("deactivation_{m}"));
            path_bounds.push(Bounds::new(0.0, f64::INFINITY));
        }
        for m in &muscles {
            path_names.push(format!("activation_{m}"));
            path_bounds.push(Bounds::new(f64::NEG_INFINITY, 1.0 / tau_a));
        }
        for (f, _) in &grf_points {
            for axis in ["x", "y", "z"] {
                path_names.push(format!("contact_grf_{f}_{axis}"));
                path_bounds.push(Bounds::fixed(0.0));
            }
        }
        let state_bounds = state_names
            .iter()
            .zip(&state_defaults)
            .map(|(n, d)| rules.resolve(n, *d))
            .collect();
        let initial_bounds = state_names
            .iter()
            .map(|n| rules.resolve(&format!("initial:{n}"), Bounds::FREE))
            .collect();
        let final_bounds = state_names
            .iter()
            .map(|n| rules.resolve(&format!("final:{n}"), Bounds::FREE))
            .collect();
        let control_bounds = control_names
            .iter()
            .zip(&control_defaults)
            .map(|(n, d)| rules.resolve(n, *d))
            .collect();
        let (parameter_names, parameter_bounds, initial_parameters) = model
            .contact
            .as_ref()
            .map_or((Vec::new(), Vec::new(), Vec::new()), |c| {
                (
                    c.parameter_names(),
                    c.parameter_bounds(),
                    c.initial_parameters(),
                )
            });
        Ok(Self {
            parameter_names,
            parameter_bounds,
            initial_parameters,
            model,
            layout,
            reference,
            goals: Vec::new(),
            initial_time,
            final_time,
            reference_clock: ReferenceClock::Absolute,
            state_names,
            control_names,
            path_names,
            state_bounds,
            initial_bounds,
            final_bounds,
            control_bounds,
            path_bounds,
            grf_point_foot: grf_points.iter().map(|&(_, f)| f).collect(),
            n_feet,
            integrals: Vec::new(),
            needs_net_moments: false,
            needs_contact_forces: false,
            periodicity: Vec::new(),
            unscaled_variables: false,
            id: ocp::WorkspaceId::new(),
        })
    }

    /// Adds the periodicity constraint `initial`(t₀) = `last`(t_f) between two states or two
    /// controls, by name.
    pub fn add_periodicity(&mut self, initial: &str, last: &str) -> Result<(), MskError> {
        let find = |name: &str| {
            if let Some(k) = self.state_names.iter().position(|n| n == name) {
                Ok(EndVariable::State(k))
            } else if let Some(k) = self.control_names.iter().position(|n| n == name) {
                Ok(EndVariable::Control(k))
            } else {
                Err(MskError::Bounds {
                    name: name.to_string(),
                    message: "periodicity: no state or control of this name".into(),
                })
            }
        };
        let (a, b) = (find(initial)?, find(last)?);
        if matches!(
            (a, b),
            (EndVariable::State(_), EndVariable::Control(_))
                | (EndVariable::Control(_), EndVariable::State(_))
        ) {
            return Err(MskError::Bounds {
                name: initial.to_string(),
                message: format!("periodicity pairs a state with a control (`{last}`)"),
            });
        }
        self.periodicity.push(Periodicity {
            name: format!("periodic {initial} -> {last}"),
            initial: a,
            last: b,
        });
        Ok(())
    }

    /// Adds a goal (checked); goals of weight 0 are kept out of the problem.
    pub fn add_goal(&mut self, goal: Goal) -> Result<(), MskError> {
        goal.validate()?;
        if let Some(t) = goal.terms().iter().find(|t| match t.signal {
            Signal::State(i) => i >= self.layout.n_states,
            Signal::Control(i) => i >= self.layout.n_controls,
            Signal::NetMoment(c) => c >= self.model.nq(),
            Signal::FootGrf { foot, axis } => foot >= self.n_feet || axis > 2,
        }) {
            return Err(MskError::Goal {
                goal: goal.name.clone(),
                message: format!(
                    "term `{}` measures a variable the problem does not have",
                    t.name
                ),
            });
        }
        if goal.needs_net_moments() && !self.model.path_muscles.is_empty() {
            return Err(MskError::Goal {
                goal: goal.name.clone(),
                message: "net moments of path muscles are not provided".into(),
            });
        }
        if goal.weight == 0.0 {
            return Ok(());
        }
        let g = self.goals.len();
        for k in 0..goal.terms().len() {
            self.integrals.push((g, k));
        }
        self.needs_net_moments |= goal.needs_net_moments();
        let without_controls = self
            .model
            .contact
            .as_ref()
            .is_some_and(|c| c.grf_controls == GrfControls::None);
        self.needs_contact_forces |= without_controls
            && goal
                .terms()
                .iter()
                .any(|t| matches!(t.signal, Signal::FootGrf { .. }));
        self.goals.push(goal);
        Ok(())
    }

    pub fn state_bounds(&self, name: &str) -> Option<Bounds> {
        let k = self.state_names.iter().position(|n| n == name)?;
        Some(self.state_bounds[k])
    }

    pub fn control_bounds(&self, name: &str) -> Option<Bounds> {
        let k = self.control_names.iter().position(|n| n == name)?;
        Some(self.control_bounds[k])
    }

    /// The [`OcpProblem`] (explicit linear dynamics eq. 1.1–1.4, path constraints eq. 1.5–1.9,
    /// one integral per goal term named `<goal>/<term>`, the final-time goals as Mayer terms of
    /// the duration tf − t0, eq. 9).
    pub fn ocp(&self) -> Result<OcpProblem, ocp::OcpError> {
        let mut p = OcpProblem::new(self.initial_time, self.final_time);
        for (k, n) in self.state_names.iter().enumerate() {
            p.add_state(
                n,
                self.state_bounds[k],
                self.initial_bounds[k],
                self.final_bounds[k],
            );
        }
        for (n, b) in self.control_names.iter().zip(&self.control_bounds) {
            p.add_control(n, *b);
        }
        for (n, b) in self.parameter_names.iter().zip(&self.parameter_bounds) {
            p.add_parameter(n, *b);
        }
        for (n, b) in self.path_names.iter().zip(&self.path_bounds) {
            p.add_path_constraint(n, *b);
        }
        for c in &self.periodicity {
            p.add_boundary_constraint(&c.name, Bounds::fixed(0.0));
        }
        if self.unscaled_variables {
            for v in &mut p.states {
                v.scale = Some(1.0);
            }
            for v in &mut p.controls {
                v.scale = Some(1.0);
            }
        }
        for &(g, k) in &self.integrals {
            let goal = &self.goals[g];
            p.add_integral(&format!("{}/{}", goal.name, goal.terms()[k].name));
        }
        for goal in &self.goals {
            if goal.mode == GoalMode::FinalTime {
                p.add_endpoint_term(&goal.name);
            }
        }
        p.validate()?;
        Ok(p)
    }

    /// A guess from named columns over time (states and controls by name), anything absent at
    /// the middle of its bounds, every value clamped into its bounds; the static parameters at
    /// their initial values.
    pub fn guess(&self, time: Vec<f64>, columns: Vec<(String, Vec<f64>)>) -> Guess {
        let mut guess = Guess {
            time,
            ..Default::default()
        };
        for (n, v) in self.parameter_names.iter().zip(&self.initial_parameters) {
            guess.parameters.insert(n.clone(), *v);
        }
        for (name, values) in columns {
            let b = self
                .state_bounds(&name)
                .or_else(|| self.control_bounds(&name))
                .unwrap_or(Bounds::FREE);
            let clamped = values.iter().map(|v| v.clamp(b.lower, b.upper)).collect();
            guess.columns.insert(name, clamped);
        }
        guess
    }

    fn with_workspace<T: Scalar, R>(&self, f: impl FnOnce(&mut Workspace<T>) -> R) -> R {
        ocp::with_thread_workspace(
            self.id,
            || {
                let model = &self.model.multibody;
                let n_spheres = self.model.contact.as_ref().map_or(0, |c| c.spheres.len());
                Workspace::<T> {
                    data: Data::new(model),
                    ext: Vec::with_capacity(n_spheres + 1),
                    feet: vec![Vec3::zero(); self.n_feet],
                    tau: vec![T::zero(); model.nq()],
                    arms: vec![T::zero(); self.model.max_spanned().max(1)],
                    points: Vec::new(),
                }
            },
            f,
        )
    }

    /// Contact and drag wrenches into `ws.ext`, per-foot forces into `ws.feet`, after a
    /// kinematics pass at (q, v), with the static parameters `p`.
    fn external_loads<T: Scalar>(&self, ws: &mut Workspace<T>, q: &[T], v: &[T], p: &[T]) {
        forward_kinematics(&self.model.multibody, &mut ws.data, q, v);
        ws.ext.clear();
        if let Some(c) = &self.model.contact {
            c.evaluate(&ws.data, p, &mut ws.ext, &mut ws.feet);
        }
        if let Some((body, force, point)) = self.model.drag_wrench(&ws.data) {
            ws.ext.push(ExternalWrench {
                body,
                force_in_world: force,
                point_in_world: point,
                torque_in_world: Vec3::zero(),
            });
        }
    }

    /// Net generalised forces of the force elements (τ of eq. 1.5) at a solution point, f64.
    pub fn net_moments(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        let l = &self.layout;
        self.with_workspace::<f64, _>(|ws| {
            self.model.actuator_forces(
                l.q.of(x),
                l.v.of(x),
                l.tendon_force.of(x),
                l.actuators.of(u),
                &mut ws.arms,
                &mut ws.tau,
            );
            ws.tau.clone()
        })
    }

    /// Per-foot contact-model forces at (q, v) with static parameters `p`, f64 (H − C_GRF of
    /// eq. 1.9).
    pub fn contact_forces(&self, x: &[f64], p: &[f64]) -> Vec<[f64; 3]> {
        let l = &self.layout;
        self.with_workspace::<f64, _>(|ws| {
            self.external_loads(ws, l.q.of(x), l.v.of(x), p);
            ws.feet.iter().map(|f| f.to_array()).collect()
        })
    }

    /// Per-foot sums of the GRF controls u_GRF (N), in the order of the contact's feet.
    pub fn foot_grf_controls(&self, u: &[f64]) -> Vec<[f64; 3]> {
        (0..self.n_feet)
            .map(|foot| std::array::from_fn(|axis| self.foot_grf(u, foot, axis)))
            .collect()
    }

    /// Per-foot GRF control of one axis, summed over the foot's points (generic).
    fn foot_grf<T: Scalar>(&self, u: &[T], foot: usize, axis: usize) -> T {
        let mut total = T::zero();
        for (k, &f) in self.grf_point_foot.iter().enumerate() {
            if f == foot {
                total += u[self.layout.grf.at(3 * k + axis)];
            }
        }
        total
    }

    /// Each contact sphere's force and point of application (N, m; ground frame) at state `x`
    /// with static parameters `p`, in the order of the contact's spheres, f64.
    pub fn sphere_forces(&self, x: &[f64], p: &[f64]) -> Vec<([f64; 3], [f64; 3])> {
        let l = &self.layout;
        let n = self.model.contact.as_ref().map_or(0, |c| c.spheres.len());
        self.with_workspace::<f64, _>(|ws| {
            self.external_loads(ws, l.q.of(x), l.v.of(x), p);
            ws.ext[..n]
                .iter()
                .map(|w| (w.force_in_world.to_array(), w.point_in_world.to_array()))
                .collect()
        })
    }

    /// The generalised forces that move the model along (q, v, v̇) under the contact and drag
    /// loads with static parameters `p` (inverse dynamics, N·m or N per coordinate), f64.
    pub fn inverse_dynamics(&self, q: &[f64], v: &[f64], a: &[f64], p: &[f64]) -> Vec<f64> {
        self.with_workspace::<f64, _>(|ws| {
            self.external_loads(ws, q, v, p);
            let ext = std::mem::take(&mut ws.ext);
            let tau = rnea(&self.model.multibody, &mut ws.data, q, v, a, &ext).to_vec();
            ws.ext = ext;
            tau
        })
    }

    /// The initial values of the static parameters (in the order of `parameter_names`).
    pub fn initial_parameters(&self) -> &[f64] {
        &self.initial_parameters
    }

    /// The path rows at (x, u) with static parameters `p`, f64 (for the report of violations
    /// by group).
    pub fn path_values(&self, t: f64, x: &[f64], u: &[f64], p: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.layout.n_path];
        let pt = Point {
            t,
            tau: self.normalised_time(t),
            x,
            xdot: &[],
            u,
            p,
        };
        self.path(&pt, &mut out);
        out
    }

    /// τ of time `t` with the final time's fixed value or guess.
    fn normalised_time(&self, t: f64) -> f64 {
        let tf = match self.final_time {
            FinalTime::Fixed(tf) => tf,
            FinalTime::Free { guess, .. } => guess,
        };
        (t - self.initial_time) / (tf - self.initial_time)
    }

    /// The largest violation of each path group's bounds at (x, u) with static parameters `p`.
    pub fn path_violations(
        &self,
        t: f64,
        x: &[f64],
        u: &[f64],
        p: &[f64],
    ) -> Vec<(PathGroup, f64)> {
        let values = self.path_values(t, x, u, p);
        PathGroup::ALL
            .iter()
            .map(|&g| {
                let b = g.block(&self.layout);
                let worst = b
                    .range()
                    .map(|r| {
                        let lim = self.path_bounds[r];
                        (lim.lower - values[r]).max(values[r] - lim.upper).max(0.0)
                    })
                    .fold(0.0, f64::max);
                (g, worst)
            })
            .collect()
    }
}

impl MskProblem {
    /// The path muscles' loads at activations `a` after a kinematics pass: point forces
    /// appended to `ws.ext`, the moving points' generalised forces added to `ws.tau`.
    fn path_muscle_loads<T: Scalar>(&self, ws: &mut Workspace<T>, q: &[T], v: &[T], a: &[T]) {
        let mut points = std::mem::take(&mut ws.points);
        for (m, muscle) in self.model.path_muscles.iter().enumerate() {
            muscle.add_loads(&ws.data, q, v, a[m], &mut points, &mut ws.ext, &mut ws.tau);
        }
        ws.points = points;
    }

    /// v̇ = M⁻¹ (τ + Ext − c) ([`DynamicsForm::Explicit`]); NaN where the mass matrix is not
    /// positive definite (IPOPT then cuts the step).
    fn explicit_acceleration<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let l = &self.layout;
        let (q, v) = (l.q.of(pt.x), l.v.of(pt.x));
        self.with_workspace::<T, _>(|ws| {
            self.external_loads(ws, q, v, pt.p);
            self.model.actuator_forces(
                q,
                v,
                l.tendon_force.of(pt.x),
                l.actuators.of(pt.u),
                &mut ws.arms,
                &mut ws.tau,
            );
            self.path_muscle_loads(ws, q, v, l.path_activation.of(pt.x));
            let ext = std::mem::take(&mut ws.ext);
            match forward_dynamics(&self.model.multibody, &mut ws.data, q, v, &ws.tau, &ext) {
                Ok(a) => out.copy_from_slice(a),
                Err(_) => out.fill(T::from_f64(f64::NAN)),
            }
            ws.ext = ext;
        });
    }
}

impl OcpFunctions for MskProblem {
    /// Eq. 1.1–1.4: ẋ = [v, u_v̇, u_F̃T, u_ȧ]; explicit: v̇ by forward dynamics; the path
    /// muscles' ȧ from their excitations.
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let l = &self.layout;
        l.q.of_mut(out).copy_from_slice(l.v.of(pt.x));
        let (e, a) = (l.excitation.of(pt.u), l.path_activation.of(pt.x));
        for (m, muscle) in self.model.path_muscles.iter().enumerate() {
            out[l.path_activation.at(m)] = muscle.activation_derivative(e[m], a[m]);
        }
        if self.model.dynamics == DynamicsForm::Explicit {
            self.explicit_acceleration(pt, l.v.of_mut(out));
            return;
        }
        l.v.of_mut(out).copy_from_slice(l.acceleration.of(pt.u));
        l.tendon_force
            .of_mut(out)
            .copy_from_slice(l.tendon_force_rate.of(pt.u));
        l.activation
            .of_mut(out)
            .copy_from_slice(l.activation_rate.of(pt.u));
    }

    /// Eq. 1.5–1.9 at interval starts.
    fn path<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let l = &self.layout;
        let (q, v) = (l.q.of(pt.x), l.v.of(pt.x));
        let (ft, a) = (l.tendon_force.of(pt.x), l.activation.of(pt.x));
        let (ft_rate, a_rate) = (l.tendon_force_rate.of(pt.u), l.activation_rate.of(pt.u));
        let model = &self.model;
        self.with_workspace::<T, _>(|ws| {
            self.external_loads(ws, q, v, pt.p);
            // Eq. 1.9; with a control per sphere, eq. 1.5 applies the controls.
            let u_grf = l.grf.of(pt.u);
            let mut consistency = |k: usize, force: [T; 3]| {
                for (axis, component) in force.into_iter().enumerate() {
                    let i = 3 * k + axis;
                    out[l.grf_consistency.at(i)] = component - u_grf[i];
                }
            };
            match model.contact.as_ref().map(|c| c.grf_controls) {
                Some(GrfControls::PerSphere) => {
                    for (k, wrench) in ws.ext[..self.grf_point_foot.len()].iter_mut().enumerate() {
                        consistency(k, wrench.force_in_world.to_array());
                        wrench.force_in_world =
                            Vec3::new(u_grf[3 * k], u_grf[3 * k + 1], u_grf[3 * k + 2]);
                    }
                }
                Some(GrfControls::PerFoot) => {
                    for (f, force) in ws.feet.iter().enumerate() {
                        consistency(f, force.to_array());
                    }
                }
                Some(GrfControls::None) | None => {}
            }
            if model.dynamics == DynamicsForm::Explicit {
                return;
            }
            if !model.path_muscles.is_empty() {
                ws.tau.fill(T::zero());
                self.path_muscle_loads(ws, q, v, l.path_activation.of(pt.x));
            }
            let ext = std::mem::take(&mut ws.ext);
            let id = rnea(
                &model.multibody,
                &mut ws.data,
                q,
                v,
                l.acceleration.of(pt.u),
                &ext,
            );
            ws.ext = ext;
            l.skeletal.of_mut(out).copy_from_slice(id);
            // Muscles: geometry once for the moments (eq. 1.5) and the Hill equilibrium (1.6).
            for (m, mu) in model.muscles.iter().enumerate() {
                let n = mu.coordinates.len();
                let (lmt, vmt) = model.muscle_geometry(m, q, v, &mut ws.arms[..n]);
                let force = ft[m] * mu.muscle.max_isometric_force;
                for (k, &c) in mu.coordinates.iter().enumerate() {
                    out[l.skeletal.at(c)] -= force * ws.arms[k];
                }
                out[l.hill.at(m)] =
                    hill_equilibrium_residual(&mu.muscle, a[m], lmt, vmt, ft[m], ft_rate[m]);
                let [lower, upper] =
                    activation_dynamics_constraints(&model.muscle_settings, a[m], a_rate[m]);
                out[l.deactivation.at(m)] = lower;
                out[l.activation_bound.at(m)] =
                    upper + 1.0 / model.muscle_settings.activation_time_constant;
            }
            let skeletal = l.skeletal.of_mut(out);
            let controls = l.actuators.of(pt.u);
            for (k, (act, &c)) in model
                .actuators
                .iter()
                .zip(&model.actuator_coordinates)
                .enumerate()
            {
                skeletal[c] -= act.generalized_force(controls[k]);
            }
            for (s, &c) in model.springs.iter().zip(&model.spring_coordinates) {
                skeletal[c] -= s.generalized_force(q[c], v[c]);
            }
            if !model.path_muscles.is_empty() {
                for (row, t) in skeletal.iter_mut().zip(&ws.tau) {
                    *row -= *t;
                }
            }
        });
    }

    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let target = self.reference.row_at(match self.reference_clock {
            ReferenceClock::Absolute => pt.t.re(),
            ReferenceClock::Normalised => pt.tau,
        });
        let l = &self.layout;
        let mut body = |tau: &[T], feet: &[Vec3<T>]| {
            for (o, &(g, k)) in self.integrals.iter().enumerate() {
                let goal = &self.goals[g];
                let term = &goal.terms()[k];
                let s = match term.signal {
                    Signal::State(i) => pt.x[i],
                    Signal::Control(i) => pt.u[i],
                    Signal::NetMoment(c) => tau[c],
                    Signal::FootGrf { foot, axis } if self.needs_contact_forces => {
                        feet[foot].to_array()[axis]
                    }
                    Signal::FootGrf { foot, axis } => self.foot_grf(pt.u, foot, axis),
                };
                let e = match term.target {
                    Some(c) => s - target[c],
                    None => s,
                } * (1.0 / term.normalisation);
                out[o] = e * e * (goal.weight * term.weight);
            }
        };
        if self.needs_net_moments || self.needs_contact_forces {
            self.with_workspace::<T, _>(|ws| {
                let (q, v) = (l.q.of(pt.x), l.v.of(pt.x));
                if self.needs_net_moments {
                    self.model.actuator_forces(
                        q,
                        v,
                        l.tendon_force.of(pt.x),
                        l.actuators.of(pt.u),
                        &mut ws.arms,
                        &mut ws.tau,
                    );
                }
                if self.needs_contact_forces {
                    self.external_loads(ws, q, v, pt.p);
                }
                body(&ws.tau, &ws.feet);
            });
        } else {
            body(&[], &[]);
        }
    }

    /// The periodicity rows: initial minus final value of each pair.
    fn boundary<T: Scalar>(&self, ends: &Endpoints<'_, T>, out: &mut [T]) {
        let value = |v: EndVariable, x: &[T], u: &[T]| match v {
            EndVariable::State(k) => x[k],
            EndVariable::Control(k) => u[k],
        };
        for (row, c) in out.iter_mut().zip(&self.periodicity) {
            *row = value(c.initial, ends.x0, ends.u0) - value(c.last, ends.xf, ends.uf);
        }
    }

    fn mayer<T: Scalar>(&self, ends: &Endpoints<'_, T>, out: &mut [T]) {
        let mut o = 0;
        for goal in &self.goals {
            if goal.mode == GoalMode::FinalTime {
                out[o] = (ends.tf - ends.t0) * goal.weight;
                o += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_precedence_exact_then_pattern_then_default() {
        let mut r = BoundsRules::default();
        r.set_pattern("*_activation", Bounds::new(0.05, 1.0))
            .set_pattern("hip_*", Bounds::new(-1.0, 1.0))
            .set("hip_flexion_r", Bounds::new(-2.0, 2.0));
        let d = Bounds::new(0.0, 9.0);
        assert_eq!(r.resolve("hip_flexion_r", d), Bounds::new(-2.0, 2.0));
        assert_eq!(r.resolve("hip_adduction_r", d), Bounds::new(-1.0, 1.0));
        assert_eq!(r.resolve("soleus_r_activation", d), Bounds::new(0.05, 1.0));
        assert_eq!(r.resolve("knee_angle_r", d), d);
        r.set_pattern("*", Bounds::FREE);
        assert_eq!(r.resolve("knee_angle_r", d), Bounds::FREE);
    }
}
