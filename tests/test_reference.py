"""Every method, in every formulation, against a direct sparse solve of the same 5-point system
(scipy.sparse.linalg.spsolve) on many small random maps: obstacles, one-cell gaps, the goal
anywhere, odd and even sizes. Each batch of maps is solved in one call (on the CPU its maps
run one at a time through the single-map loop; tests/test_vmap.py checks the vmapped loop)."""

import numpy as np
import pytest

import hpf_jax as hpf
import reference as ref

# "edges" has the shape of "odd", so its cases reuse the loops compiled for them.
SHAPES = {"odd": (13, 17), "even": (14, 16), "edges": (13, 17)}


def random_batch(shape, n, seed, free_edges=False):
    rng = np.random.default_rng(seed)
    maps = [ref.random_map(rng, *shape, free_edges=free_edges) for _ in range(n)]
    occ = np.stack([m for m, _ in maps])
    goals = np.array([g for _, g in maps])
    return occ, goals


@pytest.fixture(scope="module")
def batches():
    out = {}
    for i, (name, shape) in enumerate(SHAPES.items()):
        # "edges": free cells on the map's own edge (the solver adds the walls around it)
        occ, goals = random_batch(shape, 8, seed=10 + i, free_edges=name == "edges")
        exact = np.stack([ref.direct(o, tuple(g)) for o, g in zip(occ, goals)])
        flipped = np.stack([ref.direct(o, tuple(g), wall=0.0, goal_value=1.0) for o, g in zip(occ, goals)])
        out[name] = (occ, goals, exact, flipped)
    return out


@pytest.mark.parametrize("method", hpf.METHODS)
@pytest.mark.parametrize("shape", list(SHAPES))
def test_paper_formulation_matches_direct_solve(batches, method, shape):
    occ, goals, exact, _ = batches[shape]
    sol = hpf.solve(occ, goals, method=method, formulation="paper")
    assert np.all(sol.ok)
    np.testing.assert_allclose(np.asarray(sol.potential), exact, rtol=0, atol=1e-12)


@pytest.mark.parametrize("method", hpf.METHODS)
@pytest.mark.parametrize("formulation", ["flipped", "log", "extended"])
@pytest.mark.parametrize("shape", ["odd", "edges"])
def test_complete_formulations_match_direct_solve(batches, method, formulation, shape):
    occ, goals, exact, flipped = batches[shape]
    sol = hpf.solve(occ, goals, method=method, formulation=formulation)
    assert np.all(sol.ok)
    assert not np.any(np.isnan(np.asarray(sol.potential)))
    np.testing.assert_allclose(np.asarray(sol.to_paper()), exact, rtol=0, atol=1e-12)
    # Relative accuracy of psi = 1 - phi against a direct solve with walls 0 and goal 1.
    reach = np.asarray(sol.reachable)
    psi = np.exp(np.asarray(sol.log_distance()))
    rel = np.abs(psi - flipped)[reach] / flipped[reach]
    # (at most 9e-15 measured on these maps, every method and form)
    assert np.max(rel) < 1e-12
    # The formulation's own conversion to psi gives the same values.
    np.testing.assert_allclose(np.asarray(sol.form.to_psi(sol.potential))[reach], psi[reach], rtol=1e-13)


def test_maximum_principle(batches):
    occ, goals, _, _ = batches["even"]
    sol = hpf.solve(occ, goals, method="4-blsor", formulation="paper")
    phi = np.asarray(sol.potential)
    free = ~np.asarray(sol.occupied)
    assert np.all(phi[free] >= 0.0) and np.all(phi[free] <= 1.0)
    # Strictly inside where the cell is reachable from the goal (and not the goal itself).
    reach = np.array(sol.reachable)
    for b, (r, c) in enumerate(goals):
        reach[b, r, c] = False
    assert np.all(phi[reach] > 0.0) and np.all(phi[reach] < 1.0)
