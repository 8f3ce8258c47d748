"""A sweep's parameters (named by configuration key), its settings and their configurations.

The parameters, their accepted values and their column units come from the
configuration schema (:mod:`mk3s_control.config`): every key a configuration
file may hold can be swept, with every value the configuration accepts.
Specifications are read by :mod:`mk3s_control.sweep.parse`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mk3s_control.config import Config, all_keys, config_from_dict
from mk3s_control.exceptions import ParameterError

if TYPE_CHECKING:
    from mk3s_control.config.schema import Key

__all__ = [
    "JOINTS",
    "METRIC_COLUMNS",
    "TAIL_COLUMNS",
    "ALIASES",
    "FORMAT",
    "SWEEPABLE",
    "Parameter",
    "Setting",
    "SweepError",
    "SweepSpec",
    "setting_config",
]

JOINTS = ("j1", "j2", "j3")
#: Metric columns of ``results.csv`` (after the parameters), units in the names.
METRIC_COLUMNS = (
    "motion_time_s",
    "max_contour_error_m",
    "rms_contour_error_m",
    *(f"max_accel_over_limit_{j}" for j in JOINTS),
    *(f"max_demand_over_limit_{j}" for j in JOINTS),
    *(f"saturated_fraction_{j}" for j in JOINTS),
    "max_line_speed_m_per_s",
    "max_corner_speed_m_per_s",
    "max_speed_m_per_s",
    "final_error_m",
    "saturation_interval_count",
    "max_vertex_miss_m",
    "stop_point_count",
    "tolerance_m",
)
#: The last columns of ``results.csv``.
TAIL_COLUMNS = ("feasible", "error", "warnings")

#: One regulator pole alone: sweep name -> (configuration key, index in it).
ALIASES = {
    "compensator.mu1": ("compensator.regulator_poles", 0),
    "compensator.mu2": ("compensator.regulator_poles", 1),
}


def _sweepable() -> dict:
    keys = {path: k for path, k in all_keys().items() if k.sweepable}
    for alias, (target, i) in ALIASES.items():
        k = keys[target]
        keys[alias] = dataclasses.replace(
            k, kind="number", name=alias.split(".")[1], doc=f"{k.doc}: entry {i + 1} alone"
        )
    return keys


#: Sweepable parameters: ``table.key`` -> its :class:`~mk3s_control.config.Key`
#: (every sweepable configuration key, and the aliases ``compensator.mu1``, ``mu2``).
SWEEPABLE = _sweepable()

#: Bump when the meaning of a row of results.csv changes.
FORMAT = 1


class SweepError(ParameterError):
    """A sweep specification, option or output directory is invalid (one-line message)."""


@dataclass(frozen=True)
class Parameter:
    """One varied parameter of a sweep.

    Attributes
    ----------
    name : str
        ``table.key`` (a key of :data:`SWEEPABLE`).
    kind : {"values", "uniform", "normal"}
        A grid (``values`` or ``linspace`` in the spec) or a random draw.
    args : tuple
        The grid values (canonical, as the configuration holds them),
        ``(low, high)`` or ``(mean, std)``.
    joint : int or None
        Joint number 1..3 for a per-joint key; ``None``: all joints.
    relative : bool
        The values are factors multiplying the setting's value of the key.
    """

    name: str
    kind: str
    args: tuple
    joint: int | None = None
    relative: bool = False

    @property
    def key(self) -> Key:
        """The parameter's :class:`~mk3s_control.config.Key` (units, kind, bounds)."""
        return SWEEPABLE[self.name]

    @property
    def random(self) -> bool:
        """True for ``uniform`` and ``normal`` draws."""
        return self.kind != "values"

    @property
    def width(self) -> int:
        """Columns of the parameter: one per joint (or pole) when it varies each, else 1.

        A random per-joint key without ``joint`` draws each joint (3); a
        grid whose values are lists has one column per entry (3 per joint,
        2 for the regulator poles); otherwise one column.
        """
        k = self.key
        if k.width == 1 or self.joint is not None:
            return 1
        if self.random:
            return 3 if k.per_joint else 1
        return k.width if any(isinstance(v, tuple) for v in self.args) else 1

    @property
    def per_joint(self) -> bool:
        """True when each joint has its own value (three columns)."""
        return self.width == 3

    @property
    def columns(self) -> tuple:
        """Column names in ``results.csv`` (units or ``_rel`` in the names)."""
        unit = "rel" if self.relative else self.key.suffix
        suffix = f"_{unit}" if unit else ""
        if self.width > 1:
            return tuple(f"{self.name}_{label}{suffix}" for label in self.key.labels)
        joint = f"_j{self.joint}" if self.joint else ""
        return (f"{self.name}{joint}{suffix}",)

    def cells(self, value: Any) -> list[tuple[str, object]]:  # Any: its form is the kind's
        """Return the ``(column, value)`` pairs of one value of the parameter.

        Parameters
        ----------
        value : object
            A grid value or a draw (a tuple when the parameter has several
            columns).

        Returns
        -------
        list of (str, object)
            Numbers and strings as they are; a list of points as JSON text.
        """
        if self.width > 1:
            return list(zip(self.columns, value, strict=True))
        if self.key.kind == "points":
            value = json.dumps([list(p) for p in value])
        return [(self.columns[0], value)]


