//! The experiment a tracking study reproduces: the model, the stance window, the filtered and
//! B-splined kinematics (q, q̇, q̈) and the filtered per-foot GRF, sampled where the
//! transcription evaluates them, and the contact spheres with their initial parameters.

use super::TrackingError;
use crate::study::{Foot, Scheme, Study, TimeWindow};
use model::contact::SmoothContactParameters;
use model::multibody::{ContactShape, ForceElement, JointKind};
use model::{BodyId, Model};
use signal::{BSpline, Butterworth};
use std::path::{Path, PathBuf};

/// Degree of the B-spline through the filtered kinematics: quintic, so q̈ is twice
/// continuously differentiable (the 2018 abstract fits B-splines; degree not stated).
const KINEMATICS_SPLINE_DEGREE: usize = 5;
/// Smallest data range (rad or m) used to widen state bounds and normalise tracking errors,
/// so a coordinate that barely moves in stance still has a usable box (about 0.6°, 1 cm).
pub const MIN_POSITION_RANGE: f64 = 0.01;
/// Same for speeds (rad/s or m/s).
pub const MIN_SPEED_RANGE: f64 = 0.1;

/// One contact sphere of the study: where it sits and which foot it belongs to.
#[derive(Clone, Debug, PartialEq)]
pub struct StudySphere {
    /// The `ContactSphere` name, verbatim.
    pub name: String,
    pub body: BodyId,
    pub body_name: String,
    /// Initial centre in the body frame (m).
    pub location: [f64; 3],
    pub radius: f64,
    pub foot: Foot,
}

/// The spheres and the initial common contact parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct ContactSetup {
    pub spheres: Vec<StudySphere>,
    /// Floor plane y = `floor_height_m`, normal +y (the model's ground frame is Y up).
    pub floor_height_m: f64,
    /// Initial stiffness/dissipation and the fixed friction and smoothing constants.
    pub parameters: SmoothContactParameters<f64>,
}

impl ContactSetup {
    /// Feet that carry at least one sphere, right first.
    pub fn feet(&self) -> Vec<Foot> {
        [Foot::Right, Foot::Left]
            .into_iter()
            .filter(|f| self.spheres.iter().any(|s| s.foot == *f))
            .collect()
    }

    /// The spheres as the problem layer's contact over `feet` (named `r`, `l`; each foot's
    /// floor at `floor_height_m`), with the given GRF controls and free parameters.
    pub fn foot_contact(
        &self,
        feet: &[Foot],
        grf_controls: msk::GrfControls,
        free: msk::FreeContact,
    ) -> msk::FootContact {
        msk::FootContact {
            feet: feet
                .iter()
                .map(|f| f.suffix().trim_start_matches('_').to_string())
                .collect(),
            spheres: self
                .spheres
                .iter()
                .map(|s| msk::StudySphere {
                    name: s.name.clone(),
                    body: s.body,
                    location: s.location,
                    radius: s.radius,
                    foot: feet.iter().position(|f| *f == s.foot).unwrap_or(0),
                    own: None,
                })
                .collect(),
            floor_heights_m: vec![self.floor_height_m; feet.len()],
            parameters: self.parameters,
            grf_controls,
            free,
        }
    }
}

/// The targets of the tracking problem and everything needed to evaluate them.
#[derive(Clone, Debug)]
pub struct Experiment {
    pub model: Model,
    pub model_path: PathBuf,
    /// Tracked window [t0, t1] (s).
    pub window: (f64, f64),
    /// The foot whose stance is tracked (for the GRF rows of the RMSE table).
    pub stance_foot: Foot,
    /// Mesh node times (the transcription's state nodes for trapezoidal collocation).
    pub node_times: Vec<f64>,
    /// Every time at which targets are evaluated (nodes and, for Radau, collocation points),
    /// sorted; `targets[k]` holds [q (nq), q̇ (nq), q̈ (nq), GRF (3 per foot of `feet`)].
    pub target_times: Vec<f64>,
    pub targets: Vec<Vec<f64>>,
    /// Feet with spheres, in the order of the GRF block of each target row.
    pub feet: Vec<Foot>,
    /// Data range of each coordinate and speed over the window (floored), for bounds and
    /// normalisation.
    pub q_min: Vec<f64>,
    pub q_max: Vec<f64>,
    pub qdot_min: Vec<f64>,
    pub qdot_max: Vec<f64>,
    pub qddot_min: Vec<f64>,
    pub qddot_max: Vec<f64>,
    /// Body weight m·|g| (N): the unit of the GRF rows.
    pub body_weight_n: f64,
    pub contact: ContactSetup,
}

