"""Shapes and rigid transforms shared by the robot model and the scene.

Shapes are plain frozen dataclasses mirroring URDF / MoveIt primitives; every
shape is centred on its own frame (boxes, spheres) or along its local z axis
(cylinders, cones), as in URDF. Transforms are ``(4, 4)`` homogeneous matrices
in metres.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np

# The sane range of the numbers a model is made of. A robot or obstacle
# dimension, an offset between frames, or a mesh vertex beyond MAX_LENGTH metres
# is a unit mistake or garbage, and far beyond it the collision library
# overflows (python-fcl crashes on a 1e200 box); MAX_ANGLE bounds angles given
# in radians (URDF rpy), where sin and cos still keep full precision.
MAX_LENGTH = 1e3
MAX_ANGLE = 1e3
# Joint values (locked values, limits of active joints, query values) beyond this many
# rad or m are not a robot's: they only make cells absurdly wide or overflow later products.
MAX_JOINT_VALUE = 1e3
# An active joint whose range is narrower than this (rad or m) does not move: its
# cells would be narrower than the engine can resolve.
MIN_JOINT_RANGE = 1e-6
# The smallest dimension a robot's shape may have, m (a nanometre): below it the
# surface samples of a shape underflow.
MIN_LENGTH = 1e-9
# Frames derived from the model (DH frames, shape poses in them) may sit farther
# out than any input offset: the common normal of two nearly parallel joint axes
# is long. They stay finite and within this bound, far inside what FCL handles.
MAX_OFFSET = 1e9
# One full turn, rad: the period of a continuous joint.
TWO_PI = 2.0 * np.pi


class ShapeKind(Enum):
    BOX = "box"
    SPHERE = "sphere"
    CYLINDER = "cylinder"
    CONE = "cone"
    MESH = "mesh"


@dataclass(frozen=True, eq=False)
class Shape:
    """One primitive or mesh in its own frame.

    kind : ShapeKind
    size : (3,) float — full box extents, m (box only)
    radius, length : float — m (sphere: radius; cylinder and cone: radius and
        length along local z, centred on the origin; the cone's apex is at +z)
    vertices : (v, 3) float, faces : (f, 3) int — mesh only, already scaled
    source : str — where a mesh came from (file or URI), for messages and the viewer
    scale : (3,) float — the scale applied to ``source`` (mesh only)
    """

    kind: ShapeKind
    size: tuple[float, float, float] | None = None
    radius: float | None = None
    length: float | None = None
    vertices: np.ndarray | None = field(default=None, repr=False)
    faces: np.ndarray | None = field(default=None, repr=False)
    source: str | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)

    # -- constructors -----------------------------------------------------
    @classmethod
    def box(cls, size) -> Shape:
        return cls(ShapeKind.BOX, size=tuple(float(s) for s in size))

    @classmethod
    def sphere(cls, radius: float) -> Shape:
        return cls(ShapeKind.SPHERE, radius=float(radius))

    @classmethod
    def cylinder(cls, radius: float, length: float) -> Shape:
        return cls(ShapeKind.CYLINDER, radius=float(radius), length=float(length))

    @classmethod
    def cone(cls, radius: float, length: float) -> Shape:
        return cls(ShapeKind.CONE, radius=float(radius), length=float(length))

    @classmethod
    def mesh(cls, vertices, faces, *, source: str | None = None, scale=(1.0, 1.0, 1.0)) -> Shape:
        v = np.ascontiguousarray(vertices, dtype=float).reshape(-1, 3)
        f = np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 3)
        v.flags.writeable = False
        f.flags.writeable = False
        return cls(ShapeKind.MESH, vertices=v, faces=f, source=source, scale=tuple(float(s) for s in scale))

    # -- queries ----------------------------------------------------------
    def half_extents(self) -> np.ndarray:
        """(3,) float — half extents of the axis-aligned box of the shape in its frame."""
        k = self.kind
        if k is ShapeKind.BOX:
            return 0.5 * np.asarray(self.size)
        if k is ShapeKind.SPHERE:
            return np.full(3, self.radius)
        if k in (ShapeKind.CYLINDER, ShapeKind.CONE):
            return np.array([self.radius, self.radius, 0.5 * self.length])
        return np.abs(self.vertices).max(axis=0) if len(self.vertices) else np.zeros(3)

    def bounding_radius(self) -> float:
        """Radius of a ball about the shape's origin that holds the whole shape, m."""
        k = self.kind
        if k is ShapeKind.SPHERE:
            return float(self.radius)
        if k is ShapeKind.MESH:
            return float(np.linalg.norm(self.vertices, axis=1).max()) if len(self.vertices) else 0.0
        return float(np.linalg.norm(self.half_extents()))

    def aabb(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds ``(lo, hi)``, each (3,), of the shape placed at ``pose``."""
        if self.kind is ShapeKind.MESH:
            pts = self.vertices @ pose[:3, :3].T + pose[:3, 3]
            return pts.min(axis=0), pts.max(axis=0)
        if self.kind is ShapeKind.SPHERE:
            r = np.full(3, self.radius)
            return pose[:3, 3] - r, pose[:3, 3] + r
        if self.kind in (ShapeKind.CYLINDER, ShapeKind.CONE):
            # exact bounds of a disc of radius r about axis a: r * sqrt(1 - a_i^2)
            axis = pose[:3, 2]
            ext = self.radius * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0)) + 0.5 * self.length * np.abs(axis)
            return pose[:3, 3] - ext, pose[:3, 3] + ext
        ext = np.abs(pose[:3, :3]) @ self.half_extents()
        return pose[:3, 3] - ext, pose[:3, 3] + ext

    def digest(self) -> str:
        """Content hash of the shape (dimensions, and mesh data for meshes)."""
        h = hashlib.sha256(self.kind.value.encode())
        for v in (self.size, self.radius, self.length, self.scale):
            h.update(repr(v).encode())
        if self.kind is ShapeKind.MESH:
            h.update(np.ascontiguousarray(self.vertices, dtype="<f8").tobytes())
            h.update(np.ascontiguousarray(self.faces, dtype="<i8").tobytes())
        return h.hexdigest()

    def describe(self) -> str:
        k = self.kind
        if k is ShapeKind.BOX:
            return "box %.3gx%.3gx%.3g" % self.size
        if k is ShapeKind.SPHERE:
            return "sphere r=%.3g" % self.radius
        if k in (ShapeKind.CYLINDER, ShapeKind.CONE):
            return "%s r=%.3g l=%.3g" % (k.value, self.radius, self.length)
        return "mesh %s (%d faces)" % (self.source or "<inline>", len(self.faces))


def shape_problem(shape, max_length: float = MAX_LENGTH) -> str | None:
    """Why ``shape`` cannot be handed to a collision checker, or None when it can.

    Primitive dimensions must be finite, positive and at most ``max_length`` m; a
    mesh needs at least one triangle, finite vertices within ``max_length`` of its
    frame that do not all coincide, and face indices into its vertices.
    """
    k = shape.kind
    if k is ShapeKind.MESH:
        v, f = shape.vertices, shape.faces
        if v is None or f is None or len(f) == 0:
            return "mesh has no triangles"
        if not np.all(np.isfinite(v)):
            return "mesh has non-finite vertex coordinates"
        reach = float(np.abs(v).max())
        if reach > max_length:
            return "mesh reaches %.3g m from its frame (more than %g m)" % (reach, max_length)
        if f.min() < 0 or f.max() >= len(v):
            return "mesh faces index vertices out of range 0..%d" % (len(v) - 1)
        if not np.any(v.max(axis=0) > v.min(axis=0)):
            return "mesh has zero size (all its vertices coincide)"
        return None
    if k is ShapeKind.BOX:
        dims = {"size": shape.size}
    elif k is ShapeKind.SPHERE:
        dims = {"radius": shape.radius}
    else:
        dims = {"radius": shape.radius, "length": shape.length}
    for name, value in dims.items():
        try:
            vals = np.atleast_1d(np.asarray(np.nan if value is None else value, dtype=float))
        except (TypeError, ValueError):
            return "%s %s must be numbers, got %r" % (k.value, name, value)
        if k is ShapeKind.BOX and vals.shape != (3,):
            return "box size must be 3 numbers, got %s" % (value,)
        if not np.all((vals > 0) & (vals <= max_length)):
            return "%s %s must be positive and at most %g m, got %s" % (
                k.value,
                name,
                max_length,
                " ".join("%g" % x for x in vals.reshape(-1)),
            )
    return None


def pose_problem(pose) -> str | None:
    """Why ``pose`` is not a usable (4, 4) transform, or None: finite entries, a
    translation within MAX_OFFSET, and a 3x3 block with entries within [-1, 1] (up
    to rounding), as every rotation has."""
    t = np.asarray(pose, dtype=float)
    if t.shape != (4, 4):
        return "pose must be a (4, 4) matrix, got shape %s" % (t.shape,)
    if not np.all(np.isfinite(t)):
        return "pose has non-finite entries"
    if np.abs(t[:3, 3]).max() > MAX_OFFSET:
        return "pose translation %s is beyond %g m" % (t[:3, 3], MAX_OFFSET)
    if np.abs(t[:3, :3]).max() > 1.0 + 1e-6:
        return "pose rotation block is not a rotation"
    return None


def readonly(values, dtype=float) -> np.ndarray:
    """A read-only copy of ``values`` as an array of ``dtype``."""
    out = np.array(values, dtype=dtype)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class Visual:
    """One visual element of a body (for the viewer).

    link : str; shape : Shape or None (None for a mesh, which the viewer loads
    from ``mesh_file`` scaled by ``scale``); pose : (4, 4) in the body's DH frame;
    rgba : (4,) float in [0, 1] or None when the URDF gives no colour
    """

    link: str
    shape: Shape | None
    pose: np.ndarray
    rgba: tuple[float, float, float, float] | None = None
    mesh_file: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self):
        object.__setattr__(self, "pose", readonly(self.pose))


# -- transforms -------------------------------------------------------------


def rpy_to_matrix(rpy) -> np.ndarray:
    """(3, 3) rotation of fixed-axis roll-pitch-yaw (URDF): ``Rz(y) @ Ry(p) @ Rx(r)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(rot: np.ndarray) -> np.ndarray:
    """(3,) fixed-axis roll-pitch-yaw of a (3, 3) rotation (inverse of :func:`rpy_to_matrix`)."""
    sp = -rot[2, 0]
    if abs(sp) < 1.0 - 1e-12:
        return np.array([np.arctan2(rot[2, 1], rot[2, 2]), np.arcsin(sp), np.arctan2(rot[1, 0], rot[0, 0])])
    # gimbal lock: put everything into yaw
    p = np.pi / 2 if sp > 0 else -np.pi / 2
    return np.array([0.0, p, np.arctan2(-rot[0, 1], rot[1, 1])])


def quaternion_to_matrix(q_xyzw) -> np.ndarray:
    """(3, 3) rotation of a quaternion given as (x, y, z, w); normalised first."""
    x, y, z, w = (float(v) for v in q_xyzw)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if n == 0.0:
        raise ValueError("zero quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def transform(rot=None, xyz=None) -> np.ndarray:
    """(4, 4) homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    t = np.eye(4)
    if rot is not None:
        t[:3, :3] = rot
    if xyz is not None:
        t[:3, 3] = xyz
    return t


def pose_from_xyz_rpy(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 4) transform from URDF-style ``xyz`` (m) and ``rpy`` (rad)."""
    return transform(rpy_to_matrix(rpy), np.asarray(xyz, dtype=float))


def invert(t: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms, (..., 4, 4) → (..., 4, 4)."""
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rotation_angle(ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    """Angle of ``ra^T rb`` in rad, for (..., 3, 3) rotations; robust near 0 and pi."""
    rel = np.swapaxes(ra, -1, -2) @ rb
    # atan2(|axis*sin|, cos) from the skew and symmetric parts: accurate everywhere
    skew = np.stack(
        [rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0], rel[..., 1, 0] - rel[..., 0, 1]], axis=-1
    )
    s = 0.5 * np.linalg.norm(skew, axis=-1)
    c = 0.5 * (np.trace(rel, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(s, c)
