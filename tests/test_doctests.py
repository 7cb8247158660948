"""The Examples sections of the public API's docstrings are run as doctests.

They run against the installed package (``import cspace_planner...``), so
``pytest -q`` from the checkout runs them as CI does; each module's examples
read the bundled robots and scenes through ``cspace_planner.io.bundled.data_dir``.
"""

from __future__ import annotations

import doctest
import importlib

import pytest

# the modules of the public API (cspace_planner/__init__.py)
PUBLIC_MODULES = (
    "io.robot",
    "model.chain",
    "model.scene",
    "io.scene_files",
    "io.scene_yaml",
    "engine.build",
    "engine.cmap",
    "collision.exact",
    "io.moveit",
    "planning.planner",
    "planning.ompl_adapter",
    "engine.options",
    "errors",
)
# the functions whose docstrings must hold a working example
MUST_HAVE_EXAMPLES = {
    "io.robot": ["load_robot"],
    "io.scene_files": ["load_scene"],
    "engine.build": ["build_cspace"],
    "planning.planner": ["plan"],
}


def _tests(module):
    """The module's doctests (DocTestFinder keeps to what the module itself defines)."""
    return doctest.DocTestFinder(exclude_empty=True).find(module, module.__name__)


@pytest.mark.parametrize("name", PUBLIC_MODULES)
def test_docstring_examples(name):
    module = importlib.import_module("cspace_planner." + name)
    tests = _tests(module)
    for func in MUST_HAVE_EXAMPLES.get(name, []):
        assert any(t.name == "%s.%s" % (module.__name__, func) and t.examples for t in tests), (
            "%s.%s has no doctest example" % (module.__name__, func)
        )
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    failed = []
    for t in tests:
        result = runner.run(t, out=failed.append)
        assert result.attempted == len(t.examples)
    assert not failed, "".join(failed)
