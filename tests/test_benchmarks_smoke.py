"""Smoke tests of the benchmarks (``benchmarks/``): each main runs with ``--quick`` on tiny
inputs, narrowed further to one or two compiled configurations so the whole file stays cheap,
and must write its JSON with the expected keys."""

import json
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

MACHINE_KEYS = {"cpu", "cores", "jax", "devices", "date"}


def _check(out, name, payload, keys):
    path = out / f"{name}.json"
    assert path.is_file()
    data = json.loads(path.read_text())
    assert data["benchmark"] == name
    assert MACHINE_KEYS <= set(data["machine"])
    assert {"settings", "rows"} <= set(data)
    assert data["rows"], "no rows written"
    for row in data["rows"]:
        assert keys <= set(row), keys - set(row)
    assert (out / f"{name}.csv").is_file()
    assert payload["benchmark"] == name
    return data


def test_table1(tmp_path, capsys):
    from benchmarks import table1

    payload = table1.main(["--quick", "--methods", "gs,sor", "--omega", "1.85", "--max-iters", "3000",
                           "--out", str(tmp_path)])
    data = _check(tmp_path, "table1", payload,
                  {"map", "goal", "method", "formulation", "iterations", "best_iteration", "sweeps_1e14",
                   "seconds", "compile_s", "stuck_cells", "paper_sweeps"})
    assert {r["method"] for r in data["rows"]} == {"gs", "sor"}
    assert data["ratios"][0]["ratio"] == "sor/gs"
    out = capsys.readouterr().out
    assert "machine:" in out and "sor/gs" in out


def test_peers(tmp_path):
    pytest.importorskip("scipy")
    from benchmarks import peers

    payload = peers.main(["--quick", "--formulations", "paper", "--omega", "1.85", "--no-cg",
                          "--out", str(tmp_path)])
    data = _check(tmp_path, "peers", payload,
                  {"solver", "formulation", "solve_s", "total_s", "max_abs_err", "stuck_cells"})
    solvers = {r["solver"] for r in data["rows"]}
    assert "scipy spsolve" in solvers and any(s.startswith("hpf") for s in solvers)
    assert data["ratios"] and "ratio_total" in data["ratios"][0]


def test_block_time(tmp_path):
    """The Table I timing and the table of a sweep's pieces (its prototype compact point pass
    checked against the dense one)."""
    from benchmarks import block_time

    payload = block_time.main(["--quick", "--formulations", "paper", "--maps", "authors_room1",
                               "--methods", "sor,4-blsor", "--no-plots", "--out", str(tmp_path)])
    data = _check(tmp_path, "block_time", payload, {"map", "method", "iterations", "seconds", "compile_s"})
    assert {r["method"] for r in data["rows"]} == {"sor", "4-blsor"}
    pieces = {r["piece"]: r for r in data["passes"]}
    assert "4-blsor group passes alone" in pieces and "4-blsor-full sweep" in pieces
    assert all(r["ms_per_sweep"] >= 0.0 for r in data["passes"])
    compact = pieces["4-blsor + compact point pass (prototype)"]["note"]
    assert compact.endswith("0.0e+00"), compact


def test_sweep_cost(tmp_path):
    from benchmarks import sweep_cost

    payload = sweep_cost.main(["--quick", "--sizes", "16", "--methods", "sor", "--target-s", "0.01",
                               "--out", str(tmp_path)])
    data = _check(tmp_path, "sweep_cost", payload, {"size", "method", "formulation", "ns_per_cell", "ratio_to_floor"})
    assert {r["method"] for r in data["rows"]} == {"floor", "sor"}


def test_batches(tmp_path):
    from benchmarks import batches

    payload = batches.main(["--quick", "--sizes", "1,2", "--kinds", "goals", "--converge-max", "1",
                            "--out", str(tmp_path)])
    data = _check(tmp_path, "batches", payload, {"kind", "batch", "maps_per_s", "ms_per_map"})
    assert [r["batch"] for r in data["rows"]] == [1, 2]
    assert data["convergence"][0]["batch"] == 1


