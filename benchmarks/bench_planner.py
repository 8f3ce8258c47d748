"""Benchmark the trajectory planners on the chapter's experiment (section 4.1).

Plain script; prints a table.  The first row includes the one-off symbolic
derivation and lambdification of the Jacobian (sympy), which every later
call reuses; the other rows are the best of 5 runs.  Compare ratios within
one run: the machine is shared.
Run: python benchmarks/bench_planner.py
"""

import time

import numpy as np

from mk3s_control import RobotParams
from mk3s_control.planner import (
    ObjectivePath,
    PlannerParams,
    build_proposed_plan,
    check_constraints,
    plan_conventional,
    plan_proposed,
)

CHAPTER = [(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3), (0.35, 0, 0.35)]


def timed(fn, repeat=5):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main():
    robot = RobotParams()
    rows = []
    t0 = time.perf_counter()
    path = ObjectivePath(CHAPTER)
    traj = plan_proposed(path, robot, PlannerParams())
    rows.append(("plan_proposed, first call (incl. sympy)", 1e-3, time.perf_counter() - t0, traj))
    for ts in (2e-3, 1e-3, 5e-4):
        planner = PlannerParams(sample_time=ts)
        sec, _ = timed(lambda p=planner: ObjectivePath(CHAPTER))
        rows.append(("ObjectivePath (validation)", ts, sec, None))
        sec, _ = timed(lambda p=planner: build_proposed_plan(path, robot, p))
        rows.append(("build_proposed_plan (no sampling)", ts, sec, None))
        sec, traj = timed(lambda p=planner: plan_proposed(path, robot, p))
        rows.append(("plan_proposed", ts, sec, traj))
        sec, conv = timed(lambda p=planner: plan_conventional(path, robot, p))
        rows.append(("plan_conventional", ts, sec, conv))
        sec, _ = timed(lambda p=planner, tr=traj: check_constraints(tr, path, robot, p))
        rows.append(("check_constraints (proposed)", ts, sec, None))

    print(f"{'operation':<42} {'t_s [ms]':>8} {'samples':>8} {'motion [s]':>10} {'time [ms]':>10}")
    for name, ts, sec, tr in rows:
        n = f"{len(tr):>8d}" if tr is not None else f"{'':>8}"
        dur = f"{tr.duration:>10.3f}" if tr is not None else f"{'':>10}"
        print(f"{name:<42} {1e3 * ts:>8.1f} {n} {dur} {1e3 * sec:>10.2f}")


if __name__ == "__main__":
    main()
