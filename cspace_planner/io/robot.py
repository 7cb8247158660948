"""The robot model: a URDF serial chain turned into Denavit–Hartenberg form.

``load_robot`` reads a URDF through yourdfpy, picks the active joints, folds
locked, fixed and mimic joints (and links hanging off the chain) into rigid
bodies, and expresses every body's geometry in its DH frame. ``Chain`` is the
value the rest of the pipeline works on: pure data plus forward kinematics.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import RobotModelError
from ..model.chain import Body, Chain, Geometry
from ..model.geometry import MAX_JOINT_VALUE, MIN_JOINT_RANGE, invert, pose_problem
from ..model.kinematics import JointKind, dh_from_axes
from . import urdf as urdf_io

log = logging.getLogger(__name__)


def load_robot(
    urdf: str | Path,
    *,
    joints: str | Sequence[str] | None = None,
    fixed: Mapping[str, float] | None = None,
    tip_link: str | None = None,
    package_paths: str | Path | Iterable[str | Path] = (),
    limits: Mapping[str, tuple[float, float]] | None = None,
) -> Chain:
    """Load a URDF as a serial DH chain.

    The URDF is read through yourdfpy; the active joints are picked, locked, fixed and
    mimic joints (and links hanging off the chain, such as gripper fingers) are folded
    into rigid bodies, and every body's collision and visual geometry is expressed in
    its DH frame.

    Parameters
    ----------
    urdf : str or Path
        The URDF file (``~`` is expanded).
    joints : str or sequence of str, optional
        The active joints, in chain order (a single name may be given as a str).
        Default: every actuated (revolute, continuous or prismatic, not mimic) joint on
        the path from the root link to ``tip_link``.
    fixed : mapping of str to float, optional
        Joints to lock, joint name -> value (rad or m). Every other movable joint that
        is not active is locked at 0 clamped into its limits; mimic joints follow
        their leader.
    tip_link : str, optional
        End of the chain. Default: the end of the single longest serial path from the
        root (branches with at most one movable joint, such as fingers, hang off it),
        or, when ``joints`` is given and not on that path, the child link of the last
        of ``joints``.
    package_paths : str, Path or iterable of them, optional
        Folders that hold package folders, for ``package://`` mesh URIs.
    limits : mapping of str to (float, float), optional
        Narrower limits ``(lower, upper)`` for active joints (rad or m), inside the
        URDF's. A continuous joint given limits becomes a bounded revolute joint. A
        map's cells tile the limits, so a UR-style ±2π joint that only needs one turn
        gets cells half as wide for the same memory.

    Returns
    -------
    Chain
        ``joint_names`` (n str, chain order), ``kinds`` (n JointKind), ``lower`` and
        ``upper`` ((n,) float, read-only, rad or m; continuous joints [-π, π]), the DH
        table, ``base`` ((4, 4) float, the pose of F_0 in the world = root link frame),
        ``bodies`` (n + 1: body 0 fixed to the world, body k carried by joint k) and
        ``locked`` (every other movable joint -> its value). Its content hash
        (``digest()``) is computed here, once.

    Raises
    ------
    RobotModelError
        Naming the file and the joint or link: the file is missing, unreadable or not a
        URDF; a number of the URDF is out of its sane range (checked where it is read,
        see :mod:`.urdf`); ``joints`` names an unknown joint, one off the chain to the
        tip, a fixed or mimic joint, lists a joint twice or out of chain order;
        ``tip_link`` is unknown, or the default tip is ambiguous (the message lists the
        candidates); the chain has no actuated joint or holds a floating or planar
        joint; a ``fixed`` value is not a finite number, lies outside its joint's
        limits or beyond ±MAX_JOINT_VALUE, or names an active, fixed or mimic joint; a
        mimic joint follows an active joint, forms a cycle, or comes to a value beyond
        ±MAX_JOINT_VALUE; ``limits`` names a joint that is not active, is not
        ``(lower, upper)`` with finite lower < upper, or is wider than the URDF's; an
        active joint's range is narrower than MIN_JOINT_RANGE or reaches beyond
        ±MAX_JOINT_VALUE; ``fixed`` or ``limits`` is not a mapping keyed by joint
        names; the DH model derived from the URDF is not finite.

    Examples
    --------
    >>> from cspace_planner import load_robot
    >>> from cspace_planner.io.bundled import data_dir
    >>> chain = load_robot(data_dir("robots") / "planar_2r.urdf")
    >>> chain.joint_names, chain.root_link, chain.tip_link
    (('joint_1', 'joint_2'), 'base_link', 'tool0')
    >>> chain.lower.tolist(), chain.upper.tolist()
    ([-2.9, -2.9], [2.9, 2.9])
    >>> chain.fk([0.0, 0.0]).shape  # DH frames F_0 ... F_n in the world
    (3, 4, 4)

    Three joints of the 6-joint arm; the wrist and the gripper are locked at 0:

    >>> arm = load_robot(data_dir("robots") / "arm6.urdf", joints=["joint_1", "joint_2", "joint_3"])
    >>> arm.n, sorted(arm.locked)
    (3, ['finger_left_joint', 'finger_right_joint', 'joint_4', 'joint_5', 'joint_6'])

    A continuous joint given limits is revolute:

    >>> arm3 = load_robot(data_dir("robots") / "planar_3r.urdf", limits={"joint_3": (-1.0, 1.0)})
    >>> [kind.value for kind in arm3.kinds]
    ['revolute', 'revolute', 'revolute']
    >>> load_robot(data_dir("robots") / "planar_2r.urdf", joints=["elbow"])
    Traceback (most recent call last):
    ...
    cspace_planner.errors.RobotModelError: .../planar_2r.urdf: unknown joint 'elbow' in joints (joints: ...)
    """
    model = urdf_io.read_urdf(urdf)
    path = model.path
    fixed = _mapping(path, "fixed", fixed)
    limits = _mapping(path, "limits", limits)
    if isinstance(package_paths, (str, Path)):
        package_paths = [package_paths]
    joints = _joint_names(path, joints)
    if tip_link is not None and not isinstance(tip_link, str):
        raise RobotModelError("%s: tip_link must be a link name, got %r" % (path, tip_link))
    tip = _choose_tip(model, tip_link, joints)
    chain_path = model.path_to(tip)  # joints from the root to the tip, in order
    active = _choose_active(model, chain_path, joints, tip)
    values = _locked_values(model, active, fixed)

    # world poses of every link at the zero configuration (active joints at 0)
    q0 = dict(values)
    q0.update({name: 0.0 for name in active})
    link_world = model.link_poses(q0)
    axes = _joint_axes(model, active, link_world)
    if not active:
        raise RobotModelError("%s: the chain from '%s' to '%s' has no actuated joint" % (path, model.root, tip))
    prismatic = np.array([model.joints[nm].type == "prismatic" for nm in active])
    base, table, frames0 = dh_from_axes(np.array(axes.points), np.array(axes.dirs), prismatic)
    table = replace(table, sign=np.array(axes.signs, dtype=float))
    bodies = _bodies(model, active, frames0, link_world, urdf_io.MeshResolver(path, package_paths))
    kinds, lower, upper = _active_ranges(model, active, _user_limits(model, active, limits))
    axis_points = np.array([(invert(frames0[k]) @ np.append(axes.points[k], 1.0))[:3] for k in range(len(active))])
    _check_derived(path, base, table, frames0, bodies)
    chain = Chain(
        joint_names=tuple(active),
        kinds=tuple(kinds),
        lower=np.array(lower),
        upper=np.array(upper),
        dh=table,
        base=base,
        bodies=tuple(bodies),
        axis_points=axis_points,
        locked={nm: values[nm] for nm in model.movable_order if nm not in active},
        source=path,
        root_link=model.root,
        tip_link=tip,
    )
    chain.digest()  # hashed once, at load
    return chain


def _joint_names(path, joints) -> list[str] | None:
    """``joints`` as a list of names (a single str is one name); RobotModelError for another item."""
    if joints is None:
        return None
    if isinstance(joints, str):
        joints = [joints]
    joints = list(joints)
    for name in joints:
        if not isinstance(name, str):
            raise RobotModelError("%s: joints must be joint names, got %r" % (path, name))
    return joints


class JointAxes(NamedTuple):
    """The active joints' axes in the world at the zero configuration, in chain order."""

    points: list[np.ndarray]  # (3,) a point of each axis (the joint's origin), m
    dirs: list[np.ndarray]  # (3,) unit direction of each DH z axis (the URDF axis times its sign)
    signs: list[float]  # +1 or -1: the DH z axis along or against the URDF axis (_axis_sign)


