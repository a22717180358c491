"""Tests of the SB3 adapter, residual policies, training, saving/loading and resuming.

Everything is tiny (a few hundred timesteps) so the file runs in well under two minutes.
A goal-seeking stub stands in for the reference policy where the NF controller's exact
behaviour does not matter (it is stateless and cheap).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.utils import check_for_correct_spaces  # noqa: E402
from stable_baselines3.common.vec_env import VecCheckNan, VecEnv, VecMonitor  # noqa: E402

import nfair_env  # noqa: E402
from nfair_env.dynamics import controls_to_actions, wrap_angle  # noqa: E402
from nfair_env.scenarios import Workspace  # noqa: E402
from nfair_env.scenarios.builder import build_scenario  # noqa: E402
from nfair_env.units import FL, NM  # noqa: E402
from training.models import LearnedPolicy, load_policy, read_sidecar  # noqa: E402
from training.residual import (ResidualHook, compose_actions, init_residual_model, reference_actions,  # noqa: E402
                               safety_mask)
from training.train import list_checkpoints, run_episodes, train  # noqa: E402
from training.vec_env import NfairVecEnv  # noqa: E402

ENV_KW = {"substeps": 10}
TINY_PPO = dict(n_steps=16, batch_size=40, n_epochs=2)


class GoalStub:
    """Stateless goal seeker: turn toward the goal bearing at u_d, climb/descend toward it."""

    name = "goal_stub"

    def __init__(self) -> None:
        self.resets = 0

    def reset(self, env) -> None:
        self.resets += 1

    def controls(self, traffic, scenarios):
        """The batched protocol (a residual model's reference): (B, N, 3) controls."""
        lim = scenarios.limits
        d = traffic.goal - traffic.pos
        err = wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - traffic.heading)
        omega = np.clip(0.05 * err, -lim.omega_max, lim.omega_max)
        return np.stack([np.broadcast_to(lim.u_desired, omega.shape), 0.01 * d[..., 2], omega], axis=-1)

    def act(self, env):
        """A single-env act (not batched: the residual hook flies one per copy, on a CopyView)."""
        t, lim = env.traffic, env.scenario.limits  # the traffic is a batch of one
        d = t.goal[0] - t.pos[0]
        err = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - t.heading[0])
        omega = np.clip(0.05 * err, -lim.omega_max, lim.omega_max)
        a = controls_to_actions(lim.u_desired, 0.01 * d[:, 2], omega, lim)
        return {ag: a[env.agent_index(ag)] for ag in env.agents}


STUB = f"{__name__}:GoalStub"


def two_aircraft_atc(max_steps: int = 4):
    """Aircraft 0 is 3 km before its goal, aligned (arrives in the first 10 s step);
    aircraft 1 is 40 km away with a 100 km route."""
    z = 300 * FL
    start = np.array([[0.0, 0.0, z], [0.0, 40_000.0, z]])
    goal = np.array([[3_000.0, 0.0, z], [100_000.0, 40_000.0, z]])
    ws = Workspace("cylinder", (0.0, 0.0, 0.0), 200_000.0, 100 * FL, 450 * FL)
    return build_scenario("two_atc", start, goal, "si", ws, max_steps * 10, arrival_radius=1.0 * NM)


def _params(model):
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


