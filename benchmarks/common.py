"""Shared pieces of the benchmarks: machine description, timing, tables, results, progress.

Timing rules (every benchmark follows them):

1. Warm up first. The compile time is reported apart: the time of the first call minus the
   time of a warm call of the same thing (for solves, both with ``max_iters=warm_iters(n)``,
   so the compile is measured without paying a whole solve twice).
2. ``jax.block_until_ready`` on every result before the clock stops (JAX dispatches
   asynchronously, so without it only the dispatch is timed).
3. The median of ``--repeats`` warm calls is the figure; min and max are kept in the JSON.
4. Competitors run side by side in the same process, and the figures compared are ratios.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import datetime
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
#: ``../shared`` beside the repository (the real maps live there; absent on a fresh clone).
SHARED = Path(__file__).resolve().parents[2] / "shared"

_T0 = time.perf_counter()


# ---------------------------------------------------------------- the machine


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine() -> dict:
    """What the figures were measured on."""
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count()
    devices = [str(d) for d in jax.devices()]
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "cores_usable": usable,
        "jax": jax.__version__,
        "jaxlib": getattr(getattr(jax, "lib", None), "__version__", None) or _jaxlib_version(),
        "backend": jax.default_backend(),
        "devices": devices,
        "x64": bool(jax.config.jax_enable_x64),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "platform": platform.platform(),
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
    }


def _jaxlib_version():
    try:
        import jaxlib

        return jaxlib.__version__
    except Exception:  # pragma: no cover
        return None


def machine_lines(m: dict | None = None) -> list[str]:
    m = m or machine()
    return [
        f"machine: {m['cpu']}, {m['cores']} cores ({m['cores_usable']} usable)",
        f"jax {m['jax']} (backend {m['backend']}, x64 {m['x64']}), devices {', '.join(m['devices'])}",
        f"date: {m['date']}, python {m['python']}, numpy {m['numpy']}",
    ]


# ---------------------------------------------------------------- progress


def progress(msg: str) -> None:
    """A line on stderr with the elapsed time, so long runs show where they are."""
    print(f"[{time.perf_counter() - _T0:8.1f} s] {msg}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------- timing


@contextlib.contextmanager
def one_loop():
    """Inside: a batch solves as one vmapped loop over all its maps (what an accelerator
    runs), not in the CPU's one slot (``hpf_jax._batch.default_width``)."""
    from hpf_jax import _batch

    saved = _batch.default_width
    _batch.default_width = lambda n_maps: n_maps
    try:
        yield
    finally:
        _batch.default_width = saved


def block(x):
    """``jax.block_until_ready`` on every JAX array inside x (a pytree, a Solution...)."""
    return jax.block_until_ready(x)


def timed(fn, *args, **kwargs):
    """(seconds, result) of one call, blocked until ready."""
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    block(out)
    return time.perf_counter() - t0, out


def warm_iters(max_iters: int = 200_000, check_every: int = 8, method: str = "sor") -> int:
    """The ``max_iters`` of a cheap solve that compiles what a solve of ``max_iters`` sweeps
    runs: the loop of whole stretches of ``check_every`` sweeps, and the tail of single
    sweeps only where ``max_iters`` is not a whole number of stretches (the tail is
    compiled apart, on first use). ``max_iters=1`` would compile the tail alone. The direct
    method's limit on factorizations is traced: 1 compiles its whole solve."""
    if method == "direct":
        return 1
    if max_iters <= check_every:
        return max_iters
    return check_every + max_iters % check_every


def time_call(fn, *, repeats: int = 3, warmup=None) -> dict:
    """Median of ``repeats`` warm calls of ``fn()``.

    ``warmup``: a cheap call that compiles the same code (a solve with ``warm_iters``);
    it is run twice, and ``compile_s`` is the first time minus the second. Without it, ``fn``
    itself is the warm-up and ``compile_s`` is its first time minus the median.

    Returns a dict: ``median_s``, ``min_s``, ``max_s``, ``times_s``, ``compile_s``, ``result``
    (the last call's).
    """
    if warmup is not None:
        first, _ = timed(warmup)
        second, _ = timed(warmup)
        compile_s = max(first - second, 0.0)
        first_fn = None
    else:
        first_fn, _ = timed(fn)
    times, out = [], None
    for _ in range(max(int(repeats), 1)):
        t, out = timed(fn)
        times.append(t)
    med = statistics.median(times)
    if warmup is None:
        compile_s = max(first_fn - med, 0.0)
    return dict(median_s=med, min_s=min(times), max_s=max(times), times_s=times,
                compile_s=compile_s, result=out)


# ---------------------------------------------------------------- tables


def fmt(v, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if v == 0:
            return "0"
        a = abs(v)
        if a >= 1e5 or a < 1e-3:
            return f"{v:.{max(digits - 2, 1)}e}"
        return f"{v:.{digits}g}"
    return str(v)


def table(rows: list[dict], columns: list, title: str | None = None) -> str:
    """A plain-text table. ``columns``: keys, or (key, header) pairs."""
    cols = [(c, c) if isinstance(c, str) else tuple(c) for c in columns]
    cells = [[fmt(r.get(k)) for k, _ in cols] for r in rows]
    widths = [max([len(h)] + [len(row[i]) for row in cells]) for i, (_, h) in enumerate(cols)]
    out = []
    if title:
        out.append(title)
    out.append("  ".join(h.rjust(w) for (_, h), w in zip(cols, widths)))
    out.append("  ".join("-" * w for w in widths))
    for row in cells:
        out.append("  ".join(c.rjust(w) for c, w in zip(row, widths)))
    return "\n".join(out)


def print_table(rows, columns, title=None) -> None:
    print(table(rows, columns, title), flush=True)
    print(flush=True)


def print_header(name: str, m: dict, settings: dict) -> None:
    print(f"== benchmarks.{name} ==")
    for line in machine_lines(m):
        print(line)
    print("settings: " + ", ".join(f"{k}={v}" for k, v in settings.items()))
    print(flush=True)


# ---------------------------------------------------------------- results


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else str(v)  # JSON has no NaN/inf
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, Path):
        return str(x)
    return x


