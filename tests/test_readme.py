"""The README's set-up commands match .ci/run, its command-line examples run as written, and its OMPL
example prints the path it promises."""

from __future__ import annotations

import json
import re
import shlex

import numpy as np
from conftest import ROOT

from cspace_planner.cli.main import main
from cspace_planner.collision.exact import ExactChecker
from cspace_planner.engine.cmap import CSpaceMap


def code_blocks(lang):
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```%s\n(.*?)```" % lang, text, flags=re.S)


def test_ci_runs_the_readme_test_command():
    setup = code_blocks("sh")
    assert len(setup) >= 2
    test_cmd = setup[1].strip().split("&&")[-2:]  # pip install ".[test]" && pytest -q
    ci = (ROOT / ".ci" / "run").read_text()
    assert "&&".join(test_cmd).strip() in ci


def test_the_first_command_plans_and_writes_the_replay(tmp_path, monkeypatch, capsys):
    """The README's first command (after its install): the checkout's robot and scene files,
    the default auto map, a certified path and the replay page, written where it runs."""
    command = code_blocks("sh")[0].strip().split("&&")[-1]
    argv = shlex.split(command)
    assert argv[:2] == ["cspace-plan", "plan"] and argv[-2:] == ["--html", "replay.html"], argv
    monkeypatch.chdir(tmp_path)  # the checkout's files by their absolute paths; replay.html here
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    argv = [str(ROOT / a) if a.startswith(("robots/", "scenes/")) else a for a in argv]
    capsys.readouterr()
    code = main(argv[1:])
    out, err = capsys.readouterr()
    assert code == 0 and "certified yes" in out and "replay written to replay.html" in out, err
    assert (tmp_path / "replay.html").read_text(encoding="utf-8").startswith("<!DOCTYPE html>")


def test_command_line_examples_run(tmp_path, monkeypatch, capsys):
    """The README's command-line examples run as written, one after the other, in a scratch
    folder (where they write their files): each exits 0; the map has the resolution and margin
    asked for, the path file (``-o - > path.json``) is the query's certified path, and view
    writes the replay page."""
    block = next(b for b in code_blocks("sh") if b.startswith("cspace-plan robot "))
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    lines = block.strip().splitlines()
    assert [shlex.split(line)[1] for line in lines] == ["robot", "build", "plan", "view"]
    for line in lines:
        argv = shlex.split(line)
        redirect = argv.index(">") if ">" in argv else None
        capsys.readouterr()
        code = main(argv[1:redirect])
        out, err = capsys.readouterr()
        assert argv[0] == "cspace-plan" and code == 0, (line, err)
        if redirect is not None:
            (tmp_path / argv[redirect + 1]).write_text(out)
    cmap = CSpaceMap.load(tmp_path / "arm.cspace")
    assert cmap.shape == (48, 48, 48) and cmap.meta["margin"] == 0.01
    doc = json.loads((tmp_path / "path.json").read_text())
    assert doc["query"] == "around_the_pillar" and doc["status"] == "exact" and doc["certified"]
    assert (tmp_path / "replay.html").read_text(encoding="utf-8").startswith("<!DOCTYPE html>")


def test_user_side_ompl_example_runs(monkeypatch, capsys):
    """The example as written prints what it promises: a path (the list of the solution's
    states) of the paper arm from the start to the goal of paper_case's around_the_pillar query,
    whose every segment an exact check, dense along it, finds collision-free."""
    example = next(b for b in code_blocks("python") if "SimpleSetup" in b)
    monkeypatch.chdir(ROOT)
    namespace = {}
    exec(compile(example, "README.md", "exec"), namespace)
    printed = capsys.readouterr().out
    assert printed.startswith("[array([") and printed.rstrip().endswith("])]"), printed[:200]
    path = np.array(eval(printed, {"array": np.array}))  # numpy's repr of each state
    start, goal = re.search(r"print\(solve\((\[[^]]*\]), (\[[^]]*\])\)\)  # around the pillar", example).groups()
    start, goal = np.array(eval(start)), np.array(eval(goal))
    chain, scene = namespace["chain"], namespace["scene"]
    query = scene.query("around_the_pillar")
    np.testing.assert_array_equal(start, query.start)
    np.testing.assert_array_equal(goal, query.goal)
    assert path.ndim == 2 and path.shape[1] == chain.n == 3 and len(path) >= 2
    np.testing.assert_allclose(path[0], start, atol=1e-9)
    np.testing.assert_allclose(path[-1], goal, atol=1e-9)
    exact = ExactChecker(chain, scene)
    span = chain.upper - chain.lower
    for a, b in zip(path[:-1], path[1:]):
        steps = int(np.ceil(np.max(np.abs(b - a) / (0.002 * span)))) + 1
        assert not exact.in_collision_batch(a + np.linspace(0, 1, steps)[:, None] * (b - a)).any()


def test_python_api_example_runs(tmp_path, monkeypatch):
    """The README's API example runs as written (in a scratch folder that holds the checkout's
    robots/ and scenes/): the map it saves loads back for that robot and scene, its lookups answer
    as the map's cells, and the plan is certified and free under a dense exact check."""
    example = next(b for b in code_blocks("python") if "cp.build_cspace" in b and "SimpleSetup" not in b)
    for name in ("robots", "scenes"):
        (tmp_path / name).symlink_to(ROOT / name)
    monkeypatch.chdir(tmp_path)
    namespace = {}
    exec(compile(example, "README.md", "exec"), namespace)
    chain, scene, cmap, result, Q = (namespace[k] for k in ("chain", "scene", "cmap", "result", "Q"))
    back = CSpaceMap.load(tmp_path / "arm6_shelf.cspace", chain=chain, scene=scene)
    assert np.array_equal(back.free, cmap.free) and cmap.shape == (256, 96, 128)
    cells = [cmap.cell_of(q) for q in Q]
    assert cmap.is_free_batch(Q).tolist() == [c is not None and bool(cmap.free[c]) for c in cells]
    assert result.status == "exact" and result.certified
    path, exact = result.path, ExactChecker(chain, scene)
    query = scene.query("wrist_locked_lower_left_to_upper")
    np.testing.assert_allclose(path[[0, -1]], [query.start, query.goal], atol=1e-9)
    span = chain.upper - chain.lower
    for a, b in zip(path[:-1], path[1:]):
        steps = int(np.ceil(np.max(np.abs(b - a) / (0.002 * span)))) + 1
        assert not exact.in_collision_batch(a + np.linspace(0, 1, steps)[:, None] * (b - a)).any()
