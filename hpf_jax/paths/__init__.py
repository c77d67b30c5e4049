"""Paths on a solved field: gradient-descent tracing (JAX), smooth streamlines, ``plan``."""

from .plan import DEFAULT_FORMULATION, default_method, plan
from .streamline import Streamline, streamline
from .trace import Path, PathStatus, stuck_mask, trace

__all__ = ["trace", "plan", "Path", "PathStatus", "streamline", "Streamline", "stuck_mask",
           "DEFAULT_FORMULATION", "default_method"]
