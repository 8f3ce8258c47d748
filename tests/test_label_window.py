"""Where the robot is: the nearest planned label, searched within the servo's window.

A toolpath that crosses an earlier corner's arc (a laser path, lettering)
puts planned samples of two visits at the same place.  A robot that trails
its plan (Goto's chain: about 0.3 mm at 0.04 m/s) is nearer to the other
visit's samples there than to its own, so a search over the whole plan
labels it "corner" while it runs on a line at line speed; the closed-loop
check then lowered the corner speed again and again (the motion time grew
from 5.7 s to 24 000 s) before the plan was refused.  The search is limited
to the planned samples within ``label_window`` of the robot's own sample.
"""

import math

import numpy as np
import pytest

import mk3s_control as mk
from mk3s_control.closedloop.experiment import plan_experiment, run_experiment
from mk3s_control.closedloop.loop import LABEL_WINDOW_TIME_CONSTANTS, label_window, nearest_labels
from mk3s_control.exceptions import ParameterError
from mk3s_control.models.real_servo import ServoEffects
from mk3s_control.params import RobotParams
from mk3s_control.slack import SIM_RTOL, within

Z = 0.2
CORNER = [(0.35, 0.0, Z), (0.40, 0.0, Z), (0.40, 0.05, Z)]


def _slowest_time_constant(kp, kv):
    # independent of label_window's closed form: the roots of s^2 + Kv s + Kv Kp
    return max(
        -1.0 / np.roots([1.0, k_v, k_v * k_p]).real.max() for k_p, k_v in zip(kp, kv, strict=True)
    )


@pytest.mark.parametrize(
    "kp, kv, delay, lag",
    [
        ((15.0, 15.0, 15.0), (15.0, 15.0, 15.0), 0, 0.0),  # the chapter's: complex poles
        ((10.0, 12.0, 30.0), (100.0, 80.0, 40.0), 0, 0.0),  # overdamped joints
        ((15.0, 15.0, 15.0), (15.0, 15.0, 15.0), 3, 0.003),  # a delay and an actuator lag
    ],
)
def test_the_window_covers_ten_of_the_slowest_servo_time_constants(kp, kv, delay, lag):
    servo = RobotParams(position_gain=kp, velocity_gain=kv, input_delay=delay)
    effects = ServoEffects(actuator_lag=lag) if lag else None
    dt = 1e-3
    want = LABEL_WINDOW_TIME_CONSTANTS * _slowest_time_constant(kp, kv) / dt + delay + 3 * lag / dt
    got = label_window(servo, dt, effects)
    assert isinstance(got, int)
    # a whole number of samples, rounded up (1e-9: the two computations' rounding)
    assert want - 1e-9 <= got < want + 1 + 1e-9


@pytest.mark.parametrize("window", [-1, 2.5, "x"])
def test_a_bad_window_is_named(window):
    traj = plan_experiment(mk.Config(points=CORNER)).trajectory
    with pytest.raises(ParameterError, match="window"):
        nearest_labels(traj, traj.x, window)


@pytest.fixture(scope="module")
def crossing():
    """Goto's run of a path whose last stroke crosses the first corner's arc at its middle."""
    goto = mk.Config(points=CORNER).replace_key("compensator.kind", "goto")
    arc = plan_experiment(goto).trajectory
    on = arc.x[np.char.startswith(arc.labels.astype(str), "corner")]
    mid = on[len(on) // 2]
    d = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    points = CORNER + [(0.45, 0.05, Z), tuple(mid + 0.06 * d), tuple(mid - 0.05 * d)]
    cfg = goto.replace(points=[tuple(float(c) for c in p) for p in points])
    return cfg, run_experiment(cfg)


def _brute(planned, labels, x, window):
    """Label of the nearest planned sample, all of them or those within ``window``."""
    own = np.minimum(np.arange(len(x)), len(planned) - 1)
    out = []
    for rows in np.array_split(np.arange(len(x)), max(1, len(x) // 200)):
        d2 = ((x[rows, None, :] - planned[None, :, :]) ** 2).sum(axis=2)
        if window is not None:
            far = np.abs(np.arange(len(planned))[None, :] - own[rows, None]) > window
            d2[far] = np.inf
        out.append(labels[np.argmin(d2, axis=1)])
    return np.concatenate(out)


def test_the_crossing_stroke_is_on_its_line_not_on_the_earlier_arc(crossing):
    cfg, res = crossing
    loop, traj = res.closed_loop, res.trajectory
    window = label_window(cfg.robot_params, traj.sample_time)
    windowed = _brute(traj.x, traj.labels, loop.x, window)
    np.testing.assert_array_equal(loop.where, windowed)
    # the case is exercised: over the whole plan, robot samples of the last stroke are
    # labelled with the first corner (its arc lies under the stroke), and the moved labels
    # are all of another visit of the place: pieces planned wholly outside the window
    whole = _brute(traj.x, traj.labels, loop.x, None)
    moved = np.flatnonzero(whole != windowed)
    on_arc = [k for k in moved if whole[k] == "corner1"]
    assert on_arc and all(str(windowed[k]).startswith("line5") for k in on_arc)
    own = np.minimum(moved, len(traj) - 1)
    for k, i in zip(moved, own, strict=True):
        planned_at = np.flatnonzero(traj.labels == whole[k])
        assert np.abs(planned_at - i).min() > window


def test_goto_plans_the_crossing_path_at_about_its_first_pass_motion_time(crossing):
    cfg, res = crossing
    first = mk.plan_experiment(cfg.replace_key("planner.speed_headroom", "none"))
    # the check lowers the corner speed by its measured excess (a few percent with Goto's
    # overshoot), not by the line speed of the crossing stroke: the motion time barely moves
    assert res.trajectory.duration < 1.05 * first.trajectory.duration
    m = res.metrics
    assert within(m.max_corner_speed_m_per_s, cfg.planner.corner_speed, SIM_RTOL)
    assert within(m.max_line_speed_m_per_s, cfg.planner.rated_speed, SIM_RTOL)
    assert within(m.max_contour_error_m, cfg.planner.tolerance, SIM_RTOL)


def _reading(monkeypatch, ratios):
    """Make each closed-loop check read the arc speed as the next of ``ratios`` times v_t."""
    import dataclasses

    from mk3s_control.closedloop import headroom

    real = headroom.check_closed_loop
    seen = []

    def check(*args, **kwargs):
        got = real(*args, **kwargs)
        r = ratios[min(len(seen), len(ratios) - 1)]
        seen.append(r)
        runs = tuple(
            dataclasses.replace(run, max_arc_speed=r * got.corner_speed) for run in got.runs
        )
        return dataclasses.replace(got, runs=runs)

    monkeypatch.setattr(headroom, "check_closed_loop", check)
    return seen


def test_a_speed_that_does_not_follow_its_plan_is_refused_not_chased(monkeypatch):
    # a robot read at 3 v_t on the arcs whatever the plan: the first re-plan puts the corners
    # at v_t / 3, and when that changes nothing the loop stops and says why
    from mk3s_control.exceptions import PlanningError

    seen = _reading(monkeypatch, [3.0])
    with pytest.raises(PlanningError, match=r"does not follow the planned speed.*\"inverse\""):
        plan_experiment(mk.default_config())
    assert len(seen) == 2


def test_a_speed_that_follows_its_plan_slowly_is_still_refined(monkeypatch):
    # the excess halves with each re-plan: the plan goes below v_t / 2 and is not refused
    seen = _reading(monkeypatch, [3.0, 2.0, 1.0])
    plan = plan_experiment(mk.default_config())
    assert len(seen) == 3 and plan.refinements == 2
