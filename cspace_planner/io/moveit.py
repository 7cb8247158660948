"""MoveIt's planning inputs beyond the obstacles: the MotionPlanRequest (a planning group, a
start state, a joint-space goal) and the PlanningScene's robot side (its ``robot_state`` and
``allowed_collision_matrix``). The obstacles of a PlanningScene are read by ``scene_moveit``.

``load_request`` reads the file as written (any robot); ``bind_request`` resolves it against a
URDF (and its SRDF): the group's movable joints are active, the start state's other movable
joints are locked at their values, and the goal's joint constraints give the goal. A MoveIt
robot state also names joints the URDF models as fixed (a gripper's finger joints, say):
they are ignored, logged once at INFO. A joint the robot lacks, a goal with pose
(position, orientation or visibility) constraints, a goal that leaves an active joint free or
constrains a joint outside the group, and a group missing from the SRDF are each one
``PlanningError`` naming the file, the line where the YAML gives one, and the joint or group.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import PlanningError
from ..model.geometry import MAX_JOINT_VALUE
from ..model.scene import show
from .scene_parse import Where, is_file, line_of, parse_yaml, to_float
from .srdf import group_joints, read_srdf_groups
from .urdf import MOVABLE, read_urdf

log = logging.getLogger(__name__)

__all__ = [
    "JointGoal",
    "MotionRequest",
    "RequestSetup",
    "SceneRobot",
    "bind_request",
    "load_request",
    "read_scene_robot",
]

MAX_REQUEST_BYTES = 16 * 2**20  # a MotionPlanRequest is a few kB; a larger file is not one
MAX_SCENE_BYTES = 1 << 30  # a PlanningScene with meshes inline may be large
POSE_CONSTRAINTS = ("position_constraints", "orientation_constraints", "visibility_constraints")


@dataclass(frozen=True)
class JointGoal:
    """One ``joint_constraints`` entry: ``position`` within ``[-below, +above]`` (rad or m)."""

    name: str
    position: float
    above: float
    below: float


@dataclass(frozen=True)
class MotionRequest:
    """A MotionPlanRequest as its file gives it.

    group : str or None — ``group_name``
    start : dict of str to float — ``start_state.joint_state``, joint name → position (rad or m)
    goal : tuple of JointGoal — the joint constraints of the (single) goal
    planner_id : str or None; allowed_planning_time : float or None — as given, for information
    source : Path
    """

    group: str | None
    start: Mapping[str, float]
    goal: tuple[JointGoal, ...]
    planner_id: str | None
    allowed_planning_time: float | None
    source: Path


@dataclass(frozen=True)
class RequestSetup:
    """A request resolved against a robot: what ``load_robot`` and ``plan`` take.

    joints : tuple of str — the active joints, chain order
    fixed : dict of str to float — the other movable joints, locked at their start values
    start, goal : (n,) float — URDF joint values of the active joints
    ignored : tuple of str — joints of the request the URDF models as fixed (or mimic)
    """

    joints: tuple[str, ...]
    fixed: Mapping[str, float]
    start: np.ndarray
    goal: np.ndarray
    ignored: tuple[str, ...]


class _RequestWhere(Where):
    """The scene parsers' message builder (``file:line: problem``), making PlanningErrors."""

    def error(self, message: str, obstacle: str | None = None, line: int | None = None) -> PlanningError:
        head = str(self.path) if line is None else "%s:%d" % (self.path, line)
        return PlanningError("%s: %s" % (head, message))


def _number(value, what: str, where: Where, line, *, least=None) -> float:
    """A finite number within ±MAX_JOINT_VALUE (the scene parsers' ``to_float``), at least ``least``
    when given; PlanningError naming the file and line."""
    out = to_float(value, what, where, line=line, bound=MAX_JOINT_VALUE)
    if least is not None and out < least:
        raise where.error("%s must be from %g to %g, got %s" % (what, least, MAX_JOINT_VALUE, show(value)), line=line)
    return out


def _mapping(value, what: str, where: Where, line) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise where.error("%s must be a mapping, got %s" % (what, show(value)), line=line)
    return value


