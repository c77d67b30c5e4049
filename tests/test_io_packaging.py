"""The project maps ship inside the package (hpf_jax.maps) and are found through importlib.resources."""

from importlib import resources
from pathlib import Path

import pytest

from hpf_jax.io import project_map, project_map_names, project_pairs
from hpf_jax.io.project import maps_dir

ROOT = Path(__file__).resolve().parents[1]


def setuptools_table():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_package_list_names_every_package():
    # packages is an explicit list (maps/ is mapped in), so a new sub-package must be added to it
    listed = set(setuptools_table()["packages"])
    on_disk = {".".join(p.parent.relative_to(ROOT).parts)
               for p in (ROOT / "hpf_jax").rglob("__init__.py")}
    assert on_disk - listed == set(), "add these packages to [tool.setuptools] packages"
    assert "hpf_jax.maps" in listed


def test_maps_folder_is_the_package_data():
    table = setuptools_table()
    assert table["package-dir"]["hpf_jax.maps"] == "maps"
    patterns = table["package-data"]["hpf_jax.maps"]
    data = [p for p in (ROOT / "maps").iterdir() if p.is_file() and p.suffix not in (".py", ".pyc")]
    missed = [p.name for p in data if not any(p.match(pat) for pat in patterns)]
    assert missed == [], "maps/ files that a non-editable install would leave out"


def test_project_maps_through_resources():
    names = project_map_names()
    assert names == sorted(p.stem for p in (ROOT / "maps").glob("*.png"))
    assert "room1" in names
    root = resources.files("hpf_jax.maps")
    assert (root / "pairs.json").is_file()
    # the checkout's folder (editable install) or its installed copy (pip install .)
    assert (maps_dir() / "pairs.json").read_bytes() == (ROOT / "maps" / "pairs.json").read_bytes()
    m = project_map("small32")
    assert m.shape == (32, 32) and Path(m.source).parent.samefile(maps_dir())
    assert project_pairs("small32")[0]["start"] == (5, 4)


def test_unknown_project_map_lists_the_names():
    with pytest.raises(ValueError, match="available: pocket64"):
        project_map("nope")
