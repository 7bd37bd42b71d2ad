"""Pictures of a run: `trajectory.png` (the whole run) and `snapshot_<t>.png` (one moment), like
the paper's Fig. 8. Input is what `subgoal_evaluation.summary` computes; matplotlib only (Agg)."""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon
from subgoal_common.geometry import rect_corners
from subgoal_common.scenario import Scenario

from .field import COLORS, draw_field
from .summary import Pose, RunRecords, Snapshot, discoveries, pose_at

SENSING_RADIUS_M = 0.8  # drawn around the robot in snapshots (the explorer's default)


def _state(scen: Scenario, poses: Mapping[str, Sequence[float] | None]) -> np.ndarray:
    """(n, 3) poses in scenario order; objects without a pose at their scenario start."""
    rows = []
    for o in scen.objects:
        p = poses.get(o.id)
        rows.append(list(p)[:3] if p is not None else list(o.start))
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def _figure(scen: Scenario) -> tuple[Figure, Axes]:
    width = 6.5
    fig, ax = plt.subplots(figsize=(width, width * scen.height / scen.width * 0.92 + 0.6))
    return fig, ax


def _robot(ax: Axes, pose: Pose, radius: float, color: str = "black", alpha: float = 1.0) -> None:
    ax.add_patch(Circle((pose[0], pose[1]), radius, fill=False, lw=1.5, color=color, alpha=alpha))
    ax.plot([pose[0], pose[0] + radius * math.cos(pose[2])], [pose[1], pose[1] + radius * math.sin(pose[2])],
            color=color, lw=1.5, alpha=alpha)


def _save(fig: Figure, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_trajectory(scen: Scenario, records: RunRecords, summary: Mapping[str, Any], path: Path) -> None:
    """The field, the robot's path, each object at its start (light), final pose (solid) and goal
    (dashed), and where the robot was when each object was discovered (star + time)."""
    rec = records.sorted()
    finals = {oid: o.get("final_pose") for oid, o in summary.get("objects", {}).items()}
    fig, ax = _figure(scen)
    draw_field(ax, scen, _state(scen, finals))
    first = rec.sim_objects[0].poses if rec.sim_objects else {}
    for k, o in enumerate(scen.objects):
        start = first.get(o.id, o.start)
        color = COLORS[k % len(COLORS)]
        ax.add_patch(Polygon(rect_corners(start, o.size), closed=True, color=color, alpha=0.22, lw=0))
        ax.text(start[0], start[1], o.id, ha="center", va="center", fontsize=7, color=color, alpha=0.8)
    robot = rec.robot or rec.localized
    if robot:
        xy = np.array([p.pose[:2] for p in robot])
        ax.plot(xy[:, 0], xy[:, 1], color="black", lw=0.9, alpha=0.75, label="robot path")
        ax.plot(*xy[0], marker="o", ms=7, mfc="white", mec="black", ls="none", label="start")
        ax.plot(*xy[-1], marker="s", ms=6, color="black", ls="none", label="end")
    for oid, t in sorted(discoveries(summary.get("timeline", [])).items(), key=lambda kv: kv[1]):
        where = pose_at(robot, t)
        if where is None:
            continue
        k = scen.index(oid) if oid in scen.object_ids else 0
        ax.plot(where[0], where[1], marker="*", ms=13, color=COLORS[k % len(COLORS)], mec="black", mew=0.6,
                ls="none")
        ax.annotate(f"{oid} found {t:.0f} s", (where[0], where[1]), textcoords="offset points", xytext=(6, 5),
                    fontsize=7)
    verdict = "success" if summary.get("success") else "FAILED"
    dist = summary.get("moving_distance_m")
    sim = summary.get("sim_time_s")
    ax.set_title(f"{scen.name}: {verdict}, moving distance {dist if dist is not None else '-'} m, "
                 f"sim time {sim if sim is not None else '-'} s\nlight: start, solid: final, dashed: goal, "
                 f"star: robot where an object was discovered", fontsize=8)
    if robot:
        ax.legend(loc="lower right", fontsize=7, framealpha=0.8)
    _save(fig, path)


def _describe(snap: Snapshot) -> str:
    parts = [f"t = {snap.t:.1f} s"]
    ex = snap.executive
    if ex is not None:
        text = f"executive {ex.get('state', '?')}"
        task = ex.get("task")
        if isinstance(task, Mapping) and task.get("id"):
            text += f" (task {task.get('id')} -> {task.get('purpose', '?')})"
        parts.append(text)
    xp = snap.exploration
    if xp is not None:
        cov = xp.get("coverage")
        parts.append(f"explorer {xp.get('state', '?')}" + (f" {100 * cov:.0f} % covered"
                                                           if isinstance(cov, int | float) else ""))
    return ", ".join(parts)


def plot_snapshot(scen: Scenario, snap: Snapshot, path: Path) -> None:
    """One moment: the objects (unrecognized ones labelled so), the robot with its sensing circle
    and path so far, and the executive's current intermediate goal (thick dotted outlines)."""
    fig, ax = _figure(scen)
    draw_field(ax, scen, _state(scen, snap.objects))
    for o in scen.objects:
        if snap.objects_source == "ground truth" and o.id not in snap.recognized and o.id in snap.objects:
            p = snap.objects[o.id]
            ax.text(p[0], p[1] - 0.1, "not found yet", ha="center", va="top", fontsize=6, color="dimgray")
    for label, pts in snap.intermediate:
        ax.add_patch(Polygon(np.array(pts), closed=True, fill=False, ls=":", lw=2.2, color="magenta"))
        if label:
            cx, cy = np.mean(np.array(pts), axis=0)
            ax.text(cx, cy + 0.12, label, ha="center", fontsize=7, color="magenta")
    if snap.path:
        xy = np.array([p[:2] for p in snap.path])
        ax.plot(xy[:, 0], xy[:, 1], color="black", lw=0.7, alpha=0.4)
    if snap.robot is not None:
        _robot(ax, snap.robot, scen.robot_radius)
        ax.add_patch(Circle(snap.robot[:2], SENSING_RADIUS_M, fill=False, ls="--", lw=0.6, color="gray"))
    source = f"objects: {snap.objects_source or 'none'}"
    if snap.intermediate_source:
        source += f", intermediate goal (dotted): from {snap.intermediate_source}"
    sel = snap.selection
    if sel is not None:
        if sel.get("kind") == "library":
            source += (f"\nselected for {'+'.join(map(str, sel.get('goal_set') or []))}: series {sel.get('series')}, "
                       f"goal {sel.get('index')} ({sel.get('remaining')} to go)")
        else:
            source += f"\nselected for {'+'.join(map(str, sel.get('goal_set') or []))}: {sel.get('kind')}"
    ax.set_title(f"{scen.name}: {_describe(snap)}\n{source}", fontsize=8)
    _save(fig, path)
