"""URDF input: strict parsing, the kinematic tree, mesh URIs and shapes.

Everything that touches files for the robot model lives here: the XML (checked
strictly first, so malformed files fail with a line number instead of being
"recovered" by a lenient parser), yourdfpy's model of it, ``package://`` and
``file://`` resolution, and mesh loading.
"""

from __future__ import annotations

import io
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import RobotModelError
from ..model.geometry import MAX_ANGLE, MAX_LENGTH, MIN_LENGTH, Shape, Visual, shape_problem, transform
from .meshes import Merge, MeshFileError, MeshProblem, read_mesh_file

log = logging.getLogger(__name__)

MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass
class JointInfo:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) parent link → joint frame
    axis: np.ndarray  # (3,) unit, in the joint frame
    lower: float | None
    upper: float | None
    mimic: object  # yourdfpy Mimic or None
    line: int | None


def axis_motion(joint: JointInfo, value: float) -> np.ndarray:
    """(4, 4) motion of the child relative to the joint frame at ``value``."""
    if joint.type in ("revolute", "continuous"):
        x, y, z = joint.axis
        c, s = np.cos(value), np.sin(value)
        C = 1.0 - c
        rot = np.array(
            [
                [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
            ]
        )
        return transform(rot)
    if joint.type == "prismatic":
        return transform(xyz=joint.axis * value)
    return np.eye(4)


class UrdfModel:
    """The kinematic tree of a URDF, as parsed by yourdfpy, with source lines."""

    def __init__(self, path: Path, robot, lines: dict):
        self.path = path
        self.robot = robot
        self.links = {ln.name: ln for ln in robot.links}
        self.materials = {m.name: m for m in robot.materials if m.name}
        self.joints = {}
        for j in robot.joints:
            if j.name in self.joints:
                raise RobotModelError(
                    "%s: joint '%s' is defined twice (line %s)" % (path, j.name, lines.get(("joint", j.name)))
                )
            self.joints[j.name] = self._joint_info(j, lines.get(("joint", j.name)))
        self.children = {name: [] for name in self.links}
        self.parent_joint = {}
        for j in self.joints.values():
            for end in (j.parent, j.child):
                if end not in self.links:
                    raise RobotModelError(
                        "%s: joint '%s' (line %s) refers to unknown link '%s'" % (path, j.name, j.line, end)
                    )
            if j.child in self.parent_joint:
                raise RobotModelError(
                    "%s: link '%s' has two parent joints ('%s' and '%s'); a URDF must be a tree"
                    % (path, j.child, self.parent_joint[j.child], j.name)
                )
            self.parent_joint[j.child] = j.name
            self.children[j.parent].append(j.name)
        roots = [name for name in self.links if name not in self.parent_joint]
        if len(roots) != 1:
            raise RobotModelError(
                "%s: expected one root link, found %d (%s)" % (path, len(roots), ", ".join(roots) or "a cycle")
            )
        self.root = roots[0]
        # parents before children
        self.link_order = []
        stack = [self.root]
        while stack:
            link = stack.pop()
            self.link_order.append(link)
            stack.extend(self.joints[j].child for j in reversed(self.children[link]))
        if len(self.link_order) != len(self.links):
            missing = sorted(set(self.links) - set(self.link_order))
            for start in missing:  # unreachable links either form a cycle of joints or hang off one
                seen, link = [], start
                while link in self.parent_joint and link not in seen:
                    seen.append(link)
                    link = self.joints[self.parent_joint[link]].parent
                if link in seen:
                    loop = seen[seen.index(link) :]
                    raise RobotModelError(
                        "%s: joints %s form a cycle through links %s; a URDF must be a tree"
                        % (path, ", ".join("'%s'" % self.parent_joint[ln] for ln in loop), ", ".join(loop))
                    )
            raise RobotModelError(
                "%s: links not connected to the root '%s': %s" % (path, self.root, ", ".join(missing))
            )
        self.joint_order = [self.parent_joint[ln] for ln in self.link_order[1:]]
        self.movable_order = [j for j in self.joint_order if self.joints[j].type in MOVABLE]

    def _joint_info(self, j, line) -> JointInfo:
        path = self.path
        if j.type not in MOVABLE + ("fixed", "floating", "planar"):
            raise RobotModelError("%s: joint '%s' (line %s) has unknown type '%s'" % (path, j.name, line, j.type))
        origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)
        axis = np.array([1.0, 0.0, 0.0]) if j.axis is None else np.asarray(j.axis, dtype=float).reshape(-1)
        if origin.shape != (4, 4) or not np.all(np.isfinite(origin)):
            raise RobotModelError("%s: joint '%s' (line %s) has an invalid <origin>" % (path, j.name, line))
        if axis.shape != (3,) or not np.all(np.isfinite(axis)):
            raise RobotModelError(
                "%s: joint '%s' (line %s) <axis xyz> must be 3 finite numbers, got %s" % (path, j.name, line, axis)
            )
        if j.type in MOVABLE:
            big = np.abs(axis).max()
            norm = big * np.linalg.norm(axis / big) if big > 0 else 0.0  # no overflow for 1e308
            if not norm >= 1e-12:
                raise RobotModelError(
                    "%s: joint '%s' (line %s) has a zero <axis xyz=\"%s\">; a %s joint "
                    "needs a direction" % (path, j.name, line, " ".join("%g" % v for v in axis), j.type)
                )
            axis = (axis / big) / np.linalg.norm(axis / big)
        lower = upper = None
        if j.limit is not None:
            lower, upper = j.limit.lower, j.limit.upper
        return JointInfo(j.name, j.type, j.parent, j.child, origin, axis, lower, upper, j.mimic, line)

    def line_of_joint(self, name):
        return self.joints[name].line

    def limits(self, name) -> tuple[float, float]:
        """``(lower, upper)`` of a movable joint; continuous joints get [-pi, pi]."""
        j = self.joints[name]
        if j.type == "continuous":
            return -np.pi, np.pi
        if j.lower is None or j.upper is None:
            if j.type in ("revolute", "prismatic") and j.mimic is None:
                raise RobotModelError(
                    "%s: joint '%s' (line %s) is %s but has no <limit lower upper>" % (self.path, name, j.line, j.type)
                )
            return 0.0, 0.0
        lo, hi = float(j.lower), float(j.upper)
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
            raise RobotModelError(
                "%s: joint '%s' (line %s) has invalid limits [%g, %g]" % (self.path, name, j.line, lo, hi)
            )
        return lo, hi

    def path_to(self, link: str) -> list:
        """Joint names from the root to ``link``, in chain order."""
        out = []
        while link != self.root:
            j = self.parent_joint[link]
            out.append(j)
            link = self.joints[j].parent
        return out[::-1]

    def leaves_below(self, link: str) -> list:
        out, stack = [], [link]
        while stack:
            ln = stack.pop()
            kids = self.children[ln]
            if not kids:
                out.append(ln)
            stack.extend(self.joints[j].child for j in kids)
        return out

    def link_poses(self, values: dict) -> dict:
        """{link: (4, 4) world pose} for joint values ``values`` (missing joints: 0)."""
        poses = {self.root: np.eye(4)}
        for link in self.link_order[1:]:
            j = self.joints[self.parent_joint[link]]
            poses[link] = poses[j.parent] @ j.origin @ axis_motion(j, values.get(j.name, 0.0))
        return poses


