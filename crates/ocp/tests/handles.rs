//! Typed handles from `OcpProblem::add_*` and the solution read through them: each handle names
//! its own entry of the problem and its own column of the solution's tables.

use ocp::process::ProcessTuning;
use ocp::{
    solve, BoundaryId, Bounds, ControlId, EndpointTermId, Endpoints, FinalTime, Guess, IntegralId,
    IpoptSettings, IpoptSolver, NoProgress, OcpFunctions, OcpProblem, OcpSettings, ParameterId,
    PathId, Point, SolveControl, StateId, Transcription,
};
use spatial::Scalar;

/// Rest-to-rest double integrator over t ∈ [0, 1] from x = 0 to x = 1 with minimum effort ∫ u²
/// (x = 3t² − 2t³, v = 6t − 6t², u = 6 − 12t), a second control pulled to w = 2 by ∫ (w − 2)²,
/// and two parameters pulled to p₀ = 1/2 and p₁ = −1/4 by a Mayer term; an inactive speed limit
/// and an inactive boundary row on the final speed.
struct RestToRest;
impl OcpFunctions for RestToRest {
    fn dynamics<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.x[1];
        out[1] = pt.u[0];
    }
    fn path<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.x[1];
    }
    fn integrand<T: Scalar>(&self, pt: &Point<'_, T>, out: &mut [T]) {
        out[0] = pt.u[0].sq();
        out[1] = (pt.u[1] - 2.0).sq();
    }
    fn mayer<T: Scalar>(&self, e: &Endpoints<'_, T>, out: &mut [T]) {
        out[0] = (e.p[0] - 0.5).sq() + (e.p[1] + 0.25).sq();
    }
    fn boundary<T: Scalar>(&self, e: &Endpoints<'_, T>, out: &mut [T]) {
        out[0] = e.xf[1];
    }
}

struct Handles {
    position: StateId,
    speed: StateId,
    force: ControlId,
    pulled: ControlId,
    half: ParameterId,
    minus_quarter: ParameterId,
    speed_limit: PathId,
    final_speed: BoundaryId,
    effort: IntegralId,
    misfit: IntegralId,
    parameter_misfit: EndpointTermId,
}

fn rest_to_rest() -> (OcpProblem, Handles) {
    let mut p = OcpProblem::new(0.0, FinalTime::Fixed(1.0));
    let handles = Handles {
        position: p.add_state(
            "x",
            Bounds::new(-2.0, 2.0),
            Bounds::fixed(0.0),
            Bounds::fixed(1.0),
        ),
        speed: p.add_state(
            "v",
            Bounds::new(-5.0, 5.0),
            Bounds::fixed(0.0),
            Bounds::fixed(0.0),
        ),
        force: p.add_control("u", Bounds::new(-20.0, 20.0)),
        pulled: p.add_control("w", Bounds::new(-5.0, 5.0)),
        half: p.add_parameter("p0", Bounds::new(-1.0, 1.0)),
        minus_quarter: p.add_parameter("p1", Bounds::new(-1.0, 1.0)),
        speed_limit: p.add_path_constraint("speed_limit", Bounds::new(-10.0, 10.0)),
        final_speed: p.add_boundary_constraint("final_speed", Bounds::new(-1.0, 1.0)),
        effort: p.add_integral("effort"),
        misfit: p.add_integral("misfit"),
        parameter_misfit: p.add_endpoint_term("parameter_misfit"),
    };
    (p, handles)
}

/// Every handle names the entry it was made for, and handles of one kind are distinct.
#[test]
fn handles_name_their_entries() {
    let (p, h) = rest_to_rest();
    assert_eq!(p.states[h.position.index()].name, "x");
    assert_eq!(p.states[h.speed.index()].name, "v");
    assert_eq!(p.controls[h.force.index()].name, "u");
    assert_eq!(p.controls[h.pulled.index()].name, "w");
    assert_eq!(p.parameters[h.half.index()].name, "p0");
    assert_eq!(p.parameters[h.minus_quarter.index()].name, "p1");
    assert_eq!(p.path[h.speed_limit.index()].name, "speed_limit");
    assert_eq!(p.boundary[h.final_speed.index()].name, "final_speed");
    assert_eq!(p.integrals[h.effort.index()], "effort");
    assert_eq!(p.integrals[h.misfit.index()], "misfit");
    assert_eq!(
        p.endpoint_terms[h.parameter_misfit.index()],
        "parameter_misfit"
    );
    assert_ne!(h.position, h.speed);
    assert_ne!(h.force, h.pulled);
    assert_ne!(h.half, h.minus_quarter);
    assert_ne!(h.effort, h.misfit);
}

