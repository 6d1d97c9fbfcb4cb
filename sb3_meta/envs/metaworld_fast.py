"""A faster step for MetaWorld's v3 envs, equal to stock MetaWorld's value for value.

About a seventh of a stock ``SawyerXYZEnv.step`` is MuJoCo; the rest is Python in MetaWorld's base
env and reward code. :func:`fast_env_class` makes, for a MetaWorld env class, a subclass whose hot
spots do the same arithmetic with less Python around it:

* ``touching_object``: the pad/object contacts are picked from ``data.contact``'s ``geom1`` / ``geom2``
  arrays (geom ids cached) instead of two list comprehensions over every contact;
* ``_get_curr_obs_combined_no_goal``: body ids cached, the 18 values written into one array instead of
  ``np.split`` / ``np.hstack`` per step;
* ``_gripper_caging_reward`` (the base version, where a class does not override it): the same
  expressions on floats instead of small arrays;
* the class's own methods (``compute_reward``, ``evaluate_state``, ``_get_quat_objects``...) run with
  three names of their module rebound: ``Rotation`` (SciPy's) to :data:`FAST_ROTATION`, whose
  ``from_matrix(m).as_quat()`` is :func:`matrix_to_quat`; ``reward_utils`` (and a directly imported
  ``tolerance``) to a namespace whose :func:`tolerance` does the ``"long_tail"`` sigmoid on Python
  floats; ``np`` to a namespace whose ``linalg.norm`` is :func:`norm`.

Every replacement computes the same IEEE operations in the same order as the code it replaces, so
observations, rewards and every ``info`` value are bit-for-bit equal (``tests/test_metaworld_fast.py``
steps stock and fast envs side by side on all 50 classes). Where that cannot be guaranteed the stock
code runs: :func:`matrix_to_quat` hands a matrix SciPy would orthogonalise first back to SciPy,
:func:`tolerance` hands arrays, other sigmoids, bad arguments and overflows to MetaWorld's.

Nothing in ``metaworld`` is modified: the stock classes and modules stay as they are for everyone else,
and the fast classes are plain subclasses (importable from this module by name, so they pickle).
:class:`~sb3_meta.envs.metaworld.MetaWorldEnv` uses them unless ``fast=False`` or the environment
variable ``SB3_META_METAWORLD_FAST=0``.

Upstream, each function here would replace the code it mirrors (``SawyerXYZEnv``'s methods,
``reward_utils.tolerance``, the env modules' ``Rotation.from_matrix(...).as_quat()`` and
``np.linalg.norm`` calls); the subclasses and rebound globals are only how sb3_meta uses them
without editing MetaWorld.
"""

from __future__ import annotations

import math
import os
import sys
import types
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = [
    "FAST_ENV_VARIABLE",
    "FAST_ROTATION",
    "fast_env_class",
    "fast_path_enabled",
    "matrix_to_quat",
    "norm",
    "tolerance",
]

#: Environment variable that switches the fast path off when set to ``0`` / ``false`` / ``no`` / ``off``.
FAST_ENV_VARIABLE = "SB3_META_METAWORLD_FAST"


def fast_path_enabled(fast: bool | None = None) -> bool:
    """Whether MetaWorld envs use the fast path.

    :param fast: an explicit choice (a constructor's ``fast`` argument); ``None`` reads
        :data:`FAST_ENV_VARIABLE` (on unless it says ``0``, ``false``, ``no`` or ``off``)
    """
    if fast is not None:
        if not isinstance(fast, bool):
            raise TypeError(f"fast must be True, False or None, got {fast!r}.")
        return fast
    value = os.environ.get(FAST_ENV_VARIABLE, "1").strip().lower()
    if value in ("0", "false", "no", "off"):
        return False
    if value in ("", "1", "true", "yes", "on"):
        return True
    raise ValueError(f"{FAST_ENV_VARIABLE} must be 1/0 (or true/false, yes/no, on/off), got {value!r}.")


# --------------------------------------------------------------------------------------------------------------------
# Quaternion of a rotation matrix, equal to SciPy's


