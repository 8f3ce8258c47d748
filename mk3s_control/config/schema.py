"""The configuration schema: one :class:`Key` of metadata per TOML key, and the checks it drives.

A configuration table is a frozen dataclass made by :func:`table`; each of
its fields is declared with :func:`key`, whose metadata (kind of value,
unit, one-line comment, choices, bounds, whether per joint, sweepable, an
assumption of ours) is everything the loader, the TOML writer, the sweep
and the configuration reference need to know about it.  :func:`normalize`
checks one value against its key and returns it in canonical form (floats,
tuples), or raises :class:`ConfigError` naming ``table.key`` in one line.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from mk3s_control.exceptions import ParameterError

T = TypeVar("T")

if TYPE_CHECKING:  # PEP 681: tells a checker that table() makes dataclasses (runtime: no-op)
    from typing_extensions import dataclass_transform
else:

    def dataclass_transform(**kwargs):
        return lambda func: func


__all__ = [
    "AT_LEAST_ONE",
    "KINDS",
    "NEGATIVE",
    "NON_NEGATIVE",
    "OPEN_UNIT",
    "UNIT_FROM_ZERO",
    "POSITIVE",
    "Bound",
    "ConfigError",
    "Key",
    "describe",
    "is_real",
    "key",
    "normalize",
    "show",
    "table",
    "table_keys",
    "unit_suffix",
]

#: Kinds of value: a number (possibly with named modes such as "auto"), one
#: number per joint (a number or a list of 3), one of a few strings, a pair of
#: poles (a list of 2 numbers; complex-conjugate from Python), a list of points,
#: a file name (a string; None: no file), a flag (true or false), a vector of 3
#: numbers (x, y, z; not per joint).
KINDS = ("number", "per_joint", "choice", "pair", "points", "file", "flag", "vector")

_UNIT_SUFFIX = {
    "": "",
    "-": "",
    "m": "m",
    "s": "s",
    "m/s": "m_per_s",
    "1/s": "per_s",
    "rad/s": "rad_per_s",
    "rad/s^2": "rad_per_s2",
    "rev/min": "rpm",
    "rad": "rad",
    "deg": "deg",
    "samples": "samples",
}


class ConfigError(ParameterError):
    """A configuration file or value is invalid (the message names the key as ``table.key``)."""


@dataclass(frozen=True)
class Bound:
    """An interval of allowed numbers (always finite).

    Parameters
    ----------
    low, high : float
        Ends of the interval (``-inf`` / ``inf`` for none).
    closed_low, closed_high : bool
        Whether each end belongs to the interval.
    """

    low: float = -math.inf
    high: float = math.inf
    closed_low: bool = False
    closed_high: bool = False

    def __contains__(self, x: float) -> bool:
        """Whether the real number ``x`` lies in the interval."""
        above = x >= self.low if self.closed_low else x > self.low
        below = x <= self.high if self.closed_high else x < self.high
        return bool(above and below)

    @property
    def text(self) -> str:
        """The interval in words for messages, e.g. ``"> 0"`` or ``"in (0, 1)"``."""
        if math.isinf(self.high):
            return f"{'>=' if self.closed_low else '>'} {self.low:g}"
        if math.isinf(self.low):
            return f"{'<=' if self.closed_high else '<'} {self.high:g}"
        left, right = "[" if self.closed_low else "(", "]" if self.closed_high else ")"
        return f"in {left}{self.low:g}, {self.high:g}{right}"


POSITIVE = Bound(0.0)
NON_NEGATIVE = Bound(0.0, closed_low=True)
NEGATIVE = Bound(high=0.0)
AT_LEAST_ONE = Bound(1.0, closed_low=True)
OPEN_UNIT = Bound(0.0, 1.0)
UNIT_FROM_ZERO = Bound(0.0, 1.0, closed_low=True)
UNIT_FROM_ZERO = Bound(0.0, 1.0, closed_low=True)


@dataclass(frozen=True)
class Key:
    """Metadata of one configuration key (one field of a table dataclass).

    Parameters
    ----------
    kind : {"number", "per_joint", "choice", "pair", "points", "file", "flag", "vector"}
        What the value is (see :data:`KINDS`).
    unit : str
        SI unit as printed, e.g. ``"m/s"``; ``"-"`` for a pure number,
        ``""`` for strings and modes.
    doc : str
        One-line description (the TOML comment and the reference).
    bound : Bound, optional
        Allowed numbers (kinds number, per_joint, vector; pair: the real parts).
    choices : tuple of str
        The allowed strings of a ``choice``; for a number, named modes
        allowed besides numbers (e.g. ``("auto", "none")``).
    fallback : str
        ``table.key`` whose value this key takes when it is ``None`` (left
        out); ``""``: the key always has a value.
    sweepable : bool
        Whether a sweep may vary it.
    assumption : bool
        The default is ours, not the chapter's.
    integer : bool
        The numbers must be whole (kinds number and per_joint); they are
        returned as ``int``.
    table, name : str
        Filled in by :func:`table`: the TOML table and key.
    """

    kind: str
    unit: str
    doc: str
    bound: Bound | None = None
    choices: tuple = ()
    fallback: str = ""
    sweepable: bool = True
    assumption: bool = False
    integer: bool = False
    table: str = ""
    name: str = ""

    @property
    def path(self) -> str:
        """``table.key``, as in messages and sweeps."""
        return f"{self.table}.{self.name}"

    @property
    def per_joint(self) -> bool:
        """Whether the value is one number per joint (a scalar applies to all three)."""
        return self.kind == "per_joint"

    @property
    def numeric(self) -> bool:
        """Whether the value is made of numbers (so it can be drawn or scaled)."""
        return self.kind in ("number", "per_joint", "pair", "vector")

    @property
    def width(self) -> int:
        """Numbers in a full value: 3 per joint or in a vector, 2 for a pair, else 1."""
        return {"per_joint": 3, "pair": 2, "vector": 3}.get(self.kind, 1)

    @property
    def labels(self) -> tuple:
        """Names of the entries of a vector value (``j1..j3``, ``mu1, mu2``, ``x, y, z``)."""
        return {
            "per_joint": ("j1", "j2", "j3"),
            "pair": ("mu1", "mu2"),
            "vector": ("x", "y", "z"),
        }.get(self.kind, ())

    @property
    def suffix(self) -> str:
        """Unit suffix of a column name, e.g. ``"m_per_s"`` (see :func:`unit_suffix`)."""
        return unit_suffix(self.unit)


def unit_suffix(unit: str) -> str:
    """Return the column-name suffix of a unit (``"rad/s^2"`` -> ``"rad_per_s2"``).

    Parameters
    ----------
    unit : str
        A unit used by the schema.

    Returns
    -------
    str
        ASCII suffix for names such as ``planner.tolerance_m``; ``""`` for
        dimensionless values.
    """
    try:
        return _UNIT_SUFFIX[unit]
    except KeyError:
        raise ConfigError(f"no column suffix for unit {unit!r}; add it to the schema") from None


# Any, as dataclasses.field's own annotation: the tables declare ``name: float = key(...)``
def key(default: object, kind: str, unit: str, doc: str, **meta: Any) -> Any:
    """Declare a configuration key: a dataclass field carrying its :class:`Key` metadata.

    Parameters
    ----------
    default : object
        The default value, in canonical form (floats, tuples; ``None`` for
        a key with a ``fallback``).
    kind : str
        One of :data:`KINDS`.
    unit : str
        Its SI unit (``"-"`` if none).
    doc : str
        One-line description.
    **meta
        Further :class:`Key` fields (``bound``, ``choices``, ``fallback``,
        ``sweepable``, ``assumption``).

    Returns
    -------
    dataclasses.Field
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    return dataclasses.field(default=default, metadata={"key": Key(kind, unit, doc, **meta)})


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field,))
def table(name: str) -> Callable[[type[T]], type[T]]:
    """Make a class a frozen, validated configuration table named ``name``.

    The fields must be declared with :func:`key`.  The table validates and
    normalizes every field at construction (:func:`normalize`), then runs the
    class's ``check(self)`` method, if it has one, for rules across its keys.
    A generated Parameters section is appended to the class docstring.

    Parameters
    ----------
    name : str
        The TOML table, e.g. ``"planner"``.

    Returns
    -------
    callable
        The class decorator.
    """

    def wrap(cls: type[T]) -> type[T]:
        def __post_init__(self):
            for k in self.KEYS.values():
                object.__setattr__(self, k.name, normalize(k, getattr(self, k.name)))
            check = getattr(self, "check", None)
            if check is not None:
                check()

        made: Any = cls  # Any: the attributes set here are not the class's declared ones
        made.__post_init__ = __post_init__  # before dataclass(), so that __init__ calls it
        made = dataclass(frozen=True)(made)
        made.TABLE = name
        made.KEYS = {
            f.name: dataclasses.replace(f.metadata["key"], table=name, name=f.name)
            for f in dataclasses.fields(made)
        }
        made.__doc__ = (made.__doc__ or "").rstrip() + "\n\n" + _parameters_section(made.KEYS)
        return made

    return wrap


