"""The field as every picture draws it: walls, static boxes, goal outlines and the objects."""
from __future__ import annotations

from matplotlib.axes import Axes
from matplotlib.patches import Polygon, Rectangle
from subgoal_common.geometry import FloatArray, rect_corners
from subgoal_common.scenario import Scenario

COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink",
          "tab:olive", "tab:cyan", "tab:gray", "gold", "navy")


def draw_field(ax: Axes, scen: Scenario, state: FloatArray, highlight: int | None = None,
               goals: bool = True, ids: tuple[str, ...] | None = None) -> None:
    """The field, static obstacles, goal outlines (dashed) and the objects of `state`."""
    ids = ids or scen.object_ids
    ax.add_patch(Rectangle((0, 0), scen.width, scen.height, fill=False, lw=1.5, color="black"))
    for box in scen.obstacles:
        ax.add_patch(Rectangle((box.x, box.y), box.width, box.height, color="dimgray"))
    index = {o.id: k for k, o in enumerate(scen.objects)}
    for n, oid in enumerate(ids):
        k = index[oid]
        obj = scen.objects[k]
        color = COLORS[k % len(COLORS)]
        if goals:
            g = rect_corners(obj.goal, obj.size)
            ax.add_patch(Polygon(g, closed=True, fill=False, ls="--", lw=1.0, color=color))
        c = rect_corners(state[n], obj.size)
        ax.add_patch(Polygon(c, closed=True, color=color, alpha=0.85,
                             ec="black" if highlight == n else color, lw=2.5 if highlight == n else 0.5))
        front = 0.5 * (c[1] + c[2])
        ax.plot([state[n][0], front[0]], [state[n][1], front[1]], color="black", lw=0.8)
        ax.text(state[n][0], state[n][1], oid, ha="center", va="center", fontsize=8, color="white", weight="bold")
    ax.set_xlim(-0.05, scen.width + 0.05)
    ax.set_ylim(-0.05, scen.height + 0.05)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
