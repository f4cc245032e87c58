//! Torque-driven data tracking of a sprint stance with contact calibration (the 2018 abstract):
//! `sprintsim track STUDY.toml --output DIR`.
//!
//! [`run_tracking`] loads and checks every input ([`Experiment::load`]: window from the force
//! plates, 4th-order 20 Hz zero-lag filtering, B-splines), builds the problem
//! ([`problem`]), solves it with IPOPT through `ocp`, and writes the results
//! ([`write_outputs`]): OpenSim tables, calibrated contact parameters (JSON and `.osim`), the RMSE
//! table of Table 1, plots and `summary.json`.
//!
//! The study on the public trial (`examples/haralabidis2022_stance.toml`) and its results
//! against Table 1 of the 2018 abstract are in README.md, "Results"; the test
//! `real_trial_stance_at_reduced_size_tracks_like_table_1` (`tests/tracking.rs`) runs it at a
//! reduced size.

pub mod experiment;
pub mod osim_update;
pub mod problem;

pub use experiment::{ContactSetup, Experiment, StudySphere};
pub use problem::TrackingProblem;

use crate::html_report::{self, Line, LineKind, Panel, PlotGroup, ReportData};
use crate::output::{write_atomic, write_figure, FigureError, WriteError};
use crate::plot::{spans_above, Figure, Series};
use crate::report::{rmse_table, RmseInput, RmseTable};
use crate::residuals::{ResidualScale, Residuals};
use crate::study::{DynamicsForm, Scheme, Study, StudyError};
use experiment::{foot_word, is_rotational};
use ocp::{
    IpoptSettings, IpoptSolver, IterationInfo, OcpError, OcpSettings, Solution, SolveControl,
};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// Errors of a tracking study; each names the file (and row, column or coordinate) at fault.
#[derive(Debug, thiserror::Error)]
pub enum TrackingError {
    #[error(transparent)]
    Study(#[from] StudyError),
    #[error("model `{path}`: {message}")]
    Model { path: PathBuf, message: String },
    #[error("`{file}`: {message}")]
    Input { file: PathBuf, message: String },
    #[error("`{file}`: {message}")]
    NoContact { file: PathBuf, message: String },
    #[error("setting up the optimal control problem: {0}")]
    Problem(OcpError),
    #[error("solving: {0}")]
    Solve(OcpError),
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error(transparent)]
    Figure(#[from] FigureError),
    #[error("writing `{path}`: {message}")]
    Output { path: PathBuf, message: String },
}

/// Where a study reports what it is doing: a status word and message per stage (`Loading`,
/// `Solving`, `Writing`) and every solver iteration. The library never prints.
pub trait StudyProgress {
    fn status(&mut self, stage: &str, message: &str);
    fn iteration(&mut self, info: &IterationInfo);
}

/// A sink that discards everything (`--quiet`, tests).
pub struct QuietProgress;
impl StudyProgress for QuietProgress {
    fn status(&mut self, _: &str, _: &str) {}
    fn iteration(&mut self, _: &IterationInfo) {}
}

/// Passes every iteration on to the study's sink and keeps a copy (the convergence history
/// of `report.html` and `convergence.csv`).
struct IterationAdapter<'a> {
    progress: &'a mut dyn StudyProgress,
    history: Vec<IterationInfo>,
}
impl ocp::ProgressSink for IterationAdapter<'_> {
    fn iteration(&mut self, info: &IterationInfo) {
        self.history.push(*info);
        self.progress.iteration(info)
    }
}

/// Solver figures of `summary.json`.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct SolverSummary {
    pub status: String,
    pub converged: bool,
    pub iterations: usize,
    pub wall_time_s: f64,
    /// Derivative evaluations (objective gradient and constraint Jacobian by dual numbers).
    pub derivative_time_s: f64,
    /// Value evaluations (objective and constraints).
    pub function_time_s: f64,
    /// Exact Hessian evaluations (`hessian = "exact"`; 0 otherwise).
    #[serde(default)]
    pub hessian_time_s: f64,
    /// IPOPT's own work: linear algebra, line search, L-BFGS updates.
    pub solver_time_s: f64,
    pub time_per_iteration_s: f64,
    pub objective: f64,
    pub variables: usize,
    pub nodes: usize,
    pub dynamics: String,
    /// The most violated constraint rows of the result, named, largest scaled first: where the
    /// solver's `inf_pr` comes from.
    #[serde(default)]
    pub largest_violations: Vec<ocp::RowViolation>,
    /// The iteration from which the exact Hessian took over from the limited-memory one
    /// (`null`: one Hessian form throughout).
    #[serde(default)]
    pub exact_hessian_from: Option<usize>,
}

/// Creates a study's output folder (and its parents), naming it on failure.
pub fn create_output_dir(output_dir: &Path) -> Result<(), TrackingError> {
    std::fs::create_dir_all(output_dir).map_err(|e| TrackingError::Output {
        path: output_dir.to_path_buf(),
        message: e.to_string(),
    })
}

impl SolverSummary {
    /// The summary of `solution` (its status, iterations and time split).
    pub fn of(solution: &ocp::Solution, variables: usize, nodes: usize, dynamics: &str) -> Self {
        let timing = &solution.timing;
        SolverSummary {
            status: format!("{:?}", solution.status),
            converged: !solution.partial,
            iterations: solution.iterations,
            wall_time_s: timing.total_s,
            derivative_time_s: timing.derivative_s,
            function_time_s: timing.function_s,
            hessian_time_s: timing.hessian_s,
            solver_time_s: timing.solver_s,
            time_per_iteration_s: timing.total_s / solution.iterations.max(1) as f64,
            objective: solution.objective,
            variables,
            nodes,
            dynamics: dynamics.into(),
            largest_violations: solution.largest_violations.clone(),
            exact_hessian_from: solution.exact_hessian_from,
        }
    }
}

/// Contact parameters before and after calibration.
#[derive(Clone, Debug, Serialize)]
pub struct CalibratedContact {
    pub floor_height_m: f64,
    pub stiffness: f64,
    pub dissipation: f64,
    pub initial_stiffness: f64,
    pub initial_dissipation: f64,
    pub spheres: Vec<CalibratedSphere>,
    pub free: FreeSummary,
}

