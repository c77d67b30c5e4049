"""ROS maps: map_server's YAML description beside an image (PGM, PNG, BMP, JPEG, ... any
format Pillow reads), and ``nav_msgs/OccupancyGrid`` arrays (:func:`from_ros_grid`).

The YAML is parsed by PyYAML (``yaml.safe_load``); the keys map_server reads are checked:
``image`` (relative to the YAML's folder), ``resolution``, ``origin`` ``[x, y, yaw]``,
``negate``, ``occupied_thresh``, ``free_thresh``, ``mode``. Numbers written in a form YAML
1.1 reads as text (``5e-2``) are accepted as numbers, as map_server accepts them.

Occupancy follows map_server's image loader (ROS 1's ``image_loader.cpp``; Nav2's
``map_io.cpp`` agrees but where said):

* the pixel value ``v`` is the mean of the channels, unrounded, on the scale 0..255 (16-bit
  images keep their full depth: a 16-bit value k counts as 255 k / 65535). In ``trinary``
  mode the mean includes alpha, as both loaders average it in (a grey and alpha pixel counts
  as (v, v, v, a), so a fully transparent white pixel has v = 191.25: unknown with the
  default thresholds); in ``scale`` and ``raw`` modes alpha is left out;
* ``negate: 1`` replaces ``v`` by ``255 - v`` (in every mode, as ROS 1; Nav2's raw mode
  ignores ``negate``);
* ``trinary`` (default) and ``scale``: ``p = (255 - v) / 255``; ``p >
  occupied_thresh`` is occupied, ``p < free_thresh`` free, the rest unknown (map_server's
  scale mode gives the rest graded values 1..99; a yes/no grid has none).
  In ``scale`` mode a pixel whose alpha is below full is unknown too, as in Nav2 (ROS 1
  makes only a fully transparent pixel between the thresholds unknown);
* ``raw``: ``v`` is the occupancy in percent: ``v > 100`` is unknown, else
  ``p = v / 100`` is compared with the same thresholds (so 0 free, 100
  occupied with the usual thresholds).

Unknown cells become occupied (``unknown="occupied"``, the default, the
safe choice for planning) or free (``unknown="free"``).

An image alone, read with ``unknown`` given (``load_map(image, unknown=...)``), follows the
same rule in ``trinary`` mode at the default thresholds (0.65, 0.196), ``invert`` standing
for ``negate`` (see ``hpf_jax/io/images.py``); :func:`yaml_naming` finds the YAML beside an
image that names it.

An ``OccupancyGrid``'s cells are read like ``raw`` mode: ``-1`` is unknown, ``0..100`` is the
occupancy in percent compared with the same thresholds. Its row 0 is the bottom row (lowest
y); :func:`from_ros_grid` flips it so that row 0 of the returned grid is the top, as for an
image map, and ``OccupancyMap.world_to_cell`` / ``cell_to_world`` agree with the message's
``origin``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .errors import MapFormatError, check_has_free, read_text, text_head
from .images import image_channels
from .map_value import OccupancyMap

__all__ = ["from_ros_grid", "parse_map_yaml", "read_ros_yaml", "ros_occupancy", "sniff_ros_yaml",
           "yaml_naming"]

DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196
MODES = ("trinary", "scale", "raw")
# A map_server YAML is a few lines; larger .yaml files beside an image are something else.
_YAML_MAX_BYTES = 64 * 1024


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
    """(occupied, unknown) boolean arrays from image channels in [0, 1] (``image_channels``),
    by map_server's pixel rule (the module docstring)."""
    v255 = channels * 255.0
    exact = np.rint(v255)
    # an 8-bit channel back to its integer exactly (k / 255 * 255 can miss k by an ulp), so
    # that the mean below is map_server's integer sum over the channels in double, bit for bit
    v255 = np.where(np.abs(v255 - exact) < 1e-6, exact, v255)
    alpha = names in ("grey_alpha", "rgba")
    if names in ("grey", "grey_alpha"):
        total, n = v255[:, :, 0], 1
    else:
        total, n = v255[:, :, :3].sum(axis=2), 3
    if alpha and mode == "trinary":
        # map_server averages alpha in with the colour channels in trinary mode, a grey and
        # alpha pixel as (v, v, v, a): a transparent pixel reads lighter
        total, n = (3.0 * total if n == 1 else total) + v255[:, :, -1], 4
    v = total / n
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
    if mode == "scale" and alpha:
        transparent = channels[:, :, -1] < 1.0
        occ &= ~transparent
        unknown |= transparent
    return occ, unknown


def read_ros_yaml(path, *, unknown: str | None = "occupied",
                  require_free: bool = True) -> OccupancyMap:
    """Read a ROS map_server YAML and its image (see the module docstring); ``unknown``
    None is "occupied"."""
    if unknown is None:
        unknown = "occupied"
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
    problem = _threshold_problem(occ_t, free_t)
    if problem:
        raise MapFormatError(path, problem)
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


def yaml_naming(image) -> Path | None:
    """The map_server YAML (``.yaml`` / ``.yml``) in ``image``'s folder whose ``image`` key
    names that file, or None; one with the image's stem is tried first. Files that are not
    such a YAML (unreadable, invalid, larger than a map_server YAML) are passed over."""
    img = Path(image)
    folder = img.parent
    try:
        found = [c for c in folder.iterdir() if c.suffix.lower() in (".yaml", ".yml")]
    except OSError:
        return None
    found.sort(key=lambda c: (c.stem != img.stem, c.name))
    for c in found:
        try:
            if not c.is_file() or c.stat().st_size > _YAML_MAX_BYTES:
                continue
            named = parse_map_yaml(read_text(c), c).get("image")
            if not isinstance(named, str) or not named:
                continue
            target = Path(named) if Path(named).is_absolute() else c.parent / named
            if target.exists() and os.path.samefile(target, img):
                return c
        except (MapFormatError, OSError, ImportError):
            continue
    return None


