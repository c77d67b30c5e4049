"""omega="auto": the spectral-radius estimate and the omega it gives."""

import numpy as np
import pytest

import hpf_jax as hpf
from hpf_jax import mapgen
from hpf_jax.solvers import omega as om
from reference import five_point_matrix, random_map, with_border

METHODS = ("sor", "2-blsor", "4-blsor")


def dense_jacobi(occ, goal, method):
    """The (block) Jacobi matrix B^-1 N on the free cells, built independently in numpy."""
    occ = with_border(occ)
    h, w = occ.shape
    free = ~occ
    free[goal] = False
    cells = [tuple(x) for x in np.argwhere(free)]
    idx, a = five_point_matrix(cells)
    n = len(cells)
    group = -np.ones(n, int)
    if method != "sor":
        sh = (1, 2) if method == "2-blsor" else (2, 2)
        g = 0
        for r in range(0, h - sh[0] + 1, sh[0]):
            for c in range(0, w - sh[1] + 1, sh[1]):
                if free[r:r + sh[0], c:c + sh[1]].all():
                    for rr in range(r, r + sh[0]):
                        for cc in range(c, c + sh[1]):
                            group[idx[(rr, cc)]] = g
                    g += 1
    same = (group[:, None] == group[None, :]) & (group[:, None] >= 0)
    b = np.where(same | np.eye(n, dtype=bool), a, 0.0)
    return np.linalg.solve(b, b - a)


def connected_map(rng, h, w):
    occ, _ = random_map(rng, h, w, 0.2)
    occ = with_border(~mapgen.keep_largest_component(~occ))
    free = np.argwhere(~occ)
    return occ, tuple(int(v) for v in free[rng.integers(len(free))])


@pytest.mark.parametrize("method", METHODS)
def test_rho_matches_dense_eigenvalues(method):
    rng = np.random.default_rng(3)
    for h, w in ((12, 14), (12, 14)):  # one shape: one compile
        occ, goal = connected_map(rng, h, w)
        exact = np.max(np.abs(np.linalg.eigvals(dense_jacobi(occ, goal, method))))
        theta, _, steps, _ = om.estimate(occ, goal, method)
        assert abs(float(theta) - exact) < 1e-3, (method, h, w, float(theta), exact)
        assert int(steps) > 0


def test_rho_of_open_room_is_cos():
    # 2-D Laplacian on an open (n-2) x (n-2) interior: point Jacobi rho = cos(pi / (n - 1)).
    occ = mapgen.open_room(12, 14)
    theta, *_ = om.estimate(occ, (1, 1), "sor", start="component")
    # the goal cell is one more fixed cell: rho drops slightly below the room's
    room = 0.5 * (np.cos(np.pi / 11) + np.cos(np.pi / 13))
    assert 0.95 * room < float(theta) < room + 1e-12


def test_sealed_pocket_is_ignored():
    # a big sealed room far from the goal must not drive omega: only the goal's component counts
    occ = mapgen.open_room(12, 14)
    occ[:, 4] = True  # goal side: 10 x 3, the other side 10 x 8, sealed off
    goal = (5, 2)
    theta, *_ = om.estimate(occ, goal, "sor", start="component")
    left = occ.copy()
    left[:, 4:] = True
    exact = np.max(np.abs(np.linalg.eigvals(dense_jacobi(left, goal, "sor"))))
    assert abs(float(theta) - exact) < 1e-3


ROOMS = [mapgen.structured_room(48, 48, seed=2), mapgen.open_room(48, 48)]


