"""Validate the generated sprinter model with OpenSim 4.6 and record what OpenSim reports.

Usage (from this folder):  python3 validate_generated_model.py
Input:  sprinter_default.osim  (written by `sprint::anthropometry::write_sprinter` with
        `Anthropometry::default()`; regenerate it with `SPRINT_BLESS=1 cargo test -p sprint`)
Output: sprinter_default_opensim46.json

The script fails (non-zero exit) if OpenSim cannot load and initialise the model. It records:
total mass, coordinate names / locked flags / defaults, the whole-body centre of mass and every
body's origin at the default pose, and, at a fixed non-default pose (`POSE`, radians / metres),
every body's origin and rotation matrix in ground plus every marker and contact-sphere centre
in ground. sprint's unit tests compare the generator (and its own forward kinematics of the
generated joint description) with these numbers.
"""

import json
import os
import sys

import opensim as osim

HERE = os.path.dirname(os.path.abspath(__file__))

# A pose exercising every joint (values well inside the ranges).
POSE = {
    "pelvis_tilt": -0.3, "pelvis_list": 0.1, "pelvis_rotation": 0.2,
    "pelvis_tx": 0.5, "pelvis_ty": 0.95, "pelvis_tz": -0.1,
    "hip_flexion_r": 0.8, "hip_adduction_r": -0.1, "hip_rotation_r": 0.15,
    "knee_angle_r": -1.2, "ankle_angle_r": 0.2, "subtalar_angle_r": -0.15, "mtp_angle_r": 0.3,
    "hip_flexion_l": -0.4, "hip_adduction_l": 0.05, "hip_rotation_l": -0.2,
    "knee_angle_l": -0.3, "ankle_angle_l": -0.25, "subtalar_angle_l": 0.1, "mtp_angle_l": -0.2,
    "lumbar_extension": -0.2, "lumbar_bending": 0.1, "lumbar_rotation": -0.15,
    "arm_flex_r": -0.6, "arm_add_r": -0.3, "arm_rot_r": 0.2,
    "elbow_flex_r": 1.4, "pro_sup_r": 0.7, "wrist_flex_r": 0.3, "wrist_dev_r": -0.2,
    "arm_flex_l": 0.7, "arm_add_l": -0.2, "arm_rot_l": -0.1,
    "elbow_flex_l": 1.0, "pro_sup_l": 0.4, "wrist_flex_l": -0.2, "wrist_dev_l": 0.15,
}


def vec(v):
    return [v.get(0), v.get(1), v.get(2)]


def main():
    osim.Logger.removeFileSink()  # no opensim.log beside the reference files
    model = osim.Model(os.path.join(HERE, "sprinter_default.osim"))
    state = model.initSystem()
    out = {
        "opensim_version": osim.GetVersion(),
        "total_mass": model.getTotalMass(state),
        "num_bodies": model.getNumBodies(),
        "num_joints": model.getNumJoints(),
        "coordinates": [],
        "default_pose": {},
        "pose": {"coordinates": POSE},
    }
    cs = model.getCoordinateSet()
    for i in range(cs.getSize()):
        c = cs.get(i)
        out["coordinates"].append({
            "name": c.getName(),
            "locked": c.getDefaultLocked(),
            "default_value": c.getDefaultValue(),
            "motion_type": int(c.getMotionType()),
        })

    def snapshot(s):
        model.realizePosition(s)
        bodies = {}
        for b in model.getBodySet():
            r = b.getTransformInGround(s).R()
            bodies[b.getName()] = {
                "origin": vec(b.getPositionInGround(s)),
                "rotation": [[r.get(i, j) for j in range(3)] for i in range(3)],
            }
        markers = {m.getName(): vec(m.getLocationInGround(s)) for m in model.getMarkerSet()}
        spheres = {}
        for g in model.getContactGeometrySet():
            if g.getConcreteClassName() == "ContactSphere":
                frame = g.getFrame()
                spheres[g.getName()] = vec(frame.findStationLocationInGround(s, g.get_location()))
        return {
            "com": vec(model.calcMassCenterPosition(s)),
            "bodies": bodies,
            "markers": markers,
            "sphere_centres": spheres,
        }

    out["default_pose"] = snapshot(state)
    posed = model.initSystem()
    for name, value in POSE.items():
        cs.get(name).setValue(posed, value, False)
    out["pose"].update(snapshot(posed))

    with open(os.path.join(HERE, "sprinter_default_opensim46.json"), "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print("total mass", out["total_mass"], "coordinates", len(out["coordinates"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
