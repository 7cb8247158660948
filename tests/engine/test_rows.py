"""The rows of one level (engine.rows) against independent references.

A level's rows are built here from the public pieces (levels.plan_level, set_bins,
build_profiles, rasterise.surface_samples) for the world obstacles alone, and checked
against python-fcl (``ExactChecker``, body k's own contacts) at configurations drawn inside
the cells, uniformly and pressed against the cell faces; the culling region against forward
kinematics; the parents' cell centres against ``CSpaceMap.cell_center``.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import ROBOTS, SCENES

from cspace_planner import CSpaceMap, ExactChecker, load_robot, load_scene
from cspace_planner.engine import rasterise
from cspace_planner.engine.levels import build_profiles, plan_level, set_bins
from cspace_planner.engine.options import EngineOptions
from cspace_planner.engine.rows import (
    ClassSamples,
    LevelRows,
    Region,
    by_owner,
    cull_region,
    gather_points,
    parent_cells,
)

CASES = {  # robot, load_robot keywords, scene, level k, resolution
    "planar_3r-level2": ("planar_3r.urdf", {}, "planar_maze.yaml", 2, (20, 24, 8)),
    "planar_3r-level3": ("planar_3r.urdf", {}, "planar_maze.yaml", 3, (48, 48, 24)),
    "paper_arm-level3": ("paper_arm.urdf", {}, "paper_case.yaml", 3, (40, 40, 24)),
    "scara-level3": ("scara.urdf", {}, "scara_bins.yaml", 3, (40, 40, 12, 4)),  # a prismatic level
    "scara-level4": ("scara.urdf", {}, "scara_bins.yaml", 4, (32, 32, 8, 24)),  # a prismatic row joint
}


def world_rows(chain, scene, k, res, options=None):
    """The LevelRows of level k for the world obstacles (no self-collision classes), bins and
    cover at the engine's default fractions of the level's slack."""
    options = options or EngineOptions()
    lower, upper = chain.lower.astype(float), chain.upper.astype(float)
    level = plan_level(chain, k, lower, upper, np.asarray(res), options)
    slack = max(level.inherent, options.min_size)
    size = max(options.min_size, options.bin_scale * slack)
    set_bins(level, size, max(options.min_size, options.cover_scale * slack), 0.0)
    mask = np.ones(len(chain.bodies[k].collisions), bool)
    build_profiles(level, chain, [("world", mask, 0.0)], options)
    world = SimpleNamespace(key="world", mask=mask, extra=0.0, sources=[])
    pts = np.concatenate([rasterise.surface_samples(ob.shape, ob.pose, level.cover) for ob in scene.obstacles])
    return LevelRows(chain, scene, level, [world], [ClassSamples(pts, np.full(len(pts), -1))], options)


def evaluate_all(rows, chain, res, k):
    """Every row of level k evaluated: (hit (N_1, ..., N_k) bool, statistics)."""
    res = np.asarray(res)
    free = np.ones(tuple(res[: k - 1]), dtype=bool)
    reps = [np.arange(int(n)) for n in res]
    return rows.evaluate(free, reps, chain.lower.astype(float), res)


def inside_cells(lo, width, cells, m, rng):
    """(m, k) joint values inside the given cells (c, k): half uniform, half pressed against
    faces and corners."""
    pick = cells[rng.integers(0, len(cells), size=m)]
    u = rng.random((m, cells.shape[1]))
    snap = rng.random((m // 2, cells.shape[1])) < 0.5
    u[: m // 2][snap] = rng.choice([0.0, 1.0, 1e-9, 1 - 1e-9], size=int(snap.sum()))
    return lo + (pick + u) * width, pick


def body_touches(exact, chain, k, q_prefix):
    """True where body k touches an obstacle with joints 1 ... k at ``q_prefix`` (m, k); the
    joints after k (which do not move body k) at their lower limits."""
    links = set(chain.bodies[k].links)
    out = np.zeros(len(q_prefix), bool)
    for i, qk in enumerate(q_prefix):
        q = np.concatenate([qk, chain.lower[k:]])
        out[i] = any(a in links for a, _ in exact.colliding_pairs(q))
    return out


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_rows_cells_hold_every_contact_of_body_k(case, rng):
    """Wherever python-fcl finds body k touching an obstacle, the row marks the cell colliding
    (near the colliding cells especially, where a loose bound would show), and the rows are
    not trivially all colliding."""
    robot, kwargs, scene_file, k, res = CASES[case]
    chain = load_robot(ROBOTS / robot, **kwargs)
    scene = load_scene(SCENES / scene_file)
    rows = world_rows(chain, scene, k, res)
    hit, stats = evaluate_all(rows, chain, res, k)
    assert hit.shape == tuple(res[:k]) and stats["rows_evaluated"] == int(np.prod(res[: k - 1]))
    assert 0.02 < hit.mean() < 0.98, hit.mean()
    width = (chain.upper[:k] - chain.lower[:k]) / np.asarray(res[:k])
    # free cells next to colliding ones, along any axis (no wrap: a missing neighbour is free)
    near = np.zeros_like(hit)
    for axis in range(k):
        for step in (1, -1):
            shifted = np.roll(hit, step, axis=axis)
            edge = [slice(None)] * k
            edge[axis] = 0 if step == 1 else -1
            shifted[tuple(edge)] = False
            near |= ~hit & shifted
    cells = np.vstack([np.argwhere(near), np.argwhere(np.ones_like(hit))])
    q, pick = inside_cells(chain.lower[:k], width, cells[rng.permutation(len(cells))[:600]], 1500, rng)
    touches = body_touches(ExactChecker(chain, scene, self_collision=False), chain, k, q)
    assert touches.sum() > 20
    missed = touches & ~hit[tuple(pick.T)]
    assert not missed.any(), "body %d touches an obstacle at %s, in cells the row marks free" % (k, q[missed][:3])


def test_rows_evaluated_in_threads_and_small_batches_are_the_same(rng):
    """The work's schedule (threads, batch sizes) does not change the rows."""
    robot, kwargs, scene_file, k, res = CASES["planar_3r-level3"]
    chain = load_robot(ROBOTS / robot, **kwargs)
    scene = load_scene(SCENES / scene_file)
    one, _ = evaluate_all(world_rows(chain, scene, k, res), chain, res, k)
    many, _ = evaluate_all(
        world_rows(chain, scene, k, res, EngineOptions(threads=3, flush_rows=3, pair_budget=5000)), chain, res, k
    )
    assert np.array_equal(one, many)


