"""The whole pipeline for one configuration: path -> plan -> compensate -> simulate -> metrics.

This is what ``mk3s-control simulate`` and the report run; from Python::

    result = run_experiment()                 # the chapter's experiment, proposed method
    result.metrics.max_contour_error_m

Acceleration headroom
---------------------
The compensated servo ``T = G F`` overshoots a step by about 10.6 % with the
chapter's gains and poles.  The planner steps a joint's acceleration between
``+qdd_max`` and ``-qdd_max``, so a servo that follows the plan exactly would
demand up to about 1.2 ``qdd_max`` at each switch and eq. (4) would saturate
there, although the plan itself respects constraint (5).  The chapter does
not address this.  With ``accel_headroom = "auto"`` (the default) the
proposed planner plans at ``qdd_max / ||h||_1``, with ``||h||_1`` the L1 norm
of the impulse response of the servo chain (``T`` with the Goto compensator,
``G`` without); by Young's inequality the servo's linear acceleration then
never exceeds ``qdd_max`` in continuous time.  The servo is driven by held
(zero-order-hold) taught data, whose steps add a ripple of about
``Kp Kv |du|`` to the demanded acceleration in every sample interval (8-13 %
of the limit with the chapter's values), so "auto" then plans, simulates the
linear servo and lowers the planning limits by the measured excess until
the sampled demand stays within the limit at both ends of every interval
(at most 6 refinements; ``PlanningError`` otherwise).  ``"none"`` plans at
the limit itself, as the chapter's text reads; a number ``k >= 1`` plans at
``qdd_max / k`` without refinement.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .closed_loop import ClosedLoopResult, evaluate
from .config import Config, ConfigError, default_config
from .exceptions import ParameterError, PlanningError
from .metrics import Metrics, compute_metrics
from .params import RobotParams

__all__ = [
    "ExperimentResult",
    "PlanResult",
    "accel_headroom",
    "plan_experiment",
    "planning_robot",
    "run_experiment",
]


@lru_cache(maxsize=256)
def _chain_l1(kp, kv, kind, mu1, mu2, gamma) -> float:
    from .analysis import impulse_l1_norm
    from .compensator import tracking_tf
    from .servo import servo_tf

    sys = tracking_tf(kp, kv, mu1, mu2, gamma) if kind == "goto" else servo_tf(kp, kv)
    return impulse_l1_norm(sys)


def accel_headroom(config: Config) -> np.ndarray:
    """Factor per joint by which the proposed planner divides the acceleration limits.

    Parameters
    ----------
    config : Config
        Uses ``planner_headroom``, the servo gains, the compensator kind and
        its poles.

    Returns
    -------
    ndarray, shape (3,)
        ``||h_j||_1`` for ``"auto"``, ones for ``"none"``, the given number
        otherwise; always ``>= 1``.

    Notes
    -----
    See the module docstring; eq. (4), (5) and (16).
    """
    mode = config.accel_headroom
    if mode == "none":
        return np.ones(3)
    if mode != "auto":
        return np.full(3, float(mode))
    r, p = config.robot, config.poles
    return np.array(
        [
            max(1.0, _chain_l1(kp, kv, config.compensator, p.mu1, p.mu2, p.gamma))
            for kp, kv in zip(r.position_gain, r.velocity_gain, strict=True)
        ]
    )


def planning_robot(config: Config, method: str) -> RobotParams:
    """Return the robot parameters the planner plans with (limits reduced by the headroom).

    Parameters
    ----------
    config : Config
        The run configuration.
    method : {"proposed", "conventional"}
        The conventional planner ignores acceleration limits, so it gets
        ``config.robot`` unchanged.

    Returns
    -------
    RobotParams
    """
    if method == "conventional":
        return config.robot
    limits = np.asarray(config.robot.max_joint_accel) / accel_headroom(config)
    return config.robot.replace(max_joint_accel=tuple(limits))


@dataclass(frozen=True, eq=False)
class ExperimentResult:
    """Everything one run of the pipeline produced.

    Attributes
    ----------
    config : Config
        The configuration run.
    method : str
        ``"proposed"`` or ``"conventional"``.
    path : ObjectivePath
        The objective path.
    planning_robot : RobotParams
        The limits the planner used (see :func:`planning_robot`).
    trajectory : Trajectory
        The planned joint trajectory.
    constraints : ConstraintReport
        The plan checked against (5)-(7) with the planning limits.
    closed_loop : ClosedLoopResult
        Taught data and the servos' response.
    metrics : Metrics
        Figures of merit of the response.
    """

    config: Config
    method: str
    path: object
    planning_robot: RobotParams
    trajectory: object
    constraints: object
    closed_loop: ClosedLoopResult
    metrics: Metrics


@dataclass(frozen=True, eq=False)
class PlanResult:
    """The planning half of the pipeline.

    Attributes
    ----------
    config : Config
        The configuration.
    method : str
        ``"proposed"`` or ``"conventional"``.
    path : ObjectivePath
        The objective path.
    planning_robot : RobotParams
        The limits the planner used (see :func:`planning_robot`).
    trajectory : Trajectory
        The planned joint trajectory.
    constraints : ConstraintReport
        The plan checked against (5)-(7) with the planning limits.
    taught : ndarray, shape (n, 3)
        Taught data for the trajectory [rad] (the configured compensator).
    """

    config: Config
    method: str
    path: object
    planning_robot: RobotParams
    trajectory: object
    constraints: object
    taught: np.ndarray


def plan_experiment(config: Config | None = None, method: str | None = None) -> PlanResult:
    """Plan one configuration and compute its taught data (no simulation).

    Parameters
    ----------
    config : Config, optional
        Default: the chapter's experiment.
    method : {"proposed", "conventional"}, optional
        Overrides ``config.method``.

    Returns
    -------
    PlanResult

    Raises
    ------
    ParameterError
        For invalid settings; ``UnreachableError`` for points outside the
        workspace; ``PlanningError`` if no plan exists.

    Notes
    -----
    Section 3 (planning) and 3.4 (compensation) of the chapter.
    """
    from .closed_loop import taught_data
    from .planner import ObjectivePath, check_constraints, plan_trajectory

    config = default_config() if config is None else config
    if not isinstance(config, Config):
        raise ParameterError(f"config must be a Config, got {type(config).__name__}")
    method = config.method if method is None else method
    if method not in ("proposed", "conventional"):
        raise ConfigError(f"method must be 'proposed' or 'conventional', got {method!r}")
    path = ObjectivePath(config.points, config.robot.link_lengths, elbow=config.elbow)
    robot_plan = planning_robot(config, method)
    for _ in range(_MAX_REFINE + 1):
        traj = plan_trajectory(path, robot_plan, config.planner, method=method)
        taught = taught_data(
            traj.q, traj.sample_time, config.robot, kind=config.compensator, poles=config.poles
        )
        if method == "conventional" or config.accel_headroom != "auto":
            break
        excess = _sampled_demand_excess(taught, traj.sample_time, config.robot)
        if np.all(excess <= 1.0):
            break
        limits = np.asarray(robot_plan.max_joint_accel) / np.maximum(excess * _REFINE_MARGIN, 1.0)
        robot_plan = robot_plan.replace(max_joint_accel=tuple(limits))
    else:
        raise PlanningError(
            f"accel_headroom='auto' did not converge in {_MAX_REFINE} refinements: the sampled "
            f"servo still demands {excess.max():.3f} times the acceleration limit"
        )
    return PlanResult(
        config=config,
        method=method,
        path=path,
        planning_robot=robot_plan,
        trajectory=traj,
        constraints=check_constraints(traj, path, robot_plan, config.planner),
        taught=taught,
    )


_MAX_REFINE = 6
_REFINE_MARGIN = 1.002


def _sampled_demand_excess(taught, dt, robot) -> np.ndarray:
    """Max |demand| / limit per joint of the linear (unsaturated) servo driven by ``taught``.

    The demand is taken at both ends of every sample interval, so the ripple
    of the held input (``Kp Kv |du|`` per sample) is included.
    """
    from .simulate import simulate_servos

    u = np.vstack([taught, np.repeat(taught[-1:], 5, axis=0)])
    resp = simulate_servos(u, dt, robot.position_gain, robot.velocity_gain, np.inf)
    peak = np.maximum(np.abs(resp.demand), np.abs(resp.demand_end)).max(axis=0)
    return peak / np.asarray(robot.max_joint_accel)


def run_experiment(config: Config | None = None, method: str | None = None) -> ExperimentResult:
    """Plan, compensate, simulate and measure one configuration.

    Parameters
    ----------
    config : Config, optional
        Default: the chapter's experiment (:func:`~mk3s_control.config.default_config`).
    method : {"proposed", "conventional"}, optional
        Overrides ``config.method``.

    Returns
    -------
    ExperimentResult

    Raises
    ------
    ParameterError
        For invalid settings; ``UnreachableError`` for points outside the
        workspace; ``PlanningError`` if no plan exists.

    Notes
    -----
    Sections 3 and 4 of the chapter, end to end.
    """
    plan = plan_experiment(config, method)
    config = plan.config
    loop = evaluate(
        plan.trajectory,
        plan.path,
        config.robot,
        compensator=config.compensator,
        poles=config.poles,
        real_robot=config.real_robot,
        settle_time=config.settle_time,
        engine=config.engine,
    )
    return ExperimentResult(
        config=config,
        method=plan.method,
        path=plan.path,
        planning_robot=plan.planning_robot,
        trajectory=plan.trajectory,
        constraints=plan.constraints,
        closed_loop=loop,
        metrics=compute_metrics(loop, plan.path),
    )
