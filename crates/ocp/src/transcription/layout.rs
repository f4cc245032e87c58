//! Where every NLP variable and constraint row lives: the variables of each state node,
//! control slot and collocation point, the parameters and the final time, in that order
//! within each mesh step; their bounds and starting values; what each row is; and the point
//! kinds, whose inputs are those variables.
//!
//! Trapezoidal: states, controls (and ẋ if implicit) at each of the N + 1 mesh nodes. Flipped
//! Radau of degree d: states at each interval start and at its d collocation points, the last
//! of which is the next interval's start (one shared variable, so continuity holds by
//! construction); controls once per interval; ẋ at the collocation points.

use super::evaluation::{blocks, kind_sizes, Block};
use super::scaling::centre_and_range;
use super::scheme::Scheme;
use crate::collocation::Collocation;
use crate::problem::{Bounds, DynamicsForm, FinalTime, Guess, OcpProblem};
use crate::OcpError;

/// What one point kind evaluates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum KindFn {
    /// A mesh/collocation point: dynamics (F, residuals, integrands) and/or path constraints.
    Node { dynamics: bool, path: bool },
    /// The phase ends: Mayer terms and boundary constraints.
    Endpoints,
}

/// Problem dimensions used by the evaluators.
#[derive(Clone, Debug)]
pub(super) struct Dims {
    /// Implicit form: the states whose ẋ are NLP variables (the others are explicit).
    pub(super) implicit_states: Vec<usize>,
    pub(super) nx: usize,
    pub(super) nu: usize,
    pub(super) np: usize,
    pub(super) nres: usize,
    pub(super) nl: usize,
    pub(super) nc: usize,
    pub(super) nm: usize,
    pub(super) nb: usize,
    pub(super) implicit: bool,
    pub(super) tf_free: bool,
    pub(super) t0: f64,
    pub(super) tf_fixed: f64,
}

impl Dims {
    /// The problem's dimensions, its implicit states and its final time (the guess's when
    /// free); a problem without states is an error.
    pub(super) fn new(problem: &OcpProblem, guess: &Guess) -> Result<Self, OcpError> {
        let (tf_free, tf_fixed) = match problem.final_time {
            FinalTime::Fixed(tf) => (false, tf),
            FinalTime::Free { guess: g, .. } => (true, guess.final_time.unwrap_or(g)),
        };
        let (nres, implicit_states) = match &problem.dynamics {
            DynamicsForm::Explicit => (0, vec![]),
            DynamicsForm::Implicit {
                residuals,
                explicit,
                ..
            } => (
                residuals.len(),
                (0..problem.states.len())
                    .filter(|s| !explicit.contains(s))
                    .collect(),
            ),
        };
        let dims = Dims {
            implicit_states,
            nx: problem.states.len(),
            nu: problem.controls.len(),
            np: problem.parameters.len(),
            nres,
            nl: problem.integrals.len(),
            nc: problem.path.len(),
            nm: problem.endpoint_terms.len(),
            nb: problem.boundary.len(),
            implicit: problem.is_implicit(),
            tf_free,
            t0: problem.initial_time,
            tf_fixed,
        };
        if dims.nx == 0 {
            return Err(OcpError::BadProblem("the problem has no states".into()));
        }
        Ok(dims)
    }
}

/// One dual pass: block index, (column, lane) seeds, nonzeros yielded.
pub(super) type Pass = (usize, Vec<(u32, u8)>, Vec<u32>);

/// A class of points sharing layout, sparsity and colouring.
pub(super) struct Kind {
    pub(super) func: KindFn,
    pub(super) n_in: usize,
    pub(super) n_out: usize,
    /// Local sparsity, sorted by (row, col).
    pub(super) nz_row: Vec<u32>,
    pub(super) nz_col: Vec<u32>,
    pub(super) nz_lane: Vec<u8>,
    /// CSR offsets of nonzeros by output row (n_out + 1).
    pub(super) row_start: Vec<u32>,
    /// The user functions evaluated, with output ranges.
    pub(super) blocks: Vec<(Block, usize, usize)>,
    /// Per dual pass: the block (index into `blocks`), (column, lane) seeds, the nonzeros it
    /// yields. A block's first pass also yields its values.
    pub(super) passes: Vec<Pass>,
    /// Per point: NLP variable of each input (n_in per point).
    pub(super) inputs: Vec<u32>,
    /// Per point: normalised time τ.
    pub(super) tau: Vec<f64>,
    /// Per point: a label for messages ("collocation point 2 of interval 5").
    pub(super) labels: Vec<String>,
}

