use crate::shell::Shell;
use analysis::inverse_dynamics::{
    run_inverse_dynamics_files, run_inverse_dynamics_setup, InverseDynamicsResult,
    InverseDynamicsSettings, KinematicsSource,
};
use anyhow::Context;
use osim::setup::InverseDynamicsSetup;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("kinematics_input").required(true).args(["kinematics", "coordinates"])))]
pub struct Args {
    /// The OpenSim model (.osim).
    #[arg(long)]
    pub model: PathBuf,
    /// Explicit states: CSV with `time`, `q_<coord>`, `u_<coord>`, `udot_<coord>` (SI, radians),
    /// evaluated exactly at each row.
    #[arg(long)]
    pub kinematics: Option<PathBuf>,
    /// A coordinates motion (.mot/.sto), padded, optionally low-pass filtered, splined (quintic
    /// GCV) and differentiated as OpenSim's ID tool does.
    #[arg(long)]
    pub coordinates: Option<PathBuf>,
    /// Low-pass cut-off for --coordinates (OpenSim's `lowpass_cutoff_frequency_for_coordinates`).
    #[arg(long, requires = "coordinates")]
    pub lowpass_hz: Option<f64>,
    /// OpenSim ExternalLoads XML (GRF .mot path relative to the XML).
    #[arg(long)]
    pub external_loads: Option<PathBuf>,
    /// Comma-separated forces or groups to leave out (OpenSim's `forces_to_exclude`; default
    /// `Muscles`; `All` leaves only gravity and external loads).
    #[arg(long, value_delimiter = ',', default_value = "Muscles")]
    pub exclude_forces: Vec<String>,
    /// Only times in [T0, T1] (s).
    #[arg(long, num_args = 2, value_names = ["T0", "T1"], allow_hyphen_values = true)]
    pub time_range: Option<Vec<f64>>,
    /// The generalized forces to write (.sto, `<coordinate>_moment` / `<coordinate>_force`).
    #[arg(long)]
    pub output: PathBuf,
}

pub fn exec(args: Args, shell: &mut Shell) -> anyhow::Result<i32> {
    let source = match (&args.kinematics, &args.coordinates) {
        (Some(k), _) => KinematicsSource::Explicit(k),
        (None, Some(c)) => KinematicsSource::Coordinates {
            path: c,
            lowpass_hz: args.lowpass_hz,
        },
        (None, None) => anyhow::bail!("give --kinematics or --coordinates"),
    };
    let settings = InverseDynamicsSettings {
        time_range: args.time_range.as_ref().map(|r| (r[0], r[1])),
        forces_to_exclude: args.exclude_forces.clone(),
    };
    shell.status(
        "Solving",
        format!("inverse dynamics of `{}`", args.model.display()),
    );
    let start = std::time::Instant::now();
    let result = run_inverse_dynamics_files(
        &args.model,
        &source,
        args.external_loads.as_deref(),
        &settings,
        &args.output,
    )
    .context("inverse dynamics failed")?;
    report(&result, &args.output, start.elapsed().as_secs_f64(), shell);
    Ok(0)
}

/// `run-tool` with an `InverseDynamicsTool` setup.
pub fn exec_setup(setup: &InverseDynamicsSetup, shell: &mut Shell) -> anyhow::Result<i32> {
    shell.status("Solving", "inverse dynamics (OpenSim setup)");
    let start = std::time::Instant::now();
    let (result, output) =
        run_inverse_dynamics_setup(setup, None).context("inverse dynamics failed")?;
    report(&result, &output, start.elapsed().as_secs_f64(), shell);
    Ok(0)
}

fn report(result: &InverseDynamicsResult, output: &Path, seconds: f64, shell: &mut Shell) {
    for (name, kind) in &result.not_applied {
        shell.warn(format!(
            "force `{name}` ({kind}) is not applied; OpenSim's ID would apply it unless excluded"
        ));
    }
    shell.status(
        "Wrote",
        format!(
            "{} ({} rows, {seconds:.2} s)",
            output.display(),
            result.time.len()
        ),
    );
}
