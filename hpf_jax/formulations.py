"""Formulations: which variable the solver iterates on, and how an update and a change are
computed for it. The sweeps (``solvers/methods.py``) are written once against this interface.

* ``"paper"``: phi with walls 1, goal 0, free cells starting at 1 (the paper's section 6);
  the trace descends. Far from the goal phi = 1 - eps with eps below float64's resolution,
  so the field goes flat there (NOTES.md): kept to reproduce Table I.
* ``"flipped"``: psi = 1 - phi, walls 0, goal 1, free cells starting at 0; the trace ascends.
  Exactly the same iteration in exact arithmetic, but psi keeps relative precision down to
  about 1e-308 instead of losing it below 1e-16.
* ``"log"``: u = log(psi), walls and unreached cells -inf, goal 0. Never underflows. Every
  update of the linear methods is a positive combination of neighbour values, so in log
  space it becomes a weighted log-sum-exp (Wray, Ruiz, Zilberstein, IROS 2016, do this for
  Gauss-Seidel; here the same holds for the block formulas). Over-relaxation is done in the
  linear domain after a shift by the block's maximum, see ``LogFormulation.update``.

Change between sweeps, per cell (the solver stops when its maximum is below ``tol``):
* paper: |new - old| (the paper's absolute max-norm).
* flipped: |new - old| / max(|new|, |old|), 0 where both are 0: every cell converged
  relative to itself, meaningful down to psi ~ 1e-300.
* log: |new - old| / max(1, |new|). |du| is the relative change of psi, so for |u| <= 1 this
  is the flipped rule; for |u| > 1 one ulp of u is already |u| * 1.1e-16, so the change is
  measured relative to u itself.
In the two relative forms a cell that leaves (or returns to) its starting value 0 / -inf has
no relative change; it is counted apart as an "arrival" (``arrived``): while the front of
nonzero values still moves through the map the solve neither converges nor stalls.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class Formulation:
    """A linear formulation: fixed values, starting value, and the direction of the trace."""

    name: str
    wall: float
    goal: float
    init: float
    descend: bool  # True: the path goes to lower values (paper); False: to higher values.
    relative_change: bool

    def update(self, olds, rhs_terms, block, omegas):
        """One (block) SOR update of a group of cells, eq. (4), (13), (17).

        Args:
          olds: the cells' current values, one array per cell of the group.
          rhs_terms: per cell, the list of its neighbours outside the group.
          block: ``blocks.point``, ``blocks.two_point_block`` or ``blocks.four_point_block``.
          omegas: per cell, its relaxation factor (scalar or array).
        """
        targets = block(*[_sum(terms) for terms in rhs_terms])
        return tuple(o + w * (t - o) for o, t, w in zip(olds, targets, omegas))

    def change(self, old, new):
        d = jnp.abs(new - old)
        if not self.relative_change:
            return d
        scale = jnp.maximum(jnp.abs(new), jnp.abs(old))
        return jnp.where(self.arrived(old, new) | (d == 0), 0.0, d / jnp.where(scale == 0, 1.0, scale))

    def arrived(self, old, new):
        """Cells entering or leaving the starting value (None: not tracked, paper form)."""
        if not self.relative_change:
            return None
        return (old == self.init) != (new == self.init)

    def to_paper(self, potential):
        """The same field in the paper's convention (walls 1, goal 0), as precisely as float64 can."""
        return potential if self.descend else 1.0 - potential

    def to_log_flipped(self, potential):
        """log(1 - phi): the log formulation's variable, -inf where the field is flat."""
        if self.descend:
            return jnp.log1p(-jnp.minimum(potential, 1.0))  # rounding can leave phi a ulp above 1
        return jnp.log(potential)

    def better(self, a, b):
        """True where value a is strictly better (closer to the goal) than value b."""
        return a < b if self.descend else a > b


@dataclasses.dataclass(frozen=True)
class LogFormulation(Formulation):
    """u = log(psi). See the module docstring."""

    def update(self, olds, rhs_terms, block, omegas):
        # 1. Shift by m, the largest value the group touches (neighbours and own old values),
        #    so that every exp below is <= 1 and none overflows; m = -inf (nothing reached
        #    yet) is replaced by 0, which keeps exp(-inf - 0) = 0 and avoids -inf - -inf.
        # 2. The block formula runs on the shifted linear values: it has positive weights.
        # 3. Over-relaxation in the linear domain, psi_new = omega t - (omega - 1) psi_old,
        #    where it keeps at least half of the Gauss-Seidel value t; where it would not
        #    (the old value far above its target, far from the solution) the update falls
        #    back to Gauss-Seidel. So log() never sees a value <= 0 except an exact 0,
        #    which is -inf: no NaN, no overflow, and plain SOR near the solution.
        values = [x for terms in rhs_terms for x in terms] + list(olds)
        m = values[0]
        for x in values[1:]:
            m = jnp.maximum(m, x)
        m = jnp.where(jnp.isfinite(m), m, 0.0)
        targets = block(*[_sum([jnp.exp(x - m) for x in terms]) for terms in rhs_terms])
        out = []
        for o, t, omega in zip(olds, targets, omegas):
            relaxed = omega * t - (omega - 1.0) * jnp.exp(o - m)
            keep = relaxed >= 0.5 * t
            out.append(m + jnp.log(jnp.where(keep, relaxed, t)))
        return tuple(out)

    def change(self, old, new):
        finite = jnp.isfinite(old) & jnp.isfinite(new)
        d = jnp.where(finite, jnp.abs(new - old), 0.0) / jnp.maximum(1.0, jnp.abs(jnp.where(finite, new, 0.0)))
        return jnp.where(jnp.isnan(new) | jnp.isnan(old), jnp.nan, d)

    def to_paper(self, potential):
        return -jnp.expm1(potential)

    def to_log_flipped(self, potential):
        return potential


def _sum(terms):
    total = terms[0]
    for x in terms[1:]:
        total = total + x
    return total


PAPER = Formulation("paper", wall=1.0, goal=0.0, init=1.0, descend=True, relative_change=False)
FLIPPED = Formulation("flipped", wall=0.0, goal=1.0, init=0.0, descend=False, relative_change=True)
LOG = LogFormulation("log", wall=-math.inf, goal=0.0, init=-math.inf, descend=False, relative_change=True)

FORMULATIONS = {f.name: f for f in (PAPER, FLIPPED, LOG)}


def get_formulation(name) -> Formulation:
    if isinstance(name, Formulation):
        return name
    key = str(name).lower()
    if key not in FORMULATIONS:
        raise ValueError(
            f"unknown formulation {name!r}: choose one of {', '.join(repr(k) for k in FORMULATIONS)}"
        )
    return FORMULATIONS[key]
