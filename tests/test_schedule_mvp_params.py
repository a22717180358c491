"""The ``mvp-params`` schedule (training/schedule.py): MVP's look-ahead, dv share and method per
aircraft; constant choices are the plain resolvers; schedule models fly batched (flows too)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.mvp import MVPOptions, MVPPolicy  # noqa: E402
from nfair_env.dynamics import controls_to_actions  # noqa: E402
from training.evaluate import evaluate_seeds, run_batch  # noqa: E402
from training.models import LearnedPolicy  # noqa: E402
from training.schedule import MVP_PARAM_CHOICES, N_CPA_FEATURES, SCHEDULES, BatchedScheduleController, ScheduleHook  # noqa: E402
from training.vec_env import NfairVecEnv, SlotHook  # noqa: E402

KW = {"n_aircraft": 10, "density": 60.0, "substeps": 1}
FLOW = {"density": 20.0, "radius": 30 * 1852.0, "duration": 1200.0, "warmup": 300.0}


class _ResolverHook(SlotHook):
    def __init__(self, controls) -> None:
        self.controls = controls

    def transform(self, sim, actions):
        c = self.controls(sim)
        a = controls_to_actions(c[..., 0], c[..., 1], c[..., 2], sim.scenarios.limits)
        return a * sim.traffic.active[..., None]


def _reference(choice: int):
    """The plain MVP a constant choice must equal: (policy, controls kwargs)."""
    f_look, share, three_d = MVP_PARAM_CHOICES[choice]
    opts = MVPOptions(method="3d" if three_d else "horizontal", lookahead=None if f_look == 1.0 else 300.0 * f_look)
    pol = MVPPolicy(opts)
    if share == 1.0:
        return pol, lambda s: pol.controls(s.traffic, s.scenarios)
    return pol, lambda s: pol.controls(s.traffic, s.scenarios, dv_scale=np.full(s.traffic.active.shape, share))


def test_choices_are_small_and_default_is_bluesky_mvp():
    spec = SCHEDULES["mvp-params"]
    assert 6 <= len(spec.choices) <= 9 and spec.choices[spec.default_index] == (1.0, 1.0, 0.0)
    assert len(set(spec.choices)) == len(spec.choices)


@pytest.mark.parametrize("choice", range(len(MVP_PARAM_CHOICES)))
def test_constant_choice_is_the_plain_resolver(choice):
    """Every aircraft holding one (look-ahead, share, method) flies exactly MVP with it, every step."""
    _, ctl = _reference(choice)
    sched = NfairVecEnv("random_atc", n_envs=2, env_kwargs=KW, hook=ScheduleHook("mvp-params"), decision_every=5,
                        seed=3)
    ref = NfairVecEnv("random_atc", n_envs=2, env_kwargs=KW, hook=_ResolverHook(ctl), decision_every=5, seed=3)
    sched.reset()
    ref.reset()
    for _ in range(30):  # bounded: 30 decisions = 150 simulator steps
        sched.step_async(np.full(sched.num_envs, choice))
        sched.step_wait()
        ref.step_async(np.zeros((ref.num_envs, 3)))
        ref.step_wait()
        np.testing.assert_array_equal(sched.sim.traffic.pos, ref.sim.traffic.pos)
    assert sched.hook.core.policy.stats.conflict_pair_steps > 0


class _ConstantModel:
    """Stands in for an SB3 model with Discrete actions: always the same choice (or random ones)."""

    def __init__(self, choice, obs_dim: int) -> None:
        from gymnasium import spaces

        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.choice = choice
        self.rng = np.random.default_rng(0)
        self.seen = 0

    def predict(self, obs, deterministic=True):
        self.seen += len(obs)
        assert obs.ndim == 2 and np.all(np.isfinite(obs))
        if self.choice is None:
            return self.rng.integers(0, len(MVP_PARAM_CHOICES), len(obs)), None
        return np.full(len(obs), self.choice), None


def _obs_dim(scenario, kw):
    import nfair_env

    env = nfair_env.parallel_env(scenario, **kw)
    return env.observation_space(env.possible_agents[0]).shape[0] + len(MVP_PARAM_CHOICES) + N_CPA_FEATURES


@pytest.mark.parametrize("scenario,opts", [("random_atc", KW), ("flow", FLOW)])
def test_batched_schedule_model_with_choice_zero_scores_as_mvp(scenario, opts):
    """A schedule model flies batched (LearnedPolicy.controls, sim=); choice 0 everywhere gives
    MVP's episodes exactly, on flows too (flights entering slots start from the default)."""
    model = _ConstantModel(0, _obs_dim(scenario, opts))
    pol = LearnedPolicy(model, {"schedule": "mvp-params", "decision_every": 10, "algo": "ppo"})
    assert pol.batched
    seeds = [20000, 20001]
    eps, _ = run_batch(pol, scenario, seeds, scenario_options=opts)
    ref, _ = run_batch(MVPPolicy(), scenario, seeds, scenario_options=opts)
    assert [e["metrics"] for e in eps] == [e["metrics"] for e in ref]
    assert model.seen > 0


def test_random_choices_on_flows_run_and_count():
    """Mixed choices on flows: finite metrics, every choice used."""
    model = _ConstantModel(None, _obs_dim("flow", FLOW))
    ctl = BatchedScheduleController(model, "mvp-params", decision_every=10)
    eps, _ = run_batch(ctl, "flow", [20000], scenario_options=FLOW)
    m = eps[0]["metrics"]
    assert m["flight_hours"] > 0 and np.isfinite(m["los_per_flight_hour"])
    assert np.all(ctl.choice_counts > 0)


def test_evaluate_seeds_takes_the_batched_path_for_schedules():
    model = _ConstantModel(0, _obs_dim("random_atc", KW))
    pol = LearnedPolicy(model, {"schedule": "mvp-params", "decision_every": 10, "algo": "ppo"})
    eps, batches = evaluate_seeds("sched", "random_atc", [20000], env_kwargs=KW, policy=pol)
    assert batches and eps[0]["metrics"]["arrival_rate"] is not None


def test_controls_need_the_simulator():
    model = _ConstantModel(0, 10)
    ctl = BatchedScheduleController(model, "mvp-params", decision_every=10)
    with pytest.raises(ValueError, match="observe="):
        ctl.controls(None, None)


def test_sequential_path_on_flows_scores_as_mvp():
    """The PettingZoo path (ScheduleController, flights entering and leaving) with choice 0 is MVP."""
    model = _ConstantModel(0, _obs_dim("flow", FLOW))
    pol = LearnedPolicy(model, {"schedule": "mvp-params", "decision_every": 10, "algo": "ppo"})
    eps, _ = evaluate_seeds("sched", "flow", [20000], scenario_options=FLOW, policy=pol, mode="sequential")
    ref, _ = evaluate_seeds("mvp", "flow", [20000], scenario_options=FLOW, mode="sequential")
    keys = ("los", "conflicts", "flight_hours", "mean_extra_distance", "collisions")
    assert {k: eps[0]["metrics"][k] for k in keys} == {k: ref[0]["metrics"][k] for k in keys}
    assert model.seen > 0
