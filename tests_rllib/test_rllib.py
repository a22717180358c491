"""RLlib adapter and shared-policy PPO (run in the RLlib venv: ``pytest tests_rllib``)."""

import pathlib
import sys

import numpy as np
import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("ray.rllib")

from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv  # noqa: E402
from ray.rllib.utils.pre_checks.env import check_multiagent_environments  # noqa: E402

import nfair_env  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
from early_finisher import ARRIVAL_STEP, arrive_at_step_six  # noqa: E402
from nfair_env.wrappers.rllib import NfairMultiAgentEnv, shared_policy_ppo_config  # noqa: E402


def random_actions(env, rng):
    live = env.live_agents if isinstance(env, NfairMultiAgentEnv) else env.agents
    return {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in live}


def _train_once(algo):
    """One training iteration, then stop; (the env-runner metrics, agent steps sampled)."""
    try:
        result = algo.train()
    finally:
        algo.stop()
    er = result["env_runners"]
    steps = er["num_agent_steps_sampled"]
    return er, sum(steps.values()) if isinstance(steps, dict) else steps


def test_all_is_true_when_terminate_and_truncate_share_a_step():
    env = NfairMultiAgentEnv({"scenario": arrive_at_step_six(), "max_cycles": ARRIVAL_STEP})
    check_multiagent_environments(env)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(ARRIVAL_STEP - 1):  # nobody ends before the last step
        _, _, term, trunc, infos = env.step(random_actions(env, rng))
        assert not term["__all__"] and not trunc["__all__"] and len(env.live_agents) == 3
    _, _, term, trunc, infos = env.step(random_actions(env, rng))
    assert term == {"aircraft_0": True, "aircraft_1": False, "aircraft_2": False, "__all__": False}
    assert trunc == {"aircraft_0": False, "aircraft_1": True, "aircraft_2": True, "__all__": True}
    assert env.live_agents == [] and infos["aircraft_0"]["outcome"] == "arrived"
    # RLlib's own wrapper leaves the episode open here (the bug this adapter fixes).
    rl = ParallelPettingZooEnv(nfair_env.parallel_env(scenario=arrive_at_step_six(), max_cycles=ARRIVAL_STEP))
    rl.reset(seed=0)
    for _ in range(ARRIVAL_STEP):  # bounded
        _, _, t2, tr2, _ = rl.step(random_actions(rl.par_env, rng))
    assert not t2["__all__"] and not tr2["__all__"]


def test_all_terminated_when_every_aircraft_ends_without_truncation():
    env = NfairMultiAgentEnv({"scenario": "head_on", "max_cycles": 5000})
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(5000):  # bounded by max_cycles
        _, _, term, trunc, _ = env.step(random_actions(env, rng))
        assert term["__all__"] == (not env.live_agents and not any(v for k, v in trunc.items() if k != "__all__"))
        if term["__all__"] or trunc["__all__"]:
            break
    assert not env.live_agents


def test_spaces_and_episode_over_error():
    env = NfairMultiAgentEnv({"scenario": "paper5", "max_cycles": 2})
    assert set(env.observation_spaces) == set(env.possible_agents) == set(env.action_spaces)
    assert env.get_observation_space("aircraft_0") is env.par_env.observation_space("aircraft_0")
    env.reset(seed=0)
    rng = np.random.default_rng(2)
    env.step(random_actions(env, rng))
    _, _, term, trunc, _ = env.step(random_actions(env, rng))
    assert trunc["__all__"] and not term["__all__"]
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step({})


@pytest.fixture(scope="module")
def ray_local():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ppo_one_iteration_two_env_runners(ray_local):
    """Episodes where aircraft 0 terminates on the step the others truncate, sampled by 2 workers."""
    config = shared_policy_ppo_config({"scenario": arrive_at_step_six(), "max_cycles": ARRIVAL_STEP},
                                      num_env_runners=2, train_batch_size=300, minibatch_size=100, num_epochs=1)
    algo = config.build_algo()
    er, steps = _train_once(algo)
    assert steps >= 300 * 3  # 3 aircraft fly every step of an episode
    assert er["num_episodes"] >= 300 // ARRIVAL_STEP  # every episode is ARRIVAL_STEP env steps long
    assert np.isfinite(er["episode_return_mean"])


