"""What MetaTRPO and MetaPPO share: task sampling, batched episode collection, the functional inner loop.

Why ``BaseAlgorithm`` and not SB3's ``OnPolicyAlgorithm``: a meta-iteration is not ``n_steps`` of every
sub-env into a ``RolloutBuffer`` followed by ``train()``. It is complete episodes of a batch of tasks,
collected with θ, an inner step, episodes again with each task's adapted parameters, and a meta-update
over the whole chain; ``OnPolicyAlgorithm`` would leave its buffer, ``n_steps``, ``ent_coef``,
``vf_coef`` and ``max_grad_norm`` as dummies and its ``learn`` unused (it also logs before it trains).
So the base is ``BaseAlgorithm`` with SB3's ``_setup_learn``, callbacks, logger, info buffers and
save/load, and its own :meth:`MetaOnPolicyAlgorithm.learn`, written as SB3's: ``collect`` (here
:meth:`~MetaOnPolicyAlgorithm._sample_adaptation`), then ``train`` (:meth:`~MetaOnPolicyAlgorithm.meta_update`),
then log. The model implements :class:`~sb3_meta.common.meta_learner.MetaLearner`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.vec_env import VecEnv

from sb3_meta.common.buffers import Episode, EpisodeBatch, collect_episodes
from sb3_meta.common.checks import check_count, check_number, check_range, check_spaces_match, check_step_sizes
from sb3_meta.common.collection import PolicyActors
from sb3_meta.common.maml.functional import (
    InnerStepSizes,
    PolicyFunctional,
    adapted_parameter_names,
)
from sb3_meta.common.meta_learner import adapt_to_task
from sb3_meta.common.save_util import AtomicSaveLoadMixin
from sb3_meta.common.threads import torch_threads
from sb3_meta.maml.checks import check_loss_weights, check_observation_space, check_policy, resolve_adapt_layers
from sb3_meta.maml.inner_loop import InnerLoopMixin, Params, PostAdaptationTerms, StepSizeSchedule
from sb3_meta.maml.policies import AdaptedPolicy, MAMLTaskPolicies, MlpPolicy
from sb3_meta.vec_env import TaskVecEnv, as_task_vec_env, get_task_vec_env
from sb3_meta.vec_env.make import fit_to_meta_batch

__all__ = ["AdaptedPolicy", "MetaOnPolicyAlgorithm", "PostAdaptationTerms"]

SelfMetaOnPolicyAlgorithm = TypeVar("SelfMetaOnPolicyAlgorithm", bound="MetaOnPolicyAlgorithm")


class MetaOnPolicyAlgorithm(InnerLoopMixin, AtomicSaveLoadMixin, BaseAlgorithm):
    """The base of MAML-style meta-algorithms over SB3 ``ActorCriticPolicy`` policies.

    One meta-iteration samples ``meta_batch_size`` train tasks, collects ``episodes_per_task``
    complete episodes per task with θ, takes ``inner_steps`` policy-gradient steps (fresh episodes
    after each), collects post-adaptation episodes and calls :meth:`meta_update`.

    As a :class:`~sb3_meta.common.meta_learner.MetaLearner` it collects its adaptation episodes with sampled
    actions (``collect_deterministic = False``: the inner policy-gradient step needs them) and takes one inner
    step per round of episodes.

    :param policy: the policy (``"MlpPolicy"`` or an ``ActorCriticPolicy`` subclass)
    :param env: a task distribution: a :class:`~sb3_meta.vec_env.TaskVecEnv`, a VecEnv of ``MetaEnv`` s,
        a ``MetaEnv`` or a registered env id (then ``n_envs`` sub-envs are made)
    :param learning_rate: outer learning rate (used by MetaPPO)
    :param meta_batch_size: tasks per meta-iteration
    :param episodes_per_task: complete episodes per task and per inner step (and post-adaptation)
    :param inner_lr: inner-loop step size α
    :param inner_steps: inner policy-gradient steps
    :param adapt_layers: ``"all"`` (MAML) or ``"head"`` (ANIL: only the action head and log-std adapt)
    :param first_order: FOMAML (ignore second derivatives through the inner step)
    :param learn_inner_lr: learn one step size per adapted tensor and inner step in the outer loop
    :param inner_loss_weights: MAML++ multi-step loss: weight of the outer objective after each inner step
        (default: only the last)
    :param test_inner_lr: step sizes of test-time adaptation (``adapt``, ``evaluate_adaptation``...), one per
        inner step, the last one repeating. Default (``None``): the trained step sizes for the first
        ``inner_steps`` steps, then half the last one, as MAML's evaluation code does (Table 4: α, then α/2);
        learned step sizes (``learn_inner_lr``) keep their own. Saved with the model.
    :param gamma: discount factor
    :param gae_lambda: GAE λ over complete episodes (1: Monte-Carlo returns minus the baseline)
    :param normalize_advantage: standardise advantages per task
    :param baseline_reg: ridge coefficient of the linear feature baseline
    :param sample_without_replacement: draw each meta-batch's train tasks without replacement (a finite
        train split must then hold at least ``meta_batch_size`` tasks); by default a finite split is
        sampled without replacement while it is large enough, with replacement otherwise
    :param update_threads: torch threads of the meta-update only, set and restored around it (``None``: unchanged).
        Sampling stays at the process's setting (one thread is fastest for its small forwards); on a machine
        whose cores the sampler leaves idle (a ``RayVecEnv`` elsewhere, or sampling done) the update can use them
    :param n_envs: sub-environments when ``env`` is an id, or a natively vectorized family's env whose constructor
        was left to choose its width (``Navigation2DEnv()``); default: ``meta_batch_size * episodes_per_task`` for
        natively vectorized families, else 1. A too-narrow env gets a warning naming the ``n_envs`` to pass
        (:func:`~sb3_meta.vec_env.make.fit_to_meta_batch`)
    :param tensorboard_log: TensorBoard log folder
    :param policy_kwargs: passed to the policy
    :param verbose: 0 silent, 1 info
    :param seed: random seed
    :param device: torch device
    :param _init_setup_model: build the networks at construction
    :param adapt: deprecated name of ``adapt_layers``
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    collect_deterministic: ClassVar[bool] = False
    env: TaskVecEnv
    functional: PolicyFunctional
    inner_step_sizes: InnerStepSizes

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
        n_envs: int | None = None,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "cpu",
        _init_setup_model: bool = True,
        adapt: str | None = None,
    ) -> None:
        adapt_layers = resolve_adapt_layers(adapt_layers, adapt)
        meta_batch_size = check_count("meta_batch_size", meta_batch_size)
        episodes_per_task = check_count("episodes_per_task", episodes_per_task)
        inner_steps = check_count("inner_steps", inner_steps)
        inner_lr = check_number("inner_lr", inner_lr, positive=True)
        weights = check_loss_weights(inner_loss_weights, inner_steps)
        test_step_sizes = None if test_inner_lr is None else check_step_sizes("test_inner_lr", test_inner_lr)
        gamma = check_range("gamma", gamma, 0.0, 1.0)
        gae_lambda = check_range("gae_lambda", gae_lambda, 0.0, 1.0)
        baseline_reg = check_number("baseline_reg", baseline_reg, non_negative=True)
        learning_rate = (
            learning_rate if callable(learning_rate) else check_number("learning_rate", learning_rate, positive=True)
        )
        if n_envs is not None:
            n_envs = check_count("n_envs", n_envs)
        if policy_kwargs and "use_sde" in policy_kwargs:
            raise ValueError("MAML/ANIL do not support gSDE policies (use_sde in policy_kwargs): use a plain Gaussian policy.")
        check_policy(policy)
        if env is not None:  # None only while loading a saved model
            env = as_task_vec_env(env, n_envs or _default_n_envs(env, meta_batch_size * episodes_per_task), seed)
            if _init_setup_model:  # not in SB3's load, which builds the model with default arguments first
                env = fit_to_meta_batch(env, meta_batch_size, episodes_per_task, n_envs, type(self).__name__, verbose)
            check_observation_space(env.observation_space)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=True,
            monitor_wrapper=False,
            seed=seed,
            use_sde=False,
            supported_action_spaces=(spaces.Box, spaces.Discrete),
        )
        self.gamma = gamma
        self.gae_lambda = gae_lambda
        self.meta_batch_size = meta_batch_size
        self.episodes_per_task = episodes_per_task
        self.inner_lr = inner_lr
        self.inner_steps = inner_steps
        self.adapt_layers = adapt_layers
        self.first_order = first_order
        self.learn_inner_lr = learn_inner_lr
        self.inner_loss_weights = [w / sum(weights) for w in weights]
        self.test_inner_lr = None if test_step_sizes is None else list(test_step_sizes)
        self.normalize_advantage = normalize_advantage
        self.baseline_reg = baseline_reg
        self.sample_without_replacement = sample_without_replacement
        self.update_threads = None if update_threads is None else check_count("update_threads", update_threads)
        self._env_time = self._collect_time = 0.0
        self._skipped_updates = 0
        if self.env is not None and sample_without_replacement:
            # fails early if the split is too small
            get_task_vec_env(self.env).sample_tasks(meta_batch_size, split="train", replace=False)
        if _init_setup_model:
            self._setup_model()

    # Set-up
    def _setup_model(self) -> None:
        if "adapt_mode" in self.__dict__:  # a model saved before adapt_layers had its name
            self.adapt_layers = self.__dict__.pop("adapt_mode")
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space, self.action_space, self.lr_schedule, use_sde=False, **self.policy_kwargs
        ).to(self.device)
        assert isinstance(self.policy, ActorCriticPolicy)
        names = adapted_parameter_names(self.policy, self.adapt_layers)
        self.functional = PolicyFunctional(self.policy, names)
        self.inner_step_sizes = InnerStepSizes(names, self.inner_lr, self.inner_steps, self.learn_inner_lr).to(self.device)

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer", "inner_step_sizes"], []

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "functional"]

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        super().set_env(as_task_vec_env(env, None, self.seed), force_reset)

    @classmethod
    def load(cls, path: Any, env: GymEnv | None = None, device: th.device | str = "auto", **kwargs: Any) -> Any:  # type: ignore[override]
        """SB3's ``load``; the deprecated ``adapt=`` keyword is mapped to ``adapt_layers`` (it would shadow ``adapt()``)."""
        if "adapt" in kwargs:
            kwargs["adapt_layers"] = resolve_adapt_layers("all", kwargs.pop("adapt"))
        return super().load(path, env=env, device=device, **kwargs)

    def meta_parameters(self) -> list[th.Tensor]:
        """The tensors the outer loop updates: the actor's parameters (and learned step sizes)."""
        params = list(self.functional.parameters().values())
        if self.learn_inner_lr:
            params.append(self.inner_step_sizes.log_lrs)
        return params

    # Collection
    def _clip_actions(self, actions: np.ndarray) -> np.ndarray:
        if isinstance(self.action_space, spaces.Box):
            return np.clip(actions, self.action_space.low, self.action_space.high)
        return actions

    def collect_episodes(
        self,
        env: VecEnv,
        tasks: Sequence[Any],
        adapted: Params | None,
        n_episodes: int | None,
        callback: BaseCallback | None = None,
        deterministic: bool = False,
        batch_timesteps: int | None = None,
    ) -> EpisodeBatch | None:
        """Collect ``n_episodes`` complete episodes of each task, task i acting with ``adapted[.][i]``.

        Sub-envs are shared out among the tasks as :func:`~sb3_meta.common.buffers.collect_episodes` does;
        the policy forward is batched over all sub-envs at every step.
        Counts every env step in ``num_timesteps`` when ``callback`` is given (training).

        :param env: a TaskVecEnv
        :param tasks: the tasks
        :param adapted: stacked adapted parameters (leading dimension ``len(tasks)``), ``None`` for θ itself
        :param n_episodes: complete episodes per task (``None`` with ``batch_timesteps``)
        :param callback: SB3 callback, called at every step; returning False stops collection (returns None)
        :param deterministic: act with the distribution's mode
        :param batch_timesteps: collect this many timesteps per task instead (MAML's sampler, see
            :func:`~sb3_meta.common.buffers.collect_episodes`)
        :return: the episodes as an :class:`EpisodeBatch`
        """
        policies = MAMLTaskPolicies(self, adapted, len(tasks))

        def on_step(dones: np.ndarray, infos: list[dict[str, Any]]) -> bool:
            assert callback is not None
            self.num_timesteps += len(dones)  # one per sub-env; a whole round at once when a RayVecEnv collected it
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            return True

        start_time = time.perf_counter()
        collected = collect_episodes(
            env,
            tasks,
            n_episodes,
            PolicyActors(policies, deterministic),
            on_step if callback is not None else None,
            batch_timesteps=batch_timesteps,
        )
        if collected is None:
            return None
        episodes, env_time = collected
        self._env_time += env_time
        self._collect_time += time.perf_counter() - start_time
        return self.episode_batch(episodes)

    def episode_batch(self, episodes: Sequence[Sequence[Episode]]) -> EpisodeBatch:
        """Pack ``episodes[task][episode]`` (collected here or elsewhere) and compute advantages with this model's settings."""
        batch = EpisodeBatch.from_episodes(episodes, self.device)
        return batch.compute_advantages(self.gamma, self.gae_lambda, self.normalize_advantage, self.baseline_reg)

    # The MetaLearner contract (sb3_meta.common.meta_learner)
    def meta_policies(self, n_tasks: int) -> MAMLTaskPolicies:
        """θ for ``n_tasks`` tasks."""
        return MAMLTaskPolicies(self, None, check_count("n_tasks", n_tasks))

    def adapt_to_episodes(
        self, rounds: Sequence[Sequence[Sequence[Episode]]], inner_lr: float | Sequence[float] | None = None
    ) -> MAMLTaskPolicies:
        """One inner step per round of episodes (``rounds[k][task]``, collected after ``k`` steps), from θ.

        :param inner_lr: test-time step sizes (default ``test_inner_lr``, see :meth:`step_size_schedule`)
        """
        if len(rounds) == 0:
            raise ValueError("adapt_to_episodes needs at least one round of episodes.")
        params = {k: v.detach() for k, v in self.functional.parameters().items()}
        batches = [self.episode_batch(round_episodes) for round_episodes in rounds]
        chain, _ = self.adapt_parameters(params, batches, create_graph=False, step_sizes=self.step_size_schedule(inner_lr))
        return MAMLTaskPolicies(self, chain[-1])

    def check_meta_test(self, batch_timesteps: int | None, inner_lr: float | Sequence[float] | None) -> None:
        if inner_lr is not None:
            check_step_sizes("inner_lr", inner_lr)

    def sample_adaptation(
        self,
        tasks: Sequence[Any],
        n_steps: int | None = None,
        callback: BaseCallback | None = None,
        env: VecEnv | None = None,
        episodes: int | None = None,
        deterministic: bool = False,
        collect_final: bool = True,
        inner_lr: float | Sequence[float] | None = None,
        batch_timesteps: int | None = None,
    ) -> tuple[list[EpisodeBatch], list[Params]] | None:
        """Collect episodes with θ, adapt on them, collect again with the adapted parameters, ``n_steps`` times.

        :param tasks: the tasks
        :param n_steps: inner steps (default ``inner_steps``)
        :param callback: SB3 callback (training only: counts timesteps)
        :param env: the TaskVecEnv to collect on (default: the training env)
        :param episodes: episodes per task and step (default ``episodes_per_task``)
        :param deterministic: act with the distribution's mode
        :param collect_final: also collect episodes with the parameters after the last step
        :param inner_lr: test-time step sizes, see :meth:`step_size_schedule`
        :param batch_timesteps: collect this many timesteps per task and step instead of ``episodes``
            episodes (MAML's Table 4 protocol)
        :return: the batches (batch k collected with the parameters after k steps) and the stacked
            parameters after each step (detached); ``None`` if the callback stopped training
        """
        n_steps = self.inner_steps if n_steps is None else check_count("n_steps", n_steps, minimum=0)
        return self._sample_adaptation(
            tasks, n_steps, self.step_size_schedule(inner_lr), callback, env, episodes, deterministic, collect_final,
            batch_timesteps,
        )  # fmt: skip

    def _sample_adaptation(
        self,
        tasks: Sequence[Any],
        n_steps: int,
        step_sizes: StepSizeSchedule,
        callback: BaseCallback | None = None,
        env: VecEnv | None = None,
        episodes: int | None = None,
        deterministic: bool = False,
        collect_final: bool = True,
        batch_timesteps: int | None = None,
    ) -> tuple[list[EpisodeBatch], list[Params]] | None:
        if len(tasks) == 0:
            raise ValueError("sample_adaptation needs at least one task, got none.")
        env = env or self.env
        if env is not self.env:
            check_spaces_match(env, self)
        if batch_timesteps is not None:
            batch_timesteps = check_count("batch_timesteps", batch_timesteps)
            episodes = None
        else:
            episodes = self.episodes_per_task if episodes is None else check_count("episodes", episodes)
        params = {k: v.detach() for k, v in self.functional.parameters().items()}
        batches: list[EpisodeBatch] = []
        chain: list[Params] = []
        adapted = None
        for step in range(n_steps + 1):
            if step == n_steps and not collect_final:
                break
            batch = self.collect_episodes(env, tasks, adapted, episodes, callback, deterministic, batch_timesteps)
            if batch is None:
                return None
            batches.append(batch)
            if step < n_steps:
                adapted = self.adapt_parameters(params, batches, create_graph=False, step_sizes=step_sizes)[0][-1]
                chain.append(adapted)
        return batches, chain

    # Training loop
    def meta_update(self, batches: list[EpisodeBatch], chain: list[Params]) -> None:
        """Update θ from the episodes of one meta-iteration (implemented by MetaTRPO / MetaPPO)."""
        raise NotImplementedError

    def _sample_train_tasks(self) -> list[Any]:
        replace = False if self.sample_without_replacement else None
        return get_task_vec_env(self.env).sample_tasks(self.meta_batch_size, split="train", replace=replace)

    def learn(
        self: SelfMetaOnPolicyAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MetaOnPolicyAlgorithm",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMetaOnPolicyAlgorithm:
        """Meta-train for ``total_timesteps`` env steps (pre- and post-adaptation), in whole meta-iterations.

        ``learn(1)`` runs exactly one meta-iteration; ``learn(0)`` (or less) none, as in SB3.
        """
        iteration = 0
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        while self.num_timesteps < total_timesteps:
            self._env_time = self._collect_time = 0.0
            iteration_start = time.perf_counter()
            callback.on_rollout_start()
            sampled = self._sample_adaptation(
                self._sample_train_tasks(), self.inner_steps, self.inner_step_sizes.step_sizes, callback
            )
            if sampled is None:
                break
            batches, chain = sampled
            callback.update_locals(locals())
            callback.on_rollout_end()
            iteration += 1
            self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
            update_start = time.perf_counter()
            self.policy.set_training_mode(True)
            with torch_threads(self.update_threads):
                self.meta_update(batches, chain)
            self._n_updates += 1
            update_time = time.perf_counter() - update_start
            self._record_iteration(batches, update_time, time.perf_counter() - iteration_start)
            if log_interval is not None and iteration % log_interval == 0:
                self.dump_logs(iteration)
        callback.on_training_end()
        return self

    def dump_logs(self, iteration: int = 0) -> None:
        """SB3's on-policy log dump (``time/iterations``, ``rollout/ep_rew_mean``, ``time/fps``...)."""
        OnPolicyAlgorithm.dump_logs(self, iteration)  # type: ignore[arg-type]  # uses BaseAlgorithm's attributes only

    def _record_iteration(self, batches: list[EpisodeBatch], update_time: float, iteration_time: float) -> None:
        pre, post = batches[0], batches[-1]
        self.logger.record("meta/pre_adaptation_return", pre.task_returns().mean().item())
        self.logger.record("meta/post_adaptation_return", post.task_returns().mean().item())
        self.logger.record("meta/pre_adaptation_success", pre.task_success().mean().item())
        self.logger.record("meta/post_adaptation_success", post.task_success().mean().item())
        self.logger.record("meta/baseline_explained_variance", post.baseline_explained_variance)
        if self.learn_inner_lr:
            self.logger.record("meta/inner_lr_mean", self.inner_step_sizes.log_lrs.exp().mean().item())
        self.logger.record("time/sampling_s", self._collect_time)
        self.logger.record("time/env_step_s", self._env_time)
        self.logger.record("time/update_s", update_time)
        self.logger.record("time/iteration_s", iteration_time)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    # Meta-test
    def adapt(
        self,
        env: GymEnv | None = None,
        task: Any = None,
        n_steps: int = 1,
        episodes: int | None = None,
        inner_lr: float | Sequence[float] | None = None,
    ) -> AdaptedPolicy:
        """Adapt the meta-policy to ``task`` with ``n_steps`` inner steps; the meta-parameters are not changed.

        :param env: the task distribution to collect episodes on (default: the training env)
        :param task: the task (default: the current task of the env's first sub-env)
        :param n_steps: inner steps (0: the meta-policy itself)
        :param episodes: episodes before each step (default ``episodes_per_task``)
        :param inner_lr: step sizes, one per step (default: ``test_inner_lr``, see :meth:`step_size_schedule`)
        :return: an :class:`~sb3_meta.maml.policies.AdaptedPolicy` with SB3's ``predict``
        """
        vec_env = self.env if env is None else as_task_vec_env(env, None, None)
        task = get_task_vec_env(vec_env).get_tasks()[0] if task is None else task
        adapted = adapt_to_task(self, vec_env, task, n_steps, episodes, inner_lr)
        assert isinstance(adapted, AdaptedPolicy)
        adapted.task = task
        return adapted


def _default_n_envs(env: Any, episodes_per_iteration: int) -> int:
    from sb3_meta.vec_env import native_vec_env

    return episodes_per_iteration if isinstance(env, str) and native_vec_env(env) is not None else 1
