//! Inverse kinematics and stance detection on the shared real trials, against OpenSim.
//!
//! References: OpenSim's shipped IK motions in `shared/data`, and their marker errors computed
//! with OpenSim 4.6 by `tests/reference/opensim_ik_marker_errors.py` (CSV beside it).

use analysis::events::{assemble_grf, foot_tracks, ForcePlates, Side, StanceSettings};
use analysis::ik::{
    motion_to_q, read_markers_in_metres, run_ik, solve_ik, IkError, IkInput, IkJacobian, IkProblem,
    IkRun, IkSettings,
};
use osim::model_reader::read_model;
use osim::setup::{read_tool_setup, ToolSetup};
use osim::table::{read_table, read_table_with, TableReadSettings};
use std::path::{Path, PathBuf};

fn data(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(p)
}

fn reference(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference")
        .join(p)
}

/// Per-frame `marker_error_RMS` of OpenSim's shipped IK (OpenSim 4.6 forward kinematics).
fn opensim_rms(name: &str) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(reference(&format!("{name}_shipped_ik_marker_errors.csv")))
        .unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0], v[2])
        })
        .collect()
}

fn ik_setup(p: &str) -> osim::setup::InverseKinematicsSetup {
    match read_tool_setup(&data(p)).unwrap() {
        ToolSetup::InverseKinematics(s) => s,
        other => panic!("not an IK setup: {other:?}"),
    }
}

struct Comparison {
    ours_mean_rms: f64,
    opensim_mean_rms: f64,
    /// Largest per-frame difference between OpenSim's marker RMS of its own motion and ours
    /// of the same motion (checks our kinematics and marker set against OpenSim's).
    fk_agreement: f64,
    /// RMS over frames of our angle minus OpenSim's (degrees), lower-limb coordinates.
    angle_rms_deg: Vec<(String, f64)>,
}

fn compare(name: &str, run: &IkRun, frames: usize) -> Comparison {
    let dir = std::env::temp_dir().join(format!("sprintsim-ik-{name}-{}", std::process::id()));
    let run = IkRun {
        output_motion_file: dir.join("ik.mot"),
        ..run.clone()
    };
    let mut calls = 0;
    let result = run_ik(&run, &mut |done, total| {
        calls += 1;
        assert!(done <= total);
    })
    .unwrap();
    assert_eq!(calls, frames);
    assert_eq!(result.time.len(), frames, "{name}: frames solved");
    assert!(
        result.unconverged.is_empty(),
        "{name}: unconverged frames {:?}",
        result.unconverged
    );
    let errors = read_table(&dir.join("ik_marker_errors.sto")).unwrap();
    assert_eq!(errors.n_rows(), frames);

    let reference = opensim_rms(name);
    let opensim_mean_rms = reference.iter().take(frames).map(|r| r.1).sum::<f64>() / frames as f64;

    // OpenSim's motion through our kinematics and marker set.
    let model = read_model(&run.model_file).unwrap();
    let markers = read_markers_in_metres(&run.marker_file).unwrap();
    let problem = IkProblem::new(
        &model,
        &markers,
        "trc",
        run.tasks.as_deref(),
        None,
        &run.settings,
    )
    .unwrap();
    let shipped = match name {
        "hamner2010_running" => {
            read_table(&data("hamner2010_running/subject02_running_ik.mot")).unwrap()
        }
        _ => read_table(&data("gait10dof18musc_walking/subject01_walk_IK.mot")).unwrap(),
    };
    let shipped_q = motion_to_q(&model, &shipped);
    let mut fk_agreement = 0.0f64;
    for f in 0..frames {
        let e = problem.marker_errors(&shipped_q[f], &markers.positions[f]);
        fk_agreement = fk_agreement.max((e.marker_error_rms - reference[f].1).abs());
    }

    let lower_limb = [
        "hip_flexion",
        "hip_adduction",
        "hip_rotation",
        "knee_angle",
        "ankle_angle",
    ];
    let mut angle_rms_deg = Vec::new();
    for (c, coordinate) in model.coordinates.iter().enumerate() {
        let base = coordinate
            .name
            .trim_end_matches("_r")
            .trim_end_matches("_l");
        if !lower_limb.contains(&base) {
            continue;
        }
        let ss: f64 = (0..frames)
            .map(|f| (result.q[f][c] - shipped_q[f][c]).powi(2))
            .sum();
        angle_rms_deg.push((
            coordinate.name.clone(),
            (ss / frames as f64).sqrt().to_degrees(),
        ));
    }
    std::fs::remove_dir_all(&dir).ok();
    Comparison {
        ours_mean_rms: result.mean_rms(),
        opensim_mean_rms,
        fk_agreement,
        angle_rms_deg,
    }
}

