"""Straight segments of section 3.3: via-point forward/reverse pieces and the middle piece.

A straight segment ``P1 P2`` gets three pieces (Fig. 5):

* **forward** from ``P1``: joint-space steps between equidistant via
  points by eqs. (10)-(14), each as short as the joint acceleration limits
  allow (:mod:`~mk3s_control.planner.via`);
* **reverse**: the same algorithm run from ``P2`` backwards in time;
* **middle** from ``P_F`` to ``P_R`` in Cartesian space (eq. 15), mapped to
  joint space, at the fastest speed the joint limits allow along it, capped
  by ``v_r`` (:mod:`~mk3s_control.planner.topp`).

Departures from the chapter, and why
------------------------------------
1. *Step time (eq. 10-11).*  The printed eq. (10) is wrong for a negative
   step (docs/chapter.md#eq10), and eq. (12) forces every joint through its
   step in the common time, which can drive a non-limiting joint past its
   limit (for example a joint that must brake).  :func:`via_step_time`
   instead takes the smallest ``t > 0`` at which *every* joint's eq. (12)
   acceleration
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
2. *Middle-piece speed.*  Eq. (15) runs the middle piece at ``v_r``, but a
   Cartesian line needs joint accelerations ``q'(s) sddot + q''(s) sdot^2``
   (the joint path of a line is curved), which at ``v_r`` can exceed (5).
   The middle piece's speed instead follows ``s`` (time-optimal under (5)
   and ``v <= v_r``, :func:`~mk3s_control.planner.topp.plan_profile`): it
   runs at ``v_r`` where the joints allow and slows only where the joint
   path's curvature needs it.  Where the forward and reverse runs are cut
   follows from the same bound: the forward run is cut where its speed
   first reaches ``(1 - eps)`` of the largest speed from which the line's
   end speed ``v2`` can still be reached (a backward pass along the line),
   the reverse run where it reaches ``(1 - eps)`` of the largest speed
   reachable from the forward cut; ``eps = 1e-3`` first, larger if the
   middle piece does not fit.  On a short segment the runs are cut before
   ``v_r`` and the middle piece joins them below it.
3. *Junctions.*  The via-point pieces end with joint velocities that are
   tangent to the line only up to a small error (tens of micro-m/s at the
   end effector with 1 mm via spacing).  The middle piece starts at
   ``P_F``, the end effector's position at the end of the forward piece,
   and ends at ``P_R``; a :class:`~mk3s_control.planner.merge.JointCorrection`
   in the first and last milliseconds of the middle piece takes up the
   velocity mismatch.  The middle piece is planned with 10 % of each
   joint's limit kept free over the stretches the blends occupy, and the
   blend uses at most half of that.  Position and velocity are then
   continuous at every junction.
4. *Speed margin.*  Lines are planned at ``v_r (1 - 1e-5)``: the junction
   blends change the speed to second order in the mismatch they remove.
5. *Via pieces that leave the tube: the time-optimal fallback.*  The chapter
   keeps the via-point pieces on the line by their spacing alone.  Their
   deviation is measured on what the cuts keep (8 points per step), and
   the spacing is halved (up to 6 times) while it is over 1 % of ``rho``
   and each halving at least halves it (the discretisation error falls
   with the square of the spacing).  Where halving stops helping, the via
   algorithm itself is off the line: it takes each step as fast as the
   limits allow and never looks ahead, so a run that comes too fast to a
   joint that must turn back overshoots it (tens of mm on a line whose
   joint path turns back near its end; such a run goes past the speed at
   which it would have been cut anyway, which is why only the kept part
   is measured).  Then each run is also cut at its last measured point
   within the 1 % before it first leaves it, and the middle piece covers
   the rest of the line: the same time-optimal pass in Cartesian arc
   length (:func:`~mk3s_control.planner.topp.plan_profile`, on a grid 4
   times finer), which holds (5)-(7) by construction.  A run left out
   entirely makes the middle piece start at ``P1`` (end at ``P2``) with
   the line's end speed.  :attr:`LinePlan.fallback` names the runs cut so,
   :attr:`~mk3s_control.planner.proposed.ProposedPlan.fallbacks` the
   plan's, and ``metrics.json`` counts them (``plan.via_fallbacks``).
   Nothing is refused for the deviation any more; with the chapter's
   settings and path no run is cut so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError, PlanningError
from mk3s_control.models.kinematics import Arm, unwrap_theta1
from mk3s_control.planner.geometry import StraightPiece
from mk3s_control.planner.limits import AccelLimits
from mk3s_control.planner.merge import CartesianPiece, JointCorrection, Piece
from mk3s_control.planner.topp import (
    SpeedProfile,
    backward_pass,
    forward_pass,
    grid,
    interval_constraints,
    interval_limits,
    plan_profile,
)
from mk3s_control.planner.via import ViaPiece, ViaPointRun, via_point_run, via_step_time

if TYPE_CHECKING:
    from mk3s_control.planner.problem import PlanningProblem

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


#: Largest accepted deviation of the via-point pieces from the line, as a share of rho.
_DEVIATION_SHARE = 0.01
#: Halvings of the via spacing tried before the time-optimal fallback.
_MAX_REFINE = 6
#: A halving must shrink the via pieces' deviation below this share of the last to go on.
_REFINE_GAIN = 0.5
#: Grid of the middle piece's speed profile, and of the bounds that place the cuts [m].
_GRID = 1e-3
#: The middle piece's grid where it replaces via pieces (departure 5): a long stretch at
#: the limits, where the grid's first-order excess in time would show [m].
_FALLBACK_GRID = 2.5e-4
_BOUND_GRID = 4e-3
#: Share of each joint's limit kept free for the junction blends where they act.
_BLEND_SHARE = 0.1
#: Lines are planned at v_r (1 - SPEED_MARGIN) (departure 4).
SPEED_MARGIN = 1e-5
#: Cuts at (1 - eps) of the bound, eps tried in turn (departure 2).
_CUT_SHARES = (1e-3, 5e-3, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7)
#: Points of the vectorised search for a cut inside the via step that crosses the bound.
_CUT_POINTS = 64


@dataclass(frozen=True, eq=False)
class LinePlan:
    """The planned pieces of one straight segment.

    Attributes
    ----------
    pieces : list of Piece
        ``forward``, ``middle``, ``reverse`` (a forward or reverse piece of
        zero length is left out).
    line_speed : float
        Largest speed of the middle piece, ``<= v_r`` [m/s].
    via_spacing : float
        Via spacing actually used [m].
    via_deviation : float
        Largest distance of the via-point pieces (as cut) from the line
        ``P1 P2`` [m] (measured at 8 points per step), ``<= 0.01 rho``.
    blend_deviation : float
        Bound on the end-effector displacement due to the junction blends [m].
    middle_profile : SpeedProfile
        The middle piece's speed along its chord ``P_F P_R``.
    fallback : tuple of str
        The runs, ``"forward"`` and/or ``"reverse"``, cut where they would
        have left the tube, the middle piece planned in their place
        (departure 5); empty when the via pieces stay on the line.
    """

    pieces: list
    line_speed: float
    via_spacing: float
    via_deviation: float
    blend_deviation: float
    middle_profile: SpeedProfile
    fallback: tuple = ()


@dataclass(frozen=True, eq=False)
class _Segment:
    """One straight segment to plan, with checked values (what :func:`plan_line` validates)."""

    label: str
    p1: np.ndarray
    p2: np.ndarray
    v1: float
    v2: float
    limits: AccelLimits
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

    def joint_path(self, start, end, theta1_ref):
        """``s -> (q, q', q'')`` along the chord ``start -> end`` [rad, rad/m, rad/m^2]."""
        line = StraightPiece("", start, end)
        arm, elbow = self.arm, self.elbow

        def path(s):
            return arm.joint_motion(*line.points(np.asarray(s, dtype=float)), elbow, theta1_ref)

        return path


def plan_line(
    p1: ArrayLike,
    p2: ArrayLike,
    v1: float,
    v2: float,
    *,
    label: str,
    accel_max: ArrayLike,
    link_lengths: ArrayLike,
    elbow: str,
    rated_speed: float,
    tolerance: float,
    via_spacing: float,
    theta1_ref: float,
    limits: AccelLimits | None = None,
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
        Joint acceleration limits of constraint (5) [rad/s^2].
    link_lengths : array_like, shape (3,)
        ``(L1, L2, L3)`` [m].
    elbow : {"up", "down"}
        IK branch.
    rated_speed : float
        ``v_r`` [m/s].
    tolerance : float
        ``rho`` [m]; the via-point pieces must stay within 1 % of it.
    via_spacing : float
        Initial via spacing [m]; halved (up to 6 times) while the via
        pieces deviate more and halving helps; where it does not, the
        middle piece takes over before they leave the tube (departure 5).
    theta1_ref : float
        ``theta1`` at ``p1`` is unwrapped to within pi of this [rad].
    limits : AccelLimits, optional
        The limits to plan to, derated from ``accel_max``; default
        constraint (5) itself.

    Returns
    -------
    LinePlan

    Raises
    ------
    ParameterError
        For invalid arguments.
    PlanningError
        If the segment is too short to change speed from ``v1`` to ``v2``
        under the joint limits; the message names ``label`` and the
        segment's end points.

    Notes
    -----
    Eqs. (10)-(15) with the departures listed in the module docstring.
    Eq. (15) with its lost ``t`` restored (docs/chapter.md#lost):
    ``x(t) = P_F + s(t) u_m`` with
    ``u_m`` the unit vector from ``P_F`` to ``P_R`` (``P_F``, ``P_R`` lie
    within the via deviation of the line) and ``s(t)`` the middle piece's
    speed profile.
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
    amax = v.positive_vector("accel_max", accel_max)
    if limits is None:
        limits = AccelLimits.of(amax)
    elif not isinstance(limits, AccelLimits):
        raise ParameterError(f"limits must be an AccelLimits, got {type(limits).__name__}")
    elif not np.allclose(limits.accel_max, amax, rtol=1e-12, atol=0):
        raise ParameterError("limits.accel_max must equal accel_max")
    seg = _Segment(
        label,
        p1,
        p2,
        v1,
        v2,
        limits,
        Arm.of(link_lengths),
        elbow,
        v.positive_scalar("rated_speed", rated_speed),
        v.positive_scalar("tolerance", tolerance),
        v.positive_scalar("via_spacing", via_spacing),
        float(theta1_ref),
    )
    return _plan(seg)


def plan_segment(
    problem: PlanningProblem, piece: StraightPiece, v1: float, v2: float, theta1_ref: float
) -> LinePlan:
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
        cast(AccelLimits, problem.limits),  # never None after PlanningProblem's __post_init__
        problem.arm,
        problem.elbow,
        planner.rated_speed,
        planner.tolerance,
        planner.via_spacing,
        float(theta1_ref),
    )
    return _plan(seg)


@dataclass(frozen=True, eq=False)
class _Runs:
    """The forward and reverse via-point runs of a segment and their speed profiles."""

    fwd: ViaPointRun
    bwd: ViaPointRun
    prof_f: tuple
    prof_b: tuple
    via_spacing: float


def _profile(run, arm, p1, u):
    """Return times, arc length along ``u``, speed and deviation of a run, 8 points a step."""
    t = run.substeps()
    q, qd, _ = run.evaluate(t)
    x = arm.forward(q)
    rel = x - p1
    s = rel @ u
    off = rel - s[:, None] * u
    dev = np.sqrt(np.einsum("ij,ij->i", off, off))
    return t, s, arm.speed(q, qd), dev


def _via_runs(seg: _Segment, v_line: float, h: float) -> _Runs:
    """Forward and reverse runs at via spacing ``h`` [m], with their profiles (not yet cut)."""
    arm, u, length = seg.arm, seg.direction, seg.length
    n = max(2, math.ceil(length / h))
    s = np.linspace(0.0, length, n + 1)
    x_via = seg.p1 + s[:, None] * u
    q_via = unwrap_theta1(arm.inverse(x_via, seg.elbow).copy(), seg.theta1_ref)
    q_via[:, 0] = np.unwrap(q_via[:, 0])
    jac = arm.jacobian(q_via[[0, -1]])
    q1 = np.linalg.solve(jac, np.broadcast_to(u, (2, 3))[..., None])[..., 0]
    fwd = ViaPointRun.plan(q_via, q1[0] * seg.v1, seg.limits, arm, v_line)
    bwd = ViaPointRun.plan(q_via[::-1], -q1[1] * seg.v2, seg.limits, arm, v_line)
    prof_f = _profile(fwd, arm, seg.p1, u)
    prof_b = _profile(bwd, arm, seg.p1, u)
    return _Runs(fwd, bwd, prof_f, prof_b, h)


def _bound(qp, qpp, s, limits, cap2, x_start, forward):
    """Largest ``sdot^2`` on grid ``s``: backward from ``x_start`` at the end, or forward from it.

    For the cuts only (departure 2); ``qp``, ``qpp`` are the line's joint path
    on ``s``.  A speed-dependent limit is taken at the speed cap, which the
    bound does not exceed (conservative: the cut may come a little early,
    and the middle piece, planned exactly, takes over from there).
    """
    ds = np.diff(s)
    with np.errstate(divide="ignore"):
        joint_cap = np.min((limits.max_joint_speed / np.abs(qp)) ** 2, axis=1)
    cap = np.minimum(cap2, joint_cap)

    def run(lim):
        beta, w, xcap = interval_constraints(qp, qpp, ds, lim)
        if not forward:
            return backward_pass(beta, w, xcap, ds, cap, x_start)
        k = backward_pass(beta, w, xcap, ds, cap, cap[-1])
        return forward_pass(beta, w, ds, k, x_start)[0]

    # a speed-dependent limit at the cap's speeds: a bound for the cuts only, one pass
    return run(interval_limits(limits, qp, cap))


def _cut(run, prof, cap_fn, seg: _Segment, limit):
    """Cut a run where its speed first reaches ``cap_fn(s)``, or before it leaves the tube.

    Returns ``(run, left)``, ``left`` True where the run was cut because its
    measured deviation first exceeds ``limit`` [m] (None: not checked) before
    its speed reaches the cap; None if neither happens.
    """
    t, s, sp, dev = prof
    t_tube = math.inf
    if limit is not None:
        out = np.flatnonzero(dev > limit)
        if out.size:
            t_tube = float(t[max(int(out[0]) - 1, 0)])
    g = sp - cap_fn(s)
    above = np.flatnonzero(g >= 0)
    if above.size == 0 or t[above[0]] > t_tube:
        return None if math.isinf(t_tube) else (run.truncated(t_tube), True)
    i = int(above[0])
    if i == 0:
        return run.truncated(0.0), False
    # the last of 64 points of the crossing sub-step still below the cap
    tt = np.linspace(t[i - 1], t[i], _CUT_POINTS + 1)
    q, qd, _ = run.evaluate(tt)
    speed = seg.arm.speed(q, qd)
    below = np.flatnonzero(speed < cap_fn((seg.arm.forward(q) - seg.p1) @ seg.direction))
    return run.truncated(tt[below[-1]] if below.size else t[i - 1]), False


def _kept_deviation(run, prof) -> float:
    """Largest measured deviation of the part of a run that a cut kept [m]."""
    t, _, _, dev = prof
    return float(dev[t <= run.duration].max())


def _end_state(run, reverse):
    q, qd, _ = run.evaluate(np.array([run.duration]))
    return q[0], (-qd[0] if reverse else qd[0])


def _plan(seg: _Segment) -> LinePlan:
    """Via-point runs from both ends, cut where the fastest middle piece can join them.

    The via spacing is halved while the kept via pieces leave the tube and
    halving helps (it shrinks their deviation by at least half); where it
    stops helping, each run is cut before it leaves the tube and the middle
    piece takes over from there (the time-optimal fallback, departure 5).
    """
    v_line = seg.rated_speed * (1.0 - SPEED_MARGIN)
    limit = _DEVIATION_SHARE * seg.tolerance
    length = seg.length
    sb = grid(length, _BOUND_GRID)
    # the line's joint path on the bounds' grid, evaluated once for both bounds
    bounds = (sb, *seg.joint_path(seg.p1, seg.p2, seg.theta1_ref)(sb)[1:])
    b = _bound(bounds[1], bounds[2], sb, seg.limits, v_line**2, seg.v2**2, forward=False)
    h, previous = seg.via_spacing, math.inf
    for n in range(_MAX_REFINE + 1):
        runs = _via_runs(seg, v_line, h)
        plan = _fit(seg, runs, v_line, bounds, b, None)
        if plan is not None:
            dev = plan.via_deviation
        else:  # no cut fits: refine if the runs are off the line, else the line is too short
            dev = float(max(runs.prof_f[3].max(), runs.prof_b[3].max()))
        if dev <= limit:
            break
        if dev > _REFINE_GAIN * previous or n == _MAX_REFINE:
            plan = _fit(seg, runs, v_line, bounds, b, limit)  # the fallback
            break
        previous, h = dev, h / 2.0
    if plan is None:
        raise PlanningError(
            f"{seg.label} from {seg.p1.tolist()} to {seg.p2.tolist()}: {length:.6g} m is too "
            f"short to go from {seg.v1:.6g} m/s to {seg.v2:.6g} m/s under the joint "
            "acceleration limits"
        )
    return plan


def _fit(seg: _Segment, runs: _Runs, v_line, bounds, b, limit):
    """Return the plan of the first cut share whose middle piece fits, or None."""
    for eps in _CUT_SHARES:
        plan = _assemble(seg, runs, v_line, bounds, b, 1.0 - eps, limit)
        if plan is not None:
            return plan
    return None


def _assemble(seg: _Segment, runs: _Runs, v_line, bounds, b, shrink, limit):
    """Cut the runs at ``shrink`` of their bounds and join them by a middle piece, or None.

    With ``limit`` [m] a run is also cut before its deviation exceeds it.
    """
    arm, u = seg.arm, seg.direction
    sb, qp_b, qpp_b = bounds

    def cap_f(sq):
        return np.minimum(v_line, shrink * np.sqrt(np.maximum(np.interp(sq, sb, b), 0.0)))

    if seg.v1 < v_line:
        cut = _cut(runs.fwd, runs.prof_f, cap_f, seg, limit)
        if cut is None:
            return None
        f_cut, f_left = cut
    else:
        f_cut, f_left = runs.fwd.truncated(0), False
    q_f, qd_f = _end_state(f_cut, False)
    x_f = arm.forward(q_f)
    s_f = float((x_f - seg.p1) @ u)
    v_f = float(np.linalg.norm(arm.velocity(q_f, qd_f)))
    if s_f >= seg.length - 1e-9:
        return None
    # the largest speed reachable from the forward cut, for the reverse cut: on the bounds'
    # grid from the cut on (the joint path at the cut interpolated: the bound only places
    # the cut, and the middle piece is planned on the exact path)
    keep = sb > s_f + 0.1 * (sb[1] - sb[0])
    keep[-1] = True  # the line's end, beyond the cut (checked above)
    sr = np.concatenate([[s_f], sb[keep]])
    at_cut = [[np.interp(s_f, sb, col) for col in arr.T] for arr in (qp_b, qpp_b)]
    qp_r = np.vstack([at_cut[0], qp_b[keep]])
    qpp_r = np.vstack([at_cut[1], qpp_b[keep]])
    fr = _bound(qp_r, qpp_r, sr, seg.limits, v_line**2, v_f**2, forward=True)

    def cap_r(sq):
        reach = np.sqrt(np.maximum(np.interp(sq, sr, fr, left=0.0), 0.0))
        return np.minimum(v_line, shrink * reach)

    if seg.v2 < v_line:
        cut = _cut(runs.bwd, runs.prof_b, cap_r, seg, limit)
        if cut is None:
            return None
        b_cut, b_left = cut
    else:
        b_cut, b_left = runs.bwd.truncated(0), False
    q_r, qd_r = _end_state(b_cut, True)
    x_r = arm.forward(q_r)
    if (x_r - x_f) @ u <= 1e-9:
        return None
    v_r = float(np.linalg.norm(arm.velocity(q_r, qd_r)))
    left = tuple(end for end, flag in (("forward", f_left), ("reverse", b_left)) if flag)
    spacing = _FALLBACK_GRID if left else _GRID
    middle = _middle(seg, x_f, x_r, q_f, qd_f, q_r, qd_r, v_f, v_r, v_line, spacing)
    if middle is None:
        return None
    piece, profile, blend_dev = middle
    pieces: list[Piece] = []
    if f_cut.duration > 0:
        pieces.append(ViaPiece(f"{seg.label}/forward", f_cut))
    pieces.append(piece)
    if b_cut.duration > 0:
        pieces.append(ViaPiece(f"{seg.label}/reverse", b_cut, reverse=True))
    return LinePlan(
        pieces,
        float(profile.speed.max()),
        float(runs.via_spacing),
        max(_kept_deviation(f_cut, runs.prof_f), _kept_deviation(b_cut, runs.prof_b)),
        blend_dev,
        profile,
        left,
    )


def _middle(seg, x_f, x_r, q_f, qd_f, q_r, qd_r, v_f, v_r, v_line, spacing):
    """Plan the middle piece from ``(x_f, v_f)`` to ``(x_r, v_r)`` and its blends (or None)."""
    arm = seg.arm
    span = float(np.linalg.norm(x_r - x_f))
    u_m = (x_r - x_f) / span
    jac_f, jac_r = arm.jacobian(np.array([q_f, q_r]))
    e_f = qd_f - np.linalg.solve(jac_f, u_m * v_f)
    e_r = qd_r - np.linalg.solve(jac_r, u_m * v_r)
    # the blends use at most half of the share of the limit kept free where they act
    free = _BLEND_SHARE * seg.limits.static
    tau_f = max(float(np.max(8.0 * np.abs(e_f) / free)), 1e-6)
    tau_r = max(float(np.max(8.0 * np.abs(e_r) / free)), 1e-6)
    s = grid(span, spacing)
    h = span / (s.size - 1)
    mid = 0.5 * (s[:-1] + s[1:])
    reach_f = 1.5 * max(v_f, 1e-3) * tau_f + 2 * h
    reach_r = 1.5 * max(v_r, 1e-3) * tau_r + 2 * h
    window = (mid < reach_f) | (mid > span - reach_r)
    reserve = np.where(window[:, None], free, 0.0)
    path = seg.joint_path(x_f, x_r, float(q_f[0]))
    cap = np.full(s.size, v_line**2)
    profile, k0 = plan_profile(path, s, seg.limits, cap, v_f**2, v_r**2, reserve)
    if k0 < v_f**2 * (1 - 1e-12) or abs(profile.speed[-1] - v_r) > 1e-9 * max(v_r, 1e-3):
        return None
    t_mid = profile.duration
    # the windows must cover the blends in time
    s_tf = profile.at(np.array([min(tau_f, t_mid)]))[0][0]
    s_tr = profile.at(np.array([max(t_mid - tau_r, 0.0)]))[0][0]
    if tau_f + tau_r > t_mid or s_tf > reach_f - h or span - s_tr > reach_r - h:
        return None
    corrections = [JointCorrection(e_f, tau_f, False), JointCorrection(e_r, tau_r, True)]
    blend_dev = sum(
        float(np.linalg.norm(jac @ e)) * 4.0 * tau / 27.0
        for jac, e, tau in ((jac_f, e_f, tau_f), (jac_r, e_r, tau_r))
    )
    chord = StraightPiece(f"{seg.label}/middle", x_f, x_r)
    piece = CartesianPiece(
        chord.label, t_mid, profile.motion(chord), arm, seg.elbow, float(q_f[0]), corrections
    )
    return piece, profile, blend_dev
