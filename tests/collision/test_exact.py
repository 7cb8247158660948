"""Tests of cspace_planner.collision.exact (and bench_exact) against an independent reference.

The reference shares no code with the checker: forward kinematics by yourdfpy
(``URDF.update_cfg`` / ``get_transform``, not ``Chain.fk``), the robot's
collision geometry read from yourdfpy's URDF model and tessellated finely by
trimesh (cylinders and cones with 64 sections, icospheres of subdivision 4),
obstacles tessellated the same way, trimesh's CollisionManager for the tests,
and its own reading of which link pairs count (bodies from the URDF tree,
adjacency, SRDF pairs read with xml.etree). Tessellated shapes are inscribed in
the exact ones (smaller by at most ~0.2 mm here), so the two may disagree only
within 1 mm of contact; such configurations are classified with ``distance``.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest
import trimesh
import yourdfpy
from conftest import ROBOTS, SCENES

from cspace_planner.bench.exact import bench_exact
from cspace_planner.collision.exact import ExactChecker, quaternions_wxyz
from cspace_planner.errors import PlanningError, RobotModelError
from cspace_planner.io.robot import load_robot
from cspace_planner.io.scene_files import load_scene
from cspace_planner.model.geometry import Shape, pose_from_xyz_rpy
from cspace_planner.model.scene import Obstacle, Scene

WRIST_LOCKED = dict(joints=["joint_1", "joint_2", "joint_3"], fixed={"joint_4": 0.0, "joint_5": 0.0, "joint_6": 0.0})

# every bundled robot with every scene made for it (the queries of each scene name the robots)
COMBOS = [
    ("paper_case.yaml", "paper_arm", {}),
    ("planar_maze.yaml", "planar_2r", {}),
    ("planar_maze.yaml", "planar_3r", {}),
    ("shelf.yaml", "arm6", WRIST_LOCKED),
    ("shelf.yaml", "arm6", {}),
    ("clutter.yaml", "paper_arm", {}),
    ("clutter.yaml", "arm6", WRIST_LOCKED),
    ("scara_bins.yaml", "scara", {}),
    ("tabletop.scene", "paper_arm", {}),
    ("workcell_mesh.yaml", "paper_arm", {}),
]
CONTACT_BAND = 1e-3  # m: disagreements allowed only this close to contact


# -- the independent reference ---------------------------------------------------------------


def tessellate(kind: str, size=None, radius=None, length=None) -> trimesh.Trimesh:
    if kind == "box":
        return trimesh.creation.box(extents=size)
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=4, radius=radius)
    if kind == "cylinder":
        return trimesh.creation.cylinder(radius=radius, height=length, sections=64)
    if kind == "cone":  # trimesh: base disc at z = 0, apex at +length; the project's: centred
        mesh = trimesh.creation.cone(radius=radius, height=length, sections=64)
        mesh.apply_translation([0.0, 0.0, -0.5 * length])
        return mesh
    raise ValueError(kind)


def obstacle_mesh(ob) -> trimesh.Trimesh:
    s = ob.shape
    if s.kind.value == "mesh":
        return trimesh.Trimesh(np.asarray(s.vertices), np.asarray(s.faces), process=False)
    return tessellate(s.kind.value, size=s.size, radius=s.radius, length=s.length)


def srdf_pairs(path) -> list:
    return [(e.get("link1"), e.get("link2")) for e in ET.parse(path).getroot().iter("disable_collisions")]


class Reference:
    """yourdfpy FK + trimesh geometry + trimesh CollisionManager."""

    def __init__(self, urdf, active, fixed, obstacles, allowed=(), self_collision=True):
        self.urdf = yourdfpy.URDF.load(str(urdf), build_scene_graph=True, load_meshes=False)
        self.active = list(active)
        self.self_collision = self_collision
        joints = {j.name: j for j in self.urdf.robot.joints}
        self.cfg = {}
        for name in self.urdf.actuated_joint_names:  # mimic joints follow by themselves
            if name not in self.active:
                lim = joints[name].limit
                lo = lim.lower if lim is not None and lim.lower is not None else -np.inf
                hi = lim.upper if lim is not None and lim.upper is not None else np.inf
                self.cfg[name] = float(fixed.get(name, np.clip(0.0, lo, hi)))
        parent = {j.child: j for j in self.urdf.robot.joints}

        def body(link):  # the number of the last active joint above the link (0: the base)
            while link in parent:
                if parent[link].name in self.active:
                    return self.active.index(parent[link].name) + 1
                link = parent[link].parent
            return 0

        self.body = {ln.name: body(ln.name) for ln in self.urdf.robot.links}
        self.allowed = {frozenset(p) for p in allowed}
        self.robot = trimesh.collision.CollisionManager()
        self.parts = []
        for ln in self.urdf.robot.links:
            for i, c in enumerate(ln.collisions):
                g = c.geometry
                if g.box is not None:
                    mesh = tessellate("box", size=g.box.size)
                elif g.cylinder is not None:
                    mesh = tessellate("cylinder", radius=g.cylinder.radius, length=g.cylinder.length)
                elif g.sphere is not None:
                    mesh = tessellate("sphere", radius=g.sphere.radius)
                else:
                    raise NotImplementedError("the bundled robots have primitives only")
                name = "%s#%d" % (ln.name, i)
                self.robot.add_object(name, mesh)
                self.parts.append((name, ln.name, np.eye(4) if c.origin is None else c.origin))
        self.obstacles = trimesh.collision.CollisionManager()
        for ob in obstacles:
            self.obstacles.add_object(ob.name, obstacle_mesh(ob), transform=np.asarray(ob.pose))
        self.has_obstacles = bool(obstacles)

    def checked(self, link_a, link_b) -> bool:
        return abs(self.body[link_a] - self.body[link_b]) > 1 and frozenset((link_a, link_b)) not in self.allowed

    def place(self, q):
        cfg = dict(self.cfg)
        cfg.update({n: float(v) for n, v in zip(self.active, q)})
        self.urdf.update_cfg(cfg)
        for name, link, origin in self.parts:
            self.robot.set_transform(name, self.urdf.get_transform(link, self.urdf.base_link) @ origin)

    def in_collision(self, q) -> bool:
        self.place(q)
        if self.has_obstacles and self.robot.in_collision_other(self.obstacles):
            return True
        if self.self_collision:
            _, names = self.robot.in_collision_internal(return_names=True)
            return any(self.checked(a.split("#")[0], b.split("#")[0]) for a, b in names)
        return False

    def obstacle_distance(self, q) -> float:
        self.place(q)
        return float(self.robot.min_distance_other(self.obstacles))


def combo(scene_file, robot, kw, self_collision=True):
    scene = load_scene(SCENES / scene_file)
    urdf = ROBOTS / ("%s.urdf" % robot)
    chain = load_robot(urdf, **kw)
    srdf = ROBOTS / "arm6.srdf" if robot == "arm6" else None
    exact = ExactChecker(chain, scene, srdf=srdf, self_collision=self_collision)
    ref = Reference(
        urdf,
        chain.joint_names,
        kw.get("fixed", {}),
        scene.obstacles,
        srdf_pairs(srdf) if srdf else (),
        self_collision=self_collision,
    )
    return chain, exact, ref


def agreement(scene_file, robot, kw, m, seed):
    chain, exact, ref = combo(scene_file, robot, kw)
    Q = chain.sample(m, np.random.default_rng(seed))
    got = exact.in_collision_batch(Q)
    want = np.array([ref.in_collision(q) for q in Q])
    odd = np.flatnonzero(got != want)
    dist = np.array([exact.distance(Q[i]) for i in odd])
    return got, want, odd, dist


def check_agreement(scene_file, robot, kw, m, seed):
    got, want, odd, dist = agreement(scene_file, robot, kw, m, seed)
    far = odd[np.abs(dist) > CONTACT_BAND]
    assert len(far) == 0, "%s/%s: %d disagreements farther than 1 mm from contact (distances %s)" % (
        scene_file,
        robot,
        len(far),
        dist[np.abs(dist) > CONTACT_BAND][:5],
    )
    # both verdicts must actually occur, or the comparison says little
    assert 0.02 < want.mean() < 0.98, "%s/%s: collision fraction %.3f" % (scene_file, robot, want.mean())
    assert len(odd) <= max(2, 0.01 * m)


@pytest.mark.parametrize(
    "scene_file,robot,kw", COMBOS, ids=["%s-%s%s" % (s, r, "-3dof" if k else "") for s, r, k in COMBOS]
)
def test_agrees_with_reference_fast(scene_file, robot, kw):
    check_agreement(scene_file, robot, kw, 500, seed=11)


@pytest.mark.slow
@pytest.mark.parametrize(
    "scene_file,robot,kw", COMBOS, ids=["%s-%s%s" % (s, r, "-3dof" if k else "") for s, r, k in COMBOS]
)
def test_agrees_with_reference_10k(scene_file, robot, kw):
    check_agreement(scene_file, robot, kw, 10_000, seed=2024)


def test_obstacle_distance_close_to_reference():
    # free configurations: the exact distance to the obstacles, against trimesh's (slightly
    # larger: the tessellated shapes are inscribed) mesh distance
    chain, exact, ref = combo("clutter.yaml", "paper_arm", {}, self_collision=False)
    Q = chain.sample(300, np.random.default_rng(3))
    Q = Q[~exact.in_collision_batch(Q)][:60]
    assert len(Q) >= 40
    for q in Q:
        d, r = exact.distance(q), ref.obstacle_distance(q)
        assert -1e-5 <= r - d <= 1e-3, (q, d, r)


# -- hand-made cases ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def planar_2r():
    return load_robot(ROBOTS / "planar_2r.urdf")


def ball(name, xyz, r):
    return Obstacle(name, Shape.sphere(r), pose_from_xyz_rpy(xyz))


# planar_2r at q = 0: link_2's tip cylinder (r 0.03, axis z, z 0.27 .. 0.33) ends at x = 0.93;
# link_1's box spans x 0 .. 0.5, y +-0.03, z 0.27 .. 0.33.
@pytest.mark.parametrize("gap", [0.02, 0.003, -0.002, -0.01])
def test_sphere_beyond_the_tip(planar_2r, gap):
    scene = Scene((ball("ball", [0.93 + gap + 0.05, 0.0, 0.30], 0.05),))
    ex = ExactChecker(planar_2r, scene)
    q = np.zeros(2)
    assert ex.in_collision(q) == (gap < 0)
    assert ex.distance(q) == pytest.approx(gap, abs=1e-5)
    assert ex.colliding_pairs(q) == ([("link_2", "ball")] if gap < 0 else [])


@pytest.mark.parametrize("gap", [0.015, 0.001, -0.004])
def test_sphere_above_link_1(planar_2r, gap):
    scene = Scene((ball("lamp", [0.25, 0.0, 0.33 + gap + 0.04], 0.04),))
    ex = ExactChecker(planar_2r, scene)
    assert ex.in_collision([0.0, 0.0]) == (gap < 0)
    assert ex.distance([0.0, 0.0]) == pytest.approx(gap, abs=1e-5)
    # the first joint turns link_1 away from the ball, the second does not matter
    assert not ex.in_collision([1.0, 0.0]) and ex.in_collision([0.0, 1.0]) == (gap < 0)


def test_padding(planar_2r):
    scene = Scene((ball("ball", [0.93 + 0.01 + 0.05, 0.0, 0.30], 0.05),))
    q = np.zeros(2)
    for padding, hit in ((0.0, False), (0.009, False), (0.011, True), (0.05, True)):
        ex = ExactChecker(planar_2r, scene, padding=padding)
        assert ex.in_collision(q) is hit
        assert bool(ex.in_collision_batch(q[None])[0]) is hit
        assert ex.colliding_pairs(q) == ([("link_2", "ball")] if hit else [])
        assert ex.distance(q) == pytest.approx(0.01, abs=1e-5)  # padding is not subtracted
    with pytest.raises(PlanningError, match="padding"):
        ExactChecker(planar_2r, scene, padding=-0.01)


def test_padding_self_collision():
    chain = load_robot(ROBOTS / "planar_3r.urdf")
    q = np.array([0.0, 2.5, 2.5])  # link_3 folded back across link_1
    ex = ExactChecker(chain, Scene(()))
    d = ex.distance(q)
    assert d < 0
    # turned a little further out, link_3 clears link_1 by a few cm
    q_clear = np.array([0.0, 2.0, 2.0])
    d_clear = ExactChecker(chain, Scene(())).distance(q_clear)
    assert 0.005 < d_clear < 0.2
    assert not ExactChecker(chain, Scene(()), padding=0.9 * d_clear).in_collision(q_clear)
    assert ExactChecker(chain, Scene(()), padding=1.1 * d_clear).in_collision(q_clear)


def test_planar_3r_folded_back(tmp_path):
    chain = load_robot(ROBOTS / "planar_3r.urdf")
    q = np.array([0.0, 2.5, 2.5])
    # by hand: joint 3 at (0.17, 0.21), link_3 points at -73 deg and crosses link_1 near x = 0.24
    ref = Reference(ROBOTS / "planar_3r.urdf", chain.joint_names, {}, ())
    assert ref.in_collision(q)
    ex = ExactChecker(chain, Scene(()))
    assert ex.in_collision(q)
    assert ex.colliding_pairs(q) == [("link_1", "link_3")]
    assert not ExactChecker(chain, Scene(()), self_collision=False).in_collision(q)
    assert not ExactChecker(chain, Scene(()), allowed_pairs=[("link_3", "link_1")]).in_collision(q)
    srdf = tmp_path / "planar_3r.srdf"
    srdf.write_text(
        '<robot name="planar_3r">\n  <disable_collisions link1="link_1" link2="link_3" reason="Never"/>\n</robot>\n'
    )
    assert not ExactChecker(chain, Scene(()), srdf=srdf).in_collision(q)
    assert ExactChecker(chain, Scene(())).in_collision_batch(np.array([q, np.zeros(3)])).tolist() == [True, False]
    with pytest.raises(RobotModelError, match="unknown link"):
        ExactChecker(chain, Scene(()), allowed_pairs=[("link_1", "link_7")])


def test_base_inside_an_obstacle(planar_2r, caplog):
    scene = Scene(
        (
            Obstacle("crate", Shape.box([0.5, 0.5, 0.2]), pose_from_xyz_rpy([0, 0, 0.1])),
            ball("far", [3.0, 0.0, 0.3], 0.1),
        )
    )
    ex = ExactChecker(planar_2r, scene)
    assert "crate" in caplog.text
    Q = planar_2r.sample(50, np.random.default_rng(0))
    assert all(ex.in_collision(q) for q in Q)
    assert ex.in_collision_batch(Q).all()
    assert ("base_link", "crate") in ex.colliding_pairs(Q[0])
    assert ex.distance(Q[0]) < 0


def test_cone_apex_points_up(planar_2r):
    # a cone (r 0.1, length 0.4) below link_1 with its axis 0.10 m to the side: apex up, the
    # nearest point is on the slanted side near the apex, 0.0703 m from link_1's lower edge
    # (the edge is 0.07 m out and 0.01 m above the apex); apex down would give 0.01 m.
    apex_z = 0.27 - 0.01
    scene = Scene((Obstacle("cone", Shape.cone(0.1, 0.4), pose_from_xyz_rpy([0.40, 0.10, apex_z - 0.2])),))
    ex = ExactChecker(planar_2r, scene, self_collision=False)
    s, c = 0.1 / np.hypot(0.1, 0.4), 0.4 / np.hypot(0.1, 0.4)  # sine and cosine of the half angle
    assert ex.distance([0.0, 0.0]) == pytest.approx(0.07 * c + 0.01 * s, abs=1e-4)


def test_mesh_obstacle(planar_2r):
    box = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    mesh = Shape.mesh(box.vertices, box.faces)
    for gap, hit in ((0.02, False), (-0.01, True)):
        scene = Scene((Obstacle("part", mesh, pose_from_xyz_rpy([0.93 + gap + 0.05, 0.0, 0.30])),))
        ex = ExactChecker(planar_2r, scene)
        assert ex.in_collision([0.0, 0.0]) is hit
        assert ex.distance([0.0, 0.0]) == pytest.approx(max(gap, 0.0), abs=1e-5)  # 0 when touching
        assert ExactChecker(planar_2r, scene, padding=0.03).in_collision([0.0, 0.0])


def test_empty_scene_and_nothing_to_check(planar_2r):
    ex = ExactChecker(planar_2r, Scene(()), self_collision=False)
    assert not ex.in_collision([0.3, 0.4])
    assert ex.distance([0.3, 0.4]) == np.inf
    assert ex.colliding_pairs([0.3, 0.4]) == []
    assert ex.in_collision_batch(np.zeros((0, 2))).shape == (0,)


def test_returns_python_bool_for_ompl(planar_2r):
    ex = ExactChecker(planar_2r, Scene((ball("b", [0.5, 0.5, 0.3], 0.1),)))
    assert type(ex.in_collision([0.0, 0.0])) is bool
    assert type(ex.in_collision([0.8, 0.0])) is bool


def test_quaternions_against_scipy():
    from scipy.spatial.transform import Rotation

    rots = Rotation.random(2000, random_state=4)
    axes = Rotation.random(300, random_state=5).as_rotvec()
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    near_pi = Rotation.from_rotvec(axes * (np.pi - 1e-9))
    mats = np.concatenate([rots.as_matrix(), near_pi.as_matrix(), np.diag([1.0, -1.0, -1.0])[None], np.eye(3)[None]])
    q = quaternions_wxyz(mats)
    back = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    np.testing.assert_allclose(back, mats, atol=1e-12)
    assert quaternions_wxyz(mats[:6].reshape(2, 3, 3, 3)).shape == (2, 3, 4)


def test_bench_exact_numbers(planar_2r):
    scene = load_scene(SCENES / "planar_maze.yaml")
    out = bench_exact(planar_2r, scene, n=50, repeats=2, seed=1)
    assert out["single_us"] > 0 and out["batch_us"] > 0 and out["single_min_us"] <= out["single_us"]
    assert out["n"] == 50 and out["repeats"] == 2 and out["joints"] == 2
    assert out["obstacles"] == len(scene.obstacles) and out["robot_geometries"] == 7
    assert out["self_pairs"] == 6  # base (2 shapes) against link_2 (3 shapes)... and nothing else
    ex = ExactChecker(planar_2r, scene)
    Q = planar_2r.sample(50, np.random.default_rng(1))
    assert out["collision_fraction"] == pytest.approx(np.mean([ex.in_collision(q) for q in Q]))


def test_batch_matches_single_calls_across_chunks():
    # two code paths (quaternion placement in blocks of 2048, matrix placement one by one)
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    ex = ExactChecker(chain, load_scene(SCENES / "paper_case.yaml"))
    Q = chain.sample(2100, np.random.default_rng(8))
    batch = ex.in_collision_batch(Q)
    assert batch.dtype == bool and batch.shape == (2100,)
    assert batch.tolist() == [ex.in_collision(q) for q in Q]
    assert 0.1 < batch.mean() < 0.9


# -- nothing non-finite reaches python-fcl ------------------------------------------------------

BAD_Q = [
    (0, np.nan, "is not finite"),
    (1, np.inf, "is not finite"),
    (0, -np.inf, "is not finite"),
    (1, 1e300, "is beyond +-1e+06"),
]


@pytest.mark.parametrize("method", ["in_collision", "distance", "colliding_pairs", "in_collision_batch"])
@pytest.mark.parametrize("k, value, why", BAD_Q)
def test_non_finite_joint_values_are_refused_naming_the_joint(planar_2r, method, k, value, why):
    scene = Scene((ball("ball", [0.5, 0.5, 0.3], 0.05),))
    ex = ExactChecker(planar_2r, scene)
    q = np.zeros(2)
    q[k] = value
    arg = np.array([np.zeros(2), np.zeros(2), q]) if method == "in_collision_batch" else q
    with pytest.raises(PlanningError) as info:
        getattr(ex, method)(arg)
    msg = str(info.value)
    assert "joint '%s'" % planar_2r.joint_names[k] in msg and why in msg, msg
    if method == "in_collision_batch":
        assert msg.startswith("configuration 2: ")
    # the checker still answers for good values afterwards (nothing was moved)
    assert getattr(ex, method)(np.zeros((1, 2)) if method == "in_collision_batch" else np.zeros(2)) is not None


@pytest.mark.parametrize("q", [[0.0], [0.0, 0.0, 0.0], [[0.0, 0.0]], "ab", [{}, 0.0]])
def test_wrong_joint_value_shapes_are_planning_errors(planar_2r, q):
    ex = ExactChecker(planar_2r, Scene(()))
    for method in (ex.in_collision, ex.distance, ex.colliding_pairs):
        with pytest.raises(PlanningError, match="joint values must be 2 numbers"):
            method(q)
    for Q in (np.zeros((3, 3)), np.zeros(2), [["a", "b"]]):
        with pytest.raises(PlanningError, match=r"Q must be"):
            ex.in_collision_batch(Q)
    with pytest.raises(PlanningError, match="joint 'joint_1' = nan is not finite"):  # None becomes NaN
        ex.in_collision([None, 0.0])


@pytest.mark.parametrize(
    "padding, message",
    [
        (np.nan, "padding must be a finite number of metres, >= 0 and at most 1e+09, got nan"),
        (np.inf, "padding must be a finite number of metres, >= 0 and at most 1e+09, got inf"),
        (-0.01, "padding must be a finite number of metres, >= 0 and at most 1e+09, got -0.01"),
        (1e300, "padding must be a finite number of metres, >= 0 and at most 1e+09, got 1e+300"),
        ("0.1", "padding must be a number of metres, got '0.1'"),
        (None, "padding must be a number of metres, got None"),
        ([0.1], "padding must be a number of metres, got [0.1]"),
    ],
)
def test_bad_padding_is_a_planning_error(planar_2r, padding, message):
    with pytest.raises(PlanningError) as info:
        ExactChecker(planar_2r, Scene(()), padding=padding)
    assert str(info.value) == message


def test_missing_python_fcl_is_a_planning_error(planar_2r, monkeypatch):
    from cspace_planner.collision.exact import fcl_geometry, import_fcl
    from cspace_planner.model.geometry import Shape

    monkeypatch.setitem(sys.modules, "fcl", None)  # import fcl now raises ImportError
    message = "the exact checker needs the 'python-fcl' package, which cannot be imported (pip install python-fcl)"
    for make in (import_fcl, lambda: ExactChecker(planar_2r, Scene(())), lambda: fcl_geometry(Shape.sphere(0.1))):
        with pytest.raises(PlanningError) as info:
            make()
        assert str(info.value) == message


def test_missing_python_fcl_in_a_fresh_process():
    """Without python-fcl the package still imports (maps, planning); only the exact checker refuses."""
    code = textwrap.dedent("""
        import sys
        sys.modules["fcl"] = None  # as if python-fcl were not installed
        import cspace_planner
        from cspace_planner import ExactChecker, PlanningError, load_robot
        from cspace_planner.model.scene import Scene
        chain = load_robot(sys.argv[1])
        try:
            ExactChecker(chain, Scene(()))
        except PlanningError as exc:
            print("refused:", exc)
    """)
    proc = subprocess.run(
        [sys.executable, "-c", code, str(ROBOTS / "planar_2r.urdf")], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == (
        "refused: the exact checker needs the 'python-fcl' package, which cannot be imported (pip install python-fcl)"
    ), proc.stdout + proc.stderr


def _duck_scene(shape, pose):
    """A scene-like object that skips the Scene/Obstacle constructors' own checks."""
    from types import SimpleNamespace

    return SimpleNamespace(obstacles=[SimpleNamespace(name="bad", shape=shape, pose=pose)], source=None)


