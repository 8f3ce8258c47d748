"""Parameter sweeps: grids and random samples of configurations, run in parallel, resumable.

``mk3s-control sweep SPEC.toml -o DIR`` and :func:`run_sweep` evaluate the
pipeline ``path -> plan -> compensate -> simulate -> metrics`` (one
:func:`~mk3s_control.experiment.run_experiment`) for every setting of a
sweep specification, serially, in local processes or on a Dask cluster,
and write one CSV row per setting.

Specification (TOML)
--------------------
::

    base = "config.toml"        # or inline [base.<table>] tables; default the chapter's
    samples = 200               # random draws (needed iff a parameter is random)
    seed = 7                    # seed of the random draws (needed iff samples)

    [[parameter]]
    name = "compensator.regulator_poles"   # mu1 = mu2 [rad/s]
    values = [-30, -60, -90]

    [[parameter]]
    name = "compensator.observer_pole"     # gamma [rad/s]
    linspace = [-400, -100, 4]             # start, stop, number of values

    [[parameter]]
    name = "real_servo.position_gain"      # Kp of the servos that run [1/s]
    uniform = [0.8, 1.2]                   # low, high
    relative = true                        # multiply the base value
    # joint = 2                            # only joint 2 (1..3); default all joints

Parameters are named ``table.key`` as in the configuration (see
:data:`SWEEPABLE`).  ``compensator.regulator_poles`` sets ``mu1 = mu2`` to
one real value; ``compensator.mu1`` / ``compensator.mu2`` set one pole each.
Each parameter has exactly one of

* ``values = [...]`` (a grid; strings for ``planner.method``,
  ``compensator.kind``, ``simulation.engine``, ``robot.elbow``, and
  ``"auto"``/``"none"`` or numbers for ``planner.accel_headroom``);
* ``linspace = [start, stop, num]`` (``num >= 1`` evenly spaced values);
* ``uniform = [low, high]`` or ``normal = [mean, std]`` (random draws).

For a per-joint key (``servo.*``, ``real_servo.*``, ``robot.link_lengths``
...) without ``joint``, a grid value applies to all three joints and a
random parameter draws each joint independently (three columns).
``relative = true`` multiplies the value the key has in the setting before
the parameter is applied (for ``real_servo.*`` keys that the base leaves
out, the setting's ``[servo]`` value), so the compensator keeps the nominal
model while the servos that run are off by the drawn factor.

Combination: grids form a Cartesian product (the first parameter varies
slowest); with random parameters every grid point is combined with the same
``samples`` draws (common random numbers, so grid points are compared on
equal terms), giving ``prod(grid sizes) * samples`` settings.  Draws come
from ``numpy.random.default_rng(seed)``, parameter by parameter in spec
order, each an array of shape ``(samples, joints)``.

Output
------
``DIR/results.csv``: one row per setting in setting order, columns
``id, index[, sample], <parameters>, status, <metrics>, feasible, error,
warnings``.  Parameter columns carry units (``..._rad_per_s``,
``..._per_s``, ``..._m``); relative ones hold the factor (``..._rel``).
Metric columns are those of ``mk3s-control simulate`` (units in the names,
per-joint values as ``_j1.._j3``).  A setting that fails has
``status = error``, empty metrics and its one-line message in ``error``.
``feasible`` is ``true`` when no joint saturates (``max_demand_over_limit``
at most 1 on every joint) and ``max_contour_error_m`` is at most that
setting's ``planner.tolerance``; the **best** settings are the feasible ones
with the smallest motion time (ties: smaller contour error).
``DIR/sweep.json`` holds the spec's fingerprint; ``DIR/summary.pdf`` the
plots (:mod:`mk3s_control.sweep_plots`).

Resume and atomicity: every setting has a stable id (a hash of the base
configuration and its parameter values).  Each finished row is appended to
``results.csv`` as one complete line in a single write and fsync'd; a
rerun with the same spec and DIR skips the ids already there and drops a
truncated last line left by a crash.  At the end (or on Ctrl-C) the file
is rewritten atomically in setting order, so the final file does not depend
on how the work was scheduled.  A DIR holding a different spec's results is
refused unless ``force``.

Execution: ``workers=1`` runs in this process, ``workers=N`` in ``N``
spawned processes (:class:`concurrent.futures.ProcessPoolExecutor`),
``scheduler=ADDRESS`` on a Dask distributed cluster (optional extra
``dask``).  All three call the same pure function, :func:`evaluate_setting`,
so the results are identical.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import sys
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .choices import ELBOWS, ENGINES, METHODS
from .config import Config, ConfigError, config_from_dict, default_config, load_config, tomllib
from .exceptions import ParameterError
from .fileio import atomic_write_text

__all__ = [
    "METRIC_COLUMNS",
    "SWEEPABLE",
    "Parameter",
    "Setting",
    "SweepError",
    "SweepInterrupted",
    "SweepResult",
    "SweepSpec",
    "evaluate_setting",
    "load_sweep_spec",
    "read_results",
    "run_sweep",
    "sweep_spec",
]

#: Sweepable parameters: ``table.key`` -> (kind, unit suffix of the column).
#: Kinds: ``num`` (a number), ``vec3`` (a number per joint), ``str`` (a choice),
#: ``headroom`` (``"auto"``, ``"none"`` or a number >= 1).
SWEEPABLE = {
    "robot.link_lengths": ("vec3", "m"),
    "robot.rated_rpm": ("vec3", "rpm"),
    "robot.gear_ratio": ("vec3", ""),
    "robot.elbow": ("str", ""),
    **{f"{t}.position_gain": ("vec3", "per_s") for t in ("servo", "real_servo")},
    **{f"{t}.velocity_gain": ("vec3", "per_s") for t in ("servo", "real_servo")},
    **{f"{t}.max_joint_accel": ("vec3", "rad_per_s2") for t in ("servo", "real_servo")},
    "compensator.kind": ("str", ""),
    "compensator.regulator_poles": ("num", "rad_per_s"),
    "compensator.mu1": ("num", "rad_per_s"),
    "compensator.mu2": ("num", "rad_per_s"),
    "compensator.observer_pole": ("num", "rad_per_s"),
    "planner.method": ("str", ""),
    "planner.accel_headroom": ("headroom", ""),
    "planner.rated_speed": ("num", "m_per_s"),
    "planner.corner_speed": ("num", "m_per_s"),
    "planner.tolerance": ("num", "m"),
    "planner.sample_time": ("num", "s"),
    "planner.conventional_speed": ("num", "m_per_s"),
    "planner.via_spacing": ("num", "m"),
    "simulation.settle_time": ("num", "s"),
    "simulation.engine": ("str", ""),
}

_CHOICES = {
    "robot.elbow": ELBOWS,
    "compensator.kind": ("goto", "none"),
    "planner.method": METHODS,
    "simulation.engine": ENGINES,
}

_J = ("j1", "j2", "j3")
#: Metric columns of ``results.csv`` (after the parameters), units in the names.
METRIC_COLUMNS = (
    "motion_time_s",
    "max_contour_error_m",
    "rms_contour_error_m",
    *(f"max_accel_over_limit_{j}" for j in _J),
    *(f"max_demand_over_limit_{j}" for j in _J),
    *(f"saturated_fraction_{j}" for j in _J),
    "max_line_speed_m_per_s",
    "max_corner_speed_m_per_s",
    "max_speed_m_per_s",
    "final_error_m",
    "saturation_interval_count",
    "tolerance_m",
)
_TAIL = ("feasible", "error", "warnings")
_RESULTS = "results.csv"
_FINGERPRINT = "sweep.json"
_SUMMARY = "summary.pdf"
_FORMAT = 1  # bump when the meaning of a row changes


class SweepError(ParameterError):
    """A sweep specification, option or output directory is invalid (one-line message)."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep; ``results.csv`` holds every setting finished so far.

    Attributes
    ----------
    done, total : int
        Settings in ``results.csv`` and settings of the sweep.
    path : pathlib.Path or None
        The results file (``None`` for an in-memory sweep).
    """

    def __init__(self, done: int, total: int, path):
        super().__init__(f"{done} of {total} settings done")
        self.done, self.total, self.path = done, total, path


# --------------------------------------------------------------------------- spec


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
        The grid values, ``(low, high)`` or ``(mean, std)``.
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
    def random(self) -> bool:
        """True for ``uniform`` and ``normal`` draws."""
        return self.kind != "values"

    @property
    def per_joint(self) -> bool:
        """True when a random draw gives each joint its own value (three columns)."""
        return self.random and SWEEPABLE[self.name][0] == "vec3" and self.joint is None

    @property
    def columns(self) -> tuple:
        """Column names in ``results.csv`` (units or ``_rel`` in the names)."""
        unit = "rel" if self.relative else SWEEPABLE[self.name][1]
        suffix = f"_{unit}" if unit else ""
        if self.per_joint:
            return tuple(f"{self.name}_{j}{suffix}" for j in _J)
        joint = f"_j{self.joint}" if self.joint else ""
        return (f"{self.name}{joint}{suffix}",)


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
        The value (a number, a string, or a tuple of 3 for per-joint draws)
        of each parameter.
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
    """A validated sweep specification (from :func:`sweep_spec` or :func:`load_sweep_spec`).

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
    _settings: tuple = field(default=None, repr=False, compare=False)

    @property
    def parameter_columns(self) -> tuple:
        """Columns of the varied parameters (``sample`` first if there are draws)."""
        cols = ("sample",) if self.samples else ()
        return cols + tuple(c for p in self.parameters for c in p.columns)

    @property
    def columns(self) -> tuple:
        """All columns of ``results.csv``."""
        return ("id", "index", *self.parameter_columns, "status", *METRIC_COLUMNS, *_TAIL)

    @property
    def fingerprint(self) -> str:
        """Hash of the base configuration, the parameters, samples and seed (hex, 16 digits)."""
        return _hash(self.normalized())

    def normalized(self) -> dict:
        """Return the spec as plain data (what the fingerprint hashes)."""
        return {
            "format": _FORMAT,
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
        if self._settings is None:
            object.__setattr__(self, "_settings", self._make_settings())
        return self._settings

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
                width = 3 if p.per_joint else 1
                a, b = p.args
                if p.kind == "uniform":
                    x = rng.uniform(a, b, size=(self.samples, width))
                else:
                    x = rng.normal(a, b, size=(self.samples, width))
                draws[p] = x
        base_repr = repr(self.base)
        out = []
        samples = range(self.samples) if randoms else [None]
        for combo in itertools.product(*(p.args for p in grids)):
            grid_values = dict(zip(grids, combo, strict=True))
            for k in samples:
                changes = []
                for p in self.parameters:
                    if p.random:
                        row = [float(x) for x in draws[p][k]]
                        changes.append((p, tuple(row) if p.per_joint else row[0]))
                    else:
                        changes.append((p, grid_values[p]))
                values = [] if k is None else [("sample", k)]
                for p, val in changes:
                    vals = val if isinstance(val, tuple) else (val,)
                    values += list(zip(p.columns, vals, strict=True))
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


def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _finite_num(label, x, what="a finite number"):
    if not (_is_num(x) and math.isfinite(x)):
        raise SweepError(f"{label} must be {what}, got {x!r}")
    return float(x)


_PARAM_KEYS = ("name", "joint", "relative", "values", "linspace", "uniform", "normal")
_FORMS = ("values", "linspace", "uniform", "normal")
_SPEC_KEYS = ("base", "samples", "seed", "parameter")


def _parse_parameter(i: int, body) -> Parameter:
    where = f"parameter[{i}]"
    if not isinstance(body, dict):
        raise SweepError(f"{where} must be a table with name = ..., got {body!r}")
    for key in body:
        if key not in _PARAM_KEYS:
            hint = (
                f"; {key} is a top-level key and must come before the first [[parameter]]"
                if key in _SPEC_KEYS
                else ""
            )
            raise SweepError(f"unknown key {where}.{key} (known: {', '.join(_PARAM_KEYS)}){hint}")
    name = body.get("name")
    if not isinstance(name, str):
        raise SweepError(f"{where}.name must be a string 'table.key', got {name!r}")
    if name not in SWEEPABLE:
        raise SweepError(f"unknown parameter {name!r} in {where} (known: {', '.join(SWEEPABLE)})")
    where = f"parameter {name!r}"
    kind, _ = SWEEPABLE[name]
    joint = body.get("joint")
    if joint is not None:
        if kind != "vec3":
            raise SweepError(f"{where}: joint is only for per-joint keys, {name} has one value")
        if not (isinstance(joint, int) and not isinstance(joint, bool) and 1 <= joint <= 3):
            raise SweepError(f"{where}: joint must be 1, 2 or 3, got {joint!r}")
    relative = body.get("relative", False)
    if not isinstance(relative, bool):
        raise SweepError(f"{where}: relative must be true or false, got {relative!r}")
    if relative and kind not in ("num", "vec3"):
        raise SweepError(f"{where}: relative = true needs a numeric key, {name} is a choice")
    forms = [f for f in _FORMS if f in body]
    if len(forms) != 1:
        raise SweepError(
            f"{where} needs exactly one of values, linspace, uniform, normal"
            + (f" (got {', '.join(forms)})" if forms else "")
        )
    form = forms[0]
    arg = body[form]
    if form == "values":
        if not isinstance(arg, list):
            raise SweepError(f"{where}: values must be a list, got {arg!r}")
        if not arg:
            raise SweepError(f"{where}: values is an empty grid")
        vals = tuple(_grid_value(where, name, kind, x, relative) for x in arg)
        if len(set(vals)) != len(vals):
            raise SweepError(f"{where}: values has duplicates: {list(arg)!r}")
        return Parameter(name, "values", vals, joint, relative)
    if kind not in ("num", "vec3") and not (kind == "headroom" and form == "linspace"):
        raise SweepError(f"{where}: {form} needs a numeric key; use values = [...] for {name}")
    if form == "linspace":
        ok = isinstance(arg, list) and len(arg) == 3
        if not ok:
            raise SweepError(f"{where}: linspace must be [start, stop, num], got {arg!r}")
        start = _finite_num(f"{where}: linspace start", arg[0])
        stop = _finite_num(f"{where}: linspace stop", arg[1])
        num = arg[2]
        if not (isinstance(num, int) and not isinstance(num, bool)) or num < 0:
            raise SweepError(f"{where}: linspace num must be an integer >= 1, got {num!r}")
        if num == 0:
            raise SweepError(f"{where}: linspace num = 0 is an empty grid")
        if num > 1 and start == stop:
            raise SweepError(f"{where}: linspace start == stop repeats one value {num} times")
        vals = tuple(float(x) for x in np.linspace(start, stop, num))
        return Parameter(name, "values", vals, joint, relative)
    if not (isinstance(arg, list) and len(arg) == 2):
        names = "low, high" if form == "uniform" else "mean, std"
        raise SweepError(f"{where}: {form} must be [{names}], got {arg!r}")
    a = _finite_num(f"{where}: {form}[0]", arg[0])
    b = _finite_num(f"{where}: {form}[1]", arg[1])
    if form == "uniform" and not a < b:
        raise SweepError(f"{where}: uniform needs low < high, got [{a!r}, {b!r}]")
    if form == "normal" and not b > 0:
        raise SweepError(f"{where}: normal needs std > 0, got {b!r}")
    return Parameter(name, form, (a, b), joint, relative)


def _grid_value(where, name, kind, x, relative):
    if kind in ("num", "vec3"):
        return _finite_num(f"{where}: value", x)
    if kind == "headroom":
        if x in ("auto", "none"):
            return x
        return _finite_num(f"{where}: value", x, 'a number, "auto" or "none"')
    options = _CHOICES[name]
    if x not in options:
        raise SweepError(f"{where}: value must be one of {options}, got {x!r}")
    return x


def sweep_spec(data: dict, *, base: Config | None = None, root=None) -> SweepSpec:
    """Build a :class:`SweepSpec` from parsed TOML or a plain dict.

    Parameters
    ----------
    data : dict
        Keys ``parameter`` (list of tables), optionally ``base`` (a file
        name or a table of configuration tables), ``samples`` and ``seed``;
        see the module docstring.
    base : Config, optional
        Base configuration from Python; not together with ``data["base"]``.
        Default: ``data["base"]``, else the chapter's experiment.
    root : str or os.PathLike, optional
        Folder that a ``base`` file name is relative to (default: the
        current directory).

    Returns
    -------
    SweepSpec

    Raises
    ------
    SweepError
        For an unknown key or parameter, an empty grid, a random parameter
        without ``samples >= 1`` and ``seed``, ``samples`` without a random
        parameter, or an invalid base; the message names the parameter.

    Examples
    --------
    >>> spec = sweep_spec({"parameter": [
    ...     {"name": "compensator.observer_pole", "values": [-100, -200]},
    ...     {"name": "planner.method", "values": ["proposed", "conventional"]}]})
    >>> len(spec), spec.parameter_columns
    (4, ('compensator.observer_pole_rad_per_s', 'planner.method'))
    """
    if not isinstance(data, dict):
        raise SweepError(f"sweep spec must be a table, got {type(data).__name__}")
    for key in data:
        if key not in _SPEC_KEYS:
            raise SweepError(f"unknown sweep spec key {key!r} (known: {', '.join(_SPEC_KEYS)})")
    cfg = _parse_base(data.get("base"), base, root)
    params = data.get("parameter")
    if params is None or (isinstance(params, list) and not params):
        raise SweepError("sweep spec has no [[parameter]] to vary")
    if not isinstance(params, list):
        raise SweepError(f"parameter must be a list of tables ([[parameter]]), got {params!r}")
    parsed = tuple(_parse_parameter(i, p) for i, p in enumerate(params))
    seen = {}
    for p in parsed:
        for target in _targets(p):
            if target in seen:
                raise SweepError(
                    f"parameter {p.name!r} sets {target} that parameter {seen[target]!r} "
                    "already sets"
                )
            seen[target] = p.name
    has_random = any(p.random for p in parsed)
    samples, seed = data.get("samples"), data.get("seed")
    if samples is not None:
        if not (isinstance(samples, int) and not isinstance(samples, bool)):
            raise SweepError(f"samples must be an integer >= 1, got {samples!r}")
        if samples < 1:
            raise SweepError(f"samples must be >= 1, got {samples!r}")
        if not has_random:
            raise SweepError("samples is given but no parameter is random (uniform/normal)")
    if seed is not None:
        if not (isinstance(seed, int) and not isinstance(seed, bool)) or seed < 0:
            raise SweepError(f"seed must be an integer >= 0, got {seed!r}")
        if not has_random:
            raise SweepError("seed is given but no parameter is random (uniform/normal)")
    if has_random:
        first = next(p.name for p in parsed if p.random)
        if samples is None:
            raise SweepError(f"parameter {first!r} is random: give samples = N (N >= 1)")
        if seed is None:
            raise SweepError(f"parameter {first!r} is random: give seed = an integer >= 0")
    source = "<dict>" if root is None else str(root)
    return SweepSpec(cfg, parsed, samples or 0, seed, source)


def _targets(p: Parameter):
    if p.name == "compensator.regulator_poles":
        return ("compensator.mu1", "compensator.mu2")
    if SWEEPABLE[p.name][0] == "vec3":
        return tuple(f"{p.name}[{j}]" for j in ((p.joint,) if p.joint else (1, 2, 3)))
    return (p.name,)


def _parse_base(value, base, root) -> Config:
    if value is not None and base is not None:
        raise SweepError("give the base configuration either in the spec (base) or as base=")
    if base is not None:
        if not isinstance(base, Config):
            raise SweepError(f"base must be a Config, got {type(base).__name__}")
        return base
    if value is None:
        return default_config()
    try:
        if isinstance(value, str):
            path = Path(value)
            if not path.is_absolute():
                path = Path(root or ".") / path
            return load_config(path)
        if isinstance(value, dict):
            return config_from_dict(value)
    except ConfigError as exc:
        raise SweepError(f"base: {exc}") from None
    raise SweepError(f"base must be a file name or a table of configuration tables, got {value!r}")


def load_sweep_spec(path) -> SweepSpec:
    """Read a sweep specification from a TOML file.

    Parameters
    ----------
    path : str or os.PathLike
        The spec file; a ``base = "..."`` file name in it is relative to the
        spec file's folder.

    Returns
    -------
    SweepSpec

    Raises
    ------
    SweepError
        If the file is missing, not TOML, or invalid (see :func:`sweep_spec`).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SweepError(f"sweep spec not found: {str(path)!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"cannot read sweep spec {str(path)!r}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{str(path)!r} is not valid TOML: {exc}") from None
    spec = sweep_spec(data, root=path.parent)
    return SweepSpec(spec.base, spec.parameters, spec.samples, spec.seed, str(path))


# --------------------------------------------------------------------------- one setting


def setting_config(setting: Setting) -> Config:
    """Return the configuration of one setting (the base with the parameters applied).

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


def _current(config: Config, name: str):
    table, key = name.split(".")
    if table in ("robot", "servo") and key != "elbow":
        return getattr(config.robot, key)
    if table == "real_servo":
        return getattr(config.real_robot or config.robot, key)
    if name == "compensator.observer_pole":
        return config.poles.gamma
    if name in ("compensator.mu1", "compensator.mu2", "compensator.regulator_poles"):
        return config.poles.mu1 if name != "compensator.mu2" else config.poles.mu2
    if table == "planner" and key not in ("method", "accel_headroom"):
        return getattr(config.planner, key)
    return None  # choices: never relative


def _apply(config: Config, changes) -> Config:
    data: dict = {}
    for p, value in changes:
        table, key = p.name.split(".")
        kind = SWEEPABLE[p.name][0]
        cur = _current(config, p.name)
        if kind == "vec3":
            vec = list(data.get(table, {}).get(key, cur))
            joints = [p.joint - 1] if p.joint else [0, 1, 2]
            vals = value if isinstance(value, tuple) else (value,) * 3
            for j in joints:
                x = vals[j] if len(joints) == 3 else vals[0]
                vec[j] = float(cur[j] * x if p.relative else x)
            data.setdefault(table, {})[key] = vec
            continue
        if p.relative:
            if isinstance(cur, complex):
                raise ConfigError(f"{p.name}: relative values need real regulator poles")
            value = cur * value
        if table == "compensator" and key in ("mu1", "mu2", "regulator_poles"):
            mus = list(data.get("compensator", {}).get("regulator_poles", _mus(config)))
            if key != "mu2":
                mus[0] = value
            if key != "mu1":
                mus[1] = value
            data.setdefault("compensator", {})["regulator_poles"] = mus
            continue
        data.setdefault(table, {})[key] = value
    return config_from_dict(data, config)


def _mus(config):
    mu1, mu2 = config.poles.mu1, config.poles.mu2
    if isinstance(mu1, complex) or isinstance(mu2, complex):
        raise ConfigError("compensator.mu1/mu2: the base has complex regulator poles")
    return [mu1, mu2]


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def evaluate_setting(setting: Setting) -> dict:
    """Run the pipeline for one setting and return its row (the per-setting work of a sweep).

    A pure function of ``setting``: serial, process-parallel and Dask runs
    call it alike.  Any exception becomes an error row; warnings are
    recorded in the row, never raised.

    Parameters
    ----------
    setting : Setting
        From :meth:`SweepSpec.settings`.

    Returns
    -------
    dict
        Column -> value, keys as in :attr:`SweepSpec.columns` (without a
        ``sample`` key for pure grids): ``status`` is ``"ok"`` or
        ``"error"``; metrics are floats (``nan`` where undefined or on
        error), ``feasible`` a bool.

    See Also
    --------
    mk3s_control.experiment.run_experiment : the pipeline run per setting.
    """
    from .experiment import run_experiment

    row = {"id": setting.id, "index": setting.index, **dict(setting.values)}
    metrics = dict.fromkeys(METRIC_COLUMNS, float("nan"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            config = setting_config(setting)
            m = run_experiment(config).metrics
        except Exception as exc:  # noqa: BLE001 - a failed setting is a row, not a crash
            row.update(status="error", **metrics, feasible=False)
            row["error"] = _one_line(f"{type(exc).__name__}: {exc}")
        else:
            d = m.to_dict()
            for key in ("max_accel_over_limit", "max_demand_over_limit", "saturated_fraction"):
                for j, x in zip(_J, d.pop(key), strict=True):
                    d[f"{key}_{j}"] = x
            d["saturation_interval_count"] = len(d.pop("saturation_intervals"))
            d["tolerance_m"] = config.planner.tolerance
            for key in METRIC_COLUMNS:
                metrics[key] = float("nan") if d[key] is None else float(d[key])
            feasible = max(m.max_demand_over_limit) <= 1.0 and (
                m.max_contour_error_m <= config.planner.tolerance
            )
            row.update(status="ok", **metrics, feasible=bool(feasible), error="")
    msgs = dict.fromkeys(_one_line(f"{w.category.__name__}: {w.message}") for w in caught)
    row["warnings"] = "; ".join(msgs)
    return row


# --------------------------------------------------------------------------- CSV rows


def _cell(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def _row_line(row: dict, columns) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_cell(row.get(c, "")) for c in columns])
    return buf.getvalue()


def _parse_value(col: str, text: str):
    if col in ("index", "sample"):
        return int(text)
    if col in METRIC_COLUMNS:
        return float(text) if text else float("nan")
    if col == "feasible":
        return text == "true"
    if col in ("id", "status", "error", "warnings"):
        return text
    try:
        return float(text)
    except ValueError:
        return text


def _parse_lines(text: str, columns):
    """Parse results.csv text: (rows in file order, number of dropped lines)."""
    lines = text.split("\n")
    dropped = 0
    if lines[-1] != "":
        dropped = 1  # a truncated last line (no newline) is dropped
    lines.pop()
    if not lines:
        return None, [], dropped
    header = next(csv.reader([lines[0]]))
    rows = []
    for line in lines[1:]:
        try:
            cells = next(csv.reader([line]))
        except (csv.Error, StopIteration):
            dropped += 1
            continue
        if len(cells) != len(header) or (columns is not None and header != list(columns)):
            dropped += 1
            continue
        try:
            row = {c: _parse_value(c, x) for c, x in zip(header, cells, strict=True)}
        except ValueError:
            dropped += 1
            continue
        if row["status"] not in ("ok", "error"):
            dropped += 1
            continue
        rows.append(row)
    return header, rows, dropped


def read_results(path) -> list:
    """Read a sweep's ``results.csv`` (a truncated last line is dropped).

    Parameters
    ----------
    path : str or os.PathLike
        ``results.csv`` or the sweep's output directory.

    Returns
    -------
    list of dict
        One dict per row, in file order: numbers as float (metrics ``nan``
        where empty), ``index`` and ``sample`` as int, ``feasible`` as bool.
    """
    path = Path(path)
    if path.is_dir():
        path = path / _RESULTS
    _, rows, _ = _parse_lines(path.read_text(encoding="utf-8"), None)
    return rows


def _append(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]
    os.fsync(fd)


# --------------------------------------------------------------------------- result


@dataclass(frozen=True, eq=False)
class SweepResult:
    """The table of a sweep: one row per setting, plain Python types.

    Attributes
    ----------
    spec : SweepSpec
        The sweep.
    rows : tuple of dict
        One dict per setting done, in setting order (see :func:`evaluate_setting`).
    output : pathlib.Path or None
        The output directory, ``None`` for an in-memory sweep.
    new : int
        Settings computed in this call (the others were resumed from ``output``).
    """

    spec: SweepSpec
    rows: tuple
    output: Path | None = None
    new: int = 0

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def columns(self) -> tuple:
        """Column names (as in ``results.csv``)."""
        return self.spec.columns

    def column(self, name: str) -> np.ndarray:
        """Return one column as an array (float for numbers, str otherwise).

        Parameters
        ----------
        name : str
            A column name, e.g. ``"max_contour_error_m"``.

        Returns
        -------
        ndarray, shape (len(self),)
        """
        if name not in self.columns:
            raise ParameterError(f"no column {name!r} (columns: {', '.join(self.columns)})")
        vals = [r.get(name) for r in self.rows]
        if name == "feasible":
            return np.array(vals, dtype=bool)
        if all(v is None or _is_num(v) for v in vals):
            return np.array([np.nan if v is None else v for v in vals], dtype=float)
        return np.array([str(v) for v in vals])

    def to_array(self) -> np.ndarray:
        """Return the table as a numpy structured array (one field per column).

        Returns
        -------
        ndarray, shape (len(self),)
            Numeric columns as float64, ``feasible`` as bool, text as str.
        """
        cols = [(c, self.column(c)) for c in self.columns]
        dtype = [(c, a.dtype) for c, a in cols]
        out = np.empty(len(self.rows), dtype=dtype)
        for c, a in cols:
            out[c] = a
        return out

    def ok(self) -> list:
        """Rows that ran (``status == "ok"``)."""
        return [r for r in self.rows if r["status"] == "ok"]

    def errors(self) -> list:
        """Rows that failed (``status == "error"``)."""
        return [r for r in self.rows if r["status"] == "error"]

    def best(self, n: int = 1) -> list:
        """Return the best settings: feasible, then smallest motion time and contour error.

        Parameters
        ----------
        n : int, default 1
            How many.

        Returns
        -------
        list of dict
            At most ``n`` rows, best first; empty if no setting is feasible.
        """
        feas = [r for r in self.rows if r["feasible"]]
        feas.sort(key=lambda r: (r["motion_time_s"], r["max_contour_error_m"], r["index"]))
        return feas[:n]

    def by_grid_point(self) -> list:
        """Summarise the random draws of each grid point (robustness over the samples).

        Returns
        -------
        list of dict
            One dict per grid point, in setting order: the grid parameters'
            columns, ``settings``, ``failed``, ``feasible_fraction``,
            ``median_max_contour_error_m``, ``worst_max_contour_error_m``,
            ``worst_saturated_fraction`` (largest over joints and draws),
            ``max_motion_time_s`` (``nan`` where nothing ran).
        """
        cols = [c for p in self.spec.parameters if not p.random for c in p.columns]
        groups: dict = {}
        for r in self.rows:
            groups.setdefault(tuple(r[c] for c in cols), []).append(r)
        out = []
        for key, rows in groups.items():
            ok = [r for r in rows if r["status"] == "ok"]
            err = np.array([r["max_contour_error_m"] for r in ok])
            sat = [r[f"saturated_fraction_{j}"] for r in ok for j in _J]
            out.append(
                {
                    **dict(zip(cols, key, strict=True)),
                    "settings": len(rows),
                    "failed": len(rows) - len(ok),
                    "feasible_fraction": sum(r["feasible"] for r in rows) / len(rows),
                    "median_max_contour_error_m": float(np.median(err)) if ok else math.nan,
                    "worst_max_contour_error_m": float(err.max()) if ok else math.nan,
                    "worst_saturated_fraction": float(max(sat)) if ok else math.nan,
                    "max_motion_time_s": max(r["motion_time_s"] for r in ok) if ok else math.nan,
                }
            )
        return out

    def plot(self):
        """Plot the metrics against the varied parameters.

        Returns
        -------
        list of matplotlib.figure.Figure
            See :func:`mk3s_control.sweep_plots.plot_sweep`.
        """
        from .sweep_plots import plot_sweep

        return plot_sweep(self)


# --------------------------------------------------------------------------- run


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _check_output(out: Path, spec: SweepSpec, force: bool):
    """Return (rows already done, results text needs rewrite); writes nothing."""
    if out.exists() and not out.is_dir():
        raise SweepError(f"output path exists and is not a directory: {str(out)!r}")
    if not out.exists():
        return [], False
    fp = out / _FINGERPRINT
    if not fp.exists():
        if any(out.iterdir()) and not force:
            raise SweepError(
                f"output directory {str(out)!r} is not empty and holds no sweep "
                f"({_FINGERPRINT} missing); use --force to write into it"
            )
        return [], False
    try:
        old = json.loads(fp.read_text(encoding="utf-8")).get("fingerprint")
    except (OSError, ValueError, AttributeError):
        old = None
    if old != spec.fingerprint:
        if not force:
            raise SweepError(
                f"{str(out)!r} holds results of a different sweep spec (fingerprint {old} "
                f"!= {spec.fingerprint}); use --force to discard them"
            )
        return [], False
    res = out / _RESULTS
    if not res.exists():
        return [], False
    header, rows, dropped = _parse_lines(res.read_text(encoding="utf-8"), spec.columns)
    if header is not None and header != list(spec.columns):
        if not force:
            raise SweepError(
                f"{str(res)!r} has other columns than this sweep writes; use --force to discard it"
            )
        return [], False
    ids = {s.id for s in spec.settings()}
    unique = {}
    for r in rows:
        if r["id"] in ids:
            unique.setdefault(r["id"], r)
    return list(unique.values()), dropped > 0 or len(unique) != len(rows)


def _connect(scheduler, timeout):
    try:
        from distributed import Client
    except ImportError:
        raise SweepError(
            "--scheduler needs Dask: pip install 'mk3s_control[dask]' "
            "(dask[distributed] >= 2023.1)"
        ) from None
    try:
        return Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise SweepError(
            f"cannot reach the Dask scheduler at {scheduler!r} within {timeout:g} s: "
            f"{_one_line(exc)}"
        ) from None


def _worker_init():  # pragma: no cover - runs in the worker processes
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is handled by the parent


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _one_blas_thread():
    """Let spawned workers inherit one BLAS/OpenMP thread each (unless the user set them).

    N workers with multi-threaded BLAS each oversubscribe the cores; measured
    on 2 cores, two such workers were slower than one process.  Dask's
    workers limit the threads the same way.
    """
    added = [k for k in _THREAD_VARS if k not in os.environ]
    for k in added:
        os.environ[k] = "1"
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _iterate(todo, workers, client):
    """Yield rows of ``todo`` as they finish (any order)."""
    if client is not None:
        from distributed import as_completed

        futures = client.map(evaluate_setting, todo, key=[f"mk3s-sweep-{s.id}" for s in todo])
        try:
            for fut in as_completed(futures):
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker
                    raise SweepError(
                        f"a Dask task failed ({_one_line(exc)}); the settings finished so far "
                        "are kept, rerun to resume"
                    ) from None
                yield row
        finally:
            client.cancel([f for f in futures if not f.done()])
        return
    if workers == 1:
        for s in todo:
            yield evaluate_setting(s)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
    )
    finished = False
    try:
        with _one_blas_thread():  # the workers are spawned while submitting
            futures = [pool.submit(evaluate_setting, s) for s in todo]
        for fut in as_completed(futures):
            try:
                row = fut.result()
            except BrokenProcessPool:
                raise SweepError(
                    "a worker process died; the settings finished so far are kept, rerun to resume"
                ) from None
            yield row
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            _stop_pool(pool)


def _stop_pool(pool) -> None:
    """Stop a process pool at once (Ctrl-C or an error): cancel the queue, end the workers.

    A graceful ``shutdown(wait=True)`` after a KeyboardInterrupt in the
    middle of ``as_completed`` was seen to hang at exit, joining workers
    that never got their stop signal; the workers only ever compute pure
    settings, so ending them loses nothing that was recorded.
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)


def run_sweep(
    spec,
    output=None,
    *,
    workers: int | None = 1,
    scheduler=None,
    client=None,
    force: bool = False,
    progress: bool = False,
    connect_timeout: float = 5.0,
    summary: bool = True,
) -> SweepResult:
    """Run every setting of a sweep; optionally write (and resume) ``output``.

    Parameters
    ----------
    spec : SweepSpec, dict, str or os.PathLike
        The sweep; a dict goes through :func:`sweep_spec`, a path through
        :func:`load_sweep_spec`.
    output : str or os.PathLike, optional
        Directory for ``results.csv``, ``sweep.json`` and ``summary.pdf``;
        settings already in it are skipped (resume).  ``None``: in memory.
    workers : int or None, default 1
        Local processes; 1 runs in this process, ``None`` uses the cores
        available.  Ignored with ``scheduler`` or ``client``.
    scheduler : str, optional
        Address of a Dask distributed scheduler, e.g. ``"tcp://host:8786"``.
    client : distributed.Client, optional
        An existing Dask client (not closed here); not with ``scheduler``.
    force : bool, default False
        Discard results in ``output`` that belong to another spec.
    progress : bool, default False
        Show a tqdm progress bar on stderr (settings done, rate, time left).
    connect_timeout : float, default 5.0
        Seconds to wait for the Dask scheduler.
    summary : bool, default True
        Write ``summary.pdf`` when every setting is done.

    Returns
    -------
    SweepResult
        All settings done, in setting order.

    Raises
    ------
    SweepError
        For a bad spec or option, an unreachable scheduler, or an output
        directory holding another spec's results (nothing is written then).
    SweepInterrupted
        On Ctrl-C, after ``results.csv`` was made consistent.
    """
    if isinstance(spec, dict):
        spec = sweep_spec(spec)
    elif isinstance(spec, (str, os.PathLike)):
        spec = load_sweep_spec(spec)
    if not isinstance(spec, SweepSpec):
        raise SweepError(f"spec must be a SweepSpec, dict or path, got {type(spec).__name__}")
    if scheduler is not None and client is not None:
        raise SweepError("give either scheduler or client, not both")
    if workers is None:
        workers = _default_workers()
    if not (isinstance(workers, int) and not isinstance(workers, bool)) or workers < 1:
        raise SweepError(f"workers must be an integer >= 1, got {workers!r}")
    if not (_is_num(connect_timeout) and connect_timeout > 0):
        raise SweepError(
            f"connect_timeout must be a positive number of s, got {connect_timeout!r}"
        )
    settings = spec.settings()
    out = None if output is None else Path(output)
    done_rows, rewrite = ([], False) if out is None else _check_output(out, spec, force)
    own_client = False
    if scheduler is not None:
        client = _connect(scheduler, connect_timeout)
        own_client = True
    try:
        return _run(spec, settings, out, done_rows, rewrite, workers, client, progress, summary)
    finally:
        if own_client:
            client.close()


def _run(spec, settings, out, done_rows, rewrite, workers, client, progress, summary):
    columns = spec.columns
    done = {r["id"]: r for r in done_rows}
    fd = None
    res_path = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        meta = {
            "fingerprint": spec.fingerprint,
            "settings": len(settings),
            "spec": spec.normalized(),
        }
        atomic_write_text(out / _FINGERPRINT, json.dumps(meta, indent=2) + "\n")
        res_path = out / _RESULTS
        if rewrite or not done or not res_path.exists():
            _write_sorted(res_path, done.values(), columns)
        fd = os.open(res_path, os.O_WRONLY | os.O_APPEND)
    todo = [s for s in settings if s.id not in done]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=len(settings),
            initial=len(settings) - len(todo),
            unit="setting",
            desc="sweep",
            file=sys.stderr,
            dynamic_ncols=True,
        )
    n_new = 0
    complete = False
    try:
        if todo:
            if out is not None and (out / _SUMMARY).exists():
                (out / _SUMMARY).unlink()  # rewritten when every setting is done
            rows_in = _iterate(todo, workers, client)
            try:
                for row in rows_in:
                    line = _row_line(row, columns)
                    if fd is not None:
                        _append(fd, line.encode("utf-8"))
                    done[row["id"]] = _canonical(line, columns)
                    n_new += 1
                    if bar is not None:
                        bar.update(1)
            finally:
                rows_in.close()  # stops the workers at once on Ctrl-C or an error
        complete = True
    except KeyboardInterrupt:
        raise SweepInterrupted(len(done), len(settings), res_path) from None
    finally:
        if bar is not None:
            bar.close()
        if fd is not None:
            os.close(fd)
            _write_sorted(res_path, done.values(), columns)
    rows = tuple(sorted(done.values(), key=lambda r: r["index"]))
    result = SweepResult(spec=spec, rows=rows, output=out, new=n_new)
    if complete and out is not None and summary:
        from .sweep_plots import write_summary

        write_summary(result, out / _SUMMARY)
    return result


def _canonical(line: str, columns) -> dict:
    """Parse a row as it reads back from results.csv (so fresh and resumed rows are alike)."""
    cells = next(csv.reader([line]))
    return {c: _parse_value(c, x) for c, x in zip(columns, cells, strict=True)}


def _write_sorted(path: Path, rows, columns) -> None:
    ordered = sorted(rows, key=lambda r: r["index"])
    text = _row_line(dict(zip(columns, columns, strict=True)), columns)
    text += "".join(_row_line(r, columns) for r in ordered)
    atomic_write_text(path, text)
