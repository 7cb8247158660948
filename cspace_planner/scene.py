"""The scene: obstacles in the world frame, named planning queries, and their files.

This module owns the ``Scene`` value (obstacles + queries), the project's own
YAML scene format (load and save), and the choice of parser for a file. The
MoveIt formats (``.scene`` text and PlanningScene YAML) are parsed in
:mod:`cspace_planner.scene_moveit`; both share the small validation helpers
defined here.

The world frame is the frame of the URDF's root link. Every obstacle pose is
the ``(4, 4)`` transform of the shape's own frame in the world frame, metres.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from .errors import SceneError
from .geometry import (Shape, ShapeKind, matrix_to_rpy, pose_from_xyz_rpy, quaternion_to_matrix,
                       transform)

log = logging.getLogger(__name__)

__all__ = ["Obstacle", "Query", "Scene", "load_scene"]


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
        pose = np.array(self.pose, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise SceneError("obstacle '%s': pose must be a finite (4, 4) transform, got shape %s"
                             % (self.name, pose.shape))
        rot = pose[:3, :3]
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
            raise SceneError("obstacle '%s': pose rotation is not a proper rotation" % self.name)
        pose.flags.writeable = False
        object.__setattr__(self, "pose", pose)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned world bounds ``(lo, hi)``, each (3,) float, m."""
        return self.shape.aabb(self.pose)


def _query_problem(start, goal, joints, fixed) -> str | None:
    """Why start/goal/joints/fixed do not fit together, or None."""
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
    """

    obstacles: tuple[Obstacle, ...] = ()
    queries: tuple[Query, ...] = ()
    source: Path | None = None

    def __post_init__(self):
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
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


def to_float(value, what: str, where: Where, obstacle=None, line=None) -> float:
    """A finite float from a YAML/text value (numeric strings such as '1e-3' accepted)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise where.error("%s must be a number, got %r" % (what, value), obstacle, line)
    try:
        out = float(value)
    except ValueError:
        raise where.error("%s must be a number, got %r" % (what, value), obstacle, line) from None
    if not math.isfinite(out):
        raise where.error("%s must be finite, got %r" % (what, value), obstacle, line)
    return out


