"""nav_msgs/OccupancyGrid arrays in (from_ros_grid) and paths out as world metres (path_to_world)."""

import math
from array import array
from types import SimpleNamespace

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import hpf_jax as hpf  # noqa: E402
from hpf_jax.io import OccupancyMap, from_ros_grid, path_to_world  # noqa: E402


def test_row_zero_is_the_bottom():
    # height 3, width 4; data[0] is x=0, y=0: the cell at the origin, the bottom-left one
    data = [0] * 12
    data[0] = 100
    data[4 * 2 + 3] = 100  # x=3, y=2: top-right
    m = from_ros_grid(data, 4, 3, resolution=0.5, origin=(-1.0, 2.0, 0.0))
    assert isinstance(m, OccupancyMap) and m.shape == (3, 4)
    assert m.grid.tolist() == [[False, False, False, True],
                               [False, False, False, False],
                               [True, False, False, False]]
    assert m.resolution == 0.5 and m.origin == (-1.0, 2.0, 0.0)
    assert m.world_to_cell(-1.0 + 0.25, 2.0 + 0.25) == (2, 0)  # the message's cell 0
    assert m.cell_to_world(2, 0) == pytest.approx((-0.75, 2.25))
    # every message cell (x, y) is grid cell (height-1-y, x), at the same world point
    for i, v in enumerate(data):
        x, y = i % 4, i // 4
        r, c = m.world_to_cell(-1.0 + (x + 0.5) * 0.5, 2.0 + (y + 0.5) * 0.5)
        assert (r, c) == (2 - y, x) and m.grid[r, c] == (v == 100)


def test_values_and_thresholds():
    values = [-1, 0, 10, 19, 20, 50, 65, 66, 100]
    m = from_ros_grid(values, 9, 1)
    assert m.grid[0].tolist() == [True, False, False, False, True, True, True, True, True]
    m = from_ros_grid(values, 9, 1, unknown="free")
    assert m.grid[0].tolist() == [False, False, False, False, False, False, False, True, True]
    m = from_ros_grid(values, 9, 1, occupied_thresh=0.5, free_thresh=0.3, unknown="free")
    assert m.grid[0].tolist() == [False] * 6 + [True] * 3
    assert m.resolution is None and m.origin == (0.0, 0.0, 0.0)


def test_data_forms():
    flat = np.array([0, -1, 100, 0, 0, 0], np.int8)
    want = from_ros_grid(flat, 3, 2).grid
    assert want.tolist() == [[False, False, False], [False, True, True]]
    for data in (flat.tolist(), flat.reshape(2, 3), array("b", flat.tolist()), flat.tobytes(),
                 flat.view(np.uint8), tuple(flat.tolist())):
        assert np.array_equal(from_ros_grid(data, 3, 2).grid, want), type(data)


@pytest.mark.parametrize("kw,match", [
    (dict(data=[0] * 5), "5 values, expected width"),
    (dict(data=np.zeros((3, 2), np.int8)), "does not match"),
    (dict(data=[0, 0, 101, 0, 0, 0]), "value 101 at index 2"),
    (dict(data=[0, 0, 0, -2, 0, 0]), "value -2 at index 3 .x=0, y=1."),
    (dict(data=[0.0] * 6), "must be integers"),
    (dict(width=0), "width must be a positive integer"),
    (dict(height=2.0), "height must be a positive integer"),
    (dict(occupied_thresh=0.1), "must be below occupied_thresh"),
    (dict(free_thresh=1.5), "free_thresh must be in"),
    (dict(unknown="maybe"), "unknown must be"),
    (dict(data=[100, -1, 50, 100, 100, 100]), "no free cell"),
    (dict(origin=(1.0,)), "origin must be"),
])
def test_errors(kw, match):
    args = dict(data=[0] * 6, width=3, height=2)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        from_ros_grid(args.pop("data"), args.pop("width"), args.pop("height"), **args)


