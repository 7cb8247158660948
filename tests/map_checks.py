"""Shared checks of C-space maps against the exact reference (python-fcl), for the engine's tests:
the bundled cases, configurations sampled inside free cells near the C-obstacle boundary, and a
scene where a link can be wholly inside an obstacle."""

from __future__ import annotations

import numpy as np
from conftest import ROBOTS, SCENES

from cspace_planner import load_robot, load_scene
from cspace_planner.collision.exact import ExactChecker
from cspace_planner.model.geometry import Shape, pose_from_xyz_rpy
from cspace_planner.model.scene import Obstacle, Scene

# (robot file, load_robot keyword arguments, scene file) — every bundled robot with at most
# four active joints (arm6 with its wrist locked) against each of its bundled scenes
CASES = {
    "planar_2r-maze": ("planar_2r.urdf", {}, "planar_maze.yaml"),
    "planar_3r-maze": ("planar_3r.urdf", {}, "planar_maze.yaml"),
    "paper_arm-paper_case": ("paper_arm.urdf", {}, "paper_case.yaml"),
    "paper_arm-clutter": ("paper_arm.urdf", {}, "clutter.yaml"),
    "arm6_3-shelf": ("arm6.urdf", {"joints": ["joint_1", "joint_2", "joint_3"]}, "shelf.yaml"),
    "arm6_3-clutter": ("arm6.urdf", {"joints": ["joint_1", "joint_2", "joint_3"]}, "clutter.yaml"),
    "scara-bins": ("scara.urdf", {}, "scara_bins.yaml"),
    "paper_arm-tabletop": ("paper_arm.urdf", {}, "tabletop.scene"),  # a MoveIt .scene file
    "paper_arm-workcell_mesh": ("paper_arm.urdf", {}, "workcell_mesh.yaml"),  # STL mesh obstacles
}


def setup(case):
    urdf, kwargs, scene_file = CASES[case]
    chain = load_robot(ROBOTS / urdf, **kwargs)
    scene = load_scene(SCENES / scene_file)
    return chain, scene


def boundary_free_cells(cmap) -> np.ndarray:
    """(c, n) int — free cells with a colliding face neighbour (wrapping on continuous joints)."""
    free = cmap.free
    touch = np.zeros_like(free)
    for axis in range(free.ndim):
        for step in (1, -1):
            nb = np.roll(free, step, axis=axis)
            if not cmap.wrap[axis]:  # no neighbour beyond the limits
                edge = [slice(None)] * free.ndim
                edge[axis] = 0 if step == 1 else -1
                nb[tuple(edge)] = True
            touch |= free & ~nb
    return np.argwhere(touch)


def samples_in_cells(cmap, cells, m, rng) -> np.ndarray:
    """(m, n) configurations inside the given cells: half uniform, half pressed against faces/corners."""
    pick = cells[rng.integers(0, len(cells), size=m)]
    lo = cmap.lower + pick * cmap.cell_size
    u = rng.random((m, cmap.ndim))
    half = m // 2
    snap = rng.random((half, cmap.ndim)) < 0.5  # some coordinates to a face (0 or 1, or within 1e-9)
    u[:half][snap] = rng.choice([0.0, 1.0, 1e-9, 1 - 1e-9], size=int(snap.sum()))
    return np.minimum(lo + u * cmap.cell_size, cmap.upper)


def assert_certified(chain, scene, cmap, rng, *, n_uniform, n_boundary, padding=0.0, **exact_kwargs):
    """Whenever the exact checker reports a collision, the map must not say free."""
    exact = ExactChecker(chain, scene, padding=padding, **exact_kwargs)
    Q = chain.sample(n_uniform, rng)
    cells = boundary_free_cells(cmap)
    if len(cells):
        Q = np.vstack([Q, samples_in_cells(cmap, cells, n_boundary, rng)])
    free = cmap.is_free_batch(Q)
    missed = free & exact.in_collision_batch(np.where(free[:, None], Q, chain.lower))
    assert not missed.any(), "map says free, exact checker says collision at %s" % Q[missed][:5]
    return int(free.sum())


def hanging_sphere_in_vault(tmp_path):
    """Link 2 is a sphere hanging off the elbow (not touching link 1), and a big box swallows it
    for some configurations while link 1 stays outside: (chain, scene)."""
    from urdf_factory import joint_xml, robot_xml

    def link(name, geom, xyz):
        return '<link name="%s"><collision><origin xyz="%s"/><geometry>%s</geometry></collision></link>' % (
            name,
            xyz,
            geom,
        )

    links = [
        link("base", '<cylinder radius="0.05" length="0.1"/>', "0 0 0.05"),
        link("l1", '<box size="0.3 0.04 0.04"/>', "0.15 0 0"),
        link("l2", '<sphere radius="0.05"/>', "0.45 0 0"),
    ]
    joints = [
        joint_xml("j1", "revolute", "base", "l1", (0, 0, 0.3), (0, 0, 0), (0, 0, 1), (-3.0, 3.0)),
        joint_xml("j2", "revolute", "l1", "l2", (0.3, 0, 0), (0, 0, 0), (0, 0, 1), (-3.0, 3.0)),
    ]
    path = tmp_path / "hanging.urdf"
    path.write_text(robot_xml(links, joints))
    box = Obstacle("vault", Shape.box((0.5, 0.5, 0.4)), pose_from_xyz_rpy((0.0, 0.62, 0.3)))
    return load_robot(path), Scene(obstacles=(box,), queries=(), source=None)
