"""The scene: obstacles in the world frame, named planning queries, and their files.

This module owns the ``Scene`` value (obstacles + queries) and the project's own
YAML scene format. The MoveIt formats (``.scene`` text and PlanningScene YAML)
are parsed in :mod:`cspace_planner.scene_moveit`, which shares the small
validation helpers defined here; :func:`cspace_planner.scene_files.load_scene`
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
import os
import re
import reprlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from .errors import SceneError
from .geometry import (MAX_ANGLE, MAX_LENGTH, MIN_LENGTH, MeshFileError, Shape, ShapeKind, matrix_to_rpy,
                       pose_from_xyz_rpy, quaternion_to_matrix, read_mesh_file, shape_problem, transform)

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
MAX_JOINT_VALUE = 1e3  # rad or m: query start/goal/fixed values (the robot's limits stay within 1e3 too)
MAX_INCLUDE_DEPTH = 16  # nested include: levels
MAX_COUNT = 10 ** 9  # counts in a .scene file (shapes, vertices, triangles, subframes)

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
        tri = vertices[faces[k:k + chunk]]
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
                shape.kind.value, MIN_SIZE, " ".join("%g" % v for v in dims))
    if problem is not None:
        return problem
    try:
        pose = np.asarray(pose, dtype=float)
    except (TypeError, ValueError):
        return "pose must be a (4, 4) array of numbers"
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        return "pose must be a finite (4, 4) transform, got shape %s" % (pose.shape,)
    rot = pose[:3, :3]
    if np.abs(rot @ rot.T - np.eye(3)).max() > 1e-6 or np.linalg.det(rot) < 0 or \
            np.abs(pose[3] - (0.0, 0.0, 0.0, 1.0)).max() > 1e-9:
        return "pose rotation is not a proper rotation"
    far = np.abs(pose[:3, 3]).max()
    if far > MAX_POSITION:
        return "position %s is beyond %g m of the world origin" % (
            " ".join("%.6g" % v for v in pose[:3, 3]), MAX_POSITION)
    return None


# -- the values ----------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Obstacle:
    """One shape placed in the world.

    name : str — unique within its scene
    shape : Shape — in its own frame (see :mod:`cspace_planner.geometry`)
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


