"""Tests of nfair_env.render: live frames, human mode under Agg, episode figures."""

from __future__ import annotations

import gc

import matplotlib

matplotlib.use("Agg")  # headless: human mode must draw without a window

import numpy as np
import pytest

import nfair_env
from nfair_env import render
from nfair_env.units import FT, NM

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _random_episode(scenario: str, steps: int, seed: int = 0, render_mode: str = "rgb_array", **kw):
    env = nfair_env.parallel_env(scenario=scenario, render_mode=render_mode, **kw)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):  # bounded
        if not env.agents:
            break
        env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
    return env


def _assert_png(path) -> None:
    assert path.is_file(), path
    data = path.read_bytes()
    assert len(data) > 1000, (path, len(data))
    assert data[:8] == PNG_MAGIC
    assert data[12:16] == b"IHDR"
    w, h = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert w > 100 and h > 100


def _red_pixels(frame: np.ndarray) -> int:
    f = frame.astype(int)
    return int(np.count_nonzero((f[..., 0] > 190) & (f[..., 1] < 90) & (f[..., 2] < 90)))


# ------------------------------------------------------------------ rgb_array frames
def test_rgb_array_frame_shape_dtype_and_changes():
    env = nfair_env.parallel_env(scenario="paper5", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    assert isinstance(f0, np.ndarray)
    assert f0.shape == (480, 640, 3)
    assert f0.dtype == np.uint8
    assert f0.std() > 1.0 and len(np.unique(f0.reshape(-1, 3), axis=0)) > 20  # not constant
    rng = np.random.default_rng(1)
    for _ in range(40):  # bounded
        env.step({a: rng.uniform(-1, 1, 3) for a in env.agents})
    f1 = env.render()
    assert f1.shape == f0.shape and f1.dtype == np.uint8
    assert np.count_nonzero(np.any(f1 != f0, axis=-1)) > 50  # aircraft moved, time changed
    f2 = env.render()
    np.testing.assert_array_equal(f1, f2)  # same state -> same frame (blitting restores cleanly)
    env.close()


@pytest.mark.parametrize("size", [(200, 300), (241, 333), (600, 400)])
def test_rgb_array_frame_follows_render_size(size):
    env = nfair_env.parallel_env(scenario="head_on_atc", render_mode="rgb_array", render_size=size)
    env.reset(seed=0)
    f = env.render()
    assert f.shape == (*size, 3) and f.dtype == np.uint8
    assert f.std() > 1.0


def test_frame_after_reset_and_other_scenarios():
    env = _random_episode("random", 5, n_aircraft=30)
    f = env.render()
    assert f.shape == (480, 640, 3)
    env.reset(seed=3)
    g = env.render()
    assert g.shape == f.shape and not np.array_equal(f, g)


def test_loss_of_separation_is_highlighted_red():
    env = nfair_env.parallel_env(scenario="head_on_atc", render_mode="rgb_array")
    env.reset(seed=0)
    before = _red_pixels(env.render())
    found = False
    for _ in range(400):  # head-on at ~2 x 230 m/s over 80 NM: LoS within ~300 s
        env.step({a: np.zeros(3) for a in env.agents})
        flags, pairs = render.los_flags(env.traffic.pos, env.scenario.sep_h, env.scenario.sep_v, env.traffic.active)
        if pairs:
            found = True
            break
        if not env.agents:
            break
    assert found and flags.all()
    assert _red_pixels(env.render()) > before + 50


def test_inactive_aircraft_are_greyed_and_frames_still_render():
    env = nfair_env.parallel_env(scenario="head_on_atc", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(800):  # straight past each other (LoS) to their goals: both arrive and finish
        if not env.agents:
            break
        env.step({a: np.zeros(3) for a in env.agents})
    assert not env.agents
    f = env.render()
    assert f.shape == (480, 640, 3) and f.std() > 1.0


def test_render_without_mode_warns_and_returns_none():
    env = nfair_env.parallel_env(scenario="paper5")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_human_mode_under_agg_does_not_crash():
    env = nfair_env.parallel_env(scenario="paper5", render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    fig = env._fig
    assert fig is not None
    for _ in range(3):  # step() renders in human mode
        env.step({a: np.zeros(3) for a in env.agents})
    assert env._fig is fig  # reused
    env.close()
    assert env._fig is None


def test_show_frame_reuses_figure():
    import matplotlib.pyplot as plt

    frame = np.zeros((60, 80, 3), np.uint8)
    fig = render.show_frame(frame, None)
    assert render.show_frame(frame + 10, fig) is fig
    plt.close(fig)
    fig2 = render.show_frame(frame, fig)  # closed window -> a new figure
    assert fig2 is not fig
    plt.close(fig2)


def test_frame_cache_is_per_env_and_weak():
    a = nfair_env.parallel_env(scenario="paper5", render_mode="rgb_array")
    b = nfair_env.parallel_env(scenario="head_on_atc", render_mode="rgb_array")
    a.reset(seed=0)
    b.reset(seed=0)
    fa, fb = a.render(), b.render()
    assert not np.array_equal(fa, fb)
    np.testing.assert_array_equal(a.render(), fa)
    n = len(render._CACHE)
    del a, b
    gc.collect()
    assert len(render._CACHE) <= n - 2


# ------------------------------------------------------------------ helpers
def test_los_flags_uses_larger_separation_of_pair():
    pos = np.array([[0.0, 0.0, 0.0], [0.07, 0.0, 0.0], [5.0, 0.0, 0.0], [5.0, 0.0, 0.2]])
    sep_h = np.array([0.05, 0.1, 0.05, 0.05])
    sep_v = np.array([0.05, 0.05, 0.05, 0.05])
    flags, pairs = render.los_flags(pos, sep_h, sep_v, np.ones(4, bool))
    assert pairs == 1 and flags.tolist() == [True, True, False, False]  # 0.07 < max(0.05, 0.1)
    flags, pairs = render.los_flags(pos, sep_h, sep_v, np.array([True, False, True, True]))
    assert pairs == 0 and not flags.any()


def test_runs_split_on_respawn_and_keep_last_active_sample():
    act = np.array([True, True, False, False, True, True, False])
    assert render._runs(act) == [slice(0, 3), slice(4, 7)]
    assert render._runs(np.zeros(4, bool)) == []


def test_display_units():
    si = render.display_units("si")
    assert si.length == NM and si.length_label == "NM" and si.alt_label == "FL"
    assert abs(si.alt - 100 * FT) < 1e-12 and si.speed_label == "kt" and si.vspeed_label == "fpm"
    assert si.rate_label == "deg/s"
    nu = render.display_units("normalised")
    assert nu.length == 1.0 and nu.length_label == "length units" and nu.time_label == "time units"
    with pytest.raises(ValueError):
        render.display_units("imperial")


# ------------------------------------------------------------------ episode figures
@pytest.mark.parametrize("scenario", ["paper5", "head_on_atc"])
def test_plot_episode_writes_three_pngs(tmp_path, scenario):
    env = _random_episode(scenario, 50)
    h = env.history
    assert h["pos"].shape[0] == 51
    paths = render.plot_episode(h, env.scenario, tmp_path / f"{scenario}.png", title="test")
    assert [p.name for p in paths] == [f"{scenario}_paths.png", f"{scenario}_speeds.png", f"{scenario}_vertical.png"]
    for p in paths:
        _assert_png(p)
    top = render.plot_top_view(h, env.scenario, tmp_path / f"{scenario}_top")
    assert top.name == f"{scenario}_top.png"
    _assert_png(top)
    assert sorted(q.name for q in tmp_path.iterdir()) == sorted([*(p.name for p in paths), top.name])  # no temp files


def test_plot_episode_into_directory_with_finished_aircraft(tmp_path):
    env = nfair_env.parallel_env(scenario="head_on_atc", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(800):  # fly straight until both arrive
        if not env.agents:
            break
        env.step({a: np.zeros(3) for a in env.agents})
    h = env.history
    assert not h["active"][-1].any()
    out = tmp_path / "figs"
    out.mkdir()
    paths = render.plot_episode(h, env.scenario, out)
    assert [p.name for p in paths] == ["episode_paths.png", "episode_speeds.png", "episode_vertical.png"]
    for p in paths:
        _assert_png(p)
    _assert_png(render.plot_top_view(h, env.scenario, out))


def test_plot_episode_rejects_bad_history(tmp_path):
    env = _random_episode("paper5", 3)
    h = dict(env.history)
    h.pop("omega")
    with pytest.raises(ValueError, match="omega"):
        render.plot_episode(h, env.scenario, tmp_path / "x")
    h = env.history
    h["u"] = h["u"][:, :2]
    with pytest.raises(ValueError, match="u"):
        render.plot_episode(h, env.scenario, tmp_path / "x")