class Results:
    """The results folder of one benchmark: ``<out>/<name>.json``, CSVs and PNG plots."""

    def __init__(self, name: str, out=None):
        self.name = name
        self.dir = Path(out) if out else RESULTS / name
        self.dir.mkdir(parents=True, exist_ok=True)
        self.files: list[str] = []

    def path(self, filename: str) -> Path:
        return self.dir / filename

    def write_json(self, payload: dict, filename: str | None = None) -> Path:
        p = self.path(filename or f"{self.name}.json")
        p.write_text(json.dumps(_jsonable(payload), indent=1))
        self.files.append(str(p))
        return p

    def write_csv(self, rows: list[dict], filename: str | None = None) -> Path | None:
        p = self.path(filename or f"{self.name}.csv")
        if not rows:
            return None
        keys = list(dict.fromkeys(k for r in rows for k in r))
        with p.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            for r in rows:
                w.writerow({k: _csv_cell(r.get(k)) for k in keys})
        self.files.append(str(p))
        return p

    def figure(self):
        """A new matplotlib (Agg) figure and axes, or (None, None) without matplotlib."""
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except Exception:  # pragma: no cover - matplotlib is an extra
            return None, None
        return plt.subplots(figsize=(7, 4.5))

    def save_figure(self, fig, filename: str) -> Path | None:
        if fig is None:
            return None
        import matplotlib.pyplot as plt

        p = self.path(filename)
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        self.files.append(str(p))
        return p

    def report(self) -> None:
        print(f"results written to {self.dir}: " + ", ".join(Path(f).name for f in self.files))

    def write_all(self, payload: dict) -> dict:
        """The usual ending of a benchmark: its JSON, the CSV of ``payload["rows"]``, the
        report line; returns ``payload``."""
        self.write_json(payload)
        self.write_csv(payload["rows"])
        self.report()
        return payload


def _csv_cell(v):
    if isinstance(v, (list, tuple, np.ndarray)):
        return json.dumps(_jsonable(v))
    if isinstance(v, (np.floating, float)):
        return repr(float(v))
    return v


# ---------------------------------------------------------------- arguments


def parser(name: str, description: str, *, repeats: int = 3) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python -m benchmarks.{name}", description=description)
    p.add_argument("--quick", action="store_true", help="tiny inputs, one repeat: a smoke test")
    p.add_argument("--repeats", type=int, default=None, help=f"timed repeats, median reported (default {repeats}; 1 with --quick)")
    p.add_argument("--out", default=None, help=f"results folder (default benchmarks/results/{name}/)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(_default_repeats=repeats)
    return p


def repeats_of(args) -> int:
    if args.repeats is not None:
        return max(int(args.repeats), 1)
    return 1 if args.quick else args._default_repeats


def split_list(s: str | None) -> list[str] | None:
    if s is None:
        return None
    return [x.strip() for x in s.split(",") if x.strip()]


def omega_arg(s: str):
    """"1.85" -> 1.85, "auto" -> "auto"."""
    s = str(s).strip()
    return "auto" if s.lower() == "auto" else float(s)


def require_x64() -> None:
    jax.config.update("jax_enable_x64", True)


# ---------------------------------------------------------------- fields


def reachable_from(free: np.ndarray, goal) -> np.ndarray:
    """Free cells 4-connected to the goal (the map's edge cells are ordinary cells)."""
    from hpf_jax import mapgen

    free = np.array(free, bool)
    d = mapgen.bfs_distances(free, tuple(int(v) for v in goal))
    return np.asarray(d) >= 0


def stuck_cells(field, occupied, reachable, goal, descend: bool) -> int:
    """The rule of ``Solution.stuck_cells``, for any field: reachable free cells other than
    the goal with no strictly better free 4-neighbour (lower if ``descend``, else higher)."""
    p = np.asarray(field, np.float64)
    free = ~np.asarray(occupied, bool)
    reach = np.asarray(reachable, bool) & free
    h, w = p.shape
    worst = np.inf if descend else -np.inf
    pad = np.pad(np.where(free, p, worst), 1, constant_values=worst)
    better = np.zeros((h, w), bool)
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        nb = pad[1 + dr:1 + dr + h, 1 + dc:1 + dc + w]
        with np.errstate(invalid="ignore"):
            better |= (nb < p) if descend else (nb > p)
    mask = reach & ~better
    mask[int(goal[0]), int(goal[1])] = False
    return int(mask.sum())


def with_border(occ) -> np.ndarray:
    occ = np.array(occ, bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return occ


def status_name(code) -> str:
    from hpf_jax import Status

    return Status(int(code)).name


def first_below(history, threshold: float):
    """1-based sweep of the first change below threshold in a Solution.history, or None."""
    h = np.asarray(history, np.float64)
    idx = np.flatnonzero(h < threshold)
    return int(idx[0]) + 1 if idx.size else None
