//! The study-definition file (TOML) of a data-tracking study: `sprintsim track STUDY.toml`.
//!
//! Every table and key is optional in the file (`#[serde(default)]`) except those marked
//! *required*; an unknown key is an error that names it, with the file, line and column
//! ([`crate::toml_file`]). Relative paths are relative to the folder of the TOML file. SI units
//! throughout (s, m, N, N·m); suffixes say so (`_hz`, `_n`). [`Study::load`] reads, parses,
//! resolves paths, [`validates`](Study::validate) and checks that every named file exists, in
//! that order, so that bad input fails before any solving.
//!
//! **`kind`** is the one key every study file may carry, whatever its kind ([`StudyKind`]):
//! `"torque-driven-stance"` (this file's keys; the default when absent) or `"moco-2d-walking"`
//! (OpenSim Moco's 2D walking example, keys in `validation::moco2d`). `sprintsim track` reads it
//! first ([`StudyKind::of_file`]) to choose the reader.
//!
//! ```toml
//! kind = "torque-driven-stance"    # the study kind (see above)
//! name = "stance"                  # label for outputs; default: the TOML file's stem
//!
//! [model]
//! path = "model.osim"              # required: OpenSim model (3.x or 4.x)
//!
//! [motion]                         # exactly one of `ik`, or `markers` + `ik_setup`
//! ik = "trial_ik.mot"              # inverse-kinematics result (.mot/.sto, degrees or radians)
//! # markers = "trial.trc"          # marker trajectories, solved by IK with...
//! # ik_setup = "setup_ik.xml"      # ...this InverseKinematicsTool setup (its tasks and weights)
//!
//! [grf]
//! file = "trial_grf.mot"           # required: force-plate data (.mot/.sto)
//! right_prefixes = [""]            # column-name prefixes of the plates the right foot strikes:
//! left_prefixes = ["1_"]           #   each P needs P+"ground_force_vx|vy|vz" (summed per foot)
//!
//! [window]
//! time = "auto"                    # "auto", or [t0, t1] in s
//! foot = "right"                   # auto: touchdown to take-off of this foot ("right"/"left")
//! threshold_n = 20.0               # auto: vertical GRF (N) above which the foot is in contact
//!
//! [transcription]
//! nodes = 100                      # mesh points (nodes − 1 intervals), ≥ 2
//! scheme = "trapezoidal"           # or "legendre-gauss-radau" (alias "lgr")
//! degree = 3                       # collocation points per interval, Legendre–Gauss–Radau only
//! dynamics = "explicit"            # "explicit" (q̈ = M⁻¹(τ − c), the 2018 abstract) or "implicit"
//! hessian = "limited-memory"       # or "exact" (the exact Hessian of the Lagrangian)
//! limited_memory_iterations = 0    # with "exact": this many limited-memory iterations first
//! hand_over_infeasibility = 0.0    # with "exact": or fewer, once 5 in a row are this feasible
//! hand_over = "warm"               # or "restart" (best iterate, fresh multipliers, small mu)
//!
//! [filter]                         # zero-lag Butterworth low-pass (forward and backward)
//! cutoff_hz = 20.0                 # 2022 paper: 20 Hz
//! order = 4                        # 2022 paper: fourth order
//! kinematics = true                # filter the IK coordinates
//! grf = true                       # filter the force-plate data
//!
//! [weights]                        # weight of each objective term (≥ 0; 0 drops the term)
//! kinematics = 1.0                 # squared coordinate error
//! velocities = 0.1                 # squared coordinate-speed error
//! # speed_error_scale = [10.0, 1.0] # absent: each speed error is divided by its data range;
//!                                  #   given: by these (rad/s, m/s) for all coordinates alike
//! grf = 1.0                        # squared GRF error (three components per foot)
//! grf_axis_factors = [1.0, 1.0, 1.0] # factors of the fore-aft, vertical, medio-lateral errors
//! torques = 0.001                  # squared joint torques (all 37, pelvis residuals included)
//!
//! [bounds]
//! state_margin = 0.25              # states within data range ± 25 % of that range
//! grf_max_n = 2500.0               # |GRF component| bound of the simulated forces
//! torque_max_nm = 1000.0           # |torque| bound, rotational coordinates
//! force_max_n = 2500.0             # |force| bound, translational coordinates (pelvis residuals)
//!
//! [residuals]                     # the six ground-to-pelvis actuators (sprint::residuals)
//! mode = "penalised"               # "free" (bounded as joints, effort only), "penalised" or
//!                                  #   "none" (no pelvis actuators, the 2022 paper's choice)
//! weight = 1.0                     # penalised: weight of Σ (τ / Hicks threshold)²
//! # force_max_n = 50.0             # penalised: bounds (N, N·m); absent: the Hicks thresholds
//! # moment_max_nm = 10.0           #   (5 % of peak GRF; 1 % of COM height × peak GRF)
//!
//! [contact]
//! spheres = []                     # ContactSphere names used; [] = every sphere of the model's
//!                                  #   smooth sphere–half-space forces
//! # Optional, each absent by default = take the model's value:
//! # floor_height_m = 0.0           # floor plane height (m, normal +y)
//! # stiffness = 1.0e6              # initial common stiffness (N/m²)
//! # dissipation = 1.0              # initial common dissipation (s/m)
//! # static_friction = 0.95         # 2022 authors: 0.95 / 0.3 / 0.3
//! # dynamic_friction = 0.3
//! # viscous_friction = 0.3
//! # transition_velocity = 0.2      # m/s
//! # grf_controls = "foot"          # or "sphere": a GRF control per sphere applied in the
//!                                  #   dynamics (the 2022 paper's formulation)
//!
//! [contact.free]                   # which contact parameters are design variables
//! positions = true                 # sphere centres, each within its initial centre ± box
//! position_box_m = [0.03, 0.01, 0.03]   # half-widths (m) along the body's x, y, z
//! stiffness = true
//! stiffness_bounds = [1.0e5, 1.0e7]
//! dissipation = true
//! dissipation_bounds = [0.0, 5.0]
//!
//! [ipopt]                          # passed to IPOPT verbatim: name = integer, number or string;
//! # tol = 1e-4                     #   empty by default: absent options keep the solver's own
//! # max_iter = 3000
//! # blas_threads = 1               #   sprintsim's own key: threads of the BLAS under MUMPS,
//!                                  #   set for the process before the solve (`blas_threads`)
//! ```
//!
//! The values shown are the defaults ([`Study::default`]; a unit test parses this block). The
//! 2018 abstract states no weights: those above are starting points. Each term is expected to
//! be normalised by its data range (2022 paper, J_Tracking).
//!
//! **Automatic window** (`time = "auto"`): the vertical force of `foot` is the sum of
//! `<prefix>ground_force_vy` over its prefixes; touchdown is the first sample above
//! `threshold_n`, take-off the first sample after it back below (the first such stance in the
//! motion's time range). No such stance, or a GRF file whose time range does not cover the
//! window, is an input error to report before solving.

