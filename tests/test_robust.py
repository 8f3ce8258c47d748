"""Planning for a stated gain uncertainty ([planner] gain_uncertainty, closedloop.robust).

The guarantees are checked on servos the planner never saw (random draws inside
the box), with the ordinary closed-loop evaluation, and the joint-column reuse
of the check against a direct simulation of each servo.
"""

import math
import re

import numpy as np
import pytest

from mk3s_control.closedloop.experiment import plan_experiment, servo_variants
from mk3s_control.closedloop.gain_box import box_servo, gain_box, joint_runs, search_box
from mk3s_control.closedloop.loop import evaluate
from mk3s_control.closedloop.model_error import gain_errors
from mk3s_control.closedloop.robust_price import largest_gain_uncertainty
from mk3s_control.config import ConfigError, default_config
from mk3s_control.exceptions import ParameterError, PlanningError
from mk3s_control.slack import SIM_RTOL, within


def _with_g(g):
    return default_config().replace_key("planner.gain_uncertainty", g)


@pytest.fixture(scope="module")
def nominal_plan():
    return plan_experiment(default_config())


@pytest.fixture(scope="module")
def robust_plan():
    return plan_experiment(_with_g(0.1))


def _run(plan, servo):
    c = plan.config
    return evaluate(
        plan.trajectory,
        plan.path,
        c.robot_params,
        compensator=c.compensator.kind,
        poles=c.poles,
        real_robot=servo,
        settle_time=c.simulation.settle_time,
    )


def _violations(plan, loop):
    """What a run breaks, measured directly from the run (not through the check's code)."""
    c = plan.config.planner
    out = []
    ratio = loop.response.peak_demand.max(axis=0) / loop.accel_max
    if not within(ratio, 1.0, SIM_RTOL):
        out.append(f"demand {ratio.max():.4f}")
    if not within(loop.contour_error, c.tolerance, SIM_RTOL):
        out.append(f"error {loop.contour_error.max() / c.tolerance:.4f} rho")
    on_arc = np.char.startswith(loop.where.astype(str), "corner")
    if not within(loop.speed[~on_arc], c.rated_speed, SIM_RTOL):
        out.append("line speed")
    if on_arc.any() and not within(loop.speed[on_arc], c.corner_speed, SIM_RTOL):
        out.append("arc speed")
    return out


@pytest.mark.parametrize("bad", [True, -0.1, 1.0, 1.5, math.nan, math.inf, "auto", "0.1"])
def test_bad_values_refused_naming_the_key(bad):
    with pytest.raises(ConfigError, match=r"planner\.gain_uncertainty") as info:
        _with_g(bad)
    assert "\n" not in str(info.value)


def test_good_values_accepted():
    assert default_config().planner.gain_uncertainty == "none"
    assert _with_g(0).planner.gain_uncertainty == 0.0
    assert _with_g(0.25).planner.gain_uncertainty == 0.25


@pytest.mark.slow
@pytest.mark.parametrize("headroom", [1.5])
def test_combines_with_any_headroom(headroom):
    """A numeric (or no) headroom is where the box's limits start; the box still holds."""
    c = _with_g(0.05).replace_key("planner.accel_headroom", headroom)
    res = plan_experiment(c)
    assert res.check is not None and res.check.ok  # every servo of the box, in closed loop
    start = 1.5 if headroom == 1.5 else 1.0
    planned = np.asarray(res.planning_robot.max_joint_accel)
    # the limits never rise above where the headroom put them
    assert np.all(planned <= np.asarray(c.servo.max_joint_accel) / start * (1 + 1e-12))


def test_gain_box_is_every_joint_corner_combination():
    robot = default_config().robot_params
    g = 0.1
    box = gain_box(robot, g)
    combos = {(s.position_gain, s.velocity_gain) for s in box}
    assert len(combos) == 64  # 4 corners per joint, independently
    for s in box:
        for gains, nominal in (
            (s.position_gain, robot.position_gain),
            (s.velocity_gain, robot.velocity_gain),
        ):
            f = np.asarray(gains) / np.asarray(nominal)
            assert np.all(np.isclose(f, 1 - g) | np.isclose(f, 1 + g))
    assert gain_box(robot, 0.0) == [robot]
    variants = servo_variants(_with_g(g))
    assert variants[0] == robot and len(variants) == 65
    assert servo_variants(default_config()) == [robot]


@pytest.mark.parametrize("g", [-0.1, 1.0, math.nan, True])
def test_gain_box_refuses_bad_g(g):
    with pytest.raises(ParameterError, match="g"):
        gain_box(default_config().robot_params, g)


