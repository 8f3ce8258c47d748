"""The run configuration: :class:`Config` (one table object per TOML table), loading from TOML."""

from __future__ import annotations

import dataclasses
import os
import sys
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mk3s_control.config.schema import ConfigError, Key
from mk3s_control.config.tables import (
    TABLES,
    CompensatorConfig,
    PathConfig,
    PlannerConfig,
    RealServoConfig,
    RobotConfig,
    ServoConfig,
    SimulationConfig,
)
from mk3s_control.params import CompensatorPoles, RobotParams
from mk3s_control.slack import PLAN_RTOL, within

if TYPE_CHECKING:
    from mk3s_control.io.toolpath import Toolpath
    from mk3s_control.models.real_servo import ServoEffects
    from mk3s_control.planner.params import PlannerParams

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "Config",
    "all_keys",
    "config_from_dict",
    "default_config",
    "find_key",
    "load_config",
    "tomllib",
]


def all_keys() -> dict[str, Key]:
    """Return every configuration key: ``{"table.key": Key}``, in file order.

    Returns
    -------
    dict of str to Key
    """
    return {k.path: k for cls in TABLES.values() for k in cls.KEYS.values()}


def _tables_of_key() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for cls in TABLES.values():
        for name in cls.KEYS:
            out.setdefault(name, []).append(cls.TABLE)
    return out


_KEY_TABLES = _tables_of_key()


def find_key(path: str) -> Key:
    """Return the :class:`Key` named ``"table.key"``.

    Parameters
    ----------
    path : str
        E.g. ``"planner.sample_time"``.

    Returns
    -------
    Key

    Raises
    ------
    ConfigError
        For an unknown table or key (the known ones listed).
    """
    if not isinstance(path, str) or path.count(".") != 1:
        raise ConfigError(f"a configuration key is named 'table.key', got {path!r}")
    name, key = path.split(".")
    if name not in TABLES:
        raise ConfigError(f"unknown table [{name}] (known: {', '.join(TABLES)})")
    keys = TABLES[name].KEYS
    if key not in keys:
        raise ConfigError(f"unknown key {name}.{key} (known in [{name}]: {', '.join(keys)})")
    return keys[key]


#: The [real_servo] keys that are RobotParams fields (the rest are ServoEffects).
_REAL_GAINS = ("position_gain", "velocity_gain", "max_joint_accel", "input_delay")