use crate::toml_file::TomlFileError;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize, Serializer};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors loading or validating a study file. Every variant names the file.
#[derive(Debug, Error)]
pub enum StudyError {
    /// Unreadable, not UTF-8, TOML syntax, an unknown key or a value of the wrong type: names
    /// the line, the column and the key.
    #[error(transparent)]
    File(#[from] TomlFileError),
    #[error("`{path}`: `{key}` {reason}")]
    Invalid {
        path: PathBuf,
        key: String,
        reason: String,
    },
    #[error("`{path}`: `{key}` names `{file}`, which does not exist")]
    MissingFile {
        path: PathBuf,
        key: String,
        file: PathBuf,
    },
}

impl StudyError {
    /// `key` of the study file `path` is wrong: `reason`.
    pub fn invalid(path: &Path, key: &str, reason: impl Into<String>) -> Self {
        StudyError::Invalid {
            path: path.to_path_buf(),
            key: key.into(),
            reason: reason.into(),
        }
    }
}

/// The kinds of study that `sprintsim track` runs: the `kind` key of a study file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum StudyKind {
    /// Torque-driven stance tracking with contact calibration (the 2018 abstract): [`Study`].
    #[default]
    #[serde(rename = "torque-driven-stance")]
    TorqueDrivenStance,
    /// OpenSim Moco's 2D walking tracking example, a validation against Moco:
    /// `validation::moco2d::Moco2dConfig`.
    #[serde(rename = "moco-2d-walking")]
    Moco2dWalking,
    /// The 2022 paper's muscle-driven tracking: [`crate::muscle_tracking::MuscleTrackingStudy`].
    #[serde(rename = "muscle-driven-tracking")]
    MuscleDrivenTracking,
    /// The 2022 paper's predictive simulations with chosen net moments left free, run by
    /// `sprintsim predict`: [`crate::prediction::PredictionStudy`].
    #[serde(rename = "predictive-free-moments")]
    PredictiveFreeMoments,
}

/// Reads a study file of any kind: parses it (errors name the line and column), records where
/// it came from and names an unnamed study after the file. `source_and_name` gives the study's
/// two fields.
pub(crate) fn load_study<T: serde::de::DeserializeOwned>(
    path: &Path,
    source_and_name: impl FnOnce(&mut T) -> (&mut PathBuf, &mut String),
) -> Result<T, StudyError> {
    let mut study: T = crate::toml_file::load(path)?;
    let (source, name) = source_and_name(&mut study);
    *source = path.to_path_buf();
    if name.is_empty() {
        *name = path
            .file_stem()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
    }
    Ok(study)
}

/// The folder a study file's relative paths are resolved against.
pub(crate) fn study_folder(path: &Path) -> &Path {
    path.parent().unwrap_or(Path::new(""))
}

/// A study file: where it was read from, so that its errors name the file and the key.
pub trait StudyFile {
    /// The file the study was read from.
    fn source(&self) -> &Path;

    /// `key` of this study file is invalid: `reason`.
    fn invalid(&self, key: &str, reason: impl Into<String>) -> StudyError {
        StudyError::invalid(self.source(), key, reason)
    }
}

impl StudyKind {
    /// `Ok` when the file at `path` is of kind `wanted`; else the error on its `kind` key saying
    /// that `reader` does not read it.
    pub fn expect(self, wanted: StudyKind, path: &Path, reader: &str) -> Result<(), StudyError> {
        if self == wanted {
            Ok(())
        } else {
            Err(StudyError::invalid(
                path,
                "kind",
                format!("= \"{self}\" is not read by {reader}"),
            ))
        }
    }

    /// The spelling of the `kind` key.
    pub fn as_str(self) -> &'static str {
        match self {
            StudyKind::TorqueDrivenStance => "torque-driven-stance",
            StudyKind::Moco2dWalking => "moco-2d-walking",
            StudyKind::MuscleDrivenTracking => "muscle-driven-tracking",
            StudyKind::PredictiveFreeMoments => "predictive-free-moments",
        }
    }

    /// The kind a study file declares (`kind` absent: torque-driven stance). Only `kind` is
    /// read here; the kind's own reader checks every other key.
    pub fn of_file(path: &Path) -> Result<StudyKind, TomlFileError> {
        #[derive(Deserialize)]
        struct KindOnly {
            #[serde(default)]
            kind: StudyKind,
        }
        Ok(crate::toml_file::load::<KindOnly>(path)?.kind)
    }
}

