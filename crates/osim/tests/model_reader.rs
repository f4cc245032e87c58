//! The `.osim` reader and the multibody algorithms against OpenSim 4.6 on the shared models
//! (reference produced by `tests/reference/opensim_reference.py`), plus error paths.

use model::multibody::{
    center_of_mass, forward_kinematics_acceleration, forward_kinematics_position, rnea, BodyId,
    ContactShape, Data, ExternalWrench, ForceElement, JointKind, Model, MotionType,
};
use osim::model_reader::{format_model_info, parse_model, read_model, ModelError};
use spatial::{Mat3, Vec3};
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
}

fn reference() -> serde_json::Value {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/opensim_reference.json");
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    [
        v[0].as_f64().unwrap(),
        v[1].as_f64().unwrap(),
        v[2].as_f64().unwrap(),
    ]
}

fn by_name(model: &Model, map: &serde_json::Value) -> Vec<f64> {
    model
        .coordinates
        .iter()
        .map(|c| {
            map[&c.name]
                .as_f64()
                .unwrap_or_else(|| panic!("no `{}` in reference", c.name))
        })
        .collect()
}

/// Largest difference of every body's ground transform in `data` (origin in metres and
/// rotation entries) from OpenSim's `{body: {rotation, translation}}` object.
fn worst_transform_error(model: &Model, data: &Data<f64>, bodies: &serde_json::Value) -> f64 {
    let mut worst = 0.0f64;
    for (body, x) in bodies.as_object().unwrap() {
        let b = model
            .body_id(body)
            .unwrap_or_else(|| panic!("no body {body}"));
        let pose = data.world_from_body[b.0];
        let p = vec3(&x["translation"]);
        for k in 0..3 {
            worst = worst.max((pose.translation[k] - p[k]).abs());
            let row = vec3(&x["rotation"][k]);
            for (got, want) in pose.rotation.m[k].iter().zip(row) {
                worst = worst.max((got - want).abs());
            }
        }
    }
    worst
}

/// Total mass to 1e-12 relative (the same sums in double precision) and every coordinate's
/// motion type as OpenSim reports it (`total_mass`, `motion_types` of a reference entry).
fn assert_mass_and_motion_types(key: &str, model: &Model, r: &serde_json::Value) {
    let mass = r["total_mass"].as_f64().unwrap();
    assert!(
        (model.total_mass() - mass).abs() <= 1e-12 * mass,
        "{key}: mass {} vs {mass}",
        model.total_mass()
    );
    for c in &model.coordinates {
        assert_eq!(
            motion_type_name(c.motion_type),
            r["motion_types"][&c.name].as_str().unwrap(),
            "{key}: motion type of {}",
            c.name
        );
    }
}

/// A JSON array of strings.
fn strings(v: &serde_json::Value) -> Vec<&str> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap())
        .collect()
}

/// The coordinates' names in the multibody-tree order.
fn tree_order(model: &Model) -> Vec<&str> {
    model
        .coordinates_in_tree_order()
        .iter()
        .map(|c| model.coordinates[c.0].name.as_str())
        .collect()
}

