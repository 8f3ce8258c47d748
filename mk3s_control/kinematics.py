"""Kinematics of the three-joint Performer MK-3s arm, eq. (1) and (2).

Angles are in rad, lengths in m.  Functions accept one configuration of
shape (3,) or many of shape (n, 3) and return arrays of the matching
shape.  The Jacobian is derived symbolically from eq. (1) by
:func:`mk3s_control.symbolic.jacobian_expr` and lambdified once, on first
use.
"""

from __future__ import annotations

import warnings
from functools import cache

import numpy as np

from . import validation as v
from .choices import ELBOWS
from .exceptions import ParameterError, SingularityError, SingularityWarning, UnreachableError
from .params import DEFAULT_LINK_LENGTHS

__all__ = [
    "forward_kinematics",
    "jacobian",
    "inverse_kinematics",
    "singularity_measure",
    "end_effector_velocity",
]

_ON_SINGULAR = ("warn", "raise", "ignore")


def _lengths(link_lengths) -> np.ndarray:
    return v.positive_vector("link_lengths", link_lengths, 3)


def forward_kinematics(q, link_lengths=DEFAULT_LINK_LENGTHS) -> np.ndarray:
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
    l1, l2, l3 = _lengths(link_lengths)
    t1, t2, t3 = q[..., 0], q[..., 1], q[..., 2]
    reach = l1 + l2 * np.sin(t2) + l3 * np.sin(t2 + t3)
    z = l2 * np.cos(t2) + l3 * np.cos(t2 + t3)
    return np.stack([reach * np.cos(t1), reach * np.sin(t1), z], axis=-1)


@cache
def _jacobian_function():
    """Lambdify the symbolic Jacobian once; each entry broadcast separately."""
    import sympy as sp

    from .symbolic import jacobian_expr, joint_symbols

    theta, lengths = joint_symbols()
    expr = jacobian_expr()
    return [
        [sp.lambdify((*theta, *lengths), expr[i, j], modules="numpy") for j in range(3)]
        for i in range(3)
    ]


def jacobian(q, link_lengths=DEFAULT_LINK_LENGTHS) -> np.ndarray:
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
    lengths = _lengths(link_lengths)
    funcs = _jacobian_function()
    args = (q[..., 0], q[..., 1], q[..., 2], *lengths)
    shape = q.shape[:-1]
    out = np.empty((*shape, 3, 3))
    for i in range(3):
        for j in range(3):
            out[..., i, j] = np.broadcast_to(funcs[i][j](*args), shape)
    return out


def singularity_measure(q, link_lengths=DEFAULT_LINK_LENGTHS) -> np.ndarray:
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
    (:func:`mk3s_control.symbolic.jacobian_det_expr`), so the measure is at
    most 1 and vanishes with the elbow straight or folded, or with the wrist
    on joint 1's axis.
    """
    q = v.finite_array("q", q, last_dim=3)
    l1, l2, l3 = _lengths(link_lengths)
    reach = l1 + l2 * np.sin(q[..., 1]) + l3 * np.sin(q[..., 1] + q[..., 2])
    return np.abs(l2 * l3 * np.sin(q[..., 2]) * reach) / (l2 * l3 * (l1 + l2 + l3))


def inverse_kinematics(
    x,
    link_lengths=DEFAULT_LINK_LENGTHS,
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
    l1, l2, l3 = _lengths(link_lengths)
    if elbow not in ELBOWS:
        raise ParameterError(f"elbow must be one of {ELBOWS}, got {elbow!r}")
    if on_singular not in _ON_SINGULAR:
        raise ParameterError(f"on_singular must be one of {_ON_SINGULAR}, got {on_singular!r}")
    singular_tol = v.positive_scalar("singular_tol", singular_tol)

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
    q = np.stack([t1, t2, t3], axis=-1)

    if on_singular != "ignore":
        # The wrist on joint 1's axis leaves theta1 undefined: count it as singular too.
        meas = singularity_measure(q, (l1, l2, l3))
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
    return q.reshape(x.shape)


def end_effector_velocity(q, qd, link_lengths=DEFAULT_LINK_LENGTHS) -> np.ndarray:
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
    return np.einsum("...ij,...j->...i", jacobian(q, link_lengths), qd)
