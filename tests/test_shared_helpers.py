"""The helpers written once and shared: corner angle, arc, walk, runs, ZOH step, arc error.

Each is checked against an independent computation (closed forms of
hand-made cases, python-control, a simulation), and the modules that use
them are checked to agree with each other exactly, since they now call the
same function.
"""

import math

import control
import numpy as np
import pytest
import scipy.linalg

from mk3s_control import CompensatorPoles, ParameterError, RobotParams, servo_tf, tracking_tf
from mk3s_control.closedloop.loop import arc_error_estimate
from mk3s_control.models.kinematics import Arm
from mk3s_control.models.servo import arm_servo_ss, joint_zoh
from mk3s_control.planner import (
    ObjectivePath,
    PlannerParams,
    PlanningProblem,
    build_proposed_plan,
    plan_proposed,
)
from mk3s_control.planner.corners import corner_angle, tangent_corner
from mk3s_control.planner.geometry import ArcPiece, StraightPiece, angle_at, angle_between
from mk3s_control.runs import true_runs, value_runs

CHAPTER = [(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3), (0.35, 0, 0.35)]


def _rotation(seed=0):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q


# ------------------------------------------------------------------ corner angle
@pytest.mark.parametrize("theta", [1e-8, 1e-3, 0.1, math.pi / 3, math.pi / 2, 2.5, math.pi - 1e-7])
def test_angle_between_is_the_closed_form_angle_of_hand_made_vectors(theta):
    # u along x, w at angle theta in the xy plane, both rotated by the same rotation:
    # the angle is theta exactly (atan2 keeps ~1 ulp relative precision even near 0 and pi)
    rot = _rotation()
    u = rot @ np.array([1.0, 0.0, 0.0])
    w = rot @ np.array([math.cos(theta), math.sin(theta), 0.0])
    assert angle_between(u, w) == pytest.approx(theta, rel=1e-13, abs=1e-15)


@pytest.mark.parametrize(("ab", "bc"), [(1.0, 1.0), (0.01, 3.0), (2.0, 0.5)])
def test_angle_at_does_not_depend_on_the_side_lengths(ab, bc):
    b = np.array([0.3, -0.1, 0.2])
    beta = 1.1
    a = b + ab * np.array([1.0, 0.0, 0.0])
    c = b + bc * np.array([math.cos(beta), 0.0, math.sin(beta)])
    assert angle_at(a, b, c) == pytest.approx(beta, rel=1e-14)
    assert corner_angle(a, b, c) == angle_at(a, b, c)  # the validated entry, same function


def test_one_corner_angle_for_the_path_the_corners_and_the_planner():
    path = ObjectivePath(CHAPTER)
    plan = build_proposed_plan(path)
    pts = np.asarray(CHAPTER, dtype=float)
    for k, corner in enumerate(plan.corners):
        a, b, c = pts[k], pts[k + 1], pts[k + 2]
        # one formula: identical floats, not just close ones
        assert path.corner_angles[k] == corner.beta == corner_angle(a, b, c)
        assert tangent_corner(a, b, c, 1e-3).beta == corner.beta


