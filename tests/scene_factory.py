"""Random obstacle scenes for tests, generated from a seed (independent of the bundled scenes)."""

from __future__ import annotations

import numpy as np

from cspace_planner.geometry import Shape, pose_from_xyz_rpy
from cspace_planner.scene import Obstacle, Scene


def random_scene(rng: np.random.Generator, *, n: int = 8, reach: float = 1.0, keep_clear: float = 0.25,
                 z_range=(-0.8, 1.0)) -> Scene:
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
        obstacles.append(Obstacle("random_%d" % len(obstacles), shape, pose_from_xyz_rpy(xyz, rng.uniform(-np.pi, np.pi, 3))))
    return Scene(obstacles=tuple(obstacles), queries=(), source=None)
