"""The 3D block methods ("2-blsor", "4-blsor", "8-blsor" and their "-inline" variants), every 3D
sweep in every formulation,
and batches of voxel grids: against scipy's spsolve of the 7-point system on small random
grids, the block sweeps against block Gauss-Seidel in numpy, the block inverses against
numpy.linalg.solve, a batch against its grids alone, and bad input.

One grid shape throughout, so each (method, formulation) compiles once; "gs" and "sor" share
their compiled loop (omega is an argument)."""

import itertools

import numpy as np
import pytest

import hpf_jax as hpf
from hpf_jax import _batch, voxels
from hpf_jax.voxels import _blocks, worlds
from test_voxels import assert_complete_field, random_grid, reference

SHAPE = (4, 6, 8)
BLOCKS = ("2-blsor", "4-blsor", "8-blsor")
INLINE = ("2-blsor-inline", "4-blsor-inline", "8-blsor-inline")


def grids(seed, n=2):
    rng = np.random.default_rng(seed)
    return [random_grid(rng, SHAPE, density=0.1) for _ in range(n)]


def all_free_groups(grid, goal, size):
    """How many groups of ``size`` voxels (even corners) are all free: the block passes' work."""
    free = ~np.asarray(grid, bool)
    free[goal] = False
    d, h, w = (n - n % s for n, s in zip(free.shape, size))
    tiles = free[:d, :h, :w].reshape(d // size[0], size[0], h // size[1], size[1], w // size[2], size[2])
    return int(tiles.all(axis=(1, 3, 5)).sum())


SIZES = {"2-blsor": (1, 1, 2), "4-blsor": (1, 2, 2), "8-blsor": (2, 2, 2)}
SIZES.update({m + "-inline": size for m, size in SIZES.items()})


def block_gauss_seidel(grid, goal, size, sweeps, inline=False):
    """``sweeps`` sweeps of block Gauss-Seidel (omega = 1) in the flipped form, voxel by voxel
    in numpy, in the order ``voxels/_sweeps.py`` documents: the all-free groups of ``size``
    voxels with even corners, colour (sum of coordinate // size) mod 2, colour 0 then colour 1,
    each group's system (6 I - A) x = b solved by numpy.linalg.solve; then the free voxels of
    no such group, red (z + r + c even) then black, each a sixth of its six neighbours. Walls
    and the space outside the grid hold 0, the goal 1. ``inline``: no point passes; instead
    each colour's pass also takes the free voxels of its other groups (the groups that
    reach past the grid's end too), one after another in block order, each a sixth of its
    six neighbours' current values."""
    fixed = np.asarray(grid, bool).copy()
    fixed[goal] = True
    x = np.zeros(fixed.shape)
    x[goal] = 1.0
    steps = [s * e for e in np.eye(3, dtype=int) for s in (-1, 1)]

    def outside_sum(v, group):
        near = (tuple(np.add(v, d)) for d in steps)
        return sum(x[n] for n in near if n not in group and all(0 <= i < m for i, m in zip(n, x.shape)))

    offsets = list(itertools.product(*map(range, size)))
    groups = {0: [], 1: []}
    partial = {0: [], 1: []}
    inside = lambda v: all(0 <= i < n for i, n in zip(v, x.shape))  # noqa: E731
    for corner in itertools.product(*(range(0, n, s) for n, s in zip(x.shape, size))):
        cells = [tuple(np.add(corner, o)) for o in offsets]
        colour = sum(c // s for c, s in zip(corner, size)) % 2
        if all(inside(v) and not fixed[v] for v in cells):
            groups[colour].append(cells)
        else:
            partial[colour].append([v for v in cells if inside(v) and not fixed[v]])
    grouped = {v for colour in groups.values() for cells in colour for v in cells}
    alone = [] if inline else [tuple(v) for v in np.argwhere(~fixed) if tuple(v) not in grouped]
    for _ in range(sweeps):
        for colour in (0, 1):  # groups of one colour never touch: each from the same values
            new = {}
            for cells in groups[colour]:
                a = 6.0 * np.eye(len(cells)) - np.array([[np.abs(np.subtract(p, q)).sum() == 1 for q in cells]
                                                         for p in cells])
                new.update(zip(cells, np.linalg.solve(a, [outside_sum(v, set(cells)) for v in cells])))
            for v, value in new.items():
                x[v] = value
            for cells in partial[colour] if inline else ():
                for v in cells:
                    x[v] = outside_sum(v, ()) / 6.0
        for parity in (0, 1):  # red, then black
            new = {v: outside_sum(v, ()) / 6.0 for v in alone if sum(v) % 2 == parity}
            for v, value in new.items():
                x[v] = value
    return x


@pytest.mark.parametrize("n, block, den, by_distance", [
    (1, _blocks.pair_block, 35, (6, 1)),
    (2, _blocks.square_block, 96, (17, 3, 1)),
    (3, _blocks.cube_block, 315, (58, 11, 4, 2)),
])
def test_block_inverses(n, block, den, by_distance):
    """The closed-form inverse (entries by Hamming distance over the denominator) is the
    inverse of 6 I - A, and the block formula solves the system as numpy.linalg.solve does."""
    a = _blocks.group_matrix(n)
    corners = _blocks.corners(n)
    closed = np.array([[by_distance[sum(p != q for p, q in zip(x, y))] for y in corners] for x in corners]) / den
    np.testing.assert_allclose(closed @ a, np.eye(2 ** n), rtol=0, atol=1e-15)
    rng = np.random.default_rng(n)
    for scale in (1.0, 1e-200):
        b = rng.random((2 ** n, 5)) * scale
        want = np.linalg.solve(a, b)
        got = np.array(block(*b))
        np.testing.assert_allclose(got, want, rtol=1e-15, atol=0)


@pytest.mark.parametrize("method", BLOCKS + INLINE)
@pytest.mark.parametrize("formulation", ["paper", "flipped"])
def test_block_methods_equal_spsolve(method, formulation):
    form = hpf.get_formulation(formulation)
    for grid, goal in grids(11):
        assert all_free_groups(grid, goal, SIZES[method]) >= 3
        want = reference(grid, goal, form.wall, form.goal)
        sol = voxels.solve(grid, goal, method=method, formulation=formulation, tol=1e-15)
        # the whole field: walls and unreachable pockets hold the wall value, as in the reference
        np.testing.assert_allclose(np.asarray(sol.potential), want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("method", BLOCKS + INLINE)
def test_block_sweeps_are_block_gauss_seidel(method):
    """The block methods solve their groups' systems: at omega = 1, 8 sweeps (one stretch of
    the stopping test, so no other loop compiles) equal 8 sweeps of block Gauss-Seidel in
    numpy, to rounding (1e-15 relative). Point sweeps in the block methods' place (no group
    ever all free) are off by far more than that, 45% to 67% of a voxel's value at worst on
    these grids: a pair, square or cube solved at once moves further per sweep than a
    red-black pass."""
    for grid, goal in grids(17):
        assert all_free_groups(grid, goal, SIZES[method]) >= 3
        want = block_gauss_seidel(grid, goal, SIZES[method], 8, inline=method in INLINE)
        sol = voxels.solve(grid, goal, method=method, formulation="flipped", omega=1.0, tol=1e-15, max_iters=8,
                           throw=False)
        assert int(sol.iterations) == 8 and np.count_nonzero(want) > 0.5 * (~grid).sum()
        np.testing.assert_allclose(np.asarray(sol.potential), want, rtol=1e-14, atol=0)


@pytest.mark.parametrize("method", INLINE[1:])
def test_inline_sweeps_on_odd_sizes(method):
    """On odd sizes the last groups reach past the grid into the padding (walls there): the
    inline methods update their free voxels one by one as block Gauss-Seidel in numpy does."""
    rng = np.random.default_rng(23)
    for _ in range(2):
        grid, goal = random_grid(rng, (3, 5, 7), density=0.1)
        want = block_gauss_seidel(grid, goal, SIZES[method], 8, inline=True)
        sol = voxels.solve(grid, goal, method=method, formulation="flipped", omega=1.0, tol=1e-15, max_iters=8,
                           throw=False)
        assert int(sol.iterations) == 8 and np.count_nonzero(want) > 0.5 * (~grid).sum()
        np.testing.assert_allclose(np.asarray(sol.potential), want, rtol=1e-14, atol=0)


@pytest.mark.parametrize("method", ("gs", "sor") + BLOCKS + INLINE[1:])  # "gs" is "sor" at omega 1: one loop
@pytest.mark.parametrize("formulation", ["log", "extended"])
def test_complete_forms_by_sweeps_equal_spsolve(method, formulation):
    """log(psi) over the whole field against the reference (``assert_complete_field``)."""
    for grid, goal in grids(12):
        psi = reference(grid, goal, 0.0, 1.0)
        sol = voxels.solve(grid, goal, method=method, formulation=formulation, tol=1e-15)
        assert int(sol.stuck_cells) == 0
        assert (psi > 1e-300).sum() > 0.5 * (~grid).sum()
        assert_complete_field(sol.potential, psi)


def test_extended_is_flipped_bit_for_bit():
    """Where psi is representable the extended form runs the flipped iteration exactly: the
    same sweeps and bit-identical changes (its potential, log psi, is decoded from a mantissa
    and an exponent, so it equals log of the flipped one to rounding only)."""
    grid, goal = grids(13, 1)[0]
    ext = voxels.solve(grid, goal, method="8-blsor", formulation="extended", tol=1e-15)
    flip = voxels.solve(grid, goal, method="8-blsor", formulation="flipped", tol=1e-15)
    assert int(ext.iterations) == int(flip.iterations)
    assert float(ext.change) == float(flip.change) and float(ext.best_change) == float(flip.best_change)
    reach = np.asarray(flip.reachable)
    np.testing.assert_allclose(np.asarray(ext.potential)[reach], np.log(np.asarray(flip.potential)[reach]),
                               rtol=1e-15, atol=0)


@pytest.mark.parametrize("method", ["sor", "8-blsor", "4-blsor-inline"])
def test_held_exponents_give_the_extended_sweeps_beyond_float64(method):
    """The loop holds the extended form's exponents for stretches of sweeps, one per tile where
    the values fit, each voxel's own after the front elsewhere (as in 2D; which of the two ran
    here is not asserted: the corridor below hands over to the second for sure): on a maze
    whose field falls far below float64's range, N sweeps that way equal N extended sweeps
    with the test every sweep (which never holds them), bit for bit."""
    grid = worlds.maze(15, 15, 15, seed=1)
    goal = tuple(int(v) for v in np.argwhere(~grid)[0])
    # the last arrival comes near sweep 262 (sor), convergence near 325
    kw = dict(method=method, formulation="extended", tol=1e-300, patience=10**6, max_iters=320, throw=False)
    held = voxels.solve(grid, goal, check_every=8, **kw)
    plain = voxels.solve(grid, goal, check_every=1, **kw)
    reach = np.asarray(plain.reachable)
    u = np.asarray(plain.potential)
    assert int(held.iterations) == int(plain.iterations) and int(held.status) == int(plain.status)
    assert np.all(np.isfinite(u[reach])) and np.min(u[reach]) < np.log(1e-308)  # the premise
    n_held = int(held.held_iterations)  # stretches with held exponents ran, whole ones
    assert 0 < n_held <= int(held.iterations) and n_held % 8 == 0 and int(plain.held_iterations) == 0
    np.testing.assert_array_equal(np.asarray(held.potential), u)


def _return_corridor_3d(n=68):
    """A one-voxel corridor in one layer, winding from the goal at (0, 3, 3) down the layer in
    rows six apart and back up column 1 to (0, 2, 2): the goal and the corridor's far end lie
    diagonally in one 2 x 2 x 2 tile, their values more than 2 ** 1200 apart."""
    g = np.ones((1, n, n), bool)
    rows = list(range(3, n - 8, 6))
    for i, r in enumerate(rows):
        g[0, r, 3:n - 1] = False
        if i + 1 < len(rows):
            c = n - 2 if i % 2 == 0 else 3
            g[0, r:rows[i + 1] + 1, c] = False
    assert len(rows) % 2 == 0  # the last row runs right to left, to column 3
    g[0, rows[-1], 1:4] = False
    g[0, 2:rows[-1] + 1, 1] = False
    g[0, 2, 2] = False
    return g, (0, 3, 3)


# "8-blsor-inline" on a grid one layer deep: every cube holds padded walls, so its pass
# updates every voxel one by one, with each voxel's own held exponent after the handover
@pytest.mark.parametrize("method", ["sor", "8-blsor-inline"])
def test_the_per_voxel_hold_is_a_loop_of_its_own_handed_over_to(method, record_loops):
    """As in 2D: the first loop hands the solve over where the tiles stop fitting after the
    front, and the loop with each voxel's own held exponent goes on. N sweeps that way, past
    the handover, equal N extended sweeps with the test every sweep, bit for bit; the field
    is the direct solve's."""
    from hpf_jax.voxels import _solve

    grid, goal = _return_corridor_3d()
    calls = record_loops(_solve, "_compiled_sweeps")
    sol = voxels.solve(grid, goal, method=method, formulation="extended")
    (run, k, handed), (cells, k_end, again) = calls
    assert (run, cells) == ("run", "cells") and handed and not again and 0 < k < k_end == int(sol.iterations)
    direct = voxels.solve(grid, goal, method="direct", formulation="extended")
    reach = np.asarray(sol.reachable)
    u = np.asarray(sol.potential)
    assert np.min(u[reach]) < -1200 * np.log(2.0) and int(sol.stuck_cells) == 0
    np.testing.assert_allclose(u[reach], np.asarray(direct.potential)[reach], rtol=1e-12, atol=1e-12)
    n = k_end - 8  # past the handover
    assert k < n
    kw = dict(method=method, formulation="extended", tol=1e-300, patience=10**6, max_iters=n, throw=False)
    calls.clear()
    held = voxels.solve(grid, goal, check_every=8, **kw)
    assert [name for name, _, _ in calls] == ["run", "cells"] and int(held.held_iterations) > 0
    plain = voxels.solve(grid, goal, check_every=1, **kw)
    assert int(held.iterations) == int(plain.iterations) == n and int(plain.held_iterations) == 0
    np.testing.assert_array_equal(np.asarray(held.potential), np.asarray(plain.potential))


@pytest.mark.parametrize("width", [None, 2])
def test_batch_equals_each_grid_alone(width, monkeypatch):
    """A batch against each grid alone (a grid alone is a batch of one): bit for bit, the same
    sweeps and statuses. ``width=2``: the batch of 3 runs as groups of 2 and 1 grids (as a
    batch of larger grids does on the CPU, ``_batch.default_width``); None: one group."""
    if width is not None:
        monkeypatch.setattr(_batch, "default_width", lambda n_maps: width)
    pairs = grids(14, 3)
    occ = np.stack([g for g, _ in pairs])
    goals = np.array([x for _, x in pairs])
    batch = voxels.solve(occ, goals, method="8-blsor", formulation="extended", batch=True, tol=1e-15)
    assert batch.batched and len(batch) == 3 and np.shape(batch.potential) == (3,) + SHAPE
    for i, (grid, goal) in enumerate(pairs):
        alone = voxels.solve(grid, goal, method="8-blsor", formulation="extended", tol=1e-15)
        one = batch[i]
        assert int(one.iterations) == int(alone.iterations) and int(one.status) == int(alone.status)
        np.testing.assert_array_equal(np.asarray(one.potential), np.asarray(alone.potential))
        np.testing.assert_array_equal(np.asarray(one.goal), goal)


def test_direct_batch_is_its_grids_one_by_one():
    pairs = grids(16, 2)
    occ = np.stack([g for g, _ in pairs])
    goals = np.array([x for _, x in pairs])
    batch = voxels.solve(occ, goals, method="direct", formulation="extended", batch=True)
    for i, (grid, goal) in enumerate(pairs):
        alone = voxels.solve(grid, goal, method="direct", formulation="extended")
        np.testing.assert_array_equal(np.asarray(batch[i].potential), np.asarray(alone.potential))


def test_batch_statuses_are_per_grid():
    """throw=False keeps each grid's own status and sweep count: a sweep limit that one grid
    meets and the others not (a lone free voxel beside the goal is exact after one sweep,
    omega = 1 there, and converged after the second)."""
    easy = np.ones(SHAPE, bool)
    easy[1, 1, 1:3] = False
    (g1, x1), (g2, x2) = grids(15, 2)
    occ = np.stack([g1, easy, g2])
    goals = np.array([x1, (1, 1, 1), x2])
    kw = dict(method="8-blsor", formulation="extended", batch=True, max_iters=5)
    sol = voxels.solve(occ, goals, throw=False, **kw)
    assert [s.name for s in map(hpf.Status, np.asarray(sol.status))] == ["MAX_ITERS", "CONVERGED", "MAX_ITERS"]
    assert np.asarray(sol.iterations).tolist() == [5, 2, 5]
    with pytest.raises(hpf.SolveError, match=r"MAX_ITERS \(maps \[0, 2\] of 3\)"):
        voxels.solve(occ, goals, **kw)


def test_bad_input():
    grid = np.zeros(SHAPE, bool)
    with pytest.raises(ValueError, match="is a batch of voxel grids: pass batch=True"):
        voxels.solve(grid[None], (1, 1, 1))
    with pytest.raises(ValueError, match=r"batch=True takes a batch of voxel grids \(B, D, H, W\)"):
        voxels.solve(grid, (1, 1, 1), batch=True)
    with pytest.raises(ValueError, match=r"one goal \(z, row, col\) per grid, shape \(2, 3\)"):
        voxels.solve(np.stack([grid, grid]), [(1, 1, 1)], batch=True)
    walled = grid.copy()
    walled[1, 2, 3] = True
    with pytest.raises(ValueError, match=r"goal of grid 1 \(1, 2, 3\) lies on an occupied voxel"):
        voxels.solve(np.stack([grid, walled]), [(1, 2, 3), (1, 2, 3)], batch=True)
    with pytest.raises(ValueError, match="voxel grid 1 has no free voxel"):
        voxels.solve(np.stack([grid, np.ones(SHAPE, bool)]), [(1, 1, 1), (0, 0, 0)], batch=True)
    with pytest.raises(ValueError, match="omega='auto' in 3D is for method 'sor' in the 'paper' formulation"):
        voxels.solve(grid, (1, 1, 1), method="8-blsor", omega="auto", formulation="paper")
    with pytest.raises(ValueError, match="got 'sor' in 'extended'"):
        voxels.solve(grid, (1, 1, 1), method="sor", omega="auto")
    with pytest.raises(ValueError, match="omega must be a number in \\[0.01, 2\\) or 'auto', got 'fast'"):
        voxels.solve(grid, (1, 1, 1), method="sor", omega="fast")
    with pytest.raises(ValueError, match=r"omega must lie in \[0.01, 2\)"):
        voxels.solve(grid, (1, 1, 1), method="4-blsor", omega=2.0)
    with pytest.raises(ValueError, match="omega in 3D is one number for every grid, got \\[1.5\\]"):
        voxels.solve(grid, (1, 1, 1), method="sor", omega=[1.5])
    with pytest.raises(ValueError, match="check_every must be an integer >= 1, got 0"):
        voxels.solve(grid, (1, 1, 1), method="sor", check_every=0)
    # the loop's numbers are checked as in 2D (a patience of 0 used to stop at sweep 0)
    for bad, message in [(dict(patience=0), "patience must be an integer >= 1"),
                         (dict(max_iters=0), "max_iters must be an integer >= 1"),
                         (dict(tol=-1.0), "tol must be a positive finite number"),
                         (dict(patience=2**31), "patience must be at most")]:
        with pytest.raises(ValueError, match=message):
            voxels.solve(grid, (1, 1, 1), method="sor", **bad)
    with pytest.raises(ValueError, match="'direct' has no sweeps"):
        voxels.solve(grid, (1, 1, 1), method="direct", check_every=4)
    with pytest.raises(ValueError, match="unknown 3D method '16-blsor'"):
        voxels.solve(grid, (1, 1, 1), method="16-blsor")
    with pytest.raises(ValueError, match="the cube block takes 8"):
        _blocks.cube_block(1.0, 2.0)