#[derive(Clone, Debug, Serialize)]
pub struct FreeSummary {
    pub positions: bool,
    pub stiffness: bool,
    pub dissipation: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct CalibratedSphere {
    pub name: String,
    pub body: String,
    pub radius: f64,
    pub location: [f64; 3],
    pub initial_location: [f64; 3],
}

/// What a tracking run produced.
#[derive(Clone, Debug)]
pub struct TrackingOutcome {
    /// `true` only when IPOPT converged (exit status 0 of `sprintsim track`).
    pub converged: bool,
    pub rmse: RmseTable,
    /// The pelvis residual actuators' peak and RMS, with the Hicks et al. verdict.
    pub residuals: Residuals,
    pub solver: SolverSummary,
    pub contact: CalibratedContact,
    pub window: (f64, f64),
    /// Files written, in order.
    pub files: Vec<PathBuf>,
    /// The RMSE table as printed (with Table 1 beside it).
    pub rmse_text: String,
    /// What `report.html` shows; a caller that writes more files into the folder (the demo)
    /// adds them and renders the page again.
    pub report: ReportData,
}

/// Runs the study: load and check inputs, solve, write everything into `output_dir`.
/// A solve that stops without converging still writes its (best-iterate) results and returns
/// `Ok` with `converged == false`.
pub fn run_tracking(
    study: &Study,
    output_dir: &Path,
    progress: &mut dyn StudyProgress,
    stop: Option<&AtomicBool>,
) -> Result<TrackingOutcome, TrackingError> {
    progress.status("Loading", &format!("study `{}`", study.source.display()));
    let exp = Experiment::load(study)?;
    progress.status(
        "Window",
        &format!(
            "{} stance {:.4}–{:.4} s ({} nodes, {} spheres)",
            foot_word(exp.stance_foot),
            exp.window.0,
            exp.window.1,
            exp.node_times.len(),
            exp.contact.spheres.len()
        ),
    );
    track_experiment(study, &exp, output_dir, progress, stop)
}

/// The transcription of the study (`[transcription]`: scheme, nodes, Hessian).
pub fn ocp_settings(study: &Study) -> OcpSettings {
    let t = &study.transcription;
    let scheme = match t.scheme {
        Scheme::Trapezoidal => ocp::Transcription::Trapezoidal,
        Scheme::LegendreGaussRadau => ocp::Transcription::Radau { degree: t.degree },
    };
    OcpSettings {
        hessian: t.hessian,
        limited_memory_iterations: t.limited_memory_iterations,
        hand_over_infeasibility: t.hand_over_infeasibility,
        hand_over: t.hand_over,
        ..crate::study::transcription_settings(scheme, t.nodes - 1)
    }
}

/// The IPOPT settings of the study: sprintsim's defaults, then the study's `[ipopt]` table.
pub fn ipopt_settings(study: &Study) -> IpoptSettings {
    let defaults = [("tol", crate::study::IpoptValue::Num(1e-4))];
    crate::study::ipopt_settings_over(&defaults, &study.ipopt)
}

/// Solves the tracking problem of an already loaded experiment and writes the outputs.
pub fn track_experiment(
    study: &Study,
    exp: &Experiment,
    output_dir: &Path,
    progress: &mut dyn StudyProgress,
    stop: Option<&AtomicBool>,
) -> Result<TrackingOutcome, TrackingError> {
    let tracking = TrackingProblem::new(exp, study)?;
    let (problem, guess) = tracking.ocp_and_guess()?;
    let setup = SolveSetup {
        settings: ocp_settings(study),
        ipopt: ipopt_settings(study),
        output_dir,
    };
    let (solution, history) = solve_study(&problem, &tracking.msk, &guess, setup, progress, stop)?;
    let n_variables = problem.states.len() * exp.node_times.len()
        + problem.controls.len() * solution.controls.time.len()
        + problem.parameters.len();
    write_outputs(
        study,
        exp,
        &tracking,
        &solution,
        &history,
        n_variables,
        output_dir,
    )
}

/// How a study solves its problem: the transcription and IPOPT settings, and the folder its
/// results go to.
pub(crate) struct SolveSetup<'a> {
    pub settings: OcpSettings,
    pub ipopt: IpoptSettings,
    pub output_dir: &'a Path,
}

/// Solves `problem` with IPOPT from `guess` as every study does: creates the output folder,
/// says what it solves, passes every iteration to `progress` (and keeps the history), and says
/// how the solve ended; a solve that stops without converging gives its best iterate. Bad
/// problems and IPOPT failures are errors.
pub(crate) fn solve_study<F: ocp::OcpFunctions>(
    problem: &ocp::OcpProblem,
    functions: &F,
    guess: &ocp::Guess,
    setup: SolveSetup<'_>,
    progress: &mut dyn StudyProgress,
    stop: Option<&AtomicBool>,
) -> Result<(Solution, Vec<IterationInfo>), TrackingError> {
    create_output_dir(setup.output_dir)?;
    let settings = &setup.settings;
    let scheme = match settings.transcription {
        ocp::Transcription::Trapezoidal => format!("trapezoidal, {} intervals", settings.intervals),
        ocp::Transcription::Radau { degree } => {
            format!("flipped Radau, {} intervals × {degree}", settings.intervals)
        }
    };
    progress.status(
        "Solving",
        &format!(
            "{} states, {} controls, {} parameters, {} path constraints, {scheme}, IPOPT",
            problem.states.len(),
            problem.controls.len(),
            problem.parameters.len(),
            problem.path.len(),
        ),
    );
    let mut solver = IpoptSolver::new(setup.ipopt);
    let mut sink = IterationAdapter {
        progress,
        history: Vec::new(),
    };
    let control = SolveControl {
        progress: &mut sink,
        stop,
    };
    let solution = match ocp::solve(problem, functions, guess, settings, &mut solver, control) {
        Ok(s) => s,
        Err(OcpError::NotSolved { partial, .. }) => *partial,
        Err(
            e @ (OcpError::InconsistentBounds { .. }
            | OcpError::GuessOutsideBounds { .. }
            | OcpError::BadGuess(_)
            | OcpError::BadProblem(_)
            | OcpError::BadSettings(_)
            | OcpError::NonFinite { .. }),
        ) => return Err(TrackingError::Problem(e)),
        Err(e) => return Err(TrackingError::Solve(e)),
    };
    sink.progress.status(
        "Writing",
        &format!(
            "{:?} after {} iterations → `{}`",
            solution.status,
            solution.iterations,
            setup.output_dir.display()
        ),
    );
    Ok((solution, sink.history))
}

