"""Models are data, not code: loading a model never runs what is inside it.

Crafted zips are built here from a tiny model this file trains (a session fixture): a pickle
payload in a new ``data`` entry, in each serialized entry nfair's zips hold, a ``.pth`` that
holds a pickled global, and changed weights. Each gives a clear error and the marker file the
payload would write never appears. Every committed model under ``models/`` loads through the
safe path and acts bit-identically to SB3's own ``load`` (called here on the committed,
trusted files only) on 1,000 recorded observations.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("safetensors")
import torch  # noqa: E402

from training.models import META_NAME, load_policy, load_sb3_model, read_sidecar, sidecar_path  # noqa: E402
from training.safe_load import TRUST_WARNING, UnsafeModelError, weights_path, weights_sha256  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: The ten serialized entries of an nfair PPO zip's ``data`` (what SB3's load would unpickle).
SERIALIZED_KEYS = ("policy_class", "observation_space", "action_space", "lr_schedule", "clip_range",
                   "rollout_buffer_class", "_last_obs", "_last_episode_starts", "ep_info_buffer", "ep_success_buffer")
COMMITTED = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "models").rglob("*.zip"))


class Payload:
    """Unpickling this writes ``marker`` (what a crafted model would do with os.system)."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('pwned')",))


def payload_b64(marker: Path) -> str:
    return base64.b64encode(pickle.dumps(Payload(marker))).decode()


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    """A tiny PPO run saved by nfair train: (zip path, its bytes, the safetensors bytes)."""
    from training.train import train

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("tiny") / "run"
    res = train(algo="ppo", scenario="random_atc", timesteps=160, seed=3, out_dir=out, n_envs=1,
                env_kwargs={"substeps": 10, "n_aircraft": 3}, eval_every=0, checkpoint_every=0, tensorboard=False,
                reference="nf", algo_kwargs=dict(n_steps=16, batch_size=48, n_epochs=1))
    return res.model_path


def copy_model(src: Path, dst_dir: Path, with_weights: bool = True) -> Path:
    dst_dir.mkdir(parents=True, exist_ok=True)
    dst = dst_dir / "model.zip"
    shutil.copyfile(src, dst)
    shutil.copyfile(sidecar_path(src), sidecar_path(dst))
    if with_weights:
        shutil.copyfile(weights_path(src), weights_path(dst))
    return dst


def rewrite_zip(path: Path, replace: dict[str, bytes]) -> None:
    """Rewrite the zip at ``path`` with some entries' bytes replaced (or added)."""
    with zipfile.ZipFile(path) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    entries.update(replace)
    with zipfile.ZipFile(path, "w") as zf:
        for name, raw in entries.items():
            zf.writestr(name, raw)


def edit_data(path: Path, fn, update_hash: bool = False) -> None:
    """Apply ``fn`` to the zip's data JSON; with ``update_hash`` also record its new hash (a careful attacker)."""
    import hashlib

    with zipfile.ZipFile(path) as zf:
        data = json.loads(zf.read("data"))
        meta = json.loads(zf.read(META_NAME))
    fn(data)
    raw = json.dumps(data, indent=4).encode()
    repl = {"data": raw}
    if update_hash:
        meta["data_sha256"] = hashlib.sha256(raw).hexdigest()
        repl[META_NAME] = json.dumps(meta).encode()
        sidecar_path(path).write_text(json.dumps(meta))
    rewrite_zip(path, repl)


# ---------------------------------------------------------------------- the payload is live
def test_the_payload_runs_when_unpickled(tmp_path):
    """Control: the payload really writes its marker when something unpickles it."""
    marker = tmp_path / "marker"
    pickle.loads(base64.b64decode(payload_b64(marker)))
    assert marker.read_text() == "pwned"


# ---------------------------------------------------------------------- nfair's own zips
def test_saved_model_has_weights_hashes_and_loads_safely(tiny):
    meta = read_sidecar(tiny)
    assert weights_path(tiny).is_file() and meta["policy"] == "MlpPolicy"
    pol = load_policy(tiny)
    assert pol.weights_sha256 == meta["weights_sha256"] == weights_sha256(pol.model.policy.state_dict())
    assert pol.model.nfair_weights_source == str(weights_path(tiny))  # the safetensors file is preferred
    from safetensors import safe_open

    with safe_open(str(weights_path(tiny)), "pt") as f:
        header = f.metadata()
    assert header["weights_sha256"] == meta["weights_sha256"] and json.loads(header["nfair_meta"])["algo"] == "ppo"


def test_payload_in_a_new_data_entry_is_refused(tiny, tmp_path):
    marker = tmp_path / "marker"
    z = copy_model(tiny, tmp_path / "m")
    edit_data(z, lambda d: d.update(evil={":type:": "<class 'x'>", ":serialized:": payload_b64(marker)}),
              update_hash=True)
    with pytest.raises(UnsafeModelError, match="data entry 'evil' is serialized code"):
        load_policy(z)
    assert not marker.exists()


