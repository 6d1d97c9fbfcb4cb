# MQL (Meta-Q-Learning: TD3 with a GRU context, multi-task meta-training, propensity-weighted adaptation), rl-baselines3-zoo layout.
#
#   python -m sb3_meta train --algo mql --env sb3_meta/HalfCheetahVel-v0 --seed 0 --num-threads 1 --save-replay-buffer
#
# Adaptation recycles the meta-training replay buffer, which SB3 does not save with the model: train with
# --save-replay-buffer so that `python -m sb3_meta evaluate` can adapt (it loads replay_buffer.pkl from the run folder).
# The zoo reads n_timesteps, n_envs, normalize, noise_type / noise_std (-> action_noise), env_kwargs and passes the
# other keys to MQL(...). MQL trains on TaskVecEnv(resample="episode"): a sub-env gets a fresh train task at each
# episode end, also behind a VecNormalize.
# Sources: MQL = Fakoor, Chaudhari, Soatto, Smola, "Meta-Q-Learning", ICLR 2020 (arXiv:1910.00125), and
# sb3_meta.mql (its cheetah-vel setting: context window 20, GRU of 15 units, Adam 1e-3, policy delay 2, Gaussian
# exploration 0.1); TD3-zoo = rl-baselines3-zoo's hyperparams/td3.yml MuJoCo block (HalfCheetah-v4 and co.), for
# the TD3 settings the overview does not give; MQL-defaults = sb3_meta.mql.MQL's defaults for the adaptation phase.
# MQL was published on locomotion only: the navigation and MetaWorld blocks carry no published MQL setting.

sb3_meta/Navigation2D-v0:
  # No published MQL setting: the locomotion settings, with sb3_meta's MQL navigation benchmark's context.
  n_timesteps: !!float 2e5     # not a paper setting (2000 episodes of H = 100)
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  env_kwargs:
    reward: distance             # MAML's navigation reward
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 10           # sb3_meta's benchmarks/mql_reproduce.py navigation preset (not a paper setting)
  context_size: 10             # sb3_meta's benchmarks/mql_reproduce.py navigation preset (not a paper setting)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/HalfCheetahVel-v0:
  # MQL's locomotion setting (cheetah-vel) with the TD3-zoo MuJoCo block; H = 200 as registered.
  n_timesteps: !!float 1e6     # TD3-zoo: 1e6 steps
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/HalfCheetahDir-v0:
  # MQL's cheetah-fwd-back: its cheetah-vel context setting, TD3-zoo otherwise.
  n_timesteps: !!float 1e6     # TD3-zoo: 1e6 steps
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/AntDir-v0:
  # MQL's ant-fwd-back: its cheetah-vel context setting, TD3-zoo otherwise.
  n_timesteps: !!float 1e6     # TD3-zoo: 1e6 steps
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/AntGoal-v0:
  # MQL's ant-goal: its cheetah-vel context setting, TD3-zoo otherwise.
  n_timesteps: !!float 1e6     # TD3-zoo: 1e6 steps
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/HopperParams-v0:
  # Not an MQL benchmark (it has walker-params): its cheetah-vel context setting, TD3-zoo otherwise.
  n_timesteps: !!float 1e6     # TD3-zoo: 1e6 steps
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/WalkerParams-v0:
  # MQL's walker-rand-params: its cheetah-vel context setting, TD3-zoo otherwise.
  n_timesteps: !!float 1e6     # TD3-zoo: 1e6 steps
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/ML1-push-v3:
  # No published MQL setting for MetaWorld: the locomotion settings with MetaWorld's H = 500.
  n_timesteps: !!float 2e6     # not a paper setting (4000 episodes of H = 500)
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/ML1-reach-v3:
  # No published MQL setting for MetaWorld: the locomotion settings with MetaWorld's H = 500.
  n_timesteps: !!float 2e6     # not a paper setting (4000 episodes of H = 500)
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/ML1-pick-place-v3:
  # No published MQL setting for MetaWorld: the locomotion settings with MetaWorld's H = 500.
  n_timesteps: !!float 2e6     # not a paper setting (4000 episodes of H = 500)
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/ML10-v0:
  # No published MQL setting for MetaWorld: the locomotion settings with MetaWorld's H = 500.
  n_timesteps: !!float 2e6     # not a paper setting (4000 episodes of H = 500)
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay

sb3_meta/ML45-v0:
  # No published MQL setting for MetaWorld: the locomotion settings with MetaWorld's H = 500.
  n_timesteps: !!float 2e6     # not a paper setting (4000 episodes of H = 500)
  n_envs: 1                    # TD3-zoo: one env
  policy: 'MlpPolicy'
  policy_kwargs: "dict(net_arch=[400, 300])"   # TD3-zoo (MuJoCo block)
  normalize: false             # TD3-zoo; see the header
  env_kwargs:
    max_episode_steps: 500       # MetaWorld's max_path_length
  learning_starts: 10000       # TD3-zoo
  buffer_size: 1000000         # TD3-zoo (SB3's default)
  batch_size: 256              # TD3-zoo
  learning_rate: !!float 1e-3  # MQL (cheetah-vel) and TD3-zoo: Adam 1e-3
  gamma: 0.99                  # TD3-zoo (SB3's default)
  tau: 0.005                   # TD3-zoo (SB3's default)
  train_freq: 1                # TD3-zoo
  gradient_steps: 1            # TD3-zoo
  policy_delay: 2              # MQL / TD3: actor updates every 2 critic updates
  noise_type: 'normal'         # MQL (cheetah-vel) and TD3-zoo: Gaussian exploration
  noise_std: 0.1               # MQL (cheetah-vel) and TD3-zoo
  history_length: 20           # MQL (cheetah-vel)
  context_size: 15             # MQL (cheetah-vel)
  episodes_per_task: 1         # MQL-defaults: new-task episodes before adapting
  adaptation_new_steps: 100    # MQL-defaults: TD3 steps on the new task's transitions
  adaptation_meta_steps: 100   # MQL-defaults: beta-weighted, proximal TD3 steps on the meta-train replay
