"""Fault injection: kill -9 at several moments of simulate, report and sweep; output folders.

Asserted each time: the outputs are the old ones or the new ones (never a mix of torn
bytes), a rerun into the same place leaves no stale temporary, and no worker survives
a killed sweep.  The deterministic kills use ``MK3S_CONTROL_KILL_AT`` (a fault point in
mk3s_control.fileio that SIGKILLs the process there); the timed ones kill from outside.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mk3s_control.cli.app import main
from mk3s_control.fileio import (
    MARKER,
    atomic_write_bytes,
    folder_lock,
    prepare_output_folder,
)
from mk3s_control.sweep import read_results

FILES = ("trajectory.csv", "trajectory.json", "response.csv", "metrics.json")
SHORT_PATH = "[path]\npoints = [[0.35, 0.0, 0.1], [0.38, 0.03, 0.12], [0.36, 0.06, 0.15]]\n"


def _cli(*args, env=None, **kw):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "mk3s_control", *args], capture_output=True, text=True, env=e, **kw
    )


def _snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def _hidden_temporaries(folder: Path) -> list:
    return [p.name for p in folder.iterdir() if p.name.startswith(".") and p.name != MARKER]


@pytest.fixture(scope="module")
def old_and_new(tmp_path_factory):
    """The outputs of the default simulate (old) and of a second configuration (new)."""
    root = tmp_path_factory.mktemp("faults")
    old_cfg, new_cfg = root / "old.toml", root / "new.toml"
    old_cfg.write_text(SHORT_PATH)  # a short path: each run takes about a second
    new_cfg.write_text(SHORT_PATH + "[planner]\nrated_speed = 0.1\n")
    ref_new = root / "ref_new"
    assert main(["simulate", str(new_cfg), "-o", str(ref_new), "--no-compare", "-q"]) == 0
    ref_old = root / "ref_old"
    assert main(["simulate", str(old_cfg), "-o", str(ref_old), "--no-compare", "-q"]) == 0
    old, new = _snapshot(ref_old), _snapshot(ref_new)
    assert all(old[f] != new[f] for f in FILES)  # the two runs are told apart by every file
    return new_cfg, old, new


def _files(snap):
    return {k: v for k, v in snap.items() if k in FILES}


# bitwise: the rerun in this process must write the bytes a fresh process wrote (numpy 1.x's
# AVX-512 loops can change the last bit between a process's first and later plans; .ci/run)
@pytest.mark.bitwise
@pytest.mark.parametrize("point", ["stage-written", "stage-marked", "first-moved"])
def test_kill_9_while_simulate_writes_leaves_old_or_new_and_the_rerun_cleans(
    tmp_path, old_and_new, point
):
    new_cfg, old, new = old_and_new
    out = tmp_path / "out"
    out.mkdir()
    for name, data in old.items():
        (out / name).write_bytes(data)
    (out / "notes.txt").write_text("the user's")
    proc = _cli(
        "simulate",
        str(new_cfg),
        "-o",
        str(out),
        "--no-compare",
        "-q",
        env={"MK3S_CONTROL_KILL_AT": point},
    )
    assert proc.returncode == -signal.SIGKILL
    now = _files(_snapshot(out))
    # every file is whole and either its old or its new version
    assert set(now) == set(FILES)
    assert all(now[f] in (old[f], new[f]) for f in FILES)
    if point == "stage-written":  # not yet marked complete: all old
        assert now == _files(old)
    # the next run into the folder finishes a completed stage or drops an incomplete one
    assert main(["simulate", str(new_cfg), "-o", str(out), "--no-compare", "-q"]) == 0
    assert _files(_snapshot(out)) == _files(new)
    assert _hidden_temporaries(out) == []
    assert (out / "notes.txt").read_text() == "the user's"


def test_a_completed_stage_is_finished_by_the_next_run_of_any_command(tmp_path, old_and_new):
    new_cfg, old, new = old_and_new
    out = tmp_path / "out"
    proc = _cli(
        "simulate",
        str(new_cfg),
        "-o",
        str(out),
        "--no-compare",
        "-q",
        env={"MK3S_CONTROL_KILL_AT": "first-moved"},
    )
    assert proc.returncode == -signal.SIGKILL
    # preparing the folder (before any computation) rolls the killed commit forward
    prepare_output_folder(out, ["trajectory.csv"], command="plan", force=True)
    assert _files(_snapshot(out)) == _files(new)
    assert json.loads((out / MARKER).read_text())["files"] == dict.fromkeys(FILES, "simulate")


def test_kill_9_before_a_file_is_renamed_keeps_the_old_and_the_next_write_cleans(tmp_path):
    target = tmp_path / "r.pdf"
    target.write_bytes(b"old")
    code = (
        "from mk3s_control.fileio import atomic_write_bytes; "
        f"atomic_write_bytes({str(target)!r}, b'new')"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        env={**os.environ, "MK3S_CONTROL_KILL_AT": "file-written"},
    )
    assert proc.returncode == -signal.SIGKILL
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".r.pdf.")]  # the stale temp
    atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.pdf"]


def test_kill_9_of_report_during_the_computation_keeps_the_old_pdf(tmp_path):
    pdf = tmp_path / "r.pdf"
    old = b"%PDF-1.4 old report /Creator (mk3s_control)"  # report's: it may be replaced
    pdf.write_bytes(old)
    proc = subprocess.Popen([sys.executable, "-m", "mk3s_control", "report", "-o", str(pdf), "-q"])
    time.sleep(3.0)
    proc.kill()
    proc.wait()
    assert pdf.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.pdf"]


def test_symlinked_outputs_are_written_through(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (real / "keep.txt").write_text("x")
    link = tmp_path / "link"
    link.symlink_to(real)
    assert main(["plan", "-o", str(link), "-q"]) == 0
    assert link.is_symlink() and (real / "trajectory.csv").exists()
    assert (real / "keep.txt").read_text() == "x"
    # a symlinked file: its target is replaced, the link stays
    target = tmp_path / "target.pdf"
    target.write_bytes(b"old")
    flink = tmp_path / "out.pdf"
    flink.symlink_to(target)
    atomic_write_bytes(flink, b"new")
    assert flink.is_symlink() and target.read_bytes() == b"new"


@pytest.mark.parametrize("where", ["", ".mk3s-nonexistent/../", "readonly"])
def test_bad_destinations_are_refused_before_any_computation(tmp_path, capsys, where):
    if where == "readonly":
        if os.geteuid() == 0:  # root writes into read-only folders; /proc refuses even root
            dest = "/proc/mk3s-control-out"
        else:
            ro = tmp_path / "ro"
            ro.mkdir()
            ro.chmod(0o500)
            dest = str(ro / "out")
    elif where == "":
        dest = ""
    else:
        (tmp_path / "file").write_text("x")
        dest = str(tmp_path / "file" / "out")
    t0 = time.perf_counter()
    assert main(["simulate", "-o", dest]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and (dest == "" or dest in err)
    assert time.perf_counter() - t0 < 1.0  # before planning (which takes seconds)


def test_dot_writes_only_its_files_into_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.txt").write_text("x")
    assert main(["plan", "-o", ".", "-q"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        MARKER,
        "mine.txt",
        "trajectory.csv",
        "trajectory.json",
    ]


# --------------------------------------------------------------------------- sweeps

# the python-control reference engine makes each setting take seconds: time to kill mid-way
SPEC = """\
[base.simulation]
engine = "control"
[[parameter]]
name = "planner.tolerance"
linspace = [0.001, 0.0025, 6]
"""


def _children(pid: int) -> list:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    try:
        return [int(x) for x in path.read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie has exited already (only its parent's wait is missing)
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


# slow: a sweep process with a pool of two workers, killed from outside once a row is in:
# each setting must take seconds (the reference engine) so that the kill lands mid-way,
# and the workers' start-up and the refused second sweep are processes too (about 10 s each)
@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
def test_killed_sweep_leaves_no_worker_whole_rows_and_a_stale_lock(tmp_path, how):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "mk3s_control", "sweep", str(spec), "-o", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--workers", "2", "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.time() + 60
    workers = []
    while time.time() < deadline:  # until a row is in (the workers exist and work)
        workers = [c for c in _children(proc.pid) if c not in workers] + workers
        res = out / "results.csv"
        if res.exists() and len(res.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    workers = sorted(set(workers + _children(proc.pid)))
    assert workers, "the sweep started no worker process"
    if how == signal.SIGKILL:
        # a second sweep into the same folder is refused at once, naming the holder's pid
        second = subprocess.run([*cmd, "--workers", "1", "-q"], capture_output=True, text=True)
        assert second.returncode == 2 and f"in use by process {proc.pid}" in second.stderr
    proc.send_signal(how)
    _, err = proc.communicate(timeout=30)
    if how == signal.SIGTERM:
        assert proc.returncode == 143 and err.count("\n") == 1, err
        assert "terminated" in err
    gone = time.time() + 5
    while time.time() < gone and any(_alive(w) for w in workers):
        time.sleep(0.05)
    assert not [w for w in workers if _alive(w)], "workers survived their sweep"
    lines = (out / "results.csv").read_text().split("\n")
    assert lines[-1] == ""  # whole rows only
    done = read_results(out)
    assert len({r["id"] for r in done}) == len(done) < 6  # no duplicates; killed mid-way
    # the dead sweep's lock is stale: taken over at once (the resume itself is
    # test_sweep.py's test_resume_after_an_interruption_and_a_torn_line)
    with folder_lock(out, name=".mk3s-sweep.lock") as lock:
        assert lock.read_text() == f"{os.getpid()}\n"


def test_lock_is_refused_while_held_and_taken_over_when_stale(tmp_path):
    with folder_lock(tmp_path, what="sweep output directory"):
        child = subprocess.run(
            [
                sys.executable,
                "-c",
                "from mk3s_control.fileio import folder_lock\n"
                f"with folder_lock({str(tmp_path)!r}): pass",
            ],
            capture_output=True,
            text=True,
        )
        assert child.returncode != 0 and f"in use by process {os.getpid()}" in child.stderr
    # a lock file left by a dead holder (its pid inside, no lock held): taken over
    (tmp_path / ".mk3s-lock").write_text("999999999\n")
    with folder_lock(tmp_path) as lock:
        assert lock.read_text() == f"{os.getpid()}\n"


def test_a_full_disk_never_leaves_a_torn_row(tmp_path, monkeypatch):
    from mk3s_control.sweep import results

    path = tmp_path / "r.csv"
    path.write_text("a,b\n1,2\n")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND)
    real_write = os.write
    calls = []

    def full_after_3_bytes(f, data):
        if not calls:
            calls.append(1)
            return real_write(f, bytes(data[:3]))  # a short write ...
        raise OSError(28, "No space left on device")  # ... then the disk is full

    monkeypatch.setattr(results.os, "write", full_after_3_bytes)
    with pytest.raises(OSError, match="No space"):
        results.append_line(fd, b"3,4444444\n")
    os.close(fd)
    assert path.read_text() == "a,b\n1,2\n"


def test_a_write_error_names_the_users_folder_not_the_stage(tmp_path, monkeypatch, capsys):
    from mk3s_control import fileio

    def full(folder, stage):
        raise OSError(28, "No space left on device", str(stage / "trajectory.csv"))

    monkeypatch.setattr(fileio, "_commit", full)
    out = tmp_path / "out"
    assert main(["plan", "-o", str(out), "-q"]) == 3
    err = capsys.readouterr().err
    assert "No space left on device" in err and str(out) in err and ".mk3s-stage" not in err
    assert err.count("\n") == 1
    assert [p.name for p in out.iterdir()] == []  # the stage is gone, nothing half-written
