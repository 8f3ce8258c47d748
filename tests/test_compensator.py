"""Frequency-domain and time-domain properties of the Goto compensator, eq. (16)."""

import control
import numpy as np
import pytest
import sympy as sp
from conftest import GAINS, POLES

from mk3s_control import (
    ParameterError,
    compensate,
    goto_coefficients,
    goto_compensator,
    residual_lag,
    servo_tf,
    tracking_tf,
)
from mk3s_control.models import symbolic as S
from mk3s_control.models.frequency import flat_bandwidth, group_delay

BAND = np.linspace(1.0, 10.0, 91)  # rad/s, the band named in the issue


def pole_zero_group_delay(sys, w):
    """Group delay from pole and zero locations: sum over poles minus sum over zeros of
    -Re(p) / ((w - Im p)^2 + Re(p)^2).  Independent of analysis.group_delay."""

    def part(roots):
        return sum(-r.real / ((w - r.imag) ** 2 + r.real**2) for r in roots)

    return part(sys.poles()) - part(sys.zeros())


def test_chapter_numbers():
    # hand-checkable (docs/chapter.md#eq3): P = 23025, Q = 720000, zero at -Q/P ~ -31.3 rad/s,
    # residual lag (c1 - P)/Q = (27600 - 23025)/720000 = 6.35 ms against 1/Kp = 66.7 ms
    c = goto_coefficients(15, 15, -60, -60, -200)
    assert (c.P, c.Q) == (23025.0, 720000.0)
    assert tracking_tf(15, 15).zeros()[0].real == pytest.approx(-720000 / 23025)
    assert residual_lag(15, 15) == pytest.approx(4575 / 720000)


@pytest.mark.parametrize("kp, kv", GAINS)
@pytest.mark.parametrize("poles", POLES)
def test_numeric_coefficients_equal_the_symbolic_derivation(kp, kv, poles):
    d = S.goto_derivation()
    sym = d.symbols
    subs = {
        sym["Kp"]: kp,
        sym["Kv"]: kv,
        sym["mu1"]: poles[0],
        sym["mu2"]: poles[1],
        sym["gamma"]: poles[2],
    }
    c = goto_coefficients(kp, kv, *poles)
    derived = [complex(sp.N(a.subs(subs))) for a in d.a]
    np.testing.assert_allclose([c.a0, c.a1, c.a2, c.a3], derived, rtol=1e-12)


@pytest.mark.parametrize("kp, kv", GAINS)
@pytest.mark.parametrize("poles", POLES)
def test_f_has_unit_dc_gain_is_stable_and_proper(kp, kv, poles):
    f = goto_compensator(kp, kv, *poles)
    assert float(np.real(f.dcgain())) == pytest.approx(1.0, rel=1e-12)
    assert (f.poles().real < 0).all()
    num, den = np.trim_zeros(f.num[0][0], "f"), np.trim_zeros(f.den[0][0], "f")
    assert len(num) <= len(den)
    np.testing.assert_allclose(np.sort_complex(f.poles()), np.sort_complex(poles), rtol=1e-5)


@pytest.mark.parametrize("kp, kv", GAINS)
@pytest.mark.parametrize("poles", POLES)
def test_t_equals_g_times_f_with_exactly_the_compensator_poles(kp, kv, poles):
    g, f = servo_tf(kp, kv), goto_compensator(kp, kv, *poles)
    product = control.minreal(g * f, tol=1e-6, verbose=False)
    # repeated poles are found to ~sqrt(eps) relative accuracy after cancellation
    np.testing.assert_allclose(
        np.sort_complex(product.poles()), np.sort_complex(np.array(poles, complex)), rtol=1e-5
    )
    assert len(product.poles()) == 3
    assert float(np.real(product.dcgain())) == pytest.approx(1.0, rel=1e-9)
    w = np.logspace(-1, 4, 200)
    np.testing.assert_allclose(
        g(1j * w) * f(1j * w), tracking_tf(kp, kv, *poles)(1j * w), rtol=1e-9
    )


