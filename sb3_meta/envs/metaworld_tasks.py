"""MetaWorld v3 tasks and benchmarks: the task-distribution half of :mod:`sb3_meta.envs.metaworld`.

A MetaWorld benchmark (``ML1``, ``ML10``, ``ML45``, ``MT1``, ``MT10``...) is a fixed list of train tasks
and a fixed list of test tasks, each a ``metaworld.Task``: an env class name and pickled parameters
(the object and goal positions, and whether the goal is observed). This module wraps them as
:class:`MetaWorldTask` values and :class:`MetaWorldTaskDistribution`, builds the benchmarks once per
process (:func:`get_benchmark`) and holds the one helper that imports MetaWorld with a clear error,
:func:`import_metaworld`. The env that runs the tasks is :class:`sb3_meta.envs.metaworld.MetaWorldEnv`.

MetaWorld is an optional dependency, imported when first needed: ``pip install sb3_meta[metaworld]``.
"""

from __future__ import annotations

import difflib
import functools
import importlib
import numbers
import pickle
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np

from sb3_meta.common.tasks import SPLITS, FiniteTaskDistribution, Task, check_split

__all__ = [
    "BENCHMARK_NAMES",
    "METAWORLD_INSTALL_HINT",
    "MetaWorldTask",
    "MetaWorldTaskDistribution",
    "get_benchmark",
    "import_metaworld",
    "metaworld_task_name",
    "metaworld_task_names",
    "sample_goals",
]

METAWORLD_INSTALL_HINT = "pip install sb3_meta[metaworld]"

#: Benchmarks :func:`get_benchmark` builds (the classes of ``metaworld`` 3.x).
BENCHMARK_NAMES: tuple[str, ...] = ("ML1", "ML10", "ML25", "ML45", "MT1", "MT10", "MT25", "MT50")
#: Benchmarks of a single task class, named by ``task_name``.
_SINGLE_CLASS_BENCHMARKS = ("ML1", "MT1")


def import_metaworld(*submodules: str, needed_by: str = "sb3_meta's MetaWorld environments") -> ModuleType:
    """Import ``metaworld`` (and ``submodules`` of it), or raise an ``ImportError`` that says how to install it.

    The one place sb3_meta imports MetaWorld: the environments call ``import_metaworld()``, MetaWorld's
    evaluation adapter ``import_metaworld("metaworld.evaluation", needed_by="MetaWorld's meta-learning evaluation")``.

    :param submodules: modules to import besides ``metaworld``, e.g. ``"metaworld.evaluation"``
    :param needed_by: what needs MetaWorld, for the error message
    :return: the ``metaworld`` module
    """
    try:
        import metaworld

        for name in submodules:
            importlib.import_module(name)
    except ImportError as error:
        raise ImportError(
            f"The `metaworld` package (and MuJoCo), needed by {needed_by}, could not be imported ({error}): "
            f"install them with `{METAWORLD_INSTALL_HINT}`."
        ) from error
    return metaworld


def metaworld_task_names() -> tuple[str, ...]:
    """The names of MetaWorld's v3 task classes (``"push-v3"``, ``"reach-v3"``...), as ML1 and MT1 accept them."""
    return tuple(import_metaworld().ALL_V3_ENVIRONMENTS)


# --------------------------------------------------------------------------------------------------------------------
# Tasks


