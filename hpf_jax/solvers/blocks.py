"""The explicit block formulas of the paper: eq. (11)-(12) and (15)-(16), with the errata of
``docs/paper-notes.md`` applied.

Each function maps the right-hand sides of one block system to its exact solution. They are
linear with positive weights, so they work unchanged on numpy or JAX arrays, on the linear
potential and on exp-shifted values in the log formulation (see ``formulations.py``).

The products are all by powers of two (exact), so whether the compiler fuses a product and a
sum into one FMA cannot change the result: measured, the literal 6 * b1 + c1 of eq. (16) gave
4-BLSOR results that differed in the last ulp between batches of 8 and of 16 maps (XLA emitted
the two batch sizes differently), and so different sweep counts at the rounding floor.

Cell order inside a block follows the paper: for the two-point block, (r, c) then (r, c+1);
for the four-point block, 1 = (r, c), 2 = (r, c+1), 3 = (r+1, c), 4 = (r+1, c+1). Cells 1-4 and
2-3 are diagonal, not neighbours.
"""

import numpy as np

#: The two-point block system of eq. (10): 4 x1 - x2 = b1, -x1 + 4 x2 = b2.
TWO_POINT_MATRIX = np.array([[4.0, -1.0], [-1.0, 4.0]])

#: The four-point block system of eq. (14), last row corrected to [0, -1, -1, 4] (``docs/paper-notes.md``).
FOUR_POINT_MATRIX = np.array(
    [
        [4.0, -1.0, -1.0, 0.0],
        [-1.0, 4.0, 0.0, -1.0],
        [-1.0, 0.0, 4.0, -1.0],
        [0.0, -1.0, -1.0, 4.0],
    ]
)


def two_point_block(b1, b2):
    """Solve eq. (10) by eq. (12): b1, b2 are the sums of each cell's three outside neighbours.

    x1 = (3 b1 + c1) / 15 = (4 b1 + b2) / 15, x2 = (c1 + 3 b2) / 15, with c1 = b1 + b2.
    """
    return (4.0 * b1 + b2) / 15.0, (b1 + 4.0 * b2) / 15.0


def four_point_block(b1, b2, b3, b4):
    """Solve eq. (14) by eq. (16): b_k is the sum of cell k's two outside neighbours.

    x1 = (6 b1 + c1)/24, x2 = (6 b2 + c2)/24, x3 = (6 b3 + c2)/24, x4 = (6 b4 + c1)/24 with
    c1 = 2 (b2 + b3) + b1 + b4 and c2 = 2 (b1 + b4) + b2 + b3; this is the corrected inverse
    (1/24) [[7,2,2,1],[2,7,1,2],[2,1,7,2],[1,2,2,7]] (``docs/paper-notes.md``).
    """
    # 6 b + c1 = 8 b - b + c1 written as 4 b + 2 b + c1: exact scalings only.
    c1 = 2.0 * (b2 + b3) + (b1 + b4)
    c2 = 2.0 * (b1 + b4) + (b2 + b3)
    return (
        (4.0 * b1 + 2.0 * b1 + c1) / 24.0,
        (4.0 * b2 + 2.0 * b2 + c2) / 24.0,
        (4.0 * b3 + 2.0 * b3 + c2) / 24.0,
        (4.0 * b4 + 2.0 * b4 + c1) / 24.0,
    )


def point(b1):
    """The point formula of eq. (3): the cell's value is a quarter of its neighbours' sum."""
    return (b1 / 4.0,)
