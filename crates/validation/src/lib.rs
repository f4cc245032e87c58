//! Validations of sprintsim against other tools, not studies of the papers: OpenSim Moco's 2D
//! walking tracking example ([`moco2d`]), solved here and compared with Moco's own solution.
//! The outputs every study shares (report, plots, trajectory tables) come from `sprint`.

pub mod moco2d;
