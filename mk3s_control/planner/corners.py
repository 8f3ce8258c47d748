"""Rounded corners of section 3.2: geometry (eq. 8) and time sampling (eq. 9).

Two constructions share one result type, :class:`CornerGeometry`:

* :func:`chapter_corner` is the chapter's: the arc is tangent to the
  tolerance tube's *outer* lines ``A'B'``, ``B'C'`` (offset by ``rho`` away
  from the corner) and passes through the inner point ``R`` at distance
  ``rho`` from both objective lines, radius ``r = 2 rho / (1 - sin(beta/2))``
  (eq. 8), ends ``D, E`` with ``DB' = EB' = r / tan(beta/2)``.
* :func:`tangent_corner` is the one the proposed planner uses: the arc is
  tangent to the objective lines ``AB``, ``BC`` themselves and passes
  through the same ``R``, so ``r = rho / (1 - sin(beta/2))``.  It is
  eq. (8)'s construction applied to the inner half of the tube.

Why the planner departs from eq. (8): the chapter's arc ends on lines that
are offset by ``rho`` in the plane of *its* corner.  The straight piece
between two corners must be tangent to both arcs, but in 3-D (or with
turns in opposite directions) the two corners' offset lines are different
lines, so a straight piece from one ``E`` to the next ``D`` would meet the
arcs at a kink (a joint velocity jump) and would run along the edge of the
tolerance, leaving no room for the deviation of the joint-space pieces of
section 3.3.  The tangent arc keeps every straight piece on the objective
line; the planned path touches the tolerance only at ``R``.

Stop points and the corner criterion (not in the chapter)
---------------------------------------------------------
A rounded corner misses its vertex ``B`` by ``|BR| = r (1 - sin(beta/2)) /
sin(beta/2)``: ``rho / sin(beta/2)`` at full size, about ``rho / (beta/2)``
at a sharp corner (10 rho at an 11 degree spike), and at a reversal
(``beta = 0``) no arc fits at all.  A near-reversal's arc, reduced to fit
on its segments, sits tens of mm back from the vertex: the stroke is
shortened.  :func:`round_corners` decides, for all corners at once:

* a corner whose tube-sized arc (``"path"``) would miss its vertex by more
  than :data:`STOP_MISS` ``rho`` (``beta`` below 47.2 degrees at full size,
  a reversal, a reduced near-reversal) is a **stop point**: the arm comes
  to rest at the vertex and leaves along the new direction (the planner's
  lines end and start at rest there), so the vertex is reached exactly;
* ``corner_criterion = "path"`` rounds the other corners as the tube
  allows (:meth:`CornerGeometry.tangent`); the chapter's corners (55 and
  54 degrees) miss their vertices by 2.15 and 2.19 ``rho``, below
  :data:`STOP_MISS`, and stay rounded as in the chapter;
* ``"vertex"`` rounds them with the arc that passes within
  :data:`VERTEX_SHARE` ``rho`` of the vertex, ``r = 0.99 rho sin(beta/2) /
  (1 - sin(beta/2))``: smaller than the tube's arc (by ``sin(beta/2)``), so
  slower under (5), and still within the tube.

Why 2.5 ``rho`` rather than the tube's own ``rho``: the length of a segment
that a full-size arc leaves more than ``rho`` from the path is above
``rho`` already below 68 degrees, which would turn the chapter's corners into
stops; 2.5 ``rho`` keeps them rounded and stops at the corners whose tips a
user would miss (reversals, spikes, letter tips).  ``"vertex"`` keeps every
tip.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.exceptions import ParameterError
from mk3s_control.planner.geometry import Arc, ArcPiece, StraightPiece, angle_at, angles_at, unit

__all__ = [
    "STOP_MISS",
    "VERTEX_SHARE",
    "CornerGeometry",
    "CornerRounding",
    "round_corners",
    "CornerSampling",
    "corner_angle",
    "chapter_corner",
    "tangent_corner",
    "corner_sampling",
    "arc_points",
    "walk",
]


#: A corner whose tube-sized arc would miss its vertex by more than this many rho is a stop.
STOP_MISS = 2.5
#: In "vertex" mode each arc passes within this share of rho of its vertex: the rest is room
#: for the sampling (a sample is up to half a step from the arc's midpoint R).
VERTEX_SHARE = 0.99
#: Corners sharper than this [rad] are reversals: no arc, always a stop.
MIN_BETA = 1e-9


def _tangent_radius(s, t, rho, max_tangent_length):
    """Radius of the tangent arc through ``R`` at ``rho``, reduced to fit ``max_tangent_length``.

    ``s = sin(beta/2)``, ``t = tan(beta/2)`` (floats or arrays): ``min(rho / (1 - s), tl t)``.
    """
    return np.minimum(rho / (1.0 - s), max_tangent_length * t)


@dataclass(frozen=True, eq=False)
class CornerRounding:
    """How the proposed planner treats each corner of a path (:func:`round_corners`).

    Attributes
    ----------
    beta : ndarray, shape (n,)
        Corner angles [rad], in [0, pi].
    stop : ndarray of bool, shape (n,)
        Stop points: the arm comes to rest at the vertex.
    radius : ndarray, shape (n,)
        Arc radius [m]; 0 at a stop.
    rho_arc : ndarray, shape (n,)
        The tolerance the arc is constructed for [m] (``rho``, or in
        ``"vertex"`` mode ``0.99 rho sin(beta/2)``); 0 at a stop.
    vertex_miss : ndarray, shape (n,)
        Distance from each vertex to its corner's planned path [m]:
        ``r (1 - sin(beta/2)) / sin(beta/2)`` for an arc, 0 at a stop.
    """

    beta: np.ndarray
    stop: np.ndarray
    radius: np.ndarray
    rho_arc: np.ndarray
    vertex_miss: np.ndarray


def round_corners(
    beta: np.ndarray, rho: float, max_tangent_length: np.ndarray, criterion: str
) -> CornerRounding:
    """Decide stop points and arc radii of all corners at once (checked inputs).

    Parameters
    ----------
    beta : ndarray, shape (n,)
        Corner angles [rad], in [0, pi].
    rho : float
        Tolerance [m], > 0.
    max_tangent_length : ndarray, shape (n,)
        Upper bound on each arc's ``DB = EB`` [m] (its share of the segments).
    criterion : {"path", "vertex"}
        ``corner_criterion`` (see the module docstring).

    Returns
    -------
    CornerRounding

    Notes
    -----
    Section 3.2's tangent construction (eq. 8 on the inner half of the
    tube): ``r = min(rho / (1 - sin(beta/2)), tl_max tan(beta/2))``; the
    arc's midpoint ``R`` lies ``r / sin(beta/2) - r`` from the vertex.  A
    corner is a stop when that distance would exceed :data:`STOP_MISS`
    ``rho`` with the tube's arc, or ``beta < 1e-9``.
    """
    beta = np.asarray(beta, dtype=float)
    half = 0.5 * beta
    s, t = np.sin(half), np.tan(half)
    with np.errstate(divide="ignore", invalid="ignore"):
        r_path = _tangent_radius(s, t, rho, max_tangent_length)
        miss_path = r_path * (1.0 - s) / s
    stop = ~(beta >= MIN_BETA) | ~(miss_path <= STOP_MISS * rho)
    rho_arc = np.full(beta.shape, float(rho)) if criterion == "path" else VERTEX_SHARE * rho * s
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = _tangent_radius(s, t, rho_arc, max_tangent_length)
        miss = radius * (1.0 - s) / s
    zero = np.zeros(beta.shape)
    return CornerRounding(
        beta,
        stop,
        np.where(stop, zero, radius),
        np.where(stop, zero, rho_arc),
        np.where(stop, zero, miss),
    )


@dataclass(frozen=True, eq=False)
class CornerGeometry:
    """The construction of one rounded corner (Fig. 4).

    Attributes
    ----------
    A, B, C : ndarray, shape (3,)
        Previous point, corner point and next point of the objective path [m].
    A_prime, B_prime, C_prime : ndarray, shape (3,)
        Corners of the lines the arc is tangent to [m]: the tube's outer
        lines for :func:`chapter_corner`, ``A, B, C`` themselves for
        :func:`tangent_corner`.
    F : ndarray, shape (3,)
        Foot of the bisector of angle ``ABC`` on ``AC`` [m].
    R : ndarray, shape (3,)
        Midpoint of the arc, on the bisector [m].
    D, E : ndarray, shape (3,)
        Start and end of the arc, on ``A'B'`` and ``B'C'`` [m].
    centre : ndarray, shape (3,)
        Centre of the arc [m].
    radius : float
        Arc radius ``r`` [m].
    beta : float
        Corner angle ``ABC`` [rad], in (0, pi).
    variant : {"chapter", "tangent"}
        Which construction produced it.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    A_prime: np.ndarray
    B_prime: np.ndarray
    C_prime: np.ndarray
    F: np.ndarray
    R: np.ndarray
    D: np.ndarray
    E: np.ndarray
    centre: np.ndarray
    radius: float
    beta: float
    variant: str

    @property
    def angle(self) -> float:
        """Angle the arc subtends, ``pi - beta`` [rad]."""
        return math.pi - self.beta

    @property
    def arc_length(self) -> float:
        """Length of the arc ``r (pi - beta)`` [m]."""
        return self.radius * self.angle

    @property
    def tangent_length(self) -> float:
        """``DB' = EB' = r / tan(beta / 2)`` [m]."""
        return self.radius / math.tan(self.beta / 2.0)

    @property
    def arc(self) -> Arc:
        """The arc from ``D`` to ``E`` (centre, radius, start direction, direction of travel)."""
        g, r = self.centre, self.radius
        return Arc(g, r, (self.D - g) / r, unit(self.B_prime - self.D), self.angle)

    @property
    def vertex_miss(self) -> float:
        """Distance from the vertex ``B`` to the arc, ``|BR|`` [m].

        ``R`` is the point of the arc nearest to ``B``: the arc's centre lies
        on the bisector beyond ``R``.
        """
        return float(np.linalg.norm(self.B - self.R))

    @property
    def max_deviation(self) -> float:
        """Largest distance of the arc from the objective lines ``AB, BC`` [m].

        ``rho`` for both constructions at full size (reached at ``R``, and at
        ``D, E`` for the chapter's); ``r (1 - sin(beta/2))`` for a reduced
        tangent arc.
        """
        u1, u2 = unit(self.A - self.B), unit(self.C - self.B)
        pts = np.array([self.D, self.R, self.E])
        d1, d2 = _line_distance(pts, self.B, u1), _line_distance(pts, self.B, u2)
        return float(np.minimum(d1, d2).max())

    @classmethod
    def tangent(
        cls,
        a: np.ndarray,
        b: np.ndarray,
        c: np.ndarray,
        rho: float,
        max_tangent_length: float = math.inf,
    ) -> CornerGeometry:
        """Construct the tangent corner from checked arguments (see :func:`tangent_corner`).

        Parameters
        ----------
        a, b, c : ndarray, shape (3,)
            Points ``A, B, C`` [m], float arrays, ``B`` distinct from both.
        rho : float
            Tolerance [m], > 0.
        max_tangent_length : float, default inf
            Upper bound on ``DB = EB`` [m], > 0.

        Returns
        -------
        CornerGeometry
            ``variant="tangent"``.

        Raises
        ------
        ParameterError
            If ``beta`` is not in (0, pi).
        """
        return cls.tangents(a[None], b[None], c[None], *np.array([[rho], [max_tangent_length]]))[0]

    @classmethod
    def tangents(
        cls,
        a: np.ndarray,
        b: np.ndarray,
        c: np.ndarray,
        rho: np.ndarray,
        max_tangent_length: np.ndarray,
    ) -> list[CornerGeometry]:
        """Construct many tangent corners at once from checked arguments (see :meth:`tangent`).

        Parameters
        ----------
        a, b, c : ndarray, shape (n, 3)
            Rows ``A, B, C`` [m], each ``B`` distinct from its ``A`` and ``C``.
        rho, max_tangent_length : ndarray, shape (n,)
            Each corner's tolerance [m] and bound on ``DB = EB`` [m] (> 0, may be inf).

        Returns
        -------
        list of CornerGeometry
            :meth:`tangent` of each row (the same operations, on arrays).

        Raises
        ------
        ParameterError
            For the first row whose ``beta`` is not in (0, pi).
        """
        beta, bis, f = _frames(a, b, c)
        u1, u2 = _units(a - b), _units(c - b)
        s, t = np.sin(beta / 2), np.tan(beta / 2)
        r = _tangent_radius(s, t, rho, max_tangent_length)
        centre = b + bis * (r / s)[:, None]
        big_r = centre - bis * r[:, None]
        d, e = b + u1 * (r / t)[:, None], b + u2 * (r / t)[:, None]
        return [
            cls(a[k], b[k], c[k], a[k], b[k], c[k], f[k], big_r[k], d[k], e[k], centre[k],
                float(r[k]), float(beta[k]), "tangent")
            for k in range(beta.size)
        ]  # fmt: skip

    @classmethod
    def chapter(cls, a: np.ndarray, b: np.ndarray, c: np.ndarray, rho: float) -> CornerGeometry:
        """Construct the chapter's corner from checked arguments (see :func:`chapter_corner`).

        Parameters
        ----------
        a, b, c : ndarray, shape (3,)
            Points ``A, B, C`` [m], float arrays, ``B`` distinct from both.
        rho : float
            Tolerance [m], > 0.

        Returns
        -------
        CornerGeometry
            ``variant="chapter"``.

        Raises
        ------
        ParameterError
            If ``beta`` is not in (0, pi).
        """
        beta, bis, f = _frames(a[None], b[None], c[None])
        beta, bis, f = float(beta[0]), bis[0], f[0]
        ac = np.linalg.norm(a - c)
        a_hat, c_hat = angle_at(c, a, b), angle_at(b, c, a)
        s = math.sin(beta / 2)
        a_p = a + (a - c) / ac * (rho / math.sin(a_hat))
        c_p = c + (c - a) / ac * (rho / math.sin(c_hat))
        b_p = b + unit(b - f) * (rho / s)
        r = 2.0 * rho / (1.0 - s)
        big_r = b + bis * (rho / s)
        centre = big_r + bis * r
        tl = r / math.tan(beta / 2)
        d = b_p + unit(a_p - b_p) * tl
        e = b_p + unit(c_p - b_p) * tl
        return cls(a, b, c, a_p, b_p, c_p, f, big_r, d, e, centre, r, beta, "chapter")


