"""Do the block methods beat SOR in time? Seconds and sweeps of SOR, the paper's 2-BLSOR and
4-BLSOR, and the full-block sweeps "2-blsor-full" and "4-blsor-full" (every group a block,
no point pass), with the ratios to SOR beside the paper's Table I (0.80 and 0.46).

    python -m benchmarks.block_time [--quick] [--repeats 3] [--formulations paper,extended]
                                    [--omega 1.85] [--tol 1e-14] [--no-passes]
                                    [--maps room1,room2,authors_room1]

Maps (``--maps``): the project's room1 (goal at its centre, (135, 165), the README's Table I
example) and, when ``../shared/maps/authors/room1_330x270.png`` is present (skipped with a
message otherwise), the first author's room with goal (40, 40); ``room2`` (goal (147, 145),
the free cell nearest its centre) on request. Each solve is warm (compiled apart by a
``common.warm_iters`` call), blocked until ready, the median of ``--repeats``; all methods of a map
run side by side in this process. In the relative forms the solve at tol 1e-14 ends at the
rounding floor, ``patience`` sweeps after its smallest change; ``s@best`` scales the seconds
to that sweep (median x best_iteration / iterations), the fairer figure there.

``--passes`` (default on; off with ``--no-passes``): what a sweep is made of, on the first map
in the paper form, as ms per sweep from a jitted ``fori_loop`` of N sweeps without the stopping
test, run as the solver runs them (framed sub-lattices, two sweeps a loop iteration;
(t(N) - t(0)) / N): SOR's sweep, the paper's group passes alone, with their dense
masked point pass (the paper's sweep), with a compact point pass instead (a gather / scatter
of the ungrouped cells only, a prototype kept here to measure that alternative), and the
full-block sweep. The stopping test's share is the solve's ms per sweep minus the loop's.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import hpf_jax as hpf  # noqa: E402
from hpf_jax import formulations  # noqa: E402
from hpf_jax.io import load_map, project_map, project_pairs  # noqa: E402
from hpf_jax.solvers import core, lattice, methods, stencil, table  # noqa: E402
from hpf_jax.solvers.lattice import T  # noqa: E402

from . import common  # noqa: E402

NAME = "block_time"
METHODS = ("sor", "2-blsor", "4-blsor", "2-blsor-full", "4-blsor-full")
#: Table I's time ratios to SOR (Room 1: 13.06 / 16.39 and 7.48 / 16.39 s; sweeps 3519 / 4609
#: and 2361 / 4609); a full-block method is set beside its own shape's figure.
PAPER_SECONDS = {"2-blsor": 13.06 / 16.39, "4-blsor": 7.48 / 16.39}
PAPER_SWEEPS = {"2-blsor": 3519 / 4609, "4-blsor": 2361 / 4609}
AUTHORS_MAP = common.SHARED / "maps" / "authors" / "room1_330x270.png"
AUTHORS_GOAL = (40, 40)
ROOM1_GOAL = (135, 165)
#: The project's rooms by name, each with its goal: room1's centre, and room2's free cell
#: nearest its centre (145, 145).
PROJECT_GOALS = {"room1": ROOM1_GOAL, "room2": (147, 145)}
#: Rows with more stuck cells than this share of the reachable ones are a flat field, not a
#: convergence comparison (as in ``benchmarks.table1``).
FLAT_LIMIT = 0.01


def maps_for(args):
    """[(name, grid, goal)] of ``--maps`` (room1 and the authors' room by default)."""
    if args.quick:
        return [("small64", project_map("small64").grid, tuple(project_pairs("small64")[0]["goal"]))]
    names = common.split_list(args.maps) or ["room1", "authors_room1"]
    out = []
    for name in names:
        if name in PROJECT_GOALS:
            out.append((name, project_map(name).grid, PROJECT_GOALS[name]))
        elif name != "authors_room1":
            raise SystemExit(f"unknown map {name!r}: choose from {', '.join([*PROJECT_GOALS, 'authors_room1'])}")
        elif AUTHORS_MAP.is_file():
            out.append(("authors_room1", load_map(AUTHORS_MAP).grid, AUTHORS_GOAL))
        else:
            print(f"authors' map not found at {AUTHORS_MAP}: skipped (it lives in ../shared/maps/)")
    return out


def interleaved(calls: dict, repeats: int) -> dict:
    """Warm medians of several calls timed in turns: ``calls`` maps a name to (fn, warmup);
    each warmup (a short solve, ``common.warm_iters``: the same compiled code) runs twice first, and
    ``compile_s`` is the first time minus the second. Then ``repeats`` rounds time every fn
    once each, so a slow spell of this shared machine hits all of them alike."""
    compile_s = {}
    for name, (fn, warm) in calls.items():
        first, _ = common.timed(warm)
        second, _ = common.timed(warm)
        compile_s[name] = max(first - second, 0.0)
    times, results = {name: [] for name in calls}, {}
    for _ in range(max(int(repeats), 1)):
        for name, (fn, _) in calls.items():
            t, results[name] = common.timed(fn)
            times[name].append(t)
    return {name: dict(median_s=float(np.median(ts)), min_s=min(ts), max_s=max(ts), times_s=ts,
                       compile_s=compile_s[name], result=results[name]) for name, ts in times.items()}


def solve_calls(grid, goal, methods_, form, args):
    calls = {}
    for method in methods_:
        kw = dict(method=method, omega=args.omega, tol=args.tol, formulation=form, patience=args.patience,
                  throw=False)
        calls[method] = (lambda kw=kw: hpf.solve(grid, goal, max_iters=args.max_iters, **kw),
                         lambda kw=kw: hpf.solve(grid, goal, max_iters=common.warm_iters(args.max_iters), **kw))
    return calls


def figures(t):
    sol = t["result"]
    its, best = int(sol.iterations), int(sol.best_iteration)
    reach = int(np.sum(np.asarray(sol.reachable) & ~np.asarray(sol.occupied))) - 1
    stuck = int(sol.stuck_cells)
    return dict(iterations=its, best_iteration=best, status=common.status_name(sol.status),
                best_change=float(sol.best_change), stuck_cells=stuck, flat_pct=100.0 * stuck / max(reach, 1),
                seconds=t["median_s"], seconds_min=t["min_s"], seconds_max=t["max_s"], times_s=t["times_s"],
                seconds_best=t["median_s"] * best / its if its else None,
                ms_per_sweep=1e3 * t["median_s"] / max(its, 1), compile_s=t["compile_s"])


def ratio_rows(group):
    by = {r["method"]: r for r in group}
    sor = by.get("sor")
    out = []
    for m in METHODS[1:]:
        if m not in by or sor is None:
            continue
        r = by[m]
        shape = m.replace("-full", "")
        row = dict(ratio=f"{m}/sor", sweeps=r["iterations"] / sor["iterations"],
                   seconds=r["seconds"] / sor["seconds"],
                   seconds_best=(r["seconds_best"] / sor["seconds_best"]) if sor["seconds_best"] else None,
                   paper_sweeps=PAPER_SWEEPS[shape], paper_seconds=PAPER_SECONDS[shape])
        if m.endswith("-full") and shape in by:
            row["sweeps_vs_paper_algorithm"] = r["iterations"] / by[shape]["iterations"]
            row["best_vs_paper_algorithm"] = r["best_iteration"] / by[shape]["best_iteration"]
        row["comparable"] = r["flat_pct"] < 100 * FLAT_LIMIT and sor["flat_pct"] < 100 * FLAT_LIMIT
        out.append(row)
    return out


COLUMNS = [("method", "method"), ("iterations", "sweeps"), ("best_iteration", "best@"), ("status", "status"),
           ("seconds", "s (median)"), ("seconds_best", "s@best"), ("ms_per_sweep", "ms/sweep"),
           ("compile_s", "compile s"), ("stuck_cells", "stuck"), ("flat_pct", "flat %")]
RATIO_COLUMNS = [("ratio", "ratio"), ("sweeps", "sweeps"), ("paper_sweeps", "paper sw"), ("seconds", "s"),
                 ("seconds_best", "s@best"), ("paper_seconds", "paper s"),
                 ("sweeps_vs_paper_algorithm", "sweeps / paper alg."), ("best_vs_paper_algorithm", "best@ / paper alg."),
                 ("comparable", "comparable")]


# ---------------------------------------------------------------- what a sweep is made of


def _compact_lists(masks, h4, w4):
    """Static index lists of the ungrouped cells, red then black: flat indices into the stacked
    (16, h4, w4) state, and their 4 neighbours' (with the sub-lattice wrap of ``lattice.at``)."""
    out = []
    for cells in (methods.RED, methods.BLACK):
        idx, nbs = [], []
        for a, b in cells:
            rows, cols = np.nonzero(np.asarray(masks.point[a * T + b]))
            for i, j in zip(rows, cols):
                idx.append((a * T + b) * h4 * w4 + i * w4 + j)
                for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                    a2, b2 = a + dr, b + dc
                    ii, jj = (i + a2 // T) % h4, (j + b2 // T) % w4
                    nbs.append(((a2 % T) * T + b2 % T) * h4 * w4 + ii * w4 + jj)
        out.append((jnp.asarray(idx, jnp.int32), jnp.asarray(nbs, jnp.int32).reshape(-1, 4)))
    return out


def _compact_point_pass(phi, lists, omega):
    """Point SOR (paper form) on the listed cells only: gather, update, scatter, red then black."""
    flat = jnp.stack(phi).reshape(-1)
    for idx, nb in lists:
        s = flat[nb].sum(axis=1)
        o = flat[idx]
        flat = flat.at[idx].set(o + omega * (s / 4.0 - o))
    flat = flat.reshape((len(phi),) + phi[0].shape)
    return tuple(flat[i] for i in range(len(phi)))


def pass_costs(grid, goal, omega, repeats, n_sweeps):
    """ms per sweep of a sweep's pieces (module docstring), paper form, no stopping test."""
    form = formulations.PAPER
    occ, goal_mask = core.fixed_cells(jnp.asarray(grid), jnp.asarray(goal))
    phi0 = core.init(core.make_problem(jnp.asarray(grid), jnp.asarray(goal)), form, 0).phi
    h4, w4 = phi0[0].shape

    def loop(step):
        # as the solver runs its sweeps: on framed sub-lattices, two sweeps a loop iteration
        # (``core.stretch``), with omega read as an array (``methods.uniform_omega``)
        def run(phi, occ, goal_mask, n, om):  # om a run-time value, as in a solve
            w = methods.uniform_omega(om, phi[0].shape, stencil.unit_of(om))
            two = lambda i, p: step(step(p, occ, goal_mask, w), occ, goal_mask, w)  # noqa: E731
            return lattice.unframe(jax.lax.fori_loop(0, n // 2, two, lattice.frame(phi)))
        return jax.jit(run)

    def masks_of(meth, occ, goal_mask):
        return methods.make_masks(lattice.split(~(occ | goal_mask)), meth, lattice.split(goal_mask))

    def sweep_of(name):
        meth = table.get_method(name)
        return lambda p, o, g, w: methods.framed_sweep(p, masks_of(meth, o, g), meth, form, w)

    def groups_of(name, compact=None):
        meth = table.get_method(name)

        def step(p, o, g, w):
            mk = masks_of(meth, o, g)
            p, _ = methods._group_pass(p, mk, meth, 0, form, w)
            p, _ = methods._group_pass(p, mk, meth, 1, form, w)
            if compact is None:
                return p
            # the prototype works on the plain state: its frame taken off and put back (two
            # copies of the field a sweep that a compact pass written for the frame would not make)
            return lattice.frame(_compact_point_pass(lattice.unframe(p), compact, jnp.float64(omega)))
        return step

    steps = {"sor sweep": (sweep_of("sor"), "")}
    lists = {}
    for shape in ("4-blsor", "2-blsor"):
        meth = table.get_method(shape)
        lists[shape] = _compact_lists(masks_of(meth, occ, goal_mask), h4, w4)  # concrete: static lists
        ungrouped = sum(len(i) for i, _ in lists[shape])
        steps[f"{shape} group passes alone"] = (groups_of(shape), "")
        steps[f"{shape} + dense point pass (the paper's sweep)"] = (sweep_of(shape), f"{ungrouped} ungrouped cells")
        steps[f"{shape} + compact point pass (prototype)"] = (groups_of(shape, lists[shape]),
                                                              f"{ungrouped} cells gathered")
        steps[f"{shape}-full sweep"] = (sweep_of(f"{shape}-full"), "")
    calls = {}
    for label, (step, _) in steps.items():
        f = loop(step)
        w = jnp.float64(omega)
        calls[label + " 1"] = (lambda f=f: f(phi0, occ, goal_mask, 1, w), lambda f=f: f(phi0, occ, goal_mask, 1, w))
        calls[label + " N"] = (lambda f=f: f(phi0, occ, goal_mask, n_sweeps, w),
                               lambda f=f: f(phi0, occ, goal_mask, 1, w))
    common.progress(f"passes: {len(steps)} loops of {n_sweeps} sweeps")
    timed = interleaved(calls, max(repeats, 5))
    rows = []
    for label, (_, note) in steps.items():
        t1, tn = timed[label + " 1"]["median_s"], timed[label + " N"]["median_s"]
        rows.append(dict(piece=label, ms_per_sweep=1e3 * max(tn - t1, 0.0) / (2 * (n_sweeps // 2)), note=note))
    for shape in ("4-blsor", "2-blsor"):
        dense = timed[f"{shape} + dense point pass (the paper's sweep) N"]["result"]
        compact = timed[f"{shape} + compact point pass (prototype) N"]["result"]
        diff = max(float(jnp.max(jnp.abs(a - b))) for a, b in zip(dense, compact))
        row = next(r for r in rows if r["piece"] == f"{shape} + compact point pass (prototype)")
        row["note"] += f"; max |compact - dense| after {n_sweeps} sweeps {diff:.1e}"
    return rows


def main(argv=None) -> dict:
    p = common.parser(NAME, "Seconds and sweeps of SOR, the paper's block methods and the full-block sweeps.",
                      repeats=3)
    p.add_argument("--formulations", default="paper,extended", help="comma list (default paper,extended)")
    p.add_argument("--maps", default=None, help="comma list of room1, room2, authors_room1 (default room1,authors_room1)")
    p.add_argument("--methods", default=",".join(METHODS))
    p.add_argument("--omega", type=float, default=1.85)
    p.add_argument("--tol", type=float, default=1e-14)
    p.add_argument("--patience", type=int, default=200)
    p.add_argument("--max-iters", type=int, default=200_000)
    p.add_argument("--no-passes", action="store_true", help="skip the table of a sweep's pieces")
    p.add_argument("--pass-sweeps", type=int, default=None, help="N of the pieces' loops (default 400; 20 with --quick)")
    args = p.parse_args(argv)
    repeats = common.repeats_of(args)
    forms = common.split_list(args.formulations)
    meths = common.split_list(args.methods)
    if "sor" not in meths:
        meths.insert(0, "sor")
    m = common.machine()
    settings = dict(omega=args.omega, tol=args.tol, patience=args.patience, max_iters=args.max_iters,
                    repeats=repeats, formulations=forms, methods=meths, quick=args.quick)
    common.print_header(NAME, m, settings)
    res = common.Results(NAME, args.out)

    rows, ratios, passes = [], [], []
    maps = maps_for(args)
    for map_name, grid, goal in maps:
        for form in forms:
            common.progress(f"{map_name} goal {goal}, {form}: {', '.join(meths)}")
            timed = interleaved(solve_calls(grid, goal, meths, form, args), repeats)
            group = [dict(map=map_name, goal=list(goal), formulation=form, method=method, **figures(timed[method]))
                     for method in meths]
            rows.extend(group)
            common.print_table(group, COLUMNS, f"{map_name} ({grid.shape[0]}x{grid.shape[1]}), goal {goal}, "
                               f"formulation {form}, omega {args.omega}, tol {args.tol:g}")
            rr = ratio_rows(group)
            for r in rr:
                r.update(map=map_name, formulation=form)
            common.print_table(rr, RATIO_COLUMNS, "  ratios to SOR (beside the paper's Table I, Room 1):")
            if not all(r["comparable"] for r in rr):
                print(f"  note: over {100 * FLAT_LIMIT:g} % of the reachable cells are stuck (the paper form's flat "
                      "field): these sweeps are not a convergence comparison.\n")
            ratios.extend(rr)

    if not args.no_passes:
        map_name, grid, goal = maps[-1]
        passes = pass_costs(grid, goal, args.omega, repeats, args.pass_sweeps or (20 if args.quick else 400))
        solve_ms = {r["method"]: r["ms_per_sweep"] for r in rows
                    if r["map"] == map_name and r["formulation"] == "paper"}
        for r in passes:
            name = r["piece"].split(" ")[0]
            if r["piece"] in (f"{name} sweep", f"{name} + dense point pass (the paper's sweep)") and name in solve_ms:
                r["solve_ms_per_sweep"] = solve_ms[name]
                r["stopping_test_ms"] = solve_ms[name] - r["ms_per_sweep"]
        common.print_table(passes, [("piece", "piece"), ("ms_per_sweep", "ms/sweep (loop)"),
                                    ("solve_ms_per_sweep", "ms/sweep (solve)"), ("stopping_test_ms", "stop test ms"),
                                    ("note", "note")],
                           f"What a sweep is made of: {map_name}, paper form, omega {args.omega}")

    payload = dict(benchmark=NAME, machine=m, settings=settings, paper_seconds=PAPER_SECONDS,
                   paper_sweeps=PAPER_SWEEPS, rows=rows, ratios=ratios, passes=passes)
    res.write_json(payload)
    res.write_csv(rows)
    res.write_csv(ratios, f"{NAME}_ratios.csv")
    if passes:
        res.write_csv(passes, f"{NAME}_passes.csv")
    res.report()
    return payload


if __name__ == "__main__":
    main()
