"""The prefix-motion bound of a level (levels.motion_bound) against the motion itself.

For a point fixed in frame F_{k-1} (where level k evaluates body k), the prefix joints
moving anywhere inside one cell must never move it further than the bound computed at the
cell centre. The reference is forward kinematics at the cell's corners and at random
configurations inside it, not the bound's own algebra.
"""

import numpy as np
import pytest

from cspace_planner.io.bundled import data_dir
from cspace_planner.engine.levels import motion_bound, plan_level
from cspace_planner.engine.options import EngineOptions
from cspace_planner.io.robot import load_robot


def _axes(chain, k, frames):
    """The prefix joints' axes (point, unit direction) in the world at the frames of one configuration."""
    return [(frames[j][:3, :3] @ chain.axis_points[j] + frames[j][:3, 3], frames[j][:3, 2]) for j in range(k - 1)]


def _moved(chain, k, c, deltas, local):
    """World positions (s, m, 3) of points fixed in F_{k-1} with the prefix joints at c + deltas."""
    Q = np.repeat(c[None], len(deltas), axis=0)
    Q[:, :k - 1] += deltas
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
        l1 = sum(h[j] * (np.linalg.norm(np.cross(u, pts - a), axis=1) if level.prefix_revolute[j] else 1.0)
                 for j, (a, u) in enumerate(_axes(chain, k, f0)))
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
