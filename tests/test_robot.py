"""The robot model against yourdfpy's own forward kinematics, and its error cases."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy

from conftest import ROBOTS, example_robot_data, in_ci
from cspace_planner import JointKind, RobotModelError, load_robot
from cspace_planner.cli import main
from cspace_planner.geometry import rotation_angle
from urdf_factory import joint_xml, link_xml, random_chain, robot_xml

TOL = 1e-9


def max_fk_error(chain, urdf_path, m, rng):
    """Largest translation (m) and rotation (rad) error of chain.link_pose vs yourdfpy over m configurations."""
    ref = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    Q = chain.sample(m, rng)
    links = [ln for b in chain.bodies for ln in b.links]
    poses = {ln: chain.link_pose(Q, ln) for ln in links}  # batched through the DH model
    et = er = 0.0
    for i, q in enumerate(Q):
        cfg = dict(chain.locked)
        cfg.update(zip(chain.joint_names, map(float, q)))
        ref.update_cfg({k: float(v) for k, v in cfg.items() if k in ref.actuated_joint_names})
        for ln in links:
            a = ref.get_transform(ln, ref.base_link)
            b = poses[ln][i]
            et = max(et, float(np.abs(a[:3, 3] - b[:3, 3]).max()))
            er = max(er, float(rotation_angle(a[:3, :3], b[:3, :3])))
    return et, er


def write(tmp_path, text, name="robot.urdf"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", ["planar_2r", "planar_3r", "paper_arm", "arm6", "scara"])
def test_bundled_robots_match_yourdfpy(name, rng):
    path = ROBOTS / (name + ".urdf")
    chain = load_robot(path)
    et, er = max_fk_error(chain, path, 1000, rng)
    assert et < TOL and er < TOL


CASES = {
    "skew": (["revolute"] * 4, "skew"),
    "parallel": (["revolute"] * 4, "parallel"),
    "intersecting": (["revolute"] * 4, "intersecting"),
    "flipped": (["revolute", "revolute", "prismatic", "revolute"], "flipped"),
    "prismatic_mix": (["prismatic", "revolute", "prismatic", "continuous"], "skew"),
    "continuous": (["continuous", "continuous", "revolute"], "skew"),
}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("shuffle", [False, True])
def test_generated_chains_match_yourdfpy(case, shuffle, tmp_path):
    kinds, style = CASES[case]
    rng = np.random.default_rng(abs(hash((case, shuffle))) % 2**32)
    for trial in range(3):
        path = write(tmp_path, random_chain(rng, kinds, style=style, shuffle=shuffle), "r%d.urdf" % trial)
        chain = load_robot(path)
        assert chain.kinds == tuple(JointKind(k) for k in kinds)
        et, er = max_fk_error(chain, path, 1000, rng)
        assert et < TOL and er < TOL, (case, trial, et, er)


def test_axis_cases_give_expected_dh(tmp_path):
    # waist about +z, shoulder about -y through the same point, elbow parallel to the shoulder
    links = [link_xml(n) for n in ("base", "turret", "upper", "fore")]
    joints = [
        joint_xml("waist", "revolute", "base", "turret", (0, 0, 0.3), (0, 0, 0), (0, 0, 1)),
        joint_xml("shoulder", "revolute", "turret", "upper", (0, 0, 0), (0, 0, 0), (0, -1, 0)),
        joint_xml("elbow", "revolute", "upper", "fore", (0.5, 0.0, 0), (0, 0, 0), (0, -1, 0)),
    ]
    path = write(tmp_path, robot_xml(links, joints))
    chain = load_robot(path)
    dh = chain.dh
    assert dh.sign.tolist() == [1.0, -1.0, -1.0]  # axes written as 0 -1 0 are flipped
    assert abs(dh.a[0]) < TOL and abs(dh.d[0]) < TOL  # waist and shoulder axes intersect at F_0
    assert abs(abs(dh.alpha[0]) - np.pi / 2) < TOL
    assert abs(dh.a[1] - 0.5) < TOL and abs(dh.alpha[1]) < TOL and abs(dh.d[1]) < TOL  # parallel: a = l2
    np.testing.assert_allclose(chain.base[:3, 3], [0, 0, 0.3], atol=TOL)
    et, er = max_fk_error(chain, path, 300, np.random.default_rng(1))
    assert et < TOL and er < TOL


def test_coincident_antiparallel_and_near_parallel_axes(tmp_path):
    links = [link_xml("l%d" % k) for k in range(5)]
    joints = [
        joint_xml("a", "revolute", "l0", "l1", (0, 0, 0.1), (0, 0, 0), (0, 0, 1)),
        joint_xml("b", "revolute", "l1", "l2", (0, 0, 0.2), (0, 0, 0.7), (0, 0, 1)),  # same line as a
        joint_xml("c", "revolute", "l2", "l3", (0.3, 0, 0), (np.pi, 0, 0), (0, 0, 1)),  # antiparallel, offset
    ]
    # parallel up to 4e-6 and 3e-7 rad (rpy written with 5 and 7 digits): standard DH puts
    # the common normal tens of km away, and must stay exact all the same
    for angle in (1.5708, 1.570796):
        last = joint_xml("d", "revolute", "l3", "l4", (0.3, 0.1, 0), (angle, 0, 0), (0, 1, 0))
        path = write(tmp_path, robot_xml(links, joints + [last]))
        chain = load_robot(path)
        assert abs(chain.dh.d[2]) > 1e4
        et, er = max_fk_error(chain, path, 1000, np.random.default_rng(2))
        assert et < TOL and er < TOL


def test_wide_limits_continuous_and_locked_defaults(tmp_path):
    links = [link_xml("l%d" % k) for k in range(5)]
    joints = [
        joint_xml("wide", "revolute", "l0", "l1", (0, 0, 0.1), (0, 0, 0), (0, 0, 1), (-2 * np.pi, 2 * np.pi)),
        joint_xml("spin", "continuous", "l1", "l2", (0.2, 0, 0.1), (0.3, 0, 0), (1, 0, 0)),
        joint_xml("lockme", "prismatic", "l2", "l3", (0.2, 0, 0), (0, 0, 0), (0, 0, 1), (0.05, 0.2)),
        joint_xml("end", "revolute", "l3", "l4", (0.1, 0, 0), (0, 0.4, 0), (0, 1, 0)),
    ]
    path = write(tmp_path, robot_xml(links, joints))
    chain = load_robot(path, joints=["wide", "spin", "end"])
    assert chain.locked == {"lockme": 0.05}  # 0 clamped into [0.05, 0.2]
    np.testing.assert_allclose(chain.lower, [-2 * np.pi, -np.pi, -2.5])
    assert chain.kinds[1] is JointKind.CONTINUOUS and chain.wrap.tolist() == [False, True, False]
    assert chain.bodies[2].links == ("l2", "l3")  # the locked joint folds into the body before it
    et, er = max_fk_error(chain, path, 1000, np.random.default_rng(3))
    assert et < TOL and er < TOL
    chain2 = load_robot(path, joints=["wide", "spin", "end"], fixed={"lockme": 0.15})
    assert chain2.locked["lockme"] == 0.15
    et, er = max_fk_error(chain2, path, 300, np.random.default_rng(4))
    assert et < TOL and er < TOL


def gripper_urdf():
    links = [link_xml(n) for n in ("base", "l1", "l2", "l3", "hand", "finger_l", "finger_r", "tool")]
    joints = [
        joint_xml("j1", "revolute", "base", "l1", (0, 0, 0.1), (0, 0, 0), (0, 0, 1)),
        joint_xml("j2", "revolute", "l1", "l2", (0, 0.05, 0.2), (-1.5707963267948966, 0, 0), (0, 0, 1)),
        joint_xml("j3", "revolute", "l2", "l3", (0.4, 0, 0), (0, 0, 0), (0, 0, 1)),
        joint_xml("hand_mount", "fixed", "l3", "hand", (0.3, 0, 0), (0, 1.5707963267948966, 0)),
        joint_xml("tool_mount", "fixed", "hand", "tool", (0, 0, 0.1)),
        joint_xml("finger_l_joint", "prismatic", "hand", "finger_l", (0, 0.02, 0.05), (0, 0, 0), (0, 1, 0),
                  (0.0, 0.04)),
        joint_xml("finger_r_joint", "prismatic", "hand", "finger_r", (0, -0.02, 0.05), (0, 0, 0), (0, -1, 0),
                  (0.0, 0.04), mimic=("finger_l_joint", 1.0, 0.0)),
    ]
    return robot_xml(links, joints)


def test_gripper_fingers_hang_off_the_last_body(tmp_path):
    path = write(tmp_path, gripper_urdf())
    chain = load_robot(path, fixed={"finger_l_joint": 0.03})
    assert chain.joint_names == ("j1", "j2", "j3")
    assert chain.tip_link == "hand"
    assert set(chain.bodies[3].links) == {"l3", "hand", "tool", "finger_l", "finger_r"}
    assert chain.locked == {"finger_l_joint": 0.03, "finger_r_joint": 0.03}  # the mimic follows its leader
    et, er = max_fk_error(chain, path, 1000, np.random.default_rng(5))
    assert et < TOL and er < TOL


def test_mimic_on_the_chain_with_locked_leader(tmp_path):
    links = [link_xml("l%d" % k) for k in range(4)]
    joints = [
        joint_xml("a", "revolute", "l0", "l1", (0, 0, 0.1), (0, 0, 0), (0, 0, 1)),
        joint_xml("b", "revolute", "l1", "l2", (0.3, 0, 0), (0.5, 0, 0), (0, 0, 1)),
        joint_xml("c", "revolute", "l2", "l3", (0.3, 0, 0), (0, 0.5, 0), (0, 0, 1), mimic=("b", -2.0, 0.1)),
    ]
    path = write(tmp_path, robot_xml(links, joints))
    chain = load_robot(path, joints=["a"], fixed={"b": 0.4})
    assert chain.locked == pytest.approx({"b": 0.4, "c": -0.7})
    et, er = max_fk_error(chain, path, 300, np.random.default_rng(6))
    assert et < TOL and er < TOL
    with pytest.raises(RobotModelError, match="mimics active joint 'b'"):
        load_robot(path)


@pytest.mark.skipif(example_robot_data() is None and not in_ci(), reason="example-robot-data not installed")
@pytest.mark.parametrize("rel, tip", [
    ("panda_description/urdf/panda.urdf", None),  # DAE visuals, STL collisions, mimic fingers
    ("ur_description/urdf/ur5_robot.urdf", None),
    ("ur_description/urdf/ur5_gripper.urdf", None),
    ("kinova_description/robots/kinova.urdf", None),
    ("xarm_description/urdf/xarm7.urdf", None),
    ("z1_description/urdf/z1.urdf", None),
    ("so_arm_description/urdf/so100.urdf", None),
    ("talos_data/robots/talos_left_arm.urdf", None),
    ("tiago_description/robots/tiago.urdf", "arm_7_link"),  # branching: needs a tip
])
def test_real_robots_with_meshes(rel, tip, rng):
    root = example_robot_data()
    assert root is not None, "example-robot-data must be installed in CI (test extra)"
    path = root / rel
    chain = load_robot(path, tip_link=tip)
    assert chain.n >= 5
    assert any(g.shape.kind.value == "mesh" for b in chain.bodies for g in b.collisions)
    et, er = max_fk_error(chain, path, 200, rng)
    assert et < TOL and er < TOL


def make_package(tmp_path):
    import trimesh

    pkg = tmp_path / "ws" / "src" / "my_robot"
    (pkg / "meshes").mkdir(parents=True)
    trimesh.creation.box((0.1, 0.1, 0.1)).export(pkg / "meshes" / "part.stl")
    links = [link_xml("l0"), link_xml("l1", '<mesh filename="package://my_robot/meshes/part.stl" scale="2 2 2"/>')]
    joints = [joint_xml("j", "revolute", "l0", "l1", (0, 0, 0.1))]
    return pkg, robot_xml(links, joints)


def test_package_uris_resolve_by_paths_env_and_upward(tmp_path, monkeypatch):
    pkg, text = make_package(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    urdf = write(elsewhere, text)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    with pytest.raises(RobotModelError, match="package://my_robot/meshes/part.stl"):
        load_robot(urdf)
    chain = load_robot(urdf, package_paths=[pkg.parent])
    mesh = chain.bodies[1].collisions[0].shape
    np.testing.assert_allclose(np.ptp(mesh.vertices, axis=0), [0.2, 0.2, 0.2])  # scale applied
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(pkg.parent))
    assert load_robot(urdf).bodies[1].collisions
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    (pkg / "urdf").mkdir()
    inside = write(pkg / "urdf", text)  # upward search from the URDF's own folder
    assert load_robot(inside).bodies[1].collisions


def test_meshes_never_resolve_from_the_current_directory(tmp_path, monkeypatch):
    pkg, text = make_package(tmp_path)
    urdf_dir = tmp_path / "other"
    urdf_dir.mkdir()
    urdf = write(urdf_dir, text.replace("package://my_robot/", ""))  # relative "meshes/part.stl"
    monkeypatch.chdir(pkg)  # meshes/part.stl exists here, but not next to the URDF
    with pytest.raises(RobotModelError, match="meshes/part.stl"):
        load_robot(urdf)


BAD = {
    "missing_file": (None, {}, "no such URDF file"),
    "malformed": ("<robot name='x'><link name='a'></robot>", {}, "malformed XML at line 1"),
    "branching": ("BRANCH", {}, "give tip_link .*candidates: .*tipA.*tipB"),
    "floating": ("FLOATING", {}, "joint 'float' on the chain is floating"),
    "planar": ("PLANAR", {}, "joint 'float' on the chain is planar"),
    "unknown_joint": ("SIMPLE", {"joints": ["j1", "nope"]}, "unknown joint 'nope'"),
    "unknown_fixed": ("SIMPLE", {"fixed": {"nope": 0.0}}, "unknown joint 'nope' in fixed"),
    "locked_out_of_limits": ("SIMPLE", {"joints": ["j1"], "fixed": {"j2": 9.0}},
                             "locked value 9 of joint 'j2' is outside its limits"),
    "missing_mesh": ("MESH", {}, "link 'l1' collision: mesh 'package://nope/m.stl' not found"),
    "unknown_tip": ("SIMPLE", {"tip_link": "zzz"}, "tip link 'zzz' is not in the URDF"),
    "order": ("SIMPLE", {"joints": ["j2", "j1"]}, "chain order"),
}


def bad_urdf(kind):
    if kind == "BRANCH":
        links = [link_xml(n) for n in ("b", "m", "x1", "tipA", "x2", "tipB")]
        joints = [joint_xml("j0", "revolute", "b", "m"),
                  joint_xml("a1", "revolute", "m", "x1"), joint_xml("a2", "revolute", "x1", "tipA"),
                  joint_xml("b1", "revolute", "m", "x2"), joint_xml("b2", "revolute", "x2", "tipB")]
        return robot_xml(links, joints)
    if kind in ("FLOATING", "PLANAR"):
        links = [link_xml(n) for n in ("b", "m", "e")]
        joints = [joint_xml("float", kind.lower(), "b", "m"), joint_xml("j", "revolute", "m", "e")]
        return robot_xml(links, joints).replace('<axis xyz="0.0 0.0 1.0"/>', "", 1)
    if kind == "MESH":
        links = [link_xml("l0"), link_xml("l1", '<mesh filename="package://nope/m.stl"/>')]
        return robot_xml(links, [joint_xml("j", "revolute", "l0", "l1")])
    if kind == "SIMPLE":
        links = [link_xml(n) for n in ("l0", "l1", "l2")]
        return robot_xml(links, [joint_xml("j1", "revolute", "l0", "l1"), joint_xml("j2", "revolute", "l1", "l2")])
    return kind


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_raises_robot_model_error(case, tmp_path, capsys):
    text, kwargs, pattern = BAD[case]
    path = tmp_path / "bad.urdf"
    if text is not None:
        path.write_text(bad_urdf(text))
    with pytest.raises(RobotModelError, match=pattern) as info:
        load_robot(path, **kwargs)
    assert str(path) in str(info.value)
    # the CLI: one error line, exit 2, no traceback
    argv = ["robot", str(path)]
    if "joints" in kwargs:
        argv += ["--joints", ",".join(kwargs["joints"])]
    for name, value in kwargs.get("fixed", {}).items():
        argv += ["--fix", "%s=%s" % (name, value)]
    if "tip_link" in kwargs:
        argv += ["--tip-link", kwargs["tip_link"]]
    capsys.readouterr()
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err


def test_cli_robot_prints_the_chain(capsys):
    assert main(["robot", str(ROBOTS / "arm6.urdf"), "--joints", "joint_1,joint_2,joint_3"]) in (0, 2)
    capsys.readouterr()
    assert main(["robot", str(ROBOTS / "paper_arm.urdf")]) == 0
    out = capsys.readouterr().out
    for word in ("DH table", "locked joints", "base transform", "revolute", "sign"):
        assert word in out
    assert main(["robot", "paper_arm"]) == 0  # bundled robots by name


def test_batched_fk_has_no_python_loop_over_configurations(rng):
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    Q = chain.sample(2000, rng)
    batched = chain.fk(Q)
    assert batched.shape == (2000, chain.n + 1, 4, 4)
    np.testing.assert_allclose(batched[17], chain.fk(Q[17]), atol=1e-15)


def test_user_limits_narrow_the_chain(rng):
    full = load_robot(ROBOTS / "planar_3r.urdf")
    assert full.kinds[2] is JointKind.CONTINUOUS
    chain = load_robot(ROBOTS / "planar_3r.urdf", limits={"joint_1": (-1.0, 0.5), "joint_3": (-2.0, 2.0)})
    np.testing.assert_allclose(chain.lower, [-1.0, full.lower[1], -2.0])
    np.testing.assert_allclose(chain.upper, [0.5, full.upper[1], 2.0])
    assert chain.kinds[2] is JointKind.REVOLUTE and not chain.wrap.any()  # a bounded continuous joint
    assert chain.digest() != full.digest()  # maps and cache entries of the two never mix
    q = chain.sample(50, rng)
    np.testing.assert_allclose(chain.fk(q), full.fk(q))  # the kinematics are untouched
    et, er = max_fk_error(chain, ROBOTS / "planar_3r.urdf", 100, rng)
    assert et < TOL and er < TOL
    from ompl import base as ob
    from cspace_planner.ompl_adapter import state_space
    assert isinstance(state_space(full), ob.CompoundStateSpace)  # the URDF's continuous joint: an SO2 part
    space = state_space(chain)  # all bounded now: one RealVector space with the narrowed bounds
    assert isinstance(space, ob.RealVectorStateSpace)
    bounds = space.getBounds()
    np.testing.assert_allclose([bounds.low[i] for i in range(3)], chain.lower)
    np.testing.assert_allclose([bounds.high[i] for i in range(3)], chain.upper)


@pytest.mark.parametrize("limits, message", [
    ({"nope": (0, 1)}, "joint 'nope' in limits is not an active joint"),
    ({"joint_1": (1.0, -1.0)}, "limits of joint 'joint_1' must be finite with lower < upper"),
    ({"joint_1": (0.0, np.inf)}, "limits of joint 'joint_1' must be finite"),
    ({"joint_1": (-10.0, 0.0)}, "limits [-10, 0] of joint 'joint_1' (line"),
    ({"joint_1": 3.0}, "limits of joint 'joint_1' must be (lower, upper)"),
])
def test_user_limits_bad_input(limits, message):
    with pytest.raises(RobotModelError) as err:
        load_robot(ROBOTS / "planar_3r.urdf", limits=limits)
    assert message in str(err.value) and "planar_3r.urdf" in str(err.value)


def test_cli_limit_option(capsys):
    assert main(["robot", "planar_3r", "--limit", "joint_1=-90deg:45deg", "--limit", "joint_3=-1:1"]) == 0
    out = capsys.readouterr().out
    assert "-1.5708" in out and "0.785398" in out and "continuous" not in out
    for bad in ("joint_1=1", "joint_1=a:b", "=0:1", "joint_1=1:-1", "joint_9=0:1"):
        assert main(["robot", "planar_3r", "--limit", bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err
