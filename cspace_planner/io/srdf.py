"""The planning groups of a MoveIt SRDF, resolved against the URDF's kinematic tree.

A ``<group>`` lists any of ``<joint name>``, ``<link name>``, ``<chain base_link tip_link>`` and
``<group name>`` (a subgroup), with MoveIt's meaning: a chain holds every link from its base to
its tip and the joints whose child is one of those links (the base link's parent joint
included); a link brings its parent joint; a subgroup brings its own members. The joints a
planner moves are the group's movable ones (revolute, continuous, prismatic; mimic joints
follow their leader), in the URDF's chain order.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from xml.parsers import expat

from ..errors import RobotModelError
from .urdf import MOVABLE, UrdfModel, is_file

__all__ = ["SrdfGroup", "group_joints", "read_srdf_groups"]

MAX_SRDF_BYTES = 64 * 2**20  # an SRDF of a real robot is a few hundred kB


@dataclass(frozen=True)
class SrdfGroup:
    """One ``<group>`` of an SRDF, as written (names are not yet checked against a URDF).

    name : str
    joints, links, subgroups : tuple of (str, int) — a member's name and its line
    chains : tuple of (str, str, int) — ``(base_link, tip_link, line)``
    line : int — the line of the ``<group>`` element
    """

    name: str
    joints: tuple[tuple[str, int], ...]
    links: tuple[tuple[str, int], ...]
    chains: tuple[tuple[str, str, int], ...]
    subgroups: tuple[tuple[str, int], ...]
    line: int


def _tags(path: Path) -> list[tuple[str, dict, int, int]]:
    """``(tag, attributes, line, depth)`` of every start tag of the SRDF, in document order."""
    try:
        path = Path(path).expanduser()
    except TypeError:
        raise RobotModelError("an SRDF must be given as a path, got %r" % (path,)) from None
    if not is_file(path):
        raise RobotModelError("%s: SRDF file not found" % path)
    try:
        if path.stat().st_size > MAX_SRDF_BYTES:
            raise RobotModelError("%s: SRDF file larger than %d bytes" % (path, MAX_SRDF_BYTES))
        data = path.read_bytes()
    except OSError as exc:
        raise RobotModelError("%s: cannot read SRDF: %s" % (path, exc)) from None
    parser = expat.ParserCreate()
    tags, depth = [], [0]

    def start(tag, attrs):
        tags.append((tag, attrs, parser.CurrentLineNumber, depth[0]))
        depth[0] += 1

    def end(tag):
        depth[0] -= 1

    parser.StartElementHandler, parser.EndElementHandler = start, end
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise RobotModelError(
            "%s:%d: SRDF is not well-formed XML: %s" % (path, exc.lineno, expat.ErrorString(exc.code))
        ) from None
    if not tags or tags[0][0] != "robot":
        raise RobotModelError("%s: SRDF root element must be <robot>" % path)
    return tags


def read_srdf_groups(path) -> dict[str, SrdfGroup]:
    """The ``<group>`` elements of an SRDF, by name.

    Parameters
    ----------
    path : str or Path
        The SRDF file.

    Returns
    -------
    dict of str to SrdfGroup

    Raises
    ------
    RobotModelError
        Naming the file and line: the file is missing, unreadable or not XML; a group has
        no name or is defined twice; a member lacks the attribute that names it.
    """
    tags = _tags(path)
    groups: dict[str, SrdfGroup] = {}
    i = 0
    while i < len(tags):
        tag, attrs, line, depth = tags[i]
        i += 1
        if tag != "group" or depth != 1:
            continue
        name = attrs.get("name")
        if not name:
            raise RobotModelError("%s:%d: <group> needs a name" % (path, line))
        if name in groups:
            raise RobotModelError(
                "%s:%d: group '%s' is defined twice (first at line %d)" % (path, line, name, groups[name].line)
            )
        members = {"joint": [], "link": [], "chain": [], "group": []}
        while i < len(tags) and tags[i][3] > depth:
            m_tag, m_attrs, m_line, m_depth = tags[i]
            i += 1
            if m_depth != depth + 1 or m_tag not in members:
                continue
            if m_tag == "chain":
                base, tip = m_attrs.get("base_link"), m_attrs.get("tip_link")
                if not base or not tip:
                    raise RobotModelError(
                        "%s:%d: <chain> of group '%s' needs base_link and tip_link" % (path, m_line, name)
                    )
                members["chain"].append((base, tip, m_line))
            else:
                member = m_attrs.get("name")
                if not member:
                    raise RobotModelError("%s:%d: <%s> of group '%s' needs a name" % (path, m_line, m_tag, name))
                members[m_tag].append((member, m_line))
        groups[name] = SrdfGroup(
            name,
            tuple(members["joint"]),
            tuple(members["link"]),
            tuple(members["chain"]),
            tuple(members["group"]),
            line,
        )
    return groups


def _chain_joints(model: UrdfModel, base: str, tip: str, where: str) -> list[str]:
    for link in (base, tip):
        if link not in model.links:
            raise RobotModelError("%s: unknown link '%s' in the URDF %s" % (where, link, model.path))
    to_tip, to_base = model.path_to(tip), model.path_to(base)
    if to_tip[: len(to_base)] != to_base:
        raise RobotModelError(
            "%s: link '%s' is not on the way from the root to '%s' in %s" % (where, base, tip, model.path)
        )
    own = to_tip[len(to_base) :]
    return ([to_base[-1]] if to_base else []) + own  # the base link's parent joint, then the chain


def group_joints(path, name: str, model: UrdfModel) -> tuple[str, ...]:
    """The movable, non-mimic joints of SRDF group ``name``, in the URDF's chain order.

    Parameters
    ----------
    path : str or Path
        The SRDF file.
    name : str
        The group.
    model : UrdfModel
        The robot's URDF (``cspace_planner.io.urdf.read_urdf``).

    Returns
    -------
    tuple of str

    Raises
    ------
    RobotModelError
        The group is not in the SRDF (the message lists those that are), a member names a
        joint or link the URDF lacks, a subgroup cycle, or the group moves no joint.
    """
    groups = read_srdf_groups(path)
    if name not in groups:
        raise RobotModelError(
            "%s: no group '%s' in the SRDF (groups: %s)" % (path, name, ", ".join(sorted(groups)) or "none")
        )
    found: set[str] = set()

    def collect(group: SrdfGroup, stack: tuple[str, ...]):
        for joint, line in group.joints:
            if joint not in model.joints:
                raise RobotModelError(
                    "%s:%d: group '%s' names joint '%s', which %s does not have"
                    % (path, line, group.name, joint, model.path)
                )
            found.add(joint)
        for link, line in group.links:
            if link not in model.links:
                raise RobotModelError(
                    "%s:%d: group '%s' names link '%s', which %s does not have"
                    % (path, line, group.name, link, model.path)
                )
            if link in model.parent_joint:
                found.add(model.parent_joint[link])
        for base, tip, line in group.chains:
            found.update(_chain_joints(model, base, tip, "%s:%d: group '%s'" % (path, line, group.name)))
        for sub, line in group.subgroups:
            if sub in stack:
                raise RobotModelError(
                    "%s:%d: group '%s' contains itself through %s" % (path, line, sub, " -> ".join(stack + (sub,)))
                )
            if sub not in groups:
                raise RobotModelError(
                    "%s:%d: group '%s' names subgroup '%s', which the SRDF does not define"
                    % (path, line, group.name, sub)
                )
            collect(groups[sub], stack + (sub,))

    collect(groups[name], (name,))
    movable = tuple(
        j for j in model.joint_order if j in found and model.joints[j].type in MOVABLE and model.joints[j].mimic is None
    )
    if not movable:
        raise RobotModelError("%s:%d: group '%s' moves no joint of %s" % (path, groups[name].line, name, model.path))
    return movable
