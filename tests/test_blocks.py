"""Each block formula of the paper (eq. 12, 16) against numpy.linalg.solve of its block system."""

import numpy as np

from hpf_jax.solvers import blocks


def test_two_point_block_solves_its_system():
    rng = np.random.default_rng(1)
    for _ in range(200):
        b = rng.normal(size=2) * 10 ** rng.uniform(-3, 3)
        x = np.array(blocks.two_point_block(*b))
        np.testing.assert_allclose(x, np.linalg.solve(blocks.TWO_POINT_MATRIX, b), rtol=1e-14, atol=1e-300)


def test_four_point_block_solves_its_system():
    rng = np.random.default_rng(2)
    for _ in range(200):
        b = rng.normal(size=4) * 10 ** rng.uniform(-3, 3)
        x = np.array(blocks.four_point_block(*b))
        np.testing.assert_allclose(x, np.linalg.solve(blocks.FOUR_POINT_MATRIX, b), rtol=1e-13, atol=1e-300)


def test_four_point_matrix_is_the_5_point_stencil_of_a_2x2_block():
    # Build the block system from the stencil itself: cells 1=(0,0) 2=(0,1) 3=(1,0) 4=(1,1).
    cells = [(0, 0), (0, 1), (1, 0), (1, 1)]
    a = np.zeros((4, 4))
    for i, (r, c) in enumerate(cells):
        a[i, i] = 4
        for j, (r2, c2) in enumerate(cells):
            if abs(r - r2) + abs(c - c2) == 1:
                a[i, j] = -1
    np.testing.assert_array_equal(a, blocks.FOUR_POINT_MATRIX)
    # The corrected inverse of docs/paper-notes.md (the paper's eq. 15 has a wrong last row).
    inv = np.array([[7, 2, 2, 1], [2, 7, 1, 2], [2, 1, 7, 2], [1, 2, 2, 7]]) / 24
    np.testing.assert_allclose(np.linalg.inv(a), inv, atol=1e-15)


def test_block_formulas_work_elementwise_on_arrays():
    rng = np.random.default_rng(3)
    b = rng.random((4, 5, 6))
    x = np.stack(blocks.four_point_block(*b))
    ref = np.einsum("ij,jkl->ikl", np.linalg.inv(blocks.FOUR_POINT_MATRIX), b)
    np.testing.assert_allclose(x, ref, rtol=1e-14)
