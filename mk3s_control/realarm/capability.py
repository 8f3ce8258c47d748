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
  the measured angle, averaged over each held sample interval (theta at its
  middle, thetad its difference) and then over the two intervals around a
  sample, as the centred second difference averages the acceleration.
* **Achieved**: the second difference of the measured angle
  (:func:`mk3s_control.realarm.demand_limit.second_difference`) after a
  zero-phase low-pass (:func:`~mk3s_control.realarm.demand_limit.lowpass`,
  default cut-off 60 rad/s): the encoder's noise ``sigma`` becomes
  ``~ sigma w_c^2 sqrt(w_c t_s / pi)`` [rad/s^2] (1e-5 rad, 1 ms: 0.005
  rad/s^2), while the filter smears the acceleration over ``~ 1 / w_c``.
* **Limited**: a sample shows the joint at its limit in a direction when the
  demand exceeds half the data-sheet limit (``ASKED``), and asks for more
  than was achieved, less the slow gap a disturbance leaves (gravity sag,
  friction: the median of ``z - a`` over the samples below ``ASKED``, for
  each direction of motion apart), by a margin
  (``max(0.2 a_sheet, 5 sd)``, ``sd`` the noise of the achieved acceleration
  estimated from the log), the achieved acceleration has the demand's sign,
  and it stays so for a run of samples; the first and last ``3 / w_c`` of
  each run are dropped (the zero-phase filter smears a jump of the
  acceleration over about that), and a run must keep ``MIN_RUN`` samples.  At those samples the
  achieved acceleration *is* the available one, along the path.
* **Statement** per joint and direction: ``"measured"`` (limited on at least
  ``MIN_SAMPLES`` samples; the value is the smallest over the runs of the
  run's median achieved acceleration: the worst the path met, each run's
  median robust to the noise and to what is left of the smear at its
  ends); ``"lower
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
import scipy.signal
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError
from mk3s_control.io.runlog import RunLog
from mk3s_control.params import RobotParams
from mk3s_control.realarm.demand_limit import lowpass, second_difference

__all__ = ["AccelEstimate", "Capability", "estimate_capability", "limit_probe"]

#: Gap between demand and achieved acceleration, as a share of the data-sheet limit, above
#: which a sample counts as limited.  Short of the limit, eq. (4)'s servos with friction
#: and a lag left gaps of up to 0.09 rad/s^2 (0.125 of 0.72) on the data-sheet plan, where
#: the demand changes by a sample's jerk; at the limit the gap is 0.3-1 rad/s^2.
MARGIN = 0.2
#: Fewest limited samples a run must keep after its ends are trimmed.
MIN_RUN = 10
#: Fewest limited samples for a "measured" statement.
MIN_SAMPLES = 20
#: Share of the data-sheet limit a demand must exceed for the sample to count as asking for it.
ASKED = 0.5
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
        smallest run median at the limited samples, for ``"lower bound"`` the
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
    log: RunLog,
    robot: RobotParams,
    *,
    offset: ArrayLike = 0.0,
    actuator_lag: ArrayLike = 0.0,
    cutoff: float = 60.0,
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
        :attr:`~mk3s_control.realarm.servo_fit.JointFit.offset`): an offset
        ``b`` shifts the demand by ``Kp Kv b``.
    actuator_lag : float or array_like, shape (3,), keyword-only, default 0
        The drive's lag [s] (the fit's
        :attr:`~mk3s_control.realarm.servo_fit.JointFit.actuator_lag`): the
        achieved acceleration follows the demand through it, which opens a
        gap of ``tau dz/dt`` (0.14 rad/s^2 at 1.6 ms on the data-sheet plan)
        that is no limit; the demand is passed through the same lag.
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
    kp, kv = np.asarray(robot.position_gain), np.asarray(robot.velocity_gain)
    ud = np.empty_like(log.u)
    for j, d in enumerate(robot.input_delay):
        ud[:, j] = (
            np.concatenate([np.full(d, log.u[0, j]), log.u[: n - d, j]]) if d else log.u[:, j]
        )
    # the demand averaged as the centred second difference averages the acceleration: over
    # each held interval (u held, theta and thetad at the interval's middle), then over the
    # two intervals around the sample.  Within one interval the demand drifts by
    # Kv (Kp thetad + thetadd) t_s (0.09 rad/s^2 at 0.4 rad/s), as much as a margin.
    mid = kv * (kp * (ud[:-1] - 0.5 * (y[1:] + y[:-1])) - np.diff(y, axis=0) / dt)
    mid = np.vstack([mid, mid[-1:]])
    demand = np.vstack([mid[:1], 0.5 * (mid[1:] + mid[:-1])])
    tau = np.broadcast_to(v.finite_array("actuator_lag", actuator_lag), (3,))
    for j in range(3):
        if tau[j] > 0:  # the drive follows the demand with its lag (exact for held steps)
            alpha = 1.0 - math.exp(-dt / float(tau[j]))
            zi = [(1.0 - alpha) * demand[0, j]]
            demand[:, j] = scipy.signal.lfilter([alpha], [1.0, alpha - 1.0], demand[:, j], zi=zi)[
                0
            ]
    trim = max(1, math.ceil(3.0 / (wc * dt)))
    limited = np.zeros((n, 3), dtype=int)
    estimates = []
    for j in range(3):
        noise = _noise(log.theta[:, j], y[:, j], wc, dt)
        sheet = float(robot.max_joint_accel[j])
        margin = max(MARGIN * sheet, 5.0 * noise)
        speed = np.gradient(y[:, j], dt)
        base = _baseline(demand[:, j], achieved[:, j], speed, sheet)
        gap = demand[:, j] - achieved[:, j] - base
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
            joint, direction, _worst_run(a, mask), "measured", count,
            float(np.std(vals)), noise,
        )  # fmt: skip
    asked = z > 5.0 * noise
    if asked.any():
        best = float(np.max(np.minimum(a, z)[asked]))
        return AccelEstimate(joint, direction, max(best, 0.0), "lower bound", count, 0.0, noise)
    return AccelEstimate(joint, direction, None, "not excited", count, 0.0, noise)


