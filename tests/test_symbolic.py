"""Symbolic proofs of the misprints docs/chapter.md settles (exact, no tolerances)."""

import sympy as sp

from mk3s_control.models import symbolic as S


def test_jacobian_equals_the_chapters_printed_matrix():
    diff = sp.simplify(S.jacobian_expr() - S.chapter_jacobian_expr())
    assert diff == sp.zeros(3, 3)


def test_jacobian_is_derived_not_typed():
    # the derived matrix is the jacobian of eq. (1) with respect to theta
    theta, _ = S.joint_symbols()
    fk = S.forward_kinematics_expr()
    for i in range(3):
        for j in range(3):
            assert sp.simplify(S.jacobian_expr()[i, j] - sp.diff(fk[i], theta[j])) == 0


def test_jacobian_determinant():
    (t1, t2, t3), (l1, l2, l3) = S.joint_symbols()
    expected = l2 * l3 * sp.sin(t3) * (l1 + l2 * sp.sin(t2) + l3 * sp.sin(t2 + t3))
    assert sp.simplify(S.jacobian_det_expr() - expected) == 0


def test_eq4_gives_kv_not_2kv_and_eq3_disagrees():
    sym = S.goto_derivation().symbols
    s, kp, kv = sym["s"], sym["Kp"], sym["Kv"]
    g4 = S.servo_tf_expr()
    assert sp.simplify(g4 - kp * kv / (s**2 + kv * s + kp * kv)) == 0
    diff = sp.factor(sp.simplify(g4 - S.chapter_eq3_tf_expr()))
    # the difference vanishes only for Kv*s = 0: eq. (3) and (4) are different systems
    assert diff != 0
    assert sp.simplify(diff.subs(kv, 0)) == 0


def test_compensator_cancels_the_eq4_servo_not_the_eq3_one():
    d = S.goto_derivation()
    s, kp, kv = d.symbols["s"], d.symbols["Kp"], d.symbols["Kv"]
    a, _ = S.chapter_goto_coefficients()
    num = sum(c * s**k for k, c in enumerate(a))
    _, rem4 = sp.div(sp.Poly(sp.expand(num * kp * kv), s), sp.Poly(s**2 + kv * s + kp * kv, s))
    _, rem3 = sp.div(sp.Poly(sp.expand(num * kp * kv), s), sp.Poly(s**2 + 2 * kv * s + kp * kv, s))
    assert rem4.is_zero
    assert not sp.simplify(rem3.as_expr()) == 0


def test_derived_coefficients_equal_printed_eq16_term_by_term():
    derived = S.goto_derivation().a
    printed, sign = S.chapter_goto_coefficients()
    for k in range(4):
        assert sp.simplify(derived[k] - printed[k]) == 0, f"a{k}"
    # the printed leading minus: the derivation gives +N/D, the chapter prints -N/D
    assert sign == -1
    d = S.goto_derivation()
    s = d.symbols["s"]
    den = (s - d.symbols["mu1"]) * (s - d.symbols["mu2"]) * (s - d.symbols["gamma"])
    f_printed = sign * sum(c * s**k for k, c in enumerate(printed)) / den
    assert sp.simplify(d.F + f_printed) == 0


def test_dc_gain_is_plus_one_with_the_settled_sign_and_minus_one_as_printed():
    d = S.goto_derivation()
    s = d.symbols["s"]
    assert sp.simplify(d.F.subs(s, 0)) == 1
    printed, sign = S.chapter_goto_coefficients()
    den0 = (-d.symbols["mu1"]) * (-d.symbols["mu2"]) * (-d.symbols["gamma"])
    assert sp.simplify(sign * printed[0] / den0) == -1


def test_tracking_system_has_the_settled_form():
    d = S.goto_derivation()
    s, kv = d.symbols["s"], d.symbols["Kv"]
    mu1, mu2, g = d.symbols["mu1"], d.symbols["mu2"], d.symbols["gamma"]
    p = (kv + g) * (mu1 + mu2) + kv**2 + mu1 * mu2 + kv * g
    q = -mu1 * mu2 * g
    assert sp.simplify(d.P - p) == 0 and sp.simplify(d.Q - q) == 0
    assert sp.simplify(d.T - (p * s + q) / ((s - mu1) * (s - mu2) * (s - g))) == 0
    # closed-loop poles of the construction: 1 + G C = 0 has roots mu1, mu2, gamma
    g_servo = S.servo_tf_expr()
    char = sp.factor(sp.cancel(sp.together(1 + g_servo * d.controller)))
    num, _ = sp.fraction(char)
    monic = sp.Poly(num, s).monic().as_expr()
    assert sp.simplify(monic - sp.expand((s - mu1) * (s - mu2) * (s - g))) == 0


def test_state_feedback_places_the_regulator_poles():
    d = S.goto_derivation()
    s, kp, kv = d.symbols["s"], d.symbols["Kp"], d.symbols["Kv"]
    a = sp.Matrix([[0, 1], [-kp * kv, -kv]])
    b = sp.Matrix([0, kp * kv])
    char = (s * sp.eye(2) - a + b * sp.Matrix([[d.k1, d.k2]])).det()
    target = (s - d.symbols["mu1"]) * (s - d.symbols["mu2"])
    assert sp.simplify(sp.expand(char - target)) == 0
    assert sp.simplify(a[1, 1] - d.observer_gain * a[0, 1] - d.symbols["gamma"]) == 0


def test_results_are_cached():
    assert S.goto_derivation() is S.goto_derivation()
    assert S.jacobian_expr() is S.jacobian_expr()
