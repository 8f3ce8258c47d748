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
import time
from collections.abc import Callable
from typing import TextIO

__all__ = [
    "SIGNAL",
    "ProgressBar",
    "finish_logging",
    "install_signals",
    "log",
    "plain",
    "progress_bar",
    "setup_logging",
]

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


class ProgressBar:
    """A one-line progress bar with an ETA, redrawn in place on a terminal.

    Called as ``bar(done, total)`` (the planner's progress hook,
    :func:`~mk3s_control.planner.build_proposed_plan`).  A ``done`` below the
    last one starts a new pass (a closed-loop re-plan), counted in the line;
    the ETA is that pass's elapsed time times ``(total - done) / done``.
    Redraws at most 10 times a second.  Our own 40 lines rather than
    ``tqdm``: what is needed (one line, an ETA, a TTY only) is small, and
    the package keeps its runtime dependencies to the numeric stack.

    Parameters
    ----------
    label : str
        What is being done, e.g. ``"planning proposed"``.
    stream : file object
        Where to draw (stderr).
    """

    def __init__(self, label: str, stream: TextIO) -> None:
        self.label = label
        self.stream = stream
        self.passes = 0
        self._last = -1
        self._start = 0.0
        self._drawn = 0.0
        self._width = 0

    def __call__(self, done: int, total: int) -> None:
        """Record that ``done`` of ``total`` lines are planned and redraw if due.

        Parameters
        ----------
        done, total : int
            Lines joined so far, lines in all.
        """
        now = time.monotonic()
        if done < self._last or self.passes == 0:
            self.passes += 1
            self._start = now
        self._last = done
        if now - self._drawn < 0.1 and done < total:
            return
        self._drawn = now
        share = done / max(total, 1)
        elapsed = now - self._start
        eta = elapsed * (total - done) / done if done else float("nan")
        bar = "#" * int(24 * share)
        text = (
            f"mk3s-control: {self.label} (pass {self.passes}) [{bar:<24}] {done}/{total} lines, "
            f"ETA {eta:4.0f} s"
        )
        self._width = max(self._width, len(text))
        self.stream.write("\r" + text.ljust(self._width))
        self.stream.flush()

    def close(self) -> None:
        """Erase the line (nothing is left on the terminal)."""
        if self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()


def progress_bar(label: str, quiet: bool = False) -> ProgressBar | None:
    """Return a :class:`ProgressBar` on stderr, or None when quiet or stderr is no terminal.

    Parameters
    ----------
    label : str
        What is being done.
    quiet : bool
        ``-q``: no bar.

    Returns
    -------
    ProgressBar or None
        None for no bar (pass it on as the progress hook: the planner then
        calls nothing).
    """
    if quiet or not sys.stderr.isatty():
        return None
    return ProgressBar(label, sys.stderr)
