"""Iterative solvers of the harmonic potential: one sweep per method (``methods.py``) on the
sub-lattices of ``lattice.py``, driven by the ``lax.while_loop`` of ``core.py``."""

from .methods import METHODS
from .settings import DEFAULT_OMEGA, SolverSettings

__all__ = ["METHODS", "DEFAULT_OMEGA", "SolverSettings"]
