"""Reference for osim::c3d force plates: what an independent reader, ezc3d, computes.

Writes, with ezc3d itself, three small C3D files with one force plate each:
  type2.c3d  TYPE 2 (six channels Fx Fy Fz Mx My Mz in N and N.mm, AMTI-like, ORIGIN with
             x, y offsets), plate turned 90 deg about the vertical, plate z down;
  type3.c3d  TYPE 3 (Kistler, eight channels fx12 fx34 fy14 fy23 fz1 fz2 fz3 fz4, ORIGIN = the
             sensor offsets a, b and az0), listed in CHANNEL out of analog order;
  type4.c3d  TYPE 4 (six channels in V and a non-symmetric 6x6 CAL_MATRIX), plate turned
             12 deg about the vertical.
Each has two markers, 10 frames at 100 Hz and 3 analog samples per frame, an EMG channel
before the plate's channels, and non-trivial ANALOG:SCALE and GEN_SCALE. The signals encode a
stance-like wrench: the force on the subject G (vertical 260-1100 N, so the centre of pressure
is defined at every sample), its centre of pressure P on the plate surface and a free moment
tau about the vertical, in the lab frame.

Then reads each file back with ezc3d.c3d(path, extract_forceplat_data=True) and writes
NAME.json beside NAME.c3d with ezc3d's `platform[0]` results, verbatim, per analog sample:
  force               F, lab axes (unit_force, N): the signals rotated into the lab;
  moment              moment of F about the plate's surface centre, lab axes (unit_moment,
                      N.mm: ezc3d reports moments in force unit x POINT:UNITS);
  center_of_pressure  on the plate surface, lab frame (unit_position, mm: POINT:UNITS);
  free_moment         ezc3d's `Tz`, the free moment as a lab-axes vector (N.mm).
Before writing, each result is checked against the designed G, P and tau (so ezc3d reads the
file as it was meant) to 1 N, 0.001 mm and 4 N.mm: the file stores the signals as float32.

Run from this directory with ezc3d from PyPI (1.7.2 made the committed files):
    pip install ezc3d && python3 make_c3d_reference.py
"""
import json
import math

import ezc3d
import numpy as np

N_FRAMES = 10
SUBFRAMES = 3
POINT_RATE = 100.0
N = N_FRAMES * SUBFRAMES


