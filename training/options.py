"""Parsing and validation of command-line and training option values shared by the ``nfair`` subcommands.

The argparse ``type=`` helpers (:func:`int_at_least`, :func:`positive_float`) make argparse
itself reject a bad value with its one-line usage error and exit status 2.
:func:`validate_algo_kwargs` checks SB3 hyperparameters before a model is built, so that a
bad ``--algo-kwargs`` is a ValueError naming the key, not a traceback from inside SB3.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any, Callable

from nfair_env.validation import InputError, describe, require_int, require_real

#: Largest seed accepted (numpy and torch both take 32-bit seeds without complaint).
MAX_SEED = 2**32 - 1


def json_object_option(text: str, option: str) -> dict[str, Any]:
    """Parse a command-line JSON object (``--reward-weights``, ``--algo-kwargs``, ...)."""
    try:
        value = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise InputError(option, f"{option} must be a JSON object: {exc}") from None
    if not isinstance(value, dict):
        raise InputError(option, f"{option} must be a JSON object such as '{{\"name\": value}}', got {text!r}")
    return value


def int_at_least(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type`` accepting integers in ``[lo, hi]`` (e.g. ``--seed``: 0)."""

    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if n < lo or (hi is not None and n > hi):
            rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"must be an integer {rng}, got {n}")
        return n

    parse.__name__ = "int"  # argparse names the type in its messages
    return parse


def positive_float(text: str) -> float:
    """An argparse ``type`` accepting finite numbers > 0."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return x


positive_float.__name__ = "float"

#: Numeric SB3 hyperparameters: (kind, lower bound, upper bound, lower open).
_NUMERIC: dict[str, tuple[str, float | None, float | None, bool]] = {
    "learning_rate": ("real", 0.0, 1.0, True),
    "n_steps": ("int", 1, 10**7, False),
    "batch_size": ("int", 1, 10**7, False),
    "n_epochs": ("int", 1, 10**4, False),
    "gamma": ("real", 0.0, 1.0, False),
    "gae_lambda": ("real", 0.0, 1.0, False),
    "vf_coef": ("real", 0.0, 1e6, False),
    "max_grad_norm": ("real", 0.0, 1e9, True),
    "buffer_size": ("int", 1, 10**8, False),
    "learning_starts": ("int", 0, 10**9, False),
    "tau": ("real", 0.0, 1.0, True),
    "gradient_steps": ("int", -1, 10**4, False),
    "target_update_interval": ("int", 1, 10**9, False),
    "sde_sample_freq": ("int", -1, 10**9, False),
    "stats_window_size": ("int", 1, 10**7, False),
}
#: Settings the trainer sets itself (passing them in --algo-kwargs would clash).
_RESERVED = {"policy", "env", "seed", "device", "policy_kwargs", "tensorboard_log", "verbose", "_init_setup_model"}


def validate_algo_kwargs(algo_cls: type, kwargs: dict[str, Any], option: str = "algo_kwargs") -> dict[str, Any]:
    """Check SB3 hyperparameters against ``algo_cls``'s constructor and known ranges.

    Unknown names, names the trainer sets itself, and out-of-range or mistyped values of the
    numeric hyperparameters raise :class:`~nfair_env.validation.InputError` naming the key.
    Values of other known names are passed through (SB3 checks them when the model is built).
    """
    import inspect

    allowed = set(inspect.signature(algo_cls.__init__).parameters) - {"self"} - _RESERVED
    out = {}
    for key, value in kwargs.items():
        name = f"{option}[{key!r}]"
        if key not in allowed:
            raise InputError(name, f"{option}: unknown setting {key!r} for {algo_cls.__name__}; allowed: "
                                   f"{sorted(allowed)}")
        spec = _NUMERIC.get(key)
        if key == "ent_coef" and isinstance(value, str):
            if not (value == "auto" or (value.startswith("auto_") and _is_float(value[5:]))):
                raise InputError(name, f"{name} must be a number >= 0, 'auto' or 'auto_<init>', got {describe(value)}")
        elif key == "ent_coef":
            value = require_real(name, value, min_value=0.0, max_value=1e6)
        elif key in ("clip_range", "clip_range_vf") and not (key == "clip_range_vf" and value is None):
            value = require_real(name, value, min_value=0.0, max_value=1e6, min_open=True)
        elif key == "train_freq" and not isinstance(value, (list, tuple)):
            value = require_int(name, value, min_value=1)
        elif key == "learning_rate" and callable(value):
            pass  # a schedule (Python API only)
        elif spec is not None:
            kind, lo, hi, lo_open = spec
            if kind == "int":
                value = require_int(name, value, min_value=int(lo), max_value=int(hi))
            else:
                value = require_real(name, value, min_value=lo, max_value=hi, min_open=lo_open)
        elif key in ("normalize_advantage", "use_sde", "use_sde_at_warmup", "optimize_memory_usage"):
            if not isinstance(value, bool):
                raise InputError(name, f"{name} must be true or false, got {describe(value)}")
        out[key] = value
    if out.get("gradient_steps") == 0:
        raise InputError(f"{option}['gradient_steps']", f"{option}['gradient_steps'] must be >= 1 or -1, got 0")
    return out


def _is_float(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False
