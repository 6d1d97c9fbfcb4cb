"""Figures the CLI and the benchmarks draw: adapted Navigation2D paths, return and success against adaptation steps."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sb3_meta.common.io import save_figure

__all__ = ["plot_adaptation", "plot_navigation_trajectories"]


def plot_navigation_trajectories(
    model: Any,
    tasks: Sequence[Any],
    path: str,
    adapt_steps: Sequence[int] = (1, 2),
    episodes: int = 20,
    env: Any = None,
) -> str:
    """Draw, for each goal, the deterministic path of the meta-policy and of the policies adapted to it.

    :param model: a meta-trained MetaTRPO / MetaPPO model
    :param tasks: the goals (one panel each)
    :param path: the PNG to write
    :param adapt_steps: draw the path after each of these numbers of inner steps
    :param episodes: episodes per inner step
    :param env: the Navigation2D task distribution to adapt on (default: the model's env)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sb3_meta.envs.navigation import Navigation2D

    def trajectory(policy: Any, task: Any) -> np.ndarray:
        env = Navigation2D()
        env.set_task(task)
        obs, _ = env.reset()
        points = [obs]
        for _ in range(env.max_episode_steps):
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            points.append(obs)
            if terminated or truncated:
                break
        return np.array(points)

    colors = ["tab:blue", "tab:green", "tab:purple", "tab:orange"]
    figure, axes = plt.subplots(1, len(tasks), figsize=(3.2 * len(tasks), 3.4), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        before = trajectory(model, task)
        ax.plot(before[:, 0], before[:, 1], "-", color="tab:gray", label="before adaptation")
        for i, n_steps in enumerate(adapt_steps):
            after = trajectory(model.adapt(env, task=task, n_steps=n_steps, episodes=episodes), task)
            label = f"after {n_steps} step{'s' if n_steps > 1 else ''}"
            ax.plot(after[:, 0], after[:, 1], "-", color=colors[i % len(colors)], label=label)
        ax.plot(*task.goal, "*", color="tab:red", markersize=14, label="goal")
        ax.plot(0, 0, "o", color="black", markersize=4)
        ax.set_xlim(-0.6, 0.6)
        ax.set_ylim(-0.6, 0.6)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    figure.suptitle(f"{type(model).__name__} on 2D navigation: deterministic paths to held-out goals")
    figure.tight_layout(rect=(0, 0.07, 1, 1))
    save_figure(figure, path, dpi=110)
    plt.close(figure)
    return path


def plot_adaptation(result: Any, path: str, title: str) -> str:
    """Return and success rate (mean ± std over tasks) against the number of adaptation steps, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, right) = plt.subplots(1, 2, figsize=(9, 3.4))
    result.plot(ax=left, metric="return")
    result.plot(ax=right, metric="success")
    figure.suptitle(title)
    figure.tight_layout()
    save_figure(figure, path, dpi=110)
    plt.close(figure)
    return path
