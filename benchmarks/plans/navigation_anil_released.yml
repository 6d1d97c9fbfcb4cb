# Plan: ANIL (MetaTRPO, adapt_layers="head") on 2D navigation at the setting of MAML's *released* point scripts,
# the same setting as navigation_maml_released with only the adapted layers changed.
# Written 2026-12-19, before any run of it. Every run of this plan is reported in docs/results.md.
#
# Source of the setting: cbfinn/maml_rl, maml_examples/maml_trpo_point.py (fast learning rate 0.5, n_itr 100,
# 20 tasks x 20 trajectories, max_path_length 100, meta step size 0.01, linear feature baseline, rllab-normalised
# actions) and test_maml_point.py (the ICML model trpomaml1_fbs20_mbs20_flr_0.5 tested with VPG, step size 0.5
# for the first step and 0.25 after it, on 4,000-timestep batches per goal).
# Everything not listed under `settings` is MetaTRPO's default (line_search_shrinking_factor 0.8, hvp_subsample 0.25).
name: navigation_anil_released
benchmark: navigation
written: "2026-12-19"
algo: meta_trpo                  # MetaTRPO with adapt_layers="head" (ANIL, Raghu et al. 2020)
env: sb3_meta/Navigation2D-v0
n_envs: 400
settings:
  adapt_layers: head
  meta_batch_size: 20
  episodes_per_task: 20
  inner_lr: 0.5
  test_inner_lr: [0.5, 0.25]
  target_kl: 0.01
  gamma: 0.99
  gae_lambda: 1.0
  policy_kwargs: {net_arch: [100, 100], activation_fn: ReLU}
seeds: [0, 1, 2]
budget:
  iterations: 100                # n_itr of maml_trpo_point.py
  env_steps_per_iteration: 80000 # 20 tasks x 20 episodes x H=100, before and after adaptation (an upper bound:
                                 # episodes that reach the goal end early)
evaluation:
  test_goals: 40                 # held-out goals, drawn from the test split with goal_seed
  goal_seed: 2017
  adapt_steps: [0, 1, 2, 3]
  protocols:
    paper: {batch_timesteps: 4000}   # MAML's sampler: the paths of a 4,000-timestep batch per goal and step
    episodes: {episodes_per_task: 20}
  # Test-time step sizes chosen on 40 *train* goals (mean return after 2 and 3 steps), from these candidates
  # fixed here; the first is the released script's own schedule.
  step_size_candidates: [[0.5, 0.25], [0.5, 0.125], [0.5, 0.25, 0.125], [0.5, 0.5]]
target:
  source: Finn et al. 2017, Table 4 (MAML, 2D navigation); the ANIL paper reports no number on this protocol
  environment: MAML's point environment (goal in [-0.5, 0.5]^2, H=100, reward -distance, actions clipped to 0.1)
  values: {0: -40.41, 1: -11.68, 2: -3.33, 3: -3.23}
