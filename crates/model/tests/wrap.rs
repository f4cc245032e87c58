//! Muscle paths over wrap objects against OpenSim 4.6.
//!
//! The models and references are made by `tests/reference/wrap/opensim_wrap.py` (two-link
//! arms with WrapCylinder, WrapSphere, WrapEllipsoid — hybrid, midpoint, axial — WrapTorus,
//! quadrants, `range`s and a path over two cylinders), each swept over 50 poses where the paths
//! miss and where they wrap. The issue asked for lengths within 0.5 mm and moment arms within
//! 1 mm at every pose; the bounds here are a few times what was measured, per reference file
//! (see [`Tolerances`]): round-off for the exact shapes, ~1e-6 m for the torus (OpenSim's
//! `lmdif` tolerance), 1e-9 m against −∂l/∂q of OpenSim's length (the accuracy of those
//! central differences).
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
/// derivative of OpenSim's length, and speed (at the poses where OpenSim agrees with itself about
/// every coordinate: its lengthening speed, like `computeMomentArm`, holds the tangent points
/// fixed on the wrap body); and counts of wrapped poses and of pose × coordinate pairs where
/// `computeMomentArm` departs from OpenSim's −∂l/∂q by over 0.1 mm.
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
            let mut consistent = true;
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
                    consistent = false;
                }
            }
            if consistent {
                let s_ref = row[r.column(&format!("{}_speed", path.name))];
                e.speed = e.speed.max((g.speed[m] - s_ref).abs());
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

/// Bounds on [`Errors`] for every muscle of one reference file: length (m), moment arm against
/// `computeMomentArm` (m), against −∂l/∂q of OpenSim's length (m), speed (m/s).
struct Tolerances {
    length: f64,
    moment_arm: f64,
    moment_arm_fd: f64,
    speed: f64,
}

/// Shapes whose paths we compute as OpenSim does to round-off (sphere, planar cylinder wraps,
/// two cylinders): measured lengths within 9e-16 m, moment arms and speeds within 1e-14; the
/// bounds leave a factor of ~10 for a different order of operations. −∂l/∂q within 1e-9 m:
/// OpenSim's central differences (h = 1e-6) are good to about that (measured 1e-10 m).
const EXACT: Tolerances = Tolerances {
    length: 1e-14,
    moment_arm: 1e-13,
    moment_arm_fd: 1e-9,
    speed: 1e-13,
};

/// Every muscle within `tol` of OpenSim at every pose, and the sweep really exercises
/// wrapping (some poses wrap, some do not) unless the muscle is built not to. `inconsistent`
/// lists the muscles where OpenSim's `computeMomentArm` may contradict its own length (and at
/// how many pose × coordinate pairs at most).
fn check(stem: &str, tol: &Tolerances, never_wraps: &[&str], inconsistent: &[(&str, usize)]) {
    for (name, e) in compare(stem) {
        assert!(
            e.length < tol.length,
            "{stem} {name}: length off by {} m",
            e.length
        );
        assert!(
            e.moment_arm < tol.moment_arm,
            "{stem} {name}: moment arm off by {} m",
            e.moment_arm
        );
        assert!(
            e.moment_arm_fd < tol.moment_arm_fd,
            "{stem} {name}: −∂l/∂q off by {} m",
            e.moment_arm_fd
        );
        assert!(
            e.speed < tol.speed,
            "{stem} {name}: speed off by {} m/s",
            e.speed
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

/// The tilted cylinder (`cyl_tilt_m`) wraps on a helix, no shortest path: OpenSim's
/// `computeMomentArm` and lengthening speed, which hold its tangent points fixed, differ from
/// the derivative of its own length by up to 2.0e-5 m and 2.6e-5 m/s (measured); bounds 5e-5 m,
/// 1e-4 m/s. The other muscles match to round-off.
#[test]
fn cylinder_matches_opensim() {
    let tol = Tolerances {
        moment_arm: 5e-5,
        speed: 1e-4,
        ..EXACT
    };
    check("wrap_cylinder", &tol, &["cyl_short_m"], &[]);
}

/// A `+x` cylinder with its axis reversed, swept to elbow flexions near π: the path goes round
/// the far side with a negative signed angle from r1 to r2, where OpenSim 4.6 winds 2π + |θ|
/// (releases before 4.6, and this code before, 2π − |θ|: 0.18 m shorter at 7 of 400 random
/// poses of the same model). The wound path is no shortest path, so at 6 pose × coordinate
/// pairs OpenSim's `computeMomentArm` (tangent points frozen) departs from −∂l/∂q of its own
/// length; we match the latter there (measured 3.9e-11 m), elsewhere both to round-off.
#[test]
fn reversed_cylinder_far_side_matches_opensim() {
    check("wrap_cylinder_reversed", &EXACT, &[], &[("cyl_rev_m", 6)]);
}

#[test]
fn sphere_matches_opensim() {
    check("wrap_sphere", &EXACT, &[], &[]);
}

/// `ell_px_m` wraps a +x-constrained ellipsoid. At elbow angles −0.8 to −0.3 rad OpenSim flips
/// c1 to the allowed side (at −0.8 its wrong-way test even sends the path round the far side,
/// 10 cm longer), the wrapped curve is no shortest path, and its `computeMomentArm` differs
/// from −∂l/∂q of its own length by 0.2 mm to 7.5 cm (6 poses × 2 shoulder angles); we match
/// the latter there to 1e-9 m (measured 2.4e-10 m). OpenSim's ellipsoid path is no geodesic
/// either, so elsewhere `computeMomentArm` and the speed differ from the length's derivative
/// by up to 3.8e-5 m and 4.9e-5 m/s (measured, `ell_px_m`); bounds 1e-4 m and 1e-4 m/s.
#[test]
fn ellipsoid_matches_opensim() {
    let tol = Tolerances {
        moment_arm: 1e-4,
        speed: 1e-4,
        ..EXACT
    };
    check("wrap_ellipsoid", &tol, &[], &[("ell_px_m", 12)]);
}

/// OpenSim finds the torus' closest point on its centre circle with `lmdif` to a 1e-4
/// tolerance, we by Newton to machine precision: measured differences 7.0e-7 m in length,
/// 4.3e-6 m in moment arm, 1.6e-6 m against −∂l/∂q of OpenSim's length and 5.5e-6 m/s in
/// speed; bounds 2e-6 m, 1e-5 m, 5e-6 m, 2e-5 m/s.
#[test]
fn torus_matches_opensim() {
    let tol = Tolerances {
        length: 2e-6,
        moment_arm: 1e-5,
        moment_arm_fd: 5e-6,
        speed: 2e-5,
    };
    check("wrap_torus", &tol, &[], &[]);
}

#[test]
fn two_wraps_and_ranges_match_opensim() {
    check("wrap_multi", &EXACT, &["ranged_m"], &[]);
}