def matrix_to_quat(matrix: Any) -> np.ndarray:
    """``scipy.spatial.transform.Rotation.from_matrix(matrix).as_quat()`` for one 3x3 matrix, in plain Python.

    The same steps as SciPy's (Markley's method: the largest of the diagonal and the trace picks the
    formula, then the quaternion is divided by its norm), so the result is bit-for-bit SciPy's,
    scalar last. A matrix that SciPy would first orthogonalise (its Gram matrix further from the
    identity than SciPy's ``isclose`` tolerance allows) or reject is handed to SciPy itself.

    :param matrix: a rotation matrix, shape ``(3, 3)`` (or 9 values, row-major)
    :return: the quaternion ``(x, y, z, w)``, float64
    """
    m = np.asarray(matrix, dtype=np.float64)
    if m.size != 9:
        return _scipy_quat(matrix)
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m.ravel().tolist()
    # SciPy orthogonalises when any entry of M M^T misses the identity by more than atol + rtol * |I|
    # (1e-12 off the diagonal, 1e-5 + 1e-12 on it). A margin of 10x keeps us inside where its own
    # rounding of M M^T cannot decide otherwise; MuJoCo's matrices are orthogonal to ~1e-16.
    g00 = m00 * m00 + m01 * m01 + m02 * m02
    g11 = m10 * m10 + m11 * m11 + m12 * m12
    g22 = m20 * m20 + m21 * m21 + m22 * m22
    g01 = m00 * m10 + m01 * m11 + m02 * m12
    g02 = m00 * m20 + m01 * m21 + m02 * m22
    g12 = m10 * m20 + m11 * m21 + m12 * m22
    if not (
        abs(g00 - 1.0) < 1e-6
        and abs(g11 - 1.0) < 1e-6
        and abs(g22 - 1.0) < 1e-6
        and abs(g01) < 1e-13
        and abs(g02) < 1e-13
        and abs(g12) < 1e-13
        # orthogonal with determinant > 0 (SciPy raises on a non-positive one): the third row is the cross product
        and (m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20) + m02 * (m10 * m21 - m11 * m20)) > 0.5
    ):
        return _scipy_quat(matrix)
    trace = m00 + m11 + m22
    # np.argmax: the first of equal maxima
    choice, best = 0, m00
    if m11 > best:
        choice, best = 1, m11
    if m22 > best:
        choice, best = 2, m22
    if trace > best:
        choice = 3
    if choice == 0:
        q0, q1, q2, q3 = 1 - trace + 2 * m00, m10 + m01, m20 + m02, m21 - m12
    elif choice == 1:
        q0, q1, q2, q3 = m10 + m01, 1 - trace + 2 * m11, m21 + m12, m02 - m20
    elif choice == 2:
        q0, q1, q2, q3 = m20 + m02, m21 + m12, 1 - trace + 2 * m22, m10 - m01
    else:
        q0, q1, q2, q3 = m21 - m12, m02 - m20, m10 - m01, 1 + trace
    norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return np.array([q0 / norm, q1 / norm, q2 / norm, q3 / norm])


def _scipy_quat(matrix: Any) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(matrix).as_quat()


class _MatrixRotation:
    """What ``FAST_ROTATION.from_matrix`` returns: the rotation of a copied matrix, turned to a quaternion on demand."""

    __slots__ = ("_matrix",)

    def __init__(self, matrix: np.ndarray) -> None:
        self._matrix = matrix

    def as_quat(self, *args: Any, **kwargs: Any) -> np.ndarray:
        """The quaternion, scalar last; with any argument (``canonical``, ``scalar_first``) SciPy's ``as_quat``."""
        if args or kwargs:
            from scipy.spatial.transform import Rotation

            return Rotation.from_matrix(self._matrix).as_quat(*args, **kwargs)
        return matrix_to_quat(self._matrix)

    def __getattr__(self, name: str) -> Any:
        # any other Rotation method: SciPy's rotation of the same matrix
        from scipy.spatial.transform import Rotation

        return getattr(Rotation.from_matrix(self._matrix), name)


