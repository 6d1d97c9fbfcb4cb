"""The package as a user installs it: the sdist and the wheel built from it, the wheel installed into a fresh venv.

The build calls setuptools' PEP 517 backend (``setuptools.build_meta``, what ``python -m build`` and pip call) in a
subprocess, so it needs no network and no ``build`` package: first the sdist from a copy of the sources, then the
wheel from the unpacked sdist, as ``python -m build`` does, so a file missing from the sdist fails the test.

The fresh venv has no dependencies of its own. ``python -m venv --system-site-packages`` would not help: it shows the
base interpreter's site-packages, not those of the venv running the tests. Instead a ``.pth`` file in the new venv's
site-packages names the test interpreter's site-packages as a plain path. Plain path lines of a ``.pth`` file are
appended to ``sys.path`` after the venv's own site-packages, and the ``.pth`` files inside that folder are not read,
so an editable install of sb3_meta there (its ``__editable__`` finder) stays out, and the installed wheel is the
copy that is imported. The wheel is installed with ``--no-deps`` by the test interpreter's pip (``pip --python``).
"""

import os
import pathlib
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
TINY_META_TRPO = [
    "policy_kwargs:dict(net_arch=[8])",
    "meta_batch_size:2",
    "episodes_per_task:2",
    "n_envs:4",
    "callback:None",
]


def _run(command: list[str], **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, **kwargs)
    assert result.returncode == 0, f"{command}:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result


def _build(backend_call: str, source: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    code = f"import sys, setuptools.build_meta as backend; print(backend.{backend_call}(sys.argv[1]))"
    name = _run([sys.executable, "-c", code, str(out)], cwd=source).stdout.strip().splitlines()[-1]
    return out / name


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[str, pathlib.Path]:
    tmp = tmp_path_factory.mktemp("packaging")
    source = tmp / "source"  # a copy: setuptools writes its egg-info next to setup.cfg
    source.mkdir()
    for name in ("setup.cfg", "pyproject.toml", "README.md", "LICENSE", "CHANGELOG.md"):
        shutil.copy(ROOT / name, source)
    shutil.copytree(ROOT / "sb3_meta", source / "sb3_meta", ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    dist = tmp / "dist"
    dist.mkdir()
    sdist = _build("build_sdist", source, dist)
    with tarfile.open(sdist) as archive:
        archive.extractall(tmp / "unpacked", filter="data")
    (unpacked,) = (tmp / "unpacked").iterdir()
    wheel = _build("build_wheel", unpacked, dist)
    return {"tmp": tmp, "sdist": sdist, "wheel": wheel}


def _version() -> str:
    return (ROOT / "sb3_meta" / "version.txt").read_text().strip()


def test_the_sdist_and_the_wheel_carry_the_package_data_and_the_metadata(built):
    assert built["sdist"].name == f"sb3_meta-{_version()}.tar.gz"
    assert built["wheel"].name == f"sb3_meta-{_version()}-py3-none-any.whl"
    with zipfile.ZipFile(built["wheel"]) as wheel:
        names = set(wheel.namelist())
        info = f"sb3_meta-{_version()}.dist-info"
        metadata = wheel.read(f"{info}/METADATA").decode()
        entry_points = wheel.read(f"{info}/entry_points.txt").decode()
    package_data = [path for path in (ROOT / "sb3_meta").rglob("*") if path.is_file() and path.suffix not in (".py", ".pyc")]
    assert {"py.typed", "version.txt", "meta_trpo.yml", "gru_kernel.c"} <= {path.name for path in package_data}
    for path in package_data:
        assert path.relative_to(ROOT).as_posix() in names, path
    assert not any(name.startswith(("tests/", "benchmarks/")) for name in names)
    assert "sb3_meta = sb3_meta.cli:main" in entry_points
    for line in ("Classifier: Typing :: Typed", "Project-URL: Source, ", "Author: ", "Requires-Python: >=3.10"):
        assert line in metadata, line
    assert 'Requires-Dist: rl_zoo3[plots]<3,>=2.9; extra == "zoo"' in metadata


@pytest.mark.slow  # ~40 s, most of it the train command's imports and one meta-iteration
def test_the_wheel_installs_into_a_fresh_venv_and_trains_from_its_packaged_configs(built):
    venv = built["tmp"] / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    python = venv / "bin" / "python"
    purelib = pathlib.Path(
        _run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip()
    )
    (purelib / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps", "--no-index", str(built["wheel"])]
    )

    env = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}")
    work = built["tmp"] / "work"  # not the repository: its sb3_meta folder would shadow the installed copy
    work.mkdir()
    imported = _run([str(python), "-c", "import sb3_meta; print(sb3_meta.__file__, sb3_meta.__version__)"], cwd=work, env=env)
    location, version = imported.stdout.split()
    assert pathlib.Path(location).is_relative_to(purelib) and version == _version()

    script = venv / "bin" / "sb3_meta"
    assert "train" in _run([str(script), "--help"], cwd=work, env=env).stdout
    logs = work / "logs"
    command = [str(script), "train", "--algo", "meta_trpo", "--env", "sb3_meta/Navigation2D-v0", "-n", "400"]
    command += ["--num-threads", "1", "--eval-freq", "-1", "-f", str(logs), "--seed", "0", "-params", *TINY_META_TRPO]
    result = _run(command, cwd=work, env=env)
    assert f"Loading hyperparameters from: {purelib / 'sb3_meta' / 'zoo_configs' / 'meta_trpo.yml'}" in result.stdout
    assert list(logs.glob("meta_trpo/sb3_meta-Navigation2D-v0_1/sb3_meta-Navigation2D-v0.zip"))
