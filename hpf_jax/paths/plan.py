"""``plan``: solve a map for a goal and trace the path from a start, in one call."""

from __future__ import annotations

import numpy as np

from .trace import trace, validate_starts

__all__ = ["plan", "DEFAULT_FORMULATION", "DEFAULT_METHOD"]

#: The formulation ``plan`` solves in when none is given (read at call time).
# The defaults users should get: "extended" has zero stuck cells on every map tried, as "log"
# has (room1 with a central goal needs psi down to e^-900, and a 512x512 maze with one-cell
# corridors e^-49,740, far below float64's range, where "flipped" underflows), and it costs
# no exp or log per update: measured 1.6-2.1x faster than "log" to the same complete field,
# warm, on room1, room2 and the authors' room (benchmarks/RESULTS.md, section 6). Point SOR is
# the fastest method measured in it.
DEFAULT_FORMULATION = "extended"
DEFAULT_METHOD = "sor"


def _to_cells(m, points, what):
    """(x, y) metres -> (row, col) via ``OccupancyMap.world_to_cell``."""
    if m is None or not hasattr(m, "world_to_cell"):
        raise ValueError(f"units='m' needs an OccupancyMap with a resolution to convert the {what}")
    a = np.asarray(points, np.float64)
    if a.shape[-1:] != (2,):
        raise ValueError(f"{what} in metres must be (x, y) pairs, got shape {a.shape}")
    r, c = m.world_to_cell(a[..., 0], a[..., 1])
    return np.stack([np.asarray(r), np.asarray(c)], axis=-1).astype(np.int64)


def plan(grid_or_map, start, goal, method: str = DEFAULT_METHOD, *, formulation: str | None = None,
         connectivity: int = 4, max_steps: int | None = None, units: str = "cells",
         resolution: float | None = None, **solve_kwargs):
    """Solve the harmonic potential of a map for ``goal`` and trace a path from ``start``.

    Args:
      grid_or_map: (H, W) occupancy (True = occupied), an ``OccupancyMap`` or a (B, H, W) batch.
      start: (row, col), or (K, 2) starts (batch: (B, 2) or (B, K, 2)).
      goal: (row, col) (batch: (B, 2) or one for all).
      method: the solver ("gs", "sor", "2-blsor", "4-blsor").
      formulation: default ``DEFAULT_FORMULATION`` ("extended").
      connectivity: 4 or 8 for the trace; ``max_steps``: the trace's step limit.
      units: "cells" (default) or "m": start and goal as world (x, y) metres, converted with
        the map's ``world_to_cell`` (needs an OccupancyMap with a resolution).
      resolution: metres per cell for ``Path.length_m`` (default: the map's resolution).
      **solve_kwargs: passed to ``hpf_jax.solve`` (omega, tol, max_iters, patience, progress,
        throw, history).

    Returns:
      ``(solution, path)``.
    """
    from ..solve import as_occupancy, solve

    if formulation is None:
        formulation = DEFAULT_FORMULATION
    m = grid_or_map if hasattr(grid_or_map, "grid") and hasattr(grid_or_map, "resolution") else None
    if units in ("m", "metres", "meters"):
        start = _to_cells(m, start, "start")
        goal = _to_cells(m, goal, "goal")
    elif units != "cells":
        raise ValueError(f"units must be 'cells' or 'm', got {units!r}")
    if resolution is None and m is not None:
        resolution = m.resolution
    # Check the start before the (much longer) solve.
    occ = np.asarray(as_occupancy(grid_or_map))
    validate_starts(start, occ, batched=occ.ndim == 3)
    sol = solve(grid_or_map, goal, method, formulation=formulation, **solve_kwargs)
    path = trace(sol, start, connectivity=connectivity, max_steps=max_steps, resolution=resolution)
    return sol, path
