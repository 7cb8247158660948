"""Parsers for the scene formats MoveIt users already have.

1. ``.scene`` text, as ``PlanningScene::saveGeometryToStream`` writes it (MoveIt 1
   and 2). Line 1 is the scene name; each object starts with ``* name``; the
   file ends with a line ``.``. Per object, the newer format has the object
   pose (``x y z`` and ``qx qy qz qw``), the shape count, per shape its text
   (``geometric_shapes::saveAsText``: ``box`` + ``sx sy sz``, ``sphere`` + ``r``,
   ``cylinder``/``cone`` + ``radius length``, ``mesh`` + ``nv nt`` + vertices +
   triangles), the shape pose relative to the object, and a colour ``r g b a``;
   then the subframe count and per subframe a name and a pose. The older format
   has no object pose and no subframes; it is told apart, as MoveIt does, by
   the line after the first ``*``: one token (a shape count) or several (a pose).
2. PlanningScene YAML (``moveit_msgs/PlanningScene``, as MotionBenchMaker and
   robowflex write it): ``world: collision_objects:`` with ``id``, ``header``,
   optional object ``pose``, ``primitives`` (``shape_msgs/SolidPrimitive``:
   type 1..4 or its name; box ``[x, y, z]``, sphere ``[radius]``, cylinder and
   cone ``[height, radius]``) with ``primitive_poses``, ``meshes``
   (``shape_msgs/Mesh``, or robowflex's ``resource`` + ``dimensions``) with
   ``mesh_poses``, and ``operation``. Points and quaternions may be mappings
   (``{x, y, z, w}``) or lists (``[x, y, z, w]``).

Shape poses are composed with the object pose; every frame id is taken as the
world frame (the URDF root link). Every number is checked as it is read, within
the ranges of :mod:`cspace_planner.model.scene` (positions within MAX_POSITION m,
dimensions and a mesh's reach within MAX_SIZE m, quaternion components within
MAX_QUAT and not zero, scales within MAX_SCALE), with the file, line and object.
"""

from __future__ import annotations

import logging
import re
from typing import NamedTuple

import numpy as np

from ..model.geometry import Shape, invert, transform
from ..model.scene import MAX_COUNT, MAX_POSITION, MAX_QUAT, MAX_SCALE, MAX_SIZE, Obstacle, show
from .scene_parse import (
    Where,
    inline_mesh,
    line_of,
    load_mesh,
    positive,
    quat_matrix,
    to_float,
    to_vector,
    unique_names,
)

_DIGITS = re.compile(r"[0-9]{1,18}")  # ASCII digits only: str.isdigit() also takes '²', which int() refuses


def _small_int(text: str) -> int | None:
    """The value of a plain non-negative integer token ('12', ' 3 '), or None."""
    text = text.strip()
    return int(text) if _DIGITS.fullmatch(text) else None


log = logging.getLogger(__name__)


# -- .scene text ------------------------------------------------------------------


class _Item(NamedTuple):
    """One item of a ``.scene`` file: ``kind`` is TOKEN (``value`` a whitespace-separated
    token), OBJECT (a ``* name`` line, ``value`` the name), END (the ``.`` line) or EOF (past
    the last line); ``line`` is 1-based."""

    kind: str
    value: str | None
    line: int


TOKEN, OBJECT, END, EOF = "tok", "obj", "end", "eof"


