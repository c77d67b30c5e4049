"""``hpf.solve_problem``: the solve as a pure JAX function, inside a caller's jit and vmap,
equal to ``hpf.solve`` behind its checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hpf_jax as hpf
import reference as ref


@pytest.mark.parametrize("settings", [hpf.SolverSettings("sor"), hpf.SolverSettings.paper(omega="auto")],
                         ids=["sor-extended", "4-blsor-paper-auto"])
def test_inside_jit_and_vmap_equals_solve(settings):
    rng = np.random.default_rng(8)
    maps = [ref.random_map(rng, 13, 17, free_edges=True) for _ in range(3)]
    occ = np.stack([m for m, _ in maps])
    goals = np.array([g for _, g in maps])
    run = jax.jit(jax.vmap(lambda o, g: hpf.solve_problem(o, g, settings)))
    mine = run(jnp.asarray(occ), jnp.asarray(goals))
    theirs = hpf.solve(occ, goals, settings=settings)
    np.testing.assert_array_equal(np.asarray(mine.status), np.asarray(theirs.status))
    np.testing.assert_array_equal(np.asarray(mine.stuck_cells), np.asarray(theirs.stuck_cells))
    np.testing.assert_allclose(np.asarray(mine.omega), np.asarray(theirs.omega), rtol=0, atol=2.0 ** -32)
    a, b = np.asarray(mine.to_paper()), np.asarray(theirs.to_paper())
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_direct_is_refused_with_a_reason():
    with pytest.raises(ValueError, match="host work"):
        hpf.solve_problem(jnp.zeros((6, 6), bool), jnp.array([2, 2]), hpf.SolverSettings("direct"))


def test_host_labelling_finds_the_flood_fills_cells():
    """``hpf.solve`` labels the reachable cells on the host; the pure path floods them in JAX:
    the same cells, on maps with free edges, enclosed pockets and a mostly walled map."""
    from hpf_jax.solvers import core

    rng = np.random.default_rng(12)
    maps = [ref.random_map(rng, 13, 17, density=d, free_edges=True) for d in (0.1, 0.3, 0.45, 0.6)]
    for occ, goal in maps:
        problem = core.make_problem(jnp.asarray(occ), jnp.asarray(goal))
        host = core.reachable_host(occ, goal)
        np.testing.assert_array_equal(host, np.asarray(problem.reachable))
        assert host.sum() >= 1 and not host[occ.shape[0]:].any() and not host[:, occ.shape[1]:].any()
