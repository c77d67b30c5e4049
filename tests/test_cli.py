"""The hpf-jax command line, end to end through main([...]): plan, solve, demo, the shared
solver options, --units m, --devices, --version, progress, and the checks made before a solve.
The scen command is in test_cli_scen.py."""

import json

import numpy as np
import pytest

import hpf_jax
from hpf_jax import cli
from hpf_jax.cli import main
from hpf_jax.io import save_png

SHAPE = (24, 40)


def room():
    g = np.zeros(SHAPE, bool)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = True
    g[8:16, 12:20] = True
    return g


@pytest.fixture
def map_file(tmp_path):
    return str(save_png(room(), tmp_path / "room.png"))


@pytest.fixture
def pocket_file(tmp_path):
    """A room with an enclosed pocket: (4, 34) cannot reach (20, 5)."""
    g = room()
    g[2:7, 31:38] = True
    g[3:6, 32:37] = False
    return str(save_png(g, tmp_path / "pocket.png"))


@pytest.fixture
def metric_map(tmp_path):
    """The room as a ROS map (PGM + YAML), 0.5 m per cell, origin (1, 2): cell (r, c) has its
    centre at x = 1 + 0.5 (c + 0.5), y = 2 + 0.5 (H - 1 - r + 0.5)."""
    return ros_room(tmp_path, "room", (1.0, 2.0))


def ros_room(folder, name, origin):
    """The room written as ``name``.pgm and ``name``.yaml, 0.5 m per cell at ``origin``."""
    g = room()
    h, w = g.shape
    pix = np.where(g, 0, 254).astype(np.uint8)
    (folder / f"{name}.pgm").write_bytes(f"P5\n{w} {h}\n255\n".encode() + pix.tobytes())
    y = folder / f"{name}.yaml"
    y.write_text(f"image: {name}.pgm\nresolution: 0.5\norigin: [{origin[0]}, {origin[1]}, 0.0]\nnegate: 0\n"
                 "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return str(y)


def world(cell, h=SHAPE[0]):
    r, c = cell
    return f"{1 + 0.5 * (c + 0.5)},{2 + 0.5 * (h - 1 - r + 0.5)}"


@pytest.fixture
def no_solve(monkeypatch):
    """Fail the test if the command solves anything."""
    def boom(*a, **k):
        raise AssertionError("the command solved although it had its answer (or error) before")

    monkeypatch.setattr(hpf_jax, "solve", boom)


@pytest.fixture
def terminal(monkeypatch):
    """Pretend stderr is a terminal and show progress from the start."""
    monkeypatch.setattr(cli, "_stderr_is_terminal", lambda: True)
    monkeypatch.setattr(cli, "PROGRESS_DELAY_S", 0.0)


def _one_error_line(err):
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("hpf-jax: note:")]
    assert len(lines) == 1, err
    assert lines[0].startswith("hpf-jax: error: ") and "Traceback" not in err
    return lines[0]


# ---------------------------------------------------------------- plan and solve


