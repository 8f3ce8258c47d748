"""Floating-point slack: when a computed value keeps the bound it was promised.

One rule, for the code and for its tests: a computed value ``x`` keeps its
bound ``b`` (an acceleration limit, a speed limit, the tolerance ``rho``,
or 1 for a ratio to one of them) when

    ``x <= b (1 + rtol)``

with ``rtol`` the relative slack of how ``x`` was computed:

* :data:`PLAN_RTOL` (``1e-12``) for **planned** quantities (the planner's
  accelerations, speeds and distances from the path): a few ulps of
  rounding.  The largest seen on the chapter's path is ``4.3e-14``
  (``|qdd| / limit - 1``); the planner keeps real margins elsewhere (lines
  at ``v_r (1 - 1e-5)``, the middle pieces' 10 % reserve for the blends),
  so nothing but rounding may take a plan over its bound.
* :data:`SIM_RTOL` (``1e-6``) for **simulated** quantities (the closed
  loop's demand, contour error and speeds): the fast engine agrees with the
  reference integrator to about 1e-9 rad, 2.5e-10 m at the end effector
  of 0.25 m links, 2.5e-7 of the chapter's ``rho`` (a held-out CNC
  contour's simulated corner speed came out 3.4e-7 above ``v_t``).

Never compare a computed value with its bound by a bare ``<=``: use
:func:`within`.  Exact-by-construction equalities are not bounds.

A relative excess ``x / b - 1`` smaller than :data:`ROUNDOFF` in magnitude
is round-off, whatever machine computed it; :func:`format_excess` prints it
as ``< 1e-9``, so printed output (the PDF report) is the same on every
machine.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["PLAN_RTOL", "ROUNDOFF", "SIM_RTOL", "beyond", "format_excess", "within"]

#: Relative slack of planned quantities: rounding only.
PLAN_RTOL = 1e-12
#: Relative slack of simulated quantities: the integration error.
SIM_RTOL = 1e-6
#: Relative excesses smaller than this in magnitude are round-off, printed ``< 1e-9``.
ROUNDOFF = 1e-9


def within(value: Any, bound: Any, rtol: float) -> bool:
    """Return whether a computed value keeps its bound within a relative slack.

    Parameters
    ----------
    value : float or array_like
        The computed value(s), same units as ``bound``; an array counts as
        within when every element is.
    bound : float or array_like
        The promised upper bound(s), ``>= 0``, broadcast against ``value``;
        1 for a ratio to a bound.
    rtol : float
        The relative slack: :data:`PLAN_RTOL` or :data:`SIM_RTOL`.

    Returns
    -------
    bool
        ``all(value <= bound (1 + rtol))``; False for a NaN value (a
        missing value keeps nothing: test for it first).

    Examples
    --------
    >>> within(0.02000000000000028, 0.02, PLAN_RTOL)
    True
    >>> within(0.0200000067, 0.02, PLAN_RTOL), within(0.0200000067, 0.02, SIM_RTOL)
    (False, True)
    """
    if isinstance(value, (int, float)) and isinstance(bound, (int, float)):
        return bool(value <= bound * (1.0 + rtol))  # the planner's inner loops: no arrays
    return bool(np.all(np.asarray(value) <= np.asarray(bound) * (1.0 + rtol)))


def beyond(value: Any, bound: Any, rtol: float) -> np.ndarray:
    """Return where computed values break their bound past the slack, element by element.

    Parameters
    ----------
    value : array_like
        The computed values, same units as ``bound``.
    bound : array_like
        The bounds, ``>= 0``, broadcast against ``value``.
    rtol : float
        The relative slack: :data:`PLAN_RTOL` or :data:`SIM_RTOL`.

    Returns
    -------
    ndarray of bool
        ``value > bound (1 + rtol)``: the complement of :func:`within` at
        each element (a NaN value is not beyond: test for it first).  For
        masks such as a simulation's saturation flags, so that a demand at
        ``1 + 5e-7`` times the limit is not counted as saturation.

    Examples
    --------
    >>> beyond([0.0200000067, 0.0201], 0.02, SIM_RTOL).tolist()
    [False, True]
    """
    return np.asarray(value) > np.asarray(bound) * (1.0 + rtol)


def format_excess(excess: float) -> str:
    """Print a relative excess ``x / b - 1``, round-off as ``< 1e-9``.

    Parameters
    ----------
    excess : float
        The relative excess (dimensionless); negative below the bound.

    Returns
    -------
    str
        ``"< 1e-9"`` when ``|excess| <`` :data:`ROUNDOFF` (its digits are
        the machine's, not the method's), else signed with two significant
        digits, e.g. ``"+5.8e-04"``, ``"-2.2e-07"``.

    Examples
    --------
    >>> format_excess(4.1e-14), format_excess(5.8e-4), format_excess(-2.2e-7)
    ('< 1e-9', '+5.8e-04', '-2.2e-07')
    """
    if abs(excess) < ROUNDOFF:
        return "< 1e-9"
    return f"{excess:+.1e}"
