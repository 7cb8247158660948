"""The speed baseline: what one exact (FCL) collision check costs.

``bench_exact`` times :class:`~cspace_planner.collision.exact.ExactChecker` on random
configurations of a chain in a scene and returns the numbers; the C-space
map's speed figures are divided by these. Nothing is printed.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from ..collision.exact import ExactChecker

__all__ = ["bench_exact"]


def bench_exact(chain, scene, *, n=2000, repeats=5, seed=0, **checker_options) -> dict:
    """Cost of exact collision checks, µs per configuration.

    chain : Chain; scene : Scene
    n : int — configurations, drawn uniformly within the joint limits
    repeats : int — timed passes over the same configurations; medians are reported
    seed : int — seed of the configuration sampler
    checker_options : passed to :class:`ExactChecker` (``srdf``, ``allowed_pairs``,
        ``self_collision``, ``padding``)

    Returns a dict:
      ``single_us`` — median over repeats of the mean time of one ``in_collision(q)`` call;
      ``single_min_us`` — the fastest pass;
      ``batch_us`` — median of ``in_collision_batch(Q)`` time divided by n;
      ``setup_ms`` — building the checker (FCL objects, broadphase managers);
      ``collision_fraction`` — share of the configurations in collision;
      ``n``, ``repeats``, ``seed``, ``joints``, ``robot_geometries``, ``obstacles``, ``self_pairs``.
    """
    n, repeats = int(n), int(repeats)
    if n < 1 or repeats < 1:
        raise ValueError("n and repeats must be at least 1, got n=%d repeats=%d" % (n, repeats))
    t0 = time.perf_counter()
    checker = ExactChecker(chain, scene, **checker_options)
    setup = time.perf_counter() - t0
    Q = chain.sample(n, np.random.default_rng(seed))
    rows = list(Q)
    check = checker.in_collision
    single, batch = [], []
    verdicts = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        for q in rows:
            check(q)
        single.append((time.perf_counter() - t0) / n)
        t0 = time.perf_counter()
        verdicts = checker.in_collision_batch(Q)
        batch.append((time.perf_counter() - t0) / n)
    return {
        "single_us": statistics.median(single) * 1e6,
        "single_min_us": min(single) * 1e6,
        "batch_us": statistics.median(batch) * 1e6,
        "setup_ms": setup * 1e3,
        "collision_fraction": float(np.mean(verdicts)),
        "n": n,
        "repeats": repeats,
        "seed": seed,
        "joints": chain.n,
        "robot_geometries": sum(len(b.collisions) for b in chain.bodies),
        "obstacles": len(scene.obstacles),
        "self_pairs": len(checker.rules.checked_geometry_pairs()) if checker.self_collision else 0,
    }
