"""The solve of one map as four pure functions (vmapped and jitted by ``hpf_jax.solve``):

``make_problem`` builds the Dirichlet problem once (a ``Problem`` pytree), ``init`` the loop
carry, ``run`` advances the ``lax.while_loop`` up to a sweep limit (so a caller can run it in
chunks and show progress without changing the result), and ``finish`` decides the status
once, after the loop, and measures the field's completeness.

Stopping rule, tested every ``check_every`` sweeps (``run``): (1) ``change < tol``:
CONVERGED. (2) No *record* (a change a quarter below the last record, ``RECORD_DROP``) for a
window of ``patience`` sweeps, or ``k / WINDOW_SHARE`` when longer, and the smallest change at
rounding level (below ``floor_level``): ROUNDING_FLOOR; above it, STAGNATED once the whole
second half of the run brought no new smallest change (see ``stalled``). For omega > 1 the
max-norm change in float64 never falls below about 1.4e-15; it cycles at a few ulps for ever, so (1) alone
would never end. (3) ``max_iters`` sweeps: MAX_ITERS. (4) A NaN change: NONFINITE.
A solve that stalls above rounding level goes on with omega brought nearer 1 before it is
called STAGNATED (``backed_off``).
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..formulations import FLIPPED, ZERO_EXPONENT, Formulation, share_tile_exponent
from ..status import Status
from . import lattice, methods, stencil
from .table import get_method

#: A stall counts as "rounding floor" when the smallest change is below this level. Linear SOR
#: with 0 < omega < 2 converges in exact arithmetic, so a stall of the linear forms is
#: rounding: a few ulps (2.2e-16 each) for the paper's absolute change (``FLOOR_LEVEL``). In
#: the relative forms rounding is amplified more the closer omega is to 2, because the field
#: is tiny beside its neighbours' differences (``RELATIVE_FLOOR_LEVEL``): the smallest relative
#: changes measured on complete fields (0 stuck cells) lie between about 1e-13 and 2e-10 for
#: omega from 1.85 to 1.96, while a real stagnation (omega too close to 2, or an undamped
#: one-cell corridor) stalls at 1e-7 or above (``benchmarks/RESULTS.md``).
FLOOR_LEVEL = 1e-10
RELATIVE_FLOOR_LEVEL = 1e-8
#: A record is a change below the last record by this factor. Why not any new smallest
#: change: at the floor the change is rounding noise, and a noisy sequence keeps setting new
#: minima by a hair, so "no new minimum for ``patience`` sweeps" came hundreds of sweeps
#: after the floor was reached (room1, extended SOR: floor at sweep 2,428, stop at 2,628).
#: A drop by a quarter is what steady convergence gives within a few tests even on the
#: slowest map measured (the authors' room: a decade in about 300 sweeps near its floor),
#: and what noise rarely does.
RECORD_DROP = 1.25
#: The floor's window grows with the run: at least ``k / WINDOW_SHARE`` sweeps without a
#: record, so a slow map (whose change falls a decade in hundreds of sweeps) is not
#: mistaken for one at its floor. Windows of k / 30 and shorter stopped SOR on the
#: authors' room at a change of 1e-9, 10^5 above its floor (recorded histories, replayed).
WINDOW_SHARE = 40
#: Stagnation needs at least this many times ``patience`` sweeps without a record.
STAGNATION_PATIENCE = 4
#: ``loop`` with ``settled``: the exponents are held for up to this many tested stretches
#: (64 sweeps at ``check_every`` 8), or until a mantissa reaches ``HELD_RANGE``. Measured on
#: room1 (SOR, extended): renormalising and recomputing the scale factors costs about ten
#: flipped sweeps, so renormalising every stretch of 8 made a sweep 3.7 flipped sweeps, and
#: every 40 sweeps 2.7.
HELD_STRETCHES = 8
HELD_RANGE = 2.0 ** 512
#: ... or until a nonzero mantissa falls below ``HELD_FLOOR``: the held arithmetic is exact
#: (the flipped form's, scaled by powers of two) while every value stays in float64's normal
#: range, above 2 ** -1022.
HELD_FLOOR = 2.0 ** -960
#: The hold with one exponent per 4 x 4 tile (``tile_align``) is taken where every
#: nonzero mantissa, brought to its tile's largest exponent, is at least ``TILE_RANGE``; else
#: each cell keeps its own exponent for that renormalisation's stretches. 2 ** 64 above
#: ``HELD_FLOOR``, so a value would have to fall by that much in one renormalisation's
#: sweeps to end it early. Measured, on real maps the spread of binary exponents inside a
#: tile of a complete field reached 1,111 (a 512 x 512 Moving AI maze, at four goals of eight)
#: and was 4 to 578 on the others (``benchmarks/RESULTS.md``).
TILE_RANGE = HELD_FLOOR * 2.0 ** 64
#: ... and, around a tile with free cells still at 0 (``formulations.share_tile_exponent``),
#: where its exponent lies at most ``FRONT_RANGE[0]`` above the smallest of the tiles that
#: values can come from in one stretch (``front_bounds``) and at most ``FRONT_RANGE[1]`` below
#: the largest: what arrives, at least 2 ** -200 of the smallest (the weights of a few dozen
#: updates) and at most 2 ** 200 above the largest, is then above ``TILE_RANGE`` and below
#: 2 ** 1000 at its tile's exponent.
FRONT_RANGE = (696.0, 800.0)


def front_speed(points: bool, extent: int) -> int:
    """How far values can travel in one sweep, in cells along an axis: one for each point
    pass (red, black; ``points``: the method has them) and a group's largest extent along
    an axis (0 for a point method) for each group pass (colour 0, 1)."""
    return (2 if points else 0) + 2 * extent


def front_reach(speed: int, check_every: int, tile: int) -> int:
    """The tiles of side ``tile`` that values travelling ``speed`` cells a sweep
    (``front_speed``) can cross in a stretch of ``check_every`` sweeps, and one more for
    where they start within their tile."""
    return -(-speed * check_every // tile) + 1


#: ``backed_off``: a solve that stalls goes on from its last field with omega brought
#: nearer 1, omega <- 1 + OMEGA_BACKOFF (omega - 1), at most BACKOFFS times (1.7 -> 1.49 ->
#: 1.343 -> 1.24). Why: in 3D, SOR at the default omega 1.7 stagnated on a generated 128^3
#: building (the relative change stuck for half the run, 22,723 voxels stuck) and block SOR
#: of pairs on a 64^3 one, and both reached the rounding floor at omega 1.5-1.6
#: (``benchmarks/RESULTS.md``); a smaller omega keeps rounding from outgrowing the tiny far
#: values. In 2D the block methods stagnated at omega 1.85 on the Moving AI maze512-16-0
#: in the complete forms, with the relative change near 2 (values changing sign), and reached
#: the floor at 1.7. The sweeps done are kept: the field is already near the solution.
OMEGA_BACKOFF = 0.7
BACKOFFS = 3


def floor_level(form: Formulation) -> float:
    """The rounding-floor level of a formulation's change (see ``FLOOR_LEVEL``)."""
    return RELATIVE_FLOOR_LEVEL if form.relative_change else FLOOR_LEVEL


