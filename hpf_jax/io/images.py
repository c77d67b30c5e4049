"""Image maps, decoded by Pillow: every format it reads (PNG, PGM/PPM/PBM, BMP, JPEG, TIFF, GIF, ...).

The decoded image becomes float channels in [0, 1] (:func:`image_channels`):

=====================  ==========================================  ==============
Pillow mode            values                                      channel names
=====================  ==========================================  ==============
``1``                  0 or 1                                      ``grey``
``L``                  v / 255                                     ``grey``
``LA`` ``La``          grey and alpha, / 255                       ``grey_alpha``
``I;16`` ``I;16B`` ..  v / 65535 (16-bit PNG, TIFF, PGM)           ``grey``
``I``                  v / 65535, values must be in 0..65535       ``grey``
``F``                  as stored, values must be in [0, 1]         ``grey``
``P`` (palette)        the palette's RGB / 255                     ``rgb``
``PA``                 RGB and alpha / 255                         ``rgba``
``RGB`` ``RGBA``       / 255 (16-bit RGB PNGs come as 8-bit)       ``rgb`` ``rgba``
``CMYK`` ``YCbCr`` ..  converted to RGB (or RGBA) by Pillow        ``rgb``
=====================  ==========================================  ==============

Pillow rescales a PGM whose maxval is not 255 or 65535 to the full 8- or 16-bit range, so a
grey level is still value / maxval (to 1/65535). Transparency given by a palette's or a
colour key's ``transparency`` entry is ignored; an alpha band is kept (ROS ``scale`` mode
reads it). The EXIF / TIFF orientation tag is applied, and a multi-frame file (GIF, TIFF)
gives its first frame.

A plain image map is occupied where the grey level is below ``threshold`` (dark =
occupied); ``invert=True`` flips that. Colour becomes grey by luminance (ITU-R BT.601:
0.299 R + 0.587 G + 0.114 B, as Pillow's ``convert("L")``); alpha is ignored.

ROS map_server images (map_saver writes free 254, occupied 0 and unknown 205) hold a third
value the threshold cannot keep apart: at 0.5, unknown is free. Given ``unknown``
(``"occupied"`` or ``"free"``), :func:`read_image` reads the image as map_server does in
``trinary`` mode at its default thresholds (``hpf_jax/io/ros.py``), ``invert`` standing for
``negate``. Without it, an image in which at least ``UNKNOWN_GREY_SHARE`` of the pixels are
exactly map_saver's unknown grey (205; 50 with ``invert=True``, which map_server's
``negate`` reads as 205) is read by the threshold as before, and unless the threshold was
given (the reading asked for), with an
:class:`~hpf_jax.io.UnknownCellsWarning` saying how many, how the threshold read them and
what to do instead.
"""

from __future__ import annotations

import io
import os
import struct
import warnings
import zlib
from functools import cache
from pathlib import Path

import numpy as np

from .errors import (MapFormatError, UnknownCellsWarning, check_has_free, read_bytes,
                     refuse_path_as_grid, warn_caller, zero_one_as_bool)
from .map_value import OccupancyMap

__all__ = [
    "read_image", "read_png", "read_pgm", "image_channels", "grey_from_channels",
    "open_image", "image_suffixes", "sniff_image", "save_png", "save_pgm",
]

_LUMA = np.array([0.299, 0.587, 0.114])
# Modes read as they are (no conversion): mode -> (scale, channel names).
_DIRECT = {
    "1": (1.0, "grey"), "L": (255.0, "grey"), "LA": (255.0, "grey_alpha"),
    "I;16": (65535.0, "grey"), "I;16L": (65535.0, "grey"), "I;16B": (65535.0, "grey"),
    "I;16N": (65535.0, "grey"), "I": (65535.0, "grey"), "F": (1.0, "grey"),
    "RGB": (255.0, "rgb"), "RGBA": (255.0, "rgba"),
}
# Modes Pillow converts first: mode -> target mode.
_CONVERT = {"P": "RGB", "PA": "RGBA", "La": "LA", "RGBa": "RGBA", "RGBX": "RGB", "CMYK": "RGB",
            "YCbCr": "RGB"}
# Pillow's format names where they hide a common one (its PPM reader reads PGM and PBM too).
_FORMAT_LABELS = {"PPM": "PGM/PPM"}
# Decoder messages that mean the data stops early.
_TRUNCATED = ("truncat", "eof", "not enough", "unpack", "buffer", "incomplete")
_DECODE_ERRORS = (OSError, ValueError, SyntaxError, EOFError, struct.error, IndexError,
                  TypeError, KeyError, zlib.error)
