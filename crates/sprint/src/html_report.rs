//! `report.html`: one self-contained page per tracking output folder, readable offline.
//!
//! The page holds the RMSE table against Table 1 of the 2018 abstract with a verdict per row,
//! the pelvis residuals against the Hicks et al. 2015 thresholds ([`Residuals`]), the solver's
//! status, iterations and time split, its convergence history, interactive time series
//! (uPlot 1.6.32, MIT, vendored in `assets/uplot/` and inlined) and an index of every file
//! written. The tables are plain HTML, readable without scripts; the plots are drawn by the
//! inlined script from a `<script type="application/json">` block.
//!
//! The page is generated from a [`ReportData`], so it can be built and tested without a solve.
//! After drawing every plot the script writes `data-rendered="N plots"` on `<body>` and
//! `data-series` (the number of series with data) on each plot; any script error is written
//! into `#js-errors`, so a headless browser's dumped DOM tells whether the page worked.

use crate::report::RmseTable;
use crate::residuals::Residuals;
use crate::tracking::SolverSummary;
use ocp::IterationInfo;
use serde::Serialize;
use std::fmt::Write;

const UPLOT_JS: &str = include_str!("../assets/uplot/uPlot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../assets/uplot/uPlot.min.css");

/// How a line is drawn: the papers' figures draw experimental data solid red and
/// simulations dashed blue.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum LineKind {
    Experimental,
    Simulated,
}

/// One series of a panel, sampled at the panel's `time`.
#[derive(Clone, Debug, Serialize)]
pub struct Line {
    pub label: String,
    pub kind: LineKind,
    pub values: Vec<f64>,
}

/// One plot: its series share the time axis.
#[derive(Clone, Debug, Serialize)]
pub struct Panel {
    pub title: String,
    /// The y axis' unit as shown (`deg`, `BW`, `N·m`).
    pub unit: String,
    /// The y axis spans at least this much (in `unit`), so that tiny differences between
    /// series do not fill the panel.
    pub min_span: f64,
    pub time: Vec<f64>,
    pub lines: Vec<Line>,
}

/// A titled group of panels (joint angles, GRF, torques).
#[derive(Clone, Debug, Serialize)]
pub struct PlotGroup {
    /// HTML id of the group (letters, digits, `-`).
    pub id: String,
    pub title: String,
    pub panels: Vec<Panel>,
}

/// A file of the output folder and what it is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileEntry {
    /// Path relative to the output folder, `/`-separated.
    pub path: String,
    pub what: String,
    /// Which tool opens it (OpenSim's where one does).
    pub opens_with: String,
}

/// Body-origin positions over time for the stick-figure animation (ground frame, metres,
/// y up): a line joins each body's origin to its parent's.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Animation {
    pub time: Vec<f64>,
    pub bodies: Vec<String>,
    /// The parent body's index into `bodies` (`None`: drawn as a root, no line).
    pub parents: Vec<Option<usize>>,
    /// `frames[k][b]`: body `b`'s origin at `time[k]`.
    pub frames: Vec<Vec<[f64; 3]>>,
    /// Height of the floor (m), drawn as a line.
    pub floor_y: f64,
    /// Ground reactions drawn as arrows from their centres of pressure.
    pub forces: Vec<ForceTrack>,
    /// Arrow length per newton (m/N).
    pub metres_per_newton: f64,
}

/// A ground reaction over the animation's frames, drawn as an arrow from its centre of pressure.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ForceTrack {
    pub label: String,
    /// Per frame: the centre of pressure (m) and the force (N), ground frame; `None` while the
    /// foot is unloaded.
    pub frames: Vec<Option<([f64; 3], [f64; 3])>>,
}

impl Animation {
    /// The body origins of `model` at each row of `q` (forward kinematics), ground left out.
    pub fn from_motion(model: &model::Model, time: &[f64], q: &[Vec<f64>], floor_y: f64) -> Self {
        let moving: Vec<usize> = (0..model.bodies.len())
            .filter(|&b| model.bodies[b].joint.is_some())
            .collect();
        let index = |body: usize| moving.iter().position(|&b| b == body);
        let parents = moving
            .iter()
            .map(|&b| {
                let joint = model.bodies[b].joint?;
                index(model.joints[joint.0].parent.0)
            })
            .collect();
        let mut data = model::multibody::Data::<f64>::new(model);
        let frames = q
            .iter()
            .map(|row| {
                model::multibody::forward_kinematics_position(model, &mut data, row);
                moving
                    .iter()
                    .map(|&b| data.world_from_body[b].translation.to_array())
                    .collect()
            })
            .collect();
        Animation {
            time: time.to_vec(),
            bodies: moving
                .iter()
                .map(|&b| model.bodies[b].name.clone())
                .collect(),
            parents,
            frames,
            floor_y,
            forces: Vec::new(),
            metres_per_newton: 0.0,
        }
    }

    /// The same animation with `forces` drawn, one body weight (`body_weight_n`) as an arrow of
    /// 0.5 m.
    pub fn with_forces(self, forces: Vec<ForceTrack>, body_weight_n: f64) -> Self {
        Animation {
            forces,
            metres_per_newton: 0.5 / body_weight_n.max(1e-9),
            ..self
        }
    }
}

/// A titled two-column table (calibrated contact, demo recovery).
#[derive(Clone, Debug, Default)]
pub struct Section {
    pub title: String,
    pub rows: Vec<(String, String)>,
}

/// Everything the page shows.
#[derive(Clone, Debug)]
pub struct ReportData {
    pub title: String,
    /// One line under the title (trial, window, nodes).
    pub subtitle: String,
    /// The RMSE rows against Table 1 of the 2018 abstract (the sprint stance studies).
    pub rmse: Option<RmseTable>,
    pub reference: RmseTable,
    /// The pelvis residuals (studies with pelvis actuators).
    pub residuals: Option<Residuals>,
    pub solver: SolverSummary,
    /// Every solver iteration, in order.
    pub convergence: Vec<IterationInfo>,
    pub groups: Vec<PlotGroup>,
    /// Stance phases, shaded in every time-series plot.
    pub stances: Vec<crate::plot::Span>,
    /// The solved motion as a stick figure, when the model's kinematics are at hand.
    pub animation: Option<Animation>,
    pub sections: Vec<Section>,
    pub files: Vec<FileEntry>,
}

impl ReportData {
    /// Number of plots the page draws: two for the convergence history (when there is one)
    /// and one per panel.
    pub fn plot_count(&self) -> usize {
        let convergence = if self.convergence.is_empty() { 0 } else { 2 };
        convergence + self.groups.iter().map(|g| g.panels.len()).sum::<usize>()
    }

    /// Adds a file to the index unless it is listed already.
    pub fn add_file(&mut self, entry: FileEntry) {
        if !self.files.iter().any(|f| f.path == entry.path) {
            self.files.push(entry);
        }
    }

