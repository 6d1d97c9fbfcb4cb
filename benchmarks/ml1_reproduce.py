"""MetaWorld ML1 reach-v3 / push-v3 with MetaTRPO (MAML) and ANIL: train, evaluate, report, one run per (algo, seed).

Setting: 2x100 ReLU, inner step 0.1, KL bound 0.01, 10 goals x 10 episodes of 500 steps per meta-iteration
(100k env steps, pre- and post-adaptation), one sub-env per goal. The goals are those of ``metaworld.ML1(task,
seed=0)`` for every run (the run's ``--seed`` seeds the policy and the sampling), so all runs meet the same 50 train
and 50 held-out goals. Targets: reach, success after one step >= 0.9 on held-out goals in our protocol and in
MetaWorld's own evaluation; push, the curve towards the thesis' 100% (MAML-TRPO / ANIL-TRPO after 3,000 epochs).

    python benchmarks/ml1_reproduce.py train --env ml1_reach --algo meta_trpo --seed 0 --iterations 70
    python benchmarks/ml1_reproduce.py evaluate    # every trained model: our protocol and MetaWorld's
    python benchmarks/ml1_reproduce.py report      # table + curves into docs/results.md and docs/img

Files: ``benchmarks/results/<env>/<algo>_seed<k>/`` (``progress.csv``, ``run.json``, ``eval.json``) and the model
``benchmarks/models/<env>/<algo>_seed<k>.zip``.
"""

from __future__ import annotations

import argparse
import functools
import json
import pathlib
from typing import Any

import numpy as np
import torch as th
from cheetah_reproduce import (  # benchmarks/cheetah_reproduce.py
    ALGOS,
    LABELS,
    models_to_evaluate,
    run_commands,
    train_run,
    write_evaluation,
)
from report import draw_seed_curves, write_results_section  # benchmarks/report.py

import sb3_meta
from sb3_meta.common.evaluation import evaluate_adaptation
from sb3_meta.common.io import save_figure

ROOT = pathlib.Path(__file__).resolve().parent
DOCS = ROOT.parent / "docs"
GOALS_SEED, EVAL_SEED, TASKS, EPISODES, HORIZON, TEST_GOALS = 0, 2017, 10, 10, 500, 20
SETTING = {
    "line_search_shrinking_factor": 0.5,  # what these runs were made with (MetaTRPO's default then, 0.8 now)
    "meta_batch_size": TASKS,
    "episodes_per_task": EPISODES,
    "inner_lr": 0.1,
    "target_kl": 0.01,
    "policy_kwargs": {"net_arch": [100, 100], "activation_fn": th.nn.ReLU},
}
STEPS_PER_ITERATION = TASKS * EPISODES * HORIZON * 2
ENVS = {"ml1_reach": "reach-v3", "ml1_push": "push-v3"}
TARGET = {"ml1_reach": 0.9, "ml1_push": float("nan")}
#: the reading of each env's result (prose; the numbers above it are generated)
READING: dict[str, str] = {
    "ml1_reach": (
        "Reading: MAML, seed 0 for 70 meta-iterations (7M env steps, 61 min beside another run) and seed 1 for 20 "
        "(2M, what the session had time for). Seed 0: one inner step takes the success rate on 20 held-out goals from "
        "0.28 to 1.00 (every goal, every episode); seed 1, at 2M steps: 0.18 to 0.94. "
        "MetaWorld's own evaluation gives 1.00 for both: the >= 0.9 target is met in both "
        "protocols by both seeds. On the training batch the success after one step first reaches 0.9 at iteration 10 "
        "(seed 0) and 15 (seed 1) and stays at about 0.9-1.0 from there, while the success before the step wanders "
        "between 0.1 and 0.6: the meta-policy moves towards the region of the goals and the one step, on 10 "
        "episodes, points it at the goal, which is what MAML is meant to learn. Reach is the easy ML1 task; seed 0 "
        "used about 1/340 of the budget of the thesis' 3,000 iterations of 800k env steps. ANIL (only the output "
        "layer adapted), seed 0 for 30 iterations (3M env steps, 29 min beside another run): 0.20 before and 0.885 "
        "after one step on the held-out goals, just short of 0.9 in our protocol, and 1.00 in MetaWorld's. Its "
        "training-batch success after one step first reached 0.9 at iteration 11 like MAML's but stayed noisier "
        "(0.74-0.94 over the last 10 iterations, against MAML's 0.9-1.0). ANIL seed 1 (30 iterations, 3M env steps, "
        "41 min beside another run, 2026-12-18): 0.505 before and 0.99 after one step, 1.00 in MetaWorld's evaluation, "
        "so the target is met by that seed in both protocols; its training-batch success after one step reached 0.9 "
        "at iteration 9 and was 1.00 over each of the last 10. Its meta-policy already solves half the goals before "
        "the step (seed 0's a fifth): the two seeds found different meta-policies at the same budget, and seed 0's "
        "0.885 is a seed falling just short, not a limit of adapting the head alone."
    ),
    "ml1_push": (
        "Reading: one seed of MAML, 36 meta-iterations (3.6M env steps, 57 min beside another run), 1.2% of the "
        "thesis' 3,000 iterations in iterations and 0.15% in env steps (the thesis ran an early MetaWorld, before v2, "
        "with 9-D observations, through learn2learn's wrappers; v3's tasks and rewards differ, so its numbers are a "
        "direction, not a comparison). Push is learning but far from the thesis' "
        "100%: on 20 held-out goals the success rate is 0.10 before and 0.16 after one step, and on the training batch "
        "the return after one step rose steadily (about 100 over iterations 1-6, 470 over 31-36) with the success "
        "rate at 0.10-0.12 at the end, so the budget, not a plateau, is what stops it here; at this machine's "
        "~1.2k push steps/s the thesis' budget is about 23 days. MetaWorld's evaluation gives 1.00 for the same "
        "model, which shows how its count is biased on ML1: evaluation episodes end at the first success, and the first "
        "3 episodes to finish across the 20 sub-envs are the ones counted for the (single) task class, so a few goals "
        "solved early fill the count. Our protocol counts every goal's episodes; read MetaWorld's number for ML1 with "
        "that in mind (on reach both say 1.00, and ours is the one that checks every goal)."
    ),
}