@pytest.mark.parametrize("key", SERIALIZED_KEYS)
def test_payload_in_a_serialized_entry_is_refused_or_never_read(tiny, tmp_path, key):
    """A changed entry fails the data hash; with the hash updated too, the entry is rebuilt, never read."""
    marker = tmp_path / "marker"
    z = copy_model(tiny, tmp_path / "m")
    with zipfile.ZipFile(z) as zf:
        assert ":serialized:" in json.loads(zf.read("data"))[key]  # the key is one of the zip's pickles

    def poison(d):
        d[key][":serialized:"] = payload_b64(marker)

    edit_data(z, poison)
    with pytest.raises(ValueError, match="'data' entry was changed after nfair saved it"):
        load_policy(z)
    assert not marker.exists()
    edit_data(z, lambda d: None, update_hash=True)  # the attacker also rewrites data_sha256
    pol = load_policy(z)
    assert not marker.exists()
    assert pol.weights_sha256 == read_sidecar(tiny)["weights_sha256"]


@pytest.mark.parametrize("entry", ["policy.optimizer.pth", "pytorch_variables.pth", "policy.pth"])
def test_pth_with_a_pickled_global_is_refused(tiny, tmp_path, entry):
    marker = tmp_path / "marker"
    z = copy_model(tiny, tmp_path / "m", with_weights=entry != "policy.pth")  # else policy.pth is not read
    buf = io.BytesIO()
    torch.save({"state": Payload(marker)}, buf)
    rewrite_zip(z, {entry: buf.getvalue()})
    with pytest.raises(UnsafeModelError, match=rf"{entry}: refused, not plain weights.*pickled global exec"):
        load_policy(z)
    assert not marker.exists()


def _perturbed(state: dict) -> dict:
    out = {k: v.clone() for k, v in state.items()}
    k = next(k for k, v in out.items() if v.dtype == torch.float32 and v.numel() > 1)
    out[k].view(-1)[0] += 1e-3
    return out


def test_changed_weights_are_an_error(tiny, tmp_path):
    from safetensors.torch import load_file, save_file

    z = copy_model(tiny, tmp_path / "st")  # changed safetensors
    save_file(_perturbed(load_file(str(weights_path(z)))), str(weights_path(z)))
    with pytest.raises(ValueError, match="policy weights were changed"):
        load_policy(z)
    z = copy_model(tiny, tmp_path / "pth", with_weights=False)  # changed policy.pth, no safetensors
    with zipfile.ZipFile(z) as zf:
        state = torch.load(io.BytesIO(zf.read("policy.pth")), weights_only=True)
    buf = io.BytesIO()
    torch.save(_perturbed(state), buf)
    rewrite_zip(z, {"policy.pth": buf.getvalue()})
    with pytest.raises(ValueError, match="policy weights were changed"):
        load_policy(z)


def test_zip_without_safetensors_loads_the_same_weights(tiny, tmp_path):
    z = copy_model(tiny, tmp_path / "m", with_weights=False)
    a, b = load_policy(z), load_policy(tiny)
    assert a.model.nfair_weights_source.endswith("policy.pth") and a.weights_sha256 == b.weights_sha256


def test_module_reference_in_metadata_is_not_imported(tiny, tmp_path):
    z = copy_model(tiny, tmp_path / "m")
    meta = read_sidecar(z)
    meta.update(residual=True, reference="antigravity:Fly")  # importing it would open a browser
    rewrite_zip(z, {META_NAME: json.dumps(meta).encode()})
    sidecar_path(z).write_text(json.dumps(meta))
    with pytest.raises(UnsafeModelError, match="reference policy 'antigravity:Fly'"):
        load_policy(z)
    assert "antigravity" not in sys.modules


# ---------------------------------------------------------------------- foreign zips
@pytest.fixture(scope="session")
def foreign(tiny, tmp_path_factory):
    """A plain SB3 save of the tiny model (no nfair metadata)."""
    model, _ = load_sb3_model(tiny)
    p = tmp_path_factory.mktemp("foreign") / "sb3.zip"
    model.save(str(p))
    return p


def test_foreign_zip_needs_trust_code(foreign):
    with pytest.raises(UnsafeModelError, match="not saved by nfair.*trust_code=True"):
        load_policy(foreign)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pol = load_policy(foreign, trust_code=True)
    trust = [w for w in caught if str(w.message) == TRUST_WARNING]
    assert len(trust) == 1 and pol.meta["foreign"] is True and len(pol.weights_sha256) == 64


