"""The method table: every name resolves to one entry, and a new block shape is one entry
(here a throwaway vertical pair, 2 x 1), with masks, sweeps and omega='auto' derived from it."""

import numpy as np
import pytest

import hpf_jax as hpf
import reference as ref
from hpf_jax.solvers import blocks, table


def test_names_and_families():
    assert set(hpf.ITERATIVE_METHODS) == {"gs", "sor", "2-blsor", "4-blsor"}
    assert hpf.METHODS[-1] == "direct" and table.get_method("DIRECT").family == "direct"
    assert table.get_method("4-blsor").group == (2, 2)
    with pytest.raises(ValueError, match="unknown method 'jacobi'"):
        table.get_method("jacobi")


def test_a_new_block_shape_is_one_table_entry(monkeypatch):
    vertical = table.Method("2v-blsor", "sweep", "two-point block SOR, vertical pairs", group=(2, 1),
                            block=blocks.two_point_block)
    monkeypatch.setitem(table.TABLE, vertical.name, vertical)
    rng = np.random.default_rng(4)
    occ, goal = ref.random_map(rng, 13, 17)
    sol = hpf.solve(occ, goal, method="2v-blsor", formulation="paper")
    np.testing.assert_allclose(np.asarray(sol.potential), ref.direct(occ, goal), rtol=0, atol=1e-12)
    auto = hpf.solve(occ, goal, method="2v-blsor", formulation="paper", omega="auto")
    assert auto.ok and 1.0 < float(auto.omega) < 2.0
    # a shape that does not tile the 4 x 4 sub-lattice tile is refused clearly
    bad = table.Method("1x3", "sweep", "does not tile", group=(1, 3), block=None)
    monkeypatch.setitem(table.TABLE, bad.name, bad)
    with pytest.raises(ValueError, match="does not tile"):
        hpf.solve(occ, goal, method="1x3")
