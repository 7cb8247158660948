"""The OMPL adapter and planning: checks against independent references.

References written here from the definitions, not from the adapter's code:
closed-cell coverage of a point, dense sampling of a segment, an exact slab
test of a segment against every blocked cell box, a breadth-first search over
the free cells for connectivity.
"""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from collections import deque
from itertools import product
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from ompl import base as ob

from cspace_planner import PlanningError, backend
from cspace_planner.bench import ompl as bench_ompl
from cspace_planner.engine.cmap import CSpaceMap
from cspace_planner.model.kinematics import JointKind
from cspace_planner.planning import ompl_adapter as oa
from cspace_planner.planning import planner as pl
from cspace_planner.planning.components import free_components

ROOT = Path(__file__).resolve().parents[2]
PI = math.pi


# -- synthetic maps ------------------------------------------------------------


def wall_map_2d():
    """40 x 40 over [-1, 1]^2: a wall across joint a, with a hole near b = +0.6."""
    free = np.ones((40, 40), bool)
    free[18:22, :] = False
    free[18:22, 30:34] = True
    return CSpaceMap(free, ["a", "b"], [-1, -1], [1, 1])


def wall_map_3d():
    """16^3 over [-1, 1] x [-2, 2] x [0, 0.5]: a wall across joint a with a hole."""
    free = np.ones((16, 16, 16), bool)
    free[7:9] = False
    free[7:9, 11:14, 2:5] = True
    return CSpaceMap(free, ["a", "b", "c"], [-1, -2, 0], [1, 2, 0.5])


def seam_map():
    """Joint 'th' continuous: blocked for th in about [-0.6, 0.6], so the way round is across ±π."""
    free = np.ones((64, 20), bool)
    free[26:38, :] = False
    return CSpaceMap(free, ["th", "x"], [-PI, -1], [PI, 1], wrap=[True, False])


def random_map(rng, shape, wrap, p=0.75, lower=None, upper=None):
    n = len(shape)
    wrap = np.asarray(wrap, bool)
    lo = np.where(wrap, -PI, rng.uniform(-2, 0, n)) if lower is None else np.asarray(lower, float)
    hi = np.where(wrap, PI, rng.uniform(0.5, 2, n)) if upper is None else np.asarray(upper, float)
    return CSpaceMap(rng.random(shape) < p, ["j%d" % k for k in range(n)], lo, hi, wrap=wrap)


def make_si(cmap, cover_turns=None):
    space = oa.state_space(cmap, cover_turns=cover_turns)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(oa.CSpaceValidityChecker(si, cmap))
    si.setMotionValidator(oa.CSpaceMotionValidator(si, cmap))
    si.setup()
    return space, si


# -- references ----------------------------------------------------------------


def t_of(cmap, Q):
    """Cell-unit coordinates of configurations Q ((m, n)), continuous joints mod 2π."""
    Q = np.atleast_2d(np.asarray(Q, float)).copy()
    lo, hi = cmap.lower, cmap.upper
    w = cmap.wrap
    Q[:, w] = lo[w] + np.mod(Q[:, w] - lo[w], 2 * PI)
    return (Q - lo) / (hi - lo) * np.asarray(cmap.shape)


def covered(cmap, Q, tol=1e-9):
    """(m,) bool: each configuration lies in at least one free closed cell."""
    t = t_of(cmap, Q)
    N = np.asarray(cmap.shape)
    base = np.floor(t).astype(np.int64)
    near = np.abs(t - np.round(t)) < tol
    low_side = np.where(near, np.round(t).astype(np.int64) - 1, base)
    high_side = np.where(near, np.round(t).astype(np.int64), base)
    out = np.zeros(len(t), bool)
    for choice in product((0, 1), repeat=cmap.ndim):
        idx = np.where(np.array(choice, bool), high_side, low_side)
        idx = np.where(cmap.wrap, np.mod(idx, N), idx)
        ok = np.all((idx >= 0) & (idx < N), axis=1) & np.all(np.isfinite(t), axis=1)
        lin = np.ravel_multi_index(tuple(np.clip(idx, 0, N - 1).T), cmap.shape)
        out |= ok & cmap.free.reshape(-1)[lin]
    return out


def short_delta(cmap, q0, q1):
    d = np.asarray(q1, float) - np.asarray(q0, float)
    w = cmap.wrap & (np.abs(d) > PI)
    d[w] = d[w] - np.sign(d[w]) * 2 * PI
    return d


def dense_ok(cmap, q0, q1, steps=100_001, short_way=True):
    """Dense sampling of the segment at 1e-5 steps of its parameter."""
    d = short_delta(cmap, q0, q1) if short_way else np.asarray(q1, float) - np.asarray(q0, float)
    u = np.linspace(0.0, 1.0, steps)[:, None]
    return bool(covered(cmap, np.asarray(q0, float) + u * d).all())


