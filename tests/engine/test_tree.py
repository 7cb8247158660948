"""Level trees (engine.tree.LevelTree) against the exact checker: no missed collision, ever.

The claim: every cell the tree calls free is collision-free for every configuration in its
closed box (obstacles, and self-collision unless allowed), as for dense maps. The reference is
``ExactChecker`` (python-fcl on the chain's own geometry). Samples (tree_checks.certify):
uniform ones; configurations in the closed boxes of the tree-free cells the uniform ones found,
pressed against faces and corners; and boundary pairs, bisected to 1e-4 rad between an exact-free
and an exact-colliding configuration (half of them on short rays from tree-free configurations,
so they lie on the C-obstacle boundary next to the tree's free cells). Each run prints a summary
line: the samples per kind, the free fractions (tree / exact), how many samples every level said
free for (all n levels consulted) and the level that refused the others.

Besides: a tree queried lazily (batch and single queries, in different orders) holds the rows
an eagerly deepened one holds, bit for bit; a 3-joint tree against the dense map; the tree's own
arguments; a memory limit of 0; the MotionBenchMaker UR5 and Panda (mesh geometry).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROBOTS, SCENES
from scene_factory import random_scene
from tree_checks import MBM, Colliding, certify, collision_only_urdf

from cspace_planner import BuildError, ExactChecker, build_cspace, load_robot, load_scene
from cspace_planner.engine.tree import ROW_OVERHEAD, LevelTree

ARM6_SRDF = ROBOTS / "arm6.srdf"
# arm6 grids: joints 4 and 5 need about 20 cells or more, joint 6 about 40, before level 6 frees
# anything with the wrist's self-collision pairs checked; the quick grid answers ~2000 queries
# in about 10 s, the slow one is finer (and slower per node)
ARM6_QUICK = (128, 64, 64, 32, 20, 40)
# the slow tests' sample counts are multiplied by this (environment CSPACE_CERT_SCALE, default 1)
CERT_SCALE = float(os.environ.get("CSPACE_CERT_SCALE", "1"))


def scaled(count: int) -> int:
    return max(1, int(round(count * CERT_SCALE)))


ARM6_SLOW = (200, 100, 80, 32, 20, 40)


def arm6():
    return load_robot(ROBOTS / "arm6.urdf")


def arm6_scene(name):
    """A bundled scene, or ``random-<seed>``: ten primitives around arm6's reach."""
    if name.startswith("random-"):
        rng = np.random.default_rng(4000 + int(name.split("-")[1]))
        return random_scene(rng, n=10, reach=1.1, z_range=(-0.8, 1.2))
    return load_scene(SCENES / name)


def report(capsys, outcome, extra=""):
    with capsys.disabled():
        print("\n" + outcome.line() + extra)


def assert_no_miss(outcome, what=""):
    """The claim itself: no sample the tree calls free (or drawn in a tree-free cell's closed
    box) collides exactly. Reproducers in the message: the configuration, its kind."""
    assert not outcome.missed, "%s%s: the tree says free, the exact checker says colliding at %d samples, e.g. %s" % (
        outcome.name,
        what,
        len(outcome.missed),
        [(kind, q.tolist()) for kind, q in outcome.missed[:3]],
    )


def assert_reaches_every_level(outcome, tree, deep_refusals=True):
    """Not vacuous: samples called free (every level consulted and said free), and samples
    that reached every deep level; with ``deep_refusals``, some refused by a deep level."""
    line = outcome.line()
    assert outcome.refused.get(0, 0) > 0, "no sample is free: %s" % line
    for k in range(tree.dense + 1, tree.ndim + 1):
        assert outcome.reached[k] > 0, "level %d never consulted: %s" % (k, line)
    if deep_refusals:
        deep = sum(v for k, v in outcome.refused.items() if k > tree.dense)
        assert deep > 0, "no deep level refused a sample: %s" % line


# -- 1. arm6: obstacles and self-collision, margin ------------------------------------------


