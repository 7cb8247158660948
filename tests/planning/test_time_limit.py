"""plan()'s time limit bounds the whole call on a level tree: attachment, solve and simplification.

The reference is the wall clock. The tree is the bundled six-joint arm over a box of its joint
space (as in test_tree_planning), built afresh for each test so that every row a plan reaches is
still to be computed, and every row computation is slowed by ``ROW_S`` seconds (a sleep before
``LevelRows.evaluate_parents``, the FFT rows every deeper level of this tree computes): a plan
that reaches many rows would take far longer than its limit, so the limit must be what ends it.
What the call may still do past the limit is stated in plan()'s Notes: finish the check in hand
(the rows of one cell: one per deeper level, three here), one exact distance, and re-check the
returned path, whose rows are computed by then. ``SLACK`` allows that plus a tenth of a second.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from conftest import ROBOTS, SCENES

from cspace_planner import load_robot, load_scene
from cspace_planner.collision.exact import ExactChecker
from cspace_planner.engine.build import build_cspace
from cspace_planner.engine.cmap import CSpaceMap
from cspace_planner.engine.envelope import Envelopes
from cspace_planner.engine.rows import LevelRows
from cspace_planner.engine.tree import LevelTree
from cspace_planner.model.kinematics import joint_levers
from cspace_planner.planning import ompl_adapter as oa
from cspace_planner.planning import planner as pl
from cspace_planner.planning.attach import attach

SRDF = ROBOTS / "arm6.srdf"
BOX = {  # a box of arm6's joint space (test_tree_planning.BOX)
    "joint_1": (3.2, 3.5),
    "joint_2": (-0.8, -0.2),
    "joint_3": (-0.45, 0.45),
    "joint_5": (-1.4, -0.6),
    "joint_6": (1.9, 2.9),
}
BOX_CELLS = [10, 17, 15, 34, 4, 6]
BOX_START = [3.488, -0.578, 0.047, 0.59, -0.721, 2.045]
BOX_GOAL = [3.322, -0.254, -0.411, 2.028, -1.068, 2.73]
# collision-free, in a cell the box tree does not certify: a fresh tree attaches it after 45 rows
LONELY = [3.345, -0.594, -0.214, 0.45, -1.146, 2.519]
ROW_S = 0.05  # s added to every row computation
DEEP_LEVELS = 3  # levels below the tree's dense ones: the rows one cell can reach
SLACK = DEEP_LEVELS * (ROW_S + 0.03) + 0.1  # s: one cell's rows (each ROW_S + its own cost) and the rest


@pytest.fixture(scope="module")
def arm():
    scene = load_scene(SCENES / "shelf.yaml")
    chain = load_robot(ROBOTS / "arm6.urdf", limits=BOX)
    return chain, scene, ExactChecker(chain, scene, srdf=SRDF)


def fresh_tree(arm) -> LevelTree:
    chain, scene, _ = arm
    tree = build_cspace(chain, scene, srdf=SRDF, resolution=BOX_CELLS)
    assert isinstance(tree, LevelTree) and tree.dense == tree.ndim - DEEP_LEVELS
    return tree


def rows_computed(tree) -> int:
    return sum(level["rows"] for level in tree.stats["tree"])


def slow_rows(monkeypatch, seconds: float = ROW_S) -> None:
    """Every row the tree computes from now on costs ``seconds`` more: its FFT evaluation, or,
    for a row under an envelope bit (which has none), the bit's lookup (one per row)."""
    evaluate, envelope = LevelRows.evaluate_parents, Envelopes.free

    def slowed(self, parent_q, rows_free, lower, res):
        time.sleep(seconds * int(np.count_nonzero(rows_free)))
        return evaluate(self, parent_q, rows_free, lower, res)

    def slowed_bit(self, level, prefix):
        free = envelope(self, level, prefix)
        if free:
            time.sleep(seconds)
        return free

    monkeypatch.setattr(LevelRows, "evaluate_parents", slowed)
    monkeypatch.setattr(Envelopes, "free", slowed_bit)


def assert_rows_genuine(tree, k_rows: int = 4) -> None:
    """The rows the tree kept are those it computes afresh (nothing refused at the limit was kept)."""
    for k in range(tree.dense + 1, tree.ndim + 1):
        for prefix, row in list(tree.rows(k).items())[:k_rows]:
            np.testing.assert_array_equal(tree.recompute(k, prefix), row)


