"""The tables of a configuration file, one frozen dataclass each; field names are the TOML keys.

The defaults are the chapter's experiment (section 4.1), taken from the
numeric layer's own defaults (:class:`~mk3s_control.params.RobotParams`,
:class:`~mk3s_control.params.CompensatorPoles`,
:class:`~mk3s_control.planner.params.PlannerParams`) so they are stated once.
"""

from __future__ import annotations

from typing import Any

from mk3s_control.choices import (
    BUDGET_MODES,
    COMPENSATOR_KINDS,
    CORNER_CRITERIA,
    ELBOWS,
    ENGINES,
    HEADROOM_MODES,
    LINE_METHODS,
    METHODS,
    UNCERTAINTY_MODES,
)
from mk3s_control.config.schema import (
    AT_LEAST_ONE,
    NEGATIVE,
    NON_NEGATIVE,
    OPEN_UNIT,
    POSITIVE,
    UNIT_FROM_ZERO,
    ConfigError,
    describe,
    key,
    show,
    table,
    table_keys,
)
from mk3s_control.exceptions import ParameterError
from mk3s_control.params import CompensatorPoles, RobotParams
from mk3s_control.planner.params import PlannerParams

__all__ = [
    "CHAPTER_POINTS",
    "TABLES",
    "CompensatorConfig",
    "PathConfig",
    "PlannerConfig",
    "RealServoConfig",
    "RobotConfig",
    "ServoConfig",
    "SimulationConfig",
]

#: Default ``[simulation] max_samples``: bound on the samples of one run (planned motion +
#: settling), and on its via points: 2,000,000 samples at the default 1 ms are 33 min of
#: motion, 300 times the chapter's experiment, about 3 GB of memory (1500 bytes a sample,
#: ``closedloop.limits.BYTES_PER_SAMPLE``): within the 4 GB of the machine a 20,000-point
#: path must run on.  Such a path of 2 mm segments, its corners at ``v_t`` = 0.02 m/s,
#: moves for about 2000 s, 2,000,000 samples (the benchmark's 20,000 points of 0.1-9 mm
#: segments move for 1081 s: 1.08 million samples, 1.7 GB at the peak, 30-33 s in all; see
#: ``closedloop.limits.PLANNING_S_PER_POINT``).
DEFAULT_MAX_SAMPLES = 2_000_000

#: The chapter's objective path (section 4.1) [m].
CHAPTER_POINTS = ((0.35, 0.0, 0.10), (0.41, 0.10, 0.15), (0.28, -0.10, 0.30), (0.35, 0.0, 0.35))

_ROBOT = RobotParams()
_POLES = CompensatorPoles()
_PLANNER = PlannerParams()


@table("robot")
class RobotConfig:
    """``[robot]``: the arm's geometry and drives (eq. 1, section 2.3)."""

    link_lengths: tuple = key(
        _ROBOT.link_lengths,
        "per_joint",
        "m",
        "link lengths L1, L2, L3 of eq. (1)",
        bound=POSITIVE,
        assumption=True,
    )
    rated_rpm: tuple = key(
        _ROBOT.rated_rpm,
        "per_joint",
        "rev/min",
        "rated motor speed RPM_r per joint",
        bound=POSITIVE,
        assumption=True,
    )
    gear_ratio: tuple = key(
        _ROBOT.gear_ratio,
        "per_joint",
        "-",
        "gear reduction N_G per joint",
        bound=POSITIVE,
        assumption=True,
    )
    elbow: str = key("up", "choice", "", "inverse-kinematics branch", choices=ELBOWS)


_SERVO_DOCS = {
    "position_gain": ("1/s", "position-loop gain Kp per joint, eq. (4)"),
    "velocity_gain": ("1/s", "velocity-loop gain Kv per joint, eq. (4)"),
    "max_joint_accel": ("rad/s^2", "acceleration limit per joint, eq. (4) and constraint (5)"),
    "input_delay": (
        "samples",
        "pure input delay: the servo acts on the taught data this many samples late "
        "(0 in eq. 4); the compensators send the data this much early",
    ),
}


