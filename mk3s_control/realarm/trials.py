"""Learning trials: the plan's taught data, improved run by run (issue 10, item 4).

:func:`run_trials` runs the learning of :mod:`mk3s_control.realarm.learning`
against the simulated real servos of a configuration's ``[real_servo]``
(:mod:`mk3s_control.models.real_servo`, with its gains, delay, lag, friction,
encoder and noise), so that users without an arm can watch it converge;
:func:`learning_step` makes one step from a recorded run log, for an arm.

A trial's data has three parts, one row a sample of the plan's time base
(``t = 0`` at the plan's first sample):

* ``preroll`` rows before the plan (``t < 0``), holding the plan's start
  ``q[0]``: the arm rests there before the data starts, as the learning
  law assumes of the first datum, and the law may send its corrections up
  to ``preroll`` samples early (it sends them ``d + 1/2`` samples early,
  and a real delay may be two samples longer than the model's).  The
  compensator's own first datum need not be where the arm rests (the
  model inverse starts at ``q[0] + qdd[0] / (Kp Kv)``).
* the plan's samples;
* ``settle`` rows after it (``[simulation] settle_time``), the last datum
  held while the arm settles.

Trial 0 sends the compensator's taught data (the ``taught`` of
:func:`~mk3s_control.closedloop.experiment.plan_experiment`); trial ``k + 1`` sends
:func:`~mk3s_control.realarm.learning.next_taught_data` of trial ``k``'s data and
measured angles.  The learning
law uses the *model* (``[servo]``: ``Kp``, ``Kv``, ``input_delay`` and the
acceleration limit, what :mod:`mk3s_control.realarm.identify` fits), never the
real servo's values.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog, RunLogError

if TYPE_CHECKING:
    from mk3s_control.closedloop.experiment import PlanResult
    from mk3s_control.config import Config
    from mk3s_control.realarm.learning import LearningStep
    from mk3s_control.realarm.trial_metrics import LearningMetrics

__all__ = [
    "PREROLL_MARGIN",
    "TrialRecord",
    "TrialSetup",
    "check_log_of_plan",
    "learning_room",
    "learning_step",
    "real_servo_differs",
    "run_trials",
    "trial_setup",
]

#: Pre-roll rows beyond the model's largest input delay [samples]: the law's
#: uncertainty of two samples of delay, the half sample of the hold, and margin.
PREROLL_MARGIN = 5


@dataclass(frozen=True, eq=False)
class TrialSetup:
    """The plan of a configuration laid out on a trial's time base.

    Attributes
    ----------
    plan : PlanResult
        The plan (:func:`~mk3s_control.closedloop.experiment.plan_experiment`).
    preroll : int
        Rows before the plan's first sample, holding ``q[0]``.
    settle : int
        Rows after the plan's last sample.
    q : ndarray, shape (preroll + n, 3)
        The plan's joint trajectory, ``q[0]`` held before it [rad].
    base : ndarray, shape (preroll + n, 3)
        The compensator's taught data, ``q[0]`` held before it [rad].
    """

    plan: PlanResult
    preroll: int
    settle: int
    q: np.ndarray
    base: np.ndarray

    @property
    def sample_time(self) -> float:
        """Sample time ``t_s`` of the plan [s]."""
        return float(self.plan.trajectory.sample_time)

    @property
    def rows(self) -> int:
        """Rows of one trial's data: pre-roll, plan and settle rows."""
        return self.q.shape[0] + self.settle

    def held(self, u: ArrayLike) -> np.ndarray:
        """Return ``u`` extended to :attr:`rows` rows, its last row held.

        Parameters
        ----------
        u : array_like, shape (m, 3)
            Taught data [rad], ``m <= rows``.

        Returns
        -------
        ndarray, shape (rows, 3)
        """
        u = np.asarray(u, dtype=float)
        return np.vstack([u, np.repeat(u[-1:], self.rows - u.shape[0], axis=0)])

    def times(self, rows: int) -> np.ndarray:
        """Return the time base of ``rows`` rows [s]: ``t = 0`` at the plan's first sample.

        Parameters
        ----------
        rows : int
            Number of rows from the first pre-roll row.

        Returns
        -------
        ndarray, shape (rows,)
        """
        return (np.arange(rows) - self.preroll) * self.sample_time


