"""``hpf_jax.solve``: the one entry point of the solvers."""

from __future__ import annotations

import functools
import sys
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from . import _batch, sharding
from ._cells import as_cells, check_cells, grid_array
from ._x64 import require_x64
from .formulations import get_formulation
from .solution import Solution, SolveError
from .solvers import core
from .solvers.settings import SolverSettings, check_flag
from .solvers.table import get_method
from .status import Status


def solve(
    occupancy,
    goal,
    method: str | None = None,
    omega=None,
    tol: float | None = None,
    max_iters: int | None = None,
    *,
    formulation: str | None = None,
    patience: int | None = None,
    history: int | None = None,
    damp_walls=None,
    check_every: int | None = None,
    settings: SolverSettings | None = None,
    progress=None,
    throw: bool = True,
    devices=None,
) -> Solution:
    """Compute the harmonic potential of an occupancy grid, or of a batch of grids at once.

    Args:
      occupancy: (H, W) bool array (True = occupied), a 0/1 integer array, an
        ``hpf_jax.io.OccupancyMap``, or a (B, H, W) batch (one shape for the whole batch;
        pad smaller maps with occupied cells). Cells on the map's edge are ordinary cells:
        the solver puts its own frame of walls around the map and removes it from the result.
        A small map is swept on a grid grown with walls to the next power of two
        (``core.bucket_shape``), so that maps of nearby sizes share one compiled loop; the
        results are the map's own shape and the same bit for bit.
        JAX arrays (sharded ones included) are used where they are, without a copy to numpy.
      goal: (row, col), or (B, 2) for a batch (a single (row, col) is used for every map).
      method: "gs", "sor", "2-blsor", "4-blsor" (the paper's sweeps) or "direct" (sparse LU
        factorizations on the CPU, ``hpf_jax.solvers.direct``: one solve for "paper" and
        "flipped", a few rescaled ones for "log" and "extended"; ``iterations`` counts them).
        Default ``default_method()``: "direct" when JAX's default backend is the CPU, "sor"
        on an accelerator.
      omega: relaxation factor in [0.01, 2), one per map, or "auto" (each map's optimum from its
        Jacobi spectral radius, ``solvers/omega.py``; within [1.85, 1.95] in the relative formulations);
        default 1.85 (1 for "gs").
      tol: stop when the max-norm change between two sweeps is below this (default 1e-16).
        The direct method ignores it: its stop is ``direct.DIRECT_LEVEL``.
      max_iters: hard limit on sweeps.
      formulation: "paper" (walls 1, goal 0), "flipped" (walls 0, goal 1), "log" (log of
        flipped) or "extended" (flipped with an unbounded exponent, the default: a complete
        field); see ``hpf_jax.formulations``.
      patience: the least number of sweeps without a record (a change a quarter below the
        last record) before stopping at the rounding floor; the window grows to 1/40 of the
        sweeps done (``solvers/core.py``).
      history: record the change of the first ``history`` sweeps in ``Solution.history``.
      check_every: run the stopping test every this many sweeps (default 8, or 1 with a
        ``history``): the test costs one or two sweeps, and a solve ends at most
        ``check_every - 1`` sweeps after a test every sweep would have stopped it.
      damp_walls: relax cells next to a wall or the goal with omega = 1 (see
        ``methods.wall_damped_omega``). None: on for "flipped", "log" and "extended", whose relative
        stopping rule needs it; off for "paper", which then is the paper's method (unless it
        stalls: a sweep solve that stalls goes on with omega brought nearer 1, ``core.backed_off``).
      progress: None, True (print sweeps and change to stderr about twice a second), or a
        callable ``progress(iterations, change)``. Running in chunks does not change the result.
      settings: a ``SolverSettings`` (e.g. ``SolverSettings.paper()`` for the paper's setting);
        the keyword arguments above that are not None override its fields. Default: the
        recommended ``SolverSettings()``, the same that ``hpf.plan`` uses.
      throw: raise ``SolveError`` (holding the Solution) if any map ends MAX_ITERS,
        STAGNATED or NONFINITE. Pass False in batch work and read ``Solution.status``.
      devices: split a (B, H, W) batch over several devices (``hpf_jax.sharding``): "all"
        (every local device), an int, a list of devices, a ``Mesh`` or a ``NamedSharding``;
        the batch is padded to a multiple of the device count and the padding dropped after.
        None (default): a batch that arrives as a ``jax.Array`` split along axis 0 by a
        ``NamedSharding`` stays split, and the Solution's arrays come back sharded the same way;
        anything else runs as before. Ignored for a single (H, W) map.

    Returns:
      A ``Solution``; under a batch every field has a leading B axis.

    >>> import jax; jax.config.update("jax_enable_x64", True)
    >>> import numpy as np, hpf_jax as hpf
    >>> grid = np.zeros((16, 16), bool)
    >>> sol = hpf.solve(grid, goal=(8, 8), method="sor", formulation="paper")
    >>> hpf.Status(sol.status).name, sol.statuses
    ('ROUNDING_FLOOR', [<Status.ROUNDING_FLOOR: 1>])
    >>> hpf.solve(grid, goal=(8, 8), settings=hpf.SolverSettings.paper()).method
    '4-blsor'
    """
    require_x64()
    settings = _settings(settings, method=method, omega=omega, tol=tol, max_iters=max_iters,
                         formulation=formulation, patience=patience, history=history,
                         damp_walls=damp_walls, check_every=check_every)
    check_flag(throw, "throw")
    if not (progress is None or isinstance(progress, bool) or callable(progress)):
        raise ValueError(f"progress must be None, True or a callable progress(iterations, change), got {progress!r}")
    occ = as_occupancy(occupancy)
    batched = occ.ndim == 3
    check_free(occ)
    goals = as_goals(goal, occ)
    form = get_formulation(settings.formulation)

    if get_method(settings.method).family == "direct":
        if devices is not None:
            raise ValueError("method='direct' runs on the CPU (klujax); devices= splits the iterative methods' batches")
        try:
            sol = _solve_direct(settings, form, occ, goals, batched)
        except jax.errors.JaxRuntimeError as e:
            if not any(name in str(e).lower() for name in ("klu", "superlu")):
                raise
            # A factorization failed in a way the diagonal-pivot retry did not mend (never
            # seen on a valid map; kept as the last resort): the sweeps compute the same
            # field without one.
            warnings.warn(
                "method='direct' could not factorize the rescaled system of this map (KLU and "
                "SuperLU both failed); solving with method='sor' instead, same formulation",
                RuntimeWarning, stacklevel=2)
            return solve(occupancy, goal, settings=settings.replace(method="sor"), progress=progress,
                         throw=throw, devices=devices)
        if throw:
            _raise_on_failure(sol)
        return sol

    # A small map is solved on its bucket grid (``core.bucket_shape``: maps of nearby sizes
    # share one compiled loop, with the same results bit for bit) and its results cropped.
    shape = tuple(occ.shape[-2:])
    occ = core.on_bucket(occ, core.bucket_shape(shape))
    # A single map runs as a batch of one: one code path for a map alone and inside a batch,
    # whose results must be the same bit for bit (the tests check it). A pool of one slot
    # compiles its loop unbatched (``_compiled_one``: half the compile time).
    if not batched:
        occ, goals = occ[None], goals[None]
    omega_used, omega_iters = _omega(settings, occ, goals, batched)
    plan = sharding.plan_for(occ, devices) if batched else None
    width = _batch.default_width(int(occ.shape[0]))
    # "gs" is SOR at omega = 1, a traced argument: one compiled loop serves both
    loop_method = "sor" if settings.method == "gs" else settings.method
    config = (loop_method, form.name, settings.history, settings.damp_walls, settings.check_every)
    fns = _compiled(*config)
    if plan is None and width == 1:
        fns = dict(fns, **_compiled_one(*config))
    # the reachable cells by a labelling on the host (``core.reachable_host``)
    occ_np, goals_np = np.asarray(occ), np.asarray(goals)
    reach = np.stack([core.reachable_host(o, g) for o, g in zip(occ_np, goals_np)])
    if plan is not None:
        occ, goals, reach, omega_used, omega_iters = plan.place(occ, goals, reach, omega_used, omega_iters)
        fns = plan.wrap_solver(fns, BATCHED_ARGS)
    tol_, pat_ = jnp.float64(settings.tol), jnp.int32(settings.patience)
    problem = fns["problem"](occ, goals, reach)
    report = (_stderr_progress if progress is True else progress) if progress else None
    if plan is not None:
        # Sharded: every device sweeps its share of the batch in one vmapped loop.
        state = fns["init"](problem)
        limit = jnp.full(problem.goal.shape[:1], settings.max_iters, jnp.int32)
        state = _run_in_chunks(fns, state, problem, omega_used, tol_, pat_, settings, report) if report else \
            _batch.run_to(fns, state, problem, omega_used, tol_, pat_, limit, settings.max_iters)[0]
    else:
        state = _batch.run_pool(fns, problem, omega_used, tol_, pat_, settings.max_iters, settings.check_every,
                                width, report)
    out = fns["finish"](state, problem, omega_used, tol_, pat_)
    out.update(goal=goals, omega_iterations=omega_iters)
    if plan is not None:
        out = plan.unpad(out)
    for name in ("potential", "occupied", "reachable"):
        out[name] = core.off_bucket(out[name], shape)
    if not batched:
        out = {k: v[0] for k, v in out.items()}
    sol = Solution(
        method=settings.method,
        formulation=form.name,
        tol=settings.tol,
        max_iters=settings.max_iters,
        patience=settings.patience,
        **out,
    )
    if throw:
        _raise_on_failure(sol)
    return sol


