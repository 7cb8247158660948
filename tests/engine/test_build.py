"""The deconstruction engine against the exact checker: no missed collision, ever.

Every claim is checked against ``ExactChecker`` (python-fcl on the chain's own
primitives), an independent reference: configurations drawn uniformly, and
configurations drawn inside the free cells that touch the C-obstacle boundary
(uniformly inside, and pressed against the cell faces and corners).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import ROBOTS, SCENES, example_robot_data, in_ci
from map_checks import CASES, assert_certified, hanging_sphere_in_vault, setup
from scene_factory import random_scene

from cspace_planner import BuildError, EngineOptions, RobotModelError, load_robot, load_scene
from cspace_planner.collision.exact import ExactChecker
from cspace_planner.engine.build import build_cspace
from cspace_planner.engine.cache import cached_map
from cspace_planner.model.geometry import Shape, pose_from_xyz_rpy
from cspace_planner.model.scene import Obstacle, Scene


def resolution_for(chain, n_cells):
    """About ``n_cells`` cells per turn for revolute joints (two turns: twice as many), and
    a quarter of that for prismatic ones and for joints after the third."""
    span = np.where(chain.prismatic, np.pi / 2, chain.upper - chain.lower)
    span[3:] = np.minimum(span[3:], np.pi / 2)
    return tuple(int(max(4, round(n_cells * s / (2 * np.pi)))) for s in span)


@pytest.mark.parametrize("case", ["planar_3r-maze", "paper_arm-paper_case", "arm6_3-shelf", "paper_arm-workcell_mesh"])
def test_no_missed_collisions_quick(case, rng):
    chain, scene = setup(case)
    cmap = build_cspace(chain, scene, resolution=resolution_for(chain, 48 if chain.n < 4 else 16))
    assert 0.0 < cmap.free_fraction < 1.0
    assert assert_certified(chain, scene, cmap, rng, n_uniform=4000, n_boundary=4000) > 0


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_no_missed_collisions_exhaustive(case):
    chain, scene = setup(case)
    rng = np.random.default_rng(sum(map(ord, case)))
    resolutions = (32, 48) if chain.n == 4 else (48, 96)
    for res in resolutions:
        cmap = build_cspace(chain, scene, resolution=resolution_for(chain, res))
        assert_certified(chain, scene, cmap, rng, n_uniform=100_000, n_boundary=100_000)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["planar_3r-maze", "arm6_3-shelf", "paper_arm-workcell_mesh", "paper_arm-tabletop"])
def test_no_missed_collisions_on_the_auto_maps(case):
    """The maps the command line builds by default (resolution "auto": its cells and, for 3
    joints, its larger bin budget: finer link bins and a denser obstacle cover)."""
    from cspace_planner.engine.auto import AUTO_BIN_BUDGET, auto_resolution

    chain, scene = setup(case)
    rng = np.random.default_rng(sum(map(ord, case)) + 7)
    cmap = build_cspace(chain, scene, resolution="auto")
    assert cmap.shape == tuple(auto_resolution(chain))
    assert cmap.stats["options"]["pairs_per_cell"] == AUTO_BIN_BUDGET[3]
    assert 0.0 < cmap.free_fraction < 1.0
    assert_certified(chain, scene, cmap, rng, n_uniform=100_000, n_boundary=100_000)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_no_missed_collisions_random_scenes(seed):
    rng = np.random.default_rng(1000 + seed)
    name = ["paper_arm.urdf", "planar_3r.urdf", "arm6.urdf", "paper_arm.urdf"][seed]
    kwargs = {"joints": ["joint_1", "joint_2", "joint_3"]} if name == "arm6.urdf" else {}
    chain = load_robot(ROBOTS / name, **kwargs)
    scene = random_scene(
        rng,
        n=10,
        reach=0.9 if name != "arm6.urdf" else 1.1,
        z_range=(0.2, 0.4) if name.startswith("planar") else (-0.8, 1.2),
    )
    cmap = build_cspace(chain, scene, resolution=48)
    assert_certified(chain, scene, cmap, rng, n_uniform=100_000, n_boundary=100_000)


# Real robots with STL collision meshes (example-robot-data), three joints active and the rest
# locked, with the robot's own MoveIt SRDF as a user would pass it. Their meshes sit close
# together (the UR5's upper arm passes 6-17 mm from its base), so without the SRDF's
# disabled pairs a certified map at these cell sizes is all colliding.
MESH_ROBOTS = {
    "ur5": (
        "ur_description/urdf/ur5_robot.urdf",
        "ur_description/srdf/ur5.srdf",
        ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"],
    ),
    "panda": (
        "panda_description/urdf/panda.urdf",
        "panda_description/srdf/panda.srdf",
        ["panda_joint1", "panda_joint2", "panda_joint4"],
    ),
}


def mesh_robot(name):
    root = example_robot_data()
    assert root is not None, "example-robot-data must be installed in CI (test extra)"
    urdf, srdf, joints = MESH_ROBOTS[name]
    chain = load_robot(root / urdf, joints=joints)
    assert any(g.shape.kind.value == "mesh" for b in chain.bodies[1:] for g in b.collisions)
    return chain, root / srdf


@pytest.mark.skipif(example_robot_data() is None and not in_ci(), reason="example-robot-data not installed")
@pytest.mark.parametrize("name", sorted(MESH_ROBOTS))
def test_real_mesh_robots_quick(name, rng):
    chain, srdf = mesh_robot(name)
    scene = load_scene(SCENES / "clutter.yaml")
    cmap = build_cspace(chain, scene, resolution=resolution_for(chain, 48), srdf=srdf)
    assert 0.05 < cmap.free_fraction < 1.0  # certified, and still useful
    assert assert_certified(chain, scene, cmap, rng, n_uniform=4000, n_boundary=4000, srdf=srdf) > 0


@pytest.mark.skipif(example_robot_data() is None and not in_ci(), reason="example-robot-data not installed")
def test_all_colliding_map_says_why(capsys, tmp_path, monkeypatch):
    from cspace_planner.cli.main import main

    chain, srdf = mesh_robot("ur5")
    cmap = build_cspace(chain, Scene([]), resolution=48)  # no SRDF: base and upper arm "collide" everywhere
    assert cmap.free_fraction == 0.0
    (warning,) = cmap.stats["warnings"]
    assert "level 2 (shoulder_lift_joint, body upper_arm_link)" in warning and "SRDF" in warning
    assert build_cspace(chain, Scene([]), resolution=48, srdf=srdf).free_fraction > 0.3
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    empty = tmp_path / "empty.yaml"
    empty.write_text("obstacles: []\n")
    assert (
        main(
            [
                "build",
                str(chain.source),
                "--scene",
                str(empty),
                "--joints",
                ",".join(chain.joint_names),
                "--resolution",
                "48",
                "--no-cache",
                "--quiet",
            ]
        )
        == 0
    )
    assert "warning: every cell still free before level 2" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.skipif(example_robot_data() is None and not in_ci(), reason="example-robot-data not installed")
@pytest.mark.parametrize("name", sorted(MESH_ROBOTS))
def test_real_mesh_robots_exhaustive(name):
    chain, srdf = mesh_robot(name)
    rng = np.random.default_rng(sum(map(ord, name)))
    for scene_file in ("clutter.yaml", "paper_case.yaml"):
        scene = load_scene(SCENES / scene_file)
        cmap = build_cspace(chain, scene, resolution=resolution_for(chain, 64), srdf=srdf)
        assert cmap.free_fraction > 0.05
        assert_certified(chain, scene, cmap, rng, n_uniform=100_000, n_boundary=100_000, srdf=srdf)


def test_user_limits_give_a_certified_map_of_the_narrower_box(rng):
    limits = {"joint_1": (-1.0, 2.0), "joint_3": (-1.5, 1.5)}  # joint_3 is continuous in the URDF
    chain = load_robot(ROBOTS / "planar_3r.urdf", limits=limits)
    scene = load_scene(SCENES / "planar_maze.yaml")
    cmap = build_cspace(chain, scene, resolution=48)
    np.testing.assert_allclose(cmap.lower, chain.lower)
    np.testing.assert_allclose(cmap.upper, chain.upper)
    assert not cmap.wrap.any() and 0.0 < cmap.free_fraction < 1.0
    assert not cmap.is_free([2.1, 0.0, 0.0]) and not cmap.is_free([0.0, 0.0, 1.6])  # outside the new limits
    assert assert_certified(chain, scene, cmap, rng, n_uniform=4000, n_boundary=4000) > 0


def test_margin_and_self_collision_settings(rng):
    chain = load_robot(ROBOTS / "planar_3r.urdf")
    scene = load_scene(SCENES / "planar_maze.yaml")
    base = build_cspace(chain, scene, resolution=32)
    padded = build_cspace(chain, scene, resolution=32, margin=0.03)
    assert np.all(base.free >= padded.free) and padded.free_fraction < base.free_fraction
    assert_certified(chain, scene, padded, rng, n_uniform=3000, n_boundary=3000, padding=0.03)
    no_self = build_cspace(chain, scene, resolution=32, self_collision=False)
    assert np.all(no_self.free >= base.free) and no_self.free_fraction > base.free_fraction
    allowed = build_cspace(chain, scene, resolution=32, allowed_pairs=[("link_1", "link_3")])
    assert np.all(allowed.free >= base.free)
    assert_certified(chain, scene, allowed, rng, n_uniform=3000, n_boundary=3000, allowed_pairs=[("link_1", "link_3")])


def brute_force_colliding(chain, scene, cmap, per_axis=8, **kwargs) -> np.ndarray:
    """Reference C-obstacle, cell by cell: ExactChecker on a dense lattice inside every cell
    (per_axis^n points) plus the cell's corners; True where any of them collides."""
    exact = ExactChecker(chain, scene, **kwargs)
    n = cmap.ndim
    t = (np.arange(per_axis) + 0.5) / per_axis
    lattice = np.array(np.meshgrid(*([t] * n), indexing="ij")).reshape(n, -1).T
    corners = np.array(np.meshgrid(*([[0.0, 1.0]] * n), indexing="ij")).reshape(n, -1).T
    offsets = np.vstack([lattice, corners])
    cells = np.argwhere(np.ones(cmap.shape, bool))
    Q = np.minimum((cmap.lower + (cells[:, None, :] + offsets[None]) * cmap.cell_size).reshape(-1, n), cmap.upper)
    return exact.in_collision_batch(Q).reshape(len(cells), -1).any(axis=1).reshape(cmap.shape)


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_fft_map_contains_the_brute_force_reference(seed):
    chain = load_robot(ROBOTS / "planar_2r.urdf")
    scene = random_scene(np.random.default_rng(seed), n=6, reach=0.9, z_range=(0.2, 0.4))
    extras = []
    for res in (32, 64):
        cmap = build_cspace(chain, scene, resolution=res, self_collision=False)
        ref = brute_force_colliding(chain, scene, cmap, per_axis=6, self_collision=False)
        assert not np.any(ref & cmap.free)  # the FFT map's colliding set contains the reference's
        extras.append(float((~cmap.free & ~ref).sum() / max(1, (~ref).sum())))
    # conservative, but not by much, and less so on a finer grid
    assert extras[1] < 0.3 and extras[1] < extras[0], extras