def table_keys(cls: type | object) -> dict[str, Key]:
    """Return ``{key name: Key}`` of a table class made by :func:`table`, in TOML order.

    Parameters
    ----------
    cls : type
        A table class (or instance).

    Returns
    -------
    dict of str to Key
    """
    return cls.KEYS  # type: ignore[union-attr]  # table() sets KEYS on the class


def _parameters_section(keys) -> str:
    lines = ["    Parameters", "    ----------"]
    for k in keys.values():
        unit = f" [{k.unit}]" if k.unit not in ("", "-") else ""
        extra = " **Assumption**: not in the chapter." if k.assumption else ""
        fall = f" ``None``: the value of ``{k.fallback}``." if k.fallback else ""
        doc = k.doc[0].upper() + k.doc[1:]
        lines += [f"    {k.name} : {_type_text(k)}", f"        {doc}{unit}.{extra}{fall}"]
    return "\n".join(lines) + "\n"


def _type_text(k: Key) -> str:
    if k.kind == "choice":
        return "{" + ", ".join(f'"{c}"' for c in k.choices) + "}"
    if k.kind == "per_joint":
        text = "float or sequence of 3 float"
    elif k.kind == "pair":
        text = "sequence of 2 float or complex"
    elif k.kind == "points":
        text = "sequence of (x, y, z)"
    elif k.kind == "file":
        return "str or None"
    elif k.kind == "flag":
        text = "bool"
    elif k.kind == "vector":
        text = "sequence of 3 float"
    else:
        text = " or ".join([*(f'"{c}"' for c in k.choices), "float"])
    return text + (" or None" if k.fallback else "")


