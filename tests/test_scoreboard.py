"""Scoreboard: paired differences against a baseline, tables, and the baseline check."""

from __future__ import annotations

import json
import math

import pytest
from scipy import stats

from training.cli import main
from training.evaluate import summarise
from training.scoreboard import (
    PAIRED_METRICS, PairedOptions, check_baseline, load_results, paired_differences, paired_stats, paired_table,
    scoreboard,
)


def _result(policy: str, rows: list[tuple[str, int, float | None, int, float]], suite: str = "s") -> dict:
    """A results dict: rows of (scenario, seed, path efficiency, LoS events, arrival rate)."""
    eps = []
    for scn, seed, eff, los, arr in rows:
        m = {"mean_path_efficiency": eff, "system_path_efficiency": (eff or 0.0) * arr, "los_count": los,
             "arrival_rate": arr, "collisions": 0}
        eps.append({"seed": seed, "scenario": scn, "metrics": m})
    return {"policy": policy, "scenario": suite, "seeds": [0, len(eps) - 1], "episodes": eps, "summary": summarise(eps)}


def test_paired_stats_analytic():
    d = [0.5, 0.0, -0.2, 0.3]
    p = paired_stats(d, higher_is_better=True, tie=0.0)
    sd = math.sqrt(sum((x - 0.15) ** 2 for x in d) / 3)
    assert p["mean"] == pytest.approx(0.15)
    assert p["ci"] == pytest.approx(stats.t.ppf(0.975, 3) * sd / 2)
    assert (p["n"], p["win"], p["tie"], p["loss"]) == (4, 2, 1, 1)
    # lower is better: the same differences are 1 win and 2 losses
    q = paired_stats(d, higher_is_better=False, tie=0.0)
    assert (q["win"], q["tie"], q["loss"]) == (1, 1, 2)
    # a tie band
    assert paired_stats(d, True, tie=0.25)["tie"] == 2
    assert paired_stats([0.1], True, 0.0)["ci"] is None
    assert paired_stats([], True, 0.0) == {"n": 0, "mean": None, "ci": None, "win": 0, "tie": 0, "loss": 0}


def test_paired_differences_pair_by_scenario_and_seed():
    base = _result("nf", [("a", 1, 0.90, 0, 1.0), ("a", 2, 0.95, 1, 0.8), ("b", 1, None, 0, 0.0), ("a", 3, 0.9, 0, 1.0)])
    pol = _result("mvp", [("a", 2, 0.99, 0, 1.0), ("a", 1, 0.9005, 2, 1.0), ("b", 1, 0.97, 0, 1.0), ("a", 9, 1.0, 0, 1)])
    pd = paired_differences(pol, base)
    eff = pd["mean_path_efficiency"]  # pairs (a,1), (a,2); (b,1) undefined in the baseline; (a,3), (a,9) unpaired
    assert eff["n"] == 2 and eff["mean"] == pytest.approx((0.0005 + 0.04) / 2)
    assert (eff["win"], eff["tie"], eff["loss"]) == (1, 1, 0)  # 0.0005 is within the 1e-3 tie band
    sys_eff = pd["system_path_efficiency"]  # defined for every pair: (b,1) is 0.97 - 0
    assert sys_eff["n"] == 3 and sys_eff["mean"] == pytest.approx((0.0005 + (0.99 - 0.76) + 0.97) / 3)
    los = pd["los_count"]  # +2 on (a,1) is a loss, -1 on (a,2) a win
    assert (los["n"], los["mean"], los["win"], los["tie"], los["loss"]) == (3, pytest.approx(1 / 3), 1, 1, 1)
    arr = pd["arrival_rate"]
    assert arr["mean"] == pytest.approx((0 + 0.2 + 1.0) / 3) and (arr["win"], arr["tie"]) == (2, 1)
    assert set(pd) == {k for k, _, _ in PAIRED_METRICS}


def test_paired_options_validated():
    with pytest.raises(ValueError, match="confidence"):
        PairedOptions(confidence=1.0)
    with pytest.raises(ValueError, match="tie_efficiency"):
        PairedOptions(tie_efficiency=-1e-3)
    assert PairedOptions(tie_efficiency=0.0).tie("system_path_efficiency") == 0.0
    assert PairedOptions().tie("los_count") == 0.0


