"""Growth of planning and simulation with the number of path points (issue 13, item 2).

Random reachable polylines (a seeded walk of 3-5 cm segments in the
chapter's workspace, turns between 30 and 120 degrees) with N = 10 ... points
are planned with the proposed planner (accel/speed headroom "auto") and
simulated.  Each row prints the samples, the closed-loop re-plans the
headroom check needed, the time and peak memory (tracemalloc) of planning
and of simulating, each with its ratio to the previous row (linear growth:
the ratios follow the points' ratio), and whether the run kept the
chapter's constraints: the plan's (5)-(7) and the closed-loop check
(``ok``), and the simulated contour error over ``rho``.  Compare ratios
within one run, never absolute times.  The path-point limit is raised to
the largest N asked for.

    python benchmarks/bench_large_paths.py      # N = 10, 30, 100, 300, 1000, 3000
    python benchmarks/bench_large_paths.py 10 100 1000 10000
"""

from __future__ import annotations

import sys
import time
import tracemalloc

import numpy as np
from _args import parse_counts

import mk3s_control as mk
from mk3s_control.closedloop.loop import evaluate


def random_path(n: int, seed: int = 0) -> np.ndarray:
    """A reachable polyline of ``n`` points: 3-5 cm steps, turns of 30-120 degrees."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([0.28, -0.12, 0.08]), np.array([0.42, 0.12, 0.32])
    pts = [np.array([0.35, 0.0, 0.2])]
    d = np.array([1.0, 0.0, 0.0])
    while len(pts) < n:
        for _ in range(200):
            turn = np.deg2rad(rng.uniform(30, 120))
            axis = rng.normal(size=3)
            axis -= axis.dot(d) * d
            axis /= np.linalg.norm(axis)
            nd = np.cos(turn) * d + np.sin(turn) * axis
            p = pts[-1] + rng.uniform(0.03, 0.05) * nd
            if np.all(p > lo) and np.all(p < hi):
                pts.append(p)
                d = nd
                break
        else:  # boxed in: turn back towards the centre
            d = (lo + hi) / 2 - pts[-1]
            d /= np.linalg.norm(d)
    return np.round(np.array(pts), 6)


def measure(n: int) -> dict:
    """Plan and simulate an ``n``-point path; return its sizes, times, memory and checks."""
    cfg = mk.Config(points=[tuple(p) for p in random_path(n)])
    cfg = cfg.replace_key("simulation.max_samples", max(2_000_000, 2000 * n))
    tracemalloc.start()
    t0 = time.perf_counter()
    plan = mk.plan_experiment(cfg)
    t1 = time.perf_counter()
    plan_mb = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.reset_peak()
    loop = evaluate(
        plan.trajectory,
        plan.path,
        cfg.robot_params,
        compensator=cfg.compensator.kind,
        poles=cfg.poles,
        settle_time=cfg.simulation.settle_time,
    )
    t2 = time.perf_counter()
    sim_mb = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.stop()
    ok = bool(plan.constraints.ok) and (plan.check is None or bool(plan.check.ok))
    return {
        "points": n,
        "samples": len(loop.t),
        "replans": plan.refinements,
        "plan": t1 - t0,
        "sim": t2 - t1,
        "plan_mb": plan_mb,
        "sim_mb": sim_mb,
        "ok": ok,
        "error": float(loop.contour_error.max()) / cfg.planner.tolerance,
    }


def _ratio(row, prev, key):
    return f"{row[key] / prev[key]:6.2f}" if prev else f"{'':6}"


def main(argv):
    sizes = parse_counts(
        __doc__,
        "sizes",
        [10, 30, 100, 300, 1000, 3000],
        "path points (default 10 30 100 300 1000 3000)",
        minimum=3,
        many=True,
        argv=argv,
    ).sizes
    mk.plan_experiment()  # warm up: sympy's Jacobian, the L1 norms
    print(
        f"{'points':>7} {'x':>6} {'samples':>9} {'x':>6} {'replans':>7} {'plan [s]':>9} "
        f"{'x':>6} {'sim [s]':>8} {'x':>6} {'plan MB':>8} {'x':>6} {'sim MB':>7} {'x':>6} "
        f"{'ok':>3} {'e/rho':>7}"
    )
    prev = None
    for n in sizes:
        r = measure(n)
        print(
            f"{n:7d} {_ratio(r, prev, 'points')} {r['samples']:9d} {_ratio(r, prev, 'samples')} "
            f"{r['replans']:7d} {r['plan']:9.2f} {_ratio(r, prev, 'plan')} {r['sim']:8.2f} "
            f"{_ratio(r, prev, 'sim')} {r['plan_mb']:8.1f} {_ratio(r, prev, 'plan_mb')} "
            f"{r['sim_mb']:7.1f} {_ratio(r, prev, 'sim_mb')} {'yes' if r['ok'] else 'NO':>3} "
            f"{r['error']:7.4f}",
            flush=True,
        )
        prev = r


if __name__ == "__main__":
    main(sys.argv[1:])
