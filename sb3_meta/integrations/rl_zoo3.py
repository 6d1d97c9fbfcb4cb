"""Train sb3_meta's algorithms with rl-baselines3-zoo (``python -m sb3_meta train ...``).

:func:`register_algorithms` adds sb3_meta's algorithm keys to ``rl_zoo3.ALGOS`` (the one dict that
``rl_zoo3.train`` and ``rl_zoo3.exp_manager`` share) and its Optuna samplers to
``rl_zoo3.hyperparams_opt``; :func:`train` checks the command line, then runs the zoo's own
``rl_zoo3.train.train()`` with :class:`MetaExperimentManager` in place of its ``ExperimentManager``, so
every zoo flag keeps its meaning (``-n``, ``--seed``, ``-f``, ``--tensorboard-log``, ``--eval-freq``,
``--save-freq``, ``-P``, ``--num-threads``, ``-params``, ``-optimize``...).

What :class:`MetaExperimentManager` changes, for sb3_meta's algorithms only (the zoo's own algorithms run
unchanged):

* **Environments.** The zoo would make ``n_envs`` ``gym.make`` envs, each in a ``Monitor``, inside a
  ``DummyVecEnv``; the meta-algorithm would then wrap that VecEnv into a ``TaskVecEnv``. Here the VecEnv is
  built the same way (``spec.make`` of the env id, the YAML's ``env_wrapper`` around each sub-env,
  ``--vec-env dummy|subproc``), except that a family with a native VecEnv (Navigation2D) uses it when
  ``--vec-env`` is ``dummy`` and there is no ``env_wrapper``. Then ``vec_env_wrapper``, then ``VecNormalize``
  (``normalize``), and on top one :class:`~sb3_meta.vec_env.TaskVecEnv`: it assigns the tasks and is the
  ``VecMonitor`` (``<run>/monitor.csv``), so there is no per-sub-env ``Monitor``.
* **Evaluation.** ``--eval-freq N`` runs the meta-test protocol (:class:`MetaZooEvalCallback`, a
  :class:`~sb3_meta.common.callbacks.MetaEvalCallback`) at the first meta-iteration boundary after every
  ``N`` env steps, instead of the zoo's ``EvalCallback`` (which would score the meta-policy without
  adaptation): ``--eval-episodes`` held-out test tasks, return and success before adaptation and after each
  of the model's ``inner_steps`` steps; ``best_model.zip`` keeps the best return after the last step,
  ``evaluations.npz`` holds every evaluation. ``--n-eval-envs`` sets the evaluation env's sub-envs when above
  1, otherwise it has as many as the training env.
* **Logs.** A ``progress.csv`` in the run folder (one row per meta-iteration: ``meta/pre_adaptation_return``,
  ``meta/post_adaptation_return``, success rates, timings...), next to stdout and TensorBoard.
* **Hyperparameter search.** ``-optimize`` samples with :data:`HYPERPARAMS_SAMPLER` and scores a trial by the
  return after adaptation on held-out tasks (reported to the pruner at every evaluation).
* **Schedules.** Only ``learning_rate`` goes through the zoo's schedule handling (``lin_<value>`` strings);
  ``clip_range`` stays a number, as MetaPPO takes it.

The zoo's other keys work as usual: ``n_timesteps`` (env steps, pre- and post-adaptation; training runs
whole meta-iterations, so it may overshoot by less than one), ``n_envs``, ``policy``, ``policy_kwargs``
(a string is evaluated with ``nn`` in scope), ``env_kwargs``, ``normalize``, ``callback``, ``frame_stack``.
Every other key goes to the algorithm's constructor; :func:`check_hyperparameters` rejects a key it does
not accept before anything is built.

Requires ``pip install sb3_meta[zoo]`` (rl_zoo3, pyyaml, optuna).
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import importlib
import inspect
import os
import pickle
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

try:
    import optuna
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.train
    import rl_zoo3.utils
    import yaml
    from huggingface_sb3 import EnvironmentName
    from rl_zoo3.exp_manager import ExperimentManager
except ImportError as error:  # pragma: no cover - depends on the installed extras
    raise ImportError(
        "sb3_meta's rl-baselines3-zoo integration needs rl_zoo3, pyyaml and optuna: `pip install sb3_meta[zoo]`."
    ) from error

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import make_output_format
from stable_baselines3.common.utils import configure_logger
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize, sync_envs_normalization
from torch import nn

from sb3_meta.common.callbacks import MetaEvalCallback
from sb3_meta.common.io import atomic_open
from sb3_meta.common.tasks import is_meta_env
from sb3_meta.envs.registration import register_envs
from sb3_meta.maml import MetaPPO, MetaTRPO
from sb3_meta.vec_env import TaskVecEnv
from sb3_meta.vec_env.make import NATIVE_VEC_ENVS

__all__ = [
    "HYPERPARAMS_CONVERTER",
    "HYPERPARAMS_SAMPLER",
    "ZOO_ALGOS",
    "ZOO_KEYS",
    "MetaExperimentManager",
    "MetaTrialEvalCallback",
    "MetaZooEvalCallback",
    "ZooRun",
    "ZooUsageError",
    "check_hyperparameters",
    "default_config_path",
    "exponential_smoothing",
    "find_run_folders",
    "learning_curve",
    "load_zoo_run",
    "make_zoo_meta_env",
    "read_config_block",
    "register_algorithms",
    "run_folder",
    "train",
]

#: sb3_meta's algorithm keys. ANIL is MetaTRPO / MetaPPO with ``adapt: head``, which every block of
#: ``anil_trpo.yml`` / ``anil_ppo.yml`` sets; the saved models are MetaTRPO / MetaPPO models.
ZOO_ALGOS: dict[str, type[BaseAlgorithm]] = {
    "meta_trpo": MetaTRPO,
    "meta_ppo": MetaPPO,
    "anil_trpo": MetaTRPO,
    "anil_ppo": MetaPPO,
}

#: Keys the zoo consumes itself (everything else in a YAML block goes to the algorithm's constructor).
ZOO_KEYS: frozenset[str] = frozenset(
    {
        "n_timesteps",
        "n_envs",
        "normalize",
        "env_kwargs",
        "env_wrapper",
        "vec_env_wrapper",
        "callback",
        "frame_stack",
        "monitor_kwargs",
        "noise_type",
        "noise_std",
    }
)
#: Constructor arguments the zoo passes from its command line: a YAML block must not set them.
_ZOO_SUPPLIED: dict[str, str] = {
    "env": "--env",
    "seed": "--seed",
    "verbose": "--verbose",
    "device": "--device",
    "tensorboard_log": "--tensorboard-log",
}

_SOURCE_CHECKOUT_CONFIGS = Path(__file__).resolve().parents[2] / "zoo_configs"


class ZooUsageError(ValueError):
    """Bad input to the zoo command line: the message is one line naming the problem and the accepted values."""


# Algorithms and their Optuna samplers
def _mql_class() -> type[BaseAlgorithm] | None:
    """MQL when its module imports (it is optional while being written)."""
    try:
        from sb3_meta.mql import MQL
    except ImportError:
        return None
    return MQL


def meta_algorithms() -> dict[str, type[BaseAlgorithm]]:
    """sb3_meta's algorithm keys and classes (``mql`` when :mod:`sb3_meta.mql` imports)."""
    algos = dict(ZOO_ALGOS)
    mql = _mql_class()
    if mql is not None:
        algos["mql"] = mql
    return algos