def exact_ok(cmap, q0, q1, short_way=True):
    """Slab test: the segment meets no open box of a blocked cell and stays within the limits.

    Exact for segments in general position (no joint at rest exactly on a cell boundary).
    """
    N = np.asarray(cmap.shape, float)
    t0 = t_of(cmap, q0)[0]
    d = (
        (short_delta(cmap, q0, q1) if short_way else np.asarray(q1, float) - np.asarray(q0, float))
        * N
        / (cmap.upper - cmap.lower)
    )
    t1 = t0 + d
    for k in range(cmap.ndim):
        if not cmap.wrap[k] and (min(t0[k], t1[k]) < -1e-12 or max(t0[k], t1[k]) > N[k] + 1e-12):
            return False
    blocked = np.argwhere(~cmap.free).astype(float)
    shifts = [(-1, 0, 1) if w else (0,) for w in cmap.wrap]
    for s in product(*shifts):
        lo_box = blocked + np.asarray(s) * N
        u_lo = np.zeros(len(blocked))
        u_hi = np.ones(len(blocked))
        for k in range(cmap.ndim):
            a, b = lo_box[:, k], lo_box[:, k] + 1
            if d[k] == 0:
                inside = (a < t0[k]) & (t0[k] < b)
                u_hi = np.where(inside, u_hi, -1.0)
            else:
                ua, ub = (a - t0[k]) / d[k], (b - t0[k]) / d[k]
                u_lo = np.maximum(u_lo, np.minimum(ua, ub))
                u_hi = np.minimum(u_hi, np.maximum(ua, ub))
        if np.any(u_hi - u_lo > 1e-12):
            return False
    return True


def bfs_components(cmap):
    """Face-connected components of free cells by breadth-first search (continuous joints wrap)."""
    free = cmap.free
    comp = -np.ones(free.shape, int)
    label = 0
    for start in zip(*np.nonzero(free)):
        if comp[start] >= 0:
            continue
        comp[start] = label
        queue = deque([start])
        while queue:
            c = queue.popleft()
            for k in range(free.ndim):
                for s in (-1, 1):
                    nb = list(c)
                    nb[k] += s
                    if cmap.wrap[k]:
                        nb[k] %= free.shape[k]
                    elif not 0 <= nb[k] < free.shape[k]:
                        continue
                    nb = tuple(nb)
                    if free[nb] and comp[nb] < 0:
                        comp[nb] = label
                        queue.append(nb)
        label += 1
    return comp


def path_dense_ok(cmap, path, frac=0.005):
    """Every segment, linearly interpolated with steps <= frac of each joint's range, in free cells."""
    rng_ = cmap.upper - cmap.lower
    for a, b in zip(path[:-1], path[1:]):
        m = int(np.ceil(np.max(np.abs(b - a) / (frac * rng_)))) + 1
        u = np.linspace(0, 1, m + 1)[:, None]
        if not covered(cmap, a + u * (b - a)).all():
            return False
    return True


# -- state spaces and conversions -------------------------------------------------


def test_state_space_types_and_roundtrip(rng):
    plain = CSpaceMap(np.ones((4, 5)), ["a", "b"], [-1, 0], [1, 2])
    sp = oa.state_space(plain)
    assert isinstance(sp, ob.RealVectorStateSpace)
    b = sp.getBounds()
    assert list(b.low) == [-1, 0] and list(b.high) == [1, 2]
    assert [sp.getDimensionName(k) for k in range(2)] == ["a", "b"]

    # a chain-like object: wrap decided from kinds; continuous joint with limits [0, 2π]
    chain = SimpleNamespace(
        joint_names=("s", "c", "p", "e"),
        kinds=(JointKind.REVOLUTE, JointKind.CONTINUOUS, JointKind.PRISMATIC, JointKind.REVOLUTE),
        lower=np.array([-1.0, 0.0, 0.0, -2.0]),
        upper=np.array([1.0, 2 * PI, 0.3, 2.0]),
    )
    sp = oa.state_space(chain)
    assert isinstance(sp, ob.CompoundStateSpace)
    subs = sp.getSubspaces()
    assert [type(s).__name__ for s in subs] == ["RealVectorStateSpace", "SO2StateSpace", "RealVectorStateSpace"]
    assert subs[2].getDimension() == 2 and subs[1].getName() == "c"
    for _ in range(50):
        q = rng.uniform(chain.lower, chain.upper)
        st = oa.q_to_state(sp, q)
        assert -PI <= st[1].value < PI
        back = oa.state_to_q(sp, st, chain)
        np.testing.assert_allclose(back, q, atol=1e-12)
    # a continuous joint that does not span one turn cannot be an SO2 axis
    bad = SimpleNamespace(
        joint_names=("c",), kinds=(JointKind.CONTINUOUS,), lower=np.array([0.0]), upper=np.array([3.0])
    )
    with pytest.raises(PlanningError, match="'c'"):
        oa.state_space(bad)