@table("servo")
class ServoConfig:
    """``[servo]``: the joint servos' model (eq. 4); the compensator and the planner use it."""

    position_gain: tuple = key(
        _ROBOT.position_gain, "per_joint", *_SERVO_DOCS["position_gain"], bound=POSITIVE
    )
    velocity_gain: tuple = key(
        _ROBOT.velocity_gain, "per_joint", *_SERVO_DOCS["velocity_gain"], bound=POSITIVE
    )
    max_joint_accel: tuple = key(
        _ROBOT.max_joint_accel, "per_joint", *_SERVO_DOCS["max_joint_accel"], bound=POSITIVE
    )
    input_delay: tuple = key(
        _ROBOT.input_delay,
        "per_joint",
        *_SERVO_DOCS["input_delay"],
        bound=NON_NEGATIVE,
        integer=True,
    )


@table("compensator")
class CompensatorConfig:
    """``[compensator]``: the feedforward compensator and the poles of eq. (16)."""

    kind: str = key(
        "inverse",
        "choice",
        "",
        "feedforward compensator (inverse: the servo model's inverse, averaged over each "
        "held sample; goto: eq. 16, which overshoots 10.6 %; zpetc: Tomizuka's ZPETC)",
        choices=COMPENSATOR_KINDS,
    )
    regulator_poles: tuple = key(
        (_POLES.mu1, _POLES.mu2),
        "pair",
        "rad/s",
        "regulator poles mu1, mu2 of eq. (16)",
        bound=NEGATIVE,
    )
    observer_pole: float = key(
        _POLES.gamma, "number", "rad/s", "observer pole gamma of eq. (16)", bound=NEGATIVE
    )

    def check(self) -> None:
        """Check that the regulator poles are real or a complex-conjugate pair."""
        k = table_keys(self)["regulator_poles"]
        mu1, mu2 = self.regulator_poles  # a "pair" key: two entries
        try:
            poles = CompensatorPoles(mu1, mu2, self.observer_pole)
        except ParameterError:  # the observer pole is checked already: the pair is wrong
            raise ConfigError(
                f"{k.path} must be {describe(k)}, got {show(self.regulator_poles)}"
            ) from None
        object.__setattr__(self, "regulator_poles", (poles.mu1, poles.mu2))


@table("path")
class PathConfig:
    """``[path]``: the objective path O(s), corner points, start first (section 4.1).

    ``points`` gives the corner points; ``file`` reads them from a toolpath
    instead (:func:`~mk3s_control.io.toolpath.load_toolpath`: G-code in
    its own units, G20 inches or G21 millimetres, or a ``.csv`` or ``.npy``
    of points in metres), placed by ``scale``, ``rotation_deg`` (extrinsic
    x-y-z about the origin) and ``offset``, and preprocessed (duplicates and
    short straight runs merged) unless ``preprocess = false``.  The
    placement applies to ``points`` too; ``rapids`` and ``preprocess`` to a
    file only.
    """

    points: tuple = key(CHAPTER_POINTS, "points", "m", "corner points of the objective path")
    file: str | None = key(
        None,
        "file",
        "",
        "toolpath file to read instead of points: G-code (.nc, .ngc, .gcode, .tap, .cnc, .g) "
        "or points in metres (.csv, .npy)",
    )
    scale: float = key(
        1.0, "number", "-", "scale factor on the path's coordinates", bound=POSITIVE
    )
    rotation_deg: tuple = key(
        (0.0, 0.0, 0.0),
        "vector",
        "deg",
        "rotation of the path about the fixed x, y, z axes, in that order, after scaling",
    )
    offset: tuple = key(
        (0.0, 0.0, 0.0), "vector", "m", "shift of the path after scaling and rotating"
    )
    rapids: bool = key(True, "flag", "", "keep a G-code file's rapid moves (G0) as path segments")
    preprocess: bool = key(
        True,
        "flag",
        "",
        "merge a file's duplicate points and short straight runs (within rho / 10); "
        "points are taken as given",
    )

    def check(self) -> None:
        """Check that ``file`` and ``points`` are not both given."""
        if self.file is not None and self.points != CHAPTER_POINTS:
            raise ConfigError("path.file and path.points are exclusive: give one of them")