class _Tokens:
    """Cursor over the items of a ``.scene`` file."""

    def __init__(self, items: list[_Item], where: Where, last_line: int):
        self.items, self.i, self.where, self.last_line = items, 0, where, last_line

    def peek(self) -> _Item:
        return self.items[self.i] if self.i < len(self.items) else _Item(EOF, None, self.last_line)

    def token(self, what: str, obstacle: str) -> tuple[str, int]:
        kind, value, line = self.peek()
        if kind != TOKEN:
            found = {OBJECT: "the next object '* %s'" % value, END: "the end marker '.'", EOF: "the end of the file"}[
                kind
            ]
            raise self.where.error("expected %s, found %s" % (what, found), obstacle, line)
        self.i += 1
        return value, line

    def number(self, what: str, obstacle: str, bound=None, unit="") -> float:
        tok, line = self.token(what, obstacle)
        return to_float(tok, what, self.where, obstacle, line, bound=bound, unit=unit)

    def positive(self, what: str, obstacle: str) -> float:
        tok, line = self.token(what, obstacle)
        return positive(tok, what, self.where, obstacle, line)

    def count(self, what: str, obstacle: str, most: int = MAX_COUNT) -> int:
        tok, line = self.token(what, obstacle)
        value = _small_int(tok)
        if value is None or value > most:
            raise self.where.error(
                "%s must be an integer from 0 to %d, got %s" % (what, most, show(tok)), obstacle, line
            )
        return value

    def pose(self, what: str, obstacle: str) -> np.ndarray:
        line = self.peek().line
        xyz = [self.number(what + " position", obstacle, MAX_POSITION, "m") for _ in range(3)]
        q = [self.number(what + " quaternion", obstacle, MAX_QUAT) for _ in range(4)]
        return transform(quat_matrix(np.array(q), self.where, obstacle, line), xyz)


def _text_shape(tokens: _Tokens, obstacle: str) -> Shape:
    where = tokens.where
    kind, line = tokens.token("a shape type (box, sphere, cylinder, cone, mesh)", obstacle)
    if kind == "box":
        return Shape.box([tokens.positive("box size", obstacle) for _ in range(3)])
    if kind == "sphere":
        return Shape.sphere(tokens.positive("sphere radius", obstacle))
    if kind in ("cylinder", "cone"):  # saveAsText writes radius, then length
        r = tokens.positive(kind + " radius", obstacle)
        length = tokens.positive(kind + " length", obstacle)
        return Shape.cylinder(r, length) if kind == "cylinder" else Shape.cone(r, length)
    if kind == "mesh":
        nv = tokens.count("mesh vertex count", obstacle)
        nt = tokens.count("mesh triangle count", obstacle)
        v = [tokens.number("mesh vertex coordinate", obstacle, MAX_SIZE, "m") for _ in range(3 * nv)]
        t = [tokens.count("mesh triangle vertex index", obstacle) for _ in range(3 * nt)]
        return inline_mesh(v, t, where, obstacle, line)
    if kind in ("plane", "octree"):
        raise where.error("%s shapes are not supported (only bounded shapes can be obstacles)" % kind, obstacle, line)
    raise where.error("unknown shape type %s (expected box, sphere, cylinder, cone, mesh)" % show(kind), obstacle, line)


def parse_scene_text(text: str, where: Where) -> tuple[Obstacle, ...]:
    """Obstacles of a MoveIt ``.scene`` text file (either format version)."""
    lines = text.splitlines()
    if not lines or not lines[0].strip() or lines[0].lstrip().startswith("*"):
        raise where.error("the first line must be the scene name", line=1)
    items = []
    for no, raw in enumerate(lines[1:], start=2):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("*"):
            items.append(_Item(OBJECT, s[1:].strip(), no))
        elif s == ".":
            items.append(_Item(END, None, no))
        else:
            items.extend(_Item(TOKEN, tok, no) for tok in s.split())
    # MoveIt's own test: after the first '*' line, a pose line has spaces, a shape count has none
    new_format = False
    for k, item in enumerate(items):
        if item.kind == OBJECT:
            nxt = items[k + 1] if k + 1 < len(items) else None
            new_format = (
                nxt is not None
                and nxt.kind == TOKEN
                and sum(1 for it in items if it.kind == TOKEN and it.line == nxt.line) > 1
            )
            break
    tokens = _Tokens(items, where, len(lines))
    objects: dict[str, list[tuple[Shape, np.ndarray]]] = {}
    while True:
        kind, value, line = tokens.peek()
        if kind == END:
            break
        if kind == EOF:
            raise where.error("the file ends before the closing '.' line", line=line)
        if kind == TOKEN:
            raise where.error("expected '* <object name>' or '.', found %s" % show(value), line=line)
        tokens.i += 1
        name = value
        if not name:
            raise where.error("an object line '*' has no name", line=line)
        obj_pose = tokens.pose("object pose", name) if new_format else np.eye(4)
        shapes = []
        for _ in range(tokens.count("shape count", name)):
            shape = _text_shape(tokens, name)
            shape_pose = tokens.pose("shape pose", name)
            for _ in range(4):
                tokens.number("colour (r g b a)", name)
            shapes.append((shape, obj_pose @ shape_pose))
        if new_format:
            for _ in range(tokens.count("subframe count", name)):
                tokens.token("subframe name", name)
                tokens.pose("subframe pose", name)
        if shapes:
            if name in objects:
                log.warning("%s: object '%s' appears twice; the later one replaces the earlier", where.path, name)
            objects[name] = shapes
    return unique_names(_flatten(objects), where)


