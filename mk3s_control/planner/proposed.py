"""The proposed planner of section 3 (Fig. 3): corners, straight lines, merge.

``O(s)`` is split into rounded corners (section 3.2, planned in Cartesian
space at the corner speed and mapped by IK) and straight segments
(section 3.3: forward, middle, reverse), and the pieces are merged in order
into the realizable trajectory ``P(s)`` sampled every ``t_s``.

Handling of the cases the chapter does not discuss
--------------------------------------------------
* *Collinear interior points* (distance from the chord of their neighbours
  at most ``1e-3 rho``) get no arc: the two segments are planned as one line.
* *Arcs that would overlap or run past a segment's end*: each arc may use
  at most 40 % of an interior segment and 80 % of the first or last
  segment; a larger arc is reduced automatically (smaller radius, same
  tangency, deviation ``r (1 - sin(beta/2)) < rho``).  At least 20 % of
  every segment is left for its straight pieces.
* *Sharp corners and reversals are stop points*
  (:func:`~mk3s_control.planner.corners.round_corners`): a corner whose
  arc would miss its vertex by more than 2.5 ``rho`` (below 47 degrees, a
  reversal, a near-reversal whose arc the shares above would push back
  along its segments) gets no arc; the line before it ends at rest at the
  vertex and the next starts from rest there, so no stroke is shortened.
  ``corner_criterion = "vertex"`` also keeps every arc within ``rho`` of
  its vertex (:attr:`ProposedPlan.vertex_misses`).
* *Corner speed*: the chapter runs each arc at ``v_t`` (eq. 9), lowered
  "heuristically" to keep the centripetal joint accelerations within (5).
  Here each arc's speed varies along it, as fast as (5) and ``v <= v_t``
  allow (:mod:`~mk3s_control.planner.arcs`); the arcs are planned first,
  their end speeds capped by what the neighbouring lines' joint paths
  admit there, and they give the lines their end speeds.  With
  ``corner_speed = "auto"`` ``v_t`` is replaced by ``v_r``.
* *Lines*: the middle pieces' speed varies too, within (5) and ``v_r``
  (:mod:`~mk3s_control.planner.lines`, departure 2).  Where a via-point
  run would leave the tube even at the finest via spacing (a joint that
  must turn back), the middle piece takes over before it does
  (departure 5); :attr:`ProposedPlan.fallbacks` lists where.  If a line cannot go
  between the speeds its neighbouring arcs hand it (a short line between
  fast arcs), those arcs' end speeds are halved and the line planned again
  (up to 4 times).
* *First and last segments* start and end at rest: their forward (first)
  and reverse (last) pieces start from zero velocity.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from mk3s_control.exceptions import ParameterError, PlanningError
from mk3s_control.params import RobotParams
from mk3s_control.planner.arcs import arc_profile, line_end_caps
from mk3s_control.planner.corners import CornerGeometry, round_corners, walk
from mk3s_control.planner.geometry import ArcPiece, StraightPiece, angles_at
from mk3s_control.planner.limits import AccelLimits
from mk3s_control.planner.lines import SPEED_MARGIN, LinePlan, plan_segment
from mk3s_control.planner.merge import CartesianPiece, Piece, merge_pieces
from mk3s_control.planner.params import PlannerParams
from mk3s_control.planner.path import ObjectivePath
from mk3s_control.planner.problem import PlanningProblem
from mk3s_control.planner.wholepath import plan_whole_path
from mk3s_control.trajectory import Trajectory

__all__ = ["ProposedPlan", "build_proposed_plan", "plan_proposed"]

_DEFAULT_ROBOT = RobotParams()
#: A progress hook: ``progress(done, total)`` (lines joined, lines in all).
Progress = Callable[[int, int], None]
_DEFAULT_PLANNER = PlannerParams()

#: Interior points closer than this share of rho to their neighbours' chord are collinear.
_COLLINEAR_SHARE = 1e-3
#: Largest share of an interior / an end segment one arc may use.
_INTERIOR_SHARE = 0.4
_END_SHARE = 0.8
#: Times a line's neighbouring arcs are slowed before a line that does not fit is refused.
_MAX_SLOWDOWNS = 4
#: Factor on sdot^2 at an arc's end each time (the speed halves).
_SLOWDOWN = 0.25


@dataclass(frozen=True, eq=False)
class ProposedPlan:
    """The proposed plan before sampling: geometry, speeds and pieces.

    Attributes
    ----------
    points : ndarray, shape (m, 3)
        The path's points after dropping collinear interior points [m].
    corners : list of CornerGeometry
        One per rounded interior point, in order (``corner1`` first; a stop
        point has none).
    arc_profiles : list of SpeedProfile
        Speed along each arc (its arc length from ``D``).
    arc_speed_limit : float
        The speed bound on the arcs, ``min(v_t, v_r (1 - 1e-5))`` [m/s].
    lines : list of LinePlan
        One per straight segment, in order (``line1`` first).
    pieces : list of Piece
        All pieces in time order.
    path_pieces : tuple of StraightPiece and ArcPiece
        The geometric path the pieces follow, ``line1, corner1, line2, ...``
        (:func:`~mk3s_control.planner.corners.walk`): each line's end
        points and each arc, as functions of Cartesian arc length.
    problem : PlanningProblem
        The path, arm and planner settings the plan was built for.
    stops : tuple of int
        The stop points: indices into ``points`` of the interior points at
        which the arm comes to rest (``corner_k`` of a rounded corner is
        ``points[k]``).
    vertex_misses : ndarray, shape (m - 2,)
        Distance from each interior point of ``points`` to its corner's
        planned path [m]: ``|BR|`` for an arc, 0 at a stop point.
    """

    points: np.ndarray
    corners: list
    arc_profiles: list
    arc_speed_limit: float
    lines: list
    pieces: list
    path_pieces: tuple
    problem: PlanningProblem
    stops: tuple = ()
    vertex_misses: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def duration(self) -> float:
        """Motion time: the sum of the piece durations [s]."""
        return float(sum(p.duration for p in self.pieces))

    @property
    def fallbacks(self) -> tuple[str, ...]:
        """Via-point runs cut where they would leave the tube, e.g. ``("line2/reverse",)``.

        The middle piece of each such line covers the rest of it, planned
        by the time-optimal pass (:mod:`~mk3s_control.planner.lines`,
        departure 5); empty when every via piece stays within 1 % of rho.
        """
        geo = [p for p in self.path_pieces if isinstance(p, StraightPiece)]
        return tuple(
            f"{piece.label}/{end}"
            for piece, line in zip(geo, self.lines, strict=True)
            for end in line.fallback
        )

    def sample(self) -> Trajectory:
        """Merge the pieces and sample them every ``t_s`` (what :func:`plan_proposed` returns).

        Returns
        -------
        Trajectory
            See :func:`plan_proposed`.
        """
        return merge_pieces(self.pieces, self.problem.planner.sample_time, self.problem.arm)


def _drop_collinear(points, rho):
    tol = _COLLINEAR_SHARE * rho
    keep = np.ones(len(points), dtype=bool)
    # each interior point against the chord from the point before it to the one after it,
    # all at once; after a dropped point the chord starts at the last point kept instead
    near = _near_chord(points[:-2], points[1:-1], points[2:], tol)
    last = 0  # the last point kept
    for k in range(1, len(points) - 1):
        if last == k - 1:
            drop = near[k - 1]
        else:
            drop = _near_chord(
                points[last : last + 1], points[k : k + 1], points[k + 1 : k + 2], tol
            )[0]
        if drop:
            keep[k] = False
        else:
            last = k
    return points[keep]


def _near_chord(a, b, c, tol):
    """Whether each row ``b`` is within ``tol`` of the chord ``ac`` (rows of shape (n, 3)).

    A chord of length 0 (the path returns to where it was: a reversal) never is: the
    point is kept, as a stop point.
    """
    ac = c - a
    ab = b - a
    acac = ac[:, 0] * ac[:, 0] + ac[:, 1] * ac[:, 1] + ac[:, 2] * ac[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.clip(
            (ab[:, 0] * ac[:, 0] + ab[:, 1] * ac[:, 1] + ab[:, 2] * ac[:, 2]) / acac, 0.0, 1.0
        )
    return (acac != 0.0) & ~(np.linalg.norm(ab - lam[:, None] * ac, axis=1) > tol)


def build_proposed_plan(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
    limits: AccelLimits | None = None,
    *,
    progress: Progress | None = None,
) -> ProposedPlan:
    """Plan corners and straight lines of ``path`` (section 3), without sampling.

    Parameters
    ----------
    path : ObjectivePath
        Objective path ``O(s)``; its link lengths must be the robot's.
    robot : RobotParams, default RobotParams()
        Arm (link lengths, ``max_joint_accel`` of constraint 5).
    planner : PlannerParams, default PlannerParams()
        ``v_r``, ``v_t``, ``rho``, ``t_s``, via spacing.
    limits : AccelLimits, optional
        The acceleration limits to plan to, derated from
        ``robot.max_joint_accel``; default constraint (5) itself.
    progress : callable, optional
        Called as ``progress(done, total)`` each time a straight line is
        joined to the plan (``total`` lines); for a progress bar.  Not
        called when None.

    Returns
    -------
    ProposedPlan

    Raises
    ------
    ParameterError
        For arguments of the wrong type or mismatched link lengths.
    PlanningError
        For a segment too short for its speed changes.
    UnreachableError
        If an arc leaves the workspace.

    Notes
    -----
    Section 3.1 (Fig. 3); corners by :func:`~.corners.tangent_corner` at
    variable speed (:mod:`~.arcs`, instead of eq. 9); lines by
    :func:`~.lines.plan_line` (eq. 10-15).  See the module docstring for
    the cases the chapter does not treat.
    """
    if progress is not None and not callable(progress):
        raise ParameterError(f"progress must be callable or None, got {progress!r}")
    return _build(PlanningProblem(path, robot, planner, limits), progress)


def _corners(problem: PlanningProblem, pts):
    """Round the interior points (or stop at them), each arc within its share of its segments.

    Returns ``(corners, rounding)``: one :class:`CornerGeometry` per interior
    point, None at a stop point, and the :class:`CornerRounding` of them all.
    """
    planner = problem.planner
    rho = planner.tolerance
    seg_len = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    n_seg = pts.shape[0] - 1
    share = np.full(n_seg, _INTERIOR_SHARE)
    share[[0, -1]] = _END_SHARE
    max_tl = np.minimum((share * seg_len)[:-1], (share * seg_len)[1:])
    beta = angles_at(pts[:-2], pts[1:-1], pts[2:])
    rounding = round_corners(beta, rho, max_tl, planner.corner_criterion)
    arcs = np.flatnonzero(~rounding.stop)
    corners: list[CornerGeometry | None] = [None] * (n_seg - 1)
    made = CornerGeometry.tangents(
        pts[arcs], pts[arcs + 1], pts[arcs + 2], rounding.rho_arc[arcs], max_tl[arcs]
    )
    for i, corner in zip(arcs.tolist(), made, strict=True):
        corners[i] = corner
    return corners, rounding


def _theta1_refs(path_pieces):
    """``theta1`` at the start of each piece, unwrapped along the path [rad]."""
    pts = np.array([path_pieces[0].start] + [_piece_end(p) for p in path_pieces])
    theta1 = np.unwrap(np.arctan2(pts[:, 1], pts[:, 0]))
    return theta1[:-1]


def _piece_end(piece):
    if isinstance(piece, StraightPiece):
        return piece.end
    arc = piece.arc
    return arc.points(np.array([arc.angle]))[0][0]


def _build(problem: PlanningProblem, progress: Progress | None = None) -> ProposedPlan:
    planner = problem.planner
    pts = _drop_collinear(np.asarray(problem.path.points), planner.tolerance)
    corners, rounding = _corners(problem, pts)
    path_pieces = walk(pts, corners)
    stops = tuple(int(k) + 1 for k in np.flatnonzero(rounding.stop))
    v_arc = min(planner.corner_speed_limit, planner.rated_speed * (1.0 - SPEED_MARGIN))
    if planner.line_method_for(len(problem.path.points)) == "topp":
        v_line = planner.rated_speed * (1.0 - SPEED_MARGIN)
        whole = plan_whole_path(problem, path_pieces, v_line, v_arc, progress)
        return ProposedPlan(
            pts,
            [c for c in corners if c is not None],
            whole.arc_profiles,
            v_arc,
            whole.lines,
            whole.pieces,
            path_pieces,
            problem,
            stops,
            rounding.vertex_miss,
        )
    refs = _theta1_refs(path_pieces)
    lines_geo = [p for p in path_pieces if isinstance(p, StraightPiece)]
    # the arcs by corner index (corner k joins line k and line k + 1; a stop has none)
    at = {p.label: j for j, p in enumerate(path_pieces)}
    arcs = {
        k: cast(ArcPiece, path_pieces[at[f"corner{k + 1}"]])
        for k, c in enumerate(corners)
        if c is not None
    }
    line_ref = [refs[at[ln.label]] for ln in lines_geo]
    # what each line admits at its start and end, and the arcs between them
    caps = [line_end_caps(problem, ln, line_ref[k]) for k, ln in enumerate(lines_geo)]
    entry = {k: caps[k][1] for k in arcs}
    exit_ = {k: caps[k + 1][0] for k in arcs}

    def arc(k):
        return arc_profile(problem, arcs[k], refs[at[arcs[k].label]], v_arc, entry[k], exit_[k])

    profiles = {k: arc(k) for k in arcs}
    slowdowns = [0] * len(lines_geo)
    # a slowdown re-plans only the lines whose end speeds or start angle changed, and
    # keeps the pieces before them (``chain``: one entry per line already joined)
    done: dict = {}
    chain: list = []
    while True:
        try:
            lines, pieces = _pieces(
                problem, lines_geo, arcs, profiles, float(refs[0]), done, chain, progress
            )
        except _LineFailure as fail:
            k = fail.index
            near = [j for j in (k - 1, k) if j in arcs]
            if slowdowns[k] == _MAX_SLOWDOWNS or not near:
                raise fail.error from None
            slowdowns[k] += 1
            # arcs k - 1 and k change: line k - 1 (its end speed) and all after it re-join
            del chain[max(k - 1, 0) :]
            # the line cannot join its neighbouring arcs: slow their ends and start again
            if k - 1 in arcs:
                exit_[k - 1] = _SLOWDOWN * profiles[k - 1].x[-1]
                profiles[k - 1] = arc(k - 1)
            if k in arcs:
                entry[k] = _SLOWDOWN * profiles[k].x[0]
                profiles[k] = arc(k)
            continue
        return ProposedPlan(
            pts,
            [c for c in corners if c is not None],
            [profiles[k] for k in sorted(arcs)],
            v_arc,
            lines,
            pieces,
            path_pieces,
            problem,
            stops,
            rounding.vertex_miss,
        )


class _LineFailure(Exception):
    """Line ``index`` could not be planned between its arcs' speeds."""

    def __init__(self, index: int, error: PlanningError):
        super().__init__(str(error))
        self.index = index
        self.error = error


