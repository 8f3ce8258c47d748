"""Straight segments of section 3.3: via-point forward/reverse pieces and the middle piece.

A straight segment ``P1 P2`` gets three pieces (Fig. 5):

* **forward** from ``P1``: joint-space steps between equidistant via
  points by eqs. (10)-(14), each as short as the joint acceleration limits
  allow, until the end-effector speed reaches the line speed ``v_L``;
* **reverse**: the same algorithm run from ``P2`` backwards in time;
* **middle** from ``P_F`` to ``P_R`` at ``v_L`` in Cartesian space (eq. 15),
  mapped to joint space.

Departures from the chapter, and why
------------------------------------
1. *Step time (eq. 10-11).*  The printed eq. (10) is wrong for a negative
   step (docs/chapter.md#eq10), and eq. (12) forces every joint through its step in the
   common time, which can drive a non-limiting joint past its limit (for
   example a joint that must brake).  :func:`via_step_time` instead takes
   the smallest ``t > 0`` at which *every* joint's eq. (12) acceleration
   ``|2 (dq - qd t) / t^2| <= qdd_max``.  For each joint that set is
   ``(0, inf)`` minus the open intervals where
   ``a t^2 + 2 qd t - 2 dq < 0`` or ``a t^2 - 2 qd t + 2 dq < 0``; the
   smallest point of the intersection is the right end of the merged
   interval that contains 0.  When no joint brakes this is eq. (10)-(11)
   with the sign of eq. (10) corrected; in every case at least one joint
   is exactly at its limit for the whole step.  The velocities of the
   non-limiting joints then zig-zag slightly between via points (eq. 13's
   end velocity ``2 dq / t - qd`` is a marginally stable recursion); it
   stays within the limits and its path deviation is measured.
2. *Line speed.*  The middle piece needs joint accelerations
   ``q''(s) v_L^2`` (curvature of the joint path of a Cartesian line); when
   ``v_r`` would need more than 95 % of a joint's limit there, the segment's
   line speed is lowered to meet that (``v_L <= v_r``).
3. *Junctions.*  The via-point pieces end with joint velocities that are
   tangent to the line only up to a small error (tens of micro-m/s at the
   end effector with 1 mm via spacing).  The middle piece starts at
   ``P_F``, the end effector's position at the end of the forward piece,
   and ends at ``P_R``; a :class:`~mk3s_control.planner.merge.JointCorrection`
   in the first and last milliseconds of the middle piece takes up the
   velocity mismatch, using at most half of the acceleration the middle
   piece leaves free.  Position and velocity are then continuous at every
   junction.
4. *Short segments.*  When the forward and reverse pieces would meet below
   ``v_L``, the line speed is lowered to a little below their meeting
   speed (1 %, then more if the junction blends need room), so that a
   short middle piece joins them; this keeps the junction continuous where
   a direct forward/reverse join would leave a velocity kink.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .. import validation as v
from ..exceptions import ParameterError, PlanningError
from ..kinematics import Arm, unwrap_theta1
from .geometry import StraightPiece
from .merge import CartesianPiece, JointCorrection, Piece
from .via import ViaPiece, ViaPointRun, via_point_run, via_step_time

# the via-point algorithm lives in .via; its names stay importable from here
__all__ = [
    "via_step_time",
    "ViaPointRun",
    "via_point_run",
    "ViaPiece",
    "LinePlan",
    "plan_line",
    "plan_segment",
]

#: Share of each joint's limit kept free on a middle piece for the junction blends.
_MIDDLE_MARGIN = 0.05
#: Largest accepted deviation of the via-point pieces from the line, as a share of rho.
_DEVIATION_SHARE = 0.01
#: Halvings of the via spacing tried before giving up.
_MAX_REFINE = 6


@dataclass(frozen=True, eq=False)
class LinePlan:
    """The planned pieces of one straight segment.

    Attributes
    ----------
    pieces : list of Piece
        ``forward``, ``middle``, ``reverse`` (a forward or reverse piece of
        zero length is left out).
    line_speed : float
        Speed of the middle piece ``v_L <= v_r`` [m/s].
    via_spacing : float
        Via spacing actually used [m].
    via_deviation : float
        Largest distance of the via-point pieces from the line ``P1 P2`` [m]
        (measured at 8 points per step).
    blend_deviation : float
        Bound on the end-effector displacement due to the junction blends [m].
    """

    pieces: list
    line_speed: float
    via_spacing: float
    via_deviation: float
    blend_deviation: float


def _profile(run, arm, p1, u):
    t = run.substeps()
    q, qd, _ = run.evaluate(t)
    x = arm.forward(q)
    xd = np.einsum("nij,nj->ni", arm.jacobian(q), qd)
    rel = x - p1
    s = rel @ u
    dev = np.linalg.norm(rel - s[:, None] * u, axis=1)
    return t, s, np.linalg.norm(xd, axis=1), dev


def _cut(run, prof, speed, arm):
    """Run cut at the first time its end-effector speed reaches ``speed`` (None if never)."""
    t, _, sp, _ = prof
    if sp[0] >= speed:
        return run.truncated(0.0)
    above = np.flatnonzero(sp >= speed)
    if above.size == 0:
        return None
    i = int(above[0])

    def f(tt):
        q, qd, _ = run.evaluate(np.array([tt]))
        return float(np.linalg.norm(arm.jacobian(q)[0] @ qd[0])) - speed

    tc = brentq(f, t[i - 1], t[i], xtol=1e-14, rtol=1e-14) if f(t[i]) > 0 else t[i]
    return run.truncated(tc)


def _meeting_speed(prof_f, prof_b):
    """Speed where the forward and reverse profiles (speed against position) cross."""
    _, s_f, v_f, _ = prof_f
    _, s_b, v_b, _ = prof_b
    order = np.argsort(s_b)
    s_b, v_b = s_b[order], v_b[order]
    lo, hi = max(s_f.min(), s_b.min()), min(s_f.max(), s_b.max())
    if not lo < hi:
        return None
    grid = np.unique(np.concatenate((s_f, s_b)))
    grid = grid[(grid >= lo) & (grid <= hi)]
    g = np.interp(grid, s_f, v_f) - np.interp(grid, s_b, v_b)
    cross = np.flatnonzero(g >= 0)
    if cross.size == 0 or g[0] > 0:
        return None
    i = int(cross[0])
    if i == 0:
        return float(np.interp(grid[0], s_f, v_f))
    w = g[i - 1] / (g[i - 1] - g[i])
    s_star = grid[i - 1] + w * (grid[i] - grid[i - 1])
    return float(np.interp(s_star, s_f, v_f))


@dataclass(frozen=True, eq=False)
class _Segment:
    """One straight segment to plan, with checked values (what :func:`plan_line` validates)."""

    label: str
    p1: np.ndarray
    p2: np.ndarray
    v1: float
    v2: float
    accel_max: np.ndarray
    arm: Arm
    elbow: str
    rated_speed: float
    tolerance: float
    via_spacing: float
    theta1_ref: float

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.p2 - self.p1))

    @property
    def direction(self) -> np.ndarray:
        return (self.p2 - self.p1) / self.length


@dataclass(frozen=True, eq=False)
class _Runs:
    """The forward and reverse via-point runs of a segment, and what they share.

    Fixed while :func:`_assemble` tries the candidate line speeds.
    """

    seg: _Segment
    fwd: ViaPointRun
    bwd: ViaPointRun
    prof_f: tuple
    prof_b: tuple
    #: max |d2q/ds2| per joint along the line [rad/m^2]
    curv: np.ndarray
    via_spacing: float
    via_deviation: float


def _middle_speed_cap(curv, accel_max, rated_speed) -> float:
    """Speed of a middle piece: ``v_r``, or less where the line's joint curvature needs it.

    The middle piece runs at one speed ``v_L`` along the whole line
    (eq. 15), so its joint accelerations are ``q''(s) v_L^2``; ``v_L`` is
    capped so that they use at most ``1 - _MIDDLE_MARGIN`` of each joint's
    limit (departure 2 in the module docstring).
    """
    with np.errstate(divide="ignore", over="ignore"):
        v_curv = float(np.min(np.sqrt((1 - _MIDDLE_MARGIN) * accel_max / curv)))
    return min(rated_speed, v_curv)


def plan_line(
    p1,
    p2,
    v1,
    v2,
    *,
    label: str,
    accel_max,
    link_lengths,
    elbow: str,
    rated_speed: float,
    tolerance: float,
    via_spacing: float,
    theta1_ref: float,
) -> LinePlan:
    """Plan a straight segment: forward, middle and reverse pieces (section 3.3).

    Parameters
    ----------
    p1, p2 : array_like, shape (3,)
        Start and end of the segment [m].
    v1, v2 : float
        End-effector speed at ``p1`` and ``p2`` [m/s], >= 0, along the
        segment (0 at the ends of the path, the corner speed at an arc).
    label : str
        Prefix of the piece labels, e.g. ``"line1"``.
    accel_max : array_like, shape (3,)
        Joint acceleration limits [rad/s^2].
    link_lengths : array_like, shape (3,)
        ``(L1, L2, L3)`` [m].
    elbow : {"up", "down"}
        IK branch.
    rated_speed : float
        ``v_r`` [m/s].
    tolerance : float
        ``rho`` [m]; the via-point pieces must stay within 1 % of it.
    via_spacing : float
        Initial via spacing [m]; halved (up to 6 times) until the
        deviation is small enough.
    theta1_ref : float
        ``theta1`` at ``p1`` is unwrapped to within pi of this [rad].

    Returns
    -------
    LinePlan

    Raises
    ------
    ParameterError
        For invalid arguments.
    PlanningError
        If the segment is too short to change speed from ``v1`` to ``v2``
        under the joint limits, or a corner speed exceeds what the line's
        joint curvature allows; the message names ``label``.

    Notes
    -----
    Eqs. (10)-(15) with the departures listed in the module docstring.
    Eq. (15) with its lost ``t`` (docs/chapter.md#lost): ``x(t) = P_F + v_L t u_m`` with
    ``u_m`` the unit vector from ``P_F`` to ``P_R`` (``P_F``, ``P_R`` lie
    within the via deviation of the line, so ``u_m`` is the line's
    direction to within that over the segment length).
    """
    p1 = v.finite_array("p1", p1, last_dim=3)
    p2 = v.finite_array("p2", p2, last_dim=3)
    length = float(np.linalg.norm(p2 - p1))
    if length <= 0:
        raise ParameterError(f"p1 and p2 must differ, got {p1.tolist()} twice")
    v1 = float(v1)
    v2 = float(v2)
    if not (math.isfinite(v1) and math.isfinite(v2) and v1 >= 0 and v2 >= 0):
        raise ParameterError(f"v1 and v2 must be finite and >= 0, got {v1!r}, {v2!r}")
    seg = _Segment(
        label,
        p1,
        p2,
        v1,
        v2,
        v.positive_vector("accel_max", accel_max),
        Arm.of(link_lengths),
        elbow,
        v.positive_scalar("rated_speed", rated_speed),
        v.positive_scalar("tolerance", tolerance),
        v.positive_scalar("via_spacing", via_spacing),
        float(theta1_ref),
    )
    return _plan(seg)


def plan_segment(problem, piece: StraightPiece, v1: float, v2: float, theta1_ref: float):
    """Plan one straight piece of a validated problem (what :func:`plan_line` does, unchecked).

    Parameters
    ----------
    problem : PlanningProblem
        The validated problem: arm, elbow, acceleration limits, ``v_r``,
        ``rho`` and via spacing.
    piece : StraightPiece
        The segment (its label and end points).
    v1, v2 : float
        End-effector speed at the start and end [m/s], >= 0.
    theta1_ref : float
        ``theta1`` at the start is unwrapped to within pi of this [rad].

    Returns
    -------
    LinePlan

    Raises
    ------
    PlanningError
        As :func:`plan_line`.
    """
    planner = problem.planner
    seg = _Segment(
        piece.label,
        piece.start,
        piece.end,
        float(v1),
        float(v2),
        problem.accel_max,
        problem.arm,
        problem.elbow,
        planner.rated_speed,
        planner.tolerance,
        planner.via_spacing,
        float(theta1_ref),
    )
    return _plan(seg)


def _plan(seg: _Segment) -> LinePlan:
    """Via-point runs from both ends, then the middle piece at the highest speed that fits."""
    label, p1, v1, v2 = seg.label, seg.p1, seg.v1, seg.v2
    amax, arm, rho = seg.accel_max, seg.arm, seg.tolerance
    length, u = seg.length, seg.direction
    h = seg.via_spacing
    for _ in range(_MAX_REFINE + 1):
        n = max(2, math.ceil(length / h))
        s = np.linspace(0.0, length, n + 1)
        xs = p1 + s[:, None] * u
        q_via = unwrap_theta1(arm.inverse(xs, seg.elbow).copy(), seg.theta1_ref)
        q_via[:, 0] = np.unwrap(q_via[:, 0])
        jac = arm.jacobian(q_via)
        q1 = np.linalg.solve(jac, np.broadcast_to(u, q_via.shape)[..., None])[..., 0]
        q2 = np.linalg.solve(jac, -arm.velocity_product(q_via, q1)[..., None])[..., 0]
        curv = np.max(np.abs(q2), axis=0)  # max |d2q/ds2| per joint [rad/m^2]
        v_cap = _middle_speed_cap(curv, amax, seg.rated_speed)
        if max(v1, v2) > v_cap:
            raise PlanningError(
                f"{label}: end speed {max(v1, v2):.6g} m/s exceeds the {v_cap:.6g} m/s the "
                "joint accelerations allow on this line"
            )
        fwd = ViaPointRun.plan(q_via, q1[0] * v1, amax, arm, v_cap)
        bwd = ViaPointRun.plan(q_via[::-1], -q1[-1] * v2, amax, arm, v_cap)
        prof_f = _profile(fwd, arm, p1, u)
        prof_b = _profile(bwd, arm, p1, u)
        via_dev = float(max(prof_f[3].max(), prof_b[3].max()))
        if via_dev <= _DEVIATION_SHARE * rho:
            break
        h /= 2.0
    else:
        raise PlanningError(
            f"{label}: the via-point pieces deviate {via_dev:.3g} m from the line even with "
            f"via spacing {h * 2:.3g} m (limit {_DEVIATION_SHARE * rho:.3g} m)"
        )

    runs = _Runs(seg, fwd, bwd, prof_f, prof_b, curv, h, via_dev)
    # v_cap first; then a little below the speed where forward and reverse meet (or below
    # v_cap when they do not meet but the junction blends did not fit)
    v_meet = _meeting_speed(prof_f, prof_b)
    v_top = v_cap if v_meet is None else min(v_meet, v_cap)
    candidates = [v_cap] + [
        max((1.0 - eps) * v_top, v1, v2) for eps in (0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7)
    ]
    for v_line in candidates:
        plan = _assemble(runs, v_line)
        if plan is not None:
            return plan
    raise PlanningError(
        f"{label}: segment of {length:.6g} m is too short to go from {v1:.6g} m/s to "
        f"{v2:.6g} m/s under the joint acceleration limits"
    )


def _assemble(runs: _Runs, v_line: float):
    """Cut the runs at ``v_line`` and join them by a middle piece; None if they do not fit."""
    seg, arm = runs.seg, runs.seg.arm
    f_cut = _cut(runs.fwd, runs.prof_f, v_line, arm) if seg.v1 < v_line else runs.fwd.truncated(0)
    b_cut = _cut(runs.bwd, runs.prof_b, v_line, arm) if seg.v2 < v_line else runs.bwd.truncated(0)
    if f_cut is None or b_cut is None:
        return None
    q_f, qd_f, _ = f_cut.evaluate(np.array([f_cut.duration]))
    q_r, qd_rb, _ = b_cut.evaluate(np.array([b_cut.duration]))
    q_f, qd_f, q_r, qd_r = q_f[0], qd_f[0], q_r[0], -qd_rb[0]
    x_f, x_r = arm.forward(np.array([q_f, q_r]))
    if (x_r - x_f) @ seg.direction <= 0:
        return None
    span = float(np.linalg.norm(x_r - x_f))
    u_m = (x_r - x_f) / span
    t_mid = span / v_line
    jac_f, jac_r = arm.jacobian(np.array([q_f, q_r]))
    e_f = qd_f - np.linalg.solve(jac_f, u_m * v_line)
    e_r = qd_r - np.linalg.solve(jac_r, u_m * v_line)
    # joint acceleration the middle piece leaves free for the junction blends
    budget = seg.accel_max - runs.curv * v_line**2
    if np.any(budget <= 0):
        return None
    corrections = []
    blend_dev = 0.0
    taus = []
    for e, at_end, jac in ((e_f, False, jac_f), (e_r, True, jac_r)):
        if not np.any(e):
            taus.append(0.0)
            continue
        tau = max(float(np.max(8.0 * np.abs(e) / budget)), 1e-6)
        taus.append(tau)
        corrections.append(JointCorrection(e, tau, at_end))
        blend_dev += float(np.linalg.norm(jac @ e)) * 4.0 * tau / 27.0
    if sum(taus) > t_mid:
        return None

    def motion(t, x0=x_f, vel=u_m * v_line):
        t = np.asarray(t, dtype=float)
        n = t.shape[0]
        return x0 + t[:, None] * vel, np.tile(vel, (n, 1)), np.zeros((n, 3))

    label = seg.label
    pieces: list[Piece] = []
    if f_cut.duration > 0:
        pieces.append(ViaPiece(f"{label}/forward", f_cut))
    pieces.append(
        CartesianPiece(f"{label}/middle", t_mid, motion, arm, seg.elbow, q_f[0], corrections)
    )
    if b_cut.duration > 0:
        pieces.append(ViaPiece(f"{label}/reverse", b_cut, reverse=True))
    return LinePlan(pieces, float(v_line), float(runs.via_spacing), runs.via_deviation, blend_dev)