def test_cover_space_bounds():
    sp = oa.state_space(seam_map(), cover_turns=2)
    assert isinstance(sp, ob.RealVectorStateSpace)
    np.testing.assert_allclose(sp.getBounds().low, [-5 * PI, -1])
    np.testing.assert_allclose(sp.getBounds().high, [5 * PI, 1])


# -- state validity ---------------------------------------------------------------


@pytest.mark.parametrize(
    "wrap,lower0",
    [
        ((False, False), None),
        ((False, True), None),
        ((True, True), None),
        ((True, False, False), None),
        ((False, False, True, False), None),
        ((True,), 0.0),
        ((False, False, False), None),
        ((False, False, False, False), None),
        ((False,), None),
        ((False, True, False, False, True), None),
    ],
)
def test_is_valid_agrees_with_map(rng, wrap, lower0, walk):
    n = len(wrap)
    shape = tuple(int(v) for v in rng.integers(3, 12 if n > 2 else 30, n))
    lower = np.where(wrap, -PI, rng.uniform(-2, 0, n))
    if lower0 is not None:
        lower[0] = lower0
    upper = np.where(wrap, lower + 2 * PI, rng.uniform(0.5, 2, n))
    cmap = random_map(rng, shape, wrap, lower=lower, upper=upper)
    for cover in (None, 1) if any(wrap) else (None,):
        space, si = make_si(cmap, cover)
        Q = rng.uniform(lower - 0.4, upper + 0.4, size=(4000, n))
        Q[::50] = cmap.upper  # exactly on the upper limits
        Q[1::50] = cmap.lower
        edges = cmap.lower + rng.integers(0, 3, size=(80, n)) * cmap.cell_size
        Q[2::50] = edges  # on cell boundaries
        Q[3::97, 0] = np.nan
        Q[4::97, -1] = np.inf
        if cover is not None:  # values in other turns of the cover
            Q[5::7, np.asarray(wrap)] += 2 * PI
        s = si.allocState()
        chk = si.getStateValidityChecker()
        plain = oa.validity_function(si, cmap)
        for q in Q:
            oa.q_to_state(space, q, s, check=False)  # NaN and inf rows too: never valid
            stored = oa.state_to_q(space, s)
            want = cmap.is_free(stored)
            got = si.isValid(s)
            assert type(got) is bool and got == want, (q, got, want)
            assert oa.CSpaceValidityChecker.isValid(chk, s) == want  # the class method agrees
            got = plain(s)
            assert type(got) is bool and got == want


def test_validity_checker_holds_no_space_information():
    cmap = wall_map_2d()
    sp = oa.state_space(cmap)
    si = ob.SpaceInformation(sp)
    chk = oa.CSpaceValidityChecker(si, cmap)
    mv = oa.CSpaceMotionValidator(si, cmap)
    for obj in (chk, mv):
        assert not any(isinstance(v, ob.SpaceInformation) for v in vars(obj).values())


# -- motions ---------------------------------------------------------------------


@pytest.fixture(params=["compiled", "python"])
def walk(request):
    """Run a checker test once with the compiled lookup and walk (``_gridcheck``), once with the Python ones."""
    if request.param == "compiled":
        if backend.extension("gridcheck") is None:
            pytest.skip("the compiled walk is not built here")
        yield request.param
    else:
        with backend.compiled(False, "gridcheck"):
            yield request.param


def _random_segment(rng, cmap, scale):
    q0 = rng.uniform(cmap.lower, cmap.upper)
    q1 = q0 + rng.normal(0, scale, cmap.ndim) * (cmap.upper - cmap.lower)
    q1 = np.where(cmap.wrap, q1, np.clip(q1, cmap.lower - 0.05, cmap.upper + 0.05))
    return q0, q1


@pytest.mark.parametrize(
    "shape,wrap",
    [
        ((12, 10), (False, False)),
        ((14, 9), (True, False)),
        ((9, 11), (True, True)),
        ((6, 7, 5), (False, True, False)),
        ((5, 6, 4), (False, False, False)),
    ],
)
def test_motion_validator_exact(rng, shape, wrap, walk):
    cmap = random_map(rng, shape, wrap, p=0.8)
    space, si = make_si(cmap)
    s0, s1 = si.allocState(), si.allocState()
    n_valid = n_invalid = 0
    for i in range(500):
        q0, q1 = _random_segment(rng, cmap, [0.05, 0.2, 0.6][i % 3])
        if i % 7 == 0:  # whole-cell moves
            q1 = q0 + (cmap.cell_size * rng.integers(-3, 4, cmap.ndim))
        oa.q_to_state(space, q0, s0)
        oa.q_to_state(space, q1, s1)
        a, b = oa.state_to_q(space, s0), oa.state_to_q(space, s1)
        got = si.checkMotion(s0, s1)
        assert got == oa.segment_is_free(cmap, a, b)
        ref = exact_ok(cmap, a, b)
        assert got == ref, (a, b, got, ref)
        if i % 10 == 0:  # dense sampling never finds a collision the exact test missed
            assert dense_ok(cmap, a, b) or not ref
        n_valid += got
        n_invalid += not got
    assert n_valid > 50 and n_invalid > 50