def _pieces(problem, lines_geo, arcs, profiles, theta1, done, chain, progress):
    """Plan the lines between the arcs' end speeds; all pieces in time order.

    ``arcs`` and ``profiles`` map a corner's index ``k`` (between line ``k``
    and line ``k + 1``) to its arc and speed profile; a line next to a stop
    point (no arc) or at an end of the path ends at rest.  ``done`` maps a
    line's index to ``((v1, v2, theta1), plan)`` from an earlier pass: a
    line whose inputs are unchanged is not planned again, so a slowdown at
    one corner costs that corner's lines, not the whole path.  ``chain``
    holds, per line already joined, ``(line, arc piece or None, theta1 after
    them)``; the pass continues after its last entry (the caller drops the
    entries a slowdown changes), so a slowdown does not rebuild the pieces
    before it.
    """
    if chain:
        theta1 = chain[-1][2]
    for k in range(len(chain), len(lines_geo)):
        geo = lines_geo[k]
        v1 = float(profiles[k - 1].speed[-1]) if k - 1 in arcs else 0.0
        v2 = float(profiles[k].speed[0]) if k in arcs else 0.0
        key = (v1, v2, theta1)
        if k in done and done[k][0] == key:
            line = done[k][1]
        else:
            try:
                line = plan_segment(problem, geo, v1, v2, theta1)
            except PlanningError as exc:
                raise _LineFailure(k, exc) from None
            done[k] = (key, line)
        theta1 = float(line.pieces[-1].end()[0][0])
        piece = None
        if k in arcs:
            piece = CartesianPiece(
                arcs[k].label,
                profiles[k].duration,
                profiles[k].motion(arcs[k]),
                problem.arm,
                problem.elbow,
                theta1,
            )
            theta1 = float(piece.end()[0][0])
        chain.append((line, piece, theta1))
        if progress is not None:
            progress(k + 1, len(lines_geo))
    lines: list[LinePlan] = []
    pieces: list[Piece] = []
    for line, piece, _ in chain:
        lines.append(line)
        pieces.extend(line.pieces)
        if piece is not None:
            pieces.append(piece)
    return lines, pieces


