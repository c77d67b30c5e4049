"""The face-neighbour stencil in any number of dimensions: 5 points on a 2D map, 7 in a 3D
voxel grid. Used by the direct method and the 3D sweeps; the 2D sweeps work on the 4 x 4
sub-lattices of ``lattice.py`` instead, and share with the 3D ones the helpers for block
formulas (``computed_once``) and for a sweep that measures its own change (``pass_change``)."""

from __future__ import annotations

import functools
import itertools
import operator

import jax
import jax.numpy as jnp
import numpy as np


@functools.lru_cache(maxsize=None)
def offsets(ndim: int) -> tuple:
    """The stencil's offsets, the centre included, in row-major (lexicographic) order: the
    column order of a row of the sparse system. 2D: (-1, 0), (0, -1), (0, 0), (0, 1), (1, 0)."""
    unit = [tuple(s if a == axis else 0 for a in range(ndim)) for axis in range(ndim) for s in (-1, 1)]
    return tuple(sorted(unit + [(0,) * ndim]))


@functools.lru_cache(maxsize=None)
def neighbours(ndim: int) -> tuple:
    """The 2 ndim face neighbours' offsets, in the order of ``offsets``."""
    return tuple(o for o in offsets(ndim) if any(o))


def unit_of(omega):
    """A 1.0 that the compiler cannot see: omega / omega, exactly 1 for any finite omega != 0
    (every omega a solve accepts), for ``computed_once``."""
    return omega / omega


def computed_once(x, unit):
    """``x``, computed once into memory however many consumers read it.

    XLA's CPU backend fuses a cheap elementwise producer into each of its consumers and
    evaluates it again in each. Every output of a block formula reads every right-hand side
    of its group, so each output recomputes all of them: one output of a 3D square reads 16
    neighbours where its own sum needs 4, one of a cube 24 where 3 would do; and the shifted
    neighbour arrays that several outputs read are written out first. A division is one of
    the operations XLA does not duplicate into several consumers, so ``x / unit``, with
    ``unit`` a run-time 1.0 (``unit_of``), is computed once, with its neighbour shifts fused
    into it. x / 1.0 is x exactly: the results are bit for bit those without it. (A constant
    1.0 would be folded away; a 1.0 in the loop's carry could be too.) Measured, it makes
    the 3D squares' and cubes' sweeps much faster; the 2D ones, whose sub-lattices stay in
    cache, change within noise (``benchmarks/RESULTS.md``, section 14).

    The block formulas say which of their terms several outputs read: each takes a keyword
    ``once``, None or this function with its ``unit`` bound (``sharing``, ``once_each``)."""
    return x / unit


def sharing(block, unit):
    """``block`` (a block formula) with its ``once`` bound to ``computed_once`` at ``unit``;
    ``block`` itself where ``unit`` is None."""
    if unit is None:
        return block
    return functools.partial(block, once=functools.partial(computed_once, unit=unit))


def held_terms(near, factors, unit):
    """A held point update's neighbour terms (``core.held_sweeps``): each neighbour brought to
    the cell's scale, x * f, and summed in the order ``Formulation.update`` sums them, as one
    term computed once (``computed_once``) where ``unit`` is given. The update then reads one
    array where it read four (six in 3D) values and four (six) factors: measured, a held
    point SOR sweep took 10-25 % less time for the same bits (``benchmarks/RESULTS.md``,
    section 20)."""
    terms = [scaled(x, f) for x, f in zip(near, factors)]
    if unit is None:
        return terms
    return [computed_once(functools.reduce(operator.add, terms), unit)]  # left to right


def scaled(x, factor):
    """A held sweep's term: ``x * factor``, or x itself where ``factor`` is None (the value is
    at the update's scale already: ``methods.tile_scales``)."""
    return x if factor is None else x * factor


def once_each(once, *xs):
    """``xs``, each through ``once`` (``computed_once`` with its unit bound), or as they are
    where ``once`` is None."""
    return xs if once is None else tuple(once(x) for x in xs)