    /// Adds each of `files` that lies inside `dir` to the index, by its `/`-separated path
    /// relative to `dir` and described from its name ([`describe_file`], `name` the study's).
    pub fn index_files(&mut self, files: &[std::path::PathBuf], dir: &std::path::Path, name: &str) {
        for f in files {
            if let Ok(rel) = f.strip_prefix(dir) {
                let rel = rel.to_string_lossy().replace('\\', "/");
                self.add_file(describe_file(&rel, name));
            }
        }
    }
}

/// What a file of a tracking output folder is and which tool opens it, from its name;
/// `name` is the study's name (the prefix of its tables).
pub fn describe_file(path: &str, name: &str) -> FileEntry {
    let file = path.rsplit('/').next().unwrap_or(path);
    let stem = file.strip_prefix(&format!("{name}_")).unwrap_or(file);
    let (what, opens_with): (&str, &str) = if path.starts_with("ocp/") {
        (
            "the optimal control solution as the solver saw it (states, controls, parameters, multipliers), SI units",
            "any .sto reader (OpenSim `TimeSeriesTable`, spreadsheet)",
        )
    } else {
        match stem {
            "states.sto" => (
                "solved states: coordinate values and speeds under OpenSim state paths, SI units",
                "OpenSim: `TimeSeriesTable`, `StatesTrajectory`; GUI Tools › Plot",
            ),
            "solution.sto" => (
                "the solution as an OpenSim Moco trajectory: states, torques as controls (N·m or N: actuators of optimal force 1), implicit accelerations, contact parameters",
                "OpenSim Moco: `MocoTrajectory(\"…_solution.sto\")`, then `MocoStudy.visualize` or `exportToStatesTable`",
            ),
            "motion.mot" => (
                "solved motion, coordinates in degrees",
                "OpenSim GUI: File › Load Motion (with the model)",
            ),
            "tracked_motion.mot" => (
                "experimental motion tracked, at the nodes, in degrees",
                "OpenSim GUI: File › Load Motion",
            ),
            "torques.sto" => (
                "joint torques and pelvis residual forces and moments (N·m, N)",
                "OpenSim GUI: Tools › Plot; any .sto reader",
            ),
            "grf.mot" => (
                "ground reaction forces per foot: in a stance study the simulated force, centre of pressure and free moment (OpenSim's external-loads columns); in a 2022 study the simulated forces (`grf_r_x` …) beside the measured (`…_measured`)",
                "OpenSim: ExternalLoads data file where a _grf_external_loads.xml names it; any .sto reader",
            ),
            "simulated_grf.mot" => (
                "simulated ground reaction force, centre of pressure and free moment per foot",
                "OpenSim: ExternalLoads data file (see the _grf_external_loads.xml); GUI: associate with a motion",
            ),
            "grf_external_loads.xml" => (
                "ExternalLoads for the simulated GRF (one ExternalForce per foot)",
                "OpenSim: Inverse Dynamics / Analyze tools (external loads file)",
            ),
            "tracked_grf.sto" => (
                "experimental ground reaction forces tracked, at the nodes (N)",
                "OpenSim GUI: Tools › Plot; any .sto reader",
            ),
            "calibrated.osim" => (
                "the model with the calibrated contact spheres, stiffness and dissipation",
                "OpenSim GUI: File › Open Model",
            ),
            "rmse.txt" => (
                "RMSE table against Table 1 of the 2018 abstract",
                "a text editor",
            ),
            "residuals.txt" => (
                "pelvis residuals and the Hicks et al. 2015 verdict",
                "a text editor",
            ),
            "contact_parameters.json" => (
                "calibrated contact parameters, before and after",
                "a text editor; any JSON reader",
            ),
            "summary.json" => (
                "every figure of this page, machine-readable (rmse, residuals, solver, contact)",
                "any JSON reader",
            ),
            "convergence.csv" => (
                "IPOPT's iterations: objective, primal and dual infeasibility, μ",
                "a spreadsheet; any CSV reader",
            ),
            "report.html" => ("this page", "a web browser (works offline)"),
            "recovery.json" => (
                "demo: the known, initial and recovered contact parameters",
                "any JSON reader",
            ),
            "sprinter.osim" => (
                "demo: the sprinter generated from anthropometry (the known contact parameters)",
                "OpenSim GUI: File › Open Model",
            ),
            "sprinter_perturbed_contact.osim" => (
                "demo: the sprinter with the perturbed contact parameters the solve starts from",
                "OpenSim GUI: File › Open Model",
            ),
            _ if file.ends_with(".png") || file.ends_with(".svg") => (
                match file.split('.').next().unwrap_or("") {
                    "grf" => "static figure: stance-foot GRF, experimental solid red, simulated dashed blue",
                    "joint_angles" => "static figure: joint angles, experimental solid red, simulated dashed blue",
                    "torques" => "static figure: joint torques and pelvis residuals",
                    _ => "static figure",
                },
                "an image viewer or web browser",
            ),
            _ if file.ends_with(".toml") => (
                "the study file of this run",
                "a text editor; `sprintsim track`",
            ),
            _ if file.ends_with(".mot") || file.ends_with(".sto") => {
                ("a table of time series", "OpenSim GUI: Tools › Plot")
            }
            _ if file.ends_with(".json") => ("data", "any JSON reader"),
            _ => ("", ""),
        }
    };
    FileEntry {
        path: path.to_string(),
        what: what.to_string(),
        opens_with: opens_with.to_string(),
    }
}

/// Escapes text for HTML element content and attribute values.
pub(crate) fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

/// Escaped text with each `…` span as `<code>`.
fn esc_code(s: &str) -> String {
    s.split('`')
        .enumerate()
        .map(|(k, part)| {
            if k % 2 == 1 {
                format!("<code>{}</code>", esc(part))
            } else {
                esc(part)
            }
        })
        .collect()
}

/// A figure with about three significant digits (plain decimals between 1e-4 and 1e6).
pub fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if a == 0.0 {
        "0".to_string()
    } else if a >= 100.0 {
        format!("{v:.1}")
    } else if a >= 1e-4 {
        let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.2e}")
    }
}

/// `v` rounded to six significant digits (keeps the page's data block small).
fn round6(v: f64) -> f64 {
    if !v.is_finite() || v == 0.0 {
        return v;
    }
    let scale = 10f64.powi(5 - v.abs().log10().floor() as i32);
    if !scale.is_finite() {
        return v;
    }
    (v * scale).round() / scale
}

#[derive(Serialize)]
struct Payload<'a> {
    convergence: ConvergencePayload,
    groups: Vec<GroupPayload<'a>>,
    stances: &'a [crate::plot::Span],
    animation: Option<AnimationPayload<'a>>,
}

#[derive(Serialize)]
struct AnimationPayload<'a> {
    time: Vec<f64>,
    bodies: &'a [String],
    parents: &'a [Option<usize>],
    /// Frame-major, body-major x, y, z (rounded to 0.1 mm).
    xyz: Vec<f64>,
    floor_y: f64,
    forces: Vec<ForcePayload<'a>>,
    metres_per_newton: f64,
}

