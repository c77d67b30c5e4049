"""The voxel grid files (``.npy`` and binvox): missing files, argument order, what
``load_binvox`` returns."""

from pathlib import Path

import numpy as np
import pytest

from hpf_jax import voxels


@pytest.mark.parametrize("load, name", [(voxels.load_npy, "nothere.npy"),
                                        (voxels.load_binvox, "nothere.binvox")])
def test_missing_voxel_file_is_called_a_voxel_grid_file(tmp_path, load, name):
    p = tmp_path / name
    with pytest.raises(FileNotFoundError) as ei:
        load(p)
    assert str(ei.value) == f"voxel grid file not found: {p}"
    assert ei.value.filename == str(p)


@pytest.mark.parametrize("save", ["save_npy", "save_binvox"])
@pytest.mark.parametrize("as_path", [str, Path])
def test_save_with_the_grid_first_says_the_order(tmp_path, save, as_path):
    grid = voxels.worlds.forest(4, 6, 6, seed=0)
    target = as_path(tmp_path / "g.out")
    with pytest.raises(TypeError) as ei:
        getattr(voxels, save)(grid, target)
    msg = str(ei.value)
    assert f"hpf_jax.voxels.{save}(path, grid)" in msg and "wrong way round" in msg, msg
    assert repr(target) in msg or repr(str(target)) in msg, msg
    assert not (tmp_path / "g.out").exists()
    with pytest.raises(TypeError, match="grid must be the grid, not a path"):
        getattr(voxels, save)(target, target)
    getattr(voxels, save)(target, grid)  # the right order still writes the file
    assert (tmp_path / "g.out").is_file()


def test_load_binvox_docstring_starts_with_what_it_returns(tmp_path):
    first = voxels.load_binvox.__doc__.strip().splitlines()[0]
    assert "returns a tuple (grid, meta)" in first.replace("``", ""), first
    grid = voxels.worlds.forest(4, 6, 6, seed=0)
    voxels.save_binvox(tmp_path / "g.binvox", grid)
    got = voxels.load_binvox(tmp_path / "g.binvox")
    assert isinstance(got, tuple) and len(got) == 2
    assert np.array_equal(got[0], grid) and set(got[1]) == {"dims", "translate", "scale"}
