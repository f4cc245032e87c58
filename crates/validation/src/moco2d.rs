//! OpenSim Moco's 2D walking tracking example (`gaitTracking()` of `example2DWalking.cpp`,
//! opensim-core `OpenSim/Examples/Moco/example2DWalking/`), solved by sprintsim.
//!
//! The problem is a configuration of the musculoskeletal problem layer ([`msk`]): the model's
//! muscles as [`PathMuscle`]s, its spheres with their own contact ([`OwnContact`],
//! [`GrfControls::None`]), the explicit dynamics, the three goals from the goal library, the
//! periodicity pairs as [`MskProblem::add_periodicity`] rows; [`MskProblem`] is its
//! `OcpFunctions`. This module reads the example's files and writes Moco's outputs.
//!
//! The problem, term by term against the published source (`examples/moco_2d_walking.toml`
//! holds every number):
//!
//! - **Model** `2D_gait.osim` as is (`ModelProcessor("2D_gait.osim")`, no operators): 10
//!   coordinates, 18 `DeGrooteFregly2016Muscle` with rigid tendons, OpenSim's curve constants
//!   ([`CurveConstants::OpenSim`]), the file's `fiber_damping`, activation and deactivation time
//!   constants, `activation_dynamics_smoothing` (default 0.1), 1 `CoordinateActuator`
//!   `lumbarAct` (optimal force × control), 4 `SmoothSphereHalfSpaceForce`s. Dynamics explicit,
//!   Moco's default `multibody_dynamics_mode = "explicit"`: q̇ = u, u̇ = M⁻¹(τ − c), ȧ =
//!   DeGrooteFregly2016Muscle's activation dynamics.
//! - **States** q, u of every coordinate and each muscle's activation; **controls** each
//!   muscle's excitation and `lumbarAct`. Bounds: the example's `setStateInfo` values for every
//!   coordinate (radians), speeds ±50 (Moco's default), activations and excitations
//!   [min_control, max_control] = [0.01, 1] (Moco's `bound_activation_from_excitation`),
//!   `lumbarAct` [−150, 150]. Initial time 0, final time fixed (`set_final_time`).
//! - **State tracking** (`MocoStateTrackingGoal` "state_tracking", weight 1): ∫ Σᵢ wᵢ (xᵢ −
//!   x̂ᵢ(t))² dt, not divided by duration (its `calcGoalImpl` returns the integral), wᵢ = 1 for
//!   the 10 values and, with `track_reference_position_derivatives`, the 10 speeds. Reference:
//!   `referenceCoordinates.sto` through `TabOpLowPassFilter(6)` (padding, resampling at the
//!   smallest step since the table is non-uniform by ~1e-9, OpenSim's `lowpassIIR`;
//!   [`signal::opensim::pad_and_lowpass`]), trimmed to the data's range; x̂ is a quintic GCV
//!   spline (error variance 0, `GCVSplineSet`) of each column and the speeds its first derivative.
//! - **Control effort** (`MocoControlGoal` "control_effort", weight 10): ∫ Σ u² dt over all 19
//!   controls with weight 1 each, not divided by duration or displacement.
//! - **Contact tracking** (`MocoContactTrackingGoal` "contact", weight 1): ∫ Σ_groups |P(F −
//!   F̂(t))|² dt / (m g), with F the sum of the group's sphere forces on the foot (heel + front,
//!   the force on the sphere since `applied_to_body` is the sphere's body), F̂ a quintic GCV
//!   spline of the ExternalForce's columns, P the projection onto the plane normal to (0, 0, 1)
//!   (fore-aft and vertical), m g the total mass times |gravity| (its `m_denominator`).
//! - **Symmetry** (`MocoPeriodicityGoal`, an endpoint constraint): for `_r` coordinates x_r(t₀) =
//!   x_l(t_f) and for `_l` x_l(t₀) = x_r(t_f), values and speeds; other coordinates except
//!   `pelvis_tx` periodic (value and speed); `pelvis_tx` speed periodic; activations swapped like
//!   the sided coordinates; the control pair `addControlPair("/lumbarAct")`, lumbarAct(t₀) =
//!   lumbarAct(t_f) (the first and last control of the mesh, [`ocp::Endpoints`]' `u0`, `uf`).
//! - **Mesh** 50 intervals; **transcription** trapezoidal (same as Moco's) or flipped
//!   Legendre–Gauss–Radau degree 3 (Moco's `legendre-gauss-radau-3` with controls constant per
//!   interval here, at every collocation point in Moco); Moco's default Hermite–Simpson is not
//!   in the engine. **Solver** IPOPT, limited-memory Hessian, MUMPS, `tol`,
//!   `constr_viol_tol`, `dual_inf_tol`, `compl_inf_tol` and the `acceptable_*` twins 1e-4 (as
//!   `MocoCasADiSolver` sets them from `optim_convergence_tolerance` and
//!   `optim_constraint_tolerance`), `max_iter` 1000, and MocoCasADiSolver's scaling: variables
//!   unscaled (`scale_variables_using_bounds` false; `solver.unscaled_variables`), IPOPT's
//!   `gradient-based` row and objective scaling (`solver.ipopt_gradient_scaling`), the ±50
//!   speed bounds in the NLP. Two differences of method: exact dual-number derivatives instead
//!   of Moco's finite differences, and the barrier strategy: the example file chooses IPOPT's
//!   adaptive μ with the probing oracle (`mu_strategy`, `[solver.ipopt] mu_oracle`) where Moco
//!   keeps IPOPT's default monotone μ: adaptive-probing lands on Moco's optimum in fewer
//!   iterations, where monotone stops a little above it at the same tolerances. With the
//!   engine's own half-range variable scaling and Betts row scaling instead of Moco's, IPOPT
//!   did not reach Moco's objective. Measured figures: README.md, "Results", and
//!   `docs/performance.md`.
//! - **Guess** Moco's `"bounds"` guess (midpoints) with the tracked states applied
//!   (`set_apply_tracked_states_to_guess`).
//! - **Final time**: the example sets 0.47008941 s, but OpenSim 4.6 resamples the filtered table
//!   to end at 0.47008934 s and MocoTrack then rejects the later time, so the file uses 0.47 s
//!   (the value the data README's Moco timing used).

use model::contact::{HalfSpace, SmoothContactParameters};
use model::elements::{ActuatorRole, CoordinateActuator};
use model::multibody::{forward_kinematics, rnea, BodyId, Data, ForceElement, Model};
use model::muscle::{CurveConstants, DeGrooteMuscle, DeGrooteSettings, MuscleParameters};
use msk::goals::{self, TrackedCoordinate, TrackedGrf};
use msk::{
    BoundsRules, DynamicsForm, ExplicitActivation, FootContact, FreeContact, Goal, GrfControls,
    MskError, MskModel, MskProblem, OwnContact, PathMuscle, Reference, StudySphere,
};
use ocp::{
    Bounds, FinalTime, Guess, IpoptSolver, IterationInfo, OcpFunctions, OcpProblem, OcpSettings,
    Point, ProgressSink, SolveControl, Transcription,
};
use serde::{Deserialize, Serialize};
use signal::gcv::{GcvCriterion, GcvSpline};
use spatial::Vec3;
use sprint::moco_trajectory::{control_row, moco_header};
use sprint::study::StudyKind;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Errors of reading, building, solving and writing the Moco 2D walking problem.
#[derive(Debug, thiserror::Error)]
pub enum Moco2dError {
    #[error("cannot read `{path}`: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Unreadable, not UTF-8, TOML syntax, an unknown key or a wrong type: names line,
    /// column and key.
    #[error(transparent)]
    Toml(#[from] sprint::toml_file::TomlFileError),
    #[error("`{path}`: kind is `{found}`, expected `moco-2d-walking`")]
    WrongKind { path: PathBuf, found: StudyKind },
    #[error("`{path}`: {message}")]
    BadConfig { path: PathBuf, message: String },
    #[error("model `{path}`: {message}")]
    Model { path: PathBuf, message: String },
    #[error("model `{path}`: muscle `{muscle}`: {message}")]
    Muscle {
        path: PathBuf,
        muscle: String,
        message: String,
    },
    #[error("table `{path}`: {message}")]
    Table { path: PathBuf, message: String },
    #[error("external loads `{path}`: {message}")]
    ExternalLoads { path: PathBuf, message: String },
    #[error(transparent)]
    Ocp(#[from] ocp::OcpError),
    #[error("cannot write `{path}`: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Goal weights (`MocoTrack` global state-tracking weight, `control_effort` and `contact`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalWeights {
    pub state_tracking: f64,
    pub control_effort: f64,
    pub contact_tracking: f64,
}

/// One `addContactGroup(forces, external_force)` of the contact-tracking goal.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactGroupConfig {
    pub external_force: String,
    pub forces: Vec<String>,
}

/// Solver settings (`MocoCasADiSolver` settings of the example).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// `"trapezoidal"` or `"legendre-gauss-radau-<d>"` (Moco's spelling).
    pub transcription: String,
    pub mesh_intervals: usize,
    pub convergence_tolerance: f64,
    pub constraint_tolerance: f64,
    pub max_iterations: i32,
    /// Worker threads for point evaluation (0: one per core, the default like Moco's).
    #[serde(default)]
    pub threads: usize,
    /// Let the engine scale the objective by its largest gradient at the guess (default off).
    #[serde(default)]
    pub scale_objective: bool,
    /// Leave the ±`speed_bound` speed bounds out of the NLP (they are inactive at Moco's
    /// solution; the engine scales a bounded variable by its half-range, 50 rad/s here, which
    /// is 10–100 times the speeds' size). The summary reports the largest speed.
    #[serde(default)]
    pub speed_bounds_unenforced: bool,
    /// Scale rows and objective by IPOPT's `gradient-based` method (as Moco's CasADi/IPOPT
    /// does) instead of the engine's own row and objective scaling.
    #[serde(default)]
    pub ipopt_gradient_scaling: bool,
    /// Leave every variable unscaled in the NLP (MocoCasADiSolver's default,
    /// `scale_variables_using_bounds` false) instead of the engine's half-range scaling.
    #[serde(default)]
    pub unscaled_variables: bool,
    /// IPOPT `mu_strategy`: `"monotone"` (the default here: IPOPT's, and so Moco's) or
    /// `"adaptive"` (the example's, with `mu_oracle` in `[solver.ipopt]`).
    #[serde(default = "default_mu_strategy")]
    pub mu_strategy: String,
    /// `"limited-memory"` (IPOPT's quasi-Newton update, the default) or `"exact"` (the exact
    /// Hessian of the Lagrangian, `ocp::HessianMode`; MocoCasADiSolver's
    /// `optim_hessian_approximation = "exact"`).
    #[serde(default)]
    pub hessian: ocp::HessianMode,
    /// With `hessian = "exact"`: first this many iterations with the limited-memory Hessian
    /// (`ocp::OcpSettings::limited_memory_iterations`; 0: exact from the start).
    #[serde(default)]
    pub limited_memory_iterations: usize,
    /// With `hessian = "exact"`: hand over earlier, once five consecutive limited-memory
    /// iterations have a primal infeasibility at or below this
    /// (`ocp::OcpSettings::hand_over_infeasibility`; 0: only at `limited_memory_iterations`).
    #[serde(default)]
    pub hand_over_infeasibility: f64,
    /// With `hessian = "exact"` and `limited_memory_iterations > 0`: how the exact phase
    /// starts, `"warm"` (the default) or `"restart"` (`ocp::HandOver`).
    #[serde(default)]
    pub hand_over: ocp::HandOver,
    /// Further IPOPT options by name (`[solver.ipopt]`), set last.
    #[serde(default)]
    pub ipopt: BTreeMap<String, sprint::study::IpoptValue>,
}

