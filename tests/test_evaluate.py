"""The one evaluator: batched and sequential paths give the same per-episode records.

The batched path runs all seeds of a suite entry as the B copies of one Simulator
(``autoreset_mode="disabled"``); the sequential path runs one PettingZoo env per seed. Copy b
of a batch is bit-identical to the single env seeded s_b, so a policy whose controls of copy
b depend only on copy b gives identical records. MVP is batched over copies offset on a grid
for one detection call (baselines/mvp.py ``_detect``): the times to CPA / LoS of copies b > 0
come from offset positions and differ from the single env's in the last bits, so its
continuous metrics agree to a relative 1e-9 (measured: <= 7.3e-13 on atc5, atc20 and
paper-random5) and its discrete ones (LoS events, collisions, arrivals, steps) exactly; a
batch of one copy is bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.direct import direct_guidance
from nfair_env.metrics import MetricsAccumulator
from training.evaluate import (
    MODES, evaluate, evaluate_seeds, evaluate_suite, format_table, is_batched, make_policy, run_batch, summarise,
)
from training.scoreboard import load_results
from training.suites import get_suite

#: (suite name, seeds taken from its first entry, env kwargs): paper-random5 is capped at
#: 800 steps (the direct law circles some goals of the paper frame for its 10,000), which also
#: exercises truncation.
CASES = [("atc5-quick", 10, {}), ("paper-random5", 3, {"max_steps": 800})]

#: Per-episode fields that must agree exactly whatever the policy (counts, flags, steps).
DISCRETE = ("n_aircraft", "steps", "los_count", "collisions", "arrival_rate", "arrived", "collided",
            "left_workspace", "limit_violations")


class BatchedDirect:
    """DirectPolicy's law on a whole batch (a test double until DirectPolicy is batched)."""

    name = "direct"
    batched = True

    def controls(self, traffic, scenarios):
        r_al = np.maximum(scenarios.target_radius, 2.0 * scenarios.arrival_radius)[:, None]
        u, w, om = direct_guidance(traffic.pos, traffic.heading, traffic.goal, traffic.goal_heading, r_al,
                                   scenarios.limits, scenarios.dt)
        out = np.stack([u, w, om], axis=-1)
        out[~traffic.active] = 0.0
        return out


def _entry(suite: str, k: int):
    e = get_suite(suite)[0]
    return e.scenario, list(e.seeds[:k]), e.scenario_options


def _assert_close(a: dict, b: dict, rtol: float) -> None:
    """Two EpisodeMetrics dicts: DISCRETE fields equal, every other field within ``rtol``."""
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        if k in DISCRETE or rtol == 0.0:
            assert x == y, k
            continue
        xs, ys = (x, y) if isinstance(x, list) else ([x], [y])
        assert len(xs) == len(ys), k
        for p, q in zip(xs, ys):
            assert (p is None) == (q is None), k
            if p is not None:
                assert math.isclose(p, q, rel_tol=rtol, abs_tol=rtol * 1e-3), (k, p, q)


@pytest.mark.parametrize("suite,k,env_kwargs", CASES)
def test_batched_direct_is_bit_identical_to_sequential(suite, k, env_kwargs):
    scenario, seeds, opts = _entry(suite, k)
    seq, batches = evaluate_seeds("direct", scenario, seeds, opts, env_kwargs, mode="sequential")
    assert batches == []
    bat, batch = run_batch(BatchedDirect(), scenario, seeds, opts, env_kwargs)
    assert [e["seed"] for e in bat] == seeds == [e["seed"] for e in seq] == batch["seeds"]
    for a, b in zip(seq, bat):
        assert a["metrics"] == b["metrics"]  # every field, to the last bit
    if env_kwargs.get("max_steps"):
        assert max(e["metrics"]["steps"] for e in bat) == env_kwargs["max_steps"]  # truncation reached


@pytest.mark.parametrize("policy", ["direct", "nf", "nf-aircraft"])
@pytest.mark.parametrize("suite,k,env_kwargs", CASES)
def test_batched_registry_policies_are_bit_identical(policy, suite, k, env_kwargs):
    """DirectPolicy and NFPolicy (batched per copy, no cross-copy arithmetic): every field equal."""
    if not is_batched(make_policy(policy)):
        pytest.skip(f"{policy} is not batched on this branch")
    scenario, seeds, opts = _entry(suite, k)
    seq, _ = evaluate_seeds(policy, scenario, seeds, opts, env_kwargs, mode="sequential")
    bat, _ = evaluate_seeds(policy, scenario, seeds, opts, env_kwargs)  # auto: batched
    for a, b in zip(seq, bat):
        assert a["seed"] == b["seed"]
        assert a["metrics"] == b["metrics"]


@pytest.mark.parametrize("policy", ["mvp", "mvp-3d"])
@pytest.mark.parametrize("suite,k,env_kwargs", CASES)
def test_batched_mvp_matches_sequential(policy, suite, k, env_kwargs):
    scenario, seeds, opts = _entry(suite, k)
    assert is_batched(make_policy(policy))
    seq, _ = evaluate_seeds(policy, scenario, seeds, opts, env_kwargs, mode="sequential")
    bat, (batch,) = evaluate_seeds(policy, scenario, seeds, opts, env_kwargs)  # auto: batched
    assert batch["steps"] == max(e["metrics"]["steps"] for e in bat)
    assert seq[0]["metrics"] == bat[0]["metrics"]  # copy 0 is not offset: bit-identical
    for a, b in zip(seq, bat):
        assert a["seed"] == b["seed"]
        _assert_close(a["metrics"], b["metrics"], rtol=1e-9)
    # summed over the batch, the MVP's counters of conflicts and resolutions equal the sequential sums
    for key in ("conflict_pair_steps", "resolution_aircraft_steps", "active_aircraft_steps"):
        assert batch["policy_stats"][key] == sum(e["policy_stats"][key] for e in seq)


