"""Closed loop: planned trajectory -> compensator -> saturating servos -> end effector.

This is the ``compensate -> simulate`` part of the pipeline
``path -> plan -> compensate -> simulate -> metrics -> report``:
:func:`taught_data` turns a planned joint trajectory into the data sent to
the servo controller, :func:`evaluate` runs it through the servos of
eq. (4) and measures the end-effector's distance from the objective path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.choices import COMPENSATOR_KINDS, ENGINES
from mk3s_control.closedloop.simulate import ServoResponse, run_servos
from mk3s_control.exceptions import ParameterError
from mk3s_control.models.compensator import compensate_plan
from mk3s_control.models.kinematics import Arm
from mk3s_control.models.real_servo import ServoEffects, run_real_servos
from mk3s_control.params import CompensatorPoles, RobotParams, servo_decay_rate
from mk3s_control.slack import SIM_RTOL, beyond

if TYPE_CHECKING:
    import control

    from mk3s_control.io.runlog import RunLog
    from mk3s_control.planner.path import ObjectivePath
    from mk3s_control.trajectory import Trajectory

__all__ = [
    "COMPENSATORS",
    "ClosedLoopResult",
    "arc_error_estimate",
    "label_window",
    "labels_near",
    "nearest_labels",
    "plan_taught_data",
    "taught_data",
    "evaluate",
]

#: Compensator kinds understood by :func:`taught_data`.
COMPENSATORS = COMPENSATOR_KINDS

#: Label of the samples appended after the plan, while the servos settle.
SETTLE_LABEL = "settle"


def nearest_labels(trajectory: Trajectory, x: ArrayLike, window: int | None = None) -> np.ndarray:
    """Label of the planned point nearest to each end-effector position.

    Parameters
    ----------
    trajectory : Trajectory
        The plan (positions ``trajectory.x`` and ``labels``).
    x : array_like, shape (n, 3)
        End-effector positions [m], one per sample from the plan's start
        (a response's: sample ``i`` at ``trajectory.t[0] + i dt``).
    window : int, optional
        Only planned samples within ``window`` samples of the position's
        own (sample ``i``, the plan's last while the servos settle) are
        candidates (:func:`label_window`).  None: every planned sample.

    Returns
    -------
    ndarray of str, shape (n,)
        ``trajectory.labels`` at the planned sample closest to each point.

    Raises
    ------
    ParameterError
        If ``x`` is not finite with shape (n, 3), or ``window`` is not a
        non-negative integer.
    """
    xs = v.finite_array("x", x, last_dim=3)
    if window is not None:
        window = v.delay_vector("window", window, 1)[0]
    return labels_near(trajectory, xs, window)


def label_window(servo: RobotParams, dt: float, effects: ServoEffects | None = None) -> int:
    """Return the samples by which a servo's end effector can trail its plan (the label window).

    Parameters
    ----------
    servo : RobotParams
        The servo that runs (eq. 4: gains, input delay).
    dt : float
        Sample time [s].
    effects : ServoEffects, optional
        Its effects beyond eq. (4); the actuator lag is added.

    Returns
    -------
    int
        ``ceil(LABEL_WINDOW_TIME_CONSTANTS tau / dt + d + 3 lag / dt)``
        [samples], with ``tau`` the slowest time constant of eq. (4)'s
        ``s^2 + Kv s + Kv Kp`` over the joints [s], ``d`` the largest
        input delay [samples] and ``lag`` the largest actuator lag [s]
        (1334 for the chapter's servo at 1 ms: ``tau`` = 2 / 15 s).

    Notes
    -----
    The robot's position is the plan filtered by the servo chain: what it
    did more than ``10 tau`` ago weighs ``e^-10`` (4.5e-5) of what it does
    now, so the planned point nearest to the robot lies within the window
    of the robot's own sample; a planned point outside it that is nearer
    is another visit of the same place (a crossing, a return), not the
    piece the robot is on.  Eq. (4).
    """
    rate = min(
        servo_decay_rate(kp, kv)
        for kp, kv in zip(servo.position_gain, servo.velocity_gain, strict=True)
    )
    steps = LABEL_WINDOW_TIME_CONSTANTS / rate / dt
    steps += max(servo.input_delay)
    if effects is not None:
        steps += 3.0 * max(effects.actuator_lag) / dt
    return int(math.ceil(steps))


#: Time constants of the slowest servo mode the label search looks back and ahead
#: (:func:`label_window`).
LABEL_WINDOW_TIME_CONSTANTS = 10.0
#: Nearest planned samples examined for one in the window before searching the window itself.
_LABEL_CANDIDATES = 8
#: Window candidates measured at once by the windowed search (bounds its arrays).
_WINDOW_POINTS = 1 << 20


def labels_near(trajectory: Trajectory, x: np.ndarray, window: int | None = None) -> np.ndarray:
    """Label of the planned point nearest to each computed position (no checks).

    Parameters
    ----------
    trajectory : Trajectory
        The plan (validated).
    x : ndarray, shape (n, 3)
        End-effector positions [m] the toolbox computed (a response's, one
        per sample from the plan's start).
    window : int, optional
        As :func:`nearest_labels`.

    Returns
    -------
    ndarray of str, shape (n,)
        As :func:`nearest_labels`, which checks ``x`` and ``window`` and
        calls this.

    Notes
    -----
    A k-d tree over the planned points; a point whose nearest planned
    sample lies outside its window takes the nearest of its
    ``_LABEL_CANDIDATES`` nearest that lies inside (the window's nearest:
    every nearer one is among them), and failing that the window is
    measured point by point.
    """
    from scipy.spatial import cKDTree

    tree = cKDTree(trajectory.x)
    n = len(trajectory.x)
    # the robot runs close to its plan: a bounded search (ten sample spacings) prunes most of
    # the tree; the few points it leaves without a neighbour are searched again unbounded
    steps = np.diff(trajectory.x, axis=0)
    bound = 10.0 * float(np.sqrt(np.max(np.einsum("ij,ij->i", steps, steps), initial=0.0)))
    dist, idx = tree.query(x, distance_upper_bound=bound if bound > 0 else np.inf)
    far = np.flatnonzero(np.isinf(dist))
    if far.size:
        idx[far] = tree.query(x[far])[1]
    if window is not None and n > 1:
        own = np.minimum(np.arange(x.shape[0]), n - 1)
        out = np.flatnonzero(np.abs(idx - own) > window)
        if out.size:
            idx[out] = _in_window(tree, trajectory.x, x[out], own[out], window)
    return trajectory.labels[idx]


def _in_window(tree, planned, x, own, window):
    """Index of the planned point nearest to each ``x[i]`` within ``window`` of ``own[i]``."""
    k = min(_LABEL_CANDIDATES, planned.shape[0])
    _, cand = tree.query(x, k=k)
    cand = cand.reshape(x.shape[0], k)
    inside = np.abs(cand - own[:, None]) <= window
    pick = cand[np.arange(x.shape[0]), inside.argmax(axis=1)]
    todo = np.flatnonzero(~inside.any(axis=1))
    span = np.arange(-window, window + 1)
    chunk = max(1, _WINDOW_POINTS // span.size)
    for lo in range(0, todo.size, chunk):
        rows = todo[lo : lo + chunk]
        j = np.clip(own[rows, None] + span, 0, planned.shape[0] - 1)
        d = planned[j] - x[rows, None, :]
        pick[rows] = j[np.arange(rows.size), np.einsum("ijk,ijk->ij", d, d).argmin(axis=1)]
    return pick


def taught_data(
    q: ArrayLike,
    dt: float,
    robot: RobotParams | None = None,
    *,
    kind: str = "goto",
    poles: CompensatorPoles | None = None,
    qd: ArrayLike | None = None,
    qdd: ArrayLike | None = None,
) -> np.ndarray:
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
        (:func:`~mk3s_control.models.compensator.interval_inverse_compensate`);
        ``"zpetc"``: Tomizuka's zero phase error tracking controller for the
        ZOH servo (:func:`~mk3s_control.models.compensator.zpetc_compensate`).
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
        Taught data ``u`` [rad], as sent: with ``robot.input_delay = d``
        joint ``j``'s data are sent ``d_j`` samples early,
        ``u_sent[k] = u[k + d_j]``, the last sample held at the end.

    Raises
    ------
    ParameterError
        For an unknown ``kind`` or invalid arguments.

    Notes
    -----
    Section 3.4 and eq. (16).  A servo that acts on its input ``d_j``
    samples late (``[servo] input_delay``, not in eq. 4) then acts on
    ``u[k]`` at sample ``k``, as eq. (4) without delay does.
    """
    robot = RobotParams() if robot is None else robot
    if not isinstance(robot, RobotParams):
        raise ParameterError(f"robot must be a RobotParams, got {type(robot).__name__}")
    u = _compensated(q, dt, robot, kind, poles, qd)
    return _early(u, robot.input_delay)


def _early(u: np.ndarray, delay: Sequence[int]) -> np.ndarray:
    """``u[min(k + d_j, n - 1), j]``: each column sent ``d_j`` samples early, the end held."""
    if not any(delay):
        return u
    idx = np.arange(u.shape[0])
    last = u.shape[0] - 1
    return np.column_stack([u[np.minimum(idx + d, last), j] for j, d in enumerate(delay)])


def plan_taught_data(
    trajectory: Trajectory, robot: RobotParams, kind: str, poles: CompensatorPoles
) -> np.ndarray:
    """Taught data for a validated plan and servo model, as sent (no checks).

    Parameters
    ----------
    trajectory : Trajectory
        The plan (validated).
    robot : RobotParams
        The servo model (validated): gains and input delay.
    kind : {"goto", "none", "inverse", "zpetc"}
        A validated ``[compensator] kind``.
    poles : CompensatorPoles
        Goto's poles (validated).

    Returns
    -------
    ndarray, shape (n, 3)
        As :func:`taught_data`, which checks raw arguments and computes the
        same (section 3.4, eq. 16).
    """
    q, qd, dt = trajectory.q, trajectory.qd, trajectory.sample_time
    return _early(compensate_plan(q, qd, dt, robot, kind, poles), robot.input_delay)


def _compensator_args(kind, poles) -> CompensatorPoles:
    """Check a compensator kind and its poles (default: the chapter's)."""
    poles = CompensatorPoles() if poles is None else poles
    if kind not in COMPENSATORS:
        raise ParameterError(f"kind must be one of {COMPENSATORS}, got {kind!r}")
    if not isinstance(poles, CompensatorPoles):
        raise ParameterError(f"poles must be a CompensatorPoles, got {type(poles).__name__}")
    return poles


def _compensated(q, dt, robot, kind, poles, qd):
    """Return the compensator's output for raw arguments, not yet shifted for the delay."""
    poles = _compensator_args(kind, poles)
    q = v.finite_array("q", q)
    if q.ndim != 2 or q.shape[1] != 3 or q.shape[0] < 2:
        raise ParameterError(f"q must have shape (n, 3) with n >= 2, got {q.shape}")
    dt = v.sample_time("dt", dt)
    if kind == "inverse":
        if qd is None:
            raise ParameterError('kind="inverse" needs the plan\'s qd and qdd')
        qd = v.finite_array("qd", qd)
        if qd.shape != q.shape:
            raise ParameterError(f"q and qd must have one shape, got {q.shape} and {qd.shape}")
    return compensate_plan(q, qd, dt, robot, kind, poles)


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
        position, among the planned samples within :func:`label_window` of
        its own): the piece the robot is actually on, which lags the plan,
        and not another visit of the same place (a stroke that crosses an
        earlier corner's arc is on its line).
    q : ndarray, shape (n, 3)
        Planned joint trajectory [rad], held at its end while settling.
    u : ndarray, shape (n, 3)
        Taught data as sent [rad] (sent early by the model's input delay,
        :func:`taught_data`).
    response : ServoResponse
        Joint response of the (real) servos: the true angles.
    x : ndarray, shape (n, 3)
        End-effector position [m].
    speed : ndarray, shape (n,)
        End-effector speed [m/s].
    contour_error : ndarray, shape (n,)
        Shortest distance from the objective path [m].
    accel_max : ndarray, shape (3,)
        The real servos' acceleration limits [rad/s^2].
    measured : ndarray, shape (n, 3), optional
        The measured joint angles [rad] (an encoder's quantization and
        noise on top of ``response.theta``); None: the true angles.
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
    measured: np.ndarray | None = None

    @property
    def sample_time(self) -> float:
        """Sampling interval [s]."""
        return float(self.t[1] - self.t[0])

    @property
    def measured_theta(self) -> np.ndarray:
        """The joint angles a log records [rad], shape (n, 3): ``measured``, else the true ones."""
        return self.response.theta if self.measured is None else self.measured

    def run_log(self) -> RunLog:
        """Return the run as a run log: the taught data sent and the angles measured.

        Returns
        -------
        RunLog
            ``t``, ``u`` (as sent) and :attr:`measured_theta`
            (:class:`~mk3s_control.io.runlog.RunLog`, the format
            :func:`~mk3s_control.realarm.identify.identify_servos` reads).

        Raises
        ------
        RunLogError
            If the run is too short or holds no motion for a log.

        Notes
        -----
        The ``u_j`` and ``theta_j`` of Fig. 1 (section 2.1).
        """
        from mk3s_control.io.runlog import RunLog

        return RunLog(self.t, self.u, self.measured_theta)

    def __repr__(self) -> str:
        from mk3s_control.display import short_repr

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

    def to_timeresponse(self) -> control.TimeResponseData:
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
    trajectory: Trajectory,
    path: ObjectivePath,
    robot: RobotParams | None = None,
    *,
    compensator: str = "goto",
    poles: CompensatorPoles | None = None,
    real_robot: RobotParams | None = None,
    settle_time: float = 0.5,
    engine: str = "fast",
    effects: ServoEffects | None = None,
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
        Simulation engine (:func:`~mk3s_control.closedloop.simulate.simulate_servos`).
    effects : ServoEffects, optional, keyword-only
        Effects of the real servos that eq. (4) lacks (actuator lag,
        friction, encoder quantization and noise,
        :class:`~mk3s_control.models.real_servo.ServoEffects`); when given, the
        servos are simulated by
        :func:`~mk3s_control.models.real_servo.simulate_real_servos` (``engine``
        does not apply), the contour error and speeds come from the true
        angles and ``measured`` holds the encoder's.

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

    Input delays: the data are sent ``d = robot.input_delay`` samples
    early (:func:`taught_data`), and the real servo acts on them
    ``d_real = real_robot.input_delay`` samples late: on ``u[k + d - d_real]``
    of the compensator's output ``u`` (the data sent before the log starts
    are ``u``'s first samples; before the plan, ``u[i < 0] = q[0]``, the
    position the arm rests at; the end held).  With ``d_real = d`` the
    servo runs exactly as eq. (4) without delay.
    """
    from mk3s_control.planner.path import ObjectivePath
    from mk3s_control.trajectory import Trajectory

    robot = RobotParams() if robot is None else robot
    real = robot if real_robot is None else real_robot
    if not isinstance(trajectory, Trajectory):
        raise ParameterError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
    if not isinstance(path, ObjectivePath):
        raise ParameterError(f"path must be an ObjectivePath, got {type(path).__name__}")
    if not isinstance(real, RobotParams):
        raise ParameterError(f"real_robot must be a RobotParams, got {type(real).__name__}")
    if real.link_lengths != robot.link_lengths:
        raise ParameterError("real_robot.link_lengths must equal robot.link_lengths")
    if effects is not None and not isinstance(effects, ServoEffects):
        raise ParameterError(f"effects must be a ServoEffects, got {type(effects).__name__}")
    settle_time = float(settle_time)
    if not np.isfinite(settle_time) or settle_time < 0:
        raise ParameterError(f"settle_time must be finite and >= 0 s, got {settle_time!r}")
    poles = _compensator_args(compensator, poles)
    if engine not in ENGINES:
        raise ParameterError(f"engine must be one of {ENGINES}, got {engine!r}")

    dt = trajectory.sample_time
    n_plan = len(trajectory)
    n_extra = int(round(settle_time / dt))
    q = np.vstack([trajectory.q, np.repeat(trajectory.q[-1:], n_extra, axis=0)])
    rest = np.zeros((n_extra, 3))
    labels = np.concatenate([trajectory.labels, np.full(n_extra, SETTLE_LABEL)])
    qd = np.vstack([trajectory.qd, rest])
    raw = compensate_plan(q, qd, dt, robot, compensator, poles)
    # the servo acts on raw[k + d - d_real]: ahead by the excess of the model's delay,
    # behind by the real one's excess, the arm's rest position q[0] before the plan
    excess = np.asarray(real.input_delay) - np.asarray(robot.input_delay)
    drive = _early(raw, np.maximum(-excess, 0))
    lag = tuple(int(x) for x in np.maximum(excess, 0))
    x0 = np.column_stack([trajectory.q[0], trajectory.qd[0]])
    measured = None
    if effects is None:
        resp = run_servos(
            drive, dt, real, x0, engine=engine, input_delay=lag, prior_input=trajectory.q[0]
        )
    else:
        resp, measured = _real_response(drive, dt, real, x0, effects, lag, trajectory.q[0])
    arm = Arm.of(robot)
    x = arm.forward(resp.theta)
    speed = arm.speed(resp.theta, resp.thetad)
    return ClosedLoopResult(
        t=trajectory.t[0] + np.arange(n_plan + n_extra) * dt,
        planned_samples=n_plan,
        labels=labels,
        where=labels_near(trajectory, x, label_window(real, dt, effects)),
        q=q,
        u=_early(raw, robot.input_delay),
        response=resp,
        x=x,
        speed=speed,
        contour_error=path.polyline.distance(x),
        accel_max=np.asarray(real.max_joint_accel, float),
        measured=measured,
    )


def _real_response(drive, dt, real, x0, effects, lag, prior):
    """Run the real servos (:func:`run_real_servos`): a ServoResponse and the encoder."""
    run = run_real_servos(drive, dt, real, effects, x0, input_delay=lag, prior_input=prior)
    amax = np.asarray(real.max_joint_accel, float)
    # the peak over each sample is taken at its two ends: the interior extremum of
    # simulate.interval_peak_demand is eq. (4)'s, which lag and friction change
    peak = np.maximum(np.abs(run.demand), np.abs(run.demand_end))
    resp = ServoResponse(
        t=run.t,
        theta=run.theta,
        thetad=run.thetad,
        thetadd=np.clip(run.demand, -amax, amax),
        demand=run.demand,
        demand_end=run.demand_end,
        peak_demand=peak,
        saturated=beyond(peak, amax, SIM_RTOL),
    )
    return resp, run.measured


def arc_error_estimate(
    trajectory: Trajectory,
    robot: RobotParams | None = None,
    *,
    compensator: str = "goto",
    poles: CompensatorPoles | None = None,
    real_robot: RobotParams | None = None,
) -> float:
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
    from mk3s_control.models.compensator import tracking_tf
    from mk3s_control.models.servo import servo_tf
    from mk3s_control.trajectory import Trajectory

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
    arm = Arm.of(robot)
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
