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


@pytest.mark.parametrize("method, formulation", [("direct", "extended"), ("sor", "extended"), ("sor", "log")])
def test_a_corridor_far_below_float64_against_its_exact_field(method, formulation):
    """A one-cell corridor of N cells, the goal at its end 0: 4 psi_k = psi_(k-1) + psi_(k+1)
    (walls above and below), psi_0 = 1, psi_N = 0 beyond the far end, so with r = 2 - sqrt(3)
    psi_k = r^k (1 - r^(2 (N - k))) / (1 - r^(2 N)) exactly. At N = 600 the far end's psi is
    about e^-789, below float64's smallest number: an independent reference for the complete
    forms where they differ from the linear ones."""
    n = 600
    r = 2.0 - np.sqrt(3.0)
    k = np.arange(n)
    exact = k * np.log(r) + np.log1p(-(r ** (2.0 * (n - k)))) - np.log1p(-(r ** (2.0 * n)))
    assert exact[-1] < np.log(np.finfo(np.float64).tiny) - 40  # the premise: beyond float64
    sol = hpf.solve(np.zeros((1, n), bool), (0, 0), method=method, formulation=formulation)
    assert sol.ok and int(sol.stuck_cells) == 0
    # 1e-12 in log units, and in the log form a few dozen ulps of log psi itself: its sweeps
    # round in log space (measured: 5.3e-12 at log psi = -789, 6.9e-15 relative)
    np.testing.assert_allclose(np.asarray(sol.log_distance())[0], exact, rtol=1e-14 if formulation == "log" else 0,
                               atol=1e-12)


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
