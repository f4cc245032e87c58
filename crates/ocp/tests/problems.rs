//! Problems with known answers (Moco's testMocoAnalytic ladder), order of accuracy, derivative
//! checks against finite differences and bad-input errors.

use ocp::process::ProcessTuning;
use ocp::{
    solve, Bounds, ConstraintInfo, DynamicsForm, Endpoints, FinalTime, Guess, HandOver,
    HessianMode, IpoptSettings, IpoptSolver, Nlp, NoProgress, OcpError, OcpFunctions, OcpProblem,
    OcpSettings, Point, Solution, SolveControl, Transcribed, Transcription,
};
use spatial::Scalar;

fn run<F: OcpFunctions>(
    p: &OcpProblem,
    f: &F,
    guess: &Guess,
    s: &OcpSettings,
) -> Result<Solution, OcpError> {
    let mut settings = IpoptSettings::default();
    settings.set_num("tol", 1e-10);
    let mut progress = NoProgress;
    let control = SolveControl {
        progress: &mut progress,
        stop: None,
    };
    solve(p, f, guess, s, &mut IpoptSolver::new(settings), control)
}

/// Solves with the limited-memory and with the exact Hessian, and with three limited-memory
/// iterations handed over to the exact Hessian both ways (warm, and restarted from the best
/// iterate), checks that all reach the same optimum (objective and final time within 1e-6
/// relative), and returns the exact-Hessian one.
fn run_both<F: OcpFunctions>(
    p: &OcpProblem,
    f: &F,
    guess: &Guess,
    s: &OcpSettings,
) -> Result<Solution, OcpError> {
    let mut s = s.clone();
    s.hessian = HessianMode::LimitedMemory;
    let quasi = run(p, f, guess, &s)?;
    s.hessian = HessianMode::Exact;
    let exact = run(p, f, guess, &s)?;
    // Three limited-memory iterations, then the exact Hessian warm-started from there.
    s.limited_memory_iterations = 3;
    let switched = run(p, f, guess, &s)?;
    s.hand_over = HandOver::Restart;
    let restarted = run(p, f, guess, &s)?;
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1e-3);
    eprintln!(
        "  iterations: limited-memory {}, exact {}, 3 + exact {}, 3 + exact restarted {}",
        quasi.iterations, exact.iterations, switched.iterations, restarted.iterations
    );
    for (name, other) in [
        ("limited-memory", &quasi),
        ("3 + exact", &switched),
        ("3 + exact restarted", &restarted),
    ] {
        assert!(
            close(other.objective, exact.objective) && close(other.final_time, exact.final_time),
            "{name} J {} t_f {} vs exact J {} t_f {}",
            other.objective,
            other.final_time,
            exact.objective,
            exact.final_time
        );
    }
    assert!(switched.iterations > 3 && restarted.iterations > 3);
    assert_eq!(
        (switched.exact_hessian_from, restarted.exact_hessian_from),
        (Some(3), Some(3))
    );
    Ok(exact)
}

fn settings(t: Transcription, n: usize) -> OcpSettings {
    OcpSettings {
        transcription: t,
        intervals: n,
        threads: 2,
        ..Default::default()
    }
}

const RADAU3: Transcription = Transcription::Radau { degree: 3 };

// ---------------------------------------------------------------- minimum-time double integrator

/// ẍ = u, |u| ≤ u_max, rest to rest over distance d, minimise t_f: bang–bang, t_f = 2√(d/u_max).
struct DoubleIntegrator;
impl OcpFunctions for DoubleIntegrator {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.x[1];
        out[1] = pt.u[0];
    }
    fn mayer<T: Scalar>(&self, e: &Endpoints<'_, T>, out: &mut [T]) {
        out[0] = e.tf;
    }
}

fn double_integrator(d: f64, u_max: f64) -> OcpProblem {
    let mut p = OcpProblem::new(
        0.0,
        FinalTime::Free {
            bounds: Bounds::new(0.1, 20.0),
            guess: 3.0,
        },
    );
    p.add_state(
        "x",
        Bounds::new(-10.0, 10.0),
        Bounds::fixed(0.0),
        Bounds::fixed(d),
    );
    p.add_state(
        "v",
        Bounds::new(-10.0, 10.0),
        Bounds::fixed(0.0),
        Bounds::fixed(0.0),
    );
    p.add_control("u", Bounds::new(-u_max, u_max));
    p.add_endpoint_term("final_time");
    p
}

/// t_f within 2e-3 relative for trapezoidal (measured 6.3e-4 on 40 intervals: the switch blurs
/// over one interval) and 5e-8 for Radau-3 (measured 4.9e-9, about IPOPT's tolerance: by
/// symmetry the switch falls on a mesh point and the piecewise-constant control is exact). The control saturates at ±u_max away from
/// the switch.
#[test]
fn minimum_time_double_integrator() {
    ocp::process::tune_once(&ProcessTuning::default());
    let (d, u_max) = (3.0, 1.5);
    let exact = 2.0 * (d / u_max).sqrt();
    for t in [Transcription::Trapezoidal, RADAU3] {
        let sol = run_both(
            &double_integrator(d, u_max),
            &DoubleIntegrator,
            &Guess::default(),
            &settings(t, 40),
        )
        .unwrap();
        eprintln!(
            "double integrator {t:?}: t_f error {:.3e}",
            (sol.final_time - exact).abs() / exact
        );
        let tol = if t == RADAU3 { 5e-8 } else { 2e-3 };
        assert!(
            (sol.final_time - exact).abs() < tol * exact,
            "{t:?}: t_f {} vs {exact}",
            sol.final_time
        );
        let u = sol.controls.column("u").unwrap();
        let times = &sol.controls.time;
        for (k, (&ti, &ui)) in times.iter().zip(&u).enumerate() {
            let away = (ti - exact / 2.0).abs() > 0.15 * exact;
            if away && k + 1 < u.len() {
                let expect = if ti < exact / 2.0 { u_max } else { -u_max };
                assert!(
                    (ui - expect).abs() < 1e-3 * u_max,
                    "{t:?}: u({ti}) = {ui}, expected {expect}"
                );
            }
        }
    }
}

// ---------------------------------------------------------------- LQR vs Riccati

/// ẋ = a x + b u, J = ∫ (q x² + r u²) dt + s x(T)². With s the positive root P of the algebraic
/// Riccati equation 2aP − b²P²/r + q = 0, the Riccati solution is P(t) ≡ P, so
/// J* = P x₀², u = −(b/r) P x and x(t) = x₀ exp((a − b²P/r) t). a = 0.5, b = 1, q = 1, r = 0.5
/// give P = 1 and a closed-loop rate −1.5.
struct Lqr {
    a: f64,
    b: f64,
    q: f64,
    r: f64,
    s: f64,
}
impl OcpFunctions for Lqr {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.x[0] * self.a + pt.u[0] * self.b;
    }
    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.x[0].sq() * self.q + pt.u[0].sq() * self.r;
    }
    fn mayer<T: Scalar>(&self, e: &Endpoints<'_, T>, out: &mut [T]) {
        out[0] = e.xf[0].sq() * self.s;
    }
}

fn lqr_problem(x0: f64, horizon: f64) -> OcpProblem {
    let mut p = OcpProblem::new(0.0, FinalTime::Fixed(horizon));
    p.add_state("x", Bounds::new(-5.0, 5.0), Bounds::fixed(x0), Bounds::FREE);
    p.add_control("u", Bounds::new(-10.0, 10.0));
    p.add_integral("state_and_effort");
    p.add_endpoint_term("terminal");
    p
}

