//! The 2022 paper's muscle-driven data tracking of two sprint steps (`kind =
//! "muscle-driven-tracking"`; `sprintsim track examples/haralabidis2022_tracking.toml`), built
//! on the musculoskeletal problem layer ([`msk`]).
//!
//! [`prepare`] reads and checks every input: the kinematics, plates, window, filter and splines
//! of [`Experiment`] on the flipped-Radau grid; the experimental net moments by inverse dynamics
//! ([`data::inverse_dynamics_moments`]); the muscles (De Groote, polynomial geometry fitted over
//! the window's range of motion or read from a file), 17 reserves, 14 upper-limb actuators, the
//! MTP springs, the calibrated contact spheres and air drag, with no pelvis actuators. The
//! objective is eq. 1–4 with the paper's normalisations, each goal a file of [`msk::goals`].
//! [`run_muscle_tracking`] solves it with IPOPT and writes OpenSim tables, `summary.json` (with
//! the `rmsd` object of the paper's Results and the constraint violation by group) and figures
//! like the paper's supplementary Figures S1–S3.

pub mod config;
mod data;
mod saved_run;

pub use crate::study::widened;
pub use config::{BoundsRule, MuscleTrackingStudy};

pub use saved_run::{controls_at_nodes, read_saved_run, SavedRun};

use crate::plot::{spans_above, Figure, Series, Span};
use crate::study::{Foot, IpoptValue};
use crate::tracking::{
    solve_study, Experiment, SolveSetup, SolverSummary, StudyProgress, TrackingError,
};
use model::contact::CalibratedContactParameters;
use model::elements::{
    air_density, samozino_frontal_area, ActuatorRole, AirDrag, CoordinateActuator, RotationalSpring,
};
use model::muscle::degroote_muscles;
use model::path::polynomial::{
    fit_polynomials, ranges_covering_motion, PolynomialFitSettings, PolynomialSet,
};
use model::path::{MusclePaths, PathOptions};
use msk::contact::{FloorFit, MeasuredFrame};
use msk::goals::{
    activation_effort, control_minimisation, coordinate_tracking, grf_tracking,
    net_moment_tracking, TrackedCoordinate, TrackedGrf, TrackedMoment,
};
use msk::{BoundsRules, MskModel, MskProblem, PathGroup, Reference};
use ocp::{Bounds, FinalTime, Guess, IpoptSettings, OcpError, OcpSettings, Solution};
use serde::Serialize;
use spatial::Vec3;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// Everything the solve needs, checked.
pub struct Prepared {
    pub exp: Experiment,
    pub problem: MskProblem,
    pub guess: Guess,
    /// τ_ID per target time (rows) and coordinate.
    pub id_moments: Vec<Vec<f64>>,
    /// Coordinates whose net moments are tracked (all but the pelvis and the MTPs: 29).
    pub tracked_moments: Vec<usize>,
    pub polynomials: PolynomialSet,
    /// Each foot's fitted floor (`contact.fit_floor_heights`), in the order of `exp.feet`.
    pub floor_fit: Option<FloorFit>,
}

/// RMSDs of the paper's Results (`summary.json` `rmsd`).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Rmsd {
    pub pelvis_angles_deg: f64,
    pub pelvis_translations_cm: f64,
    pub joint_angles_deg: f64,
    pub grf_ap_bw_right: f64,
    pub grf_ap_bw_left: f64,
    pub grf_vertical_bw_right: f64,
    pub grf_vertical_bw_left: f64,
    pub grf_ml_bw_right: f64,
    pub grf_ml_bw_left: f64,
    pub tracked_moments_nm: f64,
    pub lower_limb_moments_nm: f64,
}

/// What the run returns (and `summary.json` holds).
#[derive(Clone, Debug, Serialize)]
pub struct MuscleTrackingOutcome {
    pub name: String,
    pub converged: bool,
    pub window: (f64, f64),
    pub rmsd: Rmsd,
    pub solver: SolverSummary,
    /// Largest violation of each path-constraint group over the interval starts (SI units of
    /// the rows: N·m or N for the skeletal dynamics, normalised force for the Hill rows, s⁻¹ for
    /// the activation rows, N for the GRF consistency).
    pub constraint_violation: BTreeMap<String, f64>,
    /// The pelvis rows of the skeletal dynamics (no actuators there): their largest value, the
    /// force or moment the ground would have to be helped with (N, N·m).
    pub pelvis_residual_max: BTreeMap<String, f64>,
    /// The pelvis rows of the data's own inverse dynamics (filtered kinematics and plate
    /// forces, N or N·m): how far the measurement is from a motion the ground alone could
    /// produce, which bounds how closely a solution without pelvis actuators can track both
    /// the kinematics and the GRF.
    pub data_pelvis_residuals: BTreeMap<String, PeakRms>,
    /// Each goal's weighted value.
    pub goals: BTreeMap<String, f64>,
    pub polynomial_fit: PolynomialFitSummary,
    pub floor: FloorSummary,
    #[serde(skip)]
    pub files: Vec<PathBuf>,
}

/// Peak |value| and RMS of a signal, the RMS weighted by time as the residuals' are (the
/// collocation times are uneven).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PeakRms {
    pub peak: f64,
    pub rms: f64,
}

impl PeakRms {
    fn of(time: &[f64], values: &[f64]) -> Self {
        Self {
            peak: values.iter().fold(0.0, |m: f64, v| m.max(v.abs())),
            rms: crate::residuals::rms(time, values),
        }
    }
}

/// The floor under each foot (`summary.json` `floor`): its height (m) and, when fitted, the RMS
/// vertical-force error of the fixed spheres at the measured kinematics there (BW).
#[derive(Clone, Debug, Default, Serialize)]
pub struct FloorSummary {
    pub fitted: bool,
    /// Feet without stance in the window, whose floor stays at `contact.floor_height_m`.
    pub not_fitted: Vec<String>,
    pub heights_m: BTreeMap<String, f64>,
    pub rms_vertical_error_bw: BTreeMap<String, f64>,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct PolynomialFitSummary {
    pub muscles: usize,
    pub unconverged: Vec<String>,
    pub max_rms_length_error_mm: f64,
    pub max_rms_moment_arm_error_mm: f64,
}

impl Rmsd {
    /// The 2022 paper's Results (the angles and translations as the upper bounds it states).
    pub const PAPER_2022: Rmsd = Rmsd {
        pelvis_angles_deg: 1.0,
        pelvis_translations_cm: 0.3,
        joint_angles_deg: 1.0,
        grf_ap_bw_right: 0.050,
        grf_ap_bw_left: 0.054,
        grf_vertical_bw_right: 0.034,
        grf_vertical_bw_left: 0.033,
        grf_ml_bw_right: 0.003,
        grf_ml_bw_left: 0.009,
        tracked_moments_nm: 16.3,
        lower_limb_moments_nm: 17.5,
    };

