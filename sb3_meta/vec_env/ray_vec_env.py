"""``RayVecEnv``: an SB3 ``VecEnv`` whose sub-envs live in Ray actors, on this machine or across a cluster.

Each actor holds a contiguous block of sub-envs as a ``DummyVecEnv`` (SB3's own auto-reset,
``terminal_observation`` and ``TimeLimit.truncated``) and steps the block as one batch per call, so a vector
step costs one round trip per actor, all actors stepping at the same time. Sub-env ``i`` of a ``RayVecEnv``
behaves exactly as sub-env ``i`` of a ``DummyVecEnv`` of the same env functions with the same seed: same
tasks, observations and returns (tested), so it goes under a :class:`~sb3_meta.vec_env.TaskVecEnv` for every
algorithm::

    env = make_meta_vec_env("sb3_meta/HalfCheetahDir-v0", n_envs=40, vec_env_cls=RayVecEnv,
                            vec_env_kwargs=dict(num_workers=8))            # a local Ray with 8 actors
    env = make_meta_vec_env(..., vec_env_kwargs=dict(num_workers=32, address="auto"))  # join a running cluster

Ray is optional (``pip install sb3_meta[ray]``) and imported when a ``RayVecEnv`` is made. Without an
``address`` (and without a Ray already running in the process) a local Ray is started and shut down again
by :meth:`RayVecEnv.close`; with ``address="auto"`` or ``"<head-ip>:6379"`` the actors go to that cluster.

Faults: a call that fails because an actor died (its process killed, its node lost) raises a
``RuntimeError`` that names the worker and its sub-envs; a step that takes longer than ``timeout`` seconds
raises too. Nothing hangs and no batch comes back short.
"""

from __future__ import annotations

import contextlib
import os
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from sb3_meta.common.checks import check_count, check_number

__all__ = ["RayVecEnv"]


class _EnvWorker:
    """The body of one Ray actor: a ``DummyVecEnv`` of a block of sub-envs."""

    def __init__(self, env_fns: list[Callable[[], gym.Env]]) -> None:
        self.venv = DummyVecEnv(env_fns)

    def spaces(self) -> tuple[gym.Space, gym.Space]:
        return self.venv.observation_space, self.venv.action_space

    def step(self, actions: np.ndarray) -> VecEnvStepReturn:
        return self.venv.step(actions)

    def reset(self, seed: int | None, options: list[dict] | None) -> tuple[VecEnvObs, list[dict]]:
        if seed is not None:
            self.venv.seed(seed)
        if options is not None:
            self.venv.set_options(options)
        observations = self.venv.reset()
        return observations, list(self.venv.reset_infos)

    def env_method(self, name: str, args: tuple, kwargs: dict, indices: list[int]) -> list[Any]:
        return self.venv.env_method(name, *args, indices=indices, **kwargs)

    def get_attr(self, name: str, indices: list[int]) -> list[Any]:
        return self.venv.get_attr(name, indices)

    def set_attr(self, name: str, value: Any, indices: list[int]) -> None:
        self.venv.set_attr(name, value, indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: list[int]) -> list[bool]:
        return self.venv.env_is_wrapped(wrapper_class, indices)

    def get_images(self) -> list[np.ndarray | None]:
        return list(self.venv.get_images())

    def collect_round(self, tasks: Any, assignment: Any, quota: Any, budget: Any, make_actor: Any, to_env_actions: Any,
                      check_finite: bool) -> Any:  # fmt: skip
        """One round of the collector on this block, with the policies sent along (whole episodes, no round trips)."""
        from sb3_meta.common.collection import collect_round_here
        from sb3_meta.vec_env.task_vec_env import TaskVecEnv

        if getattr(self, "task_env", None) is None:
            self.task_env = TaskVecEnv(self.venv, check_finite=check_finite)
        return collect_round_here(self.task_env, tasks, assignment, quota, budget, make_actor, to_env_actions)

    def where(self) -> tuple[int, str]:
        """The actor's process id and Ray node id (tests kill the process; the cluster test checks placement)."""
        import ray

        return os.getpid(), ray.get_runtime_context().get_node_id()

    def close(self) -> None:
        self.venv.close()


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as error:
        raise ImportError(
            "RayVecEnv needs Ray: install it with `pip install sb3_meta[ray]` (or `pip install ray`)."
        ) from error
    return ray


