"""The result of a solve: the field plus everything needed to judge it."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np

from .formulations import Formulation, get_formulation
from .status import Status


@dataclasses.dataclass(frozen=True)
class Solution:
    """A solved harmonic potential field, for one map or (leading axis B) a batch.

    Arrays (pytree children; under a batch every one gains a leading B axis):

    - ``potential``: (H, W) float64 field in the formulation's variable (``formulation``): phi
      for "paper", psi = 1 - phi for "flipped", log(psi) for "log" and "extended" (-inf at
      walls and unreached cells).
    - ``occupied``: (H, W) bool, the map's occupied cells (its own shape and coordinates).
    - ``reachable``: (H, W) bool, cells 4-connected to the goal.
    - ``goal``: (2,) int32 (row, col).
    - ``iterations``: sweeps done (factorizations for the direct method). ``change``: the last
      sweep's max-norm change (the direct method: its last correction max |log phi|, 0 for
      its single solve of the linear forms).
    - ``best_change`` / ``best_iteration``: the smallest change and the sweep that first
      reached it (Table I reports the latter as well); since the last back-off of omega,
      where a stalled solve brought it nearer 1.
    - ``status``: an ``hpf_jax.Status`` code (``hpf.Status(sol.status)`` on a single map;
      ``sol.statuses`` lists every map's). ``omega``: the relaxation factor of the last sweeps
      (below the one given where a stalled solve brought it nearer 1; NaN for the direct
      method).
    - ``stuck_cells``: reachable free cells (goal excluded) with no strictly better
      4-neighbour; 0 means gradient descent reaches the goal from every reachable start.
    - ``history``: the change of each of the first ``len(history)`` sweeps (NaN after the end).
    - ``omega_iterations``: power-iteration steps spent estimating omega (0 unless "auto").
    - ``held_iterations``: of the ``iterations``, the sweeps run with the exponents held: the
      "extended" formulation's cheap stretches once every reachable cell has a value (the
      same values as its own update, with the flipped form's arithmetic); 0 in the other
      formulations and for the direct method. A test at every sweep (``check_every=1``)
      never holds them.

    Static: ``method``, ``formulation`` (name), ``tol``, ``max_iters``, ``patience``.
    """

    potential: Any
    occupied: Any
    reachable: Any
    goal: Any
    iterations: Any
    change: Any
    best_change: Any
    best_iteration: Any
    status: Any
    stuck_cells: Any
    omega: Any
    history: Any
    omega_iterations: Any
    held_iterations: Any
    method: str = dataclasses.field(metadata=dict(static=True), default="4-blsor")
    formulation: str = dataclasses.field(metadata=dict(static=True), default="paper")
    tol: float = dataclasses.field(metadata=dict(static=True), default=1e-16)
    max_iters: int = dataclasses.field(metadata=dict(static=True), default=0)
    patience: int = dataclasses.field(metadata=dict(static=True), default=0)

    @property
    def form(self) -> Formulation:
        return get_formulation(self.formulation)

    @property
    def batched(self) -> bool:
        """A batch of maps (goals (B, 2)), as opposed to one map or one voxel grid."""
        return np.ndim(self.goal) == 2

    def __len__(self) -> int:
        if not self.batched:
            raise TypeError("a single-map Solution has no length; index a batched one")
        return int(np.shape(self.potential)[0])

    def __getitem__(self, i) -> "Solution":
        """The i-th map of a batch, as a single-map Solution; a slice or a 1-D sequence of
        ints gives a smaller batch. Out of range is an IndexError (JAX would clamp it)."""
        if not self.batched:
            raise TypeError("a single-map Solution cannot be indexed")
        n = len(self)
        if not isinstance(i, slice):
            idx = np.asarray(i)
            if idx.dtype.kind not in "iu" or idx.ndim > 1:
                raise TypeError(f"a batched Solution is indexed by an int, a slice or a 1-D sequence of ints, "
                                f"got {i!r}")
            if np.any((idx < -n) | (idx >= n)):
                raise IndexError(f"map index {i!r} out of range for a batch of {n} maps")
            i = idx % n if idx.ndim else int(idx) % n
        return jax.tree_util.tree_map(lambda x: x[i], self)

    @property
    def ok(self):
        """True (per map) where the status is CONVERGED or ROUNDING_FLOOR."""
        s = np.asarray(self.status)
        return (s == Status.CONVERGED) | (s == Status.ROUNDING_FLOOR)

    @property
    def statuses(self) -> list:
        """The ``Status`` of every map, as a list (one entry for a single map)."""
        return [Status(int(c)) for c in np.atleast_1d(np.asarray(self.status))]

    def to_paper(self):
        """The field in the paper's convention (walls 1, goal 0)."""
        return self.form.to_paper(self.potential)

    def log_distance(self):
        """log(1 - phi) of the paper's phi: 0 at the goal, -inf at walls and where the field
        is flat. The readable picture of any formulation's field."""
        return self.form.to_log_flipped(self.potential)

    def __repr__(self) -> str:
        shape = tuple(np.shape(self.potential))
        if self.batched:
            names = [Status(int(c)).name for c in np.asarray(self.status)]
            summary = ", ".join(f"{n} x{names.count(n)}" for n in dict.fromkeys(names))
            return (f"Solution(batch={shape[0]}, shape={shape[1:]}, method={self.method!r}, "
                    f"formulation={self.formulation!r}, status=[{summary}])")
        return (
            f"Solution(shape={shape}, method={self.method!r}, formulation={self.formulation!r}, "
            f"omega={float(self.omega):.4g}, iterations={int(self.iterations)}, "
            f"change={float(self.change):.3g}, status={Status(int(self.status)).name}, "
            f"stuck_cells={int(self.stuck_cells)})"
        )


jax.tree_util.register_dataclass(
    Solution,
    data_fields=[f.name for f in dataclasses.fields(Solution) if not f.metadata.get("static")],
    meta_fields=[f.name for f in dataclasses.fields(Solution) if f.metadata.get("static")],
)


class SolveError(RuntimeError):
    """Raised by ``solve(..., throw=True)`` when a map did not converge; ``.solution`` keeps
    the whole result so nothing computed is lost."""

    def __init__(self, message: str, solution: Solution):
        super().__init__(message)
        self.solution = solution
