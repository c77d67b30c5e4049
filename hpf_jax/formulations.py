"""Formulations: which variable the solver iterates on, and how an update and a change are
computed for it. The sweeps (``solvers/methods.py``) are written once against this interface.

* ``"paper"``: phi with walls 1, goal 0, free cells starting at 1 (the paper's section 6);
  the trace descends. Far from the goal phi = 1 - eps with eps below float64's resolution,
  so the field goes flat there (``docs/paper-notes.md``): kept to reproduce Table I.
* ``"flipped"``: psi = 1 - phi, walls 0, goal 1, free cells starting at 0; the trace ascends.
  Exactly the same iteration in exact arithmetic, but psi keeps relative precision down to
  about 1e-308 instead of losing it below 1e-16.
* ``"log"``: u = log(psi), walls and unreached cells -inf, goal 0. Never underflows. Every
  update of the linear methods is a positive combination of neighbour values, so in log
  space it becomes a weighted log-sum-exp (Wray, Ruiz, Zilberstein, IROS 2016, do this for
  Gauss-Seidel; here the same holds for the block formulas). Over-relaxation is done in the
  linear domain after a shift by the block's maximum, see ``LogFormulation.update``.
* ``"extended"``: the flipped iteration with a mantissa and an exponent per cell,
  psi = m * 2 ** E (``ExtendedFormulation``). Never underflows either, and gives the flipped
  form's sweeps bit for bit wherever that one is representable; a sweep needs no exp or log,
  only exact power-of-two scalings. The solver's loop (2D and 3D) holds the exponents for
  stretches of sweeps and runs the flipped formula on exactly rescaled values between
  renormalisations (``solvers/core.py``, "held exponents"): the same values at a fraction
  of the cost. ``Solution.potential`` is log(psi), as in "log".

Change between sweeps, per cell (the solver stops when its maximum is below ``tol``):
* paper: |new - old| (the paper's absolute max-norm).
* flipped and extended: |new - old| / max(|new|, |old|): every cell converged relative to
  itself, meaningful down to psi ~ 1e-300 (flipped) or without limit (extended).
* log: |new - old| / max(1, |new|, |old|). |du| is the relative change of psi, so for |u| <= 1
  this is the flipped rule; for |u| > 1 one ulp of u is already |u| * 1.1e-16, so the change
  is measured relative to u itself.
In the three relative forms a cell that leaves (or returns to) its starting value 0 / -inf
has a change of exactly 1 and is also counted as an "arrival" (``arrived``): while the front
of nonzero values still moves through the map the solve neither converges nor stalls.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp


def _relative(d, a, b):
    """d / max(|a|, |b|), 0 where both are 0 (then d is 0 too), and exactly 1 at an arrival (one
    of them 0). Measured: a select in this reduction (to leave arrivals out) made the whole
    4-BLSOR sweep 2.2x slower on the CPU (0.38 s against 0.18 s for 400 sweeps of a 256^2 room),
    so arrivals stay in as 1 and are tracked apart by ``arrived``."""
    return d / jnp.maximum(jnp.maximum(jnp.abs(a), jnp.abs(b)), 2.0 ** -1022)


def better(a, b, descend: bool):
    """True where value a is strictly closer to the goal than value b: lower in a field that
    descends to its goal, higher in one that ascends to it."""
    return a < b if descend else a > b


@dataclasses.dataclass(frozen=True)
class Formulation:
    """A linear formulation: fixed values, starting value, and the direction of the trace."""

    name: str
    wall: float
    goal: float
    init: float
    descend: bool  # True: the path goes to lower values (paper); False: to higher values.
    relative_change: bool
    #: False: the field can round to exactly flat far from the goal (``_LogPotential``: True).
    never_underflows = False
    #: Whether the solver's loop has a tested sweep measure its own change (one copy of the
    #: sweep in the compiled loop; ``solvers/core.py``, ``stretch``). That keeps each
    #: rewritten sub-lattice's old values live until its change is taken, so XLA copies the
    #: field into the loop's carry every sweep, where a cheap update writes in place:
    #: worth it only where the update is dear to compile and copies its results anyway
    #: (the extended form's).
    measured_in_sweep = False

    def update(self, olds, rhs_terms, block, omegas, alone=None):
        """One (block) SOR update of a group of cells, eq. (4), (13), (17).

        Args:
          olds: the cells' current values, one array per cell of the group.
          rhs_terms: per cell, the list of its neighbours outside the group. The full-block
            methods append one more list per cell, holding the cell's own value, so that a
            group's fixed cells reach the block as values (``blocks.four_point_block_fixed``);
            ``block`` gets every list's sum and returns one value per cell of ``olds``. List
            i belongs to cell i mod len(olds).
          block: ``blocks.point``, ``blocks.two_point_block`` or ``blocks.four_point_block``
            (or a full-block formula with its group's pattern bound).
          omegas: per cell, its relaxation factor (scalar or array).
          alone: None, or a bool array: the groups whose cells' results each depend on that
            cell's own lists and old value only (two free cells on a diagonal, walls in the
            other two). The forms that scale a group's values to one scale (``LogFormulation``,
            ``ExtendedFormulation``) then scale each such cell to its own: the two cells may lie
            on the two sides of a wall, with values too far apart for one float64 scale.
            The linear forms have no scale and ignore it.
        """
        targets = block(*[_sum(terms) for terms in rhs_terms])
        return tuple(o + w * (t - o) for o, t, w in zip(olds, targets, omegas))

    def unused(self, x, used):
        """``x`` where ``used`` holds; elsewhere a value that no update reads and that takes no
        part in a group's scale: an exact 0 in the forms that scale (-inf in "log"). Where the
        form does not scale, ``x`` itself (the block formulas never read those values)."""
        return x

    def encode(self, values):
        """The loop's state for a field of values (walls, goal and free cells set)."""
        return values

    def decode(self, state):
        """The field (in the formulation's variable, ``Solution.potential``) of a state."""
        return state

    def change(self, old, new):
        d = jnp.abs(new - old)
        if not self.relative_change:
            return d
        return _relative(d, old, new)

    def arrived(self, old, new):
        """Cells entering or leaving the starting value (None: not tracked, paper form)."""
        if not self.relative_change:
            return None
        return (old == self.init) != (new == self.init)

    def to_paper(self, potential):
        """The same field in the paper's convention (walls 1, goal 0), as precisely as float64 can."""
        return potential if self.descend else 1.0 - potential

    def to_psi(self, potential):
        """psi = 1 - phi (walls 0, goal 1), the flipped form's variable, in float64: exact for
        "flipped", rounded below 1e-16 for "paper", 0 below 1e-308 for the log forms."""
        return 1.0 - potential if self.descend else potential

    def to_log_flipped(self, potential):
        """log(1 - phi): the log formulation's variable, -inf where the field is flat."""
        if self.descend:
            return jnp.log1p(-jnp.minimum(potential, 1.0))  # rounding can leave phi a ulp above 1
        return jnp.log(potential)

    def better(self, a, b):
        """True where value a is strictly better (closer to the goal) than value b."""
        return better(a, b, self.descend)


