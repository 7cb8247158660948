"""kinematics: the lever geometry of a chain (JointOrigins, joint_levers) against forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOTS
from urdf_factory import random_chain

from cspace_planner import load_robot
from cspace_planner.model.kinematics import JointOrigins, joint_levers, joint_origins


def _chains(tmp_path, rng, count=12):
    out = [load_robot(ROBOTS / name) for name in ("paper_arm.urdf", "scara.urdf", "planar_3r.urdf")]
    for t in range(count):
        n = int(rng.integers(2, 6))
        kinds = list(rng.choice(["revolute", "prismatic", "continuous"], size=n, p=[0.6, 0.25, 0.15]))
        f = tmp_path / ("r%d.urdf" % t)
        f.write_text(random_chain(rng, kinds, style=("skew", "parallel", "intersecting")[t % 3]))
        out.append(load_robot(f))
    return out


def _axis_distance(p, point_on_axis, direction):
    v = p - point_on_axis
    return float(np.linalg.norm(v - np.dot(v, direction) * direction))


def test_joint_origin_bounds_hold_at_every_configuration(tmp_path, rng):
    for chain in _chains(tmp_path, rng):
        origins = joint_origins(chain)
        n = chain.n
        assert origins.points.shape == (n, 3) and origins.links.shape == origins.offsets.shape == (n - 1,)
        frames0 = chain.fk(np.zeros(n))
        for i in range(n):  # the points are the URDF joint origins at q = 0
            np.testing.assert_allclose(origins.points[i], (frames0[i] @ np.append(chain.axis_points[i], 1))[:3])
        for q in chain.sample(200, rng):
            frames = chain.fk(q)
            pts = [(frames[i] @ np.append(chain.axis_points[i], 1.0))[:3] for i in range(n)]
            dirs = [frames[i][:3, 2] for i in range(n)]
            for i in range(n - 1):
                assert np.linalg.norm(pts[i + 1] - pts[i]) <= origins.links[i] + 1e-9
            for j in range(n):
                for m in range(j, n):
                    assert _axis_distance(pts[m], pts[j], dirs[j]) <= origins.axis_to_origin(j, m) + 1e-9


def test_joint_levers_bound_every_collision_point_distance_from_the_axes(tmp_path, rng):
    """R_j >= the distance from joint j's axis of every corner of the boxes of bodies j+1 ... n."""
    from cspace_planner.model.geometry import ShapeKind

    checked = 0
    for chain in _chains(tmp_path, rng, count=6):
        levers = joint_levers(chain)
        assert np.all(levers[chain.prismatic] == 1.0)
        for q in chain.sample(100, rng):
            frames = chain.fk(q)
            for j in np.flatnonzero(~chain.prismatic):
                p = (frames[j] @ np.append(chain.axis_points[j], 1.0))[:3]
                for b in range(j + 1, chain.n + 1):
                    for g in chain.bodies[b].collisions:
                        if g.shape.kind is not ShapeKind.BOX:
                            continue
                        half = np.asarray(g.shape.size) / 2
                        local = np.array(np.meshgrid(*zip(-half, half), indexing="ij")).reshape(3, -1).T
                        pose = frames[b] @ g.pose
                        for c in local @ pose[:3, :3].T + pose[:3, 3]:
                            assert _axis_distance(c, p, frames[j][:3, 2]) <= levers[j] + 1e-9
                            checked += 1
    assert checked > 10000


def test_link_sum_adds_left_to_right_from_start():
    """The bounds are sums in a fixed order (maps depend on their last bit): 1 + 2^-53 + 2^-53
    added left to right is 1, where an exact or pairwise sum gives 1 + 2^-52."""
    tiny = 2.0**-53
    o = JointOrigins(points=np.zeros((4, 3)), links=np.array([1.0, tiny, tiny]), offsets=np.array([0.5, 0.0, 0.0]))
    assert o.link_sum(0, 3) == 1.0
    assert o.link_sum(1, 3, start=1.0) == 1.0
    assert o.link_sum(2, 2, start=0.25) == 0.25
    assert o.axis_to_origin(0, 0) == 0.0
    assert o.axis_to_origin(0, 1) == 0.5
    assert o.axis_to_origin(0, 3) == 0.5 + (tiny + tiny)