def _flatten(objects: dict[str, list[tuple[Shape, np.ndarray]]]):
    """(name, shape, pose) triples: ``id`` for one shape, ``id_<i>`` for several."""
    out = []
    for oid, shapes in objects.items():
        for i, (shape, pose) in enumerate(shapes):
            out.append((oid if len(shapes) == 1 else "%s_%d" % (oid, i), shape, pose))
    return out


# -- PlanningScene YAML -------------------------------------------------------------

_PRIMITIVES = {1: "box", 2: "sphere", 3: "cylinder", 4: "cone", 5: "prism"}
# indices into a SolidPrimitive's dimensions (shape_msgs: BOX_X, BOX_Y, BOX_Z = 0, 1, 2; SPHERE_RADIUS = 0;
# CYLINDER_HEIGHT = CONE_HEIGHT = 0, CYLINDER_RADIUS = CONE_RADIUS = 1)
_SPHERE_RADIUS, _HEIGHT, _RADIUS = 0, 0, 1
_OPERATIONS = {0: "add", 1: "remove", 2: "append", 3: "move"}


def find_collision_objects(doc: dict):
    """The ``collision_objects`` list of a PlanningScene YAML document, or None if there is none."""
    for node in (doc, doc.get("scene"), doc.get("planning_scene")):
        if not isinstance(node, dict):
            continue
        if "collision_objects" in node:
            return node["collision_objects"] or []
        world = node.get("world")
        if isinstance(world, dict):
            return world.get("collision_objects") or []
        if "world" in node and world is None:
            return []
    return None


def _xyz(value, keys, what, where, obstacle, line, bound, unit="m") -> np.ndarray:
    """(len(keys),) float from a mapping ``{x: .., y: ..}`` or a list, each within +-bound."""
    if isinstance(value, dict):
        line = line_of(value) or line
        missing = [k for k in keys if k not in value]
        if missing:
            raise where.error("%s lacks %s" % (what, ", ".join(missing)), obstacle, line)
        value = [value[k] for k in keys]
    return to_vector(value, len(keys), what, where, obstacle, line, bound=bound, unit=unit)


def _pose_msg(value, where: Where, obstacle, line) -> np.ndarray:
    """(4, 4) transform of a geometry_msgs/Pose (mapping or list form); None → identity."""
    if value is None:
        return np.eye(4)
    line = line_of(value) or line
    if not isinstance(value, dict):
        raise where.error(
            "a pose must be a mapping with position and orientation, got %s" % show(value), obstacle, line
        )
    pos = value.get("position")
    xyz = np.zeros(3) if pos is None else _xyz(pos, "xyz", "pose position", where, obstacle, line, MAX_POSITION)
    ori = value.get("orientation")
    if ori is None:
        return transform(None, xyz)
    q = _xyz(ori, "xyzw", "pose orientation", where, obstacle, line, MAX_QUAT, "")
    if not np.any(q):  # MoveIt takes an all-zero quaternion (an unset message) as identity
        log.warning("%s: obstacle '%s': empty quaternion taken as identity", where.path, obstacle)
        return transform(None, xyz)
    return transform(quat_matrix(q, where, obstacle, line), xyz)


