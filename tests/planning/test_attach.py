"""Bubble-certified attachment of endpoints, against dense exact checks."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOTS, SCENES

from cspace_planner import PlanningError, load_robot, load_scene
from cspace_planner.collision.exact import ExactChecker
from cspace_planner.engine.build import build_cspace
from cspace_planner.engine.cmap import CSpaceMap
from cspace_planner.model.kinematics import joint_levers
from cspace_planner.model.scene import Scene
from cspace_planner.planning.attach import attach, segment_clear
from cspace_planner.planning.planner import check_clear


def test_levers_bound_the_motion_of_every_robot_point(rng):
    """Turning joint j by a small angle moves no point of the robot further than R_j times it."""
    for name, kwargs in (("paper_arm.urdf", {}), ("arm6.urdf", {}), ("scara.urdf", {})):
        chain = load_robot(ROBOTS / name, **kwargs)
        levers = joint_levers(chain)
        for q in chain.sample(200, rng):
            frames = chain.fk(q)
            for j in range(chain.n):
                dq = np.zeros(chain.n)
                dq[j] = 1e-4
                moved = chain.fk(q + dq)
                for b in range(j + 1, chain.n + 1):
                    for g in chain.bodies[b].collisions:
                        c0 = (frames[b] @ g.pose)[:3, 3]
                        c1 = (moved[b] @ g.pose)[:3, 3]
                        # the geometry origin moves by at most R_j dq
                        assert np.linalg.norm(c1 - c0) <= levers[j] * 1e-4 * (1 + 1e-6) + 1e-12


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
