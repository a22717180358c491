"""Crash-safe runs: kills at the dangerous moments of a save, SIGTERM, and clean resumes.

The kills are exact, not timed: a subprocess trains with a write hook
(``nfair_env.fileio.set_write_hook``) that SIGKILLs it at a named stage of a named file's
atomic write. Every training is tiny (a few hundred timesteps).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from training.cli import main  # noqa: E402
from training.models import (META_NAME, IncompleteModelError, embedded_meta, is_complete_model, load_policy,  # noqa: E402
                             read_sidecar)
from training.train import list_checkpoints, train  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TINY_PPO = dict(n_steps=16, batch_size=40, n_epochs=2)  # one rollout = 16 * 5 aircraft = 80 timesteps
BASE = dict(algo="ppo", scenario="random_atc", seed=11, n_envs=1, env_kwargs={"substeps": 10}, eval_every=0,
            tensorboard=False, reference="direct", algo_kwargs=TINY_PPO, eval_episodes=1)

DRIVER = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    from nfair_env.fileio import set_write_hook
    from training.train import train
    out, stage, name, timesteps, algo = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5]

    def hook(st, path):
        if st == stage and Path(path).name == name:
            os.kill(os.getpid(), signal.SIGKILL)

    set_write_hook(hook)
    kw = (dict(algo_kwargs=dict(n_steps=16, batch_size=40, n_epochs=2)) if algo == "ppo" else
          dict(algo_kwargs=dict(buffer_size=2000, batch_size=32, learning_starts=20, gradient_steps=1),
               save_replay_buffer=True))
    train(algo=algo, scenario="random_atc", timesteps=timesteps, seed=11, out_dir=out, n_envs=1,
          env_kwargs={"substeps": 10}, eval_every=0, checkpoint_every=80, tensorboard=False, reference="direct",
          **kw)
    print("finished without being killed")
""")


def _killed_run(out: Path, stage: str, name: str, timesteps: int = 240, algo: str = "ppo") -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", DRIVER, str(out), stage, name, str(timesteps), algo], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, (proc.returncode, proc.stdout, proc.stderr[-2000:])