# -- the numbers of the XML -------------------------------------------------------
#
# Every numeric attribute yourdfpy converts is checked here first, on the XML
# itself, so that a bad value is reported with its joint or link, element and
# line, and nothing non-finite or absurd reaches the model. Each rule is
# (attribute, counts, kind, required): counts are the allowed numbers of values;
# kind says which values are sane:
#   "length"  finite, |v| <= MAX_LENGTH (m)       "angle"  finite, |v| <= MAX_ANGLE (rad)
#   "size"    MIN_LENGTH <= v <= MAX_LENGTH (m)   "finite" finite
#   "scale"   finite and non-zero                 "number" any float (an attribute the
#                                                  planner never uses; only parsed)
# Lists split on whitespace, as yourdfpy does; box sizes and mesh scales on commas too.
_ORIGIN = {"origin": (("xyz", (3,), "length", False), ("rpy", (3,), "angle", False))}
_PARSED_ORIGIN = {"origin": (("xyz", (3,), "number", False), ("rpy", (3,), "number", False))}
_JOINT_RULES = dict(
    _ORIGIN,
    **{
        "axis": (("xyz", (3,), "finite", False),),
        "limit": (
            ("lower", (1,), "finite", False),
            ("upper", (1,), "finite", False),
            ("effort", (1,), "number", False),
            ("velocity", (1,), "number", False),
        ),
        "mimic": (("multiplier", (1,), "finite", False), ("offset", (1,), "finite", False)),
        "calibration": (("rising", (1,), "number", False), ("falling", (1,), "number", False)),
        "safety_controller": tuple(
            (a, (1,), "number", False) for a in ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity")
        ),
    },
)
_GEOMETRY_RULES = {
    "box": (("size", (3,), "size", True),),
    "cylinder": (("radius", (1,), "size", True), ("length", (1,), "size", True)),
    "sphere": (("radius", (1,), "size", True),),
    "mesh": (("scale", (1, 3), "scale", False),),
}
_COLOR_RULES = {"color": (("rgba", (4,), "finite", False),)}
_INERTIA = tuple((a, (1,), "number", False) for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))


