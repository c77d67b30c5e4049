"""The ``hpf-jax`` command line: ``plan``, ``solve``, ``scen``, ``demo`` and ``voxels`` (3D).

Errors are one line on stderr (``hpf-jax: error: ...``) with exit code 2 for usage or input
errors (bad options, maps, cells, folders) and 1 when the work ran and failed (a solve that
did not converge, a path that does not reach its goal, an unreachable start); never a
traceback. Everything that can be checked cheaply is checked before the solve.

Progress is one line on stderr rewritten in place, shown only when stderr is a terminal and
``--quiet`` is not given; notes (``hpf-jax: note: ...``) say when a solve is expected to take
minutes, before it starts.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import re
import sys
import threading
import time

PROG = "hpf-jax"


class UsageError(Exception):
    """Bad command line or input: exit code 2."""


class Failure(Exception):
    """The work ran but failed (solve did not converge, path not found): exit code 1."""


#: a word that starts like a negative number ("-1.8,-0.8", "-.5,2"): a value, never an option
_NEGATIVE_VALUE = re.compile(r"-\.?\d")


def join_negative_values(argv) -> list:
    """``argv`` with each option followed by a negative value joined to it, ``--goal -1.8,-0.8``
    as ``--goal=-1.8,-0.8``: argparse takes a word starting with "-" for an option unless it is
    one plain number, and no option here starts with a digit. Words after ``--`` are left."""
    out = []
    for a in argv:
        prev = out[-1] if out else ""
        if ("--" not in out and _NEGATIVE_VALUE.match(a) and prev.startswith("--") and len(prev) > 2
                and "=" not in prev):
            out[-1] = f"{prev}={a}"
        else:
            out.append(a)
    return out


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message
        raise UsageError(message)

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else args
        return super().parse_known_args(join_negative_values(list(args)), namespace)


# ---------------------------------------------------------------- argument types


def _pair(text):
    """Two finite numbers "A,B": a cell ROW,COL, or X,Y metres with ``--units m``."""
    parts = str(text).replace(" ", "").split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected ROW,COL (or X,Y with --units m), got {text!r}")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two numbers ROW,COL (or X,Y), got {text!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return tuple(vals)


def _omega(text):
    if str(text).lower() == "auto":
        return "auto"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"omega must be a number in [0.01, 2) or 'auto', got {text!r}") from None


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _spelled(names):
    """An argument type that takes any case of ``names`` and gives the name as spelled there
    (the library's spelling); anything else is left for ``choices`` to refuse."""
    by_lower = {str(n).lower(): n for n in names}

    def parse(text):
        return by_lower.get(str(text).lower(), text)

    return parse


def _devices(text):
    if str(text).lower() == "all":
        return "all"
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'all' or a number of devices, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected 'all' or a positive number of devices, got {text!r}")
    return v


# ---------------------------------------------------------------- options, declared once


def solver_defaults() -> dict:
    """The defaults of the solver options, all read from one place, the fields of the
    library's ``SolverSettings`` (which ``hpf.solve`` and ``hpf.plan`` use too); ``method``
    None means ``default_method()``, resolved at run time ("direct" on the CPU, "sor" on an
    accelerator), ``omega`` None the method's own default (1.85; 1 for "gs")."""
    from .solvers import SolverSettings

    lib = {f.name: f.default for f in dataclasses.fields(SolverSettings)}
    out = {k: lib[k] for k in ("method", "omega", "formulation", "tol", "max_iters", "patience")}
    out["devices"] = None
    return out


def add_solver_options(sp):
    """Add the solver options (method, omega, formulation, tol, max-iters, patience, devices)
    and ``--quiet`` to the subparser ``sp``; every 2D command that solves calls this."""
    from .formulations import FORMULATIONS
    from .solvers import METHODS, SWEEP_METHODS

    d = solver_defaults()
    g = sp.add_argument_group("solver options")
    g.add_argument("--method", type=_spelled(METHODS), default=d["method"], choices=list(METHODS),
                   help="solver method, any case (default: direct on the CPU, sor on an accelerator)")
    g.add_argument("--omega", type=_omega, default=d["omega"], metavar="OMEGA",
                   help="relaxation factor in [0.01, 2) or 'auto' (iterative methods only; default 1.85)")
    g.add_argument("--formulation", type=_spelled(FORMULATIONS), default=d["formulation"],
                   choices=list(FORMULATIONS),
                   help=f"potential formulation (default {d['formulation']})")
    add_stopping_options(g)
    g.add_argument("--devices", type=_devices, default=d["devices"], metavar="all|N",
                   help="split a batch of maps over devices, 'all' or a number (iterative methods "
                   f"{', '.join(SWEEP_METHODS)} only; a single map runs on one device)")
    add_quiet_option(sp)


def add_stopping_options(g):
    """Add ``--tol``, ``--max-iters`` and ``--patience`` (the stopping rule, with the library's
    defaults) to the parser or argument group ``g``: the 2D commands' and ``voxels``'."""
    from .solvers import direct

    d = solver_defaults()
    g.add_argument("--tol", type=float, default=d["tol"],
                   help="iterative methods: stop when the change between sweeps is below this "
                   f"(default {d['tol']:g}; the direct method has no sweeps and does not use it)")
    g.add_argument("--max-iters", type=_positive_int, default=d["max_iters"],
                   help=f"iterative methods: most sweeps (default {d['max_iters']}); the direct "
                   f"method: most factorizations, never more than {direct.MAX_ROUNDS}")
    g.add_argument("--patience", type=_positive_int, default=d["patience"],
                   help="iterative methods: least sweeps without progress before stopping at the "
                   f"rounding floor (default {d['patience']}; not used by the direct method)")


def add_quiet_option(sp):
    """Add ``--quiet`` to the subparser ``sp``."""
    sp.add_argument("--quiet", action="store_true", help="no progress line and no notes on stderr")


def _add_map_and_goal(sp, *, units):
    sp.add_argument("map", metavar="MAP",
                    help="a map file (png, pgm, yaml, map, npy) or a project map name (room1, ...)")
    sp.add_argument("--unknown", choices=["occupied", "free"], default=None,
                    help="ROS map_server's unknown cells: occupied (the default of a .yaml map) or "
                    "free; given for a bare .pgm or .png, the image is read by map_server's default "
                    "thresholds (0.65 occupied, 0.196 free) instead of a grey threshold of 0.5")
    sp.add_argument("--goal", type=_pair, required=True, metavar="R,C",
                    help="goal cell (row, col), or (x, y) metres with --units m; negative values "
                    "work as written: --goal -1.8,-0.8")
    if units:
        sp.add_argument("--units", choices=["cells", "m"], default="cells",
                        help="what --start and --goal give: cells ROW,COL (default) or world X,Y "
                        "metres, converted with the map's resolution and origin")


SCEN_CONNECTIVITY_HELP = (
    "trace connectivity (default 8: the .scen optimal lengths are octile, diagonal steps "
    "costing sqrt 2 and never cutting a corner, which is what the 8-connected trace does and "
    "how its length is measured; a 4-connected path is up to sqrt 2 longer on open ground)")


def build_parser():
    from . import __version__

    p = _Parser(prog=PROG, description="Harmonic potential field path planning (JAX).")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    # its own dest: a subcommand's default (False) would overwrite a shared one
    p.add_argument("--quiet", dest="quiet_before", action="store_true",
                   help="no progress line and no notes on stderr (as --quiet after the command)")
    sub = p.add_subparsers(dest="command", metavar="{plan,solve,scen,demo,voxels}", parser_class=_Parser)

    sp = sub.add_parser("plan", help="solve a map and trace a path from a start to the goal")
    _add_map_and_goal(sp, units=True)
    sp.add_argument("--start", type=_pair, required=True, metavar="R,C",
                    help="start cell (row, col), or (x, y) metres with --units m; negative values "
                    "work as written: --start -1.8,-0.8")
    sp.add_argument("--connectivity", type=int, choices=[4, 8], default=8,
                    help="trace connectivity (default 8, as hpf.plan: diagonal steps that never cut "
                         "a wall's corner; 4 is the paper's descent)")
    sp.add_argument("--streamline", action="store_true",
                    help="also follow the smooth streamline of the field from the start (hpf.streamline: "
                         "points of any angle in sub-cell steps), into the output and the picture")
    sp.add_argument("--out", metavar="PICTURE.png", help="write a picture of the field and the path")
    sp.add_argument("--json", action="store_true", help="print one JSON object to stdout")
    add_solver_options(sp)

    ss = sub.add_parser("solve", help="solve a map's harmonic potential for a goal")
    _add_map_and_goal(ss, units=True)
    ss.add_argument("--save", metavar="POTENTIAL.npy", help="write the potential as .npy")
    ss.add_argument("--out", metavar="PICTURE.png", help="write a picture of the field")
    ss.add_argument("--json", action="store_true", help="print one JSON object to stdout")
    add_solver_options(ss)

    sc = sub.add_parser(
        "scen", help="plan the problems of a Moving AI .scen file, against their optimal lengths",
        description="Plan the problems of a Moving AI scenario file: problems are grouped by "
        "goal, each goal solved once (goals solved in batches of B copies of the map), every "
        "start of a goal traced on its field; prints a summary and writes one CSV row per problem.")
    sc.add_argument("scen", metavar="FILE.map.scen", help="a Moving AI scenario file")
    sc.add_argument("--map", metavar="MAP",
                    help="the map (default: the .map beside the scenario file)")
    sc.add_argument("--problems", type=_positive_int, default=None, metavar="N",
                    help="plan N problems (default all): the first N, or N spread evenly with --spread")
    sc.add_argument("--spread", action="store_true",
                    help="take the N problems evenly spread over the file (so over its buckets)")
    sc.add_argument("--csv", metavar="OUT.csv", help="write one row per problem")
    sc.add_argument("--connectivity", type=int, choices=[4, 8], default=8, help=SCEN_CONNECTIVITY_HELP)
    sc.add_argument("--batch", type=_positive_int, default=8, metavar="B",
                    help="goals solved together, as B copies of the map (default 8)")
    add_solver_options(sc)

    sd = sub.add_parser("demo", help="plan the project's start/goal pairs and draw them")
    sd.add_argument("--out", default="hpf_demo", metavar="DIR", help="folder for the pictures (default ./hpf_demo)")
    sd.add_argument("--map", default="room1", help="project map whose pairs to plan (default room1)")
    add_solver_options(sd)
    _add_voxels_parser(sub)
    return p


# ---------------------------------------------------------------- progress on stderr


PROGRESS_DELAY_S = 1.0  # a step shorter than this never shows a progress line


def _stderr_is_terminal() -> bool:
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """One status line on stderr, rewritten in place with a carriage return; nothing at all
    when disabled (``--quiet``, or stderr not a terminal).

    ``start(text)`` shows ``text`` with the elapsed seconds, refreshed by a background thread
    from ``delay`` seconds on (quick steps never show); ``detail(text)`` appends to it (the
    solve's sweep count); ``stop()`` ends the timer; ``close()`` wipes the line.
    """

    def __init__(self, enabled: bool, *, delay: float | None = None, interval: float = 0.25):
        self.enabled = bool(enabled)
        self.stream = sys.stderr
        self.delay = PROGRESS_DELAY_S if delay is None else delay
        self.interval = interval
        self._lock = threading.Lock()
        self._shown, self._last = 0, ""
        self._text, self._detail, self._t0 = "", "", 0.0
        self._stop = threading.Event()
        self._thread = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _render(self):
        text = self._text
        if self._detail:
            text += f", {self._detail}"
        text += f"  [{time.perf_counter() - self._t0:.0f} s]"
        try:
            width = os.get_terminal_size(self.stream.fileno()).columns - 1
        except (AttributeError, OSError, ValueError):
            width = 0
        text = text[:width if width >= 20 else 119]
        with self._lock:
            if text == self._last:
                return
            self.stream.write("\r" + text + " " * max(self._shown - len(text), 0))
            self.stream.flush()
            self._shown, self._last = len(text), text

    def _loop(self, stop):
        if stop.wait(self.delay):
            return
        while True:
            self._render()
            if stop.wait(self.interval):
                return

    def start(self, text: str):
        if not self.enabled:
            return
        self.stop()
        self._text, self._detail, self._t0 = text, "", time.perf_counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, args=(self._stop,), daemon=True)
        self._thread.start()

    def detail(self, text: str):
        self._detail = text

    def stop(self):
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None

    def close(self):
        self.stop()
        with self._lock:
            if self._shown:
                self.stream.write("\r" + " " * self._shown + "\r")
                self.stream.flush()
                self._shown, self._last = 0, ""

    def solve_callback(self):
        """A ``progress=`` callable for ``hpf.solve`` (None when disabled: the solve then runs
        in one piece instead of in chunks)."""
        if not self.enabled:
            return None
        return lambda k, change: self.detail(f"sweep {k}, change {change:.2e}")


