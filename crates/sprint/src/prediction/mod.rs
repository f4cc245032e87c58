//! The 2022 paper's predictive simulations ("Predictive simulations" in its Methods, eq. 5–12):
//! from a finished muscle-driven tracking run, the same model and bounds, with the chosen net
//! flexion–extension moments (ankle, knee, hip, both sides) left free, the others tracked to
//! the tracking solution's, and the duration minimised.
//!
//! - Eq. 5: the initial q and v equal the tracking solution's (fixed initial bounds).
//! - Eq. 6: the final `pelvis_tx` equals the tracking solution's.
//! - Eq. 7: the final relative joint angles (every coordinate but the pelvis's six) within
//!   ± `final_state.joint_angle_tolerance_deg` of the tracking solution's.
//! - Free final time: the duration in [`final_time.min_fraction`, 1] × the tracking's.
//! - Eq. 8–12: W1 t_f + W2 Σ w^τ ∫((τ_Track − τ_Pred) / (2 % range τ_Track))² + effort and
//!   control terms as in the tracking (eq. 11–12, the same normalisations). The 31 moments of
//!   eq. 10 are every coordinate but the pelvis's; w^τ = 0 at the free ones (they are not
//!   terms of the goal). The tracking solution's moments are compared mesh point by mesh point
//!   (normalised time, [`msk::ReferenceClock::Normalised`]), as a transcription with the same
//!   mesh and a free final time does.
//! - Guess: the tracking solution; bounds: the tracking's (the data's ranges widened).

pub mod config;
pub mod study;

pub use config::PredictionStudy;

use crate::muscle_tracking::{
    acceleration_normalisations, add_effort_and_control_goals, build_model, controls_at_nodes,
    data_bounds, ipopt_settings, net_moment_labels, ocp_settings, read_saved_run, ModelParts,
    MuscleTrackingStudy,
};
use crate::outcomes::{FootSeries, Outcomes, Trajectory};
use crate::study::apply_ipopt_options;
use crate::tracking::experiment::is_rotational;
use crate::tracking::{solve_study, SolveSetup, SolverSummary, StudyProgress, TrackingError};
use msk::goals::{final_time, net_moment_tracking, TrackedMoment};
use msk::{MskProblem, Reference, ReferenceClock};
use ocp::{Bounds, FinalTime, OcpError, OcpSettings};
use osim::table::Table;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// A joint whose flexion–extension moments (both sides) a prediction leaves free.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FreeJoint {
    Ankle,
    Knee,
    Hip,
}

impl FreeJoint {
    pub const ALL: [FreeJoint; 3] = [FreeJoint::Ankle, FreeJoint::Knee, FreeJoint::Hip];

    /// The coordinates whose net moments it frees.
    pub fn coordinates(self) -> [&'static str; 2] {
        match self {
            FreeJoint::Ankle => ["ankle_angle_r", "ankle_angle_l"],
            FreeJoint::Knee => ["knee_angle_r", "knee_angle_l"],
            FreeJoint::Hip => ["hip_flexion_r", "hip_flexion_l"],
        }
    }

    /// The name `--free` reads: `ankle`, `knee`, `hip`.
    pub fn name(self) -> &'static str {
        match self {
            FreeJoint::Ankle => "ankle",
            FreeJoint::Knee => "knee",
            FreeJoint::Hip => "hip",
        }
    }

    fn letter(self) -> &'static str {
        match self {
            FreeJoint::Ankle => "A",
            FreeJoint::Knee => "K",
            FreeJoint::Hip => "H",
        }
    }

    /// `ankle,knee` or `a,k` (any order, any case) → sorted, without repeats.
    pub fn parse_list(text: &str) -> Result<Vec<FreeJoint>, String> {
        let mut out = Vec::new();
        for word in text
            .split([',', '-'])
            .map(str::trim)
            .filter(|w| !w.is_empty())
        {
            let j = match word.to_ascii_lowercase().as_str() {
                "a" | "ankle" => FreeJoint::Ankle,
                "k" | "knee" => FreeJoint::Knee,
                "h" | "hip" => FreeJoint::Hip,
                other => {
                    return Err(format!(
                        "`{other}` is not a joint that can be left free (ankle, knee, hip)"
                    ))
                }
            };
            if !out.contains(&j) {
                out.push(j);
            }
        }
        if out.is_empty() {
            return Err("name at least one joint to leave free (ankle, knee, hip)".into());
        }
        out.sort();
        Ok(out)
    }

    /// The paper's label: `A-free`, `K-H-free`, `A-K-H-free`.
    pub fn label(set: &[FreeJoint]) -> String {
        let letters: Vec<&str> = set.iter().map(|j| j.letter()).collect();
        format!("{}-free", letters.join("-"))
    }
}

