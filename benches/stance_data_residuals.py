"""How far the measured stance is from a motion the model can perform: the pelvis residuals
(generalised forces on the six pelvis coordinates) of inverse dynamics of the trial's data,
OpenSim's InverseDynamicsTool beside `sprintsim id`, over the right stance of the 2018 stance
example (`examples/haralabidis2022_stance.toml`).

The data: the trial's IK (`study2_p02_s_01_lowIK.mot`, low-pass 20 Hz as the example) and the
plates' forces, centres of pressure and free moments (plates 4 and 1 on `calcn_r`, 5 and 2 on
`calcn_l`, as the example's `[grf]` prefixes), with the model's contact elements left out.
A motion and forces that are consistent with the model need no pelvis residuals.

    pip install opensim==4.6
    python3 benches/stance_data_residuals.py [path/to/sprintsim]
"""

import math
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "..", "shared", "data", "haralabidis2022_sprint")
MODEL = os.path.join(DATA, "sprinter_hamner37dof_contact.osim")
IK = os.path.join(DATA, "study2_p02_s_01_lowIK.mot")
GRF = os.path.join(DATA, "study2_p02_s_01_labelled_grf.mot")
PLATES = {"4": "calcn_r", "1": "calcn_r", "5": "calcn_l", "2": "calcn_l"}
# The example's window: right touchdown to take-off on plate 4 (its summary.json `window_s`).
WINDOW = (0.3416022018008698, 0.520938479801218)
PELVIS = ["pelvis_tilt_moment", "pelvis_list_moment", "pelvis_rotation_moment",
          "pelvis_tx_force", "pelvis_ty_force", "pelvis_tz_force"]


def write_loads(path):
    forces = "".join(f"""
    <ExternalForce name="plate{n}">
      <applied_to_body>{body}</applied_to_body>
      <force_expressed_in_body>ground</force_expressed_in_body>
      <point_expressed_in_body>ground</point_expressed_in_body>
      <force_identifier>{n}_ground_force_v</force_identifier>
      <point_identifier>{n}_ground_force_p</point_identifier>
      <torque_identifier>{n}_ground_torque_</torque_identifier>
      <data_source_name>grf</data_source_name>
    </ExternalForce>""" for n, body in PLATES.items())
    with open(path, "w") as f:
        f.write(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <ExternalLoads name="plates">
    <objects>{forces}
    </objects>
    <datafile>{os.path.abspath(GRF)}</datafile>
  </ExternalLoads>
</OpenSimDocument>
""")


def opensim_id(loads, out_dir):
    import opensim as osim
    model = osim.Model(MODEL)
    # OpenSim 4.6's forces_to_exclude does not remove the HuntCrossley contact elements.
    forces = model.updForceSet()
    for i in reversed(range(forces.getSize())):
        if forces.get(i).getConcreteClassName() == "HuntCrossleyForce":
            forces.remove(i)
    model.initSystem()
    tool = osim.InverseDynamicsTool()
    tool.setModel(model)
    tool.setCoordinatesFileName(IK)
    tool.setLowpassCutoffFrequency(20)
    tool.setExternalLoadsFileName(loads)
    tool.setStartTime(0.0)
    tool.setEndTime(1.0)
    excluded = osim.ArrayStr()
    excluded.append("Muscles")
    tool.setExcludedForces(excluded)
    tool.setResultsDir(out_dir)
    tool.setOutputGenForceFileName("opensim_id.sto")
    tool.run()
    return os.path.join(out_dir, "opensim_id.sto")


def sprintsim_id(binary, loads, out_dir):
    out = os.path.join(out_dir, "sprintsim_id.sto")
    subprocess.run([binary, "id", "--model", MODEL, "--coordinates", IK, "--lowpass-hz", "20",
                    "--external-loads", loads, "--exclude-forces", "All", "--time-range",
                    "0.0", "1.0", "--output", out, "--quiet"], check=True)
    return out


def window_table(path):
    lines = open(path).read().split("\n")
    end = next(k for k, line in enumerate(lines) if line.strip() == "endheader")
    labels = lines[end + 1].split("\t")
    rows = [list(map(float, line.split())) for line in lines[end + 2:] if line.strip()]
    rows = [r for r in rows if WINDOW[0] - 1e-9 <= r[0] <= WINDOW[1] + 1e-9]
    table = {}
    for name in PELVIS:
        k = labels.index(name)
        values = [r[k] for r in rows]
        table[name] = (max(abs(v) for v in values),
                       math.sqrt(sum(v * v for v in values) / len(values)))
    return table


def main():
    with tempfile.TemporaryDirectory() as tmp:
        loads = os.path.join(tmp, "loads.xml")
        write_loads(loads)
        tables = {"OpenSim": window_table(opensim_id(loads, tmp))}
        if len(sys.argv) > 1:
            tables["sprintsim"] = window_table(sprintsim_id(sys.argv[1], loads, tmp))
        print(f"pelvis residuals of the data over the right stance {WINDOW[0]:.3f}-{WINDOW[1]:.3f} s"
              " (peak, RMS; N or N·m)")
        for name in PELVIS:
            cells = "  ".join(f"{tool} {p:7.1f} {r:7.1f}" for tool, t in tables.items()
                              for p, r in [t[name]])
            print(f"{name:24s} {cells}")


if __name__ == "__main__":
    main()
