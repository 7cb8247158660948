"""Tests of cspace_planner.model.scene and the scene readers of cspace_planner.io.

References are independent of the code under test: scipy's Rotation for rpy and
quaternions, corner/rim enumeration for bounds, the extents the test meshes
were built with, and the MoveIt / MotionBenchMaker file layouts as written by
MoveIt's ``saveGeometryToStream`` and robowflex.
"""

from __future__ import annotations

import logging
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from cspace_planner.errors import SceneError
from cspace_planner.io.scene_files import load_scene
from cspace_planner.io.scene_yaml import save_scene
from cspace_planner.model.geometry import Shape, ShapeKind
from cspace_planner.model.scene import Obstacle, Query, Scene


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text).lstrip("\n"))
    return path


def make_box_stl(path: Path, extents) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=extents).export(path)
    return path


def ref_pose(xyz, rot: Rotation) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rot.as_matrix()
    t[:3, 3] = xyz
    return t


PROJECT_YAML = """
obstacles:
  - name: table
    box: {size: [1.0, 0.6, 0.05]}              # full extents, m
    pose: {xyz: [0.5, 0.0, 0.2], rpy: [0.1, -0.2, 0.3]}
  - name: ball
    sphere: {radius: 0.1}
    pose: {xyz: [0.3, 0.3, 0.6]}
  - name: post
    cylinder: {radius: 0.05, length: 0.8}
    pose: {xyz: [0.0, 0.5, 0.4], quat: [0.1, 0.2, 0.3, 0.9]}
  - name: part
    mesh: {file: meshes/part.stl, scale: [2, 1, 0.5]}
    pose: {xyz: [0.4, -0.3, 0.25], rpy: [0, 0, 1.57]}
  - cone: {radius: 1e-1, length: 0.3}
queries:
  - name: over_the_table
    robot: ../robots/paper_arm.urdf
    start: [0.0, 0.3, 0.4]
    goal: [2.5, 0.3, 0.4]
  - name: two_joints
    robot: ../robots/paper_arm.urdf
    start: [0.1, 0.2]
    goal: [0.3, 0.4]
    joints: [shoulder, elbow]
    fixed: {wrist: 0.5}
"""


@pytest.fixture
def project(tmp_path):
    make_box_stl(tmp_path / "scenes" / "meshes" / "part.stl", [0.1, 0.2, 0.3])
    return write(tmp_path, "scenes/demo.yaml", PROJECT_YAML)


# -- the project's YAML ----------------------------------------------------------


def test_project_yaml_shapes_and_poses(project):
    scene = load_scene(project)
    assert scene.source == project
    by = {o.name: o for o in scene.obstacles}
    assert list(by) == ["table", "ball", "post", "part", "obstacle_4"]
    assert by["table"].shape.kind is ShapeKind.BOX and by["table"].shape.size == (1.0, 0.6, 0.05)
    assert by["ball"].shape.radius == 0.1
    assert (by["post"].shape.radius, by["post"].shape.length) == (0.05, 0.8)
    cone = by["obstacle_4"].shape
    assert cone.kind is ShapeKind.CONE and (cone.radius, cone.length) == (0.1, 0.3)
    np.testing.assert_array_equal(by["obstacle_4"].pose, np.eye(4))
    # URDF rpy is fixed-axis x-y-z, i.e. scipy's extrinsic "xyz"
    np.testing.assert_allclose(
        by["table"].pose, ref_pose([0.5, 0, 0.2], Rotation.from_euler("xyz", [0.1, -0.2, 0.3])), atol=1e-12
    )
    np.testing.assert_allclose(by["ball"].pose, ref_pose([0.3, 0.3, 0.6], Rotation.identity()), atol=0)
    np.testing.assert_allclose(
        by["post"].pose, ref_pose([0, 0.5, 0.4], Rotation.from_quat([0.1, 0.2, 0.3, 0.9])), atol=1e-12
    )
    np.testing.assert_allclose(by["part"].pose, ref_pose([0.4, -0.3, 0.25], Rotation.from_euler("z", 1.57)), atol=1e-12)


def test_project_yaml_mesh_scaled_and_relative_to_scene_file(project, tmp_path, monkeypatch):
    # a decoy mesh of another size where a cwd-relative lookup would find it
    make_box_stl(tmp_path / "meshes" / "part.stl", [5.0, 5.0, 5.0])
    monkeypatch.chdir(tmp_path)
    part = next(o for o in load_scene(project).obstacles if o.name == "part")
    v = part.shape.vertices
    half = 0.5 * np.array([0.1, 0.2, 0.3]) * np.array([2, 1, 0.5])
    np.testing.assert_allclose(v.min(axis=0), -half, atol=1e-12)
    np.testing.assert_allclose(v.max(axis=0), half, atol=1e-12)
    assert len(part.shape.faces) == 12
    assert Path(part.shape.source) == project.parent / "meshes" / "part.stl"
    assert part.shape.scale == (2.0, 1.0, 0.5)


def test_project_yaml_queries(project, tmp_path):
    scene = load_scene(project)
    q = scene.query("over_the_table")
    assert q.robot == (tmp_path / "robots" / "paper_arm.urdf").resolve() and q.robot.is_absolute()
    assert q.start == (0.0, 0.3, 0.4) and q.goal == (2.5, 0.3, 0.4)
    assert q.joints is None and q.fixed is None
    q2 = scene.query("two_joints")
    assert q2.joints == ("shoulder", "elbow") and q2.fixed == {"wrist": 0.5}
    with pytest.raises(SceneError, match=r"demo\.yaml.*'nope'.*over_the_table, two_joints"):
        scene.query("nope")


def test_query_check_against(project):
    scene = load_scene(project)
    q = scene.query("over_the_table")
    assert q.check_against(["a", "b", "c"]) == ("a", "b", "c")
    with pytest.raises(
        SceneError,
        match=r"demo\.yaml: query 'over_the_table': start/goal have 3 values but "
        r"the robot has 4",
    ):
        q.check_against(["a", "b", "c", "d"])
    q2 = scene.query("two_joints")
    assert q2.check_against(["shoulder", "elbow", "wrist"]) == ("shoulder", "elbow")
    with pytest.raises(SceneError, match=r"demo\.yaml: query 'two_joints': unknown joint\(s\) wrist"):
        q2.check_against(["shoulder", "elbow"])
    # fixed joints are not planned when joints is not given
    q3 = Query("q3", None, (0.0, 1.0), (1.0, 0.0), None, {"b": 0.2})
    assert q3.check_against(["a", "b", "c"]) == ("a", "c")


def test_bounds_against_corner_and_rim_enumeration():
    rot = Rotation.from_euler("xyz", [0.4, -0.7, 1.1])
    box = Obstacle("b", Shape.box([0.4, 0.2, 0.1]), ref_pose([1, 2, 3], rot))
    cyl = Obstacle("c", Shape.cylinder(0.1, 0.5), ref_pose([-1, 0, 0.5], Rotation.from_euler("y", 0.6)))
    ball = Obstacle("s", Shape.sphere(0.3), ref_pose([0, -2, 0], Rotation.identity()))
    scene = Scene((box, cyl, ball))
    corners = np.array([[x, y, z] for x in (-0.2, 0.2) for y in (-0.1, 0.1) for z in (-0.05, 0.05)])
    pts = [rot.apply(corners) + [1, 2, 3]]
    ang = np.linspace(0, 2 * np.pi, 20001)
    rim = np.stack([0.1 * np.cos(ang), 0.1 * np.sin(ang), np.zeros_like(ang)], axis=1)
    r_c = Rotation.from_euler("y", 0.6)
    for z in (-0.25, 0.25):
        pts.append(r_c.apply(rim + [0, 0, z]) + [-1, 0, 0.5])
    pts += [np.array([[0, -2.3, 0], [0, -1.7, 0], [0.3, -2, 0], [-0.3, -2, 0], [0, -2, 0.3], [0, -2, -0.3]])]
    pts = np.vstack(pts)
    lo, hi = scene.bounds()
    np.testing.assert_allclose(lo, pts.min(axis=0), atol=1e-6)
    np.testing.assert_allclose(hi, pts.max(axis=0), atol=1e-6)
    lo, hi = Scene(()).bounds()
    assert np.all(lo == np.inf) and np.all(hi == -np.inf)


