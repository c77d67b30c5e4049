"""``voxels.trace``: gradient descent through a solved voxel field."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..paths._trace import Path, _compiled, check_max_steps, check_resolution


def trace(sol, start=None, *, starts=None, connectivity: int = 26, max_steps: int | None = None,
          resolution: float | None = None) -> Path:
    """Gradient-descent path(s) from ``start`` to the goal of a solved voxel field
    (``voxels.solve``): each step goes to the best free neighbour while it is strictly better.

    Args:
      sol: a single-grid ``Solution`` of ``voxels.solve``.
      start: (z, row, col), or (K, 3) starts. ``starts=`` is an alias.
      connectivity: 6 (face neighbours) or 26 (edges and corners too; a step never cuts past
        an occupied voxel: every voxel it brushes is free).
      max_steps: step limit per path, an integer >= 0 (default: the free voxels' count
        rounded up to a power of two, at most the grid's voxels:
        ``paths._trace.default_max_steps``; a larger limit is kept to the grid's voxels).
      resolution: metres per voxel (a positive number), to get ``Path.length_m``.

    Returns a ``Path`` of (n, 3) voxel cells.
    """
    if (start is None) == (starts is None):
        raise ValueError("give exactly one of start=(z, row, col) or starts=(K, 3) array")
    if connectivity not in (6, 26):
        raise ValueError(f"connectivity in 3D must be 6 or 26, got {connectivity!r}")
    resolution = check_resolution(resolution)
    occupied = np.asarray(sol.occupied)
    if occupied.ndim != 3 or np.shape(sol.goal) != (3,):
        raise TypeError("voxels.trace takes the Solution of one voxel grid (voxels.solve)")
    s = np.asarray(start if start is not None else starts)
    if s.dtype.kind not in "iu" or s.shape[-1:] != (3,) or s.ndim > 2:
        raise ValueError(f"starts must be integer (z, row, col) voxels, shape (3,) or (K, 3), got {s.shape}")
    flat = s.reshape(-1, 3)
    for cell in flat:
        c = tuple(int(v) for v in cell)
        if not all(0 <= v < n for v, n in zip(c, occupied.shape)):
            raise ValueError(f"start {c} lies outside the {'x'.join(map(str, occupied.shape))} voxel grid")
        if occupied[c]:
            raise ValueError(f"start {c} lies on an occupied voxel")
    max_steps = check_max_steps(max_steps, occupied, ndim=3)
    fn = _compiled(max_steps, connectivity, bool(sol.form.descend), "one" if s.ndim == 1 else "many")
    buf, lengths, codes = fn(jnp.asarray(sol.potential), jnp.asarray(~occupied), jnp.asarray(sol.reachable),
                             jnp.asarray(sol.goal), jnp.asarray(s, jnp.int32))
    return Path(np.asarray(buf), np.asarray(lengths), np.asarray(codes), connectivity=connectivity,
                resolution=resolution)
