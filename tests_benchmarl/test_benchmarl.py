"""nfair as BenchMARL tasks (run in a venv of their own: BenchMARL pins torchrl<0.12; .ci/run_clients).

MAPPO and IPPO train 2 iterations each on a scenario whose aircraft finish at different steps,
from the Python API and from the hydra command line (``python -m nfair_env.benchmarl.run``).
"""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("benchmarl")

from benchmarl.algorithms import IppoConfig, MappoConfig
from benchmarl.environments import task_config_registry
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models import MlpConfig
from torchrl.envs.utils import check_env_specs

import nfair_env
from nfair_env.benchmarl import (
    CONF_DIR,
    NfairTask,
    NfairTaskClass,
    NfairTaskConfig,
    register,
    task_yaml,
)
from nfair_env.scenarios import AircraftLimits, Scenario, Workspace
from nfair_env.scenarios.io import save_scenario
from nfair_env.wrappers.torchrl import GROUP, INFO_KEYS

ROOT = pathlib.Path(__file__).resolve().parents[1]
torch.set_num_threads(1)

#: Steps of the staggered episodes: aircraft 0 and 1 arrive near steps 10 and 30, aircraft 2 flies to the limit.
MAX_CYCLES = 40


def staggered() -> Scenario:
    """Aircraft k flies east along y = 0.2 k to a goal goal_dists[k] ahead at u_d = 5e-4 per step:
    flying straight it arrives after about (d - 0.01) / 5e-4 steps (10, 30, never)."""
    d = np.array([0.015, 0.025, 0.9])
    n = d.size
    lim = AircraftLimits.broadcast(n, u_min=-2e-3, u_max=2e-3, u_desired=5e-4, omega_max=0.05,
                                   climb_limit=np.deg2rad(15), descent_limit=np.deg2rad(-20), radius=0.025)
    start = np.stack([np.full(n, -0.45), 0.2 * np.arange(n) - 0.2, np.zeros(n)], axis=1)
    goal = start + np.stack([d, np.zeros(n), np.zeros(n)], axis=1)
    return Scenario(
        name="staggered", start_pos=start, start_heading=np.zeros(n), goal_pos=goal, goal_heading=np.zeros(n),
        limits=lim, sep_h=0.05, sep_v=0.05, lookahead=100.0, workspace=Workspace("sphere", (0, 0, 0), 1.0),
        dt=1.0, max_steps=2000, target_radius=0.01, arrival_radius=0.01, arrival_heading_tol=np.deg2rad(10),
        sensing_radius=0.3,
    )


def small_experiment_config(tmp_path, n_envs: int = 4) -> ExperimentConfig:
    cfg = ExperimentConfig.get_from_yaml()
    cfg.max_n_iters = 2
    cfg.max_n_frames = None
    cfg.on_policy_collected_frames_per_batch = n_envs * MAX_CYCLES
    cfg.on_policy_n_envs_per_worker = n_envs
    cfg.on_policy_n_minibatch_iters = 1
    cfg.on_policy_minibatch_size = n_envs * MAX_CYCLES
    cfg.evaluation = False
    cfg.render = False
    cfg.loggers = ["csv"]
    cfg.create_json = False
    cfg.checkpoint_at_end = False
    cfg.save_folder = str(tmp_path)
    return cfg


def staggered_task() -> NfairTaskClass:
    return NfairTask.HEAD_ON.get_task(config={"scenario": staggered(), "max_cycles": MAX_CYCLES})


def test_a_task_and_a_yaml_per_registered_scenario():
    names = nfair_env.list_scenarios()
    assert sorted(t.name.lower() for t in NfairTask) == names
    assert sorted(p.stem for p in (CONF_DIR / "task" / "nfair").glob("*.yaml")) == names
    register()
    for name in names:
        task = task_config_registry[f"nfair/{name}"].get_from_yaml()
        assert task.task_config == NfairTaskConfig(scenario=name)
        assert task_yaml(name).is_file()


def test_specs_unbatched_mask_out_state_in():
    task = staggered_task()
    env = task.get_env_fun(num_envs=3, continuous_actions=True, seed=0, device="cpu")()
    check_env_specs(env)
    assert env.batch_size == (3,)
    obs = task.observation_spec(env)
    assert set(obs.keys(True, True)) == {(GROUP, "observation")}  # no mask, no info, no state
    assert obs[(GROUP, "observation")].shape == (3, env.observation_spec[(GROUP, "observation")].shape[-1])
    assert task.state_spec(env)["state"].shape == (3 * 13,)
    assert set(task.info_spec(env)[(GROUP, "info")].keys()) == set(INFO_KEYS)
    assert task.action_spec(env)[(GROUP, "action")].shape == (3, 3)
    assert task.group_map(env) == {GROUP: ["aircraft_0", "aircraft_1", "aircraft_2"]}
    assert task.max_steps(env) == MAX_CYCLES
    with pytest.raises(ValueError, match="continuous"):
        task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")


