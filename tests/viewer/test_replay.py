"""Tests of the browser replay: cspace_planner.viewer.replay and its helpers (viewer.scene,
viewer.cspace, viewer.shapes).

Without a browser: the page is self-contained; its decoded meshcat commands put the
robot where yourdfpy's forward kinematics says, loop the animation, and draw the
obstacles, the trace and the C-space view; the array geometry matches brute-force
references; errors, atomic saving and the live server behave. The C-space view of
a six-joint level tree (and of a four-joint dense map) is the projection onto the
first three joints: its drawn faces are those of the tree's dense levels, which equal
the dense map of the arm cut after link_3 and contain every configuration the exact
checker finds colliding for bodies 1-3; it is labelled a projection, and the command
line writes it. With headless chromium (``@pytest.mark.browser``): screenshots show the
robot, the obstacles, the trace and the C-space map, the robot moves and keeps looping,
and a six-joint page renders with no script error.
"""

from __future__ import annotations

import base64
import html
import logging
import os
import re
import shutil
import subprocess
import threading
import time
import urllib.request
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import umsgpack
from conftest import ROBOTS, SCENES

from cspace_planner.collision.exact import ExactChecker
from cspace_planner.engine.build import build_cspace
from cspace_planner.engine.cmap import CSpaceMap
from cspace_planner.engine.tree import LevelTree
from cspace_planner.engine.treefile import load_map
from cspace_planner.errors import CSpaceError
from cspace_planner.io.robot import load_robot
from cspace_planner.io.scene_files import load_scene
from cspace_planner.model.geometry import Shape, pose_from_xyz_rpy
from cspace_planner.viewer import cspace as vc
from cspace_planner.viewer import replay as viewer
from cspace_planner.viewer import scene as sc

# A 3-joint arm: base (grey box), link_1 (blue box + hub), link_2 with no visual
# (drawn from its collision box in the default grey), link_3 a green mesh visual.
ARM_URDF = """<?xml version="1.0"?>
<robot name="test_arm">
  <material name="grey"><color rgba="0.4 0.4 0.45 1"/></material>
  <material name="blue"><color rgba="0.1 0.25 0.95 1"/></material>
  <material name="green"><color rgba="0.1 0.8 0.2 1"/></material>
  <link name="base_link">
    <visual><origin xyz="0 0 0.05"/><geometry><box size="0.3 0.3 0.1"/></geometry>
      <material name="grey"/></visual>
    <collision><origin xyz="0 0 0.05"/><geometry><box size="0.3 0.3 0.1"/></geometry></collision>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/><child link="link_1"/>
    <origin xyz="0 0 0.15"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="1" velocity="1"/>
  </joint>
  <link name="link_1">
    <visual><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.07 0.07"/></geometry>
      <material name="blue"/></visual>
    <visual><geometry><cylinder radius="0.05" length="0.1"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.07 0.07"/></geometry></collision>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="1" velocity="1"/>
  </joint>
  <link name="link_2">
    <collision><origin xyz="0.17 0 0"/><geometry><box size="0.34 0.06 0.06"/></geometry></collision>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0.34 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="1" velocity="1"/>
  </joint>
  <link name="link_3">
    <visual><geometry><mesh filename="tool.obj" scale="2 1 1"/></geometry><material name="green"/></visual>
    <collision><origin xyz="0.1 0 0"/><geometry><box size="0.2 0.05 0.05"/></geometry></collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link_3"/><child link="tool0"/><origin xyz="0.2 0 0"/>
  </joint>
  <link name="tool0"/>
</robot>
"""

# a 0.1 x 0.05 x 0.05 box from x = 0 to 0.1 (scaled by 2 along x in the URDF)
TOOL_OBJ = (
    "\n".join(
        ["v %g %g %g" % (x, y, z) for x in (0, 0.1) for y in (-0.025, 0.025) for z in (-0.025, 0.025)]
        + [
            "f 1 2 4",
            "f 1 4 3",
            "f 5 7 8",
            "f 5 8 6",
            "f 1 5 6",
            "f 1 6 2",
            "f 3 4 8",
            "f 3 8 7",
            "f 1 3 7",
            "f 1 7 5",
            "f 2 6 8",
            "f 2 8 4",
        ]
    )
    + "\n"
)

PATH = np.array([[-1.3, 0.4, 0.3], [0.2, 1.0, -0.6], [1.2, -0.2, 0.5]])


class Ob:
    def __init__(self, name, shape, pose):
        self.name, self.shape, self.pose = name, shape, pose


class Scene:
    def __init__(self, obstacles):
        self.obstacles = obstacles


SCENE = Scene(
    [
        Ob("box", Shape.box([0.15, 0.15, 0.5]), pose_from_xyz_rpy([0.45, 0.5, 0.25])),
        Ob("ball", Shape.sphere(0.1), pose_from_xyz_rpy([-0.35, -0.45, 0.3])),
        Ob("post", Shape.cylinder(0.04, 0.6), pose_from_xyz_rpy([-0.2, 0.6, 0.3], [0.0, 0.4, 0.0])),
        Ob("cone", Shape.cone(0.08, 0.2), pose_from_xyz_rpy([0.6, -0.4, 0.1], [0.3, 0.0, 0.0])),
    ]
)


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    folder = tmp_path_factory.mktemp("arm")
    (folder / "tool.obj").write_text(TOOL_OBJ)
    (folder / "arm.urdf").write_text(ARM_URDF)
    return load_robot(folder / "arm.urdf")


def blob_map(chain, shape, levels=(1, 2, 3)):
    """A synthetic map: one ball of colliding cells per level, centred at different places."""
    axes = [np.linspace(chain.lower[k], chain.upper[k], n) for k, n in enumerate(shape)]
    grid = np.meshgrid(*axes, indexing="ij")
    level = np.zeros(shape, np.uint8)
    centres = [(1.2, -1.0, 0.0), (-1.4, 1.2, 1.0), (1.5, 1.5, -1.0)]
    for lev, c in zip(levels, centres):
        inside = sum((g - ci) ** 2 for g, ci in zip(grid, c)) < 0.5
        level[inside & (level == 0)] = lev
    names = chain.joint_names[: len(shape)]
    return CSpaceMap(level == 0, names, chain.lower[: len(shape)], chain.upper[: len(shape)], level=level)


# -- decoding a page ----------------------------------------------------------------


def page_commands(page: str) -> list[dict]:
    """The meshcat commands inlined in a replay page, decoded (independently of the recorder)."""
    block = re.search(r"var commands = \[(.*?)\];", page, re.S).group(1)
    return [umsgpack.unpackb(base64.b64decode(s)) for s in re.findall(r'"([A-Za-z0-9+/=]+)"', block)]


def matrix(values) -> np.ndarray:
    return np.asarray(values, dtype=float).reshape(4, 4).T  # three.js matrices are column-major


def by_path(cmds, kind):
    out = {}
    for c in cmds:
        if c["type"] == kind:
            out.setdefault(c["path"], []).append(c)
    return out


def quat_matrix(x, y, z, w) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@pytest.fixture(scope="module")
def page(arm):
    return viewer.replay_html(arm, SCENE, PATH, title="test arm")


# -- the page, without a browser -----------------------------------------------------