def test_periodic_joint_range_reuses_rows():
    chain = load_robot(ROBOTS / "arm6.urdf", joints=["joint_1", "joint_2", "joint_3"])
    assert chain.upper[0] - chain.lower[0] > 2 * np.pi  # joint_1 spans two turns
    scene = load_scene(SCENES / "shelf.yaml")
    cmap = build_cspace(chain, scene, resolution=(32, 24, 24))
    half = cmap.shape[0] // 2
    assert np.array_equal(cmap.free[:half], cmap.free[half:])  # the same angle mod 2 pi
    level2 = cmap.stats["levels"][1]
    assert level2["rows_reused"] == level2["rows_total"] - level2["rows_pruned"] - level2["rows_evaluated"]
    assert level2["rows_evaluated"] <= half


def test_prismatic_and_continuous_joints(rng):
    chain = load_robot(ROBOTS / "scara.urdf")
    scene = load_scene(SCENES / "scara_bins.yaml")
    cmap = build_cspace(chain, scene, resolution=(48, 48, 8, 8))
    assert cmap.shape == (48, 48, 8, 8) and 0 < cmap.free_fraction < 1
    assert_certified(chain, scene, cmap, rng, n_uniform=3000, n_boundary=3000)
    chain3 = load_robot(ROBOTS / "planar_3r.urdf")
    assert chain3.wrap[2]
    scene3 = load_scene(SCENES / "planar_maze.yaml")
    cmap3 = build_cspace(chain3, scene3, resolution=24)
    assert cmap3.wrap[2] and cmap3.is_free_batch(np.array([[0.0, 0.0, 7.0]]))[0] == cmap3.is_free(
        [0.0, 0.0, 7.0 - 2 * np.pi]
    )


