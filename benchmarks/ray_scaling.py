"""RayVecEnv against DummyVecEnv: raw env steps/s, and a MetaTRPO meta-iteration's sampling and update time.

Run it inside a private network namespace, so that Ray's traffic stays on loopback:

    unshare -n bash -c 'ip link set lo up; python benchmarks/ray_scaling.py --out benchmarks/results/ray/scaling.json'

For each env: random-action steps/s of ``n_envs`` sub-envs in one process (DummyVecEnv) and in ``w`` Ray
actors (a raw ``step`` is always lockstep: one batched call per actor and step), then one MetaTRPO
meta-iteration (MAML's setting for the family, sub-sampled HVPs) with each VecEnv: Ray with whole rounds of
episodes collected on the workers (the policy sent once per round), and Ray in lockstep.
The machine, its cores and the date go into the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import time

import numpy as np
import ray
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_meta import MetaTRPO
from sb3_meta.vec_env import RayVecEnv, make_meta_vec_env

#: name -> (env id, n_envs, meta_batch_size, episodes_per_task, env kwargs)
ENVS = {
    "cheetah_dir": ("sb3_meta/HalfCheetahDir-v0", 40, 40, 20, {}),
    "ml1_reach": ("sb3_meta/ML1-reach-v3", 20, 20, 10, {"max_episode_steps": 500}),
}


def steps_per_second(env, n_steps: int) -> float:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(n_steps, env.num_envs, *env.action_space.shape)).astype(np.float32)
    env.reset()
    start = time.perf_counter()
    for t in range(n_steps):
        env.step(actions[t])
    return env.num_envs * n_steps / (time.perf_counter() - start)


def iteration_times(env, meta_batch_size: int, episodes: int) -> dict[str, float]:
    model = MetaTRPO("MlpPolicy", env, meta_batch_size=meta_batch_size, episodes_per_task=episodes, seed=0,
                     line_search_shrinking_factor=0.5,  # the default when results/ray was recorded
                     policy_kwargs={"net_arch": [100, 100], "activation_fn": th.nn.ReLU})  # fmt: skip
    model.learn(1, log_interval=None)
    values = model.logger.name_to_value
    return {key: float(values[f"time/{key}"]) for key in ("sampling_s", "env_step_s", "update_s", "iteration_s")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", nargs="+", default=list(ENVS), choices=list(ENVS))
    parser.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    parser.add_argument("--steps", type=int, default=200, help="vector steps of the raw measurement")
    parser.add_argument("--iteration", action="store_true", help="also time one MetaTRPO meta-iteration per VecEnv")
    parser.add_argument("--out", type=pathlib.Path)
    args = parser.parse_args()
    th.set_num_threads(1)
    ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    rows = []
    try:
        for name in args.env:
            env_id, n_envs, meta_batch_size, episodes, env_kwargs = ENVS[name]
            setups = [("dummy", DummyVecEnv, {})]
            for w in args.workers:
                setups.append((f"ray x{w}, episodes on workers", RayVecEnv, {"num_workers": w}))
                setups.append((f"ray x{w}, lockstep", RayVecEnv, {"num_workers": w, "collect_on_workers": False}))
            for label, vec_env_cls, vec_env_kwargs in setups:
                env = make_meta_vec_env(env_id, n_envs, seed=0, vec_env_cls=vec_env_cls, vec_env_kwargs=vec_env_kwargs,
                                        env_kwargs=env_kwargs)  # fmt: skip
                row = {"env": name, "vec_env": label, "n_envs": n_envs, "steps_per_s": steps_per_second(env, args.steps)}
                if args.iteration:
                    row.update(iteration_times(env, meta_batch_size, episodes))
                env.close()
                rows.append(row)
                print(json.dumps(row), flush=True)
    finally:
        ray.shutdown()
    print("| env | VecEnv | sub-envs | steps/s | sampling s | update s | iteration s |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        times = " | ".join(f"{r[k]:.1f}" if k in r else "-" for k in ("sampling_s", "update_s", "iteration_s"))
        print(f"| {r['env']} | {r['vec_env']} | {r['n_envs']} | {r['steps_per_s']:.0f} | {times} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        meta = {"machine": platform.node(), "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M")}
        args.out.write_text(json.dumps({**meta, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
