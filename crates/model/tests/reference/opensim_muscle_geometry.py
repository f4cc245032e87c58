"""OpenSim 4.6 muscle-tendon lengths, lengthening speeds and moment arms of the sprint model.

Model: ../shared/data/haralabidis2022_sprint/sprinter_hamner37dof_contact.osim (92 muscles; its
paths have PathPoint, ConditionalPathPoint and MovingPathPoint and no wrap objects).
Poses: 6 frames evenly spread over study2_p02_s_01_lowIK_modROI.mot (the paper's region of
interest), coordinate speeds by central differences of that table.
Writes `muscle_geometry_sprinter.csv` beside this script, one row per pose:
`time`, `q:<coord>` (rad or m), `qdot:<coord>`, then per muscle `<muscle>_length` (m),
`<muscle>_speed` (m/s) and `<muscle>_moment_arm_<coord>` (m, OpenSim's computeMomentArm) for every
coordinate whose moment arm exceeds 1e-7 m at some pose. Run `python3 opensim_muscle_geometry.py`.
"""
import csv
import os

import numpy as np
import opensim as osim

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "../../../../../shared/data/haralabidis2022_sprint")
MODEL = os.path.join(DATA, "sprinter_hamner37dof_contact.osim")
MOTION = os.path.join(DATA, "study2_p02_s_01_lowIK_modROI.mot")
N_POSES = 6


def main():
    model = osim.Model(MODEL)
    state = model.initSystem()
    coords = model.getCoordinateSet()
    names = [coords.get(i).getName() for i in range(coords.getSize())]
    table = osim.TimeSeriesTable(MOTION)
    in_degrees = table.getTableMetaDataAsString("inDegrees").strip().lower() == "yes"
    labels = list(table.getColumnLabels())
    times = np.array(table.getIndependentColumn())
    values = np.array([[table.getDependentColumn(c)[i] for c in labels] for i in range(len(times))])
    for j, c in enumerate(labels):
        coord = coords.get(c)
        if in_degrees and coord.getMotionType() == osim.Coordinate.Rotational:
            values[:, j] = np.deg2rad(values[:, j])
    rows = np.linspace(2, len(times) - 3, N_POSES).round().astype(int)
    muscles = model.getMuscles()
    mnames = [muscles.get(i).getName() for i in range(muscles.getSize())]
    poses = []
    for r in rows:
        q = dict(zip(labels, values[r]))
        qdot = dict(zip(labels, (values[r + 1] - values[r - 1]) / (times[r + 1] - times[r - 1])))
        for n in names:
            coords.get(n).setValue(state, q.get(n, 0.0), False)
            coords.get(n).setSpeedValue(state, qdot.get(n, 0.0))
        model.realizeVelocity(state)
        pose = dict(time=times[r], q={n: coords.get(n).getValue(state) for n in names},
                    qdot={n: coords.get(n).getSpeedValue(state) for n in names},
                    length={}, speed={}, moment_arm={})
        for m in mnames:
            mus = muscles.get(m)
            pose["length"][m] = mus.getLength(state)
            pose["speed"][m] = mus.getLengtheningSpeed(state)
            for n in names:
                if n.startswith("pelvis_"):
                    continue
                pose["moment_arm"][(m, n)] = mus.computeMomentArm(state, coords.get(n))
        poses.append(pose)
    spanned = {m: [n for n in names if not n.startswith("pelvis_")
                   and max(abs(p["moment_arm"][(m, n)]) for p in poses) > 1e-7] for m in mnames}
    header = ["time"] + ["q:" + n for n in names] + ["qdot:" + n for n in names]
    for m in mnames:
        header += [m + "_length", m + "_speed"] + [f"{m}_moment_arm_{n}" for n in spanned[m]]
    with open(os.path.join(HERE, "muscle_geometry_sprinter.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for p in poses:
            row = [p["time"]] + [p["q"][n] for n in names] + [p["qdot"][n] for n in names]
            for m in mnames:
                row += [p["length"][m], p["speed"][m]] + [p["moment_arm"][(m, n)] for n in spanned[m]]
            w.writerow([repr(float(x)) for x in row])


if __name__ == "__main__":
    main()
