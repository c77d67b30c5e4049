"""Reading and writing maps.

One entry point, :func:`load_map`, picks the reader from the file's extension
(then, for an unknown extension, from its first bytes):

=================  ===========================================
``.png``           :func:`read_png` (own zlib + numpy decoder)
``.pgm`` ``.pnm``  :func:`read_pgm` (P2 and P5)
``.yaml`` ``.yml`` :func:`read_ros_yaml` (ROS map_server)
``.map``           :func:`read_movingai_map` (Moving AI)
``.npy``           boolean / 0-1 NumPy array
=================  ===========================================

Every reader returns an :class:`OccupancyMap` (True = occupied) and reports
bad input with :class:`MapFormatError` (a ValueError) naming the file; a
missing file is a FileNotFoundError naming the path.
"""

from __future__ import annotations

import os
from pathlib import Path

from .errors import MapFormatError, read_bytes
from .images import read_image, read_pgm, read_png, save_pgm, save_png, PNG_SIGNATURE
from .map_value import OccupancyMap
from .movingai import Scenario, load_scenarios, read_movingai_map
from .numpy_io import NPY_MAGIC, read_npy, save_npy, save_potential
from .project import project_map, project_map_names, project_pairs
from .ros import read_ros_yaml

__all__ = [
    "OccupancyMap", "MapFormatError", "load_map", "load_scenarios", "Scenario", "save_png",
    "save_potential", "project_map", "project_pairs", "read_png", "read_pgm", "read_ros_yaml",
    "read_movingai_map", "read_npy", "save_npy", "save_pgm", "project_map_names",
]

_BY_EXTENSION = {
    ".png": "png", ".pgm": "pgm", ".pnm": "pgm", ".yaml": "yaml", ".yml": "yaml",
    ".map": "movingai", ".npy": "npy",
}


def _sniff(data: bytes) -> str | None:
    if data.startswith(PNG_SIGNATURE):
        return "png"
    if data[:2] in (b"P2", b"P5") and data[2:3].isspace():
        return "pgm"
    if data.startswith(NPY_MAGIC):
        return "npy"
    head = data[:4096]
    try:
        text = head.decode("utf-8-sig")
    except UnicodeDecodeError:
        return None
    first = text.lstrip().split("\n", 1)[0].strip().lower()
    if first.startswith("type ") or first.startswith("height "):
        return "movingai"
    if any(ln.strip().startswith("image:") for ln in text.splitlines()):
        return "yaml"
    return None


def load_map(path, *, threshold: float = 0.5, invert: bool = False,
             unknown: str = "occupied", **kw) -> OccupancyMap:
    """Read any supported map file into an :class:`OccupancyMap`.

    ``threshold`` and ``invert`` apply to images (PNG, PGM): a cell is
    occupied when its grey level in [0, 1] is below ``threshold``, or above
    it with ``invert=True``.  ``unknown`` ("occupied" or "free") applies to
    ROS YAML maps.  Other keyword arguments go to the reader (e.g.
    ``require_free=False`` to allow a map without free cells).
    """
    if unknown not in ("occupied", "free"):
        raise ValueError(f"unknown must be 'occupied' or 'free', got {unknown!r}")
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".scen":
        raise MapFormatError(path, "a .scen file is a scenario list, not a map: "
                             "use hpf_jax.io.load_scenarios")
    kind = _BY_EXTENSION.get(ext)
    if kind is None:
        kind = _sniff(read_bytes(path))  # also FileNotFoundError for a missing file
        if kind is None:
            raise MapFormatError(
                path, "unknown map format (expected PNG, PGM, ROS YAML, Moving AI .map or .npy)")
    elif not p.exists():
        raise FileNotFoundError(2, f"map file not found: {os.fspath(path)}", os.fspath(path))
    if kind == "png":
        return read_png(path, threshold=threshold, invert=invert, **kw)
    if kind == "pgm":
        return read_pgm(path, threshold=threshold, invert=invert, **kw)
    if kind == "yaml":
        return read_ros_yaml(path, unknown=unknown, **kw)
    if kind == "movingai":
        return read_movingai_map(path, **kw)
    return read_npy(path, **kw)
