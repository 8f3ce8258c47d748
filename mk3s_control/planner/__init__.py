"""Trajectory planners of the chapter (section 3) and the conventional baseline (section 4.1).

Pipeline: ``ObjectivePath`` (the crude path ``O(s)``) ->
``plan_proposed`` or ``plan_conventional`` (a :class:`~mk3s_control.trajectory.Trajectory`
sampled every ``t_s``) -> ``check_constraints`` (constraints 5-7)::

    path = ObjectivePath([(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3)])
    traj = plan_trajectory(path)            # method="proposed"
    report = check_constraints(traj, path, RobotParams(), PlannerParams())
"""

from __future__ import annotations

from ..choices import METHODS
from ..exceptions import ParameterError, PlanningError
from ..params import RobotParams
from ..trajectory import Trajectory
from .constraints import AtLimitInterval, ConstraintReport, check_constraints
from .conventional import plan_conventional
from .corners import CornerGeometry, CornerSampling, chapter_corner, tangent_corner
from .lines import LinePlan
from .params import PlannerParams
from .path import ObjectivePath
from .problem import PlanningProblem
from .proposed import ProposedPlan, build_proposed_plan, plan_proposed

__all__ = [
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
        return plan_proposed(path, robot, planner)
    return plan_conventional(path, robot, planner)
