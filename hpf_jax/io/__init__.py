"""Reading and writing maps.

One entry point, :func:`load_map`, picks the reader from the file's suffix (then, for a
suffix no reader owns, from its first bytes) in one table, :data:`READERS` of
:class:`MapReader` values (``hpf_jax/io/formats.py``; a new format is one module and one
entry):

=========================  =================================================================
``.npy``                   :func:`read_npy`: boolean / 0-1 NumPy array
``.map``                   :func:`read_movingai_map`: Moving AI grid
``.yaml`` ``.yml``         :func:`read_ros_yaml`: ROS map_server YAML (PyYAML) and its image
every suffix Pillow opens  :func:`read_image`: PNG, PGM/PPM/PBM, BMP, JPEG, TIFF, GIF, WebP, ...
=========================  =================================================================

Every reader returns an :class:`OccupancyMap` (True = occupied, row 0 = the top row) and
reports bad input with :class:`MapFormatError` (a ValueError) naming the file and what is
wrong (truncated, corrupt, not an image, unsupported image mode, a bad YAML key, ...); a
missing file is a FileNotFoundError naming the path. Images are decoded by Pillow:
:func:`image_channels` gives their channels in [0, 1] (``hpf_jax/io/images.py`` lists how
each Pillow mode is read); an image map is occupied where its grey level is below
``threshold``, a ROS map follows map_server's ``negate``, thresholds and ``mode``. A ROS
map's image loaded alone is read by map_server's rule at its default thresholds when
``unknown`` is given; without it, by the threshold, with an :class:`UnknownCellsWarning`
when many of its pixels hold map_saver's unknown grey.

ROS: :func:`from_ros_grid` builds an OccupancyMap from a ``nav_msgs/OccupancyGrid``'s
``data``, ``width``, ``height``, ``resolution`` and ``origin`` (row 0 of the message is the
bottom; the map's row 0 is the top). World coordinates: ``OccupancyMap.cell_to_world``,
``world_to_cell`` and ``cells_to_world``, and :func:`path_to_world`, which gives a traced
path's cells as world ``(x, y)`` metres for a ``nav_msgs/Path``.

Writers: :func:`save_png`, :func:`save_pgm`, :func:`save_npy`, :func:`save_potential`, each
``(grid, path)``: the grid first (``hpf_jax.voxels``' writers take the path first; the
wrong order is a TypeError that says so).
The project's own maps: :func:`project_map`, :func:`project_pairs`,
:func:`project_map_names` (installed as the package ``hpf_jax.maps``, read through
``importlib.resources``). Moving AI scenario lists: :func:`load_scenarios`.
"""

from __future__ import annotations

from .errors import MapFormatError, UnknownCellsWarning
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
    "path_to_world", "UnknownCellsWarning",
]
