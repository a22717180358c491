"""Benchmark of a whole flow step at 500, 2,000 and 10,000 airborne aircraft, against BlueSky's detection.

Traffic: the ``flow`` family at ``--density`` (default 40 aircraft per 10,000 NM^2, the sweep's
highest) with the radius that holds N airborne on average (N = rho pi R^2), one copy, started
in steady state. Per N the script times, in one process, the median over ``--steps`` env steps
(after ``--warm`` steps flown by the same policy), in CPU time of the process (the machine
may be shared; every timed path is single-threaded):

* ``direct``: the simulator step (dynamics, proximity/LoS, rewards, terminations, the flow
  bookkeeping and metrics, spawning, observations) plus ``direct``'s controls;
* ``mvp``: the same step plus :class:`baselines.mvp.MVPPolicy`'s controls (its own
  state-based detection and resolution);
* within the ``mvp`` step: the flow metrics (:meth:`nfair_env.sim.flights.FlightLog.record_pairs`,
  one state-based detection per copy per step), the observations (built by every step though
  the batched evaluator does not read them) and MVP's controls.

BlueSky 1.1.1's own state-based detection alone (``StateBased.detect``, numpy N x N: the
first CD method BlueSky registers, so the one ``CDMETHOD ON`` selects; and ``CStateBased``,
its C++ extension, where built: ``CDMETHOD CSTATEBASED``) is
timed on the same positions and velocities in a subprocess run by the BlueSky interpreter
(``--bluesky-python``, or ``$NFAIR_BLUESKY_PYTHON``; skipped if neither is given and
``bluesky`` is not importable here). BlueSky pins its own numpy, so it usually lives in its own
venv (see ``tests/test_bluesky_sim.py``)::

    python benchmarks/bench_flow.py                                   # nfair only (or BlueSky if importable)
    NFAIR_BLUESKY_PYTHON=/tmp/venv-bluesky/bin/python python benchmarks/bench_flow.py
    python benchmarks/bench_flow.py --sizes 500,2000 --steps 10       # quicker

Prints a table (ms per step) and the time to simulate one day of continental traffic
(24 h at 1 s steps), extrapolated from the measured ms per step at the peak airborne count
(4,000 by default) as an upper bound (every step at the peak) and scaled linearly with the
mean airborne count of a day of ``--day-flights`` flights of ``--day-flight-min`` minutes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # before numpy loads BLAS
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: The clock: this process's CPU time (a shared machine's load does not inflate it; every
#: timed code path is single-threaded: BLAS threads are pinned to 1 above).
_clock = time.process_time

#: BlueSky's detection on saved states, run by the BlueSky interpreter (numpy + bluesky only).
_WORKER = r"""
import json, sys, time, types
import numpy as np
_clock = time.process_time
from bluesky.traffic.asas.statebased import StateBased
try:
    from bluesky.traffic.asas import cstatebased
except ImportError:
    cstatebased = None
NM = 1852.0
R_EARTH = 6371000.0
out = {}
for path in sys.argv[2:]:
    d = np.load(path)
    pos, vel, n = d["pos"], d["vel"], int(d["pos"].shape[0])
    lat0 = 52.0
    lat = lat0 + np.degrees(pos[:, 1] / R_EARTH)
    lon = 4.0 + np.degrees(pos[:, 0] / (R_EARTH * np.cos(np.radians(lat0))))
    ac = types.SimpleNamespace(lat=lat, lon=lon, trk=np.degrees(np.arctan2(vel[:, 0], vel[:, 1])) % 360.0,
                               gs=np.hypot(vel[:, 0], vel[:, 1]), alt=pos[:, 2].copy(), vs=vel[:, 2].copy(),
                               ntraf=n, id=[f"AC{i}" for i in range(n)])
    rpz = np.full(n, float(d["sep_h"])); hpz = np.full(n, float(d["sep_v"])); look = np.full(n, float(d["lookahead"]))
    row = {}
    reps = int(sys.argv[1])
    for name, fn in (("statebased", lambda: StateBased.detect(None, ac, ac, rpz, hpz, look)),
                     ("cstatebased", (lambda: cstatebased.detect(ac, ac, rpz, hpz, look)) if cstatebased else None)):
        if fn is None or (name == "statebased" and n > int(d["max_numpy_n"])):
            row[name] = None
            continue
        r = fn()
        ts = []
        for _ in range(max(1, reps if n <= 2000 else 2)):
            t0 = _clock(); r = fn(); ts.append(_clock() - t0)
        row[name] = 1e3 * float(np.median(ts))
        row[name + "_pairs"] = len(r[0]) // 2
    out[path.rsplit("state_", 1)[1].split(".")[0]] = row
