//! The OpenSim Moco trajectory tables sprintsim writes (`MocoTrajectory::write`'s layout, which
//! `MocoTrajectory(filepath)` reads): their header entries and the control row sampled at a
//! state time. Shared by the 2018 stance tracking ([`crate::tracking::moco_trajectory`]) and
//! the Moco 2D walking validation (crate `validation`).

/// The header entries of a MocoTrajectory after OpenSim's own (`MocoTrajectory::write`): the
/// `num_*` counts `MocoTrajectory(filepath)` reads, the data type and the OpenSim version.
pub fn moco_header(
    controls: usize,
    derivatives: usize,
    parameters: usize,
    states: usize,
) -> Vec<(String, String)> {
    [
        ("num_controls", controls.to_string()),
        ("num_derivatives", derivatives.to_string()),
        ("num_input_controls", "0".into()),
        ("num_multipliers", "0".into()),
        ("num_parameters", parameters.to_string()),
        ("num_slacks", "0".into()),
        ("num_states", states.to_string()),
        ("DataType", "double".into()),
        ("OpenSimVersion", "4.6".into()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// The control row in effect at `t`: the exact time if present, else the last row at or before.
pub fn control_row(ct: &ocp::Table, t: f64) -> Option<usize> {
    if ct.time.is_empty() {
        return None;
    }
    if let Some(k) = ct.time.iter().position(|&x| (x - t).abs() < 1e-12) {
        return Some(k);
    }
    let k = ct.time.partition_point(|&x| x <= t);
    Some(k.saturating_sub(1).min(ct.time.len() - 1))
}