/// Every shared model: total mass (1e-12 relative), each coordinate's motion type, whole-body COM at the default pose and at a
/// seeded pose, every body's ground transform at that pose, and inverse dynamics with gravity
/// and inertia only.
///
/// Tolerances: 4.x files 1e-10 m / 1e-10 (both sides evaluate the same formulas in double
/// precision) and 1e-8·(1 + |τ|) N·m (different summation orders over ~20 bodies). The 3.x file
/// is upgraded by OpenSim 4.6 on load, which rounds joint locations to 6 significant digits
/// (`location_in_parent` −0.0623852671664249 becomes −0.0623853; we keep the file's digits), so
/// there positions agree to 1e-6 m and τ to 1e-4·(1 + |τ|) N·m.
#[test]
fn models_match_opensim() {
    let reference = reference();
    for (key, r) in reference.as_object().unwrap() {
        let file = r["file"].as_str().unwrap();
        let path = match file.strip_prefix("./") {
            Some(local) => Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/reference")
                .join(local),
            None => data_dir().join(file),
        };
        let model = read_model(&path).unwrap_or_else(|e| panic!("{key}: {e}"));
        let upgraded_3x = std::fs::read_to_string(&path)
            .unwrap()
            .contains("Version=\"30000\"");
        let (tol_x, tol_tau) = if upgraded_3x {
            (1e-6, 1e-4)
        } else {
            (1e-10, 1e-8)
        };
        assert_mass_and_motion_types(key, &model, r);

        let mut data = Data::<f64>::new(&model);
        forward_kinematics_position(&model, &mut data, &model.default_q());
        let c = center_of_mass(&model, &data);
        let c_ref = vec3(&r["com_default"]);
        for k in 0..3 {
            assert!(
                (c[k] - c_ref[k]).abs() < tol_x,
                "{key}: default COM {c:?} vs {c_ref:?}"
            );
        }

        let q = by_name(&model, &r["pose"]["q"]);
        forward_kinematics_position(&model, &mut data, &q);
        let worst = worst_transform_error(&model, &data, &r["pose"]["body_transforms"]);
        assert!(worst < tol_x, "{key}: body transforms off by {worst:e}");
        let c = center_of_mass(&model, &data);
        let c_ref = vec3(&r["pose"]["com"]);
        for k in 0..3 {
            assert!((c[k] - c_ref[k]).abs() < tol_x, "{key}: COM at pose");
        }

        let id = &r["inverse_dynamics"];
        let u = by_name(&model, &id["u"]);
        let udot = by_name(&model, &id["udot"]);
        let tau_ref = by_name(&model, &id["tau"]);
        let tau = rnea(&model, &mut data, &q, &u, &udot, &[]);
        for (i, c) in model.coordinates.iter().enumerate() {
            assert!(
                (tau[i] - tau_ref[i]).abs() < tol_tau * (1.0 + tau_ref[i].abs()),
                "{key}: {} tau {} vs OpenSim {}",
                c.name,
                tau[i],
                tau_ref[i]
            );
        }
    }
}

fn models_reference() -> serde_json::Value {
    let p =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference/opensim_models_reference.json");
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn motion_type_name(t: MotionType) -> &'static str {
    match t {
        MotionType::Rotational => "Rotational",
        MotionType::Translational => "Translational",
        MotionType::Coupled => "Coupled",
    }
}