def test_pose_origin_with_yaw():
    half = math.pi / 4  # yaw pi/2 as a quaternion
    pose = SimpleNamespace(position=SimpleNamespace(x=1.0, y=-2.0, z=0.0),
                           orientation=SimpleNamespace(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)))
    m = from_ros_grid([0] * 6, 3, 2, resolution=1.0, origin=pose)
    assert m.origin == pytest.approx((1.0, -2.0, math.pi / 2))
    # message cell 0 (bottom-left) has its centre at origin + R(yaw) (0.5, 0.5)
    assert m.cell_to_world(1, 0) == pytest.approx((0.5, -1.5))
    assert m.world_to_cell(0.5, -1.5) == (1, 0)


def test_cells_to_world_round_trip():
    m = from_ros_grid([0] * 35, 7, 5, resolution=0.25, origin=(3.0, -1.0, 0.3))
    cells = np.array([(r, c) for r in range(5) for c in range(7)])
    xy = m.cells_to_world(cells)
    assert xy.shape == (35, 2) and xy.dtype == np.float64
    r, c = m.world_to_cell(xy[:, 0], xy[:, 1])
    assert np.array_equal(np.stack([r, c], axis=1), cells)
    assert np.array_equal(path_to_world(cells.tolist(), m), xy)
    assert m.cells_to_world(np.zeros((0, 2), int)).shape == (0, 2)
    with pytest.raises(ValueError, match="outside"):
        m.cells_to_world([[5, 0]])
    with pytest.raises(ValueError, match="integer array"):
        m.cells_to_world([[0.5, 1.0]])
    with pytest.raises(ValueError, match="no resolution"):
        OccupancyMap(np.zeros((2, 2), bool)).cells_to_world([[0, 0]])


def occupancy_grid_message():
    """A 12x16 int8 OccupancyGrid (row 0 at the bottom): a wall with a gap, unknown cells, free edges."""
    h, w = 12, 16
    g = np.zeros((h, w), np.int8)  # message order: g[y, x]
    g[:, 8] = 100            # a wall at x = 8 ...
    g[9:11, 8] = 0           # ... with a gap at y = 9, 10 (near the top)
    g[2:5, 3:6] = -1         # an unknown patch: occupied for planning
    g[6, 10:14] = 90
    return g.ravel(), w, h


def test_occupancy_grid_plans_in_world_metres():
    data, w, h = occupancy_grid_message()
    m = from_ros_grid(data, w, h, resolution=0.1, origin=(-0.8, -0.6, 0.0))
    assert m.free_cells == int(np.count_nonzero(np.asarray(data) == 0))
    start_xy, goal_xy = (-0.75, -0.55), (0.65, -0.55)  # cell centres of x=0, y=0 and x=14, y=0
    # "direct" (sparse LU) on the CPU, "sor" on an accelerator
    sol, path = hpf.plan(m, start=start_xy, goal=goal_xy, units="m",
                         method=hpf.paths.default_method())
    assert path.reached, path.message
    cells = path.cells
    assert tuple(cells[0]) == m.world_to_cell(*start_xy) == (h - 1, 0)
    assert tuple(cells[-1]) == m.world_to_cell(*goal_xy) == (h - 1, 14)
    assert not m.grid[cells[:, 0], cells[:, 1]].any()
    assert cells[:, 0].min() <= h - 1 - 9  # through the gap near the top
    xy = path_to_world(path, m)  # the poses of a nav_msgs/Path
    assert xy.shape == (len(cells), 2)
    assert xy[0] == pytest.approx(start_xy) and xy[-1] == pytest.approx(goal_xy)
    back = np.stack(m.world_to_cell(xy[:, 0], xy[:, 1]), axis=1)
    assert np.array_equal(back, cells)
    # many starts: a list of paths, one per start
    paths = hpf.trace(sol, [(h - 1, 0), (0, 0)])
    many = path_to_world(paths, m)
    assert isinstance(many, list) and len(many) == 2
    assert many[1][0] == pytest.approx(m.cell_to_world(0, 0))