/// The residuals of eq. 5–7 and the duration bounds at the solution.
#[derive(Clone, Debug, Default, Serialize)]
pub struct BoundaryCheck {
    /// max |x(0) − x_Track(0)| over q and v (rad, m, rad/s, m/s).
    pub initial_state_max_error: f64,
    /// |pelvis_tx(end) − pelvis_tx_Track(end)| (m).
    pub final_pelvis_tx_error_m: f64,
    /// max |q_j(end) − q_j,Track(end)| over the relative joint angles (degrees).
    pub final_joint_angle_max_deviation_deg: f64,
    pub duration_bounds_s: [f64; 2],
}

/// What `predict` returns and writes to `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct PredictionOutcome {
    pub name: String,
    pub label: String,
    pub free: Vec<FreeJoint>,
    pub free_moments: Vec<String>,
    pub converged: bool,
    pub outcomes: Outcomes,
    pub tracking_outcomes: Outcomes,
    pub boundary: BoundaryCheck,
    /// Each tracked moment's weighted tracking term (the free moments have none: 0).
    pub moment_tracking: BTreeMap<String, f64>,
    pub constraint_violation: BTreeMap<String, f64>,
    pub solver: SolverSummary,
    #[serde(skip)]
    pub files: Vec<PathBuf>,
}

fn input_err(file: &Path, message: impl Into<String>) -> TrackingError {
    TrackingError::Input {
        file: file.to_path_buf(),
        message: message.into(),
    }
}

/// The outcome measures of rows (x, u) at `time` of problem `p`.
fn outcomes_of(
    p: &MskProblem,
    time: &[f64],
    x: &[Vec<f64>],
    u: &[Vec<f64>],
    threshold_n: f64,
) -> Result<Outcomes, TrackingError> {
    let l = &p.layout;
    let model = &p.model.multibody;
    let q: Vec<Vec<f64>> = x.iter().map(|r| l.q.of(r).to_vec()).collect();
    let v: Vec<Vec<f64>> = x.iter().map(|r| l.v.of(r).to_vec()).collect();
    let tau: Vec<Vec<f64>> = x.iter().zip(u).map(|(x, u)| p.net_moments(x, u)).collect();
    let contact: Vec<Vec<[f64; 3]>> = x.iter().map(|r| p.contact_forces(r, &[])).collect();
    let feet = p
        .model
        .contact
        .as_ref()
        .map_or(Vec::new(), |c| c.feet.clone());
    let grf: Vec<Vec<[f64; 3]>> = (0..feet.len())
        .map(|f| contact.iter().map(|c| c[f]).collect())
        .collect();
    let mut series = Vec::new();
    for (f, foot) in feet.iter().enumerate() {
        let calcaneus = model.body_id(&format!("calcn_{foot}")).ok_or_else(|| {
            TrackingError::Problem(OcpError::BadProblem(format!(
                "the model has no body `calcn_{foot}`"
            )))
        })?;
        series.push(FootSeries {
            name: foot.clone(),
            calcaneus,
            grf: &grf[f],
        });
    }
    let trajectory = Trajectory {
        time,
        q: &q,
        v: &v,
        feet: series,
        net_moments: &tau,
        stance_threshold_n: threshold_n,
    };
    Outcomes::compute(model, &trajectory)
        .map_err(|e| TrackingError::Problem(OcpError::BadProblem(e.to_string())))
}