/// The solution at the nodes: q, q̇ (node-major), torques, parameter vector.
struct Solved {
    time: Vec<f64>,
    q: Vec<Vec<f64>>,
    qdot: Vec<Vec<f64>>,
    tau: Vec<Vec<f64>>,
    tau_time: Vec<f64>,
    p: Vec<f64>,
}

/// The solution read through the problem's layout.
fn unpack(f: &TrackingProblem<'_>, solution: &Solution) -> Solved {
    let l = &f.msk.layout;
    let rows = |data: &[Vec<f64>], block: msk::Block| -> Vec<Vec<f64>> {
        data.iter().map(|r| block.of(r).to_vec()).collect()
    };
    Solved {
        time: solution.states.time.clone(),
        q: rows(&solution.states.data, l.q),
        qdot: rows(&solution.states.data, l.v),
        tau: rows(&solution.controls.data, l.actuators),
        tau_time: solution.controls.time.clone(),
        p: solution.parameters.iter().map(|(_, v)| *v).collect(),
    }
}

fn table(
    name: &str,
    labels: Vec<String>,
    time: &[f64],
    rows: Vec<Vec<f64>>,
    degrees: bool,
) -> osim::table::Table {
    osim::table::Table {
        name: name.to_string(),
        column_labels: labels,
        time: time.to_vec(),
        data: rows,
        in_degrees: Some(degrees),
        metadata: Vec::new(),
    }
}

