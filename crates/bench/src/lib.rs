//! Benchmark of the paper's problem shape (`sprintsim bench` calls [`run_benchmark`]).
//!
//! A synthetic, muscle-driven tracking problem with the dimensions of the 2022 paper: 37 degrees
//! of freedom in a gait2392-like tree (pelvis 6, two legs of 7, lumbar 3, two arms of 7), skeletal
//! dynamics M(q) q̈ + c(q, q̇) + g(q) − τ = 0 with M coupling every dof to its ancestors and
//! descendants (as a real mass matrix does), muscles with activation and tendon-force states
//! spanning 1–3 joints of one branch, a Hill-type equilibrium path constraint at interval starts,
//! contact-like forces depending on static parameters, and a tracking + effort + acceleration
//! objective. Flipped Radau-3 on 150 intervals by default. IPOPT runs a fixed number of
//! iterations; the report splits the time per iteration into derivative evaluation, value
//! evaluation and IPOPT's own work.
//!
//! Three [`Formulation`]s of the same model: the 2022 paper's (default; Table 1 and "Dynamics
//! formulation": linear first-order dynamics eq. 1.1–1.4 at the collocation points, every
//! nonlinear equation a path constraint at interval starts), and two heavier ones kept for
//! comparison (q̈ variables with inverse-dynamics residuals at every collocation point; every ẋ a
//! variable with a residual).

// Index loops over parallel arrays (dofs, muscles, lanes) read as the equations they implement.
#![allow(clippy::needless_range_loop)]

use ocp::{
    Bounds, ConstraintInfo, DynamicsForm, Endpoints, FinalTime, Guess, HessianMode, IpoptSettings,
    IpoptSolver, IterationInfo, Nlp, NlpSolver, OcpError, OcpFunctions, OcpProblem, OcpSettings,
    Point, ProgressSink, SolveControl, Transcribed, Transcription,
};
use serde::Serialize;
use spatial::Scalar;
use std::time::Instant;

const DOFS: usize = 37;
/// First dof and length of each branch: right leg, left leg, lumbar, right arm, left arm.
const BRANCHES: [(usize, usize); 5] = [(6, 7), (13, 7), (20, 3), (23, 7), (30, 7)];
/// Muscle-to-branch assignment cycle (legs carry most muscles, as in gait2392).
const MUSCLE_BRANCH: [usize; 7] = [0, 1, 0, 1, 2, 3, 4];
const STRIDE_TIME: f64 = 0.7;

/// How the benchmark's dynamics are transcribed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Formulation {
    /// The 2022 paper's (Table 1): states [q, v, a, F̃T], controls u_ȧ, u_F̃T, reserves, u_v̇ and
    /// u_GRF constant per interval; explicit linear dynamics q̇ = v, v̇ = u_v̇, ȧ = u_ȧ,
    /// F̃̇T = u_F̃T (eq. 1.1–1.4) at the collocation points; skeletal dynamics (eq. 1.5, with
    /// q̈ = u_v̇), Hill equilibrium (eq. 1.6), activation-dynamics inequalities (eq. 1.7–1.8) and
    /// ground-reaction consistency (eq. 1.9) as path constraints at interval starts only.
    Paper,
    /// q̈ are variables at every collocation point with the inverse-dynamics residual there;
    /// q̇ = v, excitation-driven activation dynamics and tendon-force rates explicit.
    SemiImplicit,
    /// Every ẋ a variable at every collocation point, with a residual for each state.
    Implicit,
}

/// Activation time constant τ_a of eq. 1.8 of the 2022 paper (s).
const TAU_ACTIVATION: f64 = 0.015;
/// Deactivation time constant τ_d of eq. 1.7 of the 2022 paper (s).
const TAU_DEACTIVATION: f64 = 0.060;
/// Feet carrying the contact forces (right, left): the ground-reaction controls u_GRF.
const FEET: usize = 2;

/// Benchmark size (defaults: the 2022 paper's problem shape).
#[derive(Clone, Debug, Serialize)]
pub struct BenchConfig {
    pub muscles: usize,
    /// Static parameters (contact-sphere-like), entering the pelvis and foot dofs.
    pub parameters: usize,
    /// Whether those parameters are design variables (the 2018 abstract's calibration). The
    /// 2022 paper fixes the sphere positions, stiffness and damping at a previous tracking
    /// simulation's values ("Musculoskeletal model"), so by default they are fixed (bounds
    /// lower = upper, which IPOPT removes from the NLP); free, they couple every interval.
    pub free_parameters: bool,
    pub intervals: usize,
    pub degree: usize,
    /// IPOPT iterations to run (the solve is stopped there); 0 times the evaluations only.
    pub iterations: usize,
    /// Threads for point evaluation (0: one per core).
    pub threads: usize,
    pub formulation: Formulation,
    /// IPOPT options (`max_iter` is set from `iterations`). Default: the library's defaults
    /// plus [`bench_ipopt_settings`]'s MUMPS ordering and scaling choices.
    pub ipopt: IpoptSettings,
    /// The Hessian the solve uses; with [`HessianMode::Exact`] one exact Hessian evaluation is
    /// timed too.
    pub hessian: HessianMode,
}

