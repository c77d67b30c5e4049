"""3D voxel worlds: the direct method's complete field against every 3D sweep method.

    python -m benchmarks.voxels [--quick] [--repeats 3] [--sizes 32,64] [--worlds building,forest,maze]
                                [--methods gs,sor,2-blsor,4-blsor,8-blsor] [--formulations flipped,extended]
                                [--max-iters 20000] [--omega 1.7]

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
    p.add_argument("--methods", default="gs,sor,2-blsor,4-blsor,8-blsor")
    p.add_argument("--formulations", default="flipped,extended")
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
            warm = dict(kw, max_iters=1)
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
                row["lu_nnz"] = int(direct.system_for(~grid).rows.shape[0])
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


if __name__ == "__main__":
    main()
