"""MQL's adaptation (Fakoor et al. 2020, Sec. 4.2) and its side of the meta-learner contract.

:class:`MQLAdaptationMixin` gives :class:`~sb3_meta.mql.mql.MQL` the
:class:`~sb3_meta.common.meta_learner.MetaLearner` methods: the policies it collects with
(:class:`MQLTaskPolicies`, a history window per sub-env), adaptation from given episodes (propensity
classifier, ESS, proximal TD3 steps) and ``adapt()``, which returns a :class:`ContextPolicy` (SB3's
``predict`` plus how to advance the history window).
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import GymEnv
from torch import nn

from sb3_meta.common.checks import check_count
from sb3_meta.common.collection import Episode
from sb3_meta.common.meta_learner import adapt_to_task
from sb3_meta.mql.buffers import ContextReplayBuffer, ContextReplayBufferSamples
from sb3_meta.mql.propensity import (
    LogisticRegression,
    effective_sample_size,
    fit_logistic_regression,
    propensity_weights,
    proximal_coefficient,
)
from sb3_meta.vec_env import as_task_vec_env, get_task_vec_env

if TYPE_CHECKING:
    from sb3_meta.mql.mql import MQL

__all__ = ["NEW_TASK_ID", "ContextPolicy", "MQLAdaptationMixin", "MQLTaskPolicies", "ParameterSnapshot"]

#: Task id under which transitions of a task being adapted to are stored.
NEW_TASK_ID = -2


class ParameterSnapshot(nn.Module):
    """Frozen copies of named parameters (θ_meta), kept as buffers so that they travel in ``save``/``load``.

    :param parameters: name -> tensor
    """

    def __init__(self, parameters: dict[str, th.Tensor]) -> None:
        super().__init__()
        self.names = list(parameters)
        for name, value in parameters.items():
            self.register_buffer(name.replace(".", "__"), value.detach().clone())

    def get(self, name: str) -> th.Tensor:
        return getattr(self, name.replace(".", "__"))

    def squared_distance(self, module: nn.Module, prefix: str) -> th.Tensor:
        """``Σ ‖θ − θ_meta‖²`` over the parameters of ``module`` stored under ``prefix``."""
        terms = [(param - self.get(f"{prefix}.{name}")).pow(2).sum() for name, param in module.named_parameters()]
        return th.stack(terms).sum()


class ContextPolicy:
    """One task's MQL policy as a predictor: SB3's ``predict`` with the history window as ``state``.

    Implements :class:`~sb3_meta.common.meta_learner.ContextPredictor`::

        state = policy.initial_state(obs)
        action, _ = policy.predict(obs, state=state, deterministic=True)
        obs_next, reward, ... = env.step(action)
        state = policy.next_state(state, action, reward, obs_next)

    :param model: the (adapted or meta-trained) MQL model it acts with (:attr:`model`)
    """

    def __init__(self, model: MQL) -> None:
        self.model = model

    def initial_state(self, observations: np.ndarray) -> tuple[np.ndarray, ...]:
        return (self.model.policy.initial_history(observations),)

    def next_state(
        self, state: tuple[np.ndarray, ...], actions: np.ndarray, rewards: np.ndarray, next_observations: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        scaled = self.model.policy.scale_action(np.asarray(actions).reshape(len(state[0]), -1))
        return (self.model.update_history(state[0], scaled, np.asarray(rewards).reshape(-1), next_observations),)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Actions for ``observation`` given the history ``state`` (default: an episode's first window)."""
        if state is None:
            batch = np.asarray(observation).reshape(-1, *self.model.observation_space.shape)  # type: ignore[misc]
            state = self.initial_state(batch)
        actions, _ = self.model.predict(observation, state=state, deterministic=deterministic)
        return actions, state


