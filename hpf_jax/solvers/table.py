"""The methods, one entry each: everything that dispatches on a method name reads this table
(the settings check, ``omega="auto"``, ``hpf.solve``, the command line, the docs' list).

A method's ``family`` says which engine runs it:

* ``"sweep"``: an iterative method, one jitted ``lax.while_loop`` of sweeps over the 16
  sub-lattices (``core.py``, ``methods.py``); ``group`` is its block's cell shape (rows,
  cols; it must divide the 4 x 4 tile), None for a point method, and ``block`` the exact
  solve of one block's system. A new block shape is one entry here: the masks, the sweep and
  the Jacobi blocks of ``omega="auto"`` are derived from ``group`` and ``block``.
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

    @property
    def iterative(self) -> bool:
        return self.family == "sweep"

    @property
    def blocks(self) -> bool:
        return self.group is not None


TABLE = {
    m.name: m
    for m in (
        Method("gs", "sweep", "point Gauss-Seidel in red-black order, eq. (3)", relaxed=False),
        Method("sor", "sweep", "point SOR in red-black order, eq. (4)"),
        Method("2-blsor", "sweep", "two-point block SOR, horizontal pairs, eq. (13)", group=(1, 2),
               block=blocks.two_point_block),
        Method("4-blsor", "sweep", "four-point block SOR, 2x2 groups, eq. (17)", group=(2, 2),
               block=blocks.four_point_block),
        Method("direct", "direct", "sparse LU (KLU), rescaled for the complete formulations",
               block=None, relaxed=False, accelerators=False),
    )
}

#: Every method's name, in table order.
METHODS = tuple(TABLE)
#: The iterative (sweep) methods: the paper's four.
ITERATIVE_METHODS = tuple(name for name, m in TABLE.items() if m.iterative)


def get_method(name) -> Method:
    """The table entry of a method name (case-insensitive); a clear error for an unknown one."""
    if isinstance(name, Method):
        return name
    key = str(name).lower()
    if key not in TABLE:
        raise ValueError(f"unknown method {name!r}: choose one of {', '.join(map(repr, METHODS))}")
    return TABLE[key]