def _joint_axes(model, active, link_world) -> JointAxes:
    """The axes of the ``active`` joints, given the world poses of the links at q = 0."""
    axes = JointAxes([], [], [])
    for name in active:
        j = model.joints[name]
        frame = link_world[j.parent] @ j.origin
        axis = frame[:3, :3] @ j.axis
        sign = _axis_sign(j.axis, axes.dirs[-1] if axes.dirs else None, axis)
        axes.points.append(frame[:3, 3])
        axes.dirs.append(sign * axis)
        axes.signs.append(sign)
    return axes


def _bodies(model, active, frames0, link_world, resolver) -> list[Body]:
    """The rigid bodies, 0 (the base) to n: which links ride on which active joint, with
    their collision and visual geometry expressed in the body's DH frame."""
    path = model.path
    body_of_link = _assign_bodies(model, active)
    bodies = []
    for k in range(len(active) + 1):
        frame_inv = invert(frames0[k])
        links = [ln for ln in model.link_order if body_of_link[ln] == k]
        link_frames = {ln: frame_inv @ link_world[ln] for ln in links}
        collisions, visuals = [], []
        for ln in links:
            for elem in model.links[ln].collisions:
                shape = urdf_io.load_shape(elem.geometry, resolver, path, ln, "collision")
                origin = np.eye(4) if elem.origin is None else np.asarray(elem.origin, dtype=float)
                collisions.append(Geometry(ln, shape, link_frames[ln] @ origin))
            for elem in model.links[ln].visuals:
                visuals.append(urdf_io.load_visual(elem, resolver, path, ln, link_frames[ln], model))
        bodies.append(
            Body(
                index=k,
                links=tuple(links),
                link_frames=link_frames,
                collisions=tuple(collisions),
                visuals=tuple(v for v in visuals if v is not None),
            )
        )
    return bodies


