"""``python -m sb3_meta train ...``: rl_zoo3's own ``train()`` with sb3_meta registered and :class:`MetaExperimentManager`."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from typing import Any

import rl_zoo3.train
import rl_zoo3.utils

from sb3_meta.integrations.rl_zoo3.checks import ZooUsageError, check_algo, check_env_id
from sb3_meta.integrations.rl_zoo3.manager import MetaExperimentManager
from sb3_meta.integrations.rl_zoo3.registration import register_algorithms

__all__ = ["train"]


def _train_arguments(argv: Sequence[str]) -> argparse.Namespace:
    """The zoo flags :func:`train` checks before handing ``argv`` to ``rl_zoo3.train`` (the zoo's parser is local to it)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo")
    parser.add_argument("--env")
    parser.add_argument("-n", "--n-timesteps", type=int, default=-1)
    parser.add_argument("-i", "--trained-agent", default="")
    parser.add_argument("--gym-packages", nargs="+", default=[])
    for flag in ("--env-kwargs", "--eval-env-kwargs", "-params"):  # the zoo's StoreDict flags: key:<Python value>
        parser.add_argument(flag, *(["--hyperparams"] if flag == "-params" else []), nargs="+", default=[])
    parser.add_argument("-h", "--help", action="store_true")
    args, _ = parser.parse_known_args(list(argv))
    return args


def _check_python_values(flag: str, arguments: Sequence[str]) -> None:
    """Raise :class:`ZooUsageError` unless each ``key:value`` of ``flag`` is one the zoo's ``StoreDict`` evaluates.

    The zoo evaluates ``value`` as Python (in ``rl_zoo3.utils``'s namespace) while it parses its command line, where
    a typo gives a traceback.
    """
    for argument in arguments:
        key, _, value = argument.partition(":")
        try:
            eval(value, dict(vars(rl_zoo3.utils)))  # the user's own command line, as the zoo evaluates it next
        except Exception as error:
            raise ZooUsageError(
                f"{flag} {argument!r}: {value!r} is not a Python value for {key!r} ({type(error).__name__}: {error}); "
                "write key:value, strings in quotes, e.g. inner_lr:0.1 policy:'MlpPolicy'."
            ) from error


def _ray_options(argv: list[str]) -> tuple[list[str], dict[str, Any] | None]:
    """Take ``--vec-env ray``, ``--ray-address`` and ``--ray-workers`` out of ``argv`` (the zoo's parser knows none)."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--vec-env", default="dummy")
    parser.add_argument("--ray-address")
    parser.add_argument("--ray-workers", type=int)
    args, rest = parser.parse_known_args(argv)
    if args.vec_env != "ray":
        if args.ray_address or args.ray_workers:
            raise ZooUsageError("--ray-address and --ray-workers go with --vec-env ray.")
        return argv, None
    if args.ray_workers is not None and args.ray_workers < 1:
        raise ZooUsageError(f"--ray-workers must be at least 1, got {args.ray_workers}.")
    options: dict[str, Any] = {"address": args.ray_address}
    if args.ray_workers is not None:
        options["num_workers"] = args.ray_workers
    return rest, options


@contextlib.contextmanager
def _zoo_running(argv: Sequence[str], ray_options: dict[str, Any] | None = None) -> Iterator[None]:
    """``rl_zoo3.train.train()`` reads ``sys.argv`` and builds ``rl_zoo3.train.ExperimentManager``: set both."""
    original_argv, original_manager = sys.argv, rl_zoo3.train.ExperimentManager
    sys.argv = ["python -m sb3_meta train", *argv]
    settings: dict[str, Any] = {"eval_freq_given": any(arg == "--eval-freq" or arg.startswith("--eval-freq=") for arg in argv)}
    if ray_options is not None:
        settings["ray_options"] = ray_options
    manager: type = type("MetaExperimentManager", (MetaExperimentManager,), settings)
    rl_zoo3.train.ExperimentManager = manager  # type: ignore[misc, assignment]
    try:
        yield
    finally:
        sys.argv = original_argv
        rl_zoo3.train.ExperimentManager = original_manager  # type: ignore[misc]


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (what Slurm and most schedulers send before killing a job) does what Ctrl-C does while the zoo runs.

    The first one raises ``KeyboardInterrupt``, on which the zoo stops training and saves the model and the run
    files; later ones are ignored so that the save completes. Outside the main thread nothing changes.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = False

    def interrupt(signum: int, frame: Any) -> None:
        nonlocal received
        if received:
            return
        received = True
        print("SIGTERM: training stops and the model is saved, as after Ctrl-C.", file=sys.stderr, flush=True)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def train(argv: Sequence[str]) -> None:
    """``python -m sb3_meta train ...``: check the command line, then run ``rl_zoo3.train.train()`` with sb3_meta registered.

    Every zoo flag keeps its meaning (``-n``, ``--seed``, ``-f``, ``-conf``, ``--eval-freq``, ``--save-freq``,
    ``-params``, ``-optimize``...), and ``--vec-env ray`` (with ``--ray-address ADDRESS``, ``--ray-workers N``) puts the
    training env's sub-envs in Ray actors (:class:`~sb3_meta.vec_env.RayVecEnv`). Without ``-conf``, sb3_meta's
    algorithms read ``sb3_meta/zoo_configs/<algo>.yml``
    (:func:`~sb3_meta.integrations.rl_zoo3.registration.default_config_path`), the zoo's own algorithms the zoo's
    files; :class:`MetaExperimentManager` checks the block before anything is built. SIGTERM stops training and
    saves the run as Ctrl-C (SIGINT) does.

    :param argv: the zoo's command line (``--algo meta_trpo --env sb3_meta/Navigation2D-v0 -n 10000 ...``)
    :raises ZooUsageError: unknown algorithm or env id, missing hyperparameter file or block, a key the
        algorithm does not accept, a missing ``--trained-agent``, a ``--gym-packages`` module that does not import,
        a ``-params`` / ``--env-kwargs`` value that is not Python
    """
    argv, ray_options = _ray_options(list(argv))
    args = _train_arguments(argv)
    if args.n_timesteps == 0 or args.n_timesteps < -1:
        raise ZooUsageError(f"-n/--n-timesteps must be a positive number of env steps, got {args.n_timesteps}.")
    if args.help:
        register_algorithms()
        argv = ["--help"]
    else:
        for module in args.gym_packages:  # the zoo imports them too, after the env id check below needs them
            try:
                importlib.import_module(module)
            except ImportError as error:
                raise ZooUsageError(f"--gym-packages: cannot import {module!r} ({error}).") from error
        for flag, values in (("--env-kwargs", args.env_kwargs), ("--eval-env-kwargs", args.eval_env_kwargs)):
            _check_python_values(flag, values)
        _check_python_values("-params", args.hyperparams)
        check_env_id(args.env, check_algo(args.algo))
        if args.trained_agent and not (args.trained_agent.endswith(".zip") and os.path.isfile(args.trained_agent)):
            raise ZooUsageError(f"--trained-agent {args.trained_agent} is not a saved model (.zip file).")
    with _zoo_running(argv, ray_options), _sigterm_as_interrupt():
        rl_zoo3.train.train()
