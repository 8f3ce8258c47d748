"""Discrete-time model of one joint servo, fast enough to sit inside an optimiser.

The identification (:mod:`mk3s_control.realarm.identify`) simulates the servo model
hundreds of times per joint, and the learning law
(:mod:`mk3s_control.realarm.learning`) predicts the demand of new taught data on it.
This module is that model: eq. (4) with an input delay of whole samples and
an optional first-order lag ``tau`` on the saturated demand (the actuator
lag of :mod:`mk3s_control.models.real_servo`), driven by taught data held over each
sample (zero-order hold)::

    u_d[k] = u[k - d]                                      (u[i < 0] = u[0])
    z      = Kv (Kp (u_d - theta) - thetad)                 demand, eq. (4)
    tau a' = sat(z) - a,  thetadd = a                       (tau = 0: thetadd = sat(z))

In the linear region the model is the ZOH sample of
``G(s) = Kp Kv / (tau s^3 + s^2 + Kv s + Kp Kv)`` (``tau = 0``: eq. 3/4's
``Kp Kv / (s^2 + Kv s + Kp Kv)``), as ``control.sample_system`` computes it
(:func:`model_tf` returns that python-control system, a test holds the
two equal).

Engine.  Runs of samples in the linear region are computed at once with
``scipy.signal.lfilter``: the ZOH state-space ``x+ = Phi x + Gamma u`` is
turned into one recursion per state with the Faddeev-LeVerrier
adjugate, and the initial state enters as an impulse response.  Only
around saturation is the model stepped sample by sample: exactly in the
mode (linear or saturated) the sample starts in when that mode holds at its
end, otherwise with 16 exact sub-steps whose mode is decided at each
sub-step.  A log that never saturates costs a few ``lfilter`` calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
import scipy.signal
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError

if TYPE_CHECKING:
    import control

__all__ = [
    "JointResponse",
    "delayed",
    "disturbance_response",
    "joint_response",
    "model_tf",
    "zoh_matrices",
]

#: Samples a joint must stay linear before the linear runs are vectorised again.
_CALM_SAMPLES = 8
#: Exact sub-steps of a sample in which the joint enters or leaves saturation.
_SUBSTEPS = 16
#: Longest run handed to lfilter at once [samples].
_CHUNK = 4096


@dataclass(frozen=True, eq=False)
class JointResponse:
    """Response of one joint model to held taught data.

    Attributes
    ----------
    theta : ndarray, shape (n,)
        Joint angle at each sample [rad].
    thetad : ndarray, shape (n,)
        Joint velocity at each sample [rad/s].
    demand : ndarray, shape (n,)
        Demand ``Kv (Kp (u_d - theta) - thetad)`` at each sample [rad/s^2].
    demand_end : ndarray, shape (n,)
        Demand at the end of each sample interval (its held input, the
        next state); the last entry repeats ``demand``.
    """

    theta: np.ndarray
    thetad: np.ndarray
    demand: np.ndarray
    demand_end: np.ndarray


def delayed(u: ArrayLike, delay: int) -> np.ndarray:
    """Taught data as a servo with an input delay acts on it.

    Parameters
    ----------
    u : array_like, shape (n,) or (n, m)
        Taught data [rad], one row per sample.
    delay : int
        Delay ``d`` [samples], ``>= 0``.

    Returns
    -------
    ndarray, shape like ``u``
        ``u[k - d]``, with ``u[0]`` before the first sample (the arm at
        rest at the start).

    Notes
    -----
    The pure input delay of :mod:`mk3s_control.models.real_servo`; eq. (4) is
    driven by the delayed data.
    """
    u = np.asarray(u, dtype=float)
    d = int(delay)
    if d <= 0:
        return u.copy()
    return np.concatenate([np.repeat(u[:1], min(d, len(u)), axis=0), u[: max(len(u) - d, 0)]])


def _continuous(kp, kv, tau):
    """``(A_lin, b_lin, A_sat, b_sat)``: states (theta, omega[, a]), inputs u resp. sat drive."""
    k2 = kp * kv
    if tau > 0:
        a_lin = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-k2 / tau, -kv / tau, -1.0 / tau]])
        b_lin = np.array([0.0, 0.0, k2 / tau])
        a_sat = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / tau]])
        b_sat = np.array([0.0, 0.0, 1.0 / tau])
    else:
        a_lin = np.array([[0.0, 1.0], [-k2, -kv]])
        b_lin = np.array([0.0, k2])
        a_sat = np.array([[0.0, 1.0], [0.0, 0.0]])
        b_sat = np.array([0.0, 1.0])
    return a_lin, b_lin, a_sat, b_sat


def _zoh(a, b, dt):
    n = a.shape[0]
    big = np.zeros((n + 1, n + 1))
    big[:n, :n] = a
    big[:n, n] = b
    e = _expm(big * dt)
    return e[:n, :n], e[:n, n]


def _expm(a):
    """Matrix exponential of a small matrix: scaling and squaring of a degree-16 Taylor series.

    ``scipy.linalg.expm`` spends milliseconds in multi-threaded BLAS on a
    busy machine for these 3x3-4x4 matrices; plain ``@`` products do not.
    With ``||a / 2^s|| <= 1/2`` the truncation error is below
    ``0.5^17 / 17! ~ 2e-20`` (relative); a test holds it to scipy's.
    """
    norm = float(np.max(np.sum(np.abs(a), axis=1)))
    s = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    x = a / (2.0**s)
    term = np.eye(a.shape[0])
    out = term.copy()
    for k in range(1, 17):
        term = term @ x / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def zoh_matrices(
    kp: float, kv: float, dt: float, *, lag: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH step ``x[k+1] = Phi x[k] + Gamma u[k]`` of the linear joint servo.

    Parameters
    ----------
    kp, kv : float
        Gains [1/s], > 0.
    dt : float
        Sample time [s], > 0.
    lag : float, keyword-only, default 0.0
        Actuator lag ``tau`` [s], ``>= 0``.

    Returns
    -------
    Phi : ndarray, shape (2, 2) or (3, 3)
        State transition over one sample; states ``(theta, thetad)`` and,
        with a lag, the drive acceleration ``a``.
    Gamma : ndarray, shape (2,) or (3,)
        Input vector [per rad of taught data].

    Raises
    ------
    ParameterError
        For non-positive gains or ``dt`` or a negative lag.

    Notes
    -----
    Eq. (4) in its linear region (with the lag of the module docstring),
    sampled with ``expm([[A, B], [0, 0]] dt)``.
    """
    kp, kv = v.positive_scalar("kp", kp), v.positive_scalar("kv", kv)
    dt = v.sample_time("dt", dt)
    tau = _lag(lag)
    a_lin, b_lin, _, _ = _continuous(kp, kv, tau)
    return _zoh(a_lin, b_lin, dt)


