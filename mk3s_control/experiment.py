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
(at most 6 refinements; ``PlanningError`` otherwise).  The same overshoot
lifts the end effector's speed about 0.8 % above ``v_r`` after each
acceleration piece; ``speed_headroom = "auto"`` (default) lowers the
planned rated and corner speeds in the same loop until the simulated
nominal speed stays within ``v_r`` (and ``v_t`` while the end effector is
on an arc).  ``"none"`` plans at
the limit itself, as the chapter's text reads; a number ``k >= 1`` plans at
``qdd_max / k`` without refinement.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .choices import METHODS
from .closed_loop import ClosedLoopResult, evaluate
from .config import Config, ConfigError, default_config
from .exceptions import ParameterError, PlanningError
from .limits import check_finite_response, check_plan_size, check_work
from .metrics import Metrics, compute_metrics
from .params import RobotParams

__all__ = [
    "servo_error_estimate",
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

    if kind in ("inverse", "zpetc"):
        return 1.0  # the nominal servo follows the plan itself: T = 1 in continuous time
    sys = tracking_tf(kp, kv, mu1, mu2, gamma) if kind == "goto" else servo_tf(kp, kv)
    return impulse_l1_norm(sys)


def accel_headroom(config: Config) -> np.ndarray:
    """Factor per joint by which the proposed planner divides the acceleration limits.

    Parameters
    ----------
    config : Config
        Uses ``[planner] accel_headroom``, the servo gains, the compensator
        kind and its poles.

    Returns
    -------
    ndarray, shape (3,)
        ``||h_j||_1`` for ``"auto"``, ones for ``"none"``, the given number
        otherwise; always ``>= 1``.

    Notes
    -----
    See the module docstring; eq. (4), (5) and (16).
    """
    mode = config.planner.accel_headroom
    if mode == "none":
        return np.ones(3)
    if mode != "auto":
        return np.full(3, float(mode))
    s, p = config.servo, config.poles
    return np.array(
        [
            max(1.0, _chain_l1(kp, kv, config.compensator.kind, p.mu1, p.mu2, p.gamma))
            for kp, kv in zip(s.position_gain, s.velocity_gain, strict=True)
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
        ``config.robot_params`` unchanged.

    Returns
    -------
    RobotParams
    """
    robot = config.robot_params
    if method == "conventional":
        return robot
    limits = np.asarray(robot.max_joint_accel) / accel_headroom(config)
    return robot.replace(max_joint_accel=tuple(limits))


@dataclass(frozen=True, eq=False)
class ExperimentResult:
    """Everything one run of the pipeline produced.

    Attributes
    ----------
    plan : PlanResult
        The planning half (trajectory, taught data, planner settings used,
        servo share, ...).
    closed_loop : ClosedLoopResult
        Taught data and the servos' response.
    metrics : Metrics
        Figures of merit of the response.
    config, method, path, planning_robot, trajectory, constraints
        Read through to ``plan`` (see :class:`PlanResult`).
    """

    plan: PlanResult
    closed_loop: ClosedLoopResult
    metrics: Metrics

    @property
    def config(self) -> Config:
        """The configuration run."""
        return self.plan.config

    @property
    def method(self) -> str:
        """``"proposed"`` or ``"conventional"``."""
        return self.plan.method

    @property
    def path(self):
        """The objective path (ObjectivePath)."""
        return self.plan.path

    @property
    def planning_robot(self) -> RobotParams:
        """The limits the planner used (see :func:`planning_robot`)."""
        return self.plan.planning_robot

    @property
    def trajectory(self):
        """The planned joint trajectory (Trajectory)."""
        return self.plan.trajectory

    @property
    def constraints(self):
        """The plan checked against (5)-(7) with the planning limits (ConstraintReport)."""
        return self.plan.constraints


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
    planning_tolerance : float
        The tolerance the planner used [m]: ``rho`` less the servo's share.
    planner_params : PlannerParams or None
        The planner settings actually used (tolerance, rated and corner
        speeds after the headroom and budget refinements).
    servo_share : float
        Share of ``rho`` reserved for the servo's error (``error_budget``).
    """

    config: Config
    method: str
    path: object
    planning_robot: RobotParams
    trajectory: object
    constraints: object
    taught: np.ndarray
    planning_tolerance: float = float("nan")
    servo_share: float = 0.0
    planner_params: object = None


def plan_experiment(config: Config | None = None, method: str | None = None) -> PlanResult:
    """Plan one configuration and compute its taught data (no simulation).

    Parameters
    ----------
    config : Config, optional
        Default: the chapter's experiment.
    method : {"proposed", "conventional"}, optional
        Overrides ``config.planner.method``.

    Returns
    -------
    PlanResult

    Raises
    ------
    ParameterError
        For invalid settings; ``UnreachableError`` for points outside the
        workspace; ``PlanningError`` if no plan exists; ``LimitError`` if
        the run's estimated size exceeds the limits of
        :mod:`mk3s_control.limits`.

    Notes
    -----
    Section 3 (planning) and 3.4 (compensation) of the chapter.
    """
    from .planner import ObjectivePath, check_constraints

    config = default_config() if config is None else config
    if not isinstance(config, Config):
        raise ParameterError(f"config must be a Config, got {type(config).__name__}")
    method = config.planner.method if method is None else method
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
    check_work(config, method)  # refuses a run too large before anything is allocated
    path = ObjectivePath(config.path.points, config.robot.link_lengths, elbow=config.robot.elbow)
    budget = config.planner.error_budget
    rho = config.planner.tolerance
    if method == "conventional" or budget == "none":
        share = 0.0
    elif budget == "auto":
        share = None
    else:
        share = float(budget)
    if share is not None:
        planner = config.planner_params.replace(tolerance=rho * (1.0 - share))
        robot_plan, planner, traj, taught = _plan_with_headroom(config, path, method, planner)
    else:
        planner, robot_plan, traj, taught, share = _plan_with_auto_budget(config, path)
    return PlanResult(
        config=config,
        method=method,
        path=path,
        planning_robot=robot_plan,
        trajectory=traj,
        constraints=check_constraints(traj, path, robot_plan, planner),
        taught=taught,
        planning_tolerance=planner.tolerance,
        servo_share=share,
        planner_params=planner,
    )


def _plan_with_headroom(config, path, method, planner):
    """Plan and compensate, refining the planning limits for the nominal closed loop.

    With ``accel_headroom = "auto"`` the acceleration limits are lowered
    until the sampled servo demand fits; with ``speed_headroom = "auto"``
    the rated and corner speeds are lowered until the simulated end
    effector's speed stays within the nominal ``v_r`` and ``v_t``.
    Returns ``(robot_plan, planner_plan, trajectory, taught)``.
    """
    from .closed_loop import nearest_labels, taught_data
    from .kinematics import end_effector_velocity
    from .planner import plan_trajectory

    robot = config.robot_params
    robot_plan = planning_robot(config, method)
    plan = planner
    refine_accel = method == "proposed" and config.planner.accel_headroom == "auto"
    refine_speed = method == "proposed" and config.planner.speed_headroom == "auto"
    for _ in range(_MAX_REFINE + 1):
        traj = plan_trajectory(path, robot_plan, plan, method=method)
        taught = taught_data(
            traj.q,
            traj.sample_time,
            robot,
            kind=config.compensator.kind,
            poles=config.poles,
            qd=traj.qd,
            qdd=traj.qdd,
        )
        if not (refine_accel or refine_speed):
            return robot_plan, plan, traj, taught
        resp = _linear_response(taught, traj.sample_time, robot)
        done = True
        if refine_accel:
            peak = np.maximum(np.abs(resp.demand), np.abs(resp.demand_end)).max(axis=0)
            excess = peak / np.asarray(robot.max_joint_accel)
            if np.any(excess > 1.0):
                done = False
                limits = np.asarray(robot_plan.max_joint_accel) / np.maximum(
                    excess * _REFINE_MARGIN, 1.0
                )
                robot_plan = robot_plan.replace(max_joint_accel=tuple(limits))
        if refine_speed:
            links = robot.link_lengths
            speed = np.linalg.norm(end_effector_velocity(resp.theta, resp.thetad, links), axis=1)
            on_arc = np.char.startswith(nearest_labels(traj, _fk(resp.theta, links)), "corner")
            line_excess = speed.max() / planner.rated_speed
            arc_excess = (speed[on_arc].max() if on_arc.any() else 0.0) / (
                planner.corner_speed_limit
            )
            changes = {}
            if line_excess > 1.0:
                changes["rated_speed"] = plan.rated_speed / (line_excess * _REFINE_MARGIN)
            if arc_excess > 1.0 and plan.corner_speed != "auto":
                changes["corner_speed"] = plan.corner_speed / (arc_excess * _REFINE_MARGIN)
            if changes:
                done = False
                rated = changes.get("rated_speed", plan.rated_speed)
                if plan.corner_speed != "auto":
                    changes["corner_speed"] = min(
                        changes.get("corner_speed", plan.corner_speed), rated
                    )
                plan = plan.replace(**changes)
        if done:
            return robot_plan, plan, traj, taught
    raise PlanningError(
        f"the acceleration/speed headroom did not converge in {_MAX_REFINE} refinements"
    )


def _fk(theta, links):
    from .kinematics import forward_kinematics

    return forward_kinematics(theta, links)


def _linear_response(taught, dt, robot):
    """Simulate the nominal servo without saturation driven by ``taught`` (and 5 rest samples)."""
    from .simulate import simulate_servos

    u = np.vstack([taught, np.repeat(taught[-1:], 5, axis=0)])
    return simulate_servos(u, dt, robot.position_gain, robot.velocity_gain, np.inf)


#: With error_budget = "auto" the simulated max contour error must stay below
#: (1 - _BUDGET_MARGIN) rho.
_BUDGET_MARGIN = 0.05
#: Largest share of rho the servo may take before the path has no room left.
_MAX_SERVO_SHARE = 0.9


def servo_error_estimate(config: Config, trajectory) -> float:
    """Estimate the servo's contour error on the arcs of a plan [m].

    Parameters
    ----------
    config : Config
        Gains, compensator and poles of the (real) servos.
    trajectory : Trajectory
        The planned trajectory (arcs labelled ``corner*``).

    Returns
    -------
    float
        The largest tracking error of the servo chains ``H_j`` (``T_j``
        with the Goto compensator, ``G_j`` without, 1 for the model
        inverses) on a circle of each arc's radius ``r`` at its speed
        ``v``; ``max_arcs r |1 - H(j v / r)|`` when all joints are alike.

    Notes
    -----
    The first-order estimate behind ``error_budget = "auto"``; the plan is
    then checked by simulation.  Each joint's chain uses that joint's gains
    (:func:`~mk3s_control.closed_loop.arc_error_estimate`).  Uses eq. (2),
    (4), (16) and the arc geometry of section 3.2.
    """
    from .closed_loop import arc_error_estimate

    return arc_error_estimate(
        trajectory,
        config.robot_params,
        compensator=config.compensator.kind,
        poles=config.poles,
        real_robot=config.real_robot_params,
    )


def _plan_with_auto_budget(config, path):
    from .closed_loop import evaluate

    rho = config.planner.tolerance
    share = None
    for _ in range(_MAX_REFINE + 1):
        if share is None:
            planner = config.planner_params.replace(tolerance=rho)
            _, _, traj, _ = _plan_with_headroom(config, path, "proposed", planner)
            share = min(
                servo_error_estimate(config, traj) / rho + _BUDGET_MARGIN, _MAX_SERVO_SHARE
            )
        planner = config.planner_params.replace(tolerance=rho * (1.0 - share))
        robot_plan, planner, traj, taught = _plan_with_headroom(config, path, "proposed", planner)
        loop = evaluate(
            traj,
            path,
            config.robot_params,
            compensator=config.compensator.kind,
            poles=config.poles,
            real_robot=config.real_robot_params,
            settle_time=config.simulation.settle_time,
        )
        error = float(loop.contour_error.max())
        target = (1.0 - _BUDGET_MARGIN) * rho
        if error <= target:
            return planner, robot_plan, traj, taught, share
        share += 1.1 * (error - target) / rho
        if share >= _MAX_SERVO_SHARE:
            raise PlanningError(
                f"error_budget='auto' leaves no room for the path: the servo alone needs "
                f"{share:.0%} of the tolerance rho = {rho:g} m (simulated error {error:.3g} m)"
            )
    raise PlanningError(f"error_budget='auto' did not converge in {_MAX_REFINE} refinements")


_MAX_REFINE = 6
_REFINE_MARGIN = 1.002


def run_experiment(config: Config | None = None, method: str | None = None) -> ExperimentResult:
    """Plan, compensate, simulate and measure one configuration.

    Parameters
    ----------
    config : Config, optional
        Default: the chapter's experiment (:func:`~mk3s_control.config.default_config`).
    method : {"proposed", "conventional"}, optional
        Overrides ``config.planner.method``.

    Returns
    -------
    ExperimentResult

    Raises
    ------
    ParameterError
        For invalid settings; ``UnreachableError`` for points outside the
        workspace; ``PlanningError`` if no plan exists; ``LimitError`` if
        the run (estimated before planning, counted before simulating)
        exceeds the limits of :mod:`mk3s_control.limits`.

    Notes
    -----
    Sections 3 and 4 of the chapter, end to end.
    """
    plan = plan_experiment(config, method)
    config = plan.config
    check_plan_size(config, plan.trajectory)
    loop = evaluate(
        plan.trajectory,
        plan.path,
        config.robot_params,
        compensator=config.compensator.kind,
        poles=config.poles,
        real_robot=config.real_robot_params,
        settle_time=config.simulation.settle_time,
        engine=config.simulation.engine,
    )
    check_finite_response(config, loop)
    return ExperimentResult(plan=plan, closed_loop=loop, metrics=compute_metrics(loop, plan.path))
