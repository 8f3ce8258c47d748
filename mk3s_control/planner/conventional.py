"""The conventional planner of section 4.1: uniform Cartesian speed along the sharp polyline."""

from __future__ import annotations

import math

import numpy as np

from mk3s_control.params import RobotParams
from mk3s_control.planner.params import PlannerParams
from mk3s_control.planner.path import ObjectivePath
from mk3s_control.planner.problem import PlanningProblem
from mk3s_control.trajectory import Trajectory

__all__ = ["plan_conventional"]

_DEFAULT_ROBOT = RobotParams()
_DEFAULT_PLANNER = PlannerParams()


def plan_conventional(
    path: ObjectivePath,
    robot: RobotParams = _DEFAULT_ROBOT,
    planner: PlannerParams = _DEFAULT_PLANNER,
) -> Trajectory:
    """Plan the chapter's baseline: constant end-effector speed through sharp corners.

    Parameters
    ----------
    path : ObjectivePath
        Objective path; its link lengths must be the robot's.
    robot : RobotParams, default RobotParams()
        Arm (link lengths).
    planner : PlannerParams, default PlannerParams()
        ``conventional_speed`` (0.05 m/s in section 4.1) and ``sample_time``.

    Returns
    -------
    Trajectory
        Samples ``t_k = k t_s``, ``k = 0 .. K`` with ``K = ceil(T / t_s)``
        and ``T = length / speed``; labels ``line1, line2, ...`` after the
        path segment each sample lies on (a sample exactly at a corner
        belongs to the outgoing segment).

    Raises
    ------
    ParameterError
        For arguments of the wrong type or mismatched link lengths.

    Notes
    -----
    Positions: ``q_k = IK(p_k)`` with ``p_k`` the point at arc length
    ``min(v t_k, length)`` of the polyline, so ``x_k = FK(q_k)`` is on
    the path to rounding (about 1e-16 m) and consecutive samples are
    ``v t_s`` apart along the path.

    How the discontinuities are represented:

    * ``qd_k = J(q_k)^-1 v u(t_k)`` with ``u`` the unit direction of the
      segment the sample lies on, so the speed is exactly ``v`` at every
      sample strictly between start and end; the joint velocity jumps at a
      corner (the Cartesian direction turns instantly).
    * ``qd_0 = 0`` and ``qd_K = 0``: the arm is at rest at the first and
      the last sample and jumps to (from) speed ``v`` within one sample.
    * ``qdd_k = (qd_{k+1} - qd_k) / t_s`` (``qdd_K = 0``): the constant
      acceleration over ``[t_k, t_{k+1})`` that produces the next sample's
      velocity.  A velocity jump thus shows as one sample of
      ``|jump| / t_s`` (at ``t_s = 1`` ms about a thousand times the
      jump), which is what a servo tracking these samples is asked for
      and what saturates it (S1-S3 in Fig. 6); on the straight parts it
      approximates the smooth ``d2q/ds2 v^2``.
    """
    arm = PlanningProblem(path, robot, planner).arm
    vel, ts = planner.conventional_speed, planner.sample_time
    total = path.length / vel
    k_end = max(1, math.ceil(total / ts - 1e-9))
    t = np.arange(k_end + 1) * ts
    x, seg = path.points_at(np.minimum(vel * t, path.length))
    xd = vel * path.directions[seg]
    xd[0] = 0.0
    xd[t >= total] = 0.0
    q, qd, _ = arm.joint_motion(x, xd, np.zeros_like(x), path.elbow, 0.0)
    q[:, 0] = np.unwrap(q[:, 0])
    # re-solve at the unwrapped angles (theta1 moved by multiples of 2 pi only)
    qd = np.linalg.solve(arm.jacobian(q), xd[..., None])[..., 0]
    qdd = np.zeros_like(qd)
    qdd[:-1] = np.diff(qd, axis=0) / ts
    speed = np.linalg.norm(arm.velocity(q, qd), axis=1)
    labels = np.array([f"line{s + 1}" for s in seg])
    x = arm.forward(q)
    return Trajectory(t=t, q=q, qd=qd, qdd=qdd, x=x, speed=speed, labels=labels)
