"""Shared test fixtures: where the bundled robots and scenes are, and reference helpers."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"
SCENES = ROOT / "scenes"
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/ helpers (urdf_factory, ...)


def example_robot_data() -> Path | None:
    """The robots folder of the example-robot-data wheel (real URDFs with meshes), if installed."""
    try:
        import cmeel  # noqa: F401  (installed with the wheel)
    except ImportError:
        pass
    for base in map(Path, sys.path):
        cand = base / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if cand.is_dir():
            return cand
    return None


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")
