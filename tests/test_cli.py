"""The hpf-jax command line, end to end through main([...])."""

import json

import numpy as np
import pytest

from hpf_jax.cli import main
from hpf_jax.io import save_png

SHAPE = (24, 40)


@pytest.fixture
def map_file(tmp_path):
    g = np.zeros(SHAPE, bool)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = True
    g[8:16, 12:20] = True
    return str(save_png(g, tmp_path / "room.png"))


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
    assert "sweep" in err  # progress on stderr
    assert np.load(npy).shape == SHAPE


def test_plan_json_and_picture(map_file, tmp_path, capsys):
    png = tmp_path / "plan.png"
    rc = main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--method", "sor",
               "--formulation", "log", "--json", "--quiet", "--out", str(png), "--connectivity", "8"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert err == ""  # --quiet: no progress
    rec = json.loads(out)
    assert rec["path_status"] == "REACHED"
    assert rec["path_cells"][0] == [2, 2] and rec["path_cells"][-1] == [20, 35]
    assert rec["path_length"] > 0 and "status" in rec
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_text_output(map_file, capsys):
    rc = main(["plan", map_file, "--start", "2,2", "--goal", "20,35", "--method", "sor",
               "--formulation", "log", "--quiet"])
    out, _ = capsys.readouterr()
    assert rc == 0 and "path: REACHED" in out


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


def _one_error_line(err):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("hpf-jax: error: ") and "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("argv, words", [
    (["solve", "no/such/map.png", "--goal", "3,3"], ["no/such/map.png"]),
    (["solve", "room-that-does-not-exist", "--goal", "3,3"], ["not found"]),
    (["plan", "MAP", "--start", "10,15", "--goal", "20,35"], ["start (10, 15)", "occupied"]),
    (["plan", "MAP", "--start", "2,2", "--goal", "50,35"], ["goal (50, 35)", "outside"]),
    (["solve", "MAP", "--goal", "2;2"], ["--goal"]),
    (["solve", "MAP", "--goal", "2,2", "--omega", "fast"], ["omega"]),
    (["solve", "MAP", "--goal", "2,2", "--method", "magic"], ["--method"]),
    (["solve", "MAP"], ["--goal"]),
])
def test_bad_input_is_one_line_and_exit_2(map_file, capsys, argv, words):
    argv = [map_file if a == "MAP" else a for a in argv]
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
    assert "MAX_ITERS" in _one_error_line(err)


def test_help_exits_0(capsys):
    assert main(["--help"]) == 0
    assert "plan" in capsys.readouterr().out
