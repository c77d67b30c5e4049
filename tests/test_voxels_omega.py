"""omega in 3D: ``omega="auto"`` (point SOR, paper form), its estimate against the dense spectral
radius of the 7-point Jacobi matrix and its solve against scipy's spsolve; and the back-off
of omega in a solve that stagnates."""

import numpy as np
import pytest
from scipy import ndimage

from hpf_jax import Status as hpf_status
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


def test_a_stagnating_solve_goes_on_with_a_smaller_omega():
    """A 2 x 2 tube without wall damping at omega 1.85: over-relaxation carries rounding
    forward by about omega / 6 per voxel a sweep, faster than the field decays along the tube
    (2 - sqrt(3) = 0.27 per voxel), so the relative change stalls near 2 (STAGNATED at sweep
    944 before the back-off). Backed off twice (1.85 -> 1.595 -> 1.4165), it reaches the
    rounding floor, complete, and equals spsolve's field. Each back-off comes at the first
    stall (``core.stalling``), not after half the run: 1,288 sweeps in all, against 2,304
    when each omega ran until it stagnated."""
    grid = np.zeros((2, 2, 60), bool)
    sol = voxels.solve(grid, (0, 0, 0), method="sor", formulation="flipped", omega=1.85, damp_walls=False)
    assert int(sol.status) == hpf_status.ROUNDING_FLOOR
    assert float(sol.omega) == pytest.approx(1.0 + 0.7 * 0.7 * 0.85, abs=1e-12)
    assert int(sol.stuck_cells) == 0
    assert int(sol.iterations) < 2000
    exact = reference(grid, (0, 0, 0), 0.0, 1.0)
    np.testing.assert_allclose(np.asarray(sol.potential), exact, rtol=1e-6)
    # a solve that does not stagnate keeps its omega
    calm = voxels.solve(grid, (0, 0, 0), method="sor", formulation="flipped", omega=1.2, damp_walls=False)
    assert float(calm.omega) == 1.2
