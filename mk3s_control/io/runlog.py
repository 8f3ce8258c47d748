"""Run logs: the taught data sent to the arm and the joint angles it measured, one run.

The chapter's reference input generator sends the taught data ``u_j`` to
the servo controller and receives the joint positions ``theta_j`` back
(section 2.1, Fig. 1).  A run log records both, one row a sample, as CSV::

    t,u1,u2,u3,theta1,theta2,theta3
    0,0.1,0.2,1.1,0.1,0.2,1.1
    0.001,...

* ``t`` [s] is uniform at the sample time ``t_s`` (it may start anywhere).
* ``u`` row ``k`` is the taught data held from ``t[k]`` to ``t[k+1]`` [rad].
* ``theta`` row ``k`` is the joint angle measured at ``t[k]`` [rad].
* Extra columns are ignored (``response.csv`` from ``simulate`` carries
  velocities, positions and errors besides), so the order of the columns
  is free.
* The log may run past the end of the plan, ``u`` held at its last value
  while the arm settles.

Reading a log validates it, and every problem is one line naming the file,
the column and the line: a missing or duplicated column (with the column
that looks like a mistyped one), a cell that is not a finite number, a
time base that is not uniform or too short, a run at rest.
"""

from __future__ import annotations

import csv
import difflib
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control.exceptions import ParameterError

__all__ = [
    "MAX_FIELD",
    "MAX_MAGNITUDE",
    "MIN_SAMPLES",
    "REQUIRED_COLUMNS",
    "RunLog",
    "RunLogError",
    "read_run_log",
    "write_run_log",
]

#: The columns a run log must have (any order, extra columns ignored).
REQUIRED_COLUMNS = ("t", "u1", "u2", "u3", "theta1", "theta2", "theta3")

#: Fewest samples a log may have.  The identification
#: (:mod:`mk3s_control.realarm.identify`) searches the input delay over up to 10
#: samples by default and fits 4 numbers per joint (``Kp``, ``Kv``, the
#: limit and an encoder offset): a log must be clearly longer than that
#: search, or a delay cannot be told from the servo's own lag.  Whether a
#: longer log holds enough excitation is checked by the fit itself.
MIN_SAMPLES = 32

#: Relative tolerance on the spacing of ``t``: timestamps rounded to a
#: thousandth of a sample pass; a lost or repeated sample (an error of a
#: whole step) does not.
UNIFORM_RTOL = 1e-3

#: Peak-to-peak change [rad] below which a column counts as constant.
REST_TOL = 1e-12


class RunLogError(ParameterError):
    """A run log is malformed, or holds no motion to learn from."""


