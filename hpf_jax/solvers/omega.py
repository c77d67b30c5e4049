"""``omega="auto"``: each map's own optimal relaxation factor.

For a consistently ordered (block) SOR, the best omega is

    omega_opt = 2 / (1 + sqrt(1 - rho^2)),

rho the spectral radius of the method's (block) Jacobi iteration on the map's free cells:

* point methods ("sor"): J = D^-1 (L + U), x -> 0.25 * (sum of the 4 free neighbours);
* "2-blsor": J = B^-1 N, B the 2 x 2 block [[4, -1], [-1, 4]] on every grouped pair and 4 on
  the ungrouped free cells, N the couplings that leave a block (``blocks.two_point_block``);
* "4-blsor": the same with the 4 x 4 blocks of the 2 x 2 groups (``blocks.four_point_block``);
* "2-blsor-full", "4-blsor-full": every pair / 2 x 2 group is a block, B the free cells' own
  system in each group (its fixed cells hold 0 here, so they drop out; the pattern's exact
  inverse is ``Method.block`` with zero fixed values), and no cell is ungrouped.

Fixed cells (walls, border, padding, the goal) hold 0. The groups are the ones of
``methods.make_masks``: pairs (r, c), (r, c + 1) with c even, 2 x 2 groups with an even top-left
corner, used only where all their cells are free.

How rho is found. J is self-adjoint in the B inner product <x, y>_B = x . B y (B J = N is
symmetric), nonnegative, and its spectrum is symmetric about 0 (the orderings are 2-cyclic),
so its largest algebraic eigenvalue is its spectral radius. Plain power iteration converges
like (lambda_2 / rho)^k, hopeless in a big room (1 - lambda_2 / rho ~ 1e-4); the same products
fed to Lanczos converge like exp(-2 k sqrt(gap)) instead. So this is power iteration made
Krylov: restarted Lanczos in the B inner product, ``CYCLE`` products a cycle, each cycle
restarted from the Ritz vector of the largest Ritz value. It stops when that value changes by
less than ``RTOL`` (relative) between cycles, or after ``MAX_STEPS`` products; ``iterations``
counts the products with J (each a little dearer than one sweep).

Safety rule (what the estimate is of, and the margin):

1. The start vector is the goal's free neighbours, where the solve's first residual lives (all
   free cells start at the wall value, so the error is 1 - phi*, fed from the goal). The
   Krylov space is the one the solve's error explores, and the stop test ends the estimate at
   the eigenvalue cluster that error sees. A region far from the goal behind narrow doors (or
   cut off from it) holds an error below rounding in the "paper" formulation, so its larger
   eigenvalue never governs the solve and would only give an omega too large: measured on
   room1 (goal in a small room), the component's rho gives omega 1.908 and 341 sweeps, 1.85
   gives 207, the goal-seen rho 1.842 and 209.
2. The Ritz value theta never exceeds the largest eigenvalue (Courant-Fischer), so an
   unconverged estimate errs low, and omega below omega_opt is the expensive side of SOR's
   asymmetric cost. Where the estimate stops at the cap, rho is raised to theta + r,
   r = ||J y - theta y||_B the residual of the unit Ritz vector (an eigenvalue lies within r of
   theta). When the relative change test is met, theta is used as it is.
3. In the relative formulations ("flipped", "log", "extended") the automatic omega is capped
   at ``RELATIVE_OMEGA_MAX`` (an omega given by number is used as it is). There rounding is
   amplified relative to each cell's tiny value more the closer omega is to 2 (see
   ``core.RELATIVE_FLOOR_LEVEL``), and the sweeps are bounded below by the front of values
   crossing the map, not by rho. Measured on the project's rooms, above the cap the relative
   change stalled far above rounding (STAGNATED, before a stalled solve backed omega off)
   while the sweeps saved below it are few. It is
   a guard for maps like these, not a bound proven for all.
4. In the relative formulations the automatic omega is also at least ``RELATIVE_OMEGA_MIN``
   (the default 1.85). omega_opt is the asymptotic optimum of the undamped linear iteration;
   these forms relax cells near walls with omega = 1 (``methods.wall_damped_omega``) and most
   of their sweeps carry the front of values across the map, which a larger omega shortens.
   In a scan of omega on small rooms and mazes the best omega was never below omega_opt, and
   omega_opt below 1.85 mostly needed more sweeps than 1.85; in the paper form omega_opt was
   the best or close to it. The scan and its figures: ``benchmarks/RESULTS.md``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from . import core, lattice, methods
from .lattice import CELLS, T
from .settings import DEFAULT_OMEGA
from .table import get_method

#: Omega is clipped to this range.
OMEGA_MIN, OMEGA_MAX = 1.0, 1.999
#: The automatic omega's range in the relative formulations (rules 3 and 4 of the module docstring).
RELATIVE_OMEGA_MIN, RELATIVE_OMEGA_MAX = DEFAULT_OMEGA, 1.95
#: Lanczos steps per restart cycle.
CYCLE = 48
#: Stop when the largest Ritz value changes by less than this (relative) between cycles.
RTOL = 1e-6
#: At most this many products with J in all.
MAX_STEPS = 2016


def omega_from_rho(rho):
    """omega_opt = 2 / (1 + sqrt(1 - rho^2)) clipped to [1, 1.999]."""
    rho = jnp.clip(jnp.asarray(rho, jnp.float64), 0.0, 1.0)
    omega = 2.0 / (1.0 + jnp.sqrt(jnp.maximum(1.0 - rho * rho, 0.0)))
    return jnp.clip(omega, OMEGA_MIN, OMEGA_MAX)


# ---------------------------------------------------------------- the Jacobi operators


_STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1))


def _groups(method):
    """Per group: the group's cells (sub-lattice (a, b) of the 4 x 4 tile) in block order, the
    groups of ``methods.make_masks``; none for a point method."""
    m = get_method(method)
    if not m.blocks:
        return []
    return [methods.group_cells(corner, m.group) for corner in methods.group_corners(m.group)]


class Operator:
    """The (block) Jacobi iteration of one method on one padded map.

    A field is a (16, Hp/4, Wp/4) array of the sub-lattices of ``lattice.py`` (the solver's own
    layout: a group's cells all lie in one 4 x 4 tile, so the block parts are elementwise), 0 on
    fixed cells. ``n`` gives N x, ``b`` B x, ``b_inv`` B^-1 y, ``apply`` J x = B^-1 N x.
    """

    def __init__(self, occupancy, goal, method):
        problem = core.make_problem(occupancy, goal)
        free = problem.free
        self.method = method
        self.problem = problem
        self.free = jnp.stack(lattice.split(free))
        self.start = jnp.stack(lattice.split(problem.reachable & free))
        self.full = get_method(method).full
        self.groups = []  # (cells, ok mask); full-block methods: (cells, the group's pattern)
        for cells in _groups(method):
            if self.full:
                self.groups.append((cells, get_method(method).pattern(*(self.free[_i(c)] for c in cells))))
                continue
            ok = self.free[_i(cells[0])]
            for c in cells[1:]:
                ok = ok & self.free[_i(c)]
            self.groups.append((cells, ok))

    def _mates(self, x):
        """Sum over each grouped cell's neighbours inside its own block (0 elsewhere)."""
        out = [None] * len(CELLS)
        for cells, ok in self.groups:
            for c in cells:
                mates = [d for d in cells if abs(d[0] - c[0]) + abs(d[1] - c[1]) == 1]
                # full-block methods: every free cell is grouped; x is 0 on fixed mates
                ok_c = self.free[_i(c)] if self.full else ok
                out[_i(c)] = jnp.where(ok_c, sum(x[_i(d)] for d in mates), 0.0)
        zero = jnp.zeros_like(x[0])
        return jnp.stack([zero if o is None else o for o in out])

    def n(self, x):
        subs = tuple(x[i] for i in range(len(CELLS)))
        nb = jnp.stack([sum(lattice.at(subs, a, b, dr, dc) for dr, dc in _STEPS) for a, b in CELLS])
        nb = jnp.where(self.free, nb, 0.0)
        return nb - self._mates(x) if self.groups else nb

    def b(self, x):
        return 4.0 * x - self._mates(x) if self.groups else 4.0 * x

    def b_inv(self, y):
        if not self.groups:
            return 0.25 * y
        out = [0.25 * y[i] for i in range(len(CELLS))]
        solve = get_method(self.method).block
        for cells, ok in self.groups:
            if self.full:
                zero = jnp.zeros_like(y[0])
                xs = solve(ok, *[y[_i(c)] for c in cells], *[zero for _ in cells])
                for c, v in zip(cells, xs):
                    out[_i(c)] = jnp.where(self.free[_i(c)], v, 0.0)
                continue
            xs = solve(*[y[_i(c)] for c in cells])
            for c, v in zip(cells, xs):
                out[_i(c)] = jnp.where(ok, v, out[_i(c)])
        return jnp.stack(out)

    def apply(self, x):
        """J x."""
        return self.b_inv(self.n(x))


def _i(cell):
    return cell[0] * T + cell[1]


def to_grid(x):
    """(16, Hp/4, Wp/4) sub-lattices -> (Hp, Wp) grid."""
    return lattice.merge(tuple(x[i] for i in range(len(CELLS))))


# ---------------------------------------------------------------- restarted Lanczos


def _top_ritz(alpha, beta):
    """Largest eigenpair of the symmetric tridiagonal matrix (alpha diagonal, beta off)."""
    t = jnp.diag(alpha) + jnp.diag(beta[:-1], 1) + jnp.diag(beta[:-1], -1)
    vals, vecs = jnp.linalg.eigh(t)
    return vals[-1], vecs[:, -1]


def _cycle(op, v0, bv0, m):
    """m Lanczos steps in the B inner product from v0 (B-unit; bv0 = B v0).

    Returns (theta, Ritz vector y (B-unit), B y, residual ||J y - theta y||_B). B v is carried
    along (B (w / beta) = (B w) / beta), so a step costs one product with J and one with B.
    """

    def step(i, c):
        v_prev, bv_prev, v, bv, beta_prev, basis, alpha, beta = c
        basis = basis.at[i].set(v)
        w = op.apply(v)
        a = jnp.sum(w * bv)
        w = w - a * v - beta_prev * v_prev
        # one local reorthogonalisation (dots only: B v, B v_prev are at hand)
        w = w - jnp.sum(w * bv) * v - jnp.sum(w * bv_prev) * v_prev
        bw = op.b(w)
        bn = jnp.sqrt(jnp.maximum(jnp.sum(w * bw), 0.0))
        ok = bn > 1e-14  # else: an invariant subspace, theta is exact
        inv = jnp.where(ok, 1.0 / jnp.where(ok, bn, 1.0), 0.0)
        bn = jnp.where(ok, bn, 0.0)
        return (v, bv, w * inv, bw * inv, bn, basis, alpha.at[i].set(a), beta.at[i].set(bn))

    basis = jnp.zeros((m,) + v0.shape, v0.dtype)
    z = jnp.zeros((m,), jnp.float64)
    zero = jnp.zeros_like(v0)
    init = (zero, zero, v0, bv0, jnp.float64(0.0), basis, z, z)
    *_, basis, alpha, beta = jax.lax.fori_loop(0, m, step, init)
    theta, s = _top_ritz(alpha, beta)
    resid = jnp.abs(beta[-1] * s[-1])
    y = jnp.tensordot(s, basis, axes=1)
    by = op.b(y)
    ny = jnp.sqrt(jnp.maximum(jnp.sum(y * by), 1e-300))
    return theta, y / ny, by / ny, resid


def spectral_radius(occupancy, goal, method, *, cycle=CYCLE, rtol=RTOL, max_steps=MAX_STEPS, start="goal"):
    """Estimate rho of ``method``'s (block) Jacobi iteration on the goal's connected region.

    ``start="goal"`` (the default) starts from the goal's free neighbours, where the solve's
    first residual lives, so the Krylov space is the one the solve's own error explores;
    ``start="component"`` from 1 on every free cell connected to the goal (converges to the
    component's rho; used by the tests against dense eigenvalues).

    Returns (theta, residual, steps, converged): the largest Ritz value (a lower bound of rho),
    the B-norm residual of its Ritz vector, the products with J spent, and whether the relative
    change test was met (False: stopped at the cap). Jittable and vmappable.
    """
    op = Operator(occupancy, goal, method)
    v0 = op.start.astype(jnp.float64)
    if start == "goal":
        near = jnp.stack(lattice.split(op.problem.goal_mask.astype(jnp.float64)))
        nb = [sum(lattice.at(tuple(near), a, b, dr, dc) for dr, dc in _STEPS) for a, b in CELLS]
        v0 = jnp.where(op.free, jnp.stack(nb), 0.0)  # the goal's free neighbours
    return largest_ritz(op, v0, cycle=cycle, rtol=rtol, max_steps=max_steps)


def largest_ritz(op, v0, *, cycle=CYCLE, rtol=RTOL, max_steps=MAX_STEPS):
    """The restarted Lanczos of ``spectral_radius`` for any operator ``op`` (``op.apply`` J x,
    ``op.b`` B x, J self-adjoint in the B inner product, as ``Operator``) from the start field
    ``v0`` (0 where J has no row): (theta, residual, steps, converged) as there. The 3D solver
    uses it with its own operator (``voxels/_omega.py``)."""
    n0 = jnp.sqrt(jnp.sum(v0 * op.b(v0)))
    empty = n0 == 0
    v0 = v0 / jnp.where(empty, 1.0, n0)
    max_cycles = max(1, max_steps // cycle)

    def cond(c):
        k, theta, prev = c[:3]
        moving = jnp.abs(theta - prev) > rtol * jnp.abs(theta)
        return (k < max_cycles) & (moving | (k < 2)) & ~empty

    def body(c):
        k, theta, _, v, bv, _ = c
        t, y, by, r = _cycle(op, v, bv, cycle)
        return (k + 1, t, theta, y, by, r)

    init = (jnp.int32(0), jnp.float64(0.0), jnp.float64(-1.0), v0, op.b(v0), jnp.float64(0.0))
    k, theta, prev, _, _, resid = jax.lax.while_loop(cond, body, init)
    converged = (jnp.abs(theta - prev) <= rtol * jnp.abs(theta)) | empty | (resid == 0)
    theta = jnp.where(empty, 0.0, theta)
    return theta, resid, (k * cycle).astype(jnp.int32), converged


def safe_rho(theta, resid, converged):
    """The safety rule's margin: theta when converged, theta + r at the cap (module docstring)."""
    return jnp.clip(theta + jnp.where(converged, 0.0, resid), 0.0, 1.0)


def _auto_one(occupancy, goal, method):
    if not get_method(method).relaxed:
        return jnp.float64(1.0), jnp.int32(0)
    theta, resid, steps, converged = spectral_radius(occupancy, goal, method)
    return omega_from_rho(safe_rho(theta, resid, converged)), steps


@functools.lru_cache(maxsize=None)
def _compiled(method, batched):
    fn = functools.partial(_auto_one, method=method)
    if batched:
        fn = jax.vmap(fn)
    return jax.jit(fn)


@functools.lru_cache(maxsize=None)
def _compiled_rho(method, batched, start):
    fn = functools.partial(spectral_radius, method=method, start=start)
    if batched:
        fn = jax.vmap(fn)
    return jax.jit(fn)


def auto_omega(occ, goals, method, *, batched, relative=False):
    """Each map's optimal omega for ``method``: (omega, iterations), shapes () or (B,).

    ``occ``: (H, W) or (B, H, W) bool; ``goals``: (2,) or (B, 2) int. omega is float64 in
    [1, 1.999], or [``RELATIVE_OMEGA_MIN``, ``RELATIVE_OMEGA_MAX``] when ``relative`` (a
    formulation with a relative change); iterations (int32) counts the products with the
    Jacobi operator spent.
    """
    omega, steps = _compiled(method, bool(batched))(jnp.asarray(occ, bool), jnp.asarray(goals, jnp.int32))
    return finish_auto(omega, steps, relative)


def finish_auto(omega, steps, relative):
    """The rounding and the clip of ``auto_omega`` (jittable)."""
    # Quantise to 2**-32: the Lanczos dot products round differently with the batch size (last
    # ulps measured), and an omega a few ulps apart changes where the rounding floor is met.
    # Rounded, a map solved alone and inside a batch gets the same omega and the same sweeps.
    omega = jnp.round(omega.astype(jnp.float64) * 2.0**32) / 2.0**32
    if relative:
        omega = jnp.clip(omega, RELATIVE_OMEGA_MIN, RELATIVE_OMEGA_MAX)
    return omega, steps.astype(jnp.int32)


def estimate(occ, goals, method, *, batched=False, start="goal"):
    """``spectral_radius`` jitted (and vmapped for a batch): (theta, residual, steps, converged)."""
    return _compiled_rho(method, bool(batched), start)(jnp.asarray(occ, bool), jnp.asarray(goals, jnp.int32))
