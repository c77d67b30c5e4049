"""The 3D sweep methods on the 7-point stencil of a (D, H, W) voxel grid, in every formulation.

Layout: the grid is padded with occupied voxels to even sizes with at least one padded layer
at the high end of each axis (``pad_shape``) and held as 8 interleaved sub-lattices, voxel
(2 I + a, 2 J + b, 2 K + c) at [I, J, K] of sub-lattice (a, b, c) = ``x[..., a::2, b::2, c::2]``.
A neighbour of a sub-lattice is another sub-lattice, shifted by one along an axis when the
offset leaves the 2 x 2 x 2 tile; what the shift brings in at the low end is the padded layer
of the high end, occupied, as if the grid wrapped around (``stencil.shifted``): that is the
Dirichlet frame of all six sides, as ``solvers/lattice.py`` does in 2D.
A formulation's channels (the extended form's mantissa and exponent) lead and pass through.

Passes, each from the current values (exact Gauss-Seidel order) and then written:

* ``"gs"`` / ``"sor"``: red voxels (a + b + c even: four whole sub-lattices), then black;
  the 3D form of eq. (3)-(4), ``x <- x + omega (s / 6 - x)``.
* block methods (``METHODS[name].group``, the grouped axes): the groups are the pairs along
  the last axis ("2-blsor"), the 2 x 2 squares in the (H, W) plane ("4-blsor") or the
  2 x 2 x 2 cubes ("8-blsor") with even corners, coloured in a checkerboard of groups:
  colour = (sum over the axes of coordinate // group size) mod 2, so two groups of one colour
  never touch. Colour 0 then colour 1, every group of the colour solving its block system
  exactly (``_blocks.py``) where all its voxels are free; then the free voxels of no such
  group by the red-black point pass (the paper's algorithm, section 5.2, carried over).
  The inline methods (``Method3D.inline``: "2-blsor-inline", "4-blsor-inline",
  "8-blsor-inline") have no point pass: a colour's pass also updates the free voxels of its
  groups that are not all free, one after another in block order, each by the point formula
  from its group's current values (``_one_by_one``). Groups of one colour never touch, so
  that is Gauss-Seidel order still, with the ungrouped voxels ordered by their groups:
  block SOR on a symmetric positive definite system, which converges for any order at a
  uniform 0 < omega < 2 (with omega 1 beside walls, ``damp_walls``, observed, not proved,
  as for the paper's algorithm). Each group pass computes that update beside the block
  solve for every group and keeps one: more arithmetic, two passes fewer.
  A group pass computes every group of the sub-lattices it touches and keeps those of its
  colour by a mask: half its arithmetic is thrown away (the point pass throws none), the
  price of a layout of 8 sub-lattices instead of 64.

How a pass runs, as in 2D (``solvers/methods.py``): on sub-lattices framed by one voxel
(``frame``), so that a neighbour's shift is a slice, and on the CPU with all the pass's
outputs computed by one kernel (``stencil.in_one_kernel``). The two colours' group passes
are unrolled: a loop over the colour wrote every sub-lattice out once an iteration, and with
the passes in one kernel each it made the sweeps slower than before the framing
(``benchmarks/RESULTS.md``). A loop of stretches frames its state once (``core.loop``,
``sweeps``).

Every update goes through ``form.update`` (``formulations.py``), so every method runs in
every formulation: the block formulas have positive weights. The loop stops by the 2D
solver's rule in the 2D solver's loop (``core.loop``, the test every ``check_every`` sweeps), the
status is decided once after it (``core.status_of``).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
from typing import Callable

import jax
import jax.numpy as jnp

from ..formulations import FLIPPED, Formulation, held_factor, share_exponent
from ..solvers import core, lattice, stencil
from . import _blocks

CELLS = tuple(itertools.product(range(2), repeat=3))
RED = tuple(c for c in CELLS if sum(c) % 2 == 0)
BLACK = tuple(c for c in CELLS if sum(c) % 2 == 1)
STEPS = stencil.neighbours(3)


@dataclasses.dataclass(frozen=True)
class Method3D:
    """One 3D sweep method: ``group`` says which axes a group spans (None: a point method),
    ``block`` solves the group's system (``_blocks.py``)."""

    name: str
    summary: str
    group: tuple | None = None
    block: Callable = _blocks.point
    relaxed: bool = True
    #: the free voxels of groups that are not all free are updated in their group's pass,
    #: one by one in block order, and a sweep has no point pass (``_group_pass``)
    inline: bool = False

    @property
    def blocks(self) -> bool:
        return self.group is not None


