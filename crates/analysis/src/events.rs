//! Stance detection and per-foot ground reaction forces from multi-plate force data.
//!
//! Input: a force table with, for each plate `N`, the nine OpenSim columns
//! `N_ground_force_v{x,y,z}` (N), `N_ground_force_p{x,y,z}` (centre of pressure, m) and
//! `N_ground_torque_{x,y,z}` (free moment, N·m), all in the ground frame; the prefix may also be
//! empty (`ground_force_vx`, OpenSim's first-foot spelling). Each plate's loaded intervals
//! (vertical force above a threshold, default 20 N) are assigned to the foot whose heel–toe
//! segment lies nearest, in the ground plane, to the interval's centres of pressure. The plates
//! assigned to a foot are summed as wrenches and re-reduced to a centre of pressure on the
//! plates' surface plus a free moment about the vertical, and touchdown/take-off are the
//! threshold crossings of that foot's vertical force, interpolated linearly between samples.

pub use model::multibody::Side;
use model::multibody::{forward_kinematics_position, station_position, Data, Model};
use osim::table::Table;
use spatial::Vec3;

/// Errors of stance detection and GRF assembly.
#[derive(Debug, thiserror::Error)]
pub enum EventsError {
    #[error("force table `{table}` has no plate columns (`N_ground_force_vx` …)")]
    NoPlates { table: String },
    #[error("force table `{table}`: plate `{plate}` lacks column `{column}`")]
    MissingColumn {
        table: String,
        plate: String,
        column: String,
    },
    #[error("force table `{table}`, column `{column}`: non-finite force {value} at t = {time} s")]
    NonFiniteForce {
        table: String,
        column: String,
        time: f64,
        value: f64,
    },
    #[error("foot track `{side}`: {what}")]
    BadFootTrack { side: Side, what: String },
    #[error("stance settings: {0}")]
    Settings(String),
}

/// One plate's series, on [`ForcePlates::time`].
#[derive(Clone, Debug, PartialEq)]
pub struct PlateSeries {
    /// The column prefix without its trailing `_` (`"1"`; empty for `ground_force_vx`).
    pub name: String,
    pub force: Vec<Vec3<f64>>,
    pub point: Vec<Vec3<f64>>,
    pub torque: Vec<Vec3<f64>>,
}

/// All plates of a force table, on one time grid.
#[derive(Clone, Debug, PartialEq)]
pub struct ForcePlates {
    pub time: Vec<f64>,
    pub plates: Vec<PlateSeries>,
}

const FORCE: [&str; 3] = ["ground_force_vx", "ground_force_vy", "ground_force_vz"];
const POINT: [&str; 3] = ["ground_force_px", "ground_force_py", "ground_force_pz"];
const TORQUE: [&str; 3] = ["ground_torque_x", "ground_torque_y", "ground_torque_z"];

fn prefixed(plate: &str, column: &str) -> String {
    if plate.is_empty() {
        column.to_string()
    } else {
        format!("{plate}_{column}")
    }
}

impl ForcePlates {
    /// Finds every plate of `table` (each label ending in `ground_force_vx` starts one) and reads
    /// its nine columns. Forces must be finite; a centre of pressure may be non-finite where the
    /// plate is unloaded (it is then set to the plate's last finite value, or zero).
    pub fn from_table(table: &Table) -> Result<Self, EventsError> {
        let mut plates = Vec::new();
        for label in &table.column_labels {
            let Some(prefix) = label.strip_suffix(FORCE[0]) else {
                continue;
            };
            let name = prefix.strip_suffix('_').unwrap_or(prefix).to_string();
            let column = |c: &str| -> Result<usize, EventsError> {
                let full = prefixed(&name, c);
                table
                    .column_index(&full)
                    .ok_or_else(|| EventsError::MissingColumn {
                        table: table.name.clone(),
                        plate: name.clone(),
                        column: full,
                    })
            };
            let f = [column(FORCE[0])?, column(FORCE[1])?, column(FORCE[2])?];
            let p = [column(POINT[0])?, column(POINT[1])?, column(POINT[2])?];
            let m = [column(TORQUE[0])?, column(TORQUE[1])?, column(TORQUE[2])?];
            let n = table.n_rows();
            let mut series = PlateSeries {
                name: name.clone(),
                force: Vec::with_capacity(n),
                point: Vec::with_capacity(n),
                torque: Vec::with_capacity(n),
            };
            let mut last_point = Vec3::zero();
            for (r, row) in table.data.iter().enumerate() {
                let v = |c: [usize; 3]| Vec3::new(row[c[0]], row[c[1]], row[c[2]]);
                let force = v(f);
                for (k, &c) in f.iter().enumerate() {
                    if !force[k].is_finite() {
                        return Err(EventsError::NonFiniteForce {
                            table: table.name.clone(),
                            column: table.column_labels[c].clone(),
                            time: table.time[r],
                            value: force[k],
                        });
                    }
                }
                let point = v(p);
                if point.x.is_finite() && point.y.is_finite() && point.z.is_finite() {
                    last_point = point;
                }
                let torque = v(m);
                let torque = if torque.x.is_finite() && torque.y.is_finite() && torque.z.is_finite()
                {
                    torque
                } else {
                    Vec3::zero()
                };
                series.force.push(force);
                series.point.push(last_point);
                series.torque.push(torque);
            }
            plates.push(series);
        }
        if plates.is_empty() {
            return Err(EventsError::NoPlates {
                table: table.name.clone(),
            });
        }
        Ok(ForcePlates {
            time: table.time.clone(),
            plates,
        })
    }
}

