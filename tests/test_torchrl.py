"""TorchRL's PettingZooWrapper recipe (skipped when torchrl is not installed: ``pip install -e ".[torchrl]"``)."""

import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl")

from tensordict import TensorDict  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import nfair_env  # noqa: E402
from nfair_env.scenarios import AircraftLimits, Scenario, Workspace  # noqa: E402
from nfair_env.wrappers.torchrl import GROUP, INFO_KEYS, make_torchrl_env  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]


def staggered(goal_dists=(0.02, 0.05, 0.1, 0.9)) -> Scenario:
    """Aircraft k flies east along y = 0.2 k to a goal goal_dists[k] ahead: flying straight at u_d
    = 5e-4 per step it arrives after about (goal_dists[k] - 0.01) / 5e-4 steps (20, 80, 180, never)."""
    n = len(goal_dists)
    lim = AircraftLimits.broadcast(n, u_min=-2e-3, u_max=2e-3, u_desired=5e-4, omega_max=0.05,
                                   climb_limit=np.deg2rad(15), descent_limit=np.deg2rad(-20), radius=0.025)
    y = 0.2 * np.arange(n) - 0.3
    start = np.stack([np.full(n, -0.45), y, np.zeros(n)], axis=1)
    goal = start + np.stack([np.asarray(goal_dists), np.zeros(n), np.zeros(n)], axis=1)
    return Scenario(
        name="staggered", start_pos=start, start_heading=np.zeros(n), goal_pos=goal, goal_heading=np.zeros(n),
        limits=lim, sep_h=0.05, sep_v=0.05, lookahead=100.0, workspace=Workspace("sphere", (0, 0, 0), 1.0),
        dt=1.0, max_steps=2000, target_radius=0.01, arrival_radius=0.01, arrival_heading_tol=np.deg2rad(10),
        sensing_radius=0.3,
    )


def straight_policy(td):
    """Action 0 for every aircraft: fly straight and level at u_desired."""
    td.set((GROUP, "action"), torch.zeros(td.get((GROUP, "observation")).shape[:-1] + (3,)))
    return td


def test_check_env_specs_staggered():
    env = make_torchrl_env(staggered(), max_cycles=350, seed=0)
    check_env_specs(env)
    assert env.observation_spec["state"].shape == (4 * 13,)


@pytest.mark.parametrize("name", nfair_env.list_scenarios())
def test_check_env_specs_every_scenario(name):
    if nfair_env.parallel_env(scenario=name).timed:  # flows: the native envs (test_flows_*)
        with pytest.raises(ValueError, match="NfairTorchRLEnv"):
            make_torchrl_env(name, max_cycles=50, seed=0)
        return
    check_env_specs(make_torchrl_env(name, max_cycles=50, seed=0))


FLOW = dict(density=40.0, radius=25 * 1852.0, duration=200.0, warmup=0.0)


def test_flows_native_env_slot_episodes():
    """Slots as the agent axis: a slot is done on the step its flight ends (as the flight log
    says), masked where no flight is shown, and the root is done at the episode's end."""
    from nfair_env.wrappers.torchrl import NfairTorchRLEnv

    env = NfairTorchRLEnv("flow", seed=2, **FLOW)
    check_env_specs(env)
    td = env.rollout(1000, straight_policy, break_when_any_done=True)  # bounded by the 200 s horizon
    nxt = td["next"]
    assert nxt["done"][-1].item() and not nxt["done"][:-1].any()
    log = env.par_env.sim.flight_log.copies[0]
    ends = int(nxt[GROUP, "done"].sum())
    assert ends == int(np.count_nonzero(log.entered & np.isfinite(log.exit)))
    mask = nxt[GROUP, "mask"]
    assert not (mask & nxt[GROUP, "done"].squeeze(-1)).any()  # a done slot shows its ended flight
    assert nxt[GROUP, "reward"].isfinite().all()
    assert mask[-1].sum() == 0 and td[GROUP, "mask"].any()


def test_flows_batched_env_copies_equal_single_envs():
    from nfair_env.wrappers.torchrl import NfairTorchRLEnv, NfairTorchRLVectorEnv

    check_env_specs(NfairTorchRLVectorEnv("flow", num_envs=2, seed=4, **FLOW))
    venv = NfairTorchRLVectorEnv("flow", num_envs=2, seed=4, **FLOW)
    out = venv.rollout(60, straight_policy, break_when_any_done=False)
    for b in range(2):
        single = NfairTorchRLEnv("flow", seed=4 + b, **FLOW).rollout(60, straight_policy, break_when_any_done=False)
        for key in ("observation", "mask", "done", "reward"):
            torch.testing.assert_close(out["next", GROUP, key][b], single["next", GROUP, key], rtol=0, atol=0)


