"""Gradient-descent path search on a solved field (the paper's section 6), in JAX.

From the start, step to the best of the 4 (or 8) neighbours while it is strictly better than
the current cell, until the goal. "Better" is the formulation's own order (``sol.form``):
lower for "paper", higher for "flipped", "log" and "extended", so callers never need to know which.

One path is a ``lax.while_loop`` writing cells into a fixed-size buffer of ``max_steps + 1``
rows (padded with -1); it is vmapped over many starts on one map, and over the maps of a
batched Solution. The compiled functions are cached per static arguments.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import itertools
import math
import sys

import jax
import jax.numpy as jnp
import numpy as np

from .. import sharding
from .._cells import as_cells, check_cells
from ..formulations import better
from ..solvers.settings import check_integer

__all__ = ["PathStatus", "Path", "trace", "stuck_mask", "validate_starts"]


class PathStatus(enum.IntEnum):
    """How one traced path ended."""

    REACHED = 0
    STUCK = 1
    UNREACHABLE = 2
    MAX_STEPS = 3

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    PathStatus.REACHED: "Reached the goal.",
    PathStatus.STUCK: (
        "Stuck: no neighbour is strictly better than the current cell: a flat region where the "
        "field underflowed (the paper formulation far from the goal: use the default formulation='extended', "
        "or 'log'; 'flipped' underflows on long mazes), or a local optimum of a field that has not converged (check the solve's "
        "status and stuck_cells)."
    ),
    PathStatus.UNREACHABLE: (
        "Unreachable: the start is not connected to the goal through free cells "
        "(it lies in an enclosed pocket), so no path exists; no step was taken."
    ),
    PathStatus.MAX_STEPS: (
        "The step limit was reached before the goal: raise max_steps."
    ),
}

_RUNNING = -1
_ORTHO = ((-1, 0), (1, 0), (0, -1), (0, 1))
_DIAG = ((-1, -1), (-1, 1), (1, -1), (1, 1))


# ---------------------------------------------------------------- the result


@dataclasses.dataclass(frozen=True, eq=False)
class Path:
    """Traced path(s).

    ``shape`` is ``()`` for one path, ``(K,)`` for K starts, ``(B,)`` or ``(B, K)`` for a batch.

    Arrays (numpy):

    - ``buffer``: (*shape, max_steps + 1, 2) int32 cells (row, col), padded with -1.
    - ``lengths``: (*shape,) number of valid cells in ``buffer`` (steps + 1; 1 when no step).
    - ``codes``: (*shape,) ``PathStatus`` codes.

    ``connectivity`` is 4 or 8; ``resolution`` metres per cell or None.
    """

    buffer: np.ndarray
    lengths: np.ndarray
    codes: np.ndarray
    connectivity: int = 4
    resolution: float | None = None

    # -- shape / indexing
    @property
    def shape(self) -> tuple:
        return tuple(np.shape(self.codes))

    @property
    def single(self) -> bool:
        return self.shape == ()

    def __len__(self) -> int:
        if self.single:
            raise TypeError("a single Path has no length: use len(path.cells) for its cells")
        return self.shape[0]

    def __getitem__(self, i) -> "Path":
        if self.single:
            raise TypeError("a single Path cannot be indexed: use path.cells")
        return dataclasses.replace(self, buffer=self.buffer[i], lengths=self.lengths[i], codes=self.codes[i])

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    # -- per path values
    @property
    def cells(self) -> np.ndarray:
        """The (n, 2) int64 cells of one path: first the start, last the goal when reached.
        A Path of many paths has no single answer: ``all_cells`` lists them, ``path[i]``
        is one of them."""
        if not self.single:
            raise TypeError(f"a Path of shape {self.shape} holds many paths: use path.all_cells "
                            "(a flat list) or path[i].cells")
        return self.buffer[: int(self.lengths)].astype(np.int64)

    @property
    def all_cells(self) -> list:
        """The (n, 2) cells of every path, flattened in row-major order (as ``statuses``)."""
        n = self.buffer.shape[-2]
        flat, lengths = np.reshape(self.buffer, (-1, n, self.buffer.shape[-1])), np.ravel(self.lengths)
        return [flat[i, : int(lengths[i])].astype(np.int64) for i in range(len(lengths))]

    @property
    def status(self) -> PathStatus:
        """The ``PathStatus`` of one path. Of many: ``statuses`` (a flat list) or ``codes``
        (an int array of the Path's shape)."""
        if not self.single:
            raise TypeError(f"a Path of shape {self.shape} has many statuses: use path.statuses "
                            "(a flat list), path.codes (an array) or path[i].status")
        return PathStatus(int(self.codes))

    @property
    def statuses(self) -> list:
        """The ``PathStatus`` of every path, flattened in row-major order."""
        return [PathStatus(int(c)) for c in np.ravel(self.codes)]

    @property
    def message(self) -> str:
        if self.single:
            return self.status.message
        return "\n".join(f"path {i}: {s.name}" for i, s in enumerate(self.statuses))

    @property
    def reached(self):
        r = np.asarray(self.codes) == PathStatus.REACHED
        return bool(r) if self.single else r

    @property
    def steps(self):
        """Number of moves (cells - 1)."""
        s = np.asarray(self.lengths) - 1
        return int(s) if self.single else s

    @property
    def length_cells(self):
        """Length in cell units: the number of steps with 4-connectivity; with 8 the
        Euclidean length (a diagonal step counts sqrt(2))."""
        n = self.buffer.shape[-2]
        valid = np.arange(n)[None, :] < np.reshape(self.lengths, (-1, 1))
        b = np.reshape(self.buffer, (-1, n, self.buffer.shape[-1])).astype(np.float64)
        d = np.diff(b, axis=1)
        seg = np.sqrt(np.sum(d * d, axis=-1)) * (valid[:, 1:])
        out = np.reshape(seg.sum(axis=1), self.shape)
        return float(out) if self.single else out

    @property
    def length_m(self):
        """Length in metres when a resolution is known, else None."""
        if self.resolution is None:
            return None
        return self.length_cells * self.resolution

    def __repr__(self) -> str:
        if self.single:
            return (f"Path(status={self.status.name}, cells={int(self.lengths)}, "
                    f"length_cells={self.length_cells:.4g}, connectivity={self.connectivity})")
        names = [s.name for s in self.statuses]
        summary = ", ".join(f"{n} x{names.count(n)}" for n in dict.fromkeys(names))
        return f"Path(shape={self.shape}, status=[{summary}], connectivity={self.connectivity})"


# ---------------------------------------------------------------- the JAX kernel


def _steps(ndim: int, connectivity: int):
    """The moves of a descent and, per move, the cells it must not cut through: (K, ndim)
    offsets and (K, S, ndim) sub-moves (all-zero where a move has fewer than S). A move
    changes 1 to ndim coordinates by one; connectivity 2 ndim allows the face moves only, 8
    (2D) and 26 (3D) every move. A move along several axes needs every cell it brushes free:
    each sub-move that keeps a nonempty proper subset of its changes (2D: both orthogonal
    cells beside a diagonal step; 3D: the three face and three edge cells beside a corner
    step)."""
    if ndim == 2:
        moves = list(_ORTHO) + (list(_DIAG) if connectivity == 8 else [])
    else:
        moves = [o for o in itertools.product((-1, 0, 1), repeat=ndim) if any(o)]
        moves.sort(key=lambda o: (sum(map(abs, o)), o))  # face moves first
        if connectivity == 2 * ndim:
            moves = [o for o in moves if sum(map(abs, o)) == 1]
    subs = []
    for m in moves:
        axes = [a for a in range(ndim) if m[a]]
        subs.append([tuple(m[a] if a in keep else 0 for a in range(ndim))
                     for r in range(1, len(axes)) for keep in itertools.combinations(axes, r)])
    width = max(1, max(len(x) for x in subs))
    subs = [x + [(0,) * ndim] * (width - len(x)) for x in subs]
    return jnp.asarray(moves, jnp.int32), jnp.asarray(subs, jnp.int32)


def _walker(potential, free, goal, *, connectivity, descend):
    """One step of the descent on one map: ``step(pos)`` -> (the best free neighbour of
    ``pos``, whether it is strictly better, whether ``pos`` is the goal)."""
    shape = potential.shape
    ndim = len(shape)
    offs, subs = _steps(ndim, connectivity)
    worst = jnp.inf if descend else -jnp.inf
    goal = goal.astype(jnp.int32)
    upper = jnp.asarray(shape, jnp.int32) - 1

    def free_at(cells):
        inside = jnp.all((cells >= 0) & (cells <= upper), axis=-1)
        c = jnp.clip(cells, 0, upper)
        return inside & free[tuple(c[..., a] for a in range(ndim))]

    def step(pos):
        nbs = pos[None, :] + offs
        # a move must not cut a corner: every cell it brushes free (``_steps``)
        ok = free_at(nbs) & jnp.all(free_at(pos[None, None, :] + subs), axis=-1)
        nbc = jnp.clip(nbs, 0, upper)
        vals = jnp.where(ok, potential[tuple(nbc[:, a] for a in range(ndim))], worst)
        k = jnp.argmin(vals) if descend else jnp.argmax(vals)
        improves = ok[k] & better(vals[k], potential[tuple(pos)], descend)
        return nbs[k], improves, jnp.all(pos == goal)

    return step


def _walk(potential, free, reachable, goal, start, *, max_steps, connectivity, descend):
    """One path's descent to its end, without recording it: (steps taken, its status)."""
    step = _walker(potential, free, goal, connectivity=connectivity, descend=descend)
    start = start.astype(jnp.int32)
    status0 = jnp.where(reachable[tuple(start)], _RUNNING, PathStatus.UNREACHABLE).astype(jnp.int32)

    def body(state):
        i, pos, _ = state
        new_pos, improves, at_goal = step(pos)
        # the goal, then a dead end (STUCK: more steps would not help), then the limit
        status = jnp.where(
            at_goal, PathStatus.REACHED,
            jnp.where(~improves, PathStatus.STUCK,
                      jnp.where(i >= max_steps, PathStatus.MAX_STEPS, _RUNNING))).astype(jnp.int32)
        move = status == _RUNNING
        return i + move.astype(jnp.int32), jnp.where(move, new_pos, pos), status

    i, _, status = jax.lax.while_loop(lambda s: s[2] == _RUNNING, body, (jnp.int32(0), start, status0))
    return i, status


def _record(potential, free, goal, start, steps, longest, *, max_steps, connectivity, descend):
    """The cells of one path of ``steps`` steps (``_walk``), replayed: a buffer of
    ``max_steps + 1`` cells, -1 after its end. ``longest``, the most steps of any path traced
    with it, is the one trip count of all (not per path)."""
    step = _walker(potential, free, goal, connectivity=connectivity, descend=descend)
    start = start.astype(jnp.int32)
    buf = jnp.full((max_steps + 1, start.shape[0]), -1, jnp.int32).at[0].set(start)

    def body(t, state):
        pos, buf = state
        move = t < steps
        pos = jnp.where(move, step(pos)[0], pos)
        return pos, buf.at[t + 1].set(jnp.where(move, pos, -1))

    return jax.lax.fori_loop(0, longest, body, (start, buf))[1]


@functools.lru_cache(maxsize=None)
def _compiled(max_steps: int, connectivity: int, descend: bool, mode: str):
    """mode: "one" (one start), "many" (K starts, one map), "batch1" ((B,) maps, one start
    each), "batchK" ((B, K) starts).

    Two passes, because of how a vmapped ``while_loop`` runs: each path's loop ends on its
    own step, so its carry is frozen by a select over all of it at every step, and a carried
    buffer of ``max_steps + 1`` cells made a step cost the whole buffer (16 starts took 170
    times one start's time on a 512 x 512 map, ``benchmarks/RESULTS.md``, section 15). So
    the first pass walks every path to its end carrying its position only (``_walk``); the
    second replays them in one loop of as many steps as the longest took, whose trip count
    is the same for every path, writing each step's cells in place (``_record``)."""
    kw = dict(max_steps=max_steps, connectivity=connectivity, descend=descend)
    walk = functools.partial(_walk, **kw)
    record = functools.partial(_record, **kw)
    if mode in ("many", "batchK"):
        walk = jax.vmap(walk, in_axes=(None, None, None, None, 0))
        record = jax.vmap(record, in_axes=(None, None, None, 0, 0, None))
    if mode in ("batch1", "batchK"):
        walk = jax.vmap(walk, in_axes=(0, 0, 0, 0, 0))
        record = jax.vmap(record, in_axes=(0, 0, 0, 0, 0, None))

    def trace_all(potential, free, reachable, goal, starts):
        steps, status = walk(potential, free, reachable, goal, starts)
        buf = record(potential, free, goal, starts, steps, jnp.max(steps))
        return buf, steps + 1, status

    return jax.jit(trace_all)


# ---------------------------------------------------------------- input checks


def validate_starts(starts, occupied, *, name="start", batched=False):
    """Check integer (row, col) starts against the (H, W) or (B, H, W) occupancy.

    Raises a ValueError naming the first bad start and why. Returns an int64 numpy array:
    for a batch, (B, 2) or (B, K, 2), one (row, col) given for every map broadcast to (B, 2).
    """
    s = as_cells(starts, name)
    if s.size == 0:
        raise ValueError(f"no {name} given: an empty array of shape {s.shape}")
    if batched:
        b = occupied.shape[0]
        if s.shape == (2,):
            s = np.broadcast_to(s, (b, 2))
        if s.ndim not in (2, 3) or s.shape[0] != b:
            raise ValueError(f"a batch of {b} maps needs {name}s of shape (2,), ({b}, 2) or ({b}, K, 2), "
                             f"got {s.shape}")
    elif s.ndim > 2:
        raise ValueError(f"{name}s for a single map must have shape (2,) or (K, 2), got {s.shape}")
    check_cells(s, occupied, name=name, batched=batched)
    return s


def check_max_steps(max_steps, occupied, ndim: int = 2) -> int:
    """The step limit of a trace on ``occupied``, its last ``ndim`` axes a grid (any leading
    axes a batch): ``default_max_steps`` for None; else an integer >= 0, kept to at most the
    grid's cells (a path that steps to strictly better cells never visits one twice, so a
    longer buffer would hold only padding)."""
    cells = int(np.prod(occupied.shape[-ndim:]))
    if max_steps is None:
        return default_max_steps(int((~occupied).reshape(-1, cells).sum(axis=1).max()), cells)
    return min(check_integer(max_steps, "max_steps", 0, sys.maxsize), cells)


def check_resolution(resolution):
    """``resolution`` (metres per cell) as a float, or None; a ValueError unless positive and
    finite."""
    if resolution is None:
        return None
    try:
        value = float(resolution)
    except (TypeError, ValueError):
        value = float("nan")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"resolution must be a positive number (metres per cell), got {resolution!r}")
    return value


