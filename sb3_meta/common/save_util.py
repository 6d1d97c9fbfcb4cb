"""Save and load for every sb3_meta algorithm: atomic writes, the algorithm's class in the archive, clear errors.

:class:`AtomicSaveLoadMixin` goes before the SB3 base class (``class MQL(AtomicSaveLoadMixin, TD3)``):

- ``save`` and ``save_replay_buffer`` write to a unique temporary file that is renamed into place
  (:func:`~sb3_meta.common.io.atomic_open`), so a crash leaves the previous file whole, and two
  processes saving to one path never mix their bytes;
- the archive records the class that saved it, so loading a ``MetaPPO`` file as ``MetaTRPO`` says so
  instead of failing deep inside the optimizer state;
- a file that is not a readable model of the class (truncated, not a zip, a corrupt ``.pth``, a
  missing ``pytorch_variables.pth``) or not a readable replay buffer gets a ``ValueError`` that names the
  file and what is wrong;
- a readable file loaded onto an env with other spaces gets a ``ValueError`` that says the env does not fit.

Model zips and replay buffers are pickles, as in SB3: loading one can run any code its author put in it,
so load them from a source you trust only.
"""

from __future__ import annotations

import io
import json
import pathlib
import pickle
import zipfile
from typing import Any, TypeVar

from sb3_meta.common.io import atomic_open

__all__ = ["AtomicSaveLoadMixin", "saved_algorithm"]

SelfMixin = TypeVar("SelfMixin", bound="AtomicSaveLoadMixin")
#: The key of the data file under which the saving class's name is stored.
CLASS_KEY = "sb3_meta_algorithm"
#: How SB3's ``check_for_correct_spaces`` starts the ``ValueError`` it raises when ``load``'s env has other spaces.
_SPACES_MISMATCH = ("Observation spaces do not match", "Action spaces do not match")


def _with_suffix(path: str | pathlib.Path, suffix: str) -> pathlib.Path:
    """SB3's naming: a path without a suffix gets ``.<suffix>`` (``open_path`` does the same)."""
    target = pathlib.Path(path)
    return target if target.suffix else target.with_name(f"{target.name}.{suffix}")


def _existing(path: str | pathlib.Path | io.BufferedIOBase) -> pathlib.Path | io.BufferedIOBase:
    """The file SB3's load opens for ``path``: the path itself, else with ``.zip`` added (streams pass through)."""
    if not isinstance(path, (str, pathlib.Path)):
        return path
    candidate = pathlib.Path(path)
    return candidate if candidate.exists() else _with_suffix(candidate, "zip")


def saved_algorithm(path: str | pathlib.Path | io.BufferedIOBase) -> str | None:
    """The name of the class that saved the model at ``path`` (``None`` for files saved without it).

    :raises ValueError: the file is not a zip archive with SB3's ``data`` entry
    """
    path = _existing(path)
    try:
        with zipfile.ZipFile(path) as archive:
            if "data" not in archive.namelist():
                raise ValueError(f"{path!s} is not a saved model: the archive has no 'data' entry.")
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, json.JSONDecodeError, EOFError, OSError) as error:
        if isinstance(error, FileNotFoundError):
            raise
        raise ValueError(f"{path!s} is not a readable saved model ({type(error).__name__}: {error}).") from error
    finally:
        if isinstance(path, io.IOBase):
            path.seek(0)
    name = data.get(CLASS_KEY)
    return name if isinstance(name, str) else None


class AtomicSaveLoadMixin:
    """Atomic ``save`` / ``save_replay_buffer``, checked ``load`` / ``load_replay_buffer``, for an SB3 ``BaseAlgorithm``."""

    def save(self, path: str | pathlib.Path | io.BufferedIOBase, exclude: Any = None, include: Any = None) -> None:
        """Save like SB3 (a ``.zip`` is added to a path without suffix), through a temporary file renamed into place."""
        setattr(self, CLASS_KEY, type(self).__name__)
        if not isinstance(path, (str, pathlib.Path)):
            super().save(path, exclude, include)  # type: ignore[misc]
            return
        with atomic_open(_with_suffix(path, "zip")) as file:
            super().save(file, exclude, include)  # type: ignore[misc]

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """Save the replay buffer like SB3 (``.pkl`` added to a path without suffix), atomically."""
        if not isinstance(path, (str, pathlib.Path)):
            super().save_replay_buffer(path)  # type: ignore[misc]
            return
        with atomic_open(_with_suffix(path, "pkl")) as file:
            super().save_replay_buffer(file)  # type: ignore[misc]

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """Load a replay buffer like SB3; a file that is not a readable buffer gets a ``ValueError`` naming it.

        A replay buffer file is a pickle: loading one can run any code its author put in it. Load buffers from a
        source you trust only.

        :param path: the file ``save_replay_buffer`` wrote (``.pkl`` added to a path without suffix)
        :param truncate_last_traj: passed to SB3 (HER buffers only)
        """
        try:
            super().load_replay_buffer(path, truncate_last_traj)  # type: ignore[misc]
        except FileNotFoundError:
            raise
        except (pickle.UnpicklingError, EOFError, AssertionError, AttributeError, ImportError, ValueError) as error:
            raise ValueError(f"{path!s} is not a readable replay buffer ({type(error).__name__}: {error}).") from error

    @classmethod
    def load(  # type: ignore[misc]
        cls: type[SelfMixin],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: Any = None,
        device: Any = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfMixin:
        """Load like SB3; a file that is not a readable model of this class gets a clear ``ValueError``.

        A model zip holds pickled objects (SB3's own warning): loading one can run any code its author put in it.
        Load models from a source you trust only.
        """
        saved = saved_algorithm(path)
        if saved is not None and saved != cls.__name__:
            raise ValueError(f"{path!s} holds a {saved} model, not a {cls.__name__}: load it with {saved}.load.")
        try:
            model = super().load(  # type: ignore[misc]
                path, env, device, custom_objects, print_system_info, force_reset, **kwargs
            )
        except FileNotFoundError:
            raise
        except (zipfile.BadZipFile, KeyError, EOFError, AssertionError, RuntimeError, pickle.UnpicklingError) as error:
            raise ValueError(f"{path!s} is not a readable {cls.__name__} model ({type(error).__name__}: {error}).") from error
        except ValueError as error:
            if str(error).startswith(_SPACES_MISMATCH):  # SB3's check_for_correct_spaces: the file was read, the env is wrong
                raise ValueError(
                    f"The env does not fit the {cls.__name__} model in {path!s}: {error}. The model was trained on "
                    "another task family (or other env arguments); pass an env with its observation and action spaces, "
                    "or none (then give one to evaluate_adaptation / adapt / set_env)."
                ) from error
            raise ValueError(f"{path!s} is not a readable {cls.__name__} model: {error}") from error
        if not isinstance(model, cls):
            raise ValueError(f"{path!s} holds a {type(model).__name__}, not a {cls.__name__}.")
        _require_entry(path, "pytorch_variables.pth", cls.__name__)  # SB3 always writes it
        return model


def _require_entry(path: str | pathlib.Path | io.BufferedIOBase, entry: str, class_name: str) -> None:
    path = _existing(path)
    if isinstance(path, io.IOBase):
        path.seek(0)
    with zipfile.ZipFile(path) as archive:
        if entry not in archive.namelist():
            raise ValueError(f"{path!s} is not a complete {class_name} model: the archive lacks {entry}.")