@pytest.mark.parametrize("kp, kv", GAINS)
@pytest.mark.parametrize("poles", POLES)
def test_group_delay_two_ways(kp, kv, poles):
    for sys in (tracking_tf(kp, kv, *poles), servo_tf(kp, kv)):
        np.testing.assert_allclose(
            group_delay(sys, BAND), pole_zero_group_delay(sys, BAND), rtol=1e-9
        )
        # and against finite differences of python-control's phase, h = 1e-5 rad/s
        h = 1e-5
        lo = np.unwrap(np.angle(sys(1j * (BAND - h))))
        hi = np.unwrap(np.angle(sys(1j * (BAND + h))))
        fd = -(hi - lo) / (2 * h)
        np.testing.assert_allclose(group_delay(sys, BAND), fd, rtol=1e-5)


@pytest.mark.parametrize("kp, kv", GAINS)
@pytest.mark.parametrize("poles", POLES)
def test_low_frequency_lags_follow_the_formulas(kp, kv, poles):
    # G = 1 - s/Kp + O(s^2);  T = 1 - tau_T s + O(s^2), tau_T = -Kv (mu1 + mu2 + gamma + Kv) / Q
    mu1, mu2, gam = poles
    q = -(mu1 * mu2 * gam).real
    tau_t = -kv * (mu1 + mu2 + gam + kv).real / q
    assert residual_lag(kp, kv, *poles) == pytest.approx(tau_t, rel=1e-12)
    assert group_delay(servo_tf(kp, kv), 0.0) == pytest.approx(1 / kp, rel=1e-12)
    assert group_delay(tracking_tf(kp, kv, *poles), 0.0) == pytest.approx(tau_t, rel=1e-12)


@pytest.mark.parametrize("kp, kv", GAINS)
@pytest.mark.parametrize("poles", POLES)
def test_compensated_lag_is_smaller_by_the_computed_factor(kp, kv, poles):
    g, t = servo_tf(kp, kv), tracking_tf(kp, kv, *poles)
    # the factor from the formulas: ratio of pole/zero group delays over the band,
    # which tends to (1/Kp) / tau_T at low frequency
    factor = pole_zero_group_delay(g, BAND) / pole_zero_group_delay(t, BAND)
    k0 = (1 / kp) / residual_lag(kp, kv, *poles)
    assert factor[0] == pytest.approx(k0, rel=0.05)  # 1 rad/s is close to the low-frequency limit
    assert (factor > 1).all()
    # python-control's responses: group delay and phase lag
    np.testing.assert_allclose(group_delay(g, BAND) / group_delay(t, BAND), factor, rtol=1e-9)
    lag_g = -np.unwrap(np.angle(g(1j * BAND)))
    lag_t = -np.unwrap(np.angle(t(1j * BAND)))
    assert (np.abs(lag_t) < np.abs(lag_g)).all()
    # the phase lag is the integral of the group delay, so its ratio is bounded by the
    # extreme group-delay ratios over [0, w]
    assert (np.abs(lag_g / lag_t) >= min(factor.min(), k0) * (1 - 1e-9)).all()


def test_chapter_lag_factor_is_about_ten():
    # docs/chapter.md#dynamics: 6.35 ms against 66.7 ms
    assert (1 / 15) / residual_lag(15, 15) == pytest.approx(10.49, abs=0.01)


@pytest.mark.parametrize("kp, kv", GAINS)
@pytest.mark.parametrize("poles", POLES)
def test_magnitude_flat_within_one_percent_below_the_derived_bandwidth(kp, kv, poles):
    t = tracking_tf(kp, kv, *poles)
    wb = flat_bandwidth(t, 0.01)
    assert np.isfinite(wb) and wb > 0
    w = np.linspace(0, wb, 2001)[:-1]
    mag = np.abs(servo_tf(kp, kv)(1j * w) * goto_compensator(kp, kv, *poles)(1j * w))
    assert (np.abs(mag - 1) <= 0.01 + 1e-12).all()
    # the bound is tight: at wb the magnitude is on the band's edge
    assert abs(abs(t(1j * wb)) - 1) == pytest.approx(0.01, rel=1e-6)


