"""The explicit block formulas of the paper: eq. (11)-(12) and (15)-(16), with the errata of
``docs/paper-notes.md`` applied.

Each function maps the right-hand sides of one block system to its exact solution. They are
linear with positive weights, so they work unchanged on numpy or JAX arrays, on the linear
potential and on exp-shifted values in the log formulation (see ``formulations.py``).

The products are all by powers of two (exact; the full-block formulas' one inexact product
is fenced, ``_quotient``), so whether the compiler fuses a product and a
sum into one FMA cannot change the result: measured, the literal 6 * b1 + c1 of eq. (16) gave
4-BLSOR results that differed in the last ulp between batches of 8 and of 16 maps (XLA emitted
the two batch sizes differently), and so different sweep counts at the rounding floor.

The second half of the module: the blocks of the full-block methods beyond the paper, in
which a group holding walls or the goal is still a block, with those cells as fixed values.

Cell order inside a block follows the paper: for the two-point block, (r, c) then (r, c+1);
for the four-point block, 1 = (r, c), 2 = (r, c+1), 3 = (r+1, c), 4 = (r+1, c+1). Cells 1-4 and
2-3 are diagonal, not neighbours.
"""

import jax
import jax.numpy as jnp
import numpy as np

from . import stencil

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


def two_point_block(b1, b2, once=None):
    """Solve eq. (10) by eq. (12): b1, b2 are the sums of each cell's three outside neighbours.

    x1 = (3 b1 + c1) / 15 = (4 b1 + b2) / 15, x2 = (c1 + 3 b2) / 15, with c1 = b1 + b2.
    """
    return (4.0 * b1 + b2) / 15.0, (b1 + 4.0 * b2) / 15.0


def four_point_block(b1, b2, b3, b4, once=None):
    """Solve eq. (14) by eq. (16): b_k is the sum of cell k's two outside neighbours.

    x1 = (6 b1 + c1)/24, x2 = (6 b2 + c2)/24, x3 = (6 b3 + c2)/24, x4 = (6 b4 + c1)/24 with
    c1 = 2 (b2 + b3) + b1 + b4 and c2 = 2 (b1 + b4) + b2 + b3; this is the corrected inverse
    (1/24) [[7,2,2,1],[2,7,1,2],[2,1,7,2],[1,2,2,7]] (``docs/paper-notes.md``).
    """
    # Every output reads all four b (``once``: ``stencil.once_each``). A pair's two outputs
    # recomputing both sums was measured no slower than computing them once, so the pair
    # formulas leave theirs as they are.
    b1, b2, b3, b4 = stencil.once_each(once, b1, b2, b3, b4)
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


# ------------------------------------------------------------------ blocks with fixed cells
#
# The full-block methods ("2-blsor-full", "4-blsor-full") make every pair / 2 x 2 group a
# block, including those that hold walls or the goal. A group's fixed cells enter its system
# as known values: they move to the right-hand side of their free neighbours in the group, and
# the system is the free cells' own 5-point rows. Which cells are free is the group's
# *pattern* (4 of a pair, 16 of a 2 x 2 group), one per group, so the weights below are arrays
# selected by the pattern (``two_point_pattern``, ``four_point_pattern``, built once per solve).
#
# A block function here takes the pattern, then the sums of each cell's outside neighbours
# (s1, s2, ...), then the cells' own current values (v1, v2, ...; only the fixed cells' are
# read), and returns the cells' new values. The free cells' values are the exact solution of
# the free cells' system; the fixed cells' outputs are meaningless (the sweep keeps the fixed
# values). Exactness, as for the paper's formulas above: every product is by a power of two
# or by a per-group weight in {0, 1, 2}, and the masks enter by selects (all exact, so a fused
# multiply-add cannot change a result), but for the one by the reciprocal of the pattern's
# denominator (``_quotient``).
# Every inverse is nonnegative (the systems are M-matrices) and every formula is a
# nonnegative combination of its inputs (the one subtraction, 16 r - n r with n <= 2, is of
# exact multiples with a positive net weight, rounded once), so the relative formulations
# keep each cell's relative precision whatever the sizes of its neighbours.


