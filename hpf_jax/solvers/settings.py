"""Checked solver settings: every bad value is rejected here, before anything is traced."""

from __future__ import annotations

import dataclasses
import numbers

import numpy as np

from ..formulations import get_formulation
from .table import get_method

DEFAULT_OMEGA = 1.85  # the paper's choice (section 6)
#: The least omega taken. SOR converges for every omega in (0, 2), and below 1 it only
#: slows; far below 1 a sweep moves the field so little that the stopping tests, which read
#: the change between sweeps, take a frozen field for a converged one (omega 1e-12, a
#: 16 x 16 room, "paper" form: ROUNDING_FLOOR after 72 sweeps, far from the solution). At
#: 0.01 the same room stops within 3e-13 of the direct solve, after 56,000 sweeps
#: (``benchmarks/RESULTS.md``, section 21a).
MIN_OMEGA = 0.01
#: The paper's tolerance on the max-norm change between sweeps.
DEFAULT_TOL = 1e-16
DEFAULT_MAX_ITERS = 200_000
#: The least window of the floor rule (``core.stalled``). Replayed on recorded histories, 32
#: would stop solves that reach their floor within a few hundred sweeps about 10 % after it
#: (64: 20-40 %), but it stopped a made-up slow decay (a decade per 300 sweeps, at 1e-8 by
#: sweep 600) far above its floor (``tests/test_stop_rule.py``).
DEFAULT_PATIENCE = 64
#: Sweeps per stopping test (``core.run``); 1 where a ``history`` of every sweep is asked for.
DEFAULT_CHECK_EVERY = 8
#: The longest ``history``: it is held in memory, 8 bytes a sweep per map (2^24 sweeps: 128 MiB
#: a map); a longer one is refused here rather than failing in XLA's allocator mid-solve.
MAX_HISTORY = 1 << 24
#: The recommended formulation: complete ("log" is too, and slower per sweep); the paper's
#: "paper" form goes flat far from the goal and strands paths there (``docs/paper-notes.md``).
DEFAULT_FORMULATION = "extended"


def default_method() -> str:
    """The fastest complete method for the JAX backend in use: "direct" (sparse LU, on the
    CPU only) when the default backend is the CPU, else point "sor", the fastest sweep in the
    "extended" form (figures in ``benchmarks/RESULTS.md``)."""
    import jax

    return "direct" if jax.default_backend() == "cpu" else "sor"


@dataclasses.dataclass(frozen=True)
class SolverSettings:
    """Settings of one solve, checked when built. ``hpf_jax.solve``, ``hpf_jax.plan`` and the
    command line share these defaults: the recommended complete field,
    ``SolverSettings()`` (``default_method()`` in the "extended" form). The paper's setting is
    the preset ``SolverSettings.paper()`` (4-BLSOR, omega 1.85, "paper" form, tol 1e-16).

    - ``method``: "gs", "sor", "2-blsor", "4-blsor" or "direct" (``solvers/table.py``);
      None: ``default_method()``.
    - ``omega``: relaxation factor in [0.01, 2) (``MIN_OMEGA``), an array of one per map,
      or "auto"; None gives 1.85 (the paper's), and "gs" is always omega = 1.
    - ``tol``: stop when the max-norm change between sweeps is below it (default 1e-16).
    - ``max_iters``: hard limit on sweeps (for "direct": on factorizations, at most
      ``direct.MAX_ROUNDS``). ``patience``: the least number of sweeps without a record (a
      change a quarter below the last record, ``core.RECORD_DROP``) after which the solve
      stops at the rounding floor (or reports stagnation).
    - ``formulation``: "paper", "flipped", "log" or "extended" (see ``hpf_jax.formulations``).
    - ``history``: record the change of the first ``history`` sweeps (0: none; at most
      ``MAX_HISTORY``, 2^24: the record is held in memory, 8 bytes a sweep per map).
    - ``check_every``: run the stopping test every this many sweeps (the sweeps between are
      bare, so a solve ends up to ``check_every - 1`` sweeps after the per-sweep rule would
      have stopped it); None gives 8, or 1 with a ``history`` (every sweep recorded).
    - ``damp_walls``: omega = 1 at cells next to a wall or the goal; None: True for the
      relative formulations ("flipped", "log", "extended"), False for "paper".

    >>> from hpf_jax import SolverSettings
    >>> paper = SolverSettings.paper()
    >>> paper.method, paper.formulation, paper.omega, paper.tol
    ('4-blsor', 'paper', 1.85, 1e-16)
    >>> paper.replace(method="gs").omega     # a new method gets its own default omega
    1.0
    >>> SolverSettings(method="sor", omega="auto").replace(method="4-blsor").omega
    'auto'
    """

    method: str | None = None
    omega: object = None
    tol: float = DEFAULT_TOL
    max_iters: int = DEFAULT_MAX_ITERS
    patience: int = DEFAULT_PATIENCE
    formulation: str = DEFAULT_FORMULATION
    history: int = 0
    damp_walls: object = None
    check_every: int | None = None

    @classmethod
    def paper(cls, method: str = "4-blsor", **overrides) -> "SolverSettings":
        """The paper's setting (section 6, Table I): ``method`` (default 4-BLSOR) at omega 1.85
        in the "paper" form (walls 1, goal 0), tol 1e-16."""
        return cls(**{**dict(method=method, formulation="paper"), **overrides})

    def replace(self, **overrides) -> "SolverSettings":
        """A copy with some fields changed (checked again). Fields that held their default
        for the old method, formulation or history (omega, damp_walls, check_every) take the
        new one's default."""
        if "method" in overrides and "omega" not in overrides:
            if _same(self.omega, _check_omega(None, self.method)):
                overrides["omega"] = None
        if "history" in overrides and "check_every" not in overrides:
            if self.check_every == (1 if self.history else DEFAULT_CHECK_EVERY):
                overrides["check_every"] = None
        if "formulation" in overrides and "damp_walls" not in overrides:
            if self.damp_walls == get_formulation(self.formulation).relative_change:
                overrides["damp_walls"] = None
        return dataclasses.replace(self, **overrides)

    def __post_init__(self):
        method = get_method(default_method() if self.method is None else self.method).name
        object.__setattr__(self, "method", method)
        form = get_formulation(self.formulation)
        object.__setattr__(self, "formulation", form.name)
        object.__setattr__(self, "damp_walls", check_flag(self.damp_walls, "damp_walls", form.relative_change))
        object.__setattr__(self, "omega", _check_omega(self.omega, method))
        history = check_integer(self.history, "history", 0)
        if history > MAX_HISTORY:
            raise ValueError(f"history must be at most {MAX_HISTORY} sweeps (it is held in memory, 8 bytes a "
                             f"sweep per map: {8 * history / 2**30:.1f} GiB a map asked for), got {history}")
        numbers_ = check_loop(self.tol, self.max_iters, self.patience, self.check_every, history)
        for name, value in zip(("tol", "max_iters", "patience", "check_every"), numbers_):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "history", history)


