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

import math
from dataclasses import dataclass

import numpy as np

from ..exceptions import ParameterError, PlanningError
from ..kinematics import inverse_kinematics
from ..params import RobotParams
from ..trajectory import Trajectory
from ._joint import cartesian_to_joint
from .corners import CornerGeometry, CornerSampling, arc_points, corner_sampling, tangent_corner
from .lines import LinePlan, plan_line
from .merge import CartesianPiece, Piece, merge_pieces
from .params import PlannerParams
from .path import ObjectivePath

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
    """

    points: np.ndarray
    corners: list
    samplings: list
    corner_speed_caps: list
    lines: list
    pieces: list

    @property
    def duration(self) -> float:
        """Motion time: the sum of the piece durations [s]."""
        return float(sum(p.duration for p in self.pieces))


def _check(path, robot, planner):
    if not isinstance(path, ObjectivePath):
        raise ParameterError(f"path must be an ObjectivePath, got {type(path).__name__}")
    if not isinstance(robot, RobotParams):
        raise ParameterError(f"robot must be a RobotParams, got {type(robot).__name__}")
    if not isinstance(planner, PlannerParams):
        raise ParameterError(f"planner must be a PlannerParams, got {type(planner).__name__}")
    if not np.allclose(path.link_lengths, robot.link_lengths, rtol=0, atol=1e-12):
        raise ParameterError(
            f"path.link_lengths {path.link_lengths} differ from robot.link_lengths "
            f"{robot.link_lengths}"
        )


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


def _arc_motion(corner: CornerGeometry, omega: float):
    g, r = corner.centre, corner.radius
    e1 = (corner.D - g) / r
    e2 = (corner.B_prime - corner.D) / np.linalg.norm(corner.B_prime - corner.D)

    def motion(t):
        th = omega * np.asarray(t, dtype=float)[:, None]
        c, s = np.cos(th), np.sin(th)
        x = g + r * (c * e1 + s * e2)
        xd = r * omega * (-s * e1 + c * e2)
        xdd = -r * omega**2 * (c * e1 + s * e2)
        return x, xd, xdd

    return motion


def _corner_speed_cap(corner, robot, elbow, theta1_ref):
    phi = np.linspace(0.0, corner.angle, _ARC_CHECK_POINTS)
    x, tangent, normal = arc_points(corner, phi)
    _, _, q2 = cartesian_to_joint(
        x, tangent, normal / corner.radius, robot.link_lengths, elbow, theta1_ref
    )
    curv = np.max(np.abs(q2), axis=0)
    with np.errstate(divide="ignore", over="ignore"):
        return float(
            np.min(np.sqrt(np.asarray(robot.max_joint_accel) / curv)) * (1 - _ARC_SPEED_MARGIN)
        )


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
    _check(path, robot, planner)
    rho, ts = planner.tolerance, planner.sample_time
    lengths, elbow = robot.link_lengths, path.elbow
    pts = _drop_collinear(np.asarray(path.points), rho)
    m = pts.shape[0]
    seg_len = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    n_seg = m - 1

    theta1 = float(inverse_kinematics(pts[0], lengths, elbow=elbow, on_singular="ignore")[0])
    corners: list[CornerGeometry] = []
    samplings: list[CornerSampling] = []
    caps: list[float] = []
    for i in range(1, m - 1):
        a, b, c = pts[i - 1], pts[i], pts[i + 1]
        share_in = _END_SHARE if i - 1 == 0 else _INTERIOR_SHARE
        share_out = _END_SHARE if i == n_seg - 1 else _INTERIOR_SHARE
        max_tl = min(share_in * seg_len[i - 1], share_out * seg_len[i])
        u1, u2 = (a - b) / seg_len[i - 1], (c - b) / seg_len[i]
        beta = math.atan2(np.linalg.norm(np.cross(u1, u2)), float(u1 @ u2))
        if beta < _MIN_BETA:
            raise PlanningError(
                f"corner{i} at {b.tolist()} reverses the path (beta = {beta:.3g} rad): no arc fits"
            )
        corner = tangent_corner(a, b, c, rho, max_tl)
        cap = _corner_speed_cap(corner, robot, elbow, theta1)
        samp = corner_sampling(
            corner.radius, corner.beta, min(planner.corner_speed_limit, cap), ts
        )
        corners.append(corner)
        samplings.append(samp)
        caps.append(cap)

    pieces: list[Piece] = []
    lines: list[LinePlan] = []
    for k in range(n_seg):
        p1 = pts[0] if k == 0 else corners[k - 1].E
        p2 = pts[-1] if k == n_seg - 1 else corners[k].D
        v1 = 0.0 if k == 0 else samplings[k - 1].speed
        v2 = 0.0 if k == n_seg - 1 else samplings[k].speed
        line = plan_line(
            p1,
            p2,
            v1,
            v2,
            label=f"line{k + 1}",
            accel_max=robot.max_joint_accel,
            link_lengths=lengths,
            elbow=elbow,
            rated_speed=planner.rated_speed,
            tolerance=rho,
            via_spacing=planner.via_spacing,
            theta1_ref=theta1,
        )
        lines.append(line)
        pieces.extend(line.pieces)
        theta1 = float(line.pieces[-1].end()[0][0])
        if k < n_seg - 1:
            corner, samp = corners[k], samplings[k]
            arc = CartesianPiece(
                f"corner{k + 1}",
                samp.duration,
                _arc_motion(corner, samp.delta_prime / ts),
                lengths,
                elbow,
                theta1,
            )
            pieces.append(arc)
            theta1 = float(arc.end()[0][0])
    return ProposedPlan(pts, corners, samplings, caps, lines, pieces)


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
    plan = build_proposed_plan(path, robot, planner)
    return merge_pieces(plan.pieces, planner.sample_time, robot.link_lengths)
