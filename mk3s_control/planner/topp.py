"""Time-optimal speed along a piece of path: discrete TOPP-RA in closed form.

The middle pieces of the lines and the arcs are planned in Cartesian space
(section 3.2, eq. 15) and mapped to joint space by inverse kinematics, so
along a piece of Cartesian arc length ``s`` the joint accelerations are

    ``qdd = q'(s) sddot + q''(s) sdot^2``

(eq. 1, 2 differentiated twice).  This module finds the fastest speed
profile ``sdot(s)`` along such a piece under constraint (5) (joint
accelerations, :class:`~mk3s_control.planner.limits.AccelLimits`) and (6)
(a cap on ``sdot``), between given end speeds: reachability analysis
(TOPP-RA, Pham & Pham 2018) on a grid ``s_0 < ... < s_N``, solved in closed
form because every constraint is affine.

Discretisation
--------------
State ``x_i = sdot^2(s_i)``, control ``u_i = sddot`` constant on
``[s_i, s_i+1]`` of length ``D_i``, so ``x_i+1 = x_i + 2 D_i u_i`` and
``sdot^2`` is linear in ``s`` inside an interval.  Each interval imposes the
limit ``a_j`` at both of its ends (toppra's "interpolation" scheme):
``|q'_j(s_i) u + q''_j(s_i) x_i| <= a_j`` and
``|q'_j(s_i+1) u + q''_j(s_i+1) x_i+1| <= a_j`` with ``x_i+1`` substituted.
Each of these six constraints reads ``u in [beta_k x - w_k, beta_k x + w_k]``
(:func:`interval_constraints`), so

* an interval is feasible at ``x`` if ``x <= (w_k + w_l) / (beta_k - beta_l)``
  for every pair with ``beta_k > beta_l``;
* the backward pass (:func:`backward_pass`) gives the largest controllable
  ``x``: ``K_i = min(cap_i, min_k (K_i+1 + 2 D w_k) / (1 + 2 D beta_k))``;
* the forward pass (:func:`forward_pass`) takes the largest admissible
  ``u`` that stays controllable.

Where the profile rides its cap the passes jump ahead without a loop (the
cap is self-consistent there), so only the acceleration and deceleration
stretches cost a Python loop.

Between grid points
-------------------
``sdot^2`` is linear in ``s`` between grid points, so its maximum over an
interval is at an end, where the cap is imposed: (6) holds everywhere.
Inside an interval the joint acceleration departs from the chord between
its two ends by a "bulge", measured at the midpoint; :func:`plan_profile`
plans a second time with each interval's limit lowered by twice its bulge,
so that (5) holds between grid points too (checked between samples by
:func:`~mk3s_control.optimal.plan_violations`).  A speed-dependent limit is
evaluated at the speeds of a first pass at the static limits, which bound
the final profile's speeds from above (a lower limit only slows it down).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from mk3s_control.exceptions import ParameterError, PlanningError
from mk3s_control.planner.limits import AccelLimits

if TYPE_CHECKING:
    from mk3s_control.planner.geometry import ArcPiece, Motion, StraightPiece

__all__ = [
    "SpeedProfile",
    "interval_constraints",
    "backward_pass",
    "forward_pass",
    "interval_limits",
    "plan_profile",
    "solve_profile",
    "end_constraints",
    "end_limits",
    "grid",
]

#: |q'_j| below this counts as zero: the constraint bounds ``x`` alone [rad/m].
_TINY = 1e-12
#: Relative margin on the limits, for rounding.
MARGIN = 1e-7
#: An interval's limit is never lowered below this share of its static value.
_FLOOR = 1e-3


def grid(length: float, spacing: float, minimum: int = 8) -> np.ndarray:
    """Uniform grid on ``[0, length]`` with at most ``spacing`` between points.

    Parameters
    ----------
    length : float
        Length of the piece [m], > 0.
    spacing : float
        Largest grid spacing [m], > 0.
    minimum : int, default 8
        Fewest intervals.

    Returns
    -------
    ndarray, shape (N + 1,)
        ``s_0 = 0 < ... < s_N = length`` [m].
    """
    n = max(minimum, math.ceil(length / spacing))
    return np.linspace(0.0, length, n + 1)


def interval_constraints(
    qp: np.ndarray, qpp: np.ndarray, ds: np.ndarray, limit: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the six affine constraints of every interval and its feasibility cap.

    Parameters
    ----------
    qp, qpp : ndarray, shape (N + 1, 3)
        ``q'(s_i)`` [rad/m] and ``q''(s_i)`` [rad/m^2] at the grid points.
    ds : ndarray, shape (N,)
        Interval lengths ``D_i`` [m].
    limit : ndarray, shape (N, 3)
        Acceleration limit of each joint on each interval [rad/s^2], > 0.

    Returns
    -------
    beta : ndarray, shape (N, 6)
        Slopes [1/m]: constraint ``k`` of interval ``i`` is
        ``beta x - w <= u <= beta x + w``.
    w : ndarray, shape (N, 6)
        Half widths [m/s^2] (``inf`` where the constraint bounds ``x`` alone).
    xcap : ndarray, shape (N,)
        Largest ``x = sdot^2`` [m^2/s^2] at which interval ``i`` admits some ``u``.

    Notes
    -----
    Constraints 0-2 are the joints at ``s_i``, 3-5 at ``s_i+1`` with
    ``x_i+1 = x_i + 2 D_i u`` substituted: coefficient of ``u``
    ``c = q'(s_i+1) + 2 D q''(s_i+1)``, of ``x`` ``d = q''(s_i+1)``.
    :func:`end_constraints` with both ends taken from the grid points.
    """
    return end_constraints(qp[:-1], qpp[:-1], qp[1:], qpp[1:], ds, limit)


