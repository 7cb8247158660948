"""Independent checks of the bundled robots in ``robots/`` (URDF + SRDF files).

The reference here is yourdfpy (parsing, forward kinematics, collision scene)
plus exact python-fcl primitives (boxes, cylinders, spheres as solids, no
tessellation); nothing in ``cspace_planner`` is used.  Links are grouped into
*bodies* the way the product does: walking from the root along the main chain
(root to ``tool0``), a new body starts at every non-fixed, non-mimic joint;
links on fixed joints, and side branches such as gripper fingers, belong to the
body they hang from.  Bodies k and k + 1 (and the base and body 1) are adjacent;
any other pair of bodies that touches is a self-collision.

Run as a script (``python tests/bundled/test_bundled_robots.py``) to print the
self-collision fraction of 2,000 random configurations per robot.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import fcl
import numpy as np
import pytest
import trimesh
import yourdfpy

ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"
PI = 3.14159265358979
TWO_PI = 6.28318530717959

# (name, type, lower, upper) per joint in file order; None = no position limit.
EXPECTED_JOINTS = {
    "planar_2r": [
        ("joint_1", "revolute", -2.9, 2.9),
        ("joint_2", "revolute", -2.9, 2.9),
        ("tool0_joint", "fixed", None, None),
    ],
    "planar_3r": [
        ("joint_1", "revolute", -2.9, 2.9),
        ("joint_2", "revolute", -2.9, 2.9),
        ("joint_3", "continuous", None, None),
        ("tool0_joint", "fixed", None, None),
    ],
    "paper_arm": [
        ("joint_1", "revolute", -PI, PI),
        ("joint_2", "revolute", -PI, PI),
        ("joint_3", "revolute", -PI, PI),
        ("tool0_joint", "fixed", None, None),
    ],
    "arm6": [
        ("joint_1", "revolute", -TWO_PI, TWO_PI),
        ("joint_2", "revolute", -2.2, 2.2),
        ("joint_3", "revolute", -2.6, 2.6),
        ("joint_4", "continuous", None, None),
        ("joint_5", "revolute", -2.0, 2.0),
        ("joint_6", "revolute", -PI, PI),
        ("tool0_joint", "fixed", None, None),
        ("gripper_base_joint", "fixed", None, None),
        ("finger_left_joint", "prismatic", 0.0, 0.04),
        ("finger_right_joint", "prismatic", 0.0, 0.04),
    ],
    "scara": [
        ("joint_1", "revolute", -2.5, 2.5),
        ("joint_2", "revolute", -2.6, 2.6),
        ("joint_3", "prismatic", 0.0, 0.25),
        ("joint_4", "revolute", -TWO_PI, TWO_PI),
        ("tool0_joint", "fixed", None, None),
    ],
}

# Number of bodies (base included) each robot must split into.
EXPECTED_BODIES = {"planar_2r": 3, "planar_3r": 4, "paper_arm": 4, "arm6": 7, "scara": 5}

# Poses (joint name -> value; unnamed joints 0) at which no two non-adjacent
# bodies may touch, with >= 1 cm clearance.  The README lists the same poses.
HOME_POSES = {
    "planar_2r": [{}, {"joint_1": 0.5, "joint_2": -1.5}],
    "planar_3r": [{}, {"joint_2": math.pi / 2, "joint_3": math.pi / 2}],
    "paper_arm": [{}, {"joint_2": math.pi / 2}, {"joint_2": math.pi / 4, "joint_3": -math.pi / 2}],
    "arm6": [
        {},
        {"joint_2": math.pi / 2, "joint_3": -math.pi / 2, "joint_5": -math.pi / 2},
        {"joint_2": math.pi / 2, "joint_3": -math.pi / 2, "joint_5": -math.pi / 2, "finger_left_joint": 0.04},
    ],
    "scara": [{}, {"joint_1": 0.5, "joint_2": -1.0, "joint_3": 0.25, "joint_4": 1.0}],
}

# Genuinely folded poses that must be reported as self-collisions:
# (pose, the pair of bodies expected to touch).
FOLDED_POSES = {
    "planar_3r": [({"joint_2": 2.5, "joint_3": 2.5}, (1, 3))],
    "paper_arm": [({"joint_2": -math.pi / 2}, (0, 2))],
    "arm6": [({"joint_2": -math.pi / 2}, (0, 3))],
}

# Standard (distal) DH tables quoted in robots/README.md, checked below
# against yourdfpy: rows (a [m], alpha [rad], d [m], theta [rad], kind, sign, offset)
# with theta = sign * q + offset (revolute) or d = sign * q + offset (prismatic);
# base transform identity for every robot; tool0 = F_n @ T_tool.
H = math.pi / 2
DH_TABLES = {
    "planar_2r": ([(0.5, 0, 0.30, 0, "R", 1, 0), (0.4, 0, 0, 0, "R", 1, 0)], np.eye(4)),
    "planar_3r": ([(0.45, 0, 0.30, 0, "R", 1, 0), (0.35, 0, 0, 0, "R", 1, 0), (0.30, 0, 0, 0, "R", 1, 0)], np.eye(4)),
    "paper_arm": (
        [(0, H, 0, 0, "R", 1, 0), (0.5, 0, 0, 0, "R", 1, 0), (0.5, 0, 0, 0, "R", 1, 0)],
        np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]]),
    ),
    "arm6": (
        [
            (0, H, 0.70, 0, "R", 1, 0),
            (0.43, 0, -0.14, 0, "R", 1, 0),
            (0.02, H, 0, 0, "R", 1, H),
            (0, -H, 0.43, 0, "R", 1, 0),
            (0, H, 0, 0, "R", 1, 0),
            (0, 0, 0.09, 0, "R", -1, 0),
        ],
        np.array([[0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]),
    ),
    "scara": (
        [
            (0.35, 0, 0.47, 0, "R", 1, 0),
            (0.30, math.pi, 0, 0, "R", 1, 0),
            (0, 0, 0, 0, "P", 1, 0.12),
            (0, 0, 0.055, 0, "R", -1, 0),
        ],
        np.eye(4),
    ),
}

CLEARANCE = 0.01  # m, between non-adjacent bodies at the home poses
N_RANDOM = 2000


def load(name: str) -> yourdfpy.URDF:
    """Load ``robots/<name>.urdf`` with its primitive collision scene."""
    return yourdfpy.URDF.load(
        str(ROBOTS_DIR / f"{name}.urdf"),
        build_collision_scene_graph=True,
        load_collision_meshes=True,
        force_collision_mesh=False,
    )


def body_of_links(urdf: yourdfpy.URDF) -> dict[str, int]:
    """Body index of every link (0 = base), computed from the URDF tree."""
    parent_joint = {j.child: j for j in urdf.robot.joints}
    chain = ["tool0"]
    while chain[-1] in parent_joint:
        chain.append(parent_joint[chain[-1]].parent)
    chain.reverse()
    body, k = {}, 0
    for link in chain:
        j = parent_joint.get(link)
        if j is not None and j.type != "fixed" and j.mimic is None:
            k += 1
        body[link] = k
    for link in urdf.link_map:
        up = link
        while up not in body:
            up = parent_joint[up].parent
        body[link] = body[up]
    return body


def srdf_disabled(name: str) -> set[frozenset[str]]:
    """Link pairs listed in ``robots/<name>.srdf`` (empty set if no SRDF)."""
    path = ROBOTS_DIR / f"{name}.srdf"
    if not path.exists():
        return set()
    root = ET.parse(path).getroot()
    return {frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")}


def fcl_geometry(prim: trimesh.primitives.Primitive):
    """The exact fcl solid of one yourdfpy collision primitive."""
    if isinstance(prim, trimesh.primitives.Box):
        return fcl.Box(*prim.primitive.extents), float(np.linalg.norm(prim.primitive.extents) / 2)
    if isinstance(prim, trimesh.primitives.Cylinder):
        r, h = prim.primitive.radius, prim.primitive.height
        return fcl.Cylinder(r, h), math.hypot(r, h / 2)
    if isinstance(prim, trimesh.primitives.Sphere):
        return fcl.Sphere(prim.primitive.radius), prim.primitive.radius
    raise AssertionError(f"non-primitive collision geometry {type(prim).__name__}")


@dataclass
class Model:
    """A robot's collision primitives and the primitive pairs that must not touch."""

    name: str
    urdf: yourdfpy.URDF
    body: dict[str, int]
    nodes: list[str]  # collision-scene geometry node per primitive
    links: list[str]  # link per primitive
    local: list[np.ndarray]  # (4, 4) primitive pose in its scene node
    objects: list[fcl.CollisionObject]
    radius: np.ndarray  # (m,) bounding-sphere radius per primitive, m
    pairs: np.ndarray  # (p, 2) int, primitive pairs of non-adjacent bodies

    @classmethod
    def load(cls, name: str) -> Model:
        urdf = load(name)
        body = body_of_links(urdf)
        disabled = srdf_disabled(name)
        scene = urdf.collision_scene
        nodes, links, local, objects, radius = [], [], [], [], []
        for node in scene.graph.nodes_geometry:
            prim = scene.geometry[scene.graph[node][1]]
            geom, r = fcl_geometry(prim)
            nodes.append(node)
            links.append(scene.graph.transforms.parents[node])
            local.append(np.asarray(prim.primitive.transform))
            objects.append(fcl.CollisionObject(geom, fcl.Transform()))
            radius.append(r)
        pairs = [
            (a, b)
            for a in range(len(nodes))
            for b in range(a + 1, len(nodes))
            if abs(body[links[a]] - body[links[b]]) > 1 and frozenset((links[a], links[b])) not in disabled
        ]
        return cls(
            name, urdf, body, nodes, links, local, objects, np.array(radius), np.array(pairs, dtype=int).reshape(-1, 2)
        )

    def cfg(self, pose: dict[str, float]) -> np.ndarray:
        """Actuated-joint vector for a pose dict (missing joints 0, clamped into limits)."""
        q = []
        for jn in self.urdf.actuated_joint_names:
            j = self.urdf.joint_map[jn]
            v = float(pose.get(jn, 0.0))
            if j.limit is not None and j.limit.lower is not None:
                v = min(max(v, j.limit.lower), j.limit.upper)
            q.append(v)
        return np.array(q)

    def place(self, q: np.ndarray) -> np.ndarray:
        """Move every primitive to configuration ``q``; returns (m, 3) centres, m."""
        self.urdf.update_cfg([float(x) for x in q])
        centres = []
        for node, loc, obj in zip(self.nodes, self.local, self.objects):
            T = self.urdf.collision_scene.graph.get(frame_to=node)[0] @ loc
            obj.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
            centres.append(T[:3, 3])
        return np.array(centres)

    def colliding_bodies(self, q: np.ndarray) -> set[tuple[int, int]]:
        """Pairs (a, b), a < b, of non-adjacent bodies that touch at ``q``."""
        c = self.place(q)
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        near = np.linalg.norm(c[a] - c[b], axis=1) <= self.radius[a] + self.radius[b]
        hits = set()
        for i, j in self.pairs[near]:
            if fcl.collide(self.objects[i], self.objects[j], fcl.CollisionRequest(), fcl.CollisionResult()):
                hits.add(tuple(sorted((self.body[self.links[i]], self.body[self.links[j]]))))
        return hits

    def clearance(self, q: np.ndarray) -> tuple[float, str, str]:
        """Smallest distance between non-adjacent bodies at ``q`` (m) and its two links."""
        self.place(q)
        best = (math.inf, "", "")
        for i, j in self.pairs:
            d = fcl.distance(self.objects[i], self.objects[j], fcl.DistanceRequest(), fcl.DistanceResult())
            if d < best[0]:
                best = (d, self.links[i], self.links[j])
        return best


