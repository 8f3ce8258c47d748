"""Input delays in the pipeline (issue 10): the compensators send early, both engines delay.

``[servo] input_delay = d`` says the servo acts on the taught data ``d`` samples late.
The compensators then send the data ``d`` samples early, so a servo with exactly that
delay runs as eq. (4) without one; a real servo later than the model runs late.
"""

import functools

import numpy as np
import pytest

from mk3s_control.closedloop.experiment import plan_experiment, run_experiment
from mk3s_control.closedloop.headroom import check_closed_loop
from mk3s_control.closedloop.loop import COMPENSATORS, evaluate, taught_data
from mk3s_control.closedloop.reference import delay_line
from mk3s_control.closedloop.simulate import delayed_input, simulate_servos
from mk3s_control.config import default_config
from mk3s_control.exceptions import ParameterError
from mk3s_control.models.real_servo import ServoEffects

DT = 1e-3
DELAY = (1, 0, 2)


@functools.cache
def chapter_plan(kind):
    return plan_experiment(default_config().replace(kind=kind))


@functools.cache
def short_plan(kind):
    """A short corner (about 0.9-1.2 s) for the slow python-control engine."""
    cfg = default_config().replace_key(
        "path.points", [(0.35, 0.0, 0.1), (0.357, 0.008, 0.104), (0.35, 0.014, 0.108)]
    )
    return plan_experiment(cfg.replace(kind=kind))


def _run(plan, model_delay, real_delay=None, **kw):
    robot = plan.config.robot_params.replace(input_delay=model_delay)
    real = None if real_delay is None else robot.replace(input_delay=real_delay)
    return evaluate(
        plan.trajectory,
        plan.path,
        robot,
        compensator=plan.config.compensator.kind,
        poles=plan.config.poles,
        real_robot=real,
        settle_time=kw.pop("settle_time", 0.5),
        **kw,
    )


def _random_input(n=300, seed=0):
    rng = np.random.default_rng(seed)
    return 0.5 + np.cumsum(rng.normal(size=(n, 3)) * 1e-3, axis=0)


# ----------------------------------------------------------------- simulate_servos


def test_the_engines_agree_on_a_delayed_saturating_input():
    # the fast engine shifts the held input, the reference runs a python-control delay line
    # in series with the sampled servos: two computations of one delayed, saturating servo
    u = _random_input()
    args = (u, DT, (15.0, 12.0, 18.0), (15.0, 17.0, 13.0), 0.72)
    ref = simulate_servos(*args, engine="control", input_delay=DELAY)
    fast = simulate_servos(*args, engine="fast", input_delay=DELAY)
    assert ref.saturated.any()
    # both engines agree to about 1e-9 rad without a delay (module docstring)
    np.testing.assert_allclose(fast.theta, ref.theta, atol=1e-8, rtol=0)
    np.testing.assert_allclose(fast.demand, ref.demand, atol=1e-6, rtol=0)
    # and on the data before the first sample (the shift registers' initial state)
    prior = u[0] - 0.01
    ref = simulate_servos(*args, engine="control", input_delay=DELAY, prior_input=prior)
    fast = simulate_servos(*args, engine="fast", input_delay=DELAY, prior_input=prior)
    np.testing.assert_allclose(fast.theta, ref.theta, atol=1e-8, rtol=0)
    assert (
        np.abs(fast.theta[:, 2] - simulate_servos(*args, input_delay=DELAY).theta[:, 2]).max()
        > 1e-6
    )


def test_a_delayed_servo_from_rest_is_the_undelayed_one_shifted():
    # at rest at u[0] with u[i < 0] = u[0], the delayed servo sits still for d samples and
    # then does what the undelayed one did: theta_d[k] = theta_0[k - d] (reference engine)
    u = _random_input(200, seed=1)
    x0 = np.column_stack([u[0], np.zeros(3)])
    d0 = simulate_servos(u, DT, 15.0, 15.0, 0.72, engine="control", initial_state=x0)
    dd = simulate_servos(
        u, DT, 15.0, 15.0, 0.72, engine="control", initial_state=x0, input_delay=DELAY
    )
    for j, d in enumerate(DELAY):
        np.testing.assert_allclose(dd.theta[:d, j], u[0, j], atol=1e-15, rtol=0)
        np.testing.assert_allclose(dd.theta[d:, j], d0.theta[: 200 - d, j], atol=1e-12, rtol=0)


def test_delay_line_and_delayed_input():
    import control

    line = delay_line(DELAY, DT)
    assert line.nstates == sum(DELAY) and line.isdtime(strict=True)
    u = _random_input(20, seed=2)
    x0 = np.repeat(u[0], DELAY)  # the registers start full of the first sample
    out = control.input_output_response(line, np.arange(20) * DT, u.T, x0).outputs.T
    np.testing.assert_array_equal(out, delayed_input(u, DELAY))
    for j, d in enumerate(DELAY):
        np.testing.assert_array_equal(out[d:, j], u[: 20 - d, j])
    for bad in (-1, 1.5, (1, 2), True):
        with pytest.raises(ParameterError, match="input_delay"):
            simulate_servos(u, DT, 15.0, 15.0, 0.72, input_delay=bad)