#: The grey (of 255) that ROS map_saver writes for unknown cells, and the share of an image's
#: pixels holding exactly it from which reading the image by the threshold warns.
UNKNOWN_GREY = 205
UNKNOWN_GREY_SHARE = 0.01


def _pil():
    try:
        from PIL import Image
    except ImportError as exc:  # a declared dependency; say what to do if it is missing
        raise ImportError("reading image maps needs Pillow: pip install pillow") from exc
    return Image


# ---------------------------------------------------------------------------
# Which files are images
# ---------------------------------------------------------------------------

@cache
def image_suffixes() -> frozenset[str]:
    """The file suffixes (lower case, with the dot) of the formats Pillow can open."""
    Image = _pil()
    Image.init()
    return frozenset(ext.lower() for ext, fmt in Image.registered_extensions().items()
                     if fmt in Image.OPEN)


def _accepting_format(Image, head: bytes) -> str | None:
    """The first Pillow format whose header check accepts ``head`` (None when none does)."""
    Image.init()
    for fmt in Image.ID:
        accept = Image.OPEN[fmt][1]
        try:
            if accept is not None and accept(head[:16]):
                return fmt
        except Exception:  # noqa: BLE001 - a header check that fails on short input: not it
            continue
    return None


def sniff_image(data: bytes) -> bool:
    """Whether Pillow recognises ``data`` (a whole file) as an image, corrupt or not."""
    Image = _pil()
    try:
        with Image.open(io.BytesIO(data)):
            return True
    except Image.UnidentifiedImageError:
        return _accepting_format(Image, data) is not None
    except Exception:  # noqa: BLE001 - a plugin took the file and failed on it: an image
        return True


# ---------------------------------------------------------------------------
# Decoding
# ---------------------------------------------------------------------------

def _decode_error(path, fmt, exc) -> MapFormatError:
    what = f"{_FORMAT_LABELS.get(fmt, fmt)} file" if fmt else "image"
    text = str(exc) or type(exc).__name__
    kind = "truncated" if (isinstance(exc, EOFError)
                           or any(t in text.lower() for t in _TRUNCATED)) else "corrupt"
    if "unpack" in text:  # struct's own words for a header cut short
        text = "the file ends inside a header"
    return MapFormatError(path, f"{kind} {what}: {text}")


def _unidentified(Image, path, data: bytes) -> MapFormatError:
    """Why Pillow could not open ``data``: a format took the header and failed, or none did."""
    fmt = _accepting_format(Image, data)
    if fmt is None:
        return MapFormatError(
            path, "not an image: no format Pillow reads recognises its first bytes "
            "(bad signature)" if data else "not an image: the file is empty")
    try:  # ask that format's reader alone, for its reason
        Image.OPEN[fmt][0](io.BytesIO(data), os.fspath(path)).close()
    except Exception as exc:  # noqa: BLE001 - any decoder error is the reason
        return _decode_error(path, fmt, exc)
    return MapFormatError(path, f"corrupt {_FORMAT_LABELS.get(fmt, fmt)} file: Pillow cannot open it")


def open_image(path):
    """Read ``path`` with Pillow: the decoded (loaded) first frame, orientation applied.

    Every failure is a :class:`MapFormatError` naming the file: not an image, a truncated
    or corrupt file (for PNG every chunk's checksum and the end chunk are checked), an
    image too large for Pillow's decompression-bomb limit.
    """
    Image = _pil()
    from PIL import ImageOps

    data = read_bytes(path)  # FileNotFoundError / not a regular file
    fmt = None
    try:
        with Image.open(io.BytesIO(data)) as probe:
            fmt = probe.format
            probe.verify()  # PNG: chunk checksums up to IEND; most formats: nothing
        img = Image.open(io.BytesIO(data))
        img.load()
        img = ImageOps.exif_transpose(img)
    except Image.DecompressionBombError as exc:
        raise MapFormatError(path, f"image too large ({exc})") from exc
    except Image.UnidentifiedImageError:
        raise _unidentified(Image, path, data) from None
    except _DECODE_ERRORS as exc:
        raise _decode_error(path, fmt or _accepting_format(Image, data), exc) from exc
    return img


def _unsupported(path, img, why="") -> MapFormatError:
    return MapFormatError(
        path, f"unsupported image mode {img.mode!r}{why}; save the map as grey, RGB or RGBA "
        "(8- or 16-bit)")


