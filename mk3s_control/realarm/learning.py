"""Iterative learning control: better taught data from run to run of the same path.

Industrial paths are repeated, and the chapter's reference input generator
receives the measured joint angles back (section 2.1, Fig. 1).  After each
trial the taught data is corrected by the tracking error the trial left,
until the arm follows the plan to a small fraction of the tolerance even
though its servos are not the model's.

The update (per joint)
----------------------
With ``u_0`` the plan's taught data (the compensator's, section 3.4),
``Delta_k = u_k - u_0`` the correction sent in trial ``k`` and
``e_k = q - theta_k`` the tracking error it left (plan minus measured;
the plan held at its end while the arm settles)::

    Delta_(k+1) = Q Delta_k + gamma  z^(d + 1/2)  L (Q e_k)
    L e = e + e' / Kp + e'' / (Kp Kv)

* ``L`` is the inverse of the model servo (eq. 4 in its linear region,
  ``G(s) = Kp Kv / (s^2 + Kv s + Kp Kv)``, so ``L = 1/G``), applied with
  central differences to the *filtered* error, so noise and encoder steps
  are never differentiated unfiltered.
* ``z^(d + 1/2)`` sends the correction ``d + 1/2`` samples early: ``d`` the
  (fitted) input delay, one half for the zero-order hold.
* ``Q`` is a zero-phase low-pass (second-order Butterworth run forward and
  backward by ``scipy.signal.filtfilt``: ``|Q| = |B|^2``, no phase).  Its
  cut-off is the fastest of ``(4, 3, 2, 1.5, 1, 0.7, 0.5) sqrt(Kp Kv)``
  (multiples of the model servo's natural frequency, its bandwidth) for
  which the convergence condition below holds with a contraction of at
  most 0.8 (:func:`learning_cutoff`): a plan's tracking errors lie at and
  below the servo's bandwidth, and the robustness to the model's errors is
  what limits how far above it the law may reach.  For the chapter's servo
  (15, 15 1/s at 1 ms) that is ``4 sqrt(Kp Kv) = 60 rad/s``; for an
  underdamped (19.5, 10.5) one 21 rad/s.
* ``gamma = 0.8``, the learning gain.

Since ``Q`` and ``L`` are linear and time invariant, ``Q Delta + gamma L Q
e = Q (Delta + gamma L e)``: the textbook robust form ``u_(k+1) = Q (u_k +
L e_k)``, applied to the correction only, so the compensator's data itself
is never filtered.

Convergence
-----------
Let the real servo be ``G_r`` (gains, delay, lag unknown).  Then ``e_k =
q - G_r (u_0 + Delta_k)`` and ``Delta_(k+1) = Q (1 - gamma L G_r) Delta_k +
gamma Q L (q - G_r u_0)``: the corrections converge (to a bounded limit,
and so do the errors) for every input if ``Q (1 - gamma L G_r)`` is a
contraction, i.e. if at every frequency of the sampled signals::

    rho(w) = |Q(e^(jwT)) (1 - gamma L(e^(jwT)) G_r(e^(jwT)))| < 1        (*)

(Parseval: the error energy then shrinks by at least ``max_w rho(w)``
each trial).  :func:`convergence_factor` evaluates ``max rho`` on a
frequency grid for every corner of the stated uncertainty
(:class:`ModelUncertainty`; issue 10's by default): ``Kp`` and ``Kv`` each
0.7, 1 and 1.3 times the model's, delay errors of ``-2 .. +2`` samples,
actuator lags of 0, 2.5 and 5 ms, with ``G_r`` the ZOH-sampled
``Kp Kv / (tau s^3 + s^2 + Kv s + Kp Kv)`` of ``control.sample_system``.
With the chapter's servo the result is 0.675 at a cut-off of
``2 sqrt(Kp Kv)`` and 0.706 at ``4 sqrt(Kp Kv)`` (``gamma = 0.8``); with
``gamma = 1`` it is 0.76 and 0.99, and above ``6 sqrt(Kp Kv)`` it exceeds 1
(tests hold these).  Below the cut-off ``L G_r`` stays inside the disc
``|1 - gamma L G_r| < 1`` (the phase errors of the gains, the lag and two
samples of delay stay small there); above it ``|Q|`` falls faster than
``|1 - gamma L G_r|`` grows.  Where ``Q ~ 1`` the error is removed
(``e -> (1 - Q) / (gamma Q L) Delta ~ 0``); above the cut-off it is left
as the compensator left it.  After :mod:`mk3s_control.realarm.identify` the model
is within 3 % and the delay exact: ``ModelUncertainty(0.05, 1, 5e-3)``
gives 0.285 at ``4 sqrt(Kp Kv)``.

Noise and quantization enter ``e_k`` once per trial; they pass ``Q``
(about ``sqrt(2 f_c / f_s)`` of their RMS, 14 % at 1 ms) and, by (*), are
not accumulated: the learned data carries no more noise than one trial's
filtered error.

The acceleration limit
----------------------
The learned data must never ask the servo for more than its (fitted)
limit.  The demand of the new data is predicted on the model: the model's
demand ``Kv (Kp (u_d - theta) - thetad)`` at both ends of every sample
(:func:`mk3s_control.models.joint_model.joint_response`, with the model's delay
and actuator lag, since a lag lifts the demand above the acceleration where
the acceleration changes; the worst over every split of the delay into
delay and lag, which a log tells apart poorly), plus the Coulomb friction
the drive supplies,
plus the difference between the measured and the model's acceleration in
the last trial (both low-passed: what the model got wrong about the real
servo), except where that trial ran at the limit (a saturated joint shows
its limit, not its demand).  Where the prediction exceeds
``demand_margin`` (95 %) of the limit, the datum applied in that sample
interval (``u[i - d]``) is lowered by the excess over ``Kp Kv`` (eq. 4:
the demand answers the held datum with that gain) and the whole predicted
again, up to 40 times: the least change, sample by sample, that keeps the
prediction within the margin.  The update is thus limited only where it
would exceed the limit.  Where 40 rounds do not bring the prediction within
the margin, the update is halved, down to none (the last trial's data); if
not even that stays within it, the plan leaves no room and the step is
refused (``PlanningError``): no data that asks for more is ever returned
(:mod:`mk3s_control.realarm.demand_limit`).  The chapter's plan leaves headroom for the
compensator's overshoot, not for the servo's sample-to-sample ripple
``Kp Kv |du|`` of data that tracks it exactly: on the chapter's nominal
servo, data that follows the plan exactly demands up to 0.75 rad/s^2 on
joint 3, above the 0.72 limit, so a few dozen samples stay limited after
convergence and the tracking error is largest there.

The prediction is only as good as the model: with the data sheet's gains
(30 % off) it misses the real demand by up to ~0.1 rad/s^2 and the servo
saturates on a few dozen samples per trial although the errors converge.
Identify the servo from trial 0's log first (gains, delay, lag, friction
of :mod:`mk3s_control.realarm.identify`) and learn on that model.

Settle rows
-----------
The correction at the end of the plan does not end with it: the arm is
still settling, and the data is sent ``d`` samples early.  The new data
keeps the plan's length plus the rows after it where the correction still
differs from its final value by more than 1 % of its peak (and 1e-7 rad),
at most the delay and five time constants of the model servo's slowest
mode (the servo has settled by then, and friction's stick-slip at rest
would otherwise keep every trial's tail "changing"); the servo controller
holds the last row.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
import scipy.ndimage
import scipy.signal
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError
from mk3s_control.params import servo_decay_rate
from mk3s_control.realarm.demand_limit import (
    DemandPrediction,
    limit_update,
    lowpass,
    second_difference,
    step_toward_limit,
)
from mk3s_control.slack import SIM_RTOL, beyond

if TYPE_CHECKING:
    from mk3s_control.params import RobotParams

__all__ = [
    "LearningStep",
    "ModelUncertainty",
    "DATA_SHEET",
    "convergence_factor",
    "learning_cutoff",
    "log_shows_saturation",
    "next_taught_data",
]

#: Learning gain gamma.
LEARNING_GAIN = 0.8
#: Share of the acceleration limit the predicted demand may reach.
DEMAND_MARGIN = 0.95
#: Cut-offs tried by :func:`learning_cutoff`, as multiples of sqrt(Kp Kv).
CUTOFF_FACTORS = (4.0, 3.0, 2.0, 1.5, 1.0, 0.7, 0.5)
#: Largest contraction accepted when choosing the cut-off.
_MAX_CONTRACTION = 0.8
#: A correction within this share of its peak (or _SETTLE_TOL [rad]) of its final value
#: needs no more settle rows.
_SETTLE_SHARE = 0.01
_SETTLE_TOL = 1e-7


@dataclass(frozen=True)
class ModelUncertainty:
    """How far the real servos may be from the learning law's model.

    Parameters
    ----------
    gain : float, default 0.3
        Relative error of each of ``Kp`` and ``Kv``, in [0, 1).
    delay : int, default 2
        Error of the input delay [samples], either way.
    lag : float, default 5e-3
        Largest unmodelled actuator lag [s].

    Notes
    -----
    The default is issue 10's: gains +-30 %, two samples, a few ms.  After
    :mod:`mk3s_control.realarm.identify` the gains are within 3 %, and a smaller
    uncertainty allows a faster filter (:func:`learning_cutoff`).
    """

    gain: float = 0.3
    delay: int = 2
    lag: float = 5e-3

    def __post_init__(self) -> None:
        if not (0.0 <= float(self.gain) < 1.0):
            raise ParameterError(f"gain uncertainty must be in [0, 1), got {self.gain!r}")
        if isinstance(self.delay, bool) or int(self.delay) != self.delay or self.delay < 0:
            raise ParameterError(
                f"delay uncertainty must be whole samples >= 0, got {self.delay!r}"
            )
        if not (np.isfinite(self.lag) and self.lag >= 0):
            raise ParameterError(f"lag uncertainty must be finite and >= 0 s, got {self.lag!r}")


#: Issue 10's uncertainty: the data sheet's servo against the real one.
DATA_SHEET = ModelUncertainty()


@dataclass(frozen=True, eq=False)
class LearningStep:
    """The next trial's taught data and how it was obtained.

    Attributes
    ----------
    u : ndarray, shape (m, 3)
        Taught data [rad] for the next trial: the plan's samples, then
        ``settle_rows`` more.
    settle_rows : int
        Rows after the plan's end.
    limited_samples : ndarray of int, shape (3,)
        Samples per joint whose data the acceleration limit lowered.
    predicted_demand : ndarray, shape (3,)
        Predicted peak demand of ``u`` per joint [rad/s^2].
    cutoff : ndarray, shape (3,)
        Cut-off of ``Q`` per joint [rad/s].
    """

    u: np.ndarray
    settle_rows: int
    limited_samples: np.ndarray
    predicted_demand: np.ndarray
    cutoff: np.ndarray


# ------------------------------------------------------------------------ the filters
def _inverse(e, dt, kp, kv, delay):
    """``z^(d + 1/2) L e``: the model inverse of eq. (4), sent ``d + 1/2`` samples early."""
    de = np.gradient(e, dt)
    dde = second_difference(e, dt)
    le = e + de / kp + dde / (kp * kv)
    ahead = np.concatenate([le[delay:], np.repeat(le[-1:], delay + 1)])
    return 0.5 * (ahead[:-1] + ahead[1:])


def _l_of_z(z, dt, kp, kv, delay):
    return (
        z**delay
        * (1 + z)
        / 2
        * (1 + (z - 1 / z) / (2 * dt * kp) + (z - 2 + 1 / z) / (dt**2 * kp * kv))
    )


@lru_cache(maxsize=128)
def convergence_factor(
    kp: float,
    kv: float,
    dt: float,
    *,
    delay: int = 0,
    gain: float = LEARNING_GAIN,
    cutoff: float | None = None,
    uncertainty: ModelUncertainty = DATA_SHEET,
) -> float:
    """Worst contraction ``max rho(w)`` of condition (*) over the stated uncertainty.

    Parameters
    ----------
    kp, kv : float
        The model servo's gains [1/s].
    dt : float
        Sample time [s].
    delay : int, keyword-only, default 0
        The model's input delay [samples].
    gain : float, keyword-only, default 0.8
        Learning gain ``gamma``.
    cutoff : float, keyword-only, optional
        Cut-off of ``Q`` [rad/s]; default :func:`learning_cutoff`'s.
    uncertainty : ModelUncertainty, keyword-only, default DATA_SHEET
        The real servos covered.

    Returns
    -------
    float
        ``max |Q (1 - gamma L G_r)|`` over 800 frequencies up to Nyquist and
        every real servo with ``Kp, Kv`` in ``{1 - g, 1, 1 + g}`` times the
        model's (``g = uncertainty.gain``), delay ``delay - uncertainty.delay
        .. delay + uncertainty.delay`` (``>= 0``) and lag 0, half of and
        ``uncertainty.lag``.  Below 1: the learning converges for all of them.

    Notes
    -----
    Condition (*) of the module docstring; ``G_r`` is
    ``control.sample_system`` of the lagged eq. (4) servo.
    """
    kp, kv = v.positive_scalar("kp", kp), v.positive_scalar("kv", kv)
    dt = v.sample_time("dt", dt)
    if cutoff is None:
        cutoff = learning_cutoff(kp, kv, dt, delay=delay, gain=gain, uncertainty=uncertainty)
    w, worst = _worst_residual(kp, kv, dt, delay, gain, uncertainty)
    b, a = scipy.signal.butter(2, min(cutoff * dt / math.pi, 0.99))
    q = np.abs(scipy.signal.freqz(b, a, worN=w * dt)[1]) ** 2
    return float(np.max(q * worst))


@lru_cache(maxsize=128)
def _worst_residual(kp, kv, dt, delay, gain, uncertainty):
    """``(w, max over the uncertainty of |1 - gamma L G_r|)`` on 800 frequencies [rad/s]."""
    import control

    w = np.geomspace(1e-2, 0.999 * math.pi / dt, 800)
    z = np.exp(1j * w * dt)
    lz = _l_of_z(z, dt, kp, kv, delay)
    worst = np.zeros_like(w)
    g = float(uncertainty.gain)
    factors = (1 - g, 1.0, 1 + g)
    lags = (0.0, uncertainty.lag / 2, uncertainty.lag)
    for fp, fv, tau in itertools.product(factors, factors, lags):
        k2 = kp * fp * kv * fv
        den = [tau, 1.0, kv * fv, k2] if tau > 0 else [1.0, kv * fv, k2]
        gz = control.sample_system(control.tf([k2], den), dt, method="zoh")(z)
        for dd in range(-uncertainty.delay, uncertainty.delay + 1):
            if delay + dd >= 0:
                worst = np.maximum(worst, np.abs(1 - gain * lz * gz * z ** (-(delay + dd))))
    return w, worst


@lru_cache(maxsize=128)
def learning_cutoff(
    kp: float,
    kv: float,
    dt: float,
    *,
    delay: int = 0,
    gain: float = LEARNING_GAIN,
    uncertainty: ModelUncertainty = DATA_SHEET,
) -> float:
    """Cut-off of ``Q`` [rad/s]: the fastest for which (*) holds with margin.

    Parameters
    ----------
    kp, kv : float
        The model servo's gains [1/s].
    dt : float
        Sample time [s].
    delay : int, keyword-only, default 0
        The model's input delay [samples].
    gain : float, keyword-only, default 0.8
        Learning gain ``gamma``.
    uncertainty : ModelUncertainty, keyword-only, default DATA_SHEET
        The real servos covered.

    Returns
    -------
    float
        The largest of ``(4, 3, 2, 1.5, 1, 0.7, 0.5) sqrt(Kp Kv)`` whose
        :func:`convergence_factor` is at most 0.8.

    Raises
    ------
    ParameterError
        When none is (the stated uncertainty is too large for this servo).

    Notes
    -----
    Condition (*) of the module docstring.
    """
    wn = math.sqrt(kp * kv)
    for factor in CUTOFF_FACTORS:
        cut = factor * wn
        rho = convergence_factor(
            kp, kv, dt, delay=delay, gain=gain, cutoff=cut, uncertainty=uncertainty
        )
        if rho <= _MAX_CONTRACTION:
            return cut
    raise ParameterError(
        f"no learning filter converges for Kp={kp:g}, Kv={kv:g} 1/s at dt={dt:g} s under "
        f"+-{uncertainty.gain:.0%} gains, +-{uncertainty.delay} samples and "
        f"{uncertainty.lag:g} s lag"
    )


# ------------------------------------------------------------------------ the update
def _joint_columns(name: str, value: ArrayLike, n: int | None = None) -> np.ndarray:
    arr = v.finite_array(name, value)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 2:
        raise ParameterError(f"{name} must have shape (n, 3) with n >= 2, got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ParameterError(f"{name} must have {n} rows (as u), got {arr.shape[0]}")
    return arr


def _held(arr, n):
    """``arr`` extended to ``n`` rows by holding its last row (or cut to ``n``)."""
    if arr.shape[0] >= n:
        return arr[:n]
    return np.vstack([arr, np.repeat(arr[-1:], n - arr.shape[0], axis=0)])


def _delays(value):
    arr = np.full(3, value, dtype=object) if np.ndim(value) == 0 else np.asarray(value, object)
    if arr.shape != (3,) or any(
        isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 0 for d in arr
    ):
        raise ParameterError(f"input_delay must be whole samples >= 0 per joint, got {value!r}")
    return [int(d) for d in arr]


def _settle_cap(robot, delays, dt):
    """Most settle rows [samples]: the delay and 5 time constants of the slowest servo mode."""
    cap = 0
    for j in range(3):
        kp, kv = robot.position_gain[j], robot.velocity_gain[j]
        sigma = servo_decay_rate(kp, kv)
        cap = max(cap, delays[j] + math.ceil(5.0 / (sigma * dt)))
    return cap


def _lags(value, name="actuator_lag"):
    """Per-joint non-negative values (a scalar broadcast)."""
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (3,))
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be 3 finite values >= 0, got {value!r}") from None
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ParameterError(f"{name} must be 3 finite values >= 0, got {value!r}")
    return [float(x) for x in arr]


def next_taught_data(
    q: ArrayLike,
    base: ArrayLike,
    u_sent: ArrayLike,
    theta: ArrayLike,
    dt: float,
    robot: RobotParams,
    *,
    input_delay: int | Sequence[int] = 0,
    actuator_lag: float | Sequence[float] = 0.0,
    coulomb_friction: float | Sequence[float] = 0.0,
    gain: float = LEARNING_GAIN,
    demand_margin: float = DEMAND_MARGIN,
    uncertainty: ModelUncertainty = DATA_SHEET,
) -> LearningStep:
    """Compute the next trial's taught data from the last trial's log (one learning step).

    Parameters
    ----------
    q : array_like, shape (n, 3)
        The planned joint trajectory [rad].
    base : array_like, shape (n_b, 3)
        The plan's own taught data (the compensator's, trial 0) [rad],
        ``n_b <= m``; held at its last row after its end.
    u_sent : array_like, shape (m, 3)
        The taught data sent in the last trial, ``m >= n`` (the log may run
        past the plan) [rad].
    theta : array_like, shape (m, 3)
        The angles measured in the last trial [rad].
    dt : float
        Sample time [s].
    robot : RobotParams
        The servo model: gains ``Kp, Kv`` and the limits (fitted, or the
        data sheet's).
    input_delay : int or sequence of 3 int, keyword-only, default 0
        The model's input delay [samples].
    actuator_lag : float or sequence of 3 float, keyword-only, default 0.0
        The model's actuator lag [s] (identified as a nuisance by
        :mod:`mk3s_control.realarm.identify`): used to predict the demand, which a
        lag lifts above the acceleration where the acceleration changes.
    coulomb_friction : float or sequence of 3 float, keyword-only, default 0.0
        The model's Coulomb friction [rad/s^2] (identified as a nuisance):
        the drive supplies it on top of the acceleration, so it adds to the
        predicted demand.
    gain : float, keyword-only, default 0.8
        Learning gain ``gamma``, in (0, 1].
    demand_margin : float, keyword-only, default 0.95
        Share of the limit the predicted demand may reach, in (0, 1].
    uncertainty : ModelUncertainty, keyword-only, default DATA_SHEET
        How far the real servos may be from ``robot``: sets the filter's
        cut-off (:func:`learning_cutoff`).

    Returns
    -------
    LearningStep

    Raises
    ------
    ParameterError
        For bad shapes or values; when no filter meets the convergence
        condition for the model (:func:`learning_cutoff`).
    PlanningError
        When no data near the last trial's keeps the predicted demand
        within ``demand_margin`` of the limit (the plan leaves no room):
        the data returned never asks for more than that.

    Notes
    -----
    The update, the convergence proof and the limit check are in the module
    docstring.  Eq. (4) is the model; its acceleration limit is constraint
    (5).
    """
    from mk3s_control.params import RobotParams

    if not isinstance(robot, RobotParams):
        raise ParameterError(f"robot must be a RobotParams, got {type(robot).__name__}")
    u_sent = _joint_columns("u_sent", u_sent)
    m = u_sent.shape[0]
    theta = _joint_columns("theta", theta, m)
    q = _joint_columns("q", q)
    base = _joint_columns("base", base)
    if q.shape[0] > m or base.shape[0] > m:
        raise ParameterError(f"the log ({m} rows) must cover the plan and its taught data")
    dt = v.sample_time("dt", dt)
    gain = v.positive_scalar("gain", gain)
    margin = v.positive_scalar("demand_margin", demand_margin)
    if gain > 1 or margin > 1:
        raise ParameterError(f"gain and demand_margin must be in (0, 1], got {gain}, {margin}")
    delays = _delays(input_delay)
    lags = _lags(actuator_lag, "actuator_lag")
    frictions = _lags(coulomb_friction, "coulomb_friction")
    ref, b0 = _held(q, m), _held(base, m)
    delta = u_sent - b0
    err = ref - theta
    new = np.empty_like(delta)
    limited, peak, cutoffs = np.zeros(3, dtype=int), np.zeros(3), np.zeros(3)
    for j in range(3):
        kp, kv = robot.position_gain[j], robot.velocity_gain[j]
        wc = learning_cutoff(kp, kv, dt, delay=delays[j], gain=gain, uncertainty=uncertainty)
        cutoffs[j] = wc
        filt = lowpass(np.column_stack([delta[:, j], err[:, j]]), wc, dt)
        step = filt[:, 0] + gain * _inverse(filt[:, 1], dt, kp, kv, delays[j]) - delta[:, j]
        step[0] = -delta[0, j]  # the first datum is where the arm rests: kept as planned
        amax = robot.max_joint_accel[j]
        demand = DemandPrediction(
            u_sent[:, j], theta[:, j], dt, kp, kv, delays[j], lags[j], wc, amax, frictions[j]
        )
        limit = margin * robot.max_joint_accel[j]
        u_j, limited[j], peak[j] = limit_update(u_sent[:, j] + step, demand, limit, kp * kv)
        if peak[j] > limit * (1 + 1e-9):  # the projections did not converge
            u_j, peak[j] = step_toward_limit(u_sent[:, j], u_j, demand, limit, j)
        new[:, j] = u_j - b0[:, j]
    tol = np.maximum(_SETTLE_TOL, _SETTLE_SHARE * np.abs(new).max(axis=0))
    changing = np.flatnonzero(np.any(np.abs(new - new[-1]) > tol, axis=1))
    rows = max(0, int(changing[-1]) + 1 - q.shape[0]) if changing.size else 0
    rows = min(rows, _settle_cap(robot, delays, dt))
    n_out = min(q.shape[0] + rows, m)
    return LearningStep(
        u=b0[:n_out] + new[:n_out],
        settle_rows=n_out - q.shape[0],
        limited_samples=limited,
        predicted_demand=peak,
        cutoff=cutoffs,
    )


# ------------------------------------------------------------------------ saturation
def log_shows_saturation(
    u_sent: ArrayLike,
    theta: ArrayLike,
    dt: float,
    robot: RobotParams,
    *,
    input_delay: int | Sequence[int] = 0,
    actuator_lag: float | Sequence[float] = 0.0,
    coulomb_friction: float | Sequence[float] = 0.0,
) -> np.ndarray:
    """Whether a log shows each joint saturating.

    Parameters
    ----------
    u_sent : array_like, shape (m, 3)
        Taught data sent [rad].
    theta : array_like, shape (m, 3)
        Measured angles [rad].
    dt : float
        Sample time [s].
    robot : RobotParams
        The servo model (gains, limits).
    input_delay : int or sequence of 3 int, keyword-only, default 0
        The model's input delay [samples].
    actuator_lag : float or sequence of 3 float, keyword-only, default 0.0
        The model's actuator lag [s].
    coulomb_friction : float or sequence of 3 float, keyword-only, default 0.0
        The model's Coulomb friction [rad/s^2].

    Returns
    -------
    ndarray of bool, shape (3,)
        True where the demand, estimated as in the learning law's limit check
        (the model's demand of ``u_sent`` at both ends of every sample,
        corrected by the measured minus the model's acceleration, both
        low-passed), exceeds the joint's limit.

    Notes
    -----
    A saturated joint accelerates at its limit while the model's would
    not: the measured acceleration then holds the estimate at the limit and
    the sample-to-sample ripple of the held data lifts it above.  Brief
    saturations within a sample leave no trace in sampled angles; a
    simulated trial should use its own flags.  Eq. (4), constraint (5).
    """
    u_sent = _joint_columns("u_sent", u_sent)
    theta = _joint_columns("theta", theta, u_sent.shape[0])
    dt = v.sample_time("dt", dt)
    delays = _delays(input_delay)
    lags = _lags(actuator_lag, "actuator_lag")
    frictions = _lags(coulomb_friction, "coulomb_friction")
    out = np.zeros(3, dtype=bool)
    for j in range(3):
        kp, kv = robot.position_gain[j], robot.velocity_gain[j]
        wc = learning_cutoff(kp, kv, dt, delay=delays[j])
        amax = robot.max_joint_accel[j]
        demand = DemandPrediction(
            u_sent[:, j], theta[:, j], dt, kp, kv, delays[j], lags[j], wc, amax, frictions[j]
        )
        out[j] = bool(np.any(beyond(np.abs(demand(u_sent[:, j])), amax, SIM_RTOL)))
    return out
