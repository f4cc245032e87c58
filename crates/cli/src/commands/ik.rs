use crate::shell::Shell;
use analysis::ik::{run_ik, IkResult, IkRun};
use anyhow::Context;
use osim::setup::{read_tool_setup, ToolSetup};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The OpenSim model (.osim).
    #[arg(long)]
    pub model: PathBuf,
    /// The marker trajectories (.trc).
    #[arg(long)]
    pub markers: PathBuf,
    /// An OpenSim IK setup whose tasks, weights, accuracy and time range to use (its model and
    /// marker files are replaced by --model and --markers). Without it every model marker in
    /// the .trc is tracked with weight 1.
    #[arg(long)]
    pub setup: Option<PathBuf>,
    /// Solve only frames in [A, B] (s).
    #[arg(long, num_args = 2, value_names = ["A", "B"], allow_hyphen_values = true)]
    pub time_range: Option<Vec<f64>>,
    /// The motion to write (.mot, degrees); `<stem>_marker_errors.sto` goes beside it.
    #[arg(long)]
    pub output: PathBuf,
}

pub fn exec(args: Args, shell: &mut Shell) -> anyhow::Result<i32> {
    let mut run = match &args.setup {
        Some(setup) => match read_tool_setup(setup)? {
            ToolSetup::InverseKinematics(s) => IkRun::from_setup(
                &s,
                Some(args.model.clone()),
                Some(args.markers.clone()),
                Some(args.output.clone()),
            )?,
            ToolSetup::InverseDynamics(_) => {
                anyhow::bail!(
                    "`{}` is an inverse dynamics setup, not an IK setup",
                    setup.display()
                )
            }
        },
        None => IkRun::new(
            args.model.clone(),
            args.markers.clone(),
            args.output.clone(),
        ),
    };
    if let Some(r) = &args.time_range {
        run.time_range = Some((r[0], r[1]));
    }
    execute(&run, shell)
}

/// Runs an IK job with progress, reports it, and returns the exit code.
pub fn execute(run: &IkRun, shell: &mut Shell) -> anyhow::Result<i32> {
    shell.status(
        "Solving",
        format!("inverse kinematics of `{}`", run.marker_file.display()),
    );
    let start = std::time::Instant::now();
    let result = run_ik(run, &mut |done, total| {
        if done % 25 == 0 || done == total {
            shell.progress(format!(
                "frame {done}/{total}, {:.2} s",
                start.elapsed().as_secs_f64()
            ));
        }
    })
    .with_context(|| {
        format!(
            "inverse kinematics of `{}` failed",
            run.marker_file.display()
        )
    })?;
    report(&result, run, start.elapsed().as_secs_f64(), shell)
}

fn report(result: &IkResult, run: &IkRun, seconds: f64, shell: &mut Shell) -> anyhow::Result<i32> {
    for t in &result.ignored_tasks {
        shell.warn(format!(
            "task marker `{t}` is not in the model; ignored (as OpenSim does)"
        ));
    }
    shell.status(
        "Solved",
        format!(
            "{} frames in {seconds:.2} s, mean marker RMS {:.2} cm",
            result.time.len(),
            result.mean_rms() * 100.0
        ),
    );
    shell.status(
        "Wrote",
        format!(
            "{} and {}",
            run.output_motion_file.display(),
            analysis::ik::marker_errors_path(&run.output_motion_file).display()
        ),
    );
    if !result.unconverged.is_empty() {
        shell.warn(format!(
            "{} frames did not converge to the requested accuracy (first at t = {:.4} s)",
            result.unconverged.len(),
            result.time[result.unconverged[0]]
        ));
        return Ok(1);
    }
    Ok(0)
}
