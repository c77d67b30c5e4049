"""The exact solves of the 3D block systems on the 7-point stencil: a voxel, a pair along the
last axis, a 2 x 2 square in the (H, W) plane and the 2 x 2 x 2 cube.

A group of k voxels whose voxels are all free has the system ``(6 I - A) x = b``: A is the
adjacency of the group's voxels (a pair: one edge; a square: the 4-cycle; a cube: the cube
graph) and b_v the sum of voxel v's face neighbours outside the group. Each function below
maps (b_1, ..., b_k), in block order, to x.

Block order: row-major over the group's own offsets, so a group's voxels are the corners of
a hypercube {0, 1}^n (n = 1, 2, 3) numbered by the binary number of their offsets: pair
(c), square (r, c) = 1:(0,0), 2:(0,1), 3:(1,0), 4:(1,1), cube (z, r, c) with index
4 z + 2 r + c. Two voxels are face neighbours exactly when their indices differ in one bit.

The inverses, in closed form. The pair, square and cube graphs are the hypercubes Q_1, Q_2,
Q_3; the characters chi_S(x) = (-1)^(S . x), S in {0, 1}^n, are eigenvectors of Q_n's
adjacency with eigenvalue n - 2|S|, so 6 I - A has the eigenvalues 6 - n + 2|S| (the cube:
3, 5, 5, 5, 7, 7, 7, 9). The inverse is therefore

    G(x, y) = 2^-n  sum_S (-1)^(S . (x xor y)) / (6 - n + 2|S|),

which depends only on d = |x xor y|, the Hamming distance: G_d = 2^-n sum_k K_k(d) / (6 - n + 2k)
with the Krawtchouk numbers K_k(d) = sum_j (-1)^j C(d, j) C(n - d, k - j).

* pair (n = 1, eigenvalues 5, 7): G_0 = (1/5 + 1/7) / 2 = 6/35, G_1 = (1/5 - 1/7) / 2 = 1/35.
* square (n = 2, eigenvalues 4, 6, 6, 8): G_0 = (1/4 + 2/6 + 1/8) / 4 = 17/96,
  G_1 = (1/4 - 1/8) / 4 = 3/96, G_2 = (1/4 - 2/6 + 1/8) / 4 = 1/96.
* cube (n = 3, K(d) = (1, 3, 3, 1), (1, 1, -1, -1), (1, -1, -1, 1), (1, -3, 3, -1) for
  d = 0..3, over 3, 5, 7, 9): G_d = (105 K_0 + 63 K_1 + 45 K_2 + 35 K_3) / 2520, so
  G_0 = 464/2520 = 58/315, G_1 = 88/2520 = 11/315, G_2 = 32/2520 = 4/315, G_3 = 16/2520 = 2/315.

Check of the cube's: row v of (6 I - A) G at a voxel y at distance d from v reads 6 G_d minus
G at v's three neighbours, which lie at distances d - 1 (d of them) and d + 1 (3 - d):
d = 0: 6*58 - 3*11 = 315; d = 1: 6*11 - 58 - 2*4 = 0; d = 2: 6*4 - 2*11 - 2 = 0;
d = 3: 6*2 - 3*4 = 0. (``tests/test_voxels_blocks.py`` checks all three against
``numpy.linalg.solve``.)

Exactness, as in ``solvers/blocks.py``: every product is by a power of two (58 b = 32 b + 16 b
+ 8 b + 2 b, 11 s = 8 s + 2 s + s, 17 b = 16 b + b, 3 c = 2 c + c, 6 b = 4 b + 2 b), so
whether XLA fuses a product and a sum into one FMA cannot change a result; the integer
denominator enters once, by a division. Every weight is positive, so the formulas run
unchanged on exp-shifted values in the log form and on scaled mantissas in the extended one
(``formulations.Formulation.update``), keeping each voxel's relative precision.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..solvers import stencil


def point(b):
    """The 7-point formula: a voxel's value is a sixth of its six neighbours' sum."""
    return (b / 6.0,)


def pair_block(b1, b2, once=None):
    """The pair (z, r, c), (z, r, c + 1): x = (1/35) [[6, 1], [1, 6]] b."""
    return (4.0 * b1 + 2.0 * b1 + b2) / 35.0, (4.0 * b2 + 2.0 * b2 + b1) / 35.0


def square_block(b1, b2, b3, b4, once=None):
    """The 2 x 2 square in the (H, W) plane, voxels 1 = (r, c), 2 = (r, c + 1), 3 = (r + 1, c),
    4 = (r + 1, c + 1): x = (1/96) [[17, 3, 3, 1], [3, 17, 1, 3], [3, 1, 17, 3], [1, 3, 3, 17]] b.
    Voxels 1, 4 share the neighbours 2, 3 and the other way round: c14, c23 below."""
    b1, b2, b3, b4 = stencil.once_each(once, b1, b2, b3, b4)  # each read by every output
    c23 = b2 + b3
    c14 = b1 + b4

    def x(b, c, opposite):
        return (16.0 * b + b + (2.0 * c + c) + opposite) / 96.0

    return x(b1, c23, b4), x(b2, c14, b3), x(b3, c14, b2), x(b4, c23, b1)


def cube_block(*b, once=None):
    """The 2 x 2 x 2 cube, voxel 4 z + 2 r + c: x_v = (58 b_v + 11 s1 + 4 s2 + 2 s3) / 315,
    s_d the sum of b over the voxels at Hamming distance d from v."""
    if len(b) != 8:
        raise ValueError(f"the cube block takes 8 right-hand sides, got {len(b)}")
    b = stencil.once_each(once, *b)  # each read by every output
    out = []
    for v in range(8):
        s1 = b[v ^ 1] + b[v ^ 2] + b[v ^ 4]
        s2 = b[v ^ 3] + b[v ^ 5] + b[v ^ 6]
        own = (32.0 * b[v] + 16.0 * b[v]) + (8.0 * b[v] + 2.0 * b[v])
        out.append((own + (8.0 * s1 + 2.0 * s1 + s1) + (4.0 * s2 + 2.0 * b[v ^ 7])) / 315.0)
    return tuple(out)


def corners(n: int):
    """The offsets of the 2^n voxels of a group of n grouped axes, in block order."""
    return tuple(itertools.product(range(2), repeat=n))


def group_matrix(n: int) -> np.ndarray:
    """6 I - A of the hypercube Q_n (n = 1: pair, 2: square, 3: cube), in block order: the
    system the block formulas solve (for the tests and the docs)."""
    c = corners(n)
    a = 6.0 * np.eye(len(c))
    for i, x in enumerate(c):
        for j, y in enumerate(c):
            if sum(p != q for p, q in zip(x, y)) == 1:
                a[i, j] = -1.0
    return a
