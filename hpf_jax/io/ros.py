"""ROS map_server maps: a YAML description beside an image (PGM, PNG, BMP, JPEG, ... any
format Pillow reads).

The YAML is parsed by PyYAML (``yaml.safe_load``); the keys map_server reads are checked:
``image`` (relative to the YAML's folder), ``resolution``, ``origin`` ``[x, y, yaw]``,
``negate``, ``occupied_thresh``, ``free_thresh``, ``mode``. Numbers written in a form YAML
1.1 reads as text (``5e-2``) are accepted as numbers, as map_server accepts them.

Occupancy follows ROS 1 map_server (``map_server/src/image_loader.cpp``):

* the pixel value ``v`` (0..255; 16-bit images are scaled to 0..255) is the
  mean of the colour channels (alpha excluded);
* ``negate: 1`` replaces ``v`` by ``255 - v`` (in every mode);
* ``trinary`` (default) and ``scale``: ``p = (255 - v) / 255``; ``p >
  occupied_thresh`` is occupied, ``p < free_thresh`` free, the rest unknown.
  In ``scale`` mode a pixel whose alpha is below full is unknown too;
* ``raw``: ``v`` is the occupancy in percent: ``v > 100`` is unknown, else
  ``p = v / 100`` is compared with the same thresholds (so 0 free, 100
  occupied with the usual thresholds).

Unknown cells become occupied (``unknown="occupied"``, the default, the
safe choice for planning) or free (``unknown="free"``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .errors import MapFormatError, check_has_free, read_text, text_head
from .images import image_channels
from .map_value import OccupancyMap

__all__ = ["parse_map_yaml", "read_ros_yaml", "ros_occupancy", "sniff_ros_yaml"]

DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196
MODES = ("trinary", "scale", "raw")


def sniff_ros_yaml(data: bytes) -> bool:
    """Whether ``data`` looks like a map_server YAML (text with an ``image:`` line)."""
    text = text_head(data)
    return text is not None and any(ln.strip().startswith("image:") for ln in text.splitlines())


# ---------------------------------------------------------------------------
# YAML
# ---------------------------------------------------------------------------

def _yaml_module():
    try:
        import yaml
    except ImportError as exc:  # a declared dependency; say what to do if it is missing
        raise ImportError("reading ROS map YAML needs PyYAML: pip install pyyaml") from exc
    return yaml


def parse_map_yaml(text: str, name="<yaml>") -> dict:
    """The map_server YAML document ``text`` as a dict (``yaml.safe_load``).

    A syntax error is a :class:`MapFormatError` naming ``name`` and the line and column;
    an empty document is ``{}``; a document that is not a mapping is an error.
    """
    yaml = _yaml_module()
    try:
        d = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.context_mark or exc.problem_mark  # where the broken construct starts
        what = "; ".join(str(t) for t in (exc.context, exc.problem) if t)
        raise MapFormatError(name, f"invalid YAML: {what}",
                             line=None if mark is None else mark.line + 1,
                             column=None if mark is None else mark.column + 1) from exc
    except yaml.YAMLError as exc:
        raise MapFormatError(name, f"invalid YAML: {exc}") from exc
    if d is None:
        return {}
    if not isinstance(d, dict):
        raise MapFormatError(
            name, f"expected a YAML mapping of map_server keys (image, resolution, ...), "
            f"got a {type(d).__name__}")
    return d


# ---------------------------------------------------------------------------
# Occupancy
# ---------------------------------------------------------------------------

def _as_number(v):
    """``v`` as a float, or None when it is not a number (booleans are not numbers)."""
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str):  # YAML 1.1 reads 5e-2 (no dot) as text; map_server reads a number
        try:
            return float(v)
        except ValueError:
            return None
    return None


def _number(d, key, default, name):
    raw = d.get(key, default)
    v = _as_number(raw)
    if v is None:
        raise MapFormatError(name, f"{key} must be a number, got {raw!r}")
    if not math.isfinite(v):
        raise MapFormatError(name, f"{key} must be finite, got {v!r}")
    return v


def ros_occupancy(channels: np.ndarray, names: str, *, negate=False,
                  occupied_thresh=DEFAULT_OCCUPIED_THRESH, free_thresh=DEFAULT_FREE_THRESH,
                  mode="trinary") -> tuple[np.ndarray, np.ndarray]:
    """(occupied, unknown) boolean arrays from image channels in [0, 1]."""
    colour = channels[:, :, :1] if names in ("grey", "grey_alpha") else channels[:, :, :3]
    v = np.rint(colour.mean(axis=2) * 255.0)
    if negate:
        v = 255.0 - v
    if mode == "raw":
        unknown = v > 100
        p = v / 100.0
    else:
        p = (255.0 - v) / 255.0
        unknown = np.zeros(v.shape, bool)
    occ = (p > occupied_thresh) & ~unknown
    free = (p < free_thresh) & ~unknown
    unknown = ~(occ | free)
    if mode == "scale" and names in ("grey_alpha", "rgba"):
        transparent = channels[:, :, -1] < 1.0
        occ &= ~transparent
        unknown |= transparent
    return occ, unknown


def read_ros_yaml(path, *, unknown: str = "occupied", require_free: bool = True) -> OccupancyMap:
    """Read a ROS map_server YAML and its image (see the module docstring)."""
    if unknown not in ("occupied", "free"):
        raise ValueError(f"unknown must be 'occupied' or 'free', got {unknown!r}")
    text = read_text(path)
    d = parse_map_yaml(text, path)
    if not d:
        raise MapFormatError(path, "empty YAML (expected map_server keys such as 'image')")
    image = d.get("image")
    if image is None or image == "":
        raise MapFormatError(path, "YAML has no 'image' key (the map image file)")
    if not isinstance(image, str):
        raise MapFormatError(path, f"'image' must be a file name, got {image!r}")
    if "resolution" not in d:
        raise MapFormatError(path, "YAML has no 'resolution' key")
    resolution = _number(d, "resolution", None, path)
    if resolution <= 0:
        raise MapFormatError(path, f"resolution must be positive, got {resolution}")
    origin = d.get("origin", [0.0, 0.0, 0.0])
    values = [_as_number(v) for v in origin] if isinstance(origin, list) else []
    if (len(values) not in (2, 3) or any(v is None or not math.isfinite(v) for v in values)):
        raise MapFormatError(path, f"origin must be a list [x, y, yaw] of numbers, got {origin!r}")
    origin = tuple(values) + ((0.0,) if len(values) == 2 else ())
    negate = d.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise MapFormatError(path, f"negate must be 0 or 1, got {negate!r}")
    occ_t = _number(d, "occupied_thresh", DEFAULT_OCCUPIED_THRESH, path)
    free_t = _number(d, "free_thresh", DEFAULT_FREE_THRESH, path)
    for key, val in (("occupied_thresh", occ_t), ("free_thresh", free_t)):
        if not 0.0 <= val <= 1.0:
            raise MapFormatError(path, f"{key} must be in [0, 1], got {val}")
    if free_t >= occ_t:
        raise MapFormatError(
            path, f"free_thresh ({free_t}) must be below occupied_thresh ({occ_t})")
    mode = d.get("mode", "trinary")
    if mode not in MODES:
        raise MapFormatError(path, f"mode must be one of {', '.join(MODES)}, got {mode!r}")

    img_path = Path(image)
    if not img_path.is_absolute():
        img_path = Path(path).parent / img_path
    if not img_path.exists():
        raise MapFormatError(path, f"image file {os.fspath(img_path)} not found")
    channels, names = image_channels(img_path)
    occ, unk = ros_occupancy(channels, names, negate=bool(negate), occupied_thresh=occ_t,
                             free_thresh=free_t, mode=mode)
    grid = occ | unk if unknown == "occupied" else occ
    if require_free:
        check_has_free(grid, path)
    return OccupancyMap(grid, resolution=resolution, origin=origin, source=os.fspath(path))
