"""``hpf-jax voxels``: one small run from a .npy file (summary, pictures, exit code), and the
input errors answered before any solve."""

import json
import re

import numpy as np
import pytest

from hpf_jax import voxels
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