def _quotient(x, inv, one):
    """x / d as (x times ``inv``, d's reciprocal rounded once) times ``one``, an array of 1.0
    that the compiler cannot see through (``_opaque_ones``): the product x * inv is rounded
    as written, never fused with the sum it feeds into one multiply-add (the product by 1.0
    may be: it is exact). Why: XLA's CPU backend fuses a product and a sum where it sees
    fit, differently in different programs, and an inexact product fused or not gives other
    last bits: the "extended" form would no longer give the "flipped" form's sweeps (it does,
    exactly, where every rounding is the same: its values are the flipped ones times powers
    of two). Why not a division: a quotient that several outputs of a group read, XLA's CPU
    backend would not compute inside the one kernel of a pass (``stencil.in_one_kernel``);
    it wrote such quotients out first, 16 kernels of their own a sweep, and a 4-BLSOR-full
    solve took 1.7x as long as SOR's instead of about 0.6x (a division of its own in each
    output: 0.7x; ``benchmarks/RESULTS.md``)."""
    return (x * inv) * one


def _opaque_ones(like):
    """An array of 1.0 of ``like``'s shape that XLA does not fold away (``_quotient``)."""
    return jax.lax.optimization_barrier(jnp.ones_like(like))


def adjacent(p, q):
    """Whether the (row, col) offsets p and q are 4-neighbours."""
    return abs(p[0] - q[0]) + abs(p[1] - q[1]) == 1


def group_system(cells, free):
    """The block system of a group's free cells: the 5-point rows of the free ``cells``
    ((row, col) offsets in block order) with ``free`` (one bool per cell), coupled where two
    free cells are neighbours (for the tests and the docs; the formulas below solve it)."""
    idx = [i for i, f in enumerate(free) if f]
    a = np.zeros((len(idx), len(idx)))
    for p, i in enumerate(idx):
        a[p, p] = 4.0
        for q, j in enumerate(idx):
            if adjacent(cells[i], cells[j]):
                a[p, q] = -1.0
    return a


def _where(m, x):
    """x where the mask m holds, an exact 0 elsewhere."""
    return jnp.where(m, x, 0.0)


def _fixed(m, v):
    """v where the mask m (free) does not hold: a fixed cell's value for its neighbours' rhs."""
    return jnp.where(m, 0.0, v)


def two_point_pattern(m1, m2):
    """The per-group weights of a pair from its free masks (bool arrays or bools): the masks and
    the reciprocal of the denominator 16 - m1 m2 (15 for a free pair, 16 for a lone free
    cell), and ones for ``_quotient``."""
    m1, m2 = jnp.asarray(m1, bool), jnp.asarray(m2, bool)
    inv = jnp.where(m1 & m2, 1.0 / 15.0, 1.0 / 16.0)
    return m1, m2, inv, _opaque_ones(inv)


def two_point_block_fixed(pattern, s1, s2, v1, v2, once=None):
    """The pair (r, c), (r, c + 1) with fixed cells (m1, m2 their free masks, s1, s2 the sums
    of their outside neighbours, v1, v2 their values). The free cells' system is
    4 x1 - m2 x2 = s1 + (1 - m2) v2, 4 x2 - m1 x1 = s2 + (1 - m1) v1, solved by

        x1 = (4 s1 + (s2 if m2 else 4 v2)) / (16 - m1 m2),   x2 likewise:

    a free pair is eq. (12), (4 s1 + s2) / 15; a lone free cell beside a fixed one is
    (4 s1 + 4 v2) / 16 = (s1 + v2) / 4, the point formula, exactly. (Where 2 is free, x1 needs
    2's rhs, and that is s2: 2's only group neighbour is 1, free.)"""
    m1, m2, inv, one = pattern
    return (_quotient(4.0 * s1 + jnp.where(m2, s2, 4.0 * v2), inv, one),
            _quotient(4.0 * s2 + jnp.where(m1, s1, 4.0 * v1), inv, one))


