"""NumPy files: boolean occupancy grids (``.npy``) and potential fields."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from .errors import MapFormatError, check_has_free, read_bytes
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
    data = read_bytes(path)  # FileNotFoundError / not a file
    if not data.startswith(NPY_MAGIC):
        raise MapFormatError(path, "not a .npy file (bad magic bytes)")
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise MapFormatError(path, f"cannot read .npy array ({exc})") from exc
    if arr.ndim != 2:
        raise MapFormatError(path, f"expected a 2-D array, got shape {arr.shape}")
    if 0 in arr.shape:
        raise MapFormatError(path, f"empty array of shape {arr.shape}")
    if arr.dtype == np.bool_:
        grid = arr
    elif np.issubdtype(arr.dtype, np.integer):
        bad = (arr != 0) & (arr != 1)
        if bad.any():
            r, c = map(int, np.argwhere(bad)[0])
            raise MapFormatError(
                path, f"integer occupancy array must hold only 0 and 1, found {arr[r, c]} "
                f"at ({r}, {c})")
        grid = arr.astype(bool)
    else:
        raise MapFormatError(
            path, f"expected a boolean (or 0/1 integer) array, got dtype {arr.dtype}")
    if require_free:
        check_has_free(grid, path)
    return OccupancyMap(np.asarray(grid, dtype=bool), source=os.fspath(path))


def save_npy(map_or_grid, path) -> Path:
    """Write an occupancy grid as a boolean ``.npy`` (True = occupied)."""
    g = map_or_grid.grid if isinstance(map_or_grid, OccupancyMap) else np.asarray(map_or_grid)
    if g.ndim != 2 or g.dtype != np.bool_:
        raise ValueError(f"save_npy: expected a 2-D boolean grid, got {g.dtype} {g.shape}")
    p = Path(path)
    with open(p, "wb") as fh:  # an open file: np.save does not append '.npy'
        np.save(fh, np.ascontiguousarray(g), allow_pickle=False)
    return p


def save_potential(array, path) -> Path:
    """Write a potential field (any numeric array, e.g. a JAX array) as ``.npy``.

    The file is written at exactly ``path`` (no suffix is added).
    """
    a = np.asarray(array)
    if a.dtype == object:
        raise ValueError("save_potential: expected a numeric array, got dtype object")
    p = Path(path)
    with open(p, "wb") as fh:
        np.save(fh, a, allow_pickle=False)
    return p