def test_stats_and_progress():
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    scene = load_scene(SCENES / "paper_case.yaml")
    calls = []
    cmap = build_cspace(chain, scene, resolution=24, progress=lambda *a: calls.append(a))
    assert {c[0] for c in calls} <= {1, 2, 3} and calls[-1][1] == calls[-1][2]
    levels = cmap.stats["levels"]
    assert [lv["level"] for lv in levels] == [1, 2, 3]
    for lv in levels:
        for key in ("rows_evaluated", "rows_pruned", "points", "time_s"):
            assert key in lv
    assert levels[2]["rows_pruned"] > 0  # deconstruction prunes colliding prefixes
    assert levels[2]["rows_evaluated"] + levels[2]["rows_pruned"] == levels[2]["rows_total"]


def test_bad_settings_raise_build_error():
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    scene = load_scene(SCENES / "paper_case.yaml")
    with pytest.raises(BuildError, match="at least 2"):
        build_cspace(chain, scene, resolution=1)
    with pytest.raises(BuildError, match="GiB"):
        build_cspace(chain, scene, resolution=4096)
    with pytest.raises(BuildError, match="3 integers"):
        build_cspace(chain, scene, resolution=(8, 8))
    with pytest.raises(BuildError, match="margin"):
        build_cspace(chain, scene, margin=-1.0)
    for bad in (0.0, -2.0, float("nan"), float("inf")):
        with pytest.raises(BuildError, match="pairs_per_cell"):
            build_cspace(chain, scene, resolution=8, options=EngineOptions(pairs_per_cell=bad))
    arm6 = load_robot(ROBOTS / "arm6.urdf")
    with pytest.raises(BuildError, match="up to 4 active joints.*--fix"):
        build_cspace(arm6, scene, resolution=8, tree=False)
    with pytest.raises(BuildError, match="tree must be"):
        build_cspace(arm6, scene, resolution=8, tree="yes")


