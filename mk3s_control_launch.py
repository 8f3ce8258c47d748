"""Launcher of the ``mk3s-control`` script: Ctrl-C during the first second's imports is one line.

The script's entry point imports this module, not the package: it installs
the one-line signal handlers before numpy, scipy and python-control load,
then runs :func:`mk3s_control.cli.app.main`, which installs its own.  (A signal
in the few milliseconds before this module runs, while the interpreter
itself starts, is Python's own.)
"""

import os
import signal
import sys

__all__ = ["main"]


def _on_signal(signum, frame):
    """Exit at once with one line: nothing is written while the package imports.

    Raising from here is unsafe: an exception raised while a C extension
    initialises (numpy importing datetime, say) is turned into an ImportError
    with its own traceback.
    """
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    what = "terminated" if signum == signal.SIGTERM else "interrupted"
    try:  # after the run (its handlers restored to these): keep what it printed
        sys.stdout.flush()
    except (OSError, ValueError, RuntimeError):  # a reentrant flush, a closed pipe
        pass
    os.write(2, f"mk3s-control: {what}\n".encode())
    os._exit(128 + signum)


def main() -> int:
    """Run ``mk3s-control`` with one-line Ctrl-C from the first instruction.

    Returns
    -------
    int
        The exit status of :func:`mk3s_control.cli.app.main` (130 if interrupted
        while importing).
    """
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _on_signal)
    from mk3s_control.cli.app import main as cli_main  # installs its own handlers

    status = cli_main()  # restores these: a signal from here to the exit is one line too
    try:
        sys.stdout.flush()  # the exit's own flush, here, while the handlers still stand
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141 if status == 0 else status
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
