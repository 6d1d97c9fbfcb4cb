"""Reading back a run folder of ``python -m sb3_meta train``: settings, models, the env again, learning curves.

The folder is the zoo's (``<log folder>/<algo>/<env name>_<id>``) and is read with the zoo's helpers
(``get_model_path``, ``get_latest_run_id``, ``get_wrapper_class``), except ``args.yml`` and ``config.yml``:
those are read with :func:`read_run_yaml`, a safe loader, where the zoo reads them with ``yaml.UnsafeLoader``.

What is safe to open: reading a run's settings and learning curves (:class:`ZooRun`, :func:`learning_curve`,
``python -m sb3_meta plot``) runs nothing from the folder. Its models (``.zip``), ``vecnormalize.pkl`` and
replay buffers (``.pkl``) are pickles, which can run code when they are loaded (:meth:`ZooRun.make_env`,
:meth:`ZooRun.load_model`, ``evaluate``, ``record-video``): load those only from a source you trust.
"""

from __future__ import annotations

import argparse
import csv
import importlib
import inspect
import os
import pickle
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rl_zoo3.utils
import yaml
from huggingface_sb3 import EnvironmentName
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack, VecNormalize

from sb3_meta.common.io import atomic_write_text
from sb3_meta.integrations.rl_zoo3.checks import ZooUsageError
from sb3_meta.integrations.rl_zoo3.envs import make_zoo_meta_env
from sb3_meta.integrations.rl_zoo3.registration import register_algorithms

__all__ = [
    "RunFileLoader",
    "ZooRun",
    "exponential_smoothing",
    "find_run_folders",
    "import_gym_packages",
    "learning_curve",
    "load_zoo_run",
    "plain_data",
    "read_run_yaml",
    "run_folder",
    "run_folder_of",
    "write_run_yaml",
]


class RunFileLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that also reads the plain data rl_zoo3's ``yaml.dump`` writes, without running anything.

    ``!!python/object/apply:collections.OrderedDict`` (a list of pairs) is read as a dict, ``!!python/tuple`` as a
    list and ``!!python/name:module.name`` as the string ``"module.name"`` (never imported); every other Python tag
    is an error, as in ``yaml.safe_load``.
    """


def _ordered_dict(loader: RunFileLoader, node: yaml.Node) -> dict[Any, Any]:
    arguments = loader.construct_sequence(node, deep=True) if isinstance(node, yaml.SequenceNode) else None
    try:
        if arguments and len(arguments) == 1 and all(isinstance(pair, list) and len(pair) == 2 for pair in arguments[0]):
            return dict(arguments[0])
    except TypeError:  # a key that is not hashable
        pass
    raise yaml.constructor.ConstructorError(
        None, None, "expected an OrderedDict written as a list of [key, value] pairs", node.start_mark
    )


RunFileLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict)
RunFileLoader.add_constructor(
    "tag:yaml.org,2002:python/tuple", lambda loader, node: loader.construct_sequence(node, deep=True)
)
RunFileLoader.add_multi_constructor("tag:yaml.org,2002:python/name:", lambda loader, suffix, node: suffix)


def read_run_yaml(path: str | Path) -> dict[str, Any]:
    """A run file (``args.yml``, ``config.yml``) as a dict, read with :class:`RunFileLoader`: no code runs.

    :param path: the YAML file
    :raises ZooUsageError: the file is not YAML, not a mapping, or names a Python object other than the plain
        data rl_zoo3 writes
    """
    try:
        with open(path, encoding="utf-8") as file:
            data = yaml.load(file, Loader=RunFileLoader)  # a safe loader (see RunFileLoader)
    except (yaml.YAMLError, UnicodeDecodeError) as error:
        raise ZooUsageError(
            f"{path} is not a run file sb3_meta reads (plain YAML only; nothing in it was run): {' '.join(str(error).split())}"
        ) from error
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ZooUsageError(f"{path} is not a run file sb3_meta reads: expected a mapping, got {type(data).__name__}.")
    return data


def plain_data(value: Any) -> Any:
    """``value`` as data a safe YAML loader reads back: dicts, lists, strings, numbers, booleans and ``None``.

    Tuples and sets become lists, NumPy scalars and arrays numbers and lists, classes and functions their dotted
    name (``"torch.nn.modules.activation.ReLU"``), any other object its ``repr``; keys that are not strings,
    numbers, booleans or ``None`` become their ``str``.

    :param value: what to write (``-params`` values are Python objects: the zoo evaluates them)
    """
    for kind in (bool, int, float, str):  # bool before int; exact types (yaml.safe_dump refuses subclasses)
        if isinstance(value, kind):
            return kind(value)
    if value is None:
        return None
    if isinstance(value, np.generic):
        return plain_data(value.item())
    if isinstance(value, np.ndarray):
        return plain_data(value.tolist())
    if isinstance(value, Mapping):
        return {_plain_key(key): plain_data(item) for key, item in value.items()}
    if isinstance(value, (set, frozenset)):
        return [plain_data(item) for item in sorted(value, key=repr)]
    if isinstance(value, (list, tuple)):
        return [plain_data(item) for item in value]
    if callable(value) and hasattr(value, "__qualname__"):
        return f"{getattr(value, '__module__', None) or ''}.{value.__qualname__}".lstrip(".")
    return repr(value)


def _plain_key(key: Any) -> Any:
    plain = plain_data(key)
    return plain if plain is None or isinstance(plain, (bool, int, float, str)) else str(key)


def write_run_yaml(path: str | Path, data: Mapping[str, Any]) -> None:
    """Write a run file (``args.yml``, ``config.yml``) as :func:`plain_data`, atomically, in ``data``'s key order.

    :param path: the YAML file
    :param data: the settings
    """
    atomic_write_text(path, yaml.safe_dump(plain_data(data), sort_keys=False))


class ZooRun:
    """A run folder the zoo wrote (``<log folder>/<algo>/<env name>_<id>``): its settings and saved models.

    ``args.yml`` and ``config.yml`` are read with :func:`read_run_yaml` (plain data only: nothing in them runs).
    The models, ``vecnormalize.pkl`` and replay buffers are pickles, opened only by :meth:`make_env` and
    :meth:`load_model`: call those on folders from a source you trust.

    :param folder: the run folder
    """

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise ZooUsageError(f"model folder {self.folder} does not exist.")
        args_files = sorted(self.folder.glob("*/args.yml"))
        if not args_files:
            raise ZooUsageError(
                f"{self.folder} is not a run folder of `python -m sb3_meta train` (no <env>/args.yml in it); pass "
                "<log folder>/<algo>/<env name>_<id>, e.g. logs/meta_trpo/sb3_meta-Navigation2D-v0_1."
            )
        self.params_path = args_files[0].parent
        self.args: dict[str, Any] = read_run_yaml(args_files[0])
        config = self.params_path / "config.yml"
        self.hyperparams: dict[str, Any] = read_run_yaml(config) if config.is_file() else {}
        self.algo: str = str(self.args.get("algo", self.folder.parent.name))
        self.env_id: str = str(self.args.get("env", ""))
        self.seed: int = int(self.args.get("seed", 0) or 0)

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The env's constructor arguments used in training (``--env-kwargs`` over the YAML's ``env_kwargs``)."""
        kwargs = self.args.get("env_kwargs") or self.hyperparams.get("env_kwargs") or {}
        return dict(kwargs)

    @property
    def n_envs(self) -> int:
        """Training sub-envs."""
        return int(self.hyperparams.get("n_envs", 1))

    def evaluation_protocol(self) -> dict[str, Any] | None:
        """How the run's own evaluator measured, for ``evaluate`` to measure the same way; ``None`` if unknown.

        From ``evaluations.npz`` when its evaluator recorded the protocol (``--eval-freq`` or a YAML
        ``MetaEvalCallback``), else from the ``MetaEvalCallback`` of the run's hyperparameters (``config.yml``).

        :return: ``n_tasks``, ``adapt_steps``, ``episodes_per_task`` and ``batch_timesteps`` (one of the two is
            ``None``), ``inner_lr`` (``None``: the model's) and ``source`` (where they were read)
        """
        path = self.folder / "evaluations.npz"
        if path.is_file():
            with np.load(path) as data:
                if "protocol" in data.files:
                    batch = str(data["protocol"]) == "batch_timesteps"
                    return {
                        "n_tasks": int(data["returns"].shape[-1]),
                        "adapt_steps": [int(k) for k in data["adapt_steps"]],
                        "episodes_per_task": None if batch else round(float(data["episodes_per_task"])),
                        "batch_timesteps": int(data["batch_timesteps"]) if batch else None,
                        "inner_lr": None,
                        "source": f"the run's evaluator ({path.name})",
                    }
        settings = _meta_eval_callback_settings(self.hyperparams.get("callback"))
        if settings is None:
            return None
        from sb3_meta.common.callbacks import MetaEvalCallback

        defaults = {
            name: parameter.default
            for name, parameter in inspect.signature(MetaEvalCallback).parameters.items()
            if parameter.default is not inspect.Parameter.empty
        }
        settings = {**defaults, **settings}
        inner_lr = settings["inner_lr"]
        return {
            "n_tasks": int(settings["n_tasks"]),
            "adapt_steps": [int(k) for k in settings["adapt_steps"]],
            "episodes_per_task": settings["episodes_per_task"],
            "batch_timesteps": settings["batch_timesteps"],
            "inner_lr": None if inner_lr is None else [float(x) for x in np.atleast_1d(inner_lr)],
            "source": "the run's MetaEvalCallback (config.yml)",
        }

    def models(self) -> list[Path]:
        """The saved models in the folder."""
        return sorted(self.folder.glob("*.zip"))

    def model_path(self, load_best: bool = False, checkpoint: int | None = None) -> Path:
        """The final model (``<env name>.zip``), ``best_model.zip`` or ``rl_model_<checkpoint>_steps.zip``."""
        try:
            # exp_id -1: the zoo takes <folder>/<algo> as the run folder itself, whatever its name.
            _, path, _ = rl_zoo3.utils.get_model_path(
                -1,
                str(self.folder.parent),
                self.folder.name,
                EnvironmentName(self.env_id),
                load_best=load_best,
                load_checkpoint=None if checkpoint is None else str(checkpoint),
            )
        except ValueError as error:
            found = ", ".join(p.name for p in self.models()) or "none"
            missing = str(error).rpartition("path: ")[2]
            raise ZooUsageError(f"{missing} does not exist; saved models in {self.folder}: {found}.") from error
        return Path(path)

    def make_env(self, n_envs: int | None = None, split: str = "test", seed: int | None = None, **env_kwargs: Any) -> VecEnv:
        """The training env's construction again (wrappers, saved ``VecNormalize`` statistics) on ``split``.

        ``env_kwargs`` update the run's (e.g. ``render_mode="rgb_array"``). The wrappers ``config.yml`` names are
        imported and ``vecnormalize.pkl`` is a pickle: build envs of runs from a source you trust only.
        """
        env = make_zoo_meta_env(
            self.env_id,
            n_envs or self.n_envs,
            split=split,
            seed=self.seed + 1 if seed is None else seed,
            env_kwargs={**self.env_kwargs, **env_kwargs},
            env_wrapper=rl_zoo3.utils.get_wrapper_class(self.hyperparams),
            vec_env_wrapper=rl_zoo3.utils.get_wrapper_class(self.hyperparams, "vec_env_wrapper"),  # type: ignore[arg-type]
        )
        stats = self.params_path / "vecnormalize.pkl"
        if stats.is_file():
            try:
                env = VecNormalize.load(str(stats), env)
            except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, ValueError) as error:
                raise ZooUsageError(
                    f"{stats} is not readable VecNormalize statistics ({type(error).__name__}: {error})."
                ) from error
            env.training = False
            env.norm_reward = False
        frame_stack = self.hyperparams.get("frame_stack")
        return VecFrameStack(env, frame_stack) if frame_stack else env

    def load_model(
        self, env: VecEnv | None = None, load_best: bool = False, checkpoint: int | None = None, **kwargs: Any
    ) -> Any:
        """Load the run's model with its algorithm's class, and the replay buffer saved with it.

        The final model's buffer is ``replay_buffer.pkl``, checkpoint ``N``'s ``rl_model_replay_buffer_N_steps.pkl``
        (``train --save-replay-buffer`` writes both; MQL adapts with it). The model and the buffer are pickles, which
        can run code when loaded: load runs from a source you trust only.

        :param env: the env to load the model with
        :param load_best: ``best_model.zip`` instead of the final model
        :param checkpoint: the checkpoint ``rl_model_<checkpoint>_steps.zip`` instead of the final model
        :param kwargs: passed to the algorithm's ``load``
        :raises ZooUsageError: the model is missing or not a readable model of the run's algorithm
        """
        register_algorithms()
        algo_class = rl_zoo3.utils.ALGOS.get(self.algo)
        if algo_class is None:
            raise ZooUsageError(f"{self.folder} was trained with {self.algo!r}, which is not available here.")
        path = self.model_path(load_best, checkpoint)
        replay_buffer = self.replay_buffer_path(checkpoint)
        try:  # sb3_meta's load and load_replay_buffer name the file and what is wrong with it
            model = algo_class.load(str(path), env=env, **kwargs)
            if hasattr(model, "load_replay_buffer") and replay_buffer.is_file():
                model.load_replay_buffer(str(replay_buffer))
        except ValueError as error:
            raise ZooUsageError(" ".join(str(error).split())) from error
        return model

    def replay_buffer_path(self, checkpoint: int | None = None) -> Path:
        """The replay buffer saved with the final model (``replay_buffer.pkl``) or with checkpoint ``checkpoint``."""
        if checkpoint is None:
            return self.folder / "replay_buffer.pkl"
        return self.folder / f"rl_model_replay_buffer_{checkpoint}_steps.pkl"


