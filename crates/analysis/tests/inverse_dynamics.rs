//! The inverse dynamics tool against OpenSim 4.6's own output on the shared walking trials,
//! from the exact kinematics the OpenSim tool used (`id_kinematics_opensim46.csv`).

use analysis::inverse_dynamics::{
    inverse_dynamics, run_inverse_dynamics_files, run_inverse_dynamics_setup, InverseDynamicsError,
    InverseDynamicsSettings, Kinematics, KinematicsSource,
};
use osim::external_loads::read_external_loads;
use osim::model_reader::read_model;
use osim::setup::{read_tool_setup, ToolSetup};
use osim::table::{read_table, Table};
use std::path::{Path, PathBuf};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(rel)
}

/// Every column and row agrees with OpenSim to 2e-7·max(1, |τ|) N·m, with OpenSim's column
/// names and order. Measured: 6.4e-8 (gait10dof18musc) and 6.6e-8 (gait2392) at worst, from
/// q, u, u̇ that the CSV holds to 10 significant digits (the data README measured them to
/// reproduce OpenSim's output to 5e-9 N·m; the `.sto` prints 8 decimals); the issue asked for
/// 1e-6.
fn check_against_opensim(folder: &str, model: &str, loads: &str) {
    let dir = data(folder);
    let out = std::env::temp_dir().join(format!(
        "sprintsim_id_{}_{}.sto",
        folder,
        std::process::id()
    ));
    let result = run_inverse_dynamics_files(
        &dir.join(model),
        &KinematicsSource::Explicit(&dir.join("id_kinematics_opensim46.csv")),
        Some(&dir.join(loads)),
        &InverseDynamicsSettings::default(),
        &out,
    )
    .unwrap();
    let reference = read_table(&dir.join("inverse_dynamics_opensim46.sto")).unwrap();
    assert_eq!(
        result.labels, reference.column_labels,
        "{folder}: column names/order"
    );
    assert_eq!(result.time.len(), reference.n_rows(), "{folder}: rows");
    let mut worst = 0.0f64;
    for (r, row) in reference.data.iter().enumerate() {
        assert!((result.time[r] - reference.time[r]).abs() < 1e-8);
        for (c, &expected) in row.iter().enumerate() {
            let got = result.generalized_forces[r][c];
            let err = (got - expected).abs() / expected.abs().max(1.0);
            worst = worst.max(err);
            assert!(
                err <= 2e-7,
                "{folder}: {} at t = {}: {got} vs OpenSim {expected}",
                reference.column_labels[c],
                reference.time[r]
            );
        }
    }
    // The written file reads back to the same numbers (to its printed precision).
    let written = read_table(&out).unwrap();
    std::fs::remove_file(&out).ok();
    assert_eq!(written.column_labels, result.labels);
    for (r, row) in written.data.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            assert!((v - result.generalized_forces[r][c]).abs() <= 1e-6 * v.abs().max(1.0));
        }
    }
    eprintln!("{folder}: worst relative difference to OpenSim {worst:.2e}");
}

#[test]
fn gait2392_matches_opensim() {
    check_against_opensim(
        "gait2392_walking",
        "subject01_simbody.osim",
        "subject01_walk1_grf.xml",
    );
}

#[test]
fn gait10dof18musc_matches_opensim() {
    check_against_opensim(
        "gait10dof18musc_walking",
        "subject01.osim",
        "subject01_walk_grf.xml",
    );
}

