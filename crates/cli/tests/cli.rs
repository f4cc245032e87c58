//! The `sprintsim` binary end to end: real files in, files and exit codes out.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn data(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(p)
}

fn sprintsim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sprintsim"))
        .args(args)
        .output()
        .expect("sprintsim runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sprintsim-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn model_info_reports_mass_and_coordinates() {
    let out = sprintsim(&[
        "model",
        "info",
        s(&data(
            "haralabidis2022_sprint/sprinter_hamner37dof_contact.osim",
        )),
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("coordinates (37)"), "{text}");
    assert!(text.contains("knee_angle_r"));
    assert!(text.contains("total mass"));
}

#[test]
fn bad_input_exits_2_with_the_place_named() {
    let dir = temp_dir("bad");
    let truncated = dir.join("truncated.osim");
    let text = std::fs::read_to_string(data("gait10dof18musc_walking/subject01.osim")).unwrap();
    std::fs::write(&truncated, &text[..text.len() / 2]).unwrap();
    let out = sprintsim(&["-q", "model", "info", s(&truncated)]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("truncated.osim"), "{err}");
    let out = sprintsim(&["model", "info", s(&dir.join("missing.osim"))]);
    assert_eq!(out.status.code(), Some(2));
    // A motion for another model: its coordinate is named.
    let out = sprintsim(&[
        "-q",
        "muscles",
        "geometry",
        "--model",
        s(&data("gait10dof18musc_walking/subject01.osim")),
        "--coordinates",
        s(&data(
            "haralabidis2022_sprint/study2_p02_s_01_lowIK_modROI.mot",
        )),
        "--output",
        s(&dir.join("g.csv")),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("is not a coordinate of the model"), "{err}");
    assert!(!dir.join("g.csv").exists(), "no half result written");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn convert_ik_id_and_curves_write_their_files() {
    let dir = temp_dir("tools");
    let trc = dir.join("static.trc");
    let mot = dir.join("static_forces.mot");
    let out = sprintsim(&[
        "-q",
        "convert",
        s(&data("dorn2012_static_c3d/JA1Static05.c3d")),
        "--markers",
        s(&trc),
        "--forces",
        s(&mot),
        "--rotate",
        "z:-90,x:-90",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let markers = osim::trc::read_trc(&trc).unwrap();
    let reference = osim::trc::read_trc(&data("dorn2012_static_c3d/static.trc")).unwrap();
    assert_eq!(markers.marker_names, reference.marker_names);
    assert!(osim::table::read_table(&mot)
        .unwrap()
        .column_index("4_ground_force_vy")
        .is_some());

    let folder = "gait10dof18musc_walking";
    let motion = dir.join("walk_ik.mot");
    let out = sprintsim(&[
        "-q",
        "ik",
        "--model",
        s(&data(&format!("{folder}/subject01.osim"))),
        "--markers",
        s(&data(&format!("{folder}/subject01_walk.trc"))),
        "--setup",
        s(&data(&format!("{folder}/walk_Setup_IK.xml"))),
        "--time-range",
        "0.5",
        "1.0",
        "--output",
        s(&motion),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ik = osim::table::read_table(&motion).unwrap();
    assert_eq!(ik.in_degrees, Some(true));
    assert!((ik.time[0] - 0.5).abs() < 0.01 && (ik.time[ik.n_rows() - 1] - 1.0).abs() < 0.01);
    let errors = osim::table::read_table(&dir.join("walk_ik_marker_errors.sto")).unwrap();
    assert!(errors.column_index("marker_error_RMS").is_some());

    let id = dir.join("id.sto");
    let out = sprintsim(&[
        "-q",
        "id",
        "--model",
        s(&data("gait2392_walking/subject01_simbody.osim")),
        "--kinematics",
        s(&data("gait2392_walking/id_kinematics_opensim46.csv")),
        "--external-loads",
        s(&data("gait2392_walking/subject01_walk1_grf.xml")),
        "--output",
        s(&id),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ours = osim::table::read_table(&id).unwrap();
    let opensim =
        osim::table::read_table(&data("gait2392_walking/inverse_dynamics_opensim46.sto")).unwrap();
    let c = ours.column_index("knee_angle_r_moment").unwrap();
    let k = opensim.column_index("knee_angle_r_moment").unwrap();
    for r in 0..opensim.n_rows() {
        let scale = opensim.data[r][k].abs().max(1.0);
        assert!(
            (ours.data[r][c] - opensim.data[r][k]).abs() < 1e-6 * scale,
            "row {r}"
        );
    }

    let curve = dir.join("fl.csv");
    let out = sprintsim(&[
        "-q",
        "muscles",
        "curve",
        "active-force-length",
        "--from",
        "0.5",
        "--to",
        "1.5",
        "--step",
        "0.1",
        "--output",
        s(&curve),
    ]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&curve).unwrap();
    assert!(text.starts_with("x,value,derivative"));
    assert_eq!(text.lines().count(), 12);
    std::fs::remove_dir_all(&dir).ok();
}