@pytest.mark.parametrize("wrap", [(False, False), (True, False), (False, True, False)])
def test_grid_aligned_motions_are_conservative(rng, wrap, walk):
    """Motions between cell centres and corners tie crossings and run along faces: never accepted
    unless dense sampling accepts (the tie and face rules may reject more, never less)."""
    shape = (8, 7, 6)[: len(wrap)]
    cmap = random_map(rng, shape, wrap, p=0.8)
    space, si = make_si(cmap)
    n_ok = 0
    for _ in range(300):
        c0 = rng.integers(0, shape)
        q0 = cmap.lower + (c0 + rng.choice([0.0, 0.5], len(shape))) * cmap.cell_size
        q1 = q0 + rng.integers(-3, 4, len(shape)) * cmap.cell_size
        q1 = np.where(cmap.wrap, q1, np.clip(q1, cmap.lower, cmap.upper))
        got = si.checkMotion(oa.q_to_state(space, q0), oa.q_to_state(space, q1))
        assert got == oa.segment_is_free(cmap, q0, q1)
        if got:
            assert dense_ok(cmap, q0, q1, steps=20_001)
        n_ok += got
    assert n_ok > 20


@pytest.mark.parametrize("shape,wrap", [((12, 10), (False, True)), ((6, 7, 5), (False, True, False))])
def test_path_certificate_is_the_motion_validators(rng, shape, wrap, walk):
    """path_is_certified (plan's certificate of the paths it returns and simplifies) accepts a
    path iff every segment passes the numpy traversal (segment_is_free), and in general
    position iff every segment passes the slab test, with the compiled walk and without."""
    cmap = random_map(rng, shape, wrap, p=0.85)
    counts = {True: 0, False: 0}
    for i in range(300):
        aligned = i % 5 == 0  # cell centres and corners: ties and motions along faces
        q = rng.uniform(cmap.lower, cmap.upper)
        if aligned:
            q = cmap.lower + (rng.integers(0, shape) + rng.choice([0.0, 0.5], len(shape))) * cmap.cell_size
        pts = [q]
        for _ in range(rng.integers(1, 5)):
            while True:  # general position: strictly inside the limits of the bounded joints
                step = (
                    rng.integers(-2, 3, len(shape)) * cmap.cell_size
                    if aligned
                    else rng.normal(0, 0.06, len(shape)) * (cmap.upper - cmap.lower)
                )
                nxt = pts[-1] + step
                if aligned or np.all(cmap.wrap | ((nxt > cmap.lower) & (nxt < cmap.upper))):
                    break
            pts.append(nxt)
        path = np.where(cmap.wrap, np.array(pts), np.clip(np.array(pts), cmap.lower, cmap.upper))
        got = oa.path_is_certified(cmap, path)
        assert got == all(oa.segment_is_free(cmap, a, b) for a, b in zip(path[:-1], path[1:]))
        if not aligned:
            assert got == all(exact_ok(cmap, a, b) for a, b in zip(path[:-1], path[1:]))
        counts[got] += 1
    assert counts[True] > 30 and counts[False] > 30


def test_corner_clips_are_rejected(walk):
    free = np.ones((4, 4), bool)
    free[2, 1] = False  # the box [2, 3] x [1, 2]
    cmap = CSpaceMap(free, ["x", "y"], [0, 0], [4, 4])
    space, si = make_si(cmap)

    def check(q0, q1):
        return si.checkMotion(oa.q_to_state(space, q0), oa.q_to_state(space, q1))

    # passes 1e-4 below the corner (2, 2): enters the blocked box; dense sampling sees it
    q0, q1 = [1.5, 1.5 - 1e-4], [2.5, 2.5 - 1e-4]
    assert not dense_ok(cmap, q0, q1) and not exact_ok(cmap, q0, q1)
    assert not check(q0, q1)
    # 1e-9 below: too thin for sampling at 1e-5 steps, still inside the box: rejected
    q0, q1 = [1.5, 1.5 - 1e-9], [2.5, 2.5 - 1e-9]
    assert dense_ok(cmap, q0, q1) and not exact_ok(cmap, q0, q1)
    assert not check(q0, q1)
    assert [tuple(c) for c in oa.cells_on_segment(cmap, q0, q1)[0]] == [(1, 1), (2, 1), (2, 2)]
    # just above the corner: never enters the blocked box
    q0, q1 = [1.5, 1.5 + 1e-9], [2.5, 2.5 + 1e-9]
    assert exact_ok(cmap, q0, q1) and check(q0, q1)
    # exactly through the corner: the two side cells count too (conservative), so rejected
    assert not check([1.5, 1.5], [2.5, 2.5])
    assert {tuple(c) for c in oa.cells_on_segment(cmap, [1.5, 1.5], [2.5, 2.5])[0]} == {(1, 1), (1, 2), (2, 1), (2, 2)}


