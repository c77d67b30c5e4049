"""The direct method: sparse LU factorizations of the 5-point system (KLU, through klujax);
on a (d, h, w) voxel grid the same with the 7-point stencil (``stencil.py``: 2 ndim
neighbours, diagonal 2 ndim; the notes below say 4 for the 2D case).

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
1a. *Diagonal* pivots: the similarity leaves the pivots of elimination in a fixed order
   unchanged, but not the sizes of the entries a pivoting rule compares. KLU uses threshold
   partial pivoting, and where ``u`` is still off by tens of log units a fill entry of the
   Schur complement can dwarf its diagonal, an off-diagonal pivot is taken, the sign
   structure is lost and the solve returns garbage (measured on generated buildings of open
   rooms joined by doors, ``benchmarks/RESULTS.md``: backward errors of order one, or a
   "singular" factor) while a solve with diagonal pivots of the same matrix is accurate to
   rounding.
   So every KLU round is checked: its componentwise backward error
   ``max_i |M phi - b|_i / (|M| |phi| + |b|)_i`` over the cells it trusts (about 1e-15 on a
   sound solve) must stay below ``BACKWARD_LIMIT``. A round that fails the check is solved
   again by KLU with the cautious guess (``_cautious_guess``: no extrapolation, so beyond the
   known cells the matrix is the plain one times a constant), and if that fails too, by
   SuperLU (scipy) with diagonal pivots only, on the host: slower, never pivoting. The next
   round goes back to the extrapolated guess. A map whose factorization KLU reports singular
   (an error the compiled loop cannot catch) is solved again with SuperLU in every round
   (``lu="superlu"``). Each factorization counts in ``Solution.iterations``.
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
   ``DIRECT_LEVEL`` at every reachable cell; or, on a field within float64's range, the
   first round alone. That round solves the plain 5-point system (``u = 0``): symmetric and
   diagonally dominant, so KLU keeps its pivots on the diagonal, and an M-matrix's LU with
   diagonal pivots gives every value, however small, to a small relative error (note 1).
   A further rescaled round changes such a field at rounding level only (measured on shared
   maps, ``benchmarks/RESULTS.md``); ``Solution.change`` is then 0.
   Cells not connected to the goal (enclosed pockets) are identity rows with psi = 0:
   log(psi) = -inf, as the iterative forms give.
4. The unknowns are the free cells of the map (of any map of a batch: one pattern serves the
   batch, a cell occupied in one map is an identity row there). KLU's symbolic analysis (its
   fill-reducing ordering) depends on the pattern only, so it is computed once per pattern on
   the host (``system_for``) and reused by every round and every map and goal of the batch;
   the numeric factorization depends on ``u`` and so on the goal, one per round and map.
5. The solve runs on the map padded with walls, at the high end of each axis, to a bucket
   shape (``lu_shape``, its own ladder: the sweeps' is ``core.bucket_shape``): the compiled
   solve depends on the grid's shape, and its compile (seconds) dwarfs a small map's solve
   (milliseconds), so maps of nearby shapes share one.
   The padding adds wall cells only: the same unknowns in the same order (row-major order is
   kept), the same matrix beside more dummies (``_dummies``), the same values bit for bit.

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
from . import core, stencil
from .core import stuck_mask

#: phi outside [PHI_MIN, PHI_MAX] is not trusted (kept clear of float64's underflow and
#: overflow, where the triangular solves lose their relative accuracy).
PHI_MIN, PHI_MAX = 1e-280, 1e280
#: Converged when every reachable cell's last correction |log phi| is below this: the last
#: factorization was of a scaling within this of the answer, where one LU solve is accurate to
#: rounding (a further round changes the field by about 1e-13; measured in
#: ``benchmarks/RESULTS.md``). A correction of tens of log units still leaves errors of 1e-9.
DIRECT_LEVEL = 1e-6
#: At most this many factorizations per map (``max_iters`` can only lower it).
MAX_ROUNDS = 32
#: A KLU round whose componentwise backward error exceeds this was pivoted off the diagonal
#: (note 1a) and is factorized again; sound solves give about 1e-15, unsound ones 1e-1 and more.
BACKWARD_LIMIT = 1e-10
#: The two LU backends: "klu" (klujax, threshold pivoting, in the compiled program) and
#: "superlu" (scipy on the host through a callback, diagonal pivots only).
LU_BACKENDS = ("klu", "superlu")
#: How far (in log units) the first extrapolated guess may reach beyond the known cells.
FIRST_DEPTH = 4000.0
#: The extrapolation reaches at most this far: the range phi can absorb is about 1290 log
#: units (PHI_MIN to PHI_MAX), so a guess this deep needs its slope right to about 10 %.
MAX_DEPTH = 64000.0
_LOG_MIN, _LOG_MAX = math.log(PHI_MIN), math.log(PHI_MAX)
#: ``lu_shape``: an axis up to this long is padded to the next power of two (1, 2, 4, ...,
#: 32: few buckets for small maps, whose compile is all their cost, and at most twice the
#: cells per axis, so a thin map or a voxel grid of a few floors stays thin), a longer one to
#: the next of eight sizes per octave (m 2^k, 8 <= m <= 16): at most 12.5 % more, in walls.
BUCKET_MIN = 32


def lu_shape(shape) -> tuple:
    """The grid a map of ``shape`` is solved on (note 5): each axis rounded up to a power of
    two up to ``BUCKET_MIN`` (3 -> 4, 13 -> 16, 17 -> 32), above it to m 2^k with
    8 <= m <= 16 (33 -> 36, 100 -> 104, 270 -> 288, 513 -> 576)."""
    def up(n):
        if n <= BUCKET_MIN:
            return 1 << max(n - 1, 0).bit_length()
        step = 1 << (n.bit_length() - 4)
        return -(-n // step) * step

    return tuple(up(int(n)) for n in shape)


def on_lu_grid(occupancy, ndim: int) -> np.ndarray:
    """The host bool array ``occupancy`` (its last ``ndim`` axes a map or voxel grid, any
    leading axes a batch) padded with occupied cells to ``lu_shape`` (note 5)."""
    occupancy = np.asarray(occupancy, bool)
    return core.on_bucket(occupancy, lu_shape(occupancy.shape[-ndim:]))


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


class System(NamedTuple):
    """The sparsity pattern of the 5-point system on a set of cells (the unknowns), as jit
    arguments. Unknown i is grid cell ``cells[i]`` (row-major flat index); its row holds its
    diagonal and its neighbours among the unknowns, in column order, so (rows, cols) is sorted.
    The sizes n and nnz are those of ``padded_size`` (the grid's shape alone): the unknowns
    past the free cells are dummies (``_dummies``), with no cell (``cells`` = the grid's size)."""

    rows: jax.Array     # (nnz,) int32
    cols: jax.Array     # (nnz,) int32
    take: jax.Array     # (nnz,) int32: index into the (h * w * 5) stack of coefficient planes,
                        # then its 1.0 and 0.0 for the dummies
    cells: jax.Array    # (n,) int32
    handle: jax.Array   # () uint64: KLU's symbolic analysis of the pattern


_SYMBOLIC = {}  # pattern key -> (System, klujax.KLUSymbolic): the analyses, kept alive here
_SYMBOLIC_LIMIT = 16


def system_for(unknown: np.ndarray) -> System:
    """The pattern (and its symbolic analysis, computed once and cached) for the bool mask of
    unknown cells, (h, w) or (d, h, w): every cell that is free in some map of a batch.

    Why not the full grid of the map's shape (which would serve every map of that shape):
    walls cut a structured map into rooms joined by narrow doors, small separators that the
    fill-reducing ordering finds only when the walls are not in the pattern. Measured
    (``benchmarks/RESULTS.md``), the free-cell pattern factorizes several times faster.

    The arrays have sizes that depend on the grid's shape only (``padded_size``): the free
    cells' system is completed by dummy unknowns, decoupled from it, so that every map of a
    shape runs the same compiled solve (with sizes taken from the free cells, each new map
    was compiled anew: seconds, for a solve of milliseconds; ``benchmarks/RESULTS.md``,
    section 15).
    """
    unknown = np.ascontiguousarray(np.asarray(unknown, bool))
    key = (unknown.shape, hash(unknown.tobytes()))
    hit = _SYMBOLIC.get(key)
    if hit is not None and np.array_equal(hit[2], unknown):
        return hit[0]
    shape = unknown.shape
    size = unknown.size
    index = np.full(shape, -1, np.int64)
    cells = np.flatnonzero(unknown)
    index.reshape(-1)[cells] = np.arange(len(cells))
    coords = np.unravel_index(cells, shape)
    offsets = stencil.offsets(len(shape))
    rows, cols, take = [], [], []
    for k, off in enumerate(offsets):
        moved = [x + d for x, d in zip(coords, off)]
        inside = np.logical_and.reduce([(x >= 0) & (x < n) for x, n in zip(moved, shape)])
        nb = np.full(len(cells), -1, np.int64)
        nb[inside] = index[tuple(x[inside] for x in moved)]
        ok = nb >= 0
        rows.append(np.flatnonzero(ok))
        cols.append(nb[ok])
        take.append(cells[ok] * len(offsets) + k)
    d_rows, d_cols, d_take = _dummies(shape, len(cells), sum(len(r) for r in rows), size * len(offsets))
    rows, cols, take = (np.concatenate(x + [y]) for x, y in ((rows, d_rows), (cols, d_cols), (take, d_take)))
    order = np.lexsort((cols, rows))
    rows, cols, take = (x[order].astype(np.int32) for x in (rows, cols, take))
    n_cap, _ = padded_size(shape)
    cells = np.concatenate([cells, np.full(n_cap - len(cells), size)])  # dummies: no cell
    klu = _klujax()
    with jax.ensure_compile_time_eval():  # a real handle even when first asked for inside jit
        symbolic = klu.analyze(rows, cols, n_cap)
    system = System(jnp.asarray(rows), jnp.asarray(cols), jnp.asarray(take),
                    jnp.asarray(cells.astype(np.int32)), jnp.asarray(symbolic.raw, jnp.uint64))
    if len(_SYMBOLIC) >= _SYMBOLIC_LIMIT:
        _SYMBOLIC.pop(next(iter(_SYMBOLIC)))
    _SYMBOLIC[key] = (system, symbolic, unknown)
    return system


#: Dummy unknowns beyond the grid's cells (``padded_size``): enough for the band of
#: ``_dummies`` to hold every entry the free cells' system leaves over (2D needs 4, 3D 5).
DUMMY_SLACK = 8


def padded_size(shape) -> tuple:
    """(unknowns, entries) of every system on a grid of ``shape``: the grid's cells plus
    ``DUMMY_SLACK``, and one diagonal per unknown plus both directions of every face-neighbour
    pair of the full grid. The free cells' own system has fewer of each; dummy unknowns
    (``_dummies``) make up the difference."""
    size = math.prod(shape)
    pairs = sum(size // n * (n - 1) for n in shape)
    n_cap = size + DUMMY_SLACK
    return n_cap, n_cap + 2 * pairs


def _dummies(shape, n, nnz, base):
    """The pattern of the dummy unknowns n, n + 1, ... that complete a system of ``n``
    unknowns and ``nnz`` entries to ``padded_size(shape)``: each dummy has its diagonal
    (value 1: ``take`` = ``base``, the index of the 1.0 appended to the coefficients) and the
    entries left over go in symmetric pairs (value 0: ``take`` = ``base + 1``) between dummies
    i and i + d, d = 1, 2, ... in turn: a band of at most 2 ndim + 1 diagonals, factorized at
    almost no cost and without fill beyond the band. The dummies touch no free cell, so the
    free cells' block of the matrix, and its solution, are those of the free cells' system.

    Why the band fits: every face-neighbour pair of the full grid that is not a pair of
    unknowns has a non-unknown cell among its ends, so the pairs left over are at most
    2 ndim times the cells that are not unknowns, and the band of 2 ndim + 1 diagonals on
    that many dummies plus ``DUMMY_SLACK`` holds them."""
    n_cap, nnz_cap = padded_size(shape)
    count = n_cap - n
    left = (nnz_cap - nnz - count) // 2  # the real entries are n diagonals + pairs: even
    lo, hi = [], []
    d = 1
    while left > 0:
        if d >= count:  # pragma: no cover - excluded by the count above
            raise AssertionError(f"the dummy band cannot hold {left} more pairs")
        i = np.arange(min(left, count - d))
        lo.append(i)
        hi.append(i + d)
        left -= len(i)
        d += 1
    lo = np.concatenate(lo) if lo else np.zeros(0, np.int64)
    hi = np.concatenate(hi) if hi else np.zeros(0, np.int64)
    diag = np.arange(count)
    rows = n + np.concatenate([diag, lo, hi])
    cols = n + np.concatenate([diag, hi, lo])
    take = np.concatenate([np.full(count, base), np.full(2 * len(lo), base + 1)])
    return rows, cols, take


def pattern_size(system: System, shape) -> tuple:
    """(unknowns, entries) of the free cells' own system inside ``system`` on a grid of
    ``shape``, without the dummies of ``padded_size``."""
    size = math.prod(shape)
    return (int(np.sum(np.asarray(system.cells) < size)),
            int(np.sum(np.asarray(system.take) < size * len(stencil.offsets(len(shape))))))


def _superlu_host(rows, cols, values, b, real):
    """SuperLU with diagonal pivots only (``diag_pivot_thresh=0``: the diagonal is taken
    whenever it is nonzero, and an M-matrix's pivots are positive) and a symmetric
    fill-reducing ordering of the symmetric pattern, on the ``real`` unknowns (the cells')
    alone; the dummies (``_dummies``) are 0. Unlike KLU's ordering (computed once, on the
    cells' pattern), SuperLU's would see the dummies, whose number depends on the grid's
    padded shape, and order the cells differently: the values would change at rounding
    level with the bucket (note 5)."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    real = np.asarray(real, bool)
    rows, cols = np.asarray(rows), np.asarray(cols)
    index = np.cumsum(real) - 1                   # an unknown's place among the real ones
    keep = real[rows] & real[cols]                # the dummies touch no cell (``_dummies``)
    m = int(real.sum())
    a = sp.csc_matrix((np.asarray(values)[keep], (index[rows[keep]], index[cols[keep]])), shape=(m, m))
    try:
        lu = splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    except RuntimeError as e:  # a zero pivot: named, so that the caller can tell it apart
        raise RuntimeError(f"superlu factorization failed: {e}") from e
    x = np.zeros(b.shape[0], np.float64)
    x[real] = lu.solve(np.asarray(b, np.float64)[real])
    return x


def _lu_solve(planes, rhs, system: System, lu: str = "klu"):
    """Solve the stencil's system with coefficient planes (5, h, w) or (7, d, h, w) (entry
    towards each offset of ``stencil.offsets``) and right-hand side (h, w) or (d, h, w) on
    the unknowns of ``system``: one numeric
    factorization with the system's symbolic analysis (KLU), or one with diagonal pivots
    (SuperLU, note 1a), and the triangular solves. Cells that are not unknowns come back 0."""
    n = system.cells.shape[0]
    # the dummies' entries (``_dummies``): a 1 on their diagonal, 0 between them; no cell
    coefficients = jnp.concatenate([jnp.moveaxis(planes, 0, -1).reshape(-1), jnp.array([1.0, 0.0])])
    values = coefficients[system.take]
    b = jnp.take(rhs.reshape(-1), system.cells, mode="fill", fill_value=0.0)
    if lu == "superlu":
        x = jax.pure_callback(_superlu_host, jax.ShapeDtypeStruct((n,), jnp.float64),
                              system.rows, system.cols, values, b, system.cells < rhs.size,
                              vmap_method="sequential")
    else:
        # The primitive itself, not klujax.solve_with_symbol: that wrapper sorts the pattern
        # on every call (constant-folded at compile time for seconds on a large map);
        # ``system_for`` sorts it once. Shapes: values (1, nnz), right-hand side (1, n, 1);
        # under vmap klujax's batching rule stacks the maps.
        x = _klujax().solve_with_symbol_f64.bind(system.rows, system.cols, values[None, :],
                                                  b.reshape(1, n, 1), system.handle)
    return jnp.zeros(rhs.size, x.dtype).at[system.cells].set(x.reshape(n), mode="drop").reshape(rhs.shape)


def _backward_error(planes, rhs, phi, cells):
    """The componentwise backward error ``max |M phi - b|_i / (|M| |phi| + |b|)_i`` of a
    solve of the 5-point system (coefficient planes ``planes``), over the cells whose value
    and neighbours' values lie in the trusted range (near underflow the relative error of a
    value is not that of the solve)."""
    acc = jnp.zeros_like(phi)
    mag = jnp.abs(rhs)
    for plane, off in zip(planes, stencil.offsets(phi.ndim)):
        x = stencil.shift(phi, off, 0.0)
        acc = acc + plane * x
        mag = mag + jnp.abs(plane * x)
    inside = (phi >= PHI_MIN) & (phi <= PHI_MAX)
    ok = cells & inside
    for off in stencil.neighbours(phi.ndim):
        ok = ok & (stencil.shift(inside, off, True) | ~stencil.shift(cells, off, False))
    return jnp.max(jnp.where(ok, jnp.abs(acc - rhs) / jnp.where(mag > 0, mag, 1.0), 0.0))


# ---------------------------------------------------------------- geodesic distance


def geodesic_distance(free, goal):
    """Steps from the goal to every cell through free 4-neighbours, -1 where unreachable.

    A breadth-first search on the host (scipy.sparse.csgraph) through ``jax.pure_callback``:
    a search in JAX needs one loop step per cell of the longest path, 10^5 on a large maze.
    """
    out = jax.ShapeDtypeStruct(free.shape, jnp.int32)
    return jax.pure_callback(stencil.bfs_host, out, free, goal, vmap_method="sequential")


# ---------------------------------------------------------------- the solves


def _linear(occ, goal_mask, form: Formulation, system: System, lu: str):
    """One solve of the linear system in the formulation's own values ("paper", "flipped")."""
    free = ~(occ | goal_mask)
    fixed_value = jnp.where(goal_mask, form.goal, form.wall)
    planes, rhs = [], jnp.zeros(occ.shape, jnp.float64)
    degree = 2.0 * occ.ndim  # 4 neighbours on a map, 6 in a voxel grid
    for off in stencil.offsets(occ.ndim):
        if not any(off):
            planes.append(jnp.where(free, degree, 1.0))
            continue
        nb_free = stencil.shift(free, off, False)
        planes.append(jnp.where(free & nb_free, -1.0, 0.0))
        # a fixed neighbour (or the wall outside the map) moves to the right-hand side
        nb_value = stencil.shift(fixed_value, off, form.wall)
        rhs = rhs + jnp.where(free & ~nb_free, nb_value, 0.0)
    rhs = jnp.where(free, rhs, fixed_value)
    return _lu_solve(jnp.stack(planes), rhs, system, lu)


class _Round(NamedTuple):
    u: jax.Array          # (h, w) estimate of log(psi) on reachable free cells, 0 elsewhere
    known: jax.Array      # (h, w) bool: u came from a trusted solve
    k: jax.Array          # factorizations done
    correction: jax.Array # max |log phi| of the last round over reachable cells (inf: some unknown)
    depth: jax.Array      # extrapolation reach (log units)
    ceiling: jax.Array    # (h, w) upper bound on log(psi) proven by underflow (inf: none)
    floor: jax.Array      # (h, w) lower bound proven by overflow (-inf: none)
    failed: jax.Array     # the last round gave no trusted cell at all
    unsound: jax.Array    # the last round failed the backward-error check with both LUs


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


def _cautious_guess(s: _Round, cells):
    """Known values kept, every unknown cell at the deepest known value (below its proven
    ceiling): no extrapolation. Beyond the known cells the rescaled matrix is then the plain
    5-point matrix times a constant, whose pivots KLU keeps on the diagonal; ``phi``
    underflows there, and the cells wait for the next round (about 640 log units further)."""
    known = s.known & cells
    u_f = jnp.min(jnp.where(known, s.u, jnp.inf))
    u_f = jnp.where(jnp.any(known), u_f, 0.0)
    return jnp.where(known, s.u, jnp.where(cells, jnp.minimum(u_f, s.ceiling), 0.0))


def _rescaled_system(u, cells, goal_mask):
    """Coefficient planes and right-hand side of ``(D^-1 A D) phi = D^-1 b``, D = diag(exp(u))."""
    planes = []
    for off in stencil.offsets(u.ndim):
        if not any(off):
            planes.append(jnp.where(cells, 2.0 * u.ndim, 1.0))
            continue
        nb_cells = stencil.shift(cells, off, False)
        # |u_j - u_i| <= 700 always holds for guesses that are linear in the distance; the
        # clip only keeps a broken guess from turning the matrix into inf and NaN
        diff = jnp.clip(stencil.shift(u, off, 0.0) - u, -700.0, 700.0)
        planes.append(jnp.where(cells & nb_cells, -jnp.exp(diff), 0.0))
    goal_nb = sum(stencil.shift(goal_mask, off, False).astype(jnp.float64)
                  for off in stencil.neighbours(u.ndim))
    # exp(-u) overflows for u < -709: but a cell next to the goal has u >= log(1/4)
    rhs = jnp.where(cells, goal_nb * jnp.exp(-jnp.maximum(u, -700.0)), jnp.where(goal_mask, 1.0, 0.0))
    return jnp.stack(planes), rhs


def _rescaled_round(s: _Round, cells, goal_mask, dist, system: System, lu: str) -> _Round:
    def attempt(u, backend):
        planes, rhs = _rescaled_system(u, cells, goal_mask)
        phi = _lu_solve(planes, rhs, system, backend)
        return phi, _backward_error(planes, rhs, phi, cells)

    def keep(u, phi, error):
        return lambda _: (u, phi, error)

    u = _guess(s, dist, cells)
    phi, error = attempt(u, lu)
    factorizations = s.k + 1
    if lu == "klu":
        # note 1a: a spoiled KLU solve is done again by KLU on the cautious guess, and if
        # that is spoiled too, by SuperLU with diagonal pivots
        for rescue in ("cautious", "superlu"):
            bad = ~(error <= BACKWARD_LIMIT)

            def again(_, rescue=rescue, u=u):
                v = _cautious_guess(s, cells) if rescue == "cautious" else u
                return (v,) + attempt(v, "klu" if rescue == "cautious" else "superlu")

            u, phi, error = jax.lax.cond(bad, again, keep(u, phi, error), None)
            factorizations = factorizations + bad.astype(jnp.int32)
    unsound = ~(error <= BACKWARD_LIMIT)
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
    # note 3: the first round solves the plain system (u = 0), whose solve needs no check
    # round when it reaches every cell
    correction = jnp.where(all_known & (s.k == 0), 0.0, correction)
    depth = jnp.where(overflowed, s.depth / 4.0, jnp.minimum(2.0 * s.depth, MAX_DEPTH))
    new = _Round(new_u, known, factorizations, correction, depth, ceiling, floor, ~jnp.any(trusted),
                 jnp.array(False))
    # an unsound round teaches nothing: its values and bounds are dropped, and the solve ends
    return jax.tree.map(lambda a, b: jnp.where(unsound, a, b),
                        s._replace(k=factorizations, unsound=jnp.array(True)), new)


def _complete(occ, goal_mask, goal, system, max_rounds, lu):
    """log(psi) by rescaled solves (module docstring); returns (u, reachable, rounds, status)."""
    free = ~occ
    dist = geodesic_distance(free, goal)
    reach = dist >= 0
    cells = reach & ~goal_mask
    inf = jnp.full(occ.shape, jnp.inf)
    s0 = _Round(jnp.zeros(occ.shape), goal_mask, jnp.int32(0), jnp.float64(jnp.inf),
                jnp.float64(FIRST_DEPTH), inf, -inf, jnp.array(False), jnp.array(False))

    def cond(s):
        return (s.k < max_rounds) & ~(s.correction < DIRECT_LEVEL) & ~s.failed & ~s.unsound

    s = jax.lax.while_loop(cond, lambda s: _rescaled_round(s, cells, goal_mask, dist, system, lu), s0)
    u = jnp.where(cells, s.u, jnp.where(goal_mask, 0.0, -jnp.inf))
    status = jnp.select([s.correction < DIRECT_LEVEL, s.failed | s.unsound],
                        [Status.CONVERGED, Status.NONFINITE], Status.MAX_ITERS).astype(jnp.int32)
    # a cell still unknown at the end has no value that can be trusted
    u = jnp.where(cells & ~s.known, jnp.nan, u)
    return u, reach, s.k, s.correction, status


def solve_one(occupancy, goal, system: System, max_rounds=MAX_ROUNDS, *, form: Formulation,
              lu: str = "klu"):
    """The direct solve of one (h, w) map or (d, h, w) voxel grid: a dict of the per-map fields of a ``Solution``
    (``potential`` in the formulation's variable; ``iterations`` counts factorizations, at
    most ``max_rounds``, an int or a traced int32).
    ``lu``: "klu" (a round that fails the check of note 1a is solved again, by KLU on the
    cautious guess, then by SuperLU) or "superlu" (every round). Not vmapped: the rescues
    are ``lax.cond``s, which under vmap would run every branch."""
    if lu not in LU_BACKENDS:
        raise ValueError(f"lu must be one of {LU_BACKENDS}, got {lu!r}")
    goal_mask = stencil.at(occupancy.shape, goal)
    occ = occupancy & ~goal_mask
    if form.never_underflows:
        # "log" and "extended" both hold log(psi) in Solution.potential
        potential, reach, k, correction, status = _complete(occ, goal_mask, goal, system, max_rounds, lu)
    else:
        # A itself: symmetric, diagonally dominant, so KLU's threshold pivoting keeps the
        # diagonal (checked against spsolve in the tests)
        field = _linear(occ, goal_mask, form, system, lu)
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
