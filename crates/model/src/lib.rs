//! The musculoskeletal model: an immutable [`multibody::Model`] description and a per-evaluation
//! `Data<T>` workspace, with free-function algorithms generic over [`spatial::Scalar`].

pub mod multibody;
pub use multibody::{BodyId, CoordId, Data, JointId, Model};

pub mod contact;
pub mod elements;
pub mod muscle;
pub mod path;
