"""The planner's geometry: corner angles, arcs, and the pieces of lines and arcs.

Every formula here is used by more than one module (the objective path, the
corner constructions, the proposed planner, the toppra comparison in
:mod:`mk3s_control.optimal`), and is written once.  The functions take
float arrays that their callers have already validated and check nothing;
the public functions that take user input
(:func:`~mk3s_control.planner.corners.corner_angle`,
:func:`~mk3s_control.planner.corners.arc_points`, ...) validate and call
these.

The path the proposed planner follows is a sequence of pieces in Cartesian
space, ``line1, corner1, line2, ..., line<m-1>``
(:func:`~mk3s_control.planner.corners.walk`): line ``k`` runs from the
path's start (or the end ``E`` of arc ``k - 1``) to the path's end (or the
start ``D`` of arc ``k``); arc ``k`` runs from ``D`` to ``E`` of corner
``k``. Each piece gives its points as a function of its own arc length, with
the first two derivatives (:meth:`StraightPiece.points`,
:meth:`ArcPiece.points`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: ``motion(t) -> (x, xd, xdd)``: a piece's Cartesian motion at local times ``t`` [s]
Motion = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]

__all__ = [
    "angle_between",
    "angle_at",
    "angles_at",
    "unit",
    "Arc",
    "StraightPiece",
    "ArcPiece",
]


def unit(a: np.ndarray) -> np.ndarray:
    """Return the unit vector along ``a``.

    Parameters
    ----------
    a : ndarray, shape (3,)
        A non-zero vector.

    Returns
    -------
    ndarray, shape (3,)
        ``a / |a|``.
    """
    return a / np.linalg.norm(a)


def angle_between(u: np.ndarray, w: np.ndarray) -> float:
    """Angle between two non-zero vectors of shape (3,) [rad], in [0, pi].

    Parameters
    ----------
    u, w : ndarray, shape (3,)
        The vectors (the callers pass unit vectors).

    Returns
    -------
    float
        ``atan2(|u x w|, u . w)``.

    Notes
    -----
    Section 3.2 gives ``beta = acos((AB^2 + BC^2 - AC^2) / (2 AB BC))``;
    ``atan2`` evaluates the same angle and keeps full precision near 0
    and pi, where ``acos`` loses half the digits.
    """
    return float(math.atan2(np.linalg.norm(np.cross(u, w)), float(u @ w)))


def angle_at(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Corner angle ``beta`` of the triangle ``ABC`` at ``B`` [rad] (section 3.2).

    Parameters
    ----------
    a, b, c : ndarray, shape (3,)
        Points ``A, B, C`` [m], with ``B`` distinct from ``A`` and ``C``.

    Returns
    -------
    float
        :func:`angle_between` of the unit vectors from ``B`` to ``A`` and to ``C``.
    """
    d1, d2 = a - b, c - b
    return angle_between(d1 / np.linalg.norm(d1), d2 / np.linalg.norm(d2))


