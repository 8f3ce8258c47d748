"""Frequency-domain measures of the servo and compensator (no plotting here).

These functions evaluate exact formulas on a transfer function's
polynomials, so they do not depend on a frequency grid or on phase
unwrapping.  The tests compare them with python-control's frequency
response.
"""

from __future__ import annotations

import control
import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError

__all__ = ["group_delay", "flat_bandwidth", "impulse_l1_norm", "impulse_samples"]

# NumPy 2.0 renamed trapz to trapezoid (and deprecated trapz); pyproject allows numpy >= 1.24,
# which has only trapz.  Same function, same result, on either side of the rename.
# (getattr: numpy 2's stubs have no trapz, numpy 1's no trapezoid, for mypy)
_trapezoid = getattr(np, "trapezoid", None) or getattr(np, "trapz")  # noqa: B009


def _siso_polys(sys):
    if not isinstance(sys, control.TransferFunction):
        try:
            sys = control.ss2tf(sys)
        except Exception as exc:  # noqa: BLE001 - re-raised as a one-line ParameterError
            raise ParameterError(
                f"sys must be a SISO LTI system, got {type(sys).__name__}"
            ) from exc
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ParameterError(f"sys must be SISO, got {sys.noutputs}x{sys.ninputs}")
    if not sys.isctime(strict=True):
        raise ParameterError("sys must be continuous-time (dt = 0)")
    return np.poly1d(np.asarray(sys.num[0][0], float)), np.poly1d(np.asarray(sys.den[0][0], float))


def group_delay(
    sys: control.TransferFunction | control.StateSpace, omega: ArrayLike
) -> np.ndarray:
    """Group delay ``-d arg H(jw) / dw`` of a continuous SISO system [s].

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Continuous-time SISO system ``H``.
    omega : float or array_like
        Angular frequencies [rad/s], finite, >= 0.

    Returns
    -------
    ndarray, shape like ``omega``
        Group delay [s]; positive for a lag.

    Raises
    ------
    ParameterError
        If ``sys`` is not continuous SISO or ``omega`` is invalid.

    Notes
    -----
    With ``H = N/D``: ``d/dw arg H(jw) = Re(H'(s)/H(s))`` at ``s = jw``, and
    ``H'/H = N'/N - D'/D``, evaluated from the polynomials exactly.
    """
    num, den = _siso_polys(sys)
    w = v.finite_array("omega", omega)
    if (w < 0).any():
        raise ParameterError("omega must be >= 0 rad/s")
    s = 1j * w
    ratio = num.deriv()(s) / num(s) - den.deriv()(s) / den(s)
    return -np.real(ratio)


def flat_bandwidth(sys: control.TransferFunction | control.StateSpace, tol: float = 0.01) -> float:
    """Largest ``w_b`` with ``| |H(jw)| - 1 | <= tol`` for all ``0 <= w <= w_b`` [rad/s].

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Continuous-time SISO system with DC gain 1 (e.g. ``T = G F``).
    tol : float, default 0.01
        Allowed relative deviation of the magnitude from 1, in (0, 1).

    Returns
    -------
    float
        The bandwidth [rad/s]; ``inf`` if the magnitude never leaves the band.

    Raises
    ------
    ParameterError
        If ``sys`` is not SISO continuous with DC gain 1, or ``tol`` is
        outside (0, 1).

    Notes
    -----
    ``|H(jw)| = 1 +/- tol`` is the polynomial equation
    ``|N(jw)|^2 - (1 +/- tol)^2 |D(jw)|^2 = 0`` in ``w^2``; the answer is its
    smallest positive real root (for either sign).
    """
    num, den = _siso_polys(sys)
    tol = v.positive_scalar("tol", tol)
    if tol >= 1:
        raise ParameterError(f"tol must be in (0, 1), got {tol!r}")
    if not np.isclose(num(0.0) / den(0.0), 1.0, rtol=1e-9, atol=0):
        raise ParameterError(f"sys must have DC gain 1, got {num(0.0) / den(0.0)!r}")

    def mag2(p):
        # |p(jw)|^2 as a polynomial in w: p(jw) p(-jw)
        pj = np.poly1d([c * (1j) ** k for k, c in enumerate(p.coeffs[::-1])][::-1])
        pm = np.poly1d([c * (-1j) ** k for k, c in enumerate(p.coeffs[::-1])][::-1])
        return np.poly1d(np.real((pj * pm).coeffs))

    n2, d2 = mag2(num), mag2(den)
    best = np.inf
    for level in (1.0 - tol, 1.0 + tol):
        roots = (n2 - level**2 * d2).roots
        real = roots[np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots))].real
        pos = real[real > 0]
        if pos.size:
            best = min(best, float(pos.min()))
    return best