def test_scoreboard_markdown_and_unknown_baseline(tmp_path, capsys):
    base = _result("nf", [("a", s, 0.95, 0, 1.0) for s in range(5)])
    pol = _result("mvp", [("a", s, 0.99, 0, 1.0) for s in range(5)])
    other = _result("direct", [("a", s, 1.0, 1, 1.0) for s in range(5)], suite="other")  # no nf there
    paths = []
    for r in (base, pol, other):
        p = tmp_path / r["policy"] / "results.json"
        p.parent.mkdir()
        p.write_text(json.dumps(r))
        paths.append(p)
    md = scoreboard(paths, tmp_path / "sb")
    assert "system path eff" in md.splitlines()[0]
    assert "Difference to `nf`, paired by seed" in md
    paired = md.split("paired by seed")[1].splitlines()
    (row,) = [line for line in paired if line.startswith("| mvp | s | 5 |")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[3].startswith("+0.04") and cells[3].endswith("(5/0/0)")  # path eff: +0.04 on every seed
    assert cells[5] == "+0 ± 0 (0/5/0)"  # LoS: all ties
    assert not any(line.startswith("| direct |") for line in paired)  # no nf in its scenario
    assert (tmp_path / "sb" / "scoreboard.md").read_text().startswith("| policy |")
    with pytest.raises(ValueError, match=r"--baseline 'nff' is not among the results' policies \['direct', 'mvp', 'nf'\]"):
        scoreboard(paths, tmp_path / "sb2", baseline="nff")
    assert not (tmp_path / "sb2").exists()
    assert main(["scoreboard", *map(str, paths), "--out", str(tmp_path / "sb3"), "--baseline", "nope"]) == 2
    assert "--baseline 'nope'" in capsys.readouterr().err


def test_paired_table_labels_and_empty():
    base = _result("nf", [("a", 1, 0.9, 0, 1.0), ("a", 2, 0.9, 0, 1.0)])
    pol = _result("mvp", [("a", 1, 0.95, 0, 1.0), ("a", 2, 0.97, 0, 1.0)])
    lines = paired_table([base, pol], "nf", label=lambda r: f"**{r['policy']}**")
    assert any(line.startswith("| **mvp** | s | 2 | +0.06 ± ") for line in lines)
    assert paired_table([pol], "nf") == []
    check_baseline([base, pol], "mvp")
    with pytest.raises(ValueError):
        check_baseline([base], "mvp")


def test_load_results_reads_old_records_without_new_fields(tmp_path):
    """results.json written before system_path_efficiency existed still load and tabulate."""
    r = _result("nf", [("a", 1, 0.9, 0, 1.0)])
    for e in r["episodes"]:
        del e["metrics"]["system_path_efficiency"]
    r["summary"] = summarise(r["episodes"])
    (tmp_path / "results.json").write_text(json.dumps(r))
    (loaded,) = load_results([tmp_path])
    from training.evaluate import format_table

    assert "n/a" in format_table([loaded])


def _make_scoreboard_module():
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("make_scoreboard", root / "benchmarks" / "make_scoreboard.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_make_scoreboard_script_is_rerunnable(tmp_path, capsys):
    mod = _make_scoreboard_module()
    out = tmp_path / "sb"
    argv = ["--suites", "encounters-atc", "atc5", "--policies", "mvp", "nf", "--limit", "atc5=2", "--out", str(out)]
    assert mod.main(argv) == 0
    log = capsys.readouterr().out
    assert "[run] encounters-atc mvp" in log and "[run] atc5 nf (2 episodes)" in log
    r = json.loads((out / "atc5" / "nf" / "results.json").read_text())
    assert r["command"] == f"nfair evaluate --policy nf --suite atc5 --max-episodes 2 --out {out / 'atc5' / 'nf'}"
    assert r["git_commit"] and len(r["episodes"]) == 2
    md = (out / "scoreboard.md").read_text()
    assert "### `atc5`" in md and "2 † (first 2 of 50)" in md and "Δ vs nf, paired by seed" in md
    assert "BlueSky 1.1.1's own MVP" in md  # the per-seed BlueSky comparison (on the 2 seeds run)
    assert (out / "encounters-atc" / "scoreboard.png").exists()
    assert mod.main(argv) == 0  # second run: nothing to do
    log2 = capsys.readouterr().out
    assert "[run]" not in log2 and "[up to date] atc5 nf" in log2
    assert mod.up_to_date(out / "atc5" / "nf" / "results.json", "atc5", 2)
    assert not mod.up_to_date(out / "atc5" / "nf" / "results.json", "atc5", None)  # all 50 seeds expected


def test_make_scoreboard_limits_parse():
    mod = _make_scoreboard_module()
    assert mod.parse_limits(["atc20:nf=5", "atc10=3"]) == {("atc20", "nf"): 5, ("atc10", "*"): 3}
    with pytest.raises(SystemExit):
        mod.parse_limits(["atc20:nf"])
    with pytest.raises(SystemExit):
        mod.parse_limits(["nosuch=3"])
    assert mod.is_atc("atc5") and not mod.is_atc("paper-random5")