def _joint_state(state, where: Where, line) -> dict[str, float]:
    """``{name: position}`` of a ``joint_state`` message (names unique, as many positions)."""
    state = _mapping(state, "joint_state", where, line)
    names, positions = state.get("name") or [], state.get("position") or []
    line = line_of(state) or line
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise where.error("joint_state.name must be a list of joint names, got %s" % show(names), line=line)
    if not isinstance(positions, list) or len(positions) != len(names):
        raise where.error(
            "joint_state.position must be a list of %d numbers (one per name), got %s" % (len(names), show(positions)),
            line=line,
        )
    out = {}
    for name, value in zip(names, positions):
        if name in out:
            raise where.error("joint_state names joint '%s' twice" % name, line=line)
        out[name] = _number(value, "position of joint '%s'" % name, where, line)
    return out


def _goal(constraints, where: Where, line) -> tuple[JointGoal, ...]:
    if not isinstance(constraints, list) or len(constraints) != 1:
        count = len(constraints) if isinstance(constraints, list) else show(constraints)
        raise where.error(
            "goal_constraints must be a list of one goal (its joint_constraints), got %s" % count, line=line
        )
    goal = _mapping(constraints[0], "goal_constraints[0]", where, line)
    line = line_of(goal) or line
    for key in POSE_CONSTRAINTS:
        if goal.get(key):
            raise where.error(
                "the goal has %s: pose goals are not supported; give the goal as joint_constraints" % key,
                line=line_of(goal, key) or line,
            )
    entries = goal.get("joint_constraints")
    if not isinstance(entries, list) or not entries:
        raise where.error("the goal has no joint_constraints", line=line)
    out, seen = [], set()
    for entry in entries:
        entry = _mapping(entry, "a joint constraint", where, line)
        at = line_of(entry) or line
        name = entry.get("joint_name")
        if not isinstance(name, str) or not name:
            raise where.error("a joint constraint needs a joint_name, got %s" % show(name), line=at)
        if name in seen:
            raise where.error("the goal constrains joint '%s' twice" % name, line=at)
        seen.add(name)
        if "position" not in entry:
            raise where.error("the joint constraint of '%s' has no position" % name, line=at)
        position = _number(entry["position"], "goal position of joint '%s'" % name, where, at)
        above = _number(entry.get("tolerance_above", 0.0), "tolerance_above of joint '%s'" % name, where, at, least=0.0)
        below = _number(entry.get("tolerance_below", 0.0), "tolerance_below of joint '%s'" % name, where, at, least=0.0)
        out.append(JointGoal(name, position, above, below))
    return tuple(out)


def _read_yaml(path, what: str, limit: int):
    """``(path, where, document)`` of a YAML file of at most ``limit`` bytes; PlanningError naming
    the file (and the line) when it is missing, too large, not UTF-8 or not YAML."""
    try:
        path = Path(path).expanduser()
    except TypeError:
        raise PlanningError("a %s must be given as a path, got %r" % (what, path)) from None
    where = _RequestWhere(path)
    if not is_file(path):
        raise where.error("%s file not found" % what)
    try:
        if path.stat().st_size > limit:
            raise where.error("larger than %d bytes: not a MoveIt %s" % (limit, what))
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise where.error("not UTF-8 text") from None
    except OSError as exc:
        raise where.error("cannot read: %s" % exc) from None
    return path, where, parse_yaml(text, where)


