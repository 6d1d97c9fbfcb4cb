# MetaTRPO (MAML-TRPO: vanilla policy-gradient inner step, TRPO outer step), rl-baselines3-zoo layout.
#
#   python -m sb3_meta train --algo meta_trpo --env sb3_meta/Navigation2D-v0 --seed 0 --num-threads 1
#
# One block per env id. The zoo reads n_timesteps, n_envs, normalize, env_kwargs, callback and passes every
# other key to MetaTRPO(...). n_timesteps counts env steps before and after adaptation (a meta-iteration is
# meta_batch_size x episodes_per_task episodes, then as many again after the inner step); training runs whole
# meta-iterations. n_envs sub-envs share out the episodes of an iteration in rounds.
# Sources: MAML = Finn et al. 2017, Sec. 5.2-5.3 and App. A.2 (and the rllab scripts it released);
# thesis = K. Saitas Zarkias, "Insights into Model-Agnostic Meta-Learning on Reinforcement Learning Tasks", master's thesis, KTH (MAML/ANIL on MetaWorld, App. C.5).

sb3_meta/Navigation2D-v0:
  # MAML's released point script (maml_examples/maml_trpo_point.py; the benchmark plan navigation_maml_released):
  # 100 meta-iterations of 20 tasks x 20 episodes, H = 100, fast learning rate 0.5, tested at 0.5 then 0.25 ->
  # 100 x 20 x 20 x 100 x 2. (The paper's text: inner step 0.1, 500 iterations, which reproduces Table 4 after one
  # step only; docs/results.md has both.)
  n_timesteps: !!float 8e6
  n_envs: 400                    # all 20 x 20 episodes side by side in the native numpy VecEnv
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # MAML: 2 hidden layers of 100 ReLU
  normalize: false               # MAML normalises neither observations nor rewards
  env_kwargs:
    reward: distance             # MAML's code and Table 4 numbers (see sb3_meta.envs.navigation)
  meta_batch_size: 20            # MAML: 20 tasks per meta-batch for 2D navigation
  episodes_per_task: 20          # MAML: 20 trajectories per inner step
  inner_lr: 0.5                  # maml_trpo_point.py: fast_lr 0.5 (test-time: 0.5, then 0.25 = MetaTRPO's α, α/2)
  inner_steps: 1                 # MAML: one policy-gradient step during meta-training
  target_kl: 0.01                # MAML / rllab: TRPO step size (mean KL) 0.01
  gamma: 0.99                    # rllab MAML scripts
  gae_lambda: 1.0                # rllab MAML scripts: Monte-Carlo returns minus the linear feature baseline
  callback:
    # MAML Table 4's protocol, logged as eval/return_<k>_steps every 25 meta-iterations: 40 held-out goals,
    # 0 to 3 inner steps (the paper reports -40.41 / -11.68 / -3.33 / -3.23).
    - sb3_meta.MetaEvalCallback:
        n_tasks: 40
        adapt_steps: [0, 1, 2, 3]
        batch_timesteps: 4000          # per goal and step, MAML's sampler (the paths of a 4,000-step batch)
        eval_freq: 25
        verbose: 0

sb3_meta/HalfCheetahDir-v0:
  # MAML locomotion: 40 tasks x 20 episodes, H = 200, up to 500 meta-iterations -> 500 x 40 x 20 x 200 x 2.
  n_timesteps: !!float 1.6e8
  n_envs: 20                     # not a paper setting: sub-envs (use --vec-env subproc on a multi-core machine)
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # MAML: 2 x 100 ReLU
  normalize: false               # MAML: no normalisation
  meta_batch_size: 40            # MAML: 40 tasks per meta-batch for locomotion
  episodes_per_task: 20          # MAML: 20 trajectories per inner step
  inner_lr: 0.1                  # MAML / rllab maml_trpo_cheetahdir: fast_lr 0.1
  inner_steps: 1                 # MAML: one step
  target_kl: 0.01                # MAML / rllab: meta_step_size 0.01
  gamma: 0.99                    # rllab MAML scripts
  gae_lambda: 1.0                # rllab MAML scripts

sb3_meta/HalfCheetahVel-v0:
  # MAML locomotion (cheetah goal velocity): target velocities U[0, 2], the MAML paper's range (the benchmark runs');
  # the env's own default U[0, 3] is ProMP's and PEARL's.
  n_timesteps: !!float 1.6e8     # 500 iterations x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # MAML: 2 x 100 ReLU
  env_kwargs:
    velocity_range: [0.0, 2.0]   # MAML's range
  normalize: false               # MAML: no normalisation
  meta_batch_size: 40            # MAML: 40 tasks
  episodes_per_task: 20          # MAML: 20 trajectories
  inner_lr: 0.1                  # MAML / rllab: fast_lr 0.1
  inner_steps: 1                 # MAML
  target_kl: 0.01                # MAML / rllab
  gamma: 0.99                    # rllab MAML scripts
  gae_lambda: 1.0                # rllab MAML scripts

