"""``nfair benchmark density``: the files it writes, resume, the paired statistics by hand, bad options."""

from __future__ import annotations

import json
import math

import pytest

from training import density_sweep as ds
from training.cli import main

#: A tiny, fast sweep: a 30 NM disc for 4 minutes.
TINY = {"duration": 240, "warmup": 60, "radius": 30 * 1852.0}


def _cli(tmp_path, *extra: str) -> int:
    return main(["benchmark", "density", "--policies", "direct,mvp", "--densities", "20,40", "--seeds", "2",
                 "--scenario-options", json.dumps(TINY), "--out", str(tmp_path), *extra])


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    assert _cli(out) == 0
    return out


def test_cli_writes_every_file(swept):
    for name in ("results.json", "density.md", "capacity.png", "runs/direct@20.json", "runs/mvp@40.json"):
        assert (swept / name).is_file(), name
    assert (swept / "capacity.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    res = json.loads((swept / "results.json").read_text())
    assert res["policies"] == ["direct", "mvp"] and res["densities"] == [20.0, 40.0]
    assert res["seeds"] == [ds.DEFAULT_FIRST_SEED, ds.DEFAULT_FIRST_SEED + 1]
    assert [(r["policy"], r["density"]) for r in res["runs"]] == [("direct", 20.0), ("mvp", 20.0), ("direct", 40.0),
                                                                  ("mvp", 40.0)]
    for r in res["runs"]:
        assert [e["seed"] for e in r["episodes"]] == [30000, 30001]
        for e in r["episodes"]:
            m = e["metrics"]
            assert "flights_list" not in m and "flight_records" not in m
            assert all(not isinstance(v, (list, dict)) for v in m.values())  # scalars only
            assert m["flights"] > 0 and m["flight_hours"] > 0
            if r["policy"] == "direct" and m["conflicts"]:
                assert m["dep"] == 0.0
        for key in ("los_per_flight_hour", "conflicts_per_flight_hour", "mean_density", "dep"):
            assert set(r["summary"][key]) == {"mean", "ci", "n"}
    assert set(res["paired"]) == {"direct"}
    los = res["paired"]["direct"]["los_per_flight_hour"]
    assert set(los) == {"20", "40"} and all("p_holm" in c for c in los.values())
    assert "p_holm" not in res["paired"]["direct"]["mean_extra_time"].get("20", {})
    md = (swept / "density.md").read_text()
    assert "### density 20" in md and "### density 40" in md and "### paired against mvp" in md
    assert "| direct |" in md and "| mvp |" in md and "LoS/h" in md and "ttest" in md


def test_same_demand_for_every_policy(swept):
    """The demand is a function of the seed: both policies meet the same flights per seed."""
    res = json.loads((swept / "results.json").read_text())
    by = {(r["policy"], r["density"]): r for r in res["runs"]}
    for d in (20.0, 40.0):
        a, b = by[("direct", d)]["episodes"], by[("mvp", d)]["episodes"]
        assert [e["metrics"]["flights"] for e in a] == [e["metrics"]["flights"] for e in b]


def test_resume_skips_finished_runs(swept, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("resume must not rerun a finished run")

    monkeypatch.setattr(ds, "evaluate_seeds", boom)
    before = json.loads((swept / "results.json").read_text())
    res = ds.run_sweep(swept, ["direct", "mvp"], [20, 40], 2, scenario_options=TINY, resume=True, progress=False)
    assert [r["episodes"] for r in res["runs"]] == [r["episodes"] for r in before["runs"]]
    with pytest.raises(ValueError, match="other settings"):  # same DIR, another duration
        ds.run_sweep(swept, ["direct"], [20], 2, scenario_options={**TINY, "duration": 300}, resume=True,
                     progress=False)


def test_keep_flights_and_direct_added(tmp_path):
    import gzip

    res = ds.run_sweep(tmp_path, ["mvp"], [30], 1, scenario_options=TINY, keep_flights=True, progress=False)
    assert res["policies"] == ["direct", "mvp"]  # direct is always flown (it gives DEP)
    with gzip.open(tmp_path / "flights" / "mvp@30.json.gz", "rt") as f:
        data = json.load(f)
    assert data[0]["seed"] == ds.DEFAULT_FIRST_SEED and len(data[0]["flight_records"]) == len(data[0]["flights_list"])


# ------------------------------------------------------------------ statistics by hand
def test_holm_by_hand():
    # m = 3 (None is not in the family): 0.01*3 = 0.03; 0.03*2 = 0.06; 0.04*1 = 0.04 -> max(0.06, 0.04)
    out = ds.holm([0.01, 0.04, 0.03, None])
    assert out[3] is None
    assert out[:3] == pytest.approx([0.03, 0.06, 0.06])
    assert ds.holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])  # capped at 1
    assert ds.holm([]) == [] and ds.holm([None]) == [None]


