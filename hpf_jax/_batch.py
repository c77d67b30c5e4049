"""How a batch of maps is swept: a pool of ``width`` slots, each map in a slot until it stops,
then the next map in its place.

Why not one vmapped loop over the whole batch: a vmapped ``while_loop`` sweeps every map until
the slowest is done (a finished map is frozen by a select, but its sweep is still computed),
and a batch whose state does not fit in the cache streams from memory on every sweep. Both
made a batch cost more than its maps solved one by one on the CPU (``benchmarks/RESULTS.md``).
In the pool a map leaves its slot at the end of the chunk in which it stops. On the CPU the
pool has one slot (``default_width``): each map is swept to its stop in one call, then the
next.

The result of every map is the same, bit for bit, as when it is solved alone: a map's sweeps
do not depend on its slot mates (vmap is elementwise over maps), and the chunks end on
multiples of the stopping test's interval, so the tests fall on the same sweeps.
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

def default_width(n_maps: int) -> int:
    """Slots for a batch of ``n_maps`` maps: on an accelerator all maps at once (its
    throughput needs wide batches); on the CPU one. Measured on the CPU
    (``benchmarks/RESULTS.md``, sections 10c and 15): maps swept side by side in one vmapped
    loop cost no less per map than alone on two cores, and a pool of 4 or 7 slots, refilled
    chunk by chunk, cost 1.4-1.7x the same 64 x 64 maps one by one, one slot 0.7-1.1x."""
    if jax.default_backend() != "cpu":
        return n_maps
    return 1


def unbatched(fn, in_axes):
    """``jax.vmap(fn, in_axes)`` for a batch of one, without vmap: ``fn`` on the one item, the
    arguments mapped by ``in_axes`` (0; None: shared) losing their leading axis and the
    results gaining one (reshapes, free inside a jit). A vmapped loop at batch size one took
    about twice as long to compile (``benchmarks/RESULTS.md``), for the same results bit for bit."""
    def call(*args):
        inner = [a if axis is None else jax.tree.map(lambda x: x[0], a) for a, axis in zip(args, in_axes)]
        return jax.tree.map(lambda x: x[None], fn(*inner))

    return call


@jax.jit
def _take(tree, idx):
    """The maps ``idx`` of a batched pytree (compiled once per slot count)."""
    return jax.tree.map(lambda x: x[idx], tree)


@functools.partial(jax.jit, donate_argnums=0)
def _load(slots, source, idx, mask):
    """``slots`` with slot j replaced by map ``idx[j]`` of ``source`` where ``mask[j]``."""
    def one(s, x):
        m = mask.reshape(mask.shape + (1,) * (s.ndim - 1))
        return jnp.where(m, x[idx], s)

    return jax.tree.map(one, slots, source)


@functools.partial(jax.jit, donate_argnums=0)
def _store(result, slots, idx, mask):
    """``result`` with map ``idx[j]`` set to slot j where ``mask[j]`` (the others dropped)."""
    where = jnp.where(mask, idx, result.k.shape[0])
    return jax.tree.map(lambda r, s: r.at[where].set(s, mode="drop"), result, slots)


def run_to(fns, state, problem, omega, tol, patience, limit, max_iters: int):
    """``fns["run"]`` to ``limit`` (per map), then the pieces that go on from it
    (``go_on``). Returns (the state, per map whether it is finished: stopped by the rule or
    at ``max_iters``)."""
    def stopped(s):  # by the rule, not by a sweep limit
        return np.asarray(fns["done"](s, omega, tol, patience, jnp.int32(np.iinfo(np.int32).max)))

    state = fns["run"](state, problem, omega, tol, patience, limit)
    state, done = go_on(fns, state, (problem, omega, tol, patience, limit), stopped, limit)
    return state, done | (np.asarray(state.k) >= max_iters)


def go_on(fns, state, args, stopped, limit):
    """After a loop piece ``fns["run"]`` (2D or 3D): ``fns["cells"]``, the loop that holds
    each cell's own exponent, from where ``run`` handed a map over to it (``core.loop``'s
    ``hold``); then ``fns["tail"]`` for the fewer than ``check_every`` sweeps left before a
    limit that is not a whole number of stretches away (its ``tail``). Each is called, and
    so compiled, only when some map needs it, as ``fns[name](state, *args)``.
    ``stopped(state)``: per map whether the rule stopped it; ``limit``: the sweep limit, per
    map or one. Returns (the state, ``stopped`` of it)."""
    if np.any(np.asarray(state.handover)):
        state = fns["cells"](state, *args)
    done = stopped(state)
    if np.any(~done & (np.asarray(state.k) < np.asarray(limit))):
        state = fns["tail"](state, *args)
        done = stopped(state)
    return state, done


def run_pool(fns, problem, omega, tol, patience, max_iters: int, check_every: int, width: int, report=None):
    """Sweep every map of the batched ``problem`` to its stop; the stacked final carries.

    ``fns`` are the vmapped pieces of ``_solve._compiled`` (``init``, ``run`` and ``tail``
    with a per-map sweep limit (``run_to``), ``done``); ``omega`` has one value per map. ``report(k, change)`` (or None)
    is called after each chunk with the most sweeps done and the largest change of the maps
    still running."""
    n = int(problem.goal.shape[0])
    width = max(1, min(int(width), n))
    omega = jnp.broadcast_to(jnp.asarray(omega, jnp.float64), (n,))
    result = fns["init"](problem)                     # every map's start, then its end
    slot_map = np.arange(width)                       # the map in each slot
    stored = np.zeros(n, bool)
    pending = width                                   # the next map to load
    idx = jnp.asarray(slot_map, jnp.int32)
    state, sub_problem, sub_omega = _take((result, problem, omega), idx)
    chunk = first_chunk(check_every)
    while True:
        # Short chunks serve two ends: a progress report, and refills, where a slot whose map
        # stopped idles until the chunk ends (with one slot, no map waits on another's).
        # Otherwise a chunk runs to the end: each chunk re-enters the loop (measured: chunks
        # made one slot a tenth slower).
        refilling = width > 1 and pending < n
        if report is None and not refilling:
            chunk = max_iters
        k = np.asarray(state.k)
        limit = jnp.asarray(np.minimum(k.astype(np.int64) + chunk, max_iters), jnp.int32)
        t0 = time.perf_counter()
        state, finished = run_to(fns, state, sub_problem, sub_omega, tol, patience, limit, max_iters)
        dt = time.perf_counter() - t0
        if report is not None:
            live = ~finished
            change = np.asarray(state.change)
            report(int(np.max(np.asarray(state.k))), float(np.max(change[live] if live.any() else change)))
        new = finished & ~stored[slot_map]
        if new.any():
            result = _store(result, state, jnp.asarray(slot_map, jnp.int32), jnp.asarray(new))
            stored[slot_map[new]] = True
        if stored.all():
            break
        refill = np.zeros(width, bool)
        for j in np.flatnonzero(finished):
            if pending < n:
                slot_map[j], refill[j], pending = pending, True, pending + 1
        if refill.any():
            state, sub_problem, sub_omega = _load((state, sub_problem, sub_omega), (result, problem, omega),
                                                  jnp.asarray(slot_map, jnp.int32), jnp.asarray(refill))
        chunk = next_chunk(chunk, dt, check_every)
        if width > 1 and pending < n:
            # While maps wait for a slot, a chunk is at most an eighth of the sweeps the maps
            # done so far took (64 before the first is done), so a slot idles that long at most.
            done_k = np.asarray(result.k)[stored]
            cap = max(first_chunk(check_every), int(np.median(done_k)) // 8 if done_k.size else 0)
            chunk = min(chunk, -(-cap // check_every) * check_every)
    return result


def first_chunk(check_every: int) -> int:
    """The first chunk of a loop run in chunks: 64 sweeps, a whole number of test intervals
    (so the tests fall on the same sweeps as in one run, and the result is the same)."""
    return -(-64 // check_every) * check_every


def next_chunk(chunk: int, seconds: float, check_every: int) -> int:
    """The next chunk: about half a second of sweeps at the last chunk's pace, at least 16
    sweeps, a whole number of test intervals."""
    chunk = int(min(max(chunk * 0.5 / max(seconds, 1e-3), 16), 1 << 20))
    return -(-chunk // check_every) * check_every
