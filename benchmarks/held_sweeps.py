"""What one sweep of the complete ("extended") form costs beside a flipped sweep: the extended
update itself (it aligns every value it reads to their largest exponent and renormalises), and
the sweeps the 2D loop runs once the front has passed, with the exponents held
(``methods.tile_scales``, renormalised every ``core.HELD_STRETCHES`` stretches).

    python -m benchmarks.held_sweeps [--quick] [--sizes 256,1024] [--methods sor,4-blsor-full]
                                     [--sweeps 400] [--repeats 5]

Each row is a jitted ``lax.fori_loop`` of N sweeps on the same field, blocked until ready, the
median of ``--repeats`` warm runs (compiled apart), all variants of a map side by side in this
process: "flipped" (``methods.sweep`` with the flipped form), "extended" (with the extended
form), "held" (the loop's stretches: renormalise, one exponent per 4 x 4 tile, the factors
between tiles, then ``check_every * HELD_STRETCHES`` sweeps with them held, as ``core.loop``
runs them where the tiles' values fit, without the stopping test), "held, per cell" (the same
with each cell's own exponent, ``methods.scales``: what the loop runs where they do not). Every variant runs its sweep as the solver does (``core.run``): omega a run-time
value and the block formulas' shared terms computed once (``stencil.computed_once``).
Maps: n x n open rooms with one long wall (goal near a corner) and the project's room1. The
field is the starting one with every free cell set to 0.5 (all cells "reached"), so every
variant does the same arithmetic.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from hpf_jax import formulations  # noqa: E402
from hpf_jax.io import project_map  # noqa: E402
from hpf_jax.solvers import core, lattice, methods, settings, stencil  # noqa: E402
from hpf_jax.solvers.table import get_method  # noqa: E402

from . import common  # noqa: E402

NAME = "held_sweeps"


def maps_for(sizes, quick):
    out = []
    for n in sizes:
        occ = np.zeros((n, n), bool)
        occ[n // 2, : n - n // 8] = True
        out.append((f"open{n}", occ, (3, 3)))
    if not quick:
        out.append(("room1", project_map("room1").grid, (135, 165)))
    return out


def measure(grid, goal, method, sweeps, repeats, omega=1.85):
    prob = core.make_problem(jnp.asarray(grid), jnp.asarray(goal))
    meth = get_method(method)
    masks = methods.make_masks(lattice.split(prob.free), meth, lattice.split(prob.goal_mask))
    ext, flip = formulations.EXTENDED, formulations.FLIPPED
    values = jnp.where(prob.occupied, 0.0, jnp.where(prob.goal_mask, 1.0, 0.5))
    linear = lattice.split(values)
    state = lattice.split(ext.encode(values))
    every = settings.DEFAULT_CHECK_EVERY * core.HELD_STRETCHES

    def held_block(phi, w, unit, tiled=True):  # as ``core.loop`` runs a renormalisation's stretches, tests aside
        settled = core.held_sweeps(lambda m, e: core.tile_align(m, e, unit),
                                   lambda e: methods.tile_scales(e[0], meth),
                                   lambda e: methods.scales(e, masks, meth),
                                   lambda m, e: methods.align(m, e, meth, masks),
                                   lambda fs: methods.sweeps(lambda x, probe: methods.framed_sweep(
                                       x, masks, meth, flip, w, fs, unit, probe)))
        m0, e0 = zip(*(ext.settle(p) for p in phi))
        if not tiled:
            m, e, held = settled.cells(m0, e0)
            return tuple(jnp.stack([x, y]) for x, y in zip(held(m, every)[0], e))
        m, e, fits, held = settled.tiles(m0, e0)
        m, _ = held(m, every)
        m = tuple(jnp.where(fits, x, x0) for x, x0 in zip(m, m0))  # the loop's test, which picks the hold
        return tuple(jnp.stack([x, y]) for x, y in zip(m, e))

    def bare(form):
        def run(x, om):  # as the solver's stretches run: framed, two sweeps a loop iteration
            w, unit = methods.wall_damped_omega(masks.free, om), stencil.unit_of(om)
            one = lambda p: methods.framed_sweep(p, masks, meth, form, w, unit=unit)  # noqa: E731
            return lattice.unframe(jax.lax.fori_loop(0, max(1, sweeps // 2), lambda i, p: one(one(p)), lattice.frame(x)))
        return jax.jit(run)

    def held(tiled):
        def run(x, om):
            w, unit = methods.wall_damped_omega(masks.free, om), stencil.unit_of(om)
            return jax.lax.fori_loop(0, max(1, sweeps // every), lambda i, p: held_block(p, w, unit, tiled), x)
        return jax.jit(run)

    runs = {
        "flipped": (bare(flip), linear),
        "extended": (bare(ext), state),
        "held": (held(True), state),
        "held, per cell": (held(False), state),
    }
    om = jnp.float64(omega)  # an argument, as in a solve: a constant omega would fold the unit away
    out = {}
    for name, (fn, x) in runs.items():
        n = 2 * max(1, sweeps // 2) if not name.startswith("held") else max(1, sweeps // every) * every
        t = common.time_call(lambda: fn(x, om), repeats=repeats)
        out[name] = dict(ms_per_sweep=1e3 * t["median_s"] / n, compile_s=t["compile_s"], sweeps=n)
    return out


def main(argv=None) -> dict:
    p = common.parser(NAME, "The extended form's sweep, with and without held exponents, beside a flipped sweep.",
                      repeats=5)
    p.add_argument("--sizes", default=None, help="comma list of n for n x n rooms (default 256,1024; 32 with --quick)")
    p.add_argument("--methods", default=None, help="default sor,4-blsor-full (sor with --quick)")
    p.add_argument("--sweeps", type=int, default=None, help="N (default 512; 64 with --quick)")
    args = p.parse_args(argv)
    repeats = common.repeats_of(args)
    sizes = [int(s) for s in (common.split_list(args.sizes) or (["32"] if args.quick else ["256", "1024"]))]
    meths = common.split_list(args.methods) or (["sor"] if args.quick else ["sor", "4-blsor-full"])
    sweeps = args.sweeps or (64 if args.quick else 512)
    m = common.machine()
    settings_ = dict(sizes=sizes, methods=meths, sweeps=sweeps, repeats=repeats)
    common.print_header(NAME, m, settings_)
    res = common.Results(NAME, args.out)
    rows = []
    for name, grid, goal in maps_for(sizes, args.quick):
        for method in meths:
            common.progress(f"{name}: {method}")
            r = measure(grid, goal, method, sweeps, repeats)
            base = r["flipped"]["ms_per_sweep"]
            cells = grid.size
            for variant, v in r.items():
                rows.append(dict(map=name, cells=cells, method=method, variant=variant, sweeps=v["sweeps"],
                                 ms_per_sweep=v["ms_per_sweep"], ns_per_cell=1e6 * v["ms_per_sweep"] / cells,
                                 ratio_to_flipped=v["ms_per_sweep"] / base, compile_s=v["compile_s"]))
    common.print_table(rows, ["map", "method", "variant", ("sweeps", "N"), ("ms_per_sweep", "ms/sweep"),
                              ("ns_per_cell", "ns/cell"), ("ratio_to_flipped", "x flipped"), ("compile_s", "compile s")],
                       "one sweep of the complete form, beside a flipped sweep")
    payload = dict(benchmark=NAME, machine=m, settings=settings_, rows=rows)
    res.write_json(payload)
    res.write_csv(rows)
    res.report()
    return payload


if __name__ == "__main__":
    main()
