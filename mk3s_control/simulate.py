"""Closed-loop time-domain evaluation: taught data through the saturating servos.

The taught data ``u`` (one sample per ``dt``) is held constant over each
sample interval, as a DAC does, and drives the three decoupled joint servos
of eq. (4) with acceleration saturation.  Two engines compute the response:

``"control"``
    The reference: :func:`~mk3s_control.servo.arm_servo_nlsys`, sampled with
    the input held by :func:`~mk3s_control.servo.sample_nlsys` (scipy's
    adaptive RK45 over each sample, rtol 1e-10), run by
    ``control.input_output_response``.
``"fast"``
    This module's fixed-step engine.  Over each sample the input is
    constant, so a joint that stays in the linear region moves by the exact
    zero-order-hold step ``x+ = Phi x + Gamma u``
    (:func:`~mk3s_control.servo.joint_zoh`) and a joint that stays
    saturated moves on the exact constant-acceleration parabola; only the
    few samples in which a joint enters or leaves saturation are integrated
    with fine RK4 sub-steps.  It agrees with the reference to about 1e-9 rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import validation as v
from .choices import ENGINES
from .exceptions import ParameterError
from .servo import joint_zoh

__all__ = ["ServoResponse", "simulate_servos"]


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
    saturated : ndarray of bool, shape (n, 3)
        True where ``|demand|`` or ``|demand_end|`` exceeds the joint's
        limit: the joint saturates at the start or at the end of the
        sample interval.
    """

    t: np.ndarray
    theta: np.ndarray
    thetad: np.ndarray
    thetadd: np.ndarray
    demand: np.ndarray
    demand_end: np.ndarray
    saturated: np.ndarray


def _check_inputs(u, dt, kp, kv, accel_max, initial_state):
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
    u,
    dt,
    kp,
    kv,
    accel_max,
    *,
    initial_state=None,
    engine="fast",
    substeps=64,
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

    Returns
    -------
    ServoResponse
        Samples at ``t = k dt``, ``k = 0..n-1``.

    Raises
    ------
    ParameterError
        For a bad shape, non-finite data, non-positive gains, limits or
        ``dt``, or an unknown engine.

    Notes
    -----
    Eq. (4): ``thetadd = sat[Kv {Kp (u - theta) - thetad}]`` per joint.
    """
    u, dt, kp, kv, amax, x0 = _check_inputs(u, dt, kp, kv, accel_max, initial_state)
    if engine not in ENGINES:
        raise ParameterError(f"engine must be one of {ENGINES}, got {engine!r}")
    if int(substeps) != substeps or substeps < 1:
        raise ParameterError(f"substeps must be a positive integer, got {substeps!r}")
    if engine == "control":
        theta, thetad = _simulate_control(u, dt, kp, kv, amax, x0)
    else:
        theta, thetad = _simulate_fast(u, dt, kp, kv, amax, x0, int(substeps))
    demand = kv * (kp * (u - theta) - thetad)
    demand_end = demand.copy()
    demand_end[:-1] = kv * (kp * (u[:-1] - theta[1:]) - thetad[1:])
    return ServoResponse(
        t=np.arange(u.shape[0]) * dt,
        theta=theta,
        thetad=thetad,
        thetadd=np.clip(demand, -amax, amax),
        demand=demand,
        demand_end=demand_end,
        saturated=(np.abs(demand) > amax) | (np.abs(demand_end) > amax),
    )


def _simulate_control(u, dt, kp, kv, amax, x0):
    import control

    from .servo import arm_servo_nlsys, sample_nlsys

    t = np.arange(u.shape[0]) * dt
    sys = sample_nlsys(arm_servo_nlsys(kp, kv, amax), dt)
    # states are ordered joint1_theta, joint1_omega, joint2_theta, ...
    # initial state positional: control 0.10.1 names it X0, 0.10.2 initial_state (X0 warns)
    res = control.input_output_response(sys, t, u.T, x0.reshape(-1))
    out = np.asarray(res.outputs)
    return out[0:3].T.copy(), out[3:6].T.copy()


def _simulate_fast(u, dt, kp, kv, amax, x0, substeps):
    """Scalar per-joint engine: u (n, 3), x0 (3, 2) -> theta, thetad (n, 3).

    The joints are decoupled, so each is integrated on its own in plain
    Python floats, which is faster than small numpy arrays for this
    sequential recursion.
    """
    n = u.shape[0]
    theta = np.empty((n, 3))
    thetad = np.empty((n, 3))
    for j in range(3):
        phi, gam = joint_zoh(kp[j], kv[j], dt)
        theta[:, j], thetad[:, j] = _joint_fast(
            u[:, j].tolist(),
            dt,
            float(kp[j]),
            float(kv[j]),
            float(amax[j]),
            float(x0[j, 0]),
            float(x0[j, 1]),
            phi,
            gam,
            substeps,
        )
    return theta, thetad


def _joint_fast(u, dt, kp, kv, amax, th, om, phi, gam, substeps):
    p00, p01, p10, p11 = (float(x) for x in phi.ravel())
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
            # linear region at the start: exact ZOH step, kept if still linear at the end
            th1 = p00 * th + p01 * om + g0 * uk
            om1 = p10 * th + p11 * om + g1 * uk
            z1 = kv * (kp * (uk - th1) - om1)
            done = -amax <= z1 <= amax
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