def test_chapter_flat_bandwidth_exceeds_servo_bandwidth():
    # the servo alone leaves the 1 % band at ~2.1 rad/s, T at ~6.9 rad/s
    assert flat_bandwidth(tracking_tf(15, 15)) > 3 * flat_bandwidth(servo_tf(15, 15))


@pytest.mark.parametrize("kp, kv", GAINS)
@pytest.mark.parametrize("poles", POLES)
@pytest.mark.parametrize("dt", [1e-3, 2e-3])
def test_tustin_compensator_agrees_with_continuous_below_a_tenth_of_nyquist(kp, kv, poles, dt):
    f = goto_compensator(kp, kv, *poles)
    fd = goto_compensator(kp, kv, *poles, dt=dt, method="tustin")
    w = np.linspace(0.1, 0.1 * np.pi / dt, 400)
    z = np.exp(1j * w * dt)
    # exact identity of the bilinear map: F_d(e^{jwT}) = F(j (2/T) tan(wT/2))
    np.testing.assert_allclose(fd(z), f(1j * (2 / dt) * np.tan(w * dt / 2)), rtol=1e-8)
    # so the error is frequency warping only.  Each of the 6 stable poles and zeros
    # changes ln F by at most ln(w'/w) between w and w' (|jv - r| >= v), hence
    # |F(jw')/F(jw) - 1| <= (w'/w)^6 - 1: 5 % at 0.1 Nyquist; plus 1e-9 for rounding.
    warp = (2 / dt) * np.tan(w * dt / 2) / w
    err = np.abs(fd(z) - f(1j * w)) / np.abs(f(1j * w))
    assert (err <= warp**6 - 1 + 1e-9).all()
    assert float(np.real(fd.dcgain())) == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("poles", POLES)
def test_zoh_compensator_is_step_invariant(poles):
    dt = 1e-3
    t = np.arange(300) * dt
    cont = control.step_response(goto_compensator(15, 15, *poles), t).outputs
    disc = control.step_response(goto_compensator(15, 15, *poles, dt=dt, method="zoh"), t).outputs
    np.testing.assert_allclose(disc, cont, rtol=1e-8, atol=1e-8)


def test_compensate_constant_trajectory_is_unchanged():
    q = np.tile([0.3, -0.2, 1.5], (500, 1))
    u = compensate(q, 1e-3, 15.0, 15.0)
    # rounding: the filter's coefficients are ~1e2 in size, eps * 1e2 * |q| ~ 1e-13 per step
    np.testing.assert_allclose(u, q, rtol=0, atol=1e-10)


def test_compensate_has_no_startup_transient_and_matches_python_control():
    dt = 1e-3
    t = np.arange(3000) * dt
    # rest for 0.2 s, then a smooth minimum-jerk move of 0.4 rad over 1.5 s
    s = np.clip((t - 0.2) / 1.5, 0, 1)
    q = 0.1 + 0.4 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    u = compensate(q, dt, 15.0, 15.0)
    np.testing.assert_allclose(u[:200], q[:200], atol=1e-10)
    # same filter through python-control, from the steady state of the constant input q[0]
    fd = control.ss(goto_compensator(15, 15, dt=dt))
    x0 = np.linalg.solve(np.eye(fd.nstates) - fd.A, fd.B[:, 0] * q[0])
    ref = control.forced_response(fd, t, q, x0).outputs  # x0 positional: control 0.10.1 and 0.10.2
    np.testing.assert_allclose(u, ref, atol=1e-10)


@pytest.mark.parametrize("kp, kv", GAINS)
def test_servo_driven_by_taught_data_tracks_like_t(kp, kv):
    # theta = G u with u = F q (discrete: Tustin F, ZOH servo) against the continuous T q.
    # The DAC hold and the Tustin map add ~dt/2 each, so they differ by about dt * max|qd|.
    dt = 1e-3
    t = np.arange(2000) * dt
    s = np.clip((t - 0.1) / 1.5, 0, 1)
    q = 0.4 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd_max = 0.4 * 1.875 / 1.5
    u = compensate(q, dt, kp, kv)
    theta = control.forced_response(servo_tf(kp, kv, dt), t, u).outputs
    fine = np.linspace(0, t[-1], 20 * len(t) - 19)
    sf = np.clip((fine - 0.1) / 1.5, 0, 1)
    qf = 0.4 * (10 * sf**3 - 15 * sf**4 + 6 * sf**5)
    theta_t = control.forced_response(tracking_tf(kp, kv), fine, qf).outputs[::20]
    assert np.abs(theta - theta_t).max() <= 1.1 * dt * qd_max
    # and the compensated servo tracks the trajectory far better than the bare one
    bare = control.forced_response(servo_tf(kp, kv, dt), t, q).outputs
    assert np.abs(theta - q).max() < 0.5 * np.abs(bare - q).max()