impl Kind {
    /// A kind without points, its sparsity not yet detected.
    fn empty(dims: &Dims, func: KindFn) -> Self {
        let (n_in, n_out) = kind_sizes(dims, func);
        Kind {
            func,
            n_in,
            n_out,
            nz_row: vec![],
            nz_col: vec![],
            nz_lane: vec![],
            row_start: vec![],
            blocks: blocks(dims, func),
            passes: vec![],
            inputs: vec![],
            tau: vec![],
            labels: vec![],
        }
    }
    pub(super) fn num_points(&self) -> usize {
        self.tau.len()
    }
    pub(super) fn nnz(&self) -> usize {
        self.nz_row.len()
    }
}

/// The kind of the dynamic points (mesh nodes or collocation points): always the first.
pub(super) const DYNAMIC_KIND: u16 = 0;

/// Which kinds the path rows (Radau: at interval starts, a kind of their own) and the
/// endpoint terms are read from.
#[derive(Clone, Copy, Debug)]
pub(super) struct KindIds {
    pub(super) path: Option<u16>,
    pub(super) endpoints: u16,
}

/// What an NLP variable is (for names, bounds, the solution tables).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum VarCat {
    State { state: u32, node: u32 },
    Control { control: u32, at: u32 },
    Derivative { state: u32, point: u32 },
    Parameter(u32),
    FinalTime,
}

/// What a constraint row is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum RowCat {
    Defect { state: u32, at: u32 },
    Residual { residual: u32, point: u32 },
    Path { constraint: u32, point: u32 },
    Boundary(u32),
}

/// Where things live in the NLP: what each variable and row is, the first variable of each
/// block, and the normalised time of every node and point.
pub(crate) struct Layout {
    pub(super) vars: Vec<VarCat>,
    /// Filled by the scheme's rows ([`Scheme::constraint_rows`]).
    pub(super) rows: Vec<RowCat>,
    /// First variable of the states at each state node.
    pub(crate) x_node: Vec<u32>,
    /// First variable of the controls at each control slot.
    pub(crate) u_at: Vec<u32>,
    /// First variable of the implicit states' ẋ at each dynamic point.
    pub(crate) xd_at: Vec<u32>,
    pub(crate) p_start: u32,
    pub(crate) tf_var: Option<u32>,
    /// Normalised times of the state nodes, the control slots, the dynamic points (where F is
    /// evaluated), the path points (Radau's interval starts; empty for trapezoidal, whose path
    /// rows are at the dynamic points) and the defect rows.
    pub(crate) node_tau: Vec<f64>,
    pub(crate) control_tau: Vec<f64>,
    pub(crate) dyn_tau: Vec<f64>,
    pub(crate) path_tau: Vec<f64>,
    pub(crate) defect_tau: Vec<f64>,
}

/// The state node, control slot and label of each dynamic and path point, from which the
/// point kinds take their inputs.
#[derive(Default)]
pub(super) struct PointPlacement {
    dyn_node: Vec<usize>,
    dyn_control: Vec<usize>,
    dyn_label: Vec<String>,
    path_node: Vec<usize>,
    path_control: Vec<usize>,
    path_label: Vec<String>,
}

/// Per NLP variable, in physical units: bounds, scaling centre and range, starting value.
pub(super) struct VariableValues {
    pub(super) xl: Vec<f64>,
    pub(super) xu: Vec<f64>,
    pub(super) center: Vec<f64>,
    pub(super) range: Vec<f64>,
    pub(super) x0: Vec<f64>,
}

impl Layout {
    /// Places the variables of every node, point, parameter and the final time, as the scheme
    /// lays them out, and records where the dynamic and path points take their inputs.
    pub(super) fn place_variables(dims: &Dims, scheme: &Scheme) -> (Self, PointPlacement) {
        let mut layout = Layout {
            vars: vec![],
            rows: vec![],
            x_node: vec![],
            u_at: vec![],
            xd_at: vec![],
            p_start: 0,
            tf_var: None,
            node_tau: vec![],
            control_tau: vec![],
            dyn_tau: vec![],
            path_tau: vec![],
            defect_tau: vec![],
        };
        let mut points = PointPlacement::default();
        match &scheme.radau {
            None => layout.place_trapezoidal(&mut points, dims, &scheme.mesh),
            Some(c) => layout.place_radau(&mut points, dims, &scheme.mesh, c),
        }
        layout.p_start = layout.alloc(dims.np, VarCat::Parameter);
        if dims.tf_free {
            layout.tf_var = Some(layout.alloc(1, |_| VarCat::FinalTime));
        }
        (layout, points)
    }