def _meta_eval_callback_settings(callback: Any) -> dict[str, Any] | None:
    """The keyword arguments of the ``MetaEvalCallback`` in a zoo ``callback`` entry (a name, a dict or a list of them)."""
    entries = callback if isinstance(callback, list) else [callback]
    for entry in entries:
        if isinstance(entry, str) and entry.endswith("MetaEvalCallback"):
            return {}
        if isinstance(entry, dict):
            for name, kwargs in entry.items():
                if str(name).endswith("MetaEvalCallback"):
                    return dict(kwargs or {})
    return None


def load_zoo_run(folder: str | Path) -> ZooRun:
    """Open a run folder of ``python -m sb3_meta train`` (raises :class:`ZooUsageError` when it is not one)."""
    return ZooRun(folder)


def run_folder(log_folder: str | Path, algo: str, env_id: str, exp_id: int = 0) -> Path:
    """The zoo's run folder ``<log folder>/<algo>/<env name>_<exp_id>`` (``exp_id=0``: the latest run)."""
    env_name = EnvironmentName(env_id)
    log_path = os.path.join(str(log_folder), algo)
    if exp_id == 0:
        exp_id = rl_zoo3.utils.get_latest_run_id(log_path, env_name)
        if exp_id == 0:
            raise ZooUsageError(f"no run of {algo} on {env_id} in {log_path} (no {env_name}_<id> folder).")
    return Path(log_path) / f"{env_name}_{exp_id}"


