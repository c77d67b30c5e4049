"""``hpf-jax scen``: Moving AI scenario files planned from the command line, on a tiny map and
scenario list written here (starts and goals on the map's edge included), and on a real map
when the shared maps are present."""

import csv
import heapq
import math

import numpy as np
import pytest

import hpf_jax
from hpf_jax import cli
from hpf_jax.cli import main

# 10 x 12, obstacles inside, free cells all along the edge
MAP_ROWS = [
    "............",
    "............",
    "...@@@......",
    "...@@@...T..",
    ".........T..",
    "......@@@@..",
    "............",
    "..TT........",
    "..TT........",
    "............",
]
# (start, goal) as (row, col); corners and edges, two starts sharing a goal, a start = goal
PROBLEMS = [
    ((0, 0), (9, 11)),
    ((9, 0), (0, 11)),
    ((5, 0), (9, 11)),
    ((0, 5), (9, 5)),
    ((4, 4), (4, 4)),
    ((6, 11), (1, 2)),
]


# Every run on the tiny maps solves batches of 2 maps of 10 x 12: one compile serves most tests.
FAST = ["--batch", "2", "--quiet"]


def grid_of(rows):
    return np.array([[ch != "." for ch in r] for r in rows])


def octile(grid, start, goal):
    """Moving AI's optimal length: 8-connected, diagonal sqrt 2, no corner cutting."""
    h, w = grid.shape
    dist = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            return d
        if d > dist[(r, c)]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= rr < h and 0 <= cc < w) or grid[rr, cc]:
                    continue
                if dr and dc and (grid[r + dr, c] or grid[r, c + dc]):
                    continue
                nd = d + (math.sqrt(2) if dr and dc else 1.0)
                if nd < dist.get((rr, cc), math.inf):
                    dist[(rr, cc)] = nd
                    heapq.heappush(heap, (nd, (rr, cc)))
    return math.inf


def write_pair(folder, name="tiny", rows=MAP_ROWS, problems=PROBLEMS, declared=None):
    mp = folder / f"{name}.map"
    mp.write_text(f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows) + "\n")
    grid = grid_of(rows)
    h, w = declared or grid.shape
    lines = ["version 1"]
    for i, (s, g) in enumerate(problems):
        opt = octile(grid, s, g)
        opt = 0.0 if not math.isfinite(opt) else opt
        lines.append(f"{i // 2}\t{name}.map\t{w}\t{h}\t{s[1]}\t{s[0]}\t{g[1]}\t{g[0]}\t{opt:.8f}")
    sp = folder / f"{name}.map.scen"
    sp.write_text("\n".join(lines) + "\n")
    return str(sp), str(mp)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture
def pair(tmp_path):
    return write_pair(tmp_path)


