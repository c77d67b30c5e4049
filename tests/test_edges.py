"""Cells on the map's own edge are ordinary cells: the solver frames the map with walls itself,
and every result (field, reachability, stuck cells, paths) is in the map's own shape."""

import numpy as np
import pytest

import hpf_jax as hpf


def edge_corridor():
    """Free cells only along the top and right edges: an L-shaped corridor on the edge."""
    g = np.ones((9, 14), bool)
    g[0, :] = False
    g[:, -1] = False
    return g


@pytest.mark.parametrize("method", ["sor", "4-blsor"])
def test_corridor_on_the_edge_is_planned(method):
    g = edge_corridor()
    sol, path = hpf.plan(g, start=(8, 13), goal=(0, 0), method=method)
    assert np.shape(sol.potential) == g.shape
    assert np.array_equal(np.asarray(sol.occupied), g)
    assert bool(np.asarray(sol.reachable)[8, 13])
    assert int(sol.stuck_cells) == 0
    assert path.reached
    cells = path.cells
    assert tuple(cells[0]) == (8, 13) and tuple(cells[-1]) == (0, 0)
    assert len(cells) == 13 + 8 + 1  # the corridor's cells, each once
    assert not np.any(g[tuple(cells.T)])


def test_open_map_with_free_edges_matches_framed_map():
    """A map with free edges solves as the same map drawn inside a frame of walls."""
    rng = np.random.default_rng(3)
    g = rng.random((11, 13)) < 0.15
    g[5, 6] = False
    framed = np.pad(g, 1, constant_values=True)
    a = hpf.solve(g, (5, 6), method="sor", formulation="extended")
    b = hpf.solve(framed, (6, 7), method="sor", formulation="extended")
    np.testing.assert_allclose(np.asarray(a.potential), np.asarray(b.potential)[1:-1, 1:-1], rtol=0, atol=1e-12)
    assert int(a.stuck_cells) == int(b.stuck_cells) == 0


def test_goal_and_start_in_corners():
    g = np.zeros((6, 7), bool)
    sol, path = hpf.plan(g, start=(5, 6), goal=(0, 0))
    assert path.reached and tuple(path.cells[-1]) == (0, 0)
    assert int(sol.stuck_cells) == 0
