"""The full-block methods ("2-blsor-full", "4-blsor-full"): every pair / 2 x 2 group is a block,
with its walls and goal as fixed values, and a sweep is its two group passes alone.

* every pattern's formula (4 of a pair, 16 of a 2 x 2 group) against numpy.linalg.solve of the
  free cells' system, its inverse nonnegative, and its relative precision kept when the inputs
  span hundreds of orders of magnitude (what the relative formulations need);
* each method in each formulation against the direct sparse solve of ``reference.py``;
* a batch against its maps solved alone, bit for bit; "extended" against "flipped";
* the sweep counts against a lexicographic numpy loop of the same block method (the group
  checkerboard is consistently ordered), and ``omega="auto"``'s Jacobi blocks against a
  dense block Jacobi matrix.
"""

import fractions
import itertools

import numpy as np
import pytest

import hpf_jax as hpf
import reference as ref
from hpf_jax import _batch
from hpf_jax.solvers import blocks, methods, omega as om, table

FULL = ("2-blsor-full", "4-blsor-full")
QUAD = [(0, 0), (0, 1), (1, 0), (1, 1)]
PAIR = [(0, 0), (0, 1)]
FORMS = ("paper", "flipped", "log", "extended")


def _formula(cells):
    if cells is QUAD:
        return blocks.four_point_pattern, blocks.four_point_block_fixed
    return blocks.two_point_pattern, blocks.two_point_block_fixed


def _rhs(cells, free, b, v):
    """Each free cell's rhs: its outside sum plus its fixed neighbours' values in the group."""
    out = []
    for i, ci in enumerate(cells):
        if free[i]:
            out.append(b[i] + sum(v[j] for j, cj in enumerate(cells)
                                  if not free[j] and abs(ci[0] - cj[0]) + abs(ci[1] - cj[1]) == 1))
    return np.array(out)


def _patterns(cells):
    return [p for p in itertools.product((False, True), repeat=len(cells)) if any(p)]


# ---------------------------------------------------------------- the pattern formulas


@pytest.mark.parametrize("cells", [PAIR, QUAD], ids=["pair", "quad"])
def test_every_pattern_solves_its_system(cells):
    make, solve = _formula(cells)
    rng = np.random.default_rng(11)
    assert len(_patterns(cells)) == 2 ** len(cells) - 1
    for free in _patterns(cells):
        a = blocks.group_system(cells, free)
        pattern = make(*free)
        for _ in range(20):
            b = rng.random(len(cells)) * 10.0 ** rng.uniform(-3, 3)
            v = rng.random(len(cells)) * 10.0 ** rng.uniform(-3, 3)
            # a fixed cell's own sum is never read: garbage there must not matter
            b = np.where(free, b, np.inf)
            x = np.array(solve(pattern, *b, *v))[list(free)]
            np.testing.assert_allclose(x, np.linalg.solve(a, _rhs(cells, free, b, v)), rtol=1e-14, atol=0)


@pytest.mark.parametrize("cells", [PAIR, QUAD], ids=["pair", "quad"])
def test_every_pattern_inverse_is_exact_and_nonnegative(cells):
    """The formula applied to unit right-hand sides gives the columns of the free system's
    inverse (an M-matrix: nonnegative); fixed values enter as their neighbours' rhs."""
    make, solve = _formula(cells)
    k = len(cells)
    shapes = {}
    for free in _patterns(cells):
        a = blocks.group_system(cells, free)
        inv = np.linalg.inv(a)
        assert np.all(inv >= 0)
        idx = [i for i in range(k) if free[i]]
        pattern = make(*free)
        got = np.zeros_like(inv)
        for q, j in enumerate(idx):
            e = np.eye(k)[j]
            got[:, q] = np.array(solve(pattern, *e, *np.zeros(k)))[idx]
        np.testing.assert_allclose(got, inv, rtol=1e-15, atol=1e-17)
        # a fixed cell's value v enters exactly like a unit rhs on its free neighbours
        for j in range(k):
            if not free[j]:
                e = np.eye(k)[j]
                x = np.array(solve(pattern, *np.zeros(k), *e))[idx]
                np.testing.assert_allclose(x, inv @ _rhs(cells, free, np.zeros(k), e), rtol=1e-15, atol=1e-17)
        shapes[free] = np.round(np.linalg.det(a)).astype(int)
    if cells is QUAD:
        # the kinds of system: 4 free (det 192), L of 3 (56), 2 neighbours (15), 2 diagonal or 1 (16, 4)
        assert sorted(set(shapes.values())) == [4, 15, 16, 56, 192]