/// The five models distributed with OpenSim (`../shared/data/opensim_models`, reference by
/// `tests/reference/opensim_models_reference.py`): mass, motion types, the coordinates'
/// multibody-tree order (the ID tool's column order), the default pose
/// OpenSim assembles at initSystem, body transforms and COM at seeded states, and inverse
/// dynamics at three seeded (q, u, u̇) per model with |u| up to 5 and |u̇| up to 20, so that
/// the velocity-product terms are large.
///
/// Tolerances (the issue's): transforms and COM 1e-9 m (both sides evaluate the same
/// formulas; the reference holds 12 digits); inverse dynamics 1e-6·(1 + |τ|). The default pose: OpenSim's
/// assembler satisfies the couplers to its accuracy (1e-9) and nudges independent
/// coordinates by up to that much, where `default_q` holds them exactly, so default values and
/// COM agree to 1e-8.
///
/// Inverse dynamics of a CustomJoint whose coordinate drives more than one moving rotation
/// axis (the Rajagopal walker knee) is compared after the term by which Simbody's
/// `FunctionBased` mobilizer departs from the exact velocity-product term is added to ours
/// (see [`simbody_function_based_loads`]); the uncorrected difference is asserted to be larger
/// than the tolerance, so the correction is what makes the models agree.
#[test]
fn distributed_models_match_opensim() {
    let reference = models_reference();
    for (key, r) in reference.as_object().unwrap() {
        let path = data_dir().join(r["file"].as_str().unwrap());
        let model = read_model(&path).unwrap_or_else(|e| panic!("{key}: {e}"));
        let mass = r["total_mass"].as_f64().unwrap();
        assert_mass_and_motion_types(key, &model, r);
        assert_eq!(
            model.coordinates.len(),
            r["motion_types"].as_object().unwrap().len()
        );
        assert_eq!(
            tree_order(&model),
            strings(&r["mobility_order"]),
            "{key}: multibody-tree order"
        );

        let mut data = Data::<f64>::new(&model);
        let q_default = model.default_q();
        let q_assembled = by_name(&model, &r["default_state"]["q"]);
        let mut worst_default = 0.0f64;
        for (i, c) in model.coordinates.iter().enumerate() {
            worst_default = worst_default.max((q_default[i] - q_assembled[i]).abs());
            assert!(
                (q_default[i] - q_assembled[i]).abs() < 1e-8,
                "{key}: default {} {} vs OpenSim's assembled {}",
                c.name,
                q_default[i],
                q_assembled[i]
            );
        }
        if mass > 0.0 {
            let c_ref = vec3(&r["default_state"]["com"]);
            forward_kinematics_position(&model, &mut data, &q_default);
            let c = center_of_mass(&model, &data);
            forward_kinematics_position(&model, &mut data, &q_assembled);
            let c_at_assembled = center_of_mass(&model, &data);
            for k in 0..3 {
                worst_default = worst_default.max((c[k] - c_ref[k]).abs());
                assert!(
                    (c[k] - c_ref[k]).abs() < 1e-8,
                    "{key}: default COM {c:?} vs {c_ref:?}"
                );
                assert!(
                    (c_at_assembled[k] - c_ref[k]).abs() < 1e-9,
                    "{key}: COM at OpenSim's default q {c_at_assembled:?} vs {c_ref:?}"
                );
            }
        }

        let mut worst_x = 0.0f64;
        let mut worst_tau = 0.0f64;
        let mut worst_raw = 0.0f64;
        for (si, st) in r["states"].as_array().unwrap().iter().enumerate() {
            let q = by_name(&model, &st["q"]);
            let u = by_name(&model, &st["u"]);
            let udot = by_name(&model, &st["udot"]);
            forward_kinematics_position(&model, &mut data, &q);
            if st["body_transforms"].is_object() {
                worst_x = worst_x.max(worst_transform_error(&model, &data, &st["body_transforms"]));
            }
            if mass > 0.0 {
                let c = center_of_mass(&model, &data);
                let c_ref = vec3(&st["com"]);
                for k in 0..3 {
                    worst_x = worst_x.max((c[k] - c_ref[k]).abs());
                }
            }
            let tau_ref = by_name(&model, &st["tau"]);
            let raw = rnea(&model, &mut data, &q, &u, &udot, &[]).to_vec();
            let loads = simbody_function_based_loads(&model, &mut data, &q, &u);
            let tau = rnea(&model, &mut data, &q, &u, &udot, &loads).to_vec();
            for (i, c) in model.coordinates.iter().enumerate() {
                let scale = 1.0 + tau_ref[i].abs();
                worst_raw = worst_raw.max((raw[i] - tau_ref[i]).abs() / scale);
                let e = (tau[i] - tau_ref[i]).abs() / scale;
                worst_tau = worst_tau.max(e);
                assert!(
                    e < 1e-6,
                    "{key} state {si}: {} tau {} (uncorrected {}) vs OpenSim {}",
                    c.name,
                    tau[i],
                    raw[i],
                    tau_ref[i]
                );
            }
        }
        assert!(worst_x < 1e-9, "{key}: transforms/COM off by {worst_x:e} m");
        eprintln!(
            "{key}: default q and COM {worst_default:.1e}, transforms/COM {worst_x:.1e} m, \
             tau {worst_tau:.1e} relative (without Simbody's FunctionBased term {worst_raw:.1e})"
        );
        if key == "rajagopal_lai_uhlrich_2023" {
            assert!(
                worst_raw > 1e-5,
                "{key}: the walker knee should show Simbody's term ({worst_raw:e})"
            );
            let labels: Vec<String> = model
                .coordinates_in_tree_order()
                .iter()
                .map(|c| model.coordinates[c.0].generalized_force_label())
                .collect();
            assert_eq!(
                labels,
                strings(&r["id_tool_labels"]),
                "{key}: the ID tool's columns"
            );
        } else {
            assert!(
                worst_raw == worst_tau,
                "{key}: no joint of this model should need the FunctionBased term"
            );
        }
    }
}