impl Experiment {
    pub fn nq(&self) -> usize {
        self.model.nq()
    }

    /// Whether coordinate `i` belongs to a joint whose parent is ground (the pelvis's six).
    pub fn is_pelvis_coordinate(&self, i: usize) -> bool {
        let m = &self.model;
        m.joints[m.coordinates[i].joint.0].parent.0 == 0
    }

    /// The coordinates of the joints whose parent is ground (the pelvis's six).
    pub fn pelvis_coordinates(&self) -> Vec<usize> {
        (0..self.nq())
            .filter(|&i| self.is_pelvis_coordinate(i))
            .collect()
    }

    /// What the Hicks et al. residual thresholds scale with: the peak of the measured net
    /// external force (every foot's GRF summed) and the mean centre-of-mass height above the
    /// floor, over the splined data's samples in the window.
    pub fn residual_scale(&self) -> crate::residuals::ResidualScale {
        let nq = self.nq();
        let peak = self
            .targets
            .iter()
            .map(|row| {
                let mut total = [0.0; 3];
                for (k, v) in row[3 * nq..].iter().enumerate() {
                    total[k % 3] += v;
                }
                total.iter().map(|x| x * x).sum::<f64>().sqrt()
            })
            .fold(0.0, f64::max);
        let mut data = model::multibody::Data::<f64>::new(&self.model);
        let height: f64 = self
            .targets
            .iter()
            .map(|row| {
                model::multibody::forward_kinematics_position(&self.model, &mut data, &row[..nq]);
                model::multibody::center_of_mass(&self.model, &data).y - self.contact.floor_height_m
            })
            .sum();
        crate::residuals::ResidualScale {
            peak_external_force_n: peak,
            com_height_m: height / self.targets.len().max(1) as f64,
        }
    }

    /// The target row at (or nearest to) time `t`.
    pub fn targets_at(&self, t: f64) -> &[f64] {
        let k = self.target_times.partition_point(|&x| x < t);
        let k = if k == 0 {
            0
        } else if k >= self.target_times.len() {
            self.target_times.len() - 1
        } else if (self.target_times[k] - t).abs() < (t - self.target_times[k - 1]).abs() {
            k
        } else {
            k - 1
        };
        &self.targets[k]
    }

    /// Load, window, filter, spline and sample everything the study names, checking every
    /// input before any solving.
    pub fn load(study: &Study) -> Result<Experiment, TrackingError> {
        let model = osim::model_reader::read_model(&study.model.path).map_err(|e| {
            TrackingError::Model {
                path: study.model.path.clone(),
                message: e.to_string(),
            }
        })?;
        check_joints(&model, &study.model.path)?;
        let (motion, motion_path) = match (&study.motion.ik, &study.motion.markers) {
            (Some(ik), _) => {
                let motion = analysis::ik::read_coordinates_si(&model, ik).map_err(|e| {
                    TrackingError::Input {
                        file: ik.clone(),
                        message: e.to_string(),
                    }
                })?;
                (motion, ik.clone())
            }
            (None, Some(markers)) => {
                let setup = study
                    .motion
                    .ik_setup
                    .as_ref()
                    .ok_or_else(|| TrackingError::Input {
                        file: study.source.clone(),
                        message: "`motion.markers` needs `motion.ik_setup`".into(),
                    })?;
                (
                    motion_from_markers(&model, study, markers, setup)?,
                    markers.clone(),
                )
            }
            (None, None) => {
                return Err(TrackingError::Input {
                    file: study.source.clone(),
                    message: "`motion` needs `ik`, or `markers` and `ik_setup`".into(),
                })
            }
        };
        let grf = osim::table::read_table(&study.grf.file).map_err(|e| TrackingError::Input {
            file: study.grf.file.clone(),
            message: e.to_string(),
        })?;
        Self::from_tables(study, model, &motion, &motion_path, &grf)
    }