    /// Appends `count` variables, the i-th being `cat(i)`; returns the first one's index.
    fn alloc(&mut self, count: usize, cat: impl Fn(u32) -> VarCat) -> u32 {
        let start = self.vars.len() as u32;
        for i in 0..count {
            self.vars.push(cat(i as u32));
        }
        start
    }

    /// The ẋ variables of the implicit states at dynamic point `point`.
    fn alloc_derivatives(&mut self, dims: &Dims, point: u32) {
        let states = &dims.implicit_states;
        let first = self.alloc(states.len(), |k| VarCat::Derivative {
            state: states[k as usize] as u32,
            point,
        });
        self.xd_at.push(first);
    }

    /// Trapezoidal: states, controls and ẋ at every mesh node, each node a dynamic point.
    fn place_trapezoidal(&mut self, points: &mut PointPlacement, dims: &Dims, mesh: &[f64]) {
        let n_int = mesh.len() - 1;
        for (k, &tau) in mesh.iter().enumerate() {
            let q = k as u32;
            let first = self.alloc(dims.nx, |s| VarCat::State { state: s, node: q });
            self.x_node.push(first);
            let first = self.alloc(dims.nu, |c| VarCat::Control { control: c, at: q });
            self.u_at.push(first);
            let di = self.dyn_tau.len() as u32;
            if dims.implicit {
                self.alloc_derivatives(dims, di);
            }
            self.node_tau.push(tau);
            self.control_tau.push(tau);
            self.dyn_tau.push(tau);
            points.dyn_node.push(k);
            points.dyn_control.push(k);
            points.dyn_label.push(format!("mesh node {k}"));
            if k < n_int {
                self.defect_tau.push(tau);
            }
        }
    }

    /// Flipped Radau: per interval the start's states and the controls (a path point), then
    /// per collocation point its ẋ and, but for an inner interval's end (the next interval's
    /// start), its states.
    fn place_radau(
        &mut self,
        points: &mut PointPlacement,
        dims: &Dims,
        mesh: &[f64],
        c: &Collocation,
    ) {
        let n_int = mesh.len() - 1;
        let deg = c.nodes.len() - 1;
        for i in 0..n_int {
            let h = mesh[i + 1] - mesh[i];
            let q0 = self.node_tau.len() as u32;
            let first = self.alloc(dims.nx, |s| VarCat::State { state: s, node: q0 });
            self.x_node.push(first);
            self.node_tau.push(mesh[i]);
            let first = self.alloc(dims.nu, |cc| VarCat::Control {
                control: cc,
                at: i as u32,
            });
            self.u_at.push(first);
            self.control_tau.push(mesh[i]);
            self.path_tau.push(mesh[i]);
            points.path_node.push(q0 as usize);
            points.path_control.push(i);
            points.path_label.push(format!("start of interval {i}"));
            for j in 1..=deg {
                let tau = if j == deg {
                    mesh[i + 1]
                } else {
                    mesh[i] + h * c.nodes[j]
                };
                let di = self.dyn_tau.len() as u32;
                if dims.implicit {
                    self.alloc_derivatives(dims, di);
                }
                let q = self.node_tau.len() as u32;
                if j < deg || i == n_int - 1 {
                    let first = self.alloc(dims.nx, |s| VarCat::State { state: s, node: q });
                    self.x_node.push(first);
                    self.node_tau.push(tau);
                }
                // The end point of interval i is node (i+1)·deg, the next start.
                points.dyn_node.push(i * deg + j);
                points.dyn_control.push(i);
                self.dyn_tau.push(tau);
                self.defect_tau.push(tau);
                points
                    .dyn_label
                    .push(format!("collocation point {j} of interval {i}"));
            }
        }
    }

