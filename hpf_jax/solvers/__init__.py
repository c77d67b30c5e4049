"""Solvers of the harmonic potential. ``table.py`` lists the methods. The iterative ones: one
sweep per method (``methods.py``) on the sub-lattices of ``lattice.py``, driven by the
``lax.while_loop`` of ``core.py``; the direct one: sparse LU factorizations (``direct.py``)."""

from .table import ITERATIVE_METHODS, METHODS, SWEEP_METHODS, Method, get_method
from .settings import DEFAULT_OMEGA, SolverSettings

__all__ = ["METHODS", "ITERATIVE_METHODS", "SWEEP_METHODS", "Method", "get_method", "DEFAULT_OMEGA", "SolverSettings"]
