//! The tracking study end to end on the committed synthetic stance (no shared data needed):
//! RMSE against a hand computation, bad input rejected before solving, a solve whose every
//! output opens with the project's own readers, and the twin experiment.

use sprint::anthropometry::{generate_sprinter, Anthropometry};
use sprint::demo::{demo_study, run_demo_with, DEMO_GRF, DEMO_MOTION, DEMO_PERTURBATION};
use sprint::report::{rmse, rmse_table, RmseInput};
use sprint::study::{Study, TimeWindow};
use sprint::tracking::{run_tracking, Experiment, QuietProgress, TrackingError};
use std::path::{Path, PathBuf};

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sprint_tracking_{tag}_{}", std::process::id()));
    std::fs::create_dir_all(dir.join("data")).unwrap();
    dir
}

/// The demo's files in `dir` and its study (the known contact parameters as the model's).
fn demo_files(dir: &Path) -> Study {
    std::fs::write(
        dir.join("sprinter_perturbed_contact.osim"),
        generate_sprinter(&Anthropometry::default()),
    )
    .unwrap();
    std::fs::write(dir.join("data/demo_stance_ik.mot"), DEMO_MOTION).unwrap();
    std::fs::write(dir.join("data/demo_stance_grf.mot"), DEMO_GRF).unwrap();
    demo_study(dir)
}

fn model() -> model::Model {
    osim::model_reader::parse_model(
        &generate_sprinter(&Anthropometry::default()),
        Path::new("sprinter.osim"),
    )
    .unwrap()
}

#[test]
fn rmse_table_matches_a_hand_computation() {
    let model = model();
    let nq = model.nq();
    let id = |n: &str| model.coordinate_id(n).unwrap().0;
    let nodes = 4;
    let exp_q = vec![vec![0.1; nq]; nodes];
    let exp_qdot = vec![vec![1.0; nq]; nodes];
    let mut sim_q = exp_q.clone();
    let mut sim_qdot = exp_qdot.clone();
    for (k, (q, qd)) in sim_q.iter_mut().zip(&mut sim_qdot).enumerate() {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        q[id("pelvis_tilt")] += 0.01; // RMSE 0.01 rad
        q[id("pelvis_list")] += 0.02 * sign; // RMSE 0.02 rad: the pelvis-orientation maximum
        q[id("pelvis_ty")] += 0.005 * sign; // RMSE 0.5 cm
        q[id("knee_angle_r")] += if k < 2 { 0.0 } else { 0.04 }; // RMSE 0.04/√2 rad
        q[id("hip_flexion_l")] += 0.01;
        qd[id("pelvis_tx")] += 0.3 * sign; // RMSE 0.3 m/s
        qd[id("ankle_angle_r")] += 2.0; // RMSE 2 rad/s
        qd[id("pelvis_rotation")] -= 0.5; // RMSE 0.5 rad/s
    }
    let exp_grf = vec![[100.0, 1000.0, 0.0]; nodes];
    let sim_grf: Vec<[f64; 3]> = (0..nodes)
        .map(|k| {
            if k % 2 == 0 {
                [150.0, 900.0, 10.0]
            } else {
                [50.0, 1100.0, -10.0]
            }
        })
        .collect();
    let bw = 700.0;
    let t = rmse_table(
        &model,
        &RmseInput {
            sim_q: &sim_q,
            sim_qdot: &sim_qdot,
            exp_q: &exp_q,
            exp_qdot: &exp_qdot,
            sim_grf: &sim_grf,
            exp_grf: &exp_grf,
            body_weight_n: bw,
        },
    );
    let deg = 180.0 / std::f64::consts::PI;
    // Sums of a few squares: agreement to rounding (1e-12 relative).
    let close = |a: f64, b: f64| assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{a} vs {b}");
    close(t.pelvis_orientation_deg, 0.02 * deg);
    close(t.pelvis_translation_cm, 0.5);
    close(t.joint_angle_deg, 0.04 / 2f64.sqrt() * deg);
    close(t.pelvis_orientation_velocity_deg_s, 0.5 * deg);
    close(t.pelvis_translation_velocity_m_s, 0.3);
    close(t.joint_angular_velocity_deg_s, 2.0 * deg);
    close(t.grf_ap_bw, 50.0 / bw);
    close(t.grf_vertical_bw, 100.0 / bw);
    close(t.grf_ml_bw, 10.0 / bw);
    close(
        rmse(&[1.0, 2.0, 3.0], &[1.0, 0.0, 3.0]),
        (4.0f64 / 3.0).sqrt(),
    );
}

