"""OpenSim 4.6 references at several states for the purpose-built joint models written by
make_joint_features_model.py (Gimbal, Ellipsoid, reversed joints, skew and unused axes, an axis
driven by two coordinates): the coordinates in multibody-tree order (the inverse-dynamics
column order) and their motion types, and per state the ground transform of every body, the centre of mass,
and inverse dynamics (InverseDynamicsSolver, forces off) at seeded q, u, u̇, each drawn as in
opensim_reference.py.

coupled_rotations: Simbody's FunctionBased mobilizer (OpenSim's CustomJoint) takes the angular
velocities of the frames between rotations as the joint's ω with mobilities masked, which is
wrong when one coordinate drives several rotation axes (opensim_function_based_hdot.py); its
inverse dynamics is referenced with those coordinates' speeds at zero, the hip's moving.

multi_coordinate_axis: OpenSim 4.6's MultivariatePolynomialFunction gives Simbody its first
derivative when asked for a second one (`SimTKMultivariatePolynomial::calcDerivative` reads only
`derivComponent[0]`, `getMaxDerivativeOrder() == 1`), so OpenSim's velocity-product terms of such
an axis are wrong. Its inverse dynamics is therefore referenced with the speeds of the axis's
coordinates at zero (`"zero_speeds"`), where those terms vanish; the speed terms are checked by
sprintsim's own derivative tests.

Run from this directory:  python3 joint_features_reference.py  (writes joint_features_states.json).
"""
import json
import os

import opensim as osim

from opensim_reference import reference, without_forces

HERE = os.path.dirname(os.path.abspath(__file__))
MODELS = {
    "joint_features": ("joint_features.osim", []),
    "multi_coordinate_axis": ("multi_coordinate_axis.osim", ["sled_angle", "sled_x"]),
    "reversed_3x": ("reversed_3x.osim", []),
    # Simbody's CustomJoint velocity-product terms are wrong when a coordinate drives several
    # rotation axes (see opensim_function_based_hdot.py): referenced at zero speeds of those.
    "coupled_rotations": ("coupled_rotations.osim", ["knee_angle", "swapped_a", "swapped_b"]),
}
STATES = 4


def main():
    out = {}
    for key, (file, zero_speeds) in MODELS.items():
        path = os.path.join(HERE, file)
        states = []
        for seed in range(STATES):
            r = reference(path, 100 + seed)
            state = {"q": r["pose"]["q"], "body_transforms": r["pose"]["body_transforms"],
                     "com": r["pose"]["com"], **r["inverse_dynamics"]}
            if zero_speeds:
                state.update(zero_speed_inverse_dynamics(path, state, zero_speeds))
            states.append(state)
        model = osim.Model(path)
        model.initSystem()
        order = model.getCoordinateNamesInMultibodyTreeOrder()
        coords = model.getCoordinateSet()
        kinds = {1: "rotational", 2: "translational", 3: "coupled"}
        out[key] = {
            "file": file,
            "zero_speeds": zero_speeds,
            "tree_order": [order.getElt(i) for i in range(order.size())],
            "motion_types": {coords.get(i).getName(): kinds[int(coords.get(i).getMotionType())]
                             for i in range(coords.getSize())},
            "states": states,
        }
    with open(os.path.join(HERE, "joint_features_states.json"), "w") as f:
        json.dump(out, f, indent=1)


def zero_speed_inverse_dynamics(path, state, zero_speeds):
    """τ at the state's q and u̇ with the speeds of `zero_speeds` set to zero (forces off, as
    in opensim_reference.py)."""
    model = without_forces(path)
    s = model.initSystem()
    coords = model.getCoordinateSet()
    u = {k: (0.0 if k in zero_speeds else v) for k, v in state["u"].items()}
    for i in range(coords.getSize()):
        coords.get(i).setLocked(s, False)
    for i in range(coords.getSize()):
        c = coords.get(i)
        c.setValue(s, state["q"][c.getName()], False)
        c.setSpeedValue(s, u[c.getName()])
    model.realizeVelocity(s)
    nu = s.getNU()
    order = [None] * nu
    for i in range(coords.getSize()):
        coords.get(i).setSpeedValue(s, 1000.0 + i)
    for k in range(nu):
        order[k] = coords.get(int(round(s.getU().get(k) - 1000.0))).getName()
    for i in range(coords.getSize()):
        c = coords.get(i)
        c.setSpeedValue(s, u[c.getName()])
    model.realizeVelocity(s)
    a = osim.Vector(nu, 0.0)
    for k in range(nu):
        a.set(k, state["udot"][order[k]])
    tau = osim.InverseDynamicsSolver(model).solve(s, a)
    return {"u_zeroed": u, "tau_zeroed": {order[k]: tau.get(k) for k in range(nu)}}


if __name__ == "__main__":
    main()
