"""OpenSim 4.6 reference answers for the .osim reader and the multibody algorithms.

For each shared model: total mass, each coordinate's motion type as
`Coordinate.getMotionType()` reports it, whole-body centre of mass at the default pose, and at a
seeded pose within the coordinate ranges the ground transform of every body, the centre of
mass, and inverse dynamics (InverseDynamicsSolver, all forces disabled so only gravity and
inertia remain) at seeded speeds and accelerations.

Run from this directory:  python3 opensim_reference.py  (writes opensim_reference.json).
Paths starting with `./` are files of this directory, the others are in ../shared/data.
"""
import json
import os

import numpy as np
import opensim as osim

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../../../../shared/data")
MODELS = {
    "sprinter_hamner37dof_contact": "haralabidis2022_sprint/sprinter_hamner37dof_contact.osim",
    "hamner2010_generic": "hamner2010_running/FullBodyModel_Hamner2010_v2_0.osim",
    "gait2392_subject01": "gait2392_walking/subject01_simbody.osim",
    "gait10dof18musc_subject01": "gait10dof18musc_walking/subject01.osim",
    "moco_2d_gait": "moco_2d_walking/2D_gait.osim",
    # Written by make_ball_free_model.py: BallJoint/FreeJoint conventions.
    "ball_free": "./ball_free.osim",
    # Written by make_joint_features_model.py: Gimbal, Ellipsoid, reversed joints, skew axes.
    "joint_features": "./joint_features.osim",
}
HERE = os.path.dirname(os.path.abspath(__file__))


def vec(v):
    return [v.get(i) for i in range(3)]


def without_forces(path):
    """The model at `path` with every force disabled, so that inverse dynamics holds gravity
    and inertia only (shared by the reference scripts of this directory)."""
    model = osim.Model(path)
    # Forces may sit in the ForceSet or (4.x) directly in the model's <components>.
    model.finalizeFromProperties()
    for c in model.getComponentsList():
        force = osim.Force.safeDownCast(c)
        if force is not None:
            force.set_appliesForce(False)
    return model


def set_coordinates(model, state, q, u):
    """Sets every coordinate's value and speed by name, without assembling constraints, and
    realizes the state to velocities."""
    coords = model.getCoordinateSet()
    for i in range(coords.getSize()):
        c = coords.get(i)
        c.setValue(state, q[c.getName()], False)
        c.setSpeedValue(state, u[c.getName()])
    model.realizeVelocity(state)


def reference(path, seed):
    model = without_forces(path)
    state = model.initSystem()
    out = {"total_mass": model.getTotalMass(state)}
    kinds = {1: "Rotational", 2: "Translational", 3: "Coupled"}
    cs = model.getCoordinateSet()
    out["motion_types"] = {
        cs.get(i).getName(): kinds.get(int(cs.get(i).getMotionType()), "Undefined")
        for i in range(cs.getSize())
    }
    model.realizePosition(state)
    out["com_default"] = vec(model.calcMassCenterPosition(state))

    rng = np.random.default_rng(seed)
    coords = model.getCoordinateSet()
    n = coords.getSize()
    q, u, udot = {}, {}, {}
    for i in range(n):
        c = coords.get(i)
        lo, hi = c.getRangeMin(), c.getRangeMax()
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        q[c.getName()] = float(mid + 0.6 * half * rng.uniform(-1, 1))
        u[c.getName()] = float(rng.uniform(-2, 2))
        udot[c.getName()] = float(rng.uniform(-5, 5))
        c.setLocked(state, False)
    set_coordinates(model, state, q, u)

    bodies = {}
    for i in range(model.getBodySet().getSize()):
        b = model.getBodySet().get(i)
        x = b.getTransformInGround(state)
        r = x.R()
        bodies[b.getName()] = {
            "rotation": [[r.get(j, k) for k in range(3)] for j in range(3)],
            "translation": vec(x.p()),
        }
    out["pose"] = {"q": q, "body_transforms": bodies, "com": vec(model.calcMassCenterPosition(state))}

    # Map coordinates to mobility (u) indices, then solve inverse dynamics.
    nu = state.getNU()
    order = [None] * nu
    for i in range(n):
        c = coords.get(i)
        c.setSpeedValue(state, 1000.0 + i)
    for k in range(nu):
        i = int(round(state.getU().get(k) - 1000.0))
        order[k] = coords.get(i).getName()
    for i in range(n):
        c = coords.get(i)
        c.setSpeedValue(state, u[c.getName()])
    model.realizeVelocity(state)
    a = osim.Vector(nu, 0.0)
    for k in range(nu):
        a.set(k, udot[order[k]])
    tau = osim.InverseDynamicsSolver(model).solve(state, a)
    out["inverse_dynamics"] = {
        "u": u,
        "udot": udot,
        "tau": {order[k]: tau.get(k) for k in range(nu)},
    }
    return out


def main():
    result = {}
    for seed, (key, rel) in enumerate(MODELS.items()):
        base = HERE if rel.startswith("./") else DATA
        result[key] = {"file": rel, **reference(os.path.join(base, rel), seed)}
    here = os.path.dirname(os.path.abspath(__file__))
    with open(os.path.join(here, "opensim_reference.json"), "w") as f:
        json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
