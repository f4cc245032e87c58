//! IPOPT back end: a hand-written binding to IPOPT's C interface (`IpStdCInterface.h`),
//! linked by `build.rs` through `pkg-config`. The C `Bool` is `int` up to 3.13 and C99 `bool`
//! from 3.14 (cfg `ipopt_c99_bool`, set by `build.rs` from `pkg-config --modversion ipopt`).

use crate::nlp::{IterationInfo, Nlp, NlpResult, NlpSolver, SolveControl, SolveStatus, Start};
use crate::OcpError;
use serde::{Deserialize, Serialize};
use std::ffi::{c_int, c_void, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::Ordering;
use std::time::Instant;

#[cfg(ipopt_c99_bool)]
type CBool = bool;
#[cfg(not(ipopt_c99_bool))]
type CBool = c_int;

#[cfg(ipopt_c99_bool)]
fn cbool(b: bool) -> CBool {
    b
}
#[cfg(not(ipopt_c99_bool))]
fn cbool(b: bool) -> CBool {
    c_int::from(b)
}
#[cfg(ipopt_c99_bool)]
fn is_true(b: CBool) -> bool {
    b
}
#[cfg(not(ipopt_c99_bool))]
fn is_true(b: CBool) -> bool {
    b != 0
}

type Index = c_int;
type Number = f64;
type IpoptProblem = *mut c_void;
type EvalF = extern "C" fn(Index, *mut Number, CBool, *mut Number, *mut c_void) -> CBool;
type EvalGradF = extern "C" fn(Index, *mut Number, CBool, *mut Number, *mut c_void) -> CBool;
type EvalG = extern "C" fn(Index, *mut Number, CBool, Index, *mut Number, *mut c_void) -> CBool;
type EvalJacG = extern "C" fn(
    Index,
    *mut Number,
    CBool,
    Index,
    Index,
    *mut Index,
    *mut Index,
    *mut Number,
    *mut c_void,
) -> CBool;
type EvalH = extern "C" fn(
    Index,
    *mut Number,
    CBool,
    Number,
    Index,
    *mut Number,
    CBool,
    Index,
    *mut Index,
    *mut Index,
    *mut Number,
    *mut c_void,
) -> CBool;
type IntermediateCb = extern "C" fn(
    Index,
    Index,
    Number,
    Number,
    Number,
    Number,
    Number,
    Number,
    Number,
    Number,
    Index,
    *mut c_void,
) -> CBool;

extern "C" {
    fn CreateIpoptProblem(
        n: Index,
        x_l: *mut Number,
        x_u: *mut Number,
        m: Index,
        g_l: *mut Number,
        g_u: *mut Number,
        nele_jac: Index,
        nele_hess: Index,
        index_style: Index,
        eval_f: EvalF,
        eval_g: EvalG,
        eval_grad_f: EvalGradF,
        eval_jac_g: EvalJacG,
        eval_h: EvalH,
    ) -> IpoptProblem;
    fn FreeIpoptProblem(problem: IpoptProblem);
    fn AddIpoptStrOption(problem: IpoptProblem, keyword: *mut i8, val: *mut i8) -> CBool;
    fn AddIpoptNumOption(problem: IpoptProblem, keyword: *mut i8, val: Number) -> CBool;
    fn AddIpoptIntOption(problem: IpoptProblem, keyword: *mut i8, val: c_int) -> CBool;
    fn SetIntermediateCallback(problem: IpoptProblem, cb: IntermediateCb) -> CBool;
    fn IpoptSolve(
        problem: IpoptProblem,
        x: *mut Number,
        g: *mut Number,
        obj_val: *mut Number,
        mult_g: *mut Number,
        mult_x_l: *mut Number,
        mult_x_u: *mut Number,
        user_data: *mut c_void,
    ) -> c_int;
}

/// An IPOPT option value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum IpoptValue {
    Int(i32),
    Num(f64),
    Str(String),
}

