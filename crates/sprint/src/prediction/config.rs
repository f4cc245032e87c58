//! The study file of the 2022 paper's predictive simulations (`kind =
//! "predictive-free-moments"`, `examples/haralabidis2022_study.toml`): the tracking study it
//! starts from and the prediction's weights, normalisation and bounds (eq. 5–12).
//!
//! ```toml
//! kind = "predictive-free-moments"
//! tracking = "haralabidis2022_tracking.toml"   # relative to this file
//! hessian = "limited-memory"                    # or "exact" (from the first iteration)
//! [weights]        # W of eq. 8–12
//! time = 50.0, moments = 0.1, effort = 0.01, reserves = 1.0, accelerations = 0.0001, muscle_rates = 0.1
//! [normalisation]  moment_range_fraction = 0.02   # of each moment's range in the tracking solution
//! [final_time]     min_fraction = 0.95            # t_f ∈ [0.95, 1] × the tracking duration
//! [final_state]    joint_angle_tolerance_deg = 10.0   # eq. 7
//! [ipopt]          # as the tracking study's [ipopt]; these keys override them
//! ```

use crate::study::{check_ipopt_options, StudyError, StudyKind};
use crate::study::{load_study, resolve_relative, study_folder, StudyFile};
use ocp::IpoptValue;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictionStudy {
    pub kind: StudyKind,
    pub name: String,
    /// The muscle-driven tracking study the predictions start from.
    pub tracking: PathBuf,
    pub weights: PredictionWeights,
    pub normalisation: PredictionNormalisation,
    pub final_time: FinalTimeSection,
    pub final_state: FinalStateSection,
    /// The predictions' second derivatives: `"limited-memory"` (the paper's, the default) or
    /// `"exact"` from the first iteration (e.g. to go on from a nearly converged prediction
    /// with `sprintsim predict --guess`). The tracking study's limited-memory phase and
    /// hand-over are not inherited: restarted from a prediction's stalled limited-memory
    /// iterate, the exact Hessian wanders.
    pub hessian: ocp::HessianMode,
    pub ipopt: BTreeMap<String, IpoptValue>,
    #[serde(skip)]
    pub source: PathBuf,
}

/// W1…W6 of eq. 9–12.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictionWeights {
    pub time: f64,
    pub moments: f64,
    pub effort: f64,
    pub reserves: f64,
    pub accelerations: f64,
    pub muscle_rates: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictionNormalisation {
    /// Moment errors divided by this fraction of each moment's range in the tracking solution.
    pub moment_range_fraction: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FinalTimeSection {
    /// Lower bound of the duration as a fraction of the tracking's (the upper is 1).
    pub min_fraction: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FinalStateSection {
    /// Eq. 7: the final relative joint angles within ± this of the tracking solution's.
    pub joint_angle_tolerance_deg: f64,
}

impl Default for PredictionStudy {
    fn default() -> Self {
        Self {
            kind: StudyKind::PredictiveFreeMoments,
            name: String::new(),
            tracking: PathBuf::new(),
            weights: PredictionWeights::default(),
            normalisation: PredictionNormalisation::default(),
            final_time: FinalTimeSection::default(),
            final_state: FinalStateSection::default(),
            hessian: ocp::HessianMode::LimitedMemory,
            ipopt: BTreeMap::new(),
            source: PathBuf::new(),
        }
    }
}

impl Default for PredictionWeights {
    /// W = [50 0.1 0.01 1 0.0001 0.1] (the paper).
    fn default() -> Self {
        Self {
            time: 50.0,
            moments: 0.1,
            effort: 0.01,
            reserves: 1.0,
            accelerations: 0.0001,
            muscle_rates: 0.1,
        }
    }
}

impl PredictionWeights {
    /// W3…W6 for the effort and control goals shared with the tracking.
    pub fn control_weights(&self) -> crate::muscle_tracking::ControlWeights {
        crate::muscle_tracking::ControlWeights {
            effort: self.effort,
            reserves: self.reserves,
            accelerations: self.accelerations,
            muscle_rates: self.muscle_rates,
        }
    }
}

impl Default for PredictionNormalisation {
    fn default() -> Self {
        Self {
            moment_range_fraction: 0.02,
        }
    }
}

impl Default for FinalTimeSection {
    fn default() -> Self {
        Self { min_fraction: 0.95 }
    }
}

impl Default for FinalStateSection {
    fn default() -> Self {
        Self {
            joint_angle_tolerance_deg: 10.0,
        }
    }
}

impl PredictionStudy {
    /// Reads, resolves `tracking` against the file's folder and validates.
    pub fn load(path: &Path) -> Result<Self, StudyError> {
        let mut s = load_study(path, |s: &mut Self| (&mut s.source, &mut s.name))?;
        resolve_relative(std::iter::once(&mut s.tracking), study_folder(path));
        s.validate()?;
        if !s.tracking.is_file() {
            return Err(StudyError::MissingFile {
                path: s.source.clone(),
                key: "tracking".into(),
                file: s.tracking.clone(),
            });
        }
        Ok(s)
    }

    /// The tracking study the predictions start from.
    pub fn tracking_study(
        &self,
    ) -> Result<crate::muscle_tracking::MuscleTrackingStudy, StudyError> {
        crate::muscle_tracking::MuscleTrackingStudy::load(&self.tracking)
    }

    pub fn validate(&self) -> Result<(), StudyError> {
        self.kind.expect(
            StudyKind::PredictiveFreeMoments,
            &self.source,
            "the predictive study (\"predictive-free-moments\")",
        )?;
        if self.tracking.as_os_str().is_empty() {
            return Err(self.invalid("tracking", "is required (the tracking study file)"));
        }
        let w = &self.weights;
        for (key, v) in [
            ("weights.time", w.time),
            ("weights.moments", w.moments),
            ("weights.effort", w.effort),
            ("weights.reserves", w.reserves),
            ("weights.accelerations", w.accelerations),
            ("weights.muscle_rates", w.muscle_rates),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(self.invalid(key, format!("= {v} must be finite and ≥ 0")));
            }
        }
        let f = self.normalisation.moment_range_fraction;
        if !(f.is_finite() && f > 0.0) {
            return Err(self.invalid(
                "normalisation.moment_range_fraction",
                format!("= {f} must be > 0"),
            ));
        }
        let m = self.final_time.min_fraction;
        if !(m > 0.0 && m <= 1.0) {
            return Err(self.invalid(
                "final_time.min_fraction",
                format!("= {m} must be in (0, 1]"),
            ));
        }
        let tol = self.final_state.joint_angle_tolerance_deg;
        if !(tol.is_finite() && tol >= 0.0) {
            return Err(self.invalid(
                "final_state.joint_angle_tolerance_deg",
                format!("= {tol} must be finite and ≥ 0"),
            ));
        }
        check_ipopt_options(&self.ipopt).map_err(|(key, reason)| self.invalid(&key, reason))?;
        Ok(())
    }
}

impl StudyFile for PredictionStudy {
    fn source(&self) -> &Path {
        &self.source
    }
}