    /// As [`Experiment::load`], with the model and tables already read (`motion` in SI).
    pub fn from_tables(
        study: &Study,
        model: Model,
        motion: &osim::table::Table,
        motion_path: &Path,
        grf: &osim::table::Table,
    ) -> Result<Experiment, TrackingError> {
        let nq = model.nq();
        let grf_path = study.grf.file.clone();
        let bad_motion = |message: String| TrackingError::Input {
            file: motion_path.to_path_buf(),
            message,
        };
        if motion.time.len() < 2 * KINEMATICS_SPLINE_DEGREE {
            return Err(bad_motion(format!(
                "{} rows: too few to spline",
                motion.time.len()
            )));
        }
        let columns: Vec<usize> = model
            .coordinates
            .iter()
            .map(|c| {
                motion
                    .column_index(&c.name)
                    .ok_or_else(|| bad_motion(format!("has no column for coordinate `{}`", c.name)))
            })
            .collect::<Result<_, _>>()?;
        let (m0, m1) = (motion.time[0], motion.time[motion.time.len() - 1]);

        // Per-foot vertical force, raw, for the window.
        let foot_prefixes = |foot: Foot| match foot {
            Foot::Right => &study.grf.right_prefixes,
            Foot::Left => &study.grf.left_prefixes,
        };
        let foot_force = |foot: Foot| -> Result<[Vec<f64>; 3], TrackingError> {
            let mut sum = [
                vec![0.0; grf.time.len()],
                vec![0.0; grf.time.len()],
                vec![0.0; grf.time.len()],
            ];
            for prefix in foot_prefixes(foot) {
                for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                    let label = format!("{prefix}ground_force_v{axis}");
                    let c = grf
                        .column_index(&label)
                        .ok_or_else(|| TrackingError::Input {
                            file: grf_path.clone(),
                            message: format!(
                                "has no column `{label}` (plate prefix `{prefix}` of the {} foot \
                                 in `grf.{}_prefixes` of the study)",
                                foot_word(foot),
                                foot_word(foot)
                            ),
                        })?;
                    for (r, row) in grf.data.iter().enumerate() {
                        sum[k][r] += row[c];
                    }
                }
            }
            Ok(sum)
        };
        let stance_foot = study.window.foot;
        let stance_force = foot_force(stance_foot)?;
        if grf.time.len() < 2 {
            return Err(TrackingError::Input {
                file: grf_path.clone(),
                message: "has fewer than 2 rows".into(),
            });
        }
        let (g0, g1) = (grf.time[0], grf.time[grf.time.len() - 1]);
        let threshold = study.window.threshold_n;
        let prefixes = foot_prefixes(stance_foot).join("`, `");
        let window = match study.window.time {
            TimeWindow::Explicit { t0, t1 } => (t0, t1),
            TimeWindow::Auto => stance_window(&grf.time, &stance_force[1], threshold, (m0, m1))
                .ok_or_else(|| TrackingError::NoContact {
                    file: grf_path.clone(),
                    message: format!(
                        "no {} stance (vertical force on plates `{prefixes}` rising above \
                         {threshold} N and falling back) within the motion's time range \
                         [{m0}, {m1}] s",
                        foot_word(stance_foot)
                    ),
                })?,
        };
        let (t0, t1) = window;
        if t0 < m0 - 1e-9 || t1 > m1 + 1e-9 {
            return Err(bad_motion(format!(
                "covers [{m0}, {m1}] s, which does not contain the tracked window [{t0}, {t1}] s"
            )));
        }
        if t0 < g0 - 1e-9 || t1 > g1 + 1e-9 || g0 > m0 + 1e-9 || g1 < m1 - 1e-9 {
            return Err(TrackingError::Input {
                file: grf_path.clone(),
                message: format!(
                    "covers [{g0}, {g1}] s, which does not cover the motion `{}` ([{m0}, {m1}] \
                     s) and the tracked window [{t0}, {t1}] s",
                    motion_path.display()
                ),
            });
        }
        let peak = grf
            .time
            .iter()
            .zip(&stance_force[1])
            .filter(|(t, _)| **t >= t0 && **t <= t1)
            .map(|(_, f)| *f)
            .fold(f64::NEG_INFINITY, f64::max);
        if peak.is_nan() || peak <= threshold {
            return Err(TrackingError::NoContact {
                file: grf_path.clone(),
                message: format!(
                    "the window [{t0}, {t1}] s has no force-plate contact of the {} foot \
                     (vertical force on plates `{prefixes}` never exceeds {threshold} N)",
                    foot_word(stance_foot)
                ),
            });
        }