def test_box_servo_refuses_bad_factors():
    robot = default_config().robot_params
    with pytest.raises(ParameterError, match="factors"):
        box_servo(robot, [[1.0, 1.0]] * 2)
    with pytest.raises(ParameterError, match="factors"):
        box_servo(robot, [[1.0, -1.0]] * 3)


def test_largest_gain_uncertainty_refuses_bad_resolution():
    for bad in (0.0, 1.0, -0.1, math.nan):
        with pytest.raises(ParameterError, match="resolution"):
            largest_gain_uncertainty(default_config(), resolution=bad)


def test_joint_runs_equal_separate_simulations(nominal_plan):
    """Assembled runs (one simulation per distinct joint servo) equal direct ones."""
    c = nominal_plan.config
    robot = c.robot_params
    servos = [
        robot,
        box_servo(robot, [(0.9, 0.9), (0.9, 0.9), (1.1, 1.1)]),
        box_servo(robot, [(1.1, 0.9), (0.95, 1.05), (0.9, 0.9)]),
    ]
    runs = joint_runs(
        nominal_plan.trajectory,
        nominal_plan.path,
        robot,
        servos,
        compensator=c.compensator.kind,
        poles=c.poles,
        settle_time=c.simulation.settle_time,
    )
    for servo, got in zip(servos, runs, strict=True):
        want = _run(nominal_plan, servo)
        np.testing.assert_allclose(got.response.theta, want.response.theta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.response.peak_demand, want.response.peak_demand, atol=1e-9)
        np.testing.assert_allclose(got.contour_error, want.contour_error, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.speed, want.speed, rtol=0, atol=1e-12)
        assert (got.where == want.where).all()


def test_nominal_plan_breaks_on_a_box_corner(nominal_plan):
    """Without the option the plan fails on the box: the robust test below can fail."""
    # any() stops at the first corner that breaks (the claim is that one does), instead of
    # simulating all 64 first
    broken = (
        _violations(nominal_plan, _run(nominal_plan, s))
        for s in gain_box(nominal_plan.config.robot_params, 0.1)
    )
    assert any(broken)


def test_robust_plan_holds_on_random_servos_inside_the_box(robust_plan):
    c = robust_plan.config
    robot = c.robot_params
    factors = gain_errors(12, 0.1, seed=20261221)[1:]
    for fkp, fkv in factors:
        servo = box_servo(robot, np.column_stack([fkp, fkv]))
        assert _violations(robust_plan, _run(robust_plan, servo)) == [], (fkp, fkv)
    # and on the corners and the worst points the search found
    for servo in gain_box(robot, 0.1)[::9] + list(robust_plan_search(robust_plan)):
        assert _violations(robust_plan, _run(robust_plan, servo)) == []


def robust_plan_search(plan):
    c = plan.config
    s = search_box(
        plan.trajectory,
        plan.path,
        c.robot_params,
        0.1,
        compensator=c.compensator.kind,
        poles=c.poles,
        settle_time=c.simulation.settle_time,
        levels=3,
    )
    return s.servos


def test_search_between_corners_is_consistent(nominal_plan):
    """The search starts at the corners, and its worst point re-simulated gives its error."""
    c = nominal_plan.config
    s = search_box(
        nominal_plan.trajectory,
        nominal_plan.path,
        c.robot_params,
        0.1,
        compensator=c.compensator.kind,
        poles=c.poles,
        settle_time=c.simulation.settle_time,
    )
    assert s.worst_error >= s.corner_error
    assert np.all(s.worst_demand >= s.corner_demand)
    err = _run(nominal_plan, box_servo(c.robot_params, s.error_factors)).contour_error.max()
    assert err == pytest.approx(s.worst_error, rel=1e-9)
    demand_servo = box_servo(c.robot_params, s.demand_factors)
    loop = _run(nominal_plan, demand_servo)
    ratio = loop.response.peak_demand.max(axis=0) / loop.accel_max
    np.testing.assert_allclose(ratio, s.worst_demand, rtol=1e-9)
    # the mixed corner (joints lagging differently) is worse than any uniform corner
    uniform = [box_servo(c.robot_params, [(a, b)] * 3) for a in (0.9, 1.1) for b in (0.9, 1.1)]
    assert s.corner_error > max(_run(nominal_plan, u).contour_error.max() for u in uniform)


