import math

import numpy as np
import pytest

from mk3s_control import ParameterError, RobotParams
from mk3s_control.planner import ObjectivePath, PlannerParams, check_constraints
from mk3s_control.trajectory import Trajectory

PATH = ObjectivePath([(0.30, 0, 0.1), (0.40, 0, 0.1), (0.40, 0.1, 0.1)])
ROBOT = RobotParams(max_joint_accel=(0.5, 1.0, 2.0))
PLANNER = PlannerParams(rated_speed=0.1, corner_speed=0.02, tolerance=1e-3)


def synthetic():
    """A hand-made trajectory whose report is known sample by sample."""
    n, ts = 12, 0.01
    t = ts * np.arange(n)
    qdd = np.zeros((n, 3))
    qdd[2:5, 1] = 1.0  # joint 2 at +limit on samples 2..4
    qdd[5:7, 0] = -0.5  # joint 1 at -limit on 5..6 (same piece)
    qdd[9, 2] = 2.2  # joint 3 at 1.1 x its limit in the corner
    qd = np.zeros((n, 3))
    qd[1:, 0] = np.cumsum(np.full(n - 1, 0.004))  # steps of 0.004 = 0.8 x 0.5 x 0.01
    x = np.tile([0.35, 0.0, 0.1], (n, 1))
    x[3] = [0.35, 0.0, 0.1005]  # 0.5 mm above the first segment
    x[10] = [0.40, 0.05, 0.1012]  # 1.2 mm above the second
    speed = np.full(n, 0.05)
    speed[4] = 0.099
    speed[8:11] = 0.021  # corner over its v_t
    labels = ["line1/forward"] * 8 + ["corner1"] * 3 + ["line2/forward"]
    return Trajectory(t=t, q=np.zeros((n, 3)), qd=qd, qdd=qdd, x=x, speed=speed, labels=labels)


def test_report_of_a_synthetic_trajectory():
    traj = synthetic()
    rep = check_constraints(traj, PATH, ROBOT, PLANNER)
    np.testing.assert_allclose(rep.accel_ratio, [1.0, 1.0, 1.1], rtol=1e-15)
    assert rep.max_line_speed == 0.099
    assert rep.max_corner_speed == 0.021
    assert rep.max_deviation == pytest.approx(1.2e-3, rel=1e-9)
    np.testing.assert_allclose(rep.velocity_step_ratio, [0.8, 0.0, 0.0], rtol=1e-12)
    got = [
        (iv.label, round(iv.t_start, 9), round(iv.t_end, 9), iv.joint, iv.sign)
        for iv in rep.at_limit
    ]
    assert got == [
        ("line1/forward", 0.02, 0.04, 2, 1),
        ("line1/forward", 0.05, 0.06, 1, -1),
        ("corner1", 0.09, 0.09, 3, 1),
    ]
    assert rep.at_limit_coverage(traj, "line1/forward") == pytest.approx(5 / 8)
    assert not rep.accel_ok and not rep.speed_ok and not rep.deviation_ok and not rep.ok
    with pytest.raises(ParameterError, match="label"):
        rep.at_limit_coverage(traj, "line9/middle")


def test_report_passes_within_the_limits():
    traj = synthetic()
    ok = Trajectory(
        t=traj.t,
        q=traj.q,
        qd=traj.qd,
        qdd=np.clip(traj.qdd, -0.5, 0.5),
        x=np.tile([0.35, 0.0, 0.1], (len(traj), 1)),
        speed=np.minimum(traj.speed, 0.02),
        labels=traj.labels,
    )
    rep = check_constraints(ok, PATH, ROBOT, PLANNER)
    assert rep.ok and rep.max_deviation == 0.0
    # a trajectory without corner samples has no corner speed
    lines = Trajectory(
        t=ok.t, q=ok.q, qd=ok.qd, qdd=ok.qdd, x=ok.x, speed=ok.speed, labels=["line1"] * len(ok)
    )
    assert math.isnan(check_constraints(lines, PATH, ROBOT, PLANNER).max_corner_speed)


@pytest.mark.parametrize("arg", ["traj", "path", "robot", "planner"])
def test_arguments_are_type_checked(arg):
    args = dict(traj=synthetic(), path=PATH, robot=ROBOT, planner=PLANNER)
    args[arg] = None
    with pytest.raises(ParameterError, match=arg):
        check_constraints(**args)
