"""The via-point algorithm of section 3.3.1: forward and reverse pieces by eqs. (10)-(14).

From a via point with known joint velocity, each step to the next via
point takes the shortest time in which no joint exceeds its acceleration
limit (:func:`via_step_time`, eq. 10-11 with departure 1 of
:mod:`~mk3s_control.planner.lines`), at the constant accelerations of
eq. (12); the run stops when the end-effector speed reaches the line speed
(:func:`via_point_run`).  :class:`ViaPiece` plays a run as a trajectory
piece, forwards (the forward piece) or backwards in time (the reverse
piece, planned from the segment's end).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError, PlanningError
from mk3s_control.models.kinematics import Arm
from mk3s_control.planner.limits import SPEED_SHARE, AccelLimits
from mk3s_control.planner.merge import Piece
from mk3s_control.slack import PLAN_RTOL, within

__all__ = ["via_step_time", "ViaPointRun", "via_point_run", "ViaPiece"]

#: Sub-samples per via step for the speed profile and the deviation.
_SUBSTEPS = 8
#: Rounding of eq. (12) beyond the planned slack (``PLAN_RTOL``), in units of
#: ``eps (|dq| + |qd| t) / t^2``.
_ROUNDING_ULPS = 64
_EPS = float(np.finfo(float).eps)
#: Step-time iterations for a speed-dependent limit (1-2 are needed).
_MAX_STEP_ITER = 12


def via_step_time(dq: ArrayLike, qd: ArrayLike, accel_max: ArrayLike) -> float:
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
    """:func:`via_step_time` on lists of floats, the quadratics of each joint inlined.

    Joint ``j`` is infeasible where ``a t^2 + 2 b t + 2 c < 0`` with
    ``(b, c) = (w, -d)`` (acceleration above ``+a``) or ``(-w, d)`` (below
    ``-a``).  One with ``c <= 0`` has roots of opposite signs (or 0): it rules
    out ``(0, r)``, and the largest such ``r`` is the answer unless a
    quadratic of the other kind (a braking joint) is negative there; only
    then are the intervals merged in general.  Roots in the
    cancellation-free form ``(-b -+ sqrt(b^2 - 2 a c)) / a``.
    """
    t = 0.0
    others = []
    for j in range(3):
        d, w, a = dq[j], qd[j], amax[j]
        for b, c in ((w, -d), (-w, d)):
            if c > 0.0:
                others.append((a, b, c))
                continue
            disc = b * b - 2.0 * a * c
            if disc <= 0.0:  # underflow (denormal steps): no interval, as in the general case
                continue
            root = math.sqrt(disc)
            r = (root - b) / a if b <= 0.0 else -2.0 * c / (b + root)
            if r > t:
                t = r
    for a, b, c in others:
        if a * t * t + 2.0 * b * t + 2.0 * c < 0.0:
            return _merged_step_time(dq, qd, amax)
    return t


def _merged_step_time(dq, qd, amax) -> float:
    """Merge every joint's infeasible intervals: the general case of :func:`_step_time`."""
    intervals = []
    for j in range(3):
        d, w, a = dq[j], qd[j], amax[j]
        for b, c in ((w, -d), (-w, d)):
            disc = b * b - 2.0 * a * c
            if disc <= 0.0:
                continue
            qq = -(b + math.copysign(math.sqrt(disc), b))
            r1 = qq / a
            r2 = 2.0 * c / qq if qq != 0.0 else -r1
            if r1 > r2:
                r1, r2 = r2, r1
            if r2 > 0.0:
                intervals.append((r1 if r1 > 0.0 else 0.0, r2))
    intervals.sort()
    t = 0.0
    for lo, hi in intervals:
        if lo > t:
            break
        if hi > t:
            t = hi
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

    @classmethod
    def plan(
        cls,
        q_via: np.ndarray,
        qd0: np.ndarray,
        accel_max: np.ndarray | AccelLimits,
        arm: Arm,
        stop_speed: float,
    ) -> ViaPointRun:
        """Run the via-point algorithm on checked input (see :func:`via_point_run`).

        Parameters
        ----------
        q_via : ndarray, shape (m + 1, 3)
            Joint positions of the via points [rad], ``m >= 1``.
        qd0 : ndarray, shape (3,)
            Joint velocity at the first via point [rad/s].
        accel_max : ndarray, shape (3,), or AccelLimits
            Joint acceleration limits [rad/s^2], > 0, or limits derated
            with the joint speed (each step then meets the limit at the
            larger of its two end speeds).
        arm : Arm
            The arm, for the end-effector speed (eq. 2).
        stop_speed : float
            Stop after the first step that ends at an end-effector speed
            ``>= stop_speed`` [m/s] (may be inf).

        Returns
        -------
        ViaPointRun

        Raises
        ------
        PlanningError
            If rounding made a joint exceed its limit (a defect).
        """
        limits = accel_max if isinstance(accel_max, AccelLimits) else AccelLimits.of(accel_max)
        return _run(q_via, qd0, limits, arm, stop_speed)

    def evaluate(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(q, qd, qdd)`` at given times by eqs. (13), (14).

        Parameters
        ----------
        t : float or array_like, shape (n,)
            Times from the run's start [s], clipped to ``[0, duration]``.

        Returns
        -------
        q, qd, qdd : ndarray, shape (n, 3)
            Joint positions [rad], velocities [rad/s], accelerations [rad/s^2].
        """
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, self.starts.size - 1)
        dt = (t - self.starts[k])[:, None]
        q = self.q[k] + self.qd[k] * dt + 0.5 * self.qdd[k] * dt * dt
        return q, self.qd[k] + self.qdd[k] * dt, self.qdd[k].copy()

    def substeps(self, n: int = _SUBSTEPS) -> np.ndarray:
        """Return times with ``n`` points per step, ``0`` and ``duration`` included.

        Parameters
        ----------
        n : int, default 8
            Points per via step.

        Returns
        -------
        ndarray, shape (m,)
            Increasing times [s].
        """
        ends = self.starts + self.step_durations
        frac = np.linspace(0.0, 1.0, n + 1)[:-1]
        t = (self.starts[:, None] + frac[None, :] * self.step_durations[:, None]).ravel()
        t = np.concatenate((t, ends[-1:]))
        return np.unique(np.clip(t, 0.0, self.duration))

    def truncated(self, duration: float) -> ViaPointRun:
        """Return the run cut at a given time.

        Parameters
        ----------
        duration : float
            Where to cut [s], clipped to ``[0, self.duration]``.

        Returns
        -------
        ViaPointRun
        """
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


def via_point_run(
    q_via: ArrayLike,
    qd0: ArrayLike,
    accel_max: ArrayLike,
    link_lengths: ArrayLike,
    stop_speed: float = math.inf,
) -> ViaPointRun:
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
        If a joint exceeds its limit by more than rounding (a defect).

    Notes
    -----
    Per step ``k``: ``t(k)`` by :func:`via_step_time` (eq. 10-11 corrected),
    ``thetadd_j(k) = 2 (dtheta_j(k) - thetad_j(k) t) / t^2`` (eq. 12),
    ``thetad_j(k+1) = thetad_j(k) + thetadd_j(k) t`` (eq. 13),
    and the position of eq. (14) reaches ``theta_j(k+1)`` exactly.  Where
    eq. (12) cancels digits (a cruising joint on a very short step) its
    rounding can put ``|thetadd_j|`` a few ulps of ``dq / t^2`` over the
    limit; it is then clipped to the limit.
    """
    q_via = v.finite_array("q_via", q_via, last_dim=3)
    if q_via.ndim != 2 or q_via.shape[0] < 2:
        raise ParameterError(f"q_via must have shape (m + 1, 3) with m >= 1, got {q_via.shape}")
    qd0 = v.finite_array("qd0", qd0, last_dim=3)
    amax = v.positive_vector("accel_max", accel_max)
    stop = v.positive_scalar("stop_speed", stop_speed, allow_inf=True)
    return ViaPointRun.plan(q_via, qd0, amax, Arm.of(link_lengths), stop)


def _run(q_via, qd0, limits: AccelLimits, arm, stop) -> ViaPointRun:
    """Eqs. (10)-(14) in plain floats (3-vectors in numpy cost more than their arithmetic).

    Each step's limit is the derated limit at the larger of the joint's
    speeds at the step's two ends (the speed is linear in a step, so that is
    its maximum): the step time is found for a guessed limit (the previous
    step's velocity change predicts this step's end velocity), and found
    again for the limit at the resulting end speeds until the step meets it.
    The run also stops where a joint reaches the derated limit's largest
    joint speed (:attr:`AccelLimits.max_joint_speed`).
    """
    jac = arm.jacobian(q_via).reshape(-1, 9).tolist()
    qv = q_via.tolist()
    amax = list(limits.accel_max)
    scale = list(limits.scale)
    coef = list(limits.speed_coef)
    floor = [(1.0 - SPEED_SHARE) * a for a in amax]
    constant = limits.constant
    w_max = limits.max_joint_speed.tolist()
    w = [float(x) for x in qd0]
    pred = [0.0, 0.0, 0.0]
    stop2 = stop * stop
    steps_q, steps_qd, steps_qdd, durs = [], [], [], []
    reached = False

    s0, s1, s2 = scale
    a0, a1, a2 = amax
    c0, c1, c2 = coef
    f0, f1, f2 = floor
    m0, m1, m2 = w_max

    def limit(w0, w1):
        # AccelLimits.at at the larger end speed of each joint, written out (the hot loop)
        x0, x1, x2 = abs(w0[0]), abs(w0[1]), abs(w0[2])
        y0, y1, y2 = abs(w1[0]), abs(w1[1]), abs(w1[2])
        d0 = a0 - c0 * (x0 if x0 > y0 else y0)
        d1 = a1 - c1 * (x1 if x1 > y1 else y1)
        d2 = a2 - c2 * (x2 if x2 > y2 else y2)
        return [
            s0 * (d0 if d0 > f0 else f0),
            s1 * (d1 if d1 > f1 else f1),
            s2 * (d2 if d2 > f2 else f2),
        ]

    static = [s0 * a0, s1 * a1, s2 * a2]
    tol = 1.0 + PLAN_RTOL  # slack.within(|acc|, need, PLAN_RTOL), written out (the hot loop)
    for k in range(len(qv) - 1):
        q0, q1 = qv[k], qv[k + 1]
        dq = [q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]]
        if constant:
            lim = static
        else:
            lim = limit(w, [w[0] + pred[0], w[1] + pred[1], w[2] + pred[2]])
        for _ in range(_MAX_STEP_ITER):
            t = _step_time(dq, w, lim)
            tt = t * t
            acc = [
                2.0 * (dq[0] - w[0] * t) / tt,
                2.0 * (dq[1] - w[1] * t) / tt,
                2.0 * (dq[2] - w[2] * t) / tt,
            ]
            end = [w[0] + acc[0] * t, w[1] + acc[1] * t, w[2] + acc[2] * t]
            need = lim if constant else limit(w, end)
            if (
                abs(acc[0]) <= need[0] * tol
                and abs(acc[1]) <= need[1] * tol
                and abs(acc[2]) <= need[2] * tol
            ):
                break
            lim = [min(lim[0], need[0]), min(lim[1], need[1]), min(lim[2], need[2])]
        if (
            abs(acc[0]) > need[0] * tol
            or abs(acc[1]) > need[1] * tol
            or abs(acc[2]) > need[2] * tol
        ):
            acc = _rounded(k, acc, need, dq, w, t)
            end = [w[0] + acc[0] * t, w[1] + acc[1] * t, w[2] + acc[2] * t]
        steps_q.append(q0)
        steps_qd.append(w)
        steps_qdd.append(acc)
        durs.append(t)
        pred = [end[0] - w[0], end[1] - w[1], end[2] - w[2]]
        w = end
        m = jac[k + 1]
        vx = m[0] * w[0] + m[1] * w[1] + m[2] * w[2]
        vy = m[3] * w[0] + m[4] * w[1] + m[5] * w[2]
        vz = m[6] * w[0] + m[7] * w[1] + m[8] * w[2]
        if (
            vx * vx + vy * vy + vz * vz >= stop2
            or abs(w[0]) >= m0
            or abs(w[1]) >= m1
            or abs(w[2]) >= m2
        ):
            reached = True
            break
    dur = np.array(durs)
    starts = np.concatenate(([0.0], np.cumsum(dur)[:-1]))
    return ViaPointRun(
        starts,
        np.array(steps_q),
        np.array(steps_qd),
        np.array(steps_qdd),
        float(starts[-1] + dur[-1]),
        dur,
        reached,
    )


