"""The red-black and group-checkerboard orderings are consistently ordered: their sweep counts
land within 10 % of a plain lexicographic numpy loop of the same method (tests/reference.py)."""

import numpy as np
import pytest

import hpf_jax as hpf
import reference as ref


def rooms():
    rng = np.random.default_rng(7)
    out = []
    for shape in [(18, 22), (21, 19)]:
        occ = np.zeros(shape, bool)
        occ[shape[0] // 2, 3 : shape[1] - 4] = True  # a wall with gaps at both ends
        occ[3 : shape[0] // 2, shape[1] // 3] = True
        occ |= rng.random(shape) < 0.04
        occ = ref.with_border(occ)
        free = np.argwhere(~occ)
        out.append((occ, tuple(int(v) for v in free[len(free) // 5])))
    return out


@pytest.mark.parametrize("method, omega", [("gs", 1.0), ("sor", 1.7), ("2-blsor", 1.7), ("4-blsor", 1.6)])
def test_sweep_counts_match_lexicographic_order(method, omega):
    tol = 1e-11
    for occ, goal in rooms():
        lex, _ = ref.lexicographic(occ, goal, method, omega, tol)
        sol = hpf.solve(occ, goal, method=method, omega=omega if method != "gs" else None, tol=tol, formulation="paper",
                        check_every=1)  # the exact sweep of convergence
        assert int(sol.status) == hpf.Status.CONVERGED
        mine = int(sol.iterations)
        assert abs(mine - lex) <= 0.10 * lex, (method, occ.shape, mine, lex)
