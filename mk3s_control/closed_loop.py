"""Closed loop: planned trajectory -> compensator -> saturating servos -> end effector.

This is the ``compensate -> simulate`` part of the pipeline
``path -> plan -> compensate -> simulate -> metrics -> report``:
:func:`taught_data` turns a planned joint trajectory into the data sent to
the servo controller, :func:`evaluate` runs it through the servos of
eq. (4) and measures the end-effector's distance from the objective path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import validation as v
from .choices import COMPENSATOR_KINDS
from .compensator import compensate, interval_inverse_compensate, zpetc_compensate
from .exceptions import ParameterError
from .kinematics import Arm
from .params import CompensatorPoles, RobotParams
from .simulate import ServoResponse, simulate_servos

__all__ = [
    "COMPENSATORS",
    "ClosedLoopResult",
    "arc_error_estimate",
    "nearest_labels",
    "taught_data",
    "evaluate",
]

#: Compensator kinds understood by :func:`taught_data`.
COMPENSATORS = COMPENSATOR_KINDS

#: Label of the samples appended after the plan, while the servos settle.
SETTLE_LABEL = "settle"


def nearest_labels(trajectory, x) -> np.ndarray:
    """Label of the planned point nearest to each position.

    Parameters
    ----------
    trajectory : Trajectory
        The plan (positions ``trajectory.x`` and ``labels``).
    x : array_like, shape (n, 3)
        End-effector positions [m].

    Returns
    -------
    ndarray of str, shape (n,)
        ``trajectory.labels`` at the planned sample closest to each point.
    """
    return _nearest_labels(trajectory, v.finite_array("x", x, last_dim=3))


def _nearest_labels(trajectory, x):
    from scipy.spatial import cKDTree

    tree = cKDTree(trajectory.x)
    # the robot runs close to its plan: a bounded search (ten sample spacings) prunes most of
    # the tree; the few points it leaves without a neighbour are searched again unbounded
    steps = np.diff(trajectory.x, axis=0)
    bound = 10.0 * float(np.sqrt(np.max(np.einsum("ij,ij->i", steps, steps), initial=0.0)))
    dist, idx = tree.query(x, distance_upper_bound=bound if bound > 0 else np.inf)
    far = np.flatnonzero(np.isinf(dist))
    if far.size:
        idx[far] = tree.query(x[far])[1]
    return trajectory.labels[idx]


def taught_data(q, dt, robot=None, *, kind="goto", poles=None, qd=None, qdd=None) -> np.ndarray:
    """Taught data for the servo controller from a planned joint trajectory.

    Parameters
    ----------
    q : array_like, shape (n, 3)
        Planned (realizable) joint trajectory [rad], sampled every ``dt``.
    dt : float
        Sample time [s].
    robot : RobotParams, optional
        The servo model the compensator inverts (gains ``Kp, Kv`` per
        joint); default :class:`~mk3s_control.params.RobotParams`.
    kind : {"goto", "none", "inverse", "zpetc"}, keyword-only
        ``"goto"``: the compensator of eq. (16) (Tustin, starting at rest);
        ``"none"``: the trajectory itself is sent;
        ``"inverse"``: the inverse of the eq. (4) servo,
        ``q + qd/Kp + qdd/(Kp Kv)``, averaged over each held sample from the
        plan's own samples and velocities
        (:func:`~mk3s_control.compensator.interval_inverse_compensate`);
        ``"zpetc"``: Tomizuka's zero phase error tracking controller for the
        ZOH servo (:func:`~mk3s_control.compensator.zpetc_compensate`).
    poles : CompensatorPoles, optional
        Poles of the Goto compensator; default the chapter's
        ``(-60, -60, -200)`` rad/s.
    qd, qdd : array_like, shape (n, 3), keyword-only
        The plan's velocities [rad/s] and accelerations [rad/s^2]; ``qd`` is
        required for ``"inverse"``, ``qdd`` is not used (the held sample's
        mean acceleration follows from ``qd``).

    Returns
    -------
    ndarray, shape (n, 3)
        Taught data ``u`` [rad].

    Raises
    ------
    ParameterError
        For an unknown ``kind`` or invalid arguments.

    Notes
    -----
    Section 3.4 and eq. (16).
    """
    robot = RobotParams() if robot is None else robot
    poles = CompensatorPoles() if poles is None else poles
    if kind not in COMPENSATORS:
        raise ParameterError(f"kind must be one of {COMPENSATORS}, got {kind!r}")
    if not isinstance(robot, RobotParams):
        raise ParameterError(f"robot must be a RobotParams, got {type(robot).__name__}")
    if not isinstance(poles, CompensatorPoles):
        raise ParameterError(f"poles must be a CompensatorPoles, got {type(poles).__name__}")
    kp, kv = robot.position_gain, robot.velocity_gain
    if kind == "none":
        return np.array(v.finite_array("q", q), copy=True)
    if kind == "inverse":
        if qd is None:
            raise ParameterError('kind="inverse" needs the plan\'s qd and qdd')
        return interval_inverse_compensate(q, qd, dt, kp, kv)
    if kind == "zpetc":
        return zpetc_compensate(q, dt, kp, kv)
    return compensate(q, dt, kp, kv, poles=poles)


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """What the robot does when a planned trajectory is sent through the compensator.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s]: the plan's, then ``settle_time`` more.
    planned_samples : int
        Number of samples belonging to the plan (the rest is settling).
    labels : ndarray of str, shape (n,)
        The plan's segment labels, then ``"settle"`` (by time).
    where : ndarray of str, shape (n,)
        The label of the planned point nearest to the end effector (by
        position): the piece the robot is actually on, which lags the plan.
    q : ndarray, shape (n, 3)
        Planned joint trajectory [rad], held at its end while settling.
    u : ndarray, shape (n, 3)
        Taught data [rad].
    response : ServoResponse
        Joint response of the (real) servos.
    x : ndarray, shape (n, 3)
        End-effector position [m].
    speed : ndarray, shape (n,)
        End-effector speed [m/s].
    contour_error : ndarray, shape (n,)
        Shortest distance from the objective path [m].
    accel_max : ndarray, shape (3,)
        The real servos' acceleration limits [rad/s^2].
    """

    t: np.ndarray
    planned_samples: int
    labels: np.ndarray
    where: np.ndarray
    q: np.ndarray
    u: np.ndarray
    response: ServoResponse
    x: np.ndarray
    speed: np.ndarray
    contour_error: np.ndarray
    accel_max: np.ndarray

    @property
    def sample_time(self) -> float:
        """Sampling interval [s]."""
        return float(self.t[1] - self.t[0])

    def __repr__(self) -> str:
        from .display import short_repr

        return short_repr(
            "ClosedLoopResult",
            {
                "samples": int(self.t.shape[0]),
                "planned_samples": self.planned_samples,
                "sample_time": self.sample_time,
                "max_contour_error_m": float(self.contour_error.max()),
                "saturated_samples": tuple(int(k) for k in self.response.saturated.sum(axis=0)),
            },
        )

    def to_timeresponse(self):
        """Return the run as python-control's ``TimeResponseData``, signals named.

        Returns
        -------
        control.TimeResponseData
            ``time`` [s]; inputs ``u1..u3``, the taught data [rad] that
            drive the servos; outputs ``theta1..3`` [rad], ``thetad1..3``
            [rad/s], ``thetadd1..3`` [rad/s^2], ``demand1..3`` [rad/s^2]
            (unsaturated), the end effector's ``x, y, z`` [m], ``speed``
            [m/s] and ``contour_error`` [m]; states ``theta1, thetad1, ...``.
            The plan's ``q`` is the trajectory's (``ExperimentResult.trajectory``),
            not a signal of the servos.

        Notes
        -----
        Names as in the files: ``q`` the planned joint angle, ``u`` the
        taught data, ``theta`` the servo's angle (eq. 1, 2, 4).
        """
        import control

        servo = self.response.to_timeresponse()
        extra = np.vstack([self.x.T, self.speed[None, :], self.contour_error[None, :]])
        return control.TimeResponseData(
            np.asarray(self.t),
            np.vstack([np.asarray(servo.y), extra]),
            np.asarray(servo.x),
            np.asarray(self.u).T,
            issiso=False,
            output_labels=list(servo.output_labels) + ["x", "y", "z", "speed", "contour_error"],
            state_labels=list(servo.state_labels),
            input_labels=["u1", "u2", "u3"],
            sysname="closed_loop",
            title="Taught data through the saturating servos",
        )


def evaluate(
    trajectory,
    path,
    robot=None,
    *,
    compensator="goto",
    poles=None,
    real_robot=None,
    settle_time=0.5,
    engine="fast",
) -> ClosedLoopResult:
    """Run a planned trajectory through compensator and saturating servos.

    Parameters
    ----------
    trajectory : Trajectory
        Planned joint trajectory (proposed or conventional planner).
    path : ObjectivePath
        The objective path; the contour error is the distance from it.
    robot : RobotParams, optional
        The nominal model: link lengths, and the gains the compensator
        inverts.  Default :class:`~mk3s_control.params.RobotParams`.
    compensator : {"goto", "none", "inverse", "zpetc"}, keyword-only
        See :func:`taught_data`.
    poles : CompensatorPoles, optional
        Compensator poles; default the chapter's.
    real_robot : RobotParams, optional
        The servos that actually run (gains and limits), for model-error
        studies; default ``robot``.  Its link lengths must equal
        ``robot``'s.
    settle_time : float, keyword-only, default 0.5
        Time [s] simulated after the plan ends, the taught data held at its
        last value, so the final settling error can be measured.  May be 0.
    engine : {"fast", "control"}, keyword-only
        Simulation engine (:func:`~mk3s_control.simulate.simulate_servos`).

    Returns
    -------
    ClosedLoopResult

    Raises
    ------
    ParameterError
        For invalid arguments.

    Notes
    -----
    The servos start in the plan's first state ``(q[0], qd[0])`` (at rest
    for the planners' trajectories), and the first taught sample starts the
    motion: the model-based compensators' ``u[0]`` differs from ``q[0]`` by
    the feedforward ``qdd(0) / (Kp Kv)``, and an arm started at ``u[0]``
    would have to catch up.  Eq. (1), (2), (4), (16); the contour error is
    ``e`` of constraint (7).
    """
    from .trajectory import Trajectory

    robot = RobotParams() if robot is None else robot
    real = robot if real_robot is None else real_robot
    if not isinstance(trajectory, Trajectory):
        raise ParameterError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
    if not hasattr(path, "distance"):
        raise ParameterError(f"path must be an ObjectivePath, got {type(path).__name__}")
    if not isinstance(real, RobotParams):
        raise ParameterError(f"real_robot must be a RobotParams, got {type(real).__name__}")
    if real.link_lengths != robot.link_lengths:
        raise ParameterError("real_robot.link_lengths must equal robot.link_lengths")
    settle_time = float(settle_time)
    if not np.isfinite(settle_time) or settle_time < 0:
        raise ParameterError(f"settle_time must be finite and >= 0 s, got {settle_time!r}")

    dt = trajectory.sample_time
    n_plan = len(trajectory)
    n_extra = int(round(settle_time / dt))
    q = np.vstack([trajectory.q, np.repeat(trajectory.q[-1:], n_extra, axis=0)])
    rest = np.zeros((n_extra, 3))
    labels = np.concatenate([trajectory.labels, np.full(n_extra, SETTLE_LABEL)])
    u = taught_data(
        q,
        dt,
        robot,
        kind=compensator,
        poles=poles,
        qd=np.vstack([trajectory.qd, rest]),
        qdd=np.vstack([trajectory.qdd, rest]),
    )
    resp = simulate_servos(
        u,
        dt,
        real.position_gain,
        real.velocity_gain,
        real.max_joint_accel,
        initial_state=np.column_stack([trajectory.q[0], trajectory.qd[0]]),
        engine=engine,
    )
    arm = Arm(robot.link_lengths)
    x = arm.forward(resp.theta)
    speed = arm.speed(resp.theta, resp.thetad)
    return ClosedLoopResult(
        t=trajectory.t[0] + np.arange(n_plan + n_extra) * dt,
        planned_samples=n_plan,
        labels=labels,
        where=_nearest_labels(trajectory, x),
        q=q,
        u=u,
        response=resp,
        x=x,
        speed=speed,
        contour_error=path.distance(x),
        accel_max=np.asarray(real.max_joint_accel, float),
    )


def arc_error_estimate(trajectory, robot=None, *, compensator="goto", poles=None, real_robot=None):
    """Estimate the servos' tracking error on the arcs of a plan, joint by joint [m].

    Parameters
    ----------
    trajectory : Trajectory
        The planned trajectory (arcs labelled ``corner*``).
    robot : RobotParams, optional
        The nominal model: its link lengths give the Jacobian.  Default
        :class:`~mk3s_control.params.RobotParams`.
    compensator : {"goto", "none", "inverse", "zpetc"}, keyword-only
        The servo chain ``H_j``: ``T_j = G_j F_j`` with the Goto
        compensator, ``G_j`` without; the model inverses give ``H = 1``
        and the estimate 0.
    poles : CompensatorPoles, optional
        Compensator poles; default the chapter's.
    real_robot : RobotParams, optional
        The servos that run (their gains ``Kp_j, Kv_j`` make ``H_j``);
        default ``robot``.

    Returns
    -------
    float
        The largest, over the arcs, of the amplitude of the steady-state
        tracking error of a circle of the arc's radius ``r`` run at its
        speed ``v`` (``w = v / r``); with equal chains on all joints this
        is ``r |1 - H(j w)|``.

    Raises
    ------
    ParameterError
        For invalid arguments.

    Notes
    -----
    On an arc with centre ``G``, start direction ``e1`` and direction of
    travel ``e2``, ``x - G = Re(r (e1 - j e2) e^{j w t})``.  Joint ``j``
    moves, to first order in ``r``, by ``Re(b_j e^{j w t})`` with
    ``b = r J^-1 (e1 - j e2)`` (``J`` of eq. 2 at the arc's middle sample)
    and lags by ``Re((1 - H_j(j w)) b_j e^{j w t})``; the end effector's
    error is ``Re(a e^{j w t})`` with ``a = J ((1 - H_j(j w)) b_j)_j``, an
    ellipse whose largest semi-axis is returned.  ``r``, ``G`` and ``v``
    are measured on the plan (circle through the first, middle and last
    sample of the arc; mean speed).  Eq. (2), (4), (16).
    """
    from .compensator import tracking_tf
    from .servo import servo_tf
    from .trajectory import Trajectory

    robot = RobotParams() if robot is None else robot
    real = robot if real_robot is None else real_robot
    poles = CompensatorPoles() if poles is None else poles
    if not isinstance(trajectory, Trajectory):
        raise ParameterError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
    for name, val, cls in (
        ("robot", robot, RobotParams),
        ("real_robot", real, RobotParams),
        ("poles", poles, CompensatorPoles),
    ):
        if not isinstance(val, cls):
            raise ParameterError(f"{name} must be a {cls.__name__}, got {type(val).__name__}")
    if compensator not in COMPENSATORS:
        raise ParameterError(f"compensator must be one of {COMPENSATORS}, got {compensator!r}")
    if compensator in ("inverse", "zpetc"):
        return 0.0
    gains = list(zip(real.position_gain, real.velocity_gain, strict=True))
    if compensator == "goto":
        chains = [tracking_tf(kp, kv, poles.mu1, poles.mu2, poles.gamma) for kp, kv in gains]
    else:
        chains = [servo_tf(kp, kv) for kp, kv in gains]
    arm = Arm(robot.link_lengths)
    worst = 0.0
    for label, a, b in trajectory.segments():
        if not label.startswith("corner") or b - a < 3:
            continue
        mid = a + (b - a) // 2
        circle = _circle(trajectory.x[a], trajectory.x[mid], trajectory.x[b - 1])
        if circle is None:
            continue
        radius, e1, e2 = circle
        omega = float(np.mean(trajectory.speed[a:b])) / radius
        lag = np.array([1.0 - complex(h(1j * omega)) for h in chains])
        jac = arm.jacobian(trajectory.q[mid])
        amp = np.linalg.solve(jac, radius * (e1 - 1j * e2))
        err = jac @ (lag * amp)
        p, q, s = err.real @ err.real, err.imag @ err.imag, err.real @ err.imag
        worst = max(worst, float(np.sqrt(0.5 * (p + q) + np.hypot(0.5 * (p - q), s))))
    return worst


def _circle(p0, p1, p2):
    """Radius, unit start direction ``e1`` and direction of travel ``e2`` of the circle p0-p1-p2.

    None for collinear points.
    """
    u, w = p1 - p0, p2 - p0
    n = np.cross(u, w)
    nn = n @ n
    if nn <= 0:
        return None
    s01, s12, s02 = np.linalg.norm(u), np.linalg.norm(p2 - p1), np.linalg.norm(w)
    radius = s01 * s12 * s02 / (2 * np.sqrt(nn))
    centre = p0 + ((u @ u) * np.cross(w, n) + (w @ w) * np.cross(n, u)) / (2 * nn)
    e1 = (p0 - centre) / np.linalg.norm(p0 - centre)
    e2 = u - (u @ e1) * e1
    return float(radius), e1, e2 / np.linalg.norm(e2)
