//! The whole 2022 study: the tracking, then the seven predictions from it (A, K, H, A-K, A-H,
//! K-H, A-K-H free), each in its own folder with its own `log.txt`, then the tables of the
//! paper's Figures 3–6 and 9 as CSV and `study_summary.json`.
//!
//! Resumable: a simulation whose folder holds a `summary.json` that says `"converged": true`
//! is read, not solved again. [`run_study`] solves the predictions one after another in this
//! process; `sprintsim study --jobs N` runs [`pending_predictions`] as N `sprintsim predict`
//! processes at a time (IPOPT's linear algebra, most of a solve, runs on one core) and then
//! [`finish_study`].

use super::{run_prediction, FreeJoint, PredictionStudy};
use crate::muscle_tracking::{run_muscle_tracking, MuscleTrackingStudy};
use crate::outcomes::Outcomes;
use crate::plot::{Figure, Series};
use crate::tracking::{SolverSummary, StudyProgress, TrackingError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// The seven predictions of the paper, in its order.
pub const PREDICTIONS: [&[FreeJoint]; 7] = [
    &[FreeJoint::Ankle],
    &[FreeJoint::Knee],
    &[FreeJoint::Hip],
    &[FreeJoint::Ankle, FreeJoint::Knee],
    &[FreeJoint::Ankle, FreeJoint::Hip],
    &[FreeJoint::Knee, FreeJoint::Hip],
    &[FreeJoint::Ankle, FreeJoint::Knee, FreeJoint::Hip],
];

/// One row of the study's tables: `T` (the tracking) or a prediction's label.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StudyRow {
    pub simulation: String,
    pub converged: bool,
    #[serde(flatten)]
    pub outcomes: Outcomes,
    pub solver: Option<SolverSummary>,
}

/// What a finished simulation's `summary.json` holds that the study reads back.
#[derive(Deserialize)]
struct FinishedPrediction {
    converged: bool,
    outcomes: Outcomes,
    tracking_outcomes: Outcomes,
    solver: SolverSummary,
}

fn finished(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["converged"].as_bool())
        .unwrap_or(false)
}

/// Progress into a simulation's `log.txt`, and on to the study's sink under its label.
struct Logged<'a> {
    label: String,
    log: std::fs::File,
    parent: &'a mut dyn StudyProgress,
}

impl StudyProgress for Logged<'_> {
    fn status(&mut self, stage: &str, message: &str) {
        let _ = writeln!(self.log, "{stage} {message}");
        self.parent
            .status(stage, &format!("[{}] {message}", self.label));
    }
    fn iteration(&mut self, info: &ocp::IterationInfo) {
        let _ = writeln!(
            self.log,
            "iter {} objective {:.6e} inf_pr {:.2e} inf_du {:.2e} mu {:.1e} {:.1} s",
            info.iteration,
            info.objective,
            info.primal_infeasibility,
            info.dual_infeasibility,
            info.mu,
            info.elapsed_s
        );
        self.parent.iteration(info);
    }
}

fn logged<'a>(
    dir: &Path,
    label: &str,
    parent: &'a mut dyn StudyProgress,
) -> Result<Logged<'a>, TrackingError> {
    std::fs::create_dir_all(dir).map_err(|e| TrackingError::Output {
        path: dir.to_path_buf(),
        message: e.to_string(),
    })?;
    let path = dir.join("log.txt");
    let log = std::fs::File::create(&path).map_err(|e| TrackingError::Output {
        path,
        message: e.to_string(),
    })?;
    Ok(Logged {
        label: label.into(),
        log,
        parent,
    })
}

