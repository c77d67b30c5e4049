"""The direct method's complete field against the extended-form SOR sweeps and against one
plain sparse solve of the same (incomplete) linear system, side by side in one process.

    python -m benchmarks.direct [--quick] [--repeats 3] [--maps room1,maze512-c1] [--no-iterative]

Per map, one goal (the farthest pair of ``maps/pairs.json`` on the project maps, a free cell
of the largest component elsewhere):

* ``direct``: ``hpf.solve(method="direct", formulation="extended")``, the complete field that
  ``hpf.plan`` computes by default on the CPU (warm, median of repeats; compile apart);
* ``spsolve``: ``scipy.sparse.linalg.spsolve`` of the flipped system (walls 0, goal 1) on the
  free cells: one linear solve, incomplete wherever psi underflows (its stuck cells counted);
* ``sor``: ``hpf.solve(method="sor", formulation="extended")`` at the default omega, warm, one
  run (it takes seconds to minutes); its field is the reference the direct field is checked
  against (``agree``: max over reachable cells of |u_direct - u_sor| / max(1, |u_sor|), u =
  log psi).

Ratios: ``sor/direct`` (how much faster the direct field is), ``direct/spsolve``.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import pathlib  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from . import common  # noqa: E402

NAME = "direct"
SHARED = pathlib.Path(__file__).resolve().parents[2] / "shared" / "maps"
SHARED_FILES = ["authors/room1_330x270.png", "movingai/den312d.map", "movingai/lak303d.map",
                "movingai/8room_000.map", "movingai/32room_000.map", "movingai/maze512-16-0.map",
                "ros/tb3_sandbox.yaml", "ros/depot.yaml", "ros/willow-full.pgm"]


def maps(quick):
    import hpf_jax as hpf
    from hpf_jax import mapgen

    out = []
    names = ["small64"] if quick else ["room1", "room2"]
    for name in names:
        pairs = hpf.io.project_pairs(name)
        goal = next((p["goal"] for p in pairs if p["name"] == "farthest"), pairs[0]["goal"])
        out.append((name, np.asarray(hpf.io.project_map(name).grid), tuple(goal)))
    if SHARED.is_dir() and not quick:
        for f in SHARED_FILES:
            # a bare image by the grey threshold (willow's unknown grey as free, as measured before)
            kw = {"threshold": 0.5} if f.endswith(".pgm") else {}
            grid = np.asarray(hpf.load_map(SHARED / f, **kw).grid)
            out.append((f, grid, central_goal(grid)))
    if not quick:
        # open rooms joined by doors, goal in a corner: KLU pivots off the diagonal in a round
        g = np.asarray(mapgen.structured_room(512, 512, 0))
        out.append(("building512-s0", g, (2, 2)))
    sizes = [64] if quick else [512]
    for n in sizes:
        for corridor in ((1,) if quick else (1, 2)):
            g = mapgen.perfect_maze(n, n, corridor=corridor, wall=1, seed=n + corridor)
            out.append((f"maze{n}-c{corridor}", g, tuple(int(v) for v in np.argwhere(~g)[0])))
    return out


def central_goal(grid):
    """The free cell of the largest 4-connected component nearest to the map's centre."""
    from hpf_jax import mapgen

    labels, _ = mapgen.connected_components(~grid)
    sizes = np.bincount(labels[labels >= 0].ravel())
    cells = np.argwhere(labels == int(np.argmax(sizes)))
    centre = np.array(grid.shape) / 2
    return tuple(int(v) for v in cells[np.argmin(np.sum((cells - centre) ** 2, axis=1))])


def spsolve_field(grid, goal):
    """(seconds for one spsolve, psi on the grid) of the flipped system on the free cells."""
    import scipy.sparse.linalg as spla

    from .peers import assemble, to_grid

    a, b, idx, values = assemble(grid, goal, 0.0, 1.0)
    a = a.tocsc()
    t0 = time.perf_counter()
    x = spla.spsolve(a, b)
    return time.perf_counter() - t0, to_grid(x, idx, values)


