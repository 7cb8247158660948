"""Scenes for tests: random obstacle scenes generated from a seed (independent of the bundled
scenes), and garbage values for mutating scene files (see :func:`with_value`)."""

from __future__ import annotations

import copy

import numpy as np

from cspace_planner.errors import SceneError
from cspace_planner.io.scene_files import load_scene
from cspace_planner.model.geometry import Shape, pose_from_xyz_rpy
from cspace_planner.model.scene import Obstacle, Scene


def random_scene(
    rng: np.random.Generator, *, n: int = 8, reach: float = 1.0, keep_clear: float = 0.25, z_range=(-0.8, 1.0)
) -> Scene:
    """``n`` primitives of mixed kinds and sizes placed around the origin within ``reach``,
    none closer than ``keep_clear`` to the vertical axis near the base (so the base is free)."""
    obstacles = []
    while len(obstacles) < n:
        kind = rng.choice(["box", "sphere", "cylinder", "cone"])
        size = rng.uniform(0.04, 0.3)
        if kind == "box":
            shape = Shape.box(rng.uniform(0.03, 0.35, 3))
        elif kind == "sphere":
            shape = Shape.sphere(size / 2)
        elif kind == "cylinder":
            shape = Shape.cylinder(rng.uniform(0.02, 0.12), rng.uniform(0.05, 0.6))
        else:
            shape = Shape.cone(rng.uniform(0.03, 0.12), rng.uniform(0.05, 0.4))
        r = rng.uniform(keep_clear + shape.bounding_radius(), reach + 0.2)
        a = rng.uniform(-np.pi, np.pi)
        xyz = (r * np.cos(a), r * np.sin(a), rng.uniform(*z_range))
        obstacles.append(
            Obstacle("random_%d" % len(obstacles), shape, pose_from_xyz_rpy(xyz, rng.uniform(-np.pi, np.pi, 3)))
        )
    return Scene(obstacles=tuple(obstacles), queries=(), source=None)


# -- mutating scene files ------------------------------------------------------------

DELETE = object()  # with_value: remove the key or item
# values put in place of any YAML node, and tokens put in place of any .scene token
GARBAGE = [
    None,
    True,
    [1],
    {"a": 1},
    "abc",
    "",
    10**400,
    2**63,
    float("nan"),
    -float("inf"),
    1e200,
    -1,
    0,
    [[0, 0, 0]],
    "../scenes/fuzz.yaml",
]
SCENE_TEXT_GARBAGE = ["nan", "-inf", "1e200", "-1", "0", "abc", "\u00b2", "9" * 30, "*", ".", "mesh", "1 2"]


def assert_sane(scene: Scene):
    """Independent of the loader's own checks: the numbers every consumer (FCL, the engine)
    receives are finite and within the documented ranges."""
    for ob in scene.obstacles:
        pose, s = ob.pose, ob.shape
        assert np.all(np.isfinite(pose)) and np.abs(pose[:3, 3]).max() <= 1e4, ob.name
        np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-6)
        dims = [v for v in (s.size or ()) + (s.radius, s.length) if v is not None]
        assert all(np.isfinite(d) and 0 < d <= 1e3 for d in dims), (ob.name, dims)
        if s.vertices is not None:
            assert len(s.faces) > 0 and np.all(np.isfinite(s.vertices)) and np.abs(s.vertices).max() <= 1e3
            assert s.faces.min() >= 0 and s.faces.max() < len(s.vertices)
    for q in scene.queries:
        values = list(q.start) + list(q.goal) + list((q.fixed or {}).values())
        assert all(isinstance(v, float) and np.isfinite(v) and abs(v) <= 1e3 for v in values), q.name


def refused(path) -> bool:
    """Load the scene file ``path``: True when it is refused with a one-line SceneError naming
    the file, False when it loads numbers that :func:`assert_sane` accepts; any other
    exception (or an insane number) fails the caller's test."""
    try:
        scene = load_scene(path)
    except SceneError as exc:
        assert str(exc).startswith(str(path)) and "\n" not in str(exc), str(exc)
        return True
    assert_sane(scene)
    return False


def value_paths(doc, path=()):
    """The paths (tuples of keys and indices) of every node of a parsed YAML document, root first."""
    yield path
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in items:
        yield from value_paths(v, path + (k,))


def with_value(doc, path, value):
    """A deep copy of ``doc`` with the node at ``path`` (keys and indices) set to ``value``,
    or deleted for DELETE."""
    doc = copy.deepcopy(doc)
    if not path:
        return value
    node = doc
    for k in path[:-1]:
        node = node[k]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


def some(values, i: int, full: bool, k: int = 4) -> list:
    """All of ``values``, or (a quick run) ``k`` of them, a different ``k`` for each ``i``."""
    return list(values) if full else [values[(i * k + j) % len(values)] for j in range(k)]
