import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from mk3s_control.cli.app import main
from mk3s_control.config import config_from_dict, config_to_toml, default_config, tomllib
from mk3s_control.slack import PLAN_RTOL, SIM_RTOL, within


def test_models_prints_the_chapter_compensator(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    # eq. (16) with Kp = Kv = 15, mu = -60, gamma = -200, by hand:
    # B = (15 - 200)(-120) + 225 + 3600 - 3000 = 23025; a0 = 720000; a3 = B / 225
    assert "a0 = 720000" in out and "a3 = 102.333" in out
    assert "(23025 s + 720000)" in out


@pytest.mark.parametrize(
    "argv, match",
    [
        (["models", "--mu1", "3"], "mu1 must be a stable pole"),
        (["models", "--kp", "abc"], "invalid float value"),
        (["models", "--kv", "0"], "kv must be positive"),
        ([], "required"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_input_is_one_line_on_stderr_and_exit_2(argv, match, capsys):
    # in this process: main(argv) is what `python -m mk3s_control` and the script run, and a
    # usage error leaves it by argparse's SystemExit
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    assert code == 2
    assert match in captured.err
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
    assert captured.out == ""


@pytest.mark.parametrize(
    "argv, match",
    [
        (["models", "--kv", "0"], "kv must be positive"),  # a value the toolbox refuses
        ([], "required"),  # a usage error, argparse's
    ],
)
def test_bad_input_from_the_shell_is_one_line_on_stderr_and_exit_2(argv, match):
    # the same through `python -m mk3s_control`: the exit status and stderr of a process
    # (one of each kind of error above; a process start costs a second or two)
    proc = subprocess.run(
        [sys.executable, "-m", "mk3s_control", *argv], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert match in proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stdout == ""


# ----------------------------------------------------------------- plan / simulate / config

TRAJ_COLS = ["t"] + [f"{p}{j}" for p in ("q", "qd", "qdd", "u") for j in (1, 2, 3)]
TRAJ_COLS += ["x", "y", "z", "speed", "segment"]
RESP_COLS = ["t"] + [
    f"{p}{j}" for p in ("u", "theta", "thetad", "thetadd", "sat") for j in (1, 2, 3)
]
RESP_COLS += ["x", "y", "z", "speed", "contour_error"]


def _read(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def test_config_prints_the_default_and_reads_back(capsys):
    assert main(["config"]) == 0
    text = capsys.readouterr().out
    assert config_from_dict(tomllib.loads(text)) == default_config()
    for key in ("link_lengths", "position_gain", "regulator_poles", "points", "sample_time"):
        assert key in text


def test_round_trip_config_edit_simulate(tmp_path, capsys):
    text = config_to_toml().replace("tolerance = 0.001", "tolerance = 0.002")
    cfg = tmp_path / "my.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", str(cfg), "-o", str(out)]) == 0
    table = capsys.readouterr().out
    assert "proposed" in table and "conventional" in table and "max contour error [mm]" in table
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "metrics.json",
        "response.csv",
        "trajectory.csv",
        "trajectory.json",
    ]
    head, rows = _read(out / "trajectory.csv")
    assert head == TRAJ_COLS
    data = np.array([[float(c) for c in r[:-1]] for r in rows])
    t = data[:, 0]
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=1e-9)  # sample_time in s
    # speed in m/s: matches finite differences of x, y, z (m) over t (s)
    fd = np.linalg.norm(np.gradient(data[:, 13:16], t, axis=0), axis=1)
    assert np.abs(fd - data[:, 16])[1:-1].max() < 1e-3
    # angles in radians: joint 3 of the chapter's start point is ~2.0 rad (elbow up)
    assert 1.5 < data[0, 3] < 2.5
    rhead, rrows = _read(out / "response.csv")
    assert rhead == RESP_COLS
    resp = np.array([[float(c) for c in r] for r in rrows])
    assert set(np.unique(resp[:, 13:16])) <= {0.0, 1.0}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["method"] == "proposed"
    assert metrics["max_contour_error_m"] == pytest.approx(resp[:, 20].max(), rel=1e-12)
    assert metrics["motion_time_s"] == pytest.approx(t[-1], rel=1e-12)
    # the edited tolerance took effect: the plan deviates up to 2 mm, more than 1 mm
    deviation = metrics["plan"]["max_path_deviation_m"]
    assert deviation > 1e-3 and within(deviation, 2e-3, PLAN_RTOL)


def test_plan_conventional_writes_only_the_trajectory(tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(["plan", "--method", "conventional", "-o", str(out)]) == 0
    assert "conventional" in capsys.readouterr().out
    head, rows = _read(out / "trajectory.csv")
    assert head == TRAJ_COLS
    speed = np.array([float(r[16]) for r in rows])
    # conventional: uniform 0.05 m/s except at the start and end samples
    np.testing.assert_allclose(speed[1:-1], 0.05, rtol=1e-9)


def test_plan_never_deletes_what_simulate_wrote(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["simulate", "--no-compare", "-o", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")}
    # a new plan would leave the old response and metrics inconsistent: refused, nothing changed
    assert main(["plan", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "response.csv, metrics.json" in err and "--force" in err and err.count("\n") == 1
    assert {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")} == before
    # --force replaces the set: the stale simulate files go, the new trajectory comes
    assert main(["plan", "-o", str(out), "--force"]) == 0
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "trajectory.csv",
        "trajectory.json",
    ]


BAD_CASES = [
    ("[servo]\nkp = 3\n", "unknown key servo.kp"),
    ("[foo]\nx = 1\n", "unknown table [foo]"),
    ('[planner]\ncorner_speed = "fast"\n', 'planner.corner_speed must be "auto" or a number'),
    ("[servo]\nposition_gain = [15, 15]\n", "servo.position_gain must be a number > 0 or a list"),
    ("[path]\npoints = [[0.35, 0, 0.1], [2.0, 0, 0]]\n", "points[1] = [2.0, 0.0, 0.0] is outside"),
    ("[compensator]\nobserver_pole = 5.0\n", "compensator.observer_pole"),
    ("x = = 3\n", "is not valid TOML"),
    ("[planner]\ntolerance = -1\n", "planner.tolerance must be a number > 0, got -1"),
    # an infeasible plan: the servo's error alone needs more than the tolerance (a path that
    # turns back on itself was the example here; it now plans, with a stop point, issue 20)
    (
        '[planner]\nerror_budget = "auto"\n[real_servo]\nposition_gain = [12, 15, 18]\n',
        "leaves no room for the path",
    ),
]


@pytest.mark.parametrize("text, match", BAD_CASES)
@pytest.mark.parametrize("command", ["plan", "simulate"])
def test_bad_config_is_one_line_and_writes_nothing(tmp_path, capsys, text, match, command):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    # exit 1: a valid configuration that admits no plan; 2: bad input
    expected = 1 if "no room" in match else 2
    assert main([command, str(cfg), "-o", str(out)]) == expected
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1, err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]  # no temp files left


def test_bad_config_from_the_shell_has_no_traceback(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(BAD_CASES[4][0])
    proc = subprocess.run(
        [sys.executable, "-m", "mk3s_control", "simulate", str(cfg), "-o", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_missing_config_file(tmp_path, monkeypatch, capsys):
    # in this process (a process's exit status and stderr: the "from_the_shell" tests)
    monkeypatch.chdir(tmp_path)
    assert main(["plan", str(tmp_path / "nope.toml")]) == 2
    err = capsys.readouterr().err
    assert "configuration file not found" in err
    assert err.count("\n") == 1


def test_user_files_in_the_output_folder_survive_every_command(tmp_path, capsys):
    out = tmp_path / "mine"
    (out / "figs").mkdir(parents=True)
    (out / "notes.txt").write_text("keep me")
    (out / "figs" / "a.png").write_bytes(b"png")
    assert main(["simulate", "--no-compare", "-o", str(out)]) == 0
    assert main(["simulate", "--no-compare", "-o", str(out)]) == 0  # a rerun replaces its own
    assert main(["plan", "-o", str(out), "--force"]) == 0
    assert (out / "notes.txt").read_text() == "keep me"
    assert (out / "figs" / "a.png").read_bytes() == b"png"
    assert (out / "trajectory.csv").exists()
    assert not [p.name for p in out.iterdir() if p.name.startswith(".mk3s-stage")]


def test_a_file_of_the_same_name_not_ours_is_refused_unless_force(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "trajectory.csv").write_text("the user's own data")
    assert main(["plan", "-o", str(out)]) == 2
    assert "trajectory.csv not written by mk3s-control" in capsys.readouterr().err
    assert (out / "trajectory.csv").read_text() == "the user's own data"
    assert main(["plan", "-o", str(out), "--force"]) == 0
    assert (out / "trajectory.csv").read_text().startswith("t,q1")


def test_overwrite_is_the_old_name_of_force(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "trajectory.csv").write_text("x")
    assert main(["plan", "-o", str(out), "--overwrite"]) == 0


def test_failed_run_leaves_previous_output_untouched(tmp_path):
    from mk3s_control.fileio import prepare_output_folder

    out = tmp_path / "o"
    assert main(["plan", "-o", str(out)]) == 0
    before = (out / "trajectory.csv").read_bytes()
    folder = prepare_output_folder(out, ["trajectory.csv"], command="plan")
    with pytest.raises(KeyboardInterrupt):
        with folder.write() as tmp:
            (tmp / "trajectory.csv").write_text("half")
            raise KeyboardInterrupt
    assert (out / "trajectory.csv").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
    assert sorted(p.name for p in out.iterdir()) == [
        ".mk3s-control-output",
        "trajectory.csv",
        "trajectory.json",
    ]


def test_outputs_get_ordinary_permissions(tmp_path):
    # files and folders are made private by mkstemp/mkdtemp; the outputs must not be
    import os
    import stat

    out = tmp_path / "o"
    assert main(["plan", "-o", str(out)]) == 0
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~mask
    from mk3s_control.fileio import atomic_write_text

    f = atomic_write_text(tmp_path / "x.txt", "hello")
    assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~mask


#: Issue 22's path: joint 2 turns back early on line 2.  It was refused ("the via-point
#: pieces deviate 0.0305 m from the line ... raise planner.tolerance or lower
#: planner.via_spacing") with the default settings and with both headrooms "none".
ISSUE_22 = [[0.3501, -0.1307, 0.1864], [0.2029, -0.0019, 0.1525], [0.1696, 0.0421, 0.0339]]


def test_the_issue_22_path_simulates_within_rho_without_saturation(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[path]\npoints = {ISSUE_22}\n")
    out = tmp_path / "out"
    assert main(["simulate", str(cfg), "-o", str(out), "--no-compare"]) == 0
    assert capsys.readouterr().err == ""
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["within_constraints"] is True, metrics["constraint_violations"]
    assert within(metrics["max_contour_error_m"], 1e-3, SIM_RTOL)
    assert metrics["saturated_fraction"] == [0.0, 0.0, 0.0]
    assert within(max(metrics["max_demand_over_limit"]), 1.0, SIM_RTOL)
    # the via pieces stay on the line: no fallback was needed
    assert metrics["plan"]["via_fallbacks"] == 0 and metrics["plan"]["via_fallback_runs"] == []


def test_the_time_optimal_fallback_is_counted_in_the_plan_report(tmp_path, capsys):
    # a 10 m via spacing: every via-point run leaves the 10 um budget from its first
    # sub-step, so every line is one time-optimal middle piece (planner.lines, departure 5)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[planner]\nvia_spacing = 10.0\n")
    assert main(["plan", str(cfg), "-o", str(tmp_path / "plan")]) == 0
    out = capsys.readouterr().out
    runs = [f"line{k}/{end}" for k in (1, 2, 3) for end in ("forward", "reverse")]
    assert "time-optimal fallback for 6 via-point run(s) that would have left the tube: " in out
    assert ", ".join(runs) in out
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "sim"), "--no-compare"]) == 0
    metrics = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert metrics["plan"]["via_fallbacks"] == 6 and metrics["plan"]["via_fallback_runs"] == runs
    assert metrics["within_constraints"] is True, metrics["constraint_violations"]
    head, rows = _read(tmp_path / "sim" / "trajectory.csv")
    labels = {r[head.index("segment")] for r in rows}
    assert not any(label.endswith(("/forward", "/reverse")) for label in labels), labels
