//! The goal library (Moco's `MocoGoal`s, one file each). A goal is a list of [`Term`]s; the
//! framework ([`crate::MskProblem`]) applies the goal's weight and each term's normalisation the
//! same way for every goal: an integral goal adds ∫ w w_k ((s − ŝ(t)) / n)² dt per term, s the
//! term's [`Signal`], ŝ its tracked column of the problem's [`crate::Reference`] (absent: 0),
//! n its normalisation and w_k its own factor (1 unless the goal weighs its terms, as Moco's
//! `setWeightForState`); the final-time goal adds w t_f. Each term is its own integral, so
//! the per-point gradient of the objective stays sparse and the report can list every term.

mod control_minimisation;
mod coordinate_tracking;
mod effort;
mod final_time;
mod grf_tracking;
mod net_moment_tracking;

pub use control_minimisation::{control_minimisation, selected_control_minimisation};
pub use coordinate_tracking::{coordinate_tracking, speed_tracking, TrackedCoordinate};
pub use effort::activation_effort;
pub use final_time::final_time;
pub use grf_tracking::{grf_tracking, TrackedGrf};
pub use net_moment_tracking::{net_moment_tracking, TrackedMoment};

use crate::{MskError, Reference};

/// What a tracking term is built from: name, signal, tracked column, normalisation, factor.
pub(crate) struct Tracked {
    pub name: String,
    pub signal: Signal,
    pub column: String,
    pub normalisation: f64,
    pub weight: f64,
}

/// A goal of terms that each track one reference column; an error names the goal and a missing
/// column.
pub(crate) fn tracking_goal(
    name: &str,
    weight: f64,
    reference: &Reference,
    terms: impl Iterator<Item = Tracked>,
) -> Result<Goal, MskError> {
    let terms = terms
        .map(|t| {
            let Tracked {
                name: term,
                signal,
                column,
                normalisation,
                weight,
            } = t;
            let target = reference.column(&column).ok_or_else(|| MskError::Goal {
                goal: name.into(),
                message: format!("the reference has no column `{column}`"),
            })?;
            Ok(Term {
                name: term,
                signal,
                target: Some(target),
                normalisation,
                weight,
            })
        })
        .collect::<Result<_, MskError>>()?;
    Ok(Goal::integral(name, weight, terms))
}

/// What a term measures at a collocation point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Signal {
    /// A state, by index in x (read through a [`crate::Layout`] block).
    State(usize),
    /// A control, by index in u.
    Control(usize),
    /// The net generalised force of the force elements on a coordinate (muscles, coordinate
    /// actuators, springs; τ of eq. 1.5), by model coordinate index.
    NetMoment(usize),
    /// A foot's ground reaction force along an axis (0 x, 1 y, 2 z) as the GRF controls carry
    /// it: the sum of the foot's u_GRF ([`crate::GrfControls`]), by foot index.
    FootGrf { foot: usize, axis: usize },
}

/// One weighted squared signal of a goal.
#[derive(Clone, Debug, PartialEq)]
pub struct Term {
    /// The OpenSim name of what is measured (`hip_flexion_r`, `grf_r_y`, `soleus_r_activation`).
    pub name: String,
    pub signal: Signal,
    /// Column of the problem's reference tracked by the term; `None` minimises the signal.
    pub target: Option<usize>,
    /// Normalisation n (> 0) in the signal's units.
    pub normalisation: f64,
    /// The term's factor w_k (≥ 0) on the goal's weight.
    pub weight: f64,
}

/// Integral of squared terms, or the final time.
#[derive(Clone, Debug, PartialEq)]
pub enum GoalMode {
    Integral(Vec<Term>),
    FinalTime,
}

/// A named, weighted goal.
#[derive(Clone, Debug, PartialEq)]
pub struct Goal {
    pub name: String,
    pub weight: f64,
    pub mode: GoalMode,
}

impl Goal {
    /// An integral goal of `terms`.
    pub fn integral(name: &str, weight: f64, terms: Vec<Term>) -> Self {
        Self {
            name: name.into(),
            weight,
            mode: GoalMode::Integral(terms),
        }
    }

    /// Checks the weight and every normalisation.
    pub fn validate(&self) -> Result<(), MskError> {
        let bad = |message: String| {
            Err(MskError::Goal {
                goal: self.name.clone(),
                message,
            })
        };
        if !(self.weight.is_finite() && self.weight >= 0.0) {
            return bad(format!("weight {} must be finite and ≥ 0", self.weight));
        }
        if let GoalMode::Integral(terms) = &self.mode {
            for t in terms {
                if !(t.normalisation.is_finite() && t.normalisation > 0.0) {
                    return bad(format!(
                        "term `{}`: normalisation {} must be finite and > 0",
                        t.name, t.normalisation
                    ));
                }
                if !(t.weight.is_finite() && t.weight >= 0.0) {
                    return bad(format!(
                        "term `{}`: factor {} must be finite and ≥ 0",
                        t.name, t.weight
                    ));
                }
            }
        }
        Ok(())
    }

    pub fn terms(&self) -> &[Term] {
        match &self.mode {
            GoalMode::Integral(t) => t,
            GoalMode::FinalTime => &[],
        }
    }

    /// Whether some term needs the net moments (muscle geometry) at every point.
    pub fn needs_net_moments(&self) -> bool {
        self.terms()
            .iter()
            .any(|t| matches!(t.signal, Signal::NetMoment(_)))
    }
}
