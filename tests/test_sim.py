"""The batched simulator: copy-by-copy equivalence with the single env, autoreset, seeding, respawn."""

import copy

import numpy as np
import pytest

import nfair_env
from nfair_env.sim import Simulator
from nfair_env.sim.kernels import DENSE_MAX_N

SEEDS = [11, 3, 7, 0, 5, 2, 9]
MAX_STEPS = 120


def _scenario_kwargs(name):
    return {"n_aircraft": 6} if name in ("circle", "random", "circle_atc", "random_atc") else {}


def _run_single(name, seed, actions, **kw):
    """One env episode under the given per-step actions (T, N, 3); per-step records."""
    env = nfair_env.parallel_env(name, max_steps=MAX_STEPS, **_scenario_kwargs(name), **kw)
    obs, _ = env.reset(seed=seed)
    rec = {"obs": [env.observe_slots()], "pos": [env.traffic.pos[0].copy()], "heading": [env.traffic.heading[0].copy()],
           "rew": [], "term": [], "trunc": []}
    for t in range(actions.shape[0]):  # bounded by the episode (MAX_STEPS)
        if not env.agents:
            break
        o, r, te, tr, _ = env.step_slots(actions[t])
        rec["obs"].append(o)
        rec["pos"].append(env.traffic.pos[0].copy())
        rec["heading"].append(env.traffic.heading[0].copy())
        rec["rew"].append(r)
        rec["term"].append(te)
        rec["trunc"].append(tr)
    return rec, env.episode_metrics()


@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize("name", nfair_env.list_scenarios())
def test_copy_b_equals_single_env(name, substeps):
    """Copy b of a B = 7 batch seeded s_b is bit-identical to the single env seeded s_b, for a whole episode."""
    sim = Simulator(name, len(SEEDS), nfair_env.EnvConfig(max_steps=MAX_STEPS, substeps=substeps),
                    _scenario_kwargs(name), autoreset_mode="disabled")
    n = sim.n_aircraft
    rng = np.random.default_rng(42)
    actions = rng.uniform(-1.2, 1.2, (MAX_STEPS, len(SEEDS), n, 3))
    obs = sim.reset(seed=SEEDS)
    batch = {"obs": [obs], "pos": [sim.traffic.pos.copy()], "heading": [sim.traffic.heading.copy()],
             "rew": [], "term": [], "trunc": []}
    for t in range(MAX_STEPS):  # bounded: every copy is truncated at MAX_STEPS at the latest
        if not sim.traffic.active.any():
            break
        out = sim.step(actions[t])
        for k, v in (("obs", out.obs), ("pos", sim.traffic.pos.copy()), ("heading", sim.traffic.heading.copy()),
                     ("rew", out.rewards), ("term", out.terminated), ("trunc", out.truncated)):
            batch[k].append(v)
    assert not sim.traffic.active.any(), "every copy's episode must end within MAX_STEPS"
    for b, seed in enumerate(SEEDS):
        single, metrics = _run_single(name, seed, actions[:, b], substeps=substeps)
        steps = len(single["rew"])
        for key in ("obs", "pos", "heading"):
            for t in range(steps + 1):
                np.testing.assert_array_equal(batch[key][t][b], single[key][t], err_msg=f"{key} copy {b} step {t}")
        for key in ("rew", "term", "trunc"):
            for t in range(steps):
                np.testing.assert_array_equal(batch[key][t][b], single[key][t], err_msg=f"{key} copy {b} step {t}")
        # after its episode the copy stays finished: zero rewards, nothing ends again
        for t in range(steps, len(batch["rew"])):
            assert not batch["rew"][t][b].any() and not batch["term"][t][b].any() and not batch["trunc"][t][b].any()
        assert sim.episode_metrics(b) == metrics
        assert sim.last_episode_metrics[b] == metrics


def test_int_seed_is_seed_plus_copy_index():
    a = Simulator("random", 3, scenario_options={"n_aircraft": 4})
    a.reset(seed=100)
    for b in range(3):
        env = nfair_env.parallel_env("random", n_aircraft=4)
        env.reset(seed=100 + b)
        np.testing.assert_array_equal(a.traffic.pos[b], env.traffic.pos[0])
    with pytest.raises(ValueError, match="seed"):
        a.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="seed"):
        a.reset(seed=[1, 2, -3])