def test_cli_refuses_a_foreign_zip_unless_trusted(foreign, tmp_path):
    cmd = [sys.executable, "-m", "training.cli", "evaluate", "--policy", str(foreign), "--scenario", "random_atc",
           "--n-aircraft", "3", "--episodes", "1", "--substeps", "10"]
    env = {"PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"}
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert r.returncode == 2 and "--trust-model-code" in r.stderr
    r = subprocess.run([*cmd, "--trust-model-code", "--out", str(tmp_path / "ev")], capture_output=True, text=True,
                       cwd=ROOT, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("trust_code=True (--trust-model-code)") == 1
    prov = json.loads((tmp_path / "ev" / "results.json").read_text())["provenance"]
    assert len(prov["model_sha256"]) == 64 and prov["nfair_version"]


# ---------------------------------------------------------------------- provenance and resume
def test_results_record_the_model_hash(tiny, tmp_path):
    from training.evaluate import evaluate
    from training.scoreboard import scoreboard

    res = evaluate(str(tiny), "random_atc", 1, 0, tmp_path / "a", {"n_aircraft": 3}, progress=False)
    nf = evaluate("nf", "random_atc", 1, 0, tmp_path / "nf", {"n_aircraft": 3}, progress=False)
    sha = read_sidecar(tiny)["weights_sha256"]
    on_disk = json.loads((tmp_path / "a" / "results.json").read_text())["provenance"]
    assert on_disk == res["provenance"] and on_disk["model_sha256"] == sha
    assert nf["provenance"]["model_sha256"] is None
    git = on_disk["git_commit"]
    assert git is None or len(git.split("+")[0]) == 40
    md = scoreboard([tmp_path / "a", tmp_path / "nf"], tmp_path / "sb")
    assert sha[:12] in md


def test_train_resumes_through_the_safe_loader(tmp_path, monkeypatch):
    """Resume loads the checkpoint without SB3's load (which would unpickle it)."""
    import stable_baselines3

    from training.train import train

    kw = dict(algo="ppo", scenario="random_atc", seed=5, out_dir=tmp_path / "r", n_envs=1,
              env_kwargs={"substeps": 10, "n_aircraft": 3}, eval_every=0, checkpoint_every=48, tensorboard=False,
              reference="nf", algo_kwargs=dict(n_steps=16, batch_size=48, n_epochs=1))
    train(timesteps=96, **kw)
    (tmp_path / "r" / "model.zip").unlink()  # resume from the latest checkpoint

    def refuse(*a, **k):
        raise AssertionError("SB3's unpickling load was called")

    monkeypatch.setattr(stable_baselines3.PPO, "load", classmethod(refuse))
    res = train(timesteps=192, resume=True, **kw)
    assert res.num_timesteps >= 192 and res.model_path.is_file()
    assert read_sidecar(res.model_path)["weights_sha256"] == weights_sha256(res.model.policy.state_dict())


# ---------------------------------------------------------------------- the committed models
def _record_observations(pol, n: int = 1000) -> np.ndarray:
    """``n`` observations the model is asked to act on, recorded from episodes of its own scenario."""
    from training.models import make_env_from_meta

    seen: list[np.ndarray] = []
    predict = pol.model.predict

    def recording(obs, *a, **k):
        seen.append(np.array(obs, copy=True))
        return predict(obs, *a, **k)

    pol.model.predict = recording
    env = make_env_from_meta(pol.meta)
    for seed in range(50):  # bounded: each episode is truncated, and 1,000 rows come well before
        env.reset(seed=seed)
        pol.reset(env)
        for _ in range(int(env.scenario.max_steps) + 1):
            if not env.agents or sum(len(s) for s in seen) >= n:
                break
            env.step(pol.act(env))
        if sum(len(s) for s in seen) >= n:
            break
    pol.model.predict = predict
    obs = np.concatenate(seen)[:n]
    assert len(obs) == n
    return obs


@pytest.mark.parametrize("rel", COMMITTED)
def test_committed_model_loads_safely_and_acts_like_sb3_load(rel):
    from training.models import algo_class

    torch.set_num_threads(1)
    path = ROOT / rel
    meta = read_sidecar(path, warn=False)
    assert weights_path(path).is_file() and meta.get("weights_sha256") and meta.get("data_sha256")
    pol = load_policy(path)
    assert pol.model.nfair_weights_source == str(weights_path(path))
    obs = _record_observations(pol)
    trusted = algo_class(meta["algo"]).load(str(path), device="cpu")  # SB3's own load: committed, trusted files
    a, _ = pol.model.predict(obs, deterministic=True)
    b, _ = trusted.predict(obs, deterministic=True)
    assert a.dtype == b.dtype and np.array_equal(a, b)
    assert weights_sha256(trusted.policy.state_dict()) == pol.weights_sha256