def pass_change(form, probe, olds, news):
    """The largest change ``form.change(old, new)`` over the sub-lattices a pass rewrote, where
    ``probe`` holds; None where ``probe`` is None (the sweep is not measured).

    This is how a sweep measures itself: each pass reports the change of the cells it wrote
    (each cell is written by one pass of a sweep, and the others keep it, so the largest of
    the passes' changes is the sweep's), while its old values are still live. A traced
    ``probe`` (the last sweep of a stretch, ``core.stretch``) puts the reduction under a
    ``lax.cond``: an unmeasured sweep pays a branch, not a pass over its field, so a stretch
    can be one loop of one copy of the sweep, where measuring the last sweep from outside
    compiles it twice (the bare sweeps, then the measured one). The price: the rewritten
    sub-lattices' old values stay live until measured, so XLA writes the passes out of place
    (``Formulation.measured_in_sweep`` says where that is worth it). ``probe=True``:
    measured, no branch."""
    if probe is None:
        return None
    largest = functools.partial(largest_change, form)
    if probe is True:
        return largest(olds, news)
    return jax.lax.cond(probe, largest, lambda o, n: jnp.zeros((), jnp.float64), olds, news)


def largest_change(form, olds, news):
    """The largest ``form.change(old, new)`` over pairs of sub-lattices: each pair reduced to
    its own maximum, then the maximum of those (exact in any order). Reducing the elementwise
    maximum of all the pairs' changes instead, one reduction over a fusion of every
    sub-lattice, made the stopping test of a paper-form SOR solve on a 330 x 270 room cost
    about 2.4 bare sweeps instead of 1.4 (``benchmarks/RESULTS.md``, section 20)."""
    return functools.reduce(jnp.maximum, [jnp.max(form.change(o, n)) for o, n in zip(olds, news)])


def larger(a, b):
    """The larger of two passes' changes (``pass_change``); either may be None (no pass yet,
    or a sweep not measured)."""
    if a is None or b is None:
        return b if a is None else a
    return jnp.maximum(a, b)


def shifted(x, s, axis, ndim):
    """``y[i] = x[i + s]`` along ``axis`` (negative: one of the last ``ndim`` axes) for s = -1
    or +1, the one slice that falls outside filled with x's last element (the last one over
    its last ``ndim`` axes): the shift of a sub-lattice to its neighbour in the next tile, in
    2D (``lattice.at``) and 3D (``voxels/_sweeps.at``).

    Why that fill is the value a wrapped shift (``jnp.roll``) would bring: the solver's grid
    ends in at least one padded layer of walls on every axis (``core.pad_shape``,
    ``voxels._sweeps.pad_shape``). A shift by -1 reads the sub-lattice of the tile's last
    layer on that axis, whose last layer is that padding, and every wall holds the same fixed
    value, the one at x's last element. (The held sweeps shift exponents too, per cell or
    per tile, ``methods.scales`` and ``methods.tile_scales``: whatever exponent the fill
    brings, the factor it gives, ``formulations.held_factor``, is finite, and it scales only
    terms that are 0 (the frame's walls) or that no update keeps.)
    A shift by +1 fills the layer of the cells of the grid's last layer, walls whose updates
    every pass discards (a block formula never reads a fixed cell's own terms), so any value
    serves. A pass gives the values of the wrapped shift bit for bit, at less cost:
    measured, a paper-form SOR sweep at 1024^2 took about a third less time
    (``benchmarks/RESULTS.md``). Not ``shift``: that pads every axis with one constant, for a
    whole grid, where a sub-lattice's fill is per channel and read from the array (and a
    pad-and-slice shift measured slower than this concatenation)."""
    n = x.shape[axis]
    edge = list(x.shape)
    edge[axis] = 1
    corner = x[(Ellipsis,) + (slice(-1, None),) * ndim]
    fill = jnp.broadcast_to(corner, tuple(edge))
    if s == -1:
        return jnp.concatenate([fill, jax.lax.slice_in_dim(x, 0, n - 1, axis=axis)], axis=axis)
    if s == 1:
        return jnp.concatenate([jax.lax.slice_in_dim(x, 1, n, axis=axis), fill], axis=axis)
    raise ValueError(f"a sub-lattice shift is by -1 or +1, not {s}")