def solve_problem(occupancy, goal, settings: SolverSettings | None = None) -> Solution:
    """The solve of one (H, W) map as a pure JAX function: no input checks and no host work,
    so it runs inside a caller's ``jax.jit``, ``jax.vmap`` or ``shard_map``. ``hpf.solve`` is
    the same computation behind its checks (results equal to rounding: XLA compiles the fused
    function differently). It sweeps the map's own grid (no bucket grid: the caller's jit
    compiles for the shapes it is given).

    Args:
      occupancy: (H, W) bool (True = occupied), already valid (``hpf.solve`` checks it).
      goal: (2,) int, a free cell.
      settings: a ``SolverSettings`` of an iterative method (default ``SolverSettings("sor")``:
        point SOR in the complete "extended" form); its ``omega`` a number or "auto".

    >>> import jax; jax.config.update("jax_enable_x64", True)
    >>> import jax.numpy as jnp, hpf_jax as hpf
    >>> grids = jnp.zeros((3, 12, 12), bool)
    >>> goals = jnp.array([[1, 1], [5, 6], [10, 2]])
    >>> run = jax.jit(jax.vmap(lambda g, x: hpf.solve_problem(g, x, hpf.SolverSettings("sor"))))
    >>> run(grids, goals).stuck_cells.tolist()
    [0, 0, 0]
    """
    from .solvers import omega as omega_mod

    require_x64()
    settings = SolverSettings("sor") if settings is None else settings
    if not get_method(settings.method).iterative:
        raise ValueError(f"solve_problem runs the iterative methods; method {settings.method!r} needs "
                         "host work (its sparsity analysis): call hpf.solve")
    if not isinstance(settings.omega, (str, float)):
        raise ValueError("solve_problem takes one omega (a number or 'auto'), not one per map")
    form = get_formulation(settings.formulation)
    occupancy = jnp.asarray(occupancy, bool)
    goal = jnp.asarray(goal, jnp.int32)
    if settings.omega == "auto":
        w, its = omega_mod._auto_one(occupancy, goal, settings.method)
        w, its = omega_mod.finish_auto(w, its, form.relative_change)
    else:
        w, its = jnp.float64(settings.omega), jnp.int32(0)
    tol, patience = jnp.float64(settings.tol), jnp.int32(settings.patience)
    problem = core.make_problem(occupancy, goal)
    state = core.init(problem, form, settings.history)
    state = core.run(state, problem, w, tol, patience, jnp.int32(settings.max_iters),
                     method=settings.method, form=form, damp_walls=settings.damp_walls,
                     check_every=settings.check_every)
    out = core.finish(state, problem, w, tol, patience, form=form)
    return Solution(method=settings.method, formulation=form.name, tol=settings.tol,
                    max_iters=settings.max_iters, patience=settings.patience, goal=goal,
                    omega_iterations=its, **out)


