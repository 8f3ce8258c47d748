"""The whole-path speed pass (``line_method = "topp"``, issue 20 items 4-5).

What is held, and why it must hold:

* constraints (5)-(7) at every sample (``check_constraints``) and (5), (6) between samples
  (``plan_violations``, 8 points per ms), on random dense paths with reversals and spikes
  (stop points), at the static limits and derated with speed: the pass imposes (5) at both
  ends of every interval and lowers each interval's limit by twice its bulge;
* rest at the path's ends and at every stop point, continuity of q and qd across every
  junction of pieces (the pieces' ends evaluated in continuous time);
* the motion time against toppra's optimum on the same geometry and limits (an
  independent solver): the pass is a time-optimal discretisation, so it is at most 1.02
  times the optimum (issue 20) and not below it by more than the discretisation error of
  toppra's extrapolated time (0.5 %);
* the choice of method ("auto": via up to AUTO_VIA_POINTS points) and the configuration's
  corner speed for a file path.
"""

import math

import numpy as np
import pytest

import mk3s_control as mk
from mk3s_control.config import config_from_dict
from mk3s_control.planner import ObjectivePath, PlannerParams, build_proposed_plan
from mk3s_control.planner.constraints import check_constraints
from mk3s_control.planner.geometry import ArcPiece
from mk3s_control.planner.limits import AccelLimits
from mk3s_control.planner.params import AUTO_VIA_POINTS
from mk3s_control.slack import PLAN_RTOL, within

ROBOT = mk.RobotParams()


def _dense_path(n, seed, reversals=0.03):
    """A random walk in the plane z = 0.2 m: 0.3-3 mm steps, turns of 0-100 degrees, reversals."""
    rng = np.random.default_rng(seed)
    heading, p = 0.0, np.array([0.0, 0.0])
    pts = [p]
    for _ in range(n - 1):
        turn = math.pi if rng.random() < reversals else math.radians(rng.uniform(0, 100))
        heading += turn * rng.choice([-1.0, 1.0])
        step = rng.uniform(3e-4, 3e-3) * np.array([math.cos(heading), math.sin(heading)])
        if np.any(np.abs(p + step) > 0.03):  # stay in a 60 mm square: turn back
            heading += math.pi
            step = -step
        p = p + step
        pts.append(p)
    xy = np.array(pts)
    return np.c_[0.35 + xy[:, 0], xy[:, 1], np.full(n, 0.2)]


def _plan(pts, **planner):
    path = ObjectivePath(pts)
    params = PlannerParams(line_method="topp", **planner)
    return path, params, build_proposed_plan(path, ROBOT, params)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("corner_speed", [0.02, "auto"])
def test_dense_paths_keep_the_constraints_at_and_between_samples(seed, corner_speed):
    from mk3s_control.optimal.joint_path import PlanPath, plan_violations

    path, params, plan = _plan(_dense_path(150, seed), corner_speed=corner_speed)
    assert plan.stops, "the random path has reversals: they must be stop points"
    traj = plan.sample()
    report = check_constraints(traj, path, ROBOT, params)
    assert report.accel_ok and report.speed_ok and report.deviation_ok, report
    worst = plan_violations(plan, PlanPath(plan, None), ts=params.sample_time)
    assert within(worst.worst, 1.0, PLAN_RTOL), worst


def test_speed_derated_limits_hold_at_the_joint_speeds():
    pts = _dense_path(80, 3)
    path = ObjectivePath(pts)
    params = PlannerParams(line_method="topp", corner_speed="auto")
    limits = AccelLimits.of(ROBOT.max_joint_accel).derive(
        scale=(0.9, 0.8, 0.85), speed_coef=(0.3, 0.4, 0.2)
    )
    plan = build_proposed_plan(path, ROBOT, params, limits)
    traj = plan.sample()
    report = check_constraints(traj, path, ROBOT, params, limits)
    assert report.accel_ok, report


