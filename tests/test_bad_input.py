"""Bad input gets a clear ValueError naming the problem; nothing is silently clipped."""

import subprocess
import sys

import numpy as np
import pytest

import hpf_jax as hpf

GRID = np.zeros((10, 12), bool)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(goal=(20, 3)), r"goal \(20, 3\) lies outside the 10x12 grid"),
        (dict(goal=(-1, 3)), "outside"),
        (dict(goal=(4, 4), occupancy="wall"), r"goal \(4, 4\) lies on an occupied cell"),
        (dict(goal=(4.5, 3)), "integer"),
        (dict(goal=(4, 3, 1)), "one \\(row, col\\) pair.*voxels.solve"),
        (dict(goal=(4, 3), omega=2.0, method="sor"), r"omega must lie in \(0, 2\)"),
        (dict(goal=(4, 3), omega=0.0, method="sor"), r"\(0, 2\)"),
        (dict(goal=(4, 3), omega="fast", method="sor"), "auto"),
        (dict(goal=(4, 3), method="gs", omega=1.5), "omega = 1"),
        (dict(goal=(4, 3), method="jacobi"), "unknown method 'jacobi'"),
        (dict(goal=(4, 3), formulation="cubic"), "unknown formulation"),
        (dict(goal=(4, 3), tol=0.0), "tol must be a positive"),
        (dict(goal=(4, 3), tol=-1e-3), "tol"),
        (dict(goal=(4, 3), max_iters=0), "max_iters must be an integer >= 1"),
        (dict(goal=(4, 3), max_iters=2.5), "max_iters"),
        (dict(goal=(4, 3), patience=2**31), "patience must be at most"),
        (dict(goal=(4, 3), check_every=0), "check_every must be an integer >= 1"),
    ],
)
def test_bad_arguments(kwargs, match):
    grid = GRID.copy()
    if kwargs.pop("occupancy", None) == "wall":
        grid[4, 4] = True
    with pytest.raises(ValueError, match=match):
        hpf.solve(grid, **kwargs)


@pytest.mark.parametrize(
    "grid, match",
    [
        (np.zeros((4, 5, 6, 7), bool), "2-D grid"),
        (np.zeros(7, bool), "2-D grid"),
        (np.zeros((0, 5), bool), "empty"),
        (np.zeros((6, 6)), "dtype float64"),
        (np.full((6, 6), 2), r"cell \(0, 0\) holds 2"),
        (np.ones((6, 6), bool), "no free cell"),
    ],
)
def test_bad_grids(grid, match):
    with pytest.raises(ValueError, match=match):
        hpf.solve(grid, goal=(2, 2))


def test_integer_grid_is_accepted():
    grid = np.zeros((8, 9), np.int64)
    grid[3, 2:6] = 1
    sol = hpf.solve(grid, (5, 5), method="sor")
    assert sol.ok


def test_batch_goals_must_match_maps():
    occ = np.zeros((3, 8, 9), bool)
    with pytest.raises(ValueError, match=r"batch of 3 maps needs goals of shape \(3, 2\)"):
        hpf.solve(occ, np.array([[2, 2], [3, 3]]))
    occ[1, 3, 3] = True
    with pytest.raises(ValueError, match=r"map 1 of the batch"):
        hpf.solve(occ, np.array([[2, 2], [3, 3], [4, 4]]))
    with pytest.raises(ValueError, match="omega has 2 values"):
        hpf.solve(np.zeros((3, 8, 9), bool), (2, 2), method="sor", omega=[1.5, 1.6])


def test_float32_mode_fails_with_instructions():
    code = (
        "import numpy as np, hpf_jax as hpf\n"
        "try:\n"
        "    hpf.solve(np.zeros((6, 6), bool), (2, 2))\n"
        "except RuntimeError as e:\n"
        "    print('REFUSED', 'jax_enable_x64' in str(e))\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "JAX_ENABLE_X64"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert "REFUSED True" in out.stdout, out.stderr
