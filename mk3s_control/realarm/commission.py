"""Commissioning a real arm from its data sheet: safe trial, identify, re-plan, learn, retime.

:func:`commission` takes a configuration (the data sheet: ``[servo]``,
``[planner]``, the path) and an arm (:mod:`mk3s_control.realarm.arms`:
anything ``arm(t, u) -> RunLog``) to a commissioned plan and its taught
data, with no key set by hand.  It writes no file and draws nothing
(:mod:`mk3s_control.outputs.commission` writes the folder,
:mod:`mk3s_control.reporting.commission_page` the report page).

The trials
----------
Every trial's taught data begins with a pre-roll of at least
:data:`PREROLL_TIME` at rest at its first row (the arm is brought there and
held; the log covers it, and the learning law corrects from there on: a
gravity sag at rest is learned like any other repeatable error), then the
plan's samples, then ``[simulation] settle_time`` of the last row held.

1. **safe**: the path planned at :data:`SAFE_ACCEL_FRACTION` of the data
   sheet's acceleration limits and :data:`SAFE_SPEED_FRACTION` of its
   speeds, with the data sheet's servo.  Why 1/8: the peak demand of a
   compensator's taught data is the planned acceleration plus the tracking
   transients at the acceleration's steps, and on a servo that is not the
   model those transients are large.  Measured on the chapter's path at
   1/4 and 1/8 of the limit, over every servo of the learning law's
   data-sheet uncertainty (Kp, Kv each 0.7, 1, 1.3 times the model's,
   0-2 samples of delay, 0 or 5 ms of lag): the peak demand is 2.6 times
   the planned acceleration (0.463 rad/s^2 at 0.18 planned, 0.244 at
   0.09), 1.9 times with gains within 15 % and lags within 3 ms.  At 1/8
   the peak is 0.34 of the data sheet's limit: an arm with half the data
   sheet's acceleration runs at 0.68 of its own limit in the worst case, a
   margin of 1.47 (2.1 for gains within 15 %).
2. **identify**: the servo is fitted to the safe trial's log
   (:func:`~mk3s_control.realarm.identify.identify_servos`: gains, delay,
   lag and friction as nuisances).  A *limit probe* (not a trial of the
   path: :func:`~mk3s_control.realarm.capability.limit_probe`, bang-bang
   moves of about 40 mrad at the path's start, middle and end, one joint
   at a time) takes
   each joint to its limit both ways, and gives the drive's limit
   (:func:`~mk3s_control.realarm.measured.drive_limits`); the acceleration
   the arm has along the path is that less the disturbance the safe trial
   showed (:func:`~mk3s_control.realarm.measured.available_acceleration`:
   measured acceleration against the fitted servo's demand).  The path is re-planned with the
   fitted servo at the estimated limits, with the smallest headroom the
   learning law needs (:func:`plan_headroom`: the compensator's data on the
   fitted model demands at most :data:`DEMAND_TARGETS` ``[0]`` = 0.88 of
   the limit, below the law's own margin of 0.95), and run.
3. **learn**: :func:`~mk3s_control.realarm.learning.next_taught_data` on
   the fitted model (its delay, lag and friction, the uncertainty left
   after the fit) until the trial runs within :data:`CONVERGED_SHARE` of
   ``0.05 rho`` of its plan.
4. **retime**: the path planned again at the next, tighter target of
   :data:`DEMAND_TARGETS` (0.93, then 0.94: shorter), started from the
   last plan's learned correction carried over along the path
   (:func:`~mk3s_control.realarm.measured.carry_correction`), and
   learned; a stage that saturates, or does not converge within the trials
   left, is dropped and the last converged stage is the result.

It stops when the path error has converged on the tightest stage (the
motion time then converges by construction: the stages' headrooms are
fixed), or after ``max_trials`` trials.

Saturation is judged from the log on the fitted model
(:func:`~mk3s_control.realarm.measured.demand_ratio`: the learning law's
estimate of the demand, as a peak ratio to the estimated limit); a
simulated arm's own flags are in its runs.  Measured on six eq. (4) test
arms and the rigid-body arm, light and heavy
(``benchmarks/bench_commission.py``): 4-5 trials, none saturating, within
0.02-0.04 rho of the plan, 1.07-1.09 times the time optimum at the arms'
true limits.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mk3s_control.exceptions import ParameterError, PlanningError
from mk3s_control.io.runlog import RunLog
from mk3s_control.realarm.measured import (
    AvailableAccel,
    ServoModel,
    available_acceleration,
    carry_correction,
    demand_ratio,
    drive_limits,
    fit_model,
    model_room,
)

if TYPE_CHECKING:
    from mk3s_control.config import Config
    from mk3s_control.realarm.learning import ModelUncertainty
    from mk3s_control.realarm.trial_metrics import LearningMetrics
    from mk3s_control.realarm.trials import TrialSetup

__all__ = [
    "CONVERGED_SHARE",
    "DEMAND_TARGETS",
    "PREROLL_TIME",
    "SAFE_ACCEL_FRACTION",
    "SAFE_SPEED_FRACTION",
    "CommissionResult",
    "CommissionTrial",
    "commission",
    "commission_setup",
    "plan_headroom",
    "safe_config",
]

#: Share of the data sheet's acceleration limits the safe trial is planned at (module doc).
SAFE_ACCEL_FRACTION = 0.125
#: Share of the data sheet's speeds (rated, corner) the safe trial is planned at.
SAFE_SPEED_FRACTION = 0.5
#: Least pre-roll at rest before every trial's plan [s].
PREROLL_TIME = 0.3
#: Peak demand of a stage's compensator data on the fitted model, as a share of the
#: estimated limit: the first re-plan, then the retimed ones (below the learning law's 0.95).
DEMAND_TARGETS = (0.88, 0.93, 0.94)
#: A stage has converged when its trial is within this share of 0.05 rho of the plan.
CONVERGED_SHARE = 0.8
#: Peak estimated demand over the estimated limit above which a trial counts as saturated.
SATURATION_RATIO = 1.0
#: Largest headroom searched by :func:`plan_headroom`.
MAX_HEADROOM = 4.0

TrialKind = str  # "safe", "identify", "learn" or "retime"


@dataclass(frozen=True, eq=False)
class CommissionTrial:
    """One trial of the commissioning.

    Attributes
    ----------
    trial : int
        Number, from 0.
    kind : str
        ``"safe"``, ``"identify"``, ``"learn"`` or ``"retime"``.
    stage : int
        The plan it ran: 0 the safe one, then one per re-plan.
    headroom : float
        The plan's ``accel_headroom`` over its limits [-].
    motion_time : float
        The plan's motion time [s].
    log : RunLog
        What was sent and measured.
    metrics : LearningMetrics
        From the plan's first sample on (measured angles).
    peak_demand_ratio : tuple of 3 float
        Peak estimated demand over the estimated limit per joint [-].
    saturated : bool
        Whether the peak ratio exceeds :data:`SATURATION_RATIO` on a joint.
    seconds : float
        Wall time of the trial: its plan, run and learning step [s].
    """

    trial: int
    kind: TrialKind
    stage: int
    headroom: float
    motion_time: float
    log: RunLog
    metrics: LearningMetrics
    peak_demand_ratio: tuple
    saturated: bool
    seconds: float

    @property
    def path_error(self) -> float:
        """Largest distance from the planned path [m]."""
        return self.metrics.max_path_deviation_m

    @property
    def contour_error(self) -> float:
        """Largest distance from the objective path [m]."""
        return self.metrics.max_contour_error_m


@dataclass(frozen=True, eq=False)
class CommissionResult:
    """The commissioned plan, its taught data and the trials that led there.

    Attributes
    ----------
    config : Config
        The data sheet's configuration with the fitted ``[servo]`` and the
        chosen limits and margins.
    setup : TrialSetup
        The final plan on the trials' time base.
    t : ndarray, shape (m,)
        Time base of the final taught data [s] (``t = 0`` at the plan's
        first sample).
    u : ndarray, shape (m, 3)
        The final taught data [rad]: what the last converged trial sent.
    trials : tuple of CommissionTrial
        Every trial, in order.
    final_trial : int
        The trial that ran ``u``.
    model : ServoModel
        The fitted servos.
    available : AvailableAccel
        The estimated accelerations.
    probe : RunLog or None
        The first limit probe's log (None without the probes).
    converged : bool
        Whether the final trial is within 0.05 rho of its plan and within
        rho of the objective path without saturating.
    provenance : dict of str to str
        For every key of ``config`` the commissioning set: where it came
        from.
    """

    config: Config
    setup: TrialSetup
    t: np.ndarray
    u: np.ndarray
    trials: tuple
    final_trial: int
    model: ServoModel
    available: AvailableAccel
    probe: RunLog | None
    converged: bool
    provenance: dict = field(default_factory=dict)

    @property
    def motion_time(self) -> float:
        """The final plan's motion time [s]."""
        return float(self.setup.plan.trajectory.duration)


