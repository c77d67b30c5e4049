"""Gradient-descent tracing: valid paths, statuses, vmapped and batched tracing, plan()."""

import math

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import hpf_jax as hpf  # noqa: E402
from hpf_jax.io import OccupancyMap  # noqa: E402
from hpf_jax.paths import Path, PathStatus, plan, trace  # noqa: E402



from grids import SHAPE, block_room, corridor, open_room  # noqa: E402,F401

def room():
    """Open room with a block obstacle and an enclosed pocket (cells rows 5-8, cols 30-34)."""
    g = block_room()
    g[4, 29:36] = g[9, 29:36] = True  # pocket walls
    g[4:10, 29] = g[4:10, 35] = True
    return g

ROOM_GOAL = (20, 35)
CORR_GOAL = (2, 1)
POCKET = (6, 32)

@pytest.fixture(scope="module")
def room_log():
    return hpf.solve(room(), ROOM_GOAL, "sor", formulation="log", throw=False)

@pytest.fixture(scope="module")
def room_paper():
    return hpf.solve(room(), ROOM_GOAL, "sor", formulation="paper", throw=False)

@pytest.fixture(scope="module")
def corr_paper():
    return hpf.solve(corridor(), CORR_GOAL, "sor", formulation="paper", throw=False)

def free_starts(grid, sol, k, seed=0):
    rng = np.random.default_rng(seed)
    cells = np.argwhere(~grid & np.asarray(sol.reachable))
    return cells[rng.choice(len(cells), k, replace=False)]

def check_path(sol, cells, start, status, connectivity=4):
    occ = np.asarray(sol.occupied)
    pot = np.asarray(sol.potential)
    assert cells.ndim == 2 and cells.shape[1] == 2
    assert tuple(cells[0]) == tuple(start)
    assert not occ[cells[:, 0], cells[:, 1]].any()
    d = np.diff(cells, axis=0)
    if connectivity == 4:
        assert np.all(np.abs(d).sum(axis=1) == 1)
    else:
        assert np.all(np.abs(d).max(axis=1) == 1)
        for (r, c), (dr, dc) in zip(cells[:-1], d):
            if dr and dc:  # no corner cutting
                assert not occ[r + dr, c] and not occ[r, c + dc]
    vals = pot[cells[:, 0], cells[:, 1]]
    assert np.all(np.asarray(sol.form.better(vals[1:], vals[:-1])))
    if status == PathStatus.REACHED:
        assert tuple(cells[-1]) == tuple(np.asarray(sol.goal))

@pytest.mark.parametrize("fixture", ["room_log", "room_paper"])
@pytest.mark.parametrize("connectivity", [4, 8])
def test_paths_are_valid(request, fixture, connectivity):
    sol = request.getfixturevalue(fixture)
    starts = free_starts(room(), sol, 12)
    path = trace(sol, starts=starts, connectivity=connectivity)
    assert isinstance(path, Path) and len(path) == 12
    for s, cells, st in zip(starts, path.all_cells, path.statuses):
        check_path(sol, cells, s, st, connectivity)
    assert np.all(path.reached)  # a small room: even the paper field does not underflow
    lengths = path.length_cells
    for i, cells in enumerate(path.all_cells):
        steps = np.abs(np.diff(cells, axis=0)).sum(axis=1)
        expected = np.sum(np.where(steps == 2, math.sqrt(2), 1.0))
        assert lengths[i] == pytest.approx(expected)
    if connectivity == 8:
        assert any((np.abs(np.diff(c, axis=0)).sum(axis=1) == 2).any() for c in path.all_cells)


def test_accessors_have_one_type_each(room_log):
    """cells and status belong to one path; a Path of many lists them (all_cells, statuses,
    codes) or is indexed, and says so when asked for one."""
    starts = free_starts(room(), room_log, 3)
    many = trace(room_log, starts=starts)
    with pytest.raises(TypeError, match=r"all_cells"):
        many.cells
    with pytest.raises(TypeError, match=r"statuses"):
        many.status
    assert all(np.array_equal(a, p.cells) for a, p in zip(many.all_cells, many))
    assert [p.status for p in many] == many.statuses
    assert all(isinstance(p.status, PathStatus) for p in many)
    assert many.codes.shape == (3,)

def test_single_path_fields(room_log):
    p = trace(room_log, start=(2, 2))
    assert p.single and p.status is PathStatus.REACHED and p.reached is True
    assert p.cells.shape[1] == 2 and tuple(p.cells[-1]) == ROOM_GOAL
    assert p.length_cells == len(p.cells) - 1 == p.steps
    assert p.length_m is None
    assert trace(room_log, start=(2, 2), resolution=0.05).length_m == pytest.approx(0.05 * p.length_cells)
    assert p.buffer.shape[-1] == 2 and np.all(p.buffer[len(p.cells):] == -1)
    assert "REACHED" in repr(p)
    with pytest.raises(TypeError):
        len(p)

def test_goal_start_is_reached_without_steps(room_log):
    p = trace(room_log, start=ROOM_GOAL)
    assert p.status is PathStatus.REACHED and p.cells.tolist() == [list(ROOM_GOAL)]