def plan_proposed(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
    limits: AccelLimits | None = None,
    *,
    progress: Progress | None = None,
) -> Trajectory:
    """Realizable trajectory ``P(s)`` of the proposed method (section 3), sampled at ``t_s``.

    Parameters
    ----------
    path : ObjectivePath
        Objective path ``O(s)``.
    robot : RobotParams, default RobotParams()
        The arm (its default link lengths are an assumption).
    planner : PlannerParams, default PlannerParams()
        The chapter's section 4.1 values by default.
    limits : AccelLimits, optional
        The acceleration limits to plan to, derated from
        ``robot.max_joint_accel`` (possibly with the joint speed); default
        constraint (5) itself.
    progress : callable, optional
        ``progress(done, total)`` after each line (:func:`build_proposed_plan`).

    Returns
    -------
    Trajectory
        Labels ``line1/forward``, ``line1/middle``, ``line1/reverse``,
        ``corner1``, ``line2/forward``, ...; starts and ends at rest;
        continuous in joint position and velocity.

    Raises
    ------
    ParameterError
        For arguments of the wrong type or mismatched link lengths.
    PlanningError
        For a segment too short for its speed changes.
    UnreachableError
        If an arc leaves the workspace.

    Notes
    -----
    Constraints (5)-(7) hold by construction, at every sample and between
    samples: joint accelerations within ``limits`` (the via-point pieces
    at the limit, eq. 10-14; the middle pieces and arcs by their speed
    profiles); speed ``<= v_r`` on lines and ``<= v_t`` on arcs; distance
    from ``O(s)`` ``<= rho`` (arcs of eq. 8 on the inner half of the
    tolerance, lines within 1 % of ``rho``).  Check them with
    :func:`~mk3s_control.planner.constraints.check_constraints`.

    Examples
    --------
    >>> path = ObjectivePath([[0.35, 0, 0.1], [0.41, 0.1, 0.15], [0.28, -0.1, 0.3]])
    >>> traj = plan_proposed(path)
    >>> str(traj.labels[0]), str(traj.labels[-2])
    ('line1/forward', 'line2/reverse')
    """
    if progress is not None and not callable(progress):
        raise ParameterError(f"progress must be callable or None, got {progress!r}")
    return _build(PlanningProblem(path, robot, planner, limits), progress).sample()