def framed(x, ndim):
    """``x`` with a frame of one cell on each side of its last ``ndim`` axes, every frame cell
    holding x's last element (over those axes) as it is now: a sub-lattice whose neighbour
    shifts are plain slices (``framed_at``). Why: XLA's CPU backend does not fuse a shift (a
    concatenation or a pad) into a kernel with several outputs (``in_one_kernel``); a slice
    it does. The sweeps keep the frame as it was (``reframed``). Where a pass reads it, it
    holds what ``shifted`` would bring, bit for bit: a shift by -1 reads the frame of a
    sub-lattice of the tile's last layer, whose last element is a padded wall, a value no
    sweep changes; a shift by +1 reads the far frame only for the cells of the grid's last
    layer, walls whose updates every pass discards (``shifted`` says why both hold)."""
    corner = x[(Ellipsis,) + (slice(-1, None),) * ndim]
    for axis in range(x.ndim - ndim, x.ndim):
        edge = list(x.shape)
        edge[axis] = 1
        fill = jnp.broadcast_to(corner, tuple(edge))
        x = jnp.concatenate([fill, x, fill], axis=axis)
        corner = x[(Ellipsis,) + (slice(-1, None),) * ndim]
    return x


def unframed(x, ndim):
    """The inside of a ``framed`` array."""
    return x[(Ellipsis,) + (slice(1, -1),) * ndim]


def framed_at(x, offs):
    """``shifted`` along each axis by ``offs`` (one entry, -1, 0 or 1, per framed axis, the
    last ones), as a slice of the ``framed`` array x."""
    lead = x.ndim - len(offs)
    start = (0,) * lead + tuple(1 + s for s in offs)
    size = x.shape[:lead] + tuple(n - 2 for n in x.shape[lead:])
    return jax.lax.slice(x, start, tuple(a + n for a, n in zip(start, size)))


def reframed(old, inside, ndim):
    """The ``framed`` array ``old`` with its inside replaced by ``inside``: the frame kept as
    it was, bit for bit (a select, which XLA fuses into the pass that computes ``inside``)."""
    pads = [(0, 0)] * (old.ndim - ndim) + [(1, 1)] * ndim
    grown = jnp.pad(inside, pads)
    interior = functools.reduce(
        jnp.logical_and,
        [(i >= 1) & (i <= old.shape[a] - 2)
         for a, i in ((a, jax.lax.broadcasted_iota(jnp.int32, old.shape, a)) for a in range(old.ndim - ndim, old.ndim))])
    return jnp.where(interior, grown, old)


def rewritten(phi, updates, form, probe, ndim):
    """(the framed sub-lattices ``phi`` with ``updates`` ({index: new inside}) in place, the
    change of the cells they rewrote where ``probe`` asks for it: ``pass_change``): the end of
    every 2D and 3D pass. The frames are kept (``reframed``), and on the CPU the pass's
    outputs are computed by one kernel (``in_one_kernel``)."""
    olds = [unframed(phi[i], ndim) for i in updates]
    change = pass_change(form, probe, olds, list(updates.values()))
    framed = [reframed(phi[i], x, ndim) for i, x in updates.items()]
    if packs_passes():
        framed = in_one_kernel(framed)
    out = list(phi)
    for i, x in zip(updates, framed):
        out[i] = x
    return tuple(out), change


def uniform_omega(omega, shape, unit, count):
    """The relaxation of every cell, ``omega``, for each of ``count`` sub-lattices (of
    ``shape``): the scalar itself, or where the passes run in one kernel each
    (``packs_passes``) one array of it, written to memory once (``computed_once``). Why:
    LLVM left a pass's kernel unvectorised where it read omega as a scalar (measured, 2-2.4x
    the time of the same kernel reading an array)."""
    if not packs_passes():
        return (omega,) * count
    return (computed_once(jnp.full(shape, omega, jnp.float64), unit),) * count


