"""3D voxel worlds: the direct method's complete field against every 3D sweep method.

    python -m benchmarks.voxels [--quick] [--repeats 3] [--sizes 32,64] [--worlds building,forest,maze]
                                [--methods gs,sor,2-blsor,4-blsor,8-blsor,4-blsor-inline,8-blsor-inline]
                                [--formulations flipped,extended]
                                [--max-iters 20000] [--omega 1.7] [--batch 8]

Per generated world of n^3 voxels (``hpf_jax.voxels.worlds``; the maze on the odd size below
n), goal the first free voxel (a corner), start the last: the direct method in the "extended"
form (complete, log psi), point SOR in the "flipped" and "paper" forms (incomplete where psi
underflows or the field rounds flat: their stuck voxels shown). Each solve warm (compiled
apart), blocked until ready, the median of ``--repeats``; all in one process. Each sweep
method (``--methods``: the red-black point sweeps and the block methods of pairs, squares and
cubes) runs in each of ``--formulations`` ("extended": complete, log psi; "flipped" and
"paper": incomplete where psi underflows or the field rounds flat); ``ms_per_sweep`` is its
seconds over its sweeps. ``lu_nnz``: the
system's nonzeros (the LU's fill is not exposed by klujax), ``rss_mb``: the process's peak
resident memory after the direct solves of that world.

``--batch B`` (B > 0): instead, per size, B generated buildings (seeds 0 .. B-1, each its own
goal) solved by the first of ``--methods`` in the first of ``--formulations``: as one batch
(``voxels.solve(..., batch=True)``, one grid at a time on the CPU), as one vmapped
loop over all B (the accelerator's way: every grid swept until the slowest stops) and one by
one, in the same process, with the ratios to one by one and whether the results are equal.
"""

from __future__ import annotations

import resource

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from . import common  # noqa: E402


def worlds(sizes, names):
    from hpf_jax import voxels

    for n in sizes:
        for name in names:
            if name == "building":
                yield f"building{n}", voxels.worlds.building(n, n, n, seed=0)
            elif name == "forest":
                yield f"forest{n}", voxels.worlds.forest(n, n, n, seed=0)
            elif name == "maze":
                m = n - 1 + n % 2
                yield f"maze{m}", voxels.worlds.maze(m, m, m, seed=0)


