"""Pictures: a series of intermediate goals as a grid of snapshots, like the paper's Fig. 4."""
from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from subgoal_common.geometry import FloatArray
from subgoal_common.scenario import Scenario
from subgoal_evaluation.field import draw_field

from .acquire import Series


def plot_series(scen: Scenario, start: FloatArray, series: Series, path: Path, title: str = "") -> None:
    """Initial state, then every intermediate goal with its group, index and target task."""
    panels = len(series) + 1
    cols = min(5, panels)
    rows = math.ceil(panels / cols)
    aspect = scen.height / scen.width
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 3.0 * rows * aspect + 0.6), squeeze=False)
    for n, ax in enumerate(axes.ravel()):
        if n >= panels:
            ax.axis("off")
            continue
        letter = chr(ord("a") + n) if n < 26 else str(n)
        if n == 0:
            draw_field(ax, scen, start)
            ax.set_title(f"({letter}) initial state", fontsize=9)
            continue
        m = n - 1
        task = int(series.task[m])
        draw_field(ax, scen, series.states[m], highlight=task)
        kind = "goal" if m == len(series) - 1 else f"group {int(series.group[m]) + 1}, j={int(series.index[m])}"
        ax.set_title(f"({letter}) {kind}: target {scen.objects[task].id}", fontsize=9)
    fig.suptitle(title or f"{scen.name}: series of {len(series)} intermediate goals "
                          f"({len(series.groups)} groups); dashed = goals", fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