/// The tracking and the seven predictions under `output_dir`, one after another in this
/// process, then the tables ([`finish_study`]). `tracking_run`: the output folder of a
/// finished `sprintsim track` run of the tracking study, used as it is; `None`: the tracking is
/// solved in `output_dir/tracking` unless a converged solution is there.
pub fn run_study(
    study: &PredictionStudy,
    tracking: &MuscleTrackingStudy,
    output_dir: &Path,
    tracking_run: Option<&Path>,
    progress: &mut dyn StudyProgress,
    stop: Option<&AtomicBool>,
) -> Result<Vec<StudyRow>, TrackingError> {
    let tracking_dir = solve_tracking(tracking, output_dir, tracking_run, progress, stop)?;
    for (free, label, dir) in pending_predictions(output_dir, progress) {
        if stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
            break;
        }
        let mut log = logged(&dir, &label, progress)?;
        run_prediction(
            study,
            tracking,
            &tracking_dir,
            free,
            None,
            &dir,
            &mut log,
            stop,
        )?;
    }
    finish_study(study, tracking, output_dir, &tracking_dir, progress)
}

/// The folder of the tracking run the predictions start from: `tracking_run` if given, else
/// `output_dir/tracking`, solved there first unless a converged solution is there.
pub fn solve_tracking(
    tracking: &MuscleTrackingStudy,
    output_dir: &Path,
    tracking_run: Option<&Path>,
    progress: &mut dyn StudyProgress,
    stop: Option<&AtomicBool>,
) -> Result<PathBuf, TrackingError> {
    if let Some(dir) = tracking_run {
        let summary = dir.join("summary.json");
        if !summary.is_file() {
            return Err(TrackingError::Input {
                file: summary,
                message: "does not exist (give --tracking the output folder of a finished `sprintsim track` run of the tracking study)".into(),
            });
        }
        progress.status(
            "Fresh",
            &format!("tracking: the run in {} is used as it is", dir.display()),
        );
        return Ok(dir.to_path_buf());
    }
    let tracking_dir = output_dir.join("tracking");
    if finished(&tracking_dir) {
        progress.status(
            "Fresh",
            "tracking: a converged solution is there, not solved again",
        );
    } else {
        let mut log = logged(&tracking_dir, "T", progress)?;
        run_muscle_tracking(tracking, &tracking_dir, &mut log, stop)?;
    }
    Ok(tracking_dir)
}

/// The predictions without a converged solution under `output_dir`, in the paper's order:
/// the free joints, the label (`K-free`) and the folder. Those with one are said to be kept.
pub fn pending_predictions(
    output_dir: &Path,
    progress: &mut dyn StudyProgress,
) -> Vec<(&'static [FreeJoint], String, PathBuf)> {
    let mut pending = Vec::new();
    for free in PREDICTIONS {
        let label = FreeJoint::label(free);
        let dir = output_dir.join(&label);
        if finished(&dir) {
            progress.status("Fresh", &format!("{label}: a converged solution is there"));
        } else {
            pending.push((free, label, dir));
        }
    }
    pending
}

