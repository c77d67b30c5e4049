"""The ``hpf-jax`` command line: ``plan``, ``solve`` and ``demo``.

Errors are one line on stderr (``hpf-jax: error: ...``) with exit code 2 for usage or input
errors and 1 when a solve fails or a path does not reach the goal; never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

PROG = "hpf-jax"


class UsageError(Exception):
    """Bad command line or input: exit code 2."""


class Failure(Exception):
    """The work ran but failed (solve did not converge, path not found): exit code 1."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(message)


def _cell(text):
    parts = str(text).replace(" ", "").split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected ROW,COL, got {text!r}")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two numbers ROW,COL, got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return tuple(vals)


def _omega(text):
    if str(text).lower() == "auto":
        return "auto"
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"omega must be a number in (0, 2) or 'auto', got {text!r}") from None
    return v


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def build_parser():
    from .formulations import FORMULATIONS
    from .paths.plan import DEFAULT_FORMULATION
    from .solvers import METHODS

    p = _Parser(prog=PROG, description="Harmonic potential field path planning (JAX).")
    sub = p.add_subparsers(dest="command", metavar="{plan,solve,demo}", parser_class=_Parser)

    def solver_options(sp):
        sp.add_argument("map", metavar="MAP", help="a map file (png, pgm, yaml, map, npy) or a project map name (room1, ...)")
        sp.add_argument("--goal", type=_cell, required=True, metavar="R,C", help="goal cell (row, col)")
        sp.add_argument("--method", default=None, choices=list(METHODS),
                        help="solver method (default: direct on the CPU, sor on an accelerator)")
        sp.add_argument("--omega", type=_omega, default=None, help="relaxation factor in (0, 2) or 'auto'")
        sp.add_argument("--formulation", default=DEFAULT_FORMULATION, choices=list(FORMULATIONS))
        sp.add_argument("--tol", type=float, default=1e-16, help="stop when the change is below this")
        sp.add_argument("--max-iters", type=_positive_int, default=200_000)
        sp.add_argument("--patience", type=_positive_int, default=200)
        sp.add_argument("--json", action="store_true", help="print one JSON object to stdout")
        sp.add_argument("--quiet", action="store_true", help="no progress on stderr")

    sp = sub.add_parser("plan", help="solve a map and trace a path from a start to the goal")
    solver_options(sp)
    sp.add_argument("--start", type=_cell, required=True, metavar="R,C", help="start cell (row, col)")
    sp.add_argument("--connectivity", type=int, choices=[4, 8], default=4)
    sp.add_argument("--out", metavar="PICTURE.png", help="write a picture of the field and the path")

    ss = sub.add_parser("solve", help="solve a map's harmonic potential for a goal")
    solver_options(ss)
    ss.add_argument("--save", metavar="POTENTIAL.npy", help="write the potential as .npy")
    ss.add_argument("--out", metavar="PICTURE.png", help="write a picture of the field")

    sd = sub.add_parser("demo", help="plan the project's start/goal pairs and draw them")
    sd.add_argument("--out", default="hpf_demo", metavar="DIR", help="folder for the pictures (default ./hpf_demo)")
    sd.add_argument("--map", default="room1", help="project map whose pairs to plan (default room1)")
    sd.add_argument("--method", default=None, choices=list(METHODS),
                    help="solver method (default: direct on the CPU, sor on an accelerator)")
    sd.add_argument("--formulation", default=DEFAULT_FORMULATION, choices=list(FORMULATIONS))
    sd.add_argument("--omega", type=_omega, default=None)
    sd.add_argument("--tol", type=float, default=1e-16)
    sd.add_argument("--max-iters", type=_positive_int, default=200_000)
    sd.add_argument("--patience", type=_positive_int, default=200)
    sd.add_argument("--quiet", action="store_true")
    return p


# ---------------------------------------------------------------- helpers


