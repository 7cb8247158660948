"""The scene: obstacles in the world frame, named planning queries, and their files.

This module owns the ``Scene`` value (obstacles + queries) and the project's own
YAML scene format. The MoveIt formats (``.scene`` text and PlanningScene YAML)
are parsed in :mod:`cspace_planner.io.scene_moveit`, which shares the small
validation helpers defined here; :func:`cspace_planner.io.scene_files.load_scene`
chooses the parser for a file.

The world frame is the frame of the URDF's root link. Every obstacle pose is
the ``(4, 4)`` transform of the shape's own frame in the world frame, metres.

Every number is checked where a file gives it (SceneError naming the file, the
line where the format has lines, the obstacle or query and the field), within
the sane ranges below; python-fcl crashes the process on non-finite or huge
values, so nothing else may reach it.
"""

from __future__ import annotations

import hashlib
import logging
import math
import numbers
import reprlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SceneError
from .geometry import MAX_ANGLE, MAX_JOINT_VALUE, MAX_LENGTH, MIN_LENGTH, Shape, ShapeKind, shape_problem

log = logging.getLogger(__name__)

__all__ = ["Obstacle", "Query", "Scene"]

# -- the sane ranges of scene numbers --------------------------------------------
MAX_SIZE = MAX_LENGTH  # m: box extents, radii, lengths, a mesh's reach from its own frame
MIN_SIZE = MIN_LENGTH  # m: the least box extent, radius, length, mesh width (the engine underflows below)
MAX_POSITION = 1e4  # m: each coordinate of an obstacle's position (and of a pose in a file)
MAX_RPY = MAX_ANGLE  # rad: each roll, pitch, yaw
MAX_QUAT = 1e3  # each quaternion component (quaternions are normalised)
MIN_QUAT_NORM = 1e-6  # a shorter quaternion has no direction: rejected
MAX_SCALE = 1e3  # each mesh scale factor
MAX_INCLUDE_DEPTH = 16  # nested include: levels
MAX_COUNT = 10**9  # counts in a .scene file (shapes, vertices, triangles, subframes)

_repr = reprlib.Repr()
_repr.maxlevel, _repr.maxstring, _repr.maxother, _repr.maxlist, _repr.maxdict = 2, 60, 60, 6, 4
_repr.maxlong = 40


def show(value) -> str:
    """A short repr of a value from a file, for messages (at most 160 characters, however
    large or deeply nested the value)."""
    text = _repr.repr(value)
    return text if len(text) <= 160 else text[:157] + "..."


def key_text(key) -> str:
    """A mapping key for messages: a short string as it is, anything else as :func:`show` gives it."""
    return key if isinstance(key, str) and len(key) <= 60 else show(key)


def _has_area(vertices: np.ndarray, faces: np.ndarray, chunk: int = 65536) -> bool:
    """Whether some triangle has non-zero area (checked in chunks: a large mesh's first
    chunk normally answers)."""
    for k in range(0, len(faces), chunk):
        tri = vertices[faces[k : k + chunk]]
        if np.any(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) != 0):
            return True
    return False


def obstacle_problem(shape, pose) -> str | None:
    """Why (shape, pose) cannot be an obstacle, or None.

    The shape: a Shape whose dimensions are finite, from MIN_SIZE to MAX_SIZE m (a
    mesh: triangles, finite vertices within MAX_SIZE m of its frame, at least
    MIN_SIZE m across, in-range indices, not all triangles of zero area). The pose:
    a finite (4, 4) proper rigid transform whose position is within MAX_POSITION m on
    each axis.
    """
    if not isinstance(shape, Shape):
        return "shape must be a Shape, got %s" % show(shape)
    try:
        problem = shape_problem(shape)
    except (TypeError, ValueError):
        problem = "%s dimensions are not numbers" % shape.kind.value
    if problem is None and shape.kind is ShapeKind.MESH:
        width = float((shape.vertices.max(axis=0) - shape.vertices.min(axis=0)).max())
        if width < MIN_SIZE:
            problem = "mesh is %.3g m across, less than %g m" % (width, MIN_SIZE)
        elif not _has_area(shape.vertices, shape.faces):
            problem = "mesh has no triangle of non-zero area"
    elif problem is None:
        dims = [v for v in (shape.size or ()) + (shape.radius, shape.length) if v is not None]
        if min(dims, default=MIN_SIZE) < MIN_SIZE:
            problem = "%s dimensions must be at least %g m, got %s" % (
                shape.kind.value,
                MIN_SIZE,
                " ".join("%g" % v for v in dims),
            )
    if problem is not None:
        return problem
    try:
        pose = np.asarray(pose, dtype=float)
    except (TypeError, ValueError):
        return "pose must be a (4, 4) array of numbers"
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        return "pose must be a finite (4, 4) transform, got shape %s" % (pose.shape,)
    rot = pose[:3, :3]
    if (
        np.abs(rot @ rot.T - np.eye(3)).max() > 1e-6
        or np.linalg.det(rot) < 0
        or np.abs(pose[3] - (0.0, 0.0, 0.0, 1.0)).max() > 1e-9
    ):
        return "pose rotation is not a proper rotation"
    far = np.abs(pose[:3, 3]).max()
    if far > MAX_POSITION:
        return "position %s is beyond %g m of the world origin" % (
            " ".join("%.6g" % v for v in pose[:3, 3]),
            MAX_POSITION,
        )
    return None