sb3_meta/AntDir-v0:
  # MAML locomotion (ant forward/backward).
  n_timesteps: !!float 1.6e8     # 500 iterations x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # MAML: 2 x 100 ReLU
  normalize: false               # MAML: no normalisation
  meta_batch_size: 40            # MAML: 40 tasks
  episodes_per_task: 20          # MAML: 20 trajectories
  inner_lr: 0.1                  # MAML / rllab maml_trpo_ant: fast_lr 0.1
  inner_steps: 1                 # MAML
  target_kl: 0.01                # MAML / rllab
  gamma: 0.99                    # rllab MAML scripts
  gae_lambda: 1.0                # rllab MAML scripts

sb3_meta/AntGoal-v0:
  # Not in the MAML paper (the task family is PEARL's / MQL's ant goal on a disc of radius 3): the MAML
  # locomotion settings of the AntDir block.
  n_timesteps: !!float 1.6e8     # 500 iterations x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # MAML: 2 x 100 ReLU
  normalize: false               # MAML: no normalisation
  meta_batch_size: 40            # MAML locomotion
  episodes_per_task: 20          # MAML locomotion
  inner_lr: 0.1                  # MAML locomotion
  inner_steps: 1                 # MAML locomotion
  target_kl: 0.01                # MAML locomotion
  gamma: 0.99                    # rllab MAML scripts
  gae_lambda: 1.0                # rllab MAML scripts

sb3_meta/HopperParams-v0:
  # Not in the MAML paper (the dynamics family is ProMP's / PEARL's rand-params Hopper): the MAML locomotion
  # settings.
  n_timesteps: !!float 1.6e8     # 500 iterations x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # MAML: 2 x 100 ReLU
  normalize: false               # MAML: no normalisation
  meta_batch_size: 40            # MAML locomotion
  episodes_per_task: 20          # MAML locomotion
  inner_lr: 0.1                  # MAML locomotion
  inner_steps: 1                 # MAML locomotion
  target_kl: 0.01                # MAML locomotion
  gamma: 0.99                    # rllab MAML scripts
  gae_lambda: 1.0                # rllab MAML scripts

sb3_meta/WalkerParams-v0:
  # Not in the MAML paper (ProMP's / PEARL's rand-params Walker2d): the MAML locomotion settings.
  n_timesteps: !!float 1.6e8     # 500 iterations x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # MAML: 2 x 100 ReLU
  normalize: false               # MAML: no normalisation
  meta_batch_size: 40            # MAML locomotion
  episodes_per_task: 20          # MAML locomotion
  inner_lr: 0.1                  # MAML locomotion
  inner_steps: 1                 # MAML locomotion
  target_kl: 0.01                # MAML locomotion
  gamma: 0.99                    # rllab MAML scripts
  gae_lambda: 1.0                # rllab MAML scripts

sb3_meta/ML1-push-v3:
  # Thesis, ML1-push (App. C.5, Tables C.5.1-C.5.3; Sec. 4.2.2): the best MAML-TRPO of its search trained for
  # 3000 meta-iterations of 40 tasks x 20 episodes; MetaWorld's H = 500 -> 3000 x 40 x 20 x 500 x 2.
  n_timesteps: !!float 2.4e9
  n_envs: 20                     # not a thesis setting
  policy: 'MlpPolicy'
  # The thesis builds on learn2learn, whose MAML-TRPO policy is 2 x 100 ReLU (its text does not restate it).
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"
  normalize: false               # thesis / learn2learn: no normalisation
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  meta_batch_size: 40            # thesis: "Meta Batch Size 40"
  episodes_per_task: 20          # thesis: "Adapt Batch Size 20"
  inner_lr: 0.001                # thesis: inner LR search [0.01, 0.001, 0.0001] picked 0.001 (Tables C.5.1-C.5.3)
  inner_steps: 1                 # thesis: "Adapt Steps 1" (3 and 5 were also tried, Table C.5.3)
  # The thesis' "outer LR 0.3" scales learn2learn's TRPO step and has no MetaTRPO counterpart: the MAML KL bound.
  target_kl: 0.01
  gamma: 0.99                    # the thesis only says "a high discount factor" (its Table C.2.1 did not survive extraction)
  gae_lambda: 1.0                # learn2learn's MAML-TRPO (tau = 1.0)
  callback:
    # Thesis Sec. 4.2.2: success on 10 held-out goals before and after one step, here every 50 meta-iterations.
    - sb3_meta.MetaEvalCallback:
        n_tasks: 10
        adapt_steps: [0, 1]
        eval_freq: 50
        verbose: 0

