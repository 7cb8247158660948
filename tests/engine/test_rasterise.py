"""rasterise.surface_samples: the cover guarantee inside a window, cost that follows the
surface inside the window (not the size of the shape), and maps that stay certified."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from cspace_planner import BuildError
from cspace_planner.engine import rasterise
from cspace_planner.model.geometry import Shape, ShapeKind


def random_pose(rng, offset=1.0) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    pose = np.eye(4)
    pose[:3, :3] = q
    pose[:3, 3] = rng.normal(scale=offset, size=3)
    return pose


def _closest_on_segments(rho, z, segments):
    """Nearest points, in the (rho, z) half-plane, on a union of segments ((a, b) pairs)."""
    p = np.column_stack([rho, z])
    best, best_d = None, np.full(len(p), np.inf)
    for a, b in segments:
        a, b = np.asarray(a, float), np.asarray(b, float)
        e = b - a
        t = np.clip((p - a) @ e / (e @ e), 0.0, 1.0)
        q = a + t[:, None] * e
        d = np.linalg.norm(p - q, axis=1)
        best = q if best is None else np.where((d < best_d)[:, None], q, best)
        best_d = np.minimum(d, best_d)
    return best


def closest_surface_point(shape: Shape, local: np.ndarray) -> np.ndarray:
    """The nearest point of the shape's surface to each local point (m, 3), from the shape's
    definition (independent of rasterise): every surface point is its own nearest point."""
    k = shape.kind
    if k is ShapeKind.SPHERE:
        return shape.radius * local / np.linalg.norm(local, axis=1, keepdims=True)
    if k is ShapeKind.BOX:
        h = 0.5 * np.asarray(shape.size)
        best, best_d = None, np.full(len(local), np.inf)
        for axis in range(3):
            for sign in (-1.0, 1.0):
                q = np.clip(local, -h, h)
                q[:, axis] = sign * h[axis]
                d = np.linalg.norm(local - q, axis=1)
                best = q if best is None else np.where((d < best_d)[:, None], q, best)
                best_d = np.minimum(d, best_d)
        return best
    if k in (ShapeKind.CYLINDER, ShapeKind.CONE):
        r, h = shape.radius, shape.length / 2
        rho = np.hypot(local[:, 0], local[:, 1])
        if k is ShapeKind.CYLINDER:
            segs = [((0, -h), (r, -h)), ((r, -h), (r, h)), ((0, h), (r, h))]
        else:
            segs = [((0, -h), (r, -h)), ((r, -h), (0, h))]
        q = _closest_on_segments(rho, local[:, 2], segs)
        phi = np.arctan2(local[:, 1], local[:, 0])
        return np.column_stack([q[:, 0] * np.cos(phi), q[:, 0] * np.sin(phi), q[:, 1]])
    mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=False)
    return trimesh.proximity.closest_point(mesh, local)[0]


def true_surface_in_window(shape, pose, centre, radius, rng, m=30000) -> np.ndarray:
    """(k, 3) world points of the true surface inside the window: the nearest surface points
    of random points of a slightly larger ball and of the shape's bounding ball, plus the
    mesh's own surface samples, kept when inside the window."""
    c_local = (centre - pose[:3, 3]) @ pose[:3, :3]
    if shape.kind is ShapeKind.MESH:  # trimesh's nearest points are slow: fewer, plus its own samples
        m //= 6
    d = rng.normal(size=(m, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ball = c_local + d * (1.2 * radius * rng.random(m) ** (1 / 3))[:, None]
    br = shape.bounding_radius()
    whole = d[: m // 3] * (br * rng.random(m // 3) ** (1 / 3))[:, None]
    pts = closest_surface_point(shape, np.vstack([ball, whole]))
    if shape.kind is ShapeKind.MESH:
        mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=False)
        pts = np.vstack(
            [pts, trimesh.sample.sample_surface(mesh, 40 * m, seed=int(rng.integers(1 << 30)))[0], shape.vertices]
        )
    pts = pts[np.linalg.norm(pts - c_local, axis=1) <= radius]
    return pts @ pose[:3, :3].T + pose[:3, 3]


def shapes():
    box_mesh = trimesh.creation.box(extents=(1.0, 0.4, 0.7))
    ico = trimesh.creation.icosphere(subdivisions=2, radius=0.6)
    ico.vertices *= (1.0, 0.5, 0.8)
    sliver = (np.array([[0.0, 0, 0], [1.5, 0, 0], [0.7, 0.004, 0.001]]), np.array([[0, 1, 2]]))
    return {
        "box": Shape.box((1.0, 0.3, 0.6)),
        "sphere": Shape.sphere(0.5),
        "cylinder": Shape.cylinder(0.3, 1.2),
        "flat_cylinder": Shape.cylinder(0.8, 0.05),
        "cone": Shape.cone(0.4, 1.0),
        "flat_cone": Shape.cone(0.9, 0.03),
        "needle_cone": Shape.cone(0.02, 1.0),
        "box_mesh": Shape.mesh(box_mesh.vertices, box_mesh.faces),
        "icosphere": Shape.mesh(ico.vertices, ico.faces),
        "sliver": Shape.mesh(*sliver),
    }


@pytest.mark.parametrize("name", sorted(shapes()))
def test_every_surface_point_in_the_window_is_covered(name):
    rng = np.random.default_rng(sum(map(ord, name)))
    shape = shapes()[name]
    size = shape.bounding_radius()
    checked = 0
    for trial in range(12):
        pose = random_pose(rng)
        cover = size * rng.choice([0.01, 0.03, 0.1])
        # windows about surface points (edges and apexes included), off the surface, and
        # ones holding the whole shape
        anchor = closest_surface_point(shape, rng.normal(scale=size, size=(1, 3)))[0]
        if trial % 4 == 3:
            anchor = np.zeros(3)
        local_c = anchor + rng.normal(scale=0.1 * size, size=3)
        radius = size * rng.choice([0.02, 0.1, 0.4, 1.5, 3.0])
        centre = pose[:3, :3] @ local_c + pose[:3, 3]
        got = rasterise.surface_samples(shape, pose, cover, window=(centre, radius))
        truth = true_surface_in_window(shape, pose, centre, radius, rng)
        assert np.isfinite(got).all()
        if len(truth) == 0:
            continue
        assert len(got), (name, trial)
        d, _ = cKDTree(got).query(truth)
        worst = np.argmax(d)
        assert d[worst] <= cover * (1 + 1e-9) + 1e-12, (
            "%s trial %d: surface point %s in the window is %.4g from the nearest sample, "
            "cover %.4g" % (name, trial, truth[worst], d[worst], cover)
        )
        # nothing far outside the window (boxes: its bounding cube)
        reach = radius * (np.sqrt(3) if shape.kind is ShapeKind.BOX else 1.0) + cover
        assert np.linalg.norm(got - centre, axis=1).max() <= reach * (1 + 1e-9)
        checked += len(truth)
    assert checked > 10000


@pytest.mark.parametrize("name", ["box", "sphere", "cylinder", "cone", "needle_cone", "flat_cone"])
def test_whole_surface_cover(name):
    rng = np.random.default_rng(7)
    shape = shapes()[name]
    pose = random_pose(rng)
    cover = 0.02
    got = rasterise.surface_samples(shape, pose, cover)
    truth = true_surface_in_window(shape, pose, pose[:3, 3], 10.0, rng, m=60000)
    d, _ = cKDTree(got).query(truth)
    assert d.max() <= cover * (1 + 1e-9)


@pytest.mark.parametrize("name", ["sphere", "cylinder", "flat_cylinder", "cone", "needle_cone"])
def test_window_keeps_exactly_the_samples_of_the_whole_surface_near_it(name):
    """Spheres, cylinders and cones are sampled on the same cells with or without a window:
    the window returns exactly the whole-surface samples within radius + cover of it."""
    rng = np.random.default_rng(3)
    shape = shapes()[name]
    for _ in range(8):
        pose = random_pose(rng)
        cover = shape.bounding_radius() * rng.choice([0.01, 0.05])
        centre = pose[:3, 3] + rng.normal(scale=shape.bounding_radius(), size=3)
        radius = shape.bounding_radius() * rng.choice([0.05, 0.3, 1.0])
        whole = rasterise.surface_samples(shape, pose, cover)
        c_local = (centre - pose[:3, 3]) @ pose[:3, :3]
        want = whole[np.linalg.norm((whole - pose[:3, 3]) @ pose[:3, :3] - c_local, axis=1) <= radius + cover]
        if np.linalg.norm(c_local) > radius + shape.bounding_radius():
            want = want[:0]  # a window clear of the bounding ball: nothing
        got = rasterise.surface_samples(shape, pose, cover, window=(centre, radius))
        if shape.kind is ShapeKind.CONE:  # the same cells, visited from another start
            got, want = np.unique(got, axis=0), np.unique(want, axis=0)
        assert got.shape == want.shape and np.array_equal(got, want)


def _measure(fn):
    """``(fn(), peak traced bytes)``."""
    tracemalloc.start()
    try:
        out = fn()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return out, peak


def big_shapes():
    ico = trimesh.creation.icosphere(subdivisions=3, radius=1000.0)
    box = trimesh.creation.box(extents=(2000.0, 2000.0, 2000.0))
    # (shape, a local point on its surface)
    return {
        "sphere": (Shape.sphere(1000.0), np.array([1000.0, 0, 0])),
        "cylinder_side": (Shape.cylinder(1000.0, 1000.0), np.array([0, 1000.0, 100.0])),
        "cylinder_rim": (Shape.cylinder(1000.0, 1000.0), np.array([-1000.0, 0, 500.0])),
        "cone_side": (Shape.cone(1000.0, 1000.0), np.array([500.0, 0, 0])),
        "cone_apex": (Shape.cone(1000.0, 1000.0), np.array([0, 0, 500.0])),
        "cone_base": (Shape.cone(1000.0, 1000.0), np.array([300.0, 200, -500.0])),
        "icosphere": (Shape.mesh(ico.vertices, ico.faces), ico.vertices[5]),
        "box_mesh": (Shape.mesh(box.vertices, box.faces), np.array([1000.0, 3.0, -7.0])),
        "box": (Shape.box((2000.0, 2000.0, 2000.0)), np.array([1000.0, 0, 0])),
    }


@pytest.mark.parametrize("name", sorted(big_shapes()))
def test_a_1000_m_shape_in_a_1_m_window_is_cheap(name):
    rng = np.random.default_rng(11)
    shape, local = big_shapes()[name]
    pose = random_pose(rng, offset=100.0)
    centre = pose[:3, :3] @ local + pose[:3, 3]
    cover = 0.02
    got, peak = _measure(lambda: rasterise.surface_samples(shape, pose, cover, window=(centre, 1.0)))
    assert peak < 50e6, peak  # the work is bounded by the window, not the shape: memory and samples
    assert 100 < len(got) < 100000
    reach = (np.sqrt(3) if shape.kind is ShapeKind.BOX else 1.0) + cover
    assert np.linalg.norm(got - centre, axis=1).max() <= reach * (1 + 1e-9)
    truth = true_surface_in_window(shape, pose, centre, 1.0, rng, m=20000)
    assert len(truth) > 1000
    assert cKDTree(got).query(truth)[0].max() <= cover * (1 + 1e-9)


@pytest.mark.parametrize(
    "shape",
    [Shape.sphere(1000.0), Shape.cylinder(1000.0, 1000.0), Shape.cone(1000.0, 1000.0), Shape.box((1e3, 1e3, 1e3))],
    ids=lambda s: s.kind.value,
)
def test_too_much_surface_is_a_build_error_not_a_memory_error(shape):
    centre = np.array([0.0, 0.0, 0.0])
    for window in ((centre, 1000.0), None):
        with pytest.raises(BuildError, match=r"needs more than \d+ surface sample points") as err:
            rasterise.surface_samples(shape, np.eye(4), 1e-3, window=window)
        assert shape.kind.value in str(err.value) and "0.001 m" in str(err.value)
    _, peak = _measure(
        lambda: pytest.raises(BuildError, rasterise.surface_samples, shape, np.eye(4), 1e-3, (centre, 1000.0))
    )
    assert peak < 50e6  # refused before the samples are made


def test_too_much_mesh_surface_is_a_build_error():
    box = trimesh.creation.box(extents=(1000.0, 1000.0, 1000.0))
    shape = Shape.mesh(box.vertices, box.faces)
    with pytest.raises(BuildError, match="mesh"):
        rasterise.surface_samples(shape, np.eye(4), 1e-3, window=(np.zeros(3), 1000.0))
    with pytest.raises(BuildError, match="mesh"):
        rasterise.surface_samples(shape, np.eye(4), 1e-3)
    with pytest.raises(BuildError, match="mesh"):
        rasterise.mesh_distance_index(shape, cover=1e-3)


def test_bundled_map_stays_certified(rng):
    from map_checks import assert_certified, setup

    from cspace_planner.engine.build import build_cspace

    chain, scene = setup("paper_arm-paper_case")
    cmap = build_cspace(chain, scene, resolution=32)
    assert 0.1 < cmap.free_fraction < 0.5
    assert assert_certified(chain, scene, cmap, rng, n_uniform=4000, n_boundary=4000) > 0


@pytest.mark.parametrize(
    "shape",
    [Shape.sphere(1000.0), Shape.cylinder(1000.0, 100.0), Shape.cone(1000.0, 1000.0)],
    ids=lambda s: s.kind.value,
)
def test_a_map_beside_a_1000_m_obstacle(shape, rng):
    """A map build with a huge obstacle whose surface passes 0.45 m from the robot's base
    completes quickly and is certified."""
    from map_checks import assert_certified, setup

    from cspace_planner.engine.build import build_cspace
    from cspace_planner.model.geometry import pose_from_xyz_rpy
    from cspace_planner.model.scene import Obstacle, Scene

    chain, _ = setup("paper_arm-paper_case")
    # the shape's surface point nearest the base (its +x side, or the cone's slant) at x = -0.45
    if shape.kind is ShapeKind.CONE:
        pose = pose_from_xyz_rpy((-0.45 - 250.0 * np.sqrt(2.0), 0.0, 0.0), (0.0, np.pi / 4, 0.0))
    else:
        pose = pose_from_xyz_rpy((-0.45 - 1000.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    scene = Scene(obstacles=(Obstacle("huge", shape, pose),))
    cmap = build_cspace(chain, scene, resolution=24)
    assert 0.05 < cmap.free_fraction < 0.95
    assert assert_certified(chain, scene, cmap, rng, n_uniform=2000, n_boundary=2000) > 0