def _free_cpus(ray: Any, wait_for: float, patience: float = 10.0) -> float:
    """The CPUs no actor holds (another env's workers do until Ray has released them: wait up to ``patience`` s)."""
    deadline = time.monotonic() + patience
    free = float(ray.available_resources().get("CPU", 0.0))
    while free < wait_for and time.monotonic() < deadline:
        time.sleep(0.1)
        free = float(ray.available_resources().get("CPU", 0.0))
    return free


def _concatenate(parts: Sequence[Any]) -> Any:
    """Stack the per-worker batches of observations (arrays, dicts or tuples of arrays) along the sub-env axis."""
    first = parts[0]
    if isinstance(first, dict):
        return {key: np.concatenate([part[key] for part in parts]) for key in first}
    if isinstance(first, tuple):
        return tuple(np.concatenate([part[i] for part in parts]) for i in range(len(first)))
    return np.concatenate(parts)


class RayVecEnv(VecEnv):
    """An SB3 ``VecEnv`` over ``len(env_fns)`` sub-envs in ``num_workers`` Ray actors (contiguous blocks).

    :param env_fns: one function per sub-env that makes it (picklable: they travel to the actors)
    :param num_workers: Ray actors (default: as many as the cluster has CPUs, at most one per sub-env)
    :param address: the Ray cluster to join (``"auto"``, ``"<head-ip>:6379"``); ``None``: the Ray already
        running in this process, else a new local one (stopped again by :meth:`close`)
    :param cpus_per_worker: CPUs each actor reserves (Ray schedules the actors by them)
    :param timeout: seconds a step, reset or env call may take before it is an error (``None``: no limit)
    :param spread: ask Ray to place the actors on different nodes (``"SPREAD"`` scheduling)
    :param ray_init_kwargs: more arguments of ``ray.init`` when this env starts or joins Ray (``num_cpus``...)
    :param collect_on_workers: let sb3_meta's collector run whole rounds of episodes on the workers, the policy sent
        once per round (MAML-style learners; MQL's policies do not travel and step in lockstep). ``False``: always
        lockstep. Either way the env is an ordinary VecEnv for everything else.
    """

    def __init__(
        self,
        env_fns: list[Callable[[], gym.Env]],
        num_workers: int | None = None,
        address: str | None = None,
        cpus_per_worker: float = 1.0,
        timeout: float | None = 300.0,
        spread: bool = True,
        ray_init_kwargs: dict[str, Any] | None = None,
        collect_on_workers: bool = True,
    ) -> None:
        ray = _import_ray()
        if not collect_on_workers:
            self.collect_round_on_workers = None  # type: ignore[assignment]  # the collector then steps in lockstep
        n_envs = check_count("number of env functions", len(env_fns))
        cpus_per_worker = check_number("cpus_per_worker", cpus_per_worker, non_negative=True)
        self.timeout = None if timeout is None else check_number("timeout", timeout, positive=True)
        self._owns_ray = False
        if not ray.is_initialized():
            ray.init(address=address, include_dashboard=False, log_to_driver=False, **dict(ray_init_kwargs or {}))
            self._owns_ray = address is None
        elif address is not None:
            warnings.warn(f"Ray is already running in this process: RayVecEnv uses it, not address={address!r}.", stacklevel=2)
        total_cpus = _free_cpus(ray, wait_for=cpus_per_worker * (num_workers or 1))
        if num_workers is None:
            fits = int(total_cpus // cpus_per_worker) if cpus_per_worker > 0 else n_envs
            num_workers = max(1, min(n_envs, fits))
        num_workers = check_count("num_workers", num_workers)
        if num_workers > n_envs:
            raise ValueError(f"num_workers={num_workers} is more than the {n_envs} sub-envs: give each actor at least one.")
        if cpus_per_worker * num_workers > total_cpus:
            self._shutdown(ray)
            raise ValueError(
                f"{num_workers} workers x {cpus_per_worker:g} CPUs need {num_workers * cpus_per_worker:g} CPUs, the Ray "
                f"cluster has {total_cpus:g} free: the actors would wait forever. Use fewer workers or cpus_per_worker."
            )
        #: sub-env indices of each worker: contiguous blocks, the first ``n_envs % num_workers`` one sub-env larger
        self.worker_envs: list[list[int]] = [block.tolist() for block in np.array_split(np.arange(n_envs), num_workers)]
        options: dict[str, Any] = {"num_cpus": cpus_per_worker, "max_restarts": 0}
        if spread:
            options["scheduling_strategy"] = "SPREAD"
        actor_class = ray.remote(**options)(_EnvWorker)
        self._ray = ray
        self.workers = [actor_class.remote([env_fns[i] for i in envs]) for envs in self.worker_envs]
        self._where = {i: (w, i - envs[0]) for w, envs in enumerate(self.worker_envs) for i in envs}
        observation_space, action_space = self._get(
            [worker.spaces.remote() for worker in self.workers], range(num_workers), "start"
        )[0]
        super().__init__(n_envs, observation_space, action_space)
        self._pending: list[Any] | None = None
        self._closed = False

    # Ray calls with clear failures
    def _get(self, refs: list[Any], workers: Sequence[int], what: str) -> list[Any]:
        ray = self._ray
        try:
            return ray.get(refs, timeout=self.timeout)
        except ray.exceptions.GetTimeoutError as error:
            raise RuntimeError(
                f"RayVecEnv: {what} took longer than timeout={self.timeout:g} s on workers {list(workers)} "
                f"(sub-envs {self._describe(workers)}); a worker may be stuck or lost."
            ) from error
        except (ray.exceptions.RayActorError, ray.exceptions.ActorDiedError, ray.exceptions.ActorUnavailableError) as error:
            dead = [w for w in workers if not self._alive(w)] or list(workers)
            raise RuntimeError(
                f"RayVecEnv: worker {', '.join(map(str, dead))} died during {what} (sub-envs {self._describe(dead)}); "
                "their episodes are lost. Make a new env to go on."
            ) from error

    def _alive(self, worker: int) -> bool:
        try:
            self._ray.get(self.workers[worker].where.remote(), timeout=5)
            return True
        except Exception:
            return False

    def _describe(self, workers: Sequence[int]) -> str:
        return ", ".join(f"{self.worker_envs[w][0]}-{self.worker_envs[w][-1]}" for w in workers)

    def _by_worker(self, indices: VecEnvIndices) -> dict[int, list[int]]:
        """``{worker: local indices}`` for the global ``indices``, in order."""
        grouped: dict[int, list[int]] = {}
        for index in self._get_indices(indices):
            worker, local = self._where[int(index)]
            grouped.setdefault(worker, []).append(local)
        return grouped

    # VecEnv
    def step_async(self, actions: np.ndarray) -> None:
        self._pending = [
            worker.step.remote(actions[envs[0] : envs[-1] + 1]) for worker, envs in zip(self.workers, self.worker_envs)
        ]

    def step_wait(self) -> VecEnvStepReturn:
        assert self._pending is not None, "step_wait() without step_async()"
        results, self._pending = self._get(self._pending, range(len(self.workers)), "step"), None
        observations = _concatenate([r[0] for r in results])
        rewards = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos = [info for r in results for info in r[3]]
        return observations, rewards, dones, infos

    def reset(self) -> VecEnvObs:
        refs = []
        for worker, envs in zip(self.workers, self.worker_envs):
            seed = self._seeds[envs[0]]  # the DummyVecEnv in the actor seeds its sub-env j with seed + j
            options = [self._options[i] for i in envs]
            refs.append(worker.reset.remote(seed, options if any(options) else None))
        results = self._get(refs, range(len(self.workers)), "reset")
        self.reset_infos = [info for _, infos in results for info in infos]
        self._reset_seeds()
        self._reset_options()
        return _concatenate([observations for observations, _ in results])

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """As SB3's ``VecEnv.seed``: sub-env ``i`` resets with ``seed + i`` at the next :meth:`reset`."""
        return super().seed(seed)

    def close(self) -> None:
        """Stop the actors (and the local Ray this env started); safe to call twice."""
        if self._closed:
            return
        self._closed = True
        ray = self._ray
        for worker in self.workers:
            with contextlib.suppress(Exception):  # a dead worker has nothing left to close
                ray.get(worker.close.remote(), timeout=10)
            ray.kill(worker)
        self.workers = []
        self._shutdown(ray)

    def _shutdown(self, ray: Any) -> None:
        if self._owns_ray and ray.is_initialized():
            ray.shutdown()
        self._owns_ray = False

    def _call(self, method: str, indices: VecEnvIndices, *args: Any) -> list[Any]:
        grouped = self._by_worker(indices)
        refs = [getattr(self.workers[w], method).remote(*args, local) for w, local in grouped.items()]
        results = self._get(refs, list(grouped), method)
        # back in the order of the indices asked for
        by_index = {}
        for (w, local), values in zip(grouped.items(), results):
            for j, value in zip(local, values if values is not None else [None] * len(local)):
                by_index[self.worker_envs[w][j]] = value
        return [by_index[int(i)] for i in self._get_indices(indices)]

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        return self._call("env_method", indices, method_name, method_args, method_kwargs)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", indices, attr_name)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        grouped = self._by_worker(indices)
        self._get(
            [self.workers[w].set_attr.remote(attr_name, value, local) for w, local in grouped.items()],
            list(grouped),
            "set_attr",
        )

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._call("env_is_wrapped", indices, wrapper_class)

    def get_images(self) -> Sequence[np.ndarray | None]:
        results = self._get([worker.get_images.remote() for worker in self.workers], range(len(self.workers)), "render")
        return [image for images in results for image in images]

    def collect_round_on_workers(
        self,
        tasks: Sequence[Any],
        assignment: np.ndarray,
        quota: np.ndarray,
        budget: np.ndarray,
        make_actor: Any,
        to_env_actions: Callable[[np.ndarray], np.ndarray],
        check_finite: bool = True,
    ) -> tuple[list[list[Any]], float, tuple[int, list[tuple[float, int]]]]:
        """Run one round of :func:`~sb3_meta.common.collection.collect_episodes` on the workers, each on its block.

        The collector calls this when ``collect_on_workers`` is set and the policies can travel: the policy
        goes out once, whole episodes come back. ``None`` as the method means: step in lockstep.
        """
        refs = [
            worker.collect_round.remote(tasks, assignment[envs[0] : envs[-1] + 1], quota[envs[0] : envs[-1] + 1],
                                        budget[envs[0] : envs[-1] + 1], make_actor, to_env_actions, check_finite)
            for worker, envs in zip(self.workers, self.worker_envs)
        ]  # fmt: skip
        results = self._get(refs, range(len(self.workers)), "collection")
        per_env = [episodes for result in results for episodes in result[0]]
        env_time = max(result[1] for result in results)  # the workers step at the same time
        n_steps = sum(result[2][0] for result in results)
        ended = [episode for result in results for episode in result[2][1]]
        return per_env, env_time, (n_steps, ended)

    def worker_locations(self) -> list[tuple[int, str]]:
        """``(process id, Ray node id)`` of every worker."""
        return self._get([worker.where.remote() for worker in self.workers], range(len(self.workers)), "where")
