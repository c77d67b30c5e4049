"""Batches split over several (simulated) devices equal the unsharded solve.

The device count is fixed when JAX starts, so the checks run in one subprocess started with
``XLA_FLAGS=--xla_force_host_platform_device_count=4``; it prints a JSON report that the
tests below read. Small maps and "sor" keep the compiles short. Several hosts cannot be tested
here (see the docstring of ``hpf_jax.sharding``).
"""

import json
import os
import subprocess
import sys
import textwrap

import pytest

CODE = textwrap.dedent(
    r"""
    import json, re
    import jax
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec as P
    import hpf_jax as hpf
    from hpf_jax import sharding, Status
    import hpf_jax._solve as solve_mod
    from hpf_jax.solvers import core

    out = {"devices": len(jax.devices()), "x64": bool(jax.config.jax_enable_x64)}
    H, W = 16, 20

    def random_map(rng, open_room=False):
        occ = np.zeros((H, W), bool) if open_room else rng.random((H, W)) < 0.15
        if not open_room:
            r, c = rng.integers(2, H - 4), rng.integers(2, W - 6)
            occ[r:r + 2, c:c + 4] = True
        occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
        free = np.argwhere(~occ)
        goal = free[rng.integers(len(free))]
        start = free[rng.integers(len(free))]
        return occ, goal, start

    rng = np.random.default_rng(9)
    maps = [random_map(rng, open_room=(i == 3)) for i in range(8)]
    occ = np.stack([m[0] for m in maps])
    goals = np.stack([m[1] for m in maps]).astype(np.int32)
    starts = np.stack([m[2] for m in maps]).astype(np.int32)
    FIELDS = ("potential", "occupied", "reachable", "goal", "iterations", "change", "best_change",
              "best_iteration", "status", "stuck_cells", "omega", "omega_iterations",
              "held_iterations")

    def same(a, b):
        return all(np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f))) for f in FIELDS)

    def same_path(p, q):
        return (np.array_equal(p.buffer, q.buffer) and np.array_equal(p.lengths, q.lengths)
                and np.array_equal(p.codes, q.codes))

    kw = dict(method="sor", formulation="paper", throw=False, check_every=1)  # distinct sweep counts per map

    # 1. caller-sharded input, 8 maps on 4 devices
    mesh = Mesh(np.array(jax.devices()), ("maps",))
    shd = NamedSharding(mesh, P("maps"))
    ref = hpf.solve(occ, goals, **kw)
    occ_s = jax.device_put(occ, shd)
    sol = hpf.solve(occ_s, goals, **kw)
    out["caller_equal"] = same(sol, ref)
    out["caller_iterations"] = np.asarray(sol.iterations).tolist()
    out["caller_specs"] = sorted({str(tuple(getattr(sol, f).sharding.spec)) for f in FIELDS})
    out["caller_same_sharding"] = all(
        getattr(sol, f).sharding.is_equivalent_to(occ_s.sharding, getattr(sol, f).ndim) for f in FIELDS)
    out["caller_shards"] = sorted(
        (s.device.id, list(s.data.shape)) for s in sol.potential.addressable_shards)
    # the compiled sweep loop: per-device shapes (2 maps each) and no communication in it
    fns = solve_mod._compiled("sor", "paper", 0, False, 8)
    plan = sharding.plan_for(occ_s)
    wrapped = plan.wrap_solver(fns, solve_mod.BATCHED_ARGS)
    reach = np.stack([core.reachable_host(o, g) for o, g in zip(occ, goals)])
    g_s, r_s, om_s, oi_s, lim_s = plan.place(goals, reach, np.full(8, 1.85), np.zeros(8, np.int32),
                                             np.full(8, 10, np.int32))
    problem = wrapped["problem"](occ_s, g_s, r_s)
    state = wrapped["init"](problem)
    hlo = wrapped["run"].lower(state, problem, om_s, 1e-16, np.int32(200), lim_s).compile().as_text()
    out["hlo_collectives"] = sorted(set(re.findall(r"all-reduce|all-gather|all-to-all|collective-permute", hlo)))
    # a 16x20 map is padded to 20x24 (at least one wall row and column), whose 16 sub-lattices
    # phi[a::4, b::4] are 5x6: 2 maps of them per device
    out["hlo_has_local_batch"] = "f64[2,5,6]" in hlo and "f64[8,5,6]" not in hlo
    out["hlo_has_while"] = "while(" in hlo
    # chunked run (progress) gives the same result
    seen = []
    sol_p = hpf.solve(occ_s, goals, progress=lambda k, c: seen.append(k), **kw)
    out["progress_equal"] = same(sol_p, ref) and len(seen) > 0
    # trace follows the sharding of the Solution
    out["trace_equal"] = same_path(hpf.trace(sol, starts), hpf.trace(ref, starts))

    # 2. devices="all" with 6 maps on 4 devices (padded to 8, padding dropped)
    ref6 = hpf.solve(occ[:6], goals[:6], **kw)
    sol6 = hpf.solve(occ[:6], goals[:6], devices="all", **kw)
    out["all6_equal"] = same(sol6, ref6)
    out["all6_shape"] = list(sol6.potential.shape)
    out["all6_trace_equal"] = same_path(hpf.trace(sol6, starts[:6], devices="all"), hpf.trace(ref6, starts[:6]))
    out["int2_equal"] = same(hpf.solve(occ[:6], goals[:6], devices=2, **kw), ref6)

    # 3. the maps that do not converge within max_iters (the slowest: one sweep short of
    # their count) spoil nothing
    its = np.asarray(ref6.iterations)
    limit = int(its.max()) - 1
    cut = [int(i) for i in np.flatnonzero(its > limit)]
    out["bad_limit"] = [limit, its.tolist()]
    bad_ref = hpf.solve(occ[:6], goals[:6], max_iters=limit, **kw)
    bad = hpf.solve(occ[:6], goals[:6], max_iters=limit, devices="all", **kw)
    st = np.asarray(bad.status)
    out["bad_equal"] = same(bad, bad_ref)
    out["bad_worst_status"] = sorted({Status(int(st[i])).name for i in cut})
    out["bad_others_ok"] = bool(np.all(np.delete(np.asarray(bad.ok), cut))) and len(cut) < 6
    out["bad_others_equal_converged"] = all(
        np.array_equal(np.asarray(bad.potential[i]), np.asarray(ref6.potential[i]))
        for i in range(6) if i not in cut)
    try:
        hpf.solve(occ[:6], goals[:6], max_iters=limit, devices="all", **{**kw, "throw": True})
        out["bad_raises"] = False
    except hpf.SolveError as e:
        out["bad_raises"] = f"maps {cut}" in str(e)

    # a single map ignores devices=
    one = hpf.solve(occ[0], tuple(goals[0]), devices="all", **kw)
    out["single_equal"] = np.array_equal(np.asarray(one.potential), np.asarray(ref.potential[0]))
    print("JSON" + json.dumps(out))
    """
)