def test_summary_mentions_everything(project):
    text = load_scene(project).summary()
    for word in (
        "demo.yaml",
        "obstacles: 5",
        "box 1",
        "sphere 1",
        "cylinder 1",
        "cone 1",
        "mesh 1",
        "table",
        "post",
        "part.stl",
        "(0.500, 0.000, 0.200)",
        "bounds:",
        "queries: 2",
        "over_the_table",
        "paper_arm.urdf",
        "[2.5, 0.3, 0.4]",
        "shoulder, elbow",
        "wrist=0.5",
    ):
        assert word in text, word
    assert len(text.splitlines()) >= 12


# -- round trip and digest -------------------------------------------------------


def assert_same_obstacles(a: Scene, b: Scene, *, mesh_atol=0.0):
    assert [o.name for o in a.obstacles] == [o.name for o in b.obstacles]
    for x, y in zip(a.obstacles, b.obstacles):
        assert x.shape.kind is y.shape.kind, x.name
        np.testing.assert_allclose(y.pose, x.pose, atol=1e-12, rtol=0, err_msg=x.name)
        for attr in ("size", "radius", "length"):
            assert getattr(x.shape, attr) == getattr(y.shape, attr), (x.name, attr)
        if x.shape.kind is ShapeKind.MESH:

            def tris(s):
                return sorted(sorted(map(tuple, np.round(s.vertices[f] / max(mesh_atol, 1e-12)))) for f in s.faces)

            assert tris(x.shape) == tris(y.shape), x.name


def test_round_trip_project_yaml(project, tmp_path):
    scene = load_scene(project)
    for out in (tmp_path / "scenes" / "copy.yaml", tmp_path / "elsewhere" / "deep" / "copy.yaml"):
        back = load_scene(save_scene(scene, out))
        assert_same_obstacles(scene, back)
        np.testing.assert_array_equal(back.obstacles[3].shape.vertices, scene.obstacles[3].shape.vertices)
        assert back.obstacles[3].shape.scale == (2.0, 1.0, 0.5)
        assert back.queries == scene.queries
        assert back.digest() == scene.digest()
    text = (tmp_path / "scenes" / "copy.yaml").read_text()
    assert "file: meshes/part.stl" in text and "robot: ../robots/paper_arm.urdf" in text


def test_round_trip_inline_mesh_written_as_stl(tmp_path):
    verts = np.array([[0, 0, 0], [0.3, 0, 0], [0, 0.2, 0], [0, 0, 0.1]], float)
    tris = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    pose = ref_pose([0.1, 0.2, 0.3], Rotation.from_euler("xyz", [0.3, 0.2, 0.1]))
    scene = Scene(
        (
            Obstacle("tet ra", Shape.mesh(verts, tris), pose),
            Obstacle(
                "gimbal", Shape.box([1, 2, 3]), ref_pose([0, 0, 0], Rotation.from_euler("xyz", [0.2, np.pi / 2, -0.4]))
            ),
        )
    )
    path = save_scene(scene, tmp_path / "out" / "inline.yaml")
    stl = tmp_path / "out" / "inline_tet_ra.stl"
    assert stl.is_file()
    back = load_scene(path)
    assert Path(back.obstacles[0].shape.source) == stl
    assert_same_obstacles(scene, back, mesh_atol=1e-6)  # STL holds float32


def test_digest(project):
    scene = load_scene(project)
    d = scene.digest()
    assert len(d) == 64 and d == load_scene(project).digest()
    moved = Scene(
        tuple(
            Obstacle(o.name, o.shape, o.pose + np.pad(np.full((3, 1), 1e-3), ((0, 1), (3, 0))))
            if o.name == "ball"
            else o
            for o in scene.obstacles
        )
    )
    assert moved.digest() != d
    bigger = Scene(
        tuple(Obstacle(o.name, Shape.sphere(0.1001), o.pose) if o.name == "ball" else o for o in scene.obstacles)
    )
    assert bigger.digest() != d
    part = next(o for o in scene.obstacles if o.name == "part")
    v = np.array(part.shape.vertices)
    v[0, 0] += 1e-6
    bent = Scene(
        tuple(Obstacle(o.name, Shape.mesh(v, o.shape.faces), o.pose) if o is part else o for o in scene.obstacles)
    )
    assert bent.digest() != d
    assert Scene(scene.obstacles, ()).digest() == d  # queries excluded


# -- MoveIt .scene text --------------------------------------------------------------

NEW_SCENE = """
pick_place_scene
* table
0.6 0 0.4
0 0 0.38268343 0.92387953
2
box
1.2 0.8 0.04
0 0 0.36
0 0 0 1
0.5 0.5 0.5 1
cylinder
0.02 0.72
0.55 0.35 0
0 0 0 1
0.5 0.5 0.5 1
1
top
0 0 0.38
0 0 0 1
* bottle
0.5 -0.2 0.5
0 0 0 1
1
cone
0.04 0.2
0 0 0
0.70710678 0 0 0.70710678
0 0 0 0
0
* ball
0 0 0
0 0 0 1
1
sphere
0.07
0.3 0.1 1.2
0 0 0 1
0 0 0 0
0
* wedge
0 0.3 0.2
0 0 0 1
1
mesh
4 4
0 0 0
0.2 0 0
0 0.1 0
0 0 0.05
0 2 1
0 1 3
0 3 2
1 2 3
0 0 0.1
0 0 0 1
0 0 0 0
0
.
"""

OLD_SCENE = """
old_scene
* foo
1
box
2.58 1.36 0.31
1.49257 1.00222 0.170051
0 0 4.16377e-05 1
0 0 1 0.3
* bar
1
cylinder
0.02 0.0001
0.453709 0.499136 0.355051
0 0 0.0241 0.99971
0 0 1 0.3
.
"""


