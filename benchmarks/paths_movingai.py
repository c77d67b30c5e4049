"""Paths on the Moving AI benchmark maps: how often the traced path reaches the goal, and how
long it is against the optimal length of the ``.scen`` problem.

    python -m benchmarks.paths_movingai [--quick] [--problems 100] [--formulations paper,extended]

For every ``.map`` in ``../shared/maps/movingai/`` with its ``.scen``: ``--problems`` problems
evenly spread over the file (which is sorted by bucket, so over the buckets). Problems are
grouped by goal, each goal is solved once (batches of ``--batch`` goals on the same map), and
every start of that goal is traced on the field with ``hpf.trace``, 8-connected (closest to
the .scen optimum, which is octile: diagonal steps cost sqrt 2, no corner cutting) and
4-connected, and followed by ``hpf.streamline`` ("stream" in ``--connectivity``: a line of
any angle, which may be shorter than the octile optimum). Moving AI maps have free cells on
their edges; the solver treats those as ordinary cells, so the map and the problems are
used as they are.

Reported per map, formulation and connectivity: the share of problems reached, the path
length over the optimal length (median, 90th percentile, max over the reached ones), the
solve time (all goals, one pass, so a warm figure only where the batch shape repeats), sweeps
and the stuck cells of the fields.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import time  # noqa: E402
from collections import Counter  # noqa: E402

import numpy as np  # noqa: E402

import hpf_jax as hpf  # noqa: E402
from hpf_jax.io import load_scenarios, read_movingai_map  # noqa: E402

from . import common  # noqa: E402

NAME = "paths_movingai"
MOVINGAI = common.SHARED / "maps" / "movingai"


def pick_problems(scens, n):
    if len(scens) <= n:
        return list(range(len(scens)))
    return sorted(set(np.linspace(0, len(scens) - 1, n).round().astype(int).tolist()))


def main(argv=None) -> dict:
    p = common.parser(NAME, "Traced paths on the Moving AI maps against the optimal lengths.", repeats=1)
    p.add_argument("--maps", default=None, help="comma list of map file names (default all; den312d.map with --quick)")
    p.add_argument("--problems", type=int, default=None, help="problems per map (default 100; 8 with --quick)")
    p.add_argument("--formulations", default=None, help="default all (paper with --quick)")
    p.add_argument("--method", default="4-blsor")
    p.add_argument("--omega", default="auto", help="default auto (1.85 if auto is not available)")
    p.add_argument("--max-iters", type=int, default=200_000)
    p.add_argument("--batch", type=int, default=16, help="goals solved together (default 16)")
    p.add_argument("--connectivity", default="8,4,stream", help="comma list of 8, 4 and stream (default all)")
    p.add_argument("--dir", default=str(MOVINGAI), help="folder of .map + .scen files")
    args = p.parse_args(argv)
    m = common.machine()
    res = common.Results(NAME, args.out)
    forms = common.split_list(args.formulations) or (["paper"] if args.quick else list(hpf.FORMULATIONS))
    n_prob = args.problems or (8 if args.quick else 100)
    conns = [c if c == "stream" else int(c) for c in common.split_list(args.connectivity)]
    if any(c not in (4, 8, "stream") for c in conns):
        p.error(f"--connectivity takes 8, 4 and stream, got {args.connectivity!r}")
    omega = common.omega_arg(args.omega)
    folder = common.Path(args.dir)
    names = common.split_list(args.maps) or (["den312d.map"] if args.quick else
                                              sorted(q.name for q in folder.glob("*.map")) if folder.is_dir() else [])
    settings = dict(maps=names, problems=n_prob, formulations=forms, method=args.method, omega=omega,
                    max_iters=args.max_iters, batch=args.batch, connectivity=conns)
    common.print_header(NAME, m, settings)
    from hpf_jax.paths import streamline, trace
    if not folder.is_dir():
        print(f"Moving AI maps not found at {folder}: nothing to do (they live in ../shared/maps/movingai/)")
        names = []

    rows, problems = [], []
    for name in names:
        mp, sp = folder / name, folder / (name + ".scen")
        if not (mp.is_file() and sp.is_file()):
            print(f"{name}: map or .scen missing, skipped")
            continue
        grid = read_movingai_map(mp).grid
        scens = load_scenarios(sp)
        picked = [scens[i] for i in pick_problems(scens, n_prob)]
        by_goal = {}
        for s in picked:
            by_goal.setdefault(tuple(int(v) for v in s.goal), []).append(s)
        goals = list(by_goal)
        buckets = Counter(s.bucket for s in picked)
        print(f"{name}: {grid.shape[0]}x{grid.shape[1]}, {len(picked)} problems over {len(buckets)} buckets "
              f"({min(buckets)}-{max(buckets)}), {len(goals)} distinct goals")
        for form in forms:
            kw = dict(method=args.method, omega=omega, formulation=form, max_iters=args.max_iters, throw=False)
            solve_s, sweeps, stuck, statuses = 0.0, [], [], Counter()
            results = {c: [] for c in conns}
            # every chunk has the same size (the last one padded with its first goal, whose
            # copies are ignored), so one compile serves all; it is timed apart
            bsz = min(args.batch, len(goals))
            occ = np.broadcast_to(grid, (bsz,) + grid.shape)
            warm = dict(kw, max_iters=common.warm_iters(args.max_iters, method=args.method))
            t_first, _ = common.timed(lambda: hpf.solve(occ, np.asarray(goals[:bsz], np.int32), **warm))
            t_second, _ = common.timed(lambda: hpf.solve(occ, np.asarray(goals[:bsz], np.int32), **warm))
            compile_s = max(t_first - t_second, 0.0)
            for lo in range(0, len(goals), bsz):
                chunk = goals[lo:lo + bsz]
                padded = chunk + [chunk[0]] * (bsz - len(chunk))
                common.progress(f"{name} {form}: goals {lo + 1}-{lo + len(chunk)} of {len(goals)}")
                t0 = time.perf_counter()
                sol = hpf.solve(occ, np.asarray(padded, np.int32), **kw)
                common.block(sol)
                solve_s += time.perf_counter() - t0
                n = len(chunk)
                sweeps += np.asarray(sol.iterations)[:n].tolist()
                stuck += np.asarray(sol.stuck_cells)[:n].tolist()
                statuses.update(common.status_name(c) for c in np.asarray(sol.status)[:n])
                for i, g in enumerate(chunk):
                    si = sol[i]
                    starts = np.asarray([list(s.start) for s in by_goal[g]], np.int64)
                    for c in conns:
                        if c == "stream":
                            lines = [streamline(si, tuple(st)) for st in starts]
                            lengths = [ln.length_cells for ln in lines]
                            reached = [ln.reached for ln in lines]
                            codes = [int(ln.status) for ln in lines]
                        else:
                            path = trace(si, starts=starts, connectivity=c)
                            lengths = np.atleast_1d(path.length_cells)
                            reached = np.atleast_1d(path.reached)
                            codes = np.atleast_1d(path.codes)
                        for s, ln, ok, code in zip(by_goal[g], lengths, reached, codes):
                            r = dict(map=name, formulation=form, connectivity=c, bucket=s.bucket,
                                     start=list(s.start), goal=list(s.goal), optimal=s.optimal_length,
                                     reached=bool(ok), status=int(code), length=float(ln),
                                     ratio=float(ln) / s.optimal_length if ok and s.optimal_length > 0 else None)
                            results[c].append(r)
                            problems.append(r)
            for c in conns:
                rs = results[c]
                ratios = np.asarray([r["ratio"] for r in rs if r["ratio"] is not None])
                rows.append(dict(map=name, formulation=form, connectivity=c, problems=len(picked),
                                 reached_pct=(100.0 * sum(r["reached"] for r in rs) / len(rs)) if rs else None,
                                 ratio_median=float(np.median(ratios)) if ratios.size else None,
                                 ratio_p90=float(np.percentile(ratios, 90)) if ratios.size else None,
                                 ratio_max=float(ratios.max()) if ratios.size else None,
                                 goals=len(goals), solve_s=solve_s, compile_s=compile_s, sweeps_mean=float(np.mean(sweeps)),
                                 sweeps_max=int(np.max(sweeps)), stuck_mean=float(np.mean(stuck)),
                                 status=", ".join(f"{k} x{v}" for k, v in statuses.items())))
        common.print_table([r for r in rows if r["map"] == name],
                           ["formulation", ("connectivity", "conn"), "problems", ("reached_pct", "reached %"),
                            ("ratio_median", "len/opt median"), ("ratio_p90", "p90"), ("ratio_max", "max"),
                            ("solve_s", "solve s"), ("compile_s", "compile s"), ("sweeps_mean", "mean sweeps"), ("sweeps_max", "max sweeps"),
                            ("stuck_mean", "mean stuck"), "status"],
                           f"{name}: {args.method}, omega {omega}")

    payload = dict(benchmark=NAME, machine=m, settings=settings, rows=rows)
    res.write_json(payload)
    res.write_csv(rows)
    res.write_csv(problems, f"{NAME}_problems.csv")
    if not args.no_plots and problems:
        fig, ax = res.figure()
        if fig is not None:
            for key in dict.fromkeys((r["formulation"], r["connectivity"]) for r in problems):
                sel = [r for r in problems if (r["formulation"], r["connectivity"]) == key]
                ax.plot([r["optimal"] for r in sel], [r["ratio"] if r["ratio"] is not None else np.nan for r in sel],
                        ".", ms=3, label=f"{key[0]}, " + ("streamline" if key[1] == "stream" else f"{key[1]}-conn"))
            ax.set_xscale("log")
            ax.set_xlabel("optimal length (octile)")
            ax.set_ylabel("traced length / optimal (reached only)")
            ax.set_title("Moving AI problems")
            ax.legend(fontsize=7)
            res.save_figure(fig, f"{NAME}.png")
    res.report()
    return payload


if __name__ == "__main__":
    main()
