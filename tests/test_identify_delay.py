"""Issue 19's demands on identify: a lag-free servo's delay exact, an encoder offset fitted.

The arms are held-out servo arms (mk3s_control.realarm.servo_arms.random_servo_arm): gains
up to +-15 % off, delays 0-3 samples, Coulomb and viscous friction, a 2^20-count encoder
with noise; lag-free here (a lag and a delay differ only at fourth order, see identify).
"""

import functools

import numpy as np
import pytest

from mk3s_control.io.runlog import RunLog
from mk3s_control.realarm.identify import identify_joint, identify_servos
from mk3s_control.realarm.servo_arms import random_servo_arm


@functools.lru_cache(maxsize=2)
def taught(kind):
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.config import default_config

    # "headroom": planned below the limit (linear); "sheet": at 100 % of it (saturates)
    cfg = default_config()
    if kind == "headroom":
        cfg = cfg.replace(kind="goto", accel_headroom=1.25)
    u = plan_experiment(cfg).taught
    u = np.vstack([np.repeat(u[:1], 300, 0), u, np.repeat(u[-1:], 500, 0)])
    return np.arange(len(u)) * 1e-3, u


def check(arm, fit):
    assert fit.input_delay == arm.input_delay
    # gains: the noise and the friction's model leave well under 1 %
    np.testing.assert_allclose(fit.position_gain, arm.position_gain, rtol=0.01)


@pytest.mark.parametrize(
    "seed",
    [1, pytest.param(2, marks=pytest.mark.slow)],  # slow: ~15 s, delays 0, 2, 1
)
def test_a_lag_free_servos_delay_is_exact(seed):
    t, u = taught("headroom")
    arm = random_servo_arm(seed, lag=False)
    check(arm, identify_servos(arm(t, u)))


# seeds 0, 4 and 5 each ended in a false optimum or a refusal before the saturating fit's
# starts were fixed (identify's docstring); 1 and 3 pass as well (~20 s each, left out)
@pytest.mark.slow  # 3 fits of saturating logs, ~15-35 s each
@pytest.mark.parametrize("seed", [0, 4, 5])
def test_a_lag_free_servos_delay_is_exact_on_the_saturating_data_sheet_plan(seed):
    t, u = taught("sheet")
    arm = random_servo_arm(seed, lag=False)
    fit = identify_servos(arm(t, u))
    check(arm, fit)
    assert any(j.max_joint_accel is not None for j in fit.joints)


def test_an_encoder_offset_on_one_joint_is_fitted_and_stays_out_of_its_gains_and_delay():
    t, u = taught("headroom")
    arm = random_servo_arm(2, lag=False)
    log = arm(t, u)
    j = 0
    plain = identify_joint(log.u[:, j], log.theta[:, j], log.sample_time, joint=1)
    shifted = identify_joint(log.u[:, j], log.theta[:, j] - 1e-3, log.sample_time, joint=1)
    # the offset enters the model linearly and is projected out: the same fit, rounding only
    assert shifted.input_delay == plain.input_delay == arm.input_delay[j]
    assert shifted.position_gain == pytest.approx(plain.position_gain, rel=1e-6)
    assert shifted.velocity_gain == pytest.approx(plain.velocity_gain, rel=1e-6)
    assert shifted.offset - plain.offset == pytest.approx(-1e-3, abs=1e-9)


@pytest.mark.slow  # two fits of three joints, ~30 s
def test_an_encoder_offset_is_fitted_and_stays_out_of_the_gains_and_the_delay():
    t, u = taught("headroom")
    arm = random_servo_arm(2, lag=False)
    log = arm(t, u)
    offset = np.array([1e-3, -1e-3, 5e-4])
    plain = identify_servos(log)
    shifted = identify_servos(RunLog(log.t, log.u, log.theta + offset))
    # the offset enters the model linearly and is projected out: the same fit, rounding only
    assert shifted.input_delay == plain.input_delay == arm.input_delay
    np.testing.assert_allclose(shifted.position_gain, plain.position_gain, rtol=1e-6)
    np.testing.assert_allclose(shifted.velocity_gain, plain.velocity_gain, rtol=1e-6)
    got = np.array([j.offset for j in shifted.joints]) - [j.offset for j in plain.joints]
    np.testing.assert_allclose(got, offset, atol=1e-9)