def _active_ranges(model, active, user_limits) -> tuple[list[JointKind], list[float], list[float]]:
    """Kind, lower and upper limit of every active joint: the URDF's, or the user's narrower
    ones (a continuous joint so bounded becomes revolute); each range checked."""
    kinds, lower, upper = [], [], []
    for name in active:
        j = model.joints[name]
        kind = JointKind(j.type)
        lo, hi = model.limits(name)
        if name in user_limits:
            lo, hi = user_limits[name]
            if kind is JointKind.CONTINUOUS:
                kind = JointKind.REVOLUTE
        _check_active_range(model, name, lo, hi, name in user_limits)
        kinds.append(kind)
        lower.append(lo)
        upper.append(hi)
    return kinds, lower, upper


def _mapping(path, what: str, value) -> dict:
    """``value`` (a mapping or None) as a dict keyed by joint name; RobotModelError otherwise."""
    if value is None:
        return {}
    try:
        out = dict(value)
    except (TypeError, ValueError):
        raise RobotModelError("%s: %s must map joint names to values, got %r" % (path, what, value)) from None
    for name in out:
        if not isinstance(name, str):
            raise RobotModelError("%s: %s must map joint names to values, got key %r" % (path, what, name))
    return out


def _check_active_range(model, name, lo, hi, narrowed: bool) -> None:
    """An active joint must be able to move (a range of at least MIN_JOINT_RANGE), within
    +-MAX_JOINT_VALUE."""
    j = model.joints[name]
    src = "given" if narrowed else "URDF (line %s)" % j.line
    unit = "m" if j.type == "prismatic" else "rad"
    if not hi - lo >= MIN_JOINT_RANGE:
        what = (
            "lower == upper == %g" % lo
            if hi == lo
            else "a range [%g, %g] narrower than %g %s" % (lo, hi, MIN_JOINT_RANGE, unit)
        )
        raise RobotModelError(
            "%s: joint '%s' has %s in its %s limits, so it cannot move; "
            "lock it with --fix %s=%r (load_robot(fixed={'%s': %r})), choose other active "
            "joints with --joints, or give it a range in the URDF's <limit>"
            % (model.path, name, what, src, name, float(lo), name, float(lo))
        )
    if max(abs(lo), abs(hi)) > MAX_JOINT_VALUE:
        raise RobotModelError(
            "%s: active joint '%s' has %s limits [%g, %g] beyond +-%g %s; give the range the "
            "task needs with --limit %s=LO:HI (load_robot(limits={'%s': (lo, hi)}))"
            % (model.path, name, src, lo, hi, MAX_JOINT_VALUE, unit, name, name)
        )


