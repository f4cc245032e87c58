//! `MskProblem`'s rows against the model functions called directly, on the 2022 paper's model
//! (`../shared/data`): the skeletal-dynamics rows are τ_ID(q, v, u_v̇, drag) − τ_actuators −
//! τ_springs (eq. 1.5), the net moments are the actuators' and springs' generalised forces,
//! the dynamics are eq. 1.1–1.4, and the integrand applies weight and normalisation.

use model::elements::{AirDrag, CoordinateActuator, RotationalSpring};
use model::multibody::{
    forward_kinematics, rnea, station_position, station_velocity, Data, ExternalWrench,
};
use model::muscle::DeGrooteSettings;
use msk::goals::{control_minimisation, coordinate_tracking, TrackedCoordinate};
use msk::{MskModel, Reference};
use ocp::{OcpFunctions, Point};
use spatial::Vec3;

mod common;

#[test]
fn rows_equal_the_model_functions_called_directly() {
    let multibody = common::sprinter();
    let nq = multibody.nq();
    let mut m = MskModel::new(multibody.clone(), DeGrooteSettings::haralabidis2022());
    m.add_actuator(CoordinateActuator::reserve("knee_angle_r", 10.0).unwrap())
        .unwrap();
    let mut arm = CoordinateActuator::reserve("arm_flex_l", 1.0).unwrap();
    arm.name = "arm_flex_l_actuator".into();
    arm.optimal_force = 100.0;
    m.add_actuator(arm).unwrap();
    m.add_spring(RotationalSpring::new("mtp_angle_r", 65.0, 0.5, 0.1).unwrap())
        .unwrap();
    let q: Vec<f64> = (0..nq).map(|i| 0.05 * ((i as f64) * 0.7).sin()).collect();
    let v: Vec<f64> = (0..nq).map(|i| 0.3 * ((i as f64) * 1.3).cos()).collect();
    let pelvis = multibody.body_id("pelvis").unwrap();
    m.set_drag_at_com(AirDrag::haralabidis2022(), pelvis, &q);
    let times = vec![0.0, 0.5, 1.0];
    let mut reference = Reference::new(times.clone()).unwrap();
    reference
        .add_column("knee_angle_r", &[0.2, 0.3, 0.4])
        .unwrap();
    let mut problem = common::one_second(m, reference);
    let l = problem.layout.clone();
    assert_eq!((l.tendon_force.len, l.grf.len, l.actuators.len), (0, 0, 2));
    let knee = multibody.coordinate_id("knee_angle_r").unwrap().0;
    let goal = coordinate_tracking(
        "kinematics",
        2.0,
        &l,
        &problem.reference,
        &[TrackedCoordinate {
            coordinate: knee,
            name: "knee_angle_r".into(),
            column: "knee_angle_r".into(),
            normalisation: 0.5,
        }],
    )
    .unwrap();
    problem.add_goal(goal).unwrap();
    let names = vec!["knee_angle_r_reserve".to_string(), "arm".to_string()];
    problem
        .add_goal(control_minimisation("controls", 3.0, l.actuators, &names, &[10.0, 1.0]).unwrap())
        .unwrap();

    let mut x = vec![0.0; l.n_states];
    l.q.of_mut(&mut x).copy_from_slice(&q);
    l.v.of_mut(&mut x).copy_from_slice(&v);
    let mut u = vec![0.0; l.n_controls];
    let accel: Vec<f64> = (0..nq).map(|i| ((i as f64) * 0.4).sin()).collect();
    l.acceleration.of_mut(&mut u).copy_from_slice(&accel);
    u[l.actuators.at(0)] = 4.0;
    u[l.actuators.at(1)] = -0.25;

    // Eq. 1.5 by hand: drag at the point fixed in the pelvis, then RNEA.
    let d = problem.model.drag.clone().unwrap();
    let mut data = Data::<f64>::new(&multibody);
    forward_kinematics(&multibody, &mut data, &q, &v);
    let p = Vec3::from_array(d.point_in_body);
    let ext = [ExternalWrench {
        body: pelvis,
        force_in_world: d.drag.force(station_velocity(&data, pelvis, &p)),
        point_in_world: station_position(&data, pelvis, &p),
        torque_in_world: Vec3::zero(),
    }];
    let mut expected = rnea(&multibody, &mut data, &q, &v, &accel, &ext).to_vec();
    let arm_l = multibody.coordinate_id("arm_flex_l").unwrap().0;
    let mtp = multibody.coordinate_id("mtp_angle_r").unwrap().0;
    expected[knee] -= 4.0;
    expected[arm_l] -= -25.0;
    expected[mtp] -= -(65.0 * (q[mtp] - 0.1) + 0.5 * v[mtp]);
    let rows = problem.path_values(0.5, &x, &u, &[]);
    for c in 0..nq {
        assert!(
            (rows[l.skeletal.at(c)] - expected[c]).abs() < 1e-9 * (1.0 + expected[c].abs()),
            "{}: {} vs {}",
            multibody.coordinates[c].name,
            rows[l.skeletal.at(c)],
            expected[c]
        );
    }
    assert!(
        expected[3].abs() > 1.0,
        "the pelvis row carries gravity and drag"
    );
    let tau = problem.net_moments(&x, &u);
    assert_eq!((tau[knee], tau[arm_l]), (4.0, -25.0));
    assert!((tau[mtp] + 65.0 * (q[mtp] - 0.1) + 0.5 * v[mtp]).abs() < 1e-12);

    // Eq. 1.1–1.4 and the integrand: 2 ((q − 0.3) / 0.5)², 3 (4 / 10)², 3 (−0.25 / 1)².
    let pt = Point {
        t: 0.5,
        tau: 0.5,
        x: &x,
        xdot: &[],
        u: &u,
        p: &[],
    };
    let mut xdot = vec![0.0; l.n_states];
    problem.dynamics(&pt, &mut xdot);
    assert_eq!(l.q.of(&xdot), &v[..]);
    assert_eq!(l.v.of(&xdot), &accel[..]);
    let mut integrand = vec![0.0; 3];
    problem.integrand(&pt, &mut integrand);
    let e = (q[knee] - 0.3) / 0.5;
    assert!((integrand[0] - 2.0 * e * e).abs() < 1e-12);
    assert!((integrand[1] - 3.0 * 0.16).abs() < 1e-12);
    assert!((integrand[2] - 3.0 * 0.0625).abs() < 1e-12);
    assert_eq!(
        problem.ocp().unwrap().integrals,
        [
            "kinematics/knee_angle_r",
            "controls/knee_angle_r_reserve",
            "controls/arm"
        ]
    );
}