def image_channels(path) -> tuple[np.ndarray, str]:
    """Float channels (H, W, C) in [0, 1] of any image Pillow reads, and their names.

    The names are ``"grey"``, ``"grey_alpha"``, ``"rgb"`` or ``"rgba"`` (see the module
    docstring for each Pillow mode).
    """
    img = open_image(path)
    mode = img.mode
    if mode in _CONVERT:
        try:
            with warnings.catch_warnings():  # palette transparency is ignored on purpose
                warnings.simplefilter("ignore", UserWarning)
                img = img.convert(_CONVERT[mode])
        except ValueError as exc:
            raise _unsupported(path, img, f" (Pillow cannot convert it: {exc})") from exc
    elif mode not in _DIRECT:
        raise _unsupported(path, img)
    scale, names = _DIRECT[img.mode]
    a = np.asarray(img)
    if img.mode in ("I", "F"):
        lo, hi = (0, 65535) if img.mode == "I" else (0.0, 1.0)
        if a.size and not (np.isfinite(a).all() and a.min() >= lo and a.max() <= hi):
            raise _unsupported(path, img, f" with values outside {lo}..{hi} "
                               f"(min {a.min()}, max {a.max()})")
    ch = a.astype(np.float64)
    if scale != 1.0:
        ch /= scale
    if ch.ndim == 2:
        ch = ch[:, :, None]
    return ch, names


def grey_from_channels(ch: np.ndarray, names: str) -> np.ndarray:
    """Luminance in [0, 1] from float channels; alpha is dropped."""
    if names in ("grey", "grey_alpha"):
        return ch[:, :, 0]
    return ch[:, :, :3] @ _LUMA


def _check_invert(invert):
    if not isinstance(invert, (bool, np.bool_)):  # a string such as "no" would be truthy
        raise ValueError(f"invert must be True or False, got {invert!r}")


def _to_map(grey, path, threshold, invert, require_free=True):
    if not 0.0 <= float(threshold) <= 1.0:
        raise ValueError(f"threshold must be in [0, 1], got {threshold!r}")
    _check_invert(invert)
    occ = grey < threshold
    if invert:
        occ = ~occ
    if require_free:
        check_has_free(occ, path)
    return OccupancyMap(occ, source=os.fspath(path))


def _unknown_grey(ch: np.ndarray, names: str, level: float) -> np.ndarray:
    """Where every colour channel is exactly ``level`` of 255 (alpha not looked at)."""
    colour = ch[:, :, :1] if names in ("grey", "grey_alpha") else ch[:, :, :3]
    return (np.abs(colour * 255.0 - level) < 1e-6).all(axis=2)


def _warn_unknown_grey(path, ch, names, occ, threshold, invert):
    # read inverted, map_server (negate 1) takes 255 - 205 for its unknown grey
    level = 255 - UNKNOWN_GREY if invert else UNKNOWN_GREY
    grey = _unknown_grey(ch, names, level)
    n, total = int(grey.sum()), grey.size
    if n == 0 or n < UNKNOWN_GREY_SHARE * total:
        return
    from .ros import yaml_naming

    n_occ = int(occ[grey].sum())
    read = ("occupied" if n_occ == n else "free" if n_occ == 0
            else f"occupied ({n_occ}) and free ({n - n_occ})")
    what = (f"ROS map_saver's grey for unknown cells ({UNKNOWN_GREY}) inverted" if invert
            else "what ROS map_saver writes for unknown cells")
    yaml = yaml_naming(path)
    todo, note = "", ""
    if yaml is not None:
        # offered only where the YAML's own thresholds keep this grey apart: a YAML may read it
        # as free (depot.yaml's free_thresh 0.25 does), and then it is the map's own reading
        from .ros import read_ros_yaml

        try:
            via = read_ros_yaml(yaml, unknown="occupied", require_free=False).grid
        except (ValueError, OSError):
            via = None
        if via is not None and via.shape == occ.shape and not via[grey].any():
            note = (f" The map_server YAML beside it that names this image, {os.fspath(yaml)}, "
                    "reads this grey as free too, by its own thresholds: load it for the map's own reading.")
        else:
            todo = f"load the map_server YAML beside it that names this image, {os.fspath(yaml)}, or "
    warn_caller(
        f"{os.fspath(path)}: {n} of {total} pixels ({100.0 * n / total:.1f} %) are grey "
        f"{level}, {what}, and the grey threshold ({threshold}"
        f"{', inverted' if invert else ''}) read them as {read}.{note} To read them as unknown, "
        f"{todo}pass unknown='occupied' (unknown cells blocked, the safe choice for planning) "
        "or unknown='free', which read the image by map_server's rule at its default "
        "thresholds (occupied_thresh 0.65, free_thresh 0.196).", UnknownCellsWarning)