def test_keep_finished_agents_rejected():
    with pytest.raises(ValueError, match="keep_finished_agents"):
        make_torchrl_env("paper5", keep_finished_agents=True)


def test_staggered_arrivals_rollout_350_steps():
    env = make_torchrl_env(staggered(), max_cycles=350, seed=0)
    td = env.rollout(350, policy=straight_policy, break_when_any_done=False, auto_reset=True)
    assert td.batch_size == (350,)
    mask = td.get((GROUP, "mask")).numpy()  # (T, N): aircraft acting at step t
    first_masked = [int(np.argmin(mask[:, k])) if not mask[:, k].all() else None for k in range(4)]
    # staggered: aircraft 0, 1, 2 leave at different steps, near (d - 0.01) / u_d; aircraft 3 flies on.
    for k, expect in enumerate((20, 80, 180)):
        assert abs(first_masked[k] - (expect + 1)) <= 2, first_masked
        assert not mask[first_masked[k]:, k].any()
    assert first_masked[3] is None
    done = td.get(("next", "done")).squeeze(-1).numpy()
    assert not done[:-1].any() and done[-1]  # the episode ends only at max_cycles, not at the first arrival
    trunc = td.get(("next", GROUP, "truncated")).squeeze(-1).numpy()
    term = td.get(("next", GROUP, "terminated")).squeeze(-1).numpy()
    assert term[-1, :3].all() and trunc[-1, 3] and not term[-1, 3]
    rew = td.get(("next", GROUP, "reward")).squeeze(-1).numpy()
    assert np.all(rew[~mask] == 0.0)  # aircraft finished before step t get 0 on it
    arrival_w = nfair_env.EnvConfig().weights["arrival"]
    assert rew[first_masked[0] - 1, 0] > 0.5 * arrival_w  # the arrival bonus on its last step
    state = td.get("state").numpy()
    assert env.observation_spec["state"].is_in(torch.as_tensor(state[-1]))
    np.testing.assert_array_equal(state[-1].reshape(4, 13)[:3], 0.0)  # finished slots are zeros


def test_auto_reset_after_the_last_aircraft():
    env = make_torchrl_env(staggered(), max_cycles=40, seed=0)
    td = env.rollout(120, policy=straight_policy, break_when_any_done=False, auto_reset=True)
    done = td.get(("next", "done")).squeeze(-1).numpy()
    assert list(np.flatnonzero(done)) == [39, 79, 119]
    assert td.get((GROUP, "mask"))[40].all()  # every aircraft back after the reset


def test_strict_actions_break_torchrl():
    """Why the default is lenient: TorchRL sends actions for finished agents."""
    env = make_torchrl_env(staggered(), max_cycles=350, seed=0, strict_actions=True)
    with pytest.raises(ValueError, match="finished agents"):
        env.rollout(100, policy=straight_policy, break_when_any_done=False)


def test_random_policy_rollout_has_finite_data():
    env = make_torchrl_env("paper5", max_cycles=300, seed=1)
    td = env.rollout(320, break_when_any_done=False)
    assert isinstance(td, TensorDict) and td.batch_size == (320,)
    for key in [(GROUP, "observation"), ("next", GROUP, "reward"), "state"]:
        assert torch.isfinite(td.get(key)).all()


@pytest.mark.parametrize("which", ["wrapper", "native"])
def test_torchrl_ppo_example_runs(which):
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "torchrl_ppo.py"), "--scenario", "head_on", "--iterations", "2",
         "--frames", "200", "--max-cycles", "100", "--epochs", "1", "--minibatch", "200", "--env", which],
        capture_output=True, text=True, timeout=300, env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("iteration ")]
    assert len(lines) == 2 and all("episode_return_mean=" in ln for ln in lines)
    assert "episodes=2" in lines[0]  # 200 frames of 100-step episodes


# ---------------------------------------------------------------- the native EnvBase over step_slots
def test_native_env_specs_and_same_data_as_the_wrapper():
    from nfair_env.wrappers.torchrl import NfairTorchRLEnv

    native = NfairTorchRLEnv(staggered(), max_cycles=350, seed=0, safety_info=False)  # the wrapper has no info
    check_env_specs(native)
    wrapper = make_torchrl_env(staggered(), max_cycles=350, seed=0)
    ta = native.rollout(700, policy=straight_policy, break_when_any_done=False)  # two episodes
    tb = wrapper.rollout(700, policy=straight_policy, break_when_any_done=False)
    keys = set(tb.keys(True, True))
    assert set(ta.keys(True, True)) == keys
    for k in keys:
        if k[-1] == "truncated":
            continue  # the wrapper also marks aircraft truncated once they have arrived (below)
        x, y = ta.get(k), tb.get(k)
        assert torch.equal(x, y) if x.dtype == torch.bool else torch.allclose(x, y, atol=1e-6), k
    trunc = ta.get(("next", GROUP, "truncated")).squeeze(-1).numpy()
    assert not trunc[:349, :3].any() and trunc[349, 3] and not trunc[349, :3].any()  # arrivals are not truncations


