"""Run configuration in TOML: robot, servo, compensator, path, planner, real servo, simulation.

One schema, many views.  Each TOML table is a frozen, validated dataclass
(:mod:`~mk3s_control.config.tables`) whose field names are the TOML keys,
and each field carries a :class:`~mk3s_control.config.schema.Key` of
metadata: kind of value, unit, one-line comment, choices, bounds, per joint
or not, sweepable or not, an assumption of ours or the chapter's.  That
metadata drives

* validation: a table checks its keys at construction, :class:`Config` its
  tables; every message names the key as ``table.key`` in one line;
* loading (:func:`load_config`, :func:`config_from_dict`): unknown tables
  and keys are named with the valid ones listed;
* writing (:func:`config_to_toml`, ``mk3s-control config``): commented TOML
  that reads back to an equal configuration;
* the sweep's parameters, their choices and column units
  (:mod:`mk3s_control.sweep`);
* the configuration reference (:func:`configuration_reference`, committed
  as ``docs/configuration.md``).

Reading a configuration: ``cfg.planner.sample_time``, ``cfg.compensator.kind``,
``cfg.servo.position_gain``; the numeric layer's objects are derived and
cached: ``cfg.robot_params`` (RobotParams of ``[robot]`` and ``[servo]``),
``cfg.real_robot_params`` (of the servos that run, ``None`` when they are the
model), ``cfg.poles`` (CompensatorPoles), ``cfg.planner_params``
(PlannerParams).  Changing one: ``Config(error_budget=0.3)``,
``cfg.replace(kind="none")``, ``cfg.replace_key("servo.position_gain", 12)``.

Adding a key
------------
Add one field to its table class in :mod:`~mk3s_control.config.tables`::

    input_delay: float = key(0.0, "number", "s", "delay before the servo input",
                             bound=NON_NEGATIVE)

Loading, writing, the sweep and the reference follow; regenerate
``docs/configuration.md`` (the test that compares it says how).  A rule
across keys of one table goes into the table's ``check`` method.  A new unit
needs its column suffix in ``schema._UNIT_SUFFIX``; a new set of named
values belongs in :mod:`mk3s_control.choices`.  Then pass the value to the
numeric layer where :mod:`mk3s_control.closedloop.experiment` calls it (or through a
derived property such as :attr:`Config.planner_params`, which picks up a new
``[planner]`` key that :class:`~mk3s_control.planner.PlannerParams` has).

Layer 5.  May import the base modules of :mod:`mk3s_control`,
:mod:`mk3s_control.io`, :mod:`mk3s_control.models`,
:mod:`mk3s_control.planner` and :mod:`mk3s_control.optimal`; nothing above.
"""

from mk3s_control.config.core import (
    Config,
    all_keys,
    config_from_dict,
    default_config,
    find_key,
    load_config,
    tomllib,
)
from mk3s_control.config.digest import config_digest, config_document
from mk3s_control.config.render import (
    config_lines,
    config_to_toml,
    configuration_reference,
    toml_value,
)
from mk3s_control.config.schema import ConfigError, Key
from mk3s_control.config.tables import (
    CHAPTER_POINTS,
    TABLES,
    CompensatorConfig,
    PathConfig,
    PlannerConfig,
    RealServoConfig,
    RobotConfig,
    ServoConfig,
    SimulationConfig,
)

__all__ = [
    "config_digest",
    "config_document",
    "CHAPTER_POINTS",
    "TABLES",
    "CompensatorConfig",
    "Config",
    "ConfigError",
    "Key",
    "PathConfig",
    "PlannerConfig",
    "RealServoConfig",
    "RobotConfig",
    "ServoConfig",
    "SimulationConfig",
    "all_keys",
    "config_lines",
    "config_from_dict",
    "config_to_toml",
    "configuration_reference",
    "default_config",
    "find_key",
    "load_config",
    "toml_value",
    "tomllib",
]
