//! Each foot's floor height recovered from forces generated at known, different heights (the
//! per-foot floors of `FootContact::evaluate` and the fit of `fit_floor_heights`), on the 2022
//! paper's model with its calibrated sphere centres.

use model::contact::SmoothContactParameters;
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
    let mut contact = FootContact {
        feet: vec!["r".into(), "l".into()],
        spheres,
        floor_heights_m: vec![0.0, 0.0],
        parameters: SmoothContactParameters::haralabidis2022(1602213.46, 0.0725),
        grf_controls: msk::contact::GrfControls::PerSphere,
    };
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
        contact.evaluate(&data, &mut ext, &mut feet);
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
