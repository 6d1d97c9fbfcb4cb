"""Score any sb3_meta meta-learner (MetaTRPO, MetaPPO, MQL...) with MetaWorld's own meta-learning evaluation.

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

:class:`MetaWorldAgentAdapter` implements that protocol for any
:class:`~sb3_meta.common.meta_learner.MetaLearner`: each sub-env is one task, ``adapt()`` hands the
episodes MetaWorld collected to ``model.adapt_to_episodes``, exactly as sb3_meta's own meta-test does
with episodes it collected itself. The meta-parameters are never modified.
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

from sb3_meta.common.checks import check_count
from sb3_meta.common.collection import ContextActor, Episode
from sb3_meta.common.meta_learner import MetaLearner, TaskPolicies
from sb3_meta.envs.metaworld_tasks import import_metaworld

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
    return import_metaworld("metaworld.evaluation", needed_by="MetaWorld's meta-learning evaluation")


class MetaWorldAgentAdapter:
    """Any sb3_meta :class:`~sb3_meta.common.meta_learner.MetaLearner` (MetaTRPO, MetaPPO, MQL...) as MetaWorld's
    ``MetaLearningAgent`` (``init``, ``adapt_action``, ``step``, ``adapt``, ``eval_action``, ``reset``).

    Sub-env ``i`` of MetaWorld's vector env is task ``i``: its complete episodes since the last ``init()`` are
    its support set, and it acts with its own adapted policy. Each ``adapt()`` call hands the learner every
    round collected since ``init()`` (``model.adapt_to_episodes``), exactly as the learner's own meta-test
    (:func:`~sb3_meta.common.meta_learner.run_meta_test`) would on episodes it collected itself: a MAML-style
    model takes one inner step per round (step ``k`` with the model's test-time step size of step ``k``,
    ``inner_lr``), MQL adapts on all of them. The meta-parameters are never modified.

    MetaWorld's :class:`~metaworld.evaluation.Timestep` carries no ``info`` and no next observation. Success
    only enters the logs, so the episodes have ``success=False``. A learner with a context (MQL) needs the
    rewards at every step, evaluation included, and the next observations: :func:`metaworld_evaluate` wraps
    MetaWorld's vector env so that each step reaches :meth:`observe_step`; driving the adapter by hand, call
    it after every ``eval_envs.step``.

    Episodes still running when ``adapt()`` is called are dropped; when the sub-envs ended different
    numbers of episodes, the first ``min`` of each are used.

    :param model: the meta-trained learner (never modified)
    :param deterministic: act with the adapted policies' mode in ``eval_action`` (default: the learner's
        ``collect_deterministic``); ``adapt_action`` collects as the learner's own meta-test does
    :param inner_lr: step sizes, one per inner step, the last one repeating (MAML-style learners)
    """

    def __init__(
        self, model: MetaLearner, deterministic: bool | None = None, inner_lr: float | Sequence[float] | None = None
    ) -> None:
        if not isinstance(model, MetaLearner):
            raise TypeError(
                "MetaWorldAgentAdapter needs an sb3_meta meta-learner (MetaTRPO, MetaPPO, MQL...), "
                f"got {type(model).__name__}."
            )
        model.check_meta_test(None, inner_lr)
        self.model = model
        self.deterministic = model.collect_deterministic if deterministic is None else deterministic
        self.inner_lr = inner_lr
        #: mean undiscounted return of the episodes handed to each ``adapt()`` call, one list per ``init()``
        #: (entry ``k``: collected with the policies after ``k`` adaptation steps; ``k = 0`` is the meta-policy)
        self.adaptation_returns: list[list[float]] = []
        self._n_envs: int | None = None
        self._policies: TaskPolicies | None = None
        self._rounds: list[list[list[Episode]]] = []
        self._actor: Any = None
        self._actor_mode: bool | None = None
        self._next_obs: np.ndarray | None = None
        self._episodes: list[list[Episode]] = []
        self._running: list[list[tuple[np.ndarray, np.ndarray, float, np.ndarray | None]]] = []

    # ---- state
    @property
    def n_steps(self) -> int:
        """Adaptation steps taken since the last ``init()``."""
        return len(self._rounds)

    @property
    def policies(self) -> TaskPolicies | None:
        """The policies every sub-env acts with (``None`` before the first action)."""
        return self._policies

    def adapted_policy(self, index: int) -> Any:
        """The policy sub-env ``index`` acts with, with SB3's ``predict``.

        :param index: the sub-env (task) index in MetaWorld's vector env
        """
        if self._policies is None:
            return self.model.meta_policies(1).predictor(0)
        if not 0 <= index < self._policies.n_tasks:
            raise IndexError(f"index {index} is out of range for {self._n_envs} sub-envs.")
        return self._policies.predictor(index)

    def _start_collection(self) -> None:
        self._episodes = [[] for _ in range(self._n_envs or 0)]
        self._running = [[] for _ in range(self._n_envs or 0)]

    def _check_obs(self, observations: np.ndarray) -> np.ndarray:
        observations = np.asarray(observations, dtype=np.float32)
        shape = tuple(self.model.observation_space.shape or ())
        if observations.ndim != len(shape) + 1 or observations.shape[1:] != shape:
            raise ValueError(
                f"Expected a batch of observations of shape (n_envs, {', '.join(map(str, shape))}) "
                f"(the model's observation space), got {observations.shape}."
            )
        n_envs = observations.shape[0]
        if self._n_envs is None:
            self._n_envs = n_envs
            self._start_collection()
        elif n_envs != self._n_envs:
            raise ValueError(
                f"Got observations of {n_envs} sub-envs, but this agent has been acting on {self._n_envs}: "
                "use one adapter per vector env."
            )
        if self._policies is None:
            self._policies = self.model.meta_policies(n_envs)
        return observations

    def _act(self, observations: np.ndarray, deterministic: bool) -> tuple[np.ndarray, np.ndarray]:
        """Stored actions (as the learner keeps them) and env actions (clipped to the action space)."""
        observations = self._check_obs(observations)
        if self._actor is None or self._actor_mode != deterministic:
            assert self._policies is not None
            self._actor = self._policies.actor(np.arange(observations.shape[0]), deterministic)
            self._actor_mode = deterministic
        actions = np.asarray(self._actor(observations))
        space = self.model.action_space
        env_actions = np.clip(actions, space.low, space.high) if isinstance(space, spaces.Box) else actions
        return actions, env_actions

    # ---- MetaWorld's protocol
    def init(self) -> None:
        """Start a new evaluation round: forget the adaptation, act with the meta-policy again."""
        self._policies = None if self._n_envs is None else self.model.meta_policies(self._n_envs)
        self._rounds, self._actor = [], None
        self._start_collection()
        self.adaptation_returns.append([])

    def reset(self, env_mask: np.ndarray) -> None:
        """Called by MetaWorld when episodes end; a context actor resets its state in :meth:`observe_step`.

        :param env_mask: the sub-envs whose episode ended
        """

    def observe_step(self, actions: np.ndarray, rewards: np.ndarray, observations: np.ndarray, dones: np.ndarray,
                     next_observations: np.ndarray | None = None) -> None:  # fmt: skip
        """Tell the agent what one vector step returned (context learners need the rewards at every step).

        :param actions: the actions sent to the env
        :param rewards: the rewards
        :param observations: the observations the step returned (the first of the next episode where one ended)
        :param dones: terminated or truncated
        :param next_observations: the true next observations (the final ones where an episode ended)
        """
        self._next_obs = np.asarray(observations if next_observations is None else next_observations, dtype=np.float32)
        if isinstance(self._actor, ContextActor):
            self._actor.observe(np.asarray(actions), np.asarray(rewards, dtype=np.float32).reshape(-1),
                                np.asarray(observations, dtype=np.float32), np.asarray(dones).reshape(-1))  # fmt: skip

    def adapt_action(self, observations: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The actions of the current (adapted) policies, to collect adaptation episodes.

        :param observations: a batch of observations, one per sub-env
        :return: the actions (clipped to the action space) and ``{"raw_actions"}``, which MetaWorld hands back in
            ``Timestep.aux_policy_outputs`` (the inner loss uses the unclipped actions, as the collector stores them)
        """
        raw, env_actions = self._act(observations, self.model.collect_deterministic)
        self._next_obs = None
        return env_actions, {"raw_actions": raw}

    def step(self, timestep: Any) -> None:
        """Record one vector step of adaptation data (a ``metaworld.evaluation.Timestep``).

        :param timestep: ``observation`` (before the step), ``action``, ``reward``, ``terminated``, ``truncated``,
            ``aux_policy_outputs``
        """
        observations = self._check_obs(timestep.observation)
        aux = timestep.aux_policy_outputs or {}
        actions = np.asarray(aux.get("raw_actions", timestep.action))
        rewards = np.asarray(timestep.reward, dtype=np.float32).reshape(-1)
        terminated = np.asarray(timestep.terminated).reshape(-1)
        truncated = np.asarray(timestep.truncated).reshape(-1)
        next_obs = self._next_obs
        for i in range(observations.shape[0]):
            self._running[i].append(
                (observations[i], actions[i], float(rewards[i]), None if next_obs is None else next_obs[i])
            )
            if terminated[i] or truncated[i]:
                steps = self._running[i]
                has_next = all(s[3] is not None for s in steps)
                self._episodes[i].append(
                    Episode(
                        np.stack([s[0] for s in steps]),
                        np.stack([s[1] for s in steps]),
                        np.array([s[2] for s in steps], dtype=np.float32),
                        False,
                        next_observations=np.stack([s[3] for s in steps]) if has_next else None,  # type: ignore[misc]
                        terminated=bool(terminated[i]),
                        truncated=bool(truncated[i] and not terminated[i]),
                    )
                )
                self._running[i] = []

    def adapt(self) -> None:
        """One adaptation step of every sub-env's policy on its episodes since ``init()``."""
        n_episodes = min((len(episodes) for episodes in self._episodes), default=0)
        if n_episodes == 0:
            raise RuntimeError(
                "adapt() was called before every sub-env ended an episode: MetaWorld's evaluation collects "
                "adaptation_episodes >= 1 complete episodes per sub-env before each adapt()."
            )
        collected = [episodes[:n_episodes] for episodes in self._episodes]
        if not self.adaptation_returns:
            self.adaptation_returns.append([])
        self.adaptation_returns[-1].append(float(np.mean([[e.rewards.sum() for e in task] for task in collected])))
        self._rounds.append(collected)
        self._policies = self.model.adapt_to_episodes(self._rounds, inner_lr=self.inner_lr)
        self._actor = None
        self._start_collection()

    def eval_action(self, observations: np.ndarray) -> np.ndarray:
        """The actions of the adapted policies (the meta-policy before any ``adapt()``), clipped to the action space.

        :param observations: a batch of observations, one per sub-env
        """
        return self._act(observations, self.deterministic)[1]


