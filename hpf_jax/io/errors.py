"""Errors raised by the map readers."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["MapFormatError"]


class MapFormatError(ValueError):
    """A map or scenario file that cannot be read.

    Every message starts with the file name, then (where known) the line and
    column, then what is wrong, e.g. ``maps/x.map: line 7: expected 64
    characters, got 63``.  The parts are also kept as attributes:
    ``path``, ``line``, ``column`` and ``reason``.
    """

    def __init__(self, path, reason: str, *, line: int | None = None,
                 column: int | None = None):
        self.path = None if path is None else os.fspath(path)
        self.reason = reason
        self.line = line
        self.column = column
        where = [self.path if self.path is not None else "<unknown file>"]
        if line is not None:
            where.append(f"line {line}")
        if column is not None:
            where.append(f"column {column}")
        super().__init__(": ".join(where + [reason]))


# -- helpers shared by the readers (private) --------------------------------


def read_bytes(path, what: str = "map file") -> bytes:
    """Read a whole file; missing file -> FileNotFoundError naming the path (as ``what``)."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(2, f"{what} not found: {os.fspath(path)}", os.fspath(path))
    if not p.is_file():
        raise MapFormatError(path, "not a regular file")
    try:
        return p.read_bytes()
    except OSError as exc:  # permissions and the like
        raise MapFormatError(path, f"cannot read file ({exc.strerror or exc})") from exc


def read_text(path, what: str = "map file") -> str:
    data = read_bytes(path, what)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MapFormatError(path, f"not a text file (undecodable byte at offset {exc.start})") from exc


def check_has_free(grid: np.ndarray, path) -> None:
    if not (~grid).any():
        raise MapFormatError(path, f"map has no free cell (all {grid.size} cells occupied)")


def text_head(data: bytes, size: int = 4096) -> str | None:
    """The first ``size`` bytes as text (UTF-8, BOM dropped), or None when they are not text."""
    try:
        return data[:size].decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        if exc.start >= size - 3:  # a character cut at the end of the window
            return data[:exc.start].decode("utf-8-sig")
        return None
