#!/usr/bin/env python3
"""Side-by-side benchmark: OpenSim Moco's 2D walking tracking example vs sprintsim.

Moco's problem is `gaitTracking()` of `example2DWalking.cpp` (opensim-core
`OpenSim/Examples/Moco/example2DWalking/`), transcribed here line by line, with only the
transcription scheme changed (Moco's default Hermite-Simpson is not in sprintsim; this script
runs trapezoidal and legendre-gauss-radau-3, the two schemes both tools have).

sprintsim runs `sprintsim track examples/moco_2d_walking.toml --output DIR` (same problem).

Both solutions are then scored by the same OpenSim code: RMS of every tracked state against
Moco's own reference splines (GCV splines of the 6 Hz filtered coordinates, and their
derivatives for the speeds) at each solution's time points, and RMS of the model's contact
forces (OpenSim's `createExternalLoadsTableForGait`) against the GCV spline of referenceGRF.sto
(fore-aft x and vertical y per foot, the components MocoContactTrackingGoal tracks).

Usage:
  python3 benches/moco_2d_walking.py [--schemes trapezoidal,legendre-gauss-radau-3]
        [--sprintsim PATH] [--skip-moco] [--skip-sprintsim] [--out DIR]
  python3 benches/moco_2d_walking.py --score FILE.sto   (score one solution only)

Prints wall time, iteration count, objective and tracking errors of each run, and writes
`bench_summary.json` in the output directory.
"""

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
DATA = os.path.normpath(os.path.join(REPO, "..", "shared", "data", "moco_2d_walking"))
DATA_FILES = ["2D_gait.osim", "referenceCoordinates.sto", "referenceGRF.sto", "referenceGRF.xml"]
# gaitTracking() sets 0.47008941, but OpenSim 4.6's TabOpLowPassFilter resamples the (non-uniform
# by ~1e-9) table to a uniform grid ending at 0.47008934, and MocoTrack then rejects the later
# final time; 0.47 s is the value the data README's timing used.
FINAL_TIME = 0.47


def moco_gait_tracking(workdir, scheme):
    """gaitTracking() of example2DWalking.cpp with the given transcription scheme."""
    import opensim as osim

    pi = math.pi
    cwd = os.getcwd()
    os.chdir(workdir)
    try:
        track = osim.MocoTrack()
        track.setName("gaitTracking")
        modelprocessor = osim.ModelProcessor("2D_gait.osim")
        track.setModel(modelprocessor)
        reference = osim.TableProcessor("referenceCoordinates.sto")
        reference.append(osim.TabOpLowPassFilter(6))
        track.setStatesReference(reference)
        track.set_states_global_tracking_weight(1.0)
        track.set_allow_unused_references(True)
        track.set_track_reference_position_derivatives(True)
        track.set_apply_tracked_states_to_guess(True)
        track.set_initial_time(0.0)
        track.set_final_time(FINAL_TIME)
        study = track.initialize()
        problem = study.updProblem()

        symmetry = osim.MocoPeriodicityGoal("symmetryGoal")
        problem.addGoal(symmetry)
        model = modelprocessor.process()
        model.initSystem()
        coords = model.getCoordinateSet()
        for i in range(coords.getSize()):
            coord = coords.get(i)
            name = coord.getName()
            names = coord.getStateVariableNames()
            for k in range(2):
                sv = names.get(k)
                if name.endswith("_r"):
                    symmetry.addStatePair(osim.MocoPeriodicityGoalPair(sv, sv.replace("_r", "_l")))
                elif name.endswith("_l"):
                    symmetry.addStatePair(osim.MocoPeriodicityGoalPair(sv, sv.replace("_l", "_r")))
                elif not name.endswith("_tx"):
                    symmetry.addStatePair(osim.MocoPeriodicityGoalPair(sv, sv))
        symmetry.addStatePair(osim.MocoPeriodicityGoalPair("/jointset/groundPelvis/pelvis_tx/speed"))
        symmetry.addControlPair(osim.MocoPeriodicityGoalPair("/lumbarAct"))
        # getComponentList<Muscle>(): this model keeps its muscles in <components>, so
        # model.getMuscles() (the ForceSet's) is empty.
        for comp in model.getComponentsList():
            m = osim.Muscle.safeDownCast(comp)
            if m is None:
                continue
            sv = m.getStateVariableNames().get(0)
            if m.getName().endswith("_r"):
                symmetry.addStatePair(osim.MocoPeriodicityGoalPair(sv, sv.replace("_r", "_l")))
            elif m.getName().endswith("_l"):
                symmetry.addStatePair(osim.MocoPeriodicityGoalPair(sv, sv.replace("_l", "_r")))

        effort = osim.MocoControlGoal.safeDownCast(problem.updGoal("control_effort"))
        effort.setWeight(10.0)

        contact = osim.MocoContactTrackingGoal("contact", 1.0)
        contact.setExternalLoadsFile("referenceGRF.xml")
        right = osim.StdVectorString()
        right.append("contactHeel_r")
        right.append("contactFront_r")
        left = osim.StdVectorString()
        left.append("contactHeel_l")
        left.append("contactFront_l")
        contact.addContactGroup(right, "Right_GRF")
        contact.addContactGroup(left, "Left_GRF")
        contact.setProjection("plane")
        contact.setProjectionVector(osim.Vec3(0, 0, 1))
        problem.addGoal(contact)

        problem.setStateInfo("/jointset/groundPelvis/pelvis_tilt/value", [-20 * pi / 180, -10 * pi / 180])
        problem.setStateInfo("/jointset/groundPelvis/pelvis_tx/value", [0, 1])
        problem.setStateInfo("/jointset/groundPelvis/pelvis_ty/value", [0.75, 1.25])
        for side in "lr":
            problem.setStateInfo(f"/jointset/hip_{side}/hip_flexion_{side}/value",
                                 [-10 * pi / 180, 60 * pi / 180])
            problem.setStateInfo(f"/jointset/knee_{side}/knee_angle_{side}/value", [-50 * pi / 180, 0])
            problem.setStateInfo(f"/jointset/ankle_{side}/ankle_angle_{side}/value",
                                 [-15 * pi / 180, 25 * pi / 180])
        problem.setStateInfo("/jointset/lumbar/lumbar/value", [0, 20 * pi / 180])

        solver = osim.MocoCasADiSolver.safeDownCast(study.updSolver())
        solver.set_num_mesh_intervals(50)
        solver.set_verbosity(2)
        solver.set_optim_solver("ipopt")
        solver.set_optim_convergence_tolerance(1e-4)
        solver.set_optim_constraint_tolerance(1e-4)
        solver.set_optim_max_iterations(1000)
        solver.set_transcription_scheme(scheme)
        study.printToXML(f"gaitTracking_{scheme}.omoco")

        start = time.perf_counter()
        solution = study.solve()
        wall = time.perf_counter() - start
        sealed = solution.isSealed()
        solution.unseal()
        out = f"moco_{scheme}_solution.sto"
        solution.write(out)
        terms = {}
        for k in range(solution.getNumObjectiveTerms()):
            terms[solution.getObjectiveTermNames()[k]] = solution.getObjectiveTermByIndex(k)
        return {
            "tool": "moco",
            "scheme": scheme,
            "success": bool(solution.success()) and not sealed,
            "status": solution.getStatus(),
            "iterations": solution.getNumIterations(),
            "wall_time_s": wall,
            "solver_duration_s": solution.getSolverDuration(),
            "objective": solution.getObjective(),
            "objective_terms": terms,
            "solution": os.path.join(workdir, out),
        }
    finally:
        os.chdir(cwd)


