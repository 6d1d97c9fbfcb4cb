"""MAML's inner loop and the pieces of the outer objective, as functions of a :class:`PolicyFunctional`.

:func:`inner_loop` takes policy-gradient steps on padded episode batches, batched over tasks, with given step sizes
(second-order unless ``first_order``); :func:`meta_test_step_sizes` gives the step sizes of test-time adaptation;
:func:`old_distributions` and :func:`post_adaptation_terms` are what MetaTRPO's surrogate and KL and MetaPPO's clipped
objective are built from.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import torch as th

from sb3_meta.common.buffers import EpisodeBatch
from sb3_meta.common.maml.functional import (
    InnerStepSizes,
    PolicyFunctional,
    policy_gradient_surrogate,
    sgd_step,
    stack_parameters,
)

__all__ = [
    "Params",
    "PostAdaptationTerms",
    "StepSizeSchedule",
    "inner_loop",
    "inner_loss",
    "mean_step_sizes",
    "meta_test_step_sizes",
    "old_distributions",
    "post_adaptation_terms",
    "weighted_steps",
]

Params = dict[str, th.Tensor]
#: ``step -> {adapted parameter name: step size}`` for the inner loop's step ``step`` (0-based).
StepSizeSchedule = Callable[[int], dict[str, th.Tensor]]


@dataclass
class PostAdaptationTerms:
    """One weighted inner step of the outer objective: the ratio of the adapted policy to the one that collected
    the post-adaptation batch, its advantages, its mask over real steps (``n`` of them) and the mean KL."""

    weight: float
    ratio: th.Tensor
    advantages: th.Tensor
    mask: th.Tensor
    n: th.Tensor
    kl: th.Tensor


def inner_loss(functional: PolicyFunctional, adapted: Params, shared: Params, batch: EpisodeBatch) -> th.Tensor:
    """Vanilla policy-gradient loss of every task, summed over tasks: ``Σᵢ −mean(log π_θᵢ(a|s) Âᵢ)``.

    :param functional: the policy as a function of its parameters
    :param adapted: stacked adapted parameters (leading dimension: the batch's tasks)
    :param shared: the parameters that do not adapt
    :param batch: the episodes of every task, with advantages
    """
    assert batch.advantages is not None
    dist = functional.distribution_params(adapted, shared, batch.flat_observations())
    log_prob = functional.log_prob(dist, batch.flat_actions())
    return policy_gradient_surrogate(log_prob, batch.flat(batch.advantages), batch.flat(batch.mask)).sum()


def inner_loop(
    functional: PolicyFunctional,
    params: Params,
    batches: Sequence[EpisodeBatch],
    step_sizes: StepSizeSchedule,
    first_order: bool = False,
    create_graph: bool = True,
) -> tuple[list[Params], Params]:
    """Take one inner policy-gradient step per batch from ``params``, every task in its own slice.

    :param functional: the policy as a function of its parameters
    :param params: the meta-parameters (name -> tensor)
    :param batches: one batch per inner step, batch ``k`` collected after ``k`` steps
    :param step_sizes: the step sizes of each step
    :param first_order: treat the inner gradients as constants (FOMAML)
    :param create_graph: keep the graph (for the meta-gradient); without it the results are detached
    :return: the stacked adapted parameters after each step, and the shared (non-adapted) ones
    """
    adapted, shared = functional.split(params)
    chain = []
    with th.enable_grad():
        current = stack_parameters(adapted, batches[0].n_tasks)
        if not create_graph:
            current = {k: v.detach().requires_grad_(True) for k, v in current.items()}
        for step, batch in enumerate(batches):
            loss = inner_loss(functional, current, shared, batch)
            current = sgd_step(current, loss, step_sizes(step), first_order, create_graph)
            if not create_graph:
                current = {k: v.detach().requires_grad_(step + 1 < len(batches)) for k, v in current.items()}
            chain.append(current)
    return chain, shared


def meta_test_step_sizes(
    trained: InnerStepSizes, inner_steps: int, learned: bool, schedule: Sequence[float] | None = None
) -> StepSizeSchedule:
    """The step sizes of test-time adaptation, as a function of the (0-based) inner step.

    :param trained: the training step sizes
    :param inner_steps: the inner steps of training
    :param learned: whether ``trained`` were learned (then they are used as learned, the last one repeating)
    :param schedule: one step size per step, the last one repeating, for every adapted tensor (``None``: the
        trained step sizes for the first ``inner_steps`` steps, then half the last one, as MAML's evaluation does)
    """
    if schedule is not None:
        device = trained.log_lrs.device
        values = [th.tensor(value, device=device) for value in schedule]
        return lambda step: {name: values[min(step, len(values) - 1)] for name in trained.names}
    if learned:
        return trained.step_sizes

    def halved_after_training(step: int) -> dict[str, th.Tensor]:
        sizes = trained.step_sizes(step)
        return sizes if step < inner_steps else {name: size / 2 for name, size in sizes.items()}

    return halved_after_training


def mean_step_sizes(step_sizes: StepSizeSchedule, n_steps: int) -> list[float]:
    """The step size of each of the first ``n_steps`` steps of ``step_sizes``, the mean over tensors where they differ."""
    return [float(th.stack(list(step_sizes(step).values())).detach().mean()) for step in range(n_steps)]


def weighted_steps(loss_weights: Sequence[float]) -> list[tuple[int, float]]:
    """``(inner step, weight)`` of the steps whose outer loss weight is positive."""
    return [(step, weight) for step, weight in enumerate(loss_weights) if weight > 0]


def old_distributions(functional: PolicyFunctional, batches: Sequence[EpisodeBatch], chain: Sequence[Params]) -> list[Any]:
    """The distributions of the adapted policies that collected ``batches[1:]`` (no gradient).

    :param functional: the policy as a function of its parameters (at the θ that collected ``batches[0]``)
    :param batches: the pre-adaptation batch and one after each inner step
    :param chain: the stacked adapted parameters after each inner step
    """
    _, shared = functional.split(functional.parameters())
    shared = {k: v.detach() for k, v in shared.items()}
    with th.no_grad():
        return [
            functional.distribution_params(chain[step], shared, batches[step + 1].flat_observations())
            for step in range(len(chain))
        ]


def post_adaptation_terms(
    functional: PolicyFunctional,
    loss_weights: Sequence[float],
    chain: Sequence[Params],
    shared: Params,
    batches: Sequence[EpisodeBatch],
    old_dists: Sequence[Any],
) -> Iterator[PostAdaptationTerms]:
    """For each inner step with a positive loss weight: the ratio ``π_adapted / π_old`` on its post-adaptation
    batch, the advantages, the mask and the mean KL(π_old ‖ π_adapted).

    :param functional: the policy as a function of its parameters
    :param loss_weights: the outer loss weight of each inner step
    :param chain: stacked adapted parameters after each inner step (from the current θ)
    :param shared: the parameters that do not adapt
    :param batches: the pre-adaptation batch and one after each inner step
    :param old_dists: the distributions that collected ``batches[1:]`` (:func:`old_distributions`)
    """
    for step, weight in weighted_steps(loss_weights):
        batch = batches[step + 1]
        assert batch.advantages is not None
        dist = functional.distribution_params(chain[step], shared, batch.flat_observations())
        actions, mask = batch.flat_actions(), batch.flat(batch.mask)
        n = mask.sum()
        ratio = th.exp(functional.log_prob(dist, actions) - functional.log_prob(old_dists[step], actions))
        kl = (functional.kl(old_dists[step], dist) * mask).sum() / n
        yield PostAdaptationTerms(weight, ratio, batch.flat(batch.advantages), mask, n, kl)
