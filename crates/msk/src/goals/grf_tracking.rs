//! Ground-reaction-force tracking (eq. 2, second sum): Σ_n ((u_GRF,n − GRF̂_n) / n_n)² on each
//! foot's GRF controls (summed over the foot's spheres when there is a control per sphere),
//! which eq. 1.9 ties to the contact model.

use super::{tracking_goal, Goal, Signal, Tracked};
use crate::{MskError, Reference};

/// One tracked component: foot index, axis (0 x, 1 y, 2 z), its column, normalisation (N) and
/// factor on the goal's weight (e.g. the vertical component weighed more than the shear).
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedGrf {
    pub foot: usize,
    pub axis: usize,
    pub name: String,
    pub column: String,
    pub normalisation: f64,
    pub weight: f64,
}

/// The goal; a foot or axis the problem does not have is refused by
/// [`crate::MskProblem::add_goal`].
pub fn grf_tracking(
    name: &str,
    weight: f64,
    reference: &Reference,
    tracked: &[TrackedGrf],
) -> Result<Goal, MskError> {
    tracking_goal(
        name,
        weight,
        reference,
        tracked.iter().map(|t| Tracked {
            name: t.name.clone(),
            signal: Signal::FootGrf {
                foot: t.foot,
                axis: t.axis,
            },
            column: t.column.clone(),
            normalisation: t.normalisation,
            weight: t.weight,
        }),
    )
}