def test_example_script_on_a_running_cluster(ray_local):
    """examples/rllib_ppo.py joins the running Ray instance through --address (as on a cluster)."""
    import os
    import pathlib
    import subprocess
    import sys

    root = pathlib.Path(__file__).resolve().parents[1]
    addr = ray.get_runtime_context().gcs_address
    env = {**os.environ, "PYTHONPATH": f"{root}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run(
        [sys.executable, str(root / "examples" / "rllib_ppo.py"), "--scenario", "head_on", "--iterations", "2",
         "--env-runners", "1", "--address", addr, "--max-cycles", "50", "--train-batch", "200",
         "--minibatch", "100", "--epochs", "1"],
        capture_output=True, text=True, timeout=300, env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("iteration ")]
    assert [ln.split(":")[0] for ln in lines] == ["iteration 1", "iteration 2"]
    assert all("agent_steps_sampled=" in ln and "episode_return_mean=" in ln for ln in lines)


def test_env_runner_samples_where_rllibs_own_wrapper_fails():
    """RLlib's MultiAgentEnvRunner (in the driver) on 6-step episodes (terminate + truncate together)."""
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

    env_config = {"scenario": arrive_at_step_six(), "max_cycles": ARRIVAL_STEP}
    base = shared_policy_ppo_config(env_config)
    runner = MultiAgentEnvRunner(config=base)
    episodes = runner.sample(num_timesteps=60, random_actions=True)
    assert len(episodes) >= 60 // ARRIVAL_STEP and sum(e.agent_steps() for e in episodes) >= 180
    runner.stop()
    theirs = base.copy(copy_frozen=False).environment(
        lambda c: ParallelPettingZooEnv(nfair_env.parallel_env(**c)), env_config=env_config)
    theirs.disable_env_checking = True
    runner = MultiAgentEnvRunner(config=theirs)
    with pytest.raises(RuntimeError) as err:  # RLlib re-raises; the env's error is the cause
        runner.sample(num_timesteps=50, random_actions=True)
    chain = [err.value.__cause__, err.value.__context__]
    assert any(e is not None and "episode is over" in str(e) for e in chain), chain


# ---------------------------------------------------------------- flows (timed traffic)
def test_flows_agents_join_late_and_all_waits_for_the_episode_end():
    """Flights are agents that join on the step they enter; the step between flights returns
    empty dicts; ``__all__`` is the episode's end, not an empty sky."""
    from early_finisher import ARRIVE, two_flights

    env = NfairMultiAgentEnv({"scenario": two_flights(ARRIVE + 4)})
    assert env.possible_agents == ["flight_0", "flight_1"]
    obs, infos = env.reset(seed=0)
    assert list(obs) == ["flight_0"] and infos["flight_0"] == {"flight": 0, "slot": 0}
    for _ in range(ARRIVE):
        obs, _, term, trunc, _ = env.step({a: np.zeros(3, np.float32) for a in env.live_agents})
    assert term == {"flight_0": True, "__all__": False} and not trunc["__all__"] and env.live_agents == []
    for _ in range(3):  # nobody flies, the episode goes on
        obs, rew, term, trunc, _ = env.step({})
        assert obs == {} and rew == {} and term == {"__all__": False} and trunc == {"__all__": False}
    obs, _, term, _, infos = env.step({})
    assert list(obs) == ["flight_1"] and infos["flight_1"]["entered"] and env.agents == ["flight_1"]
    for _ in range(ARRIVE):
        obs, _, term, trunc, _ = env.step({a: np.zeros(3, np.float32) for a in env.live_agents})
    assert term == {"flight_1": True, "__all__": True} and not trunc["__all__"]


def test_flows_shared_policy_ppo_trains_one_iteration(ray_local):
    """One PPO iteration on a short flow (flights joining and leaving within RLlib's episodes)."""
    cfg = {"scenario": "flow", "density": 40.0, "radius": 25 * 1852.0, "duration": 120.0, "warmup": 0.0}
    algo = shared_policy_ppo_config(cfg, train_batch_size=300, minibatch_size=100, num_epochs=1).build_algo()
    er, steps = _train_once(algo)
    assert steps >= 300 and np.isfinite(er["episode_return_mean"])
