"""rl-baselines3-zoo hyperparameter files of sb3_meta's algorithm keys (package data).

One ``<algo>.yml`` per key of :data:`sb3_meta.integrations.rl_zoo3.ZOO_ALGOS`, one block per env id.
"""
