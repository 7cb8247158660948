"""MoveIt's planning inputs: MotionPlanRequest YAML, SRDF groups, a PlanningScene's robot state and
allowed collision matrix — read as a MoveIt user has them (MotionBenchMaker's UR5 and Panda files
in tests/data/mbm, and hand-written variants), checked against the files' own text."""

from __future__ import annotations

import logging
import re

import numpy as np
import pytest
import yaml
from conftest import ROBOTS, ROOT
from urdf_factory import joint_xml, link_xml, robot_xml

from cspace_planner import load_robot
from cspace_planner.errors import CSpaceError, PlanningError, RobotModelError
from cspace_planner.io.moveit import bind_request, load_request, read_scene_robot
from cspace_planner.io.srdf import group_joints, read_srdf_groups
from cspace_planner.io.urdf import read_urdf

MBM = ROOT / "tests" / "data" / "mbm"
UR5_ARM = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)


def write(tmp_path, name, doc):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc) if not isinstance(doc, str) else doc)
    return path


def request_doc(goal, start_names=(), start_values=(), group="manipulator"):
    return {
        "group_name": group,
        "goal_constraints": [{"joint_constraints": [{"joint_name": n, "position": v} for n, v in goal.items()]}],
        "start_state": {"joint_state": {"name": list(start_names), "position": list(start_values)}},
    }


# -- the MotionBenchMaker files as they are ---------------------------------------------------------


@pytest.mark.parametrize(
    "robot,request_file,group,n",
    [
        ("ur5", "box_ur5_request0001.yaml", "manipulator", 6),
        ("panda", "box_panda_request0001.yaml", "panda_arm", 7),
    ],
)
def test_a_motionbenchmaker_request_binds_to_its_robot(robot, request_file, group, n, caplog):
    text = (MBM / request_file).read_text()
    doc = yaml.safe_load(text)
    request = load_request(MBM / request_file)
    assert request.group == group
    names, positions = doc["start_state"]["joint_state"]["name"], doc["start_state"]["joint_state"]["position"]
    assert dict(request.start) == dict(zip(names, map(float, positions)))
    goal = {c["joint_name"]: float(c["position"]) for c in doc["goal_constraints"][0]["joint_constraints"]}
    with caplog.at_level(logging.INFO, logger="cspace_planner.io.moveit"):
        setup = bind_request(request, MBM / ("%s.urdf" % robot), srdf=MBM / ("%s.srdf" % robot))
    assert len(setup.joints) == n and set(setup.joints) == set(goal)
    # chain order: each active joint's child link lies below the previous one's
    model = read_urdf(MBM / ("%s.urdf" % robot))
    assert [model.path_to(model.joints[j].child)[-1] for j in setup.joints] == list(setup.joints)
    for i, j in enumerate(setup.joints[1:], 1):
        assert setup.joints[i - 1] in model.path_to(model.joints[j].child)
    np.testing.assert_array_equal(setup.start, [request.start[j] for j in setup.joints])
    np.testing.assert_array_equal(setup.goal, [goal[j] for j in setup.joints])
    # the robot state's finger joints are fixed in these URDFs: ignored, said once, quietly
    fixed_in_urdf = sorted(n for n in names if model.joints[n].type == "fixed")
    assert fixed_in_urdf and list(setup.ignored) == fixed_in_urdf and dict(setup.fixed) == {}
    said = [r for r in caplog.records if "ignored" in r.getMessage()]
    assert len(said) == 1 and said[0].levelno == logging.INFO
    assert all(name in said[0].getMessage() for name in fixed_in_urdf)


def test_srdf_groups_as_written():
    groups = read_srdf_groups(MBM / "ur5.srdf")
    assert set(groups) == {"manipulator", "gripper"}
    assert [(b, t) for b, t, _ in groups["manipulator"].chains] == [("base_link", "ee_link")]
    text = (MBM / "ur5.srdf").read_text().splitlines()
    assert '<group name="manipulator">' in text[groups["manipulator"].line - 1]
    model = read_urdf(MBM / "ur5.urdf")
    assert group_joints(MBM / "ur5.srdf", "manipulator", model) == UR5_ARM
    # the gripper group's joints are all fixed (or mimic) in this URDF: it moves nothing
    with pytest.raises(RobotModelError, match="group 'gripper' moves no joint"):
        group_joints(MBM / "ur5.srdf", "gripper", model)
    with pytest.raises(RobotModelError, match=r"no group 'arm' in the SRDF \(groups: gripper, manipulator\)"):
        group_joints(MBM / "ur5.srdf", "arm", model)


