import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mk3s_control import (
    ParameterError,
    RobotParams,
    SingularityError,
    UnreachableError,
    end_effector_velocity,
    forward_kinematics,
)
from mk3s_control.planner import (
    ObjectivePath,
    PlannerParams,
    PlanningError,
    build_proposed_plan,
    check_constraints,
    plan_conventional,
    plan_proposed,
    plan_trajectory,
    tangent_corner,
)
from mk3s_control.slack import PLAN_RTOL, within

CHAPTER = [(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3), (0.35, 0, 0.35)]
PIECES = [
    "line1/forward",
    "line1/middle",
    "line1/reverse",
    "corner1",
    "line2/forward",
    "line2/middle",
    "line2/reverse",
    "corner2",
    "line3/forward",
    "line3/middle",
    "line3/reverse",
]


def assert_continuous(traj, amax):
    """Joint velocity continuous with |qdd| <= amax between samples, position continuous.

    If qd is continuous with |qd'| <= a, then |qd[k+1] - qd[k]| <= a t_s, and the
    trapezoid rule integrates qd to within a t_s^2 / 4; a jump in qd or q breaks either.
    """
    ts = traj.sample_time
    dqd = np.abs(np.diff(traj.qd, axis=0))
    assert within(dqd, amax * ts + 1e-15, PLAN_RTOL)  # + the difference's own rounding
    trap = np.abs(np.diff(traj.q, axis=0) - 0.5 * (traj.qd[1:] + traj.qd[:-1]) * ts)
    assert np.all(trap <= amax * ts**2 / 4 * (1 + 1e-6) + 1e-15)


@pytest.fixture(scope="module")
def chapter():
    path = ObjectivePath(CHAPTER)
    robot, planner = RobotParams(), PlannerParams()
    plan = build_proposed_plan(path, robot, planner)
    traj = plan_proposed(path, robot, planner)
    return path, robot, planner, plan, traj, check_constraints(traj, path, robot, planner)


def test_chapter_experiment_satisfies_constraints_5_to_7(chapter):
    path, robot, planner, plan, traj, rep = chapter
    assert rep.ok
    assert within(rep.accel_ratio, 1.0, PLAN_RTOL)  # (5)
    assert within(rep.max_deviation, planner.tolerance, PLAN_RTOL)  # (7)
    assert within(rep.max_line_speed, planner.rated_speed, PLAN_RTOL)  # (6)
    assert within(rep.max_corner_speed, planner.corner_speed, PLAN_RTOL)
    assert_continuous(traj, np.asarray(robot.max_joint_accel))


def test_chapter_experiment_pieces_rest_and_timing(chapter):
    path, robot, planner, plan, traj, rep = chapter
    assert [s[0] for s in traj.segments()] == PIECES + ["rest"]
    np.testing.assert_array_equal(traj.qd[0], 0.0)
    np.testing.assert_array_equal(traj.qd[-1], 0.0)
    np.testing.assert_allclose(traj.x[0], CHAPTER[0], atol=1e-12)
    np.testing.assert_allclose(traj.x[-1], CHAPTER[-1], atol=1e-12)
    assert traj.sample_time == pytest.approx(1e-3, rel=1e-12)
    # the motion cannot beat the path length at v_r, and the grid ends within one sample
    assert plan.duration > path.length / planner.rated_speed
    assert plan.duration <= traj.duration < plan.duration + traj.sample_time
    # Trajectory columns are consistent with eq. (1), (2)
    np.testing.assert_allclose(traj.x, forward_kinematics(traj.q), atol=1e-15)
    v = np.linalg.norm(end_effector_velocity(traj.q, traj.qd), axis=1)
    np.testing.assert_allclose(traj.speed, v, atol=1e-15)


