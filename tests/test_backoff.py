"""A 2D solve that stalls goes on from its field with a smaller omega (``core.backed_off``),
alone, in a batch, in chunks and as the pure ``solve_problem``, with the same sweeps in each.

The stalling map: a one-cell corridor (a 1 x 60 map; the solver's frame of walls closes it)
without wall damping at omega 1.85. Over-relaxation carries rounding forward by about
omega / 4 per cell a sweep, faster than the field decays along the corridor (about 0.27 per
cell), so the relative change of the flipped form stalls near 2 and the solve stagnates
(``methods.wall_damped_omega``). At a smaller omega it reaches its floor.
"""

import numpy as np
import pytest

import hpf_jax as hpf
from hpf_jax import _batch, _solve
from hpf_jax.solvers import core
from reference import direct

CORRIDOR = np.zeros((1, 60), bool)
STALLING = dict(formulation="flipped", omega=1.85, damp_walls=False, throw=False)
FIELDS = ("potential", "iterations", "status", "best_change", "best_iteration", "stuck_cells", "omega")


def same(a, b, i=None):
    for f in FIELDS:
        x = np.asarray(getattr(a, f))
        assert np.array_equal(x if i is None else x[i], np.asarray(getattr(b, f))), f


@pytest.mark.parametrize("method", ["sor", "4-blsor", "4-blsor-full", "2-blsor-full"])
def test_a_stalling_solve_backs_omega_off_and_reaches_its_floor(method):
    sol = hpf.solve(CORRIDOR, (0, 0), method=method, **STALLING)
    assert sol.ok, sol.statuses
    assert 1.0 < float(sol.omega) < 1.85
    # the omega reported is one of the back-off's steps: 1 + 0.7^n (1.85 - 1), n = 1 .. 3
    steps = [1.0 + 0.7 ** n * 0.85 for n in range(1, core.BACKOFFS + 1)]
    assert min(abs(float(sol.omega) - s) for s in steps) < 1e-12
    assert int(sol.stuck_cells) == 0
    exact = direct(CORRIDOR, (0, 0), wall=0.0, goal_value=1.0)  # psi: walls 0, goal 1
    assert exact[0, -1] < 1e-30  # the premise: a field far below its neighbours' rounding
    # to the accuracy of a stop at the relative forms' rounding floor (a relative change of
    # 1e-8 or less, ``core.RELATIVE_FLOOR_LEVEL``); measured 7e-9 at the far end
    np.testing.assert_allclose(np.asarray(sol.potential), exact, rtol=1e-7, atol=0)


@pytest.fixture
def no_back_off(monkeypatch):
    """The solver compiled again without back-offs, and again as it was after the test."""
    def fresh():
        _solve._compiled.cache_clear()
        _solve._compiled_one.cache_clear()

    fresh()
    monkeypatch.setattr(core, "BACKOFFS", 0)
    yield
    monkeypatch.undo()
    fresh()


def test_without_the_back_off_the_same_solve_stagnates(no_back_off):
    # the premise of the test above: the map does stall at 1.85
    sol = hpf.solve(CORRIDOR, (0, 0), method="sor", **STALLING)
    assert sol.statuses == [hpf.Status.STAGNATED]
    assert float(sol.omega) == 1.85


def test_a_solve_that_does_not_stall_keeps_its_omega():
    sol = hpf.solve(CORRIDOR, (0, 0), method="sor", **dict(STALLING, omega=1.2))
    assert sol.ok and float(sol.omega) == 1.2


@pytest.mark.parametrize("width", [1, 2])
def test_in_a_batch_and_in_chunks_each_map_backs_off_as_alone(width, monkeypatch):
    # two stalling maps and a calm one (a three-cell corridor, the goal in its middle), side by
    # side in slots and cut into chunks of 16 sweeps
    grids = np.ones((3, 5, 60), bool)
    grids[0, 2, :] = False            # the corridor
    grids[1, 1:4, :] = False          # a three-cell corridor
    grids[2, 2, :] = False
    goals = np.array([[2, 0], [2, 30], [2, 59]])
    kw = dict(STALLING, method="4-blsor-full")
    alone = [hpf.solve(grids[i], tuple(goals[i]), **kw) for i in range(3)]
    assert float(alone[0].omega) < 1.85 and float(alone[2].omega) < 1.85 and float(alone[1].omega) == 1.85
    monkeypatch.setattr(_batch, "default_width", lambda n: width)
    monkeypatch.setattr(_batch, "next_chunk", lambda chunk, seconds, every: 2 * every)
    chunks = []
    batch = hpf.solve(grids, goals, progress=lambda k, c: chunks.append(k), **kw)
    assert len(chunks) > 10
    for i, one in enumerate(alone):
        same(batch, one, i)


def test_the_pure_solve_backs_off_as_the_solver_does():
    settings = hpf.SolverSettings("sor", omega=1.85, formulation="flipped", damp_walls=False)
    pure = hpf.solve_problem(CORRIDOR, np.array([0, 0]), settings)
    sol = hpf.solve(CORRIDOR, (0, 0), settings=settings, throw=False)
    assert float(pure.omega) == float(sol.omega) < 1.85
    assert int(pure.iterations) == int(sol.iterations)
    np.testing.assert_allclose(np.asarray(pure.potential), np.asarray(sol.potential), rtol=1e-12)


@pytest.mark.parametrize("max_iters", [496, 497, 801, 803])
def test_a_solve_cut_off_at_or_after_a_back_off_is_the_same_in_chunks(max_iters, monkeypatch):
    # The corridor's SOR solve stagnates at sweep 496 and backs off there (a test every 8
    # sweeps), and again later. A limit of 497 or 803 leaves the last sweeps to the loop's
    # tail piece (``core.loop``), after a back-off; in chunks each stall lands at a chunk's
    # end or within one.
    kw = dict(STALLING, method="sor", max_iters=max_iters)
    one = hpf.solve(CORRIDOR, (0, 0), **kw)
    monkeypatch.setattr(_batch, "next_chunk", lambda chunk, seconds, every: 2 * every)
    chunked = hpf.solve(CORRIDOR, (0, 0), progress=lambda k, c: None, **kw)
    same(chunked, one)
    assert int(one.iterations) == max_iters
    if max_iters == 496:
        # stagnated at the sweep limit: reported as such, at the omega it ran with (no back-off
        # is left to try within the limit)
        assert one.statuses == [hpf.Status.STAGNATED] and float(one.omega) == 1.85
        assert np.isfinite(float(one.best_change))
    else:
        assert one.statuses == [hpf.Status.MAX_ITERS] and float(one.omega) < 1.85
