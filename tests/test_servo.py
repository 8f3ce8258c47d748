import control
import numpy as np
import pytest
from conftest import GAINS

from mk3s_control import (
    ParameterError,
    arm_servo_nlsys,
    arm_servo_ss,
    sample_nlsys,
    servo_acceleration,
    servo_nlsys,
    servo_tf,
)
from mk3s_control.slack import PLAN_RTOL, within

# python-control's default solve_ivp tolerances (rtol 1e-3) are too loose to compare models
TIGHT = {"rtol": 1e-10, "atol": 1e-12, "method": "LSODA"}


@pytest.mark.parametrize("kp, kv", GAINS)
def test_poles_damping_and_dc_gain_follow_eq4(kp, kv):
    g = servo_tf(kp, kv)
    wn, zeta = np.sqrt(kp * kv), np.sqrt(kv / kp) / 2
    expected = np.roots([1.0, 2 * zeta * wn, wn**2])
    np.testing.assert_allclose(np.sort_complex(g.poles()), np.sort_complex(expected), rtol=1e-9)
    assert float(g.dcgain()) == pytest.approx(1.0, rel=1e-12)
    assert g.input_labels == ["u"] and g.output_labels == ["theta"]


@pytest.mark.parametrize("kp, kv", [g for g in GAINS if np.sqrt(g[1] / g[0]) / 2 < 1])
def test_step_overshoot_matches_the_damping_ratio(kp, kv):
    # second-order system without zeros: overshoot = exp(-pi zeta / sqrt(1 - zeta^2))
    zeta = np.sqrt(kv / kp) / 2
    t = np.linspace(0, 10 / np.sqrt(kp * kv), 20001)
    resp = control.step_response(servo_tf(kp, kv), t)
    expected = np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2))
    assert resp.outputs.max() - 1 == pytest.approx(expected, rel=1e-4)


def test_chapter_servo_overshoots_about_16_percent():
    # docs/chapter.md#dynamics: damping ratio 0.5 for Kp = Kv = 15 -> 16.3 %
    assert np.exp(-np.pi * 0.5 / np.sqrt(0.75)) == pytest.approx(0.163, abs=5e-4)
    assert np.sqrt(15 / 15) / 2 == 0.5


@pytest.mark.parametrize("kp, kv", GAINS)
@pytest.mark.parametrize("dt", [1e-3, 5e-3])
def test_zoh_servo_is_exact_at_the_samples_for_held_input(kp, kv, dt):
    # ZOH discretisation is step invariant: equal to the continuous step response at t_k
    n = 400
    t = np.arange(n) * dt
    cont = control.step_response(servo_tf(kp, kv), t).outputs
    disc = control.step_response(servo_tf(kp, kv, dt), t).outputs
    np.testing.assert_allclose(disc, cont, atol=1e-9)


@pytest.mark.parametrize("kp, kv", GAINS)
def test_zoh_servo_frequency_response_below_a_tenth_of_nyquist(kp, kv):
    # ZOH behaves like G(jw) exp(-jw dt/2) to first order: relative error <= w dt / 2,
    # with 2 % slack for the second-order terms.
    dt = 1e-3
    w = np.linspace(0.1, 0.1 * np.pi / dt, 500)
    g, gd = servo_tf(kp, kv), servo_tf(kp, kv, dt)
    err = np.abs(gd(np.exp(1j * w * dt)) - g(1j * w)) / np.abs(g(1j * w))
    assert (err <= 0.51 * w * dt).all()


@pytest.mark.parametrize("kp, kv", GAINS)
def test_nlsys_without_saturation_matches_the_transfer_function(kp, kv):
    t = np.linspace(0, 2.0, 2001)
    lin = control.step_response(servo_tf(kp, kv), t).outputs
    res = control.input_output_response(
        servo_nlsys(kp, kv, np.inf), t, np.ones_like(t), solve_ivp_kwargs=TIGHT
    )
    np.testing.assert_allclose(res.outputs[0], lin, atol=1e-8)
    # small step with a finite limit: max |accel| = Kp Kv * step < limit, so still linear
    step = 0.5 * 0.72 / (kp * kv)
    res = control.input_output_response(
        servo_nlsys(kp, kv, 0.72), t, step * np.ones_like(t), solve_ivp_kwargs=TIGHT
    )
    np.testing.assert_allclose(res.outputs[0], step * lin, atol=1e-10)
    assert np.abs(res.outputs[2]).max() <= 0.72