def test_batch_of_one_copy_is_bit_identical_for_mvp():
    scenario, seeds, opts = _entry("atc5-quick", 3)
    seq, _ = evaluate_seeds("mvp", scenario, seeds, opts, mode="sequential")
    for a, s in zip(seq, seeds):
        (b,), _ = run_batch(make_policy("mvp"), scenario, [s], opts)
        assert a["metrics"] == b["metrics"]


def test_suite_results_format_and_loaders(tmp_path):
    res = evaluate_suite("mvp", "encounters-atc", out_dir=tmp_path, progress=False)
    assert res["batched"] is True and len(res["batches"]) == 2  # one batch per suite entry
    assert [e["scenario"] for e in res["episodes"]] == ["head_on_atc", "crossing_atc"]
    assert [b["scenario"] for b in res["batches"]] == ["head_on_atc", "crossing_atc"]
    assert res["seeds"] == [0, 1]
    for key in ("mean_path_efficiency", "system_path_efficiency", "los_count", "arrival_rate",
                "mean_control_effort_omega", "policy.resolution_rate"):
        assert res["summary"][key]["n"] == 2
    (loaded,) = load_results([tmp_path])
    assert loaded["summary"] == res["summary"]
    assert "system path eff" in format_table([loaded])
    seq = evaluate_suite("mvp", "encounters-atc", progress=False, mode="sequential")
    assert seq["batched"] is False and seq["batches"] == []
    for a, b in zip(seq["episodes"], res["episodes"]):
        assert a["metrics"] == b["metrics"]  # one copy per batch: bit-identical


def test_evaluate_scenario_path_batched(tmp_path):
    res = evaluate("mvp", "random_atc", 3, 10000, tmp_path, {"n_aircraft": 5}, progress=False)
    ref = evaluate("mvp", "random_atc", 3, 10000, None, {"n_aircraft": 5}, progress=False, mode="sequential")
    assert res["batched"] and not ref["batched"]
    assert [e["seed"] for e in res["episodes"]] == [10000, 10001, 10002]
    for key in ("los_count", "arrival_rate", "collisions"):
        assert res["summary"][key] == ref["summary"][key]
    assert (tmp_path / "results.json").exists()


def test_modes_are_validated():
    assert MODES == ("auto", "batched", "sequential")
    with pytest.raises(ValueError, match="mode must be one of"):
        evaluate_seeds("mvp", "random_atc", [10000], {"n_aircraft": 5}, mode="fast")
    with pytest.raises(ValueError, match="mode must be one of"):
        evaluate_suite("mvp", "atc5-quick", progress=False, mode="fast")
    with pytest.raises(ValueError, match="not batched"):
        run_batch(object(), "random_atc", [10000], {"n_aircraft": 5})
    with pytest.raises(ValueError, match="at least one seed"):
        run_batch(BatchedDirect(), "random_atc", [], {"n_aircraft": 5})
    with pytest.raises(ValueError, match="max_episodes"):
        evaluate_suite("mvp", "atc5-quick", progress=False, max_episodes=0)


def test_system_path_efficiency_counts_non_arrived_as_zero():
    acc = MetricsAccumulator(2, 4)
    acc.start[:] = 0.0
    acc.arrival_pos[:] = np.array([3.0, 4.0, 0.0])  # straight distance 5
    acc.path_length[:] = np.array([[5.0, 10.0, 20.0, 7.0], [5.0, 5.0, 5.0, 5.0]])
    acc.arrived[0] = [True, True, False, False]
    m = acc.finish(0)
    assert m.mean_path_efficiency == pytest.approx(0.75)  # (1 + 0.5) / 2 over arrived
    assert m.system_path_efficiency == pytest.approx(0.375)  # (1 + 0.5 + 0 + 0) / 4
    assert m.system_path_efficiency == pytest.approx(m.mean_path_efficiency * m.arrival_rate)
    none = acc.finish(1)  # nobody arrived
    assert none.mean_path_efficiency is None and none.system_path_efficiency == 0.0


def test_summarise_batch_policy_stats():
    eps = [{"seed": s, "metrics": {"los_count": s, "mean_path_efficiency": None}} for s in range(4)]
    batches = [{"seeds": [0, 1], "policy_stats": {"steps": 10, "x_rate": 0.5, "rise_max": 2.0}},
               {"seeds": [2, 3], "policy_stats": {"steps": 30, "x_rate": 0.25, "rise_max": 1.0}}]
    out = summarise(eps, batches)
    assert out["los_count"]["mean"] == 1.5 and out["mean_path_efficiency"]["n"] == 0
    assert out["policy.steps"] == {"mean": 10.0, "ci": None, "n": 4}  # 40 calls / 4 episodes
    assert out["policy.x_rate"]["mean"] == pytest.approx(0.375)  # episode-weighted
    assert out["policy.rise_max"]["mean"] == 2.0
