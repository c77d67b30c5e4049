"""Pictures of solved voxel grids: slices of the field with paths projected onto them
(``plot_slices``) and a 3D view of paths among the occupied voxels (``plot_3d``).

matplotlib is imported inside the functions, so ``hpf_jax.voxels`` works without it. As in
``hpf_jax.plotting``, figures are made with ``matplotlib.figure.Figure`` (nothing registered
with pyplot, any backend); save them with ``fig.savefig(path)``.

Both take the ``Solution`` of ``voxels.solve`` and paths from ``voxels.trace`` (a ``Path``
of one or many paths), ``voxels.streamline`` (a ``Streamline``), (n, 3) arrays of
(z, row, col) points, or a list of them. The artists carry a ``gid`` (``"path"``,
``"path-at-level"``, ``"path-projection"``, ``"start"``, ``"goal"``, ``"voxels"``) so
that they can be found in the figure.
"""

from __future__ import annotations

import math

import numpy as np

from ..plotting import GOAL_STYLE, PATH_COLORS, START_STYLE

__all__ = ["plot_slices", "plot_3d"]

AXIS_NAMES = ("z", "row", "col")
#: ``plot_3d``'s default cap on the occupied voxels drawn.
MAX_VOXELS = 3000


def _voxel_solution(sol, who):
    """(occupied (D, H, W) bool, goal (3,)) of a single voxel grid's Solution; a TypeError
    for anything else."""
    if not (hasattr(sol, "potential") and hasattr(sol, "occupied") and hasattr(sol, "goal")):
        raise TypeError(f"{who} takes the Solution of a voxel grid (voxels.solve), got {type(sol).__name__}")
    occ = np.asarray(sol.occupied, bool)
    goal = np.asarray(sol.goal)
    if occ.ndim != 3 or goal.shape != (3,):
        what = {(2, 1): "a 2D map's", (3, 2): "a batch of 2D maps",
                (4, 2): "a batch of voxel grids (index it: sol[i])"}.get((occ.ndim, goal.ndim), f"of a {occ.ndim}-D array")
        raise TypeError(f"{who} takes the Solution of one voxel grid (voxels.solve); this Solution is "
                        f"{what} (2D maps are drawn by hpf_jax.plotting)")
    return occ, goal


def _path_list(paths, shape):
    """A list of (points (n, 3) float, cells: bool) from the accepted path types; points must
    have three coordinates and lie inside a grid of ``shape``."""
    if paths is None:
        return []
    if hasattr(paths, "codes") and hasattr(paths, "buffer"):  # a traced Path
        if np.shape(paths.buffer)[-1] != 3:
            raise ValueError(f"a path of {np.shape(paths.buffer)[-1]}-D cells (a 2D map's); this is a "
                             f"{'x'.join(map(str, shape))} voxel grid: draw it with hpf_jax.plotting")
        if paths.single:
            out = [(np.asarray(paths.cells, np.float64), True)]
        else:
            out = [(np.asarray(c, np.float64), True) for c in paths.all_cells]
    elif hasattr(paths, "points") and hasattr(paths, "status"):  # a Streamline
        out = [(np.asarray(paths.points, np.float64), False)]
    elif isinstance(paths, np.ndarray) and paths.ndim == 2:
        out = [(paths.astype(np.float64), np.issubdtype(paths.dtype, np.integer))]
    else:
        out = []
        for p in paths:
            out.extend(_path_list(p, shape))
        return out
    for pts, _ in out:
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"a path must be (n, 3) (z, row, col) points in a voxel grid, got shape {pts.shape}")
        if len(pts):
            vox = np.floor(pts + 0.5).astype(np.int64)
            outside = ~np.all((vox >= 0) & (vox < np.asarray(shape)), axis=1)
            if outside.any():
                i = int(np.argmax(outside))
                raise ValueError(f"path point {i} ({', '.join(f'{v:g}' for v in pts[i])}) lies outside the "
                                 f"{'x'.join(map(str, shape))} voxel grid: a path of another grid?")
    return out


