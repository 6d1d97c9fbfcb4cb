"""``python -m sb3_meta ...``: the command line.

* ``demo`` meta-trains MetaTRPO on 2D navigation and prints return before/after adaptation on
  held-out goals; it also draws the trajectories before and after adaptation.
* ``train`` is rl-baselines3-zoo's training command with sb3_meta's algorithms registered
  (:mod:`sb3_meta.integrations.rl_zoo3`): ``python -m sb3_meta train --algo meta_trpo --env sb3_meta/ML1-push-v3``
  reads ``sb3_meta/zoo_configs/meta_trpo.yml``; every zoo flag works (``python -m sb3_meta train -h`` lists them).
* ``evaluate`` runs the meta-test protocol on a run folder ``train`` wrote, prints the before/after table
  and plots it (``--metaworld`` adds MetaWorld's own evaluation for ML benchmarks).
* ``plot`` draws learning curves of run folders, mean ± std across seeds (or rliable's IQM with ``--rliable``).
* ``record-video`` / ``enjoy`` render a run's meta-policy and adapted policies on a held-out task (:mod:`sb3_meta.watch`).
* ``zoo SCRIPT`` runs rl-baselines3-zoo's own ``enjoy``, ``record_video``, ``push_to_hub`` or ``load_from_hub`` with
  sb3_meta's algorithms registered (they play the meta-policy without adaptation).

Bad input (unknown algorithm or env id, a key the algorithm does not accept, a missing run folder...)
gets one ``error:`` line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_meta.common.io import atomic_write_text, save_figure
from sb3_meta.common.plots import plot_adaptation
from sb3_meta.watch import WatchUsageError, add_watch_commands

__all__ = ["main"]


def _set_threads(n: int) -> None:
    import torch as th

    th.set_num_threads(n)


def demo(args: argparse.Namespace) -> int:
    """Meta-train MetaTRPO on Navigation2D, then meta-test on held-out goals."""
    _set_threads(args.num_threads)
    import torch as th

    import sb3_meta
    from sb3_meta.common.evaluation import evaluate_adaptation
    from sb3_meta.maml import MetaTRPO

    meta_batch_size, episodes = args.meta_batch_size, args.episodes_per_task
    env = sb3_meta.Navigation2DEnv(n_envs=meta_batch_size * episodes, seed=args.seed)
    model = MetaTRPO(
        "MlpPolicy",
        env,
        meta_batch_size=meta_batch_size,
        episodes_per_task=episodes,
        inner_lr=0.5,  # MAML's released point script (maml_trpo_point.py); tested at 0.5, then 0.25
        target_kl=0.01,
        hvp_subsample=args.hvp_subsample,
        policy_kwargs={"net_arch": [100, 100], "activation_fn": th.nn.ReLU},
        seed=args.seed,
        verbose=0,
    )
    steps_per_iteration = meta_batch_size * episodes * 100 * 2
    print(
        f"Meta-training MetaTRPO on 2D navigation: {args.iterations} meta-iterations of {meta_batch_size} tasks x "
        f"{episodes} episodes (H=100), {steps_per_iteration} env steps each."
    )
    # MAML's Table 4 protocol: per goal and step, every path of a 4,000-timestep batch over 40 sub-envs
    test_env = sb3_meta.Navigation2DEnv(n_envs=args.test_tasks * 40, seed=args.seed + 1, split="test")
    goals = test_env.sample_tasks(args.test_tasks, seed=args.seed)
    protocol: dict[str, Any] = {"tasks": goals, "adapt_steps": (0, 1, 2, 3), "batch_timesteps": 4000}
    before = evaluate_adaptation(model, test_env, **protocol)
    start = time.perf_counter()
    model.learn(args.iterations * steps_per_iteration, progress_bar=not args.no_progress_bar)
    elapsed = time.perf_counter() - start
    after = evaluate_adaptation(model, test_env, **protocol)
    print(f"\nMeta-training took {elapsed:.0f} s ({elapsed / args.iterations:.2f} s per meta-iteration).")
    print(f"\nHeld-out goals, before meta-training:\n{before.table()}")
    print(f"\nHeld-out goals, after meta-training:\n{after.table()}")
    print(
        f"\nReturn on {len(goals)} held-out goals: {after.mean_return(0):.2f} before adaptation, "
        + ", ".join(f"{after.mean_return(k):.2f} after {k} step{'s' if k > 1 else ''}" for k in (1, 2, 3))
        + " (MAML paper, Table 4: -40.41 / -11.68 / -3.33 / -3.23; MAML's released script trains 100 iterations)."
    )
    if args.plot:
        from sb3_meta.envs.navigation import plot_navigation_trajectories

        tasks = test_env.sample_tasks(4, seed=args.seed + 2)
        print(f"Paths before and after 1 and 2 adaptation steps: {plot_navigation_trajectories(model, tasks, args.plot)}")
    if args.save:
        model.save(args.save)
        print(f"Model saved to {args.save}")
    return 0


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _int_at_least(text, 1)


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _int_at_least(text, 0)


def _int_at_least(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be {'positive' if minimum == 1 else f'at least {minimum}'}, got {value}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite positive number, got {text}")
    return value


def fraction(text: str) -> float:
    """argparse type: a number in (0, 1]."""
    value = positive_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
    return value


def device(text: str) -> str:
    """argparse type: a torch device name (``cpu``, ``cuda``, ``cuda:1``, ``mps``, ``auto``)."""
    import torch as th

    if text == "auto":
        return text
    try:
        th.device(text)
    except RuntimeError:
        raise argparse.ArgumentTypeError(f"unknown torch device {text!r} (accepted: auto, cpu, cuda, cuda:N, mps)") from None
    return text


class UsageError(ValueError):
    """Bad command-line input: ``main`` prints its one-line message and returns 2."""


def _zoo() -> Any:
    """:mod:`sb3_meta.integrations.rl_zoo3`, or a :class:`UsageError` naming the missing extra."""
    try:
        import sb3_meta.integrations.rl_zoo3 as zoo
    except ImportError as error:
        raise UsageError(str(error)) from error
    return zoo


def train(args: argparse.Namespace, zoo_argv: Sequence[str]) -> int:
    """rl-baselines3-zoo's training command with sb3_meta's algorithms registered."""
    _zoo().train(zoo_argv)
    return 0


def zoo_script(args: argparse.Namespace, script_argv: Sequence[str]) -> int:
    """rl-baselines3-zoo's own scripts (``enjoy``, ``record_video``, ``push_to_hub``, ``load_from_hub``) on our runs."""
    _zoo().run_zoo_script(script_argv)
    return 0


