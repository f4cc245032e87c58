//! The generated sprinter read back through `osim::model_reader` equals the generator's own
//! description, and the project's kinematics on it reproduce OpenSim 4.6
//! (`tests/reference/sprinter_default_opensim46.json`, made by `validate_generated_model.py`).

use model::multibody::{
    center_of_mass, forward_kinematics_position, ContactShape, Data, ForceElement, JointKind,
    Model, MotionType,
};
use spatial::Vec3;
use sprint::anthropometry::{self, Anthropometry, SprinterModel};
use std::path::Path;

fn read_back(params: &Anthropometry) -> (SprinterModel, Model) {
    let ours = anthropometry::sprinter_model(params);
    let xml = ours.to_osim_xml();
    let model = osim::model_reader::parse_model(&xml, Path::new("generated.osim")).unwrap();
    (ours, model)
}

fn reference() -> serde_json::Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference/sprinter_default_opensim46.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn v3(v: &serde_json::Value) -> Vec3<f64> {
    Vec3::from_array([0, 1, 2].map(|k| v[k].as_f64().unwrap()))
}

/// Exact equality is expected: the writer prints shortest round-trip decimals, so every
/// number parses back to the same bits.
#[test]
fn generated_model_reads_back_identically() {
    for params in [
        Anthropometry::default(),
        Anthropometry::new(1.62, 55.0).unwrap(),
    ] {
        let (ours, model) = read_back(&params);
        assert!(model.unsupported.is_empty(), "{:?}", model.unsupported);
        assert_eq!(
            model.bodies.len(),
            ours.bodies.len() + 1,
            "ground + 20 bodies"
        );
        assert_eq!(model.total_mass(), ours.total_mass());
        for b in &ours.bodies {
            let id = model.body_id(&b.name).unwrap();
            let read = &model.bodies[id.0];
            assert_eq!(read.mass, b.mass_kg, "{}", b.name);
            assert_eq!(read.mass_center.to_array(), b.com_in_body, "{}", b.name);
            let i = b.inertia;
            let m = read.inertia.m;
            assert_eq!(
                [m[0][0], m[1][1], m[2][2], m[0][1], m[0][2], m[1][2]],
                i,
                "{}",
                b.name
            );
            assert_eq!(
                [m[1][0], m[2][0], m[2][1]],
                [i[3], i[4], i[5]],
                "{}",
                b.name
            );
        }
        assert_eq!(model.joints.len(), ours.joints.len());
        for j in &ours.joints {
            let read = &model.joints[model.joint_id(&j.name).unwrap().0];
            assert_eq!(model.bodies[read.parent.0].name, j.parent, "{}", j.name);
            assert_eq!(model.bodies[read.child.0].name, j.child, "{}", j.name);
            let expected_type = match j.kind {
                anthropometry::JointKind::Pin => "PinJoint",
                anthropometry::JointKind::Custom(_) => "CustomJoint",
            };
            assert_eq!(read.type_name, expected_type);
            assert!(matches!(read.kind, JointKind::Spatial(_)), "{}", j.name);
            assert_eq!(
                read.parent_from_joint.translation.to_array(),
                j.location_in_parent,
                "{}",
                j.name
            );
            let names: Vec<&str> = read
                .coordinates
                .iter()
                .map(|c| model.coordinates[c.0].name.as_str())
                .collect();
            let expected: Vec<&str> = j.coordinates.iter().map(|c| c.name.as_str()).collect();
            assert_eq!(names, expected);
            for (cid, c) in read.coordinates.iter().zip(&j.coordinates) {
                let rc = &model.coordinates[cid.0];
                assert_eq!(rc.range, c.range, "{}", c.name);
                assert_eq!(rc.default_value, c.default_value, "{}", c.name);
                assert!(!rc.locked, "{}", c.name);
                assert!(rc.clamped, "{}", c.name);
                let motion = match c.motion {
                    anthropometry::MotionType::Rotational => MotionType::Rotational,
                    anthropometry::MotionType::Translational => MotionType::Translational,
                };
                assert_eq!(rc.motion_type, motion, "{}", c.name);
            }
        }
        assert_eq!(model.coordinates.len(), 37);
        assert_eq!(model.markers.len(), ours.markers.len());
        for m in &ours.markers {
            let read = model.markers.iter().find(|r| r.name == m.name).unwrap();
            assert_eq!(model.bodies[read.body.0].name, m.body);
            assert_eq!(read.location.to_array(), m.location_in_body, "{}", m.name);
        }
        for s in &ours.spheres {
            let read = model
                .contact_geometry
                .iter()
                .find(|g| g.name == s.name)
                .unwrap();
            assert_eq!(model.bodies[read.body.0].name, s.body);
            assert_eq!(read.location.to_array(), s.location_in_body, "{}", s.name);
            assert_eq!(read.shape, ContactShape::Sphere { radius: s.radius_m });
        }
        let contacts: Vec<_> = model
            .forces
            .iter()
            .filter_map(|f| match f {
                ForceElement::SmoothSphereHalfSpace(c) => Some(c),
                _ => None,
            })
            .collect();
        assert_eq!(contacts.len(), 12);
        let c = &ours.contact;
        for f in contacts {
            assert_eq!(f.half_space, "floor");
            assert!(
                ours.spheres.iter().any(|s| s.name == f.sphere),
                "{}",
                f.sphere
            );
            assert_eq!(
                [
                    f.stiffness,
                    f.dissipation,
                    f.static_friction,
                    f.dynamic_friction
                ],
                [
                    c.stiffness,
                    c.dissipation,
                    c.static_friction,
                    c.dynamic_friction
                ]
            );
            assert_eq!(
                [f.viscous_friction, f.transition_velocity, f.hertz_smoothing],
                [c.viscous_friction, c.transition_velocity, c.hertz_smoothing]
            );
        }
    }
}

/// The project's forward kinematics on the read-back model reproduce OpenSim's body origins,
/// markers and centre of mass at the reference pose, to 5e-15 m: both evaluate the same
/// closed-form chain in double precision (measured 4.5e-16 m, two ulps of 1 m; the bound allows
/// a different order of operations).
#[test]
fn project_kinematics_on_generated_model_match_opensim() {
    let (_, model) = read_back(&Anthropometry::default());
    let reference = reference();
    for pose in ["default_pose", "pose"] {
        let r = &reference[pose];
        let mut q = model.default_q();
        if let Some(values) = r["coordinates"].as_object() {
            for (name, value) in values {
                q[model.coordinate_id(name).unwrap().0] = value.as_f64().unwrap();
            }
        }
        let mut data = Data::<f64>::new(&model);
        forward_kinematics_position(&model, &mut data, &q);
        let close = |what: &str, a: Vec3<f64>, b: Vec3<f64>| {
            let d = (a - b).norm();
            assert!(d < 5e-15, "{pose} {what}: {a:?} vs OpenSim {b:?} ({d:e} m)");
        };
        for (id, body) in model.bodies.iter().enumerate().skip(1) {
            let origin = data.world_from_body[id].translation;
            close(&body.name, origin, v3(&r["bodies"][&body.name]["origin"]));
        }
        for m in &model.markers {
            let p = data.world_from_body[m.body.0].apply_point(&m.location);
            close(&m.name, p, v3(&r["markers"][&m.name]));
        }
        close("COM", center_of_mass(&model, &data), v3(&r["com"]));
    }
}