_NET_ARCH = {"small": [64, 64], "medium": [100, 100], "big": [256, 256]}
_ACTIVATION = {"tanh": nn.Tanh, "relu": nn.ReLU}


def _suggest_maml(trial: optuna.Trial) -> dict[str, Any]:
    # The meta-batch (tasks x episodes) is left to the YAML: it sets the cost of an iteration.
    return {
        "inner_lr": trial.suggest_float("inner_lr", 1e-3, 1.0, log=True),
        "inner_steps": trial.suggest_int("inner_steps", 1, 3),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-3, 0.1, log=True),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.97, 1.0]),
        "net_arch": trial.suggest_categorical("net_arch", list(_NET_ARCH)),
        "activation_fn": trial.suggest_categorical("activation_fn", list(_ACTIVATION)),
    }


def convert_maml_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """Optuna's sampled values -> constructor arguments (also used by ``--trial-id``)."""
    hyperparams = dict(params)
    hyperparams["gamma"] = 1 - hyperparams.pop("one_minus_gamma")
    net_arch = _NET_ARCH[hyperparams.pop("net_arch")]
    activation_fn = _ACTIVATION[hyperparams.pop("activation_fn")]
    return {"policy_kwargs": {"net_arch": net_arch, "activation_fn": activation_fn}, **hyperparams}