def _metaworld_benchmark(env_id: str) -> tuple[str, str | None] | None:
    name = env_id.removeprefix("sb3_meta/")
    if name.startswith("ML1-"):
        return "ML1", name.removeprefix("ML1-")
    if name in ("ML10-v0", "ML45-v0"):
        return name.removesuffix("-v0"), None
    return None


def _evaluation_protocol(args: argparse.Namespace, own: dict[str, Any] | None, inner_steps: int) -> tuple[dict[str, Any], str]:
    """``evaluate_adaptation``'s protocol arguments and where they come from: the flags given, the rest from the run's
    own evaluator (``own``, :meth:`ZooRun.evaluation_protocol`), else evaluate's defaults."""
    defaults: dict[str, Any] = {
        "n_tasks": 10,
        "adapt_steps": list(range(inner_steps + 1)),
        "episodes_per_task": None,
        "batch_timesteps": None,
        "inner_lr": None,
    }
    protocol = dict(defaults if own is None else {key: own[key] for key in defaults})
    overridden = []
    for key, flag, value in (
        ("n_tasks", "--n-tasks", args.n_tasks),
        ("adapt_steps", "--adapt-steps", args.adapt_steps or None),
        ("inner_lr", "--inner-lr", args.inner_lr),
    ):
        if value is not None:
            protocol[key] = value
            overridden.append(flag)
    if args.episodes is not None or args.batch_timesteps is not None:  # one way of counting replaces the other
        protocol.update(episodes_per_task=args.episodes, batch_timesteps=args.batch_timesteps)
        overridden.append("--episodes" if args.episodes is not None else "--batch-timesteps")
    protocol["adapt_steps"] = tuple(protocol["adapt_steps"])
    source = "evaluate's defaults" if own is None else str(own["source"])
    if overridden:
        source += f", with {', '.join(overridden)}"
    return protocol, source


