"""The project's error hierarchy: one base, one subclass per stage.

Every message names the file, and the joint, link, obstacle or line where the
problem is, so that the command line can print it on one line.

Examples
--------
>>> from cspace_planner import CSpaceError, RobotModelError, load_robot
>>> try:
...     load_robot("no/such/robot.urdf")
... except CSpaceError as exc:
...     print(type(exc).__name__, isinstance(exc, RobotModelError))
RobotModelError True
"""

from __future__ import annotations


class CSpaceError(Exception):
    """The base of every error this package raises on purpose: catching it catches any bad input."""


class RobotModelError(CSpaceError):
    """Raised by load_robot when a URDF cannot be turned into a serial chain (file, joint or link named)."""


class SceneError(CSpaceError):
    """Raised by load_scene and save_scene: a scene file is malformed, misses a file, or cannot be written."""


class MapError(CSpaceError):
    """Raised when a C-space map is invalid, corrupt, for another robot or scene, or fails plan's exact re-check."""


class BuildError(CSpaceError):
    """Raised by build_cspace when a map cannot be built with the settings asked for (resolution, margin, ...)."""


class PlanningError(CSpaceError):
    """Raised by plan, the OMPL adapter, ExactChecker and the MoveIt request readers for a malformed request."""


class PathFileError(CSpaceError):
    """Raised by read_path_file (``cspace-plan view --path``) when a path file cannot be read for this robot."""


class ViewerError(CSpaceError, ValueError):
    """Raised by the replay (replay_html, save_replay_html, serve) when it cannot be drawn, written or served."""
