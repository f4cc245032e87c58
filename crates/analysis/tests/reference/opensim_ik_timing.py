"""Times OpenSim 4.6's IK on the trial `analysis::ik::bench_ik` uses (prints; writes nothing
to the repository).

The trial: 250 frames (1 s at 250 Hz) of the 2022 sprinter model's markers (all 69), placed by
OpenSim's forward kinematics along `study2_p02_s_01_lowIK.mot` (played forth and back, as
bench_ik does) plus uniform +-5 mm noise per coordinate; all markers weight 1, accuracy 1e-5.
Times (a) InverseKinematicsSolver.assemble + track over the frames and (b) the whole
InverseKinematicsTool run from a setup file (file reading, model set-up, solve, output writing).
"""
import math
import os
import random
import tempfile
import time

import opensim as osim

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.normpath(os.path.join(HERE, "../../../../../shared/data/haralabidis2022_sprint"))
FRAMES = 250

model_file = os.path.join(DATA, "sprinter_hamner37dof_contact.osim")
model = osim.Model(model_file)
state = model.initSystem()
motion = osim.TimeSeriesTable(os.path.join(DATA, "study2_p02_s_01_lowIK.mot"))
labels = list(motion.getColumnLabels())
times = list(motion.getIndependentColumn())
dt = times[1] - times[0]
coords = model.getCoordinateSet()
markers = model.getMarkerSet()
names = [markers.get(i).getName() for i in range(markers.getSize())]
rng = random.Random(0)
period = 2 * (len(times) - 1)

tmp = tempfile.mkdtemp(prefix="sprintsim-opensim-ik-")
trc = os.path.join(tmp, "bench.trc")
with open(trc, "w") as f:
    f.write("PathFileType\t4\t(X/Y/Z)\tbench.trc\n")
    f.write("DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n")
    f.write(f"{1/dt:g}\t{1/dt:g}\t{FRAMES}\t{len(names)}\tm\t{1/dt:g}\t1\t{FRAMES}\n")
    f.write("Frame#\tTime\t" + "\t\t\t".join(names) + "\n")
    f.write("\t\t" + "\t".join(f"X{i+1}\tY{i+1}\tZ{i+1}" for i in range(len(names))) + "\n\n")
    for k in range(FRAMES):
        r = k % period
        row = r if r < len(times) else period - r
        values = motion.getRowAtIndex(row)
        for c in range(coords.getSize()):
            co = coords.get(c)
            if co.getName() in labels:
                v = values[labels.index(co.getName())]
                co.setValue(state, math.radians(v) if co.getMotionType() == 1 else v, False)
        model.realizePosition(state)
        cells = [str(k + 1), f"{times[0] + k * dt:.6f}"]
        for i in range(len(names)):
            p = markers.get(i).getLocationInGround(state)
            cells += [f"{p.get(a) + rng.uniform(-0.005, 0.005):.6f}" for a in range(3)]
        f.write("\t".join(cells) + "\n")

weights = osim.SetMarkerWeights()
for n in names:
    weights.cloneAndAppend(osim.MarkerWeight(n, 1.0))
ik_model = osim.Model(model_file)
s = ik_model.initSystem()
mref = osim.MarkersReference(trc, weights)
solver = osim.InverseKinematicsSolver(ik_model, mref, osim.SimTKArrayCoordinateReference(), math.inf)
solver.setAccuracy(1e-5)
frame_times = mref.getMarkerTable().getIndependentColumn()
t0 = time.perf_counter()
s.setTime(frame_times[0])
solver.assemble(s)
for t in frame_times:
    s.setTime(t)
    solver.track(s)
solve = time.perf_counter() - t0
print(f"OpenSim 4.6 InverseKinematicsSolver: {FRAMES} frames, {solver.getNumMarkersInUse()} markers: {solve:.3f} s")

tasks = "".join(f'<IKMarkerTask name="{n}"><apply>true</apply><weight>1</weight></IKMarkerTask>'
                for n in names)
setup = os.path.join(tmp, "bench_Setup_IK.xml")
with open(setup, "w") as f:
    f.write(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000"><InverseKinematicsTool name="bench">
<results_directory>{tmp}</results_directory><model_file>{model_file}</model_file>
<constraint_weight>Inf</constraint_weight><accuracy>1e-05</accuracy>
<IKTaskSet><objects>{tasks}</objects></IKTaskSet><marker_file>{trc}</marker_file>
<time_range>{frame_times[0]} {frame_times[-1]}</time_range>
<output_motion_file>{os.path.join(tmp, "bench_ik.mot")}</output_motion_file>
</InverseKinematicsTool></OpenSimDocument>""")
t0 = time.perf_counter()
osim.InverseKinematicsTool(setup).run()
print(f"OpenSim 4.6 InverseKinematicsTool.run: {time.perf_counter() - t0:.3f} s")
