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
from ..kinematics import forward_kinematics, inverse_kinematics, jacobian
from ._joint import unwrap_to, velocity_product
from .merge import CartesianPiece, JointCorrection, Piece

__all__ = [
    "via_step_time",
    "ViaPointRun",
    "via_point_run",
    "ViaPiece",
    "LinePlan",
    "plan_line",
]

#: Share of each joint's limit kept free on a middle piece for the junction blends.
_MIDDLE_MARGIN = 0.05
#: Largest accepted deviation of the via-point pieces from the line, as a share of rho.
_DEVIATION_SHARE = 0.01
#: Halvings of the via spacing tried before giving up.
_MAX_REFINE = 6
#: Sub-samples per via step for the speed profile and the deviation.
_SUBSTEPS = 8
#: Relative slack on the joint acceleration limit allowed for rounding in eq. (12).
_ACCEL_ROUNDING = 1e-12


def _roots(a, b, c):
    """Real roots ``r1 <= r2`` of ``a t^2 + b t + c`` (``a > 0``), or None."""
    disc = b * b - 4.0 * a * c
    if disc <= 0.0:
        return None
    sq = math.sqrt(disc)
    qq = -0.5 * (b + math.copysign(sq, b))
    r1 = qq / a
    r2 = c / qq if qq != 0.0 else -r1
    return (r1, r2) if r1 <= r2 else (r2, r1)


def via_step_time(dq, qd, accel_max) -> float:
    """Shortest time for one via step in which no joint exceeds its limit.

    Parameters
    ----------
    dq : array_like, shape (3,)
        Joint step ``theta(k+1) - theta(k)`` [rad], not all zero.
    qd : array_like, shape (3,)
        Joint velocities at via point ``k`` [rad/s].
    accel_max : array_like, shape (3,)
        Limits ``thetadd_j^max`` [rad/s^2], > 0.

    Returns
    -------
    float
        The smallest ``t > 0`` with ``|2 (dq_j - qd_j t) / t^2| <= accel_max_j``
        for every joint [s].

    Raises
    ------
    ParameterError
        For bad shapes, non-finite values, non-positive limits or an
        all-zero step.

    Notes
    -----
    Replaces eq. (10)-(11) (see the module docstring).  For a joint with
    ``dq > 0``, ``qd >= 0`` and no braking the result for that joint alone
    is eq. (10), ``(sqrt(qd^2 + 2 a dq) - qd) / a``; for ``dq < 0`` it is
    the corrected ``(sqrt(qd^2 - 2 a dq) + qd) / a``.
    """
    dq = v.finite_array("dq", dq)
    qd = v.finite_array("qd", qd)
    if dq.shape != (3,) or qd.shape != (3,):
        raise ParameterError(f"dq and qd must have shape (3,), got {dq.shape} and {qd.shape}")
    amax = v.positive_vector("accel_max", accel_max)
    if not np.any(dq):
        raise ParameterError("dq must not be all zero")
    return _step_time(dq.tolist(), qd.tolist(), amax.tolist())


def _step_time(dq, qd, amax) -> float:
    intervals = []
    for d, w, a in zip(dq, qd, amax, strict=True):
        for b, c in ((2.0 * w, -2.0 * d), (-2.0 * w, 2.0 * d)):
            r = _roots(a, b, c)
            if r is not None and r[1] > 0.0:
                intervals.append((max(r[0], 0.0), r[1]))
    intervals.sort()
    t = 0.0
    for lo, hi in intervals:
        if lo <= t:
            t = max(t, hi)
        else:
            break
    return t


