"""``voxels.solve``: the harmonic potential field of a (D, H, W) voxel grid."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._solve import _raise_on_failure
from .._x64 import require_x64
from ..formulations import get_formulation
from ..solution import Solution
from ..solvers import core, stencil
from ..solvers.settings import DEFAULT_MAX_ITERS, DEFAULT_PATIENCE, DEFAULT_TOL, default_method
from . import _sweeps

#: The methods in 3D: red-black point sweeps of the 7-point stencil, and the direct method.
METHODS = ("gs", "sor", "direct")
#: SOR's default omega in 3D. The 2D default (1.85) stagnates there: on generated 32^3 and
#: 64^3 buildings in the flipped form, omega 1.8 and above never brought the relative change
#: down (``benchmarks/RESULTS.md``), 1.7 reached the rounding floor.
DEFAULT_OMEGA_3D = 1.7


def solve(occupancy, goal, *, method: str | None = None, formulation: str = "extended", omega=None,
          tol: float = DEFAULT_TOL, max_iters: int = DEFAULT_MAX_ITERS, patience: int = DEFAULT_PATIENCE,
          damp_walls: bool | None = None, throw: bool = True) -> Solution:
    """The harmonic potential field of a 3D voxel grid: Laplace's equation on its free voxels
    (7-point stencil), occupied voxels and the space outside the grid at the wall value, the
    goal voxel at the goal value. A separate entry point from ``hpf_jax.solve``, where a 3-D
    array is a batch of 2D maps: here it is one voxel grid.

    Args:
      occupancy: (D, H, W) bool (True = occupied) or 0/1 integers; axis 0 is the height.
      goal: (3,) int voxel (z, row, col), free.
      method: "direct" (sparse LU on the CPU, every formulation; the default on the CPU),
        "sor" or "gs" (red-black sweeps; the default on an accelerator; "paper" and
        "flipped" only in 3D so far).
      formulation: "paper", "flipped", "log" or "extended" as in 2D ("log" and "extended":
        log(psi), complete far below float64's range; with the direct method only).
      omega: SOR's relaxation factor in (0, 2), default ``DEFAULT_OMEGA_3D`` (1.7); "gs" is
        omega = 1.
      tol, max_iters, patience: the 2D solver's stopping rule (``max_iters`` counts sweeps,
        or factorizations for "direct").
      damp_walls: omega = 1 next to walls and the goal (default: in the relative forms).
      throw: raise ``SolveError`` unless the solve ended CONVERGED or ROUNDING_FLOOR.

    Returns a ``Solution`` whose arrays are (D, H, W); ``stuck_cells`` counts free voxels
    with no strictly better face neighbour.
    """
    require_x64()
    occ = _as_grid(occupancy)
    g = _as_goal(goal, occ)
    method = default_method() if method is None else str(method).lower()
    if method not in METHODS:
        raise ValueError(f"unknown 3D method {method!r}: choose one of {', '.join(map(repr, METHODS))}")
    form = get_formulation(formulation)
    if method == "direct":
        if omega is not None:
            raise ValueError(f"method 'direct' takes no omega, got {omega!r}")
        sol = _direct(occ, g, form, max_iters, tol, patience)
    else:
        if form.never_underflows:
            raise ValueError(f"formulation {form.name!r} runs in 3D with method='direct' only so far; "
                             "the 3D sweeps run 'paper' and 'flipped'")
        if method == "gs":
            if omega not in (None, 1, 1.0):
                raise ValueError("method 'gs' is SOR with omega = 1; pass method='sor' to use another omega")
            omega = 1.0
        omega = DEFAULT_OMEGA_3D if omega is None else float(omega)
        if not 0.0 < omega < 2.0:
            raise ValueError(f"omega must lie in (0, 2) (SOR diverges otherwise), got {omega!r}")
        damp = form.relative_change if damp_walls is None else bool(damp_walls)
        sol = _sweep(occ, g, form, method, omega, tol, patience, max_iters, damp)
    if throw:
        _raise_on_failure(sol)
    return sol


def _sweep(occ, goal, form, method, omega, tol, patience, max_iters, damp):
    fn = _compiled_sweeps(form.name, damp)
    occ_j, goal_j = jnp.asarray(occ), jnp.asarray(goal, jnp.int32)
    goal_mask = stencil.at(occ.shape, goal_j)
    carry = fn(occ_j, goal_mask, jnp.float64(omega), jnp.float64(tol), jnp.int32(patience),
               jnp.int32(max_iters))
    reach = jnp.asarray(_reachable(occ, goal))
    potential = carry.phi
    stuck = core.stuck_mask(potential, ~occ_j, reach, goal_mask, form)
    return Solution(
        potential=potential, occupied=occ_j, reachable=reach, goal=goal_j, iterations=carry.k,
        change=carry.change, best_change=carry.best, best_iteration=carry.best_k,
        status=core.status_of(carry, jnp.float64(tol), jnp.int32(patience), form),
        stuck_cells=jnp.sum(stuck).astype(jnp.int32), omega=jnp.float64(omega),
        history=jnp.zeros((0,)), omega_iterations=jnp.int32(0), method=method,
        formulation=form.name, tol=tol, max_iters=max_iters, patience=patience)


@functools.lru_cache(maxsize=None)
def _compiled_sweeps(form_name, damp):
    return jax.jit(functools.partial(_sweeps.run, form=get_formulation(form_name), damp_walls=damp))


def _direct(occ, goal, form, max_iters, tol, patience):
    from .._solve import direct_map
    from ..solvers import direct

    cpu = jax.devices("cpu")[0]
    rounds = min(int(max_iters), direct.MAX_ROUNDS)
    with jax.default_device(cpu):
        system = jax.device_put(direct.system_for(~occ), cpu)
        out = direct_map(form.name, rounds, jnp.asarray(occ), jnp.asarray(goal, jnp.int32), system, cpu)
    return Solution(goal=jnp.asarray(goal, jnp.int32), omega=jnp.float64(jnp.nan), history=jnp.zeros((0,)),
                    omega_iterations=jnp.int32(0), method="direct", formulation=form.name, tol=tol,
                    max_iters=rounds, patience=patience, **out)


def _reachable(occ, goal):
    """Free voxels face-connected to the goal (a labelling on the host)."""
    from scipy import ndimage

    labels, _ = ndimage.label(~occ)
    return labels == labels[tuple(goal)]


def _as_grid(occupancy) -> np.ndarray:
    x = np.asarray(occupancy)
    if x.ndim != 3:
        raise ValueError(f"a voxel grid must be 3-D (D, H, W), got shape {x.shape}"
                         + ("; a 2D map goes to hpf_jax.solve" if x.ndim == 2 else ""))
    if x.size == 0:
        raise ValueError(f"voxel grid is empty (shape {x.shape})")
    if x.dtype == bool:
        out = x
    elif x.dtype.kind in "iu" and np.isin(x, (0, 1)).all():
        out = x.astype(bool)
    else:
        raise ValueError(f"a voxel grid must be boolean (True = occupied) or 0/1 integers, got dtype {x.dtype}")
    if out.all():
        raise ValueError("voxel grid has no free voxel")
    return out


def _as_goal(goal, occ) -> np.ndarray:
    g = np.asarray(goal)
    if g.shape != (3,) or g.dtype.kind not in "iu":
        raise ValueError(f"a voxel grid's goal must be three integers (z, row, col), got {goal!r}"
                         + (" (a 2D goal: this grid is 3-D)" if g.shape == (2,) else ""))
    d, h, w = occ.shape
    if not all(0 <= int(v) < n for v, n in zip(g, occ.shape)):
        raise ValueError(f"goal {tuple(int(v) for v in g)} lies outside the {d}x{h}x{w} voxel grid")
    if occ[tuple(g)]:
        raise ValueError(f"goal {tuple(int(v) for v in g)} lies on an occupied voxel")
    return g.astype(np.int64)
