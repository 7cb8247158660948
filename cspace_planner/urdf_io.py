"""URDF input: strict parsing, the kinematic tree, mesh URIs and shapes.

Everything that touches files for the robot model lives here: the XML (checked
strictly first, so malformed files fail with a line number instead of being
"recovered" by a lenient parser), yourdfpy's model of it, ``package://`` and
``file://`` resolution, and mesh loading.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import RobotModelError
from .geometry import Shape, transform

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
        rot = np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                        [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])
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
                raise RobotModelError("%s: joint '%s' is defined twice (line %s)"
                                      % (path, j.name, lines.get(("joint", j.name))))
            self.joints[j.name] = self._joint_info(j, lines.get(("joint", j.name)))
        self.children = {name: [] for name in self.links}
        self.parent_joint = {}
        for j in self.joints.values():
            for end in (j.parent, j.child):
                if end not in self.links:
                    raise RobotModelError("%s: joint '%s' (line %s) refers to unknown link '%s'"
                                          % (path, j.name, j.line, end))
            if j.child in self.parent_joint:
                raise RobotModelError("%s: link '%s' has two parent joints ('%s' and '%s'); a URDF must be a tree"
                                      % (path, j.child, self.parent_joint[j.child], j.name))
            self.parent_joint[j.child] = j.name
            self.children[j.parent].append(j.name)
        roots = [name for name in self.links if name not in self.parent_joint]
        if len(roots) != 1:
            raise RobotModelError("%s: expected one root link, found %d (%s)"
                                  % (path, len(roots), ", ".join(roots) or "a cycle"))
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
            raise RobotModelError("%s: links not connected to the root '%s': %s"
                                  % (path, self.root, ", ".join(missing)))
        self.joint_order = [self.parent_joint[ln] for ln in self.link_order[1:]]
        self.movable_order = [j for j in self.joint_order if self.joints[j].type in MOVABLE]

    def _joint_info(self, j, line) -> JointInfo:
        path = self.path
        if j.type not in MOVABLE + ("fixed", "floating", "planar"):
            raise RobotModelError("%s: joint '%s' (line %s) has unknown type '%s'" % (path, j.name, line, j.type))
        origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)
        axis = np.array([1.0, 0.0, 0.0]) if j.axis is None else np.asarray(j.axis, dtype=float)
        if j.type in MOVABLE:
            norm = np.linalg.norm(axis)
            if not np.isfinite(norm) or norm < 1e-12:
                raise RobotModelError("%s: joint '%s' (line %s) has a zero axis" % (path, j.name, line))
            axis = axis / norm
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
                raise RobotModelError("%s: joint '%s' (line %s) is %s but has no <limit lower upper>"
                                      % (self.path, name, j.line, j.type))
            return 0.0, 0.0
        lo, hi = float(j.lower), float(j.upper)
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
            raise RobotModelError("%s: joint '%s' (line %s) has invalid limits [%g, %g]"
                                  % (self.path, name, j.line, lo, hi))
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


def _source_lines(path: Path, text: bytes) -> dict:
    """Parse strictly with lxml; {(tag, name): line}. Raise RobotModelError on malformed XML."""
    from lxml import etree

    try:
        root = etree.fromstring(text, parser=etree.XMLParser(remove_comments=True, recover=False))
    except etree.XMLSyntaxError as exc:
        line = exc.position[0] if exc.position else exc.lineno
        raise RobotModelError("%s: malformed XML at line %s: %s" % (path, line, exc.msg)) from None
    if root.tag != "robot":
        raise RobotModelError("%s: not a URDF (root element is <%s>, expected <robot>)" % (path, root.tag))
    lines = {}
    for tag in ("joint", "link"):
        for el in root.iter(tag):
            if el.getparent() is root:
                if el.get("name") is None:
                    raise RobotModelError("%s: <%s> at line %d has no name" % (path, tag, el.sourceline))
                lines[(tag, el.get("name"))] = el.sourceline
    for el in root.iter("joint"):
        if el.getparent() is root:
            for part in ("parent", "child"):
                sub = el.find(part)
                if sub is None or sub.get("link") is None:
                    raise RobotModelError("%s: joint '%s' (line %d) has no <%s link=...>"
                                          % (path, el.get("name"), el.sourceline, part))
    return lines


def read_urdf(urdf) -> UrdfModel:
    """Read and check a URDF file (no meshes loaded)."""
    import yourdfpy

    path = Path(urdf).expanduser()
    if not path.is_file():
        raise RobotModelError("%s: no such URDF file" % path)
    path = path.resolve()
    text = path.read_bytes()
    lines = _source_lines(path, text)
    try:
        urdf_obj = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False,
                                      build_collision_scene_graph=False, load_collision_meshes=False,
                                      filename_handler=lambda fname: fname)
    except Exception as exc:  # yourdfpy raises assorted errors for odd content
        raise RobotModelError("%s: cannot parse URDF: %s" % (path, exc)) from None
    return UrdfModel(path, urdf_obj.robot, lines)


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
            rest = uri[len("package://"):]
            pkg, _, rel = rest.partition("/")
            for base in self.package_paths + self.ros_paths:
                for cand in (base / pkg / rel, base / rel if base.name == pkg else None):
                    if cand is not None and cand.is_file():
                        return cand.resolve()
            for d in [self.urdf_dir, *self.urdf_dir.parents]:
                for cand in (d / rel if d.name == pkg else None, d / pkg / rel):
                    if cand is not None and cand.is_file():
                        return cand.resolve()
            return None
        if uri.startswith("file://"):
            p = Path(uri[len("file://"):])
        else:
            p = Path(uri)
        if not p.is_absolute():
            p = self.urdf_dir / p
        return p.resolve() if p.is_file() else None


def _scale3(scale) -> tuple[float, float, float]:
    if scale is None:
        return (1.0, 1.0, 1.0)
    s = np.broadcast_to(np.asarray(scale, dtype=float).reshape(-1), (3,))
    return tuple(float(v) for v in s)


def load_mesh_file(file: Path, scale, *, what: str) -> Shape:
    """A mesh Shape from a file (STL, OBJ, DAE, ... through trimesh), scale applied."""
    import trimesh

    try:
        mesh = trimesh.load(str(file), force="mesh")
    except Exception as exc:
        raise RobotModelError("%s: cannot read mesh %s: %s" % (what, file, exc)) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise RobotModelError("%s: mesh %s has no triangles" % (what, file))
    s = _scale3(scale)
    return Shape.mesh(np.asarray(mesh.vertices) * np.asarray(s), mesh.faces, source=str(file), scale=s)


def load_shape(geometry, resolver: MeshResolver, path: Path, link: str, role: str) -> Shape | None:
    """Shape of a yourdfpy Geometry (meshes loaded); None for an empty geometry."""
    what = "%s: link '%s' %s" % (path, link, role)
    if geometry is None:
        raise RobotModelError("%s has no <geometry>" % what)
    if geometry.box is not None:
        size = np.asarray(geometry.box.size, dtype=float)
        if size.shape != (3,) or np.any(~(size > 0)):
            raise RobotModelError("%s: box size must be 3 positive numbers, got %s" % (what, size))
        return Shape.box(size)
    if geometry.sphere is not None:
        r = geometry.sphere.radius
        if r is None or not r > 0:
            raise RobotModelError("%s: sphere radius must be positive, got %s" % (what, r))
        return Shape.sphere(r)
    if geometry.cylinder is not None:
        r, ln = geometry.cylinder.radius, geometry.cylinder.length
        if r is None or ln is None or not (r > 0 and ln > 0):
            raise RobotModelError("%s: cylinder radius and length must be positive, got %s, %s" % (what, r, ln))
        return Shape.cylinder(r, ln)
    if geometry.mesh is not None:
        uri = geometry.mesh.filename
        file = resolver.resolve(uri)
        if file is None:
            raise RobotModelError("%s: mesh '%s' not found (searched package paths, ROS_PACKAGE_PATH and "
                                  "the folders above the URDF)" % (what, uri))
        return load_mesh_file(file, geometry.mesh.scale, what=what)
    raise RobotModelError("%s has an empty or unsupported <geometry>" % what)


def load_visual(elem, resolver: MeshResolver, path: Path, link: str, link_frame: np.ndarray, model: UrdfModel):
    """A robot.Visual for a yourdfpy Visual; meshes are resolved but not loaded."""
    from .robot import Visual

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
        return Visual(link, None, pose, rgba, mesh_file=file, scale=_scale3(g.mesh.scale))
    shape = load_shape(g, resolver, path, link, "visual")
    return Visual(link, shape, pose, rgba)
