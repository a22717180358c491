"""BenchMARL's hydra command line with nfair's tasks:

    python -m nfair_env.benchmarl.run task=nfair/head_on_atc algorithm=mappo
    python -m nfair_env.benchmarl.run task=nfair/paper5 algorithm=ippo task.max_cycles=500 \\
        experiment.max_n_iters=10 experiment.loggers=[csv]

Every BenchMARL override works (``experiment.*``, ``algorithm.*``, ``model=...``); the nfair
task keys are those of :class:`nfair_env.benchmarl.NfairTaskConfig`. It is BenchMARL's own
``benchmarl/run.py`` with nfair's config folder in front of BenchMARL's on hydra's search path.
"""

from __future__ import annotations

import hydra
from benchmarl.hydra_config import load_experiment_from_hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from . import register


@hydra.main(version_base=None, config_path="conf", config_name="config")
def hydra_experiment(cfg: DictConfig) -> None:
    """Build the experiment that ``task=`` / ``algorithm=`` and the overrides name, and run it."""
    choices = HydraConfig.get().runtime.choices
    print(f"\nAlgorithm: {choices.algorithm}, Task: {choices.task}")
    print(OmegaConf.to_yaml(cfg))
    register()
    load_experiment_from_hydra(cfg, task_name=choices.task).run()


if __name__ == "__main__":
    hydra_experiment()
