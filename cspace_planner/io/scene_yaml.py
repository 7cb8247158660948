"""The project's own YAML scene format: reading (``load_project_yaml``) and writing (``save_scene``).

A file lists ``obstacles`` (box, sphere, cylinder, cone, mesh, each with a pose) and
named ``queries``, and may ``include`` other scene files of any format;
:func:`cspace_planner.io.scene_files.load_scene` chooses the parser for a file.
"""

from __future__ import annotations

import logging
import os
import re
from pathlib import Path

import numpy as np
import yaml

from ..errors import SceneError
from ..model.geometry import MAX_JOINT_VALUE, Shape, ShapeKind, matrix_to_rpy, pose_from_xyz_rpy, transform
from ..model.scene import (
    MAX_INCLUDE_DEPTH,
    MAX_POSITION,
    MAX_QUAT,
    MAX_RPY,
    MAX_SCALE,
    Obstacle,
    Query,
    Scene,
    key_text,
    query_problem,
    show,
)
from .atomic import atomic_write
from .scene_parse import (
    Where,
    is_file,
    line_of,
    load_mesh,
    positive,
    quat_matrix,
    real_path,
    to_float,
    to_vector,
    unique_names,
)

log = logging.getLogger(__name__)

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
        raise where.error(
            "unknown pose key(s) %s (expected xyz, rpy, quat)" % ", ".join(map(key_text, extra)), name, line
        )
    if "rpy" in value and "quat" in value:
        raise where.error("pose gives both rpy and quat", name, line)
    xyz = to_vector(
        value.get("xyz", [0, 0, 0]),
        3,
        "pose xyz",
        where,
        name,
        line_of(value, "xyz") or line,
        bound=MAX_POSITION,
        unit="m",
    )
    if "quat" in value:
        qline = line_of(value, "quat") or line
        q = to_vector(value["quat"], 4, "pose quat [x, y, z, w]", where, name, qline, bound=MAX_QUAT)
        return transform(quat_matrix(q, where, name, qline), xyz)
    rpy = to_vector(
        value.get("rpy", [0, 0, 0]),
        3,
        "pose rpy",
        where,
        name,
        line_of(value, "rpy") or line,
        bound=MAX_RPY,
        unit="rad",
    )
    return pose_from_xyz_rpy(xyz, rpy)


def _parse_shape(kind: str, spec, where: Where, name: str, line, folder: Path) -> Shape:
    line = line_of(spec) or line
    if not isinstance(spec, dict):
        raise where.error("%s must be a mapping of its dimensions, got %s" % (kind, show(spec)), name, line)
    allowed = {
        "box": {"size"},
        "sphere": {"radius"},
        "cylinder": {"radius", "length"},
        "cone": {"radius", "length"},
        "mesh": {"file", "scale"},
    }[kind]
    extra = set(spec) - allowed
    missing = allowed - set(spec) - {"scale"}
    if extra or missing:
        raise where.error(
            "%s needs %s%s"
            % (
                kind,
                ", ".join(sorted(allowed)),
                " (unknown: %s)" % ", ".join(map(key_text, extra))
                if extra
                else " (missing: %s)" % ", ".join(sorted(missing)),
            ),
            name,
            line,
        )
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
    file = spec["file"][len("file://") :] if spec["file"].startswith("file://") else spec["file"]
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
            raise where.error(
                "unknown key(s) %s (shape kinds: %s)" % (", ".join(map(key_text, extra)), ", ".join(_KINDS)), name, line
            )
        kinds = [k for k in _KINDS if k in item]
        if len(kinds) != 1:
            raise where.error("needs exactly one shape (%s), got %s" % (", ".join(_KINDS), kinds or "none"), name, line)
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
                raise where.error(
                    "%s: %s must be a non-empty list of joint values, got %s" % (head, key, show(v)), line=kline
                )
            vals[key] = tuple(
                to_float(x, "%s %s" % (head, key), where, line=kline, bound=MAX_JOINT_VALUE, unit="(rad or m)")
                for x in v
            )
        joints = item.get("joints")
        if joints is not None:
            if not isinstance(joints, list) or not all(isinstance(j, str) and j for j in joints):
                raise where.error(
                    "%s: joints must be a list of joint names, got %s" % (head, show(joints)),
                    line=line_of(item, "joints") or line,
                )
            joints = tuple(joints)
        fixed = item.get("fixed")
        if fixed is not None:
            fline = line_of(item, "fixed") or line
            if not isinstance(fixed, dict):
                raise where.error("%s: fixed must be a mapping joint: value, got %s" % (head, show(fixed)), line=fline)
            for k in fixed:
                if not isinstance(k, str) or not k:
                    raise where.error("%s: fixed: joint names must be strings, got %s" % (head, show(k)), line=fline)
            fixed = {
                k: to_float(
                    v,
                    "%s fixed %s" % (head, k),
                    where,
                    line=line_of(fixed, k) or fline,
                    bound=MAX_JOINT_VALUE,
                    unit="(rad or m)",
                )
                for k, v in fixed.items()
            }
        robot = item.get("robot")
        if robot is not None:
            if not isinstance(robot, str) or not robot:
                raise where.error(
                    "%s: robot must be a path to a URDF, got %s" % (head, show(robot)),
                    line=line_of(item, "robot") or line,
                )
            robot = real_path(folder / robot)
            if not is_file(robot):
                log.warning("%s: %s: robot file %s does not exist", where.path, head, robot)
        problem = query_problem(vals["start"], vals["goal"], joints, fixed)
        if problem:
            raise where.error("%s: %s" % (head, problem), line=line)
        out.append(Query(name, robot, vals["start"], vals["goal"], joints, fixed, source=where.path))
    return tuple(out)