impl fmt::Display for StudyKind {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A data-tracking study as read from TOML (see the module doc for every key).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Study {
    /// The study kind; always [`StudyKind::TorqueDrivenStance`] for this reader.
    pub kind: StudyKind,
    /// Label for outputs; empty = the TOML file's stem.
    pub name: String,
    pub model: ModelSection,
    pub motion: MotionSection,
    pub grf: GrfSection,
    pub window: WindowSection,
    pub transcription: TranscriptionSection,
    pub filter: FilterSection,
    pub weights: WeightsSection,
    pub bounds: BoundsSection,
    pub residuals: ResidualsSection,
    pub contact: ContactSection,
    /// IPOPT options, passed verbatim.
    pub ipopt: BTreeMap<String, IpoptValue>,
    /// The TOML file this came from (not a key): the base of relative paths and of messages.
    #[serde(skip)]
    pub source: PathBuf,
}

impl Default for Study {
    fn default() -> Self {
        Study {
            kind: StudyKind::TorqueDrivenStance,
            name: String::new(),
            model: ModelSection::default(),
            motion: MotionSection::default(),
            grf: GrfSection::default(),
            window: WindowSection::default(),
            transcription: TranscriptionSection::default(),
            filter: FilterSection::default(),
            weights: WeightsSection::default(),
            bounds: BoundsSection::default(),
            residuals: ResidualsSection::default(),
            contact: ContactSection::default(),
            ipopt: BTreeMap::new(),
            source: PathBuf::new(),
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelSection {
    /// Required: the OpenSim model.
    pub path: PathBuf,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionSection {
    /// Inverse-kinematics result to track.
    pub ik: Option<PathBuf>,
    /// Marker trajectories (`.trc`), solved by IK with `ik_setup`.
    pub markers: Option<PathBuf>,
    /// InverseKinematicsTool setup giving the marker tasks and weights.
    pub ik_setup: Option<PathBuf>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GrfSection {
    /// Required: force-plate data.
    pub file: PathBuf,
    /// Column prefixes of the right foot's plates (OpenSim convention: `""`).
    pub right_prefixes: Vec<String>,
    /// Column prefixes of the left foot's plates (OpenSim convention: `"1_"`).
    pub left_prefixes: Vec<String>,
}

impl Default for GrfSection {
    fn default() -> Self {
        GrfSection {
            file: PathBuf::new(),
            right_prefixes: vec![String::new()],
            left_prefixes: vec!["1_".into()],
        }
    }
}

/// A foot, by OpenSim's side suffix.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Foot {
    Right,
    Left,
}

impl Foot {
    /// OpenSim's suffix (`_r`, `_l`).
    pub fn suffix(self) -> &'static str {
        match self {
            Foot::Right => "_r",
            Foot::Left => "_l",
        }
    }
}

/// The time window: `"auto"` (force-plate events) or an explicit `[t0, t1]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeWindow {
    Auto,
    Explicit { t0: f64, t1: f64 },
}

impl Serialize for TimeWindow {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match *self {
            TimeWindow::Auto => serializer.serialize_str("auto"),
            TimeWindow::Explicit { t0, t1 } => [t0, t1].serialize(serializer),
        }
    }
}

impl<'de> Deserialize<'de> for TimeWindow {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct WindowVisitor;
        impl<'de> Visitor<'de> for WindowVisitor {
            type Value = TimeWindow;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("\"auto\" or [t0, t1] in seconds")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<TimeWindow, E> {
                if v == "auto" {
                    Ok(TimeWindow::Auto)
                } else {
                    Err(E::invalid_value(de::Unexpected::Str(v), &self))
                }
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<TimeWindow, A::Error> {
                let t0: f64 = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(0, &self))?;
                let t1: f64 = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(1, &self))?;
                if seq.next_element::<f64>()?.is_some() {
                    return Err(de::Error::invalid_length(3, &self));
                }
                Ok(TimeWindow::Explicit { t0, t1 })
            }
        }
        deserializer.deserialize_any(WindowVisitor)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindowSection {
    pub time: TimeWindow,
    /// Auto: the foot whose touchdown-to-take-off is tracked.
    pub foot: Foot,
    /// Auto: contact while this foot's vertical GRF exceeds this (N).
    pub threshold_n: f64,
}

impl Default for WindowSection {
    fn default() -> Self {
        WindowSection {
            time: TimeWindow::Auto,
            foot: Foot::Right,
            threshold_n: 20.0,
        }
    }
}

/// Collocation scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scheme {
    Trapezoidal,
    #[serde(alias = "lgr")]
    LegendreGaussRadau,
}

/// Form of the dynamics constraints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DynamicsForm {
    /// `q̈ = M(q)⁻¹ (τ − c(q, q̇))`: the 2018 abstract's choice.
    Explicit,
    /// Accelerations as controls, inverse dynamics `τ = M q̈ + c` as path constraints.
    Implicit,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TranscriptionSection {
    /// Mesh points; intervals = nodes − 1. The 2018 abstract: 100.
    pub nodes: usize,
    pub scheme: Scheme,
    /// Collocation points per interval (Legendre–Gauss–Radau only).
    pub degree: usize,
    pub dynamics: DynamicsForm,
    /// `"limited-memory"` (IPOPT's quasi-Newton update, the default) or `"exact"` (the exact
    /// Hessian of the Lagrangian, `ocp::HessianMode`).
    pub hessian: ocp::HessianMode,
    /// With `hessian = "exact"`: first this many iterations with the limited-memory Hessian
    /// (`ocp::OcpSettings::limited_memory_iterations`; 0: exact from the start).
    pub limited_memory_iterations: usize,
    /// With `hessian = "exact"`: hand over earlier, once five consecutive limited-memory
    /// iterations have a primal infeasibility at or below this
    /// (`ocp::OcpSettings::hand_over_infeasibility`; 0: only at `limited_memory_iterations`).
    pub hand_over_infeasibility: f64,
    /// With `hessian = "exact"` and `limited_memory_iterations > 0`: how the exact phase
    /// starts, `"warm"` (the default) or `"restart"` (`ocp::HandOver`).
    pub hand_over: ocp::HandOver,
}

impl Default for TranscriptionSection {
    fn default() -> Self {
        TranscriptionSection {
            nodes: 100,
            scheme: Scheme::Trapezoidal,
            degree: 3,
            dynamics: DynamicsForm::Explicit,
            hessian: ocp::HessianMode::LimitedMemory,
            limited_memory_iterations: 0,
            hand_over_infeasibility: 0.0,
            hand_over: ocp::HandOver::Warm,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterSection {
    /// Butterworth cut-off (Hz); the 2022 paper: 20 Hz.
    pub cutoff_hz: f64,
    /// Filter order (even: applied forward and backward); the 2022 paper: 4.
    pub order: usize,
    /// Filter the IK coordinates.
    pub kinematics: bool,
    /// Filter the force-plate data.
    pub grf: bool,
}

impl Default for FilterSection {
    fn default() -> Self {
        FilterSection {
            cutoff_hz: 20.0,
            order: 4,
            kinematics: true,
            grf: true,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WeightsSection {
    pub kinematics: f64,
    pub velocities: f64,
    /// Divisors of the speed errors, (rotational rad/s, translational m/s), in place of each
    /// coordinate's data range. Per-range normalisation (the 2022 paper's) weights a coordinate
    /// with a wide speed range, e.g. the stance ankle at ±1000 °/s, least, while Table 1 of the
    /// 2018 abstract reports the largest absolute RMSE; one common scale makes the term the sum
    /// of squared absolute errors, the quantity the table measures.
    pub speed_error_scale: Option<[f64; 2]>,
    pub grf: f64,
    /// Factors of the GRF error of each axis (x fore–aft, y vertical, z medio-lateral). In BW
    /// the medio-lateral force is an order of magnitude smaller than the others, and so is its
    /// error's weight at equal factors, while Table 1 asks 0.01 BW of it against 0.07 and 0.14.
    pub grf_axis_factors: [f64; 3],
    pub torques: f64,
}

impl Default for WeightsSection {
    fn default() -> Self {
        WeightsSection {
            kinematics: 1.0,
            velocities: 0.1,
            speed_error_scale: None,
            grf: 1.0,
            grf_axis_factors: [1.0; 3],
            torques: 1e-3,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BoundsSection {
    /// States bounded by the data range widened by this fraction of it on each side.
    pub state_margin: f64,
    /// Bound on each simulated GRF component (N).
    pub grf_max_n: f64,
    /// Bound on torques of rotational coordinates (N·m).
    pub torque_max_nm: f64,
    /// Bound on forces of translational coordinates (N).
    pub force_max_n: f64,
}

impl Default for BoundsSection {
    fn default() -> Self {
        BoundsSection {
            state_margin: 0.25,
            grf_max_n: 2500.0,
            torque_max_nm: 1000.0,
            force_max_n: 2500.0,
        }
    }
}

/// How the six ground-to-pelvis coordinates are actuated (`[residuals] mode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ResidualMode {
    /// Pelvis actuators bounded like any joint's (`bounds.torque_max_nm`, `bounds.force_max_n`)
    /// and counted only in the effort term: they may carry the athlete.
    Free,
    /// Pelvis actuators penalised by `weight · Σ (τ / threshold)²` over the window (normalised
    /// like every term) and bounded by `force_max_n` / `moment_max_nm`, both defaulting to the
    /// Hicks et al. 2015 thresholds from the data (5 % of the peak external force; 1 % of COM
    /// height × that force). The default: a study never leaves them free silently.
    #[default]
    Penalised,
    /// No pelvis actuators: only the ground moves the pelvis (the 2022 paper's choice).
    None,
}

/// `[residuals]`: the pelvis residual actuators.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResidualsSection {
    pub mode: ResidualMode,
    /// Weight of the penalty (`penalised`).
    pub weight: f64,
    /// Bound on each residual force (N), `penalised`; absent: the Hicks threshold.
    pub force_max_n: Option<f64>,
    /// Bound on each residual moment (N·m), `penalised`; absent: the Hicks threshold.
    pub moment_max_nm: Option<f64>,
}

impl Default for ResidualsSection {
    fn default() -> Self {
        ResidualsSection {
            mode: ResidualMode::Penalised,
            weight: 1.0,
            force_max_n: None,
            moment_max_nm: None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactFree {
    pub positions: bool,
    /// Half-widths (m) of the box around each initial sphere centre, body-frame x, y, z.
    pub position_box_m: [f64; 3],
    pub stiffness: bool,
    pub stiffness_bounds: [f64; 2],
    pub dissipation: bool,
    pub dissipation_bounds: [f64; 2],
}

impl Default for ContactFree {
    fn default() -> Self {
        ContactFree {
            positions: true,
            position_box_m: [0.03, 0.01, 0.03],
            stiffness: true,
            stiffness_bounds: [1e5, 1e7],
            dissipation: true,
            dissipation_bounds: [0.0, 5.0],
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactSection {
    /// ContactSphere names; empty = every sphere of the model's smooth contact forces.
    pub spheres: Vec<String>,
    /// Floor height (m); `None` = the model's half-space.
    pub floor_height_m: Option<f64>,
    /// Initial values; `None` = the model's.
    pub stiffness: Option<f64>,
    pub dissipation: Option<f64>,
    pub static_friction: Option<f64>,
    pub dynamic_friction: Option<f64>,
    pub viscous_friction: Option<f64>,
    pub transition_velocity: Option<f64>,
    /// `"foot"` (a GRF control per foot, tied to the contact model; eq. 1.5 applies the
    /// contact model's forces) or `"sphere"` (a GRF control per sphere, applied in eq. 1.5:
    /// the 2022 paper's lifted formulation, [`msk::GrfControls`]).
    pub grf_controls: GrfControlsKey,
    pub free: ContactFree,
}

/// The `contact.grf_controls` key ([`msk::GrfControls`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GrfControlsKey {
    Sphere,
    /// The 2018 stance's default (its example was tuned so); the 2022 study's is `Sphere`.
    #[default]
    Foot,
}

impl From<GrfControlsKey> for msk::GrfControls {
    fn from(k: GrfControlsKey) -> Self {
        match k {
            GrfControlsKey::Sphere => msk::GrfControls::PerSphere,
            GrfControlsKey::Foot => msk::GrfControls::PerFoot,
        }
    }
}

/// One IPOPT option value: the engine's own type (a TOML integer arrives as `Int`, one beyond
/// i32 as `Num`; a numeric option given as an integer, `tol = 1`, is passed as a number).
pub use ocp::IpoptValue;

/// Sets IPOPT options from a TOML table (`[ipopt]` of a study, `[solver.ipopt]` of the Moco
/// example). A TOML integer goes to IPOPT as an integer, which the engine passes as a number
/// to a Number option ([`ocp::IpoptSolver`]). One key is sprintsim's, not IPOPT's, and is not
/// passed on: `blas_threads`, the thread count of the BLAS under MUMPS, which is the process's
/// rather than a solve's ([`blas_threads`]).
pub fn apply_ipopt_options<'a, K: AsRef<str>>(
    s: &mut ocp::IpoptSettings,
    options: impl IntoIterator<Item = (K, &'a IpoptValue)>,
) {
    for (name, value) in options {
        let name = name.as_ref();
        if name == BLAS_THREADS {
            continue;
        }
        match value {
            IpoptValue::Int(n) => {
                s.set_int(name, *n);
            }
            IpoptValue::Num(x) => {
                s.set_num(name, *x);
            }
            IpoptValue::Str(t) => {
                s.set_str(name, t);
            }
        }
    }
}

/// The IPOPT settings of a study: its kind's defaults, then its `[ipopt]` table over them.
pub fn ipopt_settings_over(
    defaults: &[(&str, IpoptValue)],
    options: &BTreeMap<String, IpoptValue>,
) -> ocp::IpoptSettings {
    let mut s = ocp::IpoptSettings::default();
    apply_ipopt_options(&mut s, defaults.iter().map(|(k, v)| (*k, v)));
    apply_ipopt_options(&mut s, options);
    s
}

/// Points at which `ocp` detects the per-point Jacobian sparsity in every study's solve (its
/// default is 3).
pub const SPARSITY_SAMPLES: usize = 5;

/// What the transcription settings of every study share: its scheme, its mesh of `intervals`
/// and [`SPARSITY_SAMPLES`]; a study sets its `[transcription]` Hessian keys over them.
pub fn transcription_settings(
    transcription: ocp::Transcription,
    intervals: usize,
) -> ocp::OcpSettings {
    ocp::OcpSettings {
        transcription,
        intervals,
        sparsity_samples: SPARSITY_SAMPLES,
        ..Default::default()
    }
}

/// A study's paths for resolving and rewriting: the `required` ones (empty if not given), then
/// the `optional` ones that are set.
pub(crate) fn study_paths<'a, const R: usize, const O: usize>(
    required: [&'a mut PathBuf; R],
    optional: [&'a mut Option<PathBuf>; O],
) -> impl Iterator<Item = &'a mut PathBuf> {
    required.into_iter().chain(optional.into_iter().flatten())
}

/// Makes every non-empty relative path absolute against `base` (the study file's folder).
pub(crate) fn resolve_relative<'a>(paths: impl Iterator<Item = &'a mut PathBuf>, base: &Path) {
    for p in paths {
        if !p.as_os_str().is_empty() && p.is_relative() {
            *p = base.join(&*p);
        }
    }
}

/// sprintsim's own key of an `[ipopt]` table (see [`blas_threads`]).
const BLAS_THREADS: &str = "blas_threads";

/// The `blas_threads` key of an `[ipopt]` table: the thread count of the BLAS under MUMPS
/// ([`ocp::process::ProcessTuning::blas_threads`]). The BLAS's threads are the process's, so no
/// solve sets them: the program applies this once before it solves (the `sprintsim` binary
/// does, through [`ocp::process::tune`]). `None` when the key is absent or not an integer
/// ([`Study::load`] rejects those); values below 1 count as 1.
pub fn blas_threads(options: &BTreeMap<String, IpoptValue>) -> Option<usize> {
    match options.get(BLAS_THREADS) {
        Some(IpoptValue::Int(n)) => Some((*n).max(1) as usize),
        _ => None,
    }
}

/// Checks the values of an `[ipopt]` table that sprintsim knows the range of (tolerances > 0,
/// `max_iter` ≥ 0 and `blas_threads` ≥ 1 integers, every number finite); IPOPT checks the rest.
/// The error is the key (`ipopt.tol`) and why.
pub(crate) fn check_ipopt_options(
    options: &BTreeMap<String, IpoptValue>,
) -> Result<(), (String, String)> {
    for (name, value) in options {
        let key = format!("ipopt.{name}");
        let bad = |reason: String| Err((key.clone(), reason));
        if let IpoptValue::Num(x) = value {
            if !x.is_finite() {
                return bad("must be finite".into());
            }
        }
        match (name.as_str(), value) {
            ("tol" | "acceptable_tol" | "constr_viol_tol", IpoptValue::Num(x)) if *x <= 0.0 => {
                return bad(format!("= {x} must be > 0"))
            }
            ("max_iter", IpoptValue::Int(n)) if *n < 0 => {
                return bad(format!("= {n} must be >= 0"))
            }
            ("blas_threads", IpoptValue::Int(n)) if *n < 1 => {
                return bad(format!("= {n} must be >= 1"))
            }
            ("max_iter" | "blas_threads", v) if !matches!(v, IpoptValue::Int(_)) => {
                return bad("must be an integer".into())
            }
            _ => {}
        }
    }
    Ok(())
}

impl StudyFile for Study {
    fn source(&self) -> &Path {
        &self.source
    }
}

impl Study {
    /// Reads `path`, parses it, resolves relative paths against its folder, validates it and
    /// checks that every file it names exists.
    pub fn load(path: &Path) -> Result<Study, StudyError> {
        let mut study = load_study(path, |s: &mut Study| (&mut s.source, &mut s.name))?;
        study.resolve_paths(study_folder(path));
        study.validate()?;
        study.check_files_exist()?;
        Ok(study)
    }

    /// Parses TOML text; `source` names the file in messages. Paths stay as written.
    pub fn parse(text: &str, source: &Path) -> Result<Study, StudyError> {
        let mut study: Study = crate::toml_file::parse(text, source)?;
        study.source = source.to_path_buf();
        Ok(study)
    }

    /// Makes every relative path absolute against `base` (the TOML file's folder).
    pub fn resolve_paths(&mut self, base: &Path) {
        resolve_relative(self.paths_mut(), base);
    }

    /// Every path the study holds (empty ones included), for resolving and rewriting.
    fn paths_mut(&mut self) -> impl Iterator<Item = &mut PathBuf> {
        let m = &mut self.motion;
        study_paths(
            [&mut self.model.path, &mut self.grf.file],
            [&mut m.ik, &mut m.markers, &mut m.ik_setup],
        )
    }

    /// Checks values (not files): required keys present, numbers finite and in range, bounds
    /// ordered and containing the explicit initial contact values.
    pub fn validate(&self) -> Result<(), StudyError> {
        self.kind.expect(
            StudyKind::TorqueDrivenStance,
            &self.source,
            "the torque-driven stance study (run the file with `sprintsim track`)",
        )?;
        if self.model.path.as_os_str().is_empty() {
            return Err(self.invalid("model.path", "is required"));
        }
        if self.grf.file.as_os_str().is_empty() {
            return Err(self.invalid("grf.file", "is required"));
        }
        let m = &self.motion;
        match (&m.ik, &m.markers, &m.ik_setup) {
            (Some(_), None, None) | (None, Some(_), Some(_)) => {}
            (Some(_), _, _) => {
                return Err(self.invalid(
                    "motion.ik",
                    "cannot be combined with `motion.markers`/`motion.ik_setup`: give one source",
                ))
            }
            (None, None, None) => {
                return Err(self.invalid("motion", "needs `ik`, or `markers` and `ik_setup`"))
            }
            (None, Some(_), None) => {
                return Err(self.invalid("motion.ik_setup", "is required with `motion.markers`"))
            }
            (None, None, Some(_)) => {
                return Err(self.invalid("motion.markers", "is required with `motion.ik_setup`"))
            }
        }
        for (key, prefixes) in [
            ("grf.right_prefixes", &self.grf.right_prefixes),
            ("grf.left_prefixes", &self.grf.left_prefixes),
        ] {
            if prefixes.is_empty() {
                return Err(self.invalid(key, "is empty: list at least one column prefix"));
            }
        }
        if let Some(p) = self
            .grf
            .right_prefixes
            .iter()
            .find(|p| self.grf.left_prefixes.contains(p))
        {
            return Err(self.invalid(
                "grf.left_prefixes",
                format!("repeats `{p}`, already in `grf.right_prefixes`"),
            ));
        }

        if let TimeWindow::Explicit { t0, t1 } = self.window.time {
            if !(t0.is_finite() && t1.is_finite() && t1 > t0) {
                return Err(self.invalid(
                    "window.time",
                    format!("= [{t0}, {t1}] must be finite with t0 < t1"),
                ));
            }
        }
        self.positive("window.threshold_n", self.window.threshold_n)?;

        let t = &self.transcription;
        if t.nodes < 2 {
            return Err(self.invalid("transcription.nodes", format!("= {} must be >= 2", t.nodes)));
        }
        if t.scheme == Scheme::LegendreGaussRadau && t.degree < 1 {
            return Err(self.invalid("transcription.degree", "must be >= 1"));
        }

        let f = &self.filter;
        self.positive("filter.cutoff_hz", f.cutoff_hz)?;
        if f.order == 0 || !f.order.is_multiple_of(2) {
            return Err(self.invalid(
                "filter.order",
                format!(
                    "= {} must be even and > 0 (the filter runs forward and backward)",
                    f.order
                ),
            ));
        }

        let w = &self.weights;
        for (key, value) in [
            ("weights.kinematics", w.kinematics),
            ("weights.velocities", w.velocities),
            ("weights.grf", w.grf),
            ("weights.torques", w.torques),
        ] {
            self.non_negative(key, value)?;
        }
        for value in w.grf_axis_factors {
            self.non_negative("weights.grf_axis_factors", value)?;
        }
        if let Some(scale) = w.speed_error_scale {
            for value in scale {
                self.positive("weights.speed_error_scale", value)?;
            }
        }

        let b = &self.bounds;
        self.non_negative("bounds.state_margin", b.state_margin)?;
        self.positive("bounds.grf_max_n", b.grf_max_n)?;
        self.positive("bounds.torque_max_nm", b.torque_max_nm)?;
        self.positive("bounds.force_max_n", b.force_max_n)?;
        let r = &self.residuals;
        self.non_negative("residuals.weight", r.weight)?;
        if let Some(v) = r.force_max_n {
            self.positive("residuals.force_max_n", v)?;
        }
        if let Some(v) = r.moment_max_nm {
            self.positive("residuals.moment_max_nm", v)?;
        }

        self.validate_contact()?;

        check_ipopt_options(&self.ipopt).map_err(|(key, reason)| self.invalid(&key, reason))?;
        Ok(())
    }

    fn validate_contact(&self) -> Result<(), StudyError> {
        let c = &self.contact;
        if let Some(name) = c.spheres.iter().find(|s| s.trim().is_empty()) {
            return Err(self.invalid(
                "contact.spheres",
                format!("contains an empty name `{name}`"),
            ));
        }
        for (i, name) in c.spheres.iter().enumerate() {
            if c.spheres[..i].contains(name) {
                return Err(self.invalid("contact.spheres", format!("lists `{name}` twice")));
            }
        }
        if let Some(y) = c.floor_height_m {
            if !y.is_finite() {
                return Err(self.invalid("contact.floor_height_m", "must be finite"));
            }
        }
        if let Some(k) = c.stiffness {
            self.positive("contact.stiffness", k)?;
        }
        for (key, value) in [
            ("contact.dissipation", c.dissipation),
            ("contact.static_friction", c.static_friction),
            ("contact.dynamic_friction", c.dynamic_friction),
            ("contact.viscous_friction", c.viscous_friction),
        ] {
            if let Some(v) = value {
                self.non_negative(key, v)?;
            }
        }
        if let Some(v) = c.transition_velocity {
            self.positive("contact.transition_velocity", v)?;
        }
        let free = &c.free;
        for (k, half) in free.position_box_m.iter().enumerate() {
            if !(half.is_finite() && *half >= 0.0) {
                return Err(self.invalid(
                    "contact.free.position_box_m",
                    format!("[{k}] = {half} must be finite and >= 0"),
                ));
            }
        }
        self.check_bounds(
            "contact.free.stiffness_bounds",
            free.stiffness_bounds,
            free.stiffness,
            0.0,
        )?;
        self.check_bounds(
            "contact.free.dissipation_bounds",
            free.dissipation_bounds,
            free.dissipation,
            0.0,
        )?;
        self.check_initial_contact(c.stiffness, c.dissipation)
    }

    fn check_bounds(
        &self,
        key: &str,
        [lo, hi]: [f64; 2],
        free: bool,
        minimum: f64,
    ) -> Result<(), StudyError> {
        if free && !(lo.is_finite() && hi.is_finite() && lo >= minimum && lo <= hi) {
            return Err(self.invalid(
                key,
                format!("= [{lo}, {hi}] must be finite with {minimum} <= lower <= upper"),
            ));
        }
        Ok(())
    }

    /// Checks free contact parameters' initial values against their bounds. Call again with
    /// the model's values when the file leaves them to the model.
    pub fn check_initial_contact(
        &self,
        stiffness: Option<f64>,
        dissipation: Option<f64>,
    ) -> Result<(), StudyError> {
        let free = &self.contact.free;
        for (key, value, on, [lo, hi]) in [
            (
                "contact.stiffness",
                stiffness,
                free.stiffness,
                free.stiffness_bounds,
            ),
            (
                "contact.dissipation",
                dissipation,
                free.dissipation,
                free.dissipation_bounds,
            ),
        ] {
            if let (Some(v), true) = (value, on) {
                if !(lo..=hi).contains(&v) {
                    return Err(self.invalid(
                        key,
                        format!("= {v} (initial guess) lies outside its bounds [{lo}, {hi}]"),
                    ));
                }
            }
        }
        Ok(())
    }

    fn positive(&self, key: &str, value: f64) -> Result<(), StudyError> {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(key, format!("= {value} must be finite and > 0")))
        }
    }

    fn non_negative(&self, key: &str, value: f64) -> Result<(), StudyError> {
        if value.is_finite() && value >= 0.0 {
            Ok(())
        } else {
            Err(self.invalid(key, format!("= {value} must be finite and >= 0")))
        }
    }

    /// The study as TOML, paths as they now stand (e.g. resolved).
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// The study as TOML to be saved as `dest`, with every path written the way [`Study::load`]
    /// reads it back from there: relative to `dest`'s folder when the file lies inside that
    /// folder (so an output folder can be moved or copied whole), absolute otherwise (so inputs
    /// elsewhere are still found when it is). Relative paths of `self` and `dest` itself are
    /// taken against the working directory.
    pub fn to_toml_for(&self, dest: &Path) -> Result<String, StudyError> {
        let folder = dest.parent().unwrap_or(Path::new(""));
        let absolute = |p: &Path| {
            std::path::absolute(if p.as_os_str().is_empty() {
                Path::new(".")
            } else {
                p
            })
        };
        let io = |e: std::io::Error| self.invalid("path", format!("cannot be made absolute: {e}"));
        let folder = absolute(folder).map_err(io)?;
        let mut out = self.clone();
        for p in out.paths_mut().filter(|p| !p.as_os_str().is_empty()) {
            let abs = absolute(p).map_err(io)?;
            *p = match abs.strip_prefix(&folder) {
                Ok(rel) => rel.to_path_buf(),
                Err(_) => abs,
            };
        }
        out.to_toml()
            .map_err(|e| self.invalid("(study)", format!("cannot be written as TOML: {e}")))
    }

    /// Every file the study names, with its key.
    pub fn files(&self) -> Vec<(&'static str, &Path)> {
        let mut files = vec![
            ("model.path", self.model.path.as_path()),
            ("grf.file", self.grf.file.as_path()),
        ];
        for (key, p) in [
            ("motion.ik", &self.motion.ik),
            ("motion.markers", &self.motion.markers),
            ("motion.ik_setup", &self.motion.ik_setup),
        ] {
            if let Some(p) = p {
                files.push((key, p.as_path()));
            }
        }
        files
    }

    /// Checks that every named file exists (after [`Study::resolve_paths`]).
    pub fn check_files_exist(&self) -> Result<(), StudyError> {
        for (key, file) in self.files() {
            if !file.is_file() {
                return Err(StudyError::MissingFile {
                    path: self.source.clone(),
                    key: key.to_string(),
                    file: file.to_path_buf(),
                });
            }
        }
        Ok(())
    }
}

/// The `bounds.rule` key: what the paper's "±25 % beyond the extremes" is a fraction of.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoundsRule {
    /// [min − m (max − min), max + m (max − min)]: every variable gets room in proportion to
    /// how much it moves, including one whose extremes are near zero.
    #[default]
    Range,
    /// [min − m |min|, max + m |max|], as the authors' code (`nicos1993/SprintingSimulations`):
    /// a variable whose extreme is near zero gets almost no room beyond it.
    Extremes,
}

/// [lo, hi] widened by the fraction `m` as `rule` says. `min` (in the variable's units) keeps a
/// variable the data hold constant from being fixed by its bounds: the range rule widens by at
/// least `m min` on each side, the extremes rule gives at least the span `min`, centred.
pub fn widened(lo: f64, hi: f64, m: f64, rule: BoundsRule, min: f64) -> ocp::Bounds {
    match rule {
        BoundsRule::Range => {
            let r = (hi - lo).max(min);
            ocp::Bounds::new(lo - m * r, hi + m * r)
        }
        BoundsRule::Extremes => {
            let (a, b) = (lo - m * lo.abs(), hi + m * hi.abs());
            let c = 0.5 * (lo + hi);
            ocp::Bounds::new(a.min(c - 0.5 * min), b.max(c + 0.5 * min))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example_path() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/haralabidis2022_stance.toml")
    }

    const MINIMAL: &str =
        "[model]\npath = \"m.osim\"\n[motion]\nik = \"ik.mot\"\n[grf]\nfile = \"g.mot\"\n";

    /// Each study reader refuses a file of another kind on its `kind` key, naming the file.
    #[test]
    fn a_study_of_another_kind_is_refused_on_its_kind_key() {
        let path = Path::new("/data/study.toml");
        assert!(StudyKind::Moco2dWalking
            .expect(StudyKind::Moco2dWalking, path, "the Moco study")
            .is_ok());
        let err = StudyKind::PredictiveFreeMoments
            .expect(StudyKind::MuscleDrivenTracking, path, "the tracking study")
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "`/data/study.toml`: `kind` = \"predictive-free-moments\" is not read by the tracking study"
        );
    }

    #[test]
    fn a_written_study_names_files_inside_its_folder_relatively_and_others_absolutely() {
        let cwd = std::env::current_dir().unwrap();
        let mut study = parse(MINIMAL).unwrap();
        // Relative to the working directory, as a command line gives them.
        study.model.path = PathBuf::from("out/run/model.osim");
        study.motion.ik = Some(PathBuf::from("out/run/data/ik.mot"));
        study.grf.file = PathBuf::from("/elsewhere/grf.mot");
        let text = study.to_toml_for(Path::new("out/run/study.toml")).unwrap();
        let back = Study::parse(&text, Path::new("s.toml")).unwrap();
        assert_eq!(back.model.path, PathBuf::from("model.osim"));
        assert_eq!(back.motion.ik, Some(PathBuf::from("data/ik.mot")));
        assert_eq!(back.grf.file, PathBuf::from("/elsewhere/grf.mot"));
        // A file outside the destination folder but given relatively: absolute, from the
        // working directory.
        study.model.path = PathBuf::from("inputs/model.osim");
        let text = study.to_toml_for(Path::new("out/run/study.toml")).unwrap();
        let back = Study::parse(&text, Path::new("s.toml")).unwrap();
        assert_eq!(back.model.path, cwd.join("inputs/model.osim"));
    }

    #[test]
    fn the_kind_key_is_read_alone_and_checked_by_the_stance_reader() {
        let dir = std::env::temp_dir().join(format!("sprint-kind-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("k.toml");
        std::fs::write(&file, "kind = \"moco-2d-walking\"\nmodel = \"x.osim\"\n").unwrap();
        assert_eq!(StudyKind::of_file(&file).unwrap(), StudyKind::Moco2dWalking);
        std::fs::write(&file, "name = \"no kind\"\n").unwrap();
        assert_eq!(
            StudyKind::of_file(&file).unwrap(),
            StudyKind::TorqueDrivenStance
        );
        std::fs::write(&file, "kind = \"walking\"\n").unwrap();
        let e = StudyKind::of_file(&file).unwrap_err().to_string();
        assert!(e.contains("line 1, column 8, key `kind`"), "{e}");
        assert!(
            e.contains(
                "expected one of `torque-driven-stance`, `moco-2d-walking`, `muscle-driven-tracking`"
            ),
            "{e}"
        );
        std::fs::write(&file, "kind = \"muscle-driven-tracking\"\n").unwrap();
        assert_eq!(
            StudyKind::of_file(&file).unwrap(),
            StudyKind::MuscleDrivenTracking
        );
        let e = parse(&format!("kind = \"moco-2d-walking\"\n{MINIMAL}"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`kind`"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    fn parse(text: &str) -> Result<Study, StudyError> {
        let study = Study::parse(text, Path::new("study.toml"))?;
        study.validate()?;
        Ok(study)
    }

    fn message(text: &str) -> String {
        parse(text).expect_err("should be rejected").to_string()
    }

    #[test]
    fn example_study_parses_validates_and_its_files_exist() {
        let study = Study::load(&example_path()).unwrap();
        assert_eq!(study.name, "haralabidis2022_stance");
        assert_eq!(study.window.time, TimeWindow::Auto);
        assert_eq!(study.window.foot, Foot::Right);
        assert_eq!(study.transcription.nodes, 100);
        assert_eq!(study.transcription.scheme, Scheme::Trapezoidal);
        assert_eq!(study.contact.spheres.len(), 12);
        assert_eq!(study.grf.right_prefixes, ["4_", "1_"]);
        // Resolved against examples/: they land in the shared data folder.
        for (key, file) in study.files() {
            assert!(file.is_absolute(), "{key} not resolved");
            let text = file.to_string_lossy();
            assert!(
                text.contains("shared/data/haralabidis2022_sprint"),
                "{key}: {text}"
            );
        }
        assert_eq!(study.ipopt["max_iter"], IpoptValue::Int(3000));
        assert_eq!(study.ipopt["tol"], IpoptValue::Num(1e-4));
    }

    #[test]
    fn example_initial_contact_values_are_the_authors_calibration() {
        let study = Study::load(&example_path()).unwrap();
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(
            "../../../shared/data/haralabidis2022_sprint/contact_parameters_simultaneous_calibration.json",
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        assert_eq!(study.contact.stiffness, json["stiffness"].as_f64());
        assert_eq!(study.contact.dissipation, json["dissipation"].as_f64());
    }

    /// The TOML block of the module doc, which documents every key and its default.
    fn module_doc_toml() -> String {
        let source = include_str!("study.rs");
        let start = source.find("//! ```toml\n").unwrap() + "//! ```toml\n".len();
        let end = start + source[start..].find("//! ```\n").unwrap();
        source[start..end]
            .lines()
            .map(|l| {
                l.strip_prefix("//!")
                    .unwrap_or(l)
                    .strip_prefix(' ')
                    .unwrap_or("")
            })
            .collect::<Vec<_>>()
            .join("\n")
    }

    #[test]
    fn module_doc_block_parses_and_shows_the_defaults() {
        let study = parse(&module_doc_toml()).unwrap();
        let defaults = Study::default();
        assert_eq!(study.name, "stance");
        assert_eq!(study.grf.right_prefixes, defaults.grf.right_prefixes);
        assert_eq!(study.grf.left_prefixes, defaults.grf.left_prefixes);
        assert_eq!(study.window, defaults.window);
        assert_eq!(study.transcription, defaults.transcription);
        assert_eq!(study.filter, defaults.filter);
        assert_eq!(study.weights, defaults.weights);
        assert_eq!(study.bounds, defaults.bounds);
        assert_eq!(study.contact, defaults.contact);
        assert_eq!(study.ipopt, defaults.ipopt);
    }

    #[test]
    fn omitted_keys_take_the_documented_defaults() {
        let study = parse(MINIMAL).unwrap();
        let defaults = Study::default();
        assert_eq!(study.window, defaults.window);
        assert_eq!(study.transcription, defaults.transcription);
        assert_eq!(study.filter.cutoff_hz, 20.0);
        assert_eq!(study.filter.order, 4);
        assert_eq!(study.bounds.state_margin, 0.25);
        assert_eq!(study.bounds.grf_max_n, 2500.0);
        assert_eq!(study.weights, defaults.weights);
        assert_eq!(study.contact, defaults.contact);
        assert!(study.ipopt.is_empty());
    }

    #[test]
    fn serialising_and_parsing_again_gives_the_same_study() {
        let mut study = parse(MINIMAL).unwrap();
        study.window.time = TimeWindow::Explicit { t0: 0.34, t1: 0.52 };
        study.contact.stiffness = Some(2.0e6);
        study
            .ipopt
            .insert("linear_solver".into(), IpoptValue::Str("mumps".into()));
        let text = study.to_toml().unwrap();
        let back = Study::parse(&text, Path::new("study.toml")).unwrap();
        assert_eq!(back, study);
    }

    #[test]
    fn unknown_keys_are_named() {
        let err = message(&format!("{MINIMAL}[transcription]\nnodez = 50\n"));
        assert!(err.contains("nodez"), "{err}");
        let err = message(&format!("{MINIMAL}[solver]\nx = 1\n"));
        assert!(err.contains("solver"), "{err}");
        let err = message(&format!("{MINIMAL}[contact.free]\nradius = true\n"));
        assert!(err.contains("radius"), "{err}");
    }

    #[test]
    fn bad_values_name_the_key_and_the_reason() {
        let cases = [
            (
                "[transcription]\nnodes = 1\n",
                "transcription.nodes",
                "must be >= 2",
            ),
            ("[window]\ntime = [0.5, 0.2]\n", "window.time", "t0 < t1"),
            (
                "[window]\nthreshold_n = -5.0\n",
                "window.threshold_n",
                "> 0",
            ),
            ("[filter]\norder = 3\n", "filter.order", "even"),
            ("[filter]\ncutoff_hz = 0.0\n", "filter.cutoff_hz", "> 0"),
            ("[weights]\ngrf = -1.0\n", "weights.grf", ">= 0"),
            ("[bounds]\ngrf_max_n = 0.0\n", "bounds.grf_max_n", "> 0"),
            (
                "[contact]\nstiffness = 5.0e4\n",
                "contact.stiffness",
                "outside its bounds [100000, 10000000]",
            ),
            (
                "[contact.free]\ndissipation_bounds = [2.0, 1.0]\n",
                "contact.free.dissipation_bounds",
                "lower <= upper",
            ),
            (
                "[contact.free]\nposition_box_m = [0.01, -0.01, 0.01]\n",
                "contact.free.position_box_m",
                "[1]",
            ),
            (
                "[contact]\nspheres = [\"r1\", \"r1\"]\n",
                "contact.spheres",
                "twice",
            ),
            (
                "[grf]\nleft_prefixes = [\"1_\"]\nright_prefixes = [\"1_\"]\n",
                "grf.left_prefixes",
                "repeats",
            ),
            ("[ipopt]\nmax_iter = 1.5\n", "ipopt.max_iter", "integer"),
            ("[ipopt]\ntol = -1.0\n", "ipopt.tol", "> 0"),
        ];
        for (extra, key, reason) in cases {
            // Later tables with the same name are rejected by TOML, so replace [grf] when needed.
            let text = if extra.starts_with("[grf]") {
                format!("[model]\npath = \"m.osim\"\n[motion]\nik = \"ik.mot\"\n{extra}file = \"g.mot\"\n")
            } else {
                format!("{MINIMAL}{extra}")
            };
            let err = message(&text);
            assert!(err.contains(&format!("`{key}`")), "{key}: {err}");
            assert!(err.contains(reason), "{key}: {err}");
            assert!(err.contains("study.toml"), "{key}: {err}");
        }
    }

    #[test]
    fn speed_scale_and_grf_axis_factors_are_checked() {
        let base =
            "[model]\npath = \"m.osim\"\n[motion]\nik = \"a.mot\"\n[grf]\nfile = \"g.mot\"\n";
        let ok = parse(&format!(
            "{base}[weights]\nspeed_error_scale = [10.0, 1.0]\ngrf_axis_factors = [1.0, 1.0, 5.0]\n"
        ))
        .unwrap();
        assert_eq!(ok.weights.speed_error_scale, Some([10.0, 1.0]));
        assert_eq!(ok.weights.grf_axis_factors, [1.0, 1.0, 5.0]);
        let err = message(&format!(
            "{base}[weights]\nspeed_error_scale = [0.0, 1.0]\n"
        ));
        assert!(err.contains("weights.speed_error_scale"), "{err}");
        let err = message(&format!(
            "{base}[weights]\ngrf_axis_factors = [1.0, -1.0, 1.0]\n"
        ));
        assert!(err.contains("weights.grf_axis_factors"), "{err}");
        let err = message(&format!("{base}[ipopt]\nblas_threads = 0\n"));
        assert!(err.contains("ipopt.blas_threads"), "{err}");
    }

    #[test]
    fn motion_source_must_be_ik_or_markers_with_setup() {
        let base = "[model]\npath = \"m.osim\"\n[grf]\nfile = \"g.mot\"\n";
        let err = message(base);
        assert!(err.contains("`motion`"), "{err}");
        let err = message(&format!("{base}[motion]\nmarkers = \"t.trc\"\n"));
        assert!(err.contains("`motion.ik_setup`"), "{err}");
        let err = message(&format!(
            "{base}[motion]\nik = \"a.mot\"\nmarkers = \"t.trc\"\n"
        ));
        assert!(err.contains("`motion.ik`"), "{err}");
        assert!(parse(&format!(
            "{base}[motion]\nmarkers = \"t.trc\"\nik_setup = \"s.xml\"\n"
        ))
        .is_ok());
        let err = message("[motion]\nik = \"a.mot\"\n[grf]\nfile = \"g.mot\"\n");
        assert!(err.contains("`model.path` is required"), "{err}");
    }

    #[test]
    fn time_window_accepts_auto_or_a_pair_only() {
        let study = parse(&format!(
            "{MINIMAL}[window]\ntime = [0.34, 0.52]\nfoot = \"left\"\n"
        ))
        .unwrap();
        assert_eq!(
            study.window.time,
            TimeWindow::Explicit { t0: 0.34, t1: 0.52 }
        );
        assert_eq!(study.window.foot.suffix(), "_l");
        for bad in ["\"sometimes\"", "[0.1]", "[0.1, 0.2, 0.3]"] {
            let err = message(&format!("{MINIMAL}[window]\ntime = {bad}\n"));
            assert!(err.contains("auto"), "{bad}: {err}");
        }
        let err = message(&format!("{MINIMAL}[window]\nfoot = \"middle\"\n"));
        assert!(err.contains("middle"), "{err}");
    }

    #[test]
    fn paths_are_relative_to_the_toml_folder_and_must_exist() {
        let dir = std::env::temp_dir().join(format!("sprint_study_test_{}", std::process::id()));
        std::fs::create_dir_all(dir.join("data")).unwrap();
        for f in ["m.osim", "ik.mot"] {
            std::fs::write(dir.join("data").join(f), "x").unwrap();
        }
        let toml_path = dir.join("s.toml");
        let text = "[model]\npath = \"data/m.osim\"\n[motion]\nik = \"data/ik.mot\"\n[grf]\nfile = \"data/g.mot\"\n";
        std::fs::write(&toml_path, text).unwrap();
        let err = Study::load(&toml_path).unwrap_err();
        match &err {
            StudyError::MissingFile { key, file, .. } => {
                assert_eq!(key, "grf.file");
                assert_eq!(file, &dir.join("data/g.mot"));
            }
            other => panic!("unexpected {other}"),
        }
        std::fs::write(dir.join("data/g.mot"), "x").unwrap();
        let study = Study::load(&toml_path).unwrap();
        assert_eq!(study.model.path, dir.join("data/m.osim"));
        assert_eq!(study.name, "s");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// `blas_threads` is the process's: read by [`blas_threads`], never handed to IPOPT (which
    /// would reject it as an unknown option).
    #[test]
    fn blas_threads_is_read_for_the_process_and_not_passed_to_ipopt() {
        let mut options = BTreeMap::new();
        options.insert("blas_threads".to_string(), IpoptValue::Int(1));
        options.insert("tol".to_string(), IpoptValue::Num(1e-4));
        assert_eq!(blas_threads(&options), Some(1));
        let mut s = ocp::IpoptSettings::default();
        apply_ipopt_options(&mut s, &options);
        assert_eq!(s.get("blas_threads"), None);
        assert_eq!(s.get("tol"), Some(&IpoptValue::Num(1e-4)));
        assert_eq!(blas_threads(&BTreeMap::new()), None);
    }
}
