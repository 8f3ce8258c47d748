"""Every subcommand on malformed files: one line on stderr, exit 2, no file changed (issue 21).

The property: whatever a file given to a command holds (nothing, binary bytes, a cell
beyond the csv module's field limit, NaN, values near the end of the float range, time
running backwards, invalid UTF-8), the command refuses it before any work with one line
on stderr (no traceback, no numpy repr such as ``np.float64(...)``), exit status 2, and the
folder it was run in is byte for byte as before (hashed).  The commands run in-process
(:func:`mk3s_control.cli.app.main`), one real subprocess checks the same through the
installed script.
"""

import hashlib
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from mk3s_control.cli.app import main

RUNLOG_HEADER = "t,u1,u2,u3,theta1,theta2,theta3"
TRAJ_HEADER = (
    "t,q1,q2,q3,qd1,qd2,qd3,qdd1,qdd2,qdd3,u1,u2,u3,x,y,z,speed,segment"  # trajectory.csv
)


def _rows(header, n, value, *, reverse=False, text=False):
    cols = header.split(",")
    lines = [header]
    order = range(n - 1, -1, -1) if reverse else range(n)
    for k in order:
        cells = [repr(k * 1e-3)] + [value(k, j) for j in range(1, len(cols))]
        if text:
            cells[-1] = "line1/forward"
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def _csv_cases(header, text=False):
    small = lambda k, j: repr(0.001 * k * j)  # noqa: E731 - a table of cell makers
    return {
        "empty": b"",
        "binary": bytes(range(256)) * 64,
        "invalid-utf8": (header + "\n").encode() + b"\xff\xfe\x00garbage\n" * 50,
        "huge-field": (header + "\n" + "1" * 200_000 + "\n").encode(),
        "nan": _rows(
            header, 64, lambda k, j: "nan" if k == 40 else small(k, j), text=text
        ).encode(),
        "1e308": _rows(
            header, 64, lambda k, j: "1e308" if k > 10 else small(k, j), text=text
        ).encode(),
        "reversed-time": _rows(header, 64, small, reverse=True, text=text).encode(),
    }


def _toml_cases():
    return {
        "empty-but-nan": b"[planner]\nrated_speed = nan\n",
        "binary": bytes(range(256)) * 64,
        "invalid-utf8": b'[planner]\nmethod = "\xff\xfe"\n',
        # (rated_speed = 1e308 is no error: it is clamped to the robot's, with a warning)
        "1e308": b"[path]\npoints = [[0.35, 0, 0.1], [1e308, 0.1, 0.1], [0.3, 0.1, 0.1]]\n",
        "1e308-gain": b"[servo]\nposition_gain = [1e308, 15.0, 15.0]\n",
        "huge-field": b'[planner]\nmethod = "' + b"x" * 200_000 + b'"\n',
        "tiny-step": b"[planner]\nsample_time = 1e-308\n",
    }


def _path_cases():
    return {
        "empty": b"",
        "binary": bytes(range(256)) * 64,
        "nan": b"x,y,z\n0.35,0,0.1\nnan,0.1,0.1\n0.3,0.1,0.1\n",
        "1e308": b"x,y,z\n0.35,0,0.1\n1e308,0.1,0.1\n0.3,0.1,0.1\n",
        "huge-field": b"x,y,z\n" + b"1" * 200_000 + b",0,0\n",
    }


def _commands():
    """(name, suffix, cases, argv(file, outdir)) for every subcommand that reads a file."""
    log = _csv_cases(RUNLOG_HEADER)
    traj = _csv_cases(TRAJ_HEADER, text=True)
    toml = _toml_cases()
    return [
        ("identify", ".csv", log, lambda f, o: ["identify", f, "-o", f"{o}/fit.toml"]),
        ("learn-log", ".csv", log, lambda f, o: ["learn", "CFG", "--log", f, "-o", o]),
        ("export", ".csv", traj, lambda f, o: ["export", f, "--format", "npz", "-o", f"{o}/x"]),
        ("path", ".csv", _path_cases(), lambda f, o: ["path", f]),
        ("plan", ".toml", toml, lambda f, o: ["plan", f, "-o", o]),
        ("simulate", ".toml", toml, lambda f, o: ["simulate", f, "-o", o]),
        ("report", ".toml", toml, lambda f, o: ["report", f, "-o", f"{o}/r.pdf"]),
        ("report-many", ".toml", toml, lambda f, o: ["report", "CFG", f, "-o", f"{o}/r.pdf"]),
        ("learn-config", ".toml", toml, lambda f, o: ["learn", f, "--trials", "2", "-o", o]),
        ("sweep", ".toml", toml, lambda f, o: ["sweep", f, "-o", o]),
        # the configuration is read before the log (any file stands for it)
        ("identify-config", ".toml", toml, lambda f, o: ["identify", "LOG", f, "-o", f"{o}/f"]),
    ]


CASES = [
    pytest.param(name, suffix, case, data, argv, id=f"{name}-{case}")
    for name, suffix, cases, argv in _commands()
    for case, data in cases.items()
]


def _tree(folder: Path) -> dict:
    """Hash every file under ``folder`` (its names and bytes)."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A valid configuration and run log, for the commands that take two files."""
    from mk3s_control.config import config_to_toml, default_config

    d = tmp_path_factory.mktemp("good")
    (d / "ok.toml").write_text(config_to_toml(default_config()), encoding="utf-8")
    return d


@pytest.mark.parametrize("name, suffix, case, data, argv", CASES)
def test_a_malformed_file_is_one_line_exit_2_and_changes_nothing(
    tmp_path, capsys, good, name, suffix, case, data, argv
):
    f = tmp_path / f"in{suffix}"
    f.write_bytes(data)
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("the user's\n")
    args = [str(good / "ok.toml") if a in ("CFG", "LOG") else a for a in argv(str(f), str(out))]
    before = _tree(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("default")  # as on the command line, not the suite's "error"
        status = main(args)
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.count("\n") == 1 and err.startswith("mk3s-control"), err
    assert "Traceback" not in err and "np.float" not in err and "np.int" not in err, err
    assert _tree(tmp_path) == before


@pytest.mark.slow  # a real process (~2-6 s): the in-process table above is the fast check
@pytest.mark.skipif(
    not Path(sys.executable).with_name("mk3s-control").exists(), reason="no installed script"
)
def test_a_binary_log_through_the_script_is_one_line_exit_2(tmp_path):
    f = tmp_path / "log.csv"
    f.write_bytes(bytes(range(256)) * 16)
    before = _tree(tmp_path)
    proc = subprocess.run(
        [str(Path(sys.executable).with_name("mk3s-control")), "identify", str(f), "-o", "-"],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONWARNINGS": "error"},
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert _tree(tmp_path) == before
