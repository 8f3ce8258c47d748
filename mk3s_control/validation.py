"""Input checks shared by the public functions (internal: the API is the public functions).

Each helper returns the cleaned value or raises
:class:`~mk3s_control.exceptions.ParameterError` with a one-line message
that names the parameter and the offending value.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mk3s_control.exceptions import ParameterError

__all__: list[str] = []


def _fmt(value: Any) -> str:
    text = (
        np.array2string(np.asarray(value), precision=6, threshold=8)
        if np.ndim(value)
        else repr(value)
    )
    return text.replace("\n", " ")


def _not_bool_or_complex(name: str, value: Any, what: str = "a real number") -> None:
    """Refuse a bool (True is not 1 s) and a complex number (its imaginary part would be lost)."""
    if isinstance(value, (bool, np.bool_)) or np.iscomplexobj(value):
        raise ParameterError(f"{name} must be {what}, got {_fmt(value)}")
    if isinstance(value, np.ndarray):
        if value.dtype == bool:
            raise ParameterError(f"{name} must be {what}, got booleans {_fmt(value)}")
    elif isinstance(value, (list, tuple)) and any(
        isinstance(x, (bool, np.bool_)) for x in value
    ):  # a sequence of numbers with a bool among them (a list of rows is checked by numpy)
        raise ParameterError(f"{name} must be {what}, got {_fmt(list(value))}")


def positive_scalar(name: str, value: Any, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float, checking it is real, finite (or inf if allowed) and > 0."""
    _not_bool_or_complex(name, value)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a real number, got {value!r}") from None
    if np.isnan(x) or (np.isinf(x) and not allow_inf):
        raise ParameterError(f"{name} must be finite, got {x!r}")
    if x <= 0:
        raise ParameterError(f"{name} must be positive, got {x!r}")
    return x


def real_scalar(name: str, value: Any) -> float:
    """Return ``value`` as a finite float."""
    _not_bool_or_complex(name, value)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a real number, got {value!r}") from None
    if not np.isfinite(x):
        raise ParameterError(f"{name} must be finite, got {x!r}")
    return x


def _vector(name: str, value: ArrayLike, n: int, what: str) -> np.ndarray:
    """``value`` as a float array of shape (n,) (a scalar broadcast), or a ParameterError."""
    _not_bool_or_complex(name, value, what)
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be {what}, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ParameterError(f"{name} must have {n} entries, got shape {arr.shape}")
    return arr


def positive_vector(
    name: str, value: ArrayLike, n: int = 3, *, allow_inf: bool = False
) -> np.ndarray:
    """Return ``value`` as a float array of shape (n,), broadcasting a scalar.

    Every entry must be finite (or inf if allowed) and strictly positive.
    """
    arr = _vector(name, value, n, f"{n} real numbers")
    bad = np.isnan(arr) | (np.isinf(arr) & (not allow_inf))
    if bad.any():
        raise ParameterError(f"{name} must be finite, got {_fmt(arr)}")
    if (arr <= 0).any():
        raise ParameterError(f"{name} must be positive, got {_fmt(arr)}")
    return arr


def delay_vector(name: str, value: ArrayLike, n: int = 3) -> tuple[int, ...]:
    """Return ``value`` as ``n`` whole numbers >= 0 (delays [samples]); a scalar broadcasts."""
    arr = _vector(name, value, n, f"{n} whole numbers >= 0")
    if not np.isfinite(arr).all() or (arr < 0).any() or (arr != np.round(arr)).any():
        raise ParameterError(f"{name} must be whole numbers >= 0 [samples], got {_fmt(arr)}")
    return tuple(int(x) for x in arr)


def finite_array(name: str, value: ArrayLike, last_dim: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite float array, optionally checking its last dimension."""
    _not_bool_or_complex(name, value, "an array of real numbers")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be an array of real numbers, got {value!r}") from None
    if last_dim is not None and (arr.ndim not in (1, 2) or arr.shape[-1] != last_dim):
        raise ParameterError(
            f"{name} must have shape ({last_dim},) or (n, {last_dim}), got shape {arr.shape}"
        )
    if not np.isfinite(arr).all():
        idx = np.argwhere(~np.isfinite(arr))[0]
        where = f" at index {tuple(int(i) for i in idx)}" if arr.ndim else ""
        raise ParameterError(f"{name} must be finite, got a non-finite value{where}")
    return arr


def stable_pole(name: str, value: Any) -> float:
    """Return a real pole ``value`` as a float, checking it lies in the open left half plane."""
    x = real_scalar(name, value)
    if x >= 0:
        raise ParameterError(f"{name} must be a stable pole (< 0 rad/s), got {x!r}")
    return x


def sample_time(name: str, value: Any) -> float:
    """Return a sample time in seconds, checking it is finite and positive."""
    return positive_scalar(name, value)
