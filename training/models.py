"""Saving and loading trained SB3 models, and wrapping them as :class:`baselines.base.Policy`.

A saved model is an SB3 zip plus a JSON sidecar with the same stem (``DIR/model.zip`` +
``DIR/model.json``, ``DIR/checkpoints/step_<n>.zip`` + ``step_<n>.json``). The sidecar holds
what is needed to rebuild the policy: ``algo`` ("ppo"/"sac"), ``residual``, ``scale``,
``obs_includes_nf_action``, ``safety_sep``, ``safety_case2``, ``reference`` (the reference policy spec),
``scenario``, ``env_kwargs``, ``num_timesteps`` and the training settings. Both files are
written atomically (temporary file, then ``os.replace``).

>>> from training.models import load_policy
>>> policy = load_policy("runs/ppo")          # a run directory, or a .zip path
>>> env = nfair_env.parallel_env(policy.meta["scenario"], **policy.meta["env_kwargs"])
>>> obs, _ = env.reset(seed=0); policy.reset(env)
>>> while env.agents: env.step(policy.act(env))
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from nfair_env.fileio import atomic_path, json_default, write_text_atomic

from .residual import compose_actions, make_reference_policy, override_mask, reference_actions

SIDECAR_FORMAT = 1
ALGOS = ("ppo", "sac")


def algo_class(algo: str):
    """The SB3 class of ``algo`` ("ppo" or "sac")."""
    from stable_baselines3 import PPO, SAC

    try:
        return {"ppo": PPO, "sac": SAC}[algo.lower()]
    except KeyError:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}") from None


def sidecar_path(zip_path: str | os.PathLike) -> Path:
    """The JSON sidecar of a model zip (same folder, same stem, ``.json``)."""
    p = Path(zip_path)
    return p.with_suffix(".json")


def save_model(model: Any, zip_path: str | os.PathLike, meta: dict[str, Any]) -> Path:
    """Save ``model`` to ``zip_path`` and its sidecar, both atomically.

    ``meta["num_timesteps"]`` is set from the model. Returns the zip path.
    """
    zip_path = Path(zip_path)
    if zip_path.suffix != ".zip":
        zip_path = zip_path.with_name(zip_path.name + ".zip")
    with atomic_path(zip_path, suffix=".tmp.zip") as tmp:
        model.save(str(tmp))
    meta = {**meta, "format": SIDECAR_FORMAT, "num_timesteps": int(model.num_timesteps)}
    write_text_atomic(sidecar_path(zip_path), json.dumps(meta, indent=2, sort_keys=True, default=json_default))
    return zip_path


def read_sidecar(zip_path: str | os.PathLike) -> dict[str, Any]:
    """The sidecar dict of a model zip (raises FileNotFoundError naming the file)."""
    p = sidecar_path(zip_path)
    if not p.is_file():
        raise FileNotFoundError(f"no sidecar {p} next to {zip_path} (models must be saved by training.train)")
    with open(p) as f:
        return json.load(f)


def resolve_model_path(path: str | os.PathLike) -> Path:
    """A run directory (-> ``DIR/model.zip``), a ``.zip`` path, or a path without ``.zip``."""
    p = Path(path)
    if p.is_dir():
        p = p / "model.zip"
    elif p.suffix != ".zip" and not p.exists():
        p = p.with_name(p.name + ".zip")
    if not p.is_file():
        raise FileNotFoundError(f"no saved model at {path} (looked for {p})")
    return p


def scenario_from_meta(meta: dict[str, Any]):
    """The scenario spec stored in a sidecar: a name/path string, or a rebuilt Scenario."""
    if "scenario_dict" in meta and meta["scenario_dict"] is not None:
        from nfair_env.scenarios import scenario_from_dict

        return scenario_from_dict(meta["scenario_dict"])
    return meta["scenario"]


def make_env_from_meta(meta: dict[str, Any], **overrides: Any):
    """A fresh ``nfair_env.parallel_env`` with the scenario and env kwargs a model was trained on."""
    import nfair_env

    return nfair_env.parallel_env(scenario_from_meta(meta), **{**meta.get("env_kwargs", {}), **overrides})


class LearnedPolicy:
    """An SB3 model as a :class:`baselines.base.Policy` (deterministic actions).

    ``act(env)`` observes all slots at once (``env.observe_slots()``), predicts the live
    ones in one batch (``model.predict(obs (M, obs_dim), deterministic=True)``) and, for a
    residual model, returns ``clip(a_ref + scale * residual, -1, 1)`` with the reference
    policy's actions (and the optional safety filter), exactly as during training.

    Args:
        model: an SB3 PPO/SAC model. meta: its sidecar dict.
        reference: reference policy for a residual model (default: built from
            ``meta["reference"]``).
    """

    def __init__(self, model: Any, meta: dict[str, Any], reference: Any = None) -> None:
        self.model = model
        self.meta = dict(meta)
        self.residual = bool(meta.get("residual", False))
        self.scale = float(meta.get("scale", 1.0))
        self.obs_includes_nf_action = bool(meta.get("obs_includes_nf_action", False)) and self.residual
        self.safety_sep = meta.get("safety_sep")
        self.safety_case2 = bool(meta.get("safety_case2", False))
        self.reference = None
        if self.residual:
            self.reference = (reference if reference is not None
                              else make_reference_policy(meta.get("reference") or "auto"))
        kind = "residual-" if self.residual else ""
        self.name = f"{kind}{meta.get('algo', 'sb3')}"

    def reset(self, env: Any) -> None:
        want = int(np.prod(self.model.observation_space.shape))
        have = int(np.prod(env.observation_space(env.possible_agents[0]).shape))
        have += 3 if self.obs_includes_nf_action else 0
        if want != have:
            raise ValueError(f"model expects observations of size {want}, this env gives {have} "
                             "(different n_neighbours?)")
        if self.reference is not None:
            self.reference.reset(env)

    def act(self, env: Any) -> dict[str, np.ndarray]:
        agents = list(env.agents)
        if not agents:
            return {}
        live = np.array([env.agent_index(a) for a in agents])
        base = env.observe_slots()
        obs = base
        ref = None
        if self.residual:
            ref = reference_actions(self.reference, env)
            override = override_mask(self.reference, env, base, self.safety_sep, self.safety_case2)
            if self.obs_includes_nf_action:
                obs = np.concatenate([base, ref.astype(np.float32)], axis=1)
        act, _ = self.model.predict(obs[live], deterministic=True)
        act = np.clip(np.asarray(act, dtype=np.float64).reshape(len(live), 3), -1.0, 1.0)
        if self.residual:
            act = compose_actions(ref[live], act, self.scale, None if override is None else override[live])
        act = act.astype(np.float32)
        return {a: act[m] for m, a in enumerate(agents)}


def load_policy(path: str | os.PathLike, reference: Any = None, device: str = "cpu",
                num_threads: int | None = 1) -> LearnedPolicy:
    """Load a saved model (run directory or ``.zip``) as a :class:`LearnedPolicy`.

    Args:
        path: run directory (``DIR/model.zip``) or a model/checkpoint zip with its sidecar.
        reference: reference policy instance for residual models (default from the sidecar).
        device: torch device. num_threads: ``torch.set_num_threads`` (None leaves it).
    """
    if num_threads is not None:
        import torch

        torch.set_num_threads(int(num_threads))
    zip_path = resolve_model_path(path)
    meta = read_sidecar(zip_path)
    model = algo_class(meta["algo"]).load(str(zip_path), device=device)
    return LearnedPolicy(model, meta, reference=reference)
