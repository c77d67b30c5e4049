"""hpf_jax: robot path planning with harmonic potential fields, in JAX.

Implements Saudi, Sulaiman and Tanalol, "Path planning in structured environment using
harmonic potential fields via block iterative method": point Gauss-Seidel, SOR and the two-
and four-point block SOR methods, as jitted sweeps that solve one map or a batch under vmap;
beyond the paper, complete fields by rescaled sparse LU, and 3D voxel grids (``voxels``).
"""

from . import io, mapgen, voxels
from .formulations import FORMULATIONS, get_formulation
from .io import load_map
from .paths import Path, PathStatus, Streamline, plan, streamline, trace
from .solution import Solution, SolveError
from ._solve import solve, solve_problem
from .solvers import DEFAULT_OMEGA, ITERATIVE_METHODS, METHODS, SolverSettings
from .status import Status

__all__ = [
    "solve",
    "solve_problem",
    "trace",
    "plan",
    "streamline",
    "Path",
    "PathStatus",
    "Streamline",
    "load_map",
    "io",
    "mapgen",
    "voxels",
    "Solution",
    "SolveError",
    "Status",
    "SolverSettings",
    "METHODS",
    "ITERATIVE_METHODS",
    "DEFAULT_OMEGA",
    "FORMULATIONS",
    "get_formulation",
]
__version__ = "0.1.0"
