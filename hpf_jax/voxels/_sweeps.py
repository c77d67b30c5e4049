"""Gauss-Seidel and SOR in red-black order on the 7-point stencil of a (D, H, W) voxel grid.

The 3D form of eq. (3)-(4): a free voxel's new value is the mean of its six face neighbours,
relaxed by omega, ``x <- x + omega (s / 6 - x)``. Voxels whose coordinates sum to an even
number (red) are updated first from their black neighbours, then the black ones from the new
red values: the two colours do not touch, so each half-sweep is one dense, masked update of
the whole grid (batches of grids, under ``vmap``, are not exposed yet). Outside the grid lies
an occupied frame, so voxels on the grid's faces are ordinary voxels.

The loop stops by the 2D solver's rule (``solvers/core.py``): the max-norm change between
sweeps below ``tol``, the rounding floor, stagnation, ``max_iters``, or a NaN.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..formulations import Formulation
from ..solvers import core
from ..solvers import stencil


def init(occupied, goal_mask, form: Formulation):
    return jnp.where(occupied, form.wall, jnp.where(goal_mask, form.goal, form.init)).astype(jnp.float64)


def sweep(x, red, black, omega, form: Formulation):
    """One red-black sweep: ``red`` and ``black`` are the free voxels of each colour;
    ``omega`` a number or one per voxel."""
    for mask in (red, black):
        s = sum(stencil.shift(x, off, form.wall) for off in stencil.neighbours(x.ndim))
        x = jnp.where(mask, x + omega * (s / 6.0 - x), x)
    return x


def run(occupied, goal_mask, omega, tol, patience, max_iters, *, form: Formulation, damp_walls: bool,
        history: int = 0):
    """The loop of one grid: its ``core.Carry`` at the stop (``core.status_of`` reads it)."""
    free = ~(occupied | goal_mask)
    red = free & (stencil.parity(free.shape) == 0)
    black = free & ~red
    omega = jnp.asarray(omega, jnp.float64)
    if damp_walls:
        # omega = 1 next to a wall or the goal, as the 2D relative forms do
        fixed = occupied | goal_mask
        near = jnp.zeros(free.shape, bool)
        for off in stencil.neighbours(free.ndim):
            near = near | stencil.shift(fixed, off, True)
        omega = jnp.where(near, 1.0, omega)
    x0 = init(occupied, goal_mask, form)
    inf = jnp.array(jnp.inf, jnp.float64)
    c0 = core.Carry(x0, jnp.int32(0), inf, inf, jnp.int32(0), jnp.full((history,), jnp.nan),
                    jnp.array(True))

    def cond(c):
        return core.stop_reason(c, tol, patience, max_iters, form) == core.RUNNING

    def body(c):
        new = sweep(c.phi, red, black, omega, form)
        change = jnp.max(form.change(c.phi, new))
        moving = jnp.any(form.arrived(c.phi, new)) if form.relative_change else jnp.array(False)
        improved = (change < c.best) | moving
        hist = c.history.at[c.k].set(change, mode="drop") if history else c.history
        return core.Carry(new, c.k + 1, change, jnp.where(improved, change, c.best),
                          jnp.where(improved, c.k + 1, c.best_k), hist, moving)

    return jax.lax.while_loop(cond, body, c0)
