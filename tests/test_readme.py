"""The README's set-up commands match .ci/run, and its OMPL example prints the path it promises."""

from __future__ import annotations

import re

import numpy as np

from conftest import ROOT
from cspace_planner.collision.exact import ExactChecker


def code_blocks(lang):
    text = (ROOT / "README.md").read_text()
    return re.findall(r"```%s\n(.*?)```" % lang, text, flags=re.S)


def test_ci_runs_the_readme_test_command():
    setup = code_blocks("sh")
    assert len(setup) >= 2
    test_cmd = setup[1].strip().split("&&")[-2:]  # pip install ".[test]" && pytest -q
    ci = (ROOT / ".ci" / "run").read_text()
    assert "&&".join(test_cmd).strip() in ci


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
