"""Paths on a solved field: gradient-descent tracing (JAX), smooth streamlines, ``plan``."""

from ._plan import DEFAULT_FORMULATION, default_method, plan
from ._streamline import Streamline, streamline
from ._trace import Path, PathStatus, stuck_mask, trace, validate_starts

__all__ = ["trace", "plan", "Path", "PathStatus", "streamline", "Streamline", "stuck_mask",
           "DEFAULT_FORMULATION", "default_method", "validate_starts"]