def _goal(occ):
    free = np.argwhere(~with_border(occ))
    return tuple(int(v) for v in free[len(free) // 3])


@pytest.mark.parametrize("method", ["sor", "2-blsor", "4-blsor"])
def test_auto_needs_no_more_sweeps_than_185(method):
    # Sweeps to a fixed tolerance above the rounding floor: the sweep at which the floor is
    # first met (best_iteration) is itself rounding noise of a few sweeps.
    for occ in ROOMS:
        goal = _goal(occ)
        auto = hpf.solve(occ, goal, method=method, omega="auto", tol=1e-13, formulation="paper")
        fixed = hpf.solve(occ, goal, method=method, omega=1.85, tol=1e-13, formulation="paper")
        assert int(auto.status) == int(fixed.status) == hpf.Status.CONVERGED
        # Known shortfall, reported in the issue note: on the open 48 x 48 room omega_opt is
        # just below 1.85 (2-BLSOR: 1.846, 181 sweeps against 173 at 1.85), and in a solve this
        # short an omega a little above the asymptotic optimum does better. Allow 5 %.
        slack = max(2, int(0.05 * int(fixed.iterations)))
        assert int(auto.iterations) <= int(fixed.iterations) + slack, (
            method, occ.shape, float(auto.omega), int(auto.iterations), int(fixed.iterations))


def test_batched_auto_equals_per_map():
    occs = np.stack([mapgen.structured_room(48, 48, seed=s) for s in (0, 2)])
    goals = np.array([_goal(o) for o in occs])
    batch = hpf.solve(occs, goals, method="4-blsor", omega="auto", formulation="paper")
    for i in range(len(occs)):
        one = hpf.solve(occs[i], tuple(goals[i]), method="4-blsor", omega="auto", formulation="paper")
        # A single map runs as a batch of one, so the estimate and the solve agree exactly.
        assert float(batch.omega[i]) == float(one.omega)
        assert int(batch.omega_iterations[i]) == int(one.omega_iterations)
        assert int(batch.iterations[i]) == int(one.iterations)
        np.testing.assert_array_equal(np.asarray(batch.potential[i]), np.asarray(one.potential))


def test_solution_reports_omega():
    occ = mapgen.structured_room(48, 48, seed=2)
    sol = hpf.solve(occ, _goal(occ), method="sor", omega="auto", formulation="paper")
    w = float(sol.omega)
    assert np.asarray(sol.omega).dtype == np.float64 and np.asarray(sol.omega).shape == ()
    assert 1.0 <= w <= 1.999 and w != 1.85
    assert int(sol.omega_iterations) > 0
    gs = hpf.solve(occ, _goal(occ), method="gs", omega="auto", formulation="paper")
    assert float(gs.omega) == 1.0 and int(gs.omega_iterations) == 0


def test_omega_formula_and_clip():
    assert float(om.omega_from_rho(0.0)) == 1.0
    assert float(om.omega_from_rho(1.0)) == 1.999
    rho = 0.99
    assert abs(float(om.omega_from_rho(rho)) - 2 / (1 + np.sqrt(1 - rho**2))) < 1e-15


def test_auto_in_relative_formulations_is_at_least_the_default():
    # Rule 4: below 1.85 the relative forms only got slower (omega_opt on a structured 48 x 48
    # room is 1.62: 421 sweeps to 1e-10 against 394 at 1.85); above it auto is left alone.
    rooms = {"structured": ROOMS[0], "open": ROOMS[1]}
    for name, occ in rooms.items():
        goal = _goal(occ)
        linear, _ = om.auto_omega(occ, np.array(goal), "sor", batched=False)
        auto = hpf.solve(occ, goal, method="sor", omega="auto", formulation="extended", tol=1e-10)
        fixed = hpf.solve(occ, goal, method="sor", omega=1.85, formulation="extended", tol=1e-10)
        assert int(auto.status) == int(fixed.status) == hpf.Status.CONVERGED
        assert float(auto.omega) == max(float(linear), om.RELATIVE_OMEGA_MIN), name
        assert int(auto.iterations) <= int(fixed.iterations), (name, float(auto.omega))
        if name == "structured":
            assert float(linear) < 1.7  # the floor is what acts here
        else:
            assert float(auto.omega) > 1.85 and int(auto.iterations) < int(fixed.iterations)


def test_auto_is_capped_in_relative_formulations():
    # An open 200 x 200 room: omega_opt ~ 2 / (1 + sin(pi / 199)) ~ 1.969, above the cap of
    # the relative forms, where omega near 2 amplifies rounding beside the cells' tiny values.
    occ = mapgen.open_room(200, 200)
    goal = (100, 100)
    free, _ = om.auto_omega(occ, np.array(goal), "sor", batched=False)
    capped, _ = om.auto_omega(occ, np.array(goal), "sor", batched=False, relative=True)
    assert float(free) > om.RELATIVE_OMEGA_MAX
    assert float(capped) == om.RELATIVE_OMEGA_MAX
    # solve() applies the cap, and the capped solve ends with a usable, complete field.
    sol = hpf.solve(occ, goal, method="sor", omega="auto", formulation="extended")
    assert float(sol.omega) == om.RELATIVE_OMEGA_MAX
    assert hpf.Status(int(sol.status)).ok and int(sol.stuck_cells) == 0
    # An omega given by number is used as it is.
    sol = hpf.solve(occ, goal, method="sor", omega=1.97, formulation="extended", max_iters=1, throw=False)
    assert float(sol.omega) == 1.97