@pytest.mark.parametrize(
    "change, error, fragment",
    [
        (lambda c: replace(c, base=np.full((4, 4), np.nan)), RobotModelError, "base transform: pose has non-finite"),
        (lambda c: replace(c, dh=replace(c.dh, d=np.array([np.inf, 0.0]))), RobotModelError, "DH table's d"),
        (
            lambda c: _with_geometry(c, shape=Shape.box((1e200, 1.0, 1.0))),
            RobotModelError,
            "link 'link_1' collision geometry: box size must be positive and at most 1e+09",
        ),
        (
            lambda c: _with_geometry(c, pose=np.full((4, 4), np.nan)),
            RobotModelError,
            "link 'link_1' collision geometry: pose has non-finite",
        ),
        (
            lambda c: _with_geometry(
                c, shape=Shape.mesh(np.array([[np.nan, 0, 0], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]])
            ),
            RobotModelError,
            "non-finite vertex",
        ),
        (lambda c: _with_geometry(c, shape=Shape.mesh(np.eye(3), [[0, 1, 5]])), RobotModelError, "out of range"),
    ],
)
def test_hand_made_chains_are_checked_before_fcl(planar_2r, change, error, fragment):
    with pytest.raises(error) as info:
        ExactChecker(change(planar_2r), Scene(()))
    assert fragment in str(info.value) and "planar_2r.urdf" in str(info.value), str(info.value)