def test_empty_scene_and_base_in_an_obstacle():
    chain = load_robot(ROBOTS / "planar_2r.urdf")
    empty = Scene(obstacles=(), queries=(), source=None)
    assert build_cspace(chain, empty, resolution=16, self_collision=False).free.all()  # nothing to hit
    block = Scene(
        obstacles=(Obstacle("block", Shape.box((0.5, 0.5, 0.5)), pose_from_xyz_rpy((0, 0, 0.1))),),
        queries=(),
        source=None,
    )
    cmap = build_cspace(chain, block, resolution=16)
    assert not cmap.free.any()
    assert cmap.stats["base_in_collision"]


def false_colliding_fraction(chain, scene, cmap, rng, cells=2000, per_cell=8) -> float:
    """Fraction of map-colliding cells whose sampled configurations are all exact-free."""
    exact = ExactChecker(chain, scene)
    colliding = np.argwhere(~cmap.free)
    pick = colliding[rng.choice(len(colliding), size=min(cells, len(colliding)), replace=False)]
    lo = cmap.lower + pick * cmap.cell_size
    Q = lo[:, None, :] + rng.random((len(pick), per_cell, cmap.ndim)) * cmap.cell_size
    hit = exact.in_collision_batch(Q.reshape(-1, cmap.ndim)).reshape(len(pick), per_cell)
    return float((~hit.any(axis=1)).mean())


