"""The gain box of ``[planner] gain_uncertainty``: its corner servos, decoupled runs, a search.

Eq. (4) is one servo per joint, so a joint's response depends on its own
gains only; the end effector's contour error and speed combine all three.
:func:`gain_box` lists every combination of per-joint corners (``4^3 =
64`` servos), :func:`joint_runs` runs a plan on many servos simulating each
distinct joint servo once, and :func:`search_box` looks between the corners
for worse points.  Planning with them: :mod:`mk3s_control.closedloop.robust`.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control import validation as v
from mk3s_control.closedloop.loop import ClosedLoopResult, evaluate, label_window, labels_near
from mk3s_control.exceptions import ParameterError
from mk3s_control.models.kinematics import Arm
from mk3s_control.params import RobotParams
from mk3s_control.slack import SIM_RTOL, within

if TYPE_CHECKING:
    from mk3s_control.params import CompensatorPoles
    from mk3s_control.planner import ObjectivePath
    from mk3s_control.trajectory import Trajectory

__all__ = [
    "BoxSearch",
    "box_corners",
    "box_servo",
    "check_box",
    "gain_box",
    "joint_runs",
    "search_box",
]


def check_box(g: float) -> float:
    """Validate a gain box's relative half width.

    Parameters
    ----------
    g : float
        Relative half width, in ``[0, 1)``.

    Returns
    -------
    float
        ``g``.

    Raises
    ------
    ParameterError
        If ``g`` is not a real number in ``[0, 1)``.
    """
    g = v.real_scalar("g", g)
    if not 0.0 <= g < 1.0:
        raise ParameterError(f"g must be in [0, 1), got {g!r}")
    return g


def box_servo(robot: RobotParams, factors: ArrayLike) -> RobotParams:
    """Return ``robot`` with each joint's gains scaled.

    Parameters
    ----------
    robot : RobotParams
        The nominal servo.
    factors : array_like, shape (3, 2)
        ``(Kp factor, Kv factor)`` per joint, positive.

    Returns
    -------
    RobotParams
        ``Kp_j = factors[j, 0] Kp_j``, ``Kv_j = factors[j, 1] Kv_j``.
    """
    f = v.finite_array("factors", factors, last_dim=2)
    if f.shape != (3, 2) or np.any(f <= 0):
        raise ParameterError(f"factors must be 3 positive (Kp, Kv) pairs, got shape {f.shape}")
    return _scaled(robot, f)


def _scaled(robot: RobotParams, f: np.ndarray) -> RobotParams:
    """``robot`` with gains scaled by checked factors ``f``, shape (3, 2)."""
    return robot.derive(
        position_gain=np.asarray(robot.position_gain) * f[:, 0],
        velocity_gain=np.asarray(robot.velocity_gain) * f[:, 1],
    )


def gain_box(robot: RobotParams, g: float) -> list:
    """Return the servos at the corners of the gain box, every joint combination.

    Parameters
    ----------
    robot : RobotParams
        The nominal servo (``[servo]``).
    g : float
        Relative half width of the box, in ``[0, 1)``.

    Returns
    -------
    list of RobotParams
        The ``4^3 = 64`` servos whose joint ``j`` has ``(Kp_j, Kv_j)`` at
        one of ``{1 - g, 1 + g}^2`` times the nominal; only the nominal
        itself for ``g = 0``.

    Notes
    -----
    Eq. (4): each joint is its own servo, so its corners are independent of
    the other joints'.

    Examples
    --------
    >>> from mk3s_control.params import RobotParams
    >>> len(gain_box(RobotParams(), 0.1))
    64
    """
    if not isinstance(robot, RobotParams):
        raise ParameterError(f"robot must be a RobotParams, got {type(robot).__name__}")
    return box_corners(robot, check_box(g))


def box_corners(robot: RobotParams, g: float) -> list:
    """Return the gain box's corner servos for a checked ``g`` (the planner's entry; no checks).

    Parameters
    ----------
    robot : RobotParams
        The nominal servo (validated).
    g : float
        Relative half width, in ``[0, 1)``: a validated ``[planner]
        gain_uncertainty``.

    Returns
    -------
    list of RobotParams
        As :func:`gain_box`, which checks its arguments and calls this.

    Notes
    -----
    Eq. (4), joint by joint.
    """
    if g == 0.0:
        return [robot]
    corners = list(itertools.product((1.0 - g, 1.0 + g), repeat=2))
    return [_scaled(robot, np.asarray(c)) for c in itertools.product(corners, repeat=3)]


def _joint_key(servo: RobotParams, j: int):
    return (
        servo.position_gain[j],
        servo.velocity_gain[j],
        servo.max_joint_accel[j],
        servo.input_delay[j],
    )


def joint_runs(
    trajectory: Trajectory,
    path: ObjectivePath,
    model: RobotParams,
    servos: Sequence[RobotParams],
    *,
    compensator: str,
    poles: CompensatorPoles,
    settle_time: float,
    engine: str = "fast",
) -> tuple[ClosedLoopResult, ...]:
    """Run a plan on each servo, simulating each distinct joint servo once.

    Parameters
    ----------
    trajectory : Trajectory
        The plan.
    path : ObjectivePath
        The objective path.
    model : RobotParams
        The servo model the compensator inverts.
    servos : sequence of RobotParams
        The servos to run (link lengths the model's).
    compensator : {"goto", "none", "inverse", "zpetc"}
        The compensator.
    poles : CompensatorPoles
        Its poles.
    settle_time : float
        Time simulated after the plan [s].
    engine : {"fast", "control"}, default "fast"
        Simulation engine.

    Returns
    -------
    tuple of ClosedLoopResult
        One per servo, equal to ``evaluate(..., real_robot=servo)``.

    Notes
    -----
    Eq. (4) is one servo per joint: joint ``j``'s response depends only on
    its own ``(Kp_j, Kv_j, a_j, d_j)`` (gains, limit, input delay) and
    taught data.  So ``m`` simulations
    (``m`` the most distinct values any joint takes) give every joint's
    response, and each servo's run is assembled from them: its end
    effector, speed and contour error (eq. 1, 2, constraint 7) are computed
    from the assembled joint angles.
    """
    servos = list(servos)
    if not servos:
        raise ParameterError("servos must not be empty")
    for s in servos:
        if not isinstance(s, RobotParams):
            raise ParameterError(f"servos must be RobotParams, got {type(s).__name__}")
    distinct = [list(dict.fromkeys(_joint_key(s, j) for s in servos)) for j in range(3)]
    m = max(len(d) for d in distinct)
    carriers = []
    for k in range(m):
        keys = [d[min(k, len(d) - 1)] for d in distinct]
        carriers.append(
            model.derive(
                position_gain=tuple(x[0] for x in keys),
                velocity_gain=tuple(x[1] for x in keys),
                max_joint_accel=tuple(x[2] for x in keys),
                input_delay=tuple(x[3] for x in keys),
            )
        )
    loops = [
        evaluate(
            trajectory,
            path,
            model,
            compensator=compensator,
            poles=poles,
            real_robot=c,
            settle_time=settle_time,
            engine=engine,
        )
        for c in carriers
    ]
    index = [{key: min(k, len(d) - 1) for k, key in enumerate(d)} for d in distinct]
    out = []
    arm = Arm.of(model)
    for s in servos:
        picks = [index[j][_joint_key(s, j)] for j in range(3)]
        if len(set(picks)) == 1:
            out.append(loops[picks[0]])
            continue
        window = label_window(s, trajectory.sample_time)
        out.append(_assemble(trajectory, path, arm, [loops[k] for k in picks], window))
    return tuple(out)


def _columns(arrays):
    return np.column_stack([a[:, j] for j, a in enumerate(arrays)])


def _assemble(trajectory, path, arm, loops, window) -> ClosedLoopResult:
    """Closed-loop run whose joint j is ``loops[j]``'s joint j."""
    base = loops[0]
    resp = base.response
    changes = {
        f.name: _columns([getattr(lp.response, f.name) for lp in loops])
        for f in dataclasses.fields(resp)
        if np.ndim(getattr(resp, f.name)) == 2
    }
    resp = dataclasses.replace(resp, **changes)
    x = arm.forward(resp.theta)
    return dataclasses.replace(
        base,
        response=resp,
        x=x,
        speed=arm.speed(resp.theta, resp.thetad),
        contour_error=path.polyline.distance(x),
        where=labels_near(trajectory, x, window),
        accel_max=np.array([lp.accel_max[j] for j, lp in enumerate(loops)]),
    )


@dataclass(frozen=True)
class BoxSearch:
    """The worst servos found on a grid of the gain box, against its corners.

    Attributes
    ----------
    g : float
        The box's relative half width.
    levels : int
        Grid points per gain and joint (``levels^2`` gain pairs per joint).
    corner_demand, worst_demand : ndarray, shape (3,)
        Largest ``|demand_j| / a_j`` per joint over the corners and over
        the whole grid.
    demand_factors : ndarray, shape (3, 2)
        ``(Kp, Kv)`` factors of each joint's worst demand.
    corner_error, worst_error : float
        Largest contour error over the 64 corner combinations and the
        largest the climb found over the grid's combinations [m].
    error_factors : ndarray, shape (3, 2)
        Gain factors of that worst contour error.
    servos : tuple of RobotParams
        The worst-demand and worst-error servos.
    """

    g: float
    levels: int
    corner_demand: np.ndarray
    worst_demand: np.ndarray
    demand_factors: np.ndarray
    corner_error: float
    worst_error: float
    error_factors: np.ndarray
    servos: tuple

    @property
    def interior_worse(self) -> bool:
        """Whether a point between the corners beat them (demand or error), past ``SIM_RTOL``."""
        return not (
            within(self.worst_demand, self.corner_demand, SIM_RTOL)
            and within(self.worst_error, self.corner_error, SIM_RTOL)
        )


def search_box(
    trajectory: Trajectory,
    path: ObjectivePath,
    model: RobotParams,
    g: float,
    *,
    compensator: str,
    poles: CompensatorPoles,
    settle_time: float,
    engine: str = "fast",
    levels: int = 5,
) -> BoxSearch:
    """Search the gain box between its corners for the worst demand and contour error.

    Parameters
    ----------
    trajectory : Trajectory
        The plan.
    path : ObjectivePath
        The objective path.
    model : RobotParams
        The nominal servo (the compensator's model).
    g : float
        Relative half width of the box, in ``[0, 1)``: a validated
        ``[planner] gain_uncertainty`` (not checked again).
    compensator : {"goto", "none", "inverse", "zpetc"}
        The compensator.
    poles : CompensatorPoles
        Its poles.
    settle_time : float
        Time simulated after the plan [s].
    engine : {"fast", "control"}, default "fast"
        Simulation engine.
    levels : int, default 5
        Grid points per gain in ``[1 - g, 1 + g]`` (at least 2: the corners).

    Returns
    -------
    BoxSearch

    Notes
    -----
    ``levels^2`` simulations of servos with the same gains on all joints
    give every joint's response at every grid pair (eq. 4 is decoupled).
    The demand is per joint, so its maximum over the grid is exact; the
    contour error (7) couples the joints, so from the worst corner
    combination each joint in turn moves to the grid pair that raises it
    most, until no move does (a local search over the ``levels^6``
    combinations).
    """
    if int(levels) != levels or levels < 2:
        raise ParameterError(f"levels must be an integer >= 2, got {levels!r}")
    levels = int(levels)
    grid = np.linspace(1.0 - g, 1.0 + g, levels)
    pairs = [(a, b) for a in grid for b in grid]
    corners = [i for i, (a, b) in enumerate(pairs) if a in grid[[0, -1]] and b in grid[[0, -1]]]
    loops = joint_runs(
        trajectory,
        path,
        model,
        [_scaled(model, np.asarray([p] * 3, dtype=float)) for p in pairs],
        compensator=compensator,
        poles=poles,
        settle_time=settle_time,
        engine=engine,
    )
    demand = np.array([lp.response.peak_demand.max(axis=0) / lp.accel_max for lp in loops])
    worst_demand_at = demand.argmax(axis=0)
    arm = Arm.of(model)
    theta = [lp.response.theta for lp in loops]

    def error(picks):
        return float(
            path.polyline.distance(arm.forward(_columns([theta[k] for k in picks]))).max()
        )

    corner_errors = {c: error(c) for c in itertools.product(corners, repeat=3)}
    worst_corner = max(corner_errors, key=corner_errors.__getitem__)
    corner_error = best_error = corner_errors[worst_corner]
    best = list(worst_corner)
    for _ in range(3):
        moved = False
        for j in range(3):
            for k in range(len(pairs)):
                trial = best.copy()
                trial[j] = k
                e = error(trial)
                if e > best_error * (1 + 1e-12):
                    best, best_error, moved = trial, e, True
        if not moved:
            break
    demand_factors = np.array([pairs[k] for k in worst_demand_at])
    error_factors = np.array([pairs[k] for k in best])
    return BoxSearch(
        g=g,
        levels=levels,
        corner_demand=demand[corners].max(axis=0),
        worst_demand=demand.max(axis=0),
        demand_factors=demand_factors,
        corner_error=corner_error,
        worst_error=best_error,
        error_factors=error_factors,
        servos=(
            _scaled(model, np.asarray(demand_factors, dtype=float)),
            _scaled(model, np.asarray(error_factors, dtype=float)),
        ),
    )
