//! `sprintsim track STUDY.toml --output DIR` and `sprintsim demo --output DIR`.

use crate::shell::Shell;
use anyhow::Context;
use sprint::report::RmseTable;
use sprint::study::{Study, StudyKind};
use sprint::StudyProgress;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(clap::Args)]
pub struct TrackArgs {
    /// The study definition (TOML). Its `kind` key selects the study: `"torque-driven-stance"`
    /// (the default: the 2018 abstract's stance tracking) or `"moco-2d-walking"` (OpenSim Moco's
    /// 2D walking tracking example).
    pub study: PathBuf,
    /// Directory for every output (created if missing).
    #[arg(long)]
    pub output: PathBuf,
}

#[derive(clap::Args)]
pub struct PredictArgs {
    /// The predictive study (TOML, `kind = "predictive-free-moments"`), which names the tracking
    /// study it starts from.
    pub study: PathBuf,
    /// The output folder of a finished `sprintsim track` run of that tracking study.
    #[arg(long)]
    pub tracking: PathBuf,
    /// The joints whose flexion–extension net moments (both sides) are left free:
    /// `ankle`, `knee`, `hip` or their initials, comma-separated (e.g. `knee,hip`).
    #[arg(long)]
    pub free: String,
    /// Start from the solution an earlier run of this prediction wrote in this folder (its best
    /// iterate if it stopped) instead of the tracking solution, e.g. to go on with other
    /// `[ipopt]` options or the exact Hessian.
    #[arg(long)]
    pub guess: Option<PathBuf>,
    /// Directory for every output (created if missing).
    #[arg(long)]
    pub output: PathBuf,
}

#[derive(clap::Args)]
pub struct StudyArgs {
    /// The predictive study (TOML, `kind = "predictive-free-moments"`).
    pub study: PathBuf,
    /// Directory for the tracking, the seven predictions and the tables (created if missing;
    /// simulations already converged there are not solved again).
    #[arg(long)]
    pub output: PathBuf,
    /// The output folder of a finished `sprintsim track` run of the tracking study, used as it
    /// is (default: the tracking is solved in OUTPUT/tracking).
    #[arg(long)]
    pub tracking: Option<PathBuf>,
    /// Predictions solved at once, each a `sprintsim predict` process with its output in
    /// OUTPUT/<label>/log.txt (default: one per core; 1: one after another in this process).
    #[arg(long)]
    pub jobs: Option<usize>,
}

#[derive(clap::Args)]
pub struct DemoArgs {
    /// Directory for every output (created if missing).
    #[arg(long, default_value = "out/demo")]
    pub output: PathBuf,
}

/// Progress of a study on the shell: status lines and one line per IPOPT iteration.
struct ShellProgress<'a>(&'a mut Shell);

impl StudyProgress for ShellProgress<'_> {
    fn status(&mut self, stage: &str, message: &str) {
        self.0.status(stage, message);
    }
    fn iteration(&mut self, info: &ocp::IterationInfo) {
        self.0.progress(iteration_line(info));
    }
}

fn iteration_line(info: &ocp::IterationInfo) -> String {
    format!(
        "iter {:>4}  objective {:.6e}  inf_pr {:.2e}  inf_du {:.2e}  mu {:.1e}{}  {:.1} s",
        info.iteration,
        info.objective,
        info.primal_infeasibility,
        info.dual_infeasibility,
        info.mu,
        if info.restoration {
            " (restoration)"
        } else {
            ""
        },
        info.elapsed_s
    )
}

/// Exit code of a solve that did not converge: its best iterate was written and flagged.
const NOT_CONVERGED: i32 = 1;
/// Exit code of a solve stopped by Ctrl-C (the shell's convention for SIGINT), best iterate
/// written and flagged.
const STOPPED: i32 = 130;

/// Exit code of a solve: 0 converged, else [`STOPPED`] or [`NOT_CONVERGED`].
fn exit_code(converged: bool, stop: &AtomicBool) -> i32 {
    if converged {
        0
    } else if stop.load(Ordering::SeqCst) {
        STOPPED
    } else {
        NOT_CONVERGED
    }
}

