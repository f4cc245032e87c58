//! 3-D spatial algebra over a generic scalar.
//!
//! Conventions (Simbody/OpenSim, Featherstone):
//! - Spatial vectors are **angular first, linear second**: a motion is `(ω, v)`, a force is
//!   `(τ, f)`; both are expressed in a stated frame and, for the linear part, about that
//!   frame's origin.
//! - A [`Transform`] `world_from_body` maps body coordinates to world coordinates:
//!   `p_in_world = R · p_in_body + t`.
//! - Rotations are proper orthogonal 3×3 matrices stored row-major.
//!
//! Everything is generic over [`Scalar`], implemented for `f64` and for [`Dual<N>`].

pub mod linalg;
mod mat3;
mod scalar;
mod spatial_vec;
pub mod tape;
mod transform;
mod vec3;

pub use mat3::Mat3;
pub use scalar::{Dual, Scalar};
pub use spatial_vec::{Force, Inertia, Motion};
pub use transform::Transform;
pub use vec3::Vec3;
