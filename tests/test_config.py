"""The configuration schema: every key loads, round-trips and rejects bad values by name.

The per-key tables iterate over the schema itself (``all_keys()``), with test
values generated from each key's metadata (tests/schema_values.py), so a new
key is covered by adding its field.
"""

import dataclasses
import json
from pathlib import Path

import pytest
from schema_values import invalid_values, valid_values

import mk3s_control as mk
from mk3s_control.config import (
    TABLES,
    Config,
    ConfigError,
    PlannerConfig,
    all_keys,
    config_from_dict,
    config_to_toml,
    configuration_reference,
    default_config,
    load_config,
    tomllib,
)
from mk3s_control.config.schema import unit_suffix
from mk3s_control.exceptions import ParameterError

KEYS = all_keys()
DOCS = Path(__file__).resolve().parents[1] / "docs" / "configuration.md"

VALID = [(path, raw, want) for path, k in KEYS.items() for raw, want in valid_values(k)]
INVALID = [(path, raw) for path, k in KEYS.items() for raw in invalid_values(k)]


def _toml_file(tmp_path, path, raw):
    table, key = path.split(".")
    f = tmp_path / "c.toml"
    # JSON numbers, strings, booleans and arrays are TOML values too
    f.write_text(f"[{table}]\n{key} = {json.dumps(raw)}\n", encoding="utf-8")
    return f


def test_every_table_key_is_documented_and_has_a_unit_suffix():
    assert list(TABLES) == [
        "robot",
        "servo",
        "compensator",
        "path",
        "planner",
        "real_servo",
        "simulation",
    ]
    for path, k in KEYS.items():
        assert k.path == path and k.doc and "\n" not in k.doc
        unit_suffix(k.unit)  # raises for a unit without a column suffix
        if k.kind == "choice":
            assert k.choices and all(isinstance(c, str) for c in k.choices)
    # keys and table names never collide, so Config(**kw) is unambiguous about tables
    assert not {k.name for k in KEYS.values()} & set(TABLES)


@pytest.mark.parametrize("path, raw, want", VALID, ids=[f"{p}={r!r}" for p, r, _ in VALID])
def test_every_valid_value_loads_and_round_trips(tmp_path, path, raw, want):
    cfg = load_config(_toml_file(tmp_path, path, raw))
    assert cfg.get_key(path) == want
    expected = default_config().replace_key(path, raw)
    if path == "path.file":  # a file left without a corner speed runs its corners at "auto"
        expected = expected.replace_key("planner.corner_speed", "auto")
    assert cfg == expected
    again = config_from_dict(tomllib.loads(config_to_toml(cfg)))
    assert again == cfg and again.get_key(path) == want
    assert config_from_dict(cfg.to_dict()) == cfg
    # the numeric layer's objects build from every valid configuration
    assert cfg.robot_params and cfg.poles and cfg.planner_params
    assert cfg.real_robot_params is None or cfg.real_robot_params != cfg.robot_params


@pytest.mark.parametrize("path, raw", INVALID, ids=[f"{p}={r!r}" for p, r in INVALID])
def test_every_invalid_value_is_a_one_line_error_naming_the_key(tmp_path, path, raw):
    with pytest.raises(ConfigError) as exc:
        load_config(_toml_file(tmp_path, path, raw))
    msg = str(exc.value)
    assert msg.startswith(f"{path} must be ") and "\n" not in msg, msg
    with pytest.raises(ConfigError, match=f"^{path} must be "):
        default_config().replace_key(path, raw)


@pytest.mark.parametrize("text", ["inf", "nan", "-inf"])
def test_non_finite_numbers_are_refused(tmp_path, text):
    for path in ("planner.tolerance", "servo.position_gain", "simulation.settle_time"):
        f = tmp_path / "c.toml"
        table, key = path.split(".")
        f.write_text(f"[{table}]\n{key} = {text}\n")
        with pytest.raises(ConfigError, match=f"^{path} must be "):
            load_config(f)


@pytest.mark.parametrize(
    "data, words",
    [
        ({"servo": {"kp": 3}}, "unknown key servo.kp (known in [servo]: position_gain, "),
        ({"foo": {}}, "unknown table [foo] (known: robot, servo, compensator, path, planner,"),
        ({"planner": 3}, "planner must be a table"),
    ],
)
def test_unknown_tables_and_keys_list_the_known_ones(data, words):
    with pytest.raises(ConfigError) as exc:
        config_from_dict(data)
    assert words in str(exc.value)


def test_config_keyword_shortcuts_validate_and_name_the_key():
    with pytest.raises(ValueError) as exc:
        mk.Config(accel_headroom=0.5)
    assert str(exc.value) == (
        'planner.accel_headroom must be "auto", "none" or a number >= 1, got 0.5'
    )
    with pytest.raises(ConfigError) as exc:
        Config(error_budget=5)
    assert str(exc.value).startswith("planner.error_budget must be") and "tolerance" not in str(
        exc.value
    )
    with pytest.raises(ConfigError, match="servo.position_gain and real_servo.position_gain"):
        Config(position_gain=12)
    with pytest.raises(ConfigError, match="no table or key 'kp'"):
        Config(kp=12)
    with pytest.raises(ConfigError, match="planner must be a PlannerConfig, got dict"):
        Config(planner={"tolerance": 1e-3})
    cfg = Config(tolerance=2e-3, kind="none", planner=PlannerConfig(method="conventional"))
    assert (cfg.planner.method, cfg.planner.tolerance, cfg.compensator.kind) == (
        "conventional",
        2e-3,
        "none",
    )


