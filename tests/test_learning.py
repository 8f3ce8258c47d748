"""Iterative learning control (mk3s_control.realarm.learning) and its trial metrics.

The servos that run are simulated real servos (mk3s_control.models.real_servo) that differ
from the data sheet: gains off by up to 30 %, input delays of 0-2 samples, a few ms
of actuator lag, friction, a 1e-5 rad encoder and noise.  Trial 0 sends the taught
data of the chapter's plan (goto compensator).
"""

import functools

import numpy as np
import pytest

from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog
from mk3s_control.models.real_servo import simulate_real_servos
from mk3s_control.params import RobotParams
from mk3s_control.realarm.identify import identify_servos
from mk3s_control.realarm.learning import (
    DATA_SHEET,
    ModelUncertainty,
    convergence_factor,
    learning_cutoff,
    log_shows_saturation,
    next_taught_data,
)
from mk3s_control.realarm.trial_metrics import learning_metrics, polyline_distance
from mk3s_control.slack import PLAN_RTOL, SIM_RTOL, within

DT = 1e-3
SETTLE = 500  # rows of held data after each trial's data: the arm settles in the log
EFFECTS = dict(coulomb_friction=0.02, viscous_friction=0.05, quantization=1e-5, noise_std=1e-5)


@functools.lru_cache(maxsize=1)
def chapter():
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.config import default_config

    # Goto's compensator, as these tests were written for (the default is now the model
    # inverse, planned at the nominal servo's limit), with 5 % of rho left for the learned
    # trials' residual error: the plan's arcs touch rho at R (docs/chapter.md#dynamics)
    plan = plan_experiment(default_config().replace(kind="goto", error_budget=0.05))
    return plan.trajectory, plan.path, plan.taught


def held(u, rows=SETTLE):
    return np.vstack([u, np.repeat(u[-1:], rows, axis=0)])


# ------------------------------------------------------------------- convergence (*)
@pytest.mark.parametrize(("kp", "kv"), [(15.0, 15.0), (30.0, 10.0), (5.0, 30.0), (19.5, 10.5)])
def test_the_learning_law_contracts_for_every_stated_servo(kp, kv):
    # condition (*): max over w and over the corners of +-30 % gains, +-2 samples and
    # 0-5 ms lag of |Q (1 - gamma L G_r)| < 1, at the cut-off the law itself chooses
    wc = learning_cutoff(kp, kv, DT)
    rho = convergence_factor(kp, kv, DT, cutoff=wc)
    assert rho <= 0.8
    assert wc >= 0.5 * np.sqrt(kp * kv)


def test_the_convergence_check_can_fail():
    # the same check refuses what does not converge: gamma = 1 with a filter at 8 wn
    assert convergence_factor(15.0, 15.0, DT, gain=1.0, cutoff=120.0) > 1.0
    # and a tighter uncertainty (after identification) contracts much faster
    fitted = ModelUncertainty(gain=0.05, delay=1, lag=5e-3)
    assert convergence_factor(15.0, 15.0, DT, cutoff=60.0, uncertainty=fitted) < 0.35
    assert convergence_factor(15.0, 15.0, DT, cutoff=60.0, uncertainty=DATA_SHEET) < 0.75