/// Eq. 1.5 with a GRF control per sphere (the paper's `Ext(u_GRF)`): at u_GRF equal to the
/// contact model's sphere forces the rows are the rows of the formulation that applies the
/// contact model itself, eq. 1.9 is zero per sphere, a change of one sphere's control moves
/// the skeletal rows by exactly that force applied at the sphere's contact point, and the GRF
/// tracking sees each foot's sum.
#[test]
fn grf_controls_per_sphere_carry_the_ground_in_the_skeletal_dynamics() {
    use msk::goals::{grf_tracking, TrackedGrf};
    use msk::GrfControls;

    let multibody = common::sprinter();
    let nq = multibody.nq();
    let spheres = common::heel_and_toe_spheres(&multibody);
    let (q, v) = common::pose(nq);
    // Each foot's floor 8 mm into its lowest sphere, so that every foot is loaded.
    let lowest = |foot: usize| common::lowest_sphere_point(&multibody, &spheres, &q, Some(foot));
    let floors = vec![lowest(0) + 0.008, lowest(1) + 0.008];
    let problem_with = |controls: GrfControls| {
        let mut m = MskModel::new(multibody.clone(), DeGrooteSettings::haralabidis2022());
        m.contact = Some(common::feet(
            spheres.clone(),
            floors.clone(),
            controls,
            msk::FreeContact::default(),
        ));
        let mut reference = Reference::new(vec![0.0, 1.0]).unwrap();
        reference.add_column("zero", &[0.0, 0.0]).unwrap();
        let mut p = common::one_second(m, reference);
        let tracked: Vec<TrackedGrf> = (0..2)
            .map(|foot| TrackedGrf {
                foot,
                axis: 1,
                name: format!("grf_{foot}_y"),
                column: "zero".into(),
                normalisation: 1.0,
                weight: 1.0,
            })
            .collect();
        let goal = grf_tracking("grf", 1.0, &p.reference, &tracked).unwrap();
        p.add_goal(goal).unwrap();
        p
    };
    let per_foot = problem_with(GrfControls::PerFoot);
    let per_sphere = problem_with(GrfControls::PerSphere);
    let (lf, ls) = (per_foot.layout.clone(), per_sphere.layout.clone());
    assert_eq!((lf.grf.len, ls.grf.len), (6, 12));
    assert_eq!(
        per_sphere.control_names[ls.grf.at(3)],
        "grf_toes_r_sphere_x"
    );

    let accel: Vec<f64> = (0..nq).map(|i| ((i as f64) * 0.4).sin()).collect();
    let state = |l: &msk::Layout| {
        let mut x = vec![0.0; l.n_states];
        l.q.of_mut(&mut x).copy_from_slice(&q);
        l.v.of_mut(&mut x).copy_from_slice(&v);
        x
    };
    let (xf, xs) = (state(&lf), state(&ls));
    let mut uf = vec![0.0; lf.n_controls];
    lf.acceleration.of_mut(&mut uf).copy_from_slice(&accel);
    let sphere_forces = per_sphere.sphere_forces(&xs, &[]);
    assert!(
        sphere_forces.iter().all(|(f, _)| f[1] > 1.0),
        "{sphere_forces:?}"
    );
    let mut us = vec![0.0; ls.n_controls];
    ls.acceleration.of_mut(&mut us).copy_from_slice(&accel);
    for (k, (f, _)) in sphere_forces.iter().enumerate() {
        for axis in 0..3 {
            us[ls.grf.at(3 * k + axis)] = f[axis];
        }
    }
    let rows_f = per_foot.path_values(0.5, &xf, &uf, &[]);
    let rows_s = per_sphere.path_values(0.5, &xs, &us, &[]);
    for c in 0..nq {
        let (a, b) = (rows_s[ls.skeletal.at(c)], rows_f[lf.skeletal.at(c)]);
        assert!((a - b).abs() < 1e-9 * (1.0 + b.abs()), "{c}: {a} vs {b}");
    }
    assert!(ls
        .grf_consistency
        .of(&rows_s)
        .iter()
        .all(|r| r.abs() < 1e-9));

    // One sphere's control changed by δ: its eq. 1.9 rows by −δ, the skeletal rows by the RNEA
    // of δ applied at that sphere's contact point (RNEA is linear in the external forces).
    let delta = [30.0, -50.0, 20.0];
    let mut moved = us.clone();
    for axis in 0..3 {
        moved[ls.grf.at(3 + axis)] += delta[axis];
    }
    let rows_m = per_sphere.path_values(0.5, &xs, &moved, &[]);
    for axis in 0..3 {
        let r = rows_m[ls.grf_consistency.at(3 + axis)];
        assert!((r + delta[axis]).abs() < 1e-9, "{axis}: {r}");
    }
    let wrench = |force: [f64; 3]| ExternalWrench {
        body: spheres[1].body,
        force_in_world: Vec3::from_array(force),
        point_in_world: Vec3::from_array(sphere_forces[1].1),
        torque_in_world: Vec3::zero(),
    };
    let zero = vec![0.0; nq];
    let mut data = Data::<f64>::new(&multibody);
    let with_delta = rnea(&multibody, &mut data, &q, &zero, &zero, &[wrench(delta)]).to_vec();
    let without = rnea(&multibody, &mut data, &q, &zero, &zero, &[wrench([0.0; 3])]).to_vec();
    let mut changed = 0;
    for c in 0..nq {
        let expected = rows_s[ls.skeletal.at(c)] + with_delta[c] - without[c];
        let got = rows_m[ls.skeletal.at(c)];
        assert!(
            (got - expected).abs() < 1e-9 * (1.0 + expected.abs()),
            "{c}: {got} vs {expected}"
        );
        changed += usize::from((with_delta[c] - without[c]).abs() > 1e-6);
    }
    assert!(changed >= 6, "the pelvis and the right leg feel the force");

    // The tracking's term of each foot is the square of the sum of its spheres' controls.
    let pt = Point {
        t: 0.5,
        tau: 0.5,
        x: &xs,
        xdot: &[],
        u: &us,
        p: &[],
    };
    let mut integrand = vec![0.0; 2];
    per_sphere.integrand(&pt, &mut integrand);
    for (foot, term) in integrand.iter().enumerate() {
        let fy: f64 = (0..4)
            .filter(|&k| spheres[k].foot == foot)
            .map(|k| us[ls.grf.at(3 * k + 1)])
            .sum();
        assert!((term - fy * fy).abs() < 1e-9 * fy * fy, "{foot}");
    }
}

