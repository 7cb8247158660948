"""Planning on a level tree (#17): the OMPL adapter and plan() on maps that answer cell by cell.

Two kinds of reference:

* a dense map seen through the level tree's interface (``CellByCell``: ``cell_free`` and no
  ``free`` array). Every answer of the validity checker, the motion validator and the path
  certificate on it must be the dense map's own (the compiled walk and the Python one), and a
  seeded plan on it must return the dense map's path;
* the bundled six-joint arm ``arm6`` in ``scenes/shelf.yaml`` as a LevelTree, held to the exact
  checker (python-fcl): no configuration of a returned path, sampled at steps of at most
  0.002 rad, collides; a cell whose centre collides is never free, and no motion through it is
  accepted.

Most tests use a tree over a box of the arm's joint space (the bundled robot with narrowed
limits, ``BOX``): a planner samples the whole space it is given, and on the full joint space each
new sample reaches rows no query computed yet (tens of milliseconds each), so a plan there takes
minutes. The box keeps the rows a plan can reach to a few thousand. The full-range tree is used
where the work is local (attaching a shelf query's endpoints, refusing a start).
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROBOTS, SCENES
from ompl import base as ob

from cspace_planner import PlanningError, load_robot, load_scene
from cspace_planner.collision.exact import ExactChecker
from cspace_planner.engine.build import build_cspace
from cspace_planner.engine.cmap import CSpaceMap
from cspace_planner.engine.tree import LevelTree
from cspace_planner.model.kinematics import joint_levers
from cspace_planner.planning import ompl_adapter as oa
from cspace_planner.planning import planner as pl
from cspace_planner.planning.attach import attach
from cspace_planner.planning.components import free_components

PI = math.pi
SRDF = ROBOTS / "arm6.srdf"
STEP = 0.002  # rad: the dense exact re-check of a path
# a box of arm6's joint space (facing away from the shelf, the wrist bent down): joint_4
# (continuous) keeps its whole turn, so the state space has an SO(2) axis
BOX = {
    "joint_1": (3.2, 3.5),
    "joint_2": (-0.8, -0.2),
    "joint_3": (-0.45, 0.45),
    "joint_5": (-1.4, -0.6),
    "joint_6": (1.9, 2.9),
}
BOX_CELLS = [10, 17, 15, 34, 4, 6]  # about the cell widths of the full arm's 'auto' tree
# two free configurations of the box tree whose straight motion is not certified
BOX_START = [3.488, -0.578, 0.047, 0.59, -0.721, 2.045]
BOX_GOAL = [3.343, -0.752, 0.038, -1.618, -1.374, 2.836]
# arm6 in the shelf, near the lower_right_to_upper_pitched goal: collision-free, about 2 cm from contact
PRESSED_GOAL = [0.07, 0.582, -0.08, 0.531, -0.347, 0.841]
REAL_VECTOR_ONLY = ("InformedRRTstar", "SORRTstar", "AORRTC", "BITstar")  # planned in the cover (plan's Notes)
FAST_PLANNERS = ("RRTConnect", "AORRTC", "BITstar")  # a few seconds each on the box; the others take 10 to 60 s


# -- a dense map behind the level tree's interface ------------------------------------------


class CellByCell:
    """A dense ``CSpaceMap`` behind the interface of a level tree: ``cell_free`` answers one
    cell (counted in ``asked``), and there is no ``free`` array."""

    def __init__(self, cmap: CSpaceMap) -> None:
        self._map = cmap
        self.joint_names = cmap.joint_names
        self.lower, self.upper, self.wrap = cmap.lower, cmap.upper, cmap.wrap
        self.shape, self.ndim, self.cell_size = cmap.shape, cmap.ndim, cmap.cell_size
        self.meta = {}
        self.asked = 0

    def cell_of(self, q):
        return self._map.cell_of(q)

    def cell_center(self, index):
        return self._map.cell_center(index)

    def is_free(self, q) -> bool:
        return self._map.is_free(q)

    def is_free_batch(self, Q) -> np.ndarray:
        return self._map.is_free_batch(Q)

    def cell_free(self, cell) -> bool:
        self.asked += 1
        return bool(self._map.free[tuple(int(i) for i in cell)])


def random_map(rng, shape, wrap, p=0.8) -> CSpaceMap:
    wrap = np.asarray(wrap, bool)
    n = len(shape)
    lo = np.where(wrap, -PI, rng.uniform(-2, 0, n))
    hi = np.where(wrap, PI, rng.uniform(0.5, 2, n))
    return CSpaceMap(rng.random(shape) < p, ["j%d" % k for k in range(n)], lo, hi, wrap=wrap)


def checkers(cmap, cover_turns=None):
    space = oa.state_space(cmap, cover_turns=cover_turns)
    si = ob.SpaceInformation(space)
    return space, oa.CSpaceValidityChecker(si, cmap), oa.validity_function(si, cmap), oa.CSpaceMotionValidator(si, cmap)


@pytest.fixture(params=["compiled", "python"])
def dense_walk(request):
    """The dense map's side with the compiled lookup and walk, and with the Python ones."""
    from cspace_planner import backend

    if request.param == "compiled":
        if backend.extension("gridcheck") is None:
            pytest.skip("the compiled walk is not built here")
        yield request.param
    else:
        with backend.compiled(False, "gridcheck"):
            yield request.param


