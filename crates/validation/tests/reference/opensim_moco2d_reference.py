#!/usr/bin/env python3
"""Reference values for crates/validation/tests/moco2d.rs, computed by OpenSim 4.6 on 2D_gait.osim.

At three states of Moco's own trapezoidal solution of the 2D walking example (rows 0, 20, 40
of moco_trapezoidal_solution.sto, written by benches/moco_2d_walking.py): every muscle's
length, lengthening speed and tendon force, the muscles' summed generalized force per coordinate
(sum of tendon force x computeMomentArm), and every SmoothSphereHalfSpaceForce's force on its
sphere (getRecordValues()[0:3]). Also copies Moco's filtered reference table
(gaitTracking_tracked_states.sto) and its solution summary.

Usage: python3 opensim_moco2d_reference.py MOCO_WORK_DIR   (the bench script's moco_work/)
Writes opensim_moco2d_states.json, moco_tracked_states.sto and moco_solutions.json here.
"""
import json
import os
import shutil
import sys

import opensim as osim

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.normpath(os.path.join(HERE, "..", "..", "..", "..", "..", "shared", "data", "moco_2d_walking"))


def main(work):
    model = osim.Model(os.path.join(DATA, "2D_gait.osim"))
    state = model.initSystem()
    traj = osim.MocoTrajectory(os.path.join(work, "moco_trapezoidal_solution.sto"))
    states_table = traj.exportToStatesTable()
    coords = [model.getCoordinateSet().get(i) for i in range(model.getCoordinateSet().getSize())]
    # The muscles sit in <components>, not in the ForceSet (model.getMuscles() is empty).
    muscles = [osim.Muscle.safeDownCast(c) for c in model.getComponentsList()
               if osim.Muscle.safeDownCast(c) is not None]
    contacts = []
    for name in ["contactHeel_r", "contactHeel_l", "contactFront_r", "contactFront_l"]:
        contacts.append(osim.SmoothSphereHalfSpaceForce.safeDownCast(model.getComponent(name)))
    out = []
    labels = states_table.getColumnLabels()
    for row in [0, 20, 40]:
        t = states_table.getIndependentColumn()[row]
        values = states_table.getRowAtIndex(row)
        sv = {labels[k]: values[k] for k in range(len(labels))}
        state.setTime(t)
        for c in coords:
            path = c.getAbsolutePathString()
            c.setValue(state, sv[path + "/value"], False)
            c.setSpeedValue(state, sv[path + "/speed"])
        for m in muscles:
            m.setActivation(state, sv[m.getAbsolutePathString() + "/activation"])
        model.assemble(state)
        model.realizeDynamics(state)
        q = [c.getValue(state) for c in coords]
        u = [c.getSpeedValue(state) for c in coords]
        a = [sv[m.getAbsolutePathString() + "/activation"] for m in muscles]
        lengths = [m.getLength(state) for m in muscles]
        speeds = [m.getLengtheningSpeed(state) for m in muscles]
        forces = [m.getTendonForce(state) for m in muscles]
        gen = []
        for c in coords:
            gen.append(sum(m.getTendonForce(state) * m.getGeometryPath().computeMomentArm(state, c)
                           for m in muscles))
        contact = {}
        for cf in contacts:
            rv = cf.getRecordValues(state)
            contact[cf.getName()] = [rv.get(0), rv.get(1), rv.get(2)]
        out.append({
            "time": t,
            "q": q,
            "u": u,
            "activation": a,
            "muscle_length": lengths,
            "muscle_lengthening_speed": speeds,
            "tendon_force": forces,
            "muscle_generalized_force": gen,
            "contact_force_on_sphere": contact,
        })
    with open(os.path.join(HERE, "opensim_moco2d_states.json"), "w") as f:
        json.dump({
            "model": "2D_gait.osim",
            "coordinates": [c.getName() for c in coords],
            "muscles": [m.getName() for m in muscles],
            "states": out,
        }, f, indent=1)
    shutil.copy(os.path.join(work, "gaitTracking_tracked_states.sto"),
                os.path.join(HERE, "moco_tracked_states.sto"))


if __name__ == "__main__":
    main(sys.argv[1])
