//! The 2022 paper's outcome measures ("Outcome measures" in its Methods; sign conventions of its
//! Figure 5 and 6 captions), for a tracking solution, a prediction or measured data alike: one
//! [`Trajectory`] in, one [`Outcomes`] out.
//!
//! - Performance (Figure 3): the average horizontal external power, the rate of change of the
//!   horizontal kinetic energy of the centre of mass between start and end,
//!   ½ m (v_end² − v_start²) / T; the terminal horizontal CoM velocity v_end; the duration T.
//! - Horizontal impulses per stance (Figure 4), trapezoidal quadrature of the anterior–posterior
//!   GRF over the stance: net ∫F_x, propulsive ∫max(F_x, 0), braking ∫min(F_x, 0) (negative);
//!   stance duration (Figure 5). A stance is the span from the first to the last sample whose
//!   vertical force exceeds the threshold.
//! - Touchdown kinematics (Figure 5): the horizontal velocity of the foot (the calcaneus centre
//!   of mass) and the horizontal distance foot − CoM (positive: the foot ahead of the CoM).
//! - Take-off angles (Figure 6): hip flexion–extension and knee angles as the model's
//!   coordinates (hip extension and knee flexion negative); thigh (femur) and trunk (torso)
//!   segment angles about the global z axis from the vertical, counter-clockwise positive (so a
//!   negative thigh angle is extension and a negative trunk angle forward inclination); and the
//!   trunk–thigh angle 180° + θ_thigh − θ_trunk (above 180°: the thigh ahead of the trunk line,
//!   front-side mechanics, Figure 7). Degrees.
//! - Peak net moments during each stance (Figure 9), both sides: ankle dorsiflexor (max of
//!   `ankle_angle`) and plantarflexor (−min), knee extensor (max of `knee_angle`) and flexor
//!   (−min), hip flexor (max of `hip_flexion`) and extensor (−min), all as positive magnitudes
//!   (N·m).

use model::multibody::{center_of_mass, center_of_mass_velocity, forward_kinematics, Data};
use model::Model;
use serde::{Deserialize, Serialize};
use spatial::Vec3;
use std::collections::BTreeMap;

/// A motion with its ground reaction forces and net moments, sampled at `time`.
pub struct Trajectory<'a> {
    pub time: &'a [f64],
    /// Coordinates and speeds per sample (model order, SI).
    pub q: &'a [Vec<f64>],
    pub v: &'a [Vec<f64>],
    /// Per foot: its name (`r`, `l`), its calcaneus body and its GRF per sample (N, ground).
    pub feet: Vec<FootSeries<'a>>,
    /// Net generalised forces per sample (model order; N·m for the rotational coordinates).
    pub net_moments: &'a [Vec<f64>],
    /// Vertical force (N) above which a foot is in stance.
    pub stance_threshold_n: f64,
}

pub struct FootSeries<'a> {
    pub name: String,
    pub calcaneus: model::BodyId,
    pub grf: &'a [[f64; 3]],
}

/// Impulses and duration of one stance (N·s, s).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StanceImpulses {
    pub net_ns: f64,
    pub propulsive_ns: f64,
    pub braking_ns: f64,
    pub duration_s: f64,
}

/// Touchdown kinematics of one foot.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Touchdown {
    pub foot_velocity_m_s: f64,
    pub com_foot_distance_m: f64,
}

/// Take-off angles of one side (degrees).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TakeoffAngles {
    pub hip_flexion_deg: f64,
    pub knee_angle_deg: f64,
    pub thigh_deg: f64,
    pub trunk_deg: f64,
    pub trunk_thigh_deg: f64,
}

/// Every outcome measure of one trajectory (`summary.json` keys).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Outcomes {
    pub power_w: f64,
    pub terminal_com_velocity_m_s: f64,
    pub initial_com_velocity_m_s: f64,
    pub duration_s: f64,
    /// Per foot with a stance in the trajectory.
    pub impulses: BTreeMap<String, StanceImpulses>,
    /// Per foot with a stance, at its first stance sample (the trajectory's first sample when
    /// it starts at that foot's touchdown, as the 2022 window does).
    pub touchdown: BTreeMap<String, Touchdown>,
    /// Per foot with a stance, at its last stance sample.
    pub takeoff_angles: BTreeMap<String, TakeoffAngles>,
    /// `<ankle|knee|hip>_<foot>_<dorsiflexor|plantarflexor|extensor|flexor>_nm` over that foot's
    /// stance.
    pub peak_moments: BTreeMap<String, f64>,
}

#[derive(Debug, thiserror::Error)]
pub enum OutcomeError {
    #[error("the trajectory needs at least two samples of increasing time")]
    TooShort,
    #[error("the model has no {0}")]
    Missing(String),
}

/// The samples [first, last] of the stance of `grf` (vertical above `threshold`), if any.
fn stance(grf: &[[f64; 3]], threshold: f64) -> Option<(usize, usize)> {
    let first = grf.iter().position(|f| f[1] > threshold)?;
    let last = grf.iter().rposition(|f| f[1] > threshold)?;
    Some((first, last))
}

