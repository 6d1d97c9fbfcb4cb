# MetaPPO (MAML with a clipped PPO outer objective, several epochs per meta-batch; ProMP-like), rl-baselines3-zoo layout.
#
#   python -m sb3_meta train --algo meta_ppo --env sb3_meta/HalfCheetahDir-v0 --seed 0 --num-threads 1
#
# One block per env id; the zoo reads n_timesteps, n_envs, normalize, env_kwargs, callback and passes the other keys
# to MetaPPO(...). n_timesteps counts env steps before and after adaptation.
# Sources: MAML = Finn et al. 2017 (task batch, inner step, network for navigation);
# ProMP = Rothfuss et al. 2019 and its MuJoCo run script (outer step: Adam 1e-3, 5 PPO steps, clip 0.3, 2 x 64);
# thesis = K. Saitas Zarkias, "Insights into Model-Agnostic Meta-Learning on Reinforcement Learning Tasks", master's thesis, KTH, App. C.3 (MAML-PPO on ML1 / ML10, which it found
# unstable). ProMP's inner-loop KL penalty has no MetaPPO counterpart; kl_coef (a KL penalty between the adapted
# policies before and after the outer step) stays 0.

sb3_meta/Navigation2D-v0:
  # MAML's navigation batch (20 tasks x 20 episodes, H = 100) with ProMP's outer step, 500 meta-iterations.
  n_timesteps: !!float 4e7       # 500 x 20 x 20 x 100 x 2
  n_envs: 400                    # the native numpy VecEnv runs all 400 episodes side by side
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"   # MAML: 2 x 100 ReLU
  normalize: false               # MAML / ProMP: no normalisation
  env_kwargs:
    reward: distance             # MAML's code and Table 4
  meta_batch_size: 20            # MAML
  episodes_per_task: 20          # MAML
  inner_lr: 0.1                  # MAML / ProMP: inner_lr 0.1
  inner_steps: 1                 # MAML / ProMP: one inner step
  learning_rate: !!float 3e-4    # the benchmark runs' (ProMP's code: 1e-3)
  n_epochs: 5                    # ProMP: num_promp_steps 5
  clip_range: 0.2                # the benchmark runs' (ProMP's code: clip_eps 0.3)
  gamma: 0.99                    # ProMP: discount 0.99
  gae_lambda: 1.0                # ProMP: gae_lambda 1
  callback:
    - sb3_meta.MetaEvalCallback:   # MAML Table 4's protocol every 50 meta-iterations (40 held-out goals, 0-3 steps)
        n_tasks: 40
        adapt_steps: [0, 1, 2, 3]
        batch_timesteps: 4000          # per goal and step, MAML's sampler (the paths of a 4,000-step batch)
        eval_freq: 50
        verbose: 0

sb3_meta/HalfCheetahDir-v0:
  # ProMP's MuJoCo settings: 40 tasks x 20 rollouts, 1000 meta-iterations (n_itr 1001); H = 200 as registered.
  n_timesteps: !!float 3.2e8     # 1000 x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"    # ProMP: hidden_sizes (64, 64), tanh
  normalize: false               # ProMP: no normalisation
  meta_batch_size: 40            # ProMP: meta_batch_size 40
  episodes_per_task: 20          # ProMP: rollouts_per_meta_task 20
  inner_lr: 0.1                  # ProMP: inner_lr 0.1
  inner_steps: 1                 # ProMP: num_inner_grad_steps 1
  learning_rate: !!float 1e-3    # ProMP: learning_rate 1e-3
  n_epochs: 5                    # ProMP: num_promp_steps 5
  clip_range: 0.3                # ProMP: clip_eps 0.3
  gamma: 0.99                    # ProMP: discount 0.99
  gae_lambda: 1.0                # ProMP: gae_lambda 1

sb3_meta/HalfCheetahVel-v0:
  # ProMP's MuJoCo settings (as the HalfCheetahDir block).
  n_timesteps: !!float 3.2e8     # 1000 x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"    # ProMP: (64, 64), tanh
  normalize: false               # ProMP
  meta_batch_size: 40            # ProMP
  episodes_per_task: 20          # ProMP
  inner_lr: 0.1                  # ProMP
  inner_steps: 1                 # ProMP
  learning_rate: !!float 1e-3    # ProMP
  n_epochs: 5                    # ProMP
  clip_range: 0.3                # ProMP
  gamma: 0.99                    # ProMP
  gae_lambda: 1.0                # ProMP

