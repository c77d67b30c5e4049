"""The methods, one entry each: everything that dispatches on a method name reads this table
(the settings check, ``omega="auto"``, ``hpf.solve``, the command line, the docs' list).

A method's ``family`` says which engine runs it:

* ``"sweep"``: an iterative method, one jitted ``lax.while_loop`` of sweeps over the 16
  sub-lattices (``core.py``, ``methods.py``); ``group`` is its block's cell shape (rows,
  cols; it must divide the 4 x 4 tile), None for a point method, and ``block`` the exact
  solve of one block's system. A new block shape is one entry here: the masks, the sweep and
  the Jacobi blocks of ``omega="auto"`` are derived from ``group`` and ``block``.
  With ``pattern`` set (the ``-full`` entries, beyond the paper) every group is a block, the
  groups touching walls or the goal too, with their fixed cells as known values; a sweep is
  then its two group passes and nothing else, where the paper's algorithm adds a point pass
  over the ungrouped cells (in the masked dense layout that pass costs a whole point sweep).
* ``"direct"``: sparse LU factorizations (``direct.py``): no sweeps, no omega; its
  ``Solution.iterations`` counts factorizations.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from . import blocks


@dataclasses.dataclass(frozen=True)
class Method:
    """One solver method: its name, engine and what it accepts."""

    name: str
    family: str                       # "sweep" or "direct"
    summary: str
    group: tuple | None = None        # block cell shape (rows, cols) of a block method
    #: The exact solve of one block system: the sums of each cell's outside neighbours (in
    #: block order, row-major) -> the cells' values; ``blocks.point`` for a point method.
    block: Callable | None = blocks.point
    relaxed: bool = True              # takes omega (False: Gauss-Seidel, omega = 1; direct)
    accelerators: bool = True         # runs on any JAX backend (False: on the CPU only)
    #: None: a group is a block only where all its cells are free, the others' free cells get
    #: a point pass after the groups (the paper's algorithm). Else every group is a block and
    #: a sweep is its group passes alone: ``pattern`` builds a group's weights from its cells'
    #: free masks (``blocks.four_point_pattern``), and ``block`` then takes that pattern, the
    #: cells' outside sums and the cells' own values (those of its fixed cells are its rhs).
    pattern: Callable | None = None
    paper: bool = True                # one of the paper's methods (``ITERATIVE_METHODS``)

    @property
    def iterative(self) -> bool:
        return self.family == "sweep"

    @property
    def blocks(self) -> bool:
        return self.group is not None

    @property
    def full(self) -> bool:
        """Every group is a block (fixed cells inside it as known values): no point pass."""
        return self.pattern is not None


TABLE = {
    m.name: m
    for m in (
        Method("gs", "sweep", "point Gauss-Seidel in red-black order, eq. (3)", relaxed=False),
        Method("sor", "sweep", "point SOR in red-black order, eq. (4)"),
        Method("2-blsor", "sweep", "two-point block SOR, horizontal pairs, eq. (13)", group=(1, 2),
               block=blocks.two_point_block),
        Method("4-blsor", "sweep", "four-point block SOR, 2x2 groups, eq. (17)", group=(2, 2),
               block=blocks.four_point_block),
        Method("2-blsor-full", "sweep", "two-point block SOR, every horizontal pair a block (walls and "
               "the goal inside a pair as fixed values): no point pass", group=(1, 2),
               block=blocks.two_point_block_fixed, pattern=blocks.two_point_pattern, paper=False),
        Method("4-blsor-full", "sweep", "four-point block SOR, every 2x2 group a block (walls and the "
               "goal inside a group as fixed values): no point pass", group=(2, 2),
               block=blocks.four_point_block_fixed, pattern=blocks.four_point_pattern, paper=False),
        Method("direct", "direct", "sparse LU (KLU), rescaled for the complete formulations",
               block=None, relaxed=False, accelerators=False),
    )
}

#: Every method's name, in table order.
METHODS = tuple(TABLE)
#: The iterative (sweep) methods: the paper's four.
ITERATIVE_METHODS = tuple(name for name, m in TABLE.items() if m.iterative and m.paper)
#: Every sweep method: the paper's four and the full-block ones beyond the paper.
SWEEP_METHODS = tuple(name for name, m in TABLE.items() if m.iterative)


def get_method(name) -> Method:
    """The table entry of a method name (case-insensitive); a clear error for an unknown one."""
    if isinstance(name, Method):
        return name
    key = str(name).lower()
    if key not in TABLE:
        raise ValueError(f"unknown method {name!r}: choose one of {', '.join(map(repr, METHODS))}")
    return TABLE[key]
