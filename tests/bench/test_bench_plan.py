"""Pieces of ``cspace-plan bench plan`` that decide what the table says."""

from __future__ import annotations

import numpy as np
from conftest import ROBOTS

from cspace_planner import load_robot
from cspace_planner.bench.plan import collides_between_checks
from cspace_planner.collision.exact import ExactChecker
from cspace_planner.model.geometry import Shape, pose_from_xyz_rpy
from cspace_planner.model.scene import Obstacle, Scene


def test_a_path_through_a_thin_post_is_caught_only_by_a_fine_recheck():
    chain = load_robot(ROBOTS / "planar_2r.urdf")
    # a 2 cm post the first link sweeps through at 45 degrees; both ends of the motion are free
    post = Obstacle(
        "post", Shape.cylinder(0.02, 2.0), pose_from_xyz_rpy((0.25 * np.cos(np.pi / 4), 0.25 * np.sin(np.pi / 4), 0.0))
    )
    exact = ExactChecker(chain, Scene(obstacles=(post,), queries=(), source=None))
    path = np.array([[0.0, 0.0], [np.pi / 2, 0.0]])
    assert not exact.in_collision(path[0]) and not exact.in_collision(path[1])
    assert exact.in_collision(np.array([np.pi / 4, 0.0]))
    assert collides_between_checks(chain, exact, path)
    # checks 1.7 rad apart (a 0.3 share of the 5.8 rad range) step over the post, as a coarse validator would
    assert not collides_between_checks(chain, exact, path, frac=0.3)
    # a motion that stays clear of the post
    assert not collides_between_checks(chain, exact, np.array([[-1.0, 0.3], [-0.2, 1.0]]))


def test_interleaved_budget_comparison_prints_every_3_joint_query(tmp_path, monkeypatch, capsys):
    """``bench plan --interleaved SCENE``: one row per 3-joint query of the scene, each with the
    exact planner's median and both maps' medians and speed-ups; a scene without such queries
    is a usage error (exit 2, one line)."""
    import re

    from cspace_planner.cli.main import main
    from cspace_planner.io.bundled import data_dir
    from cspace_planner.io.scene_files import load_scene

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert main(["bench", "plan", "--interleaved", "paper_case", "--seeds", "2"]) == 0
    out = capsys.readouterr().out
    rows = re.findall(r"^\| (\w+) \| ([0-9.]+) \| ([0-9.]+), ([0-9]+)x \| ([0-9.]+), ([0-9]+)x \|$", out, flags=re.M)
    names = [q.name for q in load_scene(data_dir("scenes") / "paper_case.yaml").queries]
    assert [r[0] for r in rows] == names
    for _, exact_ms, *maps in rows:
        e = float(exact_ms)
        assert e > 0
        for m, r in zip(maps[::2], maps[1::2]):  # the speed-up is exact / map, within the printed digits
            m, r = float(m), float(r)
            assert m > 0 and (e - 0.05) / (m + 0.005) - 0.5 <= r <= (e + 0.05) / max(m - 0.005, 1e-9) + 0.5
    assert main(["bench", "plan", "--interleaved", "planar_2r_nowhere"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "shelf" in err


def test_a_planning_row_counts_each_seed_once(tmp_path, monkeypatch):
    """plan_query, one row of ``bench plan``'s planning table: per seed one map plan per bin
    budget and one exact plan; the map planner's paths are certified; a second row of the same
    query reuses its maps."""
    from cspace_planner.bench.plan import Budget, bundled_queries, plan_query, query_chain

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    ((scene_file, query),) = [(f, q) for f, q in bundled_queries() if q.name == "2r_south_to_west"]
    chain = query_chain(query)
    maps, seeds = {}, [1, 2]
    row = plan_query(scene_file, query, chain, (Budget("auto bins", None),), seeds, maps)
    (column,) = row.maps
    assert column.cmap.joint_names == chain.joint_names and column.build_s > 0
    assert len(column.times) == row.map_paths == row.certified == len(seeds)  # an easy query: every seed solves
    assert 1 <= len(row.exact_times) <= len(seeds) and 0 <= row.tunnels <= len(row.exact_times)
    assert all(t > 0 for t in column.times + row.exact_times)
    again = plan_query(scene_file, query, chain, (Budget("auto bins", None),), seeds[:1], maps)
    assert again.maps[0].cmap is column.cmap and len(maps) == 1