@pytest.mark.parametrize("scene_name", ["shelf.yaml", "clutter.yaml", "random-0"])
def test_arm6_tree_is_certified_quick(scene_name, capsys):
    chain, scene = arm6(), arm6_scene(scene_name)
    t0 = time.perf_counter()
    tree = build_cspace(chain, scene, resolution=ARM6_QUICK, srdf=ARM6_SRDF)
    built = time.perf_counter() - t0
    assert isinstance(tree, LevelTree) and tree.dense == 3 and tree.shape == ARM6_QUICK
    exact = ExactChecker(chain, scene, srdf=ARM6_SRDF)
    rng = np.random.default_rng(sum(map(ord, scene_name)))
    out = certify("arm6 " + scene_name, tree, chain, exact, rng, n_uniform=1500, n_boundary=500, n_faces=500)
    report(capsys, out, "; build %.1fs" % built)
    assert_no_miss(out)
    assert_reaches_every_level(out, tree)


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", ["shelf.yaml", "random-1"])
def test_arm6_tree_is_certified_exhaustive(scene_name, capsys):
    """Two scenes: 6k uniform samples and 3k boundary pairs (6k samples) in all, times
    CERT_SCALE (the arm the quick tests cover too)."""
    chain, scene = arm6(), arm6_scene(scene_name)
    t0 = time.perf_counter()
    tree = build_cspace(chain, scene, resolution=ARM6_SLOW, srdf=ARM6_SRDF)
    built = time.perf_counter() - t0
    exact = ExactChecker(chain, scene, srdf=ARM6_SRDF)
    rng = np.random.default_rng(sum(map(ord, scene_name)) + 1)
    out = certify(
        "arm6 " + scene_name,
        tree,
        chain,
        exact,
        rng,
        n_uniform=scaled(3_000),
        n_boundary=scaled(1_500),
        n_faces=scaled(1_500),
    )
    report(capsys, out, "; build %.1fs" % built)
    assert_no_miss(out)
    assert_reaches_every_level(out, tree)


@pytest.mark.parametrize(
    "robot,scene_name,res,dense",
    [
        ("arm6", "clutter.yaml", ARM6_QUICK, 1),  # level 2 is the first deep level: parents ()
        ("arm6", "clutter.yaml", ARM6_QUICK, 2),
        ("arm6", "clutter.yaml", ARM6_QUICK, 4),
        ("scara", "scara_bins.yaml", (48, 48, 16, 20), 1),  # R R P R: a prismatic deep level
        ("scara", "scara_bins.yaml", (48, 48, 16, 20), 2),
    ],
)
def test_other_dense_levels_are_certified(robot, scene_name, res, dense, capsys):
    chain = load_robot(ROBOTS / (robot + ".urdf"))
    scene = load_scene(SCENES / scene_name)
    srdf = ARM6_SRDF if robot == "arm6" else None
    tree = build_cspace(chain, scene, resolution=res, srdf=srdf, tree=True, dense_levels=dense)
    assert tree.dense == dense and tree.dense_free.shape == res[:dense]
    exact = ExactChecker(chain, scene, srdf=srdf)
    rng = np.random.default_rng(dense + len(robot))
    out = certify(
        "%s %s dense_levels=%d" % (robot, scene_name, dense),
        tree,
        chain,
        exact,
        rng,
        n_uniform=1000,
        n_boundary=300,
        n_faces=300,
    )
    report(capsys, out)
    assert_no_miss(out)
    assert_reaches_every_level(out, tree)


def _settings_cases():
    # (name, tree keyword arguments, the exact reference's checkers)
    return {
        "no-self-collision": (
            dict(self_collision=False),
            lambda chain, scene: [ExactChecker(chain, scene, self_collision=False)],
        ),
        # the margin pads the obstacles only (self pairs are checked without it), while the exact
        # checker's padding applies to every checked pair: the reference is obstacles padded by
        # 2 cm, or self pairs (the SRDF's) unpadded
        "margin-0.02": (
            dict(margin=0.02, srdf=ARM6_SRDF),
            lambda chain, scene: [
                ExactChecker(chain, scene, self_collision=False, padding=0.02),
                ExactChecker(chain, scene, srdf=ARM6_SRDF),
            ],
        ),
    }