@pytest.mark.parametrize("case", ["planar_3r-level3", "paper_arm-level3", "scara-level3", "scara-level4"])
def test_the_cull_region_holds_every_point_of_the_bins_at_every_value_of_joint_k_1(case, rng):
    """Points of level k's bin box (in F_{k-1}) taken into F_{k-2} by forward kinematics, at
    values of joint k-1 over its whole range, lie inside the culling region."""
    robot, kwargs, scene_file, k, res = CASES[case]
    chain = load_robot(ROBOTS / robot, **kwargs)
    level = world_rows(chain, load_scene(SCENES / scene_file), k, res).level
    region = cull_region(chain, level)
    m = 4000
    if level.prismatic:  # the box of the point bins: x, y bins and the z range of the points
        lo = np.array([level.lo_a, level.lo_b, level.lo_z])
        hi = lo + [level.n_a * level.size, level.n_b * level.size, level.n_zb * level.pitch]
        local = lo + rng.random((m, 3)) * (hi - lo)
    else:  # the cylinder of the bins about axis k
        rho = level.n_a * level.size * np.sqrt(rng.random(m))
        phi = rng.uniform(0, 2 * np.pi, m)
        z = level.lo_b + rng.random(m) * level.n_b * level.size
        local = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])
    local[: m // 10, :2] *= 0.0  # some on the axis itself
    q = chain.sample(m, rng)
    q[: m // 4, k - 2] = rng.choice([chain.lower[k - 2], chain.upper[k - 2]], m // 4)  # the range's ends
    frames = chain.fk(q)
    rel = np.linalg.solve(frames[:, k - 2], frames[:, k - 1])  # F_{k-1} in F_{k-2}
    p = np.einsum("mij,mj->mi", rel[:, :3, :3], local) + rel[:, :3, 3]
    r, zz = np.hypot(p[:, 0], p[:, 1]), p[:, 2]
    tol = 1e-9
    assert np.all(r <= region.rho_hi + tol) and np.all(r >= region.rho_lo - tol)
    assert np.all(zz >= region.z_lo - tol) and np.all(zz <= region.z_hi + tol)


def test_gather_points_culls_to_the_region_in_the_parent_frame(rng):
    """World points (owner -1) and points carried by a body, in the frame F_{k-2}: the
    transform by np.linalg.inv of the frames, and the region's test written out."""
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    frames = chain.fk(chain.sample(1, rng)[0])[:2]  # F_0, F_1: the parent frames of level 3
    world = rng.uniform(-1, 1, (500, 3))
    carried = rng.uniform(-0.5, 0.5, (300, 3))  # in body 0's frame F_0
    pts = np.vstack([world, carried])
    owner = np.r_[np.full(len(world), -1), np.zeros(len(carried), int)]
    region = Region(rho_lo=0.1, rho_hi=0.8, z_lo=-0.3, z_hi=0.6)
    got, cls = gather_points(by_owner([ClassSamples(pts, owner)]), frames, region)
    to_parent = np.linalg.inv(frames[-1])
    want = [(to_parent @ np.append(p, 1.0))[:3] for p in world] + [
        (to_parent @ frames[0] @ np.append(p, 1.0))[:3] for p in carried
    ]
    want = np.array(
        [p for p in want if region[0] <= np.hypot(p[0], p[1]) <= region[1] and region[2] <= p[2] <= region[3]]
    )
    assert 100 < len(want) < len(pts) and np.array_equal(cls, np.zeros(len(got), int))
    np.testing.assert_allclose(np.sort(got, axis=0), np.sort(want, axis=0), atol=1e-12)


def test_parent_cells_are_the_maps_cell_centres(rng):
    """The parents' joint values are the centres of their cells, as the map computes them."""
    res = (7, 5, 9)
    lower, upper = np.array([-1.0, 0.5, -3.0]), np.array([2.0, 0.75, 3.0])
    cmap = CSpaceMap(np.ones(res + (4,), bool), ["a", "b", "c", "d"], np.r_[lower, 0.0], np.r_[upper, 1.0])
    ids = rng.choice(int(np.prod(res)), 40, replace=False)
    idx, qp = parent_cells(ids, res, [np.arange(n) for n in res], lower, (upper - lower) / np.asarray(res))
    assert np.array_equal(idx, np.array(np.unravel_index(ids, res)).T)
    for i, q in zip(idx, qp):
        np.testing.assert_allclose(q, cmap.cell_center(tuple(i) + (0,))[:3], rtol=0, atol=1e-15)


def test_a_part_wholly_inside_an_obstacle_is_found_by_the_containment_seam(tmp_path, rng):
    """Body 2 (a sphere) deep inside a box touches no surface: the rows alone leave those cells
    free, and the containment test (LevelRows.contained) marks them: the sphere is inside the box
    throughout those cells, and every configuration where python-fcl finds it touching or inside
    the box lies in a colliding cell."""
    from map_checks import hanging_sphere_in_vault

    chain, scene = hanging_sphere_in_vault(tmp_path)
    res = (96, 96)
    rows = world_rows(chain, scene, 2, res)
    assert len(rows.cands) == 1 and rows.cand_targets[0].owner is None  # the sphere in the (world) box
    hit, _ = evaluate_all(rows, chain, res, 2)
    surface_only = world_rows(chain, scene, 2, res)
    surface_only.contained = lambda frames, values, still: np.zeros_like(still)
    hit_surface, _ = evaluate_all(surface_only, chain, res, 2)
    assert np.all(hit_surface <= hit) and (hit & ~hit_surface).sum() > 20
    width = (chain.upper - chain.lower) / np.asarray(res)
    cells = np.argwhere(hit & ~hit_surface)
    q, pick = inside_cells(chain.lower, width, cells, 400, rng)
    inside = body_touches(ExactChecker(chain, scene, self_collision=False), chain, 2, q)
    assert inside.all()  # every sampled configuration of those cells has the sphere in the box
    q, pick = inside_cells(chain.lower, width, np.argwhere(np.ones(res, bool)), 1500, rng)
    touches = body_touches(ExactChecker(chain, scene, self_collision=False), chain, 2, q)
    assert touches.sum() > 50 and not (touches & ~hit[tuple(pick.T)]).any()