# ---------------------------------------------------------------------------
# nav_msgs/OccupancyGrid
# ---------------------------------------------------------------------------

def _threshold_problem(occupied_thresh: float, free_thresh: float) -> str | None:
    """What is wrong with a pair of map_server thresholds, or None."""
    for key, val in (("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)):
        if not 0.0 <= val <= 1.0:
            return f"{key} must be in [0, 1], got {val}"
    if free_thresh >= occupied_thresh:
        return f"free_thresh ({free_thresh}) must be below occupied_thresh ({occupied_thresh})"
    return None


def _pose_xy_yaw(origin) -> tuple[float, float, float]:
    """(x, y, yaw) from a sequence ``(x, y[, yaw])`` or a ``geometry_msgs/Pose``-like object."""
    if origin is None:
        return (0.0, 0.0, 0.0)
    if hasattr(origin, "position") and hasattr(origin, "orientation"):
        q = origin.orientation
        qx, qy, qz, qw = (float(q.x), float(q.y), float(q.z), float(q.w))
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return float(origin.position.x), float(origin.position.y), yaw
    try:
        values = [float(v) for v in origin]
    except (TypeError, ValueError):
        values = []
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise ValueError(f"origin must be (x, y), (x, y, yaw) or a Pose, got {origin!r}")
    return tuple(values) + ((0.0,) if len(values) == 2 else ())


def _grid_data(data) -> np.ndarray:
    if isinstance(data, (bytes, bytearray, memoryview)):
        return np.frombuffer(data, dtype=np.int8)  # the message's int8[] as raw bytes
    a = np.asarray(data)
    if a.dtype == np.uint8:  # int8 data read as unsigned bytes: 255 is -1
        a = a.view(np.int8)
    if a.dtype == np.bool_ or not (np.issubdtype(a.dtype, np.integer) or a.size == 0):
        raise ValueError(f"OccupancyGrid data must be integers (int8: -1 unknown, 0..100), "
                         f"got dtype {a.dtype}")
    return a


def from_ros_grid(data, width: int, height: int, *, resolution: float | None = None,
                  origin=(0.0, 0.0, 0.0), occupied_thresh: float = DEFAULT_OCCUPIED_THRESH,
                  free_thresh: float = DEFAULT_FREE_THRESH, unknown: str = "occupied",
                  require_free: bool = True) -> OccupancyMap:
    """An :class:`OccupancyMap` from the fields of a ``nav_msgs/OccupancyGrid``.

    Args:
      data: the message's ``data``: ``width * height`` int8 values in row-major order, row 0
        at the BOTTOM (the row through ``origin``), as a sequence, a NumPy array (flat, or
        ``(height, width)`` in the message's row order), ``array('b')`` or raw bytes. ``-1``
        is unknown, ``0..100`` the occupancy probability in percent; a uint8 array is taken
        as int8 bytes (255 = -1). Any other value is an error.
      width, height: ``info.width`` and ``info.height`` (cells).
      resolution: ``info.resolution``, metres per cell (None: no metric scale).
      origin: ``info.origin``: ``(x, y)``, ``(x, y, yaw)`` or a ``geometry_msgs/Pose``
        (its quaternion's yaw is used), the world pose of the lower-left corner of cell 0.
      occupied_thresh, free_thresh: a cell is occupied when ``value / 100 >
        occupied_thresh``, free when ``value / 100 < free_thresh``, unknown otherwise (and
        when ``-1``); map_server's defaults 0.65 and 0.196.
      unknown: ``"occupied"`` (default, safe for planning) or ``"free"``: what unknown cells
        become.
      require_free: raise ValueError when no cell is free.

    Returns:
      An ``OccupancyMap`` of shape ``(height, width)`` whose row 0 is the TOP row (the
      message's last row), so that ``world_to_cell`` / ``cell_to_world`` use the message's
      frame. Example (rclpy)::

          m = hpf.io.from_ros_grid(msg.data, msg.info.width, msg.info.height,
                                   resolution=msg.info.resolution, origin=msg.info.origin)
    """
    if unknown not in ("occupied", "free"):
        raise ValueError(f"unknown must be 'occupied' or 'free', got {unknown!r}")
    dims = []
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
            raise ValueError(f"OccupancyGrid {name} must be a positive integer, got {v!r}")
        dims.append(int(v))
    w, h = dims

    def fail(msg):
        raise ValueError(f"OccupancyGrid: {msg}")

    problem = _threshold_problem(float(occupied_thresh), float(free_thresh))
    if problem:
        fail(problem)
    a = _grid_data(data)
    if a.ndim == 2 and a.shape != (h, w):
        fail(f"data of shape {a.shape} does not match height x width = ({h}, {w})")
    if a.ndim > 2 or a.size != w * h:
        fail(f"data has {a.size} values, expected width * height = {w} * {h} = {w * h}")
    a = a.reshape(h, w).astype(np.int16)
    bad = (a < -1) | (a > 100)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        fail(f"value {int(a.flat[i])} at index {i} (x={i % w}, y={i // w}) is not -1 "
             "(unknown) or an occupancy in 0..100")
    p = a / 100.0
    known = a >= 0
    occ = known & (p > float(occupied_thresh))
    free = known & (p < float(free_thresh))
    grid = ~free if unknown == "occupied" else occ
    grid = grid[::-1]  # message row 0 is the bottom; ours is the top
    if require_free and grid.all():
        fail(f"no free cell (all {grid.size} cells occupied or unknown)")
    return OccupancyMap(grid, resolution=resolution, origin=_pose_xy_yaw(origin))