@pytest.mark.slow
def test_tightness_improves_with_resolution(capsys):
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    scene = load_scene(SCENES / "paper_case.yaml")
    rng = np.random.default_rng(7)
    fractions = []
    for res in (64, 128, 256):
        cmap = build_cspace(chain, scene, resolution=res)
        fractions.append(false_colliding_fraction(chain, scene, cmap, rng))
    with capsys.disabled():
        print(
            "\nfalse-colliding fraction of map-colliding cells, paper_arm x paper_case at 64/128/256: %s"
            % ", ".join("%.3f" % f for f in fractions)
        )
    assert fractions[0] > fractions[1] > fractions[2]


def test_a_link_wholly_inside_an_obstacle_is_caught(tmp_path, rng):
    """Containment: the hanging sphere deep inside the vault touches no surface, yet those
    configurations collide."""
    chain, scene = hanging_sphere_in_vault(tmp_path)
    cmap = build_cspace(chain, scene, resolution=64)
    exact = ExactChecker(chain, scene)
    Q = chain.sample(20000, rng)
    col = exact.in_collision_batch(Q)
    # configurations with the sphere deep inside the vault (clear of its surface): they exist
    sphere = np.array([chain.link_pose(q, "l2")[:3, 3] + chain.link_pose(q, "l2")[:3, :3] @ [0.45, 0, 0] for q in Q])
    deep = np.all(np.abs(sphere - [0.0, 0.62, 0.3]) < [0.25 - 0.07, 0.25 - 0.07, 0.2 - 0.07], axis=1)
    assert deep.sum() > 50 and col[deep].all()
    assert not (cmap.is_free_batch(Q) & col).any()


@pytest.mark.parametrize("res", [64, 200])
def test_containment_decided_once_per_run_is_the_per_cell_test(tmp_path, monkeypatch, res):
    """The engine decides containment at one cell per run of surface-free cells along q_k (a
    part cannot pass into or out of an obstacle without touching its surface). Reference: the
    test at the centre of every such cell. The maps are the same, and containment decides
    cells here (without it they would be free)."""
    from cspace_planner.engine.rows import LevelRows

    chain, scene = hanging_sphere_in_vault(tmp_path)
    by_run = build_cspace(chain, scene, resolution=res)

    monkeypatch.setattr(LevelRows, "contained", LevelRows.contained_at)
    per_cell = build_cspace(chain, scene, resolution=res)
    monkeypatch.setattr(LevelRows, "contained", lambda self, frames, values, still: np.zeros_like(still))
    without = build_cspace(chain, scene, resolution=res)
    assert np.array_equal(by_run.free, per_cell.free)
    assert (without.free & ~per_cell.free).sum() > res  # many cells, over several runs