def test_paired_by_hand():
    vals = {1: 1.0, 2: 2.0, 3: 3.0, 4: 5.0, 5: None}
    base = {1: 1.0, 2: 3.0, 3: 2.0, 4: 4.0, 5: 2.0, 6: 1.0}
    r = ds.paired(vals, base)  # differences (seeds 1-4): 0, -1, 1, 1
    assert (r["n"], r["wins"], r["ties"], r["losses"]) == (4, 1, 1, 2)
    assert r["mean"] == pytest.approx(0.25)
    sd = math.sqrt(((0.25) ** 2 + 1.25**2 + 0.75**2 + 0.75**2) / 3)
    assert r["ci"] == pytest.approx(3.182446305 * sd / 2.0, rel=1e-6)  # t(0.975, 3) s / sqrt(4)
    t = 0.25 / (sd / 2.0)
    from scipy import stats

    assert r["p"] == pytest.approx(2 * stats.t.sf(t, 3), rel=1e-9)
    assert r["p"] == pytest.approx(stats.ttest_rel([1, 2, 3, 5], [1, 3, 2, 4]).pvalue, rel=1e-9)
    assert ds.paired({1: 0.0, 2: 0.0}, {1: 0.0, 2: 0.0})["p"] == 1.0  # all ties
    assert ds.paired({1: 1.0, 2: 1.0}, {1: 0.0, 2: 0.0})["p"] == 0.0  # constant difference
    assert ds.paired({1: 1.0}, {1: 0.0})["p"] is None


def test_paired_against_holm_across_densities():
    def run(vals):
        return {"episodes": [{"seed": s, "metrics": {"los_per_flight_hour": v, "mean_extra_distance": v,
                                                    "mean_extra_time": v}} for s, v in enumerate(vals)]}

    runs = {("mvp", 5.0): run([0, 0, 0]), ("mvp", 10.0): run([0, 0, 0]),
            ("nf", 5.0): run([1, 2, 3.5]), ("nf", 10.0): run([0.1, -0.1, 0.05])}
    out = ds.paired_against(runs, ["nf", "mvp"], [5.0, 10.0], "mvp")
    los = out["nf"]["los_per_flight_hour"]
    p = [los["5"]["p"], los["10"]["p"]]
    assert [los["5"]["p_holm"], los["10"]["p_holm"]] == pytest.approx(ds.holm(p))
    assert los["5"]["p_holm"] == pytest.approx(min(1.0, 2 * min(p)))
    assert (los["5"]["wins"], los["5"]["losses"]) == (0, 3)
    assert "p_holm" not in out["nf"]["mean_extra_time"]["5"]


# ------------------------------------------------------------------ bad options
@pytest.mark.parametrize("args, msg", [
    (["--densities", "5,abc"], "densities"),
    (["--densities", "0,10"], "densities"),
    (["--densities", "10,10"], "twice"),
    (["--policies", "direct,,mvp"], "policies"),
    (["--policies", "mvp,mvp"], "twice"),
    (["--policies", "nosuch"], "--policy"),
    (["--scenario-options", '{"density": 5}'], "--densities"),
    (["--scenario-options", '{"duration": -1}'], "duration"),
    (["--scenario-options", '{"nosuch": 1}'], "nosuch"),
    (["--scenario-options", "[1]"], "JSON object"),
])
def test_bad_options_are_clear_errors(tmp_path, capsys, args, msg):
    argv = ["benchmark", "density", "--seeds", "1", "--out", str(tmp_path / "o"), *args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err
    assert not (tmp_path / "o" / "results.json").exists()


def test_bad_seed_counts_rejected_by_argparse(tmp_path, capsys):
    assert main(["benchmark", "density", "--seeds", "0", "--out", str(tmp_path)]) == 2
    assert "--seeds" in capsys.readouterr().err
    with pytest.raises(ValueError, match="seeds"):
        ds.run_sweep(tmp_path, seeds=0)


def test_parsers():
    assert ds.parse_densities("40,5, 10") == [5.0, 10.0, 40.0]
    assert ds.parse_policies("direct, mvp") == ["direct", "mvp"]
    assert ds.run_name("models/x y/model.zip", 20.0) == "models_x_y_model.zip@20"
    from training.vec_env import HELD_OUT_MAX, HELD_OUT_MIN

    assert HELD_OUT_MIN <= ds.DEFAULT_FIRST_SEED < HELD_OUT_MAX  # outside the training seeds
