"""Decoupled joint servo of the Performer MK-3s, eq. (3) and (4).

Each joint is a position loop (gain ``Kp`` [1/s]) around a velocity loop
(gain ``Kv`` [1/s]) whose output, the joint acceleration, saturates at
``accel_max`` [rad/s^2] (current-limited amplifier).  In the linear region
eq. (4) gives ``Theta/U = Kp Kv / (s^2 + Kv s + Kp Kv)``; the chapter's
eq. (3) misprints the middle coefficient as ``2 Kv`` (see
:func:`mk3s_control.models.symbolic.chapter_eq3_tf_expr`; the Goto compensator of
eq. (16) cancels the eq. (4) denominator, not the eq. (3) one).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import control
import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError

__all__ = [
    "servo_tf",
    "servo_nlsys",
    "arm_servo_ss",
    "arm_servo_nlsys",
    "servo_acceleration",
    "sample_nlsys",
    "joint_zoh",
    "joint_transition",
    "late_input",
]


def _gains(kp, kv):
    return v.positive_scalar("kp", kp), v.positive_scalar("kv", kv)


def servo_tf(
    kp: float,
    kv: float,
    dt: float | None = None,
    *,
    name: str = "G",
    inputs: str = "u",
    outputs: str = "theta",
) -> control.TransferFunction:
    """Linear joint servo ``Theta(s)/U(s)`` from eq. (4) without saturation.

    Parameters
    ----------
    kp : float
        Position-loop gain ``Kp`` [1/s], > 0.
    kv : float
        Velocity-loop gain ``Kv`` [1/s], > 0.
    dt : float, optional
        Sample time [s].  ``None`` (default) returns the continuous model;
        a positive number returns its zero-order-hold discretisation
        (``control.sample_system``), the servo driven by a DAC that holds
        each taught sample.
    name : str, keyword-only, default "G"
        System name passed to python-control (its plots and legends use it).
    inputs : str, keyword-only, default "u"
        Name of the input signal, the taught data [rad] (e.g. ``"u1"``).
    outputs : str, keyword-only, default "theta"
        Name of the output signal, the joint angle [rad] (e.g. ``"theta1"``).

    Returns
    -------
    control.TransferFunction
        SISO, input ``u`` (taught joint angle [rad]), output ``theta``
        (the servo's joint angle [rad]).

    Raises
    ------
    ParameterError
        If a gain or ``dt`` is not finite and positive.

    Notes
    -----
    Eq. (4) in its linear region, ``thetadd = Kv (Kp (u - theta) - thetad)``,
    Laplace-transformed: ``G(s) = Kp Kv / (s^2 + Kv s + Kp Kv)``, natural
    frequency ``sqrt(Kp Kv)`` and damping ratio ``sqrt(Kv / Kp) / 2``.
    Eq. (3) prints ``2 Kv s``: a misprint, proved in the tests.

    Examples
    --------
    >>> g = servo_tf(15.0, 15.0)
    >>> float(g.dcgain())
    1.0
    """
    kp, kv = _gains(kp, kv)
    sys = control.tf([kp * kv], [1.0, kv, kp * kv], inputs=inputs, outputs=outputs, name=name)
    if dt is None:
        return sys
    dt = v.sample_time("dt", dt)
    return control.sample_system(sys, dt, method="zoh", name=name)


def servo_acceleration(
    u: float | np.ndarray,
    theta: float | np.ndarray,
    omega: float | np.ndarray,
    kp: float | np.ndarray,
    kv: float | np.ndarray,
    accel_max: float | np.ndarray,
) -> float | np.ndarray:
    """Joint acceleration of eq. (4), saturated.

    Parameters
    ----------
    u, theta : float or ndarray
        Taught and actual joint angle [rad].
    omega : float or ndarray
        Joint velocity [rad/s].
    kp, kv : float or ndarray
        Gains [1/s].
    accel_max : float or ndarray
        Acceleration limit [rad/s^2]; ``inf`` disables saturation.

    Returns
    -------
    float or ndarray
        ``sat(Kv (Kp (u - theta) - omega))`` [rad/s^2].

    Notes
    -----
    Eq. (4); ``sat`` clips to ``[-accel_max, accel_max]``.  No validation:
    this is the inner loop of the simulators.
    """
    return np.clip(kv * (kp * (u - theta) - omega), -accel_max, accel_max)


def servo_nlsys(
    kp: float,
    kv: float,
    accel_max: float,
    *,
    name: str = "servo",
    inputs: str = "u",
    outputs: Sequence[str] = ("theta", "thetad", "thetadd"),
) -> control.NonlinearIOSystem:
    """Joint servo with acceleration saturation, eq. (4), as a nonlinear IO system.

    Parameters
    ----------
    kp : float
        Position-loop gain ``Kp`` [1/s], > 0.
    kv : float
        Velocity-loop gain ``Kv`` [1/s], > 0.
    accel_max : float
        Acceleration limit ``thetadd_max`` [rad/s^2], > 0; ``numpy.inf``
        disables the saturation (the model is then linear).
    name : str, keyword-only, default "servo"
        System name passed to python-control.
    inputs : str, keyword-only, default "u"
        Name of the input signal, the taught data [rad].
    outputs : sequence of 3 str, keyword-only, default ("theta", "thetad", "thetadd")
        Names of the outputs: angle [rad], velocity [rad/s] and the
        (saturated) acceleration [rad/s^2].

    Returns
    -------
    control.NonlinearIOSystem
        Continuous time; states ``("theta", "thetad")`` [rad, rad/s]; one
        input [rad]; three outputs, as named by ``inputs`` and ``outputs``.

    Raises
    ------
    ParameterError
        If a gain is not finite and positive or ``accel_max`` is not positive.

    Notes
    -----
    Eq. (4): ``thetadd = sat[Kv {Kp (u - theta) - thetad}]``.  The gains
    and the limit are bound into the system when it is built, not passed as
    python-control ``params``: ``control.interconnect`` merges the
    ``params`` of its subsystems by name, which would give every joint the
    last joint's values.

    Examples
    --------
    >>> sys = servo_nlsys(15.0, 15.0, 0.72)
    >>> sys.ninputs, sys.noutputs, sys.nstates
    (1, 3, 2)
    """
    kp, kv = _gains(kp, kv)
    accel_max = v.positive_scalar("accel_max", accel_max, allow_inf=True)

    def _accel(x, u):
        return servo_acceleration(u[0], x[0], x[1], kp, kv, accel_max)

    def updfcn(t, x, u, params):
        return np.array([x[1], _accel(x, u)])

    def outfcn(t, x, u, params):
        return np.array([x[0], x[1], _accel(x, u)])

    return control.nlsys(
        updfcn,
        outfcn,
        inputs=[inputs],
        outputs=list(outputs),
        states=["theta", "thetad"],
        name=name,
    )


def _joint_ss(kp, kv) -> control.StateSpace:
    """One joint's linear servo in the coordinates ``(theta, omega)``, input ``u``."""
    return control.ss(
        [[0.0, 1.0], [-kp * kv, -kv]],
        [[0.0], [kp * kv]],
        [[1.0, 0.0]],
        [[0.0]],
        inputs="u",
        outputs="theta",
        states=["theta", "thetad"],
        name="joint",
    )


def joint_zoh(kp: float, kv: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold step of one joint's linear servo, eq. (4) without saturation.

    Parameters
    ----------
    kp, kv : float
        Gains [1/s], finite and > 0 (**not checked**: the callers,
        :func:`arm_servo_ss` and :func:`~mk3s_control.closedloop.simulate.simulate_servos`,
        have validated them).
    dt : float
        Sample time [s], > 0 (not checked).

    Returns
    -------
    phi : ndarray, shape (2, 2)
        State transition over one sample, state ``(theta, omega)``.
    gamma : ndarray, shape (2,)
        Input vector: ``x(k+1) = phi x(k) + gamma u(k)`` for ``u`` held
        over the sample.  Both read-only.

    Notes
    -----
    ``control.sample_system(..., method="zoh")`` of
    ``thetadd = Kv (Kp (u - theta) - thetad)``; the one place the servo's
    ZOH step is computed.  Cached per ``(kp, kv, dt)``.
    """
    return _joint_zoh(float(kp), float(kv), float(dt))


@lru_cache(maxsize=256)
def _joint_zoh(kp, kv, dt):
    sysd = control.sample_system(_joint_ss(kp, kv), dt, method="zoh")
    phi = np.array(sysd.A, dtype=float)
    gam = np.array(sysd.B, dtype=float)[:, 0]
    phi.flags.writeable = False
    gam.flags.writeable = False
    return phi, gam


def joint_transition(
    kp: float, kv: float, tau: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State transition of one joint's linear servo over times ``tau``, in closed form.

    Parameters
    ----------
    kp, kv : float
        Gains [1/s], finite and > 0 (not checked).
    tau : ndarray, shape (n,)
        Times [s], >= 0.

    Returns
    -------
    p00, p01, p10, p11 : ndarray, shape (n,)
        ``Phi(tau) = expm(A tau)`` with ``A = [[0, 1], [-Kp Kv, -Kv]]``,
        state ``(theta, omega)``.

    Notes
    -----
    With ``sigma = Kv / 2`` and ``w0^2 = Kp Kv``:
    ``Phi = e^{-sigma tau} [[c + sigma s, s], [-w0^2 s, c - sigma s]]`` where
    ``c = cos(wd tau)``, ``s = sin(wd tau) / wd`` with
    ``wd = sqrt(w0^2 - sigma^2)`` (under-damped), ``cosh`` and ``sinh`` of
    ``sqrt(sigma^2 - w0^2) tau`` (over-damped), ``c = 1``, ``s = tau``
    (critical).  ``Phi(dt)`` is :func:`joint_zoh`'s ``phi`` (held by a test
    against python-control); the demand of eq. (4) between samples obeys the
    same homogeneous equation, so this also gives its extremum
    (:func:`~mk3s_control.closedloop.simulate.interval_peak_demand`).
    """
    tau = np.asarray(tau, dtype=float)
    sigma, w2 = 0.5 * kv, kp * kv
    disc = sigma * sigma - w2
    if disc < -1e-9 * w2:
        wd = np.sqrt(-disc)
        c, s = np.cos(wd * tau), np.sin(wd * tau) / wd
    elif disc > 1e-9 * w2:
        r = np.sqrt(disc)
        c, s = np.cosh(r * tau), np.sinh(r * tau) / r
    else:
        c, s = np.ones_like(tau), tau.copy()
    e = np.exp(-sigma * tau)
    return e * (c + sigma * s), e * s, -w2 * e * s, e * (c - sigma * s)


def _joint_vectors(kp, kv, accel_max=None) -> tuple[np.ndarray, ...]:
    kp = v.positive_vector("kp", kp, 3)
    kv = v.positive_vector("kv", kv, 3)
    if accel_max is None:
        return kp, kv
    return kp, kv, v.positive_vector("accel_max", accel_max, 3, allow_inf=True)


def arm_servo_ss(kp: ArrayLike, kv: ArrayLike, dt: float | None = None) -> control.StateSpace:
    """Build the three decoupled linear joint servos as one 3x3 state-space system.

    Parameters
    ----------
    kp, kv : float or array_like, shape (3,)
        Per-joint gains [1/s].
    dt : float, optional
        Sample time [s] for the zero-order-hold discretisation; ``None``
        for continuous time.

    Returns
    -------
    control.StateSpace
        Block diagonal, 6 states ``theta1, thetad1, ...``; inputs
        ``u1, u2, u3`` [rad]; outputs ``theta1, theta2, theta3`` [rad].

    Raises
    ------
    ParameterError
        If a gain or ``dt`` is invalid.

    Notes
    -----
    Eq. (4) per joint, linear region; joints are decoupled (section 2.2).
    The sampled model is assembled from each joint's :func:`joint_zoh`
    (the matrix exponential of a block-diagonal system is block diagonal),
    the same numbers the fast simulation engine steps with.
    """
    kp, kv = _joint_vectors(kp, kv)
    if dt is not None:
        dt = v.sample_time("dt", dt)
    a = np.zeros((6, 6))
    b = np.zeros((6, 3))
    c = np.zeros((3, 6))
    for j in range(3):
        # canonical (theta, omega) coordinates, independent of tf2ss's realisation
        blk = slice(2 * j, 2 * j + 2)
        if dt is None:
            a[blk, blk] = [[0.0, 1.0], [-kp[j] * kv[j], -kv[j]]]
            b[2 * j + 1, j] = kp[j] * kv[j]
        else:
            a[blk, blk], b[blk, j] = joint_zoh(kp[j], kv[j], dt)
        c[j, 2 * j] = 1.0
    return control.ss(
        a,
        b,
        c,
        np.zeros((3, 3)),
        *(() if dt is None else (dt,)),
        inputs=["u1", "u2", "u3"],
        outputs=["theta1", "theta2", "theta3"],
        states=[f"{n}{j}" for j in (1, 2, 3) for n in ("theta", "thetad")],
        name="arm_servo" if dt is None else "arm_servo$sampled",
    )


def sample_nlsys(
    sys: control.NonlinearIOSystem,
    dt: float,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    name: str | None = None,
) -> control.NonlinearIOSystem:
    """Zero-order-hold discretisation of a continuous nonlinear IO system.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        Continuous-time system (e.g. :func:`servo_nlsys`).
    dt : float
        Sample time [s], > 0.
    rtol, atol : float, keyword-only
        Tolerances of the one-sample ``scipy.integrate.solve_ivp`` solve.
    name : str, optional
        Name of the discrete system; default ``sys.name + "$sampled"``, as
        ``control.sample_system`` names it.

    Returns
    -------
    control.NonlinearIOSystem
        Discrete time (``dt``) with the same states, inputs and outputs:
        the state update integrates ``sys.dynamics`` over one sample with
        the input held, the output is ``sys.output``.

    Raises
    ------
    ParameterError
        If ``sys`` is not a continuous nonlinear system or ``dt`` is invalid.

    Notes
    -----
    The nonlinear counterpart of ``control.sample_system(..., method="zoh")``:
    exact up to the ODE solver's tolerance for inputs that are constant
    over each sample, as a DAC holding taught data produces.
    """
    from scipy.integrate import solve_ivp

    if not isinstance(sys, control.NonlinearIOSystem) or not sys.isctime(strict=True):
        raise ParameterError("sys must be a continuous-time control.NonlinearIOSystem")
    dt = v.sample_time("dt", dt)

    def updfcn(t, x, u, params):
        sol = solve_ivp(lambda tt, xx: sys.dynamics(tt, xx, u), (0.0, dt), x, rtol=rtol, atol=atol)
        return sol.y[:, -1]

    def outfcn(t, x, u, params):
        return sys.output(t, x, u)

    return control.nlsys(
        updfcn,
        outfcn,
        dt=dt,
        name=f"{sys.name}$sampled" if name is None else name,
        inputs=sys.input_labels,
        outputs=sys.output_labels,
        states=sys.state_labels,
    )


def arm_servo_nlsys(
    kp: ArrayLike, kv: ArrayLike, accel_max: ArrayLike
) -> control.InterconnectedSystem:
    """Build the three saturating joint servos of eq. (4) as one MIMO system.

    Parameters
    ----------
    kp, kv : float or array_like, shape (3,)
        Per-joint gains [1/s].
    accel_max : float or array_like, shape (3,)
        Per-joint acceleration limits [rad/s^2] (``inf`` disables).

    Returns
    -------
    control.InterconnectedSystem
        Built with ``control.interconnect`` from three :func:`servo_nlsys`
        named ``joint1..3``; inputs ``u1..u3`` [rad]; outputs
        ``theta1..3`` [rad], ``thetad1..3`` [rad/s], ``thetadd1..3`` [rad/s^2];
        states ``joint1_theta, joint1_thetad, ...``.

    Raises
    ------
    ParameterError
        If a gain or limit is invalid.

    Notes
    -----
    Eq. (4) for ``j = 1, 2, 3``; the joints are decoupled (Fig. 2).
    """
    kp, kv, amax = _joint_vectors(kp, kv, accel_max)
    joints = [servo_nlsys(kp[j], kv[j], amax[j], name=f"joint{j + 1}") for j in range(3)]
    outputs = [f"{sig}{j}" for sig in ("theta", "thetad", "thetadd") for j in (1, 2, 3)]
    outlist = [f"joint{j}.{sig}" for sig in ("theta", "thetad", "thetadd") for j in (1, 2, 3)]
    sys = control.interconnect(
        joints,
        inplist=[f"joint{j}.u" for j in (1, 2, 3)],
        outlist=outlist,
        inputs=["u1", "u2", "u3"],
        outputs=outputs,
        name="arm_servo",
    )
    return sys


def late_input(u: np.ndarray, delay: Sequence[int], prior: np.ndarray) -> np.ndarray:
    """Return held data as a servo with a pure input delay acts on it (no checks).

    Parameters
    ----------
    u : ndarray, shape (n, 3)
        Taught data [rad], one row per sample.
    delay : sequence of 3 int
        Delay ``d_j`` per joint [samples], ``>= 0``.
    prior : ndarray, shape (3,)
        The data before the first sample [rad].

    Returns
    -------
    ndarray, shape (n, 3)
        ``u[k - d_j, j]`` for ``k >= d_j``, ``prior[j]`` before; ``u``
        itself when no joint is delayed.

    Notes
    -----
    The delay is not in eq. (4) (``d = 0`` there); a real controller's
    input buffer adds it.  The checked entry is
    :func:`~mk3s_control.closedloop.simulate.delayed_input`.
    """
    if not any(delay):
        return u
    idx = np.arange(u.shape[0])
    return np.column_stack(
        [np.where(idx >= d, u[np.maximum(idx - d, 0), j], prior[j]) for j, d in enumerate(delay)]
    )
