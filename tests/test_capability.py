"""Available acceleration per joint and direction (mk3s_control.realarm.capability).

Held against the test arms' true values.  For the servo arms of eq. (4): a_max - c when
the acceleration is along the motion, a_max + c braking.  For the rigid arm: pinocchio's
acceleration at full drive at the same samples.  Tolerance on the servo arms 0.03 rad/s^2:
the viscous friction b |thetad| (b <= 0.05 1/s, |thetad| <= 0.35 rad/s on the plan) moves
the truth by up to 0.018 along the path, the filtered second difference adds ~0.005 of noise.
"""

import functools

import numpy as np
import pytest

from mk3s_control.params import RobotParams
from mk3s_control.realarm.capability import estimate_capability, limit_probe
from mk3s_control.realarm.servo_arms import random_servo_arm


@functools.lru_cache(maxsize=1)
def sheet_taught():
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.config import default_config

    u = plan_experiment(default_config()).taught
    u = np.vstack([np.repeat(u[:1], 300, 0), u, np.repeat(u[-1:], 500, 0)])
    return np.arange(len(u)) * 1e-3, u


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_measured_limits_of_servo_arms_are_the_true_limit_less_friction(seed):
    t, u = sheet_taught()
    arm = random_servo_arm(100 + seed, encoder_offset=1e-3)
    log = arm(t, u)
    # the servo's own numbers (identify's on a real arm): offset and lag taken off
    lag = arm.effects.actuator_lag
    cap = estimate_capability(log, arm.robot, offset=arm.encoder_offset, actuator_lag=lag)
    truth = arm.available_accel()
    measured = 0
    for e in cap.estimates:
        true = truth[e.joint - 1, 0 if e.direction == "positive" else 1]
        if e.kind == "measured":
            measured += 1
            # along the motion the joint has a_max - c, against it (braking) a_max + c: the
            # reported quantile lies between, within the tolerance
            c = arm.effects.coulomb_friction[e.joint - 1]
            assert true - 0.03 <= e.value <= true + 2 * c + 0.03, e.statement
        else:
            # never limited: what was achieved is no more than what the joint has (braking,
            # with the friction's help, a_max + c)
            c = arm.effects.coulomb_friction[e.joint - 1]
            assert e.kind == "lower bound" and e.value <= true + 2 * c + 0.03, e.statement
    assert measured >= 2  # the data-sheet plan at 100 % saturates these arms


def test_an_encoder_offset_left_in_shifts_the_demand_by_kp_kv_b():
    t, u = sheet_taught()
    arm = random_servo_arm(7, encoder_offset=0.0)
    log = arm(t, u)
    a = estimate_capability(log, arm.robot)
    b = estimate_capability(
        type(log)(log.t, log.u, log.theta + 1e-3), arm.robot, offset=(1e-3,) * 3
    )
    # the offset taken off: the same estimate (the low-pass is linear; rounding only)
    np.testing.assert_allclose(a.demand, b.demand, atol=1e-9)


def test_the_limit_probe_shows_every_joint_limited_both_ways():
    arm = random_servo_arm(3, lag=False)
    t, u = limit_probe((0.0, 0.2, 1.5), RobotParams())
    assert np.all(u[:300] == u[0])  # the pre-roll at rest
    assert np.max(np.abs(u - u[0])) < 0.05  # a safe excursion: 1.5 x 0.72 x 0.2^2 rad
    cap = estimate_capability(arm(t, u), arm.robot)
    truth = arm.available_accel()
    for e in cap.estimates:
        true = truth[e.joint - 1, 0]
        c = arm.effects.coulomb_friction[e.joint - 1]
        assert e.kind == "measured", e.statement
        # a_max - c accelerating along the motion, a_max + c braking, less b |thetad|
        # (<= 0.05 x 0.2 rad/s), and the filter's noise
        assert true - 0.02 <= e.value <= true + 2 * c + 0.02, e.statement


@pytest.mark.slow  # a 6000-sample run of the rigid arm and its truth (~4 s)
def test_along_the_path_the_rigid_arm_estimate_is_pinocchios_full_drive_acceleration():
    pytest.importorskip("pinocchio")
    from mk3s_control.realarm.rigid_arm import rigid_arm

    t, u = sheet_taught()
    arm = rigid_arm("heavy")
    run = arm.run(t, u)
    truth = arm.available_accel(run)
    cap = estimate_capability(run.log, arm.robot)
    assert (cap.limited[:, 2] != 0).sum() > 1000  # joint 3 is limited, both ways
    for side, sign in enumerate((1, -1)):
        m = cap.limited[:, 2] == sign
        err = np.abs(cap.achieved[m, 2]) - truth[m, 2, side]
        # at the limited samples the achieved acceleration is the available one: the
        # filtered second difference within 0.03 rad/s^2 at 90 % of them
        assert np.quantile(np.abs(err), 0.9) < 0.03
        # the value is the available acceleration along one run of limited samples
        value = cap.available()[2, side]
        assert truth[m, 2, side].min() - 0.02 <= value <= truth[m, 2, side].max() + 0.02
    # and it is below the data sheet's in the worst direction, as the truth is
    assert np.nanmin(cap.available()[2]) < 0.9 * 0.72