def random_cfgs(urdf: yourdfpy.URDF, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, dof) actuated-joint configurations uniform within limits, rad or m.

    Continuous joints are drawn from [-pi, pi].
    """
    lo, hi = [], []
    for jn in urdf.actuated_joint_names:
        j = urdf.joint_map[jn]
        if j.type == "continuous":
            lo.append(-math.pi), hi.append(math.pi)
        else:
            lo.append(j.limit.lower), hi.append(j.limit.upper)
    return rng.uniform(lo, hi, size=(n, len(lo)))


def collision_fraction(name: str, n: int = N_RANDOM, seed: int = 7) -> float:
    """Fraction of ``n`` random configurations of robot ``name`` that self-collide."""
    model = Model.load(name)
    cfgs = random_cfgs(model.urdf, n, np.random.default_rng(seed))
    return sum(bool(model.colliding_bodies(q)) for q in cfgs) / n


@pytest.fixture(scope="module", params=sorted(EXPECTED_JOINTS))
def model(request) -> Model:
    return Model.load(request.param)


def test_joint_types_and_limits(model):
    urdf = model.urdf
    got = [(j.name, j.type) for j in urdf.robot.joints]
    assert got == [(n, t) for n, t, _, _ in EXPECTED_JOINTS[model.name]]
    for (jn, jt, lo, hi), j in zip(EXPECTED_JOINTS[model.name], urdf.robot.joints):
        if jt == "fixed":
            continue
        assert j.limit is not None and j.limit.effort > 0 and j.limit.velocity > 0, jn
        if lo is None:
            assert j.limit.lower is None and j.limit.upper is None, jn
        else:
            assert (j.limit.lower, j.limit.upper) == (lo, hi), jn
    assert urdf.base_link == "base_link"


def test_limits_are_written_exactly():
    """The +-pi and +-2 pi limits are spelled with the agreed 15 digits."""
    text = (ROBOTS_DIR / "paper_arm.urdf").read_text()
    assert text.count('lower="-3.14159265358979" upper="3.14159265358979"') == 3
    text = (ROBOTS_DIR / "arm6.urdf").read_text()
    assert text.count('lower="-6.28318530717959" upper="6.28318530717959"') == 1
    assert text.count('lower="-3.14159265358979" upper="3.14159265358979"') == 1


def test_bodies(model):
    body = model.body
    assert max(body.values()) + 1 == EXPECTED_BODIES[model.name]
    assert body["base_link"] == 0
    if model.name == "arm6":
        assert body["finger_left"] == body["finger_right"] == body["gripper_base"] == body["link_6"] == 6
        mimic = model.urdf.joint_map["finger_right_joint"].mimic
        assert mimic.joint == "finger_left_joint" and mimic.multiplier == 1.0


def test_primitive_geometry_with_visuals_and_inertia(model):
    urdf = model.urdf
    n_collisions = sum(len(link.collisions) for link in urdf.robot.links)
    assert len(model.nodes) == n_collisions > 0  # primitives kept separate, none dropped
    materials = {m.name: tuple(m.color.rgba) for m in urdf.robot.materials}
    colours = []
    for link in urdf.robot.links:
        if link.name == "tool0":
            assert not link.collisions
            continue
        assert link.collisions, f"{link.name} has no collision geometry"
        assert len(link.visuals) == len(link.collisions), link.name
        for v, c in zip(link.visuals, link.collisions):
            assert v.geometry.mesh is None and c.geometry.mesh is None, link.name
            assert np.allclose(v.origin, c.origin), link.name
            for kind in ("box", "cylinder", "sphere"):
                assert (getattr(v.geometry, kind) is None) == (getattr(c.geometry, kind) is None)
            assert v.material.name in materials and v.material.color is None, link.name
        link_colours = {materials[v.material.name] for v in link.visuals}
        assert len(link_colours) == 1, link.name
        colours.append(link_colours.pop())
        inertial = link.inertial
        assert inertial is not None and inertial.mass > 0, link.name
        eig = np.linalg.eigvalsh(inertial.inertia)
        assert eig.min() > 0 and eig.max() <= eig.sum() - eig.max() + 1e-12, link.name
    assert len(set(colours)) == len(colours)  # a distinct colour per link


def test_home_poses_are_free_with_clearance(model):
    for pose in HOME_POSES[model.name]:
        q = model.cfg(pose)
        assert model.colliding_bodies(q) == set(), pose
        d, la, lb = model.clearance(q)
        assert d >= CLEARANCE - 1e-9, f"{model.name} {pose}: {la} - {lb} only {d:.4f} m apart"


@pytest.mark.parametrize("name", sorted(FOLDED_POSES))
def test_folded_poses_collide(name):
    model = Model.load(name)
    for pose, pair in FOLDED_POSES[name]:
        assert pair in model.colliding_bodies(model.cfg(pose)), pose


def test_planar_links_share_one_height():
    for name in ("planar_2r", "planar_3r"):
        urdf = load(name)
        urdf.update_cfg([0.3] * urdf.num_actuated_joints)
        for link in urdf.robot.links:
            if link.name.startswith("link_"):
                z = urdf.get_transform(link.name, collision_geometry=True)[2, 3]
                assert z == pytest.approx(0.30), (name, link.name)
                assert all(np.allclose(c.origin[:3, 3][2], 0.0) for c in link.collisions)
        for j in urdf.robot.joints:
            if j.type != "fixed":
                assert np.allclose(j.axis, [0, 0, 1]) and np.allclose(j.origin[:3, :3], np.eye(3))


def test_arm6_srdf():
    urdf = load("arm6")
    body = body_of_links(urdf)
    pairs = srdf_disabled("arm6")
    root = ET.parse(ROBOTS_DIR / "arm6.srdf").getroot()
    assert root.tag == "robot" and root.get("name") == "arm6"
    assert frozenset(("finger_left", "gripper_base")) in pairs
    never = {frozenset(("link_4", "link_6")), frozenset(("link_4", "gripper_base"))}
    for pair in pairs:
        a, b = sorted(pair)
        assert a in urdf.link_map and b in urdf.link_map, pair
        # Apart from the two wrist pairs that never touch within the limits (reason "Never"),
        # the SRDF only excuses contacts the product ignores anyway.
        assert abs(body[a] - body[b]) <= 1 or pair in never, pair
    assert never <= pairs


def test_arm6_twisted_frames():
    """The URDF is written with turned frames and negative axes (DH has work to do)."""
    urdf = load("arm6")
    axes = [tuple(urdf.joint_map[f"joint_{k}"].axis) for k in range(1, 7)]
    assert (0, -1, 0) in axes and (0, 0, -1) in axes
    turned = [k for k in range(1, 7) if not np.allclose(urdf.joint_map[f"joint_{k}"].origin[:3, :3], np.eye(3))]
    assert len(turned) >= 3
    # At q = 0 the wrist centre is 0.86 m ahead of J1, 0.14 m to the side, 0.72 m up.
    urdf.update_cfg([0.0] * urdf.num_actuated_joints)
    assert urdf.get_transform("link_5")[:3, 3] == pytest.approx([0.86, 0.14, 0.72])
    assert urdf.get_transform("tool0")[:3, 3] == pytest.approx([0.95, 0.14, 0.72])


def test_scara_quill_goes_down():
    urdf = load("scara")
    urdf.update_cfg([0.0, 0.0, 0.0, 0.0])
    z0 = urdf.get_transform("tool0")[2, 3]
    urdf.update_cfg([0.0, 0.0, 0.25, 0.0])
    assert urdf.get_transform("tool0")[2, 3] == pytest.approx(z0 - 0.25)


def dh_frames(rows, q) -> list[np.ndarray]:
    """World poses (n + 1, 4, 4) of the DH frames F_0..F_n at joint values ``q``."""
    frames = [np.eye(4)]
    for (a, alpha, d, theta, kind, sign, offset), qk in zip(rows, q):
        if kind == "R":
            theta = sign * qk + offset
        else:
            d = sign * qk + offset
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        frames.append(
            frames[-1]
            @ np.array(
                [
                    [ct, -st * ca, st * sa, a * ct],
                    [st, ct * ca, -ct * sa, a * st],
                    [0, sa, ca, d],
                    [0, 0, 0, 1.0],
                ]
            )
        )
    return frames


@pytest.mark.parametrize("name", sorted(DH_TABLES))
def test_readme_dh_table_matches_urdf(name):
    """Joint k turns about z of F_{k-1} (sign included) and F_n @ T_tool is tool0."""
    urdf = load(name)
    rows, t_tool = DH_TABLES[name]
    chain = [jn for jn in urdf.actuated_joint_names if jn.startswith("joint_")]
    assert len(chain) == len(rows)
    for q in random_cfgs(urdf, 20, np.random.default_rng(11)):
        urdf.update_cfg([float(x) for x in q])
        qs = dict(zip(urdf.actuated_joint_names, q))
        frames = dh_frames(rows, [qs[jn] for jn in chain])
        for k, jn in enumerate(chain):
            joint = urdf.joint_map[jn]
            t_child = urdf.get_transform(joint.child, collision_geometry=True)
            axis = t_child[:3, :3] @ joint.axis
            z, origin = frames[k][:3, 2], frames[k][:3, 3]
            assert z == pytest.approx(rows[k][5] * axis, abs=1e-9), (jn, q)
            # the DH origin lies on the joint axis line
            off = origin - t_child[:3, 3]
            assert off - (off @ axis) * axis == pytest.approx(np.zeros(3), abs=1e-9), (jn, q)
        tool = urdf.get_transform("tool0", collision_geometry=True)
        assert frames[-1] @ t_tool == pytest.approx(tool, abs=1e-9), q


@pytest.mark.parametrize("name", sorted(EXPECTED_JOINTS))
def test_random_self_collision_fraction(name):
    frac = collision_fraction(name)
    if name in ("planar_3r", "paper_arm"):
        assert frac > 0.0
    assert frac < 0.4


if __name__ == "__main__":
    for robot_name in sorted(EXPECTED_JOINTS):
        print(f"{robot_name:10s} {collision_fraction(robot_name):.4f}")