def test_motions_on_cell_boundaries_and_limits(walk):
    free = np.ones((4, 4), bool)
    free[1, 1] = False  # below the line y = 2 at x in [1, 2]
    cmap = CSpaceMap(free, ["x", "y"], [0, 0], [4, 4])
    space, si = make_si(cmap)

    def check(q0, q1):
        return si.checkMotion(oa.q_to_state(space, q0, check=False), oa.q_to_state(space, q1, check=False))

    # along the face y = 2: every point is in a free closed cell of row 2
    assert check([0.5, 2.0], [3.5, 2.0])
    assert len(oa.cells_on_segment(cmap, [0.5, 2.0], [3.5, 2.0])) == 2  # two ways to place it
    assert not check([0.5, 1.5], [3.5, 1.5])  # through the blocked cell
    # along the upper limit x = 4 (the last column) and at rest on it
    assert check([4.0, 0.5], [4.0, 3.5])
    assert check([4.0, 0.5], [4.0, 0.5])
    assert not check([3.9, 0.5], [4.1, 0.5])  # leaves the limits
    # within one cell, and a zero-length motion in a blocked cell
    assert check([0.2, 0.2], [0.8, 0.9])
    assert not check([1.5, 1.5], [1.5, 1.5])
    # NaN never passes
    assert not check([0.5, float("nan")], [0.5, 0.5])


def test_motion_across_the_seam_goes_the_short_way(walk):
    cmap = seam_map()
    space, si = make_si(cmap)
    # from th = 3.0 to th = -3.0: the short way crosses ±π (free), the long way crosses 0 (blocked)
    a, b = oa.q_to_state(space, [3.0, 0.0]), oa.q_to_state(space, [-3.0, 0.0])
    assert si.checkMotion(a, b)
    assert oa.segment_is_free(cmap, [3.0, 0.0], [-3.0, 0.0])
    assert not oa.segment_is_free(cmap, [3.0, 0.0], [-3.0, 0.0], short_way=False)
    # the cover space interpolates linearly: the same values mean the long way round
    space_c, si_c = make_si(cmap, cover_turns=1)
    assert not si_c.checkMotion(oa.q_to_state(space_c, [3.0, 0.0]), oa.q_to_state(space_c, [-3.0, 0.0]))
    assert si_c.checkMotion(oa.q_to_state(space_c, [3.0, 0.0]), oa.q_to_state(space_c, [2 * PI - 3.0, 0.0]))


def test_cells_on_segment_matches_slab_reference(rng):
    for shape, wrap in [((7, 9), (False, True)), ((5, 4, 6), (True, False, False))]:
        cmap = random_map(rng, shape, wrap)
        N = np.asarray(shape)
        all_cells = np.argwhere(np.ones(shape, bool))
        for _ in range(150):
            q0, q1 = _random_segment(rng, cmap, 0.3)
            q1 = np.where(cmap.wrap, q1, np.clip(q1, cmap.lower, cmap.upper))
            (cells,) = oa.cells_on_segment(cmap, q0, q1)
            t0 = t_of(cmap, q0)[0]
            d = short_delta(cmap, q0, q1) * N / (cmap.upper - cmap.lower)
            want = set()
            for s in product(*[(-1, 0, 1) if w else (0,) for w in wrap]):
                box = all_cells + np.asarray(s) * N
                u_lo, u_hi = np.zeros(len(box)), np.ones(len(box))
                for k in range(len(shape)):
                    ua, ub = (box[:, k] - t0[k]) / d[k], (box[:, k] + 1 - t0[k]) / d[k]
                    u_lo = np.maximum(u_lo, np.minimum(ua, ub))
                    u_hi = np.minimum(u_hi, np.maximum(ua, ub))
                want |= {tuple(c) for c in all_cells[u_hi - u_lo > 1e-12]}
            assert {tuple(c) for c in cells} == want


# -- connectivity --------------------------------------------------------------------


def test_components_match_bfs(rng):
    for shape, wrap in [((15, 12), (False, False)), ((14, 10), (True, False)), ((8, 7, 6), (True, False, True))]:
        cmap = random_map(rng, shape, wrap, p=0.55)
        comp = free_components(cmap)
        got = np.where(cmap.free, comp.merged[comp.labels], -1)
        ref = bfs_components(cmap)
        # the same partition of the free cells
        pairs = {(a, b) for a, b in zip(got[cmap.free].tolist(), ref[cmap.free].tolist())}
        assert len({a for a, _ in pairs}) == len(pairs) == len({b for _, b in pairs})


