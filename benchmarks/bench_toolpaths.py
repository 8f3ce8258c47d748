"""Real toolpaths end to end (issue 20, item 6): points/s, memory, time against toppra.

Each file of ``tests/data/toolpaths`` (sources and licences in its
``SOURCES.md``) is read (:func:`~mk3s_control.io.toolpath.load_toolpath`,
arcs at a chord error of ``rho / 10``), flattened to the plane z = 0.2 m
(the files' Z moves are retracts and plunges, which flattening makes
duplicates; a helix becomes its circle), scaled so that its larger side is
``--size`` metres (default 0.12) and centred at (0.35, 0, 0.2) m, inside
the reach of :mod:`mk3s_control.models.kinematics`; then preprocessed
(duplicates and short straight runs merged, :func:`~mk3s_control.io.toolpath.preprocess`).
Until the planner keeps reversals (issue 20 item 3), interior points where
the path turns back (``beta < 1e-9`` rad, which the planner refuses) are
dropped and counted (``rev``).  ``--max-points N`` keeps the first ``N``
points.

Each file then runs in a fresh process (so that its peak memory is its own):
``run_experiment`` with the default configuration (closed-loop check
"auto", the model inverse), timed.  Printed per file:

* ``points``: of the objective path; ``plan/s``, ``sim/s``: time of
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
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import sys
import time
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "toolpaths"
CENTRE = np.array([0.35, 0.0, 0.2])
RHO = 1e-3


def _drop_reversals(pts: np.ndarray) -> tuple[np.ndarray, int]:
    """Drop interior points where the path turns back (beta < 1e-9 rad), repeatedly."""
    from mk3s_control.planner.geometry import angle_at

    out = [pts[0]]
    dropped = 0
    for k in range(1, len(pts) - 1):
        a, b, c = out[-1], pts[k], pts[k + 1]
        if np.linalg.norm(b - a) < 1e-9 or angle_at(a, b, c) < 1e-9:
            dropped += 1
            continue
        out.append(b)
    out.append(pts[-1])
    return np.array(out), dropped


def prepare(path: Path, size: float, max_points: int | None) -> tuple[np.ndarray, int]:
    """Read, flatten, place and preprocess one file; return its points and reversals dropped."""
    from mk3s_control.io.toolpath import load_toolpath, preprocess

    raw = np.array(load_toolpath(path, tolerance=RHO, preprocess_path=False).points)
    raw[:, 2] = 0.0
    lo, hi = raw.min(axis=0), raw.max(axis=0)
    scale = size / float(max(hi[:2] - lo[:2]))
    placed = (raw - (lo + hi) / 2) * scale + CENTRE
    pts, _, _ = preprocess(placed, RHO)
    dropped = 0
    while True:  # dropping a point can make a new reversal or duplicate
        pts, n = _drop_reversals(pts)
        pts, _, _ = preprocess(pts, RHO)
        if n == 0:
            break
        dropped += n
    if max_points is not None:
        pts = pts[:max_points]
    return pts, dropped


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


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--max-points", type=int)
    ap.add_argument("--size", type=float, default=0.12)
    ap.add_argument("--no-toppra", action="store_true")
    args = ap.parse_args(argv)
    files = args.files or sorted(p for p in DATA.iterdir() if p.suffix != ".md")
    ctx = mp.get_context("spawn")
    head = (
        f"{'file':<34} {'points':>6} {'rev':>4} {'plan s':>7} {'sim s':>6} {'pts/s':>6} "
        f"{'cpu/s':>6} {'peak MB':>7} {'motion s':>8} {'/toppra':>7} {'miss mm':>7}  (5)-(7)"
    )
    print(head)
    print("-" * len(head))
    for f in files:
        pts, dropped = prepare(f, args.size, args.max_points)
        queue = ctx.Queue()
        proc = ctx.Process(target=_run, args=(pts, not args.no_toppra, queue))
        proc.start()
        row = queue.get()
        proc.join()
        name = f.name if len(f.name) <= 34 else f.name[:31] + "..."
        if "error" in row:
            print(f"{name:<34} {len(pts):>6} {dropped:>4}  {row['error']}", flush=True)
            continue
        total = row["plan"] + row["sim"]
        print(
            f"{name:<34} {len(pts):>6} {dropped:>4} {row['plan']:>7.1f} {row['sim']:>6.1f} "
            f"{len(pts) / total:>6.1f} {len(pts) / row['cpu']:>6.1f} {row['peak_mb']:>7.0f} "
            f"{row['motion']:>8.2f} {row['ratio']:>7.4f} {1e3 * row['miss']:>7.3f}  {row['ok']}",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
