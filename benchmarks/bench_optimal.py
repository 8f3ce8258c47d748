"""Benchmark the proposed planner against toppra's time optimum (needs the ``bench`` extra).

Plain script; prints two tables.

1. The chapter's path (section 4.1) at the chapter's limits (0.72 rad/s^2,
   RobotParams() directly, i.e. no accel headroom): computation time of the
   planner and of toppra for growing grids, the motion times, and the
   violations of each measured on a fine resampling (max |qdd|/limit, max
   speed/bound; for toppra both the exact motion its velocity profile
   defines and its cubic-spline output).  toppra's time converges at first
   order in the grid spacing; the last row is the Richardson extrapolation
   ``2 T(2N) - T(N)`` of the two finest grids, the reference for "time err".
2. Random polylines (fixed seed, inside a box of the workspace): the ratio
   planner time / extrapolated optimum, split by whether the planner lowered
   some middle piece below v_r (lines.py, departures 2 and 4).

Times are the best of 3 runs; the machine is shared, so compare ratios.
Run: python benchmarks/bench_optimal.py
"""

import time

import numpy as np

from mk3s_control import RobotParams
from mk3s_control.exceptions import Mk3sError, PlanningError
from mk3s_control.optimal import compare_with_optimal, plan_violations, time_optimal
from mk3s_control.planner import ObjectivePath, PlannerParams, build_proposed_plan, plan_proposed

CHAPTER = [(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3), (0.35, 0, 0.35)]
GRIDS = (250, 500, 1000, 2000, 4000, 8000)
N_RANDOM = 40
SEED = 1


def timed(fn, repeat=3):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def chapter_table():
    robot, planner = RobotParams(), PlannerParams()
    path = ObjectivePath(CHAPTER)
    plan_proposed(path, robot, planner)  # sympy lambdification, once
    t_plan, plan = timed(lambda: build_proposed_plan(path, robot, planner))
    t_sampled, _ = timed(lambda: plan_proposed(path, robot, planner))
    rows = []
    for n in GRIDS:
        res = [time_optimal(path, robot, planner, gridpoints=n, plan=plan) for _ in range(3)]
        rows.append((n, min(r.solve_time for r in res), res[0]))
    t_star = 2 * rows[-1][2].duration - rows[-2][2].duration
    pv = plan_violations(plan, rows[0][2].geometry, ts=planner.sample_time)

    head = (
        f"{'method':<34} {'compute [ms]':>12} {'/plan':>6} {'motion [s]':>10} {'time err':>9} "
        f"{'plan/this':>9} {'accel':>9} {'speed':>9} {'spline accel':>12}"
    )
    print("Chapter's path, limits 0.72 rad/s^2 (no headroom), v_r 0.15 m/s, arcs min(v_t, cap)")
    print(head)
    print("-" * len(head))

    def line(name, ms, dur, viol, spline=""):
        err = f"{(dur - t_star) / t_star:>+9.1e}"
        print(
            f"{name:<34} {ms:>12.1f} {ms / (1e3 * t_plan):>6.1f} {dur:>10.4f} {err} "
            f"{plan.duration / dur:>9.5f} "
            f"{viol.accel_ratio.max() - 1:>+9.1e} {viol.speed_ratio - 1:>+9.1e} {spline:>12}"
        )

    line("build_proposed_plan (geometry+time)", 1e3 * t_plan, plan.duration, pv)
    print(
        f"{'plan_proposed (sampled at 1 ms)':<34} {1e3 * t_sampled:>12.1f} "
        f"{t_sampled / t_plan:>6.1f}"
    )
    for _, sec, r in rows:
        sv = r.spline_violations.accel_ratio.max() - 1
        line(
            f"toppra, {len(r.gridpoints) - 1} intervals",
            1e3 * sec,
            r.duration,
            r.violations,
            f"{sv:+.3f}",
        )
    print(
        f"{'toppra extrapolated (2T(2N)-T(N))':<34} {'':>12} {t_star:>10.4f} {'':>9} "
        f"{plan.duration / t_star:>9.5f}"
    )
    print(
        "accel, speed: max |qdd|/limit - 1 and max v/bound - 1 (> 0 is a violation), at 8 points "
        "per grid interval\n(toppra) or per ms (planner); spline accel: the same for toppra's "
        "cubic-spline output.  compute: toppra's\nsetup and solve (its input geometry comes from "
        "build_proposed_plan, not counted);\n/plan: compute time over build_proposed_plan's."
    )
    free = [
        time_optimal(path, robot, planner, gridpoints=n, plan=plan, corner_speeds=[0.02, 0.02])
        for n in (4000, 8000)
    ]
    t_free = 2 * free[1].duration - free[0].duration
    print(
        f"\nWith only v <= v_t = 0.02 m/s on the arcs (no constraint-(5) cap, speed free to vary "
        f"along the arc):\noptimum {t_free:.4f} s, "
        f"planner / optimum = {plan.duration / t_free:.4f}, "
        f"toppra accel violation {free[1].violations.accel_ratio.max() - 1:+.1e} (8000 intervals)"
    )