def packs_passes() -> bool:
    """Whether a pass's outputs go through ``in_one_kernel``: on the CPU backend, whose
    compiler fuses each output of a pass into a kernel of its own (GPU compilers fuse
    sibling outputs into one kernel themselves)."""
    return jax.default_backend() == "cpu"


def in_one_kernel(xs):
    """The arrays ``xs`` (one shape), computed by one kernel: every term that several of them
    read is computed once, at each element, for all of them.

    XLA's CPU backend gives each output of a pass a kernel of its own (it has no
    multi-output fusion), so a term that several outputs read (a block's right-hand sides,
    a neighbour's shift) is computed again in each, or written to memory by a kernel of its
    own. One construct there computes several outputs in one loop: a reduction with several
    operands. Each x is given a trailing axis of two elements, itself and a -0, and summed
    over it from -0: x + -0 = x exactly for every x (-0, inf and NaN included), so the
    results are bit for bit those of the separate kernels. Measured, this made a 4-BLSOR group
    pass on framed sub-lattices cost about what a point sweep costs (``benchmarks/RESULTS.md``)."""
    xs = list(xs)
    if len(xs) < 2:
        return xs
    return list(_one_kernel(tuple(xs)))


@jax.jit
def _one_kernel(xs):
    # jitted so that a call outside a trace runs as inside one: run op by op, the reduction
    # flushed subnormal values to 0 (it did not in a compiled program)
    axis = xs[0].ndim
    ops = [jnp.pad(x[..., None], [(0, 0)] * axis + [(0, 1)], constant_values=-0.0) for x in xs]
    inits = [jnp.array(-0.0, x.dtype) for x in xs]
    return jax.lax.reduce(ops, inits, lambda a, b: tuple(p + q for p, q in zip(a, b)), (axis,))


def shift(x, off, fill):
    """``y[i] = x[i + off]``, ``fill`` outside the grid (offsets of -1, 0 or 1 per axis)."""
    shape = x.shape
    x = jnp.pad(x, 1, constant_values=fill)
    return x[tuple(slice(1 + d, 1 + d + n) for d, n in zip(off, shape))]


def parity(shape):
    """(sum of the coordinates) mod 2: the red (0) and black (1) colours of red-black order."""
    total = sum(jax.lax.broadcasted_iota(jnp.int32, shape, a) for a in range(len(shape)))
    return total % 2


def at(shape, cell):
    """The bool mask of one cell of a grid."""
    mask = jnp.ones(shape, bool)
    for a in range(len(shape)):
        mask = mask & (jax.lax.broadcasted_iota(jnp.int32, shape, a) == cell[a])
    return mask


def graph(free: np.ndarray):
    """The free cells' face-adjacency graph on flat indices, as a scipy CSR matrix."""
    from scipy.sparse import csr_matrix

    free = np.asarray(free, bool)
    idx = np.arange(free.size).reshape(free.shape)
    i, j = [], []
    for axis in range(free.ndim):
        lo = tuple(slice(None, -1) if a == axis else slice(None) for a in range(free.ndim))
        hi = tuple(slice(1, None) if a == axis else slice(None) for a in range(free.ndim))
        both = free[lo] & free[hi]
        i.append(idx[lo][both])
        j.append(idx[hi][both])
    i, j = np.concatenate(i), np.concatenate(j)
    return csr_matrix((np.ones(len(i), np.int8), (i, j)), shape=(free.size, free.size))


def component_host(free, cell) -> np.ndarray:
    """The cells face-connected to ``cell`` through ``free`` cells (a bool mask of any
    dimension), by a connected-component labelling on the host (scipy.ndimage, whose default
    structure is the face neighbours)."""
    from scipy import ndimage

    labels, _ = ndimage.label(np.asarray(free, bool))
    return labels == labels[tuple(int(v) for v in np.asarray(cell))]