def test_replace_and_replace_key():
    cfg = default_config()
    assert cfg.replace(error_budget=0.3).planner.error_budget == 0.3
    assert cfg.replace(sample_time=0.002).planner_params.sample_time == 0.002
    assert cfg.replace_key("planner.sample_time", 0.002) == cfg.replace(sample_time=0.002)
    assert cfg.replace_key("servo.position_gain", 12).robot_params.position_gain == (12.0,) * 3
    three = cfg.replace_key("servo.position_gain", [12, 13, 14])
    assert three.robot_params.position_gain == (12.0, 13.0, 14.0)
    assert three.real_robot_params is None  # the real servos follow the model
    real = cfg.replace_key("real_servo.position_gain", [12, 13, 14])
    assert real.robot_params == cfg.robot_params
    assert real.real_robot_params == cfg.robot_params.replace(position_gain=(12, 13, 14))
    assert real.replace_key("real_servo.position_gain", None).real_robot_params is None
    # a real servo equal to the model is the model (and follows it), as a file read before had
    same = cfg.replace_key("real_servo.velocity_gain", 15)
    assert same == cfg and same.real_servo.velocity_gain is None
    assert same.replace_key("servo.velocity_gain", 12).real_robot_params is None
    kept = real.replace_key("real_servo.velocity_gain", 15)  # differs from the model as a whole
    assert kept.replace_key("servo.velocity_gain", 12).real_robot_params.velocity_gain == (15,) * 3
    table = dataclasses.replace(cfg.planner, tolerance=5e-4)
    assert cfg.replace(planner=table).planner.tolerance == 5e-4
    for bad, words in [
        ("planner.kp", "unknown key planner.kp"),
        ("plan.tolerance", r"unknown table \[plan\]"),
        ("tolerance", "named 'table.key'"),
    ]:
        with pytest.raises(ConfigError, match=words):
            cfg.replace_key(bad, 1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.planner = table
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.planner.tolerance = 1.0


def test_derived_numeric_objects_match_the_tables():
    cfg = default_config().replace_key("robot.link_lengths", [0.1, 0.3, 0.2])
    cfg = cfg.replace(regulator_poles=[-40, -80], observer_pole=-150, corner_speed="auto")
    r = cfg.robot_params
    assert r.link_lengths == (0.1, 0.3, 0.2) and r.max_joint_accel == (0.72,) * 3
    assert (cfg.poles.mu1, cfg.poles.mu2, cfg.poles.gamma) == (-40.0, -80.0, -150.0)
    assert cfg.planner_params.corner_speed == "auto"
    assert cfg.planner_params.corner_speed_limit == cfg.planner.rated_speed
    assert cfg.robot_params is cfg.robot_params  # cached


def test_cross_key_rules_name_the_key():
    with pytest.raises(ConfigError, match=r"^planner.corner_speed must not exceed planner.rated"):
        Config(corner_speed=0.2)
    with pytest.raises(ConfigError, match=r"^planner.corner_speed must not exceed"):
        default_config().replace(rated_speed=0.01)
    assert Config(rated_speed=0.01, corner_speed=0.005).planner_params.rated_speed == 0.01
    with pytest.raises(ConfigError, match="^compensator.regulator_poles must be"):
        Config(regulator_poles=(complex(-50, 30), complex(-50, 20)))  # not conjugate


def test_complex_regulator_poles_from_python_only():
    cfg = Config(regulator_poles=(complex(-50, 30), complex(-50, -30)))
    assert cfg.poles.mu1 == complex(-50, 30) and cfg.poles.mu2 == complex(-50, -30)
    with pytest.raises(ConfigError, match="compensator.regulator_poles"):
        config_to_toml(cfg)


def test_toml_marks_units_and_assumptions_and_comments_out_the_real_servo():
    text = config_to_toml()
    assert "tolerance = 0.001   # tolerance rho, constraint (7) [m]" in text
    assert "sample_time = 0.001   # sample time t_s, eq. (9) [s] (assumption)" in text
    assert "# position_gain = [15.0, 15.0, 15.0]" in text.split("[real_servo]")[1]
    assert config_from_dict(tomllib.loads(text)) == default_config()


def test_config_errors_are_parameter_errors():
    assert issubclass(ConfigError, ParameterError) and issubclass(ConfigError, ValueError)
    assert mk.ConfigError is ConfigError and mk.load_config is load_config


def test_committed_configuration_reference_is_the_generated_one():
    text = configuration_reference()
    for path, k in KEYS.items():
        assert f"| `{k.name}` |" in text.split(f"## [{k.table}]")[1], path
    assert DOCS.read_text(encoding="utf-8") == text, (
        "docs/configuration.md is stale: regenerate it with python -c 'from mk3s_control.config "
        'import configuration_reference as r; print(r(), end="")\' > docs/configuration.md'
    )
