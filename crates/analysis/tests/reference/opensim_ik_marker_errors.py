"""OpenSim 4.6 reference for sprintsim's IK tests.

For each trial, computes OpenSim's marker-error columns (`total_squared_error`,
`marker_error_RMS`, `marker_error_max`, as InverseKinematicsTool::run defines them: unweighted,
RMS over the markers in use, missing markers count as zero error) of the IK motion shipped with
the data, evaluated with OpenSim's own forward kinematics (Marker::getLocationInGround) against
the .trc (frame i of the motion against row i of the .trc). The markers in use are the ones
OpenSim's InverseKinematicsSolver reports (`getNumMarkersInUse`, `getMarkerNameForIndex`).
Also times OpenSim's InverseKinematicsSolver on the same frames (printed, not stored).

Run from anywhere: python3 opensim_ik_marker_errors.py
Writes `<trial>_shipped_ik_marker_errors.csv` beside this script.
"""
import math
import os
import time

import opensim as osim

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.normpath(os.path.join(HERE, "../../../../../shared/data"))

TRIALS = {
    # name: (model, trc, setup, shipped IK motion, number of frames (None = all))
    "hamner2010_running": ("hamner2010_running/subject02_registered.osim",
                           "hamner2010_running/subject02_running.trc",
                           "hamner2010_running/Setup_IK.xml",
                           "hamner2010_running/subject02_running_ik.mot", 120),
    "gait10dof18musc_walking": ("gait10dof18musc_walking/subject01.osim",
                                "gait10dof18musc_walking/subject01_walk.trc",
                                "gait10dof18musc_walking/walk_Setup_IK.xml",
                                "gait10dof18musc_walking/subject01_walk_IK.mot", None),
}


def run(name, model_file, trc, setup, mot, n_frames):
    model = osim.Model(os.path.join(DATA, model_file))
    state = model.initSystem()
    tool = osim.InverseKinematicsTool(os.path.join(DATA, setup))
    weights = osim.SetMarkerWeights()
    tasks = tool.getIKTaskSet()
    for i in range(tasks.getSize()):
        t = tasks.get(i)
        if t.getConcreteClassName() == "IKMarkerTask" and t.getApply():
            weights.cloneAndAppend(osim.MarkerWeight(t.getName(), t.getWeight()))
    mref = osim.MarkersReference(os.path.join(DATA, trc), weights)
    solver = osim.InverseKinematicsSolver(model, mref, osim.SimTKArrayCoordinateReference(),
                                          math.inf)
    solver.setAccuracy(tool.get_accuracy())
    times = mref.getMarkerTable().getIndependentColumn()
    n = len(times) if n_frames is None else n_frames
    state.setTime(times[0])
    solver.assemble(state)
    nm = solver.getNumMarkersInUse()
    names = [solver.getMarkerNameForIndex(j) for j in range(nm)]
    t0 = time.perf_counter()
    for i in range(n):
        state.setTime(times[i])
        solver.track(state)
    elapsed = time.perf_counter() - t0
    print(f"{name}: {nm} markers in use; OpenSim 4.6 IK solver {n} frames in {elapsed:.3f} s")

    # Shipped motion: evaluate the marker errors of OpenSim's stored answer.
    motion = osim.TimeSeriesTable(os.path.join(DATA, mot))
    labels = list(motion.getColumnLabels())
    coords = model.getCoordinateSet()
    markers = [model.getMarkerSet().get(nm_) for nm_ in names]
    table = mref.getMarkerTable()
    cols = [list(table.getColumnLabels()).index(nm_) for nm_ in names]
    scale = 0.001 if table.getTableMetaDataString("Units") == "mm" else 1.0
    out = ["time,total_squared_error,marker_error_RMS,marker_error_max"]
    for i in range(n):
        row = motion.getRowAtIndex(i)
        for c in range(coords.getSize()):
            co = coords.get(c)
            if co.getName() in labels:
                v = row[labels.index(co.getName())]
                if co.getMotionType() == 1:  # Rotational
                    v = math.radians(v)
                co.setValue(state, v, False)
        model.realizePosition(state)
        obs = table.getRowAtIndex(i)
        vals = []
        for mk, c in zip(markers, cols):
            o = obs[c]
            x = mk.getLocationInGround(state)
            d = [x.get(k) - o.get(k) * scale for k in range(3)]
            e = sum(v * v for v in d)
            vals.append(0.0 if math.isnan(e) else e)  # missing marker: zero error, as Simbody
        total = sum(vals)
        out.append(f"{motion.getIndependentColumn()[i]!r},{total!r},"
                   f"{math.sqrt(total / nm)!r},{math.sqrt(max(vals))!r}")
    path = os.path.join(HERE, f"{name}_shipped_ik_marker_errors.csv")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")
    print(f"wrote {path}; markers in use: {' '.join(names)}")


if __name__ == "__main__":
    for name, args in TRIALS.items():
        run(name, *args)
