"""Joint acceleration limits the planner plans to: constraint (5), possibly derated with speed.

Constraint (5) is ``|thetadd_j| <= thetadd_j^max``.  The proposed planner
plans to a *derated* limit that may fall with the joint's speed,

    ``a_j(|thetad_j|) = scale_j (thetadd_j^max - speed_coef_j |thetad_j|)``,

which is what the closed loop needs (:mod:`mk3s_control.closedloop.headroom`): the
servo driven by held taught data demands more than the plan's acceleration
by about ``Kp Kv |thetad| t_s / 2`` (the hold ripple), and a compensated
chain with overshoot multiplies the plan's acceleration by its impulse
response's L1 norm.  ``scale = 1``, ``speed_coef = 0`` is constraint (5)
itself, the chapter's literal reading.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError
from mk3s_control.params import derived, replaced

__all__ = ["AccelLimits"]

#: Joint speeds are planned to at most this share of ``thetadd^max / speed_coef``, where
#: the derated limit would vanish; below it the limit keeps at least half its static value.
SPEED_SHARE = 0.5


@dataclass(frozen=True)
class AccelLimits:
    """Per-joint acceleration limits, derated by a factor and by the joint speed.

    Parameters
    ----------
    accel_max : array_like, shape (3,)
        ``thetadd_j^max`` of constraint (5) [rad/s^2], > 0.
    scale : array_like, shape (3,), default (1, 1, 1)
        Factor on the limit [-], in (0, 1].
    speed_coef : array_like, shape (3,), default (0, 0, 0)
        Loss of limit per unit joint speed [rad/s^2 per rad/s = 1/s], >= 0.

    Raises
    ------
    ParameterError
        For a value of the wrong shape or out of range; the message names it.

    Notes
    -----
    The limit at joint speed ``w`` is ``scale (accel_max - speed_coef |w|)``
    (see the module docstring).  Joint speeds are capped at
    ``SPEED_SHARE accel_max / speed_coef`` (:attr:`max_joint_speed`), so the
    derated limit never falls below ``scale accel_max / 2``.

    Examples
    --------
    >>> lim = AccelLimits((0.72, 0.72, 0.72), scale=(0.9, 0.9, 0.9), speed_coef=(0.1, 0, 0))
    >>> lim.at(np.array([1.0, 1.0, 1.0])).round(3).tolist()
    [0.558, 0.648, 0.648]
    """

    accel_max: tuple
    scale: tuple = (1.0, 1.0, 1.0)
    speed_coef: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        amax = v.positive_vector("accel_max", self.accel_max, 3)
        scale = v.positive_vector("scale", self.scale, 3)
        if np.any(scale > 1.0):
            raise ParameterError(f"scale must be in (0, 1], got {scale.tolist()}")
        coef = v.finite_array("speed_coef", self.speed_coef)
        if coef.shape == ():
            coef = np.full(3, float(coef))
        if coef.shape != (3,) or np.any(coef < 0):
            raise ParameterError(f"speed_coef must be 3 numbers >= 0, got {self.speed_coef!r}")
        for name, val in (("accel_max", amax), ("scale", scale), ("speed_coef", coef)):
            object.__setattr__(self, name, tuple(float(x) for x in val))

    @classmethod
    def of(cls, accel_max: Sequence[float] | np.ndarray) -> AccelLimits:
        """Return constraint (5) itself: ``scale = 1``, ``speed_coef = 0``.

        Parameters
        ----------
        accel_max : array_like, shape (3,)
            ``thetadd_j^max`` [rad/s^2].

        Returns
        -------
        AccelLimits
        """
        return cls(tuple(accel_max))

    @cached_property
    def constant(self) -> bool:
        """Whether the limit does not depend on the joint speed."""
        return not any(self.speed_coef)

    @cached_property
    def static(self) -> np.ndarray:
        """The limit at rest, ``scale accel_max`` [rad/s^2], shape (3,), read-only."""
        out = np.asarray(self.scale) * np.asarray(self.accel_max)
        out.flags.writeable = False
        return out

    @cached_property
    def without_speed(self) -> AccelLimits:
        """The same limits without their speed dependence (``speed_coef = 0``)."""
        return self if self.constant else self.derive(speed_coef=(0.0, 0.0, 0.0))

    @cached_property
    def max_joint_speed(self) -> np.ndarray:
        """Largest planned joint speed [rad/s], shape (3,) (``inf`` where ``speed_coef = 0``)."""
        coef = np.asarray(self.speed_coef)
        with np.errstate(divide="ignore"):
            out = np.where(coef > 0, SPEED_SHARE * np.asarray(self.accel_max) / coef, np.inf)
        out.flags.writeable = False
        return out

    def at(self, speed: np.ndarray) -> np.ndarray:
        """Return the limit at joint speeds ``speed`` [rad/s^2].

        Parameters
        ----------
        speed : ndarray, shape (..., 3)
            Joint speeds [rad/s] (their absolute values are used).

        Returns
        -------
        ndarray, shape like ``speed``
            ``scale (accel_max - speed_coef |speed|)``, not below
            ``scale accel_max (1 - SPEED_SHARE)``.
        """
        amax, coef = np.asarray(self.accel_max), np.asarray(self.speed_coef)
        derated = amax - coef * np.abs(speed)
        return np.asarray(self.scale) * np.maximum(derated, (1.0 - SPEED_SHARE) * amax)

    def replace(self, **changes: Any) -> AccelLimits:
        """Return a copy with some fields changed (validated again).

        Parameters
        ----------
        **changes
            New values of ``accel_max``, ``scale`` or ``speed_coef``.

        Returns
        -------
        AccelLimits
        """
        return replaced(self, **changes)

    def derive(self, **changes: Any) -> AccelLimits:
        """Return a copy with fields set to values derived from validated ones (not checked).

        Parameters
        ----------
        **changes
            New values of ``accel_max``, ``scale`` or ``speed_coef``, computed
            by the toolbox (a re-plan's lower scale); see
            :func:`~mk3s_control.params.derived`.

        Returns
        -------
        AccelLimits
        """
        return derived(self, **changes)