/// The library's IPOPT defaults with the choices `sprintsim bench` found faster on the paper
/// formulation (the figures are in `docs/performance.md`):
/// - METIS ordering (`mumps_pivot_order 5`) instead of MUMPS's automatic choice;
/// - no MUMPS column permutation/scaling (`mumps_permuting_scaling 0`; the same iterates, less
///   CPU per factorisation);
/// - the limited-memory Hessian's low-rank part as 2m extra rows of the KKT matrix
///   (`limited_memory_aug_solver extended`) instead of IPOPT's Sherman–Morrison–Woodbury
///   update, which costs 2m + 1 = 13 single right-hand-side MUMPS solves per iteration (IPOPT
///   3.11's MUMPS interface solves one at a time). Extended: fewer solves and a larger factor
///   (the 2m dense columns); the same iterates. On KKT systems of a few thousand rows (the
///   studies in `examples/`) it does not pay, so it is not the library's default.
pub fn bench_ipopt_settings() -> IpoptSettings {
    let mut s = IpoptSettings::default();
    s.set_int("mumps_pivot_order", 5)
        .set_int("mumps_permuting_scaling", 0)
        .set_str("limited_memory_aug_solver", "extended");
    s
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            muscles: 92,
            parameters: 38,
            free_parameters: false,
            intervals: 150,
            degree: 3,
            iterations: 20,
            threads: 0,
            formulation: Formulation::Paper,
            ipopt: bench_ipopt_settings(),
            hessian: HessianMode::LimitedMemory,
        }
    }
}

/// Benchmark figures (seconds).
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    pub config: BenchConfig,
    pub variables: usize,
    pub constraints: usize,
    pub jacobian_nonzeros: usize,
    /// (kind, points, inputs, outputs, nonzeros, dual passes) per point kind.
    pub point_kinds: Vec<(String, usize, usize, usize, usize, usize)>,
    /// Transcription, sparsity detection and scaling.
    pub setup_s: f64,
    /// One full Jacobian + gradient evaluation, mean of 5 (wall time).
    pub jacobian_evaluation_s: f64,
    /// The same in CPU seconds summed over the evaluation threads.
    pub jacobian_evaluation_cpu_s: f64,
    /// One value evaluation (f and g), mean of 5.
    pub function_evaluation_s: f64,
    /// Exact Hessian (`hessian = Exact` only; 0 otherwise): lower-triangle nonzeros, per point
    /// kind (local nonzeros, reverse sweeps), one evaluation's wall and CPU time (mean of 5).
    pub hessian_nonzeros: usize,
    pub hessian_point_kinds: Vec<(usize, usize)>,
    pub hessian_evaluation_s: f64,
    pub hessian_evaluation_cpu_s: f64,
    pub iterations: usize,
    pub solve_s: f64,
    pub per_iteration_s: f64,
    pub derivative_per_iteration_s: f64,
    pub function_per_iteration_s: f64,
    /// Exact Hessian evaluations per iteration (0 with the limited-memory Hessian).
    pub hessian_per_iteration_s: f64,
    pub ipopt_per_iteration_s: f64,
    /// CPU seconds per iteration of the solving thread (IPOPT's own work; evaluations run on
    /// the pool threads).
    pub ipopt_cpu_per_iteration_s: f64,
    /// Wall time per iteration after iteration 0, which carries the one-time work (MUMPS's
    /// ordering and symbolic factorisation, the first factorisation): the figure a long solve
    /// approaches. NaN when fewer than two iterations ran.
    pub steady_per_iteration_s: f64,
    pub status: String,
}

/// CPU seconds used by the process (all threads) and by the calling thread, from
/// `getrusage(2)` (Linux; NaN elsewhere). The machine may be shared, so CPU time is reported
/// beside wall time: it does not grow when other processes compete for the cores.
fn cpu_times() -> (f64, f64) {
    #[cfg(target_os = "linux")]
    {
        #[repr(C)]
        struct Timeval {
            sec: i64,
            usec: i64,
        }
        #[repr(C)]
        struct Rusage {
            user: Timeval,
            system: Timeval,
            rest: [i64; 14],
        }
        extern "C" {
            fn getrusage(who: std::ffi::c_int, usage: *mut Rusage) -> std::ffi::c_int;
        }
        const RUSAGE_SELF: std::ffi::c_int = 0;
        const RUSAGE_THREAD: std::ffi::c_int = 1;
        let read = |who| {
            let mut u = Rusage {
                user: Timeval { sec: 0, usec: 0 },
                system: Timeval { sec: 0, usec: 0 },
                rest: [0; 14],
            };
            // SAFETY: `u` is a valid, writable rusage of the Linux layout.
            if unsafe { getrusage(who, &mut u) } != 0 {
                return f64::NAN;
            }
            let t = |v: &Timeval| v.sec as f64 + v.usec as f64 * 1e-6;
            t(&u.user) + t(&u.system)
        };
        (read(RUSAGE_SELF), read(RUSAGE_THREAD))
    }
    #[cfg(not(target_os = "linux"))]
    {
        (f64::NAN, f64::NAN)
    }
}

/// The synthetic musculoskeletal model.
struct Chain {
    parent: [usize; DOFS],
    depth: [usize; DOFS],
    /// Ancestors, self and descendants of each dof.
    related: Vec<Vec<usize>>,
    /// Per muscle: spanned dofs.
    spans: Vec<Vec<usize>>,
    /// Per dof: (muscle, index in its span).
    muscles_of: Vec<Vec<(usize, usize)>>,
    n_muscles: usize,
    n_params: usize,
    formulation: Formulation,
}

