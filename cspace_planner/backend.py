"""The one place that chooses between the compiled extensions and their pure-Python paths.

Two optional C extensions are built at install time when a C compiler is there:
``gridcheck`` (the OMPL validity checker's cell lookup and the motion validator's walk,
used by ``ompl_adapter``) and ``rowbins`` (the engine's binning and spectrum
accumulation, used by ``rows``). Both paths give the same answers and the same maps;
the switch exists so that tests and benchmarks can run either.

The modules that use an extension ask :func:`active` when they set up a checker or a
level (never per check), so a switch applies to the checkers and maps made after it.

Examples
--------
>>> from cspace_planner import backend
>>> with backend.compiled(False):
...     backend.active("gridcheck") is None
True
"""

from __future__ import annotations

import contextlib
import importlib
from collections.abc import Iterator
from types import ModuleType

EXTENSIONS = ("gridcheck", "rowbins")


def _load(name: str) -> ModuleType | None:
    try:
        return importlib.import_module("cspace_planner._" + name)
    except ImportError:  # pragma: no cover - depends on the install
        return None


_BUILT = {name: _load(name) for name in EXTENSIONS}
_ENABLED = {name: True for name in EXTENSIONS}


def _names(names) -> tuple[str, ...]:
    names = tuple(names) or EXTENSIONS
    unknown = [n for n in names if n not in EXTENSIONS]
    if unknown:
        raise ValueError("unknown compiled extension %r (known: %s)" % (unknown[0], ", ".join(EXTENSIONS)))
    return names


def extension(name: str) -> ModuleType | None:
    """The compiled extension ``name`` (one of :data:`EXTENSIONS`) if it is built, whatever the switch."""
    return _BUILT[_names((name,))[0]]


def active(name: str) -> ModuleType | None:
    """The compiled extension ``name`` if it is built and switched on, else None (use the Python path)."""
    name = _names((name,))[0]
    return _BUILT[name] if _ENABLED[name] else None


def use_compiled(flag: bool = True, *names: str) -> None:
    """Switch the compiled extensions ``names`` (all when none are named) on or off.

    Switching on an extension that is not built leaves its Python path in use. An unknown
    name is a ValueError.
    """
    for name in _names(names):
        _ENABLED[name] = bool(flag)


@contextlib.contextmanager
def compiled(flag: bool = True, *names: str) -> Iterator[None]:
    """Context manager: :func:`use_compiled` ``(flag, *names)`` inside, the previous switches after."""
    before = dict(_ENABLED)
    use_compiled(flag, *names)
    try:
        yield
    finally:
        _ENABLED.update(before)
