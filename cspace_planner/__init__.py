"""cspace-planner: certified C-space bitmaps by per-link FFT deconstruction, served to OMPL.

The pipeline: ``load_robot`` (URDF → DH ``Chain``), ``load_scene`` (obstacles),
``build_cspace`` (the deconstruction engine → ``CSpaceMap``, or a ``LevelTree`` for more
than 4 joints), and the OMPL
adapter (``state_space``, ``CSpaceValidityChecker``, ``CSpaceMotionValidator``,
``plan``). Heavy modules are imported lazily, so ``import cspace_planner`` stays cheap.
"""

from __future__ import annotations

from importlib import import_module

from .engine.cmap import CSpaceMap
from .errors import (
    BuildError,
    CSpaceError,
    MapError,
    PathFileError,
    PlanningError,
    RobotModelError,
    SceneError,
    ViewerError,
)
from .io.robot import load_robot
from .model.chain import Chain
from .model.kinematics import JointKind

__version__ = "0.1.0"

_LAZY = {
    "load_scene": "io.scene_files",
    "save_scene": "io.scene_yaml",
    "load_request": "io.moveit",
    "Scene": "model.scene",
    "Obstacle": "model.scene",
    "Query": "model.scene",
    "ExactChecker": "collision.exact",
    "build_cspace": "engine.build",
    "build_tree": "engine.build",
    "LevelTree": "engine.tree",
    "load_map": "engine.treefile",
    "EngineOptions": "engine.options",
    "state_space": "planning.ompl_adapter",
    "CSpaceValidityChecker": "planning.ompl_adapter",
    "CSpaceMotionValidator": "planning.ompl_adapter",
    "q_to_state": "planning.ompl_adapter",
    "state_to_q": "planning.ompl_adapter",
    "plan": "planning.planner",
    "PlanResult": "planning.planner",
    "PLANNERS": "planning.planner",
}

__all__ = [
    "BuildError",
    "CSpaceError",
    "MapError",
    "PathFileError",
    "PlanningError",
    "RobotModelError",
    "SceneError",
    "ViewerError",
    "JointKind",
    "Chain",
    "load_robot",
    "CSpaceMap",
    *_LAZY,
]


def __getattr__(name):
    if name in _LAZY:
        return getattr(import_module("." + _LAZY[name], __name__), name)
    raise AttributeError("module 'cspace_planner' has no attribute %r" % name)
