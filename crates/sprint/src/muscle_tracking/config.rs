//! The study file of the 2022 paper's muscle-driven tracking (`kind = "muscle-driven-tracking"`).
//! Every table and key is optional except `model.path`, `motion.ik`, `grf.file` and
//! `contact.parameters`; unknown keys are errors naming file, line and column. Relative paths are
//! relative to the file's folder. `examples/haralabidis2022_tracking.toml` sets every value the
//! paper states and says where each value it leaves out comes from.
//!
//! ```toml
//! kind = "muscle-driven-tracking"
//! name = "tracking"
//! [model]       path = "model.osim"
//! [motion]      ik = "trial_ik.mot"
//! [grf]         file = "grf.mot", right_prefixes = ["4_"], left_prefixes = ["2_"]
//! [window]      time = [0.328, 0.764]        # or "auto" (one stance of `foot`)
//! [transcription] intervals = 150, degree = 3  # flipped Legendre–Gauss–Radau
//!               hessian = "limited-memory"   # or "exact"; limited_memory_iterations = 0,
//!               hand_over_infeasibility = 0.0, hand_over = "warm"  # or "restart"
//! [filter]      cutoff_hz = 20.0, order = 4
//! [muscles]     max_isometric_force_scale = 2.0, max_contraction_velocity = 12.0, ...
//!               polynomials = "fit.json"     # absent: fitted over the motion's range
//! [actuators]   reserve_max_nm = 10.0, mtp_reserve_max_nm = 40.0, upper_limb_max_nm = 100.0
//! [springs]     mtp_stiffness_nm_per_rad = 65.0, mtp_damping_nms_per_rad = 0.0
//! [drag]        enabled = true, drag_coefficient = 0.9, height_m = 1.79, ...
//! [contact]     parameters = "calibration.json", spheres = [...], floor_height_m = 0.0,
//!               fit_floor_heights = true, friction coefficients, transition_velocity,
//!               grf_controls = "sphere"      # or "foot"
//! [weights]     kinematics = 0.1, grf = 0.05, moments = 0.01, effort = 0.01,
//!               reserves = 0.001, accelerations = 0.001, muscle_rates = 0.001
//! [normalisation] range_fraction = 0.1, pelvis_tx_m = 0.01
//! [bounds]      state_margin = 0.25, rule = "range" (or "extremes"), grf_max_n = 2500.0
//! [guess]       activation = 0.1
//! [ipopt]       tol = 1e-3, ...
//! ```