sb3_meta/ML1-reach-v3:
  # The benchmark plans ml1_reach_maml / ml1_reach_anil (benchmarks/plans/): 10 goals x 10 episodes per meta-iteration,
  # inner step 0.1, 20 iterations (the thesis ran ML1 on push only; its push settings are in the push block).
  n_timesteps: !!float 2e6       # 20 iterations x 10 x 10 x 500 x 2
  n_envs: 10                     # one sub-env per goal
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # learn2learn's MAML-TRPO policy
  normalize: false               # thesis: no normalisation
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  meta_batch_size: 10            # the plans'
  episodes_per_task: 10          # the plans'
  inner_lr: 0.1                  # the plans' (MAML's)
  inner_steps: 1                 # the plans' (MAML's)
  target_kl: 0.01                # MAML's KL bound (see the push block)
  gamma: 0.99                    # "a high discount factor" (thesis)
  gae_lambda: 1.0                # learn2learn
  callback:
    - sb3_meta.MetaEvalCallback:   # success on 10 held-out goals before and after one step
        n_tasks: 10
        adapt_steps: [0, 1]
        eval_freq: 10
        verbose: 0

sb3_meta/ML1-pick-place-v3:
  # The thesis' push settings (it did not run pick-place).
  n_timesteps: !!float 2.4e9     # 3000 iterations x 40 x 20 x 500 x 2 (thesis, push)
  n_envs: 20                     # not a thesis setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # learn2learn's MAML-TRPO policy
  normalize: false               # thesis: no normalisation
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  meta_batch_size: 40            # thesis (push)
  episodes_per_task: 20          # thesis (push)
  inner_lr: 0.001                # thesis (push)
  inner_steps: 1                 # thesis (push)
  target_kl: 0.01                # MAML's KL bound
  gamma: 0.99                    # "a high discount factor" (thesis)
  gae_lambda: 1.0                # learn2learn
  callback:
    - sb3_meta.MetaEvalCallback:   # success on 10 held-out goals (thesis Sec. 4.2.2)
        n_tasks: 10
        adapt_steps: [0, 1]
        eval_freq: 50
        verbose: 0

sb3_meta/ML10-v0:
  # Thesis, ML10 (Sec. 4.2.3, App. C.6-C.9): MAML-TRPO trained for 3000 meta-iterations (about 13 days on its
  # machine) with the ML1 settings; its meta-test adapts "once based on 10 episodes with a small learning rate"
  # (App. C.9), so 10 episodes per task here -> 3000 x 40 x 10 x 500 x 2.
  n_timesteps: !!float 1.2e9
  n_envs: 20                     # not a thesis setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # learn2learn's MAML-TRPO policy
  normalize: false               # thesis: no normalisation
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  meta_batch_size: 40            # thesis (ML1 search; ML10 batch sizes compared in Fig. C.6.1)
  episodes_per_task: 10          # thesis App. C.9: 10 episodes per adaptation
  inner_lr: 0.001                # thesis: "a small learning rate" (the ML1 choice)
  inner_steps: 1                 # thesis App. C.9: "updated only once"
  target_kl: 0.01                # MAML's KL bound
  gamma: 0.99                    # "a high discount factor" (thesis App. C.9)
  gae_lambda: 1.0                # learn2learn
  callback:
    # Thesis Fig. 4.2.5: return and success on the 5 held-out task classes; 10 held-out tasks every 50 iterations.
    - sb3_meta.MetaEvalCallback:
        n_tasks: 10
        adapt_steps: [0, 1]
        eval_freq: 50
        verbose: 0

sb3_meta/ML45-v0:
  # Not run in the thesis ("deemed outside of the scope", Sec. 3.3.3): its ML10 settings.
  n_timesteps: !!float 1.2e9     # 3000 iterations x 40 x 10 x 500 x 2 (thesis, ML10)
  n_envs: 20                     # not a thesis setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # learn2learn's MAML-TRPO policy
  normalize: false               # thesis: no normalisation
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  meta_batch_size: 40            # thesis (ML10)
  episodes_per_task: 10          # thesis (ML10)
  inner_lr: 0.001                # thesis (ML10)
  inner_steps: 1                 # thesis (ML10)
  target_kl: 0.01                # MAML's KL bound
  gamma: 0.99                    # thesis (ML10)
  gae_lambda: 1.0                # learn2learn
  callback:
    - sb3_meta.MetaEvalCallback:   # 10 held-out tasks every 50 meta-iterations
        n_tasks: 10
        adapt_steps: [0, 1]
        eval_freq: 50
        verbose: 0
