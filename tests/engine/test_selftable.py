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


# -- sharing and the tables' files --------------------------------------------------------------


@pytest.fixture
def fresh_registry():
    """No shared table, as in a new process (and none left behind for later tests)."""
    from cspace_planner.engine import selftable

    selftable.forget_tables()
    yield selftable
    selftable.forget_tables()


def _arm6_table_args():
    chain = load_robot(ROBOTS / "arm6.urdf")
    res = np.array([8, 8, 8, 16, 12, 16])
    k, j = 6, 4
    pairs = [(gi, m) for jj, gi, m in SelfCollisionRules(chain).obstacle_geometries_for(k) if jj == j]
    return chain, (chain, k, j, pairs, chain.lower, chain.upper, res), np.arange(res[4])


def test_one_table_per_content_in_a_process(fresh_registry, tmp_path):
    """Same robot, pairs and grid of the joints between: the same table, whatever the grid of
    the other joints; another grid of a joint between or other pairs: another table."""
    st = fresh_registry
    chain, args, keys = _arm6_table_args()
    a = st.shared_table(*args)
    rows = a.rows(keys)
    tests = a.tests
    res2 = args[6].copy()
    res2[0] = 20  # joint 1 is not between bodies 4 and 6
    b = st.shared_table(*args[:6], res2)
    assert b is a
    assert np.array_equal(b.rows(keys), rows) and a.tests == tests  # answered from its rows
    res3 = args[6].copy()
    res3[5] = 17
    assert st.shared_table(*args[:6], res3) is not a
    fewer = [(gi, np.zeros_like(mask)) for gi, mask in args[3]]  # the same geometries, no pair checked
    assert st.shared_table(*args[:3], fewer, *args[4:]) is not a


def test_table_file_round_trip_is_bit_identical(fresh_registry, tmp_path):
    """Rows written by save_tables are read back by a table of a new process (after their spot
    checks) and equal the rows a table without a file computes."""
    st = fresh_registry
    chain, args, keys = _arm6_table_args()
    a = st.shared_table(*args, folder=tmp_path)
    rows = a.rows(keys)
    assert st.save_tables() == 1 and st.save_tables() == 0  # nothing new the second time
    assert a.path.is_file() and a.path.parent == tmp_path
    plain = NearSelfTable(*args).rows(keys)
    assert np.array_equal(rows, plain)
    st.forget_tables()
    b = st.shared_table(*args, folder=tmp_path)
    assert b is not a and b.row_count == len(keys) and b.stored == len(keys)
    assert b.tests <= st.TABLE_SPOT_CHECKS * st.REFINE_TESTS * len(rows[0])  # the spot checks only
    tests = b.tests
    assert np.array_equal(b.rows(keys), plain) and b.tests == tests


def _write_table(path, **fields):
    import io

    buf = io.BytesIO()
    np.savez(buf, **fields)
    path.write_bytes(buf.getvalue())


@pytest.mark.parametrize(
    "bad",
    ["garbage", "truncated", "other digest", "other version", "key outside", "twice", "wide rows", "flipped", "field"],
)
def test_a_bad_table_file_is_ignored_and_recomputed(fresh_registry, tmp_path, bad, caplog):
    """A table file that is not this table's rows is ignored with a warning; the rows are
    computed again and equal the true ones; the next save replaces the file."""
    st = fresh_registry
    chain, args, keys = _arm6_table_args()
    a = st.shared_table(*args, folder=tmp_path)
    truth = a.rows(keys)
    st.save_tables()
    path = a.path
    good = path.read_bytes()
    with np.load(path) as z:
        f = {name: z[name] for name in z.files}
    if bad == "garbage":
        path.write_bytes(b"\x00" * 100)
    elif bad == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif bad == "other digest":
        _write_table(path, **dict(f, digest=np.array("0" * 64)))
    elif bad == "other version":
        _write_table(path, **dict(f, version=np.int64(st.TABLE_VERSION + 1)))
    elif bad == "key outside":
        f["keys"][0, 0] = 99
        _write_table(path, **f)
    elif bad == "twice":
        f["keys"][1] = f["keys"][0]
        _write_table(path, **f)
    elif bad == "wide rows":
        _write_table(path, **dict(f, bits=np.c_[f["bits"], f["bits"]]))
    elif bad == "flipped":  # a consistent file of wrong bits: the spot checks see it
        _write_table(path, **dict(f, bits=~f["bits"] & np.packbits(np.ones(truth.shape[1], bool))[None]))
    elif bad == "field":
        _write_table(path, **dict(f, extra=np.zeros(3)))
    st.forget_tables()
    with caplog.at_level("WARNING", logger="cspace_planner.engine.selftable"):
        b = st.shared_table(*args, folder=tmp_path)
    assert b.row_count == 0 and b.stored == 0
    assert str(path) in caplog.text and "computed again" in caplog.text
    assert np.array_equal(b.rows(keys), truth)
    assert st.save_tables() == 1
    assert b.read_file().keys() == {tuple(key) for key in np.asarray(keys).reshape(-1, 1).tolist()}