def test_scene_robot_state_and_allowed_collision_matrix():
    doc = yaml.safe_load((MBM / "box_ur5_scene0001.yaml").read_text())
    robot = read_scene_robot(MBM / "box_ur5_scene0001.yaml")
    js = doc["robot_state"]["joint_state"]
    assert dict(robot.state) == dict(zip(js["name"], map(float, js["position"])))
    names, rows = doc["allowed_collision_matrix"]["entry_names"], doc["allowed_collision_matrix"]["entry_values"]
    expected = {
        frozenset((names[i], names[j])) for i in range(len(names)) for j in range(len(names)) if i != j and rows[i][j]
    }
    assert robot.allowed == expected and len(expected) > 10
    assert frozenset(("base_link", "shoulder_link")) in robot.allowed
    assert frozenset(("base_link", "forearm_link")) not in robot.allowed


# -- the arm6 with its SRDF: active, locked and ignored joints ----------------------------------------


def test_the_start_states_other_movable_joints_are_locked(tmp_path):
    goal = {"joint_%d" % k: 0.1 * k for k in range(1, 7)}
    names = ["joint_%d" % k for k in range(1, 7)] + ["finger_left_joint", "finger_right_joint"]
    values = [0.0, -0.2, 0.3, 0.0, 0.5, 0.0, 0.01, 0.012]
    path = write(tmp_path, "request.yaml", request_doc(goal, names, values))
    setup = bind_request(load_request(path), ROBOTS / "arm6.urdf", srdf=ROBOTS / "arm6.srdf")
    assert setup.joints == tuple("joint_%d" % k for k in range(1, 7))
    # the right finger mimics the left one in arm6.urdf: it follows, its state value is ignored
    assert dict(setup.fixed) == {"finger_left_joint": 0.01} and setup.ignored == ("finger_right_joint",)
    np.testing.assert_array_equal(setup.start, values[:6])
    np.testing.assert_array_equal(setup.goal, [goal[j] for j in setup.joints])
    chain = load_robot(ROBOTS / "arm6.urdf", joints=setup.joints, fixed=setup.fixed)
    assert chain.joint_names == setup.joints and chain.locked["finger_left_joint"] == 0.01


def test_without_an_srdf_the_goal_names_the_active_joints(tmp_path):
    goal = {"joint_3": 0.3, "joint_1": 0.1}  # out of order in the file: chain order out
    path = write(tmp_path, "request.yaml", request_doc(goal, ["joint_1", "joint_3", "joint_5"], [0.0, 0.2, 0.4]))
    setup = bind_request(load_request(path), ROBOTS / "arm6.urdf")
    assert setup.joints == ("joint_1", "joint_3") and dict(setup.fixed) == {"joint_5": 0.4}


def test_the_scene_robot_state_fills_what_the_start_state_leaves_out(tmp_path):
    goal = {"joint_1": 0.1, "joint_2": 0.2}
    path = write(tmp_path, "request.yaml", request_doc(goal, ["joint_1"], [0.5], group=None))
    request = load_request(path)
    with pytest.raises(PlanningError, match="start state gives no value for active joint 'joint_2'"):
        bind_request(request, ROBOTS / "arm6.urdf")
    setup = bind_request(request, ROBOTS / "arm6.urdf", robot_state={"joint_1": 9.0, "joint_2": -0.25})
    np.testing.assert_array_equal(setup.start, [0.5, -0.25])  # the request's own start wins


def test_fixed_and_mimic_joints_of_a_state_are_ignored(tmp_path):
    links = [link_xml("base"), link_xml("l1"), link_xml("l2"), link_xml("finger"), link_xml("finger2")]
    joints = [
        joint_xml("j1", "revolute", "base", "l1"),
        joint_xml("j2", "revolute", "l1", "l2", xyz=(0, 0, 0.3)),
        joint_xml("grip", "fixed", "l2", "finger", xyz=(0, 0, 0.3)),
        joint_xml("grip2", "prismatic", "l2", "finger2", axis=(1, 0, 0), limits=(0, 0.04), mimic=("j2", 0.01, 0.0)),
    ]
    urdf = tmp_path / "r.urdf"
    urdf.write_text(robot_xml(links, joints))
    path = write(
        tmp_path,
        "request.yaml",
        request_doc({"j1": 0.2, "j2": 0.3}, ["j1", "j2", "grip", "grip2"], [0, 0, 0.7, 0.02], group=None),
    )
    setup = bind_request(load_request(path), urdf)
    assert setup.joints == ("j1", "j2") and setup.ignored == ("grip", "grip2") and dict(setup.fixed) == {}


# -- one clear error ----------------------------------------------------------------------------------


def error_of(tmp_path, doc, *, srdf=True, group=None):
    path = write(tmp_path, "request.yaml", doc)
    with pytest.raises(CSpaceError) as info:  # PlanningError, or RobotModelError for the SRDF
        bind_request(load_request(path), ROBOTS / "arm6.urdf", srdf=ROBOTS / "arm6.srdf" if srdf else None, group=group)
    message = str(info.value)
    assert message.startswith(str(path)) and "\n" not in message
    return message