def _baseline(z, a, speed, sheet) -> np.ndarray:
    """Return the gap ``z - a`` a disturbance leaves where the joint is far from its limit.

    A disturbance the drive does not cancel (gravity sag, friction) opens a
    gap between demand and achieved acceleration that is no limit.
    Friction's part flips with the direction of motion: the median of the
    gap over the samples far from the limit (``|z| < ASKED a_sheet``), for
    each sign of the measured speed apart; each sample takes its own sign's.
    (Medians over shorter windows, to follow gravity along the path, were
    tried and interpolated badly across long stretches at the limit.)
    """
    out = np.zeros_like(z)
    calm = np.abs(z) < ASKED * sheet
    for moving in (speed >= 0, speed < 0):
        sel = calm & moving
        if sel.sum() >= 10:
            out[moving] = float(np.median((z - a)[sel]))
    return out


def _noise(raw, smooth, wc, dt) -> float:
    """Noise of the filtered second difference, from the raw signal's high-frequency part."""
    rough = raw - smooth
    sigma = 1.4826 * float(np.median(np.abs(rough - np.median(rough))))
    return sigma * wc**2 * math.sqrt(wc * dt / math.pi)


def _worst_run(a, mask) -> float:
    """Return the smallest, over the runs of ``mask``, of the median of ``a`` in the run."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return float(min(np.median(a[i:k]) for i, k in zip(edges[::2], edges[1::2], strict=True)))


def _runs(flag, min_run, trim) -> np.ndarray:
    """``flag`` kept only in runs of at least ``min_run`` samples, ``trim`` off each end."""
    out = np.zeros_like(flag)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flag.astype(int), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start - 2 * trim >= min_run:
            out[start + trim : stop - trim] = True
    return out


def limit_probe(
    pose: ArrayLike,
    robot: RobotParams,
    *,
    sample_time: float = 1e-3,
    factor: float = 1.5,
    bang: float = 0.2,
    hold: float = 0.3,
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
        The acceleration asked, as a multiple of the data-sheet limit, > 1.
    bang : float, keyword-only, default 0.2
        Duration of each bang [s].
    hold : float, keyword-only, default 0.3
        Time at rest between the moves [s].
    pre_roll : float, keyword-only, default 0.3
        Time at rest at the pose first [s].

    Returns
    -------
    t : ndarray, shape (n,)
        Time base [s], from 0.
    u : ndarray, shape (n, 3)
        Taught data [rad]: one joint at a time, a bang-bang move of
        ``+-factor a_max`` away from the pose and the same back, each held
        at rest for ``hold``.

    Raises
    ------
    ParameterError
        For a bad pose or option.

    Notes
    -----
    The reference ``theta_r`` accelerates at ``A = factor a_max`` for
    ``bang``, decelerates for ``bang`` (then at rest ``A bang^2`` away: 43
    mrad at the data sheet's 0.72 rad/s^2, factor 1.5, 0.2 s), and returns
    the same way; the taught data is eq. (4)'s inverse ``u = theta_r +
    thetad_r / Kp + thetadd_r / (Kp Kv)``.  A joint whose limit is below
    ``A`` falls behind and stays at its limit through each bang, in both
    directions, from rest.
    """
    q0 = v.finite_array("pose", pose)
    if q0.shape != (3,):
        raise ParameterError(f"pose must have shape (3,), got {q0.shape}")
    dt = v.sample_time("sample_time", sample_time)
    if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 1):
        raise ParameterError(f"factor must be a finite number > 1, got {factor!r}")
    nb = max(2, round(v.positive_scalar("bang", bang) / dt))
    nh = max(2, round(v.positive_scalar("hold", hold) / dt))
    npre = max(1, math.ceil(v.positive_scalar("pre_roll", pre_roll) / dt - 1e-9))
    kp, kv = np.asarray(robot.position_gain), np.asarray(robot.velocity_gain)
    amax = np.asarray(robot.max_joint_accel, float)
    rows = [np.repeat(q0[None], npre, axis=0)]
    for j in range(3):
        big = factor * amax[j]
        acc = np.concatenate(
            [np.full(nb, big), np.full(nb, -big), np.zeros(nh)]
            + [np.full(nb, -big), np.full(nb, big), np.zeros(nh)]
        )
        vel = np.concatenate([[0.0], np.cumsum(acc) * dt])[:-1]
        pos = np.concatenate([[0.0], np.cumsum(vel * dt + 0.5 * acc * dt**2)])[:-1]
        block = np.repeat(q0[None], acc.shape[0], axis=0)
        block[:, j] += pos + vel / kp[j] + acc / (kp[j] * kv[j])
        rows.append(block)
    u = np.vstack(rows)
    return np.arange(u.shape[0]) * dt, u
