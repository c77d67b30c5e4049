"""The direct method: sparse LU factorizations of the 5-point system (KLU, through klujax).

The linear formulations ("paper", "flipped") need one solve of the system of eq. (2): a row
``4 x_i - sum_j x_j = sum of the fixed neighbours' values`` per free cell, walls and the goal
as identity rows.

The complete formulations ("log", "extended") need log(psi) where psi (walls 0, goal 1) is far
below float64's range: psi falls by a constant factor per cell along a corridor (about e^-1.3
per cell in a one-cell corridor), so a long maze needs psi = e^-50,000. They solve a similar,
well-scaled system instead. With ``D = diag(exp(u))`` for any estimate ``u`` of log(psi),

    A psi = b   <=>   (D^-1 A D) phi = D^-1 b,   psi = D phi,

and the entries of ``D^-1 A D`` are ``a_ij exp(u_j - u_i)``. Between neighbours psi_j / psi_i
lies in (0, 4] (4 psi_i is the sum of its neighbours), so where ``u`` is close to log(psi) the
rescaled system has entries of order one and ``phi`` is close to 1, whatever the depth of the
field. Each round factorizes the rescaled matrix, solves, and corrects ``u <- u + log(phi)``.

1. Why LU and not an iterative solver on the rescaled system: the matrix is an M-matrix, so
   Gaussian elimination with diagonal pivots adds terms of one sign only and every cell's
   value comes out with a small *relative* error, however small it is beside the others.
   A Krylov or multigrid solve is accurate in norm only, which is no answer where ``phi``
   spans hundreds of orders of magnitude (cells come back negative).
2. Where ``u`` is still far off, ``phi`` leaves float64's range: below ``PHI_MIN`` the cell is
   not known yet (it was not reached by the representable part of this solve); above
   ``PHI_MAX`` the guess was too deep. Unknown cells get a guess extrapolated from the known
   ones: log(psi) falls about linearly with the geodesic distance from the goal along
   corridors of one width, so the guess is the deepest known value continued with the fitted
   mean slope, at most ``depth`` log units deeper, and never above what the last solve proved
   (a cell whose ``phi`` underflowed lies below ``u + log(PHI_MIN)``). A round that overflows
   (too deep a guess) shrinks ``depth`` 4x and keeps every value it could trust; one that
   does not doubles it.
3. Converged: every reachable cell known and the last correction ``|log phi|`` below
   ``DIRECT_LEVEL`` at every reachable cell. Cells not connected to the goal (enclosed
   pockets) are identity rows with psi = 0: log(psi) = -inf, as the iterative forms give.
4. The sparsity pattern is the full 5-point grid of the map's shape, the same for every map
   and goal of that shape (walls and the goal are identity rows whose off-diagonal entries
   are explicit zeros), so KLU's symbolic analysis (its fill-reducing ordering) is computed
   once per shape and reused by every round and every map of a batch.

klujax runs on the CPU only: the solve is placed on the CPU device whatever the default
backend is. Importing klujax sets JAX's default platform to the CPU; that setting is restored.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..formulations import Formulation
from ..status import Status

#: phi outside [PHI_MIN, PHI_MAX] is not trusted (kept clear of float64's underflow and
#: overflow, where the triangular solves lose their relative accuracy).
PHI_MIN, PHI_MAX = 1e-280, 1e280
#: Converged when every reachable cell's last correction |log phi| is below this. One LU solve
#: of the rescaled system is accurate to a few ulps per cell, so a confirmed field changes by
#: about 1e-13 in a further round.
DIRECT_LEVEL = 1e-10
#: How far (in log units) the first extrapolated guess may reach beyond the known cells.
FIRST_DEPTH = 4000.0
#: The extrapolation reaches at most this far: the range phi can absorb is about 1290 log
#: units (PHI_MIN to PHI_MAX), so a guess this deep needs its slope right to about 10 %.
MAX_DEPTH = 64000.0
_LOG_MIN, _LOG_MAX = math.log(PHI_MIN), math.log(PHI_MAX)
_OFFSETS = ((-1, 0), (0, -1), (0, 0), (0, 1), (1, 0))  # column order of a row's entries


# ---------------------------------------------------------------- the sparse backend


@functools.lru_cache(maxsize=None)
def _klujax():
    platform = jax.config.values.get("jax_platform_name")
    try:
        import klujax
    except ImportError as e:  # pragma: no cover - klujax is a declared dependency
        raise ImportError(
            "method='direct' needs klujax (KLU sparse LU for JAX, CPU): pip install klujax"
        ) from e
    finally:
        # klujax sets jax_platform_name to "cpu" on import; the user's choice is restored.
        jax.config.update("jax_platform_name", platform)
    return klujax


class Pattern(NamedTuple):
    """The 5-point sparsity pattern of an (h, w) grid, rows in row-major cell order and each
    row's entries in column order (up, left, centre, right, down), so (rows, cols) is sorted."""

    rows: np.ndarray   # (nnz,) int32
    cols: np.ndarray   # (nnz,) int32
    take: np.ndarray   # (nnz,) int32: index into the (h * w * 5) stack of coefficient planes
    symbolic: object   # klujax.KLUSymbolic, kept alive here


