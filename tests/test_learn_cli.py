"""Learning over trials: mk3s_control.realarm.trials and ``mk3s-control learn`` (issue 10, item 4).

The real servos are simulated (mk3s_control.models.real_servo) and differ from the model
[servo] (the chapter's data sheet, which the learning law uses): gains 10-17 % off,
input delays of 0-2 samples, 2-3 ms of amplifier lag, Coulomb friction, a 1e-5 rad
encoder and noise.  The done criterion is issue 10's: after at most 6 trials within
0.1 rho of the planned path and within rho of the objective path, no saturation in any
trial.
"""

import csv
import functools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from printed import assert_same_printout

from mk3s_control.cli.app import main
from mk3s_control.closedloop.experiment import plan_experiment
from mk3s_control.config import load_config
from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog, read_run_log, write_run_log
from mk3s_control.models.kinematics import forward_kinematics
from mk3s_control.models.real_servo import simulate_real_servos
from mk3s_control.realarm.learning import next_taught_data
from mk3s_control.realarm.trials import run_trials, trial_setup
from mk3s_control.slack import PLAN_RTOL, SIM_RTOL, within

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "real_servo.toml"
#: The example's real servo, written out here (not read from the config): the
#: independent second computation of a trial.
EXAMPLE_SERVO = dict(
    kp=[13.5, 17.0, 13.0],
    kv=[16.5, 13.0, 13.5],
    input_delay=[1, 0, 2],
    actuator_lag=0.002,
    coulomb_friction=0.01,
)


