# BenchMARL's top-level config (benchmarl/conf/config.yaml) with nfair's tasks added to the search path:
#   python -m nfair_env.benchmarl.run task=nfair/paper5 algorithm=mappo
defaults:
  - experiment: base_experiment
  - algorithm: ???
  - task: ???
  - model: layers/mlp
  - model@critic_model: layers/mlp
  - _self_

hydra:
  searchpath:
    - pkg://benchmarl.conf

seed: 0
