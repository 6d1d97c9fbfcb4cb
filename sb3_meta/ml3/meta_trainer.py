"""The bilevel loop of ML3 (Bechtle et al., Alg. 1/2/4), generic over the learning problem.

Every outer iteration samples tasks and, for each, starts a *freshly initialised* model ``θ₀``
(the paper re-initialises the optimizee every outer iteration), then

- inner loop: ``θₖ₊₁ = θₖ − α ∇_θ M_φ(θₖ)`` for ``inner_steps`` steps, differentiable in φ
  (``torch.autograd.grad(create_graph=True)`` on parameter dictionaries, evaluated with
  ``torch.func.functional_call`` as in sb3_meta's MAML inner loop);
- outer loop: the task loss (or a shaping loss that uses information available only at
  meta-train time) of the updated model, ``L_T(θ_K)``, back-propagated through the inner steps to
  φ, and an Adam step on φ.

``multi_step=True`` updates φ after every inner step (the outer loss of ``θₖ₊₁``, then ``θₖ₊₁`` is
detached and the inner loop goes on), which lets a loss be meta-trained along a long optimisation
at the cost of one step of look-ahead. ``average_over_steps=True`` is Alg. 4's ``L_T = E_i L_T^i``:
the outer loss averaged over the models after every inner step.

A problem (:class:`MetaLossProblem`) says how to sample tasks, how to initialise a model, what the
learned loss sees (``inner_loss``) and what the outer objective is (``outer_loss``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import torch as th
from tqdm import tqdm  # the console bar: tqdm.auto warns in a notebook without ipywidgets

from sb3_meta.common.checks import check_count, check_number, finite_update
from sb3_meta.common.maml.functional import sgd_step
from sb3_meta.ml3.losses import LearnedLoss

__all__ = ["MetaLossProblem", "MetaLossTrainer"]

Params = dict[str, th.Tensor]


class MetaLossProblem(ABC):
    """A learning problem the bilevel loop meta-trains a loss on."""

    @abstractmethod
    def sample_tasks(self, n: int, rng: np.random.Generator) -> list[Any]:
        """``n`` meta-train tasks."""

    @abstractmethod
    def initial_parameters(self, task: Any) -> Params:
        """Freshly initialised model parameters for ``task`` (leaf tensors)."""

    @abstractmethod
    def inner_loss(self, loss: LearnedLoss, params: Params, task: Any) -> th.Tensor:
        """The learned loss ``M_φ`` of the model with ``params`` on ``task`` (differentiable in both)."""

    @abstractmethod
    def outer_loss(self, params: Params, task: Any) -> th.Tensor:
        """The meta-train objective of the model with ``params`` (task loss or shaping loss)."""

    def task_loss(self, params: Params, task: Any) -> th.Tensor:
        """The loss a model is trained on without ML3 (the baseline; default: :meth:`outer_loss`)."""
        return self.outer_loss(params, task)

    def evaluate(self, params: Params, task: Any) -> float:
        """The meta-test metric of a model (default: the task loss)."""
        with th.no_grad():
            return float(self.task_loss(params, task))


class MetaLossTrainer:
    """Meta-trains a :class:`~sb3_meta.ml3.losses.LearnedLoss` on a :class:`MetaLossProblem`.

    :param problem: the learning problem
    :param loss: the loss network ``M_φ`` (trained in place)
    :param inner_lr: step size α of the inner SGD steps
    :param inner_steps: inner SGD steps per outer iteration (and per task)
    :param outer_lr: Adam learning rate η on φ
    :param tasks_per_iteration: tasks whose outer losses are averaged in one meta-update
    :param multi_step: meta-update after every inner step (truncated back-propagation)
    :param average_over_steps: outer loss averaged over the models after every inner step (Alg. 4);
        by default only the last model's outer loss counts
    :param max_grad_norm: clip the meta-gradient to this norm (``None``: no clipping)
    :param seed: seeds task sampling and torch's generator (model initialisations)
    """

    def __init__(
        self,
        problem: MetaLossProblem,
        loss: LearnedLoss,
        inner_lr: float = 1e-3,
        inner_steps: int = 1,
        outer_lr: float = 1e-3,
        tasks_per_iteration: int = 1,
        multi_step: bool = False,
        average_over_steps: bool = False,
        max_grad_norm: float | None = None,
        seed: int | None = None,
    ) -> None:
        if not isinstance(problem, MetaLossProblem):
            raise TypeError(f"problem must be a MetaLossProblem, got {type(problem).__name__}.")
        if not isinstance(loss, LearnedLoss):
            raise TypeError(f"loss must be a LearnedLoss, got {type(loss).__name__}.")
        check_number("inner_lr", inner_lr, positive=True)
        check_number("outer_lr", outer_lr, positive=True)
        check_count("inner_steps", inner_steps)
        check_count("tasks_per_iteration", tasks_per_iteration)
        if max_grad_norm is not None:
            check_number("max_grad_norm", max_grad_norm, positive=True)
        self.problem = problem
        self.loss = loss
        self.inner_lr = float(inner_lr)
        self.inner_steps = int(inner_steps)
        self.outer_lr = float(outer_lr)
        self.tasks_per_iteration = int(tasks_per_iteration)
        self.multi_step = bool(multi_step)
        self.average_over_steps = bool(average_over_steps)
        self.max_grad_norm = max_grad_norm
        self.seed = seed
        if seed is not None:
            th.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.optimizer = th.optim.Adam(self.loss.parameters(), lr=self.outer_lr)
        self.history: list[float] = []

    # One differentiable inner step
    def inner_step(
        self, params: Params, task: Any, lr: float | None = None, loss: LearnedLoss | None = None, create_graph: bool = True
    ) -> Params:
        """``θ − α ∇_θ M_φ(θ)``; differentiable in φ (and θ) when ``create_graph``.

        :param params: the model's parameters (each must influence the loss)
        :param task: the task
        :param lr: step size (default ``inner_lr``)
        :param loss: the loss network (default: the one being trained)
        :param create_graph: keep the graph of the step (needed for the meta-gradient)
        """
        lr = self.inner_lr if lr is None else lr
        step_sizes = {name: th.as_tensor(lr, dtype=value.dtype) for name, value in params.items()}
        with th.enable_grad():
            value = self.problem.inner_loss(self.loss if loss is None else loss, params, task)
            return sgd_step(params, value, step_sizes, create_graph=create_graph)

    def adapted_chain(self, params: Params, task: Any, steps: int | None = None) -> list[Params]:
        """The parameters after each of ``steps`` (default ``inner_steps``) differentiable inner steps."""
        chain = []
        for _ in range(self.inner_steps if steps is None else steps):
            params = self.inner_step(params, task)
            chain.append(params)
        return chain

    def meta_objective(self, tasks: Sequence[Any], initial: Sequence[Params] | None = None) -> th.Tensor:
        """The outer loss of the non-truncated bilevel problem on ``tasks``, differentiable in φ.

        :param tasks: the tasks
        :param initial: the initial parameters of each task's model (default: fresh ones)
        """
        total = th.zeros(())
        for i, task in enumerate(tasks):
            params = (
                self._fresh(task) if initial is None else {k: v.detach().requires_grad_(True) for k, v in initial[i].items()}
            )
            chain = self.adapted_chain(params, task)
            considered = chain if self.average_over_steps else chain[-1:]
            total = total + sum(self.problem.outer_loss(step, task) for step in considered) / len(considered)
        return total / len(tasks)

    def _fresh(self, task: Any) -> Params:
        return {
            name: value.detach().clone().requires_grad_(True) for name, value in self.problem.initial_parameters(task).items()
        }

    def _meta_step(self, objective: th.Tensor) -> None:
        self.optimizer.zero_grad()
        objective.backward()
        if not finite_update(objective, self.loss.parameters(), "the learned loss's meta-step"):
            return
        if self.max_grad_norm is not None:
            th.nn.utils.clip_grad_norm_(self.loss.parameters(), self.max_grad_norm)
        self.optimizer.step()

    def _multi_step_iteration(self, tasks: Sequence[Any]) -> float:
        params = [self._fresh(task) for task in tasks]
        values = []
        for _ in range(self.inner_steps):
            params = [self.inner_step(p, task) for p, task in zip(params, tasks)]
            objective = sum(self.problem.outer_loss(p, task) for p, task in zip(params, tasks)) / len(tasks)
            assert isinstance(objective, th.Tensor)
            self._meta_step(objective)
            values.append(objective.item())
            params = [{k: v.detach().requires_grad_(True) for k, v in p.items()} for p in params]
        return float(np.mean(values))

    def meta_train(
        self, iterations: int, progress_bar: bool = False, callback: Callable[[int, float], Any] | None = None
    ) -> list[float]:
        """Run ``iterations`` outer iterations; return (and append to ``history``) each one's outer loss.

        :param iterations: outer iterations
        :param progress_bar: show a tqdm bar
        :param callback: ``callback(iteration, outer_loss)`` after each; returning ``False`` stops training
        """
        check_count("iterations", iterations)
        values = []
        self.loss.train()
        for iteration in tqdm(range(iterations), disable=not progress_bar, desc="ML3 meta-train"):
            tasks = self.problem.sample_tasks(self.tasks_per_iteration, self.rng)
            if self.multi_step:
                value = self._multi_step_iteration(tasks)
            else:
                objective = self.meta_objective(tasks)
                self._meta_step(objective)
                value = objective.item()
            values.append(value)
            self.history.append(value)
            if callback is not None and callback(iteration, value) is False:
                break
        return values

    # Meta-test
    def fit(
        self,
        task: Any,
        steps: int,
        loss: LearnedLoss | str | None = "learned",
        lr: float | None = None,
        params: Mapping[str, th.Tensor] | None = None,
        evaluate_every: int = 1,
    ) -> tuple[Params, list[float]]:
        """Train a model on ``task`` with plain SGD and return its parameters and its metric along the way.

        :param task: the task
        :param steps: SGD steps
        :param loss: ``"learned"`` (the trained loss), another :class:`LearnedLoss`, or ``None`` for the
            problem's task loss (the baseline)
        :param lr: step size (default ``inner_lr``)
        :param params: initial parameters (default: a fresh initialisation)
        :param evaluate_every: record :meth:`MetaLossProblem.evaluate` every this many steps (and at 0)
        :return: final parameters and ``[metric at step 0, at evaluate_every, ...]``
        """
        check_count("steps", steps)
        check_count("evaluate_every", evaluate_every)
        lr = self.inner_lr if lr is None else lr
        check_number("lr", lr, positive=True)
        current = (
            self._fresh(task) if params is None else {k: v.detach().clone().requires_grad_(True) for k, v in params.items()}
        )
        learned = self.loss if loss == "learned" else loss
        if learned is not None and not isinstance(learned, LearnedLoss):
            raise ValueError(f"loss must be 'learned', a LearnedLoss or None (the task loss), got {loss!r}.")
        curve = [self.problem.evaluate(current, task)]
        for step in range(steps):
            if learned is None:
                with th.enable_grad():
                    value = self.problem.task_loss(current, task)
                    grads = th.autograd.grad(value, list(current.values()))
                current = {k: (v - lr * g).detach().requires_grad_(True) for (k, v), g in zip(current.items(), grads)}
            else:
                current = {
                    k: v.detach().requires_grad_(True) for k, v in self.inner_step(current, task, lr, learned, False).items()
                }
            if (step + 1) % evaluate_every == 0:
                curve.append(self.problem.evaluate(current, task))
        return {k: v.detach() for k, v in current.items()}, curve