def test_a_tree_is_a_map_that_answers_cell_by_cell(rng):
    cmap = random_map(rng, (4, 5), (False, True))
    assert not oa.is_lazy_map(cmap) and oa.is_lazy_map(CellByCell(cmap))
    assert not hasattr(LevelTree, "free") and callable(LevelTree.cell_free)
    view = CellByCell(cmap)
    for cell in np.ndindex(cmap.shape):
        assert oa.cell_is_free(view, cell) == oa.cell_is_free(cmap, cell) == bool(cmap.free[cell])


@pytest.mark.parametrize(
    "shape,wrap",
    [
        ((12, 10), (False, False)),
        ((9, 11), (True, True)),
        ((6, 7, 5), (False, True, False)),
        ((4, 5, 3, 4, 3, 4), (False, False, False, True, False, False)),
    ],
)
def test_cell_by_cell_answers_are_the_dense_maps(rng, shape, wrap, dense_walk):
    """Validity, motions (general position, cell centres and corners: ties, faces), segments and
    paths: the same answer on the cell-by-cell view as on the dense map, in the map's own space
    and in the cover."""
    cmap = random_map(rng, shape, wrap)
    view = CellByCell(cmap)
    n = len(shape)
    for cover in (None, 1) if any(wrap) else (None,):
        space, vc_d, fn_d, mv_d = checkers(cmap, cover)
        _, vc_t, fn_t, mv_t = checkers(view, cover)
        span = cmap.upper - cmap.lower
        for i in range(400):
            if i % 3 == 0:  # cell centres and corners: tied crossings, motions along faces
                q0 = cmap.lower + (rng.integers(0, shape) + rng.choice([0.0, 0.5], n)) * cmap.cell_size
                q1 = q0 + rng.integers(-3, 4, n) * cmap.cell_size
                q1 = np.where(cmap.wrap, q1, np.clip(q1, cmap.lower, cmap.upper))
            else:
                q0 = rng.uniform(cmap.lower - 0.02 * span, cmap.upper + 0.02 * span)
                q1 = q0 + rng.normal(0, [0.05, 0.2, 0.6][i % 3], n) * span
            if cover is not None:  # the same motion from another turn of the continuous joints
                turn = np.where(cmap.wrap, 2 * PI * rng.integers(-1, 2, n), 0.0)
                q0, q1 = q0 + turn, q1 + turn
            s0, s1 = oa.q_to_state(space, q0), oa.q_to_state(space, q1)
            want = vc_d.isValid(s0)
            assert vc_t.isValid(s0) == fn_t(s0) == fn_d(s0) == want
            moves = mv_d.checkMotion(s0, s1)
            assert mv_t.checkMotion(s0, s1) == moves
            a, b = oa.state_to_q(space, s0), oa.state_to_q(space, s1)
            short = cover is None
            assert oa.segment_is_free(view, a, b, short_way=short) == oa.segment_is_free(cmap, a, b, short_way=short)
            got = [c.tolist() for c in oa.cells_on_segment(view, a, b, short_way=short)]
            assert got == [c.tolist() for c in oa.cells_on_segment(cmap, a, b, short_way=short)]
            path = np.array([a, b, b + (b - a) * 0.5])
            assert oa.path_is_certified(view, path, short_way=short) == oa.path_is_certified(
                cmap, path, short_way=short
            )


