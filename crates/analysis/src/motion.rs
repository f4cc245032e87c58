//! Coordinate trajectories from motion files: a `.mot`/`.sto` table mapped onto the model's
//! coordinate order in SI units (radians for rotational coordinates only, by their motion type
//! in the model, as OpenSim's `processAndConvertToRadians`), with speeds from an interpolating
//! cubic spline (not-a-knot, MATLAB's `spline`).

use model::multibody::Model;
use osim::table::Table;
use signal::BSpline;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum MotionError {
    #[error("motion `{table}`: column `{column}` is not a coordinate of the model")]
    UnknownCoordinate { table: String, column: String },
    #[error("motion `{table}`: column `{column}` row {row} (t = {time}) is not finite")]
    NonFinite {
        table: String,
        column: String,
        row: usize,
        time: f64,
    },
    #[error("motion `{table}`: needs at least 2 rows, has {rows}")]
    TooShort { table: String, rows: usize },
    #[error("motion `{table}`, coordinate `{coordinate}`: {source}")]
    Spline {
        table: String,
        coordinate: String,
        source: signal::SignalError,
    },
}

/// q(t) and q̇(t) of every model coordinate (model order, SI).
#[derive(Clone, Debug, PartialEq)]
pub struct CoordinateTrajectory {
    pub time: Vec<f64>,
    /// `q[row][coordinate]`.
    pub q: Vec<Vec<f64>>,
    /// `qdot[row][coordinate]`, the spline's first derivative at the rows.
    pub qdot: Vec<Vec<f64>>,
    /// Model coordinates the table lacks, held at their default value (model order).
    pub held_at_default: Vec<String>,
}

/// `true` for a label that names model state in OpenSim's path form (`/jointset/j/c/value`),
/// returning the coordinate name.
fn coordinate_label(label: &str) -> &str {
    label
        .strip_suffix("/value")
        .and_then(|s| s.rsplit('/').next())
        .unwrap_or(label)
}

