"""NumPy files: boolean occupancy grids (``.npy``) and potential fields."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from .errors import MapFormatError, check_has_free, read_bytes, refuse_path_as_grid, zero_one_as_bool
from .map_value import OccupancyMap

__all__ = ["read_npy", "save_npy", "save_potential", "sniff_npy", "NPY_MAGIC"]

NPY_MAGIC = b"\x93NUMPY"


def sniff_npy(data: bytes) -> bool:
    """Whether ``data`` starts like a ``.npy`` file."""
    return data.startswith(NPY_MAGIC)


def read_npy(path, *, require_free: bool = True) -> OccupancyMap:
    """Read a 2-D ``.npy`` occupancy grid.

    Boolean arrays are taken as is (True = occupied); integer arrays holding
    only 0 and 1 are accepted (1 = occupied).  Anything else is an error.
    """
    grid = read_binary_array(path, 2, shape_error="expected a 2-D array, got shape {shape}",
                             empty_error="empty array of shape {shape}",
                             value_error="integer occupancy array must hold only 0 and 1, found {value} at {cell}",
                             dtype_error="expected a boolean (or 0/1 integer) array, got dtype {dtype}",
                             shape_hints={3: "; a 3-D voxel grid is read by hpf_jax.voxels.load_npy "
                                             "(the command line's voxels command)"})
    if require_free:
        check_has_free(grid, path)
    return OccupancyMap(np.asarray(grid, dtype=bool), source=os.fspath(path))


def read_binary_array(path, ndim: int, *, shape_error: str, empty_error: str, value_error: str,
                      dtype_error: str, shape_hints: dict | None = None,
                      what: str = "map file") -> np.ndarray:
    """The bool array (True = occupied) of a ``.npy`` file holding an ``ndim``-D boolean or
    0/1 integer array: the reading and checks shared by the 2D maps and the voxel grids.
    The messages name the problem (formatted with ``shape``, ``value``, ``cell``, ``dtype``;
    ``shape_hints`` adds a hint for a given wrong number of dimensions); each raises
    ``MapFormatError`` naming the file, a missing file ``FileNotFoundError`` calling it
    ``what``."""
    data = read_bytes(path, what)  # FileNotFoundError / not a file
    if not data.startswith(NPY_MAGIC):
        raise MapFormatError(path, "not a .npy file (bad magic bytes)")
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise MapFormatError(path, f"cannot read .npy array ({exc})") from exc
    if arr.ndim != ndim:
        hint = (shape_hints or {}).get(arr.ndim, "")
        raise MapFormatError(path, shape_error.format(shape=arr.shape) + hint)
    if arr.size == 0:
        raise MapFormatError(path, empty_error.format(shape=arr.shape))
    if arr.dtype == np.bool_:
        return arr
    if np.issubdtype(arr.dtype, np.integer):
        bad = (arr != 0) & (arr != 1)
        if bad.any():
            cell = tuple(int(v) for v in np.argwhere(bad)[0])
            raise MapFormatError(path, value_error.format(value=arr[cell], cell=cell))
        return arr.astype(bool)
    raise MapFormatError(path, dtype_error.format(dtype=arr.dtype))


def save_npy(map_or_grid, path) -> Path:
    """Write an occupancy grid (bool, or 0/1 integers) as a boolean ``.npy`` (True = occupied), the grid first
    (``hpf_jax.voxels.save_npy`` takes the path first); a path given first is a TypeError
    saying so."""
    refuse_path_as_grid(map_or_grid, path, "hpf_jax.io.save_npy(map_or_grid, path)", "map_or_grid")
    g = map_or_grid.grid if isinstance(map_or_grid, OccupancyMap) else np.asarray(map_or_grid)
    g = zero_one_as_bool(g)
    if g.ndim != 2 or g.dtype != np.bool_:
        raise ValueError(f"save_npy: expected a 2-D boolean grid (or 0/1 integers), got {g.dtype} {g.shape}")
    p = Path(path)
    with open(p, "wb") as fh:  # an open file: np.save does not append '.npy'
        np.save(fh, np.ascontiguousarray(g), allow_pickle=False)
    return p


def save_potential(array, path) -> Path:
    """Write a potential field (any numeric array, e.g. a JAX array) as ``.npy``.

    The file is written at exactly ``path`` (no suffix is added). A path given first is a
    TypeError saying so.
    """
    refuse_path_as_grid(array, path, "hpf_jax.io.save_potential(array, path)", "array",
                        "the potential array")
    a = np.asarray(array)
    if a.dtype == object:
        raise ValueError("save_potential: expected a numeric array, got dtype object")
    p = Path(path)
    with open(p, "wb") as fh:
        np.save(fh, a, allow_pickle=False)
    return p
