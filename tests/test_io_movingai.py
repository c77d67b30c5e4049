from pathlib import Path

import numpy as np
import pytest

from hpf_jax.io import OccupancyMap, Scenario, load_map, load_scenarios, read_movingai_map

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "maps"

SMALL = """type octile
height 4
width 5
map
@@@@@
@.GS@
@T.O@
@@W@@
"""


def test_read_small_map(tmp_path):
    p = tmp_path / "s.map"
    p.write_text(SMALL)
    m = load_map(p)
    assert isinstance(m, OccupancyMap)
    assert m.shape == (4, 5)
    assert m.grid.tolist() == [[True] * 5, [True, False, False, False, True],
                               [True, True, False, True, True], [True] * 5]
    assert np.array_equal(read_movingai_map(p).grid, m.grid)


def test_crlf_and_trailing_blank_lines(tmp_path):
    p = tmp_path / "s.map"
    p.write_bytes(SMALL.replace("\n", "\r\n").encode() + b"\r\n\r\n")
    assert load_map(p).shape == (4, 5)


def test_map_by_magic(tmp_path):
    p = tmp_path / "s.txt"
    p.write_text(SMALL)
    assert load_map(p).free_cells == 4


SCEN = "version 1\n0\ts.map\t5\t4\t1\t1\t3\t1\t2\n1 s.map 5 4 2 2 1 1 1.41421\n"


@pytest.mark.parametrize("version", ["version 1", "version 1.0"])
def test_scenarios(tmp_path, version):
    (tmp_path / "s.map").write_text(SMALL)
    p = tmp_path / "s.map.scen"
    p.write_text(SCEN.replace("version 1", version))
    sc = load_scenarios(p, map=tmp_path / "s.map")
    assert sc == [Scenario(0, "s.map", 5, 4, (1, 1), (1, 3), 2.0),
                  Scenario(1, "s.map", 5, 4, (2, 2), (1, 1), 1.41421)]
    sc2 = load_scenarios(p, map=load_map(tmp_path / "s.map"))
    assert sc2 == sc
    assert load_scenarios(p) == sc


def test_scenarios_on_a_map_of_another_format(tmp_path):
    """The map a scenario file is checked against may be any format ``load_map`` reads."""
    (tmp_path / "s.map").write_text(SMALL)
    np.save(tmp_path / "s.npy", load_map(tmp_path / "s.map").grid)
    p = tmp_path / "s.map.scen"
    p.write_text(SCEN)
    assert load_scenarios(p, map=tmp_path / "s.npy") == load_scenarios(p)
    with pytest.raises(FileNotFoundError, match="scenario file not found"):
        load_scenarios(tmp_path / "none.scen")


# -- real maps ------------------------------------------------------------------------

REAL = {  # name: (rows, cols, free cells, scenario rows)
    "8room_000": (512, 512, 206642, 1940),
    "32room_000": (512, 512, 240671, 1900),
    "maze512-16-0": (512, 512, 246016, 8980),
    "den312d": (81, 65, 2445, 320),
    "lak303d": (194, 194, 14784, 1060),
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_movingai(name):
    if not SHARED.is_dir():
        pytest.skip(f"real maps folder {SHARED} is absent (a fresh clone has no ../shared/maps)")
    mp = SHARED / "movingai" / f"{name}.map"
    sp = SHARED / "movingai" / f"{name}.map.scen"
    if not mp.exists() or not sp.exists():
        pytest.skip(f"{mp} or its .scen is absent")
    rows, cols, free, nscen = REAL[name]
    m = load_map(mp)
    assert m.shape == (rows, cols)
    assert m.free_cells == free
    sc = load_scenarios(sp, map=m)  # checks every start/goal is inside and free
    assert len(sc) == nscen
    starts = np.array([s.start for s in sc])
    goals = np.array([s.goal for s in sc])
    free_grid = ~m.grid
    assert free_grid[starts[:, 0], starts[:, 1]].all()
    assert free_grid[goals[:, 0], goals[:, 1]].all()
    assert all(s.width == cols and s.height == rows for s in sc)
