"""How to add a task family: one class and one registry call.

A task family is a set of MDPs that differ in a hidden *task* (here: where the goal is). sb3_meta needs
a single gymnasium env of the family that can switch between its tasks, the ``MetaEnv`` protocol:
``sample_tasks(n, split, seed)``, ``set_task(task)``, ``get_task()``.

1. **The class.** :class:`~sb3_meta.common.tasks.MetaEnvMixin` implements the protocol from a
   ``task_distribution``: a :class:`~sb3_meta.common.tasks.ContinuousTaskDistribution` draws tasks with a
   sampler (a module-level function, so that the distribution pickles), train and test tasks from
   independent seeded streams. A task is a small frozen value, here a
   :class:`~sb3_meta.common.tasks.GoalTask`. ``_apply_task`` receives every task set on the env, and
   ``_init_task()`` at the end of ``__init__`` installs a first train task, so that ``reset()`` works at once.
   The rest is a plain gymnasium env; report ``info["success"]`` if the family has a notion of success.
2. **The registry entry.** :func:`sb3_meta.envs.register_task_family` registers the gymnasium id (so
   ``gym.make("tutorial/PointGoal1D-v0")`` works) and returns the convenience constructor,
   ``PointGoal1DEnv(split="train", n_envs=1, seed=None, vec_env_cls=None, **kwargs)`` (``kwargs``: the env's
   constructor arguments), which makes a
   :class:`~sb3_meta.vec_env.TaskVecEnv` (an SB3 ``VecEnv`` that hands out tasks), as
   ``make_meta_vec_env("tutorial/PointGoal1D-v0", n_envs=...)`` does. The entry point may also be a
   ``"my_package.envs:PointGoal1D"`` path, imported only when an env is made.
3. **Train and evaluate** with any sb3_meta algorithm, as with the built-in families.

A family with a natively vectorized VecEnv names it in a class attribute, ``native_vec_env = MyVecEnv``
(see ``sb3_meta.envs.navigation``); ``make_meta_vec_env`` then uses it unless ``vec_env_cls`` is given.
"""

import gymnasium as gym
import numpy as np
import torch as th

import sb3_meta
from sb3_meta import MQL, MetaTRPO, evaluate_adaptation, make_meta_vec_env
from sb3_meta.common.tasks import ContinuousTaskDistribution, GoalTask, MetaEnv, MetaEnvMixin
from sb3_meta.envs import register_task_family

th.set_num_threads(1)


def sample_goal(rng: np.random.Generator) -> GoalTask:
    return GoalTask((rng.uniform(-1.0, 1.0),))


class PointGoal1D(MetaEnvMixin, gym.Env):
    """A point on a line, starting at 0, that must reach a hidden goal in [-1, 1]. Reward: -|x - goal|."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, step_size: float = 0.1) -> None:
        self.step_size = step_size
        self.task_distribution = ContinuousTaskDistribution(sample_goal, GoalTask)
        self._init_task()

    def _apply_task(self, task: GoalTask) -> None:
        self.goal = task.goal[0]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = 0.0
        return np.array([self.x], np.float32), {}

    def step(self, action):
        self.x += self.step_size * float(np.clip(action[0], -1.0, 1.0))
        distance = abs(self.x - self.goal)
        return np.array([self.x], np.float32), -distance, distance < 0.05, False, {"success": float(distance < 0.05)}


PointGoal1DEnv = register_task_family("tutorial/PointGoal1D-v0", PointGoal1D, max_episode_steps=20)

TINY = {"net_arch": [16]}


def test_the_family_is_a_gymnasium_id_and_a_constructor():
    assert isinstance(gym.make("tutorial/PointGoal1D-v0").unwrapped, MetaEnv)
    env = PointGoal1DEnv(n_envs=4, seed=0)
    assert env.num_envs == 4 and len(set(env.get_tasks())) == 4  # one train task per sub-env
    test_env = make_meta_vec_env("tutorial/PointGoal1D-v0", n_envs=2, split="test", env_kwargs={"step_size": 0.2})
    assert test_env.get_attr("step_size") == [0.2, 0.2]
    assert PointGoal1DEnv.__name__ == "PointGoal1DEnv" and "tutorial/PointGoal1D-v0" in PointGoal1DEnv.__doc__


def test_meta_trpo_trains_and_adapts():
    env = PointGoal1DEnv(n_envs=4, seed=0)  # meta_batch_size x episodes_per_task episodes side by side
    model = MetaTRPO("MlpPolicy", env, meta_batch_size=2, episodes_per_task=2, policy_kwargs=TINY, seed=0)
    model.learn(2 * 160)  # two meta-iterations of at most 2 tasks x 2 episodes x 20 steps, before and after adapting
    result = evaluate_adaptation(model, n_tasks=2, adapt_steps=(0, 1), episodes_per_task=1)
    assert result.returns[0].shape == result.returns[1].shape == (2,)
    assert np.all(np.isfinite(result.returns[1])) and np.all(result.returns[1] <= 0)


def test_mql_trains_and_adapts():
    env = PointGoal1DEnv(n_envs=2, seed=0)
    model = MQL(
        "MlpPolicy",
        env,
        learning_starts=100,
        buffer_size=1_000,
        batch_size=32,
        history_length=4,
        context_size=4,
        adaptation_new_steps=5,
        adaptation_meta_steps=5,
        policy_kwargs=TINY,
        seed=0,
    )
    model.learn(300)
    result = sb3_meta.evaluate_adaptation(model, n_tasks=2, adapt_steps=(0, 1), episodes_per_task=1)
    assert result.returns[0].shape == result.returns[1].shape == (2,)
    assert np.all(np.isfinite(result.returns[1])) and np.all(result.returns[1] <= 0)