def make_env(env_name: str, n_envs: int, seed: int, split: str = "train") -> Any:
    """``n_envs`` sub-envs of ML1(task) with the fixed goal set of ``GOALS_SEED``; ``seed`` seeds the sampling."""
    return sb3_meta.ML1Env(ENVS[env_name], n_envs=n_envs, seed=seed, split=split, env_kwargs={"seed": GOALS_SEED})


def train(args: argparse.Namespace) -> None:
    train_run(args, "ml1_reproduce.py", functools.partial(make_env, args.env, TASKS), STEPS_PER_ITERATION,
              {**SETTING, **ALGOS[args.algo]}, extra={"task": ENVS[args.env], "goals_seed": GOALS_SEED})  # fmt: skip


def evaluate(args: argparse.Namespace) -> None:
    from sb3_meta.integrations import metaworld_evaluate

    for env_name, task in ENVS.items():
        if env_name not in args.env or not (ROOT / "results" / env_name).is_dir():
            continue
        env = make_env(env_name, TEST_GOALS, EVAL_SEED, split="test")
        for folder, model in models_to_evaluate(env_name, args.force):
            result = evaluate_adaptation(model, env, n_tasks=TEST_GOALS, seed=EVAL_SEED, adapt_steps=(0, 1),
                                         episodes_per_task=EPISODES)  # fmt: skip
            th.manual_seed(EVAL_SEED)
            scored = metaworld_evaluate(model, "ML1", task, seed=GOALS_SEED)  # MetaWorld's defaults, 2 rounds
            print(f"MetaWorld's evaluation: success {scored.mean_success_rate:.3f}, return {scored.mean_return:.1f}")
            keys = ("mean_success_rate", "mean_return", "num_evals", "adaptation_episodes", "evaluation_episodes")
            write_evaluation(folder, result, EPISODES, metaworld={key: getattr(scored, key) for key in keys})
        env.close()