impl Chain {
    fn new(n_muscles: usize, n_params: usize, formulation: Formulation) -> Self {
        let mut parent = [usize::MAX; DOFS];
        for (i, p) in parent.iter_mut().enumerate().take(6).skip(1) {
            *p = i - 1;
        }
        for (b, &(start, len)) in BRANCHES.iter().enumerate() {
            parent[start] = if b >= 3 { 22 } else { 5 };
            for i in start + 1..start + len {
                parent[i] = i - 1;
            }
        }
        let mut depth = [0usize; DOFS];
        for i in 1..DOFS {
            depth[i] = depth[parent[i]] + 1;
        }
        let is_ancestor = |a: usize, mut d: usize| {
            while d != usize::MAX {
                if d == a {
                    return true;
                }
                d = parent[d];
            }
            false
        };
        let related = (0..DOFS)
            .map(|i| {
                (0..DOFS)
                    .filter(|&j| is_ancestor(i, j) || is_ancestor(j, i))
                    .collect()
            })
            .collect();
        let mut spans = Vec::new();
        let mut muscles_of = vec![Vec::new(); DOFS];
        for m in 0..n_muscles {
            let (start, len) = BRANCHES[MUSCLE_BRANCH[m % MUSCLE_BRANCH.len()]];
            let first = start + (m / MUSCLE_BRANCH.len()) % len;
            let span: Vec<usize> = (first..(first + 1 + m % 3).min(start + len)).collect();
            for (k, &d) in span.iter().enumerate() {
                muscles_of[d].push((m, k));
            }
            spans.push(span);
        }
        Self {
            parent,
            depth,
            related,
            spans,
            muscles_of,
            n_muscles,
            n_params,
            formulation,
        }
    }

    /// ẋ of the explicit states: q̇ = v, activation dynamics (De Groote 2016-like, activation
    /// and deactivation time constants through the excitation), tendon force driven by its
    /// derivative control.
    fn explicit_rates<T: Scalar>(&self, pt: &Point<'_, T>, k: usize) -> T {
        let nm = self.n_muscles;
        if k < DOFS {
            pt.x[DOFS + k]
        } else if k < 2 * DOFS + nm {
            let m = k - 2 * DOFS;
            let (exc, act) = (pt.u[m], pt.x[2 * DOFS + m]);
            (exc - act) * (exc * 30.0 + 10.0)
        } else {
            pt.u[nm + k - 2 * DOFS - nm] * 10.0
        }
    }

    fn reference(i: usize, t: f64) -> f64 {
        0.3 * (2.0 * std::f64::consts::PI * t / STRIDE_TIME + 0.4 * i as f64).sin()
    }

    /// Muscle-tendon length (normalised) and lengthening velocity from the spanned coordinates.
    fn muscle_length_velocity<T: Scalar>(&self, m: usize, q: &[T], qd: &[T]) -> (T, T) {
        let mut l = T::from_f64(1.0);
        let mut v = T::zero();
        for (k, &d) in self.spans[m].iter().enumerate() {
            let r = q[d].cos() * 0.01 + 0.04 + 0.005 * k as f64;
            l += r * q[d];
            v += r * qd[d];
        }
        (l, v)
    }
}

/// Smooth max(0, x) (softplus with sharpness `k`).
fn softplus<T: Scalar>(x: T, k: f64) -> T {
    ((x * k).exp() + 1.0).ln() / k
}

impl Chain {
    fn paper(&self) -> bool {
        self.formulation == Formulation::Paper
    }

    /// Control layout, old formulations: [excitation | tendon-force rate | reserve]; paper
    /// formulation: [u_ȧ | u_F̃T | reserve | u_v̇ | u_GRF]. Index of the first reserve.
    fn reserve_start(&self) -> usize {
        2 * self.n_muscles
    }

    /// Index of the first u_v̇ control (paper formulation).
    fn acceleration_start(&self) -> usize {
        2 * self.n_muscles + DOFS
    }

    /// Index of the first u_GRF control (paper formulation).
    fn grf_start(&self) -> usize {
        2 * self.n_muscles + 2 * DOFS
    }

    /// Absolute segment angles along the tree (the gravity terms' argument).
    fn absolute<T: Scalar>(&self, q: &[T]) -> [T; DOFS] {
        let mut absolute = [T::zero(); DOFS];
        for i in 0..DOFS {
            absolute[i] = if self.parent[i] == usize::MAX {
                q[i]
            } else {
                absolute[self.parent[i]] + q[i]
            };
        }
        absolute
    }

    /// Contact-like vertical forces on the two feet, H − C_GRF(q) of eq. 1.9 of the 2022 paper
    /// (smooth in the static parameters, as the paper's contact-sphere parameters are).
    fn contact<T: Scalar>(&self, absolute: &[T; DOFS], p: &[T]) -> [T; FEET] {
        let mut contact = [T::zero(); FEET];
        for (k, &pk) in p.iter().enumerate().take(self.n_params) {
            let (start, len) = BRANCHES[k % FEET];
            let foot = absolute[start + len - 1];
            let height = foot.cos() * (-0.5) + (foot + k as f64).cos() * 0.05 + 0.5;
            contact[k % FEET] += softplus(pk - height, 50.0) * 500.0;
        }
        contact
    }