# ------------------------------------------------------------------ arc and walk
def test_arc_points_lie_on_the_circle_from_d_to_e():
    corner = tangent_corner([0.35, 0, 0.1], [0.41, 0.1, 0.15], [0.28, -0.1, 0.3], 1e-3)
    arc = corner.arc
    phi = np.linspace(0.0, arc.angle, 101)
    x, tangent, normal = arc.points(phi)
    np.testing.assert_allclose(
        np.linalg.norm(x - corner.centre, axis=1), corner.radius, rtol=1e-12
    )
    # e1 = (D - G) / r is orthogonal to e2 only to ~eps |G| / r ~ 1e-16 * 0.5 m / 2 mm: 1e-12
    np.testing.assert_allclose(np.linalg.norm(tangent, axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(normal, (corner.centre - x) / corner.radius, atol=1e-11)
    np.testing.assert_allclose(np.sum(tangent * normal, axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(x[0], corner.D, atol=1e-15)
    np.testing.assert_allclose(x[-1], corner.E, atol=1e-12)
    assert arc.length == pytest.approx(corner.arc_length, rel=1e-15)


def test_arc_motion_derivatives_match_central_differences():
    corner = tangent_corner([0.35, 0, 0.1], [0.41, 0.1, 0.15], [0.28, -0.1, 0.3], 1e-3)
    omega = 8.0
    motion = corner.arc.motion(omega)
    t = np.linspace(0.0, 0.2, 9)
    h = 1e-5  # truncation h^2 r omega^3 ~ 1e-10, rounding 1e-16 / h ~ 1e-11
    x, xd, xdd = motion(t)
    xp, xdp, _ = motion(t + h)
    xm, xdm, _ = motion(t - h)
    np.testing.assert_allclose(xd, (xp - xm) / (2 * h), atol=1e-9)
    np.testing.assert_allclose(xdd, (xdp - xdm) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(xd, axis=1), corner.radius * omega, rtol=1e-13)


def test_walk_chains_the_lines_and_arcs_of_the_plan():
    plan = build_proposed_plan(ObjectivePath(CHAPTER))
    pieces = plan.path_pieces
    assert [p.label for p in pieces] == [
        "line1", "corner1", "line2", "corner2", "line3"
    ]  # fmt: skip
    assert isinstance(pieces[0], StraightPiece) and isinstance(pieces[1], ArcPiece)
    np.testing.assert_array_equal(pieces[0].start, CHAPTER[0])
    np.testing.assert_array_equal(pieces[-1].end, CHAPTER[-1])
    for k, corner in enumerate(plan.corners):
        line_in, arc, line_out = pieces[2 * k], pieces[2 * k + 1], pieces[2 * k + 2]
        assert line_in.end is corner.D and line_out.start is corner.E
        # the path is continuous and has a continuous tangent at every junction
        x0, t0, _ = arc.points(np.array([0.0]))
        x1, t1, _ = arc.points(np.array([arc.length]))
        np.testing.assert_allclose(x0[0], line_in.end, atol=1e-15)
        np.testing.assert_allclose(x1[0], line_out.start, atol=1e-12)
        np.testing.assert_allclose(t0[0], line_in.direction, atol=1e-12)
        np.testing.assert_allclose(t1[0], line_out.direction, atol=1e-12)
    # each plan piece belongs to the path piece of its label
    assert {p.label.split("/")[0] for p in plan.pieces} == {p.label for p in pieces}


@pytest.mark.parametrize("kind", ["line", "arc"])
def test_path_pieces_are_parameterised_by_arc_length(kind):
    plan = build_proposed_plan(ObjectivePath(CHAPTER))
    piece = plan.path_pieces[0 if kind == "line" else 1]
    s = np.linspace(0.0, piece.length, 11)
    x, x1, x2 = piece.points(s)
    # |dx/ds| = 1, to the arc frame's orthogonality (see test_arc_points_lie_on_the_circle...)
    np.testing.assert_allclose(np.linalg.norm(x1, axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.sum(x1 * x2, axis=1), 0.0, atol=1e-10)
    # chords between neighbouring points: ds on a line, 2 r sin(ds / 2r) on an arc
    chord = np.linalg.norm(np.diff(x, axis=0), axis=1)
    ds = np.diff(s)
    if kind == "arc":
        r = piece.arc.radius
        np.testing.assert_allclose(np.linalg.norm(x2, axis=1), 1 / r, rtol=1e-12)
        ds = 2 * r * np.sin(ds / (2 * r))
    np.testing.assert_allclose(chord, ds, rtol=1e-9)  # differences of ~0.4 m coordinates


# ------------------------------------------------------------------ problem
def test_planning_problem_checks_once_and_names_the_argument():
    path = ObjectivePath(CHAPTER)
    problem = PlanningProblem(path, RobotParams(), PlannerParams())
    assert problem.elbow == "up" and problem.arm.link_lengths == path.link_lengths
    with pytest.raises(ValueError, match="read-only"):
        problem.accel_max[0] = 1.0
    for args, match in (
        (("path", RobotParams(), PlannerParams()), "path must be an ObjectivePath"),
        ((path, "robot", PlannerParams()), "robot must be a RobotParams"),
        ((path, RobotParams(), "planner"), "planner must be a PlannerParams"),
        ((path, RobotParams(link_lengths=(0.1, 0.25, 0.26)), PlannerParams()), "link_lengths"),
    ):
        with pytest.raises(ParameterError, match=match):
            PlanningProblem(*args)


# ------------------------------------------------------------------ runs
def _naive_true_runs(mask):
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if not m and start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, len(mask)))
    return out


@pytest.mark.parametrize(
    "mask",
    [
        [],
        [True],
        [False],
        [True] * 5,
        [False] * 5,
        [True, False, False, False],
        [False, False, False, True],
        [True, False, True, False, True],
        [False, True, True, False, True, True, True, False],
    ],
)
def test_true_runs_on_hand_made_masks(mask):
    assert true_runs(mask) == _naive_true_runs(mask)
    assert true_runs(np.array(mask, dtype=bool)) == _naive_true_runs(mask)


def test_true_runs_on_random_masks_against_a_loop():
    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 100):
        for _ in range(20):
            mask = rng.random(n) < 0.5
            assert true_runs(mask) == _naive_true_runs(mask.tolist())


def test_value_runs_split_where_any_column_changes():
    labels = ["a", "a", "a", "b", "b", "b"]
    flags = [1, 1, 2, 2, 2, 1]
    assert value_runs(labels) == [(0, 3), (3, 6)]
    assert value_runs(labels, flags) == [(0, 2), (2, 3), (3, 5), (5, 6)]
    assert value_runs([]) == []
    assert value_runs([7]) == [(0, 1)]


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: true_runs([[True, False]]), "one-dimensional"),
        (lambda: value_runs([1, 2], [1]), "one length"),
        (lambda: value_runs(), "at least one"),
    ],
)
def test_runs_errors(call, match):
    with pytest.raises(ParameterError, match=match):
        call()


