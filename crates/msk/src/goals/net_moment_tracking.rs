//! Net-moment tracking with a mask (eq. 2, third sum; eq. 10 of the predictive simulations,
//! where the "free" moments are left out): Σ_k ((τ_k − τ̂_k) / n_k)², τ_k the net generalised
//! force of the force elements on coordinate k.

use super::{tracking_goal, Goal, Signal, Tracked};
use crate::{MskError, Reference};

/// One tracked coordinate's moment: model index, name, reference column, normalisation (N·m).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedMoment {
    pub coordinate: usize,
    pub name: String,
    pub column: String,
    pub normalisation: f64,
}

pub fn net_moment_tracking(
    name: &str,
    weight: f64,
    reference: &Reference,
    tracked: &[TrackedMoment],
) -> Result<Goal, MskError> {
    tracking_goal(
        name,
        weight,
        reference,
        tracked.iter().map(|t| Tracked {
            name: t.name.clone(),
            signal: Signal::NetMoment(t.coordinate),
            column: t.column.clone(),
            normalisation: t.normalisation,
            weight: 1.0,
        }),
    )
}