# ---------------------------------------------------------------------- adapter API
def test_vecenv_api_and_spaces():
    venv = NfairVecEnv("random_atc", n_envs=2, env_kwargs={"substeps": 10, "max_steps": 25}, seed=3)
    assert isinstance(venv, VecEnv)
    n = venv.n_aircraft
    assert venv.num_envs == 2 * n
    base = nfair_env.parallel_env("random_atc", **ENV_KW)
    check_for_correct_spaces(venv, base.observation_space("aircraft_0"), base.action_space("aircraft_0"))
    wrapped = VecMonitor(VecCheckNan(venv, raise_exception=True))
    obs = wrapped.reset()
    assert obs.shape == (venv.num_envs,) + venv.observation_space.shape and obs.dtype == np.float32
    rng = np.random.default_rng(0)
    n_done = 0
    for _ in range(60):  # bounded
        obs, rew, done, infos = wrapped.step(rng.uniform(-1, 1, (venv.num_envs, 3)).astype(np.float32))
        assert obs.shape == (venv.num_envs,) + venv.observation_space.shape and obs.dtype == np.float32
        assert rew.shape == (venv.num_envs,) and done.shape == (venv.num_envs,) and done.dtype == bool
        assert len(infos) == venv.num_envs and all("TimeLimit.truncated" in i for i in infos)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
        assert np.all(obs >= venv.observation_space.low) and np.all(obs <= venv.observation_space.high)
        for k in np.flatnonzero(done):
            term = infos[k]["terminal_observation"]
            assert term.shape == venv.observation_space.shape and term.dtype == np.float32
            assert venv.observation_space.contains(term)
            assert "outcome" in infos[k] and "episode" in infos[k]  # env info + VecMonitor stats
            n_done += 1
        # respawn keeps every slot live
        assert all(len(e.agents) == n for e in venv.envs)
    assert n_done > 0
    # get/set_attr and env_method address the copy of each slot
    assert venv.get_attr("n_slots") == [n] * venv.num_envs
    assert venv.get_attr("render_mode", indices=[0, n]) == [None, None]
    venv.set_attr("_probe", 7, indices=[n])
    assert not hasattr(venv.envs[0], "_probe") and venv.envs[1]._probe == 7
    assert venv.env_method("observe_slots", indices=[0])[0].shape == (n, venv.observation_space.shape[0])
    assert venv.env_is_wrapped(VecMonitor) == [False] * venv.num_envs
    assert venv.copy_and_slot(n + 2) == (1, 2)
    wrapped.close()


