"""Generated 3D test worlds: (D, H, W) bool voxel grids, True = occupied, axis 0 the height.

Each generator keeps only the free voxels connected to the largest free region (6-neighbour
connectivity), so any two free voxels of a world are joined by a path.
"""

from __future__ import annotations

import numpy as np


def keep_largest_region(grid: np.ndarray) -> np.ndarray:
    """Occupy every free voxel outside the largest 6-connected free region."""
    from scipy import ndimage

    labels, n = ndimage.label(~grid)
    if n <= 1:
        return grid
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return grid | (labels != int(np.argmax(sizes)))


def forest(depth: int, height: int, width: int, seed: int = 0, *, density: float = 0.08,
           radius: int = 1) -> np.ndarray:
    """Vertical columns (tree trunks, pillars) of square section ``2 radius + 1`` standing on
    the floor, full height, at random positions covering about ``density`` of the ground, in
    a box whose floor, ceiling and walls are occupied."""
    rng = np.random.default_rng(seed)
    g = _box(depth, height, width)
    n = int(density * height * width / (2 * radius + 1) ** 2)
    for r, c in zip(rng.integers(1, height - 1, n), rng.integers(1, width - 1, n)):
        g[:, max(r - radius, 0):r + radius + 1, max(c - radius, 0):c + radius + 1] = True
    return keep_largest_region(g)


def building(depth: int, height: int, width: int, seed: int = 0, *, floors: int | None = None,
             shaft: int = 3) -> np.ndarray:
    """Floors of rooms (each floor a 2D ``mapgen.structured_room`` plan, extruded to the
    storey's height) separated by slabs one voxel thick, joined by vertical shafts of
    ``shaft`` x ``shaft`` voxels (stairwells, lift shafts) through the slabs, one per slab at
    a random free place of both floors."""
    from ..mapgen import structured_room

    rng = np.random.default_rng(seed)
    if floors is None:
        floors = max(1, (depth - 1) // 6)
    storey = (depth - 1) // floors
    if storey < 3:
        raise ValueError(f"building: depth {depth} is too small for {floors} floors (3 voxels each at least)")
    g = np.ones((depth, height, width), bool)
    plans = []
    for f in range(floors):
        plan = np.asarray(structured_room(height, width, seed=seed * 101 + f))
        z0 = 1 + f * storey
        g[z0:z0 + storey - 1] = plan[None]
        plans.append((z0, plan))
    for (z0, lower), (z1, upper) in zip(plans, plans[1:]):
        both = ~lower & ~upper
        # a place where the whole shaft is free on both floors
        ok = np.argwhere(both)
        rng.shuffle(ok)
        for r, c in ok:
            rs, cs = slice(r, r + shaft), slice(c, c + shaft)
            if r + shaft <= height and c + shaft <= width and both[rs, cs].all():
                g[z0:z1 + 1, rs, cs] = False
                break
    return keep_largest_region(g)


def maze(depth: int, height: int, width: int, seed: int = 0) -> np.ndarray:
    """A perfect 3D maze: cells at odd coordinates, corridors one voxel wide, carved by a
    randomized depth-first search over the 6 directions."""
    rng = np.random.default_rng(seed)
    g = np.ones((depth, height, width), bool)
    cells = [(z, r, c) for z in range(1, depth - 1, 2) for r in range(1, height - 1, 2)
             for c in range(1, width - 1, 2)]
    if not cells:
        raise ValueError(f"maze: {depth}x{height}x{width} has no room for a cell")
    start = cells[0]
    g[start] = False
    stack = [start]
    steps = [(2, 0, 0), (-2, 0, 0), (0, 2, 0), (0, -2, 0), (0, 0, 2), (0, 0, -2)]
    while stack:
        z, r, c = stack[-1]
        nbs = [(z + a, r + b, c + d) for a, b, d in steps
               if 0 < z + a < depth - 1 and 0 < r + b < height - 1 and 0 < c + d < width - 1
               and g[z + a, r + b, c + d]]
        if not nbs:
            stack.pop()
            continue
        nz, nr, nc = nbs[rng.integers(len(nbs))]
        g[(z + nz) // 2, (r + nr) // 2, (c + nc) // 2] = False
        g[nz, nr, nc] = False
        stack.append((nz, nr, nc))
    return g


def _box(depth, height, width):
    g = np.zeros((depth, height, width), bool)
    g[0] = g[-1] = True
    g[:, 0] = g[:, -1] = True
    g[:, :, 0] = g[:, :, -1] = True
    return g