def test_solve_json(map_file, tmp_path, capsys):
    npy = tmp_path / "phi.npy"
    rc = main(["solve", map_file, "--goal", "20,35", "--method", "sor", "--formulation", "log",
               "--json", "--save", str(npy)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    rec = json.loads(out)  # stdout holds only the JSON object
    for key in ("method", "omega", "iterations", "status", "change", "seconds", "shape",
                "stuck_cells", "formulation"):
        assert key in rec
    assert rec["method"] == "sor" and rec["formulation"] == "log" and rec["shape"] == list(SHAPE)
    assert rec["status"] in ("CONVERGED", "ROUNDING_FLOOR") and rec["stuck_cells"] == 0
    assert rec["tol"] == 1e-16
    assert err == ""  # stderr is not a terminal here: no progress line
    assert np.load(npy).shape == SHAPE


def test_plan_json_and_picture(map_file, tmp_path, capsys):
    png = tmp_path / "plan.png"
    rc = main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--method", "sor",
               "--formulation", "log", "--json", "--quiet", "--out", str(png), "--connectivity", "8"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert err == ""
    rec = json.loads(out)
    assert rec["path_status"] == "REACHED" and rec["solved"] is True
    assert rec["path_cells"][0] == [2, 2] and rec["path_cells"][-1] == [20, 35]
    assert rec["path_length"] > 0 and "status" in rec
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_streamline(map_file, tmp_path, capsys):
    """--streamline: the smooth line beside the cell path, in the JSON record, the text and
    the picture; it starts at the start, ends at the goal and keeps to free cells."""
    png = tmp_path / "plan.png"
    rc = main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--streamline", "--json", "--quiet",
               "--out", str(png)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    rec = json.loads(out)
    assert rec["path_status"] == "REACHED" and rec["streamline_status"] == "REACHED" and rec["streamline_reached"]
    pts = np.asarray(rec["streamline_points"])
    assert pts.shape[1] == 2 and pts[0].tolist() == [2.0, 2.0] and pts[-1].tolist() == [20.0, 35.0]
    cells = np.floor(pts + 0.5).astype(int)
    assert not room()[cells[:, 0], cells[:, 1]].any()
    seg = np.sqrt(np.sum(np.diff(pts, axis=0) ** 2, axis=1))
    assert rec["streamline_length"] == pytest.approx(seg.sum()) and rec["streamline_length_m"] is None
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc = main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--streamline", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "path: REACHED" in out and "streamline: REACHED" in out


@pytest.mark.parametrize("cmd", ["plan", "solve"])
def test_default_method_text_output(map_file, capsys, cmd):
    """The default method (direct on the CPU) has no omega and counts factorizations."""
    argv = [cmd, map_file, "--goal", "20,35", "--quiet"] + (["--start", "2,2"] if cmd == "plan" else [])
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "direct (extended)" in out and "factorizations" in out and "omega" not in out
    if cmd == "plan":
        assert "path: REACHED" in out


def test_plan_direct_json_omega_null(map_file, capsys):
    rc = main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--json", "--quiet",
               "--method", "direct"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    rec = json.loads(out)
    assert rec["method"] == "direct" and rec["omega"] is None and rec["path_status"] == "REACHED"
    assert rec["tol"] is None  # the direct method has no sweeps to stop: no tol applies


def test_goal_on_the_map_edge(tmp_path, capsys):
    """Edge cells are ordinary cells: an open map, goal and start on its border."""
    f = str(save_png(np.zeros((12, 16), bool), tmp_path / "open.png"))
    rc = main(["plan", f, "--start", "11,0", "--goal", "0,15", "--json", "--quiet", "--connectivity", "8"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    rec = json.loads(out)
    assert rec["path_cells"][0] == [11, 0] and rec["path_cells"][-1] == [0, 15]


# ---------------------------------------------------------------- shared options, version


def test_solver_options_declared_once():
    """Every solving command takes the same solver options with the same defaults, and the
    defaults are the library's."""
    import dataclasses

    from hpf_jax.solvers import SolverSettings

    parser = cli.build_parser()
    base = {"plan": ["plan", "m", "--goal", "1,1", "--start", "2,2"], "solve": ["solve", "m", "--goal", "1,1"],
            "scen": ["scen", "f.map.scen"], "demo": ["demo"]}
    keys = ("method", "omega", "formulation", "tol", "max_iters", "patience", "devices", "quiet")
    got = {cmd: {k: getattr(parser.parse_args(argv), k) for k in keys} for cmd, argv in base.items()}
    assert all(v == got["plan"] for v in got.values()), got
    lib = {f.name: f.default for f in dataclasses.fields(SolverSettings)}
    d = got["plan"]
    assert d["tol"] == lib["tol"] and d["max_iters"] == lib["max_iters"] and d["patience"] == lib["patience"]
    assert d["formulation"] == lib["formulation"] == "extended" and d["method"] is None and d["devices"] is None
    assert d == {**cli.solver_defaults(), "quiet": False}
    # and each option given on any of them parses the same way
    extra = ["--method", "sor", "--omega", "auto", "--tol", "1e-9", "--max-iters", "7", "--patience", "5",
             "--devices", "all", "--formulation", "log", "--quiet"]
    parsed = [{k: getattr(parser.parse_args(argv + extra), k) for k in keys} for argv in base.values()]
    assert all(p == parsed[0] for p in parsed)
    assert parsed[0]["omega"] == "auto" and parsed[0]["devices"] == "all" and parsed[0]["max_iters"] == 7


def test_stopping_options_help_true_for_both_kinds_of_method():
    from hpf_jax.solvers import direct

    sub = cli.build_parser()._subparsers._group_actions[0].choices["solve"]
    helps = {a.dest: " ".join(a.help.split()) for a in sub._actions}
    assert "most sweeps (default 200000)" in helps["max_iters"]
    assert f"most factorizations, never more than {direct.MAX_ROUNDS}" in helps["max_iters"]
    for key in ("tol", "patience"):
        assert helps[key].startswith("iterative methods:") and "direct method" in helps[key]


def test_version(capsys):
    assert main(["--version"]) == 0
    assert hpf_jax.__version__ in capsys.readouterr().out


def test_help_exits_0(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "plan" in out and "scen" in out


# ---------------------------------------------------------------- --units m


def test_units_m(metric_map, capsys):
    rc = main(["plan", metric_map, "--units", "m", "--start", world((2, 2)), "--goal", world((20, 35)),
               "--json", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    rec = json.loads(out)
    assert rec["start"] == [2, 2] and rec["goal"] == [20, 35] and rec["units"] == "m"
    assert rec["path_cells"][0] == [2, 2] and rec["path_cells"][-1] == [20, 35]
    assert rec["path_length_m"] == pytest.approx(0.5 * rec["path_length"])


def test_units_m_solve(metric_map, capsys):
    rc = main(["solve", metric_map, "--units", "m", "--goal", world((20, 35)), "--json", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert json.loads(out)["goal"] == [20, 35]


@pytest.mark.parametrize("where, words", [
    ("plain", ["--units m", "no resolution"]),
    ("outside", ["--units m", "outside"]),
])
def test_units_m_errors_exit_2(map_file, metric_map, capsys, no_solve, where, words):
    f = map_file if where == "plain" else metric_map
    goal = "100,100" if where == "outside" else "3,3"
    rc = main(["plan", f, "--units", "m", "--start", world((2, 2)), "--goal", goal, "--quiet"])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2
    for w in words:
        assert w in line


def test_units_m_occupied_cell_names_the_metres(metric_map, capsys, no_solve):
    for cmd in ("plan", "solve"):
        extra = ["--start", world((2, 2))] if cmd == "plan" else []
        rc = main([cmd, metric_map, "--units", "m", "--goal", world((10, 15)), "--quiet"] + extra)
        line = _one_error_line(capsys.readouterr().err)
        x, y = world((10, 15)).split(",")
        assert rc == 2 and line.endswith(f"goal ({float(x):g}, {float(y):g}) m is cell (10, 15), which is occupied")


# ---------------------------------------------------------------- --devices


def test_devices_with_an_iterative_method(map_file, capsys):
    rc = main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--method", "sor", "--devices", "1",
               "--formulation", "log", "--quiet", "--json"])  # the configuration compiled above
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert json.loads(out)["path_status"] == "REACHED"


@pytest.mark.parametrize("extra, words", [
    (["--devices", "1", "--method", "direct"], ["--devices", "direct"]),
    (["--devices", "0", "--method", "sor"], ["--devices"]),
    (["--devices", "many", "--method", "sor"], ["--devices"]),
    (["--devices", "4096", "--method", "sor"], ["--devices 4096", "local device"]),
    (["--method", "direct", "--omega", "1.5"], ["omega"]),
    (["--method", "sor", "--omega", "2.5"], ["omega"]),
])
def test_bad_solver_options_exit_2_before_the_solve(map_file, capsys, no_solve, extra, words):
    rc = main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--quiet"] + extra)
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2
    for w in words:
        assert w in line


def test_devices_with_the_default_method_names_a_way_on(map_file, capsys, no_solve, monkeypatch):
    from hpf_jax.solvers import settings

    monkeypatch.setattr(settings, "default_method", lambda: "direct")  # the CPU's default
    rc = main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--quiet", "--devices", "3"])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2 and "direct (the default on the CPU)" in line and line.endswith("e.g. --method sor")


@pytest.mark.parametrize("have, words", [(1, "there is 1 local device"), (3, "there are 3 local devices")])
def test_devices_beyond_the_local_ones_worded(map_file, capsys, no_solve, monkeypatch, have, words):
    import jax

    monkeypatch.setattr(jax, "local_device_count", lambda *a: have)
    rc = main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--quiet", "--method", "sor",
               "--devices", "8"])
    assert rc == 2
    assert _one_error_line(capsys.readouterr().err).endswith(f"--devices 8: {words}")


# ---------------------------------------------------------------- how options are written


@pytest.fixture
def negative_origin_map(tmp_path):
    """The room as a ROS map at 0.5 m per cell with origin (-10, -10): cell (r, c) has its
    centre at x = -10 + 0.5 (c + 0.5), y = -10 + 0.5 (H - 1 - r + 0.5)."""
    return ros_room(tmp_path, "neg", (-10.0, -10.0))


def test_negative_coordinates_as_written(negative_origin_map, capsys, no_solve):
    """--start -8.75,-8.25 (not only --start=-8.75,-8.25): cell (20, 2) of a map whose origin
    is (-10, -10); start = goal, so the answer needs no solve."""
    for argv in (["--start", "-8.75,-8.25", "--goal", "-8.75,-8.25"],
                 ["--start=-8.75,-8.25", "--goal", "-8.75, -8.25"],
                 ["--sta", "-8.75,-8.25", "--goal", "-.875e1,-8.25"]):
        rc = main(["plan", negative_origin_map, "--units", "m", "--json", "--quiet"] + argv)
        out, err = capsys.readouterr()
        assert rc == 0, err
        rec = json.loads(out)
        assert rec["start"] == rec["goal"] == [20, 2] and rec["start_m"] == [-8.75, -8.25]


def test_negative_values_joined_to_their_option():
    join = cli.join_negative_values
    assert join(["plan", "m", "--goal", "-1.8,-0.8", "--start", "1,2"]) == ["plan", "m", "--goal=-1.8,-0.8",
                                                                        "--start", "1,2"]
    assert join(["--tol", "-1", "--goal", "-.5,3", "--seed", "-3"]) == ["--tol=-1", "--goal=-.5,3", "--seed=-3"]
    # an option's own value, an option after an option, a word after "--": left as they are
    for argv in (["--goal=-1,2"], ["--goal", "--start", "1,2"], ["--", "-1,2"], ["--json", "--", "--x", "-1,2"],
                 ["-h", "-1,2"], ["--goal", "-x"]):
        assert join(argv) == argv
    parser = cli.build_parser()
    args = parser.parse_args(["solve", "m", "--goal", "-1.8,-0.8", "--tol", "-1"])
    assert args.goal == (-1.8, -0.8) and args.tol == -1
    assert parser.parse_args(["voxels", "--world", "maze", "--goal", "-1,0,2", "--out", "d"]).goal == (-1, 0, 2)
    assert "negative values" in parser._subparsers._group_actions[0].choices["plan"].format_help()


def test_method_and_formulation_in_any_case(map_file, capsys, no_solve):
    parser = cli.build_parser()
    args = parser.parse_args(["solve", "m", "--goal", "1,1", "--method", "SOR", "--formulation", "Log"])
    assert args.method == "sor" and args.formulation == "log"
    assert parser.parse_args(["plan", "m", "--goal", "1,1", "--start", "2,2", "--method", "4-BLSOR"]).method == "4-blsor"
    args = parser.parse_args(["voxels", "--world", "maze", "--method", "8-BLSOR", "--formulation", "PAPER",
                              "--out", "d"])
    assert args.voxel_method == "8-blsor" and args.voxel_formulation == "paper"
    rc = main(["plan", map_file, "--start", "20,35", "--goal", "20,35", "--json", "--quiet", "--method", "Direct"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert json.loads(out)["method"] == "direct"
    assert main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--quiet", "--method", "Magic"]) == 2
    assert "invalid choice: 'Magic'" in _one_error_line(capsys.readouterr().err)


def test_quiet_before_the_command(map_file, capsys, terminal, no_solve):
    assert cli.build_parser().parse_args(["--quiet", "demo"]).quiet_before is True
    rc = main(["--quiet", "plan", map_file, "--start", "20,35", "--goal", "20,35", "--json"])
    out, err = capsys.readouterr()
    assert rc == 0 and err == ""
    assert json.loads(out)["path_status"] == "REACHED"


# ---------------------------------------------------------------- answers before the solve


def test_start_is_goal_answered_at_once(map_file, capsys, no_solve):
    rc = main(["plan", map_file, "--start", "20,35", "--goal", "20,35", "--json", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    rec = json.loads(out)
    assert rec["solved"] is False and rec["path_status"] == "REACHED"
    assert rec["path_cells"] == [[20, 35]] and rec["path_length"] == 0
    rc = main(["plan", map_file, "--start", "20,35", "--goal", "20,35", "--json", "--quiet", "--streamline"])
    rec = json.loads(capsys.readouterr()[0])
    assert rc == 0 and rec["streamline_status"] == "REACHED" and rec["streamline_points"] == [[20.0, 35.0]]


def test_start_is_goal_text(map_file, tmp_path, capsys, no_solve):
    png = tmp_path / "same.png"
    assert main(["plan", map_file, "--start", "20,35", "--goal", "20,35", "--quiet", "--out", str(png)]) == 0
    out = capsys.readouterr().out
    assert "nothing to solve" in out and "path: REACHED" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_start_is_goal_picture_without_suffix(map_file, tmp_path, capsys, no_solve):
    """A picture name without a suffix is written as a PNG under the name + ".png", and the
    output says so."""
    base = tmp_path / "picnoext"
    for extra in (["--json"], []):
        assert main(["plan", map_file, "--start", "20,35", "--goal", "20,35", "--quiet",
                     "--out", str(base)] + extra) == 0
        out = capsys.readouterr().out
        if extra:
            assert json.loads(out)["picture"] == str(base) + ".png"
        else:
            assert f"picture written to {base}.png" in out
    assert (tmp_path / "picnoext.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not base.exists()


def test_picture_without_suffix_after_a_solve(map_file, tmp_path, capsys):
    base = tmp_path / "field"
    rc = main(["solve", map_file, "--goal", "20,35", "--quiet", "--json", "--out", str(base)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert json.loads(out)["picture"] == str(base) + ".png"
    assert (tmp_path / "field.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("cmd", ["plan", "solve"])
def test_picture_format_checked_before_the_solve(map_file, tmp_path, capsys, no_solve, cmd):
    pic = str(tmp_path / "pic.foo")
    argv = [cmd, map_file, "--goal", "20,35", "--out", pic, "--quiet"] + (["--start", "2,2"] if cmd == "plan" else [])
    assert main(argv) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert f"--out {pic}" in line and "'foo' is not supported" in line and "png" in line and "svg" in line
    assert not (tmp_path / "pic.foo").exists()


@pytest.mark.parametrize("name, words", [
    ("grid.binvox", ["grid.binvox", "3D voxel grid", "hpf-jax voxels"]),
    ("tiny.map.scen", ["tiny.map.scen", "scenario list", "hpf-jax scen"]),
])
def test_files_of_other_commands_name_the_command(tmp_path, capsys, no_solve, name, words):
    f = tmp_path / name
    f.write_bytes(b"#binvox 1\ndim 2 2 2\ndata\n\x00\x08" if name.endswith(".binvox") else
                  b"version 1\n0\ttiny.map\t8\t8\t0\t0\t7\t7\t9.9\n")
    assert main(["solve", str(f), "--goal", "0,0", "--quiet"]) == 2
    line = _one_error_line(capsys.readouterr().err)
    for w in words:
        assert w in line
    assert "hpf_jax.io" not in line


def test_unreachable_start_answered_at_once(pocket_file, capsys, no_solve):
    rc = main(["plan", pocket_file, "--start", "4,34", "--goal", "20,5", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 1
    line = _one_error_line(err)
    assert "UNREACHABLE" in line and "no path exists" in line
    assert "UNREACHABLE" in out


def test_unreachable_json(pocket_file, capsys, no_solve):
    rc = main(["plan", pocket_file, "--start", "4,34", "--goal", "20,5", "--quiet", "--json"])
    out, err = capsys.readouterr()
    assert rc == 1
    rec = json.loads(out)
    assert rec["path_status"] == "UNREACHABLE" and rec["solved"] is False and rec["path_reached"] is False
    rc = main(["plan", pocket_file, "--start", "4,34", "--goal", "20,5", "--quiet", "--json", "--streamline"])
    rec = json.loads(capsys.readouterr()[0])
    assert rc == 1 and rec["streamline_status"] == "UNREACHABLE" and rec["streamline_reached"] is False


@pytest.mark.parametrize("cmd, option, target", [
    ("plan", "--out", "missing/plan.png"),
    ("solve", "--out", "missing/field.png"),
    ("solve", "--save", "missing/phi.npy"),
    ("solve", "--save", "."),
])
def test_output_folders_checked_before_the_solve(map_file, tmp_path, capsys, no_solve, cmd, option, target):
    path = str(tmp_path / target)
    argv = [cmd, map_file, "--goal", "20,35", option, path, "--quiet"]
    if cmd == "plan":
        argv += ["--start", "2,2"]
    assert main(argv) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert option in line and ("does not exist" in line or "is a folder" in line)


@pytest.mark.parametrize("grid", [
    np.zeros((1, 1), bool),                       # 1x1
    np.array([[True, True, True], [True, False, True]]),  # one free cell
])
@pytest.mark.parametrize("cmd", ["plan", "solve"])
def test_degenerate_map_exits_2(tmp_path, capsys, no_solve, grid, cmd):
    f = tmp_path / "tiny.npy"
    np.save(f, grid)
    cell = ",".join(map(str, np.argwhere(~grid)[0]))
    argv = [cmd, str(f), "--goal", cell, "--quiet"] + (["--start", cell] if cmd == "plan" else [])
    assert main(argv) == 2
    assert "free cell" in _one_error_line(capsys.readouterr().err)


def test_a_thin_map_is_not_degenerate(tmp_path, capsys):
    f = tmp_path / "row.npy"
    np.save(f, np.zeros((1, 6), bool))
    assert main(["plan", str(f), "--start", "0,5", "--goal", "0,0", "--quiet"]) == 0
    assert "path: REACHED" in capsys.readouterr().out


@pytest.mark.parametrize("argv, words", [
    (["solve", "no/such/map.png", "--goal", "3,3"], ["no/such/map.png"]),
    (["solve", "room-that-does-not-exist", "--goal", "3,3"], ["not found"]),
    (["plan", "MAP", "--start", "10,15", "--goal", "20,35"], ["start (10, 15)", "occupied"]),
    (["plan", "MAP", "--start", "2,2", "--goal", "50,35"], ["goal (50, 35)", "outside"]),
    (["plan", "MAP", "--start", "2.5,2", "--goal", "20,35"], ["start", "integer"]),
    (["solve", "MAP", "--goal", "2;2"], ["--goal"]),
    (["solve", "MAP", "--goal", "2,2", "--omega", "fast"], ["omega"]),
    (["solve", "MAP", "--goal", "2,2", "--method", "magic"], ["--method"]),
    (["solve", "MAP", "--goal", "2,2", "--tol", "-1"], ["tol"]),
    (["solve", "MAP"], ["--goal"]),
    (["solve", "TMP", "--goal", "3,3"], ["folder"]),
])
def test_bad_input_is_one_line_and_exit_2(map_file, tmp_path, capsys, no_solve, argv, words):
    argv = [map_file if a == "MAP" else str(tmp_path) if a == "TMP" else a for a in argv]
    rc = main(argv + ["--quiet"])
    out, err = capsys.readouterr()
    assert rc == 2
    line = _one_error_line(err)
    for w in words:
        assert w in line


def test_bad_map_file(tmp_path, capsys):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    assert main(["solve", str(bad), "--goal", "3,3"]) == 2
    _one_error_line(capsys.readouterr().err)


def test_solve_failure_exit_1(map_file, capsys):
    rc = main(["solve", map_file, "--goal", "20,35", "--method", "sor", "--formulation", "log",
               "--max-iters", "3", "--json", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 1
    assert json.loads(out)["status"] == "MAX_ITERS"
    line = _one_error_line(err)
    assert "MAX_ITERS" in line and "--max-iters 3" in line
    assert "--method 4-blsor-full" in line and "'4-blsor'" not in line


def test_sweep_and_factorization_limits_advised_apart():
    from hpf_jax.solvers import direct
    from hpf_jax.status import Status

    advice = cli.status_advice
    assert advice(Status.STAGNATED, "sor", 10) == Status.STAGNATED.message
    assert "--method 4-blsor-full" not in advice(Status.MAX_ITERS, "4-blsor-full", 10)
    assert "--method direct" in advice(Status.MAX_ITERS, "4-blsor-full", 10)
    few = advice(Status.MAX_ITERS, "direct", 2)
    assert "after 2 factorizations" in few and "raise --max-iters" in few and "sweep" not in few
    most = advice(Status.MAX_ITERS, "direct", 10 ** 6)
    assert f"after {direct.MAX_ROUNDS} factorizations" in most and "--method sor" in most
    in_3d = advice(Status.MAX_ITERS, "sor", 10, voxels=True)  # 3D has no full-block methods
    assert "--method direct" in in_3d and "blsor" not in in_3d and "auto" not in in_3d


# ---------------------------------------------------------------- progress and notes


def test_progress_is_one_line_rewritten(map_file, capsys, terminal):
    rc = main(["solve", map_file, "--goal", "20,35", "--method", "sor", "--formulation", "log"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "\r" in err and "\n" not in err  # rewritten in place, never a scroll of lines
    assert "solving" in err
    assert err.endswith("\r") and err.rsplit("\r", 2)[-2].strip() == ""  # wiped at the end


def test_progress_off_with_quiet(map_file, capsys, terminal):
    assert main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_progress_widget():
    import io

    p = cli.Progress(True, delay=0.0, interval=0.01)
    p.stream = io.StringIO()
    p.start("step one")
    p.detail("sweep 10")
    import time

    time.sleep(0.1)
    p.start("step two")
    time.sleep(0.1)
    p.close()
    text = p.stream.getvalue()
    assert "step one" in text and "step two" in text and "sweep 10" in text and "\n" not in text
    q = cli.Progress(False)
    q.stream = io.StringIO()
    q.start("x")
    q.close()
    assert q.stream.getvalue() == ""


def test_estimate_grows_with_size_and_notes_long_solves(map_file, capsys, monkeypatch):
    def est(n, method, form="extended", maps=1):
        low, high = cli.estimate_seconds(n, method, form, maps)
        assert 0 < low <= high
        return high

    for method in ("direct", "sor", "2-blsor", "4-blsor", "gs"):
        assert est(1000, method) < est(100_000, method) < est(10 ** 7, method)
        assert est(100_000, method, maps=4) == pytest.approx(4 * est(100_000, method))
    assert est(2048 ** 2, "direct") > 60 > est(256 ** 2, "direct")
    assert est(1024 ** 2, "sor") > 60 > est(64 ** 2, "sor")
    assert est(128 ** 2, "gs") > est(128 ** 2, "sor")
    assert est(512 ** 2, "direct", "paper") < est(512 ** 2, "direct")
    monkeypatch.setattr(cli, "LONG_SOLVE_S", 0.0)  # every solve counts as long
    assert main(["solve", map_file, "--goal", "20,35"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("hpf-jax: note:") and "estimate" in err and err.count("\n") == 1
    assert main(["solve", map_file, "--goal", "20,35", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


# ---------------------------------------------------------------- demo


def test_demo_small_map(tmp_path, capsys):
    out_dir = tmp_path / "demo"
    rc = main(["demo", "--map", "small64", "--out", str(out_dir), "--method", "sor",
               "--max-iters", "4000", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "Traceback" not in err
    for name in ("top_left_to_bottom_left", "top_right_to_bottom_middle", "sweeps", "stuck cells"):
        assert name in out
    assert out.count("REACHED") == 2
    for png in ("hpf_demo_field.png", "hpf_demo_paths.png"):
        assert (out_dir / png).stat().st_size > 1000


def test_demo_out_checked_before_the_solve(tmp_path, capsys, no_solve):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert main(["demo", "--map", "small64", "--out", str(blocker / "sub"), "--quiet"]) == 2
    assert "cannot create" in _one_error_line(capsys.readouterr().err)


def test_a_bare_ros_pgm_warns_and_takes_unknown(tmp_path, capsys):
    """ROS's unknown grey in a PGM given without its YAML: a warning in the command line's
    terms (--unknown), shown even with --quiet; --unknown occupied reads it as map_server does."""
    g = room()
    h, w = g.shape
    pix = np.where(g, 0, 254).astype(np.uint8)
    pix[:, 26:] = 205  # unknown space on the right, beyond the room's column 25
    f = tmp_path / "scan.pgm"
    f.write_bytes(f"P5\n{w} {h}\n255\n".encode() + pix.tobytes())
    assert main(["solve", str(f), "--goal", "20,5", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "hpf-jax: warning:" in err and "scan.pgm" in err and "--unknown occupied" in err
    assert "unknown='" not in err
    # read as map_server does, the unknown cells are occupied: a goal there is refused before any solve
    assert main(["solve", str(f), "--goal", "20,30", "--unknown", "occupied", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "goal (20, 30) lies on an occupied cell" in err and "warning" not in err
