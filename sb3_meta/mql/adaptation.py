"""MQL's adaptation (Fakoor et al. 2020, Sec. 4.2) and the policies MQL acts with in the meta-test.

:class:`MQLAdaptation` adapts a meta-trained :class:`~sb3_meta.mql.mql.MQL` model to a new task's episodes
(propensity classifier, ESS, proximal TD3 steps) and returns the adapted model. :class:`MQLTaskPolicies` (a history
window per sub-env) are what the collector acts with, :class:`ContextPolicy` (SB3's ``predict`` plus how to advance
the history window) what ``MQL.adapt()`` returns.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.vec_env import VecNormalize
from torch import nn

from sb3_meta.common.collection import Episode
from sb3_meta.mql.buffers import ContextReplayBuffer, ContextReplayBufferSamples
from sb3_meta.mql.policies import ContextActor, MQLPolicy
from sb3_meta.mql.propensity import (
    LogisticRegression,
    effective_sample_size,
    fit_logistic_regression,
    propensity_weights,
    proximal_coefficient,
)

__all__ = [
    "NEW_TASK_ID",
    "AdaptableModel",
    "ContextModel",
    "ContextPolicy",
    "MQLAdaptation",
    "MQLTaskPolicies",
    "ParameterSnapshot",
]

SelfAdaptableModel = TypeVar("SelfAdaptableModel", bound="AdaptableModel")


class ContextModel(Protocol):
    """What MQL's policies act with: an :class:`~sb3_meta.mql.mql.MQL` model, meta-trained or adapted."""

    @property
    def policy(self) -> MQLPolicy: ...

    @property
    def observation_space(self) -> spaces.Space: ...

    @property
    def action_noise(self) -> ActionNoise | None: ...

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]: ...

    def update_history(
        self, history: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_observations: np.ndarray
    ) -> np.ndarray: ...


class AdaptableModel(ContextModel, Protocol):
    """What :class:`MQLAdaptation` reads and runs of an :class:`~sb3_meta.mql.mql.MQL` model (see its parameters)."""

    replay_buffer: ContextReplayBuffer
    adaptation_info: dict[str, float]

    @property
    def action_space(self) -> spaces.Space: ...

    @property
    def device(self) -> th.device: ...

    @property
    def actor(self) -> ContextActor: ...

    @property
    def logger(self) -> Logger: ...

    @property
    def _vec_normalize_env(self) -> VecNormalize | None: ...

    @property
    def batch_size(self) -> int: ...

    @property
    def adaptation(self) -> bool: ...

    @property
    def adaptation_new_steps(self) -> int: ...

    @property
    def adaptation_meta_steps(self) -> int: ...

    @property
    def adaptation_batch_multiplier(self) -> int: ...

    @property
    def beta_clip(self) -> float: ...

    @property
    def propensity_reg(self) -> float: ...

    @property
    def propensity_max_iter(self) -> int: ...

    @property
    def propensity_train_samples(self) -> int | None: ...

    @property
    def propensity_use_observations(self) -> bool: ...

    @property
    def proximal_coef(self) -> float | None: ...

    @property
    def normalize_beta(self) -> bool: ...

    def _check_trained(self) -> None: ...

    def _copy_for_adaptation(self: SelfAdaptableModel) -> SelfAdaptableModel: ...

    def _gradient_step(
        self, data: ContextReplayBufferSamples, weights: th.Tensor | None = None, proximal: float = 0.0
    ) -> tuple[float, float | None]: ...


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

    def __init__(self, model: ContextModel) -> None:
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
            batch = np.asarray(observation).reshape(-1, *(self.model.observation_space.shape or ()))
            state = self.initial_state(batch)
        actions, _ = self.model.predict(observation, state=state, deterministic=deterministic)
        return actions, state


class _HistoryActor:
    """The collector's actor: per sub-env history windows, each task acting with its own model."""

    def __init__(self, models: Sequence[ContextModel], assignment: np.ndarray, deterministic: bool) -> None:
        self.meta = models[0]
        self.groups: dict[int, tuple[ContextModel, np.ndarray]] = {}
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
        scaled = np.zeros((self.n_envs, *(policy.action_space.shape or ())), dtype=np.float32)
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

    def __init__(self, models: Sequence[ContextModel]) -> None:
        self.models = list(models)

    @property
    def n_tasks(self) -> int:
        return len(self.models)

    def actor(self, assignment: np.ndarray, deterministic: bool) -> _HistoryActor:
        return _HistoryActor(self.models, assignment, deterministic)

    def predictor(self, index: int) -> ContextPolicy:
        return ContextPolicy(self.models[index])


