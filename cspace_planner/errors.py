"""The project's error hierarchy: one base, one subclass per stage.

Every message names the file, and the joint, link, obstacle or line where the
problem is, so that the command line can print it on one line.
"""

from __future__ import annotations


class CSpaceError(Exception):
    """Base class of every error this package raises on purpose."""


class RobotModelError(CSpaceError):
    """A URDF cannot be turned into a serial chain (file, joint or link named)."""


class SceneError(CSpaceError):
    """A scene file is malformed or refers to something missing."""


class MapError(CSpaceError):
    """A C-space map is invalid, corrupt, or does not belong to this robot/scene."""


class BuildError(CSpaceError):
    """A C-space map cannot be built with the requested settings."""


class PlanningError(CSpaceError):
    """A planning request is malformed (bad start/goal, unknown planner, ...)."""


class PathFileError(CSpaceError):
    """A path file (``cspace-plan plan -o``) cannot be read for this robot."""


class ViewerError(CSpaceError, ValueError):
    """The replay cannot be drawn (bad path shape, a map that does not fit the view, ...)."""