def _progress(args) -> Progress:
    return Progress(not getattr(args, "quiet", False) and _stderr_is_terminal())


# ---------------------------------------------------------------- time estimate

# Rough solve times measured on this project's 2-core CPU (extended formulation, warm).
# Iterative (omega 1.85, open rooms): at a fixed omega the sweeps grow almost like the cells,
# so the time grows like cells^1.9-2 (SOR 0.67 s at 128^2, 9.7 s at 256^2; 4-BLSOR 1.2 and
# 17 s; 2-BLSOR 1.3 and 22 s; GS 1.1 s at 64^2, 17 s at 128^2); a 512^2 maze took half the
# SOR figure. Direct: one sparse LU grows like cells^1.5; open rooms 3.0 s per factorization
# at 512^2 (48 s for two at 1024^2), mazes and rooms ten times less (0.13-0.4 s); the
# complete forms take 2-4 factorizations, the linear ones ("paper", "flipped") one.
#: method -> (seconds for one map of 256^2 free cells, power of the free cells)
_ITERATIVE_COST = {"gs": (280.0, 2.0), "sor": (9.7, 1.9), "2-blsor": (22.0, 2.0), "4-blsor": (17.0, 1.9)}
#: seconds per factorization at 512^2 free cells: (mazes and rooms, open space)
_DIRECT_S_PER_LU = (0.3, 3.0)
_DIRECT_POWER = 1.5
LONG_SOLVE_S = 60.0  # a note from this estimate on


def estimate_seconds(free_cells: int, method: str, formulation: str, maps: int = 1) -> tuple:
    """A rough order of magnitude of the solve time of ``maps`` maps of ``free_cells`` free
    cells each on a small CPU (constants above), as (low, high): for the direct method mazes
    and rooms against open space, for the iterative ones the same figure twice. Not a
    prediction: the map's structure changes it several times over."""
    n = max(int(free_cells), 1)
    maps = max(int(maps), 1)
    if not _iterative(method):
        rounds = 1 if formulation in ("paper", "flipped") else 3
        scale = rounds * (n / 512 ** 2) ** _DIRECT_POWER * maps
        return tuple(c * scale for c in _DIRECT_S_PER_LU)
    c, power = _ITERATIVE_COST.get(method, (20.0, 2.0))
    t = c * (n / 256 ** 2) ** power * maps
    return t, t


def _duration(s):
    if s < 90:
        return f"{s:.0f} s"
    if s < 90 * 60:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def _note_if_long(args, free_cells, what, maps=1):
    low, high = estimate_seconds(free_cells, args.method, args.formulation, maps)
    if high < LONG_SOLVE_S or args.quiet:
        return low, high
    import jax

    how = (f"from about {_duration(low)} (mazes, rooms) to {_duration(high)} (open space)"
           if high > 2 * low else f"about {_duration(high)}")
    where = ("a rough estimate from its size and the method, measured on a 2-core CPU"
             + ("" if jax.default_backend() == "cpu" else "; an accelerator is usually faster"))
    _note(f"{what} ({free_cells:,} free cells{'' if maps == 1 else f' x {maps} solves'}) with "
          f"{args.method}: the solve may take {how} ({where})")
    return low, high


# ---------------------------------------------------------------- checks before the solve


