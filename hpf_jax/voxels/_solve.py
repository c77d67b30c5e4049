"""``voxels.solve``: the harmonic potential field of a (D, H, W) voxel grid."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from .. import _batch
from .._cells import as_cells, grid_array
from .._solve import _raise_on_failure
from .._x64 import require_x64
from ..formulations import get_formulation
from ..solution import Solution
from ..solvers import core, stencil
from ..solvers.settings import (DEFAULT_MAX_ITERS, DEFAULT_PATIENCE, DEFAULT_TOL, MIN_OMEGA, check_flag, check_loop,
                                default_method, omega_values)
from . import _omega, _sweeps

#: The methods in 3D: the sweeps of ``_sweeps.METHODS`` (red-black point GS/SOR and block SOR
#: of pairs, 2x2 squares and 2x2x2 cubes), and the direct method.
METHODS = tuple(_sweeps.METHODS) + ("direct",)
#: SOR's default omega in 3D, for the point and the block methods. The 2D default (1.85)
#: stagnates there: on generated 32^3 and 64^3 buildings in the flipped form, point SOR at
#: omega 1.8 and above never brought the relative change down (``benchmarks/RESULTS.md``),
#: 1.7 reached the rounding floor.
DEFAULT_OMEGA_3D = 1.7
#: The 3D ``core.BUCKET_LIMIT``: an axis whose solver grid is at most this long is solved on
#: the grid of the next power of two (4, 8, 16, 32). Lower than in 2D: a voxel grid grows on
#: three axes (up to 8 times the voxels), and a 32^3 grid's sweeps already cost more than a
#: small map's.
BUCKET_LIMIT_3D = 32


def solve(occupancy, goal, *, method: str | None = None, formulation: str = "extended", omega=None,
          tol: float = DEFAULT_TOL, max_iters: int = DEFAULT_MAX_ITERS, patience: int = DEFAULT_PATIENCE,
          damp_walls: bool | None = None, check_every: int | None = None, throw: bool = True,
          batch: bool = False) -> Solution:
    """The harmonic potential field of a 3D voxel grid: Laplace's equation on its free voxels
    (7-point stencil), occupied voxels and the space outside the grid at the wall value, the
    goal voxel at the goal value. A separate entry point from ``hpf_jax.solve``, where a 3-D
    array is a batch of 2D maps: here it is one voxel grid, or with ``batch=True`` a batch.

    Args:
      occupancy: (D, H, W) bool (True = occupied) or 0/1 integers; axis 0 is the height.
        With ``batch=True``: (B, D, H, W), B grids of one shape.
      goal: (3,) int voxel (z, row, col), free; (B, 3) with ``batch=True``.
      method: "direct" (sparse LU on the CPU; the default on the CPU), or a sweep method:
        "sor" (the default on an accelerator) or "gs" (red-black point sweeps), "2-blsor"
        (pairs along the last axis), "4-blsor" (2x2 squares in the (H, W) plane), "8-blsor"
        (2x2x2 cubes): block SOR, each group's system solved exactly, the voxels of groups
        touching a wall or the goal by point SOR afterwards (the paper's algorithm); or
        "2-blsor-inline", "4-blsor-inline", "8-blsor-inline": those voxels updated one by one
        in their group's own pass, so a sweep is its two group passes (on the CPU, faster on
        large grids: ``benchmarks/RESULTS.md``). Every method runs every formulation.
      formulation: "paper", "flipped", "log" or "extended" as in 2D ("log" and "extended":
        log(psi), complete far below float64's range).
      omega: the relaxation factor in [0.01, 2), default ``DEFAULT_OMEGA_3D`` (1.7); "gs" is
        omega = 1. A solve that stalls (no new smallest change for 4 x ``patience`` sweeps
        above the rounding level) goes on from its field with omega brought nearer 1 (1.7 ->
        1.49 -> 1.34 -> 1.24, ``core.backed_off``; at the last omega the stopping rule alone
        decides), and ``Solution.omega`` is the last one used. Measured: "sor" at 1.7
        stagnated on a generated 128^3 building and "2-blsor" on a 64^3 one, in the relative
        forms, and both reached the rounding floor at 1.5-1.6 (``benchmarks/RESULTS.md``). ``omega="auto"``: each grid's optimal omega for
        "sor" in the "paper" formulation, from its point Jacobi iteration's spectral radius
        (``voxels/_omega.py``); refused for the other methods and formulations, for which no
        rule is measured in 3D.
      tol, max_iters, patience: the 2D solver's stopping rule (``max_iters`` counts sweeps,
        or factorizations for "direct").
      damp_walls: omega = 1 at voxels next to walls and the goal (default: in the relative forms).
      check_every: the sweeps run the stopping test every this many sweeps (default 8, as in
        2D: the sweeps between are bare, and a solve ends up to ``check_every - 1`` sweeps
        after a test every sweep would have stopped it).
      throw: raise ``SolveError`` unless the solve ended CONVERGED or ROUNDING_FLOOR (in a
        batch: unless every grid did; pass ``throw=False`` to read each grid's ``status``).
      batch: read ``occupancy`` as a batch (B, D, H, W) and ``goal`` as (B, 3). The sweeps run
        under ``jax.vmap`` of the one jitted loop (each grid keeps its own sweep count and
        status, and equals the same grid solved alone); "direct" solves the grids one by one.
        The batch runs in groups, each one vmapped loop that sweeps its grids until its
        slowest stops: on an accelerator one group of all the grids, on the CPU one grid at a
        time (``hpf_jax._batch.default_width``), so that a batch costs what its grids cost
        alone.

    A small grid is swept on a grid grown with occupied voxels to the next power of two per
    axis (``BUCKET_LIMIT_3D``), so that grids of nearby sizes share one compiled loop; the
    results are the grid's own shape and the same bit for bit.

    Returns a ``Solution`` whose arrays are (D, H, W) (with a leading B in a batch);
    ``stuck_cells`` counts free voxels with no strictly better face neighbour.
    """
    require_x64()
    check_flag(throw, "throw")
    occ = _as_grids(occupancy, check_flag(batch, "batch"))
    g = _as_goals(goal, occ, batch)
    method, form, (tol, max_iters, patience, every) = check_settings(method, formulation, omega, tol, max_iters,
                                                                     patience, check_every)
    if method == "direct":
        sols = [_direct(o, x, form, max_iters, tol, patience) for o, x in zip(occ, g)]
        sol = sols[0] if not batch else jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *sols)
    else:
        if not _sweeps.METHODS[method].relaxed:
            omega = 1.0
        spent = np.zeros(occ.shape[0], np.int32)
        # A small grid is solved on its bucket grid (as in 2D, ``core.bucket_shape``: grids of
        # nearby sizes share one compiled loop, the results the same bit for bit), cropped after.
        shape = occ.shape[1:]
        occ = core.on_bucket(occ, core.bucket_shape(shape, _sweeps.pad_shape, BUCKET_LIMIT_3D))
        if isinstance(omega, str):  # "auto", checked
            omega, spent = (np.asarray(x) for x in _omega.auto_omega(occ, g))
        else:
            omega = np.full(occ.shape[0], omega_values(DEFAULT_OMEGA_3D if omega is None else omega))
        damp = check_flag(damp_walls, "damp_walls", form.relative_change)
        sol = _sweep(occ, g, form, method, omega, spent, tol, patience, max_iters, damp, every)
        sol = dataclasses.replace(sol, **{name: core.off_bucket(getattr(sol, name), shape)
                                          for name in ("potential", "occupied", "reachable")})
        if not batch:
            sol = sol[0]
    if throw:
        _raise_on_failure(sol)
    return sol


def check_settings(method, formulation, omega, tol, max_iters, patience, check_every):
    """The settings of ``solve`` checked, before anything is built: (method, formulation,
    (tol, max_iters, patience, check_every)); a ValueError names a bad one. The command line
    calls it too, where it answers without a solve (a start that is the goal)."""
    method = default_method() if method is None else str(method).lower()
    if method not in METHODS:
        raise ValueError(f"unknown 3D method {method!r}: choose one of {', '.join(map(repr, METHODS))}")
    form = get_formulation(formulation)
    loop = check_loop(tol, max_iters, patience, check_every)
    if method == "direct":
        if omega is not None:
            raise ValueError(f"method 'direct' takes no omega, got {omega!r}; 'direct' is the default on the "
                             "CPU: pass a sweep method (method='sor') to relax")
        if check_every is not None:
            raise ValueError("method 'direct' has no sweeps: check_every is for the sweep methods")
        return method, form, loop
    if not _sweeps.METHODS[method].relaxed:
        if omega not in (None, 1, 1.0):
            raise ValueError("method 'gs' is SOR with omega = 1; pass method='sor' to use another omega")
    elif isinstance(omega, str):
        if omega.lower() != "auto":
            raise ValueError(f"omega must be a number in [{MIN_OMEGA}, 2) or 'auto', got {omega!r}")
        if method != "sor" or form.name != "paper":
            raise ValueError(f"omega='auto' in 3D is for method 'sor' in the 'paper' formulation, got "
                             f"{method!r} in {form.name!r}: give a number in [{MIN_OMEGA}, 2) (default "
                             f"{DEFAULT_OMEGA_3D}); no automatic rule is measured for the others")
    elif omega is not None and omega_values(omega).ndim:
        raise ValueError(f"omega in 3D is one number for every grid, got {omega!r}")
    return method, form, loop


def _sweep(occ, goals, form, method, omega, spent, tol, patience, max_iters, damp, check_every):
    """A batch (B, D, H, W) by the vmapped loop; a single grid runs as a batch of one, so that
    it is the same compiled code as inside a batch. ``omega``: (B,), each grid's; ``spent``:
    (B,), the Jacobi products an automatic omega took. The Solution's omega is each grid's
    last (smaller than the given one where the solve stalled and went on, ``core.backed_off``)."""
    # "gs" is "sor" at omega = 1, a traced argument: one compiled loop serves both
    reach = np.stack([stencil.component_host(~o, x) for o, x in zip(occ, goals)])
    occ_j, goals_j = jnp.asarray(occ), jnp.asarray(goals, jnp.int32)
    omega = jnp.asarray(omega, jnp.float64)
    b = occ.shape[0]
    # Groups of ``width`` grids, each group one vmapped loop: every grid of a group is swept
    # until the group's slowest stops, so on the CPU a group is one grid
    # (``_batch.default_width``), and on an accelerator the whole batch. Groups of one run
    # the loop compiled unbatched (``_compiled_sweeps``).
    width = _batch.default_width(b)
    fns = _compiled_sweeps("sor" if method == "gs" else method, form.name, damp, check_every, width == 1)
    scalars = jnp.float64(tol), jnp.int32(patience), jnp.int32(max_iters)
    parts = []
    for i in range(0, b, width):
        # A last group of fewer grids is filled up with copies of its first, so that every
        # group runs the one compiled width (a copy stops on the sweep its grid stops on, and
        # its results are dropped).
        n = min(width, b - i)
        take = np.concatenate([np.arange(i, i + n), np.full(width - n, i)])
        grids, gs, rs = occ_j[take], goals_j[take], jnp.asarray(reach[take])
        state = fns["run"](grids, gs, omega[take], *scalars)
        # each voxel's own held exponents, and the sweeps left before max_iters, where needed
        state, _ = _batch.go_on(fns, state, (grids, gs, omega[take], *scalars),
                                lambda s: np.asarray(fns["done"](s, omega[take], *scalars[:2])), max_iters)
        part = fns["finish"](state, grids, gs, rs, omega[take], *scalars[:2])
        parts.append(jax.tree.map(lambda x: x[:n], part))
    out = parts[0] if len(parts) == 1 else jax.tree.map(lambda *xs: jnp.concatenate(xs), *parts)
    return Solution(
        occupied=occ_j, reachable=jnp.asarray(reach), goal=goals_j,
        history=jnp.zeros((b, 0)), omega_iterations=jnp.asarray(spent, jnp.int32), method=method,
        formulation=form.name, tol=tol, max_iters=max_iters, patience=patience, **out)


def _finish(state, occ, goal, reach, omega, tol, patience, *, form):
    """The per-grid fields of the Solution from a loop's final state; ``omega`` the solve's
    first, and the result's the omega of its last sweeps (``core.backed_off``)."""
    potential = _sweeps.field(state, occ.shape, form)
    goal_mask = stencil.at(occ.shape, goal)
    stuck = core.stuck_mask(potential, ~occ, reach, goal_mask, form)
    return dict(potential=potential, iterations=state.k, change=state.change, best_change=state.best,
                best_iteration=state.best_k, status=core.status_of(state, tol, patience, form),
                stuck_cells=jnp.sum(stuck).astype(jnp.int32), omega=core.omega_after(omega, state.backoffs),
                held_iterations=state.held)


@functools.lru_cache(maxsize=None)
def _compiled_sweeps(method, form_name, damp, check_every, one: bool = False):
    """The vmapped pieces of a batch's solve: ``run`` (to the last whole stretch of
    ``check_every`` sweeps before max_iters, backing off omega on a stall, or to where a grid
    needs each voxel's own held exponent), ``cells`` (the loop that holds those, from
    there), ``tail`` (the sweeps left; these two compiled only when a solve needs them), ``done`` (stopped by
    the rule) and ``finish``. ``one``: for groups of one grid, the same (1, ...) arguments and
    results, each piece compiled unbatched on the grid inside: the vmapped loop at batch size
    one compiled about twice as long, for the same results bit for bit (``benchmarks/RESULTS.md``;
    the batch tests check that a batch equals its grids alone)."""
    form = get_formulation(form_name)
    kw = dict(method=method, form=form, damp_walls=damp)
    run = functools.partial(_sweeps.run, check_every=check_every, tail=check_every == 1, hold="tiles", **kw)
    cells = functools.partial(_sweeps.run_on, check_every=check_every, tail=check_every == 1, hold="cells", **kw)
    pieces = dict(
        run=(run, (0, 0, 0, None, None, None)),
        cells=(cells, (0, 0, 0, 0, None, None, None)),
        tail=(functools.partial(_sweeps.run_tail, **kw), (0, 0, 0, 0, None, None, None)),
        # stopped by the rule (not by a sweep limit)
        done=(lambda state, omega, tol, patience: core.done(state, omega, tol, patience, np.iinfo(np.int32).max,
                                                            form=form),
              (0, 0, None, None)),
        finish=(functools.partial(_finish, form=form), (0, 0, 0, 0, 0, None, None)),
    )
    if one:
        return {name: jax.jit(_batch.unbatched(fn, axes)) for name, (fn, axes) in pieces.items()}
    return {name: jax.jit(jax.vmap(fn, in_axes=axes)) for name, (fn, axes) in pieces.items()}


def _direct(occ, goal, form, max_iters, tol, patience):
    from .._solve import direct_maps
    from ..solvers import direct

    rounds = min(int(max_iters), direct.MAX_ROUNDS)
    out = direct_maps(form.name, rounds, np.asarray(occ)[None], jnp.asarray(goal, jnp.int32)[None])[0]
    return Solution(goal=jnp.asarray(goal, jnp.int32), omega=jnp.float64(jnp.nan), history=jnp.zeros((0,)),
                    omega_iterations=jnp.int32(0), held_iterations=jnp.int32(0), method="direct",
                    formulation=form.name, tol=tol, max_iters=rounds, patience=patience, **out)


def _as_grids(occupancy, batch) -> np.ndarray:
    """(B, D, H, W) bool: the batch, or the single grid as a batch of one."""
    x = grid_array(occupancy, "occupancy", "hpf_jax.voxels.load_npy(path), or the grid of "
                   "hpf_jax.voxels.load_binvox(path)")
    if batch:
        if x.ndim != 4:
            raise ValueError(f"batch=True takes a batch of voxel grids (B, D, H, W), got shape {x.shape}")
        if x.shape[0] == 0:
            raise ValueError("the batch of voxel grids is empty")
        return np.stack([_as_grid(g, f" {i}") for i, g in enumerate(x)])
    if x.ndim == 4:
        raise ValueError(f"a 4-D array {x.shape} is a batch of voxel grids: pass batch=True "
                         "(goals (B, 3)) to solve it as one")
    return _as_grid(x, "")[None]


def _as_goals(goal, occ, batch) -> np.ndarray:
    """(B, 3) int goals, checked against each grid."""
    g = np.asarray(goal)
    if batch:
        if g.shape != (occ.shape[0], 3):
            raise ValueError(f"batch=True takes one goal (z, row, col) per grid, shape ({occ.shape[0]}, 3), "
                             f"got {g.shape}")
        return np.stack([_as_goal(x, o, f" of grid {i}") for i, (x, o) in enumerate(zip(g, occ))])
    return _as_goal(goal, occ[0], "")[None]


def _as_grid(occupancy, which) -> np.ndarray:
    x = np.asarray(occupancy)
    if x.ndim != 3:
        raise ValueError(f"a voxel grid must be 3-D (D, H, W), got shape {x.shape}"
                         + ("; a 2D map goes to hpf_jax.solve" if x.ndim == 2 else ""))
    if x.size == 0:
        raise ValueError(f"voxel grid{which} is empty (shape {x.shape})")
    if x.dtype == bool:
        out = x
    elif x.dtype.kind in "iu":
        bad = ~np.isin(x, (0, 1))
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ValueError(f"a voxel grid must be boolean (True = occupied) or 0/1 integers; voxel {idx}"
                             f"{' of grid' + which if which else ''} holds {x[idx]}")
        out = x.astype(bool)
    else:
        raise ValueError(f"a voxel grid must be boolean (True = occupied) or 0/1 integers, got dtype {x.dtype}")
    if out.all():
        raise ValueError(f"voxel grid{which} has no free voxel")
    return out


def _as_goal(goal, occ, which) -> np.ndarray:
    try:  # integers, or integer-valued floats, as the 2D solve takes them
        g = as_cells(goal, "goal", pairs=False)
    except ValueError:
        g = None
    if g is None or g.shape != (3,):
        raise ValueError(f"a voxel grid's goal must be three integers (z, row, col), got {goal!r}"
                         + (" (a 2D goal: this grid is 3-D)" if np.shape(goal) == (2,) else ""))
    d, h, w = occ.shape
    if not all(0 <= int(v) < n for v, n in zip(g, occ.shape)):
        raise ValueError(f"goal{which} {tuple(int(v) for v in g)} lies outside the {d}x{h}x{w} voxel grid")
    if occ[tuple(g)]:
        raise ValueError(f"goal{which} {tuple(int(v) for v in g)} lies on an occupied voxel")
    return g.astype(np.int64)
