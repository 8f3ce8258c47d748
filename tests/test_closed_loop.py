"""The chapter's experiment in closed loop (section 4), and the pipeline's pieces."""

import control
import numpy as np
import pytest

from mk3s_control import ParameterError, servo_tf, tracking_tf
from mk3s_control.closedloop.experiment import accel_headroom, run_experiment
from mk3s_control.closedloop.loop import evaluate, taught_data
from mk3s_control.closedloop.metrics import true_runs
from mk3s_control.config import default_config
from mk3s_control.models.frequency import impulse_l1_norm
from mk3s_control.slack import SIM_RTOL, within

RHO = default_config().planner.tolerance


@pytest.fixture(scope="module")
def chapter():
    return {m: run_experiment(method=m) for m in ("proposed", "conventional")}


def test_proposed_reproduces_the_chapters_claim(chapter):
    p, c = chapter["proposed"].metrics, chapter["conventional"].metrics
    figures = (
        f"proposed: max error {1e3 * p.max_contour_error_m:.3f} mm, saturated "
        f"{p.saturated_fraction}; conventional: max error {1e3 * c.max_contour_error_m:.3f} mm, "
        f"saturated {c.saturated_fraction}"
    )
    assert max(p.saturated_fraction) == 0.0, figures
    assert p.max_contour_error_m <= 1.5 * RHO, figures
    assert c.max_contour_error_m >= 4 * p.max_contour_error_m, figures
    assert min(c.saturated_fraction) > 0.02, figures
    assert c.max_contour_error_m > 3 * RHO, figures
    # the plan itself meets (5)-(7)
    assert chapter["proposed"].constraints.ok


def test_conventional_error_is_largest_near_the_corners(chapter):
    res = chapter["conventional"]
    loop = res.closed_loop
    corners = res.path.points[1:-1]
    k = int(np.argmax(loop.contour_error[: loop.planned_samples]))
    # the worst point is within a few cm of a sharp corner (the servo cuts it)
    assert np.min(np.linalg.norm(corners - loop.x[k], axis=1)) < 0.03


def test_headroom_keeps_the_sampled_servo_inside_the_limit(chapter):
    # "auto" refines the plan until the held-input servo's demand, at both ends of every
    # sample interval, is within the limit; the plan then never saturates eq. (4)
    m = chapter["proposed"].metrics
    assert within(m.max_demand_over_limit, 1.0, SIM_RTOL), m.max_demand_over_limit


def test_the_continuous_bound_alone_misses_the_sampling_ripple():
    # Young's inequality bounds the continuous-time demand by the L1 norm; the held (ZOH)
    # taught data adds a ripple of about Kp Kv |du| per sample, so the bound alone
    # (a fixed headroom, no refinement) still lets the sampled demand exceed the limit
    # slightly, while staying far below the "none" case.
    goto = default_config().replace(kind="goto")
    h = float(accel_headroom(goto)[0])
    fixed = run_experiment(goto.replace(accel_headroom=h)).metrics
    assert 1.0 < max(fixed.max_demand_over_limit) < 1.15, fixed.max_demand_over_limit


def test_planning_at_the_limit_saturates_at_the_switches():
    # docs/chapter.md#dynamics: T overshoots ~10.6 %, so planning at the limit itself ("none",
    # the chapter's literal reading) makes the compensated servo demand more than the limit.
    res = run_experiment(default_config().replace(accel_headroom="none"))
    assert max(res.metrics.max_demand_over_limit) > 1.05
    assert max(res.metrics.saturated_fraction) > 0


@pytest.mark.parametrize("kind", ["goto", "none"])
def test_headroom_is_the_l1_norm_and_the_total_variation_of_the_step(kind):
    cfg = default_config().replace(kind=kind)
    sys = tracking_tf(15, 15) if kind == "goto" else servo_tf(15, 15)
    # independent: ||h||_1 = total variation of the step response
    t = np.linspace(0, 3, 300001)
    step = control.step_response(sys, t).outputs
    tv = np.abs(np.diff(step)).sum()
    np.testing.assert_allclose(accel_headroom(cfg), tv, rtol=1e-5)
    np.testing.assert_allclose(impulse_l1_norm(sys), tv, rtol=1e-5)
    if kind == "goto":
        # T's step response overshoots once and then settles monotonically: 1 + 2 * overshoot
        np.testing.assert_allclose(tv, 1 + 2 * (step.max() - 1), rtol=1e-3)
    else:
        # second-order servo: extrema shrink by os = exp(-pi zeta / sqrt(1 - zeta^2)) each,
        # so the total variation is 1 + 2 (os + os^2 + ...) = (1 + os) / (1 - os)
        zeta = 0.5
        os_ = np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2))
        np.testing.assert_allclose(tv, (1 + os_) / (1 - os_), rtol=1e-5)