def score(solution_sto, workdir):
    """Tracking errors of a solution .sto, computed by OpenSim against Moco's references."""
    import numpy as np
    import opensim as osim

    cwd = os.getcwd()
    os.chdir(workdir)
    try:
        model = osim.Model("2D_gait.osim")
        model.initSystem()
        traj = osim.MocoTrajectory(solution_sto)
        times = np.array(traj.getTimeMat())

        ref = osim.TableProcessor("referenceCoordinates.sto")
        ref.append(osim.TabOpLowPassFilter(6))
        ref_table = ref.process(model)
        splines = osim.GCVSplineSet(ref_table)
        state_rms = {}
        labels = ref_table.getColumnLabels()
        for k in range(len(labels)):
            value = labels[k]
            spline = splines.get(value)
            speed = value.replace("/value", "/speed")
            for name, deriv in ((value, False), (speed, True)):
                sim = np.array(traj.getStateMat(name)).ravel()
                refv = np.array([
                    spline.calcDerivative(osim.StdVectorInt([0]), osim.Vector(1, t)) if deriv
                    else spline.calcValue(osim.Vector(1, t)) for t in times])
                state_rms[name] = float(np.sqrt(np.mean((sim - refv) ** 2)))

        grf_ref = osim.TimeSeriesTable("referenceGRF.sto")
        grf_splines = osim.GCVSplineSet(grf_ref)
        contact_r = osim.StdVectorString()
        contact_r.append("contactHeel_r")
        contact_r.append("contactFront_r")
        contact_l = osim.StdVectorString()
        contact_l.append("contactHeel_l")
        contact_l.append("contactFront_l")
        grf = osim.createExternalLoadsTableForGait(model, traj, contact_r, contact_l)
        grf_rms = {}
        sq = []
        for col in ["ground_force_r_vx", "ground_force_r_vy", "ground_force_l_vx", "ground_force_l_vy"]:
            sim = np.array(grf.getDependentColumn(col).to_numpy())
            t_grf = np.array(grf.getIndependentColumn())
            refv = np.array([grf_splines.get(col).calcValue(osim.Vector(1, t)) for t in t_grf])
            err = sim - refv
            grf_rms[col] = float(np.sqrt(np.mean(err ** 2)))
            sq.append(err ** 2)
        coord_values = [v for k, v in state_rms.items() if k.endswith("/value")]
        return {
            "state_rms": state_rms,
            "coordinate_value_rms_mean": float(np.mean(coord_values)),
            "grf_rms_n": grf_rms,
            "grf_rms_total_n": float(np.sqrt(np.mean(np.concatenate(sq)))),
        }
    finally:
        os.chdir(cwd)


