import numpy as np
import pytest

from hpf_jax.io import OccupancyMap


def grid():
    g = np.zeros((4, 6), bool)
    g[0, :] = True
    return g


def test_array_protocol_shape_free_cells():
    m = OccupancyMap(grid())
    a = np.asarray(m)
    assert a.dtype == bool and a.shape == (4, 6)
    assert np.array_equal(a, grid())
    assert m.shape == (4, 6)
    assert m.free_cells == 18
    assert np.asarray(m, dtype=np.float32).dtype == np.float32
    assert not m.grid.flags.writeable


def test_validation():
    with pytest.raises(ValueError, match="2-D"):
        OccupancyMap(np.zeros(5, bool))
    with pytest.raises(ValueError, match="bool"):
        OccupancyMap(np.zeros((3, 3), np.uint8))
    with pytest.raises(ValueError, match="resolution"):
        OccupancyMap(grid(), resolution=-1.0)
    with pytest.raises(ValueError, match="origin"):
        OccupancyMap(grid(), resolution=1.0, origin=(1, 2, 3, 4))


def test_frozen_and_equality():
    m = OccupancyMap(grid(), resolution=0.5, origin=(1, 2, 0))
    with pytest.raises(Exception):
        m.resolution = 2.0
    assert m == OccupancyMap(grid(), resolution=0.5, origin=(1.0, 2.0, 0.0))
    assert m != OccupancyMap(grid())


def test_cell_world_conversions_ros_convention():
    # origin is the world pose of the lower-left pixel; row 0 is the top row
    m = OccupancyMap(grid(), resolution=0.5, origin=(-1.0, 2.0, 0.0))
    x, y = m.cell_to_world(3, 0)  # bottom-left cell
    assert (x, y) == pytest.approx((-0.75, 2.25))
    x, y = m.cell_to_world(0, 5)  # top-right cell
    assert (x, y) == pytest.approx((-1.0 + 5.5 * 0.5, 2.0 + 3.5 * 0.5))
    for r in range(4):
        for c in range(6):
            assert m.world_to_cell(*m.cell_to_world(r, c)) == (r, c)
    rr, cc = m.world_to_cell(np.array([-0.9, 0.0]), np.array([2.1, 3.9]))
    assert list(rr) == [3, 0] and list(cc) == [0, 2]


def test_cell_world_with_yaw():
    m = OccupancyMap(grid(), resolution=1.0, origin=(0.0, 0.0, np.pi / 2))
    x, y = m.cell_to_world(3, 0)
    assert (x, y) == pytest.approx((-0.5, 0.5))
    assert m.world_to_cell(x, y) == (3, 0)


def test_world_errors():
    with pytest.raises(ValueError, match="no resolution"):
        OccupancyMap(grid()).cell_to_world(0, 0)
    m = OccupancyMap(grid(), resolution=1.0)
    with pytest.raises(ValueError, match="outside"):
        m.world_to_cell(-0.5, 0.5)
    with pytest.raises(ValueError, match="outside"):
        m.world_to_cell(0.5, 4.5)
    with pytest.raises(ValueError, match="outside"):
        m.cell_to_world(4, 0)
