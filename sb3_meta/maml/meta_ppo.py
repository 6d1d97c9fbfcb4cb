"""MAML-PPO: a clipped outer objective with several epochs per meta-batch (ProMP-like, Rothfuss et al., 2019)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_meta.common.buffers import EpisodeBatch
from sb3_meta.common.checks import check_count, check_number, finite_update
from sb3_meta.common.maml.inner_loop import Params, old_distributions, post_adaptation_terms
from sb3_meta.maml.base import MetaOnPolicyAlgorithm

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

    The other parameters are those of :class:`~sb3_meta.maml.base.MetaOnPolicyAlgorithm`.
    """

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        meta_batch_size: int = 20,
        episodes_per_task: int = 10,
        inner_lr: float = 0.1,
        inner_steps: int = 1,
        adapt_layers: str = "all",
        first_order: bool = False,
        learn_inner_lr: bool = False,
        inner_loss_weights: Sequence[float] | None = None,
        test_inner_lr: float | Sequence[float] | None = None,
        gamma: float = 0.99,
        gae_lambda: float = 1.0,
        normalize_advantage: bool = True,
        baseline_reg: float = 1e-5,
        sample_without_replacement: bool = False,
        update_threads: int | None = None,
        n_epochs: int = 5,
        clip_range: float = 0.2,
        kl_coef: float = 0.0,
        target_kl: float | None = None,
        max_grad_norm: float = 0.5,
        n_envs: int | None = None,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "cpu",
        _init_setup_model: bool = True,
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
            adapt_layers=adapt_layers,
            first_order=first_order,
            learn_inner_lr=learn_inner_lr,
            inner_loss_weights=inner_loss_weights,
            test_inner_lr=test_inner_lr,
            gamma=gamma,
            gae_lambda=gae_lambda,
            normalize_advantage=normalize_advantage,
            baseline_reg=baseline_reg,
            sample_without_replacement=sample_without_replacement,
            update_threads=update_threads,
            n_envs=n_envs,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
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
        old = old_distributions(self.functional, batches, chain)
        losses, kls, clip_fractions = [], [], []
        for _ in range(self.n_epochs):
            adapted_chain, shared = self._inner_loop(dict(self.functional.parameters()), batches[:-1], create_graph=True)
            loss = th.zeros((), device=self.device)
            kl_total = th.zeros((), device=self.device)
            clipped_total = 0.0
            for terms in post_adaptation_terms(self.functional, self.inner_loss_weights, adapted_chain, shared, batches, old):
                ratio, advantages = terms.ratio, terms.advantages
                clipped = th.min(ratio * advantages, th.clamp(ratio, 1 - self.clip_range, 1 + self.clip_range) * advantages)
                loss = loss + terms.weight * (-(clipped * terms.mask).sum() / terms.n + self.kl_coef * terms.kl)
                kl_total = kl_total + terms.weight * terms.kl
                clip_fraction = (((ratio - 1).abs() > self.clip_range).float() * terms.mask).sum() / terms.n
                clipped_total += terms.weight * float(clip_fraction)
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
        self.logger.record("train/approx_kl", kls[-1])  # the exact mean KL of the adapted policies; PPO's name
        self.logger.record("train/clip_fraction", clip_fractions[-1])
        self.logger.record("train/n_epochs_done", len(losses))
        self.logger.record("train/learning_rate", self.policy.optimizer.param_groups[0]["lr"])
        self.logger.record("train/clip_range", self.clip_range)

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
