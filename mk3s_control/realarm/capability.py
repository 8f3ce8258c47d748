"""What the arm can do: the acceleration each joint actually has, per direction, from run logs.

The data sheet's acceleration limit is eq. (4)'s ``a_max``; a real arm has
less where gravity, a wrong gravity feed-forward, friction or a heavier
payload take part of the drive's torque, and that share changes along the
path.  This module measures it from what the servo was asked for and what
it achieved.

Method
------
* **Demand**: the servo's acceleration command of eq. (4),
  ``z = Kv (Kp (u(t - d t_s) - theta) - thetad)``, with the fitted (or
  data-sheet) ``Kp``, ``Kv`` and delay ``d``, and ``theta``, ``thetad`` from
  the measured angle.
* **Achieved**: the second difference of the measured angle
  (:func:`mk3s_control.realarm.demand_limit.second_difference`) after a
  zero-phase low-pass (:func:`~mk3s_control.realarm.demand_limit.lowpass`,
  default cut-off 60 rad/s): the encoder's noise ``sigma`` becomes
  ``~ sigma w_c^2 sqrt(w_c t_s / pi)`` [rad/s^2] (1e-5 rad, 1 ms: 0.005
  rad/s^2), while the filter smears the acceleration over ``~ 1 / w_c``.
* **Limited**: a sample shows the joint at its limit in a direction when the
  demand exceeds half the data-sheet limit (``ASKED``), and asks for more
  than was achieved, less the slow gap a disturbance leaves (gravity sag,
  friction: the median of ``z - a`` over 0.5 s windows of the samples
  below ``ASKED``), by a margin
  (``max(0.1 a_sheet, 5 sd)``, ``sd`` the noise of the achieved acceleration
  estimated from the log), the achieved acceleration has the demand's sign,
  and it stays so for ``MIN_RUN`` samples; the first and last ``2 / w_c``
  of each run are dropped (the filter's smear).  At those samples the
  achieved acceleration *is* the available one, along the path.
* **Statement** per joint and direction: ``"measured"`` (limited on at least
  ``MIN_SAMPLES`` samples; the value is the 10 % quantile of the achieved
  acceleration there, the worst the path met, with its spread); ``"lower
  bound"`` (never limited: the arm achieved at least the largest
  acceleration it was asked for, which is no limit); ``"not excited"``.

The limit probe (:func:`limit_probe`) is short taught data at a safe pose
that asks each joint, in each direction, for ``factor`` times the data
sheet's acceleration in a short bang from rest, so that a log of it shows
every joint limited in both directions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog
from mk3s_control.params import RobotParams
from mk3s_control.realarm.demand_limit import lowpass, second_difference

__all__ = ["AccelEstimate", "Capability", "estimate_capability", "limit_probe"]

#: Fewest consecutive limited samples for a run to count (before trimming).
MIN_RUN = 10
#: Fewest limited samples for a "measured" statement.
MIN_SAMPLES = 10
#: Share of the data-sheet limit a demand must exceed for the sample to count as asking for it.
ASKED = 0.5
#: Quantile of the achieved acceleration at limited samples that is reported.
QUANTILE = 0.1
_DIRECTIONS = ("positive", "negative")


@dataclass(frozen=True)
class AccelEstimate:
    """The available acceleration of one joint in one direction.

    Attributes
    ----------
    joint : int
        Joint number, 1-3.
    direction : str
        ``"positive"`` or ``"negative"`` (the sign of the acceleration).
    value : float or None
        Available acceleration magnitude [rad/s^2]: for ``"measured"`` the
        10 % quantile at the limited samples, for ``"lower bound"`` the
        largest achieved, None when not excited.
    kind : str
        ``"measured"``, ``"lower bound"`` or ``"not excited"``.
    samples : int
        Number of limited samples the value rests on.
    spread : float
        Standard deviation of the achieved acceleration at those samples
        [rad/s^2] (how much the limit varies along the path, plus noise).
    noise : float
        Noise of the achieved acceleration [rad/s^2].
    """

    joint: int
    direction: str
    value: float | None
    kind: str
    samples: int
    spread: float
    noise: float

    @property
    def statement(self) -> str:
        """One line: what the log says about this joint and direction."""
        name = f"joint {self.joint} {self.direction}"
        if self.kind == "measured":
            return (
                f"{name}: {self.value:.3f} rad/s^2 available (measured at its limit on "
                f"{self.samples} samples, spread {self.spread:.3f}, noise {self.noise:.3f})"
            )
        if self.kind == "lower bound":
            return f"{name}: at least {self.value:.3f} rad/s^2 (never at its limit in this log)"
        return f"{name}: not excited in this direction"


@dataclass(frozen=True, eq=False)
class Capability:
    """Per joint and direction, the acceleration the arm has, and along the path.

    Attributes
    ----------
    estimates : tuple of AccelEstimate
        Six: joint 1 positive, joint 1 negative, joint 2 positive, ...
    demand : ndarray, shape (n, 3)
        The servo's acceleration command of eq. (4) [rad/s^2].
    achieved : ndarray, shape (n, 3)
        The measured acceleration (filtered second difference) [rad/s^2].
    limited : ndarray of int, shape (n, 3)
        +1 / -1 where the joint was at its limit in that direction, else 0.
    """

    estimates: tuple
    demand: np.ndarray
    achieved: np.ndarray
    limited: np.ndarray

    def available(self) -> np.ndarray:
        """Return the estimated values as an array.

        Returns
        -------
        ndarray, shape (3, 2)
            ``[j, 0]`` positive, ``[j, 1]`` negative [rad/s^2]; NaN where not
            excited.
        """
        out = np.full((3, 2), np.nan)
        for e in self.estimates:
            if e.value is not None:
                out[e.joint - 1, _DIRECTIONS.index(e.direction)] = e.value
        return out

    def along_path(self) -> np.ndarray:
        """Return the available acceleration at the limited samples, NaN elsewhere.

        Returns
        -------
        ndarray, shape (n, 3)
            The achieved magnitude where :attr:`limited` is nonzero [rad/s^2].
        """
        return np.where(self.limited != 0, np.abs(self.achieved), np.nan)


def estimate_capability(
    log: RunLog, robot: RobotParams, *, offset: ArrayLike = 0.0, cutoff: float = 60.0
) -> Capability:
    """Estimate, per joint and direction, the acceleration the arm has, from a run log.

    Parameters
    ----------
    log : RunLog
        A run (the arm at rest at its first row).
    robot : RobotParams
        The servo that ran it: ``position_gain``, ``velocity_gain`` and
        ``input_delay`` (fitted, :func:`mk3s_control.realarm.identify.identify_servos`,
        or the data sheet's), and the data sheet's ``max_joint_accel`` (the
        scale of the margin).
    offset : float or array_like, shape (3,), keyword-only, default 0
        Encoder offset [rad] to take off the measured angle (the fit's
        :attr:`~mk3s_control.realarm.identify.JointFit.offset`): an offset
        ``b`` shifts the demand by ``Kp Kv b``.
    cutoff : float, keyword-only, default 60
        Cut-off of the low-pass before the second difference [rad/s].

    Returns
    -------
    Capability

    Raises
    ------
    ParameterError
        For a log that is not a RunLog, a bad robot or cut-off.

    Notes
    -----
    The demand is eq. (4)'s ``Kv (Kp (u - theta) - thetad)``; the method is
    in the module docstring.
    """
    if not isinstance(log, RunLog):
        raise ParameterError(f"log must be a RunLog, got {type(log).__name__}")
    if not isinstance(robot, RobotParams):
        raise ParameterError(f"robot must be a RobotParams, got {type(robot).__name__}")
    dt = log.sample_time
    wc = v.positive_scalar("cutoff", cutoff)
    if wc * dt >= 1.0:
        raise ParameterError(f"cutoff must be below 1 / sample time, got {cutoff!r} rad/s")
    off = np.broadcast_to(v.finite_array("offset", offset), (3,))
    y = lowpass(log.theta - off, wc, dt)
    n = y.shape[0]
    achieved = np.column_stack([second_difference(y[:, j], dt) for j in range(3)])
    thetad = np.gradient(y, dt, axis=0)
    kp, kv = np.asarray(robot.position_gain), np.asarray(robot.velocity_gain)
    ud = np.empty_like(log.u)
    for j, d in enumerate(robot.input_delay):
        ud[:, j] = (
            np.concatenate([np.full(d, log.u[0, j]), log.u[: n - d, j]]) if d else log.u[:, j]
        )
    demand = kv * (kp * (ud - y) - thetad)
    trim = max(1, math.ceil(1.0 / (wc * dt)))
    limited = np.zeros((n, 3), dtype=int)
    estimates = []
    for j in range(3):
        noise = _noise(log.theta[:, j], y[:, j], wc, dt)
        sheet = float(robot.max_joint_accel[j])
        margin = max(0.1 * sheet, 5.0 * noise)
        gap = demand[:, j] - achieved[:, j] - _baseline(demand[:, j], achieved[:, j], sheet, dt)
        for side, sign in enumerate((1.0, -1.0)):
            z, a = sign * demand[:, j], sign * achieved[:, j]
            flag = (sign * gap > margin) & (a > 0) & (z > ASKED * sheet)
            mask = _runs(flag, MIN_RUN, trim)
            limited[mask, j] = int(sign)
            estimates.append(_statement(j + 1, _DIRECTIONS[side], z, a, mask, noise))
    return Capability(tuple(estimates), demand, achieved, limited)


def _statement(joint, direction, z, a, mask, noise) -> AccelEstimate:
    count = int(mask.sum())
    if count >= MIN_SAMPLES:
        vals = a[mask]
        return AccelEstimate(
            joint, direction, float(np.quantile(vals, QUANTILE)), "measured", count,
            float(np.std(vals)), noise,
        )  # fmt: skip
    asked = z > 5.0 * noise
    if asked.any():
        best = float(np.max(np.minimum(a, z)[asked]))
        return AccelEstimate(joint, direction, max(best, 0.0), "lower bound", count, 0.0, noise)
    return AccelEstimate(joint, direction, None, "not excited", count, 0.0, noise)


def _baseline(z, a, sheet, dt) -> np.ndarray:
    """Return the slow part of ``z - a`` where the joint is far from its limit.

    A disturbance the drive does not cancel (gravity sag, friction) opens a
    gap between demand and achieved acceleration that is no limit; it
    changes with the pose, slowly.  Its median over 0.5 s windows of the
    samples far from the limit, interpolated over the others.
    """
    calm = np.abs(z) < ASKED * sheet
    if not calm.any():
        return np.zeros_like(z)
    idx = np.flatnonzero(calm)
    gap = (z - a)[idx]
    width = max(1, round(0.5 / dt))
    centres, values = [], []
    for start in range(0, len(z), width):
        sel = (idx >= start) & (idx < start + width)
        if sel.sum() >= 10:
            centres.append(float(np.median(idx[sel])))
            values.append(float(np.median(gap[sel])))
    if not centres:
        return np.full_like(z, float(np.median(gap)))
    return np.interp(np.arange(len(z)), centres, values)


def _noise(raw, smooth, wc, dt) -> float:
    """Noise of the filtered second difference, from the raw signal's high-frequency part."""
    rough = raw - smooth
    sigma = 1.4826 * float(np.median(np.abs(rough - np.median(rough))))
    return sigma * wc**2 * math.sqrt(wc * dt / math.pi)


def _runs(flag, min_run, trim) -> np.ndarray:
    """``flag`` kept only in runs of at least ``min_run`` samples, ``trim`` off each end."""
    out = np.zeros_like(flag)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flag.astype(int), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start >= min_run and stop - start > 2 * trim:
            out[start + trim : stop - trim] = True
    return out


def limit_probe(
    pose: ArrayLike,
    robot: RobotParams,
    *,
    sample_time: float = 1e-3,
    factor: float = 3.0,
    hold: float = 0.4,
    pre_roll: float = 0.3,
) -> tuple[np.ndarray, np.ndarray]:
    """Taught data that asks each joint, in each direction, for a bit more than its limit.

    Parameters
    ----------
    pose : array_like, shape (3,)
        The safe pose [rad] the arm is held at and returns to.
    robot : RobotParams
        The data sheet: ``position_gain``, ``velocity_gain`` and
        ``max_joint_accel``.
    sample_time : float, keyword-only, default 1e-3
        [s].
    factor : float, keyword-only, default 1.5
        The bang's initial demand as a multiple of the data-sheet limit, > 1.
    hold : float, keyword-only, default 0.4
        Time each step is held [s].
    pre_roll : float, keyword-only, default 0.3
        Time at rest at the pose first [s].

    Returns
    -------
    t : ndarray, shape (n,)
        Time base [s], from 0.
    u : ndarray, shape (n, 3)
        Taught data [rad]: per joint a step of ``factor a_max / (Kp Kv)``
        away from the pose, back, the same the other way, back; one joint
        at a time.

    Raises
    ------
    ParameterError
        For a bad pose or option.

    Notes
    -----
    Under eq. (4) a step ``Delta`` from rest demands ``Kp Kv Delta`` at
    once; the demand then falls as the joint moves, staying above ``a_max``
    for about ``(factor - 1) / Kv`` s (33 ms at ``Kv = 15``, factor 1.5).
    Each joint moves by ``factor a_max / (Kp Kv)`` (5 mrad at the data
    sheet), a safe excursion.
    """
    q0 = v.finite_array("pose", pose)
    if q0.shape != (3,):
        raise ParameterError(f"pose must have shape (3,), got {q0.shape}")
    dt = v.sample_time("sample_time", sample_time)
    if not factor > 1 or not math.isfinite(factor):
        raise ParameterError(f"factor must be a finite number > 1, got {factor!r}")
    nh = max(2, round(v.positive_scalar("hold", hold) / dt))
    npre = max(1, math.ceil(v.positive_scalar("pre_roll", pre_roll) / dt - 1e-9))
    kp, kv = np.asarray(robot.position_gain), np.asarray(robot.velocity_gain)
    step = factor * np.asarray(robot.max_joint_accel, float) / (kp * kv)
    rows = [np.repeat(q0[None], npre, axis=0)]
    for j in range(3):
        for sign in (1.0, -1.0):
            away = q0.copy()
            away[j] += sign * step[j]
            rows += [np.repeat(away[None], nh, axis=0), np.repeat(q0[None], nh, axis=0)]
    u = np.vstack(rows)
    return np.arange(u.shape[0]) * dt, u
