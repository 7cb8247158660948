"""tests/planning/plan_timing.py runs: the per-call table of one bundled query, with and without the
baseline commit's planning code (docs/benchmarks.md quotes its full runs)."""

from __future__ import annotations

import shutil
import subprocess

import plan_timing
import pytest


def test_the_per_call_table_of_one_query(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))  # its map is built in a scratch cache
    assert plan_timing.main(["calls", "--calls", "3", "--baseline", "none", "--queries", "past_the_bracket"]) == 0
    lines = capsys.readouterr().out.splitlines()
    row = next(line for line in lines if line.startswith("| past_the_bracket |")).split("|")
    assert row[2].strip() == "-" and row[4].strip() == "-" and row[5].strip() == "-"
    assert all(float(v) >= 0 for v in row[6:10]) and float(row[3]) > 0
    rev = plan_timing.BASELINE + "^{commit}"
    if (
        shutil.which("git") is None
        or subprocess.run(["git", "-C", str(plan_timing.ROOT), "cat-file", "-e", rev], capture_output=True).returncode
    ):
        pytest.skip("no git history with the baseline commit here")
    assert plan_timing.main(["calls", "--calls", "2", "--queries", "past_the_bracket"]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("| past_the_bracket |"))
    assert row.split("|")[5].strip() == "yes"  # the baseline's seeded paths are this checkout's