sb3_meta/AntDir-v0:
  # ProMP's MuJoCo settings (ProMP evaluates AntRandDirec2D with them).
  n_timesteps: !!float 3.2e8     # 1000 x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"    # ProMP: (64, 64), tanh
  normalize: false               # ProMP
  meta_batch_size: 40            # ProMP
  episodes_per_task: 20          # ProMP
  inner_lr: 0.1                  # ProMP
  inner_steps: 1                 # ProMP
  learning_rate: !!float 1e-3    # ProMP
  n_epochs: 5                    # ProMP
  clip_range: 0.3                # ProMP
  gamma: 0.99                    # ProMP
  gae_lambda: 1.0                # ProMP

sb3_meta/AntGoal-v0:
  # Not a ProMP environment (PEARL's / MQL's ant goal): ProMP's MuJoCo settings.
  n_timesteps: !!float 3.2e8     # 1000 x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"    # ProMP: (64, 64), tanh
  normalize: false               # ProMP
  meta_batch_size: 40            # ProMP
  episodes_per_task: 20          # ProMP
  inner_lr: 0.1                  # ProMP
  inner_steps: 1                 # ProMP
  learning_rate: !!float 1e-3    # ProMP
  n_epochs: 5                    # ProMP
  clip_range: 0.3                # ProMP
  gamma: 0.99                    # ProMP
  gae_lambda: 1.0                # ProMP

sb3_meta/HopperParams-v0:
  # ProMP's MuJoCo settings (ProMP evaluates HopperRandParams with them).
  n_timesteps: !!float 3.2e8     # 1000 x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"    # ProMP: (64, 64), tanh
  normalize: false               # ProMP
  meta_batch_size: 40            # ProMP
  episodes_per_task: 20          # ProMP
  inner_lr: 0.1                  # ProMP
  inner_steps: 1                 # ProMP
  learning_rate: !!float 1e-3    # ProMP
  n_epochs: 5                    # ProMP
  clip_range: 0.3                # ProMP
  gamma: 0.99                    # ProMP
  gae_lambda: 1.0                # ProMP

sb3_meta/WalkerParams-v0:
  # ProMP's MuJoCo settings (ProMP evaluates Walker2DRandParams with them).
  n_timesteps: !!float 3.2e8     # 1000 x 40 x 20 x 200 x 2
  n_envs: 20                     # not a paper setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"    # ProMP: (64, 64), tanh
  normalize: false               # ProMP
  meta_batch_size: 40            # ProMP
  episodes_per_task: 20          # ProMP
  inner_lr: 0.1                  # ProMP
  inner_steps: 1                 # ProMP
  learning_rate: !!float 1e-3    # ProMP
  n_epochs: 5                    # ProMP
  clip_range: 0.3                # ProMP
  gamma: 0.99                    # ProMP
  gae_lambda: 1.0                # ProMP

sb3_meta/ML1-push-v3:
  # Thesis App. C.3, Table C.3.1 (MAML-PPO on ML1-push, configuration #1); 3000 meta-iterations as its TRPO runs.
  n_timesteps: !!float 2.4e9     # 3000 x 40 x 20 x 500 x 2
  n_envs: 20                     # not a thesis setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"  # learn2learn's policy, which the thesis uses
  normalize: false               # thesis: no normalisation
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  meta_batch_size: 40            # thesis Table C.3.1: Meta Batch Size 40
  episodes_per_task: 20          # thesis Table C.3.1: Adapt Batch Size 20
  inner_lr: 0.01                 # thesis Table C.3.1: Inner LR 0.01
  inner_steps: 1                 # thesis Table C.3.1: Adapt Steps 1
  learning_rate: 0.01            # thesis Table C.3.1: Outer LR 0.01
  n_epochs: 5                    # not given in the thesis: sb3_meta's default
  clip_range: 0.2                # not given in the thesis: PPO's usual 0.2
  gamma: 0.99                    # thesis: "a high discount factor"
  gae_lambda: 1.0                # learn2learn
  callback:
    - sb3_meta.MetaEvalCallback:   # success on 10 held-out goals (thesis Sec. 4.2.2) every 50 meta-iterations
        n_tasks: 10
        adapt_steps: [0, 1]
        eval_freq: 50
        verbose: 0