@functools.lru_cache(maxsize=64)
def pattern(h: int, w: int) -> Pattern:
    r, c = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    rows, cols, take = [], [], []
    for k, (dr, dc) in enumerate(_OFFSETS):
        rr, cc = r + dr, c + dc
        inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        cell = (r * w + c)[inside]
        rows.append(cell)
        cols.append((rr * w + cc)[inside])
        take.append(cell * len(_OFFSETS) + k)
    rows, cols, take = (np.concatenate(x) for x in (rows, cols, take))
    order = np.lexsort((cols, rows))
    rows, cols, take = rows[order].astype(np.int32), cols[order].astype(np.int32), take[order].astype(np.int32)
    symbolic = _klujax().analyze(rows, cols, h * w)
    return Pattern(rows, cols, take, symbolic)


def _lu_solve(planes, rhs, pat: Pattern):
    """Solve the 5-point system with coefficient planes (5, h, w) (entry towards each offset
    of ``_OFFSETS``; entries that leave the grid are ignored) and right-hand side (h, w)."""
    h, w = rhs.shape
    values = jnp.moveaxis(planes, 0, -1).reshape(-1)[pat.take]
    klu = _klujax()
    x = klu.solve_with_symbol(jnp.asarray(pat.rows), jnp.asarray(pat.cols), values,
                              rhs.reshape(-1), pat.symbolic)
    return x.reshape(h, w)


def _neighbour(x, dr, dc, fill):
    """y[i, j] = x[i + dr, j + dc], ``fill`` outside the grid."""
    h, w = x.shape
    x = jnp.pad(x, 1, constant_values=fill)
    return x[1 + dr: 1 + dr + h, 1 + dc: 1 + dc + w]


# ---------------------------------------------------------------- geodesic distance


def _bfs_host(free, goal):
    from scipy.sparse import csgraph, csr_matrix

    free = np.asarray(free, bool)
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    right = idx[:, :-1][free[:, :-1] & free[:, 1:]]
    down = idx[:-1, :][free[:-1, :] & free[1:, :]]
    i = np.concatenate([right, down])
    j = np.concatenate([right + 1, down + w])
    g = csr_matrix((np.ones(len(i), np.int8), (i, j)), shape=(h * w, h * w))
    start = int(goal[0]) * w + int(goal[1])
    dist = csgraph.shortest_path(g, method="D", directed=False, unweighted=True, indices=start)
    return np.where(np.isfinite(dist), dist, -1).astype(np.int32).reshape(h, w)


def geodesic_distance(free, goal):
    """Steps from the goal to every cell through free 4-neighbours, -1 where unreachable.

    A breadth-first search on the host (scipy.sparse.csgraph) through ``jax.pure_callback``:
    a search in JAX needs one loop step per cell of the longest path, 10^5 on a large maze.
    """
    out = jax.ShapeDtypeStruct(free.shape, jnp.int32)
    return jax.pure_callback(_bfs_host, out, free, goal, vmap_method="sequential")


# ---------------------------------------------------------------- the solves


