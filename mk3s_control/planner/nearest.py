"""Exact distance of many points from a polyline, in time linear in the points and segments.

The contour error ``e`` of constraint (7) is the distance of each sample
from the nearest of the ``m - 1`` segments of the objective path.  Against
every segment that is ``O(samples x segments)``: for a path of ``m`` points
with about 1000 samples per point it grows as ``m^2`` (15 minutes at 1000
points).  :func:`segment_distance` finds the same minimum through a k-d
tree over short pieces of the segments, and stays exact.

The method:

* Every segment ``k`` of length ``l_k`` is cut into ``n_k = ceil(l_k /
  delta)`` equal pieces; piece ``j`` has midpoint ``c_j`` and half-length
  ``h_j = l_k / (2 n_k) <= h`` (``h = delta / 2``).  Every point of the
  segment lies within ``h_j`` of one of its midpoints, so by the triangle
  inequality ``dist(x, segment k) >= min_j |x - c_j| - h``.
* For each query point the ``K`` nearest midpoints are found (k-d tree) and
  the exact distance to each of their segments is computed (the same
  projection formula as the brute force); ``best`` is the smallest.
* Every segment not among them has all its midpoints at ``>= d_K`` (the
  ``K``-th nearest midpoint's distance), hence distance ``>= d_K - h``.  If
  ``best <= d_K - h`` no other segment can be closer and ``best`` is the
  true minimum.  Where this guard fails, every segment closer than ``best``
  has a midpoint within ``best + h``: the pieces in that ball (a k-d tree
  ball query) are measured too, and the smallest distance is the minimum.
  (Searching ever more neighbours instead grows with the path's density
  around the point: a pocket or lettering toolpath that passes a point
  many times within ``rho``.)

With ``delta`` about a quarter of the mean segment length there are at most
``5 (m - 1)`` pieces; a sample on or near the path passes the guard with
``K = 8`` or finds a few pieces in its ball, so the work is ``O(samples log
m)`` and the memory is linear (queries are processed in chunks).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError

__all__ = ["Polyline", "segment_distance"]

#: Segments up to which the brute force is used by ``method="auto"`` (it is faster there).
_BRUTE_SEGMENTS = 16
#: Query points processed at once (bounds the temporary arrays to a few tens of MB).
_CHUNK = 1 << 15
#: Nearest piece midpoints searched first.
_FIRST_K = 8
#: Pieces per segment of mean length.
_PIECES_PER_SEGMENT = 4


def _brute(a, d, dd, x):
    out = np.full(x.shape[0], np.inf)
    for k in range(a.shape[0]):
        w = x - a[k]
        lam = np.clip(w @ d[k] / dd[k], 0.0, 1.0)
        r = w - lam[:, None] * d[k]
        np.minimum(out, np.einsum("ij,ij->i", r, r), out=out)
    return out


def _to_segments(a, d, dd, x, seg):
    """Squared distance of each ``x[i]`` to each segment ``seg[i, :]``, shape ``seg.shape``."""
    w = x[:, None, :] - a[seg]
    ds = d[seg]
    lam = np.clip(np.einsum("ijk,ijk->ij", w, ds) / dd[seg], 0.0, 1.0)
    r = w - lam[..., None] * ds
    return np.einsum("ijk,ijk->ij", r, r)


def _pieces(a, d, seg_len):
    """Midpoints, parent segments and the largest half-length of the pieces."""
    delta = float(seg_len.mean()) / _PIECES_PER_SEGMENT
    n = np.maximum(np.ceil(seg_len / delta).astype(np.int64), 1)
    parent = np.repeat(np.arange(a.shape[0]), n)
    start = np.concatenate(([0], np.cumsum(n)[:-1]))
    j = np.arange(parent.size) - np.repeat(start, n)
    frac = (j + 0.5) / n[parent]
    mid = a[parent] + frac[:, None] * d[parent]
    return mid, parent, float(np.max(seg_len / (2.0 * n)))


def _indexed(a, d, dd, seg_len, x):
    from scipy.spatial import cKDTree

    mid, parent, h = _pieces(a, d, seg_len)
    tree = cKDTree(mid)
    n_pieces = mid.shape[0]
    # the guard compares float distances: allow for their rounding (relative 1e-12 of the scale)
    scale = float(np.max(np.abs(mid))) + float(np.max(np.abs(x), initial=0.0)) + h
    margin = 1e-12 * scale
    out = np.empty(x.shape[0])
    for lo in range(0, x.shape[0], _CHUNK):
        xs = x[lo : lo + _CHUNK]
        k = min(_FIRST_K, n_pieces)
        dk, idx = tree.query(xs, k=k)
        dk, idx = dk.reshape(xs.shape[0], -1), idx.reshape(xs.shape[0], -1)
        res = _to_segments(a, d, dd, xs, parent[idx]).min(axis=1)
        if k < n_pieces:
            todo = np.flatnonzero(~(np.sqrt(res) <= dk[:, -1] - h - margin))
            # a segment closer than the best found has a midpoint within best + h: the ball
            # of that radius holds every piece the guard could not rule out
            radius = np.sqrt(res[todo]) + h + 2.0 * margin
            res[todo] = np.minimum(res[todo], _in_balls(tree, parent, a, d, dd, xs[todo], radius))
        out[lo : lo + _CHUNK] = res
    return out


#: Candidate pieces measured at once by :func:`_in_balls` (bounds its temporary arrays).
_BALL_PIECES = 1 << 19


def _in_balls(tree, parent, a, d, dd, x, radius):
    """Return the squared distance of each ``x[i]`` to its segments with a piece in its ball.

    Each point's ``K`` nearest pieces, ``K`` the count of pieces within
    ``radius[i]``, are all of those (and perhaps more); points with similar
    counts are searched together, so every search returns arrays.
    """
    out = np.empty(x.shape[0])
    counts = np.maximum(tree.query_ball_point(x, radius, return_length=True), 1)
    order = np.argsort(counts, kind="stable")
    counts = counts[order]
    lo = 0
    while lo < order.size:
        hi = min(order.size, lo + max(1, _BALL_PIECES // int(counts[lo])))
        while hi > lo + 1 and int(counts[hi - 1]) * (hi - lo) > _BALL_PIECES:
            hi = lo + max(1, _BALL_PIECES // int(counts[hi - 1]))
        group, k = order[lo:hi], int(counts[hi - 1])
        _, idx = tree.query(x[group], k=k)
        near = parent[idx.reshape(group.size, k)]
        out[group] = _to_segments(a, d, dd, x[group], near).min(axis=1)
        lo = hi
    return out


def segment_distance(points: ArrayLike, x: ArrayLike, method: str = "auto") -> np.ndarray:
    """Distance of each point from the nearest segment of a polyline (exact).

    Parameters
    ----------
    points : array_like, shape (m, 3)
        Corner points of the polyline [m], ``m >= 2``, consecutive points
        distinct.
    x : array_like, shape (n, 3) or (3,)
        Query points [m].
    method : {"auto", "brute", "indexed"}, default "auto"
        ``"brute"``: every point against every segment,
        ``O(n (m - 1))``; ``"indexed"``: the k-d tree over pieces of the
        segments with the exactness guard of the module notes,
        ``O(n log m)``; ``"auto"``: the brute force up to 16 segments,
        else the index.  Both give the true minimum.

    Returns
    -------
    ndarray, shape (n,)
        Smallest distance to any segment [m].

    Raises
    ------
    ParameterError
        For a bad shape, a non-finite value, fewer than two points, two
        equal consecutive points, or an unknown ``method``.

    Notes
    -----
    The error ``e`` of constraint (7) (section 3.1).  The distance to one
    segment ``a + lambda d`` is ``|w - clip(w.d / d.d, 0, 1) d|`` with
    ``w = x - a``; the index only decides which segments are evaluated, and
    a segment is skipped only when the triangle inequality proves it
    farther than the best found (module notes).

    Examples
    --------
    >>> float(segment_distance([[0, 0, 0], [1, 0, 0], [1, 1, 0]], [0.5, 0.2, 0])[0])
    0.2
    """
    pts = v.finite_array("points", points)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise ParameterError(f"points must have shape (m, 3) with m >= 2, got {pts.shape}")
    if method not in ("auto", "brute", "indexed"):
        raise ParameterError(f"method must be 'auto', 'brute' or 'indexed', got {method!r}")
    xq = np.atleast_2d(v.finite_array("x", x, last_dim=3))
    line = Polyline(pts)
    if not np.all(line.dd > 0):
        k = int(np.flatnonzero(line.dd <= 0)[0])
        raise ParameterError(f"points[{k}] and points[{k + 1}] are equal")
    return line.distance(xq, method)


class Polyline:
    """The segments of a checked polyline, for distances without checks (constraint 7).

    Parameters
    ----------
    points : ndarray, shape (m, 3)
        Corner points [m], finite, ``m >= 2``, consecutive points distinct:
        a validated path's (:attr:`~mk3s_control.planner.ObjectivePath.polyline`)
        or checked by :func:`segment_distance`.

    Notes
    -----
    The error ``e`` of constraint (7) (section 3.1); the search is the one
    of the module notes.
    """

    def __init__(self, points: np.ndarray) -> None:
        self.a = points[:-1]
        self.d = np.diff(points, axis=0)
        self.dd = np.einsum("ij,ij->i", self.d, self.d)

    def distance(self, x: np.ndarray, method: str = "auto") -> np.ndarray:
        """Return the distance of each point from the nearest segment [m] (exact; no checks).

        Parameters
        ----------
        x : ndarray, shape (n, 3)
            Query points [m], finite (a trajectory's or a response's).
        method : {"auto", "brute", "indexed"}, default "auto"
            As :func:`segment_distance`.

        Returns
        -------
        ndarray, shape (n,)
        """
        a, d, dd = self.a, self.d, self.dd
        if method == "brute" or (method == "auto" and a.shape[0] <= _BRUTE_SEGMENTS):
            return np.sqrt(_brute(a, d, dd, x))
        return np.sqrt(_indexed(a, d, dd, np.sqrt(dd), x))