# --------------------------------------------------------------------------- checks


def show(value: object) -> str:
    """Return ``repr(value)`` on one line (for messages).

    Parameters
    ----------
    value : object
        Any value.

    Returns
    -------
    str
    """
    return " ".join(repr(value).split())


def describe(k: Key) -> str:
    """Describe the values a key accepts, as in its error message.

    Parameters
    ----------
    k : Key
        The key.

    Returns
    -------
    str
        E.g. ``'"auto", "none" or a number >= 1'``.
    """
    bound = f" {k.bound.text}" if k.bound is not None else ""
    noun = "a whole number" if k.integer else "a number"
    if k.kind == "choice":
        return _alternatives([f'"{c}"' for c in k.choices])
    if k.kind == "number":
        return _alternatives([*(f'"{c}"' for c in k.choices), f"{noun}{bound}"])
    if k.kind == "per_joint":
        return f"{noun}{bound} or a list of 3 {noun.split(' ', 1)[1]}s{bound}"
    if k.kind == "pair":
        return f"a list of 2 numbers{bound} (from Python also a complex-conjugate pair)"
    if k.kind == "file":
        return "a file name (relative to the configuration file's folder)"
    if k.kind == "flag":
        return "true or false"
    if k.kind == "vector":
        return f"a list of 3 numbers{bound}"
    return "a list of at least 2 [x, y, z] points (finite numbers)"


