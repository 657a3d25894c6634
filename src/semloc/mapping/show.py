"""A map drawn on its positions (``semloc map show``): rooms coloured, doors marked, node ids and classes.

    fig = map_figure(load_map("built.yaml"))
    open("map.png", "wb").write(png_bytes(fig))
"""
from __future__ import annotations

from typing import Optional

import numpy as np
from matplotlib.figure import Figure

from semloc.core.maps import WorldMap
from semloc.mapping.builder import MappingError

__all__ = ["map_figure", "maps_figure"]


def _draw(ax, world: WorldMap, title: Optional[str] = None, R=None, t=None, colour_of=None) -> None:
    from semloc.report.figures import PALETTE

    if not world.has_positions:
        raise MappingError(f"{world.path or world.name or 'the map'}: its nodes have no positions; nothing to draw "
                           "on (docs/map-format.md: position: [x, y])")
    P = world.positions()
    if R is not None:
        P = P @ np.asarray(R).T + np.asarray(t)
    colour = {s: PALETTE[k % len(PALETTE)] for k, s in enumerate(world.supernode_ids)}
    if colour_of:  # a built map's rooms in the colour of the true room they match
        colour = {s: colour_of.get(str(s)) or "#cccccc" for s in world.supernode_ids}
    for e in world.edges:
        a, b = P[world.node_index[e.a]], P[world.node_index[e.b]]
        ax.plot([a[0], b[0]], [a[1], b[1]], "-", color="#888888", lw=1.0, zorder=1)
    for k, n in enumerate(world.nodes):
        c = colour[n.supernode]
        if n.kind == "door":
            ax.scatter([P[k, 0]], [P[k, 1]], marker="s", s=110, facecolor="white", edgecolor="black", lw=2, zorder=3)
        else:
            ax.scatter([P[k, 0]], [P[k, 1]], marker="o", s=60, color=c, edgecolor="black", lw=0.5, zorder=2)
        ax.annotate(f"{n.id} {n.object}", P[k], textcoords="offset points", xytext=(4, 4), fontsize=7, zorder=4)
    for s in world.supernodes:
        lab = f"{s.id}" + (f" ({s.scene})" if s.scene else "")
        ax.scatter([], [], marker="o", color=colour[s.id], label=lab)
    ax.scatter([], [], marker="s", facecolor="white", edgecolor="black", label="door")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"x (m, frame {world.frame})")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title or (world.name or world.path or "map"), fontsize=9)


def map_figure(world: WorldMap, title: Optional[str] = None) -> Figure:
    """The graph of ``world`` on its node positions (matplotlib Agg figure, no pyplot state)."""
    fig = Figure(figsize=(7, 6))
    _draw(fig.add_subplot(1, 1, 1), world, title)
    return fig


def maps_figure(built: WorldMap, truth: WorldMap, comparison: dict) -> Figure:
    """The built map (aligned onto the true one by the comparison) beside the true map."""
    fig = Figure(figsize=(13, 6))
    a = comparison["alignment"]
    c, s = np.cos(a["yaw"]), np.sin(a["yaw"])
    from semloc.report.figures import PALETTE

    true_colour = {s: PALETTE[k % len(PALETTE)] for k, s in enumerate(truth.supernode_ids)}
    of = {b: true_colour.get(t) for b, t in comparison["room_match"].items()}
    _draw(fig.add_subplot(1, 2, 1), built, f"built ({comparison['matched']}/{comparison['true_nodes']} nodes "
                                             f"matched), aligned", np.array([[c, -s], [s, c]]), a["t"], of)
    _draw(fig.add_subplot(1, 2, 2), truth, "true map")
    return fig
