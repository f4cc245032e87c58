use crate::shell::Shell;
use anyhow::Context;
use osim::c3d::LabRotation;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The C3D trial.
    pub input: PathBuf,
    /// Output marker file (.trc, in the C3D's units).
    #[arg(long)]
    pub markers: PathBuf,
    /// Output force-plate file (.mot): `N_ground_force_v{x,y,z}`, `N_ground_force_p{x,y,z}`,
    /// `N_ground_torque_{x,y,z}` per plate N, in N, m and N·m.
    #[arg(long)]
    pub forces: Option<PathBuf>,
    /// Lab → OpenSim axes: rotations about the fixed lab axes, applied in the order given,
    /// e.g. `z:-90,x:-90`.
    #[arg(long, default_value = "", allow_hyphen_values = true)]
    pub rotate: String,
}

pub fn exec(args: Args, shell: &mut Shell) -> anyhow::Result<i32> {
    let rotation = LabRotation::parse(&args.rotate).context("bad --rotate")?;
    shell.status("Converting", args.input.display());
    let s = osim::c3d::convert_c3d(
        &args.input,
        &args.markers,
        args.forces.as_deref(),
        &rotation,
    )
    .with_context(|| format!("failed to convert `{}`", args.input.display()))?;
    shell.status(
        "Wrote",
        format!(
            "{} ({} markers, {} frames; {} unlabelled dropped)",
            args.markers.display(),
            s.n_markers,
            s.n_frames,
            s.n_dropped
        ),
    );
    if let Some(f) = &args.forces {
        shell.status(
            "Wrote",
            format!(
                "{} ({} plates, {} samples)",
                f.display(),
                s.n_plates,
                s.n_analog_samples
            ),
        );
    }
    Ok(0)
}
