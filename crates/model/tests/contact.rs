//! Smooth sphere/half-space contact against OpenSim 4.6's `SmoothSphereHalfSpaceForce`
//! (reference from `tests/reference/opensim_smooth_contact.py`), and the authors' calibrated
//! contact parameters read from `../shared/data`.

use model::contact::{
    foot_reaction, smooth_sphere_half_space_force, CalibratedContactParameters, HalfSpace,
    SmoothContactParameters, SphereKinematics, CALIBRATED_SPHERES_PER_FOOT,
};
use serde_json::Value;
use spatial::Vec3;
use std::path::PathBuf;

fn v3(v: &Value) -> Vec3<f64> {
    let a: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    Vec3::new(a[0], a[1], a[2])
}

/// Force on the sphere and torque about the body origin equal OpenSim's `getRecordValues` at 40
/// seeded states (8 at rest, the rest moving and rotating; indentation −10…+15 mm), to
/// 1e-13 relative + 1e-13 N absolute: the same expressions in a different order of operations
/// (measured: 8.7e-15 relative at worst, 6.6e-15 N at a 0.75 N force).
#[test]
fn matches_opensim_smooth_sphere_half_space_force() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference/opensim_smooth_contact.json");
    let r: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let p = &r["parameters"];
    let g = |k: &str| p[k].as_f64().unwrap();
    let params = SmoothContactParameters {
        stiffness: g("stiffness"),
        dissipation: g("dissipation"),
        static_friction: g("static_friction"),
        dynamic_friction: g("dynamic_friction"),
        viscous_friction: g("viscous_friction"),
        transition_velocity: g("transition_velocity"),
        constant_contact_force: g("constant_contact_force"),
        hertz_smoothing: g("hertz_smoothing"),
        hunt_crossley_smoothing: g("hunt_crossley_smoothing"),
    };
    let radius = r["radius"].as_f64().unwrap();
    let floor = HalfSpace::floor_y(r["plane_height"].as_f64().unwrap());
    let samples = r["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 40);
    let mut in_contact = 0;
    for (i, s) in samples.iter().enumerate() {
        let sphere = SphereKinematics {
            centre_in_world: v3(&s["centre"]),
            centre_velocity_in_world: v3(&s["centre_velocity"]),
            angular_velocity_in_world: v3(&s["angular_velocity"]),
            radius,
        };
        let f = smooth_sphere_half_space_force(&params, &sphere, &floor);
        let want = v3(&s["sphere_force"]);
        let torque = (f.point_in_world - v3(&s["body_origin"])).cross(&f.force_in_world);
        let want_torque = v3(&s["sphere_torque"]);
        let tol = 1e-13 * want.norm() + 1e-13;
        assert!(
            (f.force_in_world - want).norm() < tol,
            "sample {i}: {:?} vs {want:?}",
            f.force_in_world
        );
        assert!(
            (torque - want_torque).norm() < tol,
            "sample {i}: torque {torque:?} vs {want_torque:?}"
        );
        if f.indentation > 0.0 {
            in_contact += 1;
        }
    }
    assert!(in_contact > 20, "only {in_contact} samples in contact");
}

