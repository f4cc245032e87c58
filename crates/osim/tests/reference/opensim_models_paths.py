"""OpenSim 4.6 muscle-tendon lengths and moment arms of the five distributed models.

Models: ../shared/data/opensim_models/{RajagopalLaiUhlrich2023, wrist, SoccerKickingModel, leg39,
DynamicJumperModel}.osim (README there). Muscles: every muscle, except that of the two bilateral
full-body models (Rajagopal, jumper) only the right side's (`_r`), to keep the files small; the
left side's paths are mirror images read by the same code.

Poses, per model:
- seeded random poses (`MODELS`), every coordinate uniform inside its range (locked coordinates are
  unlocked in the state, so their values vary too); then every coordinate that a
  CoordinateCouplerConstraint makes dependent is set to the coupler's function of its
  independent coordinate, as OpenSim's assembly would (so the poses are on the constraint
  manifold);
- conditional-point poses: for each of up to `MAX_BOUNDS` (seeded sample) distinct
  (coordinate, range bound) of the muscles'
  ConditionalPathPoints that lies inside the coordinate's range, a random pose with that
  coordinate 0.5e-5 outside the bound (the point active only through `isActive`'s 1e-5
  widening) and one 2e-5 outside (inactive); dependents then follow as above (a conditional
  coordinate that is itself dependent is set freely, off the manifold);
- Rajagopal's random poses engage and disengage its WrapCylinders (the Rust test counts them).
Every value set is first rounded to 12 significant digits so the CSV holds exactly the state
OpenSim used.

Per pose and muscle: `<m>_length` (GeometryPath::getLength, m) and, for every coordinate c the
muscle crosses, `<m>_moment_arm_<c>` (Muscle::computeMomentArm: tension 1 with the tangent points
frozen, and through MomentArmSolver's coupling vector, i.e. along the coupler constraints) and
`<m>_fd_moment_arm_<c>` (−∂l/∂q_c by central differences of getLength with only q_c moved,
h = 1e-6, all other coordinates, dependents included, held). A muscle crosses c when either
exceeds 1e-9 at some pose. For a path with several PathWraps, `<m>_opensim_stale` (m) is the
largest distance, over that pose and its differenced neighbours, between a PathWrapPoint's cached
ground position (`getLocationInGround`) and its frame's transform of its local location: OpenSim
4.6's `PathWrapPoint::setLocation` does not invalidate `Point`'s ground cache, so where this is
non-zero the second wrap pass used stale tangent points and `getLength` is not the length of the
path it reports (the Rust test leaves those pairs out). Writes `opensim_models_paths/<model>.csv`
beside this script, one row per pose: `pose`, `kind` (0 random, 1 conditional point active by
the widening, 2 just inactive), `q:<coordinate>` for every coordinate, then the muscles' columns.

Run from anywhere:  python3 opensim_models_paths.py
"""
import csv
import os

import numpy as np
import opensim as osim

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "../../../../../shared/data/opensim_models")
OUT = os.path.join(HERE, "opensim_models_paths")
# Model: (right side only, random poses).
MODELS = {
    "RajagopalLaiUhlrich2023": (True, 10),
    "wrist": (False, 4),
    "SoccerKickingModel": (False, 10),
    "leg39": (False, 10),
    "DynamicJumperModel": (True, 6),
}
# Conditional-point bounds sampled per model (two poses each).
MAX_BOUNDS = 4
H = 1e-6
CROSSES = 1e-9


def r12(x):
    return float("%.12g" % x)


def couplers(model):
    out = []
    cs = model.getConstraintSet()
    for i in range(cs.getSize()):
        c = osim.CoordinateCouplerConstraint.safeDownCast(cs.get(i))
        if c is None or not c.get_isEnforced():
            continue
        ind = c.getIndependentCoordinateNames()
        out.append(([ind.get(k) for k in range(ind.getSize())], c.getDependentCoordinateName(),
                    c.getFunction()))
    return out


def follow_couplers(q, coupled, free=()):
    # Chains (a dependent of a dependent) settle within len(coupled) passes.
    for _ in range(len(coupled)):
        for ind, dep, f in coupled:
            if dep in free:
                continue
            x = osim.Vector(len(ind), 0.0)
            for k, n in enumerate(ind):
                x.set(k, q[n])
            q[dep] = r12(f.calcValue(x))


def set_pose(model, state, coords, names, q):
    for n in names:
        coords.get(n).setValue(state, q[n], False)
    model.realizePosition(state)


