"""A simulated *real* joint servo: eq. (4) plus the effects a real arm has and the model lacks.

The toolbox's servo model (:mod:`mk3s_control.models.servo`, eq. 3-4) is what the
planner and the compensators assume.  A real arm differs: its gains are not
its data sheet's, the controller acts on the taught data a sample or two
late, the amplifier does not produce the demanded acceleration at once, the
joint has friction and its encoder is quantized and noisy.  This module
simulates such a servo, so the identification (:mod:`mk3s_control.realarm.identify`)
and the learning law (:mod:`mk3s_control.realarm.learning`) can be tested against a
plant that is not their own model, and users without an arm can watch them
work.

Model, per joint ``j`` (all quantities per joint)::

    u_d(t)   = u[k - d]                         t in [t_k, t_k+1), u[i < 0] = u[0]
    z        = Kv (Kp (u_d - theta) - thetad)   the demand of eq. (4)          [rad/s^2]
    tau a'   = sat(z) - a                       amplifier (actuator) lag       [rad/s^2]
    thetadd  = a - c tanh(thetad / w_s) - b thetad                             [rad/s^2]
    measured = q_enc round((theta + n) / q_enc),  n ~ N(0, sigma^2)            [rad]

* ``d`` (``input_delay``) is a pure delay of whole samples on the taught
  data: the controller's input buffer.
* ``tau`` (``actuator_lag``) is a first-order lag on the *saturated* demand:
  the current loop of a current-limited amplifier follows its (limited)
  command with a time constant.  The lag acts inside the servo's loop, not
  on ``u``, and since it filters a signal bounded by ``accel_max`` the drive
  acceleration ``a`` never exceeds the limit either.  ``tau = 0`` gives
  ``a = sat(z)``: eq. (4) itself.
* ``c`` (``coulomb_friction``) and ``b`` (``viscous_friction``) decelerate
  the joint after the amplifier (the limit is on the drive, friction comes
  on top).  Coulomb friction is regularised as ``c tanh(thetad / w_s)``
  (``friction_velocity`` ``w_s``), a smooth model every ODE solver can
  integrate; for ``|thetad| >> w_s`` it is ``c sign(thetad)``.  Under a
  drive below ``c`` it does not stick but creeps at a speed of order
  ``w_s``, so its static error stays within ``c / (Kp Kv)``.
* The encoder step ``q_enc`` (``quantization``) and the noise ``sigma``
  (``noise_std``) act on the measured angles only; the servo's own loop
  uses the true angle (a high-resolution inner loop).  The measured angles
  are exact multiples of ``q_enc`` when it is positive.

With every effect off this is eq. (4) driven by held taught data, and the
result agrees with :func:`mk3s_control.closedloop.simulate.simulate_servos` (both
engines; a test holds it).

Engine.  The model is piecewise affine: in each *mode* (linear or saturated
at ``+-accel_max``, and for ``c > 0`` a fixed sign of the Coulomb term) it
is a linear ODE with a constant input over the sample, which is stepped
exactly with the zero-order-hold matrices ``expm([[A, B], [0, 0]] dt)``.  A
sample is accepted when the mode at its start holds at its midpoint and at
its end; otherwise (a joint entering or leaving saturation, a velocity near
zero with friction) it is integrated with fine RK4 sub-steps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError
from mk3s_control.models.servo import late_input
from mk3s_control.params import RobotParams
from mk3s_control.slack import SIM_RTOL, beyond

__all__ = [
    "FRICTION_VELOCITY",
    "RealServoResponse",
    "ServoEffects",
    "run_real_servos",
    "simulate_real_servos",
]

#: Default regularisation speed ``w_s`` of the Coulomb friction [rad/s].
FRICTION_VELOCITY = 1e-3

#: |thetad| / w_s above which tanh(thetad / w_s) is +-1 in double precision.
_TANH_SATURATED = 20.0


@dataclass(frozen=True)
class ServoEffects:
    """The effects of a real servo that eq. (4) lacks (``[real_servo]``), per joint.

    Parameters
    ----------
    actuator_lag : float or sequence of 3 float, default 0
        Time constant ``tau`` of the lag on the saturated demand [s].
    coulomb_friction : float or sequence of 3 float, default 0
        Coulomb friction ``c`` as a deceleration [rad/s^2].
    viscous_friction : float or sequence of 3 float, default 0
        Viscous friction ``b`` [1/s].
    quantization : float or sequence of 3 float, default 0
        Encoder step of the measured angle [rad].
    noise_std : float or sequence of 3 float, default 0
        Standard deviation of the measurement noise [rad].
    seed : int, default 0
        Seed of the noise.

    Raises
    ------
    ParameterError
        For a negative or non-finite value, or a seed that is not a whole
        number >= 0.

    Notes
    -----
    The model of the module docstring; all zero is eq. (4) exactly.
    """

    actuator_lag: tuple = (0.0, 0.0, 0.0)
    coulomb_friction: tuple = (0.0, 0.0, 0.0)
    viscous_friction: tuple = (0.0, 0.0, 0.0)
    quantization: tuple = (0.0, 0.0, 0.0)
    noise_std: tuple = (0.0, 0.0, 0.0)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in _EFFECTS:
            value = tuple(float(x) for x in _non_negative(name, getattr(self, name)))
            object.__setattr__(self, name, value)
        object.__setattr__(self, "seed", v.delay_vector("seed", self.seed, 1)[0])

    @property
    def is_none(self) -> bool:
        """Whether every effect is zero (the servo is eq. 4)."""
        return not any(any(getattr(self, name)) for name in _EFFECTS)

    def simulation_kwargs(self) -> dict[str, Any]:
        """Return the keyword arguments of :func:`simulate_real_servos` for these effects.

        Returns
        -------
        dict
            ``actuator_lag``, ``coulomb_friction``, ``viscous_friction``,
            ``quantization``, ``noise_std`` and ``seed``.
        """
        out = {name: getattr(self, name) for name in _EFFECTS}
        out["seed"] = self.seed
        return out


_EFFECTS = ("actuator_lag", "coulomb_friction", "viscous_friction", "quantization", "noise_std")


@dataclass(frozen=True, eq=False)
class RealServoResponse:
    """Response of the simulated real servos, sampled every ``dt``.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times ``k dt`` [s].
    theta : ndarray, shape (n, 3)
        True joint angles [rad].
    thetad : ndarray, shape (n, 3)
        True joint velocities [rad/s].
    measured : ndarray, shape (n, 3)
        Measured joint angles [rad]: quantized, with noise.
    applied : ndarray, shape (n, 3)
        The taught data the servo acts on in each sample interval
        (``u`` delayed by ``input_delay``) [rad].
    demand : ndarray, shape (n, 3)
        Demand ``Kv (Kp (u_d - theta) - thetad)`` at each sample [rad/s^2].
    demand_end : ndarray, shape (n, 3)
        The demand at the end of the interval that starts at each sample
        (its held input, the next sample's state); the last row repeats
        ``demand``.
    saturated : ndarray of bool, shape (n, 3)
        True where ``|demand|`` or ``|demand_end|`` exceeds the limit past
        the simulation's slack (:func:`~mk3s_control.slack.beyond`, ``SIM_RTOL``).
    """

    t: np.ndarray
    theta: np.ndarray
    thetad: np.ndarray
    measured: np.ndarray
    applied: np.ndarray
    demand: np.ndarray
    demand_end: np.ndarray
    saturated: np.ndarray


def simulate_real_servos(
    u: ArrayLike,
    dt: float,
    kp: ArrayLike,
    kv: ArrayLike,
    accel_max: ArrayLike,
    *,
    input_delay: ArrayLike = 0,
    actuator_lag: ArrayLike = 0.0,
    coulomb_friction: ArrayLike = 0.0,
    viscous_friction: ArrayLike = 0.0,
    friction_velocity: ArrayLike = FRICTION_VELOCITY,
    quantization: ArrayLike = 0.0,
    noise_std: ArrayLike = 0.0,
    seed: int | np.random.Generator | None = None,
    initial_state: ArrayLike | None = None,
    substeps: int = 64,
) -> RealServoResponse:
    """Simulate three real joint servos (eq. 4 plus delay, lag, friction, encoder).

    Parameters
    ----------
    u : array_like, shape (n, 3)
        Taught data [rad], one row per sample, held over each interval.
    dt : float
        Sample time [s].
    kp, kv : float or array_like, shape (3,)
        The real servos' position and velocity gains [1/s].
    accel_max : float or array_like, shape (3,)
        Acceleration limits of the amplifiers [rad/s^2]; ``inf`` disables.
    input_delay : int or array_like of int, shape (3,), keyword-only
        Pure input delay per joint [samples], ``>= 0``.
    actuator_lag : float or array_like, shape (3,), keyword-only
        Time constant ``tau`` of the first-order lag on the saturated
        demand [s], ``>= 0``.
    coulomb_friction : float or array_like, shape (3,), keyword-only
        Coulomb friction ``c`` as a deceleration [rad/s^2], ``>= 0``.
    viscous_friction : float or array_like, shape (3,), keyword-only
        Viscous friction ``b`` [1/s], ``>= 0``.
    friction_velocity : float or array_like, shape (3,), keyword-only
        Regularisation speed ``w_s`` of the Coulomb term [rad/s], ``> 0``.
    quantization : float or array_like, shape (3,), keyword-only
        Encoder step [rad], ``>= 0`` (0: not quantized).
    noise_std : float or array_like, shape (3,), keyword-only
        Standard deviation of the measurement noise [rad], ``>= 0``.
    seed : int or numpy.random.Generator, optional, keyword-only
        Seed of the noise.
    initial_state : array_like, shape (3, 2), optional, keyword-only
        ``(theta, thetad)`` per joint at ``t = 0`` [rad, rad/s]; default at
        rest at ``u[0]``.  The lagged acceleration starts at ``sat(z)``.
    substeps : int, keyword-only, default 64
        RK4 sub-steps per sample where the exact step does not apply.

    Returns
    -------
    RealServoResponse

    Raises
    ------
    ParameterError
        For a bad shape, non-finite data, a non-positive gain, limit or
        ``dt``, a negative effect or a non-integer delay.

    Notes
    -----
    Eq. (4), ``thetadd = sat[Kv {Kp (u - theta) - thetad}]``, extended as
    described in the module docstring.  With every effect at its default
    the result is eq. (4) driven by held taught data.

    Examples
    --------
    >>> import numpy as np
    >>> u = np.zeros((200, 3)); u[10:] = 0.01
    >>> r = simulate_real_servos(u, 1e-3, 15.0, 15.0, 0.72, input_delay=2)
    >>> bool(r.theta[12, 0] == 0.0 and r.theta[13, 0] > 0.0)
    True
    """
    u = v.finite_array("u", u)
    if u.ndim != 2 or u.shape[1] != 3 or u.shape[0] < 2:
        raise ParameterError(f"u must have shape (n, 3) with n >= 2, got {u.shape}")
    dt = v.sample_time("dt", dt)
    kp = v.positive_vector("kp", kp, 3)
    kv = v.positive_vector("kv", kv, 3)
    amax = v.positive_vector("accel_max", accel_max, 3, allow_inf=True)
    delay = _delays(input_delay)
    tau = _non_negative("actuator_lag", actuator_lag)
    coul = _non_negative("coulomb_friction", coulomb_friction)
    visc = _non_negative("viscous_friction", viscous_friction)
    w_s = v.positive_vector("friction_velocity", friction_velocity, 3)
    quant = _non_negative("quantization", quantization)
    noise = _non_negative("noise_std", noise_std)
    if int(substeps) != substeps or substeps < 1:
        raise ParameterError(f"substeps must be a positive integer, got {substeps!r}")
    if initial_state is None:
        x0 = np.column_stack([u[0], np.zeros(3)])
    else:
        x0 = v.finite_array("initial_state", initial_state)
        if x0.shape != (3, 2):
            raise ParameterError(
                f"initial_state must have shape (3, 2) (theta, thetad per joint), got {x0.shape}"
            )

    applied = late_input(u, delay, u[0])
    return _run(
        applied, dt, kp, kv, amax, (tau, coul, visc, w_s, quant, noise), seed, x0, substeps
    )


def run_real_servos(
    u: np.ndarray,
    dt: float,
    robot: RobotParams,
    effects: ServoEffects,
    initial_state: np.ndarray,
    *,
    input_delay: Sequence[int] = (0, 0, 0),
    prior_input: np.ndarray,
) -> RealServoResponse:
    """Simulate the real servos of a validated robot and effects (no checks).

    Parameters
    ----------
    u : ndarray, shape (n, 3)
        Taught data [rad], finite (a compensator's output).
    dt : float
        Sample time [s] of a validated trajectory.
    robot : RobotParams
        The servos that run (validated): gains and acceleration limits.
    effects : ServoEffects
        Their lag, friction and encoder (validated).
    initial_state : ndarray, shape (3, 2)
        ``(theta, thetad)`` per joint at ``t = 0`` [rad, rad/s].
    input_delay : sequence of 3 int, keyword-only, default (0, 0, 0)
        Pure input delay per joint [samples].
    prior_input : ndarray, shape (3,), keyword-only
        The data before the first sample [rad] (the arm's rest position).

    Returns
    -------
    RealServoResponse

    Notes
    -----
    The model of :func:`simulate_real_servos` (eq. 4 plus the effects of
    the module docstring), which checks raw arguments and runs the same
    code; this is the closed loop's entry
    (:func:`~mk3s_control.closedloop.loop.evaluate`).
    """
    kp, kv = np.asarray(robot.position_gain), np.asarray(robot.velocity_gain)
    amax = np.asarray(robot.max_joint_accel, float)
    params = (
        np.asarray(effects.actuator_lag),
        np.asarray(effects.coulomb_friction),
        np.asarray(effects.viscous_friction),
        np.full(3, FRICTION_VELOCITY),
        np.asarray(effects.quantization),
        np.asarray(effects.noise_std),
    )
    applied = late_input(u, input_delay, prior_input)
    return _run(applied, dt, kp, kv, amax, params, effects.seed, initial_state, 64)


def _run(applied, dt, kp, kv, amax, effects, seed, x0, substeps) -> RealServoResponse:
    """Run the real servos on checked arguments; ``effects`` is (tau, c, b, w_s, q, noise)."""
    tau, coul, visc, w_s, quant, noise = effects
    n = applied.shape[0]
    idx = np.arange(n)
    theta = np.empty((n, 3))
    thetad = np.empty((n, 3))
    for j in range(3):
        joint = _Joint(kp[j], kv[j], amax[j], tau[j], coul[j], visc[j], w_s[j], dt, int(substeps))
        theta[:, j], thetad[:, j] = joint.run(applied[:, j].tolist(), x0[j, 0], x0[j, 1])

    demand = kv * (kp * (applied - theta) - thetad)
    demand_end = demand.copy()
    demand_end[:-1] = kv * (kp * (applied[:-1] - theta[1:]) - thetad[1:])
    measured = _measure(theta, quant, noise, seed)
    return RealServoResponse(
        t=idx * dt,
        theta=theta,
        thetad=thetad,
        measured=measured,
        applied=applied,
        demand=demand,
        demand_end=demand_end,
        saturated=beyond(np.abs(demand), amax, SIM_RTOL)
        | beyond(np.abs(demand_end), amax, SIM_RTOL),
    )


# ---------------------------------------------------------------------------- helpers
def _non_negative(name, value):
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be 3 real numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        raise ParameterError(f"{name} must have 3 entries, got shape {arr.shape}")
    if not np.isfinite(arr).all() or (arr < 0).any():
        raise ParameterError(f"{name} must be finite and >= 0, got {arr.tolist()}")
    return arr


def _delays(value):
    arr = np.full(3, value, dtype=object) if np.ndim(value) == 0 else np.asarray(value, object)
    if arr.shape != (3,):
        raise ParameterError(f"input_delay must have 3 entries, got shape {arr.shape}")
    out = []
    for d in arr:
        if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0:
            raise ParameterError(f"input_delay must be whole samples >= 0, got {value!r}")
        out.append(int(d))
    return np.array(out, dtype=int)


def _measure(theta, quant, noise, seed):
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    meas = theta + (rng.standard_normal(theta.shape) * noise if np.any(noise > 0) else 0.0)
    for j in range(3):
        if quant[j] > 0:
            meas[:, j] = np.round(meas[:, j] / quant[j]) * quant[j]
    return meas


def _zoh(a, b, dt):
    """Exact ZOH step ``x+ = Phi x + Gamma w`` of ``x' = A x + B w`` with ``w`` held."""
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    e = scipy.linalg.expm(big * dt)
    return e[:n, :n], e[:n, n:]


class _Joint:
    """One joint's piecewise-affine model and its stepping (plain floats, for speed).

    State ``(theta, omega, a)``; without lag ``a`` is unused and the modes
    have two states.  Inputs of the affine modes: ``w = (u, f, s)`` with
    ``f`` the constant Coulomb deceleration ``c sign(omega)`` and ``s`` the
    saturated drive ``+-accel_max``.
    """

    def __init__(self, kp, kv, amax, tau, coul, visc, w_s, dt, substeps):
        self.kp, self.kv, self.amax = float(kp), float(kv), float(amax)
        self.tau, self.c, self.b, self.w_s = float(tau), float(coul), float(visc), float(w_s)
        self.dt, self.substeps = dt, substeps
        self.lag = self.tau > 0
        k2 = self.kp * self.kv
        if self.lag:
            t = self.tau
            a_lin = [[0, 1, 0], [0, -self.b, 1], [-k2 / t, -self.kv / t, -1 / t]]
            a_sat = [[0, 1, 0], [0, -self.b, 1], [0, 0, -1 / t]]
            b_lin = [[0, 0, 0], [0, -1, 0], [k2 / t, 0, 0]]
            b_sat = [[0, 0, 0], [0, -1, 0], [0, 0, 1 / t]]
        else:
            # a third, inert state keeps one code path: a' = 0, a(0) = 0
            a_lin = [[0, 1, 0], [-k2, -(self.kv + self.b), 0], [0, 0, 0]]
            a_sat = [[0, 1, 0], [0, -self.b, 0], [0, 0, 0]]
            b_lin = [[0, 0, 0], [k2, -1, 0], [0, 0, 0]]
            b_sat = [[0, 0, 0], [0, -1, 1], [0, 0, 0]]
        self.modes = {}
        for key, (a_rows, b_rows) in {0: (a_lin, b_lin), 1: (a_sat, b_sat)}.items():
            a, b = np.array(a_rows, float), np.array(b_rows, float)
            phi, gam = _zoh(a, b, dt)
            phi_h, gam_h = _zoh(a, b, dt / 2)
            self.modes[key] = (
                tuple(phi.ravel().tolist()),
                tuple(gam.ravel().tolist()),
                tuple(phi_h.ravel().tolist()),
                tuple(gam_h.ravel().tolist()),
            )
        # RK4 steps where only the (smooth) friction term varies: h * lambda <= 0.05 for the
        # fastest rate of the model (friction slope c / w_s, lag 1 / tau, the servo's own)
        rates = [self.kv + self.b, math.sqrt(k2), self.c / self.w_s]
        if self.lag:
            rates.append(1.0 / self.tau)
        self.smooth_substeps = min(substeps, max(4, math.ceil(dt * max(rates) / 0.05)))
        # bound on |omega| change within a sample, for the friction-sign check
        self.domega = (self.amax if math.isfinite(self.amax) else 0.0) + self.c

    def _rhs(self, th, om, ac, u):
        z = self.kv * (self.kp * (u - th) - om)
        amax = self.amax
        sat = amax if z > amax else (-amax if z < -amax else z)
        fric = self.b * om
        if self.c > 0.0:
            fric += self.c * math.tanh(om / self.w_s)
        if self.lag:
            return om, ac - fric, (sat - ac) / self.tau
        return om, sat - fric, 0.0

    def _rk4(self, th, om, ac, u, substeps):
        h = self.dt / substeps
        rhs = self._rhs
        for _ in range(substeps):
            a1, b1, c1 = rhs(th, om, ac, u)
            a2, b2, c2 = rhs(th + 0.5 * h * a1, om + 0.5 * h * b1, ac + 0.5 * h * c1, u)
            a3, b3, c3 = rhs(th + 0.5 * h * a2, om + 0.5 * h * b2, ac + 0.5 * h * c2, u)
            a4, b4, c4 = rhs(th + h * a3, om + h * b3, ac + h * c3, u)
            th += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            om += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            ac += h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        return th, om, ac

    def _friction_sign(self, om):
        """Sign of the Coulomb term if it is constant over the sample, else None."""
        if self.c == 0.0:
            return 0.0
        margin = _TANH_SATURATED * self.w_s + (self.domega + self.b * abs(om)) * self.dt
        if abs(om) < margin:
            return None
        return 1.0 if om > 0 else -1.0

    def run(self, u, th0, om0):
        """Simulate from ``(th0, om0)``; ``u`` is the list of applied samples."""
        n = len(u)
        out_t = [0.0] * n
        out_w = [0.0] * n
        kp, kv, amax, c = self.kp, self.kv, self.amax, self.c
        th, om = float(th0), float(om0)
        ac = max(-amax, min(amax, kv * (kp * (u[0] - th) - om))) if self.lag else 0.0
        out_t[0], out_w[0] = th, om
        modes = self.modes
        for k in range(n - 1):
            uk = u[k]
            z0 = kv * (kp * (uk - th) - om)
            mode = 1 if z0 > amax else (-1 if z0 < -amax else 0)
            sgn = self._friction_sign(om) if c > 0.0 else 0.0
            # the affine step of the mode at the start (the Coulomb term frozen at its sign)
            p, g, ph, gh = modes[0 if mode == 0 else 1]
            w1 = c * (sgn if sgn is not None else (1.0 if om > 0 else -1.0))
            w3 = mode * amax if mode else 0.0  # (0 * inf is nan)
            t1 = p[0] * th + p[1] * om + p[2] * ac + g[0] * uk + g[1] * w1 + g[2] * w3
            o1 = p[3] * th + p[4] * om + p[5] * ac + g[3] * uk + g[4] * w1 + g[5] * w3
            a1 = p[6] * th + p[7] * om + p[8] * ac + g[6] * uk + g[7] * w1 + g[8] * w3
            th_h = ph[0] * th + ph[1] * om + ph[2] * ac + gh[0] * uk + gh[1] * w1 + gh[2] * w3
            om_h = ph[3] * th + ph[4] * om + ph[5] * ac + gh[3] * uk + gh[4] * w1 + gh[5] * w3
            z1 = kv * (kp * (uk - t1) - o1)
            zh = kv * (kp * (uk - th_h) - om_h)
            if mode == 0:
                same_mode = -amax <= z1 <= amax and -amax <= zh <= amax
            elif mode > 0:
                same_mode = z1 > amax and zh > amax
            else:
                same_mode = z1 < -amax and zh < -amax
            if same_mode and sgn is not None and (c == 0.0 or self._friction_sign(o1) == sgn):
                th, om, ac = t1, o1, a1
            elif same_mode:
                # only the friction term varies: a smooth ODE, fewer RK4 steps suffice
                th, om, ac = self._rk4(th, om, ac, uk, self.smooth_substeps)
            else:
                th, om, ac = self._rk4(th, om, ac, uk, self.substeps)
            out_t[k + 1], out_w[k + 1] = th, om
        return out_t, out_w
