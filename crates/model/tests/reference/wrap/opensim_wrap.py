"""OpenSim 4.6 muscle-tendon lengths, lengthening speeds and moment arms over wrap objects.

Builds small two-link models (ground -> `upper` by PinJoint `shoulder`, `upper` -> `lower` by
PinJoint `elbow` 0.3 m below; both pins about z), one per wrap kind, each with several
Thelen2003Muscle paths from `upper` to `lower` over a wrap object near the elbow:
WrapCylinder (quadrants all / +x / -y, a tilted one with out-of-plane points, a short one
the path always misses), WrapSphere (all, +x, and -x forcing far-side wraps), WrapEllipsoid (methods hybrid / midpoint /
axial, and a rotated one with quadrant +x), WrapTorus (the path through the ring), and in
`wrap_multi` a three-point path from ground over two cylinders with `range`s plus one whose
`range` excludes the wrapping segment. Writes `wrap_<kind>.osim` and
`wrap_<kind>.csv` beside this script: one row per pose, `shoulder_flexion`, `elbow_flexion`
(rad), their speeds, then per muscle `<muscle>_length` (m, getLength), `<muscle>_speed` (m/s,
getLengtheningSpeed), `<muscle>_moment_arm_<coord>` (m, computeMomentArm) and
`<muscle>_fd_moment_arm_<coord>` (m, −(l(q + h) − l(q − h))/2h of getLength, h = 1e-6 rad):
computeMomentArm freezes the tangent points on the wrap body, which equals −∂l/∂q only where
OpenSim's wrapped path is a shortest path, so both are kept.
The elbow sweep covers poses where the path misses the object and where it wraps; for
`wrap_cylinder_reversed` (a reversed `+x` cylinder) it runs from 2 to 3.1 rad, where the far-side
wraps are.
Run `python3 opensim_wrap.py`.
"""
import csv
import os

import numpy as np
import opensim as osim

HERE = os.path.dirname(os.path.abspath(__file__))
COORDS = ["shoulder_flexion", "elbow_flexion"]
ELBOW = osim.Vec3(0, -0.3, 0)


def base_model(name):
    model = osim.Model()
    model.setName(name)
    upper = osim.Body("upper", 2.0, osim.Vec3(0, -0.15, 0), osim.Inertia(0.02, 0.002, 0.02))
    lower = osim.Body("lower", 1.5, osim.Vec3(0, -0.15, 0), osim.Inertia(0.015, 0.0015, 0.015))
    model.addBody(upper)
    model.addBody(lower)
    shoulder = osim.PinJoint("shoulder", model.getGround(), osim.Vec3(0), osim.Vec3(0),
                             upper, osim.Vec3(0), osim.Vec3(0))
    shoulder.updCoordinate().setName("shoulder_flexion")
    elbow = osim.PinJoint("elbow", upper, ELBOW, osim.Vec3(0), lower, osim.Vec3(0), osim.Vec3(0))
    elbow.updCoordinate().setName("elbow_flexion")
    for j in (shoulder, elbow):
        j.updCoordinate().setRangeMin(-3.0)
        j.updCoordinate().setRangeMax(3.0)
        model.addJoint(j)
    return model, upper, lower


def add_muscle(model, name, points, wraps):
    """points: [(body, Vec3)], wraps: [(wrap object, method, range or None)]."""
    m = osim.Thelen2003Muscle(name, 100.0, 0.1, 0.2, 0.0)
    for k, (body, loc) in enumerate(points):
        m.addNewPathPoint(f"{name}-P{k + 1}", body, loc)
    gp = m.updGeometryPath()
    for wo, method, rng in wraps:
        gp.addPathWrap(wo)
        pw = gp.updWrapSet().get(gp.getWrapSet().getSize() - 1)
        pw.set_method(method)
        if rng is not None:
            pw.set_range(0, rng[0])
            pw.set_range(1, rng[1])
    model.addForce(m)
    return name


def wrap_object(kind, name, translation, rotation=(0, 0, 0), quadrant="all", **dims):
    wo = getattr(osim, kind)()
    wo.setName(name)
    wo.set_translation(osim.Vec3(*translation))
    wo.set_xyz_body_rotation(osim.Vec3(*rotation))
    wo.set_quadrant(quadrant)
    for k, v in dims.items():
        getattr(wo, "set_" + k)(osim.Vec3(*v) if isinstance(v, tuple) else v)
    return wo


