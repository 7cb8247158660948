"""The robot model against yourdfpy's own forward kinematics, and its error cases."""

from __future__ import annotations

import os

import numpy as np
import pytest
import yourdfpy
from conftest import ROBOTS, example_robot_data, in_ci
from urdf_factory import joint_xml, link_xml, mutate, random_chain, robot_xml, two_joint_robot

from cspace_planner import JointKind, RobotModelError, load_robot
from cspace_planner.cli.main import main
from cspace_planner.model.geometry import rotation_angle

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
        joint_xml(
            "finger_l_joint", "prismatic", "hand", "finger_l", (0, 0.02, 0.05), (0, 0, 0), (0, 1, 0), (0.0, 0.04)
        ),
        joint_xml(
            "finger_r_joint",
            "prismatic",
            "hand",
            "finger_r",
            (0, -0.02, 0.05),
            (0, 0, 0),
            (0, -1, 0),
            (0.0, 0.04),
            mimic=("finger_l_joint", 1.0, 0.0),
        ),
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
@pytest.mark.parametrize(
    "rel, tip",
    [
        ("panda_description/urdf/panda.urdf", None),  # DAE visuals, STL collisions, mimic fingers
        ("ur_description/urdf/ur5_robot.urdf", None),
        ("ur_description/urdf/ur5_gripper.urdf", None),
        ("kinova_description/robots/kinova.urdf", None),
        ("xarm_description/urdf/xarm7.urdf", None),
        ("z1_description/urdf/z1.urdf", None),
        ("so_arm_description/urdf/so100.urdf", None),
        ("talos_data/robots/talos_left_arm.urdf", None),
        ("tiago_description/robots/tiago.urdf", "arm_7_link"),  # branching: needs a tip
    ],
)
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
    "locked_out_of_limits": (
        "SIMPLE",
        {"joints": ["j1"], "fixed": {"j2": 9.0}},
        "locked value 9 of joint 'j2' is outside its limits",
    ),
    "missing_mesh": ("MESH", {}, "link 'l1' collision: mesh 'package://nope/m.stl' not found"),
    "unknown_tip": ("SIMPLE", {"tip_link": "zzz"}, "tip link 'zzz' is not in the URDF"),
    "order": ("SIMPLE", {"joints": ["j2", "j1"]}, "chain order"),
}


def bad_urdf(kind):
    if kind == "BRANCH":
        links = [link_xml(n) for n in ("b", "m", "x1", "tipA", "x2", "tipB")]
        joints = [
            joint_xml("j0", "revolute", "b", "m"),
            joint_xml("a1", "revolute", "m", "x1"),
            joint_xml("a2", "revolute", "x1", "tipA"),
            joint_xml("b1", "revolute", "m", "x2"),
            joint_xml("b2", "revolute", "x2", "tipB"),
        ]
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

    from cspace_planner.planning.ompl_adapter import state_space

    assert isinstance(state_space(full), ob.CompoundStateSpace)  # the URDF's continuous joint: an SO2 part
    space = state_space(chain)  # all bounded now: one RealVector space with the narrowed bounds
    assert isinstance(space, ob.RealVectorStateSpace)
    bounds = space.getBounds()
    np.testing.assert_allclose([bounds.low[i] for i in range(3)], chain.lower)
    np.testing.assert_allclose([bounds.high[i] for i in range(3)], chain.upper)


@pytest.mark.parametrize(
    "limits, message",
    [
        ({"nope": (0, 1)}, "joint 'nope' in limits is not an active joint"),
        ({"joint_1": (1.0, -1.0)}, "limits of joint 'joint_1' must be finite with lower < upper"),
        ({"joint_1": (0.0, np.inf)}, "limits of joint 'joint_1' must be finite"),
        ({"joint_1": (-10.0, 0.0)}, "limits [-10, 0] of joint 'joint_1' (line"),
        ({"joint_1": 3.0}, "limits of joint 'joint_1' must be (lower, upper)"),
    ],
)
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


# -- numbers and structure checked where the URDF is read -------------------------------------

