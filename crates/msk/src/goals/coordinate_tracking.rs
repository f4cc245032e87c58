//! Coordinate tracking (eq. 2 of the 2022 paper, first sum): Σ_j ((q_j − q̂_j) / n_j)², and the
//! same for the coordinates' speeds (the 2018 abstract tracks q̇ as well; Moco's
//! `MocoStateTrackingGoal` covers both).

use super::{tracking_goal, Goal, Signal, Tracked};
use crate::{Block, Layout, MskError, Reference};

/// One tracked coordinate: model index, its reference column, its normalisation (rad or m;
/// rad/s or m/s for a speed).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedCoordinate {
    pub coordinate: usize,
    pub name: String,
    pub column: String,
    pub normalisation: f64,
}

/// Tracking of the coordinates' values q.
pub fn coordinate_tracking(
    name: &str,
    weight: f64,
    layout: &Layout,
    reference: &Reference,
    tracked: &[TrackedCoordinate],
) -> Result<Goal, MskError> {
    state_tracking(name, weight, layout.q, reference, tracked)
}

/// Tracking of the coordinates' speeds v.
pub fn speed_tracking(
    name: &str,
    weight: f64,
    layout: &Layout,
    reference: &Reference,
    tracked: &[TrackedCoordinate],
) -> Result<Goal, MskError> {
    state_tracking(name, weight, layout.v, reference, tracked)
}

fn state_tracking(
    name: &str,
    weight: f64,
    block: Block,
    reference: &Reference,
    tracked: &[TrackedCoordinate],
) -> Result<Goal, MskError> {
    tracking_goal(
        name,
        weight,
        reference,
        tracked.iter().map(|t| Tracked {
            name: t.name.clone(),
            signal: Signal::State(block.at(t.coordinate)),
            column: t.column.clone(),
            normalisation: t.normalisation,
            weight: 1.0,
        }),
    )
}