def test_the_update_contracts_on_a_linear_servo_as_the_proof_says():
    # noise-free linear servos far from the model (no limit): the corrections obey
    # Delta_(k+1) - Delta_k = Q (1 - gamma L G_r) (Delta_k - Delta_(k-1)), so by Parseval
    # their change shrinks at least by max rho each trial (plus filter edge effects)
    traj, _, base = chapter()
    model = RobotParams(max_joint_accel=1e3)  # no limiting: the pure linear law
    kp, kv = np.array([19.5, 10.5, 15.0]), np.array([10.5, 19.5, 12.0])
    u, deltas = base, []
    for _ in range(4):
        run = simulate_real_servos(held(u), DT, kp, kv, np.inf, input_delay=2, actuator_lag=0.003)
        step = next_taught_data(traj.q, base, held(u), run.theta, DT, model)
        deltas.append(held(step.u, len(traj) + SETTLE - len(step.u)) - held(base))
        u = step.u
    rho = max(convergence_factor(15.0, 15.0, DT, cutoff=c) for c in np.unique(step.cutoff))
    for k in range(1, 3):
        change = np.linalg.norm(deltas[k + 1] - deltas[k], axis=0)
        before = np.linalg.norm(deltas[k] - deltas[k - 1], axis=0)
        assert np.all(change <= (rho + 0.05) * before), (k, change / before, rho)


# ------------------------------------------------------------------- done criterion
#: Real servos drawn in the stated ranges (seeded, not chosen): gains 0.7-1.3 times the
#: data sheet's, delays 0-2 samples, lags 2-4 ms.
def real_servo(seed):
    rng = np.random.default_rng(seed)
    return dict(
        kp=15.0 * rng.uniform(0.7, 1.3, 3),
        kv=15.0 * rng.uniform(0.7, 1.3, 3),
        input_delay=rng.integers(0, 3, 3),
        actuator_lag=float(rng.uniform(0.002, 0.004)),
    )


def simulate(u, servo, seed):
    return simulate_real_servos(
        held(u),
        DT,
        servo["kp"],
        servo["kv"],
        0.72,
        input_delay=servo["input_delay"],
        actuator_lag=servo["actuator_lag"],
        seed=seed,
        **EFFECTS,
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_six_trials_follow_the_plan_without_saturating(seed):
    traj, path, base = chapter()
    rho = 1e-3
    servo = real_servo(seed)
    # trial 0: the chapter's taught data; its log identifies the servo the law learns on
    run = simulate(base, servo, seed=100)
    first = learning_metrics(run.theta, traj, path, saturated=run.saturated)
    # delays of 0-2 samples and lags up to 4 ms: a search to 6 samples covers the latency
    fit = identify_servos(RunLog.from_samples(held(base), run.measured, DT), max_delay=6)
    model = dict(
        input_delay=list(fit.input_delay),
        actuator_lag=[j.actuator_lag for j in fit.joints],
        coulomb_friction=[max(j.coulomb_friction, 0.0) for j in fit.joints],
    )
    robot = fit.robot_params(RobotParams())
    u, history = base, []
    for trial in range(1, 7):
        step = next_taught_data(traj.q, base, held(u), run.measured, DT, robot, **model)
        u = step.u
        # the predicted demand within the margin of the model's (fitted) limit
        assert np.all(step.predicted_demand <= 0.95 * np.array(robot.max_joint_accel) * 1.001)
        run = simulate(u, servo, seed=100 + trial)
        # where the end effector is (true angles: the encoder's 5 um would blur rho)
        history.append(learning_metrics(run.theta, traj, path, saturated=run.saturated))
        assert not run.saturated.any(), (trial, run.saturated.sum(axis=0))
    last = history[-1]
    assert last.max_path_deviation_m <= 0.1 * rho, [m.max_path_deviation_m for m in history]
    assert within(last.max_contour_error_m, rho, SIM_RTOL), [
        m.max_contour_error_m for m in history
    ]
    # and the errors fell: trial 6 tracks at least 5x better than the chapter's data
    assert max(last.max_tracking_error_rad) < 0.2 * max(first.max_tracking_error_rad)


def test_the_limit_holds_on_a_servo_that_is_the_model():
    # when the model is exact the prediction is the demand itself: every trial's data
    # keeps the real demand within the margin (the plan alone, followed exactly, would
    # not: its held-data ripple exceeds the limit on joint 3)
    traj, _, base = chapter()
    robot = RobotParams()
    u = base
    for trial in range(3):
        run = simulate_real_servos(held(u), DT, 15.0, 15.0, 0.72, noise_std=1e-6, seed=trial)
        step = next_taught_data(traj.q, base, held(u), run.measured, DT, robot)
        check = simulate_real_servos(held(step.u), DT, 15.0, 15.0, np.inf)
        peak = np.maximum(np.abs(check.demand), np.abs(check.demand_end)).max(axis=0)
        # the margin is 0.95 * 0.72 = 0.684; the noise of 1e-6 rad moves the
        # prediction by ~1e-3 rad/s^2
        assert np.all(peak <= 0.684 + 2e-3), (trial, peak)
        assert step.limited_samples.sum() > 0
        u = step.u
    assert step.settle_rows >= 0 and len(step.u) == len(traj) + step.settle_rows


# ------------------------------------------------------------------- metrics
def test_the_plan_itself_has_no_deviation_and_its_own_contour_error():
    traj, path, _ = chapter()
    m = learning_metrics(traj.q, traj, path, saturated=False)
    assert m.max_path_deviation_m == pytest.approx(0.0, abs=1e-12)
    assert m.max_tracking_error_rad == (0.0, 0.0, 0.0)
    assert m.max_contour_error_m == pytest.approx(path.distance(traj.x).max(), rel=1e-12)
    assert within(m.max_contour_error_m, 1e-3, PLAN_RTOL)  # the plan stays within rho
    offset = np.array([1e-4, -2e-4, 0.0])
    m2 = learning_metrics(traj.q + offset, traj, path, saturated=np.array([False, True]))
    np.testing.assert_allclose(m2.max_tracking_error_rad, np.abs(offset), rtol=1e-9)
    np.testing.assert_allclose(m2.rms_tracking_error_rad, np.abs(offset), rtol=1e-9)
    assert m2.saturated and m2.to_dict()["saturated"] is True


def test_polyline_distance_is_the_distance_to_the_segments():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0]])
    x = np.array([[0.5, 0.2, 0], [1.3, 0.5, 0], [1.0, 0.0, 0.4], [-1.0, 0, 0]])
    np.testing.assert_allclose(polyline_distance(x, pts), [0.2, 0.3, 0.4, 1.0], atol=1e-15)