    /// (key, this value, the paper's) in `summary.json` order.
    pub fn rows(&self) -> [(&'static str, f64, f64); 11] {
        let p = &Self::PAPER_2022;
        [
            (
                "pelvis_angles_deg",
                self.pelvis_angles_deg,
                p.pelvis_angles_deg,
            ),
            (
                "pelvis_translations_cm",
                self.pelvis_translations_cm,
                p.pelvis_translations_cm,
            ),
            (
                "joint_angles_deg",
                self.joint_angles_deg,
                p.joint_angles_deg,
            ),
            ("grf_ap_bw_right", self.grf_ap_bw_right, p.grf_ap_bw_right),
            ("grf_ap_bw_left", self.grf_ap_bw_left, p.grf_ap_bw_left),
            (
                "grf_vertical_bw_right",
                self.grf_vertical_bw_right,
                p.grf_vertical_bw_right,
            ),
            (
                "grf_vertical_bw_left",
                self.grf_vertical_bw_left,
                p.grf_vertical_bw_left,
            ),
            ("grf_ml_bw_right", self.grf_ml_bw_right, p.grf_ml_bw_right),
            ("grf_ml_bw_left", self.grf_ml_bw_left, p.grf_ml_bw_left),
            (
                "tracked_moments_nm",
                self.tracked_moments_nm,
                p.tracked_moments_nm,
            ),
            (
                "lower_limb_moments_nm",
                self.lower_limb_moments_nm,
                p.lower_limb_moments_nm,
            ),
        ]
    }

    /// The table printed by `sprintsim track`: this run beside the paper.
    pub fn format(&self) -> String {
        let mut s = format!("{:<24} {:>10} {:>10}\n", "RMSD", "this run", "2022 paper");
        for (k, v, p) in self.rows() {
            s.push_str(&format!("{k:<24} {v:>10.4} {p:>10.4}\n"));
        }
        s
    }
}

fn is_rotational(model: &model::Model, c: usize) -> bool {
    model.coordinates[c].motion_type.is_rotational()
}

/// The model of a 2022 study and its data, shared by the tracking and the predictions: the
/// experiment (filtered kinematics and plates), the 92 muscles with their polynomial geometry,
/// reserves, upper-limb actuators, MTP springs, contact (with each foot's floor) and drag.
pub struct ModelParts {
    pub exp: Experiment,
    pub model: MskModel,
    pub polynomials: PolynomialSet,
    pub floor_fit: Option<FloorFit>,
}

/// Bounds from the data: q, v and u_v̇ within the data's extremes widened by
/// `bounds.state_margin` as `bounds.rule` says, GRF controls within ± `bounds.grf_max_n` (the
/// paper's).
pub fn data_bounds(study: &MuscleTrackingStudy, exp: &Experiment) -> BoundsRules {
    let mut rules = BoundsRules::default();
    let rule = study.bounds.rule;
    let m = study.bounds.state_margin;
    let widen = |lo: f64, hi: f64, min: f64| widened(lo, hi, m, rule, min);
    for (c, coordinate) in exp.model.coordinates.iter().enumerate() {
        let name = &coordinate.name;
        rules.set(name, widen(exp.q_min[c], exp.q_max[c], 1e-2));
        rules.set(
            &format!("{name}_u"),
            widen(exp.qdot_min[c], exp.qdot_max[c], 0.1),
        );
        rules.set(
            &format!("{name}_accel"),
            widen(exp.qddot_min[c], exp.qddot_max[c], 1.0),
        );
    }
    rules.set_pattern(
        "grf_*",
        Bounds::new(-study.bounds.grf_max_n, study.bounds.grf_max_n),
    );
    rules
}

/// u_v̇'s normalisations (eq. 4 and 12): `normalisation.range_fraction` of each coordinate's
/// q̈ range in the data (at least 1).
pub fn acceleration_normalisations(study: &MuscleTrackingStudy, exp: &Experiment) -> Vec<f64> {
    let nq = exp.nq();
    (0..nq)
        .map(|c| {
            let (lo, hi) = exp
                .targets
                .iter()
                .map(|r| r[2 * nq + c])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(x), b.max(x))
                });
            (study.normalisation.range_fraction * (hi - lo)).max(1.0)
        })
        .collect()
}

/// The labels of a net-moment table: per coordinate `<name>_moment` (rotational) or
/// `<name>_force`, then the same with `_<second>` (the column it is compared with).
pub fn net_moment_labels(model: &model::Model, second: &str) -> Vec<String> {
    let mut labels = Vec::new();
    for (c, coordinate) in model.coordinates.iter().enumerate() {
        let suffix = if is_rotational(model, c) {
            "moment"
        } else {
            "force"
        };
        labels.push(format!("{}_{suffix}", coordinate.name));
        labels.push(format!("{}_{suffix}_{second}", coordinate.name));
    }
    labels
}

/// The weights of eq. 3–4 (tracking) and 11–12 (predictions).
pub struct ControlWeights {
    pub effort: f64,
    pub reserves: f64,
    pub accelerations: f64,
    pub muscle_rates: f64,
}

/// The effort (eq. 3 / 11) and control (eq. 4 / 12) goals: activations weighted by F_max, the
/// reserves by their bounds, u_v̇ by `accel_norm` (10 % of the data's q̈ range), the muscle
/// rates by their bounds.
pub fn add_effort_and_control_goals(
    problem: &mut MskProblem,
    w: &ControlWeights,
    accel_norm: &dyn Fn(usize) -> f64,
) -> Result<(), TrackingError> {
    let msk_err = |e: msk::MskError| TrackingError::Problem(OcpError::BadProblem(e.to_string()));
    let l = problem.layout.clone();
    problem
        .add_goal(activation_effort("effort", w.effort, &problem.model, &l))
        .map_err(msk_err)?;
    let control_goal = |name: &str, weight: f64, block: msk::Block, n: &dyn Fn(usize) -> f64| {
        let names: Vec<String> = block
            .range()
            .map(|k| problem.control_names[k].clone())
            .collect();
        let norms: Vec<f64> = (0..block.len).map(n).collect();
        control_minimisation(name, weight, block, &names, &norms)
    };
    let reserves: Vec<usize> = (0..l.actuators.len)
        .filter(|&k| problem.model.actuators[k].role == ActuatorRole::Reserve)
        .collect();
    let actuator_bound = |k: usize| {
        let a = &problem.model.actuators[k];
        a.max_control.abs().max(a.min_control.abs()) * a.optimal_force
    };
    let reserve_goal = {
        let names: Vec<String> = reserves
            .iter()
            .map(|&k| problem.model.actuators[k].name.clone())
            .collect();
        let norms: Vec<f64> = reserves.iter().map(|&k| actuator_bound(k)).collect();
        msk::Goal {
            name: "reserves".into(),
            weight: w.reserves,
            mode: msk::goals::GoalMode::Integral(
                reserves
                    .iter()
                    .zip(names.into_iter().zip(norms))
                    .map(|(&k, (name, n))| msk::Term {
                        name,
                        signal: msk::Signal::Control(l.actuators.at(k)),
                        target: None,
                        normalisation: n,
                        weight: 1.0,
                    })
                    .collect(),
            ),
        }
    };
    let rate_bound = |name: &str| {
        problem
            .control_bounds(name)
            .map_or(1.0, |b| b.upper.abs().max(b.lower.abs()))
    };
    let goals = vec![
        Ok(reserve_goal),
        control_goal("accelerations", w.accelerations, l.acceleration, accel_norm),
        control_goal(
            "tendon_force_rates",
            w.muscle_rates,
            l.tendon_force_rate,
            &|k| rate_bound(&problem.control_names[l.tendon_force_rate.at(k)]),
        ),
        control_goal(
            "activation_rates",
            w.muscle_rates,
            l.activation_rate,
            &|k| {
                problem
                    .control_bounds(&problem.control_names[l.activation_rate.at(k)])
                    .map_or(1.0, |b| b.upper)
            },
        ),
    ];
    let goals: Vec<msk::Goal> = goals
        .into_iter()
        .collect::<Result<_, _>>()
        .map_err(msk_err)?;
    for g in goals {
        problem.add_goal(g).map_err(msk_err)?;
    }

    Ok(())
}