def _load(spec):
    from .io import MapFormatError, load_map, project_map, project_map_names

    if os.path.exists(spec):
        try:
            return load_map(spec)
        except (MapFormatError, ValueError, OSError) as e:
            raise UsageError(str(e)) from None
    looks_like_path = os.sep in spec or "." in os.path.basename(spec)
    if not looks_like_path:
        try:
            names = project_map_names()
        except OSError:
            names = []
        if spec in names:
            return project_map(spec)
    raise UsageError(f"map {spec!r} not found: not a file"
                     + ("" if looks_like_path else " nor a project map name"))


def _int_cell(vals, what):
    if any(v != round(v) for v in vals):
        raise UsageError(f"{what} {vals} must be integer cell indices ROW,COL")
    return tuple(int(v) for v in vals)


def _solve(args, m, goal):
    import numpy as np

    from . import solve
    from .status import Status

    progress = None if args.quiet else True
    t0 = time.perf_counter()
    try:
        sol = solve(m, goal, args.method, args.omega, args.tol, args.max_iters,
                    formulation=args.formulation, patience=args.patience, progress=progress,
                    throw=False)
        np.asarray(sol.potential)  # wait for the device
    except ValueError as e:
        raise UsageError(str(e)) from None
    seconds = time.perf_counter() - t0
    return sol, seconds, Status(int(sol.status))


def _solve_record(args, m, sol, seconds, status):
    import numpy as np

    return {
        "map": args.map,
        "shape": list(np.shape(sol.potential)),
        "goal": [int(v) for v in np.asarray(sol.goal)],
        "method": sol.method,
        "formulation": sol.formulation,
        "omega": _num(sol.omega),
        "tol": float(sol.tol),
        "iterations": int(sol.iterations),
        "status": status.name,
        "change": _num(sol.change),
        "best_change": _num(sol.best_change),
        "best_iteration": int(sol.best_iteration),
        "stuck_cells": int(sol.stuck_cells),
        "seconds": round(seconds, 4),
        "resolution": getattr(m, "resolution", None),
    }


def _num(x):
    v = float(x)
    return v if math.isfinite(v) else str(v)


def _print_json(record):
    sys.stdout.write(json.dumps(record) + "\n")
    sys.stdout.flush()


def _save_figure(fig, path):
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise UsageError(f"cannot write {path}: folder {d} does not exist")
    fig.savefig(path, dpi=110)


# ---------------------------------------------------------------- commands


def cmd_solve(args):
    from .io import save_potential

    m = _load(args.map)
    goal = _int_cell(args.goal, "goal")
    sol, seconds, status = _solve(args, m, goal)
    rec = _solve_record(args, m, sol, seconds, status)
    if args.save:
        try:
            save_potential(sol.potential, args.save)
        except OSError as e:
            raise UsageError(f"cannot write {args.save}: {e.strerror or e}") from None
        rec["saved"] = args.save
    if args.out:
        from .plotting import plot_potential

        _save_figure(plot_potential(sol), args.out)
        rec["picture"] = args.out
    if args.json:
        _print_json(rec)
    else:
        print(f"{args.map}: {rec['shape'][0]}x{rec['shape'][1]}, goal {tuple(rec['goal'])}, "
              f"{sol.method} ({sol.formulation}), omega {rec['omega']:.4g}")
        print(f"{status.name} after {rec['iterations']} sweeps in {seconds:.2f} s, "
              f"change {float(sol.change):.3g}, stuck cells {rec['stuck_cells']}")
        if args.save:
            print(f"potential written to {args.save}")
        if args.out:
            print(f"picture written to {args.out}")
    if not status.ok:
        raise Failure(f"solve ended {status.name}: {status.message}")
    return 0


