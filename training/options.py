"""Parsing of command-line option values shared by the ``nfair`` subcommands."""

from __future__ import annotations

import json
from typing import Any


def json_object_option(text: str, option: str) -> dict[str, Any]:
    """Parse a command-line JSON object (``--reward-weights``, ``--algo-kwargs``, ...)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{option} must be a JSON object: {exc}") from None
    if not isinstance(value, dict):
        raise ValueError(f"{option} must be a JSON object such as '{{\"name\": value}}', got {text!r}")
    return value
