"""Toolpaths from files: G-code or point files, placed in the arm's workspace, preprocessed.

:func:`load_toolpath` reads a file and returns the corner points of an
objective path (section 3.1's crude path ``O(s)``):

1. **Read.**  G-code (``.nc``, ``.ngc``, ``.gcode``, ``.tap``, ``.cnc``,
   ``.g``; :func:`~mk3s_control.io.gcode.read_gcode`), in the units it
   programs (G20 inches, G21 millimetres); or points in metres: ``.npy``
   (an array of shape ``(n, 3)``) or ``.csv`` (three numbers a row,
   comma-separated, an optional header row).  Rapids (``G0``) are path
   segments too unless ``rapids=False``, which keeps only the feed moves
   (and the start).
2. **Place** (:func:`place`): scaled by ``scale``, rotated by
   ``rotation_deg = (rx, ry, rz)`` (extrinsic x-y-z about the origin:
   first about x, then about the fixed y, then about the fixed z) and
   shifted by ``offset`` [m].
3. **Preprocess** (:func:`preprocess`, unless ``preprocess=False``):
   consecutive points within 1e-9 m of each other are merged (G-code
   repeats a position at every Z-only or feed-only line), and runs of
   segments shorter than the tolerance ``rho`` whose points stay within
   ``rho / 10`` of the line from the run's first point to its last are
   merged into that line (the "naive CAM" tolerance of LinuxCNC's
   ``G64 Q``).  The counts are reported (:class:`Preprocessing`).

Every problem is one line naming the file (and, for G-code and CSV, the
line).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mk3s_control.exceptions import ParameterError
from mk3s_control.io.gcode import read_gcode

__all__ = [
    "DUPLICATE_DISTANCE",
    "GCODE_SUFFIXES",
    "Preprocessing",
    "Toolpath",
    "load_toolpath",
    "place",
    "preprocess",
    "read_points",
]

#: Points closer than this [m] are one point.
DUPLICATE_DISTANCE = 1e-9
#: File suffixes read as G-code (any case).
GCODE_SUFFIXES = (".nc", ".ngc", ".gcode", ".tap", ".cnc", ".g")
#: Largest file read [bytes]: a toolpath is text or a small array (100 MB is ~3M lines).
MAX_FILE_BYTES = 100_000_000


@dataclass(frozen=True)
class Preprocessing:
    """What preprocessing changed.

    Attributes
    ----------
    points_read : int
        Points read from the file (after rapids were dropped, if asked).
    duplicates_merged : int
        Points dropped as within :data:`DUPLICATE_DISTANCE` of the one before.
    collinear_merged : int
        Interior points of short nearly straight runs dropped.
    points_kept : int
        Points of the objective path.
    """

    points_read: int
    duplicates_merged: int
    collinear_merged: int
    points_kept: int


@dataclass(frozen=True, eq=False)
class Toolpath:
    """An objective path read from a file.

    Attributes
    ----------
    points : ndarray, shape (n, 3)
        Corner points in the arm's frame [m], read-only.
    source : str
        The file.
    preprocessing : Preprocessing
        What was merged.
    arcs : int
        G2/G3 arcs read (0 for a point file).
    """

    points: np.ndarray
    source: str
    preprocessing: Preprocessing
    arcs: int

    @property
    def length(self) -> float:
        """Length of the polyline [m]."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


def read_points(path: str | os.PathLike[str]) -> np.ndarray:
    """Read points [m] from a ``.npy`` or ``.csv`` file.

    Parameters
    ----------
    path : str or path-like
        ``.npy``: an array of shape ``(n, 3)``; ``.csv``: three numbers a
        row, separated by commas, an optional first row of names.

    Returns
    -------
    ndarray, shape (n, 3)
        The points [m].

    Raises
    ------
    ParameterError
        For a missing or unreadable file, a bad shape, or a cell that is
        not a finite number (naming the line).
    """
    p = Path(path)
    _check_file(p)
    if p.suffix.lower() == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ParameterError(f"{p}: not a numpy .npy array ({exc})") from None
        if arr.ndim != 2 or arr.shape[1] != 3 or not np.issubdtype(arr.dtype, np.number):
            raise ParameterError(f"{p}: needs a numeric array of shape (n, 3), got {arr.shape}")
        out = np.asarray(arr, dtype=float)
        bad = np.flatnonzero(~np.isfinite(out).all(axis=1))
        if bad.size:
            raise ParameterError(f"{p}: row {bad[0]} is not finite: {out[bad[0]].tolist()}")
        return out
    rows: list[list[float]] = []
    for number, line in enumerate(_text(p).splitlines(), 1):
        cells = [c.strip() for c in line.split(",")]
        if not line.strip():
            continue
        try:
            values = [float(c) for c in cells]
        except ValueError:
            if not rows and number == 1:
                continue  # a header
            raise ParameterError(
                f"{p} line {number}: not three numbers: {line.strip()[:60]!r}"
            ) from None
        if len(values) != 3 or not all(math.isfinite(x) for x in values):
            raise ParameterError(
                f"{p} line {number}: needs three finite numbers x,y,z [m], "
                f"got {line.strip()[:60]!r}"
            )
        rows.append(values)
    if not rows:
        raise ParameterError(f"{p}: no points")
    return np.array(rows, dtype=float)


