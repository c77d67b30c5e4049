"""``plan``: solve a map for a goal and trace the path from a start, in one call."""

from __future__ import annotations

import numpy as np

# The defaults are the solver's own, so that ``plan`` and ``solve`` give the same field for the
# same map and goal.
from ..solvers.settings import DEFAULT_FORMULATION, default_method
from ._trace import trace, trace_inputs

__all__ = ["plan", "DEFAULT_FORMULATION", "default_method"]


def _to_cells(m, points, what):
    """(x, y) metres -> (row, col) via ``OccupancyMap.world_to_cell``."""
    if m is None or not hasattr(m, "world_to_cell"):
        raise ValueError(f"units='m' needs an OccupancyMap with a resolution to convert the {what}")
    a = np.asarray(points, np.float64)
    if a.shape[-1:] != (2,):
        raise ValueError(f"{what} in metres must be (x, y) pairs, got shape {a.shape}")
    r, c = m.world_to_cell(a[..., 0], a[..., 1])
    return np.stack([np.asarray(r), np.asarray(c)], axis=-1).astype(np.int64)


def plan(grid_or_map, start, goal, method: str | None = None, *, formulation: str | None = None,
         connectivity: int = 8, max_steps: int | None = None, units: str = "cells",
         resolution: float | None = None, **solve_kwargs):
    """Solve the harmonic potential of a map for ``goal`` and trace a path from ``start``.

    Args:
      grid_or_map: (H, W) occupancy (True = occupied), an ``OccupancyMap`` or a (B, H, W) batch.
      start: (row, col), or (K, 2) starts (batch: (B, 2) or (B, K, 2)).
      goal: (row, col) (batch: (B, 2) or one for all).
      method: the solver, any name of ``hpf.METHODS`` ("gs", "sor", "2-blsor", "4-blsor",
        their full-block variants, "direct"); default ``default_method()``: "direct" on the
        CPU, "sor" on an accelerator.
      formulation: default "extended" (``SolverSettings``' default, as in ``hpf.solve``).
      connectivity: 8 (default: diagonal steps too, never cutting a corner; on the Moving AI
        maps its paths are much nearer the optimal lengths than 4-connected ones,
        ``benchmarks/RESULTS.md``) or 4 (the paper's descent); ``max_steps``: the trace's
        step limit.
      units: "cells" (default) or "m": start and goal as world (x, y) metres, converted with
        the map's ``world_to_cell`` (needs an OccupancyMap with a resolution).
      resolution: metres per cell for ``Path.length_m`` (default: the map's resolution).
      **solve_kwargs: passed to ``hpf_jax.solve`` (omega, tol, max_iters, patience, progress,
        throw, history); omega only for the iterative methods.

    Returns:
      ``(solution, path)``.
    """
    from .._solve import as_occupancy, solve

    m = grid_or_map if hasattr(grid_or_map, "grid") and hasattr(grid_or_map, "resolution") else None
    if units in ("m", "metres", "meters"):
        start = _to_cells(m, start, "start")
        goal = _to_cells(m, goal, "goal")
    elif units != "cells":
        raise ValueError(f"units must be 'cells' or 'm', got {units!r}")
    if resolution is None and m is not None:
        resolution = m.resolution
    # Check the start and the trace's options before the (much longer) solve.
    occ = np.asarray(as_occupancy(grid_or_map))
    trace_inputs(start, occ, batched=occ.ndim == 3, connectivity=connectivity, max_steps=max_steps,
                 resolution=resolution)
    sol = solve(grid_or_map, goal, method, formulation=formulation, **solve_kwargs)
    path = trace(sol, start, connectivity=connectivity, max_steps=max_steps, resolution=resolution)
    return sol, path
