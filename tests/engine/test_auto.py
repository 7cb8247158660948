"""The 'auto' resolution (engine.auto) against forward kinematics and the exact checker.

The rule: every cell of a prefix joint moves the robot about as far as every other, the last
joint's cells half as far, within a budget of rows of the last level. The references: the
largest displacement of the robot's collision geometry when one joint moves by one cell,
measured by forward kinematics at random configurations; the rows budget counted on the
cells; an auto map checked by python-fcl.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOTS, SCENES
from urdf_factory import joint_xml, link_xml, robot_xml

from cspace_planner import EngineOptions, ExactChecker, build_cspace, load_robot, load_scene
from cspace_planner.engine.auto import AUTO_BIN_BUDGET, ROW_BUDGET, auto_options, auto_resolution, is_auto, resolve
from cspace_planner.model.geometry import ShapeKind

ROBOT_CASES = {
    "planar_3r": ("planar_3r.urdf", {}),
    "paper_arm": ("paper_arm.urdf", {}),
    "scara": ("scara.urdf", {}),  # a prismatic joint, its cells at the lower clip (8)
    "arm6_3": ("arm6.urdf", {"joints": ["joint_1", "joint_2", "joint_3"]}),  # joint_1 spans two turns
}


def geometry_points(chain, q):
    """(m, p, 3) world points of the collision geometry of bodies 1 ... n at configurations q
    (m, n): box corners, cylinder rims, sphere poles, mesh vertices."""
    frames = chain.fk(q)
    out = []
    for b in range(1, chain.n + 1):
        for g in chain.bodies[b].collisions:
            s = g.shape
            if s.kind is ShapeKind.BOX:
                h = np.asarray(s.size) / 2
                local = np.array(np.meshgrid(*zip(-h, h), indexing="ij")).reshape(3, -1).T
            elif s.kind in (ShapeKind.CYLINDER, ShapeKind.CONE):
                a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
                ring = np.column_stack([s.radius * np.cos(a), s.radius * np.sin(a)])
                local = np.vstack([np.column_stack([ring, np.full(16, z)]) for z in (-s.length / 2, s.length / 2)])
            elif s.kind is ShapeKind.SPHERE:
                local = np.vstack([np.eye(3), -np.eye(3)]) * s.radius
            else:
                local = np.asarray(s.vertices)
            pose = frames[:, b] @ g.pose
            out.append(np.einsum("mij,pj->mpi", pose[:, :3, :3], local) + pose[:, None, :3, 3])
    return np.concatenate(out, axis=1)


def motion_per_cell(chain, cells, rng, m=300):
    """Per joint: the largest displacement of any geometry point when that joint alone moves by
    one cell, over m random configurations (forward kinematics)."""
    width = (chain.upper - chain.lower) / np.asarray(cells)
    q = chain.sample(m, rng)
    q[:, chain.prismatic] = np.minimum(q[:, chain.prismatic], (chain.upper - width)[chain.prismatic])
    base = geometry_points(chain, q)
    out = []
    for j in range(chain.n):
        moved = q.copy()
        moved[:, j] += width[j]
        out.append(float(np.linalg.norm(geometry_points(chain, moved) - base, axis=2).max()))
    return np.array(out)


@pytest.mark.parametrize("case", sorted(ROBOT_CASES))
def test_prefix_cells_move_the_robot_alike_and_the_last_joints_half_as_far(case, rng):
    name, kwargs = ROBOT_CASES[case]
    chain = load_robot(ROBOTS / name, **kwargs)
    cells = np.array(auto_resolution(chain))
    assert cells.dtype.kind == "i" and np.all((cells >= 8) & (cells <= 1024)), cells
    motion = motion_per_cell(chain, cells, rng)
    unclipped = [j for j in range(chain.n - 1) if not chain.prismatic[j] and 8 < cells[j] < 1024]
    prefix = motion[unclipped]
    assert len(prefix) >= 2 and prefix.max() <= 1.5 * prefix.min(), motion
    assert 0.35 * prefix.mean() <= motion[-1] <= 0.65 * prefix.mean(), motion


@pytest.mark.parametrize("case", ["planar_3r", "paper_arm", "arm6_3"])
def test_the_last_level_has_about_the_row_budget(case):
    """The rows of the last level (the prefix cells), one turn of every joint counted once."""
    name, kwargs = ROBOT_CASES[case]
    chain = load_robot(ROBOTS / name, **kwargs)
    cells = np.array(auto_resolution(chain), dtype=float)
    turns = np.where(chain.prismatic, 1.0, np.maximum(1.0, (chain.upper - chain.lower) / (2 * np.pi)))
    rows = np.prod(cells[:-1] / turns[:-1])
    assert 0.9 * ROW_BUDGET[chain.n] <= rows <= 1.1 * ROW_BUDGET[chain.n], rows


def _three_joints(path, first_limits):
    """A 3R arm: a vertical base joint with the given limits, two parallel joints at right
    angles to it, 0.4 m links."""
    links = [link_xml("base")] + [link_xml("l%d" % i, '<box size="0.05 0.05 0.4"/>') for i in (1, 2, 3)]
    joints = [
        joint_xml("j1", "revolute", "base", "l1", xyz=(0, 0, 0.1), limits=first_limits),
        joint_xml("j2", "revolute", "l1", "l2", xyz=(0, 0, 0.4), axis=(0, 1, 0)),
        joint_xml("j3", "revolute", "l2", "l3", xyz=(0, 0, 0.4), axis=(0, 1, 0)),
    ]
    path.write_text(robot_xml(links, joints))
    return load_robot(path)


def test_a_joint_over_two_turns_keeps_the_per_turn_density(tmp_path):
    """Widening a joint from one turn to two doubles its cells (an even count, the same cells
    on each turn) and changes no other joint's."""
    one = auto_resolution(_three_joints(tmp_path / "one.urdf", (-np.pi, np.pi)))
    two = auto_resolution(_three_joints(tmp_path / "two.urdf", (-2 * np.pi, 2 * np.pi)))
    assert two[0] == 2 * one[0] and two[1:] == one[1:], (one, two)