def _check_attribute(el, attr, counts, kind, required, what) -> None:
    """Raise RobotModelError unless attribute ``attr`` of element ``el`` follows its rule."""
    raw = el.get(attr)
    where = "%s <%s %s> (line %d)" % (what, el.tag, attr, el.sourceline)
    if raw is None:
        if required:
            raise RobotModelError("%s: attribute is missing" % where)
        return
    text = raw.replace(",", " ") if el.tag in ("box", "mesh") else raw
    tokens = text.split()
    if kind == "scale" and not tokens:
        return  # yourdfpy reads an empty scale as none given
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        raise RobotModelError(
            "%s: %r is not %s" % (where, raw, "a number" if counts == (1,) else "a list of numbers")
        ) from None
    if len(values) not in counts:
        raise RobotModelError(
            "%s: expected %s number%s, got %d (%r)"
            % (where, " or ".join(map(str, counts)), "" if counts == (1,) else "s", len(values), raw)
        )
    if kind == "number":
        return
    v = np.array(values)
    if not np.all(np.isfinite(v)):
        raise RobotModelError("%s: %r has a non-finite value" % (where, raw))
    if kind == "length" and np.abs(v).max() > MAX_LENGTH:
        raise RobotModelError("%s: %r is beyond %g m" % (where, raw, MAX_LENGTH))
    if kind == "angle" and np.abs(v).max() > MAX_ANGLE:
        raise RobotModelError("%s: %r is beyond %g rad" % (where, raw, MAX_ANGLE))
    if kind == "size" and not np.all((v >= MIN_LENGTH) & (v <= MAX_LENGTH)):
        raise RobotModelError("%s: %r must be positive, from %g to %g m" % (where, raw, MIN_LENGTH, MAX_LENGTH))
    if kind == "scale" and not np.all(v != 0):
        raise RobotModelError("%s: %r has a zero factor (a mesh without volume)" % (where, raw))


def _check_rules(parent, rules, what) -> None:
    for tag, attrs in rules.items():
        for el in parent.findall(tag):
            for attr, counts, kind, required in attrs:
                _check_attribute(el, attr, counts, kind, required, what)


