"""What the commissioning measures of an arm: its servo, its accelerations, its demand.

:func:`fit_model` identifies the servos of eq. (4) from a trial's log
(:mod:`mk3s_control.realarm.identify`), :func:`available_acceleration`
estimates the acceleration each joint has per direction along the path,
:func:`demand_ratio` the peak demand of a trial against the estimated
limit, and :func:`carry_correction` moves a learned correction to a
retimed plan of the same path.  Used by
:mod:`mk3s_control.realarm.commission`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.io.runlog import RunLog

if TYPE_CHECKING:
    from mk3s_control.params import RobotParams
    from mk3s_control.realarm.identify import ServoFit
    from mk3s_control.realarm.learning import ModelUncertainty
    from mk3s_control.realarm.trials import TrialSetup

__all__ = [
    "FITTED_UNCERTAINTY",
    "AvailableAccel",
    "ServoModel",
    "available_acceleration",
    "carry_correction",
    "demand_ratio",
    "drive_limits",
    "fit_model",
    "model_room",
]

#: Uncertainty of the learning law after a fit (issue 10: the gains within 3-5 %, the
#: delay exact or a sample off, a few ms of lag left in it).
FITTED_UNCERTAINTY = (0.05, 1, 5e-3)
#: Fewest samples at the limit per joint and direction for the probe to measure it.
_PROBE_SAMPLES = 10


@dataclass(frozen=True)
class AvailableAccel:
    """Acceleration each joint has, per direction [rad/s^2], and where the numbers come from.

    Attributes
    ----------
    up, down : tuple of 3 float
        Largest acceleration in the positive and (as a magnitude) the
        negative direction, the worst along the path.
    source : str
        How they were found.
    """

    up: tuple
    down: tuple
    source: str

    @property
    def limit(self) -> tuple:
        """The symmetric limit the planner gets: the smaller direction per joint."""
        return tuple(min(a, b) for a, b in zip(self.up, self.down, strict=True))


@dataclass(frozen=True)
class ServoModel:
    """What the commissioning knows of the servos: eq. (4) fitted, and its nuisances.

    Attributes
    ----------
    robot : RobotParams
        Gains, input delays (and the data sheet's limits).
    actuator_lag, coulomb_friction : tuple of 3 float
        Nuisances of the fit [s], [rad/s^2].
    uncertainty : ModelUncertainty
        What the learning law covers.
    source : str
        ``"data sheet"`` or ``"identified from trial K"``.
    """

    robot: RobotParams
    actuator_lag: tuple
    coulomb_friction: tuple
    uncertainty: ModelUncertainty
    source: str


def available_acceleration(
    log: RunLog, model: ServoModel, data_sheet: tuple, source: str = "data sheet"
) -> AvailableAccel:
    """Estimate each joint's available acceleration per direction from a linear trial.

    Parameters
    ----------
    log : RunLog
        A trial that did not saturate.
    model : ServoModel
        The fitted servos.
    data_sheet : tuple of 3 float
        The drive's limits on the demand [rad/s^2]: the data sheet's, or
        :func:`drive_limits` of a probe.
    source : str, default "data sheet"
        Where ``data_sheet`` came from (for :attr:`AvailableAccel.source`).

    Returns
    -------
    AvailableAccel
        ``up = A + min d``, ``down = A - max d`` with ``A`` the data sheet's
        limit and ``d`` the low-passed difference between the measured
        acceleration and the fitted model's demand along the path (what a
        repeatable disturbance, friction or a gravity error, adds to the
        drive): the drive's demand stays within ``A``.

    Notes
    -----
    A stand-in behind this one function until the estimate of helper
    ``arms`` lands: a linear trial cannot show the drive's limit itself, so
    ``A`` is the data sheet's.  The demand is eq. (4)'s on the fitted model
    (:class:`~mk3s_control.realarm.demand_limit.DemandPrediction`'s
    correction term is the same difference).
    """
    from mk3s_control.models import joint_model as jm
    from mk3s_control.realarm.demand_limit import lowpass, second_difference

    dt = log.sample_time
    up, down = [], []
    r = model.robot
    for j in range(3):
        kp, kv = r.position_gain[j], r.velocity_gain[j]
        wc = math.sqrt(kp * kv)
        resp = jm.joint_response(
            log.u[:, j], dt, kp, kv, delay=r.input_delay[j], lag=model.actuator_lag[j]
        )
        y = lowpass(log.theta[:, j : j + 1], wc, dt)[:, 0]
        meas = second_difference(y, dt)
        d = lowpass((meas - lowpass(resp.demand[:, None], wc, dt)[:, 0])[:, None], wc, dt)[:, 0]
        moving = np.abs(np.gradient(y, dt)) > 5e-3
        dd = d[moving] if moving.any() else d
        up.append(float(data_sheet[j] + min(0.0, dd.min())))
        down.append(float(data_sheet[j] - max(0.0, dd.max())))
    return AvailableAccel(
        up=tuple(up),
        down=tuple(down),
        source=f"drive limit ({source}) less the disturbance seen along the path in trial 0",
    )


def fit_model(log: RunLog, base: RobotParams, trial: int) -> tuple[ServoModel, ServoFit | None]:
    """Identify the servos from a trial's log; the data sheet's model where it cannot tell.

    Parameters
    ----------
    log : RunLog
        The trial's log (the arm at rest at its first row).
    base : RobotParams
        The data sheet's robot.
    trial : int
        The trial's number (for the model's source).

    Returns
    -------
    tuple of (ServoModel, ServoFit or None)
        The fitted model, with the learning law's uncertainty after a fit,
        and the fit; the data sheet's model with its uncertainty and None
        when the log cannot tell a parameter
        (:class:`~mk3s_control.realarm.identify.IdentificationError`).

    Notes
    -----
    :func:`~mk3s_control.realarm.identify.identify_servos`: eq. (4)'s gains
    and delay, the lag and the Coulomb friction as nuisances.
    """
    from mk3s_control.realarm.identify import IdentificationError, identify_servos
    from mk3s_control.realarm.learning import DATA_SHEET, ModelUncertainty

    try:
        fit = identify_servos(log)
    except IdentificationError:
        return ServoModel(base, (0.0,) * 3, (0.0,) * 3, DATA_SHEET, "data sheet"), None
    robot = base.replace(
        position_gain=fit.position_gain,
        velocity_gain=fit.velocity_gain,
        input_delay=fit.input_delay,
    )
    lag = tuple(j.actuator_lag for j in fit.joints)
    fric = tuple(j.coulomb_friction for j in fit.joints)
    unc = ModelUncertainty(*FITTED_UNCERTAINTY)
    return ServoModel(robot, lag, fric, unc, f"identified from trial {trial}"), fit


def demand_ratio(log: RunLog, model: ServoModel, limits: tuple) -> tuple:
    """Peak estimated demand of a trial over the estimated limit, per joint.

    Parameters
    ----------
    log : RunLog
        The trial's log.
    model : ServoModel
        The fitted servos.
    limits : tuple of 3 float
        The estimated limits [rad/s^2].

    Returns
    -------
    tuple of 3 float
        ``max |demand| / limit``, the demand estimated as the learning law
        does (:class:`~mk3s_control.realarm.demand_limit.DemandPrediction`:
        the model's demand of the data sent, the friction, and what the
        model got wrong about the measured acceleration).

    Notes
    -----
    Eq. (4)'s demand against constraint (5)'s limit.
    """
    from mk3s_control.realarm.demand_limit import DemandPrediction
    from mk3s_control.realarm.learning import learning_cutoff

    r, dt = model.robot, log.sample_time
    out = []
    for j in range(3):
        kp, kv, d = r.position_gain[j], r.velocity_gain[j], r.input_delay[j]
        wc = learning_cutoff(kp, kv, dt, delay=d, uncertainty=model.uncertainty)
        pred = DemandPrediction(
            log.u[:, j],
            log.theta[:, j],
            dt,
            kp,
            kv,
            d,
            model.actuator_lag[j],
            wc,
            limits[j],
            model.coulomb_friction[j],
        )
        out.append(float(np.abs(pred(log.u[:, j])).max() / limits[j]))
    return tuple(out)


def carry_correction(old: TrialSetup, u_old: np.ndarray, new: TrialSetup) -> np.ndarray:
    """Carry a learned correction to a retimed plan of the same path, along the path.

    Parameters
    ----------
    old : TrialSetup
        The plan the correction was learned on.
    u_old : ndarray, shape (m, 3)
        Its learned taught data [rad] (``old.rows`` rows or fewer).
    new : TrialSetup
        The retimed plan.

    Returns
    -------
    ndarray, shape (new.rows, 3)
        ``new``'s compensator data plus the old correction ``u_old - base``
        taken at the same point of the path (the end effector's arc length
        along the plan): in the pre-roll at the same time before the start,
        after the plan at the same time after its end.

    Notes
    -----
    A repeatable disturbance (gravity, friction) depends on where the arm
    is, not when: the correction at a point of the path is a good start
    for the retimed plan's learning (eq. 4's gain error, which scales with
    the speed, is learned again).
    """
    u_old = old.held(u_old)
    b_old = old.held(old.base)
    delta = u_old - b_old

    def arc(setup):
        x = np.asarray(setup.plan.trajectory.x)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
        return s

    s_old, s_new = arc(old), arc(new)
    n_old, n_new = len(s_old), len(s_new)
    out = new.held(new.base).copy()
    po, pn = old.preroll, new.preroll
    # pre-roll: the same time before the start (the old pre-roll's first row where longer)
    for k in range(pn):
        out[k] += delta[max(0, po - (pn - k))]
    # the plan: the same arc length (the first sample where the arm rests at a point)
    idx = np.searchsorted(s_old, s_new, side="left").clip(0, n_old - 1)
    out[pn : pn + n_new] += delta[po + idx]
    # after the plan: the same time after its end
    for k in range(pn + n_new, new.rows):
        out[k] += delta[min(po + n_old + (k - pn - n_new), old.rows - 1)]
    return out


def drive_limits(probes: list, model: ServoModel, data_sheet: tuple) -> tuple[tuple, str]:
    """Return the drive's acceleration limit per joint from limit probes at safe poses.

    Parameters
    ----------
    probes : list of RunLog
        The logs of :func:`~mk3s_control.realarm.capability.limit_probe`'s
        taught data, one a pose.
    model : ServoModel
        The fitted servos.
    data_sheet : tuple of 3 float
        The data sheet's limits [rad/s^2], where the probes measured nothing.

    Returns
    -------
    tuple of (tuple of 3 float, str)
        Per joint the least, over the poses and the two directions, of the
        median acceleration at the samples the probe held the joint at its
        limit (its bang-bang moves accelerate with the friction against them
        and brake with it, so on a friction-only joint the median is the
        drive's own); the data sheet's where a joint was not measured both
        ways at every pose; and a line saying which.

    Notes
    -----
    :func:`~mk3s_control.realarm.capability.estimate_capability` (helper
    ``arms``'s) finds the samples at the limit: eq. (4)'s demand against
    what was achieved.  The median, not a low quantile: the probe holds
    each joint at its limit through each bang (0.2 s), a plateau the
    filter's smear (``1 / 60`` s) leaves flat.  Where gravity takes part of
    the drive's torque the limit depends on the pose and the direction:
    the least over the poses is the worst the path is likely to meet;
    :func:`available_acceleration` takes the disturbance off along the path.
    """
    from mk3s_control.realarm.capability import estimate_capability

    robot = model.robot.replace(max_joint_accel=tuple(data_sheet))
    caps = [estimate_capability(p, robot) for p in probes]
    out, measured = [], []
    for j in range(3):
        sides = []
        for cap in caps:
            for sign in (1, -1):
                sel = cap.limited[:, j] == sign
                if sel.sum() >= _PROBE_SAMPLES:
                    sides.append(float(np.median(sign * cap.achieved[sel, j])))
        if len(sides) == 2 * len(caps):
            out.append(min(sides))
            measured.append(j + 1)
        else:
            out.append(float(data_sheet[j]))
    which = ", ".join(f"j{j}" for j in measured) or "none"
    return tuple(out), (
        f"limit probes at the path's start, middle and end (measured: {which}; else the "
        "data sheet)"
    )


def model_room(setup: TrialSetup, model: ServoModel, limits: tuple) -> np.ndarray:
    """Peak demand of a plan's compensator data on the fitted model, per joint limit.

    Parameters
    ----------
    setup : TrialSetup
        The plan on the trials' time base.
    model : ServoModel
        The fitted servos (gains, delays, lag, friction).
    limits : tuple of 3 float
        The estimated limits [rad/s^2].

    Returns
    -------
    ndarray, shape (3,)
        ``(max |Kv (Kp (u - theta) - thetad)| + c) / limit`` per joint over
        the trial's data (both ends of every sample, the fitted delay and
        lag, no limit), ``c`` the fitted Coulomb friction the drive supplies
        on top.

    Notes
    -----
    :func:`~mk3s_control.realarm.trials.learning_room` with the fitted lag
    and friction, on the fast joint model
    (:func:`~mk3s_control.models.joint_model.joint_response`): the demand of
    eq. (4) against constraint (5).
    """
    from mk3s_control.models import joint_model as jm

    u = setup.held(setup.base)
    r = model.robot
    out = np.empty(3)
    for j in range(3):
        resp = jm.joint_response(
            u[:, j],
            setup.sample_time,
            r.position_gain[j],
            r.velocity_gain[j],
            lag=model.actuator_lag[j],
            delay=r.input_delay[j],
        )
        peak = max(np.abs(resp.demand).max(), np.abs(resp.demand_end).max())
        out[j] = (peak + model.coulomb_friction[j]) / limits[j]
    return out