@pytest.fixture(scope="module")
def report():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_ENABLE_X64="1",
               JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", CODE], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("JSON")][-1]
    return json.loads(line[4:])


def test_four_simulated_devices(report):
    assert report["devices"] == 4 and report["x64"]


def test_caller_sharded_batch_is_bit_identical_and_stays_sharded(report):
    assert report["caller_equal"]
    assert len(set(report["caller_iterations"])) > 1  # the maps really stop at different sweeps
    assert report["caller_specs"] == ["('maps',)"]
    assert report["caller_same_sharding"]
    assert report["caller_shards"] == [[d, [2, 16, 20]] for d in range(4)]


def test_sweep_loop_runs_per_device_without_communication(report):
    assert report["hlo_has_while"] and report["hlo_has_local_batch"]
    assert report["hlo_collectives"] == []


def test_progress_chunks_and_trace_follow_the_sharding(report):
    assert report["progress_equal"]
    assert report["trace_equal"]


def test_batch_not_divisible_by_the_device_count(report):
    assert report["all6_equal"] and report["all6_shape"] == [6, 16, 20]
    assert report["all6_trace_equal"]
    assert report["int2_equal"]
    assert report["single_equal"]


def test_one_bad_map_does_not_spoil_the_others(report):
    assert report["bad_equal"], report["bad_limit"]
    assert report["bad_worst_status"] == ["MAX_ITERS"], report["bad_limit"]
    assert report["bad_others_ok"] and report["bad_others_equal_converged"]
    assert report["bad_raises"]
