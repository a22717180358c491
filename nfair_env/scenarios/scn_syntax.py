"""BlueSky ``.scn`` syntax: lines -> timed stack commands with their arguments.

What BlueSky's scenario reader and stack accept, as :func:`read_commands` reads it:

* ``#`` starts a comment (a whole line, or the rest of one); a line ending in ``\\``
  continues on the next.
* A line is ``TIME>COMMANDS``. ``TIME`` is ``H:MM:SS[.ss]`` with any number of digits per
  field and optional blanks around it; further ``:``-fields are ignored, as BlueSky's
  reader does (``0:00:00:00>`` is t = 0). A line without a time prefix runs at the time
  of the line before (t = 0 at the top; BlueSky skips such a line, nfair is lenient). BlueSky runs a file's lines in
  order, a line
  timed earlier than the one before it when that one is due: the effective time is the
  running maximum, and that is the ``time`` given here.
* ``COMMANDS`` is one or more commands separated by ``;``.
* A command is a word, then its arguments separated by commas and/or blanks (spaces,
  tabs). An empty argument between two commas (``a,,b``, or a trailing ``a,,``) is *left
  out*: it is returned as ``""`` so the reader can apply BlueSky's default.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

_PREFIX = re.compile(r"^\s*([0-9:.\s]*[0-9.])\s*>(.*)$", re.DOTALL)
_WORD = re.compile(r"^([^\s,]+)[\s,]*(.*)$", re.DOTALL)
_ARG_SEP = re.compile(r"\s*,\s*|\s+")


@dataclass(frozen=True)
class Command:
    """One stack command of a scenario file.

    Attributes:
        lineno: 1-based line number where the command's line starts.
        time: effective simulation time it runs at, s (>= 0).
        name: the command word, upper case.
        args: its arguments as written; ``""`` for one left out.
    """

    lineno: int
    time: float
    name: str
    args: tuple[str, ...]


def parse_time(text: str) -> float | None:
    """BlueSky's scenario time stamp ``H:MM:SS[.ss][:...]`` -> seconds, or None if malformed."""
    fields = [f.strip() for f in text.split(":")]
    if len(fields) < 3 or not fields[0].isdigit() or not fields[1].isdigit():
        return None
    try:
        sec = float(fields[2])
    except ValueError:
        return None
    if not math.isfinite(sec) or sec < 0:
        return None
    return int(fields[0]) * 3600.0 + int(fields[1]) * 60.0 + sec


def split_command(text: str) -> tuple[str, tuple[str, ...]] | None:
    """``"CRE KL1,B744 52 4"`` -> ``("CRE", ("KL1", "B744", "52", "4"))``; None for blank text."""
    m = _WORD.match(text.strip())
    if m is None:
        return None
    rest = m.group(2).strip()
    args = tuple(_ARG_SEP.split(rest)) if rest else ()
    return m.group(1).upper(), args


def read_commands(text: str, error) -> list[Command]:
    """All commands of a scenario file's text, in file order.

    Args:
        text: the file's contents.
        error: ``error(lineno, what, message) -> Exception`` for a malformed time prefix.

    Raises:
        what ``error`` returns, for a time prefix that is not ``H:MM:SS[.ss]``.
    """
    out: list[Command] = []
    t_run = 0.0
    pending = ""
    start = 0
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if pending:
            line = pending + " " + line
        elif not line:
            continue
        else:
            start = lineno
        if line.endswith("\\"):
            pending = line[:-1].strip()
            continue
        pending = ""
        m = _PREFIX.match(line)
        if m is not None:
            t = parse_time(m.group(1))
            if t is None:
                raise error(start, "time", f"time prefix {m.group(1).strip()!r} is not H:MM:SS[.ss]")
            t_run = max(t_run, t)
            line = m.group(2)
        for part in line.split(";"):
            cmd = split_command(part)
            if cmd is not None:
                out.append(Command(start, t_run, cmd[0], cmd[1]))
    return out


__all__ = ["Command", "parse_time", "read_commands", "split_command"]