def place(
    points: np.ndarray,
    *,
    scale: float = 1.0,
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0),
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Place points in the arm's workspace: scaled, rotated, shifted.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        Points [m] in the file's frame.
    scale : float, keyword-only, default 1.0
        Factor [-], finite and > 0.
    rotation_deg : tuple of 3 float, keyword-only, default (0, 0, 0)
        ``(rx, ry, rz)`` [deg]: extrinsic rotations about the fixed x, then
        y, then z axes, about the origin.
    offset : tuple of 3 float, keyword-only, default (0, 0, 0)
        Shift [m] in the arm's frame, applied last.

    Returns
    -------
    ndarray, shape (n, 3)
        ``R (scale p) + offset`` with ``R = Rz Ry Rx``.
    """
    rx, ry, rz = np.radians(np.asarray(rotation_deg, dtype=float))
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    r_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    r_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    r_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    rot = r_z @ r_y @ r_x
    return (float(scale) * np.asarray(points, dtype=float)) @ rot.T + np.asarray(offset, float)


def preprocess(points: np.ndarray, tolerance: float) -> tuple[np.ndarray, int, int]:
    """Merge duplicate points and short nearly straight runs.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        Placed points [m].
    tolerance : float
        ``rho`` of constraint (7) [m], > 0.

    Returns
    -------
    points : ndarray, shape (m, 3)
        The kept points (the first and the last always).
    duplicates : int
        Points dropped as within :data:`DUPLICATE_DISTANCE` of the point
        kept before them.
    collinear : int
        Interior points dropped from runs of segments shorter than
        ``tolerance`` that stay within ``tolerance / 10`` of the run's chord.

    Notes
    -----
    The merged polyline stays within ``rho / 10`` of every dropped point,
    so a path within ``rho`` of the merged polyline is within ``1.1 rho``
    of the file's, and the planner's tube (7) is measured from the merged
    one.  A run never absorbs a segment of ``rho`` or longer, so corners
    between long segments and out-and-back strokes longer than ``rho / 10``
    are kept.
    """
    pts = np.asarray(points, dtype=float)
    keep = _distinct(pts)
    duplicates = len(pts) - keep.size
    pts = pts[keep]
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    short = seg < tolerance  # short[j - 1]: the segment from pts[j - 1] to pts[j]
    eps = tolerance / 10.0
    # slack of the screen below: the rounding of one step's bound, and of an exact check
    slack = 64 * np.finfo(float).eps * max(float(np.abs(pts).max(initial=0.0)), eps)
    out = [pts[0]]
    start = 0  # index in pts of the run's first point (the last point kept)
    collinear = 0
    k = 1
    while k < len(pts):
        # extend the run start..j while its segments are short and its points near the chord;
        # ``bound`` bounds the points' distance from the chord to pts[j] above: moving the
        # chord's end from pts[j] to pts[j + 1] moves no point further from it than pts[j]
        # (the distance from a segment is convex along the old chord and 0 at its start),
        # so a run that stays well inside the tube needs no check of all its points
        j = k
        bound = math.inf
        while j + 1 < len(pts) and short[j - 1] and short[j]:
            bound += _segment_distance(pts[j], pts[start], pts[j + 1]) + slack
            if bound > eps - 4 * slack:  # not sure: measure every point of the run
                dist = _chord_distances(pts[start : j + 2])
                if not np.all(dist <= eps):
                    break
                bound = float(dist.max()) + slack
            j += 1
        collinear += j - k
        if np.linalg.norm(pts[j] - out[-1]) > DUPLICATE_DISTANCE:
            out.append(pts[j])
        else:  # a tiny out-and-back merged away: its end is the point before it
            collinear += 1
        start = j
        k = j + 1
    return np.array(out), duplicates, collinear


def _distinct(pts: np.ndarray) -> np.ndarray:
    """Return the indices of the points beyond :data:`DUPLICATE_DISTANCE` of the last one kept."""
    far = np.linalg.norm(np.diff(pts, axis=0), axis=1) > DUPLICATE_DISTANCE
    keep = [0]
    for k in range(1, len(pts)):
        # against the point before, unless that one was dropped: then the last one kept
        if (
            far[k - 1]
            if keep[-1] == k - 1
            else np.linalg.norm(pts[k] - pts[keep[-1]]) > DUPLICATE_DISTANCE
        ):
            keep.append(k)
    return np.array(keep, dtype=np.intp)


def _chord_distances(run: np.ndarray) -> np.ndarray:
    """Distance of every point of ``run`` from the segment from its first to its last point."""
    a, b = run[0], run[-1]
    d = b - a
    dd = float(d @ d)
    if dd == 0.0:
        return np.linalg.norm(run - a, axis=1)
    lam = np.clip((run - a) @ d / dd, 0.0, 1.0)
    return np.linalg.norm(run - a - lam[:, None] * d, axis=1)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance of the point ``p`` from the segment ``ab`` (floats, for a bound)."""
    px, py, pz = float(p[0]) - float(a[0]), float(p[1]) - float(a[1]), float(p[2]) - float(a[2])
    dx, dy, dz = float(b[0]) - float(a[0]), float(b[1]) - float(a[1]), float(b[2]) - float(a[2])
    dd = dx * dx + dy * dy + dz * dz
    lam = 0.0 if dd == 0.0 else min(max((px * dx + py * dy + pz * dz) / dd, 0.0), 1.0)
    return math.sqrt((px - lam * dx) ** 2 + (py - lam * dy) ** 2 + (pz - lam * dz) ** 2)