/// ∫ f dt by the trapezoidal rule over samples [a, b].
fn trapezoid(time: &[f64], f: impl Fn(usize) -> f64, a: usize, b: usize) -> f64 {
    (a..b)
        .map(|k| 0.5 * (time[k + 1] - time[k]) * (f(k) + f(k + 1)))
        .sum()
}

/// Angle (rad) of a body's y axis from the vertical about the global z axis, counter-clockwise
/// positive.
fn segment_angle(data: &Data<f64>, body: model::BodyId) -> f64 {
    let axis = data.world_from_body[body.0]
        .rotation
        .mul_vec(&Vec3::new(0.0, 1.0, 0.0));
    (-axis.x).atan2(axis.y)
}

/// The CoM position and velocity at sample `k`, after a kinematics pass of `data` there.
fn com_at(
    model: &Model,
    data: &mut Data<f64>,
    t: &Trajectory<'_>,
    k: usize,
) -> (Vec3<f64>, Vec3<f64>) {
    forward_kinematics(model, data, &t.q[k], &t.v[k]);
    (
        center_of_mass(model, data),
        center_of_mass_velocity(model, data),
    )
}

impl Outcomes {
    pub fn compute(model: &Model, t: &Trajectory<'_>) -> Result<Self, OutcomeError> {
        let n = t.time.len();
        if n < 2 || t.time.windows(2).any(|w| w[1] <= w[0]) {
            return Err(OutcomeError::TooShort);
        }
        let coordinate = |name: &str| {
            model
                .coordinate_id(name)
                .map(|c| c.0)
                .ok_or_else(|| OutcomeError::Missing(format!("coordinate `{name}`")))
        };
        let body = |name: &str| {
            model
                .body_id(name)
                .ok_or_else(|| OutcomeError::Missing(format!("body `{name}`")))
        };
        let mut data = Data::new(model);
        let mass = model.total_mass();
        let v0 = com_at(model, &mut data, t, 0).1.x;
        let v1 = com_at(model, &mut data, t, n - 1).1.x;
        let duration = t.time[n - 1] - t.time[0];
        let mut out = Outcomes {
            power_w: 0.5 * mass * (v1 * v1 - v0 * v0) / duration,
            terminal_com_velocity_m_s: v1,
            initial_com_velocity_m_s: v0,
            duration_s: duration,
            ..Default::default()
        };
        let torso = body("torso")?;
        for foot in &t.feet {
            let Some((a, b)) = stance(foot.grf, t.stance_threshold_n) else {
                continue;
            };
            let fx = |k: usize| foot.grf[k][0];
            out.impulses.insert(
                foot.name.clone(),
                StanceImpulses {
                    net_ns: trapezoid(t.time, fx, a, b),
                    propulsive_ns: trapezoid(t.time, |k| fx(k).max(0.0), a, b),
                    braking_ns: trapezoid(t.time, |k| fx(k).min(0.0), a, b),
                    duration_s: t.time[b] - t.time[a],
                },
            );
            let s = &foot.name;
            {
                let (com, _) = com_at(model, &mut data, t, a);
                let calcn = foot.calcaneus;
                let c = model.bodies[calcn.0].mass_center;
                let p = model::multibody::station_position(&data, calcn, &c);
                let vel = model::multibody::station_velocity(&data, calcn, &c);
                out.touchdown.insert(
                    s.clone(),
                    Touchdown {
                        foot_velocity_m_s: vel.x,
                        com_foot_distance_m: p.x - com.x,
                    },
                );
            }
            {
                let hip = coordinate(&format!("hip_flexion_{s}"))?;
                let knee = coordinate(&format!("knee_angle_{s}"))?;
                com_at(model, &mut data, t, b);
                let thigh = segment_angle(&data, body(&format!("femur_{s}"))?).to_degrees();
                let trunk = segment_angle(&data, torso).to_degrees();
                out.takeoff_angles.insert(
                    s.clone(),
                    TakeoffAngles {
                        hip_flexion_deg: t.q[b][hip].to_degrees(),
                        knee_angle_deg: t.q[b][knee].to_degrees(),
                        thigh_deg: thigh,
                        trunk_deg: trunk,
                        trunk_thigh_deg: 180.0 + thigh - trunk,
                    },
                );
            }
            for (joint, c, positive, negative) in [
                (
                    "ankle",
                    format!("ankle_angle_{s}"),
                    "dorsiflexor",
                    "plantarflexor",
                ),
                ("knee", format!("knee_angle_{s}"), "extensor", "flexor"),
                ("hip", format!("hip_flexion_{s}"), "flexor", "extensor"),
            ] {
                let c = coordinate(&c)?;
                let series = (a..=b).map(|k| t.net_moments[k][c]);
                let max = series.clone().fold(f64::NEG_INFINITY, f64::max);
                let min = series.fold(f64::INFINITY, f64::min);
                out.peak_moments
                    .insert(format!("{joint}_{s}_{positive}_nm"), max.max(0.0));
                out.peak_moments
                    .insert(format!("{joint}_{s}_{negative}_nm"), (-min).max(0.0));
            }
        }
        Ok(out)
    }
}
