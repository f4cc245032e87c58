"""Shows, inside OpenSim 4.6 alone, that its CustomJoint accelerations are not the time
derivative of its own velocities when one coordinate drives several rotation axes (the walker
knee of RajagopalLaiUhlrich2023).

Simbody's `MobilizedBody::FunctionBasedImpl::CacheInfo::buildHdot` (MobilizedBodyImpl.h) needs
the angular velocities of the frames after the first and second rotations. It takes them as the
joint's angular velocity with the mobilities u[1..] zeroed, and with u[2] zeroed, which is right
only when mobility i drives rotation axis i alone (a pelvis, a hip, a single-axis knee). When one
coordinate drives all three rotation axes, those partial velocities are the whole ω, and the
velocity-product (Coriolis) terms of the child body are wrong; so is inverse dynamics above and
at the joint.

For a pose and the moving coordinates of each case, the script compares the body's angular acceleration that
OpenSim computes at u̇ = 0 (`calcBodyAccelerationFromUDot`) with a central difference of
OpenSim's own angular velocity along q(t) = q + u t (step 1e-6: error ~1e-9 rad/s²).

Run:  python3 opensim_function_based_hdot.py
"""
import numpy as np
import opensim as osim

MODEL = "../../../../../shared/data/opensim_models/RajagopalLaiUhlrich2023.osim"
CASES = [
    # (moving coordinates and their speeds (rad/s), body): the walker knee, then as a control
    # a hip (three coordinates, one per rotation axis, in axis order) with two moving.
    ({"knee_angle_r": 3.0}, "tibia_r"),
    ({"hip_flexion_r": 3.0, "hip_adduction_r": 2.0}, "femur_r"),
]


def main():
    import os
    model = osim.Model(os.path.join(os.path.dirname(os.path.abspath(__file__)), MODEL))
    s = model.initSystem()
    coords = model.getCoordinateSet()
    names = [coords.get(i).getName() for i in range(coords.getSize())]
    for n in names:
        coords.get(n).setLocked(s, False)
    rng = np.random.default_rng(1)
    q0 = {n: coords.get(n).getDefaultValue() + 0.2 * rng.uniform(-1, 1) for n in names}
    q0["knee_angle_r"] = 0.8
    matter = model.getMatterSubsystem()
    for moving, body_name in CASES:
        body = model.getBodySet().get(body_name)
        u0 = {n: moving.get(n, 0.0) for n in names}

        def omega(t):
            for n in names:
                c = coords.get(n)
                c.setValue(s, q0[n] + u0[n] * t, False)
                c.setSpeedValue(s, u0[n])
            model.realizeVelocity(s)
            w = body.getAngularVelocityInGround(s)
            return np.array([w.get(i) for i in range(3)])

        h = 1e-6
        derivative = (omega(h) - omega(-h)) / (2 * h)
        omega(0.0)
        accelerations = osim.VectorOfSpatialVec()
        matter.calcBodyAccelerationFromUDot(s, osim.Vector(s.getNU(), 0.0), accelerations)
        a = accelerations.get(int(body.getMobilizedBodyIndex()))
        alpha = np.array([a.get(0).get(i) for i in range(3)])
        print(f"{moving}, {body_name}: OpenSim alpha {alpha}, "
              f"d(omega)/dt {derivative}, max difference {np.abs(alpha - derivative).max():.3e} rad/s^2")


if __name__ == "__main__":
    main()
