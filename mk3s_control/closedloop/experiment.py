"""The whole pipeline for one configuration: path -> plan -> compensate -> simulate -> metrics.

This is what ``mk3s-control simulate`` and the report run; from Python::

    result = run_experiment()                 # the chapter's experiment, proposed method
    result.metrics.max_contour_error_m

Closed-loop headroom
--------------------
A plan that meets constraint (5) can still saturate eq. (4): the servo that
executes it demands more than the plan's acceleration (the held taught
data's ripple, about ``Kp Kv |thetad| t_s / 2``, and with the Goto
compensator the 10.6 % overshoot of ``T = G F``).  With ``accel_headroom =
"auto"`` (the default) the proposed planner plans each joint against a
derated, speed-dependent limit and the plan is checked by simulation: no
saturation at any instant, contour error within ``rho``, speed within
``v_r`` and ``v_t``; on a failed check it is re-planned with the limits,
speeds or tolerance lowered by the measured excess
(:mod:`mk3s_control.closedloop.headroom`).  ``"none"`` plans at the limit itself, as
the chapter's text reads; a number ``k >= 1`` plans at ``qdd_max / k``
without a check.  ``speed_headroom = "auto"`` (default) checks (6) on the
simulated robot and lowers the planned speeds if needed.

The default compensator is the model inverse (``compensator.kind =
"inverse"``, averaged over each held sample): its chain has ``T = 1``, so
no margin for overshoot is needed and the plan runs within about 1.4 % of
the time-optimal motion at the true limits.  Goto's eq. (16) (``"goto"``)
overshoots an acceleration step by 10.6 % and needs ``limit / 1.21``;
limited-jerk transitions do not remove that (``T``'s zero at -31 rad/s is
slow), so with it the motion takes about 9 % longer.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from mk3s_control.choices import METHODS
from mk3s_control.closedloop.headroom import accel_headroom
from mk3s_control.closedloop.limits import check_finite_response, check_plan_size, check_work
from mk3s_control.closedloop.loop import ClosedLoopResult, evaluate
from mk3s_control.closedloop.metrics import Metrics, compute_metrics
from mk3s_control.config import Config, ConfigError, default_config
from mk3s_control.exceptions import ParameterError, PlanningError
from mk3s_control.params import RobotParams, built

if TYPE_CHECKING:
    import control

    from mk3s_control.closedloop.headroom import ClosedLoopCheck
    from mk3s_control.planner import AccelLimits, ObjectivePath, PlannerParams
    from mk3s_control.planner.constraints import ConstraintReport
    from mk3s_control.trajectory import Trajectory

#: Debug lines (``mk3s-control -vv``): what was planned and simulated, and how long it took.
_log = logging.getLogger(__name__)

__all__ = [
    "servo_error_estimate",
    "ExperimentResult",
    "PlanResult",
    "accel_headroom",
    "plan_experiment",
    "planning_limits",
    "planning_robot",
    "run_experiment",
    "servo_variants",
]


def servo_variants(config: Config) -> list[RobotParams]:
    """Return the servos a proposed plan is checked on: the nominal model and its gain box.

    Parameters
    ----------
    config : Config
        The run configuration.

    Returns
    -------
    list of RobotParams
        ``[config.robot_params]``, followed with ``[planner]
        gain_uncertainty = g > 0`` by the box's 64 corner servos
        (:func:`~mk3s_control.closedloop.gain_box.gain_box`); the limits of
        :func:`planning_limits` and the closed-loop check cover them all,
        and the search between the corners adds the worst servos it finds
        (:func:`~mk3s_control.closedloop.robust.plan_in_box`).
    """
    from mk3s_control.closedloop.gain_box import box_corners
    from mk3s_control.closedloop.robust import gain_uncertainty

    nominal = config.robot_params
    g = gain_uncertainty(config)
    if not g:
        return [nominal]
    return [nominal] + box_corners(nominal, g)


def planning_limits(config: Config, method: str = "proposed") -> AccelLimits:
    """Return the acceleration limits the planner starts from (before any re-plan).

    Parameters
    ----------
    config : Config
        The run configuration.
    method : {"proposed", "conventional"}, default "proposed"
        The conventional planner ignores acceleration limits.

    Returns
    -------
    AccelLimits
        ``"auto"``: :func:`~mk3s_control.closedloop.headroom.headroom_limits` for the
        compensator and the servos of :func:`servo_variants`; ``"none"``:
        constraint (5); a number ``k``: ``qdd_max / k``.

    Notes
    -----
    Eq. (4), (5), (16); see :mod:`mk3s_control.closedloop.headroom`.
    """
    from mk3s_control.closedloop.headroom import headroom_limits
    from mk3s_control.planner import AccelLimits

    robot = config.robot_params
    mode = config.planner.accel_headroom
    if method == "conventional" or mode == "none":
        return built(AccelLimits, accel_max=robot.max_joint_accel)  # a validated robot's
    if mode != "auto":
        return built(AccelLimits, accel_max=robot.max_joint_accel, scale=(1.0 / float(mode),) * 3)
    return headroom_limits(
        robot,
        servo_variants(config),
        config.compensator.kind,
        config.poles,
        config.planner.sample_time,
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
        ``max_joint_accel`` lowered to the static part of
        :func:`planning_limits` (the limit at rest; "auto" lowers it further
        with the joint speed).
    """
    robot = config.robot_params
    if method == "conventional":
        return robot
    return robot.derive(max_joint_accel=planning_limits(config, method).static)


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
    def path(self) -> ObjectivePath:
        """The objective path (ObjectivePath)."""
        return self.plan.path

    @property
    def planning_robot(self) -> RobotParams:
        """The limits the planner used (see :func:`planning_robot`)."""
        return self.plan.planning_robot

    @property
    def trajectory(self) -> Trajectory:
        """The planned joint trajectory (Trajectory)."""
        return self.plan.trajectory

    @property
    def constraints(self) -> ConstraintReport:
        """The plan checked against (5)-(7) with the planning limits (ConstraintReport)."""
        return self.plan.constraints

    def to_timeresponse(self) -> control.TimeResponseData:
        """Return the closed-loop run as ``control.TimeResponseData`` (signals named).

        Returns
        -------
        control.TimeResponseData
            See :meth:`~mk3s_control.closedloop.loop.ClosedLoopResult.to_timeresponse`.
        """
        return self.closed_loop.to_timeresponse()

    def __repr__(self) -> str:
        from mk3s_control.config.digest import config_digest
        from mk3s_control.display import short_repr

        m = self.metrics
        return short_repr(
            "ExperimentResult",
            {
                "method": self.method,
                "compensator": self.config.compensator.kind,
                "samples": len(self.trajectory),
                "motion_time_s": m.motion_time_s,
                "max_contour_error_m": m.max_contour_error_m,
                "saturated_fraction": m.saturated_fraction,
                "config": f"<{config_digest(self.config)}>",
            },
        )

    def _repr_html_(self) -> str:
        from mk3s_control.closedloop.metrics import SUMMARY_ROWS
        from mk3s_control.config.digest import config_digest
        from mk3s_control.display import html_table

        rows = [(label, fn(self.metrics)) for label, fn in SUMMARY_ROWS]
        rho = self.config.planner.tolerance
        return html_table(
            ("figure of merit", self.method),
            rows,
            caption=f"ExperimentResult: {self.method} planner, {self.config.compensator.kind} "
            f"compensator, tolerance {1e3 * rho:g} mm, configuration {config_digest(self.config)}",
        )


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
    accel_limits : AccelLimits or None
        The acceleration limits planned to (derated, possibly with the joint
        speed); None for the conventional planner.
    check : ClosedLoopCheck or None
        The closed-loop check the plan passed (None where none ran).
    refinements : int
        Re-plans the closed-loop check needed.
    fallbacks : tuple of str
        Via-point runs of the proposed plan cut where they would have left
        the tube, the rest of their line planned by the time-optimal pass
        (:attr:`~mk3s_control.planner.proposed.ProposedPlan.fallbacks`);
        empty for the conventional planner.
    stop_points : tuple of int
        Indices into the path's points at which the proposed plan rests
        (:func:`~mk3s_control.closedloop.metrics.path_stop_points`); empty
        for the conventional planner, which runs through its corners.
    """

    config: Config
    method: str
    path: ObjectivePath
    planning_robot: RobotParams
    trajectory: Trajectory
    constraints: ConstraintReport
    taught: np.ndarray
    planning_tolerance: float = float("nan")
    servo_share: float = 0.0
    planner_params: PlannerParams | None = None
    accel_limits: AccelLimits | None = None
    check: ClosedLoopCheck | None = None
    refinements: int = 0
    fallbacks: tuple = ()
    stop_points: tuple = ()

    def __repr__(self) -> str:
        from mk3s_control.display import short_repr

        return short_repr(
            "PlanResult",
            {
                "method": self.method,
                "samples": len(self.trajectory),
                "duration": self.trajectory.duration,
                "constraints_ok": bool(self.constraints.ok),
                "servo_share": self.servo_share,
            },
        )


def plan_experiment(
    config: Config | None = None,
    method: str | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> PlanResult:
    """Plan one configuration and compute its taught data (no simulation).

    Parameters
    ----------
    config : Config, optional
        Default: the chapter's experiment.
    method : {"proposed", "conventional"}, optional
        Overrides ``config.planner.method``.
    progress : callable, optional
        ``progress(done, total)`` after each straight line of each plan and
        re-plan of the proposed planner (the command line's progress bar);
        never called by the conventional planner.

    Returns
    -------
    PlanResult

    Raises
    ------
    ParameterError
        For invalid settings; ``UnreachableError`` for points outside the
        workspace; ``PlanningError`` if no plan exists; ``LimitError`` if
        the run's estimated size exceeds the limits of
        :mod:`mk3s_control.closedloop.limits`.

    Notes
    -----
    Section 3 (planning) and 3.4 (compensation) of the chapter.
    """
    from mk3s_control.closedloop.loop import plan_taught_data
    from mk3s_control.planner import check_constraints, plan_conventional

    config = default_config() if config is None else config
    if not isinstance(config, Config):
        raise ParameterError(f"config must be a Config, got {type(config).__name__}")
    method = config.planner.method if method is None else method
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
    if progress is not None and not callable(progress):
        raise ParameterError(f"progress must be callable or None, got {progress!r}")
    check_work(config, method)  # refuses a run too large before anything is allocated
    path = _objective_path(config.path_points, config.robot.link_lengths, config.robot.elbow)
    if method == "conventional":
        traj = plan_conventional(path, config.robot_params, config.planner_params)
        limits, planner, share, check, refinements = None, config.planner_params, 0.0, None, 0
        fallbacks: tuple = ()
        stops: tuple = ()
        constraints = check_constraints(traj, path, config.robot_params, planner)
    else:
        traj, limits, planner, share, check, refinements, fallbacks, stops = _plan_proposed(
            config, path, progress
        )
        constraints = check_constraints(traj, path, config.robot_params, planner, limits)
    robot_plan = config.robot_params
    if limits is not None:
        robot_plan = robot_plan.derive(max_joint_accel=limits.static)
    if check is not None:
        # the nominal check's run computed it (with the settling samples after it: the plan
        # ends at rest, so its own samples' taught data are the same)
        taught = check.runs[0].loop.u[: len(traj)]
    else:
        taught = plan_taught_data(traj, config.robot_params, config.compensator.kind, config.poles)
    return PlanResult(
        config=config,
        method=method,
        path=path,
        planning_robot=robot_plan,
        trajectory=traj,
        constraints=constraints,
        taught=taught,
        planning_tolerance=planner.tolerance,
        servo_share=share,
        planner_params=planner,
        accel_limits=limits,
        check=check,
        refinements=refinements,
        fallbacks=fallbacks,
        stop_points=stops,
    )


@lru_cache(maxsize=64)
def _objective_path(points, link_lengths, elbow):
    """Return the validated objective path of a configuration (cached: a sweep reuses it).

    Its workspace check minimises the distance from the singular sets along
    every segment, which costs as much as planning a line.
    """
    from mk3s_control.planner import ObjectivePath

    return ObjectivePath(points, link_lengths, elbow=elbow)


def _plan_proposed(config: Config, path: ObjectivePath, progress=None) -> tuple:
    """Plan with the configured headroom and error budget, checked in closed loop if "auto".

    Returns ``(trajectory, limits, planner, servo_share, check, refinements, fallbacks,
    stop_points)``.
    """
    from mk3s_control.closedloop.headroom import plan_closed_loop, sample_plan
    from mk3s_control.closedloop.robust import gain_uncertainty, plan_in_box, refusal
    from mk3s_control.planner import build_proposed_plan

    p = config.planner
    rho = p.tolerance
    g = gain_uncertainty(config)
    auto = p.accel_headroom == "auto"
    # with a gain box any headroom is where the limits start: the box's closed-loop check
    # lowers them further wherever a servo of the box would saturate (issue 19)
    refine_accel = auto or (g is not None and g > 0)
    limits = planning_limits(config)
    target = rho
    servos = servo_variants(config)
    if p.error_budget == "none":
        share = 0.0
    elif p.error_budget == "auto":
        first = sample_plan(
            build_proposed_plan(
                path, config.robot_params, config.planner_params, limits, progress=progress
            ),
            int(config.simulation.max_samples),
            config.simulation.settle_time,
        )
        estimate = max(_budget_estimate(config, first, s) for s in [None] + servos[1:]) / rho
        share = min(estimate + _BUDGET_MARGIN, _MAX_SERVO_SHARE)
        target = (1.0 - _BUDGET_MARGIN) * rho
    else:
        share = float(p.error_budget)
    if p.error_budget == "auto" and config.real_robot_params is not None:
        servos = servos + [config.real_robot_params]  # the budget is for the servo that runs
    args = (
        path,
        config.robot_params,
        config.planner_params.derive(tolerance=rho * (1.0 - share)),
        limits,
        servos,
    )
    kwargs: dict[str, Any] = dict(
        compensator=config.compensator.kind,
        poles=config.poles,
        constraints=config.planner_params,
        refine_accel=refine_accel,
        refine_speed=p.speed_headroom == "auto",
        refine_error=auto or p.error_budget == "auto",
        error_target=target,
        settle_time=config.simulation.settle_time,
        engine=config.simulation.engine,
        progress=progress,
        max_samples=int(config.simulation.max_samples),
    )
    if g is None:
        res = plan_closed_loop(*args, **kwargs)
    else:
        try:
            res = plan_in_box(*args, g, **kwargs)
        except PlanningError as err:
            raise refusal(config, err, lambda c: plan_experiment(c, "proposed")) from err
    share = 1.0 - res.planner.tolerance / rho
    return (
        res.trajectory,
        res.limits,
        res.planner,
        share,
        res.check,
        res.refinements,
        res.fallbacks,
        res.stop_points,
    )


#: With error_budget = "auto" the simulated max contour error must stay below
#: (1 - _BUDGET_MARGIN) rho.
_BUDGET_MARGIN = 0.05
#: Largest share of rho the servo may take before the path has no room left.
_MAX_SERVO_SHARE = 0.9


def _budget_estimate(config: Config, trajectory: Trajectory, servo: RobotParams | None) -> float:
    """Return the error estimate for one servo of the box (None: the servo that runs)."""
    if servo is None:
        return servo_error_estimate(config, trajectory)
    from mk3s_control.closedloop.loop import arc_error_estimate

    kind, poles = config.compensator.kind, config.poles
    model = config.robot_params
    return arc_error_estimate(trajectory, model, compensator=kind, poles=poles, real_robot=servo)


def servo_error_estimate(config: Config, trajectory: Trajectory) -> float:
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
    (:func:`~mk3s_control.closedloop.loop.arc_error_estimate`).  Uses eq. (2),
    (4), (16) and the arc geometry of section 3.2.
    """
    from mk3s_control.closedloop.loop import arc_error_estimate

    return arc_error_estimate(
        trajectory,
        config.robot_params,
        compensator=config.compensator.kind,
        poles=config.poles,
        real_robot=config.real_robot_params,
    )


def run_experiment(
    config: Config | None = None,
    method: str | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> ExperimentResult:
    """Plan, compensate, simulate and measure one configuration.

    Parameters
    ----------
    config : Config, optional
        Default: the chapter's experiment (:func:`~mk3s_control.config.default_config`).
    method : {"proposed", "conventional"}, optional
        Overrides ``config.planner.method``.
    progress : callable, optional
        ``progress(done, total)`` while planning (:func:`plan_experiment`).

    Returns
    -------
    ExperimentResult

    Raises
    ------
    ParameterError
        For invalid settings; ``UnreachableError`` for points outside the
        workspace; ``PlanningError`` if no plan exists; ``LimitError`` if
        the run (estimated before planning, counted before simulating)
        exceeds the limits of :mod:`mk3s_control.closedloop.limits`.

    Notes
    -----
    Sections 3 and 4 of the chapter, end to end.  The servos that run are
    ``[real_servo]``'s: its gains, limits and input delay
    (``Config.real_robot_params``) and, when it has any, the effects eq. (4)
    lacks (``Config.real_servo_effects``: actuator lag, friction, encoder
    quantization and noise), simulated by
    :func:`~mk3s_control.models.real_servo.simulate_real_servos`.
    """
    start = time.perf_counter()
    plan = plan_experiment(config, method, progress=progress)
    _log.debug(
        "%s: planned %d samples (%.3f s of motion) in %.2f s",
        method,
        len(plan.trajectory),
        plan.trajectory.duration,
        time.perf_counter() - start,
    )
    config = plan.config
    check_plan_size(config, plan.trajectory)
    effects = config.real_servo_effects
    if plan.check is not None and config.real_robot_params is None and effects is None:
        # the check ran the nominal servo with these settings: the same run (a model with an
        # input delay runs as without one: the data are sent that much early)
        loop = plan.check.runs[0].loop
        check_finite_response(config, loop)
        metrics = compute_metrics(loop, plan.path, plan.stop_points)
        return ExperimentResult(plan=plan, closed_loop=loop, metrics=metrics)
    loop = evaluate(
        plan.trajectory,
        plan.path,
        config.robot_params,
        compensator=config.compensator.kind,
        poles=config.poles,
        real_robot=config.real_robot_params,
        settle_time=config.simulation.settle_time,
        engine=config.simulation.engine,
        effects=effects,
    )
    check_finite_response(config, loop)
    _log.debug(
        "%s: simulated (%s engine), %.2f s in all",
        method,
        config.simulation.engine,
        time.perf_counter() - start,
    )
    return ExperimentResult(
        plan=plan, closed_loop=loop, metrics=compute_metrics(loop, plan.path, plan.stop_points)
    )
