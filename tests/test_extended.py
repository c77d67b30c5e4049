"""The "extended" formulation: mantissa and exponent per cell (``formulations.ExtendedFormulation``).

Its scalings are exact powers of two, so where the flipped form stays in float64's normal range
the two must take the same sweeps to the same stop; and the bit tricks that replace frexp and
ldexp must be exact over the whole range."""

import jax.numpy as jnp
import numpy as np
import pytest

import hpf_jax as hpf
from hpf_jax import _solve, formulations, mapgen


def test_pow2_is_exact_and_flushes_below_the_normal_range():
    k = np.arange(-1100, 1024, dtype=np.float64)
    got = np.asarray(formulations._pow2(jnp.asarray(k)))
    want = np.where(k >= -1022, np.ldexp(1.0, np.maximum(k, -1022).astype(int)), 0.0)
    np.testing.assert_array_equal(got, want)


def test_normalise_splits_exactly():
    rng = np.random.default_rng(0)
    r = rng.standard_normal(4000) * np.exp2(rng.integers(-1000, 1000, 4000).astype(float))
    e0 = rng.integers(-5000, 5000, 4000).astype(float)
    m, e = np.asarray(formulations._normalise(jnp.asarray(r), jnp.asarray(e0)))
    assert np.all((np.abs(m) >= 1.0) & (np.abs(m) < 2.0))
    assert np.all(e == np.round(e))
    # m * 2**(e - e0) == r exactly (e - e0 is the exponent of r, well inside ldexp's range).
    np.testing.assert_array_equal(np.ldexp(m, (e - e0).astype(int)), r)


def test_normalise_keeps_zero_inf_and_nan():
    r = jnp.asarray([0.0, -0.0, 5e-324, np.inf, -np.inf, np.nan])
    m, e = np.asarray(formulations._normalise(r, jnp.zeros(6)))
    assert np.all(m[:3] == 0.0) and np.all(e[:3] == formulations.ZERO_EXPONENT)
    assert m[3] == np.inf and m[4] == -np.inf and np.isnan(m[5])


# a point update and a block update (gs and 2-blsor are the same two formulas' patterns), and
# the full blocks, whose front moves fastest (``methods.front_speed``)
@pytest.mark.parametrize("method", ["sor", "4-blsor", "4-blsor-full"])
def test_extended_takes_the_flipped_forms_sweeps(method):
    """On a room where psi stays above 1e-300, every sweep of "extended" is the flipped sweep
    scaled by powers of two: the same number of sweeps, the same stop, the same field. (With
    the front's band one step too short, 4-blsor-full took 384 sweeps here against 376.)"""
    grid = mapgen.structured_room(40, 48, seed=2)
    goal = tuple(int(v) for v in np.argwhere(~grid)[60])
    flipped = hpf.solve(grid, goal, method, formulation="flipped", throw=False)
    ext = hpf.solve(grid, goal, method, formulation="extended", throw=False)
    psi = np.asarray(flipped.potential)
    assert np.min(psi[np.asarray(flipped.reachable)]) > 1e-300  # the premise
    assert int(ext.iterations) == int(flipped.iterations)
    assert int(ext.status) == int(flipped.status)
    assert float(ext.change) == float(flipped.change)
    u = np.asarray(ext.potential)
    reach = np.asarray(ext.reachable)
    np.testing.assert_allclose(u[reach], np.log(psi[reach]), rtol=1e-15, atol=1e-15)
    assert np.all(u[~reach] == -np.inf)


def test_extended_agrees_with_log_beyond_float64():
    """On a one-cell maze psi falls far below 1e-308: "extended" and "log" solve the same
    equation, so their log fields agree to the stopping tolerance."""
    grid = mapgen.perfect_maze(64, 64, corridor=1, wall=1, seed=4)
    goal = tuple(int(v) for v in np.argwhere(~grid)[0])
    ext = hpf.solve(grid, goal, "sor", formulation="extended")
    log = hpf.solve(grid, goal, "sor", formulation="log")
    reach = np.asarray(ext.reachable)
    u, v = np.asarray(ext.potential)[reach], np.asarray(log.potential)[reach]
    assert np.min(u) < np.log(1e-308)
    np.testing.assert_allclose(u, v, rtol=1e-11)


