"""Checked solver settings: every bad value is rejected here, before anything is traced."""

from __future__ import annotations

import dataclasses
import numbers

import numpy as np

from ..formulations import get_formulation
from .table import get_method

DEFAULT_OMEGA = 1.85  # the paper's choice (section 6)


@dataclasses.dataclass(frozen=True)
class SolverSettings:
    """Settings of one solve. Build it directly or let ``hpf_jax.solve`` build it.

    - ``method``: "gs", "sor", "2-blsor", "4-blsor" or "direct" (``solvers/table.py``).
    - ``omega``: relaxation factor in (0, 2), an array of one per map, or "auto"; None gives
      1.85 (the paper's), and "gs" is always omega = 1.
    - ``tol``: stop when the max-norm change between sweeps is below it (default 1e-16).
    - ``max_iters``: hard limit on sweeps (for "direct": on factorizations, at most
      ``direct.MAX_ROUNDS``). ``patience``: sweeps without a new smallest change
      after which the solve stops at the rounding floor (or reports stagnation).
    - ``formulation``: "paper", "flipped", "log" or "extended" (see ``hpf_jax.formulations``).
    - ``history``: record the change of the first ``history`` sweeps (0: none).
    - ``damp_walls``: omega = 1 at cells next to a wall or the goal; None: True for the
      relative formulations ("flipped", "log", "extended"), False for "paper".
    """

    method: str = "4-blsor"
    omega: object = None
    tol: float = 1e-16
    max_iters: int = 200_000
    patience: int = 200
    formulation: str = "paper"
    history: int = 0
    damp_walls: object = None

    def __post_init__(self):
        method = get_method(self.method).name
        object.__setattr__(self, "method", method)
        form = get_formulation(self.formulation)
        object.__setattr__(self, "formulation", form.name)
        if self.damp_walls is None:
            object.__setattr__(self, "damp_walls", form.relative_change)
        elif not isinstance(self.damp_walls, (bool, np.bool_)):
            raise ValueError(f"damp_walls must be True, False or None, got {self.damp_walls!r}")
        object.__setattr__(self, "damp_walls", bool(self.damp_walls))
        object.__setattr__(self, "omega", _check_omega(self.omega, method))
        tol = _number(self.tol, "tol")
        if not (np.isfinite(tol) and tol > 0):
            raise ValueError(f"tol must be a positive finite number, got {self.tol!r}")
        object.__setattr__(self, "tol", float(tol))
        for name, low in (("max_iters", 1), ("patience", 1), ("history", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
            object.__setattr__(self, name, int(value))
        if self.max_iters > np.iinfo(np.int32).max - 1:
            raise ValueError(f"max_iters must be below 2**31 - 1, got {self.max_iters}")


def _number(x, name):
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {x!r}")
    return float(x)


def _check_omega(omega, method):
    if method == "direct":
        if omega is not None:
            raise ValueError(f"method 'direct' takes no omega (it factorizes, it does not relax), got {omega!r}")
        return float("nan")
    if isinstance(omega, str):
        if omega.lower() != "auto":
            raise ValueError(f"omega must be a number in (0, 2) or 'auto', got {omega!r}")
        return "auto" if method != "gs" else 1.0
    if omega is None:
        return 1.0 if method == "gs" else DEFAULT_OMEGA
    values = np.asarray(omega)
    if values.dtype.kind not in "fiu" or values.ndim > 1:
        raise ValueError(f"omega must be a number in (0, 2), one per map, or 'auto', got {omega!r}")
    values = values.astype(np.float64)
    if not np.all((values > 0) & (values < 2)):
        raise ValueError(f"omega must lie in (0, 2) (SOR diverges otherwise), got {omega!r}")
    if method == "gs" and not np.all(values == 1.0):
        raise ValueError("method 'gs' is SOR with omega = 1; pass method='sor' to use another omega")
    return float(values) if values.ndim == 0 else tuple(float(v) for v in values)
