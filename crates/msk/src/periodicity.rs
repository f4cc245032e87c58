//! Periodicity boundary constraints (OpenSim Moco's `MocoPeriodicityGoal` as a constraint):
//! a variable's value at the initial time equals another's (or its own) at the final time,
//! x_a(t₀) − x_b(t_f) = 0, for states and for controls (Moco's `addControlPair`: the first and
//! last controls of the mesh). A gait cycle's left–right symmetry pairs `_r` with `_l`.

/// A state or a control, by index in x or u.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndVariable {
    State(usize),
    Control(usize),
}

/// One periodicity row: `initial` at t₀ minus `last` at t_f, named
/// `periodic <initial name> -> <final name>`.
#[derive(Clone, Debug, PartialEq)]
pub struct Periodicity {
    pub name: String,
    pub initial: EndVariable,
    pub last: EndVariable,
}