def to_vector(value, n: int, what: str, where: Where, obstacle=None, line=None) -> np.ndarray:
    """(n,) float from a list of n numbers."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise where.error("%s must be a list of %d numbers, got %r" % (what, n, value), obstacle, line)
    return np.array([to_float(v, what, where, obstacle, line) for v in value])


def positive(value, what: str, where: Where, obstacle=None, line=None) -> float:
    """A finite float > 0."""
    out = to_float(value, what, where, obstacle, line)
    if out <= 0.0:
        raise where.error("%s must be positive, got %r" % (what, value), obstacle, line)
    return out


def quat_matrix(q, where: Where, obstacle=None, line=None) -> np.ndarray:
    """(3, 3) rotation of a finite (4,) quaternion (x, y, z, w); warns when far from unit length."""
    n = float(np.linalg.norm(q))
    if n == 0.0:
        raise where.error("quaternion is zero", obstacle, line)
    if abs(n - 1.0) > 1e-3:
        log.warning("%s: obstacle '%s': quaternion %s has norm %.4g; normalised", where.path, obstacle,
                    list(q), n)
    return quaternion_to_matrix(q)


def load_mesh(file: Path, scale, where: Where, obstacle=None, line=None) -> Shape:
    """A mesh Shape from a file (STL/OBJ/DAE/... via trimesh), vertices scaled.

    file : absolute path; scale : (3,) float, each > 0
    """
    if not file.is_file():
        raise where.error("mesh file %s not found" % file, obstacle, line)
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - trimesh comes with yourdfpy
        raise where.error("reading mesh files needs the 'trimesh' package", obstacle, line) from exc
    try:
        mesh = trimesh.load(str(file), force="mesh")
    except Exception as exc:  # trimesh raises many kinds for bad files
        raise where.error("cannot read mesh file %s: %s" % (file, exc), obstacle, line) from exc
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    if faces.size == 0:
        raise where.error("mesh file %s has no triangles" % file, obstacle, line)
    scale = np.asarray(scale, dtype=float)
    return Shape.mesh(np.asarray(mesh.vertices) * scale, faces, source=str(file), scale=scale)


def inline_mesh(vertices, triangles, where: Where, obstacle=None, line=None) -> Shape:
    """A mesh Shape from (v, 3) vertices and (f, 3) vertex indices given in the file."""
    v = np.asarray(vertices, dtype=float).reshape(-1, 3)
    f = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if len(v) == 0 or len(f) == 0:
        raise where.error("mesh has no vertices or no triangles", obstacle, line)
    if f.min() < 0 or f.max() >= len(v):
        raise where.error("mesh triangle index out of range 0..%d" % (len(v) - 1), obstacle, line)
    return Shape.mesh(v, f)


def unique_names(named: list[tuple[str, Shape, np.ndarray]], where: Where) -> tuple[Obstacle, ...]:
    """Obstacles from (name, shape, pose) triples; SceneError on a repeated name."""
    seen: set[str] = set()
    out = []
    for name, shape, pose in named:
        if name in seen:
            raise where.error("the name is used twice", name)
        seen.add(name)
        out.append(Obstacle(name, shape, pose))
    return tuple(out)


class _LineDict(dict):
    """A YAML mapping that remembers its 1-based line."""

    line: int | None = None


class _LineLoader(yaml.SafeLoader):
    pass


def _construct_map(loader, node):
    data = _LineDict()
    data.line = node.start_mark.line + 1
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


def line_of(value) -> int | None:
    return getattr(value, "line", None)


# -- the project's YAML ---------------------------------------------------------

_KINDS = ("box", "sphere", "cylinder", "cone", "mesh")
_OBSTACLE_KEYS = {"name", "pose", *_KINDS}


def _parse_pose(value, where: Where, name: str, line) -> np.ndarray:
    if value is None:
        return np.eye(4)
    line = line_of(value) or line
    if not isinstance(value, dict):
        raise where.error("pose must be a mapping with xyz and rpy or quat, got %r" % (value,), name, line)
    extra = set(value) - {"xyz", "rpy", "quat"}
    if extra:
        raise where.error("unknown pose key(s) %s (expected xyz, rpy, quat)" % ", ".join(map(str, extra)),
                          name, line)
    if "rpy" in value and "quat" in value:
        raise where.error("pose gives both rpy and quat", name, line)
    xyz = to_vector(value.get("xyz", [0, 0, 0]), 3, "pose xyz", where, name, line)
    if "quat" in value:
        q = to_vector(value["quat"], 4, "pose quat [x, y, z, w]", where, name, line)
        return transform(quat_matrix(q, where, name, line), xyz)
    rpy = to_vector(value.get("rpy", [0, 0, 0]), 3, "pose rpy", where, name, line)
    return pose_from_xyz_rpy(xyz, rpy)


def _parse_shape(kind: str, spec, where: Where, name: str, line, folder: Path) -> Shape:
    line = line_of(spec) or line
    if not isinstance(spec, dict):
        raise where.error("%s must be a mapping of its dimensions, got %r" % (kind, spec), name, line)
    allowed = {"box": {"size"}, "sphere": {"radius"}, "cylinder": {"radius", "length"},
               "cone": {"radius", "length"}, "mesh": {"file", "scale"}}[kind]
    extra = set(spec) - allowed
    missing = allowed - set(spec) - {"scale"}
    if extra or missing:
        raise where.error("%s needs %s%s" % (kind, ", ".join(sorted(allowed)),
                                             " (unknown: %s)" % ", ".join(map(str, extra)) if extra else
                                             " (missing: %s)" % ", ".join(sorted(missing))), name, line)
    if kind == "box":
        size = to_vector(spec["size"], 3, "box size", where, name, line)
        if np.any(size <= 0):
            raise where.error("box size must be positive, got %s" % list(size), name, line)
        return Shape.box(size)
    if kind == "sphere":
        return Shape.sphere(positive(spec["radius"], "sphere radius", where, name, line))
    if kind in ("cylinder", "cone"):
        r = positive(spec["radius"], kind + " radius", where, name, line)
        length = positive(spec["length"], kind + " length", where, name, line)
        return Shape.cylinder(r, length) if kind == "cylinder" else Shape.cone(r, length)
    scale = spec.get("scale", [1.0, 1.0, 1.0])
    if not isinstance(scale, (list, tuple)):
        scale = [scale] * 3
    scale = to_vector(scale, 3, "mesh scale", where, name, line)
    if np.any(scale <= 0):
        raise where.error("mesh scale must be positive, got %s" % list(scale), name, line)
    if not isinstance(spec["file"], str) or not spec["file"]:
        raise where.error("mesh file must be a path, got %r" % (spec["file"],), name, line)
    file = spec["file"][len("file://"):] if spec["file"].startswith("file://") else spec["file"]
    return load_mesh((folder / file).absolute(), scale, where, name, line)


def _parse_obstacles(items, where: Where, folder: Path) -> tuple[Obstacle, ...]:
    if items is None:
        return ()
    if not isinstance(items, list):
        raise where.error("'obstacles' must be a list", line=line_of(items))
    named = []
    for i, item in enumerate(items):
        line = line_of(item)
        if not isinstance(item, dict):
            raise where.error("obstacle %d must be a mapping, got %r" % (i, item), line=line)
        name = item.get("name", "obstacle_%d" % i)
        if not isinstance(name, str) or not name:
            raise where.error("obstacle %d: name must be a non-empty string, got %r" % (i, name), line=line)
        extra = set(item) - _OBSTACLE_KEYS
        if extra:
            raise where.error("unknown key(s) %s (shape kinds: %s)" % (", ".join(map(str, extra)),
                                                                       ", ".join(_KINDS)), name, line)
        kinds = [k for k in _KINDS if k in item]
        if len(kinds) != 1:
            raise where.error("needs exactly one shape (%s), got %s" % (", ".join(_KINDS), kinds or "none"),
                              name, line)
        shape = _parse_shape(kinds[0], item[kinds[0]], where, name, line, folder)
        named.append((name, shape, _parse_pose(item.get("pose"), where, name, line)))
    return unique_names(named, where)


def _parse_queries(items, where: Where, folder: Path) -> tuple[Query, ...]:
    if items is None:
        return ()
    if not isinstance(items, list):
        raise where.error("'queries' must be a list", line=line_of(items))
    out, seen = [], set()
    for i, item in enumerate(items):
        line = line_of(item)
        if not isinstance(item, dict):
            raise where.error("query %d must be a mapping" % i, line=line)
        name = item.get("name", "query_%d" % i)
        if not isinstance(name, str) or not name:
            raise where.error("query %d: name must be a non-empty string, got %r" % (i, name), line=line)
        head = "query '%s'" % name
        extra = set(item) - {"name", "robot", "start", "goal", "joints", "fixed"}
        if extra:
            raise where.error("%s: unknown key(s) %s" % (head, ", ".join(map(str, extra))), line=line)
        if name in seen:
            raise where.error("%s: the name is used twice" % head, line=line)
        seen.add(name)
        vals = {}
        for key in ("start", "goal"):
            v = item.get(key)
            if not isinstance(v, list) or not v:
                raise where.error("%s: %s must be a non-empty list of joint values" % (head, key), line=line)
            vals[key] = tuple(to_float(x, "%s %s" % (head, key), where, line=line) for x in v)
        joints = item.get("joints")
        if joints is not None:
            if not isinstance(joints, list) or not all(isinstance(j, str) for j in joints):
                raise where.error("%s: joints must be a list of joint names" % head, line=line)
            joints = tuple(joints)
        fixed = item.get("fixed")
        if fixed is not None:
            if not isinstance(fixed, dict):
                raise where.error("%s: fixed must be a mapping joint: value" % head, line=line)
            fixed = {str(k): to_float(v, "%s fixed %s" % (head, k), where, line=line) for k, v in fixed.items()}
        robot = item.get("robot")
        if robot is not None:
            if not isinstance(robot, str) or not robot:
                raise where.error("%s: robot must be a path to a URDF" % head, line=line)
            robot = (folder / robot).resolve()
            if not robot.is_file():
                log.warning("%s: %s: robot file %s does not exist", where.path, head, robot)
        problem = _query_problem(vals["start"], vals["goal"], joints, fixed)
        if problem:
            raise where.error("%s: %s" % (head, problem), line=line)
        out.append(Query(name, robot, vals["start"], vals["goal"], joints, fixed, source=where.path))
    return tuple(out)


def _load_project_yaml(doc, where: Where, seen=()) -> Scene:
    folder = where.path.parent
    extra = set(doc) - {"obstacles", "queries", "include"}
    if extra:
        raise where.error("unknown top-level key(s) %s (expected obstacles, queries, include)"
                          % ", ".join(map(str, extra)), line=line_of(doc))
    obstacles = list(_parse_obstacles(doc.get("obstacles"), where, folder))
    includes = doc.get("include") or []
    if isinstance(includes, str):
        includes = [includes]
    if not isinstance(includes, list) or not all(isinstance(f, str) for f in includes):
        raise where.error("include: expected a file name or a list of file names", line=line_of(doc))
    for name in includes:
        target = (folder / name).absolute()
        if target in seen or target == where.path:
            raise where.error("include: %s includes itself" % name, line=line_of(doc))
        other = load_scene(target, _seen=tuple(seen) + (where.path,))
        taken = {ob.name for ob in obstacles}
        for ob in other.obstacles:
            if ob.name in taken:
                raise where.error("include: obstacle '%s' of %s is defined twice" % (ob.name, target),
                                  line=line_of(doc))
            obstacles.append(ob)
    return Scene(tuple(obstacles), _parse_queries(doc.get("queries"), where, folder), where.path)


# -- choosing the format ----------------------------------------------------------

def _looks_like_scene_text(text: str) -> bool:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return len(lines) >= 1 and lines[-1] == "." and (len(lines) == 2 or any(ln.startswith("*") for ln in lines))


def load_scene(path, *, _seen=()) -> Scene:
    """Load a scene file; the format is chosen by extension and content.

    path : str or Path — the project's YAML (``obstacles:``), a MoveIt ``.scene``
        text file, or a MoveIt PlanningScene YAML (``world: collision_objects:``,
        as MotionBenchMaker writes it). Relative mesh and robot paths are taken
        relative to the file's folder. A project YAML may ``include:`` other scene
        files (any of the three formats) whose obstacles it adds to its own — so
        queries can be written for a MoveIt scene.

    Raises SceneError naming the file (and obstacle and line) for bad input.
    """
    from . import scene_moveit

    path = Path(path).absolute()
    where = Where(path)
    if not path.is_file():
        raise where.error("scene file not found" if not path.exists() else "not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise where.error("cannot read scene file: %s" % exc) from None
    ext = path.suffix.lower()
    if ext == ".scene" or (ext not in (".yaml", ".yml") and _looks_like_scene_text(text)):
        return Scene(scene_moveit.parse_scene_text(text, where), (), path)
    doc = parse_yaml(text, where)
    if not isinstance(doc, dict):
        raise where.error("expected a YAML mapping with 'obstacles:' (or MoveIt 'world: collision_objects:'), "
                          "got %s" % ("an empty file" if doc is None else type(doc).__name__))
    if "obstacles" in doc or "queries" in doc or "include" in doc:
        return _load_project_yaml(doc, where, _seen)
    objects = scene_moveit.find_collision_objects(doc)
    if objects is None:
        raise where.error("no 'obstacles:' and no MoveIt 'collision_objects:' found (top-level keys: %s)"
                          % ", ".join(map(str, doc)), line=line_of(doc))
    return Scene(scene_moveit.parse_collision_objects(objects, doc, where), (), path)