def _rows(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


@functools.lru_cache(maxsize=1)
def example():
    return load_config(EXAMPLE)


def _cli(*argv):
    return subprocess.run(
        [sys.executable, "-m", "mk3s_control", *map(str, argv)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )


# ------------------------------------------------------------------- the done criterion
def test_six_trials_of_the_example_keep_the_promise(tmp_path, monkeypatch, capsys):
    # as the README runs it (-o learned): its output at its printed precision
    # (tests/printed.py).  In this process (main(argv) is what the mk3s-control script calls;
    # the script itself, its exit status and its stderr from a shell are
    # test_usage_errors_from_the_shell_are_one_line_exit_2's)
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main(["learn", str(EXAMPLE), "--trials", "6", "-o", "learned"]) == 0
    captured = capsys.readouterr()
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    command = "$ mk3s-control learn examples/real_servo.toml --trials 6 -o learned\n"
    block = readme.split(command, 1)[1].split("```", 1)[0]
    assert_same_printout(captured.err + captured.out, block)  # a line per trial, the summary
    out = tmp_path / "learned"
    header, rows = _rows(out / "learning.csv")
    assert header[:3] == ["trial", "max_path_deviation_m", "max_contour_error_m"]
    assert rows.shape[0] == 6 and rows[:, 0].tolist() == list(range(6))
    rho = example().planner.tolerance
    col = {name: rows[:, k] for k, name in enumerate(header)}
    assert col["max_path_deviation_m"][-1] <= 0.1 * rho
    assert within(col["max_contour_error_m"][-1], rho, SIM_RTOL)
    assert not col["saturated"].any()
    # trial 0 (the compensator's data on a servo that is not its model) is far off: the
    # learning, not the plan, brings the arm onto it
    assert col["max_path_deviation_m"][0] > rho
    doc = json.loads((out / "learning.json").read_text())
    assert doc["kept_promises"] is True and len(doc["trials"]) == 6
    assert doc["configuration"]["real_servo"]["input_delay"] == [1, 0, 2]

    # the last row again, from the last trial's taught data run through the example's real
    # servo (its values written out above), aligned by the file's own time column
    t, u = _rows(out / "taught.csv")[1][:, 0], _rows(out / "taught.csv")[1][:, 1:]
    plan = plan_experiment(example())
    start = int(np.flatnonzero(np.isclose(t, 0.0, atol=1e-9))[0])
    # the first datum is where the arm rests, the plan's start (the law moves the rest of the
    # pre-roll: its corrections are sent early)
    assert start == 5 and np.array_equal(u[0], plan.trajectory.q[0])
    run = simulate_real_servos(u, 1e-3, accel_max=0.72, **EXAMPLE_SERVO)
    theta = run.theta[start:]
    dist = plan.path.distance(forward_kinematics(theta, plan.path.link_lengths))
    assert dist.max() == pytest.approx(col["max_contour_error_m"][-1], rel=1e-6)
    assert not run.saturated.any()
    # and the run log of that trial reads back (the --log mode's input)
    log = read_run_log(out / "last_trial.csv")
    np.testing.assert_array_equal(log.u, u)


def test_a_servo_further_off_converges_too():
    # gains 12-17 % off (softer joint 3), delays 2/1/0 samples, 3 ms lag, more friction
    config = (
        example()
        .replace_key("real_servo.position_gain", [12.5, 17.5, 13.0])
        .replace_key("real_servo.velocity_gain", [17.0, 12.5, 12.0])
        .replace_key("real_servo.input_delay", [2, 1, 0])
        .replace_key("real_servo.actuator_lag", 0.003)
        .replace_key("real_servo.coulomb_friction", 0.02)
        .replace_key("real_servo.noise_seed", 3)
    )
    rho = config.planner.tolerance
    records = run_trials(config, 7)  # trial 0 and 6 learning trials
    dev = [r.metrics.max_path_deviation_m for r in records]
    assert not any(r.metrics.saturated for r in records)
    assert dev[-1] <= 0.1 * rho, dev
    assert within(records[-1].metrics.max_contour_error_m, rho, SIM_RTOL)
    # the tracking error fell at least five-fold from the compensator's
    first, last = records[0].metrics, records[-1].metrics
    assert max(last.max_tracking_error_rad) < 0.2 * max(first.max_tracking_error_rad)


# ------------------------------------------------------------------- --log round trip
def _logged_trial(config, setup, u):
    """A trial of ``u`` on the example's real servo, as a log on the plan's time base."""
    run = simulate_real_servos(
        u, 1e-3, accel_max=0.72, quantization=1e-5, noise_std=1e-5, seed=5, **EXAMPLE_SERVO
    )
    return RunLog(setup.times(u.shape[0]), u, run.measured)


@pytest.mark.bitwise  # the CLI's plan against this test's, to 1e-15 (see .ci/run)
@pytest.mark.parametrize("preroll", ["setup", 0])
def test_learn_from_a_log_writes_next_taught_data(tmp_path, preroll):
    config = example()
    setup = trial_setup(config)
    plan = plan_experiment(config)
    n = len(plan.trajectory)
    pre = setup.preroll if preroll == "setup" else 0
    # the log a user would record: pre rows at rest at q[0], the plan's data, 300 settle rows
    q0 = np.repeat(plan.trajectory.q[:1], pre, axis=0)
    u = np.vstack([q0, plan.taught, np.repeat(plan.taught[-1:], 300, axis=0)])
    run = simulate_real_servos(
        u, 1e-3, accel_max=0.72, quantization=1e-5, noise_std=1e-5, seed=5, **EXAMPLE_SERVO
    )
    log = RunLog.from_samples(u, run.measured, 1e-3, start=-pre * 1e-3)
    write_run_log(tmp_path / "log.csv", log)
    out = tmp_path / "next"
    assert main(["learn", str(EXAMPLE), "--log", str(tmp_path / "log.csv"), "-o", str(out)]) == 0
    header, rows = _rows(out / "taught.csv")
    assert header == ["t", "u1", "u2", "u3"]
    # the same step computed here: the plan and its data behind the same pre-roll
    q = np.vstack([q0, plan.trajectory.q])
    base = np.vstack([q0, plan.taught])
    step = next_taught_data(q, base, log.u, log.theta, 1e-3, config.robot_params)
    np.testing.assert_allclose(rows[:, 1:], step.u, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rows[:, 0], (np.arange(len(step.u)) - pre) * 1e-3, atol=1e-12)
    assert len(step.u) >= pre + n
    doc = json.loads((out / "learning.json").read_text())
    assert doc["next"]["rows"] == len(step.u)
    assert doc["logged_trial"]["max_path_deviation_m"] > 0


@pytest.mark.bitwise  # the step computed twice, compared bit for bit (see .ci/run)
def test_run_trials_uses_the_log_of_the_trial_before():
    # trial 1's data is the learning step of trial 0's log: run_trials and learning_step agree
    config = example()
    records = run_trials(config, 2)
    assert [r.trial for r in records] == [0, 1]
    setup = trial_setup(config)
    np.testing.assert_array_equal(records[0].log.u, setup.held(setup.base))
    q, base = setup.q, setup.base
    step = next_taught_data(
        q, base, records[0].log.u, records[0].log.theta, 1e-3, config.robot_params
    )
    np.testing.assert_array_equal(records[1].log.u, setup.held(step.u))
    # the contour error along the path is the metric's maximum
    assert records[1].contour_error.max() == pytest.approx(
        records[1].metrics.max_contour_error_m, rel=1e-12
    )


# ------------------------------------------------------------------- refusals
@pytest.fixture(scope="module")
def good_log(tmp_path_factory):
    folder = tmp_path_factory.mktemp("log")
    config = example()
    setup = trial_setup(config)
    log = _logged_trial(config, setup, setup.held(setup.base))
    write_run_log(folder / "log.csv", log)
    return folder, log


def _in_process(capsys, *argv):
    """``main(argv)`` in this process: (exit status, stderr); usage errors exit argparse's way."""
    capsys.readouterr()
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def _one_line_exit_2(result, match):
    code, err = result
    assert code == 2, err
    assert match in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--trials", "2", "--log", "LOG"], "not allowed with argument"),
        ([], "one of the arguments --log --trials is required"),
        (["--trials", "0"], "must be a whole number from 1 to"),
        (["--trials", "two"], "must be a whole number from 1 to"),
    ],
)
def test_bad_modes_are_one_line_exit_2(tmp_path, capsys, good_log, argv, match):
    argv = [str(good_log[0] / "log.csv") if a == "LOG" else a for a in argv]
    _one_line_exit_2(_in_process(capsys, "learn", EXAMPLE, *argv, "-o", tmp_path / "o"), match)
    assert not (tmp_path / "o").exists()


