"""The documentation points into the code as it is: every `package.module.name` pointer in
docs/design.md and the README names something that exists, and nothing in the repository
refers to a file outside it."""

from __future__ import annotations

import importlib
import re
import subprocess

import pytest
from conftest import ROOT

SUBPACKAGES = ("model", "io", "collision", "engine", "planning", "viewer", "cli", "bench")
DOCS = ("docs/design.md", "README.md")
# the sibling folder of the development machine, its design notes, its absolute paths
OUTSIDE = "|".join([r"\.\./" + "shared", r"\b" + "DESIGN" + r"\.md", "/" + "work/"])


def _pointers(doc):
    text = (ROOT / doc).read_text()
    return sorted(set(re.findall(r"`((?:%s)\.[a-z_]+(?:\.[A-Za-z_][A-Za-z_0-9]*)+)`" % "|".join(SUBPACKAGES), text)))


def _resolves(pointer: str) -> bool:
    parts = pointer.split(".")
    for cut in range(len(parts), 0, -1):  # the longest importable module, then attributes
        try:
            obj = importlib.import_module("cspace_planner." + ".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for name in parts[cut:]:
                obj = getattr(obj, name)
        except AttributeError:
            return False
        return True
    return False


@pytest.mark.parametrize("doc", DOCS)
def test_code_pointers_resolve(doc):
    pointers = _pointers(doc)
    if doc == "docs/design.md":
        assert len(pointers) > 30  # the design points into the code (a test of the pattern)
    assert [p for p in pointers if not _resolves(p)] == []


def test_no_reference_outside_the_repository():
    try:
        tracked = subprocess.run(
            ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True, timeout=60
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    bad = []
    for name in tracked:
        path = ROOT / name
        if (
            path.suffix not in {".py", ".md", ".toml", ".yaml", ".urdf", ".srdf", ".c", ".txt", ""}
            or not path.is_file()
        ):
            continue
        text = path.read_text(errors="replace")
        if re.search(OUTSIDE, text):
            bad.append(name)
    assert bad == []