/// The loads that make our exact inverse dynamics reproduce Simbody's for CustomJoints
/// (`MobilizedBody::FunctionBased`, `Simbody/src/MobilizedBodyImpl.h`, `buildHdot`).
///
/// There the rotation part of the velocity-product term is Ẇ·θ̇ + W·Ḟ_q·u with
/// W = [a₁, R₁a₂, R₁R₂a₃] and Ẇ = [0, V₁ × W₂, V₂ × W₃], where V₁ is the angular velocity
/// of the joint's first mobility alone (u with all but u₀ zeroed) and V₂ that of all
/// mobilities but the third (u₂ zeroed). That is exact when mobility k drives rotation k, as
/// in most joints; the exact rates are V₁ = a₁θ̇₁ and V₂ = a₁θ̇₁ + W₂θ̇₂. When one
/// coordinate drives every rotation (the walker knee), V₁ = V₂ = ω and Simbody's M-frame
/// angular acceleration carries the extra δα = θ̇₂θ̇₃ W₃ × W₂, a pure angular acceleration
/// about M's origin (the translation part is exact). OpenSim's τ is then ours plus the
/// generalized forces of the inertial loads of that extra acceleration field on the child's
/// subtree, which `rnea` adds when they are given as external loads of opposite sign.
/// Our kinematics is the exact time derivative (`model`'s
/// `velocities_and_accelerations_are_time_derivatives`, whose foot joint has this coupling);
/// OpenSim's tibia acceleration departs from the derivative of OpenSim's own tibia velocity
/// by that δα (`simbody_function_based_acceleration_departs_from_the_derivative`).
fn simbody_function_based_loads(
    model: &Model,
    data: &mut Data<f64>,
    q: &[f64],
    u: &[f64],
) -> Vec<ExternalWrench<f64>> {
    let mut loads = Vec::new();
    for (ji, d_alpha) in simbody_function_based_extra_acceleration(model, data, q, u) {
        let joint = &model.joints[ji];
        let world_from_m = data.world_from_body[joint.child.0].compose(&joint.child_from_joint);
        let p_m = world_from_m.translation;
        for b in subtree(model, joint.child) {
            let body = &model.bodies[b.0];
            let x = data.world_from_body[b.0];
            let com = x.apply_point(&body.mass_center);
            let r = x.rotation;
            let i_world = r.mul_mat(&body.inertia).mul_mat(&r.transpose());
            loads.push(ExternalWrench {
                body: b,
                force_in_world: d_alpha.cross(&(com - p_m)).scale(-body.mass),
                point_in_world: com,
                torque_in_world: -i_world.mul_vec(&d_alpha),
            });
        }
    }
    loads
}

/// δα in ground of every CustomJoint where Simbody's rule departs from the exact term (see
/// [`simbody_function_based_loads`]), by joint index; leaves `data` at `q`'s poses.
fn simbody_function_based_extra_acceleration(
    model: &Model,
    data: &mut Data<f64>,
    q: &[f64],
    u: &[f64],
) -> Vec<(usize, Vec3<f64>)> {
    forward_kinematics_position(model, data, q);
    let mut out = Vec::new();
    for (ji, joint) in model.joints.iter().enumerate() {
        let JointKind::Spatial(st) = &joint.kind else {
            continue;
        };
        if joint.type_name != "CustomJoint" {
            continue;
        }
        // Angles, rates and axes in F; the mobility index of each rotation's coordinate.
        let mut theta_dot = [0.0; 3];
        let mut w_cols = [Vec3::zero(); 3];
        let mut rot = Mat3::identity();
        let mut dtheta_du: [Vec<f64>; 3] = Default::default();
        for (k, ax) in st.rotations.iter().enumerate() {
            let e = rot.mul_vec(&ax.axis);
            w_cols[k] = e;
            let mut per_mobility = vec![0.0; joint.coordinates.len()];
            let angle = match ax.coordinate {
                Some(c) => {
                    let (th, d1, _) = ax.function.eval(q[c.0]);
                    theta_dot[k] = d1 * u[c.0];
                    let m = joint.coordinates.iter().position(|x| *x == c).unwrap();
                    per_mobility[m] = d1;
                    th
                }
                None => ax.function.eval(0.0).0,
            };
            dtheta_du[k] = per_mobility;
            rot = rot.mul_mat(&Mat3::from_axis_angle(&ax.axis, angle));
        }
        // ω in F of the mobilities `keep` selects (Simbody's V₁, V₂).
        let omega_of = |keep: &dyn Fn(usize) -> bool| {
            let mut w = Vec3::zero();
            for (m, c) in joint.coordinates.iter().enumerate() {
                if keep(m) {
                    for k in 0..3 {
                        w += w_cols[k].scale(dtheta_du[k][m] * u[c.0]);
                    }
                }
            }
            w
        };
        let v1 = omega_of(&|m| m == 0);
        let v2 = omega_of(&|m| m != 2);
        let exact1 = w_cols[0].scale(theta_dot[0]);
        let exact2 = exact1 + w_cols[1].scale(theta_dot[1]);
        let d_alpha_f = (v1 - exact1).cross(&w_cols[1]).scale(theta_dot[1])
            + (v2 - exact2).cross(&w_cols[2]).scale(theta_dot[2]);
        if d_alpha_f.norm() == 0.0 {
            continue;
        }
        let world_from_f = data.world_from_body[joint.parent.0].compose(&joint.parent_from_joint);
        out.push((ji, world_from_f.rotation.mul_vec(&d_alpha_f)));
    }
    out
}