def test_infeasible_is_decided_without_ompl_and_labelled():
    free = np.ones((128, 128, 128), bool)
    free[60:64] = False  # a wall with no hole
    cmap = CSpaceMap(free, ["a", "b", "c"], [-1, -1, -1], [1, 1, 1])
    res = pl.plan(cmap, [-0.5, 0, 0], [0.5, 0, 0], time_limit=30)
    # decided from the components of the free cells: OMPL is not run (no solve time, no formulation)
    assert res.formulation == "none" and res.solve_time_s == 0.0 and res.simplify_time_s == 0.0
    assert res.status == "infeasible" and res.path.shape == (0, 3) and not res.certified
    assert "no certified path at this resolution" in res.reason
    # the seam joins what the cut grid separates: this one is feasible across ±π
    cmap = seam_map()
    assert pl.plan(cmap, [-1.0, 0.0], [1.0, 0.0], seed=1).status == "exact"


# -- start / goal / planner names --------------------------------------------------


def test_start_goal_errors():
    cmap = wall_map_2d()
    ok = [-0.5, -0.8]
    with pytest.raises(PlanningError, match="start has 3 values"):
        pl.plan(cmap, [0, 0, 0], ok)
    with pytest.raises(PlanningError, match="goal: joint 'b' = 1.5 is outside its limits"):
        pl.plan(cmap, ok, [0.5, 1.5])
    with pytest.raises(PlanningError, match=r"start .* is not in a certified-free cell \(cell \(20, 5\)\)"):
        pl.plan(cmap, [0.01, -0.72], ok)
    with pytest.raises(PlanningError, match="goal: joint 'a' = nan is not finite"):
        pl.plan(cmap, ok, [float("nan"), 0.0])
    with pytest.raises(PlanningError, match="unknown planner 'RRTfoo'; available: PRM, PRMstar"):
        pl.plan(cmap, ok, [0.5, 0.8], planner="RRTfoo")
    # continuous joints have no limits: any finite value is accepted
    res = pl.plan(seam_map(), [-1.0 + 4 * PI, 0.0], [1.0, 0.0], seed=2)
    assert res.status == "exact" and res.path[0, 0] == -1.0 + 4 * PI


def test_planner_names_case_insensitive():
    assert pl.planner_name("rrtconnect") == "RRTConnect"
    assert pl.planner_name(" bitSTAR ") == "BITstar"
    assert set(pl.PLANNERS) == {
        "PRM",
        "PRMstar",
        "RRT",
        "RRTConnect",
        "RRTstar",
        "InformedRRTstar",
        "SORRTstar",
        "AORRTC",
        "BITstar",
        "FMT",
        "BFMT",
        "KPIECE1",
        "BKPIECE1",
        "LBKPIECE1",
    }


# -- planning ------------------------------------------------------------------------


def _check_result(cmap, res, start, goal):
    assert res.status == "exact", (res.planner, res.status, res.reason)
    assert res.certified
    path = res.path
    assert path.ndim == 2 and path.shape[1] == cmap.ndim and len(path) >= 2
    np.testing.assert_array_equal(path[0], start)
    end = path[-1].copy()
    w = cmap.wrap
    end[w] = goal[w] + np.round((end[w] - goal[w]) / (2 * PI)) * 2 * PI
    np.testing.assert_allclose(path[-1], end, atol=1e-9)
    np.testing.assert_allclose(path[-1][~w], np.asarray(goal)[~w], atol=1e-9)
    assert np.all(np.abs(np.diff(path[:, w], axis=0)) < PI)
    assert path_dense_ok(cmap, path)
    for a, b in zip(path[:-1], path[1:]):
        assert exact_ok(cmap, a, b, short_way=False)


@pytest.mark.parametrize("planner", pl.PLANNERS)
def test_every_planner_2d_3d_and_seam(planner):
    cases = [
        (wall_map_2d(), np.array([-0.5, -0.8]), np.array([0.5, 0.8])),
        (wall_map_3d(), np.array([-0.6, -1.5, 0.1]), np.array([0.6, 1.5, 0.4])),
        (seam_map(), np.array([-1.0, 0.2]), np.array([1.0, -0.3])),
    ]
    for cmap, start, goal in cases:
        res = pl.plan(cmap, start, goal, planner=planner.lower(), seed=7, time_limit=20)
        assert res.planner == planner
        _check_result(cmap, res, start, goal)
    # the seam case must go round through ±π (th passes below -π), not through th = 0
    assert res.path[:, 0].min() < -PI
    assert res.formulation == (
        "cover(1)" if planner in {"InformedRRTstar", "SORRTstar", "BITstar", "AORRTC"} else "so2"
    )


def test_simplify_and_improve_keep_the_certificate():
    cmap = wall_map_2d()
    start, goal = np.array([-0.5, -0.8]), np.array([0.5, 0.8])
    raw = pl.plan(cmap, start, goal, planner="RRT", seed=3, simplify=False)
    simp = pl.plan(cmap, start, goal, planner="RRT", seed=3, simplify=True)
    for res in (raw, simp):
        _check_result(cmap, res, start, goal)
    length = lambda p: float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))  # noqa: E731
    assert length(simp.path) <= length(raw.path) + 1e-9
    res = pl.plan(cmap, start, goal, planner="RRTstar", seed=3, time_limit=0.5, improve=True)
    _check_result(cmap, res, start, goal)
    assert res.solve_time_s > 0.4  # an anytime planner used its budget
    res = pl.plan(cmap, start, goal, planner="RRTstar", seed=3, time_limit=5.0)
    assert res.solve_time_s < 1.0  # and stops at the first solution by default