def _linear(occ, goal_mask, form: Formulation):
    """One solve of the linear system in the formulation's own values ("paper", "flipped")."""
    free = ~(occ | goal_mask)
    fixed_value = jnp.where(goal_mask, form.goal, form.wall)
    planes, rhs = [], jnp.zeros(occ.shape, jnp.float64)
    for dr, dc in _OFFSETS:
        if (dr, dc) == (0, 0):
            planes.append(jnp.where(free, 4.0, 1.0))
            continue
        nb_free = _neighbour(free, dr, dc, False)
        planes.append(jnp.where(free & nb_free, -1.0, 0.0))
        # a fixed neighbour (or the wall outside the map) moves to the right-hand side
        nb_value = _neighbour(fixed_value, dr, dc, form.wall)
        rhs = rhs + jnp.where(free & ~nb_free, nb_value, 0.0)
    rhs = jnp.where(free, rhs, fixed_value)
    return _lu_solve(jnp.stack(planes), rhs, pattern(*occ.shape))


class _Round(NamedTuple):
    u: jax.Array          # (h, w) estimate of log(psi) on reachable free cells, 0 elsewhere
    known: jax.Array      # (h, w) bool: u came from a trusted solve
    k: jax.Array          # factorizations done
    correction: jax.Array # max |log phi| of the last round over reachable cells (inf: some unknown)
    depth: jax.Array      # extrapolation reach (log units)
    ceiling: jax.Array    # (h, w) upper bound on log(psi) proven by underflow (inf: none)
    floor: jax.Array      # (h, w) lower bound proven by overflow (-inf: none)
    failed: jax.Array     # the last round gave no trusted cell at all


def _guess(s: _Round, dist, cells):
    """u on known cells; on unknown ones the extrapolation of note 2 of the module docstring."""
    known = s.known & cells
    distf = dist.astype(jnp.float64)
    u_f = jnp.min(jnp.where(known, s.u, jnp.inf))           # deepest known value
    d_f = jnp.max(jnp.where(known & (s.u <= u_f + 1.0), distf, 0.0))
    slope = jnp.where(d_f > 0, u_f / jnp.maximum(d_f, 1.0), -1.0)  # mean log-units per step (< 0)
    slope = jnp.minimum(slope, -1e-3)
    ext = u_f + slope * (distf - d_f)
    ext = jnp.clip(ext, u_f - s.depth, u_f)
    ext = jnp.minimum(ext, s.ceiling)
    ext = jnp.maximum(ext, s.floor)
    have_any = jnp.any(known)
    ext = jnp.where(have_any, ext, 0.0)
    return jnp.where(known, s.u, jnp.where(cells, ext, 0.0))


def _rescaled_round(s: _Round, cells, goal_mask, dist, pat: Pattern) -> _Round:
    u = _guess(s, dist, cells)
    planes = []
    for dr, dc in _OFFSETS:
        if (dr, dc) == (0, 0):
            planes.append(jnp.where(cells, 4.0, 1.0))
            continue
        nb_cells = _neighbour(cells, dr, dc, False)
        # |u_j - u_i| <= 700 always holds for guesses that are linear in the distance; the
        # clip only keeps a broken guess from turning the matrix into inf and NaN
        diff = jnp.clip(_neighbour(u, dr, dc, 0.0) - u, -700.0, 700.0)
        planes.append(jnp.where(cells & nb_cells, -jnp.exp(diff), 0.0))
    goal_nb = sum(_neighbour(goal_mask, dr, dc, False).astype(jnp.float64)
                  for dr, dc in _OFFSETS if (dr, dc) != (0, 0))
    rhs = jnp.where(cells, goal_nb * jnp.exp(-jnp.maximum(u, -700.0)), jnp.where(goal_mask, 1.0, 0.0))
    # exp(-u) overflows for u < -709: but a cell next to the goal has u >= log(1/4)
    phi = _lu_solve(jnp.stack(planes), rhs, pat)
    finite = jnp.isfinite(phi)
    trusted = cells & finite & (phi >= PHI_MIN) & (phi <= PHI_MAX)
    low = cells & ~trusted & ~jnp.isnan(phi) & (phi < PHI_MIN)
    high = cells & ~trusted & ~jnp.isnan(phi) & (phi > PHI_MAX)
    overflowed = jnp.any(high) | jnp.any(cells & jnp.isnan(phi))
    log_phi = jnp.log(jnp.where(trusted, phi, 1.0))
    new_u = jnp.where(trusted, u + log_phi, s.u)
    known = s.known | trusted
    # a cell's trusted value from this round replaces any bound; failed cells get a bound
    ceiling = jnp.where(low, jnp.minimum(s.ceiling, u + _LOG_MIN), jnp.where(trusted, jnp.inf, s.ceiling))
    floor = jnp.where(high, jnp.maximum(s.floor, u + _LOG_MAX), jnp.where(trusted, -jnp.inf, s.floor))
    all_known = ~jnp.any(cells & ~trusted)
    correction = jnp.where(all_known, jnp.max(jnp.where(cells, jnp.abs(log_phi), 0.0)), jnp.inf)
    depth = jnp.where(overflowed, s.depth / 4.0, jnp.minimum(2.0 * s.depth, MAX_DEPTH))
    return _Round(new_u, known, s.k + 1, correction, depth, ceiling, floor, ~jnp.any(trusted))


