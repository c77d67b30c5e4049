"""3D extras of ``hpf_jax.voxels``: the streamline, the checks of the trace's and the
streamline's options, the .npy and .binvox grids and the pictures (``hpf_jax.voxels.plotting``)."""

import dataclasses
import re

import numpy as np
import pytest

import hpf_jax as hpf
from hpf_jax import voxels
from hpf_jax.io import MapFormatError
from hpf_jax.paths import PathStatus

SHAPE = (13, 16, 16)  # every 3D grid here has this shape and is solved by SOR in the flipped
# form (complete at this size), so that the sweeps compile once; a direct solve compiles anew
# for every grid (a few seconds each on a small CPU)


def solve(grid, goal):
    sol = voxels.solve(grid, goal, method="sor", formulation="flipped")
    assert int(sol.stuck_cells) == 0
    return sol


def maze(d=9, h=11, w=11):
    """A maze padded with occupied voxels to SHAPE."""
    pad = [(0, n - m) for n, m in zip(SHAPE, (d, h, w))]
    return np.pad(voxels.worlds.maze(d, h, w, seed=2), pad, constant_values=True)


@pytest.fixture(scope="module")
def sol2d():
    return hpf.solve(np.zeros((8, 8), bool), (1, 1))


@pytest.fixture(scope="module")
def building():
    """A 13x16x16 building (two floors and a shaft), solved for its first free voxel, and a
    26-connected path from its last one (on the upper floor)."""
    grid = voxels.worlds.building(*SHAPE, seed=4)
    free = np.argwhere(~grid)
    sol = solve(grid, tuple(free[0]))
    path = voxels.trace(sol, tuple(free[-1]), connectivity=26)
    assert path.status is PathStatus.REACHED
    return grid, sol, path


def voxels_of(points):
    return np.floor(points + 0.5).astype(int)


def check_free(grid, points):
    assert not grid[tuple(voxels_of(points).T)].any(), "a sample point lies in an occupied voxel"
    mids = 0.5 * (points[1:] + points[:-1])
    assert not grid[tuple(voxels_of(mids).T)].any(), "a step's midpoint lies in an occupied voxel"


# ---------------------------------------------------------------- streamline


@pytest.mark.parametrize("make", [
    lambda: voxels.worlds.building(*SHAPE, seed=4),
    lambda: voxels.worlds.forest(*SHAPE, seed=1),
    maze,
], ids=["building", "forest", "maze"])
def test_streamline_reaches_the_goal_in_free_space(make):
    grid = make()
    free = np.argwhere(~grid)
    goal = tuple(int(v) for v in free[0])
    sol = solve(grid, goal)
    rng = np.random.default_rng(0)
    for s in free[rng.choice(len(free), 3, replace=False)]:
        start = s + rng.uniform(-0.4, 0.4, 3)  # off the voxel centre
        line = voxels.streamline(sol, start, step=0.25)
        assert line.status is PathStatus.REACHED, (s, line.status)
        pts = line.points
        assert pts.shape[1] == 3 and pts.dtype == np.float64
        np.testing.assert_allclose(pts[0], start)
        np.testing.assert_allclose(pts[-1], goal)
        assert np.linalg.norm(pts[-2] - goal) <= 1.0 + 1e-9
        check_free(grid, pts)
        steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        assert steps[:-1].max() <= 0.25 + 1e-12 and steps.max() <= 1.0 + 1e-9
        assert line.length_cells == pytest.approx(steps.sum())


def test_streamline_hugs_walls_without_entering(building):
    """Long steps (0.5 voxel) from points right against the walls still never put a point or
    a step's midpoint into an occupied voxel."""
    grid, sol, _ = building
    free = np.argwhere(~grid)
    near = [v for v in free if grid[tuple(np.clip(v + (0, 0, 1), 0, np.array(SHAPE) - 1))]][:6]
    for v in near:
        line = voxels.streamline(sol, v + (0.0, 0.0, 0.45), step=0.5)
        assert line.reached
        check_free(grid, line.points)


