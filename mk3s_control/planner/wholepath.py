"""The whole path's speed in one pass: every line and arc at once (``line_method = "topp"``).

Section 3.3 plans each straight line apart: via-point runs at the joint
limits from both ends (eq. 10-14) joined by a middle piece (eq. 15), and the
arcs between them at ``v_t`` (eq. 9).  On a real toolpath of thousands of
segments shorter than the via runs' acceleration distance, that costs a
Python loop per line and per arc, several passes each, and the arcs' end
speeds are fixed before the lines see them (:mod:`~mk3s_control.planner.arcs`),
which slows a discretised curve at every one of its small corners.

Here the geometry is the same (the same corners, arcs and stop points,
:func:`~mk3s_control.planner.corners.walk`), but the speed along the whole
path is one time-optimal profile (:func:`~mk3s_control.planner.topp.solve_profile`)
on one grid: each line has at least :data:`LINE_MIN` intervals of at most
:data:`LINE_GRID`, each arc at least :data:`ARC_MIN` of at most
:data:`ARC_GRID`.  The joint path of every grid
point comes from one vectorised evaluation (eq. 1, 2 and their
derivatives).  Each interval takes ``q'`` and ``q''`` from its own piece at
both of its ends (``q''`` jumps where a line meets an arc:
:func:`~mk3s_control.planner.topp.end_constraints`).  The profile is at
rest at the path's ends and at every stop point, at most ``v_r`` on lines
and ``v_t`` on arcs (6), and within (5) at and between grid points (the
bulge pass of :func:`~mk3s_control.planner.topp.plan_profile`).  Each
piece of path becomes one :class:`~mk3s_control.planner.merge.CartesianPiece`
run with its slice of the profile: the lines are labelled ``line<k>/middle``
(the whole line is a time-optimal middle piece, no via pieces) and the arcs
``corner<k>``, as in section 3.3.

This is a departure from section 3.3 (docs/chapter.md): the via-point
runs are left out.  They reach the same joint limits along the line (eq.
12 puts a joint at its limit), so the motion time is the time-optimal one
on the same geometry, at a cost linear in the number of points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

from mk3s_control.exceptions import PlanningError
from mk3s_control.planner.geometry import ArcPiece, StraightPiece
from mk3s_control.planner.limits import AccelLimits
from mk3s_control.planner.lines import LinePlan
from mk3s_control.planner.merge import CartesianPiece, Piece
from mk3s_control.planner.topp import SpeedProfile, solve_profile

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from mk3s_control.planner.problem import PlanningProblem

__all__ = ["LINE_GRID", "ARC_GRID", "LINE_MIN", "ARC_MIN", "WholePathPlan", "plan_whole_path"]

#: Largest grid interval on a line [m] (as the middle pieces of section 3.3's lines), and
#: on an arc.  The pass imposes (5) at both ends of each interval, which costs time to first
#: order in the spacing where the speed changes: on a random 60-point path with stops the
#: motion time is 1.025 times toppra's optimum with 2 intervals per line and arcs at 0.1 mm,
#: 1.0066 with these (tests/test_wholepath.py), at 1.4 times the cost.
LINE_GRID = 1e-3
ARC_GRID = 5e-5
#: Fewest grid intervals on a line, and on an arc.
LINE_MIN = 4
ARC_MIN = 8
#: Progress is reported this many times (at most) while the pieces are built.
_PROGRESS_STEPS = 100


@dataclass(frozen=True, eq=False)
class WholePathPlan:
    """The lines, arc profiles and pieces of :func:`plan_whole_path`.

    Attributes
    ----------
    lines : list of LinePlan
        One per straight piece of path, in order; each has one piece,
        ``line<k>/middle``.
    arc_profiles : list of SpeedProfile
        One per arc, in order.
    pieces : list of Piece
        All pieces in time order.
    """

    lines: list
    arc_profiles: list
    pieces: list


def _grid_sizes(lengths: np.ndarray, is_arc: np.ndarray) -> np.ndarray:
    """Intervals per piece: at least LINE_MIN (ARC_MIN) of at most LINE_GRID (ARC_GRID)."""
    spacing = np.where(is_arc, ARC_GRID, LINE_GRID)
    fewest = np.where(is_arc, ARC_MIN, LINE_MIN)
    return np.maximum(fewest, np.ceil(lengths / spacing).astype(np.int64))


def _geometry(path_pieces: Sequence[StraightPiece | ArcPiece]):
    """Per piece: is_arc, length, and the vectors that give its points (lines and arcs)."""
    n = len(path_pieces)
    is_arc = np.zeros(n, dtype=bool)
    length = np.empty(n)
    a = np.zeros((n, 3))  # line: start; arc: centre
    b = np.zeros((n, 3))  # line: direction; arc: e1
    c = np.zeros((n, 3))  # arc: e2
    r = np.ones(n)  # arc: radius
    for j, p in enumerate(path_pieces):
        if isinstance(p, ArcPiece):
            arc = p.arc
            is_arc[j], length[j], r[j] = True, arc.radius * arc.angle, arc.radius
            a[j], b[j], c[j] = arc.centre, arc.e1, arc.e2
        else:
            d = p.end - p.start
            length[j] = float(np.sqrt(d @ d))
            a[j], b[j] = p.start, d / length[j]
    return is_arc, length, a, b, c, r


def _points(piece: np.ndarray, s: np.ndarray, geo) -> tuple[np.ndarray, ...]:
    """``x, x', x''`` at local arc lengths ``s`` of pieces ``piece`` (both shape (n,))."""
    is_arc, _, a, b, c, r = geo
    arc = is_arc[piece]
    a, b, c, r = a[piece], b[piece], c[piece], r[piece]
    phi = np.where(arc, s / r, 0.0)[:, None]
    cos, sin = np.cos(phi), np.sin(phi)
    radial = cos * b + sin * c  # arcs: unit vector from the centre
    x = np.where(arc[:, None], a + r[:, None] * radial, a + s[:, None] * b)
    x1 = np.where(arc[:, None], -sin * b + cos * c, b)
    x2 = np.where(arc[:, None], -radial / r[:, None], 0.0)
    return x, x1, x2


