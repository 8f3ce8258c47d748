"""The proposed planner and its closed loop against toppra's time optimum at the true limits.

Plain script (needs the ``bench`` extra); prints two tables.

1. The chapter's path at the chapter's limits (0.72 rad/s^2, v_r on lines,
   v_t on arcs with the speed free to vary along them): computation time
   and motion time of the planner and of toppra for growing grids, and the
   violations of each on a fine resampling.  toppra's time converges at first
   order in the grid spacing; ``T* = 2 T(4000) - T(2000)`` (Richardson) is
   the optimum every ratio below is taken against.
2. The chapter's path and random polylines (seed 1, 3-5 points in a box of
   the workspace): the planner alone at the true limits, and the closed loop
   with the default settings (``accel_headroom = "auto"``, the model
   inverse) and with Goto's compensator, as ratios to ``T*`` (median and
   worst), with the closed loop's margins: the largest demand over the limit
   (both ends of every sample and the extremum between), contour error over
   ``rho``, and speed over ``v_r`` / ``v_t``.

Times are the best of 3 runs; the machine is shared, so compare ratios.
Run: python benchmarks/bench_optimal.py [n_random]
"""

import time

import numpy as np
from _args import parse_counts

from mk3s_control import RobotParams
from mk3s_control.closedloop.experiment import run_experiment
from mk3s_control.config import default_config
from mk3s_control.exceptions import Mk3sError, PlanningError
from mk3s_control.optimal import plan_violations, time_optimal
from mk3s_control.planner import ObjectivePath, PlannerParams, build_proposed_plan, plan_proposed
from mk3s_control.slack import SIM_RTOL, within
from mk3s_control.slack import format_excess as excess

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


def optimum(path, plan, robot, planner):
    """toppra's optimum at the true limits, extrapolated from 2000 and 4000 intervals [s]."""
    t2 = time_optimal(path, robot, planner, gridpoints=2000, plan=plan).duration
    t4 = time_optimal(path, robot, planner, gridpoints=4000, plan=plan).duration
    return 2 * t4 - t2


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
    t_star = 2 * rows[-2][2].duration - rows[-3][2].duration  # 4000 and 2000 intervals
    pv = plan_violations(plan, rows[0][2].geometry, ts=planner.sample_time)

    head = (
        f"{'method':<34} {'compute [ms]':>12} {'/plan':>6} {'motion [s]':>10} {'time err':>9} "
        f"{'plan/this':>9} {'accel':>9} {'speed':>9} {'spline accel':>12}"
    )
    print("Chapter's path, true limits: 0.72 rad/s^2, v_r 0.15 m/s, v <= v_t = 0.02 m/s on arcs")
    print(head)
    print("-" * len(head))

    def line(name, ms, dur, viol, spline=""):
        err = f"{(dur - t_star) / t_star:>+9.1e}"
        print(
            f"{name:<34} {ms:>12.1f} {ms / (1e3 * t_plan):>6.1f} {dur:>10.4f} {err} "
            f"{plan.duration / dur:>9.5f} "
            f"{excess(viol.accel_ratio.max() - 1):>9} {excess(viol.speed_ratio - 1):>9} "
            f"{spline:>12}"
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
        f"{'toppra extrapolated (2T(4000)-T(2000))':<34} {'':>12} {t_star:>10.4f} {'':>9} "
        f"{plan.duration / t_star:>9.5f}"
    )
    print(
        "accel, speed: max |qdd|/limit - 1 and max v/bound - 1 (> 0 is a violation), at 8 points "
        "per grid interval\n(toppra) or per ms (planner); spline accel: the same for toppra's "
        "cubic-spline output.  compute: toppra's\nsetup and solve (its input geometry comes from "
        "build_proposed_plan, not counted); /plan: over build_proposed_plan's."
    )