def many_goals(name, repeats):
    """The goals of a project map's pairs: one batched direct solve against the same goals one
    by one. The batch shares one symbolic analysis (one pattern: the map's free cells); each
    goal needs its own numeric factorizations, since the rescaling depends on its field."""
    import hpf_jax as hpf

    grid = np.asarray(hpf.io.project_map(name).grid)
    goals = np.array(list(dict.fromkeys(tuple(p["goal"]) for p in hpf.io.project_pairs(name))))
    kw = dict(method="direct", formulation="extended", throw=False)
    batch = common.time_call(lambda: hpf.solve(np.stack([grid] * len(goals)), goals, **kw), repeats=repeats)
    alone = common.time_call(lambda: [hpf.solve(grid, tuple(g), **kw) for g in goals], repeats=repeats)
    return [dict(map=name, goals=len(goals), batch_s=batch["median_s"], one_by_one_s=alone["median_s"],
                 batch_per_goal_s=batch["median_s"] / len(goals),
                 factorizations=int(np.sum(np.asarray(batch["result"].iterations))))]


def main(argv=None) -> dict:
    p = common.parser(NAME, __doc__.splitlines()[0])
    p.add_argument("--maps", default=None, help="comma list of substrings: only maps whose name holds one")
    p.add_argument("--no-iterative", action="store_true", help="skip the extended-form SOR solves")
    args = p.parse_args(argv)
    common.require_x64()
    import hpf_jax as hpf

    repeats = common.repeats_of(args)
    m = common.machine()
    common.print_header(NAME, m, dict(repeats=repeats, iterative=not args.no_iterative))
    keep = common.split_list(args.maps)
    rows = []
    for name, grid, goal in maps(args.quick):
        if keep and not any(k in name for k in keep):
            continue
        common.progress(f"{name} {grid.shape} goal {goal}")
        kw = dict(method="direct", formulation="extended", throw=False)
        d = common.time_call(lambda: hpf.solve(grid, goal, **kw), repeats=repeats)
        sol = d["result"]
        reach = np.asarray(sol.reachable)
        sp_times, psi = [], None
        for _ in range(repeats):
            t, psi = spsolve_field(grid, goal)
            sp_times.append(t)
        sp_s = float(np.median(sp_times))
        sp_stuck = common.stuck_cells(psi, grid, reach, goal, descend=False)
        row = dict(map=name, shape=f"{grid.shape[0]}x{grid.shape[1]}", goal=str(goal),
                   free=int((~grid).sum()), reachable=int(reach.sum()),
                   factorizations=int(sol.iterations), status=common.status_name(sol.status),
                   stuck=int(sol.stuck_cells), min_log_psi=float(np.min(np.asarray(sol.potential)[reach])),
                   direct_s=d["median_s"], direct_compile_s=d["compile_s"],
                   spsolve_s=sp_s, spsolve_stuck=sp_stuck, direct_over_spsolve=d["median_s"] / sp_s)
        if not args.no_iterative:
            warm = dict(method="sor", formulation="extended", throw=False, max_iters=common.warm_iters())
            common.timed(lambda: hpf.solve(grid, goal, **warm))
            t_it, it = common.timed(lambda: hpf.solve(grid, goal, method="sor", formulation="extended",
                                                      throw=False))
            u, v = np.asarray(sol.potential)[reach], np.asarray(it.potential)[reach]
            row.update(sor_s=t_it, sor_sweeps=int(it.iterations), sor_status=common.status_name(it.status),
                       sor_stuck=int(it.stuck_cells), sor_over_direct=t_it / d["median_s"],
                       agree=float(np.max(np.abs(u - v) / np.maximum(1.0, np.abs(v)))))
        rows.append(row)
        common.print_table(rows[-1:], list(rows[-1]))
    common.print_table(rows, list(rows[0]) if rows else [], title="all")
    many = many_goals("small64" if args.quick else "room1", repeats)
    common.print_table(many, list(many[0]), title="many goals on one map: one batch against solves one by one")
    res = common.Results(NAME, args.out)
    payload = dict(benchmark=NAME, machine=m, settings=dict(repeats=repeats), rows=rows, many_goals=many)
    return res.write_all(payload)


if __name__ == "__main__":
    main()