/// One prediction from the run of `tracking` (the study `study.tracking` names, read by
/// [`PredictionStudy::tracking_study`]) in `tracking_dir`, written to `output_dir`. The guess
/// is the tracking solution, or with `guess_dir` the solution an earlier run of the same
/// prediction wrote there (a converged one, or the best iterate of a stopped one), so a solve
/// can go on where another stopped, e.g. with other IPOPT options or the exact Hessian. Eq. 5–7
/// and the moment targets still come from the tracking run.
#[allow(clippy::too_many_arguments)]
pub fn run_prediction(
    study: &PredictionStudy,
    tracking: &MuscleTrackingStudy,
    tracking_dir: &Path,
    free: &[FreeJoint],
    guess_dir: Option<&Path>,
    output_dir: &Path,
    progress: &mut dyn StudyProgress,
    stop: Option<&AtomicBool>,
) -> Result<PredictionOutcome, TrackingError> {
    for file in ["states.sto", "controls.sto"] {
        let path = tracking_dir.join(format!("{}_{file}", tracking.name));
        if !path.is_file() {
            return Err(input_err(
                &path,
                "does not exist (give --tracking the output folder of a finished `sprintsim track` run of the tracking study)",
            ));
        }
    }
    let mut tracking = tracking.clone();
    let polynomials = tracking_dir.join(format!("{}_polynomials.json", tracking.name));
    if polynomials.is_file() {
        tracking.muscles.polynomials = Some(polynomials);
    }
    let ModelParts { exp, model, .. } = build_model(&tracking, progress)?;
    let (t0, t1) = exp.window;
    let duration = t1 - t0;
    let msk_err = |e: msk::MskError| TrackingError::Problem(OcpError::BadProblem(e.to_string()));
    let label = FreeJoint::label(free);
    let free_coordinates: Vec<&str> = free.iter().flat_map(|j| j.coordinates()).collect();
    let coordinates: Vec<String> = exp
        .model
        .coordinates
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let pelvis = exp.pelvis_coordinates();

    // The problem without goals first: the tracking run is read in its variable order.
    let min_duration = study.final_time.min_fraction * duration;
    let final_time = FinalTime::Free {
        bounds: Bounds::new(t0 + min_duration, t1),
        guess: t1,
    };
    let mut rules = data_bounds(&tracking, &exp);
    let placeholder = Reference::new(vec![0.0, 1.0]).map_err(msk_err)?;
    let probe =
        MskProblem::new(model.clone(), placeholder, t0, final_time, &rules).map_err(msk_err)?;
    let run = read_saved_run(tracking_dir, &tracking.name, &probe)?;
    let l = probe.layout.clone();
    let (x0, xf) = (&run.x[0], &run.x[run.x.len() - 1]);
    if (run.time[0] - t0).abs() > 1e-6 || (run.time[run.time.len() - 1] - t1).abs() > 1e-6 {
        return Err(input_err(
            tracking_dir,
            format!(
                "holds a solution over {:.4}–{:.4} s, not the study's window {t0:.4}–{t1:.4} s",
                run.time[0],
                run.time[run.time.len() - 1]
            ),
        ));
    }
    // Eq. 5–7.
    let tol = study.final_state.joint_angle_tolerance_deg.to_radians();
    for (c, name) in coordinates.iter().enumerate() {
        rules.set(&format!("initial:{name}"), Bounds::fixed(l.q.of(x0)[c]));
        rules.set(&format!("initial:{name}_u"), Bounds::fixed(l.v.of(x0)[c]));
        let end = l.q.of(xf)[c];
        if name == "pelvis_tx" {
            rules.set(&format!("final:{name}"), Bounds::fixed(end));
        } else if !pelvis.contains(&c) {
            rules.set(&format!("final:{name}"), Bounds::new(end - tol, end + tol));
        }
    }

    // The tracking solution's moments at its nodes, on the normalised clock.
    let tau_track: Vec<Vec<f64>> = run
        .x
        .iter()
        .zip(&run.u)
        .map(|(x, u)| probe.net_moments(x, u))
        .collect();
    let norm_times: Vec<f64> = run.time.iter().map(|t| (t - t0) / duration).collect();
    let mut reference = Reference::new(norm_times.clone()).map_err(msk_err)?;
    let mut tracked = Vec::new();
    let mut free_moments = Vec::new();
    for (c, name) in coordinates.iter().enumerate() {
        if pelvis.contains(&c) {
            continue;
        }
        let column = format!("{name}_moment");
        if free_coordinates.contains(&name.as_str()) {
            free_moments.push(column);
            continue;
        }
        let values: Vec<f64> = tau_track.iter().map(|r| r[c]).collect();
        reference.add_column(&column, &values).map_err(msk_err)?;
        let (lo, hi) = values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        tracked.push(TrackedMoment {
            coordinate: c,
            name: column.clone(),
            column,
            normalisation: (study.normalisation.moment_range_fraction * (hi - lo)).max(1e-3),
        });
    }
    let mut p = MskProblem::new(model, reference, t0, final_time, &rules).map_err(msk_err)?;
    p.reference_clock = ReferenceClock::Normalised;
    let w = &study.weights;
    p.add_goal(final_time_goal(w.time)).map_err(msk_err)?;
    let moments =
        net_moment_tracking("moments", w.moments, &p.reference, &tracked).map_err(msk_err)?;
    p.add_goal(moments).map_err(msk_err)?;
    let accel_norms = acceleration_normalisations(&tracking, &exp);
    add_effort_and_control_goals(&mut p, &w.control_weights(), &|k| accel_norms[k])?;

    // Guess: the tracking solution.
    let mut columns: Vec<(String, Vec<f64>)> = Vec::new();
    for (k, name) in p.state_names.iter().enumerate() {
        columns.push((name.clone(), run.x.iter().map(|r| r[k]).collect()));
    }
    for (k, name) in p.control_names.iter().enumerate() {
        columns.push((name.clone(), run.u.iter().map(|r| r[k]).collect()));
    }
    let guess = match guess_dir {
        None => {
            let mut guess = p.guess(run.time.clone(), columns);
            guess.final_time = Some(t1);
            guess
        }
        Some(dir) => {
            let earlier = read_saved_run(dir, &format!("{}_{label}", study.name), &p)?;
            let mut guess = earlier.guess(&p);
            guess.final_time = earlier.time.last().copied();
            guess
        }
    };

    let ocp_problem = p.ocp().map_err(TrackingError::Problem)?;
    let mut ipopt = ipopt_settings(&tracking);
    apply_ipopt_options(&mut ipopt, &study.ipopt);
    progress.status(
        "Predicting",
        &format!(
            "{label}: {} tracked moments, {} free ({}), duration in [{:.3}, {:.3}] s",
            tracked.len(),
            free_moments.len(),
            free_moments.join(", "),
            min_duration,
            duration
        ),
    );
    let setup = SolveSetup {
        settings: OcpSettings {
            hessian: study.hessian,
            limited_memory_iterations: 0,
            hand_over_infeasibility: 0.0,
            ..ocp_settings(&tracking)
        },
        ipopt,
        output_dir,
    };
    let (solution, history) = solve_study(&ocp_problem, &p, &guess, setup, progress, stop)?;
    if solution.states.column_labels != p.state_names
        || solution.controls.column_labels != p.control_names
    {
        return Err(TrackingError::Output {
            path: output_dir.to_path_buf(),
            message: "the solution's columns are not the problem's".into(),
        });
    }

    // Rows of the prediction at its nodes, each with its interval's control.
    let t_x = &solution.states.time;
    let t_u = &solution.controls.time;
    let xs = &solution.states.data;
    let us = controls_at_nodes(t_x, t_u, &solution.controls.data);
    let threshold = tracking.window.threshold_n;
    let outcomes = outcomes_of(&p, t_x, xs, &us, threshold)?;
    let tracking_outcomes = outcomes_of(&p, &run.time, &run.x, &run.u, threshold)?;
    let (px0, pxf) = (&xs[0], &xs[xs.len() - 1]);
    let mut boundary = BoundaryCheck {
        duration_bounds_s: [min_duration, duration],
        ..Default::default()
    };
    for (c, coordinate) in coordinates.iter().enumerate() {
        let e = (l.q.of(px0)[c] - l.q.of(x0)[c])
            .abs()
            .max((l.v.of(px0)[c] - l.v.of(x0)[c]).abs());
        boundary.initial_state_max_error = boundary.initial_state_max_error.max(e);
        let d = (l.q.of(pxf)[c] - l.q.of(xf)[c]).abs();
        if coordinate == "pelvis_tx" {
            boundary.final_pelvis_tx_error_m = d;
        } else if !pelvis.contains(&c) {
            boundary.final_joint_angle_max_deviation_deg = boundary
                .final_joint_angle_max_deviation_deg
                .max(d.to_degrees());
        }
    }
    let mut moment_tracking = BTreeMap::new();
    for column in &free_moments {
        moment_tracking.insert(column.clone(), 0.0);
    }
    for (term, value) in &solution.objective_terms {
        if let Some(m) = term.strip_prefix("moments/") {
            moment_tracking.insert(m.to_string(), *value);
        }
    }
    let mut constraint_violation: BTreeMap<String, f64> = BTreeMap::new();
    for (k, &t) in t_u.iter().enumerate() {
        let r = t_x
            .iter()
            .position(|&s| (s - t).abs() <= 1e-9 * (1.0 + t.abs()))
            .unwrap_or(0);
        for (g, v) in p.path_violations(t, &xs[r], &solution.controls.data[k], &[]) {
            let e = constraint_violation
                .entry(g.key().to_string())
                .or_insert(0.0);
            *e = e.max(v);
        }
    }
    let n_variables =
        ocp_problem.states.len() * t_x.len() + ocp_problem.controls.len() * t_u.len() + 1;
    let solver = SolverSummary::of(
        &solution,
        n_variables,
        t_x.len(),
        "implicit (2022 paper, Table 1), free final time",
    );
    let mut outcome = PredictionOutcome {
        name: study.name.clone(),
        label,
        free: free.to_vec(),
        free_moments,
        converged: !solution.partial,
        outcomes,
        tracking_outcomes,
        boundary,
        moment_tracking,
        constraint_violation,
        solver,
        files: Vec::new(),
    };
    let tau_track = tau_track_at(&tau_track, &norm_times, t_x);
    let rows = SolvedRows {
        solution: &solution,
        us: &us,
        tau_track: &tau_track,
        history: &history,
        threshold_n: threshold,
    };
    outcome.files = write_prediction(&p, &outcome, rows, output_dir)?;
    Ok(outcome)
}

