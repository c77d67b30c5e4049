"""The sub-lattice layouts' neighbour shifts (2D ``lattice.at``, 3D ``voxels._sweeps.at``)
against a wrapped shift of the whole grid (``np.roll``): equal wherever a pass reads them, on
grids whose last row and column (layer) are padded walls holding one value, as the solver's
grids are."""

import itertools

import jax.numpy as jnp
import numpy as np
import pytest

from hpf_jax.solvers import lattice, stencil
from hpf_jax.voxels import _sweeps

WALL = -7.25  # any value the padded walls share


def padded_grid(rng, shape):
    """Random values with the last layer of every axis set to ``WALL``."""
    x = rng.normal(size=shape)
    for axis in range(len(shape)):
        idx = [slice(None)] * len(shape)
        idx[axis] = -1
        x[tuple(idx)] = WALL
    return x


def read_by_passes(shape, off):
    """The cells whose neighbour at ``off`` a pass keeps: all but those of the last layer of
    an axis with a +1 step (padded walls, whose updates are discarded)."""
    keep = np.ones(shape, bool)
    for axis, d in enumerate(off):
        if d == 1:
            idx = [slice(None)] * len(shape)
            idx[axis] = -1
            keep[tuple(idx)] = False
    return keep


@pytest.mark.parametrize("shape", [(8, 12), (16, 4), (4, 20)])
def test_2d_neighbours_are_the_wrapped_grid(shape):
    rng = np.random.default_rng(sum(shape))
    full = padded_grid(rng, shape)
    subs = lattice.split(jnp.asarray(full))
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        got = np.asarray(lattice.merge([lattice.at(subs, a, b, dr, dc) for a, b in lattice.CELLS]))
        want = np.roll(full, (-dr, -dc), axis=(0, 1))
        keep = read_by_passes(shape, (dr, dc))
        np.testing.assert_array_equal(got[keep], want[keep])
        if dr == -1:  # the frame above row 0 is the padded bottom row of walls
            np.testing.assert_array_equal(got[0], WALL)
        if dc == -1:
            np.testing.assert_array_equal(got[:, 0], WALL)


def test_2d_neighbours_with_leading_channels():
    """A formulation's channels (the extended form's mantissa and exponent) lead: each channel
    is shifted with its own wall value."""
    rng = np.random.default_rng(3)
    other = rng.normal(size=(8, 8))
    other[-1, :] = other[:, -1] = 2.0  # the second channel's walls hold another value
    full = np.stack([padded_grid(rng, (8, 8)), other])
    subs = lattice.split(jnp.asarray(full))
    got = np.asarray(lattice.merge([lattice.at(subs, a, b, -1, 0) for a, b in lattice.CELLS]))
    np.testing.assert_array_equal(got, np.roll(full, 1, axis=1))


@pytest.mark.parametrize("shape", [(4, 6, 8), (6, 4, 4)])
def test_3d_neighbours_are_the_wrapped_grid(shape):
    rng = np.random.default_rng(sum(shape))
    full = padded_grid(rng, shape)
    subs = _sweeps.split(jnp.asarray(full))
    for off in _sweeps.STEPS:
        got = np.asarray(_sweeps.merge([_sweeps.at(subs, cell, off) for cell in _sweeps.CELLS]))
        want = np.roll(full, tuple(-d for d in off), axis=(0, 1, 2))
        keep = read_by_passes(shape, off)
        np.testing.assert_array_equal(got[keep], want[keep])


def test_only_unit_shifts():
    with pytest.raises(ValueError, match="by -1 or \\+1"):
        stencil.shifted(jnp.zeros((4, 4)), 2, -1, 2)


def test_every_2d_step_pairs_with_one_sub_lattice():
    """Each step from each sub-lattice reads one other sub-lattice (the tile is 4 x 4)."""
    for (a, b), (dr, dc) in itertools.product(lattice.CELLS, ((-1, 0), (1, 0), (0, -1), (0, 1))):
        subs = tuple(jnp.full((2, 2), float(i)) for i in range(len(lattice.CELLS)))
        got = np.asarray(lattice.at(subs, a, b, dr, dc))
        assert got[1, 1] == ((a + dr) % 4) * 4 + (b + dc) % 4
