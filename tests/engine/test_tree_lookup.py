"""The level tree's compiled lookup (``_gridcheck.TreeRows`` under ``LevelTree.is_free``) against
its Python lookup: the same answers, the same rows, the same counts.

A compiled tree and a Python one (made with the ``gridcheck`` extension switched off) are asked
the same configurations in the same order, from cold (every row computed through the callback
into the tree) and warm: uniform ones, ones reaching the deep levels, cell boundaries and the
limits (exactly, and one float beyond), NaN and infinities, continuous joints turned by whole
turns and one float below their lower limit (where Python's ``%`` returns 2π itself). The
references besides the Python lookup: ``is_free_batch`` (numpy), an eagerly deepened tree's
rows (``deepen``) and ``cell_free``. Then: the rows the compiled side holds are the tree's own
(computed, deepened, adopted, loaded from a file; none past the memory limit), an error in the
row computation comes out as a Python exception, and a tree with compiled rows is freed.
"""

from __future__ import annotations

import gc
import math
import weakref

import numpy as np
import pytest
from conftest import ROBOTS, ROOT
from scene_factory import random_scene

from cspace_planner import backend, build_cspace, load_robot
from cspace_planner.engine import build
from cspace_planner.engine.tree import LevelTree
from cspace_planner.engine.treefile import load_tree

EXT = backend.extension("gridcheck")
needs_ext = pytest.mark.skipif(EXT is None, reason="the compiled lookup is not built here")

# arm6 (joint_4 continuous) among four primitives, without self-collision: about a second to
# deepen fully, and every level has free cells
RESOLUTION = (24, 16, 16, 12, 12, 12)


@pytest.fixture(scope="module")
def case():
    chain = load_robot(ROBOTS / "arm6.urdf")
    scene = random_scene(np.random.default_rng(5), n=4, reach=1.1, z_range=(-0.8, 1.2))
    return chain, scene


def make_tree(case, **kw) -> LevelTree:
    chain, scene = case
    tree = build_cspace(chain, scene, resolution=RESOLUTION, self_collision=False, **kw)
    assert isinstance(tree, LevelTree) and tree.dense == 3
    return tree


@pytest.fixture(scope="module")
def eager(case):
    tree = make_tree(case, eager_levels=6)
    assert tree.row_count() > 1000
    return tree