J1_ORIGIN = 'xyz="0.0 0.0 0.1" rpy="0.0 0.0 0.0"'
J1_AXIS = '<axis xyz="0.0 0.0 1.0"/>'
J1_LIMIT = 'lower="-2.5" upper="2.5"'
L0_COLLISION = '<collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.2"/></geometry>'
L0_BOX = '<box size="0.05 0.05 0.2"/>'  # the first one is l0's visual
L0_RGBA = 'rgba="0.5 0.5 0.8 1"'

# (text replaced, replacement, what the message must say besides the file)
BAD_NUMBERS = {
    "joint_rpy_nan": (J1_ORIGIN, 'xyz="0 0 0.1" rpy="0 nan 0"', ["joint 'j1' <origin rpy> (line", "non-finite"]),
    "joint_xyz_inf": (J1_ORIGIN, 'xyz="inf 0 0"', ["joint 'j1' <origin xyz>", "non-finite"]),
    "joint_xyz_1e400": (J1_ORIGIN, 'xyz="1e400 0 0"', ["joint 'j1' <origin xyz>", "non-finite"]),
    "joint_xyz_1e308": (J1_ORIGIN, 'xyz="1e308 1e308 0"', ["joint 'j1' <origin xyz>", "beyond 1000 m"]),
    "joint_xyz_two_values": (J1_ORIGIN, 'xyz="0 0"', ["joint 'j1' <origin xyz>", "expected 3 numbers, got 2"]),
    "joint_xyz_list": (J1_ORIGIN, 'xyz="[0, 0, 0.1]"', ["joint 'j1' <origin xyz>", "not a list of numbers"]),
    "joint_rpy_empty": (J1_ORIGIN, 'rpy=""', ["joint 'j1' <origin rpy>", "expected 3 numbers, got 0"]),
    "joint_rpy_huge": (J1_ORIGIN, 'rpy="0 0 1e20"', ["joint 'j1' <origin rpy>", "beyond 1000 rad"]),
    "axis_nan": (J1_AXIS, '<axis xyz="nan 0 1"/>', ["joint 'j1' <axis xyz>", "non-finite"]),
    "axis_zero": (J1_AXIS, '<axis xyz="0 0 0"/>', ["joint 'j1' (line", "zero <axis"]),
    "axis_empty": (J1_AXIS, '<axis xyz=""/>', ["joint 'j1' <axis xyz>", "expected 3 numbers, got 0"]),
    "limit_nan": (J1_LIMIT, 'lower="nan" upper="2.5"', ["joint 'j1' <limit lower>", "non-finite"]),
    "limit_inf": (J1_LIMIT, 'lower="-2.5" upper="inf"', ["joint 'j1' <limit upper>", "non-finite"]),
    "limit_text": (J1_LIMIT, 'lower="abc" upper="2.5"', ["joint 'j1' <limit lower>", "'abc' is not a number"]),
    "limit_reversed": (J1_LIMIT, 'lower="1" upper="-1"', ["joint 'j1' <limit> (line", "lower 1 is above upper -1"]),
    "limit_equal": (
        J1_LIMIT,
        'lower="0.5" upper="0.5"',
        ["joint 'j1' has lower == upper == 0.5", "--fix j1=0.5 ", "fixed={'j1': 0.5}"],
    ),
    "limit_tiny_range": (
        J1_LIMIT,
        'lower="0" upper="1e-300"',
        ["joint 'j1' has a range [0, 1e-300] narrower than 1e-06 rad", "--fix j1=0.0 "],
    ),
    "limit_huge_active": (
        J1_LIMIT,
        'lower="-1e16" upper="1e16"',
        ["active joint 'j1'", "beyond +-1000 rad", "--limit j1=LO:HI"],
    ),
    "collision_xyz_nan": (
        L0_COLLISION,
        L0_COLLISION.replace('xyz="0 0 0.1"', 'xyz="nan 0 0"'),
        ["link 'l0' collision <origin xyz>", "non-finite"],
    ),
    "collision_rpy_nan": (
        L0_COLLISION,
        L0_COLLISION.replace('rpy="0 0 0"', 'rpy="0 nan 0"'),
        ["link 'l0' collision <origin rpy>", "non-finite"],
    ),
    "box_nan": (L0_BOX, '<box size="nan 1 1"/>', ["link 'l0' visual <box size>", "non-finite"]),
    "box_1e200": (L0_BOX, '<box size="1e200 1 1"/>', ["link 'l0' visual <box size>", "from 1e-09 to 1000 m"]),
    "box_zero": (L0_BOX, '<box size="0 1 1"/>', ["link 'l0' visual <box size>", "must be positive"]),
    "sphere_tiny": (L0_BOX, '<sphere radius="1e-300"/>', ["<sphere radius>", "from 1e-09 to 1000 m"]),
    "box_two_values": (L0_BOX, '<box size="1 1"/>', ["<box size>", "expected 3 numbers, got 2"]),
    "box_no_size": (L0_BOX, "<box/>", ["link 'l0' visual <box size>", "attribute is missing"]),
    "cylinder_no_radius": (L0_BOX, '<cylinder length="1"/>', ["<cylinder radius>", "attribute is missing"]),
    "cylinder_negative": (L0_BOX, '<cylinder radius="0.1" length="-1"/>', ["<cylinder length>", "positive"]),
    "sphere_inf": (L0_BOX, '<sphere radius="inf"/>', ["link 'l0' visual <sphere radius>", "non-finite"]),
    "mesh_scale_nan": (L0_BOX, '<mesh filename="m.obj" scale="nan 1 1"/>', ["<mesh scale>", "non-finite"]),
    "mesh_scale_zero": (L0_BOX, '<mesh filename="m.obj" scale="0 0 0"/>', ["<mesh scale>", "zero factor"]),
    "mesh_scale_two": (L0_BOX, '<mesh filename="m.obj" scale="1 1"/>', ["<mesh scale>", "expected 1 or 3 numbers"]),
    "mesh_no_filename": (L0_BOX, "<mesh/>", ["link 'l0' visual <mesh> (line", "no filename"]),
    "geometry_empty": (L0_BOX, "", ["link 'l0' visual <geometry>", "it holds nothing"]),
    "geometry_two_shapes": (L0_BOX, L0_BOX + '<sphere radius="1"/>', ["<geometry>", "exactly one"]),
    "geometry_unknown": (L0_BOX, '<capsule radius="1" length="1"/>', ["unsupported shape <capsule>"]),
    "visual_without_geometry": (
        "<visual><geometry>" + L0_BOX + "</geometry>",
        "<visual>",
        ["link 'l0' visual (line", "has no <geometry>"],
    ),
    "rgba_nan": (L0_RGBA, 'rgba="nan 0 0 1"', ["link 'l0' visual material <color rgba>", "non-finite"]),
    "rgba_three": (L0_RGBA, 'rgba="1 0 0"', ["<color rgba>", "expected 4 numbers"]),
    "mass_text": (
        '<link name="l1">',
        '<link name="l1"><inertial><mass value="heavy"/></inertial>',
        ["link 'l1' inertial <mass value>", "'heavy' is not a number"],
    ),
    "mimic_nan": (
        "</joint>\n</robot>",
        '<mimic joint="j1" multiplier="nan"/></joint>\n</robot>',
        ["joint 'j2' <mimic multiplier>", "non-finite"],
    ),
    "robot_without_name": ('<robot name="test_robot">', "<robot>", ["<robot> (line 2) has no name"]),
    "joint_without_type": (' type="revolute"', "", ["joint 'j1' (line", "has no type"]),
    "joint_unknown_type": ('type="revolute"', 'type="hinge"', ["joint 'j1'", "unknown type 'hinge'"]),
    "link_twice": ('<link name="l2">', '<link name="l1">', ["link 'l1' is defined twice (lines 4 and 5)"]),
    "joint_cycle": ('<parent link="l0"/>', '<parent link="l2"/>', ["form a cycle through links l1, l2"]),
    "joint_self_loop": (
        '<parent link="l0"/><child link="l1"/>',
        '<parent link="l1"/><child link="l1"/>',
        ["form a cycle through links l1"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_NUMBERS))
def test_bad_urdf_numbers_and_structure_name_file_and_element(case, tmp_path, capsys):
    old, new, fragments = BAD_NUMBERS[case]
    path = write(tmp_path, mutate(two_joint_robot(), old, new))
    with pytest.raises(RobotModelError) as info:
        load_robot(path)
    msg = str(info.value)
    assert msg.startswith(str(path) + ": ")
    for fragment in fragments:
        assert fragment in msg, (fragment, msg)
    capsys.readouterr()
    assert main(["robot", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err


def test_the_unmutated_robot_loads():
    """The base of the cases above is a valid robot (so each case tests only its own change)."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        chain = load_robot(write(Path(d), two_joint_robot()))
    assert chain.joint_names == ("j1", "j2") and chain.n == 2


def test_overflowing_axis_components_still_give_the_direction(tmp_path):
    """An axis "1e308 1e308 0" has an overflowing norm but a direction: (1, 1, 0) / sqrt 2."""
    path = write(tmp_path, mutate(two_joint_robot(), J1_AXIS, '<axis xyz="1e308 1e308 0"/>'))
    chain = load_robot(path)
    z1 = chain.fk(np.zeros(2))[0][:3, 2]  # F_0's z axis is joint 1's axis
    np.testing.assert_allclose(np.abs(z1), [2**-0.5, 2**-0.5, 0.0], atol=1e-15)


def test_large_urdf_limits_of_a_locked_joint_are_fine_and_narrowing_an_active_one_works(tmp_path):
    """Real URDFs write +-1e16 for "unbounded"; only an active joint needs a sane range."""
    path = write(tmp_path, mutate(two_joint_robot(), J1_LIMIT, 'lower="-1e16" upper="1e16"'))
    locked = load_robot(path, joints=["j2"])
    assert locked.locked == {"j1": 0.0}
    narrowed = load_robot(path, limits={"j1": (-1.0, 2.0)})
    np.testing.assert_allclose(narrowed.lower, [-1.0, -2.5])
    np.testing.assert_allclose(narrowed.upper, [2.0, 2.5])


def test_equal_limits_are_fine_for_a_locked_joint(tmp_path):
    path = write(tmp_path, mutate(two_joint_robot(), J1_LIMIT, 'lower="0.5" upper="0.5"'))
    chain = load_robot(path, joints=["j2"])
    assert chain.locked == {"j1": 0.5}
    np.testing.assert_allclose(chain.link_pose([0.0], "l1")[:3, 0], [np.cos(0.5), np.sin(0.5), 0.0], atol=1e-12)


MESH_FILES = {
    "empty": (b"", "has no triangles"),
    "text": (b"hello world\n", "has no triangles"),
    "no_faces": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "has no triangles"),
    "nan_vertex": (b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "has non-finite vertex coordinates"),
    "huge_vertex": (b"v 1e308 0 0\nv -1e308 0 0\nv 0 1 0\nf 1 2 3\n", "reaches 1e+308 m"),
    "bad_face_index": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "cannot read mesh"),
    "one_point": (b"v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n", None),
}


@pytest.mark.parametrize("case", sorted(MESH_FILES))
def test_bad_mesh_files(case, tmp_path, capsys):
    data, fragment = MESH_FILES[case]
    (tmp_path / "m.obj").write_bytes(data)
    path = write(
        tmp_path, mutate(two_joint_robot(), L0_COLLISION, L0_COLLISION.replace(L0_BOX, '<mesh filename="m.obj"/>'))
    )
    with pytest.raises(RobotModelError) as info:
        load_robot(path)
    msg = str(info.value)
    assert msg.startswith(str(path) + ": link 'l0' collision: ") and "m.obj" in msg
    # trimesh merges coincident vertices: a mesh of one point has no triangle left, or zero size
    assert (fragment in msg) if fragment else ("no triangles" in msg or "zero size" in msg), msg
    capsys.readouterr()
    assert main(["robot", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Warning" not in err


def test_mesh_scale_that_overflows_the_vertices(tmp_path):
    (tmp_path / "m.obj").write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    good = mutate(
        two_joint_robot(), L0_COLLISION, L0_COLLISION.replace(L0_BOX, '<mesh filename="m.obj" scale="2 3 1"/>')
    )
    chain = load_robot(write(tmp_path, good))
    shape = chain.bodies[0].collisions[0].shape
    np.testing.assert_allclose(sorted(map(tuple, shape.vertices)), [(0, 0, 0), (0, 3, 0), (2, 0, 0)])
    (tmp_path / "m10.obj").write_bytes(b"v 0 0 0\nv 10 0 0\nv 0 10 0\nf 1 2 3\n")
    for mesh, scale, fragment in (
        ("m.obj", "1e300 1 1", "reaches 1e+300 m"),
        ("m.obj", "1e-300 1e-300 1e-300", "smaller than 1e-09 m on every axis"),
        ("m10.obj", "1e308 1e308 1", "non-finite vertex"),
    ):  # 10 * 1e308 = inf
        bad = good.replace('m.obj" scale="2 3 1"', '%s" scale="%s"' % (mesh, scale))
        with pytest.raises(RobotModelError, match="link 'l0' collision: mesh .*%s" % mesh) as info:
            load_robot(write(tmp_path, bad, "bad.urdf"))
        assert fragment in str(info.value)


def test_mesh_that_is_not_a_mesh_or_not_a_file(tmp_path):
    (tmp_path / "m.dae").write_bytes(b"\x89PNG\r\n\x1a\n0000")
    (tmp_path / "d.stl").mkdir()
    text = two_joint_robot()
    for uri, fragment in (("m.dae", "cannot read mesh"), ("d.stl", "mesh 'd.stl' not found")):
        path = write(tmp_path, mutate(text, L0_COLLISION, L0_COLLISION.replace(L0_BOX, '<mesh filename="%s"/>' % uri)))
        with pytest.raises(RobotModelError, match="link 'l0' collision") as info:
            load_robot(path)
        assert fragment in str(info.value) and str(path) in str(info.value)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"fixed": {"j2": float("nan")}}, "locked value of joint 'j2' must be finite"),
        ({"fixed": {"j2": float("inf")}}, "locked value of joint 'j2' must be finite"),
        ({"fixed": {"j2": "abc"}}, "locked value of joint 'j2' is not a number"),
        ({"fixed": {"j2": [0.1]}}, "locked value of joint 'j2' is not a number"),
        ({"fixed": {"j2": 3.0}}, "locked value 3 of joint 'j2' is outside its limits [-2.5, 2.5]"),
        ({"fixed": [("j2", 0.0, 1.0)]}, "fixed must map joint names to values"),
        ({"fixed": {2: 0.0}}, "fixed must map joint names to values, got key 2"),
        ({"limits": {"j1": (float("nan"), 1.0)}}, "limits of joint 'j1' must be finite"),
        ({"limits": {"j1": "01"}}, "limits of joint 'j1' must be (lower, upper)"),
        ({"limits": {"j1": (-1.0, 1.0, 2.0)}}, "limits of joint 'j1' must be (lower, upper)"),
        ({"limits": {"j1": (0.5, 0.5)}}, "lower < upper"),
        ({"limits": {"j1": (0.5, 0.5 + 1e-9)}}, "narrower than 1e-06 rad in its given limits"),
        ({"limits": {"j1": (-3.0, 1.0)}}, "wider than the URDF's [-2.5, 2.5]"),
        ({"limits": 5}, "limits must map joint names to values"),
        ({"tip_link": ["l2"]}, "tip_link must be a link name"),
        ({"joints": [1]}, "joints must be joint names"),
    ],
)
def test_api_values_are_checked(kwargs, fragment, tmp_path):
    path = write(tmp_path, two_joint_robot())
    args = dict(kwargs)
    if "fixed" in args and isinstance(args["fixed"], dict) and "j2" in args["fixed"]:
        args["joints"] = ["j1"]
    with pytest.raises(RobotModelError) as info:
        load_robot(path, **args)
    assert str(path) in str(info.value) and fragment in str(info.value), str(info.value)


def test_continuous_locked_and_mimic_values_stay_in_range(tmp_path):
    text = mutate(two_joint_robot(), 'name="j2" type="revolute"', 'name="j2" type="continuous"')
    path = write(tmp_path, text)
    assert load_robot(path, joints=["j1"], fixed={"j2": 7.0}).locked == {"j2": 7.0}  # no limits, any turn
    with pytest.raises(RobotModelError, match=r"locked value 1e\+06 of joint 'j2' is beyond \+-1000 rad"):
        load_robot(path, joints=["j1"], fixed={"j2": 1e6})
    with pytest.raises(RobotModelError, match="locked value of joint 'j2' must be finite"):
        load_robot(path, joints=["j1"], fixed={"j2": float("-inf")})
    # a mimic joint whose value overflows the sane range
    links = [link_xml(n) for n in ("l0", "l1", "l2", "l3")]
    joints = [
        joint_xml("j1", "revolute", "l0", "l1"),
        joint_xml("j2", "revolute", "l1", "l2"),
        joint_xml("j3", "revolute", "l2", "l3", mimic=("j2", 1e300, 0.0)),
    ]
    path = write(tmp_path, robot_xml(links, joints), "mimic.urdf")
    assert load_robot(path, joints=["j1"]).locked == {"j2": 0.0, "j3": 0.0}
    with pytest.raises(RobotModelError, match="mimic joint 'j3' .*comes to 1e\\+300"):
        load_robot(path, joints=["j1"], fixed={"j2": 1.0})


def test_mimic_of_a_fixed_joint(tmp_path):
    links = [link_xml(n) for n in ("l0", "l1", "l2", "l3")]
    joints = [
        joint_xml("j1", "revolute", "l0", "l1"),
        joint_xml("f", "fixed", "l1", "l2"),
        joint_xml("j3", "revolute", "l2", "l3", mimic=("f", 1.0, 0.0)),
    ]
    with pytest.raises(RobotModelError, match="joint 'j3' .*mimics 'f', a fixed joint"):
        load_robot(write(tmp_path, robot_xml(links, joints)))


def test_deep_trees_and_mimic_chains_need_no_recursion(tmp_path):
    """Longer than Python's recursion limit: a revolute joint then 1100 fixed links, and 1100
    mimic joints in a row."""
    import sys

    n = sys.getrecursionlimit() + 100
    links = [link_xml("l%d" % k, '<sphere radius="0.01"/>') for k in range(n + 2)]
    joints = [joint_xml("j0", "revolute", "l0", "l1")]
    joints += [joint_xml("f%d" % k, "fixed", "l%d" % k, "l%d" % (k + 1), (0.001, 0, 0)) for k in range(1, n + 1)]
    chain = load_robot(write(tmp_path, robot_xml(links, joints)))
    assert chain.joint_names == ("j0",) and chain.tip_link == "l%d" % (n + 1)
    np.testing.assert_allclose(chain.link_pose([np.pi / 2], "l%d" % (n + 1))[:3, 3], [0, n * 0.001, 0], atol=1e-9)
    links = [link_xml("l%d" % k, '<sphere radius="0.01"/>') for k in range(n + 3)]
    joints = [joint_xml("j0", "revolute", "l0", "l1"), joint_xml("m0", "revolute", "l1", "l2")]
    joints += [
        joint_xml("m%d" % k, "revolute", "l%d" % (k + 1), "l%d" % (k + 2), mimic=("m%d" % (k - 1), 1.0, 0.001))
        for k in range(1, n + 1)
    ]
    chain = load_robot(write(tmp_path, robot_xml(links, joints), "mimic.urdf"), joints=["j0"], fixed={"m0": 0.1})
    assert chain.locked["m%d" % n] == pytest.approx(0.1 + n * 0.001)


# The classes that crashed the process (SIGSEGV in python-fcl on a NaN collision origin or an
# infinite radius) or ended in a traceback (AssertionError in the DH conversion, ValueError on a
# mesh scale, ZeroDivision/ValueError on a joint with lower == upper): a real subprocess, where a
# signal shows as a negative return code.
CRASHERS = [
    "collision_xyz_nan",
    "collision_rpy_nan",
    "sphere_inf",
    "box_1e200",
    "joint_rpy_nan",
    "joint_xyz_inf",
    "limit_equal",
    "mesh_scale_nan",
]


@pytest.mark.parametrize("case", CRASHERS)
def test_crash_classes_in_a_subprocess(case, tmp_path):
    import subprocess
    import sys

    old, new, fragments = BAD_NUMBERS[case]
    text = mutate(two_joint_robot(), old, new)
    if case == "mesh_scale_nan":  # on the collision geometry, with a real mesh behind it
        (tmp_path / "m.obj").write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
        text = mutate(
            two_joint_robot(), L0_COLLISION, L0_COLLISION.replace(L0_BOX, '<mesh filename="m.obj" scale="nan 1 1"/>')
        )
        fragments = ["link 'l0' collision <mesh scale>", "non-finite"]
    path = write(tmp_path, text)
    scene = tmp_path / "scene.yaml"
    scene.write_text(
        "obstacles:\n  - name: block\n    box: {size: [0.2, 0.2, 0.2]}\n    pose: {xyz: [0.4, 0.0, 0.1]}\n"
    )
    for argv in (["check", str(path), "--scene", str(scene), "--q", "0.1 0.2", "--no-cache"], ["robot", str(path)]):
        proc = subprocess.run(
            [sys.executable, "-m", "cspace_planner.cli", *argv],
            capture_output=True,
            text=True,
            timeout=300,
            cwd=str(tmp_path),
            env=dict(os.environ, XDG_CACHE_HOME=str(tmp_path)),
        )
        assert proc.returncode == 2, (argv, proc.returncode, proc.stderr[-2000:])
        assert proc.stdout == "" and proc.stderr.count("\n") == 1 and proc.stderr.startswith("error: " + str(path))
        for fragment in fragments:
            assert fragment in proc.stderr


def test_file_names_the_system_refuses(tmp_path):
    """Too long for the file system, or a directory: one RobotModelError, no OSError."""
    with pytest.raises(RobotModelError, match="no such URDF file"):
        load_robot(tmp_path / ("x" * 5000 + ".urdf"))
    with pytest.raises(RobotModelError, match="is a directory, not a URDF file"):
        load_robot(tmp_path)
    long = "y" * 5000
    for uri in (long + ".stl", "package://%s/m.stl" % long, "file://" + long):
        path = write(
            tmp_path,
            mutate(two_joint_robot(), L0_COLLISION, L0_COLLISION.replace(L0_BOX, '<mesh filename="%s"/>' % uri)),
        )
        with pytest.raises(RobotModelError, match="link 'l0' collision: mesh '.*' not found"):
            load_robot(path)
    path = write(
        tmp_path,
        mutate(two_joint_robot(), L0_COLLISION, L0_COLLISION.replace(L0_BOX, '<mesh filename="package://p/m.stl"/>')),
    )
    with pytest.raises(RobotModelError, match="mesh 'package://p/m.stl' not found"):
        load_robot(path, package_paths=[tmp_path / long])


def test_a_chains_arrays_are_read_only_and_its_hash_follows_its_content():
    """The content hash names the map a chain builds (cache keys, map checks): it must not go
    stale. A chain's arrays cannot be changed in place, and a chain made by
    dataclasses.replace hashes its own content."""
    from dataclasses import replace

    chain = load_robot(ROBOTS / "planar_2r.urdf")
    for arr in (
        chain.lower,
        chain.upper,
        chain.base,
        chain.axis_points,
        chain.dh.a,
        chain.dh.theta,
        chain.bodies[1].collisions[0].pose,
    ):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0
    narrow = replace(chain, upper=np.array([1.0, 2.9]))
    assert narrow.digest() != chain.digest()
    assert replace(narrow, upper=chain.upper).digest() == chain.digest()
    again = load_robot(ROBOTS / "planar_2r.urdf")
    assert again.digest() == chain.digest()


def test_a_collision_mesh_with_a_non_finite_vertex_is_refused(tmp_path):
    """trimesh's reading drops a triangle with a NaN vertex without a word; the robot loader
    checks the file's unmerged vertices first (binary STL here)."""
    import struct

    import trimesh

    data = bytearray(trimesh.creation.box((0.1, 0.1, 0.1)).export(file_type="stl"))
    data[96:100] = struct.pack("<f", float("nan"))  # the first vertex of the first triangle
    (tmp_path / "cube.stl").write_bytes(bytes(data))
    text = (ROBOTS / "planar_2r.urdf").read_text()
    box = '<geometry><box size="0.5 0.06 0.06"/></geometry>'
    at = text.index(box, text.index(box) + 1)  # the collision box of link_1 (the first is its visual)
    (tmp_path / "r.urdf").write_text(
        text[:at] + '<geometry><mesh filename="cube.stl"/></geometry>' + text[at + len(box) :]
    )
    with pytest.raises(RobotModelError, match=r"link 'link_1' collision: mesh .*cube.stl has non-finite vertex"):
        load_robot(tmp_path / "r.urdf")