def random_points(count, seed=SEED):
    rng = np.random.default_rng(seed)
    lo, hi = np.array([0.25, -0.15, 0.05]), np.array([0.45, 0.15, 0.35])
    out, rejected = [], 0
    while len(out) < count:
        pts = lo + (hi - lo) * rng.random((int(rng.integers(3, 6)), 3))
        try:
            ObjectivePath(pts)
        except Mk3sError:
            rejected += 1
            continue
        out.append(tuple(map(tuple, pts)))
    return out, rejected


def closed_loop(cfg):
    """Motion time and the margins of one default run [s, -, -, -]."""
    res = run_experiment(cfg)
    m, p = res.metrics, cfg.planner
    speed = max(
        m.max_line_speed_m_per_s / p.rated_speed,
        np.nan_to_num(m.max_corner_speed_m_per_s) / cfg.planner_params.corner_speed_limit,
    )
    error = m.max_contour_error_m / p.tolerance
    return m.motion_time_s, max(m.max_demand_over_limit), error, speed


def random_table(count):
    robot, planner = RobotParams(), PlannerParams()
    points, rejected = random_points(count)
    base = default_config()
    rows, failures = [], []
    for name, pts in [("chapter", CHAPTER)] + [(f"random {k}", p) for k, p in enumerate(points)]:
        path = ObjectivePath(pts)
        try:
            plan = build_proposed_plan(path, robot, planner)
            t_star = optimum(path, plan, robot, planner)
            pv = plan_violations(
                plan, time_optimal(path, robot, planner, gridpoints=250, plan=plan).geometry
            )
            inv = closed_loop(base.replace(points=pts))
            goto = closed_loop(base.replace(points=pts, kind="goto"))
        except PlanningError as exc:
            failures.append(f"{name}: {exc}")
            continue
        rows.append((name, plan.duration / t_star, pv.worst, inv, goto, t_star))

    print(
        f"\nThe chapter's path and {count} random polylines of 3-5 points in x 0.25-0.45, "
        f"y -0.15-0.15, z 0.05-0.35 m\n(seed {SEED}; {rejected} unreachable/singular draws "
        "rejected).  Ratios to toppra's optimum at the true limits."
    )
    head = (
        f"{'':<34} {'chapter':>9} {'random median':>14} {'random worst':>13} {'worst margin':>13}"
    )
    print(head)
    print("-" * len(head))

    def row(name, values, margin=""):
        v = np.array(values)
        print(
            f"{name:<34} {v[0]:>9.4f} {np.median(v[1:]):>14.4f} {np.max(v[1:]):>13.4f} "
            f"{margin:>13}"
        )

    row("planner alone", [r[1] for r in rows], excess(max(r[2] for r in rows) - 1))
    for label, k in (("closed loop, default (inverse)", 3), ("closed loop, goto", 4)):
        row(label, [r[k][0] / r[5] for r in rows])
        for what, i in (("demand / limit", 1), ("contour error / rho", 2), ("speed / bound", 3)):
            vals = [r[k][i] for r in rows]
            print(
                f"{'  ' + what:<34} {vals[0]:>9.5f} {np.median(vals[1:]):>14.5f} "
                f"{np.max(vals[1:]):>13.5f}"
            )
    ok = sum(within(r[3][1:], 1.0, SIM_RTOL) for r in rows)
    print(
        f"default closed loop within (5)-(7) on the robot: {ok} of {len(rows)} paths; "
        f"PlanningError: {len(failures)}"
    )
    for msg in failures:
        print(f"  {msg}")
    print(
        "planner alone: build_proposed_plan at the true limits (worst margin: max |qdd|/limit - 1"
        " or v/bound - 1\nbetween samples, 8 points per ms); closed loop: run_experiment's motion "
        "time, no saturation at any instant,\ncontour error <= rho and speed <= v_r, v_t "
        "checked by simulation (margins above: worst over the paths)."
    )


def main():
    count = parse_counts(
        __doc__, "count", N_RANDOM, f"random polylines in table 2 (default {N_RANDOM})", minimum=0
    ).count
    chapter_table()
    random_table(count)


if __name__ == "__main__":
    main()
