//! Muscle effort (eq. 3 of the 2022 paper): Σ_i F_max,i a_i² / Σ_i F_max,i, written as squared
//! terms a_i / n_i with n_i = √(Σ F_max / F_max,i).

use super::{Goal, Signal, Term};
use crate::{Layout, MskModel};

pub fn activation_effort(name: &str, weight: f64, model: &MskModel, layout: &Layout) -> Goal {
    let total = model.total_max_isometric_force();
    let terms = model
        .muscles
        .iter()
        .enumerate()
        .map(|(m, mu)| Term {
            name: format!("{}_activation", mu.muscle.name),
            signal: Signal::State(layout.activation.at(m)),
            target: None,
            normalisation: (total / mu.muscle.max_isometric_force).sqrt(),
            weight: 1.0,
        })
        .collect();
    Goal::integral(name, weight, terms)
}