@pytest.mark.parametrize("name", ["paper_arm.urdf", "arm6.urdf"])
def test_prefix_bound_and_levers_share_the_axis_bounds(name):
    from cspace_planner.engine.levels import prefix_bound

    chain = load_robot(ROBOTS / name)
    origins = joint_origins(chain)
    for k in range(2, chain.n + 1):
        _, _, bounds = prefix_bound(chain, k, np.full(chain.n, 0.1))
        assert [float(b) for b in bounds] == [origins.axis_to_origin(j, k - 1) for j in range(k - 1)]


# -- DH frames from joint axes, against the product of exponentials -------------------------


def _screw(point, direction, value, prismatic):
    """(4, 4) — the rigid motion of joint value ``value`` about (or along) the axis through
    ``point`` with unit ``direction``: Rodrigues' rotation, or a translation."""
    t = np.eye(4)
    if prismatic:
        t[:3, 3] = value * direction
        return t
    k = np.array([[0, -direction[2], direction[1]], [direction[2], 0, -direction[0]], [-direction[1], direction[0], 0]])
    r = np.eye(3) + np.sin(value) * k + (1 - np.cos(value)) * (k @ k)
    t[:3, :3], t[:3, 3] = r, point - r @ point
    return t


def _random_axes(rng, n, style):
    points = rng.uniform(-0.5, 0.5, (n, 3))
    dirs = rng.normal(size=(n, 3))
    if style == "parallel":
        dirs[:] = dirs[0]
    elif style == "intersecting":  # each axis through the previous one's origin
        for k in range(1, n):
            points[k] = points[k - 1] + rng.uniform(-0.3, 0.3) * dirs[k - 1] / np.linalg.norm(dirs[k - 1])
    elif style == "nearly_parallel":
        dirs[1:] = dirs[0] + 1e-7 * rng.normal(size=(n - 1, 3))
    return points, dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


@pytest.mark.parametrize("style", ["skew", "parallel", "intersecting", "nearly_parallel"])
def test_dh_frames_follow_the_joint_axes_at_every_configuration(style):
    """The DH chain from ``dh_from_axes`` moves like the axes themselves: at random joint values,
    F_k(q) (forward kinematics of the table) equals the product of the first k joint screws
    applied to F_k at q = 0, and the frames sit on their axes (z_k along axis k+1, origin on it;
    x_k normal to z_{k-1} and z_k)."""
    from cspace_planner.model.kinematics import dh_from_axes, forward

    rng = np.random.default_rng(sum(map(ord, style)))
    for _ in range(10):
        n = int(rng.integers(2, 6))
        points, dirs = _random_axes(rng, n, style)
        prismatic = rng.random(n) < 0.3
        base, table, frames = dh_from_axes(points, dirs, prismatic)
        np.testing.assert_allclose(base, frames[0], atol=1e-12)
        for k in range(n):
            z = frames[k][:3, 2]
            np.testing.assert_allclose(z, dirs[k], atol=1e-9)
            v = frames[k][:3, 3] - points[k]
            assert np.linalg.norm(v - np.dot(v, dirs[k]) * dirs[k]) < 1e-6  # the origin is on axis k+1
            if k >= 1:
                assert abs(np.dot(frames[k][:3, 0], dirs[k - 1])) < 1e-6 and abs(np.dot(frames[k][:3, 0], z)) < 1e-9
        for q in rng.uniform(-np.pi, np.pi, (5, n)):
            got = forward(base, table, q)
            moved = np.eye(4)
            for k in range(n + 1):
                np.testing.assert_allclose(got[k], moved @ frames[k], atol=1e-6)
                if k < n:
                    moved = moved @ _screw(points[k], dirs[k], q[k], prismatic[k])
                    theta, d = table.variables(q)
                    value = d[k] if prismatic[k] else theta[k]
                    np.testing.assert_allclose(
                        table.joint_transform(k, value), np.linalg.solve(got[k], got[k + 1]), atol=1e-7
                    )