def _load(spec, unknown=None):
    """The map that MAP names: a file (``unknown``: ``load_map``'s, for ROS maps and images;
    None: each format's default) or a project map."""
    from .io import load_map, project_map, project_map_names

    if os.path.exists(spec):
        if os.path.isdir(spec):
            raise UsageError(f"map {spec!r} is a folder, not a map file")
        ext = os.path.splitext(spec)[1].lower()
        if ext == ".scen":
            raise UsageError(f"map {spec}: a .scen file is a scenario list, not a map: plan its "
                             f"problems with `{PROG} scen {spec}`")
        if ext == ".binvox":
            raise UsageError(f"map {spec}: a .binvox file is a 3D voxel grid, not a 2D map: solve it "
                             f"with `{PROG} voxels {spec} --out DIR`")
        import warnings

        from .io import UnknownCellsWarning

        try:
            with warnings.catch_warnings(record=True) as seen:
                warnings.simplefilter("always", UnknownCellsWarning)
                m = load_map(spec, unknown=unknown)
        except (ValueError, OSError) as e:  # MapFormatError is a ValueError
            raise UsageError(str(e)) from None
        for w in seen:
            if issubclass(w.category, UnknownCellsWarning):
                # the reader's advice in this command's terms; shown even with --quiet, since
                # unknown space read as free gives paths through it
                text = (str(w.message).replace("pass unknown='occupied'", "give --unknown occupied")
                        .replace("unknown='free'", "--unknown free"))
                print(f"{PROG}: warning: {' '.join(text.split())}", file=sys.stderr, flush=True)
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        return m
    looks_like_path = os.sep in spec or "." in os.path.basename(spec)
    if not looks_like_path:
        try:
            names = project_map_names()
        except OSError:
            names = []
        if spec in names:
            try:
                return project_map(spec)
            except (ValueError, OSError) as e:
                raise UsageError(str(e)) from None
    raise UsageError(f"map {spec!r} not found: not a file"
                     + ("" if looks_like_path else " nor a project map name"))


def _check_map(m, name):
    """A map needs two free cells (a goal and somewhere to come from): a 1x1 map, or one with
    a single free cell, is an input error, like a map without any."""
    import numpy as np

    grid = np.asarray(m.grid)
    free = int(grid.size - np.count_nonzero(grid))
    if free < 2:
        h, w = grid.shape
        raise UsageError(f"map {name} ({h}x{w}) has {free} free cell{'' if free == 1 else 's'}: "
                         "nothing to solve or plan (a map needs at least two free cells)")
    return free


def _to_cell(m, vals, what, units):
    """(row, col) from the command line's pair: cells as given, or world metres converted
    with the map's ``world_to_cell``."""
    if units == "m":
        try:
            r, c = m.world_to_cell(vals[0], vals[1])
        except ValueError as e:
            raise UsageError(f"--units m: cannot place the {what} ({vals[0]:g}, {vals[1]:g}) m: {e}") from None
        return int(r), int(c)
    if any(v != round(v) for v in vals):
        raise UsageError(f"{what} {vals} must be integer cell indices ROW,COL "
                         "(or give --units m for world x,y metres)")
    return tuple(int(v) for v in vals)


def _place(m, vals, what, units):
    """The free cell (row, col) that the command line's pair gives: ``_to_cell``, checked on
    the map; a cell from metres that is occupied is named with the metres it came from."""
    cell = _to_cell(m, vals, what, units)
    if units == "m" and bool(m.grid[cell]):
        raise UsageError(f"{what} ({vals[0]:g}, {vals[1]:g}) m is cell {cell}, which is occupied")
    _check_cell(m.grid, cell, what)
    return cell


def _check_cell(grid, cell, what):
    from .paths import validate_starts

    try:
        validate_starts(cell, grid, name=what)
    except ValueError as e:
        raise UsageError(str(e)) from None


def _connected(grid, a, b) -> bool:
    """Whether free cells a and b are joined by 4-connected free cells (8-connected moves that
    never cut a corner join exactly the same cells)."""
    import numpy as np
    from scipy import ndimage

    labels, _ = ndimage.label(~np.asarray(grid, bool))
    return labels[a] == labels[b]


def _check_target(path, option):
    """The file ``path`` can be written: its folder exists and is writable, and it is not a
    folder itself. Checked before the solve."""
    if not path:
        return
    full = os.path.abspath(path)
    if os.path.isdir(full):
        raise UsageError(f"{option} {path}: is a folder, expected a file name")
    d = os.path.dirname(full)
    if not os.path.isdir(d):
        raise UsageError(f"{option} {path}: folder {d} does not exist")
    if not os.access(d, os.W_OK):
        raise UsageError(f"{option} {path}: folder {d} is not writable")


def _picture_path(path, option):
    """The file that a picture saved at ``path`` becomes (matplotlib adds ".png" to a name
    without a suffix), its format checked against matplotlib's before the solve."""
    if not path:
        return path
    import matplotlib
    from matplotlib.figure import Figure

    formats = Figure().canvas.get_supported_filetypes()
    fmt = os.path.splitext(path)[1][1:].lower()
    if not fmt:
        fmt = str(matplotlib.rcParams["savefig.format"]).lower()
        path = path.rstrip(".") + "." + fmt
    if fmt not in formats:
        raise UsageError(f"{option} {path}: picture format {fmt!r} is not supported; use one of "
                         f"{', '.join(sorted(formats))}")
    return path


def _check_folder(path, option):
    """The folder ``path`` exists and is writable, or can be made: its nearest existing
    parent is a writable folder. Creates nothing."""
    full = os.path.abspath(path)
    if os.path.exists(full):
        if not os.path.isdir(full):
            raise UsageError(f"{option} {path}: is a file, expected a folder")
        if not os.access(full, os.W_OK):
            raise UsageError(f"{option} {path}: folder is not writable")
        return
    parent = os.path.dirname(full)
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise UsageError(f"{option} {path}: cannot create it, {parent} is a file")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{option} {path}: cannot create it, folder {parent} is not writable")


def _need_matplotlib(option):
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise UsageError(f"{option} needs matplotlib: pip install 'hpf_jax[plot]'") from None


def _check_settings(args):
    """Reject bad solver settings (omega with direct, tol, ...) and --devices with the
    direct method before any other work."""
    import jax

    from .solvers import SolverSettings, get_method

    try:
        SolverSettings(method=args.method, omega=args.omega, tol=args.tol, max_iters=args.max_iters,
                       patience=args.patience, formulation=args.formulation)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if args.devices is not None:
        if not get_method(args.method).iterative:
            default = " (the default on the CPU)" if getattr(args, "method_by_default", False) else ""
            raise UsageError(f"--devices splits batches of the iterative methods over devices, and method "
                             f"{args.method}{default} factorizes on the CPU: give an iterative method, "
                             "e.g. --method sor")
        have = jax.local_device_count()
        if args.devices != "all" and args.devices > have:
            raise UsageError(f"--devices {args.devices}: there {'is' if have == 1 else 'are'} {have} "
                             f"local device{'' if have == 1 else 's'}")


# ---------------------------------------------------------------- helpers


def _solve(args, occ, goals, progress, label, devices=None):
    import jax
    import numpy as np

    from . import solve
    from .status import Status

    progress.start(label)
    t0 = time.perf_counter()
    try:
        sol = solve(occ, goals, args.method, args.omega, args.tol, args.max_iters,
                    formulation=args.formulation, patience=args.patience,
                    progress=progress.solve_callback(), throw=False, devices=devices)
        np.asarray(sol.potential)  # wait for the device
    except ValueError as e:
        raise UsageError(str(e)) from None
    except jax.errors.JaxRuntimeError as e:  # e.g. a factorization that failed
        other = "an iterative method, e.g. --method sor" if not _iterative(args.method) else "--method direct"
        raise Failure(f"the {args.method} solve failed: {e} (try {other})") from None
    finally:
        progress.stop()
    seconds = time.perf_counter() - t0
    status = None if sol.batched else Status(int(sol.status))
    return sol, seconds, status


def _num(x):
    v = float(x)
    return v if math.isfinite(v) else str(v)