def test_cell_by_cell_walk_stops_at_the_first_blocked_cell():
    """A long motion across a map whose second cell is blocked asks the map about two cells."""
    free = np.ones((200, 3), bool)
    free[1, :] = False
    view = CellByCell(CSpaceMap(free, ["a", "b"], [0.0, 0.0], [200.0, 3.0]))
    space, _, _, mv = checkers(view)
    assert not mv.checkMotion(oa.q_to_state(space, [0.5, 1.5]), oa.q_to_state(space, [199.5, 1.7]))
    assert view.asked == 2
    view.asked = 0
    assert oa.segment_is_free(view, [2.5, 1.5], [199.5, 1.7])
    assert view.asked == 198


def test_corner_ties_on_the_cell_by_cell_view_ask_every_cell_around_the_corner():
    free = np.ones((4, 4), bool)
    free[2, 1] = False  # the box [2, 3] x [1, 2]
    view = CellByCell(CSpaceMap(free, ["x", "y"], [0, 0], [4, 4]))
    space, _, _, mv = checkers(view)
    # exactly through the corner (2, 2): the side cells (1, 2) and (2, 1) count too
    assert not mv.checkMotion(oa.q_to_state(space, [1.5, 1.5]), oa.q_to_state(space, [2.5, 2.5]))
    cells = {tuple(c) for c in oa.cells_on_segment(view, [1.5, 1.5], [2.5, 2.5])[0]}
    assert cells == {(1, 1), (1, 2), (2, 1), (2, 2)}
    assert mv.checkMotion(oa.q_to_state(space, [1.5, 1.5 + 1e-9]), oa.q_to_state(space, [2.5, 2.5 + 1e-9]))


@pytest.mark.parametrize(
    "which,start,goal,kwargs",
    [
        ("wall", [-0.8, -1.5, 0.1], [0.8, -1.5, 0.1], dict(seed=4)),
        ("wall", [-0.8, -1.5, 0.1], [0.8, -1.5, 0.1], dict(seed=2, planner="RRT", simplify=False)),
        ("seam", [-1.5, 0.0], [1.5, 0.2], dict(seed=5)),
        ("seam", [-1.5, 0.0], [1.5, 0.2], dict(seed=7, planner="KPIECE1")),
    ],
)
def test_seeded_plan_on_the_cell_by_cell_view_is_the_dense_plan(which, start, goal, kwargs):
    """The pre-check aside (skipped on the view, and noted), the same OMPL run: the same path."""
    if which == "wall":
        free = np.ones((16, 16, 16), bool)
        free[7:9] = False
        free[7:9, 11:14, 2:5] = True
        cmap = CSpaceMap(free, ["a", "b", "c"], [-1, -2, 0], [1, 2, 0.5])
    else:
        free = np.ones((64, 20), bool)
        free[26:38, :] = False
        cmap = CSpaceMap(free, ["th", "x"], [-PI, -1], [PI, 1], wrap=[True, False])
    dense = pl.plan(cmap, start, goal, **kwargs)
    view = CellByCell(cmap)
    lazy = pl.plan(view, start, goal, **kwargs)
    assert dense.status == lazy.status == "exact" and dense.certified and lazy.certified
    np.testing.assert_array_equal(lazy.path, dense.path)
    assert "components" in lazy.meta and "components" not in dense.meta
    assert view.asked > 0


def test_components_refuse_a_tree_and_plan_says_it_skipped_them(rng):
    view = CellByCell(random_map(rng, (6, 6), (False, False), p=1.0))
    with pytest.raises(PlanningError, match="dense grid"):
        free_components(view)
    result = pl.plan(view, view.cell_center((0, 0)), view.cell_center((5, 5)), seed=1)
    assert result.status == "exact" and result.meta["components"].startswith("not checked")


