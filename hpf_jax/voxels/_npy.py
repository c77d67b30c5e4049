"""(D, H, W) voxel grids as NumPy ``.npy`` files: ``load_npy`` and ``save_npy``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.errors import MapFormatError, refuse_path_as_grid, zero_one_as_bool
from ..io.numpy_io import read_binary_array


def load_npy(path) -> np.ndarray:
    """A (D, H, W) bool voxel grid (True = occupied, axis 0 the height) from a ``.npy`` file.

    The array must be 3-D and boolean, or integers holding only 0 and 1 (1 = occupied), with
    at least one free voxel. Anything else raises ``MapFormatError`` (a ValueError) naming
    the file and the problem: not a .npy file, a wrong number of dimensions, an empty array,
    a wrong dtype, the first voxel holding a value other than 0 or 1, no free voxel. A
    missing file is a ``FileNotFoundError`` naming the path (a voxel grid file).
    """
    grid = read_binary_array(
        path, 3,
        shape_error="expected a 3-D (D, H, W) voxel array, got shape {shape}",
        empty_error="empty voxel array of shape {shape}",
        value_error="an integer voxel array must hold only 0 and 1, found {value} at voxel {cell}",
        dtype_error="expected a boolean (or 0/1 integer) voxel array, got dtype {dtype}",
        shape_hints={2: "; a 2-D map is read by hpf_jax.io.read_npy"}, what="voxel grid file")
    if grid.all():
        raise MapFormatError(path, f"voxel grid has no free voxel (all {grid.size} occupied)")
    return np.ascontiguousarray(grid, dtype=bool)


def grid_to_save(grid, what: str, path=None) -> np.ndarray:
    """The (D, H, W) bool grid a saver (``what``, called with ``path``) writes: bool, or
    integers holding only 0 and 1; anything else (floats, NaN) a ValueError, not a grid of
    True; a file path a TypeError saying that the path comes first."""
    refuse_path_as_grid(grid, path, f"hpf_jax.voxels.{what}(path, grid)")
    g = np.asarray(grid)
    if g.ndim != 3:
        raise ValueError(f"{what}: a voxel grid must be 3-D (D, H, W), got shape {g.shape}")
    g = zero_one_as_bool(g)
    if g.dtype != np.bool_:
        raise ValueError(f"{what}: expected a boolean or 0/1 integer voxel grid, got dtype {g.dtype}")
    return g


def save_npy(path, grid) -> Path:
    """Write a (D, H, W) voxel grid as a boolean ``.npy`` at exactly ``path`` (no suffix is
    added); the argument order of ``save_binvox``, the path first (``hpf_jax.io.save_npy``
    takes the grid first: the grid given first is a TypeError saying so). Bool or 0/1
    integer grids are accepted."""
    g = grid_to_save(grid, "save_npy", path)
    p = Path(path)
    with open(p, "wb") as fh:  # an open file: np.save does not append '.npy'
        np.save(fh, np.ascontiguousarray(g), allow_pickle=False)
    return p