def _settings(settings, **given) -> SolverSettings:
    """``settings`` (default: the recommended ``SolverSettings()``) with the given keyword
    arguments that are not None."""
    if settings is not None and not isinstance(settings, SolverSettings):
        raise TypeError(f"settings must be a SolverSettings, got {type(settings).__name__}")
    given = {k: v for k, v in given.items() if v is not None}
    if settings is None:
        return SolverSettings(**given)
    return settings.replace(**given) if given else settings


def _solve_direct(settings, form, occ, goals, batched) -> Solution:
    """The direct method (``solvers/direct.py``) on one (H, W) map or a (B, H, W) batch, on
    the CPU device."""
    from .solvers import direct

    rounds = min(settings.max_iters, direct.MAX_ROUNDS)
    occ_np = np.asarray(occ)
    maps = occ_np if batched else occ_np[None]
    parts = direct_maps(form.name, rounds, maps, goals if batched else goals[None])
    # a single map's arrays are its Solution's as they come (no batch axis added and taken
    # off again: on a small map those copies cost as much as the factorization)
    out = {k: jnp.stack([p[k] for p in parts]) for k in parts[0]} if batched else parts[0]
    lead = occ_np.shape[:1] if batched else ()
    out.update(goal=goals, omega=jnp.full(lead, jnp.nan),
               omega_iterations=jnp.zeros(lead, jnp.int32), held_iterations=jnp.zeros(lead, jnp.int32),
               history=jnp.full(lead + (settings.history,), jnp.nan))
    return Solution(method=settings.method, formulation=form.name, tol=settings.tol, max_iters=rounds,
                    patience=settings.patience, **out)