@dataclass(frozen=True, eq=False)
class ViaPointRun:
    """Joint motion through via points by eqs. (12)-(14), possibly cut short.

    Attributes
    ----------
    starts : ndarray, shape (m,)
        Start time of each step [s], ``starts[0] = 0``.
    q, qd, qdd : ndarray, shape (m, 3)
        Joint position [rad] and velocity [rad/s] at the start of each step
        and its constant acceleration [rad/s^2] (eq. 12).
    duration : float
        End of the run [s] (at or before the end of the last step).
    step_durations : ndarray, shape (m,)
        Full length of each step [s] (the last may be cut by ``duration``).
    reached : bool
        Whether the run stopped because the speed reached ``stop_speed``.
    """

    starts: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    duration: float
    step_durations: np.ndarray
    reached: bool

    def evaluate(self, t):
        """Return ``(q, qd, qdd)`` at times ``t`` (shape (n,)) by eqs. (13), (14)."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, self.starts.size - 1)
        dt = (t - self.starts[k])[:, None]
        q = self.q[k] + self.qd[k] * dt + 0.5 * self.qdd[k] * dt * dt
        return q, self.qd[k] + self.qdd[k] * dt, self.qdd[k].copy()

    def substeps(self, n=_SUBSTEPS) -> np.ndarray:
        """Return times [s] with ``n`` points per step, ``0`` and ``duration`` included."""
        ends = self.starts + self.step_durations
        frac = np.linspace(0.0, 1.0, n + 1)[:-1]
        t = (self.starts[:, None] + frac[None, :] * self.step_durations[:, None]).ravel()
        t = np.concatenate((t, ends[-1:]))
        return np.unique(np.clip(t, 0.0, self.duration))

    def truncated(self, duration) -> ViaPointRun:
        """Return the run cut at ``duration`` [s] (``0 <= duration <= self.duration``)."""
        duration = float(min(max(duration, 0.0), self.duration))
        m = max(1, int(np.searchsorted(self.starts, duration, side="left")))
        return ViaPointRun(
            self.starts[:m],
            self.q[:m],
            self.qd[:m],
            self.qdd[:m],
            duration,
            self.step_durations[:m],
            self.reached,
        )


def via_point_run(q_via, qd0, accel_max, link_lengths, stop_speed=math.inf) -> ViaPointRun:
    """Run the via-point algorithm of section 3.3.1 from the first via point.

    Parameters
    ----------
    q_via : array_like, shape (m + 1, 3)
        Joint positions of the via points [rad], in the order travelled.
    qd0 : array_like, shape (3,)
        Joint velocity at the first via point [rad/s].
    accel_max : array_like, shape (3,)
        Joint acceleration limits [rad/s^2].
    link_lengths : array_like, shape (3,)
        ``(L1, L2, L3)`` [m], for the end-effector speed (eq. 2).
    stop_speed : float, default inf
        Stop after the first step that ends with end-effector speed
        ``>= stop_speed`` [m/s] (the rated speed, b1 in Fig. 3).

    Returns
    -------
    ViaPointRun
        All steps taken; ``reached`` tells whether ``stop_speed`` was
        reached before the last via point.

    Raises
    ------
    ParameterError
        For bad shapes or values.
    PlanningError
        If rounding made a joint exceed its limit by more than 1e-12
        (relative); this would be a defect.

    Notes
    -----
    Per step ``k``: ``t(k)`` by :func:`via_step_time` (eq. 10-11 corrected),
    ``thetadd_j(k) = 2 (dtheta_j(k) - thetad_j(k) t) / t^2`` (eq. 12),
    ``thetad_j(k+1) = thetad_j(k) + thetadd_j(k) t`` (eq. 13),
    and the position of eq. (14) reaches ``theta_j(k+1)`` exactly.
    """
    q_via = v.finite_array("q_via", q_via, last_dim=3)
    if q_via.ndim != 2 or q_via.shape[0] < 2:
        raise ParameterError(f"q_via must have shape (m + 1, 3) with m >= 1, got {q_via.shape}")
    qd0 = v.finite_array("qd0", qd0, last_dim=3)
    amax = v.positive_vector("accel_max", accel_max)
    stop = v.positive_scalar("stop_speed", stop_speed, allow_inf=True)
    jac = jacobian(q_via, link_lengths)
    steps_q, steps_qd, steps_qdd, durs = [], [], [], []
    w = np.array(qd0, dtype=float)
    amax_l = amax.tolist()
    reached = False
    for k in range(q_via.shape[0] - 1):
        dq = q_via[k + 1] - q_via[k]
        t = _step_time(dq.tolist(), w.tolist(), amax_l)
        acc = 2.0 * (dq - w * t) / (t * t)
        if np.any(np.abs(acc) > amax * (1.0 + _ACCEL_ROUNDING)):
            raise PlanningError(
                f"via step {k}: eq. (12) acceleration {acc.tolist()} over the limit"
            )
        steps_q.append(q_via[k])
        steps_qd.append(w)
        steps_qdd.append(acc)
        durs.append(t)
        w = w + acc * t
        if np.linalg.norm(jac[k + 1] @ w) >= stop:
            reached = True
            break
    durs = np.array(durs)
    starts = np.concatenate(([0.0], np.cumsum(durs)[:-1]))
    return ViaPointRun(
        starts,
        np.array(steps_q),
        np.array(steps_qd),
        np.array(steps_qdd),
        float(starts[-1] + durs[-1]),
        durs,
        reached,
    )


class ViaPiece(Piece):
    """A via-point run as a trajectory piece, forwards or time-reversed.

    Parameters
    ----------
    label : str
        Piece label.
    run : ViaPointRun
        The run.
    reverse : bool, default False
        Play the run backwards (the reverse piece is planned from ``P2``
        towards ``P1`` and played from ``P_R`` to ``P2``).
    """

    def __init__(self, label: str, run: ViaPointRun, reverse: bool = False):
        self.label = label
        self.run = run
        self.reverse = bool(reverse)
        self.duration = run.duration

    def evaluate(self, t):  # noqa: D102 (documented in Piece)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if not self.reverse:
            return self.run.evaluate(t)
        q, qd, qdd = self.run.evaluate(self.duration - t)
        return q, -qd, qdd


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


def _profile(run, link_lengths, p1, u):
    t = run.substeps()
    q, qd, _ = run.evaluate(t)
    x = forward_kinematics(q, link_lengths)
    xd = np.einsum("nij,nj->ni", jacobian(q, link_lengths), qd)
    rel = x - p1
    s = rel @ u
    dev = np.linalg.norm(rel - s[:, None] * u, axis=1)
    return t, s, np.linalg.norm(xd, axis=1), dev


def _cut(run, prof, speed, link_lengths):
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
        return float(np.linalg.norm(jacobian(q, link_lengths)[0] @ qd[0])) - speed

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
    amax = v.positive_vector("accel_max", accel_max)
    lengths = tuple(v.positive_vector("link_lengths", link_lengths))
    v_r = v.positive_scalar("rated_speed", rated_speed)
    rho = v.positive_scalar("tolerance", tolerance)
    h = v.positive_scalar("via_spacing", via_spacing)
    u = (p2 - p1) / length

    for _ in range(_MAX_REFINE + 1):
        n = max(2, math.ceil(length / h))
        s = np.linspace(0.0, length, n + 1)
        xs = p1 + s[:, None] * u
        q_via = inverse_kinematics(xs, lengths, elbow=elbow, on_singular="ignore")
        q_via = unwrap_to(q_via.copy(), theta1_ref)
        q_via[:, 0] = np.unwrap(q_via[:, 0])
        jac = jacobian(q_via, lengths)
        q1 = np.linalg.solve(jac, np.broadcast_to(u, q_via.shape)[..., None])[..., 0]
        q2 = np.linalg.solve(jac, -velocity_product(q_via, q1, lengths)[..., None])[..., 0]
        curv = np.max(np.abs(q2), axis=0)  # max |d2q/ds2| per joint [rad/m^2]
        with np.errstate(divide="ignore", over="ignore"):
            v_curv = float(np.min(np.sqrt((1 - _MIDDLE_MARGIN) * amax / curv)))
        v_cap = min(v_r, v_curv)
        if max(v1, v2) > v_cap:
            raise PlanningError(
                f"{label}: end speed {max(v1, v2):.6g} m/s exceeds the {v_cap:.6g} m/s the "
                "joint accelerations allow on this line"
            )
        fwd = via_point_run(q_via, q1[0] * v1, amax, lengths, v_cap)
        bwd = via_point_run(q_via[::-1], -q1[-1] * v2, amax, lengths, v_cap)
        prof_f = _profile(fwd, lengths, p1, u)
        prof_b = _profile(bwd, lengths, p1, u)
        via_dev = float(max(prof_f[3].max(), prof_b[3].max()))
        if via_dev <= _DEVIATION_SHARE * rho:
            break
        h /= 2.0
    else:
        raise PlanningError(
            f"{label}: the via-point pieces deviate {via_dev:.3g} m from the line even with "
            f"via spacing {h * 2:.3g} m (limit {_DEVIATION_SHARE * rho:.3g} m)"
        )

    # v_cap first; then a little below the speed where forward and reverse meet (or below
    # v_cap when they do not meet but the junction blends did not fit)
    v_meet = _meeting_speed(prof_f, prof_b)
    v_top = v_cap if v_meet is None else min(v_meet, v_cap)
    candidates = [v_cap] + [
        max((1.0 - eps) * v_top, v1, v2) for eps in (0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7)
    ]
    for v_line in candidates:
        plan = _assemble(
            fwd,
            bwd,
            prof_f,
            prof_b,
            v_line,
            v1,
            v2,
            amax,
            curv,
            lengths,
            elbow,
            p1,
            u,
            label,
            h,
            via_dev,
        )
        if plan is not None:
            return plan
    raise PlanningError(
        f"{label}: segment of {length:.6g} m is too short to go from {v1:.6g} m/s to "
        f"{v2:.6g} m/s under the joint acceleration limits"
    )


def _assemble(
    fwd, bwd, prof_f, prof_b, v_line, v1, v2, amax, curv, lengths, elbow, p1, u, label, h, via_dev
):
    """Cut the runs at ``v_line`` and join them by a middle piece; None if they do not fit."""
    f_cut = _cut(fwd, prof_f, v_line, lengths) if v1 < v_line else fwd.truncated(0.0)
    b_cut = _cut(bwd, prof_b, v_line, lengths) if v2 < v_line else bwd.truncated(0.0)
    if f_cut is None or b_cut is None:
        return None
    q_f, qd_f, _ = f_cut.evaluate(np.array([f_cut.duration]))
    q_r, qd_rb, _ = b_cut.evaluate(np.array([b_cut.duration]))
    q_f, qd_f, q_r, qd_r = q_f[0], qd_f[0], q_r[0], -qd_rb[0]
    x_f, x_r = forward_kinematics(np.array([q_f, q_r]), lengths)
    if (x_r - x_f) @ u <= 0:
        return None
    span = float(np.linalg.norm(x_r - x_f))
    u_m = (x_r - x_f) / span
    t_mid = span / v_line
    jac_f, jac_r = jacobian(np.array([q_f, q_r]), lengths)
    e_f = qd_f - np.linalg.solve(jac_f, u_m * v_line)
    e_r = qd_r - np.linalg.solve(jac_r, u_m * v_line)
    budget = amax - curv * v_line**2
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

    pieces: list[Piece] = []
    if f_cut.duration > 0:
        pieces.append(ViaPiece(f"{label}/forward", f_cut))
    pieces.append(
        CartesianPiece(f"{label}/middle", t_mid, motion, lengths, elbow, q_f[0], corrections)
    )
    if b_cut.duration > 0:
        pieces.append(ViaPiece(f"{label}/reverse", b_cut, reverse=True))
    return LinePlan(pieces, float(v_line), float(h), via_dev, blend_dev)
