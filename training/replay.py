"""``nfair replay``: fly one seeded episode with a policy and write it as an HTML replay.

The policy and its env settings come from :func:`training.evaluate.make_policy` and
:func:`training.evaluate.policy_env_kwargs`; the episode is the one ``nfair evaluate`` scores
(:func:`training.evaluate.run_batch` with B = 1 for batched policies,
:func:`training.evaluate.run_episode` for the others), with the history recorded. The page is
:func:`nfair_env.replay.write_html`.

Overlays (:func:`policy_overlay`), read after each decision:

* MVP (:class:`baselines.mvp.MVPPolicy`): its resolution velocity change ``last_dv``
  (horizontal part, "velocity" kind);
* NF (:class:`baselines.nf.NFPolicy`): the direction of ``-grad Phi`` of its last call
  (horizontal part, "direction" kind; the NF frame scales x and y alike, so the direction
  is the scenario's);
* other policies: none. A policy can offer one by defining ``replay_overlay(env) -> (N, 2)``
  (and optionally ``replay_overlay_label`` / ``replay_overlay_kind`` attributes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def policy_overlay(policy: Any, env: Any, active: np.ndarray) -> tuple[np.ndarray, str, str] | None:
    """The policy's per-aircraft overlay after its last decision: ((N, 2), label, kind) or None.

    Args:
        policy: the policy that just acted (``act`` on the env, or ``controls`` on a B = 1 batch).
        env: the PettingZoo env or the :class:`~nfair_env.sim.Simulator` it acted on.
        active: (N,) bool, the slots that were flying when the policy acted.
    """
    n = active.shape[0]
    hook = getattr(policy, "replay_overlay", None)
    if callable(hook):
        v = np.asarray(hook(env), dtype=float)
        if v.shape != (n, 2):
            raise ValueError(f"replay_overlay must return shape ({n}, 2), got {v.shape}")
        return (v, str(getattr(policy, "replay_overlay_label", "overlay")),
                str(getattr(policy, "replay_overlay_kind", "velocity")))
    dv = getattr(policy, "last_dv", None)
    if isinstance(dv, np.ndarray) and dv.shape == (1, n, 3):
        return dv[0, :, :2] * active[:, None], "MVP resolution dv", "velocity"
    grad = getattr(getattr(policy, "last", None), "grad", None)
    if isinstance(grad, np.ndarray):
        if grad.shape != (1, n, 3):  # every slot of the one copy
            return None
        g, rows = -grad[0, :, :2], np.arange(n)
        out = np.zeros((n, 2))
        norm = np.hypot(g[:, 0], g[:, 1])
        ok = (norm > 0) & active[rows]
        out[rows[ok]] = g[ok] / norm[ok, None]
        return out, "NF field -grad Phi", "direction"
    return None


class _Recorder:
    """A policy wrapper that keeps the policy's overlay after every decision (for run_episode)."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.name = getattr(policy, "name", type(policy).__name__)
        self.overlays: list[np.ndarray | None] = []
        self.label: str | None = None
        self.kind: str | None = None

    @property
    def stats(self):
        return getattr(self.policy, "stats", None)

    def reset(self, env: Any) -> None:
        self.overlays = []
        self.policy.reset(env)

    def record(self, policy: Any, env: Any, active: np.ndarray) -> None:
        """Keep ``policy``'s overlay of the decision just taken (None if it has none)."""
        ov = policy_overlay(policy, env, active)
        if ov is None:
            self.overlays.append(None)
        else:
            self.overlays.append(ov[0])
            self.label, self.kind = ov[1], ov[2]

    def act(self, env: Any):
        active = np.asarray(env.traffic.active[0], dtype=bool).copy()
        actions = self.policy.act(env)
        self.record(self.policy, env, active)
        return actions


def overlay_rows(decisions: list[np.ndarray | None], n_rows: int, substeps: int, n: int) -> np.ndarray | None:
    """(T, N, 2) overlay per history row: decision s holds over rows s * substeps ... (s + 1) * substeps - 1
    (row s * substeps is the state it was taken in); rows after the last decision hold 0."""
    if not decisions or all(d is None for d in decisions):
        return None
    out = np.zeros((n_rows, n, 2))
    for s, d in enumerate(decisions):  # one per env step
        if d is not None:
            out[s * substeps:min(n_rows, (s + 1) * substeps)] = d
    return out


def record_replay(policy_spec: str, scenario: Any, seed: int, out: str | Path,
                  scenario_options: dict[str, Any] | None = None, env_kwargs: dict[str, Any] | None = None,
                  **html_kwargs: Any) -> dict[str, Any]:
    """Fly one episode of ``policy_spec`` on ``scenario`` (reset with ``seed``) and write the replay.

    The episode is the one ``nfair evaluate`` scores for this seed: batched policies (MVP,
    NF, direct) fly :func:`training.evaluate.run_batch` with B = 1, the others
    :func:`training.evaluate.run_episode` on the PettingZoo env; both record the history.

    Args:
        policy_spec: a :func:`training.evaluate.make_policy` spec ("mvp", "nf", a model.zip...).
        scenario: a registered name or JSON path. seed: the episode seed.
        out: the HTML file to write.
        scenario_options: family options (``n_aircraft``, ...). env_kwargs: EnvConfig fields.
        html_kwargs: further :func:`nfair_env.replay.write_html` options.

    Returns:
        {"path", "metrics" (EpisodeMetrics dict), "rows", "bytes", "overlay" (label or None)}.
    """
    import nfair_env
    from nfair_env.replay import write_html

    from .evaluate import (
        is_batched,
        make_policy,
        policy_env_kwargs,
        run_batch,
        run_episode,
    )

    policy = make_policy(policy_spec)
    kw = {**policy_env_kwargs(policy), **(env_kwargs or {}), "record_history": True}
    rec = _Recorder(policy)
    if is_batched(policy):
        seen: dict[str, Any] = {}

        def observe(sim, pol) -> None:
            seen["sim"] = sim
            rec.record(pol, sim, np.asarray(sim.traffic.active[0], dtype=bool))

        eps, _ = run_batch(policy, scenario, [int(seed)], scenario_options, kw, observer=observe)
        episode, hist = eps[0], seen["sim"].history(0)
        sc, substeps = seen["sim"].scenarios.scenarios[0], seen["sim"].config.substeps
    else:
        env = nfair_env.parallel_env(scenario=scenario, **kw, **(scenario_options or {}))
        episode = run_episode(env, rec, int(seed))
        hist, sc, substeps = env.history, env.scenario, env.config.substeps
    n_rows, n = hist["active"].shape
    ov = overlay_rows(rec.overlays, n_rows, substeps, n)
    opts: dict[str, Any] = {"title": f"{getattr(policy, 'name', policy_spec)} on {sc.name} (seed {seed})"}
    if ov is not None:
        opts.update(policy_overlay=ov, overlay_label=rec.label, overlay_kind=rec.kind)
    opts.update(html_kwargs)
    path = write_html(hist, sc, out, **opts)
    return {"path": str(path), "metrics": episode["metrics"], "rows": n_rows, "bytes": Path(path).stat().st_size,
            "overlay": rec.label if ov is not None else None}
