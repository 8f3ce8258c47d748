"""How closely one trial of a learned path followed its plan (issue 10, ``learning.json``).

The figures of merit of a trial in :mod:`mk3s_control.realarm.learning`: the end
effector's largest distance from the objective path (the contour error,
constraint 7) and from the planned (realizable) path, the joints' tracking
errors, and whether a joint saturated.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError

if TYPE_CHECKING:
    from mk3s_control.planner.path import ObjectivePath
    from mk3s_control.trajectory import Trajectory

__all__ = ["LearningMetrics", "learning_metrics", "polyline_distance"]


@dataclass(frozen=True)
class LearningMetrics:
    """How closely one trial followed the plan (issue 10, ``learning.json``).

    Attributes
    ----------
    max_contour_error_m : float
        Largest distance of the end effector from the objective path [m].
    max_path_deviation_m : float
        Largest distance from the planned (realizable) path [m].
    max_tracking_error_rad : tuple of float
        Per joint, largest ``|q - theta|`` [rad].
    rms_tracking_error_rad : tuple of float
        Per joint, RMS of ``q - theta`` [rad].
    saturated : bool
        Whether the trial saturated a joint.
    """

    max_contour_error_m: float
    max_path_deviation_m: float
    max_tracking_error_rad: tuple
    rms_tracking_error_rad: tuple
    saturated: bool

    def to_dict(self) -> dict:
        """Return the metrics as a JSON-ready dict (units in the keys)."""
        return {
            "max_contour_error_m": self.max_contour_error_m,
            "max_path_deviation_m": self.max_path_deviation_m,
            "max_tracking_error_rad": list(self.max_tracking_error_rad),
            "rms_tracking_error_rad": list(self.rms_tracking_error_rad),
            "saturated": self.saturated,
        }


def polyline_distance(x: ArrayLike, pts: ArrayLike) -> np.ndarray:
    """Distance of each point from the polyline through ``pts``.

    Parameters
    ----------
    x : array_like, shape (n, 3)
        Points [m].
    pts : array_like, shape (m, 3)
        The polyline's vertices in order (e.g. a plan's positions), ``m >= 2``.

    Returns
    -------
    ndarray, shape (n,)
        Distance from the nearest vertex's two segments [m]: the distance
        from the polyline wherever its vertices are denser than its bends
        (a plan sampled every ``t_s``).
    """
    x = np.atleast_2d(v.finite_array("x", x, last_dim=3))
    pts = v.finite_array("pts", pts, last_dim=3)
    if pts.ndim != 2 or pts.shape[0] < 2:
        raise ParameterError(f"pts must have shape (m, 3) with m >= 2, got {pts.shape}")
    from scipy.spatial import cKDTree

    _, idx = cKDTree(pts).query(x)
    best = np.full(x.shape[0], np.inf)
    for offset in (-1, 0):
        k = np.clip(idx + offset, 0, pts.shape[0] - 2)
        a, d = pts[k], pts[k + 1] - pts[k]
        dd = np.maximum(np.sum(d * d, axis=1), 1e-300)
        lam = np.clip(np.sum((x - a) * d, axis=1) / dd, 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(x - a - lam[:, None] * d, axis=1))
    return best


def learning_metrics(
    theta: ArrayLike, trajectory: Trajectory, path: ObjectivePath, *, saturated: ArrayLike
) -> LearningMetrics:
    """Measure one trial against the plan and the objective path (issue 10, item 4).

    Parameters
    ----------
    theta : array_like, shape (m, 3)
        Joint angles of the trial [rad], one row per sample of the plan's
        time base, ``m >= len(trajectory)`` (the settling rows after it).
    trajectory : Trajectory
        The plan: joint trajectory ``q`` and planned end-effector path ``x``.
    path : ObjectivePath
        The objective path (its link lengths are the arm's).
    saturated : bool or array_like of bool, keyword-only
        Whether the trial saturated: a simulation's flags (any true counts),
        or :func:`log_shows_saturation` of a log.

    Returns
    -------
    LearningMetrics

    Raises
    ------
    ParameterError
        For a bad shape or a ``theta`` shorter than the plan.

    Notes
    -----
    The contour error is the distance ``e`` of constraint (7) from the
    objective path, the deviation the distance from the polyline through the
    planned positions (eq. 1 of ``q``); positions from eq. (1) of ``theta``.
    The tracking error is ``q - theta`` with ``q`` held at its end.
    """
    from mk3s_control.models.kinematics import forward_kinematics

    theta = v.finite_array("theta", theta)
    if theta.ndim != 2 or theta.shape[1] != 3:
        raise ParameterError(f"theta must have shape (m, 3), got {theta.shape}")
    n = len(trajectory)
    if theta.shape[0] < n:
        raise ParameterError(f"theta has {theta.shape[0]} rows, the plan {n}")
    x = forward_kinematics(theta, path.link_lengths)
    q = np.asarray(trajectory.q)
    err = np.vstack([q, np.repeat(q[-1:], theta.shape[0] - n, axis=0)]) - theta
    return LearningMetrics(
        max_contour_error_m=float(path.polyline.distance(x).max()),
        max_path_deviation_m=float(polyline_distance(x, np.asarray(trajectory.x)).max()),
        max_tracking_error_rad=tuple(float(e) for e in np.abs(err).max(axis=0)),
        rms_tracking_error_rad=tuple(float(e) for e in np.sqrt(np.mean(err**2, axis=0))),
        saturated=bool(np.any(saturated)),
    )