@pytest.mark.parametrize(
    "robot,joints,fixed,scene_name,res",
    [
        (
            "arm6.urdf",
            ["joint_1", "joint_2", "joint_3"],
            {"joint_4": 0.0, "joint_5": 0.0, "joint_6": 0.0},
            "shelf.yaml",
            (86, 24, 34),
        ),  # 18 targets at the last level, 2 of them carried by a robot body
        ("scara.urdf", None, None, "scara_bins.yaml", (40, 30, 8, 20)),  # a prismatic level; carried targets
    ],
)
def test_containment_prefilter_keeps_every_target_the_ring_test_keeps(
    monkeypatch, robot, joints, fixed, scene_name, res
):
    """The engine picks the containment targets, and their rows, worth testing in a batch of
    rows with one bound for all of them (obstacle centre to the box of the parts' reference
    circles). Reference: each target's own test, the distance from its centre to every
    reference circle (segment, prismatic) in every live row. No (target, row) that test keeps
    is dropped, many targets are, and the map is the one with every target tested in every
    live row."""
    from cspace_planner.engine.rows import LevelRows

    chain = load_robot(ROBOTS / robot, joints=joints, fixed=fixed)
    scene = load_scene(SCENES / scene_name)
    filtered = LevelRows.near_targets
    seen = {"kept": 0, "needed": 0, "calls": 0}

    def checked(self, frames, g_inv, to_row, live):
        targets, rows_of = filtered(self, frames, g_inv, to_row, live)
        kept = {t: set(r.tolist()) for t, r in zip(targets.tolist(), rows_of)}
        for ti, target in enumerate(self.cand_targets):
            j, pose, radius, rings = target.owner, target.pose, target.radius, target.rings
            t_obj = g_inv @ (pose if j is None else frames[j] @ pose)
            centre = np.linalg.solve(to_row, np.broadcast_to(t_obj[:, 3], (len(to_row), 4))[..., None])[:, :3, 0]
            if self.level.prismatic:
                dz = np.maximum(
                    0.0, np.maximum(rings[None, :, 2] - centre[:, None, 2], centre[:, None, 2] - rings[None, :, 3])
                )
                gap = np.sqrt(
                    (centre[:, None, 0] - rings[None, :, 0]) ** 2
                    + (centre[:, None, 1] - rings[None, :, 1]) ** 2
                    + dz**2
                )
            else:
                rho = np.sqrt(centre[:, 0] ** 2 + centre[:, 1] ** 2)
                gap = np.sqrt((rho[:, None] - rings[None, :, 0]) ** 2 + (centre[:, None, 2] - rings[None, :, 1]) ** 2)
            need = np.flatnonzero((gap <= radius - 1e-9).any(axis=1) & live)
            if len(need):
                assert ti in kept and kept[ti].issuperset(need.tolist()), (self.k, ti)
                seen["needed"] += 1
        seen["kept"] += len(kept)
        seen["calls"] += len(self.cand_targets)
        return targets, rows_of

    monkeypatch.setattr(LevelRows, "near_targets", checked)
    filtered_map = build_cspace(chain, scene, resolution=res)
    assert seen["needed"] > 0 and seen["kept"] < 0.6 * seen["calls"], seen
    monkeypatch.setattr(
        LevelRows,
        "near_targets",
        lambda self, frames, g_inv, to_row, live: (
            np.arange(len(self.cand_targets)),
            [np.flatnonzero(live)] * len(self.cand_targets),
        ),
    )
    assert np.array_equal(build_cspace(chain, scene, resolution=res).free, filtered_map.free)


def test_a_larger_bin_budget_gives_a_tighter_certified_map(rng, tmp_path):
    """More obstacle-point x row pairs let the last level use finer bins and a denser obstacle
    cover: more free cells, fewer falsely colliding ones, and still no missed collision."""
    chain, scene = setup("planar_3r-maze")
    res = (164, 100, 108)  # 1.8 M cells: the default budget leaves the last level's bins coarse
    loose, loose_new, loose_path = cached_map(chain, scene, resolution=res, folder=tmp_path)
    # options that only schedule the work give the same map: the same cache entry
    same, reused, path = cached_map(
        chain,
        scene,
        resolution=res,
        folder=tmp_path,
        options=EngineOptions(flush_rows=16, pair_budget=500_000, threads=2),
    )
    assert reused and path == loose_path
    scheduled = build_cspace(
        chain, scene, resolution=res, options=EngineOptions(flush_rows=16, pair_budget=500_000, threads=2)
    )
    assert np.array_equal(scheduled.free, loose.free)
    tight, tight_new, tight_path = cached_map(
        chain, scene, resolution=res, folder=tmp_path, options=EngineOptions(pairs_per_cell=24.0)
    )
    assert not loose_new and not tight_new  # two builds: the options are part of the cache key
    assert len(list(tmp_path.glob("*.cspace"))) == 2
    again, reused, path = cached_map(
        chain, scene, resolution=res, folder=tmp_path, options=EngineOptions(pairs_per_cell=24.0)
    )
    assert reused and path == tight_path and np.array_equal(again.free, tight.free)
    assert tight.stats["options"]["pairs_per_cell"] == 24.0 and loose.stats["options"]["pairs_per_cell"] == 6.0
    last_loose, last_tight = loose.stats["levels"][-1], tight.stats["levels"][-1]
    assert last_tight["bin_size_m"] < last_loose["bin_size_m"] and last_tight["cover_m"] < last_loose["cover_m"]
    assert tight.free_fraction > loose.free_fraction + 0.02
    # compared on the same cells (the loose map's colliding ones): fewer of them are false
    exact = ExactChecker(chain, scene)
    colliding = np.argwhere(~loose.free)
    pick = colliding[rng.choice(len(colliding), size=3000, replace=False)]
    Q = loose.lower + (pick[:, None, :] + rng.random((len(pick), 6, loose.ndim))) * loose.cell_size
    exact_free = ~exact.in_collision_batch(Q.reshape(-1, loose.ndim)).reshape(len(pick), 6).any(axis=1)
    freed = tight.free[tuple(pick.T)]
    assert freed[exact_free].mean() > 0.1  # a good share of the falsely colliding cells is free now
    assert not (freed & ~exact_free).any()  # and no cell holding a colliding sample
    assert_certified(chain, scene, tight, rng, n_uniform=6000, n_boundary=6000)


