"""One sweep of each method, as passes over the sub-lattices of ``lattice.py``.

Each pass updates a set of cells that do not touch each other, all from the current state
(so the pass is exact Gauss-Seidel order, not Jacobi), then writes them:

* ``"gs"`` / ``"sor"``, eq. (3) / (4): red points (a + b even), then black points.
* block methods (``table.Method.group``, its cell shape): the groups of that shape with top-left
  corners on multiples of the shape, in a checkerboard of groups (``group_corners``), colour 0
  then colour 1, each solving its block system exactly (``Method.block``); then the ungrouped
  free cells by point SOR, red then black. ``"2-blsor"``, eq. (13): horizontal pairs (r, c),
  (r, c + 1) with c even, colour (r + c / 2) mod 2. ``"4-blsor"``, eq. (17): 2 x 2 groups
  with an even top-left corner, colour (r / 2 + c / 2) mod 2. One ``_group_pass`` serves
  every shape.

A pair or group is used only where all its cells are free (not occupied, not the goal); the
free cells of the others are "ungrouped" and get point SOR after the groups, as in the
paper's algorithm (section 5.2). All these orderings are consistently ordered, so their
asymptotic rate equals the lexicographic one (checked in tests/test_ordering.py).

The full-block methods (``Method.full``: "2-blsor-full", "4-blsor-full") make every group a
block: a group's walls and goal enter its block system as fixed values, its free cells are
solved exactly (``blocks.four_point_block_fixed``, weights per group from its pattern of free
cells, ``Masks.patterns``), and a sweep is the two group passes alone. The point pass of the
paper's algorithm is a dense masked pass over all 16 sub-lattices, however few cells it
updates (1 % of the free cells on the authors' room), so it costs about a point sweep; here it
is gone. (A compact pass over the ungrouped cells only, by gather and scatter, was measured
slower on the CPU than the dense pass it would replace: ``benchmarks/block_time.py``.)
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from . import blocks
from .lattice import CELLS, T, at, replace
from .table import Method


RED = tuple(c for c in CELLS if sum(c) % 2 == 0)
BLACK = tuple(c for c in CELLS if sum(c) % 2 == 1)
_STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1))


def group_cells(corner, shape):
    """The cells of the group with top-left ``corner`` (a, b) and cell shape (rows, cols), in
    block order (row-major: the order of the paper's eq. (10) and (14))."""
    (a, b), (gh, gw) = corner, shape
    return tuple((a + i, b + j) for i in range(gh) for j in range(gw))


def group_corners(shape, colour=None):
    """Top-left corners (a, b) of the groups of cell shape (rows, cols) inside one 4 x 4 tile
    (the shape divides the tile), in the checkerboard of groups: colour
    (a / rows + b / cols) mod 2, so the groups above, below, left and right of a group have
    the other colour. ``colour=None``: all corners."""
    gh, gw = shape
    if T % gh or T % gw:
        raise ValueError(f"a block of {gh}x{gw} cells does not tile the {T}x{T} sub-lattice tile")
    return tuple((a, b) for a in range(0, T, gh) for b in range(0, T, gw)
                 if colour is None or (a // gh + b // gw) % 2 == colour)


def outside_neighbours(cell, cells):
    """The offsets of ``cell``'s neighbours that lie outside its group ``cells``, in the
    order up, down, left, right (the order of the sums of eq. (11) and (16))."""
    return [(dr, dc) for dr, dc in _STEPS if (cell[0] + dr, cell[1] + dc) not in cells]


@dataclasses.dataclass(frozen=True)
class Masks:
    """Per sub-lattice masks (tuples of 16 bool arrays) of one problem."""

    free: tuple      # free cells (not occupied, not the goal)
    point: tuple     # cells updated by the point passes: all free cells, or the ungrouped ones
    group: dict      # top-left corner (a, b) -> bool array: the group there is all free
    #: full-block methods: top-left corner -> the group's weights (``Method.pattern``)
    patterns: dict = dataclasses.field(default_factory=dict)


def make_masks(free, method: Method):
    """Build the update masks of ``method`` (a ``table.Method``) from the free sub-lattices."""
    if not method.blocks:
        return Masks(free=free, point=free, group={})
    if method.full:
        patterns = {}
        for corner in group_corners(method.group):
            patterns[corner] = method.pattern(*(free[ca * T + cb] for ca, cb in group_cells(corner, method.group)))
        none = tuple(jnp.zeros_like(f) for f in free)
        return Masks(free=free, point=none, group={}, patterns=patterns)
    group = {}
    grouped = [jnp.zeros_like(free[0]) for _ in CELLS]
    for corner in group_corners(method.group):
        cells = group_cells(corner, method.group)
        ok = free[cells[0][0] * T + cells[0][1]]
        for ca, cb in cells[1:]:
            ok = ok & free[ca * T + cb]
        group[corner] = ok
        for ca, cb in cells:
            grouped[ca * T + cb] = grouped[ca * T + cb] | ok
    point = tuple(f & ~g for f, g in zip(free, grouped))
    return Masks(free=free, point=point, group=group)


def _point_pass(phi, mask, cells, form, omega, scale=None):
    updates = {}
    for a, b in cells:
        near = [at(phi, a, b, dr, dc) for dr, dc in _STEPS]
        if scale is not None:  # the neighbours in the cell's own scale (``scales``)
            near = [x * f for x, f in zip(near, scale[(a, b)])]
        (new,) = form.update((phi[a * T + b],), [near], blocks.point, (omega[a * T + b],))
        updates[(a, b)] = jnp.where(mask[a * T + b], new, phi[a * T + b])
    return replace(phi, updates)


def _group_pass(phi, masks, method: Method, colour, form, omega, scale=None):
    """One colour of the groups of ``method``: every group of that colour solves its block
    system (``method.block``) from the current values, over-relaxed cell by cell, where all its
    cells are free. Eq. (13) for pairs, (17) for 2 x 2 groups."""
    updates = {}
    for corner in group_corners(method.group, colour):
        cells = group_cells(corner, method.group)
        outside = [[at(phi, ca, cb, dr, dc) for dr, dc in outside_neighbours((ca, cb), cells)]
                   for ca, cb in cells]
        olds = tuple(phi[ca * T + cb] for ca, cb in cells)
        omegas = tuple(omega[ca * T + cb] for ca, cb in cells)
        if scale is not None:  # every value in the group's scale, the results back (``scales``)
            near, own, back = scale[corner]
            outside = [[x * f for x, f in zip(xs, fs)] for xs, fs in zip(outside, near)]
            olds = tuple(o * f for o, f in zip(olds, own))
        if method.full:
            # The cells' own values follow their outside sums (the block reads the fixed ones
            # as rhs terms), and only the free cells take the result.
            block = functools.partial(method.block, masks.patterns[corner])
            new = form.update(olds, outside + [[o] for o in olds], block, omegas)
            keep = [masks.free[ca * T + cb] for ca, cb in cells]
        else:
            new = form.update(olds, outside, method.block, omegas)
            keep = [masks.group[corner]] * len(cells)
        for k, (ca, cb) in enumerate(cells):
            n = new[k] if scale is None else new[k] * back[k]
            updates[(ca, cb)] = jnp.where(keep[k], n, phi[ca * T + cb])
    return replace(phi, updates)


def sweep(phi, masks, method: Method, form, omega, scales=None):
    """One full sweep of ``method`` (a ``table.Method``); phi and omega are tuples of 16
    sub-lattices (omega's entries may be scalars). ``scales``: the per-cell scale factors of
    a rescaled field (``scales``), or None."""
    group, point = (None, None) if scales is None else scales
    if method.blocks:
        phi = _group_pass(phi, masks, method, 0, form, omega, group)
        phi = _group_pass(phi, masks, method, 1, form, omega, group)
        if method.full:
            return phi
    phi = _point_pass(phi, masks.point, RED, form, omega, point)
    phi = _point_pass(phi, masks.point, BLACK, form, omega, point)
    return phi


# ------------------------------------------------------------------ a rescaled field
#
# The "extended" formulation holds psi = m * 2 ** E per cell and, in its own update, scales
# every value an update reads to their largest exponent and renormalises the result: about
# forty integer and float operations per cell where the flipped update needs eight. The
# exponents need not move every update: the loop holds them fixed for a stretch of sweeps
# and renormalises between stretches (``core.loop``'s ``settled``): then each value an
# update reads is m_j * 2 ** (E_j - E_ref), with the factors 2 ** (E_j - E_ref) computed
# once per stretch (``scales``), and the update is the flipped formula on those values.
# Every factor is a power of two, so each product is exact and rounds nothing: the sweep
# gives the flipped form's values bit for bit, as the extended update does, wherever both
# stay in float64's normal range. Cells still at 0 have no exponent of their own: those the
# front will reach within the stretch take their neighbours' (``front_band``). The reference exponent E_ref is the cell's own for a point
# update and the group's largest for a block (whose formula mixes its cells' values, so they
# must share one scale); a block's results are scaled back to each cell's exponent.


def _factor(e_from, e_to):
    """2 ** (e_from - e_to) for integer-valued float64 exponents, exact; 0 where that is above
    2 ** 1023 or below 2 ** -1022. Above: the receiving cell holds 0 with no scale yet
    (``formulations.ZERO_EXPONENT``, a wall or a cell beyond the front's band, see
    ``front_band``), so it takes nothing this stretch. Below: a term that far below the
    values it is summed with."""
    from ..formulations import _pow2

    d = e_from - e_to
    return _pow2(jnp.where(d > 1023.0, -2048.0, d))


def front_speed(method: Method) -> int:
    """The most cells a sweep of ``method`` carries a value forward from a nonzero cell into
    zeros: 2 for red-black points (a red pass, then a black one); 2 groups' extent for the
    block passes (colour 0, then colour 1), and 2 more for the paper's point pass after them."""
    if not method.blocks:
        return 2
    return 2 * max(method.group) + (0 if method.full else 2)


def front_band(m, exponents, free, steps):
    """The exponents with the cells still at 0 ahead of the front given one: each free cell
    whose mantissa is 0 takes the largest exponent among its face neighbours (from the nonzero
    cells out), ``steps`` times
    (a dilation through free cells only, so a wall between two regions keeps them apart).
    A cell reached within the next ``steps // front_speed`` sweeps then starts at its
    neighbour's scale, where its first value (a fraction of the neighbour's) is a normal
    float64; cells farther out stay unscaled and take nothing until the next stretch."""
    from ..formulations import ZERO_EXPONENT

    zero = tuple(f & (x == 0) for f, x in zip(free, m))
    # From the nonzero cells only: a band exponent from an earlier stretch may lie far above
    # the values that reach its cell now.
    exponents = tuple(jnp.where(z, ZERO_EXPONENT, e) for z, e in zip(zero, exponents))

    def step(i, e):
        near = {}
        for a, b in CELLS:
            best = functools.reduce(jnp.maximum, [at(e, a, b, dr, dc) for dr, dc in _STEPS])
            near[(a, b)] = jnp.where(zero[a * T + b], jnp.maximum(e[a * T + b], best), e[a * T + b])
        return replace(e, near)

    return jax.lax.fori_loop(0, steps, step, tuple(exponents))


def scales(exponents, masks, method: Method):
    """The factors of a rescaled sweep from the 16 exponent sub-lattices: (group, point), with
    ``group`` {corner: (outside factors per cell, own factors, back factors)} for a block
    method's group passes, and ``point`` {cell: its 4 neighbours' factors} for the point
    passes (None where the method has none)."""
    group = None
    if method.blocks:
        group = {}
        for corner in group_corners(method.group):
            cells = group_cells(corner, method.group)
            own = [exponents[ca * T + cb] for ca, cb in cells]
            ref = functools.reduce(jnp.maximum, own)
            near = [[_factor(at(exponents, ca, cb, dr, dc), ref) for dr, dc in outside_neighbours((ca, cb), cells)]
                    for ca, cb in cells]
            group[corner] = (near, [_factor(e, ref) for e in own], [_factor(ref, e) for e in own])
    point = None
    if not method.full:
        point = {(a, b): [_factor(at(exponents, a, b, dr, dc), exponents[a * T + b]) for dr, dc in _STEPS]
                 for a, b in CELLS}
    return group, point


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