/// The explicit skeletal dynamics (the 2018 abstract's form) give the accelerations that zero
/// the implicit form's inverse-dynamics rows, on a torque-driven model with contact and free
/// contact parameters read from p (a wrong sign of a load, a missed actuator or contact
/// evaluated at the initial parameters leaves rows of the size of body weight).
#[test]
fn explicit_accelerations_zero_the_implicit_rows() {
    use msk::{DynamicsForm, FreeContact, GrfControls};
    let multibody = common::sprinter();
    let nq = multibody.nq();
    let spheres = common::heel_and_toe_spheres(&multibody);
    let (q, v) = common::pose(nq);
    let lowest = common::lowest_sphere_point(&multibody, &spheres, &q, None);
    let problem_with = |dynamics: DynamicsForm| {
        let mut m = MskModel::new(multibody.clone(), DeGrooteSettings::haralabidis2022());
        m.dynamics = dynamics;
        for c in &multibody.coordinates {
            let a = CoordinateActuator::new(
                &c.generalized_force_label(),
                &c.name,
                2.0,
                -1e4,
                1e4,
                model::elements::ActuatorRole::Joint,
            )
            .unwrap();
            m.add_actuator(a).unwrap();
        }
        m.contact = Some(common::feet(
            spheres.clone(),
            vec![lowest + 0.006; 2],
            GrfControls::PerFoot,
            FreeContact {
                position_box_m: Some([0.03, 0.01, 0.03]),
                stiffness: Some([1e5, 1e7]),
                dissipation: Some([0.01, 2.0]),
            },
        ));
        let reference = Reference::new(vec![0.0, 1.0]).unwrap();
        common::one_second(m, reference)
    };
    let explicit = problem_with(DynamicsForm::Explicit);
    let implicit = problem_with(DynamicsForm::Implicit);
    let (le, li) = (explicit.layout.clone(), implicit.layout.clone());
    assert_eq!((le.acceleration.len, le.skeletal.len), (0, 0));
    assert_eq!((li.acceleration.len, li.skeletal.len), (nq, nq));
    let ocp = explicit.ocp().unwrap();
    assert_eq!(ocp.parameters.len(), 3 * spheres.len() + 2);
    assert_eq!(ocp.parameters[3 * spheres.len()].name, "stiffness");

    let mut p = explicit.initial_parameters().to_vec();
    p[1] += 0.004;
    p[3 * spheres.len()] *= 1.3;
    let mut x = vec![0.0; le.n_states];
    le.q.of_mut(&mut x).copy_from_slice(&q);
    le.v.of_mut(&mut x).copy_from_slice(&v);
    let torques: Vec<f64> = (0..nq).map(|i| 20.0 * ((i as f64) * 0.9).sin()).collect();
    let mut ue = vec![0.0; le.n_controls];
    le.actuators.of_mut(&mut ue).copy_from_slice(&torques);
    let mut xdot = vec![0.0; le.n_states];
    let pt = Point {
        t: 0.5,
        tau: 0.5,
        x: &x,
        xdot: &[],
        u: &ue,
        p: &p,
    };
    explicit.dynamics(&pt, &mut xdot);
    assert_eq!(le.q.of(&xdot), &v[..]);
    let accel = le.v.of(&xdot).to_vec();
    assert!(accel.iter().all(|a| a.is_finite()));
    let mut ui = vec![0.0; li.n_controls];
    li.actuators.of_mut(&mut ui).copy_from_slice(&torques);
    li.acceleration.of_mut(&mut ui).copy_from_slice(&accel);
    let rows = implicit.path_values(0.5, &x, &ui, &p);
    let contact = implicit.contact_forces(&x, &p);
    assert!(contact[0][1] + contact[1][1] > 50.0, "{contact:?}");
    let worst = li
        .skeletal
        .of(&rows)
        .iter()
        .fold(0.0f64, |m, r| m.max(r.abs()));
    assert!(worst < 1e-8, "largest implicit row {worst}");
    // At the initial parameters the contact differs, and so do the rows.
    let p0 = implicit.initial_parameters().to_vec();
    let rows0 = implicit.path_values(0.5, &x, &ui, &p0);
    assert!(li.skeletal.of(&rows0).iter().any(|r| r.abs() > 1.0));
}

