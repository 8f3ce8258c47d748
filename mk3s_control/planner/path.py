"""The objective path ``O(s)`` of section 3.1: a validated 3-D polyline in the workspace."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize_scalar

from mk3s_control import validation as v
from mk3s_control.choices import ELBOWS
from mk3s_control.exceptions import ParameterError, SingularityError, UnreachableError
from mk3s_control.models.kinematics import Arm
from mk3s_control.params import DEFAULT_LINK_LENGTHS, built
from mk3s_control.planner.geometry import angles_at
from mk3s_control.planner.nearest import Polyline

__all__ = ["ObjectivePath"]

#: Consecutive points closer than this [m] are duplicates.
_DUPLICATE_TOL = 1e-9
#: Spacing [m] of the samples on which each segment is checked (then refined).
_CHECK_SPACING = 5e-4
#: Normalised ``|det J|`` below which a point is too close to a singularity
#: (the default of :func:`~mk3s_control.models.kinematics.inverse_kinematics`).
_SINGULAR_TOL = 1e-3


@dataclass(frozen=True, eq=False)
class ObjectivePath:
    """A crude objective path: straight segments between given points.

    Parameters
    ----------
    points : array_like, shape (m, 3)
        Corner points ``(x, y, z)`` [m], ``m >= 2``, start first.
    link_lengths : array_like, shape (3,), default (0.10, 0.25, 0.25)
        ``(L1, L2, L3)`` [m] of the arm that must reach the path (the
        default is an assumption, see
        :class:`~mk3s_control.params.RobotParams`).
    elbow : {"up", "down"}, default "up"
        Elbow branch used for inverse kinematics along the path.

    Raises
    ------
    ParameterError
        For a bad shape, a non-finite value, fewer than two points, or two
        consecutive points closer than 1 nm (named by index).
    UnreachableError
        If a point, or a point of a straight segment, is outside the
        reachable workspace; the message names the point or segment.
    SingularityError
        If a point or a segment comes close to a kinematic singularity
        (normalised ``|det J| < 1e-3``), where no finite joint motion
        follows a Cartesian one.

    Notes
    -----
    The reachable set of eq. (1) is ``|L2 - L3| <= d <= L2 + L3`` with
    ``d`` the distance of the point from the shoulder circle (radius
    ``L1`` around the z axis in the plane z = 0).  Each segment is sampled
    every 0.5 mm and the extreme values of ``d`` are refined by a bounded
    scalar search, so a segment that grazes out of the workspace between
    two reachable ends is found.  All segments are sampled at once; the
    search runs only on a segment whose samples come within half a sample
    step of a bound (``d`` is 1-Lipschitz, so no other can cross one).
    Collinear interior points are valid; the proposed planner needs no arc
    there.

    Examples
    --------
    >>> p = ObjectivePath([[0.35, 0, 0.1], [0.41, 0.1, 0.15]])
    >>> round(p.length, 6)
    0.126886
    """

    points: np.ndarray
    link_lengths: tuple = field(default=DEFAULT_LINK_LENGTHS)
    elbow: str = "up"

    def __post_init__(self) -> None:
        pts = v.finite_array("points", self.points)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise ParameterError(f"points must have shape (m, 3) with m >= 2, got {pts.shape}")
        lengths = tuple(float(x) for x in v.positive_vector("link_lengths", self.link_lengths))
        if self.elbow not in ELBOWS:
            raise ParameterError(f"elbow must be one of {ELBOWS}, got {self.elbow!r}")
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        for k in np.flatnonzero(seg <= _DUPLICATE_TOL):
            raise ParameterError(
                f"points[{k}] and points[{k + 1}] are duplicates ({pts[k].tolist()}, "
                f"{seg[k]:.3g} m apart)"
            )
        pts = np.array(pts, copy=True)
        pts.flags.writeable = False
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "link_lengths", lengths)
        self._check_workspace()

    # ------------------------------------------------------------------ geometry
    @property
    def n_points(self) -> int:
        """Number of points ``m``."""
        return int(self.points.shape[0])

    @property
    def segment_lengths(self) -> np.ndarray:
        """Lengths of the ``m - 1`` straight segments [m], shape (m - 1,)."""
        return np.linalg.norm(np.diff(self.points, axis=0), axis=1)

    @property
    def length(self) -> float:
        """Total length of the polyline [m]."""
        return float(self.segment_lengths.sum())

    @property
    def directions(self) -> np.ndarray:
        """Unit direction of each segment, shape (m - 1, 3)."""
        d = np.diff(self.points, axis=0)
        return d / np.linalg.norm(d, axis=1)[:, None]

    @property
    def corner_angles(self) -> np.ndarray:
        """Interior angle ``beta`` at each interior point [rad], shape (m - 2,).

        ``beta = angle(A - B, C - B)`` for consecutive points ``A, B, C``
        (section 3.2): ``pi`` for collinear points, near 0 for a reversal.
        Computed by :func:`~mk3s_control.planner.geometry.angles_at`, as the
        planner's corners are.
        """
        p = self.points
        return angles_at(p[:-2], p[1:-1], p[2:])

    def point_at(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Point at arc length ``s`` along the polyline.

        Parameters
        ----------
        s : array_like, shape (n,)
            Arc lengths [m] from the start; clipped to ``[0, length]``.

        Returns
        -------
        x : ndarray, shape (n, 3)
            Points [m].
        segment : ndarray of int, shape (n,)
            Index of the segment each point lies on (a point exactly at an
            interior corner belongs to the outgoing segment).
        """
        return self.points_at(np.atleast_1d(v.finite_array("s", s)))

    def points_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Point at arc lengths the toolbox computed (the planners' entry; no checks).

        Parameters
        ----------
        s : ndarray, shape (n,)
            Finite arc lengths [m]; clipped to ``[0, length]``.

        Returns
        -------
        x : ndarray, shape (n, 3)
        segment : ndarray of int, shape (n,)
            As :meth:`point_at`, which checks ``s`` and calls this.
        """
        s = np.clip(s, 0.0, self.length)
        cum = np.concatenate(([0.0], np.cumsum(self.segment_lengths)))
        seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, self.n_points - 2)
        x = self.points[seg] + (s - cum[seg])[:, None] * self.directions[seg]
        return x, seg

    def distance(self, x: ArrayLike) -> np.ndarray:
        """Distance of points from the polyline (the error ``e`` of constraint 7).

        Parameters
        ----------
        x : array_like, shape (n, 3)
            Points [m].

        Returns
        -------
        ndarray, shape (n,)
            Smallest distance to any segment [m] (exact, in time
            ``O(n log m)``: :func:`~mk3s_control.planner.nearest.segment_distance`).
        """
        return self.polyline.distance(np.atleast_2d(v.finite_array("x", x, last_dim=3)))

    @cached_property
    def polyline(self) -> Polyline:
        """The path's segments, for distances of computed points without checks.

        Returns
        -------
        Polyline
            ``polyline.distance(x)`` is :meth:`distance` for an ``x`` the
            toolbox computed (a plan's or a response's positions).
        """
        return Polyline(self.points)

    # ------------------------------------------------------------------ checks
    def _reach(self, x):
        l1, l2, l3 = self.link_lengths
        x = np.atleast_2d(x)
        return np.hypot(np.hypot(x[:, 0], x[:, 1]) - l1, x[:, 2])

    def _check_workspace(self):
        l1, l2, l3 = self.link_lengths
        lo, hi = abs(l2 - l3), l2 + l3
        d = self._reach(self.points)
        for k in np.flatnonzero((d > hi) | (d < lo)).tolist():
            raise UnreachableError(
                f"points[{k}] = {self.points[k].tolist()} is outside the reachable workspace: "
                f"distance {d[k]:.6g} m from the shoulder, outside [{lo:.6g}, {hi:.6g}] m"
            )
        arm = built(Arm, link_lengths=self.link_lengths)  # validated in __post_init__
        # all segments are screened at once; a segment the screen does not clear is checked
        # alone, in order, by _check_segment (which decides), so the first error raised is
        # the one a check of every segment in turn would raise
        for k in _suspect_segments(self.points, arm, self.elbow, lo, hi).tolist():
            self._check_segment(k, arm, lo, hi)

    def _check_segment(self, k, arm, lo, hi):
        """Check segment ``k``: its extreme reach by bounded searches, then its samples' IK."""
        a, b = self.points[k], self.points[k + 1]
        n = max(33, int(np.ceil(np.linalg.norm(b - a) / _CHECK_SPACING)) + 1)
        lam = np.linspace(0.0, 1.0, n)
        xs = a + lam[:, None] * (b - a)
        ds = self._reach(xs)
        worst = []
        for sign, bound_ok in ((1.0, lambda val: val <= hi), (-1.0, lambda val: val >= lo)):
            i = int(np.argmax(sign * ds))
            lo_l, hi_l = lam[max(i - 1, 0)], lam[min(i + 1, n - 1)]
            res = minimize_scalar(
                lambda t, sg=sign, a=a, b=b: -sg * self._reach(a + t * (b - a))[0],
                bounds=(lo_l, hi_l),
                method="bounded",
                options={"xatol": 1e-12},
            )
            for t_ext in (res.x, lam[i]):
                val = self._reach(a + t_ext * (b - a))[0]
                if not bound_ok(val):
                    worst.append((t_ext, val))
        if worst:
            t_ext, val = worst[0]
            raise UnreachableError(
                f"segment {k} (points[{k}] -> points[{k + 1}]) leaves the reachable "
                f"workspace at {(a + t_ext * (b - a)).tolist()}: distance {val:.6g} m from "
                "the shoulder, "
                f"outside [{lo:.6g}, {hi:.6g}] m"
            )
        meas = arm.singularity_measure(arm.inverse(xs, self.elbow))
        near = np.flatnonzero((meas < _SINGULAR_TOL) | (np.hypot(xs[:, 0], xs[:, 1]) < 1e-9))
        if near.size:
            i = int(near[0])
            raise SingularityError(
                f"segment {k} (points[{k}] -> points[{k + 1}]) passes near a singularity at "
                f"{xs[i].tolist()}: normalised |det J| = {meas[i]:.3g} < {_SINGULAR_TOL:g}"
            )


#: Samples screened at once by :func:`_suspect_segments` (bounds a long path's memory).
_CHUNK_SAMPLES = 1 << 17
#: The screen leaves a segment to :meth:`ObjectivePath._check_segment` this close [m] to a
#: reach bound (rounding of the distances is ~1e-16 m), or this much relatively above the
#: singularity thresholds.
_SCREEN_MARGIN = 1e-12
_SCREEN_RTOL = 1e-6


def _sample_counts(points):
    """Count each segment's samples, ``max(33, ceil(length / 0.5 mm) + 1)``, as its check does."""
    q = np.linalg.norm(np.diff(points, axis=0), axis=1) / _CHECK_SPACING
    n = np.maximum(33, np.ceil(q).astype(np.int64) + 1)
    # a norm of a row may differ by an ulp from the norm of the vector: near an integer,
    # where the ceiling could move, take the vector's own
    for k in np.flatnonzero(np.abs(q - np.rint(q)) <= 1e-9 * np.maximum(q, 1.0)).tolist():
        n[k] = max(
            33, int(np.ceil(np.linalg.norm(points[k + 1] - points[k]) / _CHECK_SPACING)) + 1
        )
    return n


def _suspect_segments(points, arm, elbow, lo, hi):
    """Return the segments that may fail the workspace check, in order (the others pass).

    Each segment is sampled as its own check samples it.  The reach ``d`` (the distance
    from the shoulder circle) is 1-Lipschitz, so no point of a segment is further than
    half a sample step from its samples' extremes: a segment whose samples stay that far
    (and :data:`_SCREEN_MARGIN`) inside ``[lo, hi]`` cannot fail the reach check.  The
    others, and those with a sample within :data:`_SCREEN_RTOL` of a singularity
    threshold, are suspects.
    """
    n = _sample_counts(points)
    half_step = 0.5 * np.linalg.norm(np.diff(points, axis=0), axis=1) / (n - 1)
    suspect = np.zeros(n.size, dtype=bool)
    l1 = arm.link_lengths[0]
    for m in np.unique(n).tolist():
        group = np.flatnonzero(n == m)
        lam = np.linspace(0.0, 1.0, m)
        for idx in np.array_split(group, -(-group.size * m // _CHUNK_SAMPLES)):
            a = points[idx]
            xs = a[:, None, :] + lam[None, :, None] * (points[idx + 1] - a)[:, None, :]
            ds = np.hypot(np.hypot(xs[..., 0], xs[..., 1]) - l1, xs[..., 2])
            out = (ds.max(axis=1) + half_step[idx] > hi - _SCREEN_MARGIN) | (
                ds.min(axis=1) - half_step[idx] < lo + _SCREEN_MARGIN
            )
            suspect[idx[out]] = True
            inside = xs[~out].reshape(-1, 3)
            meas = arm.singularity_measure(arm.inverse(inside, elbow))
            near = (meas < _SINGULAR_TOL * (1.0 + _SCREEN_RTOL)) | (
                np.hypot(inside[:, 0], inside[:, 1]) < 1e-9 * (1.0 + _SCREEN_RTOL)
            )
            suspect[idx[~out][near.reshape(-1, m).any(axis=1)]] = True
    return np.flatnonzero(suspect)