class _HistoryActor:
    """The collector's actor: per sub-env history windows, each task acting with its own model."""

    def __init__(self, models: list[MQL], assignment: np.ndarray, deterministic: bool) -> None:
        self.meta = models[0]
        self.groups: dict[int, tuple[MQL, np.ndarray]] = {}
        for j, task in enumerate(assignment):
            model = models[int(task)]
            self.groups.setdefault(id(model), (model, np.empty(0, dtype=np.int64)))
            self.groups[id(model)] = (model, np.append(self.groups[id(model)][1], j))
        self.deterministic = deterministic
        self.history: np.ndarray | None = None
        self.n_envs = len(assignment)

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        observations = np.asarray(observations)
        policy = self.meta.policy
        if self.history is None:
            self.history = policy.initial_history(observations)
        scaled = np.zeros((self.n_envs, *policy.action_space.shape), dtype=np.float32)  # type: ignore[misc]
        for model, members in self.groups.values():
            actions, _ = model.predict(observations[members], state=(self.history[members],), deterministic=True)
            scaled[members] = model.policy.scale_action(actions)
        if not self.deterministic and self.meta.action_noise is not None:
            scaled = np.clip(scaled + self.meta.action_noise(), -1, 1)
        return policy.unscale_action(scaled)

    def observe(self, actions: np.ndarray, rewards: np.ndarray, observations: np.ndarray, dones: np.ndarray) -> None:
        assert self.history is not None
        policy = self.meta.policy
        self.history = self.meta.update_history(self.history, policy.scale_action(actions), rewards, observations)
        for j in map(int, np.flatnonzero(dones)):
            self.history[j] = policy.initial_history(np.asarray(observations)[j : j + 1])[0]


class MQLTaskPolicies:
    """The policies of several tasks for the collector: one MQL model per task (the meta-trained one, or adapted).

    Implements :class:`~sb3_meta.common.meta_learner.TaskPolicies`. Non-deterministic collection adds the
    meta-trained model's ``action_noise`` (if any).
    """

    def __init__(self, models: Sequence[MQL]) -> None:
        self.models = list(models)

    @property
    def n_tasks(self) -> int:
        return len(self.models)

    def actor(self, assignment: np.ndarray, deterministic: bool) -> _HistoryActor:
        return _HistoryActor(self.models, assignment, deterministic)

    def predictor(self, index: int) -> ContextPolicy:
        return ContextPolicy(self.models[index])