    /// Skeletal-dynamics residual M(q) q̈ + C(q, q̇) + G(q) − J_Extᵀ Ext − τ (eq. 1.5 of the 2022
    /// paper) of the synthetic tree, 37 rows into `out`; τ = muscle moments + reserves.
    #[allow(clippy::too_many_arguments)]
    fn skeletal_residual<T: Scalar>(
        &self,
        q: &[T],
        qd: &[T],
        qdd: &[T],
        absolute: &[T; DOFS],
        force: &[T],
        reserve: &[T],
        grf: &[T; FEET],
        out: &mut [T],
    ) {
        for i in 0..DOFS {
            let mut r = reserve[i] * (-1.0) + absolute[i].sin() * 4.9;
            for &j in &self.related[i] {
                if j == i {
                    r += qdd[i] * (2.0 + 0.2 * self.depth[i] as f64);
                } else {
                    let dd = self.depth[i].abs_diff(self.depth[j]) as f64;
                    let (s, c) = (q[i] - q[j]).sin_cos();
                    r += c * qdd[j] * (0.3 / (1.0 + dd)) + s * qd[j].sq() * 0.05;
                }
            }
            for &(m, k) in &self.muscles_of[i] {
                let arm = q[i].cos() * 0.01 + 0.04 + 0.005 * k as f64;
                r -= arm * force[m] * 1000.0;
            }
            out[i] = r;
        }
        out[1] -= grf[0] + grf[1];
        for (b, c) in grf.iter().enumerate() {
            let (start, len) = BRANCHES[b];
            out[start + len - 1] += *c * 0.1;
        }
    }

    /// The skeleton's inputs carried by every formulation's point: q, q̇, the tendon forces F̃T
    /// and the reserve torques (what differs, q̈ and the ground forces, comes from elsewhere).
    fn skeletal_inputs<'p, T>(&self, pt: &Point<'p, T>) -> (&'p [T], &'p [T], &'p [T], &'p [T]) {
        let nm = self.n_muscles;
        let reserve = self.reserve_start();
        (
            &pt.x[..DOFS],
            &pt.x[DOFS..2 * DOFS],
            &pt.x[2 * DOFS + nm..2 * DOFS + 2 * nm],
            &pt.u[reserve..reserve + DOFS],
        )
    }

    /// Hill-type equilibrium F̃T − a f_L f_V − f_PE (eq. 1.6 of the 2022 paper), one row per
    /// muscle into `out`.
    fn hill_equilibrium<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let nm = self.n_muscles;
        let (q, qd) = (&pt.x[..DOFS], &pt.x[DOFS..2 * DOFS]);
        for m in 0..nm {
            let (act, force) = (pt.x[2 * DOFS + m], pt.x[2 * DOFS + nm + m]);
            let (l, v) = self.muscle_length_velocity(m, q, qd);
            let active = (-(l - 1.0).sq() / 0.45).exp();
            let velocity = (v * (-2.0)).tanh() * 0.5 + 1.0;
            let passive = ((l - 1.0) * 5.0).exp() * 0.02;
            out[m] = force - act * active * velocity - passive;
        }
    }
}

