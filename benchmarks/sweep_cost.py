"""Cost of one sweep: nanoseconds per cell update, per method and formulation and size.

    python -m benchmarks.sweep_cost [--quick] [--sizes 64,128,256,512,1024] [--maps open|structured]

Each configuration runs a fixed number of sweeps (``max_iters=N``, tol 1e-300, patience 2**30,
throw=False, so nothing stops it early), N chosen so the run lasts about ``--target-s``.
The figure is (t(N) - t(1)) / ((N - 1) * H * W): the fixed cost of a solve (set-up, the final
stuck-cell count) cancels. It is set beside this machine's floor: a jitted ``lax.fori_loop``
doing ``x = x * 1.0000001 + 0.0`` over a float64 array of the same shape for the same number
of iterations (one read and one write per cell and iteration, the cheapest possible "sweep").
The ratio method / floor is what stays comparable across machines. H * W counts the map's
cells; the solver sweeps its grid (``grid``: the map plus a frame, rounded up to a multiple of
4, and for a map of at most 63 cells a side the next power of two,
``hpf_jax.solvers.core.bucket_shape``), so below 64^2 the figure includes several times the
map's cells (a 16 x 16 map is swept on a 32 x 32 grid, a 32 x 32 map on 64 x 64).
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import functools  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import hpf_jax as hpf  # noqa: E402
from hpf_jax import mapgen  # noqa: E402
from hpf_jax.solvers import core  # noqa: E402

from . import common  # noqa: E402

NAME = "sweep_cost"
METHODS = ("gs", "sor", "2-blsor", "4-blsor", "2-blsor-full", "4-blsor-full")


@functools.partial(jax.jit, static_argnums=())
def _floor_loop(x, n):
    return jax.lax.fori_loop(0, n, lambda i, y: y * 1.0000001 + 0.0, x)


def grid_for(kind: str, n: int) -> np.ndarray:
    if kind == "structured":
        return mapgen.structured_room(n, n, seed=n)
    return mapgen.open_room(n, n)


def pick_goal(grid):
    h, w = grid.shape
    free = np.argwhere(~grid[1:-1, 1:-1]) + 1
    d = np.abs(free - np.array([h // 2, w // 2])).sum(axis=1)
    return tuple(int(v) for v in free[np.argmin(d)])


def calibrate(run, t_1: float, target_s: float, start: int, hi: int) -> int:
    """N such that run(N) lasts about target_s: grow k by 4 until run(k) - run(1) is at least a
    fifth of the target (so timer noise and the fixed cost do not decide N), then scale."""
    k = start
    while True:
        t, _ = common.timed(run, k)
        extra = t - t_1
        if extra >= target_s / 5 or k >= hi:
            break
        k *= 4
    return int(min(max(k * target_s / max(extra, 1e-9), start), hi))


def measure_solve(grid, goal, method, form, target_s, repeats):
    kw = dict(method=method, formulation=form, tol=1e-300, patience=2 ** 30, throw=False)
    one = lambda k: hpf.solve(grid, goal, max_iters=k, **kw)  # noqa: E731
    t1 = common.time_call(lambda: one(1), repeats=max(repeats, 2), warmup=lambda: one(1))
    n = calibrate(one, t1["median_s"], target_s, 8, 200_000)
    tn = common.time_call(lambda: one(n), repeats=repeats)
    its = int(tn["result"].iterations)
    # A run that stopped before n sweeps (a change of exactly 0 is below any tol: the paper
    # form's GS on a large open room can stop at once) has no per-sweep figure.
    per_sweep = max(tn["median_s"] - t1["median_s"], 0.0) / (its - 1) if its == n else None
    return dict(sweeps=its, requested=n, t_n=tn["median_s"], t_1=t1["median_s"], compile_s=t1["compile_s"],
                per_sweep_s=per_sweep, status=common.status_name(tn["result"].status))


def measure_floor(shape, target_s, repeats):
    x = jnp.ones(shape, jnp.float64)
    run = lambda k: _floor_loop(x, jnp.int32(k))  # noqa: E731
    t1 = common.time_call(lambda: run(1), repeats=max(repeats, 2), warmup=lambda: run(1))
    n = calibrate(run, t1["median_s"], target_s, 64, 50_000_000)
    tn = common.time_call(lambda: run(n), repeats=repeats)
    return dict(sweeps=n, per_sweep_s=max(tn["median_s"] - t1["median_s"], 0.0) / (n - 1))


def main(argv=None) -> dict:
    p = common.parser(NAME, "Nanoseconds per cell update of each method and formulation.", repeats=3)
    p.add_argument("--sizes", default=None, help="comma list of n for n x n maps (default 64,128,256,512,1024; 32,64 with --quick)")
    p.add_argument("--maps", choices=("open", "structured"), default="open")
    p.add_argument("--methods", default=None, help="default all (sor,4-blsor with --quick)")
    p.add_argument("--formulations", default=None, help="default all (paper with --quick)")
    p.add_argument("--target-s", type=float, default=None, help="seconds per timed run (default 0.5; 0.05 with --quick)")
    args = p.parse_args(argv)
    repeats = common.repeats_of(args)
    sizes = [int(s) for s in (common.split_list(args.sizes) or (["32", "64"] if args.quick else ["64", "128", "256", "512", "1024"]))]
    methods = common.split_list(args.methods) or (["sor", "4-blsor"] if args.quick else list(METHODS))
    forms = common.split_list(args.formulations) or (["paper"] if args.quick else list(hpf.FORMULATIONS))
    target_s = args.target_s or (0.05 if args.quick else 0.5)
    m = common.machine()
    settings = dict(sizes=sizes, maps=args.maps, methods=methods, formulations=forms, target_s=target_s, repeats=repeats)
    common.print_header(NAME, m, settings)
    res = common.Results(NAME, args.out)

    rows = []
    for n in sizes:
        grid = grid_for(args.maps, n)
        goal = pick_goal(grid)
        cells = grid.size
        swept = "x".join(map(str, core.pad_shape(*core.bucket_shape(grid.shape))))  # the solver's grid
        common.progress(f"{n}x{n}: floor")
        fl = measure_floor(grid.shape, target_s, repeats)
        floor_ns = 1e9 * fl["per_sweep_s"] / cells
        rows.append(dict(size=n, method="floor", formulation="x*1.0000001+0", grid=f"{n}x{n}", sweeps=fl["sweeps"],
                         ns_per_cell=floor_ns,
                         ms_per_sweep=1e3 * fl["per_sweep_s"], ratio_to_floor=1.0, compile_s=None, status="-"))
        here = [rows[-1]]
        for form in forms:
            for method in methods:
                common.progress(f"{n}x{n}: {method} {form}")
                r = measure_solve(grid, goal, method, form, target_s, repeats)
                ns = 1e9 * r["per_sweep_s"] / cells if r["per_sweep_s"] is not None else None
                here.append(dict(size=n, method=method, formulation=form, grid=swept, sweeps=r["sweeps"], ns_per_cell=ns,
                                 ms_per_sweep=1e3 * r["per_sweep_s"] if ns is not None else None,
                                 ratio_to_floor=ns / floor_ns if (floor_ns and ns is not None) else None,
                                 compile_s=r["compile_s"], status=r["status"]))
                rows.append(here[-1])
        common.print_table(here, ["method", "formulation", "grid", ("sweeps", "N"), ("ms_per_sweep", "ms/sweep"),
                                  ("ns_per_cell", "ns/cell"), ("ratio_to_floor", "x floor"), ("compile_s", "compile s"),
                                  "status"],
                           f"{n}x{n} {args.maps} room ({cells} cells)")

    # one compact table: ns per cell, sizes across
    pivot = []
    for form in ["x*1.0000001+0"] + forms:
        for method in (["floor"] if form.startswith("x*") else methods):
            r = dict(method=method, formulation=form)
            for n in sizes:
                v = next((x for x in rows if x["size"] == n and x["method"] == method and x["formulation"] == form), None)
                r[f"{n}"] = v["ns_per_cell"] if v else None
            pivot.append(r)
    common.print_table(pivot, ["method", "formulation"] + [(f"{n}", f"{n}^2 ns") for n in sizes],
                       "ns per cell update, by size")

    payload = dict(benchmark=NAME, machine=m, settings=settings, rows=rows, pivot=pivot)
    res.write_json(payload)
    res.write_csv(rows)
    if not args.no_plots:
        fig, ax = res.figure()
        if fig is not None:
            for r in pivot:
                ys = [np.nan if r[f"{n}"] is None else r[f"{n}"] for n in sizes]
                ax.loglog([n * n for n in sizes], ys, "o-", label=f"{r['method']} {r['formulation']}",
                          color="k" if r["method"] == "floor" else None)
            ax.set_xlabel("cells (n^2)")
            ax.set_ylabel("ns per cell update")
            ax.set_title("sweep cost against the machine's floor")
            ax.legend(fontsize=6, ncol=2)
            res.save_figure(fig, f"{NAME}.png")
    res.report()
    return payload


if __name__ == "__main__":
    main()
