"""Views of the schema: the commented TOML file and the Markdown configuration reference."""

from __future__ import annotations

import json
import re

from mk3s_control.config.core import Config, default_config
from mk3s_control.config.schema import ConfigError, Key, describe, table_keys
from mk3s_control.config.tables import TABLES

__all__ = ["config_lines", "config_to_toml", "configuration_reference", "toml_value"]

_HEADER = (
    "# mk3s_control configuration: SI units throughout.",
    "# Defaults are the chapter's experiment (section 4.1); values marked",
    "# 'assumption' are not given by the chapter.",
)


def toml_value(value: float | str | bool | tuple | list) -> str:
    """Render a canonical configuration value as a TOML value.

    Parameters
    ----------
    value : float, str, bool, tuple or list
        A value as a table holds it (points: a tuple of 3-tuples; a flag:
        a bool).

    Returns
    -------
    str
        Floats in ``repr`` form (they read back exactly); a list of points
        one point per line.

    Raises
    ------
    ConfigError
        For a complex number (TOML has none; give complex poles from Python).
    """
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (tuple, list)):
        items = [toml_value(v) for v in value]
        if value and isinstance(value[0], (tuple, list)):
            return "[\n" + "".join(f"    {x},\n" for x in items) + "]"
        return "[" + ", ".join(items) + "]"
    if isinstance(value, complex):
        raise ConfigError(f"complex value {value!r} cannot be written to TOML")
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _comment(k: Key) -> str:
    text = k.doc
    if k.unit not in ("", "-"):
        text += f" [{k.unit}]"
    if k.assumption:
        text += " (assumption)"
    if k.choices:
        text += f"; {describe(k)}"
    return text


def config_to_toml(config: Config | None = None) -> str:
    """Render a configuration as commented TOML that :func:`load_config` reads back equal.

    Parameters
    ----------
    config : Config, optional
        Default: the chapter's experiment.

    Returns
    -------
    str
        TOML text, units in the comments; a ``[real_servo]`` key left out
        (the model's value) is written commented out.

    Raises
    ------
    ConfigError
        If the regulator poles are complex (TOML has no complex numbers;
        use the Python API for them).
    """
    config = default_config() if config is None else config
    if not isinstance(config, Config):
        raise ConfigError(f"config must be a Config, got {type(config).__name__}")
    lines = list(_HEADER)
    for name, cls in TABLES.items():
        tab = getattr(config, name)
        lines += ["", f"[{name}]"]
        lines += [f"# {line}" for line in _table_summary(cls)]
        for k in table_keys(cls).values():
            value = getattr(tab, k.name)
            if value is None and k.kind == "file":  # no file: the key written commented out
                lines.append(f'# {k.name} = "part.nc"   # {_comment(k)}')
                continue
            try:
                text = toml_value(config.get_key(k.path))
            except ConfigError:
                raise ConfigError(f"{k.path}: {k.kind} values cannot be written to TOML") from None
            yields = k.path == "path.points" and tab.file is not None  # the file gives them
            prefix = "# " if value is None or yields else ""
            text = text.replace("\n", "\n" + prefix)  # every line of a list commented out
            lines.append(f"{prefix}{k.name} = {text}   # {_comment(k)}")
    return "\n".join(lines) + "\n"


def _table_summary(cls) -> list:
    """Return the first paragraph of a table's docstring, without the ``[table]:`` lead."""
    return [_paragraphs(cls)[0]]


def _paragraphs(cls) -> list:
    """Return the paragraphs of a table's docstring before its Parameters, as plain text."""
    text = cls.__doc__.split("    Parameters\n")[0]
    paras = [" ".join(p.split()) for p in text.strip().split("\n\n") if p.strip()]
    first = paras[0].split(": ", 1)[-1]
    paras[0] = first[0].upper() + first[1:]
    return [re.sub(r":\w+:`~?([^`]+)`", r"``\1``", p).replace("``", "`") for p in paras]


def config_lines(config: Config, width: int = 125) -> list:
    """Summarise a configuration in short text lines, one table after the other (for the report).

    Parameters
    ----------
    config : Config
        The configuration.
    width : int, default 125
        Longest line in characters; a table's keys wrap onto further lines.

    Returns
    -------
    list of str
        ``"[table]  key value unit, ..."``; per-joint values that are equal
        for the three joints are printed once, a key left out as its
        fallback's value, an assumption of ours that is still at its
        default with a ``*`` (a value the user set is not an assumption).
    """
    default = default_config()
    lines = []
    for name, cls in TABLES.items():
        items = []
        for k in table_keys(cls).values():
            value = config.get_key(k.path)
            assumed = k.assumption and value == default.get_key(k.path)
            if k.per_joint and len(set(value)) == 1:
                value = value[0]
            unit = f" {k.unit}" if k.unit not in ("", "-") else ""
            star = "*" if assumed else ""
            items.append(f"{k.name}{star} {_short(value)}{unit}")
        lead = f"{f'[{name}]':<14}"
        line = lead
        for item in items:
            if line != lead and len(line) + len(item) + 2 > width:
                lines.append(line + ",")
                line = " " * len(lead)
            line += ("" if line.strip() == "" or line == lead else ", ") + item
        lines.append(line)
    return lines


def _short(value) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, tuple):
        return "(" + ", ".join(_short(v) for v in value) + ")"
    if isinstance(value, str):
        return value
    return f"{value:.6g}"


def configuration_reference() -> str:
    """Return the configuration reference (Markdown), generated from the schema.

    Returns
    -------
    str
        One section per table: its description and a table of its keys
        (default, unit, accepted values, description); ``docs/configuration.md``
        is this text.
    """
    cfg = default_config()
    out = [
        "# Configuration reference",
        "",
        "<!-- Generated from the schema in mk3s_control.config; do not edit: run",
        "     python -c 'from mk3s_control.config import configuration_reference as r; "
        'print(r(), end="")\' > docs/configuration.md -->',
        "",
        "A configuration is a TOML file of the tables below (`mk3s-control config` prints the",
        "defaults, the chapter's experiment of section 4.1); keys it leaves out keep their",
        "defaults. SI units throughout. From Python, `mk3s_control.load_config(path)` reads one,",
        '`Config(key=value)` and `cfg.replace_key("table.key", value)` change keys, and',
        "`cfg.table.key` reads them. Per-joint keys take one number (all three joints) or a list",
        'of 3. Every key can be varied by `mk3s-control sweep` as `name = "table.key"`; numeric',
        "keys also by `linspace`, `uniform`, `normal` and `relative` (see `mk3s_control.sweep`).",
        "*Assumption*: the default is ours, the chapter does not give it.",
    ]
    for name, cls in TABLES.items():
        out += ["", f"## [{name}]", "", " ".join(_paragraphs(cls)), ""]
        out += ["| key | default | unit | values | description |", "| --- " * 5 + "|"]
        for k in table_keys(cls).values():
            value = getattr(getattr(cfg, name), k.name)
            if value is not None:
                default = f"`{_md_value(value)}`"
            else:
                default = f"`{k.fallback}`" if k.fallback else "none"
            notes = []
            if k.per_joint:
                notes.append("per joint")
            if k.assumption:
                notes.append("*assumption*")
            if not k.sweepable:
                notes.append("not sweepable")
            desc = k.doc + (f" ({', '.join(notes)})" if notes else "")
            unit = k.unit if k.unit else "-"
            out.append(f"| `{k.name}` | {default} | {unit} | {describe(k)} | {desc} |")
    return "\n".join(out) + "\n"


def _md_value(value) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(_md_value(v) for v in value) + "]"
    return toml_value(value)
