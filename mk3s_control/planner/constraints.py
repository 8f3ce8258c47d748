"""Check a trajectory against the constraints (5), (6), (7) of section 2.3."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from mk3s_control.exceptions import ParameterError
from mk3s_control.params import RobotParams
from mk3s_control.planner.limits import AccelLimits
from mk3s_control.planner.params import PlannerParams
from mk3s_control.planner.path import ObjectivePath
from mk3s_control.planner.problem import PlanningProblem
from mk3s_control.runs import value_runs
from mk3s_control.slack import PLAN_RTOL, within
from mk3s_control.trajectory import Trajectory

__all__ = ["AtLimitInterval", "ConstraintReport", "check_constraints"]

#: A joint counts as "at its limit" when ``|qdd| >= (1 - AT_LIMIT_RTOL) qdd_max``.
AT_LIMIT_RTOL = 1e-6
#: The same against a limit that falls with the joint speed: a via step meets it at its
#: faster end, so a sample inside the step sits below its own speed's limit by up to
#: ``speed_coef |delta qd| / qdd_max`` (a few 1e-3 at 20-50 ms per step).
AT_DERATED_LIMIT_RTOL = 1e-2


@dataclass(frozen=True)
class AtLimitInterval:
    """A time interval in which one joint runs at its acceleration limit.

    Attributes
    ----------
    label : str
        Piece label (``"line1/forward"``, ...).
    t_start, t_end : float
        First and last sample time of the run [s].
    joint : int
        Joint number, 1..3 (the one with the largest ``|qdd| / limit``).
    sign : int
        +1 for acceleration, -1 for deceleration (sign of ``qdd``).
    """

    label: str
    t_start: float
    t_end: float
    joint: int
    sign: int


@dataclass(frozen=True, eq=False)
class ConstraintReport:
    """How a trajectory meets constraints (5), (6) and (7).

    Attributes
    ----------
    accel_ratio : ndarray, shape (3,)
        ``max |qdd_j| / qdd_max_j`` per joint (constraint 5: ``<= 1``); with
        derated ``limits``, ``max |qdd_j| / a_j(|qd_j|)``.
    max_line_speed : float
        Largest end-effector speed on samples not labelled ``corner*`` [m/s].
    max_corner_speed : float
        Largest speed on samples labelled ``corner*`` [m/s]; nan if none.
    rated_speed, corner_speed : float
        ``v_r`` and ``v_t^max`` of constraint (6) [m/s].
    max_deviation : float
        Largest distance of ``x`` from the objective polyline [m].
    tolerance : float
        ``rho`` of constraint (7) [m].
    velocity_step_ratio : ndarray, shape (3,)
        ``max_k |qd_j[k+1] - qd_j[k]| / (qdd_max_j t_s)``.  At most 1 when
        ``qd`` is continuous and (5) holds between samples; a velocity jump
        shows as a larger value.
    at_limit : tuple of AtLimitInterval
        Runs of samples where some joint is at its limit, per piece.
    """

    accel_ratio: np.ndarray
    max_line_speed: float
    max_corner_speed: float
    rated_speed: float
    corner_speed: float
    max_deviation: float
    tolerance: float
    velocity_step_ratio: np.ndarray
    at_limit: tuple

    @property
    def accel_ok(self) -> bool:
        """Constraint (5) holds within :data:`~mk3s_control.slack.PLAN_RTOL`."""
        return within(self.accel_ratio, 1.0, PLAN_RTOL)

    @property
    def speed_ok(self) -> bool:
        """Constraint (6) holds within :data:`~mk3s_control.slack.PLAN_RTOL`."""
        line = math.isnan(self.max_line_speed) or within(
            self.max_line_speed, self.rated_speed, PLAN_RTOL
        )
        corner = math.isnan(self.max_corner_speed) or within(
            self.max_corner_speed, self.corner_speed, PLAN_RTOL
        )
        return line and corner

    @property
    def deviation_ok(self) -> bool:
        """Constraint (7) holds within :data:`~mk3s_control.slack.PLAN_RTOL`."""
        return within(self.max_deviation, self.tolerance, PLAN_RTOL)

    @property
    def ok(self) -> bool:
        """All of (5), (6), (7) hold."""
        return self.accel_ok and self.speed_ok and self.deviation_ok

    def at_limit_coverage(self, traj: Trajectory, label: str) -> float:
        """Share of the samples labelled ``label`` at which some joint is at its limit.

        Parameters
        ----------
        traj : Trajectory
            The trajectory this report was made for.
        label : str
            A piece label of ``traj`` (e.g. ``"line1/forward"``).

        Returns
        -------
        float
            In ``[0, 1]``.
        """
        n = int(np.sum(traj.labels == label))
        if n == 0:
            raise ParameterError(f"label {label!r} does not occur in the trajectory")
        ts = traj.sample_time
        covered = sum(
            round((iv.t_end - iv.t_start) / ts) + 1 for iv in self.at_limit if iv.label == label
        )
        return covered / n

    def __repr__(self) -> str:
        from mk3s_control.display import short_repr

        return short_repr(
            "ConstraintReport",
            {
                "ok": self.ok,
                "accel_ratio": tuple(float(r) for r in self.accel_ratio),
                "max_line_speed": float(self.max_line_speed),
                "max_corner_speed": float(self.max_corner_speed),
                "max_deviation": float(self.max_deviation),
                "velocity_step_ratio": tuple(float(r) for r in self.velocity_step_ratio),
                "at_limit": f"<{len(self.at_limit)} intervals>",
            },
        )


def check_constraints(
    traj: Trajectory,
    path: ObjectivePath,
    robot: RobotParams,
    planner: PlannerParams,
    limits: AccelLimits | None = None,
) -> ConstraintReport:
    """Measure a trajectory against constraints (5), (6), (7).

    Parameters
    ----------
    traj : Trajectory
        Planned (or simulated) trajectory.  The report's ``*_ok`` use the
        planned slack; hold a simulated one's figures to
        :data:`~mk3s_control.slack.SIM_RTOL` with
        :func:`~mk3s_control.slack.within`.
    path : ObjectivePath
        Objective path ``O(s)`` the deviation is measured from.
    robot : RobotParams
        ``max_joint_accel`` of constraint (5).
    planner : PlannerParams
        ``rated_speed``, ``corner_speed``, ``tolerance`` of (6), (7).
    limits : AccelLimits, optional
        Limits derated from ``robot.max_joint_accel`` (possibly with the
        joint speed) to check (5) against instead, sample by sample at each
        sample's joint speeds.

    Returns
    -------
    ConstraintReport

    Raises
    ------
    ParameterError
        For arguments of the wrong type, or a path whose link lengths
        differ from the robot's.

    Notes
    -----
    (5) ``|thetadd_j| <= thetadd_j^max``; (6) ``v <= v_r`` on lines and
    ``v <= v_t^max`` on rounded corners (samples labelled ``corner*``);
    (7) ``e <= rho`` with ``e`` the distance from the polyline; the report's
    ``*_ok`` hold each within :data:`~mk3s_control.slack.PLAN_RTOL` (rounding
    only: a planned value keeps its bound to a few ulps).  The
    at-limit runs show the chapter's claim (arrows N1-N6 of Fig. 6) that
    some joint runs at its limit throughout every forward and reverse piece.
    """
    if not isinstance(traj, Trajectory):
        raise ParameterError(f"traj must be a Trajectory, got {type(traj).__name__}")
    problem = PlanningProblem(path, robot, planner, limits)
    lim = cast(AccelLimits, problem.limits)  # never None after PlanningProblem's __post_init__
    amax = lim.static
    ratio = np.abs(traj.qdd) / lim.at(traj.qd)
    corner = np.char.startswith(traj.labels.astype(str), "corner")
    line_speed = float(traj.speed[~corner].max()) if (~corner).any() else math.nan
    corner_speed = float(traj.speed[corner].max()) if corner.any() else math.nan
    step = np.max(np.abs(np.diff(traj.qd, axis=0)), axis=0) / (amax * traj.sample_time)

    worst = ratio.max(axis=1)
    joint = ratio.argmax(axis=1)
    hit = worst >= 1.0 - (AT_LIMIT_RTOL if lim.constant else AT_DERATED_LIMIT_RTOL)
    sign = np.sign(traj.qdd[np.arange(len(traj)), joint]).astype(int)
    # runs within one piece where some joint is at its limit, the same joint with one sign
    at_limit = tuple(
        AtLimitInterval(
            str(traj.labels[a]),
            float(traj.t[a]),
            float(traj.t[b - 1]),
            int(joint[a]) + 1,
            int(sign[a]),
        )
        for a, b in value_runs(traj.labels, hit, np.where(hit, joint, -1), np.where(hit, sign, 0))
        if hit[a]
    )
    return ConstraintReport(
        accel_ratio=ratio.max(axis=0),
        max_line_speed=line_speed,
        max_corner_speed=corner_speed,
        rated_speed=planner.rated_speed,
        corner_speed=planner.corner_speed_limit,
        max_deviation=float(path.polyline.distance(traj.x).max()),
        tolerance=planner.tolerance,
        velocity_step_ratio=step,
        at_limit=at_limit,
    )
