"""Real toolpaths end to end (issue 20, item 6): points/s, memory, time against toppra.

Each file of ``tests/data/toolpaths`` (sources and licences in its
``SOURCES.md``) is read (:func:`~mk3s_control.io.toolpath.load_toolpath`,
arcs at a chord error of ``rho / 10``), flattened to the plane z = 0.2 m
(the files' Z moves are retracts and plunges, which flattening makes
duplicates; a helix becomes its circle), scaled so that its larger side is
``--size`` metres (default 0.12) and centred at (0.35, 0, 0.2) m, inside
the reach of :mod:`mk3s_control.models.kinematics`; then preprocessed
(duplicates and short straight runs merged, :func:`~mk3s_control.io.toolpath.preprocess`).
Reversals are kept: the planner comes to rest there (stop points).
``--max-points N`` keeps the first ``N`` points.

``--synthetic N`` runs, instead of the files, a dense synthetic path of
``N`` points (:func:`dense_test_path`: a rose curve traced round and round
with letter-like out-and-back strokes and teeth, segments 0.1-2 mm, corners
of 1-90 degrees and reversals, 0.12 m across, centred at (0.35, 0, 0.2) m),
which measures the issue's "20,000 points in at most 60 s and 4 GB"; and a
last row ``refuse 100000``: a 100,000-point synthetic path with the default
limits, refused before any work (the time from the configuration to the
refusal, and its one-line message).

Each file then runs in a fresh process (so that its peak memory is its own):
``run_experiment`` with the default configuration (closed-loop check
"auto", the model inverse), timed.  Printed per file:

* ``points``: of the objective path; ``stops``: its stop points (the
  planner's rests, :attr:`~mk3s_control.closedloop.metrics.Metrics.stop_point_count`);
  ``plan/s``, ``sim/s``: time of
  planning (with its closed-loop check and re-plans) and the rest
  (simulation and metrics); ``pts/s`` points over the whole time, ``cpu/s``
  over its CPU time (the machine may be shared: compare these);
* ``peak MB``: the process's peak resident memory (``ru_maxrss``) after the
  run, before toppra's solve (imports and the warm-up included, about 240 MB);
* ``motion``: the closed-loop run's motion time [s];
* ``/toppra``: the planner alone at the true limits (``build_proposed_plan``)
  over toppra's optimum on the same geometry and limits (``2 T(2N) - T(N)``,
  N = 16 grid intervals per piece; ``--no-toppra`` skips it);
* ``miss mm``: the largest distance from a point of the path to the
  sampled planned path (nearest sample at 1 ms: at most ``v t_s / 2``
  = 0.075 mm above the distance to the continuous path);
* ``(5)-(7)``: "yes" when the run kept its promises
  (:func:`~mk3s_control.closedloop.promises.promise_violations` is empty),
  else what broke; a run that fails prints its one-line error.

    python benchmarks/bench_toolpaths.py                  # every file
    python benchmarks/bench_toolpaths.py --max-points 500 tests/data/toolpaths/jsdc-laser.gcode
    python benchmarks/bench_toolpaths.py --synthetic 20000 --no-toppra  # toppra alone: over 20 min
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import resource
import sys
import time
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "toolpaths"
CENTRE = np.array([0.35, 0.0, 0.2])
RHO = 1e-3


def prepare(path: Path, size: float, max_points: int | None) -> np.ndarray:
    """Read, flatten, place and preprocess one file; return its points."""
    from mk3s_control.io.toolpath import load_toolpath, preprocess

    raw = np.array(load_toolpath(path, tolerance=RHO, preprocess_path=False).points)
    raw[:, 2] = 0.0
    lo, hi = raw.min(axis=0), raw.max(axis=0)
    scale = size / float(max(hi[:2] - lo[:2]))
    placed = (raw - (lo + hi) / 2) * scale + CENTRE
    pts, _, _ = preprocess(placed, RHO)
    if max_points is not None:
        pts = pts[:max_points]
    return pts


#: The synthetic path's rose curve ``r = A cos(3 phi)``, ``A`` [m] (0.12 m across).
_ROSE = 0.06


def dense_test_path(n: int, seed: int = 0, size: float = 0.12) -> np.ndarray:
    """A dense synthetic toolpath of ``n`` points, shape (n, 3) [m].

    A three-petal rose curve ``r = (size / 2) cos(3 phi)`` in the plane z = 0.2 m, centred
    at (0.35, 0, 0.2) m, traced round and round (each round turned by 7 degrees) at steps
    of 0.1-2 mm (turns of about 1-10 degrees between them); every 40-200 points a
    letter-like stroke out and back (3-10 mm at 20-90 degrees from the curve, a reversal
    at its tip) or a tooth (out 1-4 mm and back to the curve at 30-90 degree corners).
    Reproducible from ``seed``.
    """
    rng = np.random.default_rng(seed)
    amp = size / 2
    pts: list[np.ndarray] = []
    phi, turn = 0.0, 0.0
    next_feature = int(rng.integers(40, 200))

    def rose(p):
        r = amp * np.cos(3 * p)
        return CENTRE + np.array([r * math.cos(p + turn), r * math.sin(p + turn), 0.0])

    while len(pts) < n:
        here = rose(phi)
        pts.append(here)
        if len(pts) >= next_feature:
            next_feature = len(pts) + int(rng.integers(40, 200))
            ahead = rose(phi + 1e-4) - here
            ahead /= np.linalg.norm(ahead)
            side = np.cross(ahead, (0.0, 0.0, 1.0)) * rng.choice([-1.0, 1.0])
            a = math.radians(rng.uniform(20.0, 90.0))
            d = math.cos(a) * ahead + math.sin(a) * side
            if rng.random() < 0.5:  # a letter's stroke: out in 1-2 mm steps, straight back
                k = int(rng.integers(3, 8))
                steps = np.cumsum(rng.uniform(1e-3, 2e-3, k))
                out = [here + d * s for s in steps]
                pts += out + out[-2::-1] + [here + d * 1e-4]
            else:  # a tooth: out, across, back to the curve
                h = rng.uniform(1e-3, 4e-3)
                pts += [here + d * h, here + d * h + ahead * h]
        # the next point on the curve, 0.1-2 mm on (the curve's speed |dx/dphi| >= amp)
        speed = float(np.linalg.norm(rose(phi + 1e-6) - here)) / 1e-6
        step = rng.uniform(1e-4, 2e-3)
        phi += step / max(speed, 0.3 * amp)
        if phi >= math.pi:  # one round of the rose: turn it a little and trace it again
            phi -= math.pi
            turn += math.radians(7.0)
    return np.array(pts[:n])


def _toppra_ratio(pts: np.ndarray) -> float:
    from mk3s_control import RobotParams
    from mk3s_control.optimal import time_optimal
    from mk3s_control.planner import ObjectivePath, PlannerParams, build_proposed_plan

    path, robot, planner = ObjectivePath(pts), RobotParams(), PlannerParams()
    plan = build_proposed_plan(path, robot, planner)
    n = 16 * len(plan.pieces)
    t1 = time_optimal(path, robot, planner, gridpoints=n, plan=plan).duration
    t2 = time_optimal(path, robot, planner, gridpoints=2 * n, plan=plan).duration
    return plan.duration / (2 * t2 - t1)


def _vertex_miss(pts: np.ndarray, x: np.ndarray) -> float:
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(x).query(pts)
    return float(dist.max())


def _run(pts: np.ndarray, toppra: bool, queue) -> None:
    """Run one path in this (child) process and put its row on the queue."""
    try:
        import mk3s_control as mk
        from mk3s_control.closedloop import experiment
        from mk3s_control.closedloop.promises import promise_violations

        mk.plan_experiment()  # warm up: sympy's Jacobian, the L1 norms
        cfg = mk.Config(points=[tuple(p) for p in pts.tolist()])
        cfg = cfg.replace_key("simulation.max_samples", max(2_000_000, 5000 * len(pts)))
        # run_experiment, with its planning (plan_experiment) timed apart
        planned = {}
        original = experiment.plan_experiment

        def timed_plan(*a, **k):
            t = time.perf_counter()
            out = original(*a, **k)
            planned["time"] = time.perf_counter() - t
            return out

        experiment.plan_experiment = timed_plan
        t0, c0 = time.perf_counter(), time.process_time()
        result = experiment.run_experiment(cfg)
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
        plan = result.plan
        broken = promise_violations(result)
        row = {
            "plan": planned["time"],
            "sim": total - planned["time"],
            "cpu": cpu,
            "motion": plan.trajectory.duration,
            "stops": result.metrics.stop_point_count,
            "miss": _vertex_miss(np.asarray(plan.path.points), np.asarray(plan.trajectory.x)),
            "ok": "yes" if not broken else "; ".join(broken),
        }
        row["peak_mb"] = _peak_mb()  # the run's, before toppra's
        row["ratio"] = _toppra_ratio(pts) if toppra else float("nan")
    except Exception as exc:  # a refused file prints its one-line error
        row = {"error": f"{type(exc).__name__}: {exc}", "peak_mb": _peak_mb()}
    queue.put(row)


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3


def _refuse(pts: np.ndarray, queue) -> None:
    """Configure ``pts`` with the default limits, run it, and time its refusal (a child)."""
    import mk3s_control as mk
    from mk3s_control.closedloop.experiment import run_experiment
    from mk3s_control.exceptions import LimitError

    t0 = time.perf_counter()
    try:
        run_experiment(mk.Config(points=[tuple(p) for p in pts.tolist()]))
    except LimitError as exc:
        row = {"refused": time.perf_counter() - t0, "message": f"LimitError: {exc}"}
    else:
        row = {"error": "ran: not refused"}
    row["peak_mb"] = _peak_mb()
    queue.put(row)


def _child(ctx, target, *args) -> dict:
    queue = ctx.Queue()
    proc = ctx.Process(target=target, args=(*args, queue))
    proc.start()
    row = queue.get()
    proc.join()
    return row


#: Points of the path that the last row of ``--synthetic`` shows refused before any work.
REFUSED_POINTS = 100_000


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--max-points", type=int)
    ap.add_argument("--size", type=float, default=0.12)
    ap.add_argument("--no-toppra", action="store_true")
    ap.add_argument("--synthetic", type=int, metavar="N", help="a dense path of N points")
    args = ap.parse_args(argv)
    if args.synthetic is not None:
        paths = [(f"synthetic {args.synthetic}", dense_test_path(args.synthetic, size=args.size))]
    else:
        files = args.files or sorted(p for p in DATA.iterdir() if p.suffix != ".md")
        paths = [(f.name, prepare(f, args.size, args.max_points)) for f in files]
    ctx = mp.get_context("spawn")
    head = (
        f"{'file':<34} {'points':>6} {'stops':>5} {'plan s':>7} {'sim s':>6} {'pts/s':>6} "
        f"{'cpu/s':>6} {'peak MB':>7} {'motion s':>8} {'/toppra':>7} {'miss mm':>7}  (5)-(7)"
    )
    print(head)
    print("-" * len(head))
    for label, pts in paths:
        row = _child(ctx, _run, pts, not args.no_toppra)
        name = label if len(label) <= 34 else label[:31] + "..."
        if "error" in row:
            print(f"{name:<34} {len(pts):>6} {'':>5}  {row['error']}", flush=True)
            continue
        total = row["plan"] + row["sim"]
        print(
            f"{name:<34} {len(pts):>6} {row['stops']:>5} {row['plan']:>7.1f} {row['sim']:>6.1f} "
            f"{len(pts) / total:>6.1f} {len(pts) / row['cpu']:>6.1f} {row['peak_mb']:>7.0f} "
            f"{row['motion']:>8.2f} {row['ratio']:>7.4f} {1e3 * row['miss']:>7.3f}  {row['ok']}",
            flush=True,
        )
    if args.synthetic is not None:
        row = _child(ctx, _refuse, dense_test_path(REFUSED_POINTS, size=args.size))
        name = f"refuse {REFUSED_POINTS}"
        if "error" in row:
            print(f"{name:<34} {REFUSED_POINTS:>6} {'':>5}  {row['error']}", flush=True)
        else:
            print(
                f"{name:<34} {REFUSED_POINTS:>6} {'':>5} refused in {row['refused']:.2f} s, peak "
                f"{row['peak_mb']:.0f} MB: {row['message']}",
                flush=True,
            )


if __name__ == "__main__":
    main(sys.argv[1:])
