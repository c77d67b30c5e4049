"""The project's own maps, in ``maps/`` at the root of the repository."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["maps_dir", "project_map", "project_map_names", "project_pairs", "DEFAULT_MAP"]

DEFAULT_MAP = "room1"


def maps_dir() -> Path:
    """``<repository>/maps`` (the package is meant to be installed editable)."""
    return Path(__file__).resolve().parents[2] / "maps"


def _require_dir() -> Path:
    d = maps_dir()
    if not d.is_dir():
        raise FileNotFoundError(
            2, f"the project's maps folder {d} is missing: hpf_jax.io.project_map reads maps from "
            "the repository, so install the package editable (pip install -e .) from a checkout",
            str(d))
    return d


def project_map_names() -> list[str]:
    """Names of the maps in ``maps/`` (PNG files, without the suffix)."""
    return sorted(p.stem for p in _require_dir().glob("*.png"))


def project_map(name: str = DEFAULT_MAP):
    """Load ``maps/<name>.png`` as an :class:`~hpf_jax.io.OccupancyMap`."""
    from .images import read_png

    d = _require_dir()
    p = d / f"{name}.png"
    if not p.is_file():
        raise ValueError(
            f"no project map named {name!r} in {d}; available: {', '.join(project_map_names())}")
    return read_png(p)


def project_pairs(name: str = DEFAULT_MAP) -> list[dict]:
    """Start/goal pairs of a project map from ``maps/pairs.json``.

    Returns a list of ``{"name": str, "start": (row, col), "goal": (row, col)}``.
    """
    d = _require_dir()
    p = d / "pairs.json"
    if not p.is_file():
        raise FileNotFoundError(2, f"{p} is missing (run maps/generate.py)", str(p))
    data = json.loads(p.read_text())
    if name not in data:
        raise ValueError(f"no start/goal pairs for map {name!r} in {p}; "
                         f"available: {', '.join(sorted(data))}")
    return [{"name": e["name"], "start": tuple(int(v) for v in e["start"]),
             "goal": tuple(int(v) for v in e["goal"])} for e in data[name]]