@pytest.mark.parametrize("case", ["no-self-collision", "margin-0.02"])
@pytest.mark.parametrize("scene_name", ["clutter.yaml", pytest.param("random-3", marks=pytest.mark.slow)])
def test_arm6_tree_settings_are_certified(case, scene_name, capsys):
    slow = scene_name.startswith("random")
    kwargs, reference = _settings_cases()[case]
    chain, scene = arm6(), arm6_scene(scene_name)
    tree = build_cspace(chain, scene, resolution=ARM6_SLOW if slow else ARM6_QUICK, **kwargs)
    assert tree.meta["margin"] == kwargs.get("margin", 0.0)
    assert tree.meta["self_collision"] == kwargs.get("self_collision", True)
    exact = Colliding(*reference(chain, scene))
    rng = np.random.default_rng(sum(map(ord, case + scene_name)))
    n = 10_000 if slow else 1200
    out = certify(
        "arm6 %s %s" % (scene_name, case), tree, chain, exact, rng, n_uniform=n, n_boundary=n // 3, n_faces=n // 3
    )
    report(capsys, out)
    assert_no_miss(out)
    assert_reaches_every_level(out, tree)


# -- 2. lazy equals eager -------------------------------------------------------------------


def _queries_reaching_deep_levels(tree, m, rng):
    """(m, n) configurations: half uniform, half in cells whose dense prefix is free (so that
    they reach the deeper levels), a tenth of those on a cell face."""
    n, d = tree.ndim, tree.dense
    free_prefix = np.argwhere(tree.dense_free)
    assert len(free_prefix), "the dense levels have no free cell"
    cells = np.zeros((m - m // 2, n), dtype=np.int64)
    cells[:, :d] = free_prefix[rng.integers(0, len(free_prefix), len(cells))]
    cells[:, d:] = rng.integers(0, np.asarray(tree.shape[d:]), (len(cells), n - d))
    u = rng.random(cells.shape)
    u[: len(u) // 10, -1] = 0.0  # on a cell face: the float path of cells_of and cell_of must agree
    deep = np.minimum(tree.lower + (cells + u) * tree.cell_size, tree.upper)
    uniform = tree.chain.sample(m // 2, rng)
    return np.vstack([uniform, deep])


LAZY_CASES = {
    # 6 joints, self-collision off, four primitives: every level has free cells at this grid;
    # full deepening computes ~10k nodes' rows in ~10 s
    "no-self": dict(resolution=(32, 16, 16, 16, 16, 16), self_collision=False, scene="random-sparse"),
    # the shelf with the SRDF's self-collision pairs (the exact-distance tables of every checked
    # pair, earlier bodies' relative motion): full deepening computes ~90k rows in ~35 s
    "self": dict(resolution=(24, 16, 32, 8, 6, 6), srdf=ARM6_SRDF, scene="shelf.yaml"),
    # as "no-self" on a coarser grid: about a second
    "small": dict(resolution=(24, 16, 16, 12, 12, 12), self_collision=False, scene="random-sparse"),
}


def _lazy_case(name):
    kw = dict(LAZY_CASES[name])
    scene_name = kw.pop("scene")
    if scene_name == "random-sparse":
        scene = random_scene(np.random.default_rng(5), n=4, reach=1.1, z_range=(-0.8, 1.2))
    else:
        scene = load_scene(SCENES / scene_name)
    return arm6(), scene, kw


@pytest.mark.parametrize("name", ["no-self", "self"])
def test_lazy_queries_give_the_eager_rows(name):
    chain, scene, kw = _lazy_case(name)
    eager = build_cspace(chain, scene, eager_levels=6, **kw)
    computed = {r["level"]: r["rows"] for r in eager.stats["tree"]}
    assert sum(computed.values()) == eager.row_count() > 0
    rng = np.random.default_rng(len(name))
    Q = _queries_reaching_deep_levels(eager, 3000, rng)
    want = eager.is_free_batch(Q)
    # the eager tree had every row the queries reach: nothing computed afresh
    assert {r["level"]: r["rows"] for r in eager.stats["tree"]} == computed

    # lazy A: a batch in one order, then single queries (list, array) in the reverse order
    lazy_a = build_cspace(chain, scene, **kw)
    perm = rng.permutation(len(Q))
    first, rest = perm[: len(Q) // 2], perm[len(Q) // 2 :]
    got_a = np.zeros(len(Q), dtype=bool)
    got_a[first] = lazy_a.is_free_batch(Q[first])
    for i in rest[::-1]:
        got_a[i] = lazy_a.is_free(Q[i].tolist() if i % 2 else Q[i])
    # lazy B: single queries first, in another order, then the whole batch twice
    lazy_b = build_cspace(chain, scene, **kw)
    singles = rng.permutation(len(Q))[:500]
    single = np.array([lazy_b.is_free(Q[i]) for i in singles])
    got_b = lazy_b.is_free_batch(Q)
    assert np.array_equal(lazy_b.is_free_batch(Q), got_b)

    assert np.array_equal(got_a, want), "lazy A differs from eager at %s" % Q[got_a != want][:3].tolist()
    assert np.array_equal(got_b, want), "lazy B differs from eager at %s" % Q[got_b != want][:3].tolist()
    assert np.array_equal(single, want[singles])
    assert want.sum() > 0 or name == "self"

    # every row a lazy tree computed is the eager tree's, bit for bit (LevelTree.rows)
    for lazy in (lazy_a, lazy_b):
        for k in range(lazy.dense + 1, lazy.ndim + 1):
            mine, ref = lazy.rows(k), eager.rows(k)
            assert set(mine) <= set(ref)
            for prefix, row in mine.items():
                assert np.array_equal(row, ref[prefix]), "level %d row %s differs" % (k, prefix)
        assert 0 < lazy.row_count() < eager.row_count()

    # cell_free over random cells and over cells beside the rows the lazy trees touched
    cells = np.column_stack([rng.integers(0, n, 2000) for n in eager.shape])
    k6 = eager.ndim
    for prefix in list(lazy_a.rows(k6))[:40]:
        for a in range(eager.shape[k6 - 2]):
            cells = np.vstack([cells, [list(prefix[:-1]) + [a, rng.integers(eager.shape[k6 - 1])]]])
    fresh = build_cspace(chain, scene, **kw)
    for c in cells.tolist():
        assert fresh.cell_free(c) == eager.cell_free(c), c

    # one row on its own (LevelTree.recompute) against the rows computed in batches
    for k in range(eager.dense + 1, eager.ndim + 1):
        rows = eager.rows(k)
        for prefix in list(rows)[:: max(1, len(rows) // 25)]:
            assert np.array_equal(eager.recompute(k, prefix), rows[prefix]), (k, prefix)


def test_deepen_in_steps_and_twice_changes_nothing():
    chain, scene, kw = _lazy_case("small")
    once = build_cspace(chain, scene, eager_levels=6, **kw)
    steps = build_cspace(chain, scene, **kw)
    calls = []
    for level in (3, 4, 5, 6, 6):
        steps.deepen(level, progress=lambda *a: calls.append(a))
    assert {c[0] for c in calls} == {4, 5, 6} and all(done <= total for _, done, total in calls)
    for k in range(4, 7):
        assert set(steps.rows(k)) == set(once.rows(k))
        for prefix, row in once.rows(k).items():
            assert np.array_equal(steps.rows(k)[prefix], row)


# -- 3. three joints: the tree against the dense map ------------------------------------------


@pytest.mark.parametrize("scene_name", ["paper_case.yaml", "clutter.yaml"])
def test_three_joint_tree_against_the_dense_map(scene_name, capsys):
    """dense_levels=3 on a 3-joint chain: the dense map's bits without self-collision (with it,
    the tree's dense levels answer body k against body k - 2 by near tables, the dense map by
    FFT rows: docs/design.md section 11). dense_levels=2: level 3 is a deep level; certified."""
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    scene = load_scene(SCENES / scene_name)
    res = (64, 48, 40)
    exact_plain = ExactChecker(chain, scene, self_collision=False)
    exact_self = ExactChecker(chain, scene)
    lines = []
    for self_collision, exact in ((False, exact_plain), (True, exact_self)):
        cmap = build_cspace(chain, scene, resolution=res, self_collision=self_collision)
        t3 = build_cspace(chain, scene, resolution=res, self_collision=self_collision, tree=True, dense_levels=3)
        t2 = build_cspace(chain, scene, resolution=res, self_collision=self_collision, tree=True, dense_levels=2)
        assert isinstance(t3, LevelTree) and t3.dense == 3 and t3.dense_free.shape == cmap.shape
        if not self_collision:
            assert np.array_equal(t3.dense_free, cmap.free)
        cells = np.argwhere(np.ones(cmap.shape, dtype=bool))
        grid2 = t2.is_free_batch(cells_centres(t2, cells)).reshape(cmap.shape)
        assert np.array_equal(grid2, np.array([t2.cell_free(c) for c in cells.tolist()]).reshape(cmap.shape))
        rng = np.random.default_rng(len(scene_name) + self_collision)
        outs = [
            certify(
                "paper_arm %s tree d=%d self=%s" % (scene_name, d, self_collision),
                t,
                chain,
                exact,
                rng,
                n_uniform=2000,
                n_boundary=500,
                n_faces=500,
            )
            for d, t in ((3, t3), (2, t2))
        ]
        for out in outs:
            assert_no_miss(out)
            assert out.refused.get(0, 0) > 0
        lines.append(
            "self_collision=%s: free fraction dense map %.4f, tree d=3 %.4f, tree d=2 %.4f; cells d=2 vs dense map: "
            "%d free only in the tree, %d only in the map; d=3 vs map: %d / %d"
            % (
                self_collision,
                cmap.free.mean(),
                t3.dense_free.mean(),
                grid2.mean(),
                (grid2 & ~cmap.free).sum(),
                (~grid2 & cmap.free).sum(),
                (t3.dense_free & ~cmap.free).sum(),
                (~t3.dense_free & cmap.free).sum(),
            )
        )
        for out in outs:
            lines.append("  " + out.line())
    with capsys.disabled():
        print("\npaper_arm %s %s: %s" % (scene_name, res, "\n".join(lines)))


def cells_centres(tree, cells):
    return tree.lower + (np.asarray(cells) + 0.5) * tree.cell_size


# -- 4. arguments ----------------------------------------------------------------------------


BAD = [0, 7, -1, True, 2.5, "3"]


@pytest.mark.parametrize("bad", BAD)
def test_bad_dense_levels(bad):
    chain, scene = arm6(), load_scene(SCENES / "shelf.yaml")
    with pytest.raises(BuildError, match=r"dense_levels must be an integer from 1 to 4, got %s" % _re(bad)):
        build_cspace(chain, scene, resolution=8, dense_levels=bad)


@pytest.mark.parametrize("bad", BAD + [2])  # 2: fewer than the dense levels (3)
def test_bad_eager_levels(bad):
    chain, scene = arm6(), load_scene(SCENES / "shelf.yaml")
    with pytest.raises(BuildError, match=r"levels must be an integer from 3 to 6, got %s" % _re(bad)):
        build_cspace(chain, scene, resolution=8, eager_levels=bad)


@pytest.mark.parametrize("bad", [-1, True, 2.5, "3"])
def test_bad_memory_limit(bad):
    chain, scene = arm6(), load_scene(SCENES / "shelf.yaml")
    with pytest.raises(BuildError, match=r"memory_limit \(bytes\) must be an integer of at least 0, got "):
        build_cspace(chain, scene, resolution=8, memory_limit=bad)


def test_tree_arguments_in_range():
    chain, scene = arm6(), load_scene(SCENES / "shelf.yaml")
    for dense in (1, 2, np.int64(4)):
        tree = build_cspace(chain, scene, resolution=8, dense_levels=dense)
        assert tree.dense == int(dense) and tree.dense_free.shape == (8,) * int(dense)
    tree = build_cspace(chain, scene, resolution=8, eager_levels=3)  # the dense levels: nothing to deepen
    assert tree.row_count() == 0
    for limit in (0, 7, np.int64(1 << 20)):
        assert build_cspace(chain, scene, resolution=8, memory_limit=limit).memory_limit == int(limit)
    paper = load_robot(ROBOTS / "paper_arm.urdf")
    with pytest.raises(BuildError, match="dense_levels must be an integer from 1 to 3, got 4"):
        build_cspace(paper, scene, resolution=8, tree=True, dense_levels=4)
    with pytest.raises(BuildError, match="tree must be True, False or None"):
        build_cspace(chain, scene, resolution=8, tree=1)


def _re(value):
    import re

    return re.escape(repr(value))


@pytest.mark.parametrize("eager", [None, 6])
def test_memory_limit_zero_keeps_nothing_and_answers_the_same(eager):
    chain, scene, kw = _lazy_case("small")
    full = build_cspace(chain, scene, **kw)
    none = build_cspace(chain, scene, memory_limit=0, eager_levels=eager, **kw)
    rng = np.random.default_rng(3)
    Q = _queries_reaching_deep_levels(full, 400, rng)
    want = full.is_free_batch(Q)
    assert want.sum() > 0
    assert np.array_equal(none.is_free_batch(Q), want)
    assert [none.is_free(q) for q in Q[:60]] == want[:60].tolist()
    stats = none.stats
    assert none.memory == 0 and none.row_count() == 0 and stats["memory"] == 0 and stats["memory_limit"] == 0
    for level in stats["tree"]:
        assert level["kept"] == 0 and level["bytes"] == 0
        assert level["dropped"] == level["rows"] > 0, level
    # a limit of a few rows: some kept, the rest dropped, the same answers
    row_bytes = 12 + ROW_OVERHEAD  # a row of N_k = 12 cells, with its Python objects
    some = build_cspace(chain, scene, memory_limit=10 * row_bytes, **kw)
    assert np.array_equal(some.is_free_batch(Q), want)
    assert some.memory <= 10 * row_bytes and 0 < some.row_count() <= 10
    assert sum(level["dropped"] for level in some.stats["tree"]) > 0


# -- 5. the MotionBenchMaker UR5 and Panda -----------------------------------------------------


@pytest.fixture(scope="module")
def mbm_urdfs(tmp_path_factory):
    """Collision-only copies of the MotionBenchMaker URDFs (tests/data/mbm holds no visual mesh)."""
    dest = tmp_path_factory.mktemp("mbm")
    return {name: collision_only_urdf(MBM / (name + ".urdf"), dest) for name in ("ur5", "panda")}


def test_mbm_collision_meshes_are_all_there_and_nothing_else():
    """tests/data/mbm/meshes holds exactly the meshes the URDFs' <collision> elements name."""
    import xml.etree.ElementTree as ET

    named = set()
    for name in ("ur5", "panda"):
        for col in ET.parse(MBM / (name + ".urdf")).getroot().iter("collision"):
            for mesh in col.iter("mesh"):
                uri = mesh.get("filename")
                named.add(Path(uri[len("package://") :] if uri.startswith("package://") else uri).as_posix())
    present = {p.relative_to(MBM).as_posix() for p in (MBM / "meshes").rglob("*") if p.is_file()}
    assert named <= present, named - present
    extra = present - named
    assert extra == {"meshes/collision/link6.mtl"}, extra  # link6.obj's material library


def test_mbm_urdf_needs_its_visual_meshes():
    """load_robot resolves every visual mesh too: with the collision meshes only, the URDF as
    shipped is refused (the tests load collision-only copies)."""
    from cspace_planner import RobotModelError

    with pytest.raises(RobotModelError, match="visual mesh 'package://meshes/ur5/visual/base.dae' not found"):
        load_robot(MBM / "ur5.urdf")


# per robot: its scene and the grid of each mode. UR5: its SRDF leaves pairs checked that sit
# within 1-5 cm of each other at every configuration (base - upper arm 6-17 mm, forearm - wrist_2
# 14-15 mm, forearm - wrist_3 / FT sensor about 5 cm): the exact-distance tables certify them
# (engine.selftable), with halving where the gap is narrow. The exhaustive run tests the UR5
# against the obstacles alone (its tables' first rows cost too much for 50k samples in a test),
# the quick run with its SRDF too. Panda: with its SRDF.
MBM_ROBOTS = {
    "ur5": dict(
        scene="box_ur5_scene0001.yaml",
        res={"obstacles": (64, 48, 48, 24, 24, 24), "srdf": (64, 48, 48, 48, 48, 48)},
    ),
    "panda": dict(
        scene="box_panda_scene0001.yaml",
        res={"obstacles": (96, 64, 64, 32, 32, 48, 48), "srdf": (96, 64, 64, 32, 32, 48, 48)},
    ),
}
MBM_MODES = {
    "srdf": lambda name: dict(srdf=MBM / (name + ".srdf")),
    "obstacles": lambda name: dict(self_collision=False),
}


def _mbm_case(mbm_urdfs, name, mode, scene_name):
    chain = load_robot(mbm_urdfs[name])
    assert all(g.shape.kind.value in ("mesh", "box") for b in chain.bodies for g in b.collisions)
    if scene_name.startswith("random-"):
        rng = np.random.default_rng(7000 + int(scene_name.split("-")[1]))
        scene = random_scene(rng, n=8, reach=0.9, z_range=(-0.3, 1.1))
    else:
        scene = load_scene(MBM / scene_name)
    kwargs = MBM_MODES[mode](name)
    exact = ExactChecker(chain, scene, **kwargs)
    t0 = time.perf_counter()
    tree = build_cspace(chain, scene, resolution=MBM_ROBOTS[name]["res"][mode], **kwargs)
    built = time.perf_counter() - t0
    assert not tree.stats.get("base_in_collision")
    return chain, tree, exact, built


@pytest.mark.parametrize("name,mode", [("ur5", "obstacles"), ("ur5", "srdf"), ("panda", "srdf")])
def test_mbm_robot_tree_is_certified_quick(mbm_urdfs, name, mode, capsys):
    chain, tree, exact, built = _mbm_case(mbm_urdfs, name, mode, MBM_ROBOTS[name]["scene"])
    rng = np.random.default_rng(sum(map(ord, name + mode)))
    out = certify(
        "%s %s %s" % (name, mode, MBM_ROBOTS[name]["scene"]),
        tree,
        chain,
        exact,
        rng,
        n_uniform=800,
        n_boundary=300,
        n_faces=300,
    )
    report(capsys, out, "; grid %s, build %.1fs" % ("x".join(map(str, tree.shape)), built))
    assert_no_miss(out)
    assert_reaches_every_level(out, tree)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name,mode,scenes,n_uniform,n_boundary",
    [
        # per robot, times CERT_SCALE: the UR5 against the obstacles 51k uniform samples and 21k
        # boundary pairs in all; the Panda with its SRDF 52.5k and 21k (its three trees share their
        # exact-distance tables: about 10 minutes on 2 cores)
        ("ur5", "obstacles", ["box_ur5_scene0001.yaml", "random-1", "random-2"], 17_000, 7_000),
        ("panda", "srdf", ["box_panda_scene0001.yaml", "random-1", "random-2"], 17_500, 7_000),
    ],
)
def test_mbm_robot_tree_is_certified_exhaustive(mbm_urdfs, name, mode, scenes, n_uniform, n_boundary, capsys):
    for scene_name in scenes:
        chain, tree, exact, built = _mbm_case(mbm_urdfs, name, mode, scene_name)
        rng = np.random.default_rng(sum(map(ord, name + mode + scene_name)))
        out = certify(
            "%s %s %s" % (name, mode, scene_name),
            tree,
            chain,
            exact,
            rng,
            n_uniform=scaled(n_uniform),
            n_boundary=scaled(n_boundary),
            n_faces=scaled(n_boundary // 2),
        )
        report(capsys, out, "; grid %s, build %.1fs" % ("x".join(map(str, tree.shape)), built))
        assert_no_miss(out)
        assert_reaches_every_level(out, tree, deep_refusals=False)


def test_arm6_without_its_srdf_wrist_pairs(capsys):
    """No SRDF: the wrist yoke (link_4) against the flange and palm (body 6), 6.6 mm apart at
    |joint_5| = 2.0 and never more than 4 cm, is checked — by the near tables (body k against
    body k - 2). Half the samples with |joint_5| in [1.7, 2.0], where the gap is smallest."""
    chain, scene = arm6(), arm6_scene("clutter.yaml")
    res = (128, 64, 64, 32, 40, 40)
    tree = build_cspace(chain, scene, resolution=res)
    exact = ExactChecker(chain, scene)

    def sampler(m, rng):
        Q = chain.sample(m, rng)
        Q[: m // 2, 4] = rng.choice([-1.0, 1.0], m // 2) * rng.uniform(1.7, 2.0, m // 2)
        return Q

    rng = np.random.default_rng(46)
    out = certify(
        "arm6 clutter no SRDF",
        tree,
        chain,
        exact,
        rng,
        n_uniform=1000,
        n_boundary=300,
        n_faces=300,
        n_tight=30,
        sampler=sampler,
    )
    band = sampler(400, rng)[:200]
    in_band = int(tree.is_free_batch(band).sum())
    report(capsys, out, "; free with |joint_5| in [1.7, 2]: %d of 200" % in_band)
    assert_no_miss(out)
    assert_reaches_every_level(out, tree)
    assert in_band > 0