def lengths(model, state, muscles, mnames, stale):
    """getLength of every muscle; `stale[m]` is raised to the largest distance between a
    PathWrapPoint's cached ground position and its frame's transform of its local location."""
    out = []
    for m in mnames:
        gp = muscles.get(m).getGeometryPath()
        out.append(gp.getLength(state))
        if m not in stale:
            continue
        path = gp.getCurrentPath(state)
        for i in range(path.getSize()):
            p = osim.PathWrapPoint.safeDownCast(path.get(i))
            if p is None:
                continue
            cached = p.getLocationInGround(state)
            fresh = p.getParentFrame().getTransformInGround(state).shiftFrameStationToBase(
                p.getLocation(state))
            stale[m] = max(stale[m], max(abs(cached.get(k) - fresh.get(k)) for k in range(3)))
    return np.array(out)


def reference(stem, right_only, n_random, seed):
    model = osim.Model(os.path.join(DATA, stem + ".osim"))
    state = model.initSystem()
    coords = model.getCoordinateSet()
    names = [coords.get(i).getName() for i in range(coords.getSize())]
    for n in names:
        coords.get(n).setLocked(state, False)
    coupled = couplers(model)
    muscles = model.getMuscles()
    mnames = [muscles.get(i).getName() for i in range(muscles.getSize())]
    if right_only:
        mnames = [m for m in mnames if m.endswith("_r")]
    rng = np.random.default_rng(seed)

    def random_q():
        q = {}
        for n in names:
            c = coords.get(n)
            q[n] = r12(rng.uniform(c.getRangeMin(), c.getRangeMax()))
        return q

    poses = []
    for _ in range(n_random):
        q = random_q()
        follow_couplers(q, coupled)
        poses.append((0, q))
    bounds = set()
    for m in mnames:
        pps = muscles.get(m).getGeometryPath().getPathPointSet()
        for i in range(pps.getSize()):
            cp = osim.ConditionalPathPoint.safeDownCast(pps.get(i))
            if cp is None:
                continue
            c = cp.getCoordinate()
            for k, sign in ((0, -1.0), (1, 1.0)):
                b = cp.get_range(k)
                if c.getRangeMin() < b < c.getRangeMax():
                    bounds.add((c.getName(), b, sign))
    dependents = {dep for _, dep, _ in coupled}
    bounds = sorted(bounds)
    if len(bounds) > MAX_BOUNDS:
        bounds = [bounds[i] for i in sorted(rng.choice(len(bounds), MAX_BOUNDS, replace=False))]
    for n, b, sign in bounds:
        for kind, off in ((1, 0.5e-5), (2, 2e-5)):
            q = random_q()
            q[n] = r12(b + sign * off)
            follow_couplers(q, coupled, free={n} if n in dependents else ())
            poses.append((kind, q))

    multi_wrap = [m for m in mnames if muscles.get(m).getGeometryPath().getWrapSet().getSize() > 1]
    rows = []
    for kind, q in poses:
        stale = {m: 0.0 for m in multi_wrap}
        set_pose(model, state, coords, names, q)
        length = lengths(model, state, muscles, mnames, stale)
        ma = {m: {} for m in mnames}
        for n in names:
            c = coords.get(n)
            for m in mnames:
                ma[m][n] = muscles.get(m).computeMomentArm(state, c)
        fd = {m: {} for m in mnames}
        for n in names:
            qp, qm = dict(q), dict(q)
            qp[n] += H
            qm[n] -= H
            set_pose(model, state, coords, names, qp)
            lp = lengths(model, state, muscles, mnames, stale)
            set_pose(model, state, coords, names, qm)
            lm = lengths(model, state, muscles, mnames, stale)
            for j, m in enumerate(mnames):
                fd[m][n] = -(lp[j] - lm[j]) / (2 * H)
        rows.append(dict(kind=kind, q=q, length=dict(zip(mnames, length)), ma=ma, fd=fd,
                         stale=stale))

    crossed = {m: [n for n in names
                   if max(max(abs(r["ma"][m][n]), abs(r["fd"][m][n])) for r in rows) > CROSSES]
               for m in mnames}
    header = ["pose", "kind"] + ["q:" + n for n in names]
    for m in mnames:
        header.append(m + "_length")
        if m in multi_wrap:
            header.append(m + "_opensim_stale")
        for n in crossed[m]:
            header += [f"{m}_moment_arm_{n}", f"{m}_fd_moment_arm_{n}"]
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, stem + ".csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for k, r in enumerate(rows):
            row = [str(k), str(r["kind"])] + [repr(r["q"][n]) for n in names]
            for m in mnames:
                row.append("%.12g" % r["length"][m])
                if m in multi_wrap:
                    row.append("%.3g" % r["stale"][m])
                for n in crossed[m]:
                    row += ["%.10g" % r["ma"][m][n], "%.10g" % r["fd"][m][n]]
            w.writerow(row)
    print(stem, len(rows), "poses", len(mnames), "muscles", len(header), "columns")


def main():
    for seed, (stem, (right_only, n_random)) in enumerate(MODELS.items()):
        reference(stem, right_only, n_random, 20 + seed)


if __name__ == "__main__":
    main()
