"""The prefix-motion bound of a level (levels.motion_bound) against the motion itself.

For a point fixed in frame F_{k-1} (where level k evaluates body k), the prefix joints
moving anywhere inside one cell must never move it further than the bound computed at the
cell centre. The reference is forward kinematics at the cell's corners and at random
configurations inside it, not the bound's own algebra.
"""

import numpy as np
import pytest

from cspace_planner.data import data_dir
from cspace_planner.levels import motion_bound, plan_level
from cspace_planner.options import EngineOptions
from cspace_planner.robot import load_robot


def _vectors(chain, level, frames, pts):
    """distances (m, k-1) and turn vectors (k-1, 3, m) of world points to the prefix axes,
    as rows.LevelRows._motion_level forms them (here in the world frame)."""
    k = level.k
    dist = np.empty((len(pts), k - 1))
    turns = np.empty((k - 1, 3, len(pts)))
    for jj in range(k - 1):
        a = frames[jj][:3, :3] @ chain.axis_points[jj] + frames[jj][:3, 3]
        u = frames[jj][:3, 2]
        v = pts - a
        dist[:, jj] = np.linalg.norm(v - np.outer(v @ u, u), axis=1)
        h = level.halves[jj]
        turns[jj] = (h * np.cross(u, v)).T if level.prefix_revolute[jj] else (h * u)[:, None]
    return dist, turns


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
        dist, turns = _vectors(chain, level, f0, pts)
        bound = motion_bound(level, dist, turns)
        l1 = motion_bound(level, dist)
        assert np.all(bound <= l1 + 1e-15)
        tighter += int(np.sum(bound < 0.95 * l1))
        deltas = np.vstack([corners, rng.uniform(-1.0, 1.0, size=(200, k - 1))]) * h
        Q = np.repeat(c[None], len(deltas), axis=0)
        Q[:, :k - 1] += deltas
        fq = chain.fk(Q)[:, k - 1]  # (s, 4, 4)
        moved = np.einsum("sij,mj->smi", fq[:, :3, :3], local) + fq[:, None, :3, 3]
        worst = np.linalg.norm(moved - pts[None], axis=2).max(axis=0)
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
        dist, turns = _vectors(chain, level, f0, pts)
        first = np.sqrt(sum(np.abs(np.einsum("dm,dm->m", turns[i], turns[j]))
                            for i in range(k - 1) for j in range(k - 1)))
        Q = np.repeat(c[None], len(corners), axis=0)
        Q[:, :k - 1] += corners
        fq = chain.fk(Q)[:, k - 1]
        moved = np.einsum("sij,mj->smi", fq[:, :3, :3], local) + fq[:, None, :3, 3]
        worst = np.linalg.norm(moved - pts[None], axis=2).max(axis=0)
        over += int(np.sum(worst > first))
        assert np.all(worst <= motion_bound(level, dist, turns) * (1 + 1e-9))
    assert over > 0