def plan_whole_path(
    problem: PlanningProblem,
    path_pieces: Sequence[StraightPiece | ArcPiece],
    line_speed: float,
    arc_speed: float,
    progress: Callable[[int, int], None] | None = None,
) -> WholePathPlan:
    """Plan the speed along all pieces of a path at once, and build its pieces.

    Parameters
    ----------
    problem : PlanningProblem
        Arm, elbow and the acceleration limits (5).
    path_pieces : sequence of StraightPiece and ArcPiece
        The path, ``line1, corner1, line2, ...``
        (:func:`~mk3s_control.planner.corners.walk`); two lines in a row
        meet at a stop point.
    line_speed, arc_speed : float
        Speed caps on the lines and the arcs [m/s] (constraint 6).
    progress : callable, optional
        ``progress(done, total)``: lines built of all lines.

    Returns
    -------
    WholePathPlan

    Raises
    ------
    PlanningError
        If the profile comes to rest inside a piece (a joint path that
        admits no speed, e.g. at a singularity).

    Notes
    -----
    Section 3 with departure (module docstring): corners of section 3.2,
    lines of eq. (15) over their whole length, the speed time-optimal under
    (5) and (6) along the whole path.
    """
    n_lines = sum(1 for p in path_pieces if isinstance(p, StraightPiece))
    report = _Report(progress, n_lines)
    report(0.0)
    geo = _geometry(path_pieces)
    is_arc, length = geo[0], geo[1]
    n_int = _grid_sizes(length, is_arc)
    p_count = len(path_pieces)
    n_tot = int(n_int.sum())
    # nodes per piece (its own ends included), in path order
    node_piece = np.repeat(np.arange(p_count), n_int + 1)
    node_off = np.concatenate(([0], np.cumsum(n_int + 1)))
    local = np.arange(node_piece.size) - node_off[node_piece]
    s_node = length[node_piece] * (local / n_int[node_piece])
    # intervals: piece, and their start node in the per-piece node arrays
    int_piece = np.repeat(np.arange(p_count), n_int)
    int_off = np.concatenate(([0], np.cumsum(n_int)))
    i_local = np.arange(n_tot) - int_off[int_piece]
    start = node_off[int_piece] + i_local
    s_mid = 0.5 * (s_node[start] + s_node[start + 1])
    every_piece = np.concatenate([node_piece, int_piece])
    x, x1, x2 = _points(every_piece, np.concatenate([s_node, s_mid]), geo)
    arm, elbow = problem.arm, problem.elbow
    q, qp_all, qpp_all = arm.joint_motion(x, x1, x2, elbow, 0.0)
    n_nodes = node_piece.size
    theta1 = np.unwrap(q[:n_nodes, 0])
    qp, qpp = qp_all[:n_nodes], qpp_all[:n_nodes]
    ends = (qp[start], qpp[start], qp[start + 1], qpp[start + 1])
    mids = (qp_all[n_nodes:], qpp_all[n_nodes:])
    ds = s_node[start + 1] - s_node[start]
    limits = cast(AccelLimits, problem.limits)
    cap = _caps(limits, ends, is_arc[int_piece], line_speed, arc_speed, path_pieces, int_off)
    report(_SHARE_GEOMETRY)

    def on_pass(k, passes):
        report(_SHARE_GEOMETRY + (_SHARE_PASSES - _SHARE_GEOMETRY) * k / passes)

    x_sq, _ = solve_profile(ends, mids, ds, limits, cap, 0.0, 0.0, on_pass=on_pass)
    return _assemble(
        problem, path_pieces, geo, n_int, s_node, node_off, int_off, x_sq, theta1, report
    )


