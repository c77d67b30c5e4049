"""Bad input gets a clear ValueError naming the problem; nothing is silently clipped."""

import subprocess
import sys

from pathlib import Path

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
        (dict(goal=(4, 3), omega=2.0, method="sor"), r"omega must lie in \[0.01, 2\)"),
        (dict(goal=(4, 3), omega=0.0, method="sor"), r"\[0.01, 2\)"),
        (dict(goal=(4, 3), omega=1e-12, method="sor"), r"\[0.01, 2\)"),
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
        (dict(goal=(4, 3), method="sor", history=-1), "history must be an integer >= 0"),
        (dict(goal=(4, 3), method="sor", history=2**30), r"history must be at most 16777216 sweeps .*8.0 GiB"),
        (dict(goal=(4, 3), omega=1.5), "'direct' is the default on the CPU: pass a sweep method"),
        (dict(goal=(4, 3), throw="no"), "throw must be True or False, got 'no'"),
        (dict(goal=(4, 3), method="sor", damp_walls="no"), "damp_walls must be True, False or None"),
        (dict(goal=(4, 3), progress="yes"), "progress must be None, True or a callable"),
        (dict(goal=(2**70, 1)), "lies outside any grid"),
        (dict(goal=(np.uint64(2**63 + 5), 1)), "lies outside any grid"),
        (dict(goal=(1e300, 0)), "lies outside any grid"),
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


@pytest.mark.parametrize(
    "grid, match",
    [
        ("small32", r"got the string 'small32': load the file first \(hpf_jax.load_map"),
        (Path("room.png"), r"got the path .*room.png.*: load the file first"),
        ([[0, 1], [0]], "rows \\(or layers\\) differ in length"),
        ([[[0, 1], [0, 0]], [[0, 1], [0]]], "rows \\(or layers\\) differ in length"),  # a batch
        ((np.zeros((4, 4), bool), {"resolution": 0.05}), r"a pair \(an array of shape \(4, 4\), a dict\).*its grid$"),
        ([None, None], "array of Python objects"),
    ],
)
def test_what_is_not_a_grid_is_named(grid, match):
    """A map's name or path, ragged rows, or objects: named, not numpy's own error."""
    for call in (lambda: hpf.solve(grid, goal=(0, 0)), lambda: hpf.plan(grid, (0, 0), (0, 1))):
        with pytest.raises(ValueError, match=match):
            call()


def test_maps_of_other_shapes_are_not_a_batch():
    with pytest.raises(ValueError, match=r"one shape, got 2 shapes: \(6, 6\), \(6, 7\)"):
        hpf.solve([np.zeros((6, 6), bool), np.zeros((6, 7), bool)], [(0, 0), (0, 0)])


def test_a_batched_solution_is_indexed_in_range():
    occ = np.zeros((2, 6, 6), bool)
    occ[1, :, 3] = True
    sol = hpf.solve(occ, [(0, 0), (5, 5)])
    assert tuple(sol[-1].goal) == (5, 5) and tuple(sol[np.int64(0)].goal) == (0, 0)
    assert np.asarray(sol[[1, 0]].goal).tolist() == [[5, 5], [0, 0]] and len(sol[:1]) == 1
    for bad in (2, -3, [0, 7]):  # JAX would clamp these to the last map
        with pytest.raises(IndexError, match="out of range for a batch of 2 maps"):
            sol[bad]
    with pytest.raises(TypeError, match="indexed by an int, a slice"):
        sol[1.0]


def test_trace_options_are_checked_before_the_solve(monkeypatch):
    import hpf_jax._solve as solve_module

    def no_solve(*args, **kwargs):
        raise AssertionError("solved before the trace's options were checked")

    monkeypatch.setattr(solve_module, "solve", no_solve)
    for kw, match in [(dict(connectivity=6), "connectivity must be 4 or 8"),
                      (dict(max_steps=2.7), "max_steps must be an integer >= 0, got 2.7"),
                      (dict(max_steps=-1), "max_steps must be an integer >= 0, got -1"),
                      (dict(resolution=-1.0), "resolution must be a positive number"),
                      (dict(start=np.zeros((0, 2), int)), r"no start given: an empty array of shape \(0, 2\)")]:
        start = kw.pop("start", (1, 1))
        with pytest.raises(ValueError, match=match):
            hpf.plan(GRID, start, (4, 3), method="sor", **kw)


def test_one_start_for_every_map_of_a_batch():
    occ = np.zeros((2, 10, 10), bool)
    occ[1, :, 5] = True  # map 1: the start's half is cut off from the goal
    goals = [(0, 0), (9, 9)]
    sol = hpf.solve(occ, goals)
    assert hpf.trace(sol, (2, 2)).statuses == [hpf.PathStatus.REACHED, hpf.PathStatus.UNREACHABLE]
    _, path = hpf.plan(occ, (2, 2), goals)
    assert path.statuses == [hpf.PathStatus.REACHED, hpf.PathStatus.UNREACHABLE]
    with pytest.raises(ValueError, match=r"a batch of 2 maps needs starts of shape \(2,\), \(2, 2\) or"):
        hpf.trace(sol, np.zeros((3, 2), int))
    # a step limit beyond the grid's cells is kept to them: the path buffer is not 10**9 long
    assert hpf.trace(sol[0], (2, 2), max_steps=10**9).buffer.shape == (101, 2)


def test_the_2d_path_functions_refuse_a_voxel_solution():
    sol = hpf.voxels.solve(np.zeros((3, 4, 5), bool), (0, 0, 0))
    for fn in (lambda: hpf.trace(sol, (0, 0)), lambda: hpf.streamline(sol, (0, 0)),
               lambda: hpf.paths.stuck_mask(sol)):
        with pytest.raises(TypeError, match="goes to hpf_jax.voxels"):
            fn()
    with pytest.raises(TypeError, match="takes a Solution"):
        hpf.trace(np.zeros((4, 4)), (0, 0))
    flat = hpf.solve(GRID, (4, 3))
    with pytest.raises(ValueError, match="resolution must be a positive number"):
        hpf.streamline(flat, (1, 1), resolution=-1)
    with pytest.raises(ValueError, match="max_steps must be an integer >= 0"):
        hpf.streamline(flat, (1, 1), max_steps=-5)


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


def test_voxel_input_to_the_2d_functions_points_to_voxels(tmp_path):
    with pytest.raises(ValueError, match="belongs to a voxel grid: hpf_jax.voxels.solve"):
        hpf.solve(np.zeros((3, 4, 5), bool), (1, 1, 1))
    np.save(tmp_path / "v.npy", np.zeros((3, 4, 5), bool))
    with pytest.raises(ValueError, match="v.npy.*a 3-D voxel grid is read by hpf_jax.voxels.load_npy"):
        hpf.io.load_map(tmp_path / "v.npy")
