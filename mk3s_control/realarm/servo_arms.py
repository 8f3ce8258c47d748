"""Test arms of eq. (4)'s kind: decoupled servos with the effects a real arm has, as arm callables.

An *arm* is a callable ``arm(t, u) -> RunLog`` (the interface of
:mod:`mk3s_control.realarm.arms`): it runs the taught data ``u`` (n, 3)
[rad] on the time base ``t`` (n,) [s], from rest at ``u[0]``, and returns
the log with the measured joint angles.

:class:`ServoArm` is eq. (4) with the effects of ``[real_servo]``
(:mod:`mk3s_control.models.real_servo`: gains off the data sheet, a pure
input delay, an actuator lag, Coulomb and viscous friction, a quantised and
noisy encoder) and, besides, an **encoder offset**: a constant added to
every measured angle (an encoder whose zero is not the joint's).
:func:`random_servo_arm` draws held-out arms for tests: gains up to
+-15 % off, delays of 0-3 samples, lags up to 3 ms, friction, noise.

The true values an identification or an acceleration estimate is held
against are attributes of the arm (:attr:`ServoArm.position_gain`, ...,
:meth:`ServoArm.available_accel`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog
from mk3s_control.models.real_servo import ServoEffects, simulate_real_servos
from mk3s_control.params import RobotParams

__all__ = ["ServoArm", "random_servo_arm"]


def _vec3(name: str, value: ArrayLike) -> tuple:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise ParameterError(f"{name} must be 3 finite numbers, got {value!r}")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class ServoArm:
    """Three decoupled real servos (eq. 4 plus delay, lag, friction, encoder) as an arm.

    Parameters
    ----------
    robot : RobotParams
        The *true* servos: ``position_gain``, ``velocity_gain``,
        ``max_joint_accel`` (the amplifier's limit) and ``input_delay``.
    effects : ServoEffects, default no effects
        Lag, friction, encoder step and noise (and the noise's seed).
    encoder_offset : float or sequence of 3 float, default 0
        Constant added to each measured angle [rad].

    Raises
    ------
    ParameterError
        For arguments of the wrong type or a non-finite offset.

    Notes
    -----
    Eq. (4), ``thetadd = sat[Kv {Kp (u(t - d t_s) - theta) - thetad}] - c
    sign(thetad) - b thetad``, simulated by
    :func:`mk3s_control.models.real_servo.simulate_real_servos`; the arm
    starts at rest at ``u[0]``.  Each call draws the same noise (the seed of
    ``effects``): a repeated trial gives the same log.

    Examples
    --------
    >>> import numpy as np
    >>> arm = ServoArm(RobotParams(input_delay=(1, 1, 1)), encoder_offset=1e-3)
    >>> t = np.arange(400) * 1e-3
    >>> u = np.zeros((400, 3)); u[300:] = 0.01
    >>> log = arm(t, u)
    >>> float(log.theta[0, 0])
    0.001
    """

    robot: RobotParams = field(default_factory=RobotParams)
    effects: ServoEffects = field(default_factory=ServoEffects)
    encoder_offset: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not isinstance(self.robot, RobotParams):
            raise ParameterError(f"robot must be a RobotParams, got {type(self.robot).__name__}")
        if not isinstance(self.effects, ServoEffects):
            raise ParameterError(
                f"effects must be a ServoEffects, got {type(self.effects).__name__}"
            )
        object.__setattr__(self, "encoder_offset", _vec3("encoder_offset", self.encoder_offset))

    @property
    def position_gain(self) -> tuple:
        """True ``Kp`` per joint [1/s]."""
        return tuple(self.robot.position_gain)

    @property
    def velocity_gain(self) -> tuple:
        """True ``Kv`` per joint [1/s]."""
        return tuple(self.robot.velocity_gain)

    @property
    def input_delay(self) -> tuple:
        """True input delay per joint [samples]."""
        return tuple(self.robot.input_delay)

    def available_accel(self) -> np.ndarray:
        """Return the true acceleration of each joint per direction, accelerating along its motion.

        Returns
        -------
        ndarray, shape (3, 2)
            ``[:, 0]`` towards positive, ``[:, 1]`` towards negative
            acceleration (magnitudes) [rad/s^2]: the amplifier's limit less
            the Coulomb friction ``c`` (which opposes a motion the
            acceleration drives), ``a_max - c``; the same in both directions.

        Notes
        -----
        Eq. (4)'s limit with the friction of
        :mod:`mk3s_control.models.real_servo`; the viscous term ``b thetad``
        lowers it further by ``b |thetad|`` at speed.
        """
        amax = np.asarray(self.robot.max_joint_accel, float)
        avail = amax - np.asarray(self.effects.coulomb_friction)
        return np.column_stack([avail, avail])

    def __call__(self, t: np.ndarray, u: np.ndarray) -> RunLog:
        """Run taught data from rest at its first row and return the run log.

        Parameters
        ----------
        t : ndarray, shape (n,)
            Time base [s], evenly spaced at the sample time.
        u : ndarray, shape (n, 3)
            Taught data [rad].

        Returns
        -------
        RunLog
            ``t``, ``u`` and the measured angles (with the encoder offset).

        Raises
        ------
        ParameterError
            For a bad time base or data.

        Notes
        -----
        Eq. (4) with the module's effects.
        """
        t = v.finite_array("t", t)
        u = v.finite_array("u", u)
        if t.ndim != 1 or t.shape[0] < 2 or u.shape != (t.shape[0], 3):
            raise ParameterError(f"t (n,) and u (n, 3) do not match: {t.shape}, {u.shape}")
        dt = float(t[1] - t[0])
        r = simulate_real_servos(
            u,
            dt,
            self.robot.position_gain,
            self.robot.velocity_gain,
            self.robot.max_joint_accel,
            input_delay=self.robot.input_delay,
            **self.effects.simulation_kwargs(),
        )
        return RunLog(t, u, r.measured + np.asarray(self.encoder_offset))


def random_servo_arm(
    seed: int,
    base: RobotParams | None = None,
    *,
    gain_error: float = 0.15,
    max_delay: int = 3,
    max_lag: float = 3e-3,
    lag: bool = True,
    encoder_offset: float = 0.0,
) -> ServoArm:
    """Draw a held-out servo arm around a data sheet.

    Parameters
    ----------
    seed : int
        Seed of the draw (and of the encoder noise).
    base : RobotParams, optional
        The data sheet; default :class:`~mk3s_control.params.RobotParams`.
    gain_error : float, keyword-only, default 0.15
        Largest relative error of ``Kp`` and ``Kv`` (uniform in +-).
    max_delay : int, keyword-only, default 3
        Largest input delay [samples] (uniform over 0..max_delay).
    max_lag : float, keyword-only, default 3e-3
        Largest actuator lag [s] (uniform over 0..max_lag).
    lag : bool, keyword-only, default True
        False: no actuator lag (a lag-free servo, whose delay is exact).
    encoder_offset : float, keyword-only, default 0
        Largest encoder offset [rad] (uniform in +-).

    Returns
    -------
    ServoArm
        Acceleration limits 0.9-1.1 x the data sheet's, Coulomb friction
        1-4 % of the limit, viscous friction 0-0.05 1/s, an encoder of
        2^20 counts a turn of the joint, noise 0.5-2 encoder steps.

    Raises
    ------
    ParameterError
        For a negative spread or delay.

    Notes
    -----
    The servos are eq. (4) with the effects of
    :mod:`mk3s_control.models.real_servo`.
    """
    if gain_error < 0 or max_lag < 0 or int(max_delay) != max_delay or max_delay < 0:
        raise ParameterError("gain_error, max_delay and max_lag must be >= 0")
    base = RobotParams() if base is None else base
    rng = np.random.default_rng(seed)
    kp = np.asarray(base.position_gain) * (1 + rng.uniform(-gain_error, gain_error, 3))
    kv = np.asarray(base.velocity_gain) * (1 + rng.uniform(-gain_error, gain_error, 3))
    amax = np.asarray(base.max_joint_accel) * rng.uniform(0.9, 1.1, 3)
    delay = tuple(int(d) for d in rng.integers(0, int(max_delay) + 1, 3))
    tau = rng.uniform(0.0, max_lag, 3) if lag else np.zeros(3)
    quant = 2 * np.pi / 2**20
    effects = ServoEffects(
        actuator_lag=tuple(tau),
        coulomb_friction=tuple(amax * rng.uniform(0.01, 0.04, 3)),
        viscous_friction=tuple(rng.uniform(0.0, 0.05, 3)),
        quantization=(quant,) * 3,
        noise_std=tuple(quant * rng.uniform(0.5, 2.0, 3)),
        seed=int(seed),
    )
    robot = base.replace(
        position_gain=tuple(kp), velocity_gain=tuple(kv), max_joint_accel=tuple(amax)
    ).replace(input_delay=delay)
    offset = rng.uniform(-encoder_offset, encoder_offset, 3) if encoder_offset else np.zeros(3)
    return ServoArm(robot, effects, tuple(offset))
