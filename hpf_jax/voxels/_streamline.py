"""``voxels.streamline``: follow the gradient of the trilinearly interpolated field of a voxel
grid in sub-voxel steps, the 3D counterpart of ``hpf_jax.paths.streamline``.

The same construction as in 2D, with eight corners instead of four: the field used is
``sol.log_distance()`` = log(1 - phi) (0 at the goal, -inf at occupied voxels), and around a
point the eight surrounding voxel centres are shifted by their largest value and
exponentiated, psi_i = exp(L_i - max), so occupied voxels take their true boundary value 0
and nothing under- or overflows; the step follows the gradient of the trilinear interpolation
of these psi_i. One difference from the 2D version: the space outside the grid is a wall
(psi = 0), as in the solve, so the grid is padded with -inf instead of the corner cube being
clamped inside it; a grid one voxel thick along an axis works as well as any other.

Coordinates are (z, row, col) floats with voxel (z, r, c) centred at (z, r, c), so the voxel
holding a point p is ``floor(p + 0.5)``. No sample point and no step midpoint lies in an
occupied voxel: a blocked step is shortened, then slid along the wall by dropping one or two
of its components (the candidate closest to the gradient's direction wins).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..paths._streamline import Streamline
from ..paths._trace import PathStatus

# The eight corners of the unit cube, (8, 3) of 0/1.
_CORNERS = np.array(list(itertools.product((0, 1), repeat=3)), np.float64)
# Slides: the axes whose component a blocked step drops, one axis first, then two.
_SLIDES = [(a,) for a in range(3)] + [(a, b) for a, b in itertools.combinations(range(3), 2)]


def _voxel(p):
    return tuple(int(math.floor(v + 0.5)) for v in p)


def streamline(sol, start, step: float = 0.25, max_steps: int | None = None, *,
               resolution: float | None = None, patience: int | None = None) -> Streamline:
    """Follow the trilinearly interpolated gradient from ``start`` to the goal of a solved
    voxel field (``voxels.solve``).

    Args:
      sol: the ``Solution`` of one voxel grid.
      start: (z, row, col), floats allowed, inside a free voxel.
      step: step length in voxels (0 < step <= 0.5).
      max_steps: limit on steps (default 4 * free voxels / step, at most 10 million).
      resolution: metres per voxel for ``length_m``.
      patience: steps without getting closer to the goal (in field value) before reporting
        STUCK (default 4 / step).

    Returns:
      ``Streamline(points, status)`` with (n, 3) float points (z, row, col); it ends within
      one voxel of the goal, then at the goal itself, when REACHED. STUCK where the eight
      surrounding values are all -inf (a flat, underflowed field), where the gradient
      vanishes, or where no step or slide stays in free space.
    """
    occ = np.asarray(sol.occupied)
    if occ.ndim != 3 or np.shape(sol.goal) != (3,):
        raise TypeError("voxels.streamline takes the Solution of one voxel grid (voxels.solve); "
                        "a 2D map's goes to hpf_jax.paths.streamline")
    step = float(step)
    if not (0.0 < step <= 0.5):
        raise ValueError(f"step must be in (0, 0.5] voxels, got {step}")
    shape = occ.shape
    p = np.asarray(start, np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"start must be one finite (z, row, col) point, got {start!r}")
    v0 = _voxel(p)
    where = ", ".join(f"{x:g}" for x in p)
    if not all(0 <= v < n for v, n in zip(v0, shape)):
        raise ValueError(f"start ({where}) lies outside the {'x'.join(map(str, shape))} voxel grid")
    if occ[v0]:
        raise ValueError(f"start ({where}) lies in occupied voxel {v0}")
    goal = np.asarray(sol.goal, np.float64)
    if not bool(np.asarray(sol.reachable)[v0]):
        return Streamline(p[None, :].copy(), PathStatus.UNREACHABLE, resolution)
    if max_steps is None:
        max_steps = int(min(4 * int((~occ).sum()) / step, 10_000_000))
    if patience is None:
        patience = int(math.ceil(4 / step))

    L = np.asarray(sol.log_distance(), np.float64)
    # one voxel of wall (-inf) around the grid: padded index = voxel index + 1
    L = np.pad(np.where(occ, -np.inf, L), 1, constant_values=-np.inf)

    def corners(q):
        """The cube of voxel centres around q: its eight values (8,) in ``_CORNERS`` order,
        shifted so the largest is 0 and exponentiated, and q's fractions in it; None when
        all eight are -inf."""
        base = np.floor(q).astype(int)
        i, j, k = base + 1
        v = L[i:i + 2, j:j + 2, k:k + 2].reshape(-1)
        m = v.max()
        if not np.isfinite(m):
            return None
        return m, np.exp(v - m), q - base

    def value(q):
        c = corners(q)
        if c is None:
            return -np.inf
        m, e, f = c
        w = np.prod(np.where(_CORNERS == 1, f, 1 - f), axis=1)
        psi = float(e @ w)
        return m + math.log(psi) if psi > 0 else -np.inf

    def direction(q):
        c = corners(q)
        if c is None:
            return None
        _, e, f = c
        lin = np.where(_CORNERS == 1, f, 1 - f)  # (8, 3) per-axis weights
        sign = 2 * _CORNERS - 1  # d(weight)/d(f) along each axis
        g = np.empty(3)
        for a in range(3):
            others = np.prod(np.delete(lin, a, axis=1), axis=1)
            g[a] = e @ (sign[:, a] * others)
        n = float(np.sqrt(g @ g))
        if not n > 1e-300:
            return None
        return g / n

    def free_point(q):
        v = _voxel(q)
        return all(0 <= x < s for x, s in zip(v, shape)) and not occ[v]

    def free_segment(a, b):
        return free_point(b) and free_point(0.5 * (a + b))

    points = [p.copy()]
    best, since = value(p), 0
    status = PathStatus.MAX_STEPS
    for _ in range(max_steps):
        if float(np.linalg.norm(p - goal)) <= 1.0:
            if all(free_point(p + t * (goal - p)) for t in (0.25, 0.5, 0.75, 1.0)):
                if np.any(p != goal):
                    points.append(goal.copy())
                status = PathStatus.REACHED
                break
        d = direction(p)
        if d is None:
            status = PathStatus.STUCK
            break
        moved = None
        for length in (step, step / 2, step / 4):
            q = p + length * d
            if free_segment(p, q):
                moved = q
                break
        if moved is None:
            best_dot = -np.inf
            for drop in _SLIDES:
                dd = d.copy()
                dd[list(drop)] = 0.0
                n = float(np.linalg.norm(dd))
                if n < 1e-12:
                    continue
                q = p + step * dd / n
                if free_segment(p, q) and dd @ d / n > best_dot:
                    moved, best_dot = q, dd @ d / n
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
