"""The result of a servo identification: the fitted servo of each joint, with its intervals.

:func:`mk3s_control.realarm.identify.identify_servos` returns a
:class:`ServoFit`, one :class:`JointFit` a joint; the method and what each
number means are in :mod:`mk3s_control.realarm.identify`.
"""

from __future__ import annotations

from dataclasses import dataclass

from mk3s_control.params import RobotParams

__all__ = ["JointFit", "ServoFit"]


@dataclass(frozen=True)
class JointFit:
    """The fitted servo of one joint.

    Attributes
    ----------
    joint : int
        Joint number, 1-3.
    position_gain, velocity_gain : float
        ``Kp``, ``Kv`` of eq. (4) [1/s].
    input_delay : int
        Pure input delay [samples].
    max_joint_accel : float or None
        Acceleration limit [rad/s^2]; None when the log does not show the
        joint saturating.
    position_gain_interval, velocity_gain_interval : tuple of float
        95 % intervals ``(low, high)`` [1/s].
    input_delay_interval : tuple of int
        The delays the log cannot tell from the best one (95 %) [samples].
    max_joint_accel_interval : tuple of float or None
        95 % interval of the limit [rad/s^2].
    residual_rms : float
        RMS of measured minus fitted angle [rad].
    actuator_lag : float
        Nuisance: fitted lag ``tau`` on the demand [s].
    coulomb_friction : float
        Nuisance: fitted Coulomb deceleration ``c`` [rad/s^2].
    offset : float
        Nuisance: encoder offset ``b`` [rad].
    """

    joint: int
    position_gain: float
    velocity_gain: float
    input_delay: int
    max_joint_accel: float | None
    position_gain_interval: tuple[float, float]
    velocity_gain_interval: tuple[float, float]
    input_delay_interval: tuple[int, int]
    max_joint_accel_interval: tuple[float, float] | None
    residual_rms: float
    actuator_lag: float
    coulomb_friction: float
    offset: float


@dataclass(frozen=True)
class ServoFit:
    """The fitted servos of the three joints.

    Attributes
    ----------
    joints : tuple of JointFit
        One per joint, in order.
    sample_time : float
        Sample time of the log [s].
    """

    joints: tuple[JointFit, ...]
    sample_time: float

    @property
    def position_gain(self) -> tuple:
        """``Kp`` per joint [1/s]."""
        return tuple(j.position_gain for j in self.joints)

    @property
    def velocity_gain(self) -> tuple:
        """``Kv`` per joint [1/s]."""
        return tuple(j.velocity_gain for j in self.joints)

    @property
    def input_delay(self) -> tuple:
        """Input delay per joint [samples]."""
        return tuple(j.input_delay for j in self.joints)

    @property
    def max_joint_accel(self) -> tuple:
        """Identified limit per joint [rad/s^2], None where not identified."""
        return tuple(j.max_joint_accel for j in self.joints)

    def robot_params(self, base: RobotParams) -> RobotParams:
        """Return ``base`` with the fitted gains and (where identified) limits.

        Parameters
        ----------
        base : RobotParams
            The configuration's robot (link lengths, rated speeds, and the
            limits the log does not show).

        Returns
        -------
        RobotParams
            ``position_gain``, ``velocity_gain``, ``input_delay`` and the
            identified entries of ``max_joint_accel`` replaced.
        """
        limits = tuple(
            b if f is None else f
            for b, f in zip(base.max_joint_accel, self.max_joint_accel, strict=True)
        )
        return base.replace(
            position_gain=self.position_gain,
            velocity_gain=self.velocity_gain,
            max_joint_accel=limits,
            input_delay=self.input_delay,
        )