class _FastRotation:
    """Stands in for ``scipy.spatial.transform.Rotation`` in MetaWorld's env modules.

    ``from_matrix`` of one 3x3 matrix defers the conversion to :func:`matrix_to_quat`; everything else
    (other constructors, stacks of matrices, keyword arguments) is SciPy's ``Rotation``.
    """

    @staticmethod
    def from_matrix(matrix: Any, *args: Any, **kwargs: Any) -> Any:
        """A rotation of ``matrix`` whose ``as_quat()`` is :func:`matrix_to_quat`; SciPy's for anything but one matrix."""
        if args or kwargs or np.shape(matrix) != (3, 3):
            from scipy.spatial.transform import Rotation

            return Rotation.from_matrix(matrix, *args, **kwargs)
        # a copy, as SciPy's Rotation holds its own (MuJoCo's xmat is a view that the next step overwrites)
        return _MatrixRotation(np.array(matrix, dtype=np.float64))

    def __getattr__(self, name: str) -> Any:
        from scipy.spatial.transform import Rotation

        return getattr(Rotation, name)


#: The ``Rotation`` that the fast classes' methods see.
FAST_ROTATION = _FastRotation()


# --------------------------------------------------------------------------------------------------------------------
# Reward helpers, equal to metaworld.utils.reward_utils'

_LONG_TAIL_SCALES: dict[float, float] = {}


def tolerance(
    x: Any,
    bounds: tuple[float, float] = (0.0, 0.0),
    margin: Any = 0.0,
    sigmoid: str = "gaussian",
    value_at_margin: float = 0.1,
) -> Any:
    """``metaworld.utils.reward_utils.tolerance`` with its ``"long_tail"`` sigmoid on Python floats.

    1 inside ``bounds``, ``1 / ((d * scale)^2 + 1)`` outside, ``d`` the distance to the nearest bound
    over ``margin`` and ``scale = sqrt(1 / value_at_margin - 1)``; 0 outside when ``margin`` is 0. The
    operations are MetaWorld's, in its order: the square is ``math.pow(y, 2.0)``, the same C ``pow``
    that NumPy's scalar ``y ** 2`` calls (not ``y * y``, which rounds differently in rare cases). A
    scalar ``x`` gives a Python float, as MetaWorld's does. Anything else (arrays, other sigmoids,
    invalid arguments, an overflowing square) is MetaWorld's own function.

    :param x: the value to score
    :param bounds: ``(lower, upper)``, inclusive
    :param margin: how far outside the bounds the value falls to ``value_at_margin``
    :param sigmoid: the shape outside the bounds
    :param value_at_margin: the value at ``margin`` from the bounds
    """
    if (
        sigmoid == "long_tail"
        and isinstance(x, float)
        and isinstance(margin, (float, int))
        and not isinstance(margin, bool)
        and isinstance(value_at_margin, float)
    ):
        lower, upper = bounds
        scale = _LONG_TAIL_SCALES.get(value_at_margin)
        if scale is None and 0 < value_at_margin < 1:
            scale = _LONG_TAIL_SCALES[value_at_margin] = float(np.sqrt(1 / value_at_margin - 1))
        if (
            scale is not None
            and isinstance(lower, (float, int))
            and isinstance(upper, (float, int))
            and not lower > upper
            and not margin < 0
        ):
            if lower <= x and x <= upper:
                return 1.0
            if margin == 0:
                return 0.0
            d = (lower - x if x < lower else x - upper) / margin
            try:
                return 1 / (math.pow(d * scale, 2.0) + 1)
            except OverflowError:
                pass
    return _stock_reward_utils().tolerance(x, bounds=bounds, margin=margin, sigmoid=sigmoid, value_at_margin=value_at_margin)


def _stock_reward_utils() -> types.ModuleType:
    from metaworld.utils import reward_utils

    return reward_utils


def _fast_reward_utils() -> types.ModuleType:
    """A copy of ``metaworld.utils.reward_utils``'s namespace with :func:`tolerance` replaced."""
    stock = _stock_reward_utils()
    module = types.ModuleType(f"{__name__}.reward_utils", stock.__doc__)
    module.__dict__.update({k: v for k, v in vars(stock).items() if not k.startswith("__")})
    module.tolerance = tolerance  # type: ignore[attr-defined]
    return module


