"""Write the project's maps (PNG, black = occupied) and their start/goal pairs.

Run from anywhere:  python maps/generate.py
Everything is deterministic (fixed seeds), so the files only change when the
generators change.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from hpf_jax import mapgen as mg  # noqa: E402
from hpf_jax.io import save_png  # noqa: E402

ROOM_SEEDS = {"room1": (270, 330, 1), "room2": (290, 290, 7)}


# ---------------------------------------------------------------------------
# Small hand-drawn maps
# ---------------------------------------------------------------------------

def small32() -> np.ndarray:
    """Two rooms joined by a single one-cell door, a block in the way."""
    g = mg.open_room(32, 32)
    g[1:31, 15] = True           # dividing wall
    g[25, 15] = False            # the one-cell passage, low down
    mg.draw_rect(g, 8, 5, 14, 10)    # obstacle in the left room
    mg.draw_l_shape(g, 20, 19, 8, 9, 1, "tr")   # an L guarding the door side
    return g


def small64() -> np.ndarray:
    """Four rooms; the goal side is reached through a one-cell door at a corner."""
    g = mg.open_room(64, 64)
    g[32, 1:63] = True           # horizontal wall
    g[32, 60:62] = False         # 2-cell door, far right
    g[1:32, 30] = True           # upper vertical wall
    g[3, 30] = False             # 1-cell door near the top corner
    g[33:63, 22] = True          # lower vertical wall
    g[61, 22] = False            # 1-cell door near the bottom corner
    mg.draw_disc(g, 16, 14, 5.4)
    mg.draw_rect(g, 8, 40, 20, 46)
    mg.draw_l_shape(g, 40, 32, 14, 20, 2, "bl")
    mg.draw_rect(g, 44, 6, 52, 12)
    return g


def pocket64() -> np.ndarray:
    """A room with an enclosed pocket (a closed box) that cannot be reached."""
    g = mg.open_room(64, 64)
    g[1:40, 24] = True           # a partial wall to go round
    mg.draw_box(g, 38, 36, 58, 58, 2)   # the pocket: rows 40..55, cols 38..55 inside
    mg.draw_disc(g, 14, 44, 6.4)
    mg.draw_rect(g, 46, 6, 54, 16)
    return g


# ---------------------------------------------------------------------------
# Pairs for the structured rooms
# ---------------------------------------------------------------------------

def _nearest_free(free, r, c):
    """Free cell nearest (r, c) (Chebyshev rings)."""
    h, w = free.shape
    for k in range(max(h, w)):
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        box = free[r0:r1, c0:c1]
        if box.any():
            rr, cc = np.argwhere(box)[0]
            return int(r0 + rr), int(c0 + cc)
    raise ValueError("no free cell")


def _clearest_in(free, room):
    """The cell of a room farthest from any occupied cell (ties: nearest centre)."""
    r0, c0, r1, c1 = room
    sub = free[r0:r1, c0:c1]
    # distance to nearest occupied by repeated erosion (rooms are small)
    depth = np.zeros(sub.shape, int)
    cur = sub.copy()
    k = 0
    while cur.any():
        k += 1
        depth[cur] = k
        e = cur.copy()
        e[1:, :] &= cur[:-1, :]
        e[:-1, :] &= cur[1:, :]
        e[:, 1:] &= cur[:, :-1]
        e[:, :-1] &= cur[:, 1:]
        e[0, :] = e[-1, :] = False
        e[:, 0] = e[:, -1] = False
        cur = e
    best = np.argwhere(depth == depth.max())
    centre = np.array([(r1 - r0) / 2, (c1 - c0) / 2])
    rr, cc = best[np.argmin(((best - centre) ** 2).sum(1))]
    return int(r0 + rr), int(c0 + cc)


def room_pairs(grid, info):
    free = ~grid
    t = info["wall"]
    pairs = []
    # 1. the two cells farthest apart (double BFS sweep)
    d0 = mg.bfs_distances(free, _nearest_free(free, grid.shape[0] // 2, grid.shape[1] // 2))
    a = tuple(int(v) for v in np.unravel_index(np.argmax(d0), d0.shape))
    da = mg.bfs_distances(free, a)
    b = tuple(int(v) for v in np.unravel_index(np.argmax(da), da.shape))
    pairs.append({"name": "farthest", "start": a, "goal": b})
    rooms = sorted(info["rooms"], key=lambda q: (q[2] - q[0]) * (q[3] - q[1]))
    big = _clearest_in(free, rooms[-1])
    # 2. into the smallest room, from the biggest room
    small = _clearest_in(free, rooms[0])
    pairs.append({"name": "big_to_small_room", "start": big, "goal": small})
    # 3. across the longest corridor: both ends beside its middle, outside its walls,
    #    so the path runs the corridor's whole length (doors are at opposite ends)
    cors = sorted(info["corridors"], key=lambda q: max(q[2] - q[0], q[3] - q[1]))
    if cors:
        r0, c0, r1, c1 = cors[-1]
        if c1 - c0 > r1 - r0:  # horizontal corridor
            cm = (c0 + c1) // 2
            s = _nearest_free(free, r0 - t - 3, cm)
            g_ = _nearest_free(free, r1 + t + 2, cm)
        else:
            rm = (r0 + r1) // 2
            s = _nearest_free(free, rm, c0 - t - 3)
            g_ = _nearest_free(free, rm, c1 + t + 2)
        pairs.append({"name": "across_corridor", "start": s, "goal": g_})
    # 4. into a room corner: the corner cell of the smallest room farthest (by path)
    #    from the biggest room's centre, one cell off both walls
    r0, c0, r1, c1 = rooms[0]
    db = mg.bfs_distances(free, big)
    corners = [_nearest_free(free, r, c) for r, c in
               ((r0, c0), (r0, c1 - 1), (r1 - 1, c0), (r1 - 1, c1 - 1))]
    corner = max(corners, key=lambda p: db[p])
    pairs.append({"name": "far_corner_of_small_room", "start": big, "goal": corner})
    # 5. through a one-cell door between two rooms, round its wall
    one = [d for d in info["doors"] if min(d[2] - d[0], d[3] - d[1]) == 1
           and max(d[2] - d[0], d[3] - d[1]) == t]
    if one:
        best = None
        # the one-cell door whose short path is the longest (rounds the most)
        for d in one:
            dr0, dc0, dr1, dc1 = d
            if dr1 - dr0 == t:  # door in a horizontal wall: sides above/below
                p = _nearest_free(free, dr0 - 4, dc0 + 6)
                q = _nearest_free(free, dr1 + 3, dc0 + 6)
            else:
                p = _nearest_free(free, dr0 + 6, dc0 - 4)
                q = _nearest_free(free, dr0 + 6, dc1 + 3)
            dd = mg.bfs_distances(free, p)[q]
            if dd > 40:  # the short way is not through this door
                continue
            if best is None or dd > best[0]:
                best = (dd, p, q)
        if best is not None:
            pairs.append({"name": "through_one_cell_door", "start": best[1], "goal": best[2]})
    # 6. centre of the map to the farthest cell from it
    c = _nearest_free(free, grid.shape[0] // 2, grid.shape[1] // 2)
    dc = mg.bfs_distances(free, c)
    far = tuple(int(v) for v in np.unravel_index(np.argmax(dc), dc.shape))
    pairs.append({"name": "centre_to_farthest", "start": c, "goal": far})
    for p in pairs:
        p["start"] = [int(v) for v in p["start"]]
        p["goal"] = [int(v) for v in p["goal"]]
        assert free[tuple(p["start"])] and free[tuple(p["goal"])], p
        assert mg.bfs_distances(free, tuple(p["start"]))[tuple(p["goal"])] > 0, p
    return pairs


def main():
    maps = {}
    pairs = {}
    for name, (h, w, seed) in ROOM_SEEDS.items():
        g, info = mg.structured_room(h, w, seed, return_info=True)
        maps[name] = g
        pairs[name] = room_pairs(g, info)
    maps["small32"] = small32()
    maps["small64"] = small64()
    maps["pocket64"] = pocket64()
    pairs["small32"] = [{"name": "through_door", "start": [5, 4], "goal": [5, 27]}]
    pairs["small64"] = [{"name": "top_left_to_bottom_left", "start": [10, 4], "goal": [58, 6]},
                        {"name": "top_right_to_bottom_middle", "start": [28, 58], "goal": [45, 27]}]
    pairs["pocket64"] = [{"name": "round_the_wall", "start": [30, 8], "goal": [30, 40]}]
    for name, g in maps.items():
        save_png(g, HERE / f"{name}.png")
        labels, n = mg.connected_components(~g)
        print(f"{name}: {g.shape[0]}x{g.shape[1]}, free {int((~g).sum())}, components {n}")
    for name, ps in pairs.items():
        free = ~maps[name]
        for p in ps:
            s, q = tuple(p["start"]), tuple(p["goal"])
            assert free[s] and free[q], (name, p)
            assert mg.bfs_distances(free, s)[q] > 0, (name, p)
            print(f"  {name} {p['name']}: {s} -> {q}, path {int(mg.bfs_distances(free, s)[q])} steps")
    (HERE / "pairs.json").write_text(json.dumps(pairs, indent=1) + "\n")


if __name__ == "__main__":
    main()