@pytest.fixture
def no_solve(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("solved although the input was already known to be bad")

    monkeypatch.setattr(hpf_jax, "solve", boom)


def _error_line(err):
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.startswith("hpf-jax: error: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_scen_summary_and_csv(pair, tmp_path, capsys):
    scen, _ = pair
    out_csv = tmp_path / "out.csv"
    rc = main(["scen", scen, "--csv", str(out_csv)] + FAST)
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert err == ""
    assert "reached: 6 of 6 (100.0 %)" in out
    assert "median" in out and "p90" in out and "max" in out and "solve:" in out
    rows = read_csv(out_csv)
    assert list(rows[0]) == cli.CSV_COLUMNS
    assert [int(r["id"]) for r in rows] == list(range(len(PROBLEMS)))
    grid = grid_of(MAP_ROWS)
    for r, (s, g) in zip(rows, PROBLEMS):
        assert (int(r["start_row"]), int(r["start_col"]), int(r["goal_row"]), int(r["goal_col"])) == (*s, *g)
        assert r["reached"] == "1" and r["path_status"] == "REACHED" and r["solve_status"] == "CONVERGED"
        assert float(r["optimal"]) == pytest.approx(octile(grid, s, g), rel=1e-5)
        assert float(r["ratio"]) >= 1 - 1e-5  # never shorter than the optimum
        assert int(r["iterations"]) >= 1 and float(r["seconds"]) > 0
    assert float(rows[4]["length"]) == 0 and float(rows[4]["ratio"]) == 1  # start = goal
    # the two problems sharing a goal share its solve: same solve time share
    assert rows[0]["seconds"] == rows[2]["seconds"]


@pytest.mark.parametrize("limits", [
    {"TRACE_BYTES": 1},                                   # one path per trace call
    {"TRACE_STEPS_FACTOR": 0.0, "TRACE_STEPS_SLACK": 0},  # every path meets the short limit
])
def test_scen_trace_limits_do_not_change_results(pair, tmp_path, capsys, monkeypatch, limits):
    """A goal's starts traced in several calls, or traced again after meeting scen's short
    step limit: the same rows as with the defaults."""
    scen, _ = pair
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["scen", scen, "--csv", str(a)] + FAST) == 0
    for name, value in limits.items():
        monkeypatch.setattr(cli, name, value)
    assert main(["scen", scen, "--csv", str(b)] + FAST) == 0
    capsys.readouterr()
    drop = lambda rows: [{k: v for k, v in r.items() if k != "seconds"} for r in rows]  # noqa: E731
    assert drop(read_csv(a)) == drop(read_csv(b))
    assert all(r["reached"] == "1" for r in read_csv(b))


def test_scen_connectivity_default_8(tmp_path, capsys):
    """On open ground the 8-connected descent meets the octile optimum; 4-connected cannot."""
    rows = ["." * 12] * 10
    scen, _ = write_pair(tmp_path, "open", rows, [((0, 0), (9, 9)), ((9, 0), (0, 9))])
    for extra, ok in (([], lambda x: x == pytest.approx(1.0, abs=1e-5)), (["--connectivity", "4"], lambda x: x > 1.3)):
        out_csv = tmp_path / f"c{len(extra)}.csv"
        assert main(["scen", scen, "--csv", str(out_csv)] + FAST + extra) == 0
        capsys.readouterr()
        assert all(ok(float(r["ratio"])) for r in read_csv(out_csv))


def test_pick_problems():
    assert cli.pick_problems(10, None, False) == list(range(10))
    assert cli.pick_problems(10, 3, False) == [0, 1, 2]
    assert cli.pick_problems(10, 3, True) == [0, 4, 9]  # spread: first and last included
    assert cli.pick_problems(5, 5, True) == list(range(5))
    assert cli.pick_problems(5, 50, False) == list(range(5))
    assert cli.pick_problems(7, 1, True) == [0]
    for n in range(1, 30):
        for k in range(1, n + 1):
            assert len(cli.pick_problems(n, k, True)) == k


def test_scen_problems_first_and_spread(pair, tmp_path, capsys):
    scen, _ = pair
    for extra, ids in ((["--problems", "2"], [0, 1]), (["--problems", "3", "--spread"], [0, 2, 5])):
        out_csv = tmp_path / "p.csv"
        assert main(["scen", scen, "--csv", str(out_csv)] + FAST + extra) == 0
        assert f"reached: {len(ids)} of {len(ids)}" in capsys.readouterr().out
        assert [int(r["id"]) for r in read_csv(out_csv)] == ids


def test_scen_batches_keep_one_shape(pair, capsys, monkeypatch):
    """5 goals in batches of 2: three solves, all of shape (2, H, W) (the last one padded)."""
    shapes = []
    real = hpf_jax.solve

    def spy(occ, goals, *a, **k):
        shapes.append((np.shape(occ), np.shape(goals)))
        return real(occ, goals, *a, **k)

    monkeypatch.setattr(hpf_jax, "solve", spy)
    scen, _ = pair
    assert main(["scen", scen, "--batch", "2", "--quiet"]) == 0
    assert "reached: 6 of 6" in capsys.readouterr().out
    assert shapes == [((2, 10, 12), (2, 2))] * 3


def test_scen_iterative_method_and_devices(pair, tmp_path, capsys):
    scen, _ = pair
    out_csv = tmp_path / "sor.csv"
    rc = main(["scen", scen, "--method", "sor", "--devices", "1", "--csv", str(out_csv)] + FAST)
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "reached: 6 of 6" in out and "sor (extended)" in out
    assert all(r["solve_status"] in ("CONVERGED", "ROUNDING_FLOOR") for r in read_csv(out_csv))


def test_scen_quiet_before_the_command(pair, capsys):
    scen, _ = pair
    assert main(["scen", scen, "--batch", "2", "--problems", "2"]) == 0
    assert "problems on tiny.map" in capsys.readouterr().err
    assert main(["--quiet", "scen", scen, "--batch", "2", "--problems", "2"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and "reached: 2 of 2" in out


def test_scen_file_given_to_solve_names_the_scen_command(pair, capsys, no_solve):
    scen, _ = pair
    assert main(["solve", scen, "--goal", "0,0", "--quiet"]) == 2
    line = _error_line(capsys.readouterr().err)
    assert "scenario list" in line and f"hpf-jax scen {scen}" in line


def test_scen_with_map_option(tmp_path, capsys):
    scen, mp = write_pair(tmp_path)
    other = tmp_path / "problems.scen"
    other.write_text(open(scen).read().replace("tiny.map", "elsewhere.map"))
    assert main(["scen", str(other), "--quiet", "--problems", "2"]) == 2  # no map found beside it
    line = _error_line(capsys.readouterr().err)
    assert f"neither {tmp_path / 'problems'} nor {tmp_path / 'elsewhere.map'} found; give --map MAP" in line
    assert main(["scen", str(other), "--map", mp, "--problems", "2"] + FAST) == 0
    assert "reached: 2 of 2" in capsys.readouterr().out


def test_scen_map_named_in_rows(tmp_path, capsys):
    """Without FILE.map beside FILE.map.scen, the map the rows name (in the same folder)."""
    scen, _ = write_pair(tmp_path)
    renamed = tmp_path / "renamed.scen"
    renamed.write_text(open(scen).read())
    assert main(["scen", str(renamed), "--problems", "2"] + FAST) == 0
    assert "reached: 2 of 2" in capsys.readouterr().out


def test_scen_unreachable_problem_exit_1(tmp_path, capsys):
    rows = list(MAP_ROWS)
    rows[0] = ".@" + rows[0][2:]
    rows[1] = "@@" + rows[1][2:]  # (0, 0) walled in
    problems = [((0, 0), (9, 11)), ((9, 0), (0, 11))]
    scen, _ = write_pair(tmp_path, "walled", rows, problems)
    out_csv = tmp_path / "w.csv"
    rc = main(["scen", scen, "--csv", str(out_csv)] + FAST)
    out, err = capsys.readouterr()
    assert rc == 1
    assert "reached: 1 of 2 (50.0 %)" in out
    assert "1 of 2 paths did not reach" in _error_line(err)
    first = read_csv(out_csv)[0]
    assert first["reached"] == "0" and first["path_status"] == "UNREACHABLE" and first["ratio"] == ""


@pytest.mark.parametrize("case, words", [
    ("missing", ["not found"]),
    ("garbage", ["expected 9 fields"]),
    ("size", ["13x10", "is 12x10"]),
    ("csv", ["--csv", "does not exist"]),
    ("batch", ["--batch"]),
    ("direct_devices", ["--devices", "direct"]),
])
def test_scen_bad_input_exit_2(tmp_path, capsys, no_solve, case, words):
    scen, mp = write_pair(tmp_path)
    argv = ["scen", scen, "--quiet"]
    if case == "missing":
        argv[1] = str(tmp_path / "nope.map.scen")
    elif case == "garbage":
        with open(scen, "a") as fh:
            fh.write("this is not a row\n")
    elif case == "size":
        scen, mp = write_pair(tmp_path, declared=(10, 13))
        argv[1] = scen
    elif case == "csv":
        argv += ["--csv", str(tmp_path / "no" / "out.csv")]
    elif case == "batch":
        argv += ["--batch", "0"]
    elif case == "direct_devices":
        argv += ["--method", "direct", "--devices", "1"]
    assert main(argv) == 2
    line = _error_line(capsys.readouterr().err)
    for w in words:
        assert w in line


def test_scen_progress_is_one_line(pair, capsys, monkeypatch):
    monkeypatch.setattr(cli, "_stderr_is_terminal", lambda: True)
    monkeypatch.setattr(cli, "PROGRESS_DELAY_S", 0.0)
    scen, _ = pair
    assert main(["scen", scen, "--batch", "2"]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1  # the header line; the progress line is rewritten with \r
    assert "\r" in err and "batch 1/3" in err and "left" in err  # later batches show an estimate


def test_scen_real_map(shared_maps, capsys):
    scen = shared_maps / "movingai" / "32room_000.map.scen"
    if not scen.is_file():
        pytest.skip(f"{scen} is not present")
    rc = main(["scen", str(scen), "--problems", "5", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "reached: 5 of 5 (100.0 %)" in out


def test_scen_without_rows_names_the_map_not_found(tmp_path, capsys, no_solve):
    empty = tmp_path / "empty.scen"
    empty.write_text("version 1\n")
    assert main(["scen", str(empty), "--quiet"]) == 2
    line = _error_line(capsys.readouterr().err)
    assert line.endswith(f"no map for {empty}: {tmp_path / 'empty'} not found; give --map MAP"), line


def test_scen_given_a_map_says_so(pair, capsys, no_solve):
    _, mp = pair
    assert main(["scen", mp, "--quiet"]) == 2
    line = _error_line(capsys.readouterr().err)
    assert f"{mp} is a map (a .map file), not a scenario list" in line
    assert "scen takes a Moving AI .scen file" in line and "--map MAP" in line
