//! The RMSE table of the 2018 abstract (Table 1) and its text layout.
//!
//! How each row is computed (the abstract's caption: "maximum displacement and velocity errors
//! are presented for the kinematics comparison"): for every coordinate, the root mean square
//! over the mesh nodes of the stance of (simulated − experimental), where experimental means the
//! tracked data (filtered, B-splined IK and its derivative at the nodes); then the **maximum**
//! over the coordinates of the group:
//! - pelvis orientation / translation: the rotational / translational coordinates of the joint
//!   between ground and the root body (`pelvis_tilt`, `pelvis_list`, `pelvis_rotation` /
//!   `pelvis_tx`, `pelvis_ty`, `pelvis_tz`), in degrees / centimetres, and their speeds in °/s /
//!   m/s;
//! - joint angles: every other rotational coordinate, degrees, and speeds in °/s.
//!
//! GRF rows: the RMSE over the nodes of each component of the stance foot's resultant (model
//! contact forces at the solution vs the filtered plate data), in body weights (m·|g|):
//! anterior–posterior = ground x, vertical = y, medio-lateral = z.

use model::Model;
use serde::Serialize;

/// The rows of Table 1, in its units.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RmseTable {
    pub pelvis_orientation_deg: f64,
    pub pelvis_translation_cm: f64,
    pub joint_angle_deg: f64,
    pub pelvis_orientation_velocity_deg_s: f64,
    pub pelvis_translation_velocity_m_s: f64,
    pub joint_angular_velocity_deg_s: f64,
    pub grf_ap_bw: f64,
    pub grf_vertical_bw: f64,
    pub grf_ml_bw: f64,
}

impl RmseTable {
    /// Table 1 of the 2018 abstract.
    pub const ABSTRACT_2018: RmseTable = RmseTable {
        pelvis_orientation_deg: 2.0,
        pelvis_translation_cm: 0.81,
        joint_angle_deg: 1.0,
        pelvis_orientation_velocity_deg_s: 23.0,
        pelvis_translation_velocity_m_s: 0.24,
        joint_angular_velocity_deg_s: 25.0,
        grf_ap_bw: 0.07,
        grf_vertical_bw: 0.14,
        grf_ml_bw: 0.01,
    };

    /// (label, value, unit) of every row, in Table 1's order.
    pub fn rows(&self) -> [(&'static str, f64, &'static str); 9] {
        [
            ("Pelvis Orientation", self.pelvis_orientation_deg, "deg"),
            ("Pelvis Translation", self.pelvis_translation_cm, "cm"),
            ("Joint Angle", self.joint_angle_deg, "deg"),
            (
                "Pelvis Orientation Velocity",
                self.pelvis_orientation_velocity_deg_s,
                "deg/s",
            ),
            (
                "Pelvis Translation Velocity",
                self.pelvis_translation_velocity_m_s,
                "m/s",
            ),
            (
                "Joint Angular Velocity",
                self.joint_angular_velocity_deg_s,
                "deg/s",
            ),
            ("Ant-Post GRF", self.grf_ap_bw, "BW"),
            ("Vertical GRF", self.grf_vertical_bw, "BW"),
            ("Med-Lat GRF", self.grf_ml_bw, "BW"),
        ]
    }

    /// The table as text, with Table 1 of the abstract beside it when `reference` is given.
    pub fn format(&self, reference: Option<&RmseTable>) -> String {
        let mut s = String::new();
        match reference {
            Some(_) => s.push_str(&format!(
                "{:<30} {:>12} {:>12}  {}\n",
                "Variable", "RMSE", "Table 1", "unit"
            )),
            None => s.push_str(&format!("{:<30} {:>12}  {}\n", "Variable", "RMSE", "unit")),
        }
        let reference_rows = reference.map(|r| r.rows());
        for (k, (label, value, unit)) in self.rows().iter().enumerate() {
            match &reference_rows {
                Some(r) => s.push_str(&format!(
                    "{label:<30} {value:>12.4} {:>12.4}  {unit}\n",
                    r[k].1
                )),
                None => s.push_str(&format!("{label:<30} {value:>12.4}  {unit}\n")),
            }
        }
        s
    }

