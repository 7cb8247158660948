"""meshcat building blocks shared by the replay views: shapes, materials, lines, tubes, labels.

Turns the project's :class:`~cspace_planner.model.geometry.Shape` into meshcat
geometry (meshcat's cylinder axis is +y where URDF's is +z: a correction
transform comes with every geometry), colours into materials, polylines into a
line plus a thin tube (a WebGL line is one pixel wide), and text into a flat
label. Only the viewer modules (:mod:`.replay`, :mod:`.scene`, :mod:`.cspace`) import
this module.
"""

from __future__ import annotations

import meshcat.geometry as mg
import numpy as np

from ..model.geometry import ShapeKind

# Rx(+90 deg): takes meshcat's +y cylinder axis onto +z
ROT_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


def rgb_hex(rgb) -> int:
    """0xRRGGBB of an (r, g, b[, a]) colour in [0, 1]."""
    r, g, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in tuple(rgb)[:3])
    return (r << 16) | (g << 8) | b


def material(rgba, **extra):
    """A lit (Phong) material; translucent ones do not write depth, so what is behind stays visible."""
    rgba = tuple(rgba)
    alpha = float(rgba[3]) if len(rgba) > 3 else 1.0
    if alpha < 1.0:
        extra.setdefault("depthWrite", False)
    return mg.MeshPhongMaterial(color=rgb_hex(rgba), opacity=alpha, **extra)


def translation(xyz) -> np.ndarray:
    """(4, 4) pure translation by (3,) xyz, m."""
    t = np.eye(4)
    t[:3, 3] = xyz
    return t


def shape_geometry(shape):
    """``(geometry, correction)`` for a Shape: draw the geometry at ``pose @ correction``."""
    k = shape.kind
    if k is ShapeKind.BOX:
        return mg.Box(list(shape.size)), np.eye(4)
    if k is ShapeKind.SPHERE:
        return mg.Sphere(shape.radius), np.eye(4)
    if k is ShapeKind.CYLINDER:
        return mg.Cylinder(shape.length, shape.radius), ROT_Y_TO_Z
    if k is ShapeKind.CONE:  # three.js puts radiusTop at +y: the apex, at +z after the correction
        return mg.Cylinder(shape.length, radiusTop=0.0, radiusBottom=shape.radius), ROT_Y_TO_Z
    return mg.TriangularMeshGeometry(shape.vertices, shape.faces), np.eye(4)


def colored_mesh(vertices, faces, colors, *, lit: bool = True, opacity: float = 1.0):
    """A meshcat Mesh with one colour per vertex (vertices, colors (V, 3); faces (F, 3) int)."""
    kind = mg.MeshLambertMaterial if lit else mg.MeshBasicMaterial
    extra = {"depthWrite": False} if opacity < 1.0 else {}
    mat = kind(color=0xFFFFFF, vertexColors=True, opacity=opacity, **extra)
    return mg.Mesh(mg.TriangularMeshGeometry(vertices, faces, color=colors), mat)


def polyline(node, points, rgb, radius: float, joined=None) -> None:
    """Draw (m, 3) points as ``node/line`` (meshcat LineSegments) and ``node/tube``.

    joined : (m - 1,) bool, optional — draw segment i only where True
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) < 2:
        return
    joined = np.ones(len(pts) - 1, bool) if joined is None else np.asarray(joined, dtype=bool)
    pairs = np.stack([pts[:-1][joined], pts[1:][joined]], axis=1).reshape(-1, 3)
    if len(pairs):
        node["line"].set_object(
            mg.LineSegments(mg.PointsGeometry(pairs.T.astype(np.float32)), mg.LineBasicMaterial(color=rgb_hex(rgb)))
        )
    verts, faces = tube(pts, radius, joined)
    if len(faces):
        node["tube"].set_object(mg.TriangularMeshGeometry(verts, faces), material(tuple(rgb)[:3] + (1.0,)))


def box_edges(lo, hi, rgb) -> mg.LineSegments:
    """The 12 edges of the box [lo, hi] ((3,) each; a flat box gives a rectangle twice)."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    edges = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]
    pts = np.array([c[i] for e in edges for i in e], dtype=np.float32)
    return mg.LineSegments(mg.PointsGeometry(pts.T), mg.LineBasicMaterial(color=rgb_hex(rgb)))