pub(crate) fn write_table(
    path: &Path,
    t: &osim::table::Table,
    files: &mut Vec<PathBuf>,
) -> Result<(), TrackingError> {
    osim::table::write_sto(path, t).map_err(|e| TrackingError::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    files.push(path.to_path_buf());
    Ok(())
}

/// A foot's ground reaction: force (N), centre of pressure on its floor (m) and free moment
/// (N·m), ground frame.
pub type FootWrench = ([f64; 3], [f64; 3], [f64; 3]);

/// OpenSim's GRF column labels for `n_feet` feet (`ground_force_v{x,y,z}`, `ground_force_p…`,
/// `ground_torque_…`; the second foot's prefixed `1_`, and so on), as `ExternalLoads` reads them.
pub(crate) fn opensim_grf_labels(n_feet: usize) -> Vec<String> {
    let mut labels = Vec::new();
    for fi in 0..n_feet {
        let prefix = grf_prefix(fi);
        for kind in ["ground_force_v", "ground_force_p", "ground_torque_"] {
            for axis in ["x", "y", "z"] {
                labels.push(format!("{prefix}{kind}{axis}"));
            }
        }
    }
    labels
}

/// The column prefix of foot `fi` in the labels of the OpenSim GRF table (`opensim_grf_labels`).
pub fn grf_prefix(fi: usize) -> String {
    if fi == 0 {
        String::new()
    } else {
        format!("{fi}_")
    }
}

/// One row of [`opensim_grf_labels`]' table.
pub(crate) fn opensim_grf_row(wrenches: &[FootWrench]) -> Vec<f64> {
    wrenches
        .iter()
        .flat_map(|(force, cop, torque)| force.iter().chain(cop).chain(torque).copied())
        .collect()
}

/// Writes the simulated GRF `wrenches` (a row per `time`) as OpenSim's external-loads table
/// `dir/grf_file` and, beside it, the ExternalLoads file `dir/xml_file` that applies each
/// `(name, body, column prefix)` of `loads`; returns both paths.
pub fn write_grf_external_loads(
    dir: &Path,
    grf_file: &str,
    xml_file: &str,
    time: &[f64],
    wrenches: &[Vec<FootWrench>],
    loads: &[(String, String, String)],
) -> Result<Vec<PathBuf>, WriteError> {
    let table = osim::table::Table {
        name: "grf".into(),
        column_labels: opensim_grf_labels(wrenches.first().map_or(loads.len(), Vec::len)),
        time: time.to_vec(),
        data: wrenches.iter().map(|w| opensim_grf_row(w)).collect(),
        in_degrees: Some(false),
        metadata: Vec::new(),
    };
    let grf = dir.join(grf_file);
    let text = osim::table::format_sto(&table).map_err(|e| WriteError {
        path: grf.clone(),
        source: std::io::Error::other(e.to_string()),
    })?;
    write_atomic(&grf, text.as_bytes())?;
    let xml = dir.join(xml_file);
    write_atomic(&xml, external_loads_xml(grf_file, loads).as_bytes())?;
    Ok(vec![grf, xml])
}

/// Each foot's arrow for the report's animation: its force from its centre of pressure while
/// the vertical force exceeds `threshold_n`.
pub fn force_tracks(
    labels: &[String],
    wrenches: &[Vec<FootWrench>],
    threshold_n: f64,
) -> Vec<html_report::ForceTrack> {
    labels
        .iter()
        .enumerate()
        .map(|(f, label)| html_report::ForceTrack {
            label: label.clone(),
            frames: wrenches
                .iter()
                .map(|w| {
                    let (force, cop, _) = w[f];
                    (force[1] > threshold_n).then_some((cop, force))
                })
                .collect(),
        })
        .collect()
}

/// Per-foot resultant (force, centre of pressure on the floor, free moment about +y) of the
/// spheres' (force, point) pairs, `feet_of_spheres` naming each sphere's foot, each foot on its
/// own floor `y = floor_heights[foot]`.
pub fn foot_wrench(
    sphere_forces: &[([f64; 3], [f64; 3])],
    feet_of_spheres: &[usize],
    floor_heights: &[f64],
) -> Vec<FootWrench> {
    let mut out = Vec::new();
    for (f, &floor_y) in floor_heights.iter().enumerate() {
        let (mut force, mut moment) = ([0.0; 3], [0.0; 3]);
        for ((fc, pt), &foot) in sphere_forces.iter().zip(feet_of_spheres) {
            if foot != f {
                continue;
            }
            let r = [pt[0], pt[1] - floor_y, pt[2]];
            for k in 0..3 {
                force[k] += fc[k];
            }
            moment[0] += r[1] * fc[2] - r[2] * fc[1];
            moment[1] += r[2] * fc[0] - r[0] * fc[2];
            moment[2] += r[0] * fc[1] - r[1] * fc[0];
        }
        // r = n × M / (n·F) with n = +y; free moment τ = (M − r × F)·n.
        let (cop, torque) = if force[1] > 1e-6 {
            let (rx, rz) = (moment[2] / force[1], -moment[0] / force[1]);
            let ty = moment[1] - (rz * force[0] - rx * force[2]);
            ([rx, floor_y, rz], [0.0, ty, 0.0])
        } else {
            ([0.0, floor_y, 0.0], [0.0; 3])
        };
        out.push((force, cop, torque));
    }
    out
}

/// Writes every output of a solved (or partial) study and returns the outcome.
fn write_outputs(
    study: &Study,
    exp: &Experiment,
    f: &TrackingProblem<'_>,
    solution: &Solution,
    history: &[IterationInfo],
    n_variables: usize,
    dir: &Path,
) -> Result<TrackingOutcome, TrackingError> {
    let nq = exp.nq();
    let model = &exp.model;
    let s = unpack(f, solution);
    let name = if study.name.is_empty() {
        "tracking"
    } else {
        study.name.as_str()
    };
    let mut files = Vec::new();
    let coords: Vec<&str> = model.coordinates.iter().map(|c| c.name.as_str()).collect();
    let deg = 180.0 / std::f64::consts::PI;

    // States with OpenSim state paths (SI), and the motion in degrees for the GUI.
    let mut labels = Vec::new();
    for suffix in ["value", "speed"] {
        for c in &model.coordinates {
            let joint = &model.joints[c.joint.0].name;
            labels.push(format!("/jointset/{joint}/{}/{suffix}", c.name));
        }
    }
    let rows: Vec<Vec<f64>> =
        s.q.iter()
            .zip(&s.qdot)
            .map(|(q, qd)| q.iter().chain(qd).copied().collect())
            .collect();
    write_table(
        &dir.join(format!("{name}_states.sto")),
        &table("states", labels, &s.time, rows, false),
        &mut files,
    )?;
    let to_deg = |row: &[f64]| -> Vec<f64> {
        row.iter()
            .enumerate()
            .map(|(i, v)| if is_rotational(model, i) { v * deg } else { *v })
            .collect()
    };
    let labels: Vec<String> = coords.iter().map(|c| c.to_string()).collect();
    write_table(
        &dir.join(format!("{name}_motion.mot")),
        &table(
            "motion",
            labels.clone(),
            &s.time,
            s.q.iter().map(|r| to_deg(r)).collect(),
            true,
        ),
        &mut files,
    )?;
    let exp_q: Vec<Vec<f64>> = s
        .time
        .iter()
        .map(|&t| exp.targets_at(t)[..nq].to_vec())
        .collect();
    let exp_qdot: Vec<Vec<f64>> = s
        .time
        .iter()
        .map(|&t| exp.targets_at(t)[nq..2 * nq].to_vec())
        .collect();
    write_table(
        &dir.join(format!("{name}_tracked_motion.mot")),
        &table(
            "tracked_motion",
            labels.clone(),
            &s.time,
            exp_q.iter().map(|r| to_deg(r)).collect(),
            true,
        ),
        &mut files,
    )?;
    let tau_labels: Vec<String> = (0..nq).map(|i| problem::torque_label(exp, i)).collect();
    write_table(
        &dir.join(format!("{name}_torques.sto")),
        &table(
            "torques",
            tau_labels.clone(),
            &s.tau_time,
            s.tau.clone(),
            false,
        ),
        &mut files,
    )?;

    // GRF per foot from the contact model at the solution, OpenSim ExternalLoads layout:
    // first foot (right) unprefixed, second `1_`.
    let contact = f.contact();
    let feet_of_spheres: Vec<usize> = contact.spheres.iter().map(|sp| sp.foot).collect();
    let wrenches: Vec<Vec<FootWrench>> = solution
        .states
        .data
        .iter()
        .map(|x| {
            foot_wrench(
                &f.msk.sphere_forces(x, &s.p),
                &feet_of_spheres,
                &contact.floor_heights_m,
            )
        })
        .collect();
    let stance = exp.feet.iter().position(|f| *f == exp.stance_foot);
    let exp_grf_all: Vec<Vec<f64>> = s
        .time
        .iter()
        .map(|&t| exp.targets_at(t)[3 * nq..].to_vec())
        .collect();
    let exp_labels: Vec<String> = exp
        .feet
        .iter()
        .flat_map(|foot| {
            (0..3).map(move |a| {
                format!(
                    "{}_{}",
                    foot_word(*foot),
                    ["ground_force_vx", "ground_force_vy", "ground_force_vz"][a]
                )
            })
        })
        .collect();
    write_table(
        &dir.join(format!("{name}_tracked_grf.sto")),
        &table(
            "tracked_grf",
            exp_labels,
            &s.time,
            exp_grf_all.clone(),
            false,
        ),
        &mut files,
    )?;

    // The simulated GRF as OpenSim's external loads: one force per foot, applied to the body
    // of the foot's first contact sphere.
    let loads: Vec<(String, String, String)> = exp
        .feet
        .iter()
        .enumerate()
        .filter_map(|(fi, foot)| {
            let body = exp.contact.spheres.iter().find(|sp| sp.foot == *foot)?;
            Some((
                foot_word(*foot).to_string(),
                body.body_name.clone(),
                grf_prefix(fi),
            ))
        })
        .collect();
    files.extend(write_grf_external_loads(
        dir,
        &format!("{name}_grf.mot"),
        &format!("{name}_grf_external_loads.xml"),
        &s.time,
        &wrenches,
        &loads,
    )?);

    // The solution as an OpenSim Moco trajectory: states under their paths, torques as
    // `/forceset/<actuator>` controls, implicit accelerations as derivatives, parameters.
    let state_labels: Vec<String> = ["value", "speed"]
        .iter()
        .flat_map(|suffix| {
            model.coordinates.iter().map(move |c| {
                let joint = &model.joints[c.joint.0].name;
                format!("/jointset/{joint}/{}/{suffix}", c.name)
            })
        })
        .collect();
    let column = |label: &str| {
        solution
            .controls
            .column_labels
            .iter()
            .position(|l| l == label)
    };
    let moco_controls: Vec<(usize, String)> = tau_labels
        .iter()
        .filter_map(|l| Some((column(l)?, format!("/forceset/{l}"))))
        .collect();
    let moco_derivatives: Vec<(usize, String)> = model
        .coordinates
        .iter()
        .filter_map(|c| {
            let joint = &model.joints[c.joint.0].name;
            Some((
                column(&format!("{}_accel", c.name))?,
                format!("/jointset/{joint}/{}/accel", c.name),
            ))
        })
        .collect();
    let trajectory = moco_trajectory(
        &format!("{name}_solution"),
        &state_labels,
        &moco_controls,
        &moco_derivatives,
        solution,
    );
    write_table(
        &dir.join(format!("{name}_solution.sto")),
        &trajectory,
        &mut files,
    )?;

    // RMSE (Table 1).
    let sim_grf: Vec<[f64; 3]> = wrenches
        .iter()
        .map(|w| stance.map(|k| w[k].0).unwrap_or([0.0; 3]))
        .collect();
    let exp_grf: Vec<[f64; 3]> = exp_grf_all
        .iter()
        .map(|r| {
            stance
                .map(|k| [r[3 * k], r[3 * k + 1], r[3 * k + 2]])
                .unwrap_or([0.0; 3])
        })
        .collect();
    let rmse = rmse_table(
        model,
        &RmseInput {
            sim_q: &s.q,
            sim_qdot: &s.qdot,
            exp_q: &exp_q,
            exp_qdot: &exp_qdot,
            sim_grf: &sim_grf,
            exp_grf: &exp_grf,
            body_weight_n: exp.body_weight_n,
        },
    );
    let rmse_text = rmse.format(Some(&RmseTable::ABSTRACT_2018));
    let path = dir.join("rmse.txt");
    write_atomic(&path, rmse_text.as_bytes())?;
    files.push(path);

    // Pelvis residuals against the measured external force and COM height.
    let residuals = pelvis_residuals(exp, &s, f.residual_scale);
    let path = dir.join("residuals.txt");
    write_atomic(&path, residuals.format().as_bytes())?;
    files.push(path);

    // Calibrated contact: JSON and the updated model.
    let initial = f.contact();
    let calibrated = initial.calibrated(&s.p);
    let params = calibrated.parameters;
    let contact = CalibratedContact {
        floor_height_m: exp.contact.floor_height_m,
        stiffness: params.stiffness,
        dissipation: params.dissipation,
        initial_stiffness: exp.contact.parameters.stiffness,
        initial_dissipation: exp.contact.parameters.dissipation,
        spheres: exp
            .contact
            .spheres
            .iter()
            .enumerate()
            .map(|(k, sp)| CalibratedSphere {
                name: sp.name.clone(),
                body: sp.body_name.clone(),
                radius: sp.radius,
                location: calibrated.spheres[k].location,
                initial_location: sp.location,
            })
            .collect(),
        free: FreeSummary {
            positions: initial.free.position_box_m.is_some(),
            stiffness: initial.free.stiffness.is_some(),
            dissipation: initial.free.dissipation.is_some(),
        },
    };
    let path = dir.join("contact_parameters.json");
    write_atomic(&path, to_json(&contact).as_bytes())?;
    files.push(path);
    let path = dir.join(format!("{name}_calibrated.osim"));
    let text = std::fs::read_to_string(&exp.model_path).map_err(|e| TrackingError::Output {
        path: exp.model_path.clone(),
        message: format!("cannot re-read the model to update it: {e}"),
    })?;
    let updated =
        osim_update::update_contact(&text, &contact).map_err(|message| TrackingError::Output {
            path: path.clone(),
            message,
        })?;
    write_atomic(&path, updated.as_bytes())?;
    files.push(path);

    // Plots.
    let mut figures = Vec::new();
    if let Some(k) = stance {
        let bw = exp.body_weight_n;
        let panels: Vec<(String, Vec<Series>)> =
            ["anterior-posterior", "vertical", "medio-lateral"]
                .iter()
                .enumerate()
                .map(|(a, label)| {
                    (
                        format!("{label} GRF (BW)"),
                        vec![
                            Series::solid(
                                "experimental",
                                &s.time,
                                exp_grf.iter().map(|g| g[a] / bw).collect(),
                            ),
                            Series::dashed(
                                "simulated",
                                &s.time,
                                wrenches.iter().map(|w| w[k].0[a] / bw).collect(),
                            ),
                        ],
                    )
                })
                .collect();
        figures.push((
            "grf",
            Figure::new("Ground reaction forces", panels).with_min_spans(|_| 0.1),
        ));
    }
    let joint_panels: Vec<(String, Vec<Series>)> = (0..nq)
        .filter(|&i| !exp.is_pelvis_coordinate(i))
        .map(|i| {
            (
                format!("{} (deg)", coords[i]),
                vec![
                    Series::solid(
                        "experimental",
                        &s.time,
                        exp_q.iter().map(|r| r[i] * deg).collect(),
                    ),
                    Series::dashed(
                        "simulated",
                        &s.time,
                        s.q.iter().map(|r| r[i] * deg).collect(),
                    ),
                ],
            )
        })
        .collect();
    figures.push((
        "joint_angles",
        Figure::new("Joint angles", joint_panels).with_min_spans(|_| 2.0),
    ));
    let torque_panels: Vec<(String, Vec<Series>)> = (0..nq)
        .map(|i| {
            let unit = if is_rotational(model, i) { "N·m" } else { "N" };
            (
                format!("{} ({unit})", tau_labels[i]),
                vec![Series::dashed(
                    "simulated",
                    &s.tau_time,
                    s.tau.iter().map(|r| r[i]).collect(),
                )],
            )
        })
        .collect();
    figures.push((
        "torques",
        Figure::new("Joint torques and pelvis residuals", torque_panels).with_min_spans(|t| {
            if t.ends_with("(N)") {
                5.0
            } else {
                2.0
            }
        }),
    ));
    // The stance foot's contact, where the measured vertical force exceeds the threshold.
    let stance_spans = stance.map_or(Vec::new(), |_| {
        let fy: Vec<f64> = exp_grf.iter().map(|g| g[1]).collect();
        spans_above("stance", &s.time, &fy, study.window.threshold_n)
    });
    for (stem, fig) in figures {
        let fig = fig.with_spans(stance_spans.clone());
        files.extend(write_figure(&fig, &dir.join(stem))?);
    }

    // The same series for the interactive plots of report.html.
    let mut groups = Vec::new();
    let experimental = |values: Vec<f64>| Line {
        label: "experimental".into(),
        kind: LineKind::Experimental,
        values,
    };
    let simulated = |values: Vec<f64>| Line {
        label: "simulated".into(),
        kind: LineKind::Simulated,
        values,
    };
    let coordinate_panel = |i: usize| {
        let (unit, scale, min_span) = if is_rotational(model, i) {
            ("deg", deg, 2.0)
        } else {
            ("m", 1.0, 0.02)
        };
        Panel {
            title: coords[i].to_string(),
            unit: unit.into(),
            min_span,
            time: s.time.clone(),
            lines: vec![
                experimental(exp_q.iter().map(|r| r[i] * scale).collect()),
                simulated(s.q.iter().map(|r| r[i] * scale).collect()),
            ],
        }
    };
    let pelvis = |i: &usize| exp.is_pelvis_coordinate(*i);
    groups.push(PlotGroup {
        id: "joint-angles".into(),
        title: "Joint angles".into(),
        panels: (0..nq)
            .filter(|i| !pelvis(i))
            .map(coordinate_panel)
            .collect(),
    });
    if let Some(k) = stance {
        let bw = exp.body_weight_n;
        groups.push(PlotGroup {
            id: "grf".into(),
            title: format!(
                "Ground reaction forces, {} foot",
                foot_word(exp.stance_foot)
            ),
            panels: ["anterior–posterior", "vertical", "medio-lateral"]
                .iter()
                .enumerate()
                .map(|(a, label)| Panel {
                    title: format!("{label} GRF"),
                    unit: "BW".into(),
                    min_span: 0.1,
                    time: s.time.clone(),
                    lines: vec![
                        experimental(exp_grf.iter().map(|g| g[a] / bw).collect()),
                        simulated(wrenches.iter().map(|w| w[k].0[a] / bw).collect()),
                    ],
                })
                .collect(),
        });
    }
    groups.push(PlotGroup {
        id: "pelvis".into(),
        title: "Pelvis (ground-to-pelvis coordinates)".into(),
        panels: (0..nq).filter(pelvis).map(coordinate_panel).collect(),
    });
    groups.push(PlotGroup {
        id: "torques".into(),
        title: "Joint torques and pelvis residuals".into(),
        panels: (0..nq)
            .map(|i| {
                let (unit, min_span) = if is_rotational(model, i) {
                    ("N·m", 2.0)
                } else {
                    ("N", 5.0)
                };
                Panel {
                    title: tau_labels[i].clone(),
                    unit: unit.into(),
                    min_span,
                    time: s.tau_time.clone(),
                    lines: vec![simulated(s.tau.iter().map(|r| r[i]).collect())],
                }
            })
            .collect(),
    });

    // The convergence history.
    let path = dir.join("convergence.csv");
    write_atomic(&path, convergence_csv(history).as_bytes())?;
    files.push(path);

    // Solver figures and the summary.
    let solver = SolverSummary::of(
        solution,
        n_variables,
        exp.node_times.len(),
        match study.transcription.dynamics {
            DynamicsForm::Implicit => "implicit",
            DynamicsForm::Explicit => "explicit",
        },
    );
    let ocp_dir = dir.join("ocp");
    files.extend(
        solution
            .write(&ocp_dir, name)
            .map_err(|e| TrackingError::Output {
                path: ocp_dir.clone(),
                message: e.to_string(),
            })?,
    );
    #[derive(Serialize)]
    struct Summary<'a> {
        study: &'a str,
        rmse: &'a RmseTable,
        rmse_table1_2018: &'a RmseTable,
        residuals: &'a Residuals,
        solver: &'a SolverSummary,
        contact: &'a CalibratedContact,
        window_s: [f64; 2],
        stance_foot: &'a str,
        body_weight_n: f64,
        files: Vec<String>,
    }
    let path = dir.join("summary.json");
    let summary = Summary {
        study: name,
        rmse: &rmse,
        rmse_table1_2018: &RmseTable::ABSTRACT_2018,
        residuals: &residuals,
        solver: &solver,
        contact: &contact,
        window_s: [exp.window.0, exp.window.1],
        stance_foot: foot_word(exp.stance_foot),
        body_weight_n: exp.body_weight_n,
        files: files
            .iter()
            .filter_map(|p| p.strip_prefix(dir).ok().map(|p| p.display().to_string()))
            .collect(),
    };
    write_atomic(&path, to_json(&summary).as_bytes())?;
    files.push(path);

    let path = dir.join("report.html");
    files.push(path.clone());
    let mut report = ReportData {
        title: format!("sprintsim tracking: {name}"),
        subtitle: format!(
            "{} stance {:.4}–{:.4} s, {} nodes, {} dynamics, body weight {:.1} N; study `{}`",
            foot_word(exp.stance_foot),
            exp.window.0,
            exp.window.1,
            exp.node_times.len(),
            solver.dynamics,
            exp.body_weight_n,
            study
                .source
                .file_name()
                .map(|f| f.to_string_lossy().to_string())
                .unwrap_or_default()
        ),
        rmse: Some(rmse),
        reference: RmseTable::ABSTRACT_2018,
        residuals: Some(residuals.clone()),
        solver: solver.clone(),
        convergence: history.to_vec(),
        groups,
        stances: stance_spans,
        animation: Some(
            html_report::Animation::from_motion(model, &s.time, &s.q, exp.contact.floor_height_m)
                .with_forces(
                    force_tracks(
                        &exp.feet
                            .iter()
                            .map(|foot| format!("{foot:?} foot"))
                            .collect::<Vec<_>>(),
                        &wrenches,
                        study.window.threshold_n,
                    ),
                    exp.body_weight_n,
                ),
        ),
        sections: vec![contact_section(&contact)],
        files: Vec::new(),
    };
    report.index_files(&files, dir, name);
    write_atomic(&path, html_report::render(&report).as_bytes())?;
    Ok(TrackingOutcome {
        converged: solver.converged,
        rmse,
        residuals,
        solver,
        contact,
        window: exp.window,
        files,
        rmse_text,
        report,
    })
}