/// An LQR whose Riccati equation has the steady solution P = 1 (a = 0.5, b = 1, q = 1, r = 0.5).
const STEADY_LQR: Lqr = Lqr {
    a: 0.5,
    b: 1.0,
    q: 1.0,
    r: 0.5,
    s: 1.0,
};

/// J* = P x₀² to 5e-4 relative (trapezoidal, 100 intervals: O(h²), measured 2.2e-4) and 3e-3
/// (Radau-3, 20 intervals: piecewise-constant controls make it O(h²), measured 1.2e-3); the state
/// follows x₀ e^{−1.5t} to 5e-3 absolute.
#[test]
fn lqr_matches_riccati() {
    ocp::process::tune_once(&ProcessTuning::default());
    let f = STEADY_LQR;
    let (x0, horizon) = (1.0, 2.0);
    let p_ss = 1.0;
    assert!((2.0 * f.a * p_ss - f.b * f.b * p_ss * p_ss / f.r + f.q).abs() < 1e-15);
    for (t, n, tol_j, tol_x) in [
        (Transcription::Trapezoidal, 100, 5e-4, 5e-3),
        (RADAU3, 20, 3e-3, 5e-3),
    ] {
        let sol = run_both(
            &lqr_problem(x0, horizon),
            &f,
            &Guess::default(),
            &settings(t, n),
        )
        .unwrap();
        let exact = p_ss * x0 * x0;
        eprintln!(
            "LQR {t:?} N={n}: J error {:.3e}",
            (sol.objective - exact).abs() / exact
        );
        assert!(
            (sol.objective - exact).abs() < tol_j * exact,
            "{t:?}: J {} vs {exact}",
            sol.objective
        );
        let xs = sol.states.column("x").unwrap();
        for (ti, xi) in sol.states.time.iter().zip(&xs) {
            let e = x0 * (-1.5 * ti).exp();
            assert!((xi - e).abs() < tol_x, "{t:?}: x({ti}) = {xi} vs {e}");
        }
        // The Mayer and Lagrange parts are reported separately and sum to the objective.
        let sum: f64 = sol.objective_terms.iter().map(|(_, v)| v).sum();
        assert!((sum - sol.objective).abs() < 1e-12);
        assert!(
            (sol.objective_terms[1].1 - (x0 * (-1.5 * horizon).exp()).powi(2)).abs() < 10.0 * tol_x
        );
    }
}

/// The switch to the exact Hessian happens only at `limited_memory_iterations`: a first solve
/// that reaches IPOPT's own `max_iter` before then ends the solve there.
#[test]
fn the_solvers_own_iteration_limit_ends_the_limited_memory_phase_without_a_switch() {
    ocp::process::tune_once(&ProcessTuning::default());
    let mut s = settings(RADAU3, 20);
    s.hessian = HessianMode::Exact;
    s.limited_memory_iterations = 5;
    let mut ipopt = IpoptSettings::default();
    ipopt.set_int("max_iter", 2);
    let mut progress = NoProgress;
    let control = SolveControl {
        progress: &mut progress,
        stop: None,
    };
    let p = lqr_problem(1.0, 2.0);
    match solve(
        &p,
        &STEADY_LQR,
        &Guess::default(),
        &s,
        &mut IpoptSolver::new(ipopt),
        control,
    ) {
        Err(OcpError::NotSolved { status, partial }) => {
            assert_eq!(status, ocp::SolveStatus::MaxIterations);
            assert_eq!(partial.iterations, 2);
            assert_eq!(partial.timing.hessian_evaluations, 0);
        }
        other => panic!(
            "expected MaxIterations after 2 iterations, got {:?}",
            other.map(|s| s.iterations)
        ),
    }
}

/// The swing-up from hanging at rest to upright at rest in `horizon`, and a guess that turns
/// the pendulum linearly.
fn pendulum_problem(horizon: f64) -> (OcpProblem, Guess) {
    let pi = std::f64::consts::PI;
    let mut p = OcpProblem::new(0.0, FinalTime::Fixed(horizon));
    p.add_state(
        "theta",
        Bounds::new(-2.0 * pi, 2.0 * pi),
        Bounds::fixed(0.0),
        Bounds::fixed(pi),
    );
    p.add_state(
        "omega",
        Bounds::new(-20.0, 20.0),
        Bounds::fixed(0.0),
        Bounds::fixed(0.0),
    );
    p.add_control("u", Bounds::new(-30.0, 30.0));
    p.add_integral("effort");
    let mut guess = Guess {
        time: vec![0.0, horizon],
        ..Default::default()
    };
    guess.columns.insert("theta".into(), vec![0.0, pi]);
    (p, guess)
}

/// Solves to IPOPT's tolerance 1e-10 and returns the solution with every iteration reported.
fn solve_recording<F: OcpFunctions>(
    p: &OcpProblem,
    f: &F,
    guess: &Guess,
    s: &OcpSettings,
) -> (Solution, Vec<ocp::IterationInfo>) {
    let mut seen = vec![];
    let mut sink = |info: &ocp::IterationInfo| seen.push(*info);
    let mut ipopt = IpoptSettings::default();
    ipopt.set_num("tol", 1e-10);
    let control = SolveControl {
        progress: &mut sink,
        stop: None,
    };
    let sol = solve(p, f, guess, s, &mut IpoptSolver::new(ipopt), control).unwrap();
    (sol, seen)
}

/// The 2 s pendulum swing-up at 50 × LGR-3, its limited-memory solution, and the settings
/// switched to the exact Hessian (the hand-over tests' common start).
fn pendulum_with_its_limited_memory_solution(
) -> (OcpProblem, Guess, Pendulum, OcpSettings, Solution) {
    ocp::process::tune_once(&ProcessTuning::default());
    let (p, guess) = pendulum_problem(2.0);
    let f = Pendulum { g_over_l: 9.81 };
    let mut s = settings(RADAU3, 50);
    let quasi = run(&p, &f, &guess, &s).unwrap();
    s.hessian = HessianMode::Exact;
    (p, guess, f, s, quasi)
}

