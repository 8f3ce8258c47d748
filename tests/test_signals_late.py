"""SIGTERM / SIGINT at any moment, to the last write and after it: 143 / 130 and one line.

The moments are made exact by the fault points of :mod:`mk3s_control.fileio`
(``MK3S_CONTROL_KILL_AT=<point>:TERM`` sends the signal there) and, for the moment after
the run, by a main that signals itself once it has returned.  After each: no temporary
or stage is left, and every output is whole (the old or the new one).
"""

import json
import os
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from mk3s_control.cli.app import main


@pytest.fixture(scope="module")
def traj(tmp_path_factory):
    d = tmp_path_factory.mktemp("plan")
    assert main(["plan", "-o", str(d), "-q"]) == 0
    return d / "trajectory.csv"


def _run(argv, **env):
    return subprocess.run(
        [sys.executable, "-m", "mk3s_control", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, **env},
    )


def _no_torn(folder: Path):
    left = [p.name for p in folder.iterdir() if p.name.endswith(".tmp") or ".mk3s-stage" in p.name]
    assert not left, left


def _assert_signalled(proc, sig):
    status = 128 + int(sig)
    assert proc.returncode == status, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    word = "terminated" if sig == signal.SIGTERM else "interrupted"
    assert word in proc.stderr


@pytest.mark.slow  # two runs of export in subprocesses (~2-8 s each on a busy machine)
@pytest.mark.parametrize(
    "point, sig",
    [("file-written", signal.SIGTERM), ("file-replaced", signal.SIGINT)],
)
def test_a_signal_while_export_writes(traj, tmp_path, point, sig):
    out = tmp_path / "x.npz"
    how = "TERM" if sig == signal.SIGTERM else "INT"
    proc = _run(["export", str(traj), "--format", "npz", "-o", str(out)],
                MK3S_CONTROL_KILL_AT=f"{point}:{how}")  # fmt: skip
    _assert_signalled(proc, sig)
    _no_torn(tmp_path)
    assert not out.exists() or zipfile.is_zipfile(out)


@pytest.mark.slow  # three runs of plan in subprocesses (~4 s each)
@pytest.mark.parametrize("point", ["stage-written", "stage-marked", "committed"])
def test_a_signal_while_plan_commits_its_folder(tmp_path, point):
    out = tmp_path / "o"
    proc = _run(["plan", "-o", str(out)], MK3S_CONTROL_KILL_AT=f"{point}:TERM")
    _assert_signalled(proc, signal.SIGTERM)
    _no_torn(out)
    names = {p.name for p in out.iterdir()}
    # a stage marked complete is moved into place (by this run's commit or the next run)
    assert names <= {".mk3s-control-output", "trajectory.csv", "trajectory.json"}
    if "trajectory.json" in names:
        json.loads((out / "trajectory.json").read_text())


_LATE = """
import os, runpy, signal
import mk3s_control.cli.app as app

real = app.main


def late(argv=None):
    status = real(argv)
    os.kill(os.getpid(), signal.SIG{sig})  # the run is over, its outputs written
    return status


app.main = late
runpy.run_module("mk3s_control", run_name="__main__")
"""


@pytest.mark.parametrize(
    "sig",
    [signal.SIGTERM, pytest.param(signal.SIGINT, marks=pytest.mark.slow)],  # one in the fast tier
)
def test_a_signal_after_the_last_write_is_one_line_too(traj, tmp_path, sig):
    # python -m mk3s_control: once main has returned its handlers are the launcher's, not
    # Python's defaults (a death by the signal, status -15 / -2, no message)
    out = tmp_path / "x.json"
    code = _LATE.replace("{sig}", "TERM" if sig == signal.SIGTERM else "INT")
    proc = subprocess.run(
        [sys.executable, "-c", code, "export", str(traj), "--format", "joint-trajectory",
         "-o", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    _assert_signalled(proc, sig)
    assert proc.stdout.strip() == str(out)  # what it printed before the signal is kept
    assert json.loads(out.read_text())["joint_names"]
    _no_torn(tmp_path)
