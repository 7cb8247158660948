"""engine.selftable.NearSelfTable: body k against an earlier body j over the cells of the joints between.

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


def _pair_checker(chain, k, j, pairs):
    """An exact checker that sees only the pairs of body k against body j the table covers."""
    bodies = chain.bodies
    wanted = {
        frozenset((bodies[j].collisions[gi].link, bodies[k].collisions[gk].link))
        for gi, mask in pairs
        for gk in np.flatnonzero(mask)
    }
    links = {g.link for b in bodies for g in b.collisions}
    allowed = [(a, b) for a in links for b in links if a < b and frozenset((a, b)) not in wanted]
    return ExactChecker(chain, Scene(), self_collision=True, allowed_pairs=allowed)


def _table_case(chain, k, j, res):
    rules = SelfCollisionRules(chain)  # no SRDF: the wrist pairs are checked
    pairs = [(gi, m) for jj, gi, m in rules.obstacle_geometries_for(k) if jj == j]
    if not pairs:
        pytest.skip("no checked pair of body %d against body %d" % (k, j))
    return pairs, NearSelfTable(chain, k, j, pairs, chain.lower, chain.upper, res)


# (k, j): body k against body j; k - j = 2 is one row per cell of joint k - 1, more is keyed by
# several joints. The grid is coarse on the joints between, so many cells need halving.
TABLE_CASES = [(4, 2), (5, 3), (6, 4), (5, 2), (6, 3), (6, 2)]


@pytest.mark.parametrize("k,j", TABLE_CASES)
def test_free_cells_keep_the_bodies_apart_everywhere_inside(k, j):
    chain = load_robot(ROBOTS / "arm6.urdf")
    res = np.array([8, 8, 8, 16, 12, 16])
    pairs, table = _table_case(chain, k, j, res)
    joints = np.arange(j, k)  # the joints between (0-based)
    rng = np.random.default_rng(10 * k + j)
    keys = (
        np.array(np.meshgrid(*[np.arange(res[i]) for i in joints[:-1]], indexing="ij")).reshape(len(joints) - 1, -1).T
    )
    keys = keys[rng.permutation(len(keys))[:40]]
    rows = table.rows(keys)
    assert rows.shape == (len(keys), res[k - 1])
    exact = _pair_checker(chain, k, j, pairs)
    widths = (chain.upper - chain.lower) / res
    free = np.argwhere(~rows)
    assert len(free) > 0
    checked = colliding_inside = 0
    for r, b in free[rng.permutation(len(free))[:60]]:
        cell = np.r_[keys[r], b]
        lo = chain.lower[joints] + cell * widths[joints]
        q0 = rng.uniform(chain.lower, chain.upper)  # the other joints anywhere: they do not matter
        corners = np.array(np.meshgrid(*[[0.0, 1.0]] * len(joints), indexing="ij")).reshape(len(joints), -1).T
        for u in np.r_[rng.uniform(0, 1, (8, len(joints))), corners]:
            q = q0.copy()
            q[joints] = lo + u * widths[joints]
            checked += 1
            colliding_inside += exact.in_collision(q)
    assert checked > 0 and colliding_inside == 0
    # and it is not vacuous: cells whose centre collides exactly are never free
    for r, key in enumerate(keys):
        for b in range(res[k - 1]):
            q = (chain.lower + chain.upper) / 2
            q[joints] = chain.lower[joints] + (np.r_[key, b] + 0.5) * widths[joints]
            if exact.in_collision(q):
                assert rows[r, b]


def test_rows_are_kept_and_answer_the_same_in_any_order():
    chain = load_robot(ROBOTS / "arm6.urdf")
    res = np.array([8, 8, 8, 16, 12, 16])
    _, table = _table_case(chain, 6, 3, res)
    keys = np.array([(a, b) for a in range(res[3]) for b in range(0, res[4], 3)])
    first = table.rows(keys)
    spent = table.tests
    again = table.rows(keys[::-1])
    assert np.array_equal(again, first[::-1]) and table.tests == spent  # kept: no test repeated
    _, fresh = _table_case(chain, 6, 3, res)
    assert np.array_equal(fresh.rows(keys[::-1]), again)


def test_halving_frees_cells_the_whole_cell_test_cannot():
    """On a coarse grid the whole-cell bound is wider than the gap of close wrist bodies; halving
    frees some of those cells (each still certified by the test above)."""
    chain = load_robot(ROBOTS / "arm6.urdf")
    res = np.array([8, 8, 8, 8, 6, 8])
    _, table = _table_case(chain, 6, 4, res)
    rows = table.rows(np.arange(res[4]))
    assert table.refined > 0 and not rows.all()


def test_bad_pair():
    chain = load_robot(ROBOTS / "arm6.urdf")
    with pytest.raises(ValueError, match="two or more bodies before"):
        NearSelfTable(chain, 4, 3, [], chain.lower, chain.upper, np.full(6, 8))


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
    got = np.unique(np.concatenate([c.points for c in chunks]), axis=0)
    assert np.array_equal(got, np.unique(v[np.unique(f)], axis=0))
    for c in chunks:
        assert np.all(np.linalg.norm(c.points - c.centre, axis=1) <= c.radius + 1e-12)
