"""Smooth streamlines: end within a cell of the goal, never enter an occupied cell."""

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import hpf_jax as hpf  # noqa: E402
from hpf_jax.paths import PathStatus, streamline  # noqa: E402

from grids import block_room, corridor, open_room  # noqa: E402  (24 x 40, as in test_paths: one compile)

def obstacle_room():
    g = block_room()
    g[2:12, 26] = True  # a wall stub to go round
    return g

def cells_of(points):
    return np.floor(points + 0.5).astype(int)

def check_free(sol, points):
    occ = np.asarray(sol.occupied)
    c = cells_of(points)
    assert not occ[c[:, 0], c[:, 1]].any(), "a sample point lies in an occupied cell"
    mid = cells_of(0.5 * (points[1:] + points[:-1]))
    assert not occ[mid[:, 0], mid[:, 1]].any()

@pytest.mark.parametrize("grid, goal, starts", [
    (open_room(), (12, 20), [(2, 2), (21.6, 37.2), (3, 30)]),
    (obstacle_room(), (20, 35), [(2, 2), (11.7, 10.1), (4, 24.4), (3, 38)]),
])
def test_streamline_reaches_goal_and_stays_free(grid, goal, starts):
    sol = hpf.solve(grid, goal, "sor", formulation="log", throw=False)
    for s in starts:
        line = streamline(sol, s, step=0.25)
        assert line.status is PathStatus.REACHED and line.reached
        pts = line.points
        assert pts.dtype == np.float64 and pts.shape[1] == 2
        np.testing.assert_allclose(pts[0], s)
        assert np.hypot(*(pts[-2] - np.asarray(goal))) <= 1.0 + 1e-9
        np.testing.assert_allclose(pts[-1], goal)
        check_free(sol, pts)
        steps = np.hypot(*np.diff(pts, axis=0).T)
        assert steps.max() <= 1.0 + 1e-9
        assert line.length_cells == pytest.approx(steps.sum())
        # smooth: shorter than a 4-connected staircase from the same cell
        assert line.length_cells < np.abs(np.subtract(s, goal)).sum() + 1

def test_streamline_hugging_a_wall_never_enters_it():
    g = obstacle_room()
    sol = hpf.solve(g, (20, 35), "sor", formulation="log", throw=False)
    for s in [(7.4, 12.0), (16.45, 19.5), (2.0, 25.45), (12.45, 26.0)]:
        line = streamline(sol, s, step=0.5)
        assert line.reached
        check_free(sol, line.points)

def test_streamline_stuck_in_flat_paper_field():
    sol = hpf.solve(corridor(), (2, 1), "sor", formulation="paper", throw=False)
    line = streamline(sol, (10, 38))
    assert line.status is PathStatus.STUCK
    check_free(sol, line.points)

def test_streamline_errors_and_unreachable():
    g = open_room()
    g[4, 4:9] = g[8, 4:9] = True
    g[4:9, 4] = g[4:9, 8] = True
    sol = hpf.solve(g, (12, 20), "sor", formulation="log", throw=False)
    assert streamline(sol, (6, 6)).status is PathStatus.UNREACHABLE
    # a bad limit is refused from an unreachable start too, as in 3D
    for kw, words in [(dict(max_steps=-5), "max_steps must be an integer >= 0, got -5"),
                      (dict(patience=0), "patience must be an integer >= 1"),
                      (dict(resolution=-1), "resolution must be a positive number")]:
        with pytest.raises(ValueError, match=words):
            streamline(sol, (6, 6), **kw)
    with pytest.raises(ValueError, match="outside"):
        streamline(sol, (30, 3))
    with pytest.raises(ValueError, match="occupied"):
        streamline(sol, (4.2, 5))
    with pytest.raises(ValueError, match="step"):
        streamline(sol, (2, 2), step=2.0)


def test_streamline_does_not_pass_between_cells_touching_at_a_corner():
    """A diagonal wall of cells that touch only at their corners is closed to the 4-connected
    field and to the trace; a streamline must not slip through its zero-width gaps either
    (sampled points on both sides of a corner are free). The wall runs (i, 8 - i) with one
    opening at (0, 8); starts beside the corner gaps near the goal."""
    occ = np.zeros((9, 9), bool)
    for i in range(9):
        occ[i, 8 - i] = True
    occ[0, 8] = False
    side = lambda p: np.sign(sum(int(np.floor(v + 0.5)) for v in p) - 8)  # noqa: E731
    for goal, starts in [((4, 5), [(3.444, 4.375), (3.1, 4.1), (3.4, 4.45), (3.3, 3.9)]),
                         ((6, 6), [(3.3, 4.3), (2.4, 5.4), (4.4, 3.4)])]:
        sol = hpf.solve(occ, goal)
        assert hpf.trace(sol, (3, 4), connectivity=8).reached  # the long way round exists
        for start in starts:
            line = streamline(sol, start)
            check_free(sol, line.points)
            for a, b in zip(line.points[:-1], line.points[1:]):
                cells = {tuple(int(np.floor(v + 0.5)) for v in a + t * (b - a)) for t in np.linspace(0, 1, 201)}
                # a move across the wall is through the opening or not at all
                assert side(a) * side(b) >= 0 or (0, 8) in cells, (goal, start, a, b)
            if line.reached:
                assert line.length_cells > 8.0, (goal, start, line.length_cells)


def test_streamline_limit_counts_steps_as_trace_does():
    """At the goal with max_steps=0 is REACHED; a line that needs n steps is REACHED with
    max_steps=n (the goal is tested after the last step), MAX_STEPS with n - 1."""
    sol = hpf.solve(corridor(), (2, 1))
    assert streamline(sol, (2.0, 1.0), max_steps=0).status is PathStatus.REACHED
    full = streamline(sol, (2.0, 10.0))
    assert full.reached
    n = len(full.points) - 2  # the steps, then the last hop to the goal
    assert streamline(sol, (2.0, 10.0), max_steps=n).status is PathStatus.REACHED
    assert streamline(sol, (2.0, 10.0), max_steps=n - 1).status is PathStatus.MAX_STEPS


def test_streamline_runs_along_a_one_cell_corridor_without_zigzag():
    """In corridors one cell wide the interpolated field has a crease along the middle (each
    side falls to its wall's 0); the line must run along it, not cross it at every step: no
    two consecutive steps turn by more than 60 degrees (corridor bends are rounded over
    several steps), and the line is no longer than the 4-connected trace between cell
    centres."""
    from hpf_jax import mapgen

    grid = mapgen.perfect_maze(21, 21, corridor=1, wall=1, seed=3)
    free = np.argwhere(~grid)
    sol = hpf.solve(grid, tuple(free[0]), method="direct")
    start = tuple(free[-1])
    line = streamline(sol, start, step=0.25)
    assert line.reached
    check_free(sol, line.points)
    d = np.diff(line.points, axis=0)
    heading = np.arctan2(d[:, 0], d[:, 1])
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading))))
    assert np.max(turn) <= np.pi / 3, f"{int(np.sum(turn > np.pi / 3))} sharp turns"
    (cells,) = hpf.trace(sol, starts=[start], connectivity=4)
    assert cells.reached and line.length_cells <= cells.length_cells