    /// `true` when every row is at most the reference's.
    pub fn at_least_as_good_as(&self, reference: &RmseTable) -> bool {
        self.rows()
            .iter()
            .zip(reference.rows())
            .all(|(a, b)| a.1 <= b.1)
    }
}

/// Root mean square of `a − b`.
pub fn rmse(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "rmse of series of different lengths");
    if a.is_empty() {
        return 0.0;
    }
    (a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>() / a.len() as f64).sqrt()
}

/// Which row group a coordinate belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CoordinateGroup {
    PelvisOrientation,
    PelvisTranslation,
    JointAngle,
    /// Translational and Coupled coordinates of non-root joints (none in the sprint models):
    /// not angles in degrees, so not in Table 1.
    Other,
}

/// The group of every coordinate (see the module doc).
pub fn coordinate_groups(model: &Model) -> Vec<CoordinateGroup> {
    model
        .coordinates
        .iter()
        .map(|c| {
            let root = model.joints[c.joint.0].parent.0 == 0;
            let rotational = c.motion_type.is_rotational();
            match (root, rotational) {
                (true, true) => CoordinateGroup::PelvisOrientation,
                (true, false) => CoordinateGroup::PelvisTranslation,
                (false, true) => CoordinateGroup::JointAngle,
                (false, false) => CoordinateGroup::Other,
            }
        })
        .collect()
}

/// The series one RMSE table compares, node-major (`q[node][coordinate]`), SI units.
pub struct RmseInput<'a> {
    pub sim_q: &'a [Vec<f64>],
    pub sim_qdot: &'a [Vec<f64>],
    pub exp_q: &'a [Vec<f64>],
    pub exp_qdot: &'a [Vec<f64>],
    /// Stance foot's force, ground frame (N).
    pub sim_grf: &'a [[f64; 3]],
    pub exp_grf: &'a [[f64; 3]],
    pub body_weight_n: f64,
}

/// Table 1 from the series (see the module doc for the definition of each row).
pub fn rmse_table(model: &Model, input: &RmseInput<'_>) -> RmseTable {
    let groups = coordinate_groups(model);
    let column = |rows: &[Vec<f64>], i: usize| rows.iter().map(|r| r[i]).collect::<Vec<f64>>();
    let mut t = RmseTable::default();
    let deg = 180.0 / std::f64::consts::PI;
    for (i, g) in groups.iter().enumerate() {
        let e = rmse(&column(input.sim_q, i), &column(input.exp_q, i));
        let ev = rmse(&column(input.sim_qdot, i), &column(input.exp_qdot, i));
        let (pos, vel, pos_unit, vel_unit) = match g {
            CoordinateGroup::PelvisOrientation => (
                &mut t.pelvis_orientation_deg,
                &mut t.pelvis_orientation_velocity_deg_s,
                deg,
                deg,
            ),
            CoordinateGroup::PelvisTranslation => (
                &mut t.pelvis_translation_cm,
                &mut t.pelvis_translation_velocity_m_s,
                100.0,
                1.0,
            ),
            CoordinateGroup::JointAngle => (
                &mut t.joint_angle_deg,
                &mut t.joint_angular_velocity_deg_s,
                deg,
                deg,
            ),
            CoordinateGroup::Other => continue,
        };
        *pos = pos.max(e * pos_unit);
        *vel = vel.max(ev * vel_unit);
    }
    let grf = |k: usize| {
        let a: Vec<f64> = input.sim_grf.iter().map(|f| f[k]).collect();
        let b: Vec<f64> = input.exp_grf.iter().map(|f| f[k]).collect();
        rmse(&a, &b) / input.body_weight_n
    };
    t.grf_ap_bw = grf(0);
    t.grf_vertical_bw = grf(1);
    t.grf_ml_bw = grf(2);
    t
}