@table("planner")
class PlannerConfig:
    """``[planner]``: the planner, its constraints (5)-(7) and the closed-loop refinements.

    ``accel_headroom``: ``"auto"`` plans each joint against the limit the
    servo chain allows (derated for the chain's overshoot and, with the joint
    speed, for the held taught data's ripple) and checks the plan by
    simulation (:mod:`mk3s_control.closedloop.headroom`); a number plans at
    ``max_joint_accel / headroom``.  ``speed_headroom = "auto"`` lowers the
    planned speeds until the simulated speed stays within ``v_r`` and
    ``v_t``.  ``error_budget`` reserves a share of ``rho`` for the servo's
    error (see :mod:`mk3s_control.closedloop.experiment`).  ``gain_uncertainty = g``
    makes the plan hold for every servo whose gains lie within ``[1 - g, 1 +
    g]`` times ``[servo]``'s, joint by joint (:mod:`mk3s_control.closedloop.robust`),
    with any ``accel_headroom``: a number (or ``"none"``) is where the limits
    start, and the box's closed-loop check lowers them where a servo of the
    box would saturate.
    """

    method: str = key("proposed", "choice", "", "trajectory planner", choices=METHODS)
    accel_headroom: float | str = key(
        "auto",
        "number",
        "-",
        "acceleration limits divided by this factor when planning (auto: the servo chain's)",
        bound=AT_LEAST_ONE,
        choices=HEADROOM_MODES,
    )
    speed_headroom: str = key(
        "auto",
        "choice",
        "",
        "lower the planned speeds until the simulated speed stays within v_r and v_t",
        choices=HEADROOM_MODES,
    )
    error_budget: float | str = key(
        "none",
        "number",
        "-",
        "share of rho reserved for the servo's tracking error",
        bound=OPEN_UNIT,
        choices=BUDGET_MODES,
    )
    gain_uncertainty: float | str = key(
        "none",
        "number",
        "-",
        "relative servo gain uncertainty g: the plan must hold for every Kp, Kv "
        "within [1-g, 1+g] times [servo]'s, joint by joint",
        bound=UNIT_FROM_ZERO,
        choices=UNCERTAINTY_MODES,
        assumption=True,
    )
    rated_speed: float = key(
        _PLANNER.rated_speed, "number", "m/s", "rated speed v_r, constraint (6)", bound=POSITIVE
    )
    corner_speed: float | str = key(
        _PLANNER.corner_speed,
        "number",
        "m/s",
        'corner speed v_t^max, constraint (6) ("auto": the largest within (5); a '
        'configuration that reads [path] file and leaves this out gets "auto")',
        bound=POSITIVE,
        choices=("auto",),
    )
    tolerance: float = key(
        _PLANNER.tolerance, "number", "m", "tolerance rho, constraint (7)", bound=POSITIVE
    )
    sample_time: float = key(
        _PLANNER.sample_time,
        "number",
        "s",
        "sample time t_s, eq. (9)",
        bound=POSITIVE,
        assumption=True,
    )
    conventional_speed: float = key(
        _PLANNER.conventional_speed,
        "number",
        "m/s",
        "uniform speed of the conventional planner",
        bound=POSITIVE,
    )
    via_spacing: float = key(
        _PLANNER.via_spacing,
        "number",
        "m",
        "distance between via points on the lines (section 3.3.1)",
        bound=POSITIVE,
        assumption=True,
    )
    corner_criterion: str = key(
        _PLANNER.corner_criterion,
        "choice",
        "",
        'rounded corners keep the path within rho ("path", the chapter\'s tube) or also '
        'every vertex ("vertex": smaller arcs); sharp corners are stop points in both',
        choices=CORNER_CRITERIA,
    )
    line_method: str = key(
        _PLANNER.line_method,
        "choice",
        "",
        "lines by section 3.3's via points (\"via\"), or the whole path's speed in one "
        'time-optimal pass ("topp", linear in the points); "auto": "via" up to 100 points',
        choices=LINE_METHODS,
    )

    def check(self) -> None:
        """Check constraint (6)'s ordering: the corner speed does not exceed the rated speed."""
        v_t = self.corner_speed
        if not isinstance(v_t, str) and v_t > self.rated_speed:
            raise ConfigError(
                f"planner.corner_speed must not exceed planner.rated_speed = "
                f"{self.rated_speed!r} m/s, got {self.corner_speed!r}"
            )


