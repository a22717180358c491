# nfair scenario "ownship_encounters" as a BenchMARL task:
#   python -m nfair_env.benchmarl.run task=nfair/ownship_encounters algorithm=mappo
# Override any key on the command line, e.g. task.max_cycles=300 task.scenario_options.n_aircraft=8
scenario: ownship_encounters
# env steps per episode (also the evaluation rollout length); null: the scenario's own limit
max_cycles: null
# scenario family options, e.g. {n_aircraft: 8}
scenario_options: {}
# nfair EnvConfig fields, e.g. {substeps: 2}
env_config: {}
