"""The direct method (sparse LU, ``hpf_jax.solvers.direct``): against scipy's spsolve where the
linear field is representable, against the iterative complete forms where it is not, batches
against maps alone, fields far deeper than float64's range, and its bad input."""

import jax
import numpy as np
import pytest

import hpf_jax as hpf
import reference as ref
from hpf_jax import _solve, mapgen
from hpf_jax.solvers import direct


def random_maps(n, shape, seed, free_edges):
    rng = np.random.default_rng(seed)
    maps = [ref.random_map(rng, *shape, free_edges=free_edges) for _ in range(n)]
    return np.stack([m for m, _ in maps]), np.array([g for _, g in maps])


def log_units(u, v):
    """|u - v| relative to max(1, |u|): the log form's own measure of a change."""
    return np.max(np.abs(u - v) / np.maximum(1.0, np.abs(u)))


@pytest.mark.parametrize("free_edges", [False, True])
def test_linear_forms_equal_spsolve(free_edges):
    occ, goals = random_maps(8, (13, 17), seed=21, free_edges=free_edges)
    paper = hpf.solve(occ, goals, method="direct", formulation="paper")
    flipped = hpf.solve(occ, goals, method="direct", formulation="flipped")
    assert np.all(np.asarray(paper.iterations) == 1) and np.all(paper.ok) and np.all(flipped.ok)
    for i, (o, g) in enumerate(zip(occ, goals)):
        np.testing.assert_allclose(np.asarray(paper.potential[i]), ref.direct(o, tuple(g)), rtol=0, atol=1e-13)
        exact = ref.direct(o, tuple(g), wall=0.0, goal_value=1.0)
        np.testing.assert_allclose(np.asarray(flipped.potential[i]), exact, rtol=0, atol=1e-13)


@pytest.mark.parametrize("formulation", ["extended", "log"])
def test_complete_forms_equal_spsolve_where_representable(formulation):
    occ, goals = random_maps(8, (14, 16), seed=22, free_edges=True)
    sol = hpf.solve(occ, goals, method="direct", formulation=formulation)
    assert np.all(np.asarray(sol.status) == hpf.Status.CONVERGED)
    for i, (o, g) in enumerate(zip(occ, goals)):
        exact = ref.direct(o, tuple(g), wall=0.0, goal_value=1.0)
        reach = np.asarray(sol.reachable[i])
        psi = np.exp(np.asarray(sol.potential[i]))
        assert np.max(np.abs(psi[reach] - exact[reach]) / exact[reach]) < 1e-12
        assert np.all(np.asarray(sol.potential[i])[~reach] == -np.inf)  # walls and pockets
    assert np.all(np.asarray(sol.stuck_cells) == 0)


@pytest.mark.parametrize("corridor", [1, 2])
def test_complete_field_equals_the_iterative_one_on_mazes(corridor):
    """Mazes whose field falls below float64's range: the same log(psi) as the extended form's
    SOR sweeps, to 1e-10 in log units, and no stuck cell."""
    grid = mapgen.perfect_maze(64, 64, corridor=corridor, seed=4)
    goal = tuple(int(v) for v in np.argwhere(~grid)[0])
    d = hpf.solve(grid, goal, method="direct", formulation="extended")
    it = hpf.solve(grid, goal, method="sor", formulation="extended")
    reach = np.asarray(d.reachable)
    u, v = np.asarray(d.potential)[reach], np.asarray(it.potential)[reach]
    assert np.min(u) < (np.log(1e-308) if corridor == 1 else np.log(1e-100))
    assert log_units(u, v) < 1e-10
    assert int(d.stuck_cells) == 0 and d.status == hpf.Status.CONVERGED


def test_room_field_equals_the_iterative_one():
    room = mapgen.structured_room(40, 48, seed=2)
    goal = tuple(int(v) for v in np.argwhere(~room)[60])
    d = hpf.solve(room, goal, method="direct", formulation="log")
    it = hpf.solve(room, goal, method="4-blsor", formulation="log")
    reach = np.asarray(d.reachable)
    assert log_units(np.asarray(d.potential)[reach], np.asarray(it.potential)[reach]) < 1e-10