#[derive(Serialize)]
struct ForcePayload<'a> {
    label: &'a str,
    /// Per frame: centre of pressure then force (rounded), or `null` while unloaded.
    frames: Vec<Option<[f64; 6]>>,
}

#[derive(Serialize)]
struct ConvergencePayload {
    iteration: Vec<usize>,
    objective: Vec<f64>,
    primal_infeasibility: Vec<f64>,
    dual_infeasibility: Vec<f64>,
    mu: Vec<f64>,
}

#[derive(Serialize)]
struct GroupPayload<'a> {
    id: &'a str,
    panels: Vec<PanelPayload<'a>>,
}

#[derive(Serialize)]
struct PanelPayload<'a> {
    title: &'a str,
    unit: &'a str,
    min_span: f64,
    time: Vec<f64>,
    lines: Vec<LinePayload<'a>>,
}

#[derive(Serialize)]
struct LinePayload<'a> {
    label: &'a str,
    kind: LineKind,
    values: Vec<f64>,
}

fn payload_json(data: &ReportData) -> String {
    let round = |v: &[f64]| v.iter().map(|x| round6(*x)).collect::<Vec<f64>>();
    let c = &data.convergence;
    let payload = Payload {
        convergence: ConvergencePayload {
            iteration: c.iter().map(|i| i.iteration).collect(),
            objective: c.iter().map(|i| round6(i.objective)).collect(),
            primal_infeasibility: c.iter().map(|i| round6(i.primal_infeasibility)).collect(),
            dual_infeasibility: c.iter().map(|i| round6(i.dual_infeasibility)).collect(),
            mu: c.iter().map(|i| round6(i.mu)).collect(),
        },
        groups: data
            .groups
            .iter()
            .map(|g| GroupPayload {
                id: &g.id,
                panels: g
                    .panels
                    .iter()
                    .map(|p| PanelPayload {
                        title: &p.title,
                        unit: &p.unit,
                        min_span: p.min_span,
                        time: round(&p.time),
                        lines: p
                            .lines
                            .iter()
                            .map(|l| LinePayload {
                                label: &l.label,
                                kind: l.kind,
                                values: round(&l.values),
                            })
                            .collect(),
                    })
                    .collect(),
            })
            .collect(),
        stances: &data.stances,
        animation: data.animation.as_ref().map(|a| AnimationPayload {
            time: round(&a.time),
            bodies: &a.bodies,
            parents: &a.parents,
            xyz: a
                .frames
                .iter()
                .flat_map(|f| f.iter().flatten())
                .map(|v| (v * 1e4).round() / 1e4)
                .collect(),
            floor_y: a.floor_y,
            forces: a
                .forces
                .iter()
                .map(|f| ForcePayload {
                    label: &f.label,
                    frames: f
                        .frames
                        .iter()
                        .map(|fr| {
                            fr.map(|(p, v)| {
                                [p[0], p[1], p[2], v[0], v[1], v[2]]
                                    .map(|c| (c * 1e4).round() / 1e4)
                            })
                        })
                        .collect(),
                })
                .collect(),
            metres_per_newton: a.metres_per_newton,
        }),
    };
    // Non-finite values serialise as `null` (a gap in the plot). `</` is escaped so that no
    // string in the data can close the script element.
    serde_json::to_string(&payload)
        .unwrap_or_else(|_| "{\"convergence\":{},\"groups\":[]}".to_string())
        .replace("</", "<\\/")
}