/// With `hand_over_infeasibility`, the exact Hessian takes over at the first iteration that
/// ends a run of `HAND_OVER_RUN` limited-memory iterates at or below the threshold, long before
/// `limited_memory_iterations`, and the solve reaches the limited-memory solve's optimum. A
/// stop asked for during the limited-memory phase still ends the solve there.
#[test]
fn the_exact_hessian_takes_over_once_the_iterates_are_nearly_feasible() {
    let (p, guess, f, mut s, quasi) = pendulum_with_its_limited_memory_solution();
    s.limited_memory_iterations = 1000;
    s.hand_over_infeasibility = 1e-2;
    let (sol, seen) = solve_recording(&p, &f, &guess, &s);
    let k = sol.exact_hessian_from.expect("no hand-over");
    let run_len = ocp::HAND_OVER_RUN;
    let feasible = |i: &ocp::IterationInfo| i.primal_infeasibility <= 1e-2 && !i.restoration;
    // The limited-memory solve reports iterations 0..=k and stops at k, the last of the run;
    // the exact solve then reports its start, that same point, as iteration k again.
    let first = &seen[..=k];
    assert!(first.iter().enumerate().all(|(n, i)| i.iteration == n));
    assert_eq!(seen[k + 1].iteration, k);
    assert!(first[k + 1 - run_len..].iter().all(feasible), "{k}");
    assert!(
        !first[k - run_len..k].iter().all(feasible),
        "the run was complete before iteration {k}"
    );
    assert!(k < 1000 && sol.iterations > k && sol.timing.hessian_evaluations > 0);
    let close = (sol.objective - quasi.objective).abs() <= 1e-6 * quasi.objective;
    assert!(
        close,
        "J {} vs limited-memory {}",
        sol.objective, quasi.objective
    );

    use std::sync::atomic::{AtomicBool, Ordering};
    let stop = AtomicBool::new(false);
    let mut stopper = |info: &ocp::IterationInfo| {
        if info.iteration >= 2 {
            stop.store(true, Ordering::Relaxed);
        }
    };
    let err = solve(
        &p,
        &f,
        &guess,
        &s,
        &mut IpoptSolver::default(),
        SolveControl {
            progress: &mut stopper,
            stop: Some(&stop),
        },
    )
    .err()
    .unwrap();
    match err {
        OcpError::NotSolved { status, partial } => {
            assert_eq!(status, ocp::SolveStatus::UserRequestedStop);
            assert_eq!(partial.iterations, 2);
            assert_eq!(partial.timing.hessian_evaluations, 0);
            assert_eq!(partial.exact_hessian_from, None);
        }
        other => panic!("expected a stop, got {other}"),
    }
}

/// A restart hand-over ([`HandOver::Restart`]) starts the exact phase from one of the
/// limited-memory iterates (the best), a warm one from the last; both reach the
/// limited-memory solve's optimum. (IPOPT reports μ = 1 at every solve's iteration 0, so the
/// barrier parameter of the start is checked by the unit test of the start options.)
#[test]
fn a_restart_hand_over_starts_from_a_limited_memory_iterate_and_reaches_the_optimum() {
    let (p, guess, f, mut s, quasi) = pendulum_with_its_limited_memory_solution();
    s.limited_memory_iterations = 8;
    for hand_over in [HandOver::Warm, HandOver::Restart] {
        s.hand_over = hand_over;
        let (sol, seen) = solve_recording(&p, &f, &guess, &s);
        assert_eq!(sol.exact_hessian_from, Some(8));
        // seen[0..=8]: the limited-memory phase; seen[9]: the exact phase's start.
        let (first, start) = (&seen[..=8], &seen[9]);
        assert_eq!(start.iteration, 8);
        let relative = |a: f64, b: f64| (a - b).abs() / a.abs().max(b.abs()).max(1e-12);
        match hand_over {
            HandOver::Warm => {
                assert!(relative(start.objective, first[8].objective) < 1e-9);
            }
            HandOver::Restart => {
                assert!(
                    first
                        .iter()
                        .any(|i| relative(start.objective, i.objective) < 1e-6),
                    "the restart's start J {} is none of the limited-memory iterates'",
                    start.objective
                );
            }
        }
        let close = (sol.objective - quasi.objective).abs() <= 1e-6 * quasi.objective;
        assert!(
            close,
            "{hand_over:?}: J {} vs limited-memory {}",
            sol.objective, quasi.objective
        );
    }
}

// ---------------------------------------------------------------- control pair at the ends

/// ẋ = u, minimise ∫ (u − t)² dt on [0, 1] with the boundary pair u(0) = u(1) (Moco's
/// `addControlPair`). Trapezoidal: every interior node takes u = t; the two end nodes share
/// one value c minimising (h/2)(c² + (c − 1)²), so c = 1/2 (exact up to IPOPT's tolerance).
/// Radau: the first and last interval controls are equal, and the interior intervals keep the
/// unconstrained optimum (their quadrature mean of t), which the pair must not disturb.
struct ControlPair;
impl OcpFunctions for ControlPair {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.u[0];
    }
    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = (pt.u[0] - pt.t).sq();
    }
    fn boundary<T: Scalar>(&self, e: &Endpoints<'_, T>, out: &mut [T]) {
        out[0] = e.u0[0] - e.uf[0];
    }
}

#[test]
fn boundary_constraints_pair_controls() {
    ocp::process::tune_once(&ProcessTuning::default());
    let mut p = OcpProblem::new(0.0, FinalTime::Fixed(1.0));
    p.add_state(
        "x",
        Bounds::new(-5.0, 5.0),
        Bounds::fixed(0.0),
        Bounds::FREE,
    );
    p.add_control("u", Bounds::new(-5.0, 5.0));
    p.add_integral("misfit");
    p.add_boundary_constraint("u periodic", Bounds::fixed(0.0));
    let n = 10;
    let sol = run(
        &p,
        &ControlPair,
        &Guess::default(),
        &settings(Transcription::Trapezoidal, n),
    )
    .unwrap();
    let u = sol.controls.column("u").unwrap();
    assert_eq!(u.len(), n + 1);
    assert!(
        (u[0] - 0.5).abs() < 1e-7 && (u[n] - 0.5).abs() < 1e-7,
        "{u:?}"
    );
    for (k, uk) in u.iter().enumerate().take(n).skip(1) {
        assert!((uk - k as f64 / n as f64).abs() < 1e-7, "u[{k}] = {uk}");
    }
    let sol = run(&p, &ControlPair, &Guess::default(), &settings(RADAU3, n)).unwrap();
    let u = sol.controls.column("u").unwrap();
    let (first, last) = (u[0], u[u.len() - 1]);
    assert!((first - last).abs() < 1e-7, "{first} vs {last}");
    // Interval 1 ([0.1, 0.2]) keeps its quadrature mean of t, which lies inside the interval.
    let interior = sol
        .controls
        .time
        .iter()
        .zip(&u)
        .find(|(t, _)| (**t - 0.1).abs() < 1e-9)
        .map(|(_, v)| *v)
        .unwrap();
    assert!(interior > 0.1 && interior < 0.2, "{interior}");
}

// ---------------------------------------------------------------- brachistochrone

/// ẋ = v sin θ, ẏ = v cos θ, v̇ = g cos θ (y downwards), minimum time from rest at the origin
/// to (x_f, y_f). The optimum is the cycloid x = R(φ − sin φ), y = R(1 − cos φ), t_f = φ_f √(R/g).
struct Brachistochrone {
    g: f64,
}
impl OcpFunctions for Brachistochrone {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let (s, c) = pt.u[0].sin_cos();
        out[0] = pt.x[2] * s;
        out[1] = pt.x[2] * c;
        out[2] = c * self.g;
    }
    fn mayer<T: Scalar>(&self, e: &Endpoints<'_, T>, out: &mut [T]) {
        out[0] = e.tf;
    }
}

fn cycloid_time(xf: f64, yf: f64, g: f64) -> f64 {
    let ratio = xf / yf;
    let (mut lo, mut hi) = (1e-9, 2.0 * std::f64::consts::PI - 1e-9);
    for _ in 0..200 {
        let phi = 0.5 * (lo + hi);
        if (phi - phi.sin()) / (1.0 - phi.cos()) < ratio {
            lo = phi;
        } else {
            hi = phi;
        }
    }
    let phi = 0.5 * (lo + hi);
    let radius = yf / (1.0 - phi.cos());
    phi * (radius / g).sqrt()
}

