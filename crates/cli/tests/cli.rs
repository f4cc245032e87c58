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

/// `sprintsim` with `dir` as its working directory.
fn sprintsim_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sprintsim"))
        .args(args)
        .current_dir(dir)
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
    // What follows from each element read but not simulated (the sprinter's contact elements).
    assert!(
        text.contains("read but not simulated, and what follows")
            && text.contains("HuntCrossleyForce `")
            && text.contains("inverse dynamics leaves it out"),
        "{text}"
    );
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
    // The reason is said once, though the library's message and its cause both carry it.
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("missing.osim"), "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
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
fn convert_ik_id_and_muscles_write_relative_outputs_into_new_folders() {
    // Outputs given relative to the working directory, in folders that do not exist yet.
    let dir = temp_dir("tools");
    let sprintsim = |args: &[&str]| sprintsim_in(&dir, args);
    let trc = dir.join("out/convert/static.trc");
    let mot = dir.join("out/convert/static_forces.mot");
    let out = sprintsim(&[
        "-q",
        "convert",
        s(&data("dorn2012_static_c3d/JA1Static05.c3d")),
        "--markers",
        "out/convert/static.trc",
        "--forces",
        "out/convert/static_forces.mot",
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
    let motion = dir.join("out/ik/walk_ik.mot");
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
        "out/ik/walk_ik.mot",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ik = osim::table::read_table(&motion).unwrap();
    assert_eq!(ik.in_degrees, Some(true));
    assert!((ik.time[0] - 0.5).abs() < 0.01 && (ik.time[ik.n_rows() - 1] - 1.0).abs() < 0.01);
    let errors = osim::table::read_table(&dir.join("out/ik/walk_ik_marker_errors.sto")).unwrap();
    assert!(errors.column_index("marker_error_RMS").is_some());

    let id = dir.join("out/id/id.sto");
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
        "out/id/id.sto",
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

    let curve = dir.join("out/muscles/fl.csv");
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
        "out/muscles/fl.csv",
    ]);
    assert!(out.status.success());
    let text = std::fs::read_to_string(&curve).unwrap();
    assert!(text.starts_with("x,value,derivative"));
    assert_eq!(text.lines().count(), 12);

    let out = sprintsim(&[
        "-q",
        "muscles",
        "geometry",
        "--model",
        s(&data(&format!("{folder}/subject01.osim"))),
        "--coordinates",
        s(&data(&format!("{folder}/subject01_walk_IK.mot"))),
        "--muscles",
        "hamstrings_r,vasti_r",
        "--output",
        "out/muscles/geometry.csv",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let geometry = std::fs::read_to_string(dir.join("out/muscles/geometry.csv")).unwrap();
    assert!(geometry.lines().count() > 100, "one row per frame");
    std::fs::remove_dir_all(&dir).ok();
}

/// The repository root (this crate is `crates/cli`).
fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Copies the repository's tracked kind of content (no `target`, `.git` or `out`) into `dest`.
fn copy_repository(from: &Path, dest: &Path) {
    std::fs::create_dir_all(dest).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let name = entry.file_name();
        if ["target", ".git", "out"].iter().any(|n| name == *n) {
            continue;
        }
        let to = dest.join(&name);
        if entry.file_type().unwrap().is_dir() {
            copy_repository(&entry.path(), &to);
        } else {
            std::fs::copy(entry.path(), &to).unwrap();
        }
    }
}

/// The arguments of README.md's demo command: what follows `cargo run --release --` on the
/// set-up line, up to the end of the shell command.
fn readme_demo_args(readme: &str) -> Vec<String> {
    let marker = "cargo run --release -- ";
    let line = readme
        .lines()
        .find(|l| l.contains(marker) && !l.trim_start().starts_with('#'))
        .expect("README.md has the demo command `cargo run --release -- demo …`");
    let rest = &line[line.find(marker).unwrap() + marker.len()..];
    rest.split_whitespace()
        .take_while(|t| !["&&", ";", "#", "||"].contains(t))
        .map(str::to_string)
        .collect()
}

/// A figure README.md states for the demo: a table row `| what | value unit | `file` `key` |`.
struct StatedFigure {
    row: String,
    file: String,
    key: String,
    value: f64,
    /// Half a unit of the last decimal written: the rounding the README applied.
    half_ulp: f64,
}

/// Every row of the README's demo table (between the `<!-- demo-results -->` markers).
fn readme_demo_figures(readme: &str) -> Vec<StatedFigure> {
    let start = readme
        .find("<!-- demo-results -->")
        .expect("README.md marks the demo's results table with <!-- demo-results -->");
    let end = readme[start..]
        .find("<!-- /demo-results -->")
        .expect("README.md closes the demo's results table with <!-- /demo-results -->");
    let mut figures = Vec::new();
    for line in readme[start..start + end].lines() {
        let cells: Vec<&str> = line.trim().trim_matches('|').split('|').collect();
        if cells.len() != 3 {
            continue;
        }
        let place: Vec<&str> = cells[2].split('`').collect();
        if place.len() < 4 {
            continue;
        }
        let cell = cells[1].trim();
        let token = cell.split_whitespace().next().unwrap_or("");
        let Ok(number) = token.parse::<f64>() else {
            continue;
        };
        let unit = cell[token.len()..].trim();
        let factor = match unit {
            "%" => 1e-2,
            "mm" => 1e-3,
            _ => 1.0,
        };
        let decimals = token.split('.').nth(1).map_or(0, str::len) as i32;
        figures.push(StatedFigure {
            row: cells[0].trim().to_string(),
            file: place[1].to_string(),
            key: place[3].to_string(),
            value: number * factor,
            half_ulp: 0.5 * 10f64.powi(-decimals) * factor,
        });
    }
    figures
}

fn json_at(value: &serde_json::Value, dotted: &str) -> Option<f64> {
    dotted
        .split('.')
        .try_fold(value, |v, k| v.get(k))
        .and_then(serde_json::Value::as_f64)
}

/// The README's demo command run once, exactly as written, in a fresh copy of the repository
/// with `../shared` beside it; its output folder, shared by the tests below.
fn readme_demo_run() -> &'static (PathBuf, PathBuf) {
    static RUN: std::sync::OnceLock<(PathBuf, PathBuf)> = std::sync::OnceLock::new();
    RUN.get_or_init(|| {
        // Under the build's own temporary folder (cleaned with `target`): the copy is kept
        // for the other tests of this run and for a look afterwards.
        let top = Path::new(env!("CARGO_TARGET_TMPDIR")).join("readme-demo");
        if top.exists() {
            std::fs::remove_dir_all(&top).unwrap();
        }
        let repo = top.join("repo");
        copy_repository(&repo_root(), &repo);
        let shared = repo_root().join("../shared");
        if shared.exists() {
            std::os::unix::fs::symlink(shared.canonicalize().unwrap(), top.join("shared")).unwrap();
        }
        let readme = std::fs::read_to_string(repo.join("README.md")).unwrap();
        let args = readme_demo_args(&readme);
        assert_eq!(args.first().map(String::as_str), Some("demo"), "{args:?}");
        let out = Command::new(env!("CARGO_BIN_EXE_sprintsim"))
            .args(&args)
            .current_dir(&repo)
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "README's `sprintsim {}` failed:\n{}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr)
        );
        let i = args.iter().position(|a| a == "--output").unwrap();
        let output = repo.join(&args[i + 1]);
        assert!(
            Path::new(&args[i + 1]).is_relative(),
            "the README's demo writes to a relative folder, as a newcomer would"
        );
        (top, output)
    })
}

