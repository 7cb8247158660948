"""``cspace-plan bench mbm DIR``: the MotionBenchMaker benchmark on the bundled box_panda problem
(tests/data/mbm, laid out as MotionBenchMaker's folders in a temporary folder), its warm
queries against the exact checker, the robot lookup, and the refused options."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from engine.tree_checks import MBM, collision_only_urdf

from cspace_planner.bench import mbm
from cspace_planner.cli.main import main


def mbm_folder(tmp_path, family="box_panda", robot="panda", start=None):
    """``tmp_path/problems/<family>/scene0001.yaml + request0001.yaml`` beside
    ``tmp_path/<robot>/<robot>.urdf`` (collision-only) and ``.srdf``; ``start``: replace the
    request's start-state line (a text substitution ``(old, new)``)."""
    fam = tmp_path / "problems" / family
    fam.mkdir(parents=True)
    shutil.copy(MBM / ("%s_scene0001.yaml" % family), fam / "scene0001.yaml")
    text = (MBM / ("%s_request0001.yaml" % family)).read_text()
    if start is not None:
        assert start[0] in text
        text = text.replace(*start)
    (fam / "request0001.yaml").write_text(text)
    rob = tmp_path / robot
    rob.mkdir()
    collision_only_urdf(MBM / ("%s.urdf" % robot), rob)
    shutil.copy(MBM / ("%s.srdf" % robot), rob / ("%s.srdf" % robot))
    return tmp_path / "problems"


def test_the_robot_is_found_from_the_family_name(tmp_path):
    problems = mbm_folder(tmp_path)
    families = mbm.find_families(problems)
    assert list(families) == ["box_panda"] and [p.index for p in families["box_panda"]] == [1]
    assert mbm.find_families(problems / "box_panda") == families  # one family folder alone
    robot = mbm.robot_of("box_panda", families["box_panda"])
    assert robot.urdf.resolve() == (tmp_path / "panda" / "panda.urdf").resolve()
    assert robot.srdf.resolve() == (tmp_path / "panda" / "panda.srdf").resolve()
    with pytest.raises(mbm.PlanningError, match="no robot 'ur5'"):
        mbm.robot_of("box_ur5", families["box_panda"])


def test_warm_queries_are_valid_for_the_exact_checker(tmp_path):
    from cspace_planner import load_robot, load_scene
    from cspace_planner.collision.exact import ExactChecker

    problems = mbm_folder(tmp_path)
    (p,) = mbm.find_families(problems)["box_panda"]
    robot = mbm.robot_of("box_panda", [p])
    s = mbm.problem_setup(p, robot)
    assert s.joints == tuple("panda_joint%d" % i for i in range(1, 8))
    chain = load_robot(robot.urdf, joints=list(s.joints), fixed=s.fixed)
    exact = ExactChecker(chain, load_scene(p.scene), srdf=robot.srdf, allowed_pairs=s.allowed)
    # the problem's own pair as "another request", then seeded random pairs
    pairs = mbm.warm_queries(chain, exact, s, [s], 3, seed=4)
    assert len(pairs) == 3
    assert np.array_equal(pairs[0][0], s.start) and np.array_equal(pairs[0][1], s.goal)
    ends = np.array([q for pair in pairs for q in pair])
    assert not exact.in_collision_batch(ends).any()
    assert np.all((ends >= chain.lower) & (ends <= chain.upper))
    again = mbm.warm_queries(chain, exact, s, [s], 3, seed=4)
    assert all(np.array_equal(a, b) for pa, pb in zip(pairs, again) for a, b in zip(pa, pb))


def test_bench_mbm_on_the_bundled_box_panda_problem(tmp_path, monkeypatch, capsys):
    """One problem, one warm query: the exact baseline solves it and its path re-checks free;
    every path the product certifies re-checks free; the table has a row per method."""
    monkeypatch.setattr(mbm, "KILL_SLACK_S", 5.0)  # a fresh tree's first plan may run long: keep the test short
    problems = mbm_folder(tmp_path)
    out_json = tmp_path / "runs.json"
    code = main(
        ["bench", "mbm", str(problems), "--problems", "1", "--queries-per-scene", "1", "--time-limit", "1"]
        + ["--json", str(out_json)]
    )
    out = capsys.readouterr().out
    assert code == 0
    doc = json.loads(out_json.read_text())
    runs = {(r["method"], r["query"]): r for r in doc["runs"]}
    assert doc["skipped"] == []
    assert runs[("exact", 0)]["status"] == "exact" and runs[("exact", 0)]["colliding"] is False
    assert {m for m, _ in runs} >= {"exact", "cold", "warm"}
    for r in doc["runs"]:
        if r["method"] in ("cold", "warm") and r["status"] == "exact":
            assert r["colliding"] is False  # certified: free on the exact dense re-check
            assert r["time_ms"] <= 1e3 * 1.0  # a late plan() is an overrun, not a success
        assert r["status"] in ("exact", "failed", "overrun", "killed", "not run", "error")
    rows = re.findall(r"^\| box_panda \| (\w+) \| (\d+)/(\d+) \| 0 \|", out, flags=re.M)
    methods = [m for m, _, _ in rows]
    assert methods[:3] == ["exact", "cold", "warm"]
    assert ("vamp" in methods) == (mbm.vamp_module() is not None)
    assert dict((m, (int(a), int(b))) for m, a, b in rows)["exact"] == (
        sum(r["status"] == "exact" for r in doc["runs"] if r["method"] == "exact"),
        2,
    )
    assert "cold / exact" in out and "| box_panda |" in out.split("ratios")[1]


def test_an_invalid_start_is_skipped_and_vamp_may_be_absent(tmp_path, monkeypatch, capsys):
    """A start outside the limits is skipped (no failure); without vamp its rows are left out
    with one note."""
    problems = mbm_folder(tmp_path, start=("position: [0, -0.785, 0, -2.356", "position: [3.1, -0.785, 0, -2.356"))
    monkeypatch.setattr(mbm, "vamp_module", lambda: None)
    assert main(["bench", "mbm", str(problems), "--problems", "1", "--time-limit", "1"]) == 0
    out = capsys.readouterr().out
    assert "VAMP: not installed" in out
    assert re.search(r"skipped box_panda 0001: start outside the joint limits \(panda_joint1\)", out)
    assert "| box_panda | exact |" not in out  # nothing was run


@pytest.mark.parametrize(
    "argv, message",
    [
        (["bench", "mbm"], "needs the folder"),
        (["bench", "mbm", "no/such/folder"], "not a folder"),
        (["bench", "mbm", ".", "--problems", "0"], "--problems"),
        (["bench", "mbm", ".", "--queries-per-scene", "0"], "--queries-per-scene"),
        (["bench", "mbm", ".", "--queries-per-scene", "1.5"], "--queries-per-scene"),
        (["bench", "mbm", ".", "--time-limit", "0"], "--time-limit"),
        (["bench", "mbm", ".", "--time-limit", "-1"], "--time-limit"),
        (["bench", "mbm", ".", "--time-limit", "nan"], "--time-limit"),
        (["bench", "mbm", ".", "--time-limit", "inf"], "--time-limit"),
        (["bench", "mbm", ".", "--robot", "no/such.urdf"], "--robot"),
        (["bench", "plan", "--problems", "2"], "only with bench mbm"),
        (["bench", "exact", "some/folder"], "only with bench mbm"),
    ],
)
def test_bad_options_are_usage_errors(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err
