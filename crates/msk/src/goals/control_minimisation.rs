//! Control minimisation (eq. 4 of the 2022 paper): Σ (u / n)² over a block of controls, n the
//! control's bound or a data range.

use super::{Goal, Signal, Term};
use crate::{Block, MskError};

/// `names[k]` and `normalisations[k]` belong to the block's `k`-th control.
pub fn control_minimisation(
    name: &str,
    weight: f64,
    block: Block,
    names: &[String],
    normalisations: &[f64],
) -> Result<Goal, MskError> {
    if names.len() != block.len || normalisations.len() != block.len {
        return Err(MskError::Goal {
            goal: name.into(),
            message: format!(
                "{} names and {} normalisations for a block of {} controls",
                names.len(),
                normalisations.len(),
                block.len
            ),
        });
    }
    let terms = (0..block.len)
        .map(|k| Term {
            name: names[k].clone(),
            signal: Signal::Control(block.at(k)),
            target: None,
            normalisation: normalisations[k],
            weight: 1.0,
        })
        .collect();
    Ok(Goal::integral(name, weight, terms))
}

/// Control minimisation over chosen controls: (control index, e.g. `layout.actuators.at(k)`;
/// name; normalisation) each (the 2018 stance's penalty on the pelvis residuals).
pub fn selected_control_minimisation(
    name: &str,
    weight: f64,
    controls: &[(usize, String, f64)],
) -> Goal {
    let terms = controls
        .iter()
        .map(|(c, term, normalisation)| Term {
            name: term.clone(),
            signal: Signal::Control(*c),
            target: None,
            normalisation: *normalisation,
            weight: 1.0,
        })
        .collect();
    Goal::integral(name, weight, terms)
}