def _exact(cells, free, b, v):
    """The exact solution in rationals: adj(A) rhs / det(A), from the float rhs as it is."""
    a = blocks.group_system(cells, free)
    det = int(np.round(np.linalg.det(a)))
    adj = np.round(np.linalg.inv(a) * det).astype(int)
    rhs = [fractions.Fraction(x) for x in _rhs(cells, free, b, v)]
    return [float(sum(int(adj[i, j]) * rhs[j] for j in range(len(rhs))) / det) for i in range(len(rhs))]


@pytest.mark.parametrize("cells", [PAIR, QUAD], ids=["pair", "quad"])
def test_relative_precision_whatever_the_sizes(cells):
    """Inputs from 1e-300 to 1: every output within a few ulps of the exact value, the small
    ones too (a formula with a cancelling subtraction loses them: the log and extended forms
    run the block on exp-shifted values of wildly different sizes)."""
    make, solve = _formula(cells)
    rng = np.random.default_rng(5)
    k = len(cells)
    for free in _patterns(cells):
        pattern = make(*free)
        for _ in range(30):
            b = 10.0 ** rng.uniform(-300, 0, k) * rng.integers(0, 2, k)
            v = 10.0 ** rng.uniform(-300, 0, k) * rng.integers(0, 2, k)
            rhs = _rhs(cells, free, b, v)
            x = np.array(solve(pattern, *b, *v))[list(free)]
            want = np.array(_exact(cells, free, b, v))
            # 1e-15: a few roundings; the rhs sums themselves are the same floats here
            np.testing.assert_allclose(x, want, rtol=4e-16 * 8, atol=0)
            assert np.all((x > 0) == (want > 0)) and np.all(x >= 0), (free, rhs)


def test_patterns_as_arrays_select_per_group():
    """One call with a different pattern in every element equals the calls one pattern each."""
    pats = _patterns(QUAD)
    masks = [np.array([p[i] for p in pats]) for i in range(4)]
    rng = np.random.default_rng(2)
    b, v = rng.random((4, len(pats))), rng.random((4, len(pats)))
    x = np.array(blocks.four_point_block_fixed(blocks.four_point_pattern(*masks), *b, *v))
    for e, p in enumerate(pats):
        one = np.array(blocks.four_point_block_fixed(blocks.four_point_pattern(*p), *b[:, e], *v[:, e]))
        np.testing.assert_array_equal(x[:, e][list(p)], one[list(p)])


def test_table_entries_and_no_point_pass():
    for name in FULL:
        m = table.get_method(name)
        assert m.full and m.iterative and m.relaxed and not m.paper
        assert name in hpf.METHODS and name in table.SWEEP_METHODS and name not in hpf.ITERATIVE_METHODS
    for name in ("2-blsor", "4-blsor"):
        assert not table.get_method(name).full
    # every cell lies in a group, so no cell is left for a point pass
    free = tuple(np.ones((3, 3), bool) for _ in range(16))
    no_goal = tuple(np.zeros((3, 3), bool) for _ in range(16))
    masks = methods.make_masks(free, table.get_method("4-blsor-full"), no_goal)
    assert not any(np.any(p) for p in masks.point) and len(masks.patterns) == 4


# ---------------------------------------------------------------- solves against spsolve


@pytest.fixture(scope="module")
def maps():
    """Six 13 x 17 maps: walls touching most groups, the goal anywhere, three with free edges."""
    rng = np.random.default_rng(21)
    ms = [ref.random_map(rng, 13, 17, free_edges=i % 2 == 1) for i in range(6)]
    occ = np.stack([m for m, _ in ms])
    goals = np.array([g for _, g in ms])
    exact = np.stack([ref.direct(o, tuple(g)) for o, g in zip(occ, goals)])
    flipped = np.stack([ref.direct(o, tuple(g), wall=0.0, goal_value=1.0) for o, g in zip(occ, goals)])
    return occ, goals, exact, flipped


@pytest.fixture(scope="module")
def solved(maps):
    occ, goals, _, _ = maps
    cache = {}

    def get(method, form):
        if (method, form) not in cache:
            cache[method, form] = hpf.solve(occ, goals, method=method, formulation=form)
        return cache[method, form]

    return get


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("method", FULL)
def test_matches_direct_solve(maps, solved, method, form):
    occ, goals, exact, flipped = maps
    sol = solved(method, form)
    assert np.all(sol.ok)
    if form == "paper":
        np.testing.assert_allclose(np.asarray(sol.potential), exact, rtol=0, atol=1e-12)
        return
    assert not np.any(np.isnan(np.asarray(sol.potential)))
    np.testing.assert_allclose(np.asarray(sol.to_paper()), exact, rtol=0, atol=1e-12)
    reach = np.asarray(sol.reachable)
    psi = np.exp(np.asarray(sol.log_distance()))
    assert np.max(np.abs(psi - flipped)[reach] / flipped[reach]) < 1e-12
    assert np.all(np.asarray(sol.stuck_cells) == 0)


