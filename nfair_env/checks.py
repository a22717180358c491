"""``check_env``: PettingZoo API tests plus the checks PettingZoo's own tests leave out."""

from __future__ import annotations

from typing import Callable

import numpy as np

from .dynamics import actions_to_controls, flight_path_angle


def _rollout(make_env: Callable, seed: int, max_steps: int) -> dict[str, list]:
    """Run one seeded episode with seeded random actions; record obs, rewards and state."""
    env = make_env()
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rec: dict[str, list] = {"obs": [obs], "rew": [], "pos": [env.traffic.pos.copy()], "agents": [list(env.agents)]}
    for _ in range(max_steps):
        if getattr(env, "episode_over", not env.agents):
            break
        acts = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, _ = env.step(acts)
        rec["obs"].append(obs)
        rec["rew"].append(rew)
        rec["pos"].append(env.traffic.pos.copy())
        rec["agents"].append(list(env.agents))
    env.close()
    return rec


def check_determinism(make_env: Callable, seed: int = 0, max_steps: int = 300) -> None:
    """Same seed and same actions give identical trajectories, observations and rewards.

    Checked for a whole episode (up to ``max_steps``).
    """
    a, b = _rollout(make_env, seed, max_steps), _rollout(make_env, seed, max_steps)
    assert len(a["pos"]) == len(b["pos"]), "episodes of the same seed have different lengths"
    for t, (pa, pb) in enumerate(zip(a["pos"], b["pos"])):
        assert np.array_equal(pa, pb), f"positions differ at step {t} for the same seed"
        assert a["agents"][t] == b["agents"][t], f"live agents differ at step {t}"
    for t, (oa, ob) in enumerate(zip(a["obs"], b["obs"])):
        same = oa.keys() == ob.keys() and all(np.array_equal(oa[k], ob[k]) for k in oa)
        assert same, f"observations differ at step {t}"
    for t, (ra, rb) in enumerate(zip(a["rew"], b["rew"])):
        assert ra == rb, f"rewards differ at step {t}"


def check_spaces_and_limits(make_env: Callable, seed: int = 0, max_steps: int = 300) -> None:
    """Observations finite, float32 and inside their space.

    The limits hold at every step for random (and extreme) actions.
    """
    env = make_env()
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 1)
    lim = env.scenario.limits
    slot_lim = None
    for t in range(max_steps):
        for a, o in obs.items():
            space = env.observation_space(a)
            assert o.dtype == np.float32, f"{a}: observation dtype {o.dtype} != float32"
            assert np.all(np.isfinite(o)), f"{a}: non-finite observation at step {t}"
            assert space.contains(o), f"{a}: observation outside its space at step {t}"
        if getattr(env, "episode_over", not env.agents):
            break
        # mix of random, extreme (+/-1 corners) and out-of-box values (clipped by the env)
        kind = t % 3
        acts = {}
        for a in env.agents:
            if kind == 0:
                acts[a] = rng.uniform(-1, 1, 3).astype(np.float32)
            elif kind == 1:
                acts[a] = rng.choice([-1.0, 1.0], 3).astype(np.float32)
            else:
                acts[a] = rng.uniform(-5, 5, 3).astype(np.float32)
        if getattr(env, "timed", False):
            slot_lim = env.slot_batch.limits.row(0)  # the limits the actions were applied under
        obs, _, _, _, _ = env.step(acts)
        st = env.traffic
        idx = [env.agent_index(a) for a in acts]
        u, w, om = st.u[0, idx], st.w[0, idx], st.omega[0, idx]
        # flows: the scenario lists flights; the slots' limits are the env's live rows (set as flights entered)
        sub = slot_lim.subset(np.asarray(idx)) if slot_lim is not None else lim.subset(np.asarray(idx))
        assert np.all(np.isfinite(st.pos)), f"non-finite positions at step {t}"
        assert np.all((u >= sub.u_min - 1e-12) & (u <= sub.u_max + 1e-12)), f"speed limit broken at step {t}"
        assert np.all(np.abs(om) <= sub.omega_max * (1 + 1e-12)), f"turn-rate limit broken at step {t}"
        alpha = flight_path_angle(u, w)
        moving = np.abs(u) > 0
        assert np.all(alpha[moving] <= sub.climb_limit[moving] + 1e-9), f"climb limit broken at step {t}"
        assert np.all(alpha[moving] >= sub.descent_limit[moving] - 1e-9), f"descent limit broken at step {t}"
        assert np.all(w[~moving] == 0), f"vertical speed without horizontal speed at step {t}"
    assert env.episode_metrics().limit_violations == 0, "the env counted limit violations"
    # the action map reaches the whole feasible set's corners
    u, w, om = actions_to_controls(np.array([[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]] * 1), lim.subset(np.array([0, 0])))
    assert np.isclose(u[0], lim.u_max[0]) and np.isclose(u[1], lim.u_min[0]), "action map misses u limits"
    env.close()


def check_env(make_env: Callable, seed: int = 0, max_steps: int = 300, api_cycles: int = 200) -> None:
    """All checks for an env factory (a zero-argument callable returning a fresh parallel env).

    Runs PettingZoo's ``parallel_api_test``, the AEC conversion's ``api_test``, a multi-step
    seed-determinism check, observation dtype/finite/in-space checks and limit checks.
    Raises ``AssertionError`` on the first failure.
    """
    from pettingzoo.test import api_test, parallel_api_test
    from pettingzoo.utils.conversions import parallel_to_aec

    if not callable(make_env):
        # allow passing an env: rebuild equal copies from its constructor arguments
        env0 = make_env
        make_env = lambda: type(env0)(env0.scenario_spec, env0.config, None, env0.scenario_options)  # noqa: E731
    parallel_api_test(make_env(), num_cycles=api_cycles)
    api_test(parallel_to_aec(make_env()), num_cycles=min(api_cycles, 50))
    check_determinism(make_env, seed, max_steps)
    check_spaces_and_limits(make_env, seed, max_steps)