fn default_mu_strategy() -> String {
    "monotone".into()
}

/// The problem file (`examples/moco_2d_walking.toml`); paths relative to the file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Moco2dConfig {
    /// Must be `"moco-2d-walking"` (the `kind` key every study file may carry).
    pub kind: StudyKind,
    pub model: PathBuf,
    pub states_reference: PathBuf,
    pub external_loads: PathBuf,
    pub lowpass_cutoff_hz: f64,
    pub initial_time: f64,
    pub final_time: f64,
    pub weights: GoalWeights,
    pub contact_groups: Vec<ContactGroupConfig>,
    /// `projection = "plane"` with this normal (MocoContactTrackingGoal); `None` tracks all 3.
    pub contact_projection_plane_normal: Option<[f64; 3]>,
    /// Bounds of coordinate values by coordinate name: degrees for rotational coordinates,
    /// metres for translational ones (as the example writes `-20 * Pi / 180` …).
    pub coordinate_bounds: BTreeMap<String, [f64; 2]>,
    /// Bounds of every speed (Moco's default ±50).
    pub speed_bound: f64,
    pub solver: SolverConfig,
    /// The file read (set by [`Moco2dConfig::read`]), named in errors about its keys.
    #[serde(skip)]
    pub source: PathBuf,
}

impl Moco2dConfig {
    /// Reads and checks a problem file. Errors name the file; an unknown or missing key, a
    /// value of the wrong type and malformed TOML also give toml's line, column and key.
    pub fn read(path: &Path) -> Result<Self, Moco2dError> {
        let mut cfg: Moco2dConfig = sprint::toml_file::load(path)?;
        cfg.source = path.to_path_buf();
        if cfg.kind != StudyKind::Moco2dWalking {
            return Err(Moco2dError::WrongKind {
                path: path.to_path_buf(),
                found: cfg.kind,
            });
        }
        let bad = |message: String| Moco2dError::BadConfig {
            path: path.to_path_buf(),
            message,
        };
        if !positive(cfg.final_time - cfg.initial_time) {
            return Err(bad(format!(
                "final_time {} must exceed initial_time {}",
                cfg.final_time, cfg.initial_time
            )));
        }
        if cfg.solver.mesh_intervals == 0 {
            return Err(bad("solver.mesh_intervals must be at least 1".into()));
        }
        cfg.transcription().map_err(bad)?;
        for (name, w) in [
            ("state_tracking", cfg.weights.state_tracking),
            ("control_effort", cfg.weights.control_effort),
            ("contact_tracking", cfg.weights.contact_tracking),
        ] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(bad(format!("weights.{name} = {w} must be finite and >= 0")));
            }
        }
        for (name, tol) in [
            ("convergence_tolerance", cfg.solver.convergence_tolerance),
            ("constraint_tolerance", cfg.solver.constraint_tolerance),
        ] {
            if !(tol.is_finite() && tol > 0.0) {
                return Err(bad(format!("solver.{name} = {tol} must be positive")));
            }
        }
        if !positive(cfg.lowpass_cutoff_hz) || !positive(cfg.speed_bound) {
            return Err(bad(
                "lowpass_cutoff_hz and speed_bound must be positive".into()
            ));
        }
        Ok(cfg)
    }

    /// The engine's scheme for `solver.transcription`.
    pub fn transcription(&self) -> Result<Transcription, String> {
        let s = self.solver.transcription.as_str();
        if s == "trapezoidal" {
            return Ok(Transcription::Trapezoidal);
        }
        if let Some(d) = s.strip_prefix("legendre-gauss-radau-") {
            if let Ok(degree) = d.parse::<usize>() {
                if (1..=9).contains(&degree) {
                    return Ok(Transcription::Radau { degree });
                }
            }
        }
        Err(format!(
            "solver.transcription `{s}`: expected `trapezoidal` or `legendre-gauss-radau-<1..9>` \
             (Moco's default hermite-simpson is not provided)"
        ))
    }
}

/// The problem: the configuration, the musculoskeletal problem it becomes (the layer's
/// [`MskProblem`], its one `OcpFunctions`), and the references the reports compare with.
pub struct Moco2dProblem {
    pub config: Moco2dConfig,
    pub msk: MskProblem,
    /// Per contact group (the contact's feet, in order): its name and GCV splines of the
    /// reference force x, y, z.
    pub groups: Vec<(String, [GcvSpline; 3])>,
    /// Per coordinate (model order): the reference spline of its value.
    pub coordinate_refs: Vec<GcvSpline>,
    /// The filtered, trimmed reference table (times and columns in coordinate order).
    pub reference_time: Vec<f64>,
    pub reference_values: Vec<Vec<f64>>,
    /// m g of the contact goal's denominator.
    pub weight_n: f64,
    projection: Option<Vec3<f64>>,
}

/// Random points for the engine's sparsity detection (see [`solve_and_write`]).
const SPARSITY_SAMPLES: usize = 30;

/// Moco's state and control names for the `.sto` (component paths of this model).
pub struct Names {
    pub states: Vec<String>,
    pub controls: Vec<String>,
}

/// `v > 0`, false for NaN.
fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

fn resolve(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

fn child_f64(node: roxmltree::Node<'_, '_>, name: &str) -> Option<Result<f64, String>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
        .map(|c| {
            let t = c.text().unwrap_or("").trim();
            t.parse::<f64>()
                .map_err(|_| format!("<{name}> `{t}` is not a number"))
        })
}

fn child_text<'a>(node: roxmltree::Node<'a, 'a>, name: &str) -> Option<&'a str> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == name)
        .map(|c| c.text().unwrap_or("").trim())
}

/// DeGrooteFregly2016Muscle properties the generic reader does not keep.
struct DgfProperties {
    fiber_damping: f64,
    activation_time_constant: f64,
    deactivation_time_constant: f64,
    activation_smoothing: f64,
    min_control: f64,
    max_control: f64,
}

