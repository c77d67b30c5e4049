"""Where the solve stops against where its change reached the rounding floor.

    python -m benchmarks.stop_rule [--quick] [--methods sor,4-blsor-full]
                                   [--formulations extended,paper] [--maps room1,room2,...]

For each map, method and formulation: one solve that records the change of every sweep with a
long patience (1,000 sweeps, test every sweep), which shows the floor; the floor is "reached"
at the first sweep whose change is within 2x of the smallest change of that record. Then the
default solve (test every 8 sweeps, ``patience`` 64, window k / 40): its stop, and how many
sweeps after the floor it came, as a share of the sweeps to the floor. Beside it the rule
before (stop once ``patience`` = 200 sweeps bring no new smallest change, a test every sweep)
replayed on the record. Omega 1.85, tol 1e-16 (every run ends at the floor).

Maps: the project's room1 and room2 (goal at the centre of the free cells), and where
``../shared/maps`` is present the first author's room (goal (40, 40)) and two Moving AI maps
(den312d, lak303d; the goal of their last scenario, the longest).
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import hpf_jax as hpf  # noqa: E402
from hpf_jax.io import load_map, load_scenarios, project_map  # noqa: E402
from hpf_jax.solvers import core  # noqa: E402

from . import common  # noqa: E402

NAME = "stop_rule"
OLD_PATIENCE = 200
RECORD_PATIENCE = 1000


def maps_for(names):
    out = []
    for name in names:
        if name in ("room1", "room2", "small64"):
            grid = project_map(name).grid
            free = np.argwhere(~np.asarray(grid))
            out.append((name, grid, tuple(int(v) for v in free[len(free) // 2])))
        elif name == "authors":
            path = common.SHARED / "maps" / "authors" / "room1_330x270.png"
            if path.is_file():
                out.append((name, load_map(path).grid, (40, 40)))
            else:
                common.progress(f"skipping {name}: {path} not found")
        else:
            path = common.SHARED / "maps" / "movingai" / f"{name}.map"
            if not path.is_file():
                common.progress(f"skipping {name}: {path} not found")
                continue
            grid = load_map(path).grid
            out.append((name, grid, tuple(load_scenarios(path.parent / f"{name}.map.scen")[-1].goal)))
    return out


def old_rule_stop(history, level):
    """The former rule replayed: stop once OLD_PATIENCE sweeps bring no new smallest change,
    the smallest at or below the floor level."""
    best, best_k = np.inf, 0
    for k, c in enumerate(history, start=1):
        if c < best:
            best, best_k = c, k
        if k - best_k >= OLD_PATIENCE and best <= level:
            return k
    return None


def main(argv=None) -> dict:
    p = common.parser(NAME, "The stop against the rounding floor.", repeats=1)
    p.add_argument("--methods", default="sor,4-blsor-full")
    p.add_argument("--formulations", default="extended,paper")
    p.add_argument("--maps", default=None, help="default room1,room2,authors,den312d,lak303d (small64 with --quick)")
    args = p.parse_args(argv)
    names = common.split_list(args.maps) or (["small64"] if args.quick else ["room1", "room2", "authors", "den312d", "lak303d"])
    methods = common.split_list(args.methods)
    forms = common.split_list(args.formulations)
    m = common.machine()
    res = common.Results(NAME, args.out)
    settings = dict(maps=names, methods=methods, formulations=forms, omega=1.85, tol=1e-16,
                    record_patience=RECORD_PATIENCE, old_patience=OLD_PATIENCE)
    common.print_header(NAME, m, settings)
    rows = []
    for name, grid, goal in maps_for(names):
        for form in forms:
            level = core.floor_level(hpf.formulations.get_formulation(form))
            for method in methods:
                common.progress(f"{name} {form} {method}")
                kw = dict(method=method, formulation=form, omega=1.85, tol=1e-16, throw=False)
                rec = hpf.solve(grid, goal, history=200_000, patience=RECORD_PATIENCE, **kw)
                h = np.asarray(rec.history)
                h = h[~np.isnan(h)]
                floor_k = int(np.argmax(h <= 2 * h.min())) + 1
                sol = hpf.solve(grid, goal, **kw)
                stop = int(sol.iterations)
                old = old_rule_stop(h, level)
                rows.append(dict(
                    map=name, formulation=form, method=method, floor_sweep=floor_k,
                    floor_change=float(h.min()), stop=stop, status=hpf.Status(int(sol.status)).name,
                    after_floor_pct=100.0 * (stop - floor_k) / floor_k,
                    best_change=float(sol.best_change), best_over_floor=float(sol.best_change) / float(h.min()),
                    old_stop=old, old_after_floor_pct=(100.0 * (old - floor_k) / floor_k) if old else None,
                    stuck_cells=int(sol.stuck_cells)))
    common.print_table(rows, [("map", "map"), ("formulation", "form"), ("method", "method"),
                              ("floor_sweep", "floor at"), ("floor_change", "floor change"),
                              ("stop", "stop"), ("after_floor_pct", "after floor %"),
                              ("best_over_floor", "best / floor"), ("old_stop", "old stop"),
                              ("old_after_floor_pct", "old after %"), ("status", "status"),
                              ("stuck_cells", "stuck")],
                       "the default stop against the floor of a long record (omega 1.85, tol 1e-16)")
    payload = dict(benchmark=NAME, machine=m, settings=settings, rows=rows)
    return res.write_all(payload)


if __name__ == "__main__":
    main()