def cmd_plan(args):
    from .paths import trace

    m = _load(args.map)
    goal = _int_cell(args.goal, "goal")
    start = _int_cell(args.start, "start")
    from .paths.trace import validate_starts
    from .solve import as_occupancy

    import numpy as np

    occ = np.asarray(as_occupancy(m))
    try:
        validate_starts(start, occ)
    except ValueError as e:
        raise UsageError(str(e)) from None
    sol, seconds, status = _solve(args, m, goal)
    path = trace(sol, start, connectivity=args.connectivity, resolution=getattr(m, "resolution", None))
    rec = _solve_record(args, m, sol, seconds, status)
    rec.update({
        "start": list(start),
        "connectivity": args.connectivity,
        "path_status": path.status.name,
        "path_reached": path.reached,
        "path_cells": path.cells.tolist(),
        "path_length": path.length_cells,
        "path_length_m": path.length_m,
    })
    if args.out:
        from .plotting import plot_potential

        _save_figure(plot_potential(sol, paths=path), args.out)
        rec["picture"] = args.out
    if args.json:
        _print_json(rec)
    else:
        print(f"{args.map}: {rec['shape'][0]}x{rec['shape'][1]}, start {start}, goal {goal}, "
              f"{sol.method} ({sol.formulation}), omega {rec['omega']:.4g}")
        print(f"solve: {status.name} after {rec['iterations']} sweeps in {seconds:.2f} s, "
              f"stuck cells {rec['stuck_cells']}")
        metres = "" if path.length_m is None else f" = {path.length_m:.3g} m"
        print(f"path: {path.status.name}, {len(path.cells)} cells, length {path.length_cells:.4g} cells{metres}")
        if args.out:
            print(f"picture written to {args.out}")
    if not status.ok:
        raise Failure(f"solve ended {status.name}: {status.message}")
    if not path.reached:
        raise Failure(f"path {path.status.name}: {path.status.message}")
    return 0