def test_pieces_rest_at_stops_and_join_continuously():
    _, params, plan = _plan(_dense_path(120, 4))
    labels = [p.label for p in plan.pieces]
    geo = plan.path_pieces
    assert len(plan.pieces) == len(geo)
    for piece, g in zip(plan.pieces, geo, strict=True):
        assert piece.label == (g.label if isinstance(g, ArcPiece) else f"{g.label}/middle")
    assert not any("/forward" in s or "/reverse" in s for s in labels)
    q0, qd0 = plan.pieces[0].start()
    assert np.max(np.abs(qd0)) == 0.0
    for a, b in zip(plan.pieces[:-1], plan.pieces[1:], strict=True):
        qa, qda = a.end()
        qb, qdb = b.start()
        # the same Cartesian point and velocity on both sides, by IK on both
        np.testing.assert_allclose(qa, qb, rtol=0, atol=1e-9)
        np.testing.assert_allclose(qda, qdb, rtol=0, atol=1e-7)
    # two lines in a row meet at a stop point: the arm is at rest there
    for k, (g1, g2) in enumerate(zip(geo[:-1], geo[1:], strict=True)):
        if not isinstance(g1, ArcPiece) and not isinstance(g2, ArcPiece):
            assert np.max(np.abs(plan.pieces[k].end()[1])) <= 1e-12
    n_stops = sum(
        1
        for g1, g2 in zip(geo[:-1], geo[1:], strict=True)
        if not isinstance(g1, ArcPiece) and not isinstance(g2, ArcPiece)
    )
    assert n_stops == len(plan.stops)


@pytest.mark.slow
@pytest.mark.parametrize("corner_speed", [0.02, "auto"])
def test_motion_time_is_within_two_percent_of_toppra(corner_speed):
    pytest.importorskip("toppra")
    from mk3s_control.optimal import time_optimal

    path, params, plan = _plan(_dense_path(60, 5), corner_speed=corner_speed)
    m = 16 * len(plan.pieces)
    t1 = time_optimal(path, ROBOT, params, gridpoints=m, plan=plan).duration
    t2 = time_optimal(path, ROBOT, params, gridpoints=2 * m, plan=plan).duration
    optimum = 2 * t2 - t1  # Richardson: toppra's first-order grid error removed
    ratio = plan.duration / optimum
    assert 0.995 < ratio <= 1.02, (plan.duration, t1, t2)


def test_the_whole_path_pass_is_not_slower_than_the_via_points_on_the_chapter_path():
    # the via method (section 3.3) and the pass hold the same constraints on the same geometry;
    # the pass is time-optimal on it, so it may not be slower beyond its grid's error (1 %)
    path = ObjectivePath(mk.Config().path_points)
    via = build_proposed_plan(path, ROBOT, PlannerParams(line_method="via"))
    topp = build_proposed_plan(path, ROBOT, PlannerParams(line_method="topp"))
    assert topp.duration <= via.duration * 1.01, (topp.duration, via.duration)
    assert topp.duration >= 0.9 * via.duration, (topp.duration, via.duration)


def test_auto_uses_the_via_points_up_to_the_threshold():
    pts = _dense_path(AUTO_VIA_POINTS + 1, 6, reversals=0.0)
    assert PlannerParams().line_method_for(AUTO_VIA_POINTS) == "via"
    assert PlannerParams().line_method_for(AUTO_VIA_POINTS + 1) == "topp"
    assert PlannerParams(line_method="via").line_method_for(10**6) == "via"
    plan = build_proposed_plan(ObjectivePath(pts), ROBOT, PlannerParams())
    assert all(p.label.endswith("/middle") or p.label.startswith("corner") for p in plan.pieces)
    with pytest.raises(ValueError, match="^line_method must be one of .*got \"fast\"|got 'fast'"):
        PlannerParams(line_method="fast")


def test_a_file_path_runs_its_corners_at_auto_unless_the_corner_speed_is_given(tmp_path):
    gcode = tmp_path / "p.nc"
    gcode.write_text("G21 G90\nG1 X0 Y0\nG1 X10 Y0\nG1 X10 Y10\n", encoding="utf-8")
    where = {"file": str(gcode), "offset": [0.32, 0.0, 0.2]}
    assert config_from_dict({"path": where}).planner.corner_speed == "auto"
    given = config_from_dict({"path": where, "planner": {"corner_speed": 0.03}})
    assert given.planner.corner_speed == 0.03
    assert mk.Config(file=str(gcode), offset=[0.32, 0.0, 0.2]).planner.corner_speed == "auto"
    assert mk.Config().planner.corner_speed == 0.02  # the chapter's points keep v_t


def test_progress_rises_to_the_number_of_lines():
    calls = []
    path = ObjectivePath(_dense_path(200, 7))
    params = PlannerParams(line_method="topp")
    plan = build_proposed_plan(path, ROBOT, params, progress=lambda d, t: calls.append((d, t)))
    done = [d for d, _ in calls]
    assert {t for _, t in calls} == {len(plan.lines)}
    assert done[0] == 0 and done[-1] == len(plan.lines)
    assert all(b > a for a, b in zip(done[:-1], done[1:], strict=True))