def model_tf(
    kp: float, kv: float, dt: float, *, lag: float = 0.0, delay: int = 0
) -> control.TransferFunction:
    """Return the joint model as a discrete python-control transfer function ``Theta(z)/U(z)``.

    Parameters
    ----------
    kp, kv : float
        Gains [1/s], > 0.
    dt : float
        Sample time [s], > 0.
    lag : float, keyword-only, default 0.0
        Actuator lag ``tau`` [s], ``>= 0``.
    delay : int, keyword-only, default 0
        Input delay [samples], ``>= 0``: a factor ``z^-d``.

    Returns
    -------
    control.TransferFunction
        ``z^-d`` times ``control.sample_system(G, dt, "zoh")`` of
        ``G(s) = Kp Kv / (tau s^3 + s^2 + Kv s + Kp Kv)``, named
        ``"joint_model"`` for legends.

    Raises
    ------
    ParameterError
        For invalid gains, ``dt``, lag or delay.

    Notes
    -----
    Eq. (3)/(4) in its linear region (eq. 4's denominator, see
    :func:`mk3s_control.models.servo.servo_tf`), with the lag and the delay.
    """
    import control

    kp, kv = v.positive_scalar("kp", kp), v.positive_scalar("kv", kv)
    dt = v.sample_time("dt", dt)
    tau = _lag(lag)
    d = _delay(delay)
    g = control.tf([kp * kv], [tau, 1.0, kv, kp * kv] if tau > 0 else [1.0, kv, kp * kv])
    gd = control.sample_system(g, dt, method="zoh")
    if d:
        gd = gd * control.tf([1.0], [1.0] + [0.0] * d, dt)
    # a name for Bode legends and reprs (a product's default name is "sys[k]"); python-control
    # refuses "." in names, so the values are left to the caller's legend
    return control.tf(gd.num, gd.den, dt, name="joint_model")