def load_request(path: str | Path) -> MotionRequest:
    """Read a MoveIt MotionPlanRequest YAML file.

    Parameters
    ----------
    path : str or Path
        The ``requestNNNN.yaml`` file (MotionBenchMaker's form: ``group_name``,
        ``start_state.joint_state``, ``goal_constraints`` with one goal of joint constraints).

    Returns
    -------
    MotionRequest

    Raises
    ------
    PlanningError
        Naming the file (and the line): it is missing, unreadable or not YAML; the start
        state's names and positions do not pair up or a position is not a finite number
        within ±MAX_JOINT_VALUE; the goal has pose constraints, no joint constraints, or
        more than one goal; a joint is constrained twice or a tolerance is negative.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from cspace_planner import load_request
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "request.yaml").write_text(
    ...     "group_name: manipulator\\n"
    ...     "start_state: {joint_state: {name: [joint_1, joint_2], position: [0.0, 0.5]}}\\n"
    ...     "goal_constraints:\\n"
    ...     "  - joint_constraints:\\n"
    ...     "      - {joint_name: joint_1, position: 1.0}\\n"
    ...     "      - {joint_name: joint_2, position: -0.5}\\n")
    >>> request = load_request(folder / "request.yaml")
    >>> request.group, dict(request.start), [(g.name, g.position) for g in request.goal]
    ('manipulator', {'joint_1': 0.0, 'joint_2': 0.5}, [('joint_1', 1.0), ('joint_2', -0.5)])
    >>> import shutil; shutil.rmtree(folder)
    """
    path, where, doc = _read_yaml(path, "request", MAX_REQUEST_BYTES)
    if not isinstance(doc, dict):
        raise where.error("a MotionPlanRequest must be a YAML mapping, got %s" % show(doc))
    if "goal_constraints" not in doc:
        raise where.error("no goal_constraints: not a MotionPlanRequest")
    group = doc.get("group_name")
    if group is not None and not isinstance(group, str):
        raise where.error("group_name must be a string, got %s" % show(group), line=line_of(doc, "group_name"))
    start_state = _mapping(doc.get("start_state"), "start_state", where, line_of(doc, "start_state"))
    start = (
        _joint_state(start_state.get("joint_state"), where, line_of(start_state, "joint_state")) if start_state else {}
    )
    goal = _goal(doc["goal_constraints"], where, line_of(doc, "goal_constraints"))
    planner_id = doc.get("planner_id")
    time = doc.get("allowed_planning_time")
    time = (
        None
        if time is None
        else _number(time, "allowed_planning_time", where, line_of(doc, "allowed_planning_time"), least=0.0)
    )
    return MotionRequest(group or None, start, goal, planner_id if isinstance(planner_id, str) else None, time, path)


def bind_request(
    request: MotionRequest, urdf, *, srdf=None, group: str | None = None, robot_state: Mapping[str, float] | None = None
) -> RequestSetup:
    """Resolve a request against a robot: active joints, locked joints, start and goal.

    Parameters
    ----------
    request : MotionRequest
    urdf : str or Path
        The robot's URDF.
    srdf : str or Path, optional
        Its MoveIt SRDF, whose ``<group>`` gives the active joints. Without one, the active
        joints are those the goal constrains.
    group : str, optional
        The SRDF group (default: the request's ``group_name``).
    robot_state : mapping of str to float, optional
        Joint values to use where the request's start state gives none (a PlanningScene's
        ``robot_state``).

    Returns
    -------
    RequestSetup

    Raises
    ------
    PlanningError
        A joint of the request the robot lacks; an active joint the start state (and
        ``robot_state``) or the goal leaves without a value; a goal on a joint outside the
        group; a group without an SRDF. ``RobotModelError`` from the URDF or SRDF (a group
        the SRDF lacks names the groups it has).
    """
    model = read_urdf(urdf)
    where = "%s (for %s)" % (request.source, model.path)
    state = dict(robot_state or {})
    state.update(request.start)
    known = set(state) | {g.name for g in request.goal}
    missing = sorted(n for n in known if n not in model.joints)
    if missing:
        raise PlanningError(
            "%s: the robot has no joint %s (joints: %s)"
            % (where, ", ".join("'%s'" % n for n in missing), ", ".join(model.movable_order))
        )
    driven = {n for n in known if model.joints[n].type not in MOVABLE or model.joints[n].mimic is not None}
    if driven:
        log.info("%s: joints the URDF fixes (or drives by mimic) are ignored: %s", where, ", ".join(sorted(driven)))
    name = group or request.group
    if srdf is not None and name:
        groups = read_srdf_groups(srdf)
        if name not in groups:
            raise PlanningError(
                "%s: group '%s' is not in the SRDF %s (groups: %s)"
                % (where, name, srdf, ", ".join(sorted(groups)) or "none")
            )
        joints = group_joints(srdf, name, model)
    elif name and group is not None:
        raise PlanningError("%s: --group %s needs the robot's SRDF" % (where, name))
    else:
        joints = tuple(j for j in model.movable_order if j in {g.name for g in request.goal} - driven)
    goals = {g.name: g.position for g in request.goal if g.name not in driven}
    outside = sorted(set(goals) - set(joints))
    if outside:
        raise PlanningError(
            "%s: the goal constrains %s, outside the active joints (%s)"
            % (where, ", ".join("'%s'" % n for n in outside), ", ".join(joints))
        )
    for what, values in (("start state", state), ("goal", goals)):
        lacking = [j for j in joints if j not in values]
        if lacking:
            raise PlanningError(
                "%s: the %s gives no value for active joint%s %s"
                % (where, what, "s" if len(lacking) > 1 else "", ", ".join("'%s'" % j for j in lacking))
            )
    fixed = {n: v for n, v in state.items() if n not in joints and n not in driven}
    return RequestSetup(
        tuple(joints),
        fixed,
        np.array([state[j] for j in joints]),
        np.array([goals[j] for j in joints]),
        tuple(sorted(driven)),
    )


