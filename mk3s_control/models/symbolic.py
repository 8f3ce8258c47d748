"""Symbolic derivations (sympy) behind the numeric models.

Nothing here runs at import time: :mod:`sympy` is imported inside each
function and every result is cached, so the first call pays for the
derivation and later calls are free.  The expressions are what the tests
compare with the chapter's printed equations and what the report renders.

Sign convention of the compensator
----------------------------------
The chapter prints eq. (16) with a leading minus.  With poles in the left
half plane that gives ``F(0) = -1``, which would invert the taught data.
The construction derived in :func:`goto_derivation` gives
``F(s) = +(a3 s^3 + a2 s^2 + a1 s + a0) / ((s - mu1)(s - mu2)(s - gamma))``
with exactly the printed ``a0..a3`` and ``F(0) = +1``.  The toolbox uses
this sign everywhere; the printed minus is a misprint (or the sign of the
compensator's output in the authors' block diagram, which is then
subtracted).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import sympy

__all__ = [
    "joint_symbols",
    "forward_kinematics_expr",
    "jacobian_expr",
    "chapter_jacobian_expr",
    "jacobian_det_expr",
    "servo_tf_expr",
    "chapter_eq3_tf_expr",
    "GotoDerivation",
    "goto_derivation",
    "chapter_goto_coefficients",
]


@cache
def joint_symbols() -> tuple[tuple[sympy.Symbol, ...], tuple[sympy.Symbol, ...]]:
    """Return the sympy symbols of the arm.

    Returns
    -------
    theta : tuple of 3 sympy.Symbol
        Joint angles ``theta1, theta2, theta3`` [rad], real.
    lengths : tuple of 3 sympy.Symbol
        Link lengths ``L1, L2, L3`` [m], positive.
    """
    import sympy as sp

    theta = sp.symbols("theta1:4", real=True)
    lengths = sp.symbols("L1:4", positive=True)
    return theta, lengths


@cache
def forward_kinematics_expr() -> sympy.Matrix:
    """Return eq. (1), the end-effector position, as a 3x1 sympy Matrix.

    Returns
    -------
    sympy.Matrix, shape (3, 1)
        ``(x, y, z)`` [m] in terms of :func:`joint_symbols`.

    Notes
    -----
    Eq. (1): ``x = [L1 + L2 sin t2 + L3 sin(t2 + t3)] cos t1``,
    ``y = [...] sin t1``, ``z = L2 cos t2 + L3 cos(t2 + t3)``.
    """
    import sympy as sp

    (t1, t2, t3), (l1, l2, l3) = joint_symbols()
    reach = l1 + l2 * sp.sin(t2) + l3 * sp.sin(t2 + t3)
    return sp.Matrix(
        [reach * sp.cos(t1), reach * sp.sin(t1), l2 * sp.cos(t2) + l3 * sp.cos(t2 + t3)]
    )


@cache
def jacobian_expr() -> sympy.Matrix:
    """Return the Jacobian ``J = d(x, y, z)/d(theta)`` derived from eq. (1).

    Returns
    -------
    sympy.Matrix, shape (3, 3)
        ``J[i, j] = d x_i / d theta_j`` [m/rad].

    Notes
    -----
    Eq. (2): ``xdot = J(theta) thetadot``.  The matrix is obtained by
    differentiating :func:`forward_kinematics_expr`, not typed in; the
    tests show it equals :func:`chapter_jacobian_expr`.
    """
    theta, _ = joint_symbols()
    return forward_kinematics_expr().jacobian(list(theta))


@cache
def chapter_jacobian_expr() -> sympy.Matrix:
    """Return the Jacobian exactly as printed in the chapter (section 2.1).

    Returns
    -------
    sympy.Matrix, shape (3, 3)
        The printed matrix, typed in for comparison only.
    """
    import sympy as sp

    (t1, t2, t3), (l1, l2, l3) = joint_symbols()
    s, c = sp.sin, sp.cos
    reach = l1 + l2 * s(t2) + l3 * s(t2 + t3)
    lever = l2 * c(t2) + l3 * c(t2 + t3)
    return sp.Matrix(
        [
            [-s(t1) * reach, c(t1) * lever, l3 * c(t1) * c(t2 + t3)],
            [c(t1) * reach, s(t1) * lever, l3 * s(t1) * c(t2 + t3)],
            [0, -l2 * s(t2) - l3 * s(t2 + t3), -l3 * s(t2 + t3)],
        ]
    )


@cache
def jacobian_det_expr() -> sympy.Expr:
    """Return ``det J`` simplified [m^3/rad^3].

    Notes
    -----
    ``det J = L2 L3 sin(theta3) [L1 + L2 sin theta2 + L3 sin(theta2 + theta3)]``:
    the arm is singular with the elbow stretched or folded (``sin theta3 = 0``)
    and with the wrist on the axis of joint 1 (radial reach zero).
    """
    import sympy as sp

    return sp.factor(sp.trigsimp(sp.expand_trig(jacobian_expr().det())))


@cache
def _servo_symbols():
    import sympy as sp

    s = sp.Symbol("s")
    kp, kv = sp.symbols("K_p K_v", positive=True)
    return s, kp, kv


@cache
def servo_tf_expr() -> sympy.Expr:
    """Return ``Theta(s)/U(s)`` derived from eq. (4) without saturation.

    Returns
    -------
    sympy.Expr
        ``Kp*Kv / (s^2 + Kv*s + Kp*Kv)``.

    Notes
    -----
    Eq. (4) in its linear region: ``thetadd = Kv*(Kp*(u - theta) - thetad)``.
    Laplace-transformed from rest it gives the expression above.  Eq. (3)
    of the chapter prints ``2*Kv*s`` instead; see :func:`chapter_eq3_tf_expr`.
    """
    import sympy as sp

    s, kp, kv = _servo_symbols()
    theta, u = sp.symbols("Theta U")
    ode = sp.Eq(s**2 * theta, kv * (kp * (u - theta) - s * theta))
    return sp.factor(sp.solve(ode, theta)[0] / u)


@cache
def chapter_eq3_tf_expr() -> sympy.Expr:
    """Return eq. (3) as printed: ``Kp*Kv / (s^2 + 2*Kv*s + Kp*Kv)``."""
    s, kp, kv = _servo_symbols()
    return kp * kv / (s**2 + 2 * kv * s + kp * kv)


@dataclass(frozen=True)
class GotoDerivation:
    """Result of the symbolic compensator derivation.

    Attributes
    ----------
    symbols : dict
        ``s, Kp, Kv, mu1, mu2, gamma`` as sympy symbols.
    k1, k2 : sympy.Expr
        State-feedback gains on position and estimated velocity.
    observer_gain : sympy.Expr
        Gain ``l`` of the reduced-order velocity observer.
    controller : sympy.Expr
        ``C(s) = V(s)/E(s)``, the observer-based controller.
    F : sympy.Expr
        The compensator ``U(s)/R(s)`` (taught data over realizable trajectory).
    T : sympy.Expr
        The tracking system ``G(s) F(s)`` after cancellation.
    a : tuple of 4 sympy.Expr
        ``a0, a1, a2, a3`` such that ``F = (a3 s^3 + ... + a0)/D(s)``.
    P, Q : sympy.Expr
        ``T = (P s + Q) / ((s - mu1)(s - mu2)(s - gamma))``.
    """

    symbols: dict
    k1: Any
    k2: Any
    observer_gain: Any
    controller: Any
    F: Any
    T: Any
    a: tuple
    P: Any
    Q: Any


@cache
def goto_derivation() -> GotoDerivation:
    """Derive the Goto feedforward compensator, eq. (16), from first principles.

    Returns
    -------
    GotoDerivation
        Gains, controller, ``F``, ``T`` and the coefficients ``a0..a3``.

    Notes
    -----
    Construction (Goto et al. 1997, as reconstructed for this project):

    1. Model the joint by eq. (4) in its linear region, state
       ``x = (theta, omega)``: ``theta' = omega``,
       ``omega' = -Kp Kv theta - Kv omega + Kp Kv v``.
    2. State feedback ``v = -k1 theta - k2 omega_hat`` places the
       regulator poles: ``det(sI - A + B K) = (s - mu1)(s - mu2)``.
    3. A reduced-order observer estimates ``omega`` from ``theta`` and ``v``
       with pole ``gamma``: ``z' = gamma omega_hat - Kp Kv theta + Kp Kv v``,
       ``omega_hat = z + l theta``, ``l = -(Kv + gamma)``.
    4. The observer-based controller ``C(s)`` is driven by the error
       ``e = r - theta_model`` between the reference (realizable
       trajectory) and the model's output, and its output is added to the
       reference: ``u = r + C(s) e``.  The model joint is driven by ``u``.

    The taught data is ``u``, so ``F = U/R = (1 + C)/(1 + G C)`` and the
    tracking system is ``T = G F``.  The closed loop ``1 + G C = 0`` has
    exactly the poles ``mu1, mu2, gamma`` and the numerator of ``F``
    contains the servo's denominator ``s^2 + Kv s + Kp Kv``, so ``F`` is a
    model inverse of eq. (4) followed by the first-order-over-third-order
    ``T``.  The coefficients come out equal to the printed eq. (16), with
    ``F(0) = +1`` (no leading minus).
    """
    import sympy as sp

    s, kp, kv = _servo_symbols()
    mu1, mu2, gamma = sp.symbols("mu1 mu2 gamma")
    a_mat = sp.Matrix([[0, 1], [-kp * kv, -kv]])
    b_vec = sp.Matrix([0, kp * kv])

    # 2. state feedback: match the characteristic polynomial coefficient-wise.
    k1, k2 = sp.symbols("k1 k2")
    char = (s * sp.eye(2) - a_mat + b_vec * sp.Matrix([[k1, k2]])).det()
    target = sp.expand((s - mu1) * (s - mu2))
    gains = sp.solve(sp.Poly(sp.expand(char - target), s).coeffs(), [k1, k2], dict=True)[0]
    k1_e, k2_e = sp.simplify(gains[k1]), sp.simplify(gains[k2])

    # 3. reduced-order observer of omega: error dynamics omega' - omega_hat' has pole
    #    a22 - l*a12 = gamma.
    l_obs = sp.solve(sp.Eq(a_mat[1, 1] - sp.Symbol("l") * a_mat[0, 1], gamma), sp.Symbol("l"))[0]

    # 4. controller from e = r - theta (the model output enters as y = -e).
    y, vv, z = sp.symbols("Y V Z")
    omega_hat = z + l_obs * y
    eqs = [
        sp.Eq(vv, -k1_e * y - k2_e * omega_hat),
        sp.Eq(s * z, gamma * omega_hat + a_mat[1, 0] * y + b_vec[1] * vv),
    ]
    sol = sp.solve(eqs, [vv, z], dict=True)[0]
    controller = sp.factor(sp.simplify(sol[vv] / (-y)))

    g_servo = servo_tf_expr()
    f_comp = sp.factor(sp.cancel((1 + controller) / (1 + g_servo * controller)))
    t_track = sp.factor(sp.cancel(g_servo * f_comp))

    den = sp.expand((s - mu1) * (s - mu2) * (s - gamma))
    num_f = sp.expand(sp.cancel(f_comp * den))
    coeffs = sp.Poly(num_f, s).all_coeffs()[::-1]  # a0, a1, a2, a3
    a = tuple(sp.simplify(c) for c in coeffs)
    num_t = sp.Poly(sp.expand(sp.cancel(t_track * den)), s).all_coeffs()
    p_coef, q_coef = (sp.simplify(c) for c in num_t)
    return GotoDerivation(
        symbols={"s": s, "Kp": kp, "Kv": kv, "mu1": mu1, "mu2": mu2, "gamma": gamma},
        k1=k1_e,
        k2=k2_e,
        observer_gain=sp.simplify(l_obs),
        controller=controller,
        F=f_comp,
        T=t_track,
        a=a,
        P=p_coef,
        Q=q_coef,
    )


@cache
def chapter_goto_coefficients() -> tuple[tuple[sympy.Expr, ...], int]:
    """Return ``a0..a3`` of eq. (16) and its leading sign, exactly as printed.

    Returns
    -------
    a : tuple of 4 sympy.Expr
        ``a0, a1, a2, a3`` as printed.
    sign : int
        The printed leading sign of eq. (16), ``-1``.
    """
    d = goto_derivation().symbols
    kp, kv, mu1, mu2, gamma = d["Kp"], d["Kv"], d["mu1"], d["mu2"], d["gamma"]
    brace = (kv + gamma) * (mu1 + mu2) + kv**2 + mu1 * mu2 + kv * gamma
    a0 = -mu1 * mu2 * gamma
    a1 = brace - mu1 * mu2 * gamma / kp
    a2 = brace / kp - mu1 * mu2 * gamma / (kp * kv)
    a3 = brace / (kp * kv)
    return (a0, a1, a2, a3), -1
