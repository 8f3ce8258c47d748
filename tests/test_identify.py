"""Servo identification (mk3s_control.realarm.identify) and its discrete-time model (joint_model).

The logs come from the simulated real servo (mk3s_control.models.real_servo): gains off the
data sheet by up to 30 %, input delays of 0-2 samples, actuator lag, Coulomb and
viscous friction, a 1e-5 rad encoder step and 1e-5 rad noise.  The excitation is the
taught data of the chapter's plan and of a random path.
"""

import functools
import math

import control
import numpy as np
import pytest
import scipy.linalg

from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog
from mk3s_control.models import joint_model as jm
from mk3s_control.models.real_servo import simulate_real_servos
from mk3s_control.params import RobotParams
from mk3s_control.realarm.identify import IdentificationError, identify_joint, identify_servos

DT = 1e-3
#: The effects of a real arm that eq. (4) lacks (issue 10): friction, encoder, noise.
EFFECTS = dict(
    coulomb_friction=0.02,  # 3 % of the 0.72 rad/s^2 limit
    viscous_friction=0.05,  # 1/s, 0.3 % of Kv
    quantization=1e-5,
    noise_std=1e-5,
)


@functools.lru_cache(maxsize=1)
def chapter_taught():
    """The chapter's plan's taught data (goto compensator), with 0.5 s of settling."""
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.config import default_config

    # Goto's compensator at a fixed limit / 1.25, close to the plan this file was written for
    # (the default is now the model inverse, planned at the nominal servo's limit)
    taught = plan_experiment(default_config().replace(kind="goto", accel_headroom=1.25)).taught
    return np.vstack([taught, np.repeat(taught[-1:], 500, axis=0)])


@functools.lru_cache(maxsize=1)
def random_path_taught():
    """Taught data of a random 4-point path (seeded), planned and compensated as usual."""
    from mk3s_control.closedloop.loop import taught_data
    from mk3s_control.exceptions import PlanningError
    from mk3s_control.planner import ObjectivePath, plan_trajectory

    rng = np.random.default_rng(2024)
    while True:
        pts = np.column_stack(
            [rng.uniform(0.28, 0.40, 4), rng.uniform(-0.08, 0.08, 4), rng.uniform(0.12, 0.30, 4)]
        )
        try:
            traj = plan_trajectory(ObjectivePath(pts))
            break
        except (PlanningError, ValueError):
            continue
    u = taught_data(traj.q, traj.sample_time, RobotParams(), qd=traj.qd, qdd=traj.qdd)
    return np.vstack([u, np.repeat(u[-1:], 500, axis=0)])


