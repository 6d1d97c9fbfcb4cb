"""The functional inner loop of MAML/ANIL and the pieces of the outer objective MetaTRPO and MetaPPO share.

:class:`InnerLoopMixin` is mixed into :class:`~sb3_meta.maml.base.MetaOnPolicyAlgorithm`; it uses the model's
``functional`` (:class:`~sb3_meta.common.maml.functional.PolicyFunctional`), ``inner_step_sizes``,
``first_order``, ``inner_steps``, ``learn_inner_lr``, ``test_inner_lr`` and ``inner_loss_weights``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch as th

from sb3_meta.common.buffers import EpisodeBatch
from sb3_meta.common.checks import check_step_sizes
from sb3_meta.common.maml.functional import policy_gradient_surrogate, sgd_step, stack_parameters

if TYPE_CHECKING:
    from sb3_meta.maml.base import MetaOnPolicyAlgorithm

__all__ = ["InnerLoopMixin", "Params", "PostAdaptationTerms", "StepSizeSchedule"]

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


class InnerLoopMixin:
    """The inner loop (policy-gradient steps on padded episode batches, batched over tasks), test-time step sizes,
    and the post-adaptation ratio/KL terms of the outer objective."""

    # The inner loop
    def inner_loss(  # type: ignore[misc]
        self: MetaOnPolicyAlgorithm, adapted: Params, shared: Params, batch: EpisodeBatch
    ) -> th.Tensor:
        """Vanilla policy-gradient loss of every task, summed over tasks: ``Σᵢ −mean(log π_θᵢ(a|s) Âᵢ)``."""
        assert batch.advantages is not None
        dist = self.functional.distribution_params(adapted, shared, batch.flat_observations())
        log_prob = self.functional.log_prob(dist, batch.flat_actions())
        return policy_gradient_surrogate(log_prob, batch.flat(batch.advantages), batch.flat(batch.mask)).sum()

    def adapt_parameters(  # type: ignore[misc]
        self: MetaOnPolicyAlgorithm,
        params: Params,
        batches: Sequence[EpisodeBatch],
        create_graph: bool = True,
        step_sizes: StepSizeSchedule | None = None,
    ) -> tuple[list[Params], Params]:
        """Run the inner loop from ``params`` on ``batches`` (one batch per inner step).

        :param params: the meta-parameters (name -> tensor)
        :param batches: one batch per inner step
        :param create_graph: keep the graph (for the meta-gradient)
        :param step_sizes: the step sizes of each step (default: the training ones, ``inner_step_sizes``;
            :meth:`step_size_schedule` gives the test-time ones)
        :return: the stacked adapted parameters after each step, and the shared (non-adapted) ones
        """
        step_sizes = step_sizes or self.inner_step_sizes.step_sizes
        adapted, shared = self.functional.split(params)
        chain = []
        with th.enable_grad():
            current = stack_parameters(adapted, batches[0].n_tasks)
            if not create_graph:
                current = {k: v.detach().requires_grad_(True) for k, v in current.items()}
            for step, batch in enumerate(batches):
                loss = self.inner_loss(current, shared, batch)
                current = sgd_step(current, loss, step_sizes(step), self.first_order, create_graph)
                if not create_graph:
                    current = {k: v.detach().requires_grad_(step + 1 < len(batches)) for k, v in current.items()}
                chain.append(current)
        return chain, shared

    def step_size_schedule(  # type: ignore[misc]
        self: MetaOnPolicyAlgorithm, inner_lr: float | Sequence[float] | None = None
    ) -> StepSizeSchedule:
        """The step sizes of test-time adaptation, as a function of the (0-based) inner step.

        :param inner_lr: one step size or one per step, the last one repeating (default: ``test_inner_lr``,
            else the trained step sizes for the first ``inner_steps`` steps and half the last one after them;
            learned step sizes are used as learned, the last one repeating)
        """
        schedule = self.test_inner_lr if inner_lr is None else check_step_sizes("inner_lr", inner_lr)
        trained = self.inner_step_sizes.step_sizes
        if schedule is not None:
            names = self.functional.adapted_names
            values = [th.tensor(value, device=self.device) for value in schedule]
            return lambda step: {name: values[min(step, len(values) - 1)] for name in names}
        if self.learn_inner_lr:
            return trained

        def halved_after_training(step: int) -> dict[str, th.Tensor]:
            sizes = trained(step)
            return sizes if step < self.inner_steps else {name: size / 2 for name, size in sizes.items()}

        return halved_after_training

    def describe_step_sizes(  # type: ignore[misc]
        self: MetaOnPolicyAlgorithm, n_steps: int, inner_lr: float | Sequence[float] | None = None
    ) -> list[float]:
        """The step size of each of ``n_steps`` test-time steps (the mean over tensors for learned ones)."""
        schedule = self.step_size_schedule(inner_lr)
        return [float(th.stack(list(schedule(step).values())).detach().mean()) for step in range(n_steps)]

    # The outer objective's pieces, shared by MetaTRPO and MetaPPO
    def _weighted_steps(  # type: ignore[misc]
        self: MetaOnPolicyAlgorithm,
    ) -> list[tuple[int, float]]:
        return [(step, weight) for step, weight in enumerate(self.inner_loss_weights) if weight > 0]

    def _old_distributions(  # type: ignore[misc]
        self: MetaOnPolicyAlgorithm, batches: list[EpisodeBatch], chain: list[Params]
    ) -> list[Any]:
        """The distributions of the adapted policies that collected ``batches[1:]`` (no gradient)."""
        _, shared = self.functional.split(self.functional.parameters())
        shared = {k: v.detach() for k, v in shared.items()}
        with th.no_grad():
            return [
                self.functional.distribution_params(chain[step], shared, batches[step + 1].flat_observations())
                for step in range(self.inner_steps)
            ]

    def post_adaptation_terms(  # type: ignore[misc]
        self: MetaOnPolicyAlgorithm,
        chain: list[Params],
        shared: Params,
        batches: list[EpisodeBatch],
        old_dists: list[Any],
    ) -> Iterator[PostAdaptationTerms]:
        """For each inner step with a positive loss weight: the ratio ``π_adapted / π_old`` on its post-adaptation
        batch, the advantages, the mask and the mean KL(π_old ‖ π_adapted) (MetaTRPO's surrogate and KL, MetaPPO's
        clipped objective are built from these).

        :param chain: stacked adapted parameters after each inner step (from the current θ)
        :param shared: the parameters that do not adapt
        :param batches: the pre-adaptation batch and one after each inner step
        :param old_dists: the distributions that collected ``batches[1:]`` (:meth:`_old_distributions`)
        """
        for step, weight in self._weighted_steps():
            batch = batches[step + 1]
            assert batch.advantages is not None
            dist = self.functional.distribution_params(chain[step], shared, batch.flat_observations())
            actions, mask = batch.flat_actions(), batch.flat(batch.mask)
            n = mask.sum()
            ratio = th.exp(self.functional.log_prob(dist, actions) - self.functional.log_prob(old_dists[step], actions))
            kl = (self.functional.kl(old_dists[step], dist) * mask).sum() / n
            yield PostAdaptationTerms(weight, ratio, batch.flat(batch.advantages), mask, n, kl)