/// IPOPT options by IPOPT's own names (any option IPOPT knows can be set; IPOPT rejects
/// unknown names, reported as [`OcpError::IpoptOption`]). Defaults: limited-memory Hessian (the
/// papers' choice), adaptive μ, MUMPS, no IPOPT scaling (the transcription scales, Betts), no
/// output from IPOPT (the library prints nothing; progress goes to the caller's sink).
///
/// What is the process's rather than one solve's (the BLAS's threads, Scotch's threads behind
/// the MUMPS ordering, glibc's allocator) is not here: a program sets it once at its start with
/// [`crate::process::tune`], and a solve changes none of it.
///
/// On paper-sized problems (a KKT matrix of ~10⁵ rows) set `limited_memory_aug_solver` to
/// `"extended"`: IPOPT 3.11's MUMPS interface solves one right-hand side per call, and its
/// default Sherman–Morrison–Woodbury update needs 2m + 1 of them per iteration; see the `bench`
/// crate's `bench_ipopt_settings`, and `docs/performance.md` for what was measured.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct IpoptSettings {
    pub options: Vec<(String, IpoptValue)>,
}

impl Default for IpoptSettings {
    fn default() -> Self {
        let mut s = Self {
            options: Vec::new(),
        };
        s.set_str("hessian_approximation", "limited-memory")
            .set_str("mu_strategy", "adaptive")
            .set_str("linear_solver", "mumps")
            .set_str("nlp_scaling_method", "none")
            .set_str("sb", "yes")
            .set_int("print_level", 0)
            .set_num("tol", 1e-8)
            .set_int("max_iter", 3000);
        s
    }
}

impl IpoptSettings {
    fn set(&mut self, name: &str, v: IpoptValue) -> &mut Self {
        match self.options.iter_mut().find(|(k, _)| k == name) {
            Some(slot) => slot.1 = v,
            None => self.options.push((name.to_string(), v)),
        }
        self
    }
    pub fn set_str(&mut self, name: &str, value: &str) -> &mut Self {
        self.set(name, IpoptValue::Str(value.to_string()))
    }
    pub fn set_num(&mut self, name: &str, value: f64) -> &mut Self {
        self.set(name, IpoptValue::Num(value))
    }
    pub fn set_int(&mut self, name: &str, value: i32) -> &mut Self {
        self.set(name, IpoptValue::Int(value))
    }
    pub fn get(&self, name: &str) -> Option<&IpoptValue> {
        self.options.iter().find(|(k, _)| k == name).map(|(_, v)| v)
    }
}

/// IPOPT's `bound_push`, `bound_frac` and their slack versions for a start near a solution
/// ([`Start::Near`]): IPOPT's defaults (1e-2) move a point off its active bounds far enough to
/// undo a converged tracking's fit.
const NEAR_BOUND_PUSH: f64 = 1e-8;

/// The IPOPT [`NlpSolver`].
#[derive(Clone, Debug, Default)]
pub struct IpoptSolver {
    pub settings: IpoptSettings,
    /// How the next solves start ([`NlpSolver::set_start`]).
    start: Start,
    iteration_limit: Option<usize>,
}

impl IpoptSolver {
    pub fn new(settings: IpoptSettings) -> Self {
        Self {
            settings,
            start: Start::Cold,
            iteration_limit: None,
        }
    }
}

/// Multipliers of a warm start, constraints' and bounds' (λ, z_L, z_U).
type Multipliers = (Vec<f64>, Vec<f64>, Vec<f64>);

