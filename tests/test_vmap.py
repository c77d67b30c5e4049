"""A batch solved in one vmapped call equals the same maps solved one by one.

On the CPU a batch's maps run one at a time through the single-map loop
(``_batch.default_width``); an accelerator runs them in one vmapped loop. The batch test here
runs that vmapped loop on the CPU (the width set to the batch), so that its results are
checked against the single-map loop's in the paper, log and extended forms."""

import numpy as np
import pytest

import hpf_jax as hpf
import reference as ref
from hpf_jax import _batch


@pytest.mark.parametrize("method, formulation", [("sor", "paper"), ("4-blsor", "paper"), ("sor", "log"),
                                                 ("4-blsor-full", "extended")])
def test_batch_equals_one_by_one(method, formulation, monkeypatch):
    monkeypatch.setattr(_batch, "default_width", lambda n_maps: n_maps)
    rng = np.random.default_rng(5)
    maps = [ref.random_map(rng, 13, 17) for _ in range(4)]
    # 16 maps (the 4 repeated): XLA emitted batches of 8 and of 16 differently, which once
    # changed 4-BLSOR's last ulps (see solvers/blocks.py); a batch of 4 did not show it.
    occ = np.stack([m for m, _ in maps] * 4)
    goals = np.array([g for _, g in maps] * 4)
    omegas = np.array([1.5, 1.85, 1.7, 1.2] * 4)
    batch = hpf.solve(occ, goals, method=method, omega=omegas, formulation=formulation)
    for i in range(4):
        one = hpf.solve(occ[i], tuple(goals[i]), method=method, omega=float(omegas[i]), formulation=formulation)
        np.testing.assert_array_equal(np.asarray(batch.potential[i]), np.asarray(one.potential))
        assert int(batch.iterations[i]) == int(one.iterations)
        assert int(batch.status[i]) == int(one.status)
        assert int(batch.stuck_cells[i]) == int(one.stuck_cells)
    # Indexing a batch gives a single-map Solution.
    assert batch[2].potential.shape == (13, 17)
    assert len(batch) == 16


def test_single_goal_broadcasts_over_a_batch():
    occ = np.zeros((3, 13, 17), bool)
    occ[1, 5, 2:10] = True
    sol = hpf.solve(occ, (3, 3), method="sor", formulation="paper")
    assert sol.goal.shape == (3, 2)
    assert np.all(np.asarray(sol.goal) == [3, 3])


def test_jax_arrays_pass_straight_through():
    import jax.numpy as jnp

    occ = jnp.zeros((2, 13, 17), bool).at[1, 6, 1:12].set(True)
    sol = hpf.solve(occ, jnp.array([[3, 3], [9, 9]]), method="sor", formulation="paper")
    assert np.all(sol.ok)
