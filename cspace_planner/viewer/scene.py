"""The 3-D scene of the browser replay: robot bodies, obstacles, tool trace, floor and camera.

Draws into any meshcat Visualizer (the serverless recorder or a live server):
every body's URDF visuals with their colours (mesh files read by io.meshes,
keeping the file's own material colours when the URDF gives none), or its
collision shapes in a default grey when it has no visual; the obstacles in
translucent red; the trace of the tool point as a line and a thin tube; a floor
grid sized to the scene; and a camera that frames it all. Used by
:mod:`cspace_planner.viewer.replay` only.
"""

from __future__ import annotations

import logging
from typing import NamedTuple

import meshcat.geometry as mg
import numpy as np

from ..io.meshes import read_mesh_colour_parts
from . import shapes as vs

log = logging.getLogger(__name__)

OBSTACLE_RGBA = (0.85, 0.18, 0.15, 0.55)
ROBOT_RGBA = (0.70, 0.72, 0.76, 1.0)  # bodies without a URDF colour
TRACE_RGB = (0.80, 0.10, 0.80)  # the tool point's trace and the C-space path
START_RGB = (0.15, 0.70, 0.25)
MARKER_RGB = (0.10, 0.10, 0.10)
BACKGROUND = ((0.97, 0.97, 0.98), (0.78, 0.81, 0.86))  # top, bottom
CAMERA_DIRECTION = np.array([1.0, -0.32, 0.8])  # from the scene centre towards the camera
CAMERA_FOV = 45.0  # deg, vertical field of view (meshcat's 75 deg distorts the edges)
CAMERA_ASPECT = 4.0 / 3.0  # width / height the framing assumes
FLOOR_RGB = (0.62, 0.64, 0.68)


# -- the robot and the obstacles ------------------------------------------------


def corners(lo, hi) -> np.ndarray:
    """(8, 3) corners of the box [lo, hi]."""
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _mesh_visual(vis, cache: dict):
    """[(meshcat object, (8, 3) corners in the mesh frame)] of a mesh visual, or None if unreadable.

    The URDF colour wins; else the file's own colours; else the default grey.
    """
    key = (str(vis.mesh_file), tuple(vis.scale))
    if key not in cache:
        try:
            cache[key] = read_mesh_colour_parts(vis.mesh_file, vis.scale)
        except Exception as exc:  # any reader failure: the body falls back to its collision shapes
            log.warning("visual mesh %s could not be read (%s); drawing collision shapes instead", vis.mesh_file, exc)
            cache[key] = None
    if cache[key] is None:
        return None
    out = []
    for v, f, rgb in cache[key]:
        if vis.rgba is not None:
            rgba = vis.rgba
        else:
            rgba = ROBOT_RGBA if rgb is None else tuple(rgb) + (1.0,)
        out.append((mg.Mesh(mg.TriangularMeshGeometry(v, f), vs.material(rgba)), corners(v.min(axis=0), v.max(axis=0))))
    return out


def _body_elements(body, cache):
    """[(meshcat object, pose (4, 4) in the body frame, corners (8, 3) in the body frame)]:
    the body's visuals, or its collision shapes in the default colour when it has none."""
    out = []
    for vis in body.visuals:
        if vis.shape is not None:
            geom, corr = vs.shape_geometry(vis.shape)
            obj = mg.Mesh(geom, vs.material(vis.rgba if vis.rgba is not None else ROBOT_RGBA))
            out.append((obj, vis.pose @ corr, corners(*vis.shape.aabb(vis.pose))))
            continue
        for obj, local in _mesh_visual(vis, cache) or ():
            out.append((obj, vis.pose, local @ vis.pose[:3, :3].T + vis.pose[:3, 3]))
    if out:
        return out
    for col in body.collisions:
        geom, corr = vs.shape_geometry(col.shape)
        obj = mg.Mesh(geom, vs.material(ROBOT_RGBA))
        out.append((obj, col.pose @ corr, corners(*col.shape.aabb(col.pose))))
    return out


def _node_name(text: str, used: set) -> str:
    """A meshcat path element for ``text`` ("/" and other odd characters replaced), unique in ``used``."""
    name = "".join(c if (c.isalnum() or c in "-_.") else "_" for c in str(text)) or "item"
    base, i = name, 1
    while name in used:
        i += 1
        name = "%s_%d" % (base, i)
    used.add(name)
    return name


# -- drawing ----------------------------------------------------------------------


class DrawnRobot(NamedTuple):
    """What :func:`draw_robot` returns."""

    names: list[str]  # the node name of every body, by body index (under ``vis["robot"]``)
    swept: np.ndarray  # (k, 3) world points the bodies sweep along the animation