@pytest.mark.parametrize("method", FULL)
def test_extended_takes_the_flipped_forms_sweeps(solved, method):
    """psi stays far above 1e-300 on these maps: "extended" is "flipped" scaled by powers of two."""
    flipped, ext = solved(method, "flipped"), solved(method, "extended")
    np.testing.assert_array_equal(np.asarray(ext.iterations), np.asarray(flipped.iterations))
    np.testing.assert_array_equal(np.asarray(ext.change), np.asarray(flipped.change))
    reach = np.asarray(ext.reachable)
    np.testing.assert_allclose(np.asarray(ext.potential)[reach], np.log(np.asarray(flipped.potential)[reach]),
                               rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("method", FULL)
def test_a_batch_equals_its_maps_solved_alone(maps, method, monkeypatch):
    """In the paper form at tol 1e-16, which stops at the rounding floor: any last-ulp
    difference between the batched and the single-map code would change the sweeps. The batch
    runs in one vmapped loop, as on an accelerator (on the CPU a batch's maps run one at a
    time through the single-map loop: ``_batch.default_width``)."""
    occ, goals, _, _ = maps
    monkeypatch.setattr(_batch, "default_width", lambda n_maps: n_maps)
    batch = hpf.solve(occ, goals, method=method, formulation="paper")
    for i in range(len(occ)):
        one = hpf.solve(occ[i], tuple(goals[i]), method=method, formulation="paper")
        assert int(one.iterations) == int(batch.iterations[i])
        assert int(one.status) == int(batch.status[i])
        np.testing.assert_array_equal(np.asarray(one.potential), np.asarray(batch.potential[i]))


# ---------------------------------------------------------------- groups across a wall


def far_side_of_a_wall(kind, h=34, w=62):
    """A 24 x 24 room cut in two by a thin wall, the goal in the top part, the other part
    reached only through a one-cell serpentine corridor of about 530 cells: the field on the
    far side of the wall lies about e^-830 below the near side's. ``kind`` "row": the wall is
    row 12, so the 2 x 2 groups of rows 12-13 hold wall cells whose outside neighbours lie on
    the near side and free cells on the far side. "diagonal": the wall is the anti-diagonal
    r + c = 25, so the groups on it hold one near and one far free cell on a diagonal."""
    occ = np.ones((h, w), bool)
    occ[1:25, 1:25] = False
    if kind == "row":
        occ[12, 1:25] = True
    else:
        for r in range(1, 25):
            occ[r, 25 - r] = True
    lanes = list(range(27, w - 2, 2))
    for i, c in enumerate(lanes):
        occ[1:h - 2, c] = False
        if i + 1 < len(lanes):
            occ[h - 3 if i % 2 == 0 else 1, c:c + 3] = False
    occ[0, 1:lanes[0] + 1] = False            # the near part to the corridor, along the top edge
    occ[h - 2, lanes[-1]] = False             # the corridor's end to the bottom edge
    occ[h - 1, 12:lanes[-1] + 1] = False
    occ[25:h - 1, 12] = False                 # and up into the far part
    return occ


@pytest.fixture(scope="module")
def far_sides():
    """The two maps of ``far_side_of_a_wall`` and the direct method's log psi on them."""
    occ = np.stack([far_side_of_a_wall("row"), far_side_of_a_wall("diagonal")])
    goals = np.array([(2, 2), (2, 2)])
    exact = hpf.solve(occ, goals, method="direct", formulation="extended")
    u = np.asarray(exact.log_distance())
    near, far = u[0, 11, 1:25], u[0, 13, 1:25]
    assert np.all(near - far > 760)  # the premise: beyond one float64 scale
    assert u[1, 12, 12] - u[1, 13, 13] > 760
    return occ, goals, u, np.asarray(exact.reachable)


@pytest.mark.parametrize("method, form", [("4-blsor-full", "extended"), ("4-blsor-full", "log"),
                                          ("2-blsor-full", "extended")])
def test_a_wall_between_fields_beyond_float64s_range(far_sides, method, form):
    """A group's update brings everything it reads to one scale. The values beside a thin
    wall can differ by more than float64's range (2^1022, about e^708) when the far side is
    reached by a long way round; a fixed cell's outside neighbours, or a second free cell
    across a diagonal wall, must not set the scale of the group's other cells (which would
    flush to 0, and the far part's field with them). The field must be the direct method's."""
    occ, goals, u, reach = far_sides
    sol = hpf.solve(occ, goals, method=method, formulation=form)
    assert np.all(sol.ok) and np.all(np.asarray(sol.stuck_cells) == 0)
    np.testing.assert_allclose(np.asarray(sol.log_distance())[reach], u[reach], rtol=0, atol=1e-9)


# ---------------------------------------------------------------- ordering and omega="auto"


def lexicographic_full(occ, goal, shape, omega, tol, max_iters=20_000):
    """Sweeps of a row-by-row numpy loop of the full-block method (groups in lexicographic
    order, each solved exactly with its fixed cells as known values) to a max change < tol."""
    occ, goal = ref.framed(occ, goal)
    fixed = occ.copy()
    fixed[goal] = True
    phi = np.ones(occ.shape)
    phi[goal] = 0.0
    gh, gw = shape
    cells = [(i, j) for i in range(gh) for j in range(gw)]
    groups = []
    # the solver's groups have even top-left corners in the map's own coordinates (framed: odd)
    for r in range(1, occ.shape[0] - 1, gh):
        for c in range(1, occ.shape[1] - 1, gw):
            members = [(r + i, c + j) for i, j in cells]
            free = [not fixed[rr, cc] for rr, cc in members]  # the frame holds the last ones
            if any(free):
                groups.append((members, free, np.linalg.inv(blocks.group_system(cells, free))))
    for k in range(1, max_iters + 1):
        old = phi.copy()
        for members, free, inv in groups:
            inside = set(m for m, f in zip(members, free) if f)
            rhs = []
            for (rr, cc), f in zip(members, free):
                if f:
                    rhs.append(sum(phi[rr + dr, cc + dc] for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))
                                   if (rr + dr, cc + dc) not in inside))
            t = inv @ np.array(rhs)
            for (m, tv) in zip([m for m, f in zip(members, free) if f], t):
                phi[m] += omega * (tv - phi[m])
        if np.max(np.abs(phi - old)) < tol:
            return k
    return max_iters