/// `Solution::state`, `control` and `parameter` read the handle's own column (equal to the
/// table's column of that name, different from the other handle's), and the values are the
/// known optimum's: x and v to 1e-2 (Radau-3 on 20 intervals, piecewise-constant controls),
/// w = 2, p = (1/2, −1/4) to 1e-6. `constraint_violation` gives the named rows of the
/// converged point, all within IPOPT's tolerance.
#[test]
fn solution_is_read_through_handles() {
    ocp::process::tune_once(&ProcessTuning::default());
    let (p, h) = rest_to_rest();
    let settings = OcpSettings {
        transcription: Transcription::Radau { degree: 3 },
        intervals: 20,
        threads: 2,
        ..Default::default()
    };
    let mut ipopt = IpoptSettings::default();
    ipopt.set_num("tol", 1e-10);
    let mut progress = NoProgress;
    let control = SolveControl {
        progress: &mut progress,
        stop: None,
    };
    let sol = solve(
        &p,
        &RestToRest,
        &Guess::default(),
        &settings,
        &mut IpoptSolver::new(ipopt),
        control,
    )
    .expect("solved");

    let (x, v) = (sol.state(h.position), sol.state(h.speed));
    assert_eq!(Some(&x), sol.states.column("x").as_ref());
    assert_eq!(Some(&v), sol.states.column("v").as_ref());
    assert_ne!(x, v);
    assert_eq!(x.len(), sol.states.time.len());
    for ((&t, &xi), &vi) in sol.states.time.iter().zip(&x).zip(&v) {
        let (x_exact, v_exact) = (3.0 * t * t - 2.0 * t * t * t, 6.0 * t - 6.0 * t * t);
        assert!(
            (xi - x_exact).abs() < 1e-2,
            "x({t}) = {xi}, exact {x_exact}"
        );
        assert!(
            (vi - v_exact).abs() < 1e-2,
            "v({t}) = {vi}, exact {v_exact}"
        );
    }

    let (u, w) = (sol.control(h.force), sol.control(h.pulled));
    assert_eq!(Some(&u), sol.controls.column("u").as_ref());
    assert_eq!(Some(&w), sol.controls.column("w").as_ref());
    assert_ne!(u, w);
    assert!(w.iter().all(|wi| (wi - 2.0).abs() < 1e-6), "w = {w:?}");

    let by_name = |name: &str| sol.parameters.iter().find(|(n, _)| n == name).map(|p| p.1);
    assert_eq!(Some(sol.parameter(h.half)), by_name("p0"));
    assert_eq!(Some(sol.parameter(h.minus_quarter)), by_name("p1"));
    assert!((sol.parameter(h.half) - 0.5).abs() < 1e-6);
    assert!((sol.parameter(h.minus_quarter) + 0.25).abs() < 1e-6);

    // Objective terms: the integrals in order, then the endpoint terms.
    assert_eq!(sol.objective_terms[h.effort.index()].0, "effort");
    assert_eq!(sol.objective_terms[h.misfit.index()].0, "misfit");
    let endpoint = p.integrals.len() + h.parameter_misfit.index();
    assert_eq!(sol.objective_terms[endpoint].0, "parameter_misfit");

    let violations = sol.constraint_violation();
    assert!(!violations.is_empty());
    assert_eq!(violations.len(), sol.largest_violations.len());
    for r in violations {
        assert!(!r.constraint.is_empty());
        assert!(r.physical.abs() < 1e-6, "{}: {}", r.constraint, r.physical);
    }
}