# -- the values ----------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Obstacle:
    """One shape placed in the world.

    name : str — unique within its scene
    shape : Shape — in its own frame (see :mod:`cspace_planner.model.geometry`)
    pose : (4, 4) float — the shape frame in the world frame, m (read-only copy)
    """

    name: str
    shape: Shape
    pose: np.ndarray = field(repr=False)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise SceneError("an obstacle name must be a non-empty string, got %s" % show(self.name))
        problem = obstacle_problem(self.shape, self.pose)
        if problem is not None:
            raise SceneError("obstacle '%s': %s" % (self.name, problem))
        pose = np.array(self.pose, dtype=float)
        pose.flags.writeable = False
        object.__setattr__(self, "pose", pose)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned world bounds ``(lo, hi)``, each (3,) float, m."""
        return self.shape.aabb(self.pose)


def _joint_value_problem(value) -> str | None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return "must be a number, got %s" % show(value)
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the float range
        number = math.inf
    if not (math.isfinite(number) and abs(number) <= MAX_JOINT_VALUE):
        return "must be finite and within +-%g, got %s" % (MAX_JOINT_VALUE, show(value))
    return None


def query_problem(start, goal, joints, fixed) -> str | None:
    """Why start/goal/joints/fixed do not fit together, or None."""
    for key, values in (("start", start), ("goal", goal)):
        if (
            not (
                isinstance(values, Sequence)
                and not isinstance(values, (str, bytes))
                or isinstance(values, np.ndarray)
                and values.ndim == 1
            )
            or len(values) == 0
        ):
            return "%s must be a non-empty sequence of joint values, got %s" % (key, show(values))
        for i, v in enumerate(values):
            problem = _joint_value_problem(v)
            if problem:
                return "%s value %d %s" % (key, i + 1, problem)
    if fixed is not None:
        if not isinstance(fixed, dict):
            return "fixed must be a mapping joint -> value, got %s" % show(fixed)
        for k, v in fixed.items():
            problem = _joint_value_problem(v) if isinstance(k, str) else "name must be a string"
            if problem:
                return "fixed joint %s %s" % (show(k), problem)
    if joints is not None and (isinstance(joints, str) or not all(isinstance(j, str) for j in joints)):
        return "joints must be a sequence of joint names, got %s" % show(joints)
    if len(start) != len(goal):
        return "start has %d values but goal has %d" % (len(start), len(goal))
    if joints is not None:
        if len(joints) != len(start):
            return "joints names %d joints but start/goal have %d values" % (len(joints), len(start))
        if len(set(joints)) != len(joints):
            return "joints lists a joint twice"
        both = sorted(set(joints) & set(fixed or {}))
        if both:
            return "joint(s) %s are both planned and fixed" % ", ".join(both)
    return None


@dataclass(frozen=True)
class Query:
    """A named planning problem stored with a scene.

    name : str
    robot : Path or None — absolute path of the URDF (given relative to the scene file)
    start, goal : tuple of float — URDF joint values of the planned joints, rad or m
    joints : tuple of str or None — the planned joints, in the order of ``start``;
        None means the robot's active joints (less those in ``fixed``)
    fixed : dict str -> float or None — joints held at a value, rad or m
    source : Path or None — the scene file the query came from (for messages)
    """

    name: str
    robot: Path | None
    start: tuple[float, ...]
    goal: tuple[float, ...]
    joints: tuple[str, ...] | None = None
    fixed: dict[str, float] | None = None
    source: Path | None = field(default=None, compare=False)

    def __post_init__(self):
        problem = query_problem(self.start, self.goal, self.joints, self.fixed)
        if problem:
            raise SceneError("%s: query '%s': %s" % (self.source or "<scene>", self.name, problem))

    def check_against(self, joint_names: Sequence[str]) -> tuple[str, ...]:
        """Check the query against a robot's active joints; return the planned joints.

        joint_names : sequence of str — the robot's active (movable) joints, in order

        Returns the names of the joints that ``start``/``goal`` give values for,
        in their order. Raises SceneError (file, query and counts named) when a
        joint is unknown or the number of values does not match.
        """
        names = tuple(joint_names)
        where = "%s: query '%s'" % (self.source or "<scene>", self.name)
        fixed = self.fixed or {}
        unknown = [j for j in list(self.joints or ()) + list(fixed) if j not in names]
        if unknown:
            raise SceneError(
                "%s: unknown joint(s) %s; the robot's active joints are %s"
                % (where, ", ".join(unknown), ", ".join(names))
            )
        planned = self.joints if self.joints is not None else tuple(j for j in names if j not in fixed)
        if len(self.start) != len(planned):
            raise SceneError(
                "%s: start/goal have %d values but the robot has %d planned joints (%s)"
                % (where, len(self.start), len(planned), ", ".join(planned))
            )
        return planned


@dataclass(frozen=True, eq=False)
class Scene:
    """Obstacles in the world frame plus optional named queries.

    obstacles : tuple of Obstacle — unique names
    queries : tuple of Query — unique names
    source : Path or None — the file the scene was loaded from
    files : tuple of Path — the scene files it was read from: ``source`` first, then
    every file it includes (nested ones too); ``(source,)`` when not given. Mesh files
    are recorded in their obstacles' ``shape.source``.
    """

    obstacles: tuple[Obstacle, ...] = ()
    queries: tuple[Query, ...] = ()
    source: Path | None = None
    files: tuple[Path, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        files = tuple(Path(f) for f in self.files) or ((Path(self.source),) if self.source else ())
        object.__setattr__(self, "files", files)
        object.__setattr__(self, "queries", tuple(self.queries))
        for what, items in (("obstacle", self.obstacles), ("query", self.queries)):
            seen = set()
            for item in items:
                if item.name in seen:
                    raise SceneError("%s: two %s entries are named '%s'" % (self.source or "<scene>", what, item.name))
                seen.add(item.name)

    # -- queries --------------------------------------------------------------
    def query(self, name: str) -> Query:
        """The query called ``name``; SceneError listing the known names otherwise."""
        for q in self.queries:
            if q.name == name:
                return q
        known = ", ".join(q.name for q in self.queries) or "none"
        raise SceneError("%s: no query named '%s' (available: %s)" % (self.source or "<scene>", name, known))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned bounds ``(lo, hi)`` of all obstacles, each (3,) float, m.

        An empty scene gives the empty box ``(+inf, -inf)``.
        """
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for ob in self.obstacles:
            a, b = ob.aabb()
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        return lo, hi

    def digest(self) -> str:
        """Content hash (hex SHA-256) of the obstacles' shapes and poses.

        Names, order and queries do not enter; poses are rounded to 1e-10 so
        that a save/load round trip (rpy conversion) keeps the hash.
        """
        parts = []
        for ob in self.obstacles:
            h = hashlib.sha256(ob.shape.digest().encode())
            h.update((np.round(ob.pose, 10) + 0.0).astype("<f8").tobytes())
            parts.append(h.hexdigest())
        return hashlib.sha256("\n".join(sorted(parts)).encode()).hexdigest()

    def summary(self) -> str:
        """Multi-line human description: file, obstacles by kind, each obstacle, bounds, queries."""
        lines = ["scene: %s" % (self.source or "<in memory>")]
        counts: dict[str, int] = {}
        for ob in self.obstacles:
            counts[ob.shape.kind.value] = counts.get(ob.shape.kind.value, 0) + 1
        kinds = ", ".join("%s %d" % (k.value, counts[k.value]) for k in ShapeKind if k.value in counts)
        lines.append("obstacles: %d%s" % (len(self.obstacles), " (%s)" % kinds if kinds else ""))
        width = max((len(ob.name) for ob in self.obstacles), default=0)
        for ob in self.obstacles:
            x, y, z = ob.pose[:3, 3]
            lines.append("  %-*s  %-32s at (%.3f, %.3f, %.3f)" % (width, ob.name, ob.shape.describe(), x, y, z))
        if self.obstacles:
            lo, hi = self.bounds()
            lines.append("bounds: [%.3f, %.3f, %.3f] .. [%.3f, %.3f, %.3f] m" % (*lo, *hi))
        else:
            lines.append("bounds: empty")
        lines.append("queries: %d" % len(self.queries))
        for q in self.queries:
            lines.append("  %s: robot %s" % (q.name, q.robot or "<not given>"))
            if q.joints is not None:
                lines.append("    joints %s" % ", ".join(q.joints))
            lines.append("    start %s" % _fmt_values(q.start))
            lines.append("    goal  %s" % _fmt_values(q.goal))
            if q.fixed:
                lines.append("    fixed %s" % ", ".join("%s=%.4g" % kv for kv in q.fixed.items()))
        return "\n".join(lines)


def _fmt_values(values) -> str:
    return "[" + ", ".join("%.4g" % v for v in values) + "]"