/// t_f to 2e-4 relative with Radau-3 on 40 intervals (measured 6.8e-5: the paper's piecewise-
/// constant controls make the scheme O(h²) on controlled problems, 2.7e-4 at 20 intervals) and to
/// 1e-4 with trapezoidal on 60 intervals (measured 3.0e-5); energy v² = 2gy holds to 1e-3 of 2g·y_f.
#[test]
fn brachistochrone_matches_cycloid() {
    ocp::process::tune_once(&ProcessTuning::default());
    let (xf, yf, g) = (1.0, 0.6, 9.81);
    let exact = cycloid_time(xf, yf, g);
    let mut p = OcpProblem::new(
        0.0,
        FinalTime::Free {
            bounds: Bounds::new(0.05, 5.0),
            guess: 1.0,
        },
    );
    p.add_state(
        "x",
        Bounds::new(-1.0, 5.0),
        Bounds::fixed(0.0),
        Bounds::fixed(xf),
    );
    p.add_state(
        "y",
        Bounds::new(-1.0, 5.0),
        Bounds::fixed(0.0),
        Bounds::fixed(yf),
    );
    p.add_state(
        "v",
        Bounds::new(-1.0, 20.0),
        Bounds::fixed(0.0),
        Bounds::FREE,
    );
    p.add_control("theta", Bounds::new(0.0, std::f64::consts::PI));
    p.add_endpoint_term("final_time");
    let mut guess = Guess {
        time: vec![0.0, 1.0],
        ..Default::default()
    };
    guess.columns.insert("x".into(), vec![0.0, xf]);
    guess.columns.insert("y".into(), vec![0.0, yf]);
    guess.columns.insert("v".into(), vec![0.0, 3.0]);
    guess.columns.insert("theta".into(), vec![1.0, 1.0]);
    for (t, n, tol) in [(RADAU3, 40, 2e-4), (Transcription::Trapezoidal, 60, 1e-4)] {
        let sol = run_both(&p, &Brachistochrone { g }, &guess, &settings(t, n)).unwrap();
        eprintln!(
            "brachistochrone {t:?} N={n}: t_f error {:.3e}",
            (sol.final_time - exact).abs() / exact
        );
        assert!(
            (sol.final_time - exact).abs() < tol * exact,
            "{t:?}: t_f {} vs {exact}",
            sol.final_time
        );
        // Energy: v² = 2 g y along the whole path (exact for the continuous dynamics).
        let (ys, vs) = (
            sol.states.column("y").unwrap(),
            sol.states.column("v").unwrap(),
        );
        for (y, v) in ys.iter().zip(&vs) {
            assert!(
                (v * v - 2.0 * g * y).abs() < 1e-3 * 2.0 * g * yf,
                "{t:?}: v² {} vs 2gy {}",
                v * v,
                2.0 * g * y
            );
        }
    }
}

// ---------------------------------------------------------------- pendulum swing-up

/// θ̈ = −(g/l) sin θ + u, from hanging at rest to upright at rest in T = 2 s, minimising ∫u².
struct Pendulum {
    g_over_l: f64,
}
impl OcpFunctions for Pendulum {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.x[1];
        out[1] = pt.u[0] - pt.x[0].sin() * self.g_over_l;
    }
    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.u[0].sq();
    }
}

/// RK4 (step 1e-4) of the pendulum under a control given as a function of time.
fn simulate_pendulum(g_over_l: f64, horizon: f64, u: impl Fn(f64) -> f64) -> (f64, f64) {
    let n = 20000;
    let h = horizon / n as f64;
    let f = |t: f64, th: f64, om: f64| (om, u(t) - g_over_l * th.sin());
    let (mut th, mut om) = (0.0, 0.0);
    for k in 0..n {
        let t = k as f64 * h;
        let (a1, b1) = f(t, th, om);
        let (a2, b2) = f(t + h / 2.0, th + h / 2.0 * a1, om + h / 2.0 * b1);
        let (a3, b3) = f(t + h / 2.0, th + h / 2.0 * a2, om + h / 2.0 * b2);
        let (a4, b4) = f(t + h, th + h * a3, om + h * b3);
        th += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        om += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
    }
    (th, om)
}

/// Re-simulating the optimal control (linear between trapezoidal nodes, piecewise constant for
/// Radau) reaches the upright state: |Δθ| + |Δω| < 5e-2 (O(h²) transcription error amplified by
/// the unstable upright equilibrium over the swing); the two schemes' costs agree to 1e-2.
#[test]
fn pendulum_swing_up() {
    ocp::process::tune_once(&ProcessTuning::default());
    let f = Pendulum { g_over_l: 9.81 };
    let horizon = 2.0;
    let pi = std::f64::consts::PI;
    let (p, guess) = pendulum_problem(horizon);
    let mut costs = vec![];
    for (t, n) in [(Transcription::Trapezoidal, 100), (RADAU3, 50)] {
        let sol = run(&p, &f, &guess, &settings(t, n)).unwrap();
        let (tu, uu) = (sol.controls.time.clone(), sol.controls.column("u").unwrap());
        let control = |time: f64| {
            let k = tu.partition_point(|&x| x <= time).clamp(1, tu.len());
            if t == RADAU3 || k == tu.len() {
                uu[k - 1]
            } else {
                let w = (time - tu[k - 1]) / (tu[k] - tu[k - 1]);
                uu[k - 1] * (1.0 - w) + uu[k] * w
            }
        };
        let (th, om) = simulate_pendulum(f.g_over_l, horizon, control);
        let err = (th - pi).abs() + om.abs();
        eprintln!(
            "pendulum {t:?} N={n}: cost {:.6}, re-simulated end error {err:.3e}",
            sol.objective
        );
        assert!(err < 5e-2, "{t:?}: re-simulated end ({th}, {om})");
        costs.push(sol.objective);
    }
    assert!(
        (costs[0] - costs[1]).abs() < 1e-2 * costs[1],
        "costs {costs:?}"
    );
}

// ---------------------------------------------------------------- order of accuracy

/// Harmonic oscillator ẋ₁ = x₂, ẋ₂ = −x₁ from (1, 0) over T = 2 with no controls (the square
/// NLP is the collocation solution), in explicit or implicit form.
struct Oscillator;
impl OcpFunctions for Oscillator {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        if pt.xdot.is_empty() {
            out[0] = pt.x[1];
            out[1] = -pt.x[0];
        } else if out.len() == 1 {
            out[0] = pt.xdot[1] + pt.x[0];
        } else {
            out[0] = pt.xdot[0] - pt.x[1];
            out[1] = pt.xdot[1] + pt.x[0];
        }
    }
    fn explicit_dynamics<T: Scalar>(&self, pt: &Point<'_, T>, xdot: &mut [T]) {
        xdot[0] = pt.x[1];
    }
    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.x[0].sq();
    }
}

/// Explicit, implicit (both ẋ variables) or semi-implicit (ẋ₁ explicit, ẋ₂ a variable).
#[derive(Clone, Copy, PartialEq, Debug)]
enum Form {
    Explicit,
    Implicit,
    SemiImplicit,
}