def cmd_demo(args):
    import numpy as np

    from . import solve
    from .io import project_map, project_pairs
    from .paths import trace
    from .plotting import plot_convergence, plot_map, plot_potential
    from .status import Status

    try:
        m = project_map(args.map)
        pairs = project_pairs(args.map)
    except (ValueError, OSError) as e:
        raise UsageError(str(e)) from None
    if not pairs:
        raise UsageError(f"map {args.map!r} has no start/goal pairs")
    goals = list(dict.fromkeys(tuple(p["goal"]) for p in pairs))
    groups = [[p for p in pairs if tuple(p["goal"]) == g] for g in goals]
    k = max(len(g) for g in groups)
    # one solve per distinct goal, all in one batch (same map, so the same shape)
    starts = np.array([[grp[min(i, len(grp) - 1)]["start"] for i in range(k)] for grp in groups])
    history = 0 if args.method == "direct" else min(args.max_iters, 20_000)
    print(f"demo: {args.map} {m.shape[0]}x{m.shape[1]}, {len(pairs)} start/goal pairs, "
          f"{len(goals)} distinct goals solved as one batch with {args.method} ({args.formulation})",
          file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    try:
        sol = solve(np.stack([m.grid] * len(goals)), np.array(goals), args.method, args.omega,
                    args.tol, args.max_iters, formulation=args.formulation, patience=args.patience,
                    history=history, progress=None if args.quiet else True, throw=False)
        np.asarray(sol.potential)
    except ValueError as e:
        raise UsageError(str(e)) from None
    seconds = time.perf_counter() - t0
    paths = trace(sol, starts, resolution=m.resolution)

    rows = []
    for gi, grp in enumerate(groups):
        for i, p in enumerate(grp):
            path = paths[gi][i]
            rows.append(dict(name=p["name"], start=p["start"], goal=p["goal"], gi=gi, path=path,
                             sweeps=int(np.asarray(sol.iterations)[gi]),
                             status=Status(int(np.asarray(sol.status)[gi])).name,
                             stuck=int(np.asarray(sol.stuck_cells)[gi])))
    order = {p["name"]: i for i, p in enumerate(pairs)}
    rows.sort(key=lambda r: order[r["name"]])
    steps = "factorizations" if sol.method == "direct" else "sweeps"
    header = ["pair", "start", "goal", steps, "solve status", "path", "length", "stuck cells"]
    table = [[r["name"], f"({r['start'][0]}, {r['start'][1]})", f"({r['goal'][0]}, {r['goal'][1]})",
              str(r["sweeps"]), r["status"], r["path"].status.name,
              f"{r['path'].length_cells:.0f}" if r["path"].reached else "-", str(r["stuck"])]
             for r in rows]
    widths = [max(len(h), *(len(t[j]) for t in table)) for j, h in enumerate(header)]
    right = {3, 6, 7}

    def fmt(cells):
        return "  ".join(c.rjust(w) if j in right else c.ljust(w) for j, (c, w) in enumerate(zip(cells, widths)))

    omega = "" if sol.method == "direct" else f"omega {float(np.asarray(sol.omega)[0]):.4g}, "
    print(f"{args.map} ({m.shape[0]}x{m.shape[1]}), {args.method}, {args.formulation} formulation, "
          f"{omega}{len(goals)} solves in {seconds:.1f} s")
    print(fmt(header))
    print(fmt(["-" * w for w in widths]))
    for t in table:
        print(fmt(t))

    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as e:
        raise UsageError(f"cannot create {args.out}: {e.strerror or e}") from None
    first = rows[0]
    field_png = os.path.join(args.out, "hpf_demo_field.png")
    same_goal = [r for r in rows if r["gi"] == first["gi"]]
    fig = plot_potential(sol[first["gi"]], paths=[r["path"] for r in same_goal],
                         labels=[r["name"] + ("" if r["path"].reached else f" ({r['path'].status.name})")
                                 for r in same_goal],
                         title=f"{args.map}: field for goal {first['goal']} ({args.method}, {args.formulation})")
    fig.savefig(field_png, dpi=110)
    paths_png = os.path.join(args.out, "hpf_demo_paths.png")
    fig = plot_map(m, paths=[r["path"] for r in rows],
                   labels=[r["name"] + ("" if r["path"].reached else f" ({r['path'].status.name})") for r in rows],
                   goal=np.array([r["goal"] for r in rows]),
                   title=f"{args.map}: {len(rows)} planned paths (4-connected descent)")
    fig.savefig(paths_png, dpi=110)
    pictures = [field_png, paths_png]
    if sol.method != "direct":  # the direct method has no sweeps to draw
        conv_png = os.path.join(args.out, "hpf_demo_convergence.png")
        hist = np.asarray(sol.history)
        fig = plot_convergence({f"goal {g}": hist[i] for i, g in enumerate(goals)},
                               title=f"{args.map}: {args.method} ({args.formulation}), change per sweep",
                               tol=args.tol)
        fig.savefig(conv_png, dpi=110)
        pictures.append(conv_png)
    print(f"pictures: {', '.join(pictures)}")
    # The demo's job is the table and the pictures: failures are reported, not fatal.
    failed = sorted({r["gi"] for r in rows if not Status[r["status"]].ok})
    if failed:
        s = Status(int(np.asarray(sol.status)[failed[0]]))
        _note(f"{len(failed)} of {len(goals)} solves ended {s.name}: {s.message}")
    bad = [r for r in rows if not r["path"].reached]
    if bad:
        _note(f"{len(bad)} of {len(rows)} paths did not reach the goal ({bad[0]['name']}: "
              f"{bad[0]['path'].status.message})")
    return 0


def main(argv=None) -> int:
    """Entry point of ``hpf-jax``; returns the exit code."""
    try:
        import jax

        jax.config.update("jax_enable_x64", True)
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # --help
            return int(e.code or 0)
        if args.command is None:
            parser.print_help(sys.stderr)
            return 2
        if getattr(args, "method", "") is None:
            from .paths.plan import default_method

            args.method = default_method()
        return {"plan": cmd_plan, "solve": cmd_solve, "demo": cmd_demo}[args.command](args)
    except UsageError as e:
        _error(e)
        return 2
    except Failure as e:
        _error(e)
        return 1
    except KeyboardInterrupt:
        _error("interrupted")
        return 130
    except Exception as e:  # an unexpected failure: still one line, no traceback
        _error(f"{type(e).__name__}: {e}")
        return 1


def _note(msg):
    print(f"{PROG}: note: {' '.join(str(msg).split())}", file=sys.stderr, flush=True)


def _error(msg):
    text = " ".join(str(msg).split())
    print(f"{PROG}: error: {text}", file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