def _check_derived(path, base, table, frames0, bodies) -> None:
    """The DH model built from checked inputs must be finite; say so (naming the file) if not."""
    for what, arr in (("DH a", table.a), ("DH alpha", table.alpha), ("DH d", table.d), ("DH theta", table.theta)):
        if not np.all(np.isfinite(arr)):
            raise RobotModelError("%s: the DH table has non-finite %s values %s" % (path, what, arr))
    for k, frame in enumerate(frames0):
        problem = pose_problem(frame)
        if problem is not None:
            raise RobotModelError("%s: DH frame F_%d at q = 0: %s" % (path, k, problem))
    for b in bodies:
        for g in b.collisions:
            problem = pose_problem(g.pose)
            if problem is not None:
                raise RobotModelError("%s: link '%s' collision geometry in its DH frame: %s" % (path, g.link, problem))


def _user_limits(model, active, limits) -> dict:
    """{joint: (lower, upper)} — the user's narrower limits, checked against the URDF's."""
    out = {}
    path = model.path
    for name, value in dict(limits or {}).items():
        if name not in active:
            raise RobotModelError(
                "%s: joint '%s' in limits is not an active joint (active: %s)" % (path, name, ", ".join(active))
            )
        try:
            if isinstance(value, (str, bytes)):
                raise TypeError(value)
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise RobotModelError(
                "%s: limits of joint '%s' must be (lower, upper), got %r" % (path, name, value)
            ) from None
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
            raise RobotModelError(
                "%s: limits of joint '%s' must be finite with lower < upper, got [%g, %g]" % (path, name, lo, hi)
            )
        j = model.joints[name]
        if j.type != "continuous":
            u_lo, u_hi = model.limits(name)
            tol = 1e-9 * max(1.0, abs(u_lo), abs(u_hi))
            if lo < u_lo - tol or hi > u_hi + tol:
                raise RobotModelError(
                    "%s: limits [%g, %g] of joint '%s' (line %s) are wider than the URDF's [%g, %g]"
                    % (path, lo, hi, name, j.line, u_lo, u_hi)
                )
            lo, hi = max(lo, u_lo), min(hi, u_hi)
        out[name] = (lo, hi)
    return out


def _axis_sign(urdf_axis: np.ndarray, prev_dir, world_axis: np.ndarray) -> float:
    """+1 or -1: keep the DH z axis along the URDF axis unless that axis is written
    pointing "backwards" (dominant component negative), or it is antiparallel to the
    previous joint's z axis (then flip so alpha = 0 rather than pi)."""
    if prev_dir is not None:
        c = float(np.dot(prev_dir, world_axis))
        if abs(abs(c) - 1.0) < 1e-9:
            return 1.0 if c > 0 else -1.0
    i = int(np.argmax(np.abs(urdf_axis)))
    return -1.0 if urdf_axis[i] < 0 else 1.0


def _choose_tip(model: urdf_io.UrdfModel, tip_link, joints) -> str:
    path = model.path
    if tip_link is not None:
        if tip_link not in model.links:
            raise RobotModelError(
                "%s: tip link '%s' is not in the URDF (links: %s)" % (path, tip_link, ", ".join(model.link_order))
            )
        return tip_link
    if joints:
        for name in joints:
            if name not in model.joints:
                raise RobotModelError(
                    "%s: unknown joint '%s' in joints (joints: %s)" % (path, name, ", ".join(model.joint_order))
                )
        default = _default_tip(model, strict=False)
        on_path = default is not None and set(joints) <= set(model.path_to(default))
        return default if on_path else model.joints[joints[-1]].child
    return _default_tip(model, strict=True)