# --------------------------------------------------------------------------- the model
@pytest.mark.parametrize("lag", [0.0, 0.003])
@pytest.mark.parametrize(("kp", "kv"), [(15.0, 15.0), (10.0, 40.0), (25.0, 9.0)])
def test_the_linear_model_is_the_zoh_sample_python_control_computes(kp, kv, lag):
    rng = np.random.default_rng(1)
    u = np.cumsum(rng.normal(0, 1e-3, 3000))
    got = jm.joint_response(u, DT, kp, kv, lag=lag, delay=2)
    ref = control.forced_response(
        jm.model_tf(kp, kv, DT, lag=lag, delay=2), np.arange(3000) * DT, u - u[0]
    )
    # lfilter recursions against python-control's state-space simulation: rounding only
    np.testing.assert_allclose(got.theta, ref.outputs + u[0], rtol=0, atol=1e-11)
    # and the ZOH matrices against scipy's matrix exponential of [[A, B], [0, 0]] dt
    phi, gam = jm.zoh_matrices(kp, kv, DT, lag=lag)
    n = phi.shape[0]
    a = np.zeros((n + 1, n + 1))
    if lag:
        a[:3, :3] = [[0, 1, 0], [0, 0, 1], [-kp * kv / lag, -kv / lag, -1 / lag]]
        a[2, 3] = kp * kv / lag
    else:
        a[:2, :2] = [[0, 1], [-kp * kv, -kv]]
        a[1, 2] = kp * kv
    e = scipy.linalg.expm(a * DT)
    np.testing.assert_allclose(phi, e[:n, :n], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(gam, e[:n, n], rtol=1e-12, atol=1e-15)


def test_the_saturating_model_agrees_with_the_real_servo_simulation():
    u = chapter_taught()
    for lag in (0.0, 0.003):
        real = simulate_real_servos(u, DT, 19.5, 19.5, 0.72, actuator_lag=lag)
        assert real.saturated[:, 2].sum() > 100
        model = jm.joint_response(u[:, 2], DT, 19.5, 19.5, 0.72, lag=lag)
        # 16 exact sub-steps at the switching samples against 64 RK4 sub-steps: 1e-6 rad
        np.testing.assert_allclose(model.theta, real.theta[:, 2], rtol=0, atol=1e-6)
    # friction fed in as a disturbance reproduces the real servo's (same sign sequence)
    real = simulate_real_servos(u, DT, 16.0, 17.0, 0.72, coulomb_friction=0.02)
    sign = np.tanh(real.thetad[:, 1] / 1e-3)
    model = jm.joint_response(u[:, 1], DT, 16.0, 17.0, 0.72, disturbance=0.02 * sign)
    np.testing.assert_allclose(model.theta, real.theta[:, 1], rtol=0, atol=1e-6)


# --------------------------------------------------------------------------- done criteria
#: Servos that differ from the data sheet (15, 15): gain factors drawn in [0.7, 1.3],
#: delays 0-2 samples, lags of 0, 1 and 3 ms (seeded draws, not chosen).
def _servo(seed, lag):
    rng = np.random.default_rng(seed)
    return dict(
        kp=15.0 * rng.uniform(0.7, 1.3, 3),
        kv=15.0 * rng.uniform(0.7, 1.3, 3),
        input_delay=rng.integers(0, 3, 3),
        actuator_lag=lag,
    )


CASES = [
    ("chapter", _servo(10, 0.0)),
    ("chapter", _servo(11, 0.003)),
    ("random path", _servo(12, 0.001)),
]


@pytest.mark.parametrize(
    ("excitation", "servo"), CASES, ids=["chapter-nolag", "chapter-3ms", "path-1ms"]
)
def test_identify_recovers_gains_within_3_percent_and_the_delay(excitation, servo):
    u = chapter_taught() if excitation == "chapter" else random_path_taught()
    # an amplifier strong enough not to saturate: the gains and the delay alone
    run = simulate_real_servos(
        u,
        DT,
        servo["kp"],
        servo["kv"],
        5.0,
        input_delay=servo["input_delay"],
        actuator_lag=servo["actuator_lag"],
        seed=3,
        **EFFECTS,
    )
    fit = identify_servos(RunLog.from_samples(u, run.measured, DT))
    lag_samples = servo["actuator_lag"] / DT
    for j, jf in enumerate(fit.joints):
        # issue 10: Kp and Kv within 3 %; the delay exact, or at most tau / t_s above it
        # when the fit puts an unresolved lag into the delay
        assert jf.position_gain == pytest.approx(servo["kp"][j], rel=0.03), jf
        assert jf.velocity_gain == pytest.approx(servo["kv"][j], rel=0.03), jf
        assert servo["input_delay"][j] <= jf.input_delay <= servo["input_delay"][j] + lag_samples
        assert jf.max_joint_accel is None  # no saturation in the log, no limit claimed
        # the residual is the measurement noise: sqrt(sigma^2 + q^2 / 12) = 1.04e-5 rad
        assert jf.residual_rms == pytest.approx(1.04e-5, rel=0.1)
        assert jf.coulomb_friction == pytest.approx(0.02, rel=0.1)
        lo, hi = jf.position_gain_interval
        assert lo <= jf.position_gain <= hi
        assert jf.input_delay_interval[0] <= jf.input_delay <= jf.input_delay_interval[1]


def test_a_lag_of_about_two_samples_is_split_from_the_delay_only_roughly():
    # the known limit (module docstring): a 2 ms lag and two samples of delay differ in
    # the log only at fourth order.  What the fit does pin down is the latency: delay +
    # lag within a sample of the truth, and Kp off by about Kp t_s per sample the split
    # is off (the first-order moment 1/Kp + D is kept), plus 1 %
    u = chapter_taught()
    servo = _servo(13, 0.002)
    run = simulate_real_servos(
        u,
        DT,
        servo["kp"],
        servo["kv"],
        5.0,
        input_delay=servo["input_delay"],
        actuator_lag=0.002,
        seed=6,
        **EFFECTS,
    )
    fit = identify_servos(RunLog.from_samples(u, run.measured, DT))
    for j, jf in enumerate(fit.joints):
        latency = jf.input_delay + jf.actuator_lag / DT
        true = servo["input_delay"][j] + 2.0
        assert abs(latency - true) <= 1.0, jf
        off = abs(jf.input_delay - servo["input_delay"][j])
        kp = servo["kp"][j]
        assert abs(jf.position_gain / kp - 1) <= off * kp * DT / (1 - off * kp * DT) + 0.01, jf
        assert jf.velocity_gain == pytest.approx(servo["kv"][j], rel=0.03)


def test_a_saturating_joint_gives_its_limit():
    u = chapter_taught()
    kp, kv = np.array([19.0, 12.0, 16.0]), np.array([16.0, 13.0, 17.5])
    run = simulate_real_servos(u, DT, kp, kv, 0.72, input_delay=[1, 0, 2], seed=4, **EFFECTS)
    saturated = run.saturated.sum(axis=0)
    assert saturated[0] > 100 and saturated[1] == 0 and saturated[2] > 100
    fit = identify_servos(RunLog.from_samples(u, run.measured, DT))
    for j in (0, 2):
        jf = fit.joints[j]
        # the limit of the drive, net of what the fit cannot separate from it (friction
        # inside saturation): within 3 %
        assert jf.max_joint_accel == pytest.approx(0.72, rel=0.03), jf
        assert jf.position_gain == pytest.approx(kp[j], rel=0.03)
        assert jf.velocity_gain == pytest.approx(kv[j], rel=0.03)
        assert jf.input_delay == [1, 0, 2][j]
    assert fit.joints[1].max_joint_accel is None
    robot = fit.robot_params(RobotParams())
    assert robot.max_joint_accel[1] == 0.72  # not shown: the configuration's limit stays
    assert robot.max_joint_accel[0] == pytest.approx(fit.joints[0].max_joint_accel)
    assert robot.position_gain == pytest.approx(tuple(fit.position_gain))


# --------------------------------------------------------------------------- refusals
def _one_line(exc_info):
    msg = str(exc_info.value)
    assert "\n" not in msg
    return msg


def test_a_joint_without_excitation_is_refused():
    u = chapter_taught()[:3000].copy()
    u[:, 1] = u[0, 1]
    run = simulate_real_servos(u, DT, 15.0, 15.0, 5.0, seed=1, **EFFECTS)
    with pytest.raises(IdentificationError, match="joint 2 is not excited") as info:
        identify_servos(RunLog.from_samples(u, run.measured, DT))
    _one_line(info)


def test_a_motion_below_the_rest_speed_is_not_excitation():
    # a 20 microradian move never reaches the 5 mrad/s below which samples are left out
    t = np.arange(1500) * DT
    u = 2e-5 * (1 - np.cos(2 * np.pi * t / 1.5)) / 2
    run = simulate_real_servos(np.column_stack([u, u, u]), DT, 15.0, 15.0, 5.0, seed=2)
    with pytest.raises(IdentificationError, match="joint 1 is not excited") as info:
        identify_joint(u, run.measured[:, 0], DT)
    _one_line(info)


@pytest.mark.parametrize(("amplitude", "noise", "n"), [(2e-3, 2e-4, 400), (5e-3, 1e-4, 200)])
def test_too_little_excitation_refuses_instead_of_returning_a_number(amplitude, noise, n):
    # one slow, small, noisy move: Kp and the delay both set the servo's lag (1/Kp + D)
    # and the log cannot tell them apart, so the delay's interval reaches the search end
    t = np.arange(n) * DT
    u = amplitude * (1 - np.cos(2 * np.pi * t / (n * DT))) / 2
    run = simulate_real_servos(np.column_stack([u, u, u]), DT, 15.0, 15.0, 5.0, noise_std=noise)
    with pytest.raises(IdentificationError, match="delay is not identifiable") as info:
        identify_joint(u, run.measured[:, 0], DT)
    _one_line(info)


def test_an_interval_wider_than_the_stated_share_is_refused():
    u = chapter_taught()[:3000]
    run = simulate_real_servos(u, DT, 15.0, 15.0, 5.0, input_delay=1, seed=5, **EFFECTS)
    # the same log passes at the default share (10 %) and is refused at 1e-6
    assert identify_joint(u[:, 0], run.measured[:, 0], DT).input_delay == 1
    with pytest.raises(IdentificationError, match=r"joint 1: K[pv] is not identifiable") as info:
        identify_joint(u[:, 0], run.measured[:, 0], DT, max_relative_interval=1e-6)
    assert "95 % interval" in _one_line(info)


def test_a_delay_beyond_the_search_is_refused():
    u = chapter_taught()[:4000]
    run = simulate_real_servos(u, DT, 15.0, 15.0, 5.0, input_delay=6, seed=3, **EFFECTS)
    with pytest.raises(IdentificationError, match="delay is not identifiable within 0..3") as info:
        identify_joint(u[:, 0], run.measured[:, 0], DT, max_delay=3)
    _one_line(info)


def test_bad_arguments():
    u = np.linspace(0, 1, 100)
    with pytest.raises(ParameterError, match="max_delay"):
        identify_joint(u, u, DT, max_delay=0)
    with pytest.raises(ParameterError, match="one shape"):
        identify_joint(u, u[:-1], DT)
    with pytest.raises(ParameterError, match="log must be a RunLog"):
        identify_servos(np.zeros((100, 7)))
    with pytest.raises(ParameterError, match="lag"):
        jm.joint_response(u, DT, 15.0, 15.0, lag=-1.0)
    with pytest.raises(ParameterError, match="delay"):
        jm.model_tf(15.0, 15.0, DT, delay=1.5)
    assert math.isclose(jm.delayed(u, 3)[3], u[0]) and jm.delayed(u, 3)[4] == u[1]


# --------------------------------------------------------------------------- HAC covariance
def test_hac_covariance_is_the_textbook_one_for_white_residuals():
    from mk3s_control.realarm.lsq_stats import hac_covariance

    rng = np.random.default_rng(0)
    jac = rng.normal(size=(20000, 2))
    r = rng.normal(0.0, 2.0, 20000)
    cov, cond = hac_covariance(jac, r)
    ref = 4.0 * np.linalg.inv(jac.T @ jac)
    # Bartlett weights over ~10 lags of white noise: sampling error of a few %
    np.testing.assert_allclose(np.diag(cov), np.diag(ref), rtol=0.1)
    assert cond < 1.1


def test_hac_covariance_sees_correlated_residuals():
    from mk3s_control.realarm.lsq_stats import hac_covariance

    # the mean of an AR(1) sequence r_k = rho r_(k-1) + e_k: its variance is the long-run
    # variance sigma_e^2 / (1 - rho)^2 over n, 19x the white-noise formula at rho = 0.9
    rng = np.random.default_rng(1)
    n, rho = 40000, 0.9
    e = rng.normal(size=n)
    r = np.empty(n)
    r[0] = e[0]
    for k in range(1, n):
        r[k] = rho * r[k - 1] + e[k]
    cov, _ = hac_covariance(np.ones((n, 1)), r - r.mean())
    expected = 1.0 / (1 - rho) ** 2 / n
    # Bartlett weights bias the estimate low by ~(correlation time / L), 10 % here, and
    # it is noisy: within 25 %
    assert cov[0, 0] == pytest.approx(expected, rel=0.25)
    assert cov[0, 0] > 5 * np.var(r) / n