def rot_z(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrench(k, centre, long_axis):
    """Designed force on the subject G (N), COP P (mm) and free moment tau (N.mm), lab frame:
    the COP runs 300 mm along the plate's long axis (heel to toe) with a sideways sway."""
    s = (k + 0.5) / N
    g = np.array([120.0 * math.cos(math.pi * s), 35.0 * math.sin(2 * math.pi * s),
                  260.0 + 840.0 * math.sin(math.pi * s)])
    p = centre + (-150.0 + 300.0 * s) * long_axis
    p = p + 15.0 * math.sin(3 * s) * np.cross([0.0, 0.0, 1.0], long_axis)
    tau = 4000.0 * math.sin(2 * math.pi * s)
    return g, p, tau


def plate_geometry(centre, lab_from_plate, half_x, half_y):
    """Corners in the C3D order (+x+y, -x+y, -x-y, +x-y quadrants of the plate), lab mm."""
    return [centre + lab_from_plate @ np.array([sx * half_x, sy * half_y, 0.0])
            for sx, sy in [(1, 1), (-1, 1), (-1, -1), (1, -1)]]


def plate_wrench(k, centre, lab_from_plate, origin):
    """Designed wrench as plate-axes force and moment about the sensor origin (N, N.mm)."""
    g, p, tau = wrench(k, centre, lab_from_plate[:, 1])
    f = lab_from_plate.T @ g
    d = lab_from_plate.T @ (p - centre)
    t = lab_from_plate.T @ np.array([0.0, 0.0, tau])
    m_surface = np.cross(d, f) + t
    # ORIGIN is the surface centre seen from the sensor origin (plate axes), so the moment
    # about the sensor is M_S + ORIGIN x F.
    m_sensor = m_surface + np.cross(origin, f)
    return f, m_sensor, (g, p, tau)


def build(name, plate_type, centre, lab_from_plate, half_x, half_y, origin):
    corners = plate_geometry(centre, lab_from_plate, half_x, half_y)
    designed = []
    signals = []
    cal = None
    if plate_type == 4:
        cal = np.array([
            [500.0, 3.0, -2.0, 0.0, 0.1, 0.0],
            [-4.0, 480.0, 1.5, 0.2, 0.0, -0.1],
            [2.0, -1.0, 1000.0, 0.0, 0.0, 0.3],
            [0.0, 50.0, 5.0, 90000.0, 120.0, 0.0],
            [-60.0, 0.0, 4.0, -80.0, 85000.0, 30.0],
            [3.0, -2.0, 0.0, 15.0, -25.0, 40000.0],
        ])
    # Type 3's ORIGIN holds the sensor offsets a, b and az0: the moment is moved by az0 only.
    transport = [0.0, 0.0, origin[2]] if plate_type == 3 else origin
    for k in range(N):
        f, m, design = plate_wrench(k, centre, lab_from_plate, np.array(transport))
        designed.append(design)
        if plate_type == 2:
            signals.append(np.concatenate([f, m]))
        elif plate_type == 4:
            signals.append(np.linalg.solve(cal, np.concatenate([f, m])))
        else:
            a, b = origin[0], origin[1]
            # Kistler moments are about the sensor plane's centre, az0 below the surface.
            mk = m
            # Invert fx12+fx34 = Fx, fy14+fy23 = Fy, sum fz = Fz, Mx = b(fz1+fz2-fz3-fz4),
            # My = a(-fz1+fz2+fz3-fz4), Mz = b(fx34-fx12) + a(fy14-fy23); split Mz evenly.
            fx12 = (f[0] - mk[2] / (2 * b)) / 2
            fx34 = (f[0] + mk[2] / (2 * b)) / 2
            fy14 = (f[1] + mk[2] / (2 * a)) / 2
            fy23 = (f[1] - mk[2] / (2 * a)) / 2
            bm, am = mk[0] / b, mk[1] / a
            fz = [(f[2] + bm - am) / 4, (f[2] + bm + am) / 4,
                  (f[2] - bm + am) / 4, (f[2] - bm - am) / 4]
            signals.append(np.array([fx12, fx34, fy14, fy23] + fz))
    signals = np.array(signals)  # (N, channels)
    n_ch = signals.shape[1]

    c3d = ezc3d.c3d()
    par = c3d["parameters"]
    par["POINT"]["RATE"]["value"] = np.array([POINT_RATE])
    par["POINT"]["UNITS"]["value"] = ["mm"]
    par["POINT"]["LABELS"]["value"] = ["HEEL", "TOE"]
    points = np.zeros((4, 2, N_FRAMES))
    for f in range(N_FRAMES):
        points[:3, 0, f] = centre + [0.0, -100.0 + f, 40.0]
        points[:3, 1, f] = centre + [0.0, 100.0 + f, 20.0]
    points[3] = 1.0
    c3d["data"]["points"] = points

    # Analog channel 1 is an EMG; the plate's channels follow. Type 3 lists them out of order.
    if plate_type == 3:
        order = [2, 3, 4, 5, 9, 8, 7, 6]  # 1-based analog channel of each plate signal
    else:
        order = list(range(2, 2 + n_ch))
    analogs = np.zeros((1, 1 + n_ch, N))
    analogs[0, 0, :] = 0.001 * np.sin(np.arange(N))
    for j, ch in enumerate(order):
        analogs[0, ch - 1, :] = signals[:, j]
    if plate_type == 2:
        units = ["V"] + ["N"] * 3 + ["Nmm"] * 3
    elif plate_type == 3:
        units = ["V"] + ["N"] * 8
    else:
        units = ["V"] * 7
    par["ANALOG"]["RATE"]["value"] = np.array([POINT_RATE * SUBFRAMES])
    par["ANALOG"]["LABELS"]["value"] = ["EMG"] + [f"FP{j + 1}" for j in range(n_ch)]
    par["ANALOG"]["UNITS"]["value"] = units
    # ezc3d stores raw = value / (SCALE * GEN_SCALE) as float32 and scales back when reading.
    par["ANALOG"]["SCALE"]["value"] = np.array([0.0012207] + [0.3 + 0.07 * j for j in range(n_ch)])
    par["ANALOG"]["GEN_SCALE"]["value"] = np.array([0.75])
    c3d["data"]["analogs"] = analogs

    fp = par["FORCE_PLATFORM"]
    fp["USED"]["value"] = np.array([1])
    fp["TYPE"]["value"] = np.array([plate_type])
    fp["CORNERS"]["value"] = np.array(corners).T.reshape(3, 4, 1)
    fp["ORIGIN"]["value"] = np.array(origin, dtype=float).reshape(3, 1)
    fp["CHANNEL"]["value"] = np.array(order).reshape(n_ch, 1)
    if cal is not None:
        # CAL_MATRIX(i, j, plate): ezc3d (and osim) read C[i][j] from the Fortran-ordered array.
        fp["CAL_MATRIX"]["value"] = cal.reshape(6, 6, 1)
    c3d.write(f"{name}.c3d")

    back = ezc3d.c3d(f"{name}.c3d", extract_forceplat_data=True)
    pf = back["data"]["platform"][0]
    assert pf["unit_force"] == "N" and pf["unit_moment"] == "Nmm" and pf["unit_position"] == "mm"
    assert pf["force"].shape == (3, N)
    for k, (g, p, tau) in enumerate(designed):
        assert np.allclose(pf["force"][:, k], g, atol=1e-3 * 1000), (name, k)
        assert np.allclose(pf["center_of_pressure"][:, k], p, atol=1e-3), (name, k)
        assert np.allclose(pf["Tz"][:, k], [0.0, 0.0, tau], atol=1e-3 * 4000), (name, k)
    out = {
        "generator": "make_c3d_reference.py",
        "ezc3d_version": ezc3d.__version__,
        "c3d": f"{name}.c3d",
        "plate_type": plate_type,
        "unit_force": pf["unit_force"],
        "unit_moment": pf["unit_moment"],
        "unit_position": pf["unit_position"],
        "corners": pf["corners"].T.tolist(),
        "origin": pf["origin"].tolist(),
        "force": pf["force"].T.tolist(),
        "moment": pf["moment"].T.tolist(),
        "center_of_pressure": pf["center_of_pressure"].T.tolist(),
        "free_moment": pf["Tz"].T.tolist(),
    }
    with open(f"{name}.json", "w") as fh:
        json.dump(out, fh, separators=(",", ":"))
        fh.write("\n")


# Plate x along lab +y, plate y along lab +x, plate z down (the existing synthetic test's plate).
TURNED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# Kistler: plate x = lab x, plate y = lab -y, plate z down.
KISTLER = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
build("type2", 2, np.array([1000.0, 500.0, 0.0]), TURNED, 200.0, 300.0, [3.2, -1.7, -40.0])
build("type3", 3, np.array([300.0, 1200.0, 0.0]), KISTLER, 200.0, 300.0, [120.0, 200.0, -48.0])
build("type4", 4, np.array([-250.0, 0.0, 0.0]), rot_z(12.0) @ TURNED, 232.0, 254.0,
      [0.5, -0.3, -38.1])