def load_toolpath(
    path: str | os.PathLike[str],
    *,
    tolerance: float,
    scale: float = 1.0,
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0),
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
    rapids: bool = True,
    preprocess_path: bool = True,
) -> Toolpath:
    """Read a toolpath file and make it an objective path in the arm's frame.

    Parameters
    ----------
    path : str or path-like
        G-code (:data:`GCODE_SUFFIXES`) or points (``.csv``, ``.npy``).
    tolerance : float, keyword-only
        ``rho`` [m] of constraint (7): G-code arcs become chords within
        ``rho / 10`` of the arc (before ``scale``), and preprocessing
        merges at ``rho``.
    scale, rotation_deg, offset : keyword-only
        The placement of :func:`place`.
    rapids : bool, keyword-only, default True
        Keep the G0 moves as path segments.
    preprocess_path : bool, keyword-only, default True
        Merge duplicates and short straight runs (:func:`preprocess`).

    Returns
    -------
    Toolpath

    Raises
    ------
    ParameterError
        For a file that cannot be read (one line, naming it), fewer than
        two distinct points, or a bad placement.

    Notes
    -----
    The steps of the module docstring; the result is the crude path
    ``O(s)`` of section 3.1.
    """
    p = Path(path)
    rho = float(tolerance)
    scale = float(scale)
    if not (math.isfinite(scale) and scale > 0):
        raise ParameterError(f"scale must be finite and > 0, got {scale!r}")
    arcs = 0
    if p.suffix.lower() in GCODE_SUFFIXES:
        _check_file(p)
        read = read_gcode(_text(p), chord_error=rho / 10.0 / scale, name=str(p))
        pts, arcs = np.array(read.points), read.arcs
        if not rapids:
            feed = ~read.rapid
            feed[0] = True
            pts = pts[feed]
    elif p.suffix.lower() in (".csv", ".npy"):
        pts = read_points(p)
    else:
        raise ParameterError(
            f"{p}: unknown toolpath format {p.suffix!r} (G-code: {', '.join(GCODE_SUFFIXES)}; "
            "points: .csv, .npy)"
        )
    placed = place(pts, scale=scale, rotation_deg=rotation_deg, offset=offset)
    far = np.flatnonzero(~(np.abs(placed) <= _MAX_COORDINATE).all(axis=1))
    if far.size:
        raise ParameterError(
            f"{p}: point {int(far[0])} = {placed[far[0]].tolist()} is beyond "
            f"{_MAX_COORDINATE:g} m of the origin: no toolpath of an arm (its lengths and "
            "squares would overflow)"
        )
    if preprocess_path:
        kept, dups, lines = preprocess(placed, rho)
    else:
        kept, dups, lines = placed, 0, 0
    if len(kept) < 2:
        raise ParameterError(f"{p}: fewer than two distinct points after preprocessing")
    kept.flags.writeable = False
    return Toolpath(
        points=kept,
        source=str(p),
        preprocessing=Preprocessing(len(pts), dups, lines, len(kept)),
        arcs=arcs,
    )


#: Largest coordinate [m] of a toolpath: beyond it a point is no place an arm reaches, and the
#: path's lengths and squares (near 1e308) would overflow.
_MAX_COORDINATE = 1e6


def _check_file(p: Path) -> None:
    if not p.is_file():
        raise ParameterError(f"{p}: no such file")
    size = p.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ParameterError(
            f"{p}: {size / 1e6:.0f} MB is larger than the {MAX_FILE_BYTES / 1e6:.0f} MB a "
            "toolpath file may have"
        )


def _text(p: Path) -> str:
    _check_file(p)
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ParameterError(f"{p}: not a text file (not UTF-8)") from None
    except OSError as exc:
        raise ParameterError(f"{p}: cannot be read ({exc.strerror})") from None