fn dgf_properties(path: &Path) -> Result<BTreeMap<String, DgfProperties>, Moco2dError> {
    let text = std::fs::read_to_string(path).map_err(|source| Moco2dError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let doc = roxmltree::Document::parse(&text).map_err(|e| Moco2dError::Model {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut out = BTreeMap::new();
    for node in doc
        .descendants()
        .filter(|n| n.is_element() && n.tag_name().name() == "DeGrooteFregly2016Muscle")
    {
        let name = node.attribute("name").unwrap_or("").to_string();
        let err = |message: String| Moco2dError::Muscle {
            path: path.to_path_buf(),
            muscle: name.clone(),
            message,
        };
        let get = |prop: &str, default: f64| -> Result<f64, Moco2dError> {
            child_f64(node, prop).unwrap_or(Ok(default)).map_err(&err)
        };
        if child_text(node, "ignore_tendon_compliance") != Some("true") {
            return Err(err(
                "ignore_tendon_compliance must be true (the example's rigid tendons)".into(),
            ));
        }
        if child_text(node, "ignore_activation_dynamics") == Some("true") {
            return Err(err(
                "ignore_activation_dynamics = true is not supported".into()
            ));
        }
        if child_text(node, "ignore_passive_fiber_force") == Some("true") {
            return Err(err(
                "ignore_passive_fiber_force = true is not supported".into()
            ));
        }
        // OpenSim's defaults (DeGrooteFregly2016Muscle::constructProperties).
        for (prop, default) in [
            ("active_force_width_scale", 1.0),
            ("passive_fiber_strain_at_one_norm_force", 0.6),
        ] {
            let v = get(prop, default)?;
            if (v - default).abs() > 1e-12 {
                return Err(err(format!(
                    "{prop} = {v} differs from the curve set's {default}"
                )));
            }
        }
        out.insert(
            name.clone(),
            DgfProperties {
                fiber_damping: get("fiber_damping", 0.0)?,
                activation_time_constant: get("activation_time_constant", 0.015)?,
                deactivation_time_constant: get("deactivation_time_constant", 0.060)?,
                activation_smoothing: get("activation_dynamics_smoothing", 0.1)?,
                min_control: get("min_control", 0.01)?,
                max_control: get("max_control", 1.0)?,
            },
        );
    }
    Ok(out)
}

/// Quintic GCV splines (error variance 0, OpenSim's `GCVSplineSet`) of `columns` over `time`.
fn splines(time: &[f64], columns: &[Vec<f64>], path: &Path) -> Result<Vec<GcvSpline>, Moco2dError> {
    columns
        .iter()
        .map(|c| {
            GcvSpline::fit(5, time, c, GcvCriterion::ErrorVariance(0.0)).map_err(|e| {
                Moco2dError::Table {
                    path: path.to_path_buf(),
                    message: format!("spline fit: {e}"),
                }
            })
        })
        .collect()
}

/// `TabOpLowPassFilter(cutoff)` as OpenSim 4.6 applies it (its output has the data's rows,
/// from t₀ in steps of the smallest step, as MocoTrack's `_tracked_states.sto` shows): resample
/// a non-uniform table at its smallest step with quintic GCV splines, pad by half the rows
/// (odd reflection), OpenSim's `lowpassIIR`, and drop the padding. Returns times and columns.
pub fn lowpass_like_moco(
    time: &[f64],
    columns: &[Vec<f64>],
    cutoff_hz: f64,
) -> Result<(Vec<f64>, Vec<Vec<f64>>), signal::SignalError> {
    let dt = signal::opensim::min_time_step(time);
    let n = time.len();
    let avg = (time[n - 1] - time[0]) / (n - 1) as f64;
    let (t, cols) = if avg - dt > f64::EPSILON {
        signal::opensim::resample_like_opensim(time, columns, dt)?
    } else {
        (time.to_vec(), columns.to_vec())
    };
    let n_pad = t.len() / 2;
    let mut out = Vec::with_capacity(cols.len());
    for c in &cols {
        let padded = signal::opensim::pad(c, n_pad)?;
        let filtered = signal::opensim::lowpass_iir(dt, cutoff_hz, &padded)?;
        out.push(filtered[n_pad..n_pad + t.len()].to_vec());
    }
    Ok((t, out))
}

fn coordinate_path(model: &Model, c: usize) -> String {
    let coord = &model.coordinates[c];
    format!(
        "/jointset/{}/{}",
        model.joints[coord.joint.0].name, coord.name
    )
}

impl Moco2dProblem {
    /// Loads the model, the references and the force elements named by `config` (paths relative
    /// to `base`, the problem file's folder). A file that does not exist, a coordinate or
    /// contact force the model lacks, and other bad values are errors naming the problem file
    /// ([`Moco2dConfig::source`], else `base`) and the key.
    pub fn build(config: Moco2dConfig, base: &Path) -> Result<Self, Moco2dError> {
        let study = if config.source.as_os_str().is_empty() {
            base.to_path_buf()
        } else {
            config.source.clone()
        };
        let bad = |message: String| Moco2dError::BadConfig {
            path: study.clone(),
            message,
        };
        for (key, file) in [
            ("model", &config.model),
            ("states_reference", &config.states_reference),
            ("external_loads", &config.external_loads),
        ] {
            let resolved = resolve(base, file);
            if !resolved.is_file() {
                return Err(bad(format!("`{key}`: no file `{}`", resolved.display())));
            }
        }
        let model_path = resolve(base, &config.model);
        let model =
            osim::model_reader::read_model(&model_path).map_err(|e| Moco2dError::Model {
                path: model_path.clone(),
                message: e.to_string(),
            })?;
        let merr = |message: String| Moco2dError::Model {
            path: model_path.clone(),
            message,
        };
        let dgf = dgf_properties(&model_path)?;

        let mut msk_model = MskModel::new(model.clone(), DeGrooteSettings::default());
        msk_model.dynamics = DynamicsForm::Explicit;
        let mut lumbar = None;
        let mut contacts = Vec::new();
        for f in &model.forces {
            match f {
                ForceElement::Muscle(m) => {
                    let props = dgf.get(&m.name).ok_or_else(|| {
                        merr(format!(
                            "muscle `{}` is a {}, the example needs DeGrooteFregly2016Muscle",
                            m.name, m.type_name
                        ))
                    })?;
                    if !m.path_wraps.is_empty() {
                        return Err(merr(format!("muscle `{}` wraps; not supported", m.name)));
                    }
                    let settings = DeGrooteSettings {
                        constants: CurveConstants::OpenSim,
                        tendon_stiffness: None,
                        max_contraction_velocity: m.max_contraction_velocity,
                        max_isometric_force_scale: 1.0,
                        fiber_damping: props.fiber_damping,
                        activation_time_constant: props.activation_time_constant,
                        deactivation_time_constant: props.deactivation_time_constant,
                    };
                    let params = MuscleParameters::from_spec(m);
                    let muscle = DeGrooteMuscle::new(&params, &settings).map_err(|e| {
                        Moco2dError::Muscle {
                            path: model_path.clone(),
                            muscle: m.name.clone(),
                            message: e.to_string(),
                        }
                    })?;
                    msk_model
                        .add_path_muscle(PathMuscle {
                            muscle,
                            points: m.path_points.clone(),
                            activation: ExplicitActivation {
                                activation_time_constant: props.activation_time_constant,
                                deactivation_time_constant: props.deactivation_time_constant,
                                smoothing: props.activation_smoothing,
                                min_control: props.min_control,
                                max_control: props.max_control,
                            },
                        })
                        .map_err(|e| merr(e.to_string()))?;
                }
                ForceElement::CoordinateActuator(a) => {
                    if lumbar.is_some() {
                        return Err(merr(format!(
                            "a second CoordinateActuator `{}`; the example has one",
                            a.name
                        )));
                    }
                    let actuator = CoordinateActuator::new(
                        &a.name,
                        &model.coordinates[a.coordinate.0].name,
                        a.optimal_force,
                        a.min_control,
                        a.max_control,
                        ActuatorRole::Joint,
                    )
                    .map_err(|e| merr(e.to_string()))?;
                    lumbar = Some(actuator);
                }
                ForceElement::SmoothSphereHalfSpace(c) => {
                    contacts.push(contact_sphere(&model, c).map_err(&merr)?);
                }
                ForceElement::HuntCrossley(c) => {
                    return Err(merr(format!(
                        "HuntCrossleyForce `{}` is not supported",
                        c.name
                    )));
                }
            }
        }
        let lumbar = lumbar.ok_or_else(|| merr("no CoordinateActuator".into()))?;
        msk_model
            .add_actuator(lumbar)
            .map_err(|e| merr(e.to_string()))?;

        // Coordinates reference: filter, trim, spline.
        let ref_path = resolve(base, &config.states_reference);
        let table = osim::table::read_table(&ref_path).map_err(|e| Moco2dError::Table {
            path: ref_path.clone(),
            message: e.to_string(),
        })?;
        if table.in_degrees == Some(true) {
            return Err(Moco2dError::Table {
                path: ref_path,
                message: "inDegrees=yes is not supported (the example's table is in radians)"
                    .into(),
            });
        }
        let mut raw = Vec::new();
        for c in 0..model.coordinates.len() {
            let label = format!("{}/value", coordinate_path(&model, c));
            let k = table
                .column_index(&label)
                .ok_or_else(|| Moco2dError::Table {
                    path: ref_path.clone(),
                    message: format!(
                        "no column `{label}` for coordinate `{}`",
                        model.coordinates[c].name
                    ),
                })?;
            raw.push(table.column_at(k));
        }
        let (reference_time, reference_values) =
            lowpass_like_moco(&table.time, &raw, config.lowpass_cutoff_hz).map_err(|e| {
                Moco2dError::Table {
                    path: ref_path.clone(),
                    message: format!("low-pass filter: {e}"),
                }
            })?;
        let coordinate_refs = splines(&reference_time, &reference_values, &ref_path)?;

        // GRF references.
        let el_path = resolve(base, &config.external_loads);
        let loads = osim::external_loads::read_external_loads(&el_path).map_err(|e| {
            Moco2dError::ExternalLoads {
                path: el_path.clone(),
                message: e.to_string(),
            }
        })?;
        let elerr = |message: String| Moco2dError::ExternalLoads {
            path: el_path.clone(),
            message,
        };
        let mut groups = Vec::new();
        let mut sphere_group: Vec<Option<usize>> = vec![None; contacts.len()];
        for g in &config.contact_groups {
            let ef = loads
                .forces
                .iter()
                .find(|f| f.spec.name == g.external_force)
                .ok_or_else(|| elerr(format!("no ExternalForce `{}`", g.external_force)))?;
            if ef.spec.force_expressed_in_body != "ground" {
                return Err(elerr(format!(
                    "ExternalForce `{}`: force_expressed_in_body `{}` (only ground supported)",
                    g.external_force, ef.spec.force_expressed_in_body
                )));
            }
            let cols: Vec<Vec<f64>> = ["x", "y", "z"]
                .iter()
                .map(|axis| {
                    let label = format!("{}{axis}", ef.spec.force_identifier);
                    loads
                        .data
                        .column(&label)
                        .ok_or_else(|| elerr(format!("data file has no column `{label}`")))
                })
                .collect::<Result<_, _>>()?;
            let sp = splines(&loads.data.time, &cols, &loads.datafile)?;
            for name in &g.forces {
                let k = contacts
                    .iter()
                    .position(|c: &StudySphere| &c.name == name)
                    .ok_or_else(|| {
                        bad(format!(
                            "`contact_groups`: model `{}` has no SmoothSphereHalfSpaceForce \
                             `{name}`",
                            model_path.display()
                        ))
                    })?;
                let body = model.bodies[contacts[k].body.0].name.clone();
                if body != ef.spec.applied_to_body {
                    return Err(elerr(format!(
                        "contact `{name}` is on `{body}`, ExternalForce `{}` on `{}`",
                        g.external_force, ef.spec.applied_to_body
                    )));
                }
                if sphere_group[k].is_some() {
                    return Err(bad(format!(
                        "`contact_groups`: contact `{name}` is in two groups"
                    )));
                }
                sphere_group[k] = Some(groups.len());
            }
            let [x, y, z]: [GcvSpline; 3] = sp
                .try_into()
                .map_err(|_| elerr("three force columns expected".into()))?;
            groups.push((g.external_force.clone(), [x, y, z]));
        }
        let g = model.gravity;
        let weight_n = model.total_mass() * (g.x * g.x + g.y * g.y + g.z * g.z).sqrt();
        let projection = match config.contact_projection_plane_normal {
            Some(n) => {
                let v = Vec3::new(n[0], n[1], n[2]);
                let len = v.norm();
                if !positive(len) {
                    return Err(bad("`contact_projection_plane_normal` is zero".into()));
                }
                let unit = v.scale(1.0 / len);
                if ![unit.x, unit.y, unit.z].iter().any(|c| c.abs() == 1.0) {
                    return Err(bad(format!(
                        "`contact_projection_plane_normal` {n:?}: only a coordinate axis is \
                         supported (the goal tracks the other two components)"
                    )));
                }
                Some(unit)
            }
            None => None,
        };
        for name in config.coordinate_bounds.keys() {
            if model.coordinate_id(name).is_none() {
                return Err(bad(format!(
                    "`coordinate_bounds.{name}`: model `{}` has no coordinate `{name}`",
                    model_path.display()
                )));
            }
        }
        // The contact: each group is a foot of the layer's contact; spheres in no group are
        // applied but not tracked (one extra foot).
        let ungrouped = sphere_group.iter().any(Option::is_none);
        let mut feet: Vec<String> = groups.iter().map(|(name, _)| name.clone()).collect();
        if ungrouped {
            feet.push("ungrouped".into());
        }
        for (sphere, group) in contacts.iter_mut().zip(&sphere_group) {
            sphere.foot = group.unwrap_or(groups.len());
        }
        if let Some(first) = contacts.first() {
            let parameters = first
                .own
                .map(|o| o.parameters)
                .ok_or_else(|| merr("contact spheres without their parameters".into()))?;
            msk_model.contact = Some(FootContact {
                floor_heights_m: vec![0.0; feet.len()],
                feet,
                spheres: contacts,
                parameters,
                grf_controls: GrfControls::None,
                free: FreeContact::default(),
            });
        }

        let times = point_times(&config)?;
        let nq = model.nq();
        let mut reference = Reference::new(times.clone()).map_err(|e| bad(e.to_string()))?;
        let mut tracked = Vec::with_capacity(nq);
        for (c, spline) in coordinate_refs.iter().enumerate() {
            let name = &model.coordinates[c].name;
            let values: Vec<f64> = times.iter().map(|&t| spline.value(t)).collect();
            let speeds: Vec<f64> = times.iter().map(|&t| spline.derivative(1, t)).collect();
            let msk_err = |e: MskError| bad(e.to_string());
            reference.add_column(name, &values).map_err(msk_err)?;
            reference
                .add_column(&format!("{name}_u"), &speeds)
                .map_err(msk_err)?;
            tracked.push(c);
        }
        let mut tracked_grf = Vec::new();
        for (g, (name, refs)) in groups.iter().enumerate() {
            for (axis, label) in ["x", "y", "z"].iter().enumerate() {
                if projection.is_some_and(|n| n.to_array()[axis].abs() == 1.0) {
                    continue;
                }
                let column = format!("{name}_{label}");
                let values: Vec<f64> = times.iter().map(|&t| refs[axis].value(t)).collect();
                reference
                    .add_column(&column, &values)
                    .map_err(|e| bad(e.to_string()))?;
                tracked_grf.push(TrackedGrf {
                    foot: g,
                    axis,
                    name: column.clone(),
                    column,
                    // |P(F − F̂)|² / (m g): each component's normalisation is √(m g).
                    normalisation: weight_n.sqrt(),
                    weight: 1.0,
                });
            }
        }

        let mut rules = BoundsRules::default();
        for (c, coord) in model.coordinates.iter().enumerate() {
            let b = match config.coordinate_bounds.get(&coord.name) {
                Some([lo, hi]) => {
                    let f = if coord.motion_type.is_rotational() {
                        std::f64::consts::PI / 180.0
                    } else {
                        1.0
                    };
                    Bounds::new(lo * f, hi * f)
                }
                None => Bounds::new(coord.range[0], coord.range[1]),
            };
            rules.set(&coord.name, b);
            if !config.solver.speed_bounds_unenforced {
                let s = config.speed_bound;
                rules.set(
                    &format!("{}_u", model.coordinates[c].name),
                    Bounds::new(-s, s),
                );
            }
        }
        let mut msk = MskProblem::new(
            msk_model,
            reference,
            config.initial_time,
            FinalTime::Fixed(config.final_time),
            &rules,
        )
        .map_err(|e| merr(e.to_string()))?;
        msk.unscaled_variables = config.solver.unscaled_variables;
        let layout = msk.layout.clone();
        let goal_err = |e: MskError| bad(e.to_string());
        let names = Self::moco_names(&msk);
        let tracked: Vec<TrackedCoordinate> = tracked
            .iter()
            .map(|&c| TrackedCoordinate {
                coordinate: c,
                name: names.states[c].clone(),
                column: model.coordinates[c].name.clone(),
                normalisation: 1.0,
            })
            .collect();
        let speeds: Vec<TrackedCoordinate> = tracked
            .iter()
            .map(|t| TrackedCoordinate {
                name: names.states[layout.v.at(t.coordinate)].clone(),
                column: format!("{}_u", t.column),
                ..t.clone()
            })
            .collect();
        let w = &config.weights;
        let values = goals::coordinate_tracking("values", 1.0, &layout, &msk.reference, &tracked)
            .map_err(goal_err)?;
        let rates = goals::speed_tracking("speeds", 1.0, &layout, &msk.reference, &speeds)
            .map_err(goal_err)?;
        msk.add_goal(Goal::integral(
            "state_tracking",
            w.state_tracking,
            [values.terms(), rates.terms()].concat(),
        ))
        .map_err(goal_err)?;
        let mut effort: Vec<(usize, String, f64)> = (0..layout.excitation.len)
            .map(|m| (layout.excitation.at(m), names.controls[m].clone(), 1.0))
            .collect();
        effort.extend((0..layout.actuators.len).map(|a| {
            let k = layout.actuators.at(a);
            (k, names.controls[k].clone(), 1.0)
        }));
        msk.add_goal(goals::selected_control_minimisation(
            "control_effort",
            w.control_effort,
            &effort,
        ))
        .map_err(goal_err)?;
        if !tracked_grf.is_empty() {
            msk.add_goal(
                goals::grf_tracking("contact", w.contact_tracking, &msk.reference, &tracked_grf)
                    .map_err(goal_err)?,
            )
            .map_err(goal_err)?;
        }
        let problem = Self {
            config,
            msk,
            groups,
            coordinate_refs,
            reference_time,
            reference_values,
            weight_n,
            projection,
        };
        let pairs = problem.symmetry_pairs().map_err(&merr)?;
        let mut msk = problem.msk;
        for (a, b) in pairs {
            let (a, b) = (msk.state_names[a].clone(), msk.state_names[b].clone());
            msk.add_periodicity(&a, &b)
                .map_err(|e| merr(e.to_string()))?;
        }
        // The example's control pair `addControlPair("/lumbarAct")`.
        let lumbar = msk.control_names[layout.actuators.at(0)].clone();
        msk.add_periodicity(&lumbar, &lumbar)
            .map_err(|e| merr(e.to_string()))?;
        Ok(Self { msk, ..problem })
    }

    pub fn nq(&self) -> usize {
        self.msk.model.nq()
    }

    /// The multibody model.
    pub fn model(&self) -> &Model {
        &self.msk.model.multibody
    }

    /// The muscles, in the model's order.
    pub fn muscles(&self) -> &[PathMuscle] {
        &self.msk.model.path_muscles
    }

    /// The contact spheres (`SmoothSphereHalfSpaceForce`s), in the model's order.
    pub fn spheres(&self) -> &[StudySphere] {
        self.msk
            .model
            .contact
            .as_ref()
            .map_or(&[], |c| c.spheres.as_slice())
    }

    /// Index of `lumbarAct` among the controls (the muscles' excitations come first).
    pub fn lumbar_control(&self) -> usize {
        self.msk.layout.actuators.at(0)
    }

    /// State names (q, u, activations) and control names (excitations, lumbarAct) in Moco's
    /// spelling: `/jointset/<joint>/<coord>/value`, `/speed`, `/<muscle>/activation`,
    /// `/<muscle>`, `/<actuator>` (this model keeps its forces in `<components>`, so their paths
    /// are at the root, as Moco's solution columns show), in the order of the layer's states
    /// and controls.
    pub fn names(&self) -> Names {
        Self::moco_names(&self.msk)
    }

    fn moco_names(msk: &MskProblem) -> Names {
        let model = &msk.model.multibody;
        let nq = model.nq();
        let mut states: Vec<String> = (0..nq)
            .map(|c| format!("{}/value", coordinate_path(model, c)))
            .collect();
        states.extend((0..nq).map(|c| format!("{}/speed", coordinate_path(model, c))));
        states.extend(
            msk.model
                .path_muscles
                .iter()
                .map(|m| format!("/{}/activation", m.muscle.name)),
        );
        let controls = msk.control_names.iter().map(|n| format!("/{n}")).collect();
        Names { states, controls }
    }

    /// The optimal control problem (bounds, symmetry constraints, the three goals).
    pub fn ocp(&self) -> Result<OcpProblem, Moco2dError> {
        Ok(self.msk.ocp()?)
    }

    /// MocoPeriodicityGoal pairs (initial state index, final state index), as the example builds
    /// them: sided coordinates and activations swap `_r`/`_l`, others periodic except the
    /// `_tx` value.
    pub fn symmetry_pairs(&self) -> Result<Vec<(usize, usize)>, String> {
        let nq = self.nq();
        let model = self.model();
        let coord = |name: &str| {
            model
                .coordinate_id(name)
                .map(|c| c.0)
                .ok_or_else(|| format!("no coordinate `{name}` to pair with"))
        };
        let mut pairs = Vec::new();
        for (c, co) in model.coordinates.iter().enumerate() {
            let n = &co.name;
            let other = if let Some(stem) = n.strip_suffix("_r") {
                Some(coord(&format!("{stem}_l"))?)
            } else if let Some(stem) = n.strip_suffix("_l") {
                Some(coord(&format!("{stem}_r"))?)
            } else {
                None
            };
            match other {
                Some(o) => {
                    pairs.push((c, o));
                    pairs.push((nq + c, nq + o));
                }
                None if !n.ends_with("_tx") => {
                    pairs.push((c, c));
                    pairs.push((nq + c, nq + c));
                }
                None => pairs.push((nq + c, nq + c)),
            }
        }
        let muscles = self.muscles();
        let activation = self.msk.layout.path_activation;
        let mname = |m: usize| muscles[m].muscle.name.as_str();
        for m in 0..muscles.len() {
            let n = mname(m);
            let partner = if let Some(stem) = n.strip_suffix("_r") {
                format!("{stem}_l")
            } else if let Some(stem) = n.strip_suffix("_l") {
                format!("{stem}_r")
            } else {
                continue;
            };
            let o = (0..muscles.len())
                .find(|&k| mname(k) == partner)
                .ok_or_else(|| format!("muscle `{n}` has no partner `{partner}`"))?;
            pairs.push((activation.at(m), activation.at(o)));
        }
        Ok(pairs)
    }

    /// Moco's `"bounds"` guess with the tracked states applied: q and u from the reference
    /// splines on a 101-point grid; the rest at bound midpoints (the engine's default).
    pub fn guess(&self) -> Guess {
        let cfg = &self.config;
        let n = 101;
        let time: Vec<f64> = (0..n)
            .map(|k| {
                cfg.initial_time + (cfg.final_time - cfg.initial_time) * k as f64 / (n - 1) as f64
            })
            .collect();
        let mut columns = Vec::new();
        for (c, s) in self.coordinate_refs.iter().enumerate() {
            let name = &self.model().coordinates[c].name;
            columns.push((name.clone(), time.iter().map(|&t| s.value(t)).collect()));
            columns.push((
                format!("{name}_u"),
                time.iter().map(|&t| s.derivative(1, t)).collect(),
            ));
        }
        self.msk.guess(time, columns)
    }

    /// The layer's state vector of coordinates `q`, speeds `u` and activations `a` (zero
    /// when empty).
    fn state(&self, q: &[f64], u: &[f64], a: &[f64]) -> Vec<f64> {
        let l = &self.msk.layout;
        let mut x = vec![0.0; l.n_states];
        l.q.of_mut(&mut x).copy_from_slice(q);
        l.v.of_mut(&mut x).copy_from_slice(u);
        if !a.is_empty() {
            l.path_activation.of_mut(&mut x).copy_from_slice(a);
        }
        x
    }

    /// Each contact group's ground reaction (force, centre of pressure on the floor, free moment)
    /// at the state `x` (the layer's states), for the report's animation.
    pub fn ground_reactions(&self, x: &[f64]) -> Vec<sprint::tracking::FootWrench> {
        let spheres = self.msk.sphere_forces(x, &[]);
        let group_of: Vec<usize> = self
            .spheres()
            .iter()
            .map(|s| {
                if s.foot < self.groups.len() {
                    s.foot
                } else {
                    usize::MAX
                }
            })
            .collect();
        let floor = self
            .spheres()
            .first()
            .and_then(|s| s.own)
            .map_or(0.0, |o| o.half_space.point_in_world.y);
        sprint::tracking::foot_wrench(&spheres, &group_of, &vec![floor; self.groups.len()])
    }

    /// Muscle-tendon lengths, speeds and tendon forces at a state (checks against OpenSim).
    pub fn muscle_states(&self, q: &[f64], u: &[f64], activation: &[f64]) -> Vec<(f64, f64, f64)> {
        let model = self.model();
        let mut data = Data::<f64>::new(model);
        forward_kinematics(model, &mut data, q, u);
        let mut points = Vec::new();
        self.muscles()
            .iter()
            .zip(activation)
            .map(|(m, &a)| {
                let (l, v) = m.geometry(&data, q, u, &mut points);
                (l, v, m.tendon_force(a, l, v))
            })
            .collect()
    }

    /// Generalized forces (N·m or N, model coordinate order) of the muscles alone at a state,
    /// for checks against OpenSim (Σ_m F_m r_m): the muscles' point forces by a static RNEA
    /// difference, plus their moving points' terms.
    pub fn muscle_generalized_forces(&self, q: &[f64], u: &[f64], activation: &[f64]) -> Vec<f64> {
        let model = self.model();
        let nq = self.nq();
        let mut data = Data::<f64>::new(model);
        forward_kinematics(model, &mut data, q, u);
        let (mut ext, mut tau, mut points) = (Vec::new(), vec![0.0; nq], Vec::new());
        for (m, &a) in self.muscles().iter().zip(activation) {
            m.add_loads(&data, q, u, a, &mut points, &mut ext, &mut tau);
        }
        let zero = vec![0.0; nq];
        let mut d2 = Data::new(model);
        let with = rnea(model, &mut d2, q, &zero, &zero, &ext).to_vec();
        let without = rnea(model, &mut d2, q, &zero, &zero, &[]).to_vec();
        (0..nq).map(|c| without[c] - with[c] + tau[c]).collect()
    }

    /// Each contact's force on its sphere (ground frame) at a state.
    pub fn contact_sphere_forces(&self, q: &[f64], u: &[f64]) -> Vec<[f64; 3]> {
        let x = self.state(q, u, &[]);
        self.msk
            .sphere_forces(&x, &[])
            .into_iter()
            .map(|(f, _)| f)
            .collect()
    }

    /// Each contact group's total force at a state (same order as `groups`).
    pub fn group_forces(&self, q: &[f64], u: &[f64]) -> Vec<[f64; 3]> {
        if self.spheres().is_empty() {
            return vec![[0.0; 3]; self.groups.len()];
        }
        let x = self.state(q, u, &[]);
        let mut forces = self.msk.contact_forces(&x, &[]);
        forces.truncate(self.groups.len());
        forces
    }
}

/// The times of the transcription's points (uniform mesh), where the references are sampled:
/// every tracking term reads its reference there exactly.
fn point_times(cfg: &Moco2dConfig) -> Result<Vec<f64>, Moco2dError> {
    let n = cfg.solver.mesh_intervals;
    let nodes = match cfg
        .transcription()
        .map_err(|message| Moco2dError::BadConfig {
            path: cfg.source.clone(),
            message,
        })? {
        Transcription::Trapezoidal => vec![0.0, 1.0],
        Transcription::Radau { degree } => {
            ocp::collocation::Collocation::flipped_radau(degree).nodes
        }
    };
    let (t0, tf) = (cfg.initial_time, cfg.final_time);
    let mut times = Vec::new();
    for i in 0..n {
        for &s in &nodes {
            let tau = (i as f64 + s) / n as f64;
            times.push(t0 + (tf - t0) * tau);
        }
    }
    times.sort_by(f64::total_cmp);
    times.dedup_by(|a, b| (*a - *b).abs() < 1e-13);
    Ok(times)
}

/// A `SmoothSphereHalfSpaceForce` as a sphere of the layer's contact with its own parameters
/// and half-space (its foot is set from the contact groups).
fn contact_sphere(
    model: &Model,
    c: &model::multibody::SmoothSphereHalfSpaceForceSpec,
) -> Result<StudySphere, String> {
    let geom = |name: &str| {
        let stem = name.rsplit('/').next().unwrap_or(name);
        model
            .contact_geometry
            .iter()
            .find(|g| g.name == stem)
            .ok_or_else(|| format!("contact `{}`: no contact geometry `{name}`", c.name))
    };
    let sphere = geom(&c.sphere)?;
    let plane = geom(&c.half_space)?;
    let radius = match sphere.shape {
        model::multibody::ContactShape::Sphere { radius } => radius,
        _ => {
            return Err(format!(
                "contact `{}`: `{}` is not a ContactSphere",
                c.name, sphere.name
            ))
        }
    };
    if !matches!(plane.shape, model::multibody::ContactShape::HalfSpace) || plane.body != BodyId(0)
    {
        return Err(format!(
            "contact `{}`: `{}` must be a ContactHalfSpace on ground",
            c.name, plane.name
        ));
    }
    Ok(StudySphere {
        name: c.name.clone(),
        body: sphere.body,
        location: sphere.location.to_array(),
        radius,
        foot: 0,
        own: Some(OwnContact {
            parameters: SmoothContactParameters::from_spec(c),
            half_space: HalfSpace::from_ground_geometry(plane.location, plane.orientation),
        }),
    })
}

/// Each goal's share of the objective: the layer's integrals are named `<goal>/<term>`.
fn goal_totals(terms: &[(String, f64)]) -> BTreeMap<String, f64> {
    let mut totals = BTreeMap::new();
    for (name, value) in terms {
        let goal = name.split_once('/').map_or(name.as_str(), |(g, _)| g);
        *totals.entry(goal.to_string()).or_insert(0.0) += value;
    }
    totals
}

/// Tracking errors of a solution against the problem's references.
#[derive(Clone, Debug, Serialize)]
pub struct TrackingErrors {
    /// RMS over the solution's time points of each tracked state against its reference.
    pub state_rms: BTreeMap<String, f64>,
    /// Mean over the coordinates of the value RMS (rad and m mixed, as a summary figure).
    pub coordinate_value_rms_mean: f64,
    /// RMS of each tracked GRF component (N): `<external force>_x`, `_y`.
    pub grf_rms_n: BTreeMap<String, f64>,
    /// RMS over all tracked GRF components (N).
    pub grf_rms_total_n: f64,
}

/// What `summary.json` holds.
#[derive(Clone, Debug, Serialize)]
pub struct Moco2dOutcome {
    pub status: String,
    pub converged: bool,
    pub transcription: String,
    pub mesh_intervals: usize,
    pub iterations: usize,
    pub objective: f64,
    pub objective_terms: BTreeMap<String, f64>,
    /// Wall time of transcription + solve (s).
    pub wall_time_s: f64,
    pub tracking: TrackingErrors,
    /// Largest violation over the symmetry constraints and the collocation defects,
    /// recomputed in physical units from the written solution (trapezoidal defects; for Radau
    /// the differentiation-matrix defects at every collocation point).
    pub max_constraint_violation: f64,
    /// IPOPT's last reported (scaled) primal infeasibility.
    pub final_primal_infeasibility: f64,
    /// |lumbarAct(t₀) − lumbarAct(t_f)|: the example's control pair (a constraint; 0 to IPOPT's
    /// tolerance).
    pub lumbar_control_periodicity_gap: f64,
    pub solution_file: String,
    /// The engine's split of the solve time (function, derivative, IPOPT).
    pub timing: ocp::SolveTiming,
    /// Largest |speed| of the solution (rad/s or m/s), against `speed_bound`.
    pub max_speed: f64,
    /// The iteration from which the exact Hessian took over from the limited-memory one
    /// (`null`: one Hessian form throughout).
    pub exact_hessian_from: Option<usize>,
}

/// Forwards progress and keeps every report (the convergence history of `report.html`).
struct Recorder<'a> {
    inner: &'a mut dyn ProgressSink,
    last: IterationInfo,
    history: Vec<IterationInfo>,
}

impl ProgressSink for Recorder<'_> {
    fn iteration(&mut self, info: &IterationInfo) {
        self.last = *info;
        self.history.push(*info);
        self.inner.iteration(info);
    }
}

/// Reads the problem file, solves it, and writes `moco_2d_walking_solution.sto` (MocoTrajectory
/// layout) and `summary.json` into `output_dir`. A solve that stops unconverged still writes
/// both (status in the summary) and returns `Ok`; check [`Moco2dOutcome::converged`].
pub fn run_moco2d(
    path: &Path,
    output_dir: &Path,
    progress: &mut dyn ProgressSink,
    stop: Option<&AtomicBool>,
) -> Result<Moco2dOutcome, Moco2dError> {
    let config = Moco2dConfig::read(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let problem = Moco2dProblem::build(config, base)?;
    solve_and_write(&problem, output_dir, progress, stop)
}

/// Solves a built problem and writes the outputs (see [`run_moco2d`]).
pub fn solve_and_write(
    problem: &Moco2dProblem,
    output_dir: &Path,
    progress: &mut dyn ProgressSink,
    stop: Option<&AtomicBool>,
) -> Result<Moco2dOutcome, Moco2dError> {
    let cfg = &problem.config;
    let transcription = cfg
        .transcription()
        .map_err(|message| Moco2dError::BadConfig {
            path: output_dir.to_path_buf(),
            message,
        })?;
    let ocp_problem = problem.ocp()?;
    let settings = OcpSettings {
        transcription,
        intervals: cfg.solver.mesh_intervals,
        threads: cfg.solver.threads,
        // The objective is O(1) at the optimum but its contact term's gradient is large where
        // the guess pushes the feet into the floor; scaling by that gradient would shrink the
        // tracking and effort terms far below IPOPT's tolerance.
        scale_objective: cfg.solver.scale_objective && !cfg.solver.ipopt_gradient_scaling,
        scale_constraints: !cfg.solver.ipopt_gradient_scaling,
        // Sparsity is detected from dual Jacobians at random points within the bounds; a
        // contact sphere well above the floor has exactly zero force derivatives (tanh(300 δ)
        // saturates), so a few samples can miss every contact entry. 30 samples make a miss
        // improbable (each sphere is below the floor in roughly a third of them).
        sparsity_samples: SPARSITY_SAMPLES,
        hessian: cfg.solver.hessian,
        limited_memory_iterations: cfg.solver.limited_memory_iterations,
        hand_over_infeasibility: cfg.solver.hand_over_infeasibility,
        hand_over: cfg.solver.hand_over,
        ..OcpSettings::default()
    };
    let mut ipopt = IpoptSolver::default();
    let s = &mut ipopt.settings;
    let (tol, ctol) = (
        cfg.solver.convergence_tolerance,
        cfg.solver.constraint_tolerance,
    );
    s.set_num("tol", tol)
        .set_num("dual_inf_tol", tol)
        .set_num("compl_inf_tol", tol)
        .set_num("acceptable_tol", tol)
        .set_num("acceptable_dual_inf_tol", tol)
        .set_num("acceptable_compl_inf_tol", tol)
        .set_num("constr_viol_tol", ctol)
        .set_num("acceptable_constr_viol_tol", ctol)
        .set_int("max_iter", cfg.solver.max_iterations)
        .set_str("mu_strategy", &cfg.solver.mu_strategy);
    if cfg.solver.ipopt_gradient_scaling {
        s.set_str("nlp_scaling_method", "gradient-based");
    }
    sprint::study::apply_ipopt_options(s, &cfg.solver.ipopt);
    let mut recorder = Recorder {
        inner: progress,
        last: IterationInfo::default(),
        history: Vec::new(),
    };
    let start = Instant::now();
    let result = ocp::solve(
        &ocp_problem,
        &problem.msk,
        &problem.guess(),
        &settings,
        &mut ipopt,
        SolveControl {
            progress: &mut recorder,
            stop,
        },
    );
    let wall = start.elapsed().as_secs_f64();
    let solution = match result {
        Ok(s) => s,
        Err(ocp::OcpError::NotSolved { partial, .. }) => *partial,
        Err(e) => return Err(e.into()),
    };
    std::fs::create_dir_all(output_dir).map_err(|source| Moco2dError::Write {
        path: output_dir.to_path_buf(),
        source,
    })?;
    let file = output_dir.join("moco_2d_walking_solution.sto");
    let trajectory = moco_trajectory("moco_2d_walking_solution", problem, &solution);
    osim::table::write_sto(&file, &trajectory).map_err(|e| match e {
        osim::table::TableError::Write { path, source } => Moco2dError::Write { path, source },
        e => Moco2dError::Table {
            path: file.clone(),
            message: e.to_string(),
        },
    })?;
    // The simulated GRF of each contact group with its centre of pressure, as OpenSim's
    // external loads, applied to the body of the group's first sphere.
    let grf_name = "moco_2d_walking_grf.mot";
    let wrenches: Vec<Vec<sprint::tracking::FootWrench>> = solution
        .states
        .data
        .iter()
        .map(|x| problem.ground_reactions(x))
        .collect();
    let loads: Vec<(String, String, String)> = problem
        .groups
        .iter()
        .enumerate()
        .filter_map(|(g, (name, _))| {
            let sphere = problem.spheres().iter().find(|s| s.foot == g)?;
            Some((
                name.clone(),
                problem.model().bodies[sphere.body.0].name.clone(),
                sprint::tracking::grf_prefix(g),
            ))
        })
        .collect();
    sprint::tracking::write_grf_external_loads(
        output_dir,
        grf_name,
        "moco_2d_walking_grf_external_loads.xml",
        &solution.states.time,
        &wrenches,
        &loads,
    )
    .map_err(|e| Moco2dError::Write {
        path: e.path,
        source: e.source,
    })?;
    let lumbar_index = problem.lumbar_control();
    let lumbar = solution
        .controls
        .data
        .iter()
        .map(|r| r[lumbar_index])
        .collect::<Vec<_>>();
    let outcome = Moco2dOutcome {
        status: format!("{:?}", solution.status),
        converged: solution.status.is_converged(),
        transcription: cfg.solver.transcription.clone(),
        mesh_intervals: cfg.solver.mesh_intervals,
        iterations: solution.iterations,
        objective: solution.objective,
        objective_terms: goal_totals(&solution.objective_terms),
        wall_time_s: wall,
        tracking: tracking_errors(problem, &solution.states.time, &solution.states.data),
        max_constraint_violation: max_violation(problem, &solution, transcription),
        final_primal_infeasibility: recorder.last.primal_infeasibility,
        lumbar_control_periodicity_gap: match (lumbar.first(), lumbar.last()) {
            (Some(a), Some(b)) => (a - b).abs(),
            _ => f64::NAN,
        },
        solution_file: file.display().to_string(),
        timing: solution.timing,
        max_speed: solution
            .states
            .data
            .iter()
            .flat_map(|r| problem.msk.layout.v.of(r).iter())
            .fold(0.0f64, |m, v| m.max(v.abs())),
        exact_hessian_from: solution.exact_hessian_from,
    };
    let summary = output_dir.join("summary.json");
    let json = serde_json::to_string_pretty(&outcome).map_err(|e| Moco2dError::Write {
        path: summary.clone(),
        source: std::io::Error::other(e),
    })?;
    atomic_file::write(&summary, json.as_bytes()).map_err(|source| Moco2dError::Write {
        path: summary,
        source,
    })?;
    write_report(problem, &solution, &outcome, &recorder.history, output_dir)?;
    Ok(outcome)
}

/// `convergence.csv` and `report.html`: the tracking errors, solver figures, convergence
/// history and the solution against the reference (coordinates, GRF in body weights).
fn write_report(
    problem: &Moco2dProblem,
    solution: &ocp::Solution,
    outcome: &Moco2dOutcome,
    history: &[IterationInfo],
    dir: &Path,
) -> Result<(), Moco2dError> {
    use sprint::html_report::{
        describe_file, Line, LineKind, Panel, PlotGroup, ReportData, Section,
    };
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        atomic_file::write(&path, text.as_bytes())
            .map_err(|source| Moco2dError::Write { path, source })
    };
    write(
        "convergence.csv",
        &sprint::tracking::convergence_csv(history),
    )?;
    let names = problem.names();
    let nq = problem.nq();
    let layout = &problem.msk.layout;
    let st = &solution.states;
    let line = |label: &str, kind, values| Line {
        label: label.into(),
        kind,
        values,
    };
    let coordinates = (0..nq)
        .map(|c| {
            let rotational = sprint::tracking::experiment::is_rotational(problem.model(), c);
            let (unit, scale, min_span) = if rotational {
                ("deg", 180.0 / std::f64::consts::PI, 2.0)
            } else {
                ("m", 1.0, 0.02)
            };
            let path = &names.states[c];
            let title = path.rsplit('/').nth(1).unwrap_or(path).to_string();
            Panel {
                title,
                unit: unit.into(),
                min_span,
                time: st.time.clone(),
                lines: vec![
                    line(
                        "reference",
                        LineKind::Experimental,
                        st.time
                            .iter()
                            .map(|&t| problem.coordinate_refs[c].value(t) * scale)
                            .collect(),
                    ),
                    line(
                        "simulated",
                        LineKind::Simulated,
                        st.data.iter().map(|r| r[c] * scale).collect(),
                    ),
                ],
            }
        })
        .collect();
    let forces: Vec<Vec<[f64; 3]>> = st
        .data
        .iter()
        .map(|r| problem.group_forces(layout.q.of(r), layout.v.of(r)))
        .collect();
    let bw = problem.weight_n;
    let mut grf = Vec::new();
    for (g, (name, refs)) in problem.groups.iter().enumerate() {
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            let reference: Vec<f64> = st.time.iter().map(|&t| refs[i].value(t) / bw).collect();
            let simulated: Vec<f64> = forces.iter().map(|f| f[g][i] / bw).collect();
            if reference.iter().chain(&simulated).all(|v| v.abs() < 1e-12) {
                continue;
            }
            grf.push(Panel {
                title: format!("{name} {axis}"),
                unit: "BW".into(),
                min_span: 0.1,
                time: st.time.clone(),
                lines: vec![
                    line("reference", LineKind::Experimental, reference),
                    line("simulated", LineKind::Simulated, simulated),
                ],
            });
        }
    }
    let mut files: Vec<_> = [
        "moco_2d_walking_solution.sto",
        "moco_2d_walking_grf.mot",
        "moco_2d_walking_grf_external_loads.xml",
        "summary.json",
        "convergence.csv",
        "report.html",
    ]
    .iter()
    .map(|f| describe_file(f, "moco_2d_walking"))
    .collect();
    files[0].what =
        "the solution as an OpenSim Moco trajectory (states, muscle excitations, lumbar control)"
            .into();
    files[1].what =
        "simulated ground reaction force, centre of pressure and free moment per contact group (OpenSim's external-loads columns)"
            .into();
    let e = &outcome.tracking;
    let mut tracking_rows = vec![
        (
            "coordinate value RMS, mean (rad and m)".to_string(),
            format!("{:.5}", e.coordinate_value_rms_mean),
        ),
        (
            "GRF RMS, all tracked components (N)".to_string(),
            format!("{:.3}", e.grf_rms_total_n),
        ),
    ];
    for (k, v) in &e.grf_rms_n {
        tracking_rows.push((format!("GRF RMS {k} (N)"), format!("{v:.3}")));
    }
    let data = ReportData {
        title: "sprintsim tracking: OpenSim Moco's 2D walking example".into(),
        subtitle: format!(
            "{}, {} mesh intervals; the reference is the example's tracked data",
            outcome.transcription, outcome.mesh_intervals
        ),
        rmse: None,
        reference: sprint::report::RmseTable::ABSTRACT_2018,
        residuals: None,
        solver: sprint::tracking::SolverSummary::of(
            solution,
            st.column_labels.len() * st.time.len()
                + solution.controls.column_labels.len() * solution.controls.time.len()
                + solution.parameters.len(),
            st.time.len(),
            &outcome.transcription,
        ),
        convergence: history.to_vec(),
        groups: vec![
            PlotGroup {
                id: "coordinates".into(),
                title: "Coordinates".into(),
                panels: coordinates,
            },
            PlotGroup {
                id: "grf".into(),
                title: "Ground reaction forces".into(),
                panels: grf,
            },
        ],
        stances: Vec::new(),
        animation: Some(
            sprint::html_report::Animation::from_motion(
                problem.model(),
                &st.time,
                &st.data
                    .iter()
                    .map(|r| layout.q.of(r).to_vec())
                    .collect::<Vec<_>>(),
                0.0,
            )
            .with_forces(
                sprint::tracking::force_tracks(
                    &problem
                        .groups
                        .iter()
                        .map(|(name, _)| name.clone())
                        .collect::<Vec<_>>(),
                    &st.data
                        .iter()
                        .map(|x| problem.ground_reactions(x))
                        .collect::<Vec<_>>(),
                    ARROW_THRESHOLD_N,
                ),
                problem.model().total_mass() * problem.model().gravity.norm(),
            ),
        ),
        sections: vec![
            Section {
                title: "Tracking errors (RMS against the reference)".into(),
                rows: tracking_rows,
            },
            Section {
                title: "Objective terms (unweighted)".into(),
                rows: outcome
                    .objective_terms
                    .iter()
                    .map(|(k, v)| (k.clone(), format!("{v:.6e}")))
                    .collect(),
            },
            Section {
                title: "Constraints".into(),
                rows: vec![
                    (
                        "largest violation (physical units)".into(),
                        format!("{:.3e}", outcome.max_constraint_violation),
                    ),
                    (
                        "lumbarAct periodicity gap".into(),
                        format!("{:.3e}", outcome.lumbar_control_periodicity_gap),
                    ),
                    (
                        "largest |speed| (rad/s or m/s)".into(),
                        format!("{:.3}", outcome.max_speed),
                    ),
                ],
            },
        ],
        files,
    };
    write("report.html", &sprint::html_report::render(&data))
}

