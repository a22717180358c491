"""benchmarks/flow_target_check.py: issue 17's target on a synthetic density sweep."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def check():
    spec = importlib.util.spec_from_file_location("flow_target_check", ROOT / "benchmarks" / "flow_target_check.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.check


def _run(policy, density, los, extra=1.0, dep=0.5, collisions=0):
    eps = [{"seed": 30000 + i, "metrics": {"los_per_flight_hour": los[i], "mean_extra_distance": extra + 0.01 * i,
                                            "dep": dep, "collisions": collisions}} for i in range(len(los))]
    return {"policy": policy, "density": density, "episodes": eps}


def _result(model_los_hi, model_train_density, tmp_path):
    model = str(tmp_path / "m" / "best_model.zip")
    (tmp_path / "m").mkdir(exist_ok=True)
    meta = {"config": {"env_kwargs": {"density": model_train_density}}}
    (tmp_path / "m" / "best_model.json").write_text(json.dumps(meta))
    mvp_hi = [2.0, 2.2, 1.8, 2.1, 1.9]
    runs = []
    for d, mvp_los in ((20.0, [0.0] * 5), (60.0, mvp_hi), (80.0, mvp_hi)):
        runs.append(_run("mvp", d, mvp_los))
        runs.append(_run(model, d, mvp_los if d == 20.0 else model_los_hi))
    return {"policies": ["mvp", model], "runs": runs}


def test_a_model_with_under_half_of_mvps_los_meets_the_target(check, tmp_path):
    text = check(_result([0.5, 0.7, 0.6, 0.4, 0.8], 100.0, tmp_path))
    assert "**Target met.**" in text and "MISS" not in text
    assert "(trained at density 100)" in text


def test_a_model_equal_to_mvp_misses_and_says_by_how_much(check, tmp_path):
    text = check(_result([2.0, 2.2, 1.8, 2.1, 1.9], 100.0, tmp_path))
    assert "**Target missed.**" in text
    assert "MISS (by 1 LoS/h over half of MVP's; CI upper 0 >= 0)" in text


def test_a_significantly_worse_model_is_flagged_at_that_density(check, tmp_path):
    text = check(_result([4.0, 4.3, 3.9, 4.2, 4.1], 100.0, tmp_path))
    assert "MISS (worse at 60, 80)" in text
