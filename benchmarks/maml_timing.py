"""Where a MAML meta-iteration's time goes: sampling (env steps + policy forwards) vs the outer update.

For each configuration it times ``--iterations`` meta-iterations after one warm-up and
compares with the raw simulation time of the same number of env steps (random actions on the
same VecEnv). Goals: update under 25% of the iteration; the whole iteration within
1.5x of the raw simulation time; at the Navigation2D paper setting at least 10x faster than
learn2learn's MAML-TRPO example (~46 s per meta-iteration on this machine, one thread).

    python benchmarks/maml_timing.py --env navigation cheetah --algo meta_trpo anil_trpo meta_ppo
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th

import sb3_meta
from sb3_meta.maml import MetaPPO, MetaTRPO

ALGOS = {
    # exact Hessian-vector products, as recorded in docs/results.md; line-search factor 0.5, the default of those
    # timings (the number of line-search passes is part of the update time)
    "meta_trpo": (MetaTRPO, {"hvp_subsample": 1.0, "line_search_shrinking_factor": 0.5}),
    # Hessian-vector products on a quarter of the tasks
    "meta_trpo_hvp25": (MetaTRPO, {"hvp_subsample": 0.25, "line_search_shrinking_factor": 0.5}),
    "anil_trpo": (MetaTRPO, {"adapt_layers": "head", "hvp_subsample": 1.0, "line_search_shrinking_factor": 0.5}),
    "meta_ppo": (MetaPPO, {"n_epochs": 5}),
    "anil_ppo": (MetaPPO, {"adapt_layers": "head", "n_epochs": 5}),
}
# name -> (env constructor, n_envs, meta_batch_size, episodes_per_task, horizon, policy_kwargs)
ENVS = {
    # MAML paper, Sec. 5.2: 20 tasks x 20 episodes, H=100, 2x100 ReLU (natively vectorized env, one sub-env per episode)
    "navigation": (sb3_meta.Navigation2DEnv, 400, 20, 20, 100, {"net_arch": [100, 100], "activation_fn": th.nn.ReLU}),
    # MAML paper, Sec. 5.3: 40 tasks x 20 episodes, H=200, 2x100 ReLU; 40 DummyVecEnv sub-envs
    "cheetah": (sb3_meta.HalfCheetahDirEnv, 40, 40, 20, 200, {"net_arch": [100, 100], "activation_fn": th.nn.ReLU}),
}


def raw_simulation_time(env: sb3_meta.TaskVecEnv, n_steps: int) -> float:
    venv = env.venv
    n_vector_steps = int(np.ceil(n_steps / venv.num_envs))
    low, high = venv.action_space.low, venv.action_space.high
    actions = np.random.default_rng(0).uniform(low, high, size=(n_vector_steps, venv.num_envs, *low.shape)).astype(np.float32)
    venv.reset()
    start = time.perf_counter()
    for step in range(n_vector_steps):
        venv.step(actions[step])
    return time.perf_counter() - start


def time_configuration(env_name: str, algo: str, iterations: int, seed: int = 0) -> dict:
    make_env, n_envs, meta_batch_size, episodes, _, policy_kwargs = ENVS[env_name]
    algo_class, extra = ALGOS[algo]
    env = make_env(n_envs=n_envs, seed=seed)
    model = algo_class(
        "MlpPolicy",
        env,
        meta_batch_size=meta_batch_size,
        episodes_per_task=episodes,
        policy_kwargs=policy_kwargs,
        seed=seed,
        **extra,
    )
    model.learn(1, log_interval=None)  # warm-up
    records = []
    for _ in range(iterations):
        before = model.num_timesteps
        model.learn(1, reset_num_timesteps=False, log_interval=None)
        values = dict(model.logger.name_to_value)
        records.append((model.num_timesteps - before, values))
    steps = int(np.mean([r[0] for r in records]))
    mean = {
        key: float(np.mean([r[1][key] for r in records]))
        for key in ("time/sampling_s", "time/env_step_s", "time/update_s", "time/iteration_s")
    }
    raw = raw_simulation_time(env, steps)
    env.close()
    return {"env": env_name, "algo": algo, "steps": steps, "raw_sim_s": raw, **mean}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", nargs="+", default=list(ENVS), choices=list(ENVS))
    parser.add_argument("--algo", nargs="+", default=["meta_trpo", "anil_trpo", "meta_ppo"], choices=list(ALGOS))
    parser.add_argument("--iterations", type=int, default=2)
    parser.add_argument("--num-threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.num_threads)
    header = (
        "| env | algorithm | env steps / iter | raw sim (s) | sampling (s) | of which env.step (s) | update (s) | "
        "iteration (s) | update share | iteration / raw sim |"
    )
    print(header)
    print("|" + " --- |" * 10)
    for env_name in args.env:
        for algo in args.algo:
            r = time_configuration(env_name, algo, args.iterations)
            print(
                f"| {r['env']} | {r['algo']} | {r['steps']} | {r['raw_sim_s']:.2f} | {r['time/sampling_s']:.2f} | "
                f"{r['time/env_step_s']:.2f} | {r['time/update_s']:.2f} | {r['time/iteration_s']:.2f} | "
                f"{r['time/update_s'] / r['time/iteration_s']:.0%} | {r['time/iteration_s'] / r['raw_sim_s']:.1f}x |",
                flush=True,
            )


if __name__ == "__main__":
    main()