use crate::study::{load_study, resolve_relative, study_folder, StudyFile};
pub use crate::study::{BoundsRule, GrfControlsKey};
use crate::study::{
    FilterSection, GrfSection, IpoptValue, ModelSection, MotionSection, Scheme, Study, StudyError,
    StudyKind, TimeWindow, TranscriptionSection, WindowSection,
};
use model::muscle::DeGrooteSettings;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MuscleTrackingStudy {
    pub kind: StudyKind,
    pub name: String,
    pub model: ModelSection,
    pub motion: MotionSection,
    pub grf: GrfSection,
    pub window: WindowSection,
    pub transcription: Transcription2022,
    pub filter: FilterSection,
    pub muscles: MuscleSection,
    pub actuators: ActuatorSection,
    pub springs: SpringSection,
    pub drag: DragSection,
    pub contact: Contact2022,
    pub weights: Weights2022,
    pub normalisation: NormalisationSection,
    pub bounds: Bounds2022,
    pub guess: GuessSection,
    pub ipopt: BTreeMap<String, IpoptValue>,
    #[serde(skip)]
    pub source: PathBuf,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Transcription2022 {
    /// Mesh intervals (the paper: 150).
    pub intervals: usize,
    /// Collocation points per interval (the paper: 3).
    pub degree: usize,
    /// `"limited-memory"` (IPOPT's quasi-Newton update, the paper's and the default) or
    /// `"exact"` (the exact Hessian of the Lagrangian, `ocp::HessianMode`).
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

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MuscleSection {
    /// Curve constants: the authors' `DeGroote2016` or OpenSim's.
    pub constants: model::muscle::CurveConstants,
    /// kT (absent: the constants' default, 35 for De Groote 2016).
    pub tendon_stiffness: Option<f64>,
    /// v_max in optimal fibre lengths per second (the authors: 12).
    pub max_contraction_velocity: f64,
    /// Multiplier of every F_max (the authors: 2).
    pub max_isometric_force_scale: f64,
    /// Fibre damping d of d·ṽM (the authors: 0.01).
    pub fiber_damping: f64,
    /// τa, τd of eq. 1.7–1.8 (s).
    pub activation_time_constant: f64,
    pub deactivation_time_constant: f64,
    /// Fitted polynomials (`sprintsim muscles fit`); absent: fitted at load over the motion.
    pub polynomials: Option<PathBuf>,
    /// Fit samples and range widening (fraction of each coordinate's span) when fitting.
    pub fit_samples: usize,
    pub fit_margin: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActuatorSection {
    /// Reserve bounds (N·m) on every muscle-actuated coordinate, and at the MTPs.
    pub reserve_max_nm: f64,
    pub mtp_reserve_max_nm: f64,
    /// Coordinates driven by ideal joint actuators instead of muscles (the 14 upper-limb ones).
    pub upper_limb: Vec<String>,
    /// Their bound (N·m).
    pub upper_limb_max_nm: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpringSection {
    pub coordinates: Vec<String>,
    pub mtp_stiffness_nm_per_rad: f64,
    pub mtp_damping_nms_per_rad: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DragSection {
    pub enabled: bool,
    pub drag_coefficient: f64,
    /// Athlete height (m) for Samozino's frontal area; the mass is the model's.
    pub height_m: f64,
    pub pressure_mmhg: f64,
    pub temperature_celsius: f64,
    pub wind_speed_m_per_s: f64,
    /// The body the drag point is fixed in (the CoM of the first frame).
    pub body: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Contact2022 {
    /// The calibrated centres (right foot; the left mirrors z), stiffness and dissipation.
    pub parameters: PathBuf,
    pub spheres: Vec<String>,
    /// The floor under both feet (m), or the centre of the ±5 cm search of `fit_floor_heights`.
    pub floor_height_m: f64,
    /// Fit each foot's floor height to its measured vertical force at the measured kinematics
    /// ([`msk::FootContact::fit_floor_heights`]) instead of using `floor_height_m` for both.
    pub fit_floor_heights: bool,
    pub static_friction: f64,
    pub dynamic_friction: f64,
    pub viscous_friction: f64,
    pub transition_velocity: f64,
    /// `"sphere"` (eq. 1.5 applies a GRF control per sphere, the paper's `Ext(u_GRF)`) or
    /// `"foot"` (eq. 1.5 applies the contact model's forces; a GRF control per foot).
    pub grf_controls: GrfControlsKey,
}

/// w1…w7 of eq. 2–4 (w8, the final-time weight, belongs to the predictive simulations).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Weights2022 {
    pub kinematics: f64,
    pub grf: f64,
    pub moments: f64,
    pub effort: f64,
    pub reserves: f64,
    pub accelerations: f64,
    pub muscle_rates: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NormalisationSection {
    /// Tracking errors and u_v̇ divided by this fraction of the variable's experimental range.
    pub range_fraction: f64,
    /// The anterior–posterior pelvis translation's error divided by this (m).
    pub pelvis_tx_m: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Bounds2022 {
    /// q, v, u_v̇ within the splined data's extremes widened by this fraction (of what,
    /// `rule` says).
    pub state_margin: f64,
    /// How `state_margin` widens the extremes.
    pub rule: BoundsRule,
    pub grf_max_n: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuessSection {
    /// Activation guess; F̃T is guessed from the Hill equilibrium at it.
    pub activation: f64,
    /// u_GRF guess: `"zero"` (the paper) or `"measured"` (the filtered plate forces).
    pub grf: GrfGuess,
    /// The output folder of a finished run of this study (same name and variables, any mesh):
    /// its states and controls are the guess, instead of the data (a solve on a coarse mesh
    /// as the start of a finer one).
    pub solution: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GrfGuess {
    #[default]
    Zero,
    Measured,
}

impl Default for MuscleTrackingStudy {
    fn default() -> Self {
        Self {
            kind: StudyKind::MuscleDrivenTracking,
            name: String::new(),
            model: ModelSection::default(),
            motion: MotionSection::default(),
            grf: GrfSection::default(),
            window: WindowSection::default(),
            transcription: Transcription2022::default(),
            filter: FilterSection::default(),
            muscles: MuscleSection::default(),
            actuators: ActuatorSection::default(),
            springs: SpringSection::default(),
            drag: DragSection::default(),
            contact: Contact2022::default(),
            weights: Weights2022::default(),
            normalisation: NormalisationSection::default(),
            bounds: Bounds2022::default(),
            guess: GuessSection::default(),
            ipopt: BTreeMap::new(),
            source: PathBuf::new(),
        }
    }
}

impl Default for Transcription2022 {
    fn default() -> Self {
        Self {
            intervals: 150,
            degree: 3,
            hessian: ocp::HessianMode::LimitedMemory,
            limited_memory_iterations: 0,
            hand_over_infeasibility: 0.0,
            hand_over: ocp::HandOver::Warm,
        }
    }
}

impl Default for MuscleSection {
    fn default() -> Self {
        let d = DeGrooteSettings::haralabidis2022();
        Self {
            constants: d.constants,
            tendon_stiffness: d.tendon_stiffness,
            max_contraction_velocity: d.max_contraction_velocity,
            max_isometric_force_scale: d.max_isometric_force_scale,
            fiber_damping: d.fiber_damping,
            activation_time_constant: d.activation_time_constant,
            deactivation_time_constant: d.deactivation_time_constant,
            polynomials: None,
            fit_samples: 1500,
            fit_margin: 0.1,
        }
    }
}

/// The 14 upper-limb coordinates of the sprint model.
pub const UPPER_LIMB: [&str; 14] = [
    "arm_flex_r",
    "arm_add_r",
    "arm_rot_r",
    "elbow_flex_r",
    "pro_sup_r",
    "wrist_flex_r",
    "wrist_dev_r",
    "arm_flex_l",
    "arm_add_l",
    "arm_rot_l",
    "elbow_flex_l",
    "pro_sup_l",
    "wrist_flex_l",
    "wrist_dev_l",
];

impl Default for ActuatorSection {
    fn default() -> Self {
        Self {
            reserve_max_nm: 10.0,
            mtp_reserve_max_nm: 40.0,
            upper_limb: UPPER_LIMB.iter().map(|s| s.to_string()).collect(),
            upper_limb_max_nm: 100.0,
        }
    }
}

impl Default for SpringSection {
    fn default() -> Self {
        Self {
            coordinates: vec!["mtp_angle_r".into(), "mtp_angle_l".into()],
            mtp_stiffness_nm_per_rad: 65.0,
            mtp_damping_nms_per_rad: 0.0,
        }
    }
}

impl Default for DragSection {
    fn default() -> Self {
        Self {
            enabled: true,
            drag_coefficient: model::elements::SPRINTER_DRAG_COEFFICIENT,
            height_m: 1.79,
            pressure_mmhg: 760.0,
            temperature_celsius: 20.0,
            wind_speed_m_per_s: 0.0,
            body: "pelvis".into(),
        }
    }
}

impl Default for Contact2022 {
    fn default() -> Self {
        Self {
            parameters: PathBuf::new(),
            spheres: Vec::new(),
            floor_height_m: 0.0,
            fit_floor_heights: false,
            static_friction: 0.95,
            dynamic_friction: 0.3,
            viscous_friction: 0.3,
            transition_velocity: 0.001,
            grf_controls: GrfControlsKey::Sphere,
        }
    }
}

impl Default for Weights2022 {
    fn default() -> Self {
        Self {
            kinematics: 0.1,
            grf: 0.05,
            moments: 0.01,
            effort: 0.01,
            reserves: 0.001,
            accelerations: 0.001,
            muscle_rates: 0.001,
        }
    }
}

impl Default for NormalisationSection {
    fn default() -> Self {
        Self {
            range_fraction: 0.1,
            pelvis_tx_m: 0.01,
        }
    }
}

impl Default for Bounds2022 {
    fn default() -> Self {
        Self {
            state_margin: 0.25,
            rule: BoundsRule::Range,
            grf_max_n: 2500.0,
        }
    }
}

impl Default for GuessSection {
    fn default() -> Self {
        Self {
            activation: 0.1,
            grf: GrfGuess::Zero,
            solution: None,
        }
    }
}

impl MuscleSection {
    pub fn settings(&self) -> DeGrooteSettings {
        DeGrooteSettings {
            constants: self.constants,
            tendon_stiffness: self.tendon_stiffness,
            max_contraction_velocity: self.max_contraction_velocity,
            max_isometric_force_scale: self.max_isometric_force_scale,
            fiber_damping: self.fiber_damping,
            activation_time_constant: self.activation_time_constant,
            deactivation_time_constant: self.deactivation_time_constant,
        }
    }
}

impl MuscleTrackingStudy {
    /// Reads, resolves paths, validates and checks that every named file exists.
    pub fn load(path: &Path) -> Result<Self, StudyError> {
        let mut s = load_study(path, |s: &mut Self| (&mut s.source, &mut s.name))?;
        resolve_relative(s.paths_mut(), study_folder(path));
        s.validate()?;
        let run_files: Vec<PathBuf> = s
            .guess
            .solution
            .iter()
            .flat_map(|dir| ["states", "controls"].map(|f| dir.join(format!("{}_{f}.sto", s.name))))
            .collect();
        for (key, file) in s
            .files()
            .into_iter()
            .chain(run_files.iter().map(|f| ("guess.solution", f.as_path())))
        {
            if !file.is_file() {
                return Err(StudyError::MissingFile {
                    path: s.source.clone(),
                    key: key.to_string(),
                    file: file.to_path_buf(),
                });
            }
        }
        Ok(s)
    }

    fn paths_mut(&mut self) -> impl Iterator<Item = &mut PathBuf> {
        crate::study::study_paths(
            [
                &mut self.model.path,
                &mut self.grf.file,
                &mut self.contact.parameters,
            ],
            [
                &mut self.motion.ik,
                &mut self.muscles.polynomials,
                &mut self.guess.solution,
            ],
        )
    }

    fn files(&self) -> Vec<(&'static str, &Path)> {
        let mut f = vec![
            ("model.path", self.model.path.as_path()),
            ("grf.file", self.grf.file.as_path()),
            ("contact.parameters", self.contact.parameters.as_path()),
        ];
        if let Some(ik) = &self.motion.ik {
            f.push(("motion.ik", ik));
        }
        if let Some(p) = &self.muscles.polynomials {
            f.push(("muscles.polynomials", p));
        }
        f
    }

    pub fn validate(&self) -> Result<(), StudyError> {
        self.kind.expect(
            StudyKind::MuscleDrivenTracking,
            &self.source,
            "the muscle-driven tracking study",
        )?;
        for (key, p) in [
            ("model.path", &self.model.path),
            ("grf.file", &self.grf.file),
            ("contact.parameters", &self.contact.parameters),
        ] {
            if p.as_os_str().is_empty() {
                return Err(self.invalid(key, "is required"));
            }
        }
        if self.motion.ik.is_none() || self.motion.markers.is_some() {
            return Err(self.invalid("motion.ik", "is required (marker input is not read here)"));
        }
        if self.transcription.intervals == 0 || !(1..=9).contains(&self.transcription.degree) {
            return Err(self.invalid("transcription", "needs intervals ≥ 1 and degree in 1..=9"));
        }
        self.muscles
            .settings()
            .validate()
            .map_err(|e| self.invalid("muscles", e.to_string()))?;
        let positive = [
            ("actuators.reserve_max_nm", self.actuators.reserve_max_nm),
            (
                "actuators.mtp_reserve_max_nm",
                self.actuators.mtp_reserve_max_nm,
            ),
            (
                "actuators.upper_limb_max_nm",
                self.actuators.upper_limb_max_nm,
            ),
            (
                "normalisation.range_fraction",
                self.normalisation.range_fraction,
            ),
            ("normalisation.pelvis_tx_m", self.normalisation.pelvis_tx_m),
            ("bounds.grf_max_n", self.bounds.grf_max_n),
            ("filter.cutoff_hz", self.filter.cutoff_hz),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(self.invalid(key, format!("= {v} must be finite and > 0")));
            }
        }
        let w = &self.weights;
        for (key, v) in [
            ("weights.kinematics", w.kinematics),
            ("weights.grf", w.grf),
            ("weights.moments", w.moments),
            ("weights.effort", w.effort),
            ("weights.reserves", w.reserves),
            ("weights.accelerations", w.accelerations),
            ("weights.muscle_rates", w.muscle_rates),
            ("bounds.state_margin", self.bounds.state_margin),
            (
                "springs.mtp_stiffness_nm_per_rad",
                self.springs.mtp_stiffness_nm_per_rad,
            ),
            (
                "springs.mtp_damping_nms_per_rad",
                self.springs.mtp_damping_nms_per_rad,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(self.invalid(key, format!("= {v} must be finite and ≥ 0")));
            }
        }
        crate::study::check_ipopt_options(&self.ipopt)
            .map_err(|(key, reason)| self.invalid(&key, reason))?;
        if !(0.0..=1.0).contains(&self.guess.activation) {
            return Err(self.invalid("guess.activation", "must be in [0, 1]"));
        }
        if self.filter.order == 0 || !self.filter.order.is_multiple_of(2) {
            return Err(self.invalid(
                "filter.order",
                "must be even and ≥ 2 (forward and backward)",
            ));
        }
        Ok(())
    }

    /// The torque-driven study description the data preparation ([`crate::tracking::Experiment`])
    /// reads: same model, motion, plates, window, filter and spheres, collocation grid of this
    /// problem.
    pub fn data_study(&self) -> Study {
        let mut s = Study {
            name: self.name.clone(),
            model: self.model.clone(),
            motion: self.motion.clone(),
            grf: self.grf.clone(),
            window: self.window.clone(),
            transcription: TranscriptionSection {
                nodes: self.transcription.intervals + 1,
                scheme: Scheme::LegendreGaussRadau,
                degree: self.transcription.degree,
                ..TranscriptionSection::default()
            },
            filter: self.filter.clone(),
            source: self.source.clone(),
            ..Study::default()
        };
        s.contact.spheres = self.contact.spheres.clone();
        s.contact.floor_height_m = Some(self.contact.floor_height_m);
        s.contact.static_friction = Some(self.contact.static_friction);
        s.contact.dynamic_friction = Some(self.contact.dynamic_friction);
        s.contact.viscous_friction = Some(self.contact.viscous_friction);
        s.contact.transition_velocity = Some(self.contact.transition_velocity);
        s.bounds.state_margin = self.bounds.state_margin;
        if let TimeWindow::Explicit { .. } = s.window.time {
            s.window.threshold_n = self.window.threshold_n;
        }
        s
    }
}

impl StudyFile for MuscleTrackingStudy {
    fn source(&self) -> &Path {
        &self.source
    }
}
