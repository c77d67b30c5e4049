"""Reference solutions the solvers are checked against (test-only code, numpy + scipy).

* ``direct``: scipy.sparse.linalg.spsolve of the 5-point system (eq. 2) on the free cells,
  with the same Dirichlet values as the solver (walls 1, goal 0, and walls all around the map:
  cells on the map's edge are ordinary cells).
* ``lexicographic``: a plain row-by-row loop of each method (point SOR, eq. 4; 2-BLSOR,
  eq. 13; 4-BLSOR, eq. 17, ungrouped cells afterwards by eq. 4), returning its sweep count.
"""

from __future__ import annotations

import numpy as np


def with_border(occ):
    """The map with its own edge cells occupied (for maps drawn with walls all around)."""
    occ = np.array(occ, bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


def framed(occ, goal):
    """The map inside a one-cell frame of walls, and the goal in the framed coordinates."""
    occ = np.pad(np.array(occ, bool), 1, constant_values=True)
    return occ, (int(goal[0]) + 1, int(goal[1]) + 1)


def direct(occ, goal, wall=1.0, goal_value=0.0):
    """Exact solution of the 5-point system. Unreachable pockets (singular in no way: their
    Dirichlet data is all walls) get the wall value, as the exact harmonic function does."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    occ, goal = framed(occ, goal)
    h, w = occ.shape
    fixed = occ.copy()
    fixed[goal] = True
    values = np.where(occ, wall, goal_value).astype(np.float64)
    idx = -np.ones((h, w), np.int64)
    free = np.argwhere(~fixed)
    idx[tuple(free.T)] = np.arange(len(free))
    rows, cols, data = [], [], []
    rhs = np.zeros(len(free))
    for k, (r, c) in enumerate(free):
        rows.append(k); cols.append(k); data.append(4.0)
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            rr, cc = r + dr, c + dc
            if fixed[rr, cc]:
                rhs[k] += values[rr, cc]
            else:
                rows.append(k); cols.append(idx[rr, cc]); data.append(-1.0)
    a = sp.csr_matrix((data, (rows, cols)), shape=(len(free), len(free)))
    out = values.copy()
    if len(free):
        out[tuple(free.T)] = spla.spsolve(a.tocsc(), rhs)
    return out[1:-1, 1:-1]


def lexicographic(occ, goal, method, omega, tol, max_iters=200_000, wall=1.0):
    """Sweeps of a lexicographic loop of ``method`` until the max change is below tol."""
    occ, goal = framed(occ, goal)
    h, w = occ.shape
    fixed = occ.copy()
    fixed[goal] = True
    phi = np.where(fixed, wall, wall).astype(np.float64)
    phi[goal] = 0.0
    free = ~fixed
    if method in ("gs", "sor"):
        groups, point_cells = [], [tuple(x) for x in np.argwhere(free)]
    else:
        size = (1, 2) if method == "2-blsor" else (2, 2)
        groups, grouped = [], np.zeros_like(free)
        # the solver's groups have even top-left corners in the map's own coordinates
        for r in range(1, h - size[0] + 1, size[0]):
            for c in range(1, w - size[1] + 1, size[1]):
                if free[r:r + size[0], c:c + size[1]].all():
                    groups.append((r, c))
                    grouped[r:r + size[0], c:c + size[1]] = True
        point_cells = [tuple(x) for x in np.argwhere(free & ~grouped)]
    for k in range(1, max_iters + 1):
        old = phi.copy()
        for r, c in groups:
            if method == "2-blsor":
                b1 = phi[r - 1, c] + phi[r + 1, c] + phi[r, c - 1]
                b2 = phi[r - 1, c + 1] + phi[r + 1, c + 1] + phi[r, c + 2]
                t = ((4 * b1 + b2) / 15, (b1 + 4 * b2) / 15)
                cells = ((r, c), (r, c + 1))
            else:
                b = (phi[r - 1, c] + phi[r, c - 1], phi[r - 1, c + 1] + phi[r, c + 2],
                     phi[r + 2, c] + phi[r + 1, c - 1], phi[r + 2, c + 1] + phi[r + 1, c + 2])
                inv = np.array([[7, 2, 2, 1], [2, 7, 1, 2], [2, 1, 7, 2], [1, 2, 2, 7]]) / 24
                t = inv @ np.array(b)
                cells = ((r, c), (r, c + 1), (r + 1, c), (r + 1, c + 1))
            for cell, tv in zip(cells, t):
                phi[cell] += omega * (tv - phi[cell])
        for r, c in point_cells:
            gs = 0.25 * (phi[r - 1, c] + phi[r + 1, c] + phi[r, c - 1] + phi[r, c + 1])
            phi[r, c] += omega * (gs - phi[r, c])
        if np.max(np.abs(phi - old)) < tol:
            return k, phi[1:-1, 1:-1]
    return max_iters, phi[1:-1, 1:-1]


def random_map(rng, h, w, density=0.25, free_edges=False):
    """Random obstacles (blobs and single cells), a goal on a free cell; the map's edge cells
    occupied, or (``free_edges``) as random as the rest."""
    occ = rng.random((h, w)) < density * 0.5
    for _ in range(rng.integers(1, 4)):
        r, c = rng.integers(1, h - 1), rng.integers(1, w - 1)
        occ[r:r + rng.integers(1, 4), c:c + rng.integers(1, 6)] = True
    if not free_edges:
        occ = with_border(occ)
    free = np.argwhere(~occ)
    goal = tuple(int(v) for v in free[rng.integers(len(free))])
    return occ, goal


def five_point_matrix(cells):
    """(index of each cell, the dense 5-point matrix on ``cells``): 4 on the diagonal, -1
    between 4-neighbours of the list; neighbours not in the list are fixed (left out)."""
    cells = [tuple(int(v) for v in c) for c in cells]
    idx = {c: i for i, c in enumerate(cells)}
    a = 4.0 * np.eye(len(cells))
    for (r, c), i in idx.items():
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            j = idx.get((r + dr, c + dc))
            if j is not None:
                a[i, j] = -1.0
    return idx, a


def random_field(seed, shape):
    """A random grid (any dimension), a goal on a free cell, and a random starting field
    (linear values in (0, 1)), for tests of single sweeps."""
    rng = np.random.default_rng(seed)
    grid = rng.random(shape) < 0.25
    free = np.argwhere(~grid)
    goal = tuple(int(v) for v in free[rng.integers(len(free))])
    return grid, goal, rng.random(shape)


def start_state(occupied, goal_mask, start, form):
    """``form``'s state of the padded solver grid (``occupied``, ``goal_mask``) holding the
    walls, the goal and ``start`` (unpadded; the padding's free entries 0.5) elsewhere."""
    import jax.numpy as jnp

    start = np.pad(start, [(0, p - n) for p, n in zip(occupied.shape, start.shape)], constant_values=0.5)
    values = np.log(start) if form.name == "log" else start
    return form.encode(jnp.where(occupied, form.wall, jnp.where(goal_mask, form.goal, values)).astype(jnp.float64))