        // Kinematics: filter, spline, sample.
        let fs_motion = 1.0
            / signal::uniform_step(&motion.time)
                .map_err(|e| bad_motion(format!("time column is not uniformly sampled: {e}")))?;
        let grf_step = signal::uniform_step(&grf.time).map_err(|e| TrackingError::Input {
            file: grf_path.clone(),
            message: format!("time column is not uniformly sampled: {e}"),
        })?;
        let filter =
            |fs: f64| Butterworth::lowpass(study.filter.order / 2, study.filter.cutoff_hz, fs);
        let contact = contact_setup(study, &model)?;
        let feet = contact.feet();
        let (node_times, target_times) = grid(study, t0, t1);
        let nt = target_times.len();
        let ngrf = 3 * feet.len();
        let mut targets = vec![vec![0.0; 3 * nq + ngrf]; nt];
        let mut q_min = vec![f64::INFINITY; nq];
        let mut q_max = vec![f64::NEG_INFINITY; nq];
        let mut qdot_min = q_min.clone();
        let mut qdot_max = q_max.clone();
        let mut qddot_min = q_min.clone();
        let mut qddot_max = q_max.clone();
        for (i, &c) in columns.iter().enumerate() {
            let raw: Vec<f64> = motion.data.iter().map(|r| r[c]).collect();
            let name = &model.coordinates[i].name;
            let smooth = if study.filter.kinematics {
                signal::zero_lag(&filter(fs_motion), &raw)
                    .map_err(|e| bad_motion(format!("filtering coordinate `{name}`: {e}")))?
            } else {
                raw
            };
            let spline = BSpline::interpolate(&motion.time, &smooth, KINEMATICS_SPLINE_DEGREE)
                .map_err(|e| bad_motion(format!("splining coordinate `{name}`: {e}")))?;
            for (k, &t) in target_times.iter().enumerate() {
                let (v, d1, d2) = (
                    spline.value(t),
                    spline.derivative(1, t),
                    spline.derivative(2, t),
                );
                targets[k][i] = v;
                targets[k][nq + i] = d1;
                targets[k][2 * nq + i] = d2;
                q_min[i] = q_min[i].min(v);
                q_max[i] = q_max[i].max(v);
                qdot_min[i] = qdot_min[i].min(d1);
                qdot_max[i] = qdot_max[i].max(d1);
                qddot_min[i] = qddot_min[i].min(d2);
                qddot_max[i] = qddot_max[i].max(d2);
            }
        }
        // GRF: filter per component, interpolate linearly at the target times.
        for (fi, &foot) in feet.iter().enumerate() {
            let force = if foot == stance_foot {
                stance_force.clone()
            } else {
                foot_force(foot)?
            };
            for (k, component) in force.iter().enumerate() {
                let smooth = if study.filter.grf {
                    signal::zero_lag(&filter(1.0 / grf_step), component).map_err(|e| {
                        TrackingError::Input {
                            file: grf_path.clone(),
                            message: format!("filtering the {} foot's GRF: {e}", foot_word(foot)),
                        }
                    })?
                } else {
                    component.clone()
                };
                for (r, &t) in target_times.iter().enumerate() {
                    targets[r][3 * nq + 3 * fi + k] = interpolate(&grf.time, &smooth, t);
                }
            }
        }
        let body_weight_n = model.total_mass() * model.gravity.norm();
        Ok(Experiment {
            model_path: study.model.path.clone(),
            model,
            window,
            stance_foot,
            node_times,
            target_times,
            targets,
            feet,
            q_min,
            q_max,
            qdot_min,
            qdot_max,
            qddot_min,
            qddot_max,
            body_weight_n,
            contact,
        })
    }
}

