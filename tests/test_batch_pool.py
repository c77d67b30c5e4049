"""A batch runs as a pool of slots (``hpf_jax._batch``): with fewer slots than maps, each map
that stops hands its slot to the next, and every map's result is the one it gets alone."""

import jax
import numpy as np
import pytest

import hpf_jax as hpf
from hpf_jax import _batch, mapgen

FIELDS = ("potential", "iterations", "status", "best_change", "best_iteration", "stuck_cells", "held_iterations")


@pytest.fixture(scope="module")
def maps():
    # maps of different depths: goals near and far, so the maps stop at different sweeps
    grid = mapgen.structured_room(40, 48, seed=5)
    free = np.argwhere(~grid)
    goals = free[np.linspace(0, len(free) - 1, 5).astype(int)]
    return np.broadcast_to(grid, (5,) + grid.shape), goals


@pytest.mark.parametrize("width, max_iters", [(1, 200_000), (2, 200_000), (2, 37)])
def test_pool_equals_each_map_alone(maps, width, max_iters, monkeypatch):
    # max_iters=37: every map cut off at a limit that is no multiple of the test interval
    grids, goals = maps
    kw = dict(method="sor", formulation="extended", throw=False, max_iters=max_iters)
    alone = [hpf.solve(grids[i], tuple(goals[i]), **kw) for i in range(len(goals))]
    if max_iters == 37:
        assert all(int(s.iterations) == 37 and s.status == hpf.Status.MAX_ITERS for s in alone)
    else:
        assert len({int(s.iterations) for s in alone}) > 1, "the maps should stop at different sweeps"
    monkeypatch.setattr(_batch, "default_width", lambda n: width)
    seen = []
    batch = hpf.solve(grids, goals, progress=(lambda k, c: seen.append(k)) if width == 2 else None, **kw)
    for i, one in enumerate(alone):
        for f in FIELDS:
            assert np.array_equal(np.asarray(getattr(batch, f))[i], np.asarray(getattr(one, f))), (width, i, f)
    if width == 2:
        assert seen and max(seen) == max(int(s.iterations) for s in alone)
    assert np.asarray(batch.iterations).tolist() == [int(s.iterations) for s in alone]


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the pool's width rule is the CPU's")
def test_default_width_is_one_slot_on_the_cpu():
    assert _batch.default_width(100) == 1 and _batch.default_width(1) == 1
