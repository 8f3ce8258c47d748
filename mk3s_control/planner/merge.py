"""Pieces of a trajectory as functions of continuous time, and their merge on one t_s grid.

The pieces of section 3 have durations that are not multiples of ``t_s``
(eqs. 10-14 give arbitrary step times), so each piece is kept as a
function of continuous time, the pieces are laid end to end, and the
merged function is sampled at ``k t_s`` (section 3.1, "merged in the
correct sequence").
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError, PlanningError, UnreachableError
from mk3s_control.models.kinematics import Arm
from mk3s_control.planner.geometry import Motion
from mk3s_control.trajectory import Trajectory

__all__ = [
    "Piece",
    "JointCorrection",
    "CartesianPiece",
    "merge_pieces",
]

#: Label of the samples after the end of the motion, held at rest.
REST_LABEL = "rest"
#: A merged trajectory must end with ``|qd| <=`` this [rad/s] to be held at rest.
_REST_TOL = 1e-9


class Piece(ABC):
    """A labelled piece of joint motion defined for ``0 <= t <= duration``."""

    label: str
    duration: float

    @abstractmethod
    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint position, velocity and acceleration at local times ``t``.

        Parameters
        ----------
        t : ndarray, shape (n,)
            Local times [s], within ``[0, duration]``.

        Returns
        -------
        q, qd, qdd : ndarray, shape (n, 3)
            [rad], [rad/s], [rad/s^2].
        """

    def start(self) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(q, qd)`` at ``t = 0``, each shape (3,)."""
        q, qd, _ = self.evaluate(np.array([0.0]))
        return q[0], qd[0]

    def end(self) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(q, qd)`` at ``t = duration``, each shape (3,)."""
        q, qd, _ = self.evaluate(np.array([self.duration]))
        return q[0], qd[0]


