"""ROS map_server maps: a YAML description beside a PGM/PNG image.

The YAML is parsed by a small reader of flat ``key: value`` documents (what
map_server writes): comments, quoted strings, numbers, booleans, flow lists
``[x, y, yaw]`` and block lists (``- x`` lines) are understood; nesting is not.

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

__all__ = ["parse_simple_yaml", "read_ros_yaml", "ros_occupancy", "sniff_ros_yaml"]

DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196
MODES = ("trinary", "scale", "raw")


def sniff_ros_yaml(data: bytes) -> bool:
    """Whether ``data`` looks like a map_server YAML (text with an ``image:`` line)."""
    text = text_head(data)
    return text is not None and any(ln.strip().startswith("image:") for ln in text.splitlines())


# ---------------------------------------------------------------------------
# Minimal YAML
# ---------------------------------------------------------------------------

def _strip_comment(line: str) -> str:
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1] in " \t"):
            return line[:i]
    return line


def _scalar(text: str, name, lineno):
    t = text.strip()
    if not t:
        return None
    if t[0] in "'\"":
        if len(t) < 2 or t[-1] != t[0]:
            raise MapFormatError(name, f"unterminated quoted string {t!r}", line=lineno)
        inner = t[1:-1]
        if t[0] == "'":
            return inner.replace("''", "'")
        return inner.replace('\\"', '"').replace("\\\\", "\\")
    low = t.lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("null", "~"):
        return None
    try:
        return int(t)
    except ValueError:
        pass
    try:
        return float(t)
    except ValueError:
        return t


def _flow_list(text: str, name, lineno):
    t = text.strip()
    if not t.endswith("]"):
        raise MapFormatError(name, f"unterminated list {t!r}", line=lineno)
    inner = t[1:-1].strip()
    if not inner:
        return []
    return [_scalar(p, name, lineno) for p in inner.split(",")]


def parse_simple_yaml(text: str, name="<yaml>") -> dict:
    """Parse a flat ``key: value`` YAML document into a dict."""
    out: dict = {}
    pending = None  # key awaiting a block list
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = _strip_comment(raw).rstrip()
        if not line.strip() or line.strip() in ("---", "..."):
            continue
        stripped = line.strip()
        if stripped.startswith("- "):
            if pending is None:
                raise MapFormatError(name, f"list item without a key: {stripped!r}", line=lineno)
            out[pending].append(_scalar(stripped[2:], name, lineno))
            continue
        if line[0] in " \t" and pending is None:
            raise MapFormatError(name, f"nested YAML is not supported: {stripped!r}", line=lineno)
        if pending is not None and out[pending] == []:
            out[pending] = None
        key, sep, value = stripped.partition(":")
        if not sep or not key.strip():
            raise MapFormatError(name, f"expected 'key: value', got {stripped!r}", line=lineno)
        key = key.strip().strip("'\"")
        value = value.strip()
        if value.startswith("["):
            out[key] = _flow_list(value, name, lineno)
            pending = None
        elif value == "":
            out[key] = []
            pending = key
        else:
            out[key] = _scalar(value, name, lineno)
            pending = None
    if pending is not None and out[pending] == []:
        out[pending] = None  # a key with nothing after it is null
    return out


# ---------------------------------------------------------------------------
# Occupancy
# ---------------------------------------------------------------------------

def _number(d, key, default, name):
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MapFormatError(name, f"{key} must be a number, got {v!r}")
    v = float(v)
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
    d = parse_simple_yaml(text, path)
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
    if (not isinstance(origin, list) or len(origin) not in (2, 3)
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin)):
        raise MapFormatError(path, f"origin must be a list [x, y, yaw] of numbers, got {origin!r}")
    origin = tuple(float(v) for v in origin) + ((0.0,) if len(origin) == 2 else ())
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
