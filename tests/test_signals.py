"""Ctrl-C at any moment of ``mk3s-control`` (the first second's imports included) is one
line on stderr and exit status 130; SIGTERM is one line and 143.  The CLI conventions:
``--version``, ``-q`` / ``-v`` on every subcommand, documented exit codes."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mk3s_control import __version__
from mk3s_control.cli.app import EXIT_CODES, main

SCRIPT = Path(sys.executable).with_name("mk3s-control")


@pytest.mark.skipif(not SCRIPT.exists(), reason="the mk3s-control script is not installed")
@pytest.mark.parametrize(
    "delay_s, sig, status",
    [
        (0.25, signal.SIGINT, 130),
        (0.6, signal.SIGINT, 130),
        (1.5, signal.SIGINT, 130),
        (0.25, signal.SIGTERM, 143),
        (1.5, signal.SIGTERM, 143),
    ],
)
def test_a_signal_at_any_moment_is_one_line(tmp_path, delay_s, sig, status):
    # through the imports (numpy, scipy, python-control: the first second) into planning,
    # the same one line and status; the interpreter's own start (the first ~50 ms, before
    # the launcher runs) is Python's
    proc = subprocess.Popen(
        [str(SCRIPT), "simulate", "-o", str(tmp_path / "o")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(delay_s)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    if proc.returncode == 0:  # pragma: no cover - finished before the signal (a fast machine)
        return
    assert proc.returncode == status, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert ("interrupted" if sig == signal.SIGINT else "terminated") in err
    assert not (tmp_path / "o").exists() or not [
        p for p in (tmp_path / "o").iterdir() if p.name.startswith(".mk3s-stage")
    ]


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"mk3s-control {__version__}"


@pytest.mark.parametrize(
    "argv",
    [
        ["models"],
        ["config"],
        ["plan", "--help"],
        ["simulate", "--help"],
        ["report", "--help"],
        ["sweep", "--help"],
    ],
)
def test_quiet_and_verbose_on_every_subcommand(capsys, argv):
    name = argv[0]
    if "--help" in argv:
        with pytest.raises(SystemExit):
            main(argv)
        text = capsys.readouterr().out
        assert "-q, --quiet" in text and "-v, --verbose" in text
    else:
        assert main([name, "-q"]) == 0 and main([name, "-vv"]) == 0


def test_verbose_logs_the_work_estimate_and_quiet_silences_warnings(tmp_path, capsys):
    assert main(["plan", "-v", "-o", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "proposed: estimated >=" in err and "samples" in err
    cfg = tmp_path / "c.toml"
    cfg.write_text("[real_servo]\nposition_gain = [12, 15, 18]\n")  # breaks rho: a warning
    assert main(["simulate", str(cfg), "-q", "--no-compare", "-o", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().err == ""  # the broken promise is in metrics.json only


def test_exit_codes_are_documented():
    assert {0, 1, 2, 130}.issubset(EXIT_CODES)
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    assert "130 Ctrl-C" in readme and "1 a plan that cannot be made" in readme


def test_sigterm_in_process_is_one_line(tmp_path, capsys):
    # the handler the CLI installs: SIGTERM during planning -> 143 and one line
    import threading

    t = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGTERM))
    t.start()
    try:
        status = main(["simulate", "-o", str(tmp_path / "o")])
    finally:
        t.cancel()
    err = capsys.readouterr().err
    if status == 0:  # pragma: no cover - finished first
        return
    assert status == 143 and err.count("\n") == 1 and "terminated" in err
    # the handlers are restored: a later SIGTERM would again end the process as usual
    assert signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None)