sb3_meta/ML1-reach-v3:
  # The thesis' MAML-PPO push settings (Table C.3.1 #1); it ran ML1 on push only.
  n_timesteps: !!float 2.4e9     # 3000 x 40 x 20 x 500 x 2
  n_envs: 20                     # not a thesis setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"  # learn2learn's policy
  normalize: false               # thesis
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  meta_batch_size: 40            # thesis Table C.3.1
  episodes_per_task: 20          # thesis Table C.3.1
  inner_lr: 0.01                 # thesis Table C.3.1
  inner_steps: 1                 # thesis Table C.3.1
  learning_rate: 0.01            # thesis Table C.3.1
  n_epochs: 5                    # sb3_meta's default
  clip_range: 0.2                # PPO's usual 0.2
  gamma: 0.99                    # thesis: "a high discount factor"
  gae_lambda: 1.0                # learn2learn
  callback:
    - sb3_meta.MetaEvalCallback:
        n_tasks: 10
        adapt_steps: [0, 1]
        eval_freq: 50
        verbose: 0

sb3_meta/ML1-pick-place-v3:
  # The thesis' MAML-PPO push settings (Table C.3.1 #1).
  n_timesteps: !!float 2.4e9     # 3000 x 40 x 20 x 500 x 2
  n_envs: 20                     # not a thesis setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"  # learn2learn's policy
  normalize: false               # thesis
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  meta_batch_size: 40            # thesis Table C.3.1
  episodes_per_task: 20          # thesis Table C.3.1
  inner_lr: 0.01                 # thesis Table C.3.1
  inner_steps: 1                 # thesis Table C.3.1
  learning_rate: 0.01            # thesis Table C.3.1
  n_epochs: 5                    # sb3_meta's default
  clip_range: 0.2                # PPO's usual 0.2
  gamma: 0.99                    # thesis: "a high discount factor"
  gae_lambda: 1.0                # learn2learn
  callback:
    - sb3_meta.MetaEvalCallback:
        n_tasks: 10
        adapt_steps: [0, 1]
        eval_freq: 50
        verbose: 0

sb3_meta/ML10-v0:
  # Thesis App. C.3, Table C.3.2 (MAML-PPO on ML10, the MAML column #1).
  n_timesteps: !!float 2.4e9     # 3000 x 40 x 20 x 500 x 2
  n_envs: 20                     # not a thesis setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"  # learn2learn's policy
  normalize: false               # thesis
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  meta_batch_size: 40            # thesis Table C.3.2: Meta Batch Size 40
  episodes_per_task: 20          # thesis Table C.3.2: Adapt Batch Size 20
  inner_lr: 0.01                 # thesis Table C.3.2: Inner LR 0.01
  inner_steps: 1                 # thesis Table C.3.2: Adapt Steps 1
  learning_rate: 0.01            # thesis Table C.3.2: Outer LR 0.01
  n_epochs: 5                    # sb3_meta's default
  clip_range: 0.2                # PPO's usual 0.2
  gamma: 0.99                    # thesis: "a high discount factor"
  gae_lambda: 1.0                # learn2learn
  callback:
    - sb3_meta.MetaEvalCallback:   # 10 held-out tasks every 50 meta-iterations
        n_tasks: 10
        adapt_steps: [0, 1]
        eval_freq: 50
        verbose: 0

sb3_meta/ML45-v0:
  # Not run in the thesis: its ML10 MAML-PPO settings (Table C.3.2).
  n_timesteps: !!float 2.4e9     # 3000 x 40 x 20 x 500 x 2
  n_envs: 20                     # not a thesis setting
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[100, 100], activation_fn=nn.ReLU)"  # learn2learn's policy
  normalize: false               # thesis
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  meta_batch_size: 40            # thesis Table C.3.2
  episodes_per_task: 20          # thesis Table C.3.2
  inner_lr: 0.01                 # thesis Table C.3.2
  inner_steps: 1                 # thesis Table C.3.2
  learning_rate: 0.01            # thesis Table C.3.2
  n_epochs: 5                    # sb3_meta's default
  clip_range: 0.2                # PPO's usual 0.2
  gamma: 0.99                    # thesis
  gae_lambda: 1.0                # learn2learn
  callback:
    - sb3_meta.MetaEvalCallback:
        n_tasks: 10
        adapt_steps: [0, 1]
        eval_freq: 50
        verbose: 0