METHODS = {
    m.name: m
    for m in (
        Method3D("gs", "red-black Gauss-Seidel (omega = 1)", relaxed=False),
        Method3D("sor", "red-black SOR"),
        Method3D("2-blsor", "block SOR, pairs of voxels along the last axis (W)", (False, False, True),
                 _blocks.pair_block),
        Method3D("4-blsor", "block SOR, 2x2 squares in the (H, W) plane", (False, True, True),
                 _blocks.square_block),
        Method3D("8-blsor", "block SOR, 2x2x2 cubes", (True, True, True), _blocks.cube_block),
        Method3D("2-blsor-inline", "block SOR, pairs along W; a pair with a wall or the goal voxel by voxel "
                 "in its pass", (False, False, True), _blocks.pair_block, inline=True),
        Method3D("4-blsor-inline", "block SOR, 2x2 squares in (H, W); a square with a wall or the goal voxel by "
                 "voxel in its pass", (False, True, True), _blocks.square_block, inline=True),
        Method3D("8-blsor-inline", "block SOR, 2x2x2 cubes; a cube with a wall or the goal voxel by voxel in its "
                 "pass", (True, True, True), _blocks.cube_block, inline=True),
    )
}


def pad_shape(shape):
    """The solver's grid: one layer more than the grid on each axis, rounded up to even."""
    return tuple(2 * (-(-(n + 1) // 2)) for n in shape)


def index(cell):
    a, b, c = cell
    return 4 * a + 2 * b + c


def split(full):
    """(..., D, H, W), even sizes -> the 8 sub-lattices (..., D/2, H/2, W/2), index 4a + 2b + c."""
    return tuple(full[..., a::2, b::2, c::2] for a, b, c in CELLS)


def merge(subs):
    """Inverse of ``split``."""
    *lead, d2, h2, w2 = subs[0].shape
    n = len(lead)
    stacked = jnp.stack(subs, axis=n).reshape(*lead, 2, 2, 2, d2, h2, w2)
    order = tuple(range(n)) + (n + 3, n, n + 4, n + 1, n + 5, n + 2)
    return stacked.transpose(order).reshape(*lead, 2 * d2, 2 * h2, 2 * w2)


def at(subs, cell, off):
    """The values at offset ``off`` (one step per axis at most) from the voxels of sub-lattice
    ``cell``."""
    moved = [p + d for p, d in zip(cell, off)]
    x = subs[index(tuple(m % 2 for m in moved))]
    for axis, m in enumerate(moved):
        tile = m // 2  # -1, 0 or +1: the tile the neighbour lies in
        if tile:
            x = stencil.shifted(x, tile, axis - 3, 3)
    return x


def group_bases(group):
    """One base cell per class of groups: the sub-lattice offsets on the ungrouped axes (the
    grouped axes' at 0). A class's groups are stacked over the 8-cell tiles."""
    choices = [(0,) if g else (0, 1) for g in group]
    return tuple(itertools.product(*choices))


def group_cells(base, group):
    """The cells of a class's groups, in block order (row-major over the grouped axes)."""
    axes = [i for i, g in enumerate(group) if g]
    cells = []
    for offs in _blocks.corners(len(axes)):
        cell = list(base)
        for i, o in zip(axes, offs):
            cell[i] = o
        cells.append(tuple(cell))
    return tuple(cells)


def inside(cell, off, group):
    """Whether the neighbour at ``off`` lies in the same group as ``cell``."""
    return all(d == 0 or (g and 0 <= p + d <= 1) for p, d, g in zip(cell, off, group))


@dataclasses.dataclass(frozen=True)
class Masks:
    """Per sub-lattice masks of one problem."""

    free: tuple    # free voxels (not occupied, not the goal)
    point: tuple   # voxels of the point passes: all free voxels, those of no block group, or
    #                (the inline methods) none
    group: dict    # base -> (2, tiles) bool: that class's group is all free and of colour 0, 1
    #: base -> (2, tiles) bool: that class's group has colour 0, 1 (the inline methods)
    colour: dict = dataclasses.field(default_factory=dict)


def make_masks(free, method: Method3D):
    if not method.blocks:
        return Masks(free=free, point=free, group={})
    d2, h2, w2 = free[0].shape
    tiles = jnp.zeros((d2, h2, w2), jnp.int32)
    for axis, g in enumerate(method.group):
        if g:
            tiles = tiles + jax.lax.broadcasted_iota(jnp.int32, (d2, h2, w2), axis)
    group, grouped, colours = {}, list(jnp.zeros_like(f) for f in free), {}
    for base in group_bases(method.group):
        cells = group_cells(base, method.group)
        ok = functools.reduce(jnp.logical_and, [free[index(c)] for c in cells])
        # colour: the grouped axes' tile indices plus the ungrouped axes' own offsets
        shift = sum(p for p, g in zip(base, method.group) if not g)
        colours[base] = jnp.stack([(tiles + shift) % 2 == colour for colour in (0, 1)])
        group[base] = colours[base] & ok
        for c in cells:
            grouped[index(c)] = grouped[index(c)] | ok
    if method.inline:
        return Masks(free=free, point=tuple(jnp.zeros_like(f) for f in free), group=group, colour=colours)
    point = tuple(f & ~g for f, g in zip(free, grouped))
    return Masks(free=free, point=point, group=group)


def frame(subs):
    """Each of the 8 sub-lattices (``split``) framed for the sweeps (``stencil.framed``), as
    the 2D ones are (``solvers/lattice.py``)."""
    return tuple(stencil.framed(x, 3) for x in subs)


def unframe(framed):
    """Inverse of ``frame``."""
    return tuple(stencil.unframed(x, 3) for x in framed)


def framed_at(framed, cell, off):
    """``at`` on framed sub-lattices, for the face steps the passes take: a slice
    (``stencil.framed_at``)."""
    moved = [p + d for p, d in zip(cell, off)]
    return stencil.framed_at(framed[index(tuple(m % 2 for m in moved))], tuple(m // 2 for m in moved))


def _own(phi, cell):
    return stencil.unframed(phi[index(cell)], 3)


def _replace(phi, updates, form, probe):
    """(the framed phi with ``updates`` ({cell: new inside}) in place, the change of the
    voxels they rewrote where ``probe`` asks for it: ``stencil.rewritten``)."""
    return stencil.rewritten(phi, {index(cell): x for cell, x in updates.items()}, form, probe, 3)


def _point_pass(phi, mask, cells, form, omega, scale=None, probe=None, unit=None):
    updates = {}
    for cell in cells:
        i = index(cell)
        near = [framed_at(phi, cell, off) for off in STEPS]
        if scale is not None:  # the neighbours at the voxel's tile's scale (``tile_scales``)
            near = stencil.held_terms(near, scale[cell], unit)
        own = _own(phi, cell)
        (new,) = form.update((own,), [near], _blocks.point, (omega[i],))
        updates[cell] = jnp.where(mask[i], new, own)
    return _replace(phi, updates, form, probe)


def _group_pass(phi, masks, method: Method3D, colour, form, omega, scale=None, unit=None, probe=None, point=None):
    """One colour of the groups: each all-free group of the colour solves its block system
    (``method.block``), over-relaxed voxel by voxel. An inline method's pass also updates the
    free voxels of the colour's other groups, one after another in block order, each from
    its group's current values (Gauss-Seidel within the group; ``_one_by_one``). ``scale``,
    ``point``: the factors of a held sweep (``tile_scales``, ``scales``), or None."""
    block = stencil.sharing(method.block, unit)  # its shared terms computed once
    updates = {}
    for base in group_bases(method.group):
        cells = group_cells(base, method.group)
        near = {(c, off): framed_at(phi, c, off) for c in cells for off in STEPS if not inside(c, off, method.group)}
        outside = [[near[(c, off)] for off in STEPS if not inside(c, off, method.group)] for c in cells]
        olds = tuple(_own(phi, c) for c in cells)
        omegas = tuple(omega[index(c)] for c in cells)
        if scale is not None:  # the outside neighbours brought to the group's scale
            # (``tile_scales``); the group's own voxels share its tile's exponent already
            outside = [[stencil.scaled(x, f) for x, f in zip(xs, fs)] for xs, fs in zip(outside, scale[base])]
        new = form.update(olds, outside, block, omegas)
        ok = masks.group[base][colour]
        if method.inline:
            alone = _one_by_one(cells, near, olds, masks, method, form, omegas, point, unit)
            new = [jnp.where(ok, n, a) for n, a in zip(new, alone)]
            ok = masks.colour[base][colour]
        for c, n, o in zip(cells, new, olds):
            updates[c] = jnp.where(ok, n, o)
    return _replace(phi, updates, form, probe)


def _one_by_one(cells, near, olds, masks, method: Method3D, form, omegas, point=None, unit=None):
    """The free voxels of one class of groups updated one after another in block order, each
    by the point formula from its neighbours outside the group (``near``) and its group's
    current values, the fixed ones kept: the inline methods' update of a group that is not
    all free. ``point``: a held sweep's point factors (``_factor_lists``), which bring each
    neighbour, in the group or not, to the voxel's own scale."""
    x = list(olds)
    for v, c in enumerate(cells):
        terms = []
        for off in STEPS:
            if inside(c, off, method.group):
                terms.append(x[cells.index(tuple(p + d for p, d in zip(c, off)))])
            else:
                terms.append(near[(c, off)])
        if point is not None:
            terms = stencil.held_terms(terms, point[c], unit)
        (new,) = form.update((x[v],), [terms], _blocks.point, (omegas[v],))
        x[v] = jnp.where(masks.free[index(c)], new, x[v])
    return x


def sweep(phi, masks, method: Method3D, form, omega, scales=None, unit=None, probe=None):
    """One sweep of ``method``; phi and omega are tuples of 8 sub-lattices. ``scales``: the
    factors of a sweep with held exponents (``tile_scales``), or None. ``unit``: a run-time 1.0
    for the group passes and the held point passes (``stencil.computed_once``), or None.
    ``probe``: None, the new phi; a bool, traced or not: (the new phi, the sweep's max-norm
    change, 0 where ``probe`` is False), as the 2D ``solvers.methods.sweep``.

    The sweep of one call: it frames phi and takes the frame off again (``frame``); a loop
    of sweeps runs ``framed_sweep`` between one frame and one unframe (``sweeps``)."""
    return sweeps(lambda x, p: framed_sweep(x, masks, method, form, omega, scales, unit, p))(phi, probe)


def framed_sweep(phi, masks, method: Method3D, form, omega, scales=None, unit=None, probe=None):
    """``sweep`` on a framed phi (``frame``), returning it framed. Where the passes run in
    one kernel each (``stencil.packs_passes``), ``unit`` is not used, as in 2D
    (``solvers.methods.framed_sweep``)."""
    if stencil.packs_passes():
        unit = None
    group, point = (None, None) if scales is None else scales
    change = None
    if method.blocks:
        for colour in (0, 1):
            phi, c = _group_pass(phi, masks, method, colour, form, omega, group, unit, probe, point)
            change = stencil.larger(change, c)
    if method.inline:
        return phi if probe is None else (phi, change)
    for cells in (RED, BLACK):
        phi, c = _point_pass(phi, masks.point, cells, form, omega, point, probe, unit)
        change = stencil.larger(change, c)
    return phi if probe is None else (phi, change)


def sweeps(step):
    """``step(framed phi, probe)`` (a ``framed_sweep`` with its settings bound) as the sweep
    of ``core.loop``, which frames its state once for a loop of stretches
    (``solvers.lattice.Framed``)."""
    return lattice.Framed(step, frame, unframe)


# ------------------------------------------------------------------ held exponents
# (the extended formulation's cheap sweeps, ``core.held_sweeps``, as in 2D)


def align(mantissas, exponents, method: Method3D, masks: Masks):
    """The held state with the voxels of every all-free group (those a group pass solves as a block)
    at the group's largest exponent, as in 2D (``solvers/methods.align``)."""
    if not method.blocks:
        return mantissas, exponents
    m, e = list(mantissas), list(exponents)
    for base in group_bases(method.group):
        idx = [index(c) for c in group_cells(base, method.group)]
        share_exponent(m, e, idx, [masks.group[base][0] | masks.group[base][1]] * len(idx))
    return tuple(m), tuple(e)


def scales(exponents, method: Method3D):
    """The factors of a sweep with held exponents from the 8 exponent sub-lattices, as in 2D
    (``solvers/methods.scales``): (group, point), ``group`` {base: outside factors per voxel}
    with the group's exponent as its scale (shared by the voxels of the groups its pass
    updates: ``align``), ``point`` {cell: its 6 neighbours' factors}."""
    return _factor_lists(lambda cell, off, own: held_factor(at(exponents, cell, off), exponents[index(own)]), method)


TILE = (True, True, True)  # ``inside`` with every axis grouped: the same 2 x 2 x 2 tile


def tile_scales(ref, method: Method3D):
    """The factors of a held sweep with one exponent per tile, ``ref``, as in
    2D (``solvers/methods.tile_scales``): (group, point), ``group`` {base: outside factors
    per voxel}, ``point`` {cell: its 6 neighbours' factors}, each None for a neighbour in the
    voxel's own tile, and one of six arrays (one per direction, an eighth of the grid's size)
    for one in the next tile."""
    across = {}
    for off in STEPS:
        x = ref
        for axis, d in enumerate(off):
            if d:
                x = stencil.shifted(x, d, axis - 3, 3)
        across[off] = held_factor(x, ref)

    return _factor_lists(lambda cell, off, own: None if inside(cell, off, TILE) else across[off], method)


def _factor_lists(factor, method: Method3D):
    """(group, point) of ``scales`` and ``tile_scales``, from ``factor(cell, off, own)``: the
    factor (or None) that brings the neighbour at ``off`` of sub-lattice ``cell`` to the
    scale of voxel ``own`` (a group's first voxel in a group pass, the voxel in a point pass
    and in an inline method's voxel-by-voxel update, ``_one_by_one``)."""
    group = None
    if method.blocks:
        group = {}
        for base in group_bases(method.group):
            cells = group_cells(base, method.group)
            group[base] = [[factor(c, off, cells[0]) for off in STEPS if not inside(c, off, method.group)]
                           for c in cells]
    return group, {cell: [factor(cell, off, cell) for off in STEPS] for cell in CELLS}


def problem(occupancy, goal):
    """The padded occupied voxels and the goal mask of a (D, H, W) grid and its (3,) goal."""
    shape = pad_shape(occupancy.shape)
    occ = jnp.pad(occupancy, [(0, p - n) for p, n in zip(shape, occupancy.shape)], constant_values=True)
    return occ, stencil.at(shape, goal)


def _prepared(occupancy, goal, method: str, form: Formulation, damp_walls: bool):
    """(occupied voxels, goal mask, ``run_at(state, omega, give_up, tol, patience, max_iters,
    check_every, tail, hold)``: the loop of one grid at one omega, ``core.loop``)."""
    meth = METHODS[method]
    occupied, goal_mask = problem(occupancy, goal)
    fixed = occupied | goal_mask
    masks = make_masks(split(~fixed), meth)
    links = stencil.tile_links(split(~occupied), 2, 3)
    if damp_walls:
        # omega = 1 at the voxels with a face neighbour that is a wall or the goal
        fixed_subs = split(fixed)
        near_fixed = tuple(functools.reduce(jnp.logical_or, [at(fixed_subs, c, off) for off in STEPS]) for c in CELLS)

    def per_voxel(omega, unit):
        if damp_walls:
            return tuple(jnp.where(n, 1.0, omega) for n in near_fixed)
        return stencil.uniform_omega(omega, masks.free[0].shape, unit, len(CELLS))

    def run_at(state, omega, give_up, tol, patience, max_iters, check_every, tail=True, hold="any"):
        unit = stencil.unit_of(jnp.asarray(omega, jnp.float64))
        om = per_voxel(omega, unit)
        settled = None
        if hasattr(form, "settle"):
            points = not meth.inline
            reach = core.front_reach(core.front_speed(points, 2 if meth.blocks else 0), check_every, 2)
            steps = core.front_steps(points, meth.blocks, check_every)
            settled = core.held_sweeps(lambda m, e: core.tile_align(m, e, unit, masks.free, reach, 3, links, steps),
                                       lambda e: tile_scales(e[0], meth),
                                       lambda e: scales(e, meth),
                                       lambda m, e: align(m, e, meth, masks),
                                       lambda fs: sweeps(lambda x, probe: framed_sweep(x, masks, meth, FLIPPED, om, fs,
                                                                                       unit, probe)))
        return core.loop(state, sweeps(lambda phi, probe: framed_sweep(phi, masks, meth, form, om, unit=unit,
                                                                       probe=probe)),
                         tol, patience, max_iters,
                         form=form, check_every=check_every, settled=settled, give_up=give_up, tail=tail,
                         hold=hold)

    return occupied, goal_mask, run_at


def run(occupancy, goal, omega, tol, patience, max_iters, *, method: str, form: Formulation, damp_walls: bool,
        check_every: int = 1, history: int = 0, tail: bool = True, hold: str = "any"):
    """The loop of one grid: ``core.Carry`` at the stop (its ``backoffs`` say which omega the
    last sweeps ran at, ``core.omega_after``). The loop and its stopping test (every
    ``check_every`` sweeps) are the 2D solver's (``core.loop``); a solve that stalls goes on
    with a smaller omega (``core.backed_off``).
    ``tail=False``: each loop ends at its last whole stretch of ``check_every`` sweeps before
    ``max_iters``, and ``run_tail`` runs the sweeps left (``core.loop``'s ``tail``).
    ``hold="tiles"``: or to where the grid needs each voxel's own held exponent, and
    ``run_on`` goes on from there (``core.loop``'s ``hold``)."""
    occupied, goal_mask, run_at = _prepared(occupancy, goal, method, form, damp_walls)
    values = jnp.where(occupied, form.wall, jnp.where(goal_mask, form.goal, form.init)).astype(jnp.float64)
    start = core.start(split(form.encode(values)), history)
    return core.backed_off(start, lambda c, om, give_up: run_at(c, om, give_up, tol, patience, max_iters,
                                                                check_every, tail, hold),
                           omega, tol, patience, max_iters, form=form)


def run_on(state, occupancy, goal, omega, tol, patience, max_iters, *, method: str, form: Formulation,
           damp_walls: bool, check_every: int, tail: bool, hold: str):
    """A loop of ``run`` gone on with from ``state``, holding ``hold`` (``core.loop``):
    ``"cells"`` for a grid that ``run`` handed over (``core.Carry.handover``)."""
    _, _, run_at = _prepared(occupancy, goal, method, form, damp_walls)
    return core.backed_off(state, lambda c, om, give_up: run_at(c, om, give_up, tol, patience, max_iters,
                                                                check_every, tail, hold),
                           omega, tol, patience, max_iters, form=form)


def run_tail(state, occupancy, goal, omega, tol, patience, max_iters, *, method: str, form: Formulation,
             damp_walls: bool):
    """The sweeps that ``run(..., tail=False)`` left before ``max_iters`` (fewer than its
    ``check_every``), at the omega it ended with (``omega``: the solve's first), the test
    every sweep."""
    _, _, run_at = _prepared(occupancy, goal, method, form, damp_walls)
    return run_at(state, core.omega_after(omega, state.backoffs), None, tol, patience, max_iters, 1)


def field(state, shape, form: Formulation):
    """The decoded field of a loop's state, cropped to the grid's ``shape``."""
    d, h, w = shape
    return form.decode(merge(state.phi))[..., :d, :h, :w]
