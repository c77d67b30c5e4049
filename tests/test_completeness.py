"""Completeness: on a narrow maze the paper's and the flipped fields go flat (they underflow),
the log and extended fields do not; no NaN anywhere, enclosed pockets included."""

import numpy as np
import pytest

import hpf_jax as hpf
from hpf_jax import mapgen


@pytest.fixture(scope="module")
def maze():
    grid = mapgen.perfect_maze(64, 64, corridor=1, wall=1, seed=4)
    free = np.argwhere(~grid)
    return grid, tuple(int(v) for v in free[0])


@pytest.mark.parametrize("formulation", ["log", "extended"])
def test_complete_field_where_paper_and_flipped_fail(maze, formulation):
    grid, goal = maze
    log = hpf.solve(grid, goal, method="sor", formulation=formulation)
    assert log.ok and int(log.stuck_cells) == 0
    assert np.all(np.isfinite(np.asarray(log.potential)[np.asarray(log.reachable)]))
    # The field spans far beyond float64: psi below 1e-308 somewhere on this maze.
    assert np.min(np.asarray(log.potential)[np.asarray(log.reachable)]) < np.log(1e-308)
    # The same maze defeats the other two forms (this keeps the test meaningful).
    for formulation in ("paper", "flipped"):
        sol = hpf.solve(grid, goal, method="sor", formulation=formulation, throw=False)
        assert int(sol.stuck_cells) > 0, formulation


def test_every_reachable_start_reaches_the_goal(maze):
    grid, goal = maze
    sol = hpf.solve(grid, goal, method="sor", formulation="log")
    starts = np.argwhere(np.asarray(sol.reachable))[::37]
    paths = hpf.trace(sol, starts=starts)
    assert np.all(paths.reached)


@pytest.mark.parametrize("formulation", ["paper", "flipped", "log", "extended"])
def test_no_nan_with_an_enclosed_pocket(formulation):
    grid = np.zeros((20, 24), bool)
    grid[5:15, 12] = grid[5:15, 20] = grid[5, 12:21] = grid[14, 12:21] = True  # closed box
    sol = hpf.solve(grid, (3, 3), method="4-blsor", formulation=formulation)
    phi = np.asarray(sol.potential)
    assert not np.any(np.isnan(phi))
    inside = np.zeros_like(grid)
    inside[6:14, 13:20] = True
    assert not np.any(np.asarray(sol.reachable)[inside])
    # The pocket keeps the wall value (it is not connected to the goal): exactly in the
    # flipped (0) and log (-inf) forms; to rounding in the paper form, where 1.0 * (1/24
    # rounded) * 24 need not give 1.0 back.
    if formulation == "paper":
        np.testing.assert_allclose(phi[inside], 1.0, rtol=0, atol=1e-14)
    elif formulation == "flipped":
        assert np.all(phi[inside] == 0.0)
    else:  # log(psi) in "log" and "extended"
        assert np.all(phi[inside] == -np.inf)
    assert int(sol.stuck_cells) == 0
