"""Argument checks shared by the public API: every message says what was
expected and what came."""

from __future__ import annotations

import inspect
import math
from typing import Any, Callable

import numpy as np

from .errors import InvalidParameterError


#: numpy dtype kinds that convert to float64 without losing anything but precision:
#: unsigned and signed integers, floats. Complex (the imaginary part would be
#: dropped), bools, strings and objects are refused.
_REAL_KINDS = "uif"


def as_array(name: str, x: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """``x`` as a C-contiguous float64 array of ``shape`` (None: any length), all finite."""
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as e:
        raise InvalidParameterError(f"{name} must be convertible to a float64 array of shape {_fmt(shape)}: {e}") from None
    if raw.dtype.kind not in _REAL_KINDS:
        raise InvalidParameterError(
            f"{name} must be an array of real numbers of shape {_fmt(shape)}, got dtype {raw.dtype} ({_short(x)})"
        )
    a = np.ascontiguousarray(raw, dtype=np.float64)
    if a.ndim != len(shape) or any(s is not None and g != s for g, s in zip(a.shape, shape)):
        raise InvalidParameterError(f"{name} must have shape {_fmt(shape)}, got {raw.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise InvalidParameterError(f"{name} must be finite, got {a[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
    return a


def as_vector(name: str, x: Any) -> np.ndarray:
    """``x`` as a (n,) float64 array like :func:`as_array`; a single number is (1,)."""
    try:
        scalar = np.ndim(x) == 0
    except ValueError:  # a ragged list: as_array says so
        scalar = False
    return as_array(name, [x] if scalar else x, (None,))


def _short(x: Any) -> str:
    r = repr(x)
    return r if len(r) <= 60 else r[:57] + "..."


def _fmt(shape: tuple[int | None, ...]) -> str:
    parts = ["n" if s is None else str(s) for s in shape]
    return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"


def as_float(name: str, x: Any, *, positive: bool = False, nonnegative: bool = False) -> float:
    # float() would also take True, "12" and numpy bools: refuse them.
    if isinstance(x, (bool, np.bool_, str, bytes)) or (isinstance(x, np.ndarray) and x.dtype.kind not in _REAL_KINDS):
        raise InvalidParameterError(f"{name} must be a real number, got {_short(x)}")
    v = to_float(name, x)
    if not math.isfinite(v):
        raise InvalidParameterError(f"{name} must be finite, got {v}")
    if positive and not v > 0:
        raise InvalidParameterError(f"{name} must be > 0, got {v}")
    if nonnegative and not v >= 0:
        raise InvalidParameterError(f"{name} must be >= 0, got {v}")
    return v


def to_float(name: str, x: Any) -> float:
    """``float(x)``, with what float() refuses (None, lists, an integer too
    large for a double: OverflowError) raised as InvalidParameterError."""
    try:
        return float(x)
    except OverflowError:
        raise InvalidParameterError(f"{name} must be a real number within double precision (|x| < 1.8e308), "
                                    f"got {_short(x)}") from None
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a real number, got {_short(x)}") from None


def as_pair(name: str, x: Any, *, positive: bool = False, nonnegative: bool = False) -> tuple[float, float]:
    a = as_array(name, x, (2,))
    for k in range(2):
        as_float(f"{name}[{k}]", a[k], positive=positive, nonnegative=nonnegative)
    return float(a[0]), float(a[1])


def as_int(name: str, x: Any, lo: int, hi: int) -> int:
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)):
        raise InvalidParameterError(f"{name} must be an integer in {lo}..{hi}, got {x!r}")
    if not lo <= int(x) <= hi:
        raise InvalidParameterError(f"{name} must be an integer in {lo}..{hi}, got {_short(int(x))}")
    return int(x)


def as_choice(name: str, x: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(x, str) or x not in choices:
        raise InvalidParameterError(f"{name} must be one of {', '.join(repr(c) for c in choices)}, got {_short(x)}")
    return x


def shared_options(caller: str, single: Callable, names: tuple[str, ...], options: dict[str, Any]) -> dict[str, Any]:
    """The keyword ``options`` a batched function shares with its single-call
    twin ``single``, completed with ``single``'s defaults for ``names``: the
    defaults live in one signature. An unknown keyword is Python's TypeError,
    naming ``caller``."""
    unknown = sorted(set(options) - set(names))
    if unknown:
        raise TypeError(f"{caller}() got an unexpected keyword argument {unknown[0]!r}")
    defaults = inspect.signature(single).parameters
    return {n: options.get(n, defaults[n].default) for n in names}