def _default_tip(model, *, strict: bool):
    """End of the single longest serial path from the root.

    The walk follows the tree down from the root. Where the tree branches, a
    branch whose every path has at most one independent movable joint (a gripper's
    fingers) hangs off the chain and the walk stops there; otherwise the walk goes
    into the branch with the most movable joints, which must be unique.
    """
    depth = {}  # link: most independent movable joints on a path below it
    for ln in reversed(model.link_order):  # children before parents: no recursion, any depth
        best = 0
        for j in model.children[ln]:
            jt = model.joints[j]
            own = 1 if (jt.type in ("revolute", "continuous", "prismatic") and jt.mimic is None) else 0
            best = max(best, own + depth[jt.child])
        depth[ln] = best

    def movable_depth(link):
        return depth[link]

    def subtree_moves(j):
        jt = model.joints[j]
        return jt.type != "fixed" or movable_depth(jt.child) > 0

    link = model.root
    while True:
        moving = [j for j in model.children[link] if subtree_moves(j)]
        if not moving:
            break
        if len(moving) == 1:
            link = model.joints[moving[0]].child
            continue
        depths = []
        for j in moving:
            jt = model.joints[j]
            own = 1 if (jt.type != "fixed" and jt.mimic is None) else 0
            depths.append(own + movable_depth(jt.child))
        if max(depths) <= 1:
            break  # end-effector branches (fingers): they hang off this link
        best = max(depths)
        winners = [j for j, dep in zip(moving, depths) if dep == best]
        if len(winners) > 1:
            if not strict:
                return None
            leaves = sorted({leaf for j in winners for leaf in model.leaves_below(model.joints[j].child)})
            raise RobotModelError(
                "%s: the robot branches at link '%s' into equally long chains; "
                "give tip_link (candidates: %s)" % (model.path, link, ", ".join(leaves))
            )
        link = model.joints[winners[0]].child
    # follow a unique run of fixed links to a leaf (a tool frame), for a readable tip
    while len(model.children[link]) == 1 and model.joints[model.children[link][0]].type == "fixed":
        link = model.joints[model.children[link][0]].child
    return link


def _choose_active(model, chain_path, joints, tip) -> list:
    path = model.path
    actuated = [j for j in chain_path if model.joints[j].type != "fixed" and model.joints[j].mimic is None]
    for j in chain_path:
        if model.joints[j].type in ("floating", "planar"):
            raise RobotModelError(
                "%s: joint '%s' on the chain is %s (line %s); only revolute, continuous "
                "and prismatic joints are supported" % (path, j, model.joints[j].type, model.line_of_joint(j))
            )
    if joints is None:
        return actuated
    joints = list(joints)
    for name in joints:
        if name not in model.joints:
            raise RobotModelError(
                "%s: unknown joint '%s' in joints (joints: %s)" % (path, name, ", ".join(model.joint_order))
            )
        jt = model.joints[name]
        if name not in chain_path:
            raise RobotModelError(
                "%s: joint '%s' is not on the chain from '%s' to '%s' (%s)"
                % (path, name, model.root, tip, ", ".join(chain_path))
            )
        if jt.type not in ("revolute", "continuous", "prismatic"):
            raise RobotModelError("%s: joint '%s' is %s and cannot be active" % (path, name, jt.type))
        if jt.mimic is not None:
            raise RobotModelError(
                "%s: joint '%s' mimics '%s' and cannot be active on its own" % (path, name, jt.mimic.joint)
            )
    if len(set(joints)) != len(joints):
        raise RobotModelError("%s: joints lists a joint twice: %s" % (path, ", ".join(joints)))
    order = [j for j in chain_path if j in joints]
    if order != joints:
        raise RobotModelError("%s: joints must be listed in chain order: %s" % (path, ", ".join(order)))
    return joints


def _locked_values(model, active, fixed) -> dict:
    """Value of every movable joint that is not active (locked, default or mimic)."""
    path = model.path
    fixed = _checked_fixed(model, active, fixed)
    values = {}
    for name in model.movable_order:
        if name in active:
            continue
        jt = model.joints[name]
        if jt.mimic is None:
            lo, hi = model.limits(name)
            values[name] = fixed.get(name, float(np.clip(0.0, lo, hi)))
    for name in model.movable_order:
        if name not in active and model.joints[name].mimic is not None:
            values[name] = _mimic_value(model, active, values, name)
            if not abs(values[name]) <= MAX_JOINT_VALUE:
                jt = model.joints[name]
                raise RobotModelError(
                    "%s: mimic joint '%s' (line %s) comes to %g (= %g * '%s' + %g), beyond +-%g"
                    % (
                        path,
                        name,
                        jt.line,
                        values[name],
                        jt.mimic.multiplier,
                        jt.mimic.joint,
                        jt.mimic.offset,
                        MAX_JOINT_VALUE,
                    )
                )
    return values