def test_copies_do_not_depend_on_batch_size():
    """A copy's episodes (automatic resets included) depend on its seed only, not on B or its neighbours."""
    def run(num_envs, seeds, steps=60):
        sim = Simulator("random", num_envs, nfair_env.EnvConfig(max_steps=7), {"n_aircraft": 3})
        sim.reset(seed=seeds)
        rng = np.random.default_rng(0)
        out = []
        for _ in range(steps):  # bounded; crosses ~8 automatic resets
            a = rng.uniform(-1, 1, (1, 3, 3))
            sim.step(np.repeat(a, num_envs, axis=0))
            out.append(sim.traffic.pos[0].copy())
        return np.array(out)

    np.testing.assert_array_equal(run(1, [5]), run(4, [5, 6, 7, 8]))


def test_next_step_autoreset_semantics():
    sim = Simulator("head_on", 2, nfair_env.EnvConfig(max_steps=3), autoreset_mode="next_step")
    first = sim.reset(seed=[0, 1])
    zero = np.zeros((2, 2, 3))
    for _ in range(2):
        out = sim.step(zero)
        assert not out.episode_over.any() and not out.reset_now.any()
    out = sim.step(zero)  # step 3: both copies truncated
    assert out.truncated.all() and out.episode_over.all() and not sim.traffic.active.any()
    assert set(out.episode_metrics) == {0, 1} and out.episode_metrics[0].steps == 3
    out = sim.step(np.ones((2, 2, 3)))  # the next step resets instead of stepping; actions ignored
    assert out.reset_now.all() and not out.rewards.any() and not (out.terminated | out.truncated).any()
    np.testing.assert_array_equal(out.obs, sim.observe())
    assert sim.traffic.active.all() and (sim.traffic.steps == 0).all()
    assert first.shape == out.obs.shape


def test_same_step_autoreset_semantics():
    sim = Simulator("head_on", 1, nfair_env.EnvConfig(max_steps=2), autoreset_mode="same_step")
    first = sim.reset(seed=0)
    sim.step(np.zeros((1, 2, 3)))
    out = sim.step(np.zeros((1, 2, 3)))
    assert out.episode_over[0] and out.reset_now[0] and out.truncated.all()
    np.testing.assert_array_equal(out.obs, first)  # the new episode's first observation
    assert out.final_obs is not None and not np.array_equal(out.final_obs, first)
    assert sim.traffic.active.all() and sim.traffic.steps[0] == 0
    assert sim.last_episode_metrics[0].steps == 2


def test_disabled_autoreset_keeps_copy_finished():
    sim = Simulator("head_on", 2, nfair_env.EnvConfig(max_steps=1), autoreset_mode="disabled")
    sim.reset(seed=0)
    out = sim.step(np.zeros((2, 2, 3)))
    assert out.episode_over.all()
    out = sim.step(np.zeros((2, 2, 3)))
    assert not out.rewards.any() and not out.episode_over.any() and not sim.traffic.active.any()
    sim.reset(copies=[1])
    assert sim.traffic.active[1].all() and not sim.traffic.active[0].any()


