"""Pictures of maps, fields, paths and convergence (matplotlib, object API, headless-safe).

Every function returns its ``matplotlib.figure.Figure``. Figures are created with
``matplotlib.figure.Figure`` (not pyplot), so nothing is registered globally and they work
with any backend, Agg included; save them with ``fig.savefig(path)``. Pass ``ax=`` to draw
into an existing axes instead (its figure is returned).

Coordinates: a cell (row, col) is drawn at x = col, y = row, row 0 at the top, like the map.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["plot_map", "plot_potential", "plot_convergence"]

START_STYLE = dict(marker="s", color="limegreen", markeredgecolor="black", markersize=9, linestyle="none")
GOAL_STYLE = dict(marker="o", color="red", markeredgecolor="black", markersize=10, linestyle="none")
PATH_COLORS = ("tab:blue", "tab:orange", "tab:purple", "tab:cyan", "tab:brown", "tab:pink",
               "tab:olive", "tab:green", "tab:gray", "gold")


def _new_axes(ax, figsize):
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()


def _figsize(shape, extra_w=0.0):
    h, w = shape
    scale = 7.0 / max(h, w)
    # at least 6 inches wide, so that the legend under a tall, narrow map is not clipped
    return (max(6.0, w * scale + extra_w), max(3.0, h * scale + 1.6))


def _grid_of(obj):
    """(occupancy (H, W) bool, goal or None) from a grid, an OccupancyMap or a Solution."""
    if hasattr(obj, "potential") and hasattr(obj, "occupied"):
        if obj.batched:
            raise TypeError("plot a single map: index a batched Solution first, sol[i]")
        return np.asarray(obj.occupied, bool), np.asarray(obj.goal)
    if hasattr(obj, "grid"):
        return np.asarray(obj.grid, bool), None
    g = np.asarray(obj)
    if g.ndim != 2:
        raise ValueError(f"expected a 2-D occupancy grid, got shape {g.shape}")
    return g.astype(bool), None


def _path_list(paths):
    """A list of (n, 2) float arrays from a Path (one or many), a Streamline, an array or a list."""
    if paths is None:
        return []
    if hasattr(paths, "codes") and hasattr(paths, "buffer"):  # hpf_jax.paths.Path
        if paths.single:
            return [np.asarray(paths.cells, float)]
        out = []
        for p in paths:
            out.extend(_path_list(p))
        return out
    if hasattr(paths, "points") and hasattr(paths, "status"):  # Streamline
        return [np.asarray(paths.points, float)]
    if isinstance(paths, np.ndarray) and paths.ndim == 2:
        return [paths.astype(float)]
    out = []
    for p in paths:
        out.extend(_path_list(p))
    return out


def _draw_overlays(ax, starts, goal, paths, labels):
    plist = _path_list(paths)
    for i, p in enumerate(plist):
        if len(p) == 0:
            continue
        if labels is not None and i < len(labels):
            label = labels[i]
        else:
            label = "path" if len(plist) == 1 else f"path {i + 1}"
        ax.plot(p[:, 1], p[:, 0], "-", color=PATH_COLORS[i % len(PATH_COLORS)], linewidth=1.8,
                label=label, gid="path")
    if starts is None and plist:
        starts = np.array([p[0] for p in plist if len(p)])
    if starts is not None:
        s = np.asarray(starts, float).reshape(-1, 2)
        ax.plot(s[:, 1], s[:, 0], label="start", gid="start", **START_STYLE)
    if goal is not None:
        g = np.asarray(goal, float).reshape(-1, 2)
        ax.plot(g[:, 1], g[:, 0], label="goal", gid="goal", **GOAL_STYLE)


def _finish_axes(ax, shape, title):
    h, w = shape
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_xlabel("column")
    ax.set_ylabel("row")
    if title:
        ax.set_title(title)
    _legend(ax)


def _legend(ax, extra=()):
    """Legend below the axes, out of the picture's way."""
    handles, labels = ax.get_legend_handles_labels()
    handles = list(handles) + list(extra)
    if handles:
        # as many columns as the figure's width holds (about 2.8 inches per label)
        ncol = max(1, min(3, len(handles), int(ax.figure.get_figwidth() // 2.8)))
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09),
                  ncol=ncol, fontsize="small", frameon=False)


def plot_map(grid_or_map_or_sol, starts=None, goal=None, paths=None, ax=None, *, title=None,
             labels=None):
    """The map (obstacles black, free cells white) with start(s) as green squares, the goal as
    a red circle and path(s) drawn over it.

    Args:
      grid_or_map_or_sol: (H, W) occupancy, an ``OccupancyMap`` or a single-map ``Solution``
        (its goal is drawn unless ``goal`` is given).
      starts: (row, col) or (K, 2); default: the first cell of each path.
      goal: (row, col) or (G, 2).
      paths: a ``Path`` (one or many), a ``Streamline``, an (n, 2) array or a list of them.
      labels: legend labels for the paths, in order.
    """
    occ, sol_goal = _grid_of(grid_or_map_or_sol)
    goal = sol_goal if goal is None else goal
    fig, ax = _new_axes(ax, _figsize(occ.shape, extra_w=0.6))
    ax.imshow(np.where(occ, 0.0, 1.0), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    _draw_overlays(ax, starts, goal, paths, labels)
    _finish_axes(ax, occ.shape, title)
    return fig


def plot_potential(sol, paths=None, starts=None, ax=None, *, title=None, contours: int = 12,
                   labels=None, mark_stuck: bool = True):
    """The solved field as log10(1 - phi) (0 at the goal, more negative farther away), walls
    masked, with contour lines and a colour bar; flat cells (where 1 - phi underflowed to 0,
    log = -inf) are shaded in a distinct colour and stuck cells (no strictly better
    neighbour) marked, when present. Paths and starts are drawn over it.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from .paths import stuck_mask

    if sol.batched:
        raise TypeError("plot a single map: index a batched Solution first, sol[i]")
    occ = np.asarray(sol.occupied, bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        L = np.asarray(sol.log_distance(), np.float64) / math.log(10.0)
    reach = np.asarray(sol.reachable, bool)
    finite = np.isfinite(L) & ~occ
    # free cells not connected to the goal (enclosed pockets) have no field at all: they are
    # drawn and named apart from the flat cells, which are reachable but without a value
    pocket = ~occ & ~reach
    flat = ~occ & reach & ~np.isfinite(L)
    fig, ax = _new_axes(ax, _figsize(occ.shape, extra_w=1.6))
    ax.imshow(np.where(occ, 0.0, 1.0), cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    shown = np.ma.masked_array(L, mask=~finite)
    if finite.any():
        lo, hi = float(L[finite].min()), float(L[finite].max())
        if lo == hi:
            lo -= 1.0
        im = ax.imshow(shown, cmap="viridis", vmin=lo, vmax=hi, interpolation="nearest")
        cb = fig.colorbar(im, ax=ax, shrink=0.85, pad=0.02)
        cb.set_label("log10(1 - φ): 0 at the goal, more negative = farther")
        if contours and finite.sum() > 4 and hi > lo:
            levels = np.linspace(lo, hi, contours + 2)[1:-1]
            ax.contour(np.ma.masked_array(np.where(finite, L, lo), mask=~finite), levels=levels,
                       colors="white", linewidths=0.6, alpha=0.7)
    handles = []
    if pocket.any():
        ax.imshow(np.ma.masked_array(np.ones_like(L), mask=~pocket), cmap=ListedColormap(["#b8b8d8"]),
                  vmin=0, vmax=1, interpolation="nearest")
        handles.append(Patch(facecolor="#b8b8d8", edgecolor="none",
                             label=f"unreachable from the goal ({int(pocket.sum())} cells)"))
    if flat.any():
        ax.imshow(np.ma.masked_array(np.ones_like(L), mask=~flat), cmap=ListedColormap(["#f4a6c0"]),
                  vmin=0, vmax=1, interpolation="nearest")
        why = "no value (solve unconverged)" if sol.form.never_underflows else "1 - φ underflowed to 0"
        handles.append(Patch(facecolor="#f4a6c0", edgecolor="none",
                             label=f"flat, {why} ({int(flat.sum())} cells)"))
    if mark_stuck:
        stuck = stuck_mask(sol) & ~flat
        if stuck.any():
            rr, cc = np.nonzero(stuck)
            ax.plot(cc, rr, "x", color="magenta", markersize=4, label=f"stuck cells{' outside flat areas' if flat.any() else ''} ({int(stuck.sum())})",
                    gid="stuck")
    _draw_overlays(ax, starts, np.asarray(sol.goal), paths, labels)
    if title is None:
        steps = "factorizations" if sol.method == "direct" else "sweeps"
        title = f"{sol.method}, {sol.formulation} formulation, {int(sol.iterations)} {steps}"
    _finish_axes(ax, occ.shape, title)
    _legend(ax, handles)
    return fig


def plot_convergence(histories: dict, ax=None, *, title="Convergence", tol=None):
    """The change between sweeps (max norm) per sweep for each method, log scale y.

    Args:
      histories: ``{name: 1-D array}`` (e.g. ``Solution.history``; NaN entries are skipped).
      tol: draw the tolerance as a dashed line.
    """
    fig, ax = _new_axes(ax, (7.0, 4.2))
    for i, (name, h) in enumerate(histories.items()):
        h = np.asarray(h, np.float64).ravel()
        k = np.arange(1, h.size + 1)
        good = np.isfinite(h) & (h > 0)
        ax.semilogy(k[good], h[good], label=str(name), color=PATH_COLORS[i % len(PATH_COLORS)])
    if tol is not None:
        ax.axhline(tol, color="black", linestyle="--", linewidth=0.8, label=f"tol = {tol:g}")
    ax.set_yscale("log")
    ax.set_xlabel("sweep")
    ax.set_ylabel("max change between sweeps")
    ax.grid(True, which="major", alpha=0.3)
    if title:
        ax.set_title(title)
    if histories or tol is not None:
        ax.legend()
    return fig
