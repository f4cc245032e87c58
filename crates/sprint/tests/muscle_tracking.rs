//! The 2022 paper's muscle-driven tracking (`examples/haralabidis2022_tracking.toml`) on the
//! real trial at a reduced size: a 40 ms window of the right stance on 4 intervals. The solve
//! must converge, and its written states and controls must satisfy, at every interval start,
//! the Hill equilibrium (eq. 1.6, recomputed here from the written polynomials), the activation
//! bounds (eq. 1.7–1.8) and the GRF consistency (eq. 1.9), with the pelvis moved by the ground
//! alone (no pelvis actuators: its skeletal-dynamics rows at zero). Then the knee-free
//! prediction (eq. 5–12) from that run: its boundary constraints, duration bounds and mask.

use model::muscle::{degroote_muscles, hill_equilibrium_residual};
use model::path::polynomial::PolynomialSet;
use sprint::muscle_tracking::{run_muscle_tracking, MuscleTrackingStudy};
use sprint::prediction::{run_prediction, FreeJoint, PredictionStudy};
use sprint::study::IpoptValue;
use sprint::QuietProgress;
use std::path::{Path, PathBuf};

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/haralabidis2022_tracking.toml")
}

fn column(t: &osim::table::Table, name: &str) -> Vec<f64> {
    t.column(name)
        .unwrap_or_else(|| panic!("`{}` has no column `{name}`", t.name))
}

