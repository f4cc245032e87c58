"""OpenSim 4.6 SmoothSphereHalfSpaceForce on the sprint model's right foot during the trial.

Adds to sprinter_hamner37dof_contact.osim six spheres (radius 0.02 m) at the authors' calibrated
centres (contact_parameters_simultaneous_calibration.json; right_1, right_2 on toes_r, right_3…6
on calcn_r) and a ground half-space at y = 0 (normal +y), with the calibrated stiffness and
dissipation and the authors' friction (0.95 / 0.3 / 0.3, transition velocity 0.2 m/s). At 12
frames of study2_p02_s_01_lowIK_modROI.mot (speeds by central differences) it stores q, q̇ and
each sphere's force on its body (`getRecordValues`, ground frame).
Writes `opensim_sprint_contact.json` beside this script: `python3 opensim_sprint_contact.py`.
"""
import json
import os

import numpy as np
import opensim as osim

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "../../../../../shared/data/haralabidis2022_sprint")
BODIES = ["toes_r", "toes_r", "calcn_r", "calcn_r", "calcn_r", "calcn_r"]


def main():
    cal = json.load(open(os.path.join(DATA, "contact_parameters_simultaneous_calibration.json")))
    model = osim.Model(os.path.join(DATA, "sprinter_hamner37dof_contact.osim"))
    floor = osim.ContactHalfSpace(osim.Vec3(0, 0, 0), osim.Vec3(0, 0, -np.pi / 2), model.getGround(), "floor")
    model.addContactGeometry(floor)
    forces = []
    for i, (loc, body) in enumerate(zip(cal["sphere_locations"], BODIES)):
        sph = osim.ContactSphere(0.02, osim.Vec3(*loc), model.getBodySet().get(body), f"cal_{i + 1}")
        model.addContactGeometry(sph)
        f = osim.SmoothSphereHalfSpaceForce(f"contact_{i + 1}", sph, floor)
        f.set_stiffness(cal["stiffness"])
        f.set_dissipation(cal["dissipation"])
        f.set_static_friction(0.95)
        f.set_dynamic_friction(0.3)
        f.set_viscous_friction(0.3)
        f.set_transition_velocity(0.2)
        model.addForce(f)
        forces.append(f)
    state = model.initSystem()
    coords = model.getCoordinateSet()
    names = [coords.get(i).getName() for i in range(coords.getSize())]
    table = osim.TimeSeriesTable(os.path.join(DATA, "study2_p02_s_01_lowIK_modROI.mot"))
    labels = list(table.getColumnLabels())
    times = np.array(table.getIndependentColumn())
    values = np.array([[table.getDependentColumn(c)[i] for c in labels] for i in range(len(times))])
    for j, c in enumerate(labels):
        if coords.get(c).getMotionType() == osim.Coordinate.Rotational:
            values[:, j] = np.deg2rad(values[:, j])
    samples = []
    for r in range(1, 25, 2):
        q = dict(zip(labels, values[r]))
        qd = dict(zip(labels, (values[r + 1] - values[r - 1]) / (times[r + 1] - times[r - 1])))
        for n in names:
            coords.get(n).setValue(state, q[n], False)
            coords.get(n).setSpeedValue(state, qd[n])
        model.realizeDynamics(state)
        rec = [[f.getRecordValues(state).get(k) for k in range(3)] for f in forces]
        samples.append(dict(time=times[r],
                            q={n: coords.get(n).getValue(state) for n in names},
                            qdot={n: coords.get(n).getSpeedValue(state) for n in names},
                            sphere_force=rec))
    with open(os.path.join(HERE, "opensim_sprint_contact.json"), "w") as f:
        json.dump(dict(opensim_version=osim.GetVersion(), bodies=BODIES, samples=samples), f, indent=1)


if __name__ == "__main__":
    main()