impl CoordinateTrajectory {
    /// Maps `table` onto the model. A column naming no model coordinate is an error (so a motion
    /// made for another model is caught); coordinates the table lacks hold their default value.
    pub fn from_table(model: &Model, table: &Table) -> Result<Self, MotionError> {
        let n = table.n_rows();
        if n < 2 {
            return Err(MotionError::TooShort {
                table: table.name.clone(),
                rows: n,
            });
        }
        let mut column_of = vec![None; model.nq()];
        for (k, label) in table.column_labels.iter().enumerate() {
            let name = coordinate_label(label);
            let id = model
                .coordinate_id(name)
                .ok_or_else(|| MotionError::UnknownCoordinate {
                    table: table.name.clone(),
                    column: label.clone(),
                })?;
            column_of[id.0] = Some(k);
        }
        let to_rad = std::f64::consts::PI / 180.0;
        let mut q = vec![vec![0.0; model.nq()]; n];
        for (i, coord) in model.coordinates.iter().enumerate() {
            let scale = if table.in_degrees == Some(true) && coord.motion_type.is_rotational() {
                to_rad
            } else {
                1.0
            };
            for (r, row) in table.data.iter().enumerate() {
                q[r][i] = match column_of[i] {
                    Some(k) => {
                        let v = row[k];
                        if !v.is_finite() {
                            return Err(MotionError::NonFinite {
                                table: table.name.clone(),
                                column: table.column_labels[k].clone(),
                                row: r + 1,
                                time: table.time[r],
                            });
                        }
                        v * scale
                    }
                    None => coord.default_value,
                };
            }
        }
        let mut qdot = vec![vec![0.0; model.nq()]; n];
        for (i, coord) in model.coordinates.iter().enumerate() {
            if column_of[i].is_none() {
                continue;
            }
            let y: Vec<f64> = q.iter().map(|row| row[i]).collect();
            let degree = if n >= 4 { 3 } else { 1 };
            let spline = BSpline::interpolate(&table.time, &y, degree).map_err(|source| {
                MotionError::Spline {
                    table: table.name.clone(),
                    coordinate: coord.name.clone(),
                    source,
                }
            })?;
            for (r, &t) in table.time.iter().enumerate() {
                qdot[r][i] = spline.derivative(1, t);
            }
        }
        Ok(Self {
            time: table.time.clone(),
            q,
            qdot,
            held_at_default: model
                .coordinates
                .iter()
                .zip(&column_of)
                .filter(|(_, k)| k.is_none())
                .map(|(c, _)| c.name.clone())
                .collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn data(p: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/data")
            .join(p)
    }

    /// Degrees become radians for rotational coordinates only, and the spline speed of a motion
    /// matches a central difference of its samples (60 Hz walking: smooth at that rate, so the
    /// two agree to a few percent of the speed's range).
    #[test]
    fn ik_motion_maps_to_si_with_speeds() {
        let model = osim::model_reader::read_model(&data("gait10dof18musc_walking/subject01.osim"))
            .unwrap();
        let table = osim::table::read_table(&data("gait10dof18musc_walking/subject01_walk_IK.mot"))
            .unwrap();
        let traj = CoordinateTrajectory::from_table(&model, &table).unwrap();
        let knee = model.coordinate_id("knee_angle_r").unwrap().0;
        let tx = model.coordinate_id("pelvis_tx").unwrap().0;
        let c = table.column_index("knee_angle_r").unwrap();
        assert!((traj.q[10][knee] - table.data[10][c].to_radians()).abs() < 1e-15);
        let ctx = table.column_index("pelvis_tx").unwrap();
        assert_eq!(traj.q[10][tx], table.data[10][ctx]);
        assert!(traj.held_at_default.is_empty());
        // Without the left knee's column: that coordinate is held at its default and named.
        let mut partial = table.clone();
        let k = partial.column_index("knee_angle_l").unwrap();
        partial.column_labels.remove(k);
        for row in &mut partial.data {
            row.remove(k);
        }
        let held = CoordinateTrajectory::from_table(&model, &partial).unwrap();
        assert_eq!(held.held_at_default, ["knee_angle_l"]);
        let knee_l = model.coordinate_id("knee_angle_l").unwrap().0;
        let default = model.coordinates[knee_l].default_value;
        assert!(held.q.iter().all(|r| r[knee_l] == default));
        let range = traj.qdot.iter().map(|r| r[knee].abs()).fold(0.0, f64::max);
        for r in 1..traj.time.len() - 1 {
            let fd =
                (traj.q[r + 1][knee] - traj.q[r - 1][knee]) / (traj.time[r + 1] - traj.time[r - 1]);
            assert!((traj.qdot[r][knee] - fd).abs() < 0.05 * range, "row {r}");
        }
    }

    #[test]
    fn a_column_the_model_lacks_is_named() {
        let model = osim::model_reader::read_model(&data("gait10dof18musc_walking/subject01.osim"))
            .unwrap();
        let mut table = Table::new("m.mot", vec!["knee_angle_r".into(), "elbow_flex_r".into()]);
        table.push_row(0.0, vec![0.0, 0.0]).unwrap();
        table.push_row(0.1, vec![0.1, 0.0]).unwrap();
        let e = CoordinateTrajectory::from_table(&model, &table)
            .unwrap_err()
            .to_string();
        assert!(e.contains("elbow_flex_r"), "{e}");
        let mut bad = Table::new("m.mot", vec!["knee_angle_r".into()]);
        bad.time = vec![0.0, 0.1];
        bad.data = vec![vec![0.0], vec![f64::NAN]];
        let e = CoordinateTrajectory::from_table(&model, &bad)
            .unwrap_err()
            .to_string();
        assert!(e.contains("row 2") && e.contains("knee_angle_r"), "{e}");
    }
}