def floor_grid(lo, hi, z: float, rgb) -> mg.LineSegments:
    """A floor grid at height ``z`` covering [lo, hi] in x and y, m.

    The spacing is the 1-2-5 step giving 8 to 20 cells across the larger side;
    lines end inside the scene (headless SwiftShader drops lines that cross the
    camera's near plane, as meshcat's own 20 m grid does).
    """
    lo, hi = np.asarray(lo, dtype=float)[:2], np.asarray(hi, dtype=float)[:2]
    span = max(float(np.max(hi - lo)), 1e-3)
    steps = [m * 10.0**e for e in range(-3, 4) for m in (1.0, 2.0, 5.0)]
    step = next((s for s in steps if span / s <= 20.0), steps[-1])
    lo = np.floor(lo / step) * step
    hi = np.ceil(hi / step) * step
    xs = np.arange(lo[0], hi[0] + 0.5 * step, step)
    ys = np.arange(lo[1], hi[1] + 0.5 * step, step)
    seg = [((x, lo[1], z), (x, hi[1], z)) for x in xs] + [((lo[0], y, z), (hi[0], y, z)) for y in ys]
    pts = np.array(seg, dtype=np.float32).reshape(-1, 3)
    return mg.LineSegments(mg.PointsGeometry(pts.T), mg.LineBasicMaterial(color=rgb_hex(rgb)))


class _Plane(mg.Geometry):
    """three.js PlaneGeometry: width along x, height along y, facing +z."""

    def __init__(self, width: float, height: float):
        super().__init__()
        self.width, self.height = float(width), float(height)

    def lower(self, object_data):
        return {"uuid": self.uuid, "type": "PlaneGeometry", "width": self.width, "height": self.height}


def text_label(text: str, size: float, *, font_size: int = 36):
    """A square of edge ``size`` m, facing +z, with ``text`` written across its middle.

    Uses meshcat's ``_text`` texture (drawn on a 256 px canvas; long text shrinks to fit).
    """
    texture = mg.GenericTexture(
        {"type": "_text", "text": str(text), "font_size": int(font_size), "font_face": "sans-serif"}
    )
    mat = mg.MeshBasicMaterial(map=texture, transparent=True, alphaTest=0.05)
    return mg.Mesh(_Plane(size, size), mat)


def tube(points, radius: float, joined=None, sides: int = 8):
    """A thin open tube along a polyline, one prism per segment.

    points : (m, 3) float, m; radius : m; joined : (m - 1,) bool, optional — draw
    segment i (points i → i + 1) only where True
    Returns ``(vertices (V, 3), faces (F, 3))``; zero-length segments are skipped.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(p) < 2:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    a, b = p[:-1], p[1:]
    d = b - a
    length = np.linalg.norm(d, axis=1)
    keep = length > 1e-12
    if joined is not None:
        keep &= np.asarray(joined, dtype=bool)
    a, b, d, length = a[keep], b[keep], d[keep], length[keep]
    if not len(a):
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    d = d / length[:, None]
    ref = np.where(np.abs(d[:, [2]]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(d, ref)
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(d, u)
    ang = 2.0 * np.pi * np.arange(sides) / sides
    ring = radius * (np.cos(ang)[None, :, None] * u[:, None, :] + np.sin(ang)[None, :, None] * v[:, None, :])
    verts = np.concatenate([a[:, None, :] + ring, b[:, None, :] + ring], axis=1)  # (k, 2 sides, 3)
    s = np.arange(sides)
    t = (s + 1) % sides
    quad = np.stack([np.stack([s, t, sides + t], -1), np.stack([s, sides + t, sides + s], -1)], 1).reshape(-1, 3)
    faces = (2 * sides * np.arange(len(a)))[:, None, None] + quad[None]
    return verts.reshape(-1, 3), faces.reshape(-1, 3).astype(np.int64)