print(json.dumps(out))
"""


def _radius_for(n: float, density: float) -> float:
    """Radius (m) of the disc that holds n aircraft on average at ``density`` per 10,000 NM^2."""
    from nfair_env.units import NM

    return math.sqrt(n * 10_000 / (density * math.pi)) * NM


class _Timer:
    """Accumulates the wall time of calls to one method (patched onto its class)."""

    def __init__(self, cls, name: str) -> None:
        self.cls, self.name, self.orig, self.total = cls, name, getattr(cls, name), 0.0
        timer = self

        def wrapped(*a, **k):
            t0 = _clock()
            try:
                return timer.orig(*a, **k)
            finally:
                timer.total += _clock() - t0

        setattr(cls, name, wrapped)

    def restore(self) -> None:
        setattr(self.cls, self.name, self.orig)


def time_nfair(n: int, density: float, policy_name: str, steps: int, warm: int, seed: int = 30_000) -> dict:
    """Median ms per env step of ``policy_name`` on flow traffic holding ~n airborne (one copy)."""
    from baselines.registry import make_reference_policy
    from nfair_env.config import EnvConfig
    from nfair_env.dynamics import flying_actions
    from nfair_env.sim import Simulator
    from nfair_env.sim.flights import FlightLog

    opts = {"density": density, "radius": _radius_for(n, density), "duration": float(warm + steps + 10),
            "warmup": 0.0}
    sim = Simulator("flow", 1, EnvConfig(), opts, autoreset_mode="disabled")
    sim.reset(seed=[seed])
    sb = sim.scenarios
    pol = make_reference_policy(policy_name)
    timers = {"metrics": _Timer(FlightLog, "record_pairs"), "observe": _Timer(Simulator, "observe")}
    rows = []
    airborne = []
    try:
        for k in range(warm + steps):
            for t in timers.values():
                t.total = 0.0
            t0 = _clock()
            tr = sim.traffic
            c = pol.controls(tr, sb)
            t1 = _clock()
            sim.step(flying_actions(c, sb.limits, tr.active))
            t2 = _clock()
            if k >= warm:
                rows.append((t2 - t0, t1 - t0, timers["metrics"].total, timers["observe"].total))
                airborne.append(int(sim.traffic.active.sum()))
        tr = sim.traffic
        act = np.flatnonzero(tr.active[0])
        state = {"pos": tr.pos[0, act].copy(), "vel": tr.vel[0, act].copy(), "sep_h": float(sb.sep_h[0, act].max()),
                 "sep_v": float(sb.sep_v[0, act].max()), "lookahead": float(sb.lookahead[0])}
    finally:
        for t in timers.values():
            t.restore()
    r = 1e3 * np.median(np.array(rows), axis=0)
    return {"airborne": int(np.median(airborne)), "step_ms": float(r[0]), "controls_ms": float(r[1]),
            "metrics_ms": float(r[2]), "observe_ms": float(r[3]), "state": state}


def time_bluesky(states: dict[int, dict], python: str | None, reps: int, max_numpy_n: int) -> dict | None:
    """BlueSky's detection on each state (ms), via ``python`` (a BlueSky interpreter), or None."""
    if python is None:
        try:
            import bluesky  # noqa: F401
        except ImportError:
            return None
        python = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for n, st in states.items():
            p = Path(tmp) / f"state_{n}.npz"
            np.savez(p, max_numpy_n=max_numpy_n, **st)
            paths.append(str(p))
        script = Path(tmp) / "bluesky_detect.py"
        script.write_text(_WORKER)
        res = subprocess.run([python, str(script), str(reps), *paths], capture_output=True, text=True, cwd=tmp,
                             timeout=3600, check=False)
    if res.returncode != 0:
        print(f"BlueSky worker failed ({python}):\n{res.stderr[-2000:]}", file=sys.stderr)
        return None
    return json.loads(res.stdout.strip().splitlines()[-1])


def _share(x: float, total: float) -> str:
    return f"{x:.1f} ({100 * x / total:.0f}%)"


