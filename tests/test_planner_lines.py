import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mk3s_control import ParameterError, forward_kinematics, inverse_kinematics, jacobian
from mk3s_control.models.kinematics import Arm
from mk3s_control.planner import PlanningError
from mk3s_control.planner.lines import plan_line, via_point_run, via_step_time
from mk3s_control.slack import PLAN_RTOL, within

LINKS = (0.10, 0.25, 0.25)
AMAX = np.array([0.72, 0.72, 0.72])


def eq12(dq, qd, t):
    return 2 * (np.asarray(dq) - np.asarray(qd) * t) / t**2


@pytest.mark.parametrize(
    "dq, qd, j",
    [
        # one joint dominates and accelerates: eq. (10), printed form for dq > 0
        ([2e-3, 1e-4, -1e-4], [0.05, 0.0, 0.0], 0),
        # dominant negative step: eq. (10) with the sign corrected (docs/chapter.md#eq10)
        ([1e-4, -3e-3, 2e-4], [0.0, -0.02, 0.001], 1),
        ([0.0, 0.0, -1e-3], [0.0, 0.0, 0.0], 2),
    ],
)
def test_step_time_is_corrected_eq10_when_one_joint_dominates(dq, qd, j):
    a = AMAX[j]
    d, w = dq[j], qd[j]
    if d > 0:
        expect = (math.sqrt(w * w + 2 * a * d) - w) / a
    else:
        expect = (math.sqrt(w * w - 2 * a * d) + w) / a
    t = via_step_time(dq, qd, AMAX)
    assert t == pytest.approx(expect, rel=1e-12)
    assert abs(eq12(dq, qd, t)[j]) == pytest.approx(a, rel=1e-12)


def test_step_time_respects_a_braking_joint():
    # joint 2 moves fast towards a tiny step: eq. (11) alone (the max of eq. 10 over joints)
    # would ask it to brake harder than its limit
    dq, qd = np.array([3e-3, 1e-4, 0.0]), np.array([0.0, 0.06, 0.0])
    t11 = math.sqrt(2 * 3e-3 / 0.72)
    assert abs(eq12(dq, qd, t11)[1]) > 0.72
    t = via_step_time(dq, qd, AMAX)
    assert t > t11
    acc = eq12(dq, qd, t)
    assert within(np.abs(acc), AMAX, PLAN_RTOL)
    assert np.max(np.abs(acc) / AMAX) == pytest.approx(1.0, rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    dq=st.lists(st.floats(-5e-3, 5e-3), min_size=3, max_size=3),
    qd=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
    amax=st.lists(st.floats(0.1, 3.0), min_size=3, max_size=3),
)
def test_step_time_is_the_smallest_feasible_time(dq, qd, amax):
    # Steps below 1 urad make eq. (12)'s dq - qd t cancel catastrophically (t ~ 2 dq / qd,
    # relative rounding ~ eps |qd| t / |dq - qd t|, 1.5e-7 was seen at dq = 1e-9 rad); the
    # planner's via steps are ~1e-3 rad (1 mm spacing), so test the realistic range.
    if max(abs(x) for x in dq) < 1e-6:
        return
    amax = np.array(amax)
    t = via_step_time(dq, qd, amax)
    ratio = np.abs(eq12(dq, qd, t)) / amax
    # feasible, one joint at its limit (rounding of a quadratic root: relative 1e-9)
    assert ratio.max() <= 1 + 1e-9
    assert ratio.max() >= 1 - 1e-9
    # nothing shorter is feasible: a dense scan of (0, t) finds no feasible time
    ts = t * np.linspace(1e-3, 1 - 1e-7, 4001)
    r = np.abs(eq12(np.array(dq)[None, :], np.array(qd)[None, :], ts[:, None])) / amax
    assert np.all(r.max(axis=1) > 1 - 1e-9)


def test_via_point_run_hits_every_via_point_with_continuous_velocity():
    x = np.linspace([0.35, 0, 0.1], [0.41, 0.1, 0.15], 41)
    q = inverse_kinematics(x, LINKS)
    run = via_point_run(q, np.zeros(3), AMAX, LINKS)
    ends = run.starts + run.step_durations
    q_end, qd_end, _ = run.evaluate(ends[:-1] - 1e-15)
    q_next, qd_next, _ = run.evaluate(run.starts[1:])
    np.testing.assert_allclose(q_next, q[1:-1], atol=1e-12)  # eq. (14) reaches theta(k+1)
    np.testing.assert_allclose(q_end, q_next, atol=1e-12)
    np.testing.assert_allclose(qd_end, qd_next, atol=1e-12)  # eq. (13)
    assert np.all(np.max(np.abs(run.qdd) / AMAX, axis=1) == pytest.approx(1.0, rel=1e-12))