def cylinder_model():
    model, upper, lower = base_model("wrap_cylinder")
    e = (0, -0.3, 0)
    objs = [
        wrap_object("WrapCylinder", "cyl_all", e, radius=0.03, length=0.2),
        wrap_object("WrapCylinder", "cyl_px", e, quadrant="+x", radius=0.03, length=0.2),
        wrap_object("WrapCylinder", "cyl_my", (0.0, -0.29, 0.01), (0.0, 0.0, 0.3),
                    quadrant="-y", radius=0.025, length=0.2),
        wrap_object("WrapCylinder", "cyl_tilt", (0.005, -0.3, 0.0), (0.25, -0.15, 0.0),
                    radius=0.035, length=0.3),
        wrap_object("WrapCylinder", "cyl_short", e, radius=0.03, length=0.02),
    ]
    for o in objs:
        upper.addWrapObject(o)
    V = osim.Vec3
    add_muscle(model, "cyl_all_m", [(upper, V(0.035, -0.1, 0)), (lower, V(0.035, -0.12, 0))],
               [(objs[0], "hybrid", None)])
    add_muscle(model, "cyl_px_m", [(upper, V(0.04, -0.12, 0)), (lower, V(0.03, -0.15, 0))],
               [(objs[1], "hybrid", None)])
    add_muscle(model, "cyl_my_m", [(upper, V(-0.03, -0.1, 0.0)), (lower, V(-0.02, -0.12, 0.0))],
               [(objs[2], "hybrid", None)])
    add_muscle(model, "cyl_tilt_m", [(upper, V(0.04, -0.1, 0.03)), (lower, V(0.04, -0.13, -0.02))],
               [(objs[3], "hybrid", None)])
    add_muscle(model, "cyl_short_m", [(upper, V(0.035, -0.1, 0.02)), (lower, V(0.035, -0.12, 0.03))],
               [(objs[4], "hybrid", None)])
    return model


def cylinder_reversed_model():
    """`cyl_px` with its axis reversed (turned π about x). At elbow flexions near π the path goes
    round the far side with a negative signed angle from r1 to r2, where OpenSim 4.6's
    `WrapCylinder` winds 2π + |θ| (releases before it: 2π − |θ|)."""
    model, upper, lower = base_model("wrap_cylinder_reversed")
    o = wrap_object("WrapCylinder", "cyl_rev", (0, -0.3, 0), (np.pi, 0.0, 0.0), quadrant="+x",
                    radius=0.03, length=0.2)
    upper.addWrapObject(o)
    V = osim.Vec3
    add_muscle(model, "cyl_rev_m", [(upper, V(0.04, -0.12, 0)), (lower, V(0.03, -0.15, 0))],
               [(o, "hybrid", None)])
    return model


def sphere_model():
    model, upper, lower = base_model("wrap_sphere")
    objs = [
        wrap_object("WrapSphere", "sph_all", (0, -0.3, 0), radius=0.03),
        wrap_object("WrapSphere", "sph_px", (0.0, -0.3, 0.005), quadrant="+x", radius=0.03),
        wrap_object("WrapSphere", "sph_mx", (0.0, -0.3, 0.0), quadrant="-x", radius=0.03),
    ]
    for o in objs:
        upper.addWrapObject(o)
    V = osim.Vec3
    add_muscle(model, "sph_all_m", [(upper, V(0.035, -0.1, 0.01)), (lower, V(0.035, -0.12, -0.01))],
               [(objs[0], "hybrid", None)])
    add_muscle(model, "sph_px_m", [(upper, V(0.04, -0.12, 0.0)), (lower, V(0.03, -0.15, 0.01))],
               [(objs[1], "hybrid", None)])
    add_muscle(model, "sph_mx_m", [(upper, V(0.035, -0.1, 0.01)), (lower, V(0.035, -0.12, -0.01))],
               [(objs[2], "hybrid", None)])
    return model


def ellipsoid_model():
    model, upper, lower = base_model("wrap_ellipsoid")
    dims = (0.03, 0.045, 0.04)
    objs = [
        wrap_object("WrapEllipsoid", "ell_all", (0, -0.3, 0), dimensions=dims),
        wrap_object("WrapEllipsoid", "ell_py", (0.0, -0.3, 0.0), (0.0, 0.0, 0.4), quadrant="+x",
                    dimensions=(0.035, 0.03, 0.05)),
    ]
    for o in objs:
        upper.addWrapObject(o)
    V = osim.Vec3
    pts = [(upper, V(0.035, -0.1, 0.01)), (lower, V(0.035, -0.12, -0.005))]
    for method in ("hybrid", "midpoint", "axial"):
        add_muscle(model, f"ell_{method}_m", pts, [(objs[0], method, None)])
    add_muscle(model, "ell_px_m", [(upper, V(0.045, -0.12, 0.0)), (lower, V(0.03, -0.15, 0.01))],
               [(objs[1], "hybrid", None)])
    return model