def test_page_is_self_contained(page):
    assert page.lstrip().startswith("<!DOCTYPE html>")
    assert not re.search(r"<script[^>]*\bsrc\s*=", page, re.I)
    assert not re.search(r"<link\b", page, re.I)
    assert not re.search(r"""\b(src|href)\s*=\s*["']?\s*(https?:)?//""", page, re.I)
    assert not re.search(r"""(fetch|import|XMLHttpRequest|WebSocket)\s*\(\s*["']\s*(https?|wss?):""", page)
    tail = page[page.index("var viewer = new MeshCat.Viewer") :]
    assert "connect(" not in tail and "http" not in tail  # no server, no network
    assert "<title>test arm</title>" in page


def test_animation_loops_and_moves_robot_as_yourdfpy_says(arm, page, tmp_path):
    import yourdfpy

    cmds = page_commands(page)
    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1
    opts = anims[0]["options"]
    assert opts["play"] is True and opts["repetitions"] == float("inf")
    clips = {a["path"]: a["clip"] for a in anims[0]["animations"]}
    # the three moving bodies are animated, with the same number of keys (same loop length)
    moving = sorted(p for p in clips if p.startswith("/meshcat/robot/"))
    assert [p.split("/")[-1] for p in moving] == ["1_link_1", "2_link_2", "3_link_3"]
    keys = {len(t["keys"]) for p in moving for t in clips[p]["tracks"]}
    assert len(keys) == 1 and keys.pop() >= 2.0 * viewer.FPS
    assert all(clips[p]["fps"] == viewer.FPS for p in moving)

    urdf = yourdfpy.URDF.load(str(arm.source), build_scene_graph=True, load_meshes=False)
    transforms = {c["path"]: matrix(c["matrix"]) for c in cmds if c["type"] == "set_transform"}
    root = transforms["/meshcat"]  # the content is shifted to centre the view; undo it
    for row, key in ((PATH[0], 0), (PATH[-1], -1)):
        urdf.update_cfg({nm: float(v) for nm, v in zip(arm.joint_names, row)})
        # link_1's box visual: its world pose from the animation key and the visual's transform
        tracks = {t["name"]: t["keys"][key]["value"] for t in clips["/meshcat/robot/1_link_1"]["tracks"]}
        body = np.eye(4)
        body[:3, :3] = quat_matrix(*tracks[".quaternion"])
        body[:3, 3] = tracks[".position"]
        shown = root @ body @ transforms["/meshcat/robot/1_link_1/g0"]
        expected = urdf.get_transform("link_1") @ pose_from_xyz_rpy([0.2, 0, 0])
        np.testing.assert_allclose(np.linalg.inv(root) @ shown, expected, atol=1e-6)
        # the trace ends at the tool point (tool0) of the path's ends
        trace = np.asarray(_points(cmds, "/meshcat/trace/line"))
        tool = urdf.get_transform("tool0")[:3, 3]
        np.testing.assert_allclose(trace[0 if key == 0 else -1], tool, atol=1e-5)


def _points(cmds, path):
    obj = by_path(cmds, "set_object")[path][-1]["object"]
    attr = obj["geometries"][0]["data"]["attributes"]["position"]
    arr = np.frombuffer(attr["array"].data, dtype=np.float32)
    return arr.reshape(-1, attr["itemSize"])


def test_obstacles_are_drawn_along_their_axes(page):
    cmds = page_commands(page)
    objects = by_path(cmds, "set_object")
    transforms = {c["path"]: matrix(c["matrix"]) for c in cmds if c["type"] == "set_transform"}
    for ob in SCENE.obstacles:
        path = "/meshcat/obstacles/" + ob.name
        geom = objects[path][-1]["object"]["geometries"][0]
        mat = objects[path][-1]["object"]["materials"][0]
        assert mat["transparent"] and mat["opacity"] < 1.0
        t = transforms[path]
        np.testing.assert_allclose(t[:3, 3], ob.pose[:3, 3], atol=1e-9)
        if ob.shape.kind.value in ("cylinder", "cone"):
            # three.js cylinders run along +y: that axis must land on the obstacle's z axis
            np.testing.assert_allclose(t[:3, 1], ob.pose[:3, 2], atol=1e-9)
            assert geom["type"] == "CylinderGeometry" and geom["height"] == pytest.approx(ob.shape.length)
            if ob.shape.kind.value == "cone":  # the apex (radius 0) at +y, i.e. at +z of the cone
                assert geom["radiusTop"] == 0.0 and geom["radiusBottom"] == pytest.approx(ob.shape.radius)
        elif ob.shape.kind.value == "box":
            assert [geom["width"], geom["height"], geom["depth"]] == pytest.approx(list(ob.shape.size))


def test_visual_colours_mesh_scale_and_collision_fallback(arm, page):
    cmds = page_commands(page)
    objects = by_path(cmds, "set_object")

    def colour(path):
        return objects[path][-1]["object"]["materials"][0]["color"]

    assert colour("/meshcat/robot/1_link_1/g0") == 0x1A40F2  # URDF rgba 0.1 0.25 0.95
    assert colour("/meshcat/robot/3_link_3/g0") == 0x1ACC33
    # link_2 has no visual: its collision box, in the default grey
    g = objects["/meshcat/robot/2_link_2/g0"][-1]["object"]["geometries"][0]
    assert g["type"] == "BoxGeometry"
    assert [g["width"], g["height"], g["depth"]] == pytest.approx([0.34, 0.06, 0.06])
    assert colour("/meshcat/robot/2_link_2/g0") == sc.vs.rgb_hex(sc.ROBOT_RGBA)
    # the OBJ visual, scaled by 2 along x
    v = _points(cmds, "/meshcat/robot/3_link_3/g0")
    np.testing.assert_allclose(v.min(axis=0), [0, -0.025, -0.025], atol=1e-6)
    np.testing.assert_allclose(v.max(axis=0), [0.2, 0.025, 0.025], atol=1e-6)


def test_unreadable_mesh_falls_back_to_collision_shapes(tmp_path, caplog):
    (tmp_path / "tool.obj").write_text("this is not a mesh\n")
    (tmp_path / "arm.urdf").write_text(ARM_URDF)
    chain = load_robot(tmp_path / "arm.urdf")
    with caplog.at_level(logging.WARNING):
        cmds = page_commands(viewer.replay_html(chain, None, PATH))
    g = by_path(cmds, "set_object")["/meshcat/robot/3_link_3/g0"][-1]["object"]["geometries"][0]
    assert g["type"] == "BoxGeometry"
    assert [g["width"], g["height"], g["depth"]] == pytest.approx([0.2, 0.05, 0.05])
    assert "tool.obj" in caplog.text