/// OpenSim's own ID setup run unchanged (`run-tool`): from the IK coordinates with OpenSim's
/// pipeline (pad, 6 Hz low-pass IIR, quintic GCV splines), t = 0.4–1.6 s, muscles excluded.
/// The issue asks for 1 N·m RMS per coordinate; we measured 3e-9 (the same processing as
/// OpenSim's to round-off), so the bound here is 1e-6 N·m RMS to keep the check sharp.
#[test]
fn gait2392_setup_from_coordinates_matches_opensim() {
    let dir = data("gait2392_walking");
    let ToolSetup::InverseDynamics(setup) =
        read_tool_setup(&dir.join("inverse_dynamics_opensim46_setup.xml")).unwrap()
    else {
        panic!("not an inverse dynamics setup");
    };
    let out = std::env::temp_dir().join(format!("sprintsim_id_setup_{}.sto", std::process::id()));
    let (r, written) = run_inverse_dynamics_setup(&setup, Some(&out)).unwrap();
    assert_eq!(written, out);
    std::fs::remove_file(&out).ok();
    let reference = read_table(&dir.join("inverse_dynamics_opensim46.sto")).unwrap();
    assert_eq!(r.labels, reference.column_labels);
    assert_eq!(r.time.len(), reference.n_rows());
    let mut worst = 0.0f64;
    for (c, label) in reference.column_labels.iter().enumerate() {
        let sq: f64 = (0..reference.n_rows())
            .map(|i| (r.generalized_forces[i][c] - reference.data[i][c]).powi(2))
            .sum();
        let rms = (sq / reference.n_rows() as f64).sqrt();
        worst = worst.max(rms);
        assert!(rms <= 1e-6, "{label}: RMS {rms} N·m");
    }
    eprintln!("gait2392 setup from coordinates: worst RMS difference to OpenSim {worst:.2e} N·m");
}

/// One frame of the model at rest in its default pose.
fn at_rest_in_default_pose(model: &model::multibody::Model) -> Kinematics {
    let n = model.nq();
    Kinematics {
        time: vec![0.0],
        q: vec![model.default_q()],
        u: vec![vec![0.0; n]],
        udot: vec![vec![0.0; n]],
    }
}

/// Physics: with no external loads, the pelvis (root) generalized forces are the net external
/// wrench needed to produce the whole-body motion; for a static pose the vertical one equals
/// the weight m·g exactly (no other force holds the body up).
#[test]
fn static_pose_needs_body_weight_on_the_vertical_root_coordinate() {
    let model = read_model(&data("gait10dof18musc_walking/subject01.osim")).unwrap();
    let kin = at_rest_in_default_pose(&model);
    let r = inverse_dynamics(&model, &kin, None, &InverseDynamicsSettings::default()).unwrap();
    let ty = r
        .labels
        .iter()
        .position(|l| l == "pelvis_ty_force")
        .unwrap();
    let weight = model.total_mass() * -model.gravity.y;
    assert!((r.generalized_forces[0][ty] - weight).abs() < 1e-9 * weight);
    let tx = r
        .labels
        .iter()
        .position(|l| l == "pelvis_tx_force")
        .unwrap();
    assert!(r.generalized_forces[0][tx].abs() < 1e-9);
}

/// `forces_to_exclude`: the sprinter's 13 HuntCrossleyForce contacts are reported as not
/// applied under the default `Muscles` (OpenSim 4.6 would apply them), and nothing under `All`.
#[test]
fn unapplied_model_forces_are_reported() {
    let model = read_model(&data(
        "haralabidis2022_sprint/sprinter_hamner37dof_contact.osim",
    ))
    .unwrap();
    let kin = at_rest_in_default_pose(&model);
    let r = inverse_dynamics(&model, &kin, None, &InverseDynamicsSettings::default()).unwrap();
    assert_eq!(r.not_applied.len(), 13, "{:?}", r.not_applied);
    assert!(r.not_applied.iter().all(|(_, t)| t == "HuntCrossleyForce"));
    let all = InverseDynamicsSettings {
        forces_to_exclude: vec!["All".into()],
        ..Default::default()
    };
    assert!(inverse_dynamics(&model, &kin, None, &all)
        .unwrap()
        .not_applied
        .is_empty());
    assert_eq!(r.labels.len(), 37);
}