def _resume(out: Path, timesteps: int = 240, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = train(**{**BASE, **kw}, timesteps=timesteps, out_dir=out, checkpoint_every=80, resume=True)
    return res, [str(w.message) for w in caught]


def test_kill_after_zip_before_sidecar(tmp_path):
    out = tmp_path / "a"
    _killed_run(out, "after_replace", "step_160.zip")
    ck = out / "checkpoints"
    assert (ck / "step_160.zip").is_file() and not (ck / "step_160.json").exists()
    # the zip carries its metadata: listed, loadable, with a report of the missing sidecar
    assert [n for n, _ in list_checkpoints(out)] == [80, 160]
    with pytest.warns(UserWarning, match="sidecar step_160.json missing"):
        meta = read_sidecar(ck / "step_160.zip")
    assert meta["num_timesteps"] == 160 and meta["algo"] == "ppo"
    with pytest.warns(UserWarning):
        assert load_policy(ck / "step_160.zip").meta["num_timesteps"] == 160
    res, _ = _resume(out)
    assert not res.interrupted and res.num_timesteps == 240
    assert read_sidecar(out / "model.zip")["num_timesteps"] == 240


def test_kill_before_zip_rename_leaves_no_checkpoint(tmp_path):
    out = tmp_path / "b"
    _killed_run(out, "before_replace", "step_160.zip")
    ck = out / "checkpoints"
    assert not (ck / "step_160.zip").exists() and any(p.name.startswith(".step_160.zip.") for p in ck.iterdir())
    assert [n for n, _ in list_checkpoints(out)] == [80]

    class Start(BaseCallback):
        def _on_training_start(self) -> None:
            self.start = self.model.num_timesteps

        def _on_step(self) -> bool:
            return True

    rec = Start()
    res, _ = _resume(out, callbacks=[rec])
    assert rec.start == 80 and res.num_timesteps == 240
    assert not any(p.name.startswith(".step_") for p in ck.iterdir())  # the stale temporary is gone


def test_kill_between_final_model_and_sidecar_then_evaluate_and_select(tmp_path, capsys):
    out = tmp_path / "c"
    _killed_run(out, "before_replace", "model.json", timesteps=160)
    assert (out / "model.zip").is_file() and not (out / "model.json").exists()
    assert is_complete_model(out / "model.zip")
    with pytest.warns(UserWarning, match="sidecar"):
        code = main(["evaluate", "--policy", str(out / "model.zip"), "--scenario", "head_on_atc", "--episodes", "1",
                     "--out", str(tmp_path / "ev")])
    assert code == 0 and json.loads((tmp_path / "ev" / "results.json").read_text())["summary"]
    from training.select import select_best

    with pytest.warns(UserWarning):
        sel = select_best(out, suite="encounters-atc", progress=False)
    assert "model.zip" in [c["model"] for c in sel["candidates"]]
    assert read_sidecar(out / "best_model.zip", warn=False)["algo"] == "ppo"
    assert (out / "best_model.json").is_file()


def _legacy_copy(src: Path, dst: Path) -> None:
    """A zip as the previous version wrote it (no embedded metadata) and without its sidecar."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.namelist():
            if item != META_NAME:
                zout.writestr(item, zin.read(item))


def test_incomplete_and_truncated_models_are_skipped_and_reported(tmp_path, capsys):
    out = tmp_path / "d"
    train(**BASE, timesteps=160, out_dir=out, checkpoint_every=80)
    ck = out / "checkpoints"
    _legacy_copy(out / "model.zip", ck / "step_240.zip")  # a kill of the old writer: zip, no sidecar
    assert embedded_meta(ck / "step_240.zip") is None
    with pytest.raises(IncompleteModelError, match="incomplete model"):
        read_sidecar(ck / "step_240.zip")
    data = (ck / "step_80.zip").read_bytes()
    (ck / "step_320.zip").write_bytes(data[: len(data) // 2])  # truncated ...
    (ck / "step_320.json").write_text(json.dumps(read_sidecar(ck / "step_80.zip")))  # ... with a sidecar
    with pytest.warns(UserWarning, match="incomplete checkpoint"):
        assert [n for n, _ in list_checkpoints(out)] == [80]
    for bad, match in ((ck / "step_240.zip", "incomplete model"), (ck / "step_320.zip", "not a readable model zip")):
        assert main(["evaluate", "--policy", str(bad), "--scenario", "head_on_atc", "--episodes", "1"]) == 2
        err = capsys.readouterr().err.strip()
        assert match in err and len(err.splitlines()) == 1 and "Traceback" not in err
    # a zip without model.json that SB3 cannot read either
    (ck / "junk.zip").write_bytes(b"PK\x05\x06" + b"\0" * 18)
    assert main(["evaluate", "--policy", str(ck / "junk.zip"), "--scenario", "head_on", "--episodes", "1"]) == 2
    assert "junk.zip" in capsys.readouterr().err
    # resume picks the newest complete checkpoint (the final model, 160) and skips the rest
    res, msgs = _resume(out, timesteps=240)
    assert res.num_timesteps == 240 and any("incomplete checkpoint" in m for m in msgs)
    # a newer checkpoint whose (old-style) sidecar lacks what a resume needs: a clear error
    _legacy_copy(out / "model.zip", ck / "step_480.zip")
    (ck / "step_480.json").write_text(json.dumps({"algo": "ppo", "num_timesteps": 480}))
    with pytest.raises(ValueError, match="incomplete metadata"):
        _resume(out, timesteps=600)


class _KillAt(BaseCallback):
    """Sends a signal (SIGTERM) or raises KeyboardInterrupt at ``at`` timesteps, mid-rollout."""

    def __init__(self, at: int, sig: int | None) -> None:
        super().__init__()
        self.at, self.sig, self.done = at, sig, False

    def _on_step(self) -> bool:
        if not self.done and self.num_timesteps >= self.at:
            self.done = True
            if self.sig is None:
                raise KeyboardInterrupt
            os.kill(os.getpid(), self.sig)
        return True


@pytest.mark.parametrize("sig", [signal.SIGTERM, None])
def test_sigterm_saves_like_ctrl_c_and_counts_only_trained_steps(tmp_path, sig):
    out = tmp_path / "e"
    before = signal.getsignal(signal.SIGTERM)
    # 200 lies mid-way through the third rollout (160..240): those 40 steps were never trained on
    res = train(**{**BASE, "eval_every": 80}, timesteps=400, out_dir=out, checkpoint_every=80,
                callbacks=[_KillAt(200, sig)])
    assert signal.getsignal(signal.SIGTERM) == before  # the handler is restored
    assert res.interrupted and res.num_timesteps == 160 and res.checkpoint.name == "step_160.zip"
    assert [n for n, _ in list_checkpoints(out)] == [80, 160]
    assert read_sidecar(out / "checkpoints" / "step_160.zip")["num_timesteps"] == 160
    evals_before = [json.loads(x)["timesteps"] for x in (out / "eval_log.jsonl").read_text().splitlines()]
    assert evals_before == [80, 160]

    class Seen(BaseCallback):
        def _on_training_start(self) -> None:
            self.start = self.model.num_timesteps

        def _on_step(self) -> bool:
            return True

    rec = Seen()
    res2 = train(**{**BASE, "eval_every": 80}, timesteps=400, out_dir=out, checkpoint_every=80, resume=True,
                 callbacks=[rec])
    assert rec.start == 160 and res2.num_timesteps == 400
    evals = [json.loads(x)["timesteps"] for x in (out / "eval_log.jsonl").read_text().splitlines()]
    # no evaluation at once on resume (160 again), then every 80, and the final one at the end
    assert evals == [80, 160, 240, 320, 400], evals
    assert [n for n, _ in list_checkpoints(out)] == [80, 160, 240, 320]


def test_sac_resume_keeps_its_replay_buffer(tmp_path):
    out = tmp_path / "sac"
    sac = dict(buffer_size=2000, batch_size=32, learning_starts=20, gradient_steps=1, train_freq=1)
    kw = {**BASE, "algo": "sac", "algo_kwargs": sac, "save_replay_buffer": True}
    res = train(**kw, timesteps=200, out_dir=out, checkpoint_every=50, callbacks=[_KillAt(120, None)])
    # killed in the callbacks of the step that reached 120: its transition (5 aircraft-steps)
    # was not stored yet, so 115 trained-on steps, 23 buffer rows (one per env step)
    assert res.interrupted and res.num_timesteps == 115
    ck = out / "checkpoints"
    assert [p.name for p in ck.glob("replay_buffer*.pkl")] == ["replay_buffer_115.pkl"]
    saved_size = res.model.replay_buffer.size()
    assert saved_size == 115 // 5
    saved_obs = np.array(res.model.replay_buffer.observations[:saved_size])

    class Buf(BaseCallback):
        def _on_training_start(self) -> None:
            self.size = self.model.replay_buffer.size()
            self.obs = np.array(self.model.replay_buffer.observations[: self.size])
            self.params = {k: v.clone() for k, v in self.model.policy.state_dict().items()}

        def _on_step(self) -> bool:
            return True

    rec = Buf()
    res2 = train(**kw, timesteps=200, out_dir=out, checkpoint_every=50, resume=True, callbacks=[rec])
    assert rec.size == saved_size and np.array_equal(rec.obs, saved_obs)
    saved = load_policy(ck / "step_115.zip").model.policy.state_dict()
    assert all(torch.equal(saved[k], rec.params[k]) for k in saved)
    assert res2.num_timesteps >= 200 and res2.model.replay_buffer.size() > saved_size


def test_sac_kill_between_replay_buffer_and_checkpoint(tmp_path):
    """SAC saves the buffer first: a kill right after it leaves the previous checkpoint with
    its own buffer, which the resume loads (the orphan newer buffer is not used)."""
    out = tmp_path / "sac_kill"
    _killed_run(out, "after_replace", "replay_buffer_155.pkl", timesteps=240, algo="sac")
    ck = out / "checkpoints"
    assert [n for n, _ in list_checkpoints(out)] == [75]  # SAC checkpoints count stored steps (see TrainedStepsCb)
    assert sorted(p.name for p in ck.glob("replay_buffer*.pkl")) == ["replay_buffer_155.pkl", "replay_buffer_75.pkl"]

    class Buf(BaseCallback):
        def _on_training_start(self) -> None:
            self.size = self.model.replay_buffer.size()

        def _on_step(self) -> bool:
            return True

    rec = Buf()
    sac = dict(buffer_size=2000, batch_size=32, learning_starts=20, gradient_steps=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = train(**{**BASE, "algo": "sac", "algo_kwargs": sac}, timesteps=240, out_dir=out, checkpoint_every=80,
                    resume=True, save_replay_buffer=True, callbacks=[rec])
    assert rec.size == 75 // 5 and res.num_timesteps >= 240
    assert [p.name for p in ck.glob("replay_buffer*.pkl")] != []