@dataclass(frozen=True, init=False)
class Config:
    """A complete, validated run configuration: one frozen table object per TOML table.

    Attribute names are the TOML tables and, inside them, the TOML keys:
    ``cfg.planner.sample_time`` is ``[planner] sample_time``.

    Parameters
    ----------
    robot : RobotConfig, optional
        ``[robot]``; default the chapter's (as for every table).
    servo : ServoConfig, optional
        ``[servo]``.
    compensator : CompensatorConfig, optional
        ``[compensator]``.
    path : PathConfig, optional
        ``[path]``.
    planner : PlannerConfig, optional
        ``[planner]``.
    real_servo : RealServoConfig, optional
        ``[real_servo]``.
    simulation : SimulationConfig, optional
        ``[simulation]``.
    **keys
        Shortcuts for keys whose name is unique across the tables, applied
        on top of the tables, e.g. ``Config(accel_headroom="none")``; a
        name in two tables (``position_gain``) is refused.

    Raises
    ------
    ConfigError
        For an invalid value (the message names ``table.key``), an unknown
        or ambiguous keyword, or a table of the wrong type.

    Notes
    -----
    A ``[real_servo]`` whose given keys all equal ``[servo]``'s is the model
    and is stored as left out, so it follows later changes of ``[servo]``.
    ``planner.rated_speed`` above the robot's rated speed
    (:attr:`~mk3s_control.params.RobotParams.rated_speed`, from
    ``robot.rated_rpm``, ``robot.gear_ratio`` and the links) is clamped to
    it in :attr:`planner_params` (what the planner plans with), with a
    warning when a run starts (:func:`~mk3s_control.closedloop.limits.check_work`);
    the defaults agree (0.15 m/s).

    See Also
    --------
    default_config, load_config, config_from_dict, config_to_toml

    Examples
    --------
    >>> cfg = Config(accel_headroom="none")
    >>> cfg.planner.accel_headroom, cfg.servo.position_gain
    ('none', (15.0, 15.0, 15.0))
    >>> cfg.replace_key("planner.sample_time", 0.002).planner_params.sample_time
    0.002
    """

    robot: RobotConfig
    servo: ServoConfig
    compensator: CompensatorConfig
    path: PathConfig
    planner: PlannerConfig
    real_servo: RealServoConfig
    simulation: SimulationConfig

    def __init__(
        self,
        robot: RobotConfig | None = None,
        servo: ServoConfig | None = None,
        compensator: CompensatorConfig | None = None,
        path: PathConfig | None = None,
        planner: PlannerConfig | None = None,
        real_servo: RealServoConfig | None = None,
        simulation: SimulationConfig | None = None,
        **keys: Any,
    ) -> None:
        given: dict[str, Any] = dict(
            robot=robot,
            servo=servo,
            compensator=compensator,
            path=path,
            planner=planner,
            real_servo=real_servo,
            simulation=simulation,
        )
        changes: dict[str, dict[str, Any]] = {}
        for name, value in keys.items():
            tables = _KEY_TABLES.get(name)
            if tables is None:
                raise ConfigError(
                    f"Config has no table or key {name!r} (tables: {', '.join(TABLES)}; "
                    "keys are listed in mk3s-control config)"
                )
            if len(tables) > 1:
                where = " and ".join(f"{t}.{name}" for t in tables)
                raise ConfigError(
                    f"{name} is ambiguous ({where}): use replace_key('{tables[0]}.{name}', ...)"
                )
            changes.setdefault(tables[0], {})[name] = value
        if planner is None and _file_corners(changes.get("path", {}), changes.get("planner")):
            changes.setdefault("planner", {})["corner_speed"] = FILE_CORNER_SPEED
        for name, cls in TABLES.items():
            value = given[name]
            if value is None:
                value = cls(**changes.get(name, {}))
            elif not isinstance(value, cls):
                raise ConfigError(f"{name} must be a {cls.__name__}, got {type(value).__name__}")
            elif name in changes:
                value = dataclasses.replace(value, **changes[name])
            object.__setattr__(self, name, value)
        self._check()

    def _check(self) -> None:
        """Rules across tables (each table checked its own keys already)."""
        # [real_servo] equal to [servo] is the model: one representation (equality, repr and
        # the sweep's setting ids do not depend on how it was written), as the loader always had
        real, servo = self.real_servo, self.servo
        given = [k for k in _REAL_GAINS if getattr(real, k) is not None]
        if given and all(getattr(real, k) == getattr(servo, k) for k in given):
            left_out: dict[str, Any] = dict.fromkeys(given)
            same = dataclasses.replace(real, **left_out)
            object.__setattr__(self, "real_servo", same)
        # the numeric views, built here at the boundary (their checks are the tables' again,
        # once): a run reads them and checks nothing (tests/test_boundary.py)
        for name in _VIEWS:
            getattr(self, name)

    def replace(self, **changes: Any) -> Config:
        """Return a copy with some tables or (unique) keys changed.

        Parameters
        ----------
        **changes
            Table objects by table name (``planner=PlannerConfig(...)``)
            and/or keys whose name is unique across the tables
            (``error_budget=0.3``).

        Returns
        -------
        Config
            Validated again.
        """
        tables = {name: getattr(self, name) for name in TABLES}
        tables.update({k: changes.pop(k) for k in list(changes) if k in TABLES})
        return Config(**tables, **changes)

    def replace_key(self, key: str, value: Any) -> Config:
        """Return a copy with one key, named ``"table.key"``, changed.

        Parameters
        ----------
        key : str
            E.g. ``"planner.sample_time"`` or ``"servo.position_gain"``.
        value : object
            As the TOML file would give it (a per-joint key takes a number
            or 3 numbers); ``None`` resets a ``[real_servo]`` key to the model.

        Returns
        -------
        Config

        Raises
        ------
        ConfigError
            For an unknown key or an invalid value.
        """
        k = find_key(key)
        table = dataclasses.replace(getattr(self, k.table), **{k.name: value})
        return self.replace(**{k.table: table})

    def get_key(self, key: str) -> Any:
        """Return the value of ``"table.key"``; a key left out gives its fallback's value.

        Parameters
        ----------
        key : str
            E.g. ``"real_servo.position_gain"`` (the model's gains unless given).

        Returns
        -------
        object
            The canonical value (float, str or tuple).
        """
        k = find_key(key)
        value = getattr(getattr(self, k.table), k.name)
        return self.get_key(k.fallback) if value is None and k.fallback else value

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Return the configuration as TOML-shaped data (keys left out are omitted).

        Returns
        -------
        dict
            ``{table: {key: value}}`` with tuples as lists, which
            :func:`config_from_dict` reads back to an equal ``Config``.
        """
        out: dict[str, dict[str, Any]] = {}
        for name in TABLES:
            tab = getattr(self, name)
            out[name] = {
                k: _plain(getattr(tab, k))
                for k in tab.KEYS
                if getattr(tab, k) is not None and not _given_way(tab, k)
            }
        return out

    # ----------------------------------------------------------- numeric layer

    @cached_property
    def toolpath(self) -> Toolpath | None:
        """The toolpath of ``[path] file``, read, placed and preprocessed; None without a file.

        Read once, when the configuration is built
        (:func:`~mk3s_control.io.toolpath.load_toolpath` with ``[path]``'s
        placement and ``planner.tolerance`` as ``rho``); a file that cannot
        be read is a :class:`ConfigError` naming ``path.file``.
        """
        p = self.path
        if p.file is None:
            return None
        try:
            stat = os.stat(p.file)
            key = (stat.st_mtime_ns, stat.st_size)
        except OSError:
            key = None  # load_toolpath names the problem
        return _toolpath(
            p.file,
            key,
            self.planner.tolerance,
            p.scale,
            p.rotation_deg,
            p.offset,
            p.rapids,
            p.preprocess,
        )

    @cached_property
    def path_points(self) -> tuple:
        """The objective path's corner points [m]: ``[path] points`` or the file's, placed.

        A tuple of ``(x, y, z)`` tuples of float (hashable: runs cache on it).
        """
        tp = self.toolpath
        p = self.path
        if tp is not None:
            pts = tp.points
        elif (p.scale, p.rotation_deg, p.offset) == (1.0, (0.0,) * 3, (0.0,) * 3):
            return p.points
        else:
            import numpy as np

            from mk3s_control.io.toolpath import place

            pts = place(
                np.array(p.points), scale=p.scale, rotation_deg=p.rotation_deg, offset=p.offset
            )
        return tuple(tuple(float(c) for c in q) for q in pts.tolist())

    @cached_property
    def path_file_sha256(self) -> str | None:
        """SHA-256 of ``[path] file``'s bytes (in the configuration's digest); None without."""
        if self.path.file is None:
            return None
        stat = os.stat(self.path.file)  # read already by toolpath, which names a problem
        return _file_sha256(self.path.file, stat.st_mtime_ns, stat.st_size)

    @cached_property
    def robot_params(self) -> RobotParams:
        """The arm and its servo model, ``[robot]`` and ``[servo]``, as RobotParams."""
        r, s = self.robot, self.servo
        return RobotParams(
            link_lengths=r.link_lengths,
            position_gain=s.position_gain,
            velocity_gain=s.velocity_gain,
            max_joint_accel=s.max_joint_accel,
            rated_rpm=r.rated_rpm,
            gear_ratio=r.gear_ratio,
            input_delay=s.input_delay,
        )

    @cached_property
    def real_robot_params(self) -> RobotParams | None:
        """RobotParams of the servos that run (``[real_servo]``); None when they are the model."""
        given = {
            k: getattr(self.real_servo, k)
            for k in _REAL_GAINS
            if getattr(self.real_servo, k) is not None
        }
        return self.robot_params.replace(**given) if given else None

    @cached_property
    def real_servo_effects(self) -> ServoEffects | None:
        """The effects of ``[real_servo]`` that eq. (4) lacks, as ServoEffects; None when none.

        Actuator lag, friction, encoder quantization and noise
        (:class:`~mk3s_control.models.real_servo.ServoEffects`).
        """
        from mk3s_control.models.real_servo import ServoEffects

        r = self.real_servo
        effects = ServoEffects(
            actuator_lag=r.actuator_lag,
            coulomb_friction=r.coulomb_friction,
            viscous_friction=r.viscous_friction,
            quantization=r.quantization,
            noise_std=r.noise_std,
            seed=r.noise_seed,
        )
        return None if effects.is_none else effects

    @cached_property
    def poles(self) -> CompensatorPoles:
        """``[compensator]`` regulator and observer poles as CompensatorPoles."""
        c = self.compensator
        mu1, mu2 = c.regulator_poles  # a "pair" key: two entries
        return CompensatorPoles(mu1, mu2, c.observer_pole)

    @cached_property
    def planner_params(self) -> PlannerParams:
        """The planner's numeric settings (``[planner]`` less the modes) as PlannerParams.

        ``rated_speed`` (and ``corner_speed``) are clamped to the robot's
        rated speed, ``robot_params.rated_speed``.
        """
        from mk3s_control.planner.params import PlannerParams

        names = [f.name for f in dataclasses.fields(PlannerParams)]
        values = {n: getattr(self.planner, n) for n in names}
        v_robot = self.robot_params.rated_speed
        if not within(values["rated_speed"], v_robot, PLAN_RTOL):  # constraint (6): the robot's
            values["rated_speed"] = v_robot
            if values["corner_speed"] != "auto" and values["corner_speed"] > v_robot:
                values["corner_speed"] = v_robot
        return PlannerParams(**values)


#: The cached numeric views of a Config, built when it is.
_VIEWS = (
    "robot_params",
    "real_robot_params",
    "real_servo_effects",
    "poles",
    "planner_params",
    "toolpath",
    "path_points",
    "path_file_sha256",
)


@lru_cache(maxsize=16)
def _toolpath(file, stamp, rho, scale, rotation_deg, offset, rapids, preprocess) -> Toolpath:
    """Read a configuration's toolpath, cached by the file's name, time and size.

    A sweep's settings and a configuration's replacements read the file once.
    """
    from mk3s_control.exceptions import ParameterError
    from mk3s_control.io.toolpath import load_toolpath

    try:
        return load_toolpath(
            file,
            tolerance=rho,
            scale=scale,
            rotation_deg=rotation_deg,
            offset=offset,
            rapids=rapids,
            preprocess_path=preprocess,
        )
    except ParameterError as exc:
        raise ConfigError(f"path.file: {exc}") from None


@lru_cache(maxsize=16)
def _file_sha256(file: str, mtime_ns: int, size: int) -> str:
    """SHA-256 of a file's bytes (cached by its name, time and size)."""
    import hashlib

    return hashlib.sha256(Path(file).read_bytes()).hexdigest()