def test_a_missing_config_is_one_line_exit_2(tmp_path, capsys):
    result = _in_process(capsys, "learn", tmp_path / "nope.toml", "--trials", 1, "-o", tmp_path)
    _one_line_exit_2(result, "nope.toml")


def test_usage_errors_from_the_shell_are_one_line_exit_2(tmp_path):
    proc = _cli("learn", EXAMPLE, "-o", tmp_path / "o")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "one of the arguments --log --trials is required" in proc.stderr


def _bad_log(folder, name, log=None, text=None):
    path = folder / name
    if text is not None:
        path.write_text(text)
    else:
        write_run_log(path, log)
    return path


def test_bad_logs_are_one_line_exit_2(tmp_path, capsys, good_log):
    _, log = good_log
    t, u, th = log.t, log.u, log.theta
    n = len(trial_setup(example()).plan.trajectory)
    cases = {
        "missing column": (
            _bad_log(tmp_path, "a.csv", text="t,u1,u2,u3,theta1,theta2\n0,0,0,0,0,0\n"),
            "missing column 'theta3'",
        ),
        "sample time": (
            _bad_log(tmp_path, "b.csv", RunLog(t * 2, u, th)),
            "sample time",
        ),
        "short": (
            _bad_log(tmp_path, "c.csv", RunLog(t[: n // 2], u[: n // 2], th[: n // 2])),
            "must cover the plan",
        ),
        "half sample": (
            _bad_log(tmp_path, "d.csv", RunLog(t + 0.5e-3, u, th)),
            "whole number of samples",
        ),
        "after the start": (
            _bad_log(tmp_path, "e.csv", RunLog(t + 0.1, u, th)),
            "whole number of samples",
        ),
        "missing file": (tmp_path / "none.csv", "does not exist"),
    }
    for what, (path, match) in cases.items():
        result = _in_process(capsys, "learn", EXAMPLE, "--log", path, "-o", tmp_path / "o")
        try:
            _one_line_exit_2(result, match)
        except AssertionError as exc:
            raise AssertionError(f"{what}: {exc}") from None
    assert not (tmp_path / "o" / "taught.csv").exists()


def test_run_trials_refuses_bad_counts():
    for bad in (0, -1, 1.5, True, "3"):
        with pytest.raises(ParameterError, match="trials must be a whole number"):
            run_trials(example(), bad)
    with pytest.raises(ParameterError, match="config must be a Config"):
        trial_setup({"servo": {}})


# ------------------------------------------------------------------- broken promise
def test_a_saturating_trial_exits_1_and_still_writes(tmp_path, capsys):
    # a real servo much stiffer than the model: the compensator's data saturates it in
    # trial 0 already, which the learning cannot undo
    text = EXAMPLE.read_text().replace("[13.5, 17.0, 13.0]", "[22.0, 22.0, 22.0]")
    cfg = tmp_path / "stiff.toml"
    cfg.write_text(text)
    out = tmp_path / "o"
    code, err = _in_process(capsys, "learn", cfg, "--trials", 1, "-o", out, "-q")
    assert code == 1, err
    (line,) = err.strip().splitlines()
    assert line.startswith("mk3s-control: learning broke its promise: trial 0 saturated a joint")
    _, rows = _rows(out / "learning.csv")
    assert rows.shape[0] == 1 and rows[0, 6] == 1
    assert json.loads((out / "learning.json").read_text())["kept_promises"] is False


def test_a_plan_at_the_limit_is_refused_rather_than_learned_beyond_it(tmp_path, capsys):
    # planned at the limit ("auto" headroom: the data demands 0.999 of it on the model), the
    # learning has no room below the 0.95 margin: before the step-back to the last trial's
    # data it returned data predicted far above the limit; now no data that asks for more
    # than the margin is ever sent, and the run ends in one line (exit 1)
    text = EXAMPLE.read_text().replace("accel_headroom = 1.3", 'accel_headroom = "auto"')
    cfg = tmp_path / "at_limit.toml"
    cfg.write_text(text)
    code, err = _in_process(capsys, "learn", cfg, "--trials", 3, "-o", tmp_path / "o", "-q")
    assert code == 1, err
    last = err.strip().splitlines()[-1]
    assert "no taught data near the last trial's" in last and "planner.accel_headroom" in last
    assert "Traceback" not in err


# ------------------------------------------------------------------- the report's page
def test_the_learning_figure_draws_the_records():
    from mk3s_control.reporting.learning_plots import plot_learning

    config = example()
    setup = trial_setup(config)
    records = run_trials(config, 2, setup=setup)
    fig = plot_learning(records, setup.plan.trajectory, config.planner.tolerance)
    ax_d, ax_c, ax_t, ax_s = fig.axes
    np.testing.assert_allclose(
        ax_d.lines[0].get_ydata(), [1e3 * r.metrics.max_path_deviation_m for r in records]
    )
    np.testing.assert_allclose(
        ax_c.lines[0].get_ydata(), [1e3 * r.metrics.max_contour_error_m for r in records]
    )
    for j in range(3):
        np.testing.assert_allclose(
            ax_t.lines[j].get_ydata(), [r.metrics.max_tracking_error_rad[j] for r in records]
        )
    # along the path: the first and the last trial, the plan's arc length on the x axis
    first, last = ax_s.lines[0], ax_s.lines[1]
    assert np.max(first.get_ydata()) == pytest.approx(1e3 * records[0].contour_error.max())
    length = np.sum(np.linalg.norm(np.diff(setup.plan.trajectory.x, axis=0), axis=1))
    assert np.max(last.get_xdata()) == pytest.approx(length)
    with pytest.raises(ParameterError, match="at least one trial"):
        plot_learning([], setup.plan.trajectory, 1e-3)


# ------------------------------------------------------------------- room below the limit
def test_the_room_is_the_demand_of_the_plan_followed_on_the_model():
    from mk3s_control.realarm.trials import learning_room

    config = example()
    plan = plan_experiment(config)
    # the model inverse's data makes the model follow the plan, so it demands (at least) the
    # plan's own acceleration, which the example plans at 1/1.3 of the limit
    qdd = np.abs(plan.trajectory.qdd).max(axis=0) / 0.72
    room = learning_room(config)
    assert np.all(room >= 0.99 * qdd) and np.all(room < 0.95)
    assert within(qdd, 1 / 1.3, PLAN_RTOL)


def test_a_plan_at_the_limit_is_warned_about(tmp_path, capsys):
    # the example without its [planner] table: the plan rides the limit (accel_headroom auto)
    text = EXAMPLE.read_text()
    start, end = text.index("[planner]"), text.index("[real_servo]")
    cfg = tmp_path / "tight.toml"
    cfg.write_text(text[:start] + text[end:])
    code, err = _in_process(capsys, "learn", cfg, "--trials", 1, "-o", tmp_path / "o")
    assert "no room below the acceleration limit" in err and "accel_headroom" in err
    doc = json.loads((tmp_path / "o" / "learning.json").read_text())
    assert max(doc["plan_demand_share_of_limit"]) > 0.95
