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

from .. import validation as v
from ..exceptions import ParameterError, PlanningError
from ..kinematics import Arm
from .merge import Piece

__all__ = ["via_step_time", "ViaPointRun", "via_point_run", "ViaPiece"]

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

    @classmethod
    def plan(cls, q_via, qd0, accel_max, arm, stop_speed) -> ViaPointRun:
        """Run the via-point algorithm on checked input (see :func:`via_point_run`).

        Parameters
        ----------
        q_via : ndarray, shape (m + 1, 3)
            Joint positions of the via points [rad], ``m >= 1``.
        qd0 : ndarray, shape (3,)
            Joint velocity at the first via point [rad/s].
        accel_max : ndarray, shape (3,)
            Joint acceleration limits [rad/s^2], > 0.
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
        return _run(q_via, qd0, accel_max, arm, stop_speed)

    def evaluate(self, t):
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

    def substeps(self, n=_SUBSTEPS) -> np.ndarray:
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

    def truncated(self, duration) -> ViaPointRun:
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
    return ViaPointRun.plan(q_via, qd0, amax, Arm.of(link_lengths), stop)


def _run(q_via, qd0, amax, arm, stop) -> ViaPointRun:
    jac = arm.jacobian(q_via)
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
