//! The musculoskeletal problem layer, between the generic optimal-control engine (`ocp`) with
//! the model functions (`model`) below, and the studies above (Moco's `MocoProblem` +
//! `MocoCasOCProblem` in one crate).
//!
//! A study describes *what* to simulate:
//! - a [`MskModel`]: the multibody model, its actuators ([`model::muscle::DeGrooteMuscle`]s with
//!   polynomial geometry, [`model::elements::CoordinateActuator`]s for reserves and upper-limb
//!   joints, [`model::elements::RotationalSpring`]s at the MTPs), foot–ground contact
//!   ([`FootContact`]) and air drag;
//! - [`Goal`]s, each a set of weighted squared signals built by one file of [`goals`];
//! - bounds by name ([`BoundsRules`], explicit > pattern > the layer's default);
//!
//! and [`MskProblem::new`] turns it into one [`ocp::OcpProblem`] with one [`ocp::OcpFunctions`]
//! implementation ([`MskProblem`]), laid out in named blocks ([`Layout`]), so that no study
//! computes an index by hand and solutions are read by name.
//!
//! **Dynamics** (the 2022 paper's Table 1): states x = [q, v, F̃T, a], controls u = [u_act,
//! u_v̇, u_F̃T, u_ȧ, u_GRF] (u_act: every coordinate actuator, reserves and upper-limb joints, in
//! the model's order). The differential equations are linear (eq. 1.1–1.4: q̇ = v, v̇ = u_v̇,
//! F̃̇T = u_F̃T, ȧ = u_ȧ) and every nonlinear equation is an algebraic path constraint at interval
//! starts: the skeletal dynamics (eq. 1.5) as an inverse-dynamics residual, the Hill equilibrium
//! (eq. 1.6), the activation-dynamics inequalities (eq. 1.7–1.8) and the ground-reaction
//! consistency (eq. 1.9). A model without muscles is the torque-driven implicit formulation
//! (q̈ as controls and an inverse-dynamics residual), or with [`DynamicsForm::Explicit`] the
//! 2018 abstract's explicit one (q̈ by forward dynamics). Free contact parameters
//! ([`FreeContact`]) are the problem's static parameters.
//!
//! **OpenSim Moco's formulation** (its 2D walking example, `validation::moco2d`): rigid-tendon
//! [`PathMuscle`]s on the model's geometry paths with explicit activation dynamics, contact
//! spheres with their own parameters and half-space ([`OwnContact`]) applied directly
//! ([`GrfControls::None`]), explicit dynamics, and [`Periodicity`] rows between the two ends.

pub mod contact;
pub mod goals;
pub mod layout;
pub mod model;
pub mod path_muscle;
pub mod periodicity;
pub mod problem;
pub mod reference;

pub use contact::{FootContact, FreeContact, GrfControls, OwnContact, StudySphere};
pub use goals::{Goal, Signal, Term};
pub use layout::{Block, Counts, Layout};
pub use model::{DynamicsForm, MskModel, MuscleActuator};
pub use path_muscle::{ExplicitActivation, PathMuscle};
pub use periodicity::{EndVariable, Periodicity};
pub use problem::{BoundsRules, MskProblem, PathGroup, ReferenceClock};
pub use reference::Reference;

/// Errors of the layer: every message names the element (coordinate, muscle, actuator, goal).
#[derive(Debug, thiserror::Error)]
pub enum MskError {
    #[error("coordinate `{0}` is not in the model")]
    UnknownCoordinate(String),
    #[error("muscle `{muscle}`: {message}")]
    Muscle { muscle: String, message: String },
    #[error("actuator `{actuator}`: {message}")]
    Actuator { actuator: String, message: String },
    #[error("goal `{goal}`: {message}")]
    Goal { goal: String, message: String },
    #[error("reference: {0}")]
    Reference(String),
    #[error("bounds of `{name}`: {message}")]
    Bounds { name: String, message: String },
}
