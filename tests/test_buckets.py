"""Small maps are solved on a bucket grid (``core.bucket_shape``): the map grown with walls to
the next power-of-two solver grid, so that maps of nearby sizes share one compiled loop. The
padding must change nothing: the same field, sweeps and status bit for bit as on the map's
exact grid, and results of the map's own shape."""

import jax
import numpy as np
import pytest

import hpf_jax as hpf
from hpf_jax import _solve
from hpf_jax.solvers import core
from hpf_jax.voxels import _solve as voxel_solve
from hpf_jax.voxels import _sweeps


def random_map(rng, shape, density=0.2):
    grid = rng.random(shape) < density
    goal = tuple(n // 2 for n in shape)
    grid[goal] = False
    return grid, goal


def test_bucket_shape_2d():
    # solver grid = (n + 1) rounded up to a multiple of 4, then to a power of two up to 64
    assert core.bucket_shape((1, 2)) == (3, 3)           # grids 4, 4
    assert core.bucket_shape((13, 17)) == (15, 31)       # grids 16, 20 -> 16, 32
    assert core.bucket_shape((16, 62)) == (31, 63)       # grids 20, 64 -> 32, 64
    assert core.bucket_shape((63, 64)) == (63, 64)       # grids 64 (a bucket already), 68 (above)
    assert core.bucket_shape((330, 270)) == (330, 270)   # large maps keep their grid
    for n in range(1, 200):
        b = core.bucket_shape((n, n))[0]
        grid = core.pad_shape(b, b)[0]
        assert b >= n
        if core.pad_shape(n, n)[0] <= core.BUCKET_LIMIT:
            assert grid & (grid - 1) == 0, (n, b, grid)   # a power of two
        else:
            assert b == n


def test_bucket_shape_3d():
    def up(shape):
        return core.bucket_shape(shape, _sweeps.pad_shape, voxel_solve.BUCKET_LIMIT_3D)

    assert up((5, 7, 6)) == (7, 7, 7)        # grids 6, 8, 8 -> 8, 8, 8
    assert up((1, 30, 31)) == (1, 31, 31)    # grids 2, 32, 32
    assert up((2, 31, 40)) == (3, 31, 40)    # grids 4, 32, 42 (above the limit)


@pytest.mark.parametrize("shape, method, formulation", [
    ((13, 17), "sor", "paper"),
    ((11, 20), "4-blsor", "extended"),
    ((9, 9), "2-blsor", "log"),
    ((1, 29), "gs", "flipped"),
])
def test_bucket_grid_gives_the_exact_grids_results_bit_for_bit(monkeypatch, shape, method, formulation):
    grid, goal = random_map(np.random.default_rng(sum(shape)), shape)
    bucketed = hpf.solve(grid, goal, method=method, formulation=formulation, throw=False)
    assert core.bucket_shape(shape) != shape  # the premise: this map is padded
    monkeypatch.setattr(core, "BUCKET_LIMIT", 0)
    exact = hpf.solve(grid, goal, method=method, formulation=formulation, throw=False)
    assert bucketed.potential.shape == bucketed.occupied.shape == bucketed.reachable.shape == shape
    for name in ("potential", "occupied", "reachable", "iterations", "change", "best_change", "best_iteration",
                 "status", "stuck_cells", "omega", "held_iterations"):
        np.testing.assert_array_equal(np.asarray(getattr(bucketed, name)), np.asarray(getattr(exact, name)),
                                      err_msg=name)
    assert hpf.Status(int(bucketed.status)).ok
    np.testing.assert_array_equal(np.asarray(bucketed.occupied), grid)


def test_bucket_batch_crops_every_map(monkeypatch):
    rng = np.random.default_rng(5)
    maps = [random_map(rng, (10, 14)) for _ in range(3)]
    grids = np.stack([m for m, _ in maps])
    goals = np.array([g for _, g in maps])
    batch = hpf.solve(grids, goals, method="sor", formulation="flipped", throw=False)
    assert batch.potential.shape == (3, 10, 14)
    monkeypatch.setattr(core, "BUCKET_LIMIT", 0)
    exact = hpf.solve(grids, goals, method="sor", formulation="flipped", throw=False)
    np.testing.assert_array_equal(np.asarray(batch.potential), np.asarray(exact.potential))
    np.testing.assert_array_equal(np.asarray(batch.iterations), np.asarray(exact.iterations))


def test_maps_of_one_bucket_share_one_compiled_loop():
    # 13 x 17, 12 x 20 and 15 x 31 all have the solver grid 16 x 32
    rng = np.random.default_rng(1)
    settings = hpf.SolverSettings("sor", formulation="paper", check_every=4)
    config = (settings.method, settings.formulation, settings.history, settings.damp_walls, settings.check_every)
    run = _solve._compiled_one(*config)["run"]
    before = run._cache_size()
    sizes = []
    for shape in ((13, 17), (12, 20), (15, 31)):
        grid, goal = random_map(rng, shape)
        hpf.solve(grid, goal, settings=settings, throw=False)
        sizes.append(run._cache_size())
    # the first map compiles (unless an earlier test of this process did), the others reuse it
    assert sizes[0] <= before + 1 and sizes[1] == sizes[2] == sizes[0]


def test_bucket_grid_3d_gives_the_exact_grids_results_bit_for_bit(monkeypatch):
    grid, goal = random_map(np.random.default_rng(3), (5, 7, 6))
    bucketed = hpf.voxels.solve(grid, goal, method="sor", formulation="paper", throw=False)
    monkeypatch.setattr(voxel_solve, "BUCKET_LIMIT_3D", 0)
    exact = hpf.voxels.solve(grid, goal, method="sor", formulation="paper", throw=False)
    assert bucketed.potential.shape == bucketed.occupied.shape == bucketed.reachable.shape == (5, 7, 6)
    for name in ("potential", "occupied", "reachable", "iterations", "change", "status", "stuck_cells"):
        np.testing.assert_array_equal(np.asarray(getattr(bucketed, name)), np.asarray(getattr(exact, name)),
                                      err_msg=name)
    assert hpf.Status(int(bucketed.status)).ok


def test_a_device_array_is_padded_on_its_device():
    grid, goal = random_map(np.random.default_rng(4), (10, 14))
    on_device = jax.device_put(np.stack([grid, grid]))
    padded = core.on_bucket(on_device, core.bucket_shape((10, 14)))
    assert isinstance(padded, jax.Array) and padded.shape == (2, 15, 15)
    assert np.asarray(padded)[:, 10:, :].all() and np.asarray(padded)[:, :, 14:].all()
    np.testing.assert_array_equal(np.asarray(padded)[:, :10, :14], np.stack([grid, grid]))
