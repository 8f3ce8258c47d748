"""The work estimate sees the stop points (issue 20) and stays a lower bound on the plan.

``estimate_work`` refuses a run before planning it when its samples would exceed
``simulation.max_samples``; its motion time must therefore never exceed the planned one.  The
paths here are random polylines with out-and-back strokes (exact and nudged reversals) and
sharp spikes, so that most of their corners are stop points; the planned motion time comes
from ``build_proposed_plan`` itself (an independent computation), at constraint (5)'s limits
and at derated ones.
"""

import math

import numpy as np
import pytest

from mk3s_control.closedloop.limits import estimate_work, rest_bound, rest_points
from mk3s_control.closedloop.metrics import path_stop_points
from mk3s_control.config import config_from_dict
from mk3s_control.models.kinematics import Arm
from mk3s_control.planner import (
    AccelLimits,
    ObjectivePath,
    PlannerParams,
    RobotParams,
    build_proposed_plan,
)
from mk3s_control.slack import PLAN_RTOL, within

RHO = PlannerParams().tolerance


def _stroke_path(seed, n=7):
    """Random strokes near (0.35, 0, 0.2): each leg 5-40 mm, then a reversal or a spike."""
    rng = np.random.default_rng(seed)
    pts = [np.array([0.35, 0.0, 0.2])]
    for _ in range(n):
        d = rng.normal(size=3) * (1.0, 1.0, 0.3)
        d /= np.linalg.norm(d)
        out = pts[-1] + d * rng.uniform(0.005, 0.04)
        kind = rng.integers(3)
        if kind == 0:  # straight back to where the stroke began
            back = pts[-1]
        elif kind == 1:  # back, nudged 1 um off the way out
            back = pts[-1] + np.cross(d, (0.0, 0.0, 1.0)) * 1e-6
        else:  # a spike of 5-30 degrees, back over 60 % of the way out
            b = math.radians(rng.uniform(5.0, 30.0))
            w = np.cross(d, (0.0, 0.0, 1.0))
            w /= np.linalg.norm(w)
            back = out + 0.6 * np.linalg.norm(out - pts[-1]) * (-math.cos(b) * d + math.sin(b) * w)
        pts += [out, back]
    return np.array(pts)


def _bound(pts):
    robot = RobotParams()
    accel = np.asarray(robot.max_joint_accel)
    v_r = PlannerParams().rated_speed
    return rest_bound(pts, rest_points(pts, RHO), robot.link_lengths, "up", accel, v_r, RHO)


@pytest.mark.parametrize("line_method", ["via", "topp"])
@pytest.mark.parametrize("seed", range(4))
def test_the_bound_is_below_the_planned_motion_time(seed, line_method):
    """At constraint (5) itself and at limits derated to 60 %: bound <= plan (PLAN slack).

    The bound is taken at constraint (5)'s limits in both cases (the largest the planner
    may use), so the derated plan, slower, is further above it.
    """
    pts = _stroke_path(seed)
    path = ObjectivePath(pts)
    bound = _bound(pts)
    robot = RobotParams()
    # the whole-path pass is time-optimal on the geometry: the closest a plan comes to the bound
    planner = PlannerParams(line_method=line_method)
    plan = build_proposed_plan(path, robot, planner)
    assert within(bound, plan.duration, PLAN_RTOL)
    derated = AccelLimits(robot.max_joint_accel, scale=(0.6, 0.6, 0.6))
    slower = build_proposed_plan(path, robot, planner, limits=derated)
    assert within(bound, slower.duration, PLAN_RTOL)
    # every rest the estimate assumes is a rest of the plan (no collinear points: same indices)
    assert set(rest_points(pts, RHO)[1:-1]) <= set(plan.stops)
    assert len(plan.stops) >= 1  # the path has stops for the bound to see


def test_the_rests_are_the_stop_points_of_the_geometry():
    """A reversal and an 11-degree spike rest; a 90-degree corner and the ends do not add any."""
    pts = np.array(
        [
            (0.30, 0.0, 0.2),
            (0.36, 0.0, 0.2),  # reversal: back to x = 0.33 along the way out
            (0.33, 0.0, 0.2),
            (0.33, 0.05, 0.2),  # 90 degrees: rounded
            (0.36, 0.05, 0.2),
        ]
    )
    b = math.radians(11.0)
    spike = pts[-1] + 0.03 * np.array([-math.cos(b), math.sin(b), 0.0])  # 11 degrees back
    pts = np.vstack([pts, spike])
    assert rest_points(pts, RHO).tolist() == [0, 1, 4, 5]