def test_scene_text_new_format(tmp_path):
    scene = load_scene(write(tmp_path, "pick.scene", NEW_SCENE))
    by = {o.name: o for o in scene.obstacles}
    assert list(by) == ["table_0", "table_1", "bottle", "ball", "wedge"]
    assert by["table_0"].shape.size == (1.2, 0.8, 0.04)
    # saveAsText writes radius then length
    assert (by["table_1"].shape.radius, by["table_1"].shape.length) == (0.02, 0.72)
    assert (by["bottle"].shape.kind, by["bottle"].shape.radius, by["bottle"].shape.length) == (
        ShapeKind.CONE,
        0.04,
        0.2,
    )
    r_obj = Rotation.from_quat([0, 0, 0.38268343, 0.92387953])
    t_obj = np.array([0.6, 0, 0.4])
    np.testing.assert_allclose(by["table_0"].pose, ref_pose(t_obj + r_obj.apply([0, 0, 0.36]), r_obj), atol=1e-9)
    np.testing.assert_allclose(by["table_1"].pose, ref_pose(t_obj + r_obj.apply([0.55, 0.35, 0]), r_obj), atol=1e-9)
    np.testing.assert_allclose(
        by["bottle"].pose, ref_pose([0.5, -0.2, 0.5], Rotation.from_quat([0.70710678, 0, 0, 0.70710678])), atol=1e-8
    )
    np.testing.assert_allclose(by["ball"].pose[:3, 3], [0.3, 0.1, 1.2])
    wedge = by["wedge"].shape
    np.testing.assert_array_equal(wedge.vertices, [[0, 0, 0], [0.2, 0, 0], [0, 0.1, 0], [0, 0, 0.05]])
    np.testing.assert_array_equal(wedge.faces, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    np.testing.assert_allclose(by["wedge"].pose[:3, 3], [0, 0.3, 0.3])
    assert scene.queries == ()
    back = load_scene(save_scene(scene, tmp_path / "pick.yaml"))
    assert_same_obstacles(scene, back, mesh_atol=1e-6)


def test_scene_text_old_format(tmp_path):
    scene = load_scene(write(tmp_path, "old.scene", OLD_SCENE))
    foo, bar = scene.obstacles
    assert (foo.name, bar.name) == ("foo", "bar")
    assert foo.shape.size == (2.58, 1.36, 0.31)
    assert (bar.shape.radius, bar.shape.length) == (0.02, 0.0001)
    np.testing.assert_allclose(
        foo.pose, ref_pose([1.49257, 1.00222, 0.170051], Rotation.from_quat([0, 0, 4.16377e-05, 1])), atol=1e-12
    )
    np.testing.assert_allclose(
        bar.pose, ref_pose([0.453709, 0.499136, 0.355051], Rotation.from_quat([0, 0, 0.0241, 0.99971])), atol=1e-12
    )


def test_scene_text_detected_by_content(tmp_path):
    scene = load_scene(write(tmp_path, "exported_scene.txt", OLD_SCENE))
    assert [o.name for o in scene.obstacles] == ["foo", "bar"]


# -- MoveIt PlanningScene YAML --------------------------------------------------------

# robowflex / MotionBenchMaker dialect: type names, list-form points and quaternions
MBM_YAML = """
name: bookshelf
robot_model_name: panda
world:
  collision_objects:
    - header:
        frame_id: base_link
      id: Can1
      primitives:
        - type: cylinder
          dimensions: [0.14, 0.03]
      primitive_poses:
        - position: [0.9, 0, 1.08]
          orientation: [0, 0, 0, 1]
    - header:
        frame_id: base_link
      id: shelf
      primitives:
        - type: box
          dimensions: [1.2, 1, 0.04]
        - type: box
          dimensions: [1.2, 0.04, 0.34]
      primitive_poses:
        - position: [1, 0, 1]
          orientation: [0, 0, 0, 1]
        - position: [1, -0.5, 1.15]
          orientation: [0, 0, 0.2588190451, 0.9659258263]
    - header:
        frame_id: base_link
      id: bin
      meshes:
        - resource: meshes/bin.stl
          dimensions: [1, 2, 1]
      mesh_poses:
        - position: [0.2, 0.2, 0.2]
          orientation: [0, 0, 0, 1]
"""

# rosmsg / ros2 echo dialect: integer types, mapping points, object pose, operations
ROS_YAML = """
scene:
  name: ros_scene
  world:
    collision_objects:
      - id: stand
        header: {frame_id: world}
        pose:
          position: {x: 0.5, y: 0.0, z: 0.1}
          orientation: {x: 0.0, y: 0.0, z: 0.7071067811865476, w: 0.7071067811865476}
        primitives:
          - type: 3
            dimensions: [0.5, 0.05]
          - type: 4
            dimensions: [0.2, 0.08]
          - type: 2
            dimensions: [0.06]
        primitive_poses:
          - position: {x: 0.0, y: 0.0, z: 0.25}
            orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
          - position: {x: 0.1, y: 0.0, z: 0.0}
            orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
          - position: {x: 0.0, y: 0.2, z: 0.0}
            orientation: {x: 0.0, y: 0.0, z: 0.0, w: 0.0}
        meshes:
          - triangles:
              - vertex_indices: [0, 1, 2]
              - vertex_indices: [0, 1, 3]
            vertices:
              - {x: 0.0, y: 0.0, z: 0.0}
              - {x: 0.1, y: 0.0, z: 0.0}
              - {x: 0.0, y: 0.1, z: 0.0}
              - {x: 0.0, y: 0.0, z: 0.1}
        mesh_poses:
          - position: {x: 0.0, y: 0.0, z: 1.0}
            orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
        operation: 0
      - id: gone
        primitives:
          - type: 1
            dimensions: [1, 1, 1]
        primitive_poses:
          - position: {x: 0, y: 0, z: 0}
            orientation: {x: 0, y: 0, z: 0, w: 1}
        operation: 1
"""


def test_planning_scene_yaml_motionbenchmaker(tmp_path):
    make_box_stl(tmp_path / "meshes" / "bin.stl", [0.2, 0.1, 0.3])
    scene = load_scene(write(tmp_path, "scene0001.yaml", MBM_YAML))
    by = {o.name: o for o in scene.obstacles}
    assert list(by) == ["Can1", "shelf_0", "shelf_1", "bin"]
    # SolidPrimitive: CYLINDER_HEIGHT = 0, CYLINDER_RADIUS = 1 (a can 14 cm tall, 3 cm radius)
    assert (by["Can1"].shape.radius, by["Can1"].shape.length) == (0.03, 0.14)
    assert by["shelf_1"].shape.size == (1.2, 0.04, 0.34)
    np.testing.assert_allclose(
        by["shelf_1"].pose, ref_pose([1, -0.5, 1.15], Rotation.from_euler("z", np.pi / 6)), atol=1e-9
    )
    v = by["bin"].shape.vertices
    np.testing.assert_allclose(v.max(axis=0) - v.min(axis=0), [0.2, 0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(by["bin"].pose[:3, 3], [0.2, 0.2, 0.2])
    back = load_scene(save_scene(scene, tmp_path / "copy.yaml"))
    assert_same_obstacles(scene, back)


def test_planning_scene_yaml_ros_style(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="cspace_planner.io.scene_moveit"):
        scene = load_scene(write(tmp_path, "ros.yaml", ROS_YAML))
    assert "REMOVE" in caplog.text and "gone" in caplog.text
    by = {o.name: o for o in scene.obstacles}
    assert list(by) == ["stand_0", "stand_1", "stand_2", "stand_3"]
    cyl, cone, ball, mesh = (by["stand_%d" % i] for i in range(4))
    assert (cyl.shape.radius, cyl.shape.length) == (0.05, 0.5)
    assert (cone.shape.kind, cone.shape.radius, cone.shape.length) == (ShapeKind.CONE, 0.08, 0.2)
    assert ball.shape.radius == 0.06
    r_obj = Rotation.from_euler("z", np.pi / 2)
    t_obj = np.array([0.5, 0, 0.1])
    np.testing.assert_allclose(cyl.pose, ref_pose(t_obj + r_obj.apply([0, 0, 0.25]), r_obj), atol=1e-12)
    np.testing.assert_allclose(cone.pose, ref_pose(t_obj + r_obj.apply([0.1, 0, 0]), r_obj), atol=1e-12)
    # an all-zero quaternion (an unset message) is identity, as in MoveIt
    np.testing.assert_allclose(ball.pose, ref_pose(t_obj + r_obj.apply([0, 0.2, 0]), r_obj), atol=1e-12)
    np.testing.assert_array_equal(mesh.shape.faces, [[0, 1, 2], [0, 1, 3]])
    np.testing.assert_allclose(mesh.pose[:3, 3], [0.5, 0, 1.1], atol=1e-12)


def test_planning_scene_yaml_top_level_collision_objects(tmp_path):
    text = """
    collision_objects:
      - id: workspace_platform
        header: {frame_id: world}
        primitives:
          - type: 1  # BOX
            dimensions: [3.0, 3.0, 0.01]
        primitive_poses:
          - position: {x: 0.0, y: 0.0, z: -0.015}
            orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
        operation: 0  # ADD
      - id: workspace_platform
        primitives:
          - type: sphere
            dimensions: [0.1]
        primitive_poses:
          - position: [0, 0, 1]
            orientation: [0, 0, 0, 1]
        operation: append
    """
    scene = load_scene(write(tmp_path, "platform.yaml", text))
    assert [o.name for o in scene.obstacles] == ["workspace_platform_0", "workspace_platform_1"]
    assert scene.obstacles[0].shape.size == (3.0, 3.0, 0.01)
    np.testing.assert_allclose(scene.obstacles[1].pose[:3, 3], [0, 0, 1])


# -- bad input --------------------------------------------------------------------------


def obstacle_yaml(body: str) -> str:
    return "obstacles:\n  - name: ok\n    sphere: {radius: 0.1}\n" + body


BAD_PROJECT = [
    # (case, text, expected message fragment after the file name)
    (
        "unknown kind",
        obstacle_yaml("""\
  - name: pyr
    pyramid: {size: 1}
"""),
        r":4: obstacle 'pyr': unknown key\(s\) pyramid",
    ),
    (
        "no shape",
        obstacle_yaml("""\
  - name: nothing
    pose: {xyz: [0, 0, 0]}
"""),
        r":4: obstacle 'nothing': needs exactly one shape",
    ),
    (
        "negative box",
        obstacle_yaml("""\
  - name: neg
    box: {size: [1, -1, 1]}
"""),
        r":5: obstacle 'neg': box size must be positive",
    ),
    (
        "zero radius",
        obstacle_yaml("""\
  - name: zero
    sphere: {radius: 0}
"""),
        r":5: obstacle 'zero': sphere radius must be positive",
    ),
    (
        "missing length",
        obstacle_yaml("""\
  - name: stub
    cylinder: {radius: 0.1}
"""),
        r":5: obstacle 'stub': cylinder needs length, radius \(missing: length\)",
    ),
    (
        "non-number dimension",
        obstacle_yaml("""\
  - name: word
    cone: {radius: wide, length: 1}
"""),
        r":5: obstacle 'word': cone radius must be a number, got 'wide'",
    ),
    (
        "missing mesh",
        obstacle_yaml("""\
  - name: ghost
    mesh: {file: meshes/ghost.stl}
"""),
        r":5: obstacle 'ghost': mesh file .*ghost\.stl not found",
    ),
    (
        "short xyz",
        obstacle_yaml("""\
  - name: flat
    box: {size: [1, 1, 1]}
    pose: {xyz: [0, 0]}
"""),
        r":6: obstacle 'flat': pose xyz must be a list of 3 numbers",
    ),
    (
        "rpy non-number",
        obstacle_yaml("""\
  - name: tilt
    box: {size: [1, 1, 1]}
    pose: {rpy: [0, abc, 0]}
"""),
        r":6: obstacle 'tilt': pose rpy must be a number, got 'abc'",
    ),
    (
        "quat length",
        obstacle_yaml("""\
  - name: q
    box: {size: [1, 1, 1]}
    pose: {quat: [0, 0, 1]}
"""),
        r":6: obstacle 'q': pose quat \[x, y, z, w\] must be a list of 4 numbers",
    ),
    (
        "pose typo",
        obstacle_yaml("""\
  - name: typo
    box: {size: [1, 1, 1]}
    pose: {pos: [1, 0, 0]}
"""),
        r":6: obstacle 'typo': unknown pose key\(s\) pos",
    ),
    (
        "duplicate name",
        obstacle_yaml("""\
  - name: ok
    box: {size: [1, 1, 1]}
"""),
        r": obstacle 'ok': the name is used twice",
    ),
    (
        "yaml syntax",
        obstacle_yaml("""\
  - name: broken
    box: {size: [1, 1, 1]]
"""),
        r":5: YAML does not parse",
    ),
    (
        "query lengths",
        obstacle_yaml("""\
queries:
  - name: q1
    start: [0, 0, 0]
    goal: [1, 1]
"""),
        r":5: query 'q1': start has 3 values but goal has 2",
    ),
    (
        "query joints",
        obstacle_yaml("""\
queries:
  - name: q2
    start: [0, 0]
    goal: [1, 1]
    joints: [a, b, c]
"""),
        r":5: query 'q2': joints names 3 joints but start/goal have 2 values",
    ),
    (
        "query non-number",
        obstacle_yaml("""\
queries:
  - name: q3
    start: [0, x]
    goal: [1, 1]
"""),
        r":6: query 'q3' start must be a number, got 'x'",
    ),
    (
        "top-level typo",
        "obstacle:\n  - name: a\n    sphere: {radius: 1}\n",
        r": no 'obstacles:' and no MoveIt 'collision_objects:' found",
    ),
    ("empty file", "", r": expected a YAML mapping"),
]


@pytest.mark.parametrize("case,text,fragment", BAD_PROJECT, ids=[c[0] for c in BAD_PROJECT])
def test_bad_project_yaml(tmp_path, case, text, fragment):
    path = write(tmp_path, "bad_scene.yaml", text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert re.search(fragment, msg), msg


def test_yaml_error_line_is_the_offending_line(tmp_path):
    text = "obstacles:\n  - name: a\n    sphere: {radius: 0.1}\n  - name: b\n\tbox: {size: [1, 1, 1]}\n"
    path = write(tmp_path, "tabs.yaml", text)
    with pytest.raises(SceneError, match=r"tabs\.yaml:5: YAML does not parse"):
        load_scene(path)


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match=r"nowhere\.yaml: scene file not found"):
        load_scene(tmp_path / "nowhere.yaml")


def scene_text_with(lines_of_object: str) -> str:
    return "bad_scene\n* thing\n" + textwrap.dedent(lines_of_object) + ".\n"


BAD_TEXT = [
    (
        "unknown kind",
        scene_text_with("0 0 0\n0 0 0 1\n1\npyramid\n1 1 1\n0 0 0\n0 0 0 1\n0 0 0 0\n0\n"),
        r":6: obstacle 'thing': unknown shape type 'pyramid'",
    ),
    (
        "negative radius",
        scene_text_with("0 0 0\n0 0 0 1\n1\ncylinder\n-0.1 1\n0 0 0\n0 0 0 1\n0 0 0 0\n0\n"),
        r":7: obstacle 'thing': cylinder radius must be positive",
    ),
    (
        "zero box",
        scene_text_with("1\nbox\n1 0 1\n0 0 0\n0 0 0 1\n0 0 0 0\n"),
        r":5: obstacle 'thing': box size must be positive",
    ),
    (
        "non-number pose",
        scene_text_with("0 0 zero\n0 0 0 1\n1\nsphere\n1\n0 0 0\n0 0 0 1\n0 0 0 0\n0\n"),
        r":3: obstacle 'thing': object pose position must be a number, got 'zero'",
    ),
    (
        "short pose",
        scene_text_with("0 0 0\n0 0 0 1\n1\nsphere\n1\n0 0 0\n0 0 1\n0 0 0 0\n0\n"),
        # the colour and subframe count fill in the short quaternion, so the stream runs out at the '.'
        r":12: obstacle 'thing': expected subframe count, found the end marker '.'",
    ),
    (
        "truncated mesh",
        scene_text_with("0 0 0\n0 0 0 1\n1\nmesh\n3 1\n0 0 0\n1 0 0\n0 1 0\n0 1\n"),
        r":12: obstacle 'thing': mesh triangle vertex index must be a non-negative integer, got '.'"
        r"|obstacle 'thing': expected mesh triangle vertex index",
    ),
    (
        "mesh index",
        scene_text_with("0 0 0\n0 0 0 1\n1\nmesh\n3 1\n0 0 0\n1 0 0\n0 1 0\n0 1 5\n0 0 0\n0 0 0 1\n0 0 0 0\n0\n"),
        r":6: obstacle 'thing': mesh triangle index out of range 0..2",
    ),
    (
        "no end marker",
        "bad_scene\n* thing\n1\nsphere\n1\n0 0 0\n0 0 0 1\n0 0 0 0\n",
        r":8: the file ends before the closing '.' line",
    ),
    (
        "plane",
        scene_text_with("1\nplane\n0 0 1 0\n0 0 0\n0 0 0 1\n0 0 0 0\n"),
        r":4: obstacle 'thing': plane shapes are not supported",
    ),
]


@pytest.mark.parametrize("case,text,fragment", BAD_TEXT, ids=[c[0] for c in BAD_TEXT])
def test_bad_scene_text(tmp_path, case, text, fragment):
    path = write(tmp_path, "bad.scene", text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert re.search(fragment, msg), msg


def collision_object(body: str) -> str:
    return "world:\n  collision_objects:\n    - id: thing\n" + textwrap.indent(textwrap.dedent(body), "      ")


BAD_PS = [
    (
        "unknown type",
        collision_object("""\
primitives:
  - type: 7
    dimensions: [1]
primitive_poses:
  - position: [0, 0, 0]
"""),
        r":5: obstacle 'thing': unknown primitive type 7",
    ),
    (
        "missing dimension",
        collision_object("""\
primitives:
  - type: cylinder
    dimensions: [0.5]
primitive_poses:
  - position: [0, 0, 0]
"""),
        r":5: obstacle 'thing': cylinder needs 2 dimensions",
    ),
    (
        "negative dimension",
        collision_object("""\
primitives:
  - type: 2
    dimensions: [-0.5]
primitive_poses:
  - position: [0, 0, 0]
"""),
        r":5: obstacle 'thing': sphere dimension must be positive",
    ),
    (
        "pose count",
        collision_object("""\
primitives:
  - type: 2
    dimensions: [0.5]
"""),
        r":3: obstacle 'thing': 1 primitives but 0 primitive_poses",
    ),
    (
        "bad position",
        collision_object("""\
primitives:
  - type: 2
    dimensions: [0.5]
primitive_poses:
  - position: [0, 0]
"""),
        r":8: obstacle 'thing': pose position must be a list of 3 numbers",
    ),
    (
        "missing mesh file",
        collision_object("""\
meshes:
  - resource: meshes/none.stl
mesh_poses:
  - position: [0, 0, 0]
"""),
        r":5: obstacle 'thing': mesh file .*none\.stl not found",
    ),
    (
        "bad operation",
        collision_object("""\
primitives: []
operation: explode
"""),
        r":3: obstacle 'thing': unknown operation 'explode'",
    ),
]


@pytest.mark.parametrize("case,text,fragment", BAD_PS, ids=[c[0] for c in BAD_PS])
def test_bad_planning_scene_yaml(tmp_path, case, text, fragment):
    path = write(tmp_path, "bad_ps.yaml", text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert re.search(fragment, msg), msg


def test_obstacle_rejects_bad_pose():
    with pytest.raises(SceneError, match="'b'.*\\(4, 4\\)"):
        Obstacle("b", Shape.sphere(1.0), np.eye(3))
    skew = np.eye(4)
    skew[0, 1] = 0.5
    with pytest.raises(SceneError, match="'b'.*rotation"):
        Obstacle("b", Shape.sphere(1.0), skew)


def test_scene_rejects_duplicate_names():
    ob = Obstacle("a", Shape.sphere(1.0), np.eye(4))
    with pytest.raises(SceneError, match="two obstacle entries are named 'a'"):
        Scene((ob, ob))


# -- untrusted input: every bad value is one SceneError naming file, obstacle/query, field --
#
# python-fcl crashes the process on non-finite or huge numbers, so every number is
# checked where a file gives it: dimensions in (0, 1e3] m, positions within 1e4 m,
# rpy within 1e3 rad, quaternion components within 1e3 and not zero, mesh scales in
# (0, 1e3], joint values within 1e3. Each case below must be refused with a SceneError.


def ascii_stl(path: Path, triangles) -> Path:
    """An ASCII STL written by hand (so that NaN and degenerate facets get through)."""
    lines = ["solid t"]
    for tri in triangles:
        lines += ["facet normal 0 0 0", "outer loop"] + ["vertex %s %s %s" % tuple(v) for v in tri]
        lines += ["endloop", "endfacet"]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines + ["endsolid t"]) + "\n")
    return path


def ps_object(body: str, pose: str = "") -> str:
    return collision_object(pose + textwrap.dedent(body))


UNTRUSTED_YAML = [
    # (case, file text, message fragment after the file name)
    (
        "box size 1e200",
        obstacle_yaml("  - name: huge\n    box: {size: [1e200, 1, 1]}\n"),
        r":5: obstacle 'huge': box size must be positive, from 1e-09 to 1000 m, got '?1e\+?200",
    ),
    (
        "sphere radius 1e20",
        obstacle_yaml("  - name: huge\n    sphere: {radius: 1.0e+20}\n"),
        r":5: obstacle 'huge': sphere radius must be positive, from 1e-09 to 1000 m",
    ),
    (
        "sphere radius 1e-300",
        obstacle_yaml("  - name: tiny\n    sphere: {radius: 1.0e-300}\n"),
        r":5: obstacle 'tiny': sphere radius must be positive, from 1e-09 to 1000 m, got 1e-300",
    ),
    (
        "mesh scale 1e-300",
        obstacle_yaml("  - name: m\n    mesh: {file: part.stl, scale: 1.0e-300}\n"),
        r":5: obstacle 'm': mesh scale must be positive, from 1e-09 to 1000, got 1e-300",
    ),
    (
        "mesh scaled below 1e-9 m",
        obstacle_yaml("  - name: m\n    mesh: {file: part.stl, scale: 2.0e-9}\n"),
        r":5: obstacle 'm': mesh file .*part\.stl \(scale \[2e-09, 2e-09, 2e-09\]\): mesh is 6e-10 m across",
    ),
    (
        "cone length nan",
        obstacle_yaml("  - name: c\n    cone: {radius: 0.1, length: .nan}\n"),
        r":5: obstacle 'c': cone length must be finite, got nan",
    ),
    (
        "xyz 1e200",
        obstacle_yaml("  - name: far\n    sphere: {radius: 0.1}\n    pose: {xyz: [1e200, 0, 0]}\n"),
        r":6: obstacle 'far': pose xyz must be finite and within \+-10000 m, got '?1e\+?200",
    ),
    (
        "xyz 2**63",
        obstacle_yaml("  - name: far\n    sphere: {radius: 0.1}\n    pose: {xyz: [0, 9223372036854775808, 0]}\n"),
        r":6: obstacle 'far': pose xyz must be finite and within \+-10000 m",
    ),
    (
        "xyz int beyond float",
        obstacle_yaml("  - name: far\n    sphere: {radius: 0.1}\n    pose: {xyz: [%s, 0, 0]}\n" % ("9" * 400)),
        r":6: obstacle 'far': pose xyz must be finite and within \+-10000 m, got 9999",
    ),
    (
        "xyz on its own line",
        obstacle_yaml(
            "  - name: far\n    sphere: {radius: 0.1}\n    pose:\n      rpy: [0, 0, 0]\n      xyz: [0, 0, .inf]\n"
        ),
        r":8: obstacle 'far': pose xyz must be finite and within \+-10000 m, got inf",
    ),
    (
        "rpy 1e300",
        obstacle_yaml("  - name: spin\n    sphere: {radius: 0.1}\n    pose: {rpy: [0, 1e300, 0]}\n"),
        r":6: obstacle 'spin': pose rpy must be finite and within \+-1000 rad",
    ),
    (
        "rpy nan",
        obstacle_yaml("  - name: spin\n    sphere: {radius: 0.1}\n    pose: {rpy: [0, .nan, 0]}\n"),
        r":6: obstacle 'spin': pose rpy must be finite",
    ),
    (
        "quat tiny",
        obstacle_yaml("  - name: q\n    box: {size: [1, 1, 1]}\n    pose: {quat: [1e-300, 0, 0, 0]}\n"),
        r":6: obstacle 'q': quaternion is zero",
    ),
    (
        "quat zero",
        obstacle_yaml("  - name: q\n    box: {size: [1, 1, 1]}\n    pose: {quat: [0, 0, 0, 0]}\n"),
        r":6: obstacle 'q': quaternion is zero",
    ),
    (
        "quat huge",
        obstacle_yaml("  - name: q\n    box: {size: [1, 1, 1]}\n    pose: {quat: [1e300, 0, 0, 1]}\n"),
        r":6: obstacle 'q': pose quat \[x, y, z, w\] must be finite and within \+-1000, got '?1e\+?300",
    ),
    (
        "mesh scale 1e200",
        obstacle_yaml("  - name: m\n    mesh: {file: part.stl, scale: [1e200, 1, 1]}\n"),
        r":5: obstacle 'm': mesh scale must be positive, from 1e-09 to 1000, got '?1e\+?200",
    ),
    (
        "mesh scale nan",
        obstacle_yaml("  - name: m\n    mesh: {file: part.stl, scale: .nan}\n"),
        r":5: obstacle 'm': mesh scale must be finite, got nan",
    ),
    (
        "mesh scale bool",
        obstacle_yaml("  - name: m\n    mesh: {file: part.stl, scale: [1, true, 1]}\n"),
        r":5: obstacle 'm': mesh scale must be a number, got True",
    ),
    (
        "mesh scaled beyond 1e3 m",
        obstacle_yaml("  - name: m\n    mesh: {file: big.stl, scale: 999}\n"),
        r":5: obstacle 'm': mesh file .*big\.stl \(scale \[999, 999, 999\]\): mesh reaches 2e\+03 m "
        r"from its frame \(more than 1000 m\)",
    ),
    (
        "mesh file with a NaN vertex",
        obstacle_yaml("  - name: m\n    mesh: {file: nan.stl}\n"),
        r":5: obstacle 'm': mesh file .*nan\.stl has non-finite vertex coordinates",
    ),
    (
        "mesh file of flat triangles",
        obstacle_yaml("  - name: m\n    mesh: {file: flat.stl}\n"),
        r":5: obstacle 'm': mesh file .*flat\.stl.*no triangle of non-zero area",
    ),
    (
        "mesh file of garbage",
        obstacle_yaml("  - name: m\n    mesh: {file: garbage.stl}\n"),
        r":5: obstacle 'm': (cannot read mesh file|mesh file .*garbage\.stl has no triangles)",
    ),
    (
        "mesh file empty",
        obstacle_yaml("  - name: m\n    mesh: {file: empty.stl}\n"),
        r":5: obstacle 'm': (cannot read mesh file|mesh file .*empty\.stl has no triangles)",
    ),
    (
        "mesh file not a mesh",
        obstacle_yaml("  - name: m\n    mesh: {file: words.obj}\n"),
        r":5: obstacle 'm': (cannot read mesh file|mesh file .*words\.obj has no triangles)",
    ),
    (
        "mesh file is a folder",
        obstacle_yaml("  - name: m\n    mesh: {file: folder}\n"),
        r":5: obstacle 'm': mesh file .*folder not found",
    ),
    (
        "mesh file name too long",
        obstacle_yaml("  - name: m\n    mesh: {file: %s.stl}\n" % ("x" * 5000)),
        r":5: obstacle 'm': mesh file .*xxx\.stl not found",
    ),
    (
        "list for a mapping",
        obstacle_yaml("  - name: l\n    box: [1, 1, 1]\n"),
        r":5: obstacle 'l': box must be a mapping of its dimensions, got \[1, 1, 1\]",
    ),
    (
        "None size",
        obstacle_yaml("  - name: n\n    box: {size: null}\n"),
        r":5: obstacle 'n': box size must be a list of 3 numbers, got None",
    ),
    (
        "date for a number",
        obstacle_yaml("  - name: d\n    sphere: {radius: 2001-12-14}\n"),
        r":5: obstacle 'd': sphere radius must be a number, got datetime\.date",
    ),
    (
        "bytes for a number",
        obstacle_yaml("  - name: b\n    sphere: {radius: !!binary AAAA}\n"),
        r":5: obstacle 'b': sphere radius must be a number, got b",
    ),
    (
        "integer of 5000 digits",
        obstacle_yaml("  - name: big\n    sphere: {radius: %s}\n" % ("1" * 5000)),
        r":? YAML does not parse: .*(digits|limit)",
    ),
    (
        "nested too deeply",
        "obstacles: " + "[" * 5000 + "]" * 5000 + "\n",
        r": YAML does not parse: (nested too deeply|.*maximum nesting depth)",
    ),
    ("NUL bytes", "obstacles: []\n\x00\x00\n", r": not a text file \(it holds NUL bytes\)"),
    (
        "query start 1e4",
        obstacle_yaml("queries:\n  - name: q\n    start: [0, 1.0e+4]\n    goal: [0, 0]\n"),
        r":6: query 'q' start must be finite and within \+-1000 \(rad or m\), got 10000",
    ),
    (
        "query goal huge int",
        obstacle_yaml("queries:\n  - name: q\n    start: [0, 0]\n    goal: [0, %s]\n" % ("9" * 400)),
        r":7: query 'q' goal must be finite and within \+-1000 \(rad or m\), got 9999",
    ),
    (
        "query fixed nan",
        obstacle_yaml("queries:\n  - name: q\n    start: [0]\n    goal: [1]\n    fixed:\n      elbow: .nan\n"),
        r":9: query 'q' fixed elbow must be finite and within \+-1000 \(rad or m\), got nan",
    ),
    (
        "query fixed key not a name",
        obstacle_yaml("queries:\n  - name: q\n    start: [0]\n    goal: [1]\n    fixed: {yes: 0}\n"),
        r":8: query 'q': fixed: joint names must be strings, got True",
    ),
    (
        "query start a mapping",
        obstacle_yaml("queries:\n  - name: q\n    start: {a: 1}\n    goal: [1]\n"),
        r":6: query 'q': start must be a non-empty list of joint values, got \{'a': 1\}",
    ),
    (
        "include list of mappings",
        "include: [{a: 1}]\n",
        r":1: include: expected a file name or a list of file names, got \[\{'a': 1\}\]",
    ),
    (
        "include missing file",
        "obstacles: []\ninclude: nowhere.yaml\n",
        r":2: include: .*nowhere\.yaml: scene file not found",
    ),
]


@pytest.fixture
def untrusted_folder(tmp_path):
    make_box_stl(tmp_path / "part.stl", [0.1, 0.2, 0.3])
    make_box_stl(tmp_path / "big.stl", [4, 4, 4])
    # one good facet and one with a NaN vertex (trimesh's processing would drop the second silently)
    tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]], dtype="<f4")
    body = b"".join(np.zeros(3, "<f4").tobytes() + t.tobytes() + b"\0\0" for t in tri)
    (tmp_path / "nan.stl").write_bytes(b"\0" * 80 + np.uint32(len(tri)).tobytes() + body)
    ascii_stl(tmp_path / "flat.stl", [[(0, 0, 0), (1, 0, 0), (2, 0, 0)], [(0, 0, 0), (0, 0, 0), (3, 0, 0)]])
    (tmp_path / "garbage.stl").write_bytes(bytes(range(256)) * 3)
    (tmp_path / "empty.stl").write_bytes(b"")
    (tmp_path / "words.obj").write_text("this is not a mesh\n")
    (tmp_path / "folder").mkdir()
    return tmp_path


