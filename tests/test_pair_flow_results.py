"""benchmarks/pair_flow_results.py: paired per-seed differences of two nfair evaluate results."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _mod():
    spec = importlib.util.spec_from_file_location("pair_flow_results", ROOT / "benchmarks" / "pair_flow_results.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_paired_by_hand():
    m = _mod()
    r = m.paired({1: 0.0, 2: 0.5, 3: 1.0, 4: None}, {1: 0.0, 2: 1.0, 3: 0.5, 4: 2.0, 5: 1.0})
    assert (r["n"], r["win"], r["tie"], r["loss"]) == (3, 1, 1, 1)
    assert r["diff"] == pytest.approx(0.0) and r["ci"] > 0
    assert m.paired({1: None}, {1: 1.0})["n"] == 0


def test_table_from_results_files(tmp_path, capsys):
    m = _mod()
    for name, los in (("a", [0.0, 0.1]), ("b", [0.2, 0.1])):
        eps = [{"seed": s, "metrics": {"los_per_flight_hour": v, "collisions": 0}} for s, v in zip((7, 8), los)]
        (tmp_path / f"{name}.json").write_text(json.dumps({"policy": name, "episodes": eps}))
    assert m.main([str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 0
    out = capsys.readouterr().out
    assert "| los_per_flight_hour | 2 | 0.05 | 0.15 | -0.1 ± " in out and "| 1/1/0 |" in out


def test_dep_from_a_direct_run(tmp_path, capsys):
    m = _mod()
    for name, conf in (("a", [4, 6]), ("b", [6, 6]), ("direct", [4, 3])):
        eps = [{"seed": s, "metrics": {"conflicts": v}} for s, v in zip((7, 8), conf)]
        (tmp_path / f"{name}.json").write_text(json.dumps({"policy": name, "episodes": eps}))
    assert m._per_seed(tmp_path / "a.json", "dep", tmp_path / "direct.json") == {7: 0.0, 8: 1.0}
    assert m.main([str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--direct", str(tmp_path / "direct.json")]) == 0
    assert "| dep | 2 | 0.5 | 0.75 | -0.25 ± " in capsys.readouterr().out