def import_gym_packages(modules: Sequence[str]) -> None:
    """Import ``modules``, which register envs (the zoo's ``--gym-packages``); a :class:`ZooUsageError` names a failing one."""
    for module in dict.fromkeys(modules):
        try:
            importlib.import_module(module)
        except ImportError as error:
            raise ZooUsageError(f"--gym-packages: cannot import {module!r} ({error}).") from error


def run_folder_of(args: argparse.Namespace) -> ZooRun:
    """The run that a command line's ``args`` name: ``args.folder``, or ``--algo --env -f --exp-id``.

    ``--gym-packages`` are imported first (they register the run's env), then those the run was trained with.

    :param args: parsed arguments with ``command``, ``folder``, ``algo``, ``env``, ``log_folder``, ``exp_id`` and
        ``gym_packages``
    """
    if args.folder is None:
        if not (args.algo and args.env):
            raise ZooUsageError(f"{args.command} needs a run folder, or --algo and --env (with -f LOG_FOLDER, --exp-id).")
        folder = run_folder(args.log_folder, args.algo, args.env, args.exp_id)
    else:
        folder = Path(args.folder)
    import_gym_packages(args.gym_packages)
    run = load_zoo_run(folder)
    import_gym_packages(list(run.args.get("gym_packages") or []))
    return run