def test_camera_sees_everything(arm, page):
    cmds = page_commands(page)
    props = {(c["path"], c["property"]): c["value"] for c in cmds if c["type"] == "set_property"}
    cam = props[("/Cameras/default/rotated/<object>", "position")]
    fov = props[("/Cameras/default/rotated/<object>", "fov")]
    assert props[("/Grid", "visible")] is False and props[("/Axes", "visible")] is False
    root = matrix(next(c["matrix"] for c in cmds if c["type"] == "set_transform" and c["path"] == "/meshcat"))
    eye = np.array([cam[0], -cam[2], cam[1]])  # the camera's parent is turned +90 deg about x
    # every obstacle centre and the tool's path, seen from the eye looking at the origin
    trace = np.asarray(_points(cmds, "/meshcat/trace/line"), dtype=float)
    pts = np.concatenate([trace, [ob.pose[:3, 3] for ob in SCENE.obstacles]])
    pts = pts @ root[:3, :3].T + root[:3, 3]
    fwd = -eye / np.linalg.norm(eye)
    right = np.cross(fwd, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    rel = pts - eye
    depth = rel @ fwd
    assert np.all(depth > 0)
    tan = np.tan(np.radians(fov) / 2)
    assert np.all(np.abs(rel @ up) / depth <= tan)
    assert np.all(np.abs(rel @ right) / depth <= tan * sc.CAMERA_ASPECT)
    # ... and the robot fills the view: something comes near the edge
    used = max(np.max(np.abs(rel @ up) / depth) / tan, np.max(np.abs(rel @ right) / depth) / (tan * 4 / 3))
    assert used > 0.6


def test_camera_distance_is_tight(rng):
    pts = rng.normal(size=(50, 3)) * [1.0, 0.5, 0.3]
    centre = rng.normal(size=3) * 0.1
    d = np.array([1.0, -0.4, 0.6])
    dist = sc.camera_distance(pts, centre, d, fov=40.0, aspect=1.5, fill=1.0)

    def fits(dist):
        eye = centre + dist * d / np.linalg.norm(d)
        fwd = (centre - eye) / np.linalg.norm(centre - eye)
        right = np.cross(fwd, [0, 0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        rel = pts - eye
        z = rel @ fwd
        t = np.tan(np.radians(20.0))
        return (
            np.all(z > 0)
            and np.all(np.abs(rel @ up) <= t * z + 1e-9)
            and np.all(np.abs(rel @ right) <= 1.5 * t * z + 1e-9)
        )

    assert fits(dist) and not fits(0.97 * dist)


def test_cspace_pages_hold_map_path_and_marker(arm):
    for shape in ((40, 30), (16, 12, 10)):
        cmap = blob_map(arm, shape)
        cmds = page_commands(viewer.replay_html(arm, SCENE, PATH, cmap=cmap, cspace=True))
        objects = by_path(cmds, "set_object")
        assert {
            "/meshcat/cspace/obstacles",
            "/meshcat/cspace/path/line",
            "/meshcat/cspace/marker",
            "/meshcat/cspace/frame",
        } <= set(objects)
        anim = next(c for c in cmds if c["type"] == "set_animation")
        clips = {a["path"]: a["clip"] for a in anim["animations"]}
        marker = [
            k["value"] for t in clips["/meshcat/cspace/marker"]["tracks"] if t["name"] == ".position" for k in t["keys"]
        ]
        robot = clips["/meshcat/robot/1_link_1"]["tracks"][0]["keys"]
        assert len(marker) == len(robot)
        # the marker starts and ends at the path's ends, in the unit box scaled to CSPACE_SIZE
        d = len(shape)
        u0 = (PATH[0, :d] - cmap.lower) / (cmap.upper - cmap.lower)
        u1 = (PATH[-1, :d] - cmap.lower) / (cmap.upper - cmap.lower)
        np.testing.assert_allclose(np.asarray(marker[0])[:d], u0 * viewer.CSPACE_SIZE, atol=1e-9)
        np.testing.assert_allclose(np.asarray(marker[-1])[:d], u1 * viewer.CSPACE_SIZE, atol=1e-9)


def test_cspace_view_rejects_what_it_cannot_draw(arm):
    with pytest.raises(viewer.ViewerError, match="not active joints"):
        viewer.replay_html(
            arm,
            None,
            PATH,
            cmap=CSpaceMap(np.ones((4, 4, 4, 4), bool), ["a", "b", "c", "d"], [0] * 4, [1] * 4),
            cspace=True,
        )
    with pytest.raises(viewer.ViewerError, match="2 or 3 joints"):
        viewer.replay_html(arm, None, PATH, cmap=CSpaceMap(np.ones(5, bool), ["joint_1"], [0], [1]), cspace=True)

    class GridLike:  # cells answered on demand, neither a free array nor dense levels
        joint_names = ("joint_1", "joint_2", "joint_3")
        lower, upper, wrap = np.zeros(3), np.ones(3), np.zeros(3, bool)
        shape = (4, 4, 4)

    class TreeLike(GridLike):  # a level tree of one dense level
        dense_free, dense_labels = np.ones(4, bool), None

    with pytest.raises(viewer.ViewerError, match="dense maps and level trees; this map has neither"):
        viewer.replay_html(arm, None, PATH, cmap=GridLike(), cspace=True)
    with pytest.raises(viewer.ViewerError, match="dense levels, at least 2 of them; this tree has 1 .joint_1."):
        viewer.replay_html(arm, None, PATH, cmap=TreeLike(), cspace=True)
    with pytest.raises(viewer.ViewerError, match="not active joints"):
        viewer.replay_html(
            arm, None, PATH, cmap=CSpaceMap(np.ones((3, 3), bool), ["joint_1", "elbow"], [0, 0], [1, 1]), cspace=True
        )
    with pytest.raises(viewer.ViewerError, match="needs a C-space map"):
        viewer.replay_html(arm, None, PATH, cspace=True)
    with pytest.raises(viewer.ViewerError, match=r"shape \(m, 3\)"):
        viewer.replay_html(arm, None, PATH[:, :2])
    with pytest.raises(viewer.ViewerError, match="non-finite"):
        viewer.replay_html(arm, None, np.array([[0, 0, 0], [np.nan, 0, 0]]))
    assert issubclass(viewer.ViewerError, CSpaceError) and issubclass(viewer.ViewerError, ValueError)


# -- interpolation and array geometry ------------------------------------------------


def test_interpolation_follows_the_polyline_evenly():
    path = np.array([[0.0, 0.0], [1.0, 0.5], [1.0, 0.5], [1.0, -1.5]])
    q = viewer.interpolate_path(path, fps=30, speed=1.0, min_duration=2.0, max_duration=12.0)
    assert len(q) == 3 * 30 + 1  # 1 + 2 rad of largest-joint motion at 1 rad/s
    np.testing.assert_array_equal(q[0], path[0])
    np.testing.assert_array_equal(q[-1], path[-1])
    steps = np.abs(np.diff(q, axis=0)).max(axis=1)  # equal, except a step round a corner is shorter
    assert np.all(steps <= 1.0 / 30 + 1e-12) and np.median(steps) == pytest.approx(1.0 / 30)
    # every frame on a segment of the path, and in order along it
    on = []
    for p in q:
        for k in range(len(path) - 1):
            a, b = path[k], path[k + 1]
            d = b - a
            t = 0.0 if not d.any() else float(np.clip(np.dot(p - a, d) / np.dot(d, d), 0, 1))
            if np.linalg.norm(a + t * d - p) < 1e-12:
                on.append(k + t)
                break
        else:
            pytest.fail("frame %s is off the path" % p)
    assert np.all(np.diff(on) >= -1e-12)
    short = viewer.interpolate_path(np.array([[0.0], [0.1]]))
    assert len(short) == round(viewer.MIN_DURATION * viewer.FPS) + 1
    long = viewer.interpolate_path(np.array([[0.0], [100.0]]))
    assert len(long) == round(viewer.MAX_DURATION * viewer.FPS) + 1
    np.testing.assert_array_equal(viewer.interpolate_path(np.array([[0.5, 1.0]])), [[0.5, 1.0]] * 2)


def test_quads_cover_exactly_the_colliding_cells(rng):
    occ = rng.random((23, 17)) < 0.4
    level = np.where(occ, rng.integers(1, 4, size=occ.shape), 0).astype(np.uint8)
    table = vc.level_table()
    verts, faces, colors = vc.quads_2d(occ, level, table)
    quads = verts.reshape(-1, 4, 3)
    qcol = colors.reshape(-1, 4, 3)[:, 0]
    lo, hi = quads.min(axis=1), quads.max(axis=1)
    for i in range(occ.shape[0]):
        for j in range(occ.shape[1]):
            c = np.array([(i + 0.5) / occ.shape[0], (j + 0.5) / occ.shape[1]])
            hit = np.nonzero(np.all((lo[:, :2] < c) & (c < hi[:, :2]), axis=1))[0]
            assert len(hit) == (1 if occ[i, j] else 0)
            if occ[i, j]:
                np.testing.assert_allclose(qcol[hit[0]], table[level[i, j]])
    assert len(faces) == 2 * len(quads)


def test_exposed_faces_are_the_free_colliding_interfaces(rng):
    occ = rng.random((6, 5, 4)) < 0.5
    n = np.array(occ.shape)
    for border in (False, True):
        verts, faces, _ = vc.exposed_faces_3d(occ, border=border)
        expected = 0
        for idx in np.ndindex(*occ.shape):
            if not occ[idx]:
                continue
            for a in range(3):
                for s in (-1, 1):
                    nb = list(idx)
                    nb[a] += s
                    outside = not (0 <= nb[a] < n[a])
                    expected += outside if border else (not outside and not occ[tuple(nb)])
        assert len(faces) == 2 * expected
        tri = verts[faces]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        centre = tri.mean(axis=1)
        inside = np.floor((centre - 0.25 * normal / n) * n).astype(int)  # the cell behind the face
        front = np.floor((centre + 0.25 * normal / n) * n).astype(int)  # the cell in front
        assert all(occ[tuple(c)] for c in inside)
        for c in front:
            out = np.any(c < 0) or np.any(c >= n)
            assert out if border else (not out and not occ[tuple(c)])


def test_coarsen_matches_a_loop(rng):
    occ = rng.random((10, 7)) < 0.2
    level = np.where(occ, rng.choice([1, 2, 255], size=occ.shape), 0).astype(np.uint8)
    c_occ, c_level = vc.coarsen(occ, level, limit=4)
    assert c_occ.shape == (4, 4)  # factors 3 and 2
    for i in range(4):
        for j in range(4):
            block = (slice(3 * i, 3 * i + 3), slice(2 * j, 2 * j + 2))
            assert c_occ[i, j] == occ[block].any()
            levels = level[block][occ[block]]
            assert c_level[i, j] == (levels.min() if len(levels) else 0)
    same, lev = vc.coarsen(occ, level, limit=10)
    assert same is occ or np.array_equal(same, occ)


def test_unit_coordinates_break_lines_across_the_seam():
    q = np.array([[0.0, 3.0], [0.5, 3.1], [1.0, 3.3], [1.5, -3.0]])
    u, joined = vc.unit_coordinates(q, [-1.0, -np.pi], [2.0, np.pi], [False, True])
    np.testing.assert_allclose(u[:, 0], [1 / 3, 0.5, 2 / 3, 5 / 6])
    np.testing.assert_allclose(u[1, 1], (3.1 + np.pi) / (2 * np.pi))
    np.testing.assert_allclose(u[2, 1], (3.3 - np.pi) / (2 * np.pi))  # wrapped
    assert joined.tolist() == [True, False, True]


def test_level_colours_follow_the_links_when_they_tell_apart():
    rgb = [None, (1.0, 0.5, 0.0), (0.0, 0.0, 1.0)]
    t = vc.level_table(rgb)
    np.testing.assert_allclose(t[1], rgb[1])
    np.testing.assert_allclose(t[2], rgb[2])
    np.testing.assert_allclose(t[255], vc.BASE_COLOR)
    same = vc.level_table([None, (0.5, 0.5, 0.5), (0.5, 0.5, 0.52)])
    np.testing.assert_allclose(same[1:3], vc.PALETTE[:2])
    mixed = vc.level_table([None, (1.0, 0.0, 0.0), None])  # a body without colour: the palette's
    np.testing.assert_allclose(mixed[1:3], [(1.0, 0.0, 0.0), vc.PALETTE[1]])
    clash = vc.level_table([None, None, tuple(vc.PALETTE[0] + 0.01)])  # would look like body 1
    np.testing.assert_allclose(clash[1:3], vc.PALETTE[:2])


def test_tube_runs_along_the_polyline():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 0], [1, 1, 2]])
    verts, faces = sc.vs.tube(pts, 0.01, sides=6, joined=[True, False, True, True])
    assert len(verts) == 2 * 6 * 2  # segment 2 left out, the zero-length one skipped
    assert faces.max() < len(verts)
    np.testing.assert_allclose(np.linalg.norm(verts[:6] - [0, 0, 0], axis=1), 0.01)
    np.testing.assert_allclose(np.linalg.norm(verts[12:18] - [1, 1, 0], axis=1), 0.01)


