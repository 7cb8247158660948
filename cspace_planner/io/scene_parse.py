"""What every scene parser shares: the ``Where`` of an error, number and shape checks against
the sane ranges of :mod:`cspace_planner.model.scene`, mesh loading, and a YAML loader that
remembers line numbers.

Every number is checked where a file gives it (SceneError naming the file, the line where
the format has lines, the obstacle or query and the field); python-fcl crashes the process
on non-finite or huge values, so nothing else may reach it.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import yaml

from ..errors import SceneError
from ..model.geometry import Shape, quaternion_to_matrix
from ..model.scene import MAX_QUAT, MAX_SCALE, MAX_SIZE, MIN_QUAT_NORM, MIN_SIZE, Obstacle, obstacle_problem, show
from .meshes import Merge, MeshFileError, MeshProblem, read_mesh_file

log = logging.getLogger(__name__)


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


def to_vector(value, n: int, what: str, where: Where, obstacle=None, line=None, *, bound=None, unit="") -> np.ndarray:
    """(n,) float from a list of n numbers, each finite (and within +-bound when given)."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise where.error("%s must be a list of %d numbers, got %s" % (what, n, show(value)), obstacle, line)
    return np.array([to_float(v, what, where, obstacle, line, bound=bound, unit=unit) for v in value])


def positive(
    value, what: str, where: Where, obstacle=None, line=None, *, bound=MAX_SIZE, least=MIN_SIZE, unit="m"
) -> float:
    """A finite float in [least, bound] (a dimension: from MIN_SIZE to MAX_SIZE m unless told)."""
    out = to_float(value, what, where, obstacle, line)
    if not least <= out <= bound:
        raise where.error(
            "%s must be positive, from %g to %g%s, got %s"
            % (what, least, bound, " " + unit if unit else "", show(value)),
            obstacle,
            line,
        )
    return out


def quat_matrix(q, where: Where, obstacle=None, line=None) -> np.ndarray:
    """(3, 3) rotation of a finite (4,) quaternion (x, y, z, w); warns when far from unit length.

    Components beyond +-MAX_QUAT, or a norm below MIN_QUAT_NORM (no direction), are errors.
    """
    q = np.asarray(q, dtype=float)
    if not np.all(np.isfinite(q)) or np.abs(q).max() > MAX_QUAT:
        raise where.error(
            "quaternion components must be finite and within +-%g, got [%s]"
            % (MAX_QUAT, ", ".join("%.6g" % v for v in q)),
            obstacle,
            line,
        )
    n = float(np.linalg.norm(q))
    if n < MIN_QUAT_NORM:
        raise where.error(
            "quaternion is zero (norm %.3g, below %g), got [%s]" % (n, MIN_QUAT_NORM, ", ".join("%.6g" % v for v in q)),
            obstacle,
            line,
        )
    if abs(n - 1.0) > 1e-3:
        log.warning(
            "%s: obstacle '%s': quaternion [%s] has norm %.4g; normalised",
            where.path,
            obstacle,
            ", ".join("%.6g" % v for v in q),
            n,
        )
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
    (:func:`cspace_planner.io.meshes.read_mesh_file`: checked finite, then merged as one mesh).

    file : absolute path; scale : (3,) float, each in (0, MAX_SCALE]
    The scaled mesh must be a valid obstacle shape (:func:`obstacle_problem`).
    """
    scale = np.asarray(scale, dtype=float)
    if not np.all((scale >= 1e-9) & (scale <= MAX_SCALE)):
        raise where.error(
            "mesh scale must be positive, from 1e-09 to %g, got [%s]" % (MAX_SCALE, ", ".join("%g" % v for v in scale)),
            obstacle,
            line,
        )
    if not is_file(file):
        raise where.error("mesh file %s not found" % file, obstacle, line)
    try:
        shape = read_mesh_file(file, scale, merge=Merge.WHOLE)
    except MeshFileError as exc:
        problem = {
            MeshProblem.NON_FINITE: "has non-finite vertex coordinates",
            MeshProblem.NO_TRIANGLES: "has no triangles",
        }
        if exc.reason in problem:
            raise where.error("mesh file %s %s" % (file, problem[exc.reason]), obstacle, line) from None
        raise where.error("cannot read mesh file %s: %s" % (file, show(exc.detail)), obstacle, line) from None
    return checked_shape(
        shape, where, obstacle, line, "mesh file %s (scale [%s]): " % (file, ", ".join("%g" % v for v in scale))
    )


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
    """The safe loader (libyaml's when installed: faster, and it refuses nesting deeper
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
        raise where.error("YAML does not parse: %s" % problem, line=None if mark is None else mark.line + 1) from None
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
