"""Tasks, task distributions and the ``MetaEnv`` protocol.

A *task* is a small, picklable, hashable value that fixes one MDP of a task family:
a goal position, a running direction, a target velocity, a set of dynamics multipliers
or a MetaWorld task. A *task distribution* knows the train and test tasks of a family
and samples them with a seeded random generator. A *meta-environment* is a single
gymnasium env of a family that can switch between its tasks with ``set_task``.

Everything an algorithm needs travels through the three methods of :class:`MetaEnv`,
so that tasks can be routed through SB3's VecEnv API (``env_method``).
"""

from __future__ import annotations

import zlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from sb3_meta.common.checks import check_number, check_numbers

__all__ = [
    "SPLITS",
    "ContinuousTaskDistribution",
    "DirectionTask",
    "DynamicsTask",
    "FiniteTaskDistribution",
    "GoalTask",
    "MetaEnv",
    "MetaEnvMixin",
    "Split",
    "Task",
    "TaskDistribution",
    "VelocityTask",
    "check_split",
    "is_meta_env",
    "split_rng",
]

Split = Literal["train", "test"]
SPLITS: tuple[str, ...] = ("train", "test")


def check_split(split: str) -> str:
    """Return ``split`` if it is a known split, raise a ``ValueError`` naming the accepted ones otherwise."""
    if split not in SPLITS:
        raise ValueError(f"Unknown task split {split!r}: accepted splits are {', '.join(map(repr, SPLITS))}.")
    return split


def split_rng(seed: int | None, split: str) -> np.random.Generator:
    """A generator for ``split`` that depends only on ``seed`` and the split's name.

    Train and test tasks of a continuous family are drawn from independent streams, so
    that the same seed never hands out the same goals for both splits.
    """
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(split.encode())])


class Task:
    """Base class of all tasks: subclasses are frozen dataclasses (hashable, picklable, readable)."""

    #: The name of the task family this kind of task belongs to (for error messages).
    family: str = "task"


@dataclass(frozen=True)
class GoalTask(Task):
    """A goal position (2D navigation, AntGoal, reaching families): one or more finite coordinates."""

    goal: tuple[float, ...]

    def __post_init__(self) -> None:
        goal = check_numbers("GoalTask.goal", self.goal)
        if not goal:
            raise ValueError(f"GoalTask.goal must have at least one coordinate, got {self.goal!r}.")
        object.__setattr__(self, "goal", goal)

    def __repr__(self) -> str:
        return f"GoalTask(goal=({', '.join(f'{g:.3f}' for g in self.goal)}))"


@dataclass(frozen=True)
class DirectionTask(Task):
    """A running direction: ``+1`` forward, ``-1`` backward."""

    direction: int

    def __post_init__(self) -> None:
        if isinstance(self.direction, bool) or self.direction not in (-1, 1):
            raise ValueError(f"DirectionTask.direction must be +1 or -1, got {self.direction!r}.")
        object.__setattr__(self, "direction", int(self.direction))


@dataclass(frozen=True)
class VelocityTask(Task):
    """A target forward velocity (a finite number; negative runs backward)."""

    velocity: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "velocity", check_number("VelocityTask.velocity", self.velocity))

    def __repr__(self) -> str:
        return f"VelocityTask(velocity={self.velocity:.3f})"


@dataclass(frozen=True)
class DynamicsTask(Task):
    """Multipliers of a MuJoCo model's body masses, inertias, friction and joint damping.

    Each field holds one multiplier per element of the MuJoCo model array it scales
    (``body_mass``: per body; ``body_inertia``: per body and axis; ``geom_friction``: per geom
    and coefficient; ``dof_damping``: per dof), as in the rand-param envs of PEARL/MQL. Multipliers
    are finite and positive (the family draws ``base ** U[-limit, limit]``); an empty field keeps the
    model's values.
    """

    body_mass: tuple[float, ...]
    body_inertia: tuple[float, ...]
    geom_friction: tuple[float, ...]
    dof_damping: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("body_mass", "body_inertia", "geom_friction", "dof_damping"):
            object.__setattr__(self, name, check_numbers(f"DynamicsTask.{name}", getattr(self, name), positive=True))

    def __repr__(self) -> str:
        def summary(values: tuple[float, ...]) -> str:
            return f"[{min(values):.2f}..{max(values):.2f}]" if values else "[]"

        return (
            f"DynamicsTask(body_mass={summary(self.body_mass)}, body_inertia={summary(self.body_inertia)}, "
            f"geom_friction={summary(self.geom_friction)}, dof_damping={summary(self.dof_damping)})"
        )


class TaskDistribution(ABC):
    """The train and test tasks of one family."""

    #: Accepted task type(s), used to reject tasks of another family.
    task_type: type[Task] | tuple[type[Task], ...]

    @abstractmethod
    def sample(self, n: int, split: str = "train", seed: int | None = None, replace: bool | None = None) -> list[Any]:
        """Sample ``n`` tasks of ``split``; the same seed gives the same tasks."""

    def split_size(self, split: str) -> int | None:
        """The number of tasks of ``split`` if it is finite, else ``None``."""
        return None

    def check_task(self, task: Any) -> None:
        """Raise a ``TypeError`` if ``task`` does not belong to this family."""
        if not isinstance(task, self.task_type):
            expected = self.task_type if isinstance(self.task_type, tuple) else (self.task_type,)
            names = " or ".join(t.__name__ for t in expected)
            raise TypeError(f"{task!r} is not a task of this family: expected a {names}, got {type(task).__name__}.")

    @staticmethod
    def _check_n(n: int) -> int:
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
            raise ValueError(f"The number of tasks to sample must be a positive integer, got {n!r}.")
        return int(n)