# ---------------------------------------------------------------------- configurations
def safe_config(config: Config) -> Config:
    """Return the configuration of the safe trial: slow and far from the limits.

    Parameters
    ----------
    config : Config
        The data sheet's configuration.

    Returns
    -------
    Config
        ``accel_headroom = 1 / SAFE_ACCEL_FRACTION``, the rated and corner
        speeds times :data:`SAFE_SPEED_FRACTION`, no gain box, no error
        budget.

    Notes
    -----
    The fractions are derived in the module docstring (eq. 4's demand
    against constraint 5).
    """
    p = config.planner
    out = config.replace_key("planner.accel_headroom", 1.0 / SAFE_ACCEL_FRACTION)
    out = out.replace_key("planner.rated_speed", p.rated_speed * SAFE_SPEED_FRACTION)
    if not isinstance(p.corner_speed, str):
        out = out.replace_key("planner.corner_speed", p.corner_speed * SAFE_SPEED_FRACTION)
    out = out.replace_key("planner.gain_uncertainty", "none")
    return out.replace_key("planner.error_budget", "none")


def commission_setup(config: Config) -> TrialSetup:
    """Plan a configuration and lay it out with the commissioning's pre-roll.

    Parameters
    ----------
    config : Config
        The configuration to plan.

    Returns
    -------
    TrialSetup
        Pre-roll of at least :data:`PREROLL_TIME` (and of the model's delay
        plus :data:`~mk3s_control.realarm.trials.PREROLL_MARGIN` rows).

    Notes
    -----
    :func:`~mk3s_control.realarm.trials.trial_setup` with a longer pre-roll.
    """
    from mk3s_control.realarm.trials import PREROLL_MARGIN, TrialSetup, trial_setup

    base = trial_setup(config)
    dt = base.sample_time
    pre = max(
        math.ceil(PREROLL_TIME / dt - 1e-9), max(config.robot_params.input_delay) + PREROLL_MARGIN
    )
    q0 = np.asarray(base.plan.trajectory.q)[:1]
    start = np.repeat(q0, pre, axis=0)
    return TrialSetup(
        plan=base.plan,
        preroll=pre,
        settle=base.settle,
        q=np.vstack([start, base.plan.trajectory.q]),
        base=np.vstack([start, base.plan.taught]),
    )