class _LogPotential:
    """For the complete formulations, whose ``Solution.potential`` is u = log(psi) (-inf at
    walls and unreached cells): a field that never underflows, so a flat cell is one the
    solve has not reached, never a rounding loss."""

    never_underflows = True

    def to_paper(self, potential):
        return -jnp.expm1(potential)

    def to_psi(self, potential):
        return jnp.exp(potential)

    def to_log_flipped(self, potential):
        return potential


@dataclasses.dataclass(frozen=True)
class LogFormulation(_LogPotential, Formulation):
    """u = log(psi). See the module docstring."""

    def update(self, olds, rhs_terms, block, omegas, alone=None):
        # 1. Shift by m, the largest value the group touches (neighbours and own old values),
        #    so that every exp below is <= 1 and none overflows; m = -inf (nothing reached
        #    yet) is replaced by 0, which keeps exp(-inf - 0) = 0 and avoids -inf - -inf.
        #    Where ``alone`` holds, each cell by the largest of its own values (``Formulation.update``).
        # 2. The block formula runs on the shifted linear values: it has positive weights.
        # 3. Over-relaxation in the linear domain, psi_new = omega t - (omega - 1) psi_old,
        #    where it keeps at least half of the Gauss-Seidel value t; where it would not
        #    (the old value far above its target, far from the solution) the update falls
        #    back to Gauss-Seidel. So log() never sees a value <= 0 except an exact 0,
        #    which is -inf: no NaN, no overflow, and plain SOR near the solution.
        shifts = [jnp.where(jnp.isfinite(m), m, 0.0) for m in _scales(olds, rhs_terms, alone, lambda x: x)]
        n = len(olds)
        targets = block(*[_sum([jnp.exp(x - shifts[i % n]) for x in terms]) for i, terms in enumerate(rhs_terms)])
        out = []
        for o, t, omega, m in zip(olds, targets, omegas, shifts):
            relaxed = omega * t - (omega - 1.0) * jnp.exp(o - m)
            keep = relaxed >= 0.5 * t
            out.append(m + jnp.log(jnp.where(keep, relaxed, t)))
        return tuple(out)

    def unused(self, x, used):
        return jnp.where(used, x, -jnp.inf)

    def change(self, old, new):
        # -inf is clamped to -1e300: both -inf gives 0 (no NaN from -inf - -inf), an arrival
        # gives 1, as in the flipped form (see ``_relative``); NaN passes through the maximum.
        o = jnp.maximum(old, -1e300)
        n = jnp.maximum(new, -1e300)
        return jnp.abs(n - o) / jnp.maximum(jnp.maximum(jnp.abs(n), jnp.abs(o)), 1.0)



