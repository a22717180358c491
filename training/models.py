"""Saving and loading trained SB3 models, and wrapping them as batched policies (``ObservingPolicy``).

A saved model is an SB3 zip plus a JSON sidecar with the same stem (``DIR/model.zip`` +
``DIR/model.json``, ``DIR/checkpoints/step_<n>.zip`` + ``step_<n>.json``). The sidecar holds
what is needed to rebuild the policy: ``algo`` ("ppo"/"sac"), ``residual``, ``scale``,
``obs_includes_nf_action``, ``safety_sep``, ``safety_case2``, ``reference`` (the reference policy spec),
``scenario``, ``env_kwargs``, ``num_timesteps`` and the training settings. The same dict is
also stored inside the zip (``nfair_meta.json``), so a zip is complete on its own: a run
killed between writing the zip and its sidecar leaves a loadable model. Both files are
written atomically (temporary file, fsync, then ``os.replace``).

The policy weights also go to ``DIR/model.safetensors`` (a format that cannot hold code, the
metadata JSON in its header), and the metadata records their SHA-256 (``weights_sha256``).
Loading never unpickles anything from the zip (:mod:`training.safe_load`): a foreign SB3 zip
loads only with ``trust_code=True``. See ``docs/models.md``.

>>> from training.models import load_policy
>>> policy = load_policy("runs/ppo")          # a run directory, or a .zip path
>>> env = nfair_env.parallel_env(policy.meta["scenario"], **policy.meta["env_kwargs"])
>>> obs, _ = env.reset(seed=0); policy.reset(env)
>>> while env.agents: env.step(policy.act(env))
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from nfair_env.fileio import atomic_path, fsync_file, json_default, write_text_atomic
from nfair_env.validation import InputError

from .residual import batch_reference_actions, compose_actions, make_reference_policy, safety_mask

SIDECAR_FORMAT = 1
#: Name of the metadata copy stored inside each model zip.
META_NAME = "nfair_meta.json"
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


class IncompleteModelError(InputError, FileNotFoundError):
    """A model zip without its metadata (no embedded copy, no sidecar): e.g. a run killed
    while saving with an older version. A ValueError and a FileNotFoundError."""

    def __init__(self, message: str) -> None:
        InputError.__init__(self, "model", message)


def _meta_text(meta: dict[str, Any]) -> str:
    return json.dumps(meta, indent=2, sort_keys=True, default=json_default)


def save_model(model: Any, zip_path: str | os.PathLike, meta: dict[str, Any],
               num_timesteps: int | None = None) -> Path:
    """Save ``model`` to ``zip_path`` with its metadata, crash-safely.

    The metadata goes twice: into the zip itself (``nfair_meta.json``, next to SB3's files)
    and into the sidecar ``.json``. The zip is complete, metadata included, before it is
    renamed into place, so a zip that is visible is always loadable; the sidecar follows
    (a kill between the two renames leaves a zip whose sidecar is missing or older, which
    :func:`read_sidecar` tolerates: the embedded copy wins).

    Args:
        model: the SB3 model. zip_path: destination (``.zip`` appended if missing).
        meta: the sidecar dict. num_timesteps: the timesteps to record (default the
            model's ``num_timesteps``; the trainer passes the count of steps trained on).

    Returns:
        The zip path.
    """
    from .safe_load import policy_state, weights_path, weights_sha256, write_weights

    zip_path = Path(zip_path)
    if zip_path.suffix != ".zip":
        zip_path = zip_path.with_name(zip_path.name + ".zip")
    n = int(model.num_timesteps if num_timesteps is None else num_timesteps)
    state = policy_state(model)
    sha = weights_sha256(state)
    with atomic_path(zip_path, suffix=".tmp.zip") as tmp:
        model.save(str(tmp))
        with zipfile.ZipFile(tmp) as zf:
            data_sha = hashlib.sha256(zf.read("data")).hexdigest()
        meta = {**meta, "format": SIDECAR_FORMAT, "num_timesteps": n, "policy": policy_name(model),
                "weights_sha256": sha, "data_sha256": data_sha}
        text = _meta_text(meta)
        write_weights(state, weights_path(zip_path), text, sha)  # a stale pair fails the hash check on load
        with zipfile.ZipFile(tmp, "a") as zf:
            zf.writestr(META_NAME, text)
        fsync_file(tmp)
    write_text_atomic(sidecar_path(zip_path), text)
    return zip_path


def policy_name(model: Any) -> str | None:
    """The SB3 alias ("MlpPolicy", ...) of ``model``'s policy class, None if it has none."""
    for name, cls in getattr(type(model), "policy_aliases", {}).items():
        if cls is type(model.policy):
            return name
    return None


def embedded_meta(zip_path: str | os.PathLike) -> dict[str, Any] | None:
    """The metadata stored inside a model zip (None for zips saved without it).

    Raises:
        ValueError: the file is not a readable zip, or its metadata is not JSON.
    """
    try:
        with zipfile.ZipFile(zip_path) as zf:
            names = zf.namelist()
            if "data" not in names or "policy.pth" not in names:
                raise zipfile.BadZipFile("no SB3 'data' and 'policy.pth' entries: truncated or not an SB3 model")
            if META_NAME not in names:
                return None
            text = zf.read(META_NAME).decode("utf-8")
    except (zipfile.BadZipFile, OSError, EOFError, UnicodeDecodeError, zlib.error) as exc:
        raise InputError("model", f"{zip_path}: not a readable model zip ({exc})") from None
    return _parse_meta(text, f"{zip_path}:{META_NAME}")


def _parse_meta(text: str, where: str) -> dict[str, Any]:
    try:
        meta = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise InputError("model", f"{where}: model metadata is not valid JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("algo") not in ALGOS:
        raise InputError("model", f"{where}: model metadata must be an object with algo in {ALGOS}")
    return meta


def read_sidecar(zip_path: str | os.PathLike, warn: bool = True) -> dict[str, Any]:
    """The metadata of a model zip: the copy inside the zip, else the sidecar file.

    A missing sidecar next to a zip that holds its metadata is reported (a warning) and
    tolerated; a sidecar that disagrees with the embedded copy is ignored (reported).

    Raises:
        IncompleteModelError: neither copy exists (a ValueError and FileNotFoundError).
        ValueError: an unreadable zip or metadata that is not valid JSON.
    """
    inner = embedded_meta(zip_path)
    p = sidecar_path(zip_path)
    if inner is not None:
        if warn and not p.is_file():
            warnings.warn(f"{zip_path}: sidecar {p.name} missing (interrupted save?); using the metadata inside "
                          "the zip", stacklevel=2)
        return inner
    if not p.is_file():
        raise IncompleteModelError(f"{zip_path}: incomplete model, no sidecar {p.name} and no metadata inside the "
                                   "zip (interrupted save, or not saved by nfair train)")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError("model", f"{p}: cannot read the sidecar ({exc})") from None
    return _parse_meta(text, str(p))


def is_complete_model(zip_path: str | os.PathLike) -> bool:
    """True if ``zip_path`` is a readable zip with metadata (embedded or in its sidecar)."""
    try:
        read_sidecar(zip_path, warn=False)
        return True
    except ValueError:
        return False


def resolve_model_path(path: str | os.PathLike) -> Path:
    """A run directory (-> ``DIR/model.zip``), a ``.zip`` path, or a path without ``.zip``."""
    p = Path(path)
    if p.is_dir():
        p = p / "model.zip"
    elif p.suffix != ".zip" and not p.exists():
        p = p.with_name(p.name + ".zip")
    if not p.is_file():
        raise ModelNotFoundError(f"no saved model at {path} (looked for {p})")
    return p


class ModelNotFoundError(InputError, FileNotFoundError):
    """No model file at the given path (a ValueError and a FileNotFoundError)."""

    def __init__(self, message: str) -> None:
        InputError.__init__(self, "model", message)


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
    """An SB3 model as a batched :class:`baselines.base.ObservingPolicy` (deterministic actions).

    ``actions(traffic, scenarios, observe) -> (B, N, 3)`` float32: a new decision every
    ``decision_every`` calls (held in between, as in training): the model predicts every flying
    slot of every copy in one batch (``model.predict(obs (M, obs_dim), deterministic=True)``).
    A residual model returns ``clip(a_ref + scale * residual, -1, 1)`` with the reference
    policy's actions of every call (a batched policy: :func:`training.residual.batch_reference_actions`,
    and the optional safety filter), exactly as during training; a schedule model flies its
    base resolver (:class:`~training.schedule.BatchedScheduleController`). ``act(env)`` is
    :func:`baselines.adapter.act` (one env: a batch of one).

    ``batched`` (the evaluator runs all seeds as one batch) is True for a schedule model only: a
    plain or residual network's output for one aircraft may differ in its last bits with the
    number of rows predicted at once, so those fly one env per seed, as they were scored.

    Args:
        model: an SB3 PPO/SAC model. meta: its sidecar dict.
        reference: reference policy for a residual model, a batched :class:`baselines.base.Policy`
            (default: built from ``meta["reference"]``).
    """

    #: SHA-256 of the policy weights (set by :func:`load_policy`; None for a model made in memory)
    weights_sha256: str | None = None

    def __init__(self, model: Any, meta: dict[str, Any], reference: Any = None) -> None:
        self.model = model
        self.meta = dict(meta)
        self.residual = bool(meta.get("residual", False))
        self.scale = float(meta.get("scale", 1.0))
        self.obs_includes_nf_action = bool(meta.get("obs_includes_nf_action", False)) and self.residual
        self.safety_sep = meta.get("safety_sep")
        self.safety_case2 = bool(meta.get("safety_case2", False))
        self.reference = None
        self.schedule = meta.get("schedule")
        self.decision_every = int(meta.get("decision_every") or 1)
        self._controller = None
        #: the evaluator may run all seeds as one batch (a schedule; see the class docstring)
        self.batched = self.schedule is not None
        if self.schedule is not None:
            from .schedule import BatchedScheduleController

            self._controller = BatchedScheduleController(model, self.schedule, self.decision_every)
        self._t = 0
        self._held: np.ndarray | None = None
        if self.residual:
            self.reference = (reference if reference is not None
                              else make_reference_policy(meta.get("reference") or "auto"))
            if not callable(getattr(self.reference, "controls", None)):
                raise ValueError(f"the reference policy of a residual model must be batched (controls(traffic, "
                                 f"scenarios)), got {getattr(self.reference, 'name', self.reference)!r}")
        kind = "residual-" if self.residual else (f"schedule-{self.schedule}-" if self.schedule else "")
        self.name = f"{kind}{meta.get('algo', 'sb3')}"

    def reset(self, env: Any) -> None:
        """Check the env's observation size against the model's and start afresh (call it after ``env.reset``)."""
        want = int(np.prod(self.model.observation_space.shape))
        have = int(np.prod(env.observation_space(env.possible_agents[0]).shape))
        have += 3 if self.obs_includes_nf_action else 0
        if self._controller is not None:
            from .schedule import N_CPA_FEATURES

            have += self._controller.core.k + N_CPA_FEATURES
        if want != have:
            raise ValueError(f"model expects observations of size {want}, this env gives {have} "
                             "(different n_neighbours?)")
        if self.reference is not None:
            self.reference.reset(env)
        if self._controller is not None:
            self._controller.reset(env)
        self._t = 0
        self._held = None

    @property
    def stats(self) -> Any:
        """A schedule's base-resolver counters (None otherwise)."""
        return None if self._controller is None else self._controller.stats

    def actions(self, traffic: Any, scenarios: Any, observe: Any) -> np.ndarray:
        """(B, N, 3) float32 actions in [-1, 1] for every slot (zeros where inactive).

        Args:
            traffic, scenarios: the batch's :class:`~nfair_env.sim.state.Traffic` and
                :class:`~nfair_env.sim.state.ScenarioBatch`.
            observe: ``() -> (B, N, obs_dim)`` the env's observations of this state.
        """
        if self._controller is not None:
            return self._controller.actions(traffic, scenarios, observe)
        active = np.asarray(traffic.active, bool)
        if self._held is not None and (self._held.shape[:2] != active.shape or np.all(np.asarray(traffic.steps) == 0)):
            self._t, self._held = 0, None  # a new batch
        decide = self._t % self.decision_every == 0 or self._held is None
        self._t += 1
        ref = override = base = None
        if self.residual:
            ref = batch_reference_actions(self.reference, _Batch(traffic, scenarios))
            if self.safety_sep is not None or self.safety_case2:
                base = observe()
                b, n = active.shape
                override = safety_mask(base.reshape(b * n, -1), self.safety_sep).reshape(b, n)
                flags = getattr(getattr(self.reference, "last", None), "case2", None) if self.safety_case2 else None
                if flags is not None and np.shape(flags) == (b, n):
                    override |= np.asarray(flags, bool)
        if decide:  # the flying slots' actions, held until the next decision
            obs = observe() if base is None else base
            if self.obs_includes_nf_action and ref is not None:
                obs = np.concatenate([obs, ref.astype(np.float32)], axis=2)
            self._held = np.zeros(active.shape + (3,))
            if active.any():
                pred, _ = self.model.predict(obs[active], deterministic=True)
                self._held[active] = np.clip(np.asarray(pred, dtype=np.float64).reshape(-1, 3), -1.0, 1.0)
        out = np.zeros(active.shape + (3,), np.float32)
        act = self._held[active]
        if self.residual:
            act = compose_actions(ref[active], act, self.scale, None if override is None else override[active])
        out[active] = act
        return out

    def act(self, env: Any) -> dict[str, np.ndarray]:
        """``{agent: action}`` for the live agents of one env (:func:`baselines.adapter.act`; {} and no
        decision when none is flying)."""
        if not env.agents:
            return {}
        from baselines.adapter import act

        return act(self, env)


class _Batch(NamedTuple):
    """What :func:`training.residual.batch_reference_actions` reads (in place of a Simulator)."""

    traffic: Any
    scenarios: Any


def check_reference_spec(meta: dict[str, Any], trust_code: bool, where: str) -> None:
    """A ``module:Class`` reference in a model's metadata imports code the file names: refused
    unless ``trust_code`` (registered names and "auto" are fine)."""
    from baselines.registry import REFERENCE_POLICIES

    ref = meta.get("reference")
    if trust_code or ref in (None, "auto") or ref in REFERENCE_POLICIES:
        return
    from .safe_load import UnsafeModelError

    raise UnsafeModelError(f"{where}: the metadata's reference policy {ref!r} is not a registered name; importing it "
                           "would run code the file names (pass trust_code=True / --trust-model-code, or give the "
                           "reference policy yourself)")


def load_sb3_model(zip_path: str | os.PathLike, env: Any = None, device: str = "cpu", trust_code: bool = False,
                   **attrs: Any) -> tuple[Any, dict[str, Any]]:
    """(SB3 model, metadata) of a model zip: the one way nfair reads a model.

    An nfair zip goes through :func:`training.safe_load.load_model` (nothing is unpickled;
    the weights' hash is checked). A zip without nfair metadata, or one whose data cannot
    be rebuilt, loads only with ``trust_code=True`` (SB3's own load, after one warning).

    Raises:
        UnsafeModelError: (a ValueError) the zip needs unpickling and ``trust_code`` is False.
        ValueError: changed weights, an unreadable or incomplete file.
    """
    from .safe_load import UnsafeModelError, load_model, load_trusted

    zip_path = Path(zip_path)
    try:
        meta = read_sidecar(zip_path)
    except IncompleteModelError as exc:
        if not trust_code:
            raise UnsafeModelError(f"{exc.args[0] if exc.args else exc}. Without nfair's metadata, loading it would "
                                   "unpickle its contents, which can run any code: pass trust_code=True "
                                   "(--trust-model-code) only for a file you trust") from None
        model = load_trusted(zip_path, None, env=env, device=device, **attrs)
        algo = "sac" if type(model).__name__ == "SAC" else "ppo"
        return model, {"algo": algo, "residual": False, "scenario": None, "env_kwargs": {}, "foreign": True,
                       "weights_sha256": model.nfair_weights_sha256}
    try:
        return load_model(zip_path, meta, env=env, device=device, **attrs), meta
    except UnsafeModelError:
        if not trust_code:
            raise
        return load_trusted(zip_path, meta["algo"], env=env, device=device, **attrs), meta


def load_policy(path: str | os.PathLike, reference: Any = None, device: str = "cpu",
                num_threads: int | None = 1, trust_code: bool = False) -> LearnedPolicy:
    """Load a saved model (run directory or ``.zip``) as a :class:`LearnedPolicy`, safely.

    Nothing in the file is unpickled or imported (:func:`load_sb3_model`); the weights are
    checked against the metadata's SHA-256 (``policy.weights_sha256``).

    Args:
        path: run directory (``DIR/model.zip``) or a model/checkpoint zip with its sidecar.
        reference: reference policy instance for residual models (default from the sidecar).
        device: torch device. num_threads: ``torch.set_num_threads`` (None leaves it).
        trust_code: allow a foreign SB3 zip (SB3's own load, which unpickles it) and a
            ``module:Class`` reference named in the metadata. Only for files you trust.

    Raises:
        UnsafeModelError: (a ValueError) the file needs code to load and ``trust_code`` is False.
        ValueError: changed weights, an unreadable or incomplete model.
    """
    if num_threads is not None:
        import torch

        torch.set_num_threads(int(num_threads))
    zip_path = resolve_model_path(path)
    model, meta = load_sb3_model(zip_path, device=device, trust_code=trust_code)
    if reference is None and meta.get("residual"):
        check_reference_spec(meta, trust_code, str(zip_path))
    pol = LearnedPolicy(model, meta, reference=reference)
    pol.weights_sha256 = getattr(model, "nfair_weights_sha256", None)
    return pol


def convert_model(zip_path: str | os.PathLike) -> tuple[Path, str]:
    """Write ``<stem>.safetensors`` beside an nfair model zip and record the weights' SHA-256 in its metadata.

    Loads through the safe path (weights from ``policy.pth``, ``weights_only``), then rewrites
    the zip's embedded metadata and the sidecar (every other zip entry is copied byte for
    byte). Returns (the safetensors path, the hash).
    """
    from .safe_load import load_model, weights_path, write_weights

    zip_path = resolve_model_path(zip_path)
    meta = read_sidecar(zip_path, warn=False)
    stale = weights_path(zip_path)
    if stale.exists() and "weights_sha256" not in meta:
        stale.unlink()  # a safetensors without a recorded hash is not trusted: rebuilt from the zip
    model = load_model(zip_path, meta)  # checks the recorded hashes, if any
    state = {k: v.detach().cpu().contiguous().clone() for k, v in model.policy.state_dict().items()}
    with zipfile.ZipFile(zip_path) as zf:
        data_sha = hashlib.sha256(zf.read("data")).hexdigest()
    meta = {**meta, "policy": meta.get("policy") or policy_name(model), "weights_sha256": model.nfair_weights_sha256,
            "data_sha256": data_sha}
    text = _meta_text(meta)
    write_weights(state, weights_path(zip_path), text, meta["weights_sha256"])
    with atomic_path(zip_path, suffix=".tmp.zip") as tmp:
        with zipfile.ZipFile(zip_path) as src, zipfile.ZipFile(tmp, "w") as dst:
            for info in src.infolist():
                if info.filename != META_NAME:
                    dst.writestr(info, src.read(info))
            dst.writestr(META_NAME, text)
        fsync_file(tmp)
    write_text_atomic(sidecar_path(zip_path), text)
    return weights_path(zip_path), meta["weights_sha256"]
