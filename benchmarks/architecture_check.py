"""Before/after check for refactors: Navigation2D meta-iteration timing and a 30-iteration curve.

Runs MetaTRPO (sub-sampled HVPs, the default) and MetaPPO at the MAML paper's Navigation2D setting
(20 tasks x 20 episodes, H=100, 2x100 ReLU) for ``--iterations`` meta-iterations with seed 0, and
writes the per-iteration pre/post-adaptation returns and phase times as JSON. Run it on the commit
before a refactor and after it, on the same machine, and compare with ``--compare``:

    python benchmarks/architecture_check.py --out /tmp/before.json
    python benchmarks/architecture_check.py --out /tmp/after.json --compare /tmp/before.json
"""

from __future__ import annotations

import argparse
import json
import pathlib
import platform
import time

import numpy as np
import torch as th

import sb3_meta
from sb3_meta.maml import MetaPPO, MetaTRPO

# line-search factor 0.5: the default when benchmarks/results/architecture was recorded
ALGOS = {
    "meta_trpo": (MetaTRPO, {"line_search_shrinking_factor": 0.5}),
    "meta_ppo": (MetaPPO, {"learning_rate": 3e-4, "n_epochs": 5}),
}
KEYS = ("meta/pre_adaptation_return", "meta/post_adaptation_return", "time/sampling_s", "time/update_s", "time/iteration_s")


def run(algo: str, iterations: int, seed: int) -> dict:
    algo_class, extra = ALGOS[algo]
    env = sb3_meta.Navigation2DEnv(n_envs=400, seed=seed)
    model = algo_class(
        "MlpPolicy",
        env,
        meta_batch_size=20,
        episodes_per_task=20,
        inner_lr=0.1,
        policy_kwargs={"net_arch": [100, 100], "activation_fn": th.nn.ReLU},
        seed=seed,
        **extra,
    )
    rows = []
    start = time.perf_counter()
    for _ in range(iterations):
        model.learn(1, reset_num_timesteps=False, log_interval=None)
        rows.append({key: float(model.logger.name_to_value[key]) for key in KEYS})
    wall = time.perf_counter() - start
    env.close()
    return {"algo": algo, "iterations": iterations, "seed": seed, "wall_s": wall, "rows": rows}


def summary(result: dict) -> dict:
    rows = result["rows"]
    times = {key: float(np.median([r[key] for r in rows[1:]])) for key in KEYS[2:]}  # skip the first (warm-up)
    last = rows[-5:]
    return {
        **times,
        "post_last5": float(np.mean([r["meta/post_adaptation_return"] for r in last])),
        "pre_last5": float(np.mean([r["meta/pre_adaptation_return"] for r in last])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", nargs="+", default=list(ALGOS), choices=list(ALGOS))
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True)
    parser.add_argument("--compare", help="a JSON written by an earlier run of this script")
    args = parser.parse_args()
    th.set_num_threads(1)
    results = {"machine": platform.node(), "date": time.strftime("%Y-%m-%d %H:%M"), "runs": {}}
    for algo in args.algo:
        results["runs"][algo] = run(algo, args.iterations, args.seed)
    with open(args.out, "w") as file:
        json.dump(results, file, indent=1)
    earlier = json.loads(pathlib.Path(args.compare).read_text())["runs"] if args.compare else {}
    print("| algo | run | sampling s | update s | iteration s | pre (last 5) | post (last 5) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for algo, result in results["runs"].items():
        for label, res in (("before", earlier.get(algo)), ("after" if earlier else "this", result)):
            if res is None:
                continue
            s = summary(res)
            print(
                f"| {algo} | {label} | {s['time/sampling_s']:.2f} | {s['time/update_s']:.2f} | {s['time/iteration_s']:.2f} "
                f"| {s['pre_last5']:.2f} | {s['post_last5']:.2f} |"
            )


if __name__ == "__main__":
    main()