@dataclass(frozen=True)
class SceneRobot:
    """The robot side of a MoveIt PlanningScene.

    state : dict of str to float — ``robot_state.joint_state``, joint name → position
    allowed : frozenset of frozenset — ``allowed_collision_matrix`` entries that allow a
        collision, as ``{name_a, name_b}`` pairs (robot links and world objects alike; the
        caller keeps the pairs of two robot links)
    """

    state: Mapping[str, float]
    allowed: frozenset

    def link_pairs(self, links) -> list[tuple[str, str]]:
        """The allowed pairs of two of ``links`` (the robot's link names), each sorted, in order:
        the ACM's robot–robot entries, as allowed self-collision pairs."""
        links = set(links)
        return sorted(tuple(sorted(p)) for p in self.allowed if len(p) == 2 and p <= links)


def _acm(acm, where: Where, line) -> frozenset:
    acm = _mapping(acm, "allowed_collision_matrix", where, line)
    if not acm:
        return frozenset()
    line = line_of(acm) or line
    names, rows = acm.get("entry_names") or [], acm.get("entry_values") or []
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise where.error(
            "allowed_collision_matrix.entry_names must be a list of names, got %s" % show(names), line=line
        )
    if len(set(names)) != len(names):
        raise where.error("allowed_collision_matrix.entry_names lists a name twice", line=line)
    if not isinstance(rows, list) or len(rows) != len(names):
        raise where.error(
            "allowed_collision_matrix.entry_values must be %d rows (one per name), got %s" % (len(names), show(rows)),
            line=line,
        )
    pairs = set()
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != len(names) or not all(isinstance(v, bool) for v in row):
            raise where.error(
                "allowed_collision_matrix.entry_values row %d (%s) must be %d booleans, got %s"
                % (i, names[i], len(names), show(row)),
                line=line,
            )
        pairs.update(frozenset((names[i], names[j])) for j, v in enumerate(row) if v and j != i)
    for pair in pairs:  # MoveIt's matrix is symmetric; one that is not says two things
        a, b = sorted(pair)
        if rows[names.index(a)][names.index(b)] != rows[names.index(b)][names.index(a)]:
            raise where.error(
                "allowed_collision_matrix is not symmetric: (%s, %s) and (%s, %s) differ" % (a, b, b, a), line=line
            )
    return frozenset(pairs)


def read_scene_robot(path: str | Path) -> SceneRobot:
    """The ``robot_state`` and ``allowed_collision_matrix`` of a MoveIt PlanningScene YAML.

    Parameters
    ----------
    path : str or Path
        The ``sceneNNNN.yaml`` file (its obstacles are read by ``load_scene``).

    Returns
    -------
    SceneRobot
        Empty when the file gives neither.

    Raises
    ------
    PlanningError
        Naming the file and line: the file is missing or not YAML; the joint state's names and
        positions do not pair up; the matrix is not square booleans, names an entry twice, or
        is not symmetric.
    """
    path, where, doc = _read_yaml(path, "scene", MAX_SCENE_BYTES)
    if not isinstance(doc, dict):
        return SceneRobot({}, frozenset())
    robot_state = _mapping(doc.get("robot_state"), "robot_state", where, line_of(doc, "robot_state"))
    state = (
        _joint_state(robot_state.get("joint_state"), where, line_of(robot_state, "joint_state")) if robot_state else {}
    )
    return SceneRobot(state, _acm(doc.get("allowed_collision_matrix"), where, line_of(doc, "allowed_collision_matrix")))