# -- files and servers ----------------------------------------------------------------


def test_save_is_atomic(arm, tmp_path):
    out = viewer.save_replay_html(tmp_path / "replay.html", arm, SCENE, PATH)
    text = out.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600
    out.write_text("old")
    with pytest.raises(viewer.ViewerError):
        viewer.save_replay_html(out, arm, SCENE, PATH[:, :1])
    assert out.read_text() == "old"  # untouched when drawing fails
    with pytest.raises(viewer.ViewerError, match="cannot write replay"):
        viewer.save_replay_html(tmp_path / "missing" / "replay.html", arm, SCENE, PATH)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["replay.html"]  # no temporary left


def test_save_writes_through_links_and_into_devices(arm, tmp_path):
    target = tmp_path / "pages" / "replay.html"
    target.parent.mkdir()
    target.write_text("old")
    os.chmod(target, 0o640)
    link = tmp_path / "latest.html"
    link.symlink_to(target)
    viewer.save_replay_html(link, arm, SCENE, PATH)
    assert link.is_symlink() and target.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert target.stat().st_mode & 0o777 == 0o640  # a replaced file keeps its mode
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    viewer.save_replay_html(fifo, arm, SCENE, PATH)  # written into the pipe, not renamed over it
    reader.join(10)
    assert fifo.is_fifo() and got and got[0].decode("utf-8").rstrip().endswith("</html>")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["latest.html", "pages", "pipe"]  # no temporary


def test_serve_answers_http_and_closes(arm):
    v = viewer.serve(arm, SCENE, PATH)
    proc = v.vis.window.server_proc
    try:
        assert v.url.startswith("http://127.0.0.1:")
        deadline = time.monotonic() + 20
        while True:
            try:
                with urllib.request.urlopen(v.url, timeout=5) as r:
                    body = r.read().decode("utf-8", "replace")
                    assert r.status == 200 and "MeshCat" in body
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
    finally:
        v.close()
    assert proc.poll() is not None and not v.running
    v.close()  # twice is harmless


def test_serve_checks_before_starting(arm, monkeypatch):
    def no_server(*a, **k):
        raise AssertionError("a server was started")

    monkeypatch.setattr(viewer.meshcat, "Visualizer", no_server)
    with pytest.raises(viewer.ViewerError):
        viewer.serve(arm, SCENE, PATH[:, :2])