def test_a_blocked_endpoint_of_a_tree_is_a_planning_error(rng):
    free = np.ones((6, 6), bool)
    free[0, 0] = False
    view = CellByCell(CSpaceMap(free, ["a", "b"], [0, 0], [6, 6]))
    with pytest.raises(PlanningError, match="not in a certified-free cell"):
        pl.plan(view, [0.5, 0.5], [5.5, 5.5])


def test_an_approximate_path_gets_no_goal_attachment():
    """The goal's attachment starts at the attached cell centre, which an approximate path does not
    reach: it is not appended (the segment from the path's end to the goal was never certified)."""
    wrap = np.array([False, False])
    inner = pl.PlanResult(np.array([[0.0, 0.0], [1.0, 1.0]]), "approximate", "RRT", 1.0, True, "short")
    pl.attach_endpoints(inner, np.array([-0.1, 0.0]), np.array([3.0, 3.0]), wrap)
    np.testing.assert_array_equal(inner.path, [[-0.1, 0.0], [0.0, 0.0], [1.0, 1.0]])
    assert inner.meta["attached"] == ["start"] and "attached to" in inner.reason
    exact = pl.PlanResult(np.array([[0.0, 0.0], [1.0, 1.0]]), "exact", "RRT", 1.0, True)
    pl.attach_endpoints(exact, None, np.array([1.2, 1.0]), wrap)
    np.testing.assert_array_equal(exact.path, [[0.0, 0.0], [1.0, 1.0], [1.2, 1.0]])
    assert exact.meta["attached"] == ["goal"]
    failed = pl.PlanResult(np.zeros((0, 2)), "failed", "RRT", 1.0, False, "timeout")
    pl.attach_endpoints(failed, np.array([-0.1, 0.0]), np.array([3.0, 3.0]), wrap)
    assert failed.path.shape == (0, 2) and failed.meta["attached"] == ["start", "goal"]
    assert failed.reason == "timeout"


# -- arm6 in the shelf ----------------------------------------------------------------------


def collision_free_densely(exact: ExactChecker, path: np.ndarray, step: float = STEP) -> bool:
    """No configuration of ``path`` (rows joined by straight lines), sampled at most ``step`` rad
    apart on every joint, collides (the exact checker, margin 0)."""
    for a, b in zip(path[:-1], path[1:]):
        m = int(np.ceil(np.max(np.abs(b - a)) / step)) + 1
        Q = a + np.linspace(0.0, 1.0, m + 1)[:, None] * (b - a)
        if exact.in_collision_batch(Q).any():
            return False
    return True


@pytest.fixture(scope="module")
def scene():
    return load_scene(SCENES / "shelf.yaml")


@pytest.fixture(scope="module")
def box(scene):
    """``(tree, exact)``: the level tree of arm6 over ``BOX`` and its exact checker."""
    chain = load_robot(ROBOTS / "arm6.urdf", limits=BOX)
    tree = build_cspace(chain, scene, srdf=SRDF, resolution=BOX_CELLS)
    assert isinstance(tree, LevelTree) and tree.wrap.tolist() == [False, False, False, True, False, False]
    return tree, ExactChecker(chain, scene, srdf=SRDF)


@pytest.fixture(scope="module")
def full(scene):
    """``(tree, exact, queries)``: arm6's 'auto' level tree over its whole joint space, its exact
    checker and the scene's six-joint queries."""
    chain = load_robot(ROBOTS / "arm6.urdf")
    tree = build_cspace(chain, scene, srdf=SRDF, resolution="auto")
    queries = [q for q in scene.queries if q.joints is None and Path(q.robot).name == "arm6.urdf"]
    assert len(queries) == 3
    return tree, ExactChecker(chain, scene, srdf=SRDF), queries


def box_states(tree, rng, m: int) -> np.ndarray:
    """``m`` configurations of the box, and some outside it: beyond the limits of joint_2, and
    joint_4 on other turns."""
    Q = rng.uniform(tree.lower, tree.upper, size=(m, 6))
    Q[::10, 1] = tree.upper[1] + 0.05
    Q[1::10, 3] += 2 * PI * rng.integers(-2, 3, size=len(Q[1::10]))
    return Q