fn final_time_goal(weight: f64) -> msk::Goal {
    final_time("time", weight)
}

/// The tracking solution's moments (at its nodes, `norm_times`) at the prediction's nodes: the
/// row of the same normalised time (the same mesh point).
fn tau_track_at(tau_track: &[Vec<f64>], norm_times: &[f64], t_x: &[f64]) -> Vec<Vec<f64>> {
    let (t0, tf) = (t_x[0], t_x[t_x.len() - 1]);
    t_x.iter()
        .map(|&t| {
            let tau = (t - t0) / (tf - t0);
            let k = norm_times
                .iter()
                .enumerate()
                .min_by(|a, b| (a.1 - tau).abs().total_cmp(&(b.1 - tau).abs()))
                .map_or(0, |(k, _)| k);
            tau_track[k].clone()
        })
        .collect()
}

/// A solved prediction's rows as its writers need them.
#[derive(Clone, Copy)]
struct SolvedRows<'a> {
    /// The solution (its state nodes' times and states are the rows' own).
    solution: &'a ocp::Solution,
    /// Each state node's interval control.
    us: &'a [Vec<f64>],
    /// The tracking solution's net moments at the same normalised times.
    tau_track: &'a [Vec<f64>],
    history: &'a [ocp::IterationInfo],
    /// Vertical force (N) above which a foot is in stance.
    threshold_n: f64,
}