    /// Every variable's bounds (the initial and final bounds of the states intersected in at
    /// the first and last node), scaling centre and range, and starting value: the guess's
    /// column at the variable's time, the slope of the state's column for ẋ without a column
    /// of its own, or a value inside the bounds. A guess outside the bounds is an error naming
    /// variable and time.
    pub(super) fn bounds_and_guess(
        &self,
        problem: &OcpProblem,
        guess: &Guess,
        dims: &Dims,
    ) -> Result<VariableValues, OcpError> {
        let n = self.vars.len();
        let last_node = self.node_tau.len() - 1;
        let tf_bounds = match problem.final_time {
            FinalTime::Fixed(tf) => Bounds::fixed(tf),
            FinalTime::Free { bounds, .. } => bounds,
        };
        let xd_bounds: &[Bounds] = match &problem.dynamics {
            DynamicsForm::Explicit => &[],
            DynamicsForm::Implicit {
                state_derivative_bounds,
                ..
            } => state_derivative_bounds,
        };
        let tf_guess = dims.tf_fixed;
        let mut values = VariableValues {
            xl: vec![0.0; n],
            xu: vec![0.0; n],
            center: vec![0.0; n],
            range: vec![1.0; n],
            x0: vec![0.0; n],
        };
        let duration_guess = tf_guess - problem.initial_time;
        for (j, cat) in self.vars.iter().enumerate() {
            let (bounds, phase, user, name, tau, g): (
                Bounds,
                Bounds,
                Option<f64>,
                String,
                f64,
                Option<f64>,
            ) = match *cat {
                VarCat::State { state, node } => {
                    let s = &problem.states[state as usize];
                    let mut b = s.bounds;
                    if node == 0 {
                        b = b.intersect(&s.initial);
                    }
                    if node as usize == last_node {
                        b = b.intersect(&s.final_);
                    }
                    let tau = self.node_tau[node as usize];
                    (
                        b,
                        s.bounds,
                        s.scale,
                        format!("state `{}`", s.name),
                        tau,
                        guess.sample(&s.name, tau),
                    )
                }
                VarCat::Control { control, at } => {
                    let c = &problem.controls[control as usize];
                    let tau = self.control_tau[at as usize];
                    (
                        c.bounds,
                        c.bounds,
                        c.scale,
                        format!("control `{}`", c.name),
                        tau,
                        guess.sample(&c.name, tau),
                    )
                }
                VarCat::Derivative { state, point } => {
                    let s = &problem.states[state as usize];
                    let b = xd_bounds[state as usize];
                    let tau = self.dyn_tau[point as usize];
                    let explicit = guess.sample(&Guess::derivative_column(&s.name), tau);
                    // Without a column, the slope of the state guess, moved into the bounds.
                    let derived = || {
                        let dt = 1e-4;
                        let a = guess.sample(&s.name, (tau - dt).max(0.0))?;
                        let c = guess.sample(&s.name, (tau + dt).min(1.0))?;
                        let width = (tau + dt).min(1.0) - (tau - dt).max(0.0);
                        Some(((c - a) / (width * duration_guess)).clamp(b.lower, b.upper))
                    };
                    let g = explicit.or_else(derived);
                    (
                        b,
                        b,
                        None,
                        format!("derivative of state `{}`", s.name),
                        tau,
                        g,
                    )
                }
                VarCat::Parameter(p) => {
                    let v = &problem.parameters[p as usize];
                    (
                        v.bounds,
                        v.bounds,
                        v.scale,
                        format!("parameter `{}`", v.name),
                        0.0,
                        guess.parameters.get(&v.name).copied(),
                    )
                }
                VarCat::FinalTime => (
                    tf_bounds,
                    tf_bounds,
                    None,
                    "final time".into(),
                    1.0,
                    Some(tf_guess),
                ),
            };
            values.xl[j] = bounds.lower;
            values.xu[j] = bounds.upper;
            let (c, r) = centre_and_range(&phase, user);
            values.center[j] = c;
            values.range[j] = r;
            let value = g.unwrap_or_else(|| bounds.default_guess());
            // A guess on a bound may come back from the table's interpolation a rounding error
            // outside it: put such values on the bound, reject real excursions.
            let slack = 1e-12 * (1.0 + value.abs());
            let value = if value < bounds.lower && value >= bounds.lower - slack {
                bounds.lower
            } else if value > bounds.upper && value <= bounds.upper + slack {
                bounds.upper
            } else {
                value
            };
            if !bounds.contains(value) {
                return Err(OcpError::GuessOutsideBounds {
                    variable: name,
                    time: problem.initial_time + tau * duration_guess,
                    value,
                    lower: bounds.lower,
                    upper: bounds.upper,
                });
            }
            values.x0[j] = value;
        }
        Ok(values)
    }

