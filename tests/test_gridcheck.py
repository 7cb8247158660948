"""The compiled cell lookup and the pure-Python validity checker agree with CSpaceMap.is_free."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import cspace_planner.ompl_adapter as oa
from conftest import in_ci
from cspace_planner.cmap import CSpaceMap


def maps(rng):
    yield CSpaceMap(rng.random((40, 30)) > 0.4, ["a", "b"], [-1.0, 0.2], [2.0, 0.9])
    yield CSpaceMap(rng.random((16, 12, 20)) > 0.4, ["a", "b", "c"], [-math.pi, -2.0, -math.pi], [math.pi, 2.5, math.pi],
                    wrap=[False, False, True])
    yield CSpaceMap(rng.random((9, 8, 7, 6)) > 0.4, ["a", "b", "c", "d"], [-1.0, -1.0, 0.0, -math.pi],
                    [1.0, 1.5, 0.25, math.pi], wrap=[False, False, False, True])


def states(cmap, rng, m=3000):
    span = cmap.upper - cmap.lower
    Q = rng.uniform(cmap.lower - 0.2 * span, cmap.upper + 0.2 * span, size=(m, cmap.ndim))
    edges = [cmap.lower.copy(), cmap.upper.copy(), cmap.lower + cmap.cell_size * 3]
    return np.vstack([Q, edges])


def verdicts(cmap, Q):
    space = oa.state_space(cmap)
    from ompl import base as ob

    si = ob.SpaceInformation(space)
    fn = oa.validity_function(si, cmap)
    out = []
    for q in Q:
        s = oa.q_to_state(space, q)
        out.append(fn(s))
    return np.array(out), [oa.state_to_q(space, oa.q_to_state(space, q)) for q in Q]


@pytest.mark.parametrize("compiled", [True, False])
def test_validity_matches_is_free(compiled, rng, monkeypatch):
    if compiled and oa._CGrid is None:
        if in_ci() or os.environ.get("CSPACE_REQUIRE_COMPILED"):
            pytest.fail("the compiled lookup cspace_planner._gridcheck was not built")
        pytest.skip("the compiled lookup is not built here")
    if not compiled:
        monkeypatch.setattr(oa, "_CGrid", None)
    for cmap in maps(rng):
        Q = states(cmap, rng)
        got, stored = verdicts(cmap, Q)
        # states as OMPL stores them (SO2 values wrapped into [-pi, pi)) decide the reference
        want = np.array([cmap.is_free(q) for q in stored])
        assert np.array_equal(got, want)


def test_compiled_grid_rejects_bad_input():
    if oa._CGrid is None:
        pytest.skip("the compiled lookup is not built here")
    g = oa._CGrid([0.0, 0.0], [1.0, 1.0], [2, 2], [False, False], bytes([1, 0, 0, 1]))
    assert g(0.25, 0.25) is True and g(0.75, 0.25) is False and g(1.0, 1.0) is True
    assert g(float("nan"), 0.5) is False and g(-0.01, 0.5) is False
    with pytest.raises(TypeError):
        g(0.5)
    with pytest.raises(ValueError):
        oa._CGrid([0.0], [1.0], [3], [False], bytes(2))