class _StepRelay:
    """Wraps MetaWorld's gymnasium vector env so that every step also reaches ``agent.observe_step``."""

    def __init__(self, envs: Any, agent: MetaWorldAgentAdapter) -> None:
        self.envs, self.agent = envs, agent

    def step(self, actions: np.ndarray) -> Any:
        obs, rewards, terminations, truncations, infos = self.envs.step(actions)
        dones = np.logical_or(terminations, truncations)
        next_obs = np.array(obs, dtype=np.float32)
        final = infos.get("final_obs") if isinstance(infos, dict) else None
        if final is not None and dones.any():
            for i in np.flatnonzero(dones):
                if final[i] is not None:
                    next_obs[i] = final[i]
        self.agent.observe_step(actions, rewards, obs, dones, next_obs)
        return obs, rewards, terminations, truncations, infos

    def __getattr__(self, name: str) -> Any:
        return getattr(self.envs, name)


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


def _check_positive(**values: int) -> None:  # one check_count per keyword, for the many counts of the functions below
    for name, value in values.items():
        check_count(name, value)


def _check_spaces(model: MetaLearner, envs: Any) -> None:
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
    model: MetaLearner,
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
    deterministic: bool | None = None,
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
    :param adaptation_steps: adaptation steps before evaluation (default ``model.inner_steps``, 1 for MQL)
    :param adaptation_episodes: episodes per sub-env before each inner step (default ``model.episodes_per_task``)
    :param evaluation_episodes: evaluation episodes per task class and round
    :param meta_batch_size: sub-envs of MetaWorld's test env (a multiple of the number of test classes)
    :param total_tasks_per_cls: test goals used per class (``None``: all 50; must be a multiple of
        ``meta_batch_size / n_classes``)
    :param max_episode_steps: episode length (``None``: MetaWorld's 500)
    :param seed: seeds MetaWorld's goals (``metaworld.ML1(task_name, seed=seed)``...) and envs; sb3_meta's env of the
        same goals is ``sb3_meta.ML1Env(task_name, seed=seed)``
    :param deterministic: evaluate with the adapted policies' mode (default: the learner's ``collect_deterministic``:
        MAML samples, MQL acts with its deterministic actor)
    :param envs: a MetaWorld test vector env made beforehand (then the env arguments above are unused and it is
        not closed)
    :param vector_strategy: ``"sync"`` or ``"async"`` sub-envs
    :param env_kwargs: more arguments of MetaWorld's env factory
    :param inner_lr: test-time step sizes, one per inner step (default: the model's ``test_inner_lr``)
    :return: MetaWorld's numbers as a :class:`MetaWorldEvaluation`
    """
    metaworld = _import_metaworld()
    adaptation_steps = getattr(model, "inner_steps", 1) if adaptation_steps is None else adaptation_steps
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
            _StepRelay(envs, agent),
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