pub fn exec_track(args: TrackArgs, shell: &mut Shell) -> anyhow::Result<i32> {
    let kind = StudyKind::of_file(&args.study)?;
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("cannot create `{}`", args.output.display()))?;
    let stop = ocp::interrupt::sigint_flag();
    match kind {
        StudyKind::Moco2dWalking => {
            let config = validation::moco2d::Moco2dConfig::read(&args.study)?;
            set_blas_threads(sprint::study::blas_threads(&config.solver.ipopt));
            let mut sink = |info: &ocp::IterationInfo| shell.progress(iteration_line(info));
            let outcome =
                validation::moco2d::run_moco2d(&args.study, &args.output, &mut sink, Some(stop))?;
            shell.status(
                "Finished",
                format!(
                    "{}: {} iterations, objective {:.6}, {:.1} s",
                    outcome.status, outcome.iterations, outcome.objective, outcome.wall_time_s
                ),
            );
            Ok(flag_unconverged(
                exit_code(outcome.converged, stop),
                &args.output,
                shell,
            ))
        }
        StudyKind::MuscleDrivenTracking => {
            let study = sprint::muscle_tracking::MuscleTrackingStudy::load(&args.study)?;
            set_blas_threads(sprint::study::blas_threads(&study.ipopt));
            let outcome = sprint::muscle_tracking::run_muscle_tracking(
                &study,
                &args.output,
                &mut ShellProgress(shell),
                Some(stop),
            )?;
            print!("{}", outcome.rmsd.format());
            for (group, v) in &outcome.constraint_violation {
                println!("constraint violation {group:<28} {v:.3e}");
            }
            finish(&outcome.solver, &args.output, stop, shell)
        }
        StudyKind::PredictiveFreeMoments => anyhow::bail!(
            "`{}` is a predictive study: run it with `sprintsim predict {} --tracking DIR --free JOINTS --output OUT`",
            args.study.display(),
            args.study.display()
        ),
        StudyKind::TorqueDrivenStance => {
            let study = Study::load(&args.study)?;
            set_blas_threads(sprint::study::blas_threads(&study.ipopt));
            let outcome =
                sprint::run_tracking(&study, &args.output, &mut ShellProgress(shell), Some(stop))?;
            print!("{}", outcome.rmse.format(Some(&RmseTable::ABSTRACT_2018)));
            print!("{}", outcome.residuals.format());
            finish(&outcome.solver, &args.output, stop, shell)
        }
    }
}

pub fn exec_predict(args: PredictArgs, shell: &mut Shell) -> anyhow::Result<i32> {
    let free = sprint::prediction::FreeJoint::parse_list(&args.free)
        .map_err(|e| anyhow::anyhow!("--free {}: {e}", args.free))?;
    let study = sprint::prediction::PredictionStudy::load(&args.study)?;
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("cannot create `{}`", args.output.display()))?;
    let stop = ocp::interrupt::sigint_flag();
    let tracking = study.tracking_study()?;
    set_blas_threads(prediction_blas_threads(&study, &tracking));
    let outcome = sprint::prediction::run_prediction(
        &study,
        &tracking,
        &args.tracking,
        &free,
        args.guess.as_deref(),
        &args.output,
        &mut ShellProgress(shell),
        Some(stop),
    )?;
    let (p, t) = (&outcome.outcomes, &outcome.tracking_outcomes);
    println!("{:<36} {:>12} {:>12}", "", "tracking", outcome.label);
    for (what, a, b) in [
        ("average horizontal power (W)", t.power_w, p.power_w),
        (
            "terminal horizontal CoM velocity (m/s)",
            t.terminal_com_velocity_m_s,
            p.terminal_com_velocity_m_s,
        ),
        ("duration (s)", t.duration_s, p.duration_s),
    ] {
        println!("{what:<36} {a:>12.3} {b:>12.3}");
    }
    let b = &outcome.boundary;
    println!(
        "eq. 5 initial state error {:.2e}, eq. 6 final pelvis_tx error {:.2e} m, eq. 7 largest final joint-angle change {:.2} deg",
        b.initial_state_max_error, b.final_pelvis_tx_error_m, b.final_joint_angle_max_deviation_deg
    );
    finish(&outcome.solver, &args.output, stop, shell)
}