/// `convergence.csv`: one row per IPOPT iteration.
pub fn convergence_csv(history: &[IterationInfo]) -> String {
    let mut out = String::from(
        "iteration,objective,primal_infeasibility,dual_infeasibility,mu,restoration,elapsed_s\n",
    );
    for i in history {
        out.push_str(&format!(
            "{},{:e},{:e},{:e},{:e},{},{}\n",
            i.iteration,
            i.objective,
            i.primal_infeasibility,
            i.dual_infeasibility,
            i.mu,
            u8::from(i.restoration),
            i.elapsed_s
        ));
    }
    out
}

/// The calibrated contact as a table of `report.html`.
fn contact_section(c: &CalibratedContact) -> html_report::Section {
    let free = |b: bool| if b { "calibrated" } else { "fixed" };
    let mut rows = vec![
        (
            "stiffness (N/m)".to_string(),
            format!(
                "{:.4e} → {:.4e} ({})",
                c.initial_stiffness,
                c.stiffness,
                free(c.free.stiffness)
            ),
        ),
        (
            "dissipation (s/m)".to_string(),
            format!(
                "{:.4} → {:.4} ({})",
                c.initial_dissipation,
                c.dissipation,
                free(c.free.dissipation)
            ),
        ),
        (
            "floor height (m)".to_string(),
            format!("{:.4}", c.floor_height_m),
        ),
    ];
    for sp in &c.spheres {
        let moved = (0..3)
            .map(|k| (sp.location[k] - sp.initial_location[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        rows.push((
            format!("{} on {} (r = {:.4} m)", sp.name, sp.body, sp.radius),
            format!(
                "centre [{:.4}, {:.4}, {:.4}] m, moved {:.2} mm ({})",
                sp.location[0],
                sp.location[1],
                sp.location[2],
                1e3 * moved,
                free(c.free.positions)
            ),
        ));
    }
    html_report::Section {
        title: "Calibrated contact (initial → calibrated)".into(),
        rows,
    }
}

/// The residuals of the ground-to-pelvis coordinates' torques, scaled by the experiment's
/// [`Experiment::residual_scale`] (computed once, by the problem).
fn pelvis_residuals(exp: &Experiment, s: &Solved, scale: ResidualScale) -> Residuals {
    let model = &exp.model;
    let labels: Vec<(usize, &str, bool)> = exp
        .pelvis_coordinates()
        .into_iter()
        .map(|i| {
            (
                i,
                model.coordinates[i].name.as_str(),
                is_rotational(model, i),
            )
        })
        .collect();
    Residuals::new(&labels, &s.tau_time, &s.tau, scale)
}

fn to_json<T: Serialize>(value: &T) -> String {
    serde_json::to_string_pretty(value).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

/// The solution as an OpenSim Moco trajectory named `name`, as `MocoTrajectory::write` lays it
/// out and `MocoTrajectory(const std::string& filepath)` reads it: the `num_*` header keys, then
/// `time`, the states, the controls and the parameters (a parameter's value on the first
/// row, NaN below, as `MocoTrajectory::convertToTable` writes them). Controls are sampled at
/// the state times (the row in effect for LGR, whose controls lie at other points). Written by
/// [`osim::table::write_sto`] (its `version=1` header, which Moco reads).
///
/// `states` names the columns of `solution.states` in order; `controls` and `derivatives`
/// are (column of `solution.controls`, Moco name) pairs (derivatives: the accelerations of
/// implicit dynamics, `…/accel`).
pub fn moco_trajectory(
    name: &str,
    state_labels: &[String],
    controls: &[(usize, String)],
    derivatives: &[(usize, String)],
    solution: &Solution,
) -> osim::table::Table {
    let st = &solution.states;
    let ct = &solution.controls;
    let control_columns: Vec<&(usize, String)> = controls.iter().chain(derivatives).collect();
    let column_labels = state_labels
        .iter()
        .chain(control_columns.iter().map(|(_, n)| n))
        .chain(solution.parameters.iter().map(|(n, _)| n))
        .cloned()
        .collect();
    let data = st
        .time
        .iter()
        .zip(&st.data)
        .enumerate()
        .map(|(r, (&t, x))| {
            let cr = crate::moco_trajectory::control_row(ct, t);
            let states = x.iter().take(state_labels.len()).copied();
            let controls = control_columns
                .iter()
                .map(|(k, _)| cr.map_or(f64::NAN, |row| ct.data[row][*k]));
            let parameters = solution
                .parameters
                .iter()
                .map(|(_, v)| if r == 0 { *v } else { f64::NAN });
            states.chain(controls).chain(parameters).collect()
        })
        .collect();
    osim::table::Table {
        name: name.to_string(),
        column_labels,
        time: st.time.clone(),
        data,
        in_degrees: Some(false),
        metadata: crate::moco_trajectory::moco_header(
            controls.len(),
            derivatives.len(),
            solution.parameters.len(),
            state_labels.len(),
        ),
    }
}

/// An ExternalLoads file for the GRF table `datafile` (relative to the XML's folder): one
/// `ExternalForce` per foot, `(name, body, column prefix)`, with OpenSim's
/// `ground_force_v*`/`ground_force_p*`/`ground_torque_*` identifiers, force and point in
/// ground.
pub fn external_loads_xml(datafile: &str, feet: &[(String, String, String)]) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<OpenSimDocument Version=\"40000\">\n\t<ExternalLoads name=\"externalloads\">\n\t\t<objects>\n",
    );
    for (name, body, prefix) in feet {
        let _ = write!(
            s,
            "\t\t\t<ExternalForce name=\"{name}\">\n\t\t\t\t<isDisabled>false</isDisabled>\n\t\t\t\t<applied_to_body>{body}</applied_to_body>\n\t\t\t\t<force_expressed_in_body>ground</force_expressed_in_body>\n\t\t\t\t<point_expressed_in_body>ground</point_expressed_in_body>\n\t\t\t\t<force_identifier>{prefix}ground_force_v</force_identifier>\n\t\t\t\t<point_identifier>{prefix}ground_force_p</point_identifier>\n\t\t\t\t<torque_identifier>{prefix}ground_torque_</torque_identifier>\n\t\t\t\t<data_source_name>Unassigned</data_source_name>\n\t\t\t</ExternalForce>\n"
        );
    }
    let _ = write!(
        s,
        "\t\t</objects>\n\t\t<groups />\n\t\t<datafile>{datafile}</datafile>\n\t\t<external_loads_model_kinematics_file />\n\t\t<lowpass_cutoff_frequency_for_load_kinematics>-1</lowpass_cutoff_frequency_for_load_kinematics>\n\t</ExternalLoads>\n</OpenSimDocument>\n"
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use osim::table::{parse_sto, TableReadSettings};

    fn table(labels: &[&str], time: &[f64], rows: Vec<Vec<f64>>) -> ocp::Table {
        ocp::Table {
            column_labels: labels.iter().map(|l| l.to_string()).collect(),
            time: time.to_vec(),
            data: rows,
            ..ocp::Table::default()
        }
    }

    /// Two nodes, one coordinate, a torque, an acceleration and a GRF control, two parameters.
    fn solution() -> Solution {
        let time = [0.0, 0.1];
        Solution {
            status: ocp::SolveStatus::Solved,
            partial: false,
            iterations: 1,
            objective: 0.5,
            objective_terms: Vec::new(),
            final_time: 0.1,
            states: table(&["q", "u"], &time, vec![vec![0.1, 1.0], vec![0.2, 2.0]]),
            controls: table(
                &["knee_moment", "knee_accel", "grf_r_y"],
                &time,
                vec![vec![10.0, -1.0, 700.0], vec![20.0, -2.0, 800.0]],
            ),
            state_derivatives: None,
            parameters: vec![("stiffness".into(), 1e6), ("dissipation".into(), 0.08)],
            defect_multipliers: table(&[], &[], Vec::new()),
            residual_multipliers: None,
            path_multipliers: None,
            boundary_multipliers: Vec::new(),
            timing: ocp::SolveTiming::default(),
            non_finite: None,
            largest_violations: Vec::new(),
            exact_hessian_from: None,
        }
    }

    /// The layout `MocoTrajectory(filepath)` reads: the header counts add up to the columns,
    /// which come as states, controls, derivatives, parameters; a parameter's value is on the
    /// first row only (NaN below, as Moco writes them); controls are picked by column.
    #[test]
    fn moco_trajectory_has_moco_header_counts_and_column_order() {
        let states = vec![
            "/jointset/knee/knee_angle/value".to_string(),
            "/jointset/knee/knee_angle/speed".to_string(),
        ];
        let trajectory = moco_trajectory(
            "s_solution",
            &states,
            &[(0, "/forceset/knee_moment".into())],
            &[(1, "/jointset/knee/knee_angle/accel".into())],
            &solution(),
        );
        let text = osim::table::format_sto(&trajectory).unwrap();
        let nan_ok = TableReadSettings {
            allow_non_finite: true,
        };
        let t = parse_sto(&text, Path::new("solution.sto"), &nan_ok).unwrap();
        let count = |key: &str| -> usize { t.metadata_value(key).unwrap().parse().unwrap() };
        assert_eq!(
            (
                count("num_states"),
                count("num_controls"),
                count("num_derivatives"),
                count("num_parameters"),
                count("num_multipliers"),
                count("num_slacks")
            ),
            (2, 1, 1, 2, 0, 0)
        );
        assert_eq!(t.in_degrees, Some(false));
        assert_eq!(
            t.column_labels,
            [
                "/jointset/knee/knee_angle/value",
                "/jointset/knee/knee_angle/speed",
                "/forceset/knee_moment",
                "/jointset/knee/knee_angle/accel",
                "stiffness",
                "dissipation"
            ]
        );
        assert_eq!(t.time, [0.0, 0.1]);
        assert_eq!(t.data[1][..4], [0.2, 2.0, 20.0, -2.0]);
        assert_eq!(t.data[0][4..], [1e6, 0.08]);
        assert!(t.data[1][4].is_nan() && t.data[1][5].is_nan());
    }

    /// The external loads file read back by the project's OpenSim reader binds each foot's
    /// force, point and torque to the GRF table's columns.
    #[test]
    fn external_loads_bind_each_foot_to_its_grf_columns() {
        let dir =
            std::env::temp_dir().join(format!("sprint_external_loads_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut labels = Vec::new();
        for prefix in ["", "1_"] {
            for kind in ["ground_force_v", "ground_force_p", "ground_torque_"] {
                for axis in ["x", "y", "z"] {
                    labels.push(format!("{prefix}{kind}{axis}"));
                }
            }
        }
        let row: Vec<f64> = (0..18).map(|k| k as f64).collect();
        let grf = osim::table::Table {
            name: "grf".into(),
            column_labels: labels,
            time: vec![0.0, 1.0],
            data: vec![row.clone(), row],
            in_degrees: Some(false),
            metadata: Vec::new(),
        };
        osim::table::write_sto(&dir.join("s_grf.mot"), &grf).unwrap();
        let xml = external_loads_xml(
            "s_grf.mot",
            &[
                ("right".into(), "calcn_r".into(), String::new()),
                ("left".into(), "calcn_l".into(), "1_".into()),
            ],
        );
        let path = dir.join("s_grf_external_loads.xml");
        std::fs::write(&path, xml).unwrap();
        let loads = osim::external_loads::read_external_loads(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(loads.forces.len(), 2);
        let left = loads.force("left").unwrap();
        assert_eq!(left.spec.applied_to_body, "calcn_l");
        assert_eq!(left.spec.force_identifier, "1_ground_force_v");
        // The left foot's columns are the second nine of the table (values 9 to 17).
        assert_eq!(left.force_columns, Some([9, 10, 11]));
        assert_eq!(left.point_columns, Some([12, 13, 14]));
        assert_eq!(left.torque_columns, Some([15, 16, 17]));
        let sample = left.evaluate(0.5);
        assert_eq!(sample.force, Some([9.0, 10.0, 11.0]));
        let right = loads.force("right").unwrap().evaluate(0.5);
        assert_eq!(right.torque, Some([6.0, 7.0, 8.0]));
    }
}