def main(argv: list[str] | None = None) -> None:
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="500,2000,10000", help="airborne counts N (default 500,2000,10000)")
    ap.add_argument("--density", type=float, default=40.0, help="aircraft per 10,000 NM^2 (default 40)")
    ap.add_argument("--steps", type=int, default=15, help="timed steps per N and policy (median)")
    ap.add_argument("--warm", type=int, default=3, help="untimed steps first")
    ap.add_argument("--bluesky-python", default=os.environ.get("NFAIR_BLUESKY_PYTHON"),
                    help="a Python with bluesky-simulator 1.1.1 (default $NFAIR_BLUESKY_PYTHON, else this one)")
    ap.add_argument("--bluesky-reps", type=int, default=5, help="BlueSky repeats per N (2 above N = 2000)")
    ap.add_argument("--max-numpy-n", type=int, default=4000,
                    help="largest N for BlueSky's numpy StateBased (its ~20 N x N float64 matrices: 16 GB at 10,000)")
    ap.add_argument("--day-peak", type=int, default=4000, help="peak airborne count of the day extrapolated")
    ap.add_argument("--day-flights", type=int, default=30_000, help="flights in the day")
    ap.add_argument("--day-flight-min", type=float, default=90.0, help="mean flight time of the day's flights (min)")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]

    rows, states = {}, {}
    for n in sizes:
        d = time_nfair(n, args.density, "direct", args.steps, args.warm)
        m = time_nfair(n, args.density, "mvp", args.steps, args.warm)
        rows[n] = {"direct": d, "mvp": m}
        states[n] = m["state"]
        print(f"  N ~ {n}: direct {d['step_ms']:.1f} ms, mvp {m['step_ms']:.1f} ms ({m['airborne']} airborne)",
              file=sys.stderr, flush=True)
    bs = time_bluesky(states, args.bluesky_python, args.bluesky_reps, args.max_numpy_n)

    def f(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.1f}"

    print(f"\nflow step, one copy, density {args.density:g} per 10,000 NM^2 (median of {args.steps} steps, ms)\n")
    print("| airborne | sim + direct | sim + MVP | of which MVP controls | flow metrics | observations | "
          "BlueSky StateBased | BlueSky CStateBased | MVP step / StateBased | MVP step / CStateBased |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n in sizes:
        d, m = rows[n]["direct"], rows[n]["mvp"]
        b = (bs or {}).get(str(n), {})
        sb_, cb = b.get("statebased"), b.get("cstatebased")
        r1 = "n/a" if not sb_ else f"{m['step_ms'] / sb_:.3f}"
        r2 = "n/a" if not cb else f"{m['step_ms'] / cb:.3f}"
        tot = m["step_ms"]
        print(f"| {m['airborne']} | {d['step_ms']:.1f} | {tot:.1f} | {_share(m['controls_ms'], tot)} | "
              f"{_share(m['metrics_ms'], tot)} | {_share(m['observe_ms'], tot)} | {f(sb_)} | {f(cb)} | {r1} | {r2} |")
    if bs is None:
        print("\nBlueSky: not measured (give --bluesky-python or set NFAIR_BLUESKY_PYTHON)")

    # one day: 86,400 steps of 1 s; the step time interpolated linearly in the airborne count
    ns = np.array([rows[n]["mvp"]["airborne"] for n in sizes], float)
    ms = np.array([rows[n]["mvp"]["step_ms"] for n in sizes], float)
    order = np.argsort(ns)
    i, j = order[-2], order[-1]

    def per(x: float) -> float:
        """ms per step at x airborne: linear interpolation, and beyond the table the line through its two largest."""
        if x > ns[j]:
            return float(ms[j] + (ms[j] - ms[i]) / (ns[j] - ns[i]) * (x - ns[j]))
        return float(np.interp(x, ns[order], ms[order]))

    mean_air = args.day_flights * args.day_flight_min * 60.0 / 86_400.0
    peak_h = 86_400 * per(args.day_peak) / 3.6e6
    mean_h = 86_400 * per(mean_air) / 3.6e6
    print(f"\none day of continental traffic with MVP (86,400 steps of 1 s, one copy): "
          f"{peak_h:.2f} h if every step held the peak {args.day_peak} airborne; "
          f"{mean_h:.2f} h at the day's mean {mean_air:.0f} airborne ({args.day_flights} flights x "
          f"{args.day_flight_min:g} min); step times interpolated linearly in N from this table")


if __name__ == "__main__":
    main()