#: The exponent of an exact 0 (walls, cells not reached yet) in the "extended" form: far below
#: any real exponent, so it never wins a block's maximum and scales to exactly 0.
ZERO_EXPONENT = -(2.0 ** 52)
_EXP_MASK = 0x7FF << 52
_ONE_EXP = 1023 << 52


# Integer <-> float without a conversion instruction: for an integer j in [0, 2**52), the
# float64 2**52 + j holds j in its low mantissa bits, exactly.
_MAGIC = 2.0 ** 52
_MAGIC_BITS = 0x4330000000000000  # the bits of 2**52


def _pow2(k):
    """2 ** k, exactly, for integer-valued float64 k <= 1023; 0 for k < -1022 (where a term is
    far below the rounding of the sum it enters, see ``ExtendedFormulation.update``). The
    bits of 2**52 + (k + 1023) end in k + 1023; shifted left by 52 they are the bits of 2**k
    (the high bits fall off). No conversion and no transcendental function."""
    j = jnp.maximum(k, -1023.0) + (_MAGIC + 1023.0)
    return jax.lax.bitcast_convert_type(jax.lax.bitcast_convert_type(j, jnp.int64) << 52, jnp.float64)


def held_factor(e_from, e_to):
    """2 ** (e_from - e_to) for integer-valued float64 exponents, exact: the factor that takes
    a value at exponent ``e_from`` to the scale of ``e_to`` in a sweep with held exponents
    (``solvers/core.py``). 0 where it is above 2 ** 1023 or below 2 ** -1022. Above: the
    receiving cell holds 0 with no scale (``ZERO_EXPONENT``: a wall, or a free cell no path
    reaches), so it takes nothing; or, between tiles that no two passable cells join
    (``solvers/stencil.tile_links``), a term across a wall, 0 or read only by a wall's
    discarded update. Below: a term that far below the values it is summed with."""
    d = e_from - e_to
    return _pow2(jnp.where(d > 1023.0, -2048.0, d))


def share_exponent(mantissas, exponents, idx, ok):
    """A held state (lists of mantissa and exponent arrays) with cells ``idx`` at one exponent,
    the largest of those where ``ok`` (one bool array per cell) holds, and unchanged elsewhere:
    m' = m 2 ** (e - E), exact where the cells' values lie within float64's range of each
    other (``solvers/methods.align``). Changes the lists in place."""
    ref = functools.reduce(jnp.maximum, [jnp.where(u, exponents[i], ZERO_EXPONENT) for u, i in zip(ok, idx)])
    for u, i in zip(ok, idx):
        scaled = mantissas[i] * held_factor(exponents[i], ref)
        mantissas[i], exponents[i] = jnp.where(u, scaled, mantissas[i]), jnp.where(u, ref, exponents[i])