@dataclass(frozen=True)
class CornerSampling:
    """Time sampling of an arc by eq. (9).

    Attributes
    ----------
    delta : float
        Sampling angle ``delta = v t_s / r`` of eq. (9) [rad].
    n_half : int
        ``N``: ``(pi - beta) / (2 delta)`` rounded up, the number of samples
        on one half of the arc (``D`` to ``R``).
    delta_prime : float
        Re-adjusted angle ``delta' = (pi - beta) / (2 N)`` [rad], ``<= delta``.
    speed : float
        Resulting tangential speed ``r delta' / t_s`` [m/s], ``<= v``.
    duration : float
        ``2 N t_s`` [s], the time from ``D`` to ``E``.
    """

    delta: float
    n_half: int
    delta_prime: float
    speed: float
    duration: float

    @classmethod
    def of(cls, radius: float, beta: float, speed: float, sample_time: float) -> CornerSampling:
        """Sample an arc by eq. (9) from checked arguments (see :func:`corner_sampling`).

        Parameters
        ----------
        radius : float
            Arc radius [m], > 0.
        beta : float
            Corner angle [rad], in (0, pi).
        speed : float
            Requested tangential speed [m/s], > 0.
        sample_time : float
            ``t_s`` [s], > 0.

        Returns
        -------
        CornerSampling
        """
        delta = speed * sample_time / radius
        half = (math.pi - beta) / 2.0
        n = max(1, math.ceil(half / delta))
        dp = half / n
        return cls(delta, int(n), dp, radius * dp / sample_time, 2 * n * sample_time)