#[test]
fn readme_demo_command_runs_as_written_and_gives_the_readme_figures() {
    let (_, output) = readme_demo_run();
    assert!(output.join("summary.json").is_file());
    let readme = std::fs::read_to_string(repo_root().join("README.md")).unwrap();
    let figures = readme_demo_figures(&readme);
    // RMSE rows, solver iterations, contact recovery: a table that lost its rows would pass.
    assert!(
        figures.len() >= 12,
        "{} demo figures in README",
        figures.len()
    );
    assert!(figures.iter().any(|f| f.key == "solver.iterations"));
    for f in &figures {
        let text = std::fs::read_to_string(output.join(&f.file)).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        let actual = json_at(&json, &f.key)
            .unwrap_or_else(|| panic!("README row `{}`: no `{}` in {}", f.row, f.key, f.file));
        // The README rounds; the run must round to what it states.
        assert!(
            (actual - f.value).abs() <= f.half_ulp * (1.0 + 1e-9),
            "README row `{}` states {} but {} `{}` is {actual}",
            f.row,
            f.value,
            f.file,
            f.key
        );
    }
}

/// `kind`, `ipopt.max_iter` and paths of a study file rewritten for a test.
fn rewrite_study(from: &Path, to: &Path, max_iter: usize) {
    let text = std::fs::read_to_string(from).unwrap();
    let mut table: toml::Table = text.parse().unwrap();
    let ipopt = table
        .entry("ipopt")
        .or_insert_with(|| toml::Value::Table(Default::default()));
    ipopt
        .as_table_mut()
        .unwrap()
        .insert("max_iter".into(), toml::Value::Integer(max_iter as i64));
    std::fs::write(to, toml::to_string(&table).unwrap()).unwrap();
}

