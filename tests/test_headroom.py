"""Closed-loop-aware planning (issue 11): start-up, demand between samples, the auto limits.

The guarantees checked here follow from the model, not from the code's output:

* a plan that starts at rest must start the arm at rest at its start; the
  same plan preceded by a rest period at ``q[0]`` is the reference (its arm
  is settled there when the motion begins);
* the fast engine must agree with python-control's where the demand leaves
  the limit only between two samples;
* with the defaults every random path plans and its closed loop meets
  (5)-(7) on the robot: no saturation at any instant, contour error within
  ``rho``, speed within ``v_r`` and ``v_t``.
"""

import numpy as np
import pytest

from mk3s_control.choices import COMPENSATOR_KINDS, ENGINES
from mk3s_control.closedloop.experiment import planning_limits, run_experiment
from mk3s_control.closedloop.headroom import check_closed_loop, headroom_limits
from mk3s_control.closedloop.loop import evaluate, taught_data
from mk3s_control.closedloop.simulate import simulate_servos
from mk3s_control.config import default_config
from mk3s_control.exceptions import Mk3sError, PlanningError
from mk3s_control.params import CompensatorPoles, RobotParams
from mk3s_control.planner import ObjectivePath, PlannerParams, plan_proposed
from mk3s_control.slack import SIM_RTOL, within
from mk3s_control.trajectory import Trajectory

CHAPTER = [(0.35, 0, 0.1), (0.41, 0.1, 0.15), (0.28, -0.1, 0.3), (0.35, 0, 0.35)]
ROBOT = RobotParams()
DT = 1e-3


@pytest.fixture(scope="module")
def short_plan():
    """A one-segment plan (rest to rest) and the same plan after 0.3 s at rest at its start."""
    path = ObjectivePath(CHAPTER[:2])
    traj = plan_proposed(path, ROBOT, PlannerParams())
    n = 300
    lead = Trajectory(
        t=np.arange(n + len(traj)) * DT,
        q=np.vstack([np.repeat(traj.q[:1], n, axis=0), traj.q]),
        qd=np.vstack([np.zeros((n, 3)), traj.qd]),
        qdd=np.vstack([np.zeros((n, 3)), traj.qdd]),
        x=np.vstack([np.repeat(traj.x[:1], n, axis=0), traj.x]),
        speed=np.concatenate([np.zeros(n), traj.speed]),
        labels=np.concatenate([np.full(n, "rest"), traj.labels]),
    )
    return path, traj, lead, n


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("kind", COMPENSATOR_KINDS)
def test_a_plan_starting_at_rest_has_no_start_up_transient(short_plan, kind, engine):
    path, traj, lead, n = short_plan
    sl = slice(0, 1500) if engine == "control" else slice(None)  # the reference is slow
    short = Trajectory(
        *(getattr(traj, f)[sl] for f in ("t", "q", "qd", "qdd", "x", "speed")),
        labels=traj.labels[sl],
    )
    longer = Trajectory(
        *(getattr(lead, f)[: n + len(short)] for f in ("t", "q", "qd", "qdd", "x", "speed")),
        labels=lead.labels[: n + len(short)],
    )
    # servos with ample limits: the start-up transient is linear, and a saturation
    # (this plan is at the true limits) would keep a difference alive
    real = ROBOT.replace(max_joint_accel=(10.0, 10.0, 10.0))
    kw = {"compensator": kind, "settle_time": 0, "engine": engine, "real_robot": real}
    a = evaluate(short, path, ROBOT, **kw)
    b = evaluate(longer, path, ROBOT, **kw)
    assert not a.response.saturated[:-5].any()  # (a cut plan jumps at its last sample)
    # the arm starts at the plan's start, at rest
    np.testing.assert_array_equal(a.response.theta[0], short.q[0])
    np.testing.assert_array_equal(a.response.thetad[0], 0.0)
    err = np.abs(a.response.theta - short.q).max(axis=1)
    if kind == "zpetc":
        # two samples of preview are missing before t = 0 (they would move the arm early);
        # what remains is far below the 1.6-2.9 mrad an arm started at u[0] would lag
        assert err[:50].max() <= 1e-4
        # and the perturbation they leave (6.6e-6 rad) decays with the servo's
        # sigma = Kv / 2 = 7.5 1/s: e^-4.5 of it, below 1e-6 rad, after 0.6 s
        diff = np.abs(a.response.theta - b.response.theta[n:]).max(axis=1)
        assert diff.max() <= 1e-4 and diff[600:].max() <= 1e-6
    else:
        # the same motion as after 0.3 s at rest: no transient of its own
        np.testing.assert_allclose(a.response.theta, b.response.theta[n:], atol=1e-9, rtol=0)
        np.testing.assert_allclose(a.response.thetad, b.response.thetad[n:], atol=1e-8, rtol=0)
    # and it never starts further from the plan than it runs later
    assert err[:50].max() <= err.max() + 1e-12