def test_settle_keeps_values_and_the_scale_of_zeros():
    m = jnp.asarray([0.0, 3.0, -6.0, 2.0 ** -900, 1.5])
    e = jnp.asarray([17.0, 0.0, 5.0, -2000.0, formulations.ZERO_EXPONENT])
    m2, e2 = (np.asarray(x) for x in formulations.EXTENDED.settle(jnp.stack([m, e])))
    assert m2[0] == 0.0 and e2[0] == 17.0  # a zero keeps its exponent
    np.testing.assert_array_equal(np.ldexp(m2[1:4], (e2[1:4] - e[1:4]).astype(int)), np.asarray(m[1:4]))
    assert np.all((np.abs(m2[1:]) >= 1.0) & (np.abs(m2[1:]) < 2.0))


# the point, group and full-block passes (sor's point passes are 4-blsor's)
@pytest.mark.parametrize("method", ["4-blsor", "4-blsor-full"])
def test_held_exponents_give_the_extended_sweeps_beyond_float64(method):
    """The loop holds the exponents for stretches of sweeps, one per tile (``core.tile_align``),
    while the front moves and after it. On a maze whose field falls far below float64's range,
    N sweeps that way (the test every 8 sweeps) equal N extended sweeps with the test every
    sweep (which never holds them), bit for bit: both are the flipped arithmetic, scaled
    exactly."""
    grid = mapgen.perfect_maze(64, 64, corridor=1, wall=1, seed=4)
    goal = tuple(int(v) for v in np.argwhere(~grid)[0])
    kw = dict(formulation="extended", tol=1e-300, patience=10**6, max_iters=400, throw=False)
    held = hpf.solve(grid, goal, method, check_every=8, **kw)
    plain = hpf.solve(grid, goal, method, history=400, **kw)  # a history tests every sweep
    reach = np.asarray(plain.reachable)
    u = np.asarray(plain.potential)
    # the same stop; a test every 8 sweeps ends up to 7 sweeps later (here both run to the
    # sweep limit, or to an exact fixed point: a change of 0)
    assert int(plain.iterations) <= int(held.iterations) < int(plain.iterations) + 8
    assert int(held.status) == int(plain.status)
    assert np.all(np.isfinite(u[reach])) and np.min(u[reach]) < np.log(1e-308)  # the premise ...
    front = int(np.argmax(np.asarray(plain.history) < 1.0))  # changes are 1 while cells arrive
    assert 0 < front < int(plain.iterations) - 32
    # ... and stretches with held exponents ran, in whole stretches, while the front moved too
    n_held = int(held.held_iterations)
    assert int(held.iterations) - front < n_held <= int(held.iterations) and n_held % 8 == 0
    assert int(plain.held_iterations) == 0
    np.testing.assert_array_equal(np.asarray(held.potential), u)


def _return_corridor(n=64):
    """A one-cell corridor that winds from the goal at (1, 3) down the grid in rows six apart
    (thick walls: no 4 x 4 tile holds two rows) and comes back up column 1, ending at (3, 1),
    two cells from the goal across a wall: the goal's tile holds values about 2 ** -1300
    apart."""
    g = np.ones((n, n), bool)
    rows = list(range(1, n - 8, 6))
    for i, r in enumerate(rows):
        g[r, 3:n - 1] = False
        if i + 1 < len(rows):
            c = n - 2 if i % 2 == 0 else 3
            g[r:rows[i + 1] + 1, c] = False
    assert len(rows) % 2 == 0  # the last row runs right to left, to column 3
    g[rows[-1], 1:4] = False
    g[3:rows[-1] + 1, 1] = False
    return g, (1, 3)


def _tiles_fit(potential):
    """Whether a field's held state fits one exponent per tile (``core.tile_align``)."""
    from hpf_jax.solvers import core, lattice

    u = np.asarray(potential)
    h, w = u.shape
    full = np.full(core.pad_shape(h, w), -np.inf)
    full[:h, :w] = u
    psi = np.where(np.isfinite(full), 1.0, 0.0)  # psi = 2 ** e exactly, e = u / log 2 rounded
    e = np.where(np.isfinite(full), np.round(full / np.log(2.0)), formulations.ZERO_EXPONENT)
    m, e = lattice.split(jnp.asarray(psi)), lattice.split(jnp.asarray(e))
    return bool(core.tile_align(m, e)[2])