fn oscillator(form: Form) -> OcpProblem {
    let mut p = OcpProblem::new(0.0, FinalTime::Fixed(2.0));
    p.add_state(
        "x1",
        Bounds::new(-2.0, 2.0),
        Bounds::fixed(1.0),
        Bounds::FREE,
    );
    p.add_state(
        "x2",
        Bounds::new(-2.0, 2.0),
        Bounds::fixed(0.0),
        Bounds::FREE,
    );
    p.add_integral("x1_squared");
    let semi = form == Form::SemiImplicit;
    if form != Form::Explicit {
        let names: &[&str] = if semi { &["r2"] } else { &["r1", "r2"] };
        p.dynamics = DynamicsForm::Implicit {
            state_derivative_bounds: vec![Bounds::new(-3.0, 3.0); 2],
            residuals: names
                .iter()
                .map(|n| ConstraintInfo {
                    name: n.to_string(),
                    bounds: Bounds::fixed(0.0),
                })
                .collect(),
            explicit: if semi { vec![0] } else { vec![] },
        };
    }
    p
}

/// Least-squares slope of log(error) against log(h).
fn slope(h: &[f64], e: &[f64]) -> f64 {
    let lx: Vec<f64> = h.iter().map(|v| v.ln()).collect();
    let ly: Vec<f64> = e.iter().map(|v| v.ln()).collect();
    let (mx, my) = (
        lx.iter().sum::<f64>() / lx.len() as f64,
        ly.iter().sum::<f64>() / ly.len() as f64,
    );
    let num: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let den: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    num / den
}

/// Final-state error against (cos T, −sin T) falls as h² for trapezoidal (slope in [1.8, 2.2])
/// and as h^{2d−1} = h⁵ for Radau-3 at the mesh points (slope ≥ 4.5); the integral ∫x₁² =
/// T/2 + sin 2T / 4 converges at order 2 (trapezoidal, slope in [1.8, 2.2]) and ≥ 4.5 (Radau).
/// The implicit and semi-implicit forms give the same states to 1e-9 (same collocation equations).
#[test]
fn order_of_accuracy() {
    ocp::process::tune_once(&ProcessTuning::default());
    let horizon: f64 = 2.0;
    let exact_end = [horizon.cos(), -horizon.sin()];
    let exact_integral = horizon / 2.0 + (2.0 * horizon).sin() / 4.0;
    let cases = [
        (Transcription::Trapezoidal, vec![10, 20, 40, 80], 1.8, 2.2),
        (RADAU3, vec![2, 4, 8, 16], 4.5, 7.0),
    ];
    for (t, meshes, lo, hi) in cases {
        let (mut hs, mut es, mut js) = (vec![], vec![], vec![]);
        for &n in &meshes {
            let sol = run(
                &oscillator(Form::Explicit),
                &Oscillator,
                &Guess::default(),
                &settings(t, n),
            )
            .unwrap();
            let last = sol.states.data.last().unwrap();
            let e = (last[0] - exact_end[0]).abs() + (last[1] - exact_end[1]).abs();
            hs.push(horizon / n as f64);
            es.push(e);
            js.push((sol.objective - exact_integral).abs());
            for form in [Form::Implicit, Form::SemiImplicit] {
                let imp = run(
                    &oscillator(form),
                    &Oscillator,
                    &Guess::default(),
                    &settings(t, n),
                )
                .unwrap();
                for (a, b) in sol.states.data.iter().zip(&imp.states.data) {
                    assert!(
                        (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
                        "implicit differs"
                    );
                }
            }
        }
        let (se, sj) = (slope(&hs, &es), slope(&hs, &js));
        eprintln!("{t:?}: state errors {es:?} slope {se:.2}; integral errors {js:?} slope {sj:.2}");
        assert!(se > lo && se < hi, "{t:?}: state order {se}");
        assert!(sj > lo && sj < hi, "{t:?}: integral order {sj}");
    }
}

// ---------------------------------------------------------------- derivatives

/// A problem exercising every input path: free final time, parameters, time-dependence,
/// path, boundary, integral and Mayer terms, explicit or implicit dynamics.
struct Rich;
impl Rich {
    fn rates<T: Scalar>(pt: &Point<'_, T>) -> [T; 3] {
        let (x, u, p, t) = (pt.x, pt.u, pt.p, pt.t);
        let f0 = x[1] * p[0] + (t * 0.7).sin() * u[0];
        let f1 = -(x[0] * x[2]).sin() + u[1].sq() * p[1];
        let f2 = (x[0] * 0.3 - u[0] * 0.2).exp() - x[1] * x[2];
        [f0, f1, f2]
    }
}
impl OcpFunctions for Rich {
    fn explicit_dynamics<T: Scalar>(&self, pt: &Point<'_, T>, xdot: &mut [T]) {
        let [f0, _, f2] = Self::rates(pt);
        xdot[0] = f0;
        xdot[2] = f2;
    }
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        let x = pt.x;
        let [f0, f1, f2] = Self::rates(pt);
        if out.len() == 1 {
            // Semi-implicit: ẋ₀, ẋ₂ explicit, seen here through pt.xdot.
            out[0] = pt.xdot[1] * (x[2].sq() + 1.0) - f1 + pt.xdot[0] * pt.xdot[2] * 0.1;
        } else if pt.xdot.is_empty() {
            out[0] = f0;
            out[1] = f1;
            out[2] = f2;
        } else {
            out[0] = pt.xdot[0] - f0;
            out[1] = pt.xdot[1] * (x[2].sq() + 1.0) - f1;
            out[2] = pt.xdot[2] - f2 * pt.xdot[0];
        }
    }
    fn path<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.x[0].sq() + pt.u[1].sq() * pt.p[0];
        out[1] = (pt.x[1] + pt.u[0]).tanh() * pt.t;
    }
    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.u[0].sq() + pt.u[1].sq();
        out[1] = (pt.x[2] * pt.p[1]).cos() * pt.x[0];
    }
    fn mayer<T: Scalar>(&self, e: &Endpoints<'_, T>, out: &mut [T]) {
        out[0] = e.xf[0].sq() * e.tf + e.p[0] * e.x0[1];
    }
    fn boundary<T: Scalar>(&self, e: &Endpoints<'_, T>, out: &mut [T]) {
        out[0] = e.xf[1] - e.x0[1] * e.p[1];
        out[1] = e.xf[2].sin() + e.tf * e.x0[0] + e.u0[0] * e.uf[1];
    }
}

fn rich(form: Form) -> OcpProblem {
    let mut p = OcpProblem::new(
        0.1,
        FinalTime::Free {
            bounds: Bounds::new(0.5, 3.0),
            guess: 1.5,
        },
    );
    p.add_state(
        "a",
        Bounds::new(-2.0, 2.0),
        Bounds::new(-1.0, 1.0),
        Bounds::FREE,
    );
    p.add_state("b", Bounds::new(-3.0, 3.0), Bounds::FREE, Bounds::FREE);
    p.add_state("c", Bounds::FREE, Bounds::FREE, Bounds::new(-1.0, 1.0));
    p.add_control("u0", Bounds::new(-1.0, 1.0));
    p.add_control("u1", Bounds::new(-2.0, 0.5));
    p.add_parameter("p0", Bounds::new(0.5, 1.5));
    p.add_parameter("p1", Bounds::new(-1.0, 1.0));
    p.add_path_constraint("radius", Bounds::new(0.0, 4.0));
    p.add_path_constraint("tanh", Bounds::new(-1.0, 1.0));
    p.add_boundary_constraint("link", Bounds::fixed(0.0));
    p.add_boundary_constraint("end", Bounds::new(-1.0, 1.0));
    p.add_integral("effort");
    p.add_integral("wobble");
    p.add_endpoint_term("terminal");
    let semi = form == Form::SemiImplicit;
    if form != Form::Explicit {
        let names: &[&str] = if semi { &["r1"] } else { &["r0", "r1", "r2"] };
        p.dynamics = DynamicsForm::Implicit {
            state_derivative_bounds: vec![Bounds::new(-10.0, 10.0); 3],
            residuals: names
                .iter()
                .map(|n| ConstraintInfo {
                    name: n.to_string(),
                    bounds: Bounds::fixed(0.0),
                })
                .collect(),
            explicit: if semi { vec![0, 2] } else { vec![] },
        };
    }
    p
}

