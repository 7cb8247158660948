"""The README's set-up commands match .ci/run, and its OMPL example runs as written."""

from __future__ import annotations

import re

from conftest import ROOT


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
    example = next(b for b in code_blocks("python") if "SimpleSetup" in b)
    monkeypatch.chdir(ROOT)
    namespace = {}
    exec(compile(example, "README.md", "exec"), namespace)
    out = capsys.readouterr().out
    assert "array" in out or "[" in out  # a path was printed, not None
    assert "None" not in out.splitlines()[-1]