/// Vertical force (N) above which a contact group's reaction is drawn in the animation (the
/// 2022 study's stance threshold).
const ARROW_THRESHOLD_N: f64 = 20.0;

/// The solution as a MocoTrajectory table named `name` (header keys as `MocoTrajectory::write`,
/// written by [`osim::table::write_sto`] with its `version=1` header, which
/// `MocoTrajectory(filepath)` reads), states then controls; controls sampled at the state times
/// (held within an interval for Radau). A column the solution lacks is NaN.
pub fn moco_trajectory(
    name: &str,
    problem: &Moco2dProblem,
    solution: &ocp::Solution,
) -> osim::table::Table {
    let names = problem.names();
    let st = &solution.states;
    let ct = &solution.controls;
    // The solution's columns carry the layer's names, in the order of the Moco names.
    let columns = |table: &osim::table::Table, names: &[String]| -> Vec<Option<usize>> {
        names.iter().map(|n| table.column_index(n)).collect()
    };
    let state_cols = columns(st, &problem.msk.state_names);
    let control_cols = columns(ct, &problem.msk.control_names);
    let data = st
        .time
        .iter()
        .zip(&st.data)
        .map(|(&t, x)| {
            let cr = control_row(ct, t);
            let states = state_cols.iter().map(|c| c.map_or(f64::NAN, |k| x[k]));
            let controls = control_cols.iter().map(|c| match (c, cr) {
                (Some(k), Some(row)) => ct.data[row][*k],
                _ => f64::NAN,
            });
            states.chain(controls).collect()
        })
        .collect();
    let metadata = moco_header(names.controls.len(), 0, 0, names.states.len());
    osim::table::Table {
        name: name.to_string(),
        column_labels: names.states.into_iter().chain(names.controls).collect(),
        time: st.time.clone(),
        data,
        in_degrees: Some(false),
        metadata,
    }
}