def _with_model(config: Config, model: ServoModel, limits: tuple) -> Config:
    """``config`` with the fitted ``[servo]`` and ``limits``; ``[real_servo]`` kept as it ran."""
    out = config
    if config.real_robot_params is not None or config.real_servo_effects is not None:
        for name in ("position_gain", "velocity_gain", "max_joint_accel", "input_delay"):
            key = f"real_servo.{name}"
            out = out.replace_key(key, list(config.get_key(key)))
    r = model.robot
    out = out.replace_key("servo.position_gain", list(r.position_gain))
    out = out.replace_key("servo.velocity_gain", list(r.velocity_gain))
    out = out.replace_key("servo.input_delay", list(r.input_delay))
    out = out.replace_key("servo.max_joint_accel", [float(a) for a in limits])
    out = out.replace_key("planner.gain_uncertainty", "none")
    return out.replace_key("planner.error_budget", 0.05)


def plan_headroom(
    config: Config, model: ServoModel, limits: tuple, target: float
) -> tuple[float, TrialSetup]:
    """Smallest ``accel_headroom`` whose plan leaves the learning law its room.

    Parameters
    ----------
    config : Config
        The configuration with the fitted ``[servo]`` at the estimated limits.
    model : ServoModel
        The fitted servos.
    limits : tuple of 3 float
        The estimated limits [rad/s^2].
    target : float
        Largest peak demand of the compensator's data on the model
        (:func:`model_room`), as a share of the limit, in (0, 1).

    Returns
    -------
    tuple of (float, TrialSetup)
        The headroom, in [1, :data:`MAX_HEADROOM`], within about 0.5 % of the
        smallest that meets the target, and its plan.

    Raises
    ------
    PlanningError
        When not even :data:`MAX_HEADROOM` meets the target.

    Notes
    -----
    The learning law keeps its data within 0.95 of the limit; the learned
    data demands about what the compensator's does on the model (the
    plan's acceleration, the held data's ripple), so a target below 0.95
    leaves the rest for what the model got wrong.  The peak demand is
    about affine in ``1 / h`` (the plan's acceleration plus the ripple): a
    secant search on ``1 / h`` finds the headroom in 3-5 plans.  Eq. (4)'s
    demand against constraint (5).
    """
    cache: dict[float, tuple[float, TrialSetup]] = {}

    def room(h: float) -> float:
        if h not in cache:
            setup = commission_setup(config.replace_key("planner.accel_headroom", h))
            cache[h] = (float(model_room(setup, model, limits).max()), setup)
        return cache[h][0]

    if room(1.0) <= target:
        return 1.0, cache[1.0][1]
    x0, x1 = 1.0, 1.0 / 1.3  # secant on x = 1 / h
    for _ in range(6):
        r0, r1 = room(1.0 / x0), room(1.0 / x1)
        if abs(r1 - target) <= 0.005 * target or r1 == r0:
            break
        x2 = x1 + (target - r1) * (x1 - x0) / (r1 - r0)
        x0, x1 = x1, min(1.0, max(x2, 1.0 / MAX_HEADROOM))
    h = 1.0 / x1
    while room(h) > target:
        h *= 1.005
        if h > MAX_HEADROOM:
            raise PlanningError(
                f"no accel_headroom up to {MAX_HEADROOM:g} keeps the demand within "
                f"{target:g} of the estimated limits"
            )
    h = min(k for k, (r, _) in cache.items() if r <= target)
    return h, cache[h][1]