def share_tile_exponent(mantissas, exponents, smallest, once=None, waiting=None, bounds=None, front=None):
    """A held state (sequences of mantissa and exponent arrays, one per cell of a tile) with
    every cell at one exponent E, the tile's largest among its nonzero cells: m' = m 2 ** (e - E).
    Returns (mantissas, E, fits), ``fits`` whether every nonzero value keeps
    |m'| >= ``smallest`` (so it stays exact, far inside float64's normal range, through the
    sweeps after; ``solvers/core.py``). A cell at 0 takes E too: 0 at any scale. ``once``:
    None, or a function through which E is computed once into memory
    (``solvers/stencil.computed_once``).

    ``waiting`` (one bool array per cell, or None): the cells still at 0 that values may
    reach (free cells), with ``bounds(low, high, any_waiting)`` the smallest of the tile
    array ``low`` and the largest of ``high`` over the tiles that values can come from in the
    sweeps to come (``solvers/core.front_bounds``; ``any_waiting``: whether a cell waits), and
    ``front`` = (below, above). What arrives in a waiting cell is a share of its
    neighbours' values, at least 2 ** -200 of the smallest exponent around its tile, ``lo``
    (the weights of a few dozen updates), and at most 2 ** 200 above the largest, ``hi``.
    A tile with no nonzero cell takes E = max(lo, hi - above); and ``fits`` also asks of
    each tile with a waiting cell that E - lo <= below and hi - E <= above, so that what
    arrives is neither flushed nor out of range at its tile's exponent (and the exponents of
    neighbouring tiles that passable cells join lie well within 2 ** 1022 of each other;
    across a wall they may not, and ``held_factor`` gives 0 there). A waiting tile with nothing
    around it keeps E = ``ZERO_EXPONENT``: nothing can arrive there in those sweeps. Without
    ``waiting``, a tile with no nonzero cell has E = ``ZERO_EXPONENT``, whose factors to and
    from real exponents are 0."""
    live = [m != 0 for m in mantissas]
    ref = functools.reduce(jnp.maximum, [jnp.where(u, e, ZERO_EXPONENT) for u, e in zip(live, exponents)])
    near = jnp.array(True)
    if waiting is not None:
        below, above = front
        low = functools.reduce(jnp.minimum, [jnp.where(u, e, jnp.inf) for u, e in zip(live, exponents)])
        waits = functools.reduce(jnp.logical_or, waiting)
        lo, hi = bounds(low, ref, jnp.any(waits))
        wait = waits & (lo < jnp.inf)
        ref = jnp.where((ref == ZERO_EXPONENT) & wait, jnp.maximum(lo, hi - above), ref)
        near = jnp.all(~wait | ((ref - lo <= below) & (hi - ref <= above)))
    if once is not None:
        ref = once(ref)
    scaled = tuple(m * held_factor(e, ref) for m, e in zip(mantissas, exponents))
    # NaN fails the test too, so a NaN goes on in the sweeps that keep each cell's exponent
    fits = functools.reduce(jnp.logical_and, [jnp.all((m == 0) | (jnp.abs(s) >= smallest))
                                              for m, s in zip(mantissas, scaled)])
    return scaled, ref, fits & near


def _normalise(r, e):
    """(m, E) with m * 2 ** E = r * 2 ** e exactly and |m| in [1, 2); (0, ZERO_EXPONENT) for
    0 and subnormal r (see ``update``), r itself for inf and NaN, so they are still seen."""
    bits = jax.lax.bitcast_convert_type(r, jnp.int64)
    ex_bits = (bits >> 52) & 0x7FF
    m = jax.lax.bitcast_convert_type((bits & ~_EXP_MASK) | _ONE_EXP, jnp.float64)
    ex = jax.lax.bitcast_convert_type(ex_bits | _MAGIC_BITS, jnp.float64) - (_MAGIC + 1023.0)  # exponent of r
    zero = ex_bits == 0
    m = jnp.where(zero, 0.0, jnp.where(ex_bits == 0x7FF, r, m))
    e = jnp.where(zero, ZERO_EXPONENT, e + ex)
    return jnp.stack([m, e])