/// Builds [`ModelParts`] from the study file.
pub fn build_model(
    study: &MuscleTrackingStudy,
    progress: &mut dyn StudyProgress,
) -> Result<ModelParts, TrackingError> {
    progress.status("Loading", &format!("study `{}`", study.source.display()));
    let calibrated = CalibratedContactParameters::read(&study.contact.parameters).map_err(|e| {
        TrackingError::Input {
            file: study.contact.parameters.clone(),
            message: e.to_string(),
        }
    })?;
    let mut data_study = study.data_study();
    data_study.contact.stiffness = Some(calibrated.stiffness);
    data_study.contact.dissipation = Some(calibrated.dissipation);
    let mut exp = Experiment::load(&data_study)?;
    let model_err = |message: String| TrackingError::Model {
        path: study.model.path.clone(),
        message,
    };
    for s in &mut exp.contact.spheres {
        let (side, k) = match s.name.split_once('_') {
            Some(("right", k)) => (Foot::Right, k),
            Some(("left", k)) => (Foot::Left, k),
            _ => continue,
        };
        if let Some(c) = k
            .parse::<usize>()
            .ok()
            .and_then(|k| k.checked_sub(1))
            .and_then(|k| calibrated.sphere_locations_in_body.get(k))
        {
            let z = if side == Foot::Left { -c.z } else { c.z };
            s.location = [c.x, c.y, z];
        }
    }
    let model = exp.model.clone();
    let nq = model.nq();

    // Muscles and their geometry.
    let settings = study.muscles.settings();
    let polynomials = match &study.muscles.polynomials {
        Some(p) => PolynomialSet::read_json(p, &model).map_err(|e| TrackingError::Input {
            file: p.clone(),
            message: e.to_string(),
        })?,
        None => {
            progress.status(
                "Fitting",
                "muscle–tendon polynomials over the window's range of motion",
            );
            let paths = MusclePaths::new(&model, None, &PathOptions::default())
                .map_err(|e| model_err(e.to_string()))?;
            let frames: Vec<Vec<f64>> = exp.targets.iter().map(|r| r[..nq].to_vec()).collect();
            let ranges = ranges_covering_motion(&model, &frames, study.muscles.fit_margin);
            let fit = PolynomialFitSettings {
                samples: study.muscles.fit_samples,
                ..PolynomialFitSettings::default()
            };
            fit_polynomials(&model, &paths, &ranges, &fit, &model.name)
                .map_err(|e| model_err(e.to_string()))?
        }
    };
    let muscles = degroote_muscles(&model, &settings).map_err(|e| model_err(e.to_string()))?;
    let mut msk_model = MskModel::new(model.clone(), settings.clone());
    for m in muscles {
        let geometry = polynomials
            .muscles
            .iter()
            .find(|p| p.muscle == m.name)
            .cloned()
            .ok_or_else(|| model_err(format!("muscle `{}` has no fitted polynomial", m.name)))?;
        msk_model
            .add_muscle(m, geometry)
            .map_err(|e| model_err(e.to_string()))?;
    }
    let pelvis: Vec<usize> = exp.pelvis_coordinates();
    let spanned = msk_model.actuated();
    let upper: Vec<usize> = study
        .actuators
        .upper_limb
        .iter()
        .map(|c| {
            model
                .coordinate_id(c)
                .map(|id| id.0)
                .ok_or_else(|| model_err(format!("has no coordinate `{c}` (actuators.upper_limb)")))
        })
        .collect::<Result<_, _>>()?;
    let bad_element = |e: model::elements::ElementError| model_err(e.to_string());
    for (c, &is_spanned) in spanned.iter().enumerate() {
        let name = &model.coordinates[c].name;
        if upper.contains(&c) {
            msk_model
                .add_actuator(
                    CoordinateActuator::new(
                        &format!("{name}_actuator"),
                        name,
                        study.actuators.upper_limb_max_nm,
                        -1.0,
                        1.0,
                        ActuatorRole::Joint,
                    )
                    .map_err(bad_element)?,
                )
                .map_err(|e| model_err(e.to_string()))?;
        } else if is_spanned && !pelvis.contains(&c) {
            let max = if name.starts_with("mtp_") {
                study.actuators.mtp_reserve_max_nm
            } else {
                study.actuators.reserve_max_nm
            };
            let mut r = CoordinateActuator::reserve(name, max).map_err(bad_element)?;
            r.name = format!("{name}_reserve");
            msk_model
                .add_actuator(r)
                .map_err(|e| model_err(e.to_string()))?;
        }
    }
    for c in &study.springs.coordinates {
        msk_model
            .add_spring(
                RotationalSpring::new(
                    c,
                    study.springs.mtp_stiffness_nm_per_rad,
                    study.springs.mtp_damping_nms_per_rad,
                    0.0,
                )
                .map_err(bad_element)?,
            )
            .map_err(|e| model_err(e.to_string()))?;
    }
    let feet = exp.feet.clone();
    let mut contact = exp.contact.foot_contact(
        &feet,
        study.contact.grf_controls.into(),
        msk::FreeContact::default(),
    );
    let floor_fit = if study.contact.fit_floor_heights {
        progress.status(
            "Fitting",
            "each foot's floor height to its measured vertical force",
        );
        let vertical: Vec<Vec<f64>> = exp
            .targets
            .iter()
            .map(|r| (0..feet.len()).map(|k| r[3 * nq + 3 * k + 1]).collect())
            .collect();
        let frames: Vec<MeasuredFrame<'_>> = exp
            .targets
            .iter()
            .zip(&vertical)
            .map(|(r, v)| MeasuredFrame {
                q: &r[..nq],
                v: &r[nq..2 * nq],
                vertical_force_n: v,
            })
            .collect();
        let h = exp.contact.floor_height_m;
        let fit = contact.fit_floor_heights(
            &model,
            &frames,
            [h - 0.05, h + 0.05],
            study.window.threshold_n,
        );
        contact.floor_heights_m = fit.heights_m.clone();
        let bw = exp.body_weight_n;
        let report: Vec<String> = contact
            .feet
            .iter()
            .zip(fit.heights_m.iter().zip(&fit.rms_vertical_error_n))
            .map(|(foot, (h, e))| {
                format!(
                    "{foot} {:.1} mm (RMS vertical error {:.3} BW)",
                    1e3 * h,
                    e / bw
                )
            })
            .collect();
        progress.status("Floor", &report.join(", "));
        Some(fit)
    } else {
        None
    };
    msk_model.contact = Some(contact);
    if study.drag.enabled {
        let d = &study.drag;
        let drag = AirDrag::new(
            d.drag_coefficient,
            samozino_frontal_area(d.height_m, model.total_mass()),
            air_density(d.pressure_mmhg, d.temperature_celsius),
            d.wind_speed_m_per_s,
            Vec3::new(1.0, 0.0, 0.0),
        )
        .map_err(bad_element)?;
        let body = model
            .body_id(&d.body)
            .ok_or_else(|| model_err(format!("has no body `{}` (drag.body)", d.body)))?;
        msk_model.set_drag_at_com(drag, body, &exp.targets[0][..nq]);
    }

    Ok(ModelParts {
        exp,
        model: msk_model,
        polynomials,
        floor_fit,
    })
}

