//! Ground-reaction-force tracking (eq. 2, second sum): Σ_n ((u_GRF,n − GRF̂_n) / n_n)² on the
//! GRF controls, which eq. 1.9 ties to the contact model.

use super::{tracking_goal, Goal, Signal};
use crate::{Layout, MskError, Reference};

/// One tracked component: foot index, axis (0 x, 1 y, 2 z), its column and normalisation (N).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedGrf {
    pub foot: usize,
    pub axis: usize,
    pub name: String,
    pub column: String,
    pub normalisation: f64,
}

pub fn grf_tracking(
    name: &str,
    weight: f64,
    layout: &Layout,
    reference: &Reference,
    tracked: &[TrackedGrf],
) -> Result<Goal, MskError> {
    if let Some(t) = tracked
        .iter()
        .find(|t| t.axis > 2 || 3 * t.foot + t.axis >= layout.grf.len)
    {
        return Err(MskError::Goal {
            goal: name.into(),
            message: format!(
                "term `{}`: no GRF control for foot {} axis {}",
                t.name, t.foot, t.axis
            ),
        });
    }
    tracking_goal(
        name,
        weight,
        reference,
        tracked.iter().map(|t| {
            (
                t.name.clone(),
                Signal::Control(layout.grf.at(3 * t.foot + t.axis)),
                t.column.clone(),
                t.normalisation,
            )
        }),
    )
}