/// The calibrated file: 6 spheres, E ≈ 1.6e6, c ≈ 0.0725 s/m; the left foot mirrors z; with those
/// parameters a 6-sphere right foot flat on the floor carrying body weight (72.2 kg) settles
/// with every sphere indented and the resultant vertical force equal to the weight to 1e-6.
#[test]
fn calibrated_parameters_support_body_weight() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/haralabidis2022_sprint/contact_parameters_simultaneous_calibration.json");
    let c = CalibratedContactParameters::read(&path).unwrap();
    assert_eq!(
        c.sphere_locations_in_body.len(),
        CALIBRATED_SPHERES_PER_FOOT
    );
    assert!((c.stiffness - 1_602_213.464_769_314_5).abs() < 1e-6);
    assert!((c.dissipation - 0.072_498_832_401_045_71).abs() < 1e-15);
    let left = c.sphere_locations_left();
    assert_eq!(left[0].z, -c.sphere_locations_in_body[0].z);
    assert!(
        CalibratedContactParameters::read(&PathBuf::from("/nonexistent.json"))
            .unwrap_err()
            .to_string()
            .contains("/nonexistent.json")
    );

    // Treat the sphere centres as one rigid flat foot translated vertically by h (the body
    // frame's y axis along ground y): bisect h so that total vertical force = m g.
    let params = SmoothContactParameters::haralabidis2022(c.stiffness, c.dissipation);
    let floor = HalfSpace::floor_y(0.0);
    let weight = 72.2 * 9.80665;
    let forces_at = |h: f64| -> Vec<_> {
        c.sphere_locations_in_body
            .iter()
            .map(|l| {
                let s = SphereKinematics {
                    centre_in_world: Vec3::new(l.x, 0.02 + h, l.z),
                    centre_velocity_in_world: Vec3::zero(),
                    angular_velocity_in_world: Vec3::zero(),
                    radius: 0.02,
                };
                smooth_sphere_half_space_force(&params, &s, &floor)
            })
            .collect()
    };
    let (mut lo, mut hi) = (-0.02, 0.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        let fy: f64 = forces_at(mid).iter().map(|f| f.force_in_world.y).sum();
        if fy > weight {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let forces = forces_at(0.5 * (lo + hi));
    let reaction = foot_reaction(&forces, &floor, 1.0);
    assert!((reaction.force_in_world.y - weight).abs() < 1e-6 * weight);
    assert!(forces
        .iter()
        .all(|f| f.indentation > 0.0 && f.indentation < 0.02));
    // Equal indentation → equal forces → centre of pressure at the centroid of the centres.
    let cop = reaction.centre_of_pressure_in_world.unwrap();
    let n = forces.len() as f64;
    let cx: f64 = c.sphere_locations_in_body.iter().map(|l| l.x).sum::<f64>() / n;
    let cz: f64 = c.sphere_locations_in_body.iter().map(|l| l.z).sum::<f64>() / n;
    assert!((cop.x - cx).abs() < 1e-9 && (cop.z - cz).abs() < 1e-9);
}

/// The sprint model's `ContactHalfSpace` (`ground`, orientation 0 0 −1.5708 at y = 0.065 m) has
/// outward normal +y to 1e-5 (the file's −1.5708 is π/2 to 3.7e-6 rad); its 13 contact spheres
/// (`right_1`…`right_7`, `left_1`…`left_6`: the file has no `left_7`) have radius 0.02 m.
#[test]
fn sprint_model_half_space_normal() {
    use model::multibody::ContactShape;
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/haralabidis2022_sprint/sprinter_hamner37dof_contact.osim");
    let model = osim::model_reader::read_model(&path).unwrap();
    let ground = model
        .contact_geometry
        .iter()
        .find(|g| g.shape == ContactShape::HalfSpace)
        .unwrap();
    assert_eq!(ground.body.0, 0);
    let hs = HalfSpace::from_ground_geometry(ground.location, ground.orientation);
    assert!((hs.normal_in_world - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-5);
    assert!((hs.point_in_world.y - 0.065).abs() < 1e-12);
    let spheres: Vec<_> = model
        .contact_geometry
        .iter()
        .filter_map(|g| match g.shape {
            ContactShape::Sphere { radius } => Some(radius),
            _ => None,
        })
        .collect();
    assert_eq!(spheres.len(), 13);
    assert!(spheres.iter().all(|r| (r - 0.02).abs() < 1e-12));
}

/// End to end on the sprint model: the right foot's six calibrated spheres on a floor at y = 0
/// during stance (12 frames of the trial) give OpenSim's `SmoothSphereHalfSpaceForce` forces
/// (`tests/reference/opensim_sprint_contact.py`) through our forward kinematics and
/// [`SphereKinematics::from_body`], to 2e-3 N + 2e-5 relative (kinematic differences of ~1e-7 m,
/// the size `tests/muscle.rs` sees in the paths, times contact stiffnesses of ~1e4–1e5 N/m;
/// measured: 4.2e-3 N at 963 N, 3.3e-4 N at 88 N, at worst 0.37 of this bound). Total vertical
/// force peaks above body weight.
#[test]
fn sprint_foot_contact_matches_opensim() {
    use model::multibody::{forward_kinematics, Data};
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let data_dir = root.join("../../../shared/data/haralabidis2022_sprint");
    let model = osim::model_reader::read_model(&data_dir.join("sprinter_hamner37dof_contact.osim"))
        .unwrap();
    let cal = CalibratedContactParameters::read(
        &data_dir.join("contact_parameters_simultaneous_calibration.json"),
    )
    .unwrap();
    let params = SmoothContactParameters::haralabidis2022(cal.stiffness, cal.dissipation);
    let r: Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("tests/reference/opensim_sprint_contact.json")).unwrap(),
    )
    .unwrap();
    let bodies: Vec<_> = model::contact::CALIBRATED_SPHERE_BODIES_RIGHT
        .iter()
        .map(|b| model.body_id(b).unwrap())
        .collect();
    let floor = HalfSpace::floor_y(0.0);
    let mut data = Data::<f64>::new(&model);
    let mut peak: f64 = 0.0;
    for s in r["samples"].as_array().unwrap() {
        let mut q = vec![0.0; model.nq()];
        let mut u = vec![0.0; model.nv()];
        for (i, c) in model.coordinates.iter().enumerate() {
            q[i] = s["q"][&c.name].as_f64().unwrap();
            u[i] = s["qdot"][&c.name].as_f64().unwrap();
        }
        forward_kinematics(&model, &mut data, &q, &u);
        let forces: Vec<_> = (0..6)
            .map(|k| {
                let sphere = SphereKinematics::from_body(
                    &data,
                    bodies[k],
                    &cal.sphere_locations_in_body[k],
                    0.02,
                );
                smooth_sphere_half_space_force(&params, &sphere, &floor)
            })
            .collect();
        for (k, f) in forces.iter().enumerate() {
            let want = v3(&s["sphere_force"][k]);
            let err = (f.force_in_world - want).norm();
            assert!(
                err < 2e-3 + 2e-5 * want.norm(),
                "t {}: sphere {k}: {:?} vs {want:?}",
                s["time"],
                f.force_in_world
            );
        }
        peak = peak.max(foot_reaction(&forces, &floor, 1.0).force_in_world.y);
    }
    assert!(peak > 72.2 * 9.80665, "peak vertical force {peak} N");
}