@dataclass(frozen=True)
class JointCorrection:
    """A joint-space blend that removes a velocity mismatch at one end of a piece.

    ``c(s) = e s (1 - s/tau)^2`` for ``0 <= s <= tau`` (zero after), with
    ``s = t`` at the start of the piece or ``s = T - t`` (and the sign of
    ``c`` flipped) at its end.  ``c = 0`` and ``c' = e`` (start) or
    ``-(-e) = e`` (end) at the anchor, ``c = c' = 0`` at ``s = tau``;
    ``|c''| <= 4 |e| / tau`` and ``|c| <= 4 |e| tau / 27``.

    Attributes
    ----------
    e : ndarray, shape (3,)
        Velocity mismatch removed [rad/s].
    tau : float
        Length of the blend [s].
    at_end : bool
        Anchor at the end of the piece instead of its start.
    """

    e: np.ndarray
    tau: float
    at_end: bool = False

    def evaluate(
        self, t: np.ndarray, duration: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the correction and its two time derivatives.

        Parameters
        ----------
        t : ndarray, shape (n,)
            Local times of the piece [s].
        duration : float
            The piece's duration [s].

        Returns
        -------
        c, cd, cdd : ndarray, shape (n, 3)
            Correction [rad], its velocity [rad/s] and acceleration [rad/s^2].
        """
        s = (duration - t) if self.at_end else t
        inside = (s >= 0) & (s <= self.tau)
        w = np.where(inside, s / self.tau, 1.0)
        phi = np.where(inside, s * (1 - w) ** 2, 0.0)
        dphi = np.where(inside, (1 - w) * (1 - 3 * w), 0.0)
        ddphi = np.where(inside, (-4 + 6 * w) / self.tau, 0.0)
        sign = -1.0 if self.at_end else 1.0
        # d/dt of phi(T - t) is -phi'(T - t): c = -e phi(s), c' = e phi'(s), c'' = -e phi''(s)
        return (
            sign * phi[:, None] * self.e,
            dphi[:, None] * self.e,
            sign * ddphi[:, None] * self.e,
        )


class CartesianPiece(Piece):
    """A piece planned in Cartesian space and mapped to joint space by IK.

    Parameters
    ----------
    label : str
        Piece label.
    duration : float
        Length [s], > 0.
    motion : callable
        ``motion(t) -> (x, xd, xdd)``, each shape (n, 3), for local times
        ``t`` of shape (n,) [m, m/s, m/s^2].
    link_lengths : sequence of 3 float or Arm
        ``(L1, L2, L3)`` [m], or the :class:`~mk3s_control.models.kinematics.Arm`
        built from them.
    elbow : {"up", "down"}
        IK branch.
    theta1_ref : float
        ``theta1`` is kept within pi of this value [rad] (continuity across
        the +-pi cut of ``atan2``).
    corrections : sequence of JointCorrection, optional
        Joint-space blends added to the IK solution.

    Notes
    -----
    ``q = IK(x) + sum c``, ``qd = J^-1 xd + sum c'``,
    ``qdd = J^-1 (xdd - Jdot qd_ik) + sum c''`` (eq. 1, 2 differentiated).
    """

    def __init__(
        self,
        label: str,
        duration: float,
        motion: Motion,
        link_lengths: Arm | Sequence[float],
        elbow: str,
        theta1_ref: float,
        corrections: Sequence[JointCorrection] = (),
    ) -> None:
        self.label = label
        self.duration = v.positive_scalar("duration", duration)
        self.motion = motion
        self.arm = Arm.of(link_lengths)
        self.link_lengths = self.arm.link_lengths
        self.elbow = elbow
        self.theta1_ref = float(theta1_ref)
        self.corrections = tuple(corrections)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # noqa: D102 (documented in Piece)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x, xd, xdd = self.motion(t)
        q, qd, qdd = self.arm.joint_motion(x, xd, xdd, self.elbow, self.theta1_ref)
        for corr in self.corrections:
            c, cd, cdd = corr.evaluate(t, self.duration)
            q, qd, qdd = q + c, qd + cd, qdd + cdd
        return q, qd, qdd


def merge_pieces(
    pieces: Sequence[Piece], sample_time: float, link_lengths: Arm | Sequence[float]
) -> Trajectory:
    """Lay pieces end to end and sample them every ``t_s``.

    Parameters
    ----------
    pieces : sequence of Piece
        In time order; zero-length pieces are skipped.  The first must
        start and the last must end at rest.
    sample_time : float
        ``t_s`` [s], > 0 (a validated ``PlannerParams.sample_time``: the
        planner's own building block, not checked again).
    link_lengths : sequence of 3 float or Arm
        ``(L1, L2, L3)`` [m] (or their :class:`~mk3s_control.models.kinematics.Arm`),
        for the Cartesian columns.

    Returns
    -------
    Trajectory
        Samples at ``t_k = k t_s``, ``k = 0 .. ceil(T / t_s)`` with ``T``
        the total duration; a final sample after ``T`` holds the end
        position at rest (``qd = qdd = 0``) with the label ``"rest"``.

    Raises
    ------
    ParameterError
        For an empty list.
    PlanningError
        If the last piece does not end at rest.

    Notes
    -----
    Piece ``i`` owns the half-open interval ``[T_i, T_{i+1})`` of global
    time, so a sample at a junction belongs to the later piece.
    """
    ts = float(sample_time)
    arm = Arm.of(link_lengths)
    pieces = [p for p in pieces if p.duration > 0]
    if not pieces:
        raise ParameterError("pieces must contain at least one piece of positive duration")
    dur = np.array([p.duration for p in pieces])
    starts = np.concatenate(([0.0], np.cumsum(dur)))
    total = float(starts[-1])
    k_end = max(1, math.ceil(total / ts - 1e-9))
    t = np.arange(k_end + 1) * ts
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(pieces) - 1)
    q = np.empty((t.size, 3))
    qd = np.empty((t.size, 3))
    qdd = np.empty((t.size, 3))
    labels = np.empty(t.size, dtype=object)
    # idx is non-decreasing: piece i owns the run bounds[i]:bounds[i + 1] (one pass, not a
    # comparison of every sample with every piece)
    bounds = np.searchsorted(idx, np.arange(len(pieces) + 1), side="left").tolist()
    local = np.clip(t - starts[idx], 0.0, dur[idx])  # each sample's time in its piece
    # the joint motion of the Cartesian pieces is solved for many at once (their floats)
    batch = _CartesianBatch(q, qd, qdd)
    try:
        for i, p in enumerate(pieces):
            sel = slice(bounds[i], bounds[i + 1])
            if sel.stop == sel.start:
                continue
            if not batch.add(p, sel, local[sel]):
                q[sel], qd[sel], qdd[sel] = p.evaluate(local[sel])
            labels[sel] = p.label
        batch.flush()
    except UnreachableError:  # named within its piece, as the piece's own evaluate names it
        for i, p in enumerate(pieces):
            if bounds[i + 1] > bounds[i]:
                p.evaluate(local[bounds[i] : bounds[i + 1]])
        raise
    after = t > total
    if after.any():
        q_end, qd_end = pieces[-1].end()
        if np.max(np.abs(qd_end)) > _REST_TOL:
            raise PlanningError(f"the last piece {pieces[-1].label!r} does not end at rest")
        q[after], qd[after], qdd[after] = q_end, 0.0, 0.0
        labels[after] = REST_LABEL
    x = arm.forward(q)
    speed = arm.speed(q, qd)
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, x=x, speed=speed, labels=labels.astype(str))


#: Samples of Cartesian pieces whose joint motion :class:`_CartesianBatch` solves at once.
_BATCH_ROWS = 1 << 16


class _CartesianBatch:
    """The joint motion of many :class:`CartesianPiece` samples, by one IK (``merge_pieces``).

    ``add`` keeps a piece's Cartesian motion at its local times; ``flush`` (also
    when :data:`_BATCH_ROWS` samples are kept) solves them by
    :meth:`~mk3s_control.models.kinematics.Arm.joint_motions`, which gives the
    floats the piece's own ``evaluate`` gives, adds each piece's corrections and
    writes the rows of ``q, qd, qdd``.
    """

    def __init__(self, q, qd, qdd):
        self.out = (q, qd, qdd)
        self.kept: list = []
        self.rows = 0

    def add(self, piece, sel, local) -> bool:
        """Keep ``piece``'s motion for ``sel``; False for a piece evaluated its own way."""
        if type(piece).evaluate is not CartesianPiece.evaluate:
            return False
        if self.kept and (piece.arm, piece.elbow) != (self.kept[0][0].arm, self.kept[0][0].elbow):
            self.flush()
        self.kept.append((piece, sel, local, piece.motion(local)))
        self.rows += sel.stop - sel.start
        if self.rows >= _BATCH_ROWS:
            self.flush()
        return True

    def flush(self) -> None:
        """Solve the kept samples and write them."""
        if not self.kept:
            return
        first = self.kept[0][0]
        x, xd, xdd = (np.concatenate([k[3][j] for k in self.kept]) for j in range(3))
        refs = np.array([k[0].theta1_ref for k in self.kept])
        lengths = np.array([k[1].stop - k[1].start for k in self.kept])
        q, qd, qdd = first.arm.joint_motions(x, xd, xdd, first.elbow, refs, lengths)
        at = 0
        for piece, sel, local, _ in self.kept:
            n = sel.stop - sel.start
            pq, pqd, pqdd = q[at : at + n], qd[at : at + n], qdd[at : at + n]
            for corr in piece.corrections:
                c, cd, cdd = corr.evaluate(local, piece.duration)
                pq, pqd, pqdd = pq + c, pqd + cd, pqdd + cdd
            self.out[0][sel], self.out[1][sel], self.out[2][sel] = pq, pqd, pqdd
            at += n
        self.kept, self.rows = [], 0