/// Loads every input and builds the tracking problem and its guess.
pub fn prepare(
    study: &MuscleTrackingStudy,
    progress: &mut dyn StudyProgress,
) -> Result<Prepared, TrackingError> {
    let ModelParts {
        exp,
        model: msk_model,
        polynomials,
        floor_fit,
    } = build_model(study, progress)?;
    let model = exp.model.clone();
    let nq = model.nq();
    let pelvis: Vec<usize> = exp.pelvis_coordinates();
    let model_err = |message: String| TrackingError::Model {
        path: study.model.path.clone(),
        message,
    };
    // Experimental net moments.
    progress.status(
        "Computing",
        "net joint moments of the filtered data by inverse dynamics",
    );
    let plates = vec![
        (Foot::Right, study.grf.right_prefixes.clone()),
        (Foot::Left, study.grf.left_prefixes.clone()),
    ];
    let id_moments = data::inverse_dynamics_moments(
        &exp,
        &study.grf.file,
        &plates,
        study
            .filter
            .grf
            .then_some((study.filter.order / 2, study.filter.cutoff_hz)),
        study.window.threshold_n,
    )?;

    // Reference and goals.
    let times = exp.target_times.clone();
    let mut reference = Reference::new(times.clone()).map_err(|e| model_err(e.to_string()))?;
    let msk_err = |e: msk::MskError| TrackingError::Problem(OcpError::BadProblem(e.to_string()));
    let col = |k: usize| exp.targets.iter().map(|r| r[k]).collect::<Vec<f64>>();
    let range = |v: &[f64]| {
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(*x), b.max(*x))
            });
        hi - lo
    };
    let fraction = study.normalisation.range_fraction;
    let norm = |v: &[f64], floor: f64| (fraction * range(v)).max(floor);
    let mut tracked_q = Vec::new();
    for c in 0..nq {
        let name = &model.coordinates[c].name;
        let values = col(c);
        reference.add_column(name, &values).map_err(msk_err)?;
        let n = if name == "pelvis_tx" {
            study.normalisation.pelvis_tx_m
        } else {
            norm(&values, if is_rotational(&model, c) { 1e-3 } else { 1e-4 })
        };
        tracked_q.push(TrackedCoordinate {
            coordinate: c,
            name: name.clone(),
            column: name.clone(),
            normalisation: n,
        });
    }
    let mut tracked_grf = Vec::new();
    let foot_names: Vec<String> = msk_model
        .contact
        .as_ref()
        .map_or(Vec::new(), |c| c.feet.clone());
    for (f, foot) in foot_names.iter().enumerate() {
        for (axis, a) in ["x", "y", "z"].iter().enumerate() {
            let name = format!("grf_{foot}_{a}");
            let values = col(3 * nq + 3 * f + axis);
            reference.add_column(&name, &values).map_err(msk_err)?;
            tracked_grf.push(TrackedGrf {
                foot: f,
                axis,
                name: name.clone(),
                column: name,
                normalisation: norm(&values, 1.0),
                weight: 1.0,
            });
        }
    }
    let tracked_moments: Vec<usize> = (0..nq)
        .filter(|&c| !pelvis.contains(&c) && !model.coordinates[c].name.starts_with("mtp_"))
        .collect();
    let mut tracked_tau = Vec::new();
    for &c in &tracked_moments {
        let name = format!("{}_moment", model.coordinates[c].name);
        let values: Vec<f64> = id_moments.iter().map(|r| r[c]).collect();
        reference.add_column(&name, &values).map_err(msk_err)?;
        tracked_tau.push(TrackedMoment {
            coordinate: c,
            name: name.clone(),
            column: name,
            normalisation: norm(&values, 1.0),
        });
    }

    let rules = data_bounds(study, &exp);
    let (t0, t1) = exp.window;
    let mut problem =
        MskProblem::new(msk_model, reference, t0, FinalTime::Fixed(t1), &rules).map_err(msk_err)?;
    let l = problem.layout.clone();
    let w = &study.weights;
    let goals = vec![
        coordinate_tracking(
            "kinematics",
            w.kinematics,
            &l,
            &problem.reference,
            &tracked_q,
        ),
        grf_tracking("grf", w.grf, &problem.reference, &tracked_grf),
        net_moment_tracking("moments", w.moments, &problem.reference, &tracked_tau),
    ];
    for g in goals {
        problem.add_goal(g.map_err(msk_err)?).map_err(msk_err)?;
    }
    let accel_norms = acceleration_normalisations(study, &exp);
    add_effort_and_control_goals(
        &mut problem,
        &ControlWeights {
            effort: w.effort,
            reserves: w.reserves,
            accelerations: w.accelerations,
            muscle_rates: w.muscle_rates,
        },
        &|k| accel_norms[k],
    )?;

    // Guess: splined data for q, v, u_v̇; u_UL from inverse dynamics; reserves and GRF 0;
    // activations as the study says, F̃T at Hill equilibrium.
    let mut columns: Vec<(String, Vec<f64>)> = Vec::new();
    for c in 0..nq {
        let name = &model.coordinates[c].name;
        columns.push((name.clone(), col(c)));
        columns.push((format!("{name}_u"), col(nq + c)));
        columns.push((format!("{name}_accel"), col(2 * nq + c)));
    }
    for (k, a) in problem.model.actuators.iter().enumerate() {
        let c = problem.model.actuator_coordinates[k];
        let values = if a.role == ActuatorRole::Joint {
            id_moments.iter().map(|r| r[c] / a.optimal_force).collect()
        } else {
            vec![0.0; times.len()]
        };
        columns.push((a.name.clone(), values));
    }
    if study.guess.grf == config::GrfGuess::Measured {
        // Each foot's measured force shared equally among its GRF points.
        let points: Vec<(String, usize)> = problem.model.contact.as_ref().map_or(Vec::new(), |c| {
            c.grf_points()
                .into_iter()
                .map(|(n, f)| (n.to_string(), f))
                .collect()
        });
        for (point, f) in &points {
            let share = 1.0 / points.iter().filter(|(_, g)| g == f).count() as f64;
            for (axis, a) in ["x", "y", "z"].iter().enumerate() {
                let values = col(3 * nq + 3 * f + axis)
                    .iter()
                    .map(|v| v * share)
                    .collect();
                columns.push((format!("grf_{point}_{a}"), values));
            }
        }
    }
    let a0 = study.guess.activation;
    let mut arms = vec![0.0; problem.model.max_spanned().max(1)];
    for (m, mu) in problem.model.muscles.iter().enumerate() {
        let n = mu.coordinates.len();
        let ft = exp
            .targets
            .iter()
            .map(|r| {
                let (lmt, vmt) =
                    problem
                        .model
                        .muscle_geometry(m, &r[..nq], &r[nq..2 * nq], &mut arms[..n]);
                data::equilibrium_tendon_force(&mu.muscle, a0, lmt, vmt)
            })
            .collect();
        columns.push((format!("{}_tendon_force", mu.muscle.name), ft));
        columns.push((
            format!("{}_activation", mu.muscle.name),
            vec![a0; times.len()],
        ));
    }
    let guess = match &study.guess.solution {
        Some(dir) => read_saved_run(dir, &study.name, &problem)?.guess(&problem),
        None => problem.guess(times, columns),
    };
    Ok(Prepared {
        exp,
        problem,
        guess,
        id_moments,
        tracked_moments,
        polynomials,
        floor_fit,
    })
}

/// The transcription of the study (flipped LGR, its intervals and degree), shared with the
/// predictions, whose mesh must be the tracking's.
pub fn ocp_settings(study: &MuscleTrackingStudy) -> OcpSettings {
    let t = &study.transcription;
    let scheme = ocp::Transcription::Radau { degree: t.degree };
    OcpSettings {
        hessian: t.hessian,
        limited_memory_iterations: t.limited_memory_iterations,
        hand_over_infeasibility: t.hand_over_infeasibility,
        hand_over: t.hand_over,
        ..crate::study::transcription_settings(scheme, t.intervals)
    }
}

/// The IPOPT settings: the paper's (tolerance 1e-3, adaptive barrier, limited-memory Hessian,
/// MUMPS), then the study's `[ipopt]` table.
pub fn ipopt_settings(study: &MuscleTrackingStudy) -> IpoptSettings {
    let defaults = [
        ("tol", IpoptValue::Num(1e-3)),
        ("mu_strategy", IpoptValue::Str("adaptive".into())),
    ];
    crate::study::ipopt_settings_over(&defaults, &study.ipopt)
}

/// Prepares, solves and writes everything into `output_dir`. An unconverged solve still
/// writes its best iterate and returns `converged: false`.
pub fn run_muscle_tracking(
    study: &MuscleTrackingStudy,
    output_dir: &Path,
    progress: &mut dyn StudyProgress,
    stop: Option<&AtomicBool>,
) -> Result<MuscleTrackingOutcome, TrackingError> {
    let prepared = prepare(study, progress)?;
    let p = &prepared.problem;
    let ocp_problem = p.ocp().map_err(TrackingError::Problem)?;
    let setup = SolveSetup {
        settings: ocp_settings(study),
        ipopt: ipopt_settings(study),
        output_dir,
    };
    let (solution, history) = solve_study(&ocp_problem, p, &prepared.guess, setup, progress, stop)?;
    let n_variables = ocp_problem.states.len() * solution.states.time.len()
        + ocp_problem.controls.len() * solution.controls.time.len();
    write_outputs(
        study,
        &prepared,
        &solution,
        &history,
        n_variables,
        output_dir,
    )
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    if n == 0 {
        0.0
    } else {
        (s / n as f64).sqrt()
    }
}

