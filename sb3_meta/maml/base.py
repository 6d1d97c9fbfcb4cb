"""What MetaTRPO and MetaPPO share: task sampling, batched episode collection, the inner loop, the meta-test."""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import safe_mean

from sb3_meta.common.buffers import Episode, EpisodeBatch
from sb3_meta.common.checks import check_count, check_finite_observation, check_number, check_range, check_step_sizes
from sb3_meta.common.maml.functional import InnerStepSizes, PolicyFunctional, adapted_parameter_names
from sb3_meta.common.maml.inner_loop import Params, StepSizeSchedule, inner_loop, mean_step_sizes, meta_test_step_sizes
from sb3_meta.common.meta_learner import Rounds, run_meta_test
from sb3_meta.common.save_util import AtomicSaveLoadMixin
from sb3_meta.common.threads import torch_threads
from sb3_meta.maml.checks import check_adapt_layers, check_loss_weights, check_observation_space, check_policy
from sb3_meta.maml.policies import AdaptedPolicy, MAMLTaskPolicies, MlpPolicy
from sb3_meta.vec_env import TaskVecEnv, as_task_vec_env, fit_to_meta_batch, get_task_vec_env, native_vec_env

__all__ = ["MetaOnPolicyAlgorithm"]

SelfMetaOnPolicyAlgorithm = TypeVar("SelfMetaOnPolicyAlgorithm", bound="MetaOnPolicyAlgorithm")


