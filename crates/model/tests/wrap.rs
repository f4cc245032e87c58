//! Muscle paths over wrap objects against OpenSim 4.6.
//!
//! The models and references are made by `tests/reference/wrap/opensim_wrap.py` (two-link
//! arms with WrapCylinder, WrapSphere, WrapEllipsoid — hybrid, midpoint, axial — WrapTorus,
//! quadrants, `range`s and a path over two cylinders), each swept over 50 poses where the paths
//! miss and where they wrap. Tolerances are the issue's: length within 0.5 mm and moment arm
//! within 1 mm at every pose.
//!
//! Our moment arms are −∂l/∂q of the length (duals); OpenSim's `computeMomentArm` applies a
//! unit tension with the tangent points frozen on the wrap body, which equals −∂l/∂q of its own
//! `getLength` only where its wrapped path is a shortest path. The references therefore also
//! hold −∂l/∂q of OpenSim's length by central differences: we match those at every pose, and
//! `computeMomentArm` wherever OpenSim's two agree (all poses but some of the +x-constrained
//! ellipsoid's, see `ellipsoid_matches_opensim`).

use model::multibody::{forward_kinematics_position, Data, Model};
use model::path::{
    geometry_over_frames, muscle_tendon_length, MusclePaths, PathGeometry, PathOptions,
};
use std::collections::HashMap;
use std::path::PathBuf;

fn reference_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/wrap")
}

struct Reference {
    model: Model,
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Reference {
    fn load(stem: &str) -> Self {
        let dir = reference_dir();
        let model = osim::model_reader::read_model(&dir.join(format!("{stem}.osim")))
            .unwrap_or_else(|e| panic!("{stem}.osim: {e}"));
        let text = std::fs::read_to_string(dir.join(format!("{stem}.csv"))).unwrap();
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .unwrap()
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        Self {
            model,
            header,
            rows,
        }
    }
    fn column(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }
    /// q and q̇ of every row (the two pins, by name).
    fn states(&self) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let nq = self.model.nq();
        let mut qs = Vec::new();
        let mut us = Vec::new();
        for row in &self.rows {
            let mut q = vec![0.0; nq];
            let mut u = vec![0.0; nq];
            for c in ["shoulder_flexion", "elbow_flexion"] {
                let id = self.model.coordinate_id(c).unwrap().0;
                q[id] = row[self.column(c)];
                u[id] = row[self.column(&format!("{c}_speed"))];
            }
            qs.push(q);
            us.push(u);
        }
        (qs, us)
    }
}

/// Largest |ours − OpenSim| per muscle over all poses: length, moment arm against
/// `computeMomentArm` (where OpenSim agrees with its own length's derivative), against the
/// derivative of OpenSim's length, and speed; and counts of wrapped poses and of pose ×
/// coordinate pairs where `computeMomentArm` departs from OpenSim's −∂l/∂q by over 0.1 mm.
#[derive(Debug, Default)]
struct Errors {
    length: f64,
    moment_arm: f64,
    moment_arm_fd: f64,
    speed: f64,
    wrapped_poses: usize,
    opensim_inconsistent: usize,
}

/// OpenSim's `computeMomentArm` and −∂l/∂q of its `getLength` count as agreeing within this
/// (m): the central differences (h = 1e-6) are good to ~1e-9 m away from switching points.
const OPENSIM_CONSISTENT: f64 = 1e-4;

