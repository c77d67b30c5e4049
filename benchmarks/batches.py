"""Throughput of batched solves: maps per second against the batch size.

    python -m benchmarks.batches [--quick] [--sizes 1,4,16,64,256] [--sweeps 200]

Room1-sized problems (270 x 330), two kinds of batch:

* ``goals``: one map (the project's room1) with B different goals;
* ``maps``: B different floor plans (``mapgen.structured_room(270, 330, seed=1000 + i)``,
  cached in the results folder as .npy since each takes about a second to draw), one goal each.

First with a fixed number of sweeps (``max_iters=--sweeps``, tol 1e-300, patience 2**30,
throw=False), so the comparison is per-sweep throughput: maps/s, ms per map, and the cost per
map relative to B = 1. Then to convergence (tol 1e-16, throw=False) for the batches
B <= --converge-max, set beside the same maps solved one at a time. A batch runs as a pool of
slots (``hpf_jax._batch``: on the CPU one, each map swept to its stop, then the next);
``--also-wide`` times it too as one vmapped loop over all its maps, the
accelerator's way, in which every map is swept until the slowest stops ("idle %" is the share
of such sweeps spent on maps already done). ``--map`` sets the base map of the ``goals`` kind.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import hpf_jax as hpf  # noqa: E402
from hpf_jax import _batch, mapgen  # noqa: E402
from hpf_jax.io import project_map  # noqa: E402

from . import common  # noqa: E402

NAME = "batches"


def random_goals(grids: np.ndarray, rng) -> np.ndarray:
    out = []
    for g in grids:
        inner = common.with_border(g)
        free = np.argwhere(~inner)
        out.append(free[rng.integers(len(free))])
    return np.asarray(out, np.int32)


def distinct_maps(n: int, h: int, w: int, cache_dir) -> np.ndarray:
    path = cache_dir / f"rooms_{h}x{w}_{n}.npy"
    if path.is_file():
        arr = np.load(path)
        if arr.shape == (n, h, w):
            return arr
    out = []
    for i in range(n):
        if i % 16 == 0:
            common.progress(f"drawing structured rooms {i}/{n}")
        out.append(mapgen.structured_room(h, w, seed=1000 + i))
    arr = np.asarray(out, bool)
    np.save(path, arr)
    return arr


def _base_map(name):
    from hpf_jax.io import load_map, project_map_names

    return project_map(name).grid if name in project_map_names() else load_map(name).grid


def main(argv=None) -> dict:
    p = common.parser(NAME, "Maps per second against the batch size.", repeats=3)
    p.add_argument("--sizes", default=None, help="batch sizes (default 1,4,16,64,256; 1,2,4 with --quick)")
    p.add_argument("--sweeps", type=int, default=None, help="fixed sweeps per solve (default 200; 20 with --quick)")
    p.add_argument("--method", default="4-blsor")
    p.add_argument("--formulation", default="paper")
    p.add_argument("--omega", default="1.85")
    p.add_argument("--converge-max", type=int, default=None, help="largest batch also solved to convergence (default 16; 2 with --quick)")
    p.add_argument("--kinds", default="goals,maps")
    p.add_argument("--map", default=None, help="the base map of the 'goals' kind: a project map's name or a map "
                   "file (default room1; small64 with --quick)")
    p.add_argument("--no-fixed", action="store_true", help="skip the fixed-sweep table (to convergence only)")
    p.add_argument("--also-wide", action="store_true", help="also time each batch to convergence as one vmapped "
                   "loop over all its maps (the accelerator's way), beside the default pool of slots")
    args = p.parse_args(argv)
    repeats = common.repeats_of(args)
    sizes = [int(s) for s in (common.split_list(args.sizes) or (["1", "2", "4"] if args.quick else ["1", "4", "16", "64", "256"]))]
    sweeps = args.sweeps or (20 if args.quick else 200)
    conv_max = args.converge_max if args.converge_max is not None else (2 if args.quick else 16)
    omega = common.omega_arg(args.omega)
    kinds = common.split_list(args.kinds)
    m = common.machine()
    res = common.Results(NAME, args.out)
    base = _base_map(args.map or ("small64" if args.quick else "room1"))
    h, w = base.shape
    settings = dict(map=args.map or ("small64" if args.quick else "room1"), shape=[h, w], sizes=sizes, sweeps=sweeps, method=args.method, formulation=args.formulation,
                    omega=omega, converge_max=conv_max, repeats=repeats, kinds=kinds)
    common.print_header(NAME, m, settings)
    bmax = max(sizes)
    rng = np.random.default_rng(0)
    batches = {}
    if "goals" in kinds:
        one = np.broadcast_to(base, (bmax, h, w))
        batches["goals"] = (one, random_goals(one, rng))
    if "maps" in kinds:
        many = distinct_maps(bmax, h, w, res.dir)
        batches["maps"] = (many, random_goals(many, rng))

    kw = dict(method=args.method, formulation=args.formulation, omega=omega, throw=False)
    rows, conv_rows = [], []
    for kind, (grids, goals) in batches.items():
        here = []
        for b in ([] if args.no_fixed else sizes):
            occ, g = np.ascontiguousarray(grids[:b]), goals[:b]
            common.progress(f"{kind}: batch {b}, {sweeps} sweeps")
            fixed = dict(kw, tol=1e-300, patience=2 ** 30)
            t = common.time_call(lambda: hpf.solve(occ, g, max_iters=sweeps, **fixed), repeats=repeats,
                                 warmup=lambda: hpf.solve(occ, g, max_iters=common.warm_iters(sweeps), **fixed))
            sec = t["median_s"]
            here.append(dict(kind=kind, batch=b, sweeps=sweeps, seconds=sec, compile_s=t["compile_s"],
                             maps_per_s=b / sec, ms_per_map=1e3 * sec / b,
                             us_per_map_sweep=1e6 * sec / (b * sweeps),
                             ns_per_cell=1e9 * sec / (b * sweeps * h * w)))
        c1 = here[0]["ms_per_map"] if here and here[0]["batch"] == 1 else None
        for r in here:
            r["cost_per_map_vs_b1"] = (r["ms_per_map"] / c1) if c1 else None
        if here:
            common.print_table(here, [("batch", "B"), ("seconds", "s (median)"), ("maps_per_s", "maps/s"),
                                      ("ms_per_map", "ms/map"), ("us_per_map_sweep", "us/map/sweep"),
                                      ("ns_per_cell", "ns/cell"), ("cost_per_map_vs_b1", "cost/map vs B=1"),
                                      ("compile_s", "compile s")],
                               f"{kind}: {h}x{w}, {sweeps} fixed sweeps, {args.method} {args.formulation} omega {omega}")
        rows.extend(here)

        here = []
        for b in [s for s in sizes if s <= conv_max]:
            occ, g = np.ascontiguousarray(grids[:b]), goals[:b]
            common.progress(f"{kind}: batch {b} to convergence")
            t = common.time_call(lambda: hpf.solve(occ, g, **kw), repeats=repeats,
                                 warmup=lambda: hpf.solve(occ, g, max_iters=common.warm_iters(), **kw))
            sol = t["result"]
            its = np.atleast_1d(np.asarray(sol.iterations))
            alone = 0.0
            for i in range(b):
                ti = common.time_call(lambda: hpf.solve(occ[i], g[i], **kw), repeats=1,
                                      warmup=(lambda: hpf.solve(occ[i], g[i], max_iters=common.warm_iters(), **kw)) if i == 0 else None)
                alone += ti["median_s"]
            ok = int(np.sum(sol.ok))
            wide = None
            if args.also_wide and b > 1:
                # the same batch as one vmapped loop over all its maps (what an accelerator runs)
                with common.one_loop():
                    tw = common.time_call(lambda: hpf.solve(occ, g, **kw), repeats=repeats,
                                          warmup=lambda: hpf.solve(occ, g, max_iters=common.warm_iters(), **kw))
                same = all(np.array_equal(np.asarray(getattr(tw["result"], f)), np.asarray(getattr(sol, f)))
                           for f in ("potential", "iterations", "status"))
                wide = dict(one_loop_s=tw["median_s"], one_loop_over_one_by_one=tw["median_s"] / alone,
                            one_loop_equal=same)
            here.append(dict(kind=kind, batch=b, seconds=t["median_s"], maps_per_s=b / t["median_s"],
                             width=_batch.default_width(b),
                             **(wide or {}),
                             one_by_one_s=alone, batch_over_one_by_one=t["median_s"] / alone if alone else None,
                             max_iterations=int(its.max()), mean_iterations=float(its.mean()),
                             wasted_sweeps_pct=100.0 * (1 - its.mean() / its.max()), ok=ok))
        if here:
            common.print_table(here, [("batch", "B"), ("width", "slots"), ("seconds", "batch s"), ("maps_per_s", "maps/s"),
                                      ("one_by_one_s", "one by one s"), ("batch_over_one_by_one", "batch/one-by-one"),
                                      ("one_loop_over_one_by_one", "one loop/one-by-one"),
                                      ("max_iterations", "max sweeps"), ("mean_iterations", "mean sweeps"),
                                      ("wasted_sweeps_pct", "idle %"), ("ok", "ok")],
                               f"{kind}: to convergence (tol 1e-16); idle % = sweeps spent on maps already done")
        conv_rows.extend(here)

    payload = dict(benchmark=NAME, machine=m, settings=settings, rows=rows, convergence=conv_rows)
    res.write_json(payload)
    res.write_csv(rows)
    res.write_csv(conv_rows, f"{NAME}_convergence.csv")
    if not args.no_plots and rows:
        fig, ax = res.figure()
        if fig is not None:
            for kind in batches:
                sel = [r for r in rows if r["kind"] == kind]
                ax.loglog([r["batch"] for r in sel], [r["ms_per_map"] for r in sel], "o-", label=f"{kind}: ms per map")
            ax.set_xlabel("batch size B")
            ax.set_ylabel(f"ms per map ({sweeps} sweeps)")
            ax.set_title(f"batched {args.method}, {h}x{w}")
            ax.legend(fontsize=7)
            res.save_figure(fig, f"{NAME}.png")
    res.report()
    return payload


if __name__ == "__main__":
    main()
