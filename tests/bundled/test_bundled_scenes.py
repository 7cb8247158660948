"""The bundled scenes (scenes/): they load, and every query is a fair planning problem.

For each query: the joint count matches the robot (``Query.check_against``), start
and goal lie within the joint limits with at least 5 cm clearance
(``ExactChecker.distance``, the robot's SRDF applied), and the straight joint-space
line between them is blocked (ExactChecker on a dense interpolation). The slow tests
plan every query with OMPL's RRTConnect on a 1 cm padded ExactChecker, and every
query of at most 4 active joints with the certified planner of the command line at
its default (auto) resolution, re-checking each path densely with the ExactChecker.

A MoveIt ``.scene`` file cannot hold queries: ``tabletop_queries.yaml`` includes the
obstacles of ``tabletop.scene`` (``include:``) and adds them, so it is a complete scene.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import ROBOTS, SCENES
from scene_factory import DELETE, GARBAGE, SCENE_TEXT_GARBAGE, refused, some, value_paths, with_value

from cspace_planner.cli import main as cli
from cspace_planner.collision.exact import ExactChecker
from cspace_planner.io.robot import load_robot
from cspace_planner.io.scene_files import load_scene
from cspace_planner.model.scene import Scene

CLEARANCE = 0.05  # m, at start and goal
STEP = 0.002  # rad or m: largest joint step of the straight-line interpolation
MAP_JOINTS = 4  # the dense certified map supports up to this many active joints
# arm6's wrist yoke (link_4) and its flange and palm (link_6, gripper_base) are non-adjacent
# bodies when all six joints move; they never touch within the joint limits (see
# test_arm6_wrist_pairs_never_touch) but are never more than 4 cm apart either, so
# robots/arm6.srdf disables them (reason "Never").
ARM6_WRIST_PAIRS = [("link_4", "link_6"), ("link_4", "gripper_base")]

SCENE_FILES = sorted(p.name for p in SCENES.iterdir() if p.suffix in (".yaml", ".scene"))
QUERY_FILES = [n for n in SCENE_FILES if not n.endswith(".scene")]  # a .scene file holds no queries

_robots: dict = {}


def robot_joint_count(urdf) -> int:
    if urdf not in _robots:
        _robots[urdf] = load_robot(urdf).n
    return _robots[urdf]


def active_joints(q) -> int:
    """Number of joints a query plans (its ``joints``, else the robot's movable ones less ``fixed``)."""
    return len(q.joints) if q.joints else robot_joint_count(q.robot) - len(q.fixed or {})


def all_queries(max_joints=None):
    out = []
    for name in QUERY_FILES:
        for q in load_scene(SCENES / name).queries:
            if max_joints is None or active_joints(q) <= max_joints:
                out.append(pytest.param(name, q.name, id="%s:%s" % (name, q.name)))
    return out


_cache: dict = {}


def problem(scene_name: str, query_name: str, **checker_kwargs):
    """(query, chain, checker) of one bundled query; the robot's SRDF is used when it has one."""
    key = (scene_name, query_name, tuple(sorted(checker_kwargs.items())))
    if key not in _cache:
        scene = load_scene(SCENES / scene_name)
        q = scene.query(query_name)
        full = load_robot(q.robot)
        planned = q.check_against(full.joint_names)
        chain = load_robot(q.robot, joints=list(planned), fixed=q.fixed)
        srdf = q.robot.with_suffix(".srdf")
        checker = ExactChecker(chain, scene, srdf=srdf if srdf.is_file() else None, **checker_kwargs)
        _cache[key] = (q, chain, checker)
    return _cache[key]


def all_six_arm6(q) -> bool:
    return q.robot.name == "arm6.urdf" and q.joints is None and not q.fixed


def straight_line(a, b, step=STEP) -> np.ndarray:
    a, b = np.asarray(a, float), np.asarray(b, float)
    m = max(2, int(np.ceil(np.abs(b - a).max() / step)) + 1)
    return a + np.linspace(0.0, 1.0, m)[:, None] * (b - a)


def dense_path(path, steps) -> np.ndarray:
    """(m, n) float — the polyline ``path`` (k, n) sampled so that no joint j moves more than
    ``steps[j]`` between samples (rad or m); the vertices are included."""
    path = np.asarray(path, float)
    rows = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        m = max(1, int(np.ceil(np.max(np.abs(b - a) / steps))))
        rows.append(a + np.linspace(0.0, 1.0, m + 1)[1:, None] * (b - a))
    return np.vstack(rows)


# -- files ------------------------------------------------------------------------------------


def test_the_expected_scenes_are_bundled():
    for name in (
        "paper_case.yaml",
        "planar_maze.yaml",
        "shelf.yaml",
        "clutter.yaml",
        "scara_bins.yaml",
        "tabletop.scene",
        "tabletop_queries.yaml",
        "workcell_mesh.yaml",
    ):
        assert name in SCENE_FILES
    assert (SCENES / "README.md").is_file()
    assert sorted(p.name for p in (SCENES / "meshes").glob("*.stl")) == ["bracket.stl", "hopper.stl"]


@pytest.mark.parametrize("name", SCENE_FILES)
def test_scene_loads(name):
    scene = load_scene(SCENES / name)
    assert len(scene.obstacles) >= 5
    if name.endswith(".scene"):
        assert scene.queries == ()
        return
    assert len(scene.queries) >= 3
    for q in scene.queries:
        assert q.robot is not None and q.robot.is_file() and q.robot.parent == ROBOTS.resolve()


def test_tabletop_queries_include_the_moveit_scene():
    # the include gives exactly the .scene file's obstacles, at the same poses
    text = (SCENES / "tabletop_queries.yaml").read_text()
    assert re.search(r"^include: tabletop\.scene$", text, flags=re.M)
    assert "obstacles:" not in text
    own = load_scene(SCENES / "tabletop.scene").obstacles
    got = load_scene(SCENES / "tabletop_queries.yaml").obstacles
    assert [ob.name for ob in got] == [ob.name for ob in own]
    for a, b in zip(got, own):
        assert (a.shape.kind, a.shape.size, a.shape.radius, a.shape.length) == (
            b.shape.kind,
            b.shape.size,
            b.shape.radius,
            b.shape.length,
        )
        np.testing.assert_allclose(a.pose, b.pose, atol=1e-12)


def test_kinds_of_obstacles():
    kinds = {n: {ob.shape.kind.value for ob in load_scene(SCENES / n).obstacles} for n in SCENE_FILES}
    assert kinds["clutter.yaml"] == {"box", "sphere", "cylinder", "cone"}
    assert 18 <= len(load_scene(SCENES / "clutter.yaml").obstacles) <= 24
    assert "mesh" in kinds["workcell_mesh.yaml"]
    assert "cone" in kinds["tabletop.scene"]


def test_tabletop_scene_is_moveit2_text():
    lines = (SCENES / "tabletop.scene").read_text().splitlines()
    assert lines[-1] == "."
    # MoveIt 2 layout: after '* name' the object pose (x y z, then qx qy qz qw)
    first = lines.index("* table")
    assert len(lines[first + 1].split()) == 3 and len(lines[first + 2].split()) == 4


def test_robots_of_the_queries():
    robots = {n: {q.robot.name for q in load_scene(SCENES / n).queries} for n in QUERY_FILES}
    assert robots["paper_case.yaml"] == {"paper_arm.urdf"}
    assert robots["planar_maze.yaml"] == {"planar_2r.urdf", "planar_3r.urdf"}
    assert robots["shelf.yaml"] == {"arm6.urdf"}
    assert robots["clutter.yaml"] == {"paper_arm.urdf", "arm6.urdf"}
    assert robots["scara_bins.yaml"] == {"scara.urdf"}
    assert robots["tabletop_queries.yaml"] == {"paper_arm.urdf"}
    shelf = load_scene(SCENES / "shelf.yaml").queries
    locked = [
        q
        for q in shelf
        if q.joints == ("joint_1", "joint_2", "joint_3") and set(q.fixed) == {"joint_4", "joint_5", "joint_6"}
    ]
    assert len(locked) >= 3  # the certified planner's showcase; the six-joint queries come on top
    assert any(all_six_arm6(q) for q in shelf)


def test_readme_describes_every_scene_and_query():
    text = (SCENES / "README.md").read_text()
    for name in SCENE_FILES:
        assert name in text, name
    for name in QUERY_FILES:
        for q in load_scene(SCENES / name).queries:
            assert re.search(r"\b%s\b" % re.escape(q.name), text), q.name


# -- queries ----------------------------------------------------------------------------------


@pytest.mark.parametrize("scene_name,query_name", all_queries())
def test_query_fits_the_robot(scene_name, query_name):
    q, chain, _ = problem(scene_name, query_name)
    assert chain.n == len(q.start) == len(q.goal) == active_joints(q)
    assert tuple(chain.joint_names) == (q.joints or chain.joint_names)
    for v in (np.array(q.start), np.array(q.goal)):
        assert np.all(v >= chain.lower) and np.all(v <= chain.upper), (v, chain.lower, chain.upper)


@pytest.mark.parametrize("scene_name,query_name", all_queries())
def test_query_clearance(scene_name, query_name):
    q, chain, checker = problem(scene_name, query_name)
    for v in (q.start, q.goal):
        assert checker.distance(v) >= CLEARANCE, (v, checker.colliding_pairs(v))


def test_arm6_srdf_disables_the_wrist_pairs_and_no_other_non_adjacent_pair():
    # bodies of arm6 (robots/README.md): 0 base, 1..6 = link_1..link_6, body 6 also holds the gripper
    body = {
        "base_link": 0,
        "link_1": 1,
        "link_2": 2,
        "link_3": 3,
        "link_4": 4,
        "link_5": 5,
        "link_6": 6,
        "tool0": 6,
        "gripper_base": 6,
        "finger_left": 6,
        "finger_right": 6,
    }
    root = ET.parse(ROBOTS / "arm6.srdf").getroot()
    far = {}
    for e in root.iter("disable_collisions"):
        a, b = e.get("link1"), e.get("link2")
        if abs(body[a] - body[b]) >= 2:
            far[frozenset((a, b))] = e.get("reason")
    assert far == {frozenset(p): "Never" for p in ARM6_WRIST_PAIRS}


def test_arm6_six_joint_queries_full_clearance():
    # with the wrist pairs disabled by the SRDF, the six-joint queries keep 5 cm from everything,
    # the robot's own other pairs included; without it the wrist pairs are closer than that
    six = [q for q in load_scene(SCENES / "shelf.yaml").queries if all_six_arm6(q)]
    assert len(six) >= 3
    for q in six:
        _, chain, checker = problem("shelf.yaml", q.name)
        bare = ExactChecker(chain, Scene(()))  # no SRDF, no obstacles: self-clearance only
        for v in (q.start, q.goal):
            assert checker.distance(v) >= CLEARANCE, (q.name, v)
            assert bare.distance(v) < CLEARANCE, (q.name, v)


def test_arm6_wrist_pairs_never_touch():
    # only the two wrist pairs are checked here; their relative pose depends on joint_5 and
    # joint_6 alone, so a sweep over those two joints covers every configuration
    chain = load_robot(ROBOTS / "arm6.urdf")
    body = {
        "base_link": 0,
        "link_1": 1,
        "link_2": 2,
        "link_3": 3,
        "link_4": 4,
        "link_5": 5,
        "link_6": 6,
        "gripper_base": 6,
        "finger_left": 6,
        "finger_right": 6,
    }
    others = [(a, b) for a in body for b in body if body[b] - body[a] >= 2 and (a, b) not in ARM6_WRIST_PAIRS]
    checker = ExactChecker(chain, Scene(()), allowed_pairs=others)
    q5 = np.linspace(chain.lower[4], chain.upper[4], 161)
    q6 = np.linspace(chain.lower[5], chain.upper[5], 25)
    Q = np.array([[0.0, 0.5, 0.5, 0.0, a, b] for a in q5 for b in q6])
    assert not checker.in_collision_batch(Q).any()
    d = np.array([checker.distance(v) for v in Q[::5]])
    assert d.min() > 0.005  # they never touch ...
    assert d.max() < 0.045  # ... and are never 5 cm apart (at most ~4.0 cm)


@pytest.mark.parametrize("scene_name,query_name", all_queries())
def test_straight_line_is_blocked(scene_name, query_name):
    q, chain, checker = problem(scene_name, query_name)
    line = straight_line(q.start, q.goal)
    hits = checker.in_collision_batch(line)
    assert not hits[0] and not hits[-1]
    assert hits.any(), "the straight line of %s is free" % query_name


@pytest.mark.slow
@pytest.mark.parametrize("scene_name,query_name", all_queries())
def test_query_is_solvable(scene_name, query_name):
    ob = pytest.importorskip("ompl.base")
    from ompl import geometric as og
    from ompl import util as ou

    q, chain, checker = problem(scene_name, query_name)
    _, _, padded = problem(scene_name, query_name, padding=0.01)
    ou.setLogLevel(ou.LOG_ERROR)
    n = chain.n
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(chain.lower[i]))
        bounds.setHigh(i, float(chain.upper[i]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    hit = padded.in_collision
    ss.setStateValidityChecker(lambda s: not hit([s[i] for i in range(n)]))
    si.setStateValidityCheckingResolution(0.002)
    start, goal = si.allocState(), si.allocState()
    for i in range(n):
        start[i], goal[i] = float(q.start[i]), float(q.goal[i])
    ss.setStartAndGoalStates(start, goal)
    ss.setPlanner(og.RRTConnect(si))
    ss.solve(30.0)
    assert ss.haveExactSolutionPath(), "RRTConnect found no path for %s" % query_name
    path = ss.getSolutionPath()
    pts = np.array([[s[i] for i in range(n)] for s in path.getStates()])
    np.testing.assert_allclose(pts[0], q.start, atol=1e-9)
    np.testing.assert_allclose(pts[-1], q.goal, atol=1e-9)
    dense = np.concatenate([straight_line(a, b) for a, b in zip(pts[:-1], pts[1:])])
    assert not checker.in_collision_batch(dense).any()


# -- the certified planner of the command line on every query it supports ---------------------


@pytest.fixture(scope="module")
def map_cache(tmp_path_factory):
    """One cache folder for the module: a scene's map is built once and reused by its queries."""
    folder = tmp_path_factory.mktemp("map_cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(folder))
        yield folder


@pytest.mark.slow
@pytest.mark.parametrize("scene_name,query_name", all_queries(max_joints=MAP_JOINTS))
def test_query_plans_certified_at_auto_resolution(scene_name, query_name, map_cache, tmp_path, capsys):
    q, chain, checker = problem(scene_name, query_name)
    out = tmp_path / "path.json"
    code = cli.main(
        [
            "plan",
            str(q.robot),
            "--scene",
            str(SCENES / scene_name),
            "--query",
            query_name,
            "--quiet",
            "--seed",
            "1",
            "-o",
            str(out),
        ]
    )
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert re.search(r"^plan: exact .* certified yes", printed.out, flags=re.M), printed.out
    doc = json.loads(out.read_text())
    assert doc["status"] == "exact" and doc["certified"] is True
    assert doc["joint_names"] == list(chain.joint_names)
    path = np.array(doc["path"])
    assert path.ndim == 2 and path.shape[1] == chain.n and len(path) >= 2
    # the path joins the query's start and goal (continuous joints: the goal up to whole turns)
    np.testing.assert_allclose(path[0], q.start, atol=1e-9)
    turns = np.where(chain.wrap, np.round((path[-1] - np.asarray(q.goal)) / (2 * np.pi)), 0.0)
    np.testing.assert_allclose(path[-1] - 2 * np.pi * turns, q.goal, atol=1e-9)
    # ... and is collision-free all along: no joint moves more than 0.5 % of its range (and not
    # more than STEP) between two checked configurations
    span = np.where(chain.wrap, 2 * np.pi, chain.upper - chain.lower)
    dense = dense_path(path, np.minimum(STEP, 0.005 * span))
    assert not checker.in_collision_batch(dense).any()


# -- every value of every bundled scene replaced by garbage: one SceneError, or sane numbers --


def _small(doc):
    """The first obstacle of each shape kind and the first query: every kind of field, few loads."""
    if not isinstance(doc, dict) or "obstacles" not in doc:
        return doc
    out, kinds = dict(doc), set()
    out["obstacles"] = []
    for ob in doc.get("obstacles") or []:
        kind = next(k for k in ("box", "sphere", "cylinder", "cone", "mesh") if k in ob)
        if kind not in kinds:
            kinds.add(kind)
            out["obstacles"].append(ob)
    if doc.get("queries"):
        out["queries"] = doc["queries"][:1]
    return out


@pytest.fixture(scope="module")
def scene_copy(tmp_path_factory):
    import shutil

    base = tmp_path_factory.mktemp("garbage")
    shutil.copytree(SCENES, base / "scenes")
    shutil.copytree(ROBOTS, base / "robots")
    return base / "scenes"


FULL = [False, pytest.param(True, marks=pytest.mark.slow, id="full")]


@pytest.mark.parametrize("full", FULL)
@pytest.mark.parametrize("name", [n for n in SCENE_FILES if n.endswith(".yaml")])
def test_every_yaml_value_replaced_by_garbage(name, full, scene_copy):
    """Each value (and each key deleted) of a bundled YAML scene replaced by GARBAGE values (all
    of them in the slow run, four per value by default), the include path included: load_scene
    raises only SceneError, or gives sane numbers."""
    import yaml

    doc = _small(yaml.safe_load((SCENES / name).read_text()))
    out = scene_copy / "fuzz.yaml"
    loads = errors = 0
    for i, path in enumerate(value_paths(doc)):
        for value in some(GARBAGE, i, full) + ([DELETE] if path else []):
            try:
                text = yaml.safe_dump(with_value(doc, path, value))
            except ValueError:  # an int too long for str()
                continue
            out.write_text(text)
            loads += 1
            errors += refused(out)
    assert loads > 50 and errors > loads // 3, (loads, errors)


@pytest.mark.parametrize("full", FULL)
def test_every_scene_text_token_replaced_by_garbage(full, scene_copy):
    """Each token of tabletop.scene replaced by SCENE_TEXT_GARBAGE tokens (all of them in the
    slow run, two per token by default), and each line deleted: load_scene raises only
    SceneError, or gives sane numbers."""
    lines = (SCENES / "tabletop.scene").read_text().splitlines()
    out = scene_copy / "fuzz.scene"
    variants = ["\n".join(lines[:i] + lines[i + 1 :]) + "\n" for i in range(len(lines))]
    n = 0
    for i, line in enumerate(lines):
        toks = line.split()
        for j in range(len(toks)):
            n += 1
            for bad in some(SCENE_TEXT_GARBAGE, n, full, 2):
                new = " ".join(toks[:j] + [bad] + toks[j + 1 :])
                variants.append("\n".join(lines[:i] + [new] + lines[i + 1 :]) + "\n")
    errors = 0
    for text in variants:
        out.write_text(text)
        errors += refused(out)
    assert errors > len(variants) // 2, (errors, len(variants))
