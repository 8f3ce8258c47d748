"""The sampled joint-space trajectory shared by the planners and everything downstream.

A :class:`Trajectory` is the realizable trajectory ``P(s)`` of section 3.1
(or the conventional baseline of section 4.1) sampled every ``t_s``:
joint positions, velocities and accelerations, the end-effector position
and speed they imply (eq. 1, 2), and a label per sample naming the piece
it belongs to (``"line1/forward"``, ``"corner1"``, ...).  It is written to
and read from CSV with the units in the column names.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import validation as v
from .exceptions import ParameterError

__all__ = ["Trajectory"]

#: Relative tolerance on the spacing of ``t`` (uniform sampling).
_UNIFORM_RTOL = 1e-9

_VEC_FIELDS = ("q", "qd", "qdd", "x")
_VEC_UNITS = {"q": "rad", "qd": "rad_per_s", "qdd": "rad_per_s2", "x": "m"}
_X_NAMES = ("x", "y", "z")


def _columns() -> list[str]:
    cols = ["t_s"]
    for name in ("q", "qd", "qdd"):
        cols += [f"{name}{j}_{_VEC_UNITS[name]}" for j in (1, 2, 3)]
    cols += [f"{c}_m" for c in _X_NAMES]
    cols += ["speed_m_per_s", "label"]
    return cols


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

    def __post_init__(self):
        t = v.finite_array("t", self.t)
        if t.ndim != 1 or t.shape[0] < 2:
            raise ParameterError(f"t must have shape (n,) with n >= 2, got shape {t.shape}")
        n = t.shape[0]
        dt = np.diff(t)
        step = (t[-1] - t[0]) / (n - 1)
        if step <= 0 or np.any(np.abs(dt - step) > _UNIFORM_RTOL * step):
            k = int(np.argmax(np.abs(dt - step)))
            raise ParameterError(
                f"t must be uniformly increasing, got step t[{k + 1}] - t[{k}] = {dt[k]!r} "
                f"against the mean step {step!r}"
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
            raise ParameterError(f"speed must be non-negative, got speed[{k}] = {speed[k]!r}")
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

    def to_csv(self, path) -> Path:
        """Write the trajectory to a CSV file, atomically.

        Parameters
        ----------
        path : str or os.PathLike
            Destination file.  Its directory must exist.

        Returns
        -------
        pathlib.Path
            The path written.

        Raises
        ------
        ParameterError
            If the directory of ``path`` does not exist.

        Notes
        -----
        The file is written to a temporary file in the same directory and
        moved into place with :func:`os.replace`, so readers never see a
        half-written file.  Floats are written with 17 significant digits,
        so :meth:`from_csv` restores them exactly.  Columns: ``t_s``,
        ``q1_rad .. q3_rad``, ``qd1_rad_per_s ..``, ``qdd1_rad_per_s2 ..``,
        ``x_m, y_m, z_m``, ``speed_m_per_s``, ``label``.
        """
        from .fileio import atomic_write_text

        path = Path(path)
        folder = path.parent if str(path.parent) else Path(".")
        if not folder.is_dir():
            raise ParameterError(f"path directory does not exist: {str(folder)!r}")
        data = np.column_stack((self.t, self.q, self.qd, self.qdd, self.x, self.speed))
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(_columns())
        for row, lab in zip(data, self.labels, strict=True):
            writer.writerow([f"{val:.17g}" for val in row] + [lab])
        atomic_write_text(path, buf.getvalue())
        return path

    @classmethod
    def from_csv(cls, path) -> Trajectory:
        """Read a trajectory written by :meth:`to_csv`.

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
            If the file is missing, its header differs from the expected
            columns, or a value does not parse or validate.
        """
        path = Path(path)
        if not path.is_file():
            raise ParameterError(f"path is not a file: {str(path)!r}")
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        if not rows or rows[0] != _columns():
            got = rows[0] if rows else []
            raise ParameterError(f"{str(path)!r} does not have the trajectory header, got {got}")
        body = rows[1:]
        ncol = len(_columns())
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
        return cls(
            t=num[:, 0],
            q=num[:, 1:4],
            qd=num[:, 4:7],
            qdd=num[:, 7:10],
            x=num[:, 10:13],
            speed=num[:, 13],
            labels=labels,
        )


def _frozen(arr: np.ndarray) -> np.ndarray:
    out = np.array(arr, copy=True)
    out.flags.writeable = False
    return out