def test_streamline_in_a_random_grid_never_enters_occupied_voxels():
    """Scattered occupied voxels (a fifth of the grid) and half-voxel steps from random
    points: here the gradient does lead into occupied voxels at corners (without the free-space
    checks this test fails), and every line stays in free space."""
    rng = np.random.default_rng(1)
    grid = rng.random(SHAPE) < 0.2
    free = np.argwhere(~grid)
    sol = voxels.solve(grid, tuple(free[len(free) // 2]), method="sor", formulation="flipped")
    reach = np.argwhere(~grid & np.asarray(sol.reachable))
    statuses = []
    for v in reach[rng.choice(len(reach), 150, replace=False)]:
        line = voxels.streamline(sol, v + rng.uniform(-0.45, 0.45, 3), step=0.5)
        check_free(grid, line.points)
        statuses.append(line.status)
    assert statuses.count(PathStatus.REACHED) >= 0.9 * len(statuses)


def test_streamline_stuck_without_gradient():
    """A field that is equal at every free voxel has no gradient: STUCK where it starts. The
    paper formulation on a 3D maze underflows to 1 - phi = 0 far from the goal (the direct
    solve: 99 of its 587 free voxels): STUCK too."""
    grid = np.zeros(SHAPE, bool)
    sol = solve(grid, (0, 0, 0))
    flat = dataclasses.replace(sol, potential=np.ones(grid.shape))  # psi = 1 - phi = 1 everywhere
    line = voxels.streamline(flat, (2.0, 3.0, 3.0))
    assert line.status is PathStatus.STUCK and len(line.points) == 1

    grid = maze(13, 15, 15)
    paper = voxels.solve(grid, (1, 1, 1), method="direct", formulation="paper")
    L = np.asarray(paper.log_distance())
    far = np.argwhere(~grid & np.asarray(paper.reachable) & np.isinf(L))
    assert len(far)
    line = voxels.streamline(paper, far[-1])
    assert line.status is PathStatus.STUCK
    check_free(grid, line.points)


def test_streamline_bad_input_and_unreachable(sol2d):
    grid = np.zeros(SHAPE, bool)
    grid[2] = True  # a slab: the top part cannot reach the goal below it
    sol = voxels.solve(grid, (0, 1, 1), method="sor", formulation="flipped")
    assert voxels.streamline(sol, (4, 3, 3)).status is PathStatus.UNREACHABLE
    with pytest.raises(ValueError, match=r"outside the 13x16x16 voxel grid"):
        voxels.streamline(sol, (13.6, 1, 1))
    with pytest.raises(ValueError, match=r"occupied voxel \(2, 3, 3\)"):
        voxels.streamline(sol, (2.2, 3, 3))
    with pytest.raises(ValueError, match="step"):
        voxels.streamline(sol, (0, 3, 3), step=0.6)
    with pytest.raises(ValueError, match=r"\(z, row, col\)"):
        voxels.streamline(sol, (0, 3))
    with pytest.raises(TypeError, match="one voxel grid"):
        voxels.streamline(sol2d, (1, 1, 1))


@pytest.mark.parametrize("kw, words", [
    (dict(resolution=-1), "resolution must be a positive number"),
    (dict(resolution=0), "resolution must be a positive number"),
    (dict(resolution=float("inf")), "resolution must be a positive number"),
    (dict(resolution="abc"), r"resolution must be a positive number .*'abc'"),
    (dict(max_steps=-5), "max_steps must be an integer >= 0, got -5"),
    (dict(max_steps=2.5), "max_steps must be an integer"),
])
@pytest.mark.parametrize("follow", ["trace", "streamline"])
def test_trace_and_streamline_refuse_bad_limits_and_resolutions(building, follow, kw, words):
    """Refused up front, as the 2D trace refuses them; from an unreachable start too."""
    grid, sol, path = building
    fn = getattr(voxels, follow)
    start = tuple(int(v) for v in path.cells[0])
    with pytest.raises(ValueError, match=words):
        fn(sol, start, **kw)
    assert fn(sol, start, resolution=0.5).length_m == pytest.approx(0.5 * fn(sol, start).length_cells)
    assert fn(sol, start, max_steps=np.int64(0)).status is not PathStatus.REACHED


def test_streamline_refuses_a_bad_limit_from_an_unreachable_start():
    grid = np.zeros(SHAPE, bool)
    grid[2] = True
    sol = solve(grid, (0, 1, 1))
    assert voxels.streamline(sol, (4, 3, 3)).status is PathStatus.UNREACHABLE
    for kw in (dict(max_steps=-5), dict(resolution=-1)):
        with pytest.raises(ValueError, match="max_steps|resolution"):
            voxels.streamline(sol, (4, 3, 3), **kw)


# ---------------------------------------------------------------- binvox files


@pytest.mark.parametrize("grid", [np.full((2, 2, 2), 0.3), np.full((2, 2, 2), np.nan), np.full((2, 2, 2), 2),
                                  np.ones((2, 2, 2), np.float32)])
def test_save_binvox_refuses_grids_that_are_not_bool(tmp_path, grid):
    f = tmp_path / "g.binvox"
    with pytest.raises(ValueError, match="save_binvox: expected a boolean or 0/1 integer voxel grid"):
        voxels.save_binvox(f, grid)
    assert not f.exists()


def test_save_binvox_takes_bool_and_0_1_integers(tmp_path):
    world = voxels.worlds.forest(4, 5, 6, seed=1)
    for g in (world, world.astype(np.uint8), world.astype(int)):
        voxels.save_binvox(tmp_path / "g.binvox", g)
        back, _ = voxels.load_binvox(tmp_path / "g.binvox")
        assert back.dtype == bool and np.array_equal(back, world)
    with pytest.raises(ValueError, match="save_binvox: a voxel grid must be 3-D"):
        voxels.save_binvox(tmp_path / "g.binvox", np.zeros((3, 3), bool))


def test_load_binvox_errors_name_the_file_and_the_problem(tmp_path):
    f = tmp_path / "blank.binvox"
    f.write_bytes(b"#binvox 1\n\ndim 2 2 2\ndata\n\x00\x08")
    with pytest.raises(MapFormatError, match=r"blank.binvox: line 2: blank line in the header"):
        voxels.load_binvox(f)
    f.write_bytes(b"#binvox 1\ndim 2 2 2\n   \ndata\n\x00\x08")
    with pytest.raises(MapFormatError, match=r"blank.binvox: line 3: blank line"):
        voxels.load_binvox(f)
    with pytest.raises(MapFormatError, match=re.escape(f"{tmp_path}: not a regular file")):
        voxels.load_binvox(tmp_path)
    with pytest.raises(FileNotFoundError, match="nothere.binvox"):
        voxels.load_binvox(tmp_path / "nothere.binvox")


# ---------------------------------------------------------------- .npy grids


def test_npy_round_trip(tmp_path):
    world = voxels.worlds.forest(6, 9, 11, seed=3)
    p = voxels.save_npy(tmp_path / "w.vox", world)  # the name is kept as given
    assert p == tmp_path / "w.vox"
    back = voxels.load_npy(p)
    assert back.dtype == bool and np.array_equal(back, world)
    np.save(tmp_path / "ints.npy", world.astype(np.uint8))
    assert np.array_equal(voxels.load_npy(tmp_path / "ints.npy"), world)
    voxels.save_npy(tmp_path / "i.npy", world.astype(int))
    assert np.load(tmp_path / "i.npy").dtype == bool


@pytest.mark.parametrize("array, words", [
    (np.zeros((4, 5), bool), r"expected a 3-D \(D, H, W\) voxel array, got shape \(4, 5\); a 2-D map"),
    (np.zeros((2, 3, 4, 5), bool), r"got shape \(2, 3, 4, 5\)"),
    (np.zeros((0, 3, 4), bool), r"empty voxel array of shape \(0, 3, 4\)"),
    (np.zeros((2, 3, 4), np.float32), "got dtype float32"),
    (np.ones((2, 3, 4), bool), "no free voxel"),
])
def test_npy_errors_name_the_file_and_the_problem(tmp_path, array, words):
    f = tmp_path / "bad_grid.npy"
    np.save(f, array)
    with pytest.raises(MapFormatError, match=words) as e:
        voxels.load_npy(f)
    assert str(e.value).startswith(str(f))


def test_solve_names_what_is_not_a_voxel_grid():
    """A reader's (grid, meta) pair, a path, and a voxel outside 0/1: named, with the voxel."""
    grid = np.zeros((3, 4, 5), np.int64)
    with pytest.raises(ValueError, match=r"a pair .*shape \(3, 4, 5\).*load_binvox"):
        voxels.solve((grid.astype(bool), {"dims": (5, 3, 4)}), (0, 0, 0))
    with pytest.raises(ValueError, match=r"got the string 'grid.npy': load the file first .*load_npy"):
        voxels.solve("grid.npy", (0, 0, 0))
    grid[1, 2, 3] = 100
    with pytest.raises(ValueError, match=r"voxel \(1, 2, 3\) holds 100"):
        voxels.solve(grid, (0, 0, 0))
    with pytest.raises(ValueError, match=r"voxel \(1, 2, 3\) of grid 1 holds 100"):
        voxels.solve(np.stack([grid * 0, grid]), np.zeros((2, 3), int), batch=True)


def test_npy_errors_bad_value_not_npy_and_missing(tmp_path):
    a = np.zeros((3, 4, 5), np.int16)
    a[1, 2, 3] = 7
    np.save(tmp_path / "seven.npy", a)
    with pytest.raises(MapFormatError, match=r"seven.npy: .*only 0 and 1, found 7 at voxel \(1, 2, 3\)"):
        voxels.load_npy(tmp_path / "seven.npy")
    (tmp_path / "text.npy").write_text("0 1 0\n")
    with pytest.raises(MapFormatError, match=r"text.npy: not a .npy file"):
        voxels.load_npy(tmp_path / "text.npy")
    with pytest.raises(FileNotFoundError, match="nothere.npy"):
        voxels.load_npy(tmp_path / "nothere.npy")
    with pytest.raises(ValueError, match="must be 3-D"):
        voxels.save_npy(tmp_path / "x.npy", np.zeros((3, 3), bool))
    with pytest.raises(ValueError, match="0/1 integer"):
        voxels.save_npy(tmp_path / "x.npy", np.full((2, 2, 2), 0.5))


# ---------------------------------------------------------------- pictures

mpl = pytest.importorskip("matplotlib")


def by_gid(ax, gid):
    return [a for a in ax.get_lines() if a.get_gid() == gid]


def test_slices_draw_the_path_where_it_is(building):
    from hpf_jax.voxels.plotting import plot_slices

    grid, sol, path = building
    cells = path.cells
    levels = [int(cells[0, 0]), int(cells[-1, 0]), 6]
    fig = plot_slices(sol, path, levels=levels)
    panels = fig.axes[:len(levels)]
    assert len(fig.axes) == len(levels) + 1  # the panels and one colour bar
    for ax, level in zip(panels, levels):
        assert ax.get_title() == f"z = {level}"
        images = ax.get_images()
        assert len(images) == 2
        # the background: occupied black (0) exactly where the slice is occupied
        np.testing.assert_array_equal(np.asarray(images[0].get_array()) == 0, grid[level])
        proj, = by_gid(ax, "path-projection")
        np.testing.assert_array_equal(proj.get_xdata(), cells[:, 2])
        np.testing.assert_array_equal(proj.get_ydata(), cells[:, 1])
        here = cells[cells[:, 0] == level]
        dots = by_gid(ax, "path-at-level")
        if len(here):
            np.testing.assert_array_equal(dots[0].get_xdata(), here[:, 2])
            np.testing.assert_array_equal(dots[0].get_ydata(), here[:, 1])
        else:
            assert not dots
        goal, = by_gid(ax, "goal")
        filled = goal.get_markerfacecolor() != "none"
        assert filled == (level == int(sol.goal[0]))
        assert (goal.get_xdata()[0], goal.get_ydata()[0]) == (int(sol.goal[2]), int(sol.goal[1]))
    assert by_gid(panels[0], "path-at-level") and by_gid(panels[1], "path-at-level")
    assert len(fig.legends) == 1


def test_slices_along_another_axis_and_a_streamline(building):
    from hpf_jax.voxels.plotting import plot_slices

    grid, sol, path = building
    line = voxels.streamline(sol, path.cells[0])
    level = int(path.cells[0, 2])
    fig = plot_slices(sol, [path, line], axis=2, levels=level, labels=["descent", "streamline"])
    ax = fig.axes[0]
    assert [d.get_label() for d in by_gid(ax, "path-projection")] == ["descent, projected", "streamline, projected"]
    assert ax.get_xlabel() == "row" and ax.get_ylabel() == "z" and ax.get_title() == f"col = {level}"
    assert ax.get_ylim()[0] < ax.get_ylim()[1]  # z upward
    np.testing.assert_array_equal(np.asarray(ax.get_images()[0].get_array()) == 0, grid[:, :, level])
    dots = by_gid(ax, "path-at-level")
    assert len(dots) == 2
    pts = line.points[np.floor(line.points[:, 2] + 0.5) == level]
    np.testing.assert_allclose(dots[1].get_xdata(), pts[:, 1])
    np.testing.assert_allclose(dots[1].get_ydata(), pts[:, 0])
    default = plot_slices(sol, path)  # the goal's and the start's levels among the defaults
    titles = [a.get_title() for a in default.axes[:-1]]
    assert f"z = {int(sol.goal[0])}" in titles and f"z = {int(path.cells[0, 0])}" in titles


def test_3d_view_draws_surface_voxels_and_the_path(building):
    from hpf_jax.voxels.plotting import plot_3d, surface_voxels

    grid, sol, path = building
    surface = surface_voxels(grid)
    assert surface.sum() > 200
    fig = plot_3d(sol, path, max_voxels=200)
    ax = fig.axes[0]
    assert ax.name == "3d"
    vox, = by_gid(ax, "voxels")
    x, y, z = (np.asarray(v) for v in vox.get_data_3d())
    assert len(x) == 200
    drawn = np.stack([z, y, x], axis=1).astype(int)
    assert surface[tuple(drawn.T)].all() and len({tuple(v) for v in drawn}) == 200
    line, = by_gid(ax, "path")
    x, y, z = line.get_data_3d()
    np.testing.assert_array_equal(np.stack([z, y, x], axis=1), path.cells)
    start, = by_gid(ax, "start")
    assert [float(v[0]) for v in start.get_data_3d()] == [path.cells[0, 2], path.cells[0, 1], path.cells[0, 0]]
    everything = plot_3d(sol, max_voxels=10 ** 6, boundary=True)
    vox, = by_gid(everything.axes[0], "voxels")
    assert len(vox.get_data_3d()[0]) == surface_voxels(grid, boundary=True).sum() > surface.sum()


def test_surface_voxels_by_hand():
    from hpf_jax.voxels.plotting import surface_voxels

    g = np.zeros((5, 5, 5), bool)
    g[1:4, 1:4, 1:4] = True  # a 3x3x3 cube in free space: all but its centre face free space
    s = surface_voxels(g)
    assert s.sum() == 26 and not s[2, 2, 2]
    # a floor on the grid's face, under the cube: the cube's bottom centre no longer sees free
    # space; the floor's 16 voxels outside the cube's shadow do, and are drawn with boundary=True
    g[0] = True
    assert surface_voxels(g).sum() == 25 and surface_voxels(g, boundary=True).sum() == 25 + 16


def test_pictures_refuse_wrong_input(building, sol2d):
    from hpf_jax.voxels.plotting import plot_3d, plot_slices

    grid, sol, path = building
    path2d = hpf.trace(sol2d, (6, 6))
    for fn in (plot_slices, plot_3d):
        with pytest.raises(TypeError, match="one voxel grid"):
            fn(sol2d)
        with pytest.raises(ValueError, match="a 2D map's"):
            fn(sol, path2d)
        with pytest.raises(ValueError, match=r"path point 0 \(13, 0, 0\) lies outside the 13x16x16 voxel grid"):
            fn(sol, np.array([[13, 0, 0], [12, 0, 0]]))
    with pytest.raises(ValueError, match=r"level 13 lies outside axis 0 \(z\) of length 13"):
        plot_slices(sol, levels=[13])
    with pytest.raises(ValueError, match="axis must be"):
        plot_slices(sol, axis=3)