impl OcpFunctions for Chain {
    /// Paper formulation: ẋ of eq. 1.1–1.4 of the 2022 paper (linear in x and u). Old
    /// formulations: the implicit residuals ([ID] or [q̇ − v | ID | ȧ − f | Ḟ − f]).
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let nm = self.n_muscles;
        if self.paper() {
            let accel = self.acceleration_start();
            out[..DOFS].copy_from_slice(&pt.x[DOFS..2 * DOFS]);
            out[DOFS..2 * DOFS].copy_from_slice(&pt.u[accel..accel + DOFS]);
            out[2 * DOFS..2 * DOFS + 2 * nm].copy_from_slice(&pt.u[..2 * nm]);
            return;
        }
        let (q, qd, force, reserve) = self.skeletal_inputs(pt);
        let qdd = &pt.xdot[DOFS..2 * DOFS];
        let absolute = self.absolute(q);
        let contact = self.contact(&absolute, pt.p);
        let implicit = self.formulation == Formulation::Implicit;
        let id = if implicit { DOFS } else { 0 };
        self.skeletal_residual(
            q,
            qd,
            qdd,
            &absolute,
            force,
            reserve,
            &contact,
            &mut out[id..id + DOFS],
        );
        if implicit {
            for i in 0..DOFS {
                out[i] = pt.xdot[i] - self.explicit_rates(pt, i);
            }
            for k in 2 * DOFS..2 * DOFS + 2 * nm {
                out[k] = pt.xdot[k] - self.explicit_rates(pt, k);
            }
        }
    }

    fn explicit_dynamics<T: Scalar>(&self, pt: &Point<'_, T>, xdot: &mut [T]) {
        for i in 0..DOFS {
            xdot[i] = self.explicit_rates(pt, i);
        }
        for k in 2 * DOFS..2 * DOFS + 2 * self.n_muscles {
            xdot[k] = self.explicit_rates(pt, k);
        }
    }

    /// Paper formulation, at interval starts: [eq. 1.5 (37) | eq. 1.6 (n_m) | eq. 1.7 (n_m) |
    /// eq. 1.8 (n_m) | eq. 1.9 (2)]. Old formulations: eq. 1.6 only.
    fn path<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let nm = self.n_muscles;
        if !self.paper() {
            self.hill_equilibrium(pt, out);
            return;
        }
        let (q, qd, force, reserve) = self.skeletal_inputs(pt);
        let qdd = &pt.u[self.acceleration_start()..self.acceleration_start() + DOFS];
        let g = self.grf_start();
        let grf = [pt.u[g], pt.u[g + 1]];
        let absolute = self.absolute(q);
        self.skeletal_residual(
            q,
            qd,
            qdd,
            &absolute,
            force,
            reserve,
            &grf,
            &mut out[..DOFS],
        );
        self.hill_equilibrium(pt, &mut out[DOFS..DOFS + nm]);
        for m in 0..nm {
            let (rate, act) = (pt.u[m], pt.x[2 * DOFS + m]);
            out[DOFS + nm + m] = rate + act / TAU_DEACTIVATION;
            out[DOFS + 2 * nm + m] = rate + act / TAU_ACTIVATION;
        }
        let contact = self.contact(&absolute, pt.p);
        for f in 0..FEET {
            out[DOFS + 3 * nm + f] = contact[f] - grf[f];
        }
    }

    /// Tracking + effort + control terms. Paper formulation: activations squared (eq. 3 of the
    /// 2022 paper) and the squared u_v̇, u_F̃T, u_ȧ, reserves (eq. 4), each normalised by its
    /// bound; old formulations: excitations to the fourth, reserves, velocities.
    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let nm = self.n_muscles;
        let t = pt.t.re();
        let mut tracking = T::zero();
        for i in 0..DOFS {
            tracking += (pt.x[i] - Self::reference(i, t)).sq();
        }
        let reserves: T = pt.u[self.reserve_start()..self.reserve_start() + DOFS]
            .iter()
            .map(|r| r.sq())
            .sum();
        if self.paper() {
            let effort: T = pt.x[2 * DOFS..2 * DOFS + nm].iter().map(|a| a.sq()).sum();
            let accel = self.acceleration_start();
            let accel: T = pt.u[accel..accel + DOFS]
                .iter()
                .map(|a| (*a * (1.0 / 500.0)).sq())
                .sum();
            let rates: T = (0..nm)
                .map(|m| (pt.u[m] * TAU_ACTIVATION).sq() + (pt.u[nm + m] * (1.0 / 100.0)).sq())
                .sum();
            out[0] = tracking * 100.0 + effort + reserves * 1e-3 + accel * 1e-3 + rates * 1e-3;
        } else {
            let velocity: T = pt.x[DOFS..2 * DOFS].iter().map(|v| v.sq()).sum();
            let effort: T = pt.u[..nm].iter().map(|e| e.sq() * e.sq()).sum();
            out[0] = tracking * 100.0 + effort + reserves * 1e-3 + velocity * 1e-4;
        }
    }

    fn mayer<T: Scalar>(&self, _ends: &Endpoints<'_, T>, _out: &mut [T]) {}
}

fn problem(chain: &Chain, free_parameters: bool) -> OcpProblem {
    let nm = chain.n_muscles;
    let paper = chain.paper();
    let mut p = OcpProblem::new(0.0, FinalTime::Fixed(STRIDE_TIME));
    for i in 0..DOFS {
        p.add_state(
            &format!("q{i}"),
            Bounds::new(-1.5, 1.5),
            Bounds::FREE,
            Bounds::FREE,
        );
    }
    for i in 0..DOFS {
        p.add_state(
            &format!("qd{i}"),
            Bounds::new(-20.0, 20.0),
            Bounds::FREE,
            Bounds::FREE,
        );
    }
    for m in 0..nm {
        p.add_state(
            &format!("activation{m}"),
            Bounds::new(0.01, 1.0),
            Bounds::FREE,
            Bounds::FREE,
        );
    }
    for m in 0..nm {
        p.add_state(
            &format!("tendon_force{m}"),
            Bounds::new(0.0, 5.0),
            Bounds::FREE,
            Bounds::FREE,
        );
    }
    if paper {
        for m in 0..nm {
            p.add_control(
                &format!("activation_rate{m}"),
                Bounds::new(-1.0 / TAU_DEACTIVATION, 1.0 / TAU_ACTIVATION),
            );
        }
        for m in 0..nm {
            p.add_control(&format!("tendon_force_rate{m}"), Bounds::new(-100.0, 100.0));
        }
    } else {
        for m in 0..nm {
            p.add_control(&format!("excitation{m}"), Bounds::new(0.01, 1.0));
        }
        for m in 0..nm {
            p.add_control(&format!("tendon_force_dot{m}"), Bounds::new(-10.0, 10.0));
        }
    }
    for i in 0..DOFS {
        p.add_control(&format!("reserve{i}"), Bounds::new(-150.0, 150.0));
    }
    if paper {
        for i in 0..DOFS {
            p.add_control(&format!("acceleration{i}"), Bounds::new(-500.0, 500.0));
        }
        for f in 0..FEET {
            p.add_control(&format!("grf{f}"), Bounds::new(-2500.0, 2500.0));
        }
    }
    let parameter_bounds = if free_parameters {
        Bounds::new(-0.1, 0.1)
    } else {
        Bounds::fixed(0.0)
    };
    for k in 0..chain.n_params {
        p.add_parameter(&format!("contact{k}"), parameter_bounds);
    }
    if paper {
        for i in 0..DOFS {
            p.add_path_constraint(&format!("skeletal_dynamics{i}"), Bounds::fixed(0.0));
        }
    }
    for m in 0..nm {
        p.add_path_constraint(&format!("equilibrium{m}"), Bounds::fixed(0.0));
    }
    p.add_integral("tracking_effort");
    if paper {
        for m in 0..nm {
            p.add_path_constraint(&format!("deactivation{m}"), Bounds::new(0.0, f64::INFINITY));
        }
        for m in 0..nm {
            p.add_path_constraint(
                &format!("activation{m}"),
                Bounds::new(f64::NEG_INFINITY, 1.0 / TAU_ACTIVATION),
            );
        }
        for f in 0..FEET {
            p.add_path_constraint(&format!("grf_consistency{f}"), Bounds::fixed(0.0));
        }
        p.dynamics = DynamicsForm::Explicit;
        return p;
    }
    let nx = p.states.len();
    let mut derivative_bounds = vec![Bounds::new(-30.0, 30.0); DOFS];
    derivative_bounds.extend(vec![Bounds::new(-500.0, 500.0); DOFS]);
    derivative_bounds.extend(vec![Bounds::new(-100.0, 100.0); nx - 2 * DOFS]);
    let semi_implicit = chain.formulation == Formulation::SemiImplicit;
    let n_res = if semi_implicit { DOFS } else { nx };
    let residuals = (0..n_res)
        .map(|k| ConstraintInfo {
            name: format!("residual{k}"),
            bounds: Bounds::fixed(0.0),
        })
        .collect();
    let explicit = if semi_implicit {
        (0..DOFS).chain(2 * DOFS..nx).collect()
    } else {
        vec![]
    };
    p.dynamics = DynamicsForm::Implicit {
        state_derivative_bounds: derivative_bounds,
        residuals,
        explicit,
    };
    p
}