def check_map_solution(sol, what: str) -> None:
    """A TypeError unless ``sol`` is a 2D map's Solution (or a batch of maps)."""
    if not all(hasattr(sol, k) for k in ("goal", "potential", "occupied", "batched")):
        raise TypeError(f"{what} takes a Solution (from hpf_jax.solve), got {type(sol).__name__}")
    if np.shape(sol.goal)[-1:] != (2,):
        hint = ("; a voxel grid's Solution goes to hpf_jax.voxels (voxels.trace, voxels.streamline)"
                if np.shape(sol.goal)[-1:] == (3,) else "")
        raise TypeError(f"{what} takes the Solution of a 2D map (goal (row, col)), got goal shape "
                        f"{np.shape(sol.goal)}{hint}")


def trace_inputs(start, occupied, *, batched, connectivity, max_steps, resolution):
    """The checked arguments of ``trace``, all checked before anything is solved or traced
    (``plan`` calls it before its solve): (starts, mode, max_steps, resolution)."""
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity!r}")
    s = validate_starts(start, occupied, batched=batched)
    mode = ("batch1" if s.ndim == 2 else "batchK") if batched else ("one" if s.ndim == 1 else "many")
    return s, mode, check_max_steps(max_steps, occupied), check_resolution(resolution)


# ---------------------------------------------------------------- entry point