def _line_distance(x, p, u):
    w = np.atleast_2d(x) - p
    return np.linalg.norm(w - (w @ u)[:, None] * u, axis=1)


def _points(a, b, c) -> list[np.ndarray]:
    pts = [v.finite_array(n, val, last_dim=3) for n, val in (("A", a), ("B", b), ("C", c))]
    for n, p in zip("ABC", pts, strict=True):
        if p.shape != (3,):
            raise ParameterError(f"{n} must have shape (3,), got shape {p.shape}")
    return pts


def corner_angle(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> float:
    """Corner angle ``beta`` of the triangle ``ABC`` at ``B`` [rad].

    Parameters
    ----------
    a, b, c : array_like, shape (3,)
        Points ``A, B, C`` [m]; ``A != B != C``.

    Returns
    -------
    float
        ``beta`` in [0, pi].

    Raises
    ------
    ParameterError
        If a point is invalid or ``B`` coincides with ``A`` or ``C``.

    Notes
    -----
    Section 3.2 gives ``beta = acos((AB^2 + BC^2 - AC^2) / (2 AB BC))``;
    this evaluates the same angle as ``atan2(|u1 x u2|, u1 . u2)``, which
    keeps full precision near 0 and pi.
    """
    a, b, c = _points(a, b, c)
    _distinct(a, b, c)
    return angle_at(a, b, c)


def _frames(a, b, c):
    """Corner angles, unit bisectors and feet ``F`` of the bisectors on ``AC``, rows (n, 3)."""
    beta = angles_at(a, b, c)
    bad = np.flatnonzero(~((0.0 < beta) & (beta < math.pi)))
    if bad.size:
        k = int(bad[0])
        raise ParameterError(
            f"corner at B = {b[k].tolist()} has beta = {float(beta[k])!r} rad: a rounded corner "
            "needs 0 < beta < pi (collinear points need no arc, a reversal admits none)"
        )
    u1, u2 = _units(a - b), _units(c - b)
    bis = _units(u1 + u2)
    ac = np.linalg.norm(a - c, axis=1)
    c_hat = angles_at(b, c, a)
    # foot of the bisector on AC by the law of sines: CF = BC sin(beta/2) / sin(C + beta/2)
    cf = np.linalg.norm(c - b, axis=1) * np.sin(beta / 2) / np.sin(c_hat + beta / 2)
    f = c + (a - c) / ac[:, None] * cf[:, None]
    return beta, bis, f


def _units(a):
    """Rows of ``a`` over their lengths (:func:`~mk3s_control.planner.geometry.unit` of each)."""
    return a / np.linalg.norm(a, axis=1)[:, None]


def _distinct(a, b, c):
    if np.linalg.norm(a - b) == 0 or np.linalg.norm(c - b) == 0:
        raise ParameterError(f"B = {b.tolist()} must differ from A and C")


def chapter_corner(a: ArrayLike, b: ArrayLike, c: ArrayLike, rho: float) -> CornerGeometry:
    """Construct a corner as the chapter does, eq. (8) (Fig. 4).

    Parameters
    ----------
    a, b, c : array_like, shape (3,)
        Previous point ``A``, corner ``B`` and next point ``C`` [m].
    rho : float
        Error tolerance ``rho`` [m], > 0.

    Returns
    -------
    CornerGeometry
        ``variant="chapter"``.

    Raises
    ------
    ParameterError
        For invalid points, ``rho <= 0`` or ``beta`` not in (0, pi).

    Notes
    -----
    Section 3.2: ``A' = A + (A - C) eps_A' / AC`` with
    ``eps_A' = rho / sin(A)``; ``B' = B + (B - F) eps_B' / BF`` with
    ``eps_B' = rho / sin(beta/2)``; ``C' = C + (C - A) eps_C' / AC`` with
    ``eps_C' = rho / sin(C)``.  ``F`` is the foot of the bisector on
    ``AC``, at ``CF = BC sin(beta/2) / sin(C + beta/2)`` from ``C``.  (The
    printed ``eps_F = BC tan C tan(beta/2) / (tan C + tan(beta/2))``
    equals ``CF sin C``, the distance of ``F`` from ``BC``, not ``CF``; the
    tests show it.)  Radius eq. (8): ``r = 2 rho / (1 - sin(beta/2))``;
    ``R = B + rho / sin(beta/2)`` along the bisector; ``D, E`` at
    ``r / tan(beta/2) = (r + 2 rho / sin(beta/2)) cos(beta/2)`` from
    ``B'`` on ``B'A'`` and ``B'C'``.
    """
    a, b, c = _points(a, b, c)
    rho = v.positive_scalar("rho", rho)
    _distinct(a, b, c)
    return CornerGeometry.chapter(a, b, c, rho)


def tangent_corner(
    a: ArrayLike,
    b: ArrayLike,
    c: ArrayLike,
    rho: float,
    max_tangent_length: float = math.inf,
) -> CornerGeometry:
    """Arc tangent to the objective lines through the inner tolerance point ``R``.

    Parameters
    ----------
    a, b, c : array_like, shape (3,)
        Previous point ``A``, corner ``B`` and next point ``C`` [m].
    rho : float
        Error tolerance [m], > 0.
    max_tangent_length : float, default inf
        Upper bound on ``DB = EB`` [m]; the radius is reduced to
        ``max_tangent_length * tan(beta/2)`` when the full arc would not
        fit on the neighbouring segments.

    Returns
    -------
    CornerGeometry
        ``variant="tangent"``, with ``A' = A``, ``B' = B``, ``C' = C``.

    Raises
    ------
    ParameterError
        For invalid points, tolerance or bound, or ``beta`` not in (0, pi).

    Notes
    -----
    Eq. (8) applied to the inner half of the tolerance tube: the arc is
    tangent to ``AB`` and ``BC`` and, at full size, passes through
    ``R = B + bis rho / sin(beta/2)``, so ``r = rho / (1 - sin(beta/2))``.
    A reduced arc (``r`` smaller) stays inside the tolerance with maximum
    deviation ``r (1 - sin(beta/2)) < rho``; ``R`` is then its midpoint.
    ``D = B + r / tan(beta/2) (A - B)/AB``, likewise ``E``; the centre is
    ``B + bis r / sin(beta/2)``.  Departure from the chapter: see the
    module docstring.
    """
    a, b, c = _points(a, b, c)
    rho = v.positive_scalar("rho", rho)
    _distinct(a, b, c)
    max_tl = v.positive_scalar("max_tangent_length", max_tangent_length, allow_inf=True)
    return CornerGeometry.tangent(a, b, c, rho, max_tl)


def corner_sampling(
    radius: float, beta: float, speed: float, sample_time: float
) -> CornerSampling:
    """Compute the sampling angle, sample count and actual speed of an arc, eq. (9).

    Parameters
    ----------
    radius : float
        Arc radius ``r`` [m], > 0.
    beta : float
        Corner angle [rad], in (0, pi).
    speed : float
        Requested tangential speed ``v_t`` [m/s], > 0.
    sample_time : float
        ``t_s`` [s], > 0.

    Returns
    -------
    CornerSampling

    Raises
    ------
    ParameterError
        For a non-positive value or ``beta`` outside (0, pi).

    Notes
    -----
    Eq. (9): ``delta = v_t t_s / r``; ``N = ceil((pi - beta) / (2 delta))``
    (one half of the arc, docs/chapter.md#reading); ``delta' = (pi - beta) / (2 N)``.
    Moving ``delta'`` per sample gives the speed ``r delta' / t_s <= v_t``
    and the arc takes exactly ``2 N`` samples.
    """
    r = v.positive_scalar("radius", radius)
    beta = v.real_scalar("beta", beta)
    if not 0.0 < beta < math.pi:
        raise ParameterError(f"beta must be in (0, pi) rad, got {beta!r}")
    vt = v.positive_scalar("speed", speed)
    ts = v.sample_time("sample_time", sample_time)
    return CornerSampling.of(r, beta, vt, ts)


def arc_points(
    corner: CornerGeometry, phi: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, unit tangents and unit inward normals on the arc.

    Parameters
    ----------
    corner : CornerGeometry
        The corner.
    phi : array_like, shape (n,)
        Angles travelled from ``D`` [rad], in ``[0, pi - beta]``.

    Returns
    -------
    x : ndarray, shape (n, 3)
        Points ``M`` on the arc [m].
    tangent : ndarray, shape (n, 3)
        Unit tangents in the direction of travel (``D`` to ``E``).
    normal : ndarray, shape (n, 3)
        Unit vectors from the point towards the centre.

    Raises
    ------
    ParameterError
        If ``corner`` is not a :class:`CornerGeometry` or ``phi`` is not finite.

    Notes
    -----
    ``M = G + r (cos(phi) e1 + sin(phi) e2)`` with ``G`` the centre,
    ``e1 = (D - G)/r`` and ``e2`` the direction of travel at ``D``.  This is
    the chapter's ``M`` (``DM' = r tan(n delta')`` on the tangent at ``D``,
    ``M`` on ``GM'`` at distance ``r``) written without the tangent, which
    fails at ``n delta' = pi/2``.
    """
    if not isinstance(corner, CornerGeometry):
        raise ParameterError(f"corner must be a CornerGeometry, got {type(corner).__name__}")
    phi = np.atleast_1d(v.finite_array("phi", phi))
    return corner.arc.points(phi)


def walk(
    points: np.ndarray, corners: Sequence[CornerGeometry | None]
) -> tuple[StraightPiece | ArcPiece, ...]:
    """Walk the planned path: its pieces in order, ``line1, corner1, line2, ...``.

    Parameters
    ----------
    points : ndarray, shape (m, 3)
        The path's points [m] (the proposed planner's, after dropping
        collinear interior points).
    corners : sequence of CornerGeometry or None
        The ``m - 2`` corners, in order: a rounded corner, or None for a
        stop point (:func:`round_corners`).

    Returns
    -------
    tuple of StraightPiece and ArcPiece
        Line ``k`` from ``points[0]`` (``k = 0``), corner ``k - 1``'s ``E``
        or its vertex (a stop) to ``points[-1]`` (last line), corner ``k``'s
        ``D`` or its vertex; between them the arcs, ``corner<k+1>`` after
        ``line<k+1>``: ``2 m - 3`` pieces without stops, one less per stop
        (two lines meet at a stop's vertex).
    """
    n_seg = len(points) - 1
    out: list[StraightPiece | ArcPiece] = []
    for k in range(n_seg):
        before = corners[k - 1] if k > 0 else None
        after = corners[k] if k < n_seg - 1 else None
        p1 = points[k] if before is None else before.E
        p2 = points[k + 1] if after is None else after.D
        out.append(StraightPiece(f"line{k + 1}", p1, p2))
        if after is not None:
            out.append(ArcPiece(f"corner{k + 1}", after.arc))
    return tuple(out)
