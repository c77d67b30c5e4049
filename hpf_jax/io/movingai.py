"""Moving AI grid benchmark files: ``.map`` grids and ``.scen`` scenario lists.

``.map``: ``type octile``, ``height H``, ``width W``, ``map``, then H rows of
W characters.  ``.``, ``G`` and ``S`` are passable; ``@``, ``O``, ``T`` and
``W`` are blocked; any other character is an error.

``.scen``: a ``version 1`` (or ``version 1.0``) line, then rows ``bucket map
width height start_x start_y goal_x goal_y optimal_length`` separated by tabs
or spaces.  x is the COLUMN and y the ROW; :class:`Scenario` stores
``(row, col)`` pairs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .errors import MapFormatError, check_has_free, read_text, text_head
from .map_value import OccupancyMap

__all__ = ["read_movingai_map", "load_scenarios", "sniff_movingai", "Scenario", "PASSABLE", "BLOCKED"]

PASSABLE = ".GS"
BLOCKED = "@OTW"


def sniff_movingai(data: bytes) -> bool:
    """Whether ``data`` starts like a Moving AI ``.map`` (a ``type`` or ``height`` line)."""
    text = text_head(data)
    if text is None:
        return False
    first = text.lstrip().split("\n", 1)[0].strip().lower()
    return first.startswith("type ") or first.startswith("height ")


def read_movingai_map(path, *, require_free: bool = True) -> OccupancyMap:
    """Read a Moving AI ``.map`` file."""
    text = read_text(path)
    lines = text.split("\n")
    lines = [ln[:-1] if ln.endswith("\r") else ln for ln in lines]
    header = {}
    i = 0
    while True:
        if i >= len(lines):
            missing = [k for k in ("type", "height", "width") if k not in header]
            what = f"'{missing[0]}' line" if missing else "'map' line"
            raise MapFormatError(path, f"bad header: file ends before the {what}")
        ln = lines[i].strip()
        i += 1
        if not ln:
            continue
        parts = ln.split()
        key = parts[0].lower()
        if key == "map":
            if len(parts) != 1:
                raise MapFormatError(path, f"bad header: expected 'map', got {ln!r}", line=i)
            break
        if key not in ("type", "height", "width") or len(parts) != 2:
            raise MapFormatError(
                path, f"bad header: expected 'type', 'height', 'width' or 'map', got {ln!r}", line=i)
        if key in header:
            raise MapFormatError(path, f"bad header: '{key}' given twice", line=i)
        if key == "type":
            header[key] = parts[1]
        else:
            try:
                v = int(parts[1])
            except ValueError:
                raise MapFormatError(path, f"bad header: {key} {parts[1]!r} is not an integer",
                                     line=i) from None
            if v <= 0:
                raise MapFormatError(path, f"bad header: {key} must be positive, got {v}", line=i)
            header[key] = v
    for k in ("type", "height", "width"):
        if k not in header:
            raise MapFormatError(path, f"bad header: no '{k}' line before 'map'")
    h, w = header["height"], header["width"]
    first = i  # index into lines of the first map row
    rows = lines[first:first + h]
    # trailing empty lines after the grid are fine; anything else is not
    extra = [j for j in range(first + h, len(lines)) if lines[j].strip()]
    if len(rows) < h or any(len(r) == 0 for r in rows):
        got = next((k for k, r in enumerate(rows) if len(r) == 0), len(rows))
        raise MapFormatError(path, f"expected {h} map rows (height {h}), got {got}")
    if extra:
        raise MapFormatError(path, f"expected {h} map rows (height {h}), found more",
                             line=extra[0] + 1)
    for k, r in enumerate(rows):
        if len(r) != w:
            raise MapFormatError(path, f"expected {w} characters, got {len(r)}", line=first + k + 1)
    try:
        arr = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(h, w)
    except UnicodeEncodeError:
        for k, r in enumerate(rows):
            for c, ch in enumerate(r):
                if ord(ch) > 127:
                    raise MapFormatError(path, f"unknown map character {ch!r}",
                                         line=first + k + 1, column=c + 1) from None
        raise  # pragma: no cover
    passable = np.isin(arr, np.frombuffer(PASSABLE.encode(), np.uint8))
    blocked = np.isin(arr, np.frombuffer(BLOCKED.encode(), np.uint8))
    bad = ~(passable | blocked)
    if bad.any():
        r, c = map(int, np.argwhere(bad)[0])
        raise MapFormatError(
            path, f"unknown map character {chr(arr[r, c])!r} (passable: {PASSABLE}, "
            f"blocked: {BLOCKED})", line=first + r + 1, column=c + 1)
    grid = ~passable
    if require_free:
        check_has_free(grid, path)
    return OccupancyMap(grid, source=os.fspath(path))


@dataclass(frozen=True)
class Scenario:
    """One row of a ``.scen`` file; ``start`` and ``goal`` are ``(row, col)``."""

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float


def load_scenarios(path, map=None) -> list[Scenario]:
    """Read a Moving AI ``.scen`` file.

    When ``map`` (an :class:`OccupancyMap` or the path of the ``.map``) is
    given, every row's width/height must match it and every start and goal
    must be inside it and on a free cell; otherwise MapFormatError names the
    offending line. A file without a scenario row (empty, or a ``version``
    line alone) is a MapFormatError too.
    """
    text = read_text(path, "scenario file")
    lines = text.split("\n")
    rows = []  # (lineno, fields)
    seen_version = False
    for lineno, raw in enumerate(lines, start=1):
        ln = raw.strip("\r\n")
        if not ln.strip():
            continue
        if not seen_version and not rows and ln.split()[0].lower() == "version":
            parts = ln.split()
            if len(parts) != 2 or parts[1] not in ("1", "1.0"):
                raise MapFormatError(path, f"unsupported scenario version {ln!r} "
                                     "(expected 'version 1' or 'version 1.0')", line=lineno)
            seen_version = True
            continue
        fields = ln.split("\t") if "\t" in ln else ln.split()
        fields = [f.strip() for f in fields if f.strip() != ""]
        if len(fields) != 9:
            raise MapFormatError(
                path, f"expected 9 fields (bucket map width height start_x start_y goal_x "
                f"goal_y optimal_length), got {len(fields)}", line=lineno)
        rows.append((lineno, fields))
    if not rows:
        raise MapFormatError(path, "no scenario rows after the 'version' line" if seen_version
                             else "empty scenario file (no 'version' line, no scenario rows)")

    n = len(rows)
    ints = np.empty((n, 7), dtype=np.int64)
    opt = np.empty(n, dtype=np.float64)
    names = []
    for k, (lineno, f) in enumerate(rows):
        try:
            ints[k] = [int(f[0]), int(f[2]), int(f[3]), int(f[4]), int(f[5]), int(f[6]), int(f[7])]
            opt[k] = float(f[8])
        except ValueError as exc:
            raise MapFormatError(path, f"bad scenario row ({exc})", line=lineno) from None
        names.append(f[1])
    linenos = np.array([r[0] for r in rows], dtype=np.int64)
    bucket, sw, sh, sx, sy, gx, gy = ints.T if n else [np.empty(0, np.int64)] * 7

    def fail(mask, reason):
        k = int(np.nonzero(mask)[0][0])
        raise MapFormatError(path, reason(k), line=int(linenos[k]))

    if n:
        neg = (sw <= 0) | (sh <= 0)
        if neg.any():
            fail(neg, lambda k: f"map size {sw[k]}x{sh[k]} (width x height) must be positive")
        for (x, y, what) in ((sx, sy, "start"), (gx, gy, "goal")):
            out = (x < 0) | (x >= sw) | (y < 0) | (y >= sh)
            if out.any():
                fail(out, lambda k: f"{what} (x={x[k]}, y={y[k]}) is outside the "
                     f"{sw[k]}x{sh[k]} map the row declares")
        if not np.isfinite(opt).all() or (opt < 0).any():
            fail(~np.isfinite(opt) | (opt < 0),
                 lambda k: f"optimal length {opt[k]} must be a non-negative number")

    if map is not None:
        m = map if isinstance(map, OccupancyMap) else _load_map_for_scen(map)
        h, w = m.shape
        mname = m.source or "the given map"
        if n:
            size = (sw != w) | (sh != h)
            if size.any():
                fail(size, lambda k: f"row declares a {sw[k]}x{sh[k]} (width x height) map but "
                     f"{mname} is {w}x{h}")
            free = ~m.grid
            for (x, y, what) in ((sx, sy, "start"), (gx, gy, "goal")):
                out = (x < 0) | (x >= w) | (y < 0) | (y >= h)
                if out.any():
                    fail(out, lambda k: f"{what} (x={x[k]}, y={y[k]}) is outside {mname} ({w}x{h})")
                blocked = ~free[y, x]
                if blocked.any():
                    fail(blocked, lambda k: f"{what} (row {y[k]}, col {x[k]}) is on an occupied "
                         f"cell of {mname}")

    return [Scenario(int(bucket[k]), names[k], int(sw[k]), int(sh[k]), (int(sy[k]), int(sx[k])),
                     (int(gy[k]), int(gx[k])), float(opt[k])) for k in range(n)]


def _load_map_for_scen(p):
    from .formats import load_map  # formats imports this module

    return load_map(p)