def _given_way(tab: Any, key: str) -> bool:
    """Whether a key yields to another in the file: ``[path] points`` to ``file``."""
    return tab.TABLE == "path" and key == "points" and tab.file is not None


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def default_config() -> Config:
    """Return the chapter's experiment (section 4.1) as a :class:`Config`.

    Returns
    -------
    Config
        Link lengths (0.10, 0.25, 0.25) m and sample time 1 ms are the
        project's assumptions (the chapter gives neither).
    """
    return Config()


def config_from_dict(data: dict[str, Any], base: Config | None = None) -> Config:
    """Build a :class:`Config` from TOML-shaped data, on top of ``base`` (default the chapter's).

    Parameters
    ----------
    data : dict
        ``{table: {key: value}}`` as parsed from a configuration file;
        missing tables and keys keep ``base``'s values.
    base : Config, optional
        Values for the keys ``data`` leaves out.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        For an unknown table or key (the known ones listed), a wrong type
        or an invalid value; the message names the key as ``table.key``.
    """
    base = default_config() if base is None else base
    if not isinstance(data, dict):
        raise ConfigError(f"configuration must be a table, got {type(data).__name__}")
    tables: dict[str, Any] = {}
    for name, body in data.items():
        if name not in TABLES:
            raise ConfigError(f"unknown table [{name}] (known: {', '.join(TABLES)})")
        if not isinstance(body, dict):
            raise ConfigError(f"{name} must be a table, got {body!r}")
        for key in body:
            find_key(f"{name}.{key}")
        if name == "path" and "file" in body and "points" in body:
            raise ConfigError("path.file and path.points are exclusive: give one of them")
        if name == "path" and "file" in body:  # the base's points give way to the file
            body = {"points": PathConfig.__dataclass_fields__["points"].default, **body}
        elif name == "path" and "points" in body:  # and its file to the points
            body = {"file": None, **body}
        tables[name] = dataclasses.replace(getattr(base, name), **body)
    if _file_corners(data.get("path", {}), data.get("planner", {})):
        tables["planner"] = dataclasses.replace(
            tables.get("planner", base.planner), corner_speed=FILE_CORNER_SPEED
        )
    return base.replace(**tables)