/// The reference motion as the guess (q, v and, in the paper formulation, u_v̇ = q̈).
fn guess() -> Guess {
    let mut g = Guess::default();
    let rows = 71;
    g.time = (0..rows)
        .map(|k| STRIDE_TIME * k as f64 / (rows - 1) as f64)
        .collect();
    let w = 2.0 * std::f64::consts::PI / STRIDE_TIME;
    for i in 0..DOFS {
        g.columns.insert(
            format!("q{i}"),
            g.time.iter().map(|&t| Chain::reference(i, t)).collect(),
        );
        g.columns.insert(
            format!("qd{i}"),
            g.time
                .iter()
                .map(|&t| 0.3 * w * (w * t + 0.4 * i as f64).cos())
                .collect(),
        );
        g.columns.insert(
            format!("acceleration{i}"),
            g.time
                .iter()
                .map(|&t| -0.3 * w * w * (w * t + 0.4 * i as f64).sin())
                .collect(),
        );
    }
    g
}

/// Forwards progress and keeps the elapsed time at iteration 0 and at the last iteration.
struct Forward<'a> {
    sink: &'a mut dyn ProgressSink,
    first_s: Option<f64>,
    last: Option<(usize, f64)>,
}
impl ProgressSink for Forward<'_> {
    fn iteration(&mut self, info: &IterationInfo) {
        if info.iteration == 0 {
            self.first_s = Some(info.elapsed_s);
        }
        self.last = Some((info.iteration, info.elapsed_s));
        self.sink.iteration(info)
    }
}