/// A point strictly inside the scaled bounds (clipped to [−1, 1]), fixed variables at their
/// value.
fn random_point(xl: &[f64], xu: &[f64], rng: &mut impl rand::Rng) -> Vec<f64> {
    (0..xl.len())
        .map(|j| {
            let (l, u) = (xl[j].max(-1.0), xu[j].min(1.0));
            if l == u {
                l
            } else {
                l + (u - l) * rng.gen_range(0.05..0.95)
            }
        })
        .collect()
}

/// The scaled NLP's Jacobian and gradient (dense, zero outside the pattern) equal central
/// differences (step 1e-5: truncation ~1e-10, round-off ~1e-11) to 1e-6·(1 + |value|) at three
/// random points, for both schemes and all three dynamics forms, on a non-uniform mesh. Entries
/// outside the pattern therefore must have zero finite difference: the pattern covers every
/// nonzero.
#[test]
fn jacobian_and_gradient_match_finite_differences() {
    ocp::process::tune_once(&ProcessTuning::default());
    use rand::SeedableRng;
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    for form in [Form::Explicit, Form::Implicit, Form::SemiImplicit] {
        for t in [
            Transcription::Trapezoidal,
            Transcription::Radau { degree: 2 },
            RADAU3,
        ] {
            let mut s = settings(t, 5);
            s.mesh = Some(vec![0.0, 0.1, 0.35, 0.5, 0.8, 1.0]);
            let p = rich(form);
            let mut nlp = Transcribed::new(&p, &Rich, &Guess::default(), &s).unwrap();
            let (n, m) = (nlp.num_variables(), nlp.num_constraints());
            let (rows, cols) = {
                let (r, c) = nlp.jacobian_structure();
                (r.to_vec(), c.to_vec())
            };
            let (xl, xu) = {
                let (l, u) = nlp.variable_bounds();
                (l.to_vec(), u.to_vec())
            };
            for _ in 0..3 {
                let x = random_point(&xl, &xu, &mut rng);
                let mut vals = vec![0.0; rows.len()];
                assert!(nlp.eval_jac_g(&x, &mut vals));
                let mut dense = vec![0.0; m * n];
                for k in 0..rows.len() {
                    dense[rows[k] as usize * n + cols[k] as usize] += vals[k];
                }
                let mut grad = vec![0.0; n];
                assert!(nlp.eval_grad_f(&x, &mut grad));
                let h = 1e-5;
                let (mut gp, mut gm) = (vec![0.0; m], vec![0.0; m]);
                for j in 0..n {
                    let mut xp = x.clone();
                    xp[j] += h;
                    let mut xm = x.clone();
                    xm[j] -= h;
                    assert!(nlp.eval_g(&xp, &mut gp) && nlp.eval_g(&xm, &mut gm));
                    for r in 0..m {
                        let fd = (gp[r] - gm[r]) / (2.0 * h);
                        let an = dense[r * n + j];
                        assert!(
                            (fd - an).abs() < 1e-6 * (1.0 + an.abs()),
                            "{t:?}: d[{}]/d[{}] analytic {an} vs fd {fd}",
                            nlp.constraint_name(r),
                            nlp.variable_name(j)
                        );
                    }
                    let fd = (nlp.eval_f(&xp).unwrap() - nlp.eval_f(&xm).unwrap()) / (2.0 * h);
                    assert!(
                        (fd - grad[j]).abs() < 1e-6 * (1.0 + grad[j].abs()),
                        "gradient {j}: {} vs {fd}",
                        grad[j]
                    );
                }
            }
        }
    }
}

/// The exact Hessian of the scaled Lagrangian `σ f + λᵀ g` (lower triangle, expanded) equals
/// central differences of its gradient `σ ∇f + Jᵀ λ` (step 1e-5) to 1e-6·(1 + |value|) at random
/// points and multipliers, for both schemes and all three dynamics forms, with a free final time
/// (duration-multiplied terms), parameters, path and boundary constraints. Entries outside the
/// pattern must have zero finite difference.
#[test]
fn hessian_matches_finite_differences_of_the_lagrangian_gradient() {
    ocp::process::tune_once(&ProcessTuning::default());
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    for form in [Form::Explicit, Form::Implicit, Form::SemiImplicit] {
        for t in [Transcription::Trapezoidal, RADAU3] {
            let mut s = settings(t, 4);
            s.mesh = Some(vec![0.0, 0.2, 0.45, 0.8, 1.0]);
            s.hessian = HessianMode::Exact;
            let p = rich(form);
            let mut nlp = Transcribed::new(&p, &Rich, &Guess::default(), &s).unwrap();
            let (n, m) = (nlp.num_variables(), nlp.num_constraints());
            let (jr, jc) = {
                let (r, c) = nlp.jacobian_structure();
                (r.to_vec(), c.to_vec())
            };
            let (hr, hc) = {
                let (r, c) = nlp.hessian_structure().expect("exact Hessian");
                (r.to_vec(), c.to_vec())
            };
            assert!(hr.iter().zip(&hc).all(|(r, c)| r >= c), "lower triangle");
            let (xl, xu) = {
                let (l, u) = nlp.variable_bounds();
                (l.to_vec(), u.to_vec())
            };
            let sigma = 0.7;
            let lambda: Vec<f64> = (0..m).map(|_| rng.gen_range(-2.0..2.0)).collect();
            let lagrangian_gradient = |nlp: &mut Transcribed<'_, Rich>, x: &[f64]| {
                let mut g = vec![0.0; n];
                assert!(nlp.eval_grad_f(x, &mut g));
                for v in &mut g {
                    *v *= sigma;
                }
                let mut jv = vec![0.0; jr.len()];
                assert!(nlp.eval_jac_g(x, &mut jv));
                for k in 0..jr.len() {
                    g[jc[k] as usize] += lambda[jr[k] as usize] * jv[k];
                }
                g
            };
            for _ in 0..2 {
                let x = random_point(&xl, &xu, &mut rng);
                let mut hv = vec![0.0; hr.len()];
                assert!(nlp.eval_h(&x, sigma, &lambda, &mut hv));
                let mut dense = vec![0.0; n * n];
                for k in 0..hr.len() {
                    let (r, c) = (hr[k] as usize, hc[k] as usize);
                    dense[r * n + c] += hv[k];
                    if r != c {
                        dense[c * n + r] += hv[k];
                    }
                }
                let h = 1e-5;
                for j in 0..n {
                    let mut xp = x.clone();
                    xp[j] += h;
                    let mut xm = x.clone();
                    xm[j] -= h;
                    let (gp, gm) = (
                        lagrangian_gradient(&mut nlp, &xp),
                        lagrangian_gradient(&mut nlp, &xm),
                    );
                    for i in 0..n {
                        let fd = (gp[i] - gm[i]) / (2.0 * h);
                        let an = dense[i * n + j];
                        assert!(
                            (fd - an).abs() < 1e-6 * (1.0 + an.abs()),
                            "{form:?} {t:?}: d2L/d[{}]d[{}] exact {an} vs fd {fd}",
                            nlp.variable_name(i),
                            nlp.variable_name(j)
                        );
                    }
                }
            }
        }
    }
}

