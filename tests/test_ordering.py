"""The red-black and group-checkerboard orderings are consistently ordered: their sweep counts
land within 10 % of a plain lexicographic numpy loop of the same method (tests/reference.py).
At omega = 1 the counts of point and block Gauss-Seidel lie far apart, so there the check also
tells a block method from point SOR (at the paper's omegas all methods take about the same
sweeps on these small rooms)."""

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
        lex = ref.lexicographic(occ, goal, method, omega, tol)[0]
        sol = hpf.solve(occ, goal, method=method, omega=omega if method != "gs" else None, tol=tol, formulation="paper",
                        check_every=1)  # the exact sweep of convergence
        assert int(sol.status) == hpf.Status.CONVERGED
        mine = int(sol.iterations)
        assert abs(mine - lex) <= 0.10 * lex, (method, occ.shape, mine, lex)


@pytest.mark.parametrize("method", ["2-blsor", "4-blsor", "2-blsor-full", "4-blsor-full"])
def test_block_gauss_seidel_takes_the_block_methods_sweeps(method):
    """Block Gauss-Seidel (omega = 1) against the lexicographic block loop of the paper's
    groups: within 10 %, where point Gauss-Seidel takes over 20 % more (a block method run as
    point SOR fails). The full-block methods, whose groups also hold walls, land there too."""
    tol = 1e-11
    for occ, goal in rooms():
        point = ref.lexicographic(occ, goal, "gs", 1.0, tol)[0]
        lex = ref.lexicographic(occ, goal, method.removesuffix("-full"), 1.0, tol)[0]
        assert lex < point / 1.2, (method, occ.shape, lex, point)  # the premise: they separate
        sol = hpf.solve(occ, goal, method=method, omega=1.0, tol=tol, formulation="paper", check_every=1)
        assert int(sol.status) == hpf.Status.CONVERGED
        mine = int(sol.iterations)
        assert abs(mine - lex) <= 0.10 * lex, (method, occ.shape, mine, lex, point)
