"""The stopping rule's bookkeeping on made-up change sequences (``core.advance`` and
``core.stop_reason``, no sweeps): a noisy floor must stop soon after it is reached, a slow
steady decay must not, nor a plateau while far rooms still fill, and stagnation needs half
the run without a record."""

import jax
import jax.numpy as jnp
import numpy as np

from hpf_jax import formulations
from hpf_jax.solvers import core
from hpf_jax.status import Status

EVERY = 8       # a test every 8 sweeps, as the default
PATIENCE = 64


def first_stop(changes, moving=None, form=formulations.EXTENDED, patience=PATIENCE):
    """Feed the changes of the tested sweeps 8, 16, 24, ... and return (sweep, status) of the
    first test at which the rule stops, or (None, None)."""
    changes = jnp.asarray(changes, jnp.float64)
    moving = jnp.zeros(changes.shape, bool) if moving is None else jnp.asarray(moving, bool)

    def step(c, x):
        change, mov = x
        c = core.advance(c, c.phi, c.k + EVERY, change, mov)
        return c, core.stop_reason(c, 0.0, jnp.int32(patience), 10**9, form)

    _, reasons = jax.jit(lambda: jax.lax.scan(step, core.start(jnp.float64(0.0), 0), (changes, moving)))()
    reasons = np.asarray(reasons)
    hit = np.flatnonzero(reasons != core.RUNNING)
    if not hit.size:
        return None, None
    return int((hit[0] + 1) * EVERY), Status(int(reasons[hit[0]]))


def test_noisy_floor_stops_within_a_tenth_of_the_sweeps():
    rng = np.random.default_rng(0)
    reach = 2400                                   # the floor is reached at this sweep
    k = np.arange(EVERY, 4000, EVERY)
    steady = 10.0 ** (-13 * k / reach)
    noise = 1e-13 * rng.uniform(0.5, 1.5, k.size)
    sweep, status = first_stop(np.maximum(steady, noise))
    assert status == Status.ROUNDING_FLOOR
    assert reach <= sweep <= 1.1 * reach


def test_slow_steady_decay_does_not_stop_early():
    # A decade every 300 sweeps (the slowest map measured near its floor), smooth to 5 % as
    # a steady decay is until rounding sets in: no stop while the change is still far above
    # the floor at 1e-14.
    rng = np.random.default_rng(1)
    k = np.arange(EVERY, 4000, EVERY)
    steady = 1e-6 * 10.0 ** (-k / 300.0)
    changes = np.maximum(steady * rng.uniform(0.95, 1.05, k.size), 1e-14 * rng.uniform(0.5, 1.5, k.size))
    sweep, status = first_stop(changes)
    assert status == Status.ROUNDING_FLOOR
    assert changes[sweep // EVERY - 1] < 1e-13 and sweep > 300 * 6


def test_plateau_while_far_rooms_fill_does_not_stop():
    # The relative change stays near 1e-4 (far cells still growing by that share a sweep) for
    # 3,000 sweeps, with cells arriving at every test for the first 500 sweeps (the front) and
    # now and then after; then it falls to its floor. No stop on the plateau: above the floor
    # level only stagnation could stop it, and the arrivals keep setting records.
    rng = np.random.default_rng(2)
    k = np.arange(EVERY, 6000, EVERY)
    changes = np.where(k < 3000, 1e-4 * rng.uniform(0.9, 1.1, k.size), 1e-13 * rng.uniform(0.5, 1.5, k.size))
    moving = (k < 500) | ((k < 3000) & (k % 200 == 0))     # the front, then stragglers
    sweep, status = first_stop(changes, moving)
    assert status == Status.ROUNDING_FLOOR and sweep > 3000


def test_stagnation_needs_half_the_run_without_a_record():
    # A stall far above the floor level: STAGNATED, and only once half the run brought nothing.
    k = np.arange(EVERY, 8000, EVERY)
    changes = np.where(k <= 1000, 10.0 ** (-3 * k / 1000), 1e-3)
    sweep, status = first_stop(changes)
    assert status == Status.STAGNATED
    # The last record came within the last 40 sweeps of the decay (a quarter below the one
    # before takes 32 sweeps at three decades per 1,000).
    assert 2 * (1000 - 40) <= sweep <= 2000 + EVERY


def test_paper_form_floor_uses_the_absolute_level():
    # The same floor, one level lower in the absolute (paper) form: 1e-9 is not a floor there.
    k = np.arange(EVERY, 3000, EVERY)
    assert first_stop(np.full(k.size, 1e-9), form=formulations.PAPER)[1] == Status.STAGNATED
    assert first_stop(np.full(k.size, 1e-9), form=formulations.EXTENDED)[1] == Status.ROUNDING_FLOOR


def test_a_huge_patience_never_stops():
    # "never stop early": patience up to int32's range, as a fixed-sweep benchmark uses
    k = np.arange(EVERY, 3000, EVERY)
    assert first_stop(np.full(k.size, 1e-3), patience=2**30) == (None, None)
    assert first_stop(np.full(k.size, 1e-13), patience=2**31 - 1) == (None, None)