def _primitive(spec, where: Where, obstacle, line) -> Shape:
    line = line_of(spec) or line
    if not isinstance(spec, dict):
        raise where.error("a primitive must be a mapping with type and dimensions", obstacle, line)
    raw = spec.get("type")
    kind = _enum_name(raw, _PRIMITIVES)
    if kind == "prism":
        raise where.error("PRISM primitives are not supported", obstacle, line)
    need = {"box": 3, "sphere": 1, "cylinder": 2, "cone": 2}.get(kind)
    if need is None:
        raise where.error(
            "unknown primitive type %s (expected 1=BOX, 2=SPHERE, 3=CYLINDER, 4=CONE)" % show(raw), obstacle, line
        )
    dims = spec.get("dimensions")
    if not isinstance(dims, (list, tuple)) or len(dims) < need:
        raise where.error("%s needs %d dimensions, got %s" % (kind, need, show(dims)), obstacle, line)
    if len(dims) > need:
        log.warning(
            "%s:%s: obstacle '%s': %s has %d dimensions; extra ones ignored",
            where.path,
            line,
            obstacle,
            kind,
            len(dims),
        )
    d = [positive(v, "%s dimension" % kind, where, obstacle, line) for v in dims[:need]]
    if kind == "box":
        return Shape.box(d)
    if kind == "sphere":
        return Shape.sphere(d[_SPHERE_RADIUS])
    if kind == "cylinder":
        return Shape.cylinder(d[_RADIUS], d[_HEIGHT])
    return Shape.cone(d[_RADIUS], d[_HEIGHT])


def _mesh_msg(spec, where: Where, obstacle, line) -> Shape:
    line = line_of(spec) or line
    if not isinstance(spec, dict):
        raise where.error("a mesh must be a mapping with triangles and vertices", obstacle, line)
    if "resource" in spec:  # robowflex: a mesh file and a scale
        res = spec["resource"]
        if not isinstance(res, str) or not res:
            raise where.error("mesh resource must be a file path, got %s" % show(res), obstacle, line)
        if res.startswith("package://"):
            raise where.error(
                "cannot resolve %s (ROS packages are not available); give a file path" % res, obstacle, line
            )
        res = res[len("file://") :] if res.startswith("file://") else res
        scale = spec.get("dimensions", [1, 1, 1])
        if not isinstance(scale, (list, tuple)) or len(scale) != 3:
            raise where.error(
                "mesh dimensions (scale) must be a list of 3 numbers, got %s" % show(scale), obstacle, line
            )
        scale = [
            positive(v, "mesh dimensions (scale)", where, obstacle, line, bound=MAX_SCALE, least=1e-9, unit="")
            for v in scale
        ]
        return load_mesh((where.path.parent / res).absolute(), scale, where, obstacle, line)
    tris = spec.get("triangles")
    verts = spec.get("vertices")
    if not isinstance(tris, list) or not isinstance(verts, list):
        raise where.error("a mesh needs lists 'triangles' and 'vertices'", obstacle, line)
    v = [_xyz(p, "xyz", "mesh vertex", where, obstacle, line, MAX_SIZE) for p in verts]
    t = []
    for tri in tris:
        idx = tri.get("vertex_indices") if isinstance(tri, dict) else tri
        tline = line_of(tri) or line
        if not isinstance(idx, (list, tuple)) or len(idx) != 3:
            raise where.error(
                "mesh triangle vertex_indices must be a list of 3 integers, got %s" % show(idx), obstacle, tline
            )
        tri_idx = []
        for i in idx:
            value = (
                i
                if isinstance(i, int) and not isinstance(i, bool)
                else int(i)
                if isinstance(i, float) and i.is_integer()
                else _small_int(i)
                if isinstance(i, str)
                else None
            )
            if value is None or not 0 <= value < len(v):
                raise where.error(
                    "mesh triangle vertex index must be an integer in 0..%d, got %s" % (len(v) - 1, show(i)),
                    obstacle,
                    tline,
                )
            tri_idx.append(value)
        t.append(tri_idx)
    return inline_mesh(v, t, where, obstacle, line)


def _enum_name(value, names: dict) -> str | None:
    """The lower-case name a MoveIt enum field gives, as its number (an int, or a string of
    ASCII digits) looked up in ``names``, or as a name; None for any other value."""
    if isinstance(value, str):
        number = _small_int(value)
        return names.get(number) if number is not None else value.strip().lower()
    if isinstance(value, int) and not isinstance(value, bool):
        return names.get(value)
    return None