@pytest.mark.parametrize(
    "shape, pose, fragment",
    [
        (Shape.box((1e200, 1.0, 1.0)), np.eye(4), "box size must be positive"),
        (Shape.sphere(np.nan), np.eye(4), "sphere radius"),
        (Shape.sphere(0.1), np.full((4, 4), np.inf), "pose has non-finite"),
        (Shape.sphere(0.1), pose_from_xyz_rpy((1e12, 0, 0)), "beyond 1e+09 m"),
    ],
)
def test_hand_made_obstacles_are_checked_before_fcl(planar_2r, shape, pose, fragment):
    from cspace_planner.errors import SceneError

    with pytest.raises(SceneError, match="obstacle 'bad'") as info:
        ExactChecker(planar_2r, _duck_scene(shape, pose))
    assert fragment in str(info.value)


def _with_geometry(chain, *, shape=None, pose=None):
    """``chain`` with the first collision geometry of body 1 given another shape or pose."""
    body = chain.bodies[1]
    g = body.collisions[0]
    g = replace(g, shape=shape if shape is not None else g.shape, pose=pose if pose is not None else g.pose)
    bodies = list(chain.bodies)
    bodies[1] = replace(body, collisions=(g,) + body.collisions[1:])
    return replace(chain, bodies=tuple(bodies))