/// The study's motion from marker trajectories: OpenSim's IK (the setup's marker and
/// coordinate tasks, weights, accuracy and time range; its own model, marker and output files
/// are replaced by the study's), solved in memory, as a coordinate table in SI units.
fn motion_from_markers(
    model: &Model,
    study: &Study,
    markers: &Path,
    setup_path: &Path,
) -> Result<osim::table::Table, TrackingError> {
    let setup_error = |message: String| TrackingError::Input {
        file: setup_path.to_path_buf(),
        message,
    };
    let setup = match osim::setup::read_tool_setup(setup_path) {
        Ok(osim::setup::ToolSetup::InverseKinematics(s)) => s,
        Ok(_) => return Err(setup_error("is not an InverseKinematicsTool setup".into())),
        Err(e) => return Err(setup_error(e.to_string())),
    };
    let run = analysis::ik::IkRun::from_setup(
        &setup,
        Some(study.model.path.clone()),
        Some(markers.to_path_buf()),
        Some(PathBuf::from("unused.mot")),
    )
    .map_err(|e| setup_error(e.to_string()))?;
    let result = analysis::ik::solve_run(&run, model, &mut |_, _| {}).map_err(|e| {
        let file = match (&e, &run.coordinate_file) {
            (analysis::ik::IkError::Table(_), Some(coordinates)) => coordinates.clone(),
            _ => markers.to_path_buf(),
        };
        TrackingError::Input {
            file,
            message: e.to_string(),
        }
    })?;
    let mut motion = osim::table::Table::new("Coordinates", result.coordinate_names);
    motion.in_degrees = Some(false);
    motion.time = result.time;
    motion.data = result.q;
    Ok(motion)
}

pub(crate) fn foot_word(foot: Foot) -> &'static str {
    match foot {
        Foot::Right => "right",
        Foot::Left => "left",
    }
}

/// The tracking problem needs u = q̇ (every joint a `CustomJoint`-like mobilizer).
fn check_joints(model: &Model, path: &Path) -> Result<(), TrackingError> {
    for j in &model.joints {
        if matches!(
            j.kind,
            JointKind::Ball | JointKind::Free | JointKind::Ellipsoid { .. }
        ) {
            return Err(TrackingError::Model {
                path: path.to_path_buf(),
                message: format!(
                    "joint `{}` is a {}: its speeds are not coordinate rates, which the \
                     tracking problem (states q, q̇) assumes",
                    j.name, j.type_name
                ),
            });
        }
    }
    Ok(())
}

/// First touchdown-to-take-off of `force` (vertical, N) crossing `threshold` inside `range`,
/// crossings interpolated linearly between samples.
pub fn stance_window(
    time: &[f64],
    force: &[f64],
    threshold: f64,
    range: (f64, f64),
) -> Option<(f64, f64)> {
    let cross = |k: usize| {
        let (fa, fb) = (force[k - 1] - threshold, force[k] - threshold);
        let w = if fb != fa { -fa / (fb - fa) } else { 0.0 };
        time[k - 1] + w * (time[k] - time[k - 1])
    };
    let mut touchdown = None;
    for k in 1..time.len() {
        if time[k] < range.0 || time[k - 1] > range.1 {
            continue;
        }
        let (above_before, above) = (force[k - 1] > threshold, force[k] > threshold);
        match touchdown {
            None if !above_before && above => touchdown = Some(cross(k)),
            Some(td) if above_before && !above => {
                let to = cross(k);
                return (td >= range.0 && to <= range.1).then_some((td, to));
            }
            _ => {}
        }
    }
    None
}