/// The evidence that the Rajagopal gap is Simbody's and not ours: OpenSim's angular
/// acceleration of `tibia_r` departs from the central difference of OpenSim's own angular
/// velocity along the state's trajectory (both recorded by the reference script), ours agrees
/// with that derivative, and the departure is the walker knee's δα of
/// [`simbody_function_based_loads`]. Tolerance 1e-9 rad/s²: the derivative is a Richardson
/// extrapolation of central differences (error O(h⁴) at h = 1e-4 s) stored to 12 digits
/// (|α| below 100 rad/s²); the departure must exceed 1e-3 rad/s² to count as shown.
#[test]
fn simbody_function_based_acceleration_departs_from_the_derivative() {
    let r = &models_reference()["rajagopal_lai_uhlrich_2023"];
    let model = read_model(&data_dir().join(r["file"].as_str().unwrap())).unwrap();
    let evidence = &r["acceleration_evidence"];
    let st = &r["states"][evidence["state"].as_u64().unwrap() as usize];
    let (q, u, udot) = (
        by_name(&model, &st["q"]),
        by_name(&model, &st["u"]),
        by_name(&model, &st["udot"]),
    );
    let body = model.body_id(evidence["body"].as_str().unwrap()).unwrap();
    let mut data = Data::<f64>::new(&model);
    forward_kinematics_acceleration(&model, &mut data, &q, &u, &udot);
    let ours = data.angular_acceleration[body.0];
    let [x, y, z] = vec3(&evidence["derivative_of_angular_velocity"]);
    let derivative = Vec3::new(x, y, z);
    let [x, y, z] = vec3(&evidence["simbody_angular_acceleration"]);
    let simbody = Vec3::new(x, y, z);
    let knee = model.bodies[body.0].joint.unwrap();
    let d_alpha = simbody_function_based_extra_acceleration(&model, &mut data, &q, &u)
        .into_iter()
        .find(|(j, _)| *j == knee.0)
        .map(|(_, a)| a)
        .unwrap();
    for k in 0..3 {
        assert!(
            (ours[k] - derivative[k]).abs() < 1e-6,
            "ours {ours:?} vs {derivative:?}"
        );
        assert!(
            (simbody[k] - ours[k] - d_alpha[k]).abs() < 1e-9,
            "Simbody {simbody:?} − ours {ours:?} vs δα {d_alpha:?}"
        );
    }
    assert!(d_alpha.norm() > 1e-3, "δα {d_alpha:?} should be visible");
    eprintln!(
        "tibia_r: |ours − derivative| {:.1e}, |Simbody − ours| {:.1e}, |Simbody − ours − δα| {:.1e} rad/s²",
        (ours - derivative).norm(),
        (simbody - ours).norm(),
        (simbody - ours - d_alpha).norm()
    );
}

/// A body and every body below it.
fn subtree(model: &Model, root: BodyId) -> Vec<BodyId> {
    let mut out = vec![root];
    let mut i = 0;
    while i < out.len() {
        let parent = out[i];
        for j in &model.joints {
            if j.parent == parent {
                out.push(j.child);
            }
        }
        i += 1;
    }
    out
}