def test_the_bound_of_one_stroke_is_the_joints_bang_bang_time_or_its_length_at_v_r():
    """A straight line from rest to rest: the larger of 2 sqrt(|dq_j| / a_j) and L / v_r."""
    robot = RobotParams()
    a, b = np.array([0.30, -0.05, 0.2]), np.array([0.40, 0.05, 0.25])
    pts = np.array([a, b])
    q = Arm.of(robot.link_lengths).inverse(pts)
    bang = np.max(2 * np.sqrt(np.abs(q[1] - q[0]) / np.asarray(robot.max_joint_accel)))
    length = np.linalg.norm(b - a) / PlannerParams().rated_speed
    assert _bound(pts) == pytest.approx(max(bang, length), rel=1e-12)


def test_the_estimate_sees_each_stroke_of_a_zigzag():
    """20 out-and-back strokes of 50 mm: each rests at both ends, so the bound adds up.

    Each stroke turns joint 2 and 3 by the same amount as the first, so the bound is at
    least 20 times the first stroke's own bound; a bound that saw no stops (one stroke from
    the first point to the last, 4 mm away) would be far below it.
    """
    pts = np.array([[0.3 + 0.05 * (i % 2), 0.0002 * i, 0.2] for i in range(21)])
    cfg = config_from_dict({"path": {"points": pts.tolist()}})
    est = estimate_work(cfg, "proposed")
    first = _bound(pts[:2])
    assert est.motion_time_s >= 0.99 * 20 * first
    assert est.motion_time_s > 10 * _bound(pts[[0, -1]])
    settle = cfg.simulation.settle_time / cfg.planner.sample_time
    assert est.samples == int(est.motion_time_s / cfg.planner.sample_time + settle)


def test_a_long_smooth_path_is_bounded_by_its_length_at_v_r():
    """A 60-point circle of 40 mm radius, no stops: the bound is most of L / v_r, never more.

    The chords between points 35 mm apart (10 pass distances of 3.5 rho) lose at most 7 mm
    each to the pass distances and a few per cent to the curvature, so the bound is above
    70 % of L / v_r; chords are never longer than the polyline, so it is not above L / v_r.
    """
    phi = np.linspace(0, 2 * math.pi * 0.95, 60)
    pts = np.c_[0.35 + 0.04 * np.cos(phi), 0.04 * np.sin(phi), np.full(60, 0.2)]
    assert rest_points(pts, RHO).tolist() == [0, 59]
    length = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() / PlannerParams().rated_speed
    bound = _bound(pts)
    assert 0.7 * length < bound <= length
    plan = build_proposed_plan(ObjectivePath(pts))
    assert within(bound, plan.duration, PLAN_RTOL)


def _dense_strokes(n, seed):
    """A dense own path: an arc of 1-2 mm steps with strokes out and back along collinear points.

    The strokes' points are collinear (exactly, or jittered by up to 0.3 um, within the
    planner's 1e-3 rho), so the planner drops them before it rounds the corners; their
    tips are exact reversals (on exactly collinear strokes) or nudged by 1 um.
    """
    rng = np.random.default_rng(seed)
    centre = np.array([0.35, 0.0, 0.2])
    pts, phi = [], 0.0
    while len(pts) < n:
        here = centre + 0.05 * np.array([math.cos(phi), math.sin(phi), 0.0])
        pts.append(here)
        if rng.random() < 0.15:
            a = rng.uniform(0.3, 1.5) * rng.choice([-1, 1])
            d = np.array([math.cos(phi + a), math.sin(phi + a), 0.0])
            side = np.cross(d, (0.0, 0.0, 1.0))
            steps = np.cumsum(rng.uniform(1e-3, 2e-3, int(rng.integers(2, 6))))
            jitter = rng.choice([0.0, 3e-7])
            out = [here + d * s + side * rng.uniform(-jitter, jitter) for s in steps]
            tip = out.pop()
            nudge = side * rng.choice([0.0, 1e-6])
            back = [p + side * rng.uniform(-jitter, jitter) + nudge for p in out[::-1]]
            pts += out + [tip] + back + [here + d * 2e-4 + nudge]
        phi += rng.uniform(1e-3, 2e-3) / 0.05
    return np.array(pts[:n])


@pytest.mark.parametrize("seed", [0, 1])
def test_the_rests_survive_the_planner_dropping_collinear_points(seed):
    """Stroke tips among collinear points rest in the plan; the bound stays below it."""
    pts = _dense_strokes(90, seed)
    path = ObjectivePath(pts)
    plan = build_proposed_plan(path)
    assert len(plan.points) < len(pts)  # the planner dropped collinear points
    rests = rest_points(pts, RHO)
    stops = path_stop_points(plan)
    assert len(rests) > 2 and set(rests[1:-1]) <= set(stops)
    assert within(_bound(pts), plan.duration, PLAN_RTOL)
