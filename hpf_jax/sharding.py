"""Spread a batch of maps over several devices.

A batch is split along its leading axis (the maps) over a one-axis (or flattened) device
mesh, with JAX's own machinery: ``jax.sharding.Mesh``, ``NamedSharding``, ``PartitionSpec``
and ``jax.shard_map``. Every device runs the same vmapped ``lax.while_loop`` on its own maps,
with no communication inside the loop, so a device whose maps have all stopped is done (it does
not sweep on in lock step with the slowest map elsewhere). Each map's result does not depend on
which other maps share its batch, so a sharded solve is bit-identical to the unsharded one.

Two ways in, the same for ``hpf.solve`` and ``hpf.trace``:

1. Inputs already sharded by the caller: a (B, H, W) occupancy ``jax.Array`` whose
   ``NamedSharding`` splits axis 0 over a mesh of more than one device. It keeps its sharding
   through the solve: every array of the ``Solution`` comes back with
   ``NamedSharding(mesh, P(<the same mesh axis>))`` (``sol.potential.sharding``,
   ``sol.potential.addressable_shards``), and ``hpf.trace(sol, ...)`` follows it::

       mesh = Mesh(np.array(jax.devices()), ("maps",))
       occ = jax.device_put(grids, NamedSharding(mesh, P("maps")))   # B divisible by 4
       sol = hpf.solve(occ, goals, method="sor", throw=False)
       sol.potential.sharding          # NamedSharding(mesh, P('maps'))

2. ``devices=``: ``"all"`` (every local device), an int n (the first n local devices), a list
   of devices, a ``Mesh`` (all its axes together split the batch) or a ``NamedSharding``
   (its mesh and the entry of its spec for axis 0). The batch is padded to a multiple of the
   number of shards with copies of the last map (same goal, same omega: it costs that device no
   extra sweeps), solved, and the padding dropped. When padding was needed the trimmed arrays
   are no longer evenly divisible, and JAX gives them back replicated over the mesh; the
   numbers are the same.

   ``hpf.solve(grids, goals, method="sor", devices="all", throw=False)``

A single (H, W) map ignores ``devices`` (there is no batch axis to split). Without a sharded
input and without ``devices`` nothing here runs and the solve is exactly the old one.

Simulated devices on a CPU: ``XLA_FLAGS=--xla_force_host_platform_device_count=4`` set before
JAX starts gives 4 CPU devices; they share the machine's cores, so this checks the machinery,
not real scaling (``python -m benchmarks.scaling``).

Several hosts
-------------

No multi-host run was possible where this was written (one machine, no accelerator); what
follows is how the pieces are meant to compose, not a tested recipe. Start every process with
``jax.distributed.initialize()`` (on Cloud TPU and under SLURM/Open MPI the arguments are
found; otherwise ``jax.distributed.initialize(coordinator_address="host0:1234",
num_processes=N, process_id=i)``) before any other JAX call. Then:

- Simplest, and what ``hpf.solve`` supports directly: each process loads its own share of the
  maps (e.g. ``maps[jax.process_index()::jax.process_count()]``) and solves it on its local
  devices with ``devices="all"`` (that is ``jax.local_devices()``); it writes its results
  itself (one ``.npz`` per process), or the results are gathered afterwards with
  ``jax.experimental.multihost_utils.process_allgather(sol.potential)``.
- A global ``jax.Array`` over all processes, if the rest of the program wants one: build it
  from the per-process results with ``jax.make_array_from_process_local_data(
  NamedSharding(global_mesh, P("maps")), local_potentials)``. Do not pass a global,
  not-fully-addressable occupancy array to ``hpf.solve`` itself: its input checks (free cells,
  goals on free cells) and ``throw=True`` read values back to the host, which only works for
  data that the process holds. The sweeps themselves would partition (nothing in them crosses
  maps), but this module does not promise it.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

__all__ = ["BatchPlan", "plan_for", "mesh_of"]


def mesh_of(devices) -> tuple[Mesh, Any]:
    """(mesh, batch axis entry of a PartitionSpec) for a ``devices=`` value."""
    if isinstance(devices, NamedSharding):
        spec = tuple(devices.spec)
        axis = spec[0] if spec else None
        if axis is None:
            raise ValueError(f"devices={devices}: its spec does not split axis 0 (the maps)")
        return devices.mesh, axis
    if isinstance(devices, Mesh):
        names = tuple(devices.axis_names)
        return devices, names[0] if len(names) == 1 else names
    if isinstance(devices, str):
        if devices != "all":
            raise ValueError(f'devices must be "all", an int, a list of devices, a Mesh or a NamedSharding; got {devices!r}')
        devs = jax.local_devices()
    elif isinstance(devices, (int, np.integer)) and not isinstance(devices, bool):
        local = jax.local_devices()
        if not 1 <= int(devices) <= len(local):
            raise ValueError(f"devices={devices}: there are {len(local)} local devices")
        devs = local[: int(devices)]
    else:
        devs = list(devices)
        if not devs or not all(isinstance(d, jax.Device) for d in devs):
            raise ValueError(f"devices must be a non-empty list of jax devices, got {devices!r}")
    return Mesh(np.array(devs), ("maps",)), "maps"


def _input_mesh(x):
    """(mesh, axis) when x is a jax.Array split along axis 0 over more than one device."""
    if not isinstance(x, jax.Array):
        return None
    sh = getattr(x, "sharding", None)
    if not isinstance(sh, NamedSharding) or not tuple(sh.spec):
        return None
    axis = tuple(sh.spec)[0]
    if axis is None:
        return None
    names = axis if isinstance(axis, tuple) else (axis,)
    if int(np.prod([sh.mesh.shape[n] for n in names])) <= 1:
        return None
    return sh.mesh, axis


@dataclasses.dataclass(frozen=True)
class BatchPlan:
    """How one batch of ``size`` maps is laid over ``mesh``: ``padded`` rows, split along
    the mesh axis (or axes) ``axis``."""

    mesh: Mesh
    axis: Any
    size: int
    padded: int

    @property
    def shards(self) -> int:
        names = self.axis if isinstance(self.axis, tuple) else (self.axis,)
        return int(np.prod([self.mesh.shape[n] for n in names]))

    @property
    def sharding(self) -> NamedSharding:
        return NamedSharding(self.mesh, P(self.axis))

    def place(self, *arrays):
        """Pad each array (leading axis B) with copies of its last row, put it on the mesh."""
        out = []
        for a in arrays:
            a = jnp.asarray(a)
            if self.padded != self.size:
                extra = jnp.repeat(a[-1:], self.padded - self.size, axis=0)
                a = jnp.concatenate([a, extra], axis=0)
            out.append(jax.device_put(a, self.sharding))
        return tuple(out)

    def unpad(self, tree):
        """Drop the padding rows from every array of a pytree."""
        if self.padded == self.size:
            return tree
        return jax.tree_util.tree_map(lambda x: x[: self.size], tree)

    def wrap(self, fn, batched: tuple):
        """``fn`` (a vmapped function) run per device by ``jax.shard_map``: arguments flagged
        in ``batched`` are split along axis 0, the others replicated; every output split."""
        return _wrapped(fn, self.mesh, self.axis, tuple(bool(b) for b in batched))

    def wrap_solver(self, fns: dict, batched: dict) -> dict:
        """The compiled pieces of ``hpf_jax.solve`` (``hpf_jax._solve._compiled``: a dict of functions), sharded; ``batched``
        says per piece which arguments are per map (``hpf_jax._solve.BATCHED_ARGS``)."""
        return {name: self.wrap(fn, batched[name]) for name, fn in fns.items()}


@functools.lru_cache(maxsize=None)
def _wrapped(fn, mesh, axis, batched):
    specs = tuple(P(axis) if b else P() for b in batched)
    # check_vma=False: the loop carry mixes per-device values with constants built inside the
    # vmapped body (e.g. a flag that is always False); nothing here communicates.
    return jax.jit(jax.shard_map(fn, mesh=mesh, in_specs=specs, out_specs=P(axis), check_vma=False))


def plan_for(x, devices=None, size: int | None = None) -> BatchPlan | None:
    """The ``BatchPlan`` for a batch whose leading axis is ``x``'s, or None to run unsharded.

    ``devices=None``: follow ``x``'s own sharding (a ``NamedSharding`` splitting axis 0 over
    more than one device), else None. Otherwise see ``mesh_of``.
    """
    if np.ndim(x) < 1:
        return None
    b = int(np.shape(x)[0]) if size is None else int(size)
    if devices is None:
        found = _input_mesh(x)
        if found is None:
            return None
        mesh, axis = found
    else:
        mesh, axis = mesh_of(devices)
    plan = BatchPlan(mesh, axis, b, b)
    n = plan.shards
    return dataclasses.replace(plan, padded=-(-b // n) * n)