/// The rows of every simulation with a `summary.json` under `output_dir` (the tracking's from
/// `tracking_dir`), then the tables, time series and `report.html` of the study.
pub fn finish_study(
    study: &PredictionStudy,
    tracking: &MuscleTrackingStudy,
    output_dir: &Path,
    tracking_dir: &Path,
    progress: &mut dyn StudyProgress,
) -> Result<Vec<StudyRow>, TrackingError> {
    let read = |path: &Path| -> Result<serde_json::Value, TrackingError> {
        let text = std::fs::read_to_string(path).map_err(|e| TrackingError::Input {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        serde_json::from_str(&text).map_err(|e| TrackingError::Input {
            file: path.to_path_buf(),
            message: e.to_string(),
        })
    };
    let tracking_summary = read(&tracking_dir.join("summary.json"))?;
    let tracking_converged = tracking_summary["converged"].as_bool().unwrap_or(false);
    // The tracking's solver block, as its own run wrote it (absent from runs that predate it).
    let tracking_solver: Option<SolverSummary> =
        serde_json::from_value(tracking_summary["solver"].clone()).ok();
    let mut rows: Vec<StudyRow> = Vec::new();
    let mut tracking_row: Option<StudyRow> = None;
    for free in PREDICTIONS {
        let label = FreeJoint::label(free);
        let path = output_dir.join(&label).join("summary.json");
        if !path.is_file() {
            progress.status("Missing", &format!("{label}: no solution yet"));
            continue;
        }
        let done: FinishedPrediction =
            serde_json::from_value(read(&path)?).map_err(|e| TrackingError::Input {
                file: path.clone(),
                message: e.to_string(),
            })?;
        tracking_row.get_or_insert_with(|| StudyRow {
            simulation: "T".into(),
            converged: tracking_converged,
            outcomes: done.tracking_outcomes.clone(),
            solver: tracking_solver.clone(),
        });
        rows.push(StudyRow {
            simulation: label,
            converged: done.converged,
            outcomes: done.outcomes,
            solver: Some(done.solver),
        });
    }
    if let Some(t) = tracking_row {
        rows.insert(0, t);
    }
    write_tables(&rows, output_dir)?;
    let mut runs = vec![("T".to_string(), tracking_dir.join(&tracking.name))];
    for r in rows.iter().skip(1) {
        runs.push((
            r.simulation.clone(),
            output_dir
                .join(&r.simulation)
                .join(format!("{}_{}", study.name, r.simulation)),
        ));
    }
    write_time_series(&runs, output_dir)?;
    write_study_report(&rows, output_dir)?;
    Ok(rows)
}

/// `report.html` of the whole study: one row per simulation (solver status and the Figure 3
/// outcomes) linking to that simulation's own report, and Figures 8 and 10 inlined as SVG, so
/// the page opens offline.
pub fn write_study_report(rows: &[StudyRow], dir: &Path) -> Result<PathBuf, TrackingError> {
    use crate::html_report::esc;
    use std::fmt::Write;
    let mut out = String::from("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>sprintsim: the 2022 study</title>\n<style>");
    out.push_str(crate::html_report::STYLE);
    out.push_str("</style></head><body><main>\n<h1>sprintsim: the 2022 study</h1>\n<p class=\"subtitle\">The data tracking (T) and the seven predictions with chosen net joint moments left free (Haralabidis et al. 2022, eq. 5–12). Each simulation's own report has its plots, solver history and animation.</p>\n<h2>Simulations (Figure 3)</h2>\n<table><tr><th>simulation</th><th>converged</th><th>iterations</th><th>wall time (s)</th><th>power (W)</th><th>terminal CoM velocity (m/s)</th><th>duration (s)</th></tr>\n");
    for r in rows {
        let folder = if r.simulation == "T" {
            "tracking".to_string()
        } else {
            r.simulation.clone()
        };
        let (iterations, wall) = r.solver.as_ref().map_or(("–".into(), "–".into()), |s| {
            (s.iterations.to_string(), format!("{:.1}", s.wall_time_s))
        });
        let verdict = if r.converged {
            "<span class=\"pass\">yes</span>"
        } else {
            "<span class=\"fail\">no</span>"
        };
        let _ = writeln!(
            out,
            "<tr><td><a href=\"{}/report.html\">{}</a></td><td>{verdict}</td><td class=\"n\">{iterations}</td><td class=\"n\">{wall}</td><td class=\"n\">{:.1}</td><td class=\"n\">{:.3}</td><td class=\"n\">{:.4}</td></tr>",
            esc(&folder),
            esc(&r.simulation),
            r.outcomes.power_w,
            r.outcomes.terminal_com_velocity_m_s,
            r.outcomes.duration_s
        );
    }
    out.push_str("</table>\n<p class=\"hint\">The tracking's row is its solution's outcomes as read back by the predictions, with the solver figures of its own run. Tables of Figures 3–6 and 9: <code>figure3_performance.csv</code> … <code>figure9_peak_moments.csv</code>, <code>study_summary.json</code>.</p>\n");
    for (stem, title) in [
        ("figure8_joint_angles", "Joint angles (Figure 8)"),
        ("figure10_net_moments", "Net joint moments (Figure 10)"),
    ] {
        let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).map_err(|e| {
            TrackingError::Output {
                path: dir.join(format!("{stem}.svg")),
                message: e.to_string(),
            }
        })?;
        let _ = write!(
            out,
            "<h2>{title}</h2>\n<div class=\"plot\" id=\"{stem}\">{}</div>\n",
            svg.trim_start_matches(|c| c != '<')
        );
    }
    out.push_str("</main></body></html>\n");
    let path = dir.join("report.html");
    crate::output::write_atomic(&path, out.as_bytes())?;
    Ok(path)
}

/// The sagittal coordinates of the paper's Figures 8 and 10.
const FIGURE_COORDINATES: [&str; 6] = [
    "ankle_angle_r",
    "knee_angle_r",
    "hip_flexion_r",
    "ankle_angle_l",
    "knee_angle_l",
    "hip_flexion_l",
];

/// `figure8_joint_angles.csv` (degrees) and `figure10_net_moments.csv` (N·m): every
/// simulation's ankle, knee and hip angles and net moments over time (seconds from its start
/// and normalised), long format, from each run's `<prefix>_kinematics.mot` and
/// `<prefix>_net_moments.sto`; and the same as figures (`.svg`, `.png`): a panel per
/// coordinate, a line per simulation over the seconds from its start.
pub fn write_time_series(runs: &[(String, PathBuf)], dir: &Path) -> Result<(), TrackingError> {
    for (file, suffix, column, title, unit) in [
        (
            "figure8_joint_angles.csv",
            "_kinematics.mot",
            "",
            "Figure 8: joint angles",
            "°",
        ),
        (
            "figure10_net_moments.csv",
            "_net_moments.sto",
            "_moment",
            "Figure 10: net joint moments",
            "N·m",
        ),
    ] {
        let mut panels: Vec<(String, Vec<Series>)> = FIGURE_COORDINATES
            .iter()
            .map(|c| (format!("{c} ({unit})"), Vec::new()))
            .collect();
        let mut w = csv::Writer::from_writer(Vec::new());
        let path = dir.join(file);
        let csv_err = |e: csv::Error| TrackingError::Output {
            path: path.clone(),
            message: e.to_string(),
        };
        let mut header = vec![
            "simulation".to_string(),
            "time_s".into(),
            "time_normalised".into(),
        ];
        header.extend(FIGURE_COORDINATES.iter().map(|c| format!("{c}{column}")));
        w.write_record(&header).map_err(csv_err)?;
        for (simulation, prefix) in runs {
            let source = PathBuf::from(format!("{}{suffix}", prefix.display()));
            let table = osim::table::read_table(&source).map_err(|e| TrackingError::Input {
                file: source.clone(),
                message: e.to_string(),
            })?;
            let idx: Vec<usize> = header[3..]
                .iter()
                .map(|c| {
                    table
                        .column_labels
                        .iter()
                        .position(|l| l == c)
                        .ok_or_else(|| TrackingError::Input {
                            file: source.clone(),
                            message: format!("has no column `{c}`"),
                        })
                })
                .collect::<Result<_, _>>()?;
            let (t0, t1) = (table.time[0], table.time[table.time.len() - 1]);
            let since_start: Vec<f64> = table.time.iter().map(|t| t - t0).collect();
            let colour = panels[0].1.len();
            for (panel, &i) in panels.iter_mut().zip(&idx) {
                let values = table.data.iter().map(|row| row[i]).collect();
                panel
                    .1
                    .push(Series::coloured(simulation, &since_start, values, colour));
            }
            for (t, row) in table.time.iter().zip(&table.data) {
                let mut record = vec![
                    simulation.clone(),
                    format!("{:.6}", t - t0),
                    format!("{:.6}", (t - t0) / (t1 - t0)),
                ];
                record.extend(idx.iter().map(|&i| format!("{:.6}", row[i])));
                w.write_record(&record).map_err(csv_err)?;
            }
        }
        let bytes = w.into_inner().map_err(|e| TrackingError::Output {
            path: path.clone(),
            message: e.to_string(),
        })?;
        crate::output::write_atomic(&path, &bytes)?;
        // Right side above left, ankle to hip, as the paper's figures.
        let figure = Figure::new(title, panels).with_columns(3);
        crate::output::write_figure(&figure, &path)?;
    }
    Ok(())
}

/// `study_summary.json` and the CSV tables of Figures 3 (performance), 4 (impulses), 5
/// (touchdown and stance durations), 6 (take-off angles) and 9 (peak moments).
pub fn write_tables(rows: &[StudyRow], dir: &Path) -> Result<Vec<PathBuf>, TrackingError> {
    let out_err = |path: &Path, e: String| TrackingError::Output {
        path: path.to_path_buf(),
        message: e,
    };
    let mut files = Vec::new();
    let mut write = |name: &str, header: Vec<String>, body: Vec<Vec<String>>| {
        let path = dir.join(name);
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(&header)
            .map_err(|e| out_err(&path, e.to_string()))?;
        for r in body {
            w.write_record(&r)
                .map_err(|e| out_err(&path, e.to_string()))?;
        }
        let bytes = w.into_inner().map_err(|e| out_err(&path, e.to_string()))?;
        crate::output::write_atomic(&path, &bytes)?;
        files.push(path);
        Ok::<(), TrackingError>(())
    };
    let s = |v: f64| format!("{v:.6}");
    let h = |names: &[&str]| names.iter().map(|n| n.to_string()).collect::<Vec<_>>();
    write(
        "figure3_performance.csv",
        h(&[
            "simulation",
            "power_w",
            "terminal_com_velocity_m_s",
            "duration_s",
        ]),
        rows.iter()
            .map(|r| {
                let o = &r.outcomes;
                vec![
                    r.simulation.clone(),
                    s(o.power_w),
                    s(o.terminal_com_velocity_m_s),
                    s(o.duration_s),
                ]
            })
            .collect(),
    )?;
    let per_foot = |f: &dyn Fn(&StudyRow, &str) -> Option<Vec<String>>| -> Vec<Vec<String>> {
        rows.iter()
            .flat_map(|r| {
                ["r", "l"].iter().filter_map(move |foot| {
                    f(r, foot).map(|mut v| {
                        v.insert(0, foot.to_string());
                        v.insert(0, r.simulation.clone());
                        v
                    })
                })
            })
            .collect()
    };
    write(
        "figure4_impulses.csv",
        h(&[
            "simulation",
            "foot",
            "net_ns",
            "propulsive_ns",
            "braking_ns",
        ]),
        per_foot(&|r, foot| {
            r.outcomes
                .impulses
                .get(foot)
                .map(|i| vec![s(i.net_ns), s(i.propulsive_ns), s(i.braking_ns)])
        }),
    )?;
    write(
        "figure5_touchdown.csv",
        h(&[
            "simulation",
            "foot",
            "foot_velocity_m_s",
            "com_foot_distance_m",
            "stance_duration_s",
        ]),
        per_foot(&|r, foot| {
            let t = r.outcomes.touchdown.get(foot)?;
            let d = r.outcomes.impulses.get(foot)?.duration_s;
            Some(vec![s(t.foot_velocity_m_s), s(t.com_foot_distance_m), s(d)])
        }),
    )?;
    write(
        "figure6_takeoff.csv",
        h(&[
            "simulation",
            "foot",
            "hip_flexion_deg",
            "knee_angle_deg",
            "thigh_deg",
            "trunk_deg",
            "trunk_thigh_deg",
        ]),
        per_foot(&|r, foot| {
            r.outcomes.takeoff_angles.get(foot).map(|a| {
                vec![
                    s(a.hip_flexion_deg),
                    s(a.knee_angle_deg),
                    s(a.thigh_deg),
                    s(a.trunk_deg),
                    s(a.trunk_thigh_deg),
                ]
            })
        }),
    )?;
    let keys: Vec<String> = rows
        .iter()
        .flat_map(|r| r.outcomes.peak_moments.keys().cloned())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let mut header = vec!["simulation".to_string()];
    header.extend(keys.iter().cloned());
    write(
        "figure9_peak_moments.csv",
        header,
        rows.iter()
            .map(|r| {
                let mut v = vec![r.simulation.clone()];
                v.extend(keys.iter().map(|k| {
                    r.outcomes
                        .peak_moments
                        .get(k)
                        .map_or(String::new(), |x| s(*x))
                }));
                v
            })
            .collect(),
    )?;
    let summary: BTreeMap<&str, &StudyRow> =
        rows.iter().map(|r| (r.simulation.as_str(), r)).collect();
    let path = dir.join("study_summary.json");
    let json = serde_json::to_string_pretty(&summary).map_err(|e| out_err(&path, e.to_string()))?;
    crate::output::write_atomic(&path, json.as_bytes())?;
    files.push(path);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::outcomes::{StanceImpulses, TakeoffAngles, Touchdown};

    fn row(name: &str, power: f64) -> StudyRow {
        let mut o = Outcomes {
            power_w: power,
            terminal_com_velocity_m_s: 6.0,
            duration_s: 0.42,
            ..Default::default()
        };
        o.impulses.insert(
            "r".into(),
            StanceImpulses {
                net_ns: 60.0,
                propulsive_ns: 80.0,
                braking_ns: -20.0,
                duration_s: 0.2,
            },
        );
        o.touchdown.insert(
            "r".into(),
            Touchdown {
                foot_velocity_m_s: -1.5,
                com_foot_distance_m: 0.1,
            },
        );
        o.takeoff_angles
            .insert("r".into(), TakeoffAngles::default());
        o.peak_moments.insert("knee_r_flexor_nm".into(), 141.2);
        StudyRow {
            simulation: name.into(),
            converged: true,
            outcomes: o,
            solver: None,
        }
    }

    /// Figures 8 and 10: a CSV row per simulation and sample, and a figure with a panel per
    /// coordinate holding one line per simulation, each in its own colour.
    #[test]
    fn time_series_tables_and_figures_have_every_simulation() {
        let dir = std::env::temp_dir().join(format!("sprint_study_series_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut runs = Vec::new();
        for (k, name) in ["T", "K-free"].iter().enumerate() {
            let prefix = dir.join(format!("run_{k}"));
            for (suffix, column) in [("_kinematics.mot", ""), ("_net_moments.sto", "_moment")] {
                let table = osim::table::Table {
                    name: "series".into(),
                    column_labels: FIGURE_COORDINATES
                        .iter()
                        .map(|c| format!("{c}{column}"))
                        .chain(["other".to_string()])
                        .collect(),
                    time: vec![0.3, 0.4, 0.5],
                    data: (0..3)
                        .map(|r| (0..7).map(|c| (10 * k + r + c) as f64).collect())
                        .collect(),
                    in_degrees: Some(true),
                    metadata: vec![],
                };
                let path = PathBuf::from(format!("{}{suffix}", prefix.display()));
                osim::table::write_sto(&path, &table).unwrap();
            }
            runs.push((name.to_string(), prefix));
        }
        write_time_series(&runs, &dir).unwrap();
        let csv = std::fs::read_to_string(dir.join("figure8_joint_angles.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 1 + 2 * 3);
        assert_eq!(
            lines[5],
            "K-free,0.100000,0.500000,11.000000,12.000000,13.000000,14.000000,15.000000,16.000000"
        );
        for stem in ["figure8_joint_angles", "figure10_net_moments"] {
            let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
            // A line per panel and simulation, and one per simulation in the legend, each in
            // that simulation's colour.
            for [r, g, b] in &crate::plot::PALETTE[..2] {
                let hex = format!("#{r:02X}{g:02X}{b:02X}");
                assert_eq!(svg.matches(&format!("stroke=\"{hex}\"")).count(), 6 + 1);
            }
            let png = std::fs::read(dir.join(format!("{stem}.png"))).unwrap();
            assert_eq!(&png[1..4], b"PNG");
        }
        // The study's page links each simulation's report and inlines both figures.
        let rows = vec![row("T", 1148.7), row("K-free", 1201.5)];
        let page = std::fs::read_to_string(write_study_report(&rows, &dir).unwrap()).unwrap();
        assert!(page.contains("href=\"tracking/report.html\">T<"));
        assert!(page.contains("href=\"K-free/report.html\">K-free<"));
        assert!(page.contains("1201.5"));
        assert_eq!(page.matches("<svg").count(), 2);
        assert!(page.contains("id=\"figure10_net_moments\""));
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The statuses a run reports.
    struct Statuses(Vec<String>);
    impl StudyProgress for Statuses {
        fn status(&mut self, stage: &str, message: &str) {
            self.0.push(format!("{stage} {message}"));
        }
        fn iteration(&mut self, _: &ocp::IterationInfo) {}
    }

    #[test]
    fn pending_predictions_keep_the_converged_ones_and_say_so() {
        let dir = std::env::temp_dir().join(format!("sprint_study_pending_{}", std::process::id()));
        for (label, converged) in [("K-free", true), ("A-free", false)] {
            std::fs::create_dir_all(dir.join(label)).unwrap();
            let summary = format!("{{\"converged\": {converged}}}");
            std::fs::write(dir.join(label).join("summary.json"), summary).unwrap();
        }
        let mut progress = Statuses(Vec::new());
        let pending = pending_predictions(&dir, &mut progress);
        let labels: Vec<&str> = pending.iter().map(|(_, l, _)| l.as_str()).collect();
        assert_eq!(
            labels,
            [
                "A-free",
                "H-free",
                "A-K-free",
                "A-H-free",
                "K-H-free",
                "A-K-H-free"
            ]
        );
        assert_eq!(pending[0].0, &[FreeJoint::Ankle][..]);
        assert_eq!(pending[0].2, dir.join("A-free"));
        assert_eq!(progress.0, ["Fresh K-free: a converged solution is there"]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn tables_have_a_row_per_simulation_and_foot() {
        let dir = std::env::temp_dir().join(format!("sprint_study_tables_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rows = vec![row("T", 1148.7), row("A-K-H-free", 1401.2)];
        write_tables(&rows, &dir).unwrap();
        let perf = std::fs::read_to_string(dir.join("figure3_performance.csv")).unwrap();
        assert_eq!(
            perf.lines().collect::<Vec<_>>(),
            [
                "simulation,power_w,terminal_com_velocity_m_s,duration_s",
                "T,1148.700000,6.000000,0.420000",
                "A-K-H-free,1401.200000,6.000000,0.420000",
            ]
        );
        let imp = std::fs::read_to_string(dir.join("figure4_impulses.csv")).unwrap();
        assert_eq!(
            imp.lines().nth(2),
            Some("A-K-H-free,r,60.000000,80.000000,-20.000000")
        );
        let td = std::fs::read_to_string(dir.join("figure5_touchdown.csv")).unwrap();
        assert_eq!(td.lines().nth(1), Some("T,r,-1.500000,0.100000,0.200000"));
        let peaks = std::fs::read_to_string(dir.join("figure9_peak_moments.csv")).unwrap();
        assert_eq!(peaks.lines().next(), Some("simulation,knee_r_flexor_nm"));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("study_summary.json")).unwrap())
                .unwrap();
        assert_eq!(summary["A-K-H-free"]["power_w"].as_f64(), Some(1401.2));
        assert!(summary["T"]["impulses"]["r"]["net_ns"].is_number());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
