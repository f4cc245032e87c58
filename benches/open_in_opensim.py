#!/usr/bin/env python3
"""Opens a sprintsim output folder with OpenSim itself (`pip install opensim==4.6`).

For every `*_solution.sto` (OpenSim Moco's trajectory layout) it loads a `MocoTrajectory`,
checks its counts against the header, exports its states and builds a `StatesTrajectory` of the
folder's model from them (every state column must name a state of the model). Every
`*_external_loads.xml` is added to that model and the model initialised (the bodies it names and
the columns of its data file must exist). Every other `.sto` and `.mot` is read as a
`TimeSeriesTable`. Prints one line per file and exits 1 if OpenSim rejects any.

    python3 benches/open_in_opensim.py OUTPUT_DIR [--model MODEL.osim]

The model is `--model`, else the folder's `*_calibrated.osim`, else its `sprinter.osim`.
"""

import argparse
import glob
import os
import sys

import opensim as osim


def header(path):
    values = {}
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line == "endheader":
                break
            if "=" in line:
                key, value = line.split("=", 1)
                values[key] = value
    return values


def find_model(folder, given):
    if given:
        return given
    for pattern in ("*_calibrated.osim", "sprinter.osim"):
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            return found[0]
    return None


def load_model(model_path, traj):
    """The model, its muscles made De Groote–Fregly 2016 muscles with implicit tendon compliance
    (Moco's `ModOpReplaceMusclesWithDeGrooteFregly2016`, the 2022 paper's muscle model) when the
    trajectory has tendon-force states."""
    model = osim.Model(model_path)
    if any(n.endswith("/normalized_tendon_force") for n in traj.getStateNames()):
        model.finalizeConnections()
        osim.DeGrooteFregly2016Muscle.replaceMuscles(model)
        muscles = model.updMuscles()
        for i in range(muscles.getSize()):
            m = osim.DeGrooteFregly2016Muscle.safeDownCast(muscles.get(i))
            m.set_ignore_tendon_compliance(False)
            m.set_tendon_compliance_dynamics_mode("implicit")
    model.initSystem()
    return model


def check_solution(path, model_path):
    traj = osim.MocoTrajectory(path)
    h = header(path)
    for key, count in (
        ("num_states", traj.getNumStates()),
        ("num_controls", traj.getNumControls()),
        ("num_parameters", traj.getNumParameters()),
    ):
        if key in h and int(h[key]) != count:
            raise RuntimeError(f"{key} = {h[key]} in the header, MocoTrajectory has {count}")
    text = f"MocoTrajectory: {traj.getNumTimes()} times, {traj.getNumStates()} states, " \
        f"{traj.getNumControls()} controls, {traj.getNumParameters()} parameters"
    if model_path:
        model = load_model(model_path, traj)
        states = osim.StatesTrajectory.createFromStatesTable(
            model, traj.exportToStatesTable(), False, True)
        text += f"; {states.getSize()} states of `{os.path.basename(model_path)}`"
    return text


def check_external_loads(path, model_path):
    if not model_path:
        return "skipped: no model in the folder"
    model = osim.Model(model_path)
    # The data file is named relative to the XML file's folder.
    here = os.getcwd()
    os.chdir(os.path.dirname(os.path.abspath(path)))
    try:
        loads = osim.ExternalLoads(os.path.basename(path), True)
        names = [loads.get(i).getName() for i in range(loads.getSize())]
        model.addModelComponent(loads)
        state = model.initSystem()
        model.realizeDynamics(state)
    finally:
        os.chdir(here)
    return f"ExternalLoads {names} on `{os.path.basename(model_path)}`, " \
        f"data `{loads.getDataFileName()}`, realised to dynamics"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder")
    parser.add_argument("--model")
    args = parser.parse_args()
    model_path = find_model(args.folder, args.model)
    failures = 0
    files = sorted(glob.glob(os.path.join(args.folder, "**", "*.*"), recursive=True))
    for path in files:
        name = os.path.relpath(path, args.folder)
        try:
            if path.endswith("_solution.sto"):
                what = check_solution(path, model_path)
            elif path.endswith("_external_loads.xml"):
                what = check_external_loads(path, model_path)
            elif path.endswith((".sto", ".mot")):
                table = osim.TimeSeriesTable(path)
                what = f"TimeSeriesTable: {table.getNumRows()} rows, {table.getNumColumns()} columns"
            else:
                continue
            print(f"ok    {name}: {what}")
        except Exception as e:  # OpenSim raises RuntimeError subclasses; report any.
            failures += 1
            print(f"FAIL  {name}: {e}")
    print(f"{failures} of the files OpenSim {osim.__version__} read were rejected")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
