"""Loading an SB3 model zip without running anything inside it.

An SB3 zip holds ``data`` (JSON; some entries are base64 cloudpickles, marked ``:serialized:``)
and ``*.pth`` files (torch pickles). SB3's own ``load`` unpickles every ``:serialized:``
entry, so a crafted zip runs any code at load time. :func:`load_model` never does:

* ``data`` is parsed as plain JSON. Each ``:serialized:`` entry is rebuilt from the model's
  nfair metadata (:data:`REBUILT_KEYS`): the policy class from the algorithm and the policy
  name, the observation and action spaces from the recorded scenario, env settings and hook
  (checked against the space the zip describes in readable form), the clip-range schedules
  as constants from the recorded values, a features extractor's policy kwargs from the
  metadata with the class named in an allow-list (:data:`training.attention.FEATURES_EXTRACTORS`),
  and ``None`` for what inference and a resume do not
  need (``_last_obs``, the episode buffers, the buffer classes; SB3 rebuilds them). Any other
  ``:serialized:`` entry is refused with an error naming the key; it is never unpickled.
* the weights come from ``<stem>.safetensors`` beside the zip when it is there and matches
  the metadata's hash (a format without code), else from the zip's ``policy.pth``; every
  ``.pth`` is read with ``torch.load(weights_only=True)`` (tensors and plain containers
  only: a pickled global is refused).
* the SHA-256 of the ``data`` entry must equal the metadata's ``data_sha256`` when recorded
  (a payload slipped into any entry is reported; even with the hash updated too, an entry
  of :data:`REBUILT_KEYS` is never read and any other serialized entry is refused).
* the SHA-256 of the policy weights (:func:`weights_sha256`, over names, dtypes, shapes and
  bytes, whatever the file format) must equal the metadata's ``weights_sha256`` when it is
  recorded; changed weights are an error.

A zip without nfair metadata (a foreign SB3 zip) loads only through SB3's own ``load`` with
``trust_code=True``, after one warning (:data:`TRUST_WARNING`).
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from nfair_env.fileio import atomic_path, fsync_file
from nfair_env.validation import InputError

#: Suffix of the weights file beside a model zip (``DIR/model.zip`` -> ``DIR/model.safetensors``).
WEIGHTS_SUFFIX = ".safetensors"
#: The largest uncompressed zip entry read (bytes): a zip bomb is refused, not inflated.
MAX_ENTRY_BYTES = 256 * 2**20
#: ``data`` entries that are always rebuilt (never read from the zip), and what they become.
REBUILT_KEYS = {
    "policy_class": "the policy class of the recorded algorithm and policy name",
    "observation_space": "the recorded scenario's and hook's observation space",
    "action_space": "the recorded hook's action space",
    "lr_schedule": "rebuilt by SB3 from the JSON learning_rate",
    "clip_range": "a constant from the recorded value",
    "clip_range_vf": "a constant from the recorded value",
    "train_freq": "the recorded train_freq (SAC)",
    "rollout_buffer_class": "None (SB3's default buffer)",
    "replay_buffer_class": "None (SB3's default buffer)",
    "_last_obs": "None (reset before training)",
    "_last_original_obs": "None",
    "_last_episode_starts": "None",
    "ep_info_buffer": "None (recreated by learn)",
    "ep_success_buffer": "None (recreated by learn)",
    "action_noise": "None",
    "policy_kwargs": "as saved when plain JSON; with a features extractor, the metadata's policy_kwargs and the "
                     "class its name gives in training.attention.FEATURES_EXTRACTORS",
}
_NONE_KEYS = ("lr_schedule", "rollout_buffer_class", "replay_buffer_class", "_last_obs", "_last_original_obs",
              "_last_episode_starts", "ep_info_buffer", "ep_success_buffer", "action_noise")
TRUST_WARNING = ("trust_code=True (--trust-model-code): this model is loaded with SB3's own load, which unpickles "
                 "the zip's serialized entries; a crafted file can run any code with your permissions. Use it "
                 "only for files you trust; convert them once with `nfair convert-models` to load them safely.")


class UnsafeModelError(InputError):
    """A model file that would need unpickling (or importing code it names) to load. A ValueError."""

    def __init__(self, message: str) -> None:
        InputError.__init__(self, "model", message)


# ---------------------------------------------------------------------- weights and their hash
def weights_path(zip_path: str | Path) -> Path:
    """The safetensors file beside a model zip (same folder and stem)."""
    return Path(zip_path).with_suffix(WEIGHTS_SUFFIX)


def weights_sha256(state_dict: dict[str, Any]) -> str:
    """SHA-256 (hex) of a state dict: each tensor's name, dtype, shape and raw bytes, names sorted.

    The same weights give the same hash whether read from ``policy.pth`` or a safetensors file.
    """
    import torch

    h = hashlib.sha256()
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous()
        h.update(f"{name}\0{t.dtype}\0{list(t.shape)}\0".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def policy_state(model: Any) -> dict[str, Any]:
    """The policy's state dict as separate contiguous CPU tensors (what safetensors stores)."""
    return {k: v.detach().cpu().contiguous().clone() for k, v in model.policy.state_dict().items()}


