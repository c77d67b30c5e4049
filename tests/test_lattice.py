"""The sub-lattice layouts' neighbour shifts (2D ``lattice.at``, 3D ``voxels._sweeps.at``)
against a wrapped shift of the whole grid (``np.roll``): equal wherever a pass reads them, on
grids whose last row and column (layer) are padded walls holding one value, as the solver's
grids are."""

import itertools

import jax.numpy as jnp
import numpy as np
import pytest

from hpf_jax.solvers import lattice, stencil
from hpf_jax.voxels import _sweeps

WALL = -7.25  # any value the padded walls share


def padded_grid(rng, shape):
    """Random values with the last layer of every axis set to ``WALL``."""
    x = rng.normal(size=shape)
    for axis in range(len(shape)):
        idx = [slice(None)] * len(shape)
        idx[axis] = -1
        x[tuple(idx)] = WALL
    return x


def read_by_passes(shape, off):
    """The cells whose neighbour at ``off`` a pass keeps: all but those of the last layer of
    an axis with a +1 step (padded walls, whose updates are discarded)."""
    keep = np.ones(shape, bool)
    for axis, d in enumerate(off):
        if d == 1:
            idx = [slice(None)] * len(shape)
            idx[axis] = -1
            keep[tuple(idx)] = False
    return keep


@pytest.mark.parametrize("shape", [(8, 12), (16, 4), (4, 20)])
def test_2d_neighbours_are_the_wrapped_grid(shape):
    rng = np.random.default_rng(sum(shape))
    full = padded_grid(rng, shape)
    subs = lattice.split(jnp.asarray(full))
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        got = np.asarray(lattice.merge([lattice.at(subs, a, b, dr, dc) for a, b in lattice.CELLS]))
        want = np.roll(full, (-dr, -dc), axis=(0, 1))
        keep = read_by_passes(shape, (dr, dc))
        np.testing.assert_array_equal(got[keep], want[keep])
        if dr == -1:  # the frame above row 0 is the padded bottom row of walls
            np.testing.assert_array_equal(got[0], WALL)
        if dc == -1:
            np.testing.assert_array_equal(got[:, 0], WALL)


def test_2d_neighbours_with_leading_channels():
    """A formulation's channels (the extended form's mantissa and exponent) lead: each channel
    is shifted with its own wall value."""
    rng = np.random.default_rng(3)
    other = rng.normal(size=(8, 8))
    other[-1, :] = other[:, -1] = 2.0  # the second channel's walls hold another value
    full = np.stack([padded_grid(rng, (8, 8)), other])
    subs = lattice.split(jnp.asarray(full))
    got = np.asarray(lattice.merge([lattice.at(subs, a, b, -1, 0) for a, b in lattice.CELLS]))
    np.testing.assert_array_equal(got, np.roll(full, 1, axis=1))


@pytest.mark.parametrize("shape", [(4, 6, 8), (6, 4, 4)])
def test_3d_neighbours_are_the_wrapped_grid(shape):
    rng = np.random.default_rng(sum(shape))
    full = padded_grid(rng, shape)
    subs = _sweeps.split(jnp.asarray(full))
    for off in _sweeps.STEPS:
        got = np.asarray(_sweeps.merge([_sweeps.at(subs, cell, off) for cell in _sweeps.CELLS]))
        want = np.roll(full, tuple(-d for d in off), axis=(0, 1, 2))
        keep = read_by_passes(shape, off)
        np.testing.assert_array_equal(got[keep], want[keep])


def test_only_unit_shifts():
    with pytest.raises(ValueError, match="by -1 or \\+1"):
        stencil.shifted(jnp.zeros((4, 4)), 2, -1, 2)


def test_every_2d_step_pairs_with_one_sub_lattice():
    """Each step from each sub-lattice reads one other sub-lattice (the tile is 4 x 4)."""
    for (a, b), (dr, dc) in itertools.product(lattice.CELLS, ((-1, 0), (1, 0), (0, -1), (0, 1))):
        subs = tuple(jnp.full((2, 2), float(i)) for i in range(len(lattice.CELLS)))
        got = np.asarray(lattice.at(subs, a, b, dr, dc))
        assert got[1, 1] == ((a + dr) % 4) * 4 + (b + dc) % 4


