"""The README and the docs pages: generated tables up to date, relative links that resolve, no internal wording;
and the run-file handling of the benchmark scripts that generate them."""

import importlib.util
import pathlib
import re
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").rglob("*.md"))]
PAGES = [page for page in PAGES if "_build" not in page.parts and "notebooks" not in page.relative_to(ROOT).parts[1:2]]


def _benchmark_module(name: str = "report"):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        spec = importlib.util.spec_from_file_location(f"benchmarks_{name}", ROOT / "benchmarks" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    return module


def test_the_readme_results_table_is_generated_from_the_run_files():
    readme = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- results-table:begin -->\n(.*?)\n<!-- results-table:end -->", readme, flags=re.S)
    assert block is not None
    assert block.group(1) == _benchmark_module().readme_section(), "run `python benchmarks/report.py readme`"


def _block(text: str, name: str) -> str:
    found = re.search(rf"<!-- {name}:begin -->\n(.*?)\n<!-- {name}:end -->", text, flags=re.S)
    assert found is not None, f"no {name} block"
    return found.group(1)


@pytest.mark.parametrize(
    "module, section",
    [("cheetah_reproduce", "cheetah"), ("mql_reproduce", "mql"), ("ml1_reproduce", "ml1"), ("report", "plans"),
     ("metaworld_count_bias", "metaworld-count-bias"),
     ("report", "navigation-table4")],
)  # fmt: skip
def test_every_generated_section_of_the_results_page_is_what_the_run_files_give(module, section, monkeypatch):
    """Each generated block of docs/results.md, rebuilt from benchmarks/results/ (figures not written), equals the file."""
    results = (ROOT / "docs" / "results.md").read_text()
    benchmark = _benchmark_module(module)
    monkeypatch.setattr(benchmark, "save_figure", lambda *args, **kwargs: None)
    if module == "report":
        for plot in ("plot_curves", "plot_paths", "plot_exact_vs_subsampled"):  # their image paths, nothing drawn
            monkeypatch.setattr(benchmark, plot, lambda *args: str(args[-1].relative_to(ROOT)))
        built = benchmark.plans_section() if section == "plans" else benchmark.navigation_section(benchmark.load_runs())
    else:
        captured: dict[str, str] = {}
        monkeypatch.setattr(
            benchmark, "write_results_section", lambda lines, name: captured.setdefault(name, "\n".join(lines).rstrip())
        )
        benchmark.report(None)
        built = captured[section]
    assert built == _block(results, section), f"regenerate the {section} section of docs/results.md"


def test_a_continued_runs_log_starts_with_its_base_runs_rows(tmp_path):
    cheetah = _benchmark_module("cheetah_reproduce")
    base, new = tmp_path / "base.csv", tmp_path / "progress.csv"
    base.write_text("time/iterations,meta/post_adaptation_return\n1,-5.0\n2,-4.0\n")
    new.write_text("time/iterations,meta/post_adaptation_return\n1,3.0\n")
    cheetah._prepend_progress(base, new)
    assert new.read_text() == "time/iterations,meta/post_adaptation_return\n1,-5.0\n2,-4.0\n3,3.0\n"
    assert base.read_text().count("\n") == 3  # the base run's own log is left as it was


def test_every_cheetah_variant_has_a_label_and_a_paper_number():
    cheetah, report = _benchmark_module("cheetah_reproduce"), _benchmark_module()
    for algo in cheetah.ALGOS:
        assert algo in report.LABELS
        assert report.paper_algo(algo) in cheetah.ENVS["cheetah_dir"]["paper"]
    assert report.paper_algo("anil_trpo_ls08_cont") == "anil_trpo"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_and_images_resolve(page):
    text = page.read_text()
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = (page.parent / target.split("#")[0]).resolve()
        assert path.exists(), f"{page.name}: {target} does not exist"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_internal_wording_or_absolute_paths(page):
    text = page.read_text()
    assert not re.search(r"\bissue #?\d+|the issue's", text, flags=re.I), page.name
    assert "/work/" not in text and "../shared" not in text, page.name


def test_the_task_distribution_guide_runs_as_written():
    pytest.importorskip("mujoco")
    guide = ROOT / "docs" / "guide" / "task_distributions.md"
    blocks = re.findall(r"```python\n(.*?)```", guide.read_text(), flags=re.S)
    assert len(blocks) == 3  # the third, MetaWorld's own ids: test_the_metaworld_ids_block_runs_as_written
    namespace: dict = {}
    for index, block in enumerate(blocks[:2]):
        exec(compile(block, f"{guide}:block{index}", "exec"), namespace)
    assert len(namespace["tasks"]) == 4 and namespace["env"].num_envs == 4
    episodes = namespace["env"].episodes_by_task()
    assert set(episodes) == set(namespace["tasks"]) and all(len(e) >= 1 for e in episodes.values())


@pytest.mark.slow  # MetaWorld builds ML1 twice (its env and the adapter's): ~20 s on a busy machine
def test_the_metaworld_ids_block_runs_as_written():
    pytest.importorskip("metaworld")
    guide = ROOT / "docs" / "guide" / "task_distributions.md"
    block = re.findall(r"```python\n(.*?)```", guide.read_text(), flags=re.S)[2]
    namespace: dict = {}
    exec(compile(block, f"{guide}:block2", "exec"), namespace)
    env = namespace["model"].get_env()
    assert env.num_envs == 2 and env.split == "train" and len(env.sample_tasks(50, "test")) == 50
    env.close()