@dataclass(frozen=True)
class Setting:
    """One point of a sweep: the base configuration and the parameter values.

    Attributes
    ----------
    index : int
        Position in the sweep's setting order, from 0.
    id : str
        Stable id: hash of the base configuration and ``values``.
    base : Config
        The sweep's base configuration.
    values : tuple of (str, object)
        ``(column, value)`` pairs, in column order.
    changes : tuple of (Parameter, object)
        The value (a number, a string, or a tuple for several columns) of
        each parameter.
    sample : int or None
        Index of the random draw, ``None`` for a pure grid.
    """

    index: int
    id: str
    base: Config
    values: tuple
    changes: tuple
    sample: int | None = None


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep specification (from :func:`~mk3s_control.sweep.sweep_spec`).

    Attributes
    ----------
    base : Config
        Configuration every setting starts from.
    parameters : tuple of Parameter
        The varied parameters, in spec order.
    samples : int
        Number of random draws (0 without random parameters).
    seed : int or None
        Seed of the draws.
    source : str
        Where the spec came from (file name or ``"<dict>"``), for messages.
    """

    base: Config
    parameters: tuple
    samples: int = 0
    seed: int | None = None
    source: str = "<dict>"
    _settings: tuple | None = field(default=None, repr=False, compare=False)

    @property
    def parameter_columns(self) -> tuple:
        """Columns of the varied parameters (``sample`` first if there are draws)."""
        cols = ("sample",) if self.samples else ()
        return cols + tuple(c for p in self.parameters for c in p.columns)

    @property
    def columns(self) -> tuple:
        """All columns of ``results.csv``."""
        return ("id", "index", *self.parameter_columns, "status", *METRIC_COLUMNS, *TAIL_COLUMNS)

    @property
    def fingerprint(self) -> str:
        """Hash of the base configuration, the parameters, samples and seed (hex, 16 digits)."""
        return _hash(self.normalized())

    def normalized(self) -> dict:
        """Return the spec as plain data (what the fingerprint hashes)."""
        return {
            "format": FORMAT,
            "base": repr(self.base),
            "parameters": [
                {
                    "name": p.name,
                    "kind": p.kind,
                    "args": list(p.args),
                    "joint": p.joint,
                    "relative": p.relative,
                }
                for p in self.parameters
            ],
            "samples": self.samples,
            "seed": self.seed,
        }

    def settings(self) -> tuple:
        """Return every setting of the sweep, in order.

        Returns
        -------
        tuple of Setting
            ``prod(grid sizes) * max(samples, 1)`` settings.
        """
        settings = self._settings
        if settings is None:
            settings = self._make_settings()
            object.__setattr__(self, "_settings", settings)
        return settings

    def __len__(self) -> int:
        n = math.prod(len(p.args) for p in self.parameters if not p.random)
        return n * max(self.samples, 1)

    def _make_settings(self) -> tuple:
        grids = [p for p in self.parameters if not p.random]
        randoms = [p for p in self.parameters if p.random]
        draws = {}
        if randoms:
            rng = np.random.default_rng(self.seed)
            for p in randoms:
                a, b = p.args
                if p.kind == "uniform":
                    x = rng.uniform(a, b, size=(self.samples, p.width))
                else:
                    x = rng.normal(a, b, size=(self.samples, p.width))
                draws[p] = x
        base_repr = repr(self.base)
        out: list[Setting] = []
        samples = range(self.samples) if randoms else [None]
        for combo in itertools.product(*(p.args for p in grids)):
            grid_values = dict(zip(grids, combo, strict=True))
            for k in samples:
                changes = []
                for p in self.parameters:
                    if p.random:
                        row = [float(x) for x in draws[p][k]]
                        changes.append((p, tuple(row) if p.width > 1 else row[0]))
                    else:
                        changes.append((p, grid_values[p]))
                values = [] if k is None else [("sample", k)]
                for p, val in changes:
                    values += p.cells(val)
                sid = _hash({"base": base_repr, "values": values})
                out.append(
                    Setting(
                        index=len(out),
                        id=sid,
                        base=self.base,
                        values=tuple(values),
                        changes=tuple(changes),
                        sample=k,
                    )
                )
        return tuple(out)


def _hash(data) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


# --------------------------------------------------------------------------- one setting


def setting_config(setting: Setting) -> Config:
    """Return the configuration of one setting (the base with the parameters applied).

    ``[real_servo]`` parameters are applied last, so that a relative one
    multiplies the setting's model value when the base leaves it out.

    Parameters
    ----------
    setting : Setting
        From :meth:`SweepSpec.settings`.

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        If a value is invalid for the configuration (e.g. an unstable pole).
    """
    first = [(p, v) for p, v in setting.changes if not p.name.startswith("real_servo.")]
    real = [(p, v) for p, v in setting.changes if p.name.startswith("real_servo.")]
    config = _apply(setting.base, first)
    return _apply(config, real) if real else config


def _apply(config: Config, changes) -> Config:
    data: dict = {}
    for p, value in changes:
        target, index = ALIASES.get(p.name, (p.name, None))
        table, key = target.split(".")
        cur = config.get_key(target)  # relative = true: real numbers (checked by sweep_spec)
        if index is None and p.width == p.key.width:
            # the whole value: a number, a string, points, or one entry per column
            if p.relative and p.width == 1:
                value = cur * value
            elif p.relative:
                value = tuple(c * x for c, x in zip(cur, value, strict=True))
            data.setdefault(table, {})[key] = value
            continue
        # some entries of a vector: one joint, one pole, or one number for all entries
        vec = list(data.get(table, {}).get(key, cur))
        entries = [index] if index is not None else [p.joint - 1] if p.joint else range(len(cur))
        for i in entries:
            vec[i] = cur[i] * value if p.relative else value
        data.setdefault(table, {})[key] = vec
    return config_from_dict(data, config)