def read_image(path, *, threshold: float | None = None, invert: bool = False,
               unknown: str | None = None, require_free: bool = True) -> OccupancyMap:
    """Read an image map (any format Pillow reads).

    With ``unknown`` None: occupied where the grey level is below ``threshold`` (in [0, 1],
    None: 0.5), or at or above it with ``invert=True``; an image with a substantial share of
    ROS's unknown grey warns unless ``threshold`` is given (see the module docstring). With ``unknown`` ``"occupied"`` or
    ``"free"``: ROS map_server's trinary rule at its default thresholds, ``invert`` as
    ``negate``; the pixels between the thresholds (unknown) become what ``unknown`` says,
    and ``threshold`` must be None.
    """
    if unknown not in (None, "occupied", "free"):
        raise ValueError(f"unknown must be 'occupied' or 'free', got {unknown!r}")
    if unknown is not None and threshold is not None:
        raise ValueError(
            f"threshold ({threshold!r}) and unknown={unknown!r} exclude each other: with "
            "unknown given, an image is read by map_server's thresholds (occupied_thresh 0.65, "
            "free_thresh 0.196); for other thresholds write a map_server YAML naming the image")
    chosen = threshold is not None  # a threshold given is the reading asked for: no warning
    if threshold is None:
        threshold = 0.5
    if not 0.0 <= float(threshold) <= 1.0:  # before decoding the file
        raise ValueError(f"threshold must be in [0, 1], got {threshold!r}")
    _check_invert(invert)
    ch, names = image_channels(path)
    if unknown is None:
        m = _to_map(grey_from_channels(ch, names), path, threshold, invert, require_free)
        if not chosen:
            _warn_unknown_grey(path, ch, names, m.grid, threshold, invert)
        return m
    from .ros import ros_occupancy  # ros imports this module

    occ, unk = ros_occupancy(ch, names, negate=bool(invert))
    grid = occ | unk if unknown == "occupied" else occ
    if require_free:
        check_has_free(grid, path)
    return OccupancyMap(grid, source=os.fspath(path))


# The names of the readers before every image went through Pillow: the same reader.
read_png = read_image
read_pgm = read_image


# ---------------------------------------------------------------------------
# Writers
# ---------------------------------------------------------------------------

def _grid_of(map_or_grid, path, call) -> np.ndarray:
    refuse_path_as_grid(map_or_grid, path, call, "map_or_grid")
    g = map_or_grid.grid if isinstance(map_or_grid, OccupancyMap) else np.asarray(map_or_grid)
    if g.ndim != 2:
        raise ValueError(f"expected a 2-D occupancy grid, got shape {g.shape}")
    g = zero_one_as_bool(g)
    if g.dtype != np.bool_:
        raise ValueError(f"expected a boolean occupancy grid (True = occupied), got dtype {g.dtype}")
    return g


def save_png(map_or_grid, path, *, bit_depth: int = 1) -> Path:
    """Write an occupancy grid as a grey PNG: black (0) = occupied, white = free.

    ``bit_depth`` is 1 (default, smallest) or 8 (values 0 / 255).  Reading the
    file back with :func:`load_map` gives the identical grid. A path given first is a
    TypeError saying so.
    """
    g = _grid_of(map_or_grid, path, "hpf_jax.io.save_png(map_or_grid, path)")
    if bit_depth not in (1, 8):
        raise ValueError(f"save_png: bit_depth must be 1 or 8, got {bit_depth}")
    Image = _pil()
    img = Image.fromarray(~g if bit_depth == 1 else np.where(g, 0, 255).astype(np.uint8))
    p = Path(path)
    img.save(p, format="PNG", optimize=True)
    return p


def save_pgm(map_or_grid, path) -> Path:
    """Write an occupancy grid as a binary PGM (P5): 0 = occupied, 254 = free.

    (254 / 0 are what ROS map_saver writes for free / occupied.) A path given first is a
    TypeError saying so.
    """
    g = _grid_of(map_or_grid, path, "hpf_jax.io.save_pgm(map_or_grid, path)")
    Image = _pil()
    p = Path(path)
    Image.fromarray(np.where(g, 0, 254).astype(np.uint8)).save(p, format="PPM")
    return p
