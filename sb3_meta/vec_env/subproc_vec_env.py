"""SB3's ``SubprocVecEnv`` with clear failures: a sub-env whose process stops is named, and no worker is left behind."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NoReturn

import gymnasium as gym
from stable_baselines3.common.vec_env import SubprocVecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices

__all__ = ["GuardedSubprocVecEnv"]

#: What a pipe raises when the process at its other end is gone.
_PIPE_ERRORS = (EOFError, ConnectionError, OSError)


class GuardedSubprocVecEnv(SubprocVecEnv):
    """SB3's ``SubprocVecEnv`` (one process per sub-env) that fails cleanly when a sub-env's process stops.

    In SB3's class an exception raised by a sub-env ends its worker process, and the main process sees a bare
    ``EOFError`` (or ``BrokenPipeError``) while the other workers keep running. Here every worker is terminated
    at once, and a ``RuntimeError`` names the sub-env, its task (the last one given through
    ``env_method("set_task", ...)``, as :class:`~sb3_meta.vec_env.TaskVecEnv` gives them), the call it failed in
    and the process's exit code; the sub-env's own traceback is printed by its worker on stderr. The same
    happens when a worker process is killed from outside. The env is closed afterwards: make a new one to go on.

    :func:`~sb3_meta.vec_env.make_meta_vec_env` builds this class where SB3's ``SubprocVecEnv`` is asked for.

    :param env_fns: the sub-envs' constructors
    :param start_method: as in SB3's ``SubprocVecEnv`` (default ``"forkserver"`` where available)
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], start_method: str | None = None) -> None:
        self._tasks: list[Any] = [None] * len(env_fns)
        try:
            super().__init__(env_fns, start_method)
        except _PIPE_ERRORS as error:  # the first sub-env could not be built (the spaces come from it)
            self._worker_failed(0, "the sub-env's construction", error)
        self.remotes = tuple(_GuardedRemote(remote, i, self) for i, remote in enumerate(self.remotes))  # type: ignore[assignment]

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        results = super().env_method(method_name, *method_args, indices=indices, **method_kwargs)
        if method_name == "set_task":
            task = method_args[0] if method_args else method_kwargs.get("task")
            for index in self._get_indices(indices):
                self._tasks[int(index)] = task
        return results

    def _worker_failed(self, index: int, command: str, error: BaseException) -> NoReturn:
        """Terminate every worker and raise a ``RuntimeError`` naming sub-env ``index`` and ``command``."""
        process = self.processes[index] if index < len(getattr(self, "processes", [])) else None
        if process is not None:
            process.join(timeout=2)  # its pipe closed: it has ended, or is about to
        exit_code = None if process is None else process.exitcode
        self._terminate_workers()
        task = self._tasks[index]
        on_task = f" on task {task!r}" if task is not None else ""
        raise RuntimeError(
            f"SubprocVecEnv: sub-env {index}{on_task} stopped its worker process during {command} (exit code "
            f"{exit_code}; the sub-env's traceback, if it raised, is printed above by the worker). Every worker "
            "process was terminated and this env is closed: make a new env to go on."
        ) from error

    def _terminate_workers(self) -> None:
        """Stop every worker process (``terminate``, then ``kill`` after a grace period) and close the pipes."""
        processes = list(getattr(self, "processes", []))
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=5)
            if process.is_alive():
                process.kill()
                process.join(timeout=5)
        for remote in getattr(self, "remotes", ()):
            remote.close()
        self.waiting = False
        self.closed = True


class _GuardedRemote:
    """The main process's end of a worker's pipe: a failed ``send`` or ``recv`` goes to the env's ``_worker_failed``."""

    def __init__(self, connection: Any, index: int, owner: GuardedSubprocVecEnv) -> None:
        self.connection = connection
        self.index = index
        self.owner = owner
        self.command = "start"

    def send(self, message: Any) -> None:
        self.command = repr(message[0]) if isinstance(message, tuple) and message else repr(message)
        try:
            self.connection.send(message)
        except _PIPE_ERRORS as error:
            self.owner._worker_failed(self.index, self.command, error)

    def recv(self) -> Any:
        try:
            return self.connection.recv()
        except _PIPE_ERRORS as error:
            self.owner._worker_failed(self.index, self.command, error)

    def close(self) -> None:
        self.connection.close()

    def __getattr__(self, name: str) -> Any:  # poll, fileno... of the connection
        if name == "connection":  # not set yet (a copy being built): no recursion
            raise AttributeError(name)
        return getattr(self.connection, name)