def test_wait_forever_closes_on_ctrl_c_and_on_server_exit(monkeypatch):
    class Fake:
        def __init__(self, interrupt):
            self.interrupt, self.checks, self.closed = interrupt, 0, 0

        @property
        def running(self):
            self.checks += 1
            if self.checks == 3:
                if self.interrupt:
                    raise KeyboardInterrupt
                return False
            return True

        def close(self):
            self.closed += 1

    for interrupt in (True, False):
        fake = Fake(interrupt)
        viewer.wait_forever(fake, poll=0.001)
        assert fake.closed == 1 and fake.checks == 3


def test_sigterm_and_sighup_stop_the_server_as_ctrl_c_does():
    """``kill`` (SIGTERM) or a closed terminal (SIGHUP) while waiting closes the viewer and
    returns normally; the handlers are the previous ones afterwards, and a signal that was
    ignored (nohup) stays ignored."""
    import signal

    class Fake:
        closed, running = 0, True

        def close(self):
            self.closed += 1

    before = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            signal.signal(signal.SIGHUP, signal.SIG_DFL)
            fake = Fake()
            timer = threading.Timer(0.2, os.kill, (os.getpid(), sig))
            timer.start()
            viewer.wait_forever(fake, poll=0.01)
            timer.join()
            assert fake.closed == 1
            assert signal.getsignal(sig) is signal.SIG_DFL

        # a second signal while the server is being closed does not interrupt the closing
        class SlowClose(Fake):
            def close(self):
                os.kill(os.getpid(), signal.SIGTERM)
                self.closed += 1

        slow = SlowClose()
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM)).start()
        viewer.wait_forever(slow, poll=0.01)
        assert slow.closed == 1
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        with viewer.stop_on_termination():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


def test_ctrl_c_right_after_the_url_still_stops_the_server(monkeypatch):
    """The command line prints the viewer's URL, then waits; a Ctrl-C between the two (a user
    or a test reacting to the URL at once) must stop the server too, not orphan it."""
    import io

    from cspace_planner.cli import commands as cli_commands

    class Fake:
        url, closed, running = "http://127.0.0.1:7000/static/", 0, True

        def close(self):
            self.closed += 1

    class InterruptedAfterPrinting(io.StringIO):
        def flush(self):
            raise KeyboardInterrupt  # as if SIGINT landed right after the URL was written

    fake = Fake()
    monkeypatch.setattr(viewer, "serve", lambda *a, **k: fake)
    out = InterruptedAfterPrinting()
    escaped = False
    try:
        cli_commands.serve_viewer(None, None, None, None, False, out)
    except KeyboardInterrupt:  # the command line would exit 130; the server is what matters
        escaped = True
    assert fake.closed >= 1 and fake.url in out.getvalue()
    assert not escaped  # and the stop is the normal one, as inside wait_forever


# -- the C-space projection of six joints (a level tree) --------------------------------

# Cells of arm6's level tree: the dense levels (joints 1-3) fine enough to show structure, the
# distal joints coarse (they are not drawn); builds in about 0.3 s.
SIX_CELLS = [32, 24, 24, 8, 6, 6]
SIX_PATH = np.array(
    [[0.18, -0.35, 0.32, 0.0, 0.0, 0.0], [-0.14, 0.55, -0.35, 1.57, 0.0, 0.0], [-0.42, -0.2, 0.1, -0.6, 0.0, 0.2]]
)
# a box of arm6's joint space in front of the shelf where planning takes a fraction of a second,
# with two free configurations of its tree, and its build options (the command line's spelling)
SIX_BOX = {
    "joint_1": (-0.5, 0.5),
    "joint_2": (-0.8, 0.8),
    "joint_3": (-0.8, 0.8),
    "joint_4": (-0.2, 0.2),
    "joint_5": (-0.2, 0.2),
    "joint_6": (-0.2, 0.2),
}
SIX_BOX_CELLS = [12, 16, 16, 4, 4, 4]
SIX_BOX_START = [-0.014, 0.623, 0.694, -0.057, 0.029, -0.071]
SIX_BOX_GOAL = [-0.351, 0.756, 0.624, 0.129, -0.008, -0.107]
SIX_BOX_ARGS = [a for name, (lo, hi) in SIX_BOX.items() for a in ("--limit", "%s=%g:%g" % (name, lo, hi))] + [
    "--srdf",
    str(ROBOTS / "arm6.srdf"),
    "--resolution",
    ",".join(map(str, SIX_BOX_CELLS)),
]
PROJECTION_LABEL = (
    "C-space projection onto joint_1 × joint_2 × joint_3: bodies 1–3 only (link_1, link_2, link_3); the distal "
    "joints (joint_4, joint_5, joint_6) and bodies (link_4, link_5, link_6) are not in this view — a point outside "
    "the drawn obstacles can still collide"
)


@pytest.fixture(scope="module")
def six():
    """``(chain, scene, tree)``: arm6 in the shelf and its level tree (three dense levels, with labels)."""
    chain = load_robot(ROBOTS / "arm6.urdf")
    scene = load_scene(SCENES / "shelf.yaml")
    tree = build_cspace(chain, scene, resolution=SIX_CELLS)
    assert isinstance(tree, LevelTree) and tree.dense == 3 and tree.dense_labels is not None
    assert 0.1 < tree.dense_free.mean() < 0.9  # free and colliding cells both drawn
    return chain, scene, tree


def truncated_urdf(source, keep_links, target):
    """``target``: the URDF ``source`` with only the links ``keep_links`` and the joints between them."""
    root = ET.parse(source).getroot()
    for el in list(root):
        if el.tag == "link" and el.get("name") not in keep_links:
            root.remove(el)
        elif el.tag == "joint" and el.find("child").get("link") not in keep_links:
            root.remove(el)
    ET.ElementTree(root).write(target)
    return target


def caption_of(page) -> str:
    return re.search(r'<div id="replay-caption">(.*?)</div>', page, re.S).group(1)


_ARRAY_TYPES = {"Float32Array": np.float32, "Uint32Array": np.uint32, "Uint16Array": np.uint16}


def mesh_of(cmds, path):
    """(vertices (V, 3), faces (F, 3), colours (V, 3)) of the mesh a page draws at ``path``."""
    data = by_path(cmds, "set_object")[path][-1]["object"]["geometries"][0]["data"]

    def array(a):
        return np.frombuffer(a["array"].data, dtype=_ARRAY_TYPES[a["type"]]).reshape(-1, a["itemSize"])

    attrs = data["attributes"]
    return array(attrs["position"]).astype(float), array(data["index"]).reshape(-1, 3), array(attrs["color"])


def drawn_faces(cmds, path, shape):
    """The cell faces a page draws at ``path`` (a 3-D view's mesh), as {(cell, axis, outward side)},
    each face with the colour of its triangles, read from the triangles' geometry alone."""
    verts, faces, colours = mesh_of(cmds, path)
    n = np.asarray(shape)
    tri = verts[faces] / viewer.CSPACE_SIZE
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    behind = np.floor((tri.mean(axis=1) - 0.25 * normal / n) * n).astype(int)  # the cell the face belongs to
    out = {}
    for cell, nrm, col in zip(behind, normal, colours[faces[:, 0]]):
        axis = int(np.argmax(np.abs(nrm)))
        key = (tuple(cell.tolist()), axis, bool(nrm[axis] > 0))
        assert out.setdefault(key, tuple(col.tolist())) == tuple(col.tolist())  # both triangles alike
    return out