def main(argv=None) -> dict:
    p = common.parser("voxels", __doc__.splitlines()[0], repeats=3)
    p.add_argument("--sizes", default="32,64")
    p.add_argument("--worlds", default="building,forest,maze")
    p.add_argument("--max-iters", type=int, default=20_000)
    p.add_argument("--omega", type=float, default=1.7)
    p.add_argument("--methods", default="gs,sor,2-blsor,4-blsor,8-blsor,4-blsor-inline,8-blsor-inline")
    p.add_argument("--formulations", default="flipped,extended")
    p.add_argument("--batch", type=int, default=0, help="time a batch of B buildings per size instead")
    p.add_argument("--skip-direct", action="store_true",
                   help="no direct solve (the 64^3 forest's factorization runs for minutes)")
    args = p.parse_args(argv)
    common.require_x64()
    from hpf_jax import voxels
    from hpf_jax.solvers import direct

    sizes = [16] if args.quick else [int(s) for s in common.split_list(args.sizes)]
    methods = ["sor"] if args.quick else common.split_list(args.methods)
    forms = ["flipped"] if args.quick else common.split_list(args.formulations)
    repeats = common.repeats_of(args)
    m = common.machine()
    common.print_header("voxels", m, dict(sizes=sizes, omega=args.omega, max_iters=args.max_iters,
                                          methods=methods, formulations=forms))
    if args.batch > 0:
        rows = batch_rows(sizes, args.batch, methods[0], forms[0], args.omega, args.max_iters, repeats)
        common.print_table(rows, list(rows[0]), title="batches")
        res = common.Results("voxels", args.out)
        payload = dict(benchmark="voxels", machine=m, settings=dict(sizes=sizes, repeats=repeats, batch=args.batch,
                       method=methods[0], formulation=forms[0], omega=args.omega), rows=rows)
        return res.write_all(payload)
    rows = []
    for name, grid in worlds(sizes, common.split_list(args.worlds)):
        free = np.argwhere(~grid)
        goal, start = tuple(int(v) for v in free[0]), tuple(int(v) for v in free[-1])
        runs = [] if args.skip_direct else [("direct", "extended", {})]
        runs += [
            (meth, form, dict(omega=None if meth == "gs" else args.omega, max_iters=args.max_iters))
            for meth in methods for form in forms]
        for method, form, kw in runs:
            common.progress(f"{name} {grid.shape} {method} {form}")
            kw = dict(kw, method=method, formulation=form, throw=False)
            warm = dict(kw, max_iters=common.warm_iters(kw.get("max_iters", 200_000), method=method))
            r = common.time_call(lambda: voxels.solve(grid, goal, **kw), repeats=repeats,
                                 warmup=lambda: voxels.solve(grid, goal, **warm))
            sol = r["result"]
            path = voxels.trace(sol, start, connectivity=26)
            row = dict(world=name, voxels=int(grid.size), free=len(free), method=method, formulation=form,
                       status=common.status_name(sol.status), iterations=int(sol.iterations),
                       stuck=int(sol.stuck_cells), seconds=r["median_s"], compile_s=r["compile_s"],
                       path=path.status.name, path_steps=path.steps)
            if method != "direct":
                row["best_iteration"] = int(sol.best_iteration)
                row["ms_per_sweep"] = 1e3 * r["median_s"] / max(int(sol.iterations), 1)
            if method == "direct":
                row["lu_nnz"] = direct.pattern_size(direct.system_for(~grid), grid.shape)[1]
                row["rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
                row["min_log_psi"] = float(np.min(np.asarray(sol.potential)[np.asarray(sol.reachable)]))
            rows.append(row)
            common.print_table(rows[-1:], list(rows[-1]))
        # the ratio the issue asks for: the fastest complete field
        mine = [r for r in rows if r["world"] == name]
        d = next((r for r in mine if r["method"] == "direct"), None)
        for r in mine:
            if d is not None:
                r["seconds_over_direct"] = r["seconds"] / d["seconds"]
    common.print_table(rows, list(dict.fromkeys(k for r in rows for k in r)), title="all")
    res = common.Results("voxels", args.out)
    payload = dict(benchmark="voxels", machine=m, settings=dict(sizes=sizes, repeats=repeats, omega=args.omega,
                   max_iters=args.max_iters, methods=methods, formulations=forms), rows=rows)
    return res.write_all(payload)


def batch_rows(sizes, b, method, form, omega, max_iters, repeats):
    """A batch of ``b`` buildings per size against one vmapped loop and one by one."""
    from hpf_jax import _batch, voxels

    rows = []
    for n in sizes:
        grids = np.stack([voxels.worlds.building(n, n, n, seed=i) for i in range(b)])
        goals = np.stack([np.argwhere(~g)[0] for g in grids])
        kw = dict(method=method, formulation=form, omega=None if method == "gs" else omega, max_iters=max_iters,
                  throw=False)
        common.progress(f"batch of {b} buildings {n}^3, {method} {form}")
        t = common.time_call(lambda: voxels.solve(grids, goals, batch=True, **kw), repeats=repeats,
                             warmup=lambda: voxels.solve(grids, goals, batch=True, **dict(kw, max_iters=common.warm_iters(max_iters, method=method))))
        sol = t["result"]
        with common.one_loop():
            tw = common.time_call(lambda: voxels.solve(grids, goals, batch=True, **kw), repeats=repeats,
                                  warmup=lambda: voxels.solve(grids, goals, batch=True, **dict(kw, max_iters=common.warm_iters(max_iters, method=method))))
        alone, same = 0.0, True
        for i in range(b):
            ti = common.time_call(lambda: voxels.solve(grids[i], goals[i], **kw), repeats=repeats,
                                  warmup=(lambda: voxels.solve(grids[i], goals[i], **dict(kw, max_iters=common.warm_iters(max_iters, method=method))))
                                  if i == 0 else None)
            alone += ti["median_s"]
            one = ti["result"]
            for other in (sol, tw["result"]):
                same &= bool(np.array_equal(np.asarray(other.potential[i]), np.asarray(one.potential))
                             and int(other.iterations[i]) == int(one.iterations))
        its = np.asarray(sol.iterations)
        rows.append(dict(size=n, batch=b, method=method, formulation=form,
                         width=_batch.default_width(b),
                         sweeps_min=int(its.min()), sweeps_max=int(its.max()), batch_s=t["median_s"],
                         one_loop_s=tw["median_s"], one_by_one_s=alone, batch_over_one_by_one=t["median_s"] / alone,
                         one_loop_over_one_by_one=tw["median_s"] / alone, equal=same,
                         compile_s=t["compile_s"]))
        common.print_table(rows[-1:], list(rows[-1]))
    return rows


if __name__ == "__main__":
    main()