def norm(x: Any, ord: Any = None, axis: Any = None, keepdims: bool = False) -> Any:
    """``numpy.linalg.norm`` without its argument handling for a real array and the default 2-norm.

    The same two operations as NumPy's own fast case, ``sqrt(x.dot(x))`` of the flattened array; any
    other argument or input is NumPy's function.

    :param x: the array
    :param ord: the order of the norm (``None``: 2-norm of the flattened array)
    :param axis: axes to reduce (``None``: all)
    :param keepdims: keep the reduced axes
    """
    if ord is None and axis is None and not keepdims and type(x) is np.ndarray and x.dtype.kind == "f":
        x = x.ravel(order="K")
        return np.sqrt(x.dot(x))
    return np.linalg.norm(x, ord=ord, axis=axis, keepdims=keepdims)


def _fast_numpy() -> types.ModuleType:
    """A copy of ``numpy``'s namespace whose ``linalg.norm`` is :func:`norm` (``numpy`` itself is untouched)."""
    linalg = types.ModuleType(f"{__name__}.numpy.linalg", np.linalg.__doc__)
    linalg.__dict__.update({k: v for k, v in vars(np.linalg).items() if k not in ("__name__", "__doc__")})
    linalg.norm = norm  # type: ignore[attr-defined]
    module = types.ModuleType(f"{__name__}.numpy", np.__doc__)
    module.__dict__.update({k: v for k, v in vars(np).items() if k not in ("__name__", "__doc__")})
    module.linalg = linalg  # type: ignore[attr-defined]
    return module


# --------------------------------------------------------------------------------------------------------------------
# Base-env methods


def _ids(env: Any, key: str, make: Callable[[], tuple[int, ...]]) -> tuple[int, ...]:
    # ids of names in the env's MuJoCo model, looked up once per env (they do not change with the task)
    ids = env.__dict__.get(key)
    if ids is None:
        ids = env.__dict__[key] = make()
    return ids


def _touching_object(self: Any, object_geom_id: int) -> bool:
    """``SawyerXYZEnv.touching_object`` with the contacts picked from ``data.contact``'s arrays."""
    if not isinstance(object_geom_id, (int, np.integer)) or isinstance(object_geom_id, bool):
        return _stock_base().touching_object(self, object_geom_id)
    data = self.data
    left, right = _ids(self, "_fast_pad_geom_ids", lambda: (data.geom("leftpad_geom").id, data.geom("rightpad_geom").id))
    if data.ncon == 0:
        return False
    contact = data.contact
    geom1, geom2 = contact.geom1, contact.geom2
    with_object = (geom1 == object_geom_id) | (geom2 == object_geom_id)
    efc_force = data.efc_force
    addresses = contact.efc_address
    # Python's sum over the matching contacts in contact order, as MetaWorld's
    left_force = sum(efc_force[a] for a in addresses[with_object & ((geom1 == left) | (geom2 == left))])
    right_force = sum(efc_force[a] for a in addresses[with_object & ((geom1 == right) | (geom2 == right))])
    return left_force > 0 and right_force > 0


def _get_curr_obs_combined_no_goal(self: Any) -> np.ndarray:
    """``SawyerXYZEnv._get_curr_obs_combined_no_goal`` writing its 18 values into one array."""
    data = self.data
    hand, right_claw, left_claw = _ids(
        self, "_fast_obs_body_ids", lambda: (data.body("hand").id, data.body("rightclaw").id, data.body("leftclaw").id)
    )
    xpos = data.xpos
    gripper_distance_apart = norm(xpos[right_claw] - xpos[left_claw]) / 0.1
    # np.clip(g, 0.0, 1.0) of a scalar, NaN kept
    if gripper_distance_apart < 0.0:
        gripper_distance_apart = 0.0
    elif gripper_distance_apart > 1.0:
        gripper_distance_apart = 1.0
    obj_pos = self._get_pos_objects()
    obj_quat = self._get_quat_objects()
    n_objects = len(obj_pos) // 3
    max_len = self._obs_obj_max_len
    if len(obj_pos) % 3 or len(obj_quat) != 4 * n_objects or 7 * n_objects > max_len:
        return _stock_base()._get_curr_obs_combined_no_goal(self)
    obs = np.zeros(4 + max_len)
    obs[0:3] = xpos[hand]
    obs[3] = gripper_distance_apart
    for i in range(n_objects):
        obs[4 + 7 * i : 7 + 7 * i] = obj_pos[3 * i : 3 * i + 3]
        obs[7 + 7 * i : 11 + 7 * i] = obj_quat[4 * i : 4 * i + 4]
    return obs