@pytest.mark.parametrize("method", FULL)
def test_sweep_counts_match_lexicographic_order(method):
    rng = np.random.default_rng(7)
    occ = np.zeros((16, 22), bool)
    occ[8, 3:18] = True
    occ[3:8, 7] = True
    occ |= rng.random(occ.shape) < 0.04
    occ = ref.with_border(occ)
    goal = tuple(int(v) for v in np.argwhere(~occ)[40])
    lex = lexicographic_full(occ, goal, table.get_method(method).group, 1.6, 1e-11)
    sol = hpf.solve(occ, goal, method=method, omega=1.6, tol=1e-11, formulation="paper", check_every=1)
    assert int(sol.status) == hpf.Status.CONVERGED
    assert abs(int(sol.iterations) - lex) <= 0.10 * lex, (method, int(sol.iterations), lex)


def dense_full_jacobi(occ, goal, shape):
    """B^-1 N on the goal's component, B every group's free-cell system (numpy, independent)."""
    free = ~np.array(occ, bool)
    free[goal] = False
    comp = np.zeros_like(free)
    stack = [(goal[0] + dr, goal[1] + dc) for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))]
    while stack:
        r, c = stack.pop()
        if 0 <= r < free.shape[0] and 0 <= c < free.shape[1] and free[r, c] and not comp[r, c]:
            comp[r, c] = True
            stack += [(r + dr, c + dc) for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1))]
    cells = [tuple(x) for x in np.argwhere(comp)]
    _, a = ref.five_point_matrix(cells)
    group = np.array([(r // shape[0]) * 10_000 + c // shape[1] for r, c in cells])
    b = np.where(group[:, None] == group[None, :], a, 0.0)
    return np.linalg.solve(b, b - a)


@pytest.mark.parametrize("method", FULL)
def test_auto_omega_uses_the_full_blocks(maps, method):
    occ, goals, exact, _ = maps
    theta, _, _, _ = om.estimate(occ, goals, method, batched=True, start="component")
    for i in range(len(occ)):
        jac = dense_full_jacobi(occ[i], tuple(goals[i]), table.get_method(method).group)
        want = np.max(np.abs(np.linalg.eigvals(jac)))
        assert abs(float(theta[i]) - want) < 1e-3, (i, float(theta[i]), want)
    if method == "4-blsor-full":
        sol = hpf.solve(occ, goals, method=method, omega="auto", formulation="paper")
        assert np.all(sol.ok) and np.all((np.asarray(sol.omega) > 1.0) & (np.asarray(sol.omega) < 2.0))
        np.testing.assert_allclose(np.asarray(sol.potential), exact, rtol=0, atol=1e-12)