@dataclass(frozen=True, eq=False)
class TrialRecord:
    """One trial: the data sent, the angles measured, how well it followed the plan.

    Attributes
    ----------
    trial : int
        Number of the trial, 0 for the compensator's data.
    log : RunLog
        Time base, taught data sent and measured angles of the trial.
    theta : ndarray, shape (m, 3)
        The true joint angles [rad] (the simulation's; the measured ones
        carry the encoder's steps and noise).
    metrics : LearningMetrics
        Distances from the objective and the planned path, tracking errors
        and saturation, on the plan's samples and the settle rows.
    contour_error : ndarray, shape (m - preroll,)
        Distance of the end effector from the objective path [m] from the
        plan's first sample on.
    seconds : float
        Wall time of the trial: the simulated run and the learning step
        that made its data [s].
    """

    trial: int
    log: RunLog
    theta: np.ndarray
    metrics: LearningMetrics
    contour_error: np.ndarray
    seconds: float


def trial_setup(config: Config) -> TrialSetup:
    """Plan a configuration and lay it out on the trials' time base.

    Parameters
    ----------
    config : Config
        The configuration: its plan (``[planner]``, ``[compensator]``), its
        model servo (``[servo]``) and ``[simulation] settle_time``.

    Returns
    -------
    TrialSetup
        Pre-roll of the model's largest input delay plus
        :data:`PREROLL_MARGIN` rows.

    Raises
    ------
    ParameterError
        For a value that is not a Config; the planner's errors.

    Notes
    -----
    The plan of sections 3 and 3.4 of the chapter (the taught data of the
    configured compensator); the module docstring gives the time base.
    """
    from mk3s_control.closedloop.experiment import plan_experiment
    from mk3s_control.config import Config

    if not isinstance(config, Config):
        raise ParameterError(f"config must be a Config, got {type(config).__name__}")
    plan = plan_experiment(config)
    traj = plan.trajectory
    preroll = max(config.robot_params.input_delay) + PREROLL_MARGIN
    settle = int(math.ceil(config.simulation.settle_time / traj.sample_time - 1e-9))
    start = np.repeat(np.asarray(traj.q)[:1], preroll, axis=0)
    return TrialSetup(
        plan=plan,
        preroll=preroll,
        settle=max(settle, 1),
        q=np.vstack([start, traj.q]),
        base=np.vstack([start, plan.taught]),
    )


def _log_preroll(setup, log) -> int:
    """Rows of ``log`` before the plan's first sample; refuses a log that does not fit."""
    dt = setup.sample_time
    if abs(log.sample_time - dt) > 1e-3 * dt:
        raise RunLogError(
            f"the run log's sample time {log.sample_time:g} s is not the plan's {dt:g} s"
        )
    pre = -log.t[0] / dt
    if abs(pre - round(pre)) > 1e-3 or round(pre) < 0:
        raise RunLogError(
            f"the run log starts at t = {log.t[0]:g} s: it must start at 0 or a whole number "
            "of samples before it (t = 0 is the plan's first sample)"
        )
    pre = int(round(pre))
    need = pre + len(setup.plan.trajectory)
    if len(log) < need:
        raise RunLogError(
            f"the run log ends at t = {log.t[-1]:g} s, before the plan's last sample at "
            f"{setup.plan.trajectory.duration:g} s: it must cover the plan"
        )
    return pre