def end_constraints(
    qp0: np.ndarray,
    qpp0: np.ndarray,
    qp1: np.ndarray,
    qpp1: np.ndarray,
    ds: np.ndarray,
    limit: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return :func:`interval_constraints` with each interval's ends given apart.

    Where pieces of path meet, ``q''`` jumps (a line meets an arc): each
    interval then takes the values of its own piece at both of its ends.

    Parameters
    ----------
    qp0, qpp0 : ndarray, shape (N, 3)
        ``q'`` [rad/m] and ``q''`` [rad/m^2] at the start of each interval.
    qp1, qpp1 : ndarray, shape (N, 3)
        The same at the end of each interval.
    ds : ndarray, shape (N,)
        Interval lengths ``D_i`` [m].
    limit : ndarray, shape (N, 3)
        Acceleration limit of each joint on each interval [rad/s^2], > 0.

    Returns
    -------
    beta, w, xcap : ndarray
        As :func:`interval_constraints`, shapes (N, 6), (N, 6), (N,).

    Notes
    -----
    TOPP-RA's interpolation scheme on a grid whose intervals need not
    share their end values (see the module docstring).
    """
    c = np.concatenate([qp0, qp1 + 2.0 * ds[:, None] * qpp1], axis=1)
    d = np.concatenate([qpp0, qpp1], axis=1)
    aa = np.concatenate([limit, limit], axis=1)
    tiny = np.abs(c) < _TINY
    # np.where computes both branches: a subnormal c (or d, or db) overflows the branch that
    # is then discarded, or gives inf where a constraint does not bound the speed at all
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        beta = np.where(tiny, 0.0, -d / c)
        w = np.where(tiny, np.inf, aa / np.abs(c))
        xcap = np.where(tiny & (np.abs(d) > 0), aa / np.abs(d), np.inf).min(axis=1)
        db = beta[:, :, None] - beta[:, None, :]
        ws = w[:, :, None] + w[:, None, :]
        pair = np.where(db > 0, ws / db, np.inf)
    return beta, w, np.minimum(xcap, pair.reshape(pair.shape[0], -1).min(axis=1))


def _backward_terms(beta, w, ds):
    """``(p, r)`` of ``K_i <= p K_i+1 + r`` per constraint, and the caps from ``x_i+1 >= 0``."""
    den = 1.0 + 2.0 * ds[:, None] * beta
    two_dw = 2.0 * ds[:, None] * w
    with np.errstate(divide="ignore", invalid="ignore"):
        pos = den > 0
        p = np.where(pos, 1.0 / np.where(pos, den, 1.0), 0.0)
        r = np.where(pos, two_dw * p, np.inf)
        # den <= 0: reaching x_i+1 >= 0 with u <= beta x + w needs x (-den) <= 2 D w
        neg_cap = np.where(den < 0, two_dw / np.where(den < 0, -den, 1.0), np.inf).min(axis=1)
    r = np.where(np.isnan(r), np.inf, r)
    return p, r, neg_cap


def backward_pass(
    beta: np.ndarray,
    w: np.ndarray,
    xcap: np.ndarray,
    ds: np.ndarray,
    cap: np.ndarray,
    x_end: float,
) -> np.ndarray:
    """Largest controllable ``x = sdot^2`` at each grid point, from the end backwards.

    Parameters
    ----------
    beta, w, xcap : ndarray
        From :func:`interval_constraints`, shapes (N, 6), (N, 6), (N,).
    ds : ndarray, shape (N,)
        Interval lengths [m].
    cap : ndarray, shape (N + 1,)
        Upper bound on ``x`` at each grid point (constraint 6) [m^2/s^2].
    x_end : float
        Required ``x`` at ``s_N`` (at most): the end speed squared [m^2/s^2].

    Returns
    -------
    ndarray, shape (N + 1,)
        ``K_i``: from ``x_i <= K_i`` the end is reachable with ``x_N <= x_end``
        under every constraint.
    """
    n = ds.size
    p, r, neg_cap = _backward_terms(beta, w, ds)
    top = np.minimum(np.minimum(xcap, neg_cap), cap[:-1])
    k = np.empty(n + 1)
    k[:-1] = top
    k[n] = min(float(x_end), float(cap[-1]))
    # where K_i+1 sits at its cap and that alone lets K_i sit at its cap, no loop is needed
    nxt = np.append(top[1:], k[n])
    free = np.min(p * nxt[:, None] + r, axis=1) >= top
    idx = np.arange(n)
    last_bound = np.maximum.accumulate(np.where(~free, idx, -1)).tolist()
    # K_i+1 lies in [0, nxt_i]: on it the least of the six constraints is mostly the least of
    # two (the least at each end, _envelope), and the loop takes those two
    two, p0, r0, p1, r1, rows = _envelope(p, r, nxt)
    tl, free_l = top.tolist(), free.tolist()
    kk, on_cap, i = float(k[n]), bool(k[n] == nxt[-1]), n - 1
    while i >= 0:
        if on_cap and free_l[i]:
            i = last_bound[i]
            if i < 0:
                break
            kk = float(k[i + 1])
        m = tl[i]
        if two[i]:
            val = p0[i] * kk + r0[i]
            if val < m:
                m = val
            val = p1[i] * kk + r1[i]
            if val < m:
                m = val
        else:
            pi, ri = rows[i]
            for j in range(6):
                val = pi[j] * kk + ri[j]
                if val < m:
                    m = val
        on_cap = m >= tl[i]
        kk = m
        k[i] = kk
        i -= 1
    return k


def _envelope(slope, offset, hi):
    """Two of the six lines ``slope z + offset`` whose minimum is all six's on ``[0, hi]``.

    The minimum of affine functions is concave: with ``L0`` the least at 0
    and ``L1`` the least at ``hi``, another line is below ``min(L0, L1)``
    somewhere in ``[0, hi]`` only if it is below it at their crossing.
    Returns ``(two, a0, b0, a1, b1, rows)``: per interval whether the two
    lines suffice, their coefficients (lists), and the full rows of the
    other intervals (a dict by index).
    """
    n = slope.shape[0]
    at = np.arange(n)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        j0 = np.argmin(offset, axis=1)
        j1 = np.argmin(slope * hi[:, None] + offset, axis=1)
        a0, b0, a1, b1 = slope[at, j0], offset[at, j0], slope[at, j1], offset[at, j1]
        cross = np.clip(np.nan_to_num((b1 - b0) / (a0 - a1), nan=0.0), 0.0, hi)
        env = np.minimum(a0 * cross + b0, a1 * cross + b1)
        below = np.any(slope * cross[:, None] + offset < env[:, None], axis=1)
    two = ~below & np.isfinite(hi)
    others = np.flatnonzero(~two)
    pairs = zip(slope[others].tolist(), offset[others].tolist(), strict=True)
    rows = dict(zip(others.tolist(), pairs, strict=True))
    return two.tolist(), a0.tolist(), b0.tolist(), a1.tolist(), b1.tolist(), rows


def forward_pass(
    beta: np.ndarray, w: np.ndarray, ds: np.ndarray, k: np.ndarray, x0: float
) -> tuple[np.ndarray, np.ndarray]:
    """Fastest admissible profile from ``x0``: the largest ``u`` that stays controllable.

    Parameters
    ----------
    beta, w : ndarray, shape (N, 6)
        From :func:`interval_constraints`.
    ds : ndarray, shape (N,)
        Interval lengths [m].
    k : ndarray, shape (N + 1,)
        The controllable caps of :func:`backward_pass`.
    x0 : float
        ``sdot^2`` at ``s_0`` [m^2/s^2]; values above ``k[0]`` are lowered to it.

    Returns
    -------
    x : ndarray, shape (N + 1,)
        ``sdot^2`` at the grid points [m^2/s^2].
    u : ndarray, shape (N,)
        ``sddot`` on each interval [m/s^2].
    """
    n = ds.size
    two_d = 2.0 * ds
    # on the cap, the cap's own step is admissible where the largest u reaches k[i+1]
    with np.errstate(invalid="ignore"):
        reach = k[:-1] + two_d * np.min(beta * k[:-1, None] + w, axis=1)
    stay = reach >= k[1:]
    idx = np.arange(n)
    next_bound = np.minimum.accumulate(np.where(~stay, idx, n)[::-1])[::-1].tolist()
    x = np.empty(n + 1)
    u = np.empty(n)
    # x_i lies in [0, k_i]: the least of two lines on it, mostly (backward_pass)
    two, b0, w0, b1, w1, rows = _envelope(beta, w, k[:-1])
    dl, kl, stay_l = two_d.tolist(), k.tolist(), stay.tolist()
    xi = min(float(x0), kl[0])
    x[0] = xi
    on_cap, i = xi >= kl[0], 0
    while i < n:
        if on_cap and stay_l[i]:
            j = next_bound[i]
            x[i + 1 : j + 1] = k[i + 1 : j + 1]
            u[i:j] = (k[i + 1 : j + 1] - k[i:j]) / two_d[i:j]
            if j >= n:
                break
            i, xi = j, kl[j]
        d2 = dl[i]
        ui = (kl[i + 1] - xi) / d2
        on_cap = True
        if two[i]:
            val = b0[i] * xi + w0[i]
            if val < ui:
                ui, on_cap = val, False
            val = b1[i] * xi + w1[i]
            if val < ui:
                ui, on_cap = val, False
        else:
            bi, wi = rows[i]
            for jj in range(6):
                val = bi[jj] * xi + wi[jj]
                if val < ui:
                    ui, on_cap = val, False
        if on_cap:
            xn = kl[i + 1]
        else:
            xn = xi + d2 * ui
            if xn < 0.0:
                xn, ui = 0.0, -xi / d2
        u[i] = ui
        x[i + 1] = xi = xn
        i += 1
    return x, u


def interval_limits(
    limits: AccelLimits,
    qp: np.ndarray,
    x_hat: np.ndarray | None,
    reserve: np.ndarray | None = None,
) -> np.ndarray:
    """Each interval's acceleration limit, for joint speeds at most those of ``x_hat``.

    Parameters
    ----------
    limits : AccelLimits
        The (possibly speed-dependent) limits.
    qp : ndarray, shape (N + 1, 3)
        ``q'(s_i)`` [rad/m].
    x_hat : ndarray, shape (N + 1,) or None
        An upper bound on the final ``sdot^2`` [m^2/s^2]; ignored (may be
        None) for a limit that does not depend on speed.
    reserve : ndarray, shape (N, 3), optional
        Acceleration kept free on each interval [rad/s^2] (the junction
        blends of the middle pieces).

    Returns
    -------
    ndarray, shape (N, 3)
        ``min`` over the interval's two ends of the derated limit at the joint
        speeds ``|q'_j| sqrt(x_hat)``, less ``reserve``, times ``1 - MARGIN``
        [rad/s^2].

    Raises
    ------
    ParameterError
        If ``x_hat`` is None for limits that depend on speed.
    """
    return end_limits(limits, qp[:-1], qp[1:], x_hat, reserve)


def end_limits(
    limits: AccelLimits,
    qp0: np.ndarray,
    qp1: np.ndarray,
    x_hat: np.ndarray | None,
    reserve: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`interval_limits` with each interval's ends given apart (:func:`end_constraints`).

    Parameters
    ----------
    limits : AccelLimits
        The (possibly speed-dependent) limits.
    qp0, qp1 : ndarray, shape (N, 3)
        ``q'`` at the start and at the end of each interval [rad/m].
    x_hat : ndarray, shape (N + 1,) or None
        An upper bound on the final ``sdot^2`` at the grid points
        [m^2/s^2]; may be None for a limit that does not depend on speed.
    reserve : ndarray, shape (N, 3), optional
        Acceleration kept free on each interval [rad/s^2].

    Returns
    -------
    ndarray, shape (N, 3)
        As :func:`interval_limits` [rad/s^2].

    Raises
    ------
    ParameterError
        If ``x_hat`` is None for limits that depend on speed.
    """
    n = qp0.shape[0]
    if limits.constant:
        lim = np.broadcast_to(limits.static, (n, 3)).copy()
    else:
        if x_hat is None:
            raise ParameterError("x_hat is needed for limits derated with speed")
        root = np.sqrt(np.maximum(x_hat, 0.0))
        speed = np.maximum(np.abs(qp0) * root[:-1, None], np.abs(qp1) * root[1:, None])
        lim = limits.at(speed)
    if reserve is not None:
        lim = lim - reserve
    return np.maximum(lim, _FLOOR * limits.static) * (1.0 - MARGIN)


def _solve_ends(ends, ds, lim, cap, x0, x_end):
    qp0, qpp0, qp1, qpp1 = ends
    beta, w, xcap = end_constraints(qp0, qpp0, qp1, qpp1, ds, lim)
    k = backward_pass(beta, w, xcap, ds, cap, x_end)
    x, u = forward_pass(beta, w, ds, k, x0)
    return x, u, k


def solve_profile(
    ends: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    mids: tuple[np.ndarray, np.ndarray],
    ds: np.ndarray,
    limits: AccelLimits,
    cap: np.ndarray,
    x0: float,
    x_end: float,
    reserve: np.ndarray | None = None,
    on_pass: Callable[[int, int], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run the passes of :func:`plan_profile` on a grid given by its intervals' end values.

    Parameters
    ----------
    ends : tuple of 4 ndarray, each shape (N, 3)
        ``(q'_0, q''_0, q'_1, q''_1)``: the joint path's first and second
        derivatives in arc length at the start and at the end of each
        interval [rad/m, rad/m^2] (:func:`end_constraints`).
    mids : tuple of 2 ndarray, each shape (N, 3)
        ``(q', q'')`` at each interval's midpoint, for the bulge.
    ds : ndarray, shape (N,)
        Interval lengths [m].
    limits : AccelLimits
        Constraint (5), possibly derated with speed.
    cap : ndarray, shape (N + 1,)
        Cap on ``sdot^2`` at the grid points [m^2/s^2], the joint speed
        caps included.
    x0, x_end : float
        ``sdot^2`` at the start (lowered to what is controllable) and the
        largest at the end [m^2/s^2].
    reserve : ndarray, shape (N, 3), optional
        Acceleration kept free per interval [rad/s^2].
    on_pass : callable, optional
        Called as ``on_pass(done, passes)`` after each pass (2, or 3 for a
        speed-dependent limit), for a progress bar.

    Returns
    -------
    x : ndarray, shape (N + 1,)
        ``sdot^2`` at the grid points [m^2/s^2].
    k : ndarray, shape (N + 1,)
        The largest controllable ``sdot^2`` at each grid point [m^2/s^2].

    Notes
    -----
    Three passes (see :func:`plan_profile`); the bulge of interval ``i`` is
    the joint acceleration at its midpoint less the mean of its two ends'.
    """
    qp0, qpp0, qp1, qpp1 = ends
    qpm, qppm = mids
    passes = 2 if limits.constant else 3

    def done(k):
        if on_pass is not None:
            on_pass(k, passes)

    x_hat = None
    if not limits.constant:
        lim0 = end_limits(limits.without_speed, qp0, qp1, None, reserve)
        x_hat, _, _ = _solve_ends(ends, ds, lim0, cap, x0, x_end)
        done(1)
    lim = end_limits(limits, qp0, qp1, x_hat, reserve)
    x, u, _ = _solve_ends(ends, ds, lim, cap, x0, x_end)
    done(passes - 1)
    f0 = qp0 * u[:, None] + qpp0 * x[:-1, None]
    f1 = qp1 * u[:, None] + qpp1 * x[1:, None]
    fm = qpm * u[:, None] + qppm * (0.5 * (x[:-1] + x[1:]))[:, None]
    lim = np.maximum(lim - 2.0 * np.abs(fm - 0.5 * (f0 + f1)), _FLOOR * limits.static)
    x, _, k = _solve_ends(ends, ds, lim, cap, x0, x_end)
    done(passes)
    return x, k


def plan_profile(
    joint_path: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]],
    s: np.ndarray,
    limits: AccelLimits,
    cap: np.ndarray,
    x0: float,
    x_end: float,
    reserve: np.ndarray | None = None,
) -> tuple[SpeedProfile, float]:
    """Fastest speed profile along a piece, with (5) held between grid points too.

    Parameters
    ----------
    joint_path : callable
        ``joint_path(s) -> (q, q', q'')`` for arc lengths ``s`` of shape (n,)
        [m]: the piece's joint path, each shape (n, 3) [rad, rad/m, rad/m^2].
    s : ndarray, shape (N + 1,)
        Grid [m] (:func:`grid`).
    limits : AccelLimits
        Constraint (5), possibly derated with speed.
    cap : ndarray, shape (N + 1,)
        Cap on ``sdot^2`` at the grid points (constraint 6) [m^2/s^2].
    x0 : float
        ``sdot^2`` at the start [m^2/s^2] (lowered to what is controllable).
    x_end : float
        Largest ``sdot^2`` at the end [m^2/s^2].
    reserve : ndarray, shape (N, 3), optional
        Acceleration kept free per interval [rad/s^2].

    Returns
    -------
    profile : SpeedProfile
        The profile.
    k0 : float
        The largest controllable ``sdot^2`` at the start [m^2/s^2] (the
        profile starts at ``min(x0, k0)``).

    Notes
    -----
    Three passes: at the static limits (an upper bound on the speeds, for a
    speed-dependent limit), at the limits for those speeds, then with each
    interval's limit lowered by twice the bulge of the joint acceleration
    over its chord (see the module docstring).  Joint speeds are capped at
    :attr:`AccelLimits.max_joint_speed`.
    """
    n = s.size
    # the grid and the intervals' midpoints (for the bulge) in one evaluation
    _, qp_all, qpp_all = joint_path(np.concatenate([s, 0.5 * (s[:-1] + s[1:])]))
    qp, qpp, qpm, qppm = qp_all[:n], qpp_all[:n], qp_all[n:], qpp_all[n:]
    with np.errstate(divide="ignore"):
        joint_cap = np.min((limits.max_joint_speed / np.abs(qp)) ** 2, axis=1)
    ends = (qp[:-1], qpp[:-1], qp[1:], qpp[1:])
    x, k = solve_profile(
        ends, (qpm, qppm), np.diff(s), limits, np.minimum(cap, joint_cap), x0, x_end, reserve
    )
    return SpeedProfile(s, x), float(k[0])


@dataclass(frozen=True, eq=False)
class SpeedProfile:
    """A speed profile ``sdot^2`` piecewise linear in arc length, and its motion in time.

    Parameters
    ----------
    s : ndarray, shape (N + 1,)
        Grid [m], increasing from 0.
    x : ndarray, shape (N + 1,)
        ``sdot^2`` at the grid points [m^2/s^2], >= 0, never zero at two
        neighbouring points.

    Attributes
    ----------
    speed : ndarray, shape (N + 1,)
        ``sdot`` at the grid points [m/s].
    accel : ndarray, shape (N,)
        ``sddot`` on each interval [m/s^2], ``(x_i+1 - x_i) / (2 D_i)``.
    times : ndarray, shape (N + 1,)
        Time at which each grid point is reached [s].
    duration : float
        ``times[-1]`` [s].

    Raises
    ------
    PlanningError
        If the speed is zero at both ends of an interval (the piece would
        never be traversed).

    Notes
    -----
    With ``u`` constant per interval, ``s(t)`` is quadratic in each
    interval: ``s = s_i + sdot_i tau + u_i tau^2 / 2``; an interval takes
    ``2 D_i / (sdot_i + sdot_i+1)``.
    """

    s: np.ndarray
    x: np.ndarray
    # derived in __post_init__ (declared for type checkers; not constructor arguments)
    speed: np.ndarray = field(init=False, repr=False)
    accel: np.ndarray = field(init=False, repr=False)
    times: np.ndarray = field(init=False, repr=False)
    duration: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        x = np.maximum(np.asarray(self.x, dtype=float), 0.0)
        sd = np.sqrt(x)
        ds = np.diff(self.s)
        both = sd[:-1] + sd[1:]
        if np.any(both <= 0.0):
            k = int(np.argmax(both <= 0.0))
            raise PlanningError(f"the speed profile stops at s = {self.s[k]:.6g} m")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "speed", sd)
        object.__setattr__(self, "accel", (x[1:] - x[:-1]) / (2.0 * ds))
        times = np.concatenate(([0.0], np.cumsum(2.0 * ds / both)))
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "duration", float(times[-1]))

    @classmethod
    def pieces(cls, s: np.ndarray, x: np.ndarray, counts: np.ndarray) -> list[SpeedProfile]:
        """Profiles of consecutive pieces at once, as ``SpeedProfile(s_j, x_j)`` for each.

        Parameters
        ----------
        s, x : ndarray, shape (M,)
            The pieces' grids [m] and ``sdot^2`` [m^2/s^2] one after another,
            each piece's own two ends included (``M = sum(counts + 1)``).
        counts : ndarray of int, shape (P,)
            Intervals of each piece, >= 1.

        Returns
        -------
        list of SpeedProfile
            One per piece, its arrays views into one computation.

        Raises
        ------
        PlanningError
            As the constructor, naming the piece's index.
        """
        x = np.maximum(np.asarray(x, dtype=float), 0.0)
        sd = np.sqrt(x)
        off = np.concatenate(([0], np.cumsum(counts + 1)))
        inner = np.ones(x.size - 1, dtype=bool)
        inner[off[1:-1] - 1] = False  # the step from one piece's end to the next's start
        ds = np.diff(s)
        both = sd[:-1] + sd[1:]
        stops = np.flatnonzero(inner & (both <= 0.0))
        if stops.size:
            k = int(stops[0])
            j = int(np.searchsorted(off, k, side="right") - 1)
            raise PlanningError(f"the speed profile of piece {j} stops at s = {s[k]:.6g} m")
        with np.errstate(divide="ignore", invalid="ignore"):
            accel = np.where(inner, (x[1:] - x[:-1]) / (2.0 * ds), 0.0)
            dt = np.where(inner, 2.0 * ds / both, 0.0)
        clock = np.concatenate(([0.0], np.cumsum(dt)))
        out = []
        for j in range(len(counts)):
            a, b = int(off[j]), int(off[j + 1])
            prof = object.__new__(cls)
            times = clock[a:b] - clock[a]
            for name, value in (
                ("s", s[a:b]),
                ("x", x[a:b]),
                ("speed", sd[a:b]),
                ("accel", accel[a : b - 1]),
                ("times", times),
                ("duration", float(times[-1])),
            ):
                object.__setattr__(prof, name, value)
            out.append(prof)
        return out

    @property
    def length(self) -> float:
        """Length of the piece [m]."""
        return float(self.s[-1])

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc length, speed and path acceleration at local times ``t``.

        Parameters
        ----------
        t : ndarray, shape (n,)
            Times [s], clipped to ``[0, duration]``.

        Returns
        -------
        s, sdot, sddot : ndarray, shape (n,)
            [m], [m/s], [m/s^2].
        """
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.accel.size - 1)
        tau = t - self.times[i]
        acc = self.accel[i]
        s = np.minimum(self.s[i] + self.speed[i] * tau + 0.5 * acc * tau * tau, self.s[i + 1])
        return s, np.maximum(self.speed[i] + acc * tau, 0.0), acc

    def motion(self, geometry: StraightPiece | ArcPiece) -> Motion:
        """Return the Cartesian motion along a piece of path run with this profile.

        Parameters
        ----------
        geometry : StraightPiece or ArcPiece
            The piece (``geometry.points(sigma) -> (x, x', x'')``).

        Returns
        -------
        callable
            ``motion(t) -> (x, xd, xdd)`` for local times ``t`` of shape (n,)
            [s], each shape (n, 3): ``xd = sdot x'``,
            ``xdd = sddot x' + sdot^2 x''`` [m, m/s, m/s^2].
        """

        def motion(t):
            s, sd, sdd = self.at(t)
            x, x1, x2 = geometry.points(s)
            return x, sd[:, None] * x1, sdd[:, None] * x1 + (sd * sd)[:, None] * x2

        return motion
