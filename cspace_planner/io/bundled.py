"""Where the bundled robots and scenes are.

Installed, they live inside the package (``cspace_planner/robots``, ``.../scenes``,
mapped from the checkout's top-level folders by pyproject.toml); run from a
checkout, they are the top-level ``robots/`` and ``scenes/`` folders.
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent.parent  # the package folder
_SUFFIX = {"robots": ".urdf", "scenes": ".yaml"}


def data_dir(kind: str) -> Path:
    """The folder of bundled ``"robots"`` or ``"scenes"``."""
    if kind not in _SUFFIX:
        raise ValueError("kind must be 'robots' or 'scenes', got %r" % kind)
    for cand in (_HERE / kind, _HERE.parent / kind):
        if cand.is_dir():
            return cand
    raise FileNotFoundError("bundled %s not found next to %s" % (kind, _HERE))


def resolve(name, kind: str) -> Path:
    """``name`` as given when it is an existing path, else the bundled file of that name."""
    p = Path(name).expanduser()
    if p.exists():
        return p
    try:
        folder = data_dir(kind)
    except FileNotFoundError:
        return p
    for cand in (folder / str(name), folder / (str(name) + _SUFFIX[kind])):
        if cand.is_file():
            return cand
    return p