/// A copy of the demo's output folder, moved elsewhere, tracked again from relative paths.
fn moved_demo(name: &str, max_iter: usize) -> (PathBuf, &'static str) {
    let (_, output) = readme_demo_run();
    let top = temp_dir(name);
    copy_repository(output, &top.join("moved"));
    rewrite_study(
        &top.join("moved/demo_study.toml"),
        &top.join("moved/short.toml"),
        max_iter,
    );
    (top, "moved/short.toml")
}

#[test]
fn a_moved_output_folder_tracks_again_and_an_unconverged_solve_exits_1() {
    let (top, study) = moved_demo("moved", 3);
    // The original folder still exists, so the run below alone would not show that the moved
    // copy finds its own files: every path in it must be relative and resolve inside it.
    let table: toml::Table = std::fs::read_to_string(top.join(study))
        .unwrap()
        .parse()
        .unwrap();
    for (section, key) in [("model", "path"), ("motion", "ik"), ("grf", "file")] {
        let p = table[section][key].as_str().unwrap();
        assert!(Path::new(p).is_relative(), "{section}.{key} = {p}");
        assert!(top.join("moved").join(p).is_file(), "{section}.{key} = {p}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_sprintsim"))
        .args(["track", study, "--output", "again"])
        .current_dir(&top)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("not converged"), "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(top.join("again/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["solver"]["converged"], false);
    assert_eq!(summary["solver"]["iterations"], 3);
    // The flagged best iterate is written in full.
    for f in ["demo_states.sto", "demo_torques.sto", "rmse.txt"] {
        assert!(top.join("again").join(f).is_file(), "{f}");
    }
    std::fs::remove_dir_all(&top).ok();
}

#[test]
fn ctrl_c_stops_the_solve_writes_the_best_iterate_and_exits_130() {
    use std::io::{BufRead, BufReader};
    let (top, study) = moved_demo("sigint", 3000);
    let mut child = Command::new(env!("CARGO_BIN_EXE_sprintsim"))
        .args(["track", study, "--output", "stopped"])
        .current_dir(&top)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let stderr = BufReader::new(child.stderr.take().unwrap());
    let mut lines = Vec::new();
    let mut sent = false;
    for line in stderr.lines() {
        let line = line.unwrap();
        // Two iterations in: the solve is under way.
        if !sent && line.contains("iter    2") {
            let kill = Command::new("kill")
                .args(["-INT", &child.id().to_string()])
                .status()
                .unwrap();
            assert!(kill.success());
            sent = true;
        }
        lines.push(line);
    }
    let status = child.wait().unwrap();
    let log = lines.join("\n");
    assert!(sent, "no iteration line seen:\n{log}");
    assert_eq!(status.code(), Some(130), "{log}");
    assert!(log.contains("stopped by Ctrl-C"), "{log}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(top.join("stopped/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["solver"]["converged"], false);
    let iterations = summary["solver"]["iterations"].as_u64().unwrap();
    assert!((2..50).contains(&iterations), "{iterations} iterations");
    std::fs::remove_dir_all(&top).ok();
}

