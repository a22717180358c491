"""The single-agent ownship env (``nfair/Ownship-v0``), its native vector version, and ``ownship_encounters``."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import nfair_env
from nfair_env.conflicts import detect
from nfair_env.ownship import OwnshipEnv, OwnshipVectorEnv
from nfair_env.scenarios import make_scenario
from nfair_env.sim import OUTCOME_NAMES
from nfair_env.validation import InputError

ID = "nfair/Ownship-v0"
TRAFFIC = ("mvp", "direct", "nf-aircraft")


def _rollout(env, actions):
    """(obs, reward, terminated, truncated) of each step of ``actions`` (bounded by len(actions))."""
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.copy(), r, term, trunc, info))
        if term or trunc:
            break
    return out


# ---------------------------------------------------------------- registration
def test_ids_registered_on_import_with_string_entry_points():
    spec = gym.spec(ID)
    assert spec.entry_point == "nfair_env.ownship.env:OwnshipEnv"
    assert spec.vector_entry_point == "nfair_env.ownship.vector:OwnshipVectorEnv"
    nfair_env.registration.register_envs()  # idempotent
    assert gym.spec(ID) is spec


def test_import_registers_without_heavy_imports():
    code = ("import sys, gymnasium, nfair_env; assert 'nfair/Ownship-v0' in gymnasium.registry; "
            "heavy = [m for m in ('nfair_env.ownship', 'baselines', 'torch', 'stable_baselines3', 'matplotlib.pyplot') "
            "if m in sys.modules]; assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_module_prefix_imports_nfair_env():
    code = "import gymnasium as gym; env = gym.make('nfair_env:nfair/Ownship-v0'); env.reset(seed=0)"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_nfair_v0_module_is_the_multi_agent_env():
    from nfair_env import nfair_v0

    env = nfair_v0.parallel_env(scenario="random_atc", n_aircraft=3)
    obs, _ = env.reset(seed=0)
    assert env.metadata["name"] == "nfair_v0" and len(obs) == 3
    assert nfair_v0.parallel_env is nfair_env.parallel_env and nfair_v0.raw_env is nfair_env.raw_env
    aec = nfair_v0.env(scenario="paper5")
    aec.reset(seed=0)
    assert aec.agent_selection == "aircraft_0"
    assert nfair_v0.vector_env("random_atc", num_envs=2, n_aircraft=3).reset(seed=0)[0].shape[:2] == (2, 3)


# ---------------------------------------------------------------- single env
@pytest.mark.parametrize("traffic", TRAFFIC)
def test_check_env_passes_without_warnings(traffic):
    env = gym.make(ID, traffic_policy=traffic)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [str(w.message) for w in caught]


def test_spaces_and_ownship_row():
    env = gym.make(ID, n_intruders=3)
    u = env.unwrapped
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    assert env.observation_space.shape == (u.sim.obs_dim,) and env.observation_space.dtype == np.float32
    obs, info = env.reset(seed=3)
    assert info == {} and u.sim.n_aircraft == 4
    np.testing.assert_array_equal(obs, u.sim.observe()[0, 0])
    for a in np.random.default_rng(0).uniform(-1, 1, (20, 3)).astype(np.float32):
        obs, r, _, _, info = env.step(a)
        assert obs in env.observation_space and isinstance(r, float)
        assert set(info) == {"outcome", "los"} and info["outcome"] in (0, *OUTCOME_NAMES)
        np.testing.assert_array_equal(obs, u.sim.observe()[0, 0])
        assert r == pytest.approx(float(u.sim.rewards.total()[0, 0]))


def test_observation_size_follows_n_neighbours():
    env = OwnshipEnv(traffic_policy="direct", n_neighbours=2)
    assert env.observation_space.shape == (13 + 8 * 2,) and env.reset(seed=0)[0].shape == (29,)


def test_chosen_ownship_slot():
    env = OwnshipEnv("random_atc", traffic_policy="direct", ownship=2, n_aircraft=4)
    obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(obs, env.sim.observe()[0, 2])
    env.step(np.array([1.0, 0.0, 1.0], np.float32))
    assert env.sim.traffic.u[0, 2] == pytest.approx(env.sim.scenarios.limits.u_max[0, 2])  # the agent's action


def test_seeded_episodes_are_deterministic():
    actions = np.random.default_rng(7).uniform(-1, 1, (60, 3)).astype(np.float32)
    runs = []
    for seed in (11, 11, 12):
        env = gym.make(ID)
        obs0, _ = env.reset(seed=seed)
        runs.append((obs0, _rollout(env, actions)))
    (o_a, a), (o_b, b), (o_c, _) = runs
    np.testing.assert_array_equal(o_a, o_b)
    assert len(a) == len(b) == 60
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]
    assert not np.array_equal(o_a, o_c)


def test_seed_draws_the_parallel_envs_scenario():
    env = gym.make(ID, n_intruders=2)
    env.reset(seed=5)
    pz = nfair_env.parallel_env(scenario="ownship_encounters", n_intruders=2)
    pz.reset(seed=5)
    np.testing.assert_array_equal(env.unwrapped.sim.scenarios.start_pos[0], pz.scenario.start_pos)


def test_episode_ends_with_the_ownship_and_needs_reset():
    env = OwnshipEnv(traffic_policy="direct", max_steps=25)
    env.reset(seed=0)
    steps = _rollout(env, np.zeros((30, 3), np.float32))
    assert len(steps) == 25 and steps[-1][3] and not steps[-1][2]  # truncated by the step limit
    assert steps[-1][4]["outcome"] == 4
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3, np.float32))
    env.reset()
    env.step(np.zeros(3, np.float32))


def test_render_rgb_array():
    env = gym.make(ID, render_mode="rgb_array", n_intruders=2)
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3


# ---------------------------------------------------------------- bad inputs
def test_unknown_traffic_policy():
    with pytest.raises(InputError, match="unknown traffic_policy 'bluesky'.*mvp") as e:
        gym.make(ID, traffic_policy="bluesky")
    assert e.value.field == "traffic_policy"


def test_unbatched_traffic_policy_object():
    class Scripted:
        name = "scripted"

        def act(self, env):
            return {}

    with pytest.raises(InputError, match="must be batched"):
        OwnshipEnv(traffic_policy=Scripted())


@pytest.mark.parametrize("bad", [np.zeros(2), np.zeros((1, 3)), [0.0, float("nan"), 0.0], [0.0, np.inf, 0.0],
                                 ["a", "b", "c"], None])
def test_bad_actions(bad):
    env = OwnshipEnv(traffic_policy="direct")
    env.reset(seed=0)
    t0 = env.sim.traffic.time.copy()
    with pytest.raises(InputError, match="action"):
        env.step(bad)
    np.testing.assert_array_equal(env.sim.traffic.time, t0)  # nothing stepped


def test_bad_options():
    with pytest.raises(InputError, match="ownship"):
        OwnshipEnv(ownship=5)  # 5 aircraft: slots 0..4
    with pytest.raises(InputError, match="traffic_sees_ownship"):
        OwnshipEnv(traffic_sees_ownship="yes")
    with pytest.raises(ValueError, match="render_mode"):
        OwnshipEnv(render_mode="human")
    with pytest.raises(InputError, match="unknown options.*n_aircraft"):
        OwnshipEnv(n_aircraft=5)  # not an option of ownship_encounters
    env = OwnshipEnv()
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"copies": [0]})
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))


def test_vector_bad_actions():
    envs = OwnshipVectorEnv(4, traffic_policy="direct")
    envs.reset(seed=0)
    for bad in (np.zeros((4,)), np.zeros((3, 3)), np.full((4, 3), np.nan)):
        with pytest.raises(InputError, match="action"):
            envs.step(bad)


# ---------------------------------------------------------------- vector env
def test_make_vec_gives_the_native_vector_env():
    envs = gym.make_vec(ID, num_envs=8, vectorization_mode="vector_entry_point", n_intruders=2)
    assert isinstance(envs, OwnshipVectorEnv) and envs.num_envs == 8
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert envs.observation_space.shape == (8, envs.single_observation_space.shape[0])
    assert envs.action_space.shape == (8, 3)
    obs, infos = envs.reset(seed=0)
    assert obs.shape == envs.observation_space.shape and obs in envs.observation_space and infos == {}
    obs, rew, term, trunc, infos = envs.step(envs.action_space.sample())
    assert rew.shape == term.shape == trunc.shape == (8,) and rew.dtype == np.float64 and term.dtype == bool
    assert set(infos) == {"outcome", "_outcome", "los", "_los"}
    assert gym.make_vec(ID, num_envs=2).unwrapped.__class__ is OwnshipVectorEnv  # the default mode


@pytest.mark.parametrize("traffic", ["direct", "mvp"])
def test_vector_env_matches_sync_vector_env(traffic):
    """Gymnasium offers no vector-env checker; the reference is SyncVectorEnv over the single env.

    Same seeds, same actions: identical observations, rewards, terminations, truncations and
    infos, bit for bit, across next-step autoresets (short episodes: max_steps 15).
    """
    kw = dict(traffic_policy=traffic, n_intruders=3, max_steps=15)
    native = gym.make_vec(ID, num_envs=3, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec(ID, num_envs=3, vectorization_mode="sync", **kw)
    assert native.single_observation_space == sync.single_observation_space
    assert native.single_action_space == sync.single_action_space
    o_n, _ = native.reset(seed=40)
    o_s, _ = sync.reset(seed=40)
    np.testing.assert_array_equal(o_n, o_s)
    resets = 0
    for a in np.random.default_rng(1).uniform(-1.2, 1.2, (40, 3, 3)).astype(np.float32):
        n_out, s_out = native.step(a), sync.step(a)
        for x, y in zip(n_out[:4], s_out[:4]):
            np.testing.assert_array_equal(x, y)
        assert n_out[4].keys() == s_out[4].keys()
        for k in n_out[4]:
            np.testing.assert_array_equal(n_out[4][k], s_out[4][k])
        resets += 3 if not n_out[4] else int(np.count_nonzero(~n_out[4]["_outcome"]))
    assert resets >= 3  # the rollout crossed autoresets


def test_vector_autoreset_next_step():
    envs = OwnshipVectorEnv(2, traffic_policy="direct", max_steps=5)
    envs.reset(seed=0)
    zero = np.zeros((2, 3), np.float32)
    for t in range(4):
        assert not envs.step(zero)[3].any()
    obs, rew, term, trunc, infos = envs.step(zero)
    assert trunc.all() and not term.any() and (infos["outcome"] == 4).all()
    obs, rew, term, trunc, infos = envs.step(zero)  # the reset step
    assert (rew == 0).all() and not (term | trunc).any() and infos == {}  # SyncVectorEnv's: no infos
    np.testing.assert_array_equal(obs, envs.sim.observe()[:, 0])
    assert (envs.sim.traffic.steps == 0).all()


# ---------------------------------------------------------------- the scenario
@pytest.mark.parametrize("seed", range(6))
def test_ownship_encounters_geometry(seed):
    sc = make_scenario("ownship_encounters", np.random.default_rng(seed), n_intruders=5)
    assert sc.n_aircraft == 6 and sc.units == "si"
    v = 230.0 * np.stack([np.cos(sc.start_heading), np.sin(sc.start_heading), np.zeros(6)], axis=1)
    d = sc.start_pos[1:] - sc.start_pos[0]
    dv = v[1:] - v[0]
    tcpa = -np.einsum("ij,ij->i", d, dv) / np.einsum("ij,ij->i", dv, dv)
    dcpa = np.linalg.norm(d + dv * tcpa[:, None], axis=1)
    assert np.all((tcpa >= 60.0 - 1e-6) & (tcpa <= 240.0 + 1e-6))
    assert np.all(dcpa < 0.5 * sc.sep_h[0])
    det = detect(sc.start_pos, v, sc.sep_h, sc.sep_v, 300.0)
    own_pairs = {tuple(p) for p in det.conflict_pairs.tolist() if p[0] == 0}
    assert own_pairs == {(0, i) for i in range(1, 6)} and det.los_pairs.shape[0] == 0
    gap = np.linalg.norm(sc.start_pos[:, None, :2] - sc.start_pos[None, :, :2], axis=-1) + np.eye(6) * 1e9
    assert gap.min() >= 2.0 * sc.sep_h[0]
    assert sc.workspace.contains(sc.start_pos).all() and sc.workspace.contains(sc.goal_pos).all()


def test_ownship_encounters_options():
    rng = np.random.default_rng(0)
    sc = make_scenario("ownship_encounters", rng, n_intruders=1, tcpa_min=100.0, tcpa_max=100.0, dcpa_max=0.1)
    d, dv = sc.start_pos[1] - sc.start_pos[0], 230.0 * (np.array([*np.cos(sc.start_heading[1:]),
                                                                  *np.sin(sc.start_heading[1:]), 0.0])
                                                        - np.array([np.cos(sc.start_heading[0]),
                                                                    np.sin(sc.start_heading[0]), 0.0]))
    assert -d @ dv / (dv @ dv) == pytest.approx(100.0)
    for bad in (dict(n_intruders=0), dict(tcpa_min=200.0, tcpa_max=100.0), dict(tcpa_max=700.0), dict(dcpa_max=0.0),
                dict(min_angle_deg=0.0), dict(units="normalised"), dict(n_aircraft=3)):
        with pytest.raises(InputError):
            make_scenario("ownship_encounters", rng, **bad)


def test_straight_ownship_always_meets_a_conflict():
    """Against traffic that does not avoid it, an ownship flying straight loses separation in every episode."""
    envs = OwnshipVectorEnv(8, traffic_policy="direct")
    envs.reset(seed=200)
    los = np.zeros(8, bool)
    done = np.zeros(8, bool)
    for _ in range(400):  # every CPA is within 240 s
        _, _, term, trunc, infos = envs.step(np.zeros((8, 3), np.float32))
        los |= infos["los"] & ~done
        done |= term | trunc
    assert los.all()


def test_traffic_that_sees_the_ownship_avoids_it():
    """MVP traffic resolves its conflicts with a straight-flying ownship only when it sees it."""
    counts = {}
    for sees in (False, True):
        envs = OwnshipVectorEnv(8, traffic_policy="mvp", traffic_sees_ownship=sees)
        envs.reset(seed=300)
        los_steps = 0
        for _ in range(300):
            los_steps += int(np.count_nonzero(envs.step(np.zeros((8, 3), np.float32))[4]["los"]))
        counts[sees] = los_steps
    assert counts[True] < counts[False] / 2


# ---------------------------------------------------------------- training
def test_sb3_ppo_trains_a_few_hundred_steps():
    torch = pytest.importorskip("torch")
    sb3 = pytest.importorskip("stable_baselines3")
    torch.set_num_threads(1)
    env = gym.make(ID, n_intruders=2, max_steps=100)
    model = sb3.PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=0, device="cpu", verbose=0)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    assert any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters()))
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert action.shape == (3,)