def _operation(value, where, obstacle, line) -> str:
    if value is None:
        return "add"
    op = _enum_name(value, _OPERATIONS)
    if op in _OPERATIONS.values():
        return op
    raise where.error("unknown operation %s (expected ADD=0, REMOVE=1, APPEND=2, MOVE=3)" % show(value), obstacle, line)


def _object_shapes(co, oid, where, line):
    shapes = []
    for key, pose_key, build in (("primitives", "primitive_poses", _primitive), ("meshes", "mesh_poses", _mesh_msg)):
        specs = co.get(key) or []
        poses = co.get(pose_key) or []
        if not isinstance(specs, list) or not isinstance(poses, list):
            raise where.error("%s and %s must be lists" % (key, pose_key), oid, line)
        if len(specs) != len(poses):
            raise where.error("%d %s but %d %s" % (len(specs), key, len(poses), pose_key), oid, line)
        for spec, pose in zip(specs, poses):
            shapes.append((build(spec, where, oid, line), _pose_msg(pose, where, oid, line)))
    if co.get("planes"):
        raise where.error("planes are not supported (only bounded shapes can be obstacles)", oid, line)
    return shapes


class _WorldObject(NamedTuple):
    """A collision object of the world so far: its pose and its shapes with their world poses."""

    pose: np.ndarray  # (4, 4) the object's pose
    shapes: list[tuple[Shape, np.ndarray]]  # (shape, (4, 4) world pose)


def parse_collision_objects(objects, doc: dict, where: Where) -> tuple[Obstacle, ...]:
    """Obstacles of a list of ``moveit_msgs/CollisionObject`` mappings, applying their operations."""
    if not isinstance(objects, list):
        raise where.error("collision_objects must be a list, got %s" % show(objects), line=line_of(objects))
    state = (doc.get("robot_state") or {}) if isinstance(doc.get("robot_state"), dict) else {}
    if state.get("attached_collision_objects"):
        log.warning("%s: attached collision objects are ignored (only world objects are obstacles)", where.path)
    world: dict[str, _WorldObject] = {}  # by object id
    frames = set()
    for i, co in enumerate(objects):
        line = line_of(co)
        if not isinstance(co, dict):
            raise where.error("collision object %d must be a mapping, got %s" % (i, show(co)), line=line)
        oid = co.get("id")
        if oid is not None and (isinstance(oid, bool) or not isinstance(oid, (str, int))):
            raise where.error("collision object %d: id must be a string, got %s" % (i, show(oid)), line=line)
        oid = str(oid) if oid not in (None, "") else "object_%d" % i
        op = _operation(co.get("operation"), where, oid, line)
        header = co.get("header") if isinstance(co.get("header"), dict) else {}
        frames.add(str(header.get("frame_id") or "world").lstrip("/"))
        pose = _pose_msg(co.get("pose"), where, oid, line)
        if op == "remove":
            log.warning(
                "%s:%s: REMOVE of object '%s' ignored%s",
                where.path,
                line,
                oid,
                " (and the earlier object of that id dropped)" if world.pop(oid, None) else "",
            )
            continue
        if op == "move":
            if oid not in world:
                log.warning("%s:%s: MOVE of unknown object '%s' ignored", where.path, line, oid)
                continue
            delta = pose @ invert(world[oid].pose)
            world[oid] = _WorldObject(pose, [(s, delta @ p) for s, p in world[oid].shapes])
            continue
        shapes = [(s, pose @ p) for s, p in _object_shapes(co, oid, where, line)]
        if op == "append" and oid in world:
            world[oid] = _WorldObject(world[oid].pose, world[oid].shapes + shapes)
        else:
            if oid in world:
                log.warning("%s:%s: object '%s' added twice; the later one replaces the earlier", where.path, line, oid)
            world[oid] = _WorldObject(pose, shapes)
    if len(frames) > 1:
        log.warning(
            "%s: objects are given in frames %s; all are taken as the world frame (the URDF root)",
            where.path,
            ", ".join(sorted(frames)),
        )
    return unique_names(_flatten({oid: ob.shapes for oid, ob in world.items() if ob.shapes}), where)


__all__ = ["parse_scene_text", "find_collision_objects", "parse_collision_objects"]