pub fn exec_study(args: StudyArgs, shell: &mut Shell) -> anyhow::Result<i32> {
    use sprint::prediction::study;
    let predictive = sprint::prediction::PredictionStudy::load(&args.study)?;
    let tracking = predictive.tracking_study()?;
    set_blas_threads(prediction_blas_threads(&predictive, &tracking));
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("cannot create `{}`", args.output.display()))?;
    let stop = ocp::interrupt::sigint_flag();
    let jobs = match args.jobs {
        Some(0) => anyhow::bail!("--jobs 0: give at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let mut progress = ShellProgress(shell);
    let rows = if jobs == 1 {
        study::run_study(
            &predictive,
            &tracking,
            &args.output,
            args.tracking.as_deref(),
            &mut progress,
            Some(stop),
        )?
    } else {
        let tracking_dir = study::solve_tracking(
            &tracking,
            &args.output,
            args.tracking.as_deref(),
            &mut progress,
            Some(stop),
        )?;
        let pending = study::pending_predictions(&args.output, &mut progress);
        predict_in_processes(&args.study, &tracking_dir, &pending, jobs, stop, progress.0)?;
        study::finish_study(
            &predictive,
            &tracking,
            &args.output,
            &tracking_dir,
            &mut progress,
        )?
    };
    println!(
        "{:<12} {:>10} {:>12} {:>10} {:>6}",
        "simulation", "power (W)", "v_end (m/s)", "time (s)", "conv."
    );
    for r in &rows {
        let o = &r.outcomes;
        println!(
            "{:<12} {:>10.1} {:>12.3} {:>10.3} {:>6}",
            r.simulation, o.power_w, o.terminal_com_velocity_m_s, o.duration_s, r.converged
        );
    }
    let all = rows.len() == 1 + study::PREDICTIONS.len();
    let converged = all && rows.iter().all(|r| r.converged);
    shell.status("Finished", format!("tables in {}", args.output.display()));
    Ok(flag_unconverged(
        exit_code(converged, stop),
        &args.output,
        shell,
    ))
}

/// Each pending prediction as a `sprintsim predict` child of this executable, `jobs` at a
/// time, its standard output and error in its folder's `log.txt`. A child that fails is
/// reported, and the others go on; Ctrl-C reaches the children (same process group), which
/// write their best iterates, and no new one starts. Every [`RELAY_INTERVAL`] the running
/// children's latest progress lines are shown as one progress line.
fn predict_in_processes(
    study_file: &Path,
    tracking_dir: &Path,
    pending: &[(&[sprint::prediction::FreeJoint], String, PathBuf)],
    jobs: usize,
    stop: &AtomicBool,
    shell: &mut Shell,
) -> anyhow::Result<()> {
    let exe = std::env::current_exe().context("cannot find this executable to start `predict`")?;
    let mut queue = pending.iter();
    let mut running: Vec<(String, PathBuf, std::process::Child)> = Vec::new();
    let mut last_relay = std::time::Instant::now();
    let mut relayed = String::new();
    loop {
        while running.len() < jobs && !stop.load(Ordering::SeqCst) {
            let Some((free, label, dir)) = queue.next() else {
                break;
            };
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create `{}`", dir.display()))?;
            let log_path = dir.join("log.txt");
            let log = std::fs::File::create(&log_path)
                .with_context(|| format!("cannot create `{}`", log_path.display()))?;
            let joints: Vec<&str> = free.iter().map(|j| j.name()).collect();
            let child = std::process::Command::new(&exe)
                .arg("predict")
                .arg(study_file)
                .arg("--tracking")
                .arg(tracking_dir)
                .arg("--free")
                .arg(joints.join(","))
                .arg("--output")
                .arg(dir)
                .stdin(std::process::Stdio::null())
                .stdout(log.try_clone().context("cannot share the log file")?)
                .stderr(log)
                .spawn()
                .with_context(|| format!("cannot start `{} predict`", exe.display()))?;
            shell.status(
                "Solving",
                format!("[{label}] in its own process; log: {}", log_path.display()),
            );
            running.push((label.clone(), log_path, child));
        }
        if running.is_empty() {
            return Ok(());
        }
        if last_relay.elapsed() >= RELAY_INTERVAL {
            last_relay = std::time::Instant::now();
            let line = running
                .iter()
                .filter_map(|(label, log, _)| Some(format!("[{label}] {}", last_progress(log)?)))
                .collect::<Vec<_>>()
                .join(" | ");
            if !line.is_empty() && line != relayed {
                shell.progress(&line);
                relayed = line;
            }
        }
        let mut k = 0;
        while k < running.len() {
            match running[k].2.try_wait() {
                Ok(Some(status)) => {
                    let (label, _, _) = running.swap_remove(k);
                    let how = match status.code() {
                        Some(0) => "converged".to_string(),
                        Some(NOT_CONVERGED) => "not converged (best iterate written)".to_string(),
                        Some(STOPPED) => "stopped (best iterate written)".to_string(),
                        Some(c) => format!("failed with exit code {c} (see its log.txt)"),
                        None => "killed by a signal (see its log.txt)".to_string(),
                    };
                    shell.status("Finished", format!("[{label}] {how}"));
                }
                Ok(None) => k += 1,
                Err(e) => anyhow::bail!("waiting for [{}]: {e}", running[k].0),
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
}

/// How often `predict_in_processes` shows its children's progress.
const RELAY_INTERVAL: std::time::Duration = std::time::Duration::from_secs(10);

/// The latest iteration in a `sprintsim predict` log, shortened to `iter N  objective X
/// inf_pr Y  T s` (`None` before the first iteration or if the log cannot be read).
fn last_progress(log: &Path) -> Option<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut file = std::fs::File::open(log).ok()?;
    let len = file.metadata().ok()?.len();
    file.seek(SeekFrom::Start(len.saturating_sub(4096))).ok()?;
    let mut tail = Vec::new();
    file.read_to_end(&mut tail).ok()?;
    let tail = String::from_utf8_lossy(&tail);
    let line = tail
        .lines()
        .rev()
        .find_map(|l| l.trim_start().strip_prefix("Progress iter"))?;
    let words: Vec<&str> = line.split_whitespace().collect();
    let value = |key: &str| {
        let k = words.iter().position(|w| *w == key)?;
        words.get(k + 1).copied()
    };
    let elapsed = words
        .iter()
        .rev()
        .nth(1)
        .filter(|_| words.last() == Some(&"s"))?;
    Some(format!(
        "iter {}  objective {}  inf_pr {}  {elapsed} s",
        words.first()?,
        value("objective")?,
        value("inf_pr")?
    ))
}

/// Sets the BLAS's threads that a study's `[ipopt] blas_threads` asks for, once, before its
/// solves (the BLAS's threads are the process's, so the solver does not set them).
fn set_blas_threads(threads: Option<usize>) {
    if let Some(threads) = threads {
        ocp::process::set_blas_threads(threads);
    }
}

/// A prediction's `blas_threads`: the predictive study's, else its tracking study's (whose
/// IPOPT options the prediction starts from).
fn prediction_blas_threads(
    study: &sprint::prediction::PredictionStudy,
    tracking: &sprint::muscle_tracking::MuscleTrackingStudy,
) -> Option<usize> {
    sprint::study::blas_threads(&study.ipopt).or(sprint::study::blas_threads(&tracking.ipopt))
}

fn finish(
    solver: &sprint::tracking::SolverSummary,
    dir: &Path,
    stop: &AtomicBool,
    shell: &mut Shell,
) -> anyhow::Result<i32> {
    shell.status(
        "Finished",
        format!(
            "{} in {} iterations, {:.1} s (derivatives {:.1} s, IPOPT {:.1} s); results in {}",
            solver.status,
            solver.iterations,
            solver.wall_time_s,
            solver.derivative_time_s,
            solver.solver_time_s,
            dir.display()
        ),
    );
    Ok(flag_unconverged(
        exit_code(solver.converged, stop),
        dir,
        shell,
    ))
}

/// Says why a run that wrote its results did not converge; returns `code` unchanged.
fn flag_unconverged(code: i32, dir: &Path, shell: &mut Shell) -> i32 {
    if code != 0 {
        shell.warn(format!(
            "{}: the results in {} are the best iterate, flagged `\"converged\": false` in summary.json",
            if code == STOPPED { "stopped by Ctrl-C" } else { "not converged" },
            dir.display()
        ));
    }
    code
}

pub fn exec_demo(args: DemoArgs, shell: &mut Shell) -> anyhow::Result<i32> {
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("cannot create `{}`", args.output.display()))?;
    let stop = ocp::interrupt::sigint_flag();
    let outcome = sprint::demo::run_demo(&args.output, &mut ShellProgress(shell), Some(stop))?;
    print!("{}", outcome.tracking.rmse.format(None));
    print!("{}", outcome.tracking.residuals.format());
    let r = &outcome.recovery;
    println!(
        "contact recovery: stiffness {:.0} (known {:.0}, start {:.0}, error {:.2} %), dissipation {:.4} (known {:.4}, start {:.4}, error {:.2} %), loaded sphere centres ({}) within {:.2} mm (start {:.2} mm; the {} unloaded ones are not identifiable)",
        r.stiffness_recovered,
        r.stiffness_known,
        r.stiffness_initial,
        100.0 * r.stiffness_relative_error,
        r.dissipation_recovered,
        r.dissipation_known,
        r.dissipation_initial,
        100.0 * r.dissipation_relative_error,
        r.loaded_spheres.join(", "),
        1e3 * r.max_loaded_sphere_error_m,
        1e3 * r.initial_max_loaded_sphere_error_m,
        r.spheres.len() - r.loaded_spheres.len()
    );
    finish(&outcome.tracking.solver, &args.output, stop, shell)
}

#[cfg(test)]
mod tests {
    use super::last_progress;

    #[test]
    fn the_relay_reads_the_latest_iteration_of_a_predict_log() {
        let dir = std::env::temp_dir().join(format!("sprintsim-relay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("log.txt");
        assert_eq!(last_progress(&log), None, "no log yet");
        std::fs::write(&log, "     Loading model\n").unwrap();
        assert_eq!(last_progress(&log), None, "no iteration yet");
        let mut text = String::from("     Loading model\n");
        for k in 0..200 {
            text.push_str(&format!(
                "    Progress iter {k:>4}  objective 1.5e{k}  inf_pr 2.0e-{k}  inf_du 1e0  mu 1e-1  {k}.5 s\n"
            ));
        }
        text.push_str("   Finished best iterate written\n");
        std::fs::write(&log, &text).unwrap();
        assert_eq!(
            last_progress(&log).as_deref(),
            Some("iter 199  objective 1.5e199  inf_pr 2.0e-199  199.5 s")
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