def test_joint_motion_matches_finite_differences():
    # a smooth Cartesian curve; qd, qdd from eq. (2) and its derivative against central
    # differences of IK (h = 1e-4 s: truncation ~h^2 q''' ~ 1e-8, rounding ~1e-16/h^2 ~ 1e-8)
    def curve(t):
        x = np.stack([0.35 + 0.05 * np.sin(t), 0.1 * np.cos(2 * t), 0.2 + 0.03 * t], axis=-1)
        xd = np.stack([0.05 * np.cos(t), -0.2 * np.sin(2 * t), 0.03 + 0 * t], axis=-1)
        xdd = np.stack([-0.05 * np.sin(t), -0.4 * np.cos(2 * t), 0 * t], axis=-1)
        return x, xd, xdd

    t = np.linspace(0, 3, 7)
    h = 1e-4
    q, qd, qdd = Arm(LINKS).joint_motion(*curve(t), "up", 0.0)
    qm = inverse_kinematics(curve(t - h)[0], LINKS)
    qp = inverse_kinematics(curve(t + h)[0], LINKS)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(qdd, (qp - 2 * q + qm) / h**2, atol=1e-5)


LINE = dict(
    accel_max=AMAX,
    link_lengths=LINKS,
    elbow="up",
    rated_speed=0.15,
    tolerance=1e-3,
    via_spacing=1e-3,
    theta1_ref=0.0,
)


def _sample(plan, n=2000):
    out = []
    for p in plan.pieces:
        q, qd, qdd = p.evaluate(np.linspace(0, p.duration, n))
        out.append((p, q, qd, qdd))
    return out


@pytest.mark.parametrize(
    "p1, p2, v1, v2, short",
    [
        ((0.35, 0, 0.1), (0.41, 0.1, 0.15), 0.0, 0.0, False),
        ((0.30, -0.1, 0.2), (0.30, 0.15, 0.25), 0.02, 0.015, False),
        # too short to reach v_r = 0.15 m/s: forward and reverse meet
        ((0.35, 0, 0.1), (0.37, 0.01, 0.11), 0.0, 0.02, True),
    ],
)
def test_plan_line_pieces_are_continuous_and_within_limits(p1, p2, v1, v2, short):
    p1, p2 = np.array(p1), np.array(p2)
    plan = plan_line(p1, p2, v1, v2, label="line1", **LINE)
    labels = [p.label for p in plan.pieces]
    assert "line1/middle" in labels
    # short: the runs are cut below v_r and the middle piece joins them there
    assert (plan.line_speed < 0.999 * 0.15) == short
    assert within(plan.line_speed, 0.15 * (1 - 1e-5), PLAN_RTOL)
    assert plan.middle_profile.speed.max() == plan.line_speed
    samples = _sample(plan)
    u = (p2 - p1) / np.linalg.norm(p2 - p1)
    for p, q, qd, qdd in samples:
        assert within(np.abs(qdd), AMAX, PLAN_RTOL), p.label
        x = forward_kinematics(q, LINKS)
        w = x - p1
        dev = np.linalg.norm(w - np.outer(w @ u, u), axis=1)
        # via_deviation is measured at 8 points per step; a smooth bump sampled that densely
        # is underestimated by a few per cent at most (1/64 for a parabola)
        assert dev.max() <= 1.1 * (plan.via_deviation + plan.blend_deviation) + 1e-12
        assert dev.max() <= 0.011e-3  # 1 % of rho (plus the tiny blend bound)
        speed = np.linalg.norm(np.einsum("nij,nj->ni", jacobian(q, LINKS), qd), axis=1)
        assert speed.max() <= plan.line_speed * (1 + 1e-6)
    # junctions: position and velocity continuous
    for (pa, qa, qda, _), (_pb, qb, qdb, _) in zip(samples[:-1], samples[1:], strict=True):
        np.testing.assert_allclose(qa[-1], qb[0], atol=1e-12, err_msg=pa.label)
        np.testing.assert_allclose(qda[-1], qdb[0], atol=1e-12, err_msg=pa.label)
    # ends at the given speeds along the line
    q0, qd0 = plan.pieces[0].start()
    q1, qd1 = plan.pieces[-1].end()
    np.testing.assert_allclose(jacobian(q0, LINKS) @ qd0, v1 * u, atol=1e-12)
    np.testing.assert_allclose(jacobian(q1, LINKS) @ qd1, v2 * u, atol=1e-12)
    np.testing.assert_allclose(forward_kinematics(q1, LINKS), p2, atol=1e-12)


