"""Reproduction of the seed paper's section VI on ``paper5``, with a claims table.

``reproduce_paper(out_dir)`` runs ``paper5`` with the paper's parameters under the NF law as
written ("faithful") and under docs/design/nf.md §9.1's forward-flight variant ("forward"), writes
figures like the paper's 5-7 per law, and measures each of the paper's remarks from the
trajectories. ``out_dir/claims.json`` holds the table: one row per (claim, law) with the
claim's text, whether it holds in our run, and the measured evidence.

Arrival is judged with docs/design/nf.md §9's convergence criterion: within 2e-3 of the goal and
heading within 5 deg (stricter than the env's default target sphere c = 0.01).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

LAWS = ("faithful", "forward")
ARRIVAL_RADIUS = 2e-3
ARRIVAL_HEADING_TOL = math.radians(5.0)
#: |u| counts as u_d within this relative tolerance.
SPEED_RTOL = 1e-6
#: minimum duration (time units) of a climb / level / descent segment in the pattern test.
SEGMENT_MIN = 50.0

CLAIMS: dict[str, str] = {
    "arrive": "All aircraft reach their goals with the desired heading and without collision.",
    "speed": (
        "All aircraft keep |u| = u_d, except aircraft 2, which uses a higher speed only while avoiding aircraft 3."
    ),
    "level": "Aircraft fly mostly level (w = 0).",
    "slope0": "Aircraft approach their destinations while their slope tends to 0.",
    "angle": "The climb/descent angle always stays within [-20 deg, 15 deg].",
    "ac1": "Aircraft 1 flies a climb - level - descent pattern.",
    "ac5": "Aircraft 5 descends at a constant vertical speed while its gradient elevation is saturated.",
    "ac4": "Aircraft 4 performs a climbing circle to reach its altitude.",
}


def run_paper5(law: str, max_steps: int = 10000):
    """Run ``paper5`` under the NF ``law``; returns (env, policy) after the episode."""
    import nfair_env

    from .nf import NFOptions, NFPolicy

    env = nfair_env.parallel_env(
        scenario="paper5", record_history=True, max_steps=max_steps,
        arrival_radius=ARRIVAL_RADIUS, arrival_heading_tol=ARRIVAL_HEADING_TOL,
    )
    policy = NFPolicy(options=NFOptions(law=law))
    env.reset(seed=0)
    policy.reset(env)
    for _ in range(max_steps + 1):  # bounded; the env truncates at max_steps
        if not env.agents:
            break
        env.step(policy.act(env))
    return env, policy


def _segments(mask_values: np.ndarray, t: np.ndarray, min_len: float) -> list[tuple[int, float]]:
    """Run-length segments (value, duration) of an int sequence.

    Runs shorter than min_len are dropped and equal neighbours merged.
    """
    if mask_values.size == 0:
        return []
    change = np.flatnonzero(np.diff(mask_values)) + 1
    starts = np.r_[0, change]
    ends = np.r_[change, mask_values.size]
    dt = np.diff(t, prepend=t[0])
    segs = [(int(mask_values[s]), float(dt[s:e].sum())) for s, e in zip(starts, ends)]
    segs = [sg for sg in segs if sg[1] >= min_len]
    merged: list[tuple[int, float]] = []
    for v, d in segs:
        if merged and merged[-1][0] == v:
            merged[-1] = (v, merged[-1][1] + d)
        else:
            merged.append((v, d))
    return merged


def measure_claims(env, policy) -> list[dict[str, Any]]:
    """Evaluate every claim of section VI from the recorded trajectories of one run."""
    h = env.history
    sc = env.scenario
    m = env.episode_metrics()
    t = h["t"]
    pos, u, w, head = h["pos"], h["u"], h["w"], h["heading"]
    fly = h["active"][:-1]  # flying during the substep ending at row r (r >= 1)
    pos1, u1, w1, t1 = pos[1:], u[1:], w[1:], t[1:]
    ud = sc.limits.u_desired
    c = sc.target_radius
    dist = np.linalg.norm(pos1 - sc.goal_pos[None], axis=-1)
    enroute = fly & (dist > c)
    n = sc.n_aircraft
    law = policy.options.law
    rows: list[dict[str, Any]] = []

    def add(cid: str, holds: bool, evidence: dict[str, Any]) -> None:
        rows.append({"claim": cid, "law": law, "text": CLAIMS[cid], "holds": bool(holds), "evidence": evidence})

    # 1. arrival with heading, no collision
    flown = [np.flatnonzero(fly[:, i]) for i in range(n)]  # per aircraft (few)
    final = np.array([f[-1] + 1 if f.size else 0 for f in flown])
    fpos = pos[final, np.arange(n)]
    ferr = np.linalg.norm(fpos - sc.goal_pos, axis=1)
    fhead = np.degrees(np.abs((head[final, np.arange(n)] - sc.goal_heading + np.pi) % (2 * np.pi) - np.pi))
    add("arrive", m.arrival_rate == 1.0 and m.collisions == 0, {
        "arrived": m.arrived, "arrival_time": m.time_to_goal, "final_distance": ferr.round(5).tolist(),
        "final_heading_error_deg": fhead.round(2).tolist(), "collisions": m.collisions,
        "min_normalised_separation": round(m.min_separation, 4),
        "min_gap": _min_gap(pos, h["active"]),
    })

    # 2. |u| = u_d en route except aircraft 2 while avoiding 3
    off = enroute & (np.abs(np.abs(u1) - ud) > SPEED_RTOL * ud)
    fast = enroute & (np.abs(u1) > ud * (1 + SPEED_RTOL))
    rev = enroute & (u1 < 0)
    d23 = np.linalg.norm(pos1[:, 1] - pos1[:, 2], axis=-1)
    ds = sc.sensing_radius
    others_ok = all(off[:, i].sum() == 0 for i in range(n) if i != 1)
    ac2_fast_only_near3 = bool(np.all(d23[fast[:, 1]] < ds)) if fast[:, 1].any() else True
    add("speed", others_ok and fast[:, 1].any() and ac2_fast_only_near3, {
        "enroute_steps_with_abs_u_not_ud": off.sum(0).tolist(),
        "enroute_steps_faster_than_ud": fast.sum(0).tolist(),
        "max_abs_u_over_ud": (np.abs(u1) * fly).max(0).__truediv__(ud).round(3).tolist(),
        "aircraft2_fast_steps_with_3_within_sensing": int(np.sum(fast[:, 1] & (d23 < ds))),
        "enroute_reversing_steps_u_lt_0": rev.sum(0).tolist(),
    })

    # 3. mostly level, slope -> 0 at the end
    level = (np.abs(w1) <= 1e-12) & fly
    lvl_frac = level.sum(0) / np.maximum(fly.sum(0), 1)
    au = np.abs(u1)
    alpha = np.degrees(np.arctan2(w1, au))
    last = []
    for i in range(n):  # per aircraft (5): last 50 flown samples
        idx = np.flatnonzero(fly[:, i])[-50:]
        last.append(float(np.mean(np.abs(alpha[idx, i]))) if idx.size else float("nan"))
    total_level = float(level.sum() / max(fly.sum(), 1))
    add("level", total_level > 0.5, {
        "level_fraction_of_all_flown_time": round(total_level, 3),
        "level_flight_fraction_per_aircraft": lvl_frac.round(3).tolist(),
    })
    add("slope0", max(last) < 1.0, {"mean_abs_slope_last_50_steps_deg": np.round(last, 3).tolist()})

    # 4. angle limits
    moving = fly & (au > 0)
    amax = float(alpha[moving].max()) if moving.any() else 0.0
    amin = float(alpha[moving].min()) if moving.any() else 0.0
    add("angle", amax <= 15.0 + 1e-9 and amin >= -20.0 - 1e-9 and m.limit_violations == 0, {
        "max_angle_deg": round(amax, 4), "min_angle_deg": round(amin, 4), "limit_violations": m.limit_violations,
    })

    # 5. aircraft 1 climb-level-descent
    i = 0
    sel = enroute[:, i]
    sgn = np.sign(np.where(np.abs(w1[sel, i]) <= 1e-12, 0.0, w1[sel, i])).astype(int)
    segs = _segments(sgn, t1[sel], SEGMENT_MIN)
    pattern = [v for v, _ in segs]
    holds = _contains_subsequence(pattern, [1, 0, -1])
    phases = {1: "climb", 0: "level", -1: "descent"}
    add("ac1", holds, {"segments": [{"phase": phases[v], "duration": round(d, 1)} for v, d in segs]})

    # 6. aircraft 5 saturated descent at constant w
    i = 4
    sel = fly[:, i]
    at_limit = np.abs(alpha[:, i] - np.degrees(sc.limits.descent_limit[i])) < 1e-6
    sat = sel & at_limit & (np.abs(np.abs(u1[:, i]) - ud[i]) <= SPEED_RTOL * ud[i])
    run = _longest_run(sat)
    w_sat = w1[sat, i]
    add("ac5", run >= 100 and (w_sat.size == 0 or np.ptp(w_sat) <= 1e-9 * max(1e-300, abs(w_sat).max())), {
        "longest_saturated_constant_speed_descent_steps": int(run),
        "w_during_it": float(w_sat[0]) if w_sat.size else None,
        "expected_w": float(-ud[i] * math.tan(-sc.limits.descent_limit[i])),
    })

    # 7. aircraft 4 climbing circle: net heading change of >= 360 deg within a climbing phase, forward flight
    i = 3
    sel = fly[:, i]
    hd = np.unwrap(head[:, i])[1:]
    climbing = sel & (w1[:, i] > 0)
    turn = _max_net_turn(hd, climbing)
    rev4 = int(np.sum(sel & (u1[:, i] < 0)))
    add("ac4", turn >= 2 * math.pi * 0.95, {
        "max_net_heading_change_while_climbing_deg": round(math.degrees(turn), 1),
        "reversing_steps": rev4,
        "climbing_steps": int(climbing.sum()),
    })
    return rows


def _min_gap(pos: np.ndarray, active: np.ndarray) -> float:
    n = pos.shape[1]
    best = np.inf
    iu, ju = np.triu_indices(n, 1)
    both = active[:, iu] & active[:, ju]
    d = np.linalg.norm(pos[:, iu] - pos[:, ju], axis=-1)
    if both.any():
        best = float(d[both].min())
    return round(best, 4)


def _contains_subsequence(seq: list[int], sub: list[int]) -> bool:
    it = iter(seq)
    return all(any(v == s for v in it) for s in sub)


def _longest_run(mask: np.ndarray) -> int:
    if not mask.any():
        return 0
    m = np.r_[0, mask.astype(int), 0]
    d = np.diff(m)
    return int((np.flatnonzero(d == -1) - np.flatnonzero(d == 1)).max())


def _max_net_turn(heading_unwrapped: np.ndarray, mask: np.ndarray) -> float:
    """Largest |heading(b) - heading(a)| over contiguous runs of ``mask`` (rad)."""
    best = 0.0
    m = np.r_[0, mask.astype(int), 0]
    d = np.diff(m)
    for s, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):  # per climbing run (few)
        seg = heading_unwrapped[s:e]
        if seg.size:
            best = max(best, float(seg.max() - seg.min()))
    return best


def reproduce_paper(out_dir: str | Path, max_steps: int = 10000, laws: tuple[str, ...] = LAWS) -> list[dict[str, Any]]:
    """Run both laws on paper5, write figures and ``claims.json``; returns the claim rows."""
    from nfair_env.render import plot_episode
    from nfair_env.fileio import write_json_atomic

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    runs: dict[str, Any] = {}
    for law in laws:
        env, policy = run_paper5(law, max_steps)
        rows += measure_claims(env, policy)
        figs = plot_episode(env.history, env.scenario, out / f"paper5_{law}", title=f"paper5, {law} NF law")
        m = env.episode_metrics()
        runs[law] = {
            "figures": [str(Path(f).name) for f in figs],
            "sim_time": m.sim_time, "arrival_rate": m.arrival_rate, "collisions": m.collisions,
            "min_separation": m.min_separation, "mean_path_efficiency": m.mean_path_efficiency,
            "policy_stats": policy.stats.as_dict(),
        }
    write_json_atomic(out / "claims.json", {
        "scenario": "paper5 (docs/design/nf.md §8 reconstruction)",
        "arrival_criterion": {"radius": ARRIVAL_RADIUS, "heading_tol_deg": math.degrees(ARRIVAL_HEADING_TOL)},
        "runs": runs,
        "claims": rows,
    })
    return rows


def format_claims(rows: list[dict[str, Any]]) -> str:
    """Markdown claims table: one row per claim, one column per law."""
    laws = list(dict.fromkeys(r["law"] for r in rows))
    head = "| claim | " + " | ".join(laws) + " |\n|---|" + "---|" * len(laws)
    lines = [head]
    for cid, text in CLAIMS.items():
        cells = []
        for law in laws:
            r = next((r for r in rows if r["claim"] == cid and r["law"] == law), None)
            cells.append("n/a" if r is None else ("holds" if r["holds"] else "does not hold"))
        lines.append(f"| {text} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