def run_sprintsim(binary, toml, outdir, scheme):
    """Runs sprintsim on the example with the scheme overridden; returns its summary."""
    run_dir = os.path.join(outdir, f"sprintsim_{scheme}")
    os.makedirs(run_dir, exist_ok=True)
    with open(toml) as f:
        text = f.read()
    base = os.path.dirname(os.path.abspath(toml))
    lines = []
    for line in text.splitlines():
        if line.strip().startswith("transcription"):
            line = f'transcription = "{scheme}"'
        lines.append(line)
    local_toml = os.path.join(base, f".bench_{scheme}_{os.getpid()}.toml")
    with open(local_toml, "w") as f:
        f.write("\n".join(lines) + "\n")
    try:
        start = time.perf_counter()
        proc = subprocess.run([binary, "track", local_toml, "--output", run_dir, "--quiet"])
        wall = time.perf_counter() - start
    finally:
        os.remove(local_toml)
    summary_path = os.path.join(run_dir, "summary.json")
    if not os.path.exists(summary_path):
        return {"tool": "sprintsim", "scheme": scheme, "success": False, "exit_code": proc.returncode,
                "wall_time_s": wall}
    with open(summary_path) as f:
        summary = json.load(f)
    return {
        "tool": "sprintsim",
        "scheme": scheme,
        "success": summary.get("status") == "Solved",
        "status": summary.get("status"),
        "exit_code": proc.returncode,
        "iterations": summary.get("iterations"),
        "wall_time_s": wall,
        "solver_duration_s": summary.get("wall_time_s"),
        "objective": summary.get("objective"),
        "objective_terms": summary.get("objective_terms"),
        "max_constraint_violation": summary.get("max_constraint_violation"),
        "solution": os.path.join(run_dir, "moco_2d_walking_solution.sto"),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--schemes", default="trapezoidal,legendre-gauss-radau-3")
    ap.add_argument("--sprintsim", default=os.path.join(REPO, "target", "release", "sprintsim"))
    ap.add_argument("--toml", default=os.path.join(REPO, "examples", "moco_2d_walking.toml"))
    ap.add_argument("--out", default=os.path.join(REPO, "target", "bench_moco_2d"))
    ap.add_argument("--skip-moco", action="store_true")
    ap.add_argument("--skip-sprintsim", action="store_true")
    ap.add_argument("--score", metavar="STO", help="only score this solution file")
    args = ap.parse_args()

    os.makedirs(args.out, exist_ok=True)
    workdir = os.path.join(args.out, "moco_work")
    os.makedirs(workdir, exist_ok=True)
    for name in DATA_FILES:
        shutil.copy(os.path.join(DATA, name), workdir)
    if args.score:
        print(json.dumps(score(os.path.abspath(args.score), workdir), indent=2))
        return 0

    runs = []
    for scheme in args.schemes.split(","):
        if not args.skip_sprintsim:
            if not os.path.exists(args.sprintsim):
                print(f"sprintsim binary `{args.sprintsim}` not found (cargo build --release)", file=sys.stderr)
                return 2
            runs.append(run_sprintsim(args.sprintsim, args.toml, args.out, scheme))
        if not args.skip_moco:
            try:
                import opensim  # noqa: F401
            except ImportError:
                print("opensim is not importable (pip install opensim==4.6): Moco skipped", file=sys.stderr)
            else:
                runs.append(moco_gait_tracking(workdir, scheme))
    for run in runs:
        if run.get("solution") and os.path.exists(run["solution"]):
            try:
                run["tracking"] = score(run["solution"], workdir)
            except Exception as e:  # scoring needs opensim; report and continue
                run["tracking_error"] = str(e)

    print(f"{'tool':<10} {'scheme':<24} {'status':<10} {'iter':>5} {'wall [s]':>9} {'objective':>10} "
          f"{'q RMS mean':>11} {'GRF RMS [N]':>12}")
    for r in runs:
        tr = r.get("tracking", {})
        print(f"{r['tool']:<10} {r['scheme']:<24} {str(r.get('success')):<10} {r.get('iterations') or 0:>5} "
              f"{r['wall_time_s']:>9.2f} {r.get('objective') or float('nan'):>10.5f} "
              f"{tr.get('coordinate_value_rms_mean', float('nan')):>11.5f} "
              f"{tr.get('grf_rms_total_n', float('nan')):>12.3f}")
    for scheme in args.schemes.split(","):
        s = [r for r in runs if r["scheme"] == scheme and r["tool"] == "sprintsim"]
        m = [r for r in runs if r["scheme"] == scheme and r["tool"] == "moco"]
        if s and m:
            print(f"{scheme}: Moco / sprintsim wall time = {m[0]['wall_time_s'] / s[0]['wall_time_s']:.1f}x")
    with open(os.path.join(args.out, "bench_summary.json"), "w") as f:
        json.dump(runs, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