@pytest.mark.parametrize(
    "tolerance, via_spacing, fallback, labels",
    [
        # 6 halvings of 0.1 m leave 1.56 mm, where the forward run still goes over its 1 um
        # budget (1 % of rho): it is cut where it would, and the middle piece starts there
        (1e-4, 0.1, ("forward",), ["forward", "middle", "reverse"]),
        # a 5 m spacing: two via steps, off the line from the first sub-step; the middle
        # piece is the whole line, from rest to rest
        (1e-3, 10.0, ("forward", "reverse"), ["middle"]),
    ],
    ids=["forward run cut", "whole line"],
)
def test_via_runs_that_would_leave_the_tube_give_way_to_the_middle_piece(
    tolerance, via_spacing, fallback, labels
):
    # departure 5 of planner.lines: the time-optimal fallback
    p1, p2 = np.array([0.35, 0, 0.1]), np.array([0.41, 0.1, 0.15])
    args = dict(LINE, tolerance=tolerance, via_spacing=via_spacing)
    plan = plan_line(p1, p2, 0.0, 0.0, label="line1", **args)
    assert plan.fallback == fallback
    assert [p.label for p in plan.pieces] == [f"line1/{name}" for name in labels]
    assert within(plan.via_deviation, 0.01 * tolerance, PLAN_RTOL)
    u = (p2 - p1) / np.linalg.norm(p2 - p1)
    samples = _sample(plan)
    for p, q, qd, qdd in samples:
        assert within(np.abs(qdd), AMAX, PLAN_RTOL), p.label
        w = forward_kinematics(q, LINKS) - p1
        dev = np.linalg.norm(w - np.outer(w @ u, u), axis=1)
        assert dev.max() <= 0.011 * tolerance, p.label
        speed = np.linalg.norm(np.einsum("nij,nj->ni", jacobian(q, LINKS), qd), axis=1)
        assert within(speed.max(), 0.15, PLAN_RTOL)
    for (pa, qa, qda, _), (_pb, qb, qdb, _) in zip(samples[:-1], samples[1:], strict=True):
        np.testing.assert_allclose(qa[-1], qb[0], atol=1e-12, err_msg=pa.label)
        np.testing.assert_allclose(qda[-1], qdb[0], atol=1e-12, err_msg=pa.label)
    q0, qd0 = plan.pieces[0].start()
    q1, qd1 = plan.pieces[-1].end()
    np.testing.assert_allclose(forward_kinematics(q0, LINKS), p1, atol=1e-12)
    np.testing.assert_allclose(forward_kinematics(q1, LINKS), p2, atol=1e-12)
    np.testing.assert_allclose(np.concatenate([qd0, qd1]), 0.0, atol=1e-12)
    # the fallback is time-optimal along the line: within 1 % of the via pieces at 1 mm
    # (measured 0.17 % and 0.95 %: the middle piece's grid is first order in time)
    duration = sum(p.duration for p in plan.pieces)
    reference = plan_line(p1, p2, 0.0, 0.0, label="line1", **dict(args, via_spacing=1e-3))
    assert reference.fallback == ()
    assert duration <= 1.01 * sum(p.duration for p in reference.pieces)


def test_plan_line_too_short_to_change_speed():
    # 0.1 mm cannot take the end effector from rest to 0.1 m/s at 0.72 rad/s^2
    with pytest.raises(PlanningError, match=r"line7 from \[0\.35, 0\.0, 0\.1\] to \[0\.3501"):
        plan_line(
            np.array([0.35, 0, 0.1]),
            np.array([0.3501, 0, 0.1]),
            0.0,
            0.1,
            label="line7",
            **LINE,
        )


def test_plan_line_invalid_arguments():
    with pytest.raises(ParameterError, match="v1"):
        plan_line(np.array([0.35, 0, 0.1]), np.array([0.4, 0, 0.1]), -1.0, 0.0, label="l", **LINE)
    with pytest.raises(ParameterError, match="differ"):
        plan_line(np.array([0.35, 0, 0.1]), np.array([0.35, 0, 0.1]), 0, 0, label="l", **LINE)
    with pytest.raises(ParameterError, match="all zero"):
        via_step_time([0, 0, 0], [0, 0, 0], AMAX)