def _lag(lag):
    try:
        tau = float(lag)
    except (TypeError, ValueError):
        raise ParameterError(f"lag must be a real number, got {lag!r}") from None
    if not (np.isfinite(tau) and tau >= 0):
        raise ParameterError(f"lag must be finite and >= 0 s, got {lag!r}")
    return tau


def _delay(delay):
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
        raise ParameterError(f"delay must be whole samples >= 0, got {delay!r}")
    return int(delay)


def _zoh_cols(a, b, dt):
    """ZOH of ``x' = A x + B w`` with ``w`` (several inputs) held: ``Phi``, ``Gamma`` (n, m)."""
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    e = _expm(big * dt)
    return e[:n, :n], e[:n, n:]


def _with_disturbance(a, b):
    """Input columns ``(b, f)``: ``f`` a deceleration on ``thetad'`` (after the amplifier)."""
    f = np.zeros(a.shape[0])
    f[1] = -1.0
    return np.column_stack([b, f])


@lru_cache(maxsize=256)
def _lin_data(kp, kv, tau, dt):
    """ZOH of the linear mode (inputs u, f) and its lfilter taps (Faddeev-LeVerrier)."""
    a_lin, b_lin, _, _ = _continuous(kp, kv, tau)
    n = a_lin.shape[0]
    phi, gam = _zoh_cols(a_lin, _with_disturbance(a_lin, b_lin), dt)
    # det(zI - Phi) = z^n + c1 z^(n-1) + ..., adj(zI - Phi) = sum_k z^(n-1-k) B_k
    coef = [1.0]
    mats = [np.eye(n)]
    for k in range(1, n + 1):
        am = phi @ mats[-1]
        ck = -np.trace(am) / k
        coef.append(ck)
        if k < n:
            mats.append(am + ck * np.eye(n))
    return phi, gam, np.array(coef), np.stack(mats)


@lru_cache(maxsize=256)
def _sub_data(kp, kv, tau, dt):
    """Both modes' ZOH (inputs: drive or u, and f) at ``dt`` and ``dt / _SUBSTEPS``."""
    a_lin, b_lin, a_sat, b_sat = _continuous(kp, kv, tau)
    out = {}
    for key, a, b in (("lin", a_lin, b_lin), ("sat", a_sat, b_sat)):
        cols = _with_disturbance(a, b)
        out[key] = _zoh_cols(a, cols, dt) + _zoh_cols(a, cols, dt / _SUBSTEPS)
    return out


def disturbance_response(
    f: ArrayLike, dt: float, kp: float, kv: float, *, lag: float = 0.0
) -> np.ndarray:
    """Joint angle response of the linear servo to a decelerating disturbance.

    Parameters
    ----------
    f : array_like, shape (n,)
        Deceleration acting on the joint [rad/s^2] (e.g. friction), held
        over each sample.
    dt : float
        Sample time [s].
    kp, kv : float
        Gains [1/s], > 0.
    lag : float, keyword-only, default 0.0
        Actuator lag ``tau`` [s], ``>= 0``; the disturbance acts after it.

    Returns
    -------
    ndarray, shape (n,)
        Change of the joint angle [rad], from rest with zero taught data:
        ``thetadd = Kv (Kp (0 - theta) - thetad) - f`` (through the lag).

    Raises
    ------
    ParameterError
        For bad data, gains, ``dt`` or lag.

    Notes
    -----
    Eq. (4) in its linear region with a disturbance torque; by
    superposition it adds to the response to the taught data.
    """
    f = v.finite_array("f", f)
    if f.ndim != 1 or f.shape[0] < 1:
        raise ParameterError(f"f must have shape (n,), got {f.shape}")
    dt = v.sample_time("dt", dt)
    kp, kv = v.positive_scalar("kp", kp), v.positive_scalar("kv", kv)
    tau = _lag(lag)
    _, gam, den, big_b = _lin_data(float(kp), float(kv), tau, dt)
    forced = np.einsum("kij,j->ik", big_b, gam[:, 1])
    return scipy.signal.lfilter(np.concatenate([[0.0], forced[0]]), den, f)


