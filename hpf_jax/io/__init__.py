"""Reading and writing maps.

One entry point, :func:`load_map`, picks the reader from the file's suffix (then, for a
suffix no reader owns, from its first bytes) in one table, :data:`READERS`:

=========================  =================================================================
``.npy``                   :func:`read_npy`: boolean / 0-1 NumPy array
``.map``                   :func:`read_movingai_map`: Moving AI grid
``.yaml`` ``.yml``         :func:`read_ros_yaml`: ROS map_server YAML and its image
every suffix Pillow opens  :func:`read_image`: PNG, PGM/PPM/PBM, BMP, JPEG, TIFF, GIF, WebP, ...
=========================  =================================================================

Every reader returns an :class:`OccupancyMap` (True = occupied) and reports bad input with
:class:`MapFormatError` (a ValueError) naming the file and what is wrong; a missing file is
a FileNotFoundError naming the path. Images are decoded by Pillow (see
:mod:`hpf_jax.io.images` for how each image mode becomes grey levels).

Writers: :func:`save_png`, :func:`save_pgm`, :func:`save_npy`, :func:`save_potential`.
The project's own maps: :func:`project_map`, :func:`project_pairs`,
:func:`project_map_names` (the package ``hpf_jax.maps``). Moving AI scenario lists:
:func:`load_scenarios`.
"""

from __future__ import annotations

from .errors import MapFormatError
from .formats import READERS, MapReader, load_map, reader_for
from .images import image_channels, read_image, read_pgm, read_png, save_pgm, save_png
from .map_value import OccupancyMap, path_to_world
from .movingai import Scenario, load_scenarios, read_movingai_map
from .numpy_io import read_npy, save_npy, save_potential
from .project import project_map, project_map_names, project_pairs
from .ros import from_ros_grid, read_ros_yaml

__all__ = [
    "OccupancyMap", "MapFormatError", "load_map", "load_scenarios", "Scenario", "save_png",
    "save_potential", "project_map", "project_pairs", "read_png", "read_pgm", "read_ros_yaml",
    "read_movingai_map", "read_npy", "save_npy", "save_pgm", "project_map_names",
    "read_image", "image_channels", "READERS", "MapReader", "reader_for", "from_ros_grid",
    "path_to_world",
]
