"""ML3 for supervised regression: the problem and tasks of the sine experiment of Sec. IV-A1 and the appendix.

Meta-train: a single task, 100 points of ``y = sin(x − π)``, ``x ∈ [−2, 2]``; the model (an MLP with
two hidden layers of 40 units) is re-initialised every outer iteration, takes ``inner_steps`` SGD
steps on the learned loss ``M_φ(ŷ, y)``, and the MSE of the updated model is the outer loss.
Meta-test: 100 points of ``A sin(x − ω)``, ``A ~ U[0.2, 5]``, ``ω ~ U[−π, π]``; a fresh model trained
by SGD on the learned loss is compared with one trained by SGD on the MSE
(:func:`sb3_meta.ml3.experiments.sine_experiment`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from torch import nn
from torch.func import functional_call

from sb3_meta.common.checks import check_count
from sb3_meta.ml3.losses import LearnedLoss
from sb3_meta.ml3.meta_trainer import MetaLossProblem

__all__ = [
    "RegressionProblem",
    "RegressionTask",
    "mlp",
    "sine_task",
    "sine_test_tasks",
]

Params = dict[str, th.Tensor]


@dataclass
class RegressionTask:
    """A regression data set: inputs ``x (N, d_in)`` and targets ``y (N, d_out)``, with a description."""

    x: th.Tensor
    y: th.Tensor
    info: dict[str, float]

    def __post_init__(self) -> None:
        if self.x.ndim != 2 or self.y.ndim != 2 or self.x.shape[0] != self.y.shape[0]:
            raise ValueError(
                f"A regression task needs x of shape (N, d_in) and y of shape (N, d_out), got {tuple(self.x.shape)} "
                f"and {tuple(self.y.shape)}."
            )


def sine_task(
    amplitude: float = 1.0,
    phase: float = math.pi,
    n_points: int = 100,
    x_range: tuple[float, float] = (-2.0, 2.0),
    rng: np.random.Generator | None = None,
) -> RegressionTask:
    """``n_points`` samples of ``y = amplitude · sin(x − phase)``, ``x`` uniform in ``x_range``."""
    check_count("n_points", n_points)
    rng = rng or np.random.default_rng(0)
    x = rng.uniform(*x_range, size=(n_points, 1))
    y = amplitude * np.sin(x - phase)
    return RegressionTask(
        th.as_tensor(x, dtype=th.float32), th.as_tensor(y, dtype=th.float32), {"amplitude": amplitude, "phase": phase}
    )


def sine_test_tasks(
    n_tasks: int,
    rng: np.random.Generator,
    amplitude_range: tuple[float, float] = (0.2, 5.0),
    phase_range: tuple[float, float] = (-math.pi, math.pi),
    n_points: int = 100,
) -> list[RegressionTask]:
    """The paper's meta-test tasks, ``A sin(x − ω)`` with ``A ~ U[0.2, 5]`` and ``ω ~ U[−π, π]``."""
    check_count("n_tasks", n_tasks)
    return [
        sine_task(float(rng.uniform(*amplitude_range)), float(rng.uniform(*phase_range)), n_points, rng=rng)
        for _ in range(n_tasks)
    ]


def mlp(input_dim: int = 1, output_dim: int = 1, hidden_sizes: Sequence[int] = (40, 40)) -> nn.Sequential:
    """The paper's regression model: a ReLU MLP (two hidden layers of 40 by default)."""
    layers: list[nn.Module] = []
    width = input_dim
    for size in hidden_sizes:
        layers += [nn.Linear(width, size), nn.ReLU()]
        width = size
    layers.append(nn.Linear(width, output_dim))
    return nn.Sequential(*layers)


class RegressionProblem(MetaLossProblem):
    """Regression with a learned loss: the model is ``model``, evaluated functionally with given parameters.

    :param model: the model architecture (its own weights are only a template; every
        :meth:`initial_parameters` call re-initialises it with each layer's ``reset_parameters``)
    :param train_tasks: the meta-train tasks (sampled uniformly)
    :param loss_sees_inputs: feed ``x`` to the learned loss as extra input
    """

    def __init__(self, model: nn.Module, train_tasks: Sequence[RegressionTask], loss_sees_inputs: bool = False) -> None:
        if not train_tasks:
            raise ValueError("RegressionProblem needs at least one meta-train task.")
        self.model = model
        self.train_tasks = list(train_tasks)
        self.loss_sees_inputs = loss_sees_inputs

    def sample_tasks(self, n: int, rng: np.random.Generator) -> list[Any]:
        return [self.train_tasks[i] for i in rng.integers(len(self.train_tasks), size=n)]

    def initial_parameters(self, task: Any) -> Params:
        with th.no_grad():
            for module in self.model.modules():
                reset = getattr(module, "reset_parameters", None)
                if callable(reset):
                    reset()
        return {name: value.detach().clone() for name, value in self.model.named_parameters()}

    def predict(self, params: Params, x: th.Tensor) -> th.Tensor:
        """The model's output with ``params``."""
        out = functional_call(self.model, params, (x,))
        assert isinstance(out, th.Tensor)
        return out

    def inner_loss(self, loss: LearnedLoss, params: Params, task: Any) -> th.Tensor:
        prediction = self.predict(params, task.x)
        if prediction.shape != task.y.shape:
            raise ValueError(f"The model predicts shape {tuple(prediction.shape)} but the targets have {tuple(task.y.shape)}.")
        return loss(prediction, task.y, task.x if self.loss_sees_inputs else None)

    def outer_loss(self, params: Params, task: Any) -> th.Tensor:
        return (self.predict(params, task.x) - task.y).pow(2).mean()