def random_table():
    rng = np.random.default_rng(SEED)
    lo, hi = np.array([0.25, -0.15, 0.05]), np.array([0.45, 0.15, 0.35])
    robot, planner = RobotParams(), PlannerParams()
    capped, free, failures, rejected = [], [], [], 0
    t_plan, t_opt = [], []
    while len(capped) + len(free) + len(failures) < N_RANDOM:
        pts = lo + (hi - lo) * rng.random((int(rng.integers(3, 6)), 3))
        try:
            path = ObjectivePath(pts)
        except Mk3sError:
            rejected += 1
            continue
        try:
            t0 = time.perf_counter()
            cmp = compare_with_optimal(path, robot, planner, gridpoints=2000)
            fine = time_optimal(path, robot, planner, gridpoints=4000, plan=cmp.plan)
        except PlanningError as exc:
            failures.append(str(exc))
            continue
        t_opt.append(cmp.optimal.solve_time)
        t_plan.append(time.perf_counter() - t0)
        t_star = 2 * fine.duration - cmp.optimal_time
        ratio = cmp.planner_time / t_star
        worst = max(cmp.planner_violations.worst, cmp.optimal.violations.worst)
        lowered = any(line.line_speed < 0.999 * planner.rated_speed for line in cmp.plan.lines)
        (capped if lowered else free).append((ratio, worst, cmp.optimal.spline_violations.worst))

    print(
        f"\nRandom polylines: {N_RANDOM} paths of 3-5 points in x 0.25-0.45, y -0.15-0.15, "
        f"z 0.05-0.35 m (seed {SEED}; {rejected} unreachable/singular draws rejected)"
    )
    head = (
        f"{'paths':<40} {'n':>3} {'min':>8} {'median':>8} {'90 %':>8} {'max':>8} "
        f"{'worst viol':>10} {'spline':>7}"
    )
    print(head)
    print("-" * len(head))
    for name, rows in (
        ("every middle piece at v_r", free),
        ("some middle piece below v_r", capped),
        ("all", free + capped),
    ):
        if not rows:
            print(f"{name:<40} {0:>3}")
            continue
        r = np.array([x[0] for x in rows])
        w = max(x[1] for x in rows) - 1
        s = max(x[2] for x in rows) - 1
        print(
            f"{name:<40} {len(r):>3} {r.min():>8.4f} {np.median(r):>8.4f} "
            f"{np.quantile(r, 0.9):>8.4f} {r.max():>8.4f} {w:>+10.1e} {s:>+7.3f}"
        )
    print(f"PlanningError: {len(failures)}")
    for msg in failures:
        print(f"  {msg}")
    print(
        "ratio: planner time / toppra's extrapolated optimum (2000 and 4000 intervals); worst "
        "viol: largest of max |qdd|/limit - 1\nand max v/bound - 1 over the planner and toppra's "
        "exact motion; spline: the same for toppra's spline output."
    )


def main():
    chapter_table()
    random_table()


if __name__ == "__main__":
    main()
