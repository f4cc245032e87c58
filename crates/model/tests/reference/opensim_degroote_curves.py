"""Reference values of OpenSim 4.6's DeGrooteFregly2016Muscle curves and Hill equilibrium residual.

Run with `python3 opensim_degroote_curves.py` (needs `import opensim`, 4.6); writes
`opensim_degroote_curves.json` beside this script. The Rust test `tests/muscle.rs` compares the
`CurveConstants::OpenSim` set against these numbers.
"""
import json
import os

import numpy as np
import opensim as osim

MUSCLE = dict(max_isometric_force=1500.0, optimal_fiber_length=0.09,
              tendon_slack_length=0.25, pennation_angle_at_optimal=0.35,
              max_contraction_velocity=10.0)


def build():
    m = osim.DeGrooteFregly2016Muscle()
    m.setName("ref")
    m.set_max_isometric_force(MUSCLE["max_isometric_force"])
    m.set_optimal_fiber_length(MUSCLE["optimal_fiber_length"])
    m.set_tendon_slack_length(MUSCLE["tendon_slack_length"])
    m.set_pennation_angle_at_optimal(MUSCLE["pennation_angle_at_optimal"])
    m.set_max_contraction_velocity(MUSCLE["max_contraction_velocity"])
    m.set_ignore_tendon_compliance(False)
    m.set_tendon_compliance_dynamics_mode("implicit")
    model = osim.Model()
    body = osim.Body("b", 1.0, osim.Vec3(0), osim.Inertia(1))
    model.addBody(body)
    model.addJoint(osim.SliderJoint("j", model.getGround(), body))
    m.addNewPathPoint("p0", model.getGround(), osim.Vec3(0))
    m.addNewPathPoint("p1", body, osim.Vec3(0))
    model.addForce(m)
    model.finalizeFromProperties()
    return model, m


def main():
    model, m = build()
    lm = np.linspace(0.3, 1.7, 29)
    vm = np.linspace(-1.0, 1.0, 21)
    lt = np.linspace(0.99, 1.06, 15)
    fv = np.linspace(0.05, 1.75, 18)
    ft = np.linspace(0.0, 1.5, 16)
    rng = np.random.default_rng(0)
    states = []
    for _ in range(12):
        a = rng.uniform(0.05, 1.0)
        ftilde = rng.uniform(0.05, 1.2)
        dftilde = rng.uniform(-5.0, 5.0)
        lmt = MUSCLE["tendon_slack_length"] + MUSCLE["optimal_fiber_length"] * rng.uniform(0.7, 1.3)
        vmt = rng.uniform(-0.5, 0.5)
        res = m.calcEquilibriumResidual(lmt, vmt, a, ftilde, dftilde)
        states.append(dict(activation=a, normalized_tendon_force=ftilde,
                           normalized_tendon_force_derivative=dftilde,
                           muscle_tendon_length=lmt, muscle_tendon_velocity=vmt,
                           residual_newton=res))
    out = dict(
        opensim_version=osim.GetVersion(),
        muscle=MUSCLE,
        active_force_length=[[x, m.calcActiveForceLengthMultiplier(x),
                              m.calcActiveForceLengthMultiplierDerivative(x)] for x in lm],
        passive_force_length=[[x, m.calcPassiveForceMultiplier(x),
                               m.calcPassiveForceMultiplierDerivative(x)] for x in lm],
        force_velocity=[[x, m.calcForceVelocityMultiplier(x)] for x in vm],
        force_velocity_inverse=[[f, m.calcForceVelocityInverseCurve(f)] for f in fv],
        tendon_force_length=[[x, m.calcTendonForceMultiplier(x),
                              m.calcTendonForceMultiplierDerivative(x)] for x in lt],
        tendon_force_length_inverse=[[f, m.calcTendonForceLengthInverseCurve(f)] for f in ft],
        equilibrium_residual=states,
    )
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "opensim_degroote_curves.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