/// A foot's heel and toe reference points in ground (e.g. the `calcn` and `toes` body origins
/// from the IK motion through forward kinematics), sampled at `time`.
#[derive(Clone, Debug, PartialEq)]
pub struct FootTrack {
    pub side: Side,
    pub time: Vec<f64>,
    pub heel: Vec<Vec3<f64>>,
    pub toe: Vec<Vec3<f64>>,
}

impl FootTrack {
    fn validate(&self) -> Result<(), EventsError> {
        let bad = |what: String| EventsError::BadFootTrack {
            side: self.side,
            what,
        };
        if self.heel.len() != self.time.len() || self.toe.len() != self.time.len() {
            return Err(bad(format!(
                "{} times but {} heel and {} toe points",
                self.time.len(),
                self.heel.len(),
                self.toe.len()
            )));
        }
        if self.time.windows(2).any(|w| w[1] <= w[0]) {
            return Err(bad("time does not increase".into()));
        }
        Ok(())
    }

    /// Heel and toe points at `t` (linear interpolation), `None` outside the sampled range.
    fn at(&self, t: f64) -> Option<(Vec3<f64>, Vec3<f64>)> {
        let (first, last) = (*self.time.first()?, *self.time.last()?);
        if t < first || t > last {
            return None;
        }
        if self.time.len() == 1 {
            return Some((self.heel[0], self.toe[0]));
        }
        let k = self
            .time
            .partition_point(|&x| x <= t)
            .clamp(1, self.time.len() - 1);
        let (t0, t1) = (self.time[k - 1], self.time[k]);
        let s = (t - t0) / (t1 - t0);
        let lerp = |a: Vec3<f64>, b: Vec3<f64>| a + (b - a).scale(s);
        Some((
            lerp(self.heel[k - 1], self.heel[k]),
            lerp(self.toe[k - 1], self.toe[k]),
        ))
    }
}

/// Heel (`calcn<suffix>`) and toe (`toes<suffix>`) body origins of both feet along a motion
/// (`q[frame]`, SI, model coordinate order), by forward kinematics: the feet to assign plates to.
pub fn foot_tracks(
    model: &Model,
    time: &[f64],
    q: &[Vec<f64>],
) -> Result<Vec<FootTrack>, EventsError> {
    let mut data = Data::<f64>::new(model);
    let mut tracks = Vec::with_capacity(2);
    for side in [Side::Right, Side::Left] {
        let body = |name: &str| {
            let full = format!("{name}{}", side.suffix());
            model
                .body_id(&full)
                .ok_or_else(|| EventsError::BadFootTrack {
                    side,
                    what: format!("model `{}` has no body `{full}`", model.name),
                })
        };
        let (heel, toe) = (body("calcn")?, body("toes")?);
        let mut track = FootTrack {
            side,
            time: time.to_vec(),
            heel: Vec::with_capacity(q.len()),
            toe: Vec::with_capacity(q.len()),
        };
        for qf in q {
            if qf.len() != model.nq() {
                return Err(EventsError::BadFootTrack {
                    side,
                    what: format!(
                        "a frame has {} coordinates, the model {}",
                        qf.len(),
                        model.nq()
                    ),
                });
            }
            forward_kinematics_position(model, &mut data, qf);
            track
                .heel
                .push(station_position(&data, heel, &Vec3::zero()));
            track.toe.push(station_position(&data, toe, &Vec3::zero()));
        }
        track.validate()?;
        tracks.push(track);
    }
    Ok(tracks)
}

