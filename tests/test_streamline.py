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
