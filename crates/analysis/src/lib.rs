//! Analyses of measured motion: inverse kinematics, inverse dynamics, coordinate trajectories
//! from motion files, and stance detection with per-foot GRF assembly.

pub mod events;
pub mod ik;
pub mod inverse_dynamics;
pub mod motion;