def default_max_steps(free_cells: int, cells: int) -> int:
    """The default step limit: the number of free cells (a strictly monotone path never takes
    more steps) rounded up to a power of two, at most the grid's ``cells``. The limit sizes
    the path buffer, so it is compiled in: the free count itself would compile the trace
    anew for every map; rounded, the maps of a grid shape share one or two programs."""
    free_cells = max(int(free_cells), 1)
    return max(min(1 << (free_cells - 1).bit_length(), int(cells)), free_cells)


def trace(sol, start=None, *, starts=None, connectivity: int = 4, max_steps: int | None = None,
          resolution: float | None = None, devices=None) -> Path:
    """Gradient-descent path(s) from ``start`` to the goal of a solved field.

    Args:
      sol: a ``Solution`` (single map or batched).
      start: (row, col), or (K, 2) starts; for a batched Solution (B, 2) (one start per map),
        (B, K, 2), or one (row, col) for every map. ``starts=`` is an alias.
      connectivity: 4 (the paper's descent, the default here) or 8 (diagonal steps too, never
        cutting a corner: the default of ``plan``, so pass 8 for the path ``plan`` gives).
      max_steps: step limit per path (default: ``default_max_steps``, at least the number of
        free cells, which a strictly monotone path can never exceed; a larger limit is kept
        to the grid's cells). Each path holds a buffer of ``max_steps + 1`` cells.
      resolution: metres per cell, to get ``Path.length_m``.
      devices: for a batched Solution, split the maps over devices as ``hpf.solve`` does
        (``hpf_jax.sharding``); None follows the sharding of ``sol.potential``.

    Returns:
      a ``Path``; ``path.cells``, ``path.status``, ``path.reached``.

    Raises:
      ValueError: a start outside the grid or on an occupied cell, or bad options.
    """
    if (start is None) == (starts is None):
        raise ValueError("give exactly one of start=(row, col) or starts=(K, 2) array")
    check_map_solution(sol, "trace")
    batched = sol.batched
    s, mode, max_steps, resolution = trace_inputs(start if start is not None else starts, np.asarray(sol.occupied),
                                                  batched=batched, connectivity=connectivity,
                                                  max_steps=max_steps, resolution=resolution)
    fn = _compiled(max_steps, connectivity, bool(sol.form.descend), mode)
    potential = jnp.asarray(sol.potential)
    free = ~jnp.asarray(sol.occupied)
    args = (potential, free, jnp.asarray(sol.reachable), jnp.asarray(sol.goal), jnp.asarray(s, jnp.int32))
    plan = sharding.plan_for(potential, devices) if batched else None
    if plan is not None:
        fn = plan.wrap(fn, (1, 1, 1, 1, 1))
        args = plan.place(*args)
    buf, lengths, codes = fn(*args)
    if plan is not None:
        buf, lengths, codes = plan.unpad((buf, lengths, codes))
    return Path(buffer=np.asarray(buf), lengths=np.asarray(lengths), codes=np.asarray(codes),
                connectivity=connectivity, resolution=resolution)


# ---------------------------------------------------------------- helpers


def stuck_mask(sol) -> np.ndarray:
    """(H, W) bool: reachable free cells other than the goal with no strictly better free
    4-neighbour (where 4-connected descent stops); the cells ``Solution.stuck_cells`` counts.
    Single-map Solution."""
    from ..solvers.core import stuck_mask as _stuck_mask

    check_map_solution(sol, "stuck_mask")
    if sol.batched:
        raise TypeError("stuck_mask takes a single-map Solution: index a batched one first")
    occupied = jnp.asarray(sol.occupied)
    rows, cols = jnp.indices(occupied.shape)
    goal_mask = (rows == sol.goal[0]) & (cols == sol.goal[1])
    return np.asarray(_stuck_mask(jnp.asarray(sol.potential), ~occupied, jnp.asarray(sol.reachable), goal_mask, sol.form))