def check_log_of_plan(
    setup: TrialSetup,
    log: RunLog,
    sent: tuple[np.ndarray, np.ndarray] | None = None,
    *,
    where: str = "the run log",
) -> None:
    """Refuse a run log that is not of this plan's trial.

    Parameters
    ----------
    setup : TrialSetup
        The plan (:func:`trial_setup`).
    log : RunLog
        The log to learn from.
    sent : tuple of (ndarray, ndarray), optional
        ``(t, u)`` of the taught data sent in that trial (the last learning
        step's ``taught.csv``); default the plan's own taught data (trial
        0): ``q[0]`` over the log's pre-roll, then the compensator's data,
        its last row held.
    where : str, keyword-only
        How to name the log (its path) in the message.

    Raises
    ------
    RunLogError
        If the log's time base does not fit the plan, or its ``u`` columns
        are not the data sent (:func:`~mk3s_control.realarm.arms.check_log_matches`;
        for trial 0 over the log's own length, which may run past the plan).

    Notes
    -----
    A log of another plan (or of another trial's data) would make the
    learning law correct errors the plan never had.
    """
    from mk3s_control.realarm.arms import check_log_matches

    if sent is not None:
        check_log_matches(log, sent[0], sent[1], where=where)
        return
    pre = _log_preroll(setup, log)
    q0 = np.asarray(setup.plan.trajectory.q)[:1]
    base = np.vstack([np.repeat(q0, pre, axis=0), setup.plan.taught])
    rows = len(log)
    base = np.vstack([base, np.repeat(base[-1:], max(0, rows - base.shape[0]), axis=0)])
    check_log_matches(log, log.t, base[:rows], where=f"{where} (against the plan's taught data)")


def learning_step(
    config: Config, log: RunLog, *, setup: TrialSetup | None = None
) -> tuple[LearningStep, np.ndarray]:
    """Compute the next trial's taught data from the run log of the last one.

    Parameters
    ----------
    config : Config
        The configuration the log's run was planned with.
    log : RunLog
        The last trial: its time base (``t = 0`` at the plan's first
        sample; rows before it are pre-roll, holding the arm at rest), the
        taught data sent and the angles measured.  It must cover the plan.
    setup : TrialSetup, optional, keyword-only
        :func:`trial_setup` of ``config``, if already made.

    Returns
    -------
    tuple of (LearningStep, ndarray)
        The step of :func:`~mk3s_control.realarm.learning.next_taught_data` (its
        ``u`` on the log's time base from the log's first row) and that
        time base [s], shape ``(len(step.u),)``.

    Raises
    ------
    RunLogError
        If the log's sample time is not the plan's, its start is not a
        whole number of samples at or before the plan's, or it ends before
        the plan does.
    ParameterError
        As :func:`~mk3s_control.realarm.learning.next_taught_data`.

    Notes
    -----
    The learning law of :mod:`mk3s_control.realarm.learning` on the model servo
    ``[servo]`` (eq. 4 with its input delay, constraint 5 its limit).
    """
    from mk3s_control.realarm.learning import next_taught_data

    setup = trial_setup(config) if setup is None else setup
    if not isinstance(log, RunLog):
        raise ParameterError(f"log must be a RunLog, got {type(log).__name__}")
    pre = _log_preroll(setup, log)
    start = np.asarray(setup.plan.trajectory.q)[:1]
    q = np.vstack([np.repeat(start, pre, axis=0), setup.q[setup.preroll :]])
    base = np.vstack([np.repeat(start, pre, axis=0), setup.base[setup.preroll :]])
    model = config.robot_params
    step = next_taught_data(
        q, base, log.u, log.theta, setup.sample_time, model, input_delay=model.input_delay
    )
    return step, log.t[0] + np.arange(step.u.shape[0]) * setup.sample_time


def learning_room(config: Config, *, setup: TrialSetup | None = None) -> np.ndarray:
    """Peak demand of the compensator's taught data on the model servo, per joint limit.

    Parameters
    ----------
    config : Config
        The configuration.
    setup : TrialSetup, optional, keyword-only
        :func:`trial_setup` of ``config``, if already made.

    Returns
    -------
    ndarray, shape (3,)
        ``max |Kv (Kp (u - theta) - thetad)| / accel_max`` per joint over
        trial 0's data on the model ``[servo]`` (no limit, its input delay;
        both ends of every sample).  Learned data that follows the plan
        demands about as much; above the learning law's margin
        (:data:`~mk3s_control.realarm.learning.DEMAND_MARGIN`, 0.95) it has no room
        to correct the real servo's error, and the learning does not
        converge.

    Notes
    -----
    The demand of eq. (4), against constraint (5)'s limit.
    """
    from mk3s_control.models.real_servo import simulate_real_servos

    setup = trial_setup(config) if setup is None else setup
    model = config.robot_params
    run = simulate_real_servos(
        setup.held(setup.base),
        setup.sample_time,
        model.position_gain,
        model.velocity_gain,
        np.inf,
        input_delay=model.input_delay,
    )
    peak = np.maximum(np.abs(run.demand), np.abs(run.demand_end)).max(axis=0)
    return peak / np.asarray(model.max_joint_accel)