def test_headroom_options():
    np.testing.assert_array_equal(
        accel_headroom(default_config().replace(accel_headroom="none")), 1
    )
    np.testing.assert_array_equal(
        accel_headroom(default_config().replace(accel_headroom=1.5)), 1.5
    )


def test_taught_data_none_is_the_trajectory_and_goto_leads_it(chapter):
    tr = chapter["proposed"].trajectory
    np.testing.assert_array_equal(taught_data(tr.q, tr.sample_time, kind="none"), tr.q)
    held = np.vstack([tr.q, np.repeat(tr.q[-1:], 500, axis=0)])  # 0.5 s at rest at the end
    u = taught_data(held, tr.sample_time, kind="goto")
    # Goto's filter starts in the steady state of q[0]: the taught data starts and ends at
    # the trajectory's rest positions (its poles at -60 rad/s settle in the 0.5 s)
    np.testing.assert_allclose(u[0], tr.q[0], atol=1e-10)
    np.testing.assert_allclose(u[-1], tr.q[-1], atol=1e-8)
    # the model inverse's first sample carries the feedforward of the first held sample
    inv = chapter["proposed"].closed_loop.u
    r = chapter["proposed"].config.robot_params
    kpkv = np.asarray(r.position_gain) * np.asarray(r.velocity_gain)
    lead = (tr.qd[1] - tr.qd[0]) / tr.sample_time / kpkv
    np.testing.assert_allclose(inv[0] - tr.q[0], lead, rtol=0.05)
    np.testing.assert_allclose(inv[-1], tr.q[-1], atol=1e-12)


def test_settled_at_the_end(chapter):
    m = chapter["proposed"].metrics
    assert m.final_error_m < 1e-6  # 0.5 s of settling at ~60 rad/s poles


def test_response_is_consistent(chapter):
    loop = chapter["proposed"].closed_loop
    path = chapter["proposed"].path
    np.testing.assert_allclose(loop.contour_error, path.distance(loop.x), rtol=0, atol=0)
    # speed from the Jacobian agrees with finite differences of the position
    fd = np.linalg.norm(np.gradient(loop.x, loop.sample_time, axis=0), axis=1)
    assert np.abs(fd - loop.speed)[1:-1].max() < 1e-3 * loop.speed.max()


def test_true_runs():
    assert true_runs([0, 1, 1, 0, 1]) == [(1, 3), (4, 5)]
    assert true_runs([]) == []
    assert true_runs([1, 1]) == [(0, 2)]


def test_evaluate_rejects_bad_arguments(chapter):
    res = chapter["proposed"]
    with pytest.raises(ParameterError, match="trajectory must be a Trajectory"):
        evaluate(np.zeros((3, 3)), res.path)
    with pytest.raises(ParameterError, match="settle_time"):
        evaluate(res.trajectory, res.path, settle_time=-1)
    with pytest.raises(ParameterError, match="kind must be one of"):
        evaluate(res.trajectory, res.path, compensator="pid")
    with pytest.raises(ParameterError, match="link_lengths must equal"):
        evaluate(
            res.trajectory,
            res.path,
            real_robot=res.config.robot_params.replace(link_lengths=(1, 1, 1)),
        )


def test_model_error_changes_the_response(chapter):
    res = chapter["proposed"]
    real = res.config.robot_params.replace(position_gain=(12.0, 15.0, 18.0))
    off = evaluate(res.trajectory, res.path, res.config.robot_params, real_robot=real)
    assert off.contour_error.max() > res.closed_loop.contour_error.max()


def test_engines_agree_on_the_chapters_conventional_run(chapter):
    # the saturating case: 2000 samples of the conventional run through both engines
    from mk3s_control.closedloop.simulate import simulate_servos

    loop = chapter["conventional"].closed_loop
    r = chapter["conventional"].config.robot_params
    u = loop.u[3000:5000]
    x0 = np.column_stack([loop.response.theta[3000], loop.response.thetad[3000]])
    args = (u, loop.sample_time, r.position_gain, r.velocity_gain, r.max_joint_accel)
    ref = simulate_servos(*args, engine="control", initial_state=x0)
    fast = simulate_servos(*args, engine="fast", initial_state=x0)
    assert ref.saturated.any()
    np.testing.assert_allclose(fast.theta, ref.theta, atol=1e-6, rtol=0)
    np.testing.assert_allclose(fast.theta, loop.response.theta[3000:5000], atol=1e-12, rtol=0)