def test_native_env_in_a_serial_batch():
    from torchrl.envs import SerialEnv

    from nfair_env.wrappers.torchrl import NfairTorchRLEnv

    env = SerialEnv(2, lambda: NfairTorchRLEnv("paper5", max_cycles=30))
    td = env.rollout(65, break_when_any_done=False)
    assert td.batch_size == (2, 65)
    assert td.get(("next", "done")).squeeze(-1).sum(-1).tolist() == [2, 2]  # each copy: 2 episodes of 30 steps


def test_batched_env_specs_partial_resets_and_copies_equal_single_envs():
    """NfairTorchRLVectorEnv: B = 3 copies in one simulator step; copy b seeded s + b equals the
    single native env seeded s + b across two episodes (TorchRL resets only the finished copies)."""
    from nfair_env.wrappers.torchrl import NfairTorchRLEnv, NfairTorchRLVectorEnv

    venv = NfairTorchRLVectorEnv(staggered(), num_envs=3, max_cycles=200, seed=7)
    check_env_specs(venv)
    venv = NfairTorchRLVectorEnv(staggered(), num_envs=3, max_cycles=200, seed=7)
    td = venv.rollout(450, policy=straight_policy, break_when_any_done=False)
    assert td.batch_size == (3, 450)
    assert td.get(("next", "done")).squeeze(-1).sum(-1).tolist() == [2, 2, 2]  # episodes of 200 steps
    for b in range(3):
        single = NfairTorchRLEnv(staggered(), max_cycles=200, seed=7 + b).rollout(
            450, policy=straight_policy, break_when_any_done=False)
        for k in (("next", GROUP, "observation"), ("next", GROUP, "reward"), ("next", GROUP, "done"),
                  ("next", GROUP, "mask"), ("next", "done"), ("next", "state"),
                  *(("next", GROUP, "info", key) for key in INFO_KEYS)):
            x, y = td.get(k)[b], single.get(k)
            assert torch.equal(x, y), (b, k)


def test_batched_env_random_policy_rollout():
    from nfair_env.wrappers.torchrl import NfairTorchRLVectorEnv

    venv = NfairTorchRLVectorEnv("random_atc", num_envs=16, n_aircraft=5, max_cycles=40, seed=0)
    td = venv.rollout(100, break_when_any_done=False)
    assert td.batch_size == (16, 100)
    assert torch.isfinite(td.get(("next", GROUP, "observation"))).all()
    assert td.get(("next", "done")).any()


# ---------------------------------------------------------------- safety infos, group_map, render
def head_on_close(sep_h: float = 0.1) -> Scenario:
    """Two aircraft 0.2 apart flying at each other at 5e-4 per step each (closure 1e-3 per step):
    LoS (distance < sep_h = 0.1) from step ~100, contact (distance < 2 * radius = 0.05) at ~150."""
    lim = AircraftLimits.broadcast(2, u_min=-2e-3, u_max=2e-3, u_desired=5e-4, omega_max=0.05,
                                   climb_limit=np.deg2rad(15), descent_limit=np.deg2rad(-20), radius=0.025)
    start = np.array([[-0.1, 0.0, 0.0], [0.1, 0.0, 0.0]])
    return Scenario(
        name="head_on_close", start_pos=start, start_heading=np.array([0.0, np.pi]),
        goal_pos=np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]]), goal_heading=np.array([0.0, np.pi]),
        limits=lim, sep_h=sep_h, sep_v=0.05, lookahead=100.0, workspace=Workspace("sphere", (0, 0, 0), 1.0),
        dt=1.0, max_steps=2000, target_radius=0.01, arrival_radius=0.01, arrival_heading_tol=np.deg2rad(10),
        sensing_radius=0.5,
    )