def real_servo_differs(config: Config) -> bool:
    """Whether the servo that runs (``[real_servo]``) differs from the model (``[servo]``).

    Parameters
    ----------
    config : Config
        The configuration.

    Returns
    -------
    bool
        True when ``[real_servo]`` gives other gains, limits or delays than
        ``[servo]``, or any effect eq. (4) lacks (lag, friction, encoder,
        noise): then there is something to learn.

    Notes
    -----
    The model is eq. (4); the effects are those of
    :mod:`mk3s_control.models.real_servo`.
    """
    return config.real_robot_params is not None or config.real_servo_effects is not None


def run_trials(
    config: Config,
    trials: int,
    *,
    progress: Callable[[TrialRecord, int], object] | None = None,
    setup: TrialSetup | None = None,
) -> list[TrialRecord]:
    """Run learning trials against the simulated real servos of a configuration.

    Parameters
    ----------
    config : Config
        The configuration: the plan, the model servo the learning law uses
        (``[servo]``) and the servo that runs (``[real_servo]``, with its
        input delay and effects; the model's servo where it gives none).
    trials : int
        Number of trials, >= 1: trial 0 sends the compensator's taught
        data, each later one the learned data of the one before.
    progress : callable, optional, keyword-only
        Called as ``progress(record, trials)`` after each trial.
    setup : TrialSetup, optional, keyword-only
        :func:`trial_setup` of ``config``, if already made.

    Returns
    -------
    list of TrialRecord
        One per trial, in order.

    Raises
    ------
    ParameterError
        For a bad ``trials`` or configuration; the planner's errors.

    Notes
    -----
    Each trial is :func:`~mk3s_control.models.real_servo.simulate_real_servos` of
    its data (eq. 4 with the real servo's gains, limit, delay and effects;
    noise seeded ``noise_seed + trial``), measured with
    :func:`~mk3s_control.realarm.trial_metrics.learning_metrics` on the true angles
    (the encoder's steps would blur ``rho``); the next data is
    :func:`learning_step` of the measured angles.
    """
    import time

    from mk3s_control.models.kinematics import forward_kinematics
    from mk3s_control.models.real_servo import simulate_real_servos
    from mk3s_control.realarm.trial_metrics import learning_metrics

    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials < 1:
        raise ParameterError(f"trials must be a whole number >= 1, got {trials!r}")
    setup = trial_setup(config) if setup is None else setup
    real = config.real_robot_params or config.robot_params
    effects = config.real_servo_effects
    kwargs = effects.simulation_kwargs() if effects is not None else {}
    seed = int(kwargs.pop("seed", 0))
    plan = setup.plan
    dt = setup.sample_time
    u = setup.held(setup.base)
    records: list[TrialRecord] = []
    for trial in range(int(trials)):
        t0 = time.perf_counter()
        if records:
            step, _ = learning_step(config, records[-1].log, setup=setup)
            u = setup.held(step.u)
        run = simulate_real_servos(
            u,
            dt,
            real.position_gain,
            real.velocity_gain,
            real.max_joint_accel,
            input_delay=real.input_delay,
            seed=seed + trial,
            **kwargs,
        )
        theta = run.theta[setup.preroll :]
        metrics = learning_metrics(theta, plan.trajectory, plan.path, saturated=run.saturated)
        contour = plan.path.polyline.distance(forward_kinematics(theta, plan.path.link_lengths))
        log = RunLog(setup.times(u.shape[0]), u, run.measured)
        records.append(
            TrialRecord(trial, log, run.theta, metrics, contour, time.perf_counter() - t0)
        )
        if progress is not None:
            progress(records[-1], int(trials))
    return records
