"""``omega="auto"`` in 3D: SOR's optimal omega from the point Jacobi iteration of the 7-point
stencil, in the "paper" formulation.

The estimate is the 2D one (``solvers/omega.py``): omega_opt = 2 / (1 + sqrt(1 - rho^2)), rho
the spectral radius of J x = (sum of the free face neighbours of x) / 6 on the free voxels,
found by the same restarted Lanczos (``omega.largest_ritz``) from the goal's free neighbours,
with the same margin where it stops at its cap. Red-black point SOR on the 7-point stencil is
consistently ordered (the colours are the two classes of a bipartite graph), so the formula
holds as in 2D. Here B = 6 I, so J is symmetric in the plain inner product up to that scale.

Only there: in the relative formulations the 2D rule (at least the default omega, at most
1.95) was measured on 2D maps, and in 3D the opposite happens: omega 1.8 and above stagnated
on generated buildings, and 1.7 on a 128^3 one (``benchmarks/RESULTS.md``), so no automatic
rule is offered for them. The block methods' Jacobi operators (pairs, squares, cubes) are
not built in 3D.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from ..solvers import omega as omega2d
from ..solvers import stencil

STEPS = stencil.neighbours(3)


class PointOperator:
    """The point Jacobi iteration of the 7-point stencil on a (D, H, W) grid, 0 on fixed
    voxels (occupied, the goal) and outside the grid: ``apply`` J x, ``b`` B x = 6 x."""

    def __init__(self, free):
        self.free = free

    def apply(self, x):
        near = sum(stencil.shift(x, off, 0.0) for off in STEPS)
        return jnp.where(self.free, near, 0.0) / 6.0

    def b(self, x):
        return 6.0 * x


def _auto_one(occupancy, goal):
    goal_mask = stencil.at(occupancy.shape, goal)
    free = ~occupancy & ~goal_mask
    op = PointOperator(free)
    near = sum(stencil.shift(goal_mask.astype(jnp.float64), off, 0.0) for off in STEPS)
    v0 = jnp.where(free, near, 0.0)  # the goal's free neighbours, as in 2D
    theta, resid, steps, converged = omega2d.largest_ritz(op, v0)
    omega = omega2d.omega_from_rho(omega2d.safe_rho(theta, resid, converged))
    return omega2d.finish_auto(omega, steps, relative=False)


@functools.lru_cache(maxsize=None)
def _compiled():
    return jax.jit(jax.vmap(_auto_one))


def auto_omega(occ, goals):
    """Each grid's omega for red-black point SOR in the paper form: (omega (B,), products with
    J (B,)) for grids (B, D, H, W) bool and goals (B, 3)."""
    return _compiled()(jnp.asarray(occ, bool), jnp.asarray(goals, jnp.int32))
