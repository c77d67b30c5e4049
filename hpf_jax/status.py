"""Result codes of a solve, one per map, with a message that tells the user what to do."""

import enum


class Status(enum.IntEnum):
    """How an iterative solve ended. Stored as an int32 code per map (``Solution.status``)."""

    CONVERGED = 0
    ROUNDING_FLOOR = 1
    STAGNATED = 2
    MAX_ITERS = 3
    NONFINITE = 4

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    @property
    def ok(self) -> bool:
        """True for the two codes whose potential is a usable, converged field."""
        return self in (Status.CONVERGED, Status.ROUNDING_FLOOR)


_MESSAGES = {
    Status.CONVERGED: "Converged: the change between two sweeps fell below `tol`.",
    Status.ROUNDING_FLOOR: (
        "Converged to rounding level: the change stopped decreasing at rounding level (a few "
        "units in the last place for the paper's absolute change, below 1e-10; below 1e-8 for "
        "the relative changes of the other formulations, where omega near 2 amplifies "
        "rounding) and fell no further for `patience` sweeps or more, so `tol` cannot be reached in this "
        "precision (typical for omega > 1 and tol = 1e-16). `best_change` says how accurate "
        "the field is; raise `tol` above it to stop earlier."
    ),
    Status.STAGNATED: (
        "Stagnated: the change stopped decreasing for half the run while still far above "
        "rounding level, so the iteration is not converging (a sweep solve started at an omega "
        "above 1 has already brought omega nearer 1 up to three times; `omega` is the last). "
        "Try a smaller omega, method 'direct', or a larger `patience` if the convergence is "
        "merely slow and uneven."
    ),
    Status.MAX_ITERS: (
        "`max_iters` was reached before convergence: that many sweeps (for the direct method, "
        "factorizations, at most 32). Increase `max_iters`, or use the direct method (on the "
        "CPU), which needs no sweeps; in 2D, '4-blsor-full' (about half of SOR's sweeps to a "
        "complete field) or omega='auto' may also converge sooner."
    ),
    Status.NONFINITE: (
        "A non-finite value (NaN or inf) appeared in the potential, so the solve was stopped. "
        "This is a bug for valid inputs: please report the map, goal, method and omega."
    ),
}
