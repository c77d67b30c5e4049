"""The stopping rules: convergence, the rounding floor, stagnation, max_iters, and the
guarantee that a solve always ends; chunked (progress) runs equal one-shot runs."""

import jax.numpy as jnp
import numpy as np
import pytest

import hpf_jax as hpf
import reference as ref
from hpf_jax import mapgen
from hpf_jax.solvers import core, lattice, methods


@pytest.fixture(scope="module")
def room64():
    return mapgen.structured_room(64, 64, seed=3)


def free_goal(grid):
    free = np.argwhere(~np.asarray(grid))
    return tuple(int(v) for v in free[len(free) // 3])


def test_sor_stops_at_rounding_floor_by_itself(room64):
    goal = free_goal(room64)
    sol = hpf.solve(room64, goal, method="sor", omega=1.85, tol=1e-16, max_iters=100_000, formulation="paper")
    assert int(sol.status) == hpf.Status.ROUNDING_FLOOR
    # Well before max_iters: the floor is reached, and the stop comes one window of at least
    # `patience` sweeps (tested every 8) after the last record, so at most that long after
    # the smallest change.
    window = max(sol.patience, int(sol.iterations) // core.WINDOW_SHARE)
    assert 0 <= int(sol.iterations) - int(sol.best_iteration) < window + 8
    assert int(sol.iterations) < 10_000
    # The floor is a few ulps of 1.0 (docs/paper-notes.md).
    assert 1e-16 <= float(sol.best_change) < 1e-14


def test_gauss_seidel_reaches_an_exact_fixed_point(room64):
    sol = hpf.solve(room64, free_goal(room64), method="gs", formulation="paper")
    assert int(sol.status) == hpf.Status.CONVERGED
    assert float(sol.change) == 0.0  # a sweep that changed no cell at all


def test_max_iters_status_and_throw(room64):
    goal = free_goal(room64)
    sol = hpf.solve(room64, goal, method="sor", max_iters=50, throw=False, formulation="paper")
    assert int(sol.status) == hpf.Status.MAX_ITERS
    assert int(sol.iterations) == 50
    with pytest.raises(hpf.SolveError, match="MAX_ITERS") as info:
        hpf.solve(room64, goal, method="sor", max_iters=50, formulation="paper")
    assert info.value.solution.iterations == 50  # nothing computed is lost


def test_loose_tolerance_converges(room64):
    goal = free_goal(room64)
    sol = hpf.solve(room64, goal, method="4-blsor", tol=1e-8, formulation="paper")
    assert int(sol.status) == hpf.Status.CONVERGED
    tight = hpf.solve(room64, goal, method="4-blsor", tol=1e-14, formulation="paper")
    assert int(sol.iterations) < 0.8 * int(tight.iterations)  # it stops earlier (112 against 200)
    # and its field is as close as that tolerance allows (3e-9 from the direct solve measured)
    exact = hpf.solve(room64, goal, method="direct", formulation="paper")
    np.testing.assert_allclose(np.asarray(sol.potential), np.asarray(exact.potential), rtol=0, atol=1e-7)


def test_history_added_to_settings_records_each_sweep(room64):
    # a history asked for on top of settings built without one: every sweep, no NaN gaps
    sol = hpf.solve(room64, free_goal(room64), settings=hpf.SolverSettings.paper(method="sor"), history=20,
                    max_iters=20, throw=False)
    assert sol.history.shape == (20,) and np.all(np.isfinite(np.asarray(sol.history)))


def test_history_records_each_sweep(room64):
    sol = hpf.solve(room64, free_goal(room64), method="sor", history=100, max_iters=60, throw=False, formulation="paper")
    h = np.asarray(sol.history)
    assert h.shape == (100,)
    assert np.all(np.isfinite(h[:60])) and np.all(np.isnan(h[60:]))
    assert h[59] == pytest.approx(float(sol.change))


def test_progress_chunks_give_the_same_result(room64):
    goal = free_goal(room64)
    seen = []
    chunked = hpf.solve(room64, goal, method="sor", progress=lambda k, c: seen.append((k, c)), formulation="paper")
    plain = hpf.solve(room64, goal, method="sor", formulation="paper")
    np.testing.assert_array_equal(np.asarray(chunked.potential), np.asarray(plain.potential))
    assert int(chunked.iterations) == int(plain.iterations)
    assert len(seen) >= 2 and seen[-1][0] == int(plain.iterations)
    assert all(k1 <= k2 for (k1, _), (k2, _) in zip(seen, seen[1:]))


def test_status_messages_say_what_to_do():
    for s in hpf.Status:
        assert len(s.message) > 30
    assert "max_iters" in hpf.Status.MAX_ITERS.message
    # a stagnated solve has backed omega off already: the message says so, and what is left
    stagnated = hpf.Status.STAGNATED.message
    assert "brought omega nearer 1" in stagnated and "'direct'" in stagnated and "patience" in stagnated


@pytest.mark.parametrize("formulation", ["flipped", "extended"])
def test_undamped_corridor_stalls_and_backs_omega_off(formulation):
    # Without wall damping, SOR at 1.85 carries rounding noise down one-cell corridors faster
    # than the field decays (``methods.wall_damped_omega``): the relative change stays near 2.
    # The solve stalls, and goes on with omega brought nearer 1 until it converges
    # (``core.backed_off``): twice here, 1.85 -> 1.595 -> 1.4165.
    maze = mapgen.perfect_maze(32, 32, corridor=1, wall=1, seed=4)
    goal = tuple(int(v) for v in np.argwhere(~maze)[0])
    sol = hpf.solve(maze, goal, method="sor", omega=1.85, formulation=formulation, damp_walls=False)
    assert sol.statuses == [hpf.Status.CONVERGED]
    assert float(sol.omega) == pytest.approx(1.0 + 0.7 ** 2 * 0.85, abs=1e-12)
    assert int(sol.stuck_cells) == 0


def test_undamped_corridor_in_log_form_stagnates_and_throws():
    # Undamped on that maze, the log form stalls at every omega the back-off tries (1.85
    # down to 1.29, measured): a real stagnation, far above the rounding level, reported as
    # one after the last back-off.
    maze = mapgen.perfect_maze(32, 32, corridor=1, wall=1, seed=4)
    goal = tuple(int(v) for v in np.argwhere(~maze)[0])
    kw = dict(method="sor", omega=1.85, formulation="log", damp_walls=False)
    sol = hpf.solve(maze, goal, throw=False, **kw)
    assert int(sol.status) == hpf.Status.STAGNATED
    assert float(sol.omega) == pytest.approx(1.0 + 0.7 ** 3 * 0.85, abs=1e-12)
    assert float(sol.best_change) > 1e-3
    with pytest.raises(hpf.SolveError, match="STAGNATED"):
        hpf.solve(maze, goal, **kw)
    damped = hpf.solve(maze, goal, method="sor", omega=1.85, formulation="log")
    assert hpf.Status(int(damped.status)).ok


def test_wall_damping_keeps_omega_only_where_the_window_is_free():
    """``methods.wall_damped_omega``: omega at the free cells whose 5 x 5 window holds no wall
    and no goal (the padded frame counts as wall), 1 everywhere else; checked against a
    plain loop over the window on random maps with free edges."""
    rng = np.random.default_rng(4)
    for density in (0.0, 0.02, 0.05):
        occ, goal = ref.random_map(rng, 13, 17, density=density, free_edges=True)
        problem = core.make_problem(jnp.asarray(occ), jnp.asarray(goal))
        free = np.asarray(problem.free)
        got = np.asarray(lattice.merge(methods.wall_damped_omega(lattice.split(problem.free), 1.7)))
        d = methods.DAMP_DISTANCE
        h, w = free.shape
        want = np.ones_like(got)
        for r in range(h):
            for c in range(w):
                window = free[np.arange(r - d, r + d + 1)[:, None] % h, np.arange(c - d, c + d + 1) % w]
                if window.all():
                    want[r, c] = 1.7
        assert (want == 1.7).any() and (want == 1.0).any()
        np.testing.assert_array_equal(got, want)