def _solve_record(args, m, goal):
    import numpy as np

    return {"map": args.map, "shape": list(np.shape(m.grid)), "goal": list(goal),
            "method": args.method, "formulation": args.formulation,
            "resolution": getattr(m, "resolution", None)}


def _add_solution(rec, sol, seconds, status):
    direct = not _iterative(sol.method)
    rec.update({
        "method": sol.method,
        "formulation": sol.formulation,
        "omega": None if direct else _num(sol.omega),
        "tol": None if direct else float(sol.tol),  # the direct method has no sweeps to stop
        "iterations": int(sol.iterations),
        "held_iterations": int(sol.held_iterations),
        "status": status.name,
        "change": _num(sol.change),
        "best_change": _num(sol.best_change),
        "best_iteration": int(sol.best_iteration),
        "stuck_cells": int(sol.stuck_cells),
        "seconds": round(seconds, 4),
    })
    return rec


def _describe_solver(sol):
    if not _iterative(sol.method):
        return f"{sol.method} ({sol.formulation})"
    return f"{sol.method} ({sol.formulation}), omega {float(sol.omega):.4g}"


def _describe_settings(args):
    from .solvers import DEFAULT_OMEGA

    if not _iterative(args.method):
        return f"{args.method} ({args.formulation})"
    omega = 1.0 if args.method == "gs" else (DEFAULT_OMEGA if args.omega is None else args.omega)
    return f"{args.method} ({args.formulation}), omega {omega if isinstance(omega, str) else f'{omega:.4g}'}"


def _iterative(method) -> bool:
    """A sweep method (the method table's family), as opposed to the factorizing one."""
    from .solvers import get_method

    return get_method(method).iterative


def _steps_word(method):
    return "sweeps" if _iterative(method) else "factorizations"


def status_advice(status, method, max_iters, *, voxels=False) -> str:
    """What a solve's end ``status`` means, in the command line's terms: the library's message
    (``Status.message``), but for MAX_ITERS the advice for ``method`` in 2D or 3D
    (``voxels``), naming the options to change."""
    from .solvers import direct
    from .status import Status

    if status != Status.MAX_ITERS:
        return status.message
    if method == "direct":
        rounds = min(int(max_iters), direct.MAX_ROUNDS)
        more = (f"raise --max-iters (the direct method runs at most {direct.MAX_ROUNDS})"
                if rounds < direct.MAX_ROUNDS else "use an iterative method, e.g. --method sor")
        return (f"The direct method's field had not settled after {rounds} factorizations "
                f"(--max-iters {max_iters}): {more}.")
    if voxels:
        # 3D: the direct method is the fastest complete field measured; of the sweeps, point
        # SOR (the block sweeps take fewer sweeps at several times the cost of one)
        ways = ["--method direct (no sweeps; the fastest to a complete field on the CPU)"]
        if method == "gs":
            ways.append("--method sor (gs is SOR at omega 1)")
    else:
        # 2D: "4-blsor-full" is the fastest iterative method to a complete field measured,
        # in about half SOR's sweeps ("4-blsor", the paper's, takes as few but costs more)
        ways = [] if method == "4-blsor-full" else [
            "--method 4-blsor-full (the fastest iterative method to a complete field, in about half "
            "SOR's sweeps)"]
        ways.append("--method direct (no sweeps; on the CPU)")
        if method != "gs":
            ways.append("--omega auto")
    ways = ", ".join(ways[:-1]) + " or " + ways[-1] if len(ways) > 1 else ways[0]
    return (f"The sweep limit (--max-iters {max_iters}) was reached before convergence: raise --max-iters, "
            f"or use {ways}.")


def _print_json(record):
    sys.stdout.write(json.dumps(record) + "\n")
    sys.stdout.flush()


def _save_figure(fig, path):
    try:
        fig.savefig(path, dpi=110)
    except OSError as e:
        raise UsageError(f"cannot write {path}: {e.strerror or e}") from None


def _units_record(rec, args):
    if getattr(args, "units", "cells") == "m":
        rec["units"] = "m"
        rec["goal_m"] = list(args.goal)
        if hasattr(args, "start"):
            rec["start_m"] = list(args.start)


# ---------------------------------------------------------------- commands


def cmd_solve(args):
    from .io import save_potential

    m = _load(args.map, args.unknown)
    free = _check_map(m, args.map)
    goal = _place(m, args.goal, "goal", args.units)
    _check_target(args.save, "--save")
    if args.out:
        _need_matplotlib("--out")
        args.out = _picture_path(args.out, "--out")
    _check_target(args.out, "--out")
    _note_if_long(args, free, f"{args.map} ({m.grid.shape[0]}x{m.grid.shape[1]})")
    with _progress(args) as progress:
        sol, seconds, status = _solve(args, m, goal, progress, f"solving {args.map} ({args.method})")
    rec = _add_solution(_solve_record(args, m, goal), sol, seconds, status)
    _units_record(rec, args)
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
        print(f"{args.map}: {rec['shape'][0]}x{rec['shape'][1]}, goal {goal}, {_describe_solver(sol)}")
        print(f"{status.name} after {rec['iterations']} {_steps_word(sol.method)} in {seconds:.2f} s, "
              f"change {float(sol.change):.3g}, stuck cells {rec['stuck_cells']}")
        if args.save:
            print(f"potential written to {args.save}")
        if args.out:
            print(f"picture written to {args.out}")
    if not status.ok:
        raise Failure(f"solve ended {status.name}: {status_advice(status, sol.method, args.max_iters)}")
    return 0


def cmd_plan(args):
    import numpy as np

    from .paths import PathStatus, streamline, trace

    m = _load(args.map, args.unknown)
    free = _check_map(m, args.map)
    goal = _place(m, args.goal, "goal", args.units)
    start = _place(m, args.start, "start", args.units)
    grid = np.asarray(m.grid)
    if args.out:
        _need_matplotlib("--out")
        args.out = _picture_path(args.out, "--out")
    _check_target(args.out, "--out")
    rec = _solve_record(args, m, goal)
    rec.update(start=list(start), connectivity=args.connectivity)
    _units_record(rec, args)
    resolution = getattr(m, "resolution", None)

    # Answered without a solve: the start is the goal, or no path can exist.
    if start == goal:
        rec.update(solved=False, path_status="REACHED", path_reached=True, path_cells=[list(start)],
                   path_length=0.0, path_length_m=None if resolution is None else 0.0)
        if args.streamline:
            rec.update(_streamline_record("REACHED", [list(map(float, start))], 0.0, resolution))
        if args.out:
            from .plotting import plot_map

            _save_figure(plot_map(m, paths=np.asarray([start]), goal=goal,
                                  title=f"{args.map}: start = goal {goal}"), args.out)
            rec["picture"] = args.out
        if args.json:
            _print_json(rec)
        else:
            print(f"{args.map}: {grid.shape[0]}x{grid.shape[1]}, start {start} is the goal: "
                  "nothing to solve")
            print("path: REACHED, 1 cells, length 0 cells")
            if args.streamline:
                print("streamline: REACHED, 1 points, length 0 cells")
            if args.out:
                print(f"picture written to {args.out}")
        return 0
    if not _connected(grid, start, goal):
        st = PathStatus.UNREACHABLE
        rec.update(solved=False, path_status=st.name, path_reached=False, path_cells=[list(start)],
                   path_length=0.0, path_length_m=None)
        if args.streamline:
            rec.update(_streamline_record(st.name, [list(map(float, start))], 0.0, None))
        if args.json:
            _print_json(rec)
        else:
            print(f"{args.map}: {grid.shape[0]}x{grid.shape[1]}, start {start}, goal {goal}")
            print(f"path: {st.name} (no solve: no free path joins them)")
            if args.streamline:
                print(f"streamline: {st.name}")
        raise Failure(f"path {st.name}: start {start} and goal {goal} lie in separate regions of "
                      "free cells, so no path exists (checked before solving)")

    _note_if_long(args, free, f"{args.map} ({grid.shape[0]}x{grid.shape[1]})")
    with _progress(args) as progress:
        sol, seconds, status = _solve(args, m, goal, progress, f"solving {args.map} ({args.method})")
        progress.start("tracing")
        path = trace(sol, start, connectivity=args.connectivity, resolution=resolution)
        line = None
        if args.streamline:
            progress.start("following the streamline")
            line = streamline(sol, start, resolution=resolution)
    rec = _add_solution(rec, sol, seconds, status)
    rec.update({
        "solved": True,
        "path_status": path.status.name,
        "path_reached": path.reached,
        "path_cells": path.cells.tolist(),
        "path_length": path.length_cells,
        "path_length_m": path.length_m,
    })
    if line is not None:
        rec.update(_streamline_record(line.status.name, line.points.tolist(), line.length_cells, resolution))
    if args.out:
        from .plotting import plot_potential

        if line is None:
            fig = plot_potential(sol, paths=path)
        else:
            fig = plot_potential(sol, paths=[path, line],
                                 labels=[f"{args.connectivity}-connected path", "streamline"])
        _save_figure(fig, args.out)
        rec["picture"] = args.out
    if args.json:
        _print_json(rec)
    else:
        print(f"{args.map}: {rec['shape'][0]}x{rec['shape'][1]}, start {start}, goal {goal}, "
              f"{_describe_solver(sol)}")
        print(f"solve: {status.name} after {rec['iterations']} {_steps_word(sol.method)} in "
              f"{seconds:.2f} s, stuck cells {rec['stuck_cells']}")
        metres = "" if path.length_m is None else f" = {path.length_m:.3g} m"
        print(f"path: {path.status.name}, {len(path.cells)} cells, length {path.length_cells:.4g} cells{metres}")
        if line is not None:
            metres = "" if line.length_m is None else f" = {line.length_m:.3g} m"
            print(f"streamline: {line.status.name}, {len(line.points)} points, "
                  f"length {line.length_cells:.4g} cells{metres}")
        if args.out:
            print(f"picture written to {args.out}")
    if not status.ok:
        raise Failure(f"solve ended {status.name}: {status_advice(status, sol.method, args.max_iters)}")
    if not path.reached:
        raise Failure(f"path {path.status.name}: {path.status.message}")
    if line is not None and not line.reached:
        raise Failure(f"streamline {line.status.name}: {line.status.message}")
    return 0


