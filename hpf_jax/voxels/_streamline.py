"""``voxels.streamline``: follow the gradient of the trilinearly interpolated field of a voxel
grid in sub-voxel steps, the 3D counterpart of ``hpf_jax.paths.streamline``. Both check
their input and run one engine (``hpf_jax.paths._streamline.follow``, any number of
dimensions; its docstring has the construction). Here the corners of the interpolation are
the eight voxel centres around a point; coordinates are (z, row, col) floats with voxel
(z, r, c) centred at (z, r, c).
"""

from __future__ import annotations

import numpy as np

from ..paths._streamline import Streamline, _cell, follow, limits
from ..paths._trace import PathStatus


def streamline(sol, start, step: float = 0.25, max_steps: int | None = None, *,
               resolution: float | None = None, patience: int | None = None) -> Streamline:
    """Follow the trilinearly interpolated gradient from ``start`` to the goal of a solved
    voxel field (``voxels.solve``).

    Args:
      sol: the ``Solution`` of one voxel grid.
      start: (z, row, col), floats allowed, inside a free voxel.
      step: step length in voxels (0 < step <= 0.5).
      max_steps: limit on steps, an integer >= 0 (default 4 * free voxels / step, at most 10
        million).
      resolution: metres per voxel (a positive number) for ``length_m``.
      patience: steps without getting closer to the goal (in field value) before reporting
        STUCK (default 4 / step).

    Returns:
      ``Streamline(points, status)`` with (n, 3) float points (z, row, col); it ends within
      one voxel of the goal, then at the goal itself, when REACHED. STUCK where the eight
      surrounding values are all -inf (a flat, underflowed field), where the gradient
      vanishes, or where no step or slide stays in free space.
    """
    occ = np.asarray(sol.occupied)
    if occ.ndim != 3 or np.shape(sol.goal) != (3,):
        raise TypeError("voxels.streamline takes the Solution of one voxel grid (voxels.solve); "
                        "a 2D map's goes to hpf_jax.paths.streamline")
    step = float(step)
    if not (0.0 < step <= 0.5):
        raise ValueError(f"step must be in (0, 0.5] voxels, got {step}")
    max_steps, patience, resolution = limits(occ, step, max_steps, patience, resolution)
    shape = occ.shape
    p = np.asarray(start, np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"start must be one finite (z, row, col) point, got {start!r}")
    v0 = _cell(p)
    where = ", ".join(f"{x:g}" for x in p)
    if not all(0 <= v < n for v, n in zip(v0, shape)):
        raise ValueError(f"start ({where}) lies outside the {'x'.join(map(str, shape))} voxel grid")
    if occ[v0]:
        raise ValueError(f"start ({where}) lies in occupied voxel {v0}")
    if not bool(np.asarray(sol.reachable)[v0]):
        return Streamline(p[None, :].copy(), PathStatus.UNREACHABLE, resolution)
    return follow(sol.log_distance(), occ, sol.goal, p, step, max_steps, patience, resolution)
