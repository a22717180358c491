"""The HTML replay (:mod:`nfair_env.replay`, ``nfair replay``): its data in Python, and the page in a real
headless browser (Debian's Chromium + ChromeDriver, driven by selenium).

The browser tests skip when /usr/bin/chromium, /usr/bin/chromedriver or selenium is missing,
unless ``NFAIR_REQUIRE_BROWSER=1`` (CI), which makes them fail instead. Paths can be changed
with ``NFAIR_CHROMIUM`` and ``NFAIR_CHROMEDRIVER``. The screenshot goes to
``out/test-replay.png`` in the repository (an ignored folder), or ``NFAIR_SCREENSHOT_DIR``.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import tempfile
import zlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import nfair_env
from nfair_env.conflicts import detect, normalised_separation
from nfair_env.replay import (
    NOT_FLYING,
    decode_array,
    flying_mask,
    los_events,
    replay_data,
    select_rows,
    write_html,
)
from training.cli import main

REPO = Path(__file__).resolve().parents[1]
NM, FT = 1852.0, 0.3048


# ------------------------------------------------------------------------------- episodes
@pytest.fixture(scope="module")
def los_episode():
    """random_atc, 20 aircraft flown direct to their goals (no avoidance): 3 LoS events (seed 0)."""
    from baselines.direct import DirectPolicy

    env = nfair_env.parallel_env("random_atc", n_aircraft=20, record_history=True)
    pol = DirectPolicy()
    env.reset(seed=0)
    pol.reset(env)
    for _ in range(env.max_steps + 1):  # the env truncates at max_steps
        if not env.agents:
            break
        env.step(pol.act(env))
    m = env.episode_metrics()
    assert m.los_count > 0
    return env.history, env.scenario, m


def _los_truth(history, scenario, row):
    """Pairs (i < j) in LoS at ``row`` by the public formula, among the aircraft flying the substep."""
    fly = flying_mask(history["active"])[row]
    p = history["pos"][row]
    n = p.shape[0]
    i, j = np.triu_indices(n, 1)
    keep = fly[i] & fly[j]
    i, j = i[keep], j[keep]
    s = normalised_separation(p[i], p[j], np.maximum(scenario.sep_h[i], scenario.sep_h[j]),
                              np.maximum(scenario.sep_v[i], scenario.sep_v[j]))
    return {(int(a), int(b)) for a, b in zip(i[s < 1], j[s < 1])}


def _pairs(data, name, k):
    off = decode_array(data, name + "_off")
    p = decode_array(data, name + "_pairs")
    return {tuple(map(int, q)) for q in p[off[k]:off[k + 1]]}


# ------------------------------------------------------------------------------- data (no browser)
def test_positions_round_trip_within_quantisation(los_episode):
    hist, sc, _ = los_episode
    data = replay_data(hist, sc, frame_budget=20 * 200)
    meta = data["meta"]
    rows = np.asarray(meta["rows"])
    assert rows[0] == 0 and rows[-1] == hist["t"].shape[0] - 1 and meta["n_frames"] == rows.shape[0] <= 200
    q = meta["quant"]
    x, y, z = (decode_array(data, k).T for k in ("x", "y", "z"))  # (F, N)
    fly = flying_mask(hist["active"])[rows]
    assert np.array_equal(x == NOT_FLYING, ~fly)
    p = hist["pos"][rows]
    assert np.abs(q["cx"] + x[fly] * q["xy"] - p[fly][:, 0]).max() <= 0.5 * q["xy"] * (1 + 1e-9)
    assert np.abs(q["cy"] + y[fly] * q["xy"] - p[fly][:, 1]).max() <= 0.5 * q["xy"] * (1 + 1e-9)
    assert np.abs(q["cz"] + z[fly] * q["z"] - p[fly][:, 2]).max() <= 0.5 * q["z"] * (1 + 1e-9)
    assert q["xy"] < 10.0  # metres: a 200 NM picture on an int16 grid
    h = decode_array(data, "heading").T * q["heading"]
    err = np.angle(np.exp(1j * (h[fly] - hist["heading"][rows][fly])))
    assert np.abs(err).max() <= 0.5 * q["heading"] * (1 + 1e-6)
    assert np.allclose(meta["times"], hist["t"][rows])


def test_los_flags_count_what_the_metrics_count(los_episode):
    hist, sc, m = los_episode
    ev = los_events(hist["pos"], flying_mask(hist["active"]), sc.sep_h, sc.sep_v)
    ev = ev[ev[:, 0] >= 1]  # the simulator scores substeps 1..T-1 (row 0 is the initial state)
    key = ev[:, 1] * 100 + ev[:, 2]
    order = np.lexsort((ev[:, 0], key))
    k, r = key[order], ev[order, 0]
    entering = np.ones(k.shape[0], bool)
    entering[1:] = (k[1:] != k[:-1]) | (r[1:] != r[:-1] + 1)
    assert int(entering.sum()) == m.los_count
    assert ev.shape[0] * sc.dt == pytest.approx(m.los_seconds)
    for row in np.unique(ev[:, 0])[:5].tolist():  # against the public formula
        assert {(int(a), int(b)) for _, a, b in ev[ev[:, 0] == row]} == _los_truth(hist, sc, row)


def test_decimation_hides_no_los(los_episode):
    hist, sc, _ = los_episode
    data = replay_data(hist, sc, max_frames=60)
    rows = np.asarray(data["meta"]["rows"])
    ev = los_events(hist["pos"], flying_mask(hist["active"]), sc.sep_h, sc.sep_v)
    shown = set()
    for k in range(rows.shape[0]):
        now, recent = _pairs(data, "los", k), _pairs(data, "los_recent", k)
        assert now == _los_truth(hist, sc, int(rows[k])) and not (now & recent)
        shown |= {(k, p) for p in now | recent}
    for r, i, j in ev.tolist():  # every LoS row lands on the frame at or after it
        assert (int(np.searchsorted(rows, r)), (i, j)) in shown


def test_conflicts_are_detect_at_the_frame(los_episode):
    hist, sc, _ = los_episode
    data = replay_data(hist, sc, max_frames=40)
    rows = data["meta"]["rows"]
    fly = flying_mask(hist["active"])
    seen = 0
    for k, r in enumerate(rows):
        act = np.flatnonzero(fly[r])
        h, u = hist["heading"][r, act], hist["u"][r, act]
        vel = np.stack([u * np.cos(h), u * np.sin(h), hist["w"][r, act]], -1)
        res = detect(hist["pos"][r, act], vel, sc.sep_h[act], sc.sep_v[act], sc.lookahead)
        want = {tuple(map(int, act[p])) for p in res.conflict_pairs} - {tuple(map(int, act[p])) for p in res.los_pairs}
        assert _pairs(data, "conf", k) == want
        seen += len(want)
    assert seen > 0


def test_select_rows():
    assert select_rows(1, 5).tolist() == [0]
    assert select_rows(10, 5).tolist() == list(range(10))
    r = select_rows(7201, 500, frame_budget=1_000_000)
    assert r[0] == 0 and r[-1] == 7200 and r.shape[0] * 500 <= 1_000_000 + 500 and np.all(np.diff(r)[:-1] == 4)
    assert select_rows(101, 1, max_frames=11).tolist() == list(range(0, 101, 10))
    for bad in ({"frame_budget": 0}, {"max_frames": 1}):
        with pytest.raises(ValueError):
            select_rows(10, 2, **bad)


def _flows():
    """Two slots over 6 rows at 1 s: slot 0 flies flight 7 then is empty then flies flight 9; slot 1 is empty."""
    t = np.arange(6.0)
    fid = np.array([[7, -1], [7, -1], [-1, -1], [9, -1], [9, -1], [9, -1]])
    pos = np.zeros((6, 2, 3))
    pos[:, 0, 0] = 1000.0 * t
    pos[:, 0, 2] = 10000.0
    z = np.zeros((6, 2))
    hist = {"t": t, "pos": pos, "heading": z, "u": z + 200.0, "w": z.copy(), "active": fid >= 0}
    ws = SimpleNamespace(shape="cylinder", center=(0.0, 0.0, 0.0), radius=1e5, z_min=0.0, z_max=2e4)
    sc = SimpleNamespace(name="flows", sep_h=np.full(2, 5 * NM), sep_v=np.full(2, 1000 * FT), lookahead=300.0,
                         workspace=ws, units="si", goal_pos=np.zeros((2, 3)), aircraft_type=None)
    return hist, sc, fid


def test_flight_ids_follow_slots_and_empty_slots_are_hidden():
    hist, sc, fid = _flows()
    data = replay_data(hist, sc, flight_id=fid)
    assert data["meta"]["has_flight_id"] and data["meta"]["n_flights"] == 10
    f = decode_array(data, "flight")  # (N, F)
    x = decode_array(data, "x")
    # the flight ids say which frames a slot is empty (row 2), whatever ``active`` says
    assert f[0].tolist() == [7, 7, -1, 9, 9, 9] and f[1].tolist() == [-1] * 6
    assert (x[0] == NOT_FLYING).tolist() == [False, False, True, False, False, False]
    assert (x[1] == NOT_FLYING).all()


def test_page_is_self_contained(los_episode, tmp_path):
    hist, sc, _ = los_episode
    path = write_html(hist, sc, tmp_path / "r.html", max_frames=50)
    html = path.read_text()
    assert "<script src" not in html and "<link rel=\"stylesheet\"" not in html and "@import" not in html
    assert not re.search(r"(src|href)\s*=\s*[\"']?(https?:)?//", html)
    assert "http://" not in html and "https://" not in html
    meta = json.loads(html.split('id="nfair-meta">', 1)[1].split("</script>", 1)[0])
    blob = html.split('id="nfair-blob">', 1)[1].split("</script>", 1)[0].strip()
    assert meta["n_frames"] <= 50 and zlib.decompress(base64.b64decode(blob))


def test_bad_inputs_name_the_field(los_episode):
    hist, sc, _ = los_episode
    t_, n = hist["active"].shape
    cases = [
        ({k: v for k, v in hist.items() if k != "pos"}, {}, "pos"),
        ({**hist, "u": hist["u"][:-1]}, {}, "history['u']"),
        ({**hist, "pos": np.where(True, np.nan, hist["pos"])}, {}, "finite"),
        (hist, {"policy_overlay": np.zeros((t_, n, 3))}, "policy_overlay"),
        (hist, {"flight_id": np.zeros((t_, n + 1))}, "flight_id"),
        (hist, {"overlay_kind": "arrows"}, "overlay_kind"),
        (hist, {"goal": np.zeros((n, 2))}, "goal"),
        (hist, {"labels": ["a"]}, "labels"),
    ]
    for h, kw, text in cases:
        with pytest.raises(ValueError, match=re.escape(text)):
            replay_data(h, sc, **kw)
    with pytest.raises(ValueError, match="history must be a dict"):
        replay_data([1, 2], sc)


def test_cli_replay_writes_mvp_overlay(tmp_path, capsys):
    out = tmp_path / "sub" / "replay.html"
    assert main(["replay", "--policy", "mvp", "--scenario", "head_on_atc", "--seed", "0", "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    html = out.read_text()
    meta = json.loads(html.split('id="nfair-meta">', 1)[1].split("</script>", 1)[0])
    assert meta["overlay"] == {"label": "MVP resolution dv", "kind": "velocity"}
    data = {"meta": meta, "blob": html.split('id="nfair-blob">', 1)[1].split("</script>", 1)[0].strip()}
    ox, oy = decode_array(data, "ox"), decode_array(data, "oy")
    assert np.hypot(ox, oy).max() > 0  # the head-on pair is resolved
    assert main(["replay", "--policy", "nope", "--scenario", "head_on_atc", "--out", str(out)]) == 2


def test_nf_overlay_is_a_unit_direction(tmp_path):
    from training.replay import record_replay

    res = record_replay("nf-aircraft-atc", "head_on_atc", 0, tmp_path / "nf.html")
    assert res["overlay"] == "NF field -grad Phi"
    html = Path(res["path"]).read_text()
    meta = json.loads(html.split('id="nfair-meta">', 1)[1].split("</script>", 1)[0])
    data = {"meta": meta, "blob": html.split('id="nfair-blob">', 1)[1].split("</script>", 1)[0].strip()}
    x = decode_array(data, "x")
    norm = np.hypot(decode_array(data, "ox"), decode_array(data, "oy")) * meta["quant"]["overlay"]
    flying = (x != NOT_FLYING)[:, :-1]  # the last row has no decision
    assert np.allclose(norm[:, :-1][flying], 1.0, atol=1e-3)


# ------------------------------------------------------------------------------- the page in Chromium
CHROMIUM = os.environ.get("NFAIR_CHROMIUM", "/usr/bin/chromium")
CHROMEDRIVER = os.environ.get("NFAIR_CHROMEDRIVER", "/usr/bin/chromedriver")
RED = "#ff3b30"


def _require_browser():
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not os.path.exists(p)]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("selenium (pip install selenium)")
    if missing:
        msg = f"browser tests need {missing} (apt-get install chromium chromium-driver; pip install selenium)"
        if os.environ.get("NFAIR_REQUIRE_BROWSER") == "1":
            pytest.fail(msg + " and NFAIR_REQUIRE_BROWSER=1")
        pytest.skip(msg)


@pytest.fixture(scope="module")
def browser():
    _require_browser()
    os.environ.setdefault("SE_OFFLINE", "true")  # never let Selenium Manager download anything
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="nfair-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--window-size=1400,900", f"--user-data-dir={profile}"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.set_script_timeout(60)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="module")
def page(browser, los_episode, tmp_path_factory):
    hist, sc, _ = los_episode
    path = write_html(hist, sc, tmp_path_factory.mktemp("replay") / "replay.html", title="direct, random_atc")
    browser.get(path.as_uri())
    browser.execute_async_script("var done = arguments[0]; window.nfairReplay.loaded.then(function () { done(); });")
    return browser, json.loads(path.read_text().split('id="nfair-meta">', 1)[1].split("</script>", 1)[0])


def test_page_loads_without_console_errors(page):
    driver, meta = page
    assert driver.execute_script("return window.nfairReplay.error") is None
    assert driver.execute_script("return window.nfairReplay.ready") is True
    logs = driver.get_log("browser")
    assert [e for e in logs if e["level"] in ("SEVERE", "WARNING")] == [], logs
    assert driver.execute_script("return window.nfairReplay.meta.n_frames") == meta["n_frames"]


def test_slider_moves_aircraft_to_the_recorded_positions(page, los_episode):
    driver, meta = page
    hist, _, _ = los_episode
    q = meta["quant"]
    fly = flying_mask(hist["active"])
    for k in (meta["n_frames"] // 3, meta["n_frames"] - 1):  # a sampled frame, and the last one
        driver.execute_script("var s = document.getElementById('slider'); s.value = arguments[0];"
                              "s.dispatchEvent(new Event('input'));", k)
        st = driver.execute_script("return window.nfairReplay.state()")
        row = meta["rows"][k]
        assert st["frame"] == k and st["row"] == row and st["t"] == pytest.approx(hist["t"][row])
        assert sorted(a["slot"] for a in st["aircraft"]) == np.flatnonzero(fly[row]).tolist()
        for a in st["aircraft"]:
            p = hist["pos"][row, a["slot"]]
            assert abs(a["x"] - p[0]) <= 0.5 * q["xy"] + 1e-6 and abs(a["y"] - p[1]) <= 0.5 * q["xy"] + 1e-6
            assert abs(a["z"] - p[2]) <= 0.5 * q["z"] + 1e-6
            assert a["id"] == f"AC{a['slot']}"
    # between two frames the page interpolates: the state lies between the two recorded positions
    t_mid = 0.5 * (meta["times"][10] + meta["times"][11])
    st = driver.execute_script("return window.nfairReplay.state(arguments[0])", t_mid)
    a = st["aircraft"][0]
    p0, p1 = hist["pos"][meta["rows"][10], a["slot"]], hist["pos"][meta["rows"][11], a["slot"]]
    assert a["x"] == pytest.approx(0.5 * (p0[0] + p1[0]), abs=q["xy"])


def test_los_pair_is_drawn_red(page, los_episode):
    driver, meta = page
    hist, sc, _ = los_episode
    ev = los_events(hist["pos"], flying_mask(hist["active"]), sc.sep_h, sc.sep_v)
    rows = np.asarray(meta["rows"])
    r = int(ev[np.isin(ev[:, 0], rows), 0][0])  # a kept row where the metrics see a LoS
    pair = min(_los_truth(hist, sc, r))
    k = int(np.searchsorted(rows, r))
    driver.execute_script("window.nfairReplay.setFrame(arguments[0])", k)
    drawn = driver.execute_script("return window.nfairReplay.lastDraw")
    assert drawn["frame"] == k
    lines = [d for d in drawn["los"] if (d["i"], d["j"]) == pair]
    assert lines and lines[0]["color"] == RED
    mx, my = (lines[0]["x1"] + lines[0]["x2"]) / 2, (lines[0]["y1"] + lines[0]["y2"]) / 2
    rgba = driver.execute_script("return window.nfairReplay.pixel(arguments[0], arguments[1])", mx, my)
    assert rgba[0] > 150 and rgba[0] > 2 * rgba[1] and rgba[0] > 2 * rgba[2], rgba  # red on the canvas
    assert pair in {tuple(p) for p in driver.execute_script("return window.nfairReplay.state().los")}


def test_click_shows_the_aircraft(page):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    driver, _ = page
    driver.execute_script("window.nfairReplay.setFrame(5)")
    st = driver.execute_script("return window.nfairReplay.state()")
    v = driver.execute_script("return window.nfairReplay.view()")
    xy = np.array([[a["x"], a["y"]] for a in st["aircraft"]])
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) + np.eye(len(xy)) * 1e12
    a = st["aircraft"][int(np.argmax(d.min(axis=1)))]  # the most isolated aircraft
    # offsets from the canvas centre (selenium's origin), CSS pixels
    dx, dy = (a["x"] - v["cx"]) * v["scale"], -(a["y"] - v["cy"]) * v["scale"]
    top = driver.find_element(By.ID, "top")
    ActionChains(driver).move_to_element_with_offset(top, round(dx), round(dy)).click().perform()
    info = driver.find_element(By.ID, "info").text
    assert f"AC{a['slot']}" in info and "FL" in info and "goal distance" in info and "NM" in info
    assert f"slot\n{a['slot']}" in info or f"slot {a['slot']}" in info


def test_screenshot(page):
    driver, meta = page
    out = Path(os.environ.get("NFAIR_SCREENSHOT_DIR", REPO / "out"))
    out.mkdir(parents=True, exist_ok=True)
    driver.execute_script("window.nfairReplay.select(null); window.nfairReplay.setFrame(arguments[0])",
                          meta["n_frames"] // 2)
    png = out / "test-replay.png"
    assert driver.save_screenshot(str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_flow_replay_follows_flights(tmp_path):
    """Timed traffic (the flow family): slots reused, each slot shows its flight's id and zone."""
    from training.replay import record_replay

    res = record_replay("mvp", "flow", 0, tmp_path / "flow.html",
                        {"duration": 300, "warmup": 0, "density": 10, "radius": 40 * NM})
    html = Path(res["path"]).read_text()
    meta = json.loads(html.split('id="nfair-meta">', 1)[1].split("</script>", 1)[0])
    data = {"meta": meta, "blob": html.split('id="nfair-blob">', 1)[1].split("</script>", 1)[0].strip()}
    assert meta["has_flight_id"] and meta["per_flight"] and meta["n_flights"] == len(meta["sep_h"])
    f, x = decode_array(data, "flight"), decode_array(data, "x")
    assert np.array_equal(f < 0, x == NOT_FLYING)
    assert f.max() < meta["n_flights"] and np.unique(f[f >= 0]).size >= 2
