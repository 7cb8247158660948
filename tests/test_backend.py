"""The one switch between the compiled extensions and their Python paths."""

from __future__ import annotations

import pytest

from cspace_planner import backend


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
