"""The OMPL set-up plan() keeps per map gives the results of fresh objects, and only its own map's.

The reference is plan() on fresh objects (after ``clear_setups``): a seeded plan on a kept set-up
must return the same path, for every planner and formulation, whatever ran before it. The paths
of fresh objects are themselves pinned to the code before the set-up was kept
(test_plan_pinned). PRM and PRMstar are left out: they grow their roadmap in a second thread, so
where they stop depends on thread timing (plan()'s Notes).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cspace_planner import backend
from cspace_planner.engine.cmap import CSpaceMap
from cspace_planner.planning import planner as pl
from cspace_planner.planning.ompl_adapter import path_is_certified

PI = math.pi
REPEATABLE = [p for p in pl.PLANNERS if p not in ("PRM", "PRMstar")]


def wall_3d(opening=(11, 14)):
    free = np.ones((16, 16, 16), bool)
    free[7:9] = False
    free[7:9, opening[0] : opening[1], 2:5] = True
    return CSpaceMap(free, ["a", "b", "c"], [-1, -2, 0], [1, 2, 0.5])


def seam():
    free = np.ones((64, 20), bool)
    free[26:38, :] = False
    return CSpaceMap(free, ["th", "x"], [-PI, -1], [PI, 1], wrap=[True, False])


@pytest.fixture(scope="module")
def problems():
    return [
        (wall_3d(), [-0.8, -1.5, 0.1], [0.8, -1.5, 0.1]),  # a RealVector space
        (seam(), [-1.5, 0.0], [1.5, 0.2]),  # SO(2) x R, or its cover for the RealVector-only planners
    ]


@pytest.mark.parametrize("name", REPEATABLE)
def test_a_kept_setup_plans_as_fresh_objects_do(problems, name):
    for i, (cmap, start, goal) in enumerate(problems):
        other, o_start, o_goal = problems[1 - i]
        for seed, simplify in ((1, True), (2, False)):
            pl.clear_setups()
            fresh = pl.plan(cmap, start, goal, planner=name, seed=seed, simplify=simplify, time_limit=10)
            assert fresh.status == "exact" and fresh.certified, fresh.reason
            kept = pl.plan(cmap, start, goal, planner=name, seed=seed, simplify=simplify, time_limit=10)
            pl.plan(other, o_start, o_goal, planner="RRT", seed=9)  # another map and planner between
            pl.plan(cmap, start, goal, planner="RRTstar", seed=9)  # another planner on the same set-up
            again = pl.plan(cmap, start, goal, planner=name, seed=seed, simplify=simplify, time_limit=10)
            for result in (kept, again):
                assert (result.status, result.formulation, result.planner) == (
                    fresh.status,
                    fresh.formulation,
                    fresh.planner,
                )
                np.testing.assert_array_equal(result.path, fresh.path)


def test_a_kept_setup_is_its_own_maps():
    """Two maps of the same grid and limits, whose wall opens in different places: each plan's path
    passes through its own map's opening, certified on it, alternating from call to call."""
    low, high = wall_3d((2, 5)), wall_3d((11, 14))
    start, goal = [-0.8, -1.5, 0.1], [0.8, -1.5, 0.1]
    pl.clear_setups()
    fresh = {id(m): pl.plan(m, start, goal, seed=4).path for m in (low, high)}
    for _ in range(3):
        for cmap in (low, high, high, low):
            result = pl.plan(cmap, start, goal, seed=4)
            assert result.status == "exact" and path_is_certified(cmap, result.path)
            np.testing.assert_array_equal(result.path, fresh[id(cmap)])
    assert not path_is_certified(low, fresh[id(high)]) and not path_is_certified(high, fresh[id(low)])


def test_a_kept_setup_follows_the_compiled_switch(problems):
    """Plans with the compiled checkers and with the Python ones (the backend switch, which the kept
    set-ups are keyed by), in turn on one map, give the same path."""
    cmap, start, goal = problems[0]
    paths = []
    for compiled in (True, False, True):
        with backend.compiled(compiled, "gridcheck"):
            result = pl.plan(cmap, start, goal, seed=6)
        assert result.status == "exact" and result.certified
        paths.append(result.path)
    for path in paths[1:]:
        np.testing.assert_array_equal(path, paths[0])
