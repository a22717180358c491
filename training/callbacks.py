"""The SB3 callbacks of a training run: periodic checkpoints and evaluations, a progress bar,
and the count of timesteps the parameters were trained on (what a checkpoint records).

:func:`sb3_callbacks` returns the classes (SB3 is imported on first use).
"""

from __future__ import annotations


def sb3_callbacks() -> tuple[type, type, type, type]:
    """The callback classes of a run: ``(CheckpointCb, EvalCb, TqdmCb, TrainedStepsCb)``.

    Built on first use, so that importing :mod:`training` does not import SB3.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class _Periodic(BaseCallback):
        """Fires ``fire()`` when num_timesteps crosses a multiple of ``every``.

        On-policy algorithms check at rollout start (right after the update, so the saved or
        evaluated parameters include all data counted); off-policy ones after every step.
        """

        def __init__(self, every: int) -> None:
            super().__init__()
            self.every = int(every)
            self.next_at = 0

        def _init_callback(self) -> None:
            # the model's count, not the callback's (still 0 here): a resumed run must not
            # fire at once for the steps done before the interruption
            self.next_at = (int(self.model.num_timesteps) // self.every + 1) * self.every

        def _maybe(self) -> None:
            if self.num_timesteps >= self.next_at:
                self.fire()
                self.next_at = (self.num_timesteps // self.every + 1) * self.every

        def _on_rollout_start(self) -> None:
            if self._on_policy():
                self._maybe()

        def _on_step(self) -> bool:
            if not self._on_policy():
                self._maybe()
            return True

        def _on_policy(self) -> bool:
            from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

            return isinstance(self.model, OnPolicyAlgorithm)

        def fire(self) -> None:  # pragma: no cover - overridden
            raise NotImplementedError

    class TrainedStepsCb(BaseCallback):
        """Tracks how many timesteps the parameters have been trained on.

        PPO collects a rollout, then trains on it: a rollout interrupted half-way was never
        trained on, so the trained count is the count at the last rollout start. Off-policy
        algorithms train as they go from their replay buffer, but SB3 stores a step's
        transition only after the callbacks of that step: the count excludes the current
        step (an interruption between storing and the next step undercounts by one env step).
        """

        def __init__(self) -> None:
            super().__init__()
            self.trained = 0

        def _init_callback(self) -> None:
            self.trained = int(self.model.num_timesteps)

        def _on_rollout_start(self) -> None:
            self.trained = int(self.model.num_timesteps)

        def _on_step(self) -> bool:
            from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

            if not isinstance(self.model, OnPolicyAlgorithm):
                self.trained = int(self.model.num_timesteps) - int(self.model.n_envs)
            return True

    class CheckpointCb(_Periodic):
        def __init__(self, every: int, saver) -> None:
            super().__init__(every)
            self.saver = saver

        def fire(self) -> None:
            self.saver()

    class EvalCb(_Periodic):
        def __init__(self, every: int, evaluator) -> None:
            super().__init__(every)
            self.evaluator = evaluator

        def fire(self) -> None:
            rec = self.evaluator()
            for k, v in rec["policy"].items():
                if isinstance(v, (int, float)) and v is not None:
                    self.logger.record(f"eval/{k}", v)
            for k, v in (rec.get("reference") or {}).items():
                if isinstance(v, (int, float)) and v is not None:
                    self.logger.record(f"eval/reference_{k}", v)

    class TqdmCb(BaseCallback):
        """A plain tqdm progress bar (SB3's own needs ``rich``)."""

        def __init__(self, total: int) -> None:
            super().__init__()
            self.total = int(total)
            self.bar = None

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=self.total,
                initial=min(self.num_timesteps, self.total),
                unit="step",
                dynamic_ncols=True,
                smoothing=0.05,
            )

        def _on_step(self) -> bool:
            if self.bar is not None and self.n_calls % 20 == 0:
                self.bar.update(min(self.num_timesteps, self.total) - self.bar.n)
            return True

        def close(self) -> None:
            if self.bar is not None:
                self.bar.n = min(self.num_timesteps, self.total)
                self.bar.close()
                self.bar = None

        def _on_training_end(self) -> None:
            self.close()

    return CheckpointCb, EvalCb, TqdmCb, TrainedStepsCb
