"""A small G-code reader: the tool's positions from G0/G1/G2/G3 moves, in metres.

What is read (RS-274 as LinuxCNC and grbl read it, the subset a toolpath
needs):

* motion ``G0`` (rapid), ``G1`` (line), ``G2``/``G3`` (arc clockwise /
  counter-clockwise seen from the plane's positive normal), modal: a line
  with axis words and no motion word repeats the last motion;
* arcs by their centre (``I J K``, incremental from the start point, the
  default ``G91.1``; absolute with ``G90.1``) or their radius (``R``;
  negative for the arc of more than half a turn), in the plane ``G17``
  (XY, the default), ``G18`` (ZX) or ``G19`` (YZ), helical when the
  normal axis moves too; an IJK arc whose end is its start is a full
  circle.  Arcs become points whose chords stay within ``chord_error`` of
  the circle;
* units ``G20`` (inches) and ``G21`` (millimetres, the default); distance
  modes ``G90`` (absolute, the default) and ``G91`` (incremental);
* comments ``( ... )`` and ``; ...``, ``%`` lines, line numbers ``N``,
  block delete ``/`` and every other word are ignored: feeds, speeds,
  tools, ``M`` codes, dwell.  The axis words of ``G4``, ``G10``,
  ``G28``, ``G30``, ``G53`` and ``G92`` lines are not moves and are
  skipped (homing, offsets and machine coordinates are the machine's,
  not the path's).

The first point is the first programmed position, not the machine's
origin: an axis not yet programmed takes the first value it is given (0 if
it never is).  What cannot be read (a malformed number, an arc whose end is
off its circle, an arc before the position is known) is one line naming
the file's line.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from mk3s_control.exceptions import ParameterError

__all__ = ["GcodeError", "GcodePath", "read_gcode"]

#: Metres per unit of G21 (mm) and G20 (inch).
_UNITS = {21: 1e-3, 20: 0.0254}
#: The axes of each plane: (first, second, normal), as indices into (x, y, z).
_PLANES = {17: (0, 1, 2), 18: (2, 0, 1), 19: (1, 2, 0)}
#: The centre words of each axis.
_CENTRE = ("I", "J", "K")
#: Non-motion G codes whose axis words are not a move.
_NOT_MOVES = {4.0, 10.0, 28.0, 30.0, 53.0, 92.0, 92.1, 92.2, 92.3}
#: Relative (and absolute, metres) mismatch of an arc's end radius that is refused.
_ARC_RTOL, _ARC_ATOL = 1e-3, 2e-6
_WORD = re.compile(r"([A-Za-z])\s*([-+]?\s*[0-9.]*)")
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)\Z")


class GcodeError(ParameterError):
    """A G-code file that cannot be read; the message names the file and the line."""


@dataclass(frozen=True, eq=False)
class GcodePath:
    """Tool positions read from G-code.

    Attributes
    ----------
    points : ndarray, shape (n, 3)
        Positions [m] in the file's coordinates, in order, read-only.
    lines : ndarray of int, shape (n,)
        The file's line (1-based) that programmed each point.
    rapid : ndarray of bool, shape (n,)
        Whether each point is reached by a rapid (``G0``) move; the first
        point is the start.
    arcs : int
        ``G2``/``G3`` moves read.
    """

    points: np.ndarray
    lines: np.ndarray
    rapid: np.ndarray
    arcs: int


def read_gcode(text: str, *, chord_error: float, name: str = "G-code") -> GcodePath:
    """Read the tool's path from G-code.

    Parameters
    ----------
    text : str
        The program.
    chord_error : float, keyword-only
        Largest distance of an arc's chords from the arc [m], > 0.
    name : str, keyword-only, default "G-code"
        The file's name, for messages.

    Returns
    -------
    GcodePath
        The positions, starting at the first programmed one.

    Raises
    ------
    GcodeError
        For what cannot be read, naming ``name`` and the line; for a
        program with no move.

    Notes
    -----
    An arc of radius ``r`` becomes ``ceil(sweep / (2 acos(1 - e/r)))``
    equal chords, ``e`` the chord error: the sagitta of each is at most
    ``e``.  The module docstring lists what is read.
    """
    e = float(chord_error)
    if not (math.isfinite(e) and e > 0):
        raise ParameterError(f"chord_error must be finite and > 0 m, got {chord_error!r}")
    state = _State()
    for number, raw in enumerate(text.splitlines(), 1):
        words = _words(raw, name, number)
        if words:
            state.block(words, name, number, e)
    if len(state.points) < 2:
        raise GcodeError(f"{name}: no move (G0, G1, G2, G3 with axis words) was found")
    pts = np.array(state.points, dtype=float)
    for axis in range(3):  # an axis not yet programmed takes its first value (0 if none)
        col = pts[:, axis]
        known = np.flatnonzero(~np.isnan(col))
        col[: known[0] if known.size else col.size] = col[known[0]] if known.size else 0.0
    out = GcodePath(
        points=pts,
        lines=np.array(state.lines, dtype=int),
        rapid=np.array(state.rapid, dtype=bool),
        arcs=state.arcs,
    )
    for arr in (out.points, out.lines, out.rapid):
        arr.flags.writeable = False
    return out


def _words(raw: str, name: str, number: int) -> list[tuple[str, float]]:
    """Return the (letter, value) words of one line, comments removed."""
    line = re.sub(r"\([^)]*\)", " ", raw).split(";", 1)[0].strip()
    if not line or line.startswith("%"):
        return []
    if line.startswith("/"):
        line = line[1:]
    if "(" in line:
        raise GcodeError(f"{name} line {number}: an unclosed comment '(': {raw.strip()[:60]!r}")
    out = []
    for m in _WORD.finditer(line):
        letter, value = m[1].upper(), m[2].replace(" ", "")
        if not _NUMBER.match(value):
            raise GcodeError(
                f"{name} line {number}: cannot read the word {m[0].strip()!r} (a letter and a "
                "number, such as X1.5)"
            )
        out.append((letter, float(value)))
    rest = _WORD.sub("", line).strip()
    if rest:
        raise GcodeError(
            f"{name} line {number}: cannot read {rest[:40]!r} in {raw.strip()[:60]!r}"
        )
    return out


class _State:
    """The modal state of the reader and the points so far."""

    def __init__(self) -> None:
        self.unit = _UNITS[21]
        self.absolute = True
        self.arc_absolute = False
        self.plane = _PLANES[17]
        self.motion: float | None = None
        self.pos = [math.nan] * 3
        self.points: list[list[float]] = []
        self.lines: list[int] = []
        self.rapid: list[bool] = []
        self.arcs = 0

    def block(self, words: list[tuple[str, float]], name: str, number: int, e: float) -> None:
        gs = [v for k, v in words if k == "G"]
        for g in gs:
            if g in (20.0, 21.0):
                self.unit = _UNITS[int(g)]
            elif g in (90.0, 91.0):
                self.absolute = g == 90.0
            elif g in (90.1, 91.1):
                self.arc_absolute = g == 90.1
            elif g in (17.0, 18.0, 19.0):
                self.plane = _PLANES[int(g)]
            elif g in (0.0, 1.0, 2.0, 3.0):
                self.motion = g
        axes = {k: v for k, v in words if k in "XYZ"}
        if not axes or any(g in _NOT_MOVES for g in gs) or self.motion is None:
            return
        target = list(self.pos)
        for i, k in enumerate("XYZ"):
            if k in axes:
                v = axes[k] * self.unit
                target[i] = (
                    v if self.absolute else (0.0 if math.isnan(target[i]) else target[i]) + v
                )
        if not self.points:
            self._add(self.pos, number, False)  # the start, as far as it is known
        if self.motion in (2.0, 3.0):
            self._arc(target, dict(words), name, number, e)
        else:
            self._add(target, number, self.motion == 0.0)
        self.pos = target

    def _add(self, p: list[float], number: int, rapid: bool) -> None:
        self.points.append(list(p))
        self.lines.append(number)
        self.rapid.append(rapid)

    def _arc(self, end: list[float], words: dict, name: str, number: int, e: float) -> None:
        a, b, n = self.plane
        start = self.pos
        if any(math.isnan(start[i]) for i in (a, b)) or any(math.isnan(end[i]) for i in (a, b)):
            raise GcodeError(f"{name} line {number}: an arc before its start point is known")
        s = np.array([start[a], start[b]])
        t = np.array([end[a], end[b]])
        ccw = self.motion == 3.0
        if "R" in words:
            centre = _centre_from_radius(s, t, words["R"] * self.unit, ccw, name, number)
        else:
            off = [words.get(_CENTRE[i], 0.0) * self.unit for i in (a, b)]
            if not any(_CENTRE[i] in words for i in (a, b)):
                raise GcodeError(
                    f"{name} line {number}: an arc needs its centre ({_CENTRE[a]}, {_CENTRE[b]}) "
                    "or its radius (R)"
                )
            base = np.zeros(2) if self.arc_absolute else s
            centre = base + np.array(off)
        r0, r1 = np.linalg.norm(s - centre), np.linalg.norm(t - centre)
        if abs(r1 - r0) > max(_ARC_ATOL, _ARC_RTOL * r0):
            raise GcodeError(
                f"{name} line {number}: the arc's end is off its circle (radius "
                f"{1e3 * r0:.4g} mm at the start, {1e3 * r1:.4g} mm at the end)"
            )
        if r0 == 0.0:
            raise GcodeError(f"{name} line {number}: an arc of radius 0")
        phi0 = math.atan2(*(s - centre)[::-1])
        phi1 = math.atan2(*(t - centre)[::-1])
        sweep = (phi1 - phi0) % (2 * math.pi) if ccw else -((phi0 - phi1) % (2 * math.pi))
        if sweep == 0.0 and "R" not in words:
            sweep = 2 * math.pi if ccw else -2 * math.pi  # end == start: a full circle
        step = 2.0 * math.acos(max(-1.0, 1.0 - e / r0)) if e < 2 * r0 else math.pi
        k = max(1, math.ceil(abs(sweep) / step))
        z0 = start[n] if not math.isnan(start[n]) else end[n]
        for i in range(1, k + 1):
            lam = i / k
            phi = phi0 + lam * sweep
            p = [0.0] * 3
            p[a] = centre[0] + r0 * math.cos(phi)
            p[b] = centre[1] + r0 * math.sin(phi)
            p[n] = z0 + lam * (end[n] - z0) if not math.isnan(end[n]) else math.nan
            if i == k:
                p[a], p[b] = end[a], end[b]
            self._add(p, number, False)
        self.arcs += 1


def _centre_from_radius(s, t, r, ccw: bool, name: str, number: int) -> np.ndarray:
    """Centre of the arc of signed radius ``r`` from ``s`` to ``t`` (``r < 0``: the long way)."""
    chord = t - s
    d = float(np.linalg.norm(chord))
    if d == 0.0:
        raise GcodeError(f"{name} line {number}: an R arc whose end is its start (use I, J, K)")
    if d > 2 * abs(r) * (1 + _ARC_RTOL):
        raise GcodeError(
            f"{name} line {number}: radius R = {1e3 * abs(r):.4g} mm is too small for the arc's "
            f"chord of {1e3 * d:.4g} mm"
        )
    h = math.sqrt(max(r * r - d * d / 4.0, 0.0))
    left = np.array([-chord[1], chord[0]]) / d  # the chord's left normal
    # the short arc (r > 0) turning counter-clockwise has its centre to the chord's left
    sign = (-1.0 if ccw else 1.0) * (1.0 if r > 0 else -1.0)
    return (s + t) / 2.0 - sign * h * left
