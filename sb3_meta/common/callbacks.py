"""``MetaEvalCallback``: the meta-test protocol on held-out tasks during training."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import GymEnv

from sb3_meta.common.checks import check_count, check_step_sizes
from sb3_meta.common.evaluation import AdaptationResult, evaluate_adaptation, save_evaluations

__all__ = ["MetaEvalCallback"]


class MetaEvalCallback(BaseCallback):
    """Every ``eval_freq`` meta-iterations, evaluate return and success before and after adaptation on held-out tasks.

    Logs ``eval/return_<k>_steps`` and ``eval/success_<k>_steps`` through SB3's logger (and so to
    TensorBoard), keeps the model with the best return after the most adaptation steps, and
    optionally writes every evaluation to ``log_path/evaluations.npz`` (with SB3's ``EvalCallback`` keys, so
    rl-zoo's plot scripts read it: :func:`~sb3_meta.common.evaluation.save_evaluations`).

    :param eval_env: the task distribution to evaluate on (default: the training env): any VecEnv of ``MetaEnv`` s
    :param split: the split of the evaluation tasks
    :param n_tasks: tasks per evaluation
    :param adapt_steps: numbers of inner steps to report
    :param episodes_per_task: episodes per task and step (default: the model's)
    :param batch_timesteps: MAML's Table 4 protocol instead of ``episodes_per_task``: timesteps per task and step
    :param inner_lr: test-time step sizes, one per step (default: the model's ``test_inner_lr``)
    :param eval_freq: evaluate every this many meta-iterations
    :param seed: seeds the task draw; the same tasks are used at every evaluation
    :param best_model_save_path: folder to save ``best_model.zip`` in (``None``: don't save)
    :param log_path: folder for ``evaluations.npz`` (``None``: don't write)
    :param verbose: 1 prints each evaluation's table
    """

    def __init__(
        self,
        eval_env: GymEnv | None = None,
        split: str = "test",
        n_tasks: int = 10,
        adapt_steps: Sequence[int] = (0, 1),
        episodes_per_task: int | None = None,
        batch_timesteps: int | None = None,
        inner_lr: float | Sequence[float] | None = None,
        eval_freq: int = 10,
        seed: int | None = 0,
        best_model_save_path: str | None = None,
        log_path: str | None = None,
        verbose: int = 1,
    ) -> None:
        super().__init__(verbose)
        eval_freq = check_count("eval_freq", eval_freq)
        n_tasks = check_count("n_tasks", n_tasks)
        adapt_steps = tuple(check_count("adapt_steps", k, minimum=0) for k in adapt_steps)
        if not adapt_steps:
            raise ValueError("adapt_steps must hold at least one number of steps (0: before adaptation).")
        if episodes_per_task is not None:
            episodes_per_task = check_count("episodes_per_task", episodes_per_task)
        if batch_timesteps is not None:
            batch_timesteps = check_count("batch_timesteps", batch_timesteps)
        if inner_lr is not None:
            check_step_sizes("inner_lr", inner_lr)
        self.eval_env = eval_env
        self.split = split
        self.n_tasks = n_tasks
        self.adapt_steps = adapt_steps
        self.episodes_per_task = episodes_per_task
        self.batch_timesteps = batch_timesteps
        self.inner_lr = inner_lr
        self.eval_freq = eval_freq
        self.seed = seed
        self.best_model_save_path = best_model_save_path
        self.log_path = log_path
        self.best_return = -np.inf
        self.results: list[tuple[int, AdaptationResult]] = []
        self._iterations = 0
        self._evaluated_at: int | None = None

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        if self._iterations % self.eval_freq == 0:
            self.evaluate()
        self._iterations += 1

    def _on_training_end(self) -> None:
        if self._evaluated_at != self.num_timesteps:  # once, however often it is called (rl_zoo3 calls it twice)
            self.evaluate()

    def evaluate(self) -> AdaptationResult:
        """Run the protocol now, log it and keep the best model."""
        env: Any = self.eval_env if self.eval_env is not None else self.model.get_env()
        result = evaluate_adaptation(
            self.model,
            env,
            split=self.split,
            n_tasks=self.n_tasks,
            adapt_steps=self.adapt_steps,
            episodes_per_task=self.episodes_per_task,
            seed=self.seed,
            batch_timesteps=self.batch_timesteps,
            inner_lr=self.inner_lr,
        )
        self.results.append((self.num_timesteps, result))
        self._evaluated_at = self.num_timesteps
        for k in result.adapt_steps:
            self.logger.record(f"eval/return_{k}_steps", result.mean_return(k))
            self.logger.record(f"eval/success_{k}_steps", result.success_rate(k))
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)  # at the timestep it was made, as SB3's EvalCallback does
        if self.verbose >= 1:
            print(f"Meta-evaluation at {self.num_timesteps} timesteps:\n{result.table()}")
        final = result.mean_return(result.adapt_steps[-1])
        if final > self.best_return:
            self.best_return = final
            if self.best_model_save_path is not None:
                os.makedirs(self.best_model_save_path, exist_ok=True)
                self.model.save(os.path.join(self.best_model_save_path, "best_model"))
        if self.log_path is not None:
            save_evaluations(os.path.join(self.log_path, "evaluations.npz"), self.results)
        return result