def sample_meta_trpo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Optuna sampler for MetaTRPO (MAML / ANIL): inner step, inner steps, KL bound, γ, λ, network."""
    params = _suggest_maml(trial)
    params["target_kl"] = trial.suggest_float("target_kl", 1e-3, 0.05, log=True)
    return convert_maml_params(params)


def sample_meta_ppo_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """Optuna sampler for MetaPPO (MAML / ANIL): MetaTRPO's, with Adam's step, epochs and clipping for the KL bound."""
    params = _suggest_maml(trial)
    params["learning_rate"] = trial.suggest_float("learning_rate", 1e-5, 1e-2, log=True)
    params["n_epochs"] = trial.suggest_int("n_epochs", 1, 10)
    params["clip_range"] = trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3])
    return convert_maml_params(params)


#: Optuna samplers of sb3_meta's keys (``-optimize``), in ``rl_zoo3.hyperparams_opt``'s signature.
HYPERPARAMS_SAMPLER: dict[str, Callable[..., dict[str, Any]]] = {
    "meta_trpo": sample_meta_trpo_params,
    "anil_trpo": sample_meta_trpo_params,
    "meta_ppo": sample_meta_ppo_params,
    "anil_ppo": sample_meta_ppo_params,
}
#: Sampled values -> hyperparameters (``--storage ... --study-name ... --trial-id``).
HYPERPARAMS_CONVERTER: dict[str, Callable[[Mapping[str, Any]], dict[str, Any]]] = {
    key: convert_maml_params for key in HYPERPARAMS_SAMPLER
}


def register_algorithms() -> dict[str, type[BaseAlgorithm]]:
    """Add sb3_meta's algorithms to ``rl_zoo3.ALGOS`` and their samplers to ``rl_zoo3.hyperparams_opt``; register the env ids.

    Idempotent. MQL's key uses the zoo's TD3 sampler (MQL is a TD3 subclass).

    :return: the keys added, with their classes
    """
    register_envs()
    algos = meta_algorithms()
    rl_zoo3.utils.ALGOS.update(algos)  # the same dict object as rl_zoo3.train.ALGOS and rl_zoo3.exp_manager.ALGOS
    rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER.update(HYPERPARAMS_SAMPLER)
    rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER.update(HYPERPARAMS_CONVERTER)
    if "mql" in algos:
        rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER["mql"] = rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER["td3"]
        rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER["mql"] = rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER["td3"]
    return algos


def is_meta_algorithm(algo: str) -> bool:
    """Whether ``algo`` is one of sb3_meta's keys (they get :class:`MetaExperimentManager`'s env and evaluation)."""
    return algo in meta_algorithms()


# Configs and their checks
def default_config_path(algo: str) -> Path | None:
    """``zoo_configs/<algo>.yml`` in the current folder, else in the source checkout sb3_meta was imported from, else None."""
    for folder in (Path.cwd() / "zoo_configs", _SOURCE_CHECKOUT_CONFIGS):
        path = folder / f"{algo}.yml"
        if path.is_file():
            return path
    return None


def _load_config_file(config: str | Path) -> dict[str, Any]:
    config = str(config)
    if config.endswith((".yml", ".yaml")):
        if not os.path.isfile(config):
            raise ZooUsageError(f"hyperparameter file {config} does not exist.")
        with open(config) as file:
            try:
                data = yaml.safe_load(file)
            except yaml.YAMLError as error:
                raise ZooUsageError(f"{config} is not valid YAML: {' '.join(str(error).split())}") from error
    elif config.endswith(".py"):
        if not os.path.isfile(config):
            raise ZooUsageError(f"hyperparameter file {config} does not exist.")
        namespace: dict[str, Any] = {}
        exec(Path(config).read_text(), namespace)  # the zoo reads .py configs the same way
        data = namespace.get("hyperparams")
    else:
        data = importlib.import_module(config).hyperparams
    if not isinstance(data, dict):
        raise ZooUsageError(f"{config} holds no hyperparameter blocks (expected a mapping of env ids to settings).")
    return data


def read_config_block(config: str | Path, env_id: str) -> dict[str, Any]:
    """The block of ``env_id`` (or ``default``) in a zoo hyperparameter file, as a new dict."""
    data = _load_config_file(config)
    block = data.get(env_id, data.get("default"))
    if block is None:
        blocks = sorted(str(key) for key in data)
        shown = ", ".join(blocks[:30]) + (f" (and {len(blocks) - 30} more)" if len(blocks) > 30 else "")
        raise ZooUsageError(f"{config} has no block for {env_id!r} (nor 'default'); its blocks: {shown}.")
    if not isinstance(block, dict):
        raise ZooUsageError(f"{config}: the block of {env_id!r} is not a mapping of hyperparameters.")
    return dict(block)


def constructor_parameters(algo_class: type) -> set[str]:
    """The keyword arguments ``algo_class(...)`` accepts, following ``**kwargs`` up the class hierarchy."""
    names: set[str] = set()
    for cls in algo_class.__mro__:
        if "__init__" not in vars(cls):
            continue
        parameters = inspect.signature(cls.__init__).parameters.values()  # type: ignore[misc]
        names |= {
            p.name
            for p in parameters
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self" and not p.name.startswith("_")
        }
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            break
    return names


def check_hyperparameters(algo: str, hyperparams: Mapping[str, Any], where: str = "", n_timesteps_given: bool = False) -> None:
    """Raise :class:`ZooUsageError` if a key is neither one of the zoo's nor accepted by ``algo``'s constructor.

    :param algo: the algorithm key (``rl_zoo3.ALGOS``)
    :param hyperparams: the block, with the command line's ``-params`` applied
    :param where: names the file and block in the message
    :param n_timesteps_given: ``-n`` was given (then the block need not set ``n_timesteps``)
    """
    algo_class = meta_algorithms().get(algo) or rl_zoo3.utils.ALGOS[algo]
    accepted = constructor_parameters(algo_class) - set(_ZOO_SUPPLIED)
    prefix = f"{where}: " if where else ""
    for key in hyperparams:
        if key in _ZOO_SUPPLIED:
            raise ZooUsageError(
                f"{prefix}{key!r} is set by the zoo's command line ({_ZOO_SUPPLIED[key]}), not in a hyperparameter block."
            )
        if key not in accepted and key not in ZOO_KEYS:
            raise ZooUsageError(
                f"{prefix}{algo_class.__name__} ({algo}) does not accept {key!r}; accepted keys: "
                f"{', '.join(sorted(accepted))}; the zoo's own keys: {', '.join(sorted(ZOO_KEYS))}."
            )
    missing = [key for key in ("policy", "n_timesteps") if key not in hyperparams]
    if n_timesteps_given and "n_timesteps" in missing:
        missing.remove("n_timesteps")
    if missing:
        raise ZooUsageError(f"{prefix}the block does not set {', '.join(missing)} (every block needs policy and n_timesteps).")


def _env_ids_hint() -> str:
    ids = sorted(i for i in gym.registry if i.startswith("sb3_meta/") and not i.startswith(("sb3_meta/ML1-", "sb3_meta/MT1-")))
    return (
        ", ".join(ids) + ", and sb3_meta/ML1-<task>, sb3_meta/MT1-<task> for MetaWorld's v3 tasks (e.g. sb3_meta/ML1-push-v3)"
    )


def check_env_id(env_id: str | None, algo: str) -> str:
    """Raise :class:`ZooUsageError` unless ``env_id`` is registered (and, for sb3_meta's algorithms, a task distribution)."""
    register_envs()
    if not env_id:
        raise ZooUsageError(f"--env is required; sb3_meta's env ids: {_env_ids_hint()}.")
    if env_id not in gym.registry:
        close = difflib.get_close_matches(env_id, list(gym.registry), n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ZooUsageError(f"unknown env id {env_id!r}{hint}; sb3_meta's env ids: {_env_ids_hint()}.")
    if is_meta_algorithm(algo) and not env_id.startswith("sb3_meta/"):
        env = gym.make(env_id)
        try:
            if not is_meta_env(env.unwrapped):
                raise ZooUsageError(
                    f"{env_id} is not a task distribution (MetaEnv: sample_tasks, set_task, get_task), which {algo} needs; "
                    f"sb3_meta's env ids: {_env_ids_hint()}."
                )
        finally:
            env.close()
    return env_id


def check_algo(algo: str | None) -> str:
    """Raise :class:`ZooUsageError` unless ``algo`` is a key of ``rl_zoo3.ALGOS`` (with sb3_meta's registered)."""
    register_algorithms()
    ours = list(meta_algorithms())
    if algo in rl_zoo3.utils.ALGOS:
        return algo  # type: ignore[return-value]
    zoo = [key for key in rl_zoo3.utils.ALGOS if key not in ours]
    problem = "--algo is required" if not algo else f"unknown algorithm {algo!r}"
    raise ZooUsageError(f"{problem}; sb3_meta's algorithms: {', '.join(ours)} (rl_zoo3's own: {', '.join(zoo)}).")


# Environments
def _load_entry_point(entry_point: str) -> Any:
    module_name, attr = entry_point.split(":")
    return getattr(importlib.import_module(module_name), attr)


def make_zoo_meta_env(
    env_id: str,
    n_envs: int,
    split: str = "train",
    seed: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    vec_env_class: type[VecEnv] = DummyVecEnv,
    vec_env_kwargs: Mapping[str, Any] | None = None,
    env_wrapper: Callable[[gym.Env], gym.Env] | None = None,
    vec_env_wrapper: Callable[[VecEnv], VecEnv] | None = None,
    normalize: Callable[[VecEnv], VecEnv] | None = None,
    monitor_filename: str | None = None,
) -> VecEnv:
    """The env an sb3_meta algorithm trains on under the zoo: sub-envs -> wrappers -> TaskVecEnv -> VecNormalize.

    SB3's order: the monitor (here the TaskVecEnv, which records episodes per task) sits below the
    normalization, so that returns and task tags are those of the sub-envs.

    :param env_id: a registered task-family id
    :param n_envs: sub-environments
    :param split: the split the TaskVecEnv samples from
    :param seed: seeds the sub-envs' resets and the task sampler
    :param env_kwargs: the env's constructor arguments
    :param vec_env_class: ``DummyVecEnv`` (then a family's native VecEnv is used when there is one and no
        ``env_wrapper``) or ``SubprocVecEnv``
    :param vec_env_kwargs: passed to ``vec_env_class``
    :param env_wrapper: wraps each sub-env (the YAML's ``env_wrapper``)
    :param vec_env_wrapper: wraps the VecEnv (the YAML's ``vec_env_wrapper``)
    :param normalize: wraps the VecEnv in ``VecNormalize`` (or loads its statistics)
    :param monitor_filename: the TaskVecEnv's ``VecMonitor`` CSV (a folder gets ``monitor.csv``), ``None`` for none
    """
    register_envs()
    env_kwargs = dict(env_kwargs or {})
    venv: VecEnv
    native = NATIVE_VEC_ENVS.get(env_id)
    if native is not None and env_wrapper is None and vec_env_class is DummyVecEnv:
        venv = _load_entry_point(native)(n_envs=n_envs, **env_kwargs)
    else:
        spec = gym.spec(env_id)

        # ``spec.make`` imports the entry point itself, so SubprocVecEnv workers need no registration.
        def make_env() -> gym.Env:
            env = spec.make(**env_kwargs)
            return env_wrapper(env) if env_wrapper is not None else env

        venv = vec_env_class([make_env for _ in range(n_envs)], **dict(vec_env_kwargs or {}))  # type: ignore[call-arg, arg-type]
    if seed is not None:
        venv.seed(seed)
    if vec_env_wrapper is not None:
        venv = vec_env_wrapper(venv)
    env = TaskVecEnv(venv, split=split, seed=seed, filename=monitor_filename)
    env.set_tasks(env.sample_tasks(n_envs))
    env.reset()
    return env if normalize is None else normalize(env)


def save_vec_normalize(vec_normalize: VecNormalize, path: str) -> None:
    """``VecNormalize.save`` (a pickle ``VecNormalize.load`` reads), written atomically."""
    with atomic_open(path) as file:
        pickle.dump(vec_normalize, file)


# Callbacks
class MetaZooEvalCallback(MetaEvalCallback):
    """:class:`~sb3_meta.common.callbacks.MetaEvalCallback` on the zoo's clock: every ``eval_freq_timesteps`` env steps.

    An evaluation runs at the first meta-iteration boundary after each multiple of ``eval_freq_timesteps``
    and at the end of training (once, however often ``on_training_end`` is called). Before each one the
    evaluation env gets the training env's ``VecNormalize`` statistics; when the best return improves,
    they are saved to ``vec_normalize_path`` (as the zoo saves them next to ``best_model.zip``).

    :param eval_env: the evaluation env (test split)
    :param eval_freq_timesteps: env steps between evaluations
    :param n_tasks: held-out tasks per evaluation
    :param adapt_steps: numbers of inner steps to report (default: 0 to the model's ``inner_steps``)
    :param best_model_save_path: folder of ``best_model.zip``
    :param log_path: folder of ``evaluations.npz``
    :param vec_normalize_path: folder of ``vecnormalize.pkl``
    :param seed: seeds the task draw (the same tasks at every evaluation)
    :param verbose: 1 prints each evaluation's table
    """

    def __init__(
        self,
        eval_env: TaskVecEnv,
        eval_freq_timesteps: int,
        n_tasks: int = 5,
        adapt_steps: Sequence[int] | None = None,
        best_model_save_path: str | None = None,
        log_path: str | None = None,
        vec_normalize_path: str | None = None,
        seed: int | None = 0,
        verbose: int = 1,
    ) -> None:
        if eval_freq_timesteps < 1:
            raise ValueError(f"eval_freq_timesteps must be at least 1, got {eval_freq_timesteps}.")
        super().__init__(
            eval_env,
            split="test",
            n_tasks=n_tasks,
            adapt_steps=tuple(adapt_steps) if adapt_steps is not None else (0, 1),
            eval_freq=1,
            seed=seed,
            best_model_save_path=best_model_save_path,
            log_path=log_path,
            verbose=verbose,
        )
        self.eval_freq_timesteps = eval_freq_timesteps
        self.vec_normalize_path = vec_normalize_path
        self._default_steps = adapt_steps is None
        self._next_evaluation = eval_freq_timesteps
        self._evaluated_at: int | None = None

    def _init_callback(self) -> None:
        if self._default_steps:
            self.adapt_steps = tuple(range(int(getattr(self.model, "inner_steps", 1)) + 1))

    def _on_rollout_start(self) -> None:
        if self.num_timesteps >= self._next_evaluation:
            self.evaluate()
            self._next_evaluation = (self.num_timesteps // self.eval_freq_timesteps + 1) * self.eval_freq_timesteps

    def _on_training_end(self) -> None:
        if self._evaluated_at != self.num_timesteps:
            self.evaluate()
            self.logger.dump(self.num_timesteps)  # training has dumped its last iteration: write this evaluation too

    def evaluate(self) -> Any:
        if self.eval_env is not None and self.model.get_vec_normalize_env() is not None:
            sync_envs_normalization(self.training_env, self.eval_env)
        best = self.best_return
        result = super().evaluate()
        self._evaluated_at = self.num_timesteps
        vec_normalize = self.model.get_vec_normalize_env()
        if self.best_return > best and vec_normalize is not None and self.vec_normalize_path is not None:
            save_vec_normalize(vec_normalize, os.path.join(self.vec_normalize_path, "vecnormalize.pkl"))
        return result


class MetaTrialEvalCallback(MetaZooEvalCallback):
    """Reports the return after adaptation to an Optuna trial at every evaluation; stops training once pruned.

    :param trial: the Optuna trial
    :param kwargs: see :class:`MetaZooEvalCallback`
    """

    def __init__(self, eval_env: TaskVecEnv, trial: optuna.Trial, eval_freq_timesteps: int, **kwargs: Any) -> None:
        kwargs.setdefault("verbose", 0)
        super().__init__(eval_env, eval_freq_timesteps, **kwargs)
        self.trial = trial
        self.eval_idx = 0
        self.is_pruned = False
        self.last_return = -np.inf

    def _on_step(self) -> bool:
        return not self.is_pruned

    def evaluate(self) -> Any:
        result = super().evaluate()
        self.last_return = result.mean_return(result.adapt_steps[-1])
        if not self.is_pruned:
            self.eval_idx += 1
            self.trial.report(self.last_return, self.eval_idx)
            self.is_pruned = self.trial.should_prune()
        return result


# The experiment manager
class MetaExperimentManager(ExperimentManager):
    """rl_zoo3's ``ExperimentManager``, with sb3_meta's env, evaluation, CSV log and trial objective for its algorithms.

    See the module docstring; for the zoo's own algorithms every method is the zoo's.
    """

    @property
    def is_meta(self) -> bool:
        """Whether this run trains one of sb3_meta's algorithms."""
        return is_meta_algorithm(self.algo)

    def _preprocess_schedules(self, hyperparams: dict[str, Any]) -> dict[str, Any]:  # type: ignore[override]
        if not self.is_meta:
            return ExperimentManager._preprocess_schedules(hyperparams)
        numbers = {key: hyperparams.pop(key) for key in ("clip_range",) if key in hyperparams}
        hyperparams = ExperimentManager._preprocess_schedules(hyperparams)
        hyperparams.update(numbers)
        return hyperparams

    def _normalizer(self, eval_env: bool) -> Callable[[VecEnv], VecEnv] | None:
        stats = os.path.join(os.path.dirname(self.trained_agent), self.env_name, "vecnormalize.pkl")
        if not self.normalize and not os.path.exists(stats):
            return None
        return lambda venv: self._maybe_normalize(venv, eval_env)

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        if not self.is_meta:
            return super().create_envs(n_envs, eval_env, no_log)
        log_dir = None if eval_env or no_log else self.save_path
        return make_zoo_meta_env(
            self.env_name.gym_id,
            n_envs,
            split="test" if eval_env else "train",
            seed=self.seed,
            env_kwargs=self.eval_env_kwargs if eval_env else self.env_kwargs,
            vec_env_class=self.vec_env_class,  # type: ignore[arg-type]
            vec_env_kwargs=self.vec_env_kwargs,
            env_wrapper=self.env_wrapper,
            vec_env_wrapper=self.vec_env_wrapper,
            normalize=self._normalizer(eval_env),
            monitor_filename=log_dir,
        )

    def setup_experiment(self) -> Any:
        """The zoo's set-up; a hyperparameter or env argument the constructors reject becomes a :class:`ZooUsageError`."""
        try:
            return super().setup_experiment()
        except (ValueError, TypeError, KeyError) as error:
            if isinstance(error, ZooUsageError):
                raise
            raise _constructor_error(error, f"{self.algo} on {self.env_name.gym_id} could not be set up") from error

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> BaseAlgorithm:
        # SB3's load sets every keyword as an attribute: `adapt` would shadow the model's adapt() method.
        adapt = hyperparams.pop("adapt", None) if self.is_meta else None
        model = super()._load_pretrained_agent(hyperparams, env)
        if adapt is not None and getattr(model, "adapt_mode", adapt) != adapt:
            raise ZooUsageError(
                f"{self.trained_agent} adapts {model.adapt_mode!r} parameters, the hyperparameters say adapt={adapt!r}: "  # type: ignore[attr-defined]
                "a model keeps what it adapts when training continues."
            )
        return model

    def save_trained_model(self, model: BaseAlgorithm) -> None:
        """The zoo's save (the model and replay buffer are saved atomically by sb3_meta), with the ``VecNormalize``
        statistics written atomically too."""
        normalize, self.normalize = self.normalize, False
        try:
            super().save_trained_model(model)
        finally:
            self.normalize = normalize
        vec_normalize = model.get_vec_normalize_env()
        if normalize and vec_normalize is not None:
            save_vec_normalize(vec_normalize, os.path.join(self.params_path, "vecnormalize.pkl"))

    @property
    def n_meta_eval_envs(self) -> int:
        """Sub-envs of the evaluation env: ``--n-eval-envs`` when above 1, else as many as the training env."""
        return self.n_eval_envs if self.n_eval_envs > 1 else self.n_envs

    def create_callbacks(self) -> None:
        if not self.is_meta:
            super().create_callbacks()
            return
        eval_freq, self.eval_freq = self.eval_freq, -1
        super().create_callbacks()  # progress bar and checkpoints, as the zoo makes them
        self.eval_freq = eval_freq
        if self.eval_freq > 0 and not self.optimize_hyperparameters:
            if self.verbose > 0:
                print("Creating the meta-test environment (test split)")
            self.callbacks.append(
                MetaZooEvalCallback(
                    self.create_envs(self.n_meta_eval_envs, eval_env=True),  # type: ignore[arg-type]
                    eval_freq_timesteps=self.eval_freq,
                    n_tasks=self.n_eval_episodes,
                    best_model_save_path=self.save_path,
                    log_path=self.save_path,
                    vec_normalize_path=self.params_path,
                    verbose=self.verbose,
                )
            )

    def learn(self, model: BaseAlgorithm) -> None:
        if self.is_meta:
            logger = configure_logger(model.verbose, model.tensorboard_log, type(model).__name__)
            logger.output_formats.append(make_output_format("csv", self.save_path))
            model.set_logger(logger)
        super().learn(model)

    def objective(self, trial: optuna.Trial) -> float:
        if not self.is_meta:
            return super().objective(trial)
        kwargs = self._hyperparams.copy()
        additional_args = {"using_her_replay_buffer": False, "her_kwargs": {}}  # what the zoo's own samplers read
        sampled = rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER[self.algo](trial, self.n_actions, self.n_envs, additional_args)
        kwargs.update(sampled)
        if "policy_kwargs" in sampled and isinstance(self._hyperparams.get("policy_kwargs"), dict):
            kwargs["policy_kwargs"] = {**self._hyperparams["policy_kwargs"], **sampled["policy_kwargs"]}
        env = self.create_envs(self.n_envs, no_log=True)
        model = rl_zoo3.utils.ALGOS[self.algo](
            env=env,
            tensorboard_log=None,
            seed=None,
            verbose=self.verbose if self.verbose >= 2 else 0,
            device=self.device,
            **kwargs,
        )
        eval_env = self.create_envs(self.n_meta_eval_envs, eval_env=True)
        n_evaluations = max(int(self.n_evaluations or 1), 1)
        path = (
            None if self.optimization_log_path is None else os.path.join(self.optimization_log_path, f"trial_{trial.number}")
        )
        evaluation = MetaTrialEvalCallback(
            eval_env,  # type: ignore[arg-type]
            trial,
            eval_freq_timesteps=max(self.n_timesteps // n_evaluations, 1),
            n_tasks=self.n_eval_episodes,
            best_model_save_path=path,
            log_path=path,
        )
        callbacks: list[BaseCallback] = [*rl_zoo3.utils.get_callback_list({"callback": self.specified_callbacks}), evaluation]
        try:
            model.learn(self.n_timesteps, callback=callbacks)
        except (AssertionError, ValueError) as error:
            print(f"{error}\n============\nSampled hyperparameters: {sampled}")
            raise optuna.exceptions.TrialPruned() from error
        finally:
            env.close()
            eval_env.close()
        if evaluation.is_pruned:
            raise optuna.exceptions.TrialPruned()
        return float(evaluation.last_return)


# The command line
def _train_arguments(argv: Sequence[str]) -> argparse.Namespace:
    """The zoo flags :func:`train` checks before handing ``argv`` to ``rl_zoo3.train``."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo")
    parser.add_argument("--env")
    parser.add_argument("-conf", "--conf-file")
    parser.add_argument("-params", "--hyperparams", nargs="+", action=rl_zoo3.utils.StoreDict)
    parser.add_argument("-n", "--n-timesteps", type=int, default=-1)
    parser.add_argument("-i", "--trained-agent", default="")
    parser.add_argument("--gym-packages", nargs="+", default=[])
    parser.add_argument("-h", "--help", action="store_true")
    args, _ = parser.parse_known_args(list(argv))
    return args


@contextlib.contextmanager
def _zoo_running(argv: Sequence[str]) -> Iterator[None]:
    original_argv, original_manager = sys.argv, rl_zoo3.train.ExperimentManager
    sys.argv = ["python -m sb3_meta train", *argv]
    rl_zoo3.train.ExperimentManager = MetaExperimentManager  # type: ignore[misc]
    try:
        yield
    finally:
        sys.argv = original_argv
        rl_zoo3.train.ExperimentManager = original_manager  # type: ignore[misc]


def train(argv: Sequence[str]) -> None:
    """``python -m sb3_meta train ...``: check the input, then run ``rl_zoo3.train.train()`` with sb3_meta registered.

    Without ``-conf``, the hyperparameters of sb3_meta's algorithms come from ``zoo_configs/<algo>.yml``
    (:func:`default_config_path`), those of the zoo's own algorithms from the zoo's files.

    :param argv: the zoo's command line (``--algo meta_trpo --env sb3_meta/Navigation2D-v0 -n 10000 ...``)
    :raises ZooUsageError: unknown algorithm or env id, missing hyperparameter file or block, a key the
        algorithm does not accept, a missing ``--trained-agent``
    """
    argv = list(argv)
    args = _train_arguments(argv)
    if args.n_timesteps == 0 or args.n_timesteps < -1:
        raise ZooUsageError(f"-n/--n-timesteps must be a positive number of env steps, got {args.n_timesteps}.")
    if args.help:
        register_algorithms()
        with _zoo_running(["--help"]):
            rl_zoo3.train.train()
        return
    for module in args.gym_packages:
        importlib.import_module(module)
    algo = check_algo(args.algo)
    env_id = check_env_id(args.env, algo)
    config: str | Path | None = args.conf_file
    if config is None and is_meta_algorithm(algo):
        config = default_config_path(algo)
        if config is None:
            raise ZooUsageError(
                f"no hyperparameter file for {algo}: looked for zoo_configs/{algo}.yml in {Path.cwd()} and "
                f"{_SOURCE_CHECKOUT_CONFIGS.parent}; pass one with -conf FILE."
            )
        argv += ["--conf-file", str(config)]
    elif config is None:  # the zoo's own algorithm: its own file, checked the same way when it has one
        zoo_file = Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"
        config = zoo_file if zoo_file.is_file() else None
    if config is not None:
        hyperparams = read_config_block(config, env_id)
        hyperparams.update(args.hyperparams or {})
        check_hyperparameters(algo, hyperparams, f"{config} [{env_id}]", n_timesteps_given=args.n_timesteps > 0)
    if args.trained_agent and not (args.trained_agent.endswith(".zip") and os.path.isfile(args.trained_agent)):
        raise ZooUsageError(f"--trained-agent {args.trained_agent} is not a saved model (.zip file).")
    with _zoo_running(argv):
        rl_zoo3.train.train()


def _constructor_error(error: Exception, what: str) -> ZooUsageError:
    return ZooUsageError(f"{what}: {type(error).__name__}: {error}")


# Reading a run back
class _RunLoader(yaml.SafeLoader):
    """Reads the zoo's ``config.yml`` / ``args.yml`` (``yaml.dump`` of OrderedDicts) without executing anything.

    ``OrderedDict`` becomes a dict, ``!!python/name:`` tags are imported (a class or function named in a
    ``-params`` value); any other Python object is replaced by its tag.
    """


def _construct_ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
    items = loader.construct_sequence(node, deep=True)  # type: ignore[arg-type]
    return dict(items[0]) if items else {}


def _construct_python_tag(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> Any:
    if node.tag.startswith("tag:yaml.org,2002:python/name:"):
        with contextlib.suppress(ImportError, AttributeError, ValueError):
            module, _, name = suffix.rpartition(".")
            return getattr(importlib.import_module(module), name)
    return f"<{node.tag}>"


_RunLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _construct_ordered_dict)
_RunLoader.add_multi_constructor("tag:yaml.org,2002:python/", _construct_python_tag)


def _read_run_yaml(path: Path) -> dict[str, Any]:
    with open(path) as file:
        data = yaml.load(file, Loader=_RunLoader)  # a SafeLoader subclass
    return dict(data or {})


class ZooRun:
    """A run folder the zoo wrote (``<log folder>/<algo>/<env name>_<id>``): its settings and saved models.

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
        self.args = _read_run_yaml(args_files[0])
        config = self.params_path / "config.yml"
        self.hyperparams = _read_run_yaml(config) if config.is_file() else {}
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

    def models(self) -> list[Path]:
        """The saved models in the folder."""
        return sorted(self.folder.glob("*.zip"))

    def model_path(self, load_best: bool = False, checkpoint: int | None = None) -> Path:
        """The final model (``<env name>.zip``), ``best_model.zip`` or ``rl_model_<checkpoint>_steps.zip``."""
        if load_best:
            name = "best_model.zip"
        elif checkpoint is not None:
            name = f"rl_model_{checkpoint}_steps.zip"
        else:
            name = f"{self.params_path.name}.zip"
        path = self.folder / name
        if not path.is_file():
            found = ", ".join(p.name for p in self.models()) or "none"
            raise ZooUsageError(f"{path} does not exist; saved models in {self.folder}: {found}.")
        return path

    def make_env(self, n_envs: int | None = None, split: str = "test", seed: int | None = None) -> VecEnv:
        """The training env's construction again (wrappers, saved ``VecNormalize`` statistics) on ``split``."""
        hyperparams = dict(self.hyperparams)
        env_wrapper = rl_zoo3.utils.get_wrapper_class(hyperparams)
        vec_env_wrapper = rl_zoo3.utils.get_wrapper_class(hyperparams, "vec_env_wrapper")
        stats = self.params_path / "vecnormalize.pkl"

        def normalize(venv: VecEnv) -> VecEnv:
            normalized = VecNormalize.load(str(stats), venv)
            normalized.training = False
            normalized.norm_reward = False
            return normalized

        return make_zoo_meta_env(
            self.env_id,
            n_envs or self.n_envs,
            split=split,
            seed=self.seed + 1 if seed is None else seed,
            env_kwargs=self.env_kwargs,
            env_wrapper=env_wrapper,
            vec_env_wrapper=vec_env_wrapper,  # type: ignore[arg-type]
            normalize=normalize if stats.is_file() else None,
        )

    def load_model(
        self, env: VecEnv | None = None, load_best: bool = False, checkpoint: int | None = None, **kwargs: Any
    ) -> Any:
        """Load the run's model with its algorithm's class (and ``replay_buffer.pkl`` when the run saved one)."""
        algos = register_algorithms()
        algo_class = algos.get(self.algo) or rl_zoo3.utils.ALGOS.get(self.algo)
        if algo_class is None:
            raise ZooUsageError(f"{self.folder} was trained with {self.algo!r}, which is not available here.")
        model = algo_class.load(str(self.model_path(load_best, checkpoint)), env=env, **kwargs)
        replay_buffer = self.folder / "replay_buffer.pkl"  # written by --save-replay-buffer; MQL adapts with it
        if hasattr(model, "load_replay_buffer") and replay_buffer.is_file():
            model.load_replay_buffer(str(replay_buffer))
        return model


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
    import csv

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
        data = np.load(path)
        steps = [int(k) for k in data["adapt_steps"]]
        k = steps[-1] if adapt_steps is None else adapt_steps
        if k not in steps:
            raise ZooUsageError(f"{path} has the adaptation steps {steps}, not {k}.")
        values = data["returns" if metric == "return" else "success"][:, steps.index(k)]
        return data["timesteps"].astype(np.float64), values.mean(axis=-1)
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
