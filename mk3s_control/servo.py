"""Decoupled joint servo of the Performer MK-3s, eq. (3) and (4).

Each joint is a position loop (gain ``Kp`` [1/s]) around a velocity loop
(gain ``Kv`` [1/s]) whose output, the joint acceleration, saturates at
``accel_max`` [rad/s^2] (current-limited amplifier).  In the linear region
eq. (4) gives ``Theta/U = Kp Kv / (s^2 + Kv s + Kp Kv)``; the chapter's
eq. (3) misprints the middle coefficient as ``2 Kv`` (see
:func:`mk3s_control.symbolic.chapter_eq3_tf_expr`; the Goto compensator of
eq. (16) cancels the eq. (4) denominator, not the eq. (3) one).
"""

from __future__ import annotations

from functools import lru_cache

import control
import numpy as np

from . import validation as v
from .exceptions import ParameterError

__all__ = [
    "servo_tf",
    "servo_nlsys",
    "arm_servo_ss",
    "arm_servo_nlsys",
    "servo_acceleration",
    "sample_nlsys",
    "joint_zoh",
]


def _gains(kp, kv):
    return v.positive_scalar("kp", kp), v.positive_scalar("kv", kv)


def servo_tf(kp, kv, dt=None, *, name=None) -> control.TransferFunction:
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
    name : str, optional
        System name passed to python-control.

    Returns
    -------
    control.TransferFunction
        SISO, input ``"u"`` (taught joint angle [rad]), output ``"theta"``
        (joint angle [rad]).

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
    sys = control.tf([kp * kv], [1.0, kv, kp * kv], inputs="u", outputs="theta", name=name)
    if dt is None:
        return sys
    dt = v.sample_time("dt", dt)
    return control.sample_system(sys, dt, method="zoh", name=name)


def servo_acceleration(u, theta, omega, kp, kv, accel_max):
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


def servo_nlsys(kp, kv, accel_max, *, name=None) -> control.NonlinearIOSystem:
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
    name : str, optional
        System name passed to python-control.

    Returns
    -------
    control.NonlinearIOSystem
        Continuous time; states ``("theta", "omega")`` [rad, rad/s]; input
        ``"u"`` [rad]; outputs ``("theta", "omega", "alpha")``: angle [rad],
        velocity [rad/s] and the (saturated) acceleration [rad/s^2].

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
        inputs=["u"],
        outputs=["theta", "omega", "alpha"],
        states=["theta", "omega"],
        name=name,
    )


def _joint_ss(kp, kv) -> control.StateSpace:
    """One joint's linear servo in the coordinates ``(theta, omega)``, input ``u``."""
    return control.ss([[0.0, 1.0], [-kp * kv, -kv]], [[0.0], [kp * kv]], [[1.0, 0.0]], [[0.0]])


def joint_zoh(kp: float, kv: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold step of one joint's linear servo, eq. (4) without saturation.

    Parameters
    ----------
    kp, kv : float
        Gains [1/s], finite and > 0 (**not checked**: the callers,
        :func:`arm_servo_ss` and :func:`~mk3s_control.simulate.simulate_servos`,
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


def _joint_vectors(kp, kv, accel_max=None):
    kp = v.positive_vector("kp", kp, 3)
    kv = v.positive_vector("kv", kv, 3)
    if accel_max is None:
        return kp, kv
    return kp, kv, v.positive_vector("accel_max", accel_max, 3, allow_inf=True)


def arm_servo_ss(kp, kv, dt=None) -> control.StateSpace:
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
        Block diagonal, 6 states ``theta_j, omega_j``; inputs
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
        states=[f"{n}{j}" for j in (1, 2, 3) for n in ("theta", "omega")],
        name="arm_servo" if dt is None else "arm_servo$sampled",
    )


def sample_nlsys(sys, dt, *, rtol=1e-10, atol=1e-12, name=None) -> control.NonlinearIOSystem:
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
        Name of the discrete system.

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
        inputs=sys.input_labels,
        outputs=sys.output_labels,
        states=sys.state_labels,
        name=name,
    )


def arm_servo_nlsys(kp, kv, accel_max) -> control.InterconnectedSystem:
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
        ``theta1..3`` [rad], ``omega1..3`` [rad/s], ``alpha1..3`` [rad/s^2];
        states ``joint1_theta, joint1_omega, ...``.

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
    outputs = [f"{sig}{j}" for sig in ("theta", "omega", "alpha") for j in (1, 2, 3)]
    outlist = [f"joint{j}.{sig}" for sig in ("theta", "omega", "alpha") for j in (1, 2, 3)]
    sys = control.interconnect(
        joints,
        inplist=[f"joint{j}.u" for j in (1, 2, 3)],
        outlist=outlist,
        inputs=["u1", "u2", "u3"],
        outputs=outputs,
        name="arm_servo",
    )
    return sys