def _streamline_record(status_name, points, length, resolution):
    return {"streamline_status": status_name, "streamline_reached": status_name == "REACHED",
            "streamline_points": points, "streamline_length": length,
            "streamline_length_m": None if resolution is None else length * resolution}


# ---------------------------------------------------------------- scen


def _map_beside(scen_path, scens_first_map=None):
    """The map of a scenario file: FILE.map for FILE.map.scen, else the map the rows name,
    in the scenario file's folder."""
    folder = os.path.dirname(os.path.abspath(scen_path))
    tried = []
    if scen_path.endswith(".scen"):
        tried.append(scen_path[: -len(".scen")])
    if scens_first_map:
        named = os.path.join(folder, os.path.basename(scens_first_map))
        if not tried or os.path.abspath(tried[0]) != named:
            tried.append(named)
    for cand in tried:
        if os.path.isfile(cand):
            return cand
    if not tried:
        raise UsageError(f"no map for {scen_path}: its name does not end in .scen and no row of it "
                         "names a map; give --map MAP")
    missing = f"{tried[0]} not found" if len(tried) == 1 else f"neither {tried[0]} nor {tried[1]} found"
    raise UsageError(f"no map for {scen_path}: {missing}; give --map MAP")


def _map_suffixes() -> set:
    """The file suffixes that the map readers own (".map", ".png", ".yaml", ...)."""
    from .io.formats import READERS

    return {x for r in READERS for x in r.suffix_list()}


def pick_problems(n: int, count: int | None, spread: bool) -> list[int]:
    """Indices of the problems to plan: all, the first ``count``, or ``count`` evenly spread
    over the file (first and last included)."""
    import numpy as np

    if count is None or count >= n:
        return list(range(n))
    if not spread:
        return list(range(count))
    if count == 1:
        return [0]
    return sorted(set(np.linspace(0, n - 1, count).round().astype(int).tolist()))


