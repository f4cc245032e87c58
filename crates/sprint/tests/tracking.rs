//! The tracking study end to end: on the committed synthetic stance (no shared data needed),
//! RMSE against a hand computation, bad input rejected before solving, a solve whose every
//! output opens with the project's own readers, and the twin experiment; on the real trial
//! (`../shared/data`), the example study at a reduced size against Table 1 of the 2018
//! abstract.

use sprint::anthropometry::{generate_sprinter, Anthropometry};
use sprint::demo::{demo_study, run_demo_with, DEMO_GRF, DEMO_MOTION, DEMO_PERTURBATION};
use sprint::report::{rmse, rmse_table, RmseInput, RmseTable};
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

/// The twin experiment runs in a process of its own, as `sprintsim demo` does: a solve's
/// rounding depends on what the process did before (measured in `docs/performance.md`, "A
/// flat-valley solve depends on the process's history", on the twin data of then, whose
/// optimum was flat), so its figures are measured in a fresh process.
#[test]
fn twin_experiment_recovers_contact_and_motion_and_every_output_opens() {
    let name = "twin_experiment_in_a_fresh_process";
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            name,
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .output()
        .unwrap();
    let log =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("1 passed"), "the child ran no test:\n{log}");
}

#[test]
#[ignore = "run in a fresh process by twin_experiment_recovers_contact_and_motion_and_every_output_opens"]
fn twin_experiment_in_a_fresh_process() {
    // As `sprintsim` at its start (the demo study sets no `blas_threads`).
    ocp::process::tune_once(&ocp::process::ProcessTuning::default());
    let dir = temp_dir("twin");
    let out = dir.join("out");
    // The demo itself: the committed twin data (a motion the model performs under the known
    // contact without pelvis actuators) tracked without pelvis actuators from stiffness ×1.3,
    // dissipation ×1.5 and three loaded spheres' centres moved 3 mm in x and 2 mm in y (the
    // start 3.6 mm from the known centres), with all 14 contact parameters free (6 centres in
    // x, y within ±1 cm of the start, stiffness, dissipation). Measured (2026-12-22, OpenBLAS's
    // Haswell kernels pinned by .cargo/config.toml, the ordering pinned to one thread): 82
    // iterations; stiffness within 0.024 %, dissipation within 0.53 %; the four loaded
    // centres within 0.96 mm of the known ones (y, normal to the sole: 0.03, 0.01, 0.24,
    // 0.22 mm; x, along the foot: 0.40, 0.68, 0.65, 0.94 mm; right_5 starts at its known
    // place), the two unloaded ones within 0.16 mm of where they start. The limits leave room
    // for another CPU's rounding (10× to 20× the measured errors, all far below the start's).
    let demo = run_demo_with(&out, &DEMO_PERTURBATION, &mut QuietProgress, None).unwrap();
    let outcome = &demo.tracking;
    assert!(outcome.converged, "{}", outcome.solver.status);
    let r = &demo.recovery;
    eprintln!(
        "{r:?}\n{}\n{} iterations",
        outcome.rmse_text, outcome.solver.iterations
    );
    assert!(r.stiffness_relative_error < 0.005, "{r:?}");
    assert!(r.dissipation_relative_error < 0.05, "{r:?}");
    assert_eq!(
        r.loaded_spheres,
        ["right_1", "right_2", "right_5", "right_6"]
    );
    assert!(r.initial_max_loaded_sphere_error_m > 0.0035, "{r:?}");
    for s in &r.spheres {
        let start: Vec<f64> = (0..3).map(|a| s.initial[a] - s.known[a]).collect();
        // z is not free (box 0): it stays at the start, which is the known z.
        assert_eq!(s.error_m[2], 0.0, "{}", s.name);
        if !s.loaded {
            continue;
        }
        assert!(s.peak_indentation_m > 0.005, "{s:?}");
        for (axis, (error, start)) in s.error_m.iter().zip(&start).take(2).enumerate() {
            assert!(error.abs() < 0.0015, "{} axis {axis}: {s:?}", s.name);
            if *start != 0.0 {
                assert!(
                    error.abs() < 0.5 * start.abs(),
                    "{} axis {axis}: {s:?}",
                    s.name
                );
            }
        }
    }
    assert!(r.max_unloaded_sphere_error_m < 5e-4, "{r:?}");
    // The ground moves the athlete: no pelvis actuator, and the dynamics hold with the contact
    // model's forces (the largest constraint violation within 0.01 in its row's units; measured
    // 1.6e-5 N, a contact row).
    assert!(
        outcome.residuals.coordinates.iter().all(|c| c.peak == 0.0),
        "{:?}",
        outcome.residuals
    );
    let worst = outcome
        .solver
        .largest_violations
        .iter()
        .map(|v| v.physical.abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.01, "largest constraint violation {worst}");
    let t = &outcome.rmse;
    for (row, value, limit) in [
        ("joint angle (deg)", t.joint_angle_deg, 0.1),
        ("pelvis translation (cm)", t.pelvis_translation_cm, 0.02),
        ("AP GRF (BW)", t.grf_ap_bw, 0.004),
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
                let expected = match name.as_str() {
                    "residuals.txt" => "pelvis_ty ",
                    _ => "Vertical GRF",
                };
                assert!(text.contains(expected), "{name}: {text}");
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
    if !Path::new(sprint::html_report::CHROMIUM).exists() {
        assert_ne!(
            std::env::var("CI").as_deref(),
            Ok("true"),
            "{} is missing on CI: .ci/run installs the `chromium` package",
            sprint::html_report::CHROMIUM
        );
        return;
    }
    let dom = sprint::html_report::headless_dom(page, &page.with_file_name("chromium_profile"))
        .unwrap_or_else(|e| panic!("{e}"));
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
    // The stick figure drew a frame of the solved motion, and its force arrows.
    assert!(dom.contains("data-frames=\""), "stick figure not drawn");
    assert!(dom.contains("data-arrows=\""), "force arrows not drawn");
}

/// The committed "measured" stance is a motion the athlete could make: every coordinate of every
/// frame inside the generated model's range (Hamner's ranges: knee −145°…10°, elbow 0°…150°,
/// …). The synthesis' state bounds are the data range widened by `state_margin`, not the
/// model's, so a pose with a wrong sign convention would pass through it; this catches it.
/// Tolerance 1e-6 rad or m: the forearms' `pro_sup`, which the reference holds at its range
/// limit 0, is free within those bounds and drifts up to 3.7e-7 rad (2e-5°) below it in the
/// consistent twin; a sign or unit error is degrees off.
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
                v >= c.range[0] - 1e-6 && v <= c.range[1] + 1e-6,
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

/// `[residuals] mode` sets the six pelvis actuators' bounds and penalty and nothing else:
/// free as any joint, penalised within the Hicks thresholds of the data (5 % of the peak
/// measured force; 1 % of COM height × that force) with one penalty row each, none fixed at 0.
#[test]
fn residual_modes_bound_and_penalise_only_the_pelvis_actuators() {
    use sprint::study::ResidualMode;
    use sprint::tracking::TrackingProblem;
    let dir = temp_dir("residual_modes");
    let mut study = demo_files(&dir);
    study.source = dir.join("demo_study.toml");
    let exp = Experiment::load(&study).unwrap();
    let scale = exp.residual_scale();
    // The demo stance: about 4.2 body weights at peak, COM about 1 m high.
    let bw = exp.body_weight_n;
    assert!(
        (3.5..5.0).contains(&(scale.peak_external_force_n / bw)),
        "{scale:?}"
    );
    assert!((0.8..1.2).contains(&scale.com_height_m), "{scale:?}");
    let bounds_of = |mode: ResidualMode| {
        let mut s = study.clone();
        s.residuals.mode = mode;
        let (p, _) = TrackingProblem::new(&exp, &s)
            .unwrap()
            .ocp_and_guess()
            .unwrap();
        let bound = |name: &str| p.controls.iter().find(|c| c.name == name).unwrap().bounds;
        let penalties = p
            .integrals
            .iter()
            .filter(|n| n.starts_with("residuals/"))
            .count();
        (
            bound("pelvis_ty_force"),
            bound("pelvis_tilt_moment"),
            bound("knee_angle_r_moment"),
            penalties,
        )
    };
    let (ty, tilt, knee, n) = bounds_of(ResidualMode::Free);
    assert_eq!((ty.upper, tilt.upper, n), (2500.0, 1000.0, 0));
    let (ty_p, tilt_p, knee_p, n_p) = bounds_of(ResidualMode::Penalised);
    assert!(
        (ty_p.upper - scale.force_threshold_n()).abs() < 1e-9,
        "{ty_p:?}"
    );
    assert!(
        (tilt_p.upper - scale.moment_threshold_nm()).abs() < 1e-9,
        "{tilt_p:?}"
    );
    assert_eq!(n_p, 6);
    let (ty_n, tilt_n, knee_n, n_n) = bounds_of(ResidualMode::None);
    assert_eq!(
        (ty_n.lower, ty_n.upper, tilt_n.upper, n_n),
        (0.0, 0.0, 0.0, 0)
    );
    // The joints are untouched by the mode.
    assert_eq!(knee, knee_p);
    assert_eq!(knee, knee_n);
    std::fs::remove_dir_all(&dir).ok();
}

/// `[contact] grf_controls = "sphere"`: a GRF control triple per sphere (the 2022 paper's
/// formulation) instead of per foot. The guess gives each sphere the initial contact model's
/// force at the data, so the consistency rows vanish there and each foot's controls sum to the
/// foot's model force; the GRF tracking term still tracks each foot's measured force (with a
/// control per sphere it reads their sum, so it is the same at the guess as the per-foot
/// problem's with the same foot forces).
#[test]
fn grf_controls_per_sphere_start_consistent_with_the_contact_model() {
    use sprint::study::GrfControlsKey;
    use sprint::tracking::TrackingProblem;
    let dir = temp_dir("grf_per_sphere");
    let mut study = demo_files(&dir);
    study.source = dir.join("demo_study.toml");
    study.contact.grf_controls = GrfControlsKey::Sphere;
    let exp = Experiment::load(&study).unwrap();
    let tracking = TrackingProblem::new(&exp, &study).unwrap();
    let (problem, guess) = tracking.ocp_and_guess().unwrap();
    let msk = &tracking.msk;
    let contact = tracking.contact();
    let l = &msk.layout;
    assert_eq!(l.grf.len, 3 * contact.spheres.len());
    let sphere = &contact.spheres[0].name;
    assert!(problem
        .controls
        .iter()
        .any(|c| c.name == format!("grf_{sphere}_y")));
    assert!(!problem.controls.iter().any(|c| c.name == "grf_r_y"));
    let p0 = msk.initial_parameters();
    let nq = exp.nq();
    let mut loaded = 0;
    for (k, row) in exp.targets.iter().enumerate() {
        let mut x = vec![0.0; l.n_states];
        l.q.of_mut(&mut x).copy_from_slice(&row[..nq]);
        l.v.of_mut(&mut x).copy_from_slice(&row[nq..2 * nq]);
        let mut u = vec![0.0; l.n_controls];
        for (c, name) in msk.control_names.iter().enumerate() {
            u[c] = guess.columns[name][k];
        }
        let feet = msk.contact_forces(&x, p0);
        for (f, summed) in msk.foot_grf_controls(&u).iter().enumerate() {
            for axis in 0..3 {
                assert!(
                    (summed[axis] - feet[f][axis]).abs() < 1e-9 * (1.0 + feet[f][axis].abs()),
                    "t = {}: foot {f} axis {axis}: {} against {}",
                    exp.target_times[k],
                    summed[axis],
                    feet[f][axis]
                );
            }
            loaded += usize::from(feet[f][1] > 100.0);
        }
        let rows = msk.path_values(exp.target_times[k], &x, &u, p0);
        let worst = l
            .grf_consistency
            .of(&rows)
            .iter()
            .fold(0.0f64, |m, r| m.max(r.abs()));
        assert!(worst < 1e-9, "consistency row {worst} at the guess");
    }
    assert!(loaded > 0, "the demo stance loads a foot");
    std::fs::remove_dir_all(&dir).ok();
}

/// On the demo's consistent twin data (a motion the model performs under the known contact
/// without pelvis actuators), started at the known contact, penalised pelvis actuators (the
/// default mode: bounded by the Hicks thresholds, here 148 N and 29 N·m, and penalised) end
/// below 1 % of body weight and 1 % of body weight × COM height: the ground carries the
/// athlete. Measured (2026-12-22): 155 iterations, peaks below 0.04 N and 0.021 N·m. (The twin
/// data made before then, with free pelvis actuators, needed up to 2441 N.)
#[test]
fn penalised_residuals_on_consistent_twin_data_stay_below_one_percent_of_body_weight() {
    use sprint::study::ResidualMode;
    let dir = temp_dir("residual_penalised");
    let mut study = demo_files(&dir);
    study.source = dir.join("demo_study.toml");
    study.residuals.mode = ResidualMode::Penalised;
    let out = dir.join("out");
    let outcome = run_tracking(&study, &out, &mut QuietProgress, None).unwrap();
    eprintln!(
        "{} in {} iterations\n{:?}",
        outcome.solver.status, outcome.solver.iterations, outcome.residuals
    );
    assert!(outcome.converged, "{}", outcome.solver.status);
    let bw = Experiment::load(&study).unwrap().body_weight_n;
    let com = outcome.residuals.scale.com_height_m;
    for r in &outcome.residuals.coordinates {
        let limit = if r.rotational {
            0.01 * bw * com
        } else {
            0.01 * bw
        };
        assert!(
            r.peak < limit,
            "{}: peak {} >= {limit}",
            r.coordinate,
            r.peak
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// With free pelvis actuators the reported residuals are what the ground does not do: at every
/// node of the solved demo stance (21 nodes, its contact fixed at the demo's perturbed start, a
/// GRF control per foot), the pelvis generalised forces of an inverse
/// dynamics of the written motion (`demo_solution.sto`: q, q̇, q̈) under the written calibrated
/// contact (`CalibratedContact`) equal the written pelvis actuators, and the residual table's
/// peaks equal the largest of them, to 1e-6 of the peak. (A residual read from the wrong
/// column, contact evaluated at the initial parameters, or the wrong sign fails by the size
/// of the contact force.)
#[test]
fn free_residuals_equal_the_inverse_dynamics_of_the_solved_motion() {
    use sprint::study::ResidualMode;
    use sprint::tracking::TrackingProblem;
    let dir = temp_dir("residual_id");
    let mut study = demo_files(&dir);
    study.source = dir.join("demo_study.toml");
    study.residuals.mode = ResidualMode::Free;
    study.contact.grf_controls = sprint::study::GrfControlsKey::Foot;
    // The contact fixed at the demo's perturbed start (stiffness ×1.3, dissipation ×1.5, three
    // centres moved): it cannot give the twin data's forces, so the pelvis actuators carry the
    // difference.
    study.contact.free.positions = false;
    study.contact.free.stiffness = false;
    study.contact.free.dissipation = false;
    study.transcription.nodes = 21;
    let out = dir.join("out");
    let outcome = run_tracking(&study, &out, &mut QuietProgress, None).unwrap();
    let exp = Experiment::load(&study).unwrap();
    let tracking = TrackingProblem::new(&exp, &study).unwrap();
    let c = &outcome.contact;
    let p: Vec<f64> = tracking
        .msk
        .parameter_names
        .iter()
        .map(|name| match name.as_str() {
            "stiffness" => c.stiffness,
            "dissipation" => c.dissipation,
            _ => {
                let (sphere, axis) = name.rsplit_once('_').unwrap();
                let s = c.spheres.iter().find(|s| s.name == sphere).unwrap();
                s.location[["x", "y", "z"].iter().position(|a| *a == axis).unwrap()]
            }
        })
        .collect();
    // The Moco trajectory writes each parameter on its first row and NaN below.
    let table = osim::table::read_table_with(
        &out.join(format!("{}_solution.sto", study.name)),
        &osim::table::TableReadSettings {
            allow_non_finite: true,
        },
    )
    .unwrap();
    let model = &exp.model;
    let column = |label: String| {
        table
            .column_labels
            .iter()
            .position(|l| *l == label)
            .unwrap_or_else(|| panic!("no column {label}"))
    };
    let paths = |suffix: &str| -> Vec<usize> {
        model
            .coordinates
            .iter()
            .map(|co| {
                let joint = &model.joints[co.joint.0].name;
                column(format!("/jointset/{joint}/{}/{suffix}", co.name))
            })
            .collect()
    };
    let (qc, vc, ac) = (paths("value"), paths("speed"), paths("accel"));
    let pelvis = exp.pelvis_coordinates();
    let actuators: Vec<usize> = pelvis
        .iter()
        .map(|&i| {
            column(format!(
                "/forceset/{}",
                model.coordinates[i].generalized_force_label()
            ))
        })
        .collect();
    let mut peaks = vec![0.0f64; pelvis.len()];
    let mut rows = Vec::new();
    for row in &table.data {
        let pick = |cols: &[usize]| cols.iter().map(|&k| row[k]).collect::<Vec<f64>>();
        let id = tracking
            .msk
            .inverse_dynamics(&pick(&qc), &pick(&vc), &pick(&ac), &p);
        for (k, &i) in pelvis.iter().enumerate() {
            peaks[k] = peaks[k].max(id[i].abs());
            rows.push((k, id[i], row[actuators[k]]));
        }
    }
    assert!(
        peaks.iter().any(|&m| m > 100.0),
        "the demo's residuals are large: {peaks:?}"
    );
    for (k, id, written) in rows {
        assert!(
            (id - written).abs() <= 1e-6 * peaks[k],
            "{}: inverse dynamics {id} against the written {written}",
            outcome.residuals.coordinates[k].coordinate
        );
    }
    for (k, r) in outcome.residuals.coordinates.iter().enumerate() {
        assert_eq!(r.coordinate, model.coordinates[pelvis[k]].name);
        assert!(
            (r.peak - peaks[k]).abs() <= 1e-6 * peaks[k],
            "{}: reported peak {} against {}",
            r.coordinate,
            r.peak,
            peaks[k]
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The example study file (`examples/`), as the CLI reads it.
fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name)
}

/// The exact Hessian of the 2018 stance problem's Lagrangian (implicit torque-driven dynamics,
/// 12 contact spheres with every contact parameter free, the pelvis residuals, every tracking
/// goal) along random directions equals central differences of the Lagrangian's gradient, at
/// a point within 0.3 (in the NLP's scaled units, where a bounded variable spans [−1, 1]) of
/// the guess, with random multipliers. (It holds at 0.9 too: spheres in and out of contact,
/// either side of the friction cap.)
#[test]
fn exact_hessian_of_the_stance_problem_matches_finite_differences() {
    let mut study = Study::load(&example("haralabidis2022_stance.toml")).unwrap();
    study.transcription.nodes = 8;
    study.transcription.hessian = ocp::HessianMode::Exact;
    let exp = Experiment::load(&study).unwrap();
    let tracking = sprint::tracking::TrackingProblem::new(&exp, &study).unwrap();
    let (problem, guess) = tracking.ocp_and_guess().unwrap();
    let settings = sprint::tracking::ocp_settings(&study);
    let mut nlp = ocp::Transcribed::new(&problem, &tracking.msk, &guess, &settings).unwrap();
    let c = nlp
        .check_hessian_near_start(0.3, 3, 0x2545_F491_4F6C_DD1D)
        .unwrap();
    assert!(c.worst_error < 1e-6 * c.largest, "{c:?}");
}

/// The stance study of README's Results on the real trial (`examples/haralabidis2022_stance.toml`,
/// p02's right stance, 12 spheres with every contact parameter free, no pelvis actuators, a GRF
/// control per sphere), as the example file has it except for the size: 30 nodes instead of 100
/// and `tol` 1e-3 instead of 1e-4, so that it fits in CI.
///
/// Measured (2026-12-22, OpenBLAS's Haswell kernels pinned by .cargo/config.toml and the
/// ordering pinned, so reproducible on any AVX2 CPU): solved in 139 iterations; RMSE pelvis
/// orientation 0.906°, pelvis translation 0.202 cm, joint angle 1.352°, pelvis orientation
/// velocity 38.8 °/s, pelvis translation velocity 0.092 m/s, joint angular velocity 46.6 °/s,
/// AP GRF 0.0795 BW, vertical 0.0515 BW, ML 0.0392 BW; the largest path violation 2.3e-3 N.
/// Four of Table 1's rows are met at this size; the 100-node example meets six (README). The
/// rows the data bind: the measured motion and forces need pelvis forces of up to 989 N by
/// inverse dynamics (`benches/stance_data_residuals.py`), which no residual carries here.
///
/// Limits: 1.5× the measured value, capped at Table 1 for the rows met at this size (room for
/// another CPU's rounding stopping elsewhere on a flat optimum), and no pelvis residual at all:
/// with the mode ignored (free pelvis actuators) the kinematic rows fall several times
/// (pelvis orientation 0.099°, 2026-12-17) and the residuals carry up to 943 N (100 nodes). A
/// contact force of the wrong sign cannot give the plates' 1.77 BW peak, which the vertical row
/// and the peak and impulse checks catch.
#[test]
fn real_trial_stance_at_reduced_size_tracks_like_table_1() {
    // As `sprintsim` before it solves the example: its start-up tuning and the example's
    // `[ipopt] blas_threads = 1`.
    ocp::process::tune_once(&ocp::process::ProcessTuning {
        blas_threads: Some(1),
        ..Default::default()
    });
    let path = example("haralabidis2022_stance.toml");
    let mut study = Study::load(&path).unwrap_or_else(|e| {
        panic!("{e} (the tests read ../shared/data beside the checkout, as CI does)")
    });
    study.transcription.nodes = 30;
    study
        .ipopt
        .insert("tol".into(), sprint::study::IpoptValue::Num(1e-3));
    study
        .ipopt
        .insert("max_iter".into(), sprint::study::IpoptValue::Int(1000));
    let dir = temp_dir("real_trial");
    let out = dir.join("out");
    let outcome = run_tracking(&study, &out, &mut QuietProgress, None).unwrap();
    eprintln!(
        "real trial, 30 nodes: {} in {} iterations\n{}",
        outcome.solver.status, outcome.solver.iterations, outcome.rmse_text
    );
    assert!(outcome.converged, "{}", outcome.solver.status);
    assert_eq!(outcome.solver.nodes, 30);

    let t = &outcome.rmse;
    let table1 = RmseTable::ABSTRACT_2018;
    for ((row, value, unit), (measured, table1_met)) in t.rows().into_iter().zip([
        (0.906f64, true),
        (0.202, true),
        (1.352, false),
        (38.8, false),
        (0.092, true),
        (46.6, false),
        (0.0795, false),
        (0.0515, true),
        (0.0392, false),
    ]) {
        let t1 = table1
            .rows()
            .into_iter()
            .find(|r| r.0 == row)
            .map(|r| r.1)
            .unwrap();
        let limit = if table1_met {
            (1.5 * measured).min(t1)
        } else {
            1.5 * measured
        };
        assert!(
            value < limit,
            "{row}: {value} {unit} >= {limit} (measured {measured}, Table 1 {t1})\n{}",
            outcome.rmse_text
        );
    }

    // The GRF files as written, re-read: the stance foot's simulated vertical force against the
    // filtered plate data at the nodes. Measured: peak 1.7685 against 1.7678 BW, impulse
    // 0.2340 against 0.2376 BW·s (1.5 %), largest node error 0.146 BW (at touchdown); the swing
    // foot's spheres never reach the floor (0 N; its plates read < 3 N of noise).
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["solver"]["status"], "Solved");
    let bw = summary["body_weight_n"].as_f64().unwrap();
    let read = |name: &str| {
        osim::table::read_table(&out.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    let sim = read("haralabidis2022_stance_grf.mot");
    let exp = read("haralabidis2022_stance_tracked_grf.sto");
    assert_eq!(sim.time, exp.time);
    let sim_vy = sim.column("ground_force_vy").unwrap();
    let exp_vy = exp.column("right_ground_force_vy").unwrap();
    let peak = |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max) / bw;
    let impulse = |v: &[f64]| {
        sim.time
            .windows(2)
            .zip(v.windows(2))
            .map(|(t, f)| 0.5 * (t[1] - t[0]) * (f[0] + f[1]))
            .sum::<f64>()
            / bw
    };
    // No pelvis residual, and the dynamics hold with the contact model carrying the athlete:
    // the largest constraint violation within 0.01 in its row's units (measured 2.3e-3 N, a
    // contact row).
    let residuals = &summary["residuals"];
    for c in ["tilt", "list", "rotation", "tx", "ty", "tz"] {
        let peak = residuals[format!("pelvis_{c}_peak")].as_f64().unwrap();
        assert_eq!(peak, 0.0, "pelvis_{c} residual peak {peak}");
    }
    let worst = summary["solver"]["largest_violations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["physical"].as_f64().unwrap().abs())
        .fold(0.0, f64::max);
    assert!(worst < 0.01, "largest constraint violation {worst}");
    // Peak within 0.03 BW (measured 0.0074 BW), impulse within 4 % (measured 1.3 %): the
    // contact model carries the stance; node errors within 0.5 BW (2× the measured 0.249 BW).
    assert!(
        (peak(&sim_vy) - peak(&exp_vy)).abs() < 0.03,
        "peak vertical GRF {} vs {} BW",
        peak(&sim_vy),
        peak(&exp_vy)
    );
    let (i_sim, i_exp) = (impulse(&sim_vy), impulse(&exp_vy));
    assert!(
        (i_sim - i_exp).abs() < 0.04 * i_exp,
        "vertical impulse {i_sim} vs {i_exp} BW·s"
    );
    for axis in ["x", "y", "z"] {
        let s = sim.column(&format!("ground_force_v{axis}")).unwrap();
        let e = exp.column(&format!("right_ground_force_v{axis}")).unwrap();
        let worst = s
            .iter()
            .zip(&e)
            .map(|(a, b)| (a - b).abs() / bw)
            .fold(0.0, f64::max);
        assert!(worst < 0.5, "GRF v{axis}: a node error of {worst} BW");
        let swing = sim.column(&format!("1_ground_force_v{axis}")).unwrap();
        let worst = swing.iter().map(|f| f.abs() / bw).fold(0.0, f64::max);
        assert!(worst < 0.01, "swing foot GRF v{axis}: {worst} BW");
    }

    // Calibrated contact: within the study's bounds, as written in the JSON and the model.
    let c = &outcome.contact;
    let free = &study.contact.free;
    assert!(
        c.stiffness >= free.stiffness_bounds[0] && c.stiffness <= free.stiffness_bounds[1],
        "stiffness {}",
        c.stiffness
    );
    assert!(
        c.dissipation >= free.dissipation_bounds[0] && c.dissipation <= free.dissipation_bounds[1],
        "dissipation {}",
        c.dissipation
    );
    assert_eq!(c.spheres.len(), 12);
    for s in &c.spheres {
        for a in 0..3 {
            // 1e-9 m: IPOPT's bound relaxation (1e-8 relative) on centres of ~0.1 m.
            assert!(
                (s.location[a] - s.initial_location[a]).abs() <= free.position_box_m[a] + 1e-9,
                "{} axis {a}: {:?} from {:?}",
                s.name,
                s.location,
                s.initial_location
            );
        }
    }
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("contact_parameters.json")).unwrap(),
    )
    .unwrap();
    // serde_json's default float parser may be one ulp off: 1e-15 relative.
    for (key, value) in [("stiffness", c.stiffness), ("dissipation", c.dissipation)] {
        let read = json[key].as_f64().unwrap();
        assert!(
            (read - value).abs() <= 1e-15 * value.abs(),
            "{key}: {read} vs {value}"
        );
    }
    let calibrated =
        osim::model_reader::read_model(&out.join("haralabidis2022_stance_calibrated.osim"))
            .unwrap();
    for s in &c.spheres {
        let g = calibrated
            .contact_geometry
            .iter()
            .find(|g| g.name == s.name)
            .unwrap();
        assert_eq!([g.location.x, g.location.y, g.location.z], s.location);
    }
    // (This OpenSim 3.x model's contact forces are `HuntCrossleyForce`s, which the update
    // leaves alone: the calibrated stiffness and dissipation are in the JSON.)
    // Body weight, the GRF rows' unit, is the model's: m·|g| to rounding.
    let model_bw = calibrated.total_mass() * calibrated.gravity.norm();
    assert!((bw - model_bw).abs() < 1e-9 * bw, "{bw} vs {model_bw}");
    std::fs::remove_dir_all(&dir).unwrap();
}