def report(args: argparse.Namespace) -> None:
    import matplotlib.pyplot as plt
    import pandas as pd

    lines = [
        "## MetaWorld ML1 reach-v3 / push-v3 at 100k env steps per meta-iteration",
        "",
        "Generated by `python benchmarks/ml1_reproduce.py report` from `benchmarks/results/ml1_*/` (do not edit by "
        f"hand). Setting: {TASKS} goals x {EPISODES} episodes of {HORIZON} steps per meta-iteration "
        f"({STEPS_PER_ITERATION // 1000}k env steps, pre- and post-adaptation), 2x100 ReLU, inner step 0.1, KL 0.01, "
        f"the goals of `metaworld.ML1(task, seed={GOALS_SEED})`. Success: `info[\"success\"]` at any step of an "
        f"episode. Our protocol: {TEST_GOALS} held-out goals, {EPISODES} episodes each before the step and after it. "
        "MetaWorld's: `metaworld.evaluation.metalearning_evaluation` through `sb3_meta.integrations.metaworld_evaluate` "
        "(20 sub-envs over the first 40 held-out goals, 2 rounds, one step on 10 episodes, 3 evaluation episodes that "
        "end at the first success).",
        "",
        "Commands: `python benchmarks/ml1_reproduce.py train --env <env> --algo <algo> --seed <k> --iterations <n>` "
        "(one torch thread, beside one other run on the 2-vCPU machine), then `... evaluate` and `... report`.",
    ]  # fmt: skip
    header = [
        "| task | algorithm | seed | iterations | env steps | wall | success before | after 1 step "
        "| MetaWorld's evaluation | return before / after | target | date |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]  # fmt: skip
    for env_name, task in ENVS.items():
        results_dir = ROOT / "results" / env_name
        if not results_dir.is_dir():
            continue
        lines += ["", f"### {env_name} ({task})", "", *header]
        curves: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        for folder in sorted(results_dir.iterdir()):
            run_file, eval_file = folder / "run.json", folder / "eval.json"
            if not (run_file.exists() and eval_file.exists()):
                continue
            run, evaluation = json.loads(run_file.read_text()), json.loads(eval_file.read_text())
            progress = pd.read_csv(folder / "progress.csv")
            curves.setdefault(run["algo"], []).append(
                (
                    progress["time/total_timesteps"].to_numpy() / 1e6,
                    progress["meta/post_adaptation_success"].to_numpy(),
                    progress["meta/pre_adaptation_success"].to_numpy(),
                )
            )
            rows = {row["steps"]: row for row in evaluation["summary"]}
            target = TARGET[env_name]
            met = "n/a" if np.isnan(target) else f"≥ {target:g} (both): " + (
                "met" if min(rows[1]["success_mean"], evaluation["metaworld"]["mean_success_rate"]) >= target
                else "not met"
            )  # fmt: skip
            lines.append(
                f"| {task} | {LABELS[run['algo']]} | {run['seed']} | {run['iterations']} | "
                f"{run['env_steps'] / 1e6:.1f}M | {run['train_time_s'] / 60:.0f} min | {rows[0]['success_mean']:.2f} | "
                f"{rows[1]['success_mean']:.2f} | {evaluation['metaworld']['mean_success_rate']:.2f} | "
                f"{rows[0]['return_mean']:.0f} / {rows[1]['return_mean']:.0f} | {met} | {run['finished'][:10]} |"
            )
        if curves:
            fig, ax = plt.subplots(figsize=(6, 3.6))
            for algo, runs in curves.items():
                draw_seed_curves(ax, runs, LABELS[algo])
            ax.set_xlabel("env steps (millions)")
            ax.set_ylabel("success rate over the meta-batch")
            ax.set_ylim(-0.02, 1.02)
            ax.set_title(f"ML1 {task}: training curves", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
            fig.tight_layout()
            image = DOCS / "img" / f"{env_name}_curves.png"
            save_figure(fig, image)
            plt.close(fig)
            lines += ["", f"![{env_name} curves](img/{image.name})"]
        lines += ["", READING.get(env_name, ""), ""]
    print(write_results_section(lines, "ml1"))


def main() -> None:
    run_commands(__doc__ or "", list(ENVS), 70, {"train": train, "evaluate": evaluate, "report": report})


if __name__ == "__main__":
    main()