/// RMS of each tracked state against its reference and of each tracked GRF component, over the
/// given rows (states in [`Moco2dProblem::names`] order).
pub fn tracking_errors(problem: &Moco2dProblem, time: &[f64], rows: &[Vec<f64>]) -> TrackingErrors {
    let names = problem.names();
    let nq = problem.nq();
    let layout = &problem.msk.layout;
    let n = time.len().max(1) as f64;
    let mut state_rms = BTreeMap::new();
    let mut value_sum = 0.0;
    for c in 0..nq {
        let s = &problem.coordinate_refs[c];
        let (mut ev, mut es) = (0.0, 0.0);
        for (r, &t) in time.iter().enumerate() {
            ev += (rows[r][layout.q.at(c)] - s.value(t)).powi(2);
            es += (rows[r][layout.v.at(c)] - s.derivative(1, t)).powi(2);
        }
        let v = (ev / n).sqrt();
        value_sum += v;
        state_rms.insert(names.states[layout.q.at(c)].clone(), v);
        state_rms.insert(names.states[layout.v.at(c)].clone(), (es / n).sqrt());
    }
    let mut grf_rms_n = BTreeMap::new();
    let mut sums = vec![[0.0f64; 3]; problem.groups.len()];
    for (r, &t) in time.iter().enumerate() {
        let f = problem.group_forces(layout.q.of(&rows[r]), layout.v.of(&rows[r]));
        for (g, (_, refs)) in problem.groups.iter().enumerate() {
            for i in 0..3 {
                sums[g][i] += (f[g][i] - refs[i].value(t)).powi(2);
            }
        }
    }
    let mut total = 0.0;
    let mut count = 0.0;
    for (g, (name, _)) in problem.groups.iter().enumerate() {
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            if let Some(nrm) = problem.projection {
                let a = [nrm.x, nrm.y, nrm.z];
                if a[i].abs() > 0.999_999 {
                    continue;
                }
            }
            grf_rms_n.insert(format!("{name}_{axis}"), (sums[g][i] / n).sqrt());
            total += sums[g][i];
            count += n;
        }
    }
    TrackingErrors {
        state_rms,
        coordinate_value_rms_mean: value_sum / nq as f64,
        grf_rms_n,
        grf_rms_total_n: if count > 0.0 {
            (total / count).sqrt()
        } else {
            0.0
        },
    }
}