@dataclass(frozen=True)
class MetaWorldTask(Task):
    """One MetaWorld task: a task class name and MetaWorld's pickled task parameters.

    Two tasks are equal when their class and parameters are; ``split`` and ``index`` (where
    the task sits in its benchmark: ``benchmark.train_tasks[index]``) only label it.

    :param env_name: the task class, e.g. ``"push-v3"``
    :param data: the ``data`` bytes of the ``metaworld.Task``
    :param split: ``"train"`` or ``"test"`` (``""`` when unknown)
    :param index: position in the benchmark's task list of ``split`` (``-1`` when unknown)
    """

    env_name: str
    data: bytes = field(repr=False)
    split: str = field(default="", compare=False)
    index: int = field(default=-1, compare=False)

    family = "metaworld"

    def __post_init__(self) -> None:
        if not isinstance(self.env_name, str):
            raise TypeError(f"MetaWorldTask.env_name must be a str, got {type(self.env_name).__name__}.")
        if not isinstance(self.data, bytes):
            raise TypeError(f"MetaWorldTask.data must be bytes (a metaworld.Task's data), got {type(self.data).__name__}.")
        if not self.env_name:
            raise ValueError("MetaWorldTask.env_name must name a MetaWorld task class (e.g. 'push-v3'), got ''.")
        if self.split not in ("", *SPLITS):
            raise ValueError(f"MetaWorldTask.split must be 'train', 'test' or '' (unknown), got {self.split!r}.")
        if isinstance(self.index, bool) or not isinstance(self.index, numbers.Integral) or self.index < -1:
            raise ValueError(f"MetaWorldTask.index must be an integer >= 0, or -1 (unknown), got {self.index!r}.")
        object.__setattr__(self, "index", int(self.index))

    def __repr__(self) -> str:
        where = " ".join(part for part in (self.split, f"#{self.index}" if self.index >= 0 else "") if part)
        return f"MetaWorldTask({self.env_name!r}{', ' + where if where else ''})"

    @classmethod
    def from_metaworld(cls, task: Any, split: str = "", index: int = -1) -> MetaWorldTask:
        """Wrap a ``metaworld.Task``.

        :param task: a ``metaworld.Task`` (anything with ``env_name`` and ``data``)
        :param split: the benchmark split it comes from
        :param index: its position in that split's task list
        """
        return cls(task.env_name, task.data, split, index)

    def to_metaworld(self) -> Any:
        """The ``metaworld.Task`` this task wraps (for MetaWorld's own ``env.set_task``)."""
        from metaworld.types import Task as MWTask

        return MWTask(env_name=self.env_name, data=self.data)

    def parameters(self) -> dict[str, Any]:
        """MetaWorld's task parameters: ``rand_vec`` (object and goal positions), ``env_cls``, ``partially_observable``..."""
        import_metaworld()  # the pickle names MetaWorld's env class
        return pickle.loads(self.data)

    @property
    def rand_vec(self) -> np.ndarray:
        """The object/goal positions MetaWorld draws for this task (the goal is usually the last 3 entries)."""
        return np.asarray(self.parameters()["rand_vec"], dtype=np.float64)

    @property
    def partially_observable(self) -> bool:
        """Whether the goal is hidden from the observation (ML benchmarks) or not (MT benchmarks)."""
        return bool(self.parameters()["partially_observable"])


def metaworld_task_name(task: Any) -> str:
    """The task class name of ``task`` (a :class:`MetaWorldTask` or a ``metaworld.Task``), for per-class breakdowns."""
    name = getattr(task, "env_name", None)
    if not isinstance(name, str):
        raise TypeError(f"{task!r} is not a MetaWorld task: it has no env_name.")
    return name


class MetaWorldTaskDistribution(FiniteTaskDistribution):
    """The train and test tasks of one MetaWorld benchmark.

    :param train_tasks: the benchmark's train tasks
    :param test_tasks: the benchmark's test tasks (empty for the MT benchmarks)
    :param env_names: the task classes an env of this benchmark can run
    :param partially_observable: whether the benchmark hides the goal
    :param benchmark_name: for error messages
    """

    task_type = MetaWorldTask

    def __init__(
        self,
        train_tasks: Sequence[MetaWorldTask],
        test_tasks: Sequence[MetaWorldTask],
        env_names: Sequence[str],
        partially_observable: bool,
        benchmark_name: str = "MetaWorld",
    ) -> None:
        super().__init__(train_tasks, test_tasks, MetaWorldTask)
        self.env_names = tuple(env_names)
        self.partially_observable = bool(partially_observable)
        self.benchmark_name = benchmark_name

    def split(self, split: str) -> list[Any]:
        if split == "test" and not self.tasks["test"]:
            raise ValueError(
                f"{self.benchmark_name} has no test tasks: the MT benchmarks are multi-task baselines with a train "
                "split only. Use ML1/ML10/ML45 for held-out tasks."
            )
        return super().split(split)

    def class_names(self, split: str) -> tuple[str, ...]:
        """The task classes of ``split``, in benchmark order (empty for an MT benchmark's test split)."""
        return tuple(dict.fromkeys(task.env_name for task in self.tasks[check_split(split)]))

    def check_task(self, task: Any) -> None:
        super().check_task(task)
        if task.env_name not in self.env_names:
            raise ValueError(
                f"{task!r} is of class {task.env_name!r}, which is not in {self.benchmark_name}: "
                f"accepted classes are {', '.join(self.env_names)}."
            )
        if task.partially_observable != self.partially_observable:
            hidden = "hides" if self.partially_observable else "shows"
            raise ValueError(
                f"{task!r} does not match {self.benchmark_name}, which {hidden} the goal: take tasks from the same kind "
                "of benchmark (ML tasks for ML envs, MT tasks for MT envs)."
            )