def write_weights(state: dict[str, Any], path: str | Path, meta_text: str, sha: str) -> Path:
    """Write ``state`` to ``path`` as safetensors (atomically), with the metadata JSON and hash in its header."""
    from safetensors.torch import save_file

    path = Path(path)
    with atomic_path(path, suffix=".tmp" + WEIGHTS_SUFFIX) as tmp:
        save_file(state, str(tmp), metadata={"format": "pt", "nfair_meta": meta_text, "weights_sha256": sha})
        fsync_file(tmp)
    return path


def read_weights(path: str | Path) -> tuple[dict[str, Any], dict[str, str]]:
    """(state dict, header metadata) of a safetensors file.

    Raises:
        ValueError: not a readable safetensors file.
    """
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="pt", device="cpu") as f:
            header = dict(f.metadata() or {})
            state = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as exc:  # safetensors raises its own SafetensorError, OSError, ...
        raise InputError("model", f"{path}: not a readable safetensors file ({type(exc).__name__}: {exc})") from None
    return state, header


# ---------------------------------------------------------------------- the zip's entries
def read_zip(zip_path: str | Path) -> dict[str, bytes]:
    """Every entry of a model zip (bounded sizes), read once.

    Raises:
        ValueError: not a readable zip, no ``data``, or an entry over :data:`MAX_ENTRY_BYTES`.
    """
    try:
        with zipfile.ZipFile(zip_path) as zf:
            out = {}
            for info in zf.infolist():
                if info.file_size > MAX_ENTRY_BYTES:
                    raise InputError("model", f"{zip_path}: entry {info.filename} is {info.file_size} bytes "
                                              f"uncompressed (at most {MAX_ENTRY_BYTES})")
                out[info.filename] = zf.read(info)
    except (zipfile.BadZipFile, OSError, EOFError, zlib.error, NotImplementedError, RuntimeError) as exc:
        raise InputError("model", f"{zip_path}: not a readable model zip ({exc})") from None
    if "data" not in out:
        raise InputError("model", f"{zip_path}: no SB3 'data' entry (not an SB3 model)")
    return out