@dataclass(frozen=True, eq=False)
class RunLog:
    """One recorded run: time base, taught data sent, joint angles measured.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], uniform (relative tolerance ``UNIFORM_RTOL``),
        ``n >= MIN_SAMPLES``.
    u : array_like, shape (n, 3)
        Taught data [rad]; row ``k`` is held from ``t[k]`` to ``t[k+1]``.
    theta : array_like, shape (n, 3)
        Measured joint angles [rad] at ``t[k]``.

    Raises
    ------
    RunLogError
        If a field has the wrong shape or a non-finite value, ``t`` is not
        uniform or too short, ``u`` never changes (no excitation) or
        ``theta`` never changes although ``u`` does (the arm did not move).

    Notes
    -----
    The arrays are stored as read-only copies.  ``u`` and ``theta`` are
    the ``u_j`` and ``theta_j`` of Fig. 1; the servo model they are fitted
    to is eq. (4).

    Examples
    --------
    >>> import numpy as np
    >>> n = 100
    >>> u = np.zeros((n, 3)); u[10:] = 0.01
    >>> log = RunLog(np.arange(n) * 1e-3, u, u)
    >>> round(log.sample_time, 6), len(log)
    (0.001, 100)
    """

    t: np.ndarray
    u: np.ndarray
    theta: np.ndarray

    def __post_init__(self):
        t = _finite("t", self.t)
        if t.ndim != 1:
            raise RunLogError(f"t must have shape (n,), got shape {t.shape}")
        n = t.shape[0]
        if n < MIN_SAMPLES:
            raise RunLogError(
                f"the run log has {n} samples, at least {MIN_SAMPLES} are needed (more than the "
                "identification's delay search of 10 samples and its 4 unknowns per joint)"
            )
        step = (t[-1] - t[0]) / (n - 1)
        dt = np.diff(t)
        if not step > 0 or np.any(np.abs(dt - step) > UNIFORM_RTOL * step):
            k = int(np.argmax(np.abs(dt - step))) if step > 0 else 0
            raise RunLogError(
                f"the time base t is not uniform: t[{k + 1}] - t[{k}] = {float(dt[k])!r} s "
                f"against the mean step {float(step)!r} s"
            )
        arrays = {}
        for name in ("u", "theta"):
            arr = _finite(name, getattr(self, name))
            if arr.shape != (n, 3):
                raise RunLogError(f"{name} must have shape ({n}, 3), got shape {arr.shape}")
            arrays[name] = arr
        ptp_u = np.ptp(arrays["u"], axis=0)
        if np.all(ptp_u <= REST_TOL):
            raise RunLogError(
                "the run is at rest: the taught data u never changes, so the log holds no "
                "excitation to identify or learn from"
            )
        if np.all(np.ptp(arrays["theta"], axis=0) <= REST_TOL):
            raise RunLogError(
                "the arm did not move: the measured angles theta never change although the "
                "taught data does (servos off, or theta not the measured angle?)"
            )
        for name, arr in (("t", t), *arrays.items()):
            out = np.array(arr, dtype=float, copy=True)
            out.flags.writeable = False
            object.__setattr__(self, name, out)

    @classmethod
    def from_samples(
        cls, u: ArrayLike, theta: ArrayLike, sample_time: float, *, start: float = 0.0
    ) -> RunLog:
        """Build a log on the time base ``start + k * sample_time``.

        Parameters
        ----------
        u : array_like, shape (n, 3)
            Taught data [rad].
        theta : array_like, shape (n, 3)
            Measured joint angles [rad].
        sample_time : float
            Sample time ``t_s`` [s], > 0.
        start : float, keyword-only, default 0.0
            Time of the first sample [s].

        Returns
        -------
        RunLog

        Raises
        ------
        RunLogError
            As :class:`RunLog`, or for a non-positive ``sample_time``.
        """
        try:
            dt = float(sample_time)
        except (TypeError, ValueError):
            raise RunLogError(f"sample_time must be a number, got {sample_time!r}") from None
        if not (np.isfinite(dt) and dt > 0):
            raise RunLogError(f"sample_time must be finite and positive, got {sample_time!r}")
        n = np.shape(u)[0] if np.ndim(u) else 0
        # __post_init__ checks and converts u and theta (the fields' np.ndarray is the result)
        return cls(float(start) + np.arange(n) * dt, cast(np.ndarray, u), cast(np.ndarray, theta))

    @property
    def sample_time(self) -> float:
        """Sample time ``t_s`` [s]: the mean step of ``t``."""
        return float((self.t[-1] - self.t[0]) / (self.t.shape[0] - 1))

    @property
    def duration(self) -> float:
        """Time from the first to the last sample [s]."""
        return float(self.t[-1] - self.t[0])

    def __len__(self) -> int:
        return int(self.t.shape[0])


def _finite(name: str, value: ArrayLike) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RunLogError(f"{name} must be an array of real numbers") from None
    if not np.isfinite(arr).all():
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise RunLogError(f"{name} must be finite, got {float(arr[idx])!r} at index {idx}")
    return arr


