"""The map value every reader returns: :class:`OccupancyMap`."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

__all__ = ["OccupancyMap", "path_to_world"]


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A 2-D occupancy grid.

    Attributes
    ----------
    grid:
        2-D numpy ``bool`` array, ``True`` = occupied.  Row 0 is the top row
        of the image.  The array is stored read-only.
    resolution:
        Metres per cell, or ``None`` when the map has no metric scale.
    origin:
        ``(x, y, yaw)`` world pose of the lower-left pixel (ROS map_server
        convention: the lower-left corner of the bottom-left cell), or
        ``None`` (treated as ``(0, 0, 0)`` by the coordinate helpers).
    source:
        The path the map was read from, or ``None``.
    """

    grid: np.ndarray
    resolution: float | None = None
    origin: tuple[float, float, float] | None = None
    source: str | None = field(default=None)

    def __post_init__(self):
        g = self.grid
        if not isinstance(g, np.ndarray):
            # Accept array-likes (jax arrays, nested lists) only if they are
            # already boolean; never guess a threshold here.
            g = np.asarray(g)
        if g.ndim != 2:
            raise ValueError(f"OccupancyMap.grid must be 2-D, got shape {g.shape}")
        if g.dtype != np.bool_:
            raise ValueError(
                f"OccupancyMap.grid must have dtype bool (True = occupied), got {g.dtype}")
        if g.shape[0] == 0 or g.shape[1] == 0:
            raise ValueError(f"OccupancyMap.grid must not be empty, got shape {g.shape}")
        g = np.array(g, dtype=bool, copy=True, order="C")
        g.setflags(write=False)
        object.__setattr__(self, "grid", g)

        if self.resolution is not None:
            r = float(self.resolution)
            if not (math.isfinite(r) and r > 0):
                raise ValueError(f"OccupancyMap.resolution must be a positive number, got {self.resolution!r}")
            object.__setattr__(self, "resolution", r)

        if self.origin is not None:
            o = tuple(float(v) for v in self.origin)
            if len(o) == 2:
                o = (o[0], o[1], 0.0)
            if len(o) != 3 or not all(math.isfinite(v) for v in o):
                raise ValueError(f"OccupancyMap.origin must be (x, y, yaw), got {self.origin!r}")
            object.__setattr__(self, "origin", o)

        if self.source is not None:
            object.__setattr__(self, "source", os.fspath(self.source))

    # -- array protocol -------------------------------------------------
    def __array__(self, dtype=None, copy=None):
        if copy is False and dtype is not None and np.dtype(dtype) != np.bool_:
            raise ValueError("OccupancyMap: cannot convert to another dtype without a copy")
        a = self.grid
        if dtype is not None and np.dtype(dtype) != a.dtype:
            return a.astype(dtype)
        if copy:
            return a.copy()
        return a

    # -- basic properties -----------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape

    @property
    def height(self) -> int:
        return self.grid.shape[0]

    @property
    def width(self) -> int:
        return self.grid.shape[1]

    @property
    def free(self) -> np.ndarray:
        """Boolean array, ``True`` = free (the complement of :attr:`grid`)."""
        return ~self.grid

    @property
    def free_cells(self) -> int:
        return int(self.grid.size - np.count_nonzero(self.grid))

    def replace(self, **changes) -> "OccupancyMap":
        """A copy with some fields changed (like :func:`dataclasses.replace`)."""
        kw = dict(grid=self.grid, resolution=self.resolution, origin=self.origin,
                  source=self.source)
        kw.update(changes)
        return OccupancyMap(**kw)

    # -- world coordinates ----------------------------------------------
    def _pose(self):
        if self.resolution is None:
            raise ValueError(
                f"map {self._name()} has no resolution: world coordinates are undefined "
                "(give OccupancyMap(..., resolution=...) or read a ROS YAML)")
        return self.origin if self.origin is not None else (0.0, 0.0, 0.0)

    def _name(self) -> str:
        return repr(self.source) if self.source else f"{self.shape[0]}x{self.shape[1]}"

    def cell_to_world(self, r, c):
        """World ``(x, y)`` of the centre of cell ``(r, c)`` (row 0 = top).

        Accepts scalars or arrays.  Cells outside the grid raise ValueError.
        """
        ox, oy, yaw = self._pose()
        h, w = self.grid.shape
        ra = np.asarray(r)
        ca = np.asarray(c)
        if np.any((ra < 0) | (ra >= h) | (ca < 0) | (ca >= w)):
            raise ValueError(f"cell ({r}, {c}) is outside map {self._name()} of shape {h}x{w}")
        res = self.resolution
        dx = (ca + 0.5) * res
        dy = (h - 1 - ra + 0.5) * res
        cs, sn = math.cos(yaw), math.sin(yaw)
        x = ox + cs * dx - sn * dy
        y = oy + sn * dx + cs * dy
        if np.ndim(x) == 0:
            return float(x), float(y)
        return x, y

    def cells_to_world(self, cells) -> np.ndarray:
        """World ``(x, y)`` of the centres of ``cells``, an ``(..., 2)`` array of ``(row, col)``.

        Returns a float ``(..., 2)`` array of ``(x, y)`` metres: a path's cells as the
        positions of a ``nav_msgs/Path``. Cells outside the grid raise ValueError.
        """
        a = np.asarray(cells)
        if a.shape[-1:] != (2,) or not (np.issubdtype(a.dtype, np.integer) or a.size == 0):
            raise ValueError(f"cells must be an (..., 2) integer array of (row, col), "
                             f"got {a.dtype} of shape {a.shape}")
        x, y = self.cell_to_world(a[..., 0].astype(np.int64), a[..., 1].astype(np.int64))
        return np.stack([np.asarray(x, np.float64), np.asarray(y, np.float64)], axis=-1)

    def world_to_cell(self, x, y):
        """Cell ``(r, c)`` containing world point ``(x, y)``.

        Accepts scalars or arrays; raises ValueError when a point is outside
        the grid or the map has no resolution.
        """
        ox, oy, yaw = self._pose()
        h, w = self.grid.shape
        res = self.resolution
        px = np.asarray(x, dtype=float) - ox
        py = np.asarray(y, dtype=float) - oy
        cs, sn = math.cos(yaw), math.sin(yaw)
        dx = cs * px + sn * py
        dy = -sn * px + cs * py
        c = np.floor(dx / res).astype(np.int64)
        row_from_bottom = np.floor(dy / res).astype(np.int64)
        r = h - 1 - row_from_bottom
        if np.any((r < 0) | (r >= h) | (c < 0) | (c >= w)):
            raise ValueError(
                f"world point ({x}, {y}) is outside map {self._name()} "
                f"(shape {h}x{w}, resolution {res}, origin {self._pose()})")
        if r.ndim == 0:
            return int(r), int(c)
        return r, c

    # -- comparison / display --------------------------------------------
    def __eq__(self, other):
        if not isinstance(other, OccupancyMap):
            return NotImplemented
        return (self.grid.shape == other.grid.shape
                and bool(np.array_equal(self.grid, other.grid))
                and self.resolution == other.resolution
                and self.origin == other.origin
                and self.source == other.source)

    __hash__ = None  # mutable-looking payload (numpy array): not hashable

    def __repr__(self):
        h, w = self.grid.shape
        return (f"OccupancyMap(shape={h}x{w}, free_cells={self.free_cells}, "
                f"resolution={self.resolution}, origin={self.origin}, source={self.source!r})")


def path_to_world(path_or_cells, occupancy_map: OccupancyMap):
    """The cells of a path as world ``(x, y)`` metres of ``occupancy_map``.

    ``path_or_cells`` is a traced ``hpf_jax.Path`` (its ``cells``) or an ``(n, 2)`` array of
    ``(row, col)``. One path gives an ``(n, 2)`` float array (start first, ready for the
    poses of a ``nav_msgs/Path``); a Path of many paths gives a list of them (a list of
    lists for a (B, K) batch). The map needs a resolution.
    """
    if not (hasattr(path_or_cells, "buffer") and hasattr(path_or_cells, "codes")):  # not a Path
        return occupancy_map.cells_to_world(path_or_cells)

    def convert(path):
        if path.single:
            return occupancy_map.cells_to_world(path.cells)
        return [convert(p) for p in path]  # many paths: nested as the Path's shape

    return convert(path_or_cells)