def grid_faces(occupied, *, border):
    """The faces of the occupied cells of a 3-D grid, brute force: toward a free cell (border=False)
    or toward the outside of the grid (border=True), as {(cell, axis, outward side)}."""
    occ = np.asarray(occupied, dtype=bool)
    out = set()
    for idx in zip(*np.nonzero(occ)):
        for a in range(3):
            for side in (False, True):
                nb = list(idx)
                nb[a] += 1 if side else -1
                outside = not 0 <= nb[a] < occ.shape[a]
                if outside if border else not outside and not occ[tuple(nb)]:
                    out.add((tuple(int(i) for i in idx), a, side))
    return out


def texts_of(cmds, prefix):
    """The texts of the labels a page writes at paths starting with ``prefix``, by path."""
    out = {}
    for path, cs in by_path(cmds, "set_object").items():
        if path.startswith(prefix):
            out[path] = [t["text"] for t in cs[-1]["object"].get("textures", []) if t.get("type") == "_text"][0]
    return out


def test_six_joint_cspace_view_draws_the_trees_dense_levels_labelled_as_a_projection(six):
    chain, scene, tree = six
    page = viewer.replay_html(chain, scene, SIX_PATH, cmap=tree, cspace=True)
    cmds = page_commands(page)
    occupied = ~tree.dense_free  # 32 x 24 x 24 cells: drawn without reduction (MAX_CELLS_3D = 64)
    # the drawn surface is exactly that of the tree's colliding prefix cells (joints 1-3)
    inner = drawn_faces(cmds, "/meshcat/cspace/obstacles", occupied.shape)
    limits = drawn_faces(cmds, "/meshcat/cspace/limits", occupied.shape)
    assert set(inner) == grid_faces(occupied, border=False) and inner
    assert set(limits) == grid_faces(occupied, border=True) and limits
    # coloured by the tree's labels: one colour per level, different levels apart
    colour_of = {}
    for (cell, _, _), col in list(inner.items()) + list(limits.items()):
        colour_of.setdefault(int(tree.dense_labels[cell]), set()).add(col)
    assert set(colour_of) == set(np.unique(tree.dense_labels[occupied]).tolist()) and len(colour_of) >= 2
    assert all(len(c) == 1 for c in colour_of.values())
    assert len({c.pop() for c in colour_of.values()}) == len(colour_of)
    # the marker follows the path's projection onto joints 1-3
    anim = next(c for c in cmds if c["type"] == "set_animation")
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    marker = [
        k["value"] for t in clips["/meshcat/cspace/marker"]["tracks"] if t["name"] == ".position" for k in t["keys"]
    ]
    assert len(marker) == len(clips["/meshcat/robot/6_link_6"]["tracks"][0]["keys"])
    span = tree.upper[:3] - tree.lower[:3]
    for got, q in ((marker[0], SIX_PATH[0]), (marker[-1], SIX_PATH[-1])):
        np.testing.assert_allclose(got, (q[:3] - tree.lower[:3]) / span * viewer.CSPACE_SIZE, atol=1e-9)
    # labelled as a projection, in the caption and above the view; never called the C-space
    caption = html.unescape(caption_of(page))
    assert PROJECTION_LABEL in caption and "C-space: " not in caption
    assert "link_2" in caption and "link_3" in caption  # the colour key
    axes = texts_of(cmds, "/meshcat/cspace/label")
    assert sorted(axes.values()) == ["joint_1 [rad]", "joint_2 [rad]", "joint_3 [rad]"]
    title = [t for _, t in sorted(texts_of(cmds, "/meshcat/cspace/title").items())]
    assert title == [
        "C-space projection onto joints 1–3:",
        "bodies 1–3 only, joints 4–6 not shown;",
        "a point outside can still collide",
    ]


def test_six_joint_projection_is_the_cspace_of_the_first_three_links(six, tmp_path):
    """The projection against two references that do not read the tree: the dense map of arm6 cut
    after link_3 (bit for bit, labels too, without self-collision, where both builds run the same
    checks), and the exact checker on bodies 1-3: no configuration of joints 1-3 that collides
    there lies in a drawn-free cell (uniform samples and samples bisected onto the boundary)."""
    chain, scene, tree = six
    urdf = truncated_urdf(ROBOTS / "arm6.urdf", {"base_link", "link_1", "link_2", "link_3"}, tmp_path / "arm3.urdf")
    arm3 = load_robot(urdf)
    assert arm3.joint_names == chain.joint_names[:3] and [b.name for b in arm3.bodies] == [
        b.name for b in chain.bodies[:4]
    ]
    grid = vc.view_grid(tree)
    assert grid.projection and grid.hidden == ("joint_4", "joint_5", "joint_6")
    np.testing.assert_array_equal(grid.free, tree.dense_free)
    np.testing.assert_array_equal(grid.level, tree.dense_labels)

    plain = vc.view_grid(build_cspace(chain, scene, resolution=SIX_CELLS, self_collision=False))
    cut = build_cspace(arm3, scene, resolution=SIX_CELLS[:3], self_collision=False)
    np.testing.assert_array_equal(plain.free, cut.free)
    np.testing.assert_array_equal(plain.level, cut.level)

    exact = ExactChecker(arm3, scene)  # self-collision on, as the tree's
    rng = np.random.default_rng(7)
    q = rng.uniform(arm3.lower, arm3.upper, size=(3000, 3))
    hit = exact.in_collision_batch(q)
    a, b = q[~hit][:200], q[hit][:200]
    assert len(b) >= 50
    a = a[: len(b)]
    for _ in range(12):  # bisect onto the boundary, keeping b colliding
        m = 0.5 * (a + b)
        h = exact.in_collision_batch(m)
        a, b = np.where(h[:, None], a, m), np.where(h[:, None], m, b)
    colliding = np.concatenate([q[hit], b])
    cells = np.minimum(
        ((colliding - grid.lower) / (grid.upper - grid.lower) * grid.free.shape).astype(int),
        np.array(grid.free.shape) - 1,
    )
    assert not grid.free[tuple(cells.T)].any()
    assert grid.free.any() and (~grid.free).any()


def test_two_dense_levels_a_tree_from_a_file_and_a_four_joint_map(six, tmp_path):
    chain, scene, _ = six
    # two dense levels: the 2-D view of joints 1-2, labelled as their projection
    tree2 = build_cspace(chain, scene, resolution=SIX_CELLS, dense_levels=2)
    page = viewer.replay_html(chain, scene, SIX_PATH, cmap=tree2, cspace=True)
    caption = html.unescape(caption_of(page))
    assert "C-space projection onto joint_1 × joint_2: bodies 1–2 only (link_1, link_2); the distal joints " in caption
    assert "(joint_3, joint_4, joint_5, joint_6) and bodies (link_3, link_4, link_5, link_6)" in caption
    cmds = page_commands(page)
    assert "/meshcat/cspace/free" in by_path(cmds, "set_object")
    assert "bodies 1–2 only, joints 3–6 not shown;" in texts_of(cmds, "/meshcat/cspace/title").values()
    # a tree read from a file keeps the dense bits alone: drawn, in the colour of unknown levels
    tree = build_cspace(chain, scene, resolution=SIX_CELLS)
    tree.save(tmp_path / "six.cspace")
    back = load_map(tmp_path / "six.cspace", chain=chain, scene=scene)
    assert back.dense_labels is None
    page = viewer.replay_html(chain, scene, SIX_PATH, cmap=back, cspace=True)
    assert PROJECTION_LABEL in html.unescape(caption_of(page)) and "swatch" not in caption_of(page)
    cmds = page_commands(page)
    faces = drawn_faces(cmds, "/meshcat/cspace/obstacles", back.dense_free.shape)
    assert set(faces) == grid_faces(~back.dense_free, border=False)
    assert set(faces.values()) == {tuple(np.float32(vc.UNKNOWN_COLOR).tolist())}
    # one dense level: nothing to draw; four without their labels: not projected
    with pytest.raises(viewer.ViewerError, match="at least 2 of them; this tree has 1 .joint_1.: build it with"):
        viewer.replay_html(
            chain, scene, SIX_PATH, cmap=build_cspace(chain, scene, resolution=SIX_CELLS, dense_levels=1), cspace=True
        )
    tree4 = build_cspace(chain, scene, resolution=[16, 12, 12, 6, 6, 6], dense_levels=4)
    np.testing.assert_array_equal(
        vc.view_grid(tree4).free, build_cspace(chain, scene, resolution=[16, 12, 12, 6, 6, 6]).dense_free
    )
    tree4.save(tmp_path / "six4.cspace")
    back4 = load_map(tmp_path / "six4.cspace", chain=chain, scene=scene)
    with pytest.raises(viewer.ViewerError, match="onto its first 3 only with its levels.*a tree read from a file"):
        viewer.replay_html(chain, scene, SIX_PATH, cmap=back4, cspace=True)


