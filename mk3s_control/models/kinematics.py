"""Kinematics of the three-joint Performer MK-3s arm, eq. (1) and (2).

Angles are in rad, lengths in m.  Functions accept one configuration of
shape (3,) or many of shape (n, 3) and return arrays of the matching
shape.  The Jacobian is derived symbolically from eq. (1) by
:func:`mk3s_control.models.symbolic.jacobian_expr` and lambdified once, on first
use.

The module functions validate their arguments; :class:`Arm` holds link
lengths validated once and evaluates the same formulas on arrays its
callers have already checked (the planner and the closed loop build one
``Arm`` per problem and call its methods in their inner loops).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.choices import ELBOWS
from mk3s_control.exceptions import (
    ParameterError,
    SingularityError,
    SingularityWarning,
    UnreachableError,
)
from mk3s_control.params import DEFAULT_LINK_LENGTHS, RobotParams, built

__all__ = [
    "Arm",
    "forward_kinematics",
    "jacobian",
    "inverse_kinematics",
    "singularity_measure",
    "end_effector_velocity",
    "unwrap_theta1",
]

_ON_SINGULAR = ("warn", "raise", "ignore")


@dataclass(frozen=True)
class Arm:
    """The arm's kinematics, eq. (1), (2) and their derivatives, for validated link lengths.

    Parameters
    ----------
    link_lengths : array_like, shape (3,), default (0.10, 0.25, 0.25)
        ``(L1, L2, L3)`` [m], finite and positive (checked once, here).

    Raises
    ------
    ParameterError
        If a link length is not finite and positive.

    Notes
    -----
    The methods do **not** validate their array arguments: they take float
    arrays of the documented shapes, finite, as the module functions
    (:func:`forward_kinematics`, :func:`jacobian`, ...) pass them after
    checking, or as the planner computes them.  Use the module functions
    for user input.

    Examples
    --------
    >>> Arm().forward(np.zeros(3))
    array([0.1, 0. , 0.5])
    """

    link_lengths: tuple = DEFAULT_LINK_LENGTHS

    def __post_init__(self) -> None:
        lengths = v.positive_vector("link_lengths", self.link_lengths, 3)
        object.__setattr__(self, "link_lengths", tuple(float(x) for x in lengths))

    @classmethod
    def of(cls, link_lengths: Arm | RobotParams | ArrayLike) -> Arm:
        """Return ``link_lengths`` itself if it is an :class:`Arm`, else ``Arm(link_lengths)``.

        Parameters
        ----------
        link_lengths : Arm, RobotParams or array_like, shape (3,)
            An arm; a validated robot, whose link lengths are taken as they
            are (not checked again); or ``(L1, L2, L3)`` [m] to validate.

        Returns
        -------
        Arm
        """
        if isinstance(link_lengths, Arm):
            return link_lengths
        if isinstance(link_lengths, RobotParams):
            return built(cls, link_lengths=link_lengths.link_lengths)
        # the field is the validated tuple; __post_init__ converts any array_like to it
        return cls(link_lengths)  # type: ignore[arg-type]

    def forward(self, q: np.ndarray) -> np.ndarray:
        """End-effector position of eq. (1).

        Parameters
        ----------
        q : ndarray, shape (3,) or (n, 3)
            Joint angles [rad].

        Returns
        -------
        ndarray, shape like ``q``
            ``(x, y, z)`` [m].
        """
        l1, l2, l3 = self.link_lengths
        t1, t2, t3 = q[..., 0], q[..., 1], q[..., 2]
        reach = l1 + l2 * np.sin(t2) + l3 * np.sin(t2 + t3)
        z = l2 * np.cos(t2) + l3 * np.cos(t2 + t3)
        return np.stack([reach * np.cos(t1), reach * np.sin(t1), z], axis=-1)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Jacobian ``J(theta)`` of eq. (2).

        Parameters
        ----------
        q : ndarray, shape (3,) or (n, 3)
            Joint angles [rad].

        Returns
        -------
        ndarray, shape (3, 3) or (n, 3, 3)
            ``d x_i / d theta_j`` [m/rad].
        """
        entries = _jacobian_function()(q[..., 0], q[..., 1], q[..., 2], *self.link_lengths)
        out = np.empty((*q.shape[:-1], 3, 3))
        for k, val in enumerate(entries):
            out[..., k // 3, k % 3] = val  # the assignment broadcasts constant entries
        return out

    def velocity(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """End-effector velocity ``xdot = J(q) qd`` of eq. (2).

        Parameters
        ----------
        q, qd : ndarray, shape (3,) or (n, 3)
            Joint angles [rad] and velocities [rad/s].

        Returns
        -------
        ndarray, shape like ``q``
            Velocity [m/s].
        """
        return np.einsum("...ij,...j->...i", self.jacobian(q), qd)

    def speed(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """End-effector speed ``|J(q) qd|`` of eq. (2).

        Parameters
        ----------
        q, qd : ndarray, shape (n, 3)
            Joint angles [rad] and velocities [rad/s].

        Returns
        -------
        ndarray, shape (n,)
            Speed [m/s].
        """
        v = self.velocity(q, qd)
        return np.sqrt(np.einsum("ij,ij->i", v, v))

    def singularity_measure(self, q: np.ndarray) -> np.ndarray:
        """Normalised ``|det J|`` in [0, 1] (see :func:`singularity_measure`).

        Parameters
        ----------
        q : ndarray, shape (3,) or (n, 3)
            Joint angles [rad].

        Returns
        -------
        float or ndarray, shape (n,)
            ``|det J| / (L2 L3 (L1 + L2 + L3))``.
        """
        l1, l2, l3 = self.link_lengths
        reach = l1 + l2 * np.sin(q[..., 1]) + l3 * np.sin(q[..., 1] + q[..., 2])
        return np.abs(l2 * l3 * np.sin(q[..., 2]) * reach) / (l2 * l3 * (l1 + l2 + l3))

    def inverse(self, x: np.ndarray, elbow: str = "up") -> np.ndarray:
        """Closed-form inverse of eq. (1) (see :func:`inverse_kinematics`), no singularity check.

        Parameters
        ----------
        x : ndarray, shape (3,) or (n, 3)
            End-effector positions [m].
        elbow : {"up", "down"}, default "up"
            Elbow branch.

        Returns
        -------
        ndarray, shape like ``x``
            Joint angles [rad].

        Raises
        ------
        UnreachableError
            If a point is outside the reachable workspace.
        """
        l1, l2, l3 = self.link_lengths
        pts = np.atleast_2d(x)
        a = np.hypot(pts[:, 0], pts[:, 1]) - l1
        z = pts[:, 2]
        d2 = a * a + z * z
        c3 = (d2 - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
        slack = 1e-12
        bad = np.flatnonzero((c3 > 1.0 + slack) | (c3 < -1.0 - slack))
        if bad.size:
            k = int(bad[0])
            raise UnreachableError(
                f"x[{k}] = {pts[k].tolist()} is unreachable: its distance from the shoulder is "
                f"{np.sqrt(d2[k]):.6g} m, outside [{abs(l2 - l3):.6g}, {l2 + l3:.6g}] m"
                + (f" ({bad.size} unreachable points in all)" if bad.size > 1 else "")
            )
        t3 = np.arccos(np.clip(c3, -1.0, 1.0))
        if elbow == "down":
            t3 = -t3
        t2 = np.arctan2(a, z) - np.arctan2(l3 * np.sin(t3), l2 + l3 * np.cos(t3))
        t1 = np.arctan2(pts[:, 1], pts[:, 0])
        return np.stack([t1, t2, t3], axis=-1).reshape(np.shape(x))

    def velocity_product(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``xdd - J(q) qdd``: the part of the end-effector acceleration due to ``qd`` alone.

        Parameters
        ----------
        q, qd : ndarray, shape (n, 3)
            Joint positions [rad] and velocities [rad/s].

        Returns
        -------
        ndarray, shape (n, 3)
            ``dJ/dt qd`` [m/s^2], from differentiating eq. (1) twice.

        Notes
        -----
        With ``R = L1 + L2 sin t2 + L3 sin(t2 + t3)``, ``phi = t2 + t3`` and
        ``Rdot = L2 cos t2 t2' + L3 cos phi phi'``:
        with ``S = L2 sin t2 t2'^2 + L3 sin phi phi'^2``:
        ``h_x = -S cos t1 - 2 Rdot sin t1 t1' - R cos t1 t1'^2``,
        ``h_y = -S sin t1 + 2 Rdot cos t1 t1' - R sin t1 t1'^2``,
        ``h_z = -L2 cos t2 t2'^2 - L3 cos phi phi'^2``.
        """
        l1, l2, l3 = self.link_lengths
        t1, t2, t3 = q[:, 0], q[:, 1], q[:, 2]
        w1, w2, w3 = qd[:, 0], qd[:, 1], qd[:, 2]
        phi, wphi = t2 + t3, w2 + w3
        s1, c1, s2, c2 = np.sin(t1), np.cos(t1), np.sin(t2), np.cos(t2)
        sp, cp = np.sin(phi), np.cos(phi)
        reach = l1 + l2 * s2 + l3 * sp
        reach_d = l2 * c2 * w2 + l3 * cp * wphi
        reach_dd = -(l2 * s2 * w2**2 + l3 * sp * wphi**2)
        hx = reach_dd * c1 - 2 * reach_d * s1 * w1 - reach * c1 * w1**2
        hy = reach_dd * s1 + 2 * reach_d * c1 * w1 - reach * s1 * w1**2
        hz = -l2 * c2 * w2**2 - l3 * cp * wphi**2
        return np.stack([hx, hy, hz], axis=-1)

    def joint_motion(
        self, x: np.ndarray, xd: np.ndarray, xdd: np.ndarray, elbow: str, theta1_ref: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint position, velocity and acceleration of a Cartesian motion.

        Parameters
        ----------
        x, xd, xdd : ndarray, shape (n, 3)
            End-effector position [m], velocity [m/s], acceleration [m/s^2]
            (or, with arc length ``s`` in the role of time, ``x(s)``,
            ``dx/ds`` [-], ``d2x/ds2`` [1/m]).
        elbow : {"up", "down"}
            Inverse-kinematics branch.
        theta1_ref : float
            ``theta1`` is unwrapped to within pi of this value [rad].

        Returns
        -------
        q, qd, qdd : ndarray, shape (n, 3)
            ``q = IK(x)``, ``qd = J^-1 xd`` (eq. 2), ``qdd = J^-1 (xdd - Jdot qd)``.
        """
        q = unwrap_theta1(np.atleast_2d(self.inverse(x, elbow)).copy(), theta1_ref)
        jac = self.jacobian(q)
        qd = _solve3(jac, xd)
        qdd = _solve3(jac, xdd - self.velocity_product(q, qd))
        return q, qd, qdd

    def joint_motions(
        self,
        x: np.ndarray,
        xd: np.ndarray,
        xdd: np.ndarray,
        elbow: str,
        theta1_ref: np.ndarray,
        lengths: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`joint_motion` of consecutive runs of rows (the pieces of a plan), all at once.

        Parameters
        ----------
        x, xd, xdd : ndarray, shape (n, 3)
            The runs' Cartesian motions, one after the other (as :meth:`joint_motion`).
        elbow : {"up", "down"}
            Inverse-kinematics branch.
        theta1_ref : ndarray, shape (m,)
            Each run's reference for ``theta1`` [rad].
        lengths : ndarray of int, shape (m,)
            Rows of each run, >= 1, summing to ``n``.

        Returns
        -------
        q, qd, qdd : ndarray, shape (n, 3)
            The same floats as :meth:`joint_motion` of each run: the row-wise
            operations are the same, and each run's 3x3 systems are solved
            as it would solve them alone (pivoting below 256 rows).

        Raises
        ------
        UnreachableError
            If a point is outside the workspace (named by its row of ``x``).
        """
        ref = np.repeat(np.asarray(theta1_ref, dtype=float), lengths)
        q = unwrap_theta1(np.atleast_2d(self.inverse(x, elbow)).copy(), ref)
        jac = self.jacobian(q)
        small = np.repeat(np.asarray(lengths) < _ADJUGATE_FROM, lengths)
        qd = _solve3(jac, xd, small)
        qdd = _solve3(jac, xdd - self.velocity_product(q, qd), small)
        return q, qd, qdd


#: From this many points on, the 3x3 systems are solved by the adjugate (vectorised), which
#: beats LAPACK's per-matrix calls; below, LAPACK's pivoting is as fast.
_ADJUGATE_FROM = 256


def _solve3(a, b, pivot=None):
    """Solve ``a x = b`` for stacks of 3x3 ``a`` (n, 3, 3) and ``b`` (n, 3).

    ``pivot`` (bool, shape (n,)) says which rows LAPACK solves; default all below
    :data:`_ADJUGATE_FROM` rows, none from it on.
    """
    if pivot is None:
        pivot = np.full(1, a.shape[0] < _ADJUGATE_FROM)  # one flag for all rows
    if pivot.all():
        return np.linalg.solve(a, b[..., None])[..., 0]
    if not pivot.any():
        return _adjugate_solve(a, b)
    out = np.empty(b.shape)
    out[pivot] = np.linalg.solve(a[pivot], b[pivot][..., None])[..., 0]
    out[~pivot] = _adjugate_solve(a[~pivot], b[~pivot])
    return out


def _adjugate_solve(a, b):
    """Solve ``a x = b`` for stacks of 3x3 systems by the adjugate (vectorised)."""
    a00, a01, a02 = a[:, 0, 0], a[:, 0, 1], a[:, 0, 2]
    a10, a11, a12 = a[:, 1, 0], a[:, 1, 1], a[:, 1, 2]
    a20, a21, a22 = a[:, 2, 0], a[:, 2, 1], a[:, 2, 2]
    c00, c01, c02 = a11 * a22 - a12 * a21, a12 * a20 - a10 * a22, a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    x0 = c00 * b0 + (a02 * a21 - a01 * a22) * b1 + (a01 * a12 - a02 * a11) * b2
    x1 = c01 * b0 + (a00 * a22 - a02 * a20) * b1 + (a02 * a10 - a00 * a12) * b2
    x2 = c02 * b0 + (a01 * a20 - a00 * a21) * b1 + (a00 * a11 - a01 * a10) * b2
    return np.stack([x0, x1, x2], axis=-1) / det[:, None]


def unwrap_theta1(q: np.ndarray, theta1_ref: float | np.ndarray) -> np.ndarray:
    """Shift ``theta1`` by multiples of 2 pi to within pi of ``theta1_ref``, in place.

    Parameters
    ----------
    q : ndarray, shape (n, 3)
        Joint angles [rad]; column 0 is changed in place.
    theta1_ref : float or ndarray, shape (n,)
        Reference angle [rad] (one per row, or one for all).

    Returns
    -------
    ndarray, shape (n, 3)
        ``q`` itself.
    """
    q[:, 0] = theta1_ref + np.mod(q[:, 0] - theta1_ref + np.pi, 2 * np.pi) - np.pi
    return q


def forward_kinematics(q: ArrayLike, link_lengths: ArrayLike = DEFAULT_LINK_LENGTHS) -> np.ndarray:
    """End-effector position of eq. (1).

    Parameters
    ----------
    q : array_like, shape (3,) or (n, 3)
        Joint angles ``(theta1, theta2, theta3)`` [rad].
    link_lengths : array_like, shape (3,), default (0.10, 0.25, 0.25)
        ``(L1, L2, L3)`` [m] (the default is an assumption, see
        :class:`~mk3s_control.params.RobotParams`).

    Returns
    -------
    ndarray, shape like ``q``
        End-effector position ``(x, y, z)`` [m].

    Raises
    ------
    ParameterError
        If ``q`` is not finite or has the wrong shape, or a link length is
        not positive.

    Notes
    -----
    Eq. (1): ``x = [L1 + L2 sin t2 + L3 sin(t2 + t3)] cos t1``,
    ``y = [L1 + L2 sin t2 + L3 sin(t2 + t3)] sin t1``,
    ``z = L2 cos t2 + L3 cos(t2 + t3)``.

    Examples
    --------
    >>> forward_kinematics([0.0, 0.0, 0.0])
    array([0.1, 0. , 0.5])
    """
    q = v.finite_array("q", q, last_dim=3)
    return Arm.of(link_lengths).forward(q)


@cache
def _jacobian_function():
    """Lambdify the symbolic Jacobian once: its nine entries, row by row, in one function.

    ``cse=True`` evaluates the sines and cosines they share once per call.
    """
    import sympy as sp

    from mk3s_control.models.symbolic import jacobian_expr, joint_symbols

    theta, lengths = joint_symbols()
    expr = jacobian_expr()
    entries = [expr[i, j] for i in range(3) for j in range(3)]
    return sp.lambdify((*theta, *lengths), entries, modules="numpy", cse=True)


def jacobian(q: ArrayLike, link_lengths: ArrayLike = DEFAULT_LINK_LENGTHS) -> np.ndarray:
    """Jacobian ``J(theta)`` of eq. (2), derived symbolically from eq. (1).

    Parameters
    ----------
    q : array_like, shape (3,) or (n, 3)
        Joint angles [rad].
    link_lengths : array_like, shape (3,)
        ``(L1, L2, L3)`` [m].

    Returns
    -------
    ndarray, shape (3, 3) or (n, 3, 3)
        ``J[..., i, j] = d x_i / d theta_j`` [m/rad].

    Raises
    ------
    ParameterError
        If ``q`` or ``link_lengths`` are invalid.

    Notes
    -----
    Eq. (2): ``xdot = J(theta) thetadot``.  The sympy derivation runs on
    the first call (about a second) and is cached for the session.
    """
    q = v.finite_array("q", q, last_dim=3)
    return Arm.of(link_lengths).jacobian(q)


def singularity_measure(
    q: ArrayLike, link_lengths: ArrayLike = DEFAULT_LINK_LENGTHS
) -> np.ndarray:
    """Normalised ``|det J|`` in [0, 1]: 0 at a singularity.

    Parameters
    ----------
    q : array_like, shape (3,) or (n, 3)
        Joint angles [rad].
    link_lengths : array_like, shape (3,)
        ``(L1, L2, L3)`` [m].

    Returns
    -------
    float or ndarray, shape (n,)
        ``|det J| / (L2 L3 (L1 + L2 + L3))``.

    Notes
    -----
    ``det J = L2 L3 sin(theta3) [L1 + L2 sin theta2 + L3 sin(theta2 + theta3)]``
    (:func:`mk3s_control.models.symbolic.jacobian_det_expr`), so the measure is at
    most 1 and vanishes with the elbow straight or folded, or with the wrist
    on joint 1's axis.
    """
    q = v.finite_array("q", q, last_dim=3)
    return Arm.of(link_lengths).singularity_measure(q)


def inverse_kinematics(
    x: ArrayLike,
    link_lengths: ArrayLike = DEFAULT_LINK_LENGTHS,
    *,
    elbow: str = "up",
    singular_tol: float = 1e-3,
    on_singular: str = "warn",
) -> np.ndarray:
    """Closed-form inverse of eq. (1).

    Parameters
    ----------
    x : array_like, shape (3,) or (n, 3)
        End-effector positions ``(x, y, z)`` [m].
    link_lengths : array_like, shape (3,)
        ``(L1, L2, L3)`` [m].
    elbow : {"up", "down"}, keyword-only
        Elbow branch: ``"up"`` gives ``theta3 >= 0`` (elbow above the line
        from shoulder to wrist for the usual forward-reaching poses),
        ``"down"`` gives ``theta3 <= 0``.
    singular_tol : float, keyword-only, default 1e-3
        Threshold on :func:`singularity_measure` below which a solution is
        called near-singular.
    on_singular : {"warn", "raise", "ignore"}, keyword-only
        What to do for near-singular solutions: emit a
        :class:`~mk3s_control.exceptions.SingularityWarning`, raise a
        :class:`~mk3s_control.exceptions.SingularityError`, or nothing.

    Returns
    -------
    ndarray, shape like ``x``
        Joint angles [rad], ``theta1 = atan2(y, x)`` in (-pi, pi] with the
        wrist in front of joint 1's axis, ``theta2`` from the vertical.

    Raises
    ------
    UnreachableError
        If a point is farther than ``L2 + L3`` or closer than ``|L2 - L3|``
        from the shoulder; the message names the first such point.
    ParameterError
        If an argument is invalid.

    Notes
    -----
    With ``a = sqrt(x^2 + y^2) - L1`` and ``d^2 = a^2 + z^2``:
    ``cos theta3 = (d^2 - L2^2 - L3^2) / (2 L2 L3)``,
    ``theta2 = atan2(a, z) - atan2(L3 sin theta3, L2 + L3 cos theta3)``.
    This inverts eq. (1) on the branch with non-negative radial reach.

    Examples
    --------
    >>> q = inverse_kinematics([0.35, 0.0, 0.10])
    >>> bool(np.allclose(forward_kinematics(q), [0.35, 0.0, 0.10]))
    True
    """
    x = v.finite_array("x", x, last_dim=3)
    arm = Arm.of(link_lengths)
    if elbow not in ELBOWS:
        raise ParameterError(f"elbow must be one of {ELBOWS}, got {elbow!r}")
    if on_singular not in _ON_SINGULAR:
        raise ParameterError(f"on_singular must be one of {_ON_SINGULAR}, got {on_singular!r}")
    singular_tol = v.positive_scalar("singular_tol", singular_tol)
    q = arm.inverse(x, elbow)
    if on_singular != "ignore":
        # The wrist on joint 1's axis leaves theta1 undefined: count it as singular too.
        pts = np.atleast_2d(x)
        meas = arm.singularity_measure(np.atleast_2d(q))
        near = np.flatnonzero((meas < singular_tol) | (np.hypot(pts[:, 0], pts[:, 1]) < 1e-12))
        if near.size:
            k = int(near[0])
            msg = (
                f"x[{k}] = {pts[k].tolist()} is near a singularity: normalised |det J| = "
                f"{meas[k]:.3g} < singular_tol = {singular_tol:g}"
                + (f" ({near.size} such points)" if near.size > 1 else "")
            )
            if on_singular == "raise":
                raise SingularityError(msg)
            warnings.warn(msg, SingularityWarning, stacklevel=2)
    return q


def end_effector_velocity(
    q: ArrayLike, qd: ArrayLike, link_lengths: ArrayLike = DEFAULT_LINK_LENGTHS
) -> np.ndarray:
    """Cartesian velocity ``xdot = J(theta) thetadot`` of eq. (2).

    Parameters
    ----------
    q : array_like, shape (3,) or (n, 3)
        Joint angles [rad].
    qd : array_like, same shape as ``q``
        Joint velocities [rad/s].
    link_lengths : array_like, shape (3,)
        ``(L1, L2, L3)`` [m].

    Returns
    -------
    ndarray, shape like ``q``
        End-effector velocity [m/s].

    Raises
    ------
    ParameterError
        If the shapes differ or a value is not finite.
    """
    q = v.finite_array("q", q, last_dim=3)
    qd = v.finite_array("qd", qd, last_dim=3)
    if qd.shape != q.shape:
        raise ParameterError(f"qd must have the shape of q {q.shape}, got {qd.shape}")
    return Arm.of(link_lengths).velocity(q, qd)