def test_chapter_experiment_some_joint_at_its_limit_in_every_forward_and_reverse_piece(chapter):
    # arrows N1-N6 of Fig. 6
    path, robot, planner, plan, traj, rep = chapter
    for k in (1, 2, 3):
        for part in ("forward", "reverse"):
            label = f"line{k}/{part}"
            assert rep.at_limit_coverage(traj, label) == 1.0, label
    for label in ("corner1", "corner2", "line1/middle", "line2/middle", "line3/middle"):
        assert not any(iv.label == label for iv in rep.at_limit)
    # intervals lie within their piece
    for iv in rep.at_limit:
        sel = traj.t[traj.labels == iv.label]
        assert sel[0] <= iv.t_start <= iv.t_end <= sel[-1]
        assert iv.joint in (1, 2, 3) and iv.sign in (-1, 1)


def test_chapter_experiment_speeds(chapter):
    path, robot, planner, plan, traj, rep = chapter
    v_line = planner.rated_speed * (1 - 1e-5)  # lines.py departure 4
    # the chapter's middle pieces are straight enough to cruise at v_r (eq. 15) apart from
    # the junction blends (second order in the mismatch they remove)
    for k in (1, 2, 3):
        sp = traj.speed[traj.labels == f"line{k}/middle"]
        np.testing.assert_allclose(np.median(sp), v_line, rtol=1e-9)
        assert plan.lines[k - 1].line_speed == pytest.approx(v_line, rel=1e-12)
    # each arc's speed is its profile's, within v_t; the sampled trajectory follows it
    for k, prof in enumerate(plan.arc_profiles, start=1):
        sp = traj.speed[traj.labels == f"corner{k}"]
        assert within(sp, planner.corner_speed, PLAN_RTOL)
        assert within(prof.speed, planner.corner_speed, PLAN_RTOL)
        assert prof.length == pytest.approx(plan.corners[k - 1].arc_length, rel=1e-12)
        # arc length covered in the arc's time: the profile's duration is the piece's
        piece = next(p for p in plan.pieces if p.label == f"corner{k}")
        assert piece.duration == prof.duration


def test_conventional_on_the_chapter_path():
    path, planner = ObjectivePath(CHAPTER), PlannerParams()
    traj = plan_conventional(path)
    v = planner.conventional_speed
    n = len(traj)
    assert n - 1 == math.ceil(path.length / v / planner.sample_time - 1e-9)
    # sharp corners: the samples are on the polyline, at arc length v t exactly
    assert path.distance(traj.x).max() < 1e-12
    np.testing.assert_allclose(
        traj.x, path.point_at(np.minimum(v * traj.t, path.length))[0], atol=1e-12
    )
    # exactly uniform speed between the first and the last sample, at rest at both
    np.testing.assert_allclose(traj.speed[1:-1], v, rtol=1e-12)
    assert traj.speed[0] == 0 and traj.speed[-1] == 0
    # qdd is the forward difference of qd, so the corners show as huge accelerations
    np.testing.assert_allclose(traj.qdd[:-1], np.diff(traj.qd, axis=0) / planner.sample_time)
    rep = check_constraints(traj, path, RobotParams(), planner)
    assert not rep.accel_ok and np.all(rep.accel_ratio > 10)
    assert rep.max_deviation < 1e-12 and rep.max_line_speed == pytest.approx(v, rel=1e-12)
    # corner samples: the velocity turns within one sample
    t_corner = np.cumsum(path.segment_lengths)[:-1] / v
    for tc in t_corner:
        k = int(np.searchsorted(traj.t, tc))
        assert np.max(np.abs(traj.qdd[k - 1]) / 0.72) > 10


@pytest.mark.bitwise
def test_plan_trajectory_dispatch_and_errors():
    path = ObjectivePath(CHAPTER[:2])
    a = plan_trajectory(path, method="conventional")
    b = plan_conventional(path)
    np.testing.assert_array_equal(a.q, b.q)
    c = plan_trajectory(path)
    assert c.labels[0] == "line1/forward"
    with pytest.raises(ParameterError, match="method"):
        plan_trajectory(path, method="fast")
    with pytest.raises(ParameterError, match="path"):
        plan_proposed(CHAPTER)
    with pytest.raises(ParameterError, match="link_lengths"):
        plan_proposed(path, RobotParams(link_lengths=(0.1, 0.3, 0.25)))
    with pytest.raises(ParameterError, match="robot"):
        plan_conventional(path, robot="MK-3s")


