"""Commissioning an arm from its data sheet (issue 19): the arms, the safe trial, the loop.

The arms are simulated eq. (4) servos with the effects of ``[real_servo]``
(:mod:`mk3s_control.models.real_servo`), drawn by helper ``arms``'s
:func:`~mk3s_control.realarm.servo_arms.random_servo_arm` (gains up to +-15 %,
delays 0-3 samples, lags up to 3 ms, limits 0.9-1.1 x the data sheet's, friction,
encoder noise) and run through :class:`~mk3s_control.realarm.arms.SimulatedArm`, which
keeps the simulation's own saturation flags: "no trial saturates" is judged on
those, not on the commissioning's estimate.  The optimum is toppra's at the arm's
true limits (the drive's less the Coulomb friction, ``ServoArm.available_accel``).
"""

import csv
import itertools
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mk3s_control.cli.app import main
from mk3s_control.config import default_config, load_config
from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog, RunLogError, read_run_log, write_run_log
from mk3s_control.models.real_servo import ServoEffects
from mk3s_control.realarm.arms import (
    CommandArm,
    SimulatedArm,
    StepArm,
    StepPending,
    check_log_matches,
)
from mk3s_control.realarm.commission import (
    PREROLL_TIME,
    SAFE_ACCEL_FRACTION,
    commission,
    commission_setup,
    safe_config,
)

DT = 1e-3


def _peak_demand(run) -> np.ndarray:
    return np.maximum(np.abs(run.demand), np.abs(run.demand_end)).max(axis=0)


# ------------------------------------------------------------------------ the safe trial
@pytest.fixture(scope="module")
def safe_setup():
    return commission_setup(safe_config(default_config()))


def test_safe_trial_has_its_preroll_and_fraction(safe_setup):
    """The safe plan: at rest at its first row for >= 0.3 s, at 1/8 of the limits."""
    s = safe_setup
    assert s.preroll * DT >= PREROLL_TIME - 1e-12
    assert np.all(s.base[: s.preroll] == s.base[0])
    qdd = np.abs(np.diff(s.plan.trajectory.q, 2, axis=0)).max(axis=0) / DT**2
    # the planner meets its limits to its own slack; 1e-6 covers the second difference
    assert np.all(qdd <= SAFE_ACCEL_FRACTION * 0.72 * (1 + 1e-6))


# every corner of the learning law's data-sheet uncertainty (gains +-30 %, delays 0-2,
# lags 0 or 5 ms), on an arm with half the data sheet's acceleration
CORNERS = list(itertools.product((0.7, 1.3), (0.7, 1.3), (0, 2), (0.0, 5e-3)))


@pytest.mark.parametrize("fp, fv, delay, lag", CORNERS[::3])
def test_safe_trial_stays_linear_on_half_the_acceleration(safe_setup, fp, fv, delay, lag):
    """An arm with half the data sheet's acceleration does not saturate in the safe trial."""
    ds = default_config().robot_params
    robot = ds.replace(
        position_gain=tuple(fp * k for k in ds.position_gain),
        velocity_gain=tuple(fv * k for k in ds.velocity_gain),
        max_joint_accel=tuple(0.5 * a for a in ds.max_joint_accel),
        input_delay=(delay,) * 3,
    )
    arm = SimulatedArm.from_params(robot, ServoEffects(actuator_lag=lag, coulomb_friction=0.01))
    u = safe_setup.held(safe_setup.base)
    arm(safe_setup.times(u.shape[0]), u)
    run = arm.runs[-1]
    assert not run.saturated.any()
    # the module's derivation: at most 0.68 of the half limit over this box (margin 1.47)
    assert np.all(_peak_demand(run) <= 0.75 * 0.5 * np.asarray(ds.max_joint_accel))


# ------------------------------------------------------------------------ the log check
def _log_of(t, u, theta=None):
    return RunLog(t, u, u if theta is None else theta)


def test_log_of_another_trial_is_refused(safe_setup):
    u = safe_setup.held(safe_setup.base)
    t = safe_setup.times(u.shape[0])
    check_log_matches(_log_of(t, u), t, u)  # its own log passes
    with pytest.raises(RunLogError, match="rows"):
        check_log_matches(_log_of(t[:-10], u[:-10]), t, u)
    with pytest.raises(RunLogError, match="time base"):
        check_log_matches(_log_of(t + DT, u), t, u)
    other = u.copy()
    other[500:, 1] += 1e-4  # another plan's data: a tenth of a mrad off
    with pytest.raises(RunLogError, match="u2 on row 502.*another trial or plan") as err:
        check_log_matches(_log_of(t, other), t, u, where="log.csv")
    assert "\n" not in str(err.value)


