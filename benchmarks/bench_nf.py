"""Time the NF controller per call (all aircraft, including the phi_nh-dot stencil).

Random traffic in the normalised frame with a handful of neighbours each (about 4-5 within
d_s), N = 5, 100, 1000. Prints a table: mean neighbours per aircraft, the potential alone,
the control law core :func:`baselines.nf.nf_controls`, and the full policy step
:meth:`baselines.nf.NFPolicy.controls` (frame conversion, limits), in ms per call,
against the targets (0.3 ms at N = 5, 20 ms at N = 1000, for the core). A second table
times the batched ``NFPolicy.controls(traffic, scenarios) -> (B, N, 3)`` (and DirectPolicy's)
on B copies of random_atc at N = 5 (target: 10 ms per call at B = 1024).

Usage: ``python benchmarks/bench_nf.py [--quick] [--seed S] [--sizes 5 100 1000] [--batches 1 64 1024]
[--clock wall|cpu]``
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from baselines.nf import NFOptions, NFParams, NFPolicy, nf_controls  # noqa: E402
from baselines.nf.potential import neighbour_pairs, potential  # noqa: E402
from nfair_env.scenarios.base import AircraftLimits, Scenario, Workspace  # noqa: E402
from nfair_env.sim.state import ScenarioBatch, Traffic  # noqa: E402

TARGETS_MS = {5: 0.3, 1000: 20.0}
#: NF controls for a whole batch (issue 7): B = 1024 copies x N = 5 in <= 10 ms per call.
BATCH_TARGET_MS = {(1024, 5): 10.0}


def random_traffic(n: int, rng: np.random.Generator, neighbours: float = 4.5) -> dict:
    """Random positions in a ball with about ``neighbours`` aircraft within d_s of each.

    Returns a dict with pos, goals, heading, goal_heading (frame units), d_s and radius.
    """
    k = min(neighbours, 0.85 * (n - 1))

    def expected(rad: float, d: float) -> float:
        # (n - 1) P(|X - Y| < d) for X, Y uniform in a ball of radius rad
        x = min(d / rad, 2.0)
        return (n - 1) * (x**3 - 9.0 / 16.0 * x**4 + x**6 / 32.0)

    ds = 0.3
    lo, hi = ds / 2.0, 50.0
    for _ in range(60):  # bisection for the cluster radius
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if expected(mid, ds) > k else (lo, mid)
    rc = hi
    if rc > 0.9:
        rc = 0.9
        lo, hi = 1e-3, 1.8
        for _ in range(60):  # bisection for d_s at the largest cluster
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if expected(rc, mid) > k else (mid, hi)
        ds = hi
    r = min(0.025, ds / 6.0)

    def ball(m: int, rad: float) -> np.ndarray:
        v = rng.normal(size=(m, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        return v * (rad * rng.uniform(size=(m, 1)) ** (1.0 / 3.0))

    pos = ball(n, rc)
    for _ in range(50):  # bounded: resample aircraft that touch another
        pr = neighbour_pairs(pos, 2.2 * r)
        if pr.shape[0] == 0:
            break
        bad = np.unique(pr[:, 0])
        pos[bad] = ball(bad.size, rc)
    goals = ball(n, 0.8)
    for _ in range(50):  # bounded: resample goals that touch another (a valid scenario needs them apart)
        pr = neighbour_pairs(goals, 2.2 * r)
        if pr.shape[0] == 0:
            break
        bad = np.unique(pr[:, 0])
        goals[bad] = ball(bad.size, 0.8)
    return dict(
        pos=pos, goals=goals, heading=rng.uniform(-math.pi, math.pi, n),
        goal_heading=rng.uniform(-math.pi, math.pi, n), ds=ds, radius=r,
    )


#: The clock of :func:`_time`: wall time (``time.perf_counter``) or, with ``--clock cpu``, this
#: process's CPU time (``time.process_time``: less sensitive to other processes on a shared machine).
CLOCK = time.perf_counter


def _time(fn, reps: int) -> float:
    fn()
    best = math.inf
    for _ in range(3):
        t0 = CLOCK()
        for _ in range(reps):
            fn()
        best = min(best, (CLOCK() - t0) / reps)
    return best * 1e3


def bench(n: int, rng: np.random.Generator, quick: bool) -> dict:
    tr = random_traffic(n, rng)
    params = NFParams(sensing_radius=tr["ds"])
    opt = NFOptions()
    ud = 5e-4
    vel = np.stack([ud * np.cos(tr["heading"]), ud * np.sin(tr["heading"]), np.zeros(n)], axis=1)
    reps = max(3, int((20 if quick else 200) * min(1.0, 100.0 / n) ** 0.5 * (10 if n <= 10 else 1)))
    nb = neighbour_pairs(tr["pos"], tr["ds"]).shape[0] / n
    t_pot = _time(lambda: potential(tr["pos"], tr["goals"], tr["goal_heading"], tr["radius"], params), reps)
    t_core = _time(
        lambda: nf_controls(tr["pos"], tr["heading"], vel, tr["goals"], tr["goal_heading"], tr["radius"], ud,
                            math.radians(15), math.radians(-20), params, opt),
        reps,
    )
    # the policy step on an equivalent scenario (identity frame)
    lim = AircraftLimits.broadcast(n, u_min=-4 * ud, u_max=4 * ud, u_desired=ud, omega_max=0.05,
                                   climb_limit=math.radians(15), descent_limit=math.radians(-20), radius=tr["radius"])
    sc = Scenario(
        name="bench", start_pos=tr["pos"], start_heading=tr["heading"], goal_pos=tr["goals"],
        goal_heading=tr["goal_heading"], limits=lim, sep_h=2 * tr["radius"], sep_v=2 * tr["radius"], lookahead=100.0,
        workspace=Workspace("sphere", (0, 0, 0), 1.0), dt=1.0, max_steps=10, target_radius=0.01,
        arrival_radius=0.01, arrival_heading_tol=0.2, sensing_radius=tr["ds"], units="normalised",
    )
    traffic = Traffic(  # one env: a batch of one
        pos=tr["pos"][None], heading=tr["heading"][None], u=np.full((1, n), ud), w=np.zeros((1, n)),
        omega=np.zeros((1, n)), active=np.ones((1, n), bool), goal=tr["goals"][None],
        goal_heading=tr["goal_heading"][None], time=np.zeros(1), steps=np.zeros(1, np.int64),
        age=np.ones((1, n), np.int64),
    )
    sb = ScenarioBatch.from_scenarios([sc])
    pol = NFPolicy()
    pol.controls(traffic, sb)  # binds the batch (the frame) once
    t_pol = _time(lambda: pol.controls(traffic, sb), reps)
    return dict(n=n, neighbours=nb, pot=t_pot, core=t_core, policy=t_pol, target=TARGETS_MS.get(n))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 100, 1000])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024], help="B of the batched table (N = 5)")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="time per call by wall time or by this process's CPU time (shared machines)")
    args = ap.parse_args(argv)
    global CLOCK
    CLOCK = time.perf_counter if args.clock == "wall" else time.process_time
    rng = np.random.default_rng(args.seed)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# numpy {np.__version__}, {os.cpu_count()} CPUs, load average {load:.2f}; best of 3 runs; {args.clock} clock")
    print(f"{'N':>6} {'nbrs/ac':>8} {'potential ms':>13} {'nf_controls ms':>15} {'policy ms':>10} "
          f"{'target ms':>10} {'ok':>4}")
    for n in args.sizes:
        r = bench(n, rng, args.quick)
        tgt = r["target"]
        ok = "" if tgt is None else ("yes" if r["core"] <= tgt else "NO")
        print(f"{r['n']:>6} {r['neighbours']:>8.2f} {r['pot']:>13.3f} {r['core']:>15.3f} {r['policy']:>10.3f} "
              f"{'' if tgt is None else f'{tgt:.1f}':>10} {ok:>4}")
    print()
    print(f"{'batched B':>9} {'N':>3} {'NFPolicy ms':>12} {'(no stats)':>11} {'us/aircraft':>12} {'Direct ms':>10} "
          f"{'target ms':>10} {'ok':>4}")
    for b in args.batches:
        r = bench_batched(b, 5, args.quick)
        tgt = BATCH_TARGET_MS.get((b, 5))
        ok = "" if tgt is None else ("yes" if r["nf"] <= tgt else "NO")
        print(f"{b:>9} {5:>3} {r['nf']:>12.3f} {r['nf_norec']:>11.3f} {1e3 * r['nf'] / (5 * b):>12.2f} "
              f"{r['direct']:>10.3f} {'' if tgt is None else f'{tgt:.1f}':>10} {ok:>4}")
    print()
    print(f"{'paper5 episode':<16} {'steps':>6} {'wall s':>8} {'NF ms/step':>11} {'env ms/step':>12}")
    for law in ("faithful", "forward"):
        e = paper5_episode(law)
        print(f"{law:<16} {e['steps']:>6} {e['wall']:>8.2f} {e['nf_ms']:>11.3f} {e['env_ms']:>12.3f}")


def bench_batched(b: int, n: int, quick: bool, scenario: str = "random_atc") -> dict:
    """Per-call ms of the batched ``controls(traffic, scenarios) -> (B, N, 3)`` of NFPolicy
    and DirectPolicy on B copies of ``scenario`` (seeds 0..B-1) at their starts, with about
    one aircraft in ten inactive."""
    from baselines.direct import DirectPolicy
    from nfair_env.scenarios import make_scenario
    from nfair_env.sim.state import ScenarioBatch, Traffic

    scs = [make_scenario(scenario, np.random.default_rng(s), n_aircraft=n) for s in range(b)]
    sb = ScenarioBatch.from_scenarios(scs)
    st = lambda f: np.stack([f(sc) for sc in scs])  # noqa: E731
    rng = np.random.default_rng(1)
    tr = Traffic(
        pos=st(lambda s: s.start_pos), heading=st(lambda s: s.start_heading), u=st(lambda s: s.limits.u_desired),
        w=np.zeros((b, n)), omega=np.zeros((b, n)), active=rng.uniform(size=(b, n)) > 0.1,
        goal=st(lambda s: s.goal_pos), goal_heading=st(lambda s: s.goal_heading), time=np.zeros(b),
        steps=np.zeros(b, np.int64), age=np.ones((b, n), np.int64),
    )
    reps = 5 if quick else 20
    nf = NFPolicy()
    nf.controls(tr, sb)  # binds the batch (per-copy frames) once
    t_nf = _time(lambda: nf.controls(tr, sb), reps)
    t_nf_norec = _time(lambda: nf.controls(tr, sb, record=False), reps)
    direct = DirectPolicy()
    t_d = _time(lambda: direct.controls(tr, sb), reps)
    return dict(b=b, n=n, nf=t_nf, nf_norec=t_nf_norec, direct=t_d)


def paper5_episode(law: str) -> dict:
    """Wall time of one whole paper5 episode with the NF policy (env + policy), and its split."""
    import nfair_env

    env = nfair_env.parallel_env(scenario="paper5")
    pol = NFPolicy(options=NFOptions(law=law))
    env.reset(seed=0)
    pol.reset(env)
    t_nf = t_env = 0.0
    steps = 0
    t0 = time.perf_counter()
    while env.agents and steps < 20000:  # bounded (the env truncates at 10000)
        a = time.perf_counter()
        act = pol.act(env)
        b = time.perf_counter()
        env.step(act)
        t_env += time.perf_counter() - b
        t_nf += b - a
        steps += 1
    wall = time.perf_counter() - t0
    return {"steps": steps, "wall": wall, "nf_ms": 1e3 * t_nf / steps, "env_ms": 1e3 * t_env / steps}


if __name__ == "__main__":
    main()
