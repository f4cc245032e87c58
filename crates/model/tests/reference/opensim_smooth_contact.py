"""Reference forces of OpenSim 4.6's SmoothSphereHalfSpaceForce on sampled states.

A free body carries one contact sphere (offset from the body origin, so rotation matters) over a
ground half-space (the sprint model's orientation 0 0 -pi/2, i.e. normal +y, at height 0.065 m).
For each seeded random state we store the sphere centre, its velocity, the body's angular
velocity (all in ground), the body origin, and `getRecordValues` (force and torque on the
sphere's body, about its origin). Run `python3 opensim_smooth_contact.py`; writes
`opensim_smooth_contact.json` beside this script. Compared by `tests/contact.rs`.
"""
import json
import os

import numpy as np
import opensim as osim

PARAMS = dict(stiffness=1602213.4647693145, dissipation=0.07249883240104571,
              static_friction=0.95, dynamic_friction=0.3, viscous_friction=0.3,
              transition_velocity=0.2, constant_contact_force=1e-5,
              hertz_smoothing=300.0, hunt_crossley_smoothing=50.0)
RADIUS = 0.02
SPHERE_IN_BODY = [0.07, -0.03, -0.0286]
PLANE_HEIGHT = 0.065


def build():
    model = osim.Model()
    body = osim.Body("foot", 1.2, osim.Vec3(0), osim.Inertia(0.001, 0.002, 0.002))
    model.addBody(body)
    model.addJoint(osim.FreeJoint("free", model.getGround(), body))
    sphere = osim.ContactSphere(RADIUS, osim.Vec3(*SPHERE_IN_BODY), body, "sphere")
    half = osim.ContactHalfSpace(osim.Vec3(0, PLANE_HEIGHT, 0), osim.Vec3(0, 0, -np.pi / 2),
                                 model.getGround(), "floor")
    model.addContactGeometry(sphere)
    model.addContactGeometry(half)
    force = osim.SmoothSphereHalfSpaceForce("contact", sphere, half)
    force.set_stiffness(PARAMS["stiffness"])
    force.set_dissipation(PARAMS["dissipation"])
    force.set_static_friction(PARAMS["static_friction"])
    force.set_dynamic_friction(PARAMS["dynamic_friction"])
    force.set_viscous_friction(PARAMS["viscous_friction"])
    force.set_transition_velocity(PARAMS["transition_velocity"])
    force.set_constant_contact_force(PARAMS["constant_contact_force"])
    force.set_hertz_smoothing(PARAMS["hertz_smoothing"])
    force.set_hunt_crossley_smoothing(PARAMS["hunt_crossley_smoothing"])
    model.addForce(force)
    state = model.initSystem()
    return model, body, force, state


def main():
    model, body, force, state = build()
    rng = np.random.default_rng(0)
    coords = model.getCoordinateSet()
    samples = []
    for i in range(40):
        rot = rng.uniform(-0.4, 0.4, 3)
        # Put the sphere centre from 1.5 cm below to 1 cm above touching height.
        q = list(rot) + [rng.uniform(-0.2, 0.2), 0.0, rng.uniform(-0.2, 0.2)]
        for k in range(6):
            coords.get(k).setValue(state, q[k], False)
        model.realizePosition(state)
        centre = body.findStationLocationInGround(state, osim.Vec3(*SPHERE_IN_BODY))
        target = PLANE_HEIGHT + RADIUS + rng.uniform(-0.015, 0.01)
        q[4] = target - centre.get(1)
        coords.get(4).setValue(state, q[4], False)
        speeds = list(rng.uniform(-3, 3, 3)) + list(rng.uniform(-1.5, 1.5, 3))
        if i % 5 == 0:
            speeds = [0.0] * 6
        for k in range(6):
            coords.get(k).setSpeedValue(state, speeds[k])
        model.realizeDynamics(state)
        centre = body.findStationLocationInGround(state, osim.Vec3(*SPHERE_IN_BODY))
        vel = body.findStationVelocityInGround(state, osim.Vec3(*SPHERE_IN_BODY))
        omega = body.getAngularVelocityInGround(state)
        origin = body.getPositionInGround(state)
        rec = force.getRecordValues(state)
        samples.append(dict(
            centre=[centre.get(k) for k in range(3)],
            centre_velocity=[vel.get(k) for k in range(3)],
            angular_velocity=[omega.get(k) for k in range(3)],
            body_origin=[origin.get(k) for k in range(3)],
            sphere_force=[rec.get(k) for k in range(3)],
            sphere_torque=[rec.get(k) for k in range(3, 6)],
        ))
    out = dict(opensim_version=osim.GetVersion(), parameters=PARAMS, radius=RADIUS,
               plane_height=PLANE_HEIGHT, samples=samples)
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "opensim_smooth_contact.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