/// Hamner running, first 120 frames (2 s, ~3 strides): our marker RMS, mean over frames, is no
/// worse than OpenSim's shipped IK's + 2 % (the bar); our forward kinematics
/// reproduces OpenSim's marker errors of its own motion to 1e-15 m (measured 6.6e-17 m here,
/// 4.2e-17 m on gait10dof: both evaluate the same stored angles, so only round-off of a
/// ~0.025 m RMS differs); lower-limb angles within 2.5° RMS of OpenSim's (measured: hip flexion
/// 1.8–2.0°, the rest 0.5–0.9°; OpenSim's own 4.6 re-run differs from the shipped file by
/// 0.7–1.4° RMS, up to 5° at the hips, README: the objective is flat along pelvis tilt/hip
/// flexion, and our fit has the lower marker error).
#[test]
fn hamner_running_matches_opensim() {
    let setup = ik_setup("hamner2010_running/Setup_IK.xml");
    let markers =
        read_markers_in_metres(&data("hamner2010_running/subject02_running.trc")).unwrap();
    let run = IkRun {
        time_range: Some((0.0, markers.time[119])),
        ..IkRun::from_setup(
            &setup,
            Some(data("hamner2010_running/subject02_registered.osim")),
            None,
            Some(PathBuf::from("unused.mot")),
        )
        .unwrap()
    };
    let c = compare("hamner2010_running", &run, 120);
    eprintln!(
        "hamner: mean marker RMS ours {:.5} m, OpenSim {:.5} m; FK agreement {:.2e} m; angle RMS diff (deg) {:?}",
        c.ours_mean_rms, c.opensim_mean_rms, c.fk_agreement, c.angle_rms_deg
    );
    assert!(c.fk_agreement < 1e-15, "FK disagreement {}", c.fk_agreement);
    assert!(
        c.ours_mean_rms <= 1.02 * c.opensim_mean_rms,
        "{} vs {}",
        c.ours_mean_rms,
        c.opensim_mean_rms
    );
    for (name, d) in &c.angle_rms_deg {
        assert!(*d < 2.5, "{name}: {d}° RMS from OpenSim");
    }
}

/// gait10dof18musc walking, all 151 frames, run config built from the folder's files (the
/// setup's relative paths assume another layout). Same marker bars as the Hamner test; with
/// 10 coordinates the optimum is well defined and both solvers reach it: angles within 0.05°
/// RMS (measured ≤ 0.011°).
#[test]
fn gait10dof_walking_matches_opensim() {
    let setup = ik_setup("gait10dof18musc_walking/walk_Setup_IK.xml");
    let run = IkRun::from_setup(
        &setup,
        Some(data("gait10dof18musc_walking/subject01.osim")),
        Some(data("gait10dof18musc_walking/subject01_walk.trc")),
        Some(PathBuf::from("unused.mot")),
    )
    .unwrap();
    let c = compare("gait10dof18musc_walking", &run, 151);
    eprintln!(
        "gait10dof: mean marker RMS ours {:.5} m, OpenSim {:.5} m; FK agreement {:.2e} m; angle RMS diff (deg) {:?}",
        c.ours_mean_rms, c.opensim_mean_rms, c.fk_agreement, c.angle_rms_deg
    );
    assert!(c.fk_agreement < 1e-15, "FK disagreement {}", c.fk_agreement);
    assert!(
        c.ours_mean_rms <= 1.02 * c.opensim_mean_rms,
        "{} vs {}",
        c.ours_mean_rms,
        c.opensim_mean_rms
    );
    for (name, d) in &c.angle_rms_deg {
        assert!(*d < 0.05, "{name}: {d}° RMS from OpenSim");
    }
}

