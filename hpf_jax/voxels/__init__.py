"""Harmonic potential fields on 3D voxel grids (D, H, W), axis 0 the height: for aerial
robots and 3D configuration spaces.

A separate namespace from the 2D one, so that a (D, H, W) array is never mistaken for a batch
of 2D maps (``hpf_jax.solve`` reads a 3-D array as a batch):

- ``solve(grid, goal)``: Laplace's equation on the 7-point stencil, every method in every
  formulation (complete fields far below float64's range in "extended" and "log"): "direct"
  (sparse LU), the red-black sweeps "gs" and "sor", and block SOR of pairs along the last
  axis ("2-blsor"), 2x2 squares in the (H, W) plane ("4-blsor") and 2x2x2 cubes
  ("8-blsor"), each also "-inline" (a sweep of group passes only).
  ``solve(grids, goals, batch=True)``: a batch (B, D, H, W) with goals (B, 3),
  the sweeps under ``jax.vmap``.
- ``trace(sol, start, connectivity=26)``: gradient descent with 6 or 26 neighbours.
- ``worlds``: generated test worlds (``building``, ``forest``, ``maze``).
- ``streamline(sol, start)``: a smooth path along the trilinearly interpolated gradient.
- ``load_binvox`` / ``save_binvox``: the binvox voxel format (``binvox.py``);
  ``load_npy`` / ``save_npy``: (D, H, W) bool or 0/1 ``.npy`` arrays.
- ``hpf_jax.voxels.plotting``: ``plot_slices`` and ``plot_3d`` (matplotlib, imported there).

>>> import jax; jax.config.update("jax_enable_x64", True)
>>> from hpf_jax import voxels
>>> grid = voxels.worlds.forest(8, 24, 24, seed=1)
>>> sol = voxels.solve(grid, (4, 3, 3))
>>> path = voxels.trace(sol, (4, 20, 20))
>>> path.status.name, int(sol.stuck_cells)
('REACHED', 0)
"""

from . import worlds
from ._solve import METHODS, solve
from .binvox import load_binvox, save_binvox
from ._trace import trace
from ._streamline import streamline
from ._npy import load_npy, save_npy

__all__ = ["solve", "trace", "worlds", "load_binvox", "save_binvox", "METHODS", "streamline",
           "load_npy", "save_npy"]
