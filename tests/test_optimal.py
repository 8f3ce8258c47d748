"""The proposed plan against toppra's time optimum on the same path and limits.

toppra is optional (extra ``bench``): the tests that need it skip when it is
missing.  Facts the tolerances rest on (measured, see mk3s_control.optimal):

* toppra's discretised time converges at first order in the grid spacing
  (it halves its excess when the grid is doubled), so ``T* = 2 T(2N) - T(N)``
  (Richardson) estimates the continuous optimum; the remainder is of the
  order of ``|T(N) - T(2N)|``, so a feasible motion takes at least
  ``T* - 2 |T(N) - T(2N)|``.
* The planner's middle pieces and arcs are themselves time-optimal speed
  profiles (planner/topp.py); what it loses is the via-point pieces and
  ``v_r (1 - 1e-5)`` on the lines.  Issue 11's target is 1.02 of the optimum
  at the true limits (measured 1.0003 on the chapter, at most 1.0017 on 40
  random polylines).
"""

import math
import sys

import numpy as np
import pytest

from mk3s_control import RobotParams
from mk3s_control.exceptions import MissingDependencyError, Mk3sError, ParameterError
from mk3s_control.models.kinematics import jacobian
from mk3s_control.planner import ObjectivePath, PlannerParams, check_constraints
from mk3s_control.slack import PLAN_RTOL, SIM_RTOL, within

CHAPTER = [(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3), (0.35, 0, 0.35)]
ROBOT = RobotParams()
PLANNER = PlannerParams()
#: toppra enforces (5) at the grid points only; between them the exact motion exceeds
#: the limit by O(h^2): with v <= v_t on the arcs, where the optimal arc speed varies,
#: 2.4e-3 measured on the chapter and up to 3.6e-3 on random polylines (1000-2000 intervals).
TOPPRA_ACCEL_SLACK = 1e-2
#: Issue 11's target for the planner alone at the true limits.
PLANNER_RATIO = 1.02


@pytest.fixture(scope="module")
def toppra():
    return pytest.importorskip("toppra")


@pytest.fixture(scope="module")
def chapter(toppra):
    from mk3s_control.optimal import compare_with_optimal, time_optimal

    path = ObjectivePath(CHAPTER)
    coarse = compare_with_optimal(path, ROBOT, PLANNER, gridpoints=2000)
    fine = time_optimal(path, ROBOT, PLANNER, gridpoints=4000, plan=coarse.plan)
    return path, coarse, fine


def _extrapolated(coarse_time, fine_time):
    return 2.0 * fine_time - coarse_time, abs(coarse_time - fine_time)


# --------------------------------------------------------------------------- geometry
def test_path_is_arc_length_parameterised_and_continuous(chapter):
    path, cmp, _ = chapter
    geo = cmp.optimal.geometry
    plan = cmp.plan
    lines = sum(np.linalg.norm(b - a) for a, b in _line_ends(plan))
    arcs = sum(c.arc_length for c in plan.corners)
    assert geo.length == pytest.approx(lines + arcs, rel=1e-12)
    s = np.linspace(0.0, geo.length, 997)
    _, q, q1, _ = geo.evaluate(s)
    # |dx/ds| = |J q'| = 1: the end-effector speed is sdot
    np.testing.assert_allclose(np.linalg.norm(np.einsum("nij,nj->ni", jacobian(q), q1), axis=1), 1)
    # q and q' are continuous at the joins (arcs are tangent to the lines); q'' is not
    inner = geo.boundaries[1:-1]
    xl, ql, q1l, q2l = geo.evaluate(inner, side="left")
    xr, qr, q1r, q2r = geo.evaluate(inner, side="right")
    np.testing.assert_allclose(xl, xr, atol=1e-12)
    np.testing.assert_allclose(ql, qr, atol=1e-10)
    np.testing.assert_allclose(q1l, q1r, atol=1e-8)
    assert np.all(np.max(np.abs(q2l - q2r), axis=1) > 1.0)  # the arc's curvature, rad/m^2
    np.testing.assert_allclose(xr[0::2], [c.D for c in plan.corners], atol=1e-12)
    np.testing.assert_allclose(xl[1::2], [c.E for c in plan.corners], atol=1e-12)


def _line_ends(plan):
    pts = plan.points
    for k in range(len(plan.lines)):
        p1 = pts[0] if k == 0 else plan.corners[k - 1].E
        p2 = pts[-1] if k == len(plan.lines) - 1 else plan.corners[k].D
        yield p1, p2