/// Linear interpolation of `(x, y)` at `t` (clamped at the ends).
pub fn interpolate(x: &[f64], y: &[f64], t: f64) -> f64 {
    let k = x.partition_point(|&v| v <= t).clamp(1, x.len() - 1);
    let (xa, xb) = (x[k - 1], x[k]);
    let w = if xb > xa {
        ((t - xa) / (xb - xa)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    y[k - 1] * (1.0 - w) + y[k] * w
}

/// Node times (uniform mesh) and every time the transcription evaluates (Radau adds its
/// collocation points).
fn grid(study: &Study, t0: f64, t1: f64) -> (Vec<f64>, Vec<f64>) {
    let n = study.transcription.nodes;
    let nodes: Vec<f64> = (0..n)
        .map(|k| t0 + (t1 - t0) * k as f64 / (n - 1) as f64)
        .collect();
    let mut all = nodes.clone();
    if study.transcription.scheme == Scheme::LegendreGaussRadau {
        let c = ocp::collocation::Collocation::flipped_radau(study.transcription.degree);
        for w in nodes.windows(2) {
            for s in &c.nodes[1..] {
                all.push(w[0] + s * (w[1] - w[0]));
            }
        }
        all.sort_by(f64::total_cmp);
        all.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    }
    (nodes, all)
}

/// The spheres the study names (or every sphere of the model's smooth contact forces) and
/// their initial parameters: the study's values, else the model's `SmoothSphereHalfSpaceForce`.
fn contact_setup(study: &Study, model: &Model) -> Result<ContactSetup, TrackingError> {
    let c = &study.contact;
    let smooth: Vec<_> = model
        .forces
        .iter()
        .filter_map(|f| match f {
            ForceElement::SmoothSphereHalfSpace(s) => Some(s),
            _ => None,
        })
        .collect();
    let names: Vec<String> = if c.spheres.is_empty() {
        smooth.iter().map(|s| s.sphere.clone()).collect()
    } else {
        c.spheres.clone()
    };
    let model_err = |message: String| TrackingError::Model {
        path: study.model.path.clone(),
        message,
    };
    if names.is_empty() {
        return Err(model_err(
            "has no SmoothSphereHalfSpaceForce and the study lists no `contact.spheres`".into(),
        ));
    }
    let mut spheres = Vec::new();
    for name in &names {
        let g = model
            .contact_geometry
            .iter()
            .find(|g| &g.name == name)
            .ok_or_else(|| {
                model_err(format!(
                    "has no ContactSphere `{name}`, which `contact.spheres` of study `{}` names",
                    study.source.display()
                ))
            })?;
        let ContactShape::Sphere { radius } = g.shape else {
            return Err(model_err(format!(
                "contact geometry `{name}` is not a ContactSphere"
            )));
        };
        let body_name = model.bodies[g.body.0].name.clone();
        let foot = if body_name.ends_with(Foot::Right.suffix()) {
            Foot::Right
        } else if body_name.ends_with(Foot::Left.suffix()) {
            Foot::Left
        } else {
            return Err(model_err(format!(
                "ContactSphere `{name}` is on body `{body_name}`, which has no `_r`/`_l` side"
            )));
        };
        spheres.push(StudySphere {
            name: name.clone(),
            body: g.body,
            body_name,
            location: [g.location.x, g.location.y, g.location.z],
            radius,
            foot,
        });
    }
    let force_of = smooth.iter().find(|s| names.contains(&s.sphere));
    let from_model =
        |what: &str,
         value: Option<f64>,
         get: fn(&model::multibody::SmoothSphereHalfSpaceForceSpec) -> f64| {
            value.or_else(|| force_of.map(|f| get(f))).ok_or_else(|| {
                model_err(format!(
                    "has no SmoothSphereHalfSpaceForce on the study's spheres to take `{what}` \
                     from: give `contact.{what}` in the study"
                ))
            })
        };
    let stiffness = from_model("stiffness", c.stiffness, |f| f.stiffness)?;
    let dissipation = from_model("dissipation", c.dissipation, |f| f.dissipation)?;
    study
        .check_initial_contact(Some(stiffness), Some(dissipation))
        .map_err(TrackingError::Study)?;
    let floor_height_m = match c.floor_height_m {
        Some(y) => y,
        None => model
            .contact_geometry
            .iter()
            .find(|g| {
                matches!(g.shape, ContactShape::HalfSpace)
                    && force_of.is_some_and(|f| f.half_space == g.name)
                    && g.body == BodyId(0)
            })
            .map(|g| g.location.y)
            .ok_or_else(|| {
                model_err(
                    "has no ground ContactHalfSpace used by the spheres' forces: give \
                     `contact.floor_height_m` in the study"
                        .into(),
                )
            })?,
    };
    let mut parameters = SmoothContactParameters::haralabidis2022(stiffness, dissipation);
    if let Some(f) = force_of {
        parameters.static_friction = f.static_friction;
        parameters.dynamic_friction = f.dynamic_friction;
        parameters.viscous_friction = f.viscous_friction;
        parameters.transition_velocity = f.transition_velocity;
        parameters.constant_contact_force = f.constant_contact_force;
        parameters.hertz_smoothing = f.hertz_smoothing;
        parameters.hunt_crossley_smoothing = f.hunt_crossley_smoothing;
    }
    for (value, slot) in [
        (c.static_friction, &mut parameters.static_friction),
        (c.dynamic_friction, &mut parameters.dynamic_friction),
        (c.viscous_friction, &mut parameters.viscous_friction),
        (c.transition_velocity, &mut parameters.transition_velocity),
    ] {
        if let Some(v) = value {
            *slot = v;
        }
    }
    Ok(ContactSetup {
        spheres,
        floor_height_m,
        parameters,
    })
}

/// Whether a coordinate is rotational (degrees at the I/O edges) or not (metres, or a
/// Coupled coordinate's own units, written as they stand, as OpenSim does).
pub fn is_rotational(model: &Model, i: usize) -> bool {
    model.coordinates[i].motion_type.is_rotational()
}
