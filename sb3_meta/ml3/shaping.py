"""ML3 loss shaping with information available only at meta-train time (Sec. IV-B1, Fig. 5a/b).

Fit the frequency ω of ``f_ω(x) = sin(ωx)`` to ``N`` samples of ``sin(νx)``, ``x ∈ [−1, 1]``. The MSE
landscape over ω has local minima (Parascandolo et al.), so gradient descent from a random ω₀ often
stalls. At meta-train time the true ν is known, and the *shaping loss* ``(ω − ν)²`` is the outer
objective; the learned loss, which at meta-test sees only predictions and targets, learns a landscape
whose descent leads to ν. Three losses are compared at meta-test: the MSE, an ML3 loss meta-trained
with the MSE as outer objective, and an ML3 loss meta-trained with the shaping loss
(:func:`sb3_meta.ml3.experiments.shaping_experiment`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th

from sb3_meta.common.checks import check_count
from sb3_meta.ml3.losses import LearnedLoss, RegressionLoss
from sb3_meta.ml3.meta_trainer import MetaLossProblem

__all__ = [
    "LOSS_INPUTS",
    "OUTER_LOSSES",
    "FrequencyProblem",
    "FrequencyTask",
    "frequency_task",
    "loss_landscape",
]

Params = dict[str, th.Tensor]
#: Outer objectives of :class:`FrequencyProblem`: the shaping loss ``(ω − ν)²`` or the task loss (MSE).
OUTER_LOSSES = ("shaping", "mse")
#: What the learned loss sees: one (prediction, target) pair at a time, or the whole vectors.
LOSS_INPUTS = ("pointwise", "vector")


@dataclass
class FrequencyTask:
    """Data of ``sin(νx)``: the true frequency ``nu``, the model's initial frequency ``omega0``, ``x`` and ``y`` ``(N, 1)``."""

    nu: float
    omega0: float
    x: th.Tensor
    y: th.Tensor


def frequency_task(
    nu: float,
    omega0: float,
    n_points: int = 1000,
    x_range: tuple[float, float] = (-1.0, 1.0),
    rng: np.random.Generator | None = None,
    grid: bool = False,
) -> FrequencyTask:
    """``n_points`` samples of ``sin(νx)``, ``x`` uniform in ``x_range`` (or an even grid); the model starts at ``omega0``."""
    check_count("n_points", n_points)
    if grid:
        x = th.linspace(*x_range, n_points).unsqueeze(-1)
    else:
        rng = rng or np.random.default_rng(0)
        x = th.as_tensor(rng.uniform(*x_range, size=(n_points, 1)), dtype=th.float32)
    return FrequencyTask(float(nu), float(omega0), x, th.sin(nu * x))


class FrequencyProblem(MetaLossProblem):
    """Sine-frequency regression with one parameter, ``{"omega": (1,)}``.

    :param nu_range: meta-train frequencies ν are uniform in this range
    :param omega0_range: initial frequencies ω₀ are uniform in this range
    :param n_points: samples per task
    :param outer_loss: ``"shaping"`` (``(ω − ν)²``, needs ν: meta-train only) or ``"mse"``
    :param loss_sees_inputs: feed ``x`` to the learned loss besides ``(ŷ, y)`` (pointwise input only)
    :param loss_input: ``"pointwise"``: the loss network sees one ``(ŷₙ, yₙ)`` pair at a time and the loss is
        their mean; ``"vector"``: it sees the whole prediction and target vectors ``(ŷ₁..ŷ_N, y₁..y_N)`` at once
        (``prediction_dim = target_dim = n_points``; the inputs ``x`` are then a fixed even grid)
    """

    def __init__(
        self,
        nu_range: tuple[float, float] = (3.0, 6.0),
        omega0_range: tuple[float, float] = (-3.0, 3.0),
        n_points: int = 1000,
        outer_loss: str = "shaping",
        loss_sees_inputs: bool = False,
        loss_input: str = "pointwise",
    ) -> None:
        if loss_input not in LOSS_INPUTS:
            raise ValueError(f"Unknown loss_input {loss_input!r}: accepted values are {', '.join(LOSS_INPUTS)}.")
        if loss_input == "vector" and loss_sees_inputs:
            raise ValueError("loss_sees_inputs=True needs loss_input='pointwise' (the vector input's x is a fixed grid).")
        if outer_loss not in OUTER_LOSSES:
            raise ValueError(f"Unknown outer_loss {outer_loss!r}: accepted values are {', '.join(OUTER_LOSSES)}.")
        for name, (low, high) in (("nu_range", nu_range), ("omega0_range", omega0_range)):
            if not low <= high:
                raise ValueError(f"{name} must be (low, high) with low <= high, got {(low, high)}.")
        check_count("n_points", n_points)
        self.nu_range, self.omega0_range = nu_range, omega0_range
        self.n_points = n_points
        self.outer = outer_loss
        self.loss_sees_inputs = loss_sees_inputs
        self.loss_input = loss_input

    def make_loss(self, hidden_sizes: Sequence[int] = (50, 50)) -> RegressionLoss:
        """A loss network whose input fits this problem's ``loss_input``."""
        if self.loss_input == "vector":
            return RegressionLoss(self.n_points, hidden_sizes=hidden_sizes)
        return RegressionLoss(1, extra_dim=int(self.loss_sees_inputs), hidden_sizes=hidden_sizes)

    def sample_task(self, rng: np.random.Generator) -> FrequencyTask:
        """One task: ν, ω₀ and the data drawn from ``rng``."""
        nu, omega0 = rng.uniform(*self.nu_range), rng.uniform(*self.omega0_range)
        return frequency_task(nu, omega0, self.n_points, rng=rng, grid=self.loss_input == "vector")

    def sample_tasks(self, n: int, rng: np.random.Generator) -> list[Any]:
        return [self.sample_task(rng) for _ in range(n)]

    def initial_parameters(self, task: Any) -> Params:
        return {"omega": th.tensor([task.omega0])}

    def inner_loss(self, loss: LearnedLoss, params: Params, task: Any) -> th.Tensor:
        prediction = th.sin(params["omega"] * task.x)
        if self.loss_input == "vector":
            return loss(prediction.reshape(1, -1), task.y.reshape(1, -1))
        return loss(prediction, task.y, task.x if self.loss_sees_inputs else None)

    def task_loss(self, params: Params, task: Any) -> th.Tensor:
        return (th.sin(params["omega"] * task.x) - task.y).pow(2).mean()

    def outer_loss(self, params: Params, task: Any) -> th.Tensor:
        if self.outer == "shaping":
            return (params["omega"] - task.nu).pow(2).sum()
        return self.task_loss(params, task)

    def evaluate(self, params: Params, task: Any) -> float:
        """``|ω − ν|``."""
        return abs(float(params["omega"].detach()) - task.nu)


def loss_landscape(
    problem: FrequencyProblem, task: FrequencyTask, omegas: Sequence[float] | np.ndarray, loss: LearnedLoss | None = None
) -> np.ndarray:
    """The loss of ``f_ω`` on ``task`` for every ω in ``omegas``: the learned ``loss``, or the MSE if ``None``."""
    values = []
    with th.no_grad():
        for omega in omegas:
            params = {"omega": th.tensor([float(omega)])}
            values.append(float(problem.task_loss(params, task) if loss is None else problem.inner_loss(loss, params, task)))
    return np.asarray(values)