@pytest.mark.parametrize("piece", [0, 1, 2])
def test_joint_path_derivatives_match_finite_differences(chapter, piece):
    geo = chapter[1].optimal.geometry
    p = geo.pieces[piece]
    h = 1e-5 * p.length
    s = p.s0 + np.linspace(0.1, 0.9, 7) * p.length
    _, q, q1, q2 = geo.evaluate(s)
    _, qp, q1p, _ = geo.evaluate(s + h)
    _, qm, q1m, _ = geo.evaluate(s - h)
    # central differences: error O(h^2 q''') relative to the scales involved
    np.testing.assert_allclose((qp - qm) / (2 * h), q1, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose((q1p - q1m) / (2 * h), q2, rtol=1e-5, atol=1e-4)


# --------------------------------------------------------------------------- chapter
def test_chapter_planner_is_within_two_percent_of_the_optimum(chapter):
    _, cmp, fine = chapter
    t_star, err = _extrapolated(cmp.optimal_time, fine.duration)
    # refining the grid only lowers toppra's (conservative) time, at first order
    assert fine.duration < cmp.optimal_time
    # the plan is feasible, so it cannot beat the optimum beyond the extrapolation's error
    assert cmp.planner_time >= t_star - 2 * err
    assert cmp.planner_time <= PLANNER_RATIO * t_star
    assert cmp.ratio == pytest.approx(cmp.planner_time / cmp.optimal_time)


def test_chapter_time_per_piece(chapter):
    _, cmp, _ = chapter
    times = {label: (tp, to) for label, tp, to in cmp.pieces}
    assert sum(tp for tp, _ in times.values()) == pytest.approx(cmp.planner_time, rel=1e-12)
    # the pieces' arc-length spans tile [0, L] up to FK/IK rounding (~1e-10 m, ~1e-8 s)
    assert sum(to for _, to in times.values()) == pytest.approx(cmp.optimal_time, abs=1e-7)
    for label, (tp, to) in times.items():
        if label.endswith("/middle"):
            # both time-optimal on the same stretch; the planner at v_r (1 - 1e-5)
            assert tp == pytest.approx(to, rel=1e-4), label
        elif label.startswith("corner"):
            # toppra's time converges from above at first order, and an arc of a few mm
            # gets only 16 of its 2000 intervals: up to ~1 % slower than the planner's
            # 0.1 mm grid (measured 0.1 % and 1.1 %); never faster beyond rounding
            assert to * (1 - 2e-2) <= tp <= to * (1 + 1e-6), label


def test_chapter_violations(chapter):
    _, cmp, _ = chapter
    pv, ov = cmp.planner_violations, cmp.optimal.violations
    assert within(pv.accel_ratio, 1.0, PLAN_RTOL)
    assert np.max(pv.accel_ratio) >= 1 - 1e-6  # the planner runs at the limit
    assert within(pv.speed_ratio, 1.0, PLAN_RTOL)
    assert within(ov.accel_ratio, 1.0, TOPPRA_ACCEL_SLACK)
    assert np.max(ov.accel_ratio) >= 1 - 1e-3
    assert within(ov.speed_ratio, 1.0, PLAN_RTOL)  # sdot^2 is linear between grid points
    # toppra's own output (a C2 cubic spline in time) is measured too: it cannot follow the
    # jumps of the bang-bang joint accelerations, and overshoots the limit (about 15 %)
    sv = cmp.optimal.spline_violations
    assert np.all(np.isfinite(sv.accel_ratio)) and sv.n_points > len(cmp.optimal.gridpoints)


def test_chapter_sampled_trajectory(chapter):
    path, cmp, _ = chapter
    opt = cmp.optimal
    traj = opt.trajectory
    ts = PLANNER.sample_time
    assert len(traj) == math.ceil(opt.duration / ts - 1e-9) + 1
    np.testing.assert_allclose(traj.qd[[0, -1]], 0, atol=1e-12)
    rep = check_constraints(traj, path, ROBOT, PLANNER)
    assert within(rep.accel_ratio, 1.0, TOPPRA_ACCEL_SLACK)
    assert within(rep.max_line_speed, PLANNER.rated_speed, PLAN_RTOL)
    for piece in opt.geometry.pieces:  # each arc at most its own bound min(v_t, cap)
        on = traj.labels == piece.label
        assert within(traj.speed[on], piece.speed_bound, PLAN_RTOL), piece.label
    assert within(rep.max_deviation, PLANNER.tolerance, PLAN_RTOL)
    assert set(np.unique(traj.labels)) == {g.label for g in opt.geometry.pieces} | {"rest"}


def test_time_at_grid_points(chapter):
    opt = chapter[1].optimal
    np.testing.assert_allclose(opt.time_at(opt.gridpoints), opt.times, rtol=1e-12, atol=1e-12)
    s = np.linspace(0, opt.geometry.length, 5001)
    assert np.all(np.diff(opt.time_at(s)) > 0)


def test_slower_arcs_make_a_slower_optimum(chapter):
    """A lower speed bound on the arcs can only lengthen the optimal motion."""
    from mk3s_control.optimal import time_optimal

    path, cmp, _ = chapter
    slow = time_optimal(path, ROBOT, PLANNER, gridpoints=2000, corner_speeds=[0.01, 0.01])
    assert slow.duration > cmp.optimal_time
    assert within(slow.violations.accel_ratio, 1.0, TOPPRA_ACCEL_SLACK)
    assert slow.geometry.pieces[1].speed_bound == 0.01


# --------------------------------------------------------------------------- random paths
def _random_paths(count, seed=1):
    rng = np.random.default_rng(seed)
    lo, hi = np.array([0.25, -0.15, 0.05]), np.array([0.45, 0.15, 0.35])
    out = []
    while len(out) < count:
        pts = lo + (hi - lo) * rng.random((int(rng.integers(3, 6)), 3))
        try:
            out.append(ObjectivePath(pts))
        except Mk3sError:  # unreachable or near-singular: not a path
            continue
    return out


#: Random polylines compared with the optimum.  Every one must plan: issue 13 asks that every
#: valid path plans, and the planner slows an arc's ends rather than refuse a short line.
RANDOM_PATHS = 6


@pytest.fixture(scope="module")
def random_comparisons(toppra):
    from mk3s_control.optimal import compare_with_optimal

    return [
        (path, compare_with_optimal(path, ROBOT, PLANNER, gridpoints=1000))
        for path in _random_paths(RANDOM_PATHS)
    ]


@pytest.mark.parametrize("index", range(RANDOM_PATHS))
def test_random_polylines(random_comparisons, index):
    from mk3s_control.optimal import time_optimal

    path, cmp = random_comparisons[index]
    fine = time_optimal(path, ROBOT, PLANNER, gridpoints=2000, plan=cmp.plan)
    t_star, err = _extrapolated(cmp.optimal_time, fine.duration)
    assert cmp.planner_time >= t_star - 2 * err
    assert cmp.planner_time <= PLANNER_RATIO * t_star
    # (5) and (6) exact between the planner's samples (8 points per t_s)
    assert within(cmp.planner_violations.accel_ratio, 1.0, PLAN_RTOL)
    assert within(cmp.planner_violations.speed_ratio, 1.0, PLAN_RTOL)
    assert within(cmp.optimal.violations.accel_ratio, 1.0, TOPPRA_ACCEL_SLACK)
    assert within(cmp.optimal.violations.speed_ratio, 1.0, PLAN_RTOL)


#: Issue 22's path (joint 2 turns back early on line 2), once refused by the planner.
ISSUE_22 = [[0.3501, -0.1307, 0.1864], [0.2029, -0.0019, 0.1525], [0.1696, 0.0421, 0.0339]]


def test_issue_22_path_is_within_two_percent_of_the_optimum(toppra):
    from mk3s_control.closedloop.experiment import run_experiment
    from mk3s_control.config import default_config
    from mk3s_control.optimal import compare_with_optimal, time_optimal

    path = ObjectivePath(ISSUE_22)
    cmp = compare_with_optimal(path, ROBOT, PLANNER, gridpoints=2000)
    fine = time_optimal(path, ROBOT, PLANNER, gridpoints=4000, plan=cmp.plan)
    t_star, err = _extrapolated(cmp.optimal_time, fine.duration)
    assert cmp.plan.fallbacks == ()
    # the planner alone at the true limits (measured 1.00004 T*)
    assert t_star - 2 * err <= cmp.planner_time <= PLANNER_RATIO * t_star
    # and the closed loop with the default settings, whose headroom plans below the limits
    # so that the servo does not saturate (measured 1.0167 T*)
    res = run_experiment(default_config().replace(points=ISSUE_22))
    assert max(res.metrics.saturated_fraction) == 0.0
    assert within(res.metrics.max_contour_error_m, PLANNER.tolerance, SIM_RTOL)
    assert res.metrics.motion_time_s <= PLANNER_RATIO * t_star


# --------------------------------------------------------------------------- errors
def test_missing_toppra_is_reported(monkeypatch):
    from mk3s_control import optimal
    from mk3s_control.optimal import solver

    solver.load_toppra.cache_clear()
    monkeypatch.setitem(sys.modules, "toppra", None)
    try:
        with pytest.raises(MissingDependencyError, match="bench"):
            optimal.time_optimal(ObjectivePath(CHAPTER[:2]))
    finally:
        solver.load_toppra.cache_clear()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"gridpoints": 1}, "gridpoints"),
        ({"gridpoints": 100.0}, "gridpoints"),
        ({"corner_speeds": [0.02]}, "corner_speeds"),
        ({"corner_speeds": [0.02, -1.0]}, "corner_speeds"),
    ],
)
def test_bad_arguments(toppra, kwargs, match):
    from mk3s_control.optimal import time_optimal

    with pytest.raises(ParameterError, match=match):
        time_optimal(ObjectivePath(CHAPTER), **kwargs)