/// Settings of [`assemble_grf`].
#[derive(Clone, Debug, PartialEq)]
pub struct StanceSettings {
    /// Vertical force above which a plate or foot is loaded (N); 20 N by default.
    pub force_threshold: f64,
    /// Loaded intervals shorter than this are noise, not contacts (s); 10 ms by default
    /// (a sprint contact lasts ≥ 80 ms).
    pub min_contact_duration: f64,
    /// A contact farther than this from both feet, in the ground plane, stays unassigned (m).
    pub max_assign_distance: f64,
    /// Unit vertical of the ground frame (opposite to the model's gravity; OpenSim: +y).
    pub up: Vec3<f64>,
}

impl Default for StanceSettings {
    fn default() -> Self {
        StanceSettings {
            force_threshold: 20.0,
            min_contact_duration: 0.01,
            max_assign_distance: 0.3,
            up: Vec3::new(0.0, 1.0, 0.0),
        }
    }
}

impl StanceSettings {
    pub fn validate(&self) -> Result<(), EventsError> {
        if !(self.force_threshold.is_finite() && self.force_threshold > 0.0) {
            return Err(EventsError::Settings(format!(
                "force_threshold = {} N must be positive",
                self.force_threshold
            )));
        }
        if self.min_contact_duration.is_nan() || self.min_contact_duration < 0.0 {
            return Err(EventsError::Settings(format!(
                "min_contact_duration = {} s must be ≥ 0",
                self.min_contact_duration
            )));
        }
        if self.max_assign_distance.is_nan() || self.max_assign_distance <= 0.0 {
            return Err(EventsError::Settings(format!(
                "max_assign_distance = {} m must be positive",
                self.max_assign_distance
            )));
        }
        let n = self.up.norm();
        if n.is_nan() || (n - 1.0).abs() >= 1e-9 {
            return Err(EventsError::Settings(format!(
                "up = {:?} is not a unit vector",
                self.up
            )));
        }
        Ok(())
    }
}

/// One loaded interval of one plate.
#[derive(Clone, Debug, PartialEq)]
pub struct PlateContact {
    /// Index into [`ForcePlates::plates`].
    pub plate: usize,
    /// First loaded sample and one past the last.
    pub samples: std::ops::Range<usize>,
    /// Threshold crossing upward (s); `None` when loaded from the first sample.
    pub touchdown: Option<f64>,
    /// Threshold crossing downward (s); `None` when loaded to the last sample.
    pub take_off: Option<f64>,
    /// The foot it was assigned to, `None` when no foot track covers it or none is near.
    pub foot: Option<Side>,
    /// Mean ground-plane distance of the centre of pressure from the assigned foot (m); from the
    /// nearest foot when unassigned; NaN when no track covers the interval.
    pub distance: f64,
}

/// A stance phase of one foot, from its summed vertical force.
#[derive(Clone, Debug, PartialEq)]
pub struct Stance {
    pub side: Side,
    pub touchdown: Option<f64>,
    pub take_off: Option<f64>,
}

impl Stance {
    /// Contact time (s) when both events are inside the record.
    pub fn duration(&self) -> Option<f64> {
        Some(self.take_off? - self.touchdown?)
    }
}

/// A foot's ground reaction on the plates' time grid: total force, centre of pressure on the
/// plate surface and free moment (about `up`), zero where unloaded.
#[derive(Clone, Debug, PartialEq)]
pub struct FootGrf {
    pub side: Side,
    pub force: Vec<Vec3<f64>>,
    pub point: Vec<Vec3<f64>>,
    pub torque: Vec<Vec3<f64>>,
}

/// The result of [`assemble_grf`].
#[derive(Clone, Debug, PartialEq)]
pub struct GrfAssembly {
    pub time: Vec<f64>,
    pub contacts: Vec<PlateContact>,
    /// One per foot track given, in the same order.
    pub feet: Vec<FootGrf>,
    /// All stance phases, ordered by time.
    pub stances: Vec<Stance>,
}