fn compare(stem: &str) -> HashMap<String, Errors> {
    let r = Reference::load(stem);
    let paths = MusclePaths::new(&r.model, None, &PathOptions::default()).unwrap();
    let (qs, us) = r.states();
    let geometry: Vec<PathGeometry> = geometry_over_frames(&r.model, &paths, &qs, &us);
    let mut out = HashMap::new();
    let mut data = Data::<f64>::new(&r.model);
    for (m, path) in paths.paths.iter().enumerate() {
        let mut e = Errors::default();
        for (k, row) in r.rows.iter().enumerate() {
            let g = &geometry[k];
            let l_ref = row[r.column(&format!("{}_length", path.name))];
            e.length = e.length.max((g.length[m] - l_ref).abs());
            let s_ref = row[r.column(&format!("{}_speed", path.name))];
            e.speed = e.speed.max((g.speed[m] - s_ref).abs());
            for (j, c) in path.coordinates.iter().enumerate() {
                let name = &r.model.coordinates[c.0].name;
                let ma_ref = row[r.column(&format!("{}_moment_arm_{name}", path.name))];
                let fd_ref = row[r.column(&format!("{}_fd_moment_arm_{name}", path.name))];
                let ours = g.moment_arm[m][j];
                e.moment_arm_fd = e.moment_arm_fd.max((ours - fd_ref).abs());
                if (ma_ref - fd_ref).abs() < OPENSIM_CONSISTENT {
                    e.moment_arm = e.moment_arm.max((ours - ma_ref).abs());
                } else {
                    e.opensim_inconsistent += 1;
                }
            }
            // A pose wraps when the length exceeds the straight polyline's.
            forward_kinematics_position(&r.model, &mut data, &qs[k]);
            let mut straight = path.clone();
            straight.wraps.clear();
            if g.length[m] > muscle_tendon_length(&straight, &data, &qs[k]) + 1e-9 {
                e.wrapped_poses += 1;
            }
        }
        println!("{stem} {}: {e:?}", path.name);
        out.insert(path.name.clone(), e);
    }
    out
}

/// Length within 0.5 mm and moment arms within 1 mm of OpenSim at every pose, and the sweep
/// really exercises wrapping (some poses wrap, some do not) unless the muscle is built not to.
/// `inconsistent` lists the muscles where OpenSim's `computeMomentArm` may contradict its own
/// length (and at how many pose × coordinate pairs at most).
fn check(stem: &str, never_wraps: &[&str], inconsistent: &[(&str, usize)]) {
    for (name, e) in compare(stem) {
        assert!(
            e.length < 5e-4,
            "{stem} {name}: length off by {} m",
            e.length
        );
        assert!(
            e.moment_arm < 1e-3,
            "{stem} {name}: moment arm off by {} m",
            e.moment_arm
        );
        assert!(
            e.moment_arm_fd < 1e-3,
            "{stem} {name}: −∂l/∂q off by {} m",
            e.moment_arm_fd
        );
        let allowed = inconsistent
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(0, |(_, k)| *k);
        assert!(e.opensim_inconsistent <= allowed, "{stem} {name}: {e:?}");
        if never_wraps.contains(&name.as_str()) {
            assert_eq!(e.wrapped_poses, 0, "{stem} {name}");
        } else {
            assert!(
                e.wrapped_poses > 0 && e.wrapped_poses < 50,
                "{stem} {name}: {e:?}"
            );
        }
    }
}

#[test]
fn cylinder_matches_opensim() {
    check("wrap_cylinder", &["cyl_short_m"], &[]);
}

#[test]
fn sphere_matches_opensim() {
    check("wrap_sphere", &[], &[]);
}

/// `ell_px_m` wraps a +x-constrained ellipsoid. At elbow angles −0.8 to −0.3 rad OpenSim flips
/// c1 to the allowed side (at −0.8 its wrong-way test even sends the path round the far side,
/// 10 cm longer), the wrapped curve is no shortest path, and its `computeMomentArm` differs
/// from −∂l/∂q of its own length by 0.2 mm to 7.5 cm (6 poses × 2 shoulder angles); we match
/// the latter there to 1e-9 m.
#[test]
fn ellipsoid_matches_opensim() {
    check("wrap_ellipsoid", &[], &[("ell_px_m", 12)]);
}

#[test]
fn torus_matches_opensim() {
    check("wrap_torus", &[], &[]);
}

#[test]
fn two_wraps_and_ranges_match_opensim() {
    check("wrap_multi", &["ranged_m"], &[]);
}
