"""Table I of the paper: sweeps and seconds of GS, SOR, 2-BLSOR and 4-BLSOR.

    python -m benchmarks.table1 [--quick] [--repeats 3] [--omega 1.85,auto]
                                [--formulations paper,flipped,log,extended] [--all-goals]

On the project's room1 and room2 and, when ``../shared/maps/authors/`` is present, the first
author's own 330x270 map, with several goals each, at the paper's omega = 1.85 and
tol = 1e-16 in the paper's formulation; then the same at ``omega="auto"`` and in every
formulation. Per solve it reports the sweeps to the stop (``iterations``), to the smallest
change (``best_iteration``), to the first change below 1e-14 (from ``Solution.history``:
docs/paper-notes.md: the paper's counts match a stop near 1e-14), the median seconds of the
whole solve at tol (warm; compile time apart), the seconds scaled to the 1e-14 stop
(median seconds x sweeps@1e-14 / iterations), and the stuck cells (reachable free cells
without a strictly better neighbour).

Why the stuck cells are shown: in the paper formulation a goal deep in a small room leaves
most of the field at exactly 1.0 (the potential falls below float64's resolution through the
doors), and Gauss-Seidel then stops early on a field that is mostly flat. Such a row says
nothing about convergence speed; the ``flat %`` column flags it, and the ratios are printed
beside the paper's only for rows where less than 1 % of the cells are stuck.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import hpf_jax as hpf  # noqa: E402
from hpf_jax.io import load_map, project_map, project_pairs  # noqa: E402

from . import common  # noqa: E402

NAME = "table1"
METHODS = ("gs", "sor", "2-blsor", "4-blsor")

#: Table I of the paper: (sweeps, seconds) per method.
PAPER = {
    "Room 1": {"gs": (50490, 173.59), "sor": (4609, 16.39), "2-blsor": (3519, 13.06), "4-blsor": (2361, 7.48)},
    "Room 2": {"gs": (19194, 59.40), "sor": (1696, 5.69), "2-blsor": (1287, 4.54), "4-blsor": (854, 2.44)},
}
AUTHORS_MAP = common.SHARED / "maps" / "authors" / "room1_330x270.png"
#: Goals on the authors' map (row, col), picked on the PNG: the two large left-hand rooms
#: (where a stop near 1e-14 matches the paper within 3 %) and two small right-hand rooms.
AUTHORS_GOALS = [
    ("left_top_room", (60, 60)),
    ("left_bottom_room", (200, 60)),
    ("right_top_small_room", (50, 300)),
    ("right_middle_small_room", (115, 315)),
]
#: Default goals on the project maps: the biggest room (the start of pair
#: ``big_to_small_room``), the goal of ``farthest`` and the small room of ``big_to_small_room``.
DEFAULT_PROJECT_GOALS = [("biggest_room", "big_to_small_room", "start"),
                         ("farthest", "farthest", "goal"),
                         ("small_room", "big_to_small_room", "goal")]
FLAT_LIMIT = 0.01  # rows with more stuck cells than this share are not compared with the paper


def project_goals(name: str, all_goals: bool):
    pairs = {p["name"]: p for p in project_pairs(name)}
    if all_goals:
        out = [(f"{n}.goal", p["goal"]) for n, p in pairs.items()]
        out.insert(0, ("biggest_room", pairs["big_to_small_room"]["start"]))
        return out
    return [(label, pairs[pair][end]) for label, pair, end in DEFAULT_PROJECT_GOALS if pair in pairs]


def maps_for(args):
    """[(map name, grid, [(goal name, (r, c))], paper room)]."""
    if args.quick:
        pairs = project_pairs("small64")
        return [("small64", project_map("small64").grid,
                 [(p["name"] + ".goal", p["goal"]) for p in pairs][: args.goals or 1], "Room 2")]
    out = []
    for name, room in (("room1", "Room 1"), ("room2", "Room 2")):
        goals = project_goals(name, args.all_goals)
        out.append((name, project_map(name).grid, goals[: args.goals] if args.goals else goals, room))
    if AUTHORS_MAP.is_file():
        goals = AUTHORS_GOALS[: args.goals] if args.goals else AUTHORS_GOALS
        out.append(("authors_room1", load_map(AUTHORS_MAP).grid, goals, "Room 1"))
    else:
        print(f"authors' map not found at {AUTHORS_MAP}: skipped (it lives in ../shared/maps/)")
    return out


def run_one(grid, goal, method, omega, form, args, repeats):
    kw = dict(method=method, omega=None if method == "gs" else omega, tol=args.tol,
              formulation=form, patience=args.patience, history=args.max_iters, throw=False)
    t = common.time_call(lambda: hpf.solve(grid, goal, max_iters=args.max_iters, **kw),
                         repeats=repeats, warmup=lambda: hpf.solve(grid, goal, max_iters=1, **kw))
    sol = t["result"]
    its = int(sol.iterations)
    s14 = common.first_below(sol.history, 1e-14)
    reach = int(np.sum(np.asarray(sol.reachable) & ~np.asarray(sol.occupied))) - 1
    stuck = int(sol.stuck_cells)
    return dict(
        omega_used=float(sol.omega), omega_iterations=int(sol.omega_iterations),
        iterations=its, best_iteration=int(sol.best_iteration), sweeps_1e14=s14,
        best_change=float(sol.best_change), status=common.status_name(sol.status),
        stuck_cells=stuck, reachable_cells=reach, flat_pct=100.0 * stuck / max(reach, 1),
        seconds=t["median_s"], seconds_min=t["min_s"], seconds_max=t["max_s"],
        seconds_1e14=(t["median_s"] * s14 / its) if (s14 and its) else None,
        compile_s=t["compile_s"], ms_per_sweep=1e3 * t["median_s"] / max(its, 1),
    ), np.asarray(sol.history)


def ratios(group: list[dict], paper_room: str) -> list[dict]:
    by = {r["method"]: r for r in group}
    paper = PAPER[paper_room]
    out = []
    for num, den in (("sor", "gs"), ("2-blsor", "sor"), ("4-blsor", "sor")):
        if num not in by or den not in by:
            continue
        a, b = by[num], by[den]
        row = dict(ratio=f"{num}/{den}")
        for key in ("sweeps_1e14", "seconds_1e14", "iterations", "seconds"):
            x, y = a.get(key), b.get(key)
            row[key] = (x / y) if (x and y) else None
        row["paper_sweeps"] = paper[num][0] / paper[den][0]
        row["paper_seconds"] = paper[num][1] / paper[den][1]
        row["comparable"] = a["flat_pct"] < 100 * FLAT_LIMIT and b["flat_pct"] < 100 * FLAT_LIMIT
        out.append(row)
    return out


COLUMNS = [("method", "method"), ("omega_used", "omega"), ("iterations", "sweeps"),
           ("best_iteration", "best@"), ("sweeps_1e14", "sw@1e-14"), ("paper_sweeps", "paper sw"),
           ("seconds", "s (median)"), ("seconds_1e14", "s@1e-14"), ("paper_seconds", "paper s"),
           ("compile_s", "compile s"), ("status", "status"), ("stuck_cells", "stuck"),
           ("flat_pct", "flat %")]
RATIO_COLUMNS = [("ratio", "ratio"), ("sweeps_1e14", "sw@1e-14"), ("paper_sweeps", "paper sw"),
                 ("seconds_1e14", "s@1e-14"), ("paper_seconds", "paper s"),
                 ("iterations", "sweeps@tol"), ("seconds", "s@tol"), ("comparable", "comparable")]


def main(argv=None) -> dict:
    p = common.parser(NAME, "Table I of the paper: GS, SOR, 2-BLSOR, 4-BLSOR on rooms 1 and 2.", repeats=3)
    p.add_argument("--omega", default="1.85,auto", help="comma list of omegas, numbers or 'auto' (default 1.85,auto)")
    p.add_argument("--formulations", default=None, help="comma list (default: all of hpf.FORMULATIONS; paper only with --quick)")
    p.add_argument("--methods", default=",".join(METHODS))
    p.add_argument("--tol", type=float, default=1e-16)
    p.add_argument("--max-iters", type=int, default=None, help="default 200000 (20000 with --quick)")
    p.add_argument("--patience", type=int, default=200)
    p.add_argument("--goals", type=int, default=None, help="at most this many goals per map")
    p.add_argument("--all-goals", action="store_true", help="every goal of maps/pairs.json (project maps)")
    args = p.parse_args(argv)
    repeats = common.repeats_of(args)
    args.max_iters = args.max_iters or (20_000 if args.quick else 200_000)
    forms = common.split_list(args.formulations) or (["paper"] if args.quick else list(hpf.FORMULATIONS))
    omegas = [common.omega_arg(o) for o in common.split_list(args.omega)]
    methods = common.split_list(args.methods)
    m = common.machine()
    settings = dict(tol=args.tol, max_iters=args.max_iters, patience=args.patience, repeats=repeats,
                    omegas=omegas, formulations=forms, methods=methods, quick=args.quick)
    common.print_header(NAME, m, settings)
    res = common.Results(NAME, args.out)

    rows, ratio_rows, histories = [], [], {}
    cache = {}  # gs does not depend on omega: solve it once per (map, goal, formulation)
    for map_name, grid, goals, room in maps_for(args):
        for goal_name, goal in goals:
            for form in forms:
                for omega in omegas:
                    group = []
                    for method in methods:
                        key = (map_name, goal_name, form, "gs" if method == "gs" else (method, omega))
                        if key not in cache:
                            common.progress(f"{map_name} goal {goal_name} {tuple(goal)}: {method}, {form}, omega {omega}")
                            cache[key] = run_one(grid, goal, method, omega, form, args, repeats)
                        figures, hist = cache[key]
                        row = dict(map=map_name, goal_name=goal_name, goal=list(goal), formulation=form,
                                   omega=str(omega), method=method, paper_room=room,
                                   paper_sweeps=PAPER[room][method][0], paper_seconds=PAPER[room][method][1],
                                   **figures)
                        group.append(row)
                        if form == "paper" and omega == omegas[0]:
                            histories[(map_name, goal_name, method)] = hist
                    rows.extend(group)
                    title = (f"{map_name} ({grid.shape[0]}x{grid.shape[1]}), goal {goal_name} {tuple(goal)}, "
                             f"formulation {form}, omega {omega}, tol {args.tol:g} (paper: {room})")
                    common.print_table(group, COLUMNS, title)
                    rr = ratios(group, room)
                    for r in rr:
                        r.update(map=map_name, goal_name=goal_name, formulation=form, omega=str(omega))
                    if rr:
                        common.print_table(rr, RATIO_COLUMNS, "  ratios (ours beside the paper's Table I):")
                        if not all(r["comparable"] for r in rr):
                            print(f"  note: over {100 * FLAT_LIMIT:g} % of the reachable cells are stuck (a flat "
                                  "field): these counts are not a convergence comparison.\n")
                    ratio_rows.extend(rr)

    comparable = [r for r in ratio_rows if r["comparable"]]
    if comparable:
        summary = []
        for key in dict.fromkeys((r["formulation"], r["omega"], r["ratio"]) for r in comparable):
            sel = [r for r in comparable if (r["formulation"], r["omega"], r["ratio"]) == key]
            vals = [r["sweeps_1e14"] for r in sel if r["sweeps_1e14"]]
            secs = [r["seconds_1e14"] for r in sel if r["seconds_1e14"]]
            summary.append(dict(formulation=key[0], omega=key[1], ratio=key[2], n=len(sel),
                                sweeps_1e14=float(np.median(vals)) if vals else None,
                                paper_sweeps=sel[0]["paper_sweeps"],
                                seconds_1e14=float(np.median(secs)) if secs else None,
                                paper_seconds=sel[0]["paper_seconds"]))
        common.print_table(summary, ["formulation", "omega", "ratio", ("n", "rows"), ("sweeps_1e14", "median sw@1e-14"),
                                     ("paper_sweeps", "paper sw"), ("seconds_1e14", "median s@1e-14"),
                                     ("paper_seconds", "paper s")],
                           "Summary over comparable rows (median of the ratios; paper ratios from Room 1 or 2 as mapped)")
    else:
        summary = []

    payload = dict(benchmark=NAME, machine=m, settings=settings, paper=PAPER, rows=rows,
                   ratios=ratio_rows, summary=summary)
    res.write_json(payload)
    res.write_csv(rows)
    res.write_csv(ratio_rows, f"{NAME}_ratios.csv")
    if not args.no_plots:
        _plots(res, rows, histories, omegas[0] if omegas else None)
    res.report()
    return payload


def _plots(res, rows, histories, omega0):
    sel = [r for r in rows if r["formulation"] == "paper" and r["omega"] == str(omega0)]
    if sel:
        fig, ax = res.figure()
        if fig is not None:
            labels = list(dict.fromkeys(f"{r['map']}\n{r['goal_name']}" for r in sel))
            x = np.arange(len(labels))
            for i, meth in enumerate(METHODS):
                vals = [next((r["sweeps_1e14"] or np.nan for r in sel if f"{r['map']}\n{r['goal_name']}" == lab
                              and r["method"] == meth), np.nan) for lab in labels]
                ax.bar(x + (i - 1.5) * 0.2, vals, 0.2, label=meth)
            for meth in METHODS:
                for room, ls in (("Room 1", "--"), ("Room 2", ":")):
                    ax.axhline(PAPER[room][meth][0], color="grey", ls=ls, lw=0.6)
            ax.set_yscale("log")
            ax.set_xticks(x, labels, fontsize=6, rotation=30)
            ax.set_ylabel("sweeps to change < 1e-14")
            ax.set_title(f"Table I, paper formulation, omega {omega0} (grey: the paper's counts)")
            ax.legend(fontsize=7)
            res.save_figure(fig, f"{NAME}_sweeps.png")
    for (map_name, goal_name) in dict.fromkeys((k[0], k[1]) for k in histories):
        fig, ax = res.figure()
        if fig is None:
            return
        for meth in METHODS:
            h = histories.get((map_name, goal_name, meth))
            if h is None:
                continue
            h = h[np.isfinite(h)]
            ax.semilogy(np.arange(1, len(h) + 1), np.maximum(h, 1e-18), label=meth, lw=0.8)
        ax.axhline(1e-14, color="grey", ls="--", lw=0.6)
        ax.set_xscale("log")
        ax.set_xlabel("sweep")
        ax.set_ylabel("max-norm change (0 drawn at 1e-18)")
        ax.set_title(f"{map_name}, goal {goal_name}: paper formulation, omega {omega0}")
        ax.legend(fontsize=7)
        res.save_figure(fig, f"{NAME}_history_{map_name}_{goal_name}.png")
        break  # one history plot per map is enough


if __name__ == "__main__":
    main()