def test_collinear_points_are_one_line():
    path = ObjectivePath([(0.3, 0, 0.1), (0.35, 0, 0.15), (0.4, 0, 0.2)])
    traj = plan_proposed(path)
    assert [s[0] for s in traj.segments()] == [
        "line1/forward",
        "line1/middle",
        "line1/reverse",
        "rest",
    ]
    assert path.distance(traj.x).max() <= 0.011e-3


@pytest.mark.parametrize("deg", [15.0, 1.0, 0.01, 0.0])
def test_sharp_corners_and_reversals_are_stop_points(deg):
    # a tube-sized arc would miss the vertex by rho / sin(beta/2) (3.8 rho at 15 deg) or,
    # reduced to 80 % of the segment, sit tens of mm back from it: the arm stops there instead
    b = math.radians(deg)
    a, c = np.array([0.25, 0, 0.2]), np.array([0.40, 0, 0.2])
    path = ObjectivePath([a, c, c + 0.1 * np.array([-math.cos(b), math.sin(b), 0])])
    robot, planner = RobotParams(), PlannerParams()
    plan = build_proposed_plan(path, robot, planner)
    assert plan.corners == [] and plan.stops == (1,) and plan.vertex_misses.tolist() == [0.0]
    traj = plan.sample()
    assert "corner1" not in traj.labels
    # the plan reaches the vertex: at rest there, the nearest sample is within a
    # sample's travel at the joint limits (a t_s^2 ~ 1e-7 m)
    x = traj.x
    k = int(np.argmin(np.linalg.norm(x - c, axis=1)))
    assert np.linalg.norm(x[k] - c) < 1e-6 and traj.speed[k] < 1e-3
    assert check_constraints(traj, path, robot, planner).ok
    assert_continuous(traj, np.asarray(robot.max_joint_accel))


@pytest.mark.parametrize("deg", [50.0, 60.0])
def test_acute_corners_get_small_slow_arcs_in_vertex_mode(deg):
    # corner_criterion = "vertex": r = 0.99 rho sin(beta/2) / (1 - sin(beta/2)), within 0.99 rho
    # of the vertex; the corner speed follows from (5) (centripetal joint accelerations), so
    # it falls with the radius
    b = math.radians(deg)
    a, c = np.array([0.25, 0, 0.2]), np.array([0.40, 0, 0.2])
    path = ObjectivePath([a, c, c + 0.1 * np.array([-math.cos(b), math.sin(b), 0])])
    robot, planner = RobotParams(), PlannerParams(corner_criterion="vertex")
    plan = build_proposed_plan(path, robot, planner)
    corner = plan.corners[0]
    s = math.sin(b / 2)
    assert corner.radius == pytest.approx(0.99e-3 * s / (1 - s), rel=1e-12)
    assert corner.vertex_miss == pytest.approx(0.99e-3, rel=1e-9)
    traj = plan.sample()
    # time-optimal on the arc: where it runs below v_t, some joint is at its limit, less the
    # twice-the-bulge margin that keeps (5) between grid points (topp.py)
    on = traj.labels == "corner1"
    assert traj.speed[on].min() < planner.corner_speed
    slow = on & (traj.speed < 0.99 * planner.corner_speed)
    ratio = np.abs(traj.qdd[slow]) / np.asarray(robot.max_joint_accel)
    assert slow.any() and ratio.max() >= 1 - 5e-2
    assert check_constraints(traj, path, robot, planner).ok
    assert_continuous(traj, np.asarray(robot.max_joint_accel))


