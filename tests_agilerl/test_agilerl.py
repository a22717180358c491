"""AgileRL IPPO on a fixed agent count (run in the AgileRL venv: ``pytest tests_agilerl``)."""

import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("agilerl")

import nfair_env  # noqa: E402
from nfair_env.scenarios import AircraftLimits, Scenario, Workspace, save_scenario  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]


def early_finishers() -> Scenario:
    """3 aircraft; aircraft 0 starts 0.001 from its goal (arrives on step 1 whatever it does),
    aircraft 1 and 2 fly on, so every episode has an aircraft frozen for most of it."""
    lim = AircraftLimits.broadcast(3, u_min=-2e-3, u_max=2e-3, u_desired=5e-4, omega_max=0.05,
                                   climb_limit=np.deg2rad(15), descent_limit=np.deg2rad(-20), radius=0.025)
    return Scenario(
        name="early_finishers",
        start_pos=np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0]]),
        start_heading=np.array([0.0, np.pi, -np.pi / 2]),
        goal_pos=np.array([[0.001, 0.0, 0.0], [-0.6, 0.0, 0.0], [0.0, -0.6, 0.0]]),
        goal_heading=np.array([0.0, np.pi, -np.pi / 2]),
        limits=lim, sep_h=0.05, sep_v=0.05, lookahead=100.0, workspace=Workspace("sphere", (0, 0, 0), 1.0),
        dt=1.0, max_steps=500, target_radius=0.01, arrival_radius=0.01,
        arrival_heading_tol=np.deg2rad(10), sensing_radius=0.3,
    )


def test_async_vec_env_keeps_every_agent_and_resets():
    from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv

    env = AsyncPettingZooVecEnv([lambda: nfair_env.parallel_env(scenario=early_finishers(), max_cycles=5,
                                                                keep_finished_agents=True)] * 2)
    try:
        obs, _ = env.reset(seed=0)
        rng = np.random.default_rng(0)
        for t in range(12):  # 2 episodes of 5 steps and a bit
            act = {a: rng.uniform(-1, 1, (2, 3)).astype(np.float32) for a in env.possible_agents}
            obs, rew, term, trunc, info = env.step(act)
            for a in env.possible_agents:  # no NaN placeholders: every agent stays listed
                assert np.all(np.isfinite(obs[a])) and np.all(np.isfinite(rew[a]))
            k = t % 5  # step within the episode
            assert np.all(term["aircraft_0"] == 1)  # arrived on the first step; the flag stays set
            if k >= 1:
                assert np.all(rew["aircraft_0"] == 0.0)  # frozen: no reward
            # aircraft 1 and 2 are truncated on the 5th step (then the copies reset), not before
            assert np.all(trunc["aircraft_1"] == (k == 4)) and np.all(trunc["aircraft_2"] == (k == 4))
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