def direct_maps(form_name, rounds, maps, goals) -> list:
    """Each map (or voxel grid) of the host bool batch ``maps`` (B, ...) with its goal by the
    direct method, on the CPU device: a list of the per-map fields of their Solutions.

    Solved on the maps padded with walls to their bucket shape (``direct.lu_shape``:
    one compiled solve for the maps of nearby shapes) and cropped back; one sparsity pattern
    for the batch, the cells free in any of its maps."""
    from .solvers import direct

    cpu = jax.devices("cpu")[0]
    shape = maps.shape[1:]
    grids = direct.on_lu_grid(maps, len(shape))
    # One map at a time through the same compiled function: under vmap every map of a batch
    # runs as many rounds as the slowest (measured on room1's six goals: 30 factorizations in
    # place of 19, 1.5x the time), klujax factorizes the maps of a vmapped call one after
    # another anyway, and a round's rescues are lax.conds, which vmap would run every branch of.
    with jax.default_device(cpu):
        system = jax.device_put(direct.system_for(~np.all(grids, axis=0)), cpu)
        parts = []
        for grid, goal, own in zip(grids, goals, maps):
            out = direct_map(form_name, rounds, grid, goal, system, cpu)
            parts.append(dict(out, potential=core.off_bucket(out["potential"], shape),
                              reachable=core.off_bucket(out["reachable"], shape), occupied=jnp.asarray(own)))
    return parts


def direct_map(form_name, rounds, occ, goal, system, cpu):
    """One map or voxel grid by the direct method, on ``cpu``: the per-map fields of its
    Solution. KLU first; where KLU calls a factor singular (an error raised out of the
    compiled loop; ``solvers/direct.py``, note 1a), SuperLU with diagonal pivots throughout."""
    args = (jax.device_put(occ, cpu), jax.device_put(goal, cpu), system, jax.device_put(np.int32(rounds), cpu))
    try:
        return jax.block_until_ready(_compiled_direct(form_name, "klu")(*args))
    except jax.errors.JaxRuntimeError as e:
        if "klu" not in str(e).lower():
            raise
    return jax.block_until_ready(_compiled_direct(form_name, "superlu")(*args))


@functools.lru_cache(maxsize=None)
def _compiled_direct(form_name, lu):
    """The jitted direct solve, ``(occupancy, goal, system, max_rounds)``: the limit on
    factorizations is traced, so one compile per bucket serves every ``max_iters``."""
    from .solvers import direct

    return jax.jit(functools.partial(direct.solve_one, form=get_formulation(form_name), lu=lu))


def _omega(settings, occ, goals, batched):
    """(omega, power-iteration steps), one per map of the (B, H, W) batch ``occ``."""
    b = occ.shape[0]
    if isinstance(settings.omega, str):
        from .solvers.omega import auto_omega

        relative = get_formulation(settings.formulation).relative_change
        return auto_omega(occ, goals, settings.method, batched=True, relative=relative)
    values = np.asarray(settings.omega, np.float64)
    if values.ndim == 1:
        if not batched or values.shape[0] != b:
            raise ValueError(f"omega has {values.shape[0]} values but the batch has {b if batched else 'no'} maps")
        omega = jnp.asarray(values)
    else:
        omega = jnp.full((b,), values)
    return omega, jnp.zeros((b,), jnp.int32)