/// Largest violation in physical units: symmetry rows (states and the lumbarAct control pair),
/// and the collocation defects rebuilt from the solution tables (dynamics re-evaluated in f64).
fn max_violation(problem: &Moco2dProblem, solution: &ocp::Solution, tr: Transcription) -> f64 {
    let st = &solution.states;
    let ct = &solution.controls;
    let nx = problem.names().states.len();
    let (Some(first), Some(last)) = (st.data.first(), st.data.last()) else {
        return f64::NAN;
    };
    let mut worst: f64 = 0.0;
    if let Ok(pairs) = problem.symmetry_pairs() {
        for (a, b) in pairs {
            worst = worst.max((first[a] - last[b]).abs());
        }
    }
    let lumbar = problem.lumbar_control();
    if let (Some(u0), Some(uf)) = (ct.data.first(), ct.data.last()) {
        worst = worst.max((u0[lumbar] - uf[lumbar]).abs());
    }
    let f = |r: usize, t: f64| -> Vec<f64> {
        let mut out = vec![0.0; nx];
        let row = control_row(ct, t)
            .map(|k| ct.data[k].clone())
            .unwrap_or_default();
        if row.is_empty() {
            return vec![f64::NAN; nx];
        }
        problem.msk.dynamics(
            &Point {
                t,
                tau: (t - st.time[0]) / (st.time[st.time.len() - 1] - st.time[0]),
                x: &st.data[r],
                xdot: &[],
                u: &row,
                p: &[],
            },
            &mut out,
        );
        out
    };
    match tr {
        Transcription::Trapezoidal => {
            let mut prev = f(0, st.time[0]);
            for r in 1..st.time.len() {
                let next = f(r, st.time[r]);
                let h = st.time[r] - st.time[r - 1];
                for i in 0..nx {
                    let d = st.data[r][i] - st.data[r - 1][i] - 0.5 * h * (prev[i] + next[i]);
                    worst = worst.max(d.abs());
                }
                prev = next;
            }
        }
        Transcription::Radau { degree } => {
            let col = ocp::collocation::Collocation::flipped_radau(degree);
            let rows = st.time.len();
            let mut start = 0;
            while start + degree < rows {
                let h = st.time[start + degree] - st.time[start];
                for j in 1..=degree {
                    // Controls are constant per interval: take the row at the interval start.
                    let mut out = vec![0.0; nx];
                    let row = control_row(ct, st.time[start])
                        .map(|k| ct.data[k].clone())
                        .unwrap_or_default();
                    if row.is_empty() {
                        return f64::NAN;
                    }
                    problem.msk.dynamics(
                        &Point {
                            t: st.time[start + j],
                            tau: (st.time[start + j] - st.time[0])
                                / (st.time[rows - 1] - st.time[0]),
                            x: &st.data[start + j],
                            xdot: &[],
                            u: &row,
                            p: &[],
                        },
                        &mut out,
                    );
                    for (i, f) in out.iter().enumerate() {
                        let mut d = -h * f;
                        for m in 0..=degree {
                            d += col.diff[j - 1][m] * st.data[start + m][i];
                        }
                        worst = worst.max(d.abs());
                    }
                }
                start += degree;
            }
        }
    }
    worst
}