def test_vecenv_seeding_reproducible():
    def rollout(seed):
        venv = NfairVecEnv("random_atc", n_envs=2, env_kwargs={"substeps": 10, "max_steps": 15})
        venv.seed(seed)
        out = [venv.reset()]
        rng = np.random.default_rng(1)
        for _ in range(40):  # bounded; crosses automatic copy resets (max_steps 15)
            o, r, d, _ = venv.step(rng.uniform(-1, 1, (venv.num_envs, 3)))
            out += [o, r, d.astype(np.float32)]
        return out

    a, b, c = rollout(5), rollout(5), rollout(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


# ---------------------------------------------------------------------- per-aircraft done semantics
def _reference_run(sc, steps):
    """Plain parallel-API run with zero actions: list of (obs, term, trunc) dicts per step."""
    env = nfair_env.parallel_env(sc, **ENV_KW)
    first, _ = env.reset(seed=0)
    out = []
    for _ in range(steps):  # bounded
        if not env.agents:
            break
        obs, _, term, trunc, _ = env.step({a: np.zeros(3, np.float32) for a in env.agents})
        out.append((obs, term, trunc))
    return first, out


def test_early_finisher_done_once_without_respawn():
    sc = two_aircraft_atc(max_steps=4)
    first, ref = _reference_run(sc, 10)
    assert len(ref) == 4 and ref[0][1]["aircraft_0"]  # arrives at step 1, the other truncates at 4
    venv = NfairVecEnv(sc, n_envs=1, env_kwargs=ENV_KW, respawn=False, seed=0)
    obs = venv.reset()
    assert np.array_equal(obs[1], first["aircraft_1"])
    dones = np.zeros(2, int)
    for t in range(4):  # exactly the episode
        obs, rew, done, infos = venv.step(np.zeros((2, 3), np.float32))
        dones += done
        if t == 0:
            assert done.tolist() == [True, False]
            np.testing.assert_array_equal(infos[0]["terminal_observation"], ref[0][0]["aircraft_0"])
            assert infos[0]["TimeLimit.truncated"] is False and infos[0]["outcome"] == "arrived"
            assert np.all(obs[0] == 0)  # dead from now on
        elif t < 3:
            assert done.tolist() == [False, False]
            assert infos[0].get("dead") and rew[0] == 0 and np.all(obs[0] == 0)
            np.testing.assert_array_equal(obs[1], ref[t][0]["aircraft_1"])
        else:  # the copy's episode ends: aircraft 1 truncated, then the copy is reset
            assert done.tolist() == [False, True]
            np.testing.assert_array_equal(infos[1]["terminal_observation"], ref[3][0]["aircraft_1"])
            assert infos[1]["TimeLimit.truncated"] is True and infos[1]["outcome"] == "truncated"
            assert "episode_metrics" in infos[1]
            np.testing.assert_array_equal(obs[0], first["aircraft_0"])
            np.testing.assert_array_equal(obs[1], first["aircraft_1"])
    assert dones.tolist() == [1, 1]


def test_early_finisher_respawned():
    sc = two_aircraft_atc(max_steps=4)
    _, ref = _reference_run(sc, 1)
    venv = NfairVecEnv(sc, n_envs=1, env_kwargs=ENV_KW, respawn=True, seed=0)
    venv.reset()
    obs, rew, done, infos = venv.step(np.zeros((2, 3), np.float32))
    assert done.tolist() == [True, False]
    np.testing.assert_array_equal(infos[0]["terminal_observation"], ref[0][0]["aircraft_0"])
    assert infos[0]["TimeLimit.truncated"] is False
    env = venv.envs[0]
    assert len(env.agents) == 2  # refilled
    np.testing.assert_array_equal(obs[:2], env.observe_slots())
    assert not np.array_equal(obs[0], infos[0]["terminal_observation"])
    for _ in range(2):  # steps 2, 3: the respawned aircraft (same 3 km route, rotated) arrives again
        obs, rew, done, infos = venv.step(np.zeros((2, 3), np.float32))
        assert done.tolist() == [True, False]
        assert infos[0]["outcome"] == "arrived" and infos[0]["TimeLimit.truncated"] is False
        assert len(env.agents) == 2
    obs, rew, done, infos = venv.step(np.zeros((2, 3), np.float32))  # step 4: the env's max_steps
    assert done.tolist() == [True, True]
    assert infos[0]["TimeLimit.truncated"] is False  # terminated (arrived) in the last step
    assert infos[1]["TimeLimit.truncated"] is True and infos[1]["outcome"] == "truncated"
    assert env.agents == env.possible_agents  # the copy was reset


def test_residual_hook_obs_and_composition():
    hook = ResidualHook(GoalStub, scale=0.3, obs_includes_nf_action=True)
    venv = NfairVecEnv("random_atc", n_envs=2, env_kwargs=ENV_KW, hook=hook, seed=0)
    obs = venv.reset()
    d = venv.base_observation_space.shape[0]
    assert venv.observation_space.shape == (d + 3,)
    assert all(p.resets == 1 for p in hook.policies)
    env0 = venv.envs[0]
    ref = reference_actions(GoalStub(), env0)
    np.testing.assert_allclose(obs[:venv.n_aircraft, d:], ref, atol=1e-6)
    # zero residual -> the reference action is executed
    zeros = np.zeros((venv.n_copies, venv.n_aircraft, 3))
    np.testing.assert_allclose(hook.transform(venv.sim, zeros)[0], ref)
    np.testing.assert_allclose(compose_actions(np.array([[0.9, 0, -0.95]]), np.array([[1.0, 2.0, -1.0]]), 0.3),
                               [[1.0, 0.3, -1.0]])
    for _ in range(30):  # bounded
        obs, _, done, infos = venv.step(np.zeros((venv.num_envs, 3), np.float32))
        assert venv.observation_space.contains(obs[0])
        for k in np.flatnonzero(done):
            assert infos[k]["terminal_observation"].shape == (d + 3,)


def test_safety_mask():
    from nfair_env.observations import NEIGHBOUR_DIM, OWN_DIM

    obs = np.zeros((3, OWN_DIM + 2 * NEIGHBOUR_DIM), np.float32)
    obs[0, OWN_DIM + 6], obs[0, OWN_DIM + 7] = 1.2, 1.0  # present, s = 1.2
    obs[1, OWN_DIM + NEIGHBOUR_DIM + 6], obs[1, OWN_DIM + NEIGHBOUR_DIM + 7] = 3.0, 1.0
    obs[2, OWN_DIM + 6] = 0.5  # absent (mask 0)
    assert safety_mask(obs, 1.5).tolist() == [True, False, False]
    assert safety_mask(obs, None).tolist() == [False, False, False]
    out = compose_actions(np.zeros((3, 3)), np.ones((3, 3)), 0.3, safety_mask(obs, 1.5))
    np.testing.assert_allclose(out, [[0, 0, 0], [0.3] * 3, [0.3] * 3])


# ---------------------------------------------------------------------- training
def _tiny(tmp_path, name, **kw):
    args = dict(algo="ppo", scenario="random_atc", timesteps=240, seed=11, out_dir=tmp_path / name, n_envs=1,
                env_kwargs=ENV_KW, eval_every=0, checkpoint_every=0, tensorboard=False, reference=STUB,
                algo_kwargs=TINY_PPO)
    args.update(kw)
    return train(**args)


def test_seeded_training_is_reproducible(tmp_path):
    a = _tiny(tmp_path, "a")
    b = _tiny(tmp_path, "b")
    c = _tiny(tmp_path, "c", seed=12)
    assert a.num_timesteps == b.num_timesteps == 240
    pa, pb, pc = _params(a.model), _params(b.model), _params(c.model)
    assert all(torch.equal(pa[k], pb[k]) for k in pa)
    assert not all(torch.equal(pa[k], pc[k]) for k in pa)


def test_untrained_residual_equals_reference(tmp_path):
    res = _tiny(tmp_path, "r0", residual=True, timesteps=1, algo_kwargs=dict(TINY_PPO))
    model = res.model
    init_residual_model(model)  # undo the single update: exactly zero mean again
    pol = LearnedPolicy(model, read_sidecar(res.model_path), reference=GoalStub())
    env = nfair_env.parallel_env("random_atc", **ENV_KW)
    env.reset(seed=4)
    pol.reset(env)
    for _ in range(5):  # bounded
        acts = pol.act(env)
        ref = GoalStub().act(env)
        for a in env.agents:
            np.testing.assert_allclose(acts[a], ref[a], atol=1e-6)
        env.step(acts)


@pytest.mark.parametrize("algo,residual,reference", [("ppo", False, STUB), ("sac", True, STUB), ("ppo", True, "nf")])
def test_train_save_load_evaluate(tmp_path, algo, residual, reference):
    if reference == "nf":
        pytest.importorskip("baselines.nf")
    kw = dict(algo_kwargs=TINY_PPO) if algo == "ppo" else dict(
        algo_kwargs=dict(batch_size=32, learning_starts=0, gradient_steps=1, buffer_size=2000))
    env_kwargs = {"substeps": 10, "max_steps": 20}
    run = tmp_path / algo
    res = _tiny(tmp_path, algo, algo=algo, residual=residual, timesteps=160, env_kwargs=env_kwargs,
                eval_every=80, eval_episodes=1, reference=reference, **kw)
    assert res.model_path == run / "model.zip" and res.model_path.is_file()
    meta = json.loads((run / "model.json").read_text())
    assert meta["algo"] == algo and meta["residual"] is residual and meta["num_timesteps"] == res.num_timesteps
    assert meta["reference"] == reference
    lines = [json.loads(s) for s in (run / "eval_log.jsonl").read_text().splitlines()]
    assert len(lines) >= 2 and lines[-1]["timesteps"] == res.num_timesteps
    assert lines[0]["reference"]["episodes"] == 1 and "mean_path_efficiency" in lines[0]["policy"]

    # a module:Class reference in the metadata is not imported by the safe loader: give it
    pol = load_policy(run, reference=GoalStub() if reference == STUB else None)
    assert pol.residual is residual and pol.name.endswith(algo)
    # the loaded policy acts exactly like the in-memory model
    mem = LearnedPolicy(res.model, meta)
    [m] = run_episodes(pol, "random_atc", env_kwargs, [123])
    [m2] = run_episodes(mem, "random_atc", env_kwargs, [123])
    assert m.to_dict() == m2.to_dict()
    assert m.limit_violations == 0 and m.steps > 0
    env = nfair_env.parallel_env("random_atc", **env_kwargs)
    env.reset(seed=1)
    pol.reset(env)
    acts = pol.act(env)
    assert set(acts) == set(env.agents)
    assert all(a.shape == (3,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1) for a in acts.values())


class _Interrupt(BaseCallback):
    """Raises KeyboardInterrupt at the first rollout start at or after ``at`` timesteps."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self.at:
            raise KeyboardInterrupt

    def _on_step(self) -> bool:
        return True


class _Record(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.start = None
        self.params = None
        self.seen: list[int] = []

    def _on_training_start(self) -> None:
        self.start = self.num_timesteps
        self.params = _params(self.model)

    def _on_step(self) -> bool:
        self.seen.append(self.num_timesteps)
        return True


def test_interrupt_and_resume(tmp_path):
    out = tmp_path / "run"
    # rollout = n_steps 16 * 5 aircraft = 80 timesteps
    first = _tiny(tmp_path, "run", timesteps=400, checkpoint_every=80, callbacks=[_Interrupt(160)])
    assert first.interrupted and first.num_timesteps == 160 and first.model_path is None
    assert not (out / "model.zip").exists()
    assert [n for n, _ in list_checkpoints(out)] == [80, 160]
    assert read_sidecar(out / "checkpoints" / "step_160.zip")["num_timesteps"] == 160
    saved = _params(load_policy(out / "checkpoints" / "step_160.zip").model)

    rec = _Record()
    second = _tiny(tmp_path, "run", timesteps=400, checkpoint_every=80, resume=True, callbacks=[rec])
    assert rec.start == 160 and rec.seen[0] > 160
    assert all(torch.equal(saved[k], rec.params[k]) for k in saved)
    assert not second.interrupted and second.num_timesteps == 400
    assert read_sidecar(out / "model.zip")["num_timesteps"] == 400
    assert [n for n, _ in list_checkpoints(out)] == [80, 160, 240, 320]
    # resuming a finished run does nothing more
    third = _tiny(tmp_path, "run", timesteps=400, resume=True)
    assert third.num_timesteps == 400


def test_scenario_object_round_trip(tmp_path):
    sc = two_aircraft_atc(max_steps=30)
    res = _tiny(tmp_path, "obj", scenario=sc, timesteps=80, algo_kwargs=dict(n_steps=40, batch_size=40, n_epochs=1))
    meta = read_sidecar(res.model_path)
    assert meta["scenario"] == "two_atc" and meta["scenario_dict"] is not None
    from training.models import make_env_from_meta

    pol = load_policy(res.model_path)
    env = make_env_from_meta(pol.meta)
    env.reset(seed=0)
    pol.reset(env)
    np.testing.assert_array_equal(env.scenario.start_pos, sc.start_pos)
    for _ in range(35):  # bounded: max_steps 30
        if not env.agents:
            break
        env.step(pol.act(env))
    assert not env.agents


def test_cli_helpers(tmp_path, capsys):
    import argparse

    from training.train import add_train_arguments, run_train

    parser = add_train_arguments(argparse.ArgumentParser())
    args = parser.parse_args(["--algo", "ppo", "--scenario", "random_atc", "--timesteps", "80", "--seed", "1",
                              "--out", str(tmp_path / "cli"), "--n-envs", "1", "--substeps", "10",
                              "--eval-every", "0", "--checkpoint-every", "0", "--no-tensorboard", "--no-progress",
                              "--final-episodes", "1"])
    assert run_train(args) == 0
    out = capsys.readouterr().out
    assert "trained" in out and "| nf |" in out and "| direct |" in out
    assert (tmp_path / "cli" / "scoreboard.md").exists() and (tmp_path / "cli" / "final" / "model" / "results.json").exists()
    meta = read_sidecar(tmp_path / "cli" / "model.zip")
    assert meta["env_kwargs"] == {"substeps": 10} and meta["seed"] == 1 and meta["num_timesteps"] >= 80


def test_nf_residual_hook_with_case2_filter():
    nfc = pytest.importorskip("baselines.nf")
    hook = ResidualHook(nfc.NFPolicy, scale=0.3, safety_sep=1.5, safety_case2=True)
    venv = NfairVecEnv("circle_atc", n_envs=1, env_kwargs={"substeps": 10, "n_aircraft": 6, "max_steps": 30},
                       hook=hook, respawn=False, seed=0)
    venv.reset()
    for _ in range(40):  # bounded: max_steps 30, then the copy resets
        obs, _, done, infos = venv.step(np.ones((venv.num_envs, 3), np.float32))
        mask = hook.override
        assert mask is not None and mask.shape == (1, venv.n_aircraft)
        assert venv.observation_space.contains(obs[0])
    # where the filter is on, the executed action is the NF action itself
    hook.override = np.ones((1, venv.n_aircraft), bool)
    np.testing.assert_allclose(hook.transform(venv.sim, np.ones((1, venv.n_aircraft, 3))), hook.ref)


def test_suite_seeds_are_held_out_from_training_seeds():
    from training import suites
    from training.vec_env import HELD_OUT_MAX, HELD_OUT_MIN, NfairVecEnv

    suites._check_disjoint()
    venv = NfairVecEnv("random", n_envs=2, env_kwargs={"n_aircraft": 2}, seed=3)
    draws = [venv._next_seed(k) for k in range(2) for _ in range(3000)]  # bounded
    assert not any(HELD_OUT_MIN <= s < HELD_OUT_MAX for s in draws)
    venv.close()


def test_select_best_checkpoint(tmp_path):
    from training.select import select_best

    out = tmp_path / "sel"
    _tiny(tmp_path, "sel", timesteps=160, checkpoint_every=80)
    res = select_best(out, suite="encounters-atc", progress=False)
    names = [c["model"] for c in res["candidates"]]
    assert names[0] == "checkpoints/step_80.zip" and names[-1] == "model.zip" and len(names) >= 2, names
    assert res["best"]["model"] in {c["model"] for c in res["candidates"]}
    assert (out / "best_model.zip").stat().st_size > 1000 and read_sidecar(out / "best_model.zip")["algo"] == "ppo"
    assert json.loads((out / "selection.json").read_text())["suite"] == "encounters-atc"


def test_select_from_the_runs_own_evaluation_log(tmp_path):
    """--from-log: checkpoints scored from eval_log.jsonl records on the suite's seeds (no re-run);
    one without a record is skipped with a warning; the best 0-LoS one wins."""
    from training.select import select_best
    from training.suites import get_suite
    from training.train import append_jsonl

    out = tmp_path / "sel"
    _tiny(tmp_path, "sel", timesteps=160, checkpoint_every=80)
    steps = sorted(int(read_sidecar(p, warn=False)["num_timesteps"]) for p in (out / "checkpoints").glob("step_*.zip"))
    final = int(read_sidecar(out / "model.zip", warn=False)["num_timesteps"])
    seeds = [s for e in get_suite("encounters-atc") for s in e.seeds]
    scores = {steps[0]: (0.95, 0.0), final: (0.99, 1.0)}  # the straighter one lost separation
    (out / "eval_log.jsonl").unlink(missing_ok=True)
    for n, (eff, los) in scores.items():
        append_jsonl(out / "eval_log.jsonl", {"timesteps": n, "seeds": seeds, "eval_suite": "encounters-atc",
                                              "policy": {"mean_path_efficiency": eff, "los_count": los,
                                                         "collisions": 0.0, "arrival_rate": 1.0}})
    res = select_best(out, suite="encounters-atc", progress=False, from_log=True)
    assert "model.zip" in {c["model"] for c in res["candidates"]}
    assert res["best"]["model"] == f"checkpoints/step_{steps[0]}.zip" and res["from_log"]
    (out / "eval_log.jsonl").unlink()
    append_jsonl(out / "eval_log.jsonl", {"timesteps": steps[0], "seeds": seeds, "eval_suite": "encounters-atc",
                                          "policy": {"mean_path_efficiency": 0.9, "los_count": 0.0,
                                                     "collisions": 0.0, "arrival_rate": 1.0}})
    with pytest.warns(UserWarning, match="no evaluation"):
        res = select_best(out, suite="encounters-atc", progress=False, from_log=True)
    assert [c["model"] for c in res["candidates"]] == [f"checkpoints/step_{steps[0]}.zip"]