def test_pose_goals_are_refused_by_name(tmp_path):
    doc = {
        "group_name": "manipulator",
        "goal_constraints": [
            {"position_constraints": [{"link_name": "tool0", "target_point_offset": {"x": 0, "y": 0, "z": 0}}]}
        ],
    }
    message = error_of(tmp_path, doc)
    assert "position_constraints: pose goals are not supported" in message
    assert re.match(r".*request\.yaml:\d+: ", message)  # with the line


@pytest.mark.parametrize(
    "doc,expected",
    [
        (request_doc({"joint_1": 0.1, "elbow": 0.2}, ["joint_1"], [0.0]), "the robot has no joint 'elbow'"),
        (request_doc({"joint_1": 0.1}, ["wrist_9"], [0.0]), "the robot has no joint 'wrist_9'"),
        (
            request_doc({"joint_1": 0.1}, ["joint_1"], [0.0], group="arm"),
            "group 'arm' is not in the SRDF %s (groups: gripper, manipulator)" % (ROBOTS / "arm6.srdf"),
        ),
        (
            request_doc(
                {
                    "joint_1": 0.1,
                    "joint_2": 0.2,
                    "joint_3": 0.3,
                    "joint_4": 0,
                    "joint_5": 0,
                    "joint_6": 0,
                    "finger_left_joint": 0.01,
                },
                ["joint_%d" % k for k in range(1, 7)],
                [0] * 6,
            ),
            "the goal constrains 'finger_left_joint', outside the active joints",
        ),
        (
            request_doc({"joint_1": 0.1}, ["joint_1"], [0.0]),
            "the start state gives no value for active joints 'joint_2', 'joint_3', 'joint_4', 'joint_5', 'joint_6'",
        ),
        (
            request_doc({"joint_1": 0.1}, ["joint_%d" % k for k in range(1, 7)], [0] * 6),
            "the goal gives no value for active joints 'joint_2', 'joint_3', 'joint_4', 'joint_5', 'joint_6'",
        ),
        (
            {"goal_constraints": [{"joint_constraints": [{"joint_name": "joint_1", "position": float("nan")}]}]},
            "goal position of joint 'joint_1' must be finite",
        ),
        (
            {
                "goal_constraints": [
                    {"joint_constraints": [{"joint_name": "joint_1", "position": 0.1}]},
                    {"joint_constraints": [{"joint_name": "joint_1", "position": 0.2}]},
                ]
            },
            "a list of one goal",
        ),
        (
            {
                "goal_constraints": [
                    {
                        "joint_constraints": [
                            {"joint_name": "joint_1", "position": 0.1},
                            {"joint_name": "joint_1", "position": 0.2},
                        ]
                    }
                ]
            },
            "constrains joint 'joint_1' twice",
        ),
        (
            {
                "goal_constraints": [
                    {"joint_constraints": [{"joint_name": "joint_1", "position": 0.1, "tolerance_above": -1}]}
                ]
            },
            "tolerance_above",
        ),
        ({"goal_constraints": [{"joint_constraints": []}]}, "no joint_constraints"),
        (
            {
                "goal_constraints": [{"joint_constraints": [{"joint_name": "joint_1", "position": 0.1}]}],
                "start_state": {"joint_state": {"name": ["joint_1", "joint_2"], "position": [0.0]}},
            },
            "a list of 2 numbers (one per name)",
        ),
        ({"start_state": {}}, "no goal_constraints: not a MotionPlanRequest"),
        ("- just\n- a list\n", "must be a YAML mapping"),
        ("goal_constraints: [\n", "YAML does not parse"),
    ],
)
def test_bad_requests(tmp_path, doc, expected):
    assert expected in error_of(tmp_path, doc)


def test_a_group_needs_an_srdf(tmp_path):
    doc = request_doc({"joint_1": 0.1}, ["joint_1"], [0.0])
    assert "--group manipulator needs the robot's SRDF" in error_of(tmp_path, doc, srdf=False, group="manipulator")


def test_a_missing_request_file(tmp_path):
    with pytest.raises(PlanningError, match="request file not found"):
        load_request(tmp_path / "nope.yaml")


@pytest.mark.parametrize(
    "acm,expected",
    [
        ({"entry_names": ["a", "b"], "entry_values": [[False, True], [False, False]]}, "not symmetric"),
        ({"entry_names": ["a", "b"], "entry_values": [[False, True]]}, "must be 2 rows"),
        ({"entry_names": ["a", "a"], "entry_values": [[False, False], [False, False]]}, "lists a name twice"),
        ({"entry_names": ["a", "b"], "entry_values": [[False, 1], [1, False]]}, "must be 2 booleans"),
    ],
)
def test_bad_collision_matrices(tmp_path, acm, expected):
    path = write(tmp_path, "scene.yaml", {"name": "s", "allowed_collision_matrix": acm})
    with pytest.raises(PlanningError, match=expected):
        read_scene_robot(path)
