"""Envelope bits of a level tree (engine.envelope): a prefix cell whose distal bodies, swept over
all their joint values, reach no obstacle — checked against the exact checker inside the cells,
near their faces and at random distal values."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOTS, SCENES

from cspace_planner import ExactChecker, build_cspace, load_robot, load_scene
from cspace_planner.engine.build import build_tree


def _inside(rng, tree, level, prefix, m):
    """(m, n) configurations: joints 1 … level inside the prefix cell (half of them within 1e-6
    of a face), the distal joints anywhere within their limits."""
    lo, hi = tree.cell_bounds(tuple(prefix) + (0,) * (tree.ndim - level))
    Q = rng.uniform(tree.lower, tree.upper, size=(m, tree.ndim))
    Q[:, :level] = rng.uniform(lo[:level], hi[:level], size=(m, level))
    face = rng.integers(0, level, size=m // 2)
    side = rng.integers(0, 2, size=m // 2).astype(bool)
    rows = np.arange(m // 2)
    Q[rows, face] = np.where(side, hi[face] - 1e-6, lo[face] + 1e-6)
    return Q


def _enveloped(tree, per_level: int = 40):
    """``(level, prefix)`` of up to ``per_level`` cells with a set envelope bit per level at or
    below the dense ones (those rows ask for), among the bits tested so far."""
    env = tree.envelopes
    for level in env.levels:
        if level >= tree.dense:
            yield from ((level, p) for p in [p for p, bit in env.known(level).items() if bit][:per_level])


@pytest.mark.parametrize("scene_name", ["shelf.yaml", "clutter.yaml"])
def test_enveloped_cells_touch_no_obstacle_below(scene_name, rng):
    """Against the obstacles alone: every configuration below an enveloped prefix cell (free
    through its level) is collision-free, whatever the distal joints."""
    chain = load_robot(ROBOTS / "arm6.urdf")
    scene = load_scene(SCENES / scene_name)
    tree = build_cspace(chain, scene, resolution="auto", self_collision=False)
    exact = ExactChecker(chain, scene, self_collision=False)
    tree.is_free_batch(chain.sample(600, rng))
    checked = 0
    for level, prefix in _enveloped(tree):
        Q = _inside(rng, tree, level, prefix, 24)
        assert not exact.in_collision_batch(Q).any(), (level, prefix)
        checked += len(Q)
    assert checked >= 1000, checked  # the scenes leave room: many cells are enveloped
    for d in tree.stats["tree"]:
        assert 0 <= d["envelope"] <= d["rows"]
    for e in tree.stats["envelopes"]:
        assert 0 <= e["free"] <= e["tested"]
    assert sum(d["envelope"] for d in tree.stats["tree"]) > 0


def test_enveloped_rows_stay_certified_with_self_collision(rng):
    """With the SRDF: below enveloped cells the rows read only the self-collision tables; where
    the tree says free, the exact checker (obstacles and self pairs) agrees, also near faces."""
    chain = load_robot(ROBOTS / "arm6.urdf")
    scene = load_scene(SCENES / "shelf.yaml")
    srdf = ROBOTS / "arm6.srdf"
    tree = build_cspace(chain, scene, resolution="auto", srdf=srdf)
    exact = ExactChecker(chain, scene, srdf=srdf)
    tree.is_free_batch(chain.sample(600, rng))
    free_seen = 0
    for level, prefix in _enveloped(tree):
        Q = _inside(rng, tree, level, prefix, 24)
        said = tree.is_free_batch(Q)
        assert not exact.in_collision_batch(Q[said]).any(), (level, prefix)
        free_seen += int(said.sum())
    assert free_seen >= 300, free_seen
    assert sum(d["envelope"] for d in tree.stats["tree"]) > 0


def test_envelope_radius_bounds_every_distal_point(rng):
    """Every distal geometry point lies within the level's ball radius of joint l+1's origin, at
    random configurations (the radius is a bound over every joint value)."""
    from cspace_planner.model.kinematics import joint_origins

    for name in ("arm6.urdf", "scara.urdf", "paper_arm.urdf"):
        chain = load_robot(ROBOTS / name)
        tree = build_tree(chain, load_scene(SCENES / "shelf.yaml"), resolution=8, dense_levels=1, self_collision=False)
        env = tree.envelopes
        assert set(env.levels) == set(range(1, chain.n))
        origins = joint_origins(chain)
        zero = chain.fk(np.zeros(chain.n))
        for q in chain.sample(200, rng):
            frames = chain.fk(q)
            for level in env.levels:
                local = np.linalg.solve(zero[level], np.append(origins.points[level], 1.0))
                centre = (frames[level] @ local)[:3]
                for b in range(level + 1, chain.n + 1):
                    for g in chain.bodies[b].collisions:
                        c = (frames[b] @ g.pose)[:3, 3]
                        assert np.linalg.norm(c - centre) + g.shape.bounding_radius() <= env.radius(level) + 1e-9


def test_the_ball_holds_the_distal_bodies_throughout_the_cell(rng):
    """For prefix cells of every level, at configurations inside the cell (half of them on a face)
    with any distal values, every point of the distal bodies lies inside the ball the bit is
    tested with: a bound over the cell's prefix motion and every distal joint value."""
    for name in ("arm6.urdf", "scara.urdf"):
        chain = load_robot(ROBOTS / name)
        tree = build_tree(chain, load_scene(SCENES / "shelf.yaml"), resolution=6, dense_levels=1, self_collision=False)
        env = tree.envelopes
        for level in env.levels:
            for _ in range(30):
                prefix = tuple(int(i) for i in rng.integers(0, tree.shape[:level]))
                centre, radius, _ = env.ball(level, prefix)
                for q in _inside(rng, tree, level, prefix, 20):
                    frames = chain.fk(q)
                    for b in range(level + 1, chain.n + 1):
                        for g in chain.bodies[b].collisions:
                            pose = frames[b] @ g.pose
                            pts = [pose[:3, 3] + g.shape.bounding_radius() * u for u in np.eye(3)]
                            if g.shape.vertices is not None:
                                pts += list((pose[:3, :3] @ np.asarray(g.shape.vertices).T).T + pose[:3, 3])
                            d = np.linalg.norm(np.array(pts) - centre, axis=1).max()
                            assert d <= radius, (name, level, prefix, b, d, radius)