# Inputs that would crash the process inside python-fcl (SIGSEGV, no Python exception) if they
# reached it: a NaN base transform, a prismatic joint value of 1e200 (a SCARA's quill sent 1e200 m
# away), non-finite joint values. Only a real subprocess shows a signal.
SUBPROCESS_CASES = {
    "nan_base": "ExactChecker(replace(load_robot(R / 'paper_arm.urdf'), base=np.full((4, 4), np.nan)), scene)",
    "prismatic_1e200": "ExactChecker(load_robot(R / 'scara.urdf'), scene).in_collision([0.0, 0.0, 1e200, 0.0])",
    "nan_q": "ExactChecker(load_robot(R / 'paper_arm.urdf'), scene).distance([np.nan, 0.0, 0.0])",
    "inf_batch": "ExactChecker(load_robot(R / 'paper_arm.urdf'), scene).in_collision_batch(np.full((4, 3), np.inf))",
}


@pytest.mark.parametrize("case", sorted(SUBPROCESS_CASES))
def test_crash_classes_in_a_subprocess(case):
    script = "\n".join(
        [
            "import numpy as np",
            "from dataclasses import replace",
            "from pathlib import Path",
            "from cspace_planner import load_robot, load_scene",
            "from cspace_planner.errors import CSpaceError",
            "from cspace_planner.collision.exact import ExactChecker",
            "R = Path(%r)" % str(ROBOTS),
            "scene = load_scene(%r)" % str(SCENES / "paper_case.yaml"),
            "try:",
            "    %s" % SUBPROCESS_CASES[case],
            "except CSpaceError as exc:",
            "    print(type(exc).__name__, exc)",
        ]
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert proc.stdout.startswith(("PlanningError", "RobotModelError")), proc.stdout
    assert proc.stderr == ""