def test_a_saturating_log_shows_it():
    traj, _, base = chapter()
    stiff = simulate_real_servos(held(base), DT, 19.5, 19.5, 0.72, noise_std=1e-5, seed=1)
    nominal = simulate_real_servos(held(base), DT, 15.0, 15.0, 0.72, noise_std=1e-5, seed=1)
    assert stiff.saturated.any(axis=0).tolist() == [True, True, True]
    assert not nominal.saturated.any()
    robot = RobotParams(position_gain=19.5, velocity_gain=19.5)
    shown = log_shows_saturation(held(base), stiff.measured, DT, robot)
    assert shown.tolist() == [True, True, True]
    assert not log_shows_saturation(held(base), nominal.measured, DT, RobotParams()).any()


def test_bad_arguments():
    traj, _, base = chapter()
    u = held(base)
    with pytest.raises(ParameterError, match="robot must be a RobotParams"):
        next_taught_data(traj.q, base, u, u, DT, None)
    with pytest.raises(ParameterError, match="theta must have"):
        next_taught_data(traj.q, base, u, u[:-1], DT, RobotParams())
    with pytest.raises(ParameterError, match="cover the plan"):
        next_taught_data(traj.q, base, u[:100], u[:100], DT, RobotParams())
    with pytest.raises(ParameterError, match="input_delay"):
        next_taught_data(traj.q, base, u, u, DT, RobotParams(), input_delay=-1)
    with pytest.raises(ParameterError, match="in \\(0, 1\\]"):
        next_taught_data(traj.q, base, u, u, DT, RobotParams(), gain=1.5)
    with pytest.raises(ParameterError, match="gain uncertainty"):
        ModelUncertainty(gain=1.0)
