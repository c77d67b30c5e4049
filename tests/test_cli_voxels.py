"""``hpf-jax voxels``: one small run from a .npy file (summary, pictures, exit code), and the
input errors answered before any solve."""

import inspect
import json
import re

import numpy as np
import pytest

from hpf_jax import cli, voxels
from hpf_jax.cli import main

pytest.importorskip("matplotlib")


def test_voxels_command_writes_pictures_and_summary(tmp_path, capsys):
    grid = voxels.worlds.forest(6, 12, 12, seed=2)
    f = voxels.save_npy(tmp_path / "forest.npy", grid)
    out_dir = tmp_path / "out"
    rc = main(["voxels", str(f), "--goal", "1,1,1", "--start", "4,10,10", "--connectivity", "6",
               "--out", str(out_dir), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    rec = json.loads(out)
    assert rec == json.loads((out_dir / "summary.json").read_text())
    assert rec["shape"] == [6, 12, 12] and rec["grid"] == "forest.npy" and rec["method"] == "direct"
    assert rec["solved"] is True and rec["omega"] is None and rec["tol"] is None  # direct: no sweeps
    assert rec["status"] == "CONVERGED" and rec["stuck_cells"] == 0
    assert rec["path_status"] == "REACHED" and rec["streamline_status"] == "REACHED"
    cells = np.array(rec["path_cells"])
    assert cells[0].tolist() == [4, 10, 10] and cells[-1].tolist() == [1, 1, 1]
    assert np.all(np.abs(np.diff(cells, axis=0)).sum(axis=1) == 1)  # 6 neighbours: face steps
    assert not grid[tuple(cells.T)].any()
    assert rec["path_length"] == len(cells) - 1 and rec["streamline_length"] <= rec["path_length"]
    for name in ("slices.png", "view3d.png"):
        assert (out_dir / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_voxels_command_takes_omega(tmp_path, capsys):
    rc = main(["voxels", "--world", "forest", "--size", "8", "--method", "sor", "--formulation", "paper",
               "--omega", "auto", "--out", str(tmp_path), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    rec = json.loads(out)
    assert rec["method"] == "sor" and 1.0 <= rec["omega"] < 2.0 and rec["omega"] != 1.7
    assert rec["status"] in ("CONVERGED", "ROUNDING_FLOOR") and rec["path_status"] == "REACHED"


@pytest.mark.parametrize("argv, words", [
    (["voxels", "--out", "{d}"], "give a voxel file GRID"),
    (["voxels", "{d}/nothere.npy", "--out", "{d}"], "nothere.npy not found"),
    (["voxels", "--world", "forest", "--size", "8", "--goal", "0,0,0", "--out", "{d}"],
     r"goal \(0, 0, 0\) lies on an occupied voxel"),
    (["voxels", "--world", "forest", "--size", "8", "--start", "9,1,1", "--out", "{d}"],
     r"start \(9, 1, 1\) lies outside the 8x8x8 voxel grid"),
    (["voxels", "--world", "maze", "--goal", "1,1", "--out", "{d}"], "expected three integers"),
    (["voxels", "{d}/flat.npy", "--out", "{d}"], r"flat.npy: expected a 3-D \(D, H, W\) voxel array"),
    (["voxels", "--world", "forest", "--size", "8", "--method", "sor", "--omega", "auto", "--out", "{d}"],
     "omega='auto' in 3D is for method 'sor' in the 'paper' formulation"),
    (["voxels", "--world", "forest", "--size", "8", "--method", "sor", "--omega", "2.5", "--out", "{d}"],
     r"omega must lie in \[0.01, 2\)"),
])
def test_voxels_command_input_errors(tmp_path, capsys, argv, words):
    np.save(tmp_path / "flat.npy", np.zeros((4, 4), bool))
    rc = main([a.replace("{d}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("hpf-jax: error: ") and "Traceback" not in err
    assert re.search(words, err), err


def test_voxels_settings_refused_before_the_folder_is_made(tmp_path, capsys):
    """A bad omega (the direct method takes none) is refused before --out's folder exists."""
    new = tmp_path / "new" / "dir"
    rc = main(["voxels", "--world", "forest", "--size", "8", "--omega", "1.5", "--out", str(new)])
    err = capsys.readouterr().err
    assert rc == 2 and "takes no omega" in err, err
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("where, words", [("afile", "is a file, expected a folder"),
                                          ("afile/sub", "cannot create it")])
def test_voxels_out_checked_before_the_solve(tmp_path, capsys, monkeypatch, where, words):
    (tmp_path / "afile").write_text("x")

    def boom(*a, **k):
        raise AssertionError("solved although --out cannot be written")

    monkeypatch.setattr(voxels, "solve", boom)
    rc = main(["voxels", "--world", "forest", "--size", "8", "--out", str(tmp_path / where)])
    err = capsys.readouterr().err
    assert rc == 2 and words in err and "Traceback" not in err, err


def test_voxels_unreachable_start_exits_1_before_the_solve(tmp_path, capsys, monkeypatch):
    """An unreachable start is a failed plan (exit 1), as in ``plan``; not a usage error."""
    grid = np.zeros((5, 5, 5), bool)
    grid[:, 2, :] = True
    f = voxels.save_npy(tmp_path / "split.npy", grid)
    monkeypatch.setattr(voxels, "solve", lambda *a, **k: pytest.fail("solved an unreachable start"))
    rc = main(["voxels", str(f), "--goal", "0,0,0", "--start", "0,4,0", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert err.startswith("hpf-jax: error: path UNREACHABLE") and "no path exists" in err
    assert not (tmp_path / "o").exists()
    # with --json, the record of the failed plan on stdout, as ``plan`` prints one
    rc = main(["voxels", str(f), "--goal", "0,0,0", "--start", "0,4,0", "--out", str(tmp_path / "o"), "--json"])
    out, err = capsys.readouterr()
    rec = json.loads(out)
    assert rc == 1 and rec["path_status"] == "UNREACHABLE" and rec["solved"] is False, (out, err)
    assert rec["start"] == [0, 4, 0] and rec["path_cells"] == [[0, 4, 0]]


def test_voxels_negative_voxel_as_written(tmp_path, capsys):
    rc = main(["voxels", "--world", "forest", "--size", "8", "--goal", "-1,0,0", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and r"goal (-1, 0, 0) lies outside the 8x8x8 voxel grid" in err, err


def test_voxels_takes_the_shared_stopping_options_and_quiet():
    """--tol, --max-iters, --patience and --quiet: the 2D commands' definitions (same help,
    same parsing), with voxels.solve's defaults."""
    parser = cli.build_parser()
    plan = ["plan", "m", "--goal", "1,1", "--start", "2,2"]
    vox = ["voxels", "--world", "maze", "--out", "d"]
    keys = ("tol", "max_iters", "patience", "quiet")
    got = [{k: getattr(parser.parse_args(argv), k) for k in keys} for argv in (plan, vox)]
    assert got[0] == got[1]
    defaults = inspect.signature(voxels.solve).parameters
    assert {k: got[1][k] for k in keys[:3]} == {k: defaults[k].default for k in keys[:3]}
    extra = ["--tol", "1e-9", "--max-iters", "7", "--patience", "5", "--quiet"]
    args = parser.parse_args(vox + extra)
    assert (args.tol, args.max_iters, args.patience, args.quiet) == (1e-9, 7, 5, True)
    subs = parser._subparsers._group_actions[0].choices
    helps = [{a.dest: a.help for a in subs[c]._actions if a.dest in keys} for c in ("plan", "voxels")]
    assert helps[0] == helps[1] and len(helps[0]) == 4


def test_voxels_stopping_options_reach_the_solve(tmp_path, capsys, monkeypatch):
    seen = {}

    def spy(grid, goal, **kw):
        seen.update(kw)
        raise ValueError("spied")

    monkeypatch.setattr(voxels, "solve", spy)
    rc = main(["voxels", "--world", "forest", "--size", "8", "--tol", "1e-9", "--max-iters", "7",
               "--patience", "5", "--quiet", "--out", str(tmp_path / "o")])
    assert rc == 2 and "spied" in capsys.readouterr().err
    assert (seen["tol"], seen["max_iters"], seen["patience"]) == (1e-9, 7, 5)


def test_voxels_bad_tol_refused_before_anything(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(voxels, "solve", lambda *a, **k: pytest.fail("solved with a bad --tol"))
    rc = main(["voxels", "--world", "forest", "--size", "8", "--tol", "-1", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "tol must be a positive finite number" in err, err
    assert not (tmp_path / "o").exists()


def test_voxels_sweep_limit_advice(tmp_path, capsys):
    """A sweep solve stopped by --max-iters exits 1 and advises a way on in 3D terms."""
    rc = main(["voxels", "--world", "forest", "--size", "8", "--method", "sor", "--formulation", "paper",
               "--max-iters", "3", "--out", str(tmp_path), "--json", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 1, err
    rec = json.loads(out)
    assert rec["status"] == "MAX_ITERS" and rec["iterations"] <= 8 and rec["tol"] == 1e-16
    assert "--max-iters 3" in err and "--method direct" in err and "blsor" not in err, err


def test_voxels_start_is_goal_answered_at_once(tmp_path, capsys, monkeypatch):
    """As in ``plan``: no solve, exit 0, "nothing to solve"; summary.json is written."""
    monkeypatch.setattr(voxels, "solve", lambda *a, **k: pytest.fail("solved although start = goal"))
    f = voxels.save_npy(tmp_path / "open.npy", np.zeros((3, 4, 5), bool))
    out_dir = tmp_path / "o"
    assert main(["voxels", str(f), "--start", "0,0,0", "--goal", "0,0,0", "--out", str(out_dir)]) == 0
    out = capsys.readouterr().out
    assert "start (0, 0, 0) is the goal: nothing to solve" in out and "REACHED" in out
    rc = main(["voxels", str(f), "--start", "1,2,3", "--goal", "1,2,3", "--out", str(out_dir), "--json"])
    rec = json.loads(capsys.readouterr().out)
    assert rc == 0 and rec == json.loads((out_dir / "summary.json").read_text())
    assert rec["solved"] is False and rec["path_status"] == "REACHED" and rec["path_cells"] == [[1, 2, 3]]
    assert rec["path_length"] == 0 and rec["streamline_status"] == "REACHED" and rec["pictures"] == {}
    # the settings are checked all the same, as in 2D
    for bad, words in ((["--method", "direct", "--omega", "1.5"], "method 'direct' takes no omega"),
                       (["--method", "gs", "--omega", "1.5"], "method 'gs' is SOR with omega = 1"),
                       (["--method", "sor", "--omega", "auto"], "omega='auto' in 3D is for method 'sor' in the 'paper'")):
        assert main(["voxels", str(f), "--start", "0,0,0", "--goal", "0,0,0", "--out", str(out_dir), *bad]) == 2
        assert words in capsys.readouterr().err


@pytest.mark.parametrize("world", sorted(cli.WORLD_MIN_SIZE))
def test_world_sizes_checked_once_and_truly(tmp_path, capsys, monkeypatch, world):
    """A size below a world's least is refused by one message naming that least; the least
    itself is generated (for a building, one voxel less on any axis is not)."""
    least = cli.WORLD_MIN_SIZE[world]
    monkeypatch.setattr(voxels, "solve", lambda *a, **k: pytest.fail("solved a refused size"))
    small = ",".join(str(v - (i == 0)) for i, v in enumerate(least))
    assert main(["voxels", "--world", world, "--size", small, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("error") == 1 and f"is at least {'x'.join(map(str, least))}" in err, err
    getattr(voxels.worlds, world)(*least)
    if world == "building":
        for axis in range(3):
            with pytest.raises(ValueError):
                voxels.worlds.building(*(v - (i == axis) for i, v in enumerate(least)))
