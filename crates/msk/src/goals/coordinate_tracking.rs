//! Coordinate tracking (eq. 2 of the 2022 paper, first sum): Σ_j ((q_j − q̂_j) / n_j)².

use super::{tracking_goal, Goal, Signal};
use crate::{Layout, MskError, Reference};

/// One tracked coordinate: model index, its reference column, its normalisation (rad or m).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedCoordinate {
    pub coordinate: usize,
    pub name: String,
    pub column: String,
    pub normalisation: f64,
}

pub fn coordinate_tracking(
    name: &str,
    weight: f64,
    layout: &Layout,
    reference: &Reference,
    tracked: &[TrackedCoordinate],
) -> Result<Goal, MskError> {
    tracking_goal(
        name,
        weight,
        reference,
        tracked.iter().map(|t| {
            (
                t.name.clone(),
                Signal::State(layout.q.at(t.coordinate)),
                t.column.clone(),
                t.normalisation,
            )
        }),
    )
}
