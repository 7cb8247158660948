"""Bubble-certified attachment of endpoints, against dense exact checks."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOTS, SCENES
from engine.tree_checks import MBM, collision_only_urdf

from cspace_planner import PlanningError, load_robot, load_scene
from cspace_planner.collision.exact import ExactChecker, fcl_geometry
from cspace_planner.engine.build import build_cspace
from cspace_planner.engine.cmap import CSpaceMap
from cspace_planner.model.kinematics import body_levers, joint_levers
from cspace_planner.model.scene import Scene
from cspace_planner.planning.attach import attach, segment_clear
from cspace_planner.planning.planner import check_clear


def test_certified_segments_are_collision_free_densely(rng):
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    scene = load_scene(SCENES / "paper_case.yaml")
    exact = ExactChecker(chain, scene)
    levers = joint_levers(chain)
    accepted = 0
    for _ in range(60):
        q0 = chain.sample(1, rng)[0]
        q1 = q0 + rng.normal(scale=0.15, size=chain.n)
        if segment_clear(exact, levers, q0, q1):
            accepted += 1
            dense = q0 + np.linspace(0, 1, 400)[:, None] * (q1 - q0)
            assert not exact.in_collision_batch(dense).any()
    assert accepted > 5


def test_attach_reaches_a_free_cell_from_an_uncertified_start(rng):
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    scene = load_scene(SCENES / "paper_case.yaml")
    cmap = build_cspace(chain, scene, resolution=48)
    exact = ExactChecker(chain, scene)
    levers = joint_levers(chain)
    Q = chain.sample(4000, rng)
    lonely = Q[~cmap.is_free_batch(Q) & ~exact.in_collision_batch(Q)]
    assert len(lonely) > 10
    found = 0
    for q in lonely[:15]:
        a = attach(cmap, exact, levers, q)
        if a is not None:
            found += 1
            assert cmap.is_free(a.to) and a.cell == cmap.cell_of(a.to)
            dense = q + np.linspace(0, 1, 300)[:, None] * (a.to - q)
            assert not exact.in_collision_batch(dense).any()
    assert found >= 5


def test_attach_and_segment_clear_refuse_non_finite_input():
    """Joint values, levers and margins must be finite before they reach the exact checker
    (NaN and inf transforms crash python-fcl)."""
    chain = load_robot(ROBOTS / "planar_2r.urdf")
    exact = ExactChecker(chain, Scene(obstacles=(), queries=(), source=None))
    levers = joint_levers(chain)
    cmap = CSpaceMap(np.ones((8, 8), bool), chain.joint_names, chain.lower, chain.upper, wrap=chain.wrap)
    ok = np.zeros(chain.n)
    assert segment_clear(exact, levers, ok, ok + 0.1)  # nothing to hit
    name = chain.joint_names[1]
    for bad in (float("nan"), float("inf"), -float("inf")):
        q = ok.copy()
        q[1] = bad
        with pytest.raises(PlanningError, match="motion start: joint '%s' = %r is not finite" % (name, bad)):
            segment_clear(exact, levers, q, ok)
        with pytest.raises(PlanningError, match="motion end: joint '%s' = %r is not finite" % (name, bad)):
            segment_clear(exact, levers, ok, q)
        with pytest.raises(PlanningError, match="configuration to attach: joint '%s' = %r" % (name, bad)):
            attach(cmap, exact, levers, q)
        with pytest.raises(PlanningError, match="start: joint '%s' = %r is not finite" % (name, bad)):
            check_clear(exact, q, "start", 0.0)
        with pytest.raises(PlanningError, match="joint levers: joint '%s'" % name):
            segment_clear(exact, np.array([levers[0], bad]), ok, ok + 0.1)
        with pytest.raises(PlanningError, match="margin must be a finite distance"):
            segment_clear(exact, levers, ok, ok + 0.1, margin=bad)
    with pytest.raises(PlanningError, match="margin must be a finite distance"):
        attach(cmap, exact, levers, ok, margin=-0.1)
    with pytest.raises(PlanningError, match="window must be an integer"):
        attach(cmap, exact, levers, ok, window=1000)  # 2001^2 candidate cells
    with pytest.raises(PlanningError, match="motion start: 3 values for 2 joints"):
        segment_clear(exact, levers, [0.0, 0.0, 0.0], ok)


# -- per-body-pair bubbles ------------------------------------------------------------------


@pytest.fixture(scope="module")
def ur5_box(tmp_path_factory):
    """The MotionBenchMaker UR5 (collision meshes, its SRDF) in its box scene: its SRDF leaves
    pairs checked that sit 6-17 mm apart at every configuration."""
    urdf = collision_only_urdf(MBM / "ur5.urdf", tmp_path_factory.mktemp("mbm"))
    chain = load_robot(urdf)
    scene = load_scene(MBM / "box_ur5_scene0001.yaml")
    return chain, scene, ExactChecker(chain, scene, srdf=MBM / "ur5.srdf")


def test_body_levers_bound_each_bodys_motion(rng, tmp_path):
    """Turning joint j by a small angle moves no point of body b further than R[j, b] times it,
    and no body before joint j at all; the joint levers are the largest over the bodies (so they
    bound every point of the robot)."""
    ur5 = collision_only_urdf(MBM / "ur5.urdf", tmp_path)
    for chain in [load_robot(ROBOTS / n) for n in ("paper_arm.urdf", "arm6.urdf", "scara.urdf")] + [load_robot(ur5)]:
        R = body_levers(chain)
        assert R.shape == (chain.n, chain.n + 1)
        np.testing.assert_array_equal(R.max(axis=1), joint_levers(chain))
        for q in chain.sample(60, rng):
            frames = chain.fk(q)
            for j in range(chain.n):
                dq = np.zeros(chain.n)
                dq[j] = 1e-4
                moved = chain.fk(q + dq)
                for b in range(chain.n + 1):
                    for g in chain.bodies[b].collisions:
                        pts = [np.zeros(3)] + (list(g.shape.vertices[::25]) if g.shape.vertices is not None else [])
                        for p in pts:
                            p0 = (frames[b] @ g.pose @ np.append(p, 1.0))[:3]
                            p1 = (moved[b] @ g.pose @ np.append(p, 1.0))[:3]
                            assert np.linalg.norm(p1 - p0) <= R[j, b] * 1e-4 * (1 + 1e-6) + 1e-12, (chain.source, j, b)


def _pair_distances(exact):
    """``distances(q)``: per body pair of ``exact.gap_pairs``, the smallest FCL distance over its
    checked geometry pairs, from FCL objects of its own placed at ``chain.fk(q)`` (the reference
    for body_gaps)."""
    import fcl

    chain, scene = exact.chain, exact.scene

    def obj(shape, pose):
        return fcl.CollisionObject(fcl_geometry(shape), fcl.Transform(pose[:3, :3], pose[:3, 3]))

    robot = {
        (b, gi): obj(g.shape, np.eye(4)) for b in range(chain.n + 1) for gi, g in enumerate(chain.bodies[b].collisions)
    }
    obstacles = [obj(ob.shape, ob.pose) for ob in scene.obstacles]
    pairs = [((b, gi), o, (b, 0)) for (b, gi) in robot for o in obstacles]
    pairs += [(a, robot[c], (c[0], a[0])) for a, c in exact.rules.checked_geometry_pairs()]
    req = fcl.DistanceRequest()

    def distances(q):
        frames = chain.fk(q)
        for (b, gi), o in robot.items():
            pose = (chain.base if b == 0 else frames[b]) @ chain.bodies[b].collisions[gi].pose
            o.setTransform(fcl.Transform(pose[:3, :3], pose[:3, 3]))
        best = {}
        for a, other, key in pairs:
            best[key] = min(best.get(key, np.inf), fcl.distance(robot[a], other, req))
        return np.array([best.get(tuple(p), np.inf) for p in exact.gap_pairs.tolist()])

    return distances


def test_body_gaps_are_the_pairs_distances(ur5_box, rng):
    """Each body pair's gap is its closest geometry pair's FCL distance; their minimum is
    ``distance``; with caps, a pair is at least min(distance, cap) and never more than its
    distance."""
    chain, scene, exact = ur5_box
    pairs = exact.gap_pairs
    assert ((pairs[:, 0] > pairs[:, 1]) | (pairs == 0).all(axis=1)).all() and len(np.unique(pairs, axis=0)) == len(
        pairs
    )
    assert [0, 0] in pairs.tolist()  # the base against the box
    assert {(b, 0) for b in range(1, chain.n + 1) if chain.bodies[b].collisions} <= set(map(tuple, pairs.tolist()))
    tested = 0
    reference = _pair_distances(exact)
    for q in chain.sample(60, rng):
        if exact.in_collision(q):
            continue
        tested += 1
        ref = reference(q)
        gaps = exact.body_gaps(q)
        np.testing.assert_allclose(gaps, ref, rtol=0, atol=1e-7)
        assert gaps.min() == pytest.approx(exact.distance(q), abs=1e-9)
        caps = ref * rng.uniform(0.0, 2.0, len(ref))
        capped = exact.body_gaps(q, caps)
        assert (capped >= np.minimum(ref, caps) - 1e-7).all() and (capped <= ref + 1e-7).all()
        if tested == 8:
            break
    assert tested == 8


def test_pair_bubbles_certify_segments_densely_and_take_long_steps(ur5_box, rng):
    """Segments the per-pair bubbles certify are collision-free at 600 points; a motion of the
    shoulder joints alone is certified in fewer bubbles than one bubble over all pairs could
    (its radius the smallest distance, 6-17 mm here, over the arm's whole lever sum)."""
    chain, scene, exact = ur5_box
    levers = joint_levers(chain)
    calls = []
    measure = exact.body_gaps
    exact.body_gaps = lambda q, caps=None: calls.append(1) or measure(q, caps)
    try:
        accepted = 0
        for q0 in chain.sample(40, rng):
            if exact.in_collision(q0):
                continue
            q1 = q0 + rng.normal(scale=0.1, size=chain.n)
            if segment_clear(exact, levers, q0, q1):
                accepted += 1
                dense = q0 + np.linspace(0, 1, 600)[:, None] * (q1 - q0)
                assert not exact.in_collision_batch(dense).any()
        assert accepted >= 5
        shoulder = np.zeros(chain.n)
        shoulder[[0, 1]] = 0.25
        for q0 in chain.sample(200, rng):
            if exact.distance(q0) > 0 and segment_clear(exact, levers, q0, q0 + shoulder):
                break
        else:
            pytest.fail("no certified shoulder motion from 200 samples")
        calls.clear()
        assert segment_clear(exact, levers, q0, q0 + shoulder)
        single = np.dot(np.abs(shoulder), levers) / exact.distance(q0)  # bubbles one global bubble needs at least
        assert len(calls) < single, (len(calls), single)
    finally:
        del exact.body_gaps