def _log10_field(sol, occ):
    with np.errstate(divide="ignore", invalid="ignore"):
        L = np.asarray(sol.log_distance(), np.float64) / math.log(10.0)
    return np.where(occ, -np.inf, L)


def _default_levels(n, paths, goal, axis, count=4):
    """The goal's level, the first path's start level and evenly spaced levels between the
    ends of the axis, ``count`` in all at most, sorted."""
    want = [int(goal[axis])]
    if paths:
        want.append(int(math.floor(paths[0][0][0, axis] + 0.5)))
    for v in np.linspace(0, n - 1, count + 2)[1:-1].round().astype(int):
        if len(set(want)) >= min(count, n):
            break
        want.append(int(v))
    return sorted(set(want))


def _name(i, n, labels):
    if labels is not None and i < len(labels):
        return str(labels[i])
    return "path" if n == 1 else f"path {i + 1}"


def plot_slices(sol, paths=None, *, levels=None, axis: int = 0, ncols: int | None = None, ax=None,
                title=None, labels=None):
    """Slices of the solved field, one panel per level along ``axis``, with the occupied
    voxels and the path(s) projected onto every slice.

    Each panel shows log10(1 - phi) of the free voxels (0 at the goal, more negative
    farther; one colour scale for all panels), occupied voxels black and free voxels without
    a value (unreachable, or a flat field) white. A path is drawn twice: its whole length
    projected onto the slice as a thin dashed line (gid ``"path-projection"``), and its
    points lying in that slice (their voxel's index along ``axis`` equals the level) as
    filled dots (gid ``"path-at-level"``, only on panels that have such points). The start
    and the goal are drawn filled on their own level, hollow (projected) elsewhere.

    Panel coordinates: slicing along axis 0 (height), x = col and y = row with row 0 at the
    top, as the 2D pictures; along axis 1, x = col and y = z; along axis 2, x = row and
    y = z, z upward in both.

    Args:
      sol: the ``Solution`` of ``voxels.solve``.
      paths: a ``Path``, a ``Streamline``, an (n, 3) array, or a list of them.
      levels: an int or a list of indices along ``axis``; default: the goal's level, the
        first path's start level and evenly spaced ones, 4 in all (fewer on a short axis).
      axis: 0 (horizontal slices, the default), 1 or 2.
      ncols: panels per row (default up to 4).
      ax: draw one level into this axes (its figure is returned).
      title: the figure's title.
      labels: legend labels for the paths, in order.

    Returns the ``matplotlib.figure.Figure``; its first axes are the panels, in level order,
    then the colour bar.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure

    occ, goal = _voxel_solution(sol, "plot_slices")
    if axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0 (z), 1 (row) or 2 (col), got {axis!r}")
    plist = _path_list(paths, occ.shape)
    n = occ.shape[axis]
    if levels is None:
        levels = _default_levels(n, plist, goal, axis)
    levels = [int(v) for v in np.atleast_1d(levels)]
    if not levels:
        raise ValueError("levels is empty: give at least one level")
    for v in levels:
        if not 0 <= v < n:
            raise ValueError(f"level {v} lies outside axis {axis} ({AXIS_NAMES[axis]}) of length {n}")
    if ax is not None and len(levels) != 1:
        raise ValueError(f"ax= draws one level, got {len(levels)} levels")
    u, v_ = [a for a in range(3) if a != axis]  # image rows, image columns
    L = _log10_field(sol, occ)
    finite = np.isfinite(L)
    lo, hi = (float(L[finite].min()), float(L[finite].max())) if finite.any() else (-1.0, 0.0)
    if lo == hi:
        lo -= 1.0
    origin = "upper" if axis == 0 else "lower"

    if ax is None:
        ncols = min(len(levels), 4) if ncols is None else max(1, int(ncols))
        nrows = -(-len(levels) // ncols)
        hu, wv = occ.shape[u], occ.shape[v_]
        panel = 3.6 / max(hu, wv)
        fig = Figure(figsize=(max(5.0, ncols * wv * panel + 1.2), nrows * hu * panel + 1.4),
                     layout="constrained")
        axes = list(np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False).ravel()))
        for extra in axes[len(levels):]:
            extra.remove()
        axes = axes[:len(levels)]
    else:
        fig, axes = ax.figure, [ax]

    im = None
    for a, level in zip(axes, levels):
        o2 = np.take(occ, level, axis=axis)
        L2 = np.take(L, level, axis=axis)
        a.imshow(np.where(o2, 0.0, 1.0), cmap=ListedColormap(["black", "white"]), vmin=0, vmax=1,
                 interpolation="nearest", origin=origin)
        f2 = np.isfinite(L2)
        im = a.imshow(np.ma.masked_array(L2, mask=~f2), cmap="viridis", vmin=lo, vmax=hi,
                      interpolation="nearest", origin=origin)
        for i, (pts, _) in enumerate(plist):
            if not len(pts):
                continue
            color = PATH_COLORS[i % len(PATH_COLORS)]
            name = _name(i, len(plist), labels)
            a.plot(pts[:, v_], pts[:, u], "--", color=color, linewidth=1.0, alpha=0.8,
                   label=f"{name}, projected", gid="path-projection")
            here = np.floor(pts[:, axis] + 0.5).astype(np.int64) == level
            if here.any():
                a.plot(pts[here, v_], pts[here, u], "o", color=color, markeredgecolor="black",
                       markeredgewidth=0.5, markersize=4, linestyle="none",
                       label=f"{name}, in this slice", gid="path-at-level")
        if plist and len(plist[0][0]):
            s = plist[0][0][0]
            on = int(math.floor(s[axis] + 0.5)) == level
            style = dict(START_STYLE, markersize=7)
            if not on:
                style.update(markerfacecolor="none", markeredgecolor="limegreen")
            a.plot([s[v_]], [s[u]], label="start" if on else "start, projected", gid="start", **style)
        on = int(goal[axis]) == level
        style = dict(GOAL_STYLE, markersize=8)
        if not on:
            style.update(markerfacecolor="none", markeredgecolor="red")
        a.plot([goal[v_]], [goal[u]], label="goal" if on else "goal, projected", gid="goal", **style)
        hu, wv = o2.shape
        a.set_xlim(-0.5, wv - 0.5)
        a.set_ylim(hu - 0.5, -0.5) if origin == "upper" else a.set_ylim(-0.5, hu - 0.5)
        a.set_xlabel(AXIS_NAMES[v_])
        a.set_ylabel(AXIS_NAMES[u])
        a.set_title(f"{AXIS_NAMES[axis]} = {level}", fontsize="medium")
    cb = fig.colorbar(im, ax=axes, shrink=0.85, pad=0.02)
    cb.set_label("log10(1 - φ): 0 at the goal")
    # one legend for the figure, each label once
    seen = {}
    for a in axes:
        for h, lab in zip(*a.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    if seen and ax is None:
        fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncol=min(4, len(seen)),
                   fontsize="small", frameon=False)
    elif seen:
        ax.legend(list(seen.values()), list(seen), fontsize="small", frameon=False)
    if title:
        fig.suptitle(title)
    return fig


def surface_voxels(occupied, *, boundary: bool = False) -> np.ndarray:
    """Occupied voxels with at least one free face neighbour: the surface that free space
    sees, (D, H, W) bool. The space outside the grid counts as occupied. With
    ``boundary=False`` the voxels on the grid's own six faces are left out (a world's outer
    box, floor and ceiling would hide the inside)."""
    occ = np.asarray(occupied, bool)
    free = np.pad(~occ, 1, constant_values=False)
    near = np.zeros(occ.shape, bool)
    for a in range(3):
        for s in (-1, 1):
            near |= np.roll(free, s, axis=a)[1:-1, 1:-1, 1:-1]
    out = occ & near
    if not boundary:
        out[0] = out[-1] = False
        out[:, 0] = out[:, -1] = False
        out[:, :, 0] = out[:, :, -1] = False
    return out


def plot_3d(sol, paths=None, *, max_voxels: int = MAX_VOXELS, boundary: bool = False, ax=None,
            title=None, elev: float = 28.0, azim: float = -60.0, labels=None):
    """A 3D view (mpl_toolkits.mplot3d) of path(s) among the occupied voxels.

    Drawing every occupied voxel would hide the paths and take long, so only the surface
    voxels are drawn (``surface_voxels``: occupied with a free face neighbour; the grid's
    own outer faces left out unless ``boundary=True``), as small translucent grey squares
    (gid ``"voxels"``), and when there are more than ``max_voxels`` of them an evenly
    strided subset of ``max_voxels`` (every k-th in (z, row, col) order, so the same picture
    each time). Paths are lines (gid ``"path"``), the start a green square, the goal a red
    dot.

    Axes: x = col, y = row (row 0 at the back, as the top of a 2D map), z = height.

    Args:
      sol: the ``Solution`` of ``voxels.solve``.
      paths: a ``Path``, a ``Streamline``, an (n, 3) array, or a list of them.
      max_voxels: most occupied voxels drawn (0: none).
      boundary: draw the surface voxels on the grid's faces too.
      ax: an existing 3D axes (``projection="3d"``) to draw into.
      elev, azim: the view angles, degrees.
      labels: legend labels for the paths, in order.

    Returns the ``matplotlib.figure.Figure``.
    """
    occ, goal = _voxel_solution(sol, "plot_3d")
    plist = _path_list(paths, occ.shape)
    max_voxels = int(max_voxels)
    if max_voxels < 0:
        raise ValueError(f"max_voxels must be >= 0, got {max_voxels}")
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7.5, 6.5), layout="constrained")
        ax = fig.add_subplot(projection="3d")
    elif getattr(ax, "name", "") != "3d":
        raise ValueError("plot_3d draws into a 3D axes: fig.add_subplot(projection='3d')")
    fig = ax.figure
    d, h, w = occ.shape
    vox = np.argwhere(surface_voxels(occ, boundary=boundary))
    if len(vox) > max_voxels:
        vox = vox[np.linspace(0, len(vox) - 1, max_voxels).round().astype(int)] if max_voxels else vox[:0]
    shown = len(vox)
    total = int(surface_voxels(occ, boundary=boundary).sum())
    ax.plot(vox[:, 2], vox[:, 1], vox[:, 0], linestyle="none", marker="s", markersize=3,
            color="0.45", alpha=0.18, gid="voxels",
            label=f"occupied surface voxels ({shown}" + (f" of {total})" if shown < total else ")"))
    for i, (pts, _) in enumerate(plist):
        if len(pts):
            name = _name(i, len(plist), labels)
            ax.plot(pts[:, 2], pts[:, 1], pts[:, 0], "-", color=PATH_COLORS[i % len(PATH_COLORS)],
                    linewidth=2.4, label=name, gid="path")
    if plist and len(plist[0][0]):
        s = plist[0][0][0]
        ax.plot([s[2]], [s[1]], [s[0]], label="start", gid="start", **START_STYLE)
    ax.plot([goal[2]], [goal[1]], [goal[0]], label="goal", gid="goal", **GOAL_STYLE)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_zlim(-0.5, d - 0.5)
    ax.set_box_aspect((w, h, d))
    ax.set_xlabel("col")
    ax.set_ylabel("row")
    ax.set_zlabel("z")
    ax.view_init(elev=elev, azim=azim)
    if title:
        ax.set_title(title)
    ax.legend(loc="upper left", fontsize="small", frameon=False)
    return fig
