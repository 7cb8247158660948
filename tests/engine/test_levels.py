"""The prefix-motion bound of a level (levels.motion_bound) against the motion itself.

For a point fixed in frame F_{k-1} (where level k evaluates body k), the prefix joints
moving anywhere inside one cell must never move it further than the bound computed at the
cell centre. The reference is forward kinematics at the cell's corners and at random
configurations inside it, not the bound's own algebra.
"""

import numpy as np
import pytest

from cspace_planner.engine.levels import motion_bound, plan_level
from cspace_planner.engine.options import EngineOptions
from cspace_planner.io.bundled import data_dir
from cspace_planner.io.robot import load_robot


def _axes(chain, k, frames):
    """The prefix joints' axes (point, unit direction) in the world at the frames of one configuration."""
    return [(frames[j][:3, :3] @ chain.axis_points[j] + frames[j][:3, 3], frames[j][:3, 2]) for j in range(k - 1)]


def _moved(chain, k, c, deltas, local):
    """World positions (s, m, 3) of points fixed in F_{k-1} with the prefix joints at c + deltas."""
    Q = np.repeat(c[None], len(deltas), axis=0)
    Q[:, : k - 1] += deltas
    fq = chain.fk(Q)[:, k - 1]
    return np.einsum("sij,mj->smi", fq[:, :3, :3], local) + fq[:, None, :3, 3]


CASES = [  # robot, level k, resolution: coarse cells make the second-order terms count
    ("arm6.urdf", 3, (24, 16, 20, 12, 12, 12)),
    ("arm6.urdf", 6, (40, 30, 30, 20, 20, 20)),
    ("paper_arm.urdf", 3, (16, 16, 16)),
    ("scara.urdf", 4, (20, 20, 10, 20)),  # a prismatic joint in the prefix
]


@pytest.mark.parametrize("robot,k,res", CASES)
def test_bound_covers_every_motion_inside_the_cell(robot, k, res):
    chain = load_robot(data_dir("robots") / robot)
    lower = np.where(np.isfinite(chain.lower), chain.lower, -np.pi)
    upper = np.where(np.isfinite(chain.upper), chain.upper, np.pi)
    level = plan_level(chain, k, lower, upper, np.asarray(res), EngineOptions())
    h = level.halves
    rng = np.random.default_rng(k)
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * (k - 1), indexing="ij")).reshape(k - 1, -1).T
    tighter = 0
    for _ in range(12):
        c = rng.uniform(lower, upper)
        f0 = chain.fk(c)
        local = rng.uniform(-1.0, 1.0, size=(64, 3))  # points fixed in F_{k-1}, up to ~1.7 m out
        pts = (f0[k - 1][:3, :3] @ local.T).T + f0[k - 1][:3, 3]
        bound = motion_bound(level, pts, _axes(chain, k, f0))
        # the sum bound: every joint's own travel, h_j times the distance to its axis (the axis
        # distance from the point-line formula, not from the code under test)
        l1 = sum(
            h[j] * (np.linalg.norm(np.cross(u, pts - a), axis=1) if level.prefix_revolute[j] else 1.0)
            for j, (a, u) in enumerate(_axes(chain, k, f0))
        )
        tighter += int(np.sum(bound < 0.95 * l1))
        deltas = np.vstack([corners, rng.uniform(-1.0, 1.0, size=(200, k - 1))]) * h
        worst = np.linalg.norm(_moved(chain, k, c, deltas, local) - pts[None], axis=2).max(axis=0)
        assert np.all(worst <= bound * (1 + 1e-9) + 1e-12), (worst - bound).max()
    if robot.startswith("arm6") or robot == "paper_arm.urdf":
        assert tighter > 0  # the vector bound is not just the sum bound on these arms


