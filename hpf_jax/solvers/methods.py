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

How a pass runs (``framed_sweep``): on sub-lattices framed by one cell (``lattice.frame``),
so that a neighbour's shift is a slice, and on the CPU with all the pass's outputs computed
by one kernel (``stencil.in_one_kernel``): every term that several outputs read (a group's
right-hand sides, a neighbour's values) is then computed once per cell. Where each output
was a kernel of its own, a block pass computed its group's sums again in every output's
kernel, or wrote them out first, and cost two to three point passes; in one kernel a
full-block sweep costs about what a point sweep costs (``benchmarks/RESULTS.md``). A loop
of stretches frames its state once (``core.loop``, ``sweeps``).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools

import jax.numpy as jnp

from ..formulations import held_factor, share_exponent
from . import blocks, lattice, stencil
from .lattice import CELLS, T, at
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
    #: full-block methods: top-left corner -> per cell of the group (block order), whether
    #: its group's update reads its value: a free cell, or a fixed one beside a free cell
    used: dict = dataclasses.field(default_factory=dict)
    #: full-block methods: top-left corner -> where the group's free cells are two cells on a
    #: diagonal with walls in the other two (each solved on its own: ``Formulation.update``)
    alone: dict = dataclasses.field(default_factory=dict)


def make_masks(free, method: Method, goal):
    """Build the update masks of ``method`` (a ``table.Method``) from the free sub-lattices and
    the goal's (read by the full-block methods: a fixed cell of a group is a wall or the goal,
    and the two read differently, ``alone``)."""
    if not method.blocks:
        return Masks(free=free, point=free, group={})
    if method.full:
        # Which values a group's update reads, and which groups' two free cells have nothing
        # between them but walls: the forms that bring a group's values to one scale must
        # leave the others out of it. A group's fixed cells may border another region, whose
        # values can lie more than float64's range below the group's own (a thin wall between
        # a room near the goal and one reached by a long detour): scaled with them, the free
        # cells' values would flush to 0 and the field would lose them for good.
        patterns, used, alone = {}, {}, {}
        for corner in group_corners(method.group):
            cells = group_cells(corner, method.group)
            fr = [free[ca * T + cb] for ca, cb in cells]
            patterns[corner] = method.pattern(*fr)
            used[corner] = tuple(
                functools.reduce(jnp.logical_or,
                                 [fr[j] for j, q in enumerate(cells) if j == i or blocks.adjacent(p, q)])
                for i, p in enumerate(cells))
            split = jnp.zeros_like(fr[0])
            for i, j in itertools.combinations(range(len(cells)), 2):
                if not blocks.adjacent(cells[i], cells[j]):
                    walls = [~fr[k] & ~goal[ca * T + cb] for k, (ca, cb) in enumerate(cells) if k not in (i, j)]
                    split = split | functools.reduce(jnp.logical_and, [fr[i], fr[j]] + walls)
            alone[corner] = split
        none = tuple(jnp.zeros_like(f) for f in free)
        return Masks(free=free, point=none, group={}, patterns=patterns, used=used, alone=alone)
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


def _own(phi, a, b):
    """Sub-lattice (a, b)'s own values, from the framed state (``lattice.frame``)."""
    return lattice.inside(phi[a * T + b])


def _replaced(phi, updates, form, probe):
    """(the framed phi with ``updates`` ({(a, b): new inside}) in place, the change of the
    cells they rewrote where ``probe`` asks for it: ``stencil.rewritten``)."""
    return stencil.rewritten(phi, {a * T + b: x for (a, b), x in updates.items()}, form, probe, 2)


def _point_pass(phi, mask, cells, form, omega, scale=None, probe=None, unit=None):
    updates = {}
    for a, b in cells:
        near = [lattice.framed_at(phi, a, b, dr, dc) for dr, dc in _STEPS]
        if scale is not None:  # the neighbours at the cell's tile's scale (``tile_scales``)
            near = stencil.held_terms(near, scale[(a, b)], unit)
        own = _own(phi, a, b)
        (new,) = form.update((own,), [near], blocks.point, (omega[a * T + b],))
        updates[(a, b)] = jnp.where(mask[a * T + b], new, own)
    return _replaced(phi, updates, form, probe)


def _group_pass(phi, masks, method: Method, colour, form, omega, scale=None, unit=None, probe=None):
    """One colour of the groups of ``method``: every group of that colour solves its block
    system (``method.block``) from the current values, over-relaxed cell by cell, where all its
    cells are free. Eq. (13) for pairs, (17) for 2 x 2 groups. ``unit``: a run-time 1.0
    (``stencil.unit_of``), with which the terms of a block formula that several of its
    outputs read are computed once (``stencil.computed_once``); None: as XLA fuses them."""
    updates = {}
    for corner in group_corners(method.group, colour):
        cells = group_cells(corner, method.group)
        outside = [[lattice.framed_at(phi, ca, cb, dr, dc) for dr, dc in outside_neighbours((ca, cb), cells)]
                   for ca, cb in cells]
        olds = tuple(_own(phi, ca, cb) for ca, cb in cells)
        omegas = tuple(omega[ca * T + cb] for ca, cb in cells)
        if scale is not None:  # the outside neighbours brought to the group's scale
            # (``tile_scales``); the group's own cells share its tile's exponent already
            outside = [[stencil.scaled(x, f) for x, f in zip(xs, fs)] for xs, fs in zip(outside, scale[corner])]
        block = method.block
        if method.full:
            block = functools.partial(block, masks.patterns[corner])
        block = stencil.sharing(block, unit)
        if method.full:
            # The cells' own values follow their outside sums (the block reads the fixed ones
            # as rhs terms), and only the free cells take the result. What the block never
            # reads (a fixed cell's outside neighbours and result, a free cell's own-value
            # list, a fixed cell beside no free one) stays out of the update's scale.
            keep = [masks.free[ca * T + cb] for ca, cb in cells]
            used = masks.used[corner]
            outside = [[form.unused(x, f) for x in xs] for xs, f in zip(outside, keep)]
            own = [[form.unused(o, u & ~f)] for o, u, f in zip(olds, used, keep)]
            new = form.update(tuple(form.unused(o, f) for o, f in zip(olds, keep)), outside + own, block, omegas,
                              alone=masks.alone[corner])
        else:
            new = form.update(olds, outside, block, omegas)
            keep = [masks.group[corner]] * len(cells)
        for k, (ca, cb) in enumerate(cells):
            updates[(ca, cb)] = jnp.where(keep[k], new[k], olds[k])
    return _replaced(phi, updates, form, probe)


def sweep(phi, masks, method: Method, form, omega, scales=None, unit=None, probe=None):
    """One full sweep of ``method`` (a ``table.Method``); phi and omega are tuples of 16
    sub-lattices (omega's entries may be scalars). ``scales``: the factors of a sweep with
    held exponents (``tile_scales``), or None. ``unit``: a run-time 1.0 for the group passes
    (``_group_pass``) and the held point passes (``stencil.held_terms``). ``probe``: None,
    the new phi; a bool, traced or not: (the new phi, the sweep's max-norm change
    ``form.change``, or 0 where ``probe`` is False), measured pass by pass
    (``stencil.pass_change``).

    The sweep of one call: it frames phi and takes the frame off again (``lattice.frame``);
    a loop of sweeps runs ``framed_sweep`` between one frame and one unframe
    (``sweeps``)."""
    return sweeps(lambda x, p: framed_sweep(x, masks, method, form, omega, scales, unit, p))(phi, probe)


def framed_sweep(phi, masks, method: Method, form, omega, scales=None, unit=None, probe=None):
    """``sweep`` on a framed phi (``lattice.frame``), returning it framed. Where the passes
    run in one kernel each (``stencil.packs_passes``), ``unit`` is not used: a term several
    outputs read is computed once there anyway, and its fence would only cost a division."""
    if stencil.packs_passes():
        unit = None
    group, point = (None, None) if scales is None else scales
    change = None
    if method.blocks:
        phi, change = _group_pass(phi, masks, method, 0, form, omega, group, unit, probe)
        phi, c = _group_pass(phi, masks, method, 1, form, omega, group, unit, probe)
        change = stencil.larger(change, c)
    if not method.full:
        for cells in (RED, BLACK):
            phi, c = _point_pass(phi, masks.point, cells, form, omega, point, probe, unit)
            change = stencil.larger(change, c)
    return phi if probe is None else (phi, change)


def sweeps(step):
    """``step(framed phi, probe)`` (a ``framed_sweep`` with its settings bound) as the sweep
    of ``core.loop``: called on a plain phi it frames, sweeps and unframes; a loop of
    stretches frames its state once, runs them framed (``core.stretch``), and unframes once
    (the extended form's loop: once a share of held stretches, and each stretch before the
    front has passed)."""
    return lattice.Framed(step)


# ------------------------------------------------------------------ held exponents
# (the extended formulation's cheap sweeps: ``core.held_sweeps``, whose comment derives them)


def scales(exponents, masks, method: Method):
    """The factors of a sweep with held exponents (``core.held_sweeps``) from the 16 exponent
    sub-lattices: (group, point), with ``group`` {corner: outside factors per cell} for a
    block method's group passes (the group's exponent is its scale, shared by the cells of
    every group its pass updates: ``align``), and ``point`` {cell: its 4 neighbours'
    factors} for the point passes (None where the method has none)."""
    # each free cell's scale is its exponent, which the cells of a group its pass updates
    # share (``align``; the two cells of an ``alone`` group keep their own)
    return _factor_lists(lambda a, b, dr, dc: held_factor(at(exponents, a, b, dr, dc), exponents[a * T + b]),
                         method)


def align(mantissas, exponents, method: Method, masks: Masks):
    """A held state (``core.held_sweeps``) rescaled so that the cells of each group a group
    pass updates (the all-free groups of the paper's methods; in a full-block method, the
    cells each group's update reads, ``Masks.used``) share one exponent, their largest:
    m' = m 2 ** (e - E). The same values, exactly: those cells are free cells joined within
    the group (cell to cell, or both beside the goal) and the fixed ones beside them (walls
    hold 0 at any scale, the goal is the largest value there is), so they differ by far less
    than 2 ** 1022, whose factor would flush to 0. The other cells keep their own: the point
    passes' (the point factors work with any exponents), a fixed cell no update reads, and
    the two cells of an ``alone`` group (free cells on a diagonal across walls, whose values
    may differ by more than that).

    Why: a group pass reads all its cells at the group's scale and writes them back at their
    own, so with per-cell exponents every held update multiplies its olds by one factor array
    each and its results by another (8 of a 2 x 2 group's 16 factor arrays). With the
    group's exponent shared, its cells are at its scale already (``scales``: no own and back
    factors; a group pass's results for the groups it does not update are dropped anyway)."""
    if not method.blocks:
        return mantissas, exponents
    m, e = list(mantissas), list(exponents)
    for corner in group_corners(method.group):
        idx = [ca * T + cb for ca, cb in group_cells(corner, method.group)]
        if method.full:
            # the values the group's update reads (``Masks.used``): an unread fixed cell (the
            # goal diagonal to a lone free cell) may be far above them; walls hold 0 at any scale
            ok = [u & ~masks.alone[corner] for u in masks.used[corner]]
        else:
            ok = [masks.group[corner]] * len(idx)
        share_exponent(m, e, idx, ok)
    return tuple(m), tuple(e)


def tile_scales(ref, method: Method):
    """The factors of a held sweep whose 16 cells of each 4 x 4 tile share one exponent,
    ``ref`` (one (H/4, W/4) array: ``core.tile_align``): (group, point), with ``group``
    {corner: outside factors per cell} for a block method's group passes and ``point``
    {cell: its 4 neighbours' factors} for the point passes (None where the method has
    none). A factor is None (none needed) for a neighbour in the cell's own tile, and for one
    in the next tile the factor between the two tiles' exponents: one array per direction,
    shared by all the cells on that edge of their tiles. Each array is a sixteenth of the
    field's size."""
    across = {}
    for d in _STEPS:
        x = ref
        for axis, s in zip((-2, -1), d):
            if s:
                x = stencil.shifted(x, s, axis, 2)
        across[d] = held_factor(x, ref)

    def factor(a, b, dr, dc):
        return None if 0 <= a + dr < T and 0 <= b + dc < T else across[(dr, dc)]

    return _factor_lists(factor, method)


def _factor_lists(factor, method: Method):
    """(group, point) of ``scales`` and ``tile_scales``, from ``factor(a, b, dr, dc)``: the
    factor (or None) that brings the neighbour at (dr, dc) of sub-lattice (a, b) to the
    scale of the update of (a, b)."""
    group = None
    if method.blocks:
        group = {}
        for corner in group_corners(method.group):
            cells = group_cells(corner, method.group)
            group[corner] = [[factor(ca, cb, dr, dc) for dr, dc in outside_neighbours((ca, cb), cells)]
                             for ca, cb in cells]
    point = None
    if not method.full:
        point = {(a, b): [factor(a, b, dr, dc) for dr, dc in _STEPS] for a, b in CELLS}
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
    return damped_omega(open_cells(lattice.merge(free)), omega)


def open_cells(free):
    """The 16 sub-lattices of the cells whose 5 x 5 window (``DAMP_DISTANCE``) is all free:
    where ``wall_damped_omega`` keeps omega. ``free``: the solver's padded (Hp, Wp) free
    mask. The window is eroded rows then columns (8 shifts; they wrap around as the
    sub-lattices' do, onto the padded frame of walls), then split."""
    for axis in (0, 1):
        eroded = free
        for k in range(1, DAMP_DISTANCE + 1):
            eroded = eroded & jnp.roll(free, k, axis=axis) & jnp.roll(free, -k, axis=axis)
        free = eroded
    return lattice.split(free)


def damped_omega(open_, omega):
    """``wall_damped_omega`` from its ``open_cells``: omega there, 1 elsewhere."""
    return tuple(jnp.where(inner, omega, 1.0) for inner in open_)


def uniform_omega(omega, shape, unit):
    """The relaxation of every cell, ``omega``, for each of the 16 sub-lattices (of ``shape``):
    ``stencil.uniform_omega``."""
    return stencil.uniform_omega(omega, shape, unit, len(CELLS))
