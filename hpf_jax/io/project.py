"""The project's own maps: ``maps/`` in the repository, installed as the package ``hpf_jax.maps``.

The files are found with :mod:`importlib.resources`, so a normal ``pip install .`` works as
well as an editable install. When ``hpf_jax.maps`` cannot be imported (the package used
straight from a checkout on ``sys.path``, or an editable install made before the maps were
packaged), the checkout's ``maps/`` folder beside ``hpf_jax/`` is used instead.
"""

from __future__ import annotations

import json
from contextlib import contextmanager
from importlib import resources
from pathlib import Path

from .errors import not_found

__all__ = ["maps_dir", "project_map", "project_map_names", "project_pairs", "DEFAULT_MAP"]

DEFAULT_MAP = "room1"
MAPS_PACKAGE = "hpf_jax.maps"
_CHECKOUT_MAPS = Path(__file__).resolve().parents[2] / "maps"


def _root():
    """The maps folder as an ``importlib.resources`` Traversable (a Path on a file system)."""
    try:
        return resources.files(MAPS_PACKAGE)
    except ModuleNotFoundError:
        if _CHECKOUT_MAPS.is_dir():
            return _CHECKOUT_MAPS
        raise not_found(
            _CHECKOUT_MAPS, f"the project's maps are missing: neither the package "
            f"{MAPS_PACKAGE} nor the folder {_CHECKOUT_MAPS} exists (reinstall hpf_jax)") from None


def maps_dir() -> Path:
    """The folder holding the project's maps (``hpf_jax/maps`` when installed, else ``maps/``)."""
    root = _root()
    if not isinstance(root, Path):  # e.g. a zipped install: read the files through _root()
        raise not_found(str(root), f"the project's maps ({root}) are not a folder on disk")
    return root


@contextmanager
def _file(name: str):
    entry = _root() / name
    if not entry.is_file():
        yield None
        return
    with resources.as_file(entry) as p:
        yield Path(p)


def project_map_names() -> list[str]:
    """Names of the project maps (the PNG files of ``maps/``, without the suffix)."""
    return sorted(e.name[:-4] for e in _root().iterdir()
                  if e.name.endswith(".png") and e.is_file())


def project_map(name: str = DEFAULT_MAP):
    """Load the project map ``name`` (``maps/<name>.png``) as an :class:`~hpf_jax.io.OccupancyMap`."""
    from .images import read_image

    with _file(f"{name}.png") as p:
        if p is None:
            raise ValueError(f"no project map named {name!r} in {_root()}; "
                             f"available: {', '.join(project_map_names())}")
        return read_image(p)


def project_pairs(name: str = DEFAULT_MAP) -> list[dict]:
    """Start/goal pairs of a project map from ``maps/pairs.json``.

    Returns a list of ``{"name": str, "start": (row, col), "goal": (row, col)}``.
    """
    entry = _root() / "pairs.json"
    if not entry.is_file():
        raise not_found(str(entry), f"{entry} is missing (run maps/generate.py)")
    data = json.loads(entry.read_text(encoding="utf-8"))
    if name not in data:
        raise ValueError(f"no start/goal pairs for map {name!r} in {entry}; "
                         f"available: {', '.join(sorted(data))}")
    return [{"name": e["name"], "start": tuple(int(v) for v in e["start"]),
             "goal": tuple(int(v) for v in e["goal"])} for e in data[name]]