def four_point_pattern(m1, m2, m3, m4):
    """The per-group weights of a 2 x 2 group from its free masks (cells 1-4 in block order):
    the masks, n = m2 + m3, the reciprocal of the denominator (16 - n)^2 - n^2 m1 m4 (see
    ``four_point_block_fixed``) and ones for ``_quotient``."""
    m1, m2, m3, m4 = (jnp.asarray(m, bool) for m in (m1, m2, m3, m4))
    n = m2.astype(jnp.float64) + m3.astype(jnp.float64)
    den = (16.0 - n) ** 2 - n * n * (m1 & m4)
    inv = 1.0 / den
    return m1, m2, m3, m4, n, inv, _opaque_ones(inv)


def four_point_block_fixed(pattern, s1, s2, s3, s4, v1, v2, v3, v4, once=None):
    """The 2 x 2 group with fixed cells, every one of its 16 patterns in one formula.

    Cells 1 = (r, c), 2 = (r, c+1), 3 = (r+1, c), 4 = (r+1, c+1); m_k says cell k is free, s_k
    is the sum of its outside neighbours, v_k its value. A free cell's rhs b_k is s_k plus the
    values of its fixed neighbours in the group, and its row 4 x_k - sum(free neighbours' x)
    = b_k. Cells 2 and 3 are eliminated: x2 = (b2 + m1 x1 + m4 x4) / 4 and x3 likewise (both
    neighbour only 1 and 4). Put into the rows of 1 and 4 (times 4) with n = m2 + m3 free
    eliminated cells and r = 4 b + m2 b2 + m3 b3:

        (16 - n) x1 - n m4 x4 = r1,    -n m1 x1 + (16 - n) x4 = r4,

    so x1 = ((16 - n) r1 + n m4 r4) / ((16 - n)^2 - n^2 m1 m4) and x4 likewise, then x2 and
    x3 from the formula above. Cells 1 and 4 have the same group neighbours (2 and 3), so
    r1 = 4 s1 + c and r4 = 4 s4 + c share c = (b2 if m2 else 4 v2) + (b3 if m3 else 4 v3),
    with b2 = s2 + (v1 if 1 fixed) + (v4 if 4 fixed) and b3 likewise.

    That covers every pattern: all four free gives the corrected eq. (15) (den 192:
    x1 = (7 b1 + 2 b2 + 2 b3 + b4) / 24); three free with cell 4 (or 1) fixed, the L with its
    corner at 1 (or 4) (den 196: x1 = (4 b1 + b2 + b3) / 14, then x2 = (b2 + x1) / 4); three
    free with cell 3 (or 2) fixed, the L with its corner at 2 (or 3) (den 224:
    x1 = (15 b1 + 4 b2 + b4) / 56, the corner from x1 and x4); two neighbours free, the
    two-point formula (den 225: x1 = (4 b1 + b2) / 15); two diagonal cells, or one, the point
    formula (x1 = 16 r1 / 256 = b1 / 4 exactly, or x2 = b2 / 4). The products are by powers of
    two or by n in {0, 1, 2}, all exact, but for the one by the reciprocal of the denominator
    (``_quotient``). A fixed cell's own sum s_k is never read (selected
    out, not multiplied by 0), so it may hold anything, even inf.
    """
    m1, m2, m3, m4, n, inv, one = pattern
    s1, s2, s3, s4 = stencil.once_each(once, s1, s2, s3, s4)
    f14 = _fixed(m1, v1) + _fixed(m4, v4)     # the fixed ones of 2's and 3's group neighbours
    b2, b3 = s2 + f14, s3 + f14
    c = jnp.where(m2, b2, 4.0 * v2) + jnp.where(m3, b3, 4.0 * v3)
    r1 = 4.0 * s1 + c
    r4 = 4.0 * s4 + c
    x1 = _quotient(16.0 * r1 - n * r1 + n * _where(m4, r4), inv, one)
    x4 = _quotient(16.0 * r4 - n * r4 + n * _where(m1, r1), inv, one)
    y = _where(m1, x1) + _where(m4, x4)
    return x1, (b2 + y) / 4.0, (b3 + y) / 4.0, x4