/// The purpose-built joint models (`tests/reference/make_joint_features_model.py`: Gimbal,
/// Ellipsoid, reversed Pin/Ball/CustomJoint/Free/Ellipsoid, 3.x `<reverse>` joints,
/// non-orthogonal and unused constant axes, axes driven by two coordinates, one of them through
/// a MultiplierFunction): the coordinates' multibody-tree order (inverse dynamics' column
/// order) and motion types as OpenSim reports them, and at four seeded states each
/// (`joint_features_reference.py`) every body's ground transform and the centre of mass to 1e-10 m (same formulas in double
/// precision on both sides) and inverse dynamics to 1e-8·(1 + |τ|) (summation order).
/// `multi_coordinate_axis`'s inverse dynamics is compared with the speeds of its two-coordinate
/// axis at zero: OpenSim 4.6's `MultivariatePolynomialFunction` hands Simbody its first
/// derivative for the second, so OpenSim's velocity-product terms of that axis are wrong (see
/// the script); ours are checked against differences in `model`'s unit tests.
#[test]
fn joint_features_match_opensim_at_several_states() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference");
    let reference: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("joint_features_states.json")).unwrap(),
    )
    .unwrap();
    for (key, r) in reference.as_object().unwrap() {
        let model = read_model(&dir.join(r["file"].as_str().unwrap()))
            .unwrap_or_else(|e| panic!("{key}: {e}"));
        let zeroed = !r["zero_speeds"].as_array().unwrap().is_empty();
        // Reversed joints are mobilized bodies of the tree by their outboard body's depth.
        assert_eq!(
            tree_order(&model),
            strings(&r["tree_order"]),
            "{key}: multibody-tree order"
        );
        let info = format_model_info(&model);
        if key == "joint_features" {
            let line = |name: &str| {
                info.lines()
                    .find(|l| l.trim_start().starts_with(name))
                    .unwrap_or_else(|| panic!("no `{name}` line in\n{info}"))
                    .to_string()
            };
            let pin = line("reversed_pin ");
            assert!(
                pin.contains("reversed_pin_body -> skew_body")
                    && pin.contains("reversed (mobilizes `reversed_pin_body`)"),
                "{pin}"
            );
            assert!(line("ellipsoid ").contains("radii 0.12 0.08 0.2 m"));
        }
        if key == "multi_coordinate_axis" {
            assert!(info.contains("2 axis(es) of several coordinates"), "{info}");
        }
        for c in &model.coordinates {
            assert!(
                motion_type_name(c.motion_type)
                    .eq_ignore_ascii_case(r["motion_types"][&c.name].as_str().unwrap()),
                "{key}: motion type of {}",
                c.name
            );
        }
        let mut data = Data::<f64>::new(&model);
        let states = r["states"].as_array().unwrap();
        assert_eq!(states.len(), 4);
        for (n, st) in states.iter().enumerate() {
            let q = by_name(&model, &st["q"]);
            forward_kinematics_position(&model, &mut data, &q);
            let worst = worst_transform_error(&model, &data, &st["body_transforms"]);
            assert!(
                worst < 1e-10,
                "{key} state {n}: body transforms off by {worst:e}"
            );
            let c = center_of_mass(&model, &data);
            let c_ref = vec3(&st["com"]);
            for k in 0..3 {
                assert!((c[k] - c_ref[k]).abs() < 1e-10, "{key} state {n}: COM");
            }
            let (u, tau_ref) = if zeroed {
                (
                    by_name(&model, &st["u_zeroed"]),
                    by_name(&model, &st["tau_zeroed"]),
                )
            } else {
                (by_name(&model, &st["u"]), by_name(&model, &st["tau"]))
            };
            let udot = by_name(&model, &st["udot"]);
            let tau = rnea(&model, &mut data, &q, &u, &udot, &[]);
            for (i, c) in model.coordinates.iter().enumerate() {
                assert!(
                    (tau[i] - tau_ref[i]).abs() < 1e-8 * (1.0 + tau_ref[i].abs()),
                    "{key} state {n}: {} tau {} vs OpenSim {}",
                    c.name,
                    tau[i],
                    tau_ref[i]
                );
            }
        }
    }
}