def test_tile_exponent_is_exact_and_tells_when_a_tile_does_not_fit():
    rng = np.random.default_rng(3)
    n, tiles = 16, 500
    m = rng.uniform(1.0, 2.0, (n, tiles)) * rng.choice([-1.0, 1.0], (n, tiles))
    spread = rng.integers(0, 1100, tiles).astype(float)  # each tile's exponents lie in [top - spread, top]
    top = rng.integers(-3000, 3000, tiles).astype(float)
    e = top - np.round(rng.uniform(0, 1, (n, tiles)) * spread)
    e[0] = top - spread  # the smallest and the largest are there
    e[1] = top
    m[2, ::7], e[2, ::7] = 0.0, 50_000.0  # zeros keep no say in the tile's exponent
    m[:, 5], e[:, 5] = 0.0, formulations.ZERO_EXPONENT  # a tile of walls
    scaled, ref, fits = formulations.share_tile_exponent(tuple(jnp.asarray(m)), tuple(jnp.asarray(e)), 2.0 ** -896)
    scaled, ref = np.asarray(jnp.stack(scaled)), np.asarray(ref)
    live = np.arange(tiles) != 5
    np.testing.assert_array_equal(ref[live], top[live])
    assert ref[5] == formulations.ZERO_EXPONENT and np.all(scaled[:, 5] == 0.0)
    # the same values, exactly, where the tile's spread keeps them in float64's normal range
    ok = live & (spread <= 1021)
    back = np.ldexp(scaled[:, ok], (ref[ok] - e[:, ok]).astype(int))
    np.testing.assert_array_equal(back, m[:, ok])
    assert bool(fits) == bool(np.all(spread[live] <= 896))
    sub = (spread > 896) | ~live
    _, _, fits_without = formulations.share_tile_exponent(tuple(jnp.asarray(m[:, ~sub])), tuple(jnp.asarray(e[:, ~sub])),
                                                          2.0 ** -896)
    assert bool(fits_without) and not bool(fits)


@pytest.mark.parametrize("method, sweeps", [("sor", 440), ("4-blsor-full", 240)])
def test_held_exponents_are_each_cells_own_where_a_tile_does_not_fit(method, sweeps, record_loops):
    """A thin wall between the goal and the far end of a long corridor: one tile holds values
    about 2 ** -1300 apart, beyond float64's range, so the loop cannot hold one exponent per
    tile and holds each cell's own. That is a loop of its own: the first hands the solve
    over to it once the front has passed. The field is the direct solve's, and N sweeps that
    way (past the handover, short of convergence) equal N extended sweeps with the test
    every sweep, bit for bit."""
    grid, goal = _return_corridor()
    calls = record_loops(_solve, "_compiled_one")
    sol = hpf.solve(grid, goal, method, formulation="extended")
    (run, k, handed), (cells, k_end, again) = calls
    assert (run, cells) == ("run", "cells") and handed and not again and 0 < k < k_end == int(sol.iterations)
    direct = hpf.solve(grid, goal, "direct", formulation="extended")
    reach = np.asarray(sol.reachable)
    u = np.asarray(sol.potential)
    assert np.min(u[reach]) < -1200 * np.log(2.0) and not _tiles_fit(u)  # the premise
    assert int(sol.held_iterations) > 0 and int(sol.stuck_cells) == 0
    np.testing.assert_allclose(u[reach], np.asarray(direct.potential)[reach], rtol=1e-12, atol=1e-12)
    kw = dict(formulation="extended", tol=1e-300, patience=10**6, max_iters=sweeps, throw=False)
    calls.clear()
    held = hpf.solve(grid, goal, method, check_every=8, **kw)
    assert [name for name, _, _ in calls] == ["run", "cells"] and calls[0][1] < sweeps
    plain = hpf.solve(grid, goal, method, history=sweeps, **kw)  # a history tests every sweep
    assert int(held.iterations) == int(plain.iterations) == sweeps and int(held.held_iterations) > 0
    np.testing.assert_array_equal(np.asarray(held.potential), np.asarray(plain.potential))


