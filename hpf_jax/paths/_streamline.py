"""Smooth paths: follow the gradient of the bilinearly interpolated field in sub-cell steps.

The field used is ``sol.log_distance()`` = log(1 - phi) (0 at the goal, -inf at walls), which
is well scaled in every formulation. Around a point, the four surrounding cell centres are
shifted by their largest value and exponentiated, psi_i = exp(L_i - max): walls become 0
(their true boundary value) and nothing under- or overflows; the step follows the gradient
of the bilinear interpolation of these psi_i, which points the same way as the gradient of
the interpolated 1 - phi. Where all four values are -inf (the paper formulation's flat,
underflowed regions) or the gradient vanishes, the streamline is STUCK.

Coordinates are (row, col) floats with cell (r, c) centred at (r, c), so the cell holding a
point p is ``floor(p + 0.5)``. No sample point, and no midpoint of a step, lies in an
occupied cell: a step that would enter one is shortened, or slid along the wall.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._trace import PathStatus

__all__ = ["Streamline", "streamline"]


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
    return int(math.floor(p[0] + 0.5)), int(math.floor(p[1] + 0.5))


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
    goal = np.asarray(sol.goal, np.float64)
    if not bool(np.asarray(sol.reachable)[r0, c0]):
        return Streamline(p[None, :].copy(), PathStatus.UNREACHABLE, resolution)
    if max_steps is None:
        max_steps = int(min(4 * int((~occ).sum()) / step, 10_000_000))
    if patience is None:
        patience = int(math.ceil(4 / step))

    L = np.asarray(sol.log_distance(), np.float64)
    L = np.where(occ, -np.inf, L)

    def corners(q):
        i, j = int(math.floor(q[0])), int(math.floor(q[1]))
        i = min(max(i, 0), h - 2)
        j = min(max(j, 0), w - 2)
        return i, j, L[i:i + 2, j:j + 2], q[0] - i, q[1] - j

    def value(q):
        _, _, v, fr, fc = corners(q)
        m = np.max(v)
        if not np.isfinite(m):
            return -np.inf
        e = np.exp(v - m)
        psi = (e[0, 0] * (1 - fr) * (1 - fc) + e[1, 0] * fr * (1 - fc)
               + e[0, 1] * (1 - fr) * fc + e[1, 1] * fr * fc)
        return m + math.log(psi) if psi > 0 else -np.inf

    def direction(q):
        _, _, v, fr, fc = corners(q)
        m = np.max(v)
        if not np.isfinite(m):
            return None
        e = np.exp(v - m)
        gr = (e[1, 0] - e[0, 0]) * (1 - fc) + (e[1, 1] - e[0, 1]) * fc
        gc = (e[0, 1] - e[0, 0]) * (1 - fr) + (e[1, 1] - e[1, 0]) * fr
        g = np.array([gr, gc])
        n = math.hypot(gr, gc)
        if not n > 1e-300:
            return None
        return g / n

    def free_point(q):
        r, c = _cell(q)
        return 0 <= r < h and 0 <= c < w and not occ[r, c]

    def free_segment(a, b):
        return free_point(b) and free_point(0.5 * (a + b))

    points = [p.copy()]
    best, since = value(p), 0
    status = PathStatus.MAX_STEPS
    for _ in range(max_steps):
        if math.hypot(*(p - goal)) <= 1.0:
            if free_segment(p, goal) and free_point(0.75 * p + 0.25 * goal) and free_point(0.25 * p + 0.75 * goal):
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
            # slide along the wall: drop the component that leads into the occupied cell
            for axis in (0, 1):
                dd = d.copy()
                dd[axis] = 0.0
                n = math.hypot(*dd)
                if n < 1e-12:
                    continue
                q = p + step * dd / n
                if free_segment(p, q):
                    moved = q
                    break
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
