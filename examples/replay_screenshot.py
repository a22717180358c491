"""A PNG of an nfair replay page, taken with Debian's headless Chromium (selenium + chromium-driver).

    apt-get install -y chromium chromium-driver && pip install selenium
    nfair replay --policy mvp --scenario random_atc --n-aircraft 40 --scenario-options '{"density": 60}' \\
        --seed 3 --out out/replay.html
    python examples/replay_screenshot.py out/replay.html docs/images/replay.png --at first-los --zoom 2.2

``--at``: a frame number, ``first-los`` (the first frame with a pair in loss of separation;
the view is centred on it and its first aircraft selected) or ``middle``. Prints the frame,
time, LoS and conflict pairs shown. No browser is downloaded: ``/usr/bin/chromium`` and
``/usr/bin/chromedriver`` are used (``--chromium``, ``--chromedriver`` to change them).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
from pathlib import Path

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync")

_FIRST_LOS = """
var R = window.nfairReplay, F = R.meta.n_frames;
for (var k = 0; k < F; k++) if (R.state(R.meta.times[k]).los.length) break;
if (k === F) return null;
R.setFrame(k);
var s = R.state(), p = s.los[0], a = s.aircraft.find(function (q) { return q.slot === p[0]; });
R.setView(a.x, a.y, R.view().scale * arguments[0]);
R.select(p[0]);
return k;
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("html")
    ap.add_argument("png")
    ap.add_argument("--at", default="first-los", help="a frame number, first-los or middle")
    ap.add_argument("--zoom", type=float, default=1.0, help="zoom factor on the fitted view (first-los)")
    ap.add_argument("--size", default="1400,900", help="window size, W,H in CSS pixels")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--chromedriver", default="/usr/bin/chromedriver")
    args = ap.parse_args()
    os.environ.setdefault("SE_OFFLINE", "true")  # never let Selenium Manager download anything
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="nfair-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = args.chromium
    for a in (*CHROMIUM_FLAGS, f"--window-size={args.size}", f"--user-data-dir={profile}"):
        opts.add_argument(a)
    driver = webdriver.Chrome(service=Service(args.chromedriver), options=opts)
    try:
        driver.set_script_timeout(120)
        driver.get(Path(args.html).resolve().as_uri())
        driver.execute_async_script("var done = arguments[0]; window.nfairReplay.loaded.then(function () { done(); });")
        err = driver.execute_script("return window.nfairReplay.error")
        if err:
            raise SystemExit(f"the page failed to load: {err}")
        if args.at == "first-los":
            k = driver.execute_script(_FIRST_LOS, args.zoom)
            if k is None:
                print("no LoS in this episode: showing the middle frame")
                driver.execute_script("window.nfairReplay.setFrame(Math.floor(window.nfairReplay.meta.n_frames / 2))")
        elif args.at == "middle":
            driver.execute_script("window.nfairReplay.setFrame(Math.floor(window.nfairReplay.meta.n_frames / 2))")
        else:
            driver.execute_script("window.nfairReplay.setFrame(arguments[0])", int(args.at))
        st = driver.execute_script("var s = window.nfairReplay.state(); return {frame: s.frame, t: s.t, los: s.los, "
                                   "conflicts: s.conflicts, aircraft: s.aircraft.length};")
        Path(args.png).parent.mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(args.png)
        print(json.dumps(st))
        print(f"wrote {args.png}")
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    main()
