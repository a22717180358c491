"""AgileRL IPPO on a fixed agent count (run in the AgileRL venv: ``pytest tests_agilerl``)."""

import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("agilerl")

import nfair_env  # noqa: E402
from nfair_env.scenarios import save_scenario  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from early_finisher import arrive_at_step_six as early_finishers  # noqa: E402


def test_async_vec_env_keeps_every_agent_and_resets():
    from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv

    from nfair_env.wrappers import FixedAgents

    env = AsyncPettingZooVecEnv([lambda: FixedAgents(nfair_env.parallel_env(scenario=early_finishers(),
                                                                            max_cycles=9))] * 2)
    try:
        obs, _ = env.reset(seed=0)
        rng = np.random.default_rng(0)
        for t in range(20):  # 2 episodes of 9 steps and a bit
            act = {a: rng.uniform(-1, 1, (2, 3)).astype(np.float32) for a in env.possible_agents}
            obs, rew, term, trunc, info = env.step(act)
            for a in env.possible_agents:  # no NaN placeholders: every agent stays listed
                assert np.all(np.isfinite(obs[a])) and np.all(np.isfinite(rew[a]))
            k = t % 9  # step within the episode
            assert np.all(term["aircraft_0"] == (k >= 5))  # arrives on the 6th step; the flag stays set
            if k >= 6:
                assert np.all(rew["aircraft_0"] == 0.0)  # frozen: no reward
            # aircraft 1 and 2 are truncated on the 9th step (then the copies reset), not before
            assert np.all(trunc["aircraft_1"] == (k == 8)) and np.all(trunc["aircraft_2"] == (k == 8))
    finally:
        env.close()


def test_ippo_example_with_finished_aircraft(tmp_path):
    path = tmp_path / "early.json"
    save_scenario(early_finishers(), path)
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "agilerl_ippo.py"), "--scenario", str(path), "--iterations", "2",
         "--num-envs", "2", "--learn-step", "256", "--max-cycles", "40"],
        capture_output=True, text=True, timeout=400, env=env,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("iteration ")]
    assert len(lines) == 2 and all("episode_return_mean=" in ln and "n/a" not in ln for ln in lines)
    assert "parameters_finite=True" in proc.stdout
