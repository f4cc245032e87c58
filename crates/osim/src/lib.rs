//! OpenSim and motion-capture file formats.

pub mod model_reader;

pub mod c3d;
pub mod external_loads;
pub mod setup;
/// The time-series table and its `.sto`/`.mot`/CSV text (the `table` crate).
pub use ::table;
pub mod text;
pub mod trc;
