"""Reproduction runs of MetaTRPO, MetaPPO and ANIL against published numbers, on a CPU budget you choose.

Presets (``--env``); 2D navigation (MAML's Table 4) has its own script, ``benchmarks/navigation_table4.py``:

- ``cheetah_dir``: HalfCheetahDir, H=200, 2x100 ReLU, inner step 0.1, on a reduced batch of 10 tasks x 10 episodes
  (the paper uses 40 x 20); return after 1 step on both directions (MAML paper Table 5: 293; ANIL paper: MAML 170,
  ANIL 363).
- ``ml1_reach``, ``ml1_push``: MetaWorld ML1 (v3), 10 tasks x 5 episodes of 500 steps; success rate before/after
  one step on 10 test goals, and MetaWorld's own ``metalearning_evaluation`` through sb3_meta's adapter.

    python benchmarks/maml_reproduce.py --env cheetah_dir --algo meta_trpo anil_trpo --iterations 60 --markdown
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
import torch as th

import sb3_meta
from sb3_meta.common.evaluation import evaluate_adaptation
from sb3_meta.maml import MetaPPO, MetaTRPO

ALGOS: dict[str, tuple[type, dict[str, Any]]] = {
    # exact Hessian-vector products and the line-search factor (MetaTRPO's default then), as recorded in docs/results.md
    "meta_trpo": (MetaTRPO, {"hvp_subsample": 1.0, "line_search_shrinking_factor": 0.5}),
    "anil_trpo": (MetaTRPO, {"adapt_layers": "head", "hvp_subsample": 1.0, "line_search_shrinking_factor": 0.5}),
    "meta_ppo": (MetaPPO, {"learning_rate": 3e-4, "n_epochs": 5, "clip_range": 0.2}),
    "anil_ppo": (MetaPPO, {"adapt_layers": "head", "learning_rate": 3e-4, "n_epochs": 5, "clip_range": 0.2}),
}
RELU_2X100 = {"net_arch": [100, 100], "activation_fn": th.nn.ReLU}
# preset -> settings; "paper" maps a number of adaptation steps to the published return (or success rate)
PRESETS: dict[str, dict[str, Any]] = {
    "cheetah_dir": {
        "make_env": lambda seed, split, n: sb3_meta.HalfCheetahDirEnv(n_envs=n, seed=seed, split=split),
        "meta_batch_size": 10, "episodes_per_task": 10, "horizon": 200, "n_envs": 20,
        "test_tasks": 2, "adapt_steps": (0, 1), "metric": "return",
        "paper": {1: 293.0}, "source": "MAML paper, Table 5 (ANIL paper: MAML 170, ANIL 363)",
    },
    "ml1_reach": {
        "make_env": lambda seed, split, n: sb3_meta.ML1Env("reach-v3", n_envs=n, seed=seed, split=split),
        "meta_batch_size": 10, "episodes_per_task": 5, "horizon": 500, "n_envs": 10,
        "test_tasks": 10, "adapt_steps": (0, 1), "metric": "success", "metaworld": "reach-v3",
        "paper": {}, "source": "MetaWorld ML1 (v3)",
    },
    "ml1_push": {
        "make_env": lambda seed, split, n: sb3_meta.ML1Env("push-v3", n_envs=n, seed=seed, split=split),
        "meta_batch_size": 10, "episodes_per_task": 5, "horizon": 500, "n_envs": 10,
        "test_tasks": 10, "adapt_steps": (0, 1), "metric": "success", "metaworld": "push-v3",
        "paper": {}, "source": "MetaWorld ML1 (v3)",
    },
}  # fmt: skip


def run(preset_name: str, algo: str, seed: int, iterations: int, metaworld_eval: bool) -> dict[str, Any]:
    preset = PRESETS[preset_name]
    algo_class, extra = ALGOS[algo]
    env = preset["make_env"](seed, "train", preset["n_envs"])
    model = algo_class(
        "MlpPolicy",
        env,
        meta_batch_size=preset["meta_batch_size"],
        episodes_per_task=preset["episodes_per_task"],
        inner_lr=0.1,
        policy_kwargs=RELU_2X100,
        seed=seed,
        **extra,
    )
    steps_per_iteration = preset["meta_batch_size"] * preset["episodes_per_task"] * preset["horizon"] * 2
    start = time.perf_counter()
    model.learn(iterations * steps_per_iteration)
    train_time = time.perf_counter() - start
    test_env = preset["make_env"](1000 + seed, "test", preset["n_envs"])
    result = evaluate_adaptation(
        model, test_env, split="test", n_tasks=preset["test_tasks"], adapt_steps=preset["adapt_steps"], seed=seed
    )
    record: dict[str, Any] = {
        "env": preset_name,
        "algo": algo,
        "seed": seed,
        "iterations": iterations,
        "env_steps": model.num_timesteps,
        "train_time_s": train_time,
        "returns": {k: result.mean_return(k) for k in result.adapt_steps},
        "success": {k: result.success_rate(k) for k in result.adapt_steps},
        "table": result.table(),
    }
    if metaworld_eval and "metaworld" in preset:
        from sb3_meta.integrations import metaworld_evaluate

        scored = metaworld_evaluate(
            model, "ML1", preset["metaworld"], num_evals=1, meta_batch_size=10, total_tasks_per_cls=10, seed=seed
        )
        record["metaworld_success"] = scored.mean_success_rate
        record["metaworld_return"] = scored.mean_return
    env.close()
    test_env.close()
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="cheetah_dir", choices=list(PRESETS))
    parser.add_argument("--algo", nargs="+", default=["meta_trpo", "anil_trpo", "meta_ppo"], choices=list(ALGOS))
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--num-threads", type=int, default=1)
    parser.add_argument("--no-metaworld-eval", action="store_true", help="skip MetaWorld's own evaluation (ML1 presets)")
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--json", default="", help="append each run as a JSON line to this file")
    args = parser.parse_args()
    th.set_num_threads(args.num_threads)
    preset = PRESETS[args.env]
    metric = "returns" if preset["metric"] == "return" else "success"
    steps = preset["adapt_steps"]
    rows = []
    for algo in args.algo:
        runs = [run(args.env, algo, seed, args.iterations, not args.no_metaworld_eval) for seed in args.seeds]
        for r in runs:
            print(
                f"{args.env} {algo} seed {r['seed']}: {r['env_steps']} env steps, {r['train_time_s']:.0f} s\n{r['table']}",
                flush=True,
            )
            if "metaworld_success" in r:
                print(f"MetaWorld's metalearning_evaluation: success {r['metaworld_success']:.3f}", flush=True)
            if args.json:
                with open(args.json, "a") as file:
                    file.write(json.dumps({k: v for k, v in r.items() if k != "table"}) + "\n")
        cells = [f"{np.mean([r[metric][k] for r in runs]):.3f} ± {np.std([r[metric][k] for r in runs]):.3f}" for k in steps]
        seconds = np.mean([r["train_time_s"] for r in runs]) / args.iterations
        extra = ""
        if any("metaworld_success" in r for r in runs):
            extra = f"{np.mean([r['metaworld_success'] for r in runs]):.3f}"
        rows.append((algo, cells, seconds, runs[0]["env_steps"], extra))
    if args.markdown:
        header = " | ".join(f"{preset['metric']} after {k}" for k in steps)
        print(f"\n| algorithm | iterations | env steps | seeds | {header} | MetaWorld eval success | s / iteration |")
        print("|" + " --- |" * (len(steps) + 6))
        for algo, cells, seconds, env_steps, extra in rows:
            row = [algo, str(args.iterations), str(env_steps), str(len(args.seeds)), *cells, extra or "-", f"{seconds:.2f}"]
            print("| " + " | ".join(row) + " |")
        if preset["paper"]:
            paper = " | ".join(f"{preset['paper'][k]:.2f}" if k in preset["paper"] else "-" for k in steps)
            print(f"| {preset['source']} | | | | {paper} | - | - |")


if __name__ == "__main__":
    main()