#: ``planner.corner_speed`` of a configuration that reads ``[path] file`` and leaves the
#: corner speed out: a toolpath's corners are mostly those of a discretised curve (CAM
#: chords a few degrees apart), which the chapter's ``v_t`` of 0.02 m/s would crawl
#: through, so each arc runs as fast as (5) and ``v_r`` allow.
FILE_CORNER_SPEED = "auto"


def _file_corners(path_keys: Any, planner_keys: Any) -> bool:
    """Whether a file path is given and the corner speed left out (FILE_CORNER_SPEED)."""
    return (
        isinstance(path_keys, dict)
        and path_keys.get("file") is not None
        and not (isinstance(planner_keys, dict) and "corner_speed" in planner_keys)
    )


def load_config(path: str | os.PathLike[str]) -> Config:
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

    Notes
    -----
    A relative ``[path] file`` is relative to the configuration file's
    folder, and is stored joined to it.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark is not TOML
    except FileNotFoundError:
        raise ConfigError(f"configuration file not found: {str(path)!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read configuration file {str(path)!r}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{str(path)!r} is not valid TOML: {exc}") from None
    file = data.get("path", {}).get("file") if isinstance(data.get("path"), dict) else None
    if isinstance(file, str) and file.strip() and not Path(file).is_absolute():
        # relative to the configuration file's folder, not to where the command runs
        data["path"]["file"] = str(path.parent / file)
    return config_from_dict(data)