/// Real data with defects: NaN gaps are solved with the markers present (the gap frames' RMS
/// stays within 1.5× of the complete solve's, the pose within 3°), millimetre data declared as
/// metres is refused as a unit mismatch, and a frame left with too few markers is named.
#[test]
fn hamner_bad_input() {
    let setup = ik_setup("hamner2010_running/Setup_IK.xml");
    let model = read_model(&data("hamner2010_running/subject02_registered.osim")).unwrap();
    let markers =
        read_markers_in_metres(&data("hamner2010_running/subject02_running.trc")).unwrap();
    let settings = IkSettings {
        accuracy: setup.accuracy,
        ..IkSettings::default()
    };
    let range = Some((0.0, markers.time[29]));
    let full = solve_ik(
        &IkInput {
            model: &model,
            markers: &markers,
            marker_file: "trc",
            tasks: Some(&setup.tasks),
            coordinate_data: None,
            time_range: range,
        },
        &settings,
        &mut |_, _| {},
    )
    .unwrap();

    let mut gappy = markers.clone();
    for name in ["R.Thigh.Front", "L.Shank.Upper", "R.Heel", "Sternum"] {
        let m = gappy.marker_index(name).unwrap();
        for f in 10..20 {
            gappy.positions[f][m] = [f64::NAN; 3];
        }
    }
    let gap = solve_ik(
        &IkInput {
            model: &model,
            markers: &gappy,
            marker_file: "trc",
            tasks: Some(&setup.tasks),
            coordinate_data: None,
            time_range: range,
        },
        &settings,
        &mut |_, _| {},
    )
    .unwrap();
    for f in 10..20 {
        assert!(
            gap.errors[f].marker_error_rms <= 1.5 * full.errors[f].marker_error_rms,
            "frame {f}"
        );
        for (c, coordinate) in model.coordinates.iter().enumerate() {
            let d = (gap.q[f][c] - full.q[f][c]).abs().to_degrees();
            if coordinate.motion_type == model::multibody::MotionType::Rotational
                && coordinate.name.contains("_angle")
            {
                assert!(d < 3.0, "frame {f} {}: {d}°", coordinate.name);
            }
        }
    }

    let raw = osim::trc::read_trc(&data("hamner2010_running/subject02_running.trc")).unwrap();
    let mut mislabelled = raw.clone();
    mislabelled.units = osim::trc::LengthUnit::Metres;
    let e = solve_ik(
        &IkInput {
            model: &model,
            markers: &mislabelled,
            marker_file: "subject02_running.trc",
            tasks: Some(&setup.tasks),
            coordinate_data: None,
            time_range: range,
        },
        &settings,
        &mut |_, _| {},
    )
    .unwrap_err();
    assert!(matches!(e, IkError::UnitMismatch { .. }), "{e}");
    assert!(e.to_string().contains("subject02_running.trc"), "{e}");

    let mut sparse = markers.clone();
    for p in sparse.positions[5].iter_mut().skip(4) {
        *p = [f64::NAN; 3];
    }
    let e = solve_ik(
        &IkInput {
            model: &model,
            markers: &sparse,
            marker_file: "trc",
            tasks: Some(&setup.tasks),
            coordinate_data: None,
            time_range: range,
        },
        &settings,
        &mut |_, _| {},
    )
    .unwrap_err();
    assert!(matches!(e, IkError::TooFewMarkers { frame: 6, .. }), "{e}");
}

/// Both Jacobian paths on the real Hamner model (CustomJoints with spline-coupled knee
/// translations, non-orthogonal ankle axes): motion-subspace and dual-number solves of 10
/// frames from the same start agree to 1e-7 rad/m (solved to accuracy 1e-10, so the bar is
/// the solutions', not the stopping rule's).
#[test]
fn hamner_jacobian_paths_agree() {
    let setup = ik_setup("hamner2010_running/Setup_IK.xml");
    let model = read_model(&data("hamner2010_running/subject02_registered.osim")).unwrap();
    let markers =
        read_markers_in_metres(&data("hamner2010_running/subject02_running.trc")).unwrap();
    let input = IkInput {
        model: &model,
        markers: &markers,
        marker_file: "trc",
        tasks: Some(&setup.tasks),
        coordinate_data: None,
        time_range: Some((0.0, markers.time[9])),
    };
    let solve = |jacobian| {
        let settings = IkSettings {
            accuracy: 1e-10,
            jacobian,
            ..IkSettings::default()
        };
        solve_ik(&input, &settings, &mut |_, _| {}).unwrap()
    };
    let (a, b) = (solve(IkJacobian::Auto), solve(IkJacobian::Dual));
    for f in 0..10 {
        for (c, (x, y)) in a.q[f].iter().zip(&b.q[f]).enumerate() {
            assert!(
                (x - y).abs() < 1e-7,
                "frame {f} {}: {x} vs {y}",
                model.coordinates[c].name
            );
        }
    }
}

