"""Reading sweep specifications: TOML or plain data -> a validated :class:`SweepSpec`.

See :mod:`mk3s_control.sweep` for the format.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from mk3s_control.closedloop.limits import check_settings
from mk3s_control.config import (
    Config,
    ConfigError,
    config_from_dict,
    default_config,
    load_config,
    tomllib,
)
from mk3s_control.config.schema import is_real, normalize
from mk3s_control.sweep.spec import ALIASES, SWEEPABLE, Parameter, SweepError, SweepSpec

__all__ = ["load_sweep_spec", "sweep_spec"]

_PARAM_KEYS = ("name", "joint", "relative", "values", "linspace", "uniform", "normal")
_FORMS = ("values", "linspace", "uniform", "normal")
_SPEC_KEYS = ("base", "samples", "seed", "parameter")


def _finite_num(label, x, what="a finite number"):
    if not (is_real(x) and math.isfinite(x)):
        raise SweepError(f"{label} must be {what}, got {x!r}")
    return float(x)


def _parse_parameter(i: int, body, max_settings=None) -> Parameter:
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
    k = SWEEPABLE[name]
    joint = body.get("joint")
    if joint is not None:
        if not k.per_joint:
            raise SweepError(f"{where}: joint is only for per-joint keys, {name} has one value")
        if not (isinstance(joint, int) and not isinstance(joint, bool) and 1 <= joint <= 3):
            raise SweepError(f"{where}: joint must be 1, 2 or 3, got {joint!r}")
    relative = body.get("relative", False)
    if not isinstance(relative, bool):
        raise SweepError(f"{where}: relative must be true or false, got {relative!r}")
    if relative and not k.numeric:
        raise SweepError(f"{where}: relative = true needs a numeric key, {name} is a {k.kind}")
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
        vals = [_grid_value(where, k, x, joint, relative) for x in arg]
        if any(isinstance(v, tuple) for v in vals) and k.width > 1:
            vals = [v if isinstance(v, tuple) else (v,) * k.width for v in vals]
        if len(set(vals)) != len(vals):
            raise SweepError(f"{where}: values has duplicates: {list(arg)!r}")
        return Parameter(name, "values", tuple(vals), joint, relative)
    if not k.numeric:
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
        check_settings(num, max_settings, f"values in {where}'s linspace")
        if num > 1 and start == stop:
            raise SweepError(f"{where}: linspace start == stop repeats one value {num} times")
        grid = tuple(float(x) for x in np.linspace(start, stop, num))
        return Parameter(name, "values", grid, joint, relative)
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


def _grid_value(where, k, x, joint, relative):
    """One grid value, checked as the configuration checks the key (factors: finite numbers)."""
    if relative:
        if isinstance(x, list) and joint is None and k.width > 1 and len(x) == k.width:
            return tuple(_finite_num(f"{where}: factor", v) for v in x)
        return _finite_num(f"{where}: value", x, "a finite number (a factor)")
    try:
        if joint is not None or (k.width > 1 and is_real(x) and k.kind != "vector"):
            # one joint, or a scalar for all joints (mu1 = mu2 for the regulator poles); a
            # vector (x, y, z) has no such shorthand
            if not is_real(x):
                raise SweepError(f"{where}: a value for joint {joint} is one number, got {x!r}")
            return normalize(k, [x] * k.width)[0]
        return normalize(k, x)
    except ConfigError as exc:
        raise SweepError(f"{where}: {exc}") from None


def sweep_spec(
    data: dict,
    *,
    base: Config | None = None,
    root: str | os.PathLike[str] | None = None,
    max_settings: int | None = None,
) -> SweepSpec:
    """Build a :class:`SweepSpec` from parsed TOML or a plain dict.

    Parameters
    ----------
    data : dict
        Keys ``parameter`` (list of tables), optionally ``base`` (a file
        name or a table of configuration tables), ``samples`` and ``seed``;
        see :mod:`mk3s_control.sweep`.
    base : Config, optional
        Base configuration from Python; not together with ``data["base"]``.
        Default: ``data["base"]``, else the chapter's experiment.
    root : str or os.PathLike, optional
        Folder that a ``base`` file name is relative to (default: the
        current directory).
    max_settings : int, optional
        Limit on the settings (default
        :data:`~mk3s_control.closedloop.limits.DEFAULT_MAX_SETTINGS`), checked before
        any grid or draw is made.

    Returns
    -------
    SweepSpec

    Raises
    ------
    SweepError
        For an unknown key or parameter, a value the configuration refuses,
        an empty grid, a random parameter without ``samples >= 1`` and
        ``seed``, ``samples`` without a random parameter, or an invalid
        base; the message names the parameter.
    LimitError
        For more settings than ``max_settings``.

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
    return _sweep_spec(data, base, root, max_settings)


def _sweep_spec(data, base, root, max_settings):
    cfg = _parse_base(data.get("base"), base, root)
    params = data.get("parameter")
    if params is None or (isinstance(params, list) and not params):
        raise SweepError("sweep spec has no [[parameter]] to vary")
    if not isinstance(params, list):
        raise SweepError(f"parameter must be a list of tables ([[parameter]]), got {params!r}")
    parsed = tuple(_parse_parameter(i, p, max_settings) for i, p in enumerate(params))
    seen: dict[str, str] = {}
    for p in parsed:
        for target in _targets(p):
            if target in seen:
                raise SweepError(
                    f"parameter {p.name!r} sets {target} that parameter {seen[target]!r} "
                    "already sets"
                )
            seen[target] = p.name
        if p.relative:
            _check_relative_base(p, cfg)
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
    n_grid = math.prod(len(p.args) for p in parsed if not p.random)
    check_settings(n_grid * max(samples or 0, 1), max_settings)
    source = "<dict>" if root is None else str(root)
    return SweepSpec(cfg, parsed, samples or 0, seed, source)


def _targets(p: Parameter):
    if p.name in ALIASES:
        return (p.name,)
    if p.key.kind == "pair":
        return tuple(ALIASES)
    if p.key.per_joint:
        return tuple(f"{p.name}[{j}]" for j in ((p.joint,) if p.joint else (1, 2, 3)))
    return (p.name,)


def _check_relative_base(p: Parameter, cfg: Config) -> None:
    target, _ = ALIASES.get(p.name, (p.name, None))
    value = cfg.get_key(target)
    if any(not is_real(v) for v in (value if isinstance(value, tuple) else (value,))):
        raise SweepError(
            f"parameter {p.name!r}: relative = true needs real numbers in the base, "
            f"{target} is {value!r}"
        )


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


def load_sweep_spec(path: str | os.PathLike[str], *, max_settings: int | None = None) -> SweepSpec:
    """Read a sweep specification from a TOML file.

    Parameters
    ----------
    path : str or os.PathLike
        The spec file; a ``base = "..."`` file name in it is relative to the
        spec file's folder.
    max_settings : int, keyword-only, optional
        Limit on the settings (see :func:`sweep_spec`).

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
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark is not TOML
    except FileNotFoundError:
        raise SweepError(f"sweep spec not found: {str(path)!r}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"cannot read sweep spec {str(path)!r}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{str(path)!r} is not valid TOML: {exc}") from None
    spec = sweep_spec(data, root=path.parent, max_settings=max_settings)
    return SweepSpec(spec.base, spec.parameters, spec.samples, spec.seed, str(path))