def test_validity_on_a_tree_is_tree_is_free(box, rng):
    tree, _ = box
    Q = box_states(tree, rng, 200)
    want = [tree.is_free(q) for q in Q]
    assert 40 < sum(want) < 160
    np.testing.assert_array_equal(tree.is_free_batch(Q), want)
    for cover in (None, 2):
        space, vc, fn, _ = checkers(tree, cover)
        assert isinstance(space, ob.RealVectorStateSpace if cover else ob.CompoundStateSpace)
        states = [oa.q_to_state(space, q) for q in Q]
        assert [vc.isValid(s) for s in states] == want
        assert [fn(s) for s in states] == want
    space, vc, _, _ = checkers(tree)
    assert not vc.isValid(oa.q_to_state(space, [3.3, float("nan"), 0, 0, -1, 2.4], check=False))


def _short_motions(tree, rng, free, m):
    """``m`` motions from free configurations: short ones in general position (most certified),
    longer ones, and ones from a cell centre along a cell diagonal (tied crossings: the slow path)."""
    out = []
    for i in range(m):
        q0 = free[i % len(free)]
        if i % 4 == 3:
            q0 = tree.cell_center(tree.cell_of(q0))
            step = np.zeros(6)
            step[rng.choice(6, 2, replace=False)] = rng.choice([-1, 1], 2)
            q1 = q0 + step * tree.cell_size * rng.integers(1, 3)
        else:
            q1 = q0 + rng.normal(0, 1, 6) * tree.cell_size * [0.5, 2, 6][i % 4]
        out.append((q0, q1))
    return out


def test_compiled_checkers_on_a_lazy_tree_answer_as_the_python_ones(box, rng):
    """With the compiled extension a tree's checkers are the compiled lookup's and walker's state
    twins over the tree's compiled rows; they answer as the Python checkers (made with it switched
    off), called directly and through OMPL's SpaceInformation, in the SO(2) space and the cover;
    path_is_certified (the compiled walk) as its Python form."""
    from cspace_planner import backend

    ext = backend.extension("gridcheck")
    if ext is None:
        pytest.skip("the compiled lookup is not built here")
    tree, _ = box
    Q = box_states(tree, rng, 400)
    free = Q[tree.is_free_batch(Q)]
    motions = _short_motions(tree, rng, free, 240)
    for cover in (None, 2):
        space = oa.state_space(tree, cover_turns=cover)
        si = ob.SpaceInformation(space)
        fast_valid, fast_mv = oa.validity_function(si, tree), oa.CSpaceMotionValidator(si, tree)
        with backend.compiled(False, "gridcheck"):
            slow_valid, slow_motion = oa.validity_function(si, tree), oa.CSpaceMotionValidator(si, tree).checkMotion
        assert isinstance(fast_valid, ext.Grid) and isinstance(fast_mv.checkMotion, ext.Walker)
        assert not isinstance(slow_valid, ext.Grid) and not isinstance(slow_motion, ext.Walker)
        si.setStateValidityChecker(fast_valid)
        si.setMotionValidator(fast_mv)
        si.setup()
        states = [oa.q_to_state(space, q) for q in Q]
        want = [tree.is_free(q) for q in Q]
        assert [si.isValid(s) for s in states] == [slow_valid(s) for s in states] == want
        verdicts = []
        for q0, q1 in motions:
            s0, s1 = oa.q_to_state(space, q0), oa.q_to_state(space, q1, check=False)
            verdicts.append(si.checkMotion(s0, s1))
            assert verdicts[-1] == slow_motion(s0, s1), (q0.tolist(), q1.tolist())
        assert 0 < sum(verdicts) < len(verdicts)
    paths = [np.array([q0, q1, q0]) for q0, q1 in motions[:60]]
    fast = [oa.path_is_certified(tree, p) for p in paths]
    with backend.compiled(False, "gridcheck"):
        assert [oa.path_is_certified(tree, p) for p in paths] == fast


