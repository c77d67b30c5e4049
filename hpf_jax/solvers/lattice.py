"""The grid as 16 interleaved sub-lattices: cell (4 I + a, 4 J + b) lives at [I, J] of
sub-lattice (a, b), i.e. ``phi[a::4, b::4]``.

Why 4 x 4: every update set of the four methods is a union of whole sub-lattices -
red / black points (a + b even / odd), the 2 x 2 groups of 4-BLSOR by the group checkerboard,
the horizontal pairs of 2-BLSOR by the pair checkerboard - so each pass is dense arithmetic
on quarter-by-quarter arrays, with a mask only for cells that are fixed or ungrouped, and no
scatter. A neighbour of a sub-lattice is another sub-lattice, shifted by one row or column
when the offset leaves the 4 x 4 tile. The shift is what frames the map: the grid is padded
with occupied cells to a multiple of 4 with at least one padded row at the bottom and one
padded column at the right (``core.pad_shape``), so the cells above row 0 and left of column 0
are that padding, as if the grid wrapped around (``stencil.shifted``).

The sweeps run on *framed* sub-lattices (``frame``): each with a frame of one cell holding
that wrap's fill, so that a neighbour's shift is a slice (``framed_at``), which XLA fuses
into a kernel with several outputs (``stencil.in_one_kernel``) where it would write a shift
out to memory first.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax.numpy as jnp

from . import stencil

T = 4  # tile size
CELLS = tuple((a, b) for a in range(T) for b in range(T))


def split(full):
    """(..., H, W) with H, W multiples of 4 -> tuple of 16 arrays (..., H/4, W/4), index 4 a + b.
    Leading axes (a formulation's channels) pass through."""
    return tuple(full[..., a::T, b::T] for a, b in CELLS)


def merge(subs):
    """Inverse of ``split``."""
    *lead, h4, w4 = subs[0].shape
    n = len(lead)
    stacked = jnp.stack(subs, axis=n).reshape(*lead, T, T, h4, w4)
    order = tuple(range(n)) + (n + 2, n, n + 3, n + 1)
    return stacked.transpose(order).reshape(*lead, h4 * T, w4 * T)


def at(subs, a, b, dr=0, dc=0):
    """The values at offset (dr, dc) from the cells of sub-lattice (a, b), |dr|, |dc| <= 4."""
    a2, b2 = a + dr, b + dc
    x = subs[(a2 % T) * T + (b2 % T)]
    si, sj = a2 // T, b2 // T  # -1, 0 or +1: which tile the neighbour lies in
    if si:
        x = stencil.shifted(x, si, -2, 2)
    if sj:
        x = stencil.shifted(x, sj, -1, 2)
    return x


def replace(subs, updates):
    """A new tuple with the sub-lattices of ``updates`` ({(a, b): array}) replaced."""
    out = list(subs)
    for (a, b), x in updates.items():
        out[a * T + b] = x
    return tuple(out)


def frame(subs):
    """Each sub-lattice (``split``) framed for the sweeps (``stencil.framed``)."""
    return tuple(stencil.framed(x, 2) for x in subs)


def unframe(framed):
    """Inverse of ``frame``."""
    return tuple(inside(x) for x in framed)


def inside(x):
    """One framed sub-lattice's own values."""
    return stencil.unframed(x, 2)


def framed_at(framed, a, b, dr=0, dc=0):
    """``at`` on framed sub-lattices, for the face steps the passes take: a slice, the same
    values wherever a pass keeps them (``stencil.framed``)."""
    a2, b2 = a + dr, b + dc
    return stencil.framed_at(framed[(a2 % T) * T + (b2 % T)], (a2 // T, b2 // T))


def reframe(old, x):
    """The framed sub-lattice ``old`` with its own values replaced by ``x``."""
    return stencil.reframed(old, x, 2)


class Framed(NamedTuple):
    """A sweep on framed state, ``step(framed, probe)``, as a sweep of plain state (a call
    frames, sweeps and unframes). ``core.loop`` frames its state once for a loop of
    stretches instead, or once for a share of held stretches (``enter``, ``leave``;
    ``core.stretch``)."""

    step: Callable
    enter: Callable = frame
    leave: Callable = unframe

    def __call__(self, phi, probe=None):
        out = self.step(self.enter(phi), probe)
        if probe is None:
            return self.leave(out)
        return self.leave(out[0]), out[1]