def _check_geometry(elem, what) -> None:
    """A <visual> or <collision>: its origin, and exactly one known shape with sane numbers."""
    _check_rules(elem, _ORIGIN, what)
    geom = elem.find("geometry")
    if geom is None:
        raise RobotModelError("%s (line %d) has no <geometry>" % (what, elem.sourceline))
    shapes = [c for c in geom if isinstance(c.tag, str)]
    if len(shapes) != 1:
        raise RobotModelError(
            "%s <geometry> (line %d) must hold exactly one of <box>, <cylinder>, <sphere>, "
            "<mesh>; it holds %s" % (what, geom.sourceline, ", ".join("<%s>" % c.tag for c in shapes) or "nothing")
        )
    shape = shapes[0]
    if shape.tag not in _GEOMETRY_RULES:
        raise RobotModelError(
            "%s <geometry> (line %d): unsupported shape <%s> (use <box>, <cylinder>, "
            "<sphere> or <mesh>)" % (what, geom.sourceline, shape.tag)
        )
    if shape.tag == "mesh" and not (shape.get("filename") or "").strip():
        raise RobotModelError("%s <mesh> (line %d) has no filename" % (what, shape.sourceline))
    _check_rules(geom, _GEOMETRY_RULES, what)
    for mat in elem.findall("material"):
        _check_rules(mat, _COLOR_RULES, "%s material" % what)


def _check_numbers(path: Path, root) -> None:
    """Check every numeric attribute of the URDF's joints, links and materials (see the rules above)."""
    for el in root:
        if not isinstance(el.tag, str):
            continue
        name = el.get("name")
        if el.tag == "joint":
            what = "%s: joint '%s'" % (path, name)
            _check_rules(el, _JOINT_RULES, what)
            jtype = el.get("type")
            if jtype is None:
                raise RobotModelError("%s (line %d) has no type" % (what, el.sourceline))
            if jtype in ("revolute", "prismatic"):
                limit = el.find("limit")
                if limit is not None and limit.get("lower") is not None and limit.get("upper") is not None:
                    lo, hi = float(limit.get("lower")), float(limit.get("upper"))
                    if lo > hi:
                        raise RobotModelError(
                            "%s <limit> (line %d): lower %g is above upper %g" % (what, limit.sourceline, lo, hi)
                        )
        elif el.tag == "link":
            what = "%s: link '%s'" % (path, name)
            for role in ("visual", "collision"):
                for elem in el.findall(role):
                    _check_geometry(elem, "%s %s" % (what, role))
            for inertial in el.findall("inertial"):
                _check_rules(
                    inertial,
                    dict(_PARSED_ORIGIN, mass=(("value", (1,), "number", False),), inertia=_INERTIA),
                    what + " inertial",
                )
        elif el.tag == "material":
            _check_rules(el, _COLOR_RULES, "%s: material '%s'" % (path, name))


def _source_lines(path: Path, text: bytes) -> dict:
    """Parse strictly with lxml and check the structure and numbers; {(tag, name): line}.

    Raise RobotModelError on malformed XML, a missing name or link reference, a
    link defined twice, or a number out of its sane range (see ``_check_numbers``).
    """
    from lxml import etree

    try:
        root = etree.fromstring(text, parser=etree.XMLParser(remove_comments=True, recover=False))
    except etree.XMLSyntaxError as exc:
        line = exc.position[0] if exc.position else exc.lineno
        raise RobotModelError("%s: malformed XML at line %s: %s" % (path, line, exc.msg)) from None
    if root.tag != "robot":
        raise RobotModelError("%s: not a URDF (root element is <%s>, expected <robot>)" % (path, root.tag))
    if root.get("name") is None:
        raise RobotModelError("%s: <robot> (line %d) has no name attribute" % (path, root.sourceline))
    lines = {}
    for tag in ("joint", "link"):
        for el in root.iter(tag):
            if el.getparent() is root:
                if el.get("name") is None:
                    raise RobotModelError("%s: <%s> at line %d has no name" % (path, tag, el.sourceline))
                if tag == "link" and (tag, el.get("name")) in lines:
                    raise RobotModelError(
                        "%s: link '%s' is defined twice (lines %d and %d)"
                        % (path, el.get("name"), lines[(tag, el.get("name"))], el.sourceline)
                    )
                lines.setdefault((tag, el.get("name")), el.sourceline)
    for el in root.iter("joint"):
        if el.getparent() is root:
            for part in ("parent", "child"):
                sub = el.find(part)
                if sub is None or sub.get("link") is None:
                    raise RobotModelError(
                        "%s: joint '%s' (line %d) has no <%s link=...>" % (path, el.get("name"), el.sourceline, part)
                    )
    _check_numbers(path, root)
    return lines


