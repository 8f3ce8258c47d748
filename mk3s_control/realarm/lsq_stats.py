"""Uncertainty of least-squares estimates when the residuals are not white.

A fit of a model that is not exactly the plant leaves residuals that are
correlated in time (the unmodelled dynamics are smooth), and the textbook
covariance ``sigma^2 (J'J)^-1`` then understates the uncertainty.  The
heteroskedasticity-and-autocorrelation-consistent (HAC) sandwich of Newey
and West (1987) does not assume white residuals::

    cov = (J'J)^-1  J' Omega J  (J'J)^-1
    J' Omega J = sum_{|l| <= L} (1 - |l| / (L + 1)) sum_k g_k g_(k+l)',  g_k = J_k r_k

with Bartlett weights and bandwidth ``L``.  Used by
:mod:`mk3s_control.realarm.identify`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control.exceptions import ParameterError

__all__ = ["hac_covariance", "newey_west_bandwidth"]

#: Autocorrelation below which residuals count as uncorrelated.
ACF_LEVEL = 0.05


def newey_west_bandwidth(residual: ArrayLike) -> int:
    """Bandwidth ``L`` [samples] for the HAC covariance of a residual sequence.

    Parameters
    ----------
    residual : array_like, shape (n,)
        Residuals in time order.

    Returns
    -------
    int
        Four times the first lag at which the sample autocorrelation falls
        below ``ACF_LEVEL`` (0.05), at least the rule of thumb
        ``ceil(4 (n / 100)^(2/9))`` and at most ``n // 4``.

    Raises
    ------
    ParameterError
        For fewer than 8 residuals.

    Notes
    -----
    Newey and West's rule of thumb assumes a short correlation; residuals of
    a servo model are correlated over the servo's own response time, which
    the autocorrelation shows.  The Bartlett weights ``1 - l / (L + 1)``
    shrink the correlations they sum by about ``correlation time / L``, so
    ``L`` is a few correlation times: for an AR(1) sequence with
    ``rho = 0.9`` (correlation time ~28 samples to 0.05) the long-run
    variance comes out 90 % of the truth, against 63 % with ``L = 28``.
    """
    r = np.asarray(residual, dtype=float)
    n = r.shape[0]
    if r.ndim != 1 or n < 8:
        raise ParameterError(f"residual must have shape (n,) with n >= 8, got {r.shape}")
    rc = r - r.mean()
    spec = np.fft.rfft(rc, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[:n]
    acf = acf / acf[0] if acf[0] > 0 else acf
    below = np.flatnonzero(np.abs(acf) < ACF_LEVEL)
    rule = math.ceil(4.0 * (n / 100.0) ** (2.0 / 9.0))
    lag = 4 * int(below[0]) if below.size else n // 4
    return int(min(max(lag, rule), n // 4))


def hac_covariance(
    jac: ArrayLike, residual: ArrayLike, *, bandwidth: int | None = None
) -> tuple[np.ndarray, float]:
    """Newey-West sandwich covariance of least-squares parameters.

    Parameters
    ----------
    jac : array_like, shape (n, p)
        Jacobian of the residuals with respect to the parameters at the
        optimum.
    residual : array_like, shape (n,)
        Residuals at the optimum.
    bandwidth : int, optional, keyword-only
        ``L`` [samples]; default :func:`newey_west_bandwidth` of the
        residuals.

    Returns
    -------
    cov : ndarray, shape (p, p)
        Covariance of the parameters (in the units of ``jac``'s columns).
    condition : float
        Condition number of ``J'J`` with the columns scaled to unit norm:
        how far the parameters are from being separately identifiable.

    Raises
    ------
    ParameterError
        For mismatched shapes.

    Notes
    -----
    With ``L = 0`` this is White's heteroskedasticity-consistent sandwich;
    for white residuals of constant variance it tends to
    ``sigma^2 (J'J)^-1``.
    """
    jac = np.asarray(jac, dtype=float)
    r = np.asarray(residual, dtype=float)
    if jac.ndim != 2 or r.shape != (jac.shape[0],):
        raise ParameterError(f"jac (n, p) and residual (n,) do not match: {jac.shape}, {r.shape}")
    scale = np.linalg.norm(jac, axis=0)
    scale[scale == 0] = 1.0
    js = jac / scale
    jtj = js.T @ js
    cond = float(np.linalg.cond(jtj))
    if not np.isfinite(cond):
        return np.full((jac.shape[1],) * 2, np.inf), cond
    bread = np.linalg.inv(jtj)
    g = js * r[:, None]
    meat = g.T @ g
    band = newey_west_bandwidth(r) if bandwidth is None else int(bandwidth)
    for lag in range(1, band + 1):
        c = g[:-lag].T @ g[lag:]
        meat += (1.0 - lag / (band + 1.0)) * (c + c.T)
    return bread @ meat @ bread / np.outer(scale, scale), cond
