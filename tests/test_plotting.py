"""The plot functions run headless and draw what they should."""

import matplotlib

matplotlib.use("Agg")

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)

import hpf_jax as hpf  # noqa: E402
from hpf_jax.io import OccupancyMap  # noqa: E402
from hpf_jax.paths import streamline, trace  # noqa: E402
from hpf_jax.plotting import plot_convergence, plot_map, plot_potential  # noqa: E402

from grids import SHAPE, block_room, corridor, open_room  # noqa: E402,F401

room = block_room

@pytest.fixture(scope="module")
def sol():
    return hpf.solve(room(), (20, 35), "sor", formulation="log", throw=False)

def lines(ax, gid):
    return [ln for ln in ax.get_lines() if ln.get_gid() == gid]

def test_plot_map(sol, tmp_path):
    paths = trace(sol, starts=[(2, 2), (22, 1), (3, 30)])
    fig = plot_map(OccupancyMap(room()), paths=paths, goal=(20, 35))
    ax = fig.axes[0]
    assert len(ax.get_images()) == 1
    img = ax.get_images()[0].get_array()
    assert img[10, 15] == 0 and img[2, 2] == 1  # obstacles black, free white (gray cmap)
    assert len(lines(ax, "path")) == 3
    for k, cells in enumerate(paths.all_cells):
        ln = lines(ax, "path")[k]
        np.testing.assert_array_equal(ln.get_xdata(), cells[:, 1])
        np.testing.assert_array_equal(ln.get_ydata(), cells[:, 0])
    (start,) = lines(ax, "start")
    assert start.get_marker() == "s" and len(start.get_xdata()) == 3
    (goal,) = lines(ax, "goal")
    assert goal.get_marker() == "o" and goal.get_xdata()[0] == 35 and goal.get_ydata()[0] == 20
    assert ax.get_legend() is not None
    fig.savefig(tmp_path / "map.png")

def test_plot_map_from_grid_and_solution(sol):
    fig = plot_map(sol, starts=(2, 2))
    ax = fig.axes[0]
    assert len(lines(ax, "goal")) == 1 and len(lines(ax, "start")) == 1 and not lines(ax, "path")
    own = plot_map(room(), paths=np.array([[2, 2], [2, 3]]))
    assert len(lines(own.axes[0], "path")) == 1
    from matplotlib.figure import Figure

    f = Figure()
    ax = f.add_subplot()
    assert plot_map(room(), ax=ax) is f

def test_plot_potential(sol, tmp_path):
    fig = plot_potential(sol, paths=[trace(sol, start=(2, 2)), streamline(sol, (3.3, 30.2))])
    ax = fig.axes[0]
    assert len(ax.get_images()) >= 2  # the map under, the field over it
    field = ax.get_images()[1].get_array()
    assert np.ma.is_masked(field) and field.mask[10, 15] and not field.mask[2, 2]
    assert field[20, 35] == pytest.approx(0.0)  # log10(1 - phi) is 0 at the goal
    cbar_axes = [a for a in fig.axes if a is not ax]
    assert cbar_axes and "log10(1 - φ)" in cbar_axes[0].get_ylabel()
    assert len(lines(ax, "path")) == 2
    assert ax.collections  # contour lines
    assert not lines(ax, "stuck")
    fig.savefig(tmp_path / "field.png")

def test_plot_potential_marks_flat_and_stuck():
    paper = hpf.solve(corridor(), (2, 1), "sor", formulation="paper", throw=False)
    fig = plot_potential(paper)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(lb.startswith("flat") for lb in labels)
    assert any(lb.startswith("stuck") for lb in labels) or int(paper.stuck_cells) == 0
    assert len(ax.get_images()) == 3  # map, field, flat-cell overlay

def test_plot_convergence(sol):
    hist = np.full(300, np.nan)  # like Solution.history: NaN after the last sweep
    hist[:200] = 0.5 ** np.arange(200)
    fig = plot_convergence({"sor": hist, "other": hist[:50] * 2}, tol=1e-16)
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    assert ax.get_xlabel() == "sweep" and "change" in ax.get_ylabel()
    names = [t.get_text() for t in ax.get_legend().get_texts()]
    assert names[:2] == ["sor", "other"]
    assert len(ax.get_lines()[0].get_xdata()) == np.sum(np.isfinite(hist) & (hist > 0))
