"""One validation layer for every user-facing input (scenario files and dicts, config, CLI).

Each helper checks one value and returns it in its canonical type, or raises
:class:`InputError` (a ``ValueError``) whose message names the field, repeats the value
and states the allowed type or range::

    >>> require_int("max_steps", 1.5, min_value=1, max_value=None)
    Traceback (most recent call last):
    ...
    nfair_env.validation.InputError: max_steps must be an integer >= 1, got 1.5 (float)
    >>> require_int("max_steps", 100.0, min_value=1)
    100

Rules shared by all helpers: ``bool`` is never a number (``True`` is not ``1``), strings
are never numbers (``"100"`` is not ``100``), ``None`` is only accepted where a helper is
told so, and every real is finite. Integral floats (``100.0``, as JSON writes ``1e4``) are
accepted as integers; other floats are not rounded.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

#: Largest magnitude accepted for any length, time or speed (any unit system): 1e12 is
#: 6.7 astronomical units in metres, far beyond any airspace, and far below float overflow
#: when squared (1e24) or multiplied by a step count.
MAX_MAGNITUDE = 1e12

#: Largest integer accepted for counts and step limits (beyond it loops and memory explode).
MAX_COUNT = 10**9


class InputError(ValueError):
    """A bad user input. ``field`` names it (dotted path, e.g. ``limits.u_max``)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


def describe(value: Any, limit: int = 60) -> str:
    """``repr(value)`` shortened to ``limit`` characters, with the type name."""
    r = repr(value)
    if len(r) > limit:
        r = r[: limit - 3] + "..."
    return f"{r} ({type(value).__name__})"


def _fail(name: str, allowed: str, value: Any) -> InputError:
    return InputError(name, f"{name} must be {allowed}, got {describe(value)}")


