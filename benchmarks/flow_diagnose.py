"""Where and how a resolver fails on flows, read off the trajectories (docs/learning_one_level.md).

Usage::

    python benchmarks/flow_diagnose.py mvp --density 80 --seeds 30000,30001
    python benchmarks/flow_diagnose.py models/learned_flow1l/mvp_params_d100_s2/best_model.zip --density 80

Flies ``POLICY`` (a reference name or a saved model) on the one-level flow of the MVP-failure
study (FL300, 20% speed spread, 60 NM disc, 30 min, 5 min warm-up) on the given held-out seeds,
as one simulator batch, and prints:

* **flights that did not arrive**: those that left the workspace (70 NM) instead of reaching
  their exit point: how far from their exit and from their entry point they left, after how
  long, and how far their heading was from the exit's bearing then;
* **LoS onsets** after the warm-up inside the logging disc: the pair's relative track, closing
  speed, how many other aircraft were within 10 NM of the pair's midpoint (a multi-aircraft
  encounter), how long the pair had been a predicted conflict (state-based, 300 s, the
  horizontal zone: "detected late" when under 30 s), and the pair's distance from the centre;
* for a learned schedule: the share of each choice over the flying aircraft-steps.
"""

from __future__ import annotations

import argparse
import numpy as np

NM = 1852.0
OPTIONS = {"radius": 60 * NM, "duration": 1800.0, "warmup": 300.0, "flight_levels": [300], "speed_spread": 0.2}


