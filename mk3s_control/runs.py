"""Runs of consecutive samples: where a condition holds, or where values stay the same.

Used by the constraint check (a joint at its limit, per planned piece) and
by the metrics (saturation intervals S1, S2, ...).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control.exceptions import ParameterError

__all__ = ["true_runs", "value_runs"]


def value_runs(*columns: ArrayLike) -> list[tuple[int, int]]:
    """Return the maximal runs of samples on which every column keeps its value.

    Parameters
    ----------
    *columns : array_like, shape (n,)
        One or more sequences of the same length (labels, flags, indices).

    Returns
    -------
    list of (int, int)
        ``(start, stop)`` index pairs, ``stop`` exclusive, in order; they
        cover ``0 .. n`` without gaps (empty for ``n = 0``).

    Raises
    ------
    ParameterError
        If no column is given, a column is not one-dimensional, or the
        lengths differ.

    Examples
    --------
    >>> value_runs(["a", "a", "b"], [1, 2, 2])
    [(0, 1), (1, 2), (2, 3)]
    """
    if not columns:
        raise ParameterError("value_runs needs at least one column")
    cols = [np.asarray(c) for c in columns]
    n = cols[0].shape[0] if cols[0].ndim == 1 else -1
    for c in cols:
        if c.ndim != 1 or c.shape[0] != n:
            raise ParameterError(
                f"columns must be one-dimensional of one length, got shapes "
                f"{[x.shape for x in cols]}"
            )
    if n == 0:
        return []
    change = np.zeros(n - 1, dtype=bool)
    for c in cols:
        change |= c[1:] != c[:-1]
    cuts = np.flatnonzero(change) + 1
    starts = np.concatenate(([0], cuts)).tolist()
    stops = np.concatenate((cuts, [n])).tolist()
    return list(zip(starts, stops, strict=True))


def true_runs(mask: ArrayLike) -> list[tuple[int, int]]:
    """Return the runs of True in a boolean vector.

    Parameters
    ----------
    mask : array_like of bool, shape (n,)
        The condition per sample.

    Returns
    -------
    list of (int, int)
        ``(start, stop)`` index pairs, ``stop`` exclusive, in order.

    Raises
    ------
    ParameterError
        If ``mask`` is not one-dimensional.

    Examples
    --------
    >>> true_runs([0, 1, 1, 0, 1])
    [(1, 3), (4, 5)]
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 1:
        raise ParameterError(f"mask must be one-dimensional, got shape {m.shape}")
    return [(a, b) for a, b in value_runs(m) if m[a]]