# --------------------------------------------------------------------------------------------------------------------
# Benchmarks


def _check_task_name(benchmark: str, task_name: str | None) -> str:
    names = metaworld_task_names()
    if task_name in names:
        return task_name  # type: ignore[return-value]
    if task_name is None:
        problem = f"{benchmark} needs a task_name"
    else:
        problem = f"Unknown MetaWorld task name {task_name!r} for {benchmark}"
        close = difflib.get_close_matches(str(task_name), names, n=1)
        if close:
            problem += f" (did you mean {close[0]!r}?)"
    raise ValueError(f"{problem}: accepted names are {', '.join(names)}.")


def sample_goals(task_name: str, n: int, seed: int, partially_observable: bool = True) -> list[Any]:
    """``n`` goals of ``task_name`` as ``metaworld.Task`` s, drawn as MetaWorld's benchmarks draw them (one reset with
    a free random vector each, under numpy's global generator seeded with ``seed``, which is restored afterwards).

    :param partially_observable: hide the goal (ML benchmarks); ``False`` puts it in the observation (MT benchmarks)
    """
    metaworld = import_metaworld()
    env_cls = metaworld.ALL_V3_ENVIRONMENTS[_check_task_name("ML1", task_name)]
    env = env_cls()
    env._freeze_rand_vec = False
    env._set_task_called = True
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        goals = []
        for _ in range(n):
            env.reset()
            data = {"env_cls": env_cls, "rand_vec": env._last_rand_vec, "partially_observable": partially_observable}
            goals.append(metaworld.Task(env_name=task_name, data=pickle.dumps(data)))
    finally:
        np.random.set_state(state)
        env.close()
    return goals


def get_benchmark(name: str, task_name: str | None = None, seed: int | None = None) -> Any:
    """Build (once per process) the MetaWorld benchmark ``name``.

    Construction is cached by ``(name, task_name, seed)``: ``ML10`` takes ~9 s and ``ML45``
    ~30 s to draw its goals. With ``seed=None`` MetaWorld draws the goals from numpy's global
    generator, so the first call in a process fixes them for that process (pass a seed to
    get the same tasks in every process).

    :param name: one of :data:`BENCHMARK_NAMES` (``"ML1"``, ``"ML10"``, ``"ML45"``, ``"MT1"``, ``"MT10"``...)
    :param task_name: the task class of ``ML1`` / ``MT1`` (e.g. ``"push-v3"``); ``None`` for the others
    :param seed: seeds MetaWorld's goal sampling
    :return: the ``metaworld.Benchmark`` (do not modify it: it is shared)
    """
    if name not in BENCHMARK_NAMES:
        raise ValueError(f"Unknown MetaWorld benchmark {name!r}: accepted benchmarks are {', '.join(BENCHMARK_NAMES)}.")
    if name in _SINGLE_CLASS_BENCHMARKS:
        task_name = _check_task_name(name, task_name)
    elif task_name is not None:
        raise ValueError(
            f"{name} has a fixed set of task classes: task_name={task_name!r} is only accepted by "
            f"{' and '.join(_SINGLE_CLASS_BENCHMARKS)}."
        )
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise TypeError(f"seed must be an int or None, got {seed!r}.")
        seed = int(seed)
    return _build_benchmark(name, task_name, seed)


@functools.cache
def _build_benchmark(name: str, task_name: str | None, seed: int | None) -> Any:
    benchmark_cls = getattr(import_metaworld(), name)
    if task_name is not None:
        return benchmark_cls(task_name, seed=seed)
    return benchmark_cls(seed=seed)
