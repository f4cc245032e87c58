"""OpenSim 4.6 reference answers for OpenSim's distributed models (issue 20, item 1).

For each model of ../shared/data/opensim_models: total mass; the default state OpenSim makes
at initSystem (coordinate values after its assembler has satisfied the constraints, and the
whole-body centre of mass there); each coordinate's motion type as `Coordinate.getMotionType()`
reports it; the coordinates in Simbody's mobility order (the ID tool's column order); and at
three seeded states within the coordinate ranges, with speeds and
accelerations large enough to make the velocity-product terms matter (|u| <= 5, |u_dot| <= 20),
the ground transform of every body (first two states), the centre of mass, and inverse dynamics
(InverseDynamicsSolver, all forces disabled so only gravity and inertia remain; constraints are
ignored, as the ID tool ignores them). For the Rajagopal model, which has Coupled coordinates,
the tibia's angular acceleration is
recorded beside the derivative of its angular velocity (they differ: Simbody's FunctionBased
mobilizer, see model_reader.rs), and OpenSim's InverseDynamicsTool is run once on a still motion of eight rows (its GCV splines
need at least six) to record its column labels.

Run from this directory:  python3 opensim_models_reference.py
(writes opensim_models_reference.json; the paths in it are relative to ../shared/data).
"""
import json
import os
import tempfile

import numpy as np
import opensim as osim

from opensim_reference import set_coordinates, without_forces

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "../../../../../shared/data")
MODELS = {
    "rajagopal_lai_uhlrich_2023": "opensim_models/RajagopalLaiUhlrich2023.osim",
    "wrist": "opensim_models/wrist.osim",
    "soccer_kicking": "opensim_models/SoccerKickingModel.osim",
    "leg39": "opensim_models/leg39.osim",
    "dynamic_jumper": "opensim_models/DynamicJumperModel.osim",
}
STATES = 3
# Body transforms are stored for the first two states only (they are most of the file).
STATES_WITH_TRANSFORMS = 2
UNBOUNDED = 1000.0
MOTION_TYPES = {1: "Rotational", 2: "Translational", 3: "Coupled"}


def g(x):
    """Twelve significant digits: far below every tolerance, and a small file."""
    return float("%.12g" % x)


def vec(v):
    return [g(v.get(i)) for i in range(3)]


def mobility_order(state, coords):
    """Coordinate names in the order of Simbody's mobilities (u indices)."""
    n = coords.getSize()
    for i in range(n):
        coords.get(i).setSpeedValue(state, 1000.0 + i)
    order = [coords.get(int(round(state.getU().get(k) - 1000.0))).getName()
             for k in range(state.getNU())]
    return order


def reference(path, seed):
    model = without_forces(path)
    state = model.initSystem()
    coords = model.getCoordinateSet()
    n = coords.getSize()
    mass = model.getTotalMass(state)
    model.realizePosition(state)
    out = {
        "total_mass": mass,
        "motion_types": {
            coords.get(i).getName(): MOTION_TYPES.get(int(coords.get(i).getMotionType()),
                                                      "Undefined")
            for i in range(n)
        },
        # initSystem assembles the model: coordinates constrained by others move off their
        # default_value to satisfy the constraints.
        "default_state": {
            "q": {coords.get(i).getName(): g(coords.get(i).getValue(state)) for i in range(n)},
            "com": vec(model.calcMassCenterPosition(state)) if mass > 0 else None,
        },
    }
    order = mobility_order(state, coords)
    # Simbody's mobility order: the ID tool's column order.
    out["mobility_order"] = order
    rng = np.random.default_rng(seed)
    states = []
    for index in range(STATES):
        q, u, udot = {}, {}, {}
        for i in range(n):
            c = coords.get(i)
            lo, hi = c.getRangeMin(), c.getRangeMax()
            if hi - lo > UNBOUNDED:
                # "Unbounded" coordinates (the patellofemoral ones, range ±99999.9) are
                # sampled where their functions are meant to be evaluated.
                lo, hi = max(lo, -2.0), min(hi, 2.0)
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
            # Inputs rounded to 6 digits, so that the file holds them exactly.
            q[c.getName()] = float("%.6g" % (mid + 0.9 * half * rng.uniform(-1, 1)))
            u[c.getName()] = float("%.6g" % rng.uniform(-5, 5))
            udot[c.getName()] = float("%.6g" % rng.uniform(-20, 20))
            c.setLocked(state, False)
        set_coordinates(model, state, q, u)
        bodies = {}
        for b in model.getBodySet():
            x = b.getTransformInGround(state)
            r = x.R()
            bodies[b.getName()] = {
                "rotation": [[g(r.get(j, k)) for k in range(3)] for j in range(3)],
                "translation": vec(x.p()),
            }
        a = osim.Vector(state.getNU(), 0.0)
        for k, name in enumerate(order):
            a.set(k, udot[name])
        tau = osim.InverseDynamicsSolver(model).solve(state, a)
        states.append({
            "q": q,
            "u": u,
            "udot": udot,
            "body_transforms": bodies if index < STATES_WITH_TRANSFORMS else None,
            "com": vec(model.calcMassCenterPosition(state)) if mass > 0 else None,
            "tau": {name: g(tau.get(k)) for k, name in enumerate(order)},
        })
    out["states"] = states
    return out