/// Loaded intervals of a vertical-force series: `(samples, touchdown, take_off)`.
fn loaded_intervals(
    time: &[f64],
    vertical: &[f64],
    threshold: f64,
    min_duration: f64,
) -> Vec<(std::ops::Range<usize>, Option<f64>, Option<f64>)> {
    let crossing = |k: usize| {
        let (f0, f1) = (vertical[k - 1], vertical[k]);
        time[k - 1] + (threshold - f0) / (f1 - f0) * (time[k] - time[k - 1])
    };
    let mut out = Vec::new();
    let mut k = 0;
    let n = vertical.len();
    while k < n {
        if vertical[k] <= threshold {
            k += 1;
            continue;
        }
        let start = k;
        while k < n && vertical[k] > threshold {
            k += 1;
        }
        let touchdown = (start > 0).then(|| crossing(start));
        let take_off = (k < n).then(|| crossing(k));
        let t0 = touchdown.unwrap_or(time[start]);
        let t1 = take_off.unwrap_or(time[k - 1]);
        if t1 - t0 >= min_duration {
            out.push((start..k, touchdown, take_off));
        }
    }
    out
}

/// Ground-plane distance from `p` to the segment `a`–`b`.
fn plane_distance_to_segment(p: Vec3<f64>, a: Vec3<f64>, b: Vec3<f64>, up: Vec3<f64>) -> f64 {
    let flat = |v: Vec3<f64>| v - up.scale(v.dot(&up));
    let (p, a, b) = (flat(p), flat(a), flat(b));
    let ab = b - a;
    let len2 = ab.norm_squared();
    let s = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab.scale(s))).norm()
}

/// Reduces a wrench (force `f`, moment `m` about the ground origin) to a centre of pressure `p`
/// on the plane `up·p = height` plus a free moment `τ·up`: with `base = height·up` and
/// `m₀ = m − base × f = r × f + τ·up` (`r = p − base`, `r ⊥ up`), `up × m₀ = r (up·f)`, so
/// `r = up × m₀ / (up·f)` and `τ = up·(m − p × f)`.
fn centre_of_pressure(
    f: Vec3<f64>,
    m: Vec3<f64>,
    height: f64,
    up: Vec3<f64>,
) -> (Vec3<f64>, Vec3<f64>) {
    let base = up.scale(height);
    let m0 = m - base.cross(&f);
    let p = base + up.cross(&m0).scale(1.0 / up.dot(&f));
    let tau = up.dot(&(m - p.cross(&f)));
    (p, up.scale(tau))
}

/// Assigns plate contacts to feet, sums each foot's plates and detects its stance phases.
///
/// `feet` usually holds one right and one left track; each contact goes to the track nearest
/// (mean ground-plane distance of the centre of pressure to the heel–toe segment over the
/// contact's samples the track covers), if within `max_assign_distance`.
pub fn assemble_grf(
    plates: &ForcePlates,
    feet: &[FootTrack],
    settings: &StanceSettings,
) -> Result<GrfAssembly, EventsError> {
    settings.validate()?;
    for f in feet {
        f.validate()?;
    }
    let up = settings.up;
    let time = &plates.time;
    let mut contacts = Vec::new();
    for (ip, plate) in plates.plates.iter().enumerate() {
        let vertical: Vec<f64> = plate.force.iter().map(|f| f.dot(&up)).collect();
        for (samples, touchdown, take_off) in loaded_intervals(
            time,
            &vertical,
            settings.force_threshold,
            settings.min_contact_duration,
        ) {
            let mut best: Option<(usize, f64)> = None;
            for (i_foot, foot) in feet.iter().enumerate() {
                let (mut sum, mut count) = (0.0, 0usize);
                for k in samples.clone() {
                    if let Some((heel, toe)) = foot.at(time[k]) {
                        sum += plane_distance_to_segment(plate.point[k], heel, toe, up);
                        count += 1;
                    }
                }
                if count > 0 {
                    let d = sum / count as f64;
                    if best.is_none_or(|(_, b)| d < b) {
                        best = Some((i_foot, d));
                    }
                }
            }
            let (foot, distance) = match best {
                Some((i, d)) if d <= settings.max_assign_distance => (Some(i), d),
                Some((_, d)) => (None, d),
                None => (None, f64::NAN),
            };
            contacts.push((
                foot,
                PlateContact {
                    plate: ip,
                    samples,
                    touchdown,
                    take_off,
                    foot: foot.map(|i| feet[i].side),
                    distance,
                },
            ));
        }
    }

    let n = time.len();
    let mut out_feet = Vec::with_capacity(feet.len());
    let mut stances = Vec::new();
    for (i_foot, foot) in feet.iter().enumerate() {
        let mut force = vec![Vec3::zero(); n];
        let mut moment = vec![Vec3::zero(); n];
        let mut height_weighted = vec![0.0; n];
        let mut added = vec![vec![false; n]; plates.plates.len()];
        for (_, c) in contacts.iter().filter(|(f, _)| *f == Some(i_foot)) {
            let plate = &plates.plates[c.plate];
            // One sample either side too, so the foot's threshold crossings interpolate
            // between the plate's own samples.
            let around = c.samples.start.saturating_sub(1)..(c.samples.end + 1).min(n);
            for k in around {
                if std::mem::replace(&mut added[c.plate][k], true) {
                    continue;
                }
                let (f, p, t) = (plate.force[k], plate.point[k], plate.torque[k]);
                force[k] += f;
                moment[k] += p.cross(&f) + t;
                height_weighted[k] += p.dot(&up) * f.dot(&up);
            }
        }
        let mut point = vec![Vec3::zero(); n];
        let mut torque = vec![Vec3::zero(); n];
        for k in 0..n {
            let fn_ = force[k].dot(&up);
            if fn_ > 0.0 && force[k].norm() > 0.0 {
                let (p, tau) =
                    centre_of_pressure(force[k], moment[k], height_weighted[k] / fn_, up);
                point[k] = p;
                torque[k] = tau;
            }
        }
        let vertical: Vec<f64> = force.iter().map(|f| f.dot(&up)).collect();
        for (_, touchdown, take_off) in loaded_intervals(
            time,
            &vertical,
            settings.force_threshold,
            settings.min_contact_duration,
        ) {
            stances.push(Stance {
                side: foot.side,
                touchdown,
                take_off,
            });
        }
        out_feet.push(FootGrf {
            side: foot.side,
            force,
            point,
            torque,
        });
    }
    let key = |s: &Stance| s.touchdown.or(s.take_off).unwrap_or(f64::NEG_INFINITY);
    stances.sort_by(|a, b| key(a).total_cmp(&key(b)));
    Ok(GrfAssembly {
        time: time.clone(),
        contacts: contacts.into_iter().map(|(_, c)| c).collect(),
        feet: out_feet,
        stances,
    })
}