/// The joint features' bad input: errors name the file's line, the joint and the reason.
#[test]
fn bad_joint_features_give_clear_errors() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference");
    let features = std::fs::read_to_string(dir.join("joint_features.osim")).unwrap();
    let edit = |text: &str, from: &str, to: &str| {
        let edited = text.replacen(from, to, 1);
        assert_ne!(edited, text, "the test edit `{from}` must apply");
        edited
    };

    let no_radii = edit(
        &features,
        "<radii_x_y_z>0.12 0.080000000000000002 0.20000000000000001</radii_x_y_z>",
        "",
    );
    let (_, element) = expect_invalid(
        &no_radii,
        "joint `ellipsoid` (EllipsoidJoint): <radii_x_y_z>",
    );
    assert_eq!(element, "EllipsoidJoint");

    // The reversed ball's parent frame moved onto a body the tree already reaches: a loop.
    let looped = edit(
        &features,
        "<socket_parent>/bodyset/reversed_ball_body</socket_parent>",
        "<socket_parent>/bodyset/skew_body</socket_parent>",
    );
    expect_invalid(
        &looped,
        "joint `reversed_ball`: bodies `skew_body` and `gimbal_body` are already connected",
    );

    let multi = std::fs::read_to_string(dir.join("multi_coordinate_axis.osim")).unwrap();
    let wrong_dimension = edit(
        &multi,
        "<dimension>2</dimension>",
        "<dimension>1</dimension>",
    );
    expect_invalid(
        &wrong_dimension,
        "joint `sled`, translation2: dimension 1 and order 2 need 3 coefficients, has 6",
    );
    let start = multi.find("<MultivariatePolynomialFunction").unwrap();
    let end = multi.find("</MultivariatePolynomialFunction>").unwrap()
        + "</MultivariatePolynomialFunction>".len();
    let linear = format!(
        "{}<LinearFunction name=\"function\"><coefficients>1 0</coefficients></LinearFunction>{}",
        &multi[..start],
        &multi[end..]
    );
    expect_invalid(
        &linear,
        "joint `sled`: translation2 is a function of 2 coordinates, which needs a \
         MultivariatePolynomialFunction",
    );
    let three = edit(
        &multi,
        "<coordinates>sled_angle sled_x</coordinates>",
        "<coordinates>sled_angle</coordinates>",
    );
    expect_invalid(&three, "has dimension 2 but the axis names 1 coordinates");
}

/// The paper's 3.x sprinter: 37 coordinates, 20 bodies + ground, 92 muscles, the contact
/// geometry the file holds (13 spheres and the ground half-space), 13 HuntCrossleyForces,
/// and motion types as OpenSim 4.6 derives them from the joints.
#[test]
fn sprint_model_3x_contents() {
    let path = data_dir().join("haralabidis2022_sprint/sprinter_hamner37dof_contact.osim");
    let model = read_model(&path).unwrap();
    assert_eq!(model.coordinates.len(), 37);
    assert_eq!(model.bodies.len(), 21);
    assert_eq!(model.joints.len(), 20);
    let muscles: Vec<_> = model
        .forces
        .iter()
        .filter_map(|f| {
            if let ForceElement::Muscle(m) = f {
                Some(m)
            } else {
                None
            }
        })
        .collect();
    assert_eq!(muscles.len(), 92);
    assert_eq!(muscles[0].type_name, "Thelen2003Muscle");
    assert!(muscles
        .iter()
        .all(|m| m.path_points.len() >= 2 && m.max_isometric_force > 0.0));
    let spheres = model
        .contact_geometry
        .iter()
        .filter(|g| matches!(g.shape, ContactShape::Sphere { .. }))
        .count();
    assert_eq!(spheres, 13);
    assert_eq!(model.contact_geometry.len(), 14);
    let hc = model
        .forces
        .iter()
        .filter(|f| matches!(f, ForceElement::HuntCrossley(_)))
        .count();
    assert_eq!(hc, 13);
    let knee = model.coordinate_id("knee_angle_r").unwrap();
    assert_eq!(
        model.coordinates[knee.0].motion_type,
        MotionType::Rotational
    );
    assert_eq!(
        model.coordinates[model.coordinate_id("pelvis_ty").unwrap().0].motion_type,
        MotionType::Translational
    );
    assert!(!model.markers.is_empty());
    let info = format_model_info(&model);
    assert!(
        info.contains("knee_angle_r") && info.contains("total mass: 72.170000 kg"),
        "{info}"
    );
}

/// 4.x PlanarJoint/PinJoint model with smooth contact and a CoordinateActuator.
#[test]
fn moco_2d_model_contents() {
    let model = read_model(&data_dir().join("moco_2d_walking/2D_gait.osim")).unwrap();
    assert_eq!(model.coordinates.len(), 10);
    assert_eq!(model.joints[0].type_name, "PlanarJoint");
    let kinds: Vec<MotionType> = model.joints[0]
        .coordinates
        .iter()
        .map(|c| model.coordinates[c.0].motion_type)
        .collect();
    assert_eq!(
        kinds,
        [
            MotionType::Rotational,
            MotionType::Translational,
            MotionType::Translational
        ]
    );
    let smooth = model
        .forces
        .iter()
        .filter(|f| matches!(f, ForceElement::SmoothSphereHalfSpace(_)))
        .count();
    assert_eq!(smooth, 4);
    assert!(model
        .forces
        .iter()
        .any(|f| matches!(f, ForceElement::CoordinateActuator(_))));
}

