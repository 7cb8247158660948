"""The bundled scenes (scenes/): they load, and every query is a fair planning problem.

For each query: the joint count matches the robot (``Query.check_against``), start
and goal lie within the joint limits with at least 5 cm clearance
(``ExactChecker.distance``), and the straight joint-space line between them is
blocked (ExactChecker on a dense interpolation). The slow test plans every query
with OMPL's RRTConnect on a 1 cm padded ExactChecker and re-checks the path densely.

A MoveIt ``.scene`` file cannot hold queries: ``<stem>_queries.yaml`` next to it
(queries only, no obstacles) supplies them.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import ROBOTS, SCENES
from cspace_planner.exact import ExactChecker
from cspace_planner.robot import load_robot
from cspace_planner.scene import Scene, load_scene

CLEARANCE = 0.05  # m, at start and goal
STEP = 0.002  # rad or m: largest joint step of the straight-line interpolation
# arm6's wrist yoke (link_4) and its flange and palm (link_6, gripper_base) are non-adjacent
# bodies when all six joints move; they never touch within the joint limits (see
# test_arm6_wrist_pairs_never_touch) but are never more than 4 cm apart either.
ARM6_WRIST_PAIRS = [("link_4", "link_6"), ("link_4", "gripper_base")]

SCENE_FILES = sorted(p.name for p in SCENES.iterdir() if p.suffix in (".yaml", ".scene"))
QUERY_FILES = [n for n in SCENE_FILES if not n.endswith("_queries.yaml")]


def scene_with_queries(name: str) -> Scene:
    scene = load_scene(SCENES / name)
    companion = SCENES / (name.rsplit(".", 1)[0] + "_queries.yaml")
    if name.endswith(".scene") and companion.is_file():
        scene = Scene(scene.obstacles, load_scene(companion).queries, scene.source)
    return scene


def all_queries():
    out = []
    for name in QUERY_FILES:
        for q in scene_with_queries(name).queries:
            out.append(pytest.param(name, q.name, id="%s:%s" % (name, q.name)))
    return out


_cache: dict = {}


def problem(scene_name: str, query_name: str, **checker_kwargs):
    """(query, chain, checker) of one bundled query; the robot's SRDF is used when it has one."""
    key = (scene_name, query_name, tuple(sorted(checker_kwargs.items())))
    if key not in _cache:
        scene = scene_with_queries(scene_name)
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


# -- files ------------------------------------------------------------------------------------

def test_the_expected_scenes_are_bundled():
    for name in ("paper_case.yaml", "planar_maze.yaml", "shelf.yaml", "clutter.yaml", "scara_bins.yaml",
                 "tabletop.scene", "tabletop_queries.yaml", "workcell_mesh.yaml"):
        assert name in SCENE_FILES
    assert (SCENES / "README.md").is_file()
    assert sorted(p.name for p in (SCENES / "meshes").glob("*.stl")) == ["bracket.stl", "hopper.stl"]


@pytest.mark.parametrize("name", SCENE_FILES)
def test_scene_loads(name):
    scene = load_scene(SCENES / name)
    if name.endswith("_queries.yaml"):
        assert scene.obstacles == () and len(scene.queries) >= 3
        return
    assert len(scene.obstacles) >= 5
    assert len(scene_with_queries(name).queries) >= 3
    for q in scene_with_queries(name).queries:
        assert q.robot is not None and q.robot.is_file() and q.robot.parent == ROBOTS.resolve()


def test_kinds_of_obstacles():
    kinds = {n: {ob.shape.kind.value for ob in load_scene(SCENES / n).obstacles} for n in QUERY_FILES}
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
    robots = {n: {q.robot.name for q in scene_with_queries(n).queries} for n in QUERY_FILES}
    assert robots["paper_case.yaml"] == {"paper_arm.urdf"}
    assert robots["planar_maze.yaml"] == {"planar_2r.urdf", "planar_3r.urdf"}
    assert robots["shelf.yaml"] == {"arm6.urdf"}
    assert robots["clutter.yaml"] == {"paper_arm.urdf", "arm6.urdf"}
    assert robots["scara_bins.yaml"] == {"scara.urdf"}
    assert robots["tabletop.scene"] == {"paper_arm.urdf"}
    shelf = scene_with_queries("shelf.yaml").queries
    assert any(q.joints == ("joint_1", "joint_2", "joint_3") and set(q.fixed) == {"joint_4", "joint_5", "joint_6"}
               for q in shelf)
    assert any(all_six_arm6(q) for q in shelf)


def test_readme_describes_every_scene_and_query():
    text = (SCENES / "README.md").read_text()
    for name in SCENE_FILES:
        assert name in text, name
    for name in QUERY_FILES:
        for q in scene_with_queries(name).queries:
            assert re.search(r"\b%s\b" % re.escape(q.name), text), q.name


# -- queries ----------------------------------------------------------------------------------

@pytest.mark.parametrize("scene_name,query_name", all_queries())
def test_query_fits_the_robot(scene_name, query_name):
    q, chain, _ = problem(scene_name, query_name)
    assert chain.n == len(q.start) == len(q.goal)
    assert tuple(chain.joint_names) == (q.joints or chain.joint_names)
    for v in (np.array(q.start), np.array(q.goal)):
        assert np.all(v >= chain.lower) and np.all(v <= chain.upper), (v, chain.lower, chain.upper)


@pytest.mark.parametrize("scene_name,query_name", all_queries())
def test_query_clearance(scene_name, query_name):
    q, chain, checker = problem(scene_name, query_name)
    if all_six_arm6(q):
        # the obstacles keep their 5 cm; the wrist's own pairs allow at most 4 cm (see above)
        _, _, relaxed = problem(scene_name, query_name, allowed_pairs=tuple(ARM6_WRIST_PAIRS))
        for v in (q.start, q.goal):
            assert relaxed.distance(v) >= CLEARANCE
            assert checker.distance(v) >= 0.035
        return
    for v in (q.start, q.goal):
        assert checker.distance(v) >= CLEARANCE, (v, checker.colliding_pairs(v))


@pytest.mark.xfail(strict=True, reason="arm6: link_4 (wrist yoke) is within 4 cm of link_6 / gripper_base at "
                                       "every wrist angle; robots/arm6.srdf does not disable these pairs")
def test_arm6_six_joint_queries_full_clearance():
    worst = min(problem("shelf.yaml", q.name)[2].distance(v)
                for q in scene_with_queries("shelf.yaml").queries if all_six_arm6(q) for v in (q.start, q.goal))
    assert worst >= CLEARANCE


def test_arm6_wrist_pairs_never_touch():
    # only the two wrist pairs are checked here; their relative pose depends on joint_5 and
    # joint_6 alone, so a sweep over those two joints covers every configuration
    chain = load_robot(ROBOTS / "arm6.urdf")
    body = {"base_link": 0, "link_1": 1, "link_2": 2, "link_3": 3, "link_4": 4, "link_5": 5,
            "link_6": 6, "gripper_base": 6, "finger_left": 6, "finger_right": 6}
    others = [(a, b) for a in body for b in body
              if body[b] - body[a] >= 2 and (a, b) not in ARM6_WRIST_PAIRS]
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
    from ompl import geometric as og, util as ou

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
