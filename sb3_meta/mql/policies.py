"""TD3 actor and critics conditioned on a GRU context of the recent ``(action, reward, observation)`` history."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.td3.policies import Actor, TD3Policy
from torch import nn

from sb3_meta.common.checks import check_finite_observation
from sb3_meta.mql.buffers import history_dim
from sb3_meta.mql.native_gru import gru_final_hidden, resolve_gru_backend

__all__ = ["ContextActor", "ContextCritic", "ContextEncoder", "MQLPolicy", "MlpPolicy", "fused_contexts"]


class ContextEncoder(nn.Module):
    """A GRU over a history window ``(B, H, F)``; the context ``z`` is its final hidden state ``(B, hidden_size)``.

    Zero padding before an episode's start is run through the GRU like any other input.

    :param input_dim: size ``F`` of one history element
    :param hidden_size: size of ``z``
    :param gru_backend: ``"torch"`` runs ``nn.GRU``; ``"native"`` runs the recurrence in the compiled CPU kernel
        (:func:`~sb3_meta.mql.native_gru.gru_final_hidden`, equal to ``nn.GRU`` to float32 rounding)
    """

    def __init__(self, input_dim: int, hidden_size: int, gru_backend: str = "torch") -> None:
        super().__init__()
        self.gru_backend = resolve_gru_backend(gru_backend)
        self.gru = nn.GRU(input_dim, hidden_size, batch_first=True)

    def forward(self, history: th.Tensor) -> th.Tensor:
        gru = self.gru
        weights: list[th.Tensor] = [gru.weight_ih_l0, gru.weight_hh_l0, gru.bias_ih_l0, gru.bias_hh_l0]  # type: ignore[list-item]
        weight_ih, weight_hh, bias_ih, bias_hh = weights
        return gru_final_hidden(history, weight_ih, weight_hh, bias_ih, bias_hh, fallback=gru, backend=self.gru_backend)


def fused_contexts(encoders: Sequence[ContextEncoder], history: th.Tensor) -> list[th.Tensor]:
    """The contexts of several encoders on the same history, computed by one GRU call (MQL's two targets).

    The GRUs are stacked into one whose recurrent weights are block-diagonal, so each block sees only its
    own hidden units: the outputs equal separate calls, while the per-call overhead is paid once.
    Gradients flow to every encoder. The compiled kernel runs if every encoder's ``gru_backend`` is ``"native"``.

    :param encoders: context encoders with inputs of the same size
    :param history: ``(B, H, F)``
    """
    grus = [encoder.gru for encoder in encoders]
    sizes = [gru.hidden_size for gru in grus]
    params: list[list[th.Tensor]] = [
        [gru.weight_ih_l0, gru.weight_hh_l0, gru.bias_ih_l0, gru.bias_hh_l0]  # type: ignore[list-item]
        for gru in grus
    ]

    def gate_rows(index: int, gate: int) -> list[th.Tensor]:  # rows of gate (r, z, n) of every encoder
        return [p[index][gate * size : (gate + 1) * size] for p, size in zip(params, sizes)]

    weight_ih = th.cat([row for gate in range(3) for row in gate_rows(0, gate)])
    weight_hh = th.cat([th.block_diag(*gate_rows(1, gate)) for gate in range(3)])
    bias_ih = th.cat([row for gate in range(3) for row in gate_rows(2, gate)])
    bias_hh = th.cat([row for gate in range(3) for row in gate_rows(3, gate)])
    backend = "native" if all(encoder.gru_backend == "native" for encoder in encoders) else "torch"
    hidden = gru_final_hidden(history, weight_ih, weight_hh, bias_ih, bias_hh, backend=backend)
    return list(th.split(hidden, sizes, dim=1))


class ContextActor(Actor):
    """TD3's actor on ``[features(s), z]`` with its own :class:`ContextEncoder` (``context_size=0``: plain TD3 actor).

    :param history_dim: size of one history element
    :param context_size: size of ``z`` (GRU hidden units)
    :param gru_backend: the context encoder's (see :class:`ContextEncoder`)
    """

    context_encoder: ContextEncoder | None

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: nn.Module,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        history_dim: int = 0,
        context_size: int = 0,
        gru_backend: str = "torch",
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            net_arch,
            features_extractor,
            features_dim + context_size,
            activation_fn,
            normalize_images,
        )
        self.features_dim = features_dim
        self.history_dim = history_dim
        self.context_size = context_size
        self.gru_backend = resolve_gru_backend(gru_backend)
        self.context_encoder = ContextEncoder(history_dim, context_size, self.gru_backend) if context_size > 0 else None

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(history_dim=self.history_dim, context_size=self.context_size, gru_backend=self.gru_backend)
        return data

    def forward(  # type: ignore[override]
        self, obs: th.Tensor, history: th.Tensor | None = None, context: th.Tensor | None = None
    ) -> th.Tensor:
        """``a = μ([features(s), z])`` with ``z`` from ``history`` (or given as ``context``)."""
        features = self.extract_features(obs, self.features_extractor)
        if self.context_encoder is not None:
            if context is None:
                if history is None:
                    raise ValueError("This actor is conditioned on a context: pass the history window (B, H, F).")
                context = self.context_encoder(history)
            features = th.cat([features, context], dim=1)
        return self.mu(features)


class ContextCritic(ContinuousCritic):
    """TD3's twin critics on ``[features(s), a, z]``; both share one :class:`ContextEncoder`.

    :param history_dim: size of one history element
    :param context_size: size of ``z`` (0: plain critics)
    :param gru_backend: the context encoder's (see :class:`ContextEncoder`)
    """

    context_encoder: ContextEncoder | None

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
        share_features_extractor: bool = False,
        history_dim: int = 0,
        context_size: int = 0,
        gru_backend: str = "torch",
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            net_arch,
            features_extractor,
            features_dim + context_size,
            activation_fn,
            normalize_images,
            n_critics,
            share_features_extractor,
        )
        self.context_encoder = ContextEncoder(history_dim, context_size, gru_backend) if context_size > 0 else None

    def _context(self, history: th.Tensor | None, context: th.Tensor | None) -> th.Tensor | None:
        if self.context_encoder is None or context is not None:
            return context
        if history is None:
            raise ValueError("This critic is conditioned on a context: pass the history window (B, H, F).")
        return self.context_encoder(history)

    def forward(  # type: ignore[override]
        self, obs: th.Tensor, actions: th.Tensor, history: th.Tensor | None = None, context: th.Tensor | None = None
    ) -> tuple[th.Tensor, ...]:
        """``(Q1, Q2)`` of ``[features(s), a, z]`` with ``z`` from ``history`` (or given as ``context``)."""
        features = self.extract_features(obs, self.features_extractor)
        context = self._context(history, context)
        inputs = th.cat([features, actions] if context is None else [features, actions, context], dim=1)
        return tuple(q_net(inputs) for q_net in self.q_networks)

    def q1_forward(  # type: ignore[override]
        self, obs: th.Tensor, actions: th.Tensor, history: th.Tensor | None = None, context: th.Tensor | None = None
    ) -> th.Tensor:
        """Q1 for the actor loss: the critic's features and context carry no gradient (as in SB3)."""
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
            context = self._context(history, context)
        parts = [features, actions] if context is None else [features, actions, context.detach()]
        return self.q_networks[0](th.cat(parts, dim=1))


class MQLPolicy(TD3Policy):
    """TD3's policy with context-conditioned actor and critics (MQL, Fakoor et al. 2020, Sec. 4.1).

    The actor and the critics each have their own GRU context encoder; targets are copies as in TD3.
    ``predict(obs, state=history)`` acts on a given history window ``(n, H, F)``; without ``state`` it
    uses the window of an episode's first step (zeros, then ``(0, 0, obs)``).

    :param history_length: window length ``H``
    :param context_size: GRU hidden units (size of ``z``); 0 builds plain TD3 networks
    :param gru_backend: how the context encoders run their GRU: ``"torch"`` (``nn.GRU``) or ``"native"`` (the
        compiled CPU kernel, see :class:`ContextEncoder`)
    :param share_features_extractor: must be ``False`` (each network has its own extractor and context)

    The other parameters are TD3Policy's.
    """

    actor: ContextActor  # type: ignore[assignment]
    actor_target: ContextActor  # type: ignore[assignment]
    critic: ContextCritic  # type: ignore[assignment]
    critic_target: ContextCritic  # type: ignore[assignment]

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        history_length: int = 20,
        context_size: int = 15,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        n_critics: int = 2,
        share_features_extractor: bool = False,
        gru_backend: str = "torch",
    ) -> None:
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape or ()) != 1:
            raise ValueError(f"MQL's policies take flat Box observations, got {observation_space}.")
        if share_features_extractor:
            raise ValueError("MQLPolicy does not share feature extractors between actor and critic: pass False.")
        if history_length < 1 or context_size < 0:
            raise ValueError(f"Need history_length >= 1 and context_size >= 0, got {history_length} and {context_size}.")
        self.history_length = int(history_length)
        self.context_size = int(context_size)
        self.gru_backend = resolve_gru_backend(gru_backend)
        self.history_dim = history_dim(observation_space, action_space)
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
            n_critics,
            share_features_extractor,
        )

    @property
    def uses_context(self) -> bool:
        return self.context_size > 0

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(history_length=self.history_length, context_size=self.context_size, gru_backend=self.gru_backend)
        return data

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> ContextActor:
        kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return ContextActor(
            **kwargs, history_dim=self.history_dim, context_size=self.context_size, gru_backend=self.gru_backend
        ).to(self.device)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> ContextCritic:
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return ContextCritic(
            **kwargs, history_dim=self.history_dim, context_size=self.context_size, gru_backend=self.gru_backend
        ).to(self.device)

    def initial_history(self, observations: np.ndarray) -> np.ndarray:
        """The window at an episode's first step for each row of ``observations (n, d)``: ``(n, H, F)``."""
        observations = np.asarray(observations, dtype=np.float32).reshape(len(observations), -1)
        history = np.zeros((len(observations), self.history_length, self.history_dim), dtype=np.float32)
        history[:, -1, self.history_dim - observations.shape[1] :] = observations
        return history

    def forward(  # type: ignore[override]
        self, observation: th.Tensor, deterministic: bool = False, history: th.Tensor | None = None
    ) -> th.Tensor:
        return self.actor(observation, history)

    def _predict(self, observation: Any, deterministic: bool = False) -> th.Tensor:
        history = None
        if self.uses_context:
            history = th.as_tensor(self.initial_history(observation.cpu().numpy()), device=self.device)
        return self.actor(observation, history)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Like SB3's ``predict``; ``state`` is the history window ``(n, H, F)`` (or ``(H, F)`` for one observation).

        The window is returned unchanged (it needs the reward to advance: see ``MQL.update_history``). A NaN or inf
        in ``observation`` or in the window is a ``ValueError``.
        """
        check_finite_observation(observation, "MQL's predict")
        if state is not None:
            check_finite_observation(state[0] if isinstance(state, tuple) else state, "MQL's predict (the history window)")
        if state is None or not self.uses_context:
            return super().predict(observation, None, episode_start, deterministic)
        history = np.asarray(state[0] if isinstance(state, tuple) else state, dtype=np.float32)
        self.set_training_mode(False)
        obs_tensor, vectorized = self.obs_to_tensor(observation)
        history_tensor = th.as_tensor(history.reshape(-1, self.history_length, self.history_dim), device=self.device)
        with th.no_grad():
            actions = self.actor(obs_tensor, history_tensor).cpu().numpy().reshape((-1, *self.action_space.shape))  # type: ignore[misc]
        actions = self.unscale_action(actions)
        if not vectorized:
            actions = actions.squeeze(axis=0)
        return actions, (history,)


MlpPolicy = MQLPolicy