impl GrfAssembly {
    /// The per-foot GRF as an OpenSim force table: for each foot, columns
    /// `<r|l>_ground_force_v{x,y,z}`, `<r|l>_ground_force_p{x,y,z}`, `<r|l>_ground_torque_{x,y,z}`
    /// (N, m, N·m, ground frame), ready for an `ExternalLoads` file.
    pub fn to_table(&self, name: &str) -> Table {
        let mut labels = Vec::new();
        for foot in &self.feet {
            let prefix = &foot.side.suffix()[1..];
            for c in FORCE.iter().chain(&POINT).chain(&TORQUE) {
                labels.push(format!("{prefix}_{c}"));
            }
        }
        let mut table = Table::new(name, labels);
        table.in_degrees = Some(false);
        for (k, &t) in self.time.iter().enumerate() {
            let mut row = Vec::with_capacity(9 * self.feet.len());
            for foot in &self.feet {
                for v in [foot.force[k], foot.point[k], foot.torque[k]] {
                    row.extend_from_slice(&[v.x, v.y, v.z]);
                }
            }
            table.time.push(t);
            table.data.push(row);
        }
        table
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plate_table(rows: &[(f64, [f64; 9], [f64; 9])]) -> Table {
        let mut labels = Vec::new();
        for p in ["1", "2"] {
            for c in FORCE.iter().chain(&POINT).chain(&TORQUE) {
                labels.push(format!("{p}_{c}"));
            }
        }
        let mut t = Table::new("plates", labels);
        for (time, a, b) in rows {
            t.time.push(*time);
            t.data.push(a.iter().chain(b).copied().collect());
        }
        t
    }

    /// A wrench reduced at a plate's own COP reproduces that COP and free moment (to rounding,
    /// 1e-12 m / N·m), and the summed wrench of two plates is preserved about any point.
    #[test]
    fn centre_of_pressure_reduction_preserves_the_wrench() {
        let up = Vec3::new(0.0, 1.0, 0.0);
        let f = Vec3::new(120.0, 900.0, -40.0);
        let p = Vec3::new(0.31, 0.002, -0.12);
        let tau = Vec3::new(0.0, 3.5, 0.0);
        let m = p.cross(&f) + tau;
        let (p2, tau2) = centre_of_pressure(f, m, p.y, up);
        assert!((p2 - p).norm() < 1e-12, "{p2:?} vs {p:?}");
        assert!((tau2 - tau).norm() < 1e-12, "{tau2:?} vs {tau:?}");

        let f_b = Vec3::new(-30.0, 400.0, 10.0);
        let p_b = Vec3::new(0.52, 0.002, -0.05);
        let m_total = m + p_b.cross(&f_b);
        let f_total = f + f_b;
        let (pc, tc) = centre_of_pressure(f_total, m_total, 0.002, up);
        let back = pc.cross(&f_total) + tc;
        assert!((back - m_total).norm() < 1e-9, "moment not preserved");
        assert!((pc.y - 0.002).abs() < 1e-12 && tc.x == 0.0 && tc.z == 0.0);
    }

    /// Touchdown/take-off are the linear threshold crossings: a ramp 0→100 N over 10 ms crosses
    /// 20 N at 2 ms after its start (exact up to rounding).
    #[test]
    fn contacts_are_assigned_to_the_nearest_foot_and_events_interpolated() {
        let mut rows = Vec::new();
        for k in 0..=100 {
            let t = k as f64 * 0.001;
            // Plate 1: loaded 10..60 ms (ramps of 10 ms), COP near the right foot.
            let f1 = if t < 0.010 {
                0.0
            } else if t < 0.020 {
                (t - 0.010) * 1e4
            } else if t < 0.050 {
                100.0
            } else if t < 0.060 {
                (0.060 - t) * 1e4
            } else {
                0.0
            };
            // Plate 2: loaded 40..90 ms, COP near the left foot; a 2 ms spike at 95 ms is noise.
            let f2 = if (0.040..0.090).contains(&t) || (0.095..0.097).contains(&t) {
                500.0
            } else {
                0.0
            };
            rows.push((
                t,
                [0.0, f1, 0.0, 0.10, 0.0, 0.20, 0.0, 0.0, 0.0],
                [10.0, f2, 0.0, 0.12, 0.0, -0.20, 0.0, 1.0, 0.0],
            ));
        }
        let plates = ForcePlates::from_table(&plate_table(&rows)).unwrap();
        let track = |side, z: f64| FootTrack {
            side,
            time: vec![0.0, 0.1],
            heel: vec![Vec3::new(0.0, 0.05, z); 2],
            toe: vec![Vec3::new(0.2, 0.03, z); 2],
        };
        let feet = [track(Side::Right, 0.18), track(Side::Left, -0.18)];
        let a = assemble_grf(&plates, &feet, &StanceSettings::default()).unwrap();
        assert_eq!(a.contacts.len(), 2, "{:?}", a.contacts);
        assert_eq!(a.contacts[0].foot, Some(Side::Right));
        assert_eq!(a.contacts[1].foot, Some(Side::Left));
        let right = a.stances.iter().find(|s| s.side == Side::Right).unwrap();
        assert!((right.touchdown.unwrap() - 0.012).abs() < 1e-9, "{right:?}");
        assert!((right.take_off.unwrap() - 0.058).abs() < 1e-9, "{right:?}");
        let left = &a.feet[1];
        assert!((left.point[60].z + 0.20).abs() < 1e-12);
        assert!((left.torque[60].y - 1.0).abs() < 1e-12);
        assert_eq!(a.feet[0].force[70], Vec3::zero());
        let table = a.to_table("grf");
        assert_eq!(table.column_labels[0], "r_ground_force_vx");
        assert_eq!(table.column_labels[9 + 8], "l_ground_torque_z");
    }

    #[test]
    fn bad_force_tables_are_named() {
        let mut t = plate_table(&[(0.0, [0.0; 9], [0.0; 9])]);
        t.column_labels[4] = "1_ground_force_qy".into();
        let e = ForcePlates::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("1_ground_force_py"), "{e}");
        let mut t = plate_table(&[(0.0, [0.0; 9], [0.0; 9]), (0.1, [0.0; 9], [0.0; 9])]);
        t.data[1][10] = f64::NAN;
        let e = ForcePlates::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("2_ground_force_vy") && e.contains("0.1"), "{e}");
        let t = Table::new("empty", vec!["pelvis_tx".into()]);
        assert!(matches!(
            ForcePlates::from_table(&t),
            Err(EventsError::NoPlates { .. })
        ));
        let s = StanceSettings {
            force_threshold: -1.0,
            ..StanceSettings::default()
        };
        assert!(s.validate().is_err());
    }
}