class ContinuousTaskDistribution(TaskDistribution):
    """A family whose tasks are drawn from a continuous distribution.

    :param sampler: ``sampler(rng) -> Task`` draws one task
    :param task_type: the type of the tasks ``sampler`` returns
    """

    def __init__(self, sampler: Callable[[np.random.Generator], Task], task_type: type[Task]) -> None:
        self.sampler = sampler
        self.task_type = task_type

    def sample(self, n: int, split: str = "train", seed: int | None = None, replace: bool | None = None) -> list[Any]:
        n = self._check_n(n)
        rng = split_rng(seed, check_split(split))
        return [self.sampler(rng) for _ in range(n)]

    def to_finite(self, n_train: int, n_test: int, seed: int = 0) -> FiniteTaskDistribution:
        """A fixed task set drawn once from this distribution (as PEARL and MQL fix theirs)."""
        return FiniteTaskDistribution(
            self.sample(n_train, "train", seed=seed), self.sample(n_test, "test", seed=seed), self.task_type
        )


class FiniteTaskDistribution(TaskDistribution):
    """A family with a fixed list of train tasks and a fixed list of test tasks.

    Sampling is without replacement while ``n`` fits in the split. With ``replace=None``
    a larger ``n`` falls back to sampling with replacement; ``replace=False`` makes it an
    error and ``replace=True`` always samples with replacement.

    :param train_tasks: the train split
    :param test_tasks: the test split
    :param task_type: accepted task type(s)
    """

    def __init__(
        self, train_tasks: Sequence[Any], test_tasks: Sequence[Any], task_type: type[Task] | tuple[type[Task], ...]
    ) -> None:
        self.tasks = {"train": list(train_tasks), "test": list(test_tasks)}
        self.task_type = task_type

    def __len__(self) -> int:
        return sum(len(t) for t in self.tasks.values())

    def split_size(self, split: str) -> int | None:
        return len(self.tasks[check_split(split)])

    def split(self, split: str) -> list[Any]:
        """All tasks of ``split``."""
        tasks = self.tasks[check_split(split)]
        if not tasks:
            raise ValueError(f"The {split!r} split of this task family has no tasks.")
        return list(tasks)

    def sample(self, n: int, split: str = "train", seed: int | None = None, replace: bool | None = None) -> list[Any]:
        n = self._check_n(n)
        tasks = self.split(split)
        if replace is False and n > len(tasks):
            raise ValueError(
                f"Cannot sample {n} tasks without replacement from the {split!r} split, which has {len(tasks)}: "
                f"ask for at most {len(tasks)} or pass replace=True."
            )
        if replace is None:
            replace = n > len(tasks)
        rng = split_rng(seed, split)
        return [tasks[i] for i in rng.choice(len(tasks), size=n, replace=replace)]


@runtime_checkable
class MetaEnv(Protocol):
    """A single gymnasium env of a task family.

    ``sample_tasks(n, split, seed)`` draws tasks, ``set_task(task)`` switches the env to
    one of them (effective from the next ``reset()``), ``get_task()`` returns the current one.
    A freshly made env already has a train task, so ``reset()`` works at once.
    """

    def sample_tasks(self, n: int, split: str = "train", seed: int | None = None) -> list[Any]: ...

    def set_task(self, task: Any) -> None: ...

    def get_task(self) -> Any: ...


def is_meta_env(env: Any) -> bool:
    """Whether ``env`` (or an env it wraps) implements the :class:`MetaEnv` protocol."""
    return all(callable(getattr(env, name, None)) for name in ("sample_tasks", "set_task", "get_task"))


class MetaEnvMixin:
    """Implements :class:`MetaEnv` for an env that has a ``task_distribution`` and applies tasks in ``_apply_task``.

    A subclass sets ``self.task_distribution`` and calls ``self._init_task(seed)`` at the
    end of its ``__init__`` to install a default train task.
    """

    task_distribution: TaskDistribution
    _task: Any = None

    def _init_task(self, seed: int | None = 0) -> None:
        self.set_task(self.task_distribution.sample(1, "train", seed=seed)[0])

    def sample_tasks(self, n: int, split: str = "train", seed: int | None = None, replace: bool | None = None) -> list[Any]:
        """Sample ``n`` tasks of ``split`` (``"train"`` or ``"test"``); the same seed gives the same tasks."""
        return self.task_distribution.sample(n, split, seed=seed, replace=replace)

    def set_task(self, task: Any) -> None:
        """Switch to ``task``; it takes effect from the next ``reset()``."""
        self.task_distribution.check_task(task)
        self._apply_task(task)  # may reject the task: only then is it stored
        self._task = task

    def get_task(self) -> Any:
        """The current task."""
        return self._task

    def _apply_task(self, task: Any) -> None:  # pragma: no cover - overridden where a task needs more than storing
        pass