/// Sets the options of `start` in `options` (replacing any of the same name) and returns the
/// multipliers to start from. A warm start: IPOPT's recommended small pushes off the bounds,
/// the barrier parameter where the previous solve left it, its multipliers if they fit the
/// NLP's `n` variables and `m` constraints (else a cold start). A start near a solution:
/// IPOPT's own multipliers, a small barrier parameter, small pushes.
fn start_options(
    start: &Start,
    n: usize,
    m: usize,
    options: &mut Vec<(String, IpoptValue)>,
) -> Option<Multipliers> {
    let mut set = |k: &str, v: IpoptValue| {
        options.retain(|(name, _)| name != k);
        options.push((k.into(), v));
    };
    match start {
        Start::Warm {
            lambda,
            z_lower,
            z_upper,
            mu,
        } if lambda.len() == m && z_lower.len() == n && z_upper.len() == n => {
            set("warm_start_init_point", IpoptValue::Str("yes".into()));
            if mu.is_finite() && *mu > 0.0 {
                set("mu_init", IpoptValue::Num(*mu));
            }
            for k in [
                "warm_start_bound_push",
                "warm_start_bound_frac",
                "warm_start_slack_bound_push",
                "warm_start_slack_bound_frac",
                "warm_start_mult_bound_push",
            ] {
                set(k, IpoptValue::Num(1e-9));
            }
            Some((lambda.clone(), z_lower.clone(), z_upper.clone()))
        }
        Start::Near { mu } => {
            set("mu_init", IpoptValue::Num(*mu));
            for k in [
                "bound_push",
                "bound_frac",
                "slack_bound_push",
                "slack_bound_frac",
            ] {
                set(k, IpoptValue::Num(NEAR_BOUND_PUSH));
            }
            None
        }
        _ => None,
    }
}

fn map_status(code: c_int) -> SolveStatus {
    match code {
        0 => SolveStatus::Solved,
        1 => SolveStatus::SolvedToAcceptableLevel,
        2 => SolveStatus::Infeasible,
        3 => SolveStatus::SearchDirectionTooSmall,
        4 => SolveStatus::Diverging,
        5 => SolveStatus::UserRequestedStop,
        6 => SolveStatus::FeasiblePointFound,
        -1 => SolveStatus::MaxIterations,
        -2 => SolveStatus::RestorationFailed,
        -3 => SolveStatus::ErrorInStepComputation,
        -4 => SolveStatus::MaxTime,
        -10 => SolveStatus::NotEnoughDegreesOfFreedom,
        -11 => SolveStatus::InvalidProblemDefinition,
        -12 => SolveStatus::InvalidOption,
        -13 => SolveStatus::InvalidNumberDetected,
        _ => SolveStatus::InternalError,
    }
}

struct CallbackData<'a, 'b> {
    nlp: &'a mut dyn Nlp,
    control: SolveControl<'b>,
    start: Instant,
    objective_scale: f64,
    iterations: usize,
    mu: f64,
    iteration_limit: Option<usize>,
    limit_reached: bool,
}

/// Runs `f` on the callback data; a panic in user code becomes `false` (IPOPT then stops or
/// backtracks) instead of unwinding through C.
fn with_data(user: *mut c_void, f: impl FnOnce(&mut CallbackData) -> bool) -> CBool {
    // SAFETY: `user` is the `&mut CallbackData` passed to `IpoptSolve`, alive for the solve,
    // and IPOPT calls back on the solving thread only.
    let data = unsafe { &mut *(user as *mut CallbackData) };
    cbool(catch_unwind(AssertUnwindSafe(|| f(data))).unwrap_or(false))
}

/// # Safety
/// `ptr` must point to `len` valid elements (IPOPT's arrays of size n or m).
unsafe fn slice<'a>(ptr: *const f64, len: Index) -> &'a [f64] {
    std::slice::from_raw_parts(ptr, len as usize)
}
/// # Safety
/// As [`slice`], and uniquely borrowed.
unsafe fn slice_mut<'a>(ptr: *mut f64, len: Index) -> &'a mut [f64] {
    std::slice::from_raw_parts_mut(ptr, len as usize)
}

extern "C" fn cb_f(
    n: Index,
    x: *mut Number,
    _new: CBool,
    obj: *mut Number,
    u: *mut c_void,
) -> CBool {
    with_data(u, |d| {
        // SAFETY: IPOPT passes x of length n and a valid obj pointer.
        let x = unsafe { slice(x, n) };
        match d.nlp.eval_f(x) {
            Some(v) => {
                unsafe { *obj = v };
                true
            }
            None => false,
        }
    })
}

