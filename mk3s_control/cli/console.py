"""The command line's runtime: one-line signals (Ctrl-C, SIGTERM) and logging to stderr.

Ctrl-C or SIGTERM at any moment ends ``mk3s-control`` with one line on
stderr and exit status 130 (143 for SIGTERM): the first signal raises
:class:`KeyboardInterrupt` once, later ones are ignored while the run
cleans up (a sweep makes ``results.csv`` consistent, temporaries are
removed).  Before the package is imported, the ``mk3s-control`` script's
launcher (the top-level module ``mk3s_control_launch``) does the same, so
an interrupt during the first second's imports is one line too.
"""

from __future__ import annotations

import logging
import re
import signal
import sys
from collections.abc import Callable

__all__ = ["SIGNAL", "finish_logging", "install_signals", "log", "plain", "setup_logging"]

#: A numpy scalar's repr inside a message (numpy >= 2): ``np.float64(-0.0089)``.
_NUMPY_REPR = re.compile(
    r"\bnp\.(?:float|int|uint|complex|bool)\w*\(([^()]*)\)|\bnp\.(True|False)_"
)


def plain(text: str) -> str:
    r"""Return a message on one line with numpy scalar reprs as plain numbers.

    Parameters
    ----------
    text : str
        A message (an error's, a warning's).

    Returns
    -------
    str
        ``np.float64(-0.0089)`` as ``-0.0089``, ``np.True_`` as ``True``;
        whitespace runs (newlines included) as one space.

    Examples
    --------
    >>> plain("step np.float64(-0.001) s,\n  ok np.True_")
    'step -0.001 s, ok True'
    """
    out = _NUMPY_REPR.sub(lambda m: m.group(1) if m.group(1) is not None else m.group(2), text)
    return " ".join(out.split())


#: The package's logger; the command line sends it to stderr as ``mk3s-control: ...``.
log = logging.getLogger("mk3s_control")

#: What the handlers saw: ``{"signal": number, "message": the one line to print}``.
SIGNAL: dict = {}

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _on_signal(signum, frame):
    """Raise KeyboardInterrupt for the first SIGINT/SIGTERM; ignore later ones."""
    SIGNAL.setdefault("signal", signum)
    for s in _SIGNALS:
        signal.signal(s, signal.SIG_IGN)  # one line, whatever the user presses next
    raise KeyboardInterrupt


def install_signals() -> dict:
    """Install the one-line handlers for SIGINT and SIGTERM (main thread only).

    Returns
    -------
    dict
        The previous handlers by signal, to restore; empty outside the main
        thread (nothing installed).
    """
    try:
        return {s: signal.signal(s, _on_signal) for s in _SIGNALS}
    except ValueError:  # not the main thread
        return {}


class _Deferred(logging.Handler):
    """Hold warning lines until the run ends: shown after a run that ran, dropped on a refusal."""

    def __init__(self, target: logging.Handler) -> None:
        super().__init__()
        self.target = target
        self.held: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        if not any(r.getMessage() == record.getMessage() for r in self.held):
            self.held.append(record)  # a warning repeated by a re-check is shown once

    def show_held(self, show: bool) -> None:
        held, self.held = self.held, []
        if show:
            for record in held:
                self.target.handle(record)


def finish_logging(show: bool) -> None:
    """End the run's logging: show the warnings held back, or drop them (a refused run).

    Parameters
    ----------
    show : bool
        True when the run ran (exit 0 or 1): its warnings follow its output;
        False for a refusal, whose one line is then the only one (``-v``
        shows the notes as they come).
    """
    for handler in log.handlers:
        if isinstance(handler, _Deferred):
            handler.show_held(show)


def setup_logging(quiet: bool = False, verbose: int = 0) -> Callable[[], None]:
    """Send the package's log and Python warnings to stderr, one line each.

    Without ``-v`` the warnings and notes are held until the run ends
    (:func:`finish_logging`): a refused run prints its one line only.

    Parameters
    ----------
    quiet : bool
        Errors only (``-q``).
    verbose : int
        0 warnings, 1 info (``-v``), 2 debug (``-vv``).

    Returns
    -------
    callable
        Restores the previous ``warnings.showwarning``.
    """
    import warnings

    levels = (logging.WARNING, logging.INFO, logging.DEBUG)
    level = logging.ERROR if quiet else levels[min(int(verbose), 2)]
    stream = logging.StreamHandler(sys.stderr)
    stream.setFormatter(logging.Formatter("mk3s-control: %(message)s"))
    seen: set = set()

    def once(record: logging.LogRecord) -> bool:  # a warning repeated by a re-check, once
        if record.levelno < logging.WARNING:
            return True
        new = record.getMessage() not in seen
        seen.add(record.getMessage())
        return new

    stream.addFilter(once)
    handler: logging.Handler = stream if verbose else _Deferred(stream)
    log.handlers[:] = [handler]
    log.setLevel(level)
    log.propagate = False
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        log.warning("warning: %s: %s", category.__name__, plain(str(message)))

    warnings.showwarning = show

    def restore():
        warnings.showwarning = previous

    return restore
