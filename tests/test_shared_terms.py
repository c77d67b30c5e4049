"""The block formulas' shared terms computed once (``stencil.computed_once``): a sweep with the
run-time unit gives the same values, bit for bit, as the sweep without it: the 2D and 3D
squares and the cubes (whose formulas compute terms once) in the formulations whose block
inputs differ (linear values, exp-shifted values, held exponents' scaled mantissas), the 2D
pairs in one form, on random maps whose groups touch walls and the goal.
(The unit changes how XLA splits the sweep into kernels, never what a cell holds.)

On the CPU the passes run in one kernel each and the sweeps leave the unit out
(``stencil.packs_passes``); the sweeps here are those of a backend that does not pack them,
where the unit is used."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hpf_jax.formulations import FLIPPED, get_formulation
from hpf_jax.solvers import core, lattice, methods, stencil, table
from hpf_jax.voxels import _sweeps

import reference as ref

SWEEPS = 6


@pytest.fixture(autouse=True)
def unpacked(monkeypatch):
    """The sweeps as on a backend whose passes are not packed into one kernel: there the unit
    is used (on the CPU it is not)."""
    monkeypatch.setattr(stencil, "packs_passes", lambda: False)  # read when a sweep is traced


def test_computed_once_is_exact_and_not_folded():
    unit = stencil.unit_of(jnp.float64(1.85))
    x = jnp.asarray(np.random.default_rng(0).standard_normal(100) * 1e300)
    assert float(unit) == 1.0
    assert bool(jnp.array_equal(stencil.computed_once(x, unit), x))
    # a traced omega keeps the division in the compiled program (a constant would fold it)
    text = jax.jit(lambda v, w: stencil.computed_once(v, stencil.unit_of(w))).lower(x, 1.7).compile().as_text()
    assert "divide" in text


@functools.partial(jax.jit, static_argnames=("method", "form", "unit", "held"))
def _run_2d(phi, free, goal_mask, omega, *, method, form, unit, held):
    meth = table.get_method(method)
    masks = methods.make_masks(lattice.split(free), meth, lattice.split(goal_mask))
    om = methods.wall_damped_omega(masks.free, omega)
    u = stencil.unit_of(omega) if unit else None
    if held:  # the extended form's sweeps with held exponents, as ``core.loop`` runs them
        settled = core.held_sweeps(lambda m, e: core.tile_align(m, e, u),
                                   lambda e: methods.tile_scales(e[0], meth),
                                   lambda e: methods.scales(e, masks, meth),
                                   lambda m, e: methods.align(m, e, meth, masks),
                                   lambda fs: methods.sweeps(lambda x, probe: methods.framed_sweep(
                                       x, masks, meth, FLIPPED, om, fs, u, probe)))
        m, e, _, held = settled.tiles(*zip(*(form.settle(p) for p in phi)))
        return held(m, SWEEPS)[0]
    return jax.lax.fori_loop(0, SWEEPS, lambda i, p: methods.sweep(p, masks, meth, form, om, unit=u), phi)


def _sweeps_2d(grid, goal, start, method, form, unit, held=False):
    prob = core.make_problem(jnp.asarray(grid), jnp.asarray(goal))
    phi = lattice.split(ref.start_state(prob.occupied, prob.goal_mask, start, form))
    return _run_2d(phi, prob.free, prob.goal_mask, jnp.float64(1.8), method=method, form=form, unit=unit, held=held)


# The pair formulas compute nothing once (measured no faster), so they are checked in one form.
CASES_2D = [("4-blsor", f) for f in ("paper", "log", "held")] + [("4-blsor-full", f) for f in ("paper", "flipped")] + [
    ("2-blsor", "paper"), ("2-blsor-full", "paper")]


@pytest.mark.parametrize("method, form", CASES_2D)
def test_2d_block_sweeps_unchanged(method, form):
    held = form == "held"
    f = get_formulation("extended" if held else form)
    for seed in range(3):
        grid, goal, start = ref.random_field(seed, (13, 18))
        a = _sweeps_2d(grid, goal, start, method, f, False, held)
        b = _sweeps_2d(grid, goal, start, method, f, True, held)
        assert all(bool(jnp.array_equal(x, y)) for x, y in zip(a, b)), (method, form, seed)


@functools.partial(jax.jit, static_argnames=("method", "form", "unit"))
def _run_3d(phi, free, omega, *, method, form, unit):
    meth = _sweeps.METHODS[method]
    masks = _sweeps.make_masks(_sweeps.split(free), meth)
    u = stencil.unit_of(omega) if unit else None
    om = (omega,) * len(_sweeps.CELLS)
    return jax.lax.fori_loop(0, SWEEPS, lambda i, p: _sweeps.sweep(p, masks, meth, form, om, unit=u), phi)


def _sweeps_3d(grid, goal, start, method, form, unit):
    occupied, goal_mask = _sweeps.problem(jnp.asarray(grid), jnp.asarray(goal))
    phi = _sweeps.split(ref.start_state(occupied, goal_mask, start, form))
    return _run_3d(phi, ~(occupied | goal_mask), jnp.float64(1.7), method=method, form=form, unit=unit)


@pytest.mark.parametrize("method, form", [("4-blsor", "flipped"), ("8-blsor", "flipped"), ("8-blsor", "extended"),
                                          ("8-blsor-inline", "extended")])
def test_3d_block_sweeps_unchanged(method, form):
    f = get_formulation(form)
    for seed in range(2):
        grid, goal, start = ref.random_field(seed, (5, 6, 7))
        a = _sweeps_3d(grid, goal, start, method, f, False)
        b = _sweeps_3d(grid, goal, start, method, f, True)
        assert all(bool(jnp.array_equal(x, y)) for x, y in zip(a, b)), (method, form, seed)