/// Rigid-tendon path muscles (OpenSim Moco's 2D walking model, `2D_gait.osim`: moving and
/// conditional path points), spheres with their own parameters against a half-space and no
/// GRF controls, and periodicity rows:
/// - the muscles' generalised forces that the implicit rows subtract equal Σ_m F_m r_m with
///   r_m = −∂l_m/∂q by dual numbers (virtual work; a wrong sign or a missed moving-point term
///   of the point-force application fails this by the size of a muscle force);
/// - the explicit form's v̇ zeroes the implicit rows with the muscles and the contact loaded;
/// - ȧ is the smoothed activation dynamics of the excitation;
/// - a GRF goal without GRF controls reads the contact model's force at the state;
/// - periodicity rows are x_a(t₀) − x_b(t_f) and u(t₀) − u(t_f), and bad pairs are refused.
#[test]
fn path_muscles_own_contact_and_periodicity() {
    use model::contact::{HalfSpace, SmoothContactParameters};
    use model::multibody::ForceElement;
    use model::muscle::{
        smoothed_activation_derivative, CurveConstants, DeGrooteMuscle, MuscleParameters,
    };
    use msk::goals::{grf_tracking, TrackedGrf};
    use msk::{
        DynamicsForm, ExplicitActivation, FootContact, FreeContact, GrfControls, OwnContact,
        PathMuscle, StudySphere,
    };
    use ocp::Endpoints;
    use spatial::{Dual, Scalar};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/moco_2d_walking/2D_gait.osim");
    let multibody = osim::model_reader::read_model(&path).unwrap();
    let nq = multibody.nq();
    let activation = ExplicitActivation {
        activation_time_constant: 0.015,
        deactivation_time_constant: 0.06,
        smoothing: 0.1,
        min_control: 0.01,
        max_control: 1.0,
    };
    let mut muscles = Vec::new();
    for f in &multibody.forces {
        if let ForceElement::Muscle(m) = f {
            let settings = DeGrooteSettings {
                constants: CurveConstants::OpenSim,
                tendon_stiffness: None,
                max_contraction_velocity: m.max_contraction_velocity,
                max_isometric_force_scale: 1.0,
                fiber_damping: 0.01,
                activation_time_constant: 0.015,
                deactivation_time_constant: 0.06,
            };
            let muscle = DeGrooteMuscle::new(&MuscleParameters::from_spec(m), &settings).unwrap();
            muscles.push(PathMuscle {
                muscle,
                points: m.path_points.clone(),
                activation,
            });
        }
    }
    let nm = muscles.len();
    assert!(nm >= 10);
    // Two spheres on the right foot's heel, on a floor 1 cm below the pose's lowest sphere
    // point, and one on the left toes that stays in the air.
    let body = |n: &str| multibody.body_id(n).unwrap();
    let spheres = [
        ("heel_r", body("calcn_r"), [0.031, 0.014, -0.005], 0),
        ("front_r", body("calcn_r"), [0.177, -0.015, 0.005], 0),
        ("front_l", body("toes_l"), [0.02, 0.0, 0.0], 1),
    ];
    let (q, v) = common::pose(nq);
    let mut study_spheres: Vec<StudySphere> = spheres
        .iter()
        .map(|(name, body, location, foot)| StudySphere {
            name: name.to_string(),
            body: *body,
            location: *location,
            radius: 0.035,
            foot: *foot,
            own: None,
        })
        .collect();
    let lowest = common::lowest_sphere_point(&multibody, &study_spheres[..2], &q, None);
    for (k, s) in study_spheres.iter_mut().enumerate() {
        let mut parameters = SmoothContactParameters::opensim_default();
        parameters.stiffness = 3067776.0 * (1.0 + 0.1 * k as f64);
        parameters.dissipation = 2.0;
        s.own = Some(OwnContact {
            parameters,
            half_space: HalfSpace::floor_y(lowest + 0.01),
        });
    }
    let problem_with = |dynamics: DynamicsForm, with_muscles: bool| {
        let mut m = MskModel::new(multibody.clone(), DeGrooteSettings::default());
        m.dynamics = dynamics;
        if with_muscles {
            for mu in &muscles {
                m.add_path_muscle(mu.clone()).unwrap();
            }
        }
        let a = CoordinateActuator::new(
            "lumbarAct",
            "lumbar",
            150.0,
            -1.0,
            1.0,
            model::elements::ActuatorRole::Joint,
        )
        .unwrap();
        m.add_actuator(a).unwrap();
        m.contact = Some(FootContact {
            feet: vec!["r".into(), "l".into()],
            spheres: study_spheres.clone(),
            floor_heights_m: vec![0.0; 2],
            parameters: SmoothContactParameters::opensim_default(),
            grf_controls: GrfControls::None,
            free: FreeContact::default(),
        });
        let mut reference = Reference::new(vec![0.0, 1.0]).unwrap();
        reference.add_column("r_y", &[300.0, 300.0]).unwrap();
        let mut problem = common::one_second(m, reference);
        let goal = grf_tracking(
            "contact",
            2.0,
            &problem.reference,
            &[TrackedGrf {
                foot: 0,
                axis: 1,
                name: "r_y".into(),
                column: "r_y".into(),
                normalisation: 30.0,
                weight: 1.0,
            }],
        )
        .unwrap();
        problem.add_goal(goal).unwrap();
        problem
    };
    let explicit = problem_with(DynamicsForm::Explicit, true);
    let implicit = problem_with(DynamicsForm::Implicit, true);
    let bare = problem_with(DynamicsForm::Implicit, false);
    let (le, li) = (explicit.layout.clone(), implicit.layout.clone());
    assert_eq!((le.path_activation.len, le.excitation.len), (nm, nm));
    assert_eq!((le.n_path, le.grf.len), (0, 0));
    assert_eq!(
        explicit.control_names[le.excitation.at(0)],
        muscles[0].muscle.name
    );
    assert_eq!(
        explicit.state_bounds(&format!("{}_activation", muscles[0].muscle.name)),
        Some(ocp::Bounds::new(0.01, 1.0))
    );
    let a: Vec<f64> = (0..nm).map(|m| 0.1 + 0.04 * m as f64).collect();
    let e: Vec<f64> = (0..nm).map(|m| 0.8 - 0.035 * m as f64).collect();
    let state = |l: &msk::Layout| {
        let mut x = vec![0.0; l.n_states];
        l.q.of_mut(&mut x).copy_from_slice(&q);
        l.v.of_mut(&mut x).copy_from_slice(&v);
        if l.path_activation.len > 0 {
            l.path_activation.of_mut(&mut x).copy_from_slice(&a);
        }
        x
    };
    let (x, xb) = (state(&li), state(&bare.layout));
    let contact = implicit.contact_forces(&x, &[]);
    assert!(
        contact[0][1] > 100.0 && contact[1][1] < 0.05 * contact[0][1],
        "{contact:?}"
    );

    // Generalised forces of the muscles from the implicit rows (with minus without muscles, at
    // zero accelerations and lumbar torque) against virtual work.
    let rows = implicit.path_values(0.5, &x, &vec![0.0; li.n_controls], &[]);
    let rows_bare = bare.path_values(0.5, &xb, &vec![0.0; bare.layout.n_controls], &[]);
    let mut data = model::multibody::Data::<Dual<1>>::new(&multibody);
    let mut points = Vec::new();
    for c in 0..nq {
        let qd: Vec<Dual<1>> = (0..nq)
            .map(|i| {
                if i == c {
                    Dual::variable(q[i], 0)
                } else {
                    Dual::constant(q[i])
                }
            })
            .collect();
        let vd: Vec<Dual<1>> = v.iter().map(|&s| Dual::constant(s)).collect();
        forward_kinematics(&multibody, &mut data, &qd, &vd);
        let mut work = 0.0;
        let mut largest = 0.0f64;
        for (m, mu) in muscles.iter().enumerate() {
            let (l, s) = mu.geometry(&data, &qd, &vd, &mut points);
            let force = mu.tendon_force(Dual::constant(a[m]), l, s).re();
            work -= force * l.eps[0];
            largest = largest.max(force.abs());
        }
        let from_rows = rows_bare[li.skeletal.at(c)] - rows[li.skeletal.at(c)];
        assert!(
            (from_rows - work).abs() < 1e-8 * largest.max(1.0),
            "{}: rows give {from_rows}, virtual work {work}",
            multibody.coordinates[c].name
        );
    }

    // The explicit accelerations zero the implicit rows.
    let mut ue = vec![0.0; le.n_controls];
    le.excitation.of_mut(&mut ue).copy_from_slice(&e);
    ue[le.actuators.at(0)] = 0.3;
    let mut xdot = vec![0.0; le.n_states];
    let pt = Point {
        t: 0.5,
        tau: 0.5,
        x: &x,
        xdot: &[],
        u: &ue,
        p: &[],
    };
    explicit.dynamics(&pt, &mut xdot);
    for (m, mu) in muscles.iter().enumerate() {
        let want = smoothed_activation_derivative(e[m], a[m], 0.015, 0.06, 0.1);
        assert_eq!(xdot[le.path_activation.at(m)], want, "{}", mu.muscle.name);
        assert!(want * (e[m] - a[m]) > 0.0);
    }
    let mut ui = vec![0.0; li.n_controls];
    ui[li.actuators.at(0)] = 0.3;
    li.acceleration
        .of_mut(&mut ui)
        .copy_from_slice(le.v.of(&xdot));
    let rows = implicit.path_values(0.5, &x, &ui, &[]);
    let worst = li
        .skeletal
        .of(&rows)
        .iter()
        .fold(0.0f64, |w, r| w.max(r.abs()));
    assert!(worst < 1e-8, "largest implicit row {worst}");

    // The GRF goal reads the contact model at the state: 2 ((F_y − 300) / 30)².
    let mut out = vec![0.0; 1];
    explicit.integrand(&pt, &mut out);
    let want = 2.0 * ((contact[0][1] - 300.0) / 30.0).powi(2);
    assert!((out[0] - want).abs() < 1e-9 * want, "{} vs {want}", out[0]);

    // Periodicity by name.
    let mut periodic = problem_with(DynamicsForm::Explicit, true);
    let (s0, s1) = (
        &multibody.coordinates[3].name,
        &multibody.coordinates[6].name,
    );
    periodic.add_periodicity(s0, s1).unwrap();
    periodic.add_periodicity("lumbarAct", "lumbarAct").unwrap();
    assert!(periodic.add_periodicity("no_such_state", s1).is_err());
    assert!(periodic.add_periodicity(s0, "lumbarAct").is_err());
    let ocp = periodic.ocp().unwrap();
    assert_eq!(ocp.boundary.len(), 2);
    assert_eq!(ocp.boundary[1].name, "periodic lumbarAct -> lumbarAct");
    let mut xf = x.clone();
    xf[6] = q[6] + 0.25;
    let mut uf = ue.clone();
    uf[le.actuators.at(0)] = -0.2;
    let mut b = vec![0.0; 2];
    periodic.boundary(
        &Endpoints {
            t0: 0.0,
            tf: 1.0,
            x0: &x,
            xf: &xf,
            u0: &ue,
            uf: &uf,
            p: &[],
        },
        &mut b,
    );
    assert_eq!(b, vec![q[3] - (q[6] + 0.25), 0.3 + 0.2]);
}