def test_field_far_below_float64_range():
    """A 600-cell serpentine one-cell corridor: log(psi) near -800 at its end, so the flipped
    field underflows; the direct field is complete, in a few factorizations."""
    g = np.ones((41, 32), bool)
    for r in range(1, 40, 2):
        g[r, 1:31] = False
        if r + 2 < 40:
            g[r + 1, 30 if (r // 2) % 2 == 0 else 1] = False
    sol = hpf.solve(g, (1, 1), method="direct", formulation="extended")
    reach = np.asarray(sol.reachable)
    u = np.asarray(sol.potential)
    assert reach.sum() > 600 and np.min(u[reach]) < -750
    assert sol.status == hpf.Status.CONVERGED and int(sol.iterations) <= 6
    assert int(sol.stuck_cells) == 0
    sol, path = hpf.plan(g, start=tuple(np.argwhere(reach)[np.argmin(u[reach])]), goal=(1, 1),
                         method="direct")
    assert path.reached


def test_deep_maze_needs_few_factorizations():
    """A 128x128 maze of one-cell corridors (log psi below -2,000): the extrapolated guess
    keeps the factorizations few."""
    grid = mapgen.perfect_maze(128, 128, corridor=1, seed=1)
    goal = tuple(int(v) for v in np.argwhere(~grid)[0])
    sol = hpf.solve(grid, goal, method="direct", formulation="extended")
    reach = np.asarray(sol.reachable)
    assert np.min(np.asarray(sol.potential)[reach]) < -2000
    assert sol.status == hpf.Status.CONVERGED and int(sol.iterations) <= 6
    assert int(sol.stuck_cells) == 0


@pytest.mark.parametrize("shape", [(13, 17), (6, 7, 5)])
def test_pattern_sizes_depend_on_the_shape_alone(shape):
    """Every mask of unknowns, from one free cell to all cells, gives a system of the sizes of
    ``padded_size``: the free cells' own rows and entries, then dummy unknowns, with no
    entry repeated and none between a dummy and a free cell."""
    rng = np.random.default_rng(5)
    masks = [np.zeros(shape, bool), np.ones(shape, bool)] + [rng.random(shape) < p for p in (0.05, 0.5, 0.95)]
    masks[0].flat[7] = True
    n_cap, nnz_cap = direct.padded_size(shape)
    for unknown in masks:
        system = direct.system_for(unknown)
        rows, cols, cells = (np.asarray(x) for x in (system.rows, system.cols, system.cells))
        assert rows.shape == (nnz_cap,) and cells.shape == (n_cap,)
        n, nnz = direct.pattern_size(system, shape)
        assert n == unknown.sum() and np.array_equal(cells[:n], np.flatnonzero(unknown))
        assert len(set(zip(rows.tolist(), cols.tolist()))) == nnz_cap
        assert not np.any((rows < n) != (cols < n)), "a dummy is coupled to a free cell"
        assert np.all(cells[n:] == unknown.size)


def test_a_new_map_of_a_shape_compiles_nothing_new():
    """The direct solve of a shape is compiled once: a second map with other free cells (and
    so another pattern) runs the same program."""
    first, second = (mapgen.structured_room(40, 48, seed=s) for s in (3, 4))
    assert first.sum() != second.sum()
    goals = [tuple(np.argwhere(~m)[0]) for m in (first, second)]
    hpf.solve(first, goals[0], method="direct", formulation="extended")
    compiled = _solve._compiled_direct("extended", "klu")
    size = compiled._cache_size()
    sol = hpf.solve(second, goals[1], method="direct", formulation="extended")
    assert compiled._cache_size() == size
    exact = ref.direct(second, goals[1], wall=0.0, goal_value=1.0)
    reach = np.asarray(sol.reachable)
    assert log_units(np.log(exact[reach]), np.asarray(sol.potential)[reach]) < 1e-12


def test_batch_equals_maps_alone():
    occ, goals = random_maps(4, (13, 17), seed=23, free_edges=False)
    batch = hpf.solve(occ, goals, method="direct", formulation="extended")
    for i in range(4):
        one = hpf.solve(occ[i], tuple(goals[i]), method="direct", formulation="extended")
        reach = np.asarray(one.reachable)
        # one pattern for the batch (its maps' free cells together) orders the LU differently
        # from a map's own pattern: equal to rounding
        assert log_units(np.asarray(one.potential)[reach], np.asarray(batch.potential[i])[reach]) < 1e-13
        assert int(one.iterations) == int(batch.iterations[i])
        assert int(one.status) == int(batch.status[i])
    # many goals on one map share one pattern: bit for bit
    room = mapgen.structured_room(40, 48, seed=2)
    free = np.argwhere(~room)
    goals = free[[10, 200, 400]]
    many = hpf.solve(np.stack([room] * 3), goals, method="direct", formulation="extended")
    for i, g in enumerate(goals):
        one = hpf.solve(room, tuple(g), method="direct", formulation="extended")
        np.testing.assert_array_equal(np.asarray(one.potential), np.asarray(many.potential[i]))


def test_max_iters_limits_factorizations():
    grid = mapgen.perfect_maze(64, 64, corridor=1, seed=2)
    goal = tuple(int(v) for v in np.argwhere(~grid)[0])
    sol = hpf.solve(grid, goal, method="direct", formulation="extended", max_iters=1, throw=False)
    assert sol.status == hpf.Status.MAX_ITERS and int(sol.iterations) == 1
    # the cells the single solve could not reach are marked, never passed on as values
    assert np.isnan(np.asarray(sol.potential)).any()
    with pytest.raises(hpf.SolveError, match="MAX_ITERS"):
        hpf.solve(grid, goal, method="direct", formulation="extended", max_iters=1)
    # the limit is traced: the whole solve runs the program the limited one compiled
    compiled = _solve._compiled_direct("extended", "klu")
    size = compiled._cache_size()
    full = hpf.solve(grid, goal, method="direct", formulation="extended")
    assert compiled._cache_size() == size
    assert full.status == hpf.Status.CONVERGED and int(full.iterations) > 1


def test_bad_input():
    grid = np.zeros((8, 9), bool)
    with pytest.raises(ValueError, match="takes no omega"):
        hpf.solve(grid, (2, 2), method="direct", omega=1.5)
    with pytest.raises(ValueError, match="devices"):
        hpf.solve(np.stack([grid] * 2), (2, 2), method="direct", devices="all")
    with pytest.raises(ValueError, match="unknown method 'lu'.*'direct'"):
        hpf.solve(grid, (2, 2), method="lu")
    with pytest.raises(ValueError, match="no free cell"):
        hpf.solve(np.ones((8, 9), bool), (2, 2), method="direct")
    walled = grid.copy()
    walled[2, 2] = True
    with pytest.raises(ValueError, match=r"goal \(2, 2\) lies on an occupied cell"):
        hpf.solve(walled, (2, 2), method="direct")


def test_system_is_cached_per_pattern():
    free = ~mapgen.structured_room(40, 48, seed=2)
    a = direct.system_for(free)
    assert direct.system_for(free.copy()) is a
    other = free.copy()
    other[free.nonzero()[0][0], free.nonzero()[1][0]] = False
    assert direct.system_for(other) is not a


def log_residual(u, occupied, goal):
    """max over reachable free cells (goal excluded) of |log(sum_j psi_j / (4 psi_i))|, psi =
    exp(u): how far log(psi) is from satisfying the 5-point Laplace equation, in log units."""
    h, w = u.shape
    big = np.full((h + 2, w + 2), -np.inf)
    big[1:-1, 1:-1] = np.where(occupied, -np.inf, u)
    centre = big[1:-1, 1:-1]
    nbs = [big[:-2, 1:-1], big[2:, 1:-1], big[1:-1, :-2], big[1:-1, 2:]]
    cells = np.isfinite(centre) & ~occupied
    cells[goal] = False
    with np.errstate(all="ignore"):
        r = np.log(sum(np.exp(n - centre) for n in nbs) / 4.0)
    return float(np.max(np.abs(r[cells])))


def test_bucket_shapes():
    """A power of two up to ``BUCKET_MIN``, then the next of eight sizes per octave: never
    smaller than the map, never more than twice (up to 32) or 12.5 % (above) larger, and the
    sizes of a bucket share it."""
    assert direct.lu_shape((1, 3, 13, 17, 32)) == (1, 4, 16, 32, 32)
    assert direct.lu_shape((33, 100, 270, 330, 512, 513)) == (36, 104, 288, 352, 512, 576)
    for n in range(1, 5000):
        (b,) = direct.lu_shape((n,))
        assert b >= n and (b <= 2 * n if n <= direct.BUCKET_MIN else b <= 1.125 * n)
        assert direct.lu_shape((b,)) == (b,)
    padded = direct.on_lu_grid(np.zeros((2, 13, 40), bool), 2)
    assert padded.shape == (2, 16, 40) and not padded[:, :13].any() and padded[:, 13:].all()
    # a voxel grid of a few floors stays a few floors deep
    assert direct.lu_shape((4, 300, 300)) == (4, 320, 320)


def test_superlu_values_do_not_depend_on_the_bucket():
    """The SuperLU backend (KLU's fallback) factorizes the cells' unknowns without the
    dummies, so a map padded to another shape gives the same values bit for bit (with the
    dummies in, its ordering saw their number and the paper form's values, and so its stuck
    cells, changed at rounding level)."""
    compiled = _solve._compiled_direct("paper", "superlu")
    rng = np.random.default_rng(7)
    for _ in range(3):
        grid = rng.random((36, 37)) < 0.25
        free = np.argwhere(~grid)
        goal = jax.numpy.asarray(free[rng.integers(len(free))])
        own = compiled(jax.numpy.asarray(grid), goal, direct.system_for(~grid))
        wide = direct.on_lu_grid(grid, 2)
        padded = compiled(jax.numpy.asarray(wide), goal, direct.system_for(~wide))
        np.testing.assert_array_equal(np.asarray(padded["potential"])[:36, :37], np.asarray(own["potential"]))
        assert int(padded["stuck_cells"]) == int(own["stuck_cells"])


@pytest.mark.parametrize("formulation", ["paper", "extended"])
def test_the_bucket_changes_no_value(formulation):
    """A map solved on its bucket's grid (``hpf.solve``) equals the solve of the map's own
    grid (``direct.solve_one`` on it), bit for bit: random maps with free cells on their
    edges, and one whose field is far below float64's range (several rounds)."""
    import hpf_jax._solve as solve_module

    rng = np.random.default_rng(21)
    maps = [ref.random_map(rng, 13, 17, free_edges=True) for _ in range(4)]
    maze = mapgen.perfect_maze(61, 67, corridor=1, wall=1, seed=1)
    maps.append((maze, tuple(int(v) for v in np.argwhere(~maze)[0])))
    for grid, goal in maps:
        own = solve_module._compiled_direct(formulation, "klu")(
            jax.numpy.asarray(grid), jax.numpy.asarray(goal), direct.system_for(~grid))
        sol = hpf.solve(grid, goal, method="direct", formulation=formulation, throw=False)
        np.testing.assert_array_equal(np.asarray(sol.potential), np.asarray(own["potential"]))
        np.testing.assert_array_equal(np.asarray(sol.reachable), np.asarray(own["reachable"]))
        assert int(sol.iterations) == int(own["iterations"]) and int(sol.status) == int(own["status"])
    assert int(sol.iterations) > 1 or formulation == "paper"  # the maze: rounds beyond the first


def test_the_bucket_changes_no_value_in_a_batch_or_in_3d():
    """As above for a batch (one pattern: the cells free in any of its maps) and for a voxel
    grid (each axis to its bucket): bit for bit the solve of the unpadded grids."""
    import hpf_jax._solve as solve_module
    from hpf_jax import voxels

    solve_one = solve_module._compiled_direct("extended", "klu")
    occ, goals = random_maps(3, (13, 17), seed=25, free_edges=True)
    batch = hpf.solve(occ, goals, method="direct", formulation="extended", throw=False)
    system = direct.system_for(~np.all(occ, axis=0))
    for i in range(3):
        own = solve_one(jax.numpy.asarray(occ[i]), jax.numpy.asarray(goals[i]), system)
        np.testing.assert_array_equal(np.asarray(batch.potential[i]), np.asarray(own["potential"]))
        assert int(batch.iterations[i]) == int(own["iterations"]) and int(batch.status[i]) == int(own["status"])
    rng = np.random.default_rng(26)
    grid = rng.random((5, 7, 6)) < 0.3
    grid[0, 0, 0] = False
    assert direct.lu_shape(grid.shape) == (8, 8, 8)
    sol = voxels.solve(grid, (0, 0, 0), method="direct", formulation="extended", throw=False)
    own = solve_one(jax.numpy.asarray(grid), jax.numpy.asarray((0, 0, 0)), direct.system_for(~grid))
    np.testing.assert_array_equal(np.asarray(sol.potential), np.asarray(own["potential"]))
    np.testing.assert_array_equal(np.asarray(sol.reachable), np.asarray(own["reachable"]))
    assert int(sol.iterations) == int(own["iterations"])


def test_maps_of_one_bucket_compile_once():
    """Maps of other shapes in one bucket run the program compiled for the first."""
    grids = [mapgen.structured_room(h, w, seed=1) for h, w in ((40, 48), (37, 45), (39, 46))]
    assert {direct.lu_shape(g.shape) for g in grids} == {(40, 48)}
    compiled = _solve._compiled_direct("extended", "klu")
    size = None
    for grid in grids:
        goal = tuple(int(v) for v in np.argwhere(~grid)[0])
        sol = hpf.solve(grid, goal, method="direct", formulation="extended")
        assert sol.potential.shape == grid.shape and sol.occupied.shape == grid.shape
        size = compiled._cache_size() if size is None else size
        assert compiled._cache_size() == size
        exact = ref.direct(grid, goal, wall=0.0, goal_value=1.0)
        reach = np.asarray(sol.reachable)
        assert log_units(np.log(exact[reach]), np.asarray(sol.potential)[reach]) < 1e-12


def test_klu_pivoting_off_the_diagonal_is_caught_and_solved_again(monkeypatch):
    """A 512x512 building of open rooms joined by doors, goal in a corner: KLU's threshold
    pivoting takes an off-diagonal pivot in an early round (the rescaled matrix is still far
    from its final scaling), that solve is garbage and a later factor is called singular.
    Checked by its backward error, the round is solved again: converged, complete, and
    log(psi) satisfies the Laplace equation to rounding at every reachable cell."""
    import hpf_jax._solve as solve_module

    grid = np.asarray(mapgen.structured_room(512, 512, seed=0))
    goal = (2, 2)
    args = (jax.numpy.asarray(grid), jax.numpy.asarray(goal), direct.system_for(~grid))
    monkeypatch.setattr(direct, "BACKWARD_LIMIT", np.inf)  # no check: no rescue
    solve_module._compiled_direct.cache_clear()
    try:
        out = solve_module._compiled_direct("extended", "klu")(*args)
        unchecked = int(out["status"]) == hpf.Status.CONVERGED and log_residual(
            np.asarray(out["potential"]), grid, goal) < 1e-11
    except jax.errors.JaxRuntimeError as e:
        assert "klu" in str(e).lower()
        unchecked = False
    monkeypatch.undo()
    solve_module._compiled_direct.cache_clear()
    assert not unchecked

    d = hpf.solve(grid, goal, method="direct", formulation="extended")
    assert d.status == hpf.Status.CONVERGED and int(d.stuck_cells) == 0
    assert np.min(np.asarray(d.potential)[np.asarray(d.reachable)]) < -1000  # beyond float64
    assert log_residual(np.asarray(d.potential), grid, goal) < 1e-11


def test_rescued_building_field_equals_the_iterative_one():
    """A smaller building whose early KLU round is also spoiled: the same field as the
    extended form's SOR sweeps, to 1e-10 in log units."""
    grid = mapgen.structured_room(192, 192, seed=0)
    d = hpf.solve(grid, (2, 2), method="direct", formulation="extended")
    it = hpf.solve(grid, (2, 2), method="sor", formulation="extended")
    reach = np.asarray(d.reachable)
    assert d.status == hpf.Status.CONVERGED and int(d.stuck_cells) == 0
    assert log_units(np.asarray(d.potential)[reach], np.asarray(it.potential)[reach]) < 1e-10


@pytest.mark.parametrize("formulation", ["paper", "extended"])
def test_diagonal_pivot_lu_equals_klu(formulation):
    """The SuperLU backend (diagonal pivots in every round) gives KLU's fields."""
    import hpf_jax._solve as solve_module

    grids, goals = random_maps(3, (24, 28), seed=11, free_edges=True)
    for grid, goal in zip(grids, goals):
        args = (jax.numpy.asarray(grid), jax.numpy.asarray(goal), direct.system_for(~grid))
        a = solve_module._compiled_direct(formulation, "klu")(*args)
        b = solve_module._compiled_direct(formulation, "superlu")(*args)
        reach = np.asarray(a["reachable"])
        u, v = np.asarray(a["potential"])[reach], np.asarray(b["potential"])[reach]
        assert np.max(np.abs(u - v) / np.maximum(1.0, np.abs(u))) < 1e-12
        assert int(b["status"]) == hpf.Status.CONVERGED


def test_a_map_klu_calls_singular_is_solved_with_diagonal_pivots(monkeypatch):
    """KLU may also call the factor of an off-diagonal pivot singular, an error raised out of
    the compiled loop: that map is solved again with SuperLU in every round, same field."""
    import hpf_jax._solve as solve_module

    grid = mapgen.structured_room(40, 48, seed=2)
    goal = tuple(int(v) for v in np.argwhere(~grid)[60])
    want = hpf.solve(grid, goal, method="direct", formulation="extended")
    compiled = solve_module._compiled_direct

    def klu_fails(form_name, lu):
        if lu == "klu":
            def fail(*args):
                raise jax.errors.JaxRuntimeError("INTERNAL: klu_factor/z_factor failed (singular matrix?)")
            return fail
        return compiled(form_name, lu)

    monkeypatch.setattr(solve_module, "_compiled_direct", klu_fails)
    got = hpf.solve(grid, goal, method="direct", formulation="extended")
    reach = np.asarray(want.reachable)
    assert got.status == hpf.Status.CONVERGED and got.method == "direct"
    assert log_units(np.asarray(got.potential)[reach], np.asarray(want.potential)[reach]) < 1e-12


def test_backward_error_tells_a_sound_solve_from_garbage():
    """The check of a KLU round: rounding-level on a sound solve of the linear system, far
    above the limit once the solution is perturbed by 1e-3 relative."""
    rng = np.random.default_rng(3)
    grid, goal = ref.random_map(rng, 20, 24, free_edges=True)
    system = direct.system_for(~grid)
    goal_mask = np.zeros(grid.shape, bool)
    goal_mask[tuple(goal)] = True
    cells = jax.numpy.asarray(~grid & ~goal_mask)
    # u = 0: the plain flipped system
    planes, rhs = direct._rescaled_system(jax.numpy.zeros(grid.shape), cells, jax.numpy.asarray(goal_mask))
    phi = direct._lu_solve(planes, rhs, system)
    assert float(direct._backward_error(planes, rhs, phi, cells)) < 1e-14
    bad = phi * (1.0 + 1e-3 * rng.standard_normal(grid.shape))
    assert float(direct._backward_error(planes, rhs, bad, cells)) > direct.BACKWARD_LIMIT


def test_a_failed_factorization_falls_back_to_the_sweeps(monkeypatch):
    """A factorization that fails with both LU backends (never seen on a valid map): the solve
    warns and computes the same complete field with SOR."""
    import hpf_jax._solve as solve_module

    def fail(*args, **kwargs):
        raise jax.errors.JaxRuntimeError("INVALID_ARGUMENT: klu_factor/z_factor failed (singular matrix?)")

    monkeypatch.setattr(solve_module, "_solve_direct", fail)
    grid = mapgen.structured_room(40, 48, seed=2)
    goal = tuple(int(v) for v in np.argwhere(~grid)[60])
    with pytest.warns(RuntimeWarning, match="could not factorize"):
        sol = hpf.solve(grid, goal, method="direct", formulation="extended")
    assert sol.method == "sor" and sol.formulation == "extended" and sol.ok
    assert int(sol.stuck_cells) == 0
    monkeypatch.undo()
    direct_sol = hpf.solve(grid, goal, method="direct", formulation="extended")
    assert direct_sol.method == "direct"
    reach = np.asarray(sol.reachable)
    np.testing.assert_allclose(np.asarray(sol.potential)[reach], np.asarray(direct_sol.potential)[reach],
                               rtol=0, atol=1e-9)