def configurations(tree, rng, m: int) -> list:
    """``m`` configurations (lists, tuples and arrays of floats), of every kind the module
    docstring names."""
    n, d = tree.ndim, tree.dense
    span, size = tree.upper - tree.lower, tree.cell_size
    wrap = tree.wrap
    parts = [rng.uniform(tree.lower - 0.1 * span, tree.upper + 0.1 * span, size=(m // 4, n))]
    # in cells whose dense prefix is free: these reach the deeper levels
    free = np.argwhere(tree.dense_free)
    cells = np.zeros((m // 2, n), dtype=np.int64)
    cells[:, :d] = free[rng.integers(0, len(free), len(cells))]
    cells[:, d:] = rng.integers(0, np.asarray(tree.shape[d:]), (len(cells), n - d))
    parts.append(tree.lower + (cells + rng.random(cells.shape)) * size)
    # a fifth of those on cell boundaries (every joint of a row: faces, edges, corners)
    bounds = tree.lower + cells[: m // 10] * size
    edge = rng.random(bounds.shape) < 0.5
    parts.append(np.where(edge, bounds, parts[-1][: m // 10]))
    # the limits exactly, one float inside and beyond
    lim = np.repeat(parts[1][: m // 20], 1, axis=0)
    k = rng.integers(0, n, len(lim))
    choice = rng.integers(0, 6, len(lim))
    lo, hi = tree.lower[k], tree.upper[k]
    lim[np.arange(len(lim)), k] = np.select(
        [choice == 0, choice == 1, choice == 2, choice == 3, choice == 4],
        [lo, hi, np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf), np.nextafter(lo, np.inf)],
        np.nextafter(hi, -np.inf),
    )
    parts.append(lim)
    # continuous joints on other turns (the same cells), far turns, one float below the lower limit
    turned = parts[1][: m // 10].copy()
    turned[:, wrap] += 2 * math.pi * rng.integers(-3, 4, (len(turned), int(wrap.sum())))
    turned[::7, wrap] += 2 * math.pi * 1e5
    turned[1::7, wrap] = np.nextafter(tree.lower[wrap], -np.inf)
    turned[2::7, wrap] = tree.lower[wrap] - 2 * math.pi
    parts.append(turned)
    # NaN, inf and -inf in one joint
    bad = parts[1][: m // 40].copy()
    bad[np.arange(len(bad)), rng.integers(0, n, len(bad))] = rng.choice([np.nan, np.inf, -np.inf], len(bad))
    parts.append(bad)
    Q = np.vstack(parts)
    Q = Q[rng.permutation(len(Q))]
    out = []
    for i, q in enumerate(Q):
        out.append(q if i % 3 == 0 else q.tolist() if i % 3 == 1 else tuple(q.tolist()))
    return out


def counts(tree) -> list:
    return [(s["level"], s["rows"], s["hits"], s["misses"], s["dropped"], s["kept"]) for s in tree.stats["tree"]]


def assert_holds_the_trees_rows(tree):
    """The compiled rows hold exactly the tree's memoised rows, bit for bit."""
    native = tree.compiled_rows()
    for k in range(tree.dense + 1, tree.ndim + 1):
        rows = tree.rows(k)
        assert native.count(k) == len(rows), k
        for prefix, row in rows.items():
            assert native.get(k, prefix) == bytes(row.astype(np.uint8)), (k, prefix)


@needs_ext
def test_lazy_lookups_compiled_and_python_agree_cold_and_warm(case, eager):
    rng = np.random.default_rng(17)
    configs = configurations(eager, rng, 24000)
    assert len(configs) >= 20000
    compiled = make_tree(case)
    with backend.compiled(False, "gridcheck"):
        python = make_tree(case)
        cold_py = [python.is_free(q) for q in configs]
    cold_c = [compiled.is_free(q) for q in configs]
    assert isinstance(compiled.compiled_lookup(), EXT.Grid)
    assert cold_c == cold_py
    assert counts(compiled) == counts(python)  # the same rows computed, the same lookups hit and missed
    assert all(s["misses"] > 0 and s["hits"] > 0 for s in compiled.stats["tree"])
    # independent references: the batch (numpy) and the eager tree's rows
    Q = np.array([np.asarray(q, dtype=float) for q in configs])
    assert cold_c == eager.is_free_batch(Q).tolist()
    assert 0.02 < np.mean(cold_c) < 0.5
    # warm: every row memoised, nothing computed again; hits counted in C
    before = counts(compiled)
    warm_c = [compiled.is_free(q) for q in configs]
    with backend.compiled(False, "gridcheck"):
        warm_py = [python.is_free(q) for q in configs]
    assert warm_c == warm_py == cold_c
    assert counts(compiled) == counts(python)
    for (k, rows, hits, misses, _, _), (_, rows0, hits0, misses0, _, _) in zip(counts(compiled), before):
        assert rows == rows0 and misses == misses0 and hits > hits0, k
    # the compiled lookup called directly, and OMPL-style values
    lookup = compiled.compiled_lookup()
    assert [lookup(*np.asarray(q, dtype=float).tolist()) for q in configs[:3000]] == cold_c[:3000]
    assert_holds_the_trees_rows(compiled)


@needs_ext
def test_lazy_rows_computed_through_the_compiled_path_are_the_eager_rows(case, eager):
    rng = np.random.default_rng(3)
    tree = make_tree(case)
    configs = configurations(eager, rng, 6000)
    got = [tree.is_free(q) for q in configs]
    assert got == [eager.is_free(q) for q in configs]
    assert 0 < tree.row_count() < eager.row_count()
    for k in range(tree.dense + 1, tree.ndim + 1):
        mine, ref = tree.rows(k), eager.rows(k)
        assert mine and set(mine) <= set(ref)
        for prefix, row in mine.items():
            assert np.array_equal(row, ref[prefix]), (k, prefix)
    assert_holds_the_trees_rows(tree)
    # cell_free (Python) on cells around the rows reached agrees with the compiled lookups
    for prefix in list(tree.rows(6))[:30]:
        for i in range(tree.shape[5]):
            cell = prefix + (i,)
            q = tree.cell_center(cell).tolist()
            assert tree.is_free(q) == eager.cell_free(cell)


@needs_ext
def test_deepened_adopted_and_loaded_rows_are_seen_by_the_compiled_lookup(case, eager, tmp_path):
    rng = np.random.default_rng(8)
    configs = configurations(eager, rng, 4000)
    want = [eager.is_free(q) for q in configs]
    # compiled rows made first, then deepened: the deepened rows are held too, no miss afterwards
    tree = make_tree(case)
    assert tree.compiled_rows().count(4) == 0
    tree.deepen(6)
    assert_holds_the_trees_rows(tree)
    misses = [s["misses"] for s in tree.stats["tree"]]
    assert [tree.is_free(q) for q in configs] == want
    assert [s["misses"] for s in tree.stats["tree"]] == misses
    # rows adopted after the compiled rows exist (the cache merging another process's rows)
    other = make_tree(case)
    other.compiled_rows()
    for k in range(4, 7):
        for prefix, row in list(eager.rows(k).items())[::3]:
            other.adopt(k, prefix, row)
    assert_holds_the_trees_rows(other)
    assert [other.is_free(q) for q in configs] == want
    # saved and loaded: the file's rows held in C, the same answers, nothing computed again
    path = tree.save(tmp_path / "tree.cspace")
    chain, scene = case
    loaded = load_tree(path, chain=chain, scene=scene)
    assert loaded.row_count() == tree.row_count()
    assert [loaded.is_free(q) for q in configs] == want
    assert_holds_the_trees_rows(loaded)
    assert all(s["misses"] == 0 and s["rows"] == 0 for s in loaded.stats["tree"])
    assert sum(s["hits"] for s in loaded.stats["tree"]) > 0


@needs_ext
@pytest.mark.parametrize("limit_rows", [0, 25])
def test_rows_past_the_memory_limit_are_held_by_neither(case, eager, limit_rows):
    """Every row a query reaches is computed again while nothing is kept: a few hundred queries."""
    rng = np.random.default_rng(limit_rows)
    configs = configurations(eager, rng, 800)
    want = [eager.is_free(q) for q in configs]
    limit = limit_rows * eager.row_bytes(4)  # every deep level's rows are of 12 cells
    tree = make_tree(case, memory_limit=limit)
    assert [tree.is_free(q) for q in configs] == want
    assert tree.row_count() == limit_rows and tree.memory <= limit
    assert_holds_the_trees_rows(tree)
    assert sum(s["dropped"] for s in tree.stats["tree"]) > 0
    with backend.compiled(False, "gridcheck"):
        python = make_tree(case, memory_limit=limit)
        assert [python.is_free(q) for q in configs] == want
    assert counts(python) == counts(tree)


@needs_ext
def test_an_error_computing_a_lazy_row_is_a_python_exception(case, eager, monkeypatch):
    q = eager.cell_center(next(iter(eager.rows(6))) + (0,)).tolist()
    tree = make_tree(case)
    tree.compiled_rows()

    def fails(*args, **kwargs):
        raise RuntimeError("no rows today")

    monkeypatch.setattr(build, "deep_level", fails)
    with pytest.raises(RuntimeError, match="no rows today"):
        tree.is_free(q)
    with pytest.raises(RuntimeError, match="no rows today"):
        tree.compiled_lookup()(*q)
    monkeypatch.undo()
    assert tree.is_free(q) == eager.is_free(q)
    assert_holds_the_trees_rows(tree)


@needs_ext
def test_lazy_row_store_refuses_bad_input_and_bad_rows():
    table = bytes([1, 1, 0, 1])

    def rows(fetch):
        return EXT.TreeRows([2, 2, 3], 2, table, fetch)

    def grid(tree_rows):
        return EXT.Grid([0.0] * 3, [1.0] * 3, [2, 2, 3], [False] * 3, tree_rows)

    asked = []
    store = rows(lambda k, prefix: asked.append((k, prefix)) or np.array([True, False, True]))
    g = grid(store)
    assert g(0.1, 0.1, 0.1) is True and g(0.1, 0.1, 0.5) is False and g(0.9, 0.1, 0.1) is False
    assert asked == [(3, (0, 0)), (3, (0, 0))] and store.hits() == (0,)  # nothing held: asked each time
    store.insert(3, (0, 0), np.array([False, True, True]))
    assert g(0.1, 0.1, 0.1) is False and g(0.1, 0.1, 1.0) is True and store.hits() == (2,)
    assert store.get(3, (0, 0)) == b"\x00\x01\x01" and store.get(3, (0, 1)) is None and store.count(3) == 1
    for bad in [(4, (0, 0), b"\x01" * 3), (3, (0,), b"\x01" * 3), (3, (0, 2), b"\x01" * 3), (3, (0, 0), b"\x01")]:
        with pytest.raises(ValueError):
            store.insert(*bad)
    with pytest.raises(ValueError):
        store.insert(3, (0, 1), np.ones(3, dtype=np.int64))
    with pytest.raises(ValueError):
        EXT.TreeRows([2, 2, 3], 2, bytes(3), len)
    with pytest.raises(TypeError):
        EXT.TreeRows([2, 2, 3], 2, table, None)
    with pytest.raises(ValueError, match="another grid shape"):
        EXT.Grid([0.0] * 3, [1.0] * 3, [2, 2, 4], [False] * 3, store)
    with pytest.raises(TypeError):
        store.__init__([2, 2, 3], 2, table, len)
    # what the callback raises or returns wrongly comes out as an exception, in the lookup and the walk
    for fetch, error in [
        (lambda k, prefix: 1 / 0, ZeroDivisionError),
        (lambda k, prefix: None, TypeError),
        (lambda k, prefix: [True], IndexError),
    ]:
        g = grid(rows(fetch))
        with pytest.raises(error):
            g(0.1, 0.1, 0.9)
        walker = EXT.Walker([0.0] * 3, [1.0] * 3, [2, 2, 3], [False] * 3, rows(fetch), True, 1e-12, 10**7)
        with pytest.raises(error):
            walker(0.1, 0.1, 0.1, 0.1, 0.1, 0.9)
    assert g(0.9, 0.1, 0.1) is False  # the dense bit refuses it: no row asked


@needs_ext
def test_a_lazy_tree_with_compiled_rows_is_freed(case, eager):
    q = eager.cell_center(next(iter(eager.rows(6))) + (0,)).tolist()
    tree = make_tree(case)
    tree.is_free(q)
    assert tree.compiled_rows().count(6) == 1
    ref = weakref.ref(tree)
    del tree
    gc.collect()
    assert ref() is None


@needs_ext
def test_a_dense_maps_compiled_lookup_quantises_as_the_lazy_trees():
    """The quantisation is shared with the dense map's compiled lookup: one float below a
    continuous joint's lower limit, Python's % gives 2π itself, so the value falls in the last
    cell (as ``cell_of`` and the Python lookup put it), not the first."""
    from cspace_planner.engine.cmap import CSpaceMap

    free = np.zeros(8, dtype=bool)
    free[7] = True
    cmap = CSpaceMap(free, ["th"], [-math.pi], [math.pi], wrap=[True])
    below = float(np.nextafter(-math.pi, -np.inf))
    assert cmap.cell_of([below]) == (7,)
    assert cmap.compiled_lookup()(below) is True
    assert cmap.is_free_batch(np.array([[below]])).tolist() == [True]


# -- the measurement (not a test): python tests/engine/test_tree_lookup.py -------------------------


def _per_call_us(fn, args, calls: int = 200_000, block: int = 1000, pairs: bool = False) -> float:
    """Median over blocks of ``block`` calls of ``fn(a)`` (``fn(a, b)`` with ``pairs``; ``a`` or
    ``(a, b)`` cycling through ``args``), µs per call, ``calls`` calls in all (the loop's own cost
    included)."""
    import time

    args = (list(args) * (block // len(args) + 1))[:block]
    times = []
    for _ in range(calls // block):
        t0 = time.perf_counter()
        if pairs:
            for a, b in args:
                fn(a, b)
        else:
            for a in args:
                fn(a)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) / block * 1e6


def measure(calls: int = 200_000) -> None:
    """Warm ``is_free`` and OMPL ``isValid`` per call on arm6's six-joint tree in the shelf (the
    certification grid; the Python lookup on a copy of the tree read back with the extension
    switched off) against the dense three-joint map of paper_arm in paper_case, in one run."""
    import tempfile
    from pathlib import Path

    from ompl import base as ob

    from cspace_planner import load_scene
    from cspace_planner.planning import ompl_adapter as oa

    scene = load_scene(ROOT / "scenes" / "shelf.yaml")
    chain = load_robot(ROBOTS / "arm6.urdf")
    tree = build_cspace(chain, scene, resolution=(128, 64, 64, 32, 20, 40), srdf=ROBOTS / "arm6.srdf")
    rng = np.random.default_rng(0)
    uniform = chain.sample(2000, rng)
    tree.is_free_batch(uniform)  # the rows these reach
    free = uniform[tree.is_free_batch(uniform)]
    with tempfile.TemporaryDirectory() as tmp, backend.compiled(False, "gridcheck"):
        python = load_tree(tree.save(Path(tmp) / "t.cspace"), chain=chain, scene=scene)
        python.is_free(uniform[0])  # its lookup made with the extension off: Python
    paper = load_robot(ROBOTS / "paper_arm.urdf")
    dense = build_cspace(paper, load_scene(ROOT / "scenes" / "paper_case.yaml"))
    with backend.compiled(False, "gridcheck"):
        dense_py = build_cspace(paper, load_scene(ROOT / "scenes" / "paper_case.yaml"))
        dense_py.is_free(dense_py.lower)
    dense_q = paper.sample(2000, rng)
    rows = []

    def add(what, fn, qs, pairs=False):
        rows.append((what, _per_call_us(fn, qs, calls, pairs=pairs)))

    add("empty loop (lambda q: True)", lambda q: True, free.tolist())
    add("dense 3-joint map, is_free, compiled", dense.is_free, dense_q.tolist())
    add("dense 3-joint map, is_free, Python", dense_py.is_free, dense_q.tolist())
    add("tree 6 joints, is_free, compiled, free (all 6 levels)", tree.is_free, free.tolist())
    add("tree 6 joints, is_free, Python, free (all 6 levels)", python.is_free, free.tolist())
    add("tree 6 joints, is_free, compiled, uniform", tree.is_free, uniform.tolist())
    add("tree 6 joints, is_free, Python, uniform", python.is_free, uniform.tolist())
    for name, cmap, qs in (("dense 3-joint map", dense, dense_q), ("tree 6 joints, free", tree, free)):
        space = oa.state_space(cmap)
        si = ob.SpaceInformation(space)
        si.setStateValidityChecker(lambda s: True)
        si.setup()
        states = [oa.q_to_state(space, q) for q in qs]
        add("%s, si.isValid, Python lambda s: True" % name, si.isValid, states)
        si.setStateValidityChecker(oa.CSpaceValidityChecker(si, cmap))
        add("%s, si.isValid, CSpaceValidityChecker compiled" % name, si.isValid, states)
        with backend.compiled(False, "gridcheck"):
            other = python if cmap is tree else dense_py
            si.setStateValidityChecker(oa.CSpaceValidityChecker(si, other))
        add("%s, si.isValid, CSpaceValidityChecker Python" % name, si.isValid, states)
        # short motions from these states (a few cells on every joint), their rows computed first
        ends = qs + rng.normal(0, 1, qs.shape) * cmap.cell_size * 2
        pairs = [(a, oa.q_to_state(space, b, check=False)) for a, b in zip(states, ends)]
        fast = oa.CSpaceMotionValidator(si, cmap).checkMotion
        with backend.compiled(False, "gridcheck"):
            slow = oa.CSpaceMotionValidator(si, other).checkMotion
        certified = sum(fast(a, b) for a, b in pairs)
        assert certified == sum(slow(a, b) for a, b in pairs)
        add("%s, checkMotion (%d of %d certified), compiled" % (name, certified, len(pairs)), fast, pairs, True)
        add("%s, checkMotion, Python" % name, slow, pairs, True)
        del si
    hits = sum(s["hits"] for s in tree.stats["tree"])
    print("arm6 shelf tree %s: %d rows, %d free of 2000 uniform; %d calls per figure (median of blocks of 1000)"
          % ("x".join(map(str, tree.shape)), tree.row_count(), len(free), calls))  # fmt: skip
    print("tree hits counted: %d" % hits)
    base = dict(rows)["dense 3-joint map, is_free, compiled"]
    for what, us in rows:
        print("%-70s %7.3f us  %5.2fx the dense map's is_free" % (what, us, us / base))


if __name__ == "__main__":  # PYTHONPATH=tests python tests/engine/test_tree_lookup.py
    measure()