def test_a_budget_past_the_default_limits_still_buys_tightness(rng):
    """A bin budget r times the default lifts the work limits with it (finest / sqrt(r)): at 16x
    the last level's bins and cover go below the finest the default allows, the map is tighter
    than at 4x, and it is still certified."""
    chain = load_robot(ROBOTS / "arm6.urdf", joints=["joint_1", "joint_2", "joint_3"])
    scene = load_scene(SCENES / "shelf.yaml")
    res = (171, 48, 67)  # half the auto resolution per axis: a quick build
    four = build_cspace(chain, scene, resolution=res, options=EngineOptions(pairs_per_cell=24.0))
    sixteen = build_cspace(chain, scene, resolution=res, options=EngineOptions(pairs_per_cell=96.0))
    last4, last16 = four.stats["levels"][-1], sixteen.stats["levels"][-1]
    assert last16["work_budget"]["scale"] < EngineOptions().finest <= last4["work_budget"]["scale"]
    assert last16["bin_size_m"] < last4["bin_size_m"] and last16["cover_m"] < last4["cover_m"]
    assert sixteen.free_fraction > four.free_fraction + 0.03
    assert_certified(chain, scene, sixteen, rng, n_uniform=4000, n_boundary=6000)


def test_every_engine_option_is_validated():
    """Every field of EngineOptions out of its range (oversample=0, sub=0, min_size=-1, ...) is a
    BuildError naming it, not a map."""
    from dataclasses import fields

    ints = {"oversample", "sub", "pair_budget", "flush_rows", "dilation_levels", "threads"}
    for f in fields(EngineOptions):
        bad = [float("nan"), float("inf"), -float("inf"), -1, True, "2", None]
        if f.name != "merge_tolerance":
            bad.append(0)
        if f.name in ints:
            bad += [2.0, 2.5, np.float64(3.0)]
        for value in bad:
            with pytest.raises(BuildError, match=f.name):
                EngineOptions(**{f.name: value})
        numpy_value = np.int64(3) if f.name in ints else np.float64(f.default)  # numpy numbers are numbers
        assert getattr(EngineOptions(**{f.name: numpy_value}), f.name) == numpy_value
    assert (
        type(EngineOptions(sub=np.int64(3)).sub) is int and type(EngineOptions(finest=np.float32(0.5)).finest) is float
    )
    assert EngineOptions(merge_tolerance=0).merge_tolerance == 0
    with pytest.raises(BuildError, match="EngineOptions.finest .* must not exceed EngineOptions.coarsest"):
        EngineOptions(finest=2.5)
    with pytest.raises(BuildError, match="EngineOptions.pairs_min .* must not exceed EngineOptions.pairs_max"):
        EngineOptions(pairs_min=2e8)
    with pytest.raises(BuildError, match="oversample must be an integer in \\[1, 64\\]"):
        EngineOptions(oversample=10**6)


