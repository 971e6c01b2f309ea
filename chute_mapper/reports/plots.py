"""PNG plots of evaluations and training curves (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def bars_by_group(table: dict[str, list[float]], groups: Sequence[int], ylabel: str, title: str, path: Path) -> Path:
    """One bar per policy and group; ``table[policy]`` lists the values in ``groups`` order."""
    # wide enough to tell the bars apart, never wider than a page can show
    fig, ax = plt.subplots(figsize=(min(14.0, max(6.4, 0.12 * len(groups) * max(1, len(table)))), 4.2))
    width = 0.8 / max(1, len(table))
    x = np.arange(len(groups))
    for k, (name, vals) in enumerate(table.items()):
        ax.bar(x + (k - (len(table) - 1) / 2) * width, vals, width, label=name)
    ax.set_xticks(x, [str(g) for g in groups])
    ax.set_xlabel("induction group")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=min(4, len(table)), loc="upper center", bbox_to_anchor=(0.5, -0.16), frameon=False)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def lines(series: dict[str, tuple[Sequence[float], Sequence[float]]], xlabel: str, ylabel: str, title: str,
          path: Path, logx: bool = False) -> Path:
    """One line per series; ``series[name]`` is its (x, y)."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for name, (x, y) in series.items():
        ax.plot(x, y, label=name, lw=1.4)
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
