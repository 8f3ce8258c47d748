"""``mk3s-control identify`` and fit_config (issue 10): a run log in, a fitted configuration."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from printed import assert_same_printout

from mk3s_control.cli.app import main
from mk3s_control.cli.identify import fit_config, fit_lines, rest_lead_in
from mk3s_control.config import default_config, load_config
from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog, write_run_log
from mk3s_control.models.real_servo import simulate_real_servos
from mk3s_control.realarm.identify import JointFit, ServoFit
from mk3s_control.slack import SIM_RTOL, within

DT = 1e-3

#: A simulated real arm unlike its data sheet (Kp = Kv = 15): gains 10-17 % off, input
#: delays [1, 0, 2], 2-3 ms actuator lag, Coulomb friction 3 % of the limit, a 1e-5 rad
#: encoder with 1e-5 rad noise; the planner keeps a margin for what the servo model of
#: eq. (4) cannot hold (the lag and the friction): limits / 1.2 and 5 % of rho.  The
#: README's example (its "Real servos: identify" section), held below at its printed
#: precision (tests/printed.py: a fitted value's fifth digit is the CPU's).
README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
SECTION = README[README.index("### Real servos: identify") :]
REAL = re.search(r"```toml\n(.*?)```", SECTION, re.S).group(1)
KP, KV, DELAY, LAG = (17.0, 13.0, 16.5), (13.0, 17.5, 16.0), (1, 0, 2), (0.002, 0.003, 0.002)


def _block(command):
    m = re.search(r"```text\n\$ " + re.escape(command) + r"\n(.*?)```", SECTION, re.S)
    assert m, f"README has no example output of {command!r}"
    return m.group(1)


def _metrics(folder):
    return json.loads((folder / "metrics.json").read_text())


def test_identify_then_simulate_with_the_fit_meets_the_tolerance(tmp_path, monkeypatch, capsys):
    # issue 10's done criterion: simulate the real servo (the log is response.csv),
    # identify it, simulate again with the fit as the model: within rho, no saturation
    monkeypatch.chdir(tmp_path)  # the README's relative paths
    Path("real.toml").write_text(REAL)
    real = load_config("real.toml")
    assert real.real_robot_params.position_gain == KP
    assert real.real_robot_params.velocity_gain == KV
    assert real.real_robot_params.input_delay == DELAY
    assert real.real_servo_effects.actuator_lag == LAG
    rho = real.planner.tolerance
    steps = (
        "simulate real.toml -o run --no-compare",
        "identify run/response.csv real.toml -o fit.toml",
        "simulate fit.toml -o refit --no-compare",
    )
    for step in steps:
        capsys.readouterr()
        assert main(step.split()) == 0
        assert_same_printout(capsys.readouterr().out, _block(f"mk3s-control {step}"))
    fitted = load_config("fit.toml")
    servo = fitted.servo
    for j in range(3):
        # Kv within 3 %; the delay exact or at most tau / t_s above it, Kp then high by at
        # most Kp D / (1 - Kp D) for the D samples the lag adds (identify's docstring) + 1 %
        assert servo.velocity_gain[j] == pytest.approx(KV[j], rel=0.03)
        extra = servo.input_delay[j] - DELAY[j]
        assert 0 <= extra <= round(LAG[j] / DT)
        bias = KP[j] * extra * DT / (1 - KP[j] * extra * DT)
        assert abs(servo.position_gain[j] / KP[j] - 1) <= bias + 0.01, servo
    # the real servo in FIT.toml is the one that ran, written out in full
    assert fitted.real_robot_params == real.real_robot_params
    assert fitted.real_servo_effects == real.real_servo_effects
    first, refit = _metrics(Path("run")), _metrics(Path("refit"))
    assert first["max_contour_error_m"] > rho  # the data sheet's model does not meet rho
    assert within(refit["max_contour_error_m"], rho, SIM_RTOL), refit["max_contour_error_m"]
    assert max(refit["saturated_fraction"]) == 0.0
    assert within(refit["max_demand_over_limit"], 1.0, SIM_RTOL)


def _log(tmp_path, u, theta, name="log.csv"):
    path = tmp_path / name
    write_run_log(path, RunLog.from_samples(u, theta, DT))
    return path


def _refused(capsys, argv, match):
    assert main(argv) == 2
    cap = capsys.readouterr()
    assert cap.out == ""  # no number printed
    assert cap.err.count("\n") == 1 and "Traceback" not in cap.err
    assert match in cap.err, cap.err


def test_identify_refuses_a_bad_log_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,u1,u2,u3,theta1,theta2\n0,0,0,0,0,0\n")
    _refused(capsys, ["identify", str(bad), "-o", str(tmp_path / "f.toml")], "theta3")
    _refused(
        capsys, ["identify", str(tmp_path / "none.csv"), "-o", str(tmp_path / "f.toml")], "exist"
    )
    assert not (tmp_path / "f.toml").exists()


def test_identify_refuses_a_run_at_rest_and_a_tiny_excitation(tmp_path, capsys):
    n = 2000
    u = np.full((n, 3), 0.3)
    rest = tmp_path / "rest.csv"  # RunLog itself refuses it: written by hand
    rows = np.column_stack([np.arange(n) * DT, u, u + 1e-6 * np.sin(np.arange(n))[:, None]])
    np.savetxt(rest, rows, delimiter=",", header="t,u1,u2,u3,theta1,theta2,theta3", comments="")
    _refused(capsys, ["identify", str(rest), "-o", str(tmp_path / "f.toml")], "at rest")
    # a 1e-7 rad step under 1e-5 rad noise: no parameter is identifiable
    u[100:] += 1e-7
    run = simulate_real_servos(u, DT, 15.0, 15.0, 0.72, noise_std=1e-5, seed=1)
    tiny = _log(tmp_path, u, run.measured, "tiny.csv")
    _refused(capsys, ["identify", str(tiny), "-o", str(tmp_path / "f.toml")], "joint 1")
    assert not (tmp_path / "f.toml").exists()
    # the log itself is not overwritten
    _refused(capsys, ["identify", str(tiny), "-o", str(tiny)], "is its input")


def test_identify_refuses_a_log_of_another_sample_time(tmp_path, capsys):
    n = 200
    u = np.zeros((n, 3))
    u[10:] = 0.01
    path = tmp_path / "slow.csv"
    write_run_log(path, RunLog.from_samples(u, u, 2e-3))
    _refused(capsys, ["identify", str(path), "-o", str(tmp_path / "f.toml")], "sample_time")


def _joint(j, kp, kv, d, limit=None):
    return JointFit(
        joint=j,
        position_gain=kp,
        velocity_gain=kv,
        input_delay=d,
        max_joint_accel=limit,
        position_gain_interval=(0.99 * kp, 1.01 * kp),
        velocity_gain_interval=(0.99 * kv, 1.01 * kv),
        input_delay_interval=(d, d + 1),
        max_joint_accel_interval=None if limit is None else (0.99 * limit, 1.01 * limit),
        residual_rms=1.04e-5,
        actuator_lag=0.0,
        coulomb_friction=0.0,
        offset=0.0,
    )


FIT = ServoFit(
    joints=(
        _joint(1, 16.0, 14.0, 1),
        _joint(2, 13.0, 17.0, 0, 0.7),
        _joint(3, 17.5, 15.5, 2),
    ),
    sample_time=DT,
)


def test_fit_config_replaces_the_servo_and_keeps_the_rest():
    base = default_config().replace_key("planner.tolerance", 0.002)
    cfg = fit_config(FIT, base)
    assert cfg.servo.position_gain == (16.0, 13.0, 17.5)
    assert cfg.servo.velocity_gain == (14.0, 17.0, 15.5)
    assert cfg.servo.input_delay == (1, 0, 2)
    # the limit only where the log shows it, the configured one elsewhere
    assert cfg.servo.max_joint_accel == (0.72, 0.7, 0.72)
    assert cfg.planner.tolerance == 0.002 and cfg.path == base.path
    # [real_servo] was the model: it stays the model (now the fit)
    assert cfg.real_robot_params is None
    # a simulated real servo stays the one that ran, its fallbacks written out
    real = base.replace_key("real_servo.position_gain", [12.0, 12.0, 12.0])
    pinned = fit_config(FIT, real)
    assert pinned.real_robot_params == real.real_robot_params
    assert pinned.real_robot_params.velocity_gain == (15.0, 15.0, 15.0)
    with pytest.raises(ParameterError, match="sample_time"):
        fit_config(FIT, base.replace_key("planner.sample_time", 2e-3))
    with pytest.raises(ParameterError, match="fit"):
        fit_config("fit", base)


def test_fit_lines_name_every_value_and_interval():
    lines = fit_lines(FIT)
    assert len(lines) == 4 and "residual RMS [rad]" in lines[0]
    assert "16 (15.84-16.16)" in lines[1] and "1 (1-2)" in lines[1]
    assert "0.72 (not shown, kept)" in lines[1] and "0.7 (0.693-0.707)" in lines[2]
    assert lines[3].endswith("1.04e-05")


def test_the_rest_lead_in_starts_the_model_where_the_arm_rests():
    # a model-based compensator's first sample already holds the feedforward: the arm
    # rests at q[0] != u[0].  The lead-in holds the first measured angle before the run.
    n = 300
    u = np.repeat(0.002 + 0.01 * DT * np.arange(n)[:, None], 3, axis=1)
    theta = simulate_real_servos(u, DT, 15.0, 15.0, 5.0, initial_state=np.zeros((3, 2))).theta
    log = RunLog.from_samples(u, theta, DT, start=0.5)
    led = rest_lead_in(log, 4)
    assert len(led) == n + 4 and led.sample_time == pytest.approx(DT)
    np.testing.assert_allclose(led.t[:5], 0.5 + DT * np.arange(-4, 1), atol=1e-12)
    np.testing.assert_array_equal(led.u[:4], np.zeros((4, 3)))
    np.testing.assert_array_equal(led.theta[4:], theta)
    # the model started at rest at u[0] of the led-in log is the arm's run
    from mk3s_control.closedloop.simulate import simulate_servos

    model = simulate_servos(led.u, DT, 15.0, 15.0, 5.0).theta[4:]
    np.testing.assert_allclose(model, theta, atol=1e-9, rtol=0)
    for bad in (0, 1.5, True):
        with pytest.raises(ParameterError, match="samples"):
            rest_lead_in(log, bad)