# ------------------------------------------------------------------------ the command arm
ECHO_ARM = """
import sys
import numpy as np
taught, log = sys.argv[1], sys.argv[2]
d = np.loadtxt(taught, delimiter=",", skiprows=1)
t, u = d[:, 0], d[:, 1:4]
theta = np.empty_like(u)
theta[0] = u[0]
for k in range(1, len(t)):  # a first-order lag of 20 ms: a joint that follows
    theta[k] = theta[k - 1] + (u[k - 1] - theta[k - 1]) * (t[k] - t[k - 1]) / 0.02
shift = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
with open(log, "w") as fh:
    fh.write("t,u1,u2,u3,theta1,theta2,theta3\\n")
    for k in range(len(t)):
        row = [t[k], *(u[k] + shift), *theta[k]]
        fh.write(",".join(repr(float(x)) for x in row) + "\\n")
"""


@pytest.fixture
def echo_script(tmp_path):
    path = tmp_path / "arm.py"
    path.write_text(textwrap.dedent(ECHO_ARM))
    return path


def _small_data(n=400):
    t = (np.arange(n) - 300) * DT
    u = np.zeros((n, 3))
    u[300:] = np.linspace(0, 0.01, n - 300)[:, None] * np.array([1.0, -1.0, 0.5])
    return t, u


def test_command_arm_runs_a_python_script(tmp_path, echo_script):
    t, u = _small_data()
    arm = CommandArm(f"{sys.executable} {echo_script} {{taught}} {{log}}", workdir=tmp_path)
    log = arm(t, u)
    np.testing.assert_array_equal(log.u, u)
    # the script's lag, computed here again: theta follows u from behind
    assert np.all(np.abs(log.theta[-1]) < np.abs(u[-1]))
    assert (tmp_path / "trial-0" / "taught.csv").exists()
    assert read_run_log(tmp_path / "trial-0" / "log.csv").theta.shape == (len(t), 3)


def test_command_arm_refuses_a_log_of_other_data(tmp_path, echo_script):
    t, u = _small_data()
    arm = CommandArm(f"{sys.executable} {echo_script} {{taught}} {{log}} 0.001", workdir=tmp_path)
    with pytest.raises(RunLogError, match="another trial or plan"):
        arm(t, u)


def test_failing_command_is_one_line(tmp_path):
    t, u = _small_data()
    bad = tmp_path / "bad.py"
    bad.write_text("import sys\nprint('encoder not found', file=sys.stderr)\nsys.exit(3)\n")
    arm = CommandArm(f"{sys.executable} {bad} {{taught}} {{log}}", workdir=tmp_path)
    with pytest.raises(ParameterError, match="exit status 3.*encoder not found") as err:
        arm(t, u)
    assert "\n" not in str(err.value)
    with pytest.raises(ParameterError, match="taught"):
        CommandArm("cat {log}")


