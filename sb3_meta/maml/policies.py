"""MAML/ANIL policies: SB3's ``ActorCriticPolicy`` as the meta-policy, and the adapted policies of a meta-test.

Only ``MlpPolicy`` is offered: the inner loop evaluates the actor functionally, batched over tasks, which
SB3's CNN and multi-input extractors do not support; flat ``Box`` observations only.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy

from sb3_meta.common.checks import check_finite_observation
from sb3_meta.common.maml.functional import PolicyFunctional, stack_parameters

__all__ = ["AdaptedPolicy", "FunctionalModel", "MAMLTaskPolicies", "MlpPolicy", "PortableMAMLPolicies"]

MlpPolicy = ActorCriticPolicy
Params = dict[str, th.Tensor]


class FunctionalModel(Protocol):
    """What the policies here act with: a MetaTRPO / MetaPPO model, or its policy rebuilt in a ``RayVecEnv`` worker."""

    @property
    def policy(self) -> BasePolicy: ...

    @property
    def functional(self) -> PolicyFunctional: ...

    @property
    def device(self) -> th.device: ...

    @property
    def action_space(self) -> spaces.Space: ...


class AdaptedPolicy:
    """A policy adapted to one task: the meta-policy's modules evaluated with adapted parameters.

    It has SB3's ``predict`` (SB3's ``PolicyPredictor``) and leaves the meta-parameters untouched.

    :param model: the meta-trained model
    :param adapted: the adapted parameters (one task, no leading dimension)
    :param task: the task it was adapted to
    """

    def __init__(self, model: FunctionalModel, adapted: Params, task: Any = None) -> None:
        self.model = model
        self.adapted = {name: value.detach().unsqueeze(0) for name, value in adapted.items()}
        self.task = task

    @property
    def parameters(self) -> Params:
        """The adapted parameters (name -> tensor)."""
        return {name: value[0] for name, value in self.adapted.items()}

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Like SB3's ``predict``: an action (batch of actions) for ``observation`` (NaN or inf: ``ValueError``)."""
        check_finite_observation(observation, "AdaptedPolicy.predict")
        policy = self.model.policy
        obs_tensor, vectorized = policy.obs_to_tensor(observation)
        functional = self.model.functional
        _, shared = functional.split(functional.parameters())
        with th.no_grad():
            assert isinstance(obs_tensor, th.Tensor), "MAML/ANIL policies take Box observations"
            dist = functional.distribution_params(self.adapted, shared, obs_tensor.float().unsqueeze(0))
            actions = functional.sample(dist, deterministic)[0].cpu().numpy()
        space = self.model.action_space
        if isinstance(space, spaces.Box):
            actions = np.clip(actions, space.low, space.high)
        if not vectorized:
            actions = actions[0]
        return actions, None


class MAMLTaskPolicies:
    """The policies of ``n_tasks`` tasks for the collector: θ for every task, or stacked adapted parameters.

    Implements :class:`~sb3_meta.common.meta_learner.TaskPolicies`. The actor evaluates all sub-envs in one
    batched forward: ``(1, n_envs, d)`` with θ, ``(n_envs, 1, d)`` with each sub-env's task parameters.

    :param model: the meta-trained model
    :param adapted: stacked adapted parameters (leading dimension ``n_tasks``), ``None`` for θ itself
    :param n_tasks: the number of tasks (only needed with ``adapted=None``)
    """

    def __init__(self, model: FunctionalModel, adapted: Params | None, n_tasks: int | None = None) -> None:
        self.model = model
        self.adapted = None if adapted is None else {k: v.detach() for k, v in adapted.items()}
        if self.adapted is not None:
            n_tasks = next(iter(self.adapted.values())).shape[0]
        if n_tasks is None:
            raise ValueError("MAMLTaskPolicies needs n_tasks when adapted is None.")
        self._n_tasks = n_tasks

    @property
    def n_tasks(self) -> int:
        return self._n_tasks

    def actor(self, assignment: np.ndarray, deterministic: bool) -> Any:
        model = self.model
        functional = model.functional
        theta, shared = functional.split(functional.parameters())
        shared = {name: value.detach() for name, value in shared.items()}
        if self.adapted is None:
            env_params, same_params = stack_parameters({k: v.detach() for k, v in theta.items()}, 1), True
        else:
            env_params, same_params = {k: v[assignment] for k, v in self.adapted.items()}, False
        n_envs, action_shape = len(assignment), model.action_space.shape or ()

        def act(obs: np.ndarray) -> np.ndarray:
            obs_tensor = th.as_tensor(obs, device=model.device).float()
            obs_tensor = obs_tensor.unsqueeze(0) if same_params else obs_tensor.unsqueeze(1)
            with th.no_grad():
                dist = functional.distribution_params(env_params, shared, obs_tensor)
                actions = functional.sample(dist, deterministic)
            return actions.reshape(n_envs, *action_shape).cpu().numpy()

        return act

    def portable(self) -> PortableMAMLPolicies:
        """A picklable copy (the policy's constructor arguments and weights, the adapted parameters, on the CPU)."""
        return PortableMAMLPolicies(self)

    def predictor(self, index: int) -> AdaptedPolicy:
        if not 0 <= index < self._n_tasks:
            raise IndexError(f"task index {index} is out of range for {self._n_tasks} tasks.")
        functional = self.model.functional
        if self.adapted is None:
            theta, _ = functional.split(functional.parameters())
            return AdaptedPolicy(self.model, {k: v.detach() for k, v in theta.items()})
        return AdaptedPolicy(self.model, {name: value[index] for name, value in self.adapted.items()})


class _Rebuilt:
    """What ``MAMLTaskPolicies.actor`` needs of a model, rebuilt in another process."""

    def __init__(self, policy: ActorCriticPolicy, adapted_names: list[str]) -> None:
        self.policy = policy
        self.functional = PolicyFunctional(policy, adapted_names)
        self.device = th.device("cpu")
        self.action_space = policy.action_space


#: per process: (policy class, constructor arguments) -> the rebuilt policy, whose weights each round overwrites
_REBUILT: dict[tuple[type, str], _Rebuilt] = {}


class PortableMAMLPolicies:
    """:class:`MAMLTaskPolicies` that travel to a ``RayVecEnv`` worker: sent once per round, rebuilt there once.

    :param policies: the policies to copy
    """

    def __init__(self, policies: MAMLTaskPolicies) -> None:
        model = policies.model
        self.policy_class = type(model.policy)
        self.policy_kwargs = model.policy._get_constructor_parameters()
        self.state = {name: value.detach().cpu() for name, value in model.policy.state_dict().items()}
        self.adapted_names = list(model.functional.adapted_names)
        self.adapted = None if policies.adapted is None else {k: v.cpu() for k, v in policies.adapted.items()}
        self.n_tasks = policies.n_tasks

    def actor(self, assignment: np.ndarray, deterministic: bool) -> Any:
        th.set_num_threads(1)  # a worker's small forwards; its cores are the other workers'
        key = (
            self.policy_class,
            repr(sorted(self.policy_kwargs.items(), key=lambda item: item[0])) + repr(self.adapted_names),
        )
        if key not in _REBUILT:
            policy = self.policy_class(**self.policy_kwargs)
            assert isinstance(policy, ActorCriticPolicy)
            _REBUILT[key] = _Rebuilt(policy, self.adapted_names)
        rebuilt = _REBUILT[key]
        rebuilt.policy.load_state_dict(self.state)
        return MAMLTaskPolicies(rebuilt, self.adapted, self.n_tasks).actor(assignment, deterministic)