def angles_at(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Corner angles ``beta`` of many triangles ``ABC`` at ``B`` [rad], all at once.

    Parameters
    ----------
    a, b, c : ndarray, shape (n, 3)
        Rows ``A, B, C`` [m], each ``B`` distinct from its ``A`` and ``C``.

    Returns
    -------
    ndarray, shape (n,)
        :func:`angle_at` of each row: the same operations in the same
        order, so the same floats.
    """
    d1, d2 = a - b, c - b
    u = d1 / np.linalg.norm(d1, axis=1)[:, None]
    w = d2 / np.linalg.norm(d2, axis=1)[:, None]
    dot = u[:, 0] * w[:, 0] + u[:, 1] * w[:, 1] + u[:, 2] * w[:, 2]
    return np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), dot)


@dataclass(frozen=True, eq=False)
class Arc:
    """A circular arc ``M(phi) = G + r (cos(phi) e1 + sin(phi) e2)``, ``0 <= phi <= angle``.

    Attributes
    ----------
    centre : ndarray, shape (3,)
        Centre ``G`` [m].
    radius : float
        Radius ``r`` [m].
    e1 : ndarray, shape (3,)
        Unit vector from ``G`` to the start ``D``.
    e2 : ndarray, shape (3,)
        Unit direction of travel at ``D`` (perpendicular to ``e1``).
    angle : float
        Angle the arc subtends [rad].

    Notes
    -----
    This is the chapter's ``M`` (section 3.2: ``DM' = r tan(n delta')`` on
    the tangent at ``D``, ``M`` on ``GM'`` at distance ``r``) written
    without the tangent, which fails at ``n delta' = pi/2``.
    """

    centre: np.ndarray
    radius: float
    e1: np.ndarray
    e2: np.ndarray
    angle: float

    @property
    def length(self) -> float:
        """Arc length ``r * angle`` [m]."""
        return self.radius * self.angle

    def points(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points, unit tangents and unit inward normals on the arc.

        Parameters
        ----------
        phi : ndarray, shape (n,)
            Angles travelled from ``D`` [rad].

        Returns
        -------
        x : ndarray, shape (n, 3)
            Points [m].
        tangent : ndarray, shape (n, 3)
            Unit tangents in the direction of travel.
        normal : ndarray, shape (n, 3)
            Unit vectors towards the centre.
        """
        c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
        x = self.centre + self.radius * (c * self.e1 + s * self.e2)
        tangent = -s * self.e1 + c * self.e2
        normal = -(c * self.e1 + s * self.e2)
        return x, tangent, normal

    def motion(self, omega: float) -> Motion:
        """Run the arc at constant angular rate ``omega`` from ``D`` at ``t = 0``.

        Parameters
        ----------
        omega : float
            Angular rate [rad/s] (the speed is ``r omega``).

        Returns
        -------
        callable
            ``motion(t) -> (x, xd, xdd)`` for local times ``t`` of shape
            (n,) [s], each of shape (n, 3) [m, m/s, m/s^2]: ``xd = r omega``
            times the tangent, ``xdd = r omega^2`` times the inward normal.
        """
        r = self.radius

        def motion(t):
            x, tangent, normal = self.points(omega * np.asarray(t, dtype=float))
            return x, r * omega * tangent, r * omega**2 * normal

        return motion


@dataclass(frozen=True, eq=False)
class StraightPiece:
    """A straight piece of the planned path from ``start`` to ``end``.

    Attributes
    ----------
    label : str
        ``"line1"``, ``"line2"``, ...
    start, end : ndarray, shape (3,)
        End points [m] (``P1``, ``P2`` of section 3.3).
    length : float
        ``|end - start|`` [m].
    direction : ndarray, shape (3,)
        Unit vector from ``start`` to ``end``.
    """

    label: str
    start: np.ndarray
    end: np.ndarray

    @property
    def length(self) -> float:
        """``|end - start|`` [m]."""
        return float(np.linalg.norm(self.end - self.start))

    @property
    def direction(self) -> np.ndarray:
        """Unit vector from ``start`` to ``end``, shape (3,)."""
        return (self.end - self.start) / self.length

    def points(self, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the points of the line and their derivatives in arc length.

        Parameters
        ----------
        sigma : ndarray, shape (n,)
            Arc lengths from ``start`` [m].

        Returns
        -------
        x, dx, ddx : ndarray, shape (n, 3)
            ``x`` [m], ``dx/ds`` (the direction) and ``d2x/ds2 = 0`` [1/m].
        """
        direction = self.direction
        x = self.start + sigma[:, None] * direction
        return x, np.ascontiguousarray(np.broadcast_to(direction, x.shape)), np.zeros_like(x)


@dataclass(frozen=True, eq=False)
class ArcPiece:
    """A rounded corner of the planned path, from ``D`` to ``E``.

    Attributes
    ----------
    label : str
        ``"corner1"``, ``"corner2"``, ...
    arc : Arc
        The arc.
    """

    label: str
    arc: Arc

    @property
    def length(self) -> float:
        """Length of the arc [m]."""
        return float(self.arc.length)

    def points(self, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the points of the arc and their derivatives in arc length.

        Parameters
        ----------
        sigma : ndarray, shape (n,)
            Arc lengths from ``D`` [m], clipped to ``[0, length]``.

        Returns
        -------
        x, dx, ddx : ndarray, shape (n, 3)
            ``x`` [m], ``dx/ds`` (the unit tangent) and ``d2x/ds2`` (the
            inward normal over the radius) [1/m].
        """
        r = self.arc.radius
        x, tangent, normal = self.arc.points(np.clip(sigma, 0.0, self.length) / r)
        return x, tangent, normal / r
