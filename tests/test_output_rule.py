"""Issue 21, case by case: nothing overwritten, nothing silently wrong, every run bounded.

One test (or table row) per case of the issue's list.  The commands run in-process
(:func:`mk3s_control.cli.app.main`); the signal cases start the installed script.
"""

import csv
import json
import os
import socket
import stat
import threading
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from mk3s_control.cli.app import main
from mk3s_control.cli.console import plain
from mk3s_control.config import config_to_toml, default_config
from mk3s_control.exceptions import ParameterError
from mk3s_control.fileio import MARKER
from mk3s_control.io.runlog import RunLog, RunLogError, read_run_log, write_run_log
from mk3s_control.outputs.destination import prepare_file, written_by


def _one_line(capsys, argv, status=2):
    assert main(argv) == status
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


#: A short path (one corner, ~1.5 s of motion): the chapter's experiment at a quarter the cost.
SHORT = ((0.35, 0.0, 0.1), (0.38, 0.05, 0.15), (0.33, 0.0, 0.2))


def _short():
    return default_config().replace_key("path.points", [list(p) for p in SHORT])


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A simulate folder (trajectory.csv/json, response.csv, metrics.json) of a short path."""
    d = tmp_path_factory.mktemp("run")
    (d / "short.toml").write_text(config_to_toml(_short()))
    assert main(["simulate", str(d / "short.toml"), "--no-compare", "-o", str(d / "run")]) == 0
    return d / "run"


@pytest.fixture
def folder(run, tmp_path):
    """A fresh copy of the simulate folder, its manifest with it."""
    import shutil

    out = tmp_path / "run"
    shutil.copytree(run, out)
    return out


def _bytes(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


# ------------------------------------------------------------------ 1. the output rule
def test_export_never_replaces_its_own_input(folder, capsys):
    before = _bytes(folder)
    src = str(folder / "trajectory.csv")
    err = _one_line(capsys, ["export", src, "--format", "npz", "-o", src])
    assert "is its input" in err and src in err
    assert _bytes(folder) == before


@pytest.mark.parametrize("name", ["trajectory.json", "metrics.json", "response.csv"])
def test_another_commands_file_is_refused_naming_the_command(folder, capsys, name):
    before = _bytes(folder)
    src = str(folder / "trajectory.csv")
    err = _one_line(capsys, ["export", src, "--format", "npz", "-o", str(folder / name)])
    # the sidecar is an input of export; the others were written by simulate
    assert ("is its input" if name == "trajectory.json" else "written by simulate") in err
    assert _bytes(folder) == before


def test_identify_refuses_simulates_metrics(folder, capsys):
    before = _bytes(folder)
    log = str(folder / "response.csv")
    err = _one_line(capsys, ["identify", log, "-o", str(folder / "metrics.json")])
    assert "written by simulate" in err and "metrics.json" in err
    assert _bytes(folder) == before


def test_a_users_file_is_refused_and_force_replaces_it(folder, tmp_path, capsys):
    mine = tmp_path / "mine.json"
    mine.write_text("my notes\n")
    src = str(folder / "trajectory.csv")
    err = _one_line(capsys, ["export", src, "--format", "joint-trajectory", "-o", str(mine)])
    assert "not written by mk3s-control" in err and mine.read_text() == "my notes\n"
    assert main(["export", src, "--format", "joint-trajectory", "-o", str(mine), "--force"]) == 0
    assert json.loads(mine.read_text())["joint_names"] == ["joint1", "joint2", "joint3"]
    # now the file is export's (its folder's manifest says so): a rerun replaces it
    assert written_by(mine) == "export"
    assert main(["export", src, "--format", "joint-trajectory", "-o", str(mine), "-q"]) == 0


def test_dash_streams_to_stdout_with_the_status_on_stderr(folder, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    src = str(folder / "trajectory.csv")
    assert main(["export", src, "--format", "joint-trajectory", "-o", "-"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["joint_names"] == ["joint1", "joint2", "joint3"]
    assert cap.err.strip() == "standard output"
    assert not (tmp_path / "-").exists()


def test_a_fifo_is_written_into_not_replaced(folder, tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = {}

    def reader():
        with open(fifo, "rb") as fh:
            got["data"] = fh.read()

    t = threading.Thread(target=reader)
    t.start()
    status = main(["export", str(folder / "trajectory.csv"), "--format", "npz", "-o", str(fifo)])
    t.join(timeout=30)
    assert status == 0 and stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert got["data"][:2] == b"PK"  # the npz (a zip file) came through the pipe


def test_dev_null_is_written_into_and_stays_a_device(folder, capsys):
    before = os.stat(os.devnull)
    assert stat.S_ISCHR(before.st_mode)
    src = str(folder / "trajectory.csv")
    assert main(["export", src, "--format", "npz", "-o", os.devnull, "-q"]) == 0
    after = os.stat(os.devnull)
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev
    assert after.st_ino == before.st_ino  # the same node, not a new file in its place


def test_a_socket_is_refused(folder, tmp_path, capsys):
    path = tmp_path / "s.sock"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(path))
        err = _one_line(
            capsys, ["export", str(folder / "trajectory.csv"), "--format", "npz", "-o", str(path)]
        )
        assert "special file" in err and stat.S_ISSOCK(os.stat(path).st_mode)


def test_an_unwritable_path_is_refused_before_any_work(folder, capsys, monkeypatch):
    import mk3s_control.trajectory as trajectory

    def no_work(*a, **k):
        raise AssertionError("the trajectory was read before the output was checked")

    monkeypatch.setattr(trajectory.Trajectory, "from_csv", classmethod(no_work))
    dest = "/proc/mk3s-control/x.npz" if os.geteuid() == 0 else "/nonexistent/x.npz"
    err = _one_line(
        capsys, ["export", str(folder / "trajectory.csv"), "--format", "npz", "-o", dest]
    )
    assert "/proc" in err or "/nonexistent" in err


def test_the_rule_in_one_place_for_folders_too(folder, capsys):
    # learn into the simulate folder, its log there: no name of learn is simulate's, but a
    # log named as learn's output is its input
    cfg = folder / "cfg.toml"
    cfg.write_text(config_to_toml(default_config()))
    log = folder / "taught.csv"
    log.write_bytes((folder / "response.csv").read_bytes())
    err = _one_line(capsys, ["learn", str(cfg), "--log", str(log), "-o", str(folder)])
    assert "is its input" in err
    with pytest.raises(ParameterError, match="- .standard output"):
        from mk3s_control.outputs.destination import prepare_folder

        prepare_folder("-", ("a",), command="learn")


# ------------------------------------------------------------------ 2. inputs checked
def _edit(src: Path, dst: Path, column: str, rows: slice, change):
    with src.open(newline="") as fh:
        table = list(csv.reader(fh))
    j = table[0].index(column)
    for row in table[1:][rows]:
        row[j] = repr(change(float(row[j])))
    dst.write_text("\n".join(",".join(r) for r in table) + "\n")
    return dst


@pytest.mark.parametrize(
    "column, rows, change, match",
    [
        ("q2", slice(500, 501), lambda q: q + 0.5, "not continuous"),  # a 0.5 rad spike
        ("q1", slice(None), lambda q: q + 100.0, "forward kinematics"),  # 100 rad added
        ("q1", slice(1500, None), lambda q: q + 0.01, "not continuous"),  # a step
        ("qdd3", slice(300, 301), lambda a: 5.0, "constraint 5"),  # 5 rad/s^2 > 0.72
        ("speed", slice(300, 301), lambda v: 0.3, "constraint 6"),  # 0.3 m/s > v_r
    ],
)
def test_export_refuses_an_edited_trajectory_unless_forced(
    folder, tmp_path, capsys, column, rows, change, match
):
    bad = _edit(folder / "trajectory.csv", tmp_path / "bad.csv", column, rows, change)
    out = tmp_path / "bad.npz"
    err = _one_line(capsys, ["export", str(bad), "--format", "npz", "-o", str(out)])
    assert match in err and not out.exists()
    if column == "q2":  # --force writes it anyway (once: the same path for every edit)
        assert main(["export", str(bad), "--format", "npz", "-o", str(out), "--force"]) == 0
        assert zipfile.is_zipfile(out)


def test_the_planners_own_trajectory_passes_the_checks(folder):
    from mk3s_control.outputs.export import check_trajectory
    from mk3s_control.trajectory import Trajectory

    check_trajectory(Trajectory.from_csv(folder / "trajectory.csv"), _short())


def _log(tmp_path, n, name="log.csv"):
    t = np.arange(n) * 1e-3
    u = np.zeros((n, 3))
    u[10:] = 0.01
    theta = np.zeros((n, 3))
    theta[12:] = 0.01
    write_run_log(tmp_path / name, RunLog(t, u, theta))
    return tmp_path / name


def test_max_rows_stops_reading_at_the_limit(tmp_path):
    path = _log(tmp_path, 100)
    with path.open("a") as fh:  # garbage after the limit: never parsed
        fh.write("garbage\n" * 100_000)
    with pytest.raises(RunLogError, match="more than 100 rows"):
        read_run_log(path, max_rows=100)
    with pytest.raises(RunLogError, match="line 102 has 1 cells"):
        read_run_log(path, max_rows=1000)
    assert len(read_run_log(_log(tmp_path, 100, "ok.csv"), max_rows=100)) == 100


def test_identify_max_rows_is_one_line(tmp_path, capsys):
    path = _log(tmp_path, 200)
    err = _one_line(
        capsys, ["identify", str(path), "-o", str(tmp_path / "f.toml"), "--max-rows", "50"]
    )
    assert "more than 50 rows" in err and not (tmp_path / "f.toml").exists()


@pytest.mark.parametrize(
    "cell, match",
    [("1e308", "beyond"), ("-1e300", "beyond"), ("nan", "finite"), ("inf", "finite"),
     ("1" * 5000, "characters")],
)  # fmt: skip
def test_run_log_cells_are_checked(tmp_path, cell, match):
    path = _log(tmp_path, 64)
    lines = path.read_text().splitlines()
    cells = lines[40].split(",")
    cells[2] = cell
    lines[40] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RunLogError, match=match) as info:
        read_run_log(path)
    assert "\n" not in str(info.value) and "line 41" in str(info.value)


def _learn_config(tmp_path, **real):
    text = config_to_toml(_short())
    text = text.replace('accel_headroom = "auto"', "accel_headroom = 1.2")
    for key, value in real.items():
        text = text.replace(f"{key} = [0.0, 0.0, 0.0]", f"{key} = [{value}, {value}, {value}]", 1)
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    return cfg


def test_a_motionless_arm_is_said_not_to_follow(tmp_path, capsys):
    # viscous friction 1e9: the arm does not move; it lies on the path (its start), so its
    # distance from the plan is 0, which says nothing.  noise_std 1e3 rad: not the model.
    cfg = _learn_config(tmp_path, viscous_friction="1e9", noise_std="1e3")
    out = tmp_path / "L"
    assert main(["learn", str(cfg), "--trials", "1", "-o", str(out), "-v"]) == 1
    cap = capsys.readouterr()
    assert "did not follow the plan" in cap.out and "0.0000 mm" not in cap.out
    assert "did not follow the plan" in cap.err and "estimated >=" in cap.err
    doc = json.loads((out / "learning.json").read_text())
    assert doc["real_servo_is_model"] is False
    # the log of that trial: refused as a log of an arm that did not follow
    err = _one_line(
        capsys,
        ["learn", str(cfg), "--log", str(out / "last_trial.csv"), "-o", str(tmp_path / "M")],
    )
    assert "did not follow" in err and "accel_headroom" not in err


def test_an_unrelated_log_gives_no_headroom_advice(tmp_path, capsys):
    cfg = _learn_config(tmp_path)
    n = 6000
    t = np.arange(n) * 1e-3
    u = 0.3 * np.sin(np.outer(t, [3.0, 5.0, 7.0])) + [0.0, 0.2, 2.0]
    write_run_log(tmp_path / "other.csv", RunLog(t, u, u))
    err = _one_line(
        capsys,
        ["learn", str(cfg), "--log", str(tmp_path / "other.csv"), "-o", str(tmp_path / "o")],
    )
    assert "accel_headroom" not in err and "other.csv" in err


# ------------------------------------------------------------------ 3. bounded work
def test_learn_trials_is_bounded_before_any_work(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:  # argparse's refusal, before the config is read
        main(["learn", "none.toml", "--trials", "1000000", "-o", str(tmp_path)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "from 1 to 1000" in err


def test_a_gain_box_near_one_is_refused_before_planning():
    from mk3s_control.closedloop.limits import check_work
    from mk3s_control.exceptions import LimitError

    cfg = default_config().replace_key("planner.gain_uncertainty", 0.999999)
    with pytest.raises(LimitError, match="gain_uncertainty = 0.999999"):
        check_work(cfg, "proposed")
    check_work(default_config().replace_key("planner.gain_uncertainty", 0.4), "proposed")


# ------------------------------------------------------------------ 4. messages
def test_report_names_the_invalid_file_among_several(tmp_path, capsys):
    good = tmp_path / "a.toml"
    good.write_text(config_to_toml(default_config()))
    other = tmp_path / "c.toml"
    other.write_text(config_to_toml(default_config()))
    bad = tmp_path / "b.toml"
    bad.write_text("[planner]\nrated_speed = -1\n")
    err = _one_line(
        capsys, ["report", str(good), str(bad), str(other), "-o", str(tmp_path / "r.pdf")]
    )
    assert "b.toml" in err and "a.toml" not in err and "c.toml" not in err


def test_numpy_reprs_are_plain_numbers():
    assert plain("t = np.float64(-0.0089) s, k = np.int64(3), np.True_") == (
        "t = -0.0089 s, k = 3, True"
    )


def test_a_refusal_after_a_warning_is_one_line(tmp_path, capsys):
    cfg = tmp_path / "fast.toml"
    cfg.write_text("[planner]\nrated_speed = 1e308\n")  # clamped, with a warning
    with warnings.catch_warnings():
        warnings.simplefilter("default")  # as on the command line, not the suite's "error"
        err = _one_line(
            capsys, ["plan", str(cfg), "-o", str(tmp_path / "o"), "--max-samples", "100"]
        )
    assert "LimitWarning" not in err and "error" in err


def test_prepare_file_rules():
    with pytest.raises(ParameterError, match="non-empty"):
        prepare_file("", command="export")
    assert prepare_file("-", command="export").streams
    assert MARKER.startswith(".")


def test_sweep_refuses_dash_and_its_spec_as_an_output(tmp_path, capsys):
    spec = Path(__file__).parents[1] / "examples" / "sweep_poles.toml"
    err = _one_line(capsys, ["sweep", str(spec), "-o", "-"])
    assert "standard output" in err and not Path("-").exists()
    out = tmp_path / "sw"
    out.mkdir()
    (out / "results.csv").write_bytes(spec.read_bytes())
    err = _one_line(capsys, ["sweep", str(out / "results.csv"), "-o", str(out)])
    assert "is its input" in err and (out / "results.csv").read_bytes() == spec.read_bytes()


def test_identify_out_of_memory_names_its_own_bound(tmp_path, capsys, monkeypatch):
    import mk3s_control.io.runlog as runlog

    def no_memory(*a, **k):
        raise MemoryError

    monkeypatch.setattr(runlog, "read_run_log", no_memory)
    log = _log(tmp_path, 64)
    err = _one_line(capsys, ["identify", str(log), "-o", str(tmp_path / "f.toml")])
    assert "--max-rows" in err and "max_samples" not in err


def test_an_earlier_report_is_recognised_by_its_creator(tmp_path):
    # the PDFs of before the manifest recorded single files (reports/seed-experiment.pdf)
    ours = tmp_path / "r.pdf"
    ours.write_bytes(b"%PDF-1.4 ... /Creator (mk3s_control) ...")
    theirs = tmp_path / "t.pdf"
    theirs.write_bytes(b"%PDF-1.4 ... /Creator (LaTeX) ...")
    assert written_by(ours) == "report" and written_by(theirs) is None
    assert prepare_file(ours, command="report").kind == "file"
    with pytest.raises(ParameterError, match="not written by mk3s-control"):
        prepare_file(theirs, command="report")
    with pytest.raises(ParameterError, match="written by report"):
        prepare_file(ours, command="export")


def test_concurrent_records_keep_every_file_in_the_manifest(tmp_path):
    from mk3s_control.fileio import read_manifest, record_output

    names = [f"f{k}.json" for k in range(16)]
    threads = [threading.Thread(target=record_output, args=(tmp_path, n, "export")) for n in names]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert read_manifest(tmp_path) == dict.fromkeys(names, "export")


@pytest.mark.slow  # one identification of the chapter's run (~10 s)
def test_identify_dash_streams_the_fit(folder, tmp_path, capsys, monkeypatch):
    from mk3s_control.config import load_config

    monkeypatch.chdir(tmp_path)
    assert main(["identify", str(folder / "response.csv"), "-o", "-"]) == 0
    cap = capsys.readouterr()
    (tmp_path / "fit.toml").write_text(cap.out)
    fit = load_config(tmp_path / "fit.toml")
    np.testing.assert_allclose(fit.servo.position_gain, [15.0] * 3, rtol=1e-3)
    assert "wrote standard output" in cap.err and not (tmp_path / "-").exists()


@pytest.mark.parametrize(
    "error, followed",
    [
        ([1e-3, 1e-3, 1e-3], True),  # an ordinary tracking error
        ([0.0, 0.0, 0.9], False),  # joint 3 never moved (its motion is 1 rad)
        ([0.04, 1e-4, 1e-3], True),  # joint 1 hardly moves (1e-4 rad): no share of that
        ([0.06, 1e-4, 1e-3], False),  # 0.06 rad is over half of a tenth of 1 rad
    ],
)
def test_not_followed_compares_the_error_with_the_motion(error, followed):
    from mk3s_control.cli.learn import not_followed

    q = np.zeros((3, 3))
    q[1] = [1e-4, 0.5, 1.0]
    assert (not_followed(error, q) is None) == followed