fn write_outputs(
    study: &MuscleTrackingStudy,
    prepared: &Prepared,
    solution: &Solution,
    history: &[ocp::IterationInfo],
    n_variables: usize,
    dir: &Path,
) -> Result<MuscleTrackingOutcome, TrackingError> {
    let p = &prepared.problem;
    let exp = &prepared.exp;
    let model = &exp.model;
    let l = &p.layout;
    let nq = model.nq();
    let out_err = |path: &Path, message: String| TrackingError::Output {
        path: path.to_path_buf(),
        message,
    };
    if solution.states.column_labels != p.state_names
        || solution.controls.column_labels != p.control_names
    {
        return Err(out_err(
            dir,
            "the solution's columns are not the problem's".into(),
        ));
    }
    let xs = &solution.states.data;
    let us = &solution.controls.data;
    let t_x = &solution.states.time;
    let t_u = &solution.controls.time;
    let name = &study.name;
    let mut files = Vec::new();
    let mut write = |file: String, t: osim::table::Table| -> Result<(), TrackingError> {
        let path = dir.join(file);
        osim::table::write_sto(&path, &t).map_err(|e| out_err(&path, e.to_string()))?;
        files.push(path);
        Ok(())
    };
    let table = |tname: &str, labels: Vec<String>, time: &[f64], rows: Vec<Vec<f64>>, deg: bool| {
        osim::table::Table {
            name: tname.to_string(),
            column_labels: labels,
            time: time.to_vec(),
            data: rows,
            in_degrees: Some(deg),
            metadata: Vec::new(),
        }
    };
    let coord_names: Vec<String> = model.coordinates.iter().map(|c| c.name.clone()).collect();
    let to_deg = |c: usize, v: f64| {
        if is_rotational(model, c) {
            v.to_degrees()
        } else {
            v
        }
    };
    write(
        format!("{name}_states.sto"),
        table("states", p.state_names.clone(), t_x, xs.clone(), false),
    )?;
    write(
        format!("{name}_controls.sto"),
        table("controls", p.control_names.clone(), t_u, us.clone(), false),
    )?;
    write(
        format!("{name}_kinematics.mot"),
        table(
            "kinematics",
            coord_names.clone(),
            t_x,
            xs.iter()
                .map(|x| (0..nq).map(|c| to_deg(c, l.q.of(x)[c])).collect())
                .collect(),
            true,
        ),
    )?;
    let muscle_names: Vec<String> = p
        .model
        .muscles
        .iter()
        .map(|m| m.muscle.name.clone())
        .collect();
    write(
        format!("{name}_activations.sto"),
        table(
            "activations",
            muscle_names.clone(),
            t_x,
            xs.iter().map(|x| l.activation.of(x).to_vec()).collect(),
            false,
        ),
    )?;
    write(
        format!("{name}_tendon_forces.sto"),
        table(
            "tendon_forces",
            muscle_names.clone(),
            t_x,
            xs.iter()
                .map(|x| {
                    l.tendon_force
                        .of(x)
                        .iter()
                        .zip(&p.model.muscles)
                        .map(|(f, m)| f * m.muscle.max_isometric_force)
                        .collect()
                })
                .collect(),
            false,
        ),
    )?;
    // Net moments and GRF at interval starts (states and controls paired there).
    // The state row at each interval start (the states table also has the collocation points).
    let starts: Vec<usize> = t_u
        .iter()
        .map(|&t| {
            t_x.iter()
                .position(|&s| (s - t).abs() <= 1e-9 * (1.0 + t.abs()))
                .ok_or_else(|| out_err(dir, format!("no state row at the interval start {t} s")))
        })
        .collect::<Result<_, _>>()?;
    let n_starts = starts.len();
    let x_at = |k: usize| &xs[starts[k]];
    let sim_tau: Vec<Vec<f64>> = (0..n_starts)
        .map(|k| p.net_moments(x_at(k), &us[k]))
        .collect();
    let id_at = |t: f64| {
        let k = exp
            .target_times
            .iter()
            .position(|&s| (s - t).abs() < 1e-9)
            .unwrap_or(0);
        &prepared.id_moments[k]
    };
    let labels = net_moment_labels(model, "inverse_dynamics");
    write(
        format!("{name}_net_moments.sto"),
        table(
            "net_moments",
            labels,
            &t_u[..n_starts],
            (0..n_starts)
                .map(|k| {
                    let id = id_at(t_u[k]);
                    (0..nq).flat_map(|c| [sim_tau[k][c], id[c]]).collect()
                })
                .collect(),
            false,
        ),
    )?;
    let feet: Vec<String> = p
        .model
        .contact
        .as_ref()
        .map_or(Vec::new(), |c| c.feet.clone());
    let sim_grf: Vec<Vec<[f64; 3]>> = xs.iter().map(|x| p.contact_forces(x, &[])).collect();
    let measured = |k: usize, f: usize, axis: usize| {
        let row = p.reference.row_at(t_x[k]);
        row[p
            .reference
            .column(&format!("grf_{}_{}", feet[f], ["x", "y", "z"][axis]))
            .unwrap_or(0)]
    };
    let mut grf_labels = Vec::new();
    for f in &feet {
        for a in ["x", "y", "z"] {
            grf_labels.push(format!("grf_{f}_{a}"));
            grf_labels.push(format!("grf_{f}_{a}_measured"));
        }
    }
    write(
        format!("{name}_grf.mot"),
        table(
            "grf",
            grf_labels,
            t_x,
            (0..t_x.len())
                .map(|k| {
                    (0..3 * feet.len())
                        .flat_map(|fa| [sim_grf[k][fa / 3][fa % 3], measured(k, fa / 3, fa % 3)])
                        .collect()
                })
                .collect(),
            false,
        ),
    )?;
    let (opensim_files, wrenches) = write_opensim_files(p, solution, name, dir)?;
    files.extend(opensim_files);

    // RMSD against the data, at the state nodes (moments at interval starts).
    let target = |k: usize, c: usize| {
        p.reference.row_at(t_x[k])[p.reference.column(&coord_names[c]).unwrap_or(0)]
    };
    let q_err = |c: usize| rms((0..t_x.len()).map(|k| l.q.of(&xs[k])[c] - target(k, c)));
    let pelvis = exp.pelvis_coordinates();
    let (pelvis_rot, pelvis_tr): (Vec<usize>, Vec<usize>) =
        pelvis.iter().partition(|&&c| is_rotational(model, c));
    let mean = |v: Vec<f64>| {
        if v.is_empty() {
            0.0
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let bw = exp.body_weight_n;
    // At interval starts, where eq. 1.9 makes the contact model's force the GRF control.
    let grf_err = |f: usize, axis: usize| {
        rms((0..n_starts)
            .map(|k| starts[k])
            .filter(|&k| measured(k, f, 1) > study.window.threshold_n)
            .map(|k| (sim_grf[k][f][axis] - measured(k, f, axis)) / bw))
    };
    let foot_index = |s: &str| feet.iter().position(|f| f == s);
    let grf_pair = |axis: usize| {
        (
            foot_index("r").map_or(0.0, |f| grf_err(f, axis)),
            foot_index("l").map_or(0.0, |f| grf_err(f, axis)),
        )
    };
    let tau_err = |c: usize| rms((0..n_starts).map(|k| sim_tau[k][c] - id_at(t_u[k])[c]));
    let lower: Vec<usize> = prepared
        .tracked_moments
        .iter()
        .copied()
        .filter(|&c| {
            let n = &coord_names[c];
            ["hip_", "knee_", "ankle_", "subtalar_"]
                .iter()
                .any(|s| n.starts_with(s))
        })
        .collect();
    let (ap, vert, ml) = (grf_pair(0), grf_pair(1), grf_pair(2));
    let rmsd = Rmsd {
        pelvis_angles_deg: mean(pelvis_rot.iter().map(|&c| q_err(c).to_degrees()).collect()),
        pelvis_translations_cm: mean(pelvis_tr.iter().map(|&c| q_err(c) * 100.0).collect()),
        joint_angles_deg: mean(
            (0..nq)
                .filter(|c| !pelvis.contains(c))
                .map(|c| q_err(c).to_degrees())
                .collect(),
        ),
        grf_ap_bw_right: ap.0,
        grf_ap_bw_left: ap.1,
        grf_vertical_bw_right: vert.0,
        grf_vertical_bw_left: vert.1,
        grf_ml_bw_right: ml.0,
        grf_ml_bw_left: ml.1,
        tracked_moments_nm: mean(
            prepared
                .tracked_moments
                .iter()
                .map(|&c| tau_err(c))
                .collect(),
        ),
        lower_limb_moments_nm: mean(lower.iter().map(|&c| tau_err(c)).collect()),
    };

    // Constraint violation by group and the pelvis rows.
    let mut constraint_violation: BTreeMap<String, f64> = PathGroup::ALL
        .iter()
        .map(|g| (g.key().to_string(), 0.0))
        .collect();
    let mut pelvis_residual_max: BTreeMap<String, f64> = pelvis
        .iter()
        .map(|&c| (coord_names[c].clone(), 0.0))
        .collect();
    for k in 0..n_starts {
        for (g, v) in p.path_violations(t_u[k], x_at(k), &us[k], &[]) {
            let e = constraint_violation
                .entry(g.key().to_string())
                .or_insert(0.0);
            *e = e.max(v);
        }
        let rows = p.path_values(t_u[k], x_at(k), &us[k], &[]);
        for &c in &pelvis {
            let e = pelvis_residual_max
                .entry(coord_names[c].clone())
                .or_insert(0.0);
            *e = e.max(rows[l.skeletal.at(c)].abs());
        }
    }
    let mut goals = BTreeMap::new();
    for (term, value) in &solution.objective_terms {
        let goal = term.split('/').next().unwrap_or(term).to_string();
        *goals.entry(goal).or_insert(0.0) += value;
    }
    let solver = SolverSummary::of(
        solution,
        n_variables,
        t_x.len(),
        "implicit (2022 paper, Table 1)",
    );
    let fit = &prepared.polynomials;
    let polynomial_fit = PolynomialFitSummary {
        muscles: fit.muscles.len(),
        unconverged: fit
            .muscles
            .iter()
            .filter(|m| !m.converged)
            .map(|m| m.muscle.clone())
            .collect(),
        max_rms_length_error_mm: fit
            .muscles
            .iter()
            .map(|m| m.rms_length_error * 1e3)
            .fold(0.0, f64::max),
        max_rms_moment_arm_error_mm: fit
            .muscles
            .iter()
            .map(|m| m.rms_moment_arm_error * 1e3)
            .fold(0.0, f64::max),
    };
    let poly_path = dir.join(format!("{name}_polynomials.json"));
    crate::output::write_atomic(&poly_path, fit.to_json().as_bytes())?;
    files.push(poly_path);
    let fit_path = dir.join(format!("{name}_polynomial_fit.csv"));
    crate::output::write_atomic(&fit_path, fit.fit_quality_table().as_bytes())?;
    files.push(fit_path);

    // Each foot's stance: its measured vertical force above the threshold.
    let stances = stance_spans(
        &feet,
        t_x,
        |f, k| measured(k, f, 1),
        study.window.threshold_n,
    );
    // Figures like the paper's S1 (kinematics), S2 (GRF), S3 (net moments).
    let figures = figures(
        prepared,
        xs,
        &sim_grf,
        &sim_tau,
        t_x,
        &t_u[..n_starts],
        measured,
        &feet,
        &stances,
    );
    for (stem, fig) in figures {
        files.extend(crate::output::write_figure(&fig, &dir.join(stem))?);
    }
    let path = dir.join("convergence.csv");
    crate::output::write_atomic(&path, crate::tracking::convergence_csv(history).as_bytes())?;
    files.push(path);
    let mut outcome = MuscleTrackingOutcome {
        name: name.clone(),
        converged: !solution.partial,
        window: exp.window,
        rmsd,
        solver,
        constraint_violation,
        pelvis_residual_max,
        data_pelvis_residuals: pelvis
            .iter()
            .map(|&c| {
                let values: Vec<f64> = prepared.id_moments.iter().map(|r| r[c]).collect();
                let rms = PeakRms::of(&prepared.exp.target_times, &values);
                (coord_names[c].clone(), rms)
            })
            .collect(),
        goals,
        polynomial_fit,
        floor: floor_summary(prepared),
        files: Vec::new(),
    };
    let summary = dir.join("summary.json");
    let json =
        serde_json::to_string_pretty(&outcome).map_err(|e| out_err(&summary, e.to_string()))?;
    crate::output::write_atomic(&summary, json.as_bytes())?;
    files.push(summary);
    let path = dir.join("report.html");
    files.push(path.clone());
    let mut report = report_data(
        prepared,
        &outcome,
        xs,
        &sim_grf,
        &sim_tau,
        t_x,
        &t_u[..n_starts],
        history,
        stances,
        &wrenches,
        study.window.threshold_n,
    );
    report.index_files(&files, dir, name);
    crate::output::write_atomic(&path, crate::html_report::render(&report).as_bytes())?;
    outcome.files = files;
    Ok(outcome)
}

/// The animation draws one floor: the lowest of the feet's.
fn lowest_floor(p: &MskProblem) -> f64 {
    p.model
        .contact
        .as_ref()
        .and_then(|c| c.floor_heights_m.iter().copied().reduce(f64::min))
        .unwrap_or(0.0)
}

fn floor_summary(prepared: &Prepared) -> FloorSummary {
    let contact = prepared.problem.model.contact.as_ref();
    let feet = contact.map(|c| c.feet.clone()).unwrap_or_default();
    let heights = contact
        .map(|c| c.floor_heights_m.clone())
        .unwrap_or_default();
    let bw = prepared.exp.body_weight_n;
    FloorSummary {
        fitted: prepared.floor_fit.is_some(),
        not_fitted: prepared
            .floor_fit
            .iter()
            .flat_map(|f| {
                feet.iter()
                    .zip(&f.fitted)
                    .filter(|(_, &fitted)| !fitted)
                    .map(|(foot, _)| foot.clone())
            })
            .collect(),
        heights_m: feet.iter().cloned().zip(heights).collect(),
        rms_vertical_error_bw: prepared
            .floor_fit
            .iter()
            .flat_map(|f| {
                feet.iter()
                    .cloned()
                    .zip(f.rms_vertical_error_n.iter().map(|e| e / bw))
            })
            .collect(),
    }
}

/// The page `report.html` shows: the RMSD table against the paper, constraint violations,
/// plots of kinematics, GRF (BW), net moments and activations, the stick figure.
#[allow(clippy::too_many_arguments)]
fn report_data(
    prepared: &Prepared,
    outcome: &MuscleTrackingOutcome,
    xs: &[Vec<f64>],
    sim_grf: &[Vec<[f64; 3]>],
    sim_tau: &[Vec<f64>],
    t_x: &[f64],
    t_u: &[f64],
    history: &[ocp::IterationInfo],
    stances: Vec<Span>,
    wrenches: &[Vec<crate::tracking::FootWrench>],
    threshold_n: f64,
) -> crate::html_report::ReportData {
    use crate::html_report::{Animation, Line, LineKind, Panel, PlotGroup, ReportData, Section};
    let p = &prepared.problem;
    let exp = &prepared.exp;
    let model = &exp.model;
    let l = &p.layout;
    let r = &p.reference;
    let panel =
        |title: String, unit: &str, min_span: f64, time: &[f64], e: Vec<f64>, sim: Vec<f64>| {
            Panel {
                title,
                unit: unit.into(),
                min_span,
                time: time.to_vec(),
                lines: vec![
                    Line {
                        label: "experimental".into(),
                        kind: LineKind::Experimental,
                        values: e,
                    },
                    Line {
                        label: "simulated".into(),
                        kind: LineKind::Simulated,
                        values: sim,
                    },
                ],
            }
        };
    let at = |t: f64, column: &str| r.column(column).map_or(f64::NAN, |c| r.row_at(t)[c]);
    let kinematics = (0..model.nq())
        .map(|c| {
            let name = &model.coordinates[c].name;
            let (unit, k) = if is_rotational(model, c) {
                ("deg", 180.0 / std::f64::consts::PI)
            } else {
                ("m", 1.0)
            };
            panel(
                name.clone(),
                unit,
                if k == 1.0 { 0.01 } else { 1.0 },
                t_x,
                t_x.iter().map(|&t| at(t, name) * k).collect(),
                xs.iter().map(|x| x[l.q.at(c)] * k).collect(),
            )
        })
        .collect();
    let feet: Vec<String> = p
        .model
        .contact
        .as_ref()
        .map_or(Vec::new(), |c| c.feet.clone());
    let bw = exp.body_weight_n;
    let mut grf = Vec::new();
    for (f, foot) in feet.iter().enumerate() {
        for (a, axis) in ["x", "y", "z"].iter().enumerate() {
            let name = format!("grf_{foot}_{axis}");
            grf.push(panel(
                name.clone(),
                "BW",
                0.05,
                t_x,
                t_x.iter().map(|&t| at(t, &name) / bw).collect(),
                sim_grf.iter().map(|g| g[f][a] / bw).collect(),
            ));
        }
    }
    let moments = prepared
        .tracked_moments
        .iter()
        .map(|&c| {
            let name = format!("{}_moment", model.coordinates[c].name);
            panel(
                name.clone(),
                "N·m",
                5.0,
                t_u,
                t_u.iter().map(|&t| at(t, &name)).collect(),
                sim_tau.iter().map(|row| row[c]).collect(),
            )
        })
        .collect();
    let activations = p
        .model
        .muscles
        .iter()
        .enumerate()
        .map(|(m, mu)| Panel {
            title: mu.muscle.name.clone(),
            unit: "".into(),
            min_span: 0.1,
            time: t_x.to_vec(),
            lines: vec![Line {
                label: "activation".into(),
                kind: LineKind::Simulated,
                values: xs.iter().map(|x| x[l.activation.at(m)]).collect(),
            }],
        })
        .collect();
    let groups = vec![
        PlotGroup {
            id: "kinematics".into(),
            title: "Kinematics (Figure S1)".into(),
            panels: kinematics,
        },
        PlotGroup {
            id: "grf".into(),
            title: "Ground reaction forces (Figure S2)".into(),
            panels: grf,
        },
        PlotGroup {
            id: "moments".into(),
            title: "Net joint moments, inverse dynamics against simulated (Figure S3)".into(),
            panels: moments,
        },
        PlotGroup {
            id: "activations".into(),
            title: "Muscle activations".into(),
            panels: activations,
        },
    ];
    let q: Vec<Vec<f64>> = xs.iter().map(|x| l.q.of(x).to_vec()).collect();
    let sections = vec![
        Section {
            title: "RMSD against the 2022 paper's Results".into(),
            rows: outcome
                .rmsd
                .rows()
                .iter()
                .map(|(k, v, paper)| (k.to_string(), format!("{v:.4} (paper {paper})")))
                .collect(),
        },
        Section {
            title: "Largest constraint violation at the interval starts, by group".into(),
            rows: outcome
                .constraint_violation
                .iter()
                .map(|(k, v)| (k.clone(), format!("{v:.3e}")))
                .collect(),
        },
        Section {
            title: "Pelvis dynamics rows (no pelvis actuators: the ground moves the athlete)"
                .into(),
            rows: outcome
                .pelvis_residual_max
                .iter()
                .map(|(k, v)| (k.clone(), format!("{v:.3e}")))
                .collect(),
        },
        Section {
            title: "Pelvis rows of the data's inverse dynamics (measured kinematics and GRF): peak, RMS"
                .into(),
            rows: outcome
                .data_pelvis_residuals
                .iter()
                .map(|(k, v)| (k.clone(), format!("{:.1}, {:.1}", v.peak, v.rms)))
                .collect(),
        },
        Section {
            title: if outcome.floor.fitted {
                "Floor under each foot (fitted to its measured vertical force at the measured kinematics)"
            } else {
                "Floor under each foot"
            }
            .into(),
            rows: outcome
                .floor
                .heights_m
                .iter()
                .map(|(foot, h)| {
                    let fit = outcome
                        .floor
                        .rms_vertical_error_bw
                        .get(foot)
                        .map(|e| format!(" (RMS vertical error there {e:.3} BW)"))
                        .unwrap_or_default();
                    (format!("foot {foot}"), format!("{:.1} mm{fit}", 1e3 * h))
                })
                .collect(),
        },
        Section {
            title: "Polynomial muscle geometry".into(),
            rows: vec![
                ("muscles".into(), outcome.polynomial_fit.muscles.to_string()),
                (
                    "unconverged fits".into(),
                    outcome.polynomial_fit.unconverged.join(", "),
                ),
                (
                    "largest RMS length error".into(),
                    format!("{:.2} mm", outcome.polynomial_fit.max_rms_length_error_mm),
                ),
                (
                    "largest RMS moment-arm error".into(),
                    format!(
                        "{:.2} mm",
                        outcome.polynomial_fit.max_rms_moment_arm_error_mm
                    ),
                ),
            ],
        },
    ];
    ReportData {
        title: format!("sprintsim muscle-driven tracking: {}", outcome.name),
        subtitle: format!(
            "{:.3}–{:.3} s, {} state nodes, {} muscles, implicit dynamics (2022 paper, Table 1), body weight {:.1} N",
            exp.window.0,
            exp.window.1,
            t_x.len(),
            p.model.muscles.len(),
            bw
        ),
        rmse: None,
        reference: crate::report::RmseTable::ABSTRACT_2018,
        residuals: None,
        solver: outcome.solver.clone(),
        convergence: history.to_vec(),
        groups,
        stances,
        animation: Some(
            Animation::from_motion(model, t_x, &q, lowest_floor(p))
                .with_forces(crate::tracking::force_tracks(&feet, wrenches, threshold_n), bw),
        ),
        sections,
        files: Vec::new(),
    }
}

/// The side a foot name (`r`, `l`) stands for, as a word.
pub(crate) fn side(foot: &str) -> &'static str {
    if foot == "l" {
        "left"
    } else {
        "right"
    }
}

/// Each foot's stances over `time` ("right stance", "left stance"): the runs of samples `k`
/// whose vertical force `vertical(foot, k)` exceeds `threshold_n`.
pub(crate) fn stance_spans(
    feet: &[String],
    time: &[f64],
    vertical: impl Fn(usize, usize) -> f64,
    threshold_n: f64,
) -> Vec<Span> {
    feet.iter()
        .enumerate()
        .flat_map(|(f, foot)| {
            let fy: Vec<f64> = (0..time.len()).map(|k| vertical(f, k)).collect();
            spans_above(&format!("{} stance", side(foot)), time, &fy, threshold_n)
        })
        .collect()
}

/// The files of a solution of the 2022 problem that OpenSim opens as they are: the solution
/// as a Moco trajectory (`<name>_solution.sto`: the states under Moco's paths, the actuators'
/// controls, and the accelerations and tendon-force rates as Moco's implicit derivatives; the
/// activation rates u_ȧ have no Moco counterpart and are left out), the simulated GRF with
/// centres of pressure in OpenSim's external-loads layout (`<name>_simulated_grf.mot`) and the
/// ExternalLoads file that applies it to the body of each foot's first sphere. Returns the paths
/// and each state node's foot wrenches.
pub(crate) fn write_opensim_files(
    p: &msk::MskProblem,
    solution: &Solution,
    name: &str,
    dir: &Path,
) -> Result<(Vec<PathBuf>, Vec<Vec<crate::tracking::FootWrench>>), TrackingError> {
    let model = &p.model.multibody;
    let l = &p.layout;
    let nq = model.nq();
    let coordinate = |c: usize| {
        let joint = &model.joints[model.coordinates[c].joint.0].name;
        format!("/jointset/{joint}/{}", model.coordinates[c].name)
    };
    let mut moco_states = vec![String::new(); p.state_names.len()];
    for c in 0..nq {
        moco_states[l.q.at(c)] = format!("{}/value", coordinate(c));
        moco_states[l.v.at(c)] = format!("{}/speed", coordinate(c));
    }
    let muscles: Vec<&str> = p
        .model
        .muscles
        .iter()
        .map(|m| m.muscle.name.as_str())
        .collect();
    for (m, muscle) in muscles.iter().enumerate() {
        moco_states[l.tendon_force.at(m)] = format!("/forceset/{muscle}/normalized_tendon_force");
        moco_states[l.activation.at(m)] = format!("/forceset/{muscle}/activation");
    }
    let moco_controls: Vec<(usize, String)> = l
        .actuators
        .range()
        .map(|k| (k, format!("/forceset/{}", p.control_names[k])))
        .collect();
    let moco_derivatives: Vec<(usize, String)> = (0..nq)
        .map(|c| (l.acceleration.at(c), format!("{}/accel", coordinate(c))))
        .chain(muscles.iter().enumerate().map(|(m, muscle)| {
            let path = format!("/forceset/{muscle}/implicitderiv_normalized_tendon_force");
            (l.tendon_force_rate.at(m), path)
        }))
        .collect();
    let mut files = Vec::new();
    let trajectory = crate::tracking::moco_trajectory(
        &format!("{name}_solution"),
        &moco_states,
        &moco_controls,
        &moco_derivatives,
        solution,
    );
    crate::tracking::write_table(
        &dir.join(format!("{name}_solution.sto")),
        &trajectory,
        &mut files,
    )?;
    let wrenches = foot_wrenches(p, &solution.states.data);
    let loads: Vec<(String, String, String)> = p
        .model
        .contact
        .iter()
        .flat_map(|c| {
            c.feet.iter().enumerate().filter_map(|(fi, foot)| {
                let sphere = c.spheres.iter().find(|s| s.foot == fi)?;
                Some((
                    side(foot).to_string(),
                    model.bodies[sphere.body.0].name.clone(),
                    crate::tracking::grf_prefix(fi),
                ))
            })
        })
        .collect();
    files.extend(crate::tracking::write_grf_external_loads(
        dir,
        &format!("{name}_simulated_grf.mot"),
        &format!("{name}_grf_external_loads.xml"),
        &solution.states.time,
        &wrenches,
        &loads,
    )?);
    Ok((files, wrenches))
}

/// Each foot's simulated ground reaction, centre of pressure on its own floor and free moment
/// at each of the states `xs`.
pub(crate) fn foot_wrenches(
    p: &msk::MskProblem,
    xs: &[Vec<f64>],
) -> Vec<Vec<crate::tracking::FootWrench>> {
    let Some(contact) = &p.model.contact else {
        return vec![Vec::new(); xs.len()];
    };
    let feet_of_spheres: Vec<usize> = contact.spheres.iter().map(|s| s.foot).collect();
    xs.iter()
        .map(|x| {
            crate::tracking::foot_wrench(
                &p.sphere_forces(x, &[]),
                &feet_of_spheres,
                &contact.floor_heights_m,
            )
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn figures(
    prepared: &Prepared,
    xs: &[Vec<f64>],
    sim_grf: &[Vec<[f64; 3]>],
    sim_tau: &[Vec<f64>],
    t_x: &[f64],
    t_u: &[f64],
    measured: impl Fn(usize, usize, usize) -> f64,
    feet: &[String],
    stances: &[Span],
) -> Vec<(String, Figure)> {
    let p = &prepared.problem;
    let model = &prepared.exp.model;
    let l = &p.layout;
    let nq = model.nq();
    let rows = &p.reference;
    let mut kin = Vec::new();
    for c in 0..nq {
        let name = &model.coordinates[c].name;
        let scale = if is_rotational(model, c) {
            180.0 / std::f64::consts::PI
        } else {
            1.0
        };
        let col = rows.column(name).unwrap_or(0);
        let exp: Vec<f64> = rows
            .times()
            .iter()
            .map(|&t| rows.row_at(t)[col] * scale)
            .collect();
        let sim: Vec<f64> = xs.iter().map(|x| x[l.q.at(c)] * scale).collect();
        kin.push((
            name.clone(),
            vec![
                Series::solid("experimental", rows.times(), exp),
                Series::dashed("simulated", t_x, sim),
            ],
        ));
    }
    let mut grf = Vec::new();
    for (f, foot) in feet.iter().enumerate() {
        for (a, axis) in ["x", "y", "z"].iter().enumerate() {
            let sim: Vec<f64> = sim_grf.iter().map(|g| g[f][a]).collect();
            let exp: Vec<f64> = (0..t_x.len()).map(|k| measured(k, f, a)).collect();
            grf.push((
                format!("grf_{foot}_{axis} (N)"),
                vec![
                    Series::solid("measured", t_x, exp),
                    Series::dashed("simulated", t_x, sim),
                ],
            ));
        }
    }
    let mut tau = Vec::new();
    for &c in &prepared.tracked_moments {
        let name = format!("{}_moment (N·m)", model.coordinates[c].name);
        let sim: Vec<f64> = sim_tau.iter().map(|r| r[c]).collect();
        let exp: Vec<f64> = t_u
            .iter()
            .map(|&t| {
                let k = prepared
                    .exp
                    .target_times
                    .iter()
                    .position(|&s| (s - t).abs() < 1e-9)
                    .unwrap_or(0);
                prepared.id_moments[k][c]
            })
            .collect();
        tau.push((
            name,
            vec![
                Series::solid("inverse dynamics", t_u, exp),
                Series::dashed("simulated", t_u, sim),
            ],
        ));
    }
    let translation = |title: &str| title.starts_with("pelvis_t");
    vec![
        (
            "figure_s1_kinematics".into(),
            Figure::new("Kinematics (deg, m)", kin).with_min_spans(|t| {
                if translation(t) {
                    0.02
                } else {
                    2.0
                }
            }),
        ),
        (
            "figure_s2_grf".into(),
            Figure::new("Ground reaction forces", grf).with_min_spans(|_| 50.0),
        ),
        (
            "figure_s3_net_moments".into(),
            Figure::new("Net joint moments", tau).with_min_spans(|_| 5.0),
        ),
    ]
    .into_iter()
    .map(|(stem, fig)| (stem, fig.with_spans(stances.to_vec())))
    .collect()
}

#[cfg(test)]
mod tests {
    use super::{widened, BoundsRule};

    fn pair(lo: f64, hi: f64, rule: BoundsRule, min: f64) -> (f64, f64) {
        let b = widened(lo, hi, 0.25, rule, min);
        (b.lower, b.upper)
    }

    #[test]
    fn the_range_rule_widens_by_a_fraction_of_the_span() {
        assert_eq!(pair(-1.0, 3.0, BoundsRule::Range, 0.1), (-2.0, 4.0));
        // A constant variable gets the least span on each side.
        assert_eq!(pair(2.0, 2.0, BoundsRule::Range, 0.1), (1.975, 2.025));
    }

    #[test]
    fn the_extremes_rule_widens_each_extreme_by_a_fraction_of_itself() {
        assert_eq!(pair(-1.0, 3.0, BoundsRule::Extremes, 0.1), (-1.25, 3.75));
        // Both extremes positive: the lower bound moves towards zero.
        assert_eq!(pair(0.5, 1.0, BoundsRule::Extremes, 0.1), (0.375, 1.25));
        // Extremes at zero would fix the variable: the least span, centred.
        assert_eq!(pair(0.0, 0.0, BoundsRule::Extremes, 0.01), (-0.005, 0.005));
    }
}