def test_step_rejects_bad_actions_without_changing_state():
    sim = Simulator("paper5", 2)
    sim.reset(seed=0)
    before = sim.traffic.copy()
    for bad, match in ((np.zeros((2, 5, 2)), "shape"), (np.full((2, 5, 3), np.nan), "finite"),
                       (np.full((2, 5, 3), np.inf), "finite")):
        with pytest.raises(ValueError, match=match):
            sim.step(bad)
    np.testing.assert_array_equal(sim.traffic.pos, before.pos)
    with pytest.raises(RuntimeError, match="reset"):
        Simulator("paper5", 1).step(np.zeros((1, 5, 3)))
    with pytest.raises(ValueError, match="num_envs"):
        Simulator("paper5", 0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        Simulator("paper5", 1, autoreset_mode="sometimes")


def test_batched_respawn_places_separated_aircraft():
    sim = Simulator("circle_atc", 3, nfair_env.EnvConfig(max_steps=500), {"n_aircraft": 6}, autoreset_mode="disabled")
    sim.reset(seed=[1, 2, 3])
    tr = sim.traffic
    tr.active[0, 2] = False
    tr.active[2, [0, 5]] = False
    mask = ~tr.active
    placed = sim.respawn(mask)
    assert placed[mask].all() and not placed[~mask].any() and tr.active.all()
    assert (tr.age[mask] == 0).all()
    sb = sim.scenarios
    for b, i in zip(*np.nonzero(mask)):
        d = tr.pos[b] - tr.pos[b, i]
        others = np.arange(6) != i
        s = np.maximum(np.hypot(d[others, 0], d[others, 1]) / np.maximum(sb.sep_h[b, i], sb.sep_h[b, others]),
                       np.abs(d[others, 2]) / np.maximum(sb.sep_v[b, i], sb.sep_v[b, others]))
        assert s.min() >= 2.0
    with pytest.raises(ValueError, match="still active"):
        sim.respawn(np.ones((3, 6), bool))


def test_vector_env_api():
    venv = nfair_env.vector_env("random_atc", num_envs=8, n_aircraft=5, max_steps=20)
    obs, infos = venv.reset(seed=0)
    assert obs.shape == (8, 5, venv.single_observation_space.shape[0]) and obs.dtype == np.float32
    assert venv.observation_space.shape == obs.shape and venv.action_space.shape == (8, 5, 3)
    assert venv.active.shape == (8, 5) and venv.active.all()
    assert venv.episode_metrics(0) is None
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(45):  # bounded: two episodes of 20 steps per copy, then the autoresets
        obs, rew, term, trunc, infos = venv.step(rng.uniform(-1, 1, (8, 5, 3)).astype(np.float32))
        assert rew.shape == (8, 5) and rew.dtype == np.float32 and term.dtype == bool
        assert venv.observation_space.contains(obs)
        finished += len(infos["episode_metrics"])
        for b, m in infos["episode_metrics"].items():
            assert m == venv.episode_metrics(b).to_dict()
    assert finished >= 16
    env = nfair_env.parallel_env("random_atc", n_aircraft=5, max_steps=20)
    env.reset(seed=3)
    assert venv.episode_metrics(3).n_aircraft == 5
    with pytest.raises(ValueError, match="either config"):
        nfair_env.vector_env("paper5", 2, config=nfair_env.EnvConfig(), substeps=2)


def test_sparse_path_batched_equals_single():
    """Above DENSE_MAX_N the simulator uses a spatial index per copy; copy 1 seeded 1 = the env seeded 1."""
    n = DENSE_MAX_N + 6
    opts = {"n_aircraft": n, "density": 40.0}
    sim = Simulator("random_atc", 2, nfair_env.EnvConfig(max_steps=60), opts, autoreset_mode="disabled")
    assert not sim.dense
    sim.reset(seed=0)
    for _ in range(60):  # bounded
        sim.step(np.zeros((2, n, 3)))
    env = nfair_env.parallel_env("random_atc", max_steps=60, **opts)
    env.reset(seed=1)
    for _ in range(60):  # bounded
        if not env.agents:
            break
        env.step_slots(np.zeros((n, 3)))
    assert sim.episode_metrics(1) == env.episode_metrics()


def test_vector_env_state_matches_env_state():
    venv = nfair_env.vector_env("random", num_envs=3, n_aircraft=4)
    venv.reset(seed=[5, 6, 7])
    st = venv.state()
    assert st.shape == (3, venv.single_state_space.shape[0]) and st.dtype == np.float32
    for b, seed in enumerate([5, 6, 7]):
        env = nfair_env.parallel_env("random", n_aircraft=4)
        env.reset(seed=seed)
        np.testing.assert_array_equal(st[b], env.state())
        assert venv.single_state_space.contains(st[b])


BAD_ACTIONS = [
    ([10**400, 0, 0], "action of aircraft_0"),         # beyond float range (was OverflowError)
    (["1e5", "0", "0"], "real numbers"),                # numeric strings (were coerced)
    ([1 + 2j, 0, 0], "real numbers"),                   # complex (lost its imaginary part)
    (np.array([True, False, True]), "dtype bool"),      # bool arrays (were 1.0 / 0.0)
    ([True, 0, 0], "real numbers"),                     # a bool in a list
    (None, "real numbers"),
    ([[0, 0], [0]], "action of aircraft_0"),            # ragged
    (np.zeros(4), "shape"),
    ([np.nan, 0, 0], "finite"),
    (np.array([0, np.inf, 0]), "finite"),
]


@pytest.mark.parametrize("bad,match", BAD_ACTIONS)
def test_env_step_rejects_bad_actions_and_changes_nothing(bad, match):
    env = nfair_env.parallel_env("paper5")
    env.reset(seed=0)
    before = env.traffic.pos.copy()
    acts = {a: np.zeros(3, np.float32) for a in env.agents}
    acts["aircraft_0"] = bad
    with pytest.raises(ValueError, match=match):
        env.step(acts)
    np.testing.assert_array_equal(env.traffic.pos, before)
    assert env.agents == env.possible_agents
    env.step({a: np.zeros(3, np.float32) for a in env.agents})  # still usable


@pytest.mark.parametrize("bad", [np.zeros((2, 5, 3), bool), np.zeros((2, 5, 3), complex),
                                 np.full((2, 5, 3), "0"), [[[10**400] * 3] * 5] * 2])
def test_vector_and_slot_steps_reject_non_real_actions(bad):
    venv = nfair_env.vector_env("paper5", num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        venv.step(bad)
    env = nfair_env.parallel_env("paper5")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        env.step_slots(np.asarray(bad, dtype=object)[0] if isinstance(bad, list) else bad[0])


def test_sb3_vecenv_rejects_nan_actions():
    pytest.importorskip("stable_baselines3")
    from training.vec_env import NfairVecEnv

    venv = NfairVecEnv("paper5", n_envs=1, seed=0)
    venv.reset()
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((5, 3), np.nan, np.float32))


def test_direct_policy_dead_beats_over_the_held_time():
    """With substeps = 5 an action is held 5 dt: the batched and the env path of DirectPolicy use
    that horizon (the turn rate that reaches the reference heading at the end of the held time)."""
    from baselines.direct import DirectPolicy
    from nfair_env.dynamics import controls_to_actions

    venv = nfair_env.vector_env("crossing_atc", num_envs=1, substeps=5)
    venv.reset(seed=0)
    assert venv.scenarios.hold_time == 5 * venv.scenarios.dt
    env = nfair_env.parallel_env("crossing_atc", substeps=5)
    env.reset(seed=0)
    pol = DirectPolicy()
    c = pol.controls(venv.traffic, venv.scenarios)[0]
    a_batch = controls_to_actions(c[:, 0], c[:, 1], c[:, 2], venv.scenarios.limits.row(0))
    a_env = np.stack([pol.act(env)[a] for a in env.agents])
    np.testing.assert_array_equal(a_batch, a_env)
    one_dt = copy.copy(venv.scenarios)  # the hold time is the scenarios': a 1-dt one
    one_dt.hold_time = venv.scenarios.dt
    c1 = pol.controls(venv.traffic, one_dt)[0]
    assert np.all(np.abs(c1[:, 2]) >= np.abs(c[:, 2]))  # a 1-dt horizon turns at least as hard


def test_next_step_reset_keeps_the_new_episodes_initial_controls():
    """The step that autoresets a copy returns its new episode's first state, controls included
    (u = u_desired, w = omega = 0), exactly as reset() leaves it; the other copies step on."""
    import nfair_env
    from nfair_env.sim import Simulator

    sim = Simulator("random_atc", 2, nfair_env.EnvConfig(max_steps=3), {"n_aircraft": 3})
    sim.reset(seed=0)
    for _ in range(2):
        sim.step(np.zeros((2, 3, 3)))
    sim.schedule_reset([1])
    out = sim.step(np.ones((2, 3, 3)))  # copy 1 resets instead of stepping
    assert out.reset_now.tolist() == [False, True]
    np.testing.assert_array_equal(sim.traffic.u[1], sim.scenarios.limits.u_desired[1])
    assert not sim.traffic.w[1].any() and not sim.traffic.omega[1].any()
    np.testing.assert_array_equal(sim.traffic.u[0], sim.scenarios.limits.u_max[0])  # copy 0 flew the action
    fresh = Simulator("random_atc", 2, nfair_env.EnvConfig(max_steps=3), {"n_aircraft": 3})
    fresh.reset(seed=0)
    fresh._install(1, sim.scenarios.scenarios[1])
    fresh._start_episodes(np.array([1]))
    np.testing.assert_array_equal(out.obs[1], fresh.observe()[1])