def test_bad_task_config():
    with pytest.raises(ValueError, match="unknown nfair task keys"):
        NfairTask.PAPER5.get_task(config={"scenario": "paper5", "n_aircraft": 3})
    with pytest.raises(ValueError, match="max_cycles"):
        NfairTask.PAPER5.get_task(config={"scenario": "paper5", "max_cycles": 0})
    with pytest.raises(ValueError, match="scenario_options"):
        NfairTaskConfig(scenario="random", scenario_options=[1])


def test_log_info_padding_and_outcomes():
    task = staggered_task()
    env = task.get_env_fun(num_envs=2, continuous_actions=True, seed=0, device="cpu")()

    def straight(td):
        td.set((GROUP, "action"), torch.zeros(td.get((GROUP, "observation")).shape[:-1] + (3,)))
        return td

    batch = env.rollout(MAX_CYCLES, policy=straight, break_when_any_done=False)
    logs = NfairTaskClass.log_info(batch)
    mask = batch.get((GROUP, "mask")).numpy()  # (B, T, N)
    first_off = [int(np.argmin(mask[0, :, k])) for k in range(2)]
    assert all(abs(f - e) <= 2 for f, e in zip(first_off, (11, 31))), first_off
    padding = 1.0 - mask.mean()
    assert logs["collection/nfair/padding_share"] == pytest.approx(padding)
    assert 0.25 < padding < 0.5  # aircraft 0 pads ~29 of 40 steps, aircraft 1 ~9, aircraft 2 none
    assert logs["collection/nfair/ended"] == 6.0  # 3 aircraft x 2 copies, each episode ends at MAX_CYCLES
    assert logs["collection/nfair/arrival_rate"] == pytest.approx(2 / 3)
    assert logs["collection/nfair/truncation_rate"] == pytest.approx(1 / 3)
    assert logs["collection/nfair/los_share"] == 0.0


@pytest.mark.parametrize("algorithm", [MappoConfig, IppoConfig], ids=["mappo", "ippo"])
def test_two_iterations_on_staggered_finishes(algorithm, tmp_path):
    exp = Experiment(task=staggered_task(), algorithm_config=algorithm.get_from_yaml(),
                     model_config=MlpConfig.get_from_yaml(), critic_model_config=MlpConfig.get_from_yaml(), seed=0,
                     config=small_experiment_config(tmp_path))
    assert exp.state_spec is not None and "state" in exp.state_spec.keys()  # the critic gets the global state  # noqa: SIM118
    exp.run()
    assert exp.n_iters_performed == 2 and exp.total_frames == 2 * 4 * MAX_CYCLES
    scalars = {p.stem for p in tmp_path.rglob("*.csv")}
    for key in ("collection_aircraft_info_los", "collection_aircraft_info_arrived", "collection_nfair_padding_share",
                "collection_nfair_arrival_rate"):
        assert key in scalars, sorted(scalars)
    for p in tmp_path.rglob("*.csv"):
        if p.stem == "collection_nfair_padding_share":
            share = [float(line.split(",")[1]) for line in p.read_text().splitlines()]
            assert len(share) == 2 and all(0.0 < s < 1.0 for s in share)


def test_hydra_command_line(tmp_path):
    path = tmp_path / "staggered.json"
    save_scenario(staggered(), path)
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
           "OMP_NUM_THREADS": "1"}
    frames = 4 * MAX_CYCLES
    cmd = [sys.executable, "-m", "nfair_env.benchmarl.run", "task=nfair/head_on", "algorithm=mappo",
           f"task.scenario={json.dumps(str(path))}", f"task.max_cycles={MAX_CYCLES}",
           "experiment.max_n_iters=2", "experiment.max_n_frames=null", "experiment.on_policy_n_envs_per_worker=4",
           f"experiment.on_policy_collected_frames_per_batch={frames}", "experiment.on_policy_n_minibatch_iters=1",
           f"experiment.on_policy_minibatch_size={frames}", "experiment.evaluation=true",
           "experiment.evaluation_interval=" + str(frames), "experiment.evaluation_episodes=2",
           "experiment.render=false", "experiment.loggers=[csv]", f"hydra.run.dir={tmp_path / 'run'}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path, check=False)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "Task: nfair/head_on" in proc.stdout
    scalars = {p.stem for p in (tmp_path / "run").rglob("*.csv")}
    assert {"collection_nfair_padding_share", "eval_reward_episode_reward_mean"} <= scalars, sorted(scalars)