def test_saturated_step_is_a_constant_acceleration_parabola():
    # 1 rad step: Kv Kp * 1 = 225 >> 0.72, so the joint starts at full acceleration and
    # theta = a t^2 / 2, omega = a t while the output alpha sits at the limit.
    kp = kv = 15.0
    amax = 0.72
    t = np.linspace(0, 3.0, 3001)
    res = control.input_output_response(
        servo_nlsys(kp, kv, amax), t, np.ones_like(t), solve_ivp_kwargs=TIGHT
    )
    theta, omega, alpha = res.outputs
    assert within(np.abs(alpha), amax, PLAN_RTOL)  # clipped: rounding only
    at_limit = np.flatnonzero(alpha < amax * (1 - 1e-9))[0]
    assert t[at_limit] > 0.5  # the saturated phase lasts a while
    sl = slice(0, at_limit)
    np.testing.assert_allclose(theta[sl], 0.5 * amax * t[sl] ** 2, atol=1e-8)
    np.testing.assert_allclose(omega[sl], amax * t[sl], atol=1e-8)
    # the saturated servo lags far behind the linear one
    lin = control.step_response(servo_tf(kp, kv), t).outputs
    assert theta[1000] < lin[1000] - 0.5


def test_servo_acceleration_is_eq4():
    assert servo_acceleration(1.0, 0.0, 0.0, 15.0, 15.0, 0.72) == 0.72
    assert servo_acceleration(-1.0, 0.0, 0.0, 15.0, 15.0, 0.72) == -0.72
    assert servo_acceleration(1e-3, 0.0, 0.01, 15.0, 15.0, 0.72) == pytest.approx(
        15 * (0.015 - 0.01)
    )


def test_arm_servo_ss_is_block_diagonal_of_the_joint_servos():
    kp, kv = (15.0, 30.0, 5.0), (15.0, 10.0, 30.0)
    arm = arm_servo_ss(kp, kv)
    assert arm.input_labels == ["u1", "u2", "u3"]
    assert arm.output_labels == ["theta1", "theta2", "theta3"]
    w = np.logspace(-1, 3, 50)
    resp = arm(1j * w)  # shape (3, 3, n)
    for i in range(3):
        for j in range(3):
            expected = servo_tf(kp[i], kv[i])(1j * w) if i == j else 0.0
            np.testing.assert_allclose(resp[i, j], expected, rtol=1e-12, atol=1e-14)
    dt = 1e-3
    armd = arm_servo_ss(kp, kv, dt)
    z = np.exp(1j * w * dt)
    for j in range(3):
        np.testing.assert_allclose(armd(z)[j, j], servo_tf(kp[j], kv[j], dt)(z), rtol=1e-9)


def test_arm_nlsys_matches_three_independent_joints():
    kp, kv, amax = (15.0, 30.0, 5.0), (15.0, 10.0, 30.0), (0.72, 0.5, 1.0)
    t = np.linspace(0, 2.0, 1001)
    u = np.vstack([0.3 * np.ones_like(t), -0.2 * np.ones_like(t), np.sin(3 * t)])
    arm = control.input_output_response(
        arm_servo_nlsys(kp, kv, amax), t, u, solve_ivp_kwargs=TIGHT
    )
    for j in range(3):
        one = control.input_output_response(
            servo_nlsys(kp[j], kv[j], amax[j]), t, u[j], solve_ivp_kwargs=TIGHT
        )
        np.testing.assert_allclose(arm.outputs[j], one.outputs[0], atol=1e-7)
        np.testing.assert_allclose(arm.outputs[6 + j], one.outputs[2], atol=1e-6)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: servo_tf(0.0, 15.0), "kp must be positive"),
        (lambda: servo_tf(15.0, -1.0), "kv must be positive"),
        (lambda: servo_tf(15.0, float("nan")), "kv must be finite"),
        (lambda: servo_tf(15.0, 15.0, dt=0.0), "dt must be positive"),
        (lambda: servo_tf(15.0, 15.0, dt=float("inf")), "dt must be finite"),
        (lambda: servo_nlsys(15.0, 15.0, 0.0), "accel_max must be positive"),
        (lambda: servo_nlsys("a", 15.0, 1.0), "kp must be a real number"),
        (lambda: arm_servo_ss((15, 15), 15), "kp must have 3 entries"),
        (lambda: arm_servo_nlsys(15, 15, (1, 1, -1)), "accel_max must be positive"),
    ],
)
def test_bad_servo_input(call, match):
    with pytest.raises(ParameterError, match=match):
        call()


def test_nlsys_signals_use_the_package_names():
    sys = servo_nlsys(15.0, 15.0, 0.72)
    assert sys.name == "servo"
    assert sys.input_labels == ["u"]
    assert sys.output_labels == ["theta", "thetad", "thetadd"]
    assert sys.state_labels == ["theta", "thetad"]
    assert sample_nlsys(sys, 1e-3).name == "servo$sampled"  # as control.sample_system names
    arm = arm_servo_nlsys(15.0, 15.0, 0.72)
    names = ("theta", "thetad", "thetadd")
    assert arm.output_labels == [f"{s}{j}" for s in names for j in (1, 2, 3)]
    assert arm_servo_ss(15.0, 15.0).state_labels[:2] == ["theta1", "thetad1"]