extern "C" fn cb_grad_f(
    n: Index,
    x: *mut Number,
    _new: CBool,
    grad: *mut Number,
    u: *mut c_void,
) -> CBool {
    with_data(u, |d| {
        // SAFETY: both arrays have length n.
        let (x, g) = unsafe { (slice(x, n), slice_mut(grad, n)) };
        d.nlp.eval_grad_f(x, g)
    })
}

extern "C" fn cb_g(
    n: Index,
    x: *mut Number,
    _new: CBool,
    m: Index,
    g: *mut Number,
    u: *mut c_void,
) -> CBool {
    with_data(u, |d| {
        // SAFETY: x has length n, g length m.
        let (x, g) = unsafe { (slice(x, n), slice_mut(g, m)) };
        d.nlp.eval_g(x, g)
    })
}

#[allow(clippy::too_many_arguments)]
extern "C" fn cb_jac_g(
    n: Index,
    x: *mut Number,
    _new: CBool,
    _m: Index,
    nele: Index,
    irow: *mut Index,
    jcol: *mut Index,
    values: *mut Number,
    u: *mut c_void,
) -> CBool {
    with_data(u, |d| {
        if values.is_null() {
            let (rows, cols) = d.nlp.jacobian_structure();
            // SAFETY: IPOPT passes index arrays of length nele_jac.
            let (ir, jc) = unsafe {
                (
                    std::slice::from_raw_parts_mut(irow, nele as usize),
                    std::slice::from_raw_parts_mut(jcol, nele as usize),
                )
            };
            for k in 0..rows.len() {
                ir[k] = rows[k] as Index;
                jc[k] = cols[k] as Index;
            }
            true
        } else {
            // SAFETY: x has length n, values length nele_jac.
            let (x, v) = unsafe { (slice(x, n), slice_mut(values, nele)) };
            d.nlp.eval_jac_g(x, v)
        }
    })
}

/// The Hessian of the Lagrangian: its lower-triangle pattern when `values` is null, else its
/// values at `x` for `obj_factor · f + λᵀ g` (only called when the NLP provides a Hessian).
#[allow(clippy::too_many_arguments)]
extern "C" fn cb_h(
    n: Index,
    x: *mut Number,
    _new_x: CBool,
    obj_factor: Number,
    m: Index,
    lambda: *mut Number,
    _new_lambda: CBool,
    nele: Index,
    irow: *mut Index,
    jcol: *mut Index,
    values: *mut Number,
    u: *mut c_void,
) -> CBool {
    with_data(u, |d| {
        if values.is_null() {
            let Some((r, c)) = d.nlp.hessian_structure() else {
                return false;
            };
            // SAFETY: IPOPT passes index arrays of length nele.
            let (ri, ci) = unsafe {
                (
                    std::slice::from_raw_parts_mut(irow, nele as usize),
                    std::slice::from_raw_parts_mut(jcol, nele as usize),
                )
            };
            for k in 0..nele as usize {
                ri[k] = r[k] as Index;
                ci[k] = c[k] as Index;
            }
            true
        } else {
            // SAFETY: x of length n, lambda of length m, values of length nele.
            let (x, l, v) = unsafe { (slice(x, n), slice(lambda, m), slice_mut(values, nele)) };
            d.nlp.eval_h(x, obj_factor, l, v)
        }
    })
}

#[allow(clippy::too_many_arguments)]
extern "C" fn cb_intermediate(
    alg_mod: Index,
    iter: Index,
    obj: Number,
    inf_pr: Number,
    inf_du: Number,
    mu: Number,
    _d_norm: Number,
    _reg: Number,
    _alpha_du: Number,
    _alpha_pr: Number,
    _ls: Index,
    u: *mut c_void,
) -> CBool {
    with_data(u, |d| {
        d.iterations = iter.max(0) as usize;
        let info = IterationInfo {
            iteration: d.iterations,
            objective: obj / d.objective_scale,
            primal_infeasibility: inf_pr,
            dual_infeasibility: inf_du,
            mu,
            restoration: alg_mod == 1,
            elapsed_s: d.start.elapsed().as_secs_f64(),
        };
        d.mu = mu;
        d.control.progress.iteration(&info);
        if d.iteration_limit.is_some_and(|l| d.iterations >= l) {
            d.limit_reached = true;
            return false;
        }
        !d.control.stop.is_some_and(|s| s.load(Ordering::Relaxed))
    })
}