/// The Jacobian is bit-identical with 1 and 2 threads (fixed slots, fixed-order assembly).
#[test]
fn parallel_evaluation_is_deterministic() {
    ocp::process::tune_once(&ProcessTuning::default());
    let p = rich(Form::SemiImplicit);
    let mut values = vec![];
    for threads in [1, 2] {
        let mut s = settings(RADAU3, 30);
        s.threads = threads;
        let mut nlp = Transcribed::new(&p, &Rich, &Guess::default(), &s).unwrap();
        let x: Vec<f64> = nlp
            .initial_point()
            .iter()
            .enumerate()
            .map(|(j, v)| v + 0.01 * (j % 7) as f64)
            .collect();
        let mut vals = vec![0.0; nlp.jacobian_structure().0.len()];
        assert!(nlp.eval_jac_g(&x, &mut vals));
        values.push(vals);
    }
    assert!(values[0]
        .iter()
        .zip(&values[1])
        .all(|(a, b)| a.to_bits() == b.to_bits()));
}

// ---------------------------------------------------------------- bad input

#[test]
fn inconsistent_bounds_are_named() {
    ocp::process::tune_once(&ProcessTuning::default());
    let mut p = double_integrator(1.0, 1.0);
    p.states[1].bounds = Bounds::new(2.0, -2.0);
    let err = Transcribed::new(
        &p,
        &DoubleIntegrator,
        &Guess::default(),
        &settings(RADAU3, 5),
    )
    .err()
    .unwrap();
    assert!(
        matches!(&err, OcpError::InconsistentBounds { variable, .. } if variable.contains("`v`")),
        "{err}"
    );
    // Initial bounds outside the phase bounds are inconsistent as well.
    let mut p = double_integrator(1.0, 1.0);
    p.states[0].initial = Bounds::fixed(20.0);
    let err = Transcribed::new(
        &p,
        &DoubleIntegrator,
        &Guess::default(),
        &settings(RADAU3, 5),
    )
    .err()
    .unwrap();
    assert!(
        matches!(&err, OcpError::InconsistentBounds { variable, .. } if variable.contains("`x`")),
        "{err}"
    );
    let bad = OcpSettings {
        intervals: 0,
        ..Default::default()
    };
    assert!(matches!(
        Transcribed::new(
            &double_integrator(1.0, 1.0),
            &DoubleIntegrator,
            &Guess::default(),
            &bad
        ),
        Err(OcpError::BadSettings(_))
    ));
}

#[test]
fn guess_outside_bounds_is_named() {
    ocp::process::tune_once(&ProcessTuning::default());
    let p = double_integrator(1.0, 1.0);
    let mut guess = Guess {
        time: vec![0.0, 1.0, 2.0],
        ..Default::default()
    };
    guess.columns.insert("u".into(), vec![0.0, 5.0, 0.0]);
    let err = Transcribed::new(
        &p,
        &DoubleIntegrator,
        &guess,
        &settings(Transcription::Trapezoidal, 4),
    )
    .err()
    .unwrap();
    match &err {
        OcpError::GuessOutsideBounds {
            variable, value, ..
        } => {
            assert!(variable.contains("control `u`") && *value > 1.0, "{err}")
        }
        e => panic!("unexpected {e}"),
    }
    guess.columns.insert("u".into(), vec![0.0, 0.0]);
    assert!(matches!(
        Transcribed::new(&p, &DoubleIntegrator, &guess, &settings(RADAU3, 4)),
        Err(OcpError::BadGuess(_))
    ));
}

/// A square root of a negative number in the dynamics, and a row the user forgot to write.
struct Faulty {
    forget: bool,
}
impl OcpFunctions for Faulty {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.x[1];
        if !self.forget {
            out[1] = (pt.x[0] - 0.5).sqrt() + pt.u[0];
        }
    }
    fn mayer<T: Scalar>(&self, e: &Endpoints<'_, T>, out: &mut [T]) {
        out[0] = e.tf;
    }
}

#[test]
fn non_finite_user_output_is_named() {
    ocp::process::tune_once(&ProcessTuning::default());
    let p = double_integrator(1.0, 1.0);
    for forget in [false, true] {
        let err = Transcribed::new(
            &p,
            &Faulty { forget },
            &Guess::default(),
            &settings(RADAU3, 4),
        )
        .err()
        .unwrap();
        match &err {
            OcpError::NonFinite { what, .. } => {
                assert!(
                    what.contains("dynamics of state `v`") && what.contains("interval 0"),
                    "{err}"
                )
            }
            e => panic!("unexpected {e}"),
        }
    }
}

/// Reaching distance 3 with |u| ≤ 1 needs t_f ≥ 2√3; capping t_f at 1 is infeasible: IPOPT
/// reports it, the error carries a partial solution labelled as such. A misspelt option is
/// rejected by name.
#[test]
fn solver_failures_are_typed() {
    ocp::process::tune_once(&ProcessTuning::default());
    let mut p = double_integrator(3.0, 1.0);
    p.final_time = FinalTime::Free {
        bounds: Bounds::new(0.2, 1.0),
        guess: 0.5,
    };
    let mut ipopt = IpoptSettings::default();
    ipopt.set_int("max_iter", 200);
    let mut sink = NoProgress;
    let control = SolveControl {
        progress: &mut sink,
        stop: None,
    };
    let err = solve(
        &p,
        &DoubleIntegrator,
        &Guess::default(),
        &settings(RADAU3, 10),
        &mut IpoptSolver::new(ipopt),
        control,
    )
    .err()
    .unwrap();
    match &err {
        OcpError::NotSolved { status, partial } => {
            assert!(!status.is_converged() && partial.partial, "{err}");
            assert!(partial.final_time <= 1.0 + 1e-8);
        }
        e => panic!("unexpected {e}"),
    }
    let mut ipopt = IpoptSettings::default();
    ipopt.set_num("tolerance_that_does_not_exist", 1.0);
    let mut sink = NoProgress;
    let control = SolveControl {
        progress: &mut sink,
        stop: None,
    };
    let err = solve(
        &double_integrator(1.0, 1.0),
        &DoubleIntegrator,
        &Guess::default(),
        &settings(RADAU3, 10),
        &mut IpoptSolver::new(ipopt),
        control,
    )
    .err()
    .unwrap();
    assert!(
        matches!(&err, OcpError::IpoptOption { name, .. } if name == "tolerance_that_does_not_exist"),
        "{err}"
    );
}

/// An integer given for one of IPOPT's Number options is taken as that number (TOML studies
/// write `mu_init = 1`), and the solve is the same as with the number.
#[test]
fn integer_value_for_a_number_option_is_that_number() {
    ocp::process::tune_once(&ProcessTuning::default());
    let run = |ipopt: IpoptSettings| {
        let mut sink = NoProgress;
        solve(
            &double_integrator(1.0, 1.0),
            &DoubleIntegrator,
            &Guess::default(),
            &settings(RADAU3, 10),
            &mut IpoptSolver::new(ipopt),
            SolveControl {
                progress: &mut sink,
                stop: None,
            },
        )
        .expect("solved")
    };
    let mut as_int = IpoptSettings::default();
    as_int.set_int("mu_init", 1);
    let mut as_num = IpoptSettings::default();
    as_num.set_num("mu_init", 1.0);
    let (a, b) = (run(as_int), run(as_num));
    assert_eq!(a.iterations, b.iterations);
    assert_eq!(a.final_time, b.final_time);
}

