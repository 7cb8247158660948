"""The Python source the benchmarks run in child processes: ``python -c`` strings that import
the package absolutely. Nothing imports them with the package, so only running them shows
that they still work (bench.suite._CHILD through build_in_child, bench.plan._ARENA through
arena_database)."""

from __future__ import annotations

import sqlite3

from cspace_planner.bench.plan import arena_database
from cspace_planner.bench.suite import build_in_child, load
from cspace_planner.engine.build import build_cspace


def test_build_in_child_builds_the_map_and_measures_its_process(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    got = build_in_child("planar_2r.urdf", {}, "planar_maze.yaml", (16, 16))
    chain, scene = load("planar_2r.urdf", {}, "planar_maze.yaml")
    assert got["free"] == build_cspace(chain, scene, resolution=(16, 16)).free_fraction
    assert got["time_s"] > 0 and got["peak_kib"] >= got["base_kib"] > 0
    loaded_only = build_in_child("planar_2r.urdf", {}, "planar_maze.yaml", (16, 16), build=False)
    assert loaded_only["free"] is None and loaded_only["base_kib"] > 0
    assert list(tmp_path.iterdir()) == []  # the child writes nothing where it runs


def test_arena_child_writes_the_benchmark_log_and_the_planner_arena_database(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))  # the child builds the paper arm's auto map
    db = tmp_path / "out.db"
    res = arena_database(db, quick=True)
    assert res == {"log": str(tmp_path / "out.log"), "summary": "2 planners x 3 runs"}
    assert (tmp_path / "out.log").read_text().startswith("OMPL version")
    with sqlite3.connect(db) as con:
        runs = dict(
            con.execute(
                "SELECT name, COUNT(*) FROM runs JOIN plannerConfigs ON plannerid = plannerConfigs.id GROUP BY name"
            )
        )
        solved = con.execute(
            "SELECT SUM(solved) FROM runs JOIN plannerConfigs ON plannerid = plannerConfigs.id "
            "WHERE name = 'geometric_RRTConnect'"
        ).fetchone()[0]
    con.close()
    assert runs == {"geometric_RRTConnect": 3, "geometric_RRT": 3} and solved == 3