# ---------------------------------------------------------------------- the loop
def commission(
    config: Config,
    arm: Callable[[np.ndarray, np.ndarray], RunLog],
    *,
    max_trials: int = 8,
    progress: Callable[[CommissionTrial], Any] | None = None,
    probe: bool = True,
) -> CommissionResult:
    """Commission an arm from its data sheet: no saturation, near its own time optimum.

    Parameters
    ----------
    config : Config
        The data sheet's configuration (``[servo]``, ``[planner]``, the
        path); no key needs setting by hand.
    arm : callable
        ``arm(t, u) -> RunLog`` (:mod:`mk3s_control.realarm.arms`).
    max_trials : int, keyword-only, default 8
        Most trials, >= 3 (safe, identify, one learning step).
    progress : callable, optional, keyword-only
        Called with each :class:`CommissionTrial` as it is measured.
    probe : bool, keyword-only, default True
        Run the limit probes after the safe trial (short runs at the path's
        start, middle and end that take each joint to its limit both ways,
        about 40 mrad; not trials of the path): the drive's limits come from
        them instead of the data sheet.

    Returns
    -------
    CommissionResult

    Raises
    ------
    ParameterError
        For a bad argument; a log that does not belong to its trial
        (:class:`~mk3s_control.io.runlog.RunLogError`).
    PlanningError
        When no plan leaves the learning law room at the estimated limits.

    Notes
    -----
    The trials and their order are in the module docstring.  Eq. (4) is
    the fitted model, constraint (5) the estimated limits, (7) ``rho``.
    """
    from mk3s_control.config import Config

    if not isinstance(config, Config):
        raise ParameterError(f"config must be a Config, got {type(config).__name__}")
    if not callable(arm):
        raise ParameterError(f"arm must be a callable arm(t, u) -> RunLog, got {arm!r}")
    if isinstance(max_trials, bool) or not isinstance(max_trials, int) or max_trials < 3:
        raise ParameterError(f"max_trials must be a whole number >= 3, got {max_trials!r}")
    return _Commissioning(config, arm, max_trials, progress, bool(probe)).run()