def test_compensate_per_joint_gains_match_single_joint_calls():
    dt = 1e-3
    t = np.arange(1000) * dt
    q = np.column_stack([np.sin(t), np.cos(2 * t), t**2])
    kp, kv = (15.0, 30.0, 5.0), (15.0, 10.0, 30.0)
    u = compensate(q, dt, kp, kv)
    for j in range(3):
        np.testing.assert_allclose(u[:, j], compensate(q[:, j], dt, kp[j], kv[j]), rtol=0, atol=0)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: goto_compensator(15, 15, 5.0, -60, -200), "mu1 must be a stable pole"),
        (lambda: goto_compensator(15, 15, -60, -60, 0.0), "gamma must be a stable pole"),
        (lambda: goto_compensator(0, 15), "kp must be positive"),
        (lambda: goto_compensator(15, 15, dt=-1e-3), "dt must be positive"),
        (lambda: goto_compensator(15, 15, dt=1e-3, method="foh"), "method must be one of"),
        # Kp = 1, Kv = 5: servo poles at (-5 +/- sqrt(5))/2
        (
            lambda: goto_compensator(1, 5, (-5 + np.sqrt(5)) / 2, -60, -200),
            "coincides with a servo pole",
        ),
        (lambda: goto_compensator(1, 5, -60, -60, (-5 - np.sqrt(5)) / 2), "gamma .* coincides"),
        (
            lambda: compensate(np.zeros((10, 2)), 1e-3, 15, 15),
            r"q must have shape \(n,\) or \(n, 3\)",
        ),
        (lambda: compensate([0.0, np.nan], 1e-3, 15, 15), "q must be finite"),
        (lambda: compensate(np.zeros(10), 0.0, 15, 15), "dt must be positive"),
        (lambda: compensate(np.zeros((10, 3)), 1e-3, (15, 15), 15), "kp must have 3 entries"),
    ],
)
def test_bad_compensator_input(call, match):
    with pytest.raises(ParameterError, match=match) as info:
        call()
    assert "\n" not in str(info.value)


def test_systems_and_signals_are_named_for_python_control():
    # a Bode plot of the three systems is legended by their names, not "sys[44]"; the
    # signals follow one convention: q the plan, u the taught data, theta the servo's angle
    import matplotlib

    matplotlib.use("Agg")
    from mk3s_control import servo_tf

    g, f, t = servo_tf(15, 15), goto_compensator(15, 15), tracking_tf(15, 15)
    assert (g.name, f.name, t.name) == ("G", "F", "T")
    assert (g.input_labels, g.output_labels) == (["u"], ["theta"])
    assert (f.input_labels, f.output_labels) == (["q"], ["u"])
    assert (t.input_labels, t.output_labels) == (["q"], ["theta"])
    assert goto_compensator(15, 15, dt=1e-3).name == "F"
    cplt = control.bode_plot([g, f, t])
    labels = cplt.axes[0, 0].get_legend_handles_labels()[1]
    assert labels == ["G", "F", "T"]
    import matplotlib.pyplot as plt

    plt.close("all")
    # per-joint names connect the chain by name: F1 then G1 from q1 to theta1 is T1
    f1 = goto_compensator(15, 15, name="F1", inputs="q1", outputs="u1")
    g1 = servo_tf(15, 15, name="G1", inputs="u1", outputs="theta1")
    chain = control.interconnect([f1, g1], inplist=["q1"], outlist=["theta1"])
    w = np.array([0.5, 5.0, 50.0])
    np.testing.assert_allclose(chain(1j * w), t(1j * w), rtol=1e-9)
