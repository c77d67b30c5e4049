"""The binvox voxel format (Patrick Min's ``binvox`` voxelizer; used by ShapeNet and many 3D
datasets), read into and written from (D, H, W) grids.

A file is an ASCII header and run-length encoded bytes::

    #binvox 1
    dim NX NY NZ
    translate TX TY TZ
    scale S
    data
    <value byte><count byte> ...   (count 1-255 voxels of value 0 or 1)

The voxels run with y fastest, then z, then x: flat index ``x * NZ * NY + z * NY + y``.
binvox's y axis is up, so the grid's height axis (axis 0 here) is y: a model of dims
(NX, NY, NZ) becomes a grid of shape (NY, NZ, NX), ``grid[y, z, x]``, occupied where the
file says 1. ``translate`` and ``scale`` (the model's placement) are returned as metadata.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.errors import MapFormatError, read_bytes
from ._npy import grid_to_save


def load_binvox(path):
    """Read a ``.binvox`` file; returns a tuple ``(grid, meta)``, not the grid alone:
    ``grid, meta = load_binvox(path)``.

    ``grid``: (NY, NZ, NX) bool, True = occupied; ``meta``: ``dict(dims=(NX, NY, NZ),
    translate=(tx, ty, tz), scale=s)``. A malformed file (or a folder) raises
    ``MapFormatError`` naming the file and what is wrong, a missing file
    ``FileNotFoundError`` naming the path (a voxel grid file)."""
    path = Path(path)
    raw = read_bytes(path, "voxel grid file")
    header, pos = {}, 0
    for lineno in range(1, 6):
        end = raw.find(b"\n", pos)
        if end < 0:
            raise MapFormatError(path, "header ends before its 'data' line", line=lineno)
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if lineno == 1:
            if not line.startswith("#binvox"):
                raise MapFormatError(path, f"not a binvox file (first line {line!r})", line=1)
            continue
        if line == "data":
            break
        if not line:
            raise MapFormatError(path, "blank line in the header (expected 'dim', 'translate', "
                                 "'scale' or 'data')", line=lineno)
        key, *values = line.split()
        header[key] = values
    else:
        raise MapFormatError(path, "no 'data' line in the header")
    try:
        nx, ny, nz = (int(v) for v in header["dim"])
        translate = tuple(float(v) for v in header.get("translate", (0, 0, 0)))
        scale = float(header.get("scale", ["1"])[0])
    except (KeyError, ValueError) as e:
        raise MapFormatError(path, f"bad header ({e}): needs 'dim NX NY NZ'") from None
    if min(nx, ny, nz) <= 0:
        raise MapFormatError(path, f"bad header: dims must be positive, got {(nx, ny, nz)}")
    body = np.frombuffer(raw[pos:], np.uint8)
    if len(body) % 2:
        raise MapFormatError(path, "run-length data has an odd number of bytes")
    values, counts = body[0::2], body[1::2]
    if np.any(values > 1):
        raise MapFormatError(path, f"run-length value {int(values[values > 1][0])} is not 0 or 1")
    total = int(counts.sum(dtype=np.int64))
    if total != nx * ny * nz:
        raise MapFormatError(path, f"run-length data holds {total} voxels, dims {nx}x{ny}x{nz} need {nx * ny * nz}")
    flat = np.repeat(values.astype(bool), counts)
    xzy = flat.reshape(nx, nz, ny)
    grid = np.ascontiguousarray(np.transpose(xzy, (2, 1, 0)))  # (y, z, x)
    return grid, dict(dims=(nx, ny, nz), translate=translate, scale=scale)


def save_binvox(path, grid, *, translate=(0.0, 0.0, 0.0), scale: float = 1.0) -> None:
    """Write a (D, H, W) grid (``grid[y, z, x]``, as ``load_binvox`` reads) as a binvox file,
    the path first (the grid given first is a TypeError saying so). Bool or 0/1 integer grids
    are accepted, as by ``save_npy``."""
    grid = grid_to_save(grid, "save_binvox", path)
    ny, nz, nx = grid.shape
    flat = np.transpose(grid, (2, 1, 0)).reshape(-1).astype(np.uint8)  # x, z, y: y fastest
    starts = np.concatenate([[0], np.flatnonzero(np.diff(flat)) + 1])
    lengths = np.diff(np.concatenate([starts, [len(flat)]]))
    # runs longer than 255 voxels are split into 255-voxel pieces and a remainder
    pieces = -(-lengths // 255)
    values = np.repeat(flat[starts], pieces)
    counts = np.full(int(pieces.sum()), 255, np.uint8)
    last = np.cumsum(pieces) - 1
    counts[last] = lengths - 255 * (pieces - 1)
    out = np.stack([values, counts], axis=1).astype(np.uint8).tobytes()
    head = (f"#binvox 1\ndim {nx} {ny} {nz}\ntranslate {' '.join(map(str, translate))}\n"
            f"scale {scale}\ndata\n").encode("ascii")
    Path(path).write_bytes(head + out)
