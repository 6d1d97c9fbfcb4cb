"""Sphinx configuration of the sb3_meta docs (``make docs``: warnings are errors).

Sphinx with autodoc, as Stable-Baselines3 and sb3-contrib use, so that the API reference is written the same way
(``:param x:`` docstrings) and users find the layout they know; MyST for the Markdown pages, which also read on
GitHub; myst-nb to execute the notebooks at build time in quick mode (``SB3_META_QUICK=1``), so their pictures show.
"""

from __future__ import annotations

import os
import pathlib
import shutil

import sb3_meta

HERE = pathlib.Path(__file__).resolve().parent

# The notebooks live in notebooks/ (where people open them); the build executes copies, in quick mode.
os.environ.setdefault("SB3_META_QUICK", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("TQDM_DISABLE", "1")  # no widgets in a static page
(HERE / "notebooks").mkdir(exist_ok=True)
for notebook in sorted((HERE.parent / "notebooks").glob("*.ipynb")):
    target = HERE / "notebooks" / notebook.name
    if not target.exists() or target.read_bytes() != notebook.read_bytes():
        shutil.copyfile(notebook, target)

project = "sb3_meta"
author = "the sb3_meta developers"
copyright = "2026, the sb3_meta developers"
release = version = sb3_meta.__version__

extensions = ["myst_nb", "sphinx.ext.autodoc", "sphinx.ext.viewcode"]
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

nb_execution_mode = "force"
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_execution_show_tb = True

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"show-inheritance": True}

html_theme = "sphinx_rtd_theme"
html_title = f"sb3_meta {release}"
html_static_path: list[str] = []