def test_second_order_terms_are_needed():
    """The first-order vector part alone is exceeded on coarse cells: the bound's extra terms
    are not decoration (the check above would pass a bound that ignored them only by luck)."""
    chain = load_robot(data_dir("robots") / "arm6.urdf")
    k = 3
    lower, upper = chain.lower, chain.upper
    level = plan_level(chain, k, lower, upper, np.array([6, 4, 6, 6, 6, 6]), EngineOptions())
    rng = np.random.default_rng(0)
    over = 0
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * (k - 1), indexing="ij")).reshape(k - 1, -1).T * level.halves
    for _ in range(20):
        c = rng.uniform(lower, upper)
        f0 = chain.fk(c)
        local = rng.uniform(-1.0, 1.0, size=(64, 3))
        pts = (f0[k - 1][:3, :3] @ local.T).T + f0[k - 1][:3, 3]
        axes = _axes(chain, k, f0)
        w = [level.halves[j] * np.cross(u, pts - a) for j, (a, u) in enumerate(axes)]  # all revolute here
        first = np.sqrt(sum(np.abs(np.sum(w[i] * w[j], axis=1)) for i in range(k - 1) for j in range(k - 1)))
        worst = np.linalg.norm(_moved(chain, k, c, corners, local) - pts[None], axis=2).max(axis=0)
        over += int(np.sum(worst > first))
        assert np.all(worst <= motion_bound(level, pts, axes) * (1 + 1e-9))
    assert over > 0


# -- the level's plan and link profiles, against forward kinematics --------------------------

LEVEL_CASES = [  # robot, level k, resolution (prismatic level: scara's third)
    ("planar_3r.urdf", 3, (24, 24, 30)),
    ("paper_arm.urdf", 2, (20, 30, 20)),
    ("paper_arm.urdf", 3, (20, 20, 36)),
    ("scara.urdf", 3, (20, 20, 12, 10)),
    ("scara.urdf", 4, (20, 20, 6, 40)),
    ("arm6.urdf", 1, (30, 10, 10, 10, 10, 10)),  # joint_1 spans two turns
]


def _solid_points(shape, m, rng):
    """(m, 3) points inside a box, cylinder or sphere, in its frame (None for other shapes)."""
    kind = shape.kind.value
    if kind == "box":
        return (rng.random((m, 3)) - 0.5) * np.asarray(shape.size)
    if kind == "cylinder":
        rho, phi = shape.radius * np.sqrt(rng.random(m)), rng.uniform(0, 2 * np.pi, m)
        return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), (rng.random(m) - 0.5) * shape.length])
    if kind == "sphere":
        v = rng.normal(size=(m, 3))
        return v / np.linalg.norm(v, axis=1, keepdims=True) * shape.radius * rng.random((m, 1)) ** (1 / 3)
    return None


def _link_in_parent_frame(chain, k, q, m, rng):
    """Points of body k's geometry (solid boxes, cylinders, spheres, and their corners and rims)
    in F_{k-1}, with the chain at q (n,): forward kinematics, not the level's own poses."""
    frames = chain.fk(q)
    rel = np.linalg.solve(frames[k - 1], frames[k])  # F_k in F_{k-1}
    out = []
    for g in chain.bodies[k].collisions:
        local = _solid_points(g.shape, m, rng)
        if local is None:
            continue
        if g.shape.kind.value == "box":
            h = np.asarray(g.shape.size) / 2
            local = np.vstack([local, np.array(np.meshgrid(*zip(-h, h), indexing="ij")).reshape(3, -1).T])
        pose = rel @ g.pose
        out.append(local @ pose[:3, :3].T + pose[:3, 3])
    return np.concatenate(out)


def _dh_value(chain, k, q):
    """Joint k's DH variable read off the frames: the angle of x_k about z_{k-1}, or the slide."""
    frames = chain.fk(q)
    rel = np.linalg.solve(frames[k - 1], frames[k])
    if chain.prismatic[k - 1]:
        return float(rel[2, 3])
    return float(np.arctan2(rel[1, 0], rel[0, 0]))


def _planned(robot, k, res, size=None):
    """The chain and its level k; with ``size``, bins of that size and obstacle cover, and the
    link profiles of the world class."""
    from cspace_planner.engine.levels import build_profiles, set_bins

    chain = load_robot(data_dir("robots") / robot)
    options = EngineOptions()
    level = plan_level(chain, k, chain.lower.astype(float), chain.upper.astype(float), np.asarray(res), options)
    if size is not None:
        set_bins(level, size, size, 0.0)
        build_profiles(level, chain, [("world", np.ones(len(chain.bodies[k].collisions), bool), 0.0)], options)
    return chain, level