def _gripper_caging_reward(
    self: Any,
    action: Any,
    obj_pos: Any,
    obj_radius: float,
    pad_success_thresh: float,
    object_reach_radius: float,
    xz_thresh: float,
    desired_gripper_effort: float = 1.0,
    high_density: bool = False,
    medium_density: bool = False,
) -> float:
    """``SawyerXYZEnv._gripper_caging_reward``: the same expressions, the per-pad ones on floats."""
    reward_utils = _stock_reward_utils()
    assert self.obj_init_pos is not None, "`obj_init_pos` must be initialized before calling this function."
    if high_density and medium_density:
        raise ValueError("Can only be either high_density or medium_density")
    data = self.data
    left_pad_id, right_pad_id, right_site, left_site = _ids(
        self,
        "_fast_caging_ids",
        lambda: (
            data.body("leftpad").id,
            data.body("rightpad").id,
            data.site("rightEndEffector").id,
            data.site("leftEndEffector").id,
        ),
    )
    xpos = data.xpos  # get_body_com
    pad_y = (float(xpos[left_pad_id, 1]), float(xpos[right_pad_id, 1]))
    obj_y = float(obj_pos[1])
    init_y = float(self.obj_init_pos[1])
    caging_lr = [
        tolerance(
            abs(pad - obj_y),
            bounds=(obj_radius, pad_success_thresh),
            margin=abs(abs(pad - init_y) - pad_success_thresh),
            sigmoid="long_tail",
        )
        for pad in pad_y
    ]
    caging_y = reward_utils.hamacher_product(*caging_lr)

    site_xpos = data.site_xpos
    tcp = (site_xpos[right_site] + site_xpos[left_site]) / 2.0  # tcp_center
    xz = [0, 2]
    caging_xz_margin = norm(self.obj_init_pos[xz] - self.init_tcp[xz])
    caging_xz_margin -= xz_thresh
    caging_xz = tolerance(
        norm(tcp[xz] - obj_pos[xz]),
        bounds=(0, xz_thresh),
        margin=caging_xz_margin,
        sigmoid="long_tail",
    )

    gripper_closed = min(max(0, action[-1]), desired_gripper_effort) / desired_gripper_effort

    caging = reward_utils.hamacher_product(caging_y, float(caging_xz))
    gripping = gripper_closed if caging > 0.97 else 0.0
    caging_and_gripping = reward_utils.hamacher_product(caging, gripping)

    if high_density:
        caging_and_gripping = (caging_and_gripping + caging) / 2
    if medium_density:
        tcp_to_obj = norm(obj_pos - tcp)
        tcp_to_obj_init = norm(self.obj_init_pos - self.init_tcp)
        reach_margin = abs(tcp_to_obj_init - object_reach_radius)
        reach = tolerance(
            tcp_to_obj,
            bounds=(0, object_reach_radius),
            margin=reach_margin,
            sigmoid="long_tail",
        )
        caging_and_gripping = (caging_and_gripping + float(reach)) / 2

    return caging_and_gripping


#: The ufunc that ``np.clip`` ends in for a float array with both bounds (``numpy._core._methods._clip``).
_UFUNC_CLIP: Any = getattr(getattr(getattr(np, "_core", None), "umath", None), "clip", None)


def _clip(a: Any, low: Any, high: Any) -> Any:
    """``np.clip(a, low, high)``: the ufunc itself for a float array, ``np.clip`` for anything else."""
    if _UFUNC_CLIP is not None and type(a) is np.ndarray and a.dtype.kind == "f":
        return _UFUNC_CLIP(a, low, high)
    return np.clip(a, low, high)


