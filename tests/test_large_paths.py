"""A path of 2000 corner points plans and simulates within the chapter's constraints (issue 13).

Above the former limit of 1000 points; the distance from the path
(constraint 7, the contour error) is the exact indexed one.  The path is a
seeded random walk of 3-5 cm steps with turns of 30-120 degrees inside the
chapter's workspace, so every corner needs an arc.
"""

import numpy as np
import pytest

import mk3s_control as mk
from mk3s_control.closedloop.loop import evaluate
from mk3s_control.planner.geometry import angle_at
from mk3s_control.planner.nearest import segment_distance
from mk3s_control.slack import SIM_RTOL, within


def _walk(n, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = np.array([0.28, -0.12, 0.08]), np.array([0.42, 0.12, 0.32])
    pts = [np.array([0.35, 0.0, 0.2])]
    d = np.array([1.0, 0.0, 0.0])
    while len(pts) < n:
        for _ in range(200):
            axis = rng.normal(size=3)
            axis -= axis.dot(d) * d
            axis /= np.linalg.norm(axis)
            turn = np.deg2rad(rng.uniform(30, 120))
            nd = np.cos(turn) * d + np.sin(turn) * axis
            p = pts[-1] + rng.uniform(0.03, 0.05) * nd
            if np.all(p > lo) and np.all(p < hi):
                pts.append(p)
                d = nd
                break
        else:
            d = (lo + hi) / 2 - pts[-1]
            d /= np.linalg.norm(d)
    return np.round(np.array(pts), 6)


# slow: the claim is the size (above the former limit of 1000 points), and the cost is
# linear in it: about 130 CPU s, most of it four plans of the 1999 lines and arcs by the
# closed-loop refinement.  A shorter walk proves a shorter path (the random polylines of
# test_planner_proposed.py are that, in the fast tier).
@pytest.mark.slow
def test_2000_points_plan_and_simulate_within_the_constraints():
    pts = _walk(2000)
    assert len(pts) == 2000
    turns = np.array([angle_at(pts[k - 1], pts[k], pts[k + 1]) for k in range(1, 1999)])
    assert np.all(turns < np.deg2rad(179))  # no point is collinear: 1998 corners
    cfg = mk.Config(points=[tuple(p) for p in pts])
    plan = mk.plan_experiment(cfg)
    assert plan.constraints.ok  # (5)-(7) on the plan, at every sample
    assert plan.check is not None and plan.check.ok  # the closed loop on the servos
    assert sum(lab.startswith("corner") for lab in np.unique(plan.trajectory.labels)) == 1998
    loop = evaluate(
        plan.trajectory,
        plan.path,
        cfg.robot_params,
        compensator=cfg.compensator.kind,
        poles=cfg.poles,
        settle_time=cfg.simulation.settle_time,
    )
    rho = cfg.planner.tolerance
    assert within(float(loop.contour_error.max()), rho, SIM_RTOL)
    # the contour error is the true distance from the path: check samples by brute force
    idx = np.linspace(0, len(loop.t) - 1, 2000).astype(int)
    brute = segment_distance(pts, loop.x[idx], method="brute")
    np.testing.assert_allclose(loop.contour_error[idx], brute, rtol=0, atol=1e-12)
