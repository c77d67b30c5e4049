"""Completeness of each formulation: stuck cells (reachable free cells, goal excluded, with no
strictly better 4-neighbour) on every map of ``maps/`` and ``../shared/maps/`` and on generated
perfect mazes, for goals spread over each map.

    python -m benchmarks.completeness [--quick] [--formulations extended,paper] [--goals 2] [--maps maze512-c]
"""

from __future__ import annotations

import pathlib
import time

import numpy as np

from . import common

SHARED = pathlib.Path(__file__).resolve().parents[2] / "shared" / "maps"


def maps(quick):
    import hpf_jax as hpf
    from hpf_jax import mapgen

    out = []
    for name in ["small64", "pocket64"] if quick else hpf.io.project_map_names():
        out.append((name, np.asarray(hpf.io.project_map(name))))
    if SHARED.is_dir():
        files = ["movingai/den312d.map"] if quick else [
            "authors/room1_330x270.png", "movingai/den312d.map", "movingai/lak303d.map",
            "movingai/8room_000.map", "movingai/32room_000.map", "movingai/maze512-16-0.map",
            "ros/tb3_sandbox.yaml", "ros/depot.yaml", "ros/willow-full.pgm"]
        for f in files:
            # a bare image by the grey threshold (willow's unknown grey as free: its largest
            # free region, as this benchmark has always measured it)
            kw = {"threshold": 0.5} if f.endswith(".pgm") else {}
            out.append((f, np.asarray(hpf.load_map(SHARED / f, **kw))))
    if not quick:
        # buildings of open rooms joined by doors: where KLU's pivoting fails (direct method)
        for seed in (0, 1):
            out.append((f"building512-s{seed}", np.asarray(mapgen.structured_room(512, 512, seed))))
    sizes = [64] if quick else [256, 512]
    for n in sizes:
        for corridor in (1, 2, 4):
            out.append((f"maze{n}-c{corridor}", mapgen.perfect_maze(n, n, corridor=corridor, wall=1, seed=n + corridor)))
    return out


def spread_goals(grid, k, seed=0):
    free = np.argwhere(~grid)
    rng = np.random.default_rng(seed)
    return [tuple(int(v) for v in free[i]) for i in rng.choice(len(free), size=min(k, len(free)), replace=False)]


def main(argv=None) -> dict:
    p = common.parser("completeness", __doc__.splitlines()[0], repeats=1)
    p.add_argument("--formulations", default="extended,paper")
    p.add_argument("--method", default="sor")
    p.add_argument("--goals", type=int, default=2)
    p.add_argument("--max-iters", type=int, default=200_000)
    p.add_argument("--maps", default=None, help="comma list of substrings: only the maps whose name holds one (e.g. maze512-c: the generated 512 mazes)")
    args = p.parse_args(argv)
    common.require_x64()
    import hpf_jax as hpf

    m = common.machine()
    forms = common.split_list(args.formulations)
    common.print_header("completeness", m, dict(formulations=forms, method=args.method, goals=args.goals))
    rows = []
    keep = common.split_list(args.maps)
    for name, grid in maps(args.quick):
        if keep and not any(k in name for k in keep):
            continue
        for goal in spread_goals(grid, 1 if args.quick else args.goals):
            for form in forms:
                common.progress(f"{name} {grid.shape} goal {goal}: {form}")
                t0 = time.perf_counter()
                sol = hpf.solve(grid, goal, method=args.method, formulation=form, max_iters=args.max_iters, throw=False)
                sol.potential.block_until_ready()
                reach = int(np.sum(np.asarray(sol.reachable))) - 1
                rows.append(dict(map=name, shape=f"{grid.shape[0]}x{grid.shape[1]}", goal=str(goal), formulation=form,
                                 reachable=reach, stuck=int(sol.stuck_cells), sweeps=int(sol.iterations),
                                 status=common.status_name(sol.status), seconds=time.perf_counter() - t0,
                                 min_log=float(np.min(np.asarray(sol.log_distance())[np.asarray(sol.reachable)]))))
                common.print_table(rows[-1:], list(rows[-1]))
    common.print_table(rows, list(rows[0]), title="all")
    res = common.Results("completeness", args.out)
    payload = dict(machine=m, rows=rows)
    return res.write_all(payload)


if __name__ == "__main__":
    main()