# slow: the robust plans of the price table (shared with test_readme.py's table: the five
# g of PRICE_GAINS, 0 to 0.2, once a session); a motion time needs its plan
@pytest.mark.slow
@pytest.mark.xdist_group("price_table")
def test_motion_time_non_decreasing_in_g(price_rows):
    rows = price_rows
    assert [r.gain_uncertainty for r in rows] == [0.0, 0.05, 0.1, 0.15, 0.2]
    assert all(r.covered for r in rows)
    times = [r.motion_time_s for r in rows]
    assert times == sorted(times)
    assert times[0] == plan_experiment(default_config()).trajectory.duration  # g = 0 is "none"
    for r in rows:
        assert within(r.worst_contour_error_m, 1e-3, SIM_RTOL)
        assert within(r.worst_demand_ratio, 1.0, SIM_RTOL)


def test_largest_coverable_bisects_to_the_resolution():
    # the bisection on its own, with a planner that covers g <= 0.27 (no planning: the
    # planner's side is test_uncoverable_g_names_a_coverable_one's)
    from mk3s_control.closedloop.robust import largest_coverable

    probed = []

    def plan(config):
        g = config.planner.gain_uncertainty
        probed.append(g)
        if g > 0.27:
            raise PlanningError(f"cannot cover {g}")

    assert largest_coverable(default_config(), plan, resolution=0.01, high=0.4) == 0.27
    assert probed[0] == 0.0 and 0.27 in probed and min(g for g in probed if g > 0.27) <= 0.28
    assert len(probed) <= 2 + math.ceil(math.log2(0.4 / 0.01))  # halves the bracket
    probed.clear()
    assert largest_coverable(default_config(), plan, resolution=0.01) == 0.27  # from 0.99
    assert probed[:2] == [0.0, 0.99]
    with pytest.raises(PlanningError, match="not even the nominal servo"):
        largest_coverable(
            default_config(), lambda c: plan(c.replace_key("planner.gain_uncertainty", 0.5))
        )


# slow: the bisection plans whole robust configurations, g = 0, 0.2, 0.3 and 0.25 (about
# 40 CPU s); a smaller box or a shorter path would not exercise the refusal's bisection over
# real robust plans, which is the case to prove
@pytest.mark.slow
def test_uncoverable_g_names_a_coverable_one(monkeypatch):
    import mk3s_control.closedloop.experiment as experiment
    import mk3s_control.closedloop.robust as robust

    monkeypatch.setattr(robust, "RESOLUTION", 0.05)  # fewer probes: the test stays ~1 min
    # g = 0.4 was refused because a re-plan at a low rated speed hit issue 22 (the via-point
    # pieces "deviated" past their cut); since then the planner covers it (46.9 s of motion
    # at 11.5 mm/s), and even g = 0.8 (326 s).  A box above 0.3 stands in for one that
    # cannot be covered: the refusal's bisection is what is tested.
    cover = robust.plan_in_box

    def covers_up_to_0_3(*args, **kwargs):
        if args[5] > 0.3:
            raise PlanningError(f"line2: no plan covers the box g = {args[5]:g} (a stand-in)")
        return cover(*args, **kwargs)

    monkeypatch.setattr(robust, "plan_in_box", covers_up_to_0_3)
    # the plans the bisection's probes made (it plans through experiment.plan_experiment)
    probes = {}
    real_plan = experiment.plan_experiment

    def recording(config, *args, **kwargs):
        out = real_plan(config, *args, **kwargs)
        probes[config.planner.gain_uncertainty] = out
        return out

    monkeypatch.setattr(experiment, "plan_experiment", recording)
    with pytest.raises(PlanningError, match=r"gain_uncertainty = 0\.4\b") as info:
        plan_experiment(_with_g(0.4))
    message = str(info.value)
    assert "\n" not in message
    found = re.search(r"the largest that can be covered is ([0-9.]+)", message)
    assert found, message
    best = float(found.group(1))
    assert 0.25 <= best <= 0.3
    # it plans, and its check covers the box: the probe's plan for exactly that g (the same
    # call as plan_experiment(_with_g(best))), else planned here
    plan = probes[best] if best in probes else real_plan(_with_g(best))
    assert plan.config == _with_g(best)
    assert plan.check.ok
    assert len(plan.check.runs) == 65


def test_price_lines_one_line_per_row():
    from mk3s_control.closedloop.robust_price import PriceRow
    from mk3s_control.reporting.pages import price_lines

    rows = [
        PriceRow(0.0, True, 5.0, 1.0, 0.9e-3, 0.99, 1),
        PriceRow(0.1, True, 7.5, 1.5, 0.95e-3, 0.9, 65),
        PriceRow(0.5, False, math.nan, math.nan, math.nan, math.nan, 0),
    ]
    lines = price_lines(rows)
    assert len(lines) == 1 + len(rows)
    assert "7.500" in lines[2] and "1.500" in lines[2] and "0.9500" in lines[2]
    assert "not covered" in lines[3]
