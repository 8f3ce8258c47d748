"""Parameters of the Performer MK-3s arm and its joint servos.

All parameters are in SI units: lengths in m, angles in rad, gains in 1/s,
accelerations in rad/s^2, speeds in m/s (Cartesian) or rad/s (joint).
The defaults are the chapter's experiment (section 4.1), except where the
chapter is silent; those values are assumptions and are marked as such.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

import numpy as np

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError

__all__ = [
    "RobotParams",
    "CompensatorPoles",
    "DEFAULT_LINK_LENGTHS",
    "built",
    "derived",
    "replaced",
    "servo_decay_rate",
]

T = TypeVar("T")

#: Link lengths (L1, L2, L3) [m] used by default.  **Assumption**: the chapter
#: does not give the Performer MK-3s link lengths.
DEFAULT_LINK_LENGTHS = (0.10, 0.25, 0.25)

# Rated motor speed and gear ratio are not in the chapter either.  The
# defaults are chosen so that rated_speed (omega_r * (L2 + L3)) equals the
# chapter's v_r = 0.15 m/s: 3000 rev/min through 1000*pi/3 ~ 1047.2:1.
_DEFAULT_RATED_RPM = 3000.0
_DEFAULT_GEAR_RATIO = 1000.0 * math.pi / 3.0


def servo_decay_rate(kp: float, kv: float) -> float:
    """Return the decay rate of a joint servo's slowest mode [1/s].

    Parameters
    ----------
    kp, kv : float
        Position and velocity gains [1/s].

    Returns
    -------
    float
        The smallest ``|Re s|`` over the roots of ``s^2 + Kv s + Kp Kv``
        (``Kv / 2`` when they are complex); its inverse is the slowest time
        constant [s].

    Notes
    -----
    The denominator of eq. (4).
    """
    return float(np.min(np.abs(np.roots([1.0, kv, kp * kv]).real)))


def replaced(obj: T, **changes: Any) -> T:
    """Return a copy of a validated frozen dataclass with some fields changed, validated.

    The ``replace`` method of every parameter class (:class:`RobotParams`,
    :class:`~mk3s_control.planner.PlannerParams`,
    :class:`~mk3s_control.planner.AccelLimits`): the way a user changes a
    value, checked as the constructor checks it.

    Parameters
    ----------
    obj : dataclass instance
        The object to copy.
    **changes
        New values by field name.

    Returns
    -------
    object
        A new instance of ``type(obj)``, built by its constructor.

    Raises
    ------
    ParameterError
        If a name is not a field, or a new value is invalid (the
        constructor's message, naming the field).
    """
    names = [f.name for f in fields(obj)]  # type: ignore[arg-type]
    unknown = sorted(set(changes) - set(names))
    if unknown:
        raise ParameterError(f"{type(obj).__name__} has no field {unknown[0]!r}")
    data = {name: getattr(obj, name) for name in names}
    data.update(changes)
    return type(obj)(**data)


def derived(obj: T, **changes: Any) -> T:
    """Return a copy of a validated frozen dataclass with fields set to derived values, unchecked.

    The toolbox's own derivations (limits scaled by a re-plan, the gains of
    a gain-box corner, a tolerance lowered by a refinement) compute new
    values from validated ones; they are not validated again.  A user's
    change goes through the class's ``replace`` (:func:`replaced`).

    Parameters
    ----------
    obj : dataclass instance
        A validated instance (one whose constructor ran).
    **changes
        New values by field name; sequences for a tuple field are stored as
        tuples of the field's element type (float or int), as the
        constructor would store them.

    Returns
    -------
    object
        A copy of ``obj``; its cached properties are not copied.
    """
    new = copy.copy(obj)
    new.__dict__.clear()  # cached properties of obj (fields are set again below)
    for f in fields(obj):  # type: ignore[arg-type]
        object.__setattr__(new, f.name, getattr(obj, f.name))
    for name, value in changes.items():
        old = getattr(obj, name)
        if isinstance(old, tuple) and old and not isinstance(value, str):
            value = tuple(type(old[0])(x) for x in value)
        elif isinstance(old, float):
            value = float(value)
        object.__setattr__(new, name, value)
    return new


def built(cls: type[T], **values: Any) -> T:
    """Return an instance of a validated frozen dataclass from values already checked.

    For objects whose fields come from another validated object (an
    :class:`~mk3s_control.models.kinematics.Arm` from
    :attr:`RobotParams.link_lengths`, say): the constructor's checks are
    not run again.

    Parameters
    ----------
    cls : type
        A frozen dataclass.
    **values
        Every field without a default, by name, in the checked form the
        constructor would store (tuples of floats, read-only arrays).

    Returns
    -------
    object
        The instance; fields not given take their defaults.
    """
    obj = object.__new__(cls)
    for f in fields(cls):  # type: ignore[arg-type]
        if f.name in values:
            value = values[f.name]
        elif f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
        elif f.default is not dataclasses.MISSING:
            value = f.default
        else:
            raise TypeError(f"built({cls.__name__}) needs a value for {f.name}")
        object.__setattr__(obj, f.name, value)
    return obj


def _vec_field(default):
    return field(default_factory=lambda: tuple(default))


@dataclass(frozen=True)
class RobotParams:
    """Geometry, servo gains and limits of the three-joint arm.

    Parameters
    ----------
    link_lengths : sequence of 3 float, default (0.10, 0.25, 0.25)
        ``(L1, L2, L3)`` of eq. (1) [m].  **Assumption**: the chapter gives
        no link lengths; these defaults are the project's.
    position_gain : float or sequence of 3 float, default 15.0
        Position-loop gains ``Kp_j`` [1/s] (section 4.1).
    velocity_gain : float or sequence of 3 float, default 15.0
        Velocity-loop gains ``Kv_j`` [1/s] (section 4.1).
    max_joint_accel : float or sequence of 3 float, default 0.72
        Acceleration limits ``thetadd_j^max`` [rad/s^2] of eq. (4) and
        constraint (5) (section 4.1).
    rated_rpm : float or sequence of 3 float, default 3000.0
        Rated motor speeds ``RPM_r`` [rev/min].  **Assumption**, not in the
        chapter.
    gear_ratio : float or sequence of 3 float, default 1000*pi/3
        Gear reductions ``N_G`` [-].  **Assumption**, not in the chapter;
        chosen with ``rated_rpm`` so that :attr:`rated_speed` is the
        chapter's 0.15 m/s.
    input_delay : int or sequence of 3 int, default 0
        Pure input delay ``d_j`` of each servo [samples]: the servo acts on
        the taught data ``d_j`` samples late (the controller's input
        buffer; not in eq. 4, which is ``d = 0``).  The compensators send
        the data ``d_j`` samples early (:func:`~mk3s_control.closedloop.loop.taught_data`).

    Raises
    ------
    ParameterError
        If a value is not finite and positive (a delay: a whole number
        >= 0) or has the wrong length; the message names the field.

    Notes
    -----
    Section 2.3 of the chapter: ``omega_r = 2*pi*RPM_r / (60*N_G)`` and
    ``v_r = omega_r * L``.  Scalars are broadcast to the three joints and
    every vector field is stored as a tuple of floats, so instances are
    hashable and can key caches.

    Examples
    --------
    >>> p = RobotParams()
    >>> round(p.rated_speed, 6)
    0.15
    >>> RobotParams(position_gain=[15, 12, 15]).position_gain
    (15.0, 12.0, 15.0)
    """

    link_lengths: tuple = _vec_field(DEFAULT_LINK_LENGTHS)
    position_gain: tuple = _vec_field((15.0, 15.0, 15.0))
    velocity_gain: tuple = _vec_field((15.0, 15.0, 15.0))
    max_joint_accel: tuple = _vec_field((0.72, 0.72, 0.72))
    rated_rpm: tuple = _vec_field((_DEFAULT_RATED_RPM,) * 3)
    gear_ratio: tuple = _vec_field((_DEFAULT_GEAR_RATIO,) * 3)
    input_delay: tuple = _vec_field((0, 0, 0))

    def __post_init__(self):
        for f in fields(self):
            if f.name == "input_delay":
                object.__setattr__(self, f.name, v.delay_vector(f.name, self.input_delay, 3))
                continue
            vec = v.positive_vector(f.name, getattr(self, f.name), 3)
            object.__setattr__(self, f.name, tuple(float(x) for x in vec))

    @property
    def rated_joint_speed(self) -> np.ndarray:
        """Rated joint speeds ``omega_r = 2*pi*RPM_r/(60*N_G)`` [rad/s], shape (3,)."""
        return 2.0 * np.pi * np.asarray(self.rated_rpm) / (60.0 * np.asarray(self.gear_ratio))

    @property
    def rated_speed(self) -> float:
        """Rated end-effector speed ``v_r = omega_r * L`` [m/s].

        ``L = L2 + L3`` is the lever arm from the shoulder to the tool and the
        slowest joint sets the bound.
        """
        lever = self.link_lengths[1] + self.link_lengths[2]
        return float(np.min(self.rated_joint_speed) * lever)

    def replace(self, **changes: Any) -> RobotParams:
        """Return a copy with some fields changed (validated again).

        Parameters
        ----------
        **changes
            New values by field name (``link_lengths``, ``position_gain``, ...,
            in the units of the class's Parameters).

        Returns
        -------
        RobotParams

        Raises
        ------
        ParameterError
            If a name is not a field or a new value is invalid.
        """
        return replaced(self, **changes)

    def derive(self, **changes: Any) -> RobotParams:
        """Return a copy with fields set to values derived from validated ones (not checked).

        Parameters
        ----------
        **changes
            New values by field name, computed by the toolbox from validated
            values (a gain-box corner's gains, planning limits); see
            :func:`derived`.

        Returns
        -------
        RobotParams
        """
        return derived(self, **changes)


@dataclass(frozen=True)
class CompensatorPoles:
    """Poles of the Goto feedforward compensator, eq. (16).

    Parameters
    ----------
    mu1, mu2 : float or complex, default -60.0
        Regulator poles [rad/s]: real and negative, or a complex-conjugate
        pair with negative real part.
    gamma : float, default -200.0
        Observer pole [rad/s], real and negative.

    Raises
    ------
    ParameterError
        If a pole is not in the open left half plane or ``mu1, mu2`` are
        complex but not conjugate.

    Notes
    -----
    Section 4.1 of the chapter: ``mu1 = mu2 = -60``, ``gamma = -200``.
    """

    mu1: complex = -60.0
    mu2: complex = -60.0
    gamma: float = -200.0

    def __post_init__(self):
        mu1, mu2 = _regulator_pair(self.mu1, self.mu2)
        object.__setattr__(self, "mu1", mu1)
        object.__setattr__(self, "mu2", mu2)
        object.__setattr__(self, "gamma", v.stable_pole("gamma", self.gamma))

    @property
    def regulator_sum(self) -> float:
        """``mu1 + mu2`` [rad/s], real."""
        return float(np.real(self.mu1 + self.mu2))

    @property
    def regulator_product(self) -> float:
        """``mu1 * mu2`` [rad^2/s^2], real and positive."""
        return float(np.real(self.mu1 * self.mu2))


def _regulator_pair(mu1, mu2):
    """Validate the regulator poles; return them as floats or a conjugate complex pair."""
    vals = []
    for name, val in (("mu1", mu1), ("mu2", mu2)):
        try:
            c = complex(val)
        except (TypeError, ValueError):
            raise ParameterError(f"{name} must be a number, got {val!r}") from None
        if not (np.isfinite(c.real) and np.isfinite(c.imag)):
            raise ParameterError(f"{name} must be finite, got {val!r}")
        if c.real >= 0:
            raise ParameterError(
                f"{name} must be a stable pole (real part < 0 rad/s), got {val!r}"
            )
        vals.append(c)
    a, b = vals
    if a.imag == 0 and b.imag == 0:
        return a.real, b.real
    if not np.isclose(a, np.conj(b), rtol=1e-12, atol=0):
        raise ParameterError(f"mu1 and mu2 must be real or a conjugate pair, got {a!r} and {b!r}")
    return a, np.conj(a)
