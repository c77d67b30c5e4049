"""The "extended" formulation: mantissa and exponent per cell (``formulations.ExtendedFormulation``).

Its scalings are exact powers of two, so where the flipped form stays in float64's normal range
the two must take the same sweeps to the same stop; and the bit tricks that replace frexp and
ldexp must be exact over the whole range."""

import jax.numpy as jnp
import numpy as np
import pytest

import hpf_jax as hpf
from hpf_jax import formulations, mapgen


def test_pow2_is_exact_and_flushes_below_the_normal_range():
    k = np.arange(-1100, 1024, dtype=np.float64)
    got = np.asarray(formulations._pow2(jnp.asarray(k)))
    want = np.where(k >= -1022, np.ldexp(1.0, np.maximum(k, -1022).astype(int)), 0.0)
    np.testing.assert_array_equal(got, want)


def test_normalise_splits_exactly():
    rng = np.random.default_rng(0)
    r = rng.standard_normal(4000) * np.exp2(rng.integers(-1000, 1000, 4000).astype(float))
    e0 = rng.integers(-5000, 5000, 4000).astype(float)
    m, e = np.asarray(formulations._normalise(jnp.asarray(r), jnp.asarray(e0)))
    assert np.all((np.abs(m) >= 1.0) & (np.abs(m) < 2.0))
    assert np.all(e == np.round(e))
    # m * 2**(e - e0) == r exactly (e - e0 is the exponent of r, well inside ldexp's range).
    np.testing.assert_array_equal(np.ldexp(m, (e - e0).astype(int)), r)


def test_normalise_keeps_zero_inf_and_nan():
    r = jnp.asarray([0.0, -0.0, 5e-324, np.inf, -np.inf, np.nan])
    m, e = np.asarray(formulations._normalise(r, jnp.zeros(6)))
    assert np.all(m[:3] == 0.0) and np.all(e[:3] == formulations.ZERO_EXPONENT)
    assert m[3] == np.inf and m[4] == -np.inf and np.isnan(m[5])


# a point update and a block update (gs and 2-blsor are the same two formulas' patterns)
@pytest.mark.parametrize("method", ["sor", "4-blsor"])
def test_extended_takes_the_flipped_forms_sweeps(method):
    """On a room where psi stays above 1e-300, every sweep of "extended" is the flipped sweep
    scaled by powers of two: the same number of sweeps, the same stop, the same field."""
    grid = mapgen.structured_room(40, 48, seed=2)
    goal = tuple(int(v) for v in np.argwhere(~grid)[60])
    flipped = hpf.solve(grid, goal, method, formulation="flipped", throw=False)
    ext = hpf.solve(grid, goal, method, formulation="extended", throw=False)
    psi = np.asarray(flipped.potential)
    assert np.min(psi[np.asarray(flipped.reachable)]) > 1e-300  # the premise
    assert int(ext.iterations) == int(flipped.iterations)
    assert int(ext.status) == int(flipped.status)
    assert float(ext.change) == float(flipped.change)
    u = np.asarray(ext.potential)
    reach = np.asarray(ext.reachable)
    np.testing.assert_allclose(u[reach], np.log(psi[reach]), rtol=1e-15, atol=1e-15)
    assert np.all(u[~reach] == -np.inf)


def test_extended_agrees_with_log_beyond_float64():
    """On a one-cell maze psi falls far below 1e-308: "extended" and "log" solve the same
    equation, so their log fields agree to the stopping tolerance."""
    grid = mapgen.perfect_maze(64, 64, corridor=1, wall=1, seed=4)
    goal = tuple(int(v) for v in np.argwhere(~grid)[0])
    ext = hpf.solve(grid, goal, "sor", formulation="extended")
    log = hpf.solve(grid, goal, "sor", formulation="log")
    reach = np.asarray(ext.reachable)
    u, v = np.asarray(ext.potential)[reach], np.asarray(log.potential)[reach]
    assert np.min(u) < np.log(1e-308)
    np.testing.assert_allclose(u, v, rtol=1e-11)
