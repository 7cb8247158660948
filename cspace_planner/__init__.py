"""cspace-planner: certified C-space bitmaps by per-link FFT deconstruction, served to OMPL.

The pipeline: ``load_robot`` (URDF → DH ``Chain``), ``load_scene`` (obstacles),
``build_cspace`` (the deconstruction engine → ``CSpaceMap``), and the OMPL
adapter (``state_space``, ``CSpaceValidityChecker``, ``CSpaceMotionValidator``,
``plan``). Heavy modules are imported lazily, so ``import cspace_planner`` stays cheap.
"""

from __future__ import annotations

from importlib import import_module

from .errors import BuildError, CSpaceError, MapError, PlanningError, RobotModelError, SceneError, ViewerError
from .kinematics import JointKind
from .robot import Chain, load_robot
from .cmap import CSpaceMap

__version__ = "0.1.0"

_LAZY = {
    "load_scene": "scene_files", "Scene": "scene", "Obstacle": "scene", "Query": "scene",
    "ExactChecker": "exact",
    "build_cspace": "engine", "EngineOptions": "options",
    "state_space": "ompl_adapter", "CSpaceValidityChecker": "ompl_adapter",
    "CSpaceMotionValidator": "ompl_adapter", "q_to_state": "ompl_adapter", "state_to_q": "ompl_adapter",
    "plan": "planning", "PlanResult": "planning", "PLANNERS": "planning",
}

__all__ = ["BuildError", "CSpaceError", "MapError", "PlanningError", "RobotModelError", "SceneError", "ViewerError",
           "JointKind", "Chain", "load_robot", "CSpaceMap", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        return getattr(import_module("." + _LAZY[name], __name__), name)
    raise AttributeError("module 'cspace_planner' has no attribute %r" % name)
