"""Trajectory planners of the chapter (section 3) and the conventional baseline (section 4.1).

Pipeline: ``ObjectivePath`` (the crude path ``O(s)``) ->
``plan_proposed`` or ``plan_conventional`` (a :class:`~mk3s_control.trajectory.Trajectory`
sampled every ``t_s``) -> ``check_constraints`` (constraints 5-7)::

    path = ObjectivePath([(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3)])
    traj = plan_trajectory(path)            # method="proposed"
    report = check_constraints(traj, path, RobotParams(), PlannerParams())

Layer 3.  May import the base modules of :mod:`mk3s_control`,
:mod:`mk3s_control.io` and :mod:`mk3s_control.models`; nothing above.
"""

from __future__ import annotations

from mk3s_control.choices import METHODS
from mk3s_control.exceptions import ParameterError, PlanningError
from mk3s_control.params import RobotParams
from mk3s_control.planner.constraints import AtLimitInterval, ConstraintReport, check_constraints
from mk3s_control.planner.conventional import plan_conventional
from mk3s_control.planner.corners import (
    CornerGeometry,
    CornerSampling,
    chapter_corner,
    tangent_corner,
)
from mk3s_control.planner.limits import AccelLimits
from mk3s_control.planner.lines import LinePlan
from mk3s_control.planner.params import PlannerParams
from mk3s_control.planner.path import ObjectivePath
from mk3s_control.planner.problem import PlanningProblem
from mk3s_control.planner.proposed import ProposedPlan, build_proposed_plan, plan_proposed
from mk3s_control.planner.topp import SpeedProfile
from mk3s_control.trajectory import Trajectory

__all__ = [
    "AccelLimits",
    "AtLimitInterval",
    "ConstraintReport",
    "CornerGeometry",
    "CornerSampling",
    "LinePlan",
    "ObjectivePath",
    "PlannerParams",
    "PlanningError",
    "PlanningProblem",
    "ProposedPlan",
    "SpeedProfile",
    "build_proposed_plan",
    "chapter_corner",
    "check_constraints",
    "plan_conventional",
    "plan_proposed",
    "plan_trajectory",
    "tangent_corner",
]

_DEFAULT_ROBOT = RobotParams()
_DEFAULT_PLANNER = PlannerParams()


def plan_trajectory(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
    method: str = "proposed",
    limits: AccelLimits | None = None,
) -> Trajectory:
    """Plan a trajectory along ``path`` with the proposed or the conventional method.

    Parameters
    ----------
    path : ObjectivePath
        Objective path ``O(s)``.
    robot : RobotParams, default RobotParams()
        The arm.
    planner : PlannerParams, default PlannerParams()
        Planner settings.
    method : {"proposed", "conventional"}, default "proposed"
        :func:`plan_proposed` (section 3) or :func:`plan_conventional`
        (uniform speed, section 4.1).
    limits : AccelLimits, optional
        The proposed planner's acceleration limits, derated from
        ``robot.max_joint_accel`` (:class:`AccelLimits`); default
        constraint (5) itself.  The conventional planner has none.

    Returns
    -------
    Trajectory

    Raises
    ------
    ParameterError
        For an unknown ``method`` or invalid arguments.
    PlanningError
        If the proposed planner finds no plan (see :func:`plan_proposed`).
    """
    if method not in METHODS:
        raise ParameterError(f"method must be one of {METHODS}, got {method!r}")
    if method == "proposed":
        return plan_proposed(path, robot, planner, limits)
    return plan_conventional(path, robot, planner)
