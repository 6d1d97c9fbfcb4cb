"""Figures the CLI and the benchmarks draw: return and success against adaptation steps."""

from __future__ import annotations

from typing import Any

from sb3_meta.common.io import save_figure

__all__ = ["plot_adaptation"]


def plot_adaptation(result: Any, path: str, title: str) -> str:
    """Return and success rate (mean ± std over tasks) against the number of adaptation steps, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, right) = plt.subplots(1, 2, figsize=(9, 3.4))
    result.plot(ax=left, metric="return")
    result.plot(ax=right, metric="success")
    figure.suptitle(title)
    figure.tight_layout()
    save_figure(figure, path, dpi=110)
    plt.close(figure)
    return path
