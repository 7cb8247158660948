"""Small URDF writers for tests: serial chains with chosen joint origins and axes."""

from __future__ import annotations

import numpy as np


def fmt(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def joint_xml(
    name, kind, parent, child, xyz=(0, 0, 0), rpy=(0, 0, 0), axis=(0, 0, 1), limits=(-2.5, 2.5), mimic=None
) -> str:
    lim = ""
    if kind in ("revolute", "prismatic"):
        lim = '<limit lower="%r" upper="%r" effort="10" velocity="1"/>' % (float(limits[0]), float(limits[1]))
    mim = "" if mimic is None else '<mimic joint="%s" multiplier="%r" offset="%r"/>' % mimic
    ax = '<axis xyz="%s"/>' % fmt(axis) if kind != "fixed" else ""
    return (
        '<joint name="%s" type="%s"><parent link="%s"/><child link="%s"/>'
        '<origin xyz="%s" rpy="%s"/>%s%s%s</joint>' % (name, kind, parent, child, fmt(xyz), fmt(rpy), ax, lim, mim)
    )


def link_xml(name, geometry=None) -> str:
    if geometry is None:
        geometry = '<box size="0.05 0.05 0.2"/>'
    return (
        '<link name="%s"><visual><geometry>%s</geometry><material name="m_%s"><color rgba="0.5 0.5 0.8 1"/>'
        '</material></visual><collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry>%s</geometry></collision></link>'
        % (name, geometry, name, geometry)
    )


def robot_xml(links, joints, name="test_robot") -> str:
    return '<?xml version="1.0"?>\n<robot name="%s">\n%s\n%s\n</robot>\n' % (name, "\n".join(links), "\n".join(joints))


def random_chain(rng: np.random.Generator, kinds, *, style="skew", shuffle=False) -> str:
    """A serial chain with one joint per entry of ``kinds``.

    style: "skew" random origins and axes; "parallel" all axes along z;
    "intersecting" every pair of consecutive axes meets; "flipped" axes written negative.
    """
    n = len(kinds)
    links = [link_xml("base_link")] + [link_xml("link%d" % (k + 1)) for k in range(n)]
    joints = []
    for k, kind in enumerate(kinds):
        if style == "parallel":
            xyz, rpy, axis = rng.uniform(-0.3, 0.3, 3), (0.0, 0.0, rng.uniform(-3, 3)), (0, 0, 1)
        elif style == "intersecting":
            xyz = (0.0, 0.0, 0.0) if k % 2 else (0.0, 0.0, rng.uniform(0.1, 0.4))
            rpy = rng.uniform(-np.pi, np.pi, 3)
            axis = (0, 0, 1)
        elif style == "flipped":
            xyz, rpy = rng.uniform(-0.3, 0.3, 3), rng.uniform(-np.pi, np.pi, 3)
            axis = [(0, 0, -1), (0, -1, 0), (-1, 0, 0)][k % 3]
        else:
            xyz, rpy = rng.uniform(-0.4, 0.4, 3), rng.uniform(-np.pi, np.pi, 3)
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
        limits = (-0.3, 0.4) if kind == "prismatic" else (-2.5, 2.5)
        joints.append(
            joint_xml(
                "joint%d" % (k + 1),
                kind,
                "base_link" if k == 0 else "link%d" % k,
                "link%d" % (k + 1),
                xyz,
                rpy,
                axis,
                limits,
            )
        )
    if shuffle:
        order = rng.permutation(len(joints))
        joints = [joints[i] for i in order]
        order = rng.permutation(len(links))
        links = [links[i] for i in order]
    return robot_xml(links, joints)


def two_joint_robot() -> str:
    """l0 -j1-> l1 -j2-> l2, both revolute about z with limits [-2.5, 2.5]; every link a box
    (visual and collision). The text :func:`mutate` edits in the bad-input tests."""
    links = [link_xml("l0"), link_xml("l1"), link_xml("l2")]
    joints = [
        joint_xml("j1", "revolute", "l0", "l1", (0, 0, 0.1)),
        joint_xml("j2", "revolute", "l1", "l2", (0.3, 0, 0)),
    ]
    return robot_xml(links, joints)


def mutate(text: str, old: str, new: str, count: int = 1) -> str:
    """``text`` with the first ``count`` occurrences of ``old`` replaced; AssertionError when
    ``old`` occurs fewer times (so a test never runs on an unchanged robot)."""
    assert text.count(old) >= count, "%r occurs %d times, expected %d" % (old, text.count(old), count)
    return text.replace(old, new, count)
