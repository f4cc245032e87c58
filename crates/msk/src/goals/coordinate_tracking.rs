//! Coordinate tracking (eq. 2 of the 2022 paper, first sum): Σ_j ((q_j − q̂_j) / n_j)².

use super::{Goal, GoalMode, Signal, Term};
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
    let terms = tracked
        .iter()
        .map(|t| {
            Ok(Term {
                name: t.name.clone(),
                signal: Signal::State(layout.q.at(t.coordinate)),
                target: Some(column(name, reference, &t.column)?),
                normalisation: t.normalisation,
            })
        })
        .collect::<Result<_, MskError>>()?;
    Ok(Goal {
        name: name.into(),
        weight,
        mode: GoalMode::Integral(terms),
    })
}

/// The index of a reference column, or an error naming the goal.
pub(super) fn column(goal: &str, reference: &Reference, column: &str) -> Result<usize, MskError> {
    reference.column(column).ok_or_else(|| MskError::Goal {
        goal: goal.into(),
        message: format!("the reference has no column `{column}`"),
    })
}
