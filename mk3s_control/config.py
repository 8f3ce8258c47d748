"""Run configuration in TOML: robot, servo, compensator, path, planner, simulation.

:func:`default_config` is the chapter's experiment (section 4.1);
:func:`config_to_toml` prints it with units; :func:`load_config` reads a
user's file, rejecting unknown keys and wrong types with a one-line
message that names the key.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .choices import COMPENSATOR_KINDS, ELBOWS, ENGINES, HEADROOM_MODES, METHODS
from .exceptions import Mk3sError, ParameterError
from .params import CompensatorPoles, RobotParams

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "Config",
    "ConfigError",
    "default_config",
    "load_config",
    "config_from_dict",
    "config_to_toml",
]

#: The chapter's objective path (section 4.1) [m].
CHAPTER_POINTS = ((0.35, 0.0, 0.10), (0.41, 0.10, 0.15), (0.28, -0.10, 0.30), (0.35, 0.0, 0.35))



class ConfigError(ParameterError):
    """A configuration file or value is invalid (the message names the key)."""


def _planner_params_cls():
    from .planner.params import PlannerParams

    return PlannerParams


@dataclass(frozen=True)
class Config:
    """A complete run configuration.

    Attributes
    ----------
    robot : RobotParams
        Arm geometry, servo gains and limits (``[robot]`` and ``[servo]``).
    elbow : {"up", "down"}
        Inverse-kinematics branch (``[robot] elbow``).
    compensator : {"goto", "none", "inverse", "zpetc"}
        ``[compensator] kind``.
    poles : CompensatorPoles
        ``[compensator] regulator_poles`` and ``observer_pole`` [rad/s].
    points : tuple of (x, y, z)
        ``[path] points`` [m].
    method : {"proposed", "conventional"}
        ``[planner] method``.
    planner : PlannerParams
        The rest of ``[planner]``.
    accel_headroom : "auto", "none" or float
        ``[planner] accel_headroom``: the proposed planner plans at
        ``max_joint_accel / headroom`` (see :mod:`mk3s_control.experiment`).
    speed_headroom : "auto" or "none"
        ``[planner] speed_headroom``: "auto" lowers the planned speeds until
        the simulated nominal end-effector speed stays within ``v_r`` and
        ``v_t`` (see :mod:`mk3s_control.experiment`).
    error_budget : "none", "auto" or float
        ``[planner] error_budget``: share of ``rho`` reserved for the servo's
        tracking error; the proposed planner plans at ``rho (1 - share)``
        (see :func:`mk3s_control.experiment.plan_experiment`).
    real_robot : RobotParams or None
        ``[real_servo]``: gains and limits of the servos that actually run,
        for model-error studies (the compensator keeps ``robot``'s model);
        ``None`` means the real servos are the model.
    settle_time : float
        ``[simulation] settle_time`` [s], simulated after the plan ends.
    engine : {"fast", "control"}
        ``[simulation] engine``.
    """

    robot: RobotParams = field(default_factory=RobotParams)
    elbow: str = "up"
    compensator: str = "goto"
    poles: CompensatorPoles = field(default_factory=CompensatorPoles)
    points: tuple = CHAPTER_POINTS
    method: str = "proposed"
    planner: object = None
    accel_headroom: object = "auto"
    speed_headroom: str = "auto"
    error_budget: object = "none"
    real_robot: RobotParams | None = None
    settle_time: float = 0.5
    engine: str = "fast"

    def __post_init__(self):
        if self.planner is None:
            object.__setattr__(self, "planner", _planner_params_cls()())

    def replace(self, **changes) -> Config:
        """Return a copy with some fields changed."""
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        data.update(changes)
        return Config(**data)


def default_config() -> Config:
    """Return the chapter's experiment (section 4.1) as a :class:`Config`.

    Returns
    -------
    Config
        Link lengths (0.10, 0.25, 0.25) m and sample time 1 ms are the
        project's assumptions (the chapter gives neither).
    """
    return Config()


# --------------------------------------------------------------------------- schema

_ROBOT_KEYS = ("link_lengths", "rated_rpm", "gear_ratio")
_SERVO_KEYS = ("position_gain", "velocity_gain", "max_joint_accel")
_PLANNER_KEYS = (
    "rated_speed",
    "corner_speed",
    "tolerance",
    "sample_time",
    "conventional_speed",
    "via_spacing",
)
_SCHEMA = {
    "robot": {"link_lengths": "vec3", "rated_rpm": "vec3", "gear_ratio": "vec3", "elbow": "str"},
    "servo": {k: "vec3" for k in _SERVO_KEYS},
    "compensator": {"kind": "str", "regulator_poles": "vec2", "observer_pole": "num"},
    "path": {"points": "points"},
    "planner": {
        "method": "str",
        "accel_headroom": "headroom",
        "speed_headroom": "str",
        "error_budget": "budget",
        **{k: "num" for k in _PLANNER_KEYS},
        "corner_speed": "num_or_auto",
    },
    "real_servo": {k: "vec3" for k in _SERVO_KEYS},
    "simulation": {"settle_time": "num", "engine": "str"},
}


def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _check_type(key: str, value, kind: str):
    if kind == "num":
        if not _is_num(value):
            raise ConfigError(f"{key} must be a number, got {value!r}")
        return float(value)
    if kind == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be a string, got {value!r}")
        return value
    if kind == "vec3":
        if _is_num(value):
            return (float(value),) * 3
        if not (isinstance(value, list) and len(value) == 3 and all(map(_is_num, value))):
            raise ConfigError(f"{key} must be a number or a list of 3 numbers, got {value!r}")
        return tuple(float(x) for x in value)
    if kind == "vec2":
        if not (isinstance(value, list) and len(value) == 2 and all(map(_is_num, value))):
            raise ConfigError(f"{key} must be a list of 2 numbers, got {value!r}")
        return tuple(float(x) for x in value)
    if kind == "num_or_auto":
        if value == "auto":
            return value
        if not _is_num(value):
            raise ConfigError(f'{key} must be a number or "auto", got {value!r}')
        return float(value)
    if kind == "budget":
        if value in ("auto", "none"):
            return value
        if not _is_num(value) or not (0.0 < value < 1.0):
            raise ConfigError(
                f'{key} must be "none", "auto" or a share of the tolerance in (0, 1) that '
                f"leaves room for the path, got {value!r}"
            )
        return float(value)
    if kind == "headroom":
        if value in ("auto", "none"):
            return value
        if not _is_num(value) or not (math.isfinite(value) and value >= 1):
            raise ConfigError(f'{key} must be "auto", "none" or a number >= 1, got {value!r}')
        return float(value)
    if kind == "points":
        ok = isinstance(value, list) and len(value) >= 2
        ok = ok and all(
            isinstance(p, list) and len(p) == 3 and all(map(_is_num, p)) for p in value
        )
        if not ok:
            raise ConfigError(
                f"{key} must be a list of at least 2 [x, y, z] points, got {value!r}"
            )
        return tuple(tuple(float(x) for x in p) for p in value)
    raise AssertionError(kind)  # pragma: no cover


def _choice(key, value, options):
    if value not in options:
        raise ConfigError(f"{key} must be one of {options}, got {value!r}")
    return value


def config_from_dict(data: dict, base: Config | None = None) -> Config:
    """Build a :class:`Config` from parsed TOML, on top of ``base`` (default the chapter's).

    Parameters
    ----------
    data : dict
        Tables and keys as in :func:`config_to_toml`; missing keys keep
        ``base``'s value.
    base : Config, optional
        Values for the keys ``data`` leaves out.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        For an unknown table or key, a wrong type or an invalid value; the
        message names the key as ``table.key``.
    """
    base = default_config() if base is None else base
    if not isinstance(data, dict):
        raise ConfigError(f"configuration must be a table, got {type(data).__name__}")
    clean: dict[str, dict] = {}
    for table, body in data.items():
        if table not in _SCHEMA:
            raise ConfigError(f"unknown table [{table}] (known: {', '.join(_SCHEMA)})")
        if not isinstance(body, dict):
            raise ConfigError(f"{table} must be a table, got {body!r}")
        clean[table] = {}
        for key, value in body.items():
            if key not in _SCHEMA[table]:
                known = ", ".join(_SCHEMA[table])
                raise ConfigError(f"unknown key {table}.{key} (known in [{table}]: {known})")
            clean[table][key] = _check_type(f"{table}.{key}", value, _SCHEMA[table][key])

    def get(table, key, default):
        return clean.get(table, {}).get(key, default)

    robot_kw = {k: get("robot", k, getattr(base.robot, k)) for k in _ROBOT_KEYS}
    robot_kw.update({k: get("servo", k, getattr(base.robot, k)) for k in _SERVO_KEYS})
    robot = _build(
        RobotParams,
        robot_kw,
        {**dict.fromkeys(_ROBOT_KEYS, "robot"), **dict.fromkeys(_SERVO_KEYS, "servo")},
    )
    elbow = _choice("robot.elbow", get("robot", "elbow", base.elbow), ELBOWS)
    kind = _choice(
        "compensator.kind",
        get("compensator", "kind", base.compensator),
        COMPENSATOR_KINDS,
    )
    mus = get("compensator", "regulator_poles", (base.poles.mu1, base.poles.mu2))
    gamma = get("compensator", "observer_pole", base.poles.gamma)
    try:
        poles = CompensatorPoles(mus[0], mus[1], gamma)
    except Mk3sError as exc:
        key = "observer_pole" if str(exc).startswith("gamma") else "regulator_poles"
        raise ConfigError(f"compensator.{key}: {exc}") from None
    points = get("path", "points", base.points)
    method = _choice("planner.method", get("planner", "method", base.method), METHODS)
    planner_kw = {k: get("planner", k, getattr(base.planner, k)) for k in _PLANNER_KEYS}
    planner = _build(_planner_params_cls(), planner_kw, dict.fromkeys(_PLANNER_KEYS, "planner"))
    headroom = get("planner", "accel_headroom", base.accel_headroom)
    budget = get("planner", "error_budget", base.error_budget)
    speed_headroom = _choice(
        "planner.speed_headroom",
        get("planner", "speed_headroom", base.speed_headroom),
        HEADROOM_MODES,
    )
    real = base.real_robot
    if clean.get("real_servo"):
        start = robot if real is None else real.replace(link_lengths=robot.link_lengths)
        real = _build(
            lambda **kw: start.replace(**kw),
            dict(clean["real_servo"]),
            dict.fromkeys(_SERVO_KEYS, "real_servo"),
        )
    if real is not None and real == robot:
        real = None  # the real servos are the model
    settle = get("simulation", "settle_time", base.settle_time)
    if not (math.isfinite(settle) and settle >= 0):
        raise ConfigError(f"simulation.settle_time must be finite and >= 0 s, got {settle!r}")
    engine = _choice("simulation.engine", get("simulation", "engine", base.engine), ENGINES)
    return Config(
        robot=robot,
        elbow=elbow,
        compensator=kind,
        poles=poles,
        points=points,
        method=method,
        planner=planner,
        accel_headroom=headroom,
        speed_headroom=speed_headroom,
        error_budget=budget,
        real_robot=real,
        settle_time=settle,
        engine=engine,
    )


def _build(cls, kwargs, tables):
    try:
        return cls(**kwargs)
    except Mk3sError as exc:
        msg = str(exc)
        field_name = next((k for k in kwargs if msg.startswith(k)), None)
        prefix = f"{tables[field_name]}." if field_name else ""
        raise ConfigError(f"{prefix}{msg}") from None


def load_config(path) -> Config:
    """Read a TOML configuration file.

    Parameters
    ----------
    path : str or os.PathLike
        The file.  Keys it leaves out keep the chapter's defaults.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        If the file is missing or unreadable, is not valid TOML, or has an
        unknown key, a wrong type or an invalid value.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"configuration file not found: {str(path)!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read configuration file {str(path)!r}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{str(path)!r} is not valid TOML: {exc}") from None
    return config_from_dict(data)


def _fmt(x) -> str:
    if isinstance(x, str):
        return f'"{x}"'
    if isinstance(x, (tuple, list, np.ndarray)):
        return "[" + ", ".join(_fmt(v) for v in x) + "]"
    return repr(float(x))


def config_to_toml(config: Config | None = None) -> str:
    """Render a configuration as commented TOML that :func:`load_config` reads back.

    Parameters
    ----------
    config : Config, optional
        Default: the chapter's experiment.

    Returns
    -------
    str
        TOML text, units in the comments.

    Raises
    ------
    ConfigError
        If the regulator poles are complex (TOML has no complex numbers;
        use the Python API for them).
    """
    c = default_config() if config is None else config
    if isinstance(c.poles.mu1, complex):
        raise ConfigError("compensator.regulator_poles: complex poles cannot be written to TOML")
    r, p = c.robot, c.planner
    rr = c.robot if c.real_robot is None else c.real_robot
    pts = ",\n    ".join(_fmt(pt) for pt in c.points)
    lines = [
        "# mk3s_control configuration: SI units throughout.",
        "# Defaults are the chapter's experiment (section 4.1); values marked",
        "# 'assumption' are not given by the chapter.",
        "",
        "[robot]",
        f"link_lengths = {_fmt(r.link_lengths)}   # L1, L2, L3 [m] (assumption)",
        f"rated_rpm = {_fmt(r.rated_rpm)}   # rated motor speed [rev/min] (assumption)",
        f"gear_ratio = {_fmt(r.gear_ratio)}   # N_G [-] (assumption)",
        f'elbow = "{c.elbow}"   # inverse-kinematics branch: "up" or "down"',
        "",
        "[servo]",
        f"position_gain = {_fmt(r.position_gain)}   # Kp per joint [1/s]",
        f"velocity_gain = {_fmt(r.velocity_gain)}   # Kv per joint [1/s]",
        f"max_joint_accel = {_fmt(r.max_joint_accel)}   # acceleration limit [rad/s^2]",
        "",
        "[compensator]",
        f'kind = "{c.compensator}"   # "goto" (eq. 16), "none", "inverse" or "zpetc"',
        f"regulator_poles = {_fmt((c.poles.mu1, c.poles.mu2))}   # mu1, mu2 [rad/s]",
        f"observer_pole = {_fmt(c.poles.gamma)}   # gamma [rad/s]",
        "",
        "[path]",
        "# objective path O(s): corner points [m], start first",
        f"points = [\n    {pts},\n]",
        "",
        "[planner]",
        f'method = "{c.method}"   # "proposed" or "conventional"',
        "# plan at max_joint_accel / headroom so the compensated servo's overshoot",
        '# does not saturate eq. (4): "auto" (L1 norm of the servo chain), "none", or k >= 1',
        f"accel_headroom = {_fmt(c.accel_headroom)}",
        "# lower the planned speeds so the simulated speed stays within v_r, v_t:",
        '# "auto" or "none"',
        f"speed_headroom = {_fmt(c.speed_headroom)}",
        '# share of rho reserved for the servo\'s error: "none" (the chapter), a number in',
        '# (0, 1), or "auto" (estimated from T(s) and the arcs, checked by simulation)',
        f"error_budget = {_fmt(c.error_budget)}",
        f"rated_speed = {_fmt(p.rated_speed)}   # v_r [m/s]",
        f'corner_speed = {_fmt(p.corner_speed)}   # v_t^max [m/s], or "auto" (largest within (5))',
        f"tolerance = {_fmt(p.tolerance)}   # rho [m]",
        f"sample_time = {_fmt(p.sample_time)}   # t_s [s] (assumption)",
        f"conventional_speed = {_fmt(p.conventional_speed)}   # [m/s]",
        f"via_spacing = {_fmt(p.via_spacing)}   # via points on lines [m] (assumption)",
        "",
        "[real_servo]",
        "# the servos that actually run (model error); the compensator keeps [servo]",
        f"position_gain = {_fmt(rr.position_gain)}   # Kp per joint [1/s]",
        f"velocity_gain = {_fmt(rr.velocity_gain)}   # Kv per joint [1/s]",
        f"max_joint_accel = {_fmt(rr.max_joint_accel)}   # [rad/s^2]",
        "",
        "[simulation]",
        f"settle_time = {_fmt(c.settle_time)}   # simulated after the plan ends [s]",
        f'engine = "{c.engine}"   # "fast" or "control" (python-control reference)',
        "",
    ]
    return "\n".join(lines)