@pytest.mark.parametrize("which", ["native", "vector"])
def test_safety_info_los_and_collision_head_on(which):
    from nfair_env.wrappers.torchrl import NfairTorchRLEnv, NfairTorchRLVectorEnv

    env = (NfairTorchRLEnv(head_on_close(), max_cycles=300, seed=0) if which == "native"
           else NfairTorchRLVectorEnv(head_on_close(), num_envs=1, max_cycles=300, seed=0))
    td = env.rollout(300, policy=straight_policy, break_when_any_done=True)
    if which == "vector":
        td = td[0]
    info = td.get(("next", GROUP, "info"))
    los = info.get("los").squeeze(-1).numpy()  # (T, 2)
    outcome = info.get("outcome").squeeze(-1).numpy()
    assert los.min() >= 0.0 and los.max() <= 1.0
    steps_in_los = np.flatnonzero(los[:, 0] > 0)
    assert steps_in_los.size and abs(int(steps_in_los[0]) - 100) <= 2  # distance 0.2 - 1e-3 t < 0.1
    np.testing.assert_array_equal(los[:, 0], los[:, 1])  # a pair: both in LoS together
    last = td.batch_size[0] - 1
    assert abs(last - 150) <= 2 and (outcome[last] == 2).all() and not outcome[:last].any()
    assert info.get("collided")[last].all() and not info.get("arrived").any()
    assert (los[steps_in_los[0] + 1:last] == 1.0).all()  # every substep in LoS from then on
    term = td.get(("next", GROUP, "terminated")).squeeze(-1).numpy()
    np.testing.assert_array_equal(term, outcome > 0)


def test_safety_info_arrivals_and_truncation_staggered():
    from nfair_env.wrappers.torchrl import NfairTorchRLVectorEnv

    env = NfairTorchRLVectorEnv(staggered(), num_envs=2, max_cycles=350, seed=0)
    td = env.rollout(350, policy=straight_policy, break_when_any_done=False)
    info = td.get(("next", GROUP, "info"))
    outcome = info.get("outcome").squeeze(-1).numpy()  # (B, T, N)
    term = td.get(("next", GROUP, "terminated")).squeeze(-1).numpy()
    arrived = info.get("arrived").squeeze(-1).numpy()
    # an aircraft's outcome is set on exactly one step: the step it ends on
    assert ((outcome > 0).sum(axis=1) == 1).all()
    np.testing.assert_array_equal(arrived, outcome == 1)
    np.testing.assert_array_equal(arrived[..., :3].argmax(axis=1), term[..., :3].argmax(axis=1))
    assert (outcome[:, -1, 3] == 4).all()  # aircraft 3 is cut by the step limit
    assert (info.get("los") == 0).all()  # 0.2 apart, sep_h 0.05: never in LoS


def test_safety_info_off_and_spec():
    from nfair_env.wrappers.torchrl import NfairTorchRLEnv, NfairTorchRLVectorEnv

    assert "info" not in NfairTorchRLEnv("paper5", safety_info=False).observation_spec[GROUP]
    spec = NfairTorchRLVectorEnv("paper5", num_envs=4).observation_spec[(GROUP, "info")]
    assert set(spec.keys()) == set(INFO_KEYS) and spec["los"].shape == (4, 5, 1)


def test_group_map():
    from nfair_env.wrappers.torchrl import NfairTorchRLEnv, NfairTorchRLVectorEnv

    names = [f"aircraft_{i}" for i in range(5)]
    assert NfairTorchRLEnv("paper5").group_map == {GROUP: names}
    assert NfairTorchRLVectorEnv("paper5", num_envs=3).group_map == {GROUP: names}
    assert make_torchrl_env("paper5").group_map == {GROUP: names}


def test_render_rgb_array():
    from nfair_env.wrappers.torchrl import NfairTorchRLEnv, NfairTorchRLVectorEnv

    env = NfairTorchRLEnv("paper5", seed=0, render_size=(120, 160))
    env.reset()
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.min() < 255
    with pytest.raises(ValueError, match="rgb_array"):
        env.render(mode="human")
    venv = NfairTorchRLVectorEnv("random_atc", num_envs=2, n_aircraft=4, seed=0, record_history=True,
                                 render_size=(120, 160))
    venv.rollout(5, break_when_any_done=False)
    f0, f1 = venv.render(copy=0), venv.render(mode="rgb_array", copy=1)
    assert f0.shape == f1.shape == (120, 160, 3) and not np.array_equal(f0, f1)  # two different random copies
    with pytest.raises(ValueError, match="copy"):
        venv.render(copy=2)


def test_flows_render_every_copy():
    """Frames of flow traffic (the zones are the slots' live rows, not the scenario's flights)."""
    from nfair_env.wrappers.torchrl import NfairTorchRLVectorEnv

    venv = NfairTorchRLVectorEnv("flow", num_envs=2, seed=0, record_history=True, render_size=(120, 160), **FLOW)
    venv.rollout(5, straight_policy, break_when_any_done=False)
    f0, f1 = venv.render(copy=0), venv.render(copy=1)
    assert f0.shape == f1.shape == (120, 160, 3) and not np.array_equal(f0, f1)
