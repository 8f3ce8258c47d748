"""The proposed plan's path as a joint path of Cartesian arc length, and motions measured on it.

:class:`PlanPath` is what toppra parameterises (:mod:`~mk3s_control.optimal.solver`):
the lines and arcs of :attr:`ProposedPlan.path_pieces
<mk3s_control.planner.ProposedPlan>` laid end to end in arc length ``s``,
with ``q(s)``, ``q'(s)`` and ``q''(s)`` exact (inverse kinematics and eq. 2
with ``s`` in the role of time).  :class:`Violations` measures a motion
against the limits (5) and (6) on a fine resampling, for the planner
(:func:`plan_violations`) and for toppra alike.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control.exceptions import ParameterError
from mk3s_control.planner import ProposedPlan
from mk3s_control.planner.geometry import StraightPiece

__all__ = ["PathPiece", "PlanPath", "Violations", "plan_violations"]

#: Evaluation points per ``t_s`` (planner).
_SUBSTEPS = 8


@dataclass(frozen=True, eq=False)
class PathPiece:
    """One line or arc of a :class:`PlanPath`.

    Attributes
    ----------
    label : str
        ``"line1"``, ``"corner1"``, ...
    kind : {"line", "arc"}
        Straight piece or arc.
    s0 : float
        Arc length at its start [m].
    length : float
        Its length [m].
    speed_bound : float
        Speed bound of constraint (6) on it [m/s].
    theta1_ref : float
        ``theta1`` is unwrapped to within pi of this on the piece [rad].
    geometry : StraightPiece or ArcPiece
        The piece of the plan's path (end points, or the arc).
    """

    label: str
    kind: str
    s0: float
    length: float
    speed_bound: float
    theta1_ref: float
    geometry: object


class PlanPath:
    """The proposed plan's geometric path as a function of Cartesian arc length.

    Parameters
    ----------
    plan : ProposedPlan
        Output of :func:`~mk3s_control.planner.build_proposed_plan`; its
        ``problem`` gives the arm, the elbow, the limits of constraint (5)
        and ``v_r``, the speed bound on the straight pieces.
    corner_speeds : sequence of float, optional
        Speed bound on each arc [m/s]; default the planner's own,
        ``plan.arc_speed_limit`` (``v_t``, or just below ``v_r`` with
        ``corner_speed = "auto"``), with the speed free to vary along the arc.

    Attributes
    ----------
    pieces : tuple of PathPiece
        ``line1, corner1, line2, ...`` in order.
    length : float
        Total arc length ``L`` [m].
    boundaries : ndarray, shape (n_pieces + 1,)
        Arc length at the start of each piece and ``L`` [m].
    arm : Arm
        The arm's kinematics.
    accel_max : ndarray, shape (3,)
        The limits of constraint (5) [rad/s^2].
    stop_points : ndarray, shape (k,)
        Arc lengths of the plan's stop points [m]
        (:attr:`~mk3s_control.planner.ProposedPlan.stops`), where the
        motion must rest (:meth:`at_stop`).

    Raises
    ------
    ParameterError
        If ``plan`` is not a :class:`~mk3s_control.planner.ProposedPlan`, or
        for a ``corner_speeds`` of the wrong length or with a non-positive
        value.

    Notes
    -----
    The pieces are ``plan.path_pieces``
    (:func:`~mk3s_control.planner.corners.walk`).  ``x'(s)`` is the unit
    tangent, ``x''(s)`` zero on lines and the inward normal over the
    radius on arcs; ``q = IK(x)``, ``q' = J^-1 x'`` and
    ``q'' = J^-1 (x'' - Jdot(q') q')`` (eq. 1, 2 with ``s`` as time).
    """

    def __init__(self, plan: ProposedPlan, corner_speeds: Sequence[float] | None = None) -> None:
        if not isinstance(plan, ProposedPlan):
            raise ParameterError(f"plan must be a ProposedPlan, got {type(plan).__name__}")
        problem = plan.problem
        n_arc = len(plan.corners)
        if corner_speeds is None:
            corner_speeds = [plan.arc_speed_limit] * n_arc
        speeds = np.asarray(corner_speeds, dtype=float).reshape(-1)
        if speeds.shape != (n_arc,) or not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
            raise ParameterError(
                f"corner_speeds must be {n_arc} finite positive speeds [m/s], "
                f"got {corner_speeds!r}"
            )
        self.arm = problem.arm
        self.link_lengths = problem.arm.link_lengths
        self.elbow = problem.elbow
        self.accel_max = problem.accel_max
        theta1 = float(self.arm.inverse(plan.points[0], self.elbow)[0])
        v_r = float(problem.planner.rated_speed)
        pieces, s0, k_arc = [], 0.0, 0
        for geo in plan.path_pieces:
            if isinstance(geo, StraightPiece):
                kind, bound = "line", v_r
            else:
                kind, bound = "arc", float(speeds[k_arc])
                k_arc += 1
            piece = PathPiece(geo.label, kind, s0, geo.length, bound, theta1, geo)
            pieces.append(piece)
            s0 += piece.length
            theta1 = float(self._piece_eval(piece, np.array([piece.length]))[1][0, 0])
        self.pieces = tuple(pieces)
        self.length = s0
        self.boundaries = np.array([p.s0 for p in pieces] + [s0])
        # stop points (plan.stops): two lines meet at a vertex, where the motion must rest
        self.stop_points = np.array(
            [b.s0 for a, b in zip(pieces, pieces[1:], strict=False) if a.kind == b.kind == "line"]
        )

    # -- evaluation
    def _piece_eval(self, piece, sigma):
        """``(x, q, q', q'')`` at local arc lengths ``sigma`` (shape (n,)) of one piece."""
        x, x1, x2 = piece.geometry.points(np.asarray(sigma, dtype=float))
        q, q1, q2 = self.arm.joint_motion(x, x1, x2, self.elbow, piece.theta1_ref)
        return x, q, q1, q2

    def piece_index(self, s: ArrayLike, side: Literal["left", "right"] = "right") -> np.ndarray:
        """Index of the piece that contains each ``s`` (shape (n,)).

        Parameters
        ----------
        s : float or array_like, shape (n,)
            Cartesian arc lengths along the plan [m].
        side : {"right", "left"}, default "right"
            At a boundary between two pieces, ``"right"`` gives the later
            piece and ``"left"`` the earlier one.

        Returns
        -------
        ndarray of int, shape (n,)
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        idx = np.searchsorted(self.boundaries, s, side=side) - 1
        if side == "left":
            idx = np.where(s <= self.boundaries[0], 0, idx)
        return np.clip(idx, 0, len(self.pieces) - 1)

    def evaluate(
        self, s: ArrayLike, side: Literal["left", "right"] = "right"
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position and joint path at arc lengths ``s``.

        Parameters
        ----------
        s : array_like, shape (n,)
            Arc lengths [m] in ``[0, L]``.
        side : {"right", "left"}, default "right"
            Which piece's derivatives to use at a boundary between pieces.

        Returns
        -------
        x : ndarray, shape (n, 3)
            End-effector position [m].
        q, dq, ddq : ndarray, shape (n, 3)
            ``q(s)`` [rad], ``dq/ds`` [rad/m], ``d2q/ds2`` [rad/m^2].
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return self.evaluate_pieces(s, self.piece_index(s, side))

    def evaluate_pieces(
        self, s: np.ndarray, idx: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position and joint path at arc lengths ``s`` on given pieces.

        Parameters
        ----------
        s : ndarray, shape (n,)
            Arc lengths [m].
        idx : ndarray of int, shape (n,)
            Index of the piece whose formulas to use at each ``s``.

        Returns
        -------
        x, q, dq, ddq : ndarray, shape (n, 3)
            As :meth:`evaluate`.
        """
        out = [np.empty((s.shape[0], 3)) for _ in range(4)]
        for j in np.unique(idx):
            sel = idx == j
            piece = self.pieces[j]
            for o, val in zip(out, self._piece_eval(piece, s[sel] - piece.s0), strict=True):
                o[sel] = val
        return out[0], out[1], out[2], out[3]

    def speed_bound(self, s: ArrayLike, side: Literal["left", "right"] = "right") -> np.ndarray:
        """Speed bound of constraint (6) at arc lengths ``s`` [m/s], shape (n,).

        Parameters
        ----------
        s : float or array_like, shape (n,)
            Cartesian arc lengths along the plan [m].
        side : {"right", "left"}, default "right"
            Which piece's bound applies at a boundary (see :meth:`piece_index`).

        Returns
        -------
        ndarray, shape (n,)
            ``v_r`` on lines, the arc's speed bound on arcs [m/s] (at a stop
            point the speed must also be 0: :meth:`at_stop`).
        """
        bounds = np.array([p.speed_bound for p in self.pieces])
        return bounds[self.piece_index(s, side)]

    def at_stop(self, s: ArrayLike) -> np.ndarray:
        """Whether each arc length is a stop point (within 1e-12 m), where the motion rests.

        Parameters
        ----------
        s : float or array_like, shape (n,)
            Cartesian arc lengths along the plan [m].

        Returns
        -------
        ndarray of bool, shape (n,)
            True at :attr:`stop_points`: two lines meet there without an arc,
            so ``q'(s)`` jumps and the speed must be 0.
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        if not self.stop_points.size:
            return np.zeros(s.shape, dtype=bool)
        near = np.isclose(s[:, None], self.stop_points[None, :], rtol=0, atol=1e-12)
        return near.any(axis=1)


@dataclass(frozen=True)
class Violations:
    """Largest use of the limits (5) and (6) by a motion, measured on a fine resampling.

    Attributes
    ----------
    accel_ratio : ndarray, shape (3,)
        ``max |qdd_j| / thetadd_j^max`` per joint; above 1 is a violation.
    speed_ratio : float
        ``max v / bound(s)`` with ``bound = v_r`` on lines and ``v_arc``
        on arcs; above 1 is a violation.
    n_points : int
        Number of points evaluated.
    """

    accel_ratio: np.ndarray
    speed_ratio: float
    n_points: int

    @property
    def worst(self) -> float:
        """``max(accel_ratio.max(), speed_ratio)``: 1 at the limit, above 1 a violation."""
        return float(max(np.max(self.accel_ratio), self.speed_ratio))


def plan_violations(
    plan: ProposedPlan, geometry: PlanPath, substeps: int = _SUBSTEPS, ts: float = 1e-3
) -> Violations:
    """Measure the proposed plan against (5) and (6) between its samples.

    Parameters
    ----------
    plan : ProposedPlan
        The plan; its pieces are evaluated in continuous time.
    geometry : PlanPath
        Gives the limits and each arc's speed bound.
    substeps : int, default 8
        Points per ``ts`` [-].
    ts : float, default 1e-3
        Sample time the resampling refines [s].

    Returns
    -------
    Violations
        Samples labelled ``corner<k>`` are bounded by arc ``k``'s speed,
        the others by ``v_r``.
    """
    bounds = {p.label: p.speed_bound for p in geometry.pieces}
    v_r = next(p.speed_bound for p in geometry.pieces if p.kind == "line")
    acc, spd, n = np.zeros(3), 0.0, 0
    for piece in plan.pieces:
        m = max(2, math.ceil(piece.duration / ts * substeps) + 1)
        q, qd, qdd = piece.evaluate(np.linspace(0.0, piece.duration, m))
        speed = np.linalg.norm(geometry.arm.velocity(q, qd), axis=1)
        acc = np.maximum(acc, np.max(np.abs(qdd), axis=0) / geometry.accel_max)
        spd = max(spd, float(speed.max()) / bounds.get(piece.label, v_r))
        n += m
    return Violations(acc, spd, n)