def torus_model():
    model, upper, lower = base_model("wrap_torus")
    # Ring in the plane y = -0.24 of `upper`, its axis (torus z) along -y.
    obj = wrap_object("WrapTorus", "ring", (0, -0.24, 0), (np.pi / 2, 0, 0),
                      inner_radius=0.008, outer_radius=0.035)
    upper.addWrapObject(obj)
    V = osim.Vec3
    add_muscle(model, "torus_m", [(upper, V(0.0, -0.1, 0.004)), (lower, V(0.0, -0.15, 0.0))],
               [(obj, "hybrid", None)])
    return model


def multi_model():
    model, upper, lower = base_model("wrap_multi")
    objs = [
        wrap_object("WrapCylinder", "cyl_a", (0, -0.3, 0), radius=0.03, length=0.2),
        wrap_object("WrapCylinder", "cyl_b", (0.0, -0.2, 0), quadrant="-x", radius=0.02,
                    length=0.2),
    ]
    for o in objs:
        upper.addWrapObject(o)
    V = osim.Vec3
    pts = [(model.getGround(), V(-0.01, -0.05, 0)), (upper, V(-0.03, -0.15, 0)),
           (lower, V(0.035, -0.12, 0))]
    add_muscle(model, "multi_m", pts, [(objs[0], "hybrid", [2, 3]), (objs[1], "hybrid", [1, 2])])
    add_muscle(model, "ranged_m", [(upper, V(0.035, -0.1, 0)), (upper, V(0.036, -0.2, 0)),
                                   (lower, V(0.035, -0.12, 0))],
               [(objs[0], "hybrid", [1, 2])])
    return model


def sweep(model, stem, elbows=np.linspace(-1.2, 1.2, 25)):
    model.finalizeConnections()
    path = os.path.join(HERE, stem + ".osim")
    model.printToXML(path)
    model = osim.Model(path)
    state = model.initSystem()
    coords = model.getCoordinateSet()
    muscles = model.getMuscles()
    names = [muscles.get(i).getName() for i in range(muscles.getSize())]
    header = COORDS + [c + "_speed" for c in COORDS]
    for m in names:
        header += [m + "_length", m + "_speed"] + [f"{m}_moment_arm_{c}" for c in COORDS]
        header += [f"{m}_fd_moment_arm_{c}" for c in COORDS]
    h = 1e-6

    def set_state(q, qdot):
        for c, v, u in zip(COORDS, q, qdot):
            coords.get(c).setValue(state, v, False)
            coords.get(c).setSpeedValue(state, u)
        model.realizeVelocity(state)

    rows = []
    for shoulder in (0.0, 0.35):
        for elbow in elbows:
            q = [shoulder, elbow]
            qdot = [0.7, -1.3]
            fd = {}
            for k, c in enumerate(COORDS):
                lengths = []
                for sign in (1.0, -1.0):
                    qq = list(q)
                    qq[k] += sign * h
                    set_state(qq, qdot)
                    lengths.append([muscles.get(m).getLength(state) for m in names])
                for j, m in enumerate(names):
                    fd[(m, c)] = -(lengths[0][j] - lengths[1][j]) / (2 * h)
            set_state(q, qdot)
            row = q + qdot
            for m in names:
                mus = muscles.get(m)
                row += [mus.getLength(state), mus.getLengtheningSpeed(state)]
                row += [mus.computeMomentArm(state, coords.get(c)) for c in COORDS]
                row += [fd[(m, c)] for c in COORDS]
            rows.append(row)
    with open(os.path.join(HERE, stem + ".csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow([repr(float(v)) for v in r])


def main():
    osim.Logger.removeFileSink()
    sweep(cylinder_model(), "wrap_cylinder")
    sweep(sphere_model(), "wrap_sphere")
    sweep(ellipsoid_model(), "wrap_ellipsoid")
    sweep(torus_model(), "wrap_torus")
    sweep(multi_model(), "wrap_multi")
    sweep(cylinder_reversed_model(), "wrap_cylinder_reversed", np.linspace(2.0, 3.1, 25))


if __name__ == "__main__":
    main()