def bfs_host(free, goal):
    """Steps from ``goal`` to every cell through free face neighbours, -1 where unreachable
    (a breadth-first search on the host, scipy.sparse.csgraph)."""
    from scipy.sparse import csgraph

    free = np.asarray(free, bool)
    start = int(np.ravel_multi_index(tuple(int(v) for v in np.asarray(goal)), free.shape))
    dist = csgraph.shortest_path(graph(free), method="D", directed=False, unweighted=True, indices=start)
    return np.where(np.isfinite(dist), dist, -1).astype(np.int32).reshape(free.shape)


def tile_links(passable, tile, ndim):
    """Which tiles of side ``tile`` values can pass between: {(axis, s): bool tile array},
    True at a tile whose neighbour one tile along ``axis``, the ``s`` way, holds a passable
    cell face to face with a passable cell of its own. ``passable``: the tile**ndim
    sub-lattices (cell order row-major, as ``lattice.split`` and ``voxels._sweeps.split``
    number them) of the cells values pass through, each of ``ndim`` axes (a batch goes
    through ``jax.vmap``)."""
    cells = list(itertools.product(range(tile), repeat=ndim))
    links = {}
    for axis in range(ndim):
        up = _unit_step(axis, 1, ndim)
        across = [passable[cells.index(c)] & shift(passable[cells.index(c[:axis] + (0,) + c[axis + 1:])], up, False)
                  for c in cells if c[axis] == tile - 1]
        links[(axis, 1)] = functools.reduce(jnp.logical_or, across)
        links[(axis, -1)] = shift(links[(axis, 1)], _unit_step(axis, -1, ndim), False)
    return links


def _unit_step(axis, s, ndim):
    return tuple(s if a == axis else 0 for a in range(ndim))


def along_links(xs, ops, fills, *, links, steps, active=True):
    """For each tile array x of ``xs``, the reduction of its ``ops`` entry (``jnp.maximum``,
    ``jnp.minimum``) over the tiles that a path of at most ``steps`` steps between linked
    tiles (``tile_links``) joins to each tile, its ``fills`` entry where none: ``steps``
    rounds of one step in one loop, none where ``active`` (a bool, traced or not) is False.
    A path through passable cells that crosses at most ``steps`` tile faces (each between
    linked tiles) joins tiles among these (a tile's own cells count)."""
    fills = [jnp.asarray(f, x.dtype) for x, f in zip(xs, fills)]
    ndim = len(links) // 2  # the tile arrays' axes, as ``tile_links`` counts them

    def step(c):
        i, ys = c
        outs = []
        for y, op, fill in zip(ys, ops, fills):
            out = y
            for (axis, s), link in links.items():
                out = op(out, jnp.where(link, shift(y, _unit_step(axis, s, ndim), fill), fill))
            outs.append(out)
        return i + 1, tuple(outs)

    _, out = jax.lax.while_loop(lambda c: (c[0] < steps) & active, step, (jnp.int32(0), tuple(xs)))
    return out


def around(x, op, fill, *, reach, ndim):
    """The reduction ``op`` (``jnp.maximum``, ``jnp.minimum``) of x over the box of ``reach``
    elements each way around each element of its last ``ndim`` axes, ``fill`` outside: one
    ``lax.reduce_window`` an axis. (Measured on a tile array of a 270 x 330 room: by shifts of
    1, 2, 4, ... it cost as much as five flipped sweeps of the room, each shift a kernel of
    its own.)"""
    lax_op = jax.lax.max if op is jnp.maximum else jax.lax.min
    for axis in range(x.ndim - ndim, x.ndim):
        window = [1] * x.ndim
        window[axis] = 2 * reach + 1
        pad = [(0, 0)] * x.ndim
        pad[axis] = (reach, reach)
        x = jax.lax.reduce_window(x, jnp.asarray(fill, x.dtype), lax_op, window, (1,) * x.ndim, pad)
    return x