#: What ``SawyerXYZEnv.set_xyz_action`` writes to ``data.mocap_quat`` (copied in by MuJoCo's setter).
_MOCAP_QUAT = np.array([1, 0, 1, 0])


def _set_xyz_action(self: Any, action: Any) -> None:
    """``SawyerXYZEnv.set_xyz_action`` with the clips as ufunc calls."""
    action = _clip(action, -1, 1)
    pos_delta = action * self.action_scale
    new_mocap_pos = self.data.mocap_pos + pos_delta[None]
    new_mocap_pos[0, :] = _clip(new_mocap_pos[0, :], self.mocap_low, self.mocap_high)
    self.data.mocap_pos = new_mocap_pos
    self.data.mocap_quat = _MOCAP_QUAT


def _get_obs(self: Any) -> np.ndarray:
    """``SawyerXYZEnv._get_obs`` with one ``np.concatenate`` (``np.hstack`` of 1-D arrays is one)."""
    pos_goal = self._get_pos_goal()
    if self._partially_observable:
        pos_goal = np.zeros_like(pos_goal)
    curr_obs = self._get_curr_obs_combined_no_goal()
    prev_obs = self._prev_obs
    if curr_obs.ndim == 1 and np.ndim(prev_obs) == 1 and pos_goal.ndim == 1:
        obs = np.concatenate((curr_obs, prev_obs, pos_goal))
    else:
        obs = np.hstack((curr_obs, prev_obs, pos_goal))
    self._prev_obs = curr_obs
    return obs


def _tcp_center(self: Any) -> np.ndarray:
    """``SawyerXYZEnv.tcp_center``, the mean of the two fingers' sites, with their ids cached."""
    data = self.data
    right, left = _ids(self, "_fast_tcp_site_ids", lambda: (data.site("rightEndEffector").id, data.site("leftEndEffector").id))
    site_xpos = data.site_xpos
    return (site_xpos[right] + site_xpos[left]) / 2.0


def _set_pos_site(self: Any, name: str, pos: np.ndarray) -> None:
    """``SawyerXYZEnv._set_pos_site`` with the site ids cached."""
    assert isinstance(pos, np.ndarray)
    assert pos.ndim == 1
    site_ids = self.__dict__.get("_fast_site_ids")
    if site_ids is None:
        site_ids = self.__dict__["_fast_site_ids"] = {}
    site_id = site_ids.get(name)
    if site_id is None:
        site_id = site_ids[name] = self.data.site(name).id
    self.data.site_xpos[site_id] = pos[:3]


def _stock_base() -> Any:
    from metaworld.sawyer_xyz_env import SawyerXYZEnv

    return SawyerXYZEnv


#: SawyerXYZEnv methods replaced in a fast class unless the env class overrides them itself.
_BASE_OVERRIDES: dict[str, Any] = {
    "set_xyz_action": _set_xyz_action,
    "_get_obs": _get_obs,
    "tcp_center": property(_tcp_center, doc=_tcp_center.__doc__),
    "_set_pos_site": _set_pos_site,
    "touching_object": _touching_object,
    "_get_curr_obs_combined_no_goal": _get_curr_obs_combined_no_goal,
    "_gripper_caging_reward": _gripper_caging_reward,
}


# --------------------------------------------------------------------------------------------------------------------
# The fast classes

_FAST_GLOBALS: dict[str, dict[str, Any]] = {}
_FAST_CLASSES: dict[type, type] = {}


def _fast_globals(module_globals: dict[str, Any]) -> dict[str, Any]:
    """A copy of a MetaWorld module's globals with SciPy's ``Rotation`` and the reward helpers replaced."""
    name = module_globals["__name__"]
    if name not in _FAST_GLOBALS:
        from scipy.spatial.transform import Rotation

        stock_reward_utils = _stock_reward_utils()
        fast_reward_utils = _fast_reward_utils()
        replaced = {
            id(Rotation): FAST_ROTATION,
            id(stock_reward_utils): fast_reward_utils,
            id(stock_reward_utils.tolerance): tolerance,
            id(np): _fast_numpy(),
        }
        _FAST_GLOBALS[name] = {k: replaced.get(id(v), v) for k, v in module_globals.items()}
    return _FAST_GLOBALS[name]


