"""Smooth paths: follow the gradient of the multilinearly interpolated field in sub-cell steps.

One engine for every number of dimensions (``follow``): ``streamline`` here for a 2D map
(bilinear, four corners) and ``hpf_jax.voxels.streamline`` for a voxel grid (trilinear,
eight corners) check their input and call it.

The field used is ``sol.log_distance()`` = log(1 - phi) (0 at the goal, -inf at walls), which
is well scaled in every formulation. Around a point, the 2^n surrounding cell centres are
shifted by their largest value and exponentiated, psi_i = exp(L_i - max): walls become 0
(their true boundary value) and nothing under- or overflows; the step follows the gradient
of the multilinear interpolation of these psi_i, which points the same way as the gradient
of the interpolated 1 - phi; each step's direction is the mean of the directions at its
start and at the end of a plain step (Heun's rule: along a one-cell corridor's crease
instead of a zigzag across it). The space outside the grid is a wall, as in the solve: the
field is padded with one layer of -inf. Where all 2^n values are -inf (the paper
formulation's flat, underflowed regions) or the gradient vanishes, the streamline is STUCK.

Coordinates are floats with cell i centred at i, so the cell holding a point p is
``floor(p + 0.5)``. No step, and not the last hop to the goal, passes through an occupied cell
or between two occupied cells that touch at a corner (the 4-connected field and the trace
treat such a wall as closed; ``free_segment``): a blocked step is shortened, then slid along
the wall by dropping one (in 3D also two) of its components, the candidate closest to the
gradient's direction winning.
"""

from __future__ import annotations

import itertools
import math
import sys
from typing import NamedTuple

import numpy as np

from ..solvers.settings import check_integer
from ._trace import PathStatus, check_map_solution, check_resolution

__all__ = ["Streamline", "streamline", "follow"]


class Streamline(NamedTuple):
    """``points``: (n, 2) float (row, col) (from ``voxels.streamline``: (n, 3), (z, row, col)),
    first the start, last the goal when reached;
    ``status``: a ``PathStatus``; ``resolution``: metres per cell or None."""

    points: np.ndarray
    status: PathStatus
    resolution: float | None = None

    @property
    def reached(self) -> bool:
        return self.status == PathStatus.REACHED

    @property
    def length_cells(self) -> float:
        d = np.diff(self.points, axis=0)
        return float(np.sum(np.sqrt(np.sum(d * d, axis=1))))

    @property
    def length_m(self):
        return None if self.resolution is None else self.length_cells * self.resolution


def _cell(p):
    return tuple(int(math.floor(v + 0.5)) for v in p)


def streamline(sol, start, step: float = 0.25, max_steps: int | None = None, *,
               resolution: float | None = None, patience: int | None = None) -> Streamline:
    """Follow the interpolated gradient from ``start`` (row, col; floats allowed) to the goal.

    Args:
      sol: a single-map ``Solution`` (index a batched one: ``sol[i]``).
      start: (row, col), inside a free cell.
      step: step length in cells (0 < step <= 0.5).
      max_steps: limit on steps (default 4 * free cells / step, at most 10 million).
      resolution: metres per cell for ``length_m``.
      patience: steps without getting closer to the goal (in field value) before reporting
        STUCK (default 4 / step).

    Returns:
      ``Streamline(points, status)``; ends within one cell of the goal, then at the goal
      itself, when REACHED.
    """
    check_map_solution(sol, "streamline")
    if getattr(sol, "batched", False):
        raise TypeError("streamline takes a single-map Solution: index a batched one, sol[i]")
    step = float(step)
    if not (0.0 < step <= 0.5):
        raise ValueError(f"step must be in (0, 0.5] cells, got {step}")
    occ = np.asarray(sol.occupied)
    h, w = occ.shape
    p = np.asarray(start, np.float64)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"start must be one finite (row, col) point, got {start!r}")
    r0, c0 = _cell(p)
    if not (0 <= r0 < h and 0 <= c0 < w):
        raise ValueError(f"start ({p[0]:g}, {p[1]:g}) lies outside the {h}x{w} grid")
    if occ[r0, c0]:
        raise ValueError(f"start ({p[0]:g}, {p[1]:g}) lies in occupied cell ({r0}, {c0})")
    max_steps, patience, resolution = limits(occ, step, max_steps, patience, resolution)
    if not bool(np.asarray(sol.reachable)[r0, c0]):
        return Streamline(p[None, :].copy(), PathStatus.UNREACHABLE, resolution)
    return follow(sol.log_distance(), occ, sol.goal, p, step, max_steps, patience, resolution)


def limits(occupied, step: float, max_steps, patience, resolution):
    """A streamline's (max_steps, patience, resolution), checked and with their defaults
    (``follow``), in any number of dimensions; the front ends call it before they look at
    the start's reachability, so that a bad limit is refused from every start."""
    if max_steps is None:
        max_steps = int(min(4 * int((~np.asarray(occupied, bool)).sum()) / step, 10_000_000))
    if patience is None:
        patience = int(math.ceil(4 / step))
    return (check_integer(max_steps, "max_steps", 0, sys.maxsize), check_integer(patience, "patience", 1, sys.maxsize),
            check_resolution(resolution))


