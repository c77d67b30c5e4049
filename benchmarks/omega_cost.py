"""What ``omega="auto"`` costs beside the sweeps it saves.

    python -m benchmarks.omega_cost [--quick] [--formulations extended,paper] [--methods sor,2-blsor,4-blsor]

Per map, goal, formulation and method, side by side in one process:

* the estimate alone (``solvers.omega.auto_omega``, warm median): its seconds and its products
  with the Jacobi operator (``Solution.omega_iterations``);
* the solve at omega = 1.85 and at ``omega="auto"`` (which includes the estimate), warm
  medians, with their sweeps, status and stuck cells.

Reported: the estimate in sweeps of the auto solve (estimate seconds over that solve's seconds
per sweep), the sweeps saved, and the headline ratio ``estimate / saved``: the estimate's
seconds over the seconds the auto solve saves against 1.85 (below 1: the estimate pays for
itself; negative: auto was slower).

Maps: the project's room1 and room2 (goal of the pair ``big_to_small_room``, a small room, and
its start, the biggest room) and, when ``../shared/maps/authors/`` is present, the first
author's 330x270 map with goal (60, 60). ``--quick``: small64, one goal.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import hpf_jax as hpf  # noqa: E402
from hpf_jax.io import load_map, project_map, project_pairs  # noqa: E402
from hpf_jax.solvers.omega import auto_omega  # noqa: E402

from . import common  # noqa: E402

NAME = "omega_cost"
AUTHORS_MAP = common.SHARED / "maps" / "authors" / "room1_330x270.png"
COLUMNS = [("map", "map"), ("goal", "goal"), ("formulation", "form"), ("method", "method"),
           ("omega_auto", "omega auto"), ("products", "products"), ("estimate_s", "estimate s"),
           ("sweeps_185", "sweeps 1.85"), ("sweeps_auto", "sweeps auto"), ("sweep_ratio", "1.85/auto"),
           ("seconds_185", "s 1.85"), ("seconds_auto", "s auto"),
           ("estimate_sweeps", "estimate in sweeps"), ("estimate_per_saved", "estimate / saved"),
           ("status_185", "status 1.85"), ("status_auto", "status auto"),
           ("stuck_185", "stuck 1.85"), ("stuck_auto", "stuck auto")]


def maps_for(quick):
    if quick:
        return [("small64", project_map("small64").grid, [project_pairs("small64")[0]["goal"]])]
    out = []
    for name in ("room1", "room2"):
        pair = {p["name"]: p for p in project_pairs(name)}["big_to_small_room"]
        out.append((name, project_map(name).grid, [pair["goal"], pair["start"]]))
    if AUTHORS_MAP.is_file():
        out.append(("authors_room1", load_map(AUTHORS_MAP).grid, [(60, 60)]))
    else:
        print(f"authors' map not found at {AUTHORS_MAP}: skipped (it lives in ../shared/maps/)")
    return out


def measure(grid, goal, method, form, repeats, max_iters):
    grid = np.asarray(grid, bool)
    relative = hpf.get_formulation(form).relative_change
    est = common.time_call(lambda: auto_omega(grid, goal, method, batched=False, relative=relative),
                           repeats=repeats)
    omega, products = est["result"]
    row = dict(omega_auto=float(omega), products=int(products), estimate_s=est["median_s"],
               estimate_compile_s=est["compile_s"])
    for key, w in (("185", 1.85), ("auto", "auto")):
        kw = dict(method=method, omega=w, formulation=form, throw=False)
        t = common.time_call(lambda: hpf.solve(grid, goal, max_iters=max_iters, **kw), repeats=repeats,
                             warmup=lambda: hpf.solve(grid, goal, max_iters=common.warm_iters(max_iters, method=method), **kw))
        sol = t["result"]
        row.update({f"sweeps_{key}": int(sol.iterations), f"seconds_{key}": t["median_s"],
                    f"status_{key}": common.status_name(sol.status), f"stuck_{key}": int(sol.stuck_cells)})
    per_sweep = (row["seconds_auto"] - row["estimate_s"]) / max(row["sweeps_auto"], 1)
    saved_s = row["seconds_185"] - (row["seconds_auto"] - row["estimate_s"])
    row.update(
        sweep_ratio=row["sweeps_185"] / max(row["sweeps_auto"], 1),
        estimate_sweeps=row["estimate_s"] / per_sweep if per_sweep > 0 else None,
        saved_s=saved_s,
        estimate_per_saved=row["estimate_s"] / saved_s if saved_s != 0 else None,
    )
    return row


def main(argv=None) -> dict:
    p = common.parser(NAME, "The cost of omega='auto' beside the sweeps it saves.", repeats=3)
    p.add_argument("--formulations", default="extended,paper", help="default extended,paper")
    p.add_argument("--methods", default="sor,2-blsor,4-blsor")
    p.add_argument("--max-iters", type=int, default=100_000)
    args = p.parse_args(argv)
    repeats = common.repeats_of(args)
    forms = common.split_list(args.formulations)
    methods = common.split_list(args.methods)
    for m in methods:
        if m not in hpf.METHODS or m == "gs":
            raise SystemExit(f"--methods: {m!r} is not one of sor, 2-blsor, 4-blsor (gs has no omega)")
    for f in forms:
        hpf.get_formulation(f)  # a clear error for a misspelt name
    m = common.machine()
    res = common.Results(NAME, args.out)
    settings = dict(formulations=forms, methods=methods, repeats=repeats, max_iters=args.max_iters, quick=args.quick)
    common.print_header(NAME, m, settings)
    rows = []
    for name, grid, goals in maps_for(args.quick):
        for goal in goals:
            goal = tuple(int(v) for v in goal)
            for form in forms:
                for method in methods:
                    common.progress(f"{name} goal {goal} {form} {method}")
                    row = dict(map=name, goal=str(goal), formulation=form, method=method)
                    row.update(measure(grid, goal, method, form, repeats, args.max_iters))
                    rows.append(row)
    common.print_table(rows, COLUMNS, title="omega='auto': the estimate against the sweeps it saves")
    payload = dict(benchmark=NAME, machine=m, settings=settings, rows=rows)
    return res.write_all(payload)


if __name__ == "__main__":
    main()
