"""Launcher of the ``mk3s-control`` script: Ctrl-C during the first second's imports is one line.

The script's entry point imports this module, not the package: it installs
the one-line signal handlers before numpy, scipy and python-control load,
then runs :func:`mk3s_control.cli.main`.
"""

import signal
import sys

__all__ = ["main"]


def _on_signal(signum, frame):
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    sys.stderr.write(
        f"mk3s-control: {'terminated' if signum == signal.SIGTERM else 'interrupted'}\n"
    )
    sys.stderr.flush()
    raise SystemExit(128 + signum)


def main() -> int:
    """Run ``mk3s-control`` with one-line Ctrl-C from the first instruction.

    Returns
    -------
    int
        The exit status of :func:`mk3s_control.cli.main` (130 if interrupted
        while importing).
    """
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, _on_signal)
    from mk3s_control.cli import main as cli_main  # installs its own handlers

    return cli_main()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