def _linear_run(x0, u, f, lin):
    """States at samples 0..L of the linear model from ``x0``, driven by ``u`` (and ``f``)."""
    _, gam, den, big_b = lin
    n = x0.shape[0]
    length = u.shape[0]
    free = np.einsum("kij,j->ik", big_b, x0)
    imp = np.zeros(length + 1)
    imp[0] = 1.0
    inputs = [(np.einsum("kij,j->ik", big_b, gam[:, 0]), u)]
    if f is not None:
        inputs.append((np.einsum("kij,j->ik", big_b, gam[:, 1]), f))
    states = np.empty((length + 1, n))
    for i in range(n):
        col = scipy.signal.lfilter(free[i], den, imp)
        for taps, w in inputs:
            col += scipy.signal.lfilter(
                np.concatenate([[0.0], taps[i]]), den, np.concatenate([w, [0.0]])
            )
        states[:, i] = col
    return states


def joint_response(
    u: ArrayLike,
    dt: float,
    kp: float,
    kv: float,
    accel_max: float = np.inf,
    *,
    lag: float = 0.0,
    delay: int = 0,
    disturbance: ArrayLike | None = None,
) -> JointResponse:
    """Simulate one joint model of eq. (4) (with lag and delay) driven by held taught data.

    Parameters
    ----------
    u : array_like, shape (n,)
        Taught data [rad], held over each sample, ``n >= 2``.
    dt : float
        Sample time [s].
    kp, kv : float
        Gains [1/s], > 0.
    accel_max : float, default inf
        Acceleration limit [rad/s^2], > 0; ``inf`` for the linear model.
    lag : float, keyword-only, default 0.0
        Actuator lag ``tau`` [s], ``>= 0``.
    delay : int, keyword-only, default 0
        Input delay [samples], ``>= 0``.
    disturbance : array_like, shape (n,), optional, keyword-only
        A deceleration ``f`` acting on the joint after the amplifier
        [rad/s^2], held over each sample (friction, for instance):
        ``thetadd = a - f``.  Default none.

    Returns
    -------
    JointResponse
        The joint starts at rest at ``u[0]``.

    Raises
    ------
    ParameterError
        For bad data, gains, limit, lag or delay.

    Notes
    -----
    Eq. (4), ``thetadd = sat[Kv {Kp (u - theta) - thetad}]``, with the
    lag and delay of the module docstring.  Without saturation the result
    is the ZOH response of :func:`model_tf` to ``u`` (exactly, up to
    rounding).
    """
    u = v.finite_array("u", u)
    if u.ndim != 1 or u.shape[0] < 2:
        raise ParameterError(f"u must have shape (n,) with n >= 2, got {u.shape}")
    dt = v.sample_time("dt", dt)
    kp, kv = v.positive_scalar("kp", kp), v.positive_scalar("kv", kv)
    amax = v.positive_scalar("accel_max", accel_max, allow_inf=True)
    tau = _lag(lag)
    ud = delayed(u, _delay(delay))
    f = None
    if disturbance is not None:
        f = v.finite_array("disturbance", disturbance)
        if f.shape != u.shape:
            raise ParameterError(f"disturbance must have shape {u.shape}, got {f.shape}")
    return _response(ud, f, dt, kp, kv, amax, tau)


