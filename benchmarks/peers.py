"""hpf against other solvers of the same 5-point system, at matched accuracy.

    python -m benchmarks.peers [--quick] [--repeats 3] [--maps room1,room2] [--no-cg]

The peers solve the system of eq. (2) on the free cells with the same Dirichlet values as the
solver ("paper": walls 1, goal 0; "flipped": walls 0, goal 1):

* ``scipy.sparse.linalg.spsolve`` (SuperLU): the reference solution, and a competitor;
* ``pyamg`` Ruge-Stuben and smoothed aggregation (CG-accelerated), each given the loosest
  tol (tried 1e-4, 1e-5, ...) whose field is within hpf's own max error of the reference;
* ``jax.scipy.sparse.linalg.cg`` on a stencil matvec (optional), calibrated the same way.

hpf runs its best configurations (4-BLSOR at ``omega="auto"`` when available, else 1.85,
in every formulation), warm, median of repeats. Reported per solver: time to solution
(median; the peers' setup - assembly, AMG hierarchy - apart and in the total), max abs error
against spsolve in the same variable (psi = 1 - phi for flipped and log), max relative error
of psi, and the stuck cells of the field by the rule of ``Solution.stuck_cells`` (a peer that
solves the paper form goes flat just as hpf does). The headline is hpf's time over each
peer's time.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import time  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import hpf_jax as hpf  # noqa: E402
from hpf_jax.io import project_map, project_pairs  # noqa: E402

from . import common  # noqa: E402

NAME = "peers"
VALUES = {"paper": (1.0, 0.0), "flipped": (0.0, 1.0)}  # (wall, goal)
TOLS = [10.0 ** -k for k in range(4, 16)]
#: A peer's error counts as matched when within twice hpf's, or below this (float64's floor
#: for values near 1 is a few 1e-16, and no solver gets every cell to the last ulp).
MATCH_FLOOR = 1e-14


def assemble(occ, goal, wall, goal_value):
    """(A, b, idx, values): the 5-point system on the unknown cells (free, not the goal)."""
    import scipy.sparse as sp

    fixed = occ.copy()
    fixed[goal] = True
    values = np.where(occ, wall, goal_value).astype(np.float64)
    unknown = ~fixed
    n = int(unknown.sum())
    idx = -np.ones(occ.shape, np.int64)
    idx[unknown] = np.arange(n)
    rows, cols = [np.arange(n)], [np.arange(n)]
    data = [np.full(n, 4.0)]
    b = np.zeros(n)
    r, c = np.nonzero(unknown)
    # a frame of walls around the map: its edge cells are ordinary cells
    unknown_f = np.pad(unknown, 1, constant_values=False)
    values_f = np.pad(values, 1, constant_values=wall)
    idx_f = np.pad(idx, 1, constant_values=-1)
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        rr, cc = r + 1 + dr, c + 1 + dc
        nb_unknown = unknown_f[rr, cc]
        k = idx[r, c]
        rows.append(k[nb_unknown]); cols.append(idx_f[rr, cc][nb_unknown]); data.append(-np.ones(nb_unknown.sum()))
        np.add.at(b, k[~nb_unknown], values_f[rr, cc][~nb_unknown])
    a = sp.csr_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return a, b, idx, values


def to_grid(x, idx, values):
    out = values.copy()
    m = idx >= 0
    out[m] = x[idx[m]]
    return out


def make_cg(occ, goal, wall, goal_value):
    """A jitted CG on the stencil: unknown cells only, fixed cells folded into the rhs."""
    fixed = occ.copy()
    fixed[goal] = True
    unknown = jnp.asarray(~fixed)
    values = jnp.asarray(np.where(occ, wall, goal_value), jnp.float64)

    def nbsum(x, fill=0.0):
        p = jnp.pad(x, 1, constant_values=fill)  # outside the map: the wall frame
        return p[:-2, 1:-1] + p[2:, 1:-1] + p[1:-1, :-2] + p[1:-1, 2:]

    def matvec(x):
        x = jnp.where(unknown, x, 0.0)
        return jnp.where(unknown, 4.0 * x - nbsum(x), 0.0)

    rhs = jnp.where(unknown, nbsum(jnp.where(unknown, 0.0, values), wall), 0.0)

    @jax.jit
    def solve(tol, maxiter):
        x, _ = jax.scipy.sparse.linalg.cg(matvec, rhs, tol=tol, maxiter=maxiter)
        return jnp.where(unknown, x, values)

    return solve


def psi_of(field, form):
    """The flipped variable (walls 0, goal 1) of a field in formulation ``form``."""
    return np.asarray(hpf.get_formulation(form).to_psi(np.asarray(field, np.float64)))


def errors(field_psi, ref_psi, mask, rel_ref=None):
    """(max abs error against ref_psi, max relative error against rel_ref (default ref_psi))."""
    d = np.abs(field_psi - ref_psi)[mask]
    ref = np.abs((ref_psi if rel_ref is None else rel_ref)[mask])
    d_rel = d if rel_ref is None else np.abs(field_psi - rel_ref)[mask]
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(ref > 0, d_rel / ref, np.where(d_rel > 0, np.inf, 0.0))
    return float(d.max()) if d.size else 0.0, float(rel.max()) if rel.size else 0.0


def calibrate(run, target, ref_psi, mask, form):
    """The loosest tol in TOLS whose field's max abs error is <= target; else the best one."""
    best = None
    for tol in TOLS:
        field = run(tol)
        err, _ = errors(psi_of(field, form), ref_psi, mask)
        if best is None or err < best[1]:
            best = (tol, err)
        if err <= max(2.0 * target, MATCH_FLOOR):
            return tol, err, True
    return best[0], best[1], False