#: Per compiled piece, which arguments are per map (1) and which are shared (0): the vmap axes
#: here, and which arguments a batch over devices splits (``sharding.BatchPlan.wrap_solver``).
BATCHED_ARGS = dict(problem=(1, 1, 1), init=(1,), run=(1, 1, 1, 0, 0, 1), cells=(1, 1, 1, 0, 0, 1),
                    tail=(1, 1, 1, 0, 0, 1), finish=(1, 1, 1, 0, 0),
                    done=(1, 1, 0, 0, 0))


@functools.lru_cache(maxsize=None)
def _compiled(method, form_name, history, damp_walls, check_every):
    """The jitted, vmapped pieces of a batched solve, one set per static configuration."""
    pieces = _pieces(method, get_formulation(form_name), history, damp_walls, check_every)
    return {name: jax.jit(jax.vmap(fn, in_axes=tuple(0 if b else None for b in BATCHED_ARGS[name])))
            for name, fn in pieces.items()}


def _pieces(method, form, history, damp_walls, check_every):
    """The per-map pieces of a solve: the problem, the start, the loop (``run``; ``cells``,
    the loop that holds each cell's own exponent, from where ``run`` handed a solve over;
    ``tail`` for the last sweeps before max_iters), the result and the stopping test."""
    loop = functools.partial(core.run, method=method, form=form, damp_walls=damp_walls)
    return dict(
        problem=core.make_problem,
        init=functools.partial(core.init, form=form, history=history),
        # the loop to its last whole stretch of check_every sweeps, or to where a solve needs
        # each cell's own held exponent (``core.loop``'s ``hold``), the loop with those from
        # there, and the sweeps left after them before max_iters (its ``tail``); the last
        # two compiled only if a solve needs them
        run=functools.partial(loop, check_every=check_every, tail=check_every == 1, hold="tiles"),
        cells=functools.partial(loop, check_every=check_every, tail=check_every == 1, hold="cells"),
        tail=functools.partial(loop, check_every=1),
        finish=functools.partial(core.finish, form=form),
        done=functools.partial(core.done, form=form),
    )


@functools.lru_cache(maxsize=None)
def _compiled_one(method, form_name, history, damp_walls, check_every):
    """``_compiled``'s pieces of a pool slot (``run``, ``cells``, ``tail``, ``done``) for a pool of one
    slot (a map alone, or a batch of large maps on the CPU), compiled unbatched on the map in
    the slot (``_batch.unbatched``): half the compile time, the same results bit for bit (as
    they must be for a map alone to equal itself in a batch: the tests check it)."""
    pieces = _pieces(method, get_formulation(form_name), history, damp_walls, check_every)
    return {name: jax.jit(_batch.unbatched(pieces[name], tuple(0 if b else None for b in BATCHED_ARGS[name])))
            for name in ("run", "cells", "tail", "done")}


def _run_in_chunks(fns, state, problem, omega, tol, patience, settings, report):
    every = settings.check_every
    limit, chunk = 0, _batch.first_chunk(every)
    n = problem.goal.shape[0]
    while True:
        limit = min(limit + chunk, settings.max_iters)
        t0 = time.perf_counter()
        state, finished = _batch.run_to(fns, state, problem, omega, tol, patience, jnp.full((n,), limit, jnp.int32),
                                        settings.max_iters)
        dt = time.perf_counter() - t0
        k = int(np.max(np.asarray(state.k)))
        change = np.asarray(state.change)
        live = ~finished
        shown = float(np.max(change[live])) if np.any(live) else float(np.max(change))
        report(k, shown)
        if np.all(finished) or limit >= settings.max_iters:
            return state
        chunk = _batch.next_chunk(chunk, dt, every)


def _stderr_progress(k, change):
    print(f"  sweep {k:>8d}  change {change:.3e}", file=sys.stderr, flush=True)