/// A `CoordinateCouplerConstraint` is read (function, coordinates) and reported by `model info`
/// as not enforced by inverse dynamics.
#[test]
fn coupler_constraints_are_read_and_reported() {
    let path = data_dir().join("gait10dof18musc_walking/subject01.osim");
    let text = std::fs::read_to_string(path).unwrap();
    let coupler = r#"<ConstraintSet name="constraintset">
			<objects>
				<CoordinateCouplerConstraint name="knee_couple">
					<isEnforced>true</isEnforced>
					<coupled_coordinates_function>
						<LinearFunction name="function"><coefficients>0.5 0</coefficients></LinearFunction>
					</coupled_coordinates_function>
					<independent_coordinate_names>knee_angle_r</independent_coordinate_names>
					<dependent_coordinate_name>knee_angle_l</dependent_coordinate_name>
				</CoordinateCouplerConstraint>
			</objects>"#;
    let edited = text.replacen(
        "<ConstraintSet name=\"constraintset\">\n\t\t\t<objects />",
        coupler,
        1,
    );
    assert_ne!(edited, text, "the test edit must apply");
    let model = parse_model(&edited, Path::new("coupled.osim")).unwrap();
    assert_eq!(model.constraints.len(), 1);
    let model::multibody::Constraint::CoordinateCoupler {
        independent,
        dependent,
        function,
        enabled,
        ..
    } = &model.constraints[0];
    assert!(*enabled);
    assert_eq!(independent, &[model.coordinate_id("knee_angle_r").unwrap()]);
    assert_eq!(*dependent, model.coordinate_id("knee_angle_l").unwrap());
    assert_eq!(function.eval(0.8).0, 0.4);
    assert!(format_model_info(&model).contains("knee_couple: knee_angle_l = f(knee_angle_r)"));
}

fn expect_invalid(text: &str, needle: &str) -> (u32, String) {
    match parse_model(text, Path::new("bad.osim")) {
        Err(ModelError::Invalid {
            line,
            what,
            element,
            ..
        }) => {
            assert!(what.contains(needle), "message `{what}` lacks `{needle}`");
            (line, element)
        }
        other => panic!("expected an Invalid error, got {other:?}"),
    }
}

/// Bad input gives errors naming the file, element and line; never a panic.
#[test]
fn bad_models_give_clear_errors() {
    let path = data_dir().join("gait10dof18musc_walking/subject01.osim");
    let text = std::fs::read_to_string(path).unwrap();

    let truncated = &text[..text.len() / 2];
    let e = parse_model(truncated, Path::new("truncated.osim")).unwrap_err();
    assert!(matches!(e, ModelError::Xml { .. }), "{e}");
    assert!(e.to_string().contains("truncated.osim"));

    let open = text.find("<PinJoint name=\"hip_r\">").unwrap();
    let close = open + text[open..].find("</PinJoint>").unwrap();
    let unknown = format!(
        "{}<ScapulothoracicJoint{}</ScapulothoracicJoint>{}",
        &text[..open],
        &text[open + "<PinJoint".len()..close],
        &text[close + "</PinJoint>".len()..]
    );
    assert_ne!(unknown, text, "the test edit must apply");
    let (line, element) = expect_invalid(
        &unknown,
        "joint `hip_r`: unknown joint type `ScapulothoracicJoint`",
    );
    assert_eq!(element, "ScapulothoracicJoint");
    let expected_line = unknown
        .lines()
        .position(|l| l.contains("<ScapulothoracicJoint"))
        .unwrap() as u32
        + 1;
    assert_eq!(line, expected_line);

    let missing = text.replacen(
        "<socket_parent>/bodyset/femur_r</socket_parent>",
        "<socket_parent>/bodyset/femur_x</socket_parent>",
        1,
    );
    assert_ne!(missing, text);
    expect_invalid(&missing, "femur_x");

    let nan = text.replacen("<mass>", "<mass>nan ", 1);
    let e = parse_model(&nan, Path::new("nan.osim")).unwrap_err();
    assert!(
        e.to_string().contains("nan.osim") && e.to_string().contains("mass"),
        "{e}"
    );

    assert!(matches!(
        read_model(Path::new("/nonexistent/m.osim")),
        Err(ModelError::Read { .. })
    ));
}