/// The 2022 sprint: plates assigned to feet by the IK feet, and the events bounding the paper's
/// region of interest (README: right-foot touchdown of step 2 to left-foot take-off of step 3,
/// 0.436 s = `lowIK_modROI.mot`'s range 0.328–0.764 s). With the 20 N threshold on the raw
/// 2000 Hz plates the right touchdown is at 0.3414 s (the plate reads < 2 N until 0.3410 s),
/// 13.6 ms (3.4 IK frames) after the ROI start, and the left take-off at 0.7577 s, 6.3 ms before
/// its end: bars 15 ms and 8 ms. The two stances each last 0.15–0.2 s (sprint contacts).
#[test]
fn sprint_stances_bound_the_roi() {
    let dir = "haralabidis2022_sprint";
    let model = read_model(&data(&format!("{dir}/sprinter_hamner37dof_contact.osim"))).unwrap();
    let motion = read_table(&data(&format!("{dir}/study2_p02_s_01_lowIK.mot"))).unwrap();
    let roi = read_table(&data(&format!("{dir}/study2_p02_s_01_lowIK_modROI.mot"))).unwrap();
    let grf = read_table_with(
        &data(&format!("{dir}/study2_p02_s_01_labelled_grf.mot")),
        &TableReadSettings {
            allow_non_finite: true,
        },
    )
    .unwrap();
    let plates = ForcePlates::from_table(&grf).unwrap();
    assert_eq!(plates.plates.len(), 5);
    let feet = foot_tracks(&model, &motion.time, &motion_to_q(&model, &motion)).unwrap();
    let a = assemble_grf(&plates, &feet, &StanceSettings::default()).unwrap();
    let assigned: Vec<(String, Option<Side>)> = a
        .contacts
        .iter()
        .map(|c| (plates.plates[c.plate].name.clone(), c.foot))
        .collect();
    eprintln!("contacts: {:?}", a.contacts);
    eprintln!("stances: {:?}", a.stances);
    // Plates 5 and 1 are stepped on outside the IK's time range: no foot to assign.
    assert!(
        assigned.contains(&("4".into(), Some(Side::Right))),
        "{assigned:?}"
    );
    assert!(
        assigned.contains(&("2".into(), Some(Side::Left))),
        "{assigned:?}"
    );
    assert!(
        assigned
            .iter()
            .all(|(p, f)| f.is_none() == (p == "5" || p == "1")),
        "{assigned:?}"
    );
    // Plate 3 is never loaded (< 4 N): no contact.
    assert!(assigned.iter().all(|(p, _)| p != "3"), "{assigned:?}");
    let (roi_start, roi_end) = (roi.time[0], roi.time[roi.n_rows() - 1]);
    let right = a.stances.iter().find(|s| s.side == Side::Right).unwrap();
    let left = a.stances.iter().find(|s| s.side == Side::Left).unwrap();
    let td = right.touchdown.unwrap();
    let to = left.take_off.unwrap();
    assert!(
        td >= roi_start && td - roi_start < 0.015,
        "right touchdown {td} vs ROI start {roi_start}"
    );
    assert!(
        (to - roi_end).abs() < 0.008,
        "left take-off {to} vs ROI end {roi_end}"
    );
    for s in [right, left] {
        let d = s.duration().unwrap();
        assert!((0.15..0.2).contains(&d), "{s:?}");
    }
    // Per-foot COP lies under the foot during mid-stance: within 0.25 m of the heel in the
    // ground plane (foot length ≈ 0.26 m).
    let k = a.time.iter().position(|&t| t >= 0.43).unwrap();
    let cop = a.feet[0].point[k];
    let j = motion.time.iter().position(|&t| t >= 0.43).unwrap();
    let heel = feet[0].heel[j];
    let d = ((cop.x - heel.x).powi(2) + (cop.z - heel.z).powi(2)).sqrt();
    assert!(d < 0.25, "COP {cop:?} heel {heel:?}");
}
