"""A sweep that measures its own change (``probe``, ``stencil.pass_change``): the same field
bit for bit as the unmeasured sweep, and the change the loop would take from the fields
before and after it (the largest ``form.change`` over every sub-lattice); 0 where the probe
is False. 2D and 3D, point and block methods (the paper's, whose cells are split between a
group pass and a point pass, and the full blocks), on random maps whose groups touch walls
and the goal, from a random field, in a linear and the extended form."""

import functools

import jax
import jax.numpy as jnp
import pytest

from hpf_jax.formulations import get_formulation
from hpf_jax.solvers import core, lattice, methods, stencil, table
from hpf_jax.voxels import _sweeps

import reference as ref


def _largest(form, before, after):
    return jnp.max(jnp.stack([jnp.max(form.change(o, n)) for o, n in zip(before, after)]))


@functools.partial(jax.jit, static_argnames=("method", "form", "dim"))
def _three_ways(phi, free, goal, probe, *, method, form, dim):
    """(unmeasured sweep, measured with a traced probe, measured with probe=True)."""
    omega = jnp.float64(1.8)
    unit = stencil.unit_of(omega)
    if dim == 2:
        meth = table.get_method(method)
        masks = methods.make_masks(free, meth, goal)
        om = methods.wall_damped_omega(masks.free, omega)
        sweep = functools.partial(methods.sweep, masks=masks, method=meth, form=form, omega=om, unit=unit)
    else:
        meth = _sweeps.METHODS[method]
        masks = _sweeps.make_masks(free, meth)
        sweep = functools.partial(_sweeps.sweep, masks=masks, method=meth, form=form,
                                  omega=(omega,) * len(_sweeps.CELLS), unit=unit)
    return sweep(phi), sweep(phi, probe=probe), sweep(phi, probe=True)


# The extended form (whose solver loop measures its sweeps this way) for every kind of pass;
# a linear form for the paper's block method, whose cells are split between two passes.
CASES = [(2, m, "extended") for m in ("sor", "4-blsor", "2-blsor", "4-blsor-full", "2-blsor-full")] + [
    (3, "sor", "extended"), (3, "8-blsor", "extended"), (3, "4-blsor-inline", "extended"), (2, "4-blsor", "paper")]


@pytest.mark.parametrize("dim, method, form_name", CASES)
def test_measured_sweep_is_the_sweep_and_its_change(dim, method, form_name):
    form = get_formulation(form_name)
    for seed in range(6):
        if dim == 2:
            grid, goal, start = ref.random_field(seed, (13, 18))
            prob = core.make_problem(jnp.asarray(grid), jnp.asarray(goal))
            phi = lattice.split(ref.start_state(prob.occupied, prob.goal_mask, start, form))
            free, goal_subs = lattice.split(prob.free), lattice.split(prob.goal_mask)
        else:
            grid, goal, start = ref.random_field(seed, (5, 6, 7))
            occupied, goal_mask = _sweeps.problem(jnp.asarray(grid), jnp.asarray(goal))
            phi = _sweeps.split(ref.start_state(occupied, goal_mask, start, form))
            free, goal_subs = _sweeps.split(~(occupied | goal_mask)), None
        for probe in (True, False):
            bare, (traced, change), (fixed, always) = _three_ways(phi, free, goal_subs, jnp.array(probe), method=method,
                                                                  form=form, dim=dim)
            for x in (traced, fixed):
                assert all(bool(jnp.array_equal(a, b)) for a, b in zip(bare, x)), (method, seed)
            expected = float(_largest(form, phi, bare))
            assert expected > 0.0  # a random field is far from the solution: every sweep moves it
            assert float(always) == expected
            assert float(change) == (expected if probe else 0.0)
