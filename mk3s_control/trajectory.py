"""The sampled joint-space trajectory shared by the planners and everything downstream.

A :class:`Trajectory` is the realizable trajectory ``P(s)`` of section 3.1
(or the conventional baseline of section 4.1) sampled every ``t_s``:
joint positions, velocities and accelerations, the end-effector position
and speed they imply (eq. 1, 2), and a label per sample naming the piece
it belongs to (``"line1/forward"``, ``"corner1"``, ...).  Its CSV file
(:meth:`Trajectory.to_csv`, :meth:`Trajectory.from_csv`) is the
``trajectory.csv`` that ``mk3s-control plan`` and ``simulate`` write, with
the taught data as optional columns (:func:`read_taught_data`).
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError

__all__ = ["Trajectory", "read_taught_data"]

#: Relative tolerance on the spacing of ``t`` (uniform sampling).
_UNIFORM_RTOL = 1e-9

_VEC_FIELDS = ("q", "qd", "qdd", "x")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A joint-space trajectory sampled at a uniform interval.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], uniformly spaced (relative tolerance 1e-9),
        ``n >= 2``.
    q : array_like, shape (n, 3)
        Joint positions [rad].
    qd : array_like, shape (n, 3)
        Joint velocities [rad/s].
    qdd : array_like, shape (n, 3)
        Joint accelerations [rad/s^2].
    x : array_like, shape (n, 3)
        End-effector positions [m] (eq. 1 of ``q``).
    speed : array_like, shape (n,)
        End-effector speed ``|J(q) qd|`` [m/s] (eq. 2), non-negative.
    labels : array_like of str, shape (n,)
        Name of the piece each sample belongs to; non-empty, without
        commas, quotes or line breaks (they go to CSV unquoted).

    Raises
    ------
    ParameterError
        If a field has the wrong shape, is not finite, ``t`` is not
        uniformly increasing, a speed is negative or a label is invalid.

    Notes
    -----
    The arrays are stored as read-only copies, so a trajectory cannot be
    changed after construction.  ``qdd`` is what the planner intended
    (the constant accelerations of eq. 12 on the via-point pieces); how
    each planner represents velocity jumps is documented by the planner.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    x: np.ndarray
    speed: np.ndarray
    labels: np.ndarray

    def __post_init__(self) -> None:
        t = v.finite_array("t", self.t)
        if t.ndim != 1 or t.shape[0] < 2:
            raise ParameterError(f"t must have shape (n,) with n >= 2, got shape {t.shape}")
        n = t.shape[0]
        dt = np.diff(t)
        step = (t[-1] - t[0]) / (n - 1)
        # a time k * t_s is stored to its own roundoff: at 8e6 samples of 1 ms the steps of a
        # uniform grid differ by 1.8e-12 s (the spacing of doubles near 8192 s), 1.8e-9 of t_s
        slack = max(_UNIFORM_RTOL * step, 16.0 * np.spacing(max(abs(t[0]), abs(t[-1]))))
        if step <= 0 or np.any(np.abs(dt - step) > slack):
            k = int(np.argmax(np.abs(dt - step)))
            raise ParameterError(
                f"t must be uniformly increasing, got step t[{k + 1}] - t[{k}] = {float(dt[k])!r} "
                f"against the mean step {float(step)!r}"
            )
        object.__setattr__(self, "t", _frozen(t))
        for name in _VEC_FIELDS:
            arr = v.finite_array(name, getattr(self, name))
            if arr.shape != (n, 3):
                raise ParameterError(f"{name} must have shape ({n}, 3), got shape {arr.shape}")
            object.__setattr__(self, name, _frozen(arr))
        speed = v.finite_array("speed", self.speed)
        if speed.shape != (n,):
            raise ParameterError(f"speed must have shape ({n},), got shape {speed.shape}")
        if np.any(speed < 0):
            k = int(np.argmax(speed < 0))
            raise ParameterError(
                f"speed must be non-negative, got speed[{k}] = {float(speed[k])!r}"
            )
        object.__setattr__(self, "speed", _frozen(speed))
        labels = np.asarray(self.labels)
        if labels.shape != (n,):
            raise ParameterError(f"labels must have shape ({n},), got shape {labels.shape}")
        labels = labels.astype(str)
        # each distinct label once (a plan has a few dozen): the first sample that has it
        uniq, first = np.unique(labels, return_index=True)
        for k, lab in sorted(zip(first.tolist(), uniq.tolist(), strict=True)):
            if not lab or any(c in lab for c in ',"\r\n'):
                raise ParameterError(
                    f"labels[{k}] must be a non-empty string without commas, quotes or "
                    f"line breaks, got {lab!r}"
                )
        object.__setattr__(self, "labels", _frozen(labels))

    @property
    def sample_time(self) -> float:
        """Sampling interval ``t_s`` [s]."""
        return float((self.t[-1] - self.t[0]) / (self.t.shape[0] - 1))

    @property
    def duration(self) -> float:
        """Time from the first to the last sample [s]."""
        return float(self.t[-1] - self.t[0])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        from mk3s_control.display import short_repr

        return short_repr(
            "Trajectory",
            {
                "samples": len(self),
                "sample_time": self.sample_time,
                "duration": self.duration,
                "pieces": len(self.segments()),
            },
        )

    def _repr_html_(self) -> str:
        from mk3s_control.display import html_table

        rows = [
            (lab, float(self.t[a]), float(self.t[b - 1]), b - a, float(self.speed[a:b].max()))
            for lab, a, b in self.segments()
        ]
        return html_table(
            ("piece", "start [s]", "end [s]", "samples", "max speed [m/s]"),
            rows,
            caption=f"Trajectory: {len(self)} samples every {self.sample_time:g} s, "
            f"{self.duration:.4g} s",
        )

    def segments(self) -> list[tuple[str, int, int]]:
        """Return the runs of equal consecutive labels.

        Returns
        -------
        list of (str, int, int)
            ``(label, start, stop)`` with ``stop`` exclusive, in time order;
            ``labels[start:stop]`` are all ``label``.
        """
        lab = self.labels
        change = np.flatnonzero(lab[1:] != lab[:-1]) + 1
        starts = np.concatenate(([0], change))
        stops = np.concatenate((change, [lab.shape[0]]))
        return [(str(lab[a]), int(a), int(b)) for a, b in zip(starts, stops, strict=True)]

    def to_csv(self, path: str | os.PathLike[str], *, taught: ArrayLike | None = None) -> Path:
        """Write the trajectory (and optionally its taught data) to a CSV file, atomically.

        This is the file ``mk3s-control plan`` and ``mk3s-control simulate``
        write as ``trajectory.csv``.

        Parameters
        ----------
        path : str or os.PathLike
            Destination file.  Its directory must exist.
        taught : array_like, shape (n, 3), optional, keyword-only
            Taught data ``u`` [rad] sample by sample (the compensator's
            output, section 3.4); written as the columns ``u1, u2, u3``.
            Omitted: the file has no ``u`` columns.

        Returns
        -------
        pathlib.Path
            The path written.

        Raises
        ------
        ParameterError
            If the directory of ``path`` does not exist, or ``taught`` does
            not have shape ``(n, 3)`` or is not finite.

        See Also
        --------
        from_csv, read_taught_data

        Notes
        -----
        Columns, SI units: ``t`` [s]; ``q1, q2, q3`` [rad];
        ``qd1 .. qd3`` [rad/s]; ``qdd1 .. qdd3`` [rad/s^2]; ``u1 .. u3``
        [rad] (only with ``taught``); ``x, y, z`` [m]; ``speed`` [m/s];
        ``segment`` (the sample's label).  Floats are written with 17
        significant digits, enough to single out every IEEE 754 double, so
        :meth:`from_csv` and :func:`read_taught_data` restore the values
        exactly.  The file is written to a temporary file in the same
        directory and moved into place with :func:`os.replace`, so readers
        never see a half-written file.
        """
        from mk3s_control.fileio import atomic_write_chunks, csv_blocks

        path = Path(path)
        folder = path.parent if str(path.parent) else Path(".")
        if not folder.is_dir():
            raise ParameterError(f"path directory does not exist: {str(folder)!r}")
        cols = [self.t] + [self.q[:, j] for j in range(3)] + [self.qd[:, j] for j in range(3)]
        cols += [self.qdd[:, j] for j in range(3)]
        if taught is not None:
            u = v.finite_array("taught", taught)
            if u.shape != (len(self), 3):
                raise ParameterError(
                    f"taught must have shape ({len(self)}, 3), got shape {u.shape}"
                )
            cols += [u[:, j] for j in range(3)]
        cols += [self.x[:, j] for j in range(3)] + [self.speed]
        blocks = csv_blocks(_header(taught is not None), cols, text_columns=[self.labels])
        atomic_write_chunks(path, blocks)  # a block of rows at a time: never the whole text
        return path

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str]) -> Trajectory:
        """Read a trajectory from the CSV file of :meth:`to_csv`.

        Reads the ``trajectory.csv`` of ``mk3s-control plan`` and
        ``mk3s-control simulate``, with or without the taught data columns
        (those are read by :func:`read_taught_data`).

        Parameters
        ----------
        path : str or os.PathLike
            CSV file with the header of :meth:`to_csv`.

        Returns
        -------
        Trajectory

        Raises
        ------
        ParameterError
            If the file is missing, its header differs from the columns of
            :meth:`to_csv`, or a value does not parse or validate.
        """
        header, num, labels = _read_csv(path)
        col = {name: k for k, name in enumerate(header[:-1])}

        def block(prefix):
            return num[:, [col[f"{prefix}{j}"] for j in (1, 2, 3)]]

        return cls(
            t=num[:, col["t"]],
            q=block("q"),
            qd=block("qd"),
            qdd=block("qdd"),
            x=num[:, [col["x"], col["y"], col["z"]]],
            speed=num[:, col["speed"]],
            labels=labels,
        )


def read_taught_data(path: str | os.PathLike[str]) -> np.ndarray:
    """Read the taught data ``u`` from a trajectory CSV file.

    Parameters
    ----------
    path : str or os.PathLike
        A file written by :meth:`Trajectory.to_csv` with ``taught``, such as
        the ``trajectory.csv`` of ``mk3s-control plan`` or ``simulate``.

    Returns
    -------
    ndarray, shape (n, 3)
        Taught data [rad], one row per sample of the trajectory in the file
        (read it with :meth:`Trajectory.from_csv`); exact to the bit.

    Raises
    ------
    ParameterError
        If the file is not a trajectory CSV file (see
        :meth:`Trajectory.from_csv`) or has no ``u1, u2, u3`` columns.
    """
    header, num, _ = _read_csv(path)
    if "u1" not in header:
        raise ParameterError(
            f"{str(path)!r} has no taught data (columns u1, u2, u3); it was written without "
            "taught=..."
        )
    k = header.index("u1")
    out = num[:, k : k + 3].copy()
    if not np.isfinite(out).all():
        raise ParameterError(f"{str(path)!r} has non-finite taught data")
    return out


def _header(taught: bool) -> list[str]:
    cols = ["t"] + [f"{p}{j}" for p in ("q", "qd", "qdd") for j in (1, 2, 3)]
    if taught:
        cols += ["u1", "u2", "u3"]
    return cols + ["x", "y", "z", "speed", "segment"]


def _read_csv(path):
    """Return (header, numeric values (n, ncol - 1), labels (n,)) of a trajectory CSV file."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"path is not a file: {str(path)!r}")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError:
        raise ParameterError(f"{str(path)!r} is not UTF-8 text: a binary file?") from None
    except csv.Error as exc:  # a NUL byte, a cell beyond the csv module's field limit
        raise ParameterError(f"{str(path)!r} is not a trajectory CSV file: {exc}") from None
    header = rows[0] if rows else []
    if header not in (_header(False), _header(True)):
        got = ",".join(header)
        raise ParameterError(
            f"{str(path)!r} does not have the trajectory header {','.join(_header(True))} "
            f"(u1..u3 optional), got {got if len(got) <= 80 else got[:77] + '...'!r}"
        )
    body = rows[1:]
    ncol = len(header)
    for k, row in enumerate(body):
        if len(row) != ncol:
            raise ParameterError(
                f"{str(path)!r} line {k + 2} has {len(row)} columns, expected {ncol}"
            )
    try:
        num = np.array([[float(c) for c in row[:-1]] for row in body], dtype=float)
    except ValueError as exc:
        raise ParameterError(f"{str(path)!r} has a non-numeric value: {exc}") from None
    num = num.reshape(len(body), ncol - 1)
    labels = np.array([row[-1] for row in body], dtype=str)
    return header, num, labels


def _frozen(arr: np.ndarray) -> np.ndarray:
    out = np.array(arr, copy=True)
    out.flags.writeable = False
    return out
