"""How to add a task family: the guide ``docs/guide/custom_family.md``, run as written.

The guide's Python blocks are executed in order: the first defines and registers the family, the second
trains and meta-tests MetaTRPO on it, the third MQL. The tests below check what they built.
"""

import os
import pathlib
import re
import shlex
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_meta import make_meta_vec_env
from sb3_meta.common.tasks import MetaEnv

th.set_num_threads(1)

ROOT = pathlib.Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "guide" / "custom_family.md"
BLOCKS = re.findall(r"```python\n(.*?)```", GUIDE.read_text(), flags=re.S)
FAMILY: dict = {}
exec(compile(BLOCKS[0], f"{GUIDE}:family", "exec"), FAMILY)
PointGoal1DEnv = FAMILY["PointGoal1DEnv"]


def run_block(index: int) -> dict:
    namespace = dict(FAMILY)
    exec(compile(BLOCKS[index], f"{GUIDE}:block{index}", "exec"), namespace)
    return namespace


def test_the_guide_has_the_family_and_two_trainings():
    assert len(BLOCKS) == 3
    assert len(BLOCKS[0].strip().splitlines()) <= 45  # the family, imports included


def test_the_family_is_a_gymnasium_id_and_a_constructor():
    assert isinstance(gym.make("tutorial/PointGoal1D-v0").unwrapped, MetaEnv)
    env = PointGoal1DEnv(n_envs=4, seed=0)
    assert env.num_envs == 4 and len(set(env.get_tasks())) == 4  # one train task per sub-env
    test_env = make_meta_vec_env("tutorial/PointGoal1D-v0", n_envs=2, split="test", env_kwargs={"step_size": 0.2})
    assert test_env.get_attr("step_size") == [0.2, 0.2]
    assert PointGoal1DEnv.__name__ == "PointGoal1DEnv" and "tutorial/PointGoal1D-v0" in PointGoal1DEnv.__doc__
    train, test = env.sample_tasks(50, seed=0), env.sample_tasks(50, split="test", seed=0)
    assert not set(train) & set(test) and all(-1 <= task.goal[0] <= 1 for task in train + test)


def assert_what_the_family_allows(result, horizon: int = 20, step_size: float = 0.1) -> None:
    """Every task's mean return, length and success rate are ones the family's dynamics allow for that task's goal.

    The point starts at 0 and moves at most ``step_size`` a step, so an episode of goal ``g`` lasts at least
    ``m = ceil((|g| - 0.05) / step_size)`` steps when it ends at the goal (success, the only early end) and
    ``horizon`` otherwise; its distance after step ``t`` is at least ``|g| - step_size t`` and at most
    ``|g| + step_size t``. Success rate ``s`` bounds the mean length between ``s m + (1 - s) horizon`` and
    ``horizon - s``.
    """
    for k in result.adapt_steps:
        for task, episode_return, length, success in zip(
            result.tasks, result.returns[k], result.lengths[k], result.success[k]
        ):
            goal = abs(task.goal[0])
            shortest = max(1, int(np.ceil(round((goal - 0.05) / step_size, 6))))
            steps = np.arange(1, horizon + 1)
            highest = -np.clip(goal - step_size * steps[:shortest], 0, None).sum()
            lowest = -(goal + step_size * steps).sum()
            where = f"step {k}, goal {task.goal[0]:.3f}: return {episode_return:.3f}, length {length}, success {success}"
            assert lowest - 1e-4 <= episode_return <= highest + 1e-4, where
            assert success * shortest + (1 - success) * horizon - 1e-4 <= length <= horizon - success + 1e-4, where


def test_meta_trpo_trains_and_adapts():
    namespace = run_block(1)
    model, result = namespace["model"], namespace["result"]
    assert model.num_timesteps >= 5 * 4 * 2 * 20  # at least the pre-adaptation episodes of 5 iterations
    assert result.returns[0].shape == result.returns[1].shape == (4,)
    assert_what_the_family_allows(result)


def test_mql_trains_and_adapts():
    namespace = run_block(2)
    model, result = namespace["model"], namespace["result"]
    assert model.num_timesteps >= 600
    assert result.returns[0].shape == result.returns[1].shape == (4,)
    assert_what_the_family_allows(result)


def test_the_zoo_trains_the_family_from_the_guides_yaml(tmp_path, monkeypatch, capsys):
    pytest.importorskip("rl_zoo3")
    from sb3_meta.cli import main

    text = GUIDE.read_text()
    (tmp_path / "point_goal.yml").write_text(re.search(r"```yaml\n(.*?)```", text, flags=re.S).group(1))
    command = shlex.split(re.search(r"```bash\n(.*?)```", text, flags=re.S).group(1))
    assert command[:3] == ["python", "-m", "sb3_meta"]
    arguments = command[3:]
    module = re.search(r"save the first block of this page \(the\s+family\) as `(\w+)\.py`", text)
    assert module and arguments[arguments.index("--gym-packages") + 1] == module.group(1)  # the page names the module
    arguments[arguments.index("--gym-packages") + 1] = "math"  # the family is registered in this process already
    monkeypatch.chdir(tmp_path)
    assert main([*arguments, "--num-threads", "1"]) == 0
    run = tmp_path / "logs" / "meta_trpo" / "tutorial-PointGoal1D-v0_1"
    assert (run / "tutorial-PointGoal1D-v0.zip").is_file(), sorted(p.name for p in (tmp_path / "logs").rglob("*"))
    capsys.readouterr()
    assert main(["evaluate", str(run), "--n-tasks", "2", "--plot", ""]) == 0
    assert "meta_trpo on tutorial/PointGoal1D-v0" in capsys.readouterr().out


@pytest.mark.slow  # two fresh processes (imports, then a 1,600-step run and an evaluation): ~20 s on a quiet machine
def test_the_zoo_trains_the_family_from_the_guides_files(tmp_path):
    """The CLI part as a reader does it: the first block saved under the name the page gives, the YAML, then the
    page's commands in a fresh process from that folder."""
    pytest.importorskip("rl_zoo3")
    text = GUIDE.read_text()
    module = re.search(r"save the first block of this page \(the\s+family\) as `(\w+)\.py`", text)
    assert module, "the page says under which name to save the family"
    (tmp_path / f"{module.group(1)}.py").write_text(BLOCKS[0])
    (tmp_path / "point_goal.yml").write_text(re.search(r"```yaml\n(.*?)```", text, flags=re.S).group(1))
    train, evaluate = (shlex.split(block) for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S))
    for command in (train, evaluate):
        assert command[:3] == ["python", "-m", "sb3_meta"]
        assert command[command.index("--gym-packages") + 1] == module.group(1)
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    for command in ([*train, "--num-threads", "1"], [*evaluate, "--plot", ""]):
        result = subprocess.run(
            [sys.executable, *command[1:]], cwd=tmp_path, env=environment, capture_output=True, text=True, timeout=300
        )
        assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert (tmp_path / "logs" / "meta_trpo" / "tutorial-PointGoal1D-v0_1" / "tutorial-PointGoal1D-v0.zip").is_file()
    assert "meta_trpo on tutorial/PointGoal1D-v0" in result.stdout
