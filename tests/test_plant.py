"""The simulated real servo (mk3s_control.models.real_servo) against independent integrations."""

import control
import numpy as np
import pytest

from mk3s_control.closedloop.simulate import simulate_servos
from mk3s_control.exceptions import ParameterError
from mk3s_control.models.real_servo import simulate_real_servos
from mk3s_control.models.servo import sample_nlsys

DT = 1e-3
KP = np.array([15.0, 19.5, 10.5])
KV = np.array([15.0, 11.0, 19.0])
AMAX = np.array([0.72, 0.72, 0.6])


def taught(n, seed, *, steps=True):
    """Smooth random motion plus (optionally) small steps, which saturate eq. (4).

    A step of 4e-3 rad asks for Kp Kv 4e-3 ~ 0.9 rad/s^2 at once on top of the
    motion's own acceleration, so the joints enter and leave saturation, and the
    velocity crosses zero (friction at its discontinuity-like region).
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    u = np.zeros((n, 3))
    for j in range(3):
        for _ in range(3):
            w = rng.uniform(2.0, 12.0)
            u[:, j] += rng.uniform(0.002, 0.006) * (1 - np.cos(w * t)) * rng.choice([-1, 1])
        if steps:
            for k in rng.integers(50, n - 50, size=3):
                u[k:, j] += rng.uniform(3e-3, 6e-3) * rng.choice([-1, 1])
    return u


def test_without_effects_it_is_eq4_as_the_fast_engine_computes_it():
    u = taught(3000, 0)
    ref = simulate_servos(u, DT, KP, KV, AMAX, engine="fast")
    got = simulate_real_servos(u, DT, KP, KV, AMAX)
    assert ref.saturated.any(axis=0).all(), "the case must exercise saturation on every joint"
    # both step the linear region exactly and the switching samples with 64 RK4 sub-steps;
    # the fast engine agrees with the RK45 reference to ~1e-9 rad, so must this one
    np.testing.assert_allclose(got.theta, ref.theta, rtol=0, atol=1e-10)
    np.testing.assert_allclose(got.thetad, ref.thetad, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(got.saturated, ref.saturated)
    np.testing.assert_array_equal(got.measured, got.theta)  # no encoder effects requested


def test_without_effects_it_agrees_with_the_python_control_engine():
    u = taught(500, 1)
    ref = simulate_servos(u, DT, KP, KV, AMAX, engine="control")
    got = simulate_real_servos(u, DT, KP, KV, AMAX)
    assert ref.saturated.any()
    # RK45 at rtol 1e-10 per sample against exact steps / 64 RK4 sub-steps
    np.testing.assert_allclose(got.theta, ref.theta, rtol=0, atol=1e-9)


def _reference_nlsys(kp, kv, amax, tau, c, b, w_s):
    """The real-servo ODE written again, independently, as a python-control nlsys."""

    def updfcn(t, x, u, params):
        dx = np.empty(9)
        for j in range(3):
            th, om, a = x[3 * j : 3 * j + 3]
            z = kv[j] * (kp[j] * (u[j] - th) - om)
            drive = np.clip(z, -amax[j], amax[j])
            dx[3 * j] = om
            dx[3 * j + 1] = a - c[j] * np.tanh(om / w_s) - b[j] * om
            dx[3 * j + 2] = (drive - a) / tau[j]
        return dx

    sys = control.nlsys(
        updfcn,
        lambda t, x, u, params: x[0::3],
        inputs=3,
        outputs=3,
        states=9,
    )
    return sample_nlsys(sys, DT)


def test_lag_friction_and_delay_agree_with_an_independent_ode_integration():
    n = 700
    u = taught(n, 2)
    tau = np.array([0.002, 0.004, 0.003])
    c = np.array([0.02, 0.05, 0.01])
    b = np.array([0.1, 0.3, 0.0])
    delay = np.array([0, 1, 2])
    w_s = 1e-3
    got = simulate_real_servos(
        u,
        DT,
        KP,
        KV,
        AMAX,
        input_delay=delay,
        actuator_lag=tau,
        coulomb_friction=c,
        viscous_friction=b,
        friction_velocity=w_s,
    )
    assert got.saturated.any(axis=0).all()
    assert (np.diff(np.sign(got.thetad), axis=0) != 0).any(axis=0).all()  # velocity reversals
    # the delay, written independently: u[k - d], u[0] before the start
    shifted = np.column_stack(
        [np.concatenate([np.full(d, u[0, j]), u[: n - d, j]]) for j, d in enumerate(delay)]
    )
    np.testing.assert_array_equal(got.applied, shifted)
    sys = _reference_nlsys(KP, KV, AMAX, tau, c, b, w_s)
    x0 = np.zeros(9)
    x0[0::3] = u[0]
    # positional X0: control 0.10.1 (the lowest allowed) has no initial_state keyword
    ref = control.input_output_response(sys, np.arange(n) * DT, shifted.T, x0)
    # RK45 (rtol 1e-10 per sample) against exact affine steps and RK4 sub-steps; the kinks
    # of sat() inside a sample limit both (measured: 4e-11 rad; the bound leaves 25x)
    np.testing.assert_allclose(got.theta, np.asarray(ref.outputs).T, rtol=0, atol=1e-9)


def test_the_linear_servo_with_lag_and_viscous_friction_is_its_transfer_function():
    # tau thetaddd + (1 + tau b) thetadd + (Kv + b) thetad + Kp Kv theta = Kp Kv u,
    # sampled with the input held: control.sample_system(..., "zoh") is exact for it
    u = taught(2000, 3, steps=False)
    tau, b = 0.003, 0.2
    got = simulate_real_servos(
        u, DT, KP, KV, np.inf, actuator_lag=tau, viscous_friction=b, input_delay=1
    )
    for j in range(3):
        k2 = KP[j] * KV[j]
        g = control.tf([k2], [tau, 1 + tau * b, KV[j] + b, k2])
        gd = control.sample_system(g, DT, method="zoh")
        resp = control.forced_response(gd, np.arange(2000) * DT, u[:, j] - u[0, j])
        # one sample of delay: theta[k + 1] is the delayed-free response at k
        np.testing.assert_allclose(got.theta[1:, j] - u[0, j], resp.outputs[:-1], atol=1e-12)


def test_a_delay_shifts_the_response_by_whole_samples():
    u = taught(800, 4)
    kw = dict(actuator_lag=0.002, coulomb_friction=0.03, viscous_friction=0.1)
    r0 = simulate_real_servos(u, DT, KP, KV, AMAX, **kw)
    r2 = simulate_real_servos(u, DT, KP, KV, AMAX, input_delay=2, **kw)
    np.testing.assert_array_equal(r2.theta[:3], np.repeat(u[:1], 3, axis=0))
    np.testing.assert_array_equal(r2.theta[2:], r0.theta[:-2])


def test_coulomb_friction_leaves_a_static_error_inside_its_stiction_band():
    # after a step the servo stops where Kp Kv |u - theta| <= c: the static error is at
    # most c / (Kp Kv) (and it is not zero: friction holds the joint before it arrives).
    # The regularised friction c tanh(w / w_s) lets it creep at a speed of order w_s.
    n = 2000
    u = np.zeros((n, 3))
    u[10:] = 0.01
    c = 0.2
    r = simulate_real_servos(u, DT, KP, KV, np.inf, coulomb_friction=c, friction_velocity=1e-5)
    err = np.abs(u[-1] - r.theta[-1])
    assert np.all(err <= c / (KP * KV) * (1 + 1e-6))
    assert np.all(err > 0.05 * c / (KP * KV))
    assert np.all(np.abs(r.thetad[-1]) < 10 * 1e-5)


def test_the_encoder_quantizes_and_the_noise_has_the_stated_size():
    u = taught(10000, 5, steps=False)
    q = 1e-5
    r = simulate_real_servos(u, DT, KP, KV, AMAX, quantization=q)
    np.testing.assert_allclose(np.round(r.measured / q) * q, r.measured, rtol=0, atol=1e-15)
    assert np.abs(r.measured - r.theta).max() <= q / 2 * (1 + 1e-9)
    sigma = 3e-5
    rn = simulate_real_servos(u, DT, KP, KV, AMAX, quantization=q, noise_std=sigma, seed=7)
    again = simulate_real_servos(u, DT, KP, KV, AMAX, quantization=q, noise_std=sigma, seed=7)
    np.testing.assert_array_equal(rn.measured, again.measured)
    np.testing.assert_array_equal(rn.theta, r.theta)  # the loop does not see the encoder
    # quantizing a continuous value adds an error of variance q^2 / 12 (Sheppard); the
    # sample std of 30000 values is within 2 % of the truth (standard error ~0.4 %)
    std = np.std(rn.measured - rn.theta)
    np.testing.assert_allclose(std, np.sqrt(sigma**2 + q**2 / 12), rtol=0.02)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(input_delay=1.5), "input_delay"),
        (dict(input_delay=-1), "input_delay"),
        (dict(input_delay=[0, 1]), "input_delay"),
        (dict(actuator_lag=-1e-3), "actuator_lag"),
        (dict(coulomb_friction=np.nan), "coulomb_friction"),
        (dict(viscous_friction=[0, 0, -1]), "viscous_friction"),
        (dict(friction_velocity=0.0), "friction_velocity"),
        (dict(quantization=-1e-5), "quantization"),
        (dict(noise_std="loud"), "noise_std"),
        (dict(initial_state=np.zeros(3)), "initial_state"),
        (dict(substeps=0), "substeps"),
    ],
)
def test_bad_arguments_name_the_parameter(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        simulate_real_servos(np.zeros((10, 3)), DT, 15.0, 15.0, 0.72, **kwargs)


def test_bad_taught_data_is_refused():
    with pytest.raises(ParameterError, match="u must have shape"):
        simulate_real_servos(np.zeros((10, 2)), DT, 15.0, 15.0, 0.72)
    with pytest.raises(ParameterError, match="kp"):
        simulate_real_servos(np.zeros((10, 3)), DT, -1.0, 15.0, 0.72)
