"""The map readers, one table: :data:`READERS`, and :func:`load_map`, which reads it.

A format is a :class:`MapReader`: its reader function, the file suffixes it owns and a test
of a file's first bytes for files whose suffix no reader owns. Adding a format is one
module with those functions and one entry in :data:`READERS`; ``load_map`` has no
per-format code.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Callable, Iterable

from .errors import MapFormatError, not_found, read_bytes
from .images import image_suffixes, read_image, sniff_image
from .map_value import OccupancyMap
from .movingai import read_movingai_map, sniff_movingai
from .numpy_io import read_npy, sniff_npy
from .ros import read_ros_yaml, sniff_ros_yaml

__all__ = ["MapReader", "READERS", "load_map", "reader_for"]

@dataclass(frozen=True)
class MapReader:
    """One map format.

    - ``name``: what the format is called in messages.
    - ``read``: ``read(path, **options) -> OccupancyMap``; raises ``MapFormatError``.
    - ``suffixes``: the lower-case suffixes (with the dot) it owns, or a function giving them
      (called once, when ``load_map`` first needs the table).
    - ``sniff``: ``sniff(data) -> bool`` on the whole file, for a file whose suffix no reader
      owns; tried in table order.
    - ``options``: which of ``load_map``'s options (``threshold``, ``invert``,
      ``unknown``) the reader takes; the others are not passed to it.
    """

    name: str
    read: Callable[..., OccupancyMap]
    suffixes: tuple[str, ...] | Callable[[], Iterable[str]]
    sniff: Callable[[bytes], bool]
    options: tuple[str, ...] = ()

    def suffix_list(self) -> tuple[str, ...]:
        s = self.suffixes() if callable(self.suffixes) else self.suffixes
        return tuple(sorted(x.lower() for x in s))


# Table order is the order of the content tests: exact magic bytes and text first, then
# Pillow (whose weakest header checks would otherwise claim text files).
READERS: tuple[MapReader, ...] = (
    MapReader("NumPy .npy", read_npy, (".npy",), sniff_npy),
    MapReader("Moving AI .map", read_movingai_map, (".map",), sniff_movingai),
    MapReader("ROS map_server YAML", read_ros_yaml, (".yaml", ".yml"), sniff_ros_yaml,
              ("unknown",)),
    MapReader("image (Pillow: PNG, PGM, BMP, JPEG, TIFF, GIF, ...)", read_image, image_suffixes,
              sniff_image, ("threshold", "invert", "unknown")),
)


@cache
def _by_suffix(readers: tuple[MapReader, ...]) -> dict[str, MapReader]:
    table: dict[str, MapReader] = {}
    for r in readers:
        for s in r.suffix_list():
            table.setdefault(s, r)  # the first reader listing a suffix owns it
    return table


def reader_for(path, data: bytes | None = None) -> MapReader | None:
    """The reader of ``path``: by its suffix, else by its content (``data``, read if None)."""
    r = _by_suffix(READERS).get(Path(path).suffix.lower())
    if r is not None:
        return r
    if data is None:
        data = read_bytes(path)
    return next((r for r in READERS if r.sniff(data)), None)


def load_map(path, *, threshold: float | None = None, invert: bool = False,
             unknown: str | None = None, **kw) -> OccupancyMap:
    """Read any supported map file into an :class:`OccupancyMap`.

    The reader is chosen by the file's suffix, else by its first bytes (see
    :data:`READERS`). The options, each passed only to the readers it applies to:

    - ``unknown`` (``"occupied"``, ``"free"`` or None): what ROS's unknown cells become
      (``.map`` and ``.npy`` files have none). A ROS YAML map follows its own thresholds;
      None there is ``"occupied"``. For an image, giving ``unknown`` reads it as a
      map_server image without its YAML: the trinary rule at map_server's default
      thresholds (occupied above 0.65, free below 0.196, ``invert`` as ``negate``), the
      grid that a YAML with those defaults naming the image gives. With None an image is
      read by ``threshold`` (at 0.5, ROS's unknown grey 205 reads as free), and one in
      which at least 1 % of the pixels hold that grey warns, unless ``threshold`` is given
      (:class:`~hpf_jax.io.UnknownCellsWarning`) saying how to read them as unknown.
    - ``threshold`` (in [0, 1], None: 0.5) and ``invert``: a plain image is occupied where
      its grey level is below ``threshold``, or not below it with ``invert=True``.
      ``threshold`` and ``unknown`` exclude each other for an image.

    ``threshold`` or ``invert=True`` for a file without grey levels (``.yaml``, ``.map``,
    ``.npy``) is a ``MapFormatError``: it would change nothing.

    Other keyword arguments go to the reader (e.g. ``require_free=False`` to allow a map
    without free cells).
    """
    if unknown not in (None, "occupied", "free"):
        raise ValueError(f"unknown must be 'occupied' or 'free', got {unknown!r}")
    if threshold is not None and not 0.0 <= float(threshold) <= 1.0:
        raise ValueError(f"threshold must be in [0, 1], got {threshold!r}")
    p = Path(path)
    if p.suffix.lower() == ".scen":
        raise MapFormatError(path, "a .scen file is a scenario list, not a map: "
                             "use hpf_jax.io.load_scenarios")
    reader = _by_suffix(READERS).get(p.suffix.lower())
    if reader is None:
        reader = reader_for(path, read_bytes(path))  # also FileNotFoundError for a missing file
        if reader is None:
            names = ", ".join(r.name for r in READERS)
            raise MapFormatError(path, f"unknown map format (expected one of: {names})")
    elif not p.exists():
        raise not_found(path, f"map file not found: {os.fspath(path)}")
    given = {"threshold": threshold, "invert": invert, "unknown": unknown}
    # a grey threshold or an inversion asked of a format without grey levels would be lost
    # without a word; ``unknown`` may go with any file (a format without unknown cells has none)
    asked = {"threshold": threshold is not None, "invert": bool(invert)}  # threshold 0 is a threshold
    lost = [k for k in ("threshold", "invert") if k not in reader.options and asked[k]]
    if lost:
        raise MapFormatError(path, f"{' and '.join(lost)} appl{'y' if len(lost) > 1 else 'ies'} to images only, "
                             f"not to a {reader.name} file"
                             + (" (its YAML sets occupied_thresh, free_thresh and negate)"
                                if "unknown" in reader.options else ""))
    return reader.read(path, **{k: given[k] for k in reader.options}, **kw)
