"""Sanity check of the flow metrics against the kinetic-gas expectation (docs/design/peers.md).

With no resolution, every flight on one level at one speed V, on isotropic random tracks at
density rho, new pair LoS events per flight hour (each pair counted once) are
rho * S * E|V_rel| = rho * S * 4 V / pi. At rho = 10 per 10,000 NM^2, S = 5 NM and V = 447 kt
that is 2.85 per flight hour. The check flies ``direct`` (straight lines, no resolution) on
the ``flow`` family with one flight level and compares the measured rate with the expectation
at the density each run achieved.

    python benchmarks/flow_kinetic_check.py [--density 10] [--seeds 4] [--duration 7200] [--warmup 600]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from nfair_env.scenarios.flow import DENSITY_AREA
from nfair_env.sim import Simulator
from nfair_env.units import KT, NM


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", type=float, default=10.0)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--duration", type=float, default=7200.0)
    ap.add_argument("--warmup", type=float, default=600.0)
    args = ap.parse_args()
    opts = dict(density=args.density, duration=args.duration, warmup=args.warmup, flight_levels=[300])
    t0 = time.perf_counter()
    sim = Simulator("flow", args.seeds, scenario_options=opts, autoreset_mode="disabled")
    sim.reset(seed=list(range(args.first_seed, args.first_seed + args.seeds)))
    zero = np.zeros((sim.num_envs, sim.n_aircraft, 3))
    done = np.zeros(sim.num_envs, bool)
    for _ in range(int(sim.scenarios.max_steps.max()) + 1):
        done |= sim.step(zero).episode_over
        if done.all():
            break
    wall = time.perf_counter() - t0
    v = float(sim.scenarios.limits.u_desired.max())
    s_h = float(sim.scenarios.sep_h.max())
    print(f"flow, one level, direct (no resolution): density {args.density:g} / 10,000 NM^2, S = {s_h / NM:g} NM, "
          f"V = {v / KT:.0f} kt, {args.duration:g} s ({args.warmup:g} s warm-up), {wall:.0f} s wall\n")
    print("| seed | flight hours | achieved density | LoS | LoS / flight hour | expected rho S 4V/pi |")
    print("|---|---|---|---|---|---|")
    los = hours = 0.0
    dens = []
    for b in range(sim.num_envs):
        fl = sim.last_episode_metrics[b].flow
        exp = fl["mean_density"] / DENSITY_AREA * s_h * 4 * v / math.pi * 3600
        print(f"| {args.first_seed + b} | {fl['flight_hours']:.1f} | {fl['mean_density']:.2f} | {fl['los']} | "
              f"{fl['los_per_flight_hour']:.3f} | {exp:.3f} |")
        los += fl["los"]
        hours += fl["flight_hours"]
        dens.append(fl["mean_density"])
    exp = float(np.mean(dens)) / DENSITY_AREA * s_h * 4 * v / math.pi * 3600
    nominal = args.density / DENSITY_AREA * s_h * 4 * v / math.pi * 3600
    print(f"| pooled | {hours:.1f} | {np.mean(dens):.2f} | {int(los)} | {los / hours:.3f} | {exp:.3f} "
          f"(at the nominal density: {nominal:.3f}) |")
    print(f"\nPoisson 95% interval of the pooled count: +/- {1.96 * math.sqrt(los) / hours:.3f} per flight hour")


if __name__ == "__main__":
    main()
