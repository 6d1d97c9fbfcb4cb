import subprocess
import sys

from sb3_meta.cli import main


def test_demo_runs_and_prints_the_table(tmp_path, capsys):
    plot = tmp_path / "trajectories.png"
    model = tmp_path / "model.zip"
    code = main(
        [
            "demo",
            "--iterations", "1",
            "--meta-batch-size", "2",
            "--episodes-per-task", "2",
            "--test-tasks", "2",
            "--plot", str(plot),
            "--save", str(model),
            "--no-progress-bar",
        ]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    assert "Held-out goals, after meta-training" in out and "before adaptation" in out
    assert plot.stat().st_size > 10_000 and model.exists()


def test_module_entry_point_rejects_unknown_command():
    result = subprocess.run([sys.executable, "-m", "sb3_meta", "fly"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "invalid choice" in result.stderr


def test_evaluate_imports_gym_packages_and_names_a_missing_one(tmp_path, capsys):
    from sb3_meta.cli import main

    assert main(["evaluate", str(tmp_path), "--gym-packages", "no_such_package_xyz"]) == 2
    err = capsys.readouterr().err
    assert "--gym-packages: cannot import 'no_such_package_xyz'" in err