@table("real_servo")
class RealServoConfig:
    """``[real_servo]``: the servos that actually run (model error); a key left out is [servo]'s.

    The compensator and the planner keep the model; from Python, ``None`` is
    a key left out.
    """

    position_gain: tuple | None = key(
        None,
        "per_joint",
        *_SERVO_DOCS["position_gain"],
        bound=POSITIVE,
        fallback="servo.position_gain",
    )
    velocity_gain: tuple | None = key(
        None,
        "per_joint",
        *_SERVO_DOCS["velocity_gain"],
        bound=POSITIVE,
        fallback="servo.velocity_gain",
    )
    max_joint_accel: tuple | None = key(
        None,
        "per_joint",
        *_SERVO_DOCS["max_joint_accel"],
        bound=POSITIVE,
        fallback="servo.max_joint_accel",
    )
    input_delay: tuple | None = key(
        None,
        "per_joint",
        *_SERVO_DOCS["input_delay"],
        bound=NON_NEGATIVE,
        integer=True,
        fallback="servo.input_delay",
    )
    actuator_lag: tuple = key(
        (0.0, 0.0, 0.0),
        "per_joint",
        "s",
        "time constant of a first-order lag on the saturated demand (the amplifier's; "
        "not in eq. 4)",
        bound=NON_NEGATIVE,
    )
    coulomb_friction: tuple = key(
        (0.0, 0.0, 0.0),
        "per_joint",
        "rad/s^2",
        "Coulomb friction as a deceleration, after the amplifier's limit (not in eq. 4)",
        bound=NON_NEGATIVE,
    )
    viscous_friction: tuple = key(
        (0.0, 0.0, 0.0),
        "per_joint",
        "1/s",
        "viscous friction as a deceleration per joint speed (not in eq. 4)",
        bound=NON_NEGATIVE,
    )
    quantization: tuple = key(
        (0.0, 0.0, 0.0),
        "per_joint",
        "rad",
        "encoder step of the measured angle (0: not quantized); the servo's loop uses the "
        "true angle",
        bound=NON_NEGATIVE,
    )
    noise_std: tuple = key(
        (0.0, 0.0, 0.0),
        "per_joint",
        "rad",
        "standard deviation of white noise on the measured angle",
        bound=NON_NEGATIVE,
    )
    noise_seed: int = key(
        0,
        "number",
        "-",
        "seed of the measurement noise",
        bound=NON_NEGATIVE,
        integer=True,
    )


@table("simulation")
class SimulationConfig:
    """``[simulation]``: the closed-loop simulation of the saturating servos."""

    settle_time: float = key(
        0.5, "number", "s", "time simulated after the plan ends", bound=NON_NEGATIVE
    )
    engine: str = key(
        "fast",
        "choice",
        "",
        "simulation engine (fast: exact steps; control: the python-control reference)",
        choices=ENGINES,
    )
    max_samples: float = key(
        float(DEFAULT_MAX_SAMPLES),
        "number",
        "-",
        "limit on a run's samples (motion and settling) and via points, checked before it "
        "starts (mk3s_control.closedloop.limits)",
        bound=AT_LEAST_ONE,
    )


_TABLE_CLASSES: tuple[Any, ...] = (  # Any: table() sets TABLE and KEYS on each class
    RobotConfig,
    ServoConfig,
    CompensatorConfig,
    PathConfig,
    PlannerConfig,
    RealServoConfig,
    SimulationConfig,
)

#: The tables in file order: TOML name -> class.
TABLES: dict[str, Any] = {cls.TABLE: cls for cls in _TABLE_CLASSES}