def draw_robot(vis, chain, frames) -> DrawnRobot:
    """Set every body's geometry at ``frames`` (f, n + 1, 4, 4), the DH frames of the animation."""
    cache, used, names, swept = {}, set(), [], []
    step = max(1, len(frames) // 60)
    for body in chain.bodies:
        name = _node_name("%d_%s" % (body.index, body.name), used)
        names.append(name)
        node = vis["robot"][name]
        pts = []
        for i, (obj, pose, box) in enumerate(_body_elements(body, cache)):
            node["g%d" % i].set_object(obj)
            node["g%d" % i].set_transform(pose)
            pts.append(box)
        node.set_transform(frames[0, body.index])
        if pts:
            local = np.concatenate(pts)
            t = frames[::step, body.index]
            world = np.einsum("fij,pj->fpi", t[:, :3, :3], local) + t[:, None, :3, 3]
            swept.append(world.reshape(-1, 3))
    return DrawnRobot(names, np.concatenate(swept) if swept else frames[:, :, :3, 3].reshape(-1, 3))


def reach(chain) -> float:
    """An upper bound on the distance from F_0's origin to any point of the robot, m:
    the DH offsets and prismatic ranges of every joint plus the largest body."""
    t = chain.dh
    stroke = np.where(t.prismatic, np.abs(chain.upper - chain.lower), 0.0)
    links = float(np.sum(np.abs(t.a) + np.abs(t.d) + stroke))
    extent = 0.0
    for body in chain.bodies:
        shapes = [(v.shape, v.pose) for v in body.visuals if v.shape is not None]
        shapes += [(c.shape, c.pose) for c in body.collisions]
        for shape, pose in shapes:
            extent = max(extent, float(np.linalg.norm(pose[:3, 3])) + shape.bounding_radius())
    return links + extent


def draw_obstacles(vis, scene):
    """Draw the obstacles; returns [(lo, hi)] world bounds of each."""
    bounds, used = [], set()
    for ob in getattr(scene, "obstacles", ()) if scene is not None else ():
        geom, corr = vs.shape_geometry(ob.shape)
        node = vis["obstacles"][_node_name(ob.name, used)]
        node.set_object(geom, vs.material(OBSTACLE_RGBA))
        node.set_transform(np.asarray(ob.pose, dtype=float) @ corr)
        bounds.append(ob.shape.aabb(np.asarray(ob.pose, dtype=float)))
    return bounds


def draw_trace(vis, tool, size):
    """The tool point's path, (f, 3) world points ``tool``, with a green start and a goal dot;
    ``size`` (m) is the scene's extent, which sets the tube and dot radii."""
    vs.polyline(vis["trace"], tool, TRACE_RGB, 0.004 * size)
    vis["trace"]["start"].set_object(mg.Sphere(0.012 * size), vs.material(START_RGB + (1.0,)))
    vis["trace"]["start"].set_transform(vs.translation(tool[0]))
    vis["trace"]["goal"].set_object(mg.Sphere(0.012 * size), vs.material(TRACE_RGB + (1.0,)))
    vis["trace"]["goal"].set_transform(vs.translation(tool[-1]))


def camera_distance(
    points, centre, direction, *, fov: float = CAMERA_FOV, aspect: float = CAMERA_ASPECT, fill: float = 0.92
) -> float:
    """Distance from ``centre`` (3,) at which a camera looking back along ``direction`` (3,)
    (z up) sees every one of ``points`` (k, 3), using ``fill`` of the vertical ``fov`` (deg)
    and of the horizontal one (``aspect`` = width / height). m."""
    p = np.asarray(points, dtype=float).reshape(-1, 3) - np.asarray(centre, dtype=float)
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    right = np.cross(-d, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -d)
    tan_v = np.tan(np.radians(fov) / 2.0) * fill
    need = np.maximum(np.abs(p @ up) / tan_v, np.abs(p @ right) / (tan_v * aspect)) + p @ d
    return max(float(need.max()), 0.1)


class CameraTarget(NamedTuple):
    """Where a camera looks (:func:`camera_target`)."""

    centre: np.ndarray  # (3,) the point it looks at, m
    distance: float  # m from the centre, back along its direction


def camera_target(points, direction, *, rounds: int = 4, **kwargs) -> CameraTarget:
    """The centre and distance of a camera looking back along ``direction`` that sees all
    (k, 3) ``points`` with equal margins on opposite sides of the picture (perspective makes
    the near side of a box look larger than the far one). kwargs go to :func:`camera_distance`."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    right = np.cross(-d, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -d)
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    for _ in range(rounds):
        dist = camera_distance(p, centre, d, **kwargs)
        rel = p - (centre + dist * d)
        depth = -(rel @ d)
        x, y = (rel @ right) / depth, (rel @ up) / depth
        centre = centre + dist * (0.5 * (x.max() + x.min()) * right + 0.5 * (y.max() + y.min()) * up)
    return CameraTarget(centre, camera_distance(p, centre, d, **kwargs))


def frame_view(vis, points, size: float) -> None:
    """Fit the view to (k, 3) world ``points``: a floor grid under them, the content centred on
    the origin (the camera's orbit target) and the camera backed off to see all of them; a
    light background, meshcat's 20 m grid and axes off."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    floor = min(0.0, float(lo[2]))
    vis["floor"].set_object(vs.floor_grid(lo - 0.15 * size, hi + 0.15 * size, floor, FLOOR_RGB))
    d = CAMERA_DIRECTION / np.linalg.norm(CAMERA_DIRECTION)
    centre, distance = camera_target(points, d)
    vis.set_transform(vs.translation(-centre))
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    top, bottom = BACKGROUND
    vis["/Background"].set_property("top_color", list(top))
    vis["/Background"].set_property("bottom_color", list(bottom))
    pos = d * distance
    # the camera's parent is turned +90 deg about x (y up): world (x, y, z) -> (x, z, -y)
    camera = vis["/Cameras/default/rotated/<object>"]
    camera.set_property("fov", CAMERA_FOV)
    camera.set_property("position", [pos[0], pos[2], -pos[1]])
