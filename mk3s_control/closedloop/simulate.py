"""Closed-loop time-domain evaluation: taught data through the saturating servos.

The taught data ``u`` (one sample per ``dt``) is held constant over each
sample interval, as a DAC does, and drives the three decoupled joint servos
of eq. (4) with acceleration saturation.  Two engines compute the response:

``"control"``
    The reference: :func:`~mk3s_control.models.servo.arm_servo_nlsys`, sampled with
    the input held by :func:`~mk3s_control.models.servo.sample_nlsys` (scipy's
    adaptive RK45 over each sample, rtol 1e-10), run by
    ``control.input_output_response``.
``"fast"``
    This module's engine.  Over each sample the input is constant, so a
    joint that stays in the linear region moves by the exact
    zero-order-hold step ``x+ = Phi x + Gamma u``
    (:func:`~mk3s_control.models.servo.joint_zoh`, python-control's
    ``sample_system``): while a joint stays linear its whole response is
    that recursion run as one IIR filter (``scipy.signal.lfilter``).  From
    the first sample in which the joint's demand leaves its limit -- at
    either end of the sample or at the demand's extremum between
    (:func:`interval_peak_demand`) -- a scalar engine takes over: linear
    samples by the same exact step, saturated ones on the exact
    constant-acceleration parabola, and the samples in which the joint
    enters or leaves saturation by fine RK4 sub-steps.  It agrees with the
    reference to about 1e-9 rad.

Both engines start from ``initial_state``; :func:`~mk3s_control.closedloop.loop.evaluate`
passes the plan's start ``(q[0], qd[0])``, so a plan that starts at rest
starts the arm at rest there and the first taught sample starts the motion.

A pure input delay of ``d_j`` whole samples (``input_delay``: the servo acts
on ``u[k - d_j]``, ``u[i < 0]`` given by ``prior_input``, default ``u[0]``)
is modelled by each engine in its own way: the fast engine shifts the held
input before it runs, which is exact for a sample delay under the zero-order
hold; the reference puts a discrete delay line (a python-control
``StateSpace`` shift register,
:func:`~mk3s_control.closedloop.reference.delay_line`) in series with the
sampled servos.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.choices import ENGINES
from mk3s_control.closedloop.reference import reference_engine
from mk3s_control.exceptions import ParameterError
from mk3s_control.models.servo import joint_transition, joint_zoh, late_input
from mk3s_control.params import RobotParams
from mk3s_control.slack import SIM_RTOL, beyond

if TYPE_CHECKING:
    import control

__all__ = [
    "ServoResponse",
    "delayed_input",
    "interval_peak_demand",
    "run_servos",
    "simulate_servos",
]


@dataclass(frozen=True)
class ServoResponse:
    """Joint response of the three saturating servos, sampled every ``dt``.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    theta : ndarray, shape (n, 3)
        Joint angles [rad].
    thetad : ndarray, shape (n, 3)
        Joint velocities [rad/s].
    thetadd : ndarray, shape (n, 3)
        Joint accelerations [rad/s^2] just after each sample (saturated,
        eq. (4), with the new taught sample).
    demand : ndarray, shape (n, 3)
        Unsaturated acceleration demand ``Kv (Kp (u - theta) - thetad)``
        [rad/s^2] at each sample.
    demand_end : ndarray, shape (n, 3)
        The demand at the end of the interval that starts at each sample,
        with that sample's (held) input and the next sample's state; the
        last row repeats ``demand``.
    peak_demand : ndarray, shape (n, 3)
        Largest ``|demand|`` over the interval that starts at each sample:
        its two ends and, where the joint is linear at both, the demand's
        extremum between them (:func:`interval_peak_demand`) [rad/s^2].
    saturated : ndarray of bool, shape (n, 3)
        True where ``peak_demand`` exceeds the joint's limit past the
        simulation's slack (:func:`~mk3s_control.slack.beyond`, ``SIM_RTOL``): the joint
        saturates at some instant of the sample interval.
    """

    t: np.ndarray
    theta: np.ndarray
    thetad: np.ndarray
    thetadd: np.ndarray
    demand: np.ndarray
    demand_end: np.ndarray
    peak_demand: np.ndarray
    saturated: np.ndarray

    def __repr__(self) -> str:
        from mk3s_control.display import short_repr

        return short_repr(
            "ServoResponse",
            {
                "samples": int(self.t.shape[0]),
                "sample_time": float(self.t[1] - self.t[0]) if self.t.shape[0] > 1 else math.nan,
                "saturated_samples": tuple(int(k) for k in self.saturated.sum(axis=0)),
            },
        )

    def to_timeresponse(self) -> control.TimeResponseData:
        """Return the response as python-control's ``TimeResponseData``, signals named.

        Returns
        -------
        control.TimeResponseData
            ``time`` [s]; outputs ``theta1..3`` [rad], ``thetad1..3``
            [rad/s], ``thetadd1..3`` [rad/s^2] and the unsaturated
            ``demand1..3`` [rad/s^2]; states ``theta1, thetad1, theta2, ...``
            (the order of :func:`~mk3s_control.models.servo.arm_servo_ss`); no
            inputs (the taught data are not part of a ServoResponse: see
            :meth:`~mk3s_control.closedloop.loop.ClosedLoopResult.to_timeresponse`).
            ``response.outputs["theta1"]`` and python-control's ``plot()``
            and ``to_pandas()`` take the names.

        Notes
        -----
        The servos of eq. (4) for the three joints.
        """
        import control

        joints = (1, 2, 3)
        outputs = np.vstack([self.theta.T, self.thetad.T, self.thetadd.T, self.demand.T])
        states = np.stack([self.theta.T, self.thetad.T], axis=1).reshape(6, -1)
        return control.TimeResponseData(
            np.asarray(self.t),
            outputs,
            states,
            issiso=False,
            output_labels=[
                f"{s}{j}" for s in ("theta", "thetad", "thetadd", "demand") for j in joints
            ],
            state_labels=[f"{s}{j}" for j in joints for s in ("theta", "thetad")],
            sysname="arm_servo",
            title="Saturating joint servos, eq. (4)",
        )


def _check_inputs(
    u: ArrayLike,
    dt: float,
    kp: ArrayLike,
    kv: ArrayLike,
    accel_max: ArrayLike,
    initial_state: ArrayLike | None,
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    u = v.finite_array("u", u)
    if u.ndim != 2 or u.shape[1] != 3 or u.shape[0] < 2:
        raise ParameterError(f"u must have shape (n, 3) with n >= 2, got {u.shape}")
    dt = v.sample_time("dt", dt)
    kp = v.positive_vector("kp", kp, 3)
    kv = v.positive_vector("kv", kv, 3)
    amax = v.positive_vector("accel_max", accel_max, 3, allow_inf=True)
    if initial_state is None:
        x0 = np.column_stack([u[0], np.zeros(3)])
    else:
        x0 = v.finite_array("initial_state", initial_state)
        if x0.shape != (3, 2):
            raise ParameterError(
                f"initial_state must have shape (3, 2) (theta, thetad per joint), got {x0.shape}"
            )
    return u, dt, kp, kv, amax, x0


def simulate_servos(
    u: ArrayLike,
    dt: float,
    kp: ArrayLike,
    kv: ArrayLike,
    accel_max: ArrayLike,
    *,
    initial_state: ArrayLike | None = None,
    engine: str = "fast",
    substeps: int = 64,
    input_delay: ArrayLike = 0,
    prior_input: ArrayLike | None = None,
) -> ServoResponse:
    """Simulate the three saturating joint servos driven by held taught data.

    Parameters
    ----------
    u : array_like, shape (n, 3)
        Taught data [rad], one row per sample, held over each sample interval.
    dt : float
        Sample time [s].
    kp, kv : float or array_like, shape (3,)
        Servo gains [1/s] of the *real* servos (they may differ from the
        compensator's model).
    accel_max : float or array_like, shape (3,)
        Joint acceleration limits [rad/s^2]; ``inf`` disables saturation.
    initial_state : array_like, shape (3, 2), optional
        ``(theta, thetad)`` per joint at ``t = 0`` [rad, rad/s]; default at
        rest at ``u[0]``.
    engine : {"fast", "control"}, keyword-only
        ``"fast"`` (default) or the python-control reference ``"control"``.
    substeps : int, keyword-only, default 64
        RK4 sub-steps per sample in the samples where a joint enters or
        leaves saturation (fast engine only).
    input_delay : int or array_like of int, shape (3,), keyword-only, default 0
        Pure input delay ``d_j`` per joint [samples]: the servo acts on
        ``u[k - d_j]`` in the interval starting at sample ``k``.
    prior_input : array_like, shape (3,), optional, keyword-only
        The taught data before the first sample, ``u[i < 0]`` [rad], that a
        delayed servo acts on first; default ``u[0]``.

    Returns
    -------
    ServoResponse
        Samples at ``t = k dt``, ``k = 0..n-1``; its demand is formed with
        the delayed input the servo acts on.

    Raises
    ------
    ParameterError
        For a bad shape, non-finite data, non-positive gains, limits or
        ``dt``, or an unknown engine.

    Notes
    -----
    Eq. (4): ``thetadd = sat[Kv {Kp (u - theta) - thetad}]`` per joint.
    The delay is not in eq. (4) (``d = 0`` there); a real controller's
    input buffer adds it.
    """
    u, dt, kp, kv, amax, x0 = _check_inputs(u, dt, kp, kv, accel_max, initial_state)
    if engine not in ENGINES:
        raise ParameterError(f"engine must be one of {ENGINES}, got {engine!r}")
    if int(substeps) != substeps or substeps < 1:
        raise ParameterError(f"substeps must be a positive integer, got {substeps!r}")
    delay = v.delay_vector("input_delay", input_delay, 3)
    prior = u[0] if prior_input is None else v.finite_array("prior_input", prior_input)
    if prior.shape != (3,):
        raise ParameterError(f"prior_input must have shape (3,), got {prior.shape}")
    return _simulate(u, dt, kp, kv, amax, x0, engine, int(substeps), delay, prior)


def run_servos(
    u: np.ndarray,
    dt: float,
    robot: RobotParams,
    initial_state: np.ndarray,
    *,
    engine: str,
    input_delay: tuple = (0, 0, 0),
    prior_input: np.ndarray,
) -> ServoResponse:
    """Simulate the servos of a validated robot on taught data the toolbox computed (no checks).

    Parameters
    ----------
    u : ndarray, shape (n, 3)
        Taught data [rad], finite (a compensator's output).
    dt : float
        Sample time [s] of a validated trajectory.
    robot : RobotParams
        The servos that run (validated): gains, acceleration limits.
    initial_state : ndarray, shape (3, 2)
        ``(theta, thetad)`` per joint at ``t = 0`` [rad, rad/s].
    engine : {"fast", "control"}, keyword-only
        A validated ``[simulation] engine``.
    input_delay : tuple of 3 int, keyword-only, default (0, 0, 0)
        Pure input delay per joint [samples], ``>= 0``.
    prior_input : ndarray, shape (3,), keyword-only
        The data before the first sample [rad].

    Returns
    -------
    ServoResponse
        As :func:`simulate_servos`.

    Notes
    -----
    Eq. (4), as :func:`simulate_servos`, which checks raw arguments and
    then runs the same code; this is the closed loop's entry
    (:func:`~mk3s_control.closedloop.loop.evaluate`), whose inputs were
    checked where they were made.
    """
    kp, kv = np.asarray(robot.position_gain), np.asarray(robot.velocity_gain)
    amax = np.asarray(robot.max_joint_accel)
    return _simulate(u, dt, kp, kv, amax, initial_state, engine, 64, input_delay, prior_input)


def _simulate(u, dt, kp, kv, amax, x0, engine, substeps, delay, prior) -> ServoResponse:
    """Eq. (4) on checked arguments: the engines, the demand and its peaks."""
    if engine == "control":
        theta, thetad = reference_engine(u, dt, kp, kv, amax, x0, delay, prior)
        peaks = [None] * 3
        u = late_input(u, delay, prior)
    else:
        u = late_input(u, delay, prior)
        theta, thetad, peaks = _simulate_fast(u, dt, kp, kv, amax, x0, substeps)
    demand = kv * (kp * (u - theta) - thetad)
    demand_end = demand.copy()
    demand_end[:-1] = kv * (kp * (u[:-1] - theta[1:]) - thetad[1:])
    peak = np.abs(demand)
    for j in range(3):
        if peaks[j] is not None:
            peak[:-1, j] = peaks[j]  # the fast engine found the joint linear: its own peaks
            continue
        peak[:-1, j] = _peak(demand[:-1, j], demand_end[:-1, j], thetad[:-1, j], kp[j], kv[j], dt)
    return ServoResponse(
        t=np.arange(u.shape[0]) * dt,
        theta=theta,
        thetad=thetad,
        thetadd=np.clip(demand, -amax, amax),
        demand=demand,
        demand_end=demand_end,
        peak_demand=peak,
        saturated=beyond(peak, amax, SIM_RTOL),
    )


def delayed_input(
    u: ArrayLike, input_delay: ArrayLike, *, prior_input: ArrayLike | None = None
) -> np.ndarray:
    """Return the held input a servo with a pure sample delay acts on.

    Parameters
    ----------
    u : array_like, shape (n, 3)
        Taught data [rad], one row per sample.
    input_delay : int or array_like of int, shape (3,)
        Delay ``d_j`` per joint [samples], ``>= 0``.
    prior_input : array_like, shape (3,), optional, keyword-only
        The data before the first sample [rad]; default ``u[0]``.

    Returns
    -------
    ndarray, shape (n, 3)
        ``u[k - d_j, j]``: the data ``d_j`` samples late, ``prior_input``
        before the first sample.

    Raises
    ------
    ParameterError
        For a bad shape, non-finite data or a delay that is not whole
        samples ``>= 0``.

    Notes
    -----
    Not part of eq. (4); see :func:`simulate_servos`.

    Examples
    --------
    >>> delayed_input([[0, 0, 0], [1, 1, 1], [2, 2, 2]], [1, 0, 2])[:, 0].tolist()
    [0.0, 0.0, 1.0]
    """
    u = v.finite_array("u", u)
    if u.ndim != 2 or u.shape[1] != 3 or u.shape[0] < 1:
        raise ParameterError(f"u must have shape (n, 3), got {u.shape}")
    prior = u[0] if prior_input is None else v.finite_array("prior_input", prior_input)
    if prior.shape != (3,):
        raise ParameterError(f"prior_input must have shape (3,), got {prior.shape}")
    return late_input(u, v.delay_vector("input_delay", input_delay, 3), prior)


def interval_peak_demand(
    demand: ArrayLike,
    demand_end: ArrayLike,
    thetad: ArrayLike,
    kp: float,
    kv: float,
    dt: float,
) -> np.ndarray:
    """Largest ``|demand|`` of a linear joint over each held sample, ends and between.

    Parameters
    ----------
    demand, demand_end : ndarray, shape (n,)
        Eq. (4)'s unsaturated demand ``z = Kv (Kp (u - theta) - thetad)`` at the
        start and at the end of each sample interval [rad/s^2].
    thetad : ndarray, shape (n,)
        Joint velocity at the start of each interval [rad/s].
    kp, kv : float
        Gains [1/s], > 0.
    dt : float
        Sample time [s], > 0.

    Returns
    -------
    ndarray, shape (n,)
        ``max |z|`` over each closed interval [rad/s^2].

    Raises
    ------
    ParameterError
        For non-positive gains or ``dt``, or arrays of different shapes.

    Notes
    -----
    With ``u`` held and the joint linear, ``z' = -Kv (Kp thetad + z)`` and
    ``z'' = -Kv (z' + Kp z)``: ``z`` obeys the servo's own homogeneous
    equation, so ``(z, z')`` moves by the closed-form transition of
    :func:`~mk3s_control.models.servo.joint_transition`.  The first zero of
    ``z'`` after the start is found in closed form (under-, over- or
    critically damped); later extrema of a damped oscillation are smaller.
    Where the demand at an end is beyond the limit the joint saturates
    anyway and this bound is not needed; it is then still the linear
    model's value.  Eq. (4).
    """
    demand = v.finite_array("demand", demand)
    demand_end = v.finite_array("demand_end", demand_end)
    thetad = v.finite_array("thetad", thetad)
    if not (demand.shape == demand_end.shape == thetad.shape) or demand.ndim != 1:
        raise ParameterError(
            f"demand, demand_end and thetad must have one shape (n,), got {demand.shape}, "
            f"{demand_end.shape}, {thetad.shape}"
        )
    kp, kv = v.positive_scalar("kp", kp), v.positive_scalar("kv", kv)
    return _peak(demand, demand_end, thetad, kp, kv, v.sample_time("dt", dt))


def _peak(z0, z1, w0, kp, kv, dt):
    """:func:`interval_peak_demand` on checked arrays."""
    sigma, w2 = 0.5 * kv, kp * kv
    a = -kv * (kp * w0 + z0)  # z'(0)
    b = w2 * z0 + sigma * a
    disc = sigma * sigma - w2
    with np.errstate(divide="ignore", invalid="ignore"):
        if disc < -1e-9 * w2:  # z' = e^{-sigma t} (a cos(wd t) - b/wd sin(wd t))
            wd = np.sqrt(-disc)
            tau = np.mod(np.arctan2(a * wd, b), np.pi) / wd
        elif disc > 1e-9 * w2:  # a cosh(r t) - b/r sinh(r t)
            r = np.sqrt(disc)
            ratio = a * r / b
            tau = np.where((ratio > 0) & (ratio < 1), np.arctanh(ratio) / r, -1.0)
        else:  # a - b t
            tau = np.where(b != 0, a / b, -1.0)
    inside = np.isfinite(tau) & (tau > 0) & (tau < dt)
    tau = np.where(inside, tau, 0.0)
    p00, p01, _, _ = joint_transition(kp, kv, tau)
    z_ext = np.where(inside, p00 * z0 + p01 * a, 0.0)
    return np.maximum(np.maximum(np.abs(z0), np.abs(z1)), np.abs(z_ext))


def _simulate_fast(u, dt, kp, kv, amax, x0, substeps):
    """Per-joint engine: u (n, 3), x0 (3, 2) -> theta, thetad (n, 3), and each joint's peaks.

    The peak demands of a joint that stayed linear (shape (n - 1,)) come with
    it; None for a joint the scalar engine redid.
    """
    n = u.shape[0]
    theta = np.empty((n, 3))
    thetad = np.empty((n, 3))
    peaks = []
    for j in range(3):
        phi, gam = joint_zoh(kp[j], kv[j], dt)
        theta[:, j], thetad[:, j] = _linear_joint(u[:, j], phi, gam, x0[j])
        peak = _saturating_joint(
            u[:, j],
            dt,
            float(kp[j]),
            float(kv[j]),
            float(amax[j]),
            phi,
            gam,
            substeps,
            theta[:, j],
            thetad[:, j],
        )
        peaks.append(peak)
    return theta, thetad, peaks


def _linear_joint(u, phi, gam, x0):
    """Run the exact ZOH recursion ``x+ = Phi x + Gamma u`` of one joint as two IIR filters.

    Relative to rest at ``theta0 = x0[0]`` the recursion is driven by
    ``u - theta0``; its initial state ``(0, omega0)`` enters through the
    filters' initial conditions (the outputs it would have had one and two
    samples before, ``Phi^-1`` and ``Phi^-2`` of it, with zero input).
    """
    p00, p01, p10, p11 = phi.ravel().tolist()
    g0, g1 = gam.tolist()
    tr, det = p00 + p11, p00 * p11 - p01 * p10
    a = np.array([1.0, -tr, det])
    b_t = np.array([0.0, g0, p01 * g1 - p11 * g0])
    b_w = np.array([0.0, g1, p10 * g0 - p00 * g1])
    th0, w0 = float(x0[0]), float(x0[1])
    drive = u - th0
    if w0 == 0.0:
        return th0 + scipy.signal.lfilter(b_t, a, drive), scipy.signal.lfilter(b_w, a, drive)
    inv = np.array([[p11, -p01], [-p10, p00]]) / det
    e1 = inv @ np.array([0.0, w0])
    e2 = inv @ e1
    zi_t = scipy.signal.lfiltic(b_t, a, [e1[0], e2[0]])
    zi_w = scipy.signal.lfiltic(b_w, a, [e1[1], e2[1]])
    theta = th0 + scipy.signal.lfilter(b_t, a, drive, zi=zi_t)[0]
    return theta, scipy.signal.lfilter(b_w, a, drive, zi=zi_w)[0]


def _saturating_joint(u, dt, kp, kv, amax, phi, gam, substeps, theta, thetad):
    """Redo a joint by the scalar engine from the first sample that leaves the linear region.

    ``theta``, ``thetad`` hold the linear response and are changed in place.
    Returns the linear response's peak demands if it never leaves the
    linear region, else None.
    """
    z0 = kv * (kp * (u[:-1] - theta[:-1]) - thetad[:-1])
    z1 = kv * (kp * (u[:-1] - theta[1:]) - thetad[1:])
    peak = _peak(z0, z1, thetad[:-1], kp, kv, dt)
    bad = np.flatnonzero(peak > amax)
    if bad.size == 0:
        return peak
    k = int(bad[0])
    th, om = _joint_fast(
        u[k:].tolist(), dt, kp, kv, amax, float(theta[k]), float(thetad[k]), phi, gam, substeps
    )
    theta[k:], thetad[k:] = th, om
    return None


def _interior_peak(kp: float, kv: float, dt: float) -> Callable[[float, float], float]:
    """Scalar ``(z0, z0') -> |z|`` at the first interior extremum in ``(0, dt)``, or 0."""
    sigma, w2 = 0.5 * kv, kp * kv
    disc = sigma * sigma - w2
    if disc < -1e-9 * w2:
        wd = math.sqrt(-disc)

        def peak(z0, a):
            tau = math.fmod(math.atan2(a * wd, w2 * z0 + sigma * a) + math.pi, math.pi) / wd
            if not 0.0 < tau < dt:
                return 0.0
            c, sn = math.cos(wd * tau), math.sin(wd * tau) / wd
            return abs(math.exp(-sigma * tau) * ((c + sigma * sn) * z0 + sn * a))

        return peak

    def peak_damped(z0, a):  # over- or critically damped: the vectorised closed form
        z = np.array([z0])
        return float(_peak(z, z, np.array([-(a / kv + z0) / kp]), kp, kv, dt)[0])

    return peak_damped


def _joint_fast(u, dt, kp, kv, amax, th, om, phi, gam, substeps):
    p00, p01, p10, p11 = (float(x) for x in phi.ravel())
    interior = _interior_peak(kp, kv, dt)
    g0, g1 = float(gam[0]), float(gam[1])
    h = dt / substeps
    half_dt2 = 0.5 * dt * dt
    n = len(u)
    out_t = [0.0] * n
    out_w = [0.0] * n
    out_t[0], out_w[0] = th, om
    for k in range(n - 1):
        uk = u[k]
        z0 = kv * (kp * (uk - th) - om)
        if -amax <= z0 <= amax:
            # linear region at the start: exact ZOH step, kept if linear at the end and between
            th1 = p00 * th + p01 * om + g0 * uk
            om1 = p10 * th + p11 * om + g1 * uk
            z1 = kv * (kp * (uk - th1) - om1)
            done = -amax <= z1 <= amax and interior(z0, -kv * (kp * om + z0)) <= amax
        else:
            # saturated at the start: exact parabola, kept if z stays beyond the limit
            acc = amax if z0 > 0 else -amax
            th1 = th + om * dt + acc * half_dt2
            om1 = om + acc * dt
            z1 = kv * (kp * (uk - th1) - om1)
            done = (z1 >= amax) if acc > 0 else (z1 <= -amax)
            if done:
                # z is a quadratic in t along the parabola: check its interior extremum
                te = -(om + acc / kp) / acc
                if 0.0 < te < dt:
                    ze = kv * (kp * (uk - (th + om * te + 0.5 * acc * te * te)) - (om + acc * te))
                    done = (ze >= amax) if acc > 0 else (ze <= -amax)
        if not done:
            # the joint enters or leaves saturation inside this sample: fine RK4
            th1, om1 = th, om
            for _ in range(substeps):
                th1, om1 = _rk4_scalar(th1, om1, uk, kp, kv, amax, h)
        th, om = th1, om1
        out_t[k + 1], out_w[k + 1] = th, om
    return out_t, out_w


def _rk4_scalar(th, om, u, kp, kv, amax, h):
    def acc(t_, w_):
        z = kv * (kp * (u - t_) - w_)
        return amax if z > amax else (-amax if z < -amax else z)

    k1w = acc(th, om)
    k2t, k2w = om + 0.5 * h * k1w, acc(th + 0.5 * h * om, om + 0.5 * h * k1w)
    k3t, k3w = om + 0.5 * h * k2w, acc(th + 0.5 * h * k2t, om + 0.5 * h * k2w)
    k4t, k4w = om + h * k3w, acc(th + h * k3t, om + h * k3w)
    return (
        th + h / 6 * (om + 2 * k2t + 2 * k3t + k4t),
        om + h / 6 * (k1w + 2 * k2w + 2 * k3w + k4w),
    )