def main(argv=None) -> dict:
    p = common.parser(NAME, "hpf against spsolve, pyamg and jax CG at matched accuracy.", repeats=3)
    p.add_argument("--maps", default=None, help="comma list of project maps (default room1,room2; small64 with --quick)")
    p.add_argument("--goal", default="farthest", help="pair of maps/pairs.json whose goal is used (default farthest)")
    p.add_argument("--method", default="4-blsor")
    p.add_argument("--omega", default="auto", help="hpf's omega (default auto; 1.85 when auto is not available)")
    p.add_argument("--formulations", default=None, help="hpf formulations (default all)")
    p.add_argument("--no-cg", action="store_true", help="skip jax.scipy.sparse.linalg.cg")
    p.add_argument("--no-amg", action="store_true", help="skip pyamg")
    p.add_argument("--cg-maxiter", type=int, default=20000)
    args = p.parse_args(argv)
    repeats = common.repeats_of(args)
    maps = common.split_list(args.maps) or (["small64"] if args.quick else ["room1", "room2"])
    forms = common.split_list(args.formulations) or list(hpf.FORMULATIONS)
    omega = common.omega_arg(args.omega)
    try:
        import pyamg
    except ImportError:
        pyamg = None
        print("pyamg: not available (pip install pyamg); skipped")
    m = common.machine()
    settings = dict(maps=maps, goal=args.goal, method=args.method, omega=omega, formulations=forms,
                    repeats=repeats, cg=not args.no_cg, amg=pyamg is not None and not args.no_amg)
    common.print_header(NAME, m, settings)
    res = common.Results(NAME, args.out)
    import scipy.sparse.linalg as spla

    rows, ratio_rows = [], []
    for map_name in maps:
        occ = common.with_border(project_map(map_name).grid)
        pairs = {q["name"]: q for q in project_pairs(map_name)}
        pair = pairs.get(args.goal) or next(iter(pairs.values()))
        goal = tuple(pair["goal"])
        reach = common.reachable_from(~occ, goal)
        mask = reach.copy()
        mask[goal] = False
        n_reach = int(mask.sum())
        here = []

        def add(**r):
            r.update(map=map_name, goal=list(goal))
            r["flat_pct"] = 100.0 * r["stuck_cells"] / max(n_reach, 1)
            here.append(r)

        # --- the references (and spsolve as a competitor)
        refs = {}
        for sform, (wall, gval) in VALUES.items():
            common.progress(f"{map_name}: assemble + spsolve ({sform})")
            t0 = time.perf_counter()
            a, b, idx, values = assemble(occ, goal, wall, gval)
            a_csc = a.tocsc()
            t_asm = time.perf_counter() - t0
            t = common.time_call(lambda: spla.spsolve(a_csc, b), repeats=repeats)
            field = to_grid(t["result"], idx, values)
            refs[sform] = dict(a=a, b=b, idx=idx, values=values, field=field, psi=psi_of(field, sform), asm=t_asm)
            add(solver="scipy spsolve", formulation=sform, tol=None, setup_s=t_asm, solve_s=t["median_s"],
                total_s=t_asm + t["median_s"], compile_s=None, max_abs_err=0.0, max_rel_err=None,
                stuck_cells=common.stuck_cells(field, occ, reach, goal, sform == "paper"), note="reference")
        # psi references (abs error in the same linear variable); the relative error of psi is
        # always against the flipped solve, which keeps relative precision where phi is flat
        ref_psi = {"paper": refs["paper"]["psi"], **{f: refs["flipped"]["psi"] for f in ("flipped", "log", "extended")}}
        for r in here:  # the references' own relative error of psi
            r["max_rel_err"] = errors(refs[r["formulation"]]["psi"], refs[r["formulation"]]["psi"], mask,
                                      refs["flipped"]["psi"])[1]

        # --- hpf
        targets = {}
        for form in forms:
            common.progress(f"{map_name}: hpf {args.method} {form} omega {omega}")
            kw = dict(method=args.method, omega=omega, formulation=form, throw=False)
            t = common.time_call(lambda: hpf.solve(occ, goal, **kw), repeats=repeats,
                                 warmup=lambda: hpf.solve(occ, goal, max_iters=common.warm_iters(method=args.method), **kw))
            sol = t["result"]
            psi = psi_of(sol.potential, form)
            err, rel = errors(psi, ref_psi[form], mask, refs['flipped']['psi'])
            targets[form] = err
            add(solver=f"hpf {args.method}", formulation=form, tol=sol.tol, setup_s=0.0, solve_s=t["median_s"],
                total_s=t["median_s"], compile_s=t["compile_s"], max_abs_err=err, max_rel_err=rel,
                stuck_cells=int(sol.stuck_cells), omega=float(sol.omega), iterations=int(sol.iterations),
                note=common.status_name(sol.status))
        # peers are matched to hpf's error in the same linear variable
        target = {"paper": targets.get("paper"), "flipped": min([targets[f] for f in forms if f != "paper"] or [None],
                                                               key=lambda v: np.inf if v is None else v)}

        # --- pyamg
        if pyamg is not None and not args.no_amg:
            for sform in VALUES:
                if target[sform] is None:
                    continue
                a, b = refs[sform]["a"], refs[sform]["b"]
                for amg_name, build in (("pyamg ruge_stuben", pyamg.ruge_stuben_solver),
                                        ("pyamg smoothed_aggr", pyamg.smoothed_aggregation_solver)):
                    common.progress(f"{map_name}: {amg_name} ({sform})")
                    t_setup = common.time_call(lambda: build(a), repeats=repeats)
                    ml = t_setup["result"]

                    def run(tol):
                        x = ml.solve(b, tol=tol, accel="cg", maxiter=1000)
                        return to_grid(x, refs[sform]["idx"], refs[sform]["values"])

                    tol, err, met = calibrate(run, max(target[sform], 1e-300), ref_psi[sform], mask, sform)
                    t = common.time_call(lambda: run(tol), repeats=repeats)
                    field = t["result"]
                    _, rel = errors(psi_of(field, sform), ref_psi[sform], mask, refs['flipped']['psi'])
                    add(solver=amg_name, formulation=sform, tol=tol, setup_s=t_setup["median_s"], solve_s=t["median_s"],
                        total_s=t_setup["median_s"] + t["median_s"], compile_s=None, max_abs_err=err, max_rel_err=rel,
                        stuck_cells=common.stuck_cells(field, occ, reach, goal, sform == "paper"),
                        note="matched" if met else "target not reached")

        # --- jax cg
        if not args.no_cg:
            for sform, (wall, gval) in VALUES.items():
                if target[sform] is None:
                    continue
                common.progress(f"{map_name}: jax cg ({sform})")
                cg = make_cg(occ, goal, wall, gval)
                maxiter = args.cg_maxiter
                t0 = time.perf_counter()
                common.block(cg(1e-4, maxiter))
                t_first = time.perf_counter() - t0

                def run(tol):
                    return np.asarray(common.block(cg(tol, maxiter)))

                tol, err, met = calibrate(run, max(target[sform], 1e-300), ref_psi[sform], mask, sform)
                t = common.time_call(lambda: cg(tol, maxiter), repeats=repeats)
                field = np.asarray(t["result"])
                _, rel = errors(psi_of(field, sform), ref_psi[sform], mask, refs['flipped']['psi'])
                add(solver="jax cg", formulation=sform, tol=tol, setup_s=0.0, solve_s=t["median_s"],
                    total_s=t["median_s"], compile_s=max(t_first - t["median_s"], 0.0), max_abs_err=err,
                    max_rel_err=rel, stuck_cells=common.stuck_cells(field, occ, reach, goal, sform == "paper"),
                    note="matched" if met else "target not reached")

        common.print_table(here, ["solver", "formulation", "tol", ("setup_s", "setup s"), ("solve_s", "solve s"),
                                  ("total_s", "total s"), ("compile_s", "compile s"), ("max_abs_err", "max err"),
                                  ("max_rel_err", "max rel err"), ("iterations", "sweeps"), ("stuck_cells", "stuck"), ("flat_pct", "flat %"),
                                  "note"],
                           f"{map_name} ({occ.shape[0]}x{occ.shape[1]}), goal {pair['name']} {goal}, "
                           f"{n_reach} reachable free cells")
        hp = [r for r in here if r["solver"].startswith("hpf")]
        peers = [r for r in here if not r["solver"].startswith("hpf")]
        rr = []
        for h in hp:
            lin = "paper" if h["formulation"] == "paper" else "flipped"
            for q in peers:
                if q["formulation"] != lin:
                    continue
                rr.append(dict(map=map_name, hpf=f"{h['solver']} {h['formulation']}", peer=f"{q['solver']} {q['formulation']}",
                               hpf_s=h["total_s"], peer_s=q["total_s"], ratio_total=h["total_s"] / q["total_s"],
                               ratio_solve=h["solve_s"] / q["solve_s"], hpf_stuck=h["stuck_cells"],
                               peer_stuck=q["stuck_cells"]))
        common.print_table(rr, [("hpf", "hpf"), ("peer", "peer"), ("hpf_s", "hpf s"), ("peer_s", "peer s (total)"),
                                ("ratio_total", "hpf/peer total"), ("ratio_solve", "hpf/peer solve only"),
                                ("hpf_stuck", "hpf stuck"), ("peer_stuck", "peer stuck")],
                           f"{map_name}: time ratios (headline; below 1 means hpf is faster)")
        rows.extend(here)
        ratio_rows.extend(rr)

    payload = dict(benchmark=NAME, machine=m, settings=settings, rows=rows, ratios=ratio_rows)
    res.write_json(payload)
    res.write_csv(rows)
    res.write_csv(ratio_rows, f"{NAME}_ratios.csv")
    if not args.no_plots and rows:
        fig, ax = res.figure()
        if fig is not None:
            labels = [f"{r['map']} {r['solver']} {r['formulation']}" for r in rows]
            ax.barh(np.arange(len(rows)), [r["total_s"] for r in rows])
            ax.set_yticks(np.arange(len(rows)), labels, fontsize=6)
            ax.set_xscale("log")
            ax.set_xlabel("seconds to solution (median, setup included)")
            ax.set_title("hpf and peers at matched accuracy")
            res.save_figure(fig, f"{NAME}.png")
    res.report()
    return payload


if __name__ == "__main__":
    main()
