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


def _colour_mask(img: np.ndarray, rgba, tol: int = 12) -> np.ndarray:
    """(H, W) bool: pixels within ``tol`` (0-255 units) of the colour ``rgba`` (floats 0-1)."""
    f = img[..., :3]
    f = (f * 255).round().astype(int) if f.dtype != np.uint8 else f.astype(int)
    want = (np.asarray(rgba[:3]) * 255).round().astype(int)
    return np.all(np.abs(f - want) <= tol, axis=-1)


def _x_extent(mask: np.ndarray) -> float:
    """Horizontal extent of the True pixels as a fraction of the image width (0 if none)."""
    xs = np.nonzero(mask)[1]
    return float(xs.max() - xs.min()) / mask.shape[1] if xs.size else 0.0


def _straight_head_on_history():
    """head_on_atc flown straight (zero actions, 10 substeps per step) until both arrive."""
    env = nfair_env.parallel_env(scenario="head_on_atc", substeps=10, record_history=True)
    env.reset(seed=0)
    for _ in range(100):  # bounded: they arrive after ~65 steps
        if not env.agents:
            break
        env.step({a: np.zeros(3) for a in env.agents})
    assert not env.agents
    return env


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
    # both aircraft are drawn in their slot colours at every size; aircraft 0 (west) left of 1 (east)
    cols = render._slot_colours(2)
    m0, m1 = _colour_mask(f, cols[0]), _colour_mask(f, cols[1])
    assert m0.sum() > 10 and m1.sum() > 10
    top = slice(0, size[0] // 2)  # the top view is the upper part of the frame
    assert np.nonzero(m0[top])[1].mean() < np.nonzero(m1[top])[1].mean()


def test_frame_after_reset_and_other_scenarios():
    env = _random_episode("random", 5, n_aircraft=30)
    f = env.render()
    assert f.shape == (480, 640, 3)
    cols = render._slot_colours(30)
    assert len(np.unique(cols[:, :3], axis=0)) == 30  # one colour per slot beyond tab10's 10
    drawn = sum(_colour_mask(f, c, tol=8).sum() > 3 for c in cols)
    assert drawn >= 25, drawn  # (a few may hide under neighbours)
    env.reset(seed=3)
    g = env.render()
    assert g.shape == f.shape and not np.array_equal(f, g)
    # a new draw moves the aircraft: each slot's pixels change place
    moved = sum(not np.array_equal(_colour_mask(f, c, 8), _colour_mask(g, c, 8)) for c in cols)
    assert moved >= 25, moved


def test_loss_of_separation_is_highlighted_red():
    env = nfair_env.parallel_env(scenario="head_on_atc", render_mode="rgb_array")
    env.reset(seed=0)
    before = _red_pixels(env.render())
    found = False
    for _ in range(400):  # head-on at ~2 x 230 m/s over 80 NM: LoS within ~300 s
        env.step({a: np.zeros(3) for a in env.agents})
        flags, pairs = render.los_flags(env.traffic.pos[0], env.scenario.sep_h, env.scenario.sep_v, env.traffic.active[0])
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
    env.reset(seed=0)
    active = env.render()
    cols = render._slot_colours(2)
    # finished: the triangles lose their slot colour (only goal marks keep it) and turn grey
    for c in cols:
        assert _colour_mask(f, c).sum() < 0.5 * _colour_mask(active, c).sum()
    grey = (204, 204, 204, 1.0)  # _GREY (0.6, alpha 0.5) over white
    g = [_colour_mask(x, np.array(grey[:3]) / 255, tol=6).sum() for x in (active, f)]
    assert g[1] > g[0] + 30, g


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
    import matplotlib.image as mpimg

    cols = render._slot_colours(env.scenario.n_aircraft)
    for p in [*paths, top]:
        img = mpimg.imread(p)
        for i, c in enumerate(cols):  # every aircraft appears in every figure
            assert _colour_mask(img, c).sum() > 15, (p.name, i)
    # the speed and vertical-speed lines run over the whole time axis
    for p in paths[1:]:
        img = mpimg.imread(p)
        union = np.any([_colour_mask(img, c) for c in cols], axis=0)
        assert _x_extent(union) > 0.6, p.name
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


def test_plotted_paths_cover_the_flown_distance(tmp_path):
    """Two aircraft flown straight across 80 NM of a 120 NM wide view: their drawn paths
    span over 40% of the top view's width, and draw far more pixels than a 3-step episode's."""
    import matplotlib.image as mpimg

    env = _straight_head_on_history()
    cols = render._slot_colours(2)
    long_top = mpimg.imread(render.plot_top_view(env.history, env.scenario, tmp_path / "long"))
    short = _random_episode("head_on_atc", 3, render_mode=None, record_history=True)
    short_top = mpimg.imread(render.plot_top_view(short.history, short.scenario, tmp_path / "short"))
    # the two routes are 0.4 NM apart: aircraft 1's line covers aircraft 0's, so count both
    union_long = np.any([_colour_mask(long_top, c) for c in cols], axis=0)
    union_short = np.any([_colour_mask(short_top, c) for c in cols], axis=0)
    assert 0.4 < _x_extent(union_long) < 0.95
    # start dots and goal marks are the same in both: the path lines make the difference
    assert union_long.sum() > union_short.sum() + 300, (union_long.sum(), union_short.sum())
    paths3d = mpimg.imread(render.plot_episode(env.history, env.scenario, tmp_path / "ep.png")[0])
    assert all(_x_extent(_colour_mask(paths3d, c)) > 0.3 for c in cols)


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