def test_the_fast_engine_sees_saturation_between_two_samples():
    """A held sample whose demand is within the limit at both ends but peaks above it between.

    Eq. (4) held: ``z = Kv (Kp (u - theta) - thetad)`` obeys ``z'' = -Kv (z' + Kp z)``, so
    with ``z(0)`` just below the limit and rising (``z'(0) > 0``) it peaks inside the
    sample and falls back; the premises are asserted below.
    """
    kp = kv = 100.0
    amax = 0.72
    z0 = np.array([0.7193, 0.7191, 0.7195])
    tau = DT / 2  # where the peak should be: z' = tau z'' there, to first order
    zd0 = tau * kv * kp * z0 / (1 - tau * kv)
    w0 = -(zd0 / kv + z0) / kp
    x0 = np.column_stack([np.zeros(3), w0])
    u = np.zeros((40, 3))
    u[0] = (z0 / kv + w0) / kp
    ref = simulate_servos(u, DT, kp, kv, amax, engine="control", initial_state=x0)
    fast = simulate_servos(u, DT, kp, kv, amax, engine="fast", initial_state=x0)
    assert np.all(np.abs(fast.demand[0]) <= amax) and np.all(np.abs(fast.demand_end[0]) <= amax)
    assert np.all(fast.peak_demand[0] > amax) and fast.saturated[0].all()
    np.testing.assert_allclose(fast.theta, ref.theta, atol=1e-9, rtol=0)
    np.testing.assert_allclose(fast.thetad, ref.thetad, atol=1e-8, rtol=0)