# ------------------------------------------------------------------------------ files
def read_run_log(path: str | os.PathLike[str], *, max_rows: int | None = None) -> RunLog:
    """Read and validate a run log CSV.

    Parameters
    ----------
    path : str or os.PathLike
        CSV file with a header row holding (at least) the columns
        :data:`REQUIRED_COLUMNS`; other columns are ignored.
    max_rows : int, optional, keyword-only
        Refuse a log of more data rows, after reading at most that many
        (the file is never read whole first; ``identify --max-rows``).

    Returns
    -------
    RunLog

    Raises
    ------
    RunLogError
        One line naming the file and the problem, before any work on it:
        the file is missing, empty, not UTF-8 text (a binary file), holds a
        NUL byte or a cell longer than :data:`MAX_FIELD` characters, or has
        more than ``max_rows`` rows; a required column is missing (naming a
        column that looks like a mistyped one) or appears twice; a row has
        the wrong number of cells; a cell is not a finite number or is
        beyond :data:`MAX_MAGNITUDE` (line and column named); the time does
        not increase; or the log fails the checks of :class:`RunLog`.

    Notes
    -----
    The ``u`` and ``theta`` of Fig. 1 (section 2.1); see the module
    docstring for the format.  Rows are parsed one at a time into a float
    buffer (8 bytes a value), so memory is bounded by ``max_rows``.
    """
    from array import array

    path = Path(path)
    where = f"run log {str(path)!r}"
    if not path.is_file():
        raise RunLogError(f"{where} does not exist or is not a file")
    if max_rows is not None and (
        isinstance(max_rows, bool) or int(max_rows) != max_rows or max_rows < 1
    ):
        raise RunLogError(f"max_rows must be an integer >= 1, got {max_rows!r}")
    data = array("d")
    rows = 0
    line = 0
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(_limited_lines(fh, where))
            header = None
            index: dict[str, int] = {}
            for row in reader:
                line = reader.line_num
                if not row or not any(c.strip() for c in row):
                    continue
                if header is None:
                    header = [c.strip() for c in row]
                    index = _column_index(header, where)
                    continue
                rows += 1
                if max_rows is not None and rows > max_rows:
                    raise RunLogError(
                        f"{where} has more than {max_rows:,} rows (the limit --max-rows); "
                        "give a larger --max-rows, or a shorter log"
                    )
                if len(row) != len(header):
                    raise RunLogError(
                        f"{where} line {line} has {len(row)} cells, the header has {len(header)}"
                    )
                for name in REQUIRED_COLUMNS:
                    data.append(_cell(row[index[name]], where, line, name))
    except UnicodeDecodeError as exc:
        raise RunLogError(
            f"{where} is not UTF-8 text (byte {exc.start} of a line after line {line}): a "
            "binary file?"
        ) from None
    except csv.Error as exc:
        raise RunLogError(f"{where} line {line + 1} is not CSV: {exc}") from None
    if header is None:
        raise RunLogError(f"{where} is empty")
    arr = np.frombuffer(data, dtype=float).reshape(-1, len(REQUIRED_COLUMNS))
    t = arr[:, 0]
    if t.shape[0] > 1 and not np.all(np.diff(t) > 0):
        k = int(np.argmax(~(np.diff(t) > 0)))
        raise RunLogError(
            f"{where}: the time t does not increase: t = {float(t[k + 1])!r} s on data row "
            f"{k + 2} after {float(t[k])!r} s (reversed or repeated rows?)"
        )
    try:
        return RunLog(t, arr[:, 1:4], arr[:, 4:7])
    except RunLogError as exc:
        raise RunLogError(f"{where}: {exc}") from None


#: Longest cell [characters] of a run log (a number needs a few dozen).
MAX_FIELD = 1000
#: Largest magnitude of a run log's value: an angle [rad] or a time [s].  Beyond it a value
#: is no measurement (1e6 rad is 160 000 turns) and its squares would near the float range.
MAX_MAGNITUDE = 1e6


def _limited_lines(fh, where):
    """Yield the file's lines, refusing a NUL byte or one longer than a log's row can be."""
    limit = 64 * MAX_FIELD
    for k, text in enumerate(iter(lambda: fh.readline(limit + 1), ""), start=1):
        if len(text) > limit:
            raise RunLogError(f"{where} line {k} is longer than {limit:,} characters")
        if "\x00" in text:
            raise RunLogError(f"{where} line {k} holds a NUL byte: a binary file?")
        yield text


