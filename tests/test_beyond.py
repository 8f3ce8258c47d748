"""Beyond the chapter: compensator alternatives, model error, auto corner speed, error budget."""

import control
import numpy as np
import pytest

from mk3s_control import (
    ParameterError,
    PlannerParams,
    PlanningError,
    plan_experiment,
    run_experiment,
    servo_tf,
)
from mk3s_control.choices import COMPENSATOR_KINDS
from mk3s_control.closedloop.experiment import servo_error_estimate
from mk3s_control.closedloop.model_error import compare_compensators, gain_errors
from mk3s_control.closedloop.simulate import simulate_servos
from mk3s_control.config import ConfigError, config_from_dict, default_config
from mk3s_control.models.compensator import (
    inverse_compensate,
    zpetc_coefficients,
    zpetc_compensate,
)
from mk3s_control.slack import PLAN_RTOL, within

DT = 1e-3
RHO = default_config().planner.tolerance


def min_jerk(t, t0=0.1, T=1.5, amp=0.4):
    s = np.clip((t - t0) / T, 0, 1)
    q = amp * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = amp * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    qdd = amp * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    return q, qd, qdd


# ------------------------------------------------------------------ compensator alternatives


@pytest.mark.parametrize("kp, kv", [(15.0, 15.0), (30.0, 10.0)])
def test_inverse_is_the_exact_model_inverse(kp, kv):
    t = np.arange(2500) * DT
    q, qd, qdd = min_jerk(t)
    u = inverse_compensate(q, qd, qdd, kp, kv)
    np.testing.assert_allclose(u, q + qd / kp + qdd / (kp * kv), rtol=0, atol=0)
    # the continuous servo driven by this u (interpolated finely) follows q to the
    # interpolation error; here: ZOH servo on u, error of the hold ~ dt/2 * max|qd|
    theta = control.forced_response(servo_tf(kp, kv, DT), t, u).outputs
    assert np.abs(theta - q).max() <= 0.6 * DT * np.abs(qd).max()


@pytest.mark.parametrize("kp, kv, dt", [(15.0, 15.0, 1e-3), (30.0, 10.0, 2e-3)])
def test_zpetc_has_zero_phase_and_unit_dc_gain(kp, kv, dt):
    c = zpetc_coefficients(kp, kv, dt)
    assert c.sum() == pytest.approx(1.0, rel=1e-9)
    g = servo_tf(kp, kv, dt)
    w = np.linspace(0.01, np.pi / dt * 0.999, 400)
    z = np.exp(1j * w * dt)
    f = c[0] * z**2 + c[1] * z + c[2] + c[3] / z
    num = np.trim_zeros(np.asarray(g.num[0][0], float), "f")
    beta = num[1] / num[0]
    expected = (1 + beta**2 + 2 * beta * np.cos(w * dt)) / (1 + beta) ** 2  # Tomizuka 1987
    np.testing.assert_allclose(g(z) * f, expected, atol=1e-9)
    assert 0.9 < beta < 1.0  # the ZOH sampling zero -beta sits just inside -1


def test_zpetc_tracks_a_smooth_move_with_the_zoh_servo():
    t = np.arange(2500) * DT
    q, qd, _ = min_jerk(t)
    u = zpetc_compensate(q, DT, 15.0, 15.0)
    np.testing.assert_allclose(u[:50], q[:50], atol=1e-12)  # at rest: u = q
    theta = control.forced_response(servo_tf(15.0, 15.0, DT), t, u).outputs
    # zero phase: only the small magnitude droop of (1 + b^2 + 2b cos wT)/(1+b)^2 remains
    assert np.abs(theta - q).max() < 1e-6


@pytest.mark.parametrize("kind", ["none", "goto", "inverse", "zpetc"])
def test_each_compensator_keeps_the_chapter_path_inside_the_tolerance(kind):
    res = run_experiment(default_config().replace(kind=kind))
    m = res.metrics
    assert max(m.saturated_fraction) == 0.0, (kind, m.saturated_fraction)
    assert m.max_contour_error_m <= 1.05 * RHO, (kind, m.max_contour_error_m)


def test_unknown_compensator_kind_is_refused():
    with pytest.raises(ConfigError, match='compensator.kind must be "goto", "none", "inverse" or'):
        config_from_dict({"compensator": {"kind": "pid"}})
    with pytest.raises(ParameterError, match="needs the plan's qd and qdd"):
        from mk3s_control.closedloop.loop import taught_data

        taught_data(np.zeros((5, 3)), DT, kind="inverse")