    /// A row's group for the multiplier tables.
    pub(crate) fn row_group(&self, r: usize) -> RowGroup {
        match self.rows[r] {
            RowCat::Defect { state, at } => RowGroup::Defect {
                state: state as usize,
                at: at as usize,
            },
            RowCat::Residual { residual, point } => RowGroup::Residual {
                residual: residual as usize,
                point: point as usize,
            },
            RowCat::Path { constraint, point } => RowGroup::Path {
                constraint: constraint as usize,
                point: point as usize,
            },
            RowCat::Boundary(b) => RowGroup::Boundary(b as usize),
        }
    }
}

impl PointPlacement {
    /// The point kinds and their inputs: the dynamic points (with the path constraints when
    /// trapezoidal), Radau's path points at interval starts (when there are path
    /// constraints), and the endpoints (initial and final states and controls).
    pub(super) fn into_kinds(
        self,
        dims: &Dims,
        layout: &Layout,
        scheme: &Scheme,
    ) -> (Vec<Kind>, KindIds) {
        let (nx, nu) = (dims.nx, dims.nu);
        let tf_in: Vec<u32> = layout.tf_var.into_iter().collect();
        let params: Vec<u32> = (0..dims.np as u32).map(|k| layout.p_start + k).collect();
        let node_inputs = |q: usize, c: usize, xd: Option<usize>| -> Vec<u32> {
            let mut v: Vec<u32> = (0..nx as u32).map(|s| layout.x_node[q] + s).collect();
            v.extend((0..nu as u32).map(|k| layout.u_at[c] + k));
            if let Some(di) = xd {
                v.extend((0..dims.implicit_states.len() as u32).map(|k| layout.xd_at[di] + k));
            }
            v.extend(&params);
            v.extend(&tf_in);
            v
        };
        let mut kinds: Vec<Kind> = Vec::new();
        let trap = scheme.radau.is_none();
        let mut dyn_kind = Kind::empty(
            dims,
            KindFn::Node {
                dynamics: true,
                path: trap && dims.nc > 0,
            },
        );
        for (di, (&tau, label)) in layout.dyn_tau.iter().zip(self.dyn_label).enumerate() {
            let xd = dims.implicit.then_some(di);
            dyn_kind
                .inputs
                .extend(node_inputs(self.dyn_node[di], self.dyn_control[di], xd));
            dyn_kind.tau.push(tau);
            dyn_kind.labels.push(label);
        }
        kinds.push(dyn_kind);
        let path = if !trap && dims.nc > 0 {
            let mut k = Kind::empty(
                dims,
                KindFn::Node {
                    dynamics: false,
                    path: true,
                },
            );
            for (pi, (&tau, label)) in layout.path_tau.iter().zip(self.path_label).enumerate() {
                k.inputs
                    .extend(node_inputs(self.path_node[pi], self.path_control[pi], None));
                k.tau.push(tau);
                k.labels.push(label);
            }
            kinds.push(k);
            Some((kinds.len() - 1) as u16)
        } else {
            None
        };
        let last_node = layout.node_tau.len() - 1;
        let mut ends = Kind::empty(dims, KindFn::Endpoints);
        ends.inputs
            .extend((0..nx as u32).map(|s| layout.x_node[0] + s));
        ends.inputs
            .extend((0..nx as u32).map(|s| layout.x_node[last_node] + s));
        let last_control = layout.u_at.len() - 1;
        ends.inputs
            .extend((0..nu as u32).map(|k| layout.u_at[0] + k));
        ends.inputs
            .extend((0..nu as u32).map(|k| layout.u_at[last_control] + k));
        ends.inputs.extend(&params);
        ends.inputs.extend(&tf_in);
        ends.tau.push(1.0);
        ends.labels.push("the endpoints".into());
        kinds.push(ends);
        let endpoints = (kinds.len() - 1) as u16;
        (kinds, KindIds { path, endpoints })
    }
}

/// A row's group for the multiplier tables.
pub(crate) enum RowGroup {
    Defect { state: usize, at: usize },
    Residual { residual: usize, point: usize },
    Path { constraint: usize, point: usize },
    Boundary(usize),
}