def _rounded(k, acc, need, dq, w, t):
    """Clip eq. (12)'s accelerations to their limit where only rounding put them over it.

    ``2 (dq - w t) / t^2`` cancels digits when a joint cruises (``dq ~ w t``):
    its rounding error is about ``eps (|dq| + |w| t) / t^2``, which for
    very short steps (a tiny tolerance halves the via spacing) exceeds any
    fixed relative slack.  Clipping moves the step's end by a rounding error.
    """
    out = list(acc)
    for j in range(3):
        if within(abs(acc[j]), need[j], PLAN_RTOL):
            continue
        slack = _ROUNDING_ULPS * _EPS * (abs(dq[j]) + abs(w[j]) * t) / (t * t)
        if abs(acc[j]) > need[j] * (1.0 + PLAN_RTOL) + slack:
            raise PlanningError(
                f"via step {k}: eq. (12) acceleration {float(acc[j])!r} rad/s^2 of joint "
                f"{j + 1} over its limit {float(need[j])!r} (a defect; try another "
                "planner.via_spacing)"
            )
        out[j] = math.copysign(need[j], acc[j])
    return out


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

    def __init__(self, label: str, run: ViaPointRun, reverse: bool = False) -> None:
        self.label = label
        self.run = run
        self.reverse = bool(reverse)
        self.duration = run.duration

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: D102 (documented in Piece)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if not self.reverse:
            return self.run.evaluate(t)
        q, qd, qdd = self.run.evaluate(self.duration - t)
        return q, -qd, qdd