# ------------------------------------------------------------------ ZOH step
@pytest.mark.parametrize(
    ("kp", "kv", "dt"), [(15.0, 15.0, 1e-3), (5.0, 30.0, 2e-3), (40.0, 8.0, 5e-4)]
)
def test_joint_zoh_is_the_exact_zoh_of_eq4(kp, kv, dt):
    phi, gam = joint_zoh(kp, kv, dt)
    # independent: the matrix exponential of the augmented system [[A, B], [0, 0]] dt
    aug = np.zeros((3, 3))
    aug[:2, :2] = [[0.0, 1.0], [-kp * kv, -kv]]
    aug[1, 2] = kp * kv
    e = scipy.linalg.expm(aug * dt)
    np.testing.assert_allclose(phi, e[:2, :2], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(gam, e[:2, 2], rtol=1e-13, atol=1e-18)
    # the held step reaches the DC gain 1: (I - Phi)^-1 Gamma = (1, 0)
    np.testing.assert_allclose(np.linalg.solve(np.eye(2) - phi, gam), [1.0, 0.0], atol=1e-9)
    assert not phi.flags.writeable and joint_zoh(kp, kv, dt)[0] is phi  # cached, shared


def test_sampled_arm_model_is_python_controls_zoh_of_the_arm():
    kp, kv, dt = (15.0, 30.0, 5.0), (15.0, 10.0, 30.0), 1e-3
    ours = arm_servo_ss(kp, kv, dt)
    ref = control.sample_system(arm_servo_ss(kp, kv), dt, method="zoh")
    np.testing.assert_allclose(ours.A, ref.A, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ours.B, ref.B, rtol=1e-12, atol=1e-18)
    assert ours.dt == dt and ours.state_labels == ref.state_labels


# ------------------------------------------------------------------ arc error estimate
def _simulated_arc_error(plan, chains, arm, periods=6):
    """Steady-state tracking error of each arc's full circle through the joint chains [m].

    Independent of the estimate: exact inverse kinematics of the circle (no
    linearisation), each joint through its own chain by python-control,
    the error measured in Cartesian space over the last period.
    """
    worst = 0.0
    for corner, prof in zip(plan.corners, plan.arc_profiles, strict=True):
        arc = corner.arc
        omega = prof.length / prof.duration / corner.radius  # the arc's mean speed
        period = 2 * math.pi / omega
        t = np.arange(0.0, periods * period, 5e-4)
        c, s = np.cos(omega * t)[:, None], np.sin(omega * t)[:, None]
        x = arc.centre + corner.radius * (c * arc.e1 + s * arc.e2)
        q = arm.inverse(x, "up")
        y = np.column_stack(
            [
                control.forced_response(control.ss(h), t, q[:, j]).outputs
                for j, h in enumerate(chains)
            ]
        )
        last = t > (periods - 1) * period  # transients of the start decay within 5 periods
        worst = max(worst, float(np.linalg.norm(arm.forward(y[last]) - x[last], axis=1).max()))
    return worst


@pytest.mark.parametrize(
    ("kind", "kp", "kv"),
    [
        ("none", (10.0, 15.0, 22.0), (12.0, 15.0, 20.0)),
        ("goto", (15.0, 15.0, 15.0), (8.0, 15.0, 30.0)),  # T depends on Kv only
    ],
)
def test_arc_error_estimate_uses_each_joints_gains(kind, kp, kv):
    path, robot, planner = ObjectivePath(CHAPTER), RobotParams(), PlannerParams()
    traj = plan_proposed(path, robot, planner)
    plan = build_proposed_plan(path, robot, planner)
    real = RobotParams(position_gain=kp, velocity_gain=kv)
    poles = CompensatorPoles()
    chains = [
        tracking_tf(p, v, poles.mu1, poles.mu2, poles.gamma) if kind == "goto" else servo_tf(p, v)
        for p, v in zip(kp, kv, strict=True)
    ]
    est = arc_error_estimate(traj, robot, compensator=kind, poles=poles, real_robot=real)
    sim = _simulated_arc_error(plan, chains, Arm(robot.link_lengths))
    # the estimate is first order in r / (distance from the shoulder) ~ 2 mm / 0.3 m: 1 %
    assert est == pytest.approx(sim, rel=1e-2)
    # joint 1's chain alone is off by more than that for these gains
    joint1 = max(
        c.radius * abs(1 - chains[0](1j * p.length / p.duration / c.radius))
        for c, p in zip(plan.corners, plan.arc_profiles, strict=True)
    )
    assert abs(joint1 / sim - 1) > 1.5e-2


@pytest.mark.parametrize("kind", ["goto", "none"])
def test_arc_error_estimate_with_equal_joints_is_the_circle_formula(kind):
    path, robot, planner = ObjectivePath(CHAPTER), RobotParams(), PlannerParams()
    traj = plan_proposed(path, robot, planner)
    plan = build_proposed_plan(path, robot, planner)
    h = tracking_tf(15.0, 15.0) if kind == "goto" else servo_tf(15.0, 15.0)
    # r |1 - H(j v / r)| from the planner's own corner geometry and mean arc speeds
    expected = max(
        c.radius * abs(1 - h(1j * p.length / p.duration / c.radius))
        for c, p in zip(plan.corners, plan.arc_profiles, strict=True)
    )
    # the estimate measures r and the mean speed on the sampled plan (the samples on the arc
    # against its exact duration: within a sample of ~200 per arc, and |1 - H| ~ w)
    assert arc_error_estimate(traj, robot, compensator=kind) == pytest.approx(expected, rel=1e-2)
    assert arc_error_estimate(traj, robot, compensator="inverse") == 0.0
    with pytest.raises(ParameterError, match="compensator"):
        arc_error_estimate(traj, robot, compensator="bogus")


# ------------------------------------------------------------------ results and plans
def test_experiment_result_reads_the_plan_through():
    from mk3s_control.closedloop.experiment import run_experiment

    res = run_experiment()
    plan = res.plan
    for name in ("config", "method", "path", "planning_robot", "trajectory", "constraints"):
        assert getattr(res, name) is getattr(plan, name), name
    assert res.metrics.motion_time_s == pytest.approx(plan.trajectory.duration, abs=1e-12)


def test_time_optimal_refuses_a_plan_of_another_problem():
    pytest.importorskip("toppra")
    from mk3s_control.optimal import time_optimal

    path, robot = ObjectivePath(CHAPTER), RobotParams()
    plan = build_proposed_plan(path, robot, PlannerParams())
    with pytest.raises(ParameterError, match="another path, robot or planner"):
        time_optimal(path, robot, PlannerParams(tolerance=5e-4), gridpoints=100, plan=plan)
    with pytest.raises(ParameterError, match="ProposedPlan"):
        time_optimal(path, robot, PlannerParams(), gridpoints=100, plan="plan")