#: Shares of the work done after the joint path is evaluated and after the passes (the
#: rest builds the pieces), for the progress bar (measured at 20,000 points: 0.1, 0.8).
_SHARE_GEOMETRY = 0.1
_SHARE_PASSES = 0.8


class _Report:
    """``progress(done, total)`` in lines, from the share of the work done."""

    def __init__(self, progress, n_lines):
        self.progress, self.n_lines, self.last = progress, n_lines, -1

    def __call__(self, share):
        if self.progress is None:
            return
        done = min(self.n_lines, int(share * self.n_lines))
        if done > self.last or share == 0.0:
            self.last = done
            self.progress(done, self.n_lines)


def _caps(limits, ends, on_arc, line_speed, arc_speed, path_pieces, int_off):
    """Cap on ``sdot^2`` at every grid node: (6), the joint speeds, rest at the stops."""
    qp0, _, qp1, _ = ends
    speed2 = np.where(on_arc, arc_speed**2, line_speed**2)
    with np.errstate(divide="ignore"):
        j0 = np.min((limits.max_joint_speed / np.abs(qp0)) ** 2, axis=1)
        j1 = np.min((limits.max_joint_speed / np.abs(qp1)) ** 2, axis=1)
    n = qp0.shape[0]
    cap = np.full(n + 1, np.inf)
    cap[:-1] = np.minimum(speed2, j0)
    cap[1:] = np.minimum(cap[1:], np.minimum(speed2, j1))
    # two lines in a row meet at a stop point: the arm is at rest there
    line = np.array([isinstance(p, StraightPiece) for p in path_pieces])
    stop = np.flatnonzero(line[:-1] & line[1:]) + 1
    cap[int_off[stop]] = 0.0
    cap[0] = cap[-1] = 0.0
    return cap


def _assemble(
    problem, path_pieces, geo, n_int, s_node, node_off, int_off, x_sq, theta1, progress
) -> WholePathPlan:
    """Slice the profile into pieces: a LinePlan per line, a SpeedProfile per arc."""
    arm, elbow = problem.arm, problem.elbow
    lines: list[LinePlan] = []
    arcs: list[SpeedProfile] = []
    pieces: list[Piece] = []
    n_lines = int(np.count_nonzero(~geo[0]))
    every = max(1, math.ceil(n_lines / _PROGRESS_STEPS))
    node_piece = np.repeat(np.arange(len(path_pieces)), n_int + 1)
    x_node = x_sq[int_off[node_piece] + np.arange(s_node.size) - node_off[node_piece]]
    try:
        profiles = SpeedProfile.pieces(s_node, x_node, n_int)
    except PlanningError as exc:  # name the piece of path, not its index
        j = int(str(exc).split("piece ")[1].split(" ")[0])
        raise PlanningError(f"{path_pieces[j].label}: {exc}") from None
    refs = theta1[node_off[:-1]].tolist()
    for j, geometry in enumerate(path_pieces):
        profile, ref = profiles[j], refs[j]
        if isinstance(geometry, ArcPiece):
            arcs.append(profile)
            label = geometry.label
        else:
            label = f"{geometry.label}/middle"
        piece = CartesianPiece(label, profile.duration, profile.motion(geometry), arm, elbow, ref)
        pieces.append(piece)
        if isinstance(geometry, StraightPiece):
            lines.append(
                LinePlan([piece], float(profile.speed.max()), math.nan, 0.0, 0.0, profile)
            )
            if len(lines) % every == 0 or len(lines) == n_lines:
                progress(_SHARE_PASSES + (1.0 - _SHARE_PASSES) * len(lines) / n_lines)
    return WholePathPlan(lines, arcs, pieces)