def test_paths_movingai(tmp_path, shared_maps):
    from benchmarks import paths_movingai

    payload = paths_movingai.main(["--quick", "--problems", "4", "--omega", "1.85", "--connectivity", "8,stream",
                                   "--dir", str(shared_maps / "movingai"), "--out", str(tmp_path)])
    data = _check(tmp_path, "paths_movingai", payload,
                  {"map", "formulation", "connectivity", "reached_pct", "ratio_median"})
    assert data["rows"][0]["problems"] == 4
    assert [r["connectivity"] for r in data["rows"]] == [8, "stream"]


def test_omega_cost(tmp_path):
    from benchmarks import omega_cost

    payload = omega_cost.main(["--quick", "--formulations", "paper", "--methods", "sor", "--out", str(tmp_path)])
    data = _check(tmp_path, "omega_cost", payload,
                  {"map", "method", "omega_auto", "products", "estimate_s", "sweeps_185", "sweeps_auto",
                   "estimate_per_saved"})
    row = data["rows"][0]
    assert row["products"] > 0 and 1.0 < row["omega_auto"] < 2.0
    assert row["status_185"] in ("CONVERGED", "ROUNDING_FLOOR") and row["status_auto"] in ("CONVERGED", "ROUNDING_FLOOR")


def test_direct(tmp_path):
    from benchmarks import direct

    payload = direct.main(["--quick", "--out", str(tmp_path)])
    data = _check(tmp_path, "direct", payload,
                  {"map", "factorizations", "status", "stuck", "direct_s", "spsolve_s", "direct_over_spsolve",
                   "sor_s", "sor_over_direct", "agree"})
    assert all(r["status"] == "CONVERGED" and r["stuck"] == 0 for r in data["rows"])
    assert all(r["agree"] < 1e-10 for r in data["rows"])
    assert data["many_goals"][0]["goals"] >= 1


def test_voxels(tmp_path):
    from benchmarks import voxels

    payload = voxels.main(["--quick", "--out", str(tmp_path)])
    data = _check(tmp_path, "voxels", payload,
                  {"world", "method", "formulation", "status", "iterations", "stuck", "seconds", "path"})
    direct = [r for r in data["rows"] if r["method"] == "direct"]
    assert len(direct) == 3 and all(r["stuck"] == 0 and r["path"] == "REACHED" for r in direct)


def test_voxels_batch(tmp_path):
    from benchmarks import voxels

    payload = voxels.main(["--quick", "--batch", "3", "--repeats", "1", "--out", str(tmp_path)])
    data = _check(tmp_path, "voxels", payload, {"size", "batch", "width", "batch_over_one_by_one",
                                                "one_loop_over_one_by_one", "equal"})
    (row,) = data["rows"]
    assert row["batch"] == 3 and row["equal"] is True and row["sweeps_min"] <= row["sweeps_max"]


def test_stop_rule(tmp_path):
    from benchmarks import stop_rule

    payload = stop_rule.main(["--quick", "--methods", "sor", "--formulations", "paper", "--out", str(tmp_path)])
    data = _check(tmp_path, "stop_rule", payload, {"map", "floor_sweep", "stop", "after_floor_pct", "old_stop"})
    (row,) = data["rows"]
    assert row["status"] == "ROUNDING_FLOOR" and row["floor_sweep"] <= row["stop"]


def test_held_sweeps(tmp_path):
    from benchmarks import held_sweeps

    payload = held_sweeps.main(["--quick", "--sweeps", "64", "--repeats", "1", "--out", str(tmp_path)])
    data = _check(tmp_path, "held_sweeps", payload, {"map", "method", "variant", "ms_per_sweep", "ratio_to_flipped"})
    assert {r["variant"] for r in data["rows"]} == {"flipped", "extended", "held", "held, per cell"}
    assert all(r["ms_per_sweep"] > 0 for r in data["rows"])