def assert_scene_error(path: Path, fragment: str):
    with pytest.raises(SceneError) as info:
        load_scene(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert re.search(fragment, msg), msg
    assert "\n" not in msg, msg


@pytest.mark.parametrize("case,text,fragment", UNTRUSTED_YAML, ids=[c[0] for c in UNTRUSTED_YAML])
def test_untrusted_project_yaml(untrusted_folder, case, text, fragment):
    path = untrusted_folder / "scene.yaml"
    path.write_text(text)
    assert_scene_error(path, fragment)


UNTRUSTED_PS = [
    (
        "primitive type [1]",
        ps_object("primitives:\n  - type: [1]\n    dimensions: [1, 1, 1]\nprimitive_poses:\n  - position: [0, 0, 0]\n"),
        r":5: obstacle 'thing': unknown primitive type \[1\]",
    ),
    (
        "primitive type a mapping",
        ps_object(
            "primitives:\n  - type: {box: 1}\n    dimensions: [1, 1, 1]\nprimitive_poses:\n  - position: [0, 0, 0]\n"
        ),
        r":5: obstacle 'thing': unknown primitive type \{'box': 1\}",
    ),
    (
        "primitive type superscript digit",
        ps_object("primitives:\n  - type: '\u00b2'\n    dimensions: [1]\nprimitive_poses:\n  - position: [0, 0, 0]\n"),
        r":5: obstacle 'thing': unknown primitive type '\u00b2'",
    ),
    (
        "operation superscript digit",
        ps_object("primitives: []\noperation: '\u00b9'\n"),
        r":3: obstacle 'thing': unknown operation '\u00b9'",
    ),
    (
        "operation a list",
        ps_object("primitives: []\noperation: [0]\n"),
        r":3: obstacle 'thing': unknown operation \[0\]",
    ),
    (
        "id a list",
        "world:\n  collision_objects:\n    - id: [1, 2]\n      primitives: []\n",
        r":3: collision object 0: id must be a string, got \[1, 2\]",
    ),
    (
        "box dimension 1e20",
        ps_object(
            "primitives:\n  - type: 1\n    dimensions: [1.0e+20, 1, 1]\nprimitive_poses:\n  - position: [0, 0, 0]\n"
        ),
        r":5: obstacle 'thing': box dimension must be positive, from 1e-09 to 1000 m, got 1e\+20",
    ),
    (
        "position 1e200",
        ps_object(
            "primitives:\n  - type: 2\n    dimensions: [0.1]\nprimitive_poses:\n  - position: {x: 1e200, y: 0, z: 0}\n"
        ),
        r":8: obstacle 'thing': pose position must be finite and within \+-10000 m, got '?1e\+?200",
    ),
    (
        "orientation tiny",
        ps_object(
            "primitives:\n  - type: 2\n    dimensions: [0.1]\nprimitive_poses:\n  - orientation: [1e-300, 0, 0, 0]\n"
        ),
        r":8: obstacle 'thing': quaternion is zero",
    ),
    (
        "object pose beyond with shape pose",
        ps_object(
            "pose: {position: [9000, 0, 0]}\nprimitives:\n  - type: 2\n    dimensions: [0.1]\n"
            "primitive_poses:\n  - position: [9000, 0, 0]\n"
        ),
        r": obstacle 'thing': position 18000 0 0 is beyond 10000 m of the world origin",
    ),
    (
        "mesh vertex 1e200",
        ps_object(
            "meshes:\n  - triangles: [[0, 1, 2]]\n    vertices: [[0, 0, 0], [1e200, 0, 0], [0, 1, 0]]\n"
            "mesh_poses:\n  - position: [0, 0, 0]\n"
        ),
        r":5: obstacle 'thing': mesh vertex must be finite and within \+-1000 m, got '?1e\+?200",
    ),
    (
        "mesh index 1e300",
        ps_object(
            "meshes:\n  - triangles: [[0, 1, 1e300]]\n    vertices: [[0, 0, 0], [1, 0, 0], [0, 1, 0]]\n"
            "mesh_poses:\n  - position: [0, 0, 0]\n"
        ),
        r":5: obstacle 'thing': mesh triangle vertex index must be an integer in 0..2, got '?1e\+?300",
    ),
    (
        "mesh vertices coincide",
        ps_object(
            "meshes:\n  - triangles: [[0, 1, 2]]\n    vertices: [[1, 1, 1], [1, 1, 1], [1, 1, 1]]\n"
            "mesh_poses:\n  - position: [0, 0, 0]\n"
        ),
        r":5: obstacle 'thing': mesh has zero size",
    ),
    (
        "mesh resource scale 1e200",
        ps_object(
            "meshes:\n  - resource: part.stl\n    dimensions: [1e200, 1, 1]\nmesh_poses:\n  - position: [0, 0, 0]\n"
        ),
        r":5: obstacle 'thing': mesh dimensions \(scale\) must be positive, from 1e-09 to 1000, got '?1e\+?200",
    ),
    (
        "collision objects a mapping",
        "world:\n  collision_objects: {a: 1}\n",
        r":2: collision_objects must be a list, got \{'a': 1\}",
    ),
]


@pytest.mark.parametrize("case,text,fragment", UNTRUSTED_PS, ids=[c[0] for c in UNTRUSTED_PS])
def test_untrusted_planning_scene_yaml(untrusted_folder, case, text, fragment):
    path = untrusted_folder / "ps.yaml"
    path.write_text(text)
    assert_scene_error(path, fragment)


def text_object(shape_lines: str, pose: str = "0 0 0\n0 0 0 1\n") -> str:
    return "s\n* thing\n" + pose + "1\n" + shape_lines + "0 0 0\n0 0 0 1\n0 0 0 1\n0\n.\n"


UNTRUSTED_TEXT = [
    (
        "box size 1e200",
        text_object("box\n1e200 1 1\n"),
        r":7: obstacle 'thing': box size must be positive, from 1e-09 to 1000 m",
    ),
    (
        "sphere radius 20 digits",
        text_object("sphere\n99999999999999999999\n"),
        r":7: obstacle 'thing': sphere radius must be positive, from 1e-09 to 1000 m, got '99999999999999999999'",
    ),
    (
        "position 1e20",
        text_object("sphere\n1\n", pose="0 1e20 0\n0 0 0 1\n"),
        r":3: obstacle 'thing': object pose position must be finite and within \+-10000 m",
    ),
    (
        "position nan",
        text_object("sphere\n1\n", pose="0 nan 0\n0 0 0 1\n"),
        r":3: obstacle 'thing': object pose position must be finite",
    ),
    (
        "quaternion tiny",
        text_object("sphere\n1\n", pose="0 0 0\n1e-300 0 0 0\n"),
        r":3: obstacle 'thing': quaternion is zero \(norm 0, below 1e-06\), got \[1e-300, 0, 0, 0\]",
    ),
    (
        "quaternion huge",
        text_object("sphere\n1\n", pose="0 0 0\n0 0 1e300 1\n"),
        r":4: obstacle 'thing': object pose quaternion must be finite and within \+-1000",
    ),
    (
        "count superscript digit",
        "s\n* thing\n0 0 0\n0 0 0 1\n\u00b2\n.\n",
        r":5: obstacle 'thing': shape count must be an integer from 0 to 1000000000, got '\u00b2'",
    ),
    (
        "count of 5000 digits",
        "s\n* thing\n0 0 0\n0 0 0 1\n%s\n.\n" % ("1" * 5000),
        r":5: obstacle 'thing': shape count must be an integer from 0 to 1000000000, got '1111",
    ),
    (
        "mesh index beyond int64",
        text_object("mesh\n3 1\n0 0 0\n1 0 0\n0 1 0\n0 1 99999999999999999999\n"),
        r":11: obstacle 'thing': mesh triangle vertex index must be an integer from 0 to 1000000000",
    ),
    (
        "mesh vertex 1e200",
        text_object("mesh\n3 1\n0 0 0\n1e200 0 0\n0 1 0\n0 1 2\n"),
        r":9: obstacle 'thing': mesh vertex coordinate must be finite and within \+-1000 m",
    ),
    (
        "mesh of one point",
        text_object("mesh\n3 1\n1 1 1\n1 1 1\n1 1 1\n0 1 2\n"),
        r":6: obstacle 'thing': mesh has zero size",
    ),
    (
        "mesh of no triangles",
        text_object("mesh\n3 0\n0 0 0\n1 0 0\n0 1 0\n"),
        r":6: obstacle 'thing': mesh has no vertices or no triangles",
    ),
    (
        "control characters",
        "s\n* thing\n\x01\x02 \x7f\n.\n",
        r":3: obstacle 'thing': object pose position must be a number, got '\\x01\\x02'",
    ),
]


@pytest.mark.parametrize("case,text,fragment", UNTRUSTED_TEXT, ids=[c[0] for c in UNTRUSTED_TEXT])
def test_untrusted_scene_text(tmp_path, case, text, fragment):
    path = tmp_path / "bad.scene"
    path.write_text(text)
    assert_scene_error(path, fragment)


def test_scene_text_truncated_anywhere(tmp_path):
    """Every prefix of a MoveIt .scene file (cut at any line, or mid-line) is one SceneError."""
    text = (Path(__file__).parents[2] / "scenes" / "tabletop.scene").read_text()
    lines = text.splitlines(keepends=True)
    path = tmp_path / "cut.scene"
    cuts = [sum(len(ln) for ln in lines[:k]) for k in range(len(lines))]
    cuts += [c + len(lines[k]) // 2 for k, c in enumerate(cuts)]
    for cut in sorted(set(cuts) - {len(text) - 1}):  # text[:-1] is complete: it ends with '.'
        path.write_text(text[:cut])
        with pytest.raises(SceneError, match=r"^%s" % re.escape(str(path))):
            load_scene(path)


def test_binary_garbage_scene_files(tmp_path):
    rng = np.random.default_rng(15)
    for ext in (".yaml", ".scene", ".txt", ""):
        for k in range(20):
            path = tmp_path / ("garbage%d%s" % (k, ext))
            path.write_bytes(rng.integers(0, 256, int(rng.integers(0, 400))).astype(np.uint8).tobytes())
            try:
                load_scene(path)
            except SceneError as exc:
                assert str(exc).startswith(str(path))


def test_include_cycle_through_parent_folder(tmp_path):
    """A scene that includes itself as ``../<folder>/<itself>``: a SceneError naming the cycle, not a RecursionError."""
    path = write(tmp_path, "scenes/loop.yaml", "obstacles: []\ninclude: ../scenes/loop.yaml\n")
    with pytest.raises(SceneError, match=r"loop\.yaml:2: include: \.\./scenes/loop\.yaml includes itself"):
        load_scene(path)


def test_include_cycle_of_two_files_and_a_link(tmp_path):
    write(tmp_path, "a/one.yaml", "include: ../b/two.yaml\n")
    write(tmp_path, "b/two.yaml", "include: ../link/one.yaml\n")
    (tmp_path / "link").symlink_to(tmp_path / "a")
    with pytest.raises(
        SceneError,
        match=r"two\.yaml:1: include: \.\./link/one\.yaml includes itself "
        r"\(.*one\.yaml -> .*two\.yaml -> .*one\.yaml\)",
    ):
        load_scene(tmp_path / "a/one.yaml")


def test_include_depth_is_bounded(tmp_path):
    from cspace_planner.model.scene import MAX_INCLUDE_DEPTH

    n = MAX_INCLUDE_DEPTH + 3
    for k in range(n):
        write(
            tmp_path,
            "s%02d.yaml" % k,
            "obstacles:\n  - name: b%d\n    sphere: {radius: 0.1}\ninclude: s%02d.yaml\n" % (k, k + 1),
        )
    write(tmp_path, "s%02d.yaml" % n, "obstacles: []\n")
    with pytest.raises(SceneError, match=r"include: s\d\d\.yaml is nested more than %d files deep" % MAX_INCLUDE_DEPTH):
        load_scene(tmp_path / "s00.yaml")
    # a chain within the bound loads: every file's obstacle, in order
    scene = load_scene(tmp_path / ("s%02d.yaml" % (n - MAX_INCLUDE_DEPTH)))
    assert [o.name for o in scene.obstacles] == ["b%d" % k for k in range(n - MAX_INCLUDE_DEPTH, n)]


def test_include_the_same_file_twice_is_a_duplicate_not_a_cycle(tmp_path):
    write(tmp_path, "part.yaml", "obstacles:\n  - name: p\n    sphere: {radius: 0.1}\n")
    path = write(tmp_path, "top.yaml", "include: [part.yaml, ./part.yaml]\n")
    with pytest.raises(SceneError, match=r"top\.yaml:1: include: obstacle 'p' of .*part\.yaml is defined twice"):
        load_scene(path)


def test_recursive_yaml_value(tmp_path):
    """YAML anchors can make a value that holds itself; a message quoting it stays finite."""
    path = write(tmp_path, "loop.yaml", "obstacles: &a [*a]\n")
    with pytest.raises(SceneError, match=r"loop\.yaml: obstacle 0 must be a mapping, got \[+\.\.\.\]+$"):
        load_scene(path)


def test_exponential_anchor_value_is_not_expanded_in_the_message(tmp_path):
    """Seven levels of ten aliases: a value of 10**7 numbers from a 500-byte file; the message
    quoting it stays short (not the whole expansion)."""
    defs = ["&a0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]"] + [
        "&a%d [%s]" % (k, ", ".join(["*a%d" % (k - 1)] * 10)) for k in range(1, 8)
    ]
    path = tmp_path / "bomb.yaml"
    path.write_text(
        "obstacles:\n  - name: b\n    sphere: {radius: 0.1}\n    pose:\n      xyz: [%s]\n" % ", ".join(defs)
    )
    assert path.stat().st_size < 600
    with pytest.raises(SceneError, match=r"bomb\.yaml:5: obstacle 'b': pose xyz must be a list of 3 numbers") as info:
        load_scene(path)
    assert len(str(info.value)) < len(str(path)) + 300, len(str(info.value))


def test_scene_path_too_long_or_odd(tmp_path):
    with pytest.raises(SceneError, match=r"scene file not found"):
        load_scene(tmp_path / ("x" * 5000 + ".yaml"))
    with pytest.raises(SceneError, match=r"not a file"):
        load_scene(tmp_path)


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.yaml"
    path.write_bytes(b"\xef\xbb\xbfobstacles:\n  - name: a\n    sphere: {radius: 0.1}\n")
    assert [o.name for o in load_scene(path).obstacles] == ["a"]


def test_bounds_are_inclusive(untrusted_folder):
    """The largest accepted values load, with the numbers given."""
    path = untrusted_folder / "edge.yaml"
    path.write_text(
        "obstacles:\n  - name: big\n    box: {size: [1000, 1000, 1000]}\n"
        "    pose: {xyz: [10000, -10000, 0], rpy: [1000, 0, -1000]}\n"
        "  - name: scaled\n    mesh: {file: part.stl, scale: [1000, 1, 1]}\n"
        "queries:\n  - name: q\n    start: [1000]\n    goal: [-1000]\n"
    )
    scene = load_scene(path)
    big, scaled = scene.obstacles
    assert big.shape.size == (1000.0, 1000.0, 1000.0)
    np.testing.assert_array_equal(big.pose[:3, 3], [10000, -10000, 0])
    np.testing.assert_allclose(big.pose[:3, :3], Rotation.from_euler("xyz", [1000, 0, -1000]).as_matrix(), atol=1e-9)
    np.testing.assert_allclose(scaled.shape.vertices[:, 0].max(), 1000 * 0.05)
    assert scene.queries[0].start == (1000.0,) and scene.queries[0].goal == (-1000.0,)


def test_obstacle_and_query_built_in_code_are_checked():
    """A Scene built in Python meets the same ranges as a file (nothing unchecked reaches FCL)."""
    with pytest.raises(SceneError, match=r"obstacle 'b': box size must be positive and at most 1000 m"):
        Obstacle("b", Shape.box([1e200, 1, 1]), np.eye(4))
    with pytest.raises(SceneError, match=r"obstacle 'b': sphere radius must be positive"):
        Obstacle("b", Shape.sphere(float("nan")), np.eye(4))
    far = np.eye(4)
    far[0, 3] = 1e5
    with pytest.raises(SceneError, match=r"obstacle 'b': position 100000 0 0 is beyond 10000 m"):
        Obstacle("b", Shape.sphere(0.1), far)
    with pytest.raises(SceneError, match=r"obstacle 'b': mesh has non-finite vertex"):
        Obstacle("b", Shape.mesh([[0, 0, 0], [1, 0, 0], [0, np.inf, 0]], [[0, 1, 2]]), np.eye(4))
    with pytest.raises(SceneError, match=r"obstacle 'b': box dimensions must be at least 1e-09 m, got 1 1e-300 1"):
        Obstacle("b", Shape.box([1, 1e-300, 1]), np.eye(4))
    with pytest.raises(SceneError, match=r"obstacle 'b': mesh is 3e-10 m across, less than 1e-09 m"):
        Obstacle("b", Shape.mesh(np.eye(3) * 3e-10, [[0, 1, 2]]), np.eye(4))
    with pytest.raises(SceneError, match=r"obstacle 'b': mesh has no triangle of non-zero area"):
        Obstacle("b", Shape.mesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]]), np.eye(4))
    with pytest.raises(SceneError, match=r"obstacle 'b': shape must be a Shape"):
        Obstacle("b", "a box", np.eye(4))
    with pytest.raises(SceneError, match=r"obstacle name must be a non-empty string"):
        Obstacle("", Shape.sphere(0.1), np.eye(4))
    with pytest.raises(SceneError, match=r"query 'q': start value 2 must be finite and within \+-1000"):
        Query("q", None, (0.0, float("nan")), (0.0, 0.0))
    with pytest.raises(SceneError, match=r"query 'q': goal value 1 must be a number, got '1'"):
        Query("q", None, (0.0,), ("1",))
    with pytest.raises(SceneError, match=r"query 'q': start value 1 must be finite and within \+-1000, got 1000"):
        Query("q", None, (10**400,), (0.0,))
    with pytest.raises(SceneError, match=r"query 'q': fixed joint 'j' must be finite"):
        Query("q", None, (0.0,), (1.0,), fixed={"j": float("inf")})
    # numpy scalars are numbers
    assert Query("q", None, (np.float32(0.5),), (np.int64(1),)).start == (np.float32(0.5),)
    assert Query("q", None, np.array([0.5, 1.0]), [1, 2]).goal == [1, 2]
    with pytest.raises(SceneError, match=r"query 'q': start must be a non-empty sequence of joint values"):
        Query("q", None, "0.5", "1")


