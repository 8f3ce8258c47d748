"""A planning problem: the objective path, the arm and the planner settings, checked together.

The public planners (:func:`~mk3s_control.planner.plan_proposed`,
:func:`~mk3s_control.planner.plan_conventional`,
:func:`~mk3s_control.planner.build_proposed_plan`,
:func:`~mk3s_control.planner.check_constraints`, the toppra comparison in
:mod:`mk3s_control.optimal`) take ``(path, robot, planner)`` as before and
build one :class:`PlanningProblem` at entry; everything below them takes
the problem and checks nothing again.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mk3s_control.exceptions import ParameterError
from mk3s_control.models.kinematics import Arm
from mk3s_control.params import RobotParams, built
from mk3s_control.planner.limits import AccelLimits
from mk3s_control.planner.params import PlannerParams
from mk3s_control.planner.path import ObjectivePath

__all__ = ["PlanningProblem"]


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    """An objective path, the arm that follows it and the planner settings, validated once.

    Parameters
    ----------
    path : ObjectivePath
        Objective path ``O(s)``; its link lengths must be the robot's.
    robot : RobotParams
        The arm: link lengths and the acceleration limits of constraint (5).
    planner : PlannerParams
        ``v_r``, ``v_t``, ``rho``, ``t_s``, via spacing (constraints 6, 7).
    limits : AccelLimits, optional
        The joint acceleration limits the proposed planner plans to,
        derated from ``robot.max_joint_accel`` (possibly with speed, see
        :mod:`~mk3s_control.planner.limits`); default constraint (5) itself.

    Attributes
    ----------
    arm : Arm
        The kinematics of ``robot.link_lengths`` (eq. 1, 2).
    accel_max : ndarray, shape (3,)
        ``thetadd_j^max`` of constraint (5) [rad/s^2], read-only: the one
        place the planners read the acceleration limits from.

    Raises
    ------
    ParameterError
        If an argument has the wrong type, the path's link lengths
        differ from the robot's (by more than 1e-12 m), or ``limits`` is
        derated from other limits than the robot's.

    Examples
    --------
    >>> problem = PlanningProblem(
    ...     ObjectivePath([[0.35, 0, 0.1], [0.41, 0.1, 0.15]]), RobotParams(), PlannerParams()
    ... )
    >>> problem.elbow, problem.accel_max.tolist()
    ('up', [0.72, 0.72, 0.72])
    """

    path: ObjectivePath
    robot: RobotParams
    planner: PlannerParams
    limits: AccelLimits | None = None
    arm: Arm = field(init=False, repr=False)
    accel_max: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name, cls, article in (
            ("path", ObjectivePath, "an"),
            ("robot", RobotParams, "a"),
            ("planner", PlannerParams, "a"),
        ):
            val = getattr(self, name)
            if not isinstance(val, cls):
                raise ParameterError(
                    f"{name} must be {article} {cls.__name__}, got {type(val).__name__}"
                )
        path, robot = self.path, self.robot
        if not np.allclose(path.link_lengths, robot.link_lengths, rtol=0, atol=1e-12):
            raise ParameterError(
                f"path.link_lengths {path.link_lengths} differ from robot.link_lengths "
                f"{robot.link_lengths}"
            )
        accel = np.array(robot.max_joint_accel, dtype=float)
        accel.flags.writeable = False
        if self.limits is None:
            # constraint (5) of a validated robot: built without checking it again
            object.__setattr__(self, "limits", built(AccelLimits, accel_max=robot.max_joint_accel))
        elif not isinstance(self.limits, AccelLimits):
            raise ParameterError(
                f"limits must be an AccelLimits, got {type(self.limits).__name__}"
            )
        elif not np.allclose(self.limits.accel_max, accel, rtol=1e-12, atol=0):
            raise ParameterError(
                f"limits.accel_max {self.limits.accel_max} differ from robot.max_joint_accel "
                f"{robot.max_joint_accel}"
            )
        object.__setattr__(self, "arm", Arm.of(robot))
        object.__setattr__(self, "accel_max", accel)

    @property
    def elbow(self) -> str:
        """Inverse-kinematics branch, the path's (``"up"`` or ``"down"``)."""
        return self.path.elbow
