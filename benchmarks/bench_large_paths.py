"""Growth of planning and simulation with the number of path points (issue 13, item 2).

Random reachable polylines (a seeded walk of 3-5 cm segments in the
chapter's workspace, turns between 30 and 120 degrees) with N = 10 ... points
are planned with the proposed planner (accel/speed headroom "auto") and
simulated; the table prints each stage's time and peak memory (tracemalloc)
per point, so linear growth shows as a flat column.  Compare ratios within
one run, never absolute times.

    python benchmarks/bench_large_paths.py            # N = 10, 30, 100, 300, 1000
    python benchmarks/bench_large_paths.py 10 100 1000 2000
"""

from __future__ import annotations

import sys
import time
import tracemalloc

import numpy as np

import mk3s_control as mk
from mk3s_control.closed_loop import evaluate
from mk3s_control.limits import DEFAULT_MAX_PATH_POINTS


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


def measure(n: int):
    """Return (plan s, simulate s, plan MB, simulate MB, samples) for an ``n``-point path."""
    cfg = mk.Config(points=[tuple(p) for p in random_path(n)])
    if n > DEFAULT_MAX_PATH_POINTS:
        cfg = cfg.replace_key("simulation.max_samples", 2000 * n)
    tracemalloc.start()
    t0 = time.perf_counter()
    plan = mk.plan_experiment(cfg)
    t1 = time.perf_counter()
    plan_mb = tracemalloc.get_traced_memory()[1] / 1e6
    tracemalloc.reset_peak()
    evaluate(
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
    return t1 - t0, t2 - t1, plan_mb, sim_mb, len(plan.trajectory)


def main(argv):
    sizes = [int(a) for a in argv] or [10, 30, 100, 300, 1000]
    mk.plan_experiment()  # warm up: sympy's Jacobian, the L1 norms
    print(
        f"{'points':>7} {'samples':>9} {'plan [s]':>9} {'sim [s]':>8} {'plan ms/pt':>10} "
        f"{'sim ms/pt':>9} {'plan MB':>8} {'sim MB':>7} {'us/sample':>9}"
    )
    for n in sizes:
        tp, ts, mp, ms, samples = measure(n)
        print(
            f"{n:7d} {samples:9d} {tp:9.2f} {ts:8.2f} {1e3 * tp / n:10.2f} {1e3 * ts / n:9.2f} "
            f"{mp:8.1f} {ms:7.1f} {1e6 * (tp + ts) / samples:9.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
