"""The one switch between the compiled extensions and their Python paths."""

from __future__ import annotations

import numpy as np
import pytest

from cspace_planner import backend
from cspace_planner.engine.cmap import CSpaceMap


def test_switch_turns_extensions_off_and_restores_them():
    built = {name: backend.extension(name) for name in backend.EXTENSIONS}
    assert {name: backend.active(name) for name in backend.EXTENSIONS} == built
    with backend.compiled(False):
        assert all(backend.active(name) is None for name in backend.EXTENSIONS)
        assert backend.extension("rowbins") is built["rowbins"]  # built, whatever the switch
    with backend.compiled(False, "gridcheck"):
        assert backend.active("gridcheck") is None and backend.active("rowbins") is built["rowbins"]
    assert {name: backend.active(name) for name in backend.EXTENSIONS} == built
    with pytest.raises(ValueError, match="unknown compiled extension 'fast'"):
        backend.use_compiled(False, "fast")


def test_checkers_take_the_backend_switched_on_when_they_are_made():
    """The OMPL checkers ask the switch when they are made: the compiled objects (the lookup's
    and the walk's state twins) while it is on, Python closures while it is off, and a checker
    keeps what it was made with; both give the same verdicts."""
    ext = backend.extension("gridcheck")
    if ext is None:
        pytest.skip("the compiled lookup is not built here")
    from ompl import base as ob

    from cspace_planner.planning.ompl_adapter import CSpaceMotionValidator, q_to_state, state_space, validity_function

    free = np.ones((8, 8), bool)
    free[3:5, :6] = False
    cmap = CSpaceMap(free, ["a", "b"], [-1.0, -1.0], [1.0, 1.0])
    space = state_space(cmap)
    si = ob.SpaceInformation(space)
    fast_valid, fast_motion = validity_function(si, cmap), CSpaceMotionValidator(si, cmap).checkMotion
    with backend.compiled(False, "gridcheck"):
        slow_valid, slow_motion = validity_function(si, cmap), CSpaceMotionValidator(si, cmap).checkMotion
        assert isinstance(fast_valid, ext.Grid) and isinstance(fast_motion, ext.Walker)  # made before the switch
    assert not isinstance(slow_valid, ext.Grid) and not isinstance(slow_motion, ext.Walker)
    rng = np.random.default_rng(4)
    for q0, q1 in rng.uniform(-1.0, 1.0, size=(300, 2, 2)):
        s0, s1 = q_to_state(space, q0), q_to_state(space, q1)
        assert fast_valid(s0) is slow_valid(s0) is cmap.is_free(q0)
        assert fast_motion(s0, s1) is slow_motion(s0, s1)