# --------------------------------------------------------------------- evaluate


@pytest.mark.parametrize("kind", COMPENSATORS)
def test_a_known_delay_is_compensated_exactly(kind):
    # sent d samples early and applied d samples late, the data reach the servo as without
    # a delay: the same run sample for sample, from the first sample (no start-up transient)
    plan = chapter_plan(kind)
    base = _run(plan, (0, 0, 0))
    delayed = _run(plan, DELAY)
    np.testing.assert_array_equal(delayed.response.theta, base.response.theta)
    np.testing.assert_array_equal(delayed.contour_error, base.contour_error)
    n = base.u.shape[0]
    for j, d in enumerate(DELAY):
        # the data sent are the undelayed ones d samples early, the last held
        np.testing.assert_array_equal(delayed.u[: n - d, j], base.u[d:, j])
        np.testing.assert_array_equal(delayed.u[n - d :, j], base.u[-1, j])
    # taught_data on its own sends the same
    traj, robot = plan.trajectory, plan.config.robot_params.replace(input_delay=DELAY)
    sent = taught_data(
        traj.q, DT, robot, kind=kind, poles=plan.config.poles, qd=traj.qd, qdd=traj.qdd
    )
    np.testing.assert_array_equal(sent[: len(traj) - 2], delayed.u[: len(traj) - 2])


# slow: python-control's engine (the independent oracle) runs sample by sample, about 5 s
# for this short plan; the fast engine's delays are the fast tier's tests above
@pytest.mark.slow
@pytest.mark.parametrize("kind", COMPENSATORS)
def test_the_reference_engine_runs_the_delays_as_the_fast_one(kind):
    # python-control's engine with its own delay line: a matched delay gives the undelayed
    # run, a real servo later than the model the same late run as the fast engine
    plan = short_plan(kind)
    base = _run(plan, (0, 0, 0), settle_time=0.05)
    ref = _run(plan, DELAY, settle_time=0.05, engine="control")
    np.testing.assert_allclose(ref.response.theta, base.response.theta, atol=1e-8, rtol=0)
    np.testing.assert_allclose(ref.contour_error, base.contour_error, atol=1e-8, rtol=0)
    late_fast = _run(plan, DELAY, (1, 2, 2), settle_time=0.05)
    late_ref = _run(plan, DELAY, (1, 2, 2), settle_time=0.05, engine="control")
    assert np.abs(late_fast.response.theta - base.response.theta).max() > 1e-5
    np.testing.assert_allclose(late_ref.response.theta, late_fast.response.theta, atol=1e-8)


@pytest.mark.parametrize("kind", COMPENSATORS)
def test_a_real_servo_later_than_the_model_leaves_the_path(kind):
    # joint 2 two samples later than the model: the joints fall out of step and the arm
    # leaves the lines by about |J_2 qd_2| 2 t_s (0.15 m/s * 2 ms ~ 0.3 mm at most), so
    # the contour error grows; a delay common to all joints only delays the same motion
    plan = chapter_plan(kind)
    matched = _run(plan, DELAY)
    late = _run(plan, DELAY, (1, 2, 2))
    common = _run(plan, DELAY, (2, 1, 3))
    n = matched.planned_samples
    line = np.char.startswith(plan.trajectory.labels.astype(str), "line")

    def rms(loop):
        return float(np.sqrt(np.mean(loop.contour_error**2)))

    assert rms(late) > 1.1 * rms(matched)
    if kind != "none":  # without a compensator the servo's own lag (1/Kp ~ 67 ms) dominates
        assert late.contour_error[:n][line].max() > 5e-5 + matched.contour_error[:n][line].max()
    if kind in ("inverse", "zpetc"):
        # the model inverses run the plan itself: on the lines only the plan's own 0.5 um
        assert matched.contour_error[:n][line].max() < 1e-6
    # the common delay traces the same path one sample later (only the settling run is
    # one sample shorter): the same contour error
    assert rms(common) == pytest.approx(rms(matched), rel=1e-6)


def test_the_check_can_fail_on_a_late_servo():
    plan = chapter_plan("inverse")
    cfg = plan.config
    model = cfg.robot_params.replace(input_delay=DELAY)
    kw = dict(
        compensator="inverse",
        poles=cfg.poles,
        rated_speed=cfg.planner_params.rated_speed,
        corner_speed=cfg.planner_params.corner_speed_limit,
        tolerance=cfg.planner.tolerance,
        settle_time=0.5,
    )
    ok = check_closed_loop(plan.trajectory, plan.path, model, [model], **kw)
    late = check_closed_loop(
        plan.trajectory, plan.path, model, [model.replace(input_delay=(1, 0, 5))], **kw
    )
    assert ok.ok, ok.violations()
    assert not late.ok and not late.error_ok, late.violations()