def test_held_exponents_share_one_per_tile_where_the_tiles_fit(record_loops):
    """The same corridor without its way back: every tile holds one stretch of it, so the held
    sweeps share one exponent per tile (in the first loop alone), and N of them (after the
    front) give N extended sweeps' field bit for bit, where it falls far below float64's
    range."""
    grid, goal = _return_corridor()
    grid[:, :3] = True  # no way back up column 1
    kw = dict(formulation="extended", tol=1e-300, patience=10**6, max_iters=440, throw=False)
    calls = record_loops(_solve, "_compiled_one")
    held = hpf.solve(grid, goal, "sor", check_every=8, **kw)
    assert [name for name, _, _ in calls] == ["run"]
    plain = hpf.solve(grid, goal, "sor", history=440, **kw)
    reach = np.asarray(plain.reachable)
    u = np.asarray(plain.potential)
    assert np.min(u[reach]) < -1100 * np.log(2.0) and _tiles_fit(u)  # the premise
    assert int(held.iterations) == int(plain.iterations) == 440
    assert int(held.held_iterations) >= 64 and int(plain.held_iterations) == 0
    np.testing.assert_array_equal(np.asarray(held.potential), u)


def _serpentine(h=32, w=128, pitch=5):
    """A one-cell corridor from the goal at (1, 1) along rows ``pitch`` apart, turning at the
    ends: a row's cells lie across a thick wall from those of the next, which are ``w`` cells
    further along the corridor and far smaller."""
    g = np.ones((h, w), bool)
    rows = list(range(1, h - 1, pitch))
    for i, r in enumerate(rows):
        g[r, 1:w - 1] = False
        if i + 1 < len(rows):
            c = w - 2 if i % 2 == 0 else 1
            g[r:rows[i + 1] + 1, c] = False
    return g, (1, 1)


def test_the_front_is_held_where_a_box_around_it_reaches_through_walls():
    """Around the front in a winding corridor, the box of tiles that values could come from
    in one stretch (``core.front_reach``) holds the rows above, across the walls, whose
    values lie further above the front's than one tile exponent allows: a box alone keeps the
    loop from holding exponents while the front moves there. Values come only along the
    corridor, and the bounds along paths between linked tiles (``core.front_bounds``) allow
    it: every sweep is held, and the field is the direct solve's."""
    from hpf_jax.solvers import core, lattice, stencil

    grid, goal = _serpentine()
    mid = hpf.solve(grid, goal, "sor", formulation="extended", max_iters=240, throw=False)
    # the premise: the state after 240 sweeps (the front half way) by the box alone does not fit
    u = np.asarray(mid.potential)
    h, w = u.shape
    full = np.full(core.pad_shape(h, w), -np.inf)
    full[:h, :w] = u
    reached = np.isfinite(full)
    mant = lattice.split(jnp.asarray(np.where(reached, 1.0, 0.0)))
    expo = lattice.split(jnp.asarray(np.where(reached, np.round(full / np.log(2.0)), formulations.ZERO_EXPONENT)))
    passable = np.zeros_like(reached)
    passable[:h, :w] = ~grid
    free = passable.copy()
    free[goal] = False
    free_subs = lattice.split(jnp.asarray(free))
    reach, steps = core.front_reach(core.front_speed(True, 0), 8, lattice.T), core.front_steps(True, False, 8)
    links = stencil.tile_links(lattice.split(jnp.asarray(passable)), lattice.T, 2)
    assert np.any(free & ~reached)
    assert not bool(core.tile_align(mant, expo, None, free_subs, reach, 2)[2])
    assert bool(core.tile_align(mant, expo, None, free_subs, reach, 2, links, steps)[2])
    sol = hpf.solve(grid, goal, "sor", formulation="extended")
    assert int(sol.held_iterations) == int(sol.iterations) and int(sol.stuck_cells) == 0
    reach_ = np.asarray(sol.reachable)
    assert np.min(np.asarray(sol.potential)[reach_]) < -1400 * np.log(2.0)  # far below float64's range
    direct = hpf.solve(grid, goal, "direct", formulation="extended")
    np.testing.assert_allclose(np.asarray(sol.potential)[reach_], np.asarray(direct.potential)[reach_],
                               rtol=1e-12, atol=1e-12)
