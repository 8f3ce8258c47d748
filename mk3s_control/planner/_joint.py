"""Private: Cartesian motion to joint motion through eq. (1), (2) and their derivative."""

from __future__ import annotations

import numpy as np

from ..kinematics import inverse_kinematics, jacobian

__all__: list[str] = []


def velocity_product(q, qd, link_lengths) -> np.ndarray:
    """``xdd - J(q) qdd``: the part of the end-effector acceleration due to ``qd`` alone.

    Parameters
    ----------
    q, qd : ndarray, shape (n, 3)
        Joint positions [rad] and velocities [rad/s].
    link_lengths : sequence of 3 float
        ``(L1, L2, L3)`` [m].

    Returns
    -------
    ndarray, shape (n, 3)
        ``dJ/dt qd`` [m/s^2], from differentiating eq. (1) twice.

    Notes
    -----
    With ``R = L1 + L2 sin t2 + L3 sin(t2 + t3)``, ``phi = t2 + t3`` and
    ``Rdot = L2 cos t2 t2' + L3 cos phi phi'``:
    ``h_x = -(L2 sin t2 t2'^2 + L3 sin phi phi'^2) cos t1 - 2 Rdot sin t1 t1' - R cos t1 t1'^2``,
    ``h_y = -(L2 sin t2 t2'^2 + L3 sin phi phi'^2) sin t1 + 2 Rdot cos t1 t1' - R sin t1 t1'^2``,
    ``h_z = -L2 cos t2 t2'^2 - L3 cos phi phi'^2``.
    """
    l1, l2, l3 = link_lengths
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


def unwrap_to(q, theta1_ref) -> np.ndarray:
    """Shift ``theta1`` by multiples of 2 pi to within pi of ``theta1_ref`` (in place)."""
    q[:, 0] = theta1_ref + np.mod(q[:, 0] - theta1_ref + np.pi, 2 * np.pi) - np.pi
    return q


def cartesian_to_joint(x, xd, xdd, link_lengths, elbow, theta1_ref):
    """Joint position, velocity and acceleration of a Cartesian motion.

    Parameters
    ----------
    x, xd, xdd : ndarray, shape (n, 3)
        End-effector position [m], velocity [m/s], acceleration [m/s^2].
    link_lengths : sequence of 3 float
        ``(L1, L2, L3)`` [m].
    elbow : {"up", "down"}
        Inverse-kinematics branch.
    theta1_ref : float
        ``theta1`` is unwrapped to within pi of this value [rad].

    Returns
    -------
    q, qd, qdd : ndarray, shape (n, 3)
        ``q = IK(x)``, ``qd = J^-1 xd`` (eq. 2), ``qdd = J^-1 (xdd - Jdot qd)``.
    """
    q = inverse_kinematics(x, link_lengths, elbow=elbow, on_singular="ignore")
    q = unwrap_to(np.atleast_2d(q).copy(), theta1_ref)
    jac = jacobian(q, link_lengths)
    qd = np.linalg.solve(jac, xd[..., None])[..., 0]
    qdd = np.linalg.solve(jac, (xdd - velocity_product(q, qd, link_lengths))[..., None])[..., 0]
    return q, qd, qdd