fn write_prediction(
    p: &MskProblem,
    outcome: &PredictionOutcome,
    rows: SolvedRows<'_>,
    dir: &Path,
) -> Result<Vec<PathBuf>, TrackingError> {
    let (t_x, xs) = (&rows.solution.states.time, &rows.solution.states.data);
    let (us, tau_track, history) = (rows.us, rows.tau_track, rows.history);
    let model = &p.model.multibody;
    let l = &p.layout;
    let nq = model.nq();
    let name = format!("{}_{}", outcome.name, outcome.label);
    let mut files = Vec::new();
    let out_err = |path: &Path, message: String| TrackingError::Output {
        path: path.to_path_buf(),
        message,
    };
    let mut write = |file: String, labels: Vec<String>, rows: Vec<Vec<f64>>, deg: bool| {
        let path = dir.join(file);
        let table = Table {
            name: name.clone(),
            column_labels: labels,
            time: t_x.to_vec(),
            data: rows,
            in_degrees: Some(deg),
            metadata: Vec::new(),
        };
        osim::table::write_sto(&path, &table).map_err(|e| out_err(&path, e.to_string()))?;
        files.push(path);
        Ok::<(), TrackingError>(())
    };
    write(
        format!("{name}_states.sto"),
        p.state_names.clone(),
        xs.to_vec(),
        false,
    )?;
    write(
        format!("{name}_controls.sto"),
        p.control_names.clone(),
        us.to_vec(),
        false,
    )?;
    let coordinates: Vec<String> = model.coordinates.iter().map(|c| c.name.clone()).collect();
    write(
        format!("{name}_kinematics.mot"),
        coordinates.clone(),
        xs.iter()
            .map(|x| {
                (0..nq)
                    .map(|c| {
                        let v = l.q.of(x)[c];
                        if is_rotational(model, c) {
                            v.to_degrees()
                        } else {
                            v
                        }
                    })
                    .collect()
            })
            .collect(),
        true,
    )?;
    let labels = net_moment_labels(model, "tracking");
    write(
        format!("{name}_net_moments.sto"),
        labels,
        xs.iter()
            .zip(us)
            .zip(tau_track)
            .map(|((x, u), track)| {
                let tau = p.net_moments(x, u);
                (0..nq).flat_map(|c| [tau[c], track[c]]).collect()
            })
            .collect(),
        false,
    )?;
    let feet = p
        .model
        .contact
        .as_ref()
        .map_or(Vec::new(), |c| c.feet.clone());
    let grf_labels: Vec<String> = feet
        .iter()
        .flat_map(|f| ["x", "y", "z"].map(|a| format!("grf_{f}_{a}")))
        .collect();
    write(
        format!("{name}_grf.mot"),
        grf_labels,
        xs.iter()
            .map(|x| p.contact_forces(x, &[]).iter().flatten().copied().collect())
            .collect(),
        false,
    )?;
    let path = dir.join("convergence.csv");
    crate::output::write_atomic(&path, crate::tracking::convergence_csv(history).as_bytes())?;
    files.push(path);
    let path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(outcome).map_err(|e| out_err(&path, e.to_string()))?;
    crate::output::write_atomic(&path, json.as_bytes())?;
    files.push(path);
    let (opensim_files, wrenches) =
        crate::muscle_tracking::write_opensim_files(p, rows.solution, &name, dir)?;
    files.extend(opensim_files);
    let path = dir.join("report.html");
    files.push(path.clone());
    let mut report = report_data(p, outcome, rows, &wrenches);
    report.index_files(&files, dir, &name);
    crate::output::write_atomic(&path, crate::html_report::render(&report).as_bytes())?;
    Ok(files)
}