def test_a_warm_lazy_tree_answers_ompl_without_a_python_frame(box, rng):
    """Once the rows a state or a motion reaches are computed, OMPL's isValid and checkMotion on a
    tree run no Python function (the profiler sees no call); a state in rows not computed yet calls
    back into the tree, which computes them."""
    from cspace_planner import backend

    if backend.extension("gridcheck") is None:
        pytest.skip("the compiled lookup is not built here")
    tree, _ = box
    space = oa.state_space(tree)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(oa.CSpaceValidityChecker(si, tree))
    si.setMotionValidator(oa.CSpaceMotionValidator(si, tree))
    si.setup()
    Q = box_states(tree, rng, 300)
    free = Q[tree.is_free_batch(Q)]
    motions = [  # no tied crossings (every fourth motion): those take the Python slow path
        (oa.q_to_state(space, a), oa.q_to_state(space, b, check=False))
        for i, (a, b) in enumerate(_short_motions(tree, rng, free, 160))
        if i % 4 != 3
    ]
    states = [oa.q_to_state(space, q) for q in Q]
    want = [si.isValid(s) for s in states]
    moves = [si.checkMotion(a, b) for a, b in motions]
    assert any(want) and any(moves)
    calls = []
    sys.setprofile(lambda frame, event, arg: calls.append(frame.f_code.co_name) if event == "call" else None)
    try:
        again = []
        for s in states:
            again.append(si.isValid(s))
        for a, b in motions:
            again.append(si.checkMotion(a, b))
    finally:
        sys.setprofile(None)
    assert again == want + moves
    assert calls == []
    # a state under a dense prefix no query reached: its rows are computed through the tree
    reached = {p[:3] for p in tree.rows(4)}
    cell = next(tuple(c) for c in np.argwhere(tree.dense_free).tolist() if tuple(c) not in reached)
    cold = oa.q_to_state(space, tree.cell_center(list(cell) + [0, 0, 0]))
    sys.setprofile(lambda frame, event, arg: calls.append(frame.f_code.co_name) if event == "call" else None)
    try:
        verdict = si.isValid(cold)
    finally:
        sys.setprofile(None)
    assert "_row" in calls and verdict == tree.is_free(tree.cell_center(list(cell) + [0, 0, 0]))


def test_no_motion_into_a_cell_whose_centre_collides(full, rng):
    """Short motions from free states near a shelf query's start (the gripper in the lower
    compartment): where a cell on the way has a colliding centre (the exact checker), that cell
    is not free and the motion is refused; motions between free states that are accepted are
    collision-free at 0.002 rad steps."""
    tree, exact, queries = full
    space, _, _, mv = checkers(tree)
    near = np.array(queries[0].start) + rng.normal(0, 1, size=(300, 6)) * tree.cell_size * 2
    free = near[tree.is_free_batch(near)]
    assert len(free) >= 20
    refused = 0
    for q0 in free[:30]:
        q1 = q0 + rng.normal(0, 1, 6) * tree.cell_size * 4
        cells = np.vstack(oa.cells_on_segment(tree, q0, q1))
        hit = exact.in_collision_batch(np.array([tree.cell_center(c) for c in cells]))
        verdict = mv.checkMotion(oa.q_to_state(space, q0), oa.q_to_state(space, q1))
        assert verdict == oa.segment_is_free(tree, q0, q1)
        if hit.any():
            assert not any(tree.cell_free(c) for c in cells[hit])
            assert not verdict
            refused += 1
    assert refused >= 5
    accepted = 0
    for q0, q1 in zip(free[:-1], free[1:]):
        if mv.checkMotion(oa.q_to_state(space, q0), oa.q_to_state(space, q1)):
            assert collision_free_densely(exact, np.array([q0, q1]))
            accepted += 1
    assert accepted >= 5


