"""Classify what the bad inputs of the test tables give, for an audit table (not a test).

Runs every case of ``tests/test_bad_inputs.py`` (scenario documents, top-level documents,
JSON constants, EnvConfig, family options) and ``tests/test_cli.py`` (command lines)
against the ``nfair_env``/``training`` packages on ``sys.path``, and counts the outcomes:

* clear: a ValueError whose message contains the expected field text (CLI: exit 2, no
  traceback, the field in the error line);
* vague: a ValueError without it (CLI: exit 2 without it);
* traceback: any other exception (CLI: a traceback, or an exit other than 0/2);
* accepted: no error at all.

Usage (from the repository root; PYTHONPATH picks the code under audit)::

    PYTHONPATH=$PWD python tests/audit_bad_inputs.py
    PYTHONPATH=/path/to/old/checkout python tests/audit_bad_inputs.py --tables $PWD/tests
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import types
import tempfile
import warnings
from collections import Counter
from pathlib import Path


def _classify(fn, match: str) -> str:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fn()
    except ValueError as exc:
        return "clear" if match in str(exc) else "vague"
    except Exception:  # noqa: BLE001 - that is what is being counted
        return "traceback"
    return "accepted"


def _cli(main, argv, match: str) -> str:
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            code = main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001
        return "traceback"
    text = err.getvalue()
    if code == 0:
        return "accepted"
    if code != 2 or "Traceback" in text:
        return "traceback"
    return "clear" if match in (text.strip().splitlines() or [""])[-1] else "vague"


#: Bad values for one aircraft's action (and, stacked, for whole action arrays).
BAD_ACTION_VALUES = [
    [10**400, 0, 0], ["1e5", "0", "0"], "abc", [1 + 2j, 0, 0], None, {"u": 1}, {1, 2, 3}, object(),
    [True, False, True], [True, 0, 0], [[0, 0], [0]], [0, 0], [0, 0, 0, 0], [[0, 0, 0]],
    [float("nan"), 0, 0], [0, float("inf"), 0], [0, 0, -float("inf")], [1e400, 0, 0], [0, None, 0], [b"1", 0, 0],
]


def _audit_actions(count) -> None:
    """Bad actions through env.step (one live agent's entry), step_slots, vector_env.step and the SB3 VecEnv."""
    import numpy as np

    import nfair_env

    def stacked(bad, shape):
        """Nested lists of zeros of ``shape`` with row 0 replaced by ``bad`` (a user's list, as
        given: a float array built from it would already have turned True into 1.0, which no
        env can tell from a float); ``bad`` itself when it is not a row of 3."""
        try:
            if len(bad) != 3 or isinstance(bad, (str, dict, set)):
                return bad
        except TypeError:
            return bad
        rows = [[0.0, 0.0, 0.0] for _ in range(int(np.prod(shape[:-1])))]
        rows[0] = list(bad)
        return rows if len(shape) == 2 else [rows[k * shape[1]:(k + 1) * shape[1]] for k in range(shape[0])]

    for bad in BAD_ACTION_VALUES:
        env = nfair_env.parallel_env("paper5")
        env.reset(seed=0)
        acts = {a: np.zeros(3, np.float32) for a in env.agents}
        acts["aircraft_0"] = bad
        count("actions to step/step_slots/vector/SB3", _classify(lambda: env.step(acts), "action"))
        count("actions to step/step_slots/vector/SB3",
              _classify(lambda: env.step_slots(stacked(bad, (5, 3))), "action"))
        venv = nfair_env.vector_env("paper5", num_envs=2)
        venv.reset(seed=0)
        count("actions to step/step_slots/vector/SB3",
              _classify(lambda: venv.step(stacked(bad, (2, 5, 3))), "action"))
        try:
            from training.vec_env import NfairVecEnv
        except ImportError:  # no SB3 here
            continue
        sb3 = NfairVecEnv("paper5", n_envs=1, seed=0)
        sb3.reset()
        count("actions to step/step_slots/vector/SB3", _classify(lambda: sb3.step(stacked(bad, (5, 3))), "action"))
    env = nfair_env.parallel_env("paper5")
    env.reset(seed=0)
    zero = np.zeros(3, np.float32)
    dict_cases = [[zero] * 5, {"aircraft_0": zero}, {**{a: zero for a in env.agents}, "aircraft_9": zero},
                  {**{a: zero for a in env.agents}, 7: zero}, None, "step", {a: zero for a in env.agents[1:]}]
    for acts in dict_cases:
        count("actions to step/step_slots/vector/SB3", _classify(lambda: env.step(acts), "action"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tables", default=str(Path(__file__).resolve().parent), help="folder of the test tables")
    args = ap.parse_args()
    sys.path.insert(0, args.tables)
    os.chdir(Path(args.tables).parent)  # the CLI table names files relative to the repository root
    try:
        import nfair_env.validation  # noqa: F401
    except ImportError:  # auditing a version without the validation layer: the tables need the name
        sys.modules["nfair_env.validation"] = types.SimpleNamespace(InputError=ValueError)
    import test_bad_inputs as tb  # the tables (imports nfair_env from sys.path)
    import test_cli as tc

    import nfair_env
    from nfair_env.config import EnvConfig
    from nfair_env.scenarios import load_scenario, scenario_from_dict

    rows: dict[str, Counter] = {}
    tmp = Path(tempfile.mkdtemp(prefix="audit_"))

    def count(cat: str, outcome: str) -> None:
        rows.setdefault(cat, Counter())[outcome] += 1

    for patch, field in tb.DOC_CASES:
        d = tb._minimal()
        d.update(patch)
        p = tmp / "bad.json"
        p.write_text(json.dumps(d))
        count("scenario JSON files", _classify(lambda: load_scenario(p), field))
    for doc, field in tb.TOP_LEVEL_CASES:
        count("scenario JSON files", _classify(lambda: scenario_from_dict(doc), field))
    for literal in ("Infinity", "-Infinity", "NaN"):
        for field in ("max_steps", "dt", "arrival_radius"):
            p = tmp / "inf.json"
            p.write_text(json.dumps(tb._minimal())[:-1] + f', "{field}": {literal}}}')
            count("scenario JSON files", _classify(lambda: load_scenario(p), field))
    files = {"missing.json": None, "x.json": "dir", "latin.json": b'{"name": "caf\xe9"}',
             "deep.json": ("[" * 100_000 + "]" * 100_000).encode(), "empty.json": b"", "trunc.json": b"{"}
    for name, content in files.items():
        p = tmp / name
        if content == "dir":
            p.mkdir()
        elif content is not None:
            p.write_bytes(content)
        count("scenario JSON files", _classify(lambda: load_scenario(p), name if content is None else str(p)))
    for patch, field in tb.SMALL_CASES:
        d = tb._minimal()
        d.update(patch)
        count("scenario JSON files", _classify(lambda: scenario_from_dict(d), field))
    for kwargs, field in tb.CONFIG_CASES:
        count("config / scenario options", _classify(lambda: EnvConfig(**kwargs), field))
    for name, options, field in tb.OPTION_CASES:
        count("config / scenario options", _classify(lambda: nfair_env.parallel_env(name, **options), field))
    from training.cli import main as cli_main

    for argv, match in tc._bad_cli_cases(tmp):
        count("CLI arguments", _cli(cli_main, argv, match))
    _audit_actions(count)
    cols = ["clear", "vague", "traceback", "accepted"]
    print("| category | tried | clear error | vague error | traceback (not ValueError) | silently accepted |")
    print("|---|---|---|---|---|---|")
    for cat, c in rows.items():
        print(f"| {cat} | {sum(c.values())} | " + " | ".join(str(c[k]) for k in cols) + " |")


if __name__ == "__main__":
    main()
