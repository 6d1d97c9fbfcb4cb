"""Score a MetaTRPO / MetaPPO model with MetaWorld's own meta-learning evaluation.

MetaWorld 3 ships its meta-test protocol as ``metaworld.evaluation.metalearning_evaluation(agent, eval_envs, ...)``.
It drives a gymnasium vector env over the benchmark's *test* tasks (one task per sub-env) and an
agent with this protocol (``metaworld.evaluation.MetaLearningAgent``)::

    for each of num_evals rounds:
        eval_envs.call("sample_tasks")                      # every sub-env moves to its next test goal
        agent.init()                                        # back to the meta-policy
        repeat adaptation_steps times:
            eval_envs.reset()
            until every sub-env has ended adaptation_episodes episodes:
                actions, aux = agent.adapt_action(obs)
                ... = eval_envs.step(actions)
                agent.step(Timestep(obs, actions, rewards, terminated, truncated, aux))
            agent.adapt()                                   # one inner step on what was just collected
        evaluation(agent, eval_envs, evaluation_episodes)   # agent.eval_action(obs) / agent.reset(mask),
                                                            # episodes end at the first success

and reports the mean success rate, the mean return and the success rate of every task class.

:class:`MetaWorldAgentAdapter` implements that protocol for a
:class:`~sb3_meta.maml.base.MetaOnPolicyAlgorithm`: each sub-env is one task, ``adapt()`` packs the
episodes MetaWorld collected into an :class:`~sb3_meta.common.buffers.EpisodeBatch` and runs the
model's own inner loop (``model.adapt_parameters``) on it, exactly as ``model.sample_adaptation``
would on episodes it collected itself. The meta-parameters are never modified.
:func:`metaworld_evaluate` builds MetaWorld's test vector env (``gym.make_vec("Meta-World/ML1-test", ...)``),
runs the evaluation and returns its numbers as a :class:`MetaWorldEvaluation`.

MetaWorld is an optional dependency, imported by :func:`metaworld_evaluate` only:
``pip install sb3_meta[metaworld]``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_meta.common.buffers import Episode, EpisodeBatch
from sb3_meta.common.checks import check_count
from sb3_meta.common.maml.functional import stack_parameters
from sb3_meta.maml.base import AdaptedPolicy, MetaOnPolicyAlgorithm

__all__ = [
    "METAWORLD_ML_BENCHMARKS",
    "MetaWorldAgentAdapter",
    "MetaWorldEvaluation",
    "make_metaworld_test_envs",
    "metaworld_evaluate",
]

Params = dict[str, th.Tensor]

#: The benchmarks :func:`metaworld_evaluate` accepts (MetaWorld registers ``Meta-World/<name>-test`` for each).
METAWORLD_ML_BENCHMARKS: tuple[str, ...] = ("ML1", "ML10", "ML25", "ML45")


def _import_metaworld() -> ModuleType:
    try:
        import metaworld
        import metaworld.evaluation
    except ImportError as error:
        raise ImportError(
            "MetaWorld's meta-learning evaluation needs the `metaworld` package (and MuJoCo): install them with "
            "`pip install sb3_meta[metaworld]`."
        ) from error
    return metaworld


class MetaWorldAgentAdapter:
    """A MetaTRPO / MetaPPO model as MetaWorld's ``MetaLearningAgent`` (``init``, ``adapt_action``, ``step``,
    ``adapt``, ``eval_action``, ``reset``).

    Sub-env ``i`` of MetaWorld's vector env is task ``i``: its complete episodes since the last
    ``adapt()`` (or ``init()``) are its support set, and it acts with its own adapted parameters.
    ``adapt()`` takes one inner step per call; inner step ``k`` uses the model's test-time step size of
    step ``k`` (``inner_lr``, default the model's ``test_inner_lr``: α, then α/2), the model's advantage estimator
    (``gamma``, ``gae_lambda``, ``normalize_advantage``, linear baseline) and its inner loss.
    MetaWorld's :class:`~metaworld.evaluation.Timestep` carries no ``info``, so the episodes it
    hands over have ``success=False`` (success only enters the model's logs, never the inner loss).

    Episodes still running when ``adapt()`` is called are dropped; when the sub-envs ended
    different numbers of episodes, the first ``min`` of each are used (MetaWorld's episodes all
    have the same length during adaptation, so this only matters with early terminations).

    :param model: the meta-trained model (never modified)
    :param deterministic: act with the adapted policies' mode in ``eval_action`` (``adapt_action``
        always samples: the inner loop is on-policy)
    :param inner_lr: step sizes, one per inner step, the last one repeating (see
        :meth:`~sb3_meta.maml.base.MetaOnPolicyAlgorithm.step_size_schedule`)
    """

    def __init__(
        self, model: MetaOnPolicyAlgorithm, deterministic: bool = False, inner_lr: float | Sequence[float] | None = None
    ) -> None:
        if not isinstance(model, MetaOnPolicyAlgorithm):
            raise TypeError(
                f"MetaWorldAgentAdapter needs a MAML-style sb3_meta model (MetaTRPO, MetaPPO), got {type(model).__name__}."
            )
        self.model = model
        self.deterministic = deterministic
        self._step_sizes = model.step_size_schedule(inner_lr)
        #: mean undiscounted return of the episodes handed to each ``adapt()`` call, one list per ``init()``
        #: (entry ``k``: collected with the parameters after ``k`` inner steps; ``k = 0`` is the meta-policy)
        self.adaptation_returns: list[list[float]] = []
        self._n_envs: int | None = None
        self._params: Params = {}
        self._batches: list[EpisodeBatch] = []
        self._adapted: Params | None = None
        self._episodes: list[list[Episode]] = []
        self._running: list[list[tuple[np.ndarray, np.ndarray, float]]] = []
        self._forget()

    # ---- state
    @property
    def n_steps(self) -> int:
        """Inner steps taken since the last ``init()``."""
        return len(self._batches)

    @property
    def adapted_parameters(self) -> Params | None:
        """The stacked adapted parameters (leading dimension: the sub-envs), ``None`` before the first ``adapt()``."""
        return self._adapted

    def adapted_policy(self, index: int) -> AdaptedPolicy:
        """The policy sub-env ``index`` acts with, as an :class:`~sb3_meta.maml.base.AdaptedPolicy` (SB3 ``predict``).

        :param index: the sub-env (task) index in MetaWorld's vector env
        """
        if self._adapted is None:
            adapted, _ = self.model.functional.split(self._params)
            return AdaptedPolicy(self.model, adapted)
        if not 0 <= index < next(iter(self._adapted.values())).shape[0]:
            raise IndexError(f"index {index} is out of range for {self._n_envs} sub-envs.")
        return AdaptedPolicy(self.model, {name: value[index] for name, value in self._adapted.items()})

    def _start_collection(self, n_envs: int | None) -> None:
        self._episodes = [[] for _ in range(n_envs or 0)]
        self._running = [[] for _ in range(n_envs or 0)]

    def _check_obs(self, observations: np.ndarray) -> np.ndarray:
        observations = np.asarray(observations)
        shape = tuple(self.model.observation_space.shape or ())
        if observations.ndim != len(shape) + 1 or observations.shape[1:] != shape:
            raise ValueError(
                f"Expected a batch of observations of shape (n_envs, {', '.join(map(str, shape))}) "
                f"(the model's observation space), got {observations.shape}."
            )
        n_envs = observations.shape[0]
        if self._n_envs is None:
            self._n_envs = n_envs
            self._start_collection(n_envs)
        elif n_envs != self._n_envs:
            raise ValueError(
                f"Got observations of {n_envs} sub-envs, but this agent has been acting on {self._n_envs}: "
                "use one adapter per vector env."
            )
        return observations

    # ---- MetaWorld's protocol
    def _forget(self) -> None:
        self._params = {name: value.detach() for name, value in self.model.functional.parameters().items()}
        self._batches = []
        self._adapted = None
        self._start_collection(self._n_envs)

    def init(self) -> None:
        """Start a new evaluation round: forget the adaptation, act with the meta-policy again."""
        self._forget()
        self.adaptation_returns.append([])

    def reset(self, env_mask: np.ndarray) -> None:
        """Called by MetaWorld when episodes end; a feed-forward policy has no state to reset.

        :param env_mask: the sub-envs whose episode ended
        """

    def _act(self, observations: np.ndarray, deterministic: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw actions, env actions (clipped to the action space) and log-probabilities of the raw actions."""
        observations = self._check_obs(observations)
        model = self.model
        functional = model.functional
        adapted_theta, shared = functional.split(self._params)
        obs = th.as_tensor(observations, device=model.device).float()
        if self._adapted is None:
            params, obs = stack_parameters(adapted_theta, 1), obs.unsqueeze(0)  # (1, n_envs, d): θ for every sub-env
        else:
            params, obs = self._adapted, obs.unsqueeze(1)  # (n_envs, 1, d): sub-env i with its own parameters
        with th.no_grad():
            dist = functional.distribution_params(params, shared, obs)
            actions = functional.sample(dist, deterministic)
            log_probs = functional.log_prob(dist, actions)
        n_envs = observations.shape[0]
        raw = actions.reshape(n_envs, *(model.action_space.shape or ())).cpu().numpy()
        log_probs_np = log_probs.reshape(n_envs).cpu().numpy()
        env_actions = raw
        if isinstance(model.action_space, spaces.Box):
            env_actions = np.clip(raw, model.action_space.low, model.action_space.high)
        return raw, env_actions, log_probs_np

    def adapt_action(self, observations: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Sample the actions of the current (adapted) policies, to collect adaptation episodes.

        :param observations: a batch of observations, one per sub-env
        :return: the actions (clipped to the action space) and ``{"raw_actions", "log_probs"}``, which MetaWorld
            hands back in ``Timestep.aux_policy_outputs`` (the inner loss uses the unclipped actions, as
            ``model.collect_episodes`` does)
        """
        raw, env_actions, log_probs = self._act(observations, deterministic=False)
        return env_actions, {"raw_actions": raw, "log_probs": log_probs}

    def step(self, timestep: Any) -> None:
        """Record one vector step of adaptation data (a ``metaworld.evaluation.Timestep``).

        :param timestep: ``observation`` (before the step), ``action``, ``reward``, ``terminated``, ``truncated``,
            ``aux_policy_outputs``
        """
        observations = self._check_obs(timestep.observation)
        aux = timestep.aux_policy_outputs or {}
        actions = np.asarray(aux.get("raw_actions", timestep.action))
        rewards = np.asarray(timestep.reward, dtype=np.float32).reshape(-1)
        dones = np.logical_or(np.asarray(timestep.terminated), np.asarray(timestep.truncated)).reshape(-1)
        for i in range(observations.shape[0]):
            self._running[i].append((observations[i], actions[i], float(rewards[i])))
            if dones[i]:
                steps = self._running[i]
                self._episodes[i].append(
                    Episode(
                        np.stack([s[0] for s in steps]),
                        np.stack([s[1] for s in steps]),
                        np.array([s[2] for s in steps], dtype=np.float32),
                        False,
                    )
                )
                self._running[i] = []

    def adapt(self) -> None:
        """One inner step of every sub-env's policy on its episodes since the last ``adapt()`` / ``init()``."""
        n_episodes = min((len(episodes) for episodes in self._episodes), default=0)
        if n_episodes == 0:
            raise RuntimeError(
                "adapt() was called before every sub-env ended an episode: MetaWorld's evaluation collects "
                "adaptation_episodes >= 1 complete episodes per sub-env before each adapt()."
            )
        model = self.model
        batch = model.episode_batch([episodes[:n_episodes] for episodes in self._episodes])
        if not self.adaptation_returns:
            self.adaptation_returns.append([])
        self.adaptation_returns[-1].append(batch.task_returns().mean().item())
        self._batches.append(batch)
        chain, _ = model.adapt_parameters(self._params, self._batches, create_graph=False, step_sizes=self._step_sizes)
        self._adapted = {name: value.detach() for name, value in chain[-1].items()}
        self._start_collection(self._n_envs)

    def eval_action(self, observations: np.ndarray) -> np.ndarray:
        """The actions of the adapted policies (the meta-policy before any ``adapt()``), clipped to the action space.

        :param observations: a batch of observations, one per sub-env
        """
        return self._act(observations, self.deterministic)[1]


@dataclass(frozen=True)
class MetaWorldEvaluation:
    """The numbers of ``metaworld.evaluation.metalearning_evaluation``, and the settings that produced them.

    :param mean_success_rate: success rate after adaptation, averaged over tasks and rounds (MetaWorld's headline number)
    :param mean_return: mean undiscounted return of the evaluation episodes (which end at the first success)
    :param success_rate_per_task: success rate of every test task class (``{"reach-v3": ...}``), averaged over rounds
    :param adaptation_returns: not MetaWorld's: the mean return of the adaptation episodes collected before inner
        step ``k`` (``k = 0``: the meta-policy), averaged over rounds (they do not end at success)
    :param benchmark: the benchmark (``"ML1"``, ``"ML10"``...)
    :param task_name: the ML1 task class (``None`` for the others)
    :param num_evals: evaluation rounds (each samples the next test goal of every sub-env)
    :param adaptation_steps: inner steps before evaluation
    :param adaptation_episodes: episodes per sub-env before each inner step
    :param evaluation_episodes: evaluation episodes per task class
    """

    mean_success_rate: float
    mean_return: float
    success_rate_per_task: dict[str, float]
    adaptation_returns: list[float] = field(default_factory=list)
    benchmark: str = ""
    task_name: str | None = None
    num_evals: int = 0
    adaptation_steps: int = 0
    adaptation_episodes: int = 0
    evaluation_episodes: int = 0


def _check_positive(**values: int) -> None:
    for name, value in values.items():
        check_count(name, value)


def _check_spaces(model: MetaOnPolicyAlgorithm, envs: Any) -> None:
    obs_space, action_space = envs.single_observation_space, envs.single_action_space
    if obs_space.shape != model.observation_space.shape:
        raise ValueError(
            f"The model observes {model.observation_space.shape}, MetaWorld's env gives {obs_space.shape}: "
            "evaluate a model trained on the same kind of benchmark (ML benchmarks: 39-dim, goal hidden)."
        )
    if type(action_space) is not type(model.action_space) or action_space.shape != model.action_space.shape:
        raise ValueError(f"The model acts in {model.action_space}, MetaWorld's env expects {action_space}.")


def make_metaworld_test_envs(
    benchmark: str = "ML1",
    task_name: str | None = "reach-v3",
    meta_batch_size: int = 20,
    total_tasks_per_cls: int | None = 40,
    max_episode_steps: int | None = None,
    seed: int | None = None,
    vector_strategy: str = "sync",
    **kwargs: Any,
) -> Any:
    """MetaWorld's own test vector env, ``gym.make_vec(f"Meta-World/{benchmark}-test", ...)``.

    Each test task class gets ``meta_batch_size / n_classes`` sub-envs, which share its first
    ``total_tasks_per_cls`` goals out (so both must divide evenly); tasks are picked pseudo-randomly
    (each goal once before any is repeated) and episodes end at the first success, as MetaWorld sets it up.

    :param benchmark: one of :data:`METAWORLD_ML_BENCHMARKS`
    :param task_name: the ML1 task class (ignored by the other benchmarks)
    :param meta_batch_size: sub-envs (a multiple of the number of test classes: 1 for ML1, 5 for ML10/ML45)
    :param total_tasks_per_cls: test goals used per class (``None``: all 50)
    :param max_episode_steps: episode length (``None``: MetaWorld's 500)
    :param seed: seeds MetaWorld's goals and the envs
    :param vector_strategy: ``"sync"`` or ``"async"``
    :param kwargs: more arguments of MetaWorld's env factory (``reward_function_version``...)
    :return: a ``gymnasium.vector.SyncVectorEnv`` / ``AsyncVectorEnv`` (close it when done)
    """
    metaworld = _import_metaworld()
    import gymnasium as gym

    if benchmark not in METAWORLD_ML_BENCHMARKS:
        raise ValueError(
            f"Unknown benchmark {benchmark!r}: MetaWorld's meta-learning evaluation runs on "
            f"{', '.join(METAWORLD_ML_BENCHMARKS)} (MT benchmarks have no test tasks)."
        )
    _check_positive(meta_batch_size=meta_batch_size)
    if total_tasks_per_cls is not None:
        _check_positive(total_tasks_per_cls=total_tasks_per_cls)
    if max_episode_steps is not None:
        _check_positive(max_episode_steps=max_episode_steps)
        kwargs["max_episode_steps"] = max_episode_steps
    if benchmark == "ML1":
        if task_name not in metaworld.ALL_V3_ENVIRONMENTS:
            raise ValueError(
                f"Unknown MetaWorld task name {task_name!r}: accepted names are {', '.join(metaworld.ALL_V3_ENVIRONMENTS)}."
            )
        kwargs["env_name"] = task_name
        goals = total_tasks_per_cls or 50
        if goals % meta_batch_size:
            raise ValueError(
                f"MetaWorld shares each class's goals out evenly among its sub-envs: total_tasks_per_cls={goals} must "
                f"be a multiple of meta_batch_size={meta_batch_size}."
            )
    try:
        return gym.make_vec(
            f"Meta-World/{benchmark}-test",
            seed=seed,
            meta_batch_size=meta_batch_size,
            total_tasks_per_cls=total_tasks_per_cls,
            vector_strategy=vector_strategy,
            **kwargs,
        )
    except AssertionError as error:
        raise ValueError(
            f"MetaWorld could not split the {benchmark} test goals among the sub-envs ({error}): meta_batch_size="
            f"{meta_batch_size} must be a multiple of the number of test classes, and total_tasks_per_cls="
            f"{total_tasks_per_cls} (None: 50) a multiple of meta_batch_size / n_classes."
        ) from error


def metaworld_evaluate(
    model: MetaOnPolicyAlgorithm,
    benchmark: str = "ML1",
    task_name: str | None = "reach-v3",
    num_evals: int = 2,
    adaptation_steps: int | None = None,
    adaptation_episodes: int | None = None,
    evaluation_episodes: int = 3,
    meta_batch_size: int = 20,
    total_tasks_per_cls: int | None = 40,
    max_episode_steps: int | None = None,
    seed: int | None = None,
    deterministic: bool = False,
    envs: Any = None,
    vector_strategy: str = "sync",
    env_kwargs: Mapping[str, Any] | None = None,
    inner_lr: float | Sequence[float] | None = None,
) -> MetaWorldEvaluation:
    """Score ``model`` with ``metaworld.evaluation.metalearning_evaluation`` on a benchmark's test tasks.

    MetaWorld's defaults are ``meta_batch_size=20`` sub-envs over the first ``total_tasks_per_cls=40``
    goals, ``num_evals=10`` rounds, 1 adaptation step of 10 episodes and 3 evaluation episodes of
    500 steps. Here ``num_evals`` defaults to 2 (each of the 40 goals is adapted to and evaluated
    once) and the adaptation follows the model's training (``inner_steps`` steps of
    ``episodes_per_task`` episodes). The meta-parameters are not modified.

    :param model: a MetaTRPO / MetaPPO model trained on the same kind of observations (MetaWorld ML: 39-dim)
    :param benchmark: one of :data:`METAWORLD_ML_BENCHMARKS`
    :param task_name: the ML1 task class (ignored by the other benchmarks)
    :param num_evals: evaluation rounds; each moves every sub-env to its next test goal
    :param adaptation_steps: inner steps before evaluation (default ``model.inner_steps``)
    :param adaptation_episodes: episodes per sub-env before each inner step (default ``model.episodes_per_task``)
    :param evaluation_episodes: evaluation episodes per task class and round
    :param meta_batch_size: sub-envs of MetaWorld's test env (a multiple of the number of test classes)
    :param total_tasks_per_cls: test goals used per class (``None``: all 50; must be a multiple of
        ``meta_batch_size / n_classes``)
    :param max_episode_steps: episode length (``None``: MetaWorld's 500)
    :param seed: seeds MetaWorld's goals (``metaworld.ML1(task_name, seed=seed)``...) and envs; sb3_meta's env of the
        same goals is ``sb3_meta.ML1Env(task_name, seed=seed)``
    :param deterministic: evaluate with the adapted policies' mode instead of sampling
    :param envs: a MetaWorld test vector env made beforehand (then the env arguments above are unused and it is
        not closed)
    :param vector_strategy: ``"sync"`` or ``"async"`` sub-envs
    :param env_kwargs: more arguments of MetaWorld's env factory
    :param inner_lr: test-time step sizes, one per inner step (default: the model's ``test_inner_lr``)
    :return: MetaWorld's numbers as a :class:`MetaWorldEvaluation`
    """
    metaworld = _import_metaworld()
    adaptation_steps = model.inner_steps if adaptation_steps is None else adaptation_steps
    adaptation_episodes = model.episodes_per_task if adaptation_episodes is None else adaptation_episodes
    _check_positive(
        num_evals=num_evals,
        adaptation_steps=adaptation_steps,
        adaptation_episodes=adaptation_episodes,
        evaluation_episodes=evaluation_episodes,
    )
    own_envs = envs is None
    if own_envs:
        envs = make_metaworld_test_envs(
            benchmark,
            task_name,
            meta_batch_size,
            total_tasks_per_cls,
            max_episode_steps,
            seed,
            vector_strategy,
            **dict(env_kwargs or {}),
        )
    try:
        _check_spaces(model, envs)
        agent = MetaWorldAgentAdapter(model, deterministic=deterministic, inner_lr=inner_lr)
        mean_success, mean_return, per_task = metaworld.evaluation.metalearning_evaluation(
            agent,
            envs,
            num_evals=num_evals,
            adaptation_steps=adaptation_steps,
            adaptation_episodes=adaptation_episodes,
            evaluation_episodes=evaluation_episodes,
        )
    finally:
        if own_envs:
            envs.close()
    rounds = [returns for returns in agent.adaptation_returns if returns]
    return MetaWorldEvaluation(
        mean_success_rate=float(mean_success),
        mean_return=float(mean_return),
        success_rate_per_task={name: float(rate) for name, rate in sorted(per_task.items())},
        adaptation_returns=[float(x) for x in np.mean(rounds, axis=0)] if rounds else [],
        benchmark=benchmark,
        task_name=task_name if benchmark == "ML1" else None,
        num_evals=num_evals,
        adaptation_steps=adaptation_steps,
        adaptation_episodes=adaptation_episodes,
        evaluation_episodes=evaluation_episodes,
    )