/// Builds the benchmark problem, times single evaluations, then runs IPOPT for
/// `config.iterations` iterations and splits the time per iteration.
pub fn run_benchmark(
    config: &BenchConfig,
    progress: &mut dyn ProgressSink,
) -> Result<BenchReport, OcpError> {
    let chain = Chain::new(config.muscles, config.parameters, config.formulation);
    let p = problem(&chain, config.free_parameters);
    let settings = OcpSettings {
        transcription: Transcription::Radau {
            degree: config.degree,
        },
        intervals: config.intervals,
        threads: config.threads,
        hessian: config.hessian,
        ..Default::default()
    };
    let start = Instant::now();
    let mut tr = Transcribed::new(&p, &chain, &guess(), &settings)?;
    let setup_s = start.elapsed().as_secs_f64();
    let (n, m, nnz) = (
        tr.num_variables(),
        tr.num_constraints(),
        tr.jacobian_structure().0.len(),
    );
    let x0 = tr.initial_point().to_vec();
    let mut jac = vec![0.0; nnz];
    let mut grad = vec![0.0; n];
    let mut g = vec![0.0; m];
    const REPEATS: usize = 5;
    let (mut jac_s, mut fun_s, mut jac_cpu) = (0.0, 0.0, 0.0);
    for r in 0..REPEATS {
        // A fresh point each time so no cache is hit.
        let x: Vec<f64> = x0
            .iter()
            .map(|v| v * (1.0 - 1e-6 * (r + 1) as f64))
            .collect();
        let t = Instant::now();
        let cpu = cpu_times().0;
        tr.eval_jac_g(&x, &mut jac);
        tr.eval_grad_f(&x, &mut grad);
        jac_s += t.elapsed().as_secs_f64();
        jac_cpu += cpu_times().0 - cpu;
        let x: Vec<f64> = x0
            .iter()
            .map(|v| v * (1.0 + 1e-6 * (r + 1) as f64))
            .collect();
        let t = Instant::now();
        tr.eval_f(&x);
        tr.eval_g(&x, &mut g);
        fun_s += t.elapsed().as_secs_f64();
    }
    // One exact Hessian at the guess with unit multipliers, after its Jacobian (which
    // `eval_h` needs and which is cached at the same point).
    let (mut hess_s, mut hess_cpu) = (0.0, 0.0);
    let hessian_nonzeros = tr.hessian_structure().map_or(0, |(r, _)| r.len());
    if hessian_nonzeros > 0 {
        let lambda = vec![1.0; m];
        let mut h = vec![0.0; hessian_nonzeros];
        for r in 0..REPEATS {
            let x: Vec<f64> = x0
                .iter()
                .map(|v| v * (1.0 + 2e-6 * (r + 1) as f64))
                .collect();
            tr.eval_jac_g(&x, &mut jac);
            let t = Instant::now();
            let cpu = cpu_times().0;
            tr.eval_h(&x, 1.0, &lambda, &mut h);
            hess_s += t.elapsed().as_secs_f64();
            hess_cpu += cpu_times().0 - cpu;
        }
    }
    let evaluation_only = BenchReport {
        config: config.clone(),
        variables: n,
        constraints: m,
        jacobian_nonzeros: nnz,
        point_kinds: tr.point_structure(),
        setup_s,
        jacobian_evaluation_s: jac_s / REPEATS as f64,
        jacobian_evaluation_cpu_s: jac_cpu / REPEATS as f64,
        function_evaluation_s: fun_s / REPEATS as f64,
        hessian_nonzeros,
        hessian_point_kinds: tr.hessian_point_structure(),
        hessian_evaluation_s: hess_s / REPEATS as f64,
        hessian_evaluation_cpu_s: hess_cpu / REPEATS as f64,
        iterations: 0,
        solve_s: 0.0,
        per_iteration_s: 0.0,
        derivative_per_iteration_s: 0.0,
        function_per_iteration_s: 0.0,
        hessian_per_iteration_s: 0.0,
        ipopt_per_iteration_s: 0.0,
        ipopt_cpu_per_iteration_s: 0.0,
        steady_per_iteration_s: f64::NAN,
        status: "not solved (iterations = 0)".into(),
    };
    if config.iterations == 0 {
        return Ok(evaluation_only);
    }
    let before = tr.timing();
    let mut ipopt = config.ipopt.clone();
    ipopt.set_int("max_iter", config.iterations as i32);
    let mut forward = Forward {
        sink: progress,
        first_s: None,
        last: None,
    };
    let control = SolveControl {
        progress: &mut forward,
        stop: None,
    };
    let t = Instant::now();
    let thread_cpu = cpu_times().1;
    let result = IpoptSolver::new(ipopt).solve(&mut tr, &x0, control)?;
    let solve_s = t.elapsed().as_secs_f64();
    let thread_cpu = cpu_times().1 - thread_cpu;
    let after = tr.timing();
    let iterations = result.iterations.max(1);
    let derivative = after.derivative_s - before.derivative_s;
    let function = after.function_s - before.function_s;
    let hessian = after.hessian_s - before.hessian_s;
    let per = |v: f64| v / iterations as f64;
    let steady_per_iteration_s = match (forward.first_s, forward.last) {
        (Some(first), Some((k, last))) if k > 0 => (last - first) / k as f64,
        _ => f64::NAN,
    };
    Ok(BenchReport {
        iterations: result.iterations,
        solve_s,
        per_iteration_s: per(solve_s),
        derivative_per_iteration_s: per(derivative),
        function_per_iteration_s: per(function),
        hessian_per_iteration_s: per(hessian),
        ipopt_per_iteration_s: per((solve_s - derivative - function - hessian).max(0.0)),
        ipopt_cpu_per_iteration_s: per(thread_cpu),
        steady_per_iteration_s,
        status: format!("{:?}", result.status),
        ..evaluation_only
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ocp::NoProgress;

    fn transcribe<'a>(chain: &'a Chain, intervals: usize) -> Transcribed<'a, Chain> {
        let settings = OcpSettings {
            transcription: Transcription::Radau { degree: 3 },
            intervals,
            threads: 1,
            ..Default::default()
        };
        Transcribed::new(&problem(chain, true), chain, &guess(), &settings).expect("transcribed")
    }

    /// The synthetic tree matches gait2392's layout: 37 dofs, the foot (last right-leg dof) has
    /// the 6 pelvis dofs and 6 leg dofs as ancestors, and every muscle stays in one branch.
    #[test]
    fn chain_structure() {
        let c = Chain::new(92, 38, Formulation::Paper);
        assert_eq!(c.depth[12], 12);
        assert_eq!(c.related[12].len(), 13);
        for span in &c.spans {
            let b = BRANCHES
                .iter()
                .find(|(s, l)| (*s..s + l).contains(&span[0]))
                .unwrap();
            assert!(span.iter().all(|d| (b.0..b.0 + b.1).contains(d)) && !span.is_empty());
        }
    }

    /// The paper formulation (Table 1 of the 2022 paper) at the paper's muscle and parameter
    /// counts on 6 intervals: states at 3N + 1 nodes, controls once per interval, no ẋ
    /// variables or residuals, the 37 + 3·92 + 2 path rows only at the N interval starts, and
    /// linear defects: the defect rows' Jacobian (eq. 1.1–1.4 are linear) is the same, to
    /// rounding, at two different points.
    #[test]
    fn paper_formulation_dimensions() {
        let (nm, np, n_int) = (92, 38, 6);
        let chain = Chain::new(nm, np, Formulation::Paper);
        let mut tr = transcribe(&chain, n_int);
        let (nx, nu, nc) = (
            2 * DOFS + 2 * nm,
            2 * nm + 2 * DOFS + FEET,
            DOFS + 3 * nm + FEET,
        );
        assert_eq!(tr.num_variables(), (3 * n_int + 1) * nx + n_int * nu + np);
        assert_eq!(tr.num_constraints(), n_int * 3 * nx + n_int * nc);
        let mut path_points = vec![0usize; n_int];
        let mut defects = vec![false; tr.num_constraints()];
        // Rows by their descriptions (`Transcribed::constraint_name`): "defect of state `…` at
        // k" and "path constraint `…` at point".
        for r in 0..tr.num_constraints() {
            let name = tr.constraint_name(r);
            if name.starts_with("defect of state") {
                defects[r] = true;
            } else if let Some(rest) = name.strip_prefix("path constraint") {
                let point: usize = rest.rsplit(' ').next().unwrap().parse().unwrap();
                path_points[point] += 1;
            } else {
                panic!("row {r}: {name}");
            }
        }
        assert!(path_points.iter().all(|&c| c == nc), "{path_points:?}");
        let rows = tr.jacobian_structure().0.to_vec();
        let x0 = tr.initial_point().to_vec();
        let x1: Vec<f64> = x0
            .iter()
            .enumerate()
            .map(|(j, v)| v * 0.9 + 0.05 * ((j % 7) as f64 - 3.0) / 3.0)
            .collect();
        let mut j0 = vec![0.0; rows.len()];
        let mut j1 = vec![0.0; rows.len()];
        assert!(tr.eval_jac_g(&x0, &mut j0) && tr.eval_jac_g(&x1, &mut j1));
        let mut nonlinear_changed = false;
        for (k, &r) in rows.iter().enumerate() {
            if defects[r as usize] {
                assert!(
                    (j0[k] - j1[k]).abs() <= 1e-12 * (1.0 + j0[k].abs()),
                    "row {r}"
                );
            } else {
                nonlinear_changed |= (j0[k] - j1[k]).abs() > 1e-6;
            }
        }
        // The path rows are nonlinear, so the comparison can see a change.
        assert!(nonlinear_changed);
    }

    /// Solves the short paper-formulation problem (5 intervals, 7 muscles, 4 contact
    /// parameters) with `settings` plus `tol` 1e-4: the limited-memory Hessian's tail on this
    /// synthetic problem is slow (the old formulations also stall short of IPOPT's default
    /// tolerance), so the overall scaled error asked for is IPOPT's default
    /// constraint-violation tolerance. It must converge with every row, the activation
    /// inequalities (eq. 1.7–1.8 of the 2022 paper) among them, held to that tolerance (scaled
    /// rows).
    fn solve_short(mut settings: IpoptSettings) -> ocp::NlpResult {
        ocp::process::tune_once(&ocp::process::ProcessTuning::default());
        let chain = Chain::new(7, 4, Formulation::Paper);
        let mut tr = transcribe(&chain, 5);
        let x0 = tr.initial_point().to_vec();
        let control = SolveControl {
            progress: &mut NoProgress,
            stop: None,
        };
        settings.set_num("tol", 1e-4).set_int("max_iter", 2000);
        let result = IpoptSolver::new(settings)
            .solve(&mut tr, &x0, control)
            .expect("solve ran");
        assert!(result.status.is_converged(), "{:?}", result.status);
        let mut g = vec![0.0; tr.num_constraints()];
        assert!(tr.eval_g(&result.x, &mut g));
        let (gl, gu) = tr.constraint_bounds();
        for r in 0..g.len() {
            assert!(g[r] >= gl[r] - 1e-4 && g[r] <= gu[r] + 1e-4, "row {r}");
        }
        result
    }

    /// The short paper-formulation problem converges with IPOPT, so the formulation is a
    /// consistent, solvable NLP, not only the right shape; it does so with the library's
    /// defaults and with the benchmark's settings. Those solve the limited-memory system
    /// another way (the low-rank part as extra KKT rows, not Sherman–Morrison–Woodbury), with
    /// MUMPS options of their own; it is the same Newton system, so both must reach the same
    /// optimum: the objectives are asserted to agree to 1e-6 relative (what they reached is in
    /// `docs/performance.md`).
    #[test]
    fn paper_formulation_short_solve_converges_with_either_kkt_form() {
        let smw = solve_short(IpoptSettings::default());
        let extended = solve_short(bench_ipopt_settings());
        assert!((smw.objective - extended.objective).abs() <= 1e-6 * smw.objective.abs().max(1.0));
    }
}