def _raise_on_failure(sol: Solution):
    codes = np.atleast_1d(np.asarray(sol.status))
    bad = [i for i, c in enumerate(codes) if not Status(int(c)).ok]
    if not bad:
        return
    first = Status(int(codes[bad[0]]))
    where = "" if not sol.batched else f" (maps {bad[:10]}{'...' if len(bad) > 10 else ''} of {codes.size})"
    raise SolveError(
        f"solve ended {first.name}{where} after {int(np.max(np.asarray(sol.iterations)))} sweeps: "
        f"{first.message} Pass throw=False to get the Solution anyway.",
        sol,
    )


# ---------------------------------------------------------------- input checking


def as_occupancy(occupancy):
    """Validate an occupancy grid or batch and return it as a JAX bool array."""
    if hasattr(occupancy, "grid") and not isinstance(occupancy, jax.Array):
        occupancy = occupancy.grid  # an hpf_jax.io.OccupancyMap
    if isinstance(occupancy, jax.Array):
        x = occupancy
        kind = x.dtype.kind if hasattr(x.dtype, "kind") else np.dtype(x.dtype).kind
    else:
        if isinstance(occupancy, (list, tuple)) and occupancy and hasattr(occupancy[0], "grid"):
            occupancy = [m.grid for m in occupancy]
        if isinstance(occupancy, (list, tuple)) and occupancy and all(_is_2d(m) for m in occupancy):
            shapes = sorted({np.shape(m) for m in occupancy})
            if len(shapes) > 1:
                raise ValueError(f"the maps of a batch must share one shape, got {len(shapes)} shapes: "
                                 f"{', '.join(map(str, shapes[:4]))}{'...' if len(shapes) > 4 else ''}; "
                                 "solve them one by one (or pad them with walls to one shape)")
        x = grid_array(occupancy, "occupancy", "hpf_jax.load_map(path), or hpf_jax.project_map(name) for a "
                       "map of the project's own")
        kind = x.dtype.kind
    if x.ndim not in (2, 3):
        raise ValueError(f"occupancy must be a 2-D grid (H, W) or a 3-D batch (B, H, W), got shape {tuple(x.shape)}")
    if x.size == 0:
        raise ValueError(f"occupancy grid is empty (shape {tuple(x.shape)})")
    if kind == "b":
        return jnp.asarray(x)
    if kind in "iu":
        bad = ~((x == 0) | (x == 1))
        if bool(jnp.any(bad)):
            idx = tuple(int(i) for i in np.argwhere(np.asarray(bad))[0])
            raise ValueError(
                f"occupancy must be boolean or 0/1 integers; cell {idx} holds {int(np.asarray(x)[idx])}"
            )
        return jnp.asarray(x).astype(bool)
    raise ValueError(
        f"occupancy must be a boolean array (True = occupied) or 0/1 integers, got dtype {x.dtype}; "
        "threshold an image first, e.g. with hpf_jax.load_map"
    )


def _is_2d(m) -> bool:
    """Whether ``m`` reads as one 2-D map (False for ragged rows: ``grid_array`` names those)."""
    try:
        return np.ndim(m) == 2
    except ValueError:
        return False


def as_goals(goal, occ):
    """Validate goal(s) against the grid(s); returns int32 (2,) or (B, 2)."""
    g = as_cells(goal, "goal", pairs=False)
    batched = occ.ndim == 3
    if batched:
        b = occ.shape[0]
        if g.shape == (2,):
            g = np.broadcast_to(g, (b, 2))
        if g.shape != (b, 2):
            raise ValueError(f"a batch of {b} maps needs goals of shape ({b}, 2) or (2,), got shape {g.shape}"
                             + ("; a (z, row, col) goal belongs to a voxel grid: hpf_jax.voxels.solve"
                                if g.shape == (3,) else ""))
    elif g.shape != (2,):
        raise ValueError(f"goal must be one (row, col) pair for a single map, got shape {g.shape}"
                         + ("; a (z, row, col) goal belongs to a voxel grid: hpf_jax.voxels.solve"
                            if g.shape == (3,) else ""))
    check_cells(g, occ, name="goal", batched=batched)
    return jnp.asarray(g, jnp.int32)


def check_free(occ):
    """Every map needs at least one free cell (the goal is one)."""
    has_free = np.atleast_1d(np.asarray(jnp.any(~occ, axis=(-2, -1))))
    if not np.all(has_free):
        i = int(np.argmin(has_free))
        raise ValueError(f"occupancy grid{_which(occ.ndim == 3, i)} has no free cell")


def _which(batched, i):
    return f" (map {i} of the batch)" if batched else ""