def test_four_joint_dense_map_projects_onto_its_first_three():
    """A dense map of 4 joints with its levels: the projection is the tree's dense levels (three)
    on the same grid; without levels, or with levels no build writes, it is refused."""
    chain = load_robot(ROBOTS / "scara.urdf")
    scene = load_scene(SCENES / "scara_bins.yaml")
    cells = [24, 20, 10, 8]
    cmap = build_cspace(chain, scene, resolution=cells)
    tree = build_cspace(chain, scene, resolution=cells, tree=True)
    assert tree.dense == 3
    grid = vc.view_grid(cmap)
    assert grid.hidden == ("joint_4",) and grid.joint_names == ("joint_1", "joint_2", "joint_3")
    np.testing.assert_array_equal(grid.free, tree.dense_free)
    np.testing.assert_array_equal(grid.level, tree.dense_labels)
    assert grid.free.any() and (~grid.free).any() and (grid.free & ~cmap.free.all(axis=-1)).any()
    path = np.array([chain.lower * 0.7 + chain.upper * 0.3, chain.lower * 0.2 + chain.upper * 0.8])
    caption = html.unescape(caption_of(viewer.replay_html(chain, scene, path, cmap=cmap, cspace=True)))
    assert (
        "C-space projection onto joint_1 × joint_2 × joint_3: bodies 1–3 only (link_1, link_2, link_3); the " in caption
    )
    assert "distal joints (joint_4) and bodies (link_4)" in caption
    bare = CSpaceMap(cmap.free, cmap.joint_names, cmap.lower, cmap.upper)
    with pytest.raises(viewer.ViewerError, match="dense map of 4 joints .* onto its first 3 only with its levels"):
        viewer.replay_html(chain, scene, path, cmap=bare, cspace=True)
    level = cmap.level.copy()
    prefix = tuple(np.argwhere((level[..., 0] >= 1) & (level[..., 0] <= 3))[0])
    level[prefix + (1,)] = 4  # a prefix cell hit by bodies 1-3 whose label varies along joint 4
    odd = CSpaceMap(level == 0, cmap.joint_names, cmap.lower, cmap.upper, level=level)
    with pytest.raises(viewer.ViewerError, match="levels are not a build's"):
        viewer.replay_html(chain, scene, path, cmap=odd, cspace=True)


def test_serve_shows_the_six_joint_projection_and_checks_before_starting(six, monkeypatch):
    chain, scene, tree = six
    v = viewer.serve(chain, scene, SIX_PATH, cmap=tree, cspace=True)
    try:
        assert v.running
    finally:
        v.close()

    def no_server(*a, **k):
        raise AssertionError("a server was started")

    flat = build_cspace(chain, scene, resolution=SIX_CELLS, dense_levels=1)
    monkeypatch.setattr(viewer.meshcat, "Visualizer", no_server)
    with pytest.raises(viewer.ViewerError, match="at least 2 of them"):
        viewer.serve(chain, scene, SIX_PATH, cmap=flat, cspace=True)


def test_six_joint_box_planned_and_viewed_from_the_command_line(tmp_path, monkeypatch, capsys):
    """``plan ... --cspace --html`` and ``view ... --cspace --html`` on six joints write the
    projection; the tree's free configurations lie outside its drawn obstacles; a map the view
    cannot draw is one error line, exit 2, and no page."""
    from cspace_planner.cli.main import main

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))

    def run(argv):
        capsys.readouterr()
        code = main(argv)
        return (code, *capsys.readouterr())

    page, path_file = tmp_path / "plan.html", tmp_path / "path.json"
    base = ["arm6", "--scene", "shelf", *SIX_BOX_ARGS]
    code, out, err = run(
        ["plan", *base, "--start", " ".join(map(str, SIX_BOX_START)), "--goal", " ".join(map(str, SIX_BOX_GOAL))]
        + ["--seed", "1", "--cspace", "--html", str(page), "-o", str(path_file)]
    )
    assert code == 0 and "certified yes" in out, (out, err)
    assert PROJECTION_LABEL in html.unescape(caption_of(page.read_text(encoding="utf-8")))
    viewed = tmp_path / "view.html"
    code, out, err = run(["view", *base, "--path", str(path_file), "--cspace", "--html", str(viewed)])
    assert code == 0 and "replay written to" in out, (out, err)
    cmds = page_commands(viewed.read_text(encoding="utf-8"))
    assert "/meshcat/cspace/title1" in by_path(cmds, "set_object")

    # the box's tree: what its drawn obstacles cover is never free in it (6-D samples)
    chain = load_robot(ROBOTS / "arm6.urdf", limits=SIX_BOX)
    scene = load_scene(SCENES / "shelf.yaml")
    tree = build_cspace(chain, scene, srdf=ROBOTS / "arm6.srdf", resolution=SIX_BOX_CELLS)
    grid = vc.view_grid(tree)
    q = np.random.default_rng(3).uniform(chain.lower, chain.upper, size=(400, 6))
    free = tree.is_free_batch(q)
    cells = np.minimum(
        ((q[:, :3] - grid.lower) / (grid.upper - grid.lower) * grid.free.shape).astype(int),
        np.array(grid.free.shape) - 1,
    )
    assert free.any() and grid.free[tuple(cells[free].T)].all()

    # a tree of one dense level, given as --map: refused before any page is written
    flat = build_cspace(chain, scene, srdf=ROBOTS / "arm6.srdf", resolution=SIX_BOX_CELLS, dense_levels=1)
    flat.save(tmp_path / "flat.cspace")
    bad = tmp_path / "bad.html"
    code, out, err = run(
        [
            "view",
            *base,
            "--map",
            str(tmp_path / "flat.cspace"),
            "--path",
            str(path_file),
            "--cspace",
            "--html",
            str(bad),
        ]
    )
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    assert "at least 2 of them" in err and not bad.exists()
    # ... and by plan before it plans: no path file either
    refused = tmp_path / "refused.json"
    code, out, err = run(
        ["plan", *base, "--map", str(tmp_path / "flat.cspace"), "--cspace", "-o", str(refused)]
        + ["--start", " ".join(map(str, SIX_BOX_START)), "--goal", " ".join(map(str, SIX_BOX_GOAL))]
    )
    assert code == 2 and err.count("\n") == 1 and "at least 2 of them" in err, (out, err)
    assert not refused.exists() and "plan:" not in out
    # a map of one joint: no C-space view either
    code, out, err = run(
        ["plan", "planar_2r", "--scene", "planar_maze", "--joints", "joint_1", "--resolution", "128"]
        + ["--start", "0.9", "--goal", "1.05", "--cspace", "--html", str(bad)]
    )
    assert code == 2 and err.count("\n") == 1 and "draws dense maps of 2 or 3 joints" in err, (out, err)
    assert not bad.exists()


