//! OpenSim Moco's 2D walking tracking example (`gaitTracking()` of `example2DWalking.cpp`,
//! opensim-core `OpenSim/Examples/Moco/example2DWalking/`), solved by sprintsim.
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

use model::contact::{
    smooth_sphere_half_space_force, HalfSpace, SmoothContactParameters, SphereKinematics,
};
use model::multibody::{
    forward_dynamics, forward_kinematics, station_position, station_velocity, BodyId, CoordId,
    Data, ExternalWrench, ForceElement, Function, Model, PathPoint,
};
use model::muscle::{CurveConstants, DeGrooteMuscle, DeGrooteSettings, MuscleParameters};
use ocp::{
    Bounds, Endpoints, FinalTime, Guess, IpoptSolver, IterationInfo, OcpFunctions, OcpProblem,
    OcpSettings, Point, ProgressSink, SolveControl, Transcription,
};
use serde::{Deserialize, Serialize};
use signal::gcv::{GcvCriterion, GcvSpline};
use spatial::{Mat3, Scalar, Vec3};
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

/// A muscle of the problem: De Groote curves, path, activation dynamics constants.
#[derive(Clone, Debug)]
pub struct RigidTendonMuscle {
    pub muscle: DeGrooteMuscle,
    pub points: Vec<PathPoint>,
    pub activation_time_constant: f64,
    pub deactivation_time_constant: f64,
    /// `activation_dynamics_smoothing` b of the tanh switch.
    pub activation_smoothing: f64,
    pub min_control: f64,
    pub max_control: f64,
}

/// A contact sphere on a body against a half-space fixed in ground.
#[derive(Clone, Debug)]
pub struct ContactSphere {
    pub name: String,
    pub body: BodyId,
    pub centre_in_body: Vec3<f64>,
    pub radius: f64,
    pub params: SmoothContactParameters<f64>,
    pub half_space: HalfSpace<f64>,
}

/// Everything the problem's functions evaluate (the Model plus the resolved force elements and
/// the reference splines).
pub struct Moco2dProblem {
    pub config: Moco2dConfig,
    pub model: Model,
    pub muscles: Vec<RigidTendonMuscle>,
    pub lumbar: (CoordId, f64, f64, f64, String),
    pub contacts: Vec<ContactSphere>,
    /// Per contact group: its contact indices and GCV splines of the reference force x, y, z.
    pub groups: Vec<(String, Vec<usize>, [GcvSpline; 3])>,
    /// Per coordinate (model order): the reference spline of its value.
    pub coordinate_refs: Vec<GcvSpline>,
    /// The filtered, trimmed reference table (times and columns in coordinate order).
    pub reference_time: Vec<f64>,
    pub reference_values: Vec<Vec<f64>>,
    /// m g of the contact goal's denominator.
    pub weight_n: f64,
    projection: Option<Vec3<f64>>,
    /// The references at the transcription's point times (times sorted, rows as
    /// [`Self::reference_row`]).
    reference_cache: (Vec<f64>, Vec<Vec<f64>>),
    id: ocp::WorkspaceId,
}

/// Random points for the engine's sparsity detection (see [`solve_and_write`]).
const SPARSITY_SAMPLES: usize = 30;