class MQLAdaptation:
    """MQL's adaptation of ``model`` to a new task (Fakoor et al. 2020, Sec. 4.2); ``model`` is not changed.

    :param model: the meta-trained :class:`~sb3_meta.mql.mql.MQL` model (its settings: ``adaptation_*``,
        ``propensity_*``, ``beta_clip``, ``proximal_coef``, ``normalize_beta``)
    """

    def __init__(self, model: AdaptableModel) -> None:
        self.model = model

    def propensity_features(self, data: ContextReplayBufferSamples) -> np.ndarray:
        """Classifier features of transitions: the meta-trained actor's context ``z`` (and the observation)."""
        model, parts = self.model, []
        with th.no_grad():
            if model.actor.context_encoder is not None:
                parts.append(model.actor.context_encoder(data.histories))
            if model.propensity_use_observations or model.actor.context_encoder is None:
                parts.append(data.observations)
        return th.cat(parts, dim=1).cpu().numpy()

    def fit_propensity(self, new_data: ContextReplayBufferSamples) -> tuple[LogisticRegression, np.ndarray, int]:
        """Fit the classifier on ``new_data`` against recent meta-train transitions.

        :return: the classifier, β of the meta-train sample it saw, and that sample's size
        """
        model = self.model
        n_new = len(new_data.rewards)
        n_train = model.propensity_train_samples or n_new
        train_data = model.replay_buffer.samples_at(*model.replay_buffer.sample_recent_indices(n_train))
        new_features, train_features = self.propensity_features(new_data), self.propensity_features(train_data)
        features = np.concatenate([new_features, train_features])
        labels = np.concatenate([np.ones(n_new), np.zeros(n_train)])
        classifier = fit_logistic_regression(features, labels, model.propensity_reg, model.propensity_max_iter)
        beta = propensity_weights(classifier, train_features, n_new, n_train, model.beta_clip)
        return classifier, beta, n_train

    def adapted_model(self, episodes: Sequence[Episode]) -> AdaptableModel:
        """The model adapted to one new task's ``episodes`` (the meta-trained one itself with ``adaptation=False``).

        1. fit the propensity classifier, β on meta-train transitions, ESS, λ (1 − ESS or ``proximal_coef``);
        2. ``adaptation_new_steps`` TD3 steps on the new transitions;
        3. ``adaptation_meta_steps`` TD3 steps on ``batch_size * adaptation_batch_multiplier`` meta-train
           transitions weighted by β, with ``λ‖θ − θ_meta‖²`` on actor and critic.
        """
        model = self.model
        if not model.adaptation:
            return model
        model._check_trained()
        new_buffer = self.episode_buffer(episodes)
        n_new = new_buffer.size()
        new_data = new_buffer.samples_at(np.arange(n_new), np.zeros(n_new, dtype=np.int64))
        classifier, beta, n_train = self.fit_propensity(new_data)
        ess = effective_sample_size(beta)
        lam = proximal_coefficient(ess) if model.proximal_coef is None else float(model.proximal_coef)
        adapted = model._copy_for_adaptation()
        adapted.replay_buffer = new_buffer
        adapted.policy.set_training_mode(True)
        for _ in range(model.adaptation_new_steps):
            adapted._gradient_step(new_buffer.sample(model.batch_size))  # type: ignore[arg-type]
        meta_batch = model.batch_size * model.adaptation_batch_multiplier
        weights_mean = []
        for _ in range(model.adaptation_meta_steps):
            data = model.replay_buffer.sample(meta_batch, env=model._vec_normalize_env)
            batch_beta = propensity_weights(classifier, self.propensity_features(data), n_new, n_train, model.beta_clip)  # type: ignore[arg-type]
            if model.normalize_beta:
                batch_beta = batch_beta / max(batch_beta.mean(), 1e-8)
            weights_mean.append(float(batch_beta.mean()))
            weights = th.as_tensor(batch_beta, dtype=th.float32, device=model.device).reshape(-1, 1)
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
        if getattr(model, "_logger", None) is not None:  # a loaded model has no logger before learn()
            for key, value in adapted.adaptation_info.items():
                model.logger.record(f"adapt/{key}", value)
        return adapted

    def episode_buffer(self, episodes: Sequence[Episode]) -> ContextReplayBuffer:
        """The new task's transitions in a replay buffer of their own (actions scaled to [-1, 1])."""
        model = self.model
        size = sum(len(episode) for episode in episodes)
        if size == 0:
            raise ValueError("Cannot adapt on no transitions: collect at least one step of the new task.")
        buffer = ContextReplayBuffer(
            size,
            model.observation_space,
            model.action_space,
            device=model.device,
            history_length=model.replay_buffer.history_length,
        )
        buffer.current_task_ids[:] = NEW_TASK_ID
        for episode in episodes:
            if episode.next_observations is None:
                raise ValueError(
                    "MQL adapts on transitions: the episodes need next_observations (the collector records them)."
                )
            scaled = model.policy.scale_action(np.asarray(episode.actions, dtype=np.float32))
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