/// Debian's MUMPS is the sequential build, whose Fortran state is global: two IPOPT solves at
/// once in one process abort (`MPI_ABORT`). Solves are therefore serialised.
static SOLVE_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

struct Handle(IpoptProblem);
impl Drop for Handle {
    fn drop(&mut self) {
        // SAFETY: created by CreateIpoptProblem and freed once.
        unsafe { FreeIpoptProblem(self.0) }
    }
}

impl NlpSolver for IpoptSolver {
    fn solve(
        &mut self,
        nlp: &mut dyn Nlp,
        x0: &[f64],
        control: SolveControl<'_>,
    ) -> Result<NlpResult, OcpError> {
        let _serial = SOLVE_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        let n = nlp.num_variables();
        let m = nlp.num_constraints();
        assert_eq!(x0.len(), n, "starting point length");
        let (xl, xu) = nlp.variable_bounds();
        let (gl, gu) = nlp.constraint_bounds();
        let (mut xl, mut xu, mut gl, mut gu) = (xl.to_vec(), xu.to_vec(), gl.to_vec(), gu.to_vec());
        let nnz = nlp.jacobian_structure().0.len();
        let nnz_h = nlp.hessian_structure().map_or(0, |(r, _)| r.len());
        let too_big = |k: usize| k > Index::MAX as usize;
        if too_big(n) || too_big(m) || too_big(nnz) || too_big(nnz_h) {
            return Err(OcpError::Ipopt(format!(
                "problem too large for IPOPT's int indices (n {n}, m {m}, nonzeros {nnz})"
            )));
        }
        // SAFETY: bound arrays have lengths n and m; IPOPT copies them.
        let raw = unsafe {
            CreateIpoptProblem(
                n as Index,
                xl.as_mut_ptr(),
                xu.as_mut_ptr(),
                m as Index,
                gl.as_mut_ptr(),
                gu.as_mut_ptr(),
                nnz as Index,
                nnz_h as Index,
                0,
                cb_f,
                cb_g,
                cb_grad_f,
                cb_jac_g,
                cb_h,
            )
        };
        if raw.is_null() {
            return Err(OcpError::Ipopt("CreateIpoptProblem returned null".into()));
        }
        let handle = Handle(raw);
        // An NLP with its own Hessian is solved with it, whatever the options say.
        let mut options = self.settings.options.clone();
        if nlp.hessian_structure().is_some() {
            options.retain(|(k, _)| !k.starts_with("hessian_approximation"));
            options.push((
                "hessian_approximation".into(),
                IpoptValue::Str("exact".into()),
            ));
        }
        let warm = start_options(&self.start, n, m, &mut options);
        for (name, value) in &options {
            let bad = || OcpError::IpoptOption {
                name: name.clone(),
                value: format!("{value:?}"),
            };
            let key = CString::new(name.as_str()).map_err(|_| bad())?;
            // SAFETY: valid C strings for the duration of the call; IPOPT copies them.
            let ok = unsafe {
                match value {
                    IpoptValue::Str(s) => {
                        let v = CString::new(s.as_str()).map_err(|_| bad())?;
                        AddIpoptStrOption(handle.0, key.as_ptr() as *mut i8, v.as_ptr() as *mut i8)
                    }
                    IpoptValue::Num(v) => AddIpoptNumOption(handle.0, key.as_ptr() as *mut i8, *v),
                    // An integer given for a Number option (e.g. `mu_init = 1`) is that number.
                    IpoptValue::Int(v) => {
                        let ok = AddIpoptIntOption(handle.0, key.as_ptr() as *mut i8, *v);
                        if is_true(ok) {
                            ok
                        } else {
                            AddIpoptNumOption(handle.0, key.as_ptr() as *mut i8, f64::from(*v))
                        }
                    }
                }
            };
            if !is_true(ok) {
                return Err(bad());
            }
        }
        // SAFETY: valid handle and callback.
        unsafe { SetIntermediateCallback(handle.0, cb_intermediate) };
        let objective_scale = nlp.objective_scale();
        let mut data = CallbackData {
            nlp,
            control,
            start: Instant::now(),
            objective_scale,
            iterations: 0,
            mu: f64::NAN,
            iteration_limit: self.iteration_limit,
            limit_reached: false,
        };
        let mut x = x0.to_vec();
        let (mut lambda, mut zl, mut zu) =
            warm.unwrap_or_else(|| (vec![0.0; m], vec![0.0; n], vec![0.0; n]));
        let mut g = vec![0.0; m];
        let mut obj = f64::NAN;
        // SAFETY: arrays sized n/m as IPOPT expects; `data` outlives the call.
        let code = unsafe {
            IpoptSolve(
                handle.0,
                x.as_mut_ptr(),
                g.as_mut_ptr(),
                &mut obj,
                lambda.as_mut_ptr(),
                zl.as_mut_ptr(),
                zu.as_mut_ptr(),
                &mut data as *mut CallbackData as *mut c_void,
            )
        };
        let status = if data.limit_reached {
            SolveStatus::MaxIterations
        } else {
            map_status(code)
        };
        Ok(NlpResult {
            status,
            x,
            lambda,
            objective: obj,
            iterations: data.iterations,
            z_lower: zl,
            z_upper: zu,
            mu: data.mu,
        })
    }
    fn set_start(&mut self, start: Start) {
        self.start = start;
    }
    fn limit_iterations(&mut self, max: Option<usize>) {
        self.iteration_limit = max;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn value<'a>(options: &'a [(String, IpoptValue)], name: &str) -> Option<&'a IpoptValue> {
        let mut found = options.iter().filter(|(k, _)| k == name);
        let first = found.next().map(|(_, v)| v);
        assert!(found.next().is_none(), "{name} set twice");
        first
    }

    #[test]
    fn a_start_near_a_solution_sets_a_small_barrier_parameter_and_small_pushes() {
        let mut options = vec![
            ("mu_init".to_string(), IpoptValue::Num(0.1)),
            ("bound_push".to_string(), IpoptValue::Num(1e-2)),
        ];
        let multipliers = start_options(&Start::Near { mu: 1e-6 }, 3, 2, &mut options);
        assert!(multipliers.is_none());
        assert_eq!(value(&options, "mu_init"), Some(&IpoptValue::Num(1e-6)));
        for k in [
            "bound_push",
            "bound_frac",
            "slack_bound_push",
            "slack_bound_frac",
        ] {
            assert_eq!(value(&options, k), Some(&IpoptValue::Num(NEAR_BOUND_PUSH)));
        }
        assert_eq!(value(&options, "warm_start_init_point"), None);
    }

    #[test]
    fn a_warm_start_passes_its_multipliers_only_when_they_fit() {
        let from = NlpResult {
            status: SolveStatus::MaxIterations,
            x: vec![0.0; 3],
            lambda: vec![1.0, 2.0],
            objective: 0.0,
            iterations: 5,
            z_lower: vec![0.1; 3],
            z_upper: vec![0.2; 3],
            mu: 1e-4,
        };
        let mut options = vec![];
        let multipliers = start_options(&Start::warm(&from), 3, 2, &mut options);
        assert_eq!(
            multipliers,
            Some((vec![1.0, 2.0], vec![0.1; 3], vec![0.2; 3]))
        );
        assert_eq!(
            value(&options, "warm_start_init_point"),
            Some(&IpoptValue::Str("yes".into()))
        );
        assert_eq!(value(&options, "mu_init"), Some(&IpoptValue::Num(1e-4)));
        let mut options = vec![];
        assert!(start_options(&Start::warm(&from), 4, 2, &mut options).is_none());
        assert!(options.is_empty());
        assert!(start_options(&Start::Cold, 3, 2, &mut options).is_none());
        assert!(options.is_empty());
    }
}
