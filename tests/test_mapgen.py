import json
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from hpf_jax import mapgen as mg
from hpf_jax.io import OccupancyMap, project_map, project_pairs

MAPS = Path(__file__).resolve().parents[1] / "maps"


def bfs(free, start):
    """Plain 4-connected BFS (independent of hpf_jax.mapgen)."""
    h, w = free.shape
    seen = np.zeros_like(free)
    seen[start] = True
    q = deque([start])
    while q:
        r, c = q.popleft()
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nr < h and 0 <= nc < w and free[nr, nc] and not seen[nr, nc]:
                seen[nr, nc] = True
                q.append((nr, nc))
    return seen


def first_free(g):
    return tuple(int(v) for v in np.argwhere(~g)[0])


def border_occupied(g):
    return g[0].all() and g[-1].all() and g[:, 0].all() and g[:, -1].all()


# -- open room ------------------------------------------------------------------

def test_open_room():
    g = mg.open_room(7, 9)
    assert g.shape == (7, 9) and g.dtype == bool
    assert border_occupied(g) and (~g).sum() == 5 * 7


# -- perfect maze -----------------------------------------------------------------

@pytest.mark.parametrize("h,w,corr,wall,seed", [
    (21, 31, 1, 1, 0), (64, 64, 3, 1, 1), (101, 77, 2, 2, 5), (50, 50, 4, 3, 2), (9, 9, 1, 1, 3),
])
def test_perfect_maze(h, w, corr, wall, seed):
    g = mg.perfect_maze(h, w, corr, wall, seed=seed)
    assert g.shape == (h, w) and g.dtype == bool
    assert border_occupied(g)
    free = ~g
    seen = bfs(free, first_free(g))
    assert np.array_equal(seen, free), "maze free cells are not all connected"
    pitch = corr + wall
    ny, nx = (h - wall) // pitch, (w - wall) // pitch
    # maze graph: nodes are the corridor cells (blocks), edges the open wall gaps
    nodes = 0
    edges = 0
    for i in range(ny):
        for j in range(nx):
            r, c = wall + i * pitch, wall + j * pitch
            assert free[r:r + corr, c:c + corr].all()
            nodes += 1
            if j + 1 < nx:
                gap = free[r:r + corr, c + corr:c + pitch]
                assert gap.all() or not gap.any()
                edges += int(gap.all())
            if i + 1 < ny:
                gap = free[r + corr:r + pitch, c:c + corr]
                assert gap.all() or not gap.any()
                edges += int(gap.all())
            # wall junction blocks are never free
            assert not free[r + corr:r + pitch, c + corr:c + pitch].any()
    # connected with nodes - 1 edges: a spanning tree (perfect maze)
    assert edges == nodes - 1
    assert free.sum() == nodes * corr * corr + edges * corr * wall


def test_perfect_maze_deterministic():
    a = mg.perfect_maze(41, 41, 1, 1, seed=3)
    assert np.array_equal(a, mg.perfect_maze(41, 41, 1, 1, seed=3))
    assert not np.array_equal(a, mg.perfect_maze(41, 41, 1, 1, seed=4))


def test_perfect_maze_too_small():
    with pytest.raises(ValueError):
        mg.perfect_maze(3, 3, 2, 1)


def test_large_maze_no_recursion_limit():
    g = mg.perfect_maze(401, 401, 1, 1, seed=0)  # 40000 cells: recursion would overflow
    assert g.shape == (401, 401)
    _, n = mg.connected_components(~g)
    assert n == 1


# -- structured room -----------------------------------------------------------------

@pytest.mark.parametrize("h,w,seed", [(270, 330, 0), (120, 160, 3), (64, 64, 2), (200, 90, 9)])
def test_structured_room(h, w, seed):
    g, info = mg.structured_room(h, w, seed, return_info=True)
    assert g.shape == (h, w) and g.dtype == bool
    assert border_occupied(g)
    free = ~g
    assert np.array_equal(bfs(free, first_free(g)), free)
    assert 0.5 < free.mean() < 0.95
    assert len(info["rooms"]) >= 2
    # doors are narrow (1-3 cells across)
    for r0, c0, r1, c1 in info["doors"]:
        assert min(r1 - r0, c1 - c0) <= 3 and free[r0:r1, c0:c1].all()
    for r0, c0, r1, c1 in info["corridors"]:
        assert min(r1 - r0, c1 - c0) <= 3


def test_structured_room_deterministic():
    a = mg.structured_room(100, 120, 5)
    assert np.array_equal(a, mg.structured_room(100, 120, 5))
    assert not np.array_equal(a, mg.structured_room(100, 120, 6))


def test_connected_components_and_bfs():
    g = mg.open_room(10, 10)
    g[:, 5] = True
    labels, n = mg.connected_components(~g)
    assert n == 2 and labels[1, 1] != labels[1, 8] and labels[0, 0] == -1
    d = mg.bfs_distances(~g, (1, 1))
    assert d[1, 4] == 3 and d[1, 8] == -1


# -- project maps -------------------------------------------------------------------

SIZES = {"room1": (270, 330), "room2": (290, 290), "small32": (32, 32), "small64": (64, 64),
         "pocket64": (64, 64)}


@pytest.mark.parametrize("name", sorted(SIZES))
def test_project_map_sizes(name):
    m = project_map(name)
    assert isinstance(m, OccupancyMap)
    assert m.shape == SIZES[name]
    assert border_occupied(m.grid)


def test_default_project_map_is_room1():
    assert project_map().shape == (270, 330)


@pytest.mark.parametrize("name", ["room1", "room2", "small32", "small64"])
def test_project_maps_connected(name):
    g = project_map(name).grid
    free = ~g
    assert np.array_equal(bfs(free, first_free(g)), free)


def test_pocket64_has_unreachable_region():
    g = project_map("pocket64").grid
    free = ~g
    seen = bfs(free, first_free(g))
    assert seen.sum() < free.sum()
    pocket = free & ~seen
    assert bfs(free, tuple(int(v) for v in np.argwhere(pocket)[0])).sum() == pocket.sum()


def test_one_cell_passages():
    # small32: the only passage through the dividing wall is one cell
    g = project_map("small32").grid
    assert (~g[1:31, 15]).sum() == 1
    g = project_map("small64").grid
    assert (~g[1:32, 30]).sum() == 1


@pytest.mark.parametrize("name", ["room1", "room2", "small32", "small64", "pocket64"])
def test_project_pairs(name):
    pairs = project_pairs(name)
    if name in ("room1", "room2"):
        assert len(pairs) >= 5
    free = ~project_map(name).grid
    for p in pairs:
        s, q = p["start"], p["goal"]
        assert free[s] and free[q], p
        assert bfs(free, s)[q], p


def test_pairs_json_matches():
    data = json.loads((MAPS / "pairs.json").read_text())
    assert set(data) >= {"room1", "room2"}
    assert [p["name"] for p in project_pairs("room1")] == [p["name"] for p in data["room1"]]


def test_project_map_unknown_name():
    with pytest.raises(ValueError, match="room1"):
        project_map("no_such_map")
    with pytest.raises(ValueError, match="available"):
        project_pairs("no_such_map")


def test_project_maps_are_what_generate_writes():
    import importlib.util
    spec = importlib.util.spec_from_file_location("gen", MAPS / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    assert np.array_equal(project_map("small64").grid, gen.small64())
    h, w, seed = gen.ROOM_SEEDS["room2"]
    assert np.array_equal(project_map("room2").grid, mg.structured_room(h, w, seed))