pub(crate) const STYLE: &str = r#"
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #222; margin: 0; background: #fafafa; }
main { max-width: 1400px; margin: 0 auto; padding: 16px 24px 48px; }
h1 { font-size: 1.6em; margin: 0.4em 0 0.1em; }
h2 { font-size: 1.25em; margin: 1.6em 0 0.5em; border-bottom: 1px solid #ddd; padding-bottom: 0.2em; }
.subtitle { color: #555; margin: 0 0 1em; }
table { border-collapse: collapse; background: #fff; margin: 0.4em 0; }
th, td { border: 1px solid #ddd; padding: 4px 10px; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
td.n { text-align: right; font-variant-numeric: tabular-nums; }
.pass { color: #17692c; font-weight: 600; }
.fail { color: #b3261e; font-weight: 600; }
.verdict { padding: 8px 12px; border-radius: 4px; display: inline-block; margin: 0.3em 0; }
.verdict.pass { background: #e6f4ea; }
.verdict.fail { background: #fce8e6; }
.cards { display: flex; flex-wrap: wrap; gap: 12px; }
.card { background: #fff; border: 1px solid #ddd; border-radius: 6px; padding: 8px 14px; min-width: 150px; }
.card .k { color: #666; font-size: 0.85em; }
.card .v { font-size: 1.3em; font-weight: 600; }
.bar { display: flex; height: 18px; width: 100%; max-width: 700px; border: 1px solid #ccc; margin: 6px 0; }
.bar span { display: block; height: 100%; }
.key span { display: inline-block; width: 12px; height: 12px; margin: 0 4px 0 12px; vertical-align: -1px; }
.grid { display: flex; flex-wrap: wrap; gap: 10px; }
.plot { background: #fff; border: 1px solid #ddd; border-radius: 4px; padding: 4px; }
.plot.wide { flex-basis: 100%; }
.toggles label { margin-right: 16px; }
.hint { color: #666; font-size: 0.9em; }
#js-errors { background: #fce8e6; color: #b3261e; white-space: pre-wrap; padding: 8px; border: 1px solid #b3261e; }
code { font-size: 0.92em; }
.plot .u-legend { font-size: 12px; }
.plot .u-title { font-size: 14px; }
"#;

const SCRIPT: &str = r#"
(function () {
  var data = JSON.parse(document.getElementById('report-data').textContent);
  var STYLE = {
    experimental: { stroke: '#d62728', width: 2 },
    simulated: { stroke: '#1f77b4', width: 2, dash: [7, 4] }
  };
  var GRID = { show: true, stroke: '#e4e4e4', width: 1 };
  var TICKS = { show: true, stroke: '#aaa', width: 1 };
  var plots = {};
  var total = 0, drawn = 0;
  function finite(v) { return v !== null && isFinite(v); }
  function onDrawn(el) {
    return function (u) {
      if (el.getAttribute('data-drawn')) return;
      var n = 0;
      for (var i = 1; i < u.series.length; i++) {
        if (u.data[i] && u.data[i].some(finite)) n++;
      }
      el.setAttribute('data-drawn', '1');
      el.setAttribute('data-series', String(n));
      drawn++;
      if (drawn === total) document.body.setAttribute('data-rendered', total + ' plots');
    };
  }
  function spanRange(minSpan) {
    return function (u, lo, hi) {
      if (!finite(lo) || !finite(hi)) return [-minSpan / 2, minSpan / 2];
      var span = hi - lo;
      if (span < minSpan) {
        var mid = (lo + hi) / 2;
        return [mid - minSpan / 2, mid + minSpan / 2];
      }
      return [lo - 0.05 * span, hi + 0.05 * span];
    };
  }
  function box(parent, wide) {
    var el = document.createElement('div');
    el.className = wide ? 'plot wide' : 'plot';
    parent.appendChild(el);
    return el;
  }
  function make(el, opts, cols) {
    total++;
    opts.hooks = opts.hooks || {};
    opts.hooks.draw = [onDrawn(el)];
    return new uPlot(opts, cols, el);
  }
  function decades(u, vals) {
    return vals.map(function (v) {
      if (!finite(v) || v <= 0) return '';
      var e = Math.log10(v);
      return Math.abs(e - Math.round(e)) < 1e-6 ? '1e' + Math.round(e) : '';
    });
  }
  function positive(v) { return v.map(function (x) { return finite(x) && x > 0 ? x : null; }); }

  var c = data.convergence;
  var conv = document.getElementById('convergence');
  if (conv && c.iteration && c.iteration.length) {
    var allPositive = c.objective.every(function (x) { return finite(x) && x > 0; });
    var w = Math.min(640, Math.floor(conv.clientWidth / 2) - 40) || 600;
    make(box(conv), {
      title: 'Objective', width: w, height: 260,
      scales: { x: { time: false }, y: allPositive ? { distr: 3, log: 10 } : {} },
      axes: [{ label: 'iteration', grid: GRID, ticks: TICKS },
             allPositive ? { label: 'objective', grid: GRID, ticks: TICKS, size: 70, values: decades }
                         : { label: 'objective', grid: GRID, ticks: TICKS, size: 70 }],
      series: [{ label: 'iteration' }, { label: 'objective', stroke: '#333', width: 2 }],
      cursor: { sync: { key: 'convergence' } }
    }, [c.iteration, c.objective]);
    make(box(conv), {
      title: 'Infeasibility and barrier parameter (log scale)', width: w, height: 260,
      scales: { x: { time: false }, y: { distr: 3, log: 10 } },
      axes: [{ label: 'iteration', grid: GRID, ticks: TICKS }, { label: 'scaled NLP', grid: GRID, ticks: TICKS, size: 70, values: decades }],
      series: [{ label: 'iteration' },
        { label: 'primal infeasibility', stroke: '#9467bd', width: 2 },
        { label: 'dual infeasibility', stroke: '#2ca02c', width: 2 },
        { label: 'μ', stroke: '#ff7f0e', width: 2, dash: [3, 3] }],
      cursor: { sync: { key: 'convergence' } }
    }, [c.iteration, positive(c.primal_infeasibility), positive(c.dual_infeasibility), positive(c.mu)]);
  }

  var STANCE_FILLS = ['rgba(31, 119, 180, 0.14)', 'rgba(255, 127, 14, 0.16)', 'rgba(44, 160, 44, 0.14)'];
  var stanceLabels = [];
  (data.stances || []).forEach(function (s) { if (stanceLabels.indexOf(s.label) < 0) stanceLabels.push(s.label); });
  function shadeStances(u) {
    var ctx = u.ctx, top = u.bbox.top, height = u.bbox.height, shaded = 0;
    (data.stances || []).forEach(function (s) {
      var a = Math.max(u.valToPos(s.t0, 'x', true), u.bbox.left);
      var b = Math.min(u.valToPos(s.t1, 'x', true), u.bbox.left + u.bbox.width);
      if (!(b > a)) return;
      ctx.save();
      ctx.fillStyle = STANCE_FILLS[stanceLabels.indexOf(s.label) % STANCE_FILLS.length];
      ctx.fillRect(a, top, b - a, height);
      ctx.restore();
      shaded++;
    });
    u.root.setAttribute('data-shaded', String(shaded));
  }
  Array.prototype.forEach.call(document.querySelectorAll('.stance-key'), function (el) {
    el.innerHTML = stanceLabels.map(function (l, i) {
      return '<span style="background:' + STANCE_FILLS[i % STANCE_FILLS.length].replace(/0\.1[46]\)/, '0.4)') + '"></span>' + l;
    }).join(' ');
    el.setAttribute('data-stances', String((data.stances || []).length));
  });

  data.groups.forEach(function (g) {
    var grid = document.getElementById('grid-' + g.id);
    plots[g.id] = [];
    g.panels.forEach(function (p) {
      var series = [{ label: 'time (s)', value: function (u, v) { return v == null ? '–' : v.toFixed(4); } }];
      var cols = [p.time];
      p.lines.forEach(function (l) {
        var s = { label: l.label, stroke: STYLE[l.kind].stroke, width: STYLE[l.kind].width, kind: l.kind };
        if (STYLE[l.kind].dash) s.dash = STYLE[l.kind].dash;
        series.push(s);
        cols.push(l.values);
      });
      var u = make(box(grid), {
        title: p.title, width: 310, height: 220,
        hooks: { drawClear: [shadeStances] },
        scales: { x: { time: false }, y: { range: spanRange(p.min_span) } },
        axes: [{ label: 'time (s)', grid: GRID, ticks: TICKS },
               { label: p.unit, grid: GRID, ticks: TICKS, size: 56 }],
        series: series,
        cursor: { sync: { key: g.id } }
      }, cols);
      plots[g.id].push(u);
    });
  });

  var anim = data.animation;
  var stage = document.getElementById('stick-figure');
  if (anim && stage) {
    var canvas = stage.querySelector('canvas');
    var ctx = canvas.getContext('2d');
    var nb = anim.bodies.length, nf = anim.time.length;
    var slider = document.getElementById('stick-time');
    var azimuth = document.getElementById('stick-azimuth');
    var label = document.getElementById('stick-label');
    slider.max = String(nf - 1);
    function at(k, b) { var i = 3 * (k * nb + b); return [anim.xyz[i], anim.xyz[i + 1], anim.xyz[i + 2]]; }
    function project(p, az) { return [p[0] * Math.cos(az) + p[2] * Math.sin(az), p[1]]; }
    function bounds(az) {
      var lo = [Infinity, Math.min(Infinity, anim.floor_y)], hi = [-Infinity, anim.floor_y];
      for (var k = 0; k < nf; k++) for (var b = 0; b < nb; b++) {
        var q = project(at(k, b), az);
        lo[0] = Math.min(lo[0], q[0]); hi[0] = Math.max(hi[0], q[0]);
        lo[1] = Math.min(lo[1], q[1]); hi[1] = Math.max(hi[1], q[1]);
      }
      return [lo, hi];
    }
    function draw() {
      var k = +slider.value, az = (+azimuth.value) * Math.PI / 180;
      var bb = bounds(az), pad = 30;
      var sx = (canvas.width - 2 * pad) / Math.max(hi0(bb, 0), 1e-6);
      var sy = (canvas.height - 2 * pad) / Math.max(hi0(bb, 1), 1e-6);
      var sc = Math.min(sx, sy);
      function px(q) { return [pad + (q[0] - bb[0][0]) * sc, canvas.height - pad - (q[1] - bb[0][1]) * sc]; }
      ctx.clearRect(0, 0, canvas.width, canvas.height);
      ctx.strokeStyle = '#999'; ctx.lineWidth = 1;
      var f0 = px([bb[0][0], anim.floor_y]), f1 = px([bb[1][0], anim.floor_y]);
      ctx.beginPath(); ctx.moveTo(f0[0] - pad, f0[1]); ctx.lineTo(f1[0] + pad, f1[1]); ctx.stroke();
      ctx.lineWidth = 3; ctx.lineCap = 'round';
      for (var b = 0; b < nb; b++) {
        var p = anim.parents[b];
        if (p === null || p === undefined) continue;
        var name = anim.bodies[b];
        ctx.strokeStyle = /_r$/.test(name) ? '#1f77b4' : (/_l$/.test(name) ? '#ff7f0e' : '#333');
        var a = px(project(at(k, p), az)), c = px(project(at(k, b), az));
        ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(c[0], c[1]); ctx.stroke();
      }
      var arrows = 0;
      (anim.forces || []).forEach(function (f) {
        var fr = f.frames[k];
        if (!fr) return;
        var s = anim.metres_per_newton;
        var a = px(project([fr[0], fr[1], fr[2]], az));
        var c = px(project([fr[0] + s * fr[3], fr[1] + s * fr[4], fr[2] + s * fr[5]], az));
        var ang = Math.atan2(c[1] - a[1], c[0] - a[0]);
        ctx.strokeStyle = '#2ca02c'; ctx.fillStyle = '#2ca02c'; ctx.lineWidth = 2;
        ctx.beginPath(); ctx.moveTo(a[0], a[1]); ctx.lineTo(c[0], c[1]); ctx.stroke();
        ctx.beginPath(); ctx.moveTo(c[0], c[1]);
        ctx.lineTo(c[0] - 9 * Math.cos(ang - 0.4), c[1] - 9 * Math.sin(ang - 0.4));
        ctx.lineTo(c[0] - 9 * Math.cos(ang + 0.4), c[1] - 9 * Math.sin(ang + 0.4));
        ctx.closePath(); ctx.fill();
        arrows++;
      });
      canvas.setAttribute('data-arrows', String(arrows));
      ctx.fillStyle = '#222';
      for (var b2 = 0; b2 < nb; b2++) {
        var d = px(project(at(k, b2), az));
        ctx.beginPath(); ctx.arc(d[0], d[1], 3, 0, 2 * Math.PI); ctx.fill();
      }
      label.textContent = 't = ' + anim.time[k].toFixed(4) + ' s (frame ' + (k + 1) + ' of ' + nf + ')';
      canvas.setAttribute('data-frames', String(nf));
    }
    function hi0(bb, i) { return bb[1][i] - bb[0][i]; }
    var timer = null;
    document.getElementById('stick-play').addEventListener('click', function () {
      if (timer) { clearInterval(timer); timer = null; return; }
      timer = setInterval(function () { slider.value = String((+slider.value + 1) % nf); draw(); }, 40);
    });
    slider.addEventListener('input', draw);
    azimuth.addEventListener('input', draw);
    draw();
  }

  Array.prototype.forEach.call(document.querySelectorAll('input[data-toggle]'), function (box) {
    box.addEventListener('change', function () {
      var kind = box.getAttribute('data-toggle');
      (plots[box.getAttribute('data-group')] || []).forEach(function (u) {
        for (var i = 1; i < u.series.length; i++) {
          if (u.series[i].kind === kind) u.setSeries(i, { show: box.checked });
        }
      });
    });
  });
  if (total === 0) document.body.setAttribute('data-rendered', '0 plots');
})();
"#;

const ERROR_TRAP: &str = r#"
window.onerror = function (message, source, line, column) {
  var el = document.getElementById('js-errors');
  el.hidden = false;
  el.textContent += message + ' (line ' + line + ', column ' + column + ')\n';
  el.setAttribute('data-errors', String((+el.getAttribute('data-errors') || 0) + 1));
};
"#;

fn verdict(pass: bool) -> &'static str {
    if pass {
        "<span class=\"pass\">✓ within</span>"
    } else {
        "<span class=\"fail\">✗ above</span>"
    }
}

fn rmse_html(out: &mut String, rmse: &RmseTable, data: &ReportData) {
    let rows = rmse.rows();
    let reference = data.reference.rows();
    let within = rows
        .iter()
        .zip(&reference)
        .filter(|(a, b)| a.1 <= b.1)
        .count();
    let _ = writeln!(
        out,
        "<h2 id=\"rmse\">Tracking errors against Table 1 (2018 abstract)</h2>"
    );
    let all = within == rows.len();
    let _ = writeln!(
        out,
        "<p class=\"verdict {}\">{within} of {} rows within Table 1 of the 2018 abstract.</p>",
        if all { "pass" } else { "fail" },
        rows.len()
    );
    out.push_str(
        "<table id=\"rmse-table\"><tr><th>Variable</th><th>sprintsim RMSE</th><th>Table 1 (2018)</th><th>unit</th><th>verdict</th></tr>\n",
    );
    for ((label, value, unit), (_, r, _)) in rows.iter().zip(&reference) {
        let _ = writeln!(
            out,
            "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td>{}</td><td>{}</td></tr>",
            esc(label),
            num(*value),
            num(*r),
            esc(unit),
            verdict(value <= r)
        );
    }
    out.push_str("</table>\n<p class=\"hint\">Each kinematics row is the largest per-coordinate RMSE over the window, each GRF row that component's RMSE of the stance foot in body weights (the figures of <code>summary.json</code> <code>rmse</code> and <code>rmse.txt</code>).</p>\n");
}

fn residuals_html(out: &mut String, r: &Residuals) {
    let ok = r.within_thresholds();
    let _ = writeln!(
        out,
        "<h2 id=\"residuals\">Pelvis residuals (Hicks et al. 2015)</h2>"
    );
    let _ = writeln!(
        out,
        "<p class=\"verdict {}\">{}: largest residual force {} % of the peak external force ({} N; limit 5 %), largest residual moment {} % of COM height ({} m) × that force (limit 1 %).</p>",
        if ok { "pass" } else { "fail" },
        if ok {
            "Within the thresholds: the ground moves the athlete"
        } else {
            "Exceeds the thresholds: the pelvis actuators carry part of the motion"
        },
        num(100.0 * r.force_peak_fraction_of_peak_grf),
        num(r.scale.peak_external_force_n),
        num(100.0 * r.moment_peak_fraction_of_com_height_peak_grf),
        num(r.scale.com_height_m)
    );
    out.push_str("<table id=\"residuals-table\"><tr><th>coordinate</th><th>peak</th><th>RMS</th><th>limit</th><th>unit</th><th>verdict</th></tr>\n");
    for c in &r.coordinates {
        let (unit, limit) = if c.rotational {
            ("N·m", r.moment_threshold_nm())
        } else {
            ("N", r.force_threshold_n())
        };
        let _ = writeln!(
            out,
            "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td>{unit}</td><td>{}</td></tr>",
            esc(&c.coordinate),
            num(c.peak),
            num(c.rms),
            num(limit),
            verdict(c.peak <= limit)
        );
    }
    out.push_str("</table>\n");
}

fn solver_html(out: &mut String, s: &SolverSummary) {
    let _ = writeln!(out, "<h2 id=\"solver\">Solver</h2>");
    let card = |k: &str, v: &str| {
        format!(
            "<div class=\"card\"><div class=\"k\">{}</div><div class=\"v\">{}</div></div>",
            esc(k),
            esc(v)
        )
    };
    let other = (s.wall_time_s
        - s.derivative_time_s
        - s.function_time_s
        - s.hessian_time_s
        - s.solver_time_s)
        .max(0.0);
    let _ = writeln!(
        out,
        "<div class=\"cards\">{}{}{}{}{}</div>",
        card(
            "status",
            &format!(
                "{}{}",
                s.status,
                if s.converged { "" } else { " (not converged)" }
            )
        ),
        card("IPOPT iterations", &s.iterations.to_string()),
        card("wall time", &format!("{} s", num(s.wall_time_s))),
        card("objective", &num(s.objective)),
        card(
            "problem",
            &format!(
                "{} variables, {} nodes, {}",
                s.variables, s.nodes, s.dynamics
            )
        ),
    );
    let parts = [
        ("derivatives (dual numbers)", s.derivative_time_s, "#1f77b4"),
        ("function values", s.function_time_s, "#17becf"),
        ("exact Hessian", s.hessian_time_s, "#2ca02c"),
        (
            "IPOPT (linear algebra, line search)",
            s.solver_time_s,
            "#ff7f0e",
        ),
        ("other", other, "#bbbbbb"),
    ];
    let sum: f64 = parts.iter().map(|p| p.1).sum();
    out.push_str("<p>Time split:</p><div class=\"bar\">");
    for (_, t, colour) in &parts {
        let pct = if sum > 0.0 { 100.0 * t / sum } else { 0.0 };
        let _ = write!(
            out,
            "<span style=\"width:{pct:.2}%;background:{colour}\"></span>"
        );
    }
    out.push_str("</div><p class=\"key\">");
    for (label, t, colour) in &parts {
        let _ = write!(
            out,
            "<span style=\"background:{colour}\"></span>{} {} s",
            esc(label),
            num(*t)
        );
    }
    let _ = writeln!(
        out,
        "</p><table id=\"solver-table\"><tr><th>part</th><th>seconds</th><th>per iteration</th></tr>"
    );
    let per = |t: f64| num(t / s.iterations.max(1) as f64);
    for (label, t, _) in &parts {
        let _ = writeln!(
            out,
            "<tr><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td></tr>",
            esc(label),
            num(*t),
            per(*t)
        );
    }
    let _ = writeln!(
        out,
        "<tr><th>total</th><td class=\"n\">{}</td><td class=\"n\">{}</td></tr></table>",
        num(s.wall_time_s),
        per(s.wall_time_s)
    );
}

/// The page.
pub fn render(data: &ReportData) -> String {
    let mut out = String::with_capacity(UPLOT_JS.len() + 200_000);
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<meta name=\"generator\" content=\"sprintsim {}\">\n<title>{}</title>\n<style>{UPLOT_CSS}</style>\n<style>{STYLE}</style>\n</head>\n<body>\n<main>\n",
        env!("CARGO_PKG_VERSION"),
        esc(&data.title)
    );
    let _ = writeln!(
        out,
        "<pre id=\"js-errors\" hidden></pre>\n<noscript><p>The tables below are complete; the plots need JavaScript.</p></noscript>"
    );
    let _ = writeln!(
        out,
        "<h1>{}</h1>\n<p class=\"subtitle\">{}</p>",
        esc(&data.title),
        esc(&data.subtitle)
    );
    if let Some(rmse) = &data.rmse {
        rmse_html(&mut out, rmse, data);
    }
    if let Some(residuals) = &data.residuals {
        residuals_html(&mut out, residuals);
    }
    solver_html(&mut out, &data.solver);
    if !data.convergence.is_empty() {
        let _ = writeln!(
            out,
            "<h2 id=\"convergence-history\">Convergence history</h2>\n<p class=\"hint\">Per IPOPT iteration (also in <code>convergence.csv</code>). Drag to zoom, double-click to reset, click a legend entry to hide it.</p>\n<div class=\"grid\" id=\"convergence\"></div>"
        );
    }
    for g in &data.groups {
        let _ = writeln!(out, "<h2 id=\"{}\">{}</h2>", esc(&g.id), esc(&g.title));
        let kinds: Vec<LineKind> = [LineKind::Experimental, LineKind::Simulated]
            .into_iter()
            .filter(|k| {
                g.panels
                    .iter()
                    .any(|p| p.lines.iter().any(|l| l.kind == *k))
            })
            .collect();
        out.push_str("<p class=\"toggles\">");
        for k in &kinds {
            let (word, style) = match k {
                LineKind::Experimental => ("experimental", "solid red"),
                LineKind::Simulated => ("simulated", "dashed blue"),
            };
            // The series' own label ("reference" where the tracked data are not measured).
            let label = g
                .panels
                .iter()
                .flat_map(|p| &p.lines)
                .find(|l| l.kind == *k)
                .map_or(word, |l| l.label.as_str());
            let _ = write!(
                out,
                "<label><input type=\"checkbox\" checked data-toggle=\"{word}\" data-group=\"{}\"> {} ({style})</label>",
                esc(&g.id),
                esc(label)
            );
        }
        out.push_str("<span class=\"hint\">Hover for values, drag to zoom, double-click to reset; the cursor is shared by the panels of a group.</span>");
        if !data.stances.is_empty() {
            out.push_str(" <span class=\"hint key stance-key\"></span> <span class=\"hint\">(shaded: measured vertical GRF above the stance threshold)</span>");
        }
        out.push_str("</p>\n");
        let _ = writeln!(out, "<div class=\"grid\" id=\"grid-{}\"></div>", esc(&g.id));
    }
    if data.animation.is_some() {
        out.push_str("<h2 id=\"motion\">Solved motion (stick figure)</h2>\n<p class=\"hint\">Body origins joined to their parents' (right side blue, left orange), from the model's forward kinematics at the solved coordinates. View angle 0° is the sagittal view from the side; 90° from the front. Green arrows: the simulated ground reaction of each loaded foot from its centre of pressure (one body weight = 0.5 m).</p>\n<div id=\"stick-figure\" class=\"plot\"><canvas width=\"720\" height=\"480\"></canvas><p><button id=\"stick-play\" type=\"button\">play / pause</button> <label>time <input id=\"stick-time\" type=\"range\" min=\"0\" max=\"0\" value=\"0\"></label> <label>view angle <input id=\"stick-azimuth\" type=\"range\" min=\"-180\" max=\"180\" value=\"0\"></label> <span id=\"stick-label\"></span></p></div>\n");
    }
    for s in &data.sections {
        let _ = writeln!(out, "<h2>{}</h2>\n<table>", esc(&s.title));
        for (k, v) in &s.rows {
            let _ = writeln!(out, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(v));
        }
        out.push_str("</table>\n");
    }
    let _ = writeln!(
        out,
        "<h2 id=\"files\">Files in this folder</h2>\n<table id=\"files-table\"><tr><th>file</th><th>what it is</th><th>opens with</th></tr>"
    );
    for f in &data.files {
        let _ = writeln!(
            out,
            "<tr><td><a href=\"{}\"><code>{}</code></a></td><td>{}</td><td>{}</td></tr>",
            esc(&f.path),
            esc(&f.path),
            esc_code(&f.what),
            esc_code(&f.opens_with)
        );
    }
    out.push_str("</table>\n</main>\n");
    let _ = write!(
        out,
        "<script type=\"application/json\" id=\"report-data\">{}</script>\n<script>{ERROR_TRAP}</script>\n<script>{}</script>\n<script>{SCRIPT}</script>\n</body>\n</html>\n",
        payload_json(data),
        UPLOT_JS.replace("</script", "<\\/script")
    );
    out
}

/// Debian's Chromium (`apt-get install chromium`), which `.ci/run` installs for the report's
/// browser checks.
pub const CHROMIUM: &str = "/usr/bin/chromium";

/// The DOM of `page` after its scripts ran in headless Chromium, with a fresh profile in the
/// folder `profile` (removed afterwards): how the tests check that a report renders. The flags
/// keep Chromium off the network (this workplace has none) and give the page ten seconds of
/// virtual time to draw. `Err` carries the reason, with Chromium's stderr.
pub fn headless_dom(page: &std::path::Path, profile: &std::path::Path) -> Result<String, String> {
    let out = std::process::Command::new("timeout")
        .arg("120")
        .arg(CHROMIUM)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--virtual-time-budget=10000",
            "--window-size=1400,3000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(format!("file://{}", page.display()))
        .output()
        .map_err(|e| format!("cannot run {CHROMIUM}: {e}"))?;
    let _ = std::fs::remove_dir_all(profile);
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!(
            "chromium failed on `{}`: {}",
            page.display(),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::residuals::Residuals;

    /// A small outcome: two groups, a convergence history, a file list.
    pub(crate) fn synthetic() -> ReportData {
        let time: Vec<f64> = (0..21).map(|k| 0.01 * k as f64).collect();
        let wave = |a: f64, off: f64| -> Vec<f64> {
            time.iter()
                .map(|t| a * (20.0 * t).sin() + off)
                .collect::<Vec<f64>>()
        };
        let rmse = RmseTable {
            pelvis_orientation_deg: 0.1,
            joint_angle_deg: 1.5,
            grf_vertical_bw: 0.01,
            ..Default::default()
        };
        let tau = vec![vec![1.0, 30.0, 2.0]; time.len()];
        let residuals = Residuals::new(
            &[(0, "pelvis_tilt", true), (1, "pelvis_ty", false)],
            &time,
            &tau,
            crate::residuals::ResidualScale {
                peak_external_force_n: 2000.0,
                com_height_m: 1.0,
            },
        );
        ReportData {
            title: "Tracking <test>".into(),
            subtitle: "synthetic".into(),
            rmse: Some(rmse),
            reference: RmseTable::ABSTRACT_2018,
            residuals: Some(residuals),
            solver: SolverSummary {
                status: "Solved".into(),
                converged: true,
                iterations: 3,
                wall_time_s: 2.0,
                derivative_time_s: 0.5,
                function_time_s: 0.1,
                hessian_time_s: 0.0,
                solver_time_s: 1.2,
                time_per_iteration_s: 0.67,
                objective: 1.5,
                variables: 100,
                nodes: 21,
                dynamics: "implicit".into(),
                largest_violations: Vec::new(),
                exact_hessian_from: None,
            },
            convergence: (0..4)
                .map(|k| IterationInfo {
                    iteration: k,
                    objective: 10.0 / (1.0 + k as f64),
                    primal_infeasibility: 10f64.powi(-(k as i32)),
                    dual_infeasibility: 10f64.powi(1 - k as i32),
                    mu: 0.1f64.powi(k as i32 + 1),
                    restoration: false,
                    elapsed_s: 0.5 * k as f64,
                })
                .collect(),
            groups: vec![
                PlotGroup {
                    id: "joint-angles".into(),
                    title: "Joint angles".into(),
                    panels: vec![
                        Panel {
                            title: "knee_angle_r".into(),
                            unit: "deg".into(),
                            min_span: 2.0,
                            time: time.clone(),
                            lines: vec![
                                Line {
                                    label: "experimental".into(),
                                    kind: LineKind::Experimental,
                                    values: wave(30.0, -40.0),
                                },
                                Line {
                                    label: "simulated".into(),
                                    kind: LineKind::Simulated,
                                    values: wave(29.0, -40.0),
                                },
                            ],
                        },
                        Panel {
                            title: "mtp_angle_r".into(),
                            unit: "deg".into(),
                            min_span: 2.0,
                            time: time.clone(),
                            lines: vec![
                                Line {
                                    label: "experimental".into(),
                                    kind: LineKind::Experimental,
                                    values: wave(1e-8, 5.0),
                                },
                                Line {
                                    label: "simulated".into(),
                                    kind: LineKind::Simulated,
                                    values: wave(0.0, 5.0),
                                },
                            ],
                        },
                    ],
                },
                PlotGroup {
                    id: "torques".into(),
                    title: "Torques".into(),
                    panels: vec![Panel {
                        title: "knee_angle_r_moment".into(),
                        unit: "N·m".into(),
                        min_span: 2.0,
                        time: time.clone(),
                        lines: vec![Line {
                            label: "simulated".into(),
                            kind: LineKind::Simulated,
                            values: wave(100.0, 0.0),
                        }],
                    }],
                },
            ],
            animation: Some(Animation {
                time: vec![0.0, 0.1],
                bodies: vec!["pelvis".into(), "femur_r".into(), "tibia_r".into()],
                parents: vec![None, Some(0), Some(1)],
                frames: vec![
                    vec![[0.0, 1.0, 0.0], [0.0, 0.9, 0.1], [0.1, 0.5, 0.1]],
                    vec![[0.1, 1.0, 0.0], [0.1, 0.9, 0.1], [0.2, 0.5, 0.1]],
                ],
                floor_y: 0.0,
                forces: vec![ForceTrack {
                    label: "r".into(),
                    frames: vec![Some(([0.1, 0.0, 0.1], [100.0, 1500.0, 0.0])), None],
                }],
                metres_per_newton: 0.5 / 700.0,
            }),
            stances: vec![crate::plot::Span {
                label: "right stance".into(),
                t0: 0.0,
                t1: 0.05,
            }],
            sections: vec![Section {
                title: "Contact".into(),
                rows: vec![("stiffness".into(), "1e6 N/m".into())],
            }],
            files: vec![
                describe_file("tracking_motion.mot", "tracking"),
                describe_file("report.html", "tracking"),
            ],
        }
    }

    #[test]
    fn page_is_self_contained_and_holds_the_tables_and_data() {
        let data = synthetic();
        let page = render(&data);
        // No network: no element loads anything; the one URL is uPlot's banner comment.
        for needle in [" src=", "<link", "url(", "@import"] {
            assert!(!page.contains(needle), "page refers to `{needle}`");
        }
        assert_eq!(
            page.matches("://").count(),
            1,
            "only uPlot's banner names a URL"
        );
        assert!(page.contains("uPlot"), "uPlot inlined");
        // The title is escaped.
        assert!(page.contains("Tracking &lt;test&gt;"));
        // Headline: 9 rows, the joint-angle row (1.5° against 1°) fails, the others pass.
        assert!(page.contains("8 of 9 rows within Table 1"), "verdict line");
        // Residuals: pelvis_ty 30 N against 5 % of 2000 N = 100 N passes; pelvis_tilt
        // 1 N·m against 1 % × 1 m × 2000 N = 20 N·m passes: one failing row in all.
        assert_eq!(
            page.matches("✗ above").count(),
            1,
            "only the joint angle row"
        );
        assert!(page.contains("<td>pelvis_ty</td><td class=\"n\">30.0</td>"));
        assert!(page.contains("Within the thresholds"));
        // The data block parses and has every panel.
        let start = page.find("id=\"report-data\">").unwrap() + "id=\"report-data\">".len();
        let end = start + page[start..].find("</script>").unwrap();
        let json: serde_json::Value = serde_json::from_str(&page[start..end]).unwrap();
        assert_eq!(json["groups"].as_array().unwrap().len(), 2);
        assert_eq!(json["groups"][0]["panels"][1]["min_span"], 2.0);
        assert_eq!(json["convergence"]["mu"].as_array().unwrap().len(), 4);
        assert_eq!(data.plot_count(), 5);
        // The file index, `…` as code.
        assert!(page.contains("File › Load Motion"));
        assert_eq!(esc_code("a `<b>` c"), "a <code>&lt;b&gt;</code> c");
    }

    #[test]
    fn data_cannot_close_the_script_element() {
        let mut data = synthetic();
        data.groups[0].panels[0].title = "</script><b>x".into();
        let page = render(&data);
        assert!(!page.contains("</script><b>x"));
        assert!(page.contains("<\\/script><b>x"));
    }

    #[test]
    fn figures_are_rounded_to_about_three_significant_digits() {
        assert_eq!(num(0.01523), "0.0152");
        assert_eq!(num(1.2345), "1.23");
        assert_eq!(num(43.21), "43.2");
        assert_eq!(num(1426.0), "1426.0");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(3.2e-6), "3.20e-6");
        assert_eq!(round6(1.23456789), 1.23457);
        assert_eq!(round6(-0.000123456789), -0.000123457);
    }

    #[test]
    fn files_are_described_by_name() {
        let f = describe_file("stance_calibrated.osim", "stance");
        assert!(f.opens_with.contains("Open Model"), "{f:?}");
        let f = describe_file("ocp/stance_states.sto", "stance");
        assert!(f.what.contains("solver"), "{f:?}");
        let f = describe_file("stance_solution.sto", "stance");
        assert!(f.opens_with.contains("MocoTrajectory"), "{f:?}");
    }

    /// Opens `page` in headless Chromium and returns the DOM after the scripts ran.
    pub(crate) fn dump_dom(page: &std::path::Path, profile: &std::path::Path) -> String {
        headless_dom(page, profile).unwrap_or_else(|e| panic!("{e}"))
    }

    /// The `data-series` values of the plots, in page order.
    fn series_counts(dom: &str) -> Vec<usize> {
        dom.match_indices("data-series=\"")
            .filter_map(|(i, m)| {
                let rest = &dom[i + m.len()..];
                rest[..rest.find('"')?].parse().ok()
            })
            .collect()
    }

    /// The page as a browser runs it: every plot drawn with every series, no script error.
    /// Skipped where Chromium is not installed, except on CI (`CI=true`), where it fails.
    #[test]
    fn renders_every_plot_in_a_headless_browser_without_script_errors() {
        if !std::path::Path::new(CHROMIUM).exists() {
            assert_ne!(
                std::env::var("CI").as_deref(),
                Ok("true"),
                "{CHROMIUM} is missing on CI: .ci/run installs the `chromium` package"
            );
            return;
        }
        let dir =
            std::env::temp_dir().join(format!("sprint_report_browser_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let data = synthetic();
        let page = dir.join("report.html");
        std::fs::write(&page, render(&data)).unwrap();
        let dom = dump_dom(&page, &dir.join("profile"));
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(
            !dom.contains("data-errors="),
            "script errors: {}",
            dom.split("id=\"js-errors\"")
                .nth(1)
                .unwrap_or("")
                .chars()
                .take(500)
                .collect::<String>()
        );
        let marker = format!("data-rendered=\"{} plots\"", data.plot_count());
        assert!(dom.contains(&marker), "no `{marker}` in the DOM");
        // Convergence: objective (1 series), infeasibilities and μ (3); then every panel.
        let mut expected = vec![1, 3];
        for g in &data.groups {
            expected.extend(g.panels.iter().map(|p| p.lines.len()));
        }
        assert_eq!(series_counts(&dom), expected);
        // uPlot draws on a canvas and writes a legend row per series.
        assert_eq!(dom.matches("<canvas").count(), data.plot_count() + 1);
        assert!(dom.contains("u-legend"));
        // The stick figure drew its first frame, with the one loaded foot's force arrow, and
        // the stance key names the one span.
        assert!(dom.contains("data-frames=\"2\""), "stick figure not drawn");
        assert!(dom.contains("data-arrows=\"1\""), "no force arrow");
        assert!(dom.contains("data-stances=\"1\""), "no stance key");
        // Every time-series panel shaded the stance (the convergence plots have none).
        let panels: usize = data.groups.iter().map(|g| g.panels.len()).sum();
        assert_eq!(dom.matches("data-shaded=\"1\"").count(), panels);
        assert!(dom.contains("right stance"));
    }
}
