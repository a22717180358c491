"""The attention policy over the neighbours in sensing range (training/attention.py).

The extractor reads the observation as a set: permuting the neighbour blocks, or padding with
an absent block, leaves its features unchanged; absent neighbours get no weight; no neighbour
at all pools to zero, without NaN. A model trained with it goes through the safe loader
(nothing unpickled) and acts identically after the round trip.
"""

from __future__ import annotations

import base64
import hashlib
import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402
from gymnasium import spaces  # noqa: E402

from nfair_env.observations import NEIGHBOUR_DIM, OWN_DIM  # noqa: E402
from nfair_env.validation import InputError  # noqa: E402
from training.attention import NeighbourAttention, extractor_class, policy_kwargs_for  # noqa: E402

torch.set_num_threads(1)

FLOW_ENV = {
    "substeps": 1,
    "density": 60.0,
    "radius": 60 * 1852.0,
    "duration": 600.0,
    "warmup": 100.0,
    "flight_levels": [300],
    "speed_spread": 0.2,
    "slots": 16,
    "n_neighbours": 16,
    "sensing_radius": 25 * 1852.0,
}


def box(k: int, extra: int = 0) -> spaces.Box:
    return spaces.Box(-10.0, 10.0, (OWN_DIM + k * NEIGHBOUR_DIM + extra,), np.float32)


def make_obs(rng: np.random.Generator, b: int, k: int, present: np.ndarray, extra: int = 0) -> np.ndarray:
    """(b, D) observations in the env's layout: neighbour blocks with their flag, absent ones all zero."""
    obs = rng.normal(size=(b, OWN_DIM + k * NEIGHBOUR_DIM + extra)).astype(np.float32)
    blocks = obs[:, OWN_DIM : OWN_DIM + k * NEIGHBOUR_DIM].reshape(b, k, NEIGHBOUR_DIM)
    blocks[..., 7] = 1.0
    blocks *= present[..., None]
    return obs


def extractor(k: int, extra: int = 0, seed: int = 0, **kw) -> NeighbourAttention:
    torch.manual_seed(seed)
    return NeighbourAttention(box(k, extra), n_neighbours=k, **kw).eval()


def features(ex: NeighbourAttention, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return ex(torch.as_tensor(obs)).numpy()


def test_permuting_neighbour_blocks_leaves_the_features_unchanged():
    rng = np.random.default_rng(0)
    k, b = 6, 32
    present = rng.random((b, k)) < 0.6
    obs = make_obs(rng, b, k, present, extra=3)
    ex = extractor(k, extra=3)
    ref = features(ex, obs)
    assert ref.shape == (b, ex.features_dim) == (b, 2 * 64 + 1)
    for trial in range(5):
        perm = np.random.default_rng(trial + 1).permutation(k)
        blocks = obs[:, OWN_DIM : OWN_DIM + k * NEIGHBOUR_DIM].reshape(b, k, NEIGHBOUR_DIM)
        shuffled = obs.copy()
        shuffled[:, OWN_DIM : OWN_DIM + k * NEIGHBOUR_DIM] = blocks[:, perm].reshape(b, -1)
        np.testing.assert_allclose(features(ex, shuffled), ref, rtol=0, atol=1e-6)


def test_an_absent_padded_block_changes_nothing():
    """The same weights read K and K + 1 blocks (no K in their shapes); an absent extra block adds nothing."""
    rng = np.random.default_rng(1)
    k, b = 5, 16
    obs = make_obs(rng, b, k, rng.random((b, k)) < 0.7, extra=2)
    small, big = extractor(k, extra=2), extractor(k + 1, extra=2, seed=9)
    big.load_state_dict(small.state_dict())
    end = OWN_DIM + k * NEIGHBOUR_DIM
    padded = np.concatenate([obs[:, :end], np.zeros((b, NEIGHBOUR_DIM), np.float32), obs[:, end:]], axis=1)
    np.testing.assert_allclose(features(big, padded), features(small, obs), rtol=0, atol=1e-6)
    # absent blocks anywhere among the present ones: the same
    moved = padded.copy()
    moved[:, OWN_DIM : OWN_DIM + NEIGHBOUR_DIM] = 0.0
    moved[:, OWN_DIM + NEIGHBOUR_DIM : end + NEIGHBOUR_DIM] = obs[:, OWN_DIM:end]
    np.testing.assert_allclose(features(big, moved), features(small, obs), rtol=0, atol=1e-6)


def test_no_neighbour_pools_to_zero_without_nan():
    rng = np.random.default_rng(2)
    k, b, d = 4, 8, 32
    ex = extractor(k, embed_dim=d, n_heads=2)
    none = make_obs(rng, b, k, np.zeros((b, k), bool))
    f = features(ex, none)
    assert np.isfinite(f).all()
    np.testing.assert_array_equal(f[:, d:], 0.0)  # pooled part and the count log(1 + 0)
    dead = np.zeros((3, none.shape[1]), np.float32)  # an empty slot's row is all zero
    assert np.isfinite(features(ex, dead)).all()
    zero_k = extractor(0, embed_dim=d, n_heads=2)  # K = 0: no tokens at all
    assert np.isfinite(features(zero_k, none[:, :OWN_DIM])).all()
    # gradients stay finite too
    x = torch.as_tensor(none, dtype=torch.float32).requires_grad_(True)
    ex.train()
    ex(x).sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in ex.parameters() if p.grad is not None)