def acceleration_evidence(path, st, body_name, step=1e-4):
    """Simbody's angular acceleration of a body at the state `st`, and the time derivative of
    Simbody's own angular velocity of that body (central differences at steps `step` and
    `step`/2 combined by Richardson extrapolation, error O(step^4)) along
    q(t) = q + u t + u_dot t^2 / 2, u(t) = u + u_dot t (q_dot = u for CustomJoints). The two
    agree unless Simbody's velocity-product term is not the derivative of its velocity."""
    model = without_forces(path)
    state = model.initSystem()
    coords = model.getCoordinateSet()
    n = coords.getSize()
    order = mobility_order(state, coords)
    body = model.getBodySet().get(body_name)

    def at(t):
        for i in range(n):
            c = coords.get(i)
            name = c.getName()
            c.setLocked(state, False)
            c.setValue(state, st["q"][name] + st["u"][name] * t + 0.5 * st["udot"][name] * t * t,
                       False)
            c.setSpeedValue(state, st["u"][name] + st["udot"][name] * t)
        model.realizeVelocity(state)
        w = body.getAngularVelocityInGround(state)
        return np.array([w.get(i) for i in range(3)])  # unrounded: it is differenced

    def central(h):
        return (at(h) - at(-h)) / (2 * h)

    derivative = (4 * central(step / 2) - central(step)) / 3
    at(0.0)
    a = osim.Vector(state.getNU(), 0.0)
    for k, name in enumerate(order):
        a.set(k, st["udot"][name])
    accelerations = osim.VectorOfSpatialVec()
    model.getMatterSubsystem().calcBodyAccelerationFromUDot(state, a, accelerations)
    alpha = accelerations.get(int(body.getMobilizedBodyIndex())).get(0)
    return {
        "body": body_name,
        "state": 0,
        "simbody_angular_acceleration": vec(alpha),
        "derivative_of_angular_velocity": [g(x) for x in derivative],
    }


def id_tool_labels(path):
    """The column labels of OpenSim's InverseDynamicsTool output for `path`."""
    model = osim.Model(path)
    state = model.initSystem()
    coords = model.getCoordinateSet()
    names = [coords.get(i).getName() for i in range(coords.getSize())]
    values = [coords.get(i).getValue(state) for i in range(coords.getSize())]
    with tempfile.TemporaryDirectory() as tmp:
        motion = os.path.join(tmp, "still.mot")
        with open(motion, "w") as f:
            f.write("still\nversion=1\nnRows=8\nnColumns=%d\ninDegrees=no\nendheader\n"
                    % (len(names) + 1))
            f.write("\t".join(["time"] + names) + "\n")
            for t in [0.01 * k for k in range(8)]:
                f.write("\t".join(["%.3f" % t] + ["%.17g" % v for v in values]) + "\n")
        tool = osim.InverseDynamicsTool()
        tool.setModel(model)
        tool.setCoordinatesFileName(motion)
        tool.setLowpassCutoffFrequency(-1)
        tool.setStartTime(0.0)
        tool.setEndTime(0.07)
        excluded = osim.ArrayStr()
        excluded.append("Muscles")
        tool.setExcludedForces(excluded)
        tool.setResultsDir(tmp)
        tool.setOutputGenForceFileName("id.sto")
        tool.run()
        with open(os.path.join(tmp, "id.sto")) as f:
            lines = f.read().splitlines()
        header = lines.index("endheader")
        return lines[header + 1].split("\t")[1:]


def main():
    result = {}
    for seed, (key, rel) in enumerate(MODELS.items(), start=100):
        result[key] = {"file": rel, **reference(os.path.join(DATA, rel), seed)}
    rajagopal = result["rajagopal_lai_uhlrich_2023"]
    path = os.path.join(DATA, MODELS["rajagopal_lai_uhlrich_2023"])
    rajagopal["id_tool_labels"] = id_tool_labels(path)
    rajagopal["acceleration_evidence"] = acceleration_evidence(path, rajagopal["states"][0],
                                                               "tibia_r")
    with open(os.path.join(HERE, "opensim_models_reference.json"), "w") as f:
        json.dump(result, f, separators=(",", ":"))


if __name__ == "__main__":
    main()
