"""nfair as BenchMARL tasks: one task per registered scenario, ``task=nfair/<scenario>``.

>>> from benchmarl.algorithms import MappoConfig
>>> from benchmarl.experiment import Experiment, ExperimentConfig
>>> from benchmarl.models import MlpConfig
>>> from nfair_env.benchmarl import NfairTask
>>> task = NfairTask.HEAD_ON_ATC.get_from_yaml()         # conf/task/nfair/head_on_atc.yaml
>>> Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
...            critic_model_config=MlpConfig.get_from_yaml(), seed=0, config=ExperimentConfig.get_from_yaml()).run()

From the shell (BenchMARL's hydra command line): ``python -m nfair_env.benchmarl.run
task=nfair/head_on_atc algorithm=mappo`` (:mod:`nfair_env.benchmarl.run`).

What BenchMARL sees (the env is :class:`~nfair_env.wrappers.torchrl.NfairTorchRLVectorEnv`,
B copies in one batched simulator, never a ``SerialEnv``):

* one group ``"aircraft"`` of N agents; continuous actions (N, 3) in [-1, 1];
* observation spec: ``("aircraft", "observation")`` (N, obs_dim) only. The env's
  ``("aircraft", "mask")`` (aircraft still flying) stays in the data but out of the spec
  (BenchMARL's MLPs would take it as an input);
* state spec: ``"state"`` (N * 13,), the global state, which MAPPO's and MASAC's critics take;
* info spec: ``("aircraft", "info")``, the per-step safety metrics
  (:data:`~nfair_env.wrappers.torchrl.INFO_KEYS`: LoS share, arrived, collided,
  left_workspace, outcome), logged by BenchMARL as ``collection/aircraft/info/<key>``
  (means over every agent-step of the batch, padding included);
* :meth:`NfairTaskClass.log_info` adds ``collection/nfair/*``: the padding share, the LoS share
  of flying agent-steps, and the outcome rates of the aircraft that ended in the batch.

**Finished aircraft are padding.** BenchMARL's losses have no mask: an aircraft that arrived
(or collided) stays in the (N,) agent axis with zero observations and zero rewards until its
copy's episode ends, and those agent-steps enter the losses as ordinary samples.
``collection/nfair/padding_share`` measures their share in each batch (docs/benchmarl.md).

Specs are given unbatched (BenchMARL adds the copy axis itself). Importing this module imports
torch, torchrl and benchmarl (``pip install -e ".[benchmarl]"``).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from benchmarl.environments.common import Task, TaskClass
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import EnvBase

from ..scenarios import list_scenarios
from ..wrappers.torchrl import GROUP, NfairTorchRLVectorEnv
from .config import TASK_KEYS, NfairTaskConfig

__all__ = [
    "CONF_DIR",
    "ENV_NAME",
    "TASK_KEYS",
    "NfairTask",
    "NfairTaskClass",
    "NfairTaskConfig",
    "register",
    "task_yaml",
]

#: BenchMARL's environment name: tasks are ``nfair/<scenario>``.
ENV_NAME = "nfair"
#: The hydra config folder shipped in the package (``task/nfair/<scenario>.yaml``, ``config.yaml``).
CONF_DIR = Path(__file__).resolve().parent / "conf"


def task_yaml(scenario: str) -> Path:
    """The packaged YAML of the task for registered scenario ``scenario``."""
    return CONF_DIR / "task" / ENV_NAME / f"{scenario}.yaml"


class NfairTaskClass(TaskClass):
    """A BenchMARL task over nfair's batched TorchRL env (see the module docstring).

    ``config`` is a task YAML's dict (:class:`NfairTaskConfig` keys); ``name`` is the task's
    name (the scenario's, upper case, as BenchMARL's enums name tasks).
    """

    def __init__(self, name: str, config: dict[str, Any] | None) -> None:
        super().__init__(name, config)
        self.task_config = NfairTaskConfig.from_dict(self.config)

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device: Any) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("nfair tasks have continuous actions only (pick a continuous-action algorithm)")
        cfg = self.task_config
        scenario = cfg.scenario
        kwargs = copy.deepcopy(cfg.env_kwargs())
        return lambda: NfairTorchRLVectorEnv(scenario, num_envs=num_envs, return_state=True, safety_info=True,
                                             device=device, seed=seed, **kwargs)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return True

    def max_steps(self, env: EnvBase) -> int:
        """The evaluation rollout length: ``max_cycles``, else the longest episode limit of the
        env's copies (drawn at their first reset; the env is reset here if it was not)."""
        if self.task_config.max_cycles is not None:
            return self.task_config.max_cycles
        sim = env.venv.sim if hasattr(env, "venv") else env.base_env.venv.sim
        if not sim.is_reset:
            env.reset()
        return int(max(sim.max_steps_of(b) for b in range(sim.num_envs)))  # bounded: B copies

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return dict(env.group_map)

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        for key in ((GROUP, "mask"), (GROUP, "info"), "state"):
            if key in spec.keys(True):
                del spec[key]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        spec = env.full_observation_spec_unbatched
        if (GROUP, "info") not in spec.keys(True):
            return None
        return Composite({GROUP: Composite({"info": spec[(GROUP, "info")].clone()}, shape=spec[GROUP].shape)})

    def state_spec(self, env: EnvBase) -> Composite | None:
        spec = env.full_observation_spec_unbatched
        return Composite({"state": spec["state"].clone()}) if "state" in spec.keys() else None  # noqa: SIM118 (a Composite spec)

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    @staticmethod
    def env_name() -> str:
        return ENV_NAME

    @staticmethod
    def log_info(batch: TensorDictBase) -> dict[str, float]:
        """Batch-level safety and padding numbers (``collection/nfair/<name>``).

        ``padding_share``: share of the batch's agent-steps whose aircraft had finished before
        the step (they train as padding); ``los_share``: LoS share of the flying agent-steps;
        ``ended``: aircraft that ended in the batch; ``arrival_rate`` / ``collision_rate`` /
        ``left_workspace_rate`` / ``truncation_rate``: shares of those (NaN when none ended).
        """
        flying = batch.get((GROUP, "mask")).to(torch.float32)
        info = batch.get(("next", GROUP, "info"))
        n_flying = float(flying.sum())
        outcome = info.get("outcome")
        ended = float((outcome > 0).sum())
        nan = float("nan")
        out = {"padding_share": 1.0 - float(flying.mean()),
               "los_share": float(info.get("los").squeeze(-1).mul(flying).sum()) / n_flying if n_flying else nan,
               "ended": ended}
        for name, code in (("arrival_rate", 1), ("collision_rate", 2), ("left_workspace_rate", 3),
                           ("truncation_rate", 4)):
            out[name] = float((outcome == code).sum()) / ended if ended else nan
        return {f"collection/{ENV_NAME}/{k}": v for k, v in out.items()}


class _NfairTaskBase(Task):
    """Members: one per registered scenario (``NfairTask.PAPER5`` -> ``nfair/paper5``)."""

    @staticmethod
    def associated_class():
        return NfairTaskClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """Load the task from its packaged YAML (or from ``path``)."""
        from benchmarl.utils import _read_yaml_config

        config = _read_yaml_config(str(task_yaml(self.name.lower()) if path is None else path))
        return self.get_task(config=config)


#: The BenchMARL task enum: one member per registered scenario, named as the scenario in upper case.
NfairTask = _NfairTaskBase("NfairTask", [name.upper() for name in list_scenarios()])


def register() -> None:
    """Add ``nfair/<scenario>`` for every member of :data:`NfairTask` to BenchMARL's task registry
    (``benchmarl.environments.task_config_registry``, what its hydra loader looks tasks up in)."""
    from benchmarl.environments import task_config_registry

    for task in NfairTask:  # bounded: the registered scenarios
        task_config_registry[f"{ENV_NAME}/{task.name.lower()}"] = task