def test_compare_compensators_is_paired_and_perturbs_each_joint():
    rows = compare_compensators(kinds=("goto", "zpetc"), samples=3, spread=0.2, seed=1)
    assert len(rows) == 8
    goto = [r for r in rows if r.kind == "goto"]
    zp = [r for r in rows if r.kind == "zpetc"]
    assert [r.kp_factor for r in goto] == [r.kp_factor for r in zp]  # same draws
    assert goto[0].kp_factor == (1.0, 1.0, 1.0) and goto[0].sample == 0
    f = np.array([r.kp_factor + r.kv_factor for r in goto[1:]])
    assert ((f >= 0.8) & (f <= 1.2)).all() and np.ptp(f, axis=1).min() > 0
    # model error can only be judged against the nominal run of the same plan
    assert all(r.motion_time_s == goto[0].motion_time_s for r in goto)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"samples": -1}, "samples must be a non-negative integer"),
        ({"spread": 1.0}, r"spread must be in \[0, 1\)"),
        ({"kinds": ("pid",)}, "kinds must be among"),
    ],
)
def test_bad_robustness_arguments(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        if "kinds" in kwargs:
            compare_compensators(**kwargs, samples=0)
        else:
            gain_errors(kwargs.get("samples", 2), kwargs.get("spread", 0.1), 0)


def test_unequal_gains_make_the_error_leave_the_path():
    # docs/chapter.md#dynamics: equal gains lag alike and stay on the path, unequal ones do not
    cfg = default_config()
    off = run_experiment(cfg.replace_key("real_servo.position_gain", (12.0, 15.0, 18.0))).metrics
    assert off.max_contour_error_m > 1.5 * run_experiment(cfg).metrics.max_contour_error_m


# ------------------------------------------------------------------ automatic corner speed


def test_auto_corner_speed_validation():
    assert PlannerParams(corner_speed="auto").corner_speed_limit == PlannerParams().rated_speed
    with pytest.raises(ParameterError, match='corner_speed must be a positive number or "auto"'):
        PlannerParams(corner_speed="fast")
    with pytest.raises(ParameterError, match="corner_speed must be positive"):
        PlannerParams(corner_speed=0.0)
    with pytest.raises(ParameterError, match="rated_speed must be positive"):
        PlannerParams(rated_speed=-0.1)
    assert config_from_dict({"planner": {"corner_speed": "auto"}}).planner.corner_speed == "auto"
    with pytest.raises(ConfigError, match='planner.corner_speed must be "auto" or a number > 0'):
        config_from_dict({"planner": {"corner_speed": "fast"}})


@pytest.mark.parametrize("rho", [0.002, 0.005])
def test_auto_corner_speed_saves_time_and_keeps_the_limits(rho):
    cfg = default_config()
    fixed = plan_experiment(cfg.replace(tolerance=rho))
    auto = plan_experiment(cfg.replace(tolerance=rho, corner_speed="auto"))
    assert auto.trajectory.duration < fixed.trajectory.duration
    rep = auto.constraints
    assert rep.ok, (rep.accel_ratio, rep.max_corner_speed)
    # the largest speed: on every arc some joint is at (0.999 of) its planning limit
    limits = np.asarray(auto.planning_robot.max_joint_accel)
    for label, a, b in auto.trajectory.segments():
        if label.startswith("corner"):
            ratio = np.abs(auto.trajectory.qdd[a:b]).max(axis=0) / limits
            assert ratio.max() > 0.99 * 0.999 * (1 - 1e-3), (label, ratio)


# ------------------------------------------------------------------ closed-loop error budget


@pytest.mark.parametrize(
    "value, ok",
    [
        ("none", True),
        ("auto", True),
        (0.2, True),
        (0.0, False),
        (1.0, False),
        (1.5, False),
        (-0.1, False),
        ("half", False),
    ],
)
def test_error_budget_values(value, ok):
    if ok:
        cfg = config_from_dict({"planner": {"error_budget": value}})
        assert cfg.planner.error_budget == value
    else:
        with pytest.raises(
            ConfigError,
            match=r'planner.error_budget must be "none", "auto" or a '
            r"number in \(0, 1\)",
        ):
            config_from_dict({"planner": {"error_budget": value}})


def test_fixed_budget_shrinks_the_planned_tolerance():
    plan = plan_experiment(default_config().replace(error_budget=0.3))
    assert plan.planning_tolerance == pytest.approx(0.7 * RHO)
    assert within(plan.constraints.max_deviation, 0.7 * RHO, PLAN_RTOL)


def test_auto_budget_keeps_the_closed_loop_error_inside_rho_with_margin():
    # Goto's chain lags on the arcs (the model inverse's estimate is 0)
    cfg = default_config().replace(error_budget="auto", kind="goto")
    res = run_experiment(cfg)
    assert res.metrics.max_contour_error_m <= 0.95 * RHO
    assert max(res.metrics.saturated_fraction) == 0.0
    assert 0 < servo_error_estimate(cfg, res.trajectory) < RHO


def test_auto_budget_refuses_when_the_servo_alone_exceeds_rho():
    # unequal lags: ~2 mm error
    cfg = default_config().replace_key("real_servo.position_gain", (12.0, 15.0, 18.0))
    with pytest.raises(PlanningError, match="leaves no room for the path"):
        plan_experiment(cfg.replace(error_budget="auto"))


#: Of the six random polylines (seed 7, all of which plan today), how many may end in the
#: documented PlanningError (e.g. a segment too short for its speed changes): one, so that
#: at least five are checked against 0.95 rho.  More means the test has lost its subject.
MAX_BUDGET_ERRORS = 1


def test_auto_budget_on_random_polylines():
    rng = np.random.default_rng(7)
    errors = []
    for _ in range(6):
        pts = np.array([0.34, 0.0, 0.2]) + rng.uniform(-0.06, 0.06, size=(4, 3))
        cfg = default_config().replace(points=tuple(map(tuple, pts)), error_budget="auto")
        try:
            res = run_experiment(cfg)
        except PlanningError as exc:  # documented: e.g. a segment too short for its speeds
            errors.append(str(exc))
            continue
        assert res.metrics.max_contour_error_m <= 0.95 * RHO, pts
    assert len(errors) <= MAX_BUDGET_ERRORS, errors


@pytest.mark.parametrize("kind", COMPENSATOR_KINDS)
def test_engines_agree_where_each_kind_saturates(kind):
    # Planned at the limit itself (no headroom), every compensator's servo saturates.  Both
    # engines run the 400 samples of the run with the most switches into and out of
    # saturation (the fast engine's hard case: RK4 across a switch, exact parabolas in it),
    # from the state the full run reached there.
    cfg = default_config().replace(kind=kind, accel_headroom="none", speed_headroom="none")
    res = run_experiment(cfg)
    loop, r = res.closed_loop, res.config.robot_params
    sat = loop.response.saturated
    switches = np.concatenate([[0], np.cumsum(np.abs(np.diff(sat.astype(int), axis=0)).sum(1))])
    n = 400
    a = int(np.argmax(switches[n:] - switches[:-n]))
    x0 = np.column_stack([loop.response.theta[a], loop.response.thetad[a]])
    args = (loop.u[a : a + n], DT, r.position_gain, r.velocity_gain, r.max_joint_accel)
    ref = simulate_servos(*args, engine="control", initial_state=x0)
    fast = simulate_servos(*args, engine="fast", initial_state=x0)
    # the window really saturates: many saturated samples and switches in and out
    assert ref.saturated.sum() >= 100, ref.saturated.sum(axis=0)
    assert np.abs(np.diff(ref.saturated.astype(int), axis=0)).sum() >= 2
    # Agreement where it saturates and everywhere: 1e-6 rad (the bound the engines are held
    # to; 0.5 um at the arm's 0.5 m reach, 5e-4 of rho).  Observed up to 3e-8 rad and
    # 4e-7 rad/s: the reference locates each switch within its step control (rtol 1e-10).
    on = ref.saturated.any(axis=1)
    np.testing.assert_allclose(fast.theta[on], ref.theta[on], atol=1e-6, rtol=0)
    np.testing.assert_allclose(fast.thetad[on], ref.thetad[on], atol=1e-6, rtol=0)
    np.testing.assert_allclose(fast.theta, ref.theta, atol=1e-6, rtol=0)
    # flags may differ only where the demand is within rounding of the limit
    differ = fast.saturated != ref.saturated
    limit = np.broadcast_to(np.asarray(r.max_joint_accel), differ.shape)
    assert np.all(np.abs(np.abs(ref.demand[differ]) - limit[differ]) < 1e-5)
    # and the fast engine here is the one the run used: it continues the full response
    np.testing.assert_allclose(fast.theta, loop.response.theta[a : a + n], atol=1e-12, rtol=0)