# ---------------------------------------------------------------- framed sub-lattices
# The sweeps read neighbours as slices of sub-lattices framed by one cell (``lattice.frame``)
# and write a pass's outputs through one kernel (``stencil.in_one_kernel``): the same values.


@pytest.mark.parametrize("lead", [(), (2,), (3, 2)], ids=["plain", "channels", "batch+channels"])
def test_framed_neighbours_are_the_shifts(lead):
    rng = np.random.default_rng(len(lead))
    full = padded_grid(rng, lead + (8, 12)) if not lead else np.stack(
        [padded_grid(rng, (8, 12)) for _ in range(int(np.prod(lead)))]).reshape(lead + (8, 12))
    subs = lattice.split(jnp.asarray(full))
    framed = lattice.frame(subs)
    assert framed[0].shape == subs[0].shape[:-2] + (subs[0].shape[-2] + 2, subs[0].shape[-1] + 2)
    for (a, b), (dr, dc) in itertools.product(lattice.CELLS, ((-1, 0), (1, 0), (0, -1), (0, 1), (0, 0))):
        np.testing.assert_array_equal(np.asarray(lattice.framed_at(framed, a, b, dr, dc)),
                                      np.asarray(lattice.at(subs, a, b, dr, dc)))
    for x, y in zip(lattice.unframe(framed), subs):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("lead", [(), (2,)], ids=["plain", "channels"])
def test_3d_framed_neighbours_are_the_shifts(lead):
    rng = np.random.default_rng(7 + len(lead))
    full = jnp.asarray(rng.normal(size=lead + (6, 8, 10)))
    subs = _sweeps.split(full)
    framed = _sweeps.frame(subs)
    assert framed[0].shape == subs[0].shape[:-3] + tuple(n + 2 for n in subs[0].shape[-3:])
    for cell, off in itertools.product(_sweeps.CELLS, _sweeps.STEPS + ((0, 0, 0),)):
        np.testing.assert_array_equal(np.asarray(_sweeps.framed_at(framed, cell, off)),
                                      np.asarray(_sweeps.at(subs, cell, off)))
    for x, y in zip(_sweeps.unframe(framed), subs):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_reframe_keeps_the_frame_and_replaces_the_inside():
    rng = np.random.default_rng(5)
    framed = lattice.frame(lattice.split(jnp.asarray(padded_grid(rng, (8, 8)))))[3]
    inside = jnp.asarray(rng.normal(size=(2, 2)))
    got = np.asarray(lattice.reframe(framed, inside))
    np.testing.assert_array_equal(got[1:-1, 1:-1], np.asarray(inside))
    ring = np.ones(got.shape, bool)
    ring[1:-1, 1:-1] = False
    np.testing.assert_array_equal(got[ring], np.asarray(framed)[ring])


def test_in_one_kernel_gives_every_value_bit_for_bit():
    """x + -0 = x for every float64: -0, subnormals, infinities and NaN included."""
    specials = np.array([0.0, -0.0, 5e-324, -5e-324, np.inf, -np.inf, np.nan, 1.0, -2.5, 1e308])
    xs = [jnp.asarray(np.roll(specials, k).reshape(2, 5)) for k in range(3)]
    got = stencil.in_one_kernel(xs)
    for g, x in zip(got, xs):
        assert np.asarray(g).tobytes() == np.asarray(x).tobytes()
    assert stencil.in_one_kernel(xs[:1])[0] is xs[0]