def check_loop(tol, max_iters, patience, check_every=None, history: int = 0):
    """The checked (tol, max_iters, patience, check_every) of a sweep loop, 2D or 3D: a clear
    ``ValueError`` for a bad one. ``check_every=None`` gives ``DEFAULT_CHECK_EVERY``, or 1
    with a ``history`` (every sweep recorded)."""
    tol_ = _number(tol, "tol")
    if not (np.isfinite(tol_) and tol_ > 0):
        raise ValueError(f"tol must be a positive finite number, got {tol!r}")
    if check_every is None:
        check_every = 1 if history else DEFAULT_CHECK_EVERY
    top = int(np.iinfo(np.int32).max)
    check_every = check_integer(check_every, "check_every", 1, 1 << 20)
    # the loop compares k + check_every with the limit in int32
    max_iters = check_integer(max_iters, "max_iters", 1, top - check_every)
    patience = check_integer(patience, "patience", 1, top)
    return float(tol_), max_iters, patience, check_every


def check_integer(value, name, low, high=int(np.iinfo(np.int32).max)):
    """``value`` as an int in [low, high] (a bool is refused), or a ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    if value > high:
        raise ValueError(f"{name} must be at most {high} (sweeps are counted in int32), got {value!r}")
    return int(value)


def _same(a, b):
    """Equal omegas, NaN (the direct method's) equal to NaN."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (a != a and b != b)
    return a == b


def _number(x, name):
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {x!r}")
    return float(x)


def check_flag(value, name: str, default=None) -> bool:
    """``value``, a bool (None: ``default``, where one is given); anything else is refused,
    as a string such as "no" would be taken for True."""
    if value is None and default is not None:
        return bool(default)
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be {'True or False' if default is None else 'True, False or None'}, got {value!r}")
    return bool(value)


def omega_values(omega) -> np.ndarray:
    """A given omega (a number, or one per map) as float64, each checked to lie in
    [``MIN_OMEGA``, 2)."""
    values = np.asarray(omega)
    if values.dtype.kind not in "fiu" or values.ndim > 1:
        raise ValueError(f"omega must be a number in [{MIN_OMEGA}, 2), one per map, or 'auto', got {omega!r}")
    values = values.astype(np.float64)
    if not np.all((values >= MIN_OMEGA) & (values < 2)):
        raise ValueError(f"omega must lie in [{MIN_OMEGA}, 2) (SOR diverges from 2 up, and below {MIN_OMEGA} a "
                         f"sweep moves the field too little for the stopping test to tell), got {omega!r}")
    return values


def _check_omega(omega, method):
    if not get_method(method).iterative:
        if omega is not None:
            raise ValueError(f"method {method!r} takes no omega (it factorizes, it does not relax), got {omega!r}; "
                             f"'direct' is the default on the CPU: pass a sweep method (method='sor') to relax")
        return float("nan")
    if isinstance(omega, str):
        if omega.lower() != "auto":
            raise ValueError(f"omega must be a number in [{MIN_OMEGA}, 2) or 'auto', got {omega!r}")
        return "auto" if method != "gs" else 1.0
    if omega is None:
        return 1.0 if method == "gs" else DEFAULT_OMEGA
    values = omega_values(omega)
    if method == "gs" and not np.all(values == 1.0):
        raise ValueError("method 'gs' is SOR with omega = 1; pass method='sor' to use another omega")
    return float(values) if values.ndim == 0 else tuple(float(v) for v in values)