#[test]
fn a_study_kind_is_a_key_of_every_study_file_and_toml_errors_name_line_and_key() {
    let dir = temp_dir("kind");
    let (_, output) = readme_demo_run();
    let demo = std::fs::read_to_string(output.join("demo_study.toml")).unwrap();
    assert!(
        demo.starts_with("kind = \"torque-driven-stance\""),
        "{demo}"
    );
    // An unknown kind: the file, the line and the accepted values are named.
    let bad = dir.join("bad_kind.toml");
    std::fs::write(&bad, "name = \"x\"\nkind = \"torque-driven\"\n").unwrap();
    let out = sprintsim(&["-q", "track", s(&bad), "--output", s(&dir.join("o"))]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad_kind.toml`, line 2, column 8, key `kind`"),
        "{err}"
    );
    assert!(
        err.contains("torque-driven-stance") && err.contains("moco-2d-walking"),
        "{err}"
    );
    // A value of the wrong type in a stance study: file, line and dotted key.
    let typed = dir.join("typed.toml");
    let retyped: Vec<String> = demo
        .lines()
        .map(|l| {
            if l.starts_with("kinematics = ") {
                "kinematics = \"high\"".to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    std::fs::write(&typed, retyped.join("\n")).unwrap();
    let text = std::fs::read_to_string(&typed).unwrap();
    let line = 1 + text
        .lines()
        .position(|l| l == "kinematics = \"high\"")
        .unwrap();
    let out = sprintsim(&["-q", "track", s(&typed), "--output", s(&dir.join("o"))]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("typed.toml`, line {line}, column 14")),
        "{err}"
    );
    // A stance study file run with the Moco reader's kind: the other keys are named.
    let moco = dir.join("moco_kind.toml");
    std::fs::write(
        &moco,
        demo.replace(
            "kind = \"torque-driven-stance\"",
            "kind = \"moco-2d-walking\"",
        ),
    )
    .unwrap();
    let out = sprintsim(&["-q", "track", s(&moco), "--output", s(&dir.join("o"))]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("moco_kind.toml`, line"), "{err}");
    assert!(err.contains("unknown field `name`"), "{err}");
    assert!(!dir.join("o/summary.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn run_tool_runs_an_opensim_setup_with_its_paths_relative_to_the_setup() {
    let dir = temp_dir("run-tool");
    let folder = data("gait2392_walking").canonicalize().unwrap();
    let setup = std::fs::read_to_string(folder.join("inverse_dynamics_opensim46_setup.xml"))
        .unwrap()
        .replace(
            "<results_directory>.</results_directory>",
            "<results_directory>results</results_directory>",
        );
    // The setup's inputs, found beside it as OpenSim finds them (links to the shared data).
    std::fs::create_dir_all(dir.join("setups")).unwrap();
    for f in [
        "subject01_simbody.osim",
        "subject01_walk1_grf.xml",
        "subject01_walk1_grf.mot",
        "subject01_walk1_ik.mot",
    ] {
        std::os::unix::fs::symlink(folder.join(f), dir.join("setups").join(f)).unwrap();
    }
    std::fs::write(dir.join("setups/id.xml"), setup).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_sprintsim"))
        .args(["-q", "run-tool", "setups/id.xml"])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ours = osim::table::read_table(&dir.join("setups/results/inverse_dynamics_opensim46.sto"))
        .unwrap();
    let opensim = osim::table::read_table(&folder.join("inverse_dynamics_opensim46.sto")).unwrap();
    assert_eq!(ours.n_rows(), opensim.n_rows());
    let c = ours.column_index("hip_flexion_r_moment").unwrap();
    let k = opensim.column_index("hip_flexion_r_moment").unwrap();
    // OpenSim's own output of the same setup; the id tests measure agreement to 1e-8 relative.
    for r in 0..opensim.n_rows() {
        let scale = opensim.data[r][k].abs().max(1.0);
        assert!(
            (ours.data[r][c] - opensim.data[r][k]).abs() < 1e-6 * scale,
            "row {r}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn predict_names_a_bad_joint_and_a_missing_tracking_run() {
    let dir = temp_dir("predict_bad");
    let study = repo_root().join("examples/haralabidis2022_study.toml");
    let predict = |free: &str| {
        sprintsim(&[
            "-q",
            "predict",
            s(&study),
            "--tracking",
            s(&dir),
            "--free",
            free,
            "--output",
            s(&dir.join("out")),
        ])
    };
    let out = predict("knee,elbow");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("`elbow`") && err.contains("--free"), "{err}");
    let out = predict("knee");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("haralabidis2022_tracking_states.sto") && err.contains("does not exist"),
        "{err}"
    );
    // A predictive study is not a tracking study: `track` says which command runs it.
    let out = sprintsim(&["-q", "track", s(&study), "--output", s(&dir.join("t"))]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("sprintsim predict"), "{err}");
}

/// The 2022 tracking example at the CI size (40 ms of the right stance, 4 × 3, 300 fit samples,
/// `max_iter` iterations), its paths made absolute, and the predictive study over it with
/// `predict_iter` iterations, both written into `dir`; returns the two files.
fn reduced_2022_study(dir: &Path, max_iter: i64, predict_iter: i64) -> (PathBuf, PathBuf) {
    let examples = repo_root().join("examples");
    let text = std::fs::read_to_string(examples.join("haralabidis2022_tracking.toml")).unwrap();
    let mut t: toml::Table = text.parse().unwrap();
    let absolute = |v: &mut toml::Value| {
        let p = examples.join(v.as_str().unwrap());
        *v = toml::Value::String(s(&p).to_string());
    };
    absolute(&mut t["model"]["path"]);
    absolute(&mut t["motion"]["ik"]);
    absolute(&mut t["grf"]["file"]);
    absolute(&mut t["contact"]["parameters"]);
    t["window"]["time"] = toml::Value::Array(vec![0.328.into(), 0.368.into()]);
    t["transcription"]["intervals"] = 4.into();
    t["muscles"]["fit_samples"] = 300.into();
    t["ipopt"]["max_iter"] = max_iter.into();
    let tracking = dir.join("tracking.toml");
    std::fs::write(&tracking, toml::to_string(&t).unwrap()).unwrap();
    let text = std::fs::read_to_string(examples.join("haralabidis2022_study.toml")).unwrap();
    let mut p: toml::Table = text.parse().unwrap();
    p["tracking"] = "tracking.toml".into();
    p.entry("ipopt")
        .or_insert_with(|| toml::Value::Table(Default::default()))
        .as_table_mut()
        .unwrap()
        .insert("max_iter".into(), predict_iter.into());
    let study = dir.join("study.toml");
    std::fs::write(&study, toml::to_string(&p).unwrap()).unwrap();
    (tracking, study)
}

#[test]
fn study_in_parallel_processes_equals_the_study_in_one_process() {
    let dir = temp_dir("study_jobs");
    let (tracking, study) = reduced_2022_study(&dir, 5, 2);
    let run = dir.join("tracking_run");
    let out = sprintsim(&["-q", "track", s(&tracking), "--output", s(&run)]);
    assert_eq!(out.status.code(), Some(1), "5 iterations do not converge");
    let study_run = |jobs: &str, name: &str| {
        let out = sprintsim(&[
            "study",
            s(&study),
            "--tracking",
            s(&run),
            "--jobs",
            jobs,
            "--output",
            s(&dir.join(name)),
        ]);
        // 2 iterations converge nothing: every row is flagged, and the exit code says so.
        assert_eq!(
            out.status.code(),
            Some(1),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stderr).unwrap()
    };
    let err = study_run("2", "two");
    assert!(err.contains("[A-K-H-free] in its own process"), "{err}");
    assert!(err.contains("[K-free] not converged"), "{err}");
    study_run("1", "one");
    let table = |name: &str| {
        std::fs::read_to_string(dir.join(name).join("figure3_performance.csv")).unwrap()
    };
    let two = table("two");
    // The tracking row and the seven predictions.
    assert_eq!(two.lines().count(), 1 + 8, "{two}");
    assert_eq!(
        two,
        table("one"),
        "processes and one process give the same solutions"
    );
    for label in ["A-free", "K-H-free", "A-K-H-free"] {
        let log = std::fs::read_to_string(dir.join("two").join(label).join("log.txt")).unwrap();
        assert!(log.contains("iter    2"), "{label}: {log}");
    }
    // The tracking row says what the tracking run says: not converged.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("two/study_summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["T"]["converged"], false);
    assert_eq!(summary["K-free"]["converged"], false);
    // ... and carries that run's solver block: its 5 iterations.
    assert_eq!(summary["T"]["solver"]["iterations"], 5, "{}", summary["T"]);
    assert_eq!(summary["K-free"]["solver"]["iterations"], 2);
    // In one process each prediction says where it wrote its solution.
    let one = std::fs::read_to_string(dir.join("one/K-free/log.txt")).unwrap();
    assert!(
        one.contains("Writing MaxIterations after 2 iterations"),
        "{one}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