def _query_problem(start, goal, joints, fixed) -> str | None:
    """Why start/goal/joints/fixed do not fit together, or None."""
    for key, values in (("start", start), ("goal", goal)):
        if not (isinstance(values, Sequence) and not isinstance(values, (str, bytes))
                or isinstance(values, np.ndarray) and values.ndim == 1) or len(values) == 0:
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
        problem = _query_problem(self.start, self.goal, self.joints, self.fixed)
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
            raise SceneError("%s: unknown joint(s) %s; the robot's active joints are %s"
                             % (where, ", ".join(unknown), ", ".join(names)))
        planned = self.joints if self.joints is not None else tuple(j for j in names if j not in fixed)
        if len(self.start) != len(planned):
            raise SceneError("%s: start/goal have %d values but the robot has %d planned joints (%s)"
                             % (where, len(self.start), len(planned), ", ".join(planned)))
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
                    raise SceneError("%s: two %s entries are named '%s'"
                                     % (self.source or "<scene>", what, item.name))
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

    # -- saving ---------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the scene as the project's YAML to ``path``; return the path.

        Mesh obstacles refer to their original file (relative to the saved
        file's folder); a mesh without a file (inline in a MoveIt scene) is
        written next to the YAML as ``<stem>_<obstacle>.stl``. STL stores
        float32, so such vertices round to about 1e-7 relative.
        """
        path = Path(path).absolute()
        folder = path.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SceneError("%s: cannot create the folder: %s" % (path, exc)) from exc
        obstacles = []
        for ob in self.obstacles:
            entry: dict = {"name": ob.name}
            s = ob.shape
            if s.kind is ShapeKind.BOX:
                entry["box"] = {"size": [float(v) for v in s.size]}
            elif s.kind is ShapeKind.SPHERE:
                entry["sphere"] = {"radius": float(s.radius)}
            elif s.kind in (ShapeKind.CYLINDER, ShapeKind.CONE):
                entry[s.kind.value] = {"radius": float(s.radius), "length": float(s.length)}
            else:
                entry["mesh"] = self._save_mesh(ob, path)
            entry["pose"] = {"xyz": [float(v) + 0.0 for v in ob.pose[:3, 3]],
                             "rpy": [float(v) + 0.0 for v in matrix_to_rpy(ob.pose[:3, :3])]}
            obstacles.append(entry)
        doc: dict = {"obstacles": obstacles}
        if self.queries:
            doc["queries"] = []
            for q in self.queries:
                entry = {"name": q.name}
                if q.robot is not None:
                    entry["robot"] = _relative(Path(q.robot), folder)
                entry["start"] = [float(v) for v in q.start]
                entry["goal"] = [float(v) for v in q.goal]
                if q.joints is not None:
                    entry["joints"] = list(q.joints)
                if q.fixed:
                    entry["fixed"] = {k: float(v) for k, v in q.fixed.items()}
                doc["queries"].append(entry)
        try:
            path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None), encoding="utf-8")
        except OSError as exc:
            raise SceneError("%s: cannot write scene: %s" % (path, exc)) from exc
        return path

    @staticmethod
    def _save_mesh(ob: Obstacle, path: Path) -> dict:
        s = ob.shape
        if s.source and Path(s.source).is_file():
            out = {"file": _relative(Path(s.source), path.parent)}
            if tuple(s.scale) != (1.0, 1.0, 1.0):
                out["scale"] = [float(v) for v in s.scale]
            return out
        import trimesh

        stl = path.parent / ("%s_%s.stl" % (path.stem, re.sub(r"[^A-Za-z0-9._-]", "_", ob.name)))
        try:
            trimesh.Trimesh(vertices=s.vertices, faces=s.faces, process=False).export(stl)
        except OSError as exc:
            raise SceneError("%s: obstacle '%s': cannot write mesh %s: %s" % (path, ob.name, stl, exc)) from exc
        return {"file": stl.name}


def _fmt_values(values) -> str:
    return "[" + ", ".join("%.4g" % v for v in values) + "]"


def _relative(target: Path, folder: Path) -> str:
    try:
        return Path(os.path.relpath(target.absolute(), folder)).as_posix()
    except ValueError:  # another drive (Windows)
        return str(target.absolute())


# -- helpers shared by the parsers ----------------------------------------------

class Where:
    """Builds SceneError messages ``file:line: obstacle 'name': problem``."""

    def __init__(self, path: Path):
        self.path = path

    def error(self, message: str, obstacle: str | None = None, line: int | None = None) -> SceneError:
        head = str(self.path) if line is None else "%s:%d" % (self.path, line)
        if obstacle is not None:
            head += ": obstacle '%s'" % obstacle
        return SceneError("%s: %s" % (head, message))


def to_float(value, what: str, where: Where, obstacle=None, line=None, *, bound=None, unit="") -> float:
    """A finite float from a YAML/text value (numeric strings such as '1e-3' accepted).

    bound : float, optional — the value must also lie in [-bound, bound]
    unit : str — the unit of the bound, for the message ('m', 'rad')
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise where.error("%s must be a number, got %s" % (what, show(value)), obstacle, line)
    try:
        out = float(value)
    except OverflowError:  # an integer beyond the float range
        out = math.inf
    except ValueError:
        raise where.error("%s must be a number, got %s" % (what, show(value)), obstacle, line) from None
    if not math.isfinite(out) or (bound is not None and abs(out) > bound):
        within = "" if bound is None else " and within +-%g%s" % (bound, " " + unit if unit else "")
        raise where.error("%s must be finite%s, got %s" % (what, within, show(value)), obstacle, line)
    return out


def to_vector(value, n: int, what: str, where: Where, obstacle=None, line=None, *, bound=None,
              unit="") -> np.ndarray:
    """(n,) float from a list of n numbers, each finite (and within +-bound when given)."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise where.error("%s must be a list of %d numbers, got %s" % (what, n, show(value)), obstacle, line)
    return np.array([to_float(v, what, where, obstacle, line, bound=bound, unit=unit) for v in value])


def positive(value, what: str, where: Where, obstacle=None, line=None, *, bound=MAX_SIZE, least=MIN_SIZE,
             unit="m") -> float:
    """A finite float in [least, bound] (a dimension: from MIN_SIZE to MAX_SIZE m unless told)."""
    out = to_float(value, what, where, obstacle, line)
    if not least <= out <= bound:
        raise where.error("%s must be positive, from %g to %g%s, got %s"
                          % (what, least, bound, " " + unit if unit else "", show(value)), obstacle, line)
    return out


def quat_matrix(q, where: Where, obstacle=None, line=None) -> np.ndarray:
    """(3, 3) rotation of a finite (4,) quaternion (x, y, z, w); warns when far from unit length.

    Components beyond +-MAX_QUAT, or a norm below MIN_QUAT_NORM (no direction), are errors.
    """
    q = np.asarray(q, dtype=float)
    if not np.all(np.isfinite(q)) or np.abs(q).max() > MAX_QUAT:
        raise where.error("quaternion components must be finite and within +-%g, got [%s]"
                          % (MAX_QUAT, ", ".join("%.6g" % v for v in q)), obstacle, line)
    n = float(np.linalg.norm(q))
    if n < MIN_QUAT_NORM:
        raise where.error("quaternion is zero (norm %.3g, below %g), got [%s]"
                          % (n, MIN_QUAT_NORM, ", ".join("%.6g" % v for v in q)), obstacle, line)
    if abs(n - 1.0) > 1e-3:
        log.warning("%s: obstacle '%s': quaternion [%s] has norm %.4g; normalised", where.path, obstacle,
                    ", ".join("%.6g" % v for v in q), n)
    return quaternion_to_matrix(q / n)


def is_file(path: Path) -> bool:
    """``path.is_file()``, False when the path cannot even be looked at (too long, a loop)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def real_path(path: Path) -> Path:
    """The resolved real path (links followed), or the absolute path when it cannot be resolved."""
    try:
        return path.resolve()
    except (OSError, RuntimeError, ValueError):  # a symlink loop, a name too long
        return path.absolute()


def checked_shape(shape: Shape, where: Where, obstacle=None, line=None, what: str = "") -> Shape:
    """``shape`` when it can be an obstacle (see :func:`obstacle_problem`); SceneError otherwise."""
    problem = obstacle_problem(shape, np.eye(4))
    if problem is not None:
        raise where.error(what + problem, obstacle, line)
    return shape


def load_mesh(file: Path, scale, where: Where, obstacle=None, line=None) -> Shape:
    """A mesh Shape from a file (STL/OBJ/DAE/... via trimesh), vertices scaled
    (:func:`geometry.read_mesh_file`: checked finite, then merged as one mesh).

    file : absolute path; scale : (3,) float, each in (0, MAX_SCALE]
    The scaled mesh must be a valid obstacle shape (:func:`obstacle_problem`).
    """
    scale = np.asarray(scale, dtype=float)
    if not np.all((scale >= 1e-9) & (scale <= MAX_SCALE)):
        raise where.error("mesh scale must be positive, from 1e-09 to %g, got [%s]"
                          % (MAX_SCALE, ", ".join("%g" % v for v in scale)), obstacle, line)
    if not is_file(file):
        raise where.error("mesh file %s not found" % file, obstacle, line)
    try:
        shape = read_mesh_file(file, scale, merge="whole")
    except MeshFileError as exc:
        problem = {"non-finite": "has non-finite vertex coordinates", "no triangles": "has no triangles"}
        if exc.reason in problem:
            raise where.error("mesh file %s %s" % (file, problem[exc.reason]), obstacle, line) from None
        raise where.error("cannot read mesh file %s: %s" % (file, show(exc.detail)), obstacle, line) from None
    return checked_shape(shape, where, obstacle, line, "mesh file %s (scale [%s]): " % (file, ", ".join("%g" % v for v in scale)))


def inline_mesh(vertices, triangles, where: Where, obstacle=None, line=None) -> Shape:
    """A mesh Shape from vertices (flat or (v, 3) floats) and triangle vertex indices
    (flat or (f, 3) Python ints) given in the file."""
    v = np.asarray(vertices, dtype=float).reshape(-1, 3)
    flat = [int(i) for tri in triangles for i in (tri if isinstance(tri, (list, tuple, np.ndarray)) else [tri])]
    if len(v) == 0 or len(flat) == 0:
        raise where.error("mesh has no vertices or no triangles", obstacle, line)
    if len(flat) % 3:
        raise where.error("mesh triangle indices come in threes, got %d" % len(flat), obstacle, line)
    if min(flat) < 0 or max(flat) >= len(v):
        raise where.error("mesh triangle index out of range 0..%d" % (len(v) - 1), obstacle, line)
    return checked_shape(Shape.mesh(v, np.array(flat, dtype=np.int64)), where, obstacle, line)


def unique_names(named: list[tuple[str, Shape, np.ndarray]], where: Where) -> tuple[Obstacle, ...]:
    """Obstacles from (name, shape, pose) triples; SceneError on a repeated name or a bad
    (composed) pose."""
    seen: set[str] = set()
    out = []
    for name, shape, pose in named:
        if name in seen:
            raise where.error("the name is used twice", name)
        seen.add(name)
        try:
            out.append(Obstacle(name, shape, pose))  # its checks: obstacle_problem
        except SceneError as exc:
            raise SceneError("%s: %s" % (where.path, exc)) from None
    return tuple(out)


class _LineDict(dict):
    """A YAML mapping that remembers its 1-based line, and the line of each scalar key."""

    line: int | None = None
    key_lines: dict | None = None


class _LineLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """The safe loader (libyaml's when installed: 10x faster, and it refuses nesting deeper
    than 1000 levels) with mappings that keep their lines."""


def _construct_map(loader, node):
    data = _LineDict()
    data.line = node.start_mark.line + 1
    data.key_lines = {k.value: k.start_mark.line + 1 for k, _ in node.value if isinstance(k, yaml.ScalarNode)}
    yield data
    data.update(loader.construct_mapping(node))


_LineLoader.add_constructor("tag:yaml.org,2002:map", _construct_map)


def parse_yaml(text: str, where: Where):
    """YAML text → Python objects whose mappings carry ``.line``; SceneError with the line."""
    try:
        return yaml.load(text, Loader=_LineLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        raise where.error("YAML does not parse: %s" % problem,
                          line=None if mark is None else mark.line + 1) from None
    except RecursionError:
        raise where.error("YAML does not parse: nested too deeply") from None
    except (ValueError, OverflowError) as exc:  # e.g. an integer of more than 4300 digits
        raise where.error("YAML does not parse: %s" % exc) from None


def line_of(value, key=None) -> int | None:
    """The 1-based line of a parsed YAML mapping (of its ``key`` when given and known)."""
    if key is not None:
        lines = getattr(value, "key_lines", None) or {}
        if key in lines:
            return lines[key]
    return getattr(value, "line", None)


# -- the project's YAML ---------------------------------------------------------

_KINDS = ("box", "sphere", "cylinder", "cone", "mesh")
_OBSTACLE_KEYS = {"name", "pose", *_KINDS}


def _parse_pose(value, where: Where, name: str, line) -> np.ndarray:
    if value is None:
        return np.eye(4)
    line = line_of(value) or line
    if not isinstance(value, dict):
        raise where.error("pose must be a mapping with xyz and rpy or quat, got %s" % show(value), name, line)
    extra = set(value) - {"xyz", "rpy", "quat"}
    if extra:
        raise where.error("unknown pose key(s) %s (expected xyz, rpy, quat)" % ", ".join(map(key_text, extra)),
                          name, line)
    if "rpy" in value and "quat" in value:
        raise where.error("pose gives both rpy and quat", name, line)
    xyz = to_vector(value.get("xyz", [0, 0, 0]), 3, "pose xyz", where, name, line_of(value, "xyz") or line,
                    bound=MAX_POSITION, unit="m")
    if "quat" in value:
        qline = line_of(value, "quat") or line
        q = to_vector(value["quat"], 4, "pose quat [x, y, z, w]", where, name, qline, bound=MAX_QUAT)
        return transform(quat_matrix(q, where, name, qline), xyz)
    rpy = to_vector(value.get("rpy", [0, 0, 0]), 3, "pose rpy", where, name, line_of(value, "rpy") or line,
                    bound=MAX_RPY, unit="rad")
    return pose_from_xyz_rpy(xyz, rpy)


def _parse_shape(kind: str, spec, where: Where, name: str, line, folder: Path) -> Shape:
    line = line_of(spec) or line
    if not isinstance(spec, dict):
        raise where.error("%s must be a mapping of its dimensions, got %s" % (kind, show(spec)), name, line)
    allowed = {"box": {"size"}, "sphere": {"radius"}, "cylinder": {"radius", "length"},
               "cone": {"radius", "length"}, "mesh": {"file", "scale"}}[kind]
    extra = set(spec) - allowed
    missing = allowed - set(spec) - {"scale"}
    if extra or missing:
        raise where.error("%s needs %s%s" % (kind, ", ".join(sorted(allowed)),
                                             " (unknown: %s)" % ", ".join(map(key_text, extra)) if extra else
                                             " (missing: %s)" % ", ".join(sorted(missing))), name, line)
    if kind == "box":
        size = spec["size"]
        if not isinstance(size, (list, tuple)) or len(size) != 3:
            raise where.error("box size must be a list of 3 numbers, got %s" % show(size), name, line)
        return Shape.box([positive(v, "box size", where, name, line) for v in size])
    if kind == "sphere":
        return Shape.sphere(positive(spec["radius"], "sphere radius", where, name, line))
    if kind in ("cylinder", "cone"):
        r = positive(spec["radius"], kind + " radius", where, name, line)
        length = positive(spec["length"], kind + " length", where, name, line)
        return Shape.cylinder(r, length) if kind == "cylinder" else Shape.cone(r, length)
    scale = spec.get("scale", [1.0, 1.0, 1.0])
    if not isinstance(scale, (list, tuple)):
        scale = [scale] * 3
    if len(scale) != 3:
        raise where.error("mesh scale must be a number or a list of 3 numbers, got %s" % show(scale), name, line)
    scale = [positive(v, "mesh scale", where, name, line, bound=MAX_SCALE, least=1e-9, unit="") for v in scale]
    if not isinstance(spec["file"], str) or not spec["file"]:
        raise where.error("mesh file must be a path, got %s" % show(spec["file"]), name, line)
    file = spec["file"][len("file://"):] if spec["file"].startswith("file://") else spec["file"]
    return load_mesh((folder / file).absolute(), scale, where, name, line)


def _parse_obstacles(items, where: Where, folder: Path) -> tuple[Obstacle, ...]:
    if items is None:
        return ()
    if not isinstance(items, list):
        raise where.error("'obstacles' must be a list, got %s" % show(items), line=line_of(items))
    named = []
    for i, item in enumerate(items):
        line = line_of(item)
        if not isinstance(item, dict):
            raise where.error("obstacle %d must be a mapping, got %s" % (i, show(item)), line=line)
        name = item.get("name", "obstacle_%d" % i)
        if not isinstance(name, str) or not name:
            raise where.error("obstacle %d: name must be a non-empty string, got %s" % (i, show(name)), line=line)
        extra = set(item) - _OBSTACLE_KEYS
        if extra:
            raise where.error("unknown key(s) %s (shape kinds: %s)" % (", ".join(map(key_text, extra)),
                                                                       ", ".join(_KINDS)), name, line)
        kinds = [k for k in _KINDS if k in item]
        if len(kinds) != 1:
            raise where.error("needs exactly one shape (%s), got %s" % (", ".join(_KINDS), kinds or "none"),
                              name, line)
        shape = _parse_shape(kinds[0], item[kinds[0]], where, name, line_of(item, kinds[0]) or line, folder)
        named.append((name, shape, _parse_pose(item.get("pose"), where, name, line_of(item, "pose") or line)))
    return unique_names(named, where)


def _parse_queries(items, where: Where, folder: Path) -> tuple[Query, ...]:
    if items is None:
        return ()
    if not isinstance(items, list):
        raise where.error("'queries' must be a list, got %s" % show(items), line=line_of(items))
    out, seen = [], set()
    for i, item in enumerate(items):
        line = line_of(item)
        if not isinstance(item, dict):
            raise where.error("query %d must be a mapping, got %s" % (i, show(item)), line=line)
        name = item.get("name", "query_%d" % i)
        if not isinstance(name, str) or not name:
            raise where.error("query %d: name must be a non-empty string, got %s" % (i, show(name)), line=line)
        head = "query '%s'" % name
        extra = set(item) - {"name", "robot", "start", "goal", "joints", "fixed"}
        if extra:
            raise where.error("%s: unknown key(s) %s" % (head, ", ".join(map(key_text, extra))), line=line)
        if name in seen:
            raise where.error("%s: the name is used twice" % head, line=line)
        seen.add(name)
        vals = {}
        for key in ("start", "goal"):
            v = item.get(key)
            kline = line_of(item, key) or line
            if not isinstance(v, list) or not v:
                raise where.error("%s: %s must be a non-empty list of joint values, got %s" % (head, key, show(v)),
                                  line=kline)
            vals[key] = tuple(to_float(x, "%s %s" % (head, key), where, line=kline,
                                       bound=MAX_JOINT_VALUE, unit="(rad or m)") for x in v)
        joints = item.get("joints")
        if joints is not None:
            if not isinstance(joints, list) or not all(isinstance(j, str) and j for j in joints):
                raise where.error("%s: joints must be a list of joint names, got %s" % (head, show(joints)),
                                  line=line_of(item, "joints") or line)
            joints = tuple(joints)
        fixed = item.get("fixed")
        if fixed is not None:
            fline = line_of(item, "fixed") or line
            if not isinstance(fixed, dict):
                raise where.error("%s: fixed must be a mapping joint: value, got %s" % (head, show(fixed)),
                                  line=fline)
            for k in fixed:
                if not isinstance(k, str) or not k:
                    raise where.error("%s: fixed: joint names must be strings, got %s" % (head, show(k)),
                                      line=fline)
            fixed = {k: to_float(v, "%s fixed %s" % (head, k), where, line=line_of(fixed, k) or fline,
                                 bound=MAX_JOINT_VALUE, unit="(rad or m)") for k, v in fixed.items()}
        robot = item.get("robot")
        if robot is not None:
            if not isinstance(robot, str) or not robot:
                raise where.error("%s: robot must be a path to a URDF, got %s" % (head, show(robot)),
                                  line=line_of(item, "robot") or line)
            robot = real_path(folder / robot)
            if not is_file(robot):
                log.warning("%s: %s: robot file %s does not exist", where.path, head, robot)
        problem = _query_problem(vals["start"], vals["goal"], joints, fixed)
        if problem:
            raise where.error("%s: %s" % (head, problem), line=line)
        out.append(Query(name, robot, vals["start"], vals["goal"], joints, fixed, source=where.path))
    return tuple(out)


def load_project_yaml(doc, where: Where, seen: tuple[Path, ...], load) -> Scene:
    """The scene of a project YAML document.

    seen : the real paths of the files that include this one (outermost first), for
        cycles and the depth bound
    load : ``load(path, seen) -> Scene``, the reader of an included file of any format
        (:func:`cspace_planner.scene_files.load_scene`'s own dispatch)
    """
    folder = where.path.parent
    extra = set(doc) - {"obstacles", "queries", "include"}
    if extra:
        raise where.error("unknown top-level key(s) %s (expected obstacles, queries, include)"
                          % ", ".join(map(key_text, extra)), line=line_of(doc))
    obstacles = list(_parse_obstacles(doc.get("obstacles"), where, folder))
    includes = doc.get("include")
    iline = line_of(doc, "include") or line_of(doc)
    if includes is None:
        includes = []
    if isinstance(includes, str):
        includes = [includes]
    if not isinstance(includes, list) or not all(isinstance(f, str) and f for f in includes):
        raise where.error("include: expected a file name or a list of file names, got %s" % show(includes),
                          line=iline)
    chain = tuple(seen) + (real_path(where.path),)
    files = [where.path]
    for name in includes:
        target = (folder / name).absolute()
        real = real_path(target)
        if real in chain:
            cycle = " -> ".join(str(p) for p in chain[chain.index(real):] + (real,))
            raise where.error("include: %s includes itself (%s)" % (name, cycle), line=iline)
        if len(chain) > MAX_INCLUDE_DEPTH:
            raise where.error("include: %s is nested more than %d files deep" % (name, MAX_INCLUDE_DEPTH),
                              line=iline)
        if not is_file(target):
            raise where.error("include: %s: scene file not found" % target, line=iline)
        other = load(target, chain)
        files.extend(other.files)
        taken = {ob.name for ob in obstacles}
        for ob in other.obstacles:
            if ob.name in taken:
                raise where.error("include: obstacle '%s' of %s is defined twice" % (ob.name, target), line=iline)
            taken.add(ob.name)
            obstacles.append(ob)
    return Scene(tuple(obstacles), _parse_queries(doc.get("queries"), where, folder), where.path, tuple(files))