def test_stuck_on_underflowed_corridor(corr_paper):
    p = trace(corr_paper, start=(10, 38))
    assert p.status is PathStatus.STUCK and not p.reached
    check_path(corr_paper, p.cells, (10, 38), p.status)
    assert "flat" in p.status.message
    # a dead end is STUCK whatever the step limit (more steps would not help), 0 included
    for limit in (0, 1, len(p.cells) - 1):
        assert trace(corr_paper, start=(10, 38), max_steps=limit).status is PathStatus.STUCK, limit

def test_log_formulation_reaches_through_corridor():
    # omega = 1 (Gauss-Seidel): over-relaxed log solves of this corridor do not settle yet
    sol = hpf.solve(corridor(), CORR_GOAL, "sor", omega=1.0, formulation="log", throw=False)
    assert hpf.Status(int(sol.status)).ok
    p = trace(sol, start=(10, 38))
    assert p.status is PathStatus.REACHED
    check_path(sol, p.cells, (10, 38), p.status)
    assert len(p.cells) > 100

def test_unreachable_pocket(room_log):
    p = trace(room_log, start=POCKET)
    assert p.status is PathStatus.UNREACHABLE and p.cells.tolist() == [list(POCKET)]
    many = trace(room_log, starts=[POCKET, (2, 2)])
    assert many.codes.tolist() == [PathStatus.UNREACHABLE, PathStatus.REACHED]

def test_max_steps(room_log):
    p = trace(room_log, start=(2, 2), max_steps=3)
    assert p.status is PathStatus.MAX_STEPS and len(p.cells) == 4
    assert p.buffer.shape == (4, 2)

def test_vmapped_equals_one_by_one(room_log):
    starts = free_starts(room(), room_log, 9, seed=3)
    starts = np.vstack([starts, [POCKET]])
    many = trace(room_log, starts=starts, max_steps=500)
    for i, s in enumerate(starts):
        one = trace(room_log, start=tuple(s), max_steps=500)
        assert one.status == many.codes[i]
        np.testing.assert_array_equal(one.cells, many[i].cells)
        np.testing.assert_array_equal(one.buffer, many.buffer[i])
    assert many[0].status == PathStatus(int(many.codes[0]))
    assert [p.status for p in many] == many.statuses

def test_batched_triples_equal_one_by_one():
    grids = np.stack([room(), corridor()])
    goals = np.array([ROOM_GOAL, CORR_GOAL])
    sol = hpf.solve(grids, goals, "sor", omega=1.0, formulation="log", throw=False)
    starts = np.array([[(2, 2), (22, 1), POCKET], [(10, 38), (6, 20), (2, 5)]])
    batch = trace(sol, starts=starts, max_steps=400)
    assert batch.shape == (2, 3)
    one_each = trace(sol, start=starts[:, 0], max_steps=400)
    assert one_each.shape == (2,)
    for b in range(2):
        single = sol[b]
        np.testing.assert_array_equal(one_each[b].cells, batch[b][0].cells)
        for k in range(3):
            ref = trace(single, start=tuple(starts[b, k]), max_steps=400)
            assert ref.status == batch.codes[b, k]
            np.testing.assert_array_equal(ref.cells, batch[b][k].cells)
    assert batch.codes[0, 2] == PathStatus.UNREACHABLE
    assert batch.reached[1].all()

@pytest.mark.parametrize("start, words", [
    ((30, 3), ["(30, 3)", "outside"]),
    ((-1, 3), ["(-1, 3)", "outside"]),
    ((10, 15), ["(10, 15)", "occupied"]),
    ((0, 5), ["(0, 5)", "occupied"]),
    ((2.5, 3), ["integer"]),
])
def test_bad_starts_raise(room_log, start, words):
    with pytest.raises(ValueError) as e:
        trace(room_log, start=start)
    for w in words:
        assert w in str(e.value)

def test_bad_options(room_log):
    with pytest.raises(ValueError, match="connectivity"):
        trace(room_log, start=(2, 2), connectivity=6)
    with pytest.raises(ValueError, match="exactly one"):
        trace(room_log)

def test_plan_grid_and_map_in_metres():
    sol, path = plan(room(), start=(2, 2), goal=ROOM_GOAL, method="sor", throw=False)
    assert sol.formulation == hpf.paths.DEFAULT_FORMULATION == "extended"
    assert path.reached and tuple(path.cells[-1]) == ROOM_GOAL and path.length_m is None

    m = OccupancyMap(room(), resolution=0.1, origin=(1.0, 2.0, 0.0))
    start_xy = m.cell_to_world(2, 2)
    goal_xy = m.cell_to_world(*ROOM_GOAL)
    sol2, p2 = plan(m, start=start_xy, goal=goal_xy, units="m", method="sor", throw=False)
    np.testing.assert_array_equal(p2.cells, path.cells)
    assert p2.length_m == pytest.approx(0.1 * p2.length_cells)

    # plan and solve share one set of defaults: the same field for the same map and goal
    sol3, _ = plan(room(), start=(2, 2), goal=ROOM_GOAL)
    alone = hpf.solve(room(), ROOM_GOAL)
    assert (sol3.method, sol3.formulation) == (alone.method, alone.formulation)
    np.testing.assert_array_equal(np.asarray(sol3.potential), np.asarray(alone.potential))

def test_plan_rejects_bad_start_before_solving():
    with pytest.raises(ValueError, match=r"start \(10, 15\)"):
        plan(room(), start=(10, 15), goal=ROOM_GOAL, method="sor")
    with pytest.raises(ValueError, match="units"):
        plan(room(), start=(2, 2), goal=ROOM_GOAL, units="ft")