def evaluate(args: argparse.Namespace) -> int:
    """Meta-test a trained model folder: return and success before adaptation and after each step, on held-out tasks.

    The model zip, ``vecnormalize.pkl`` and the replay buffer are pickles, and the run's ``--gym-packages`` and env
    wrappers are imported: loading them can run any code their author put in them. Evaluate runs from a source you
    trust only (``plot`` runs nothing from a run folder).
    """
    _set_threads(args.num_threads)
    from sb3_meta.common.evaluation import evaluate_adaptation

    zoo = _zoo()
    run = zoo.run_folder_of(args)
    folder = run.folder
    if not zoo.is_meta_algorithm(run.algo):
        raise UsageError(
            f"{folder} holds a {run.algo} run: evaluate meta-tests sb3_meta's algorithms "
            f"({', '.join(zoo.meta_algorithms())}); use `python -m rl_zoo3.enjoy` for the zoo's own."
        )
    benchmark = _metaworld_benchmark(run.env_id)
    if args.metaworld and benchmark is None:
        raise UsageError(f"--metaworld needs a MetaWorld ML run (sb3_meta/ML1-<task>, ML10-v0, ML45-v0), not {run.env_id}.")
    env = run.make_env(n_envs=args.n_envs, split=args.split, seed=args.seed)
    model = run.load_model(env=env, load_best=args.load_best, checkpoint=args.load_checkpoint, device=args.device)
    if args.episodes is not None and args.batch_timesteps is not None:
        raise UsageError("evaluate takes --episodes or --batch-timesteps, not both.")
    protocol, source = _evaluation_protocol(args, run.evaluation_protocol(), int(getattr(model, "inner_steps", 1)))
    result = evaluate_adaptation(model, env, split=args.split, seed=args.seed, **protocol)
    model_path = run.model_path(args.load_best, args.load_checkpoint)
    print(f"{run.algo} on {run.env_id}, {model_path}: {args.split} tasks, meta-test protocol of {source}")
    print(result.table())
    summary: dict[str, Any] = {
        "algo": run.algo,
        "env": run.env_id,
        "model": str(model_path),
        "split": args.split,
        "seed": args.seed,
        "episodes_per_task": result.episodes_per_task,
        "protocol": result.protocol,
        "batch_timesteps": result.batch_timesteps,
        "step_sizes": result.step_sizes,
        "n_tasks": len(result.tasks),
        "protocol_source": source,
        "rows": result.summary(),
    }
    if args.metaworld and benchmark is not None:
        from sb3_meta.integrations.metaworld import metaworld_evaluate

        name, task_name = benchmark
        horizon = run.env_kwargs.get("max_episode_steps")  # MetaWorld's 500 unless training used another
        scores = metaworld_evaluate(
            model,
            name,
            task_name,
            num_evals=args.metaworld_evals,
            max_episode_steps=horizon,
            seed=args.seed,
            inner_lr=args.inner_lr,
        )
        print(
            f"\nMetaWorld's metalearning_evaluation ({name}{'' if task_name is None else ' ' + task_name}, "
            f"{scores.num_evals} rounds, {scores.adaptation_steps} step(s) of {scores.adaptation_episodes} episodes): "
            f"success rate {scores.mean_success_rate:.3f}, return {scores.mean_return:.1f}"
        )
        for task, rate in scores.success_rate_per_task.items():
            print(f"  {task}: {rate:.3f}")
        summary["metaworld"] = {
            "mean_success_rate": scores.mean_success_rate,
            "mean_return": scores.mean_return,
            "success_rate_per_task": scores.success_rate_per_task,
        }
    plot_path = str(folder / "adaptation.png") if args.plot is None else args.plot
    if plot_path:
        print(f"Plot: {plot_adaptation(result, plot_path, f'{run.algo} on {run.env_id} ({args.split} tasks)')}")
    if args.json:
        atomic_write_text(args.json, json.dumps(summary, indent=2))
        print(f"Summary: {args.json}")
    env.close()
    return 0