def find_run_folders(paths: Sequence[str | Path]) -> list[Path]:
    """Run folders among ``paths``: each path is a run folder or a folder holding runs (searched three levels deep)."""
    found: list[Path] = []
    for path in map(Path, paths):
        if not path.exists():
            raise ZooUsageError(f"{path} does not exist.")
        candidates = [path] if any(path.glob("*/args.yml")) else []
        for depth in ("*", "*/*", "*/*/*"):
            if candidates:
                break
            candidates = sorted(p for p in path.glob(depth) if p.is_dir() and any(p.glob("*/args.yml")))
        found.extend(c for c in candidates if c not in found)
    return found


def exponential_smoothing(values: Sequence[float] | np.ndarray, weight: float) -> np.ndarray:
    """TensorBoard's smoothing: a debiased exponential moving average, ``weight`` from 0 (none) to <1 (the thesis uses 0.8)."""
    if not 0.0 <= weight < 1.0:
        raise ValueError(f"the smoothing weight must be in [0, 1), got {weight}.")
    values = np.asarray(values, dtype=np.float64)
    smoothed = np.empty_like(values)
    last = 0.0
    for i, value in enumerate(values):
        last = last * weight + (1 - weight) * value
        smoothed[i] = last / (1 - weight ** (i + 1))
    return smoothed


def _read_progress(path: Path) -> dict[str, list[str]]:
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))
    keys = list(rows[0]) if rows else []
    return {key: [row.get(key) or "" for row in rows] for key in keys}


def learning_curve(
    run: ZooRun,
    key: str = "meta/post_adaptation_return",
    x_key: str = "time/total_timesteps",
    source: str = "progress",
    adapt_steps: int | None = None,
    metric: str = "return",
) -> tuple[np.ndarray, np.ndarray]:
    """One run's curve: ``key`` of ``progress.csv`` against ``x_key`` (``source="progress"``), or the meta-test
    ``metric`` after ``adapt_steps`` steps (default: the most) of ``evaluations.npz`` against timesteps (``source="eval"``)."""
    if source == "eval":
        path = run.folder / "evaluations.npz"
        if not path.is_file():
            raise ZooUsageError(f"{path} does not exist (train with --eval-freq to write it).")
        try:
            with np.load(path, allow_pickle=False) as data:  # numbers only: an object array (a pickle) is refused
                steps = [int(k) for k in data["adapt_steps"]]
                k = steps[-1] if adapt_steps is None else adapt_steps
                if k not in steps:
                    raise ZooUsageError(f"{path} has the adaptation steps {steps}, not {k}.")
                values = data["returns" if metric == "return" else "success"][:, steps.index(k)]
                return data["timesteps"].astype(np.float64), values.mean(axis=-1)
        except ZooUsageError:
            raise
        except (ValueError, KeyError, IndexError, OSError, zipfile.BadZipFile) as error:
            raise ZooUsageError(
                f"{path} is not an evaluations file of the meta-test protocol ({type(error).__name__}: {error})."
            ) from error
    if source != "progress":
        raise ZooUsageError(f"unknown source {source!r}: accepted values are 'progress' and 'eval'.")
    path = run.folder / "progress.csv"
    if not path.is_file():
        raise ZooUsageError(f"{path} does not exist.")
    columns = _read_progress(path)
    for name in (key, x_key):
        if name not in columns:
            raise ZooUsageError(f"{path} has no column {name!r}; its columns: {', '.join(columns)}.")
    pairs = [(float(x), float(y)) for x, y in zip(columns[x_key], columns[key]) if x != "" and y != ""]
    if not pairs:
        raise ZooUsageError(f"{path} has no rows with both {x_key!r} and {key!r}.")
    xs, ys = zip(*pairs)
    return np.array(xs), np.array(ys)
