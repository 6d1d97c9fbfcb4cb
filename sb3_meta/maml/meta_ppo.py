"""MAML-PPO: a clipped outer objective with several epochs per meta-batch (ProMP-like, Rothfuss et al., 2019)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_meta.common.buffers import EpisodeBatch
from sb3_meta.common.checks import check_count, check_number, finite_update
from sb3_meta.maml.base import MetaOnPolicyAlgorithm, Params

__all__ = ["MetaPPO"]

SelfMetaPPO = TypeVar("SelfMetaPPO", bound="MetaPPO")


class MetaPPO(MetaOnPolicyAlgorithm):
    """MAML with a PPO outer loop: ``n_epochs`` Adam steps on the clipped post-adaptation surrogate.

    Each epoch re-runs the differentiable inner loop from the current θ on the stored
    pre-adaptation episodes, so the ratio compares the *adapted* policies before and after the
    update. An optional KL penalty between them (``kl_coef``) follows ProMP.

    Paper: https://arxiv.org/abs/1810.06784 (ProMP), https://arxiv.org/abs/1707.06347 (PPO)

    :param learning_rate: Adam step size of the outer loop
    :param n_epochs: outer epochs per meta-batch
    :param clip_range: PPO clipping
    :param kl_coef: weight of the KL penalty between pre- and post-update adapted policies (0: none)
    :param target_kl: stop the epochs early once the mean KL exceeds this (``None``: never)
    :param max_grad_norm: gradient clipping of the outer step
    :param kwargs: see :class:`~sb3_meta.maml.base.MetaOnPolicyAlgorithm`
    """

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float = 1e-3,
        meta_batch_size: int = 20,
        episodes_per_task: int = 10,
        inner_lr: float = 0.1,
        inner_steps: int = 1,
        adapt: str = "all",
        first_order: bool = False,
        learn_inner_lr: bool = False,
        inner_loss_weights: Sequence[float] | None = None,
        n_epochs: int = 5,
        clip_range: float = 0.2,
        kl_coef: float = 0.0,
        target_kl: float | None = None,
        max_grad_norm: float = 0.5,
        **kwargs: Any,
    ) -> None:
        self.n_epochs = check_count("n_epochs", n_epochs)
        self.clip_range = check_number("clip_range", clip_range, positive=True)
        self.kl_coef = check_number("kl_coef", kl_coef, non_negative=True)
        self.target_kl = None if target_kl is None else check_number("target_kl", target_kl, positive=True)
        max_grad_norm = check_number("max_grad_norm", max_grad_norm, positive=True)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            meta_batch_size=meta_batch_size,
            episodes_per_task=episodes_per_task,
            inner_lr=inner_lr,
            inner_steps=inner_steps,
            adapt=adapt,
            first_order=first_order,
            learn_inner_lr=learn_inner_lr,
            inner_loss_weights=inner_loss_weights,
            **kwargs,
        )
        self.max_grad_norm = max_grad_norm

    def _setup_model(self) -> None:
        super()._setup_model()
        # The outer optimiser covers the actor and, when learned, the inner step sizes.
        self.policy.optimizer = self.policy.optimizer_class(  # type: ignore[call-arg]
            self.meta_parameters(), lr=self.lr_schedule(1), **self.policy.optimizer_kwargs
        )

    def meta_update(self, batches: list[EpisodeBatch], chain: list[Params]) -> None:
        self._update_learning_rate(self.policy.optimizer)
        _, shared = self.functional.split(self.functional.parameters())
        with th.no_grad():
            shared_old = {k: v.detach() for k, v in shared.items()}
            old = [
                self.functional.distribution_params(chain[k], shared_old, batches[k + 1].flat_observations())
                for k in range(self.inner_steps)
            ]
        losses, kls, clip_fractions = [], [], []
        for _ in range(self.n_epochs):
            adapted_chain, shared = self.adapt_parameters(dict(self.functional.parameters()), batches[:-1], create_graph=True)
            loss = th.zeros((), device=self.device)
            kl_total = th.zeros((), device=self.device)
            clipped_total = 0.0
            for step, weight in enumerate(self.inner_loss_weights):
                if weight == 0:
                    continue
                batch = batches[step + 1]
                assert batch.advantages is not None
                dist = self.functional.distribution_params(adapted_chain[step], shared, batch.flat_observations())
                actions, mask = batch.flat_actions(), batch.flat(batch.mask)
                n = mask.sum()
                ratio = th.exp(self.functional.log_prob(dist, actions) - self.functional.log_prob(old[step], actions))
                advantages = batch.flat(batch.advantages)
                clipped = th.min(ratio * advantages, th.clamp(ratio, 1 - self.clip_range, 1 + self.clip_range) * advantages)
                kl = (self.functional.kl(old[step], dist) * mask).sum() / n
                loss = loss + weight * (-(clipped * mask).sum() / n + self.kl_coef * kl)
                kl_total = kl_total + weight * kl
                clipped_total += weight * float((((ratio - 1).abs() > self.clip_range).float() * mask).sum() / n)
            self.policy.optimizer.zero_grad()
            loss.backward()
            if not finite_update(loss, self.meta_parameters(), "MetaPPO's outer step"):
                self._skipped_updates += 1
                break
            th.nn.utils.clip_grad_norm_(self.meta_parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
            losses.append(loss.item())
            kls.append(kl_total.item())
            clip_fractions.append(clipped_total)
            if self.target_kl is not None and kl_total.item() > 1.5 * self.target_kl:
                break
        self.logger.record("train/skipped_updates", self._skipped_updates)
        if not losses:
            return
        self.logger.record("train/loss", losses[-1])
        self.logger.record("train/kl", kls[-1])
        self.logger.record("train/clip_fraction", clip_fractions[-1])
        self.logger.record("train/n_epochs_done", len(losses))
        self.logger.record("train/learning_rate", self.policy.optimizer.param_groups[0]["lr"])

    def learn(
        self: SelfMetaPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MetaPPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMetaPPO:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