def test_one_plan_mark_per_forward_and_reverse_piece(chapter):
    # Fig. 6's arrows N1-N6: every forward and reverse piece has a joint at its limit
    from mk3s_control.closedloop.metrics import plan_marks

    res = chapter["proposed"]
    marks = plan_marks(res.constraints)
    pieces = [
        lab for lab, _, _ in res.trajectory.segments() if lab.endswith(("forward", "reverse"))
    ]
    marked = [m.segment for m in marks]
    assert [m for m in marked if m.endswith(("forward", "reverse"))] == pieces
    assert len(pieces) == 6
    # the arcs and middle pieces are time-optimal profiles: where a joint limits their speed
    # (not v_t or v_r) they run at the limit too, and get marks of their own
    assert all(
        m.endswith(("forward", "reverse", "middle")) or m.startswith("corner") for m in marked
    )
    assert [m.name for m in marks] == [f"N{k + 1}" for k in range(len(marks))]
    # forward pieces start from the corner speed and speed up, so the limiting joint's
    # acceleration sign is whatever moves it faster; the mark's sign is the plan's sign
    for m in marks:
        sel = (res.trajectory.t >= m.start_s) & (res.trajectory.t <= m.end_s)
        assert m.sign * res.trajectory.qdd[sel, m.joint - 1].mean() > 0


def test_speed_headroom_keeps_the_simulated_speed_within_the_rated_speeds(chapter):
    # constraint (6) on the robot, not only on the plan: the compensated servo's velocity
    # overshoot would lift the speed ~0.8 % above v_r; "auto" plans slower to absorb it
    # overshoot would lift the speed ~0.8 % above v_r with Goto's compensator; "auto" plans
    # slower to absorb it.  The model inverse (the default) has none to absorb.
    cfg = chapter["proposed"].config
    m = chapter["proposed"].metrics
    assert within(m.max_speed_m_per_s, cfg.planner.rated_speed, SIM_RTOL), m.max_speed_m_per_s
    assert within(m.max_corner_speed_m_per_s, cfg.planner_params.corner_speed_limit, SIM_RTOL)
    assert chapter["proposed"].plan.planner_params.rated_speed == cfg.planner.rated_speed
    goto = cfg.replace(kind="goto")
    on = run_experiment(goto)
    assert within(on.metrics.max_speed_m_per_s, cfg.planner.rated_speed, SIM_RTOL)
    off = run_experiment(goto.replace(speed_headroom="none")).metrics
    assert off.max_speed_m_per_s > cfg.planner.rated_speed  # what it absorbs
    # the plan's speeds were lowered, not the constraint: the report shows the reduced v_r
    assert on.plan.planner_params.rated_speed < cfg.planner.rated_speed


def test_speed_headroom_values():
    from mk3s_control.config import ConfigError, config_from_dict

    cfg = config_from_dict({"planner": {"speed_headroom": "none"}})
    assert cfg.planner.speed_headroom == "none"
    with pytest.raises(ConfigError, match='planner.speed_headroom must be "auto" or "none"'):
        config_from_dict({"planner": {"speed_headroom": "fast"}})
    with pytest.raises(ConfigError, match='planner.speed_headroom must be "auto" or "none"'):
        config_from_dict({"planner": {"speed_headroom": 2}})


@pytest.mark.parametrize(
    "sys",
    [
        servo_tf(15, 15),
        tracking_tf(15, 15),
        tracking_tf(30, 10, -40, -80, -150),
        tracking_tf(5, 30, complex(-50, 30), complex(-50, -30), -250),
    ],
    ids=["G", "T-chapter", "T-distinct", "T-complex"],
)
def test_impulse_samples_agree_with_python_control(sys):
    # the fast two-level powers of e^{A dt} against python-control's own sample-by-sample
    # recursion on the same grid; both are exact up to rounding, which grows like k eps
    # over k steps (1e-9 relative to the peak leaves room for 4e5 steps)
    from mk3s_control.models.frequency import impulse_samples

    t = np.linspace(0.0, 0.8, 40_001)
    ref = control.impulse_response(sys, t).outputs
    fast = impulse_samples(sys, t)
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