def _response(ud, f, dt, kp, kv, amax, tau):
    """Unchecked core of :func:`joint_response`; ``ud`` is already delayed."""
    key = (float(kp), float(kv), float(tau), float(dt))
    lin = _lin_data(*key)
    den = lin[2]
    n = ud.shape[0]
    ns = den.shape[0] - 1
    states = np.empty((n, ns))
    x = np.zeros(ns)
    x[0] = ud[0]
    states[0] = x
    k = 0
    finite = math.isfinite(amax)
    u_list = f_list = None
    while k < n - 1:
        stop = min(n - 1, k + _CHUNK)
        run = _linear_run(x, ud[k:stop], None if f is None else f[k:stop], lin)
        if finite:
            uu = ud[k:stop]
            z0 = kv * (kp * (uu - run[:-1, 0]) - run[:-1, 1])
            z1 = kv * (kp * (uu - run[1:, 0]) - run[1:, 1])
            bad = np.flatnonzero((np.abs(z0) > amax) | (np.abs(z1) > amax))
        else:
            bad = np.empty(0, dtype=np.intp)
        if len(bad) == 0:
            states[k + 1 : stop + 1] = run[1:]
            x = run[-1]
            k = stop
            continue
        m = int(bad[0])
        states[k + 1 : k + m + 1] = run[1 : m + 1]
        k += m
        x = run[m]
        if u_list is None:
            u_list = ud.tolist()
            f_list = [0.0] * n if f is None else f.tolist()
        k, x = _step_near_saturation(u_list, f_list, k, x, states, _steppers(*key), kp, kv, amax)
    theta, thetad = states[:, 0].copy(), states[:, 1].copy()
    demand = kv * (kp * (ud - theta) - thetad)
    demand_end = demand.copy()
    demand_end[:-1] = kv * (kp * (ud[:-1] - theta[1:]) - thetad[1:])
    return JointResponse(theta=theta, thetad=thetad, demand=demand, demand_end=demand_end)


def _stepper(phi, gam):
    """Return a plain-float function ``x, w, f -> phi @ x + gam @ (w, f)`` (2 or 3 states)."""
    p = [float(v_) for v_ in np.asarray(phi).ravel()]
    g = [float(v_) for v_ in np.asarray(gam).ravel()]
    if len(g) == 4:
        p0, p1, p2, p3 = p
        g0, g1, g2, g3 = g

        def step2(x, w, f):
            t, o = x[0], x[1]
            return [p0 * t + p1 * o + g0 * w + g1 * f, p2 * t + p3 * o + g2 * w + g3 * f]

        return step2
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = p
    g0, g1, g2, g3, g4, g5 = g

    def step3(x, w, f):
        t, o, a = x[0], x[1], x[2]
        return [
            p0 * t + p1 * o + p2 * a + g0 * w + g1 * f,
            p3 * t + p4 * o + p5 * a + g2 * w + g3 * f,
            p6 * t + p7 * o + p8 * a + g4 * w + g5 * f,
        ]

    return step3


@lru_cache(maxsize=256)
def _steppers(kp, kv, tau, dt):
    """Full-sample and sub-step functions of both modes (cached per model)."""
    modes = _sub_data(kp, kv, tau, dt)
    return tuple(
        (_stepper(modes[key][0], modes[key][1]), _stepper(modes[key][2], modes[key][3]))
        for key in ("lin", "sat")
    )


def _step_near_saturation(u, f, k, x, states, steps, kp, kv, amax):
    """Step sample by sample from ``k`` until the joint has stayed linear a while.

    ``u`` and ``f`` are plain lists (the delayed taught data, the disturbance).
    """
    n = len(u)
    calm = 0
    (lin, lin_sub), (sat, sat_sub) = steps
    x = x.tolist()
    while k < n - 1 and calm < _CALM_SAMPLES:
        uk, fk = u[k], f[k]
        z0 = kv * (kp * (uk - x[0]) - x[1])
        mode = 1 if z0 > amax else (-1 if z0 < -amax else 0)
        x1 = lin(x, uk, fk) if mode == 0 else sat(x, mode * amax, fk)
        z1 = kv * (kp * (uk - x1[0]) - x1[1])
        if mode == 0 and -amax <= z1 <= amax:
            calm += 1
        elif mode != 0 and mode * z1 > amax:
            calm = 0
        else:
            calm = 0
            x1 = x
            for _ in range(_SUBSTEPS):
                zs = kv * (kp * (uk - x1[0]) - x1[1])
                if zs > amax:
                    x1 = sat_sub(x1, amax, fk)
                elif zs < -amax:
                    x1 = sat_sub(x1, -amax, fk)
                else:
                    x1 = lin_sub(x1, uk, fk)
        x = x1
        k += 1
        states[k] = x
    return k, np.array(x)


def _as_floats(arr):
    arr = np.asarray(arr)
    return tuple(tuple(r) for r in arr.tolist()) if arr.ndim == 2 else tuple(arr.tolist())