def test_seed_makes_runs_repeatable():
    cmap = wall_map_3d()
    args = (cmap, [-0.6, -1.5, 0.1], [0.6, 1.5, 0.4])
    a = pl.plan(*args, planner="RRT", seed=11, simplify=False)
    b = pl.plan(*args, planner="RRT", seed=11, simplify=False)
    c = pl.plan(*args, planner="RRT", seed=12, simplify=False)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.path.shape != c.path.shape or not np.array_equal(a.path, c.path)


def _helix_map(turns, n_th=12, per_turn=4):
    """Continuous joint th x joint x: free cells form a helix that winds ``turns`` times."""
    n_x = turns * per_turn + 1
    free = np.zeros((n_th, n_x), bool)
    for i in range(turns * n_th + 1):
        j = min(n_x - 1, (i * per_turn) // n_th)
        free[i % n_th, j] = True
        free[i % n_th, min(n_x - 1, j + 1)] = True
    return CSpaceMap(free, ["th", "x"], [-PI, 0], [PI, 1], wrap=[True, False])


def test_cover_turns_follow_the_winding():
    cmap = _helix_map(2)
    cell = cmap.cell_size
    start = cmap.cell_center((0, 0))
    goal = cmap.cell_center((0, cmap.shape[1] - 1))
    assert cmap.is_free(start) and cmap.is_free(goal)
    res = pl.plan(cmap, start, goal, planner="BITstar", seed=1, time_limit=20)
    assert res.formulation == "cover(2)"
    _check_result(cmap, res, start, goal)
    assert abs(res.path[-1, 0] - res.path[0, 0]) > 2 * PI - cell[0]  # it wound round at least once
    deep = _helix_map(4)
    goal = deep.cell_center((0, deep.shape[1] - 1))
    with pytest.raises(PlanningError, match="BITstar needs a RealVector space"):
        pl.plan(deep, deep.cell_center((0, 0)), goal, planner="BITstar")


def test_cover_without_seam_crossings():
    """A continuous joint whose free cells never reach ±π: the cover still plans (in turn 0)."""
    free = np.zeros((32, 10), bool)
    free[4:28, :] = True
    cmap = CSpaceMap(free, ["th", "x"], [-PI, -1], [PI, 1], wrap=[True, False])
    res = pl.plan(cmap, [-2.0, -0.5], [2.0, 0.5], planner="InformedRRTstar", seed=4)
    assert res.formulation == "cover(1)"
    _check_result(cmap, res, np.array([-2.0, -0.5]), np.array([2.0, 0.5]))
    assert res.path[:, 0].min() >= -PI and res.path[:, 0].max() <= PI


def test_no_nanobind_leak_at_exit():
    code = textwrap.dedent("""
        import numpy as np
        from cspace_planner.engine.cmap import CSpaceMap
        from cspace_planner.planning import planner as planning, ompl_adapter
        from ompl import base as ob
        free = np.ones((20, 20), bool); free[9:11, :15] = False
        m = CSpaceMap(free, ["a", "b"], [-1, -1], [1, 1])
        for p in ("RRTConnect", "PRM", "KPIECE1", "BITstar"):
            r = planning.plan(m, [-0.5, -0.5], [0.5, -0.5], planner=p, seed=1)
            assert r.status == "exact", r
        w = CSpaceMap(free, ["a", "b"], [-3.141592653589793, -1], [3.141592653589793, 1], wrap=[True, False])
        for p in ("RRTConnect", "LBKPIECE1", "InformedRRTstar"):
            assert planning.plan(w, [-1.5, -0.5], [1.5, -0.5], planner=p, seed=1).status == "exact"
        def f():
            sp = ompl_adapter.state_space(w)
            si = ob.SpaceInformation(sp)
            si.setStateValidityChecker(ompl_adapter.CSpaceValidityChecker(si, w))
            si.setMotionValidator(ompl_adapter.CSpaceMotionValidator(si, w))
            si.setup()
            return si.isValid(ompl_adapter.q_to_state(sp, [0.0, 0.0]))
        f()
        print("done")
    """)
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=str(ROOT),
        env={**__import__("os").environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 0, proc.stderr
    assert "done" in proc.stdout
    assert "leaked" not in proc.stderr, proc.stderr


# -- benchmarks (smoke: the numbers exist and are sane) ------------------------------


def test_bench_functions_return_numbers():
    cmap = wall_map_2d()
    r = bench_ompl.bench_validity(
        cmap, n_calls=20_000, validity_fn=cmap.is_free, n_calls_fn=2000, repeats=2, n_states=200
    )
    for key in ("floor_us", "cspace_us", "plain_us", "fn_us", "ratio", "cpp_ratio_net", "cpp_plain_ratio_net"):
        assert np.isfinite(r[key]) and r[key] > 0
    assert r["cspace_us"] < r["fn_us"]
    m = bench_ompl.bench_motion(cmap, n_calls=2000, repeats=2, n_pairs=50)
    assert 0 < m["cells_0.3_us"] and m["cells_0.3_cells"] < m["random_cells"]


# -- non-finite input -------------------------------------------------------------------

NONFINITE = (float("nan"), float("inf"), -float("inf"))


@pytest.mark.parametrize("bad", NONFINITE)
def test_non_finite_joint_values_are_refused_naming_the_joint(bad):
    cmap = seam_map()  # joints th (continuous) and x
    space = oa.state_space(cmap)
    for k, name in enumerate(cmap.joint_names):
        q = [0.5, 0.2]
        q[k] = bad
        pattern = "joint '%s' = %r is not finite" % (name, bad)
        with pytest.raises(PlanningError, match=pattern):
            oa.q_to_state(space, q)
        with pytest.raises(PlanningError, match="motion start: " + pattern):
            oa.segment_is_free(cmap, q, [0.5, 0.2])
        with pytest.raises(PlanningError, match="motion end: " + pattern):
            oa.cells_on_segment(cmap, [0.5, 0.2], q)
        with pytest.raises(PlanningError, match="path row 1: " + pattern):
            oa.path_is_certified(cmap, [[0.5, 0.2], q, [0.5, 0.2]])
        with pytest.raises(PlanningError, match="start: " + pattern):
            pl.check_state(cmap, q, "start")
        with pytest.raises(PlanningError, match="goal: " + pattern):
            pl.check_limits(cmap, q, "goal")
    # a continuous joint's value must still resolve a cell (beyond 1e6 rad it does not)
    with pytest.raises(PlanningError, match=r"continuous joint 'th' = 1e\+07 is beyond \+-1e\+06 rad"):
        pl.plan(cmap, [1e7, 0.0], [1.0, 0.0])


def test_states_holding_nan_or_inf_are_invalid_through_ompl(walk):
    """States written with NaN/inf by other code (the checkers never see them from plan()):
    not valid, no motion to or from them valid, on RealVector and compound (SO2) spaces,
    through OMPL's si.isValid / si.checkMotion and the checkers called directly."""
    _nonfinite_states_are_invalid(walk)


def _nonfinite_states_are_invalid(walk):
    for cmap in (wall_map_2d(), seam_map()):
        space, si = make_si(cmap)
        good = oa.q_to_state(space, cmap.cell_center(tuple(np.argwhere(cmap.free)[0])))
        assert si.isValid(good)
        checker = oa.CSpaceValidityChecker(si, cmap)
        motion = oa.CSpaceMotionValidator(si, cmap)
        for k in range(cmap.ndim):
            for bad in NONFINITE + (1e308, -1e308):
                q = list(oa.state_to_q(space, good))
                q[k] = bad
                s = oa.q_to_state(space, q, check=False)
                want = bool(cmap.wrap[k] and math.isfinite(bad) and cmap.is_free(q))  # 1e308 mod 2 pi is a value
                assert si.isValid(s) is want and checker.isValid(s) is want, (q, walk)
                if not want:  # a motion to or from a state that is not valid is never certified
                    assert si.checkMotion(good, s) is False and motion.checkMotion(s, good) is False


def test_compiled_lookups_refuse_non_finite_grids():
    """The compiled Grid and Walker take only finite limits with a finite cell width (an
    infinite upper limit gave every configuration cell 0), and the Python views say which joint."""
    if backend.extension("gridcheck") is None:
        pytest.skip("the compiled lookup is not built here")
    table = bytes([1] * 4)
    for lo, hi in ((math.nan, 1.0), (0.0, math.inf), (-math.inf, 0.0), (-1e308, 1e308), (1.0, 1.0)):
        with pytest.raises(ValueError, match="finite limits"):
            backend.extension("gridcheck").Grid([lo], [hi], [4], [False], table)
        with pytest.raises(ValueError, match="finite limits"):
            backend.extension("gridcheck").Walker([lo], [hi], [4], [False], table, True, 1e-12, 1000)
    g = backend.extension("gridcheck").Grid([0.0], [1.0], [4], [False], table)
    assert g(0.5) is True and g(math.nan) is False and g(math.inf) is False and g(1e308) is False
    duck = SimpleNamespace(
        free=np.ones((4, 4), bool),
        joint_names=("a", "b"),
        lower=np.array([0.0, 0.0]),
        upper=np.array([1.0, math.inf]),
        wrap=np.zeros(2, bool),
        meta={},
    )
    with pytest.raises(PlanningError, match="map joint 'b': limits"):
        oa.segment_is_free(duck, [0.1, 0.1], [0.2, 0.2])