def load_project_yaml(doc, where: Where, seen: tuple[Path, ...], load) -> Scene:
    """The scene of a project YAML document.

    seen : the real paths of the files that include this one (outermost first), for
        cycles and the depth bound
    load : ``load(path, seen) -> Scene``, the reader of an included file of any format
        (:func:`cspace_planner.io.scene_files.load_scene`'s own dispatch)
    """
    folder = where.path.parent
    extra = set(doc) - {"obstacles", "queries", "include"}
    if extra:
        raise where.error(
            "unknown top-level key(s) %s (expected obstacles, queries, include)" % ", ".join(map(key_text, extra)),
            line=line_of(doc),
        )
    obstacles = list(_parse_obstacles(doc.get("obstacles"), where, folder))
    includes = doc.get("include")
    iline = line_of(doc, "include") or line_of(doc)
    if includes is None:
        includes = []
    if isinstance(includes, str):
        includes = [includes]
    if not isinstance(includes, list) or not all(isinstance(f, str) and f for f in includes):
        raise where.error("include: expected a file name or a list of file names, got %s" % show(includes), line=iline)
    chain = tuple(seen) + (real_path(where.path),)
    files = [where.path]
    for name in includes:
        target = (folder / name).absolute()
        real = real_path(target)
        if real in chain:
            cycle = " -> ".join(str(p) for p in chain[chain.index(real) :] + (real,))
            raise where.error("include: %s includes itself (%s)" % (name, cycle), line=iline)
        if len(chain) > MAX_INCLUDE_DEPTH:
            raise where.error("include: %s is nested more than %d files deep" % (name, MAX_INCLUDE_DEPTH), line=iline)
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


# -- writing ------------------------------------------------------------------


def save_scene(scene: Scene, path: str | os.PathLike) -> Path:
    """Write a scene as the project's YAML.

    Every obstacle is written with its shape and its pose (``xyz`` and fixed-axis ``rpy``),
    every query with its robot (relative to the file's folder), start, goal, joints and
    fixed values; :func:`cspace_planner.io.scene_files.load_scene` reads the file back.

    Parameters
    ----------
    scene : Scene
        The scene, of any format it was read from.
    path : str or os.PathLike
        The YAML file to write (replaced if it exists); its folder is created if missing.
        A mesh obstacle refers to its own mesh file, relative to this folder; a mesh
        without a file (inline in a MoveIt scene) is written beside the YAML as
        ``<stem>_<obstacle>.stl`` (STL stores float32: its vertices round to about 1e-7
        relative).

    Returns
    -------
    Path
        The absolute path of the file written.

    Raises
    ------
    SceneError
        Naming the file (and the obstacle): the folder cannot be created, or the YAML or a
        mesh file cannot be written.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from cspace_planner import load_scene
    >>> from cspace_planner.io.bundled import data_dir
    >>> from cspace_planner.io.scene_yaml import save_scene
    >>> scene = load_scene(data_dir("scenes") / "planar_maze.yaml")
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     saved = save_scene(scene, Path(tmp) / "maze_copy.yaml")
    ...     again = load_scene(saved)
    >>> saved.name, len(again.obstacles), [q.name for q in again.queries] == [q.name for q in scene.queries]
    ('maze_copy.yaml', 8, True)
    >>> again.query("2r_south_to_west").robot.name
    'planar_2r.urdf'
    """
    path = Path(path).absolute()
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SceneError("%s: cannot create the folder: %s" % (path, exc)) from exc
    obstacles = []
    for ob in scene.obstacles:
        entry: dict = {"name": ob.name}
        s = ob.shape
        if s.kind is ShapeKind.BOX:
            entry["box"] = {"size": [float(v) for v in s.size]}
        elif s.kind is ShapeKind.SPHERE:
            entry["sphere"] = {"radius": float(s.radius)}
        elif s.kind in (ShapeKind.CYLINDER, ShapeKind.CONE):
            entry[s.kind.value] = {"radius": float(s.radius), "length": float(s.length)}
        else:
            entry["mesh"] = _save_mesh(ob, path)
        entry["pose"] = {
            "xyz": [float(v) + 0.0 for v in ob.pose[:3, 3]],
            "rpy": [float(v) + 0.0 for v in matrix_to_rpy(ob.pose[:3, :3])],
        }
        obstacles.append(entry)
    doc: dict = {"obstacles": obstacles}
    if scene.queries:
        doc["queries"] = []
        for q in scene.queries:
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
        atomic_write(path, yaml.safe_dump(doc, sort_keys=False, default_flow_style=None).encode("utf-8"))
    except OSError as exc:
        raise SceneError("%s: cannot write scene: %s" % (path, exc)) from exc
    return path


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
        mesh = trimesh.Trimesh(vertices=s.vertices, faces=s.faces, process=False)
        atomic_write(stl, mesh.export(file_type="stl"))
    except OSError as exc:
        raise SceneError("%s: obstacle '%s': cannot write mesh %s: %s" % (path, ob.name, stl, exc)) from exc
    return {"file": stl.name}


def _relative(target: Path, folder: Path) -> str:
    try:
        return Path(os.path.relpath(target.absolute(), folder)).as_posix()
    except ValueError:  # another drive (Windows)
        return str(target.absolute())
