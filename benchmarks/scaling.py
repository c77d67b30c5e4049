"""Throughput of one batch split over 1, 2 and 4 devices (``hpf.solve(..., devices="all")``).

    python -m benchmarks.scaling [--quick] [--devices 1,2,4] [--batch 32] [--sweeps 200]

The device count is fixed when JAX starts, so each count runs in its own subprocess with
``XLA_FLAGS=--xla_force_host_platform_device_count=N`` (on a GPU machine with several GPUs,
``--real`` uses the first N real devices instead). The same batch (the project's ``small64``
map, or ``room1`` without ``--quick``, with B random goals) is solved with a fixed number of
sweeps (``max_iters=--sweeps``, tol 1e-300, patience 2**30) so that the figure is per-sweep
throughput: maps/s, and the speed-up against one device. Each worker also checks that its
potentials equal the one-device run's bit for bit.

On a CPU the simulated devices share the machine's cores: XLA already spreads one device's
work over the cores, so on a 2-core machine this is a functional check of the sharding, not a
measurement of scaling; real scaling needs real devices (several GPUs, or several hosts).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from . import common  # noqa: E402

NAME = "scaling"


def _batch(quick: bool, b: int):
    from hpf_jax.io import project_map

    base = project_map("small64" if quick else "room1").grid
    one = np.broadcast_to(base, (b,) + base.shape)
    rng = np.random.default_rng(0)
    inner = common.with_border(base)
    free = np.argwhere(~inner)
    goals = free[rng.integers(len(free), size=b)].astype(np.int32)
    return np.ascontiguousarray(one), goals


def worker(args) -> dict:
    """One device count, in this process (started with the XLA flag set)."""
    import hpf_jax as hpf

    real = os.environ.get("HPF_SCALING_DEVICES")
    n = int(real) if real else len(jax.devices())
    occ, goals = _batch(args.quick, args.batch)
    kw = dict(method=args.method, formulation=args.formulation, omega=1.85, throw=False,
              tol=1e-300, patience=2 ** 30, devices=n if real else "all")
    t = common.time_call(lambda: hpf.solve(occ, goals, max_iters=args.sweeps, **kw), repeats=args.reps,
                         warmup=lambda: hpf.solve(occ, goals, max_iters=1, **kw))
    sol = t["result"]
    shards = sol.potential.addressable_shards
    digest = hashlib.sha256(np.asarray(sol.potential).tobytes()).hexdigest()
    sec = t["median_s"]
    return dict(devices=n, batch=args.batch, per_device=-(-args.batch // n), sweeps=args.sweeps,
                seconds=sec, min_s=t["min_s"], max_s=t["max_s"], compile_s=t["compile_s"],
                maps_per_s=args.batch / sec, shard_devices=len({s.device.id for s in shards}),
                shard_rows=sorted({int(s.data.shape[0]) for s in shards}), sharding=str(sol.potential.sharding),
                sha256=digest, machine_devices=[str(d) for d in jax.devices()])


def main(argv=None) -> dict:
    p = common.parser(NAME, "Maps per second of one batch on 1, 2, 4 (simulated) devices.", repeats=3)
    p.add_argument("--devices", default="1,2,4", help="device counts, each in its own process (default 1,2,4)")
    p.add_argument("--batch", type=int, default=None, help="maps in the batch (default 32; 8 with --quick)")
    p.add_argument("--sweeps", type=int, default=None, help="fixed sweeps per solve (default 200; 20 with --quick)")
    p.add_argument("--method", default="sor")
    p.add_argument("--formulation", default="paper")
    p.add_argument("--real", action="store_true", help="use real devices (no XLA host-device flag)")
    p.add_argument("--worker", action="store_true", help=argparse_hidden())
    args = p.parse_args(argv)
    args.reps = common.repeats_of(args)
    args.batch = args.batch or (8 if args.quick else 32)
    args.sweeps = args.sweeps or (20 if args.quick else 200)
    if args.worker:
        print("JSON" + json.dumps(worker(args)), flush=True)
        return {}

    counts = [int(c) for c in common.split_list(args.devices)]
    m = common.machine()
    res = common.Results(NAME, args.out)
    settings = dict(map="small64" if args.quick else "room1", batch=args.batch, sweeps=args.sweeps,
                    method=args.method, formulation=args.formulation, devices=counts,
                    repeats=args.reps, simulated=not args.real)
    common.print_header(NAME, m, settings)
    rows = []
    for n in counts:
        common.progress(f"{n} device(s): batch {args.batch}, {args.sweeps} sweeps")
        env = dict(os.environ, JAX_ENABLE_X64="1")
        if not args.real:
            flags = [f for f in env.get("XLA_FLAGS", "").split() if "xla_force_host_platform_device_count" not in f]
            env["XLA_FLAGS"] = " ".join(flags + [f"--xla_force_host_platform_device_count={n}"])
            env["JAX_PLATFORMS"] = "cpu"
        cmd = [sys.executable, "-m", "benchmarks.scaling", "--worker", "--batch", str(args.batch),
               "--sweeps", str(args.sweeps), "--repeats", str(args.reps), "--method", args.method,
               "--formulation", args.formulation] + (["--quick"] if args.quick else [])
        if args.real:
            env["HPF_SCALING_DEVICES"] = str(n)
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True,
                              cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        if proc.returncode != 0:
            raise RuntimeError(f"worker for {n} devices failed:\n{proc.stderr[-3000:]}")
        rows.append(json.loads([ln for ln in proc.stdout.splitlines() if ln.startswith("JSON")][-1][4:]))
    base = rows[0]
    for r in rows:
        r["speedup_vs_first"] = base["seconds"] / r["seconds"]
        r["same_as_first"] = r["sha256"] == base["sha256"]
    common.print_table(rows, [("devices", "devices"), ("per_device", "maps/device"), ("seconds", "s (median)"),
                              ("maps_per_s", "maps/s"), ("speedup_vs_first", f"vs {base['devices']} dev"),
                              ("shard_devices", "shards on"), ("same_as_first", "bit-identical"),
                              ("compile_s", "compile s")],
                       f"{settings['map']}, batch {args.batch}, {args.sweeps} fixed sweeps, {args.method} "
                       f"{args.formulation}, devices='all'")
    if not args.real:
        print(f"note: the simulated CPU devices share the {m['cores_usable']} usable core(s) of this machine: "
              "this checks that the batch is split and the results are unchanged; it is not a measurement "
              "of scaling.\n")
    payload = dict(benchmark=NAME, machine=m, settings=settings, rows=rows)
    return res.write_all(payload)


def argparse_hidden():
    import argparse

    return argparse.SUPPRESS


if __name__ == "__main__":
    main()