#[test]
fn reduced_real_trial_tracking_is_dynamically_consistent_at_every_interval_start() {
    // As `sprintsim` before it solves the example: its start-up tuning and the example's
    // `[ipopt] blas_threads = 1`.
    ocp::process::tune_once(&ocp::process::ProcessTuning {
        blas_threads: Some(1),
        ..Default::default()
    });
    let mut study = MuscleTrackingStudy::load(&example()).unwrap();
    study.name = "reduced".into();
    study.window.time = sprint::study::TimeWindow::Explicit {
        t0: 0.328,
        t1: 0.368,
    };
    study.transcription.intervals = 4;
    study.muscles.fit_samples = 300;
    let dir = std::env::temp_dir().join(format!("sprint_muscle_tracking_{}", std::process::id()));
    let out = run_muscle_tracking(&study, &dir, &mut QuietProgress, None).unwrap();
    assert!(out.converged, "{:?}", out.solver);
    assert!(out.files.iter().all(|f| f.is_file()));
    // Residuals of the solution, by group, in their physical units.
    let v = &out.constraint_violation;
    assert!(v["skeletal_dynamics"] < 1e-2, "{v:?}");
    assert!(v["grf_consistency"] < 1e-2, "{v:?}");
    assert!(v["hill_equilibrium"] < 1e-4, "{v:?}");
    assert!(v["activation_dynamics_lower"] < 1e-6 && v["activation_dynamics_upper"] < 1e-6);
    for (coordinate, r) in &out.pelvis_residual_max {
        assert!(*r < 1e-2, "pelvis row `{coordinate}` = {r}");
    }
    // The data's own pelvis residuals: every pelvis coordinate, and the vertical one carries
    // at least the body weight's share that the plates do not (the window starts before the
    // plate registers the touchdown).
    assert_eq!(out.data_pelvis_residuals.len(), 6);
    for (c, r) in &out.data_pelvis_residuals {
        assert!(r.peak >= r.rms && r.rms > 0.0, "{c}: {r:?}");
    }
    assert!(out.data_pelvis_residuals["pelvis_ty"].peak > 100.0);
    assert!(out.rmsd.joint_angles_deg < 2.0, "{:?}", out.rmsd);
    assert!(out.rmsd.pelvis_translations_cm < 1.0, "{:?}", out.rmsd);

    // From the written files: Hill equilibrium and activation bounds at every interval start.
    let states = osim::table::read_table(&dir.join("reduced_states.sto")).unwrap();
    let controls = osim::table::read_table(&dir.join("reduced_controls.sto")).unwrap();
    let model = osim::model_reader::read_model(&study.model.path).unwrap();
    let set = PolynomialSet::read_json(&dir.join("reduced_polynomials.json"), &model).unwrap();
    let muscles = degroote_muscles(&model, &study.muscles.settings()).unwrap();
    assert_eq!(muscles.len(), 92);
    let nq = model.nq();
    let row_of = |t: f64| {
        states
            .time
            .iter()
            .position(|s| (s - t).abs() < 1e-9)
            .unwrap()
    };
    // The run as the guess of the same study (`[guess] solution`): every state at the state
    // nodes and every control of each node's interval, as written.
    let mut again = study.clone();
    again.guess.solution = Some(dir.clone());
    let guess = sprint::muscle_tracking::prepare(&again, &mut QuietProgress)
        .unwrap()
        .guess;
    // (Within IPOPT's bound relaxation: the guess is clamped into the bounds.)
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-7 * (1.0 + b.abs());
    assert_eq!(guess.time, states.time);
    for name in ["pelvis_ty", "knee_angle_r_u", "soleus_r_activation"] {
        let written = column(&states, name);
        assert!(
            guess.columns[name]
                .iter()
                .zip(&written)
                .all(|(a, b)| same(*a, *b)),
            "{name}"
        );
    }
    for name in ["soleus_r_tendon_force_rate", "grf_right_3_y"] {
        for (k, &t) in controls.time.iter().enumerate() {
            let (a, b) = (guess.columns[name][row_of(t)], column(&controls, name)[k]);
            assert!(same(a, b), "{name} at {t}: {a} vs {b}");
        }
    }
    let (tau_a, tau_d) = (
        study.muscles.activation_time_constant,
        study.muscles.deactivation_time_constant,
    );
    let mut worst_hill: f64 = 0.0;
    for (k, &t) in controls.time.iter().enumerate() {
        let r = row_of(t);
        let q: Vec<f64> = (0..nq)
            .map(|c| column(&states, &model.coordinates[c].name)[r])
            .collect();
        let v: Vec<f64> = (0..nq)
            .map(|c| column(&states, &format!("{}_u", model.coordinates[c].name))[r])
            .collect();
        for m in &muscles {
            let p = set.muscles.iter().find(|p| p.muscle == m.name).unwrap();
            let mut arms = vec![0.0; p.coordinates.len()];
            let lmt = p.eval(&q, &mut arms);
            let vmt: f64 = -p
                .coordinates
                .iter()
                .zip(&arms)
                .map(|(c, a)| a * v[model.coordinate_id(c).unwrap().0])
                .sum::<f64>();
            let ft = column(&states, &format!("{}_tendon_force", m.name))[r];
            let a = column(&states, &format!("{}_activation", m.name))[r];
            let dft = column(&controls, &format!("{}_tendon_force_rate", m.name))[k];
            let da = column(&controls, &format!("{}_activation_rate", m.name))[k];
            worst_hill = worst_hill.max(hill_equilibrium_residual(m, a, lmt, vmt, ft, dft).abs());
            assert!(da + a / tau_d >= -1e-6, "{} at {t}: eq. 1.7", m.name);
            assert!(
                da + a / tau_a <= 1.0 / tau_a + 1e-6,
                "{} at {t}: eq. 1.8",
                m.name
            );
            assert!((-1e-9..=1.0 + 1e-9).contains(&a));
        }
    }
    assert!(worst_hill < 1e-4, "Hill residual {worst_hill}");
    // GRF consistency from the written table (contact model against u_GRF at interval starts):
    // the example has a GRF control per sphere (`right_1` … `left_6`), summed here per foot.
    assert_eq!(study.contact.spheres.len(), 12);
    let grf = osim::table::read_table(&dir.join("reduced_grf.mot")).unwrap();
    for (k, &t) in controls.time.iter().enumerate() {
        let r = grf.time.iter().position(|s| (s - t).abs() < 1e-9).unwrap();
        for (f, side) in [("r", "right"), ("l", "left")] {
            for a in ["x", "y", "z"] {
                let name = format!("grf_{f}_{a}");
                let control: f64 = study
                    .contact
                    .spheres
                    .iter()
                    .filter(|s| s.starts_with(side))
                    .map(|s| column(&controls, &format!("grf_{s}_{a}"))[k])
                    .sum();
                let model_force = column(&grf, &name)[r];
                assert!(
                    (model_force - control).abs() < 1e-2,
                    "{name} at {t}: {model_force} vs {control}"
                );
            }
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    // The OpenSim external-loads table: the same forces as `_grf.mot` at every state node, the
    // centre of pressure on that foot's fitted floor while it is loaded.
    let loads = osim::table::read_table(&dir.join("reduced_simulated_grf.mot")).unwrap();
    assert_eq!(loads.time, grf.time);
    for (fi, f) in ["r", "l"].iter().enumerate() {
        let prefix = if fi == 0 {
            String::new()
        } else {
            format!("{fi}_")
        };
        let floor = summary["floor"]["heights_m"][f].as_f64().unwrap();
        let fy = column(&loads, &format!("{prefix}ground_force_vy"));
        let py = column(&loads, &format!("{prefix}ground_force_py"));
        for (a, axis) in ["x", "y", "z"].iter().enumerate() {
            let v = column(&loads, &format!("{prefix}ground_force_v{axis}"));
            let reference = column(&grf, &format!("grf_{f}_{}", ["x", "y", "z"][a]));
            for (x, y) in v.iter().zip(&reference) {
                assert!(
                    (x - y).abs() < 1e-9 * (1.0 + y.abs()),
                    "{f} {axis}: {x} vs {y}"
                );
            }
        }
        for k in 0..fy.len() {
            if fy[k] > 20.0 {
                assert!(
                    (py[k] - floor).abs() < 1e-12,
                    "{f}: CoP height {} vs floor {floor}",
                    py[k]
                );
            }
        }
    }
    // The Moco trajectory: its header's counts are the columns it has.
    let moco = std::fs::read_to_string(dir.join("reduced_solution.sto")).unwrap();
    let count = |key: &str| -> usize {
        moco.lines()
            .find_map(|l| l.strip_prefix(&format!("{key}=")))
            .unwrap()
            .parse()
            .unwrap()
    };
    assert_eq!(count("num_states"), 2 * nq + 2 * 92);
    assert_eq!(count("num_controls"), 31);
    assert_eq!(count("num_derivatives"), nq + 92);
    let labels = moco
        .lines()
        .skip_while(|l| *l != "endheader")
        .nth(1)
        .unwrap();
    assert_eq!(
        labels.split('\t').count(),
        1 + 2 * nq + 2 * 92 + 31 + nq + 92
    );
    assert!(labels.contains("/forceset/soleus_r/normalized_tendon_force"));
    assert!(labels.contains("/jointset/ground_pelvis/pelvis_ty/speed"));
    for key in [
        "joint_angles_deg",
        "grf_vertical_bw_right",
        "tracked_moments_nm",
    ] {
        assert!(
            summary["rmsd"][key].as_f64().unwrap().is_finite(),
            "rmsd.{key}"
        );
    }
    let report = std::fs::read_to_string(dir.join("report.html")).unwrap();
    for text in [
        "RMSD against the 2022 paper",
        "grf_r_y",
        "soleus_r",
        "hill_equilibrium",
    ] {
        assert!(report.contains(text), "report.html lacks `{text}`");
    }

    // The knee-free prediction from this tracking run (eq. 5-12 at the same reduced size).
    let predictive = PredictionStudy::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/haralabidis2022_study.toml"),
    )
    .unwrap();
    let free = FreeJoint::parse_list("knee").unwrap();
    let pdir = dir.join("K-free");
    let pred = run_prediction(
        &predictive,
        &study,
        &dir,
        &free,
        None,
        &pdir,
        &mut QuietProgress,
        None,
    )
    .unwrap();
    assert!(pred.converged, "{:?}", pred.solver);
    assert_eq!(pred.label, "K-free");
    // Started from its own solution (`sprintsim predict --guess`) with the exact Hessian at a
    // small barrier parameter, the same prediction starts at that solution and converges in a
    // fraction of the iterations (where it ends within IPOPT's tolerance is not asserted: on
    // this flat optimum the Newton phase may settle a little above).
    let mut again = predictive.clone();
    for (k, v) in [
        ("mu_init", 1e-6),
        ("bound_push", 1e-8),
        ("bound_frac", 1e-8),
    ] {
        again.ipopt.insert(k.into(), IpoptValue::Num(v));
    }
    again.hessian = ocp::HessianMode::Exact;
    let resumed = run_prediction(
        &again,
        &study,
        &dir,
        &free,
        Some(&pdir),
        &dir.join("K-free-again"),
        &mut QuietProgress,
        None,
    )
    .unwrap();
    assert!(resumed.converged, "{:?}", resumed.solver);
    assert!(
        resumed.solver.iterations * 5 < pred.solver.iterations,
        "{} iterations from its own solution, {} from the tracking",
        resumed.solver.iterations,
        pred.solver.iterations
    );
    // Its iteration 0 is the first run's solution.
    let history = std::fs::read_to_string(dir.join("K-free-again/convergence.csv")).unwrap();
    let start: f64 = history
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let (j0, j1) = (pred.solver.objective, resumed.solver.objective);
    assert!(
        (start - j0).abs() <= 1e-6 * j0.abs(),
        "J {j0}, then {start} at the start and {j1} at the end"
    );
    let b = &pred.boundary;
    assert!(b.initial_state_max_error < 1e-6, "eq. 5: {b:?}");
    assert!(b.final_pelvis_tx_error_m < 1e-6, "eq. 6: {b:?}");
    assert!(
        b.final_joint_angle_max_deviation_deg <= 10.0 + 1e-6,
        "eq. 7: {b:?}"
    );
    let d = pred.outcomes.duration_s;
    assert!(
        (0.95 * 0.04 - 1e-9..=0.04 + 1e-9).contains(&d),
        "duration {d}"
    );
    assert!((pred.tracking_outcomes.duration_s - 0.04).abs() < 1e-9);
    // The mask frees exactly the knee moments: their terms are absent (0), every other
    // tracked moment's is not.
    assert_eq!(
        pred.free_moments,
        ["knee_angle_r_moment", "knee_angle_l_moment"]
    );
    assert_eq!(pred.moment_tracking.len(), 31);
    for (m, v) in &pred.moment_tracking {
        if m.starts_with("knee_angle_") {
            assert_eq!(*v, 0.0, "{m}");
        } else {
            assert!(*v > 0.0, "{m} is tracked: {v}");
        }
    }
    assert!(
        pred.constraint_violation["skeletal_dynamics"] < 1e-2,
        "{:?}",
        pred.constraint_violation
    );
    // Its report: every plot drawn (convergence 2, kinematics, GRF, the 29 tracked moments), no
    // script error, the ground reactions drawn in the animation.
    let page = pdir.join("report.html");
    assert!(pred.files.contains(&page));
    for suffix in [
        "_solution.sto",
        "_simulated_grf.mot",
        "_grf_external_loads.xml",
    ] {
        assert!(
            pred.files
                .iter()
                .any(|f| f.to_string_lossy().ends_with(suffix) && f.is_file()),
            "no `*{suffix}` among {:?}",
            pred.files
        );
    }
    if Path::new(sprint::html_report::CHROMIUM).exists() {
        let dom = sprint::html_report::headless_dom(&page, &pdir.join("chromium_profile"))
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(
            !dom.contains("data-errors="),
            "script errors in {}",
            page.display()
        );
        let plots = 2 + nq + 6 + 29;
        assert!(dom.contains(&format!("data-rendered=\"{plots} plots\"")));
        assert!(dom.contains("data-arrows=\""), "force arrows not drawn");
        assert!(dom.contains("Boundary conditions (eq. 5–7)"));
    } else {
        assert_ne!(
            std::env::var("CI").as_deref(),
            Ok("true"),
            "chromium is missing on CI"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(pdir.join("summary.json")).unwrap()).unwrap();
    for key in [
        "power_w",
        "terminal_com_velocity_m_s",
        "duration_s",
        "impulses",
        "takeoff_angles",
        "peak_moments",
    ] {
        assert!(!summary["outcomes"][key].is_null(), "outcomes.{key}");
        assert!(
            !summary["tracking_outcomes"][key].is_null(),
            "tracking_outcomes.{key}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The exact Hessian of the real problem's Lagrangian (multibody dynamics, 92 muscles, contact
/// spheres, air drag, MTP springs, every goal) along random directions `d` equals central
/// differences of the Lagrangian's gradient, `(∇L(x + h d) − ∇L(x − h d)) / 2h`, at a point
/// within 0.3 (scaled units, a bounded variable spanning [−1, 1]) of the guess, with random
/// multipliers.
#[test]
fn exact_hessian_of_the_real_problem_matches_finite_differences() {
    let mut study = MuscleTrackingStudy::load(&example()).unwrap();
    study.window.time = sprint::study::TimeWindow::Explicit {
        t0: 0.328,
        t1: 0.348,
    };
    study.transcription.intervals = 2;
    study.muscles.fit_samples = 300;
    let prepared = sprint::muscle_tracking::prepare(&study, &mut QuietProgress).unwrap();
    let problem = prepared.problem.ocp().unwrap();
    let mut settings = sprint::muscle_tracking::ocp_settings(&study);
    settings.hessian = ocp::HessianMode::Exact;
    let mut nlp =
        ocp::Transcribed::new(&problem, &prepared.problem, &prepared.guess, &settings).unwrap();
    let c = nlp
        .check_hessian_near_start(0.3, 3, 0x2545_F491_4F6C_DD1D)
        .unwrap();
    assert!(c.worst_error < 1e-6 * c.largest, "{c:?}");
}

#[test]
fn a_study_without_contact_parameters_is_rejected_naming_the_key() {
    let dir = std::env::temp_dir().join(format!("sprint_muscle_bad_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(example()).unwrap();
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared");
    let full = text.replace("../../shared", &shared.display().to_string());
    let text = full
        .lines()
        .filter(|l| !l.starts_with("parameters = "))
        .collect::<Vec<_>>()
        .join("\n");
    let path = dir.join("study.toml");
    std::fs::write(&path, &text).unwrap();
    let e = MuscleTrackingStudy::load(&path).unwrap_err().to_string();
    assert!(
        e.contains("contact.parameters") && e.contains("required"),
        "{e}"
    );
    std::fs::write(
        &path,
        text.replace("[weights]", "[weights]\nkinematic = 1.0"),
    )
    .unwrap();
    let e = MuscleTrackingStudy::load(&path).unwrap_err().to_string();
    assert!(e.contains("kinematic") && e.contains("line"), "{e}");
    std::fs::write(&path, full.replace("max_iter = 3000", "max_iter = 2.5")).unwrap();
    let e = MuscleTrackingStudy::load(&path).unwrap_err().to_string();
    assert!(e.contains("ipopt.max_iter") && e.contains("integer"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