@pytest.mark.parametrize("robot,k,res", LEVEL_CASES)
def test_every_cell_lies_within_the_sweep_of_its_shift(robot, k, res):
    """For q_k anywhere in cell i (its faces included), the DH variable that forward kinematics
    gives lies within ``sweep`` of ``ref + shifts[i] * pitch`` (mod 2 pi for a revolute joint)."""
    chain, level = _planned(robot, k, res, size=0.05)  # bins fix a prismatic level's FFT length
    rng = np.random.default_rng(k)
    j = k - 1
    width = (chain.upper[j] - chain.lower[j]) / res[j]
    assert level.n_cells == res[j] and level.width == pytest.approx(width, rel=1e-15)
    for i in range(res[j]):
        for u in np.r_[0.0, 1.0, rng.random(6)]:
            q = np.clip(np.zeros(chain.n), chain.lower, chain.upper)
            q[j] = chain.lower[j] + (i + u) * width
            off = _dh_value(chain, k, q) - (level.ref + level.shifts[i] * level.pitch)
            if not level.prismatic:
                off = (off + np.pi) % (2 * np.pi) - np.pi
            assert abs(off) <= level.sweep + 1e-12, (i, u, off, level.sweep)


@pytest.mark.parametrize("robot,k,res", LEVEL_CASES)
def test_the_link_extent_holds_body_k_at_every_value_of_its_joint(robot, k, res):
    """Body k in F_{k-1} (forward kinematics at random q_k): within ``reach`` of P_k and ``rho_link``
    of axis k, and inside the link box (its z range slid by the joint's travel, prismatic)."""
    chain, level = _planned(robot, k, res)
    rng = np.random.default_rng(100 + k)
    for q in chain.sample(40, rng):
        pts = _link_in_parent_frame(chain, k, q, 50, rng)
        tol = 1e-9
        if level.prismatic:
            shift = _dh_value(chain, k, q) - level.ref
            pts = pts - [0.0, 0.0, shift]
            assert np.all(pts >= level.link_lo - tol) and np.all(pts <= level.link_hi + tol)
        else:
            assert np.all(np.linalg.norm(pts - level.center, axis=1) <= level.reach + tol)
            assert np.all(np.hypot(pts[:, 0], pts[:, 1]) <= level.rho_link + tol)
            assert np.all((pts[:, 2] >= level.link_lo[2] - tol) & (pts[:, 2] <= level.link_hi[2] + tol))


@pytest.mark.parametrize("robot,k,res", LEVEL_CASES)
def test_the_link_profile_covers_the_link_over_its_cell(robot, k, res):
    """A point within the obstacle cover of body k, with its joint anywhere in ``ref ± sweep``
    (the cell of shift 0), lies in a bin the profile marks occupied at that point's own
    joint-coordinate bin, for every motion level: the correlation at shift 0 counts it. The
    prefix cells are made fine, so that the dilation is about the cover alone."""
    fine = tuple(4096 if i < k - 1 else r for i, r in enumerate(res))
    chain, level = _planned(robot, k, fine, size=0.01)
    assert level.bound_c + level.bound_d * level.reach < 0.2 * level.cover
    rng = np.random.default_rng(200 + k)
    j = k - 1
    dh = chain.dh
    offset = dh.d[j] if level.prismatic else dh.theta[j]
    checked = 0
    for delta in np.r_[-level.sweep, level.sweep, rng.uniform(-level.sweep, level.sweep, 10)]:
        q = np.clip(np.zeros(chain.n), chain.lower, chain.upper)
        q[j] = (level.ref + delta - offset) / dh.sign[j]  # URDF value of DH variable ref + delta
        p = _link_in_parent_frame(chain, k, q, 200, rng)
        step = rng.normal(size=p.shape)
        p = p + step / np.linalg.norm(step, axis=1, keepdims=True) * level.cover * rng.random((len(p), 1))
        if level.prismatic:
            ia = np.floor((p[:, 0] - level.lo_a) / level.size).astype(int)
            ib = np.floor((p[:, 1] - level.lo_b) / level.size).astype(int)
            m = np.floor((p[:, 2] - level.lo_z) / level.pitch).astype(int)
            assert np.all((m >= 0) & (m < level.n_link))
        else:
            ia = np.floor(np.hypot(p[:, 0], p[:, 1]) / level.size).astype(int)
            ib = np.floor((p[:, 2] - level.lo_b) / level.size).astype(int)
            m = np.floor(np.mod(np.arctan2(p[:, 1], p[:, 0]), 2 * np.pi) / level.pitch).astype(int) % level.n_fft
        assert np.all((ia >= 0) & (ia < level.n_a) & (ib >= 0) & (ib < level.n_b))
        for li in range(len(level.motion_levels)):
            group = level.profiles[("world", li)][ia * level.n_b + ib]
            assert np.all(group >= 0)
            assert np.all(level.group_rows[group, m]), (li, delta)
        checked += len(p)
    assert checked > 1000