def test_a_plan_on_a_fresh_tree_ends_at_its_time_limit(arm, monkeypatch):
    tree = fresh_tree(arm)
    slow_rows(monkeypatch)
    limit = 1.0
    t0 = time.perf_counter()
    result = pl.plan(tree, BOX_START, BOX_GOAL, seed=1, time_limit=limit)
    wall = time.perf_counter() - t0
    # OMPL's own verdict at its limit: no path, or the closest one it has
    assert result.status in ("failed", "approximate"), result.reason
    assert result.status == "approximate" or "Timeout within 1 s" in result.reason, result.reason
    assert limit <= wall <= limit + SLACK, wall
    assert result.total_time_s <= wall
    monkeypatch.undo()
    assert rows_computed(tree) > 0
    assert_rows_genuine(tree)


def test_attachment_stops_at_its_deadline(arm, monkeypatch):
    """attach() with a deadline ends by it (give or take one cell's rows) and returns None; the same
    attachment without one is found, so the None was the clock's."""
    tree = fresh_tree(arm)
    _, _, exact = arm
    levers = joint_levers(exact.chain)
    assert not tree.is_free(LONELY) and not exact.in_collision(LONELY)
    slow_rows(monkeypatch)
    t0 = time.perf_counter()
    assert attach(tree, exact, levers, np.array(LONELY), deadline=t0 + 0.3) is None
    assert time.perf_counter() - t0 <= 0.3 + SLACK
    monkeypatch.undo()
    found = attach(tree, exact, levers, np.array(LONELY))
    assert found is not None and tree.cell_free(found.cell)
    assert_rows_genuine(tree)


def test_a_plan_that_runs_out_of_time_attaching_fails_and_says_so(arm, monkeypatch):
    tree = fresh_tree(arm)
    _, _, exact = arm
    slow_rows(monkeypatch)
    limit = 0.5
    t0 = time.perf_counter()
    result = pl.plan(tree, LONELY, BOX_GOAL, seed=1, time_limit=limit, exact=exact)
    wall = time.perf_counter() - t0
    assert result.status == "failed" and not result.certified and result.path.shape == (0, 6)
    assert "time limit of 0.5 s ran out while attaching the start" in result.reason, result.reason
    assert "no certified-free cell" not in result.reason
    assert result.formulation == "none" and result.solve_time_s == 0.0
    assert wall <= limit + SLACK, wall


def test_a_simplification_cut_by_the_limit_returns_the_planners_path(arm, monkeypatch):
    """A seeded plan repeated on the rows its first run computed solves in a moment; its
    simplification then reaches new rows, slowed past the limit: the planner's path is returned,
    certified, and meta says why it is not simplified."""
    tree = fresh_tree(arm)
    _, _, exact = arm
    first = pl.plan(tree, BOX_START, BOX_GOAL, seed=3, time_limit=60, simplify=False)
    assert first.status == "exact" and first.certified and "simplification" not in first.meta
    row_s, limit = 0.2, 1.0
    slow_rows(monkeypatch, row_s)
    t0 = time.perf_counter()
    again = pl.plan(tree, BOX_START, BOX_GOAL, seed=3, time_limit=limit, exact=exact)
    wall = time.perf_counter() - t0
    assert again.status == "exact" and again.certified
    assert again.meta["simplification"].startswith("stopped at the time limit")
    np.testing.assert_array_equal(again.path, first.path)
    assert oa.path_is_certified(tree, again.path, short_way=False)
    assert wall <= limit + DEEP_LEVELS * (row_s + 0.03) + 0.1, wall


def test_an_anytime_plan_leaves_the_simplifier_its_share():
    """improve=True: the planner runs to nine tenths of the limit, the simplifier gets the rest, and
    the call ends within the limit."""
    free = np.ones((40, 40), bool)
    free[18:22, :] = False
    free[18:22, 30:34] = True
    cmap = CSpaceMap(free, ["a", "b"], [-1, -1], [1, 1])
    limit = 0.4
    t0 = time.perf_counter()
    result = pl.plan(cmap, [-0.5, -0.8], [0.5, 0.8], planner="RRTstar", seed=3, time_limit=limit, improve=True)
    wall = time.perf_counter() - t0
    assert result.status == "exact" and result.certified and "simplification" not in result.meta
    assert math.isclose(result.solve_time_s, (1 - pl.SIMPLIFY_SHARE) * limit, rel_tol=0.05)
    assert result.simplify_time_s > 0.0
    assert wall <= limit + 0.02, wall
