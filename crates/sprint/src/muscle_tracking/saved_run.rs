//! A finished run's solution read back from its folder (`<name>_states.sto`,
//! `<name>_controls.sto`), in a problem's variable order: the start of the predictions (their
//! initial guess and tracked moments) and a tracking's guess from a run on another mesh
//! (`[guess] solution`).

use crate::tracking::TrackingError;
use msk::MskProblem;
use osim::table::Table;
use std::path::Path;

/// A run's rows: the states at the state nodes and the control of each node's interval, in
/// the problem's variable order.
pub struct SavedRun {
    pub time: Vec<f64>,
    pub x: Vec<Vec<f64>>,
    pub u: Vec<Vec<f64>>,
}

impl SavedRun {
    /// The rows as a guess of `p` by name (states and controls over the run's time).
    pub fn guess(&self, p: &MskProblem) -> ocp::Guess {
        let column = |rows: &[Vec<f64>], k: usize| rows.iter().map(|r| r[k]).collect();
        let columns = p
            .state_names
            .iter()
            .enumerate()
            .map(|(k, n)| (n.clone(), column(&self.x, k)))
            .chain(
                p.control_names
                    .iter()
                    .enumerate()
                    .map(|(k, n)| (n.clone(), column(&self.u, k))),
            )
            .collect();
        p.guess(self.time.clone(), columns)
    }
}

fn input_err(file: &Path, message: impl Into<String>) -> TrackingError {
    TrackingError::Input {
        file: file.to_path_buf(),
        message: message.into(),
    }
}

/// The columns `names` of `table`, row by row (an error names the missing column).
fn columns_in_order(
    table: &Table,
    names: &[String],
    file: &Path,
) -> Result<Vec<Vec<f64>>, TrackingError> {
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            table
                .column_labels
                .iter()
                .position(|l| l == n)
                .ok_or_else(|| input_err(file, format!("has no column `{n}`")))
        })
        .collect::<Result<_, _>>()?;
    Ok(table
        .data
        .iter()
        .map(|r| idx.iter().map(|&i| r[i]).collect())
        .collect())
}

/// The run `name` in `dir`, with the variables of `p` (an error names the file and the missing
/// column, e.g. a run with a GRF control per foot read by a problem with one per sphere).
pub fn read_saved_run(dir: &Path, name: &str, p: &MskProblem) -> Result<SavedRun, TrackingError> {
    let states_path = dir.join(format!("{name}_states.sto"));
    let controls_path = dir.join(format!("{name}_controls.sto"));
    let read = |path: &Path| {
        osim::table::read_table(path).map_err(|e| {
            input_err(
                path,
                format!("{e} (give the output folder of a finished `sprintsim track` run)"),
            )
        })
    };
    let states = read(&states_path)?;
    let controls = read(&controls_path)?;
    if states.in_degrees == Some(true) || controls.in_degrees == Some(true) {
        return Err(input_err(
            &states_path,
            "is in degrees; sprintsim writes radians here",
        ));
    }
    let x = columns_in_order(&states, &p.state_names, &states_path)?;
    let u_starts = columns_in_order(&controls, &p.control_names, &controls_path)?;
    if u_starts.is_empty() || x.len() < 2 {
        return Err(input_err(&states_path, "has fewer than two rows"));
    }
    let u = controls_at_nodes(&states.time, &controls.time, &u_starts);
    Ok(SavedRun {
        time: states.time,
        x,
        u,
    })
}

/// Each node's control: that of its interval, the last interval start at or before the node
/// (the final node belongs to the last interval). `controls` has one row per `control_time`.
pub fn controls_at_nodes(
    node_time: &[f64],
    control_time: &[f64],
    controls: &[Vec<f64>],
) -> Vec<Vec<f64>> {
    node_time
        .iter()
        .map(|&t| {
            let k = control_time.partition_point(|&s| s <= t + 1e-9 * (1.0 + t.abs()));
            controls[k.clamp(1, controls.len()) - 1].clone()
        })
        .collect()
}