/// Room for the reference row: 2 nq tracked states plus 3 per contact group.
const MAX_REFERENCE_ROW: usize = 64;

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

        let mut muscles = Vec::new();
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
                    let params = MuscleParameters {
                        name: m.name.clone(),
                        max_isometric_force: m.max_isometric_force,
                        optimal_fiber_length: m.optimal_fiber_length,
                        tendon_slack_length: m.tendon_slack_length,
                        pennation_angle_at_optimal: m.pennation_angle_at_optimal,
                    };
                    let muscle = DeGrooteMuscle::new(&params, &settings).map_err(|e| {
                        Moco2dError::Muscle {
                            path: model_path.clone(),
                            muscle: m.name.clone(),
                            message: e.to_string(),
                        }
                    })?;
                    muscles.push(RigidTendonMuscle {
                        muscle,
                        points: m.path_points.clone(),
                        activation_time_constant: props.activation_time_constant,
                        deactivation_time_constant: props.deactivation_time_constant,
                        activation_smoothing: props.activation_smoothing,
                        min_control: props.min_control,
                        max_control: props.max_control,
                    });
                }
                ForceElement::CoordinateActuator(a) => {
                    if lumbar.is_some() {
                        return Err(merr(format!(
                            "a second CoordinateActuator `{}`; the example has one",
                            a.name
                        )));
                    }
                    lumbar = Some((
                        a.coordinate,
                        a.optimal_force,
                        a.min_control,
                        a.max_control,
                        a.name.clone(),
                    ));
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
            let mut idx = Vec::new();
            for name in &g.forces {
                let k = contacts
                    .iter()
                    .position(|c: &ContactSphere| &c.name == name)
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
                idx.push(k);
            }
            let [x, y, z]: [GcvSpline; 3] = sp
                .try_into()
                .map_err(|_| elerr("three force columns expected".into()))?;
            groups.push((g.external_force.clone(), idx, [x, y, z]));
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
                Some(v.scale(1.0 / len))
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
        let mut problem = Self {
            config,
            model,
            muscles,
            lumbar,
            contacts,
            groups,
            coordinate_refs,
            reference_time,
            reference_values,
            weight_n,
            projection,
            reference_cache: (Vec::new(), Vec::new()),
            id: ocp::WorkspaceId::new(),
        };
        problem.cache_references().map_err(bad)?;
        Ok(problem)
    }

    pub fn nq(&self) -> usize {
        self.model.coordinates.len()
    }

    /// Index of `lumbarAct` among the controls (the muscles' excitations come first).
    pub fn lumbar_control(&self) -> usize {
        self.muscles.len()
    }

    /// The reference at `t`: coordinate values, speeds, then each group's force x, y, z. From
    /// the cache of the transcription's point times when `t` is one of them (the splines are
    /// evaluated once, not in every dual pass), else from the splines into `scratch`.
    fn reference_row<'s>(&'s self, t: f64, scratch: &'s mut [f64; MAX_REFERENCE_ROW]) -> &'s [f64] {
        let k = self.reference_cache.0.partition_point(|&x| x < t - 1e-12);
        if k < self.reference_cache.0.len() && (self.reference_cache.0[k] - t).abs() <= 1e-12 {
            return &self.reference_cache.1[k];
        }
        let n = self.fill_reference(t, scratch);
        &scratch[..n]
    }

    fn fill_reference(&self, t: f64, row: &mut [f64]) -> usize {
        let nq = self.nq();
        for c in 0..nq {
            row[c] = self.coordinate_refs[c].value(t);
            row[nq + c] = self.coordinate_refs[c].derivative(1, t);
        }
        for (g, (_, _, refs)) in self.groups.iter().enumerate() {
            for i in 0..3 {
                row[2 * nq + 3 * g + i] = refs[i].value(t);
            }
        }
        2 * nq + 3 * self.groups.len()
    }

    /// Fills the reference cache for the configured scheme's point times (uniform mesh).
    fn cache_references(&mut self) -> Result<(), String> {
        let cfg = &self.config;
        let n = cfg.solver.mesh_intervals;
        let nodes = match cfg.transcription()? {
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
        if 2 * self.nq() + 3 * self.groups.len() > MAX_REFERENCE_ROW {
            return Err(format!("more than {MAX_REFERENCE_ROW} tracked references"));
        }
        let mut rows = Vec::with_capacity(times.len());
        for &t in &times {
            let mut row = vec![0.0; MAX_REFERENCE_ROW];
            let k = self.fill_reference(t, &mut row);
            row.truncate(k);
            rows.push(row);
        }
        self.reference_cache = (times, rows);
        Ok(())
    }

    /// State names (q, u, activations) and control names (excitations, lumbarAct) in Moco's
    /// spelling: `/jointset/<joint>/<coord>/value`, `/speed`, `/<muscle>/activation`,
    /// `/<muscle>`, `/<actuator>` (this model keeps its forces in `<components>`, so their paths
    /// are at the root, as Moco's solution columns show).
    pub fn names(&self) -> Names {
        let nq = self.nq();
        let mut states: Vec<String> = (0..nq)
            .map(|c| format!("{}/value", coordinate_path(&self.model, c)))
            .collect();
        states.extend((0..nq).map(|c| format!("{}/speed", coordinate_path(&self.model, c))));
        states.extend(
            self.muscles
                .iter()
                .map(|m| format!("/{}/activation", m.muscle.name)),
        );
        let mut controls: Vec<String> = self
            .muscles
            .iter()
            .map(|m| format!("/{}", m.muscle.name))
            .collect();
        controls.push(format!("/{}", self.lumbar.4));
        Names { states, controls }
    }

    /// The optimal control problem (bounds, symmetry constraints, the three goals).
    pub fn ocp(&self) -> Result<OcpProblem, Moco2dError> {
        let cfg = &self.config;
        let mut p = OcpProblem::new(cfg.initial_time, FinalTime::Fixed(cfg.final_time));
        let names = self.names();
        let nq = self.nq();
        for c in 0..nq {
            let coord = &self.model.coordinates[c];
            let b = match cfg.coordinate_bounds.get(&coord.name) {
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
            p.add_state(&names.states[c], b, Bounds::FREE, Bounds::FREE);
        }
        for c in 0..nq {
            let s = cfg.speed_bound;
            let b = if cfg.solver.speed_bounds_unenforced {
                Bounds::FREE
            } else {
                Bounds::new(-s, s)
            };
            p.add_state(&names.states[nq + c], b, Bounds::FREE, Bounds::FREE);
        }
        for (m, mus) in self.muscles.iter().enumerate() {
            let b = Bounds::new(mus.min_control, mus.max_control);
            p.add_state(&names.states[2 * nq + m], b, Bounds::FREE, Bounds::FREE);
        }
        for (m, mus) in self.muscles.iter().enumerate() {
            p.add_control(
                &names.controls[m],
                Bounds::new(mus.min_control, mus.max_control),
            );
        }
        p.add_control(
            &names.controls[self.lumbar_control()],
            Bounds::new(self.lumbar.2, self.lumbar.3),
        );
        for (a, b) in self
            .symmetry_pairs()
            .map_err(|message| Moco2dError::Model {
                path: cfg.model.clone(),
                message,
            })?
        {
            p.add_boundary_constraint(
                &format!("symmetry {} -> {}", names.states[a], names.states[b]),
                Bounds::fixed(0.0),
            );
        }
        let lumbar_control = &names.controls[self.lumbar_control()];
        p.add_boundary_constraint(
            &format!("symmetry {lumbar_control} -> {lumbar_control}"),
            Bounds::fixed(0.0),
        );
        if cfg.solver.unscaled_variables {
            for s in &mut p.states {
                s.scale = Some(1.0);
            }
            for c in &mut p.controls {
                c.scale = Some(1.0);
            }
        }
        p.add_integral("state_tracking");
        p.add_integral("control_effort");
        p.add_integral("contact");
        p.validate()?;
        Ok(p)
    }

    /// MocoPeriodicityGoal pairs (initial state index, final state index), as the example builds
    /// them: sided coordinates and activations swap `_r`/`_l`, others periodic except the
    /// `_tx` value.
    pub fn symmetry_pairs(&self) -> Result<Vec<(usize, usize)>, String> {
        let nq = self.nq();
        let coord = |name: &str| {
            self.model
                .coordinate_id(name)
                .map(|c| c.0)
                .ok_or_else(|| format!("no coordinate `{name}` to pair with"))
        };
        let mut pairs = Vec::new();
        for (c, co) in self.model.coordinates.iter().enumerate() {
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
        let mname = |m: usize| self.muscles[m].muscle.name.as_str();
        for m in 0..self.muscles.len() {
            let n = mname(m);
            let partner = if let Some(stem) = n.strip_suffix("_r") {
                format!("{stem}_l")
            } else if let Some(stem) = n.strip_suffix("_l") {
                format!("{stem}_r")
            } else {
                continue;
            };
            let o = (0..self.muscles.len())
                .find(|&k| mname(k) == partner)
                .ok_or_else(|| format!("muscle `{n}` has no partner `{partner}`"))?;
            pairs.push((2 * nq + m, 2 * nq + o));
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
        let names = self.names();
        let nq = self.nq();
        let mut columns = BTreeMap::new();
        for c in 0..nq {
            let s = &self.coordinate_refs[c];
            columns.insert(
                names.states[c].clone(),
                time.iter().map(|&t| s.value(t)).collect(),
            );
            columns.insert(
                names.states[nq + c].clone(),
                time.iter().map(|&t| s.derivative(1, t)).collect(),
            );
        }
        Guess {
            time,
            columns,
            parameters: BTreeMap::new(),
            final_time: None,
        }
    }

    fn with_workspace<T: Scalar, R>(&self, f: impl FnOnce(&mut Workspace<T>) -> R) -> R {
        ocp::with_thread_workspace(
            self.id,
            || Workspace::<T> {
                data: Data::new(&self.model),
                ext: Vec::with_capacity(64),
                tau: vec![T::zero(); self.model.nv()],
                points: Vec::with_capacity(8),
                contact: vec![Vec3::zero(); self.contacts.len()],
            },
            f,
        )
    }

    /// Sphere forces on the spheres (ground frame), after forward kinematics.
    fn contact_forces<T: Scalar>(
        &self,
        data: &Data<T>,
        out: &mut [Vec3<T>],
        ext: Option<&mut Vec<ExternalWrench<T>>>,
    ) {
        let mut ext = ext;
        for (k, c) in self.contacts.iter().enumerate() {
            let loc = Vec3::from_f64(c.centre_in_body);
            let kin = SphereKinematics {
                centre_in_world: station_position(data, c.body, &loc),
                centre_velocity_in_world: station_velocity(data, c.body, &loc),
                angular_velocity_in_world: data.angular_velocity[c.body.0],
                radius: T::from_f64(c.radius),
            };
            let hs = HalfSpace {
                point_in_world: Vec3::from_f64(c.half_space.point_in_world),
                normal_in_world: Vec3::from_f64(c.half_space.normal_in_world),
            };
            let f = smooth_sphere_half_space_force(&c.params.cast::<T>(), &kin, &hs);
            out[k] = f.force_in_world;
            if let Some(e) = ext.as_deref_mut() {
                e.push(ExternalWrench {
                    body: c.body,
                    force_in_world: f.force_in_world,
                    point_in_world: f.point_in_world,
                    torque_in_world: Vec3::zero(),
                });
            }
        }
    }

    /// Each contact group's ground reaction (force, centre of pressure on the floor, free moment)
    /// at the state `x` (coordinates then speeds), for the report's animation.
    pub fn ground_reactions(&self, x: &[f64]) -> Vec<sprint::tracking::FootWrench> {
        let nq = self.model.nq();
        let mut data = Data::<f64>::new(&self.model);
        forward_kinematics(&self.model, &mut data, &x[..nq], &x[nq..2 * nq]);
        let mut forces = vec![Vec3::zero(); self.contacts.len()];
        let mut ext = Vec::new();
        self.contact_forces(&data, &mut forces, Some(&mut ext));
        let spheres: Vec<([f64; 3], [f64; 3])> = ext
            .iter()
            .map(|w| (w.force_in_world.to_array(), w.point_in_world.to_array()))
            .collect();
        let group_of: Vec<usize> = (0..self.contacts.len())
            .map(|k| {
                self.groups
                    .iter()
                    .position(|(_, idx, _)| idx.contains(&k))
                    .unwrap_or(usize::MAX)
            })
            .collect();
        let floor = self
            .contacts
            .first()
            .map_or(0.0, |c| c.half_space.point_in_world[1]);
        sprint::tracking::foot_wrench(&spheres, &group_of, &vec![floor; self.groups.len()])
    }

    /// Muscle-tendon length and lengthening speed of muscle `m` (after forward kinematics);
    /// fills `points` with (body, position, velocity, unit ∂position/∂q of moving components).
    fn muscle_geometry<T: Scalar>(
        &self,
        m: usize,
        data: &Data<T>,
        q: &[T],
        u: &[T],
        points: &mut Vec<PathSample<T>>,
    ) -> (T, T) {
        points.clear();
        for p in &self.muscles[m].points {
            let (body, loc, dloc) = match p {
                PathPoint::Fixed { body, location, .. } => {
                    (*body, Vec3::from_f64(*location), Vec3::zero())
                }
                PathPoint::Conditional {
                    body,
                    location,
                    coordinate,
                    range,
                    ..
                } => {
                    let v = q[coordinate.0].re();
                    if !(v >= range[0] && v <= range[1]) {
                        continue;
                    }
                    (*body, Vec3::from_f64(*location), Vec3::zero())
                }
                PathPoint::Moving {
                    body,
                    location,
                    x,
                    y,
                    z,
                    ..
                } => {
                    let comp = |f: &Option<(CoordId, Function)>, default: f64| match f {
                        Some((c, func)) => {
                            let (v, d, _) = func.eval(q[c.0]);
                            (v, d * u[c.0])
                        }
                        None => (T::from_f64(default), T::zero()),
                    };
                    let (px, dx) = comp(x, location.x);
                    let (py, dy) = comp(y, location.y);
                    let (pz, dz) = comp(z, location.z);
                    (*body, Vec3::new(px, py, pz), Vec3::new(dx, dy, dz))
                }
            };
            let pos = station_position(data, body, &loc);
            let vel = station_velocity(data, body, &loc)
                + data.world_from_body[body.0].apply_vector(&dloc);
            points.push(PathSample { body, pos, vel });
        }
        let mut length = T::zero();
        let mut speed = T::zero();
        for w in points.windows(2) {
            let d = w[1].pos - w[0].pos;
            let l = d.norm();
            length += l;
            speed += d.dot(&(w[1].vel - w[0].vel)) / l;
        }
        (length, speed)
    }

    /// Tendon force (N) of a rigid-tendon DeGrooteFregly2016Muscle at activation `a`,
    /// muscle-tendon length `lmt` and speed `vmt` (`calcMuscleLengthInfo` etc. with
    /// `ignore_tendon_compliance`): l_T = l_T^s, constant-thickness pennation, v_M = v_MT cos α,
    /// F_T = F_M^o (a f_L f_V + f_PE + d ṽ_M) cos α.
    pub fn rigid_tendon_force<T: Scalar>(&self, m: usize, a: T, lmt: T, vmt: T) -> T {
        let mus = &self.muscles[m].muscle;
        let along = lmt - mus.tendon_slack_length;
        let fiber_length = (along * along + mus.fiber_width * mus.fiber_width).sqrt();
        let cos_alpha = along / fiber_length;
        let norm_length = fiber_length / mus.optimal_fiber_length;
        let norm_velocity = vmt * cos_alpha / mus.max_fiber_velocity;
        let c = &mus.curves;
        let fiber = a * c.active_force_length(norm_length) * c.force_velocity(norm_velocity)
            + c.passive_force_length(norm_length)
            + norm_velocity * mus.fiber_damping;
        fiber * cos_alpha * mus.max_isometric_force
    }

    /// DeGrooteFregly2016Muscle's activation derivative (`calcActivationDerivative`):
    /// z = 0.5 + 1.5 a, f = ½ tanh(b (e − a)), ȧ = [(f + ½)/(τa z) + (½ − f) z/τd] (e − a).
    pub fn activation_derivative<T: Scalar>(&self, m: usize, e: T, a: T) -> T {
        let mus = &self.muscles[m];
        let z = a * 1.5 + 0.5;
        let f = ((e - a) * mus.activation_smoothing).tanh() * 0.5;
        let act = (f + 0.5) / (z * mus.activation_time_constant);
        let deact = (-f + 0.5) * z / mus.deactivation_time_constant;
        (act + deact) * (e - a)
    }

    /// Generalized forces of all muscles and the lumbar actuator, at (q, u, a, controls);
    /// muscle path forces go to `ext` as point forces at the path points (OpenSim's
    /// `GeometryPath::addInEquivalentForces`), the moving-point terms into `tau`.
    fn actuator_loads<T: Scalar>(
        &self,
        ws: &mut Workspace<T>,
        q: &[T],
        u: &[T],
        act: &[T],
        controls: &[T],
    ) {
        let nq = self.nq();
        for t in ws.tau.iter_mut() {
            *t = T::zero();
        }
        ws.tau[self.lumbar.0 .0] = controls[self.lumbar_control()] * self.lumbar.1;
        let mut points = std::mem::take(&mut ws.points);
        for (m, &a) in act.iter().enumerate().take(self.muscles.len()) {
            let (lmt, vmt) = self.muscle_geometry(m, &ws.data, q, u, &mut points);
            let force = self.rigid_tendon_force(m, a, lmt, vmt);
            for w in points.windows(2) {
                let dir = (w[1].pos - w[0].pos).normalize();
                ws.ext.push(ExternalWrench {
                    body: w[0].body,
                    force_in_world: dir.scale(force),
                    point_in_world: w[0].pos,
                    torque_in_world: Vec3::zero(),
                });
                ws.ext.push(ExternalWrench {
                    body: w[1].body,
                    force_in_world: dir.scale(-force),
                    point_in_world: w[1].pos,
                    torque_in_world: Vec3::zero(),
                });
            }
            self.moving_point_forces(m, &ws.data, q, &points, force, &mut ws.tau[..nq]);
        }
        ws.points = points;
    }

    /// τ_c −= F (∂l/∂p_k)·R_b ∂loc_k/∂q_c for each moving path point k: the part of −F ∂l/∂q
    /// that the point forces miss because the point slides on its body.
    fn moving_point_forces<T: Scalar>(
        &self,
        m: usize,
        data: &Data<T>,
        q: &[T],
        points: &[PathSample<T>],
        force: T,
        tau: &mut [T],
    ) {
        let mut k = 0;
        for p in &self.muscles[m].points {
            match p {
                PathPoint::Conditional {
                    coordinate, range, ..
                } => {
                    let v = q[coordinate.0].re();
                    if v >= range[0] && v <= range[1] {
                        k += 1;
                    }
                }
                PathPoint::Fixed { .. } => k += 1,
                PathPoint::Moving { body, x, y, z, .. } => {
                    let mut dl_dp = Vec3::zero();
                    if k > 0 {
                        dl_dp += (points[k].pos - points[k - 1].pos).normalize();
                    }
                    if k + 1 < points.len() {
                        dl_dp -= (points[k + 1].pos - points[k].pos).normalize();
                    }
                    let rot = &data.world_from_body[body.0].rotation;
                    for (axis, f) in [x, y, z].into_iter().enumerate() {
                        if let Some((c, func)) = f {
                            let (_, d, _) = func.eval(q[c.0]);
                            let col = Vec3::new(rot.m[0][axis], rot.m[1][axis], rot.m[2][axis]);
                            tau[c.0] -= force * dl_dp.dot(&col) * d;
                        }
                    }
                    k += 1;
                }
            }
        }
    }

    /// Generalized forces (N·m or N, model coordinate order) of the muscles alone at a state,
    /// for checks against OpenSim (Σ_m F_m r_m).
    pub fn muscle_generalized_forces(&self, q: &[f64], u: &[f64], activation: &[f64]) -> Vec<f64> {
        self.with_workspace::<f64, _>(|ws| {
            forward_kinematics(&self.model, &mut ws.data, q, u);
            ws.ext.clear();
            let mut controls = vec![0.0; self.muscles.len() + 1];
            controls[self.lumbar_control()] = 0.0;
            self.actuator_loads(ws, q, u, activation, &controls);
            // τ = Σ over point forces of S_cᵀ W, evaluated by a static RNEA difference.
            let zero = vec![0.0; self.nq()];
            let mut d2 = Data::new(&self.model);
            let with =
                model::multibody::rnea(&self.model, &mut d2, q, &zero, &zero, &ws.ext).to_vec();
            let without =
                model::multibody::rnea(&self.model, &mut d2, q, &zero, &zero, &[]).to_vec();
            (0..self.nq())
                .map(|c| without[c] - with[c] + ws.tau[c])
                .collect()
        })
    }

    /// Muscle-tendon lengths, speeds and tendon forces at a state (checks against OpenSim).
    pub fn muscle_states(&self, q: &[f64], u: &[f64], activation: &[f64]) -> Vec<(f64, f64, f64)> {
        self.with_workspace::<f64, _>(|ws| {
            forward_kinematics(&self.model, &mut ws.data, q, u);
            let mut pts = Vec::new();
            (0..self.muscles.len())
                .map(|m| {
                    let (l, v) = self.muscle_geometry(m, &ws.data, q, u, &mut pts);
                    (l, v, self.rigid_tendon_force(m, activation[m], l, v))
                })
                .collect()
        })
    }

    /// Each contact's force on its sphere (ground frame) at a state.
    pub fn contact_sphere_forces(&self, q: &[f64], u: &[f64]) -> Vec<[f64; 3]> {
        self.with_workspace::<f64, _>(|ws| {
            forward_kinematics(&self.model, &mut ws.data, q, u);
            let mut f = vec![Vec3::zero(); self.contacts.len()];
            self.contact_forces(&ws.data, &mut f, None);
            f.iter().map(|v| [v.x, v.y, v.z]).collect()
        })
    }

    /// Each contact group's total force at a state (same order as `groups`).
    pub fn group_forces(&self, q: &[f64], u: &[f64]) -> Vec<[f64; 3]> {
        let f = self.contact_sphere_forces(q, u);
        self.groups
            .iter()
            .map(|(_, idx, _)| {
                let mut s = [0.0; 3];
                for &k in idx {
                    for i in 0..3 {
                        s[i] += f[k][i];
                    }
                }
                s
            })
            .collect()
    }
}

/// One active path point: its body, position and velocity in ground.
#[derive(Clone, Copy, Debug)]
struct PathSample<T> {
    body: BodyId,
    pos: Vec3<T>,
    vel: Vec3<T>,
}

/// Per-thread evaluation workspace, one per scalar type and problem.
struct Workspace<T> {
    data: Data<T>,
    ext: Vec<ExternalWrench<T>>,
    tau: Vec<T>,
    points: Vec<PathSample<T>>,
    contact: Vec<Vec3<T>>,
}

fn contact_sphere(
    model: &Model,
    c: &model::multibody::SmoothSphereHalfSpaceForceSpec,
) -> Result<ContactSphere, String> {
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
    let o = plane.orientation;
    let rot = Mat3::from_body_fixed_xyz(o.x, o.y, o.z);
    // The half-space is x > 0 of its frame; its outward normal is −x.
    let normal = rot.mul_vec(&Vec3::new(-1.0, 0.0, 0.0));
    Ok(ContactSphere {
        name: c.name.clone(),
        body: sphere.body,
        centre_in_body: sphere.location,
        radius,
        params: SmoothContactParameters {
            stiffness: c.stiffness,
            dissipation: c.dissipation,
            static_friction: c.static_friction,
            dynamic_friction: c.dynamic_friction,
            viscous_friction: c.viscous_friction,
            transition_velocity: c.transition_velocity,
            constant_contact_force: c.constant_contact_force,
            hertz_smoothing: c.hertz_smoothing,
            hunt_crossley_smoothing: c.hunt_crossley_smoothing,
        },
        half_space: HalfSpace {
            point_in_world: plane.location,
            normal_in_world: normal,
        },
    })
}

impl OcpFunctions for Moco2dProblem {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let nq = self.nq();
        let (q, u, act) = (&pt.x[..nq], &pt.x[nq..2 * nq], &pt.x[2 * nq..]);
        self.with_workspace::<T, _>(|ws| {
            forward_kinematics(&self.model, &mut ws.data, q, u);
            ws.ext.clear();
            let mut contact = std::mem::take(&mut ws.contact);
            self.contact_forces(&ws.data, &mut contact, Some(&mut ws.ext));
            ws.contact = contact;
            self.actuator_loads(ws, q, u, act, pt.u);
            let tau = std::mem::take(&mut ws.tau);
            match forward_dynamics(&self.model, &mut ws.data, q, u, &tau, &ws.ext) {
                Ok(udot) => out[nq..2 * nq].copy_from_slice(udot),
                Err(_) => out[nq..2 * nq].fill(T::from_f64(f64::NAN)),
            }
            ws.tau = tau;
        });
        out[..nq].copy_from_slice(u);
        for m in 0..self.muscles.len() {
            out[2 * nq + m] = self.activation_derivative(m, pt.u[m], act[m]);
        }
    }

    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let nq = self.nq();
        let t = pt.t.re();
        let w = &self.config.weights;
        let mut row = [0.0; MAX_REFERENCE_ROW];
        let refs = self.reference_row(t, &mut row);
        let mut tracking = T::zero();
        for (x, r) in pt.x[..2 * nq].iter().zip(refs) {
            tracking += (*x - *r).sq();
        }
        out[0] = tracking * w.state_tracking;
        let mut effort = T::zero();
        for &e in pt.u {
            effort += e * e;
        }
        out[1] = effort * w.control_effort;
        if w.contact_tracking == 0.0 || self.groups.is_empty() {
            out[2] = T::zero();
            return;
        }
        let (q, u) = (&pt.x[..nq], &pt.x[nq..2 * nq]);
        let contact = self.with_workspace::<T, _>(|ws| {
            forward_kinematics(&self.model, &mut ws.data, q, u);
            let mut f = std::mem::take(&mut ws.contact);
            self.contact_forces(&ws.data, &mut f, None);
            let mut sum = T::zero();
            for (g, (_, idx, _)) in self.groups.iter().enumerate() {
                let r = &refs[2 * nq + 3 * g..2 * nq + 3 * g + 3];
                let mut err = Vec3::new(T::from_f64(-r[0]), T::from_f64(-r[1]), T::from_f64(-r[2]));
                for &k in idx {
                    err += f[k];
                }
                if let Some(n) = self.projection {
                    let n = Vec3::from_f64(n);
                    err -= n.scale(err.dot(&n));
                }
                sum += err.norm_squared();
            }
            ws.contact = f;
            sum
        });
        out[2] = contact * (w.contact_tracking / self.weight_n);
    }

    fn boundary<T: Scalar>(&self, ends: &Endpoints<'_, T>, out: &mut [T]) {
        // Pairs are recomputed from names (cheap next to the dynamics); `ocp()` validated them.
        if let Ok(pairs) = self.symmetry_pairs() {
            let n = pairs.len();
            for (k, (a, b)) in pairs.into_iter().enumerate() {
                out[k] = ends.x0[a] - ends.xf[b];
            }
            // The example's control pair: lumbarAct periodic.
            let lumbar = self.lumbar_control();
            out[n] = ends.u0[lumbar] - ends.uf[lumbar];
        }
    }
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
        problem,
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
        .filter_map(|(g, (name, idx, _))| {
            let sphere = &problem.contacts[*idx.first()?];
            Some((
                name.clone(),
                problem.model.bodies[sphere.body.0].name.clone(),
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
        objective_terms: solution.objective_terms.iter().cloned().collect(),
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
            .flat_map(|r| r[problem.nq()..2 * problem.nq()].iter())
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
    let st = &solution.states;
    let line = |label: &str, kind, values| Line {
        label: label.into(),
        kind,
        values,
    };
    let coordinates = (0..nq)
        .map(|c| {
            let rotational = sprint::tracking::experiment::is_rotational(&problem.model, c);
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
        .map(|r| problem.group_forces(&r[..nq], &r[nq..2 * nq]))
        .collect();
    let bw = problem.weight_n;
    let mut grf = Vec::new();
    for (g, (name, _, refs)) in problem.groups.iter().enumerate() {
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
                &problem.model,
                &st.time,
                &st.data.iter().map(|r| r[..nq].to_vec()).collect::<Vec<_>>(),
                0.0,
            )
            .with_forces(
                sprint::tracking::force_tracks(
                    &problem
                        .groups
                        .iter()
                        .map(|(name, _, _)| name.clone())
                        .collect::<Vec<_>>(),
                    &st.data
                        .iter()
                        .map(|x| problem.ground_reactions(x))
                        .collect::<Vec<_>>(),
                    ARROW_THRESHOLD_N,
                ),
                problem.model.total_mass() * problem.model.gravity.norm(),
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
    let state_cols: Vec<Option<usize>> = names.states.iter().map(|n| st.column_index(n)).collect();
    let control_cols: Vec<Option<usize>> =
        names.controls.iter().map(|n| ct.column_index(n)).collect();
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
    let n = time.len().max(1) as f64;
    let mut state_rms = BTreeMap::new();
    let mut value_sum = 0.0;
    for c in 0..nq {
        let s = &problem.coordinate_refs[c];
        let (mut ev, mut es) = (0.0, 0.0);
        for (r, &t) in time.iter().enumerate() {
            ev += (rows[r][c] - s.value(t)).powi(2);
            es += (rows[r][nq + c] - s.derivative(1, t)).powi(2);
        }
        let v = (ev / n).sqrt();
        value_sum += v;
        state_rms.insert(names.states[c].clone(), v);
        state_rms.insert(names.states[nq + c].clone(), (es / n).sqrt());
    }
    let mut grf_rms_n = BTreeMap::new();
    let mut sums = vec![[0.0f64; 3]; problem.groups.len()];
    for (r, &t) in time.iter().enumerate() {
        let f = problem.group_forces(&rows[r][..nq], &rows[r][nq..2 * nq]);
        for (g, (_, _, refs)) in problem.groups.iter().enumerate() {
            for i in 0..3 {
                sums[g][i] += (f[g][i] - refs[i].value(t)).powi(2);
            }
        }
    }
    let mut total = 0.0;
    let mut count = 0.0;
    for (g, (name, _, _)) in problem.groups.iter().enumerate() {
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
        problem.dynamics(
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
                    problem.dynamics(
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
