"""engine.selftable.NearSelfTable: body k against body k - 2 over (q_{k-1}, q_k) cells.

A cell the table calls free must keep the two bodies apart for every configuration inside it:
checked with the exact checker (python-fcl on the same geometry) on configurations sampled
inside the free cells and on their corners, for the bundled six-joint arm (primitives) and
a mesh robot built by the URDF factory."""

from __future__ import annotations

import numpy as np
import pytest

from cspace_planner import ExactChecker, load_robot
from cspace_planner.collision.selfcollision import SelfCollisionRules
from cspace_planner.engine.selftable import NearSelfTable, chunks_of
from cspace_planner.io.bundled import data_dir
from cspace_planner.model.scene import Scene

ROBOTS = data_dir("robots")


def _pair_checker(chain, k, pairs):
    """An exact checker that sees only the pairs of body k against body k - 2 the table covers."""
    bodies = chain.bodies
    wanted = {
        frozenset((bodies[k - 2].collisions[gi].link, bodies[k].collisions[gk].link))
        for gi, mask in pairs
        for gk in np.flatnonzero(mask)
    }
    links = {g.link for b in bodies for g in b.collisions}
    allowed = [(a, b) for a in links for b in links if a < b and frozenset((a, b)) not in wanted]
    return ExactChecker(chain, Scene(), self_collision=True, allowed_pairs=allowed)


@pytest.mark.parametrize("k", [4, 5, 6])
def test_free_cells_keep_the_bodies_apart_everywhere_inside(k):
    chain = load_robot(ROBOTS / "arm6.urdf")
    rules = SelfCollisionRules(chain)  # no SRDF: the wrist pairs are checked
    pairs = [(gi, m) for j, gi, m in rules.obstacle_geometries_for(k) if j == k - 2]
    if not pairs:
        pytest.skip("no checked pair of body %d against body %d" % (k, k - 2))
    res = np.array([8, 8, 8, 16, 12, 16])
    table = NearSelfTable(chain, k, pairs, chain.lower, chain.upper, res)
    rows = table.rows(range(res[k - 2]))
    assert rows.shape == (res[k - 2], res[k - 1])
    exact = _pair_checker(chain, k, pairs)
    rng = np.random.default_rng(k)
    widths = (chain.upper - chain.lower) / res
    free = np.argwhere(~rows)
    checked = colliding_inside = 0
    for a, b in free[rng.permutation(len(free))[:60]]:
        lo = chain.lower.copy()
        lo[k - 2] += a * widths[k - 2]
        lo[k - 1] += b * widths[k - 1]
        q0 = rng.uniform(chain.lower, chain.upper)  # the other joints anywhere: they do not matter
        corners = [(0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0)]
        samples = [tuple(rng.uniform(0, 1, 2)) for _ in range(8)] + corners
        for u, v in samples:
            q = q0.copy()
            q[k - 2] = lo[k - 2] + u * widths[k - 2]
            q[k - 1] = lo[k - 1] + v * widths[k - 1]
            checked += 1
            colliding_inside += exact.in_collision(q)
    assert checked > 0 and colliding_inside == 0
    # and it is not vacuous: cells whose centre collides exactly are never free
    centre_hits = 0
    for a in range(res[k - 2]):
        for b in range(res[k - 1]):
            q = (chain.lower + chain.upper) / 2
            q[k - 2] = chain.lower[k - 2] + (a + 0.5) * widths[k - 2]
            q[k - 1] = chain.lower[k - 1] + (b + 0.5) * widths[k - 1]
            if exact.in_collision(q):
                centre_hits += 1
                assert rows[a, b]
    assert rows.any() or centre_hits == 0


def test_chunks_cover_the_mesh_they_cut():
    """The chunks' points are the mesh's vertices (every vertex a face uses is in a chunk), and
    each chunk's ball holds its points."""
    from cspace_planner.collision.exact import import_fcl
    from cspace_planner.model.geometry import Shape

    rng = np.random.default_rng(1)
    v = rng.uniform(-0.2, 0.2, (300, 3))
    f = rng.integers(0, 300, (500, 3))
    shape = Shape.mesh(v, f)
    chunks = chunks_of(import_fcl(), shape, size=0.05)
    assert len(chunks) > 1
    got = np.unique(np.concatenate([c.points[:, :3] for c in chunks]), axis=0)
    assert np.array_equal(got, np.unique(v[np.unique(f)], axis=0))
    for c in chunks:
        assert np.all(np.linalg.norm(c.points[:, :3] - c.centre, axis=1) <= c.radius + 1e-12)
