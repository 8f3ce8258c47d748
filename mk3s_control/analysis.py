"""Frequency-domain measures of the servo and compensator (no plotting here).

These functions evaluate exact formulas on a transfer function's
polynomials, so they do not depend on a frequency grid or on phase
unwrapping.  The tests compare them with python-control's frequency
response.
"""

from __future__ import annotations

import control
import numpy as np

from . import validation as v
from .exceptions import ParameterError

__all__ = ["group_delay", "flat_bandwidth", "impulse_l1_norm"]

# NumPy 2.0 renamed trapz to trapezoid (and deprecated trapz); pyproject allows numpy >= 1.24,
# which has only trapz.  Same function, same result, on either side of the rename.
_trapezoid = getattr(np, "trapezoid", None) or np.trapz  # noqa: NPY201 - only on numpy < 2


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


def group_delay(sys, omega) -> np.ndarray:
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


def flat_bandwidth(sys, tol=0.01) -> float:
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


def impulse_l1_norm(sys, *, points=400_001) -> float:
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
    h = control.impulse_response(control.tf(num.coeffs, den.coeffs), t).outputs
    return float(_trapezoid(np.abs(h), t))