def test_a_framed_sweep_is_the_plain_sweep():
    """``methods.sweep`` frames, sweeps and unframes; the framed loop of ``core.stretch`` gives
    the same field bit for bit as one such sweep at a time (both compiled: run op by op, XLA
    fuses no multiply-add, so a field can differ in its last bits from a compiled one)."""
    import jax

    from hpf_jax import formulations
    from hpf_jax.solvers import core, methods, table

    grid = np.zeros((13, 18), bool)
    grid[6, 2:15] = True
    prob = core.make_problem(jnp.asarray(grid), jnp.asarray([2, 3]))
    form = formulations.PAPER
    phi = core.init(prob, form, 0).phi
    for name in ("sor", "4-blsor", "2-blsor-full"):
        meth = table.get_method(name)
        masks = methods.make_masks(lattice.split(prob.free), meth, lattice.split(prob.goal_mask))
        om = (jnp.float64(1.7),) * 16
        plain = jax.jit(lambda p, n: jax.lax.fori_loop(0, n, lambda i, q: methods.sweep(q, masks, meth, form, om), p),
                        static_argnums=1)
        one, before = plain(phi, 5), plain(phi, 4)
        step = methods.sweeps(lambda x, probe: methods.framed_sweep(x, masks, meth, form, om, probe=probe))
        many, change = jax.jit(lambda p: core.stretch(step, p, 5, form))(phi)
        for x, y in zip(many, one):
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes(), name
        assert float(change) == float(stencil.largest_change(form, before, one))


def _tile_graph(passable, tile):
    """The brute-force tile graph: tiles joined where two passable cells face each other
    across their shared face; and, per cell, its tile."""
    p = np.asarray(passable)
    tiles = tuple(n // tile for n in p.shape)
    edges = set()
    for axis in range(p.ndim):
        lo = tuple(slice(None, -1) if a == axis else slice(None) for a in range(p.ndim))
        hi = tuple(slice(1, None) if a == axis else slice(None) for a in range(p.ndim))
        for c in np.argwhere(p[lo] & p[hi]):
            d = c.copy()
            d[axis] += 1
            s, t = tuple(c // tile), tuple(d // tile)
            if s != t:
                edges.add((s, t))
                edges.add((t, s))
    return tiles, edges


def _within(tiles, edges, steps):
    """Per tile, the tiles at most ``steps`` steps away in the tile graph (breadth first)."""
    near = {}
    for t in itertools.product(*[range(n) for n in tiles]):
        seen, front = {t}, {t}
        for _ in range(steps):
            front = {v for u in front for (a, v) in edges if a == u} - seen
            seen |= front
        near[t] = seen
    return near


@pytest.mark.parametrize("shape, tile", [((12, 16), 4), ((6, 8, 6), 2)])
def test_tile_links_bounds_are_those_of_the_tile_graph(shape, tile):
    """``stencil.along_links`` gives each tile the largest and smallest value of the tiles a
    path of at most ``steps`` linked steps joins to it, as a breadth-first search of the tile
    graph does; and every tile a path of ``steps`` cell steps through passable cells reaches
    is among them (the bound the held exponents' front relies on: ``core.front_bounds``)."""
    from scipy import ndimage

    rng = np.random.default_rng(11)
    ndim = len(shape)
    passable = rng.random(shape) < 0.6
    subs = lattice.split(jnp.asarray(passable)) if ndim == 2 else _sweeps.split(jnp.asarray(passable))
    links = stencil.tile_links(subs, tile, ndim)
    tiles, edges = _tile_graph(passable, tile)
    steps = 3
    near = _within(tiles, edges, steps)
    x = rng.normal(size=tiles)
    hi, lo = stencil.along_links((jnp.asarray(x), jnp.asarray(x)), (jnp.maximum, jnp.minimum), (-np.inf, np.inf),
                                 links=links, steps=steps)
    for t, ts in near.items():
        assert float(hi[t]) == max(x[u] for u in ts) and float(lo[t]) == min(x[u] for u in ts)
    (same,) = stencil.along_links((jnp.asarray(x),), (jnp.maximum,), (-np.inf,), links=links, steps=steps,
                                    active=jnp.array(False))
    np.testing.assert_array_equal(np.asarray(same), x)
    # cell paths of ``steps`` steps from each passable cell stay among those tiles
    ball = ndimage.generate_binary_structure(ndim, 1)
    for c in np.argwhere(passable)[::5]:
        seen = np.zeros(shape, bool)
        seen[tuple(c)] = True
        for _ in range(steps):
            seen = ndimage.binary_dilation(seen, ball) & passable
        assert {tuple(v // tile) for v in np.argwhere(seen)} <= near[tuple(c // tile)]
