"""One sweep of each method, as passes over the sub-lattices of ``lattice.py``.

Each pass updates a set of cells that do not touch each other, all from the current state
(so the pass is exact Gauss-Seidel order, not Jacobi), then writes them:

* ``"gs"`` / ``"sor"``, eq. (3) / (4): red points (a + b even), then black points.
* ``"2-blsor"``, eq. (13): horizontal pairs (r, c), (r, c + 1) with c even, in a checkerboard
  of pairs (colour (r + c / 2) mod 2: the pairs above, below, left and right have the other
  colour), colour 0 then colour 1; then the ungrouped free cells by point SOR, red then black.
* ``"4-blsor"``, eq. (17): 2 x 2 groups with an even top-left corner, in a checkerboard of
  groups, colour 0 then 1; then the ungrouped free cells, red then black.

A pair or group is used only where all its cells are free (not occupied, not the goal); the
free cells of the others are "ungrouped" and get point SOR after the groups, as in the
paper's algorithm (section 5.2). All these orderings are consistently ordered, so their
asymptotic rate equals the lexicographic one (checked in tests/test_ordering.py).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from . import blocks
from .lattice import CELLS, T, at, replace


RED = tuple(c for c in CELLS if sum(c) % 2 == 0)
BLACK = tuple(c for c in CELLS if sum(c) % 2 == 1)
_STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1))

# Top-left corners of the 2 x 2 groups in a tile, by group colour (a/2 + b/2) mod 2.
QUADS = {0: ((0, 0), (2, 2)), 1: ((0, 2), (2, 0))}
# Left cells of the horizontal pairs in a tile, by pair colour (a + b/2) mod 2.
PAIRS = {k: tuple((a, b) for a in range(T) for b in (0, 2) if (a + b // 2) % 2 == k) for k in (0, 1)}


@dataclasses.dataclass(frozen=True)
class Masks:
    """Per sub-lattice masks (tuples of 16 bool arrays) of one problem."""

    free: tuple      # free cells (not occupied, not the goal)
    point: tuple     # cells updated by the point passes: all free cells, or the ungrouped ones
    group: dict      # top-left corner (a, b) -> bool array: the group/pair there is all free


def make_masks(free, method):
    """Build the update masks of ``method`` from the free sub-lattices."""
    if method in ("gs", "sor"):
        return Masks(free=free, point=free, group={})
    if method == "2-blsor":
        corners = [c for k in (0, 1) for c in PAIRS[k]]
        cells = lambda a, b: ((a, b), (a, b + 1))  # noqa: E731
    else:
        corners = [c for k in (0, 1) for c in QUADS[k]]
        cells = lambda a, b: ((a, b), (a, b + 1), (a + 1, b), (a + 1, b + 1))  # noqa: E731
    group = {}
    grouped = [jnp.zeros_like(free[0]) for _ in CELLS]
    for a, b in corners:
        ok = free[a * T + b]
        for ca, cb in cells(a, b)[1:]:
            ok = ok & free[ca * T + cb]
        group[(a, b)] = ok
        for ca, cb in cells(a, b):
            grouped[ca * T + cb] = grouped[ca * T + cb] | ok
    point = tuple(f & ~g for f, g in zip(free, grouped))
    return Masks(free=free, point=point, group=group)


def _point_pass(phi, mask, cells, form, omega):
    updates = {}
    for a, b in cells:
        (new,) = form.update(
            (phi[a * T + b],), [[at(phi, a, b, dr, dc) for dr, dc in _STEPS]], blocks.point, (omega[a * T + b],)
        )
        updates[(a, b)] = jnp.where(mask[a * T + b], new, phi[a * T + b])
    return replace(phi, updates)


def _pair_pass(phi, masks, corners, form, omega):
    updates = {}
    for a, b in corners:
        left = [at(phi, a, b, -1, 0), at(phi, a, b, 1, 0), at(phi, a, b, 0, -1)]
        right = [at(phi, a, b + 1, -1, 0), at(phi, a, b + 1, 1, 0), at(phi, a, b + 1, 0, 1)]
        olds = (phi[a * T + b], phi[a * T + b + 1])
        new = form.update(olds, [left, right], blocks.two_point_block, (omega[a * T + b], omega[a * T + b + 1]))
        ok = masks.group[(a, b)]
        updates[(a, b)] = jnp.where(ok, new[0], olds[0])
        updates[(a, b + 1)] = jnp.where(ok, new[1], olds[1])
    return replace(phi, updates)


def _quad_pass(phi, masks, corners, form, omega):
    updates = {}
    for a, b in corners:
        cells = ((a, b), (a, b + 1), (a + 1, b), (a + 1, b + 1))
        outside = [
            [at(phi, a, b, -1, 0), at(phi, a, b, 0, -1)],  # cell 1: up, left
            [at(phi, a, b + 1, -1, 0), at(phi, a, b + 1, 0, 1)],  # cell 2: up, right
            [at(phi, a + 1, b, 1, 0), at(phi, a + 1, b, 0, -1)],  # cell 3: down, left
            [at(phi, a + 1, b + 1, 1, 0), at(phi, a + 1, b + 1, 0, 1)],  # cell 4: down, right
        ]
        olds = tuple(phi[ca * T + cb] for ca, cb in cells)
        new = form.update(olds, outside, blocks.four_point_block, tuple(omega[ca * T + cb] for ca, cb in cells))
        ok = masks.group[(a, b)]
        for cell, o, n in zip(cells, olds, new):
            updates[cell] = jnp.where(ok, n, o)
    return replace(phi, updates)


def sweep(phi, masks, method, form, omega):
    """One full sweep of ``method``; phi and omega are tuples of 16 sub-lattices (omega's
    entries may be scalars)."""
    if method == "2-blsor":
        phi = _pair_pass(phi, masks, PAIRS[0], form, omega)
        phi = _pair_pass(phi, masks, PAIRS[1], form, omega)
    elif method == "4-blsor":
        phi = _quad_pass(phi, masks, QUADS[0], form, omega)
        phi = _quad_pass(phi, masks, QUADS[1], form, omega)
    phi = _point_pass(phi, masks.point, RED, form, omega)
    phi = _point_pass(phi, masks.point, BLACK, form, omega)
    return phi


#: Cells within this many cells (in rows and columns) of a wall or the goal relax with omega = 1.
DAMP_DISTANCE = 2


def wall_damped_omega(free, omega):
    """Per-cell relaxation: omega where the 5 x 5 window around the cell is all free, 1
    (Gauss-Seidel) at cells within ``DAMP_DISTANCE`` of a wall or the goal.

    Why: over-relaxation carries a perturbation forward by about omega / 4 per cell within a
    sweep, while the exact field along a corridor of width w decays by about
    exp(-pi / (w + 1)) per cell (0.27 for w = 1, 0.46 for w = 3). Where the field decays
    faster than omega / 4 (0.46 at omega = 1.85), rounding noise outgrows the field and a
    relative stopping rule is never met. Measured: on a 37-cell one-cell corridor the relative
    change of the flipped form stays at 2.0 and of the log form at 0.03 for ever at
    omega = 1.85, and both converge in 55 sweeps with this damping; on room1 with damping only
    next to walls the log form still cycled at 7e-3 (3-cell corridors). Gauss-Seidel is
    monotone and keeps every cell's relative accuracy, and narrow corridors' own optimal
    omega is close to 1 (their Jacobi radius is about 0.5-0.7), so little speed is lost.
    """
    d = DAMP_DISTANCE
    out = []
    for a, b in CELLS:
        inner = free[a * T + b]
        for dr in range(-d, d + 1):
            for dc in range(-d, d + 1):
                if dr or dc:
                    inner = inner & at(free, a, b, dr, dc)
        out.append(jnp.where(inner, omega, 1.0))
    return tuple(out)
