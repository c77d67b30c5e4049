"""Map generators (numpy only, deterministic from a seed).

All generators return a 2-D numpy ``bool`` array, ``True`` = occupied, with
the outer border occupied.

* :func:`open_room` - a rectangle of free cells inside border walls.
* :func:`perfect_maze` - a perfect maze (a spanning tree of the corridor
  cells, randomised depth-first search with an explicit stack).
* :func:`structured_room` - an indoor floor plan: rooms split by walls with
  narrow doors, 1-3 cell corridors entered at opposite ends, wall stubs that
  make corners to go round, and obstacles (rectangles, discs, L-shapes).
  Every free cell is connected to every other.

Helpers: :func:`connected_components`, :func:`bfs_distances`,
:func:`keep_largest_component` and drawing primitives (:func:`draw_rect`,
:func:`draw_disc`, :func:`draw_l_shape`, :func:`draw_box`).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "open_room", "perfect_maze", "structured_room", "connected_components", "bfs_distances",
    "keep_largest_component", "draw_rect", "draw_disc", "draw_l_shape", "draw_box",
]


# ---------------------------------------------------------------------------
# Graph helpers
# ---------------------------------------------------------------------------

def connected_components(free: np.ndarray) -> tuple[np.ndarray, int]:
    """4-connected components of the ``True`` cells of ``free``.

    Returns ``(labels, count)``: ``labels`` is an int64 array, -1 on
    ``False`` cells, 0..count-1 elsewhere (numbered in raster order of each
    component's first cell).  Vectorised hooking + pointer jumping.
    """
    free = np.asarray(free, dtype=bool)
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    eh = free[:, :-1] & free[:, 1:]
    ev = free[:-1, :] & free[1:, :]
    u = np.concatenate([idx[:, :-1][eh], idx[:-1, :][ev]])
    v = np.concatenate([idx[:, 1:][eh], idx[1:, :][ev]])
    parent = np.arange(h * w)
    while True:
        pu, pv = parent[u], parent[v]
        diff = pu != pv
        if not diff.any():
            break
        pu, pv = pu[diff], pv[diff]
        lo = np.minimum(pu, pv)
        np.minimum.at(parent, pu, lo)
        np.minimum.at(parent, pv, lo)
        while True:  # pointer jumping until every cell points at a root
            pp = parent[parent]
            if np.array_equal(pp, parent):
                break
            parent = pp
    flat_free = free.reshape(-1)
    roots = parent[flat_free]
    uniq, inv = np.unique(roots, return_inverse=True)
    labels = np.full(h * w, -1, dtype=np.int64)
    labels[flat_free] = inv
    return labels.reshape(h, w), int(uniq.size)


def bfs_distances(free: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """4-connected BFS step counts from ``start`` over ``free`` cells; -1 = unreachable."""
    free = np.asarray(free, dtype=bool)
    h, w = free.shape
    dist = np.full(h * w, -1, dtype=np.int64)
    r, c = start
    if not free[r, c]:
        raise ValueError(f"start {start} is not a free cell")
    flat = free.reshape(-1)
    s = r * w + c
    dist[s] = 0
    frontier = np.array([s])
    d = 0
    while frontier.size:
        d += 1
        rr, cc = np.divmod(frontier, w)
        cand = np.concatenate([
            frontier[rr > 0] - w, frontier[rr < h - 1] + w,
            frontier[cc > 0] - 1, frontier[cc < w - 1] + 1])
        cand = np.unique(cand)
        cand = cand[flat[cand] & (dist[cand] < 0)]
        dist[cand] = d
        frontier = cand
    return dist.reshape(h, w)


def keep_largest_component(grid: np.ndarray) -> np.ndarray:
    """Occupancy grid with every free component but the largest filled in."""
    labels, n = connected_components(~grid)
    if n <= 1:
        return grid.copy()
    sizes = np.bincount(labels[labels >= 0], minlength=n)
    return grid | ((labels >= 0) & (labels != int(np.argmax(sizes))))


# ---------------------------------------------------------------------------
# Drawing primitives (modify ``grid`` in place, clipped to the grid)
# ---------------------------------------------------------------------------

def draw_rect(grid, r0, c0, r1, c1, value=True):
    """Fill rows [r0, r1) x cols [c0, c1)."""
    grid[max(r0, 0):max(r1, 0), max(c0, 0):max(c1, 0)] = value
    return grid


def draw_box(grid, r0, c0, r1, c1, thickness=1, value=True):
    """Hollow rectangle: walls of ``thickness`` round rows [r0, r1) x cols [c0, c1)."""
    t = thickness
    draw_rect(grid, r0, c0, r0 + t, c1, value)
    draw_rect(grid, r1 - t, c0, r1, c1, value)
    draw_rect(grid, r0, c0, r1, c0 + t, value)
    draw_rect(grid, r0, c1 - t, r1, c1, value)
    return grid


def _disc_mask(shape, rc, cc, radius):
    rr, cc_ = np.ogrid[:shape[0], :shape[1]]
    return (rr - rc) ** 2 + (cc_ - cc) ** 2 <= radius * radius


def draw_disc(grid, rc, cc, radius, value=True):
    """Disc of cells whose centres are within ``radius`` of (rc, cc)."""
    grid[_disc_mask(grid.shape, rc, cc, radius)] = value
    return grid


def draw_l_shape(grid, r0, c0, height, width, thickness, corner="tl", value=True):
    """An L of two bars ``thickness`` thick in the box rows [r0, r0+height) x
    cols [c0, c0+width); ``corner`` ("tl", "tr", "bl", "br") is where the bars meet."""
    t = thickness
    r1, c1 = r0 + height, c0 + width
    if corner[0] == "t":
        draw_rect(grid, r0, c0, r0 + t, c1, value)
    else:
        draw_rect(grid, r1 - t, c0, r1, c1, value)
    if corner[1] == "l":
        draw_rect(grid, r0, c0, r1, c0 + t, value)
    else:
        draw_rect(grid, r0, c1 - t, r1, c1, value)
    return grid


# ---------------------------------------------------------------------------
# Generators
# ---------------------------------------------------------------------------

def open_room(height: int, width: int, wall: int = 1) -> np.ndarray:
    """Free rectangle surrounded by border walls ``wall`` cells thick."""
    if height < 2 * wall + 1 or width < 2 * wall + 1:
        raise ValueError(f"open_room: {height}x{width} is too small for walls of {wall}")
    g = np.zeros((height, width), dtype=bool)
    return draw_box(g, 0, 0, height, width, wall)


def perfect_maze(height: int, width: int, corridor: int = 1, wall: int = 1,
                 seed: int = 0) -> np.ndarray:
    """A perfect maze filling a ``height`` x ``width`` grid.

    Maze cells are ``corridor`` x ``corridor`` blocks on a pitch of
    ``corridor + wall``; walls are ``wall`` cells thick and the outer border
    is occupied.  The passages form a spanning tree of the maze cells
    (randomised depth-first search with an explicit stack), so between any
    two free cells there is exactly one corridor route.  When the size is not
    a multiple of the pitch the spare rows / columns thicken the bottom /
    right border.
    """
    if corridor < 1 or wall < 1:
        raise ValueError("perfect_maze: corridor and wall must be at least 1")
    pitch = corridor + wall
    ny = (height - wall) // pitch
    nx = (width - wall) // pitch
    if ny < 1 or nx < 1:
        raise ValueError(
            f"perfect_maze: {height}x{width} is too small for corridor {corridor} and wall {wall}")
    rng = np.random.default_rng(seed)
    g = np.ones((height, width), dtype=bool)

    def cell_origin(i, j):
        return wall + i * pitch, wall + j * pitch

    visited = np.zeros((ny, nx), dtype=bool)
    start = (int(rng.integers(ny)), int(rng.integers(nx)))
    stack = [start]
    visited[start] = True
    r, c = cell_origin(*start)
    g[r:r + corridor, c:c + corridor] = False
    steps = ((-1, 0), (1, 0), (0, -1), (0, 1))
    while stack:
        i, j = stack[-1]
        nbrs = [(i + di, j + dj) for di, dj in steps
                if 0 <= i + di < ny and 0 <= j + dj < nx and not visited[i + di, j + dj]]
        if not nbrs:
            stack.pop()
            continue
        ni, nj = nbrs[int(rng.integers(len(nbrs)))]
        visited[ni, nj] = True
        r, c = cell_origin(ni, nj)
        g[r:r + corridor, c:c + corridor] = False
        # open the wall between (i, j) and (ni, nj)
        r0, c0 = cell_origin(min(i, ni), min(j, nj))
        if ni != i:
            g[r0 + corridor:r0 + pitch, c0:c0 + corridor] = False
        else:
            g[r0:r0 + corridor, c0 + corridor:c0 + pitch] = False
        stack.append((ni, nj))
    return g


def structured_room(height: int, width: int, seed: int = 0, *, wall: int | None = None,
                    min_room: int | None = None, obstacles: bool = True,
                    return_info: bool = False):
    """An indoor floor plan in the spirit of harmonic-potential-field papers.

    A binary space partition splits the floor into rooms.  Each split is
    either a wall with one narrow door (1-3 cells, often right next to a
    corner) or a corridor 1-3 cells wide between two walls whose doors are at
    opposite ends, so crossing it means running its whole length.  Rooms
    then get wall stubs (corners to go round) and obstacles of several shapes
    (rectangles, discs, L-shapes), kept one cell off every wall so no free
    cell is cut off; finally any free cell not connected to the main area is
    filled.

    With ``return_info=True`` returns ``(grid, info)`` where ``info`` has
    ``rooms`` and ``corridors`` as lists of ``(r0, c0, r1, c1)`` free
    rectangles (rows [r0, r1), cols [c0, c1)) and ``doors`` as a list of
    ``(r0, c0, r1, c1)`` door openings.
    """
    rng = np.random.default_rng(seed)
    small = min(height, width)
    t = wall if wall is not None else (2 if small >= 120 else 1)
    if min_room is None:
        min_room = max(5, small // 8)
    if small < 2 * t + 2 * min_room + t:
        raise ValueError(f"structured_room: {height}x{width} is too small")
    g = np.zeros((height, width), dtype=bool)
    draw_box(g, 0, 0, height, width, t)
    rooms, corridors, doors = [], [], []

    def door_span(length):
        return int(rng.choice([1, 2, 2, 3, 3])) if length > 6 else 1

    def place_door(lo, hi, dw):
        """Start of a door of width dw along [lo, hi): often at an end."""
        x = rng.random()
        if x < 0.3:
            return lo
        if x < 0.6:
            return hi - dw
        return int(rng.integers(lo, hi - dw + 1))

    def blocked_ends(s, e, lo, hi, horizontal):
        """True if a wall across rows/cols [s, e) would butt into a door in the
        boundary at lo-1 or hi (the door would be shut)."""
        a, b = max(s - 1, 0), e + 1
        if horizontal:  # wall spans cols [lo, hi) at rows [s, e)
            return bool((~g[a:b, lo - 1]).any() or (~g[a:b, hi]).any())
        return bool((~g[lo - 1, a:b]).any() or (~g[hi, a:b]).any())

    def split(r0, c0, r1, c1, depth):
        hh, ww = r1 - r0, c1 - c0
        can_h = hh >= 2 * min_room + t
        can_v = ww >= 2 * min_room + t
        area_frac = hh * ww / float(height * width)
        if not (can_h or can_v) or (depth >= 2 and area_frac < 0.1 and rng.random() < 0.45):
            rooms.append((r0, c0, r1, c1))
            return
        if can_h and can_v:
            horizontal = hh > ww if abs(hh - ww) > 0.25 * min(hh, ww) else bool(rng.random() < 0.5)
        else:
            horizontal = can_h
        length_lo, length_hi = (c0, c1) if horizontal else (r0, r1)
        span_lo, span_hi = (r0, r1) if horizontal else (c0, c1)
        cw = int(rng.integers(1, 4))
        corridor = (span_hi - span_lo >= 2 * min_room + 2 * t + cw
                    and (length_hi - length_lo) >= 2 * min_room and rng.random() < 0.35)
        thick = 2 * t + cw if corridor else t
        cands = [s for s in range(span_lo + min_room, span_hi - min_room - thick + 1)
                 if not blocked_ends(s, s + thick, length_lo, length_hi, horizontal)]
        if not cands:
            rooms.append((r0, c0, r1, c1))
            return
        # prefer splits near the middle (rooms of mixed sizes still appear)
        cands = np.array(cands)
        mid = (span_lo + span_hi - thick) / 2.0
        wts = np.exp(-((cands - mid) / (0.35 * (span_hi - span_lo))) ** 2)
        s = int(rng.choice(cands, p=wts / wts.sum()))

        def wall_at(a, b, door_lo, door_hi, dw, at):
            if horizontal:
                g[a:b, length_lo:length_hi] = True
                g[a:b, at:at + dw] = False
                doors.append((a, at, b, at + dw))
            else:
                g[length_lo:length_hi, a:b] = True
                g[at:at + dw, a:b] = False
                doors.append((at, a, at + dw, b))

        L = length_hi - length_lo
        if corridor:
            dw1, dw2 = min(cw + 1, 3), min(cw + 1, 3)
            dw1 = int(rng.integers(1, dw1 + 1))
            dw2 = int(rng.integers(1, dw2 + 1))
            if rng.random() < 0.5:
                a1, a2 = length_lo, length_hi - dw2
            else:
                a1, a2 = length_hi - dw1, length_lo
            wall_at(s, s + t, None, None, dw1, a1)
            wall_at(s + t + cw, s + 2 * t + cw, None, None, dw2, a2)
            if horizontal:
                corridors.append((s + t, c0, s + t + cw, c1))
            else:
                corridors.append((r0, s + t, r1, s + t + cw))
        else:
            dw = door_span(L)
            wall_at(s, s + t, None, None, dw, place_door(length_lo, length_hi, dw))
        if horizontal:
            split(r0, c0, s, c1, depth + 1)
            split(s + thick, c0, r1, c1, depth + 1)
        else:
            split(r0, c0, r1, s, depth + 1)
            split(r0, s + thick, r1, c1, depth + 1)

    split(t, t, height - t, width - t, 0)

    if obstacles:
        for room in rooms:
            _furnish(g, room, rng, t)

    g = keep_largest_component(g)
    if return_info:
        return g, {"rooms": rooms, "corridors": corridors, "doors": doors, "wall": t}
    return g


def _fits(g, shape_mask, keep_clear=None):
    """Shape cells and their 8-neighbours all free (so nothing gets cut off)."""
    m = shape_mask
    dil = m.copy()
    dil[1:, :] |= m[:-1, :]
    dil[:-1, :] |= m[1:, :]
    d2 = dil.copy()
    d2[:, 1:] |= dil[:, :-1]
    d2[:, :-1] |= dil[:, 1:]
    if (g & d2).any():
        return False
    return keep_clear is None or not (d2 & keep_clear).any()


def _furnish(g, room, rng, t):
    """Wall stubs and obstacles inside one room, each checked with :func:`_fits`
    (stubs attached to a wall are checked for connectivity instead)."""
    r0, c0, r1, c1 = room
    hh, ww = r1 - r0, c1 - c0
    if min(hh, ww) < 8:
        return
    H, W = g.shape
    # 1. a wall stub from one side: a corner to go round
    if min(hh, ww) >= 14 and rng.random() < 0.6:
        for _ in range(6):
            side = int(rng.integers(4))
            frac = rng.uniform(0.45, 0.7)
            trial = g.copy()
            if side < 2:  # from top or bottom wall, vertical stub
                length = int(frac * hh)
                c = int(rng.integers(c0 + 3, c1 - 3 - t))
                a = r0 if side == 0 else r1 - length
                trial[a:a + length, c:c + t] = True
            else:
                length = int(frac * ww)
                r = int(rng.integers(r0 + 3, r1 - 3 - t))
                a = c0 if side == 2 else c1 - length
                trial[r:r + t, a:a + length] = True
            if connected_components(~trial)[1] == connected_components(~g)[1]:
                g[:] = trial
                break
    # 2. obstacles
    area = hh * ww
    n_obs = int(rng.integers(1, 2 + min(3, area // 1500)))
    for _ in range(n_obs):
        for _try in range(25):
            kind = rng.choice(["rect", "disc", "L"])
            m = np.zeros_like(g)
            if kind == "rect":
                oh = int(rng.integers(2, max(3, hh // 3)))
                ow = int(rng.integers(2, max(3, ww // 3)))
                if rng.random() < 0.5:  # hug a wall, leaving a 1-2 cell gap
                    gap = int(rng.integers(1, 3))
                    rr = r0 + gap if rng.random() < 0.5 else r1 - gap - oh
                    cc = int(rng.integers(c0 + 1, max(c0 + 2, c1 - ow)))
                else:
                    rr = int(rng.integers(r0 + 2, max(r0 + 3, r1 - oh - 1)))
                    cc = int(rng.integers(c0 + 2, max(c0 + 3, c1 - ow - 1)))
                draw_rect(m, rr, cc, rr + oh, cc + ow)
            elif kind == "disc":
                rad = float(rng.uniform(1.5, max(2.0, min(hh, ww) / 6)))
                rc = float(rng.uniform(r0 + rad + 1, max(r0 + rad + 1.5, r1 - rad - 1)))
                cc = float(rng.uniform(c0 + rad + 1, max(c0 + rad + 1.5, c1 - rad - 1)))
                draw_disc(m, rc, cc, rad)
            else:
                oh = int(rng.integers(4, max(5, hh // 2)))
                ow = int(rng.integers(4, max(5, ww // 2)))
                th = int(rng.integers(2, 4))
                rr = int(rng.integers(r0 + 2, max(r0 + 3, r1 - oh - 1)))
                cc = int(rng.integers(c0 + 2, max(c0 + 3, c1 - ow - 1)))
                draw_l_shape(m, rr, cc, oh, ow, th, str(rng.choice(["tl", "tr", "bl", "br"])))
            # stay inside the room
            inside = np.zeros_like(g)
            inside[r0:r1, c0:c1] = True
            if m.any() and not (m & ~inside).any() and _fits(g, m):
                g |= m
                break
