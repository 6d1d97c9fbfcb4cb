# Plan: MetaTRPO (MAML) on MetaWorld v3 ML1 reach-v3 at the package's defaults (line_search_shrinking_factor 0.8), the
# zoo block's setting otherwise. Written 2026-12-19, before any run of it; every run is reported in docs/results.md.
# It replaces the README row of the older reach runs, which used line_search_shrinking_factor 0.5 (the default then).
# Setting: 10 goals x 10 episodes of 500 steps per meta-iteration (100k env steps, before and after adaptation),
# 2x100 ReLU, inner step 0.1, KL 0.01, the goals of metaworld.ML1("reach-v3", seed=0).
# Budget: 20 meta-iterations (2.0M env steps) per seed, fixed here.
name: ml1_reach_maml
benchmark: ml1_reach
written: "2026-12-19"
algo: meta_trpo_ls08
env: sb3_meta/ML1-reach-v3
settings:
  meta_batch_size: 10
  episodes_per_task: 10
  inner_lr: 0.1
  target_kl: 0.01
  line_search_shrinking_factor: 0.8
  policy_kwargs: {net_arch: [100, 100], activation_fn: ReLU}
seeds: [0, 1]
budget:
  iterations: 20
  env_steps_per_iteration: 100000
commands:
  - python benchmarks/ml1_reproduce.py train --env ml1_reach --algo meta_trpo_ls08 --seed 0 --iterations 20
  - python benchmarks/ml1_reproduce.py train --env ml1_reach --algo meta_trpo_ls08 --seed 1 --iterations 20
  - python benchmarks/ml1_reproduce.py evaluate --env ml1_reach
evaluation:
  test_goals: 20                 # held-out goals, 10 episodes each before and after one step (step size 0.1)
  adapt_steps: [0, 1]
  metaworld: metalearning_evaluation through sb3_meta.integrations.metaworld_evaluate (reported beside, never the headline)
target:
  source: the issue's target (no published number for reach-v3 on MetaWorld v3)
  environment: MetaWorld v3 (metaworld 3.1.1) ML1 reach-v3
  values: {1: 0.9}