class MQLAdaptationMixin:
    """The meta-learner side of :class:`~sb3_meta.mql.mql.MQL`: collection policies, adaptation, ``adapt()``."""

    collect_deterministic: ClassVar[bool] = True

    # The MetaLearner contract
    def meta_policies(self: MQL, n_tasks: int) -> MQLTaskPolicies:  # type: ignore[misc]
        """The meta-trained policy (with its context) for ``n_tasks`` tasks."""
        return MQLTaskPolicies([self] * check_count("n_tasks", n_tasks))

    def adapt_to_episodes(  # type: ignore[misc]
        self: MQL, rounds: Sequence[Sequence[Sequence[Episode]]], inner_lr: Any = None
    ) -> MQLTaskPolicies:
        """Adapt to each task on all its episodes so far (``rounds[k][task]``); MQL adapts once per call.

        Before any training, without the meta-training replay buffer (a loaded model whose buffer was not loaded)
        or with ``adaptation=False``, the meta-trained policy is returned (with a warning naming the reason in the
        first two cases).
        """
        self.check_meta_test(None, inner_lr)
        if len(rounds) == 0:
            raise ValueError("adapt_to_episodes needs at least one round of episodes.")
        if not self.adaptation:
            return self.meta_policies(len(rounds[0]))
        if not self._can_adapt():
            if self._n_updates == 0:
                problem = "MQL has not been trained yet"
            else:  # a loaded model: SB3 saves the replay buffer apart from the model
                problem = (
                    "MQL's adaptation recycles the meta-training replay buffer, which is empty here (a model loaded "
                    "without its buffer: save it with model.save_replay_buffer or train --save-replay-buffer, load it "
                    "with model.load_replay_buffer), so it has no data to adapt on"
                )
            warnings.warn(f"{problem}: the adapted policies are the meta-trained one.", stacklevel=2)
            return self.meta_policies(len(rounds[0]))
        per_task = [[episode for round_episodes in rounds for episode in round_episodes[i]] for i in range(len(rounds[0]))]
        return MQLTaskPolicies([self.adapt_to_task_episodes(episodes) for episodes in per_task])

    def check_meta_test(self, batch_timesteps: int | None, inner_lr: Any) -> None:
        if inner_lr is not None:
            raise ValueError("inner_lr does not apply to MQL, which adapts by propensity-weighted TD3 steps.")
        if batch_timesteps is not None:
            raise ValueError("MQL's meta-test protocol collects whole episodes: use episodes_per_task, not batch_timesteps.")

    def describe_step_sizes(self, n_steps: int, inner_lr: Any = None) -> None:
        return None

    def adapt(  # type: ignore[misc]
        self: MQL,
        env: GymEnv | None = None,
        task: Any = None,
        n_steps: int = 1,
        episodes: int | None = None,
        inner_lr: Any = None,
    ) -> ContextPolicy:
        """Collect ``episodes`` episodes of ``task`` with the meta-trained policy, then run MQL's adaptation on them.

        This model (θ_meta, its optimisers and replay buffer) is not changed; the adapted model is the returned
        policy's ``model``. With ``adaptation=False`` (TD3-context) the policy acts with this model itself.

        :param env: the task distribution to collect on (default: the training env)
        :param task: the task (default: the current task of the env's first sub-env)
        :param n_steps: rounds of collection and adaptation (0: the meta-trained policy)
        :param episodes: new-task episodes per round (default ``episodes_per_task``)
        :param inner_lr: not used by MQL (must be ``None``)
        """
        self._check_trained()
        vec_env = self.env if env is None else as_task_vec_env(env, None, None)
        task = get_task_vec_env(vec_env).get_tasks()[0] if task is None else task
        policy = adapt_to_task(self, vec_env, task, n_steps, episodes, inner_lr)
        assert isinstance(policy, ContextPolicy)
        return policy

    # Adaptation
    def _can_adapt(self: MQL) -> bool:  # type: ignore[misc]
        return self._n_updates > 0 and self.replay_buffer is not None and self.replay_buffer.size() > 0

    def _check_trained(self: MQL) -> None:  # type: ignore[misc]
        if self._n_updates == 0:
            raise RuntimeError(
                "MQL.adapt needs a meta-trained model: call learn() first (no gradient step has been taken yet)."
            )
        if self.replay_buffer is None or self.replay_buffer.size() == 0:
            raise RuntimeError(
                "MQL.adapt recycles the meta-training replay buffer, which is empty (SB3 does not save it with the model): "
                "call model.load_replay_buffer(path) after loading, or train first."
            )

    def propensity_features(self: MQL, data: ContextReplayBufferSamples) -> np.ndarray:  # type: ignore[misc]
        """Classifier features of transitions: the meta-trained actor's context ``z`` (and the observation)."""
        parts = []
        with th.no_grad():
            if self.actor.context_encoder is not None:
                parts.append(self.actor.context_encoder(data.histories))
            if self.propensity_use_observations or self.actor.context_encoder is None:
                parts.append(data.observations)
        return th.cat(parts, dim=1).cpu().numpy()

    def fit_propensity(  # type: ignore[misc]
        self: MQL, new_data: ContextReplayBufferSamples
    ) -> tuple[LogisticRegression, np.ndarray, int]:
        """Fit the classifier on ``new_data`` against recent meta-train transitions.

        :return: the classifier, β of the meta-train sample it saw, and that sample's size
        """
        n_new = len(new_data.rewards)
        n_train = self.propensity_train_samples or n_new
        train_data = self.replay_buffer.samples_at(*self.replay_buffer.sample_recent_indices(n_train))
        new_features, train_features = self.propensity_features(new_data), self.propensity_features(train_data)
        features = np.concatenate([new_features, train_features])
        labels = np.concatenate([np.ones(n_new), np.zeros(n_train)])
        classifier = fit_logistic_regression(features, labels, self.propensity_reg, self.propensity_max_iter)
        beta = propensity_weights(classifier, train_features, n_new, n_train, self.beta_clip)
        return classifier, beta, n_train

    def _copy_for_adaptation(self: MQL) -> MQL:  # type: ignore[misc]
        """A deep copy that shares what adaptation must not copy (the env, the meta-train replay buffer, the logger)."""
        shared = [self.env, self.replay_buffer, getattr(self, "_logger", None), self._vec_normalize_env]
        memo: dict[int, Any] = {id(obj): obj for obj in shared if obj is not None}
        adapted: MQL = copy.deepcopy(self, memo)
        lr = self.adaptation_learning_rate or self.lr_schedule(self._current_progress_remaining)
        optimizer_kwargs = self.policy.optimizer_kwargs
        adapted.actor.optimizer = self.policy.optimizer_class(adapted.actor.parameters(), lr=lr, **optimizer_kwargs)  # type: ignore[call-arg]
        adapted.critic.optimizer = self.policy.optimizer_class(adapted.critic.parameters(), lr=lr, **optimizer_kwargs)  # type: ignore[call-arg]
        adapted.theta_meta = ParameterSnapshot(self._network_parameters())
        adapted.is_adapted = True
        adapted._last_obs = None
        return adapted

    def adapt_to_task_episodes(self: MQL, episodes: Sequence[Episode]) -> MQL:  # type: ignore[misc]
        """MQL's adaptation (Fakoor et al. 2020, Sec. 4.2) on one new task's ``episodes``; returns a new model.

        1. fit the propensity classifier, β on meta-train transitions, ESS, λ (1 − ESS or ``proximal_coef``);
        2. ``adaptation_new_steps`` TD3 steps on the new transitions;
        3. ``adaptation_meta_steps`` TD3 steps on ``batch_size * adaptation_batch_multiplier`` meta-train
           transitions weighted by β, with ``λ‖θ − θ_meta‖²`` on actor and critic.
        """
        if not self.adaptation:
            return self
        self._check_trained()
        new_buffer = self._episode_buffer(episodes)
        n_new = new_buffer.size()
        new_data = new_buffer.samples_at(np.arange(n_new), np.zeros(n_new, dtype=np.int64))
        classifier, beta, n_train = self.fit_propensity(new_data)
        ess = effective_sample_size(beta)
        lam = proximal_coefficient(ess) if self.proximal_coef is None else float(self.proximal_coef)
        adapted = self._copy_for_adaptation()
        adapted.replay_buffer = new_buffer
        adapted.policy.set_training_mode(True)
        for _ in range(self.adaptation_new_steps):
            adapted._gradient_step(new_buffer.sample(self.batch_size))  # type: ignore[arg-type]
        meta_batch = self.batch_size * self.adaptation_batch_multiplier
        weights_mean = []
        for _ in range(self.adaptation_meta_steps):
            data = self.replay_buffer.sample(meta_batch, env=self._vec_normalize_env)
            batch_beta = propensity_weights(classifier, self.propensity_features(data), n_new, n_train, self.beta_clip)  # type: ignore[arg-type]
            if self.normalize_beta:
                batch_beta = batch_beta / max(batch_beta.mean(), 1e-8)
            weights_mean.append(float(batch_beta.mean()))
            weights = th.as_tensor(batch_beta, dtype=th.float32, device=self.device).reshape(-1, 1)
            adapted._gradient_step(data, weights, lam)  # type: ignore[arg-type]
        adapted.policy.set_training_mode(False)
        adapted.adaptation_info = {
            "ess": ess,
            "proximal_coef": lam,
            "beta_mean": float(beta.mean()),
            "beta_max": float(beta.max()),
            "batch_beta_mean": float(np.mean(weights_mean)) if weights_mean else float("nan"),
            "n_new_transitions": float(n_new),
            "classifier_iterations": float(classifier.n_iterations),
        }
        if getattr(self, "_logger", None) is not None:  # a loaded model has no logger before learn()
            for key, value in adapted.adaptation_info.items():
                self.logger.record(f"adapt/{key}", value)
        return adapted

    def _episode_buffer(self: MQL, episodes: Sequence[Episode]) -> ContextReplayBuffer:  # type: ignore[misc]
        """The new task's transitions in a replay buffer of their own (actions scaled to [-1, 1])."""
        size = sum(len(episode) for episode in episodes)
        if size == 0:
            raise ValueError("Cannot adapt on no transitions: collect at least one step of the new task.")
        buffer = ContextReplayBuffer(
            size,
            self.observation_space,
            self.action_space,
            device=self.device,
            history_length=self.replay_buffer.history_length,
        )
        buffer.current_task_ids[:] = NEW_TASK_ID
        for episode in episodes:
            if episode.next_observations is None:
                raise ValueError(
                    "MQL adapts on transitions: the episodes need next_observations (the collector records them)."
                )
            scaled = self.policy.scale_action(np.asarray(episode.actions, dtype=np.float32))
            dones = episode.dones
            buffer.start_episodes()
            for t in range(len(episode)):
                info = {"TimeLimit.truncated": bool(episode.truncated and t == len(episode) - 1)}
                buffer.add(
                    episode.observations[t : t + 1],
                    episode.next_observations[t : t + 1],
                    scaled[t : t + 1],
                    episode.rewards[t : t + 1],
                    dones[t : t + 1],
                    [info],
                )
        return buffer