@pytest.mark.parametrize("full", [False, pytest.param(True, marks=pytest.mark.slow, id="full")])
@pytest.mark.parametrize("text", [MBM_YAML, ROS_YAML], ids=["motionbenchmaker", "ros"])
def test_every_planning_scene_value_replaced_by_garbage(tmp_path, text, full):
    """Each value (and each key deleted) of the PlanningScene documents above replaced by
    GARBAGE values: load_scene raises only SceneError, or gives sane numbers."""
    import yaml
    from scene_factory import DELETE, GARBAGE, refused, some, value_paths, with_value

    make_box_stl(tmp_path / "meshes" / "bin.stl", [0.2, 0.1, 0.3])
    doc = yaml.safe_load(textwrap.dedent(text))
    out = tmp_path / "fuzz.yaml"
    loads = errors = 0
    for i, path in enumerate(value_paths(doc)):
        for value in some(GARBAGE + [[1], "1", 7, {"x": 1e200, "y": 0, "z": 0}], i, full) + ([DELETE] if path else []):
            try:
                out.write_text(yaml.safe_dump(with_value(doc, path, value)))
            except ValueError:  # an int too long for str()
                continue
            loads += 1
            errors += refused(out)
    assert loads > 100 and errors > loads // 4, (loads, errors)


def test_cli_refuses_a_huge_box_in_one_line_without_crashing(tmp_path):
    """A scene box of size 1e200 (python-fcl crashes with SIGSEGV on such a box) is refused. A
    real subprocess (a signal only shows there): exit 2, one 'error:' line naming file, line,
    obstacle and field."""
    import subprocess
    import sys

    scene = write(tmp_path, "huge.yaml", "obstacles:\n  - name: slab\n    box: {size: [1.0e+200, 1, 1]}\n")
    robot = Path(__file__).parents[2] / "robots" / "paper_arm.urdf"
    for extra in (["--no-map"], ["--no-cache", "--resolution", "16"]):
        res = subprocess.run(
            [
                sys.executable,
                "-m",
                "cspace_planner.cli",
                "check",
                str(robot),
                "--scene",
                str(scene),
                "--q",
                "0 0 0",
                *extra,
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert res.returncode == 2, (res.returncode, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0] == (
            "error: %s:3: obstacle 'slab': box size must be positive, from 1e-09 to 1000 m, got 1e+200" % scene
        ), res.stderr
        assert res.stdout == ""