def follow(log_distance, occupied, goal, start, step: float, max_steps: int | None, patience: int | None,
           resolution: float | None) -> Streamline:
    """The streamline of a checked problem in any number of dimensions n: ``log_distance``
    and ``occupied`` of one shape, ``goal`` a free cell reachable from ``start``, a point in
    a free cell; ``step`` in (0, 0.5]. Defaults: ``max_steps`` 4 * free cells / step (at most
    10 million), ``patience`` 4 / step."""
    occ = np.asarray(occupied, bool)
    n = occ.ndim
    p = np.asarray(start, np.float64)
    goal = np.asarray(goal, np.float64)
    max_steps, patience, resolution = limits(occ, step, max_steps, patience, resolution)
    # one layer of wall (-inf) around the grid: padded index = cell index + 1
    L = np.pad(np.where(occ, -np.inf, np.asarray(log_distance, np.float64)), 1, constant_values=-np.inf)
    corners = np.array(list(itertools.product((0, 1), repeat=n)), np.float64)  # (2^n, n), C order
    sign = 2 * corners - 1  # d(weight) / d(fraction) along each axis
    # slides: the axes whose component a blocked step drops, one axis, then two, ...
    slides = [drop for k in range(1, n) for drop in itertools.combinations(range(n), k)]

    def around(q):
        """The 2^n corner values around q shifted so the largest is 0 and exponentiated, with
        that largest and q's fractions in its cube; None when all are -inf."""
        base = np.floor(q).astype(int)
        v = L[tuple(slice(i + 1, i + 3) for i in base)].reshape(-1)
        m = v.max()
        if not np.isfinite(m):
            return None
        return m, np.exp(v - m), q - base

    def value(q):
        c = around(q)
        if c is None:
            return -np.inf
        m, e, f = c
        psi = float(e @ np.prod(np.where(corners == 1, f, 1 - f), axis=1))
        return m + math.log(psi) if psi > 0 else -np.inf

    def direction(q):
        c = around(q)
        if c is None:
            return None
        _, e, f = c
        lin = np.where(corners == 1, f, 1 - f)  # (2^n, n) per-axis weights
        g = np.array([e @ (sign[:, a] * np.prod(np.delete(lin, a, axis=1), axis=1)) for a in range(n)])
        norm = float(np.sqrt(g @ g))
        if not norm > 1e-300:
            return None
        return g / norm

    blocked = np.pad(occ, 1, constant_values=True)  # outside the grid is wall; index = cell + 1

    def free_segment(a, b):
        """Whether the segment a-b keeps to free cells: every cell of the box spanned by the
        cells of its two ends is free. No segment touches a cell outside that box. For one
        under half a cell long the box holds at most two cells per axis: those it passes
        through and, where its ends' cells differ on two axes or more, those it brushes at
        their shared corner, which must be free as for a trace's diagonal move
        (``_trace._steps``): a wall of cells that touch only at their corners is closed."""
        lo = np.floor(np.minimum(a, b) + 0.5).astype(int) + 1
        hi = np.floor(np.maximum(a, b) + 0.5).astype(int) + 2
        return bool(np.all(lo >= 0) and np.all(hi <= blocked.shape)
                    and not blocked[tuple(slice(x, y) for x, y in zip(lo, hi))].any())

    def free_path(a, b):
        """``free_segment`` for a segment of any length, cut into pieces of at most half a cell."""
        k = max(1, int(math.ceil(2.0 * float(np.linalg.norm(b - a)))))
        ends = [a + (b - a) * (i / k) for i in range(k + 1)]
        return all(free_segment(x, y) for x, y in zip(ends, ends[1:]))

    points = [p.copy()]
    best, since = value(p), 0
    status = PathStatus.MAX_STEPS
    for i in range(max_steps + 1):
        if float(np.linalg.norm(p - goal)) <= 1.0 and free_path(p, goal):
            if np.any(p != goal):
                points.append(goal.copy())
            status = PathStatus.REACHED
            break
        if i == max_steps:  # the goal is tested once more after the last step
            break
        d = direction(p)
        if d is None:
            status = PathStatus.STUCK
            break
        # Heun's step: the mean of the directions here and at the end of a plain step. In a
        # corridor one cell wide the interpolated field has a crease along its middle (each
        # side falls linearly to its wall's 0), where the direction's cross component flips
        # sign: plain steps zigzag across it, and the mean of two directions on either side
        # cancels that component, so the line runs along the crease.
        ahead = direction(p + step * d)
        if ahead is not None:
            both = d + ahead
            norm = float(np.sqrt(both @ both))
            if norm > 1e-6:
                d = both / norm
        moved = None
        for length in (step, step / 2, step / 4):
            q = p + length * d
            if free_segment(p, q):
                moved = q
                break
        if moved is None:
            best_dot = -np.inf
            for drop in slides:
                dd = d.copy()
                dd[list(drop)] = 0.0
                norm = float(np.linalg.norm(dd))
                if norm < 1e-12:
                    continue
                q = p + step * dd / norm
                if free_segment(p, q) and dd @ d / norm > best_dot:
                    moved, best_dot = q, dd @ d / norm
        if moved is None:
            status = PathStatus.STUCK
            break
        p = moved
        points.append(p.copy())
        v = value(p)
        if v > best + 1e-12 * max(1.0, abs(best)):
            best, since = v, 0
        else:
            since += 1
            if since > patience:
                status = PathStatus.STUCK
                break
    return Streamline(np.asarray(points), status, resolution)