/// Bad kinematics name the column and row; the time range must select rows.
#[test]
fn bad_kinematics_give_clear_errors() {
    let model = read_model(&data("gait10dof18musc_walking/subject01.osim")).unwrap();
    let table = read_table(&data("gait10dof18musc_walking/id_kinematics_opensim46.csv")).unwrap();

    let mut extra = table.clone();
    extra.column_labels[0] = "q_hip_flexion_x".into();
    match Kinematics::from_table(&model, &extra) {
        Err(InverseDynamicsError::UnknownCoordinate { coordinate, .. }) => {
            assert_eq!(coordinate, "hip_flexion_x")
        }
        other => panic!("expected UnknownCoordinate, got {other:?}"),
    }

    let mut missing: Table = table.clone();
    let k = missing.column_index("udot_knee_angle_l").unwrap();
    missing.column_labels.remove(k);
    for row in missing.data.iter_mut() {
        row.remove(k);
    }
    let e = Kinematics::from_table(&model, &missing).unwrap_err();
    assert!(e.to_string().contains("udot_knee_angle_l"), "{e}");

    let mut nan = table.clone();
    nan.data[3][5] = f64::NAN;
    match Kinematics::from_table(&model, &nan) {
        Err(InverseDynamicsError::NonFinite { row, column, .. }) => {
            assert_eq!(row, 4);
            assert_eq!(column, table.column_labels[5]);
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }

    let kin = Kinematics::from_table(&model, &table).unwrap();
    let loads =
        read_external_loads(&data("gait10dof18musc_walking/subject01_walk_grf.xml")).unwrap();
    let settings = InverseDynamicsSettings {
        time_range: Some((10.0, 11.0)),
        ..Default::default()
    };
    assert!(matches!(
        inverse_dynamics(&model, &kin, Some(&loads), &settings),
        Err(InverseDynamicsError::EmptyTimeRange { .. })
    ));
}

#[test]
fn external_loads_on_a_body_the_model_lacks_are_named_by_file_and_line() {
    let model = read_model(&data("gait10dof18musc_walking/subject01.osim")).unwrap();
    let table = read_table(&data("gait10dof18musc_walking/id_kinematics_opensim46.csv")).unwrap();
    let kin = Kinematics::from_table(&model, &table).unwrap();
    // The shipped loads, with the left foot's body misspelt (line 27 of the XML).
    let dir = std::env::temp_dir().join(format!("sprintsim_id_body_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let xml = std::fs::read_to_string(data("gait10dof18musc_walking/subject01_walk_grf.xml"))
        .unwrap()
        .replace(
            "<applied_to_body>calcn_l</applied_to_body>",
            "<applied_to_body>calcn_left</applied_to_body>",
        );
    std::fs::write(dir.join("loads.xml"), xml).unwrap();
    std::fs::copy(
        data("gait10dof18musc_walking/subject01_walk_grf.mot"),
        dir.join("subject01_walk_grf.mot"),
    )
    .unwrap();
    let loads = read_external_loads(&dir.join("loads.xml")).unwrap();
    let e = inverse_dynamics(
        &model,
        &kin,
        Some(&loads),
        &InverseDynamicsSettings::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("loads.xml"), "{e}");
    assert!(e.contains("calcn_left"), "{e}");
    assert!(e.contains("line 23"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A coordinates file (IK result) lacking one of the model's coordinates is an error naming
/// the coordinate and the file (OpenSim's tool would hold `knee_angle_l` at its default value
/// and compute torques for a motion that is not the subject's); nothing is written.
#[test]
fn coordinates_file_lacking_a_model_coordinate_is_an_error() {
    let text =
        std::fs::read_to_string(data("gait10dof18musc_walking/subject01_walk_IK.mot")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let labels = lines.iter().position(|l| l.starts_with("time\t")).unwrap();
    let k = lines[labels]
        .split('\t')
        .position(|c| c.trim() == "knee_angle_l")
        .unwrap();
    for line in &mut lines[..labels] {
        if line.starts_with("nColumns=") {
            *line = "nColumns=10".into();
        }
    }
    for line in &mut lines[labels..] {
        let mut fields: Vec<&str> = line.split('\t').collect();
        fields.remove(k);
        *line = fields.join("\t");
    }
    let dir = std::env::temp_dir().join(format!("sprintsim_id_missing_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mot = dir.join("no_left_knee_ik.mot");
    std::fs::write(&mot, lines.join("\n") + "\n").unwrap();
    let out = dir.join("id.sto");
    let e = run_inverse_dynamics_files(
        &data("gait10dof18musc_walking/subject01.osim"),
        &KinematicsSource::Coordinates {
            path: &mot,
            lowpass_hz: Some(6.0),
        },
        None,
        &InverseDynamicsSettings::default(),
        &out,
    )
    .unwrap_err();
    assert!(
        matches!(&e, InverseDynamicsError::MissingCoordinate { coordinate, .. } if coordinate == "knee_angle_l"),
        "{e:?}"
    );
    let message = e.to_string();
    assert!(message.contains(&mot.display().to_string()), "{message}");
    assert!(!out.exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// OpenSim's motion types on a model with Coupled coordinates (the Rajagopal model's
/// patellofemoral `knee_angle_r_beta`): the output columns are the ones OpenSim 4.6's
/// InverseDynamicsTool writes for this model (recorded by
/// `osim/tests/reference/opensim_models_reference.py`: `knee_angle_r_moment` but
/// `knee_angle_r_beta_force`), and a table in degrees converts the Rotational column only,
/// as OpenSim's `SimbodyEngine::scaleRotationalDofColumns` does.
#[test]
fn coupled_coordinates_follow_opensim() {
    let model = read_model(&data("opensim_models/RajagopalLaiUhlrich2023.osim")).unwrap();
    let kin = at_rest_in_default_pose(&model);
    let r = inverse_dynamics(&model, &kin, None, &InverseDynamicsSettings::default()).unwrap();
    for label in [
        "knee_angle_r_moment",
        "knee_angle_r_beta_force",
        "knee_angle_l_beta_force",
        "pelvis_tx_force",
        "pelvis_tilt_moment",
    ] {
        assert!(
            r.labels.iter().any(|l| l == label),
            "{label} in {:?}",
            r.labels
        );
    }
    assert!(!r.labels.iter().any(|l| l == "knee_angle_r_beta_moment"));

    let table = Table {
        name: "degrees".into(),
        column_labels: vec!["knee_angle_r".into(), "knee_angle_r_beta".into()],
        time: vec![0.0, 0.1, 0.2],
        data: vec![vec![30.0, 0.5]; 3],
        in_degrees: Some(true),
        metadata: vec![],
    };
    let traj = analysis::motion::CoordinateTrajectory::from_table(&model, &table).unwrap();
    let knee = model.coordinate_id("knee_angle_r").unwrap().0;
    let beta = model.coordinate_id("knee_angle_r_beta").unwrap().0;
    assert!((traj.q[0][knee] - 30f64.to_radians()).abs() < 1e-15);
    assert_eq!(traj.q[0][beta], 0.5);
}

/// Force elements the reader does not model are reported as not applied too: the dynamic
/// jumper's three `CoordinateLimitForce`s (OpenSim's tool applies them under the default
/// `Muscles`) beside its two `HuntCrossleyForce`s; one named in `forces_to_exclude` is not.
#[test]
fn unmodelled_force_elements_are_reported_as_not_applied() {
    let model = read_model(&data("opensim_models/DynamicJumperModel.osim")).unwrap();
    let kin = at_rest_in_default_pose(&model);
    let r = inverse_dynamics(&model, &kin, None, &InverseDynamicsSettings::default()).unwrap();
    let limits: Vec<&str> = r
        .not_applied
        .iter()
        .filter(|(_, t)| t == "CoordinateLimitForce")
        .map(|(n, _)| n.as_str())
        .collect();
    assert_eq!(
        limits,
        ["LumbarExtensionLimit", "KneeLimit_r", "KneeLimit_l"],
        "{:?}",
        r.not_applied
    );
    assert_eq!(r.not_applied.len(), 5, "{:?}", r.not_applied);
    let some = InverseDynamicsSettings {
        forces_to_exclude: vec!["Muscles".into(), "KneeLimit_r".into()],
        ..Default::default()
    };
    let r = inverse_dynamics(&model, &kin, None, &some).unwrap();
    assert!(r.not_applied.iter().all(|(n, _)| n != "KneeLimit_r"));
    assert_eq!(r.not_applied.len(), 4, "{:?}", r.not_applied);
}