def _alternatives(items) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def is_real(x: object) -> bool:
    """Return whether ``x`` is a real number (int, float or a numpy scalar; not a bool).

    Parameters
    ----------
    x : object
        Any value.

    Returns
    -------
    bool
    """
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def _real(x, bound) -> float | None:
    """``float(x)`` if ``x`` is a finite real number within ``bound``, else None."""
    if not is_real(x):
        return None
    x = float(x)
    if not math.isfinite(x) or (bound is not None and x not in bound):
        return None
    return x


def _whole(x, integer):
    """``x`` itself, or for an integer key ``int(x)`` if ``x`` is whole (else None)."""
    if x is None or not integer:
        return x
    return int(x) if x.is_integer() else None


def _sequence(value, n=None):
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or (n is not None and len(value) != n):
        return None
    return list(value)


# Any: a float, str, tuple or None by the key's kind (the Returns below)
def normalize(k: Key, value: object) -> Any:
    """Check a value against its key and return it in canonical form.

    Parameters
    ----------
    k : Key
        The key (from a table's ``KEYS``).
    value : object
        From TOML (int, float, str, list) or Python (also tuples, numpy
        arrays and scalars, complex poles).

    Returns
    -------
    object
        A float, a str, a bool, a tuple of floats (3 per joint or in a
        vector, 2 for a pair; complex for a complex pair), a tuple of
        3-tuples of floats, or ``None`` for a key with a fallback or a file
        key left out.

    Raises
    ------
    ConfigError
        ``"<table>.<key> must be <what it accepts>, got <value>"``.
    """
    out = _normalize(k, value)
    if out is _BAD:
        raise ConfigError(f"{k.path} must be {describe(k)}, got {show(value)}")
    return out


_BAD = object()


def _normalize(k: Key, value):
    if value is None and (k.fallback or k.kind == "file"):
        return None
    if k.kind == "file":
        if isinstance(value, os.PathLike):
            value = os.fspath(value)
        return value if isinstance(value, str) and value.strip() else _BAD
    if k.kind == "flag":
        return bool(value) if isinstance(value, (bool, np.bool_)) else _BAD
    if k.kind == "vector":
        seq = _sequence(value, 3)
        vals = None if seq is None else [_real(x, k.bound) for x in seq]
        return _BAD if vals is None or None in vals else tuple(vals)
    if k.kind == "choice":
        return value if isinstance(value, str) and value in k.choices else _BAD
    if k.kind == "number":
        if isinstance(value, str):
            return value if value in k.choices else _BAD
        x = _whole(_real(value, k.bound), k.integer)
        return _BAD if x is None else x
    if k.kind == "per_joint":
        if is_real(value):
            value = [value] * 3
        seq = _sequence(value, 3)
        vals = None if seq is None else [_whole(_real(x, k.bound), k.integer) for x in seq]
        return _BAD if vals is None or None in vals else tuple(vals)
    if k.kind == "pair":
        seq = _sequence(value, 2)
        return _BAD if seq is None else _pair(seq, k.bound)
    seq = _sequence(value)
    if seq is None or len(seq) < 2:
        return _BAD
    points = []
    for p in seq:
        p = _sequence(p, 3)
        xyz = None if p is None else [_real(x, None) for x in p]
        if xyz is None or None in xyz:
            return _BAD
        points.append(tuple(xyz))
    return tuple(points)


def _pair(seq, bound):
    out: list[complex] = []
    for x in seq:
        if is_real(x):
            x = _real(x, bound)
            if x is None:
                return _BAD
            out.append(x)
        elif isinstance(x, numbers.Complex) and not isinstance(x, (bool, np.bool_)):
            c = complex(x)
            if not (math.isfinite(c.real) and math.isfinite(c.imag)):
                return _BAD
            if bound is not None and c.real not in bound:
                return _BAD
            out.append(c.real if c.imag == 0 else c)
        else:
            return _BAD
    return tuple(out)