def _checked_fixed(model, active, fixed) -> dict:
    """``fixed`` (joint name -> value) with every value a float, after checking that each
    names a movable joint that is not active and not a mimic, and that its value is a finite
    number within the joint's limits and within +-MAX_JOINT_VALUE."""
    path = model.path
    for name, value in fixed.items():
        if name not in model.joints:
            raise RobotModelError(
                "%s: unknown joint '%s' in fixed (joints: %s)" % (path, name, ", ".join(model.joint_order))
            )
        jt = model.joints[name]
        if name in active:
            raise RobotModelError(
                "%s: joint '%s' is both active and fixed (to lock it, keep it in --fix and name "
                "the active joints with --joints, load_robot(joints=...); else leave it out of "
                "--fix)" % (path, name)
            )
        if jt.type == "fixed":
            raise RobotModelError("%s: joint '%s' is a fixed joint and takes no value" % (path, name))
        if jt.mimic is not None:
            raise RobotModelError(
                "%s: joint '%s' mimics '%s'; lock '%s' instead" % (path, name, jt.mimic.joint, jt.mimic.joint)
            )
        if jt.type in ("floating", "planar"):
            raise RobotModelError("%s: joint '%s' is %s and cannot be locked at a scalar value" % (path, name, jt.type))
        try:
            if isinstance(value, (str, bytes)):
                raise TypeError(value)
            value = float(value)
        except (TypeError, ValueError):
            raise RobotModelError("%s: locked value of joint '%s' is not a number: %r" % (path, name, value)) from None
        if not np.isfinite(value):
            raise RobotModelError("%s: locked value of joint '%s' must be finite, got %g" % (path, name, value))
        lo, hi = model.limits(name)
        if jt.type != "continuous" and not (lo - 1e-12 <= value <= hi + 1e-12):
            raise RobotModelError(
                "%s: locked value %g of joint '%s' is outside its limits [%g, %g]" % (path, value, name, lo, hi)
            )
        if abs(value) > MAX_JOINT_VALUE:
            raise RobotModelError(
                "%s: locked value %g of joint '%s' is beyond +-%g %s"
                % (path, value, name, MAX_JOINT_VALUE, "m" if jt.type == "prismatic" else "rad")
            )
        fixed[name] = value
    return fixed


def _mimic_value(model, active, values, name) -> float:
    """The value of mimic joint ``name``: its mimic links followed up to an independent joint
    of ``values`` (a loop, not recursion: chains of any length), then applied back down."""
    path = model.path
    steps, seen = [], set()
    while model.joints[name].mimic is not None:
        jt = model.joints[name]
        leader = jt.mimic.joint
        if leader not in model.joints:
            raise RobotModelError("%s: joint '%s' mimics unknown joint '%s'" % (path, name, leader))
        if leader in active:
            raise RobotModelError(
                "%s: joint '%s' mimics active joint '%s'; coupled joints are not supported "
                "(lock '%s' or choose other active joints)" % (path, name, leader, leader)
            )
        if leader in seen or leader == name:
            raise RobotModelError("%s: mimic joints form a cycle through '%s'" % (path, name))
        if model.joints[leader].type not in urdf_io.MOVABLE:
            raise RobotModelError(
                "%s: joint '%s' (line %s) mimics '%s', a %s joint; a mimic joint follows a "
                "revolute, continuous or prismatic joint" % (path, name, jt.line, leader, model.joints[leader].type)
            )
        seen.add(name)
        steps.append(jt.mimic)
        name = leader
    value = values[name]
    with np.errstate(all="ignore"):
        for m in reversed(steps):
            value = m.multiplier * value + m.offset
    return float(value)


def _assign_bodies(model, active) -> dict:
    """{link: body index}: a link rides on the last active joint above it (0: the base)."""
    index = {name: k + 1 for k, name in enumerate(active)}
    body = {model.root: 0}
    for link in model.link_order:  # parents before children
        if link == model.root:
            continue
        j = model.parent_joint[link]
        body[link] = index.get(j, body[model.joints[j].parent])
    return body
