"""The checks of what a user passes as a grid or a cell: the grid array itself (2D maps and
voxel grids alike), and the one check of (row, col) cells against occupancy grids, for goals
and starts alike."""

from __future__ import annotations

import numbers
import os

import jax.numpy as jnp
import numpy as np


def grid_array(x, what: str, loader: str) -> np.ndarray:
    """``np.asarray(x)`` for a grid argument named ``what``, with the mistakes that numpy would
    answer obscurely named: a path or a map's name (a file not loaded yet: ``loader`` says
    how to load it), a reader's (grid, metadata) pair, and nested lists of ragged rows."""
    if isinstance(x, (str, bytes, os.PathLike)):
        raise ValueError(f"{what} must be an array, got the {'path' if isinstance(x, os.PathLike) else 'string'} "
                         f"{x!r}: load the file first ({loader})")
    if isinstance(x, tuple) and len(x) == 2 and isinstance(x[1], dict) and isinstance(x[0], np.ndarray):
        example = " (grid, meta = hpf_jax.voxels.load_binvox(path))" if x[0].ndim == 3 else ""
        raise ValueError(f"{what} must be an array, got a pair (an array of shape {x[0].shape}, a dict): a "
                         f"reader's (grid, meta); pass its grid{example}")
    try:
        a = np.asarray(x)
    except ValueError as err:  # numpy refuses nested sequences of unequal lengths
        raise ValueError(f"{what} must be a rectangular array, but its rows (or layers) differ in length: {err}") from None
    if a.dtype.kind == "O":
        raise ValueError(f"{what} must be a rectangular array of booleans or 0/1 integers, got an array of "
                         f"Python objects of shape {a.shape}")
    return a


def as_cells(x, name: str, *, pairs: bool = True) -> np.ndarray:
    """``x`` as an int64 array of (row, col) cells (last axis 2); floats with integer values
    are accepted. A ValueError names ``name`` otherwise. ``pairs=False``: the shape is left to
    the caller to check."""
    a = np.asarray(x)
    if a.dtype.kind == "O" and a.size and all(isinstance(v, numbers.Integral) for v in a.flat):
        a = a.astype(np.float64)  # Python ints beyond int64: refused as outside any grid below
    integral = a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a))
    if a.dtype.kind not in "iu" and not integral:
        raise ValueError(f"{name} must be integer (row, col) cell indices, got {x!r}")
    # beyond int64 the cast would wrap round (a uint64 2**63 + 5 to a negative index)
    if a.size and np.max(np.abs(a.astype(np.float64))) >= 2.0 ** 62:
        raise ValueError(f"{name} {x!r} lies outside any grid (a coordinate of 2**62 or more)")
    if pairs and (a.ndim == 0 or a.shape[-1] != 2):
        raise ValueError(f"{name} must be (row, col) pairs (last axis of length 2), got shape {a.shape}")
    return a.astype(np.int64)


def check_cells(cells: np.ndarray, occupied, *, name: str, batched: bool) -> None:
    """Raise a ValueError naming the first cell that lies outside the grid or on an occupied
    cell. ``cells``: (..., 2); for a batch, its leading axis is the map's. ``occupied``:
    (H, W) or (B, H, W), numpy or JAX (read where it lies: only the cells are gathered)."""
    h, w = occupied.shape[-2:]
    flat = cells.reshape(-1, 2)
    if batched:
        b = occupied.shape[0]
        maps = np.broadcast_to(np.arange(b).reshape((b,) + (1,) * (cells.ndim - 2)), cells.shape[:-1]).ravel()
    else:
        maps = np.zeros(len(flat), np.int64)
    r, c = flat[:, 0], flat[:, 1]

    def where(i):
        return f" (map {maps[i]} of the batch)" if batched else ""

    outside = (r < 0) | (r >= h) | (c < 0) | (c >= w)
    if np.any(outside):
        i = int(np.argmax(outside))
        raise ValueError(f"{name} ({r[i]}, {c[i]}){where(i)} lies outside the {h}x{w} grid")
    if not isinstance(occupied, np.ndarray) and all(d.platform == "cpu" for d in occupied.devices()):
        occupied = np.asarray(occupied)  # already in host memory: a view, no JAX gather
    if isinstance(occupied, np.ndarray):
        hit = occupied[maps, r, c] if batched else occupied[r, c]
    else:
        occ = jnp.asarray(occupied)
        hit = np.asarray(occ[jnp.asarray(maps), jnp.asarray(r), jnp.asarray(c)] if batched
                         else occ[jnp.asarray(r), jnp.asarray(c)])
    if np.any(hit):
        i = int(np.argmax(hit))
        raise ValueError(f"{name} ({r[i]}, {c[i]}){where(i)} lies on an occupied cell")