def torch_load_safe(raw: bytes, where: str, device: str = "cpu") -> Any:
    """``torch.load(weights_only=True)`` of one ``.pth`` entry: tensors and plain containers only.

    Raises:
        UnsafeModelError: the entry holds a pickled global (code) or is not a torch file.
    """
    import pickle

    import torch

    try:
        return torch.load(io.BytesIO(raw), map_location=device, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, TypeError, AttributeError,
            ImportError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
        glob = re.search(r"Unsupported global: GLOBAL ([\w.]+)", text)
        why = (f"it holds a pickled global {glob.group(1)} (code)" if glob
               else f"{type(exc).__name__}: {' '.join(text.split())[:200]}")
        raise UnsafeModelError(f"{where}: refused, not plain weights (torch.load(weights_only=True): {why})") from None


def parse_data(raw: bytes, where: str) -> dict[str, Any]:
    """The zip's ``data`` entry as plain JSON (nothing decoded further)."""
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise InputError("model", f"{where}: the 'data' entry is not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise InputError("model", f"{where}: the 'data' entry must be a JSON object")
    return data


def is_serialized(value: Any) -> bool:
    """True for a ``data`` entry SB3 would unpickle (a dict with a ``:serialized:`` key)."""
    return isinstance(value, dict) and ":serialized:" in value


# ---------------------------------------------------------------------- rebuilding the data entries
def spaces_from_meta(meta: dict[str, Any]):
    """(observation space, action space) of the learner, rebuilt from a model's metadata.

    The base spaces come from an ``NfairVecEnv`` of the recorded scenario and env settings;
    a schedule's hook (:class:`~training.schedule.ScheduleHook`) or a residual's observation
    extension (:func:`~training.residual.extend_observation_space`) applies on top, exactly as
    in training. No reference policy is built.
    """
    from .models import scenario_from_meta
    from .residual import extend_observation_space
    from .vec_env import NfairVecEnv

    venv = NfairVecEnv(scenario_from_meta(meta), n_envs=1, env_kwargs=dict(meta.get("env_kwargs") or {}),
                       respawn=False)
    obs, act = venv.observation_space, venv.action_space
    venv.close()
    from gymnasium.spaces import Box

    assert isinstance(obs, Box) and isinstance(act, Box)
    if meta.get("schedule") is not None:
        from .schedule import ScheduleHook

        hook = ScheduleHook(meta["schedule"], cooperation=float(meta.get("cooperation") or 0.5))
        return hook.observation_space(obs), hook.action_space(act)
    if meta.get("residual") and meta.get("obs_includes_nf_action"):
        return extend_observation_space(obs), act
    return obs, act


def _numbers(text: str) -> np.ndarray | None:
    """The numbers of a printed numpy array (``"[-1. -1.  1.]"``), None if it was elided."""
    if "..." in text:
        return None
    try:
        return np.array([float(t) for t in text.replace("[", " ").replace("]", " ").split()], dtype=np.float64)
    except ValueError:
        return None


def check_space(key: str, rebuilt: Any, recorded: Any, where: str) -> None:
    """Raise unless ``rebuilt`` matches the readable description SB3 stored beside the pickle.

    Compares the type name, shape, dtype, ``n`` (Discrete) and the bounds (Box).
    """
    if not isinstance(recorded, dict):
        return  # nothing readable recorded: the rebuilt space stands
    bad = []
    typ = str(recorded.get(":type:", ""))
    if typ and f".{type(rebuilt).__name__}'" not in typ:
        bad.append(f"type {typ} vs {type(rebuilt).__name__}")
    if "_shape" in recorded and [int(x) for x in json.loads(json.dumps(recorded["_shape"]))] != list(rebuilt.shape):
        bad.append(f"shape {recorded['_shape']} vs {list(rebuilt.shape)}")
    if "dtype" in recorded and str(recorded["dtype"]) != str(rebuilt.dtype):
        bad.append(f"dtype {recorded['dtype']} vs {rebuilt.dtype}")
    if "n" in recorded and hasattr(rebuilt, "n") and str(recorded["n"]) != str(int(rebuilt.n)):
        bad.append(f"n {recorded['n']} vs {int(rebuilt.n)}")
    for bound in ("low", "high"):
        if bound in recorded and hasattr(rebuilt, bound):
            got = _numbers(str(recorded[bound]))
            want = np.asarray(getattr(rebuilt, bound), dtype=np.float64).reshape(-1)
            if got is not None and (got.shape != want.shape or not np.array_equal(got, want)):
                bad.append(f"{bound} bounds differ")
    if bad:
        raise InputError("model", f"{where}: data entry {key!r}: the space rebuilt from the model's metadata "
                                  f"({rebuilt}) differs from the one the zip records ({'; '.join(bad)})")


_CONST = re.compile(r"ConstantSchedule\(val=([-+0-9.eE]+|inf|nan)\)")


def _constant(key: str, recorded: Any, meta: dict[str, Any], where: str) -> float:
    """A clip-range constant: the recorded ``algo_kwargs`` value, checked against the zip's description."""
    from_meta = (meta.get("algo_kwargs") or {}).get(key)
    readable = None
    if isinstance(recorded, dict):
        m = _CONST.fullmatch(str(recorded.get("value_schedule", "")).strip())
        readable = float(m.group(1)) if m else None
    elif isinstance(recorded, (int, float)) and not isinstance(recorded, bool):
        readable = float(recorded)
    if from_meta is None and readable is None:
        raise UnsafeModelError(f"{where}: data entry {key!r} is serialized code and its value is recorded neither "
                               "in the metadata's algo_kwargs nor as a constant schedule; it cannot be rebuilt")
    if isinstance(from_meta, bool) or not isinstance(from_meta, (int, float, type(None))):
        raise UnsafeModelError(f"{where}: data entry {key!r}: algo_kwargs[{key!r}] = {from_meta!r} is not a number "
                               "(a schedule cannot be rebuilt)")
    value = float(from_meta) if from_meta is not None else float(readable)  # type: ignore[arg-type]  # not both None
    if readable is not None and not (value == readable or (math.isnan(value) and math.isnan(readable))):
        raise InputError("model", f"{where}: data entry {key!r}: the metadata records {value}, the zip {readable}")
    return value


def policy_class_of(algo_cls: Any, meta: dict[str, Any], recorded: Any, where: str):
    """The SB3 policy class named by the metadata (``meta["policy"]``, default "MlpPolicy")."""
    name = meta.get("policy") or "MlpPolicy"
    aliases = getattr(algo_cls, "policy_aliases", {})
    if name not in aliases:
        raise UnsafeModelError(f"{where}: policy {name!r} is not one of {algo_cls.__name__}'s {sorted(aliases)}")
    cls = aliases[name]
    mod = recorded.get("__module__") if isinstance(recorded, dict) else None
    if mod is not None and mod != cls.__module__:
        raise UnsafeModelError(f"{where}: data entry 'policy_class' names a class of {mod!r}, not "
                               f"{algo_cls.__name__}'s {name} ({cls.__module__}); it cannot be rebuilt")
    return cls


def policy_kwargs_of(recorded: Any, meta: dict[str, Any], where: str) -> Any:
    """The policy kwargs: the zip's own when plain JSON; a features extractor's rebuilt from the metadata.

    A model with ``meta["features_extractor"]`` (a name) gets ``meta["policy_kwargs"]`` (plain
    JSON) plus the class of that name from the allow-list
    :data:`training.attention.FEATURES_EXTRACTORS`; the zip's pickle is never read, and its
    readable description must name the same class and agree on every plain entry.

    Raises:
        UnsafeModelError: serialized kwargs without a registered extractor name, or a name
            outside the allow-list.
        InputError: the zip's readable description differs from the metadata.
    """
    name = meta.get("features_extractor")
    if name is None:
        if is_serialized(recorded):
            raise UnsafeModelError(f"{where}: data entry 'policy_kwargs' is serialized code (a cloudpickle) and the "
                                   "metadata names no features extractor to rebuild it from; refused")
        return recorded
    from .attention import FEATURES_EXTRACTORS

    if not isinstance(name, str) or name not in FEATURES_EXTRACTORS:
        raise UnsafeModelError(f"{where}: the metadata's features_extractor {name!r} is not one of "
                               f"{sorted(FEATURES_EXTRACTORS)}; importing it would run code the file names")
    cls = FEATURES_EXTRACTORS[name]
    pk = meta.get("policy_kwargs")
    if not isinstance(pk, dict) or "features_extractor_class" in pk:
        raise UnsafeModelError(f"{where}: the metadata's policy_kwargs must be plain JSON without a class")
    if isinstance(recorded, dict):
        bad = [k for k, v in recorded.items() if not k.startswith(":") and k != "features_extractor_class"
               and k != "device" and json.dumps(v, sort_keys=True) != json.dumps(pk.get(k), sort_keys=True)]
        named = recorded.get("features_extractor_class")
        if named is not None and str(named) != str(cls):
            bad.append(f"features_extractor_class {named} vs {cls}")
        if bad:
            raise InputError("model", f"{where}: data entry 'policy_kwargs' differs from the metadata's ({bad})")
    return {**pk, "features_extractor_class": cls}


def rebuild_data(data: dict[str, Any], meta: dict[str, Any], algo_cls: Any, spaces: tuple[Any, Any],
                 where: str) -> dict[str, Any]:
    """The ``data`` dict SB3's ``load`` would produce, with every serialized entry rebuilt.

    Raises:
        UnsafeModelError: a ``:serialized:`` entry that is not one of :data:`REBUILT_KEYS`
            (named), or one that cannot be rebuilt from the metadata.
    """
    import inspect

    out: dict[str, Any] = {}
    for key, value in data.items():
        if key not in REBUILT_KEYS:
            if is_serialized(value):
                raise UnsafeModelError(f"{where}: data entry {key!r} is serialized code (a cloudpickle) that nfair "
                                       "cannot rebuild from the model's metadata; refused, nothing was unpickled")
            out[key] = value
    obs_space, act_space = spaces
    check_space("observation_space", obs_space, data.get("observation_space"), where)
    check_space("action_space", act_space, data.get("action_space"), where)
    out["observation_space"], out["action_space"] = obs_space, act_space
    out["policy_class"] = policy_class_of(algo_cls, meta, data.get("policy_class"), where)
    for key in _NONE_KEYS:
        if key in data:
            out[key] = None
    for key in ("clip_range", "clip_range_vf"):
        if key in data and data[key] is not None:
            out[key] = _constant(key, data[key], meta, where)
    if "train_freq" in data:
        tf = (meta.get("algo_kwargs") or {}).get("train_freq")
        if tf is None:
            tf = inspect.signature(algo_cls.__init__).parameters["train_freq"].default
        out["train_freq"] = tuple(tf) if isinstance(tf, list) else tf
    if "policy_kwargs" in data:
        out["policy_kwargs"] = policy_kwargs_of(data["policy_kwargs"], meta, where)
    if isinstance(out.get("policy_kwargs"), dict):
        out["policy_kwargs"] = {k: v for k, v in out["policy_kwargs"].items() if k != "device"}
    if isinstance(out.get("learning_rate"), bool) or not isinstance(out.get("learning_rate"), (int, float)):
        lr = out.get("learning_rate")
        raise UnsafeModelError(f"{where}: data entry 'learning_rate' must be a number, got {lr!r}")
    return out


# ---------------------------------------------------------------------- the model
def _choose_weights(zip_path: Path, entries: dict[str, bytes], meta: dict[str, Any], device: str):
    """(policy state dict, its hash, source): the safetensors file if it matches the metadata, else policy.pth."""
    want = meta.get("weights_sha256")
    wp = weights_path(zip_path)
    if wp.is_file():
        state, _ = read_weights(wp)
        sha = weights_sha256(state)
        if want is not None and sha != want:
            raise InputError("model", f"{wp}: the policy weights were changed: their SHA-256 is {sha}, "
                                      f"{zip_path.name}'s metadata records {want} (or an interrupted save left "
                                      "another model's weights: save or convert again)")
        return state, sha, str(wp)
    if "policy.pth" not in entries:
        raise InputError("model", f"{zip_path}: no 'policy.pth' entry (truncated or not an SB3 model)")
    state = torch_load_safe(entries["policy.pth"], f"{zip_path}:policy.pth", device)
    if not isinstance(state, dict):
        raise InputError("model", f"{zip_path}:policy.pth: not a state dict")
    sha = weights_sha256(state)
    if want is not None and sha != want:
        raise InputError("model", f"{zip_path}: the policy weights were changed: their SHA-256 is {sha}, the "
                                  f"metadata records {want}")
    return state, sha, f"{zip_path}:policy.pth"


def load_model(zip_path: str | Path, meta: dict[str, Any], env: Any = None, device: str = "cpu",
               spaces: tuple[Any, Any] | None = None, **attrs: Any) -> Any:
    """An SB3 model rebuilt from an nfair model zip without unpickling anything from it.

    Args:
        zip_path: the model zip. meta: its nfair metadata (:func:`training.models.read_sidecar`).
        env: a VecEnv to train on (resume), or None (prediction only).
        device: torch device.
        spaces: (observation, action) spaces (default: ``env``'s, else :func:`spaces_from_meta`).
        attrs: attributes set after the data (e.g. ``tensorboard_log``, ``verbose``).

    Returns:
        The model; ``model.nfair_weights_sha256`` holds the hash of its policy weights and
        ``model.nfair_weights_source`` the file they came from.

    Raises:
        UnsafeModelError: an entry that would need unpickling (named), or a ``.pth`` with code.
        ValueError: changed weights, spaces that differ from the recorded ones, an unreadable file.
    """
    from stable_baselines3.common.save_util import recursive_setattr

    from .models import algo_class

    zip_path = Path(zip_path)
    where = str(zip_path)
    algo_cls = algo_class(meta["algo"])
    entries = read_zip(zip_path)
    data = parse_data(entries["data"], where)
    for key, value in data.items():  # named before anything else: what the zip tried to smuggle in
        if key not in REBUILT_KEYS and is_serialized(value):
            raise UnsafeModelError(f"{where}: data entry {key!r} is serialized code (a cloudpickle) that nfair "
                                   "cannot rebuild from the model's metadata; refused, nothing was unpickled")
    want = meta.get("data_sha256")
    if want is not None and hashlib.sha256(entries["data"]).hexdigest() != want:
        raise InputError("model", f"{where}: the zip's 'data' entry was changed after nfair saved it (its SHA-256 "
                                  "differs from the metadata's data_sha256); refused, nothing was unpickled")
    if spaces is None:
        spaces = (env.observation_space, env.action_space) if env is not None else spaces_from_meta(meta)
    data = rebuild_data(data, meta, algo_cls, spaces, where)
    state, sha, source = _choose_weights(zip_path, entries, meta, device)
    params: dict[str, Any] = {"policy": state}
    pt_vars: dict[str, Any] = {}
    for name, raw in entries.items():
        if name.endswith(".pth") and name != "policy.pth":
            obj = torch_load_safe(raw, f"{where}:{name}", device)
            if name == "pytorch_variables.pth":
                pt_vars = obj if isinstance(obj, dict) else {}
            else:
                params[name[: -len(".pth")]] = obj
    if env is not None:
        env = algo_cls._wrap_env(env, data.get("verbose", 0))
        data["n_envs"] = env.num_envs
    try:
        model = algo_cls(policy=data["policy_class"], env=env, device=device, _init_setup_model=False)
        model.__dict__.update(data)
        model.__dict__.update(attrs)
        model._setup_model()
        needed = set(model._get_torch_save_params()[0])
        model.set_parameters(params, exact_match=needed <= set(params), device=device)
        for name, value in pt_vars.items():
            if value is not None:
                recursive_setattr(model, f"{name}.data", value.data)
        if model.use_sde:
            model.policy.reset_noise()
    except (KeyError, ValueError, RuntimeError, TypeError, AttributeError, AssertionError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError("model", f"{where}: cannot rebuild the SB3 model from its data and weights "
                                  f"({type(exc).__name__}: {' '.join(str(exc).split())[:300]})") from None
    model.nfair_weights_sha256 = sha
    model.nfair_weights_source = source
    return model


def load_trusted(zip_path: str | Path, algo: str | None, env: Any = None, device: str = "cpu", **attrs: Any) -> Any:
    """SB3's own ``load`` (unpickles the zip), after :data:`TRUST_WARNING`. Only for ``trust_code=True``."""
    from .models import algo_class

    warnings.warn(TRUST_WARNING, stacklevel=3)
    if algo is None:  # a foreign zip: the algorithm from its (plain JSON) data keys
        data = parse_data(read_zip(zip_path)["data"], str(zip_path))
        algo = "sac" if "tau" in data or "replay_buffer_class" in data else "ppo"
    model = algo_class(algo).load(str(zip_path), env=env, device=device, **attrs)
    model.nfair_weights_sha256 = weights_sha256(model.policy.state_dict())
    model.nfair_weights_source = f"{zip_path} (trusted)"
    return model
