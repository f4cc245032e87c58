use crate::shell::Shell;
use analysis::motion::CoordinateTrajectory;
use anyhow::Context;
use clap::Subcommand;
use model::muscle::{curve_table, write_curve_csv, CurveConstants, CurveName};
use model::path::polynomial::{
    fit_polynomials, ranges_covering_motion, PolynomialFitSettings, PolynomialSet,
};
use model::path::{geometry_over_frames, write_geometry_csv, MusclePaths, PathOptions};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum MusclesCommand {
    /// A De Groote 2016 curve and its derivative: columns `x`, `value`, `derivative`.
    Curve(CurveArgs),
    /// Muscle–tendon lengths and moment arms over a motion (exact paths or fitted polynomials).
    Geometry(GeometryArgs),
    /// Fit polynomials of the spanned coordinates to every muscle's length (moment arms are
    /// their exact negative partial derivatives) and print the fit-quality table.
    Fit(FitArgs),
}

#[derive(clap::Args)]
pub struct CurveArgs {
    /// `active-force-length`, `passive-force-length`, `force-velocity` or `tendon-force-length`.
    pub name: String,
    /// First x: normalised fibre length, normalised fibre velocity in [−1, 1] (lengthening
    /// positive), or tendon length over slack length.
    #[arg(long, allow_hyphen_values = true)]
    pub from: f64,
    #[arg(long, allow_hyphen_values = true)]
    pub to: f64,
    #[arg(long)]
    pub step: f64,
    /// Curve constants: the authors' `degroote2016` (default) or OpenSim 4's `opensim`.
    #[arg(long, default_value = "degroote2016")]
    pub constants: String,
    /// Tendon stiffness kT (default 35 for degroote2016, 36.57 for opensim's strain 0.049).
    #[arg(long)]
    pub tendon_stiffness: Option<f64>,
    #[arg(long)]
    pub output: PathBuf,
}

#[derive(clap::Args)]
pub struct GeometryArgs {
    #[arg(long)]
    pub model: PathBuf,
    /// Coordinates over time (.mot/.sto, degrees or radians as its header says).
    #[arg(long)]
    pub coordinates: PathBuf,
    /// Comma-separated muscle names (default: all).
    #[arg(long, value_delimiter = ',')]
    pub muscles: Option<Vec<String>>,
    /// Use the fitted polynomials in FILE (from `sprintsim muscles fit`) instead of the paths.
    #[arg(long)]
    pub polynomial: Option<PathBuf>,
    /// Leave out muscles whose paths cannot be modelled instead of failing.
    #[arg(long)]
    pub skip_unsupported: bool,
    #[arg(long)]
    pub output: PathBuf,
}

#[derive(clap::Args)]
pub struct FitArgs {
    #[arg(long)]
    pub model: PathBuf,
    /// The motion whose range (widened by --margin of each span) is sampled, e.g. the whole
    /// sprint trial's IK.
    #[arg(long)]
    pub motion: PathBuf,
    /// Widening of each coordinate's range, as a fraction of its span on each side.
    #[arg(long, default_value_t = 0.1)]
    pub margin: f64,
    /// Comma-separated muscle names (default: all).
    #[arg(long, value_delimiter = ',')]
    pub muscles: Option<Vec<String>>,
    #[arg(long)]
    pub skip_unsupported: bool,
    /// The polynomial file to write (JSON).
    #[arg(long)]
    pub output: PathBuf,
}

pub fn exec(command: MusclesCommand, shell: &mut Shell) -> anyhow::Result<i32> {
    match command {
        MusclesCommand::Curve(a) => curve(a, shell),
        MusclesCommand::Geometry(a) => geometry(a, shell),
        MusclesCommand::Fit(a) => fit(a, shell),
    }
}

fn curve(a: CurveArgs, shell: &mut Shell) -> anyhow::Result<i32> {
    let name: CurveName = a.name.parse()?;
    let constants: CurveConstants = a.constants.parse()?;
    let rows = curve_table(name, a.from, a.to, a.step, constants, a.tendon_stiffness)?;
    let mut bytes = Vec::new();
    write_curve_csv(&rows, &mut bytes)?;
    atomic_file::write(&a.output, &bytes)
        .with_context(|| format!("failed to write `{}`", a.output.display()))?;
    shell.status(
        "Wrote",
        format!("{} ({} rows)", a.output.display(), rows.len()),
    );
    Ok(0)
}

fn load_model(
    path: &std::path::Path,
    shell: &mut Shell,
) -> anyhow::Result<model::multibody::Model> {
    shell.status("Loading", path.display());
    osim::model_reader::read_model(path)
        .with_context(|| format!("failed to load model `{}`", path.display()))
}

