"""The learning law's acceleration limit: predicted demand of taught data, and data kept within it.

Used by :mod:`mk3s_control.realarm.learning` (its module docstring derives the
prediction and the limiting): the demand ``Kv (Kp (u_d - theta) - thetad)``
of eq. (4) that new taught data would ask of one joint servo, predicted on
the model and corrected by what the last trial measured, and the least
change to the data that keeps it within the limit.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.ndimage
import scipy.signal
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError, PlanningError
from mk3s_control.models import joint_model as jm

__all__ = [
    "AT_LIMIT",
    "FRICTION_SPEED",
    "LIMIT_ROUNDS",
    "DemandPrediction",
    "limit_update",
    "lowpass",
    "second_difference",
    "step_toward_limit",
]

#: Rounds of the sample-by-sample limiting of the demand.
LIMIT_ROUNDS = 40
#: Speed [rad/s] of the regularised friction sign (as mk3s_control.realarm.identify's).
FRICTION_SPEED = 1e-3
#: Measured acceleration, as a share of the limit, at which a joint counts as at its limit.
AT_LIMIT = 0.9


def lowpass(x: ArrayLike, cutoff: float, dt: float) -> np.ndarray:
    """Return the zero-phase Butterworth low-pass of the columns of ``x``, edges held constant.

    Parameters
    ----------
    x : ndarray, shape (n, m)
        Signals, one per column, sampled at ``dt``.
    cutoff : float
        Cut-off of the second-order Butterworth filter [rad/s], ``> 0``.
    dt : float
        Sample time [s], ``> 0``.

    Returns
    -------
    ndarray, shape (n, m)
        ``Q x`` with ``|Q| = |B|^2`` and no phase (``scipy.signal.filtfilt``),
        the ends padded with their first and last values.

    Raises
    ------
    ParameterError
        For a non-positive cut-off or sample time, or ``x`` not 2-D.

    Notes
    -----
    The filter ``Q`` of the learning law (:mod:`mk3s_control.realarm.learning`).
    """
    cutoff = v.positive_scalar("cutoff", cutoff)
    dt = v.positive_scalar("dt", dt)
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[0] < 1:
        raise ParameterError(f"x must have shape (n, m), got {x.shape}")
    b, a = scipy.signal.butter(2, min(cutoff * dt / math.pi, 0.99))
    pad = int(min(max(3 * 2 * math.pi / (cutoff * dt), 12), 20 * x.shape[0]))
    xp = np.concatenate([np.repeat(x[:1], pad, axis=0), x, np.repeat(x[-1:], pad, axis=0)])
    return scipy.signal.filtfilt(b, a, xp, axis=0, padlen=0)[pad:-pad]


def second_difference(x: ArrayLike, dt: float) -> np.ndarray:
    """Return the central second difference of ``x`` [per s^2]; the ends repeat their neighbours'.

    Parameters
    ----------
    x : ndarray, shape (n,)
        A signal sampled at ``dt``, ``n >= 3``.
    dt : float
        Sample time [s], ``> 0``.

    Returns
    -------
    ndarray, shape (n,)
        ``(x[k+1] - 2 x[k] + x[k-1]) / dt^2``.

    Raises
    ------
    ParameterError
        For ``x`` not 1-D with at least 3 samples, or a non-positive ``dt``.
    """
    dt = v.positive_scalar("dt", dt)
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.shape[0] < 3:
        raise ParameterError(f"x must have shape (n,) with n >= 3, got {x.shape}")
    out = np.empty_like(x)
    out[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
    out[0], out[-1] = out[1], out[-2]
    return out


class DemandPrediction:
    """Predicted demand of taught data for one joint: the model's, corrected by the last trial.

    ``demand(u) = z_model(u) + c_f sign(thetad) + c``: the model's demand, the Coulomb
    friction ``c_f`` the drive must overcome, and ``c = (Q(theta_meas -
    theta_model(u_sent)))''``, what the model got wrong about the real servo's
    acceleration in the last trial.  Where the last trial ran at the limit
    (measured acceleration above ``AT_LIMIT`` of it, widened by the servo's
    response time) ``c = 0``: a saturated joint shows its limit, not its
    demand, and the model alone predicts more.  A fitted delay may hold part
    of an actuator lag (:mod:`mk3s_control.realarm.identify`), and a lag lifts the
    demand where the acceleration changes: the prediction is the worst over
    every split of the delay ``d`` into ``d - k`` samples and ``k t_s`` more lag.

    Parameters
    ----------
    u_sent, theta : ndarray, shape (m,)
        The last trial's taught data and measured angle of the joint [rad].
    dt : float
        Sample time [s].
    kp, kv : float
        The model servo's gains [1/s] (eq. 4).
    delay : int
        The model's input delay [samples].
    lag : float
        The model's actuator lag [s].
    cutoff : float
        Cut-off of the learning filter [rad/s] (:func:`lowpass`).
    accel_max : float
        The joint's acceleration limit [rad/s^2].
    friction : float
        The model's Coulomb friction [rad/s^2].

    Notes
    -----
    The demand of eq. (4) on the model of :mod:`mk3s_control.models.joint_model`.
    """

    def __init__(
        self,
        u_sent: np.ndarray,
        theta: np.ndarray,
        dt: float,
        kp: float,
        kv: float,
        delay: int,
        lag: float,
        cutoff: float,
        accel_max: float,
        friction: float,
    ) -> None:
        self.dt, self.kp, self.kv, self.friction = dt, kp, kv, friction
        accel = second_difference(lowpass(theta[:, None], cutoff, dt)[:, 0], dt)
        window = max(3, round(2 * math.pi / (math.sqrt(kp * kv) * dt)))
        at_limit = scipy.ndimage.maximum_filter1d(
            (np.abs(accel) >= AT_LIMIT * accel_max).astype(float), size=window
        )
        self.variants: list[tuple[int, float, np.ndarray]] = []
        for k in range(delay + 1):
            d_k, lag_k = delay - k, lag + k * dt
            model = jm.joint_response(u_sent, dt, kp, kv, delay=d_k, lag=lag_k)
            # filter first, differentiate after: the encoder steps never reach d^2/dt^2 raw
            diff = lowpass((theta - model.theta)[:, None], cutoff, dt)[:, 0]
            correction = second_difference(diff, dt)
            correction[at_limit > 0] = 0.0
            self.variants.append((d_k, lag_k, correction))

    def variant(self, u: np.ndarray, k: int) -> np.ndarray:
        """Return the predicted demand of split ``k`` (delay ``d - k``, lag ``+ k t_s``).

        Parameters
        ----------
        u : ndarray, shape (m,)
            Taught data of the joint [rad].
        k : int
            The split, ``0 <= k <= d``.

        Returns
        -------
        ndarray, shape (m, 2)
            The demand at the start and the end of every sample [rad/s^2].
        """
        d_k, lag_k, correction = self.variants[k]
        r = jm.joint_response(u, self.dt, self.kp, self.kv, delay=d_k, lag=lag_k)
        # the drive also supplies the friction: c sign(thetad) on top of the acceleration
        fric = self.friction * np.tanh(r.thetad / FRICTION_SPEED)
        return np.column_stack([r.demand, r.demand_end]) + (correction + fric)[:, None]

    def __call__(self, u: np.ndarray) -> np.ndarray:
        """Return the worst predicted demand over the splits.

        Parameters
        ----------
        u : ndarray, shape (m,)
            Taught data of the joint [rad].

        Returns
        -------
        ndarray, shape (m, 2)
            At the start and the end of every sample, the demand of the
            split with the largest magnitude [rad/s^2].
        """
        worst = self.variant(u, 0)
        for k in range(1, len(self.variants)):
            z = self.variant(u, k)
            worst = np.where(np.abs(z) > np.abs(worst), z, worst)
        return worst


def limit_update(
    u_new: np.ndarray, demand: DemandPrediction, limit: float, k2: float
) -> tuple[np.ndarray, int, float]:
    """Return ``u_new`` lowered where its predicted demand is too high, with counts.

    The demand at both ends of sample interval ``i`` answers the datum
    applied in it, ``u[i - d]``, with the gain ``Kp Kv`` (eq. 4: ``z = Kv (Kp
    (u - theta) - thetad)``, the state changing little within one sample).
    For each split of the delay in turn (delay ``d``), each offending
    sample's datum is moved by its excess over ``Kp Kv`` toward the limit:
    cyclic projections onto the (convex, affine-bounded) sets of data each
    split allows, at most :data:`LIMIT_ROUNDS` rounds.

    Parameters
    ----------
    u_new : ndarray, shape (m,)
        The unlimited new taught data of one joint [rad].
    demand : DemandPrediction
        The prediction of the joint's demand.
    limit : float
        The demand allowed [rad/s^2], ``> 0``.
    k2 : float
        ``Kp Kv`` of the model [1/s^2], ``> 0``.

    Returns
    -------
    u : ndarray, shape (m,)
        The limited data [rad].
    limited : int
        Samples moved.
    peak : float
        The largest predicted ``|demand|`` of ``u`` [rad/s^2]; above
        ``limit`` when the rounds did not converge.

    Raises
    ------
    ParameterError
        For a non-positive ``limit`` or ``k2``, or ``demand`` not a
        DemandPrediction.

    Notes
    -----
    Eq. (4) and constraint (5).
    """
    limit = v.positive_scalar("limit", limit)
    k2 = v.positive_scalar("k2", k2)
    if not isinstance(demand, DemandPrediction):
        raise ParameterError(f"demand must be a DemandPrediction, got {type(demand).__name__}")
    u = u_new.copy()
    moved = np.zeros(u.shape[0], dtype=bool)
    for _ in range(LIMIT_ROUNDS):
        clean = True
        for k, (d_k, _, _) in enumerate(demand.variants):
            z = demand.variant(u, k)
            over = np.maximum(np.abs(z) - limit, 0.0) * np.sign(z)
            excess = np.where(np.abs(over[:, 0]) >= np.abs(over[:, 1]), over[:, 0], over[:, 1])
            # the interval starting at sample i applies u[i - d]; before the data starts the
            # servo holds u[0], which is where the arm rests and is not moved
            bad = np.flatnonzero(excess != 0.0)
            bad = bad[bad - d_k >= 1]
            if bad.size == 0:
                continue
            clean = False
            np.subtract.at(u, bad - d_k, excess[bad] / k2)
            moved[bad - d_k] = True
        if clean:
            break
    return u, int(moved.sum()), float(np.abs(demand(u)).max())


def step_toward_limit(
    u_sent: np.ndarray, u_new: np.ndarray, demand: DemandPrediction, limit: float, j: int
) -> tuple[np.ndarray, float]:
    """Return the furthest step from ``u_sent`` toward ``u_new`` whose demand is within ``limit``.

    The steps tried are ``u_new - u_sent`` times 1/2, 1/4, ..., 1/1024 and 0
    (the data of the last trial).  When none of them keeps the predicted
    demand within the limit, no data near the last trial's does: refuse.

    Parameters
    ----------
    u_sent : ndarray, shape (m,)
        The last trial's data of the joint [rad].
    u_new : ndarray, shape (m,)
        The proposed data [rad], whose predicted demand exceeds ``limit``.
    demand : DemandPrediction
        The prediction of the joint's demand.
    limit : float
        The demand allowed [rad/s^2], ``> 0``.
    j : int
        The joint's index (0-2), for the message.

    Returns
    -------
    u : ndarray, shape (m,)
        The data sent next [rad].
    peak : float
        Its largest predicted ``|demand|`` [rad/s^2], ``<= limit``.

    Raises
    ------
    ParameterError
        For a non-positive ``limit`` or ``demand`` not a DemandPrediction.
    PlanningError
        When not even ``u_sent`` keeps the predicted demand within ``limit``.

    Notes
    -----
    Constraint (5): the learning never asks the servo for more than its limit.
    """
    limit = v.positive_scalar("limit", limit)
    if not isinstance(demand, DemandPrediction):
        raise ParameterError(f"demand must be a DemandPrediction, got {type(demand).__name__}")
    worst = math.inf
    for alpha in [2.0**-i for i in range(1, 11)] + [0.0]:
        u = u_sent + alpha * (u_new - u_sent)
        peak = float(np.abs(demand(u)).max())
        if peak <= limit:
            return u, peak
        worst = min(worst, peak)
    raise PlanningError(
        f"joint {j + 1}: no taught data near the last trial's keeps the predicted demand within "
        f"{limit:.4g} rad/s^2 (at best {worst:.4g}); the plan leaves the learning no room below "
        "the limit: plan with more (planner.accel_headroom)"
    )