def test_effects_free_real_servo_matches_eq4_and_noise_only_touches_the_encoder():
    plan = chapter_plan("inverse")
    base = _run(plan, DELAY, (1, 1, 2))
    # no effects, but through simulate_real_servos: an independent engine, the same servo
    zero = _run(plan, DELAY, (1, 1, 2), effects=ServoEffects())
    np.testing.assert_allclose(zero.response.theta, base.response.theta, atol=1e-9, rtol=0)
    np.testing.assert_allclose(zero.contour_error, base.contour_error, atol=1e-9, rtol=0)
    # encoder noise and quantization change the measured angles, not the arm
    noisy = _run(plan, DELAY, (1, 1, 2), effects=ServoEffects(noise_std=(2e-5,) * 3, seed=3))
    np.testing.assert_allclose(noisy.response.theta, base.response.theta, atol=1e-9, rtol=0)
    np.testing.assert_allclose(noisy.contour_error, base.contour_error, atol=1e-9, rtol=0)
    # ~6000 samples per joint: the sample std is within ~1 % (3 sigma ~ 3 %) of 2e-5
    err = noisy.measured - noisy.response.theta
    np.testing.assert_allclose(err.std(axis=0), 2e-5, rtol=0.05)
    step = 1e-5
    coarse = _run(plan, DELAY, effects=ServoEffects(quantization=(step,) * 3))
    ratio = coarse.measured / step
    np.testing.assert_allclose(ratio, np.round(ratio), atol=1e-6, rtol=0)
    assert np.abs(coarse.measured - coarse.response.theta).max() <= 0.5 * step * (1 + 1e-9)
    log = coarse.run_log()
    np.testing.assert_array_equal(log.u, coarse.u)
    np.testing.assert_array_equal(log.theta, coarse.measured)
    with pytest.raises(ParameterError, match="effects"):
        _run(plan, DELAY, effects={"noise_std": 1e-5})


# ----------------------------------------------------------------- run_experiment


@pytest.mark.bitwise  # two separate plans compared bit for bit (see .ci/run)
def test_run_experiment_with_a_model_delay_runs_as_without_one():
    base = run_experiment()
    cfg = default_config().replace_key("servo.input_delay", list(DELAY))
    delayed = run_experiment(cfg)
    assert delayed.metrics.max_contour_error_m == base.metrics.max_contour_error_m
    np.testing.assert_array_equal(
        delayed.closed_loop.response.theta, base.closed_loop.response.theta
    )
    n = len(base.trajectory)
    for j, d in enumerate(DELAY):
        np.testing.assert_array_equal(delayed.plan.taught[: n - d, j], base.plan.taught[d:, j])


def test_run_experiment_runs_the_real_servo_effects():
    cfg = default_config().replace_key("real_servo.noise_std", 1e-5)
    assert cfg.real_robot_params is None and cfg.real_servo_effects is not None
    res = run_experiment(cfg)
    base = run_experiment()
    loop = res.closed_loop
    assert loop.measured is not None and np.abs(loop.measured - loop.response.theta).max() > 0
    # the noise is the encoder's: the arm and its contour error are those of eq. (4)
    assert res.metrics.max_contour_error_m == pytest.approx(
        base.metrics.max_contour_error_m, abs=1e-9
    )


@pytest.mark.bitwise  # two separate plans compared bit for bit (see .ci/run)
def test_simulate_writes_a_run_log(tmp_path, capsys):
    from mk3s_control.cli.app import main
    from mk3s_control.config import config_to_toml, load_config
    from mk3s_control.io.runlog import read_run_log

    step = 1e-5
    cfg = (
        default_config()
        .replace_key("servo.input_delay", list(DELAY))
        .replace_key("real_servo.quantization", step)
    )
    (tmp_path / "c.toml").write_text(config_to_toml(cfg))
    assert load_config(tmp_path / "c.toml") == cfg
    out = tmp_path / "out"
    assert main(["simulate", str(tmp_path / "c.toml"), "-o", str(out), "--no-compare"]) == 0
    capsys.readouterr()
    log = read_run_log(out / "response.csv")
    # u is the taught data sent: trajectory.csv's for the plan, then held while settling
    traj = np.genfromtxt(
        out / "trajectory.csv", delimiter=",", names=True, dtype=None, encoding="utf-8"
    )
    n = traj.shape[0]
    taught = np.column_stack([traj[f"u{j}"] for j in (1, 2, 3)])
    np.testing.assert_array_equal(log.u[:n], taught)
    np.testing.assert_array_equal(log.u[n:], np.repeat(taught[-1:], len(log) - n, axis=0))
    np.testing.assert_allclose(log.t[:n], traj["t"], rtol=0, atol=1e-12)
    # and the data of the undelayed model, sent early
    base = plan_experiment(default_config()).taught
    for j, d in enumerate(DELAY):
        np.testing.assert_array_equal(taught[: n - d, j], base[d:, j])
    # theta is the encoder's reading: multiples of its step
    ratio = log.theta / step
    np.testing.assert_allclose(ratio, np.round(ratio), atol=1e-6, rtol=0)
