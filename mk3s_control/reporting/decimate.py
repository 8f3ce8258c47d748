"""Fewer points for a plot of a long run, keeping every peak.

A run of a million samples draws each curve with a million vertices: the
PDF grows by tens of megabytes and takes minutes to render, though a page
shows at most a few thousand distinct pixels across.  :func:`thin` keeps,
in each of ``max_points / 2`` equal buckets of samples, the sample with the
smallest and the one with the largest value of every column (and the first
and last sample), so that every extremum the full curve shows (a peak of
the contour error, a saturated acceleration) is drawn at its sample.
Curves of at most ``max_points`` samples, such as the chapter's experiment,
are drawn unchanged.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MAX_PLOT_POINTS", "thin", "thin_indices"]

#: Samples a curve keeps at most: 10,000 buckets of two, several times the pixels of a page.
MAX_PLOT_POINTS = 20_000


def thin_indices(columns: np.ndarray, max_points: int = MAX_PLOT_POINTS) -> np.ndarray:
    """Return the sorted indices of the samples :func:`thin` keeps.

    Parameters
    ----------
    columns : ndarray, shape (n,) or (n, k)
        The values that will be drawn (each column's minimum and maximum
        per bucket are kept).
    max_points : int, default MAX_PLOT_POINTS
        Above this many samples the curve is thinned, to at most
        ``max_points + 2`` samples in all (``max_points / (2 k)`` buckets).

    Returns
    -------
    ndarray of int, shape (m,)
        Increasing indices into the samples, ``0`` and ``n - 1`` included;
        all of ``range(n)`` when ``n <= max_points``.
    """
    y = np.asarray(columns, dtype=float)
    y = y.reshape(len(y), -1)
    n = len(y)
    if n <= max_points:
        return np.arange(n)
    k = y.shape[1]
    buckets = max(max_points // (2 * k), 1)
    width = -(-n // buckets)  # ceil
    pad = buckets * width - n
    # pad with the last row so that the last bucket's extrema are its own samples
    padded = np.concatenate([y, np.repeat(y[-1:], pad, axis=0)]) if pad else y
    blocks = padded.reshape(buckets, width, k)
    nan = np.isnan(blocks)
    base = (np.arange(buckets) * width)[:, None]
    lo = base + np.where(nan, np.inf, blocks).argmin(axis=1)
    hi = base + np.where(nan, -np.inf, blocks).argmax(axis=1)
    keep = [np.array([0, n - 1]), np.minimum(lo.ravel(), n - 1), np.minimum(hi.ravel(), n - 1)]
    return np.unique(np.concatenate(keep))


def thin(x: np.ndarray, *ys: np.ndarray, max_points: int = MAX_PLOT_POINTS) -> tuple:
    """Return ``x`` and ``ys`` at the samples that keep every peak of the ``ys``.

    Parameters
    ----------
    x : ndarray, shape (n,) or (n, k)
        The abscissa (time [s]) or a curve's coordinates.
    *ys : ndarray, shape (n,) or (n, k)
        The values drawn against ``x``.
    max_points : int, default MAX_PLOT_POINTS
        See :func:`thin_indices`.

    Returns
    -------
    tuple of ndarray
        ``(x[idx], *(y[idx] for y in ys))`` with ``idx`` from
        :func:`thin_indices` of the ``ys`` side by side (of ``x`` itself
        when no ``ys`` are given); the arrays themselves when
        ``n <= max_points``.
    """
    x = np.asarray(x)
    if len(x) <= max_points:
        return (x, *ys)
    cols = [np.asarray(y).reshape(len(x), -1) for y in (ys or (x,))]
    idx = thin_indices(np.hstack(cols), max_points)
    return (x[idx], *(np.asarray(y)[idx] for y in ys))
