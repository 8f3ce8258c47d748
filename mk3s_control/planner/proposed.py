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
* *Sharp corners* (``beta`` near 0) therefore get small arcs, and the
  corner speed follows from constraint (5) (below).  A reversal
  (``beta < 1e-9`` rad) admits no arc and raises :class:`PlanningError`.
* *Corner speed*: the chapter lowers ``v_t`` "heuristically" to keep the
  centripetal joint accelerations within (5); here the speed on each arc is
  ``min(v_t, 0.999 sqrt(min_j qdd_max_j / max |d2 q_j / ds2|))`` with the
  joint path curvature evaluated at 513 points of the arc, then rounded
  down by eq. (9).  The arc is run at constant speed, so its joint
  accelerations are ``d2q/ds2 v^2`` (centripetal and the tangential part of
  the joint motion alike, through eq. 1's second derivative) and this is
  the largest speed that meets (5).  With ``corner_speed = "auto"`` ``v_t``
  is replaced by ``v_r``: every arc runs at that largest speed.
* *First and last segments* start and end at rest: their forward (first)
  and reverse (last) pieces start from zero velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import PlanningError
from ..params import RobotParams
from ..trajectory import Trajectory
from .corners import CornerGeometry, CornerSampling
from .geometry import angle_at, walk
from .lines import LinePlan, plan_segment
from .merge import CartesianPiece, Piece, merge_pieces
from .params import PlannerParams
from .path import ObjectivePath
from .problem import PlanningProblem

__all__ = ["ProposedPlan", "build_proposed_plan", "plan_proposed"]

_DEFAULT_ROBOT = RobotParams()
_DEFAULT_PLANNER = PlannerParams()

#: Interior points closer than this share of rho to their neighbours' chord are collinear.
_COLLINEAR_SHARE = 1e-3
#: Largest share of an interior / an end segment one arc may use.
_INTERIOR_SHARE = 0.4
_END_SHARE = 0.8
#: Corners sharper than this [rad] are reversals.
_MIN_BETA = 1e-9
#: Points on the arc where the joint curvature is evaluated, and the speed margin.
_ARC_CHECK_POINTS = 513
_ARC_SPEED_MARGIN = 1e-3


@dataclass(frozen=True, eq=False)
class ProposedPlan:
    """The proposed plan before sampling: geometry, speeds and pieces.

    Attributes
    ----------
    points : ndarray, shape (m, 3)
        The path's points after dropping collinear interior points [m].
    corners : list of CornerGeometry
        One per remaining interior point, in order (``corner1`` first).
    samplings : list of CornerSampling
        Eq. (9) sampling of each corner (its ``speed`` is the arc speed).
    corner_speed_caps : list of float
        Speed that constraint (5) allows on each arc [m/s].
    lines : list of LinePlan
        One per straight segment, in order (``line1`` first).
    pieces : list of Piece
        All pieces in time order.
    path_pieces : tuple of StraightPiece and ArcPiece
        The geometric path the pieces follow, ``line1, corner1, line2, ...``
        (:func:`~mk3s_control.planner.geometry.walk`): each line's end
        points and each arc, as functions of Cartesian arc length.
    problem : PlanningProblem
        The path, arm and planner settings the plan was built for.
    """

    points: np.ndarray
    corners: list
    samplings: list
    corner_speed_caps: list
    lines: list
    pieces: list
    path_pieces: tuple
    problem: PlanningProblem

    @property
    def duration(self) -> float:
        """Motion time: the sum of the piece durations [s]."""
        return float(sum(p.duration for p in self.pieces))


def _drop_collinear(points, rho):
    kept = [points[0]]
    for k in range(1, len(points) - 1):
        a, b, c = kept[-1], points[k], points[k + 1]
        ac = c - a
        if ac @ ac == 0.0:  # the path returns to where it was: a reversal, kept to be reported
            kept.append(b)
            continue
        lam = np.clip((b - a) @ ac / (ac @ ac), 0.0, 1.0)
        if np.linalg.norm(b - a - lam * ac) > _COLLINEAR_SHARE * rho:
            kept.append(b)
    kept.append(points[-1])
    return np.array(kept)


def _corner_speed_cap(corner: CornerGeometry, problem: PlanningProblem, theta1_ref):
    """Largest constant speed on the arc at which every joint meets (5) [m/s]."""
    phi = np.linspace(0.0, corner.angle, _ARC_CHECK_POINTS)
    x, tangent, normal = corner.arc.points(phi)
    _, _, q2 = problem.arm.joint_motion(
        x, tangent, normal / corner.radius, problem.elbow, theta1_ref
    )
    curv = np.max(np.abs(q2), axis=0)
    with np.errstate(divide="ignore", over="ignore"):
        return float(np.min(np.sqrt(problem.accel_max / curv)) * (1 - _ARC_SPEED_MARGIN))


def build_proposed_plan(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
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

    Returns
    -------
    ProposedPlan

    Raises
    ------
    ParameterError
        For arguments of the wrong type or mismatched link lengths.
    PlanningError
        For a reversal, or a segment too short for its speed changes.
    UnreachableError
        If an arc leaves the workspace.

    Notes
    -----
    Section 3.1 (Fig. 3); corners by :func:`~.corners.tangent_corner` and
    eq. (9); lines by :func:`~.lines.plan_line` (eq. 10-15).  See the
    module docstring for the cases the chapter does not treat.
    """
    return _build(PlanningProblem(path, robot, planner))


def _build(problem: PlanningProblem) -> ProposedPlan:
    planner = problem.planner
    rho, ts = planner.tolerance, planner.sample_time
    pts = _drop_collinear(np.asarray(problem.path.points), rho)
    m = pts.shape[0]
    seg_len = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    n_seg = m - 1

    theta1 = float(problem.arm.inverse(pts[0], problem.elbow)[0])
    corners: list[CornerGeometry] = []
    samplings: list[CornerSampling] = []
    caps: list[float] = []
    for i in range(1, m - 1):
        a, b, c = pts[i - 1], pts[i], pts[i + 1]
        share_in = _END_SHARE if i - 1 == 0 else _INTERIOR_SHARE
        share_out = _END_SHARE if i == n_seg - 1 else _INTERIOR_SHARE
        max_tl = min(share_in * seg_len[i - 1], share_out * seg_len[i])
        beta = angle_at(a, b, c)
        if beta < _MIN_BETA:
            raise PlanningError(
                f"corner{i} at {b.tolist()} reverses the path (beta = {beta:.3g} rad): no arc fits"
            )
        corner = CornerGeometry.tangent(a, b, c, rho, float(max_tl))
        cap = _corner_speed_cap(corner, problem, theta1)
        samp = CornerSampling.of(
            corner.radius, corner.beta, min(planner.corner_speed_limit, cap), ts
        )
        corners.append(corner)
        samplings.append(samp)
        caps.append(cap)

    path_pieces = walk(pts, corners)
    pieces: list[Piece] = []
    lines: list[LinePlan] = []
    for k in range(n_seg):
        v1 = 0.0 if k == 0 else samplings[k - 1].speed
        v2 = 0.0 if k == n_seg - 1 else samplings[k].speed
        line = plan_segment(problem, path_pieces[2 * k], v1, v2, theta1)
        lines.append(line)
        pieces.extend(line.pieces)
        theta1 = float(line.pieces[-1].end()[0][0])
        if k < n_seg - 1:
            arc_piece, samp = path_pieces[2 * k + 1], samplings[k]
            arc = CartesianPiece(
                arc_piece.label,
                samp.duration,
                arc_piece.arc.motion(samp.delta_prime / ts),
                problem.arm,
                problem.elbow,
                theta1,
            )
            pieces.append(arc)
            theta1 = float(arc.end()[0][0])
    return ProposedPlan(pts, corners, samplings, caps, lines, pieces, path_pieces, problem)


def plan_proposed(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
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
        For a reversal or a segment too short for its speed changes.
    UnreachableError
        If an arc leaves the workspace.

    Notes
    -----
    Constraints (5)-(7) hold by construction: joint accelerations within
    ``max_joint_accel`` (the via-point pieces at the limit, eq. 10-14);
    speed ``<= v_r`` on lines and ``<= v_t`` on arcs (eq. 9, 15); distance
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
    plan = _build(PlanningProblem(path, robot, planner))
    return merge_pieces(plan.pieces, planner.sample_time, plan.problem.arm)