# ------------------------------------------------------------------------ the step arm
def test_step_arm_over_two_steps(tmp_path):
    """Each call reads trial-K/log.csv or writes trial-K/taught.csv and stops."""
    t, u = _small_data()
    with pytest.raises(StepPending) as pending:
        StepArm(tmp_path)(t, u)
    assert pending.value.trial == 0
    sent = np.loadtxt(tmp_path / "trial-0" / "taught.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(sent[:, 1:], u)  # 17 digits: exact
    write_run_log(tmp_path / "trial-0" / "log.csv", RunLog(sent[:, 0], sent[:, 1:], u))
    arm = StepArm(tmp_path)  # a new call of the command: replays trial 0
    log = arm(t, u)
    np.testing.assert_array_equal(log.u, u)
    with pytest.raises(StepPending) as pending:
        arm(t, u + 1e-3)
    assert pending.value.trial == 1
    assert (tmp_path / "trial-1" / "taught.csv").exists()
    # the user's log of trial 1 for other data than was sent is refused
    write_run_log(tmp_path / "trial-1" / "log.csv", RunLog(t, u, u))
    replay = StepArm(tmp_path)
    replay(t, u)
    with pytest.raises(RunLogError, match="another trial or plan"):
        replay(t, u + 1e-3)


# ------------------------------------------------------------------------ the whole loop
def _optimum(config, arm):
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.optimal import time_optimal

    path = plan_experiment(config.replace_key("planner.accel_headroom", "none")).path
    limits = tuple(arm.available_accel().min(axis=1))
    robot = config.robot_params.replace(max_joint_accel=limits)
    return time_optimal(path, robot, config.planner_params).duration


def _check_done(config, res, runs, true_arm):
    """Issue 19's done criteria on one commissioning of a simulated arm."""
    rho = config.planner.tolerance
    trial_runs = [r for i, r in enumerate(runs) if i not in (1, 2, 3)]  # the limit probes
    assert len(res.trials) <= 8
    assert len(trial_runs) == len(res.trials)
    assert not any(r.saturated.any() for r in trial_runs)
    final = res.trials[res.final_trial]
    assert final.path_error <= 0.05 * rho
    assert final.contour_error <= rho
    assert res.motion_time <= 1.10 * _optimum(config, true_arm)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_commission_meets_the_done_criteria(seed):
    from mk3s_control.realarm.servo_arms import random_servo_arm

    config = default_config()
    true_arm = random_servo_arm(seed)
    arm = SimulatedArm.from_params(true_arm.robot, true_arm.effects)
    res = commission(config, arm)
    _check_done(config, res, arm.runs, true_arm)
    assert res.converged
    assert res.trials[0].kind == "safe" and res.trials[1].kind == "identify"


def last_trial(toml_text: str) -> str:
    """The trial that ran the final taught data, as commissioned.toml's header says."""
    return toml_text.split("(trial ", 1)[1].split(" ", 1)[0]


REAL_SERVO = """
[real_servo]
position_gain = [13.5, 17.0, 13.0]
velocity_gain = [16.5, 13.0, 13.5]
input_delay = [1, 0, 3]
actuator_lag = 0.002
coulomb_friction = 0.015
quantization = 1e-5
noise_std = 1e-5
"""


@pytest.mark.slow
def test_commission_command_writes_its_folder(tmp_path, capsys):
    cfg = tmp_path / "arm.toml"
    cfg.write_text(REAL_SERVO)
    out = tmp_path / "out"
    assert main(["commission", str(cfg), "-o", str(out), "-q"]) == 0
    config = load_config(cfg)
    commissioned = load_config(out / "commissioned.toml")
    text = (out / "commissioned.toml").read_text()
    assert text.count("# commissioned:") >= 5
    # the fitted servo is the one that ran, within the fit's 5 % (the lag goes into a delay)
    np.testing.assert_allclose(
        commissioned.servo.position_gain, config.real_robot_params.position_gain, rtol=0.08
    )
    assert commissioned.real_robot_params == config.real_robot_params
    with open(out / "trials.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["kind"] == "safe" and len(rows) <= 8
    final = [r for r in rows if r["trial"] == last_trial(text)][0]
    assert final["saturated"] == "0"  # the estimate; the API tests check the arm's own flags
    rho = config.planner.tolerance
    assert float(final["path_error_m"]) <= 0.05 * rho
    taught = np.loadtxt(out / "taught.csv", delimiter=",", skiprows=1)
    assert taught[0, 0] <= -PREROLL_TIME + 1e-9  # the pre-roll is in it
    assert (out / "trajectory.csv").exists() and (out / "commission.pdf").exists()


@pytest.mark.slow
def test_commission_step_mode_over_two_steps(tmp_path, capsys):
    cfg = tmp_path / "arm.toml"
    cfg.write_text(REAL_SERVO)
    out = tmp_path / "out"
    assert main(["commission", str(cfg), "-o", str(out), "--step", "-q"]) == 0
    assert "trial 0: send" in capsys.readouterr().out
    config = load_config(cfg)
    arm = SimulatedArm(config)
    sent = np.loadtxt(out / "trial-0" / "taught.csv", delimiter=",", skiprows=1)
    # a log of the wrong data is refused in one line, exit 2, before any work on it
    write_run_log(out / "trial-0" / "log.csv", RunLog(sent[:, 0], sent[:, 1:] + 1e-3, sent[:, 1:]))
    assert main(["commission", str(cfg), "-o", str(out), "--step", "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert "another trial or plan" in err and "\n" not in err
    write_run_log(out / "trial-0" / "log.csv", arm(sent[:, 0], sent[:, 1:]))
    assert main(["commission", str(cfg), "-o", str(out), "--step", "-q"]) == 0
    assert "trial 1: send" in capsys.readouterr().out  # the first limit probe's data
    probe = np.loadtxt(out / "trial-1" / "taught.csv", delimiter=",", skiprows=1)
    assert probe.shape[1] == 4 and not (out / "commissioned.toml").exists()
    assert not arm.runs[0].saturated.any()  # the safe trial, on the arm of the config


def test_commission_refuses_bad_arguments():
    with pytest.raises(ParameterError, match="arm"):
        commission(default_config(), "not an arm")
    with pytest.raises(ParameterError, match="max_trials"):
        commission(default_config(), SimulatedArm(default_config()), max_trials=2)


def test_lazy_export():
    import mk3s_control

    assert mk3s_control.commission is commission
    assert Path(mk3s_control.__file__).exists()


# ------------------------------------------------------------------------ learn --log
def test_learn_refuses_a_log_of_another_plan(tmp_path, capsys):
    """``learn --log`` of a log recorded for another plan exits 2 with one line."""
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.models.real_servo import simulate_real_servos

    example = Path(__file__).resolve().parents[1] / "examples" / "real_servo.toml"
    config = load_config(example)
    other = plan_experiment(config.replace_key("planner.accel_headroom", 2.0))
    u = np.vstack([other.taught, np.repeat(other.taught[-1:], 2000, axis=0)])
    run = simulate_real_servos(u, DT, 15.0, 15.0, 0.72)
    write_run_log(tmp_path / "other.csv", RunLog.from_samples(u, run.theta, DT))
    code = main(
        ["learn", str(example), "--log", str(tmp_path / "other.csv"), "-o", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "another trial or plan" in err and "\n" not in err
    assert not (tmp_path / "o" / "taught.csv").exists()


# ------------------------------------------------------------------------ the limit probe
@pytest.mark.parametrize("seed", [2])  # limits 0.66-0.69 rad/s^2, below the data sheet's
def test_probe_finds_the_drive_limit(seed):
    """The probe's limit is the drive's, within 4 % (the friction's share and the noise)."""
    from mk3s_control.realarm.capability import limit_probe
    from mk3s_control.realarm.learning import DATA_SHEET
    from mk3s_control.realarm.measured import ServoModel, drive_limits
    from mk3s_control.realarm.servo_arms import random_servo_arm

    true = random_servo_arm(seed)
    ds = default_config().robot_params
    # the model the commissioning would have after the fit: the true servo
    model = ServoModel(true.robot, (0.0,) * 3, true.effects.coulomb_friction, DATA_SHEET, "true")
    q0 = np.array([0.0, 0.6, -1.2])
    t, u = limit_probe(q0, true.robot, sample_time=DT)
    limits, source = drive_limits([true(t, u)], model, ds.max_joint_accel)
    assert "j1, j2, j3" in source
    np.testing.assert_allclose(limits, true.robot.max_joint_accel, rtol=0.04)


@pytest.mark.slow
def test_commission_meets_the_done_criteria_on_the_rigid_body_arm():
    """Issue 19's criteria on the coupled arm (pinocchio), heavy payload, gravity feed-forward off.

    The true limits are the rigid arm's own available acceleration, read
    along a held pose at the path's start by the arm's model (not by the
    commissioning's estimate), the least over the log and both directions.
    """
    pytest.importorskip("pinocchio")
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.optimal import time_optimal
    from mk3s_control.realarm.commission import commission_setup, safe_config
    from mk3s_control.realarm.rigid_arm import rigid_arm

    config = default_config()
    rho = config.planner.tolerance
    body = rigid_arm("heavy")
    runs: list = []

    def arm(t, u):
        run = body.run(t, u)
        runs.append(run)
        return run.log

    res = commission(config, arm)
    trial_runs = [r for i, r in enumerate(runs) if not (res.probe is not None and 1 <= i <= 3)]
    assert len(res.trials) <= 8 and len(trial_runs) == len(res.trials)
    assert not any(bool(np.any(r.saturated)) for r in trial_runs)
    final = res.trials[res.final_trial]
    assert final.path_error <= 0.05 * rho
    assert final.contour_error <= rho
    setup = commission_setup(safe_config(config))
    u = setup.held(setup.base)
    limits = np.nanmin(body.available_accel(body.run(setup.times(u.shape[0]), u)), axis=(0, 2))
    path = plan_experiment(config.replace_key("planner.accel_headroom", "none")).path
    robot = config.robot_params.replace(max_joint_accel=tuple(limits))
    assert res.motion_time <= 1.10 * time_optimal(path, robot, config.planner_params).duration