fn load_paths(
    model: &model::multibody::Model,
    muscles: &Option<Vec<String>>,
    skip_unsupported: bool,
    shell: &mut Shell,
) -> anyhow::Result<MusclePaths> {
    let paths = MusclePaths::new(model, muscles.as_deref(), &PathOptions { skip_unsupported })?;
    for u in &paths.unsupported {
        shell.warn(format!("muscle `{}` left out: {}", u.muscle, u.reason));
    }
    Ok(paths)
}

fn geometry(a: GeometryArgs, shell: &mut Shell) -> anyhow::Result<i32> {
    let model = load_model(&a.model, shell)?;
    let table = osim::table::read_table(&a.coordinates)?;
    let traj = CoordinateTrajectory::from_table(&model, &table)?;
    warn_held_at_default(&traj, &a.coordinates, shell);
    let mut bytes = Vec::new();
    match &a.polynomial {
        Some(file) => {
            let set = PolynomialSet::read_json(file, &model)?;
            let mut frames = Vec::with_capacity(traj.time.len());
            for ((t, q), qdot) in traj.time.iter().zip(&traj.q).zip(&traj.qdot) {
                let mut g = set.geometry_buffer();
                set.geometry(q, qdot, &mut g);
                frames.push((*t, g));
            }
            let layout = match &a.muscles {
                None => set.layout(),
                Some(names) => {
                    let layout = set.layout();
                    let keep: Vec<usize> = names
                        .iter()
                        .map(|n| {
                            layout.iter().position(|(m, _)| m == n).ok_or_else(|| {
                                anyhow::anyhow!(
                                    "no polynomial for muscle `{n}` in `{}`",
                                    file.display()
                                )
                            })
                        })
                        .collect::<anyhow::Result<_>>()?;
                    let pick = |g: &model::path::PathGeometry| model::path::PathGeometry {
                        length: keep.iter().map(|&m| g.length[m]).collect(),
                        speed: keep.iter().map(|&m| g.speed[m]).collect(),
                        moment_arm: keep.iter().map(|&m| g.moment_arm[m].clone()).collect(),
                    };
                    frames = frames.iter().map(|(t, g)| (*t, pick(g))).collect();
                    keep.iter().map(|&m| layout[m].clone()).collect()
                }
            };
            write_geometry_csv(&model, &layout, &frames, &mut bytes)?;
        }
        None => {
            let paths = load_paths(&model, &a.muscles, a.skip_unsupported, shell)?;
            let g = geometry_over_frames(&model, &paths, &traj.q, &traj.qdot);
            let frames: Vec<_> = traj.time.iter().copied().zip(g).collect();
            write_geometry_csv(&model, &paths.layout(), &frames, &mut bytes)?;
        }
    }
    atomic_file::write(&a.output, &bytes)
        .with_context(|| format!("failed to write `{}`", a.output.display()))?;
    shell.status(
        "Wrote",
        format!("{} ({} frames)", a.output.display(), traj.time.len()),
    );
    Ok(0)
}

fn fit(a: FitArgs, shell: &mut Shell) -> anyhow::Result<i32> {
    let model = load_model(&a.model, shell)?;
    let paths = load_paths(&model, &a.muscles, a.skip_unsupported, shell)?;
    let table = osim::table::read_table(&a.motion)?;
    let traj = CoordinateTrajectory::from_table(&model, &table)?;
    warn_held_at_default(&traj, &a.motion, shell);
    let ranges = ranges_covering_motion(&model, &traj.q, a.margin);
    shell.status("Fitting", format!("{} muscle paths", paths.paths.len()));
    let name = a
        .model
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let set = fit_polynomials(
        &model,
        &paths,
        &ranges,
        &PolynomialFitSettings::default(),
        &name,
    )?;
    atomic_file::write(&a.output, set.to_json().as_bytes())
        .with_context(|| format!("failed to write `{}`", a.output.display()))?;
    print!("{}", set.fit_quality_table());
    shell.status("Wrote", a.output.display());
    Ok(0)
}

/// A motion that leaves model coordinates out holds them at their defaults: say which.
fn warn_held_at_default(traj: &CoordinateTrajectory, file: &std::path::Path, shell: &mut Shell) {
    if !traj.held_at_default.is_empty() {
        shell.warn(format!(
            "`{}` has no column for {} of the model's coordinates, held at their default values: {}",
            file.display(),
            traj.held_at_default.len(),
            traj.held_at_default.join(", ")
        ));
    }
}