def _is_dir(path: Path) -> bool:
    try:
        return path.is_dir()
    except (OSError, ValueError):
        return False


def read_urdf(urdf) -> UrdfModel:
    """Read and check a URDF file (no meshes loaded)."""
    import yourdfpy

    try:
        path = Path(urdf).expanduser()
    except TypeError:
        raise RobotModelError("a URDF must be given as a path, got %r" % (urdf,)) from None
    if not is_file(path):
        raise RobotModelError(
            "%s: %s" % (path, "is a directory, not a URDF file" if _is_dir(path) else "no such URDF file")
        )
    path = path.resolve()
    try:
        text = path.read_bytes()
    except OSError as exc:
        raise RobotModelError("%s: cannot read URDF: %s" % (path, exc.strerror or exc)) from None
    lines = _source_lines(path, text)
    try:
        # the bytes checked above, not the file again (it may have changed since)
        urdf_obj = yourdfpy.URDF.load(
            io.BytesIO(text),
            build_scene_graph=False,
            load_meshes=False,
            build_collision_scene_graph=False,
            load_collision_meshes=False,
            filename_handler=lambda fname: fname,
        )
    except Exception as exc:  # yourdfpy raises assorted errors for odd content
        raise RobotModelError("%s: cannot parse URDF: %s: %s" % (path, type(exc).__name__, exc)) from None
    return UrdfModel(path, urdf_obj.robot, lines)


def is_file(path: Path) -> bool:
    """``path.is_file()``, False (not an exception) for a name the system refuses: too long,
    or holding a NUL byte."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


# -- meshes ---------------------------------------------------------------------


class MeshResolver:
    """Resolve mesh URIs: ``package://`` through ``package_paths``, then
    ``ROS_PACKAGE_PATH``, then upward from the URDF's folder; ``file://`` and plain
    paths relative to the URDF's folder. Never relative to the current directory."""

    def __init__(self, urdf_path: Path, package_paths=()):
        self.urdf_dir = Path(urdf_path).parent
        self.package_paths = [Path(p).expanduser() for p in package_paths]
        env = os.environ.get("ROS_PACKAGE_PATH", "")
        self.ros_paths = [Path(p) for p in env.split(os.pathsep) if p]

    def resolve(self, uri: str) -> Path | None:
        if uri.startswith("package://"):
            rest = uri[len("package://") :]
            pkg, _, rel = rest.partition("/")
            for base in self.package_paths + self.ros_paths:
                for cand in (base / pkg / rel, base / rel if base.name == pkg else None):
                    if cand is not None and is_file(cand):
                        return cand.resolve()
            for d in [self.urdf_dir, *self.urdf_dir.parents]:
                for cand in (d / rel if d.name == pkg else None, d / pkg / rel):
                    if cand is not None and is_file(cand):
                        return cand.resolve()
            return None
        if uri.startswith("file://"):
            p = Path(uri[len("file://") :])
        else:
            p = Path(uri)
        if not p.is_absolute():
            p = self.urdf_dir / p
        return p.resolve() if is_file(p) else None


def _scale3(scale, what: str = "mesh") -> tuple[float, float, float]:
    """A mesh scale as 3 finite non-zero factors (none given: 1 1 1)."""
    if scale is None:
        return (1.0, 1.0, 1.0)
    s = np.asarray(scale, dtype=float).reshape(-1)
    if s.shape not in ((1,), (3,)) or not np.all(np.isfinite(s) & (s != 0)):
        raise RobotModelError("%s: scale must be 1 or 3 finite non-zero numbers, got %s" % (what, scale))
    return tuple(float(v) for v in np.broadcast_to(s, (3,)))