def impulse_l1_norm(
    sys: control.TransferFunction | control.StateSpace, *, points: int = 400_001
) -> float:
    """L1 norm ``int_0^inf |h(t)| dt`` of a strictly proper system's impulse response.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Continuous, stable, strictly proper SISO system.
    points : int, keyword-only, default 400001
        Grid points of the trapezoidal integration over ``[0, 40 / a]``,
        ``a`` the smallest ``|Re p|`` of the poles.

    Returns
    -------
    float
        The L1 norm, ``>= |H(0)|``; for a system with a monotone step
        response it equals ``|H(0)|``.

    Raises
    ------
    ParameterError
        If ``sys`` is not continuous SISO, stable and strictly proper.

    Notes
    -----
    For any input ``r``, ``max |y| <= ||h||_1 max |r|`` (Young's inequality),
    and the bound is attained by a bang-bang input.  Applied to
    ``y = T(s) qdd`` it bounds the servo's acceleration by the planned
    acceleration: planning at ``qdd_max / ||h_T||_1`` keeps eq. (4) out of
    saturation.  The tail beyond ``40 / a`` is below ``e^-40`` relative and the
    grid resolves the fastest pole (step ``<= 0.01 / |p|_max`` for the
    default ``points`` when the poles are within a factor of 100).
    """
    num, den = _siso_polys(sys)
    if len(np.trim_zeros(num.coeffs, "f")) >= len(np.trim_zeros(den.coeffs, "f")):
        raise ParameterError("sys must be strictly proper (its impulse response has a delta)")
    poles = den.roots
    if (poles.real >= 0).any():
        raise ParameterError(f"sys must be stable, got poles {poles.tolist()}")
    points = int(points)
    if points < 1000:
        raise ParameterError(f"points must be >= 1000, got {points}")
    t = np.linspace(0.0, 40.0 / np.min(np.abs(poles.real)), points)
    num_c, den_c = np.trim_zeros(num.coeffs, "f"), np.trim_zeros(den.coeffs, "f")
    return float(_trapezoid(np.abs(_impulse(num_c, den_c, points, t[1] - t[0])), t))


def impulse_samples(
    sys: control.TransferFunction | control.StateSpace, t: ArrayLike
) -> np.ndarray:
    """Impulse response ``h(t) = C e^{A t} B`` of a strictly proper system on a uniform grid.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Continuous, strictly proper SISO system.
    t : array_like, shape (n,)
        Uniformly spaced times [s], starting at 0, ``n >= 2``.

    Returns
    -------
    ndarray, shape (n,)
        ``h(t_k)``, the values ``control.impulse_response(sys, t).outputs``
        gives (a test holds them to 1e-9 relative).

    Raises
    ------
    ParameterError
        If ``sys`` is not continuous SISO and strictly proper, or ``t`` is
        not a uniform grid from 0.

    Notes
    -----
    python-control steps ``x_{k+1} = e^{A dt} x_k`` from ``x_0 = B`` one
    sample at a time in Python; here the same powers of ``e^{A dt}`` are
    taken in two levels, ``e^{A (b m + j) dt} = e^{A j dt} (e^{A m dt})^b``
    with ``m ~ sqrt(n)``, so a 400001-point grid costs about 1300 small
    matrix products instead of 400000 (milliseconds instead of a second).
    """
    num, den = _siso_polys(sys)
    num_c, den_c = np.trim_zeros(num.coeffs, "f"), np.trim_zeros(den.coeffs, "f")
    if num_c.size >= den_c.size:
        raise ParameterError("sys must be strictly proper (its impulse response has a delta)")
    t = v.finite_array("t", t)
    if t.ndim != 1 or t.size < 2 or t[0] != 0.0:
        raise ParameterError(f"t must have shape (n,) with n >= 2 and start at 0, got {t.shape}")
    dt = (t[-1] - t[0]) / (t.size - 1)
    if not dt > 0 or np.abs(np.diff(t) - dt).max() > 1e-9 * dt:
        raise ParameterError("t must be uniformly increasing")
    return _impulse(num_c, den_c, t.size, dt)


def _impulse(num_c: np.ndarray, den_c: np.ndarray, n: int, dt: float) -> np.ndarray:
    """``h(k dt)``, ``k < n``, of a strictly proper ``num_c / den_c`` (checked arguments)."""
    from scipy.linalg import expm
    from scipy.signal import tf2ss

    a, b, c, _ = tf2ss(num_c, den_c)
    m = int(np.ceil(np.sqrt(n)))
    step = expm(a * dt)
    inner = np.empty((m, *a.shape))  # e^{A j dt}, j = 0..m-1
    inner[0] = np.eye(a.shape[0])
    for j in range(1, m):
        inner[j] = inner[j - 1] @ step
    jump = inner[-1] @ step  # e^{A m dt}
    blocks = -(-n // m)
    outer = np.empty((blocks, a.shape[0]))  # e^{A b m dt} B
    outer[0] = b[:, 0]
    for k in range(1, blocks):
        outer[k] = jump @ outer[k - 1]
    h = np.einsum("i,jik,bk->bj", c[0], inner, outer)
    return h.reshape(-1)[:n]
