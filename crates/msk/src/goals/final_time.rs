//! Final time (eq. 9 of the 2022 paper's predictive simulations, J_Time = w t_f).

use super::{Goal, GoalMode};

pub fn final_time(name: &str, weight: f64) -> Goal {
    Goal {
        name: name.into(),
        weight,
        mode: GoalMode::FinalTime,
    }
}
