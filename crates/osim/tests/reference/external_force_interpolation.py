"""Reference for osim::external_loads: how OpenSim 4.6's ExternalForce interpolates its data.

Builds a small, non-uniformly sampled GRF table (7 rows), attaches it to calcn_r of the
gait10dof18musc model as an ExternalForce, and records getForceAtTime / getPointAtTime /
getTorqueAtTime at sample, intermediate and two out-of-range times. Output: external_force_interpolation.csv
(columns: time, fx, fy, fz, px, py, pz, tx, ty, tz). Run from this directory:
    python3 external_force_interpolation.py
"""
import math
import opensim as osim

MODEL = "../../../../../shared/data/gait10dof18musc_walking/subject01.osim"
times = [0.0, 0.013, 0.030, 0.041, 0.062, 0.070, 0.095]
labels = ["ground_force_vx", "ground_force_vy", "ground_force_vz",
          "ground_force_px", "ground_force_py", "ground_force_pz",
          "ground_torque_x", "ground_torque_y", "ground_torque_z"]


def row(t):
    return [100 * math.sin(40 * t), 700 + 300 * math.cos(25 * t), 20 * t,
            0.3 + 2 * t, 0.0, 0.1 - t * t, 0.0, 5 * math.sin(60 * t), 0.0]


with open("external_force_input.mot", "w") as f:
    f.write("grf\nversion=1\nnRows=%d\nnColumns=%d\ninDegrees=no\nendheader\n" % (len(times), len(labels) + 1))
    f.write("time\t" + "\t".join(labels) + "\n")
    for t in times:
        f.write("\t".join(repr(v) for v in [t] + row(t)) + "\n")

model = osim.Model(MODEL)
storage = osim.Storage("external_force_input.mot")
ef = osim.ExternalForce(storage, "ground_force_v", "ground_force_p", "ground_torque_",
                        "calcn_r", "ground", "ground")
ef.setName("right")
model.addForce(ef)
model.initSystem()
queries = sorted(set(times + [-0.01, 0.105, 0.005, 0.02, 0.0355, 0.05, 0.066, 0.08, 0.09]))
with open("external_force_interpolation.csv", "w") as f:
    f.write("time,fx,fy,fz,px,py,pz,tx,ty,tz\n")
    for t in queries:
        F = ef.getForceAtTime(t)
        P = ef.getPointAtTime(t)
        T = ef.getTorqueAtTime(t)
        vals = [t] + [F.get(i) for i in range(3)] + [P.get(i) for i in range(3)] + [T.get(i) for i in range(3)]
        f.write(",".join(repr(v) for v in vals) + "\n")