def _first_map_name(scen_path):
    """The map column of the scenario file's first row (for finding its map), or None."""
    try:
        with open(scen_path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                parts = line.split("\t") if "\t" in line else line.split()
                if len(parts) >= 9:
                    return parts[1].strip()
    except OSError:
        return None
    return None


TRACE_BYTES = 1 << 28  # at most this much path buffer per trace call in scen
#: scen's trace step limit: this many times the longest optimal length (times sqrt 2 when
#: 4-connected) plus the slack, at most the free cells
TRACE_STEPS_FACTOR = 3.0
TRACE_STEPS_SLACK = 64

CSV_COLUMNS = ["id", "bucket", "start_row", "start_col", "goal_row", "goal_col", "optimal",
               "reached", "path_status", "length", "ratio", "solve_status", "iterations", "seconds"]


def cmd_scen(args):
    """Plan a Moving AI scenario file's problems and compare with their optimal lengths.

    The problems are grouped by goal, so that each goal is solved once; goals are solved in
    batches of ``--batch`` copies of the map, one goal each, the last batch padded with copies
    of its first goal, so every solve has one shape and compiles once. The trace defaults to
    8-connected: a .scen optimal length is octile (a diagonal step costs sqrt 2 and may not cut
    a corner), the moves the 8-connected trace makes and the way its length is measured, so a
    ratio near 1 means a near-optimal path; a 4-connected path is up to sqrt 2 longer on open
    ground however good the field. CSV columns: ``CSV_COLUMNS``; ``id`` is the problem's index
    in the file (from 0), ``seconds`` its share of its batch's solve time (the batch time over
    the batch's real goals, then over the goal's problems), so the column sums to the total.
    """
    import numpy as np

    from .io import load_scenarios
    from .paths import PathStatus, trace
    from .status import Status

    if not os.path.isfile(args.scen):
        raise UsageError(f"scenario file {args.scen!r} not found"
                         + (" (a folder)" if os.path.isdir(args.scen) else ""))
    ext = os.path.splitext(args.scen)[1].lower()
    if ext == ".binvox" or (ext != ".scen" and ext in _map_suffixes()):
        what = "a 3D voxel grid" if ext == ".binvox" else "a map"
        raise UsageError(f"{args.scen} is {what} (a {ext} file), not a scenario list: scen takes a Moving AI "
                         f".scen file (FILE.map.scen), and --map MAP for its map (default: the .map beside it)")
    map_spec = args.map or _map_beside(args.scen, _first_map_name(args.scen))
    m = _load(map_spec)
    free = _check_map(m, map_spec)
    try:
        scens = load_scenarios(args.scen, map=m)
    except (ValueError, OSError) as e:
        raise UsageError(str(e)) from None
    if not scens:
        raise UsageError(f"{args.scen} holds no problems")
    _check_target(args.csv, "--csv")
    ids = pick_problems(len(scens), args.problems, args.spread)

    by_goal = {}  # goal -> [problem id, ...], in file order
    for i in ids:
        by_goal.setdefault(tuple(scens[i].goal), []).append(i)
    goals = list(by_goal)
    bsz = min(args.batch, len(goals))
    chunks = [goals[lo:lo + bsz] for lo in range(0, len(goals), bsz)]
    # The trace's step limit: a few times the longest optimal length, not the free cells (each
    # path holds a buffer of limit + 1 cells, so more starts fit in one call); a path that
    # meets it is traced again with the full limit, so the results are those of an unlimited
    # trace.
    longest = max(float(scens[i].optimal_length) for i in ids)
    stretch = TRACE_STEPS_FACTOR * (math.sqrt(2) if args.connectivity == 4 else 1.0)
    max_steps = int(min(free, math.ceil(stretch * longest) + TRACE_STEPS_SLACK))
    # Starts are traced in groups of a fixed size per goal (a goal with fewer starts repeats
    # its first one), so that one compiled trace serves the whole run; a group is kept small
    # enough that its path buffers (max_steps + 1 cells per path) stay within TRACE_BYTES.
    most = max(len(v) for v in by_goal.values())
    per_path = (max_steps + 1) * 2 * 4
    group = max(1, min(most, TRACE_BYTES // (bsz * per_path)))
    h, w = m.grid.shape
    name = os.path.basename(args.scen)
    solver = _describe_settings(args)
    if not args.quiet:
        print(f"{name}: {len(ids)} of {len(scens)} problems on {os.path.basename(map_spec)} ({h}x{w}), "
              f"{len(goals)} goals in {len(chunks)} batch{'es' if len(chunks) > 1 else ''} of {bsz}, "
              f"{solver}, {args.connectivity}-connected", file=sys.stderr, flush=True)
    _note_if_long(args, free, f"{name}: {len(goals)} goals on a {h}x{w} map", maps=len(chunks) * bsz)

    occ = np.ascontiguousarray(np.broadcast_to(np.asarray(m.grid, bool), (bsz, h, w)))
    results = {}  # problem id -> row
    solve_s = trace_s = 0.0
    batch_s = []
    statuses = {}
    t_all = time.perf_counter()
    with _progress(args) as progress:
        for ci, chunk in enumerate(chunks):
            padded = chunk + [chunk[0]] * (bsz - len(chunk))  # one batch shape: one compile
            lo = ci * bsz
            label = f"{name}: batch {ci + 1}/{len(chunks)} (goals {lo + 1}-{lo + len(chunk)} of {len(goals)})"
            if batch_s:  # the batches after the first (which compiles) time the rest
                per = sum(batch_s[1:]) / (len(batch_s) - 1) if len(batch_s) > 1 else batch_s[0]
                label += f", about {_duration(per * (len(chunks) - ci))} left"
            sol, seconds, _ = _solve(args, occ, np.asarray(padded, np.int64), progress, label,
                                     devices=args.devices)
            solve_s += seconds
            t0 = time.perf_counter()
            progress.start(label + ", tracing")
            k = -(-max(len(by_goal[g]) for g in chunk) // group) * group
            starts = np.asarray([[scens[by_goal[g][j if j < len(by_goal[g]) else 0]].start for j in range(k)]
                                 for g in padded], np.int64)
            lengths, codes = [], []
            for j in range(0, k, group):
                paths = trace(sol, starts[:, j:j + group], connectivity=args.connectivity,
                              max_steps=max_steps)
                lengths.append(np.reshape(paths.length_cells, (bsz, group)))
                codes.append(np.reshape(paths.codes, (bsz, group)))
            lengths, codes = np.concatenate(lengths, axis=1), np.concatenate(codes, axis=1)
            if max_steps < free:  # the few that met the short limit, with the full one
                for gi, j in np.argwhere(codes[:len(chunk)] == PathStatus.MAX_STEPS):
                    again = trace(sol[int(gi)], starts[gi, j], connectivity=args.connectivity)
                    lengths[gi, j], codes[gi, j] = again.length_cells, int(again.codes)
            trace_s += time.perf_counter() - t0
            batch_s.append(time.perf_counter() - t0 + seconds)
            sol_status = np.asarray(sol.status)
            sol_iters = np.asarray(sol.iterations)
            share_goal = seconds / len(chunk)
            for gi, g in enumerate(chunk):
                st = Status(int(sol_status[gi]))
                statuses[st.name] = statuses.get(st.name, 0) + 1
                pids = by_goal[g]
                for j, pid in enumerate(pids):
                    s = scens[pid]
                    code = PathStatus(int(codes[gi, j]))
                    reached = code == PathStatus.REACHED
                    length = float(lengths[gi, j])
                    opt = float(s.optimal_length)
                    ratio = (length / opt if opt > 0 else (1.0 if length == 0 else None)) if reached else None
                    results[pid] = dict(id=pid, bucket=s.bucket, start_row=s.start[0], start_col=s.start[1],
                                        goal_row=s.goal[0], goal_col=s.goal[1], optimal=opt,
                                        reached=bool(reached), path_status=code.name,
                                        length=length if reached else None, ratio=ratio,
                                        solve_status=st.name, iterations=int(sol_iters[gi]),
                                        seconds=share_goal / len(pids))
    wall = time.perf_counter() - t_all
    rows = [results[i] for i in ids]

    if args.csv:
        try:
            with open(args.csv, "w", newline="", encoding="utf-8") as fh:
                wr = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
                wr.writeheader()
                for r in rows:
                    wr.writerow({c: _csv_value(r[c]) for c in CSV_COLUMNS})
        except OSError as e:
            raise UsageError(f"cannot write {args.csv}: {e.strerror or e}") from None

    n_ok = sum(r["reached"] for r in rows)
    ratios = np.asarray([r["ratio"] for r in rows if r["ratio"] is not None], float)
    print(f"{name}: {len(rows)} problems, {len(goals)} goals on {os.path.basename(map_spec)} ({h}x{w}), "
          f"{args.connectivity}-connected, {solver}")
    print(f"reached: {n_ok} of {len(rows)} ({100.0 * n_ok / len(rows):.1f} %)")
    if ratios.size:
        print(f"length / optimal over the reached: median {np.median(ratios):.4f}, "
              f"p90 {np.percentile(ratios, 90):.4f}, max {ratios.max():.4f}")
    else:
        print("length / optimal: no problem reached")
    print(f"solves: {', '.join(f'{k_} x{v}' for k_, v in statuses.items())}; "
          f"{sum(r['iterations'] for r in rows) / len(rows):.4g} {_steps_word(args.method)} per problem on average")
    print(f"solve: {solve_s:.2f} s in total ({len(chunks)} batch{'es' if len(chunks) > 1 else ''} of {bsz}, "
          f"the first with the compile); trace {trace_s:.2f} s; wall {wall:.2f} s")
    if args.csv:
        print(f"csv: {args.csv}")

    failed = [r for r in rows if not Status[r["solve_status"]].ok]
    if failed:
        raise Failure(f"{len(failed)} of {len(rows)} problems' solves ended {failed[0]['solve_status']} "
                      f"(first: problem {failed[0]['id']}): "
                      f"{status_advice(Status[failed[0]['solve_status']], args.method, args.max_iters)}")
    missed = [r for r in rows if not r["reached"]]
    if missed:
        raise Failure(f"{len(missed)} of {len(rows)} paths did not reach the goal (first: problem "
                      f"{missed[0]['id']}, {missed[0]['path_status']})")
    return 0


def _csv_value(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


# ---------------------------------------------------------------- demo


def cmd_demo(args):
    import numpy as np

    from .io import project_map, project_pairs
    from .paths import trace
    from .status import Status

    try:
        m = project_map(args.map)
        pairs = project_pairs(args.map)
    except (ValueError, OSError) as e:
        raise UsageError(str(e)) from None
    if not pairs:
        raise UsageError(f"map {args.map!r} has no start/goal pairs")
    free = _check_map(m, args.map)
    _need_matplotlib("demo")
    try:  # the pictures' folder, before the solve
        os.makedirs(args.out, exist_ok=True)
    except OSError as e:
        raise UsageError(f"cannot create {args.out}: {e.strerror or e}") from None
    if not os.access(args.out, os.W_OK):
        raise UsageError(f"--out {args.out}: folder is not writable")
    from .plotting import plot_convergence, plot_map, plot_potential

    goals = list(dict.fromkeys(tuple(p["goal"]) for p in pairs))
    groups = [[p for p in pairs if tuple(p["goal"]) == g] for g in goals]
    k = max(len(g) for g in groups)
    # one solve per distinct goal, all in one batch (same map, so the same shape)
    starts = np.array([[grp[min(i, len(grp) - 1)]["start"] for i in range(k)] for grp in groups])
    history = 0 if not _iterative(args.method) else min(args.max_iters, 20_000)
    if not args.quiet:
        print(f"demo: {args.map} {m.shape[0]}x{m.shape[1]}, {len(pairs)} start/goal pairs, "
              f"{len(goals)} distinct goals solved as one batch with {args.method} ({args.formulation})",
              file=sys.stderr, flush=True)
    _note_if_long(args, free, f"{args.map} ({m.shape[0]}x{m.shape[1]})", maps=len(goals))
    t0 = time.perf_counter()
    from . import solve

    with _progress(args) as progress:
        progress.start(f"demo: solving {len(goals)} goals ({args.method})")
        try:
            sol = solve(np.stack([m.grid] * len(goals)), np.array(goals), args.method, args.omega,
                        args.tol, args.max_iters, formulation=args.formulation, patience=args.patience,
                        history=history, progress=progress.solve_callback(), throw=False,
                        devices=args.devices)
            np.asarray(sol.potential)
        except ValueError as e:
            raise UsageError(str(e)) from None
        seconds = time.perf_counter() - t0
        progress.start("demo: tracing and drawing")
        paths = trace(sol, starts, connectivity=8, resolution=m.resolution)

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
    header = ["pair", "start", "goal", _steps_word(sol.method), "solve status", "path", "length", "stuck cells"]
    table = [[r["name"], f"({r['start'][0]}, {r['start'][1]})", f"({r['goal'][0]}, {r['goal'][1]})",
              str(r["sweeps"]), r["status"], r["path"].status.name,
              f"{r['path'].length_cells:.0f}" if r["path"].reached else "-", str(r["stuck"])]
             for r in rows]
    widths = [max(len(h), *(len(t[j]) for t in table)) for j, h in enumerate(header)]
    right = {3, 6, 7}

    def fmt(cells):
        return "  ".join(c.rjust(w) if j in right else c.ljust(w) for j, (c, w) in enumerate(zip(cells, widths)))

    omega = ""
    if _iterative(sol.method):
        # one omega per solve: a stalled solve ends at a smaller one (``core.backed_off``)
        lo, hi = float(np.min(np.asarray(sol.omega))), float(np.max(np.asarray(sol.omega)))
        omega = f"omega {hi:.4g}, " if lo == hi else f"omega {lo:.4g}-{hi:.4g}, "
    print(f"{args.map} ({m.shape[0]}x{m.shape[1]}), {args.method}, {args.formulation} formulation, "
          f"{omega}{len(goals)} solves in {seconds:.1f} s")
    print(fmt(header))
    print(fmt(["-" * w for w in widths]))
    for t in table:
        print(fmt(t))

    first = rows[0]
    field_png = os.path.join(args.out, "hpf_demo_field.png")
    same_goal = [r for r in rows if r["gi"] == first["gi"]]
    fig = plot_potential(sol[first["gi"]], paths=[r["path"] for r in same_goal],
                         labels=[r["name"] + ("" if r["path"].reached else f" ({r['path'].status.name})")
                                 for r in same_goal],
                         title=f"{args.map}: field for goal {first['goal']} ({args.method}, {args.formulation})")
    _save_figure(fig, field_png)
    paths_png = os.path.join(args.out, "hpf_demo_paths.png")
    fig = plot_map(m, paths=[r["path"] for r in rows],
                   labels=[r["name"] + ("" if r["path"].reached else f" ({r['path'].status.name})") for r in rows],
                   goal=np.array([r["goal"] for r in rows]),
                   title=f"{args.map}: {len(rows)} planned paths (8-connected descent)")
    _save_figure(fig, paths_png)
    pictures = [field_png, paths_png]
    if _iterative(sol.method):  # a factorizing method has no sweeps to draw
        conv_png = os.path.join(args.out, "hpf_demo_convergence.png")
        hist = np.asarray(sol.history)
        fig = plot_convergence({f"goal {g}": hist[i] for i, g in enumerate(goals)},
                               title=f"{args.map}: {args.method} ({args.formulation}), change per sweep",
                               tol=args.tol)
        _save_figure(fig, conv_png)
        pictures.append(conv_png)
    print(f"pictures: {', '.join(pictures)}")
    # The demo's job is the table and the pictures: failures are reported, not fatal.
    failed = sorted({r["gi"] for r in rows if not Status[r["status"]].ok})
    if failed:
        s = Status(int(np.asarray(sol.status)[failed[0]]))
        _note(f"{len(failed)} of {len(goals)} solves ended {s.name}: {status_advice(s, args.method, args.max_iters)}")
    bad = [r for r in rows if not r["path"].reached]
    if bad:
        _note(f"{len(bad)} of {len(rows)} paths did not reach the goal ({bad[0]['name']}: "
              f"{bad[0]['path'].status.message})")
    return 0


# ---------------------------------------------------------------- voxels (3D)


def _triple(text):
    """Three integers "Z,R,C"."""
    parts = str(text).replace(" ", "").split(",")
    try:
        if len(parts) != 3:
            raise ValueError
        return tuple(int(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three integers Z,ROW,COL, got {text!r}") from None


#: The least (D, H, W) of each generated world (``voxels.worlds``): forest and maze a box of
#: walls around one free voxel at least; a building one storey of 3 voxels between slabs
#: (``worlds.building``: depth - 1 at least 3) on a floor plan of ``mapgen.structured_room``,
#: which needs 13 x 13 at least (its walls, 1 cell thick, around two rooms of 5 cells).
WORLD_MIN_SIZE = {"building": (4, 13, 13), "forest": (3, 3, 3), "maze": (3, 3, 3)}


def _size(text):
    """N (a cube) or D,H,W, positive integers (each world's least size is checked with the
    world, ``WORLD_MIN_SIZE``)."""
    parts = str(text).replace(" ", "").split(",")
    try:
        vals = tuple(int(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) == 1:
        vals = vals * 3
    if len(vals) != 3 or min(vals) < 1:
        raise argparse.ArgumentTypeError(f"expected N or D,H,W, positive integers, got {text!r}")
    return vals


def _add_voxels_parser(sub):
    from .formulations import FORMULATIONS
    from .voxels import METHODS as VOXEL_METHODS

    sv = sub.add_parser(
        "voxels", help="solve a 3D voxel grid, trace a path and draw it",
        description="Solve a (D, H, W) voxel grid (axis 0 the height; a .npy or .binvox file, or a "
        "generated world), trace a descent path and a streamline from the start to the goal, and "
        "write slices.png, view3d.png and summary.json into the --out folder.")
    sv.add_argument("grid", nargs="?", metavar="GRID", help="a .npy or .binvox voxel file (or give --world)")
    sv.add_argument("--world", choices=["building", "forest", "maze"], help="a generated world instead of GRID")
    least = "; ".join(f"{w} {','.join(map(str, v))}" for w, v in WORLD_MIN_SIZE.items())
    sv.add_argument("--size", type=_size, default=(24, 24, 24), metavar="N|D,H,W",
                    help=f"the generated world's size (default 24; at least: {least})")
    sv.add_argument("--seed", type=int, default=0, help="the generated world's seed (default 0)")
    sv.add_argument("--goal", type=_triple, metavar="Z,R,C", help="goal voxel (default: the first free voxel)")
    sv.add_argument("--start", type=_triple, metavar="Z,R,C", help="start voxel (default: the last free voxel)")
    sv.add_argument("--connectivity", type=int, choices=[6, 26], default=26, help="trace connectivity (default 26)")
    sv.add_argument("--out", required=True, metavar="DIR", help="folder for the pictures and summary.json")
    sv.add_argument("--json", action="store_true", help="print the summary as one JSON object to stdout")
    # the 3D methods and their omega, under their own names (args.voxel_method, ...): main()
    # resolves and checks args.method against the 2D table
    g = sv.add_argument_group("solver options")
    g.add_argument("--method", dest="voxel_method", type=_spelled(VOXEL_METHODS), choices=list(VOXEL_METHODS),
                   default=None, help="3D solver, any case (default: direct on the CPU, sor on an accelerator)")
    g.add_argument("--omega", dest="voxel_omega", type=_omega, default=None, metavar="OMEGA",
                   help="SOR relaxation factor of the sweep methods, a number in [0.01, 2) (default 1.7) "
                   "or 'auto' (method sor, formulation paper)")
    g.add_argument("--formulation", dest="voxel_formulation", type=_spelled(FORMULATIONS),
                   choices=list(FORMULATIONS), default="extended", help="potential formulation (default extended)")
    add_stopping_options(g)
    add_quiet_option(sv)


def _load_voxels(args):
    import numpy as np

    from .voxels import load_binvox, load_npy, worlds

    if (args.grid is None) == (args.world is None):
        raise UsageError("give a voxel file GRID or --world, not both" if args.grid else
                         "give a voxel file GRID (.npy, .binvox) or --world")
    if args.world:
        size = "x".join(map(str, args.size))
        least = WORLD_MIN_SIZE[args.world]
        if any(v < n for v, n in zip(args.size, least)):
            raise UsageError(f"--size {size}: a generated {args.world} is at least {'x'.join(map(str, least))} "
                             "(D,H,W)")
        try:
            return getattr(worlds, args.world)(*args.size, seed=args.seed), f"{args.world} {size}"
        except ValueError as e:
            raise UsageError(str(e)) from None
    readers = {".npy": load_npy, ".binvox": lambda p: load_binvox(p)[0]}
    reader = readers.get(os.path.splitext(args.grid)[1].lower())
    if not os.path.isfile(args.grid):
        raise UsageError(f"voxel grid {args.grid} not found" + (" (a folder)" if os.path.isdir(args.grid) else ""))
    if reader is None:
        raise UsageError(f"voxel grid {args.grid}: expected a .npy or .binvox file")
    try:
        grid = reader(args.grid)
    except (ValueError, OSError) as e:
        raise UsageError(str(e)) from None
    if grid.all():
        raise UsageError(f"voxel grid {args.grid} has no free voxel")
    return np.asarray(grid, bool), os.path.basename(args.grid)


def cmd_voxels(args):
    import numpy as np

    from . import voxels
    from .solvers.settings import default_method
    from .status import Status
    from .voxels._solve import check_settings

    try:  # the solver's settings, before any other work (as main() checks the 2D ones)
        check_settings(args.voxel_method, args.voxel_formulation, args.voxel_omega, args.tol, args.max_iters,
                       args.patience, None)
    except ValueError as e:
        raise UsageError(str(e)) from None
    grid, name = _load_voxels(args)
    free = np.argwhere(~grid)
    if len(free) < 2:
        raise UsageError(f"voxel grid {name} has one free voxel: nothing to plan (it needs two at least)")
    goal = args.goal if args.goal is not None else tuple(int(v) for v in free[0])
    start = args.start if args.start is not None else tuple(int(v) for v in free[-1])
    shape = "x".join(map(str, grid.shape))
    for what, cell in (("goal", goal), ("start", start)):
        if not all(0 <= v < n for v, n in zip(cell, grid.shape)):
            raise UsageError(f"{what} {cell} lies outside the {shape} voxel grid")
        if grid[cell]:
            raise UsageError(f"{what} {cell} lies on an occupied voxel")
    rec = {"grid": name, "shape": list(grid.shape), "goal": list(goal), "start": list(start)}
    if start == goal:  # answered without a solve, as in ``plan``: only summary.json is written
        _check_folder(args.out, "--out")
        rec.update(solved=False, connectivity=args.connectivity, path_status="REACHED", path_cells=[list(start)],
                   path_length=0.0, streamline_status="REACHED", streamline_length=0.0, pictures={})
        summary = _write_summary(args.out, rec)
        if args.json:
            _print_json(rec)
        else:
            print(f"{name}: {shape} voxels, start {start} is the goal: nothing to solve")
            print(f"path ({args.connectivity} neighbours): REACHED, 1 voxel, length 0.0; "
                  "streamline: REACHED, length 0.0")
            print(f"written: {summary}")
        return 0
    if not _connected(grid, start, goal):
        if args.json:  # a record as ``plan`` prints: no solve, no pictures
            _print_json({**rec, "solved": False, "connectivity": args.connectivity, "path_status": "UNREACHABLE",
                         "path_cells": [list(start)], "path_length": 0.0})
        raise Failure(f"path UNREACHABLE: start {start} and goal {goal} lie in separate free regions, "
                      "so no path exists (checked before solving)")
    _need_matplotlib("voxels")
    _check_folder(args.out, "--out")

    # The solve checks its settings before any work: the folder is made after them.
    method = args.voxel_method or default_method()
    with _progress(args) as progress:
        progress.start(f"solving {name} ({method})")
        t0 = time.perf_counter()
        try:
            sol = voxels.solve(grid, goal, method=args.voxel_method, formulation=args.voxel_formulation,
                               omega=args.voxel_omega, tol=args.tol, max_iters=args.max_iters,
                               patience=args.patience, throw=False)
            np.asarray(sol.potential)
        except ValueError as e:
            raise UsageError(str(e)) from None
        seconds = time.perf_counter() - t0
        try:
            os.makedirs(args.out, exist_ok=True)
        except OSError as e:
            raise UsageError(f"cannot create {args.out}: {e.strerror or e}") from None
        status = Status(int(sol.status))
        progress.start("tracing")
        path = voxels.trace(sol, start, connectivity=args.connectivity)
        line = voxels.streamline(sol, start)
        progress.start("drawing")
        from .voxels.plotting import plot_3d, plot_slices

        pictures = {"slices": os.path.join(args.out, "slices.png"), "view3d": os.path.join(args.out, "view3d.png")}
        title = f"{name}: {sol.method} ({sol.formulation}), {path.status.name}"
        _save_figure(plot_slices(sol, [path, line], title=title), pictures["slices"])
        _save_figure(plot_3d(sol, [path, line], title=title), pictures["view3d"])
    direct = sol.method == "direct"
    rec.update({"solved": True, "method": sol.method, "formulation": sol.formulation, "status": status.name,
                "iterations": int(sol.iterations), "stuck_cells": int(sol.stuck_cells), "seconds": round(seconds, 4),
                "omega": None if direct else float(sol.omega),
                "tol": None if direct else float(sol.tol),  # the direct method has no sweeps to stop
                "connectivity": args.connectivity, "path_status": path.status.name,
                "path_cells": path.cells.tolist(), "path_length": path.length_cells,
                "streamline_status": line.status.name, "streamline_length": line.length_cells,
                "pictures": pictures})
    summary = _write_summary(args.out, rec)
    if args.json:
        _print_json(rec)
    else:
        print(f"{name}: {shape} voxels, goal {goal}, start {start}, {sol.method} ({sol.formulation})")
        steps = "factorizations" if direct else "sweeps"
        print(f"{status.name} after {rec['iterations']} {steps} in {seconds:.2f} s, "
              f"stuck voxels {rec['stuck_cells']}")
        print(f"path ({args.connectivity} neighbours): {path.status.name}, {len(path.cells)} voxels, "
              f"length {path.length_cells:.1f}; streamline: {line.status.name}, length {line.length_cells:.1f}")
        print(f"written: {pictures['slices']}, {pictures['view3d']}, {summary}")
    if not status.ok:
        raise Failure(f"solve ended {status.name}: {status_advice(status, sol.method, args.max_iters, voxels=True)}")
    if not path.reached:
        raise Failure(f"path {path.status.name}: {path.status.message}")
    return 0


def _write_summary(folder, rec):
    """``rec`` as ``folder``/summary.json (the folder made if need be); returns its path."""
    summary = os.path.join(folder, "summary.json")
    try:
        os.makedirs(folder, exist_ok=True)
        with open(summary, "w", encoding="utf-8") as fh:
            json.dump(rec, fh, indent=1)
    except OSError as e:
        raise UsageError(f"cannot write {summary}: {e.strerror or e}") from None
    return summary


COMMANDS = {"plan": cmd_plan, "solve": cmd_solve, "scen": cmd_scen, "demo": cmd_demo,
            "voxels": cmd_voxels}


def main(argv=None) -> int:
    """Entry point of ``hpf-jax``; returns the exit code."""
    try:
        import jax

        jax.config.update("jax_enable_x64", True)
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # --help, --version
            return int(e.code or 0)
        if args.command is None:
            parser.print_help(sys.stderr)
            return 2
        if args.quiet_before:
            args.quiet = True
        if getattr(args, "method", "") is None:
            from .solvers.settings import default_method

            args.method = default_method()
            args.method_by_default = True
        if hasattr(args, "method"):
            _check_settings(args)
        return COMMANDS[args.command](args)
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
