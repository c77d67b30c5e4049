"""Image maps: a PNG decoder/encoder written with zlib + numpy, and PGM (P2/P5).

Grey levels are normalised to [0, 1]; colour is turned into grey by luminance
(ITU-R BT.601: 0.299 R + 0.587 G + 0.114 B, as Pillow's ``convert("L")``).
Alpha is ignored.  A cell is occupied when its grey level is below
``threshold`` (dark = occupied); ``invert=True`` flips that.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

from .errors import MapFormatError, check_has_free, read_bytes, read_text
from .map_value import OccupancyMap

__all__ = [
    "decode_png", "png_channels", "read_png", "read_pgm", "pgm_channels",
    "image_channels", "grey_from_channels", "read_image", "save_png", "encode_png", "save_pgm",
]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
_COLOUR_NAMES = {0: "grey", 2: "RGB", 3: "palette", 4: "grey+alpha", 6: "RGBA"}
_ALLOWED_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
_LUMA = np.array([0.299, 0.587, 0.114])


# ---------------------------------------------------------------------------
# PNG decoding
# ---------------------------------------------------------------------------

def _png_chunks(data: bytes, name):
    """Yield (type, payload) for every chunk, checking lengths and CRCs."""
    if len(data) < 8 or data[:8] != PNG_SIGNATURE:
        raise MapFormatError(name, "not a PNG file (bad signature)")
    pos = 8
    n = len(data)
    while True:
        if pos + 8 > n:
            raise MapFormatError(name, f"truncated PNG: chunk header cut off at byte {pos} (no IEND chunk)")
        length, ctype = struct.unpack(">I4s", data[pos:pos + 8])
        if length > 0x7FFFFFFF:
            raise MapFormatError(name, f"corrupt PNG: chunk length {length} at byte {pos} is too large")
        end = pos + 8 + length
        if end + 4 > n:
            raise MapFormatError(
                name, f"truncated PNG: chunk {ctype!r} at byte {pos} needs {length + 12} bytes, "
                f"only {n - pos} left")
        payload = data[pos + 8:end]
        (crc,) = struct.unpack(">I", data[end:end + 4])
        if zlib.crc32(ctype + payload) & 0xFFFFFFFF != crc:
            raise MapFormatError(name, f"corrupt PNG: CRC mismatch in chunk {ctype!r} at byte {pos}")
        yield ctype, payload
        if ctype == b"IEND":
            return
        pos = end + 4


def _paeth_row(line: bytearray, prior, bpp: int) -> None:
    for i in range(len(line)):
        a = line[i - bpp] if i >= bpp else 0
        b = prior[i]
        c = prior[i - bpp] if i >= bpp else 0
        p = a + b - c
        pa = abs(p - a)
        pb = abs(p - b)
        pc = abs(p - c)
        if pa <= pb and pa <= pc:
            pred = a
        elif pb <= pc:
            pred = b
        else:
            pred = c
        line[i] = (line[i] + pred) & 0xFF


def _avg_row(line: bytearray, prior, bpp: int) -> None:
    for i in range(len(line)):
        a = line[i - bpp] if i >= bpp else 0
        line[i] = (line[i] + ((a + prior[i]) >> 1)) & 0xFF


def _unfilter(raw: bytes, height: int, stride: int, bpp: int, name) -> np.ndarray:
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(height, stride + 1)
    ftypes = rows[:, 0]
    bad = np.nonzero(ftypes > 4)[0]
    if bad.size:
        r = int(bad[0])
        raise MapFormatError(name, f"corrupt PNG: row {r} has unknown filter type {int(ftypes[r])}")
    out = np.empty((height, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.uint8)
    for r in range(height):
        line = rows[r, 1:]
        ft = ftypes[r]
        if ft == 0:
            cur = line.copy()
        elif ft == 1:  # Sub: running sum per byte lane (uint8 wraps mod 256)
            cur = np.cumsum(line.reshape(-1, bpp), axis=0, dtype=np.uint8).reshape(-1) \
                if stride % bpp == 0 else _sub_slow(line, bpp)
        elif ft == 2:  # Up
            cur = line + prev  # uint8 wraps
        elif ft == 3:  # Average
            buf = bytearray(line.tobytes())
            _avg_row(buf, prev.tobytes(), bpp)
            cur = np.frombuffer(bytes(buf), dtype=np.uint8)
        else:  # Paeth
            buf = bytearray(line.tobytes())
            _paeth_row(buf, prev.tobytes(), bpp)
            cur = np.frombuffer(bytes(buf), dtype=np.uint8)
        out[r] = cur
        prev = out[r]
    return out


def _sub_slow(line: np.ndarray, bpp: int) -> np.ndarray:
    buf = bytearray(line.tobytes())
    for i in range(bpp, len(buf)):
        buf[i] = (buf[i] + buf[i - bpp]) & 0xFF
    return np.frombuffer(bytes(buf), dtype=np.uint8)


def decode_png(data: bytes, name="<bytes>") -> tuple[np.ndarray, dict]:
    """Decode PNG bytes to raw samples.

    Returns ``(samples, info)``: ``samples`` has shape (H, W, C) with dtype
    uint8 or uint16 holding the stored sample values (palette images are
    expanded to RGB, C=3, 8-bit); ``info`` has ``bit_depth``, ``colour_type``,
    ``maxval`` (the largest sample value, e.g. 1 for a 1-bit grey image),
    ``channels`` (names such as ``"grey"``, ``"rgb"``, ``"rgba"``).
    """
    ihdr = None
    palette = None
    idat = []
    seen_iend = False
    for ctype, payload in _png_chunks(data, name):
        if ihdr is None and ctype != b"IHDR":
            raise MapFormatError(name, f"corrupt PNG: first chunk is {ctype!r}, expected IHDR")
        if ctype == b"IHDR":
            if ihdr is not None:
                raise MapFormatError(name, "corrupt PNG: more than one IHDR chunk")
            if len(payload) != 13:
                raise MapFormatError(name, f"corrupt PNG: IHDR has {len(payload)} bytes, expected 13")
            ihdr = struct.unpack(">IIBBBBB", payload)
        elif ctype == b"PLTE":
            if len(payload) % 3 or not payload:
                raise MapFormatError(name, f"corrupt PNG: PLTE length {len(payload)} is not a multiple of 3")
            palette = np.frombuffer(payload, dtype=np.uint8).reshape(-1, 3)
        elif ctype == b"IDAT":
            idat.append(payload)
        elif ctype == b"IEND":
            seen_iend = True
        elif not (ctype[0] & 0x20):  # critical chunk we do not know
            raise MapFormatError(name, f"unsupported critical PNG chunk {ctype!r}")
    if not seen_iend:  # pragma: no cover - _png_chunks raises first
        raise MapFormatError(name, "truncated PNG: no IEND chunk")

    width, height, depth, ctype_, comp, filt, interlace = ihdr
    if width == 0 or height == 0:
        raise MapFormatError(name, f"corrupt PNG: image size {width}x{height}")
    if ctype_ not in _CHANNELS:
        raise MapFormatError(name, f"corrupt PNG: unknown colour type {ctype_}")
    if depth not in _ALLOWED_DEPTHS[ctype_]:
        raise MapFormatError(
            name, f"corrupt PNG: bit depth {depth} is not allowed for colour type "
            f"{ctype_} ({_COLOUR_NAMES[ctype_]})")
    if comp != 0 or filt != 0:
        raise MapFormatError(name, f"corrupt PNG: unknown compression/filter method {comp}/{filt}")
    if interlace == 1:
        raise MapFormatError(name, "interlaced (Adam7) PNG is not supported; re-save it non-interlaced")
    if interlace != 0:
        raise MapFormatError(name, f"corrupt PNG: unknown interlace method {interlace}")
    if ctype_ == 3 and palette is None:
        raise MapFormatError(name, "corrupt PNG: palette image without a PLTE chunk")
    if not idat:
        raise MapFormatError(name, "corrupt PNG: no IDAT chunk")

    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error as exc:
        raise MapFormatError(name, f"corrupt PNG: image data does not decompress ({exc})") from exc

    nch = _CHANNELS[ctype_]
    bits_pp = nch * depth
    stride = (width * bits_pp + 7) // 8
    bpp = max(1, bits_pp // 8)
    expected = height * (stride + 1)
    if len(raw) != expected:
        raise MapFormatError(
            name, f"corrupt PNG: image data has {len(raw)} bytes, expected {expected} "
            f"for {width}x{height} {_COLOUR_NAMES[ctype_]} at {depth} bits")
    rows = _unfilter(raw, height, stride, bpp, name)

    if depth == 16:
        samples = rows.view(">u2").astype(np.uint16).reshape(height, width, nch)
    elif depth == 8:
        samples = rows.reshape(height, width, nch)
    else:
        bits = np.unpackbits(rows, axis=1)[:, :width * depth].reshape(height, width, depth)
        weights = (1 << np.arange(depth - 1, -1, -1)).astype(np.uint8)
        samples = (bits * weights).sum(axis=2, dtype=np.uint8)[:, :, None]

    maxval = (1 << depth) - 1
    if ctype_ == 3:
        idx = samples[:, :, 0]
        if idx.max() >= len(palette):
            raise MapFormatError(
                name, f"corrupt PNG: palette index {int(idx.max())} but palette has "
                f"{len(palette)} entries")
        samples = palette[idx]
        maxval = 255
        names = "rgb"
    else:
        names = {0: "grey", 2: "rgb", 4: "grey_alpha", 6: "rgba"}[ctype_]
    info = {"bit_depth": depth, "colour_type": ctype_, "maxval": maxval, "channels": names,
            "width": width, "height": height}
    return np.ascontiguousarray(samples), info


def png_channels(path) -> tuple[np.ndarray, str]:
    """Read a PNG: float channels in [0, 1] with shape (H, W, C) and their names."""
    samples, info = decode_png(read_bytes(path), path)
    return samples.astype(np.float64) / info["maxval"], info["channels"]


# ---------------------------------------------------------------------------
# PGM
# ---------------------------------------------------------------------------

def _pgm_header(data: bytes, name):
    """Parse magic, width, height, maxval; return them and the data offset."""
    if len(data) < 2 or data[:2] not in (b"P2", b"P5"):
        raise MapFormatError(name, "not a PGM file (expected magic 'P2' or 'P5')")
    pos = 2
    tokens = []
    n = len(data)
    while len(tokens) < 3:
        # skip whitespace and comments
        while pos < n and (data[pos] in b" \t\r\n\v\f" or data[pos] == 0x23):
            if data[pos] == 0x23:
                while pos < n and data[pos] not in b"\r\n":
                    pos += 1
            else:
                pos += 1
        start = pos
        while pos < n and data[pos] not in b" \t\r\n\v\f#":
            pos += 1
        if start == pos:
            raise MapFormatError(name, "truncated PGM header (expected width, height and maxval)")
        tok = data[start:pos]
        if not tok.isdigit():
            raise MapFormatError(name, f"bad PGM header: {tok.decode('latin-1')!r} is not a number")
        tokens.append(int(tok))
    width, height, maxval = tokens
    if width <= 0 or height <= 0:
        raise MapFormatError(name, f"bad PGM header: image size {width}x{height}")
    if not 0 < maxval < 65536:
        raise MapFormatError(name, f"bad PGM header: maxval {maxval} not in 1..65535")
    return data[:2].decode(), width, height, maxval, pos


def pgm_samples(data: bytes, name="<bytes>") -> tuple[np.ndarray, int]:
    """Decode PGM bytes: (H, W) integer samples and maxval."""
    magic, width, height, maxval, pos = _pgm_header(data, name)
    count = width * height
    if magic == "P5":
        if pos >= len(data) or data[pos] not in b" \t\r\n\v\f":
            raise MapFormatError(name, "bad PGM header: no whitespace after maxval")
        pos += 1
        nbytes = 1 if maxval < 256 else 2
        body = data[pos:]
        need = count * nbytes
        if len(body) < need:
            raise MapFormatError(
                name, f"truncated PGM: {width}x{height} at {8 * nbytes} bits needs {need} bytes "
                f"of pixel data, got {len(body)}")
        dt = np.uint8 if nbytes == 1 else np.dtype(">u2")
        vals = np.frombuffer(body[:need], dtype=dt).astype(np.uint16 if nbytes == 2 else np.uint8)
    else:
        text = data[pos:]
        # strip comments then split into numbers
        lines = []
        for ln in text.split(b"\n"):
            k = ln.find(b"#")
            lines.append(ln if k < 0 else ln[:k])
        toks = b" ".join(lines).split()
        if len(toks) < count:
            raise MapFormatError(name, f"truncated PGM: expected {count} values, got {len(toks)}")
        if len(toks) > count:
            raise MapFormatError(name, f"bad PGM: expected {count} values, got {len(toks)}")
        try:
            vals = np.array([int(t) for t in toks], dtype=np.int64)
        except ValueError as exc:
            raise MapFormatError(name, f"bad PGM: non-numeric pixel value ({exc})") from exc
        if vals.size and (vals.min() < 0):
            raise MapFormatError(name, "bad PGM: negative pixel value")
        vals = vals.astype(np.uint16 if maxval > 255 else np.int64)
    if vals.size and int(vals.max()) > maxval:
        raise MapFormatError(name, f"bad PGM: pixel value {int(vals.max())} exceeds maxval {maxval}")
    return vals.reshape(height, width), maxval


def pgm_channels(path) -> tuple[np.ndarray, str]:
    vals, maxval = pgm_samples(read_bytes(path), path)
    return (vals.astype(np.float64) / maxval)[:, :, None], "grey"


# ---------------------------------------------------------------------------
# Common image -> occupancy
# ---------------------------------------------------------------------------

def image_channels(path) -> tuple[np.ndarray, str]:
    """Float channels (H, W, C) in [0, 1] of a PNG or PGM, by magic bytes."""
    data = read_bytes(path)
    if data[:8] == PNG_SIGNATURE:
        s, info = decode_png(data, path)
        return s.astype(np.float64) / info["maxval"], info["channels"]
    if data[:2] in (b"P2", b"P5"):
        vals, maxval = pgm_samples(data, path)
        return (vals.astype(np.float64) / maxval)[:, :, None], "grey"
    raise MapFormatError(path, "not a PNG or PGM image (unrecognised magic bytes)")


def grey_from_channels(ch: np.ndarray, names: str) -> np.ndarray:
    """Luminance in [0, 1] from float channels; alpha is dropped."""
    if names in ("grey", "grey_alpha"):
        return ch[:, :, 0]
    return ch[:, :, :3] @ _LUMA


def _to_map(grey, path, threshold, invert, require_free=True):
    if not 0.0 <= float(threshold) <= 1.0:
        raise ValueError(f"threshold must be in [0, 1], got {threshold!r}")
    occ = grey < threshold
    if invert:
        occ = ~occ
    if require_free:
        check_has_free(occ, path)
    return OccupancyMap(occ, source=os.fspath(path))


def read_png(path, *, threshold: float = 0.5, invert: bool = False,
             require_free: bool = True) -> OccupancyMap:
    """Read a PNG map: occupied where the luminance (in [0, 1]) is below ``threshold``."""
    ch, names = png_channels(path)
    return _to_map(grey_from_channels(ch, names), path, threshold, invert, require_free)


def read_pgm(path, *, threshold: float = 0.5, invert: bool = False,
             require_free: bool = True) -> OccupancyMap:
    """Read a PGM (P2 or P5) map: occupied where value / maxval is below ``threshold``."""
    ch, _ = pgm_channels(path)
    return _to_map(ch[:, :, 0], path, threshold, invert, require_free)


def read_image(path, *, threshold: float = 0.5, invert: bool = False,
               require_free: bool = True) -> OccupancyMap:
    """PNG or PGM, by magic bytes."""
    ch, names = image_channels(path)
    return _to_map(grey_from_channels(ch, names), path, threshold, invert, require_free)


# ---------------------------------------------------------------------------
# Writers
# ---------------------------------------------------------------------------

def _chunk(ctype: bytes, payload: bytes) -> bytes:
    return (struct.pack(">I", len(payload)) + ctype + payload
            + struct.pack(">I", zlib.crc32(ctype + payload) & 0xFFFFFFFF))


def encode_png(samples: np.ndarray, bit_depth: int = 8) -> bytes:
    """Encode a 2-D grey array (values already in 0 .. 2**bit_depth - 1) as PNG bytes.

    ``bit_depth`` is 1, 2, 4, 8 or 16.  Rows are written with filter type 0.
    """
    a = np.asarray(samples)
    if a.ndim != 2:
        raise ValueError(f"encode_png: expected a 2-D array, got shape {a.shape}")
    if bit_depth not in (1, 2, 4, 8, 16):
        raise ValueError(f"encode_png: bit depth must be 1, 2, 4, 8 or 16, got {bit_depth}")
    h, w = a.shape
    top = (1 << bit_depth) - 1
    if a.size and (a.min() < 0 or a.max() > top):
        raise ValueError(f"encode_png: values must be in 0..{top} for {bit_depth}-bit")
    if bit_depth == 16:
        rows = a.astype(">u2").view(np.uint8).reshape(h, 2 * w)
    elif bit_depth == 8:
        rows = a.astype(np.uint8)
    else:
        v = a.astype(np.uint8)
        shifts = np.arange(bit_depth - 1, -1, -1, dtype=np.uint8)
        bits = ((v[:, :, None] >> shifts) & 1).reshape(h, w * bit_depth).astype(np.uint8)
        rows = np.packbits(bits, axis=1)
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rows], axis=1).tobytes()
    ihdr = struct.pack(">IIBBBBB", w, h, bit_depth, 0, 0, 0, 0)
    return (PNG_SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(raw, 9))
            + _chunk(b"IEND", b""))


def _grid_of(map_or_grid) -> np.ndarray:
    g = map_or_grid.grid if isinstance(map_or_grid, OccupancyMap) else np.asarray(map_or_grid)
    if g.ndim != 2:
        raise ValueError(f"expected a 2-D occupancy grid, got shape {g.shape}")
    if g.dtype != np.bool_:
        if np.issubdtype(g.dtype, np.integer) and g.size and np.isin(g, (0, 1)).all():
            g = g.astype(bool)
        else:
            raise ValueError(f"expected a boolean occupancy grid (True = occupied), got dtype {g.dtype}")
    return g


def save_png(map_or_grid, path, *, bit_depth: int = 1) -> Path:
    """Write an occupancy grid as a grey PNG: black (0) = occupied, white = free.

    ``bit_depth`` is 1 (default, smallest) or 8 (values 0 / 255).  Reading the
    file back with :func:`load_map` gives the identical grid.
    """
    g = _grid_of(map_or_grid)
    if bit_depth not in (1, 8):
        raise ValueError(f"save_png: bit_depth must be 1 or 8, got {bit_depth}")
    top = (1 << bit_depth) - 1
    samples = np.where(g, 0, top)
    p = Path(path)
    p.write_bytes(encode_png(samples, bit_depth))
    return p


def save_pgm(map_or_grid, path) -> Path:
    """Write an occupancy grid as a binary PGM (P5): 0 = occupied, 254 = free.

    (254 / 0 are what ROS map_saver writes for free / occupied.)
    """
    g = _grid_of(map_or_grid)
    h, w = g.shape
    body = np.where(g, 0, 254).astype(np.uint8).tobytes()
    p = Path(path)
    p.write_bytes(f"P5\n{w} {h}\n255\n".encode() + body)
    return p