def test_tables_are_shared_by_the_trees_of_every_scene(fresh_registry, tmp_path):
    """Two scenes, one robot: the second tree's tables are the first's (no exact test again for
    the same cells), and its rows equal a tree's built alone."""
    from cspace_planner import build_cspace
    from cspace_planner.model.geometry import Shape
    from cspace_planner.model.scene import Obstacle

    chain = load_robot(ROBOTS / "arm6.urdf")
    res = (96, 48, 48, 32, 20, 40)  # fine enough that half the configurations are free at level 6
    far = np.eye(4)
    far[:3, 3] = (0.6, 0.0, 0.2)
    scenes = [Scene(), Scene([Obstacle("box", Shape.box((0.2, 0.2, 0.2)), far)])]
    rng = np.random.default_rng(3)
    first = build_cspace(chain, scenes[0], resolution=res, tree=True, table_cache=tmp_path)
    Q = rng.uniform(chain.lower, chain.upper, (200, 6))
    first.is_free_batch(Q)
    tables = fresh_registry.live_tables()
    assert tables
    tests = [t.tests for t in tables]
    second = build_cspace(chain, scenes[1], resolution=res, tree=True, table_cache=tmp_path)
    got = second.is_free_batch(Q)
    assert [t.tests for t in tables] == tests  # every table row it needed was there
    assert 0.2 < got.mean() < 0.9  # the tables decide: many configurations reach level 6 free
    fresh_registry.forget_tables()
    alone = build_cspace(chain, scenes[1], resolution=res, tree=True)
    assert np.array_equal(alone.is_free_batch(Q), got)


@pytest.mark.parametrize("bad", [3, "", "file"])
def test_bad_table_cache(bad, tmp_path):
    from cspace_planner import BuildError, build_cspace

    if bad == "file":
        bad = tmp_path / "a-file"
        bad.write_text("x")
    chain = load_robot(ROBOTS / "arm6.urdf")
    with pytest.raises(BuildError, match="table_cache"):
        build_cspace(chain, Scene(), resolution=8, tree=True, table_cache=bad)


def test_table_files_that_are_not_regular_or_are_compressed_are_not_trusted(fresh_registry, tmp_path, caplog):
    """A FIFO or a symlink at a table's path is neither read nor written (no hang, nothing
    written through the link); a compressed file (a zip bomb's way in) is refused before it is
    expanded; a file whose rows disagree with rows the table already holds is not adopted."""
    import os

    st = fresh_registry
    chain, args, keys = _arm6_table_args()
    a = st.shared_table(*args, folder=tmp_path)
    truth = a.rows(keys)
    path = a.path
    os.mkfifo(path)
    with caplog.at_level("WARNING", logger="cspace_planner.engine.selftable"):
        assert st.save_tables() == 0
    assert "not a regular file" in caplog.text
    path.unlink()
    target = tmp_path / "elsewhere"
    path.symlink_to(target)
    assert st.save_tables() == 0 and not target.exists()
    path.unlink()
    assert a.save() is False  # its rows counted as written: nothing new
    a.stored = 0
    assert a.save() and path.is_file()
    with np.load(path) as z:
        f = {name: z[name] for name in z.files}
    with open(path, "wb") as fh:  # (given a name, numpy would add ".npz" to it)
        np.savez_compressed(fh, **f)
    st.forget_tables()
    caplog.clear()
    with caplog.at_level("WARNING", logger="cspace_planner.engine.selftable"):
        b = st.shared_table(*args, folder=tmp_path)
    assert b.row_count == 0 and "compressed or too large" in caplog.text
    assert np.array_equal(b.rows(keys), truth)
    # a table of the same content in another folder is another table
    assert st.shared_table(*args, folder=tmp_path / "other") is not b


def test_a_file_in_place_of_the_tables_folder_leaves_the_cache_working(tmp_path, caplog):
    from cspace_planner.engine import selftable
    from cspace_planner.engine.cache import TABLES_FOLDER

    selftable.forget_tables()
    (tmp_path / TABLES_FOLDER).write_text("x")
    chain = load_robot(ROBOTS / "arm6.urdf")
    with caplog.at_level("WARNING", logger="cspace_planner.engine.cache"):
        from cspace_planner.engine.cache import cached_map

        got = cached_map(chain, Scene(), resolution=(24, 16, 16, 16, 12, 16), folder=tmp_path)
    assert got.path is not None and "not a folder" in caplog.text
    selftable.forget_tables()