class MetaOnPolicyAlgorithm(AtomicSaveLoadMixin, BaseAlgorithm):
    """The base of MAML-style meta-algorithms over SB3 ``ActorCriticPolicy`` policies.

    One meta-iteration samples ``meta_batch_size`` train tasks, collects ``episodes_per_task`` complete episodes per
    task with θ, takes ``inner_steps`` policy-gradient steps (fresh episodes after each), collects post-adaptation
    episodes and calls :meth:`meta_update`. As a :class:`~sb3_meta.common.meta_learner.MetaLearner` it collects with
    sampled actions (the inner policy-gradient step needs them) and takes one inner step per round of episodes.

    :param policy: the policy (``"MlpPolicy"`` or an ``ActorCriticPolicy`` subclass)
    :param env: a task distribution: a :class:`~sb3_meta.vec_env.TaskVecEnv`, a VecEnv of MetaEnvs, a ``MetaEnv``, an env id
    :param learning_rate: outer learning rate (used by MetaPPO)
    :param meta_batch_size: tasks per meta-iteration
    :param episodes_per_task: complete episodes per task and per inner step (and post-adaptation)
    :param inner_lr: inner-loop step size α
    :param inner_steps: inner policy-gradient steps
    :param adapt_layers: ``"all"`` (MAML) or ``"head"`` (ANIL: only the action head and log-std adapt)
    :param first_order: FOMAML (ignore second derivatives through the inner step)
    :param learn_inner_lr: learn one step size per adapted tensor and inner step in the outer loop
    :param inner_loss_weights: MAML++ multi-step loss: the outer objective's weight after each inner step (default: last)
    :param test_inner_lr: step sizes of test-time adaptation (``adapt``, ``evaluate_adaptation``...), one per step,
        the last one repeating. ``None``: the trained ones for ``inner_steps`` steps, then half the last one (MAML's
        evaluation: α, then α/2); learned step sizes (``learn_inner_lr``) are used as learned
    :param gamma: discount factor
    :param gae_lambda: GAE λ over complete episodes (1: Monte-Carlo returns minus the baseline)
    :param normalize_advantage: standardise advantages per task
    :param baseline_reg: ridge coefficient of the linear feature baseline
    :param sample_without_replacement: draw a meta-batch's tasks without replacement (default: while a finite split allows)
    :param update_threads: torch threads of the meta-update only, set and restored around it (``None``: unchanged)
    :param n_envs: sub-envs of an env id, or of a vectorized family's env left to choose (default: one per episode)
    :param tensorboard_log: TensorBoard log folder
    :param policy_kwargs: passed to the policy
    :param verbose: 0 silent, 1 info
    :param seed: random seed
    :param device: torch device
    :param _init_setup_model: build the networks at construction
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
    ) -> None:
        self.adapt_layers = check_adapt_layers(adapt_layers)
        self.meta_batch_size = check_count("meta_batch_size", meta_batch_size)
        self.episodes_per_task = check_count("episodes_per_task", episodes_per_task)
        self.inner_steps = check_count("inner_steps", inner_steps)
        self.inner_lr = check_number("inner_lr", inner_lr, positive=True)
        weights = check_loss_weights(inner_loss_weights, inner_steps)
        self.inner_loss_weights = [w / sum(weights) for w in weights]
        self.test_inner_lr = None if test_inner_lr is None else list(check_step_sizes("test_inner_lr", test_inner_lr))
        self.gamma = check_range("gamma", gamma, 0.0, 1.0)
        self.gae_lambda = check_range("gae_lambda", gae_lambda, 0.0, 1.0)
        self.baseline_reg = check_number("baseline_reg", baseline_reg, non_negative=True)
        learning_rate = (
            learning_rate if callable(learning_rate) else check_number("learning_rate", learning_rate, positive=True)
        )
        n_envs = None if n_envs is None else check_count("n_envs", n_envs)
        check_policy(policy, policy_kwargs)
        if env is not None:  # None only while loading a saved model
            native = isinstance(env, str) and native_vec_env(env) is not None  # one sub-env per episode of an iteration
            env = as_task_vec_env(env, n_envs or (meta_batch_size * episodes_per_task if native else 1), seed)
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
        self.first_order = first_order
        self.learn_inner_lr = learn_inner_lr
        self.normalize_advantage = normalize_advantage
        self.sample_without_replacement = sample_without_replacement
        self.update_threads = None if update_threads is None else check_count("update_threads", update_threads)
        self._env_time = self._collect_time = 0.0
        self._skipped_updates = 0
        if self.env is not None and sample_without_replacement:  # fails early if the split is too small
            get_task_vec_env(self.env).sample_tasks(meta_batch_size, split="train", replace=False)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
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

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False) -> Any:
        """SB3's ``predict`` with the meta-parameters; a NaN or inf in ``observation`` is a ``ValueError``."""
        check_finite_observation(observation, f"{type(self).__name__}.predict")
        return super().predict(observation, state, episode_start, deterministic)

    def meta_parameters(self) -> list[th.Tensor]:
        """The tensors the outer loop updates: the actor's parameters (and learned step sizes)."""
        learned_step_sizes = [self.inner_step_sizes.log_lrs] if self.learn_inner_lr else []
        return [*self.functional.parameters().values(), *learned_step_sizes]

    def _inner_loop(
        self, theta: Params, batches: list[EpisodeBatch], create_graph: bool = True
    ) -> tuple[list[Params], Params]:
        """The inner loop at the training step sizes (:func:`~sb3_meta.common.maml.inner_loop.inner_loop`) from ``theta``."""
        return inner_loop(self.functional, theta, batches, self.inner_step_sizes.step_sizes, self.first_order, create_graph)

    def _test_step_sizes(self, inner_lr: float | Sequence[float] | None = None) -> StepSizeSchedule:
        """The step sizes of test-time adaptation: ``inner_lr``, else as ``test_inner_lr`` says."""
        schedule = self.test_inner_lr if inner_lr is None else check_step_sizes("inner_lr", inner_lr)
        return meta_test_step_sizes(self.inner_step_sizes, self.inner_steps, self.learn_inner_lr, schedule)

    def describe_step_sizes(self, n_steps: int, inner_lr: float | Sequence[float] | None = None) -> list[float]:
        """The step size of each of ``n_steps`` test-time steps (the mean over tensors for learned ones)."""
        return mean_step_sizes(self._test_step_sizes(inner_lr), n_steps)

    def _collect_iteration(
        self, tasks: Sequence[Any], callback: BaseCallback | None = None
    ) -> tuple[list[EpisodeBatch], list[Params]] | None:
        """One meta-iteration's :func:`~sb3_meta.common.meta_learner.run_meta_test` at the training step sizes: the batches
        (batch k collected after k steps) and the adapted parameters after each step; ``None`` if ``callback`` stopped it."""
        theta = {k: v.detach() for k, v in self.functional.parameters().items()}
        batches: list[EpisodeBatch] = []
        chain: list[Params] = []

        def on_step(dones: np.ndarray, infos: list[dict[str, Any]]) -> bool:
            assert callback is not None
            self.num_timesteps += len(dones)  # one per sub-env; a whole round at once when a RayVecEnv collected it
            callback.update_locals(locals())
            if keep_going := callback.on_step():
                self._update_info_buffer(infos, dones)
            return keep_going

        def adapt(rounds: Rounds) -> MAMLTaskPolicies:
            batches.extend(self.episode_batch(episodes) for episodes in rounds[len(batches) :])
            chain.append(self._inner_loop(theta, batches, create_graph=False)[0][-1])
            return MAMLTaskPolicies(self, chain[-1])

        run = run_meta_test(self, self.env, tasks, self.inner_steps, on_step=on_step if callback else None, adapt=adapt)
        self._collect_time, self._env_time = run.collect_time, run.env_time
        if run.stopped:
            return None
        batches.extend(self.episode_batch(episodes) for episodes in run.rounds[len(batches) :])
        return batches, chain

    def episode_batch(self, episodes: Sequence[Sequence[Episode]]) -> EpisodeBatch:
        """Pack ``episodes[task][episode]`` (collected here or elsewhere) and compute advantages with this model's settings."""
        batch = EpisodeBatch.from_episodes(episodes, self.device)
        return batch.compute_advantages(self.gamma, self.gae_lambda, self.normalize_advantage, self.baseline_reg)

    def meta_policies(self, n_tasks: int) -> MAMLTaskPolicies:
        """θ for ``n_tasks`` tasks."""
        return MAMLTaskPolicies(self, None, check_count("n_tasks", n_tasks))

    def adapt_to_episodes(self, rounds: Rounds, inner_lr: float | Sequence[float] | None = None) -> MAMLTaskPolicies:
        """One inner step per round of episodes (``rounds[k][task]``, collected after ``k`` steps), from θ.

        :param inner_lr: test-time step sizes (default ``test_inner_lr``, see :meth:`describe_step_sizes`)
        """
        if len(rounds) == 0:
            raise ValueError("adapt_to_episodes needs at least one round of episodes.")
        params = {k: v.detach() for k, v in self.functional.parameters().items()}
        batches = [self.episode_batch(round_episodes) for round_episodes in rounds]
        chain, _ = inner_loop(self.functional, params, batches, self._test_step_sizes(inner_lr), self.first_order, False)
        return MAMLTaskPolicies(self, chain[-1])

    def check_meta_test(self, batch_timesteps: int | None, inner_lr: float | Sequence[float] | None) -> None:
        if inner_lr is not None:
            check_step_sizes("inner_lr", inner_lr)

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
        """Meta-train for ``total_timesteps`` env steps in whole meta-iterations (``learn(1)``: one; ``learn(0)``: none)."""
        iteration = 0
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        while self.num_timesteps < total_timesteps:
            iteration_start = time.perf_counter()
            callback.on_rollout_start()
            sampled = self._collect_iteration(self._sample_train_tasks(), callback)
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
            self._record_iteration(batches, time.perf_counter() - update_start, time.perf_counter() - iteration_start)
            if log_interval is not None and iteration % log_interval == 0:
                self.dump_logs(iteration)
        callback.on_training_end()
        return self

    def dump_logs(self, iteration: int = 0) -> None:
        """Write the log after meta-iteration ``iteration``, with SB3's on-policy keys (``rollout/ep_rew_mean``...)."""
        assert self.ep_info_buffer is not None and self.ep_success_buffer is not None
        time_elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        if iteration > 0:
            self.logger.record("time/iterations", iteration, exclude="tensorboard")
        if len(self.ep_info_buffer) > 0 and len(self.ep_info_buffer[0]) > 0:
            self.logger.record("rollout/ep_rew_mean", safe_mean([ep_info["r"] for ep_info in self.ep_info_buffer]))
            self.logger.record("rollout/ep_len_mean", safe_mean([ep_info["l"] for ep_info in self.ep_info_buffer]))
        self.logger.record("time/fps", int((self.num_timesteps - self._num_timesteps_at_start) / time_elapsed))
        self.logger.record("time/time_elapsed", int(time_elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        if len(self.ep_success_buffer) > 0:
            self.logger.record("rollout/success_rate", safe_mean(self.ep_success_buffer))
        self.logger.dump(step=self.num_timesteps)

    def _record_iteration(self, batches: list[EpisodeBatch], update_time: float, iteration_time: float) -> None:
        for stage, batch in (("pre", batches[0]), ("post", batches[-1])):
            self.logger.record(f"meta/{stage}_adaptation_return", batch.task_returns().mean().item())
            self.logger.record(f"meta/{stage}_adaptation_success", batch.task_success().mean().item())
        self.logger.record("meta/baseline_explained_variance", batches[-1].baseline_explained_variance)
        if self.learn_inner_lr:
            self.logger.record("meta/inner_lr_mean", self.inner_step_sizes.log_lrs.exp().mean().item())
        times = {"sampling_s": self._collect_time, "env_step_s": self._env_time, "update_s": update_time}
        for key, value in {**times, "iteration_s": iteration_time}.items():
            self.logger.record(f"time/{key}", value)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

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
        :param inner_lr: step sizes, one per step (default: ``test_inner_lr``)
        :return: an :class:`~sb3_meta.maml.policies.AdaptedPolicy` with SB3's ``predict``
        """
        vec_env = self.env if env is None else as_task_vec_env(env, None, None)
        task = get_task_vec_env(vec_env).get_tasks()[0] if task is None else task
        run = run_meta_test(self, vec_env, [task], n_steps, episodes, inner_lr=inner_lr, collect_final=False)
        adapted = run.policies[-1].predictor(0)
        assert isinstance(adapted, AdaptedPolicy)
        adapted.task = task
        return adapted