def test_weights_cover_the_present_neighbours_only():
    rng = np.random.default_rng(3)
    k, b = 7, 20
    present = rng.random((b, k)) < 0.5
    present[0] = False
    obs = make_obs(rng, b, k, present)
    ex = extractor(k, n_heads=4)
    with torch.no_grad():
        a = ex.weights(torch.as_tensor(obs)).numpy()  # (B, H, K)
    assert a.shape == (b, 4, k)
    np.testing.assert_array_equal(a[~np.broadcast_to(present[:, None, :], a.shape)], 0.0)
    some = present.any(axis=1)
    np.testing.assert_allclose(a[some].sum(-1), 1.0, atol=1e-6)
    np.testing.assert_array_equal(a[~some], 0.0)
    # the count feature: log(1 + number present)
    np.testing.assert_allclose(features(ex, obs)[:, -1], np.log1p(present.sum(1)), atol=1e-6)


def test_equals_plain_multi_head_attention_over_the_present_neighbours():
    """The folded computation is softmax(q.k / sqrt(d_h)) v per head over the present tokens only."""
    rng = np.random.default_rng(5)
    k, b, d, h = 5, 6, 16, 4
    present = rng.random((b, k)) < 0.7
    present[0] = True
    obs = make_obs(rng, b, k, present)
    ex = extractor(k, embed_dim=d, n_heads=h)
    x = torch.as_tensor(obs)
    with torch.no_grad():
        got = ex(x)
        own, tokens, mask = ex.split(x)
        e_own, e_tok = ex.own(own), ex.token(tokens)
        for i in range(b):  # bounded: 6 rows
            keep = mask[i]
            if not keep.any():
                continue
            q = ex.q(e_own[i]).reshape(h, d // h)
            keys = ex.k(e_tok[i, keep]).reshape(-1, h, d // h)
            vals = ex.v(e_tok[i, keep]).reshape(-1, h, d // h)
            a = torch.softmax(torch.einsum("hj,khj->hk", q, keys) / np.sqrt(d // h), dim=-1)
            pooled = ex.out(torch.einsum("hk,khj->hj", a, vals).reshape(d))
            np.testing.assert_allclose(got[i, d : 2 * d].numpy(), pooled.numpy(), atol=1e-5)


def test_hook_features_are_read_as_ownship_features():
    """A hook's appended entries (residual action, schedule features) feed the ownship embedding."""
    rng = np.random.default_rng(4)
    k, b = 3, 4
    obs = make_obs(rng, b, k, np.ones((b, k), bool), extra=5)
    ex = extractor(k, extra=5)
    own, tokens, mask = ex.split(torch.as_tensor(obs))
    assert own.shape == (b, OWN_DIM + 5) and tokens.shape == (b, k, NEIGHBOUR_DIM) and bool(mask.all())
    np.testing.assert_array_equal(own[:, OWN_DIM:].numpy(), obs[:, -5:])
    changed = obs.copy()
    changed[:, -1] += 1.0
    assert not np.allclose(features(ex, changed)[:, :64], features(ex, obs)[:, :64])


def test_bad_settings_raise_naming_the_field():
    with pytest.raises(InputError, match="features_extractor"):
        extractor_class("transformer")
    with pytest.raises(InputError, match="embed_dim"):
        NeighbourAttention(box(2), n_neighbours=2, embed_dim=30, n_heads=4)
    with pytest.raises(InputError, match="n_neighbours"):
        NeighbourAttention(box(2), n_neighbours=3)
    from training.config import TrainConfig

    with pytest.raises(InputError, match="features_extractor"):
        TrainConfig(features_extractor="mlp")
    cfg = TrainConfig(features_extractor="attention")
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    sb3, recorded = policy_kwargs_for(
        "attention", {"net_arch": [64], "features_extractor_kwargs": {"n_heads": 2}}, OWN_DIM + 16 * NEIGHBOUR_DIM
    )
    assert sb3["features_extractor_class"] is NeighbourAttention
    assert recorded == {"net_arch": [64], "features_extractor_kwargs": {"n_heads": 2, "n_neighbours": 16}}
    json.dumps(recorded)  # what the metadata records is plain JSON


def test_env_observations_mask_matches_the_present_flags():
    """On flow traffic (dead rows included), the mask is the env's neighbour count and nothing is NaN."""
    from training.vec_env import NfairVecEnv

    venv = NfairVecEnv("flow", n_envs=1, env_kwargs=FLOW_ENV, seed=0)
    obs = venv.reset()
    for _ in range(40):  # bounded: 40 steps into the warm-up
        obs, *_ = venv.step(np.zeros((venv.num_envs, 3), np.float32))
    ex = extractor(16)
    _, _, mask = ex.split(torch.as_tensor(obs))
    flags = obs[:, OWN_DIM:].reshape(len(obs), 16, NEIGHBOUR_DIM)[..., 7]
    np.testing.assert_array_equal(mask.numpy(), flags > 0.5)
    assert mask.any() and np.isfinite(features(ex, obs)).all()
    venv.close()


# ---------------------------------------------------------------------- training, saving, loading
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A short PPO-from-scratch run with the attention extractor on flows, and 100 recorded observations."""
    from training.config import TrainConfig
    from training.train import train
    from training.vec_env import NfairVecEnv

    out = tmp_path_factory.mktemp("att") / "run"
    cfg = TrainConfig(
        scenario="flow",
        timesteps=300,
        seed=0,
        n_envs=1,
        env_kwargs=FLOW_ENV,
        eval_every=0,
        checkpoint_every=0,
        features_extractor="attention",
        policy_kwargs={"features_extractor_kwargs": {"embed_dim": 32, "n_heads": 2}},
        algo_kwargs={"n_steps": 20, "batch_size": 64, "n_epochs": 1},
    )
    res = train(cfg, out_dir=out, tensorboard=False)
    venv = NfairVecEnv("flow", n_envs=1, env_kwargs=FLOW_ENV, seed=5)
    rows = [venv.reset()]
    rng = np.random.default_rng(0)
    for _ in range(30):  # bounded
        o, *_ = venv.step(rng.uniform(-1, 1, (venv.num_envs, 3)).astype(np.float32))
        rows.append(o)
    venv.close()
    obs = np.concatenate(rows)
    live = obs[np.abs(obs).sum(1) > 0]
    recorded = np.concatenate([live[-90:], np.zeros((10, obs.shape[1]), np.float32)])  # 90 live, 10 dead (zero)
    assert len(recorded) == 100
    return res, recorded


def test_trained_model_saves_and_loads_safely_with_identical_actions(trained):
    from training.models import load_policy, load_sb3_model, read_sidecar

    res, obs = trained
    meta = read_sidecar(res.model_path)
    assert meta["features_extractor"] == "attention" and meta["config"]["features_extractor"] == "attention"
    assert meta["policy_kwargs"]["features_extractor_kwargs"] == {"embed_dim": 32, "n_heads": 2, "n_neighbours": 16}
    with zipfile.ZipFile(res.model_path) as zf:
        assert ":serialized:" in json.loads(zf.read("data"))["policy_kwargs"]  # what the safe loader rebuilds
    model, _ = load_sb3_model(res.model_path)  # no trust_code
    assert isinstance(model.policy.features_extractor, NeighbourAttention)
    want, _ = res.model.predict(obs, deterministic=True)
    got, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(got, want)
    assert np.isfinite(got).all()
    pol = load_policy(res.model_path)
    assert pol.weights_sha256 == meta["weights_sha256"]


class Payload:
    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('pwned')",))


def _poison(zip_path: Path, fn_data, fn_meta=None) -> None:
    """Rewrite the zip's data (and metadata) and record the new data hash, as a careful attacker would."""
    from training.models import META_NAME, sidecar_path

    with zipfile.ZipFile(zip_path) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    data, meta = json.loads(entries["data"]), json.loads(entries[META_NAME])
    fn_data(data)
    if fn_meta is not None:
        fn_meta(meta)
    entries["data"] = json.dumps(data, indent=4).encode()
    meta["data_sha256"] = hashlib.sha256(entries["data"]).hexdigest()
    entries[META_NAME] = json.dumps(meta).encode()
    sidecar_path(zip_path).write_text(json.dumps(meta))
    with zipfile.ZipFile(zip_path, "w") as zf:
        for name, raw in entries.items():
            zf.writestr(name, raw)


def _copy(src: Path, dst_dir: Path) -> Path:
    import shutil

    from training.models import sidecar_path
    from training.safe_load import weights_path

    dst_dir.mkdir(parents=True)
    dst = dst_dir / "model.zip"
    for a, b in ((src, dst), (sidecar_path(src), sidecar_path(dst)), (weights_path(src), weights_path(dst))):
        shutil.copyfile(a, b)
    return dst


def test_the_policy_kwargs_pickle_is_never_read(trained, tmp_path):
    from training.models import load_sb3_model
    from training.safe_load import UnsafeModelError

    res, obs = trained
    marker = tmp_path / "marker"
    payload = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    z = _copy(res.model_path, tmp_path / "a")
    _poison(z, lambda d: d["policy_kwargs"].update({":serialized:": payload}))
    model, _ = load_sb3_model(z)
    assert not marker.exists()
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], res.model.predict(obs, deterministic=True)[0]
    )
    z = _copy(res.model_path, tmp_path / "b")  # a name outside the allow-list
    _poison(z, lambda d: None, lambda m: m.update(features_extractor="os.system"))
    with pytest.raises(UnsafeModelError, match="features_extractor 'os.system'"):
        load_sb3_model(z)
    z = _copy(res.model_path, tmp_path / "c")  # serialized kwargs and no extractor named: refused
    _poison(z, lambda d: d["policy_kwargs"].update({":serialized:": payload}), lambda m: m.pop("features_extractor"))
    with pytest.raises(UnsafeModelError, match="'policy_kwargs' is serialized code"):
        load_sb3_model(z)
    z = _copy(res.model_path, tmp_path / "d")  # the zip names another class
    _poison(z, lambda d: d["policy_kwargs"].update(features_extractor_class="<class 'evil.Net'>"))
    with pytest.raises(InputError, match="policy_kwargs' differs"):
        load_sb3_model(z)
    assert not marker.exists()


def test_mvp_params_schedule_trains_with_attention(tmp_path):
    """The schedule's observation (env + choice one-hot + CPA features) feeds the same extractor."""
    from training.config import TrainConfig
    from training.models import load_sb3_model
    from training.schedule import SCHEDULE_REWARD_WEIGHTS
    from training.train import train

    env = {**FLOW_ENV, "slots": 8, "reward_weights": dict(SCHEDULE_REWARD_WEIGHTS)}
    cfg = TrainConfig(
        schedule="mvp-params",
        scenario="flow",
        timesteps=100,
        seed=0,
        n_envs=1,
        env_kwargs=env,
        decision_every=5,
        reference="mvp",
        eval_every=0,
        checkpoint_every=0,
        features_extractor="attention",
        policy_kwargs={"features_extractor_kwargs": {"embed_dim": 16, "n_heads": 2}},
        algo_kwargs={"n_steps": 16, "batch_size": 64, "n_epochs": 1},
    )
    res = train(cfg, out_dir=tmp_path / "sched", tensorboard=False)
    model, _ = load_sb3_model(res.model_path)
    ex = model.policy.features_extractor
    assert isinstance(ex, NeighbourAttention) and ex.n_neighbours == 16 and ex.extra > 0