@pytest.mark.parametrize("planner", FAST_PLANNERS)
def test_plan_on_a_tree_is_certified_and_collision_free(box, planner):
    """Between two free states whose straight motion is not certified: an exact certified path,
    every segment of it certified by the tree, collision-free at 0.002 rad steps."""
    tree, exact = box
    assert not oa.segment_is_free(tree, BOX_START, BOX_GOAL)
    # the planners stop at their first solution: the limit only bounds a failure (on a fresh tree
    # most of the time goes to computing the rows the planner reaches)
    result = pl.plan(tree, BOX_START, BOX_GOAL, planner=planner, seed=1, time_limit=60, exact=exact)
    assert result.status == "exact" and result.certified, result.reason
    assert result.meta["components"].startswith("not checked")
    assert result.formulation == ("cover(1)" if planner in REAL_VECTOR_ONLY else "so2")
    path = result.path
    np.testing.assert_allclose(path[0], BOX_START)
    goal = np.array(BOX_GOAL)
    np.testing.assert_allclose(np.where(tree.wrap, np.mod(path[-1] - goal + PI, 2 * PI) - PI + goal, path[-1]), goal)
    assert oa.path_is_certified(tree, path, short_way=False)
    assert collision_free_densely(exact, path)


def test_simplified_and_raw_paths_keep_the_certificate(box):
    tree, exact = box
    for simplify in (False, True):
        result = pl.plan(tree, BOX_START, BOX_GOAL, seed=3, time_limit=60, simplify=simplify, exact=exact)
        assert result.status == "exact" and result.certified
        assert oa.path_is_certified(tree, result.path, short_way=False)
        assert collision_free_densely(exact, result.path)


def test_a_shelf_query_endpoint_is_attached_with_a_certified_motion(full):
    """A goal near the shelf (about 2 cm from it, not in a certified-free cell; the bundled queries'
    endpoints all lie in certified cells of the auto tree) joined to a free cell by a
    bubble-certified motion; without the exact checker it is an error."""
    tree, exact, _ = full
    goal = np.array(PRESSED_GOAL)
    assert not tree.is_free(goal) and 0.01 < exact.distance(goal) < 0.03
    with pytest.raises(PlanningError, match="not in a certified-free cell"):
        pl.plan(tree, goal, goal)
    t0 = time.perf_counter()
    att = attach(tree, exact, joint_levers(exact.chain), goal)
    assert time.perf_counter() - t0 < 30
    assert att is not None and tree.is_free(att.to) and tree.cell_free(att.cell)
    q_to = att.to
    assert collision_free_densely(exact, np.array([goal, q_to]))
    # the attachment as a plan (OMPL's RRTConnect does not end at once when start equals goal)
    result = pl.plan(tree, q_to, goal, planner="PRMstar", seed=1, time_limit=60, exact=exact)
    assert result.status == "exact" and result.meta["attached"] == ["goal"]
    assert collision_free_densely(exact, result.path)


@pytest.mark.slow
@pytest.mark.parametrize("planner", [p for p in pl.PLANNERS if p not in FAST_PLANNERS])
def test_every_other_planner_on_a_tree(box, planner):
    """As :func:`test_plan_on_a_tree_is_certified_and_collision_free`, for the planners that take
    longer on a fresh tree (10 to 60 s here). FMT and BFMT draw their samples up front and then add
    more; with seed 1 they need more than a minute of them on this box, with seed 3 less."""
    tree, exact = box
    seed, limit = (3, 120) if planner in ("FMT", "BFMT") else (1, 60)
    result = pl.plan(tree, BOX_START, BOX_GOAL, planner=planner, seed=seed, time_limit=limit, exact=exact)
    assert result.status == "exact" and result.certified, result.reason
    assert oa.path_is_certified(tree, result.path, short_way=False)
    assert collision_free_densely(exact, result.path)


def test_at_64_cells_per_joint_nothing_near_the_shelf_queries_is_free(scene):
    """At the default dense resolution the arm's wrist levels are all colliding in the shelf (the
    cells are too coarse for the gaps between the wrist and the forearm): attaching an endpoint
    finds no free cell and says so."""
    chain = load_robot(ROBOTS / "arm6.urdf")
    tree = build_cspace(chain, scene, srdf=SRDF, resolution=64)
    exact = ExactChecker(chain, scene, srdf=SRDF)
    q = next(q for q in scene.queries if q.name == "lower_left_to_upper_rolled")
    with pytest.raises(PlanningError, match="no certified-free cell nearby"):
        pl.plan(tree, q.start, q.goal, exact=exact)