def test_auto_is_any_case_and_resolve_keeps_given_options():
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    assert all(is_auto(v) for v in ("auto", "AUTO", " Auto ", None))
    assert not any(is_auto(v) for v in ("autox", 64, (32, 32, 32), ""))
    cells, options = resolve(chain, "Auto", None)
    assert cells == auto_resolution(chain) and options == EngineOptions(pairs_per_cell=AUTO_BIN_BUDGET[3])
    mine = EngineOptions(pairs_per_cell=12.0)
    assert resolve(chain, "auto", mine) == (cells, mine)
    assert resolve(chain, 40, None) == (40, None)
    assert auto_options(load_robot(ROBOTS / "planar_2r.urdf")) is None  # 2 joints: the engine's default


def test_an_auto_map_is_certified(rng):
    """build_cspace(resolution="auto") builds the auto cells, and python-fcl finds no collision in
    its free cells (configurations uniform and inside the free cells that touch colliding ones)."""
    chain = load_robot(ROBOTS / "planar_2r.urdf")
    scene = load_scene(SCENES / "planar_maze.yaml")
    cmap = build_cspace(chain, scene, resolution="auto")
    assert list(cmap.shape) == auto_resolution(chain) and 0.05 < cmap.free_fraction < 0.95
    free = cmap.free
    touch = np.zeros_like(free)
    for axis in range(2):
        for step in (1, -1):
            touch |= free & ~np.roll(free, step, axis=axis)
    cells = np.argwhere(touch)
    pick = cells[rng.integers(0, len(cells), 3000)]
    u = rng.random((3000, 2))
    u[:1500][rng.random((1500, 2)) < 0.5] = 1e-9
    Q = np.vstack([chain.sample(2000, rng), cmap.lower + (pick + u) * cmap.cell_size])
    ok = cmap.is_free_batch(Q)
    assert ok.sum() > 3000
    assert not ExactChecker(chain, scene).in_collision_batch(Q[ok]).any()
