"""Errors and warnings of the map readers and writers."""

from __future__ import annotations

import errno
import os
import sys
import warnings
from pathlib import Path

import numpy as np

__all__ = ["MapFormatError", "UnknownCellsWarning"]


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


class UnknownCellsWarning(UserWarning):
    """An image map read by its grey threshold although many of its pixels hold the grey
    that ROS map_saver writes for unknown cells (205): the message says how many, how the
    threshold read them, and how to read them as unknown instead."""


class MissingFileError(FileNotFoundError):
    """A FileNotFoundError whose text is its message alone: the standard form
    (``[Errno 2] message: 'path'``) repeats the path the message already names. ``errno``,
    ``strerror`` and ``filename`` are those of any FileNotFoundError."""

    def __str__(self):
        return str(self.strerror)


def not_found(path, message: str) -> FileNotFoundError:
    """The FileNotFoundError for ``path``, its text ``message`` (which names the path)."""
    return MissingFileError(errno.ENOENT, message, os.fspath(path))


def refuse_path_as_grid(value, other, call: str, grid_name: str = "grid",
                        what: str = "the grid") -> None:
    """TypeError when ``value``, given as the argument ``grid_name`` of ``call`` (which
    expects ``what`` there), is a file path: the writers take the grid and the path in a
    fixed order, which differs between ``hpf_jax.io`` (grid first) and ``hpf_jax.voxels``
    (path first)."""
    if not isinstance(value, (str, bytes, os.PathLike)):
        return
    if isinstance(other, (str, bytes, os.PathLike)):
        why = f"{grid_name} must be {what}, not a path"
    else:
        why = "the arguments are the wrong way round"
    name = call.split("(", 1)[0].rsplit(".", 1)[-1]
    raise TypeError(f"{name}: {grid_name} is the file path {value!r}; {why}: call it as {call}")


def warn_caller(message: str, category: type[Warning]) -> None:
    """``warnings.warn`` attributed to the first caller outside this package folder (the
    user's line, whichever reader function it went through)."""
    here = os.path.dirname(os.path.abspath(__file__))
    frame, level = sys._getframe(0), 1
    while frame is not None and os.path.dirname(os.path.abspath(frame.f_code.co_filename)) == here:
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level)


# -- helpers shared by the readers (private) --------------------------------


def zero_one_as_bool(g: np.ndarray) -> np.ndarray:
    """``g`` as bool where it holds integers 0 and 1 only (as the solvers take grids), else
    ``g`` itself, for the writers' own checks to refuse (``save_npy``, ``save_png``, ...)."""
    if g.dtype != np.bool_ and g.dtype.kind in "iu" and g.size and np.isin(g, (0, 1)).all():
        return g.astype(bool)
    return g



def read_bytes(path, what: str = "map file") -> bytes:
    """Read a whole file; missing file -> FileNotFoundError naming the path (as ``what``)."""
    p = Path(path)
    if not p.exists():
        raise not_found(path, f"{what} not found: {os.fspath(path)}")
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
