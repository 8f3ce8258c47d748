"""Every valid path plans (issue 22): random reachable polylines within (5)-(7).

The polylines keep away from the base axis (horizontal radius >= 0.17 m) and
from the elbow's singularity (``|sin theta3| >= 0.32``) at every millimetre of
every segment, so each is a valid objective path; their segments are 1 cm to
30 cm long in random directions, and more than half of the paths have a line
along which a joint turns back (its angle is not monotonic), the case of
issue 22.  Each must plan within constraints (5)-(7), or be refused for a
geometric reason whose message names the point (a reversal of the path, a
point out of the workspace or near a singularity).  Before issue 22, 3 of the
200 paths below with the default settings and 15 of the 100 with drawn
settings were refused with "the via-point pieces deviate ... from the line"
(the via-point runs went off it past the speed at which they are cut).  The
fast tier runs the issue's path and a few random ones; the slow tier 200 with
the default settings and 100 with drawn limits, speeds, tolerances and
sample times.
"""

import re

import numpy as np
import pytest
from test_planner_proposed import assert_continuous

from mk3s_control import RobotParams, inverse_kinematics
from mk3s_control.exceptions import Mk3sError
from mk3s_control.planner import (
    ObjectivePath,
    PlannerParams,
    build_proposed_plan,
    check_constraints,
)
from mk3s_control.slack import PLAN_RTOL, within

#: The path of issue 22: joint 2 turns back early on line 2 (-0.600, -0.603, then -0.261).
ISSUE_22 = [[0.3501, -0.1307, 0.1864], [0.2029, -0.0019, 0.1525], [0.1696, 0.0421, 0.0339]]
#: Smallest horizontal distance from the base axis [m] and |sin theta3| along the paths.
R_MIN = 0.17
SIN_MIN = 0.32
#: Segment lengths, log-uniform [m]; points per path.
LENGTHS = (0.01, 0.3)
POINTS = (3, 6)
SEED = 22
#: Refusals that are geometric: the message names the point (a coordinate list).
GEOMETRIC = re.compile(
    r"(reverses the path|outside the reachable workspace|is unreachable|near a singularity)"
)
POINT = re.compile(r"\[-?\d[^\]]*,[^\]]*,[^\]]*\]")


def _clear(a, b):
    """Every millimetre of ``a -> b`` away from the base axis and the elbow singularity."""
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / 1e-3)) + 1)
    xs = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    radius = np.hypot(xs[:, 0], xs[:, 1])
    # out of reach (distance from the shoulder circle over L2 + L3), or near the base axis
    if np.any(radius < R_MIN) or np.any(np.hypot(radius - 0.1, xs[:, 2]) >= 0.5):
        return False
    q = inverse_kinematics(xs, on_singular="ignore")
    return bool(np.all(np.abs(np.sin(q[:, 2])) >= SIN_MIN))


def random_polyline(k):
    """Polyline ``k`` of the seeded family, shape (m, 3) [m]."""
    rng = np.random.default_rng([SEED, k])
    while True:
        n = int(rng.integers(POINTS[0], POINTS[1] + 1))
        r, phi = rng.uniform(R_MIN, 0.45), rng.uniform(-1.2, 1.2)
        pts = [np.array([r * np.cos(phi), r * np.sin(phi), rng.uniform(-0.1, 0.35)])]
        for _ in range(50):
            if len(pts) == n:
                return np.array(pts)
            d = rng.normal(size=3)
            nxt = pts[-1] + np.exp(rng.uniform(*np.log(LENGTHS))) * d / np.linalg.norm(d)
            if _clear(pts[-1], nxt):
                pts.append(nxt)


def drawn_settings(k):
    """Robot and planner settings drawn for path ``k`` (as the hypothesis test draws them)."""
    rng = np.random.default_rng([SEED, k, 1])
    v_r = rng.uniform(0.05, 0.3)
    planner = PlannerParams(
        rated_speed=v_r,
        corner_speed=rng.uniform(0.005, 0.04) * min(1.0, v_r / 0.05),
        tolerance=float(np.exp(rng.uniform(np.log(2e-4), np.log(2e-3)))),
        sample_time=float(rng.choice([5e-4, 1e-3, 2e-3])),
    )
    return RobotParams(max_joint_accel=tuple(rng.uniform(0.3, 1.5, 3))), planner


def turning_joints(path):
    """Per line, whether some joint turns back along it (its angle not monotonic)."""
    out = []
    for a, b in zip(path.points[:-1], path.points[1:], strict=True):
        q = inverse_kinematics(a + np.linspace(0, 1, 400)[:, None] * (b - a))
        step = np.diff(q, axis=0)
        out.append(bool(np.any(np.diff(np.sign(step), axis=0) != 0)))
    return out


def plan_or_refusal(points, robot=None, planner=None):
    """Plan a path and check it within (5)-(7); return None, or the refusal's message."""
    robot, planner = robot or RobotParams(), planner or PlannerParams()
    path = ObjectivePath(points)  # valid by construction: no error expected here
    try:
        plan = build_proposed_plan(path, robot, planner)
    except Mk3sError as exc:
        return f"{type(exc).__name__}: {exc}"
    traj = plan.sample()
    rep = check_constraints(traj, path, robot, planner)
    assert rep.ok, (points.tolist(), rep)
    assert_continuous(traj, np.asarray(robot.max_joint_accel))
    np.testing.assert_array_equal(traj.qd[[0, -1]], 0.0)
    np.testing.assert_allclose(traj.x[-1], points[-1], atol=1e-12)
    for line in plan.lines:
        assert within(line.via_deviation, 0.01 * planner.tolerance, PLAN_RTOL)
    return None


def _check_family(indices, settings):
    refusals, turning = [], 0
    for k in indices:
        pts = random_polyline(k)
        turning += any(turning_joints(ObjectivePath(pts)))
        robot, planner = settings(k)
        msg = plan_or_refusal(pts, robot, planner)
        if msg is not None:
            refusals.append((k, msg))
    # a refusal must be geometric and name the point; none is expected on these paths
    for k, msg in refusals:
        assert GEOMETRIC.search(msg) and POINT.search(msg), (k, random_polyline(k).tolist(), msg)
    return refusals, turning


def test_the_issue_22_path_plans_within_the_constraints():
    pts = np.array(ISSUE_22)
    assert turning_joints(ObjectivePath(pts)) == [False, True]  # the issue's premise
    assert plan_or_refusal(pts) is None
    # the via pieces stay on the line (what went 30 mm off was past the reverse cut)
    assert build_proposed_plan(ObjectivePath(pts)).fallbacks == ()


@pytest.mark.parametrize("settings", ["default", "drawn"])
def test_a_few_random_reachable_polylines_plan(settings):
    draw = drawn_settings if settings == "drawn" else lambda k: (None, None)
    refusals, _ = _check_family(range(4), draw)
    assert not refusals, refusals


@pytest.mark.slow
def test_200_random_reachable_polylines_plan_with_the_default_settings():
    refusals, turning = _check_family(range(200), lambda k: (None, None))
    assert not refusals, refusals
    assert turning >= 80  # the family has lines whose joints turn back (110 of the 200)


@pytest.mark.slow
def test_100_random_reachable_polylines_plan_with_drawn_settings():
    refusals, turning = _check_family(range(200, 300), drawn_settings)
    assert not refusals, refusals
    assert turning >= 40  # (50 of the 100)
