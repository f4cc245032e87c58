//! Each foot's floor height recovered from forces generated at known, different heights (the
//! per-foot floors of `FootContact::evaluate` and the fit of `fit_floor_heights`), on the 2022
//! paper's model with its calibrated sphere centres.

use model::multibody::{forward_kinematics, station_position, Data};
use msk::contact::MeasuredFrame;
use msk::FootContact;
use spatial::Vec3;

mod common;

#[test]
fn fitted_floor_heights_recover_each_foots_known_floor() {
    let model = common::sprinter();
    let nq = model.nq();
    let spheres = common::heel_and_toe_spheres(&model);
    let mut contact = common::feet(
        spheres,
        vec![0.0, 0.0],
        msk::GrfControls::PerSphere,
        msk::FreeContact::default(),
    );
    // Frames: the default pose lowered by a few millimetres each, with small velocities.
    let ty = model.coordinate_id("pelvis_ty").unwrap().0;
    let mut data = Data::new(&model);
    let q0 = vec![0.0; nq];
    forward_kinematics(&model, &mut data, &q0, &vec![0.0; nq]);
    let lowest = |foot: usize| {
        contact
            .spheres
            .iter()
            .filter(|s| s.foot == foot)
            .map(|s| station_position(&data, s.body, &Vec3::from_array(s.location)).y - s.radius)
            .fold(f64::INFINITY, f64::min)
    };
    // The known floors: 6 mm and 14 mm into the lowest sphere of each foot in the default pose.
    let truth = [lowest(0) + 0.006, lowest(1) + 0.014];
    contact.floor_heights_m = truth.to_vec();
    let mut rows: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> = Vec::new();
    for k in 0..7 {
        let mut q = q0.clone();
        q[ty] = -0.002 + 0.001 * k as f64;
        let v: Vec<f64> = (0..nq).map(|i| 0.01 * ((i + k) as f64).sin()).collect();
        forward_kinematics(&model, &mut data, &q, &v);
        let mut ext = Vec::new();
        let mut feet = vec![Vec3::zero(); 2];
        contact.evaluate(&data, &[], &mut ext, &mut feet);
        assert!(
            feet.iter().all(|f| f.y > 10.0),
            "both feet loaded: {feet:?}"
        );
        rows.push((q, v, feet.iter().map(|f| f.y).collect()));
    }
    let frames: Vec<MeasuredFrame<'_>> = rows
        .iter()
        .map(|(q, v, f)| MeasuredFrame {
            q,
            v,
            vertical_force_n: f,
        })
        .collect();
    contact.floor_heights_m = vec![0.0, 0.0];
    let centre = 0.5 * (truth[0] + truth[1]);
    let fit = contact.fit_floor_heights(&model, &frames, [centre - 0.05, centre + 0.05], 20.0);
    assert_eq!(fit.fitted, [true, true]);
    for (foot, (fitted, known)) in fit.heights_m.iter().zip(truth).enumerate() {
        assert!(
            (fitted - known).abs() < 1e-5,
            "foot {foot}: fitted {fitted} against {known}"
        );
        assert!(fit.rms_vertical_error_n[foot] < 1e-2, "{fit:?}");
    }
    // A foot never loaded is not fitted: its floor stays at the search's centre.
    let unloaded: Vec<Vec<f64>> = rows.iter().map(|(_, _, f)| vec![f[0], 0.0]).collect();
    let frames: Vec<MeasuredFrame<'_>> = rows
        .iter()
        .zip(&unloaded)
        .map(|((q, v, _), f)| MeasuredFrame {
            q,
            v,
            vertical_force_n: f,
        })
        .collect();
    let fit = contact.fit_floor_heights(&model, &frames, [centre - 0.05, centre + 0.05], 20.0);
    assert_eq!(fit.fitted, [true, false]);
    assert!((fit.heights_m[0] - truth[0]).abs() < 1e-5);
    assert_eq!(fit.heights_m[1], centre);
}

/// Free contact parameters (the 2018 abstract's calibration): the parameter vector holds every
/// sphere centre, then the stiffness and the dissipation; at the initial values the forces are
/// the fixed contact's, and at moved values they are those of the contact calibrated there (a
/// parameter read from the wrong slot, or a centre left at its initial place, changes them).
#[test]
fn free_contact_parameters_move_the_spheres_and_the_stiffness() {
    let model = common::sprinter();
    let nq = model.nq();
    let spheres = common::heel_and_toe_spheres(&model);
    let n = spheres.len();
    let fixed = common::feet(
        spheres,
        vec![0.0, 0.0],
        msk::GrfControls::PerFoot,
        msk::FreeContact::default(),
    );
    let mut free = fixed.clone();
    free.free = msk::FreeContact {
        position_box_m: Some([0.03, 0.01, 0.03]),
        stiffness: Some([1e5, 1e7]),
        dissipation: Some([0.01, 2.0]),
    };
    let names = free.parameter_names();
    assert_eq!(names.len(), 3 * n + 2);
    assert_eq!(names[1], format!("{}_y", free.spheres[0].name));
    assert_eq!(names[3 * n..], ["stiffness", "dissipation"]);
    let p0 = free.initial_parameters();
    let bounds = free.parameter_bounds();
    assert_eq!(bounds.len(), p0.len());
    assert!((bounds[1].upper - p0[1] - 0.01).abs() < 1e-15);
    assert_eq!((bounds[3 * n].lower, bounds[3 * n + 1].upper), (1e5, 2.0));

    // A pose with every sphere pressed into the floor.
    let mut data = Data::new(&model);
    let q0 = vec![0.0; nq];
    forward_kinematics(&model, &mut data, &q0, &vec![0.0; nq]);
    let lowest = fixed
        .spheres
        .iter()
        .map(|s| station_position(&data, s.body, &Vec3::from_array(s.location)).y - s.radius)
        .fold(f64::INFINITY, f64::min);
    let contact_floor = |c: &mut FootContact| c.floor_heights_m = vec![lowest + 0.01; 2];
    let mut fixed = fixed;
    contact_floor(&mut fixed);
    contact_floor(&mut free);
    let v: Vec<f64> = (0..nq).map(|i| 0.02 * (i as f64).cos()).collect();
    forward_kinematics(&model, &mut data, &q0, &v);
    let forces = |c: &FootContact, p: &[f64]| {
        let mut ext = Vec::new();
        let mut feet = vec![Vec3::zero(); 2];
        c.evaluate(&data, p, &mut ext, &mut feet);
        ext.iter()
            .map(|w| (w.force_in_world.to_array(), w.point_in_world.to_array()))
            .collect::<Vec<_>>()
    };
    assert_eq!(forces(&free, &p0), forces(&fixed, &[]));
    let mut p = p0.clone();
    p[3] += 0.004;
    p[4] -= 0.003;
    p[3 * n] *= 1.5;
    p[3 * n + 1] *= 0.5;
    let moved = forces(&free, &p);
    assert_ne!(moved, forces(&fixed, &[]));
    let calibrated = free.calibrated(&p);
    assert_eq!(calibrated.free, msk::FreeContact::default());
    assert_eq!(calibrated.parameters.stiffness, p[3 * n]);
    assert_eq!(calibrated.spheres[1].location[0], p[3]);
    assert_eq!(forces(&calibrated, &[]), moved);
}