class Recorder:
    """``run_batch`` observer: LoS onsets and flights that end away from their exit, per decision."""

    def __init__(self) -> None:
        self.prev_los = self.age = self.was = self.entry_pos = self.entry_t = self.last = None
        self.onsets: list[tuple[float, ...]] = []
        self.left: list[tuple[float, ...]] = []

    def __call__(self, sim, policy) -> None:
        tr, sb = sim.traffic, sim.scenarios
        b_n, n = tr.active.shape
        if self.was is None:
            self.prev_los = np.zeros((b_n, n, n), bool)
            self.age = np.zeros((b_n, n, n))
            self.was = np.zeros((b_n, n), bool)
            self.entry_pos, self.entry_t = np.zeros((b_n, n, 3)), np.zeros((b_n, n))
        act = tr.active
        t = float(tr.time[0])
        # a slot that flew and now is empty or holds a new flight (age 0): its flight ended last step
        gone = self.was & (~act | (np.asarray(tr.age) == 0))
        if self.last is not None:
            pos0, goal, hdg = self.last
            for b, i in np.argwhere(gone):
                off = np.hypot(*(pos0[b, i, :2] - goal[b, i, :2])) / NM
                if np.hypot(*pos0[b, i, :2]) / NM > 0.95 * (OPTIONS["radius"] / NM + 10) and off > 3.0:
                    brg = np.arctan2(goal[b, i, 1] - pos0[b, i, 1], goal[b, i, 0] - pos0[b, i, 0])
                    err = abs((brg - hdg[b, i] + np.pi) % (2 * np.pi) - np.pi)
                    self.left.append(
                        (
                            off,
                            np.hypot(*(pos0[b, i, :2] - self.entry_pos[b, i, :2])) / NM,
                            t - self.entry_t[b, i],
                            np.degrees(err),
                        )
                    )
        new = act & (~self.was | (np.asarray(tr.age) == 0))
        self.entry_pos[new] = tr.pos[new]
        self.entry_t[new] = t
        sep, log_r = 5 * NM, 0.8 * OPTIONS["radius"]
        p = tr.pos[..., :2]
        d = p[:, :, None] - p[:, None]
        vel = tr.vel[..., :2]
        dv = vel[:, :, None] - vel[:, None]
        pair = act[:, :, None] & act[:, None] & ~np.eye(n, dtype=bool)
        tc = np.clip(-(d * dv).sum(-1) / ((dv**2).sum(-1) + 1e-12), 0.0, None)
        dc = np.hypot(d[..., 0] + dv[..., 0] * tc, d[..., 1] + dv[..., 1] * tc)
        self.age = np.where(pair & (dc < sep) & (tc < 300.0), self.age + float(np.max(sb.hold_time)), 0.0)
        los = pair & (np.hypot(d[..., 0], d[..., 1]) < sep * (1 - 1e-9))
        if t >= OPTIONS["warmup"]:
            for b, i, j in np.argwhere(np.triu(los & ~self.prev_los, 1)):
                mid = (p[b, i] + p[b, j]) / 2
                if np.hypot(*mid) > log_r:
                    continue
                rel = abs((tr.heading[b, i] - tr.heading[b, j] + np.pi) % (2 * np.pi) - np.pi)
                crowd = int((np.hypot(*(p[b, act[b]] - mid).T) < 10 * NM).sum()) - 2
                self.onsets.append(
                    (np.degrees(rel), np.hypot(*dv[b, i, j]), crowd, self.age[b, i, j], np.hypot(*mid) / NM)
                )
        self.prev_los = los
        self.was = act.copy()
        self.last = (tr.pos.copy(), tr.goal.copy(), tr.heading.copy())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policy")
    ap.add_argument("--density", type=float, default=80.0)
    ap.add_argument("--seeds", default="30000,30001")
    args = ap.parse_args()
    from training.evaluate import make_policy, policy_env_kwargs, run_batch

    seeds = [int(s) for s in args.seeds.split(",")]
    pol = make_policy(args.policy)
    rec = Recorder()
    eps, _ = run_batch(
        pol,
        "flow",
        seeds,
        {**OPTIONS, "density": args.density},
        {"substeps": 1, **policy_env_kwargs(pol)},
        observer=rec,
    )
    m = [e["metrics"] for e in eps]
    los_h = np.mean([x["los_per_flight_hour"] for x in m])
    arrival = np.mean([x["arrival_share"] for x in m])
    print(f"{args.policy} at density {args.density:g}, seeds {seeds}: LoS/h {los_h:.3f}, arrival share {arrival:.3f}")
    if rec.left:
        e = np.array(rec.left)
        print(
            f"  left the workspace away from their exit: {len(e)} flights; from their exit point median "
            f"{np.median(e[:, 0]):.1f} NM (p90 {np.percentile(e[:, 0], 90):.1f}); from their entry point median "
            f"{np.median(e[:, 1]):.1f} NM; after median {np.median(e[:, 2]):.0f} s of flight; heading off the "
            f"exit's bearing median {np.median(e[:, 3]):.0f} deg"
        )
    if rec.onsets:
        r = np.array(rec.onsets)
        bins = [0, 30, 60, 120, 150, 181]
        h = np.histogram(r[:, 0], bins)[0]
        print(f"  LoS onsets inside the logging disc after the warm-up: {len(r)}")
        print("    relative track (deg): " + ", ".join(f"[{a},{b2}) {k}" for a, b2, k in zip(bins, bins[1:], h)))
        print(
            f"    closing speed m/s: median {np.median(r[:, 1]):.0f} (p10 {np.percentile(r[:, 1], 10):.0f}, "
            f"p90 {np.percentile(r[:, 1], 90):.0f})"
        )
        print(
            f"    others within 10 NM of the pair: median {np.median(r[:, 2]):.0f}; share with >= 2: "
            f"{np.mean(r[:, 2] >= 2):.2f}"
        )
        print(
            f"    predicted conflict for: median {np.median(r[:, 3]):.0f} s; share under 30 s (detected late): "
            f"{np.mean(r[:, 3] < 30):.2f}"
        )
        print(f"    distance from the centre: median {np.median(r[:, 4]):.0f} NM")
    counts = getattr(pol, "choice_counts", None)
    ctrl = getattr(pol, "_controller", None)
    counts = counts if counts is not None else getattr(ctrl, "choice_counts", None)
    if counts is not None and np.sum(counts) > 0:
        share = np.asarray(counts) / np.sum(counts)
        print("  choice shares (0 = MVP's default): " + ", ".join(f"{k}: {s:.3f}" for k, s in enumerate(share)))


if __name__ == "__main__":
    main()