def test_build_arguments_are_validated():
    chain = load_robot(ROBOTS / "planar_2r.urdf")
    empty = Scene(obstacles=(), queries=(), source=None)
    bad = [
        ({"margin": v}, "margin must be a finite non-negative distance")
        for v in ("0.1", None, True, float("nan"), float("inf"), -0.01, 1e6)
    ]
    bad += [
        ({"resolution": v}, "resolution must be")
        for v in ([True, 8], True, [[8, 8]], [8, 8.5], 1e300, 2**70, [8, float("nan")], [8, 1])
    ]
    bad += [
        ({"self_collision": "no"}, "self_collision must be True or False"),
        ({"options": "fast"}, "options must be an EngineOptions"),
        ({"progress": 3}, "progress must be a callable"),
        ({"allowed_pairs": 5}, "allowed_pairs must be pairs of link names"),
        ({"allowed_pairs": "link_1"}, "allowed_pairs must be pairs of link names"),
        ({"allowed_pairs": [("link_1",)]}, "allowed_pairs must be pairs of link names"),
    ]
    for kwargs, pattern in bad:
        kwargs = {"resolution": 8, **kwargs}
        with pytest.raises(BuildError, match=pattern):
            build_cspace(chain, empty, **kwargs)
    assert build_cspace(chain, empty, resolution=None).shape == (64, 64)  # the dense default
    ok = build_cspace(
        chain,
        empty,
        resolution=np.array([8, 6], np.uint8),
        margin=np.float64(0.01),
        self_collision=np.bool_(True),
        allowed_pairs=[["base_link", "link_2"]],
    )
    assert ok.shape == (8, 6) and ok.free.all()


def test_cells_wider_than_a_turn(tmp_path, rng):
    """A revolute joint whose cells each span more than a full turn (±100 rad in 16 or 32 cells):
    its link's sweep over one cell is the whole circle; the map is built (it raised ValueError) and
    certified, and a finer grid of the same joint frees cells."""
    text = (ROBOTS / "planar_2r.urdf").read_text()
    head, sep, tail = text.partition('<joint name="joint_2"')
    tail = re.sub(r'lower="[^"]*" upper="[^"]*"', 'lower="-100" upper="100"', tail, count=1)
    (tmp_path / "wide.urdf").write_text(head + sep + tail)
    chain = load_robot(tmp_path / "wide.urdf")
    box = Obstacle("box", Shape.box([0.1, 0.1, 0.1]), pose_from_xyz_rpy((0.75, 0.0, 0.3), (0, 0, 0)))
    scene = Scene(obstacles=(box,), queries=(), source=None)
    for res in ((48, 16), (48, 32), (48, 512)):
        cmap = build_cspace(chain, scene, resolution=res, self_collision=False)
        assert_certified(chain, scene, cmap, rng, n_uniform=2000, n_boundary=2000, self_collision=False)
    assert 0.0 < cmap.free_fraction < 1.0


def test_a_chain_changed_in_code_is_checked_before_the_build():
    """build_cspace refuses non-finite geometry and limits of a Chain made in code (the loaders
    check files; the rows would hand these numbers to FCL)."""
    from dataclasses import replace

    scene = load_scene(SCENES / "planar_maze.yaml")
    chain = load_robot(ROBOTS / "planar_2r.urdf")
    body = chain.bodies[1]
    pose = body.collisions[0].pose.copy()
    pose[0, 3] = np.nan
    body = replace(body, collisions=(replace(body.collisions[0], pose=pose),) + body.collisions[1:])
    broken = replace(chain, bodies=(chain.bodies[0], body) + chain.bodies[2:])
    with pytest.raises(RobotModelError, match="link 'link_1' collision geometry: pose has non-finite"):
        build_cspace(broken, scene, resolution=16)
    with pytest.raises(BuildError, match=r"joint joint_1: the limits \[-2.9, inf\]"):
        build_cspace(replace(chain, upper=np.array([np.inf, 2.9])), scene, resolution=16)


def test_a_margin_keeps_obstacles_beyond_the_robots_reach(rng):
    """An obstacle out of the arm's reach but within the margin of it collides (margin 0.6 m: the
    sphere at 1.33 m lies 0.05 m past the reach window without the margin)."""
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    ball = Obstacle("ball", Shape.sphere(0.02), pose_from_xyz_rpy((1.33, 0.0, 0.0), (0, 0, 0)))
    scene = Scene(obstacles=(ball,), queries=(), source=None)
    cmap = build_cspace(chain, scene, resolution=64, margin=0.6, self_collision=False)
    exact = ExactChecker(chain, scene, padding=0.6, self_collision=False)
    Q = chain.sample(20000, rng)
    colliding = exact.in_collision_batch(Q)
    assert colliding.sum() > 100  # the margin reaches the ball from part of the space
    assert not (cmap.is_free_batch(Q) & colliding).any()
