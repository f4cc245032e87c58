//! Tables: OpenSim .sto/.mot (both header generations) and CSV.
