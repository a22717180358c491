"""Benchmark of the HTML replay (:mod:`nfair_env.replay`) at scale: file size, build time, frame rate.

Traffic (synthetic continuous flows, slots reused): ``--slots`` slots (default 500) over
``--seconds`` s (default 7200, 2 h) recorded every second; each slot flies successive
flights (-1 between them for 0-300 s), each a straight line across a 200 NM circle at
420-480 kt, level at FL300-FL380 (half of them climbing or descending at 1000 fpm for their first
10 min), 5 NM /
1000 ft zones, lookahead 300 s. The flight ids go in as ``flight_id`` and the goals as a
(T, N, 3) array.

Prints: rows x slots, frames kept and the stride, the time to build the data (LoS at every
row, conflicts at every kept frame, encoding) and the file size. With Debian's Chromium and
ChromeDriver and selenium installed it also loads the page headless (``--disable-gpu``:
software canvas) and prints the load time (navigation to decoded data), the ms per draw over
100 draws spread over the episode (``nfairReplay.benchmark``, after 30 warm-up draws) and the
frame rate of playing it (``nfairReplay.measureFps``, 5 s; requestAnimationFrame caps it at
the display rate, 60 Hz). Timings vary with the machine's load: the load average is printed.

Usage::

    python benchmarks/bench_replay.py                  # 500 slots x 7200 s
    python benchmarks/bench_replay.py --slots 100 --seconds 1800 --no-browser
    python benchmarks/bench_replay.py --html replay.html   # time an nfair replay page
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

NM, FT, KT, FPM = 1852.0, 0.3048, 1852.0 / 3600.0, 0.3048 / 60.0
_LEVEL_OFF_S = 600.0


def synthetic_flows(n_slots: int, seconds: int, seed: int = 0) -> tuple[dict, np.ndarray, np.ndarray]:
    """(history, flight_id (T, N), goal (T, N, 3)) of continuous straight-line flows (see the module docstring)."""
    rng = np.random.default_rng(seed)
    t_ = seconds + 1
    t = np.arange(t_, dtype=float)
    fid = np.full((t_, n_slots), -1, np.int64)
    start = np.zeros((t_, n_slots), np.int64)  # row at which the slot's current flight started
    p0 = np.zeros((t_, n_slots, 3))
    vel = np.zeros((t_, n_slots, 3))
    goal = np.zeros((t_, n_slots, 3))
    cursor = -rng.integers(0, 2400, n_slots)  # flows already running at t = 0
    next_id = 0
    r = 100 * NM
    for _ in range(40):  # flights per slot, bounded (each lasts >= 1200 s)
        live = cursor < t_
        if not live.any():
            break
        m = int(live.sum())
        a_in = rng.uniform(-np.pi, np.pi, m)
        a_out = a_in + np.pi + rng.uniform(-1.0, 1.0, m)
        s = np.stack([r * np.cos(a_in), r * np.sin(a_in)], -1)
        g = np.stack([r * np.cos(a_out), r * np.sin(a_out)], -1)
        speed = rng.uniform(420, 480, m) * KT
        dist = np.hypot(*(g - s).T)
        dur = (dist / speed).astype(np.int64)
        fl = rng.integers(30, 39, m) * 1000 * FT
        vs = rng.choice([0.0, 0.0, 1000 * FPM, -1000 * FPM], m)
        v = np.stack([(g - s)[:, 0] / dist * speed, (g - s)[:, 1] / dist * speed, vs], -1)
        slots = np.flatnonzero(live)
        for k, sl in enumerate(slots.tolist()):  # one flight per live slot (setup only)
            a, b = int(cursor[sl]), int(cursor[sl]) + int(dur[k])
            lo, hi = max(a, 0), min(b, t_)
            if hi > lo:
                fid[lo:hi, sl] = next_id
                start[lo:hi, sl] = a
                p0[lo:hi, sl] = [s[k, 0], s[k, 1], fl[k]]
                vel[lo:hi, sl] = v[k]
                goal[lo:hi, sl] = [g[k, 0], g[k, 1], fl[k]]
            next_id += 1
        cursor[slots] += dur + rng.integers(0, 300, m)
    el = (t[:, None] - start)[..., None]
    climb = np.minimum(el, _LEVEL_OFF_S)  # climbers and descenders level off after 10 min
    pos = p0 + vel * np.concatenate([el, el, climb], axis=-1)
    vel[..., 2] *= el[..., 0] < _LEVEL_OFF_S
    active = fid >= 0
    pos[~active] = 0.0
    hist = {"t": t, "pos": pos, "heading": np.arctan2(vel[..., 1], vel[..., 0]), "u": np.hypot(vel[..., 0], vel[..., 1]),
            "w": vel[..., 2], "omega": np.zeros((t_, n_slots)), "active": active}
    return hist, fid, goal


def _scenario(n: int) -> SimpleNamespace:
    ws = SimpleNamespace(shape="cylinder", center=(0.0, 0.0, 0.0), radius=110 * NM, z_min=0.0, z_max=15000.0)
    return SimpleNamespace(name=f"synthetic flows ({n} slots)", sep_h=np.full(n, 5 * NM), sep_v=np.full(n, 1000 * FT),
                           lookahead=300.0, workspace=ws, units="si", goal_pos=np.zeros((n, 3)), aircraft_type=None)


def _browser(path: Path, extra: tuple[str, ...] = ()) -> dict | None:
    chrome, driver = "/usr/bin/chromium", "/usr/bin/chromedriver"
    if not (os.path.exists(chrome) and os.path.exists(driver)):
        return None
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        return None
    os.environ.setdefault("SE_OFFLINE", "true")
    o = webdriver.ChromeOptions()
    o.binary_location = chrome
    profile = tempfile.mkdtemp(prefix="nfair-chromium-")
    for a in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              "--window-size=1400,900", f"--user-data-dir={profile}", *extra):
        o.add_argument(a)
    d = webdriver.Chrome(service=Service(driver), options=o)
    try:
        d.set_script_timeout(120)
        t0 = time.perf_counter()
        d.get(path.resolve().as_uri())
        d.execute_async_script("var done = arguments[0]; window.nfairReplay.loaded.then(function () { done(); });")
        load = time.perf_counter() - t0
        err = d.execute_script("return window.nfairReplay.error")
        if err:
            raise RuntimeError(err)
        d.execute_script("window.nfairReplay.benchmark(30)")  # warm-up (JIT)
        ms = d.execute_script("return window.nfairReplay.benchmark(100)")
        fps = d.execute_async_script("var done = arguments[0]; window.nfairReplay.measureFps(5).then(done);")
        shot = path.with_suffix(".png" if not extra else ".sw.png")
        d.execute_script("window.nfairReplay.setFrame(Math.floor(window.nfairReplay.meta.n_frames / 2))")
        d.save_screenshot(str(shot))
        return {"load_s": load, "ms_per_draw": ms, "fps": fps, "screenshot": str(shot)}
    finally:
        d.quit()
        shutil.rmtree(profile, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--slots", type=int, default=500)
    ap.add_argument("--seconds", type=int, default=7200)
    ap.add_argument("--frame-budget", type=int, default=None)
    ap.add_argument("--out", default="out/bench_replay.html")
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--html", default=None, help="time this existing replay page instead (no synthetic traffic)")
    args = ap.parse_args()
    if args.html:
        _print_browser(Path(args.html))
        return
    from nfair_env.fileio import write_text_atomic
    from nfair_env.replay import DEFAULT_FRAME_BUDGET, build_html, replay_data

    t0 = time.perf_counter()
    hist, fid, goal = synthetic_flows(args.slots, args.seconds)
    gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    data = replay_data(hist, _scenario(args.slots), flight_id=fid, goal=goal,
                       frame_budget=args.frame_budget or DEFAULT_FRAME_BUDGET)
    build = time.perf_counter() - t0
    path = write_text_atomic(args.out, build_html(data))
    m = data["meta"]
    flying = hist["active"].sum(axis=1)
    print("| rows x slots | airborne (mean / max) | flights | frames kept (stride) | LoS pair-rows | build s | file MB |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {m['n_rows']} x {m['n_slots']} | {flying.mean():.0f} / {flying.max()} | {m['n_flights']} | "
          f"{m['n_frames']} ({m['stride']}) | {m['stats']['los_pair_rows']} | {build:.1f} | "
          f"{path.stat().st_size / 1e6:.2f} |")
    print(f"(synthetic traffic generated in {gen:.1f} s; wrote {path}; load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} CPUs)")
    if not args.no_browser:
        _print_browser(path)


def _print_browser(path: Path) -> None:
    rows = []
    for extra in ((), ("--disable-accelerated-2d-canvas",)):  # the test flags; and a plain software canvas
        b = _browser(path, extra)
        if b is None:
            print("no /usr/bin/chromium + /usr/bin/chromedriver + selenium: browser timings skipped")
            return
        rows.append((extra, b))
    print("\n| Chromium flags | page load s | ms per draw (median / mean / min) | frame rate playing (fps) |")
    print("|---|---|---|---|")
    for extra, b in rows:
        ms = b["ms_per_draw"]
        print(f"| --headless --disable-gpu {' '.join(extra)} | {b['load_s']:.2f} | {ms['median']:.1f} / "
              f"{ms['mean']:.1f} / {ms['min']:.1f} | {b['fps']:.1f} |")
    print(f"({path}; 1400x900; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; "
          f"screenshot {rows[0][1]['screenshot']})")


if __name__ == "__main__":
    main()