def plot(args: argparse.Namespace) -> int:
    """Learning curves of run folders: mean ± std across the runs (seeds) of each algorithm and env."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sb3_meta.common.statistics import bootstrap_ci, interquartile_mean

    zoo = _zoo()
    if not 0.0 <= args.smooth < 1.0:
        raise UsageError(f"--smooth must be in [0, 1) (0: none, the thesis uses 0.8), got {args.smooth}.")
    paths = list(args.runs)
    if args.algo or args.env:
        if not (args.algo and args.env):
            raise UsageError("plot --algo needs --env (and the other way round).")
        for algo in args.algo:
            for env_id in args.env:
                paths += sorted(Path(args.log_folder, algo).glob(f"{zoo.EnvironmentName(env_id)}_[0-9]*"))
    if not paths:
        raise UsageError("plot needs run folders (or folders holding them), or --algo and --env with -f LOG_FOLDER.")
    folders = zoo.find_run_folders(paths)
    if not folders:
        raise UsageError(f"no run folders of `python -m sb3_meta train` in {', '.join(map(str, paths))}.")
    groups: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    runs = [zoo.load_zoo_run(folder) for folder in folders]
    several_envs = len({run.env_id for run in runs}) > 1
    for run in runs:
        x, y = zoo.learning_curve(run, args.key, args.x, args.source, args.adapt_steps, args.metric)
        if args.smooth > 0:
            y = zoo.exponential_smoothing(y, args.smooth)
        label = f"{run.algo} {run.env_id}" if several_envs else run.algo
        groups.setdefault(label, []).append((x, y))

    figure, ax = plt.subplots(figsize=(6, 4))
    statistic = "IQM [95% CI]" if args.rliable else "mean ± std"
    print(f"{'runs':>4} | {f'final ({statistic})':>22} | group")
    for label, curves in groups.items():
        start, stop = max(c[0][0] for c in curves), min(c[0][-1] for c in curves)
        grid = np.linspace(start, stop, 200) if stop > start else np.array([stop])
        values = np.stack([np.interp(grid, x, y) for x, y in curves])
        runs_label = f"{label} ({len(curves)} run{'s' if len(curves) > 1 else ''})"
        if args.rliable:  # IQM across runs and its 95% bootstrap interval, as the zoo's --rliable reports
            center = interquartile_mean(values, axis=0)
            low, high = bootstrap_ci(values)
            summary = f"{center[-1]:.3f} [{low[-1]:.3f}, {high[-1]:.3f}]"
        else:
            center, spread = values.mean(axis=0), values.std(axis=0)
            low, high = center - spread, center + spread
            summary = f"{center[-1]:.3f} ± {spread[-1]:.3f}"
        (line,) = ax.plot(grid, center, label=runs_label)
        ax.fill_between(grid, low, high, color=line.get_color(), alpha=0.2)
        print(f"{len(curves):>4} | {summary:>22} | {label}")
    name = args.key if args.source == "progress" else f"eval {args.metric}"
    ax.set_xlabel(args.x if args.source == "progress" else "timesteps")
    ax.set_ylabel(name)
    ax.set_title(f"{name} ({statistic} across runs{f', smoothing {args.smooth}' if args.smooth else ''})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    figure.tight_layout()
    save_figure(figure, args.output, dpi=110)
    plt.close(figure)
    print(f"Plot: {args.output}")
    return 0


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments that name a run folder (``run_folder_of`` in :mod:`sb3_meta.integrations.rl_zoo3.runs` reads them)
    and the modules its env needs."""
    parser.add_argument("folder", nargs="?", help="the run folder, e.g. logs/meta_trpo/sb3_meta-Navigation2D-v0_1")
    parser.add_argument("--algo", help="with --env: find the run in -f LOG_FOLDER instead")
    parser.add_argument("--env", help="env id of the run")
    parser.add_argument("-f", "--log-folder", default="logs", help="log folder (default: logs)")
    parser.add_argument("--exp-id", type=non_negative_int, default=0, help="run id (default 0: the latest)")
    parser.add_argument("--load-best", action="store_true", help="best_model.zip instead of the final model")
    parser.add_argument(
        "--gym-packages",
        nargs="+",
        default=[],
        help="modules to import first, which register the env (as the zoo's flag; the run's own are imported too)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sb3_meta", description="sb3_meta: meta-RL for Stable-Baselines3.")
    commands = parser.add_subparsers(dest="command", required=True)
    demo_parser = commands.add_parser("demo", help="meta-train MetaTRPO on 2D navigation and meta-test it")
    demo_parser.add_argument("--iterations", type=positive_int, default=40, help="meta-iterations (default: 40)")
    demo_parser.add_argument("--meta-batch-size", type=positive_int, default=20)
    demo_parser.add_argument("--episodes-per-task", type=positive_int, default=20)
    demo_parser.add_argument(
        "--hvp-subsample", type=fraction, default=0.25, help="fraction of tasks in MetaTRPO's Hessian-vector products"
    )
    demo_parser.add_argument("--test-tasks", type=positive_int, default=40, help="held-out goals to meta-test on")
    demo_parser.add_argument("--seed", type=int, default=0)
    demo_parser.add_argument("--num-threads", type=positive_int, default=1, help="torch threads (1 is fastest on small CPUs)")
    demo_parser.add_argument("--plot", default="demo_trajectories.png", help="trajectory plot path ('' for none)")
    demo_parser.add_argument("--save", default="", help="save the model to this path")
    demo_parser.add_argument("--no-progress-bar", action="store_true")
    demo_parser.set_defaults(func=demo)

    train_parser = commands.add_parser(
        "train",
        add_help=False,
        help="rl-baselines3-zoo's training command with sb3_meta's algorithms (python -m sb3_meta train -h for its flags)",
        description="rl_zoo3.train with sb3_meta's algorithms registered; hyperparameters from sb3_meta/zoo_configs/.",
    )
    train_parser.set_defaults(func=train)
    zoo_parser = commands.add_parser(
        "zoo",
        add_help=False,
        help="rl-baselines3-zoo's own scripts with sb3_meta's algorithms: zoo enjoy | record_video | push_to_hub | "
        "load_from_hub ARGS (the meta-policy without adaptation)",
    )
    zoo_parser.set_defaults(func=zoo_script)

    evaluate_parser = commands.add_parser(
        "evaluate",
        help="meta-test a model folder written by `train`",
        description="Meta-test a run folder of `train`: by default with its own evaluator's protocol (the tasks, "
        "steps and episodes or batch timesteps its --eval-freq or MetaEvalCallback used, from evaluations.npz or "
        "config.yml); each flag given replaces that part. The output says which protocol it used.",
    )
    add_run_arguments(evaluate_parser)
    evaluate_parser.add_argument(
        "--load-checkpoint", type=non_negative_int, help="rl_model_<N>_steps.zip instead of the final model"
    )
    evaluate_parser.add_argument("--split", default="test", choices=["test", "train"], help="task split (default: test)")
    evaluate_parser.add_argument(
        "--n-tasks", type=positive_int, help="tasks to meta-test on (default: as the run's evaluator, else 10; MAML: 40)"
    )
    evaluate_parser.add_argument(
        "--adapt-steps",
        type=non_negative_int,
        nargs="+",
        help="adaptation steps to report (default: as the run's evaluator, else 0..inner_steps)",
    )
    evaluate_parser.add_argument(
        "--episodes",
        type=positive_int,
        help="episodes per task and step (default: as the run's evaluator, else the model's episodes_per_task)",
    )
    evaluate_parser.add_argument(
        "--batch-timesteps",
        type=positive_int,
        help="MAML's Table 4 protocol instead of --episodes: the paths of a batch of this many timesteps per task and step",
    )
    evaluate_parser.add_argument(
        "--inner-lr",
        type=positive_float,
        nargs="+",
        help="test-time step sizes, one per step, the last repeating (default: the model's, MAML's alpha then alpha/2)",
    )
    evaluate_parser.add_argument("--n-envs", type=positive_int, help="sub-envs (default: as in training)")
    evaluate_parser.add_argument("--seed", type=int, default=0, help="seeds the task draw and the env")
    evaluate_parser.add_argument("--plot", help="plot path (default: <folder>/adaptation.png; '' for none)")
    evaluate_parser.add_argument("--json", help="also write the numbers to this JSON file")
    evaluate_parser.add_argument("--metaworld", action="store_true", help="also run MetaWorld's metalearning_evaluation")
    evaluate_parser.add_argument(
        "--metaworld-evals", type=positive_int, default=2, help="MetaWorld evaluation rounds (default: 2)"
    )
    evaluate_parser.add_argument("--device", type=device, default="cpu", help="torch device (default: cpu)")
    evaluate_parser.add_argument("--num-threads", type=positive_int, default=1, help="torch threads")
    evaluate_parser.set_defaults(func=evaluate)

    plot_parser = commands.add_parser("plot", help="learning curves across seeds (mean ± std)")
    plot_parser.add_argument("runs", nargs="*", help="run folders, or folders holding them")
    plot_parser.add_argument("--algo", nargs="+", help="with --env: the runs in -f LOG_FOLDER")
    plot_parser.add_argument("--env", nargs="+", help="env ids")
    plot_parser.add_argument("-f", "--log-folder", default="logs", help="log folder (default: logs)")
    plot_parser.add_argument(
        "--source",
        default="progress",
        choices=["progress", "eval"],
        help="progress.csv (one row per meta-iteration) or evaluations.npz (--eval-freq)",
    )
    plot_parser.add_argument("--key", default="meta/post_adaptation_return", help="progress.csv column to plot")
    plot_parser.add_argument("--x", default="time/total_timesteps", help="progress.csv column of the x axis")
    plot_parser.add_argument("--metric", default="return", choices=["return", "success"], help="with --source eval")
    plot_parser.add_argument(
        "--adapt-steps", type=non_negative_int, help="with --source eval: after this many steps (default: the most)"
    )
    plot_parser.add_argument("--smooth", type=float, default=0.0, help="exponential smoothing in [0, 1) (thesis: 0.8)")
    plot_parser.add_argument(
        "--rliable", action="store_true", help="IQM across runs with a 95%% bootstrap CI (rliable's), not mean ± std"
    )
    plot_parser.add_argument("-o", "--output", default="learning_curves.png", help="plot path")
    plot_parser.set_defaults(func=plot)
    add_watch_commands(commands, add_run_arguments, positive_int, non_negative_int, device)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m sb3_meta``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    try:
        if args.command == "train":
            return train(args, argv[argv.index("train") + 1 :])
        if args.command == "zoo":
            return zoo_script(args, argv[argv.index("zoo") + 1 :])
        if unknown:
            parser.error(f"unrecognized arguments: {' '.join(unknown)}")
        return int(args.func(args))
    except ValueError as error:
        zoo = sys.modules.get("sb3_meta.integrations.rl_zoo3")  # its ZooUsageError can only come once it is imported
        ours = isinstance(error, (UsageError, WatchUsageError))
        if not ours and not (zoo is not None and isinstance(error, zoo.ZooUsageError)):
            raise
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