def test_overlapping_arcs_are_reduced():
    # 60 deg zig-zag with 4 mm interior segments: full arcs (DB = 3 mm at rho = 2 mm) would
    # overlap; each arc is limited to 40 % of the shared segment
    pts = [
        (0.30, 0, 0.15),
        (0.34, 0, 0.15),
        (0.342, 0.003464, 0.15),
        (0.346, 0.003464, 0.15),
        (0.36, -0.02, 0.15),
    ]
    path = ObjectivePath(pts)
    planner = PlannerParams(tolerance=2e-3)
    plan = build_proposed_plan(path, RobotParams(), planner)
    seg = path.segment_lengths
    share = [0.8] + [0.4] * (len(seg) - 2) + [0.8]  # an end segment has one arc only
    full = [
        tangent_corner(*np.array(pts[k : k + 3]), planner.tolerance) for k in range(len(seg) - 1)
    ]
    for k, c in enumerate(plan.corners):
        bound = min(share[k] * seg[k], share[k + 1] * seg[k + 1])
        assert full[k].tangent_length > bound  # the full arc would not fit
        assert c.tangent_length == pytest.approx(bound, rel=1e-12)
        assert c.max_deviation < planner.tolerance
    traj = plan_proposed(path, RobotParams(), planner)
    assert check_constraints(traj, path, RobotParams(), planner).ok


# ---------------------------------------------------------------- property test
def _polyline(draw):
    n = draw(st.integers(3, 8))
    start = np.array(
        [draw(st.floats(0.28, 0.36)), draw(st.floats(-0.08, 0.08)), draw(st.floats(0.12, 0.28))]
    )
    pts = [start]
    direction = np.array([draw(st.floats(-1, 1)) for _ in range(3)])
    assume(np.linalg.norm(direction) > 0.2)
    direction /= np.linalg.norm(direction)
    for _ in range(n - 1):
        length = draw(st.floats(0.02, 0.08))
        pts.append(pts[-1] + length * direction)
        # next direction: corner angle beta in [15, 175] deg, random roll about the segment
        beta = math.radians(draw(st.floats(15, 175)))
        roll = draw(st.floats(0, 2 * math.pi))
        perp = np.cross(direction, [0.3, -0.5, 0.8])
        perp /= np.linalg.norm(perp)
        perp2 = np.cross(direction, perp)
        side = math.cos(roll) * perp + math.sin(roll) * perp2
        direction = -math.cos(beta) * direction + math.sin(beta) * side
        direction /= np.linalg.norm(direction)
    return np.array(pts)


@st.composite
def cases(draw):
    pts = _polyline(draw)
    # keep the polyline in a comfortable part of the workspace (filters, not errors)
    reach = np.hypot(np.hypot(pts[:, 0], pts[:, 1]) - 0.1, pts[:, 2])
    assume(np.all(reach < 0.46) and np.all(reach > 0.12) and np.all(pts[:, 0] > 0.12))
    v_r = draw(st.floats(0.05, 0.3))
    planner = PlannerParams(
        rated_speed=v_r,
        corner_speed=draw(st.floats(0.005, 0.04)) * min(1.0, v_r / 0.05),
        tolerance=draw(st.floats(2e-4, 2e-3)),
        sample_time=draw(st.sampled_from([5e-4, 1e-3, 2e-3])),
    )
    robot = RobotParams(max_joint_accel=[draw(st.floats(0.3, 1.5)) for _ in range(3)])
    return pts, robot, planner


#: Largest share of the examples that may end in a documented error.  The drawn polylines
#: keep to a comfortable part of the workspace, and 3 of 300 random examples raised (a
#: segment too short for its speed change): at 1 % the chance of more than 5 in 25 is
#: ~2e-7.  More than that means the property is no longer tested on most paths.
MAX_ERROR_SHARE = 0.2