/// The page of one prediction: its solver figures and convergence, its kinematics and GRF,
/// its net moments against the tracking solution's (the targets of eq. 10), the stick figure
/// with the ground reactions, the outcomes beside the tracking's and the residuals of eq. 5–7.
fn report_data(
    p: &MskProblem,
    outcome: &PredictionOutcome,
    rows: SolvedRows<'_>,
    wrenches: &[Vec<crate::tracking::FootWrench>],
) -> crate::html_report::ReportData {
    let (t_x, xs) = (&rows.solution.states.time, &rows.solution.states.data);
    let (us, tau_track) = (rows.us, rows.tau_track);
    let (history, threshold_n) = (rows.history, rows.threshold_n);
    use crate::html_report::{Animation, Line, LineKind, Panel, PlotGroup, ReportData, Section};
    let model = &p.model.multibody;
    let l = &p.layout;
    let nq = model.nq();
    let line = |label: &str, kind: LineKind, values: Vec<f64>| Line {
        label: label.into(),
        kind,
        values,
    };
    let kinematics = (0..nq)
        .map(|c| {
            let (scale, unit, min_span) = if is_rotational(model, c) {
                (180.0 / std::f64::consts::PI, "deg", 2.0)
            } else {
                (1.0, "m", 0.02)
            };
            Panel {
                title: model.coordinates[c].name.clone(),
                unit: unit.into(),
                min_span,
                time: t_x.to_vec(),
                lines: vec![line(
                    "prediction",
                    LineKind::Simulated,
                    xs.iter().map(|x| l.q.of(x)[c] * scale).collect(),
                )],
            }
        })
        .collect();
    let feet = p
        .model
        .contact
        .as_ref()
        .map_or(Vec::new(), |c| c.feet.clone());
    let bw = model.total_mass() * model.gravity.norm();
    let mut grf = Vec::new();
    for (f, foot) in feet.iter().enumerate() {
        for (a, axis) in ["x", "y", "z"].iter().enumerate() {
            grf.push(Panel {
                title: format!("grf_{foot}_{axis}"),
                unit: "BW".into(),
                min_span: 0.1,
                time: t_x.to_vec(),
                lines: vec![line(
                    "prediction",
                    LineKind::Simulated,
                    wrenches.iter().map(|w| w[f].0[a] / bw).collect(),
                )],
            });
        }
    }
    let moments = (0..nq)
        .filter(|&c| {
            let key = format!("{}_moment", model.coordinates[c].name);
            outcome.moment_tracking.contains_key(&key) && !outcome.free_moments.contains(&key)
        })
        .map(|c| Panel {
            title: format!("{}_moment", model.coordinates[c].name),
            unit: if is_rotational(model, c) { "N·m" } else { "N" }.into(),
            min_span: 5.0,
            time: t_x.to_vec(),
            lines: vec![
                line(
                    "tracking solution",
                    LineKind::Experimental,
                    tau_track.iter().map(|t| t[c]).collect(),
                ),
                line(
                    "prediction",
                    LineKind::Simulated,
                    xs.iter()
                        .zip(us)
                        .map(|(x, u)| p.net_moments(x, u)[c])
                        .collect(),
                ),
            ],
        })
        .collect();
    let stances =
        crate::muscle_tracking::stance_spans(&feet, t_x, |f, k| wrenches[k][f].0[1], threshold_n);
    let q: Vec<Vec<f64>> = xs.iter().map(|x| l.q.of(x).to_vec()).collect();
    let floor = p
        .model
        .contact
        .as_ref()
        .and_then(|c| c.floor_heights_m.iter().copied().reduce(f64::min))
        .unwrap_or(0.0);
    let (o, t) = (&outcome.outcomes, &outcome.tracking_outcomes);
    let pair = |a: f64, b: f64, unit: &str| format!("{a:.4} {unit} (tracking {b:.4} {unit})");
    let b = &outcome.boundary;
    ReportData {
        title: format!("sprintsim prediction: {} ({})", outcome.label, outcome.name),
        subtitle: format!(
            "free net moments: {}; the other {} tracked to the tracking solution's (eq. 10); duration minimised within [{:.4}, {:.4}] s; {} state nodes",
            if outcome.free_moments.is_empty() {
                "none".to_string()
            } else {
                outcome.free_moments.join(", ")
            },
            outcome.moment_tracking.len() - outcome.free_moments.len(),
            b.duration_bounds_s[0],
            b.duration_bounds_s[1],
            t_x.len()
        ),
        rmse: None,
        reference: crate::report::RmseTable::ABSTRACT_2018,
        residuals: None,
        solver: outcome.solver.clone(),
        convergence: history.to_vec(),
        groups: vec![
            PlotGroup {
                id: "kinematics".into(),
                title: "Kinematics".into(),
                panels: kinematics,
            },
            PlotGroup {
                id: "grf".into(),
                title: "Ground reaction forces".into(),
                panels: grf,
            },
            PlotGroup {
                id: "moments".into(),
                title: "Net joint moments: the tracking solution's (targets) against the prediction's".into(),
                panels: moments,
            },
        ],
        stances,
        animation: Some(
            Animation::from_motion(model, t_x, &q, floor).with_forces(
                crate::tracking::force_tracks(&feet, wrenches, threshold_n),
                bw,
            ),
        ),
        sections: vec![
            Section {
                title: "Performance (Figure 3)".into(),
                rows: vec![
                    ("average horizontal external power".into(), pair(o.power_w, t.power_w, "W")),
                    (
                        "terminal CoM velocity".into(),
                        pair(o.terminal_com_velocity_m_s, t.terminal_com_velocity_m_s, "m/s"),
                    ),
                    ("duration".into(), pair(o.duration_s, t.duration_s, "s")),
                ],
            },
            Section {
                title: "Boundary conditions (eq. 5–7)".into(),
                rows: vec![
                    (
                        "initial state, largest difference from the tracking's".into(),
                        format!("{:.3e}", b.initial_state_max_error),
                    ),
                    (
                        "final pelvis_tx, difference from the tracking's".into(),
                        format!("{:.3e} m", b.final_pelvis_tx_error_m),
                    ),
                    (
                        "final joint angles, largest change (bound 10°)".into(),
                        format!("{:.2}°", b.final_joint_angle_max_deviation_deg),
                    ),
                ],
            },
            Section {
                title: "Constraint violation at interval starts (physical units)".into(),
                rows: outcome
                    .constraint_violation
                    .iter()
                    .map(|(k, v)| (k.clone(), format!("{v:.3e}")))
                    .collect(),
            },
        ],
        files: Vec::new(),
    }
}
