"""3D voxel grids (``hpf_jax.voxels``): every 3D method against a direct sparse solve of the
7-point system (scipy) on small random grids, complete fields below float64's range, paths
with 6 and 26 neighbours, the generated worlds, and bad input."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

import hpf_jax as hpf
from hpf_jax import voxels
from hpf_jax.paths import PathStatus


def random_grid(rng, shape, density=0.25):
    """A random voxel grid (free faces included) and a free goal."""
    g = rng.random(shape) < density
    free = np.argwhere(~g)
    goal = tuple(int(v) for v in free[rng.integers(len(free))])
    return g, goal


def reference(grid, goal, wall, goal_value):
    """The 7-point Dirichlet problem by scipy's spsolve: free voxels unknown, occupied ones and
    the space outside the grid at ``wall``, the goal at ``goal_value``."""
    grid = np.asarray(grid, bool)
    fixed = grid.copy()
    fixed[goal] = True
    value = np.where(grid, wall, 0.0)
    value[goal] = goal_value
    idx = -np.ones(grid.shape, int)
    cells = np.argwhere(~fixed)
    idx[tuple(cells.T)] = np.arange(len(cells))
    rows, cols, vals = [], [], []
    b = np.zeros(len(cells))
    for i, c in enumerate(cells):
        rows.append(i), cols.append(i), vals.append(6.0)
        for axis in range(3):
            for step in (-1, 1):
                n = c.copy()
                n[axis] += step
                if not (0 <= n[axis] < grid.shape[axis]):
                    b[i] += wall
                elif idx[tuple(n)] >= 0:
                    rows.append(i), cols.append(idx[tuple(n)]), vals.append(-1.0)
                else:
                    b[i] += value[tuple(n)]
    a = sp.csr_matrix((vals, (rows, cols)), shape=(len(cells),) * 2)
    out = value.copy()
    out[tuple(cells.T)] = spsolve(a.tocsc(), b)
    return out


def assert_complete_field(potential, psi):
    """A complete form's log(psi) against the reference ``psi``, everywhere: equal to its log
    where psi is representable (> 1e-300); -inf, log 0, exactly where psi is 0, at walls and
    unreachable pockets (``Solution.potential``); finite at the reachable voxels between, where
    the reference's absolute precision leaves log psi undetermined."""
    u = np.asarray(potential)
    zero, representable = psi == 0, psi > 1e-300
    np.testing.assert_allclose(u[representable], np.log(psi[representable]), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(u[zero], -np.inf)
    assert np.all(np.isfinite(u[~zero & ~representable]))


@pytest.mark.parametrize("method", ["direct", "sor", "gs"])
@pytest.mark.parametrize("formulation", ["paper", "flipped"])
def test_linear_forms_equal_spsolve(method, formulation):
    rng = np.random.default_rng(7)
    for _ in range(3):
        grid, goal = random_grid(rng, (5, 7, 6))
        form = hpf.get_formulation(formulation)
        want = reference(grid, goal, form.wall, form.goal)
        sol = voxels.solve(grid, goal, method=method, formulation=formulation, tol=1e-15)
        # the whole field: walls and unreachable pockets hold the wall value, as in the reference
        np.testing.assert_allclose(np.asarray(sol.potential), want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("formulation", ["extended", "log"])
def test_complete_forms_equal_spsolve_where_representable(formulation):
    rng = np.random.default_rng(8)
    for _ in range(3):
        grid, goal = random_grid(rng, (6, 6, 8))
        psi = reference(grid, goal, 0.0, 1.0)
        sol = voxels.solve(grid, goal, method="direct", formulation=formulation)
        assert_complete_field(sol.potential, psi)


def test_deep_field_is_complete():
    """A 3D maze of one-voxel corridors: psi falls far below float64's range, and the direct
    method's log(psi) still has no stuck voxel; paths from far voxels reach the goal."""
    grid = voxels.worlds.maze(9, 21, 21, seed=2)
    goal = (1, 1, 1)
    sol = voxels.solve(grid, goal, method="direct", formulation="extended")
    reach = np.asarray(sol.reachable)
    assert sol.status == hpf.Status.CONVERGED and int(sol.stuck_cells) == 0
    assert np.min(np.asarray(sol.potential)[reach]) < np.log(1e-308)
    far = np.argwhere(reach)[-5:]
    paths = voxels.trace(sol, starts=far, connectivity=6)
    assert all(s is PathStatus.REACHED for s in paths.statuses)


@pytest.mark.parametrize("connectivity", [6, 26])
def test_paths_are_valid(connectivity):
    """Unit steps (one voxel per axis at most), never on or past an occupied voxel, strictly
    better at each step, ending at the goal."""
    grid = voxels.worlds.building(13, 40, 40, seed=3)
    free = np.argwhere(~grid)
    goal = tuple(int(v) for v in free[0])
    sol = voxels.solve(grid, goal)
    assert int(sol.stuck_cells) == 0
    starts = free[np.random.default_rng(0).choice(len(free), 12, replace=False)]
    paths = voxels.trace(sol, starts=starts, connectivity=connectivity)
    u = np.asarray(sol.potential)
    for cells, status in zip(paths.all_cells, paths.statuses):
        assert status is PathStatus.REACHED and tuple(cells[-1]) == goal
        assert not grid[tuple(cells.T)].any()
        steps = np.diff(cells, axis=0)
        assert np.all(np.abs(steps).max(axis=1) == 1)
        if connectivity == 6:
            assert np.all(np.abs(steps).sum(axis=1) == 1)
        assert np.all(np.diff(u[tuple(cells.T)]) > 0)  # log(psi) rises to the goal
        for a, d in zip(cells[:-1], steps):  # every voxel a step brushes is free
            for sub in np.argwhere(np.ones((2, 2, 2), bool)):
                assert not grid[tuple(a + sub * d)]


def test_worlds_are_connected_and_complete():
    for grid in (voxels.worlds.forest(10, 32, 32, seed=0), voxels.worlds.building(19, 48, 48, seed=1),
                 voxels.worlds.maze(7, 15, 15, seed=0)):
        free = np.argwhere(~grid)
        sol = voxels.solve(grid, tuple(int(v) for v in free[len(free) // 2]))
        assert int(np.sum(np.asarray(sol.reachable))) == len(free)
        assert int(sol.stuck_cells) == 0


def test_bad_input():
    grid = np.zeros((4, 5, 6), bool)
    with pytest.raises(ValueError, match="2D goal"):
        voxels.solve(grid, (1, 1))
    with pytest.raises(ValueError, match="must be 3-D"):
        voxels.solve(np.zeros((5, 6), bool), (1, 1, 1))
    with pytest.raises(ValueError, match=r"goal \(4, 0, 0\) lies outside the 4x5x6 voxel grid"):
        voxels.solve(grid, (4, 0, 0))
    walled = grid.copy()
    walled[1, 2, 3] = True
    with pytest.raises(ValueError, match=r"goal \(1, 2, 3\) lies on an occupied voxel"):
        voxels.solve(walled, (1, 2, 3))
    with pytest.raises(ValueError, match="unknown 3D method"):
        voxels.solve(grid, (1, 1, 1), method="16-blsor")
    with pytest.raises(ValueError, match="no free voxel"):
        voxels.solve(np.ones((2, 2, 2), bool), (0, 0, 0))
    sol = voxels.solve(grid, (1, 1, 1))
    # an integer-valued float goal is the same voxel, as in 2D; a fractional one is refused
    assert np.asarray(voxels.solve(grid, (1.0, 1.0, 1.0)).goal).tolist() == [1, 1, 1]
    with pytest.raises(ValueError, match="three integers"):
        voxels.solve(grid, (1.5, 1.0, 1.0))
    with pytest.raises(ValueError, match="connectivity in 3D"):
        voxels.trace(sol, (2, 2, 2), connectivity=8)
    with pytest.raises(ValueError, match=r"start \(1, 2, 3\) lies on an occupied voxel"):
        voxels.trace(voxels.solve(walled, (0, 0, 0)), (1, 2, 3))
    with pytest.raises(TypeError, match="one voxel grid"):
        voxels.trace(hpf.solve(np.zeros((6, 6), bool), (1, 1)), (1, 1, 1))


def test_binvox_by_the_format_and_round_trip(tmp_path):
    """A file written byte by byte from the format (dims 2 3 4, y fastest, then z, then x;
    one occupied voxel x=1, y=2, z=3) reads as grid[y, z, x]; a generated world survives a
    write and a read; malformed files are refused naming what is wrong."""
    nx, ny, nz = 2, 3, 4
    hit = 1 * nz * ny + 3 * ny + 2  # x * NZ * NY + z * NY + y
    total = nx * ny * nz
    runs = bytes([0, hit, 1, 1, 0, total - hit - 1])
    f = tmp_path / "one.binvox"
    f.write_bytes(b"#binvox 1\ndim 2 3 4\ntranslate 0.5 0 -1\nscale 2.5\ndata\n" + runs)
    grid, meta = voxels.load_binvox(f)
    assert grid.shape == (ny, nz, nx) and grid.sum() == 1 and grid[2, 3, 1]
    assert meta == dict(dims=(2, 3, 4), translate=(0.5, 0.0, -1.0), scale=2.5)

    world = voxels.worlds.building(13, 30, 34, seed=2)
    voxels.save_binvox(tmp_path / "w.binvox", world, scale=3.0)
    back, meta = voxels.load_binvox(tmp_path / "w.binvox")
    assert np.array_equal(back, world) and meta["dims"] == (34, 13, 30)

    for data, words in [(b"#vox\n", "not a binvox file"),
                        (b"#binvox 1\ndim 2 3 4\ndata\n" + bytes([0, 5]), "holds 5 voxels"),
                        (b"#binvox 1\ndim 2 3 4\ndata\n" + bytes([2, 24]), "not 0 or 1"),
                        (b"#binvox 1\ndim 2 x 4\ndata\n", "bad header")]:
        (tmp_path / "bad.binvox").write_bytes(data)
        with pytest.raises(ValueError, match=words) as e:
            voxels.load_binvox(tmp_path / "bad.binvox")
        assert "bad.binvox" in str(e.value)