def _rebind(function: types.FunctionType) -> types.FunctionType:
    """``function`` with its module's fast globals; functions it closes over (decorated methods) too."""
    if not (function.__module__ or "").startswith("metaworld"):
        return function
    closure = function.__closure__
    if closure is not None:
        closure = tuple(
            types.CellType(_rebind(cell.cell_contents))
            if isinstance(cell.cell_contents, types.FunctionType)
            and cell.cell_contents.__module__ is not None
            and cell.cell_contents.__module__.startswith("metaworld")
            else cell
            for cell in closure
        )
    rebound = types.FunctionType(
        function.__code__, _fast_globals(function.__globals__), function.__name__, function.__defaults__, closure
    )
    rebound.__kwdefaults__ = function.__kwdefaults__
    rebound.__dict__.update(function.__dict__)
    rebound.__doc__ = function.__doc__
    rebound.__qualname__ = function.__qualname__
    rebound.__annotations__ = function.__annotations__
    return rebound


def _rebind_attribute(value: Any) -> Any:
    if isinstance(value, types.FunctionType):
        return _rebind(value)
    if isinstance(value, property):
        return property(
            _rebind(value.fget) if isinstance(value.fget, types.FunctionType) else value.fget,
            _rebind(value.fset) if isinstance(value.fset, types.FunctionType) else value.fset,
            _rebind(value.fdel) if isinstance(value.fdel, types.FunctionType) else value.fdel,
            value.__doc__,
        )
    if isinstance(value, staticmethod) and isinstance(value.__func__, types.FunctionType):
        return staticmethod(_rebind(value.__func__))
    return None


def fast_env_class(env_cls: type) -> type:
    """The fast subclass of a MetaWorld env class (made once per class); other classes come back unchanged.

    The subclass, ``Fast<ClassName>`` in this module, replaces the base env's hot methods the class
    does not override itself, and rebinds the methods the class defines to fast ``Rotation`` and
    reward helpers. Constructors, ``set_task``, resets and spaces are the stock class's.

    :param env_cls: a ``metaworld.sawyer_xyz_env.SawyerXYZEnv`` subclass, e.g. ``metaworld.ALL_V3_ENVIRONMENTS["push-v3"]``
    """
    if env_cls in _FAST_CLASSES:
        return _FAST_CLASSES[env_cls]
    if getattr(env_cls, "_sb3_meta_fast", False):
        return env_cls
    base = _stock_base()
    if not (isinstance(env_cls, type) and issubclass(env_cls, base)) or env_cls is base:
        return env_cls
    namespace: dict[str, Any] = {"__module__": __name__, "__doc__": f"{env_cls.__doc__ or ''}\n\n(sb3_meta's fast path.)"}
    for klass in reversed(env_cls.__mro__[: env_cls.__mro__.index(base)]):
        for name, value in vars(klass).items():
            rebound = _rebind_attribute(value)
            if rebound is not None:
                namespace[name] = rebound
    for name, method in _BASE_OVERRIDES.items():
        if getattr(env_cls, name) is getattr(base, name):
            namespace[name] = method
    namespace["_sb3_meta_fast"] = True
    name = f"Fast{env_cls.__name__}"
    fast_cls = type(name, (env_cls,), namespace)
    fast_cls.__qualname__ = name
    module = sys.modules[__name__]
    if vars(module).get(name, fast_cls) is not fast_cls:
        raise RuntimeError(
            f"Two MetaWorld env classes are named {env_cls.__name__!r}; cannot name both fast classes {name!r}."
        )
    setattr(module, name, fast_cls)  # found by pickle
    _FAST_CLASSES[env_cls] = fast_cls
    return fast_cls


def __getattr__(name: str) -> Any:
    # Fast<ClassName> of a MetaWorld v3 class not made yet in this process (an unpickled env)
    if name.startswith("Fast") and not name.startswith("Fast_"):
        import metaworld

        for env_cls in metaworld.ALL_V3_ENVIRONMENTS.values():
            if f"Fast{env_cls.__name__}" == name:
                return fast_env_class(env_cls)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