class _Commissioning:
    """The state of one commissioning run (see :func:`commission`)."""

    def __init__(self, config, arm, max_trials, progress, probe):
        self.config, self.arm, self.max_trials, self.progress = config, arm, max_trials, progress
        self.probe = probe
        self.probe_log: RunLog | None = None
        self.rho = config.planner.tolerance
        self.trials: list[CommissionTrial] = []
        self.sent: list[np.ndarray] = []

    # one trial ---------------------------------------------------------------------
    def run_trial(self, setup, u, kind, stage, headroom, model, limits, t_plan):
        from mk3s_control.realarm.arms import check_log_matches
        from mk3s_control.realarm.trial_metrics import learning_metrics

        t0 = time.perf_counter()
        u = setup.held(u)
        t = setup.times(u.shape[0])
        log = self.arm(t, u)
        check_log_matches(log, t, u, where=f"the log of trial {len(self.trials)}")
        ratio = demand_ratio(log, model, limits)
        sat = max(ratio) > SATURATION_RATIO
        plan = setup.plan
        metrics = learning_metrics(
            log.theta[setup.preroll :], plan.trajectory, plan.path, saturated=sat
        )
        rec = CommissionTrial(
            trial=len(self.trials),
            kind=kind,
            stage=stage,
            headroom=float(headroom),
            motion_time=float(plan.trajectory.duration),
            log=log,
            metrics=metrics,
            peak_demand_ratio=ratio,
            saturated=sat,
            seconds=time.perf_counter() - t0 + t_plan,
        )
        self.trials.append(rec)
        self.sent.append(u)
        if self.progress is not None:
            self.progress(rec)
        return rec

    def converged(self, rec) -> bool:
        return (
            not rec.saturated
            and rec.path_error <= CONVERGED_SHARE * 0.05 * self.rho
            and rec.contour_error <= self.rho
        )

    def learn_step(self, setup, rec, model, limits):
        from mk3s_control.realarm.learning import next_taught_data

        r = model.robot.replace(max_joint_accel=tuple(limits))
        step = next_taught_data(
            setup.q,
            setup.base,
            rec.log.u,
            rec.log.theta,
            setup.sample_time,
            r,
            input_delay=r.input_delay,
            actuator_lag=model.actuator_lag,
            coulomb_friction=model.coulomb_friction,
            uncertainty=model.uncertainty,
        )
        return setup.held(step.u)

    # the whole -------------------------------------------------------------------
    def run(self) -> CommissionResult:
        config = self.config
        ds = config.robot_params
        ds_limits = tuple(float(a) for a in ds.max_joint_accel)
        datasheet_model = ServoModel(
            ds, (0.0,) * 3, (0.0,) * 3, _data_sheet_uncertainty(), "data sheet"
        )
        t0 = time.perf_counter()
        safe = commission_setup(safe_config(config))
        rec = self.run_trial(
            safe,
            safe.base,
            "safe",
            0,
            1.0 / SAFE_ACCEL_FRACTION,
            datasheet_model,
            ds_limits,
            time.perf_counter() - t0,
        )
        model, _ = fit_model(rec.log, ds, 0)
        drive, source = ds_limits, "data sheet"
        if self.probe:
            from mk3s_control.realarm.arms import check_log_matches
            from mk3s_control.realarm.capability import limit_probe

            n = len(safe.plan.trajectory)
            logs = []
            for k in (0, n // 2, n - 1):  # the path's start, middle and end
                pose = np.asarray(safe.plan.trajectory.q)[k]
                t, u = limit_probe(pose, model.robot, sample_time=safe.sample_time)
                logs.append(self.arm(t, u))
                check_log_matches(logs[-1], t, u, where="the log of a limit probe")
            self.probe_log = logs[0]
            drive, source = drive_limits(logs, model, ds_limits)
        avail = available_acceleration(rec.log, model, drive, source)
        limits = avail.limit
        best = None  # (setup, u, trial index, stage config, headroom)
        prev = None  # (setup, learned u) of the last converged stage
        for stage, target in enumerate(DEMAND_TARGETS, start=1):
            left = self.max_trials - len(self.trials)
            if left < 2:
                break
            t0 = time.perf_counter()
            base_cfg = _with_model(config, model, limits)
            try:
                h, setup = plan_headroom(base_cfg, model, limits, target)
            except PlanningError:
                if best is None:
                    raise
                break
            cfg = base_cfg.replace_key("planner.accel_headroom", h)
            if (
                best is not None
                and setup.plan.trajectory.duration >= best[0].plan.trajectory.duration * 0.999
            ):
                break  # the motion time has converged
            u = setup.base if prev is None else carry_correction(prev[0], prev[1], setup)
            kind = "identify" if stage == 1 else "retime"
            t_plan = time.perf_counter() - t0
            stage_ok = False
            while len(self.trials) < self.max_trials:
                rec = self.run_trial(setup, u, kind, stage, h, model, limits, t_plan)
                t_plan = 0.0
                if rec.saturated:
                    break
                if self.converged(rec):
                    stage_ok = True
                    break
                if kind == "identify":
                    refit, fit = fit_model(rec.log, ds, rec.trial)
                    if fit is not None:
                        model = refit
                t1 = time.perf_counter()
                try:
                    u = self.learn_step(setup, rec, model, limits)
                except PlanningError:
                    break  # the plan leaves the learning no room: the stage fails
                t_plan = time.perf_counter() - t1
                kind = "learn"
            if stage_ok:
                best = (setup, self.sent[-1], rec.trial, cfg, h)
                prev = (setup, self.sent[-1])
            else:
                break
        if best is None:
            # no stage converged: the last trial's plan and data are the result
            last = self.trials[-1]
            best = (setup, self.sent[-1], last.trial, cfg, h)
        setup, u, final, cfg, h = best
        final_rec = self.trials[final]
        provenance = {
            "servo.position_gain": model.source,
            "servo.velocity_gain": model.source,
            "servo.input_delay": model.source,
            "servo.max_joint_accel": avail.source,
            "planner.accel_headroom": (
                f"smallest headroom whose plan demands at most "
                f"{DEMAND_TARGETS[final_rec.stage - 1]:g} of the limits on the fitted model"
            ),
            "planner.error_budget": "0.05 rho kept for the learned data's residual tracking",
            "planner.gain_uncertainty": "none: the servo is identified and learned",
        }
        return CommissionResult(
            config=cfg,
            setup=setup,
            t=setup.times(u.shape[0]),
            u=u,
            trials=tuple(self.trials),
            final_trial=final,
            model=model,
            available=avail,
            probe=self.probe_log,
            converged=self.converged(final_rec),
            provenance=provenance,
        )


def _data_sheet_uncertainty() -> ModelUncertainty:
    from mk3s_control.realarm.learning import DATA_SHEET

    return DATA_SHEET