#[test]
fn bad_input_is_rejected_before_solving() {
    let dir = temp_dir("bad_input");
    let base = demo_files(&dir);

    // A window in which the foot is not yet loaded: the first 4 ms after touchdown, where the
    // demo's vertical GRF (32–64 N) stays under a 100 N contact threshold.
    let mut study = base.clone();
    study.window.time = TimeWindow::Explicit { t0: 0.0, t1: 0.004 };
    study.window.threshold_n = 100.0;
    let err = Experiment::load(&study).unwrap_err();
    assert!(matches!(err, TrackingError::NoContact { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("no force-plate contact") && msg.contains("demo_stance_grf.mot"),
        "{msg}"
    );

    // A GRF file that stops before the motion does.
    let text: String = DEMO_GRF
        .lines()
        .filter(|l| {
            match l
                .split('\t')
                .next()
                .and_then(|t| t.trim().parse::<f64>().ok())
            {
                Some(t) => t <= 0.06 + 1e-9,
                None => !l.starts_with("nRows"),
            }
        })
        .map(|l| format!("{l}\n"))
        .collect();
    let short = dir.join("data/short_grf.mot");
    std::fs::write(&short, text).unwrap();
    let mut study = base.clone();
    study.grf.file = short;
    let msg = Experiment::load(&study).unwrap_err().to_string();
    assert!(
        msg.contains("does not cover") && msg.contains("short_grf.mot"),
        "{msg}"
    );

    // Contact bounds that exclude the model's (initial) stiffness.
    let mut study = base.clone();
    study.contact.free.stiffness_bounds = [2.0e6, 5.0e6];
    let msg = Experiment::load(&study).unwrap_err().to_string();
    assert!(
        msg.contains("contact.stiffness") && msg.contains("outside its bounds"),
        "{msg}"
    );

    // The same through run_tracking: nothing is solved or written.
    let out = dir.join("never");
    assert!(run_tracking(&study, &out, &mut QuietProgress, None).is_err());
    assert!(!out.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn twin_experiment_recovers_contact_and_motion_and_every_output_opens() {
    let dir = temp_dir("twin");
    let out = dir.join("out");
    // The demo itself: the committed twin data tracked from stiffness ×1.3 and dissipation ×1.5
    // with all 14 contact parameters free (6 centres in x, y within ±1 cm, stiffness,
    // dissipation). Measured (reproducible since the ordering is pinned to one thread):
    // stiffness within 1.2 %, dissipation within 3.3 %, centres within 0.24 mm (only right_1,
    // right_2 and right_6 are loaded; the others stay at their start), GRF within 0.0002 BW,
    // joint angles within 0.015°, pelvis translation within 0.002 cm. The limits are about 2.5×
    // to 10× those: room for another CPU's rounding (another path to the same optimum), while a
    // wrong contact model or a lost identification (errors of the perturbation's 30 % and 50 %)
    // still fails.
    let demo = run_demo_with(&out, &DEMO_PERTURBATION, &mut QuietProgress, None).unwrap();
    let outcome = &demo.tracking;
    assert!(outcome.converged, "{}", outcome.solver.status);
    let r = &demo.recovery;
    assert!(r.stiffness_relative_error < 0.03, "{r:?}");
    assert!(r.dissipation_relative_error < 0.08, "{r:?}");
    assert!(r.max_sphere_error_m < 0.001, "{r:?}");
    let t = &outcome.rmse;
    for (row, value, limit) in [
        ("joint angle (deg)", t.joint_angle_deg, 0.1),
        ("pelvis translation (cm)", t.pelvis_translation_cm, 0.02),
        ("AP GRF (BW)", t.grf_ap_bw, 0.002),
        ("vertical GRF (BW)", t.grf_vertical_bw, 0.002),
        ("ML GRF (BW)", t.grf_ml_bw, 0.002),
    ] {
        assert!(
            value < limit,
            "{row}: {value} >= {limit}\n{}",
            outcome.rmse_text
        );
    }

    // Every output opens with the project's readers.
    let model = model();
    for f in &outcome.files {
        let name = f.file_name().unwrap().to_string_lossy().to_string();
        match f.extension().and_then(|e| e.to_str()) {
            Some("sto") if name.ends_with("_solution.sto") => {
                // Moco's layout: NaN below the first row in the parameter columns.
                let settings = osim::table::TableReadSettings {
                    allow_non_finite: true,
                };
                let t = osim::table::read_table_with(f, &settings).unwrap();
                let count = |k: &str| -> usize { t.metadata_value(k).unwrap().parse().unwrap() };
                assert_eq!(count("num_states"), 2 * model.nq(), "{name}");
                assert_eq!(count("num_controls"), model.nq(), "{name}");
                assert_eq!(
                    count("num_states")
                        + count("num_controls")
                        + count("num_derivatives")
                        + count("num_parameters"),
                    t.n_columns(),
                    "{name}"
                );
                let last = t.n_columns() - 1;
                assert!(
                    t.data[0][last].is_finite() && t.data[1][last].is_nan(),
                    "{name}"
                );
            }
            Some("sto") | Some("mot") => {
                let t = osim::table::read_table(f).unwrap_or_else(|e| panic!("{name}: {e}"));
                assert!(t.n_rows() > 0, "{name}");
            }
            Some("xml") => {
                let loads = osim::external_loads::read_external_loads(f)
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
                loads.check_bodies(&model).unwrap();
                // The stance foot's force at mid-stance: the simulated vertical GRF, upwards
                // and above half the demo sprinter's body weight (708 N).
                let right = loads.force("right").unwrap();
                let mid = 0.5 * (outcome.window.0 + outcome.window.1);
                let force = right.evaluate(mid).force.unwrap();
                assert!(force[1] > 354.0, "{name}: {force:?}");
            }
            Some("csv") => {
                let text = std::fs::read_to_string(f).unwrap();
                assert!(text.starts_with("iteration,objective,"), "{name}");
                assert!(text.lines().count() > outcome.solver.iterations, "{name}");
            }
            Some("html") => {
                let page = std::fs::read_to_string(f).unwrap();
                assert!(page.contains("id=\"report-data\""), "{name}");
                assert!(page.contains("9 of 9 rows within Table 1"), "{name}");
                check_in_browser(f, outcome.report.plot_count());
            }
            Some("json") => {
                let v: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
                assert!(v.is_object(), "{name}");
            }
            Some("osim") => {
                let m = osim::model_reader::read_model(f).unwrap();
                assert_eq!(m.nq(), model.nq());
                let s = m
                    .contact_geometry
                    .iter()
                    .find(|g| g.name == "right_3")
                    .unwrap();
                let c = outcome
                    .contact
                    .spheres
                    .iter()
                    .find(|s| s.name == "right_3")
                    .unwrap();
                assert_eq!(
                    [s.location.x, s.location.y, s.location.z],
                    c.location,
                    "{name}"
                );
            }
            Some("png") => assert_eq!(&std::fs::read(f).unwrap()[1..4], b"PNG", "{name}"),
            Some("svg") => assert!(std::fs::read_to_string(f).unwrap().contains("<polyline")),
            Some("txt") => {
                let text = std::fs::read_to_string(f).unwrap();
                let expected = if name == "residuals.txt" {
                    "Verdict"
                } else {
                    "Vertical GRF"
                };
                assert!(text.contains(expected), "{name}");
            }
            Some("toml") => assert!(Study::load(f).is_ok(), "{name}"),
            other => panic!("unexpected output {name} ({other:?})"),
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "pelvis_orientation_deg",
        "pelvis_translation_cm",
        "joint_angle_deg",
        "pelvis_orientation_velocity_deg_s",
        "pelvis_translation_velocity_m_s",
        "joint_angular_velocity_deg_s",
        "grf_ap_bw",
        "grf_vertical_bw",
        "grf_ml_bw",
    ] {
        assert!(summary["rmse"][key].is_f64(), "rmse.{key}");
    }
    for key in [
        "status",
        "iterations",
        "wall_time_s",
        "derivative_time_s",
        "solver_time_s",
    ] {
        assert!(!summary["solver"][key].is_null(), "solver.{key}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `report.html` of a real solve in headless Chromium (skipped where it is not installed,
/// except on CI, where `.ci/run` installs it): every plot drawn, no script error.
fn check_in_browser(page: &Path, plots: usize) {
    let chromium = Path::new("/usr/bin/chromium");
    if !chromium.exists() {
        assert_ne!(
            std::env::var("CI").as_deref(),
            Ok("true"),
            "/usr/bin/chromium is missing on CI: .ci/run installs the `chromium` package"
        );
        return;
    }
    let profile = page.with_file_name("chromium_profile");
    let out = std::process::Command::new("timeout")
        .arg("120")
        .arg(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--virtual-time-budget=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&profile);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dom = String::from_utf8_lossy(&out.stdout);
    assert!(
        !dom.contains("data-errors="),
        "script errors in {}",
        page.display()
    );
    let marker = format!("data-rendered=\"{plots} plots\"");
    assert!(dom.contains(&marker), "no `{marker}` in the DOM");
    // No plot without data: every one has at least one series drawn.
    assert!(!dom.contains("data-series=\"0\""));
    assert_eq!(dom.matches("data-series=").count(), plots);
    // The stick figure drew a frame of the solved motion.
    assert!(dom.contains("data-frames=\""), "stick figure not drawn");
}

/// The committed "measured" stance is a motion the athlete could make: every coordinate of every
/// frame inside the generated model's range (Hamner's ranges: knee −145°…10°, elbow 0°…150°,
/// …). The synthesis' state bounds are the data range widened by `state_margin`, not the
/// model's, so a pose with a wrong sign convention would pass through it; this catches it
/// (1e-9 rad or m: the table's printed precision).
#[test]
fn demo_motion_stays_inside_the_coordinate_ranges() {
    let model = model();
    let table = osim::table::parse_sto(
        DEMO_MOTION,
        Path::new("demo_stance_ik.mot"),
        &Default::default(),
    )
    .unwrap();
    assert_eq!(table.in_degrees, Some(true));
    assert!(table.n_rows() > 1);
    for c in &model.coordinates {
        let column = table
            .column(&c.name)
            .unwrap_or_else(|| panic!("demo motion lacks `{}`", c.name));
        let rotational = c.motion_type == model::multibody::MotionType::Rotational;
        for (t, v) in table.time.iter().zip(column) {
            let v = if rotational { v.to_radians() } else { v };
            assert!(
                v >= c.range[0] - 1e-9 && v <= c.range[1] + 1e-9,
                "{} = {v} at t = {t} s outside [{}, {}]",
                c.name,
                c.range[0],
                c.range[1]
            );
        }
    }
}

/// Regenerates the committed demo data: `SPRINT_BLESS=1 cargo test -p sprint --profile ci
/// --test tracking regenerate_demo_data -- --ignored`.
#[test]
#[ignore = "regenerates crates/sprint/data/demo (SPRINT_BLESS=1)"]
fn regenerate_demo_data() {
    if std::env::var("SPRINT_BLESS").as_deref() != Ok("1") {
        return;
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/demo");
    let truth = sprint::demo::synthesise_demo_data(&dir, &mut QuietProgress).unwrap();
    assert_eq!(truth.spheres.len(), 6);
}