def is_real_number(value: Any) -> bool:
    """True for int/float/numpy real scalars that are not bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _range_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}")
    return " and ".join(parts)


def require_real(
    name: str,
    value: Any,
    *,
    min_value: float | None = None,
    max_value: float | None = None,
    min_open: bool = False,
    max_open: bool = False,
    allow_none: bool = False,
    max_magnitude: float | None = MAX_MAGNITUDE,
) -> float | None:
    """A finite real number (not bool, not str) in the given range, as ``float``.

    Args:
        name: field name used in the message.
        value: the value to check.
        min_value, max_value: bounds (``None``: unbounded); ``min_open``/``max_open`` make
            them strict.
        allow_none: accept ``None`` (returned as is).
        max_magnitude: reject ``|value|`` above this (``None``: only finiteness).

    Raises:
        InputError: naming ``name``, the value and the allowed range.
    """
    if value is None and allow_none:
        return None
    rng = _range_text(min_value, max_value, min_open, max_open)
    allowed = "a finite number" + (f" {rng}" if rng else "") + (" or null" if allow_none else "")
    if not is_real_number(value):
        raise _fail(name, allowed, value)
    try:
        x = float(value)
    except (OverflowError, ValueError, TypeError):
        raise _fail(name, allowed, value) from None
    if not math.isfinite(x):
        raise _fail(name, allowed, value)
    if max_magnitude is not None and abs(x) > max_magnitude:
        raise _fail(name, f"{allowed} with magnitude <= {max_magnitude:g}", value)
    if min_value is not None and (x < min_value or (min_open and x == min_value)):
        raise _fail(name, allowed, value)
    if max_value is not None and (x > max_value or (max_open and x == max_value)):
        raise _fail(name, allowed, value)
    return x


def require_positive(name: str, value: Any, **kw: Any) -> float | None:
    """A finite real number > 0 (see :func:`require_real`)."""
    return require_real(name, value, min_value=0.0, min_open=True, **kw)


def require_int(
    name: str,
    value: Any,
    *,
    min_value: int | None = None,
    max_value: int | None = MAX_COUNT,
    allow_none: bool = False,
) -> int | None:
    """An integer (not bool, not str; integral floats accepted) in ``[min_value, max_value]``.

    Raises:
        InputError: naming ``name``, the value and the allowed range.
    """
    if value is None and allow_none:
        return None
    rng = _range_text(min_value, max_value, False, False)
    allowed = "an integer" + (f" {rng}" if rng else "") + (" or null" if allow_none else "")
    if isinstance(value, (bool, np.bool_)):
        raise _fail(name, allowed, value)
    if isinstance(value, numbers.Integral):
        n = int(value)
    elif isinstance(value, numbers.Real) and math.isfinite(float(value)) and float(value).is_integer():
        n = int(float(value))
    else:
        raise _fail(name, allowed, value)
    if (min_value is not None and n < min_value) or (max_value is not None and n > max_value):
        raise _fail(name, allowed, value)
    return n


#: What every reset seed must be, in every view (one message for every bad seed).
SEED_RULE = "None or an integer >= 0 (a sequence of seeds: one such value per copy)"


def require_seed(value: Any, name: str = "seed") -> int | None:
    """A reset seed: None or an integer >= 0 (not bool, not float).

    Raises:
        InputError: (a ValueError) the same message for every bad seed, in every view.
    """
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or int(value) < 0:
        raise InputError(name, f"{name} must be {SEED_RULE}, got {describe(value)}")
    return int(value)


def require_bool(name: str, value: Any) -> bool:
    """``True`` or ``False`` (not 0/1, not "yes"/"no")."""
    if not isinstance(value, (bool, np.bool_)):
        raise _fail(name, "true or false (a bool)", value)
    return bool(value)


def require_str(name: str, value: Any, *, max_len: int = 10_000, allow_empty: bool = True) -> str:
    """A string of at most ``max_len`` characters."""
    if not isinstance(value, str) or len(value) > max_len or (not allow_empty and not value):
        raise _fail(name, f"a {'non-empty ' if not allow_empty else ''}string of at most {max_len} characters", value)
    return value


def require_choice(name: str, value: Any, choices: Sequence[Any]) -> Any:
    """One of ``choices`` (compared by equality and type: ``1`` is not ``True``)."""
    ok = False
    try:
        ok = any(type(value) is type(c) and value == c for c in choices)
    except Exception:  # unhashable or odd comparisons: not a choice
        ok = False
    if not ok:
        raise _fail(name, "one of " + ", ".join(repr(c) for c in choices), value)
    return value


def require_mapping(name: str, value: Any, *, allowed_keys: Iterable[str] | None = None) -> dict:
    """A dict with string keys (``allowed_keys``: the only keys accepted)."""
    if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
        raise _fail(name, "an object (a mapping of names to values)", value)
    if allowed_keys is not None:
        allowed = sorted(allowed_keys)
        bad = sorted(set(value) - set(allowed))
        if bad:
            raise InputError(name, f"{name} has unknown fields {bad}; allowed: {allowed}")
    return dict(value)


def _has_non_number(value: Any, depth: int = 0) -> tuple | None:
    """``(leaf,)`` for the first leaf of a nested list/tuple that is not a real number (None if all are)."""
    if depth > 4:
        return (value,)
    if isinstance(value, (list, tuple)):
        for v in value:
            bad = _has_non_number(v, depth + 1)
            if bad is not None:
                return bad
        return None
    if isinstance(value, np.ndarray):
        return None if value.dtype.kind in "iuf" else (value,)
    return None if is_real_number(value) else (value,)


def require_array(
    name: str,
    value: Any,
    shape: tuple[int, ...],
    *,
    broadcast: bool = True,
    min_value: float | None = None,
    max_value: float | None = None,
    min_open: bool = False,
    max_open: bool = False,
    max_magnitude: float | None = MAX_MAGNITUDE,
) -> np.ndarray:
    """A finite float64 array of ``shape`` (scalars and trailing-dimension rows broadcast).

    Elements must be real numbers (no bools, strings, None, complex). The result is a new
    read-only array.

    Raises:
        InputError: naming ``name`` and the first offending value.
    """
    want = " x ".join(str(s) for s in shape)
    allowed = f"numbers of shape ({want})" + (" or a scalar" if broadcast else "")
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise InputError(name, f"{name} must be {allowed}, got an array of dtype {value.dtype}")
        arr = value.astype(np.float64)
    else:
        bad = _has_non_number(value)
        if bad is not None:
            raise InputError(name, f"{name} must be {allowed}; {describe(bad[0])} is not a number")
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            msg = f"{name} must be {allowed} (ragged or nested lists are not), got {describe(value)}"
            raise InputError(name, msg) from None
    if broadcast and (arr.ndim == 0 or (len(shape) > 1 and arr.shape == shape[1:])):
        arr = np.broadcast_to(arr, shape)
    if arr.shape != tuple(shape):
        raise InputError(name, f"{name} must be {allowed}, got shape {arr.shape}")
    out = np.array(arr, dtype=np.float64)
    finite = np.isfinite(out)
    if not finite.all():
        k = int(np.flatnonzero(~finite.ravel())[0])
        msg = f"{name} must be finite (no NaN or inf), got {float(out.ravel()[k])!r} at flat index {k}"
        raise InputError(name, msg)
    checks = []
    if max_magnitude is not None:
        checks.append((np.abs(out) > max_magnitude, f"magnitude <= {max_magnitude:g}"))
    rng = _range_text(min_value, max_value, min_open, max_open)
    if min_value is not None:
        checks.append(((out <= min_value) if min_open else (out < min_value), rng))
    if max_value is not None:
        checks.append(((out >= max_value) if max_open else (out > max_value), rng))
    for bad_mask, text in checks:
        if bad_mask.any():
            k = int(np.flatnonzero(bad_mask.ravel())[0])
            raise InputError(name, f"{name} must be {text}, got {float(out.ravel()[k])!r} at flat index {k}")
    out.setflags(write=False)
    return out


def require_action_values(name: str, value: Any) -> np.ndarray:
    """``value`` as a float64 array of real numbers (any shape; shape and finiteness are the caller's).

    Rejects bools, strings, complex numbers, ``None`` and objects (they would otherwise be
    coerced: ``"1e5"`` -> 1e5, ``True`` -> 1, ``1+2j`` -> 1 with a warning), and integers too
    large for a float, each with an :class:`InputError` naming ``name``.
    """
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise InputError(name, f"{name} must be real numbers, got an array of dtype {value.dtype}")
        return value.astype(np.float64, copy=False)
    bad = _has_non_number(value)
    if bad is not None:
        raise InputError(name, f"{name} must be real numbers; {describe(bad[0])} is not one")
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise InputError(name, f"{name} must be a numeric array of finite floats (not ragged, no value beyond "
                               f"float range), got {describe(value)}") from None


def json_depth_ok(value: Any, max_depth: int = 32) -> bool:
    """True if a JSON-like value nests at most ``max_depth`` containers deep (iterative)."""
    stack = [(value, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, dict):
            if d > max_depth:
                return False
            stack.extend((x, d + 1) for x in v.values())
        elif isinstance(v, (list, tuple)):
            if d > max_depth:
                return False
            # numbers need no visit: only containers deepen
            stack.extend((x, d + 1) for x in v if isinstance(x, (list, tuple, dict)))
    return True


__all__ = [
    "InputError", "MAX_COUNT", "MAX_MAGNITUDE", "describe", "is_real_number", "json_depth_ok", "require_array",
    "require_bool", "require_choice", "require_int", "require_mapping", "require_positive", "require_real",
    "require_str",
]