def test_random_polylines_plan_within_the_constraints_or_raise_a_documented_error():
    outcomes = []

    @settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
    @given(case=cases())
    def check(case):
        pts, robot, planner = case
        try:
            path = ObjectivePath(pts)
            traj = plan_proposed(path, robot, planner)
        except (UnreachableError, SingularityError, PlanningError) as exc:
            outcomes.append(type(exc).__name__)
            return
        outcomes.append("planned")
        rep = check_constraints(traj, path, robot, planner)
        assert rep.ok, rep
        assert_continuous(traj, np.asarray(robot.max_joint_accel))
        np.testing.assert_array_equal(traj.qd[0], 0.0)
        np.testing.assert_array_equal(traj.qd[-1], 0.0)
        np.testing.assert_allclose(traj.x[-1], pts[-1], atol=1e-12)
        for label, _, _ in traj.segments():
            if label.endswith(("/forward", "/reverse")):
                assert rep.at_limit_coverage(traj, label) == 1.0, label

    check()
    errors = len(outcomes) - outcomes.count("planned")
    assert outcomes and errors <= MAX_ERROR_SHARE * len(outcomes), outcomes


@pytest.mark.bitwise  # two plans compared bit for bit (see .ci/run)
def test_a_slowdown_replans_only_the_changed_lines(monkeypatch):
    # short segments whose lines cannot join their arcs (two slowdowns): keeping the lines
    # whose end speeds and start angle did not change, and the pieces joined before the
    # slowdown, gives the same plan as re-planning and re-joining all
    import mk3s_control.planner.proposed as proposed
    from mk3s_control import Config, plan_experiment

    pts = [
        [0.35, 0.0, 0.2],
        [0.345298, 0.000599, 0.198018],
        [0.343282, 0.00135, 0.195309],
        [0.346845, 0.000764, 0.202126],
        [0.338961, -0.003564, 0.191853],
        [0.318921, -0.030354, 0.192574],
        [0.308955, -0.039416, 0.185606],
        [0.313968, -0.032602, 0.193838],
    ]
    cfg = Config(points=pts)
    calls = {"failures": 0, "lines": 0}
    pieces, plan_segment = proposed._pieces, proposed.plan_segment

    def counting_pieces(*args):
        try:
            return pieces(*args)
        except proposed._LineFailure:
            calls["failures"] += 1
            raise

    def counting_segment(*args):
        calls["lines"] += 1
        return plan_segment(*args)

    monkeypatch.setattr(proposed, "_pieces", counting_pieces)
    monkeypatch.setattr(proposed, "plan_segment", counting_segment)
    kept = plan_experiment(cfg).trajectory
    assert calls["failures"] >= 1  # the slowdown path is exercised
    kept_lines = calls["lines"]

    class Forgetful(dict):
        def __setitem__(self, key, value):
            pass

    # neither the lines planned (done) nor the pieces joined before the slowdown (chain) kept:
    # every pass re-plans and re-joins the whole path, as before either was kept
    def forgetful_pieces(problem, lines, arcs, profiles, theta1, done, chain, progress):
        return counting_pieces(problem, lines, arcs, profiles, theta1, Forgetful(), [], progress)

    monkeypatch.setattr(proposed, "_pieces", forgetful_pieces)
    calls["lines"] = 0
    again = plan_experiment(cfg).trajectory
    assert calls["lines"] > kept_lines
    np.testing.assert_array_equal(kept.q, again.q)
    np.testing.assert_array_equal(kept.labels, again.labels)


def test_a_subnormal_coordinate_plans_without_overflow():
    # found by the random-polyline test above: a y of 1.4e-314 (subnormal) gave a joint-path
    # coefficient whose discarded branch in the optimal middle piece overflowed (a warning,
    # an error under the suite's filters); the path itself is an ordinary one
    pts = [
        [0.3125, 0.0, 0.25],
        [0.3125, 1.39067116e-314, 0.3125],
        [0.32637097, 0.00832258, 0.2521296],
    ]
    robot = RobotParams(max_joint_accel=(1.0, 1.0, 1.0))
    planner = PlannerParams(
        rated_speed=0.25,
        corner_speed=0.03125,
        tolerance=0.001953125,
        sample_time=0.0005,
        conventional_speed=0.05,
        via_spacing=0.001,
    )
    path = ObjectivePath(pts)
    traj = plan_proposed(path, robot, planner)
    assert check_constraints(traj, path, robot, planner).ok
