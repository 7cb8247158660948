"""The compiled cell lookup and the pure-Python validity checker agree with CSpaceMap.is_free."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from conftest import in_ci

import cspace_planner.planning.ompl_adapter as oa
from cspace_planner import backend
from cspace_planner.engine.cmap import CSpaceMap


def maps(rng):
    yield CSpaceMap(rng.random((40, 30)) > 0.4, ["a", "b"], [-1.0, 0.2], [2.0, 0.9])
    yield CSpaceMap(
        rng.random((16, 12, 20)) > 0.4,
        ["a", "b", "c"],
        [-math.pi, -2.0, -math.pi],
        [math.pi, 2.5, math.pi],
        wrap=[False, False, True],
    )
    yield CSpaceMap(
        rng.random((9, 8, 7, 6)) > 0.4,
        ["a", "b", "c", "d"],
        [-1.0, -1.0, 0.0, -math.pi],
        [1.0, 1.5, 0.25, math.pi],
        wrap=[False, False, False, True],
    )
    yield CSpaceMap(rng.random(23) > 0.4, ["a"], [-1.0], [2.0])
    yield CSpaceMap(
        rng.random((5, 4, 6, 3, 5)) > 0.3,
        ["a", "b", "c", "d", "e"],
        [-1.0, -1.0, 0.0, -math.pi, -2.0],
        [1.0, 1.5, 0.25, math.pi, 2.0],
        wrap=[False, False, False, True, False],
    )
    # continuous joints alone: one SO2 axis over [0, 2 pi) (values taken mod 2 pi), two over [-pi, pi)
    yield CSpaceMap(rng.random(29) > 0.4, ["th"], [0.0], [2 * math.pi], wrap=[True])
    yield CSpaceMap(
        rng.random((13, 11)) > 0.4, ["th", "ph"], [-math.pi, -math.pi], [math.pi, math.pi], wrap=[True, True]
    )
    # six joints, two of them continuous
    yield CSpaceMap(
        rng.random((3, 4, 3, 5, 4, 3)) > 0.25,
        ["a", "b", "c", "d", "e", "f"],
        [-1.0, -math.pi, 0.0, -0.5, 0.0, -2.0],
        [1.0, math.pi, 0.25, 0.5, 2 * math.pi, 2.0],
        wrap=[False, True, False, False, True, False],
    )


N_MAPS = 8  # maps() yields 1 to 6 joints, with and without continuous joints


def states(cmap, rng, m=3000):
    span = cmap.upper - cmap.lower
    Q = rng.uniform(cmap.lower - 0.2 * span, cmap.upper + 0.2 * span, size=(m, cmap.ndim))
    edges = [cmap.lower.copy(), cmap.upper.copy(), cmap.lower + cmap.cell_size * 3]
    bad = np.repeat(cmap.lower[None, :] + 0.5 * cmap.cell_size, 3 * cmap.ndim, axis=0)
    for k in range(cmap.ndim):  # NaN, inf and -inf in each joint
        bad[3 * k : 3 * k + 3, k] = (np.nan, np.inf, -np.inf)
    return np.vstack([Q, edges, bad])


def verdicts(cmap, Q):
    space = oa.state_space(cmap)
    from ompl import base as ob

    si = ob.SpaceInformation(space)
    fn = oa.validity_function(si, cmap)
    out = []
    for q in Q:
        s = oa.q_to_state(space, q, check=False)
        out.append(fn(s))
    return np.array(out), [oa.state_to_q(space, oa.q_to_state(space, q, check=False)) for q in Q]


@pytest.mark.parametrize("compiled", [True, False])
def test_validity_matches_is_free(compiled, rng):
    if compiled and backend.extension("gridcheck") is None:
        if in_ci() or os.environ.get("CSPACE_REQUIRE_COMPILED"):
            pytest.fail("the compiled lookup cspace_planner._gridcheck was not built")
        pytest.skip("the compiled lookup is not built here")
    for cmap in maps(rng):
        Q = states(cmap, rng)
        with backend.compiled(compiled, "gridcheck"):
            got, stored = verdicts(cmap, Q)
        # states as OMPL stores them (SO2 values wrapped into [-pi, pi)) decide the reference
        want = np.array([cmap.is_free(q) for q in stored])
        assert np.array_equal(got, want)


def test_compiled_grid_rejects_bad_input():
    if backend.extension("gridcheck") is None:
        pytest.skip("the compiled lookup is not built here")
    g = backend.extension("gridcheck").Grid([0.0, 0.0], [1.0, 1.0], [2, 2], [False, False], bytes([1, 0, 0, 1]))
    assert g(0.25, 0.25) is True and g(0.75, 0.25) is False and g(1.0, 1.0) is True
    assert g(float("nan"), 0.5) is False and g(-0.01, 0.5) is False
    with pytest.raises(TypeError):
        g(0.5)
    with pytest.raises(ValueError):
        backend.extension("gridcheck").Grid([0.0], [1.0], [3], [False], bytes(2))


def _motion_checkers(cmap, cover_turns):
    """checkMotion of the same map and space, compiled walk and Python walk."""
    from ompl import base as ob

    space = oa.state_space(cmap, cover_turns=cover_turns)
    si = ob.SpaceInformation(space)
    compiled = oa.CSpaceMotionValidator(si, cmap).checkMotion
    with backend.compiled(False, "gridcheck"):
        python = oa.CSpaceMotionValidator(si, cmap).checkMotion
    return space, si, compiled, python


@pytest.mark.parametrize("cover_turns", [None, 1])
def test_compiled_walk_matches_python_walk(cover_turns, rng):
    """Random, grid-aligned (tied), long, out-of-limit and non-finite motions: same verdicts,
    and both equal to the numpy traversal ``segment_is_free``."""
    if backend.extension("gridcheck") is None:
        if in_ci() or os.environ.get("CSPACE_REQUIRE_COMPILED"):
            pytest.fail("the compiled walk cspace_planner._gridcheck.Walker was not built")
        pytest.skip("the compiled walk is not built here")
    n_free = n_blocked = 0
    n_maps = 0
    for cmap in maps(rng):
        n_maps += 1
        cmap = CSpaceMap(
            np.where(rng.random(cmap.shape) < 0.9, True, cmap.free),
            cmap.joint_names,
            cmap.lower,
            cmap.upper,
            wrap=cmap.wrap,
        )
        space, si, compiled, python = _motion_checkers(cmap, cover_turns)
        span = cmap.upper - cmap.lower
        for i in range(1500):
            q0 = rng.uniform(cmap.lower - 0.05 * span, cmap.upper + 0.05 * span)
            kind = i % 5
            if kind == 0:  # short random motion
                q1 = q0 + rng.normal(0, 0.1, cmap.ndim) * span
            elif kind == 1:  # cell-aligned: ties and motions along faces
                c = rng.integers(0, cmap.shape)
                q0 = cmap.lower + (c + rng.choice([0.0, 0.5], cmap.ndim)) * cmap.cell_size
                q1 = q0 + rng.integers(-3, 4, cmap.ndim) * cmap.cell_size
            elif kind == 2:  # long motion, some joints at rest
                q1 = np.where(rng.random(cmap.ndim) < 0.3, q0, rng.uniform(cmap.lower, cmap.upper))
            elif kind == 3:  # many turns of a continuous joint (the cover space's long way)
                q1 = q0 + np.where(cmap.wrap, rng.uniform(-30, 30, cmap.ndim), 0.0)
            else:  # non-finite or far outside
                q1 = q0.copy()
                q1[rng.integers(cmap.ndim)] = rng.choice([np.nan, np.inf, -1e300, 1e17])
            s0, s1 = oa.q_to_state(space, q0), oa.q_to_state(space, q1, check=False)
            a, b = oa.state_to_q(space, s0), oa.state_to_q(space, s1)
            got = compiled(s0, s1)
            assert got == python(s0, s1), (a, b)
            if np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.abs(np.r_[a, b]).max() < 1e6:
                assert got == oa.segment_is_free(cmap, a, b, short_way=cover_turns is None), (a, b)
            n_free += got
            n_blocked += not got
    assert n_maps == N_MAPS and n_free > 500 and n_blocked > 500


def test_compiled_walk_defers_ties_and_rejects_bad_input():
    if backend.extension("gridcheck") is None:
        pytest.skip("the compiled walk is not built here")
    w = backend.extension("gridcheck").Walker(
        [0.0, 0.0], [4.0, 4.0], [4, 4], [False, False], bytes([1] * 16), False, 1e-12, 100
    )
    assert w(0.5, 0.5, 3.5, 0.7) is True
    assert w(1.5, 1.5, 2.5, 2.5) is None  # through a corner: the exact slow path decides
    assert w(0.5, 2.0, 3.5, 2.0) is None  # at rest on a face
    assert w(3.9, 0.5, 4.1, 0.5) is False  # leaves the limits
    assert w(0.5, float("nan"), 0.5, 0.5) is False
    w = backend.extension("gridcheck").Walker([0.0], [4.0], [4], [False], bytes([1, 1, 0, 1]), False, 1e-12, 100)
    assert w(0.5, 1.9) is True and w(0.5, 2.1) is False and w(3.5, 2.9) is False
    with pytest.raises(TypeError):
        w(0.5)


def test_state_twins_read_states_and_hand_the_slow_path_back():
    """The twins OMPL calls on RealVector spaces read ``state[k]`` themselves (any sequence
    here); the walker's twin returns the fallback's verdict where the walk leaves the motion."""
    if backend.extension("gridcheck") is None:
        pytest.skip("the compiled walk is not built here")
    g = backend.extension("gridcheck").Grid([0.0, 0.0], [1.0, 1.0], [2, 2], [False, False], bytes([1, 0, 0, 1]))
    gs = g.on_states()
    del g  # the twin keeps the packed table alive
    assert gs([0.25, 0.25]) is True and gs([0.75, 0.25]) is False and gs([float("nan"), 0.5]) is False
    with pytest.raises(TypeError):
        gs(0.25, 0.25)  # joint values, not a state
    with pytest.raises(IndexError):
        gs([0.25])  # a state with too few values
    w = backend.extension("gridcheck").Walker(
        [0.0, 0.0], [4.0, 4.0], [4, 4], [False, False], bytes([1] * 16), False, 1e-12, 100
    )
    calls = []

    def slow(s1, s2):
        calls.append((list(s1), list(s2)))
        return "slow"

    ws = w.on_states(slow)
    assert ws([0.5, 0.5], [3.5, 0.7]) is True and ws([3.9, 0.5], [4.1, 0.5]) is False and not calls
    assert ws([1.5, 1.5], [2.5, 2.5]) == "slow"  # through a corner
    assert calls == [([1.5, 1.5], [2.5, 2.5])]
    with pytest.raises(TypeError):
        ws([0.5, 0.5])
    with pytest.raises(TypeError):
        w.on_states(42)
    with pytest.raises(TypeError):
        w.on_states(slow, (1, 2))  # a reader is (serialize, capsule, buffer)
    with pytest.raises(ValueError):
        w.on_states(slow, (print, None, bytearray(8)))  # room for one double, not two
    buf = bytearray(16)
    held = w.on_states(slow, (print, None, buf))
    with pytest.raises(BufferError):
        buf.extend(b"x")  # the twin reads this buffer: it cannot move while the twin lives
    del held
    buf.extend(b"x")


def test_state_twins_read_compound_states_through_serialize(rng):
    """On compound spaces (SO2 joints) the twins read a state with one ``serialize`` call into
    a buffer: the verdicts of CSpaceMap.is_free on the values the state holds."""
    if backend.extension("gridcheck") is None:
        pytest.skip("the compiled walk is not built here")
    from ompl import base as ob

    cmap = list(maps(rng))[1]  # a continuous third joint: a compound state
    space = oa.state_space(cmap)
    assert oa.state_slots(space)[0].component is not None
    twin = oa.validity_function(ob.SpaceInformation(space), cmap)
    # the compiled lookup itself, reading the state (else serialize() no longer behaves as expected)
    assert isinstance(twin, backend.extension("gridcheck").Grid)
    for q in states(cmap, rng, 500):
        s = oa.q_to_state(space, q, check=False)
        assert twin(s) is cmap.is_free(oa.state_to_q(space, s))


@pytest.mark.parametrize("compiled", [True, False])
def test_checkers_without_state_serialisation(compiled, rng, monkeypatch):
    """Where the wheel's ``serialize`` does not behave as expected the checkers read compound
    states joint by joint (a Python reader in front of the compiled objects, or the Python
    checkers): the same verdicts."""
    if compiled and backend.extension("gridcheck") is None:
        pytest.skip("the compiled lookup is not built here")
    from ompl import base as ob

    monkeypatch.setattr(oa, "state_serializer", lambda space, slots: None)  # a wheel whose serialize() differs
    cmap = list(maps(rng))[1]  # a continuous third joint: a compound state
    space = oa.state_space(cmap)
    si = ob.SpaceInformation(space)
    with backend.compiled(compiled, "gridcheck"):
        is_valid = oa.validity_function(si, cmap)
        check_motion = oa.CSpaceMotionValidator(si, cmap).checkMotion
    if compiled:  # a Python function in front of the compiled objects, not their state twins
        assert not isinstance(is_valid, backend.extension("gridcheck").Grid)
    Q = states(cmap, rng, 400)
    for q0, q1 in zip(Q[:-1], Q[1:]):
        with np.errstate(invalid="ignore"):  # inf - inf in the rows holding inf
            q1 = q0 + 0.1 * (q1 - q0)
        s0, s1 = oa.q_to_state(space, q0, check=False), oa.q_to_state(space, q1, check=False)
        a, b = oa.state_to_q(space, s0), oa.state_to_q(space, s1)
        assert is_valid(s0) is cmap.is_free(a)
        if np.all(np.isfinite(np.r_[a, b])):
            assert check_motion(s0, s1) == oa.segment_is_free(cmap, a, b), (a, b)
        else:  # NaN or inf in a state: no motion from or to it is valid
            assert check_motion(s0, s1) is False


def test_scalar_cell_of_matches_the_map(rng):
    """The plain-Python cell index plan() uses for its endpoints is CSpaceMap.cell_of, also on
    cell boundaries, the limits, values to take mod 2 pi, outside the limits, NaN and inf."""
    for cmap in maps(rng):
        Q = states(cmap, rng, 2000)
        Q[::7] = cmap.lower + rng.integers(0, 4, size=(len(Q[::7]), cmap.ndim)) * cmap.cell_size
        Q[1::11] += np.where(cmap.wrap, 2 * math.pi * rng.integers(-3, 4, size=(len(Q[1::11]), cmap.ndim)), 0.0)
        for q in Q:
            assert oa.cell_index(cmap, q) == cmap.cell_of(q), q