def _cell(text, where, line, name):
    cell = text.strip()
    if len(cell) > MAX_FIELD:
        raise RunLogError(
            f"{where} line {line}, column {name}: a cell of {len(cell):,} characters, at "
            f"most {MAX_FIELD} are read"
        )
    try:
        val = float(cell)
    except ValueError:
        shown = cell if len(cell) <= 40 else cell[:37] + "..."
        raise RunLogError(
            f"{where} line {line}, column {name}: {shown!r} is not a number"
        ) from None
    if not np.isfinite(val):
        raise RunLogError(f"{where} line {line}, column {name}: {cell!r} is not a finite number")
    if abs(val) > MAX_MAGNITUDE:
        raise RunLogError(
            f"{where} line {line}, column {name}: {cell!r} is beyond {MAX_MAGNITUDE:g} in "
            "magnitude, no angle [rad] or time [s] of a run"
        )
    return val


def _normalise(name: str) -> str:
    return re.sub(r"[^0-9a-z]", "", name.lower())


def _column_index(header: Sequence[str], where: str) -> dict[str, int]:
    counts: dict[str, int] = {}
    for name in header:
        counts[name] = counts.get(name, 0) + 1
    for name in REQUIRED_COLUMNS:
        if counts.get(name, 0) > 1:
            raise RunLogError(f"{where}: column {name!r} appears {counts[name]} times")
    unknown = [c for c in header if c not in REQUIRED_COLUMNS]
    for name in REQUIRED_COLUMNS:
        if name in counts:
            continue
        hint = _mistyped(name, unknown)
        hint = f" ({hint!r} looks like a mistyped {name!r})" if hint else ""
        raise RunLogError(
            f"{where}: missing column {name!r}{hint}; a run log needs the columns "
            + ",".join(REQUIRED_COLUMNS)
        )
    return {name: header.index(name) for name in REQUIRED_COLUMNS}


def _mistyped(name: str, candidates: Sequence[str]) -> str | None:
    """Return the candidate column that looks like ``name`` mistyped, or None."""
    for cand in candidates:
        norm = _normalise(cand)
        # case, separators and a unit suffix: "Theta_1", "theta 1", "theta1_rad", "t_s"
        if norm == name or (norm.startswith(name) and norm[len(name) :] in ("rad", "s")):
            return cand
    close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.8)
    return close[0] if close else None


def write_run_log(
    path: str | os.PathLike[str],
    log: RunLog,
    *,
    extra_columns: Mapping[str, ArrayLike] | None = None,
) -> Path:
    """Write a run log CSV atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Destination file; its directory must exist.
    log : RunLog
        The log to write.
    extra_columns : dict of str to array_like of shape (n,), optional, keyword-only
        More numeric columns, written after the required ones in the given
        order (readers ignore them).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    RunLogError
        If ``log`` is not a :class:`RunLog`, or an extra column clashes with
        a required one, is not one number per sample or not finite.
    ParameterError
        If the directory of ``path`` does not exist.

    Notes
    -----
    Floats are written with 17 significant digits, so :func:`read_run_log`
    restores them exactly.  The file appears whole or not at all
    (:func:`mk3s_control.fileio.atomic_write_text`).
    """
    from mk3s_control.fileio import atomic_write_text, csv_text

    if not isinstance(log, RunLog):
        raise RunLogError(f"log must be a RunLog, got {type(log).__name__}")
    header = list(REQUIRED_COLUMNS)
    cols = [log.t] + [log.u[:, j] for j in range(3)] + [log.theta[:, j] for j in range(3)]
    for name, values in (extra_columns or {}).items():
        name = str(name)
        if name in header or not name or any(c in name for c in ',"\r\n'):
            raise RunLogError(f"extra column name {name!r} is taken or not a plain CSV name")
        arr = _finite(f"extra column {name!r}", values)
        if arr.shape != log.t.shape:
            raise RunLogError(
                f"extra column {name!r} must have shape {log.t.shape}, got shape {arr.shape}"
            )
        header.append(name)
        cols.append(arr)
    return atomic_write_text(path, csv_text(header, cols))
