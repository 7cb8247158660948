"""Reading a scene file of any format: the project's YAML (:mod:`cspace_planner.model.scene`),
MoveIt ``.scene`` text and MoveIt PlanningScene YAML (:mod:`cspace_planner.io.scene_moveit`).

``load_scene`` chooses the format by extension and content; a project YAML's
``include:`` files are read through it again, so they may be of any format.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import SceneError
from ..model.scene import Scene, key_text, show
from . import scene_moveit
from .scene_parse import Where, is_file, line_of, parse_yaml
from .scene_yaml import load_project_yaml


def _looks_like_scene_text(text: str) -> bool:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return len(lines) >= 1 and lines[-1] == "." and (len(lines) == 2 or any(ln.startswith("*") for ln in lines))


def load_scene(path: str | os.PathLike) -> Scene:
    """Load a scene file; the format is chosen by extension and content.

    A ``.scene`` file (or a file with another extension than ``.yaml``/``.yml`` whose
    text looks like one) is read as a MoveIt ``.scene`` text file; any other file as
    YAML: the project's format when it has an ``obstacles:``, ``queries:`` or
    ``include:`` key, else a MoveIt PlanningScene (``collision_objects:``).

    Parameters
    ----------
    path : str or os.PathLike
        The project's YAML (``obstacles:``, ``queries:``, ``include:``), a MoveIt
        ``.scene`` text file, or a MoveIt PlanningScene YAML (``world:
        collision_objects:``, as MotionBenchMaker writes it). Relative mesh and robot
        paths are taken relative to the file's folder. A project YAML may ``include:``
        other scene files (any of the three formats, nested up to MAX_INCLUDE_DEPTH
        files deep) whose obstacles it adds to its own, so queries can be written for
        a MoveIt scene.

    Returns
    -------
    Scene
        ``obstacles`` (each a Shape with a (4, 4) float pose of its frame in the world
        frame, m; the world frame is the URDF root link's), ``queries`` (named start /
        goal joint values, rad or m; empty for the MoveIt formats) and ``source`` (the
        absolute path of the file).

    Raises
    ------
    SceneError
        Naming the file (and the line, obstacle or query and field where the format
        has them): ``path`` is not a path, is missing, is not a file, cannot be read
        as UTF-8 text or holds NUL bytes; the YAML is malformed or not a mapping, or
        has neither ``obstacles:`` nor ``collision_objects:``; an unknown key; a number
        that is not finite or out of its sane range (MAX_SIZE, MAX_POSITION, ...); a
        degenerate shape or quaternion; a mesh file that is missing or unreadable; two
        obstacles or queries of the same name (included files too); an ``include:``
        that is missing, includes itself, or nests too deep; a query whose start, goal,
        joints and fixed values do not fit together. A query's robot file that does
        not exist is only logged (warning).

    Examples
    --------
    >>> from cspace_planner import load_scene
    >>> from cspace_planner.io.bundled import data_dir
    >>> scene = load_scene(data_dir("scenes") / "planar_maze.yaml")
    >>> len(scene.obstacles), scene.obstacles[0].name, scene.obstacles[0].shape.kind.value
    (8, 'wall_east', 'box')
    >>> scene.obstacles[0].pose.shape
    (4, 4)
    >>> query = scene.query("2r_south_to_west")
    >>> query.robot.name, len(query.start)
    ('planar_2r.urdf', 2)

    A MoveIt ``.scene`` text file holds obstacles only:

    >>> moveit = load_scene(data_dir("scenes") / "tabletop.scene")
    >>> len(moveit.obstacles), moveit.queries
    (11, ())
    >>> load_scene(data_dir("scenes") / "missing.yaml")
    Traceback (most recent call last):
    ...
    cspace_planner.errors.SceneError: .../missing.yaml: scene file not found
    """
    return _load_scene_file(path, ())


def _load_scene_file(path, seen: tuple[Path, ...]) -> Scene:
    """load_scene of ``path``, included by the files ``seen`` (their real paths, outermost first)."""
    try:
        path = Path(path).absolute()
    except (TypeError, ValueError, OSError) as exc:
        raise SceneError("scene file %s: not a path: %s" % (show(path), exc)) from None
    where = Where(path)
    if not is_file(path):
        try:
            exists = path.exists()
        except (OSError, ValueError):
            exists = False
        raise where.error("not a file" if exists else "scene file not found")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise where.error("cannot read scene file: %s" % exc) from None
    if "\x00" in text:
        raise where.error("not a text file (it holds NUL bytes)")
    ext = path.suffix.lower()
    if ext == ".scene" or (ext not in (".yaml", ".yml") and _looks_like_scene_text(text)):
        return Scene(scene_moveit.parse_scene_text(text, where), (), path)
    doc = parse_yaml(text, where)
    if not isinstance(doc, dict):
        raise where.error(
            "expected a YAML mapping with 'obstacles:' (or MoveIt 'world: collision_objects:'), "
            "got %s" % ("an empty file" if doc is None else type(doc).__name__)
        )
    if "obstacles" in doc or "queries" in doc or "include" in doc:
        return load_project_yaml(doc, where, seen, _load_scene_file)
    objects = scene_moveit.find_collision_objects(doc)
    if objects is None:
        raise where.error(
            "no 'obstacles:' and no MoveIt 'collision_objects:' found (top-level keys: %s)"
            % ", ".join(map(key_text, doc)),
            line=line_of(doc),
        )
    return Scene(scene_moveit.parse_collision_objects(objects, doc, where), (), path)
