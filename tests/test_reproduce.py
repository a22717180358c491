"""The paper's section VI remarks, measured on our paper5 runs (both NF laws)."""

import json

import pytest

from baselines.reproduce import format_claims, reproduce_paper


@pytest.fixture(scope="module")
def claims(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    rows = reproduce_paper(out)
    return out, rows


def holds(rows, cid, law):
    return next(r for r in rows if r["claim"] == cid and r["law"] == law)


@pytest.mark.slow
@pytest.mark.parametrize("law", ["faithful", "forward"])
@pytest.mark.parametrize("cid", ["arrive", "speed", "angle", "ac1", "ac5"])
def test_claims_that_hold_for_both_laws(claims, cid, law):
    _, rows = claims
    r = holds(rows, cid, law)
    assert r["holds"], r["evidence"]


@pytest.mark.slow
def test_climbing_circle_only_with_forward_law(claims):
    _, rows = claims
    assert holds(rows, "ac4", "forward")["holds"]
    faithful = holds(rows, "ac4", "faithful")
    assert not faithful["holds"]  # docs/design/nf.md §9.1: the law as written slides back and forth instead
    assert faithful["evidence"]["reversing_steps"] > 100


@pytest.mark.slow
def test_outputs_written(claims):
    out, rows = claims
    data = json.loads((out / "claims.json").read_text())
    assert len(data["claims"]) == len(rows) and all({"text", "holds", "evidence"} <= set(r) for r in data["claims"])
    for law in ("faithful", "forward"):
        for f in data["runs"][law]["figures"]:
            assert (out / f).stat().st_size > 10_000
    assert "does not hold" in format_claims(rows)
