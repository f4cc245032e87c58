//! OpenSim and motion-capture file formats.

pub mod model_reader;

pub mod c3d;
pub mod external_loads;
pub mod setup;
pub mod table;
pub mod text;
pub mod trc;