@dataclasses.dataclass(frozen=True)
class ExtendedFormulation(_LogPotential, Formulation):
    """The flipped iteration in a float64 with an unbounded exponent: each cell holds
    psi = m * 2 ** E as two channels, a mantissa |m| in [1, 2) and an integer exponent E (stored
    as float64). ``wall``, ``goal`` and ``init`` are the flipped form's psi values.

    An update scales every value it reads to the largest exponent among them, 2 ** (E - E_max),
    runs the flipped formula on the scaled mantissas and renormalises the result. The scalings
    are exact powers of two and rounding commutes with them, so while the flipped form stays
    in float64's normal range this gives its results bit for bit (tested); beyond it, the same
    iteration goes on where the flipped form underflows to 0. No exp or log is evaluated in a
    sweep: the scalings and the renormalisation are integer operations on the exponent bits.
    Terms more than 2 ** 1022 below the largest (scaled to 0 by ``_pow2``) lie far below the
    rounding of a sum that holds a term of size >= 1.

    The change between sweeps is the flipped form's relative one, on the values themselves.
    Each update writes a new stacked (2, ...) array that the solver's loop copies into its
    carry in any case, so a tested sweep measures its own change (``measured_in_sweep``).
    ``Solution.potential`` is u = log(psi), as in "log" (walls and unreached cells -inf), so
    tracing, stuck-cell counts and pictures are those of the log form. A cell whose psi is
    negative also decodes to -inf: over-relaxation can overshoot below 0 far from the solution
    (measured only without wall damping at omega 1.99, never with the defaults), and the
    flipped form would hold the same negative value there.

    ``_normalise`` flushes a result below 2 ** -1022 relative to the largest value its update
    read to 0; that needs a near-exact cancellation, and the cell is recomputed next sweep.
    """

    measured_in_sweep = True

    def encode(self, values):
        return _normalise(values, jnp.zeros_like(values))

    def decode(self, state):
        m, e = state[0], state[1]
        u = jnp.log(jnp.where(m > 0, m, 1.0)) + e * math.log(2.0)
        return jnp.where(m > 0, u, jnp.where(jnp.isnan(m), jnp.nan, -jnp.inf))

    def update(self, olds, rhs_terms, block, omegas, alone=None):
        e_max = _scales(olds, rhs_terms, alone, lambda x: x[1])  # per cell (``Formulation.update``)
        n = len(olds)
        scaled = lambda x, e: x[0] * _pow2(x[1] - e)  # noqa: E731
        targets = block(*[_sum([scaled(x, e_max[i % n]) for x in terms]) for i, terms in enumerate(rhs_terms)])
        out = []
        for o, t, w, e in zip(olds, targets, omegas, e_max):
            o = scaled(o, e)
            out.append(_normalise(o + w * (t - o), e))
        return tuple(out)

    def unused(self, x, used):
        nothing = jnp.array([0.0, ZERO_EXPONENT]).reshape((2,) + (1,) * (x.ndim - 1))
        return jnp.where(used, x, nothing)

    def settle(self, state):
        """(m, E) with psi = m * 2 ** E unchanged and |m| in [1, 2) where m is nonzero: the
        start of a stretch of sweeps with held exponents (``solvers/core.py``). A cell holding
        0 keeps its exponent, so a value that cancels to 0 in a stretch keeps its scale."""
        m, e = state[0], state[1]
        norm = _normalise(m, e)
        keep = (m == 0) | ~jnp.isfinite(m)
        return jnp.where(keep, m, norm[0]), jnp.where(keep, e, norm[1])

    def change(self, old, new):
        e = jnp.maximum(old[1], new[1])
        a = old[0] * _pow2(old[1] - e)
        b = new[0] * _pow2(new[1] - e)
        return _relative(jnp.abs(b - a), a, b)

    def arrived(self, old, new):
        return (old[0] == 0) != (new[0] == 0)



def _scales(olds, rhs_terms, alone, key):
    """Per cell of a group, the scale of its update: the largest ``key`` (a value's log or
    exponent) of everything the group's update reads; where ``alone`` holds, of the cell's own
    lists (list i is cell i mod n's) and old value only."""
    n = len(olds)

    def largest(values):
        top = key(values[0])
        for x in values[1:]:
            top = jnp.maximum(top, key(x))
        return top

    if alone is None:
        return [largest([x for terms in rhs_terms for x in terms] + list(olds))] * n
    own = [largest([olds[k]] + [x for terms in rhs_terms[k::n] for x in terms]) for k in range(n)]
    group = functools.reduce(jnp.maximum, own)
    return [jnp.where(alone, x, group) for x in own]


def _sum(terms):
    total = terms[0]
    for x in terms[1:]:
        total = total + x
    return total


PAPER = Formulation("paper", wall=1.0, goal=0.0, init=1.0, descend=True, relative_change=False)
FLIPPED = Formulation("flipped", wall=0.0, goal=1.0, init=0.0, descend=False, relative_change=True)
LOG = LogFormulation("log", wall=-math.inf, goal=0.0, init=-math.inf, descend=False, relative_change=True)
EXTENDED = ExtendedFormulation("extended", wall=0.0, goal=1.0, init=0.0, descend=False, relative_change=True)

FORMULATIONS = {f.name: f for f in (PAPER, FLIPPED, LOG, EXTENDED)}


def get_formulation(name) -> Formulation:
    if isinstance(name, Formulation):
        return name
    key = str(name).lower()
    if key not in FORMULATIONS:
        raise ValueError(
            f"unknown formulation {name!r}: choose one of {', '.join(repr(k) for k in FORMULATIONS)}"
        )
    return FORMULATIONS[key]