def load_mesh_file(file: Path, scale, *, what: str) -> Shape:
    """A mesh Shape from a file (STL, OBJ, DAE, ... through trimesh), scale applied
    (:func:`cspace_planner.io.meshes.read_mesh_file`, each part merged as trimesh loads it).

    RobotModelError (naming ``what`` and the file) for a file trimesh cannot read
    as a mesh, a mesh without triangles, a bad scale, or scaled vertices that are
    not finite or reach beyond MAX_LENGTH.
    """
    s = _scale3(scale, what)
    try:
        shape = read_mesh_file(file, s, merge=Merge.PARTS)
    except MeshFileError as exc:
        if exc.reason is MeshProblem.NO_TRIANGLES:
            raise RobotModelError(
                "%s: mesh %s has no triangles (not a mesh file, or an empty one)" % (what, file)
            ) from None
        if exc.reason is MeshProblem.NON_FINITE:
            raise RobotModelError("%s: mesh %s has non-finite vertex coordinates" % (what, file)) from None
        raise RobotModelError("%s: cannot read mesh %s: %s" % (what, file, exc.detail)) from None
    problem = shape_problem(shape)
    if problem is None and not np.any(np.ptp(shape.vertices, axis=0) >= MIN_LENGTH):
        problem = "mesh is smaller than %g m on every axis" % MIN_LENGTH
    if problem is not None:
        raise RobotModelError("%s: mesh %s (scale %s): %s" % (what, file, " ".join("%g" % v for v in s), problem))
    return shape


def load_shape(geometry, resolver: MeshResolver, path: Path, link: str, role: str) -> Shape | None:
    """Shape of a yourdfpy Geometry (meshes loaded); None for an empty geometry."""
    what = "%s: link '%s' %s" % (path, link, role)
    if geometry is None:
        raise RobotModelError("%s has no <geometry>" % what)
    shape = None
    try:
        if geometry.box is not None:
            shape = Shape.box(np.asarray(geometry.box.size, dtype=float).reshape(-1))
        elif geometry.sphere is not None:
            shape = Shape.sphere(geometry.sphere.radius)
        elif geometry.cylinder is not None:
            shape = Shape.cylinder(geometry.cylinder.radius, geometry.cylinder.length)
    except (TypeError, ValueError) as exc:
        raise RobotModelError("%s: bad shape dimensions: %s" % (what, exc)) from None
    if shape is not None:
        problem = shape_problem(shape)
        if problem is not None:
            raise RobotModelError("%s: %s" % (what, problem))
        return shape
    if geometry.mesh is not None:
        uri = geometry.mesh.filename
        file = resolver.resolve(uri)
        if file is None:
            raise RobotModelError(
                "%s: mesh '%s' not found (searched package paths, ROS_PACKAGE_PATH and "
                "the folders above the URDF)" % (what, uri)
            )
        return load_mesh_file(file, geometry.mesh.scale, what=what)
    raise RobotModelError("%s has an empty or unsupported <geometry>" % what)


def load_visual(elem, resolver: MeshResolver, path: Path, link: str, link_frame: np.ndarray, model: UrdfModel):
    """A geometry.Visual for a yourdfpy Visual; meshes are resolved but not loaded."""
    origin = np.eye(4) if elem.origin is None else np.asarray(elem.origin, dtype=float)
    rgba = None
    mat = elem.material
    if mat is not None:
        if mat.color is None and mat.name in model.materials:
            mat = model.materials[mat.name]
        if mat.color is not None:
            rgba = tuple(float(v) for v in mat.color.rgba)
    pose = link_frame @ origin
    g = elem.geometry
    if g is not None and g.mesh is not None:
        file = resolver.resolve(g.mesh.filename)
        if file is None:
            raise RobotModelError("%s: link '%s' visual mesh '%s' not found" % (path, link, g.mesh.filename))
        return Visual(
            link,
            None,
            pose,
            rgba,
            mesh_file=file,
            scale=_scale3(g.mesh.scale, "%s: link '%s' visual mesh" % (path, link)),
        )
    shape = load_shape(g, resolver, path, link, "visual")
    return Visual(link, shape, pose, rgba)