# -- headless chromium ------------------------------------------------------------------


def _in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def find_chromium():
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    return "/usr/bin/chromium" if os.access("/usr/bin/chromium", os.X_OK) else None


@pytest.fixture(scope="module")
def chromium():
    exe = find_chromium()
    if exe is None:
        message = "headless chromium not found (chromium / chromium-browser on PATH or /usr/bin/chromium)"
        if _in_ci():
            pytest.fail(message + "; CI must install it (apt-get install -y chromium)")
        pytest.skip(message + "; install it with: apt-get install -y chromium")
    return exe


def screenshot(exe, html_file, png, budget_ms, tmp, *, size=(800, 600), attempts=3, console=None):
    """(h, w, 3) uint8 screenshot of ``html_file`` after ``budget_ms`` of virtual time.

    console : a list, optional — receives the page's console messages (uncaught errors
        included) of the run that gave the screenshot
    """
    from PIL import Image  # a meshcat dependency

    last = ""
    for attempt in range(attempts):
        profile = tmp / ("profile-%s-%d" % (png.stem, attempt))
        logging_flags = [] if console is None else ["--enable-logging=stderr", "--v=0"]
        cmd = [
            exe,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--window-size=%d,%d" % size,
            "--hide-scrollbars",
            "--virtual-time-budget=%d" % budget_ms,
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--disable-quic",
            "--user-data-dir=%s" % profile,
            "--screenshot=%s" % png,
            *logging_flags,
            html_file.resolve().as_uri(),
        ]
        png.unlink(missing_ok=True)
        try:
            run = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
            last = run.stderr[-2000:]
            messages = [line for line in run.stderr.splitlines() if ":CONSOLE" in line]
        except subprocess.TimeoutExpired:
            last = "timed out"
            continue
        finally:
            shutil.rmtree(profile, ignore_errors=True)
        if png.exists() and png.stat().st_size > 0:
            img = np.asarray(Image.open(png).convert("RGB"))
            if img.shape[:2] == size[::-1] and img.reshape(-1, 3).std(axis=0).max() > 5:  # not blank
                if console is not None:
                    console.extend(messages)
                return img
            last = "blank screenshot"
    pytest.fail("chromium gave no usable screenshot of %s: %s" % (html_file.name, last))


def colour_mask(img, kind):
    r, g, b = (img[..., k].astype(int) for k in range(3))
    if kind == "obstacle":  # translucent red
        return r - np.maximum(g, b) > 60
    if kind == "blue":  # link_1
        return b - np.maximum(r, g) > 60
    if kind == "green":  # link_3
        return g - np.maximum(r, b) > 60
    if kind == "magenta":  # the tool trace and the C-space path
        return np.minimum(r, b) - g > 60
    if kind == "orange":  # level 2 of the C-space map (link_2 has no colour: the palette)
        return (r > 150) & (b < 0.35 * r) & (g > 0.35 * r) & (g < 0.75 * r)
    raise ValueError(kind)


@pytest.fixture(scope="module")
def shots(arm, chromium, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("shots")
    html = viewer.save_replay_html(tmp / "replay.html", arm, SCENE, PATH, title="test arm")
    loop = len(viewer.with_holds(viewer.interpolate_path(PATH))) / viewer.FPS  # s
    times = {"early": 400, "loop2": int(2500 * loop), "loop2b": int(2500 * loop) + 1000}
    return {name: screenshot(chromium, html, tmp / ("%s.png" % name), ms, tmp) for name, ms in times.items()}


@pytest.mark.browser
def test_screenshot_shows_robot_obstacles_and_trace(shots):
    img = shots["early"]
    counts = {k: int(colour_mask(img, k).sum()) for k in ("obstacle", "blue", "green", "magenta")}
    assert counts["obstacle"] > 1500, counts
    assert counts["blue"] > 300, counts
    assert counts["green"] > 40, counts
    assert counts["magenta"] > 300, counts


@pytest.mark.browser
def test_robot_moves_and_keeps_looping(shots):
    def moved(a, b):
        """Pixels of link_1 or link_3 (in either image) that changed."""
        robot = colour_mask(a, "blue") | colour_mask(a, "green") | colour_mask(b, "blue") | colour_mask(b, "green")
        changed = np.abs(a.astype(int) - b.astype(int)).sum(axis=-1) > 60
        return int((robot & changed).sum())

    # 2.5 loops in, at two instants 1 s apart, the robot has moved: the animation plays, and
    # repeats instead of stopping at the goal. (The page's load time shifts the animation
    # clock, but two instants 1 s apart never both fall in the 0.8 s pause at the goal, and
    # the goal and the start differ.)
    assert moved(shots["loop2"], shots["loop2b"]) > 300
    # the obstacles stand still
    still = colour_mask(shots["loop2"], "obstacle") & colour_mask(shots["loop2b"], "obstacle")
    assert still.sum() > 0.6 * colour_mask(shots["loop2"], "obstacle").sum()


@pytest.mark.browser
@pytest.mark.parametrize("shape", [(48, 40), (16, 14, 12)])
def test_screenshot_of_cspace_view(arm, chromium, tmp_path, shape):
    cmap = blob_map(arm, shape)
    html = viewer.save_replay_html(tmp_path / "cspace.html", arm, SCENE, PATH, cmap=cmap, cspace=True)
    img = screenshot(chromium, html, tmp_path / "cspace.png", 1000, tmp_path)
    orange = colour_mask(img, "orange")
    orange[:90] = False  # the caption's colour key
    assert orange.sum() > 200, int(orange.sum())  # level 2 drawn (no orange elsewhere in the scene)
    # the map stands beside the robot's scene, to its right on screen
    scene_x = np.argwhere(colour_mask(img, "obstacle"))[:, 1].mean()
    assert np.argwhere(orange)[:, 1].mean() > scene_x + 100


@pytest.mark.browser
def test_six_joint_projection_renders_without_errors(six, chromium, tmp_path):
    """A six-joint page with its C-space projection: no script error or message in the console
    (beyond the software GL driver's notes), and the projection's link_3 voxels drawn beside the
    scene."""
    chain, scene, tree = six
    page = viewer.save_replay_html(tmp_path / "six.html", chain, scene, SIX_PATH, cmap=tree, cspace=True)
    console = []
    img = screenshot(chromium, page, tmp_path / "six.png", 1000, tmp_path, console=console)
    errors = [line for line in console if "GL Driver Message" not in line]
    assert not errors, errors
    blue = colour_mask(img, "blue")  # link_3 (URDF forearm_blue): the voxels it hits, and the forearm
    blue[:160] = False  # the caption and its colour key
    scene_x = np.argwhere(colour_mask(img, "obstacle"))[:, 1].mean()
    right = np.argwhere(blue)[:, 1] > scene_x + 150
    assert right.sum() > 500, int(right.sum())