def _complete(occ, goal_mask, goal, max_rounds):
    """log(psi) by rescaled solves (module docstring); returns (u, reachable, rounds, status)."""
    free = ~occ
    dist = geodesic_distance(free, goal)
    reach = dist >= 0
    cells = reach & ~goal_mask
    pat = pattern(*occ.shape)
    h, w = occ.shape
    inf = jnp.full((h, w), jnp.inf)
    s0 = _Round(jnp.zeros((h, w)), goal_mask, jnp.int32(0), jnp.float64(jnp.inf),
                jnp.float64(FIRST_DEPTH), inf, -inf, jnp.array(False))

    def cond(s):
        return (s.k < max_rounds) & ~(s.correction < DIRECT_LEVEL) & ~s.failed

    s = jax.lax.while_loop(cond, lambda s: _rescaled_round(s, cells, goal_mask, dist, pat), s0)
    u = jnp.where(cells, s.u, jnp.where(goal_mask, 0.0, -jnp.inf))
    status = jnp.select([s.correction < DIRECT_LEVEL, s.failed], [Status.CONVERGED, Status.NONFINITE],
                        Status.MAX_ITERS).astype(jnp.int32)
    # a cell still unknown at the end has no value that can be trusted
    u = jnp.where(cells & ~s.known, jnp.nan, u)
    return u, reach, s.k, s.correction, status


def solve_one(occupancy, goal, *, form: Formulation, max_rounds: int):
    """The direct solve of one (h, w) map: a dict of the per-map fields of a ``Solution``
    (``potential`` in the formulation's variable; ``iterations`` counts factorizations)."""
    from .core import stuck_mask

    h, w = occupancy.shape
    rows = jax.lax.broadcasted_iota(jnp.int32, (h, w), 0)
    cols = jax.lax.broadcasted_iota(jnp.int32, (h, w), 1)
    goal_mask = (rows == goal[0]) & (cols == goal[1])
    occ = occupancy & ~goal_mask
    if form.never_underflows:
        # "log" and "extended" both hold log(psi) in Solution.potential
        potential, reach, k, correction, status = _complete(occ, goal_mask, goal, max_rounds)
    else:
        field = _linear(occ, goal_mask, form)
        reach = geodesic_distance(~occ, goal) >= 0
        potential = jnp.where(occ, form.wall, field)
        k, correction = jnp.int32(1), jnp.float64(0.0)
        status = jnp.where(jnp.all(jnp.isfinite(field)), Status.CONVERGED, Status.NONFINITE).astype(jnp.int32)
    stuck = stuck_mask(potential, ~occ, reach, goal_mask, form)
    return dict(
        potential=potential,
        occupied=occupancy,
        reachable=reach,
        iterations=k,
        change=correction,
        best_change=correction,
        best_iteration=k,
        status=status,
        stuck_cells=jnp.sum(stuck).astype(jnp.int32),
    )
