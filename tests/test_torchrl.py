"""TorchRL's PettingZooWrapper recipe (skipped when torchrl is not installed: ``pip install .[torchrl]``)."""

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
from nfair_env.wrappers.torchrl import GROUP, make_torchrl_env  # noqa: E402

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

    native = NfairTorchRLEnv(staggered(), max_cycles=350, seed=0)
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
                  ("next", GROUP, "mask"), ("next", "done"), ("next", "state")):
            x, y = td.get(k)[b], single.get(k)
            assert torch.equal(x, y), (b, k)


def test_batched_env_random_policy_rollout():
    from nfair_env.wrappers.torchrl import NfairTorchRLVectorEnv

    venv = NfairTorchRLVectorEnv("random_atc", num_envs=16, n_aircraft=5, max_cycles=40, seed=0)
    td = venv.rollout(100, break_when_any_done=False)
    assert td.batch_size == (16, 100)
    assert torch.isfinite(td.get(("next", GROUP, "observation"))).all()
    assert td.get(("next", "done")).any()