def test_peak_demand_is_the_maximum_over_the_sample():
    # a dense resolution of the held sample (no saturation) against the closed form
    rng = np.random.default_rng(3)
    u = np.cumsum(rng.normal(scale=2e-4, size=(400, 3)), axis=0)
    resp = simulate_servos(u, DT, (15.0, 4.0, 30.0), (15.0, 100.0, 30.0), np.inf)
    sub = 200
    for j, (kp, kv) in enumerate(((15.0, 15.0), (4.0, 100.0), (30.0, 30.0))):
        fine = simulate_servos(
            np.repeat(u[:, j : j + 1], sub, axis=0).repeat(3, axis=1),
            DT / sub,
            kp,
            kv,
            np.inf,
            initial_state=np.tile([u[0, j], 0.0], (3, 1)),
        )
        dense = np.abs(fine.demand[:, 0])[: (len(u) - 1) * sub]
        blocks = np.maximum.reduceat(dense, np.arange(0, len(dense), sub))
        # the end of coarse sample k: its own held input, the state at t_k+1
        th, w = fine.theta[sub::sub, 0], fine.thetad[sub::sub, 0]
        ends = np.abs(kv * (kp * (u[:-1, j] - th[: len(u) - 1]) - w[: len(u) - 1]))
        blocks = np.maximum(blocks, ends)
        # the fine grid resolves the extremum to (dt/sub)^2 |z''| / 8, far below 1e-6; its
        # 80000 steps carry rounding of Kp Kv times ~1e-11 rad
        np.testing.assert_allclose(resp.peak_demand[:-1, j], blocks, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("kind", ["inverse", "goto"])
def test_auto_limits_follow_the_demand_model(kind):
    cfg = default_config().replace(kind=kind)
    lim = planning_limits(cfg)
    from mk3s_control import tracking_tf
    from mk3s_control.models.frequency import impulse_l1_norm

    kp, kv = 15.0, 15.0
    # ||h_T||_1, 1.212 (test_closed_loop holds it against the step's total variation)
    h = 1.0 if kind == "inverse" else impulse_l1_norm(tracking_tf(kp, kv))
    np.testing.assert_allclose(lim.scale, (1 - 1e-3) / (h * (1 + kv * DT / 2)), rtol=1e-4)
    np.testing.assert_allclose(lim.speed_coef, kp * kv * DT / 2, rtol=1e-12)
    # a joint at rest keeps almost all of its limit, a fast one loses the ripple
    assert lim.at(np.zeros(3))[0] == pytest.approx(0.72 * lim.scale[0], rel=1e-12)
    assert lim.at(np.full(3, 0.5))[0] == pytest.approx(lim.scale[0] * (0.72 - 0.05625))


def test_a_servo_box_derates_for_its_stiffest_corner():
    stiff = ROBOT.replace(position_gain=(18.0, 18.0, 18.0), velocity_gain=(18.0, 18.0, 18.0))
    one = headroom_limits(ROBOT, [ROBOT], "inverse", CompensatorPoles(), DT)
    two = headroom_limits(ROBOT, [ROBOT, stiff], "inverse", CompensatorPoles(), DT)
    assert np.all(np.asarray(two.speed_coef) == pytest.approx(0.5 * 18 * 18 * DT))
    assert np.all(np.asarray(two.scale) < np.asarray(one.scale))


def test_check_covers_every_servo_and_names_what_broke():
    path = ObjectivePath(CHAPTER)
    cfg = default_config()
    res = run_experiment(cfg)
    stiff = ROBOT.replace(position_gain=(18.0, 18.0, 18.0), velocity_gain=(18.0, 18.0, 18.0))
    check = check_closed_loop(
        res.trajectory,
        path,
        ROBOT,
        [ROBOT, stiff],
        compensator="inverse",
        poles=CompensatorPoles(),
        rated_speed=0.15,
        corner_speed=0.02,
        tolerance=1e-3,
        settle_time=0.5,
    )
    assert len(check.runs) == 2 and within(check.runs[0].demand_ratio, 1.0, SIM_RTOL)
    # the plan sits at the nominal servo's limit: a stiffer one demands more
    assert not within(check.runs[1].demand_ratio, 1.0, SIM_RTOL) and not check.ok
    assert any("demands" in v for v in check.violations())


def _random_paths(count, seed):
    rng = np.random.default_rng(seed)
    lo, hi = np.array([0.25, -0.15, 0.05]), np.array([0.45, 0.15, 0.35])
    out = []
    while len(out) < count:
        pts = lo + (hi - lo) * rng.random((int(rng.integers(3, 6)), 3))
        try:
            ObjectivePath(pts)
        except Mk3sError:
            continue
        out.append(tuple(map(tuple, pts)))
    return out


@pytest.mark.parametrize("points", _random_paths(8, seed=11))
def test_every_random_path_plans_and_its_closed_loop_meets_5_to_7(points):
    res = run_experiment(default_config().replace(points=points))
    m = res.metrics
    assert within(m.max_demand_over_limit, 1.0, SIM_RTOL)  # no saturation at any instant
    assert max(m.saturated_fraction) == 0.0
    assert within(m.max_contour_error_m, 1e-3, SIM_RTOL)
    assert within(m.max_line_speed_m_per_s, 0.15, SIM_RTOL)
    corner = m.max_corner_speed_m_per_s
    assert np.isnan(corner) or within(corner, 0.02, SIM_RTOL)
    assert res.constraints.ok  # the planner's own report, against its derated limits


@pytest.mark.parametrize(
    ("key", "value"),
    [("planner.sample_time", 0.02), ("planner.rated_speed", 0.05), ("planner.tolerance", 2e-4)],
)
def test_extreme_settings_plan_within_the_limits(key, value):
    res = run_experiment(default_config().replace_key(key, value))
    m = res.metrics
    assert within(m.max_demand_over_limit, 1.0, SIM_RTOL)
    assert within(m.max_contour_error_m, res.config.planner.tolerance, SIM_RTOL)


def test_a_refusal_names_what_to_change():
    # nothing can keep this servo within rho: its error alone is ~2 mm
    cfg = default_config().replace_key("real_servo.position_gain", (12.0, 15.0, 18.0))
    with pytest.raises(PlanningError, match="planner.tolerance"):
        run_experiment(cfg.replace(error_budget="auto"))


def test_taught_inverse_is_the_held_mean_of_the_continuous_inverse():
    # independent: integrate q + qd/Kp + qdd/(Kp Kv) of a smooth move over each sample
    t = np.arange(800) * DT
    s = np.clip((t - 0.1) / 0.5, 0, 1)
    q = 0.3 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    qd = 0.3 * (30 * s**2 - 60 * s**3 + 30 * s**4) / 0.5
    qs = np.column_stack([q, -q, 2 * q])
    qds = np.column_stack([qd, -qd, 2 * qd])
    u = taught_data(qs, DT, ROBOT, kind="inverse", qd=qds, qdd=np.zeros_like(qs))
    sub = 400
    tf = (np.arange(len(t) * sub) + 0.5) * DT / sub  # midpoints of the fine intervals
    sf = np.clip((tf - 0.1) / 0.5, 0, 1)
    qf = 0.3 * (10 * sf**3 - 15 * sf**4 + 6 * sf**5)
    qdf = 0.3 * (30 * sf**2 - 60 * sf**3 + 30 * sf**4) / 0.5
    qddf = 0.3 * (60 * sf - 180 * sf**2 + 120 * sf**3) / 0.25 * ((tf > 0.1) & (tf < 0.6))
    cont = qf + qdf / 15 + qddf / 225
    mean = cont.reshape(len(t), sub).mean(axis=1)
    # midpoint-rule error ~ dt^2 |u''| / 24 / sub^2, and q is quintic (not cubic) per sample
    np.testing.assert_allclose(u[:-1, 0], mean[:-1], atol=1e-9)


def test_where_is_the_nearest_planned_label_even_far_from_the_plan():
    # the bounded search must give the brute-force answer, also where the robot is far off
    # its plan (the conventional run cuts the corners by 10 mm)
    res = run_experiment(default_config(), method="conventional")
    loop, traj = res.closed_loop, res.trajectory
    pick = np.arange(0, len(loop.x), 13)
    brute = []
    for chunk in np.array_split(pick, 10):
        d2 = ((loop.x[chunk, None, :] - traj.x[None, :, :]) ** 2).sum(axis=2)
        brute.append(traj.labels[np.argmin(d2, axis=1)])
    np.testing.assert_array_equal(loop.where[pick], np.concatenate(brute))


@pytest.mark.parametrize("kind", ["inverse", "zpetc"])
def test_the_plans_taught_data_is_its_own(kind):
    # plan_experiment reuses the taught data of its closed-loop check (computed with the
    # settling samples after the plan): the same numbers as computed on the plan alone
    from mk3s_control.closedloop.experiment import plan_experiment

    cfg = default_config().replace(kind=kind)
    plan = plan_experiment(cfg)
    t = plan.trajectory
    u = taught_data(
        t.q, t.sample_time, cfg.robot_params, kind=kind, poles=cfg.poles, qd=t.qd, qdd=t.qdd
    )
    np.testing.assert_array_equal(plan.taught, u)


@pytest.mark.parametrize("kind", ["inverse", "goto"])
@pytest.mark.parametrize("deg", [5.0, 1.0])
def test_sharp_slow_corners_plan_and_hold_5_to_7_in_closed_loop(kind, deg):
    # issue 13: paths with slow corners ended in "the headroom did not converge"; the corner
    # speed follows from (5) there, so lowering v_t could not help.  Now they plan at once,
    # and since issue 20 a corner this sharp is a stop point: no arc, so no corner speed
    import math

    b = math.radians(deg)
    a, c = np.array([0.25, 0, 0.2]), np.array([0.40, 0, 0.2])
    pts = (tuple(a), tuple(c), tuple(c + 0.1 * np.array([-math.cos(b), math.sin(b), 0])))
    res = run_experiment(default_config().replace(points=pts, kind=kind))
    m = res.metrics
    assert within(m.max_demand_over_limit, 1.0, SIM_RTOL)
    assert within(m.max_contour_error_m, 1e-3, SIM_RTOL)
    assert math.isnan(m.max_corner_speed_m_per_s) and m.max_vertex_miss_m < 1e-6
