//! placeholder
pub mod events;
pub mod ik;
pub mod motion;
pub mod inverse_dynamics;