def pad_shape(h, w):
    """The solver's grid: at least one row and one column more than the map, rounded up to a
    multiple of the 4 x 4 tile (``lattice.py``)."""
    return -(-(h + 1) // lattice.T) * lattice.T, -(-(w + 1) // lattice.T) * lattice.T


#: ``bucket_shape``: a map axis whose solver grid (``pad_shape``) is at most this long is
#: solved on a grid of the next power of two (4, 8, 16, 32, 64), the map grown with walls at
#: its high end. Why: a compiled loop serves one grid shape, its compile takes seconds
#: (2-10 s for one method and formulation) and a small map's sweeps milliseconds, so maps of
#: nearby sizes should share one compile. The walls change nothing: the map's cells keep
#: their coordinates, their colours and groups (both fixed by the coordinates from the
#: origin), their neighbours and so their arithmetic, so the field, the sweeps and the
#: status are those of the exact grid bit for bit. Above the limit a map's sweeps cost more
#: than the padding would save, and larger maps keep their exact grid.
BUCKET_LIMIT = 64


def bucket_shape(shape, padded=None, limit=None) -> tuple:
    """The map shape a map of ``shape`` is solved on (``BUCKET_LIMIT``): each axis whose
    solver grid ``padded(shape)`` (default ``pad_shape``, 2D) is at most ``limit`` long is
    grown to one less than that grid's next power of two, so its solver grid is the power of
    two (13 -> 15: grid 16; 16 -> 31: grid 32; 64 -> 64: grid 68, above the limit)."""
    shape = tuple(int(n) for n in shape)
    grid = pad_shape(*shape) if padded is None else padded(shape)
    limit = BUCKET_LIMIT if limit is None else limit
    return tuple((1 << (p - 1).bit_length()) - 1 if p <= limit else n for n, p in zip(shape, grid))


def on_bucket(occupancy, shape):
    """``occupancy`` (its last ``len(shape)`` axes a map or voxel grid, leading axes a batch)
    padded with occupied cells at the high end of each axis to ``shape``; a JAX array stays
    on its devices (and keeps a split of its leading axis)."""
    now = occupancy.shape[-len(shape):]
    if tuple(now) == tuple(shape):
        return occupancy
    pad = [(0, 0)] * (occupancy.ndim - len(shape)) + [(0, b - n) for n, b in zip(now, shape)]
    xp = jnp if isinstance(occupancy, jax.Array) else np
    return xp.pad(occupancy, pad, constant_values=True)


def off_bucket(x, shape):
    """The inverse of ``on_bucket`` for a result: ``x`` (its last ``len(shape)`` axes a
    bucket grid, leading axes a batch or channels) cropped to the map's ``shape``."""
    return x[(Ellipsis,) + tuple(slice(0, int(n)) for n in shape)]


def fixed_cells(occupancy, goal):
    """The occupied cells on the solver's padded grid, and the goal mask there.

    The map keeps its own coordinates: cell (r, c) of the map is cell (r, c) of the padded grid,
    and the padding (at least one row below and one column to the right) is occupied. That
    padding is the Dirichlet frame of all four sides: the sub-lattice shifts of ``lattice.at``
    wrap around, so the row above row 0 is the last padded row, and the column left of column
    0 the last padded column, both walls. Cells on the map's own edge are therefore ordinary
    cells, free when the map says so, and a map whose edge is already occupied solves exactly
    as before (same cells, same groups, same arithmetic).
    """
    h, w = occupancy.shape
    hp, wp = pad_shape(h, w)
    occ = jnp.pad(occupancy, ((0, hp - h), (0, wp - w)), constant_values=True)
    rows = jax.lax.broadcasted_iota(jnp.int32, (hp, wp), 0)
    cols = jax.lax.broadcasted_iota(jnp.int32, (hp, wp), 1)
    goal_mask = (rows == goal[0]) & (cols == goal[1])
    return occ, goal_mask


class Problem(NamedTuple):
    """One map's Dirichlet problem on the solver's padded grid, built once by
    ``make_problem`` and read by every step of the solve (a pytree: a batch of problems is a
    Problem of stacked arrays). Method-agnostic: a method's masks are its view of ``free``."""

    occupancy: jax.Array  # (h, w) bool: the map as given (its shape crops the result)
    goal: jax.Array       # (2,) int32
    occupied: jax.Array   # (hp, wp) bool: the map's walls and the padding frame
    goal_mask: jax.Array  # (hp, wp) bool
    reachable: jax.Array  # (hp, wp) bool: cells 4-connected to the goal through free cells

    @property
    def free(self):
        """The unknowns: cells neither occupied nor the goal."""
        return ~(self.occupied | self.goal_mask)


def make_problem(occupancy, goal, reach=None) -> Problem:
    """The ``Problem`` of an (h, w) map (True = occupied) and its goal cell. ``reach``: its
    reachable cells on the padded grid where already known (``reachable_host``); None: found
    here by the flood fill of ``reachable``, so that the function stays pure JAX."""
    goal = jnp.asarray(goal, jnp.int32)
    occ, goal_mask = fixed_cells(occupancy, goal)
    if reach is None:
        reach = reachable(~occ, goal_mask)
    return Problem(jnp.asarray(occupancy, bool), goal, occ, goal_mask, jnp.asarray(reach, bool))


class Carry(NamedTuple):
    """The ``lax.while_loop`` state of one map."""

    phi: tuple            # the 16 sub-lattices of the formulation's state
    k: jax.Array          # sweeps done
    change: jax.Array     # the last tested sweep's max-norm change
    best: jax.Array       # the smallest change since the last arrival ...
    best_k: jax.Array     # ... and the sweep that first reached it
    history: jax.Array    # the change of the first len(history) sweeps (NaN after the end)
    moving: jax.Array     # the last tested sweeps had arrivals (``formulations``)
    #: The change at the last *record*: a drop below the previous record by ``RECORD_DROP``
    #: (or an arrival) ...
    record: jax.Array
    record_k: jax.Array   # ... and its sweep; the stall is counted from here
    #: times omega was brought nearer 1 after a stall (``backed_off``): the sweeps run at
    #: ``omega_after(omega, backoffs)``. In the carry, so that a loop run in chunks goes on
    #: at the omega it had.
    backoffs: jax.Array
    #: sweeps run with the exponents held (``loop``'s ``settled``: the extended formulation's
    #: cheap stretches); 0 in every other formulation and where the loop never held them
    held: jax.Array
    #: a test has found no arrivals: the front of nonzero values has reached every cell it
    #: can (``loop``; in the carry, so that a solve run in chunks or handed over keeps it)
    passed: jax.Array
    #: the loop stopped to hand the solve over to another compiled loop (``loop``'s ``hold``):
    #: its values need each cell's own held exponent (or, in that loop, its front has not
    #: passed: a map that was not handed over is handed back)
    handover: jax.Array


def start(phi, history: int) -> Carry:
    """The carry before the first sweep (``history``: sweeps to record)."""
    inf = jnp.array(jnp.inf, jnp.float64)
    zero = jnp.int32(0)
    return Carry(phi, zero, inf, inf, zero, jnp.full((history,), jnp.nan, jnp.float64), jnp.array(True),
                 inf, zero, zero, zero, jnp.array(False), jnp.array(False))


def advance(c: Carry, new, k, change, moving) -> Carry:
    """The carry after a tested sweep: ``new`` the field, ``k`` the sweeps done, ``change``
    that sweep's max-norm change, ``moving`` whether cells arrived since the last test. The
    bookkeeping of the stopping rule, shared by the 2D and the 3D loops."""
    record, record_k = c.record, c.record_k
    rec = (change < record / RECORD_DROP) | moving
    low = (change < c.best) | moving
    hist = c.history
    if hist.shape[0]:
        hist = hist.at[k - 1].set(change, mode="drop")
    return Carry(new, k, change, jnp.where(low, change, c.best), jnp.where(low, k, c.best_k), hist, moving,
                 jnp.where(rec, change, record), jnp.where(rec, k, record_k), c.backoffs, c.held, c.passed,
                 c.handover)


#: ``stop_reason`` of a loop that has not stopped yet.
RUNNING = -1


def init(problem: Problem, form: Formulation, history: int) -> Carry:
    """The Dirichlet problem's starting field and the loop carry."""
    values = jnp.where(problem.occupied, form.wall,
                       jnp.where(problem.goal_mask, form.goal, form.init)).astype(jnp.float64)
    return start(lattice.split(form.encode(values)), history)


def stop_reason(c: Carry, tol, patience, max_iters, form: Formulation):
    """Why the loop stops: a ``Status`` code, or ``RUNNING``. The one statement of the stopping
    rule (module docstring), read by the loop's condition, by ``done`` and by the final status."""
    floor, stuck = stalled(c, patience, form)
    return jnp.select(
        [jnp.isnan(c.change), (c.change < tol) & ~c.moving, floor, stuck, c.k >= max_iters],
        [Status.NONFINITE, Status.CONVERGED, Status.ROUNDING_FLOOR, Status.STAGNATED, Status.MAX_ITERS],
        RUNNING,
    ).astype(jnp.int32)


def run(state: Carry, problem: Problem, omega, tol, patience, limit, *, method: str, form: Formulation,
        damp_walls: bool, check_every: int = 1, tail: bool = True, hold: str = "any") -> Carry:
    """Sweep until a stop condition holds or ``limit`` sweeps are done in all (``loop``;
    ``tail=False``: to the last whole stretch of ``check_every`` sweeps before ``limit``;
    ``hold``: the held sweeps compiled, and a handover where others are needed), with omega
    brought nearer 1 where the solve stalls (``backed_off``). ``omega``: the omega the solve
    started with; the carry's ``backoffs`` says how far it has been brought down."""
    meth = get_method(method)
    masks = methods.make_masks(lattice.split(problem.free), meth, lattice.split(problem.goal_mask))
    open_ = methods.open_cells(problem.free) if damp_walls else None
    links = stencil.tile_links(lattice.split(problem.free | problem.goal_mask), lattice.T, 2)

    def run_at(c, om, give_up):
        unit = stencil.unit_of(om)
        omegas = methods.damped_omega(open_, om) if damp_walls else methods.uniform_omega(om, masks.free[0].shape, unit)
        settled = None
        if hasattr(form, "settle"):
            points, extent = not meth.full, max(meth.group) if meth.blocks else 0
            reach = front_reach(front_speed(points, extent), check_every, lattice.T)
            steps = front_steps(points, meth.blocks, check_every)
            settled = held_sweeps(lambda m, e: tile_align(m, e, unit, masks.free, reach, 2, links, steps),
                                  lambda e: methods.tile_scales(e[0], meth),
                                  lambda e: methods.scales(e, masks, meth),
                                  lambda m, e: methods.align(m, e, meth, masks),
                                  lambda fs: methods.sweeps(lambda x, probe: methods.framed_sweep(
                                      x, masks, meth, FLIPPED, omegas, fs, unit, probe)))
        return loop(c, methods.sweeps(lambda phi, probe: methods.framed_sweep(phi, masks, meth, form, omegas,
                                                                              unit=unit, probe=probe)),
                    tol, patience, limit, form=form, check_every=check_every, settled=settled, give_up=give_up,
                    tail=tail, hold=hold)

    return backed_off(state, run_at, omega, tol, patience, limit, form=form)


def omega_after(omega, backoffs):
    """``omega`` brought nearer 1 ``backoffs`` times (``OMEGA_BACKOFF``): the omega of a solve's
    sweeps after that many back-offs (``backed_off``)."""
    return jax.lax.fori_loop(0, backoffs, lambda i, om: 1.0 + OMEGA_BACKOFF * (om - 1.0),
                             jnp.asarray(omega, jnp.float64))


def backed_off(state: Carry, run_at, omega, tol, patience, limit, *, form: Formulation) -> Carry:
    """``run_at(state, omega, give_up)`` (a loop to its stop, such as ``loop``), run again with
    a smaller omega while it stalls (``OMEGA_BACKOFF``, from an omega above 1 only, at most
    ``BACKOFFS`` times). While a back-off is left, a run gives up as soon as it is ``stalling`` (no new
    smallest change for ``STAGNATION_PATIENCE`` x ``patience`` sweeps above the rounding
    level), without waiting for stagnation's half of the run; the last run stops by the
    stopping rule alone. The rule's records restart with each omega; the sweep count and
    ``limit`` go on.

    ``omega`` is the solve's first omega, a traced scalar (the loop is compiled once); the
    carry counts the back-offs done (``Carry.backoffs``), so a solve run in chunks (calls
    with a growing ``limit``, ``hpf_jax._batch``) goes on where the last chunk left it and
    does the same sweeps as one call: the first run of a call goes on at the carry's omega,
    and a stall found at a chunk's end (``limit``) backs off at the start of the next call,
    before its first sweep (``done`` calls such a solve unfinished). At the solve's own
    sweep limit nothing is left to back off for: a solve that stagnates there is STAGNATED.
    A run that stopped to hand the solve over (``Carry.handover``) is not backed off: the
    loop it is handed to (this function again, whose first run clears the flag) goes on
    from the same state, and backs off there if it must."""

    left = lambda c: backoff_left(c, omega)  # noqa: E731

    def again(s):
        c, first = s
        reason = stop_reason(c, tol, patience, limit, form)
        # stopped STAGNATED short of the limit, or given up (still running by the rule) at a stall
        stuck = ((reason == Status.STAGNATED) & (c.k < limit)) | ((reason == RUNNING) & stalling(c, patience, form))
        return first | (stuck & left(c) & ~c.handover)

    def body(s):
        c, first = s
        later = ~first
        inf = jnp.array(jnp.inf, jnp.float64)
        c = c._replace(best=jnp.where(later, inf, c.best), best_k=jnp.where(later, c.k, c.best_k),
                       record=jnp.where(later, inf, c.record), record_k=jnp.where(later, c.k, c.record_k),
                       backoffs=c.backoffs + later.astype(jnp.int32))
        more = left(c)  # a back-off left after this run: give up at the first stall
        return run_at(c, omega_after(omega, c.backoffs), lambda cc: more & stalling(cc, patience, form)), \
            jnp.array(False)

    omega = jnp.asarray(omega, jnp.float64)
    c, _ = jax.lax.while_loop(again, body, (state._replace(handover=jnp.array(False)), jnp.array(True)))
    return c


def backoff_left(c: Carry, omega):
    """Whether a solve started at ``omega`` may still back off (``backed_off``): fewer than
    ``BACKOFFS`` done, from an omega above 1."""
    return (c.backoffs < BACKOFFS) & (jnp.asarray(omega) > 1.0)


def arrivals(form: Formulation, since, after):
    """Whether cells arrived (``form.arrived``) in a stretch, from its start ``since`` to its
    end ``after``; False for the forms that do not track them."""
    if not form.relative_change:
        return jnp.array(False)
    return functools.reduce(jnp.logical_or, [jnp.any(form.arrived(o, n)) for o, n in zip(since, after)])


def stretch(sweep, phi, n: int, form: Formulation, framed: bool = False, scratch=None):
    """``n`` sweeps from ``phi``: (the field after them, the max-norm change of the last,
    ``form.change``). ``sweep(phi, probe)``: one sweep, measuring its own change where
    ``probe`` holds (``methods.sweep``). A ``lattice.Framed`` sweep runs on framed state:
    ``phi`` is framed already where ``framed`` holds (a loop of stretches frames its state
    once, ``loop``), else the stretch frames it and takes the frame off at its end. The
    change of framed states is that of their insides: the sweeps keep the frames as they
    were (``stencil.reframed``), and every form's change of a value to itself is 0.
    ``scratch``
    (framed, with a linear form): a state whose buffers the stretch may write over
    (``_last_two``); the stretch then returns the state before its last sweep as well, the
    next stretch's scratch.

    Two ways, by ``form.measured_in_sweep``: the loop of ``n - 1`` bare sweeps, then one more
    copy of the sweep and the change from the fields before and after it; or, for a sweep
    that is dear to compile, one loop of ``n`` sweeps of one copy, the last measured by the
    sweep itself (``stencil.pass_change``). Measured on room1 (270 x 330), the second takes
    one of the extended sweep's two copies out of the compiled loop, 2-17 % of its compile
    time; for a cheap sweep (the linear forms', the held one) it made XLA copy the field
    into the loop's carry every sweep, as the compiled program shows (the old values stay
    live until measured), where the first writes in place (``benchmarks/RESULTS.md``,
    section 16)."""
    if isinstance(sweep, lattice.Framed):
        step = sweep.step
        x = phi if framed else sweep.enter(phi)
        if form.measured_in_sweep:
            out, change = _measured(step, x, n)
        else:
            before, out = _last_two(lambda y: step(y, None), x, n, x if scratch is None else scratch)
            change = stencil.largest_change(form, before, out)
            if scratch is not None:
                return out, change, before
        if scratch is not None:
            return out, change, scratch
        return (out if framed else sweep.leave(out)), change
    if form.measured_in_sweep:
        return _measured(sweep, phi, n)
    before = jax.lax.fori_loop(0, n - 1, lambda i, p: sweep(p, None), phi) if n > 1 else phi
    after = sweep(before, None)
    change = stencil.largest_change(form, before, after)
    return after, change


def _measured(sweep, phi, n: int):
    """``n`` sweeps in one loop of one copy of ``sweep``, the last measuring its own change
    (``stretch``'s way for a sweep dear to compile): (the field, that change)."""
    if n == 1:
        return sweep(phi, True)
    return jax.lax.fori_loop(0, n, lambda i, pc: sweep(pc[0], i == n - 1), (phi, jnp.zeros((), jnp.float64)))


def _last_two(step, x, n: int, scratch):
    """The states after ``n - 1`` and ``n`` steps from x, two steps a loop iteration, the
    first written over ``scratch`` (a state of x's shapes that is not needed any more).

    Why two: a pass computed in one kernel (``stencil.in_one_kernel``) writes new buffers,
    and where a sweep writes each sub-lattice once (the point methods, the full-block ones)
    a loop of one sweep had XLA copy every sub-lattice back into the loop's carry after
    each sweep. In a loop of two, each writes into the buffers of the state two steps back:
    no copies. The loop carries both states, so the last two come out of it, the sweep
    compiled twice, as in a loop of ``n - 1`` sweeps and one more (three times for an odd
    ``n``). A ``scratch`` that is x itself costs one copy of x at the loop's start."""
    if n == 1:
        return x, step(x)
    if n % 2:
        x = step(x)

    def pair(i, states):
        y = step(states[1])
        return y, step(y)

    return jax.lax.fori_loop(0, n // 2, pair, (scratch, x))


def loop(state: Carry, sweep, tol, patience, limit, *, form: Formulation, check_every: int = 1,
         settled=None, give_up=None, tail: bool = True, hold: str = "any") -> Carry:
    """The ``lax.while_loop`` of ``sweep`` to its stop, shared by the 2D and the 3D solvers.
    ``sweep(phi, probe)``: one sweep of ``Carry.phi`` (a tuple of arrays in any dimension),
    returning (the new phi, its max-norm change where ``probe`` holds), as ``stretch`` asks.

    The stopping test runs every ``check_every`` sweeps (on the sweep counts that are
    multiples of it, and on every sweep of a last stretch shorter than ``check_every`` before
    ``limit``); the sweeps between are bare. The test is the max-norm change of the tested
    sweep, so CONVERGED means the same as with a test every sweep; a solve just ends up to
    ``check_every - 1`` sweeps later. Why: the test reads both the old and the new field and
    reduces over all of it: measured on a 330 x 270 room in the paper form, a test cost
    about 1.4 bare point SOR sweeps beside the sweep it tests (``benchmarks/RESULTS.md``,
    section 20). Arrivals (``Carry.moving``) are counted over all the sweeps since the last
    test, so a front that moves is never missed between tests.

    ``settled``, where given (the extended formulation, ``held_sweeps``), takes over the
    stretches of ``check_every`` > 1 sweeps (but the last sweeps before ``limit``): the
    state is renormalised into mantissas and exponents (``form.settle``), and ``settled``
    gives the state held at one exponent per tile, whether its values fit that, and a
    function running sweeps with the exponents held (the same values at a fraction of the
    cost). Where they do not fit, each cell's own exponent is held once the front of nonzero
    values has reached every cell it can (the first test without arrivals), and ``sweep``
    runs a stretch before that. Up to ``HELD_STRETCHES`` stretches share one
    renormalisation; a cell that arrives (or leaves 0) ends the share.

    ``give_up(c)``, where given, ends the loop early as well (``backed_off``).

    ``hold`` (with ``settled``): which held sweeps the loop holds. "any": all of them, one
    compiled loop. "tiles": the tiled ones and the stretches of ``sweep`` before the front
    has passed; where the tiles do not fit after it, the loop stops with the solve handed
    over (``Carry.handover``). "cells": each cell's own exponent, for a solve handed over
    (the front has passed; a map that was not handed over is handed back). A solve runs
    "tiles", and "cells" from where that stops, until its next chunk (``hpf_jax._batch.run_to``),
    so "cells" is compiled only when some solve needs it, and is out of the compile of
    every solve whose tiles fit once the front has passed: most maps
    (``benchmarks/RESULTS.md``). Every way's values are the extended sweeps' bit for bit,
    so the fields, the stopping tests and the sweeps are the same as in one loop.

    ``tail=False`` (with ``check_every`` > 1): the loop ends at the last whole stretch before
    ``limit``, still running if fewer than ``check_every`` sweeps are left; the same loop with
    ``check_every=1`` runs those last sweeps, the same sweeps as ``tail=True`` would. That
    last piece is a loop of its own, with a copy of the sweep, that only a solve reaching
    its ``max_iters`` runs: compiled apart, only when needed (``hpf_jax._batch.run_to``), it
    is out of every other solve's compile (about 40 % of a loop's compile time,
    ``benchmarks/RESULTS.md``).
    """

    if hold not in ("any", "tiles", "cells"):
        raise ValueError(f"hold must be 'any', 'tiles' or 'cells', not {hold!r}")

    def running(c):
        going = (stop_reason(c, tol, patience, limit, form) == RUNNING) & ~c.handover
        return going if give_up is None else going & ~give_up(c)

    def tested(n):
        """A stretch of ``n`` sweeps, then the test."""

        def body(c):
            new, change = stretch(sweep, c.phi, n, form)
            return advance(c, new, c.k + n, change, arrivals(form, c.phi, new))

        return body

    def framed_loop(cond, n, c):
        """``lax.while_loop(cond, tested(n), c)``; where the sweep runs framed
        (``lattice.Framed``), with the carry's state framed for the whole loop (one frame and
        one unframe, not one a stretch) and a scratch state beside it (``stretch``)."""
        if not isinstance(sweep, lattice.Framed):
            return jax.lax.while_loop(cond, tested(n), c)

        def body(cs):
            c, scratch = cs
            new, change, scratch = stretch(sweep, c.phi, n, form, True, scratch)
            return advance(c, new, c.k + n, change, arrivals(form, c.phi, new)), scratch

        framed = sweep.enter(c.phi)
        c, _ = jax.lax.while_loop(lambda cs: cond(cs[0]), body, (c._replace(phi=framed), framed))
        return c._replace(phi=sweep.leave(c.phi))

    # A static stretch length: measured, a ``fori_loop`` with a traced trip count (one body
    # for the stretches and the last sweeps) made a 32^3 flipped SOR sweep 3.4x slower.
    main = lambda c: running(c) & (c.k <= limit - check_every)  # noqa: E731

    def held_share(e0, m, e, held):
        """Up to ``HELD_STRETCHES`` stretches from the held state (m, e) (``settled``; e0 the
        exponents before it), then the state is renormalised: its mantissas stay far inside
        float64's range in between (``HELD_RANGE``, ``HELD_FLOOR``)."""

        def run_share(c):
            def body(ic):
                cc, i, _, scratch = ic
                # the mantissas share their exponents: the flipped form's change and arrivals
                after, change, scratch = held(cc.phi, check_every, scratch)
                big = functools.reduce(jnp.maximum, [jnp.max(jnp.abs(x)) for x in after])
                small = functools.reduce(jnp.minimum, [jnp.min(jnp.where(x == 0, 1.0, jnp.abs(x))) for x in after])
                nxt = advance(cc, after, cc.k + check_every, change, arrivals(FLIPPED, cc.phi, after))
                return (nxt._replace(held=cc.held + check_every), i + 1,
                        ~((big < HELD_RANGE) & (small >= HELD_FLOOR)), scratch)

            def more(ic):
                cc, i, out, _ = ic
                return main(cc) & (i < HELD_STRETCHES) & ~out & ((i == 0) | ~cc.moving)

            framed = held.enter(m)
            scratch = framed if held.framed else ()
            cc, _, _, _ = jax.lax.while_loop(more, body, (c._replace(phi=framed), jnp.int32(0), jnp.array(False),
                                                          scratch))
            cc = cc._replace(phi=held.leave(cc.phi))
            if e is e0:
                return cc._replace(phi=tuple(jnp.stack([x, y]) for x, y in zip(cc.phi, e)))
            # each cell's own exponent again, and 0 with the one it had, so that the state is
            # the one the sweeps without held exponents leave, bit for bit
            phi = []
            for x, y, y0 in zip(cc.phi, e, e0):
                mm, ee = form.settle(jnp.stack([x, y]))
                phi.append(jnp.stack([mm, jnp.where(mm == 0, y0, ee)]))
            return cc._replace(phi=tuple(phi))

        return run_share

    def per_cell(c):
        m0, e0 = zip(*(form.settle(p) for p in c.phi))
        m, e, held = settled.cells(m0, e0)
        return held_share(e0, m, e, held)(c)

    def step(c):
        """A share of held stretches with one exponent per tile where the values fit
        (``held_sweeps``), from the first sweep on: the tiles the front has not reached yet
        take exponents from those around them. Where they do not fit: after the front has
        passed (``Carry.passed``), a share with each cell's own exponent (or, in a loop
        that holds "tiles", the handover), and before it one stretch of ``sweep``. Each is a
        loop that runs at most once, not a ``lax.cond``:
        under ``vmap`` a cond with a batched test runs both branches for every map, where
        this loop runs only if some map of the batch takes it."""
        c = c._replace(passed=c.passed | ~c.moving)
        passed = c.passed
        if hold == "cells":
            return _at_most_once(passed, per_cell, c)._replace(handover=~passed)
        m0, e0 = zip(*(form.settle(p) for p in c.phi))
        m, e, tile, held = settled.tiles(m0, e0)
        c = _at_most_once(tile, held_share(e0, m, e, held), c)
        if hold == "any":
            c = _at_most_once(~tile & passed, per_cell, c)
        else:
            c = c._replace(handover=~tile & passed)
        return _at_most_once(~tile & ~passed, tested(check_every), c)

    if check_every > 1:
        if settled is None:
            state = framed_loop(main, check_every, state)
        else:
            state = jax.lax.while_loop(main, step, state)
        if not tail:
            return state
    return framed_loop(running, 1, state)


# ------------------------------------------------------------------ held exponents
#
# The "extended" formulation holds psi = m * 2 ** E per cell and, in its own update, scales
# every value an update reads to their largest exponent and renormalises the result: about
# forty integer and float operations per cell where the flipped update needs eight. The
# exponents need not move every update: ``loop`` holds them fixed for a stretch of sweeps
# and renormalises between stretches (``held_sweeps``). While they are held, the 16 cells of
# each 4 x 4 tile (the 8 voxels of a 2 x 2 x 2 tile in 3D) share one exponent E_t, their
# largest (``tile_align``): each holds m * 2 ** (E - E_t). A neighbour in the same
# tile is then at the update's scale already, and one in the next tile, u, is brought to it
# by the factor 2 ** (E_u - E_t) (``formulations.held_factor``), one array per direction
# computed once per renormalisation (``methods.tile_scales``, ``voxels/_sweeps.tile_scales``).
# The update is the flipped formula on those values; a block's cells lie in one tile, so
# its formula mixes values of one scale. Every factor is a power of two, so each product
# is exact and rounds nothing: the sweep gives the flipped form's values bit for bit, as
# the extended update does, wherever both stay in float64's normal range, and each cell
# gets its own exponent back after the stretches.
#
# The front of nonzero values moves under held exponents too: a tile it has not reached
# takes the smallest exponent of the tiles around it that values can come from in one
# stretch (``front_bounds``: within a box, and along paths between tiles that passable
# cells join), so what arrives is far inside the range (``FRONT_RANGE``).
#
# That range is the limit: a tile whose values lie more than about 2 ** 896 apart
# (``TILE_RANGE``: beside a thin wall whose other side is reached a long way round) cannot
# share one exponent exactly. There the loop holds each cell's own exponent, and the
# factors are four arrays a cell (six in 3D) whose memory traffic made that sweep cost 2-4x
# a flipped one where the tiled one costs 1.0-1.5x (``benchmarks/RESULTS.md``); that way
# needs every cell reached (a cell at 0 has no exponent of its own), so before the front
# has passed the extended sweeps run instead. It is a loop of its own, compiled only for a
# solve that needs it (``loop``'s ``hold``).


def tile_align(mantissas, exponents, unit=None, free=None, reach=0, ndim=2, links=None, steps=0):
    """A held state (the mantissas and exponents of the sub-lattices, 2D or 3D) rescaled so
    that the cells of each tile share one exponent, the largest of its nonzero cells
    (``formulations.share_tile_exponent``), for ``methods.tile_scales`` and
    ``voxels/_sweeps.tile_scales``: (mantissas, the tile exponents once per sub-lattice,
    whether the values fit: every nonzero mantissa at least ``TILE_RANGE`` after). Where they
    do not, a cell lies too far below its tile's largest value to share its scale exactly
    (beside a thin wall whose other side is reached a long way round), and ``loop`` holds
    each cell's own exponent instead, or runs the plain sweeps before the front has passed.

    ``unit``: a run-time 1.0 (``stencil.unit_of``) with which the tile exponents are computed
    once (``stencil.computed_once``). Without it XLA evaluated their maximum over the tile
    again in every consumer; measured at 1024^2 (SOR), a renormalisation's 64 held sweeps
    then took 2.6x the time of 64 flipped ones, and 1.25x with it, and the compile took 2.4x
    as long (``benchmarks/RESULTS.md``).

    ``free`` (the sub-lattices of the free cells, or None): where values may still arrive,
    with ``reach`` the tiles they can travel in one stretch (``front_reach``): the tiles
    they have not all reached take exponents from those around them (``FRONT_RANGE``).
    ``links`` (``stencil.tile_links`` of the cells values pass through, or None) with
    ``steps`` (``front_steps``): those tiles are also only the ones that paths between linked
    tiles join (``front_bounds``)."""
    if links is not None and steps < 1:
        raise ValueError(f"tile links need the steps values can take in a stretch (front_steps), not {steps}")
    once = None if unit is None else functools.partial(stencil.computed_once, unit=unit)
    waiting = bounds = None
    if free is not None:
        waiting = [f & (m == 0) for f, m in zip(free, mantissas)]
        bounds = front_bounds(reach, ndim, links, steps)
    m, ref, fits = share_tile_exponent(mantissas, exponents, TILE_RANGE, once, waiting, bounds, FRONT_RANGE)
    return m, (ref,) * len(mantissas), fits


def front_bounds(reach, ndim, links=None, steps=0):
    """``bounds(low, high, active)`` for ``tile_align``: the smallest of the tile array
    ``low`` and the largest of ``high`` over the tiles values can come from in one stretch.
    Those lie in the box of ``reach`` tiles each way (``stencil.around``), and where
    ``links`` is given, among the tiles that paths of ``steps`` steps between linked tiles
    join (``stencil.along_links``, run only where ``active``, some cell still waiting): each
    is the reduction over a set that holds them all, so the tighter of the two bounds holds
    too.

    Why the paths: the box reaches through walls. Measured on a generated 64^3 building
    (SOR, extended form), the box's bounds around the front spanned the values of the floor
    below a slab and those arriving above it from a shaft far away, more than
    ``FRONT_RANGE`` allows, and 488 of the solve's 1,464 sweeps ran without held exponents
    (``benchmarks/RESULTS.md``)."""
    def bounds(low, high, active):
        lo = stencil.around(low, jnp.minimum, jnp.inf, reach=reach, ndim=ndim)
        hi = stencil.around(high, jnp.maximum, ZERO_EXPONENT, reach=reach, ndim=ndim)
        if links is None:
            return lo, hi
        path_lo, path_hi = stencil.along_links((low, high), (jnp.minimum, jnp.maximum), (jnp.inf, ZERO_EXPONENT),
                                               links=links, steps=steps, active=active)
        return jnp.maximum(lo, path_lo), jnp.minimum(hi, path_hi)

    return bounds


def front_steps(points: bool, blocks: bool, check_every: int) -> int:
    """The tile faces values can cross in a stretch of ``check_every`` sweeps
    (``front_bounds``): at most one a pass. A point pass (red, black; ``points``: the method
    has them) moves a value one cell, from a cell it does not update into one it does; a
    group pass (colour 0, 1; ``blocks``) from outside a group into it and across it, and
    every group lies inside one tile (2D: the pairs and 2 x 2 groups at even offsets of a
    4 x 4 tile; 3D: the pairs, squares and cubes of a 2 x 2 x 2 tile)."""
    return ((2 if points else 0) + (2 if blocks else 0)) * check_every


def _at_most_once(take, fn, x):
    """``fn(x)`` where ``take`` holds, else ``x``: a ``lax.while_loop`` that runs its body at
    most once (``loop``'s ``step`` says why not ``lax.cond``). ``fn`` reads x from the loop's
    state only, so that XLA can keep it in place (a body that read a copy of x from outside
    the loop made XLA copy the whole state into the loop, three times a step)."""
    out, _ = jax.lax.while_loop(lambda st: st[1], lambda st: (fn(st[0]), jnp.array(False)), (x, take))
    return out


class Held(NamedTuple):
    """``loop``'s ``settled``: the sweeps with held exponents (``held_sweeps``)."""

    #: (m, e) -> (m, e, fits, held): the state at one exponent per tile, whether its values fit
    tiles: Callable
    #: (m, e) -> (m, e, held): the state with each cell's own exponent (each group's)
    cells: Callable


class Stretches(NamedTuple):
    """``held``, the stretch function of ``held_sweeps``: ``held(m, n)``, n flipped sweeps
    of ``sweep`` from mantissas m; ``held(m, n, scratch)``: from a state m that ``enter``
    gave, with a scratch state beside it, as ``stretch`` takes them (the next scratch is
    returned as well: the state before the last sweep for a framed sweep, else the
    ``scratch`` given, ``()``)."""

    sweep: Callable

    @property
    def framed(self) -> bool:
        return isinstance(self.sweep, lattice.Framed)

    def __call__(self, m, n, scratch=None):
        if scratch is None:
            return stretch(self.sweep, m, n, FLIPPED)
        if self.framed:
            return stretch(self.sweep, m, n, FLIPPED, True, scratch)
        return (*stretch(self.sweep, m, n, FLIPPED), scratch)  # no scratch needed: ()

    def enter(self, m):
        return self.sweep.enter(m) if self.framed else m

    def leave(self, m):
        return self.sweep.leave(m) if self.framed else m


def held_sweeps(tile_align, tile_scales, scales, align, sweep_with) -> Held:
    """``loop``'s ``settled`` for a sweep with held exponents. ``tile_align(m, e)``: the state
    at one exponent per tile, (m, e, fits) (``tile_align``); ``tile_scales(e)``: the
    factors between the tiles of exponents e (``methods.tile_scales``); ``scales(e)``: the
    factors of each cell's own exponents (``methods.scales``); ``align(m, e)``: the state
    with the cells of each group at the group's exponent (``methods.align``);
    ``sweep_with(factors)``: the flipped sweep of mantissas with those factors, a sweep as
    ``stretch`` takes it. ``held(m, n)``, the stretch function: n sweeps from mantissas m."""

    def run_with(fs):
        return Stretches(sweep_with(fs))

    def tiles(mantissas, exponents):
        m, e, fits = tile_align(mantissas, exponents)
        return m, e, fits, run_with(tile_scales(e))

    def cells(mantissas, exponents):
        m, e = align(mantissas, exponents)
        return m, e, run_with(scales(tuple(e)))

    return Held(tiles, cells)


def done(state: Carry, omega, tol, patience, max_iters, *, form: Formulation):
    """Whether ``run`` would stop for a reason other than its chunk limit. ``omega``: the
    solve's first; a solve STAGNATED at a chunk's end with a back-off left is not done, it
    backs off in the next call (``backed_off``)."""
    reason = stop_reason(state, tol, patience, max_iters, form)
    return (reason != RUNNING) & ~((reason == Status.STAGNATED) & backoff_left(state, omega))


def stalled(c: Carry, patience, form: Formulation):
    """(at the rounding floor, stagnated), from the sweeps since the last record.

    The floor: no record for ``window`` sweeps (``patience``, or ``k / WINDOW_SHARE`` when
    that is longer) and the smallest change at rounding level. Stagnation, above that level,
    needs the whole second half of the run (and at least ``STAGNATION_PATIENCE`` times
    ``patience`` sweeps) without any new smallest change, a record or not: the relative
    changes of the complete formulations plateau for hundreds of sweeps while the front of
    values fills far rooms, and SOR's change can stall early in a run before its steady
    decay; that is progress, not stagnation. (Records alone would be the stricter test here:
    a slow creep by less than a quarter over half the run would count as stagnation.)"""
    idle = c.k - c.record_k
    level = floor_level(form)
    window = jnp.maximum(patience, c.k // WINDOW_SHARE)
    floor = (idle >= window) & (c.best <= level)
    stuck = stalling(c, patience, form) & (c.k - c.best_k >= c.k // 2)
    return floor, stuck


def stalling(c: Carry, patience, form: Formulation):
    """``STAGNATION_PATIENCE`` times ``patience`` sweeps without a new smallest change, above
    the rounding level: stagnation's test without its half-run clause (``stalled``). Enough
    to back omega off (``backed_off``), whose cost is a slower omega, not a wrong stop."""
    still = c.k - c.best_k
    # still // n >= patience, not still >= n * patience: a patience near 2**31 must not wrap
    return (still // STAGNATION_PATIENCE >= patience) & (c.best > floor_level(form))


def status_of(state: Carry, tol, patience, form: Formulation):
    """The final status: the stop reason, MAX_ITERS for a loop cut off by its sweep limit."""
    reason = stop_reason(state, tol, patience, jnp.iinfo(jnp.int32).max, form)
    return jnp.where(reason == RUNNING, Status.MAX_ITERS, reason).astype(jnp.int32)


def shift(x, dr, dc, fill):
    """y[i, j] = x[i + dr, j + dc], ``fill`` outside."""
    h, w = x.shape
    x = jnp.pad(x, ((1, 1), (1, 1)), constant_values=fill)
    return x[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]


def reachable_host(occupancy, goal) -> np.ndarray:
    """``Problem.reachable`` of an (h, w) map and its goal, on the host: the cells of the
    padded grid 4-connected to the goal through free cells, by a connected-component
    labelling (``stencil.component_host``), the same cells as the flood fill of ``reachable``. Why on the
    host: the flood fill takes one step per cell of the farthest cell's distance, a third of
    a structured room's whole solve, and a vmapped batch runs its maps' fills until the
    deepest is done; the labelling takes milliseconds (``benchmarks/RESULTS.md``, section 15)."""
    occupancy = np.asarray(occupancy, bool)
    h, w = occupancy.shape
    free = np.zeros(pad_shape(h, w), bool)
    free[:h, :w] = ~occupancy
    return stencil.component_host(free, goal)


def reachable(passable, goal_mask):
    """Cells 4-connected to the goal through passable cells (a flood fill, 8 steps a round)."""

    def grow(r):
        for _ in range(8):
            near = shift(r, -1, 0, False) | shift(r, 1, 0, False) | shift(r, 0, -1, False) | shift(r, 0, 1, False)
            r = r | (passable & near)
        return r

    def body(c):
        r, _ = c
        r2 = grow(r)
        return r2, jnp.any(r2 != r)

    r, _ = jax.lax.while_loop(lambda c: c[1], body, (goal_mask & passable, jnp.array(True)))
    return r


def stuck_mask(potential, passable, reach, goal_mask, form: Formulation):
    """Reachable free cells (goal excluded) with no strictly better passable face neighbour
    (4 on a map, 6 in a voxel grid): gradient descent (or ascent) started there cannot move."""
    worst = jnp.inf if form.descend else -jnp.inf
    p = jnp.where(passable, potential, worst)
    any_better = jnp.zeros(potential.shape, bool)
    for off in stencil.neighbours(potential.ndim):
        any_better = any_better | form.better(stencil.shift(p, off, worst), potential)
    return reach & ~goal_mask & ~any_better


def finish(state, problem: Problem, omega, tol, patience, form: Formulation):
    """Crop the field, decide the status, count stuck cells; ``omega`` the solve's first, and
    the result's the omega of its last sweeps (``backed_off``)."""
    h, w = problem.occupancy.shape
    full = form.decode(lattice.merge(state.phi))
    reach = problem.reachable
    stuck = stuck_mask(full, ~problem.occupied, reach, problem.goal_mask, form)
    return dict(
        potential=full[:h, :w],
        occupied=problem.occupied[:h, :w],
        reachable=reach[:h, :w],
        iterations=state.k,
        change=state.change,
        best_change=state.best,
        best_iteration=state.best_k,
        status=status_of(state, tol, patience, form),
        stuck_cells=jnp.sum(stuck).astype(jnp.int32),
        history=state.history,
        omega=omega_after(omega, state.backoffs),
        held_iterations=state.held,
    )
