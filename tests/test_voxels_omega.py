"""``omega="auto"`` in 3D (point SOR, paper form): the estimate against the dense spectral
radius of the 7-point Jacobi matrix, and the solve it gives against scipy's spsolve."""

import numpy as np
import pytest
from scipy import ndimage

from hpf_jax import voxels
from hpf_jax.voxels import _omega
from test_voxels import random_grid, reference

SHAPE = (6, 7, 8)
FACES = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]


def dense_rho(occ, goal):
    """The largest |eigenvalue| of J = (face neighbours) / 6 on the goal's component (its free
    voxels, the goal excluded), by numpy."""
    labels, _ = ndimage.label(~occ)
    comp = labels == labels[goal]
    comp[goal] = False
    index = {tuple(int(v) for v in c): k for k, c in enumerate(np.argwhere(comp))}
    j = np.zeros((len(index), len(index)))
    for c, k in index.items():
        for d in FACES:
            n = tuple(a + b for a, b in zip(c, d))
            if n in index:
                j[k, index[n]] = 1.0 / 6.0
    return float(np.max(np.abs(np.linalg.eigvalsh(j))))


@pytest.fixture(scope="module")
def grids():
    rng = np.random.default_rng(3)
    return [random_grid(rng, SHAPE, density=0.15) for _ in range(5)]


def test_auto_omega_is_the_optimum_of_the_dense_spectral_radius(grids):
    occ = np.stack([g for g, _ in grids])
    goals = np.array([goal for _, goal in grids])
    omega, steps = _omega.auto_omega(occ, goals)
    for (g, goal), om, n in zip(grids, np.asarray(omega), np.asarray(steps)):
        rho = dense_rho(g, goal)
        assert 0.5 < rho < 1.0  # these grids are not trivial
        assert om == pytest.approx(2.0 / (1.0 + np.sqrt(1.0 - rho * rho)), rel=1e-6)
        assert n > 0


def test_auto_solve_matches_spsolve_and_records_its_omega(grids):
    for g, goal in grids[:3]:
        sol = voxels.solve(g, goal, method="sor", formulation="paper", omega="auto", tol=1e-14)
        np.testing.assert_allclose(np.asarray(sol.potential), reference(g, goal, 1.0, 0.0), rtol=0, atol=1e-12)
        rho = dense_rho(g, goal)
        assert float(sol.omega) == pytest.approx(2.0 / (1.0 + np.sqrt(1.0 - rho * rho)), rel=1e-6)
        assert int(sol.omega_iterations) > 0


def test_auto_in_a_batch_equals_each_grid_alone(grids):
    occ = np.stack([g for g, _ in grids])
    goals = np.array([goal for _, goal in grids])
    batch = voxels.solve(occ, goals, method="sor", formulation="paper", omega="auto", batch=True)
    for i, (g, goal) in enumerate(grids):
        alone = voxels.solve(g, goal, method="sor", formulation="paper", omega="auto")
        assert float(batch.omega[i]) == float(alone.omega)
        assert int(batch.iterations[i]) == int(alone.iterations)
        np.testing.assert_array_equal(np.asarray(batch.potential[i]), np.asarray(alone.potential))