/// A stop flag set from the progress sink ends the solve after the first iteration with
/// `UserRequestedStop`; the progress stream carried iterations with finite μ.
#[test]
fn stop_flag_and_progress() {
    ocp::process::tune_once(&ProcessTuning::default());
    use std::sync::atomic::{AtomicBool, Ordering};
    let stop = AtomicBool::new(false);
    let mut seen = vec![];
    let mut sink = |info: &ocp::IterationInfo| {
        seen.push(*info);
        if info.iteration >= 2 {
            stop.store(true, Ordering::Relaxed);
        }
    };
    let control = SolveControl {
        progress: &mut sink,
        stop: Some(&stop),
    };
    let err = solve(
        &double_integrator(3.0, 1.5),
        &DoubleIntegrator,
        &Guess::default(),
        &settings(RADAU3, 20),
        &mut IpoptSolver::default(),
        control,
    )
    .err()
    .unwrap();
    assert!(
        matches!(&err, OcpError::NotSolved { status: ocp::SolveStatus::UserRequestedStop, partial } if partial.partial),
        "{err}"
    );
    assert!(
        seen.len() == 3
            && seen
                .iter()
                .all(|i| i.mu.is_finite() && i.mu > 0.0 && i.elapsed_s >= 0.0)
    );
}

/// The `.sto` tables have OpenSim's header with consistent nRows/nColumns, and the JSON summary
/// parses and holds the status.
#[test]
fn solution_files() {
    ocp::process::tune_once(&ProcessTuning::default());
    let sol = run(
        &double_integrator(3.0, 1.5),
        &DoubleIntegrator,
        &Guess::default(),
        &settings(RADAU3, 10),
    )
    .unwrap();
    let dir = std::env::temp_dir().join(format!("ocp_solution_files_{}", std::process::id()));
    let paths = sol.write(&dir, "di").unwrap();
    let states = std::fs::read_to_string(dir.join("di_states.sto")).unwrap();
    let lines: Vec<&str> = states.lines().collect();
    assert_eq!(
        &lines[..6],
        &[
            "di_states",
            "version=1",
            "nRows=31",
            "nColumns=3",
            "inDegrees=no",
            "endheader"
        ]
    );
    assert_eq!(lines[6], "time\tx\tv");
    assert_eq!(lines.len(), 7 + 31);
    assert_eq!(lines[7].split('\t').count(), 3);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("di_summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["status"], "Solved");
    assert_eq!(summary["partial"], false);
    for p in paths {
        std::fs::remove_file(p).unwrap();
    }
    std::fs::remove_dir(&dir).unwrap();
}

// ------------------------------------------------------- dependences that vanish where sampled

/// ẋ = u with a path constraint `exp(−10⁴ (x − 1))`, x ∈ [1, 2]: at almost every sampled point
/// the constraint and its derivative underflow to exactly 0 (like a contact force far above the
/// ground), yet at x = 1 its derivative is −10⁴. The pattern must still hold that entry.
struct Vanishing;
impl OcpFunctions for Vanishing {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.u[0];
    }
    fn path<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = ((pt.x[0] - 1.0) * -1e4).exp();
    }
    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.u[0].sq();
    }
}

#[test]
fn dependences_that_vanish_at_the_samples_stay_in_the_pattern() {
    ocp::process::tune_once(&ProcessTuning::default());
    let mut p = OcpProblem::new(0.0, FinalTime::Fixed(1.0));
    p.add_state("x", Bounds::new(1.0, 2.0), Bounds::FREE, Bounds::FREE);
    p.add_control("u", Bounds::new(-1.0, 1.0));
    p.add_path_constraint("vanishing", Bounds::new(0.0, 2.0));
    p.add_integral("effort");
    for t in [Transcription::Trapezoidal, RADAU3] {
        let mut nlp = Transcribed::new(&p, &Vanishing, &Guess::default(), &settings(t, 4)).unwrap();
        let n = nlp.num_variables();
        let (rows, cols) = {
            let (r, c) = nlp.jacobian_structure();
            (r.to_vec(), c.to_vec())
        };
        // Every state at its lower bound x = 1, where d(path)/dx = −10⁴ (scaled by the NLP's
        // variable and constraint scaling, so compare with central differences of g).
        let (xl, _) = nlp.variable_bounds();
        let x: Vec<f64> = xl
            .iter()
            .map(|&l| if l.is_finite() { l } else { 0.0 })
            .collect();
        let mut vals = vec![0.0; rows.len()];
        assert!(nlp.eval_jac_g(&x, &mut vals));
        let m = nlp.num_constraints();
        let mut dense = vec![0.0; m * n];
        for k in 0..rows.len() {
            dense[rows[k] as usize * n + cols[k] as usize] += vals[k];
        }
        let h = 1e-9;
        let (mut gp, mut gm) = (vec![0.0; m], vec![0.0; m]);
        let mut checked = 0;
        for j in 0..n {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[j] += h;
            xm[j] -= h;
            assert!(nlp.eval_g(&xp, &mut gp) && nlp.eval_g(&xm, &mut gm));
            for r in 0..m {
                let fd = (gp[r] - gm[r]) / (2.0 * h);
                if nlp.constraint_name(r).contains("vanishing") && fd.abs() > 1.0 {
                    let an = dense[r * n + j];
                    assert!(
                        (an - fd).abs() < 1e-3 * fd.abs(),
                        "{t:?}: entry missing or wrong: {an} vs {fd}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(
            checked >= 4,
            "{t:?}: only {checked} path-constraint entries checked"
        );
    }
}

/// The most violated rows are named and measured: a guess that moves x from 0 to d with v = 0
/// violates only x's trapezoidal defects, each by d/N (x_{k+1} − x_k − h(v_k + v_{k+1})/2).
#[test]
fn largest_violations_name_the_rows_and_their_size() {
    ocp::process::tune_once(&ProcessTuning::default());
    let (d, n) = (3.0, 6);
    let p = double_integrator(d, 1.0);
    let mut guess = Guess {
        time: vec![0.0, 3.0],
        final_time: Some(3.0),
        ..Default::default()
    };
    guess.columns.insert("x".into(), vec![0.0, d]);
    guess.columns.insert("v".into(), vec![0.0, 0.0]);
    guess.columns.insert("u".into(), vec![0.0, 0.0]);
    let mut tr = Transcribed::new(
        &p,
        &DoubleIntegrator,
        &guess,
        &settings(Transcription::Trapezoidal, n),
    )
    .unwrap();
    let x0 = tr.initial_point().to_vec();
    let worst = tr.largest_violations(&x0, 100);
    assert_eq!(worst.len(), n, "{worst:?}");
    for w in &worst {
        assert_eq!(w.constraint, "defect of `x`");
        assert!((w.physical - d / n as f64).abs() < 1e-12, "{w:?}");
        let t = w.time.unwrap();
        assert!((0.0..=3.0).contains(&t), "{w:?}");
    }
    assert!(worst.windows(2).all(|w| w[0].scaled >= w[1].scaled));
    assert_eq!(tr.largest_violations(&x0, 2).len(), 2);
}
