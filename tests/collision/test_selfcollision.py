"""Tests of cspace_planner.collision.selfcollision: SRDF parsing and the checked-pair rules.

References: the pairs are derived by hand from the bundled URDFs (which link rides
on which joint, and so which bodies are adjacent), and SRDF pairs are read
independently with xml.etree.
"""

from __future__ import annotations

import logging
import textwrap
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import ROBOTS

from cspace_planner.collision.selfcollision import SelfCollisionRules, parse_srdf
from cspace_planner.errors import RobotModelError
from cspace_planner.io.robot import load_robot


@pytest.fixture(scope="module")
def planar_3r():
    return load_robot(ROBOTS / "planar_3r.urdf")


def link_pairs(chain, pairs):
    """{(link of the lower body, link of the higher body): count of geometry pairs}."""
    out = {}
    for (j, gi), (k, gk) in pairs:
        key = (chain.bodies[j].collisions[gi].link, chain.bodies[k].collisions[gk].link)
        out[key] = out.get(key, 0) + 1
    return out


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text).lstrip("\n"))
    return path


# -- parse_srdf -------------------------------------------------------------------------


def test_parse_srdf_matches_elementtree():
    path = ROBOTS / "arm6.srdf"
    root = ET.parse(path).getroot()
    expected = {frozenset((e.get("link1"), e.get("link2"))) for e in root.iter("disable_collisions")}
    got = parse_srdf(path)
    assert got == expected
    assert len(got) == 15
    assert frozenset(("finger_left", "finger_right")) in got


def test_parse_srdf_missing_file(tmp_path):
    with pytest.raises(RobotModelError, match="nothere.srdf.*not found"):
        parse_srdf(tmp_path / "nothere.srdf")


def test_parse_srdf_xml_error_names_file_and_line(tmp_path):
    path = write(
        tmp_path,
        "bad.srdf",
        """
        <robot name="r">
          <disable_collisions link1="a" link2="b"/>
          <disable_collisions link1="a" link2="c">
        </robot>
        """,
    )
    with pytest.raises(RobotModelError, match=r"bad\.srdf:4: SRDF is not well-formed"):
        parse_srdf(path)


def test_parse_srdf_entry_without_link_names_the_line(tmp_path):
    path = write(
        tmp_path,
        "half.srdf",
        """
        <robot name="r">
          <disable_collisions link1="a" link2="b"/>
          <disable_collisions link1="a"/>
        </robot>
        """,
    )
    with pytest.raises(RobotModelError, match=r"half\.srdf:3: <disable_collisions> needs both"):
        parse_srdf(path)


def test_parse_srdf_wrong_root(tmp_path):
    path = write(tmp_path, "urdf.srdf", '<model name="r"/>\n')
    with pytest.raises(RobotModelError, match="root element must be <robot>"):
        parse_srdf(path)


def test_parse_srdf_same_link_twice_is_skipped(tmp_path, caplog):
    path = write(
        tmp_path,
        "self.srdf",
        """
        <robot name="r">
          <disable_collisions link1="a" link2="a" reason="Never"/>
          <disable_collisions link1="b" link2="a" reason="Never"/>
        </robot>
        """,
    )
    with caplog.at_level(logging.WARNING):
        assert parse_srdf(path) == {frozenset(("a", "b"))}
    assert "names link 'a' twice" in caplog.text


# -- the rules ----------------------------------------------------------------------------


def test_planar_3r_pairs_by_hand(planar_3r):
    # bodies: 0 base_link (2 shapes), 1 link_1 (2), 2 link_2 (2), 3 link_3 (3); checked body
    # pairs are the non-adjacent ones: (0, 2), (0, 3), (1, 3)
    rules = SelfCollisionRules(planar_3r)
    pairs = rules.checked_geometry_pairs()
    assert link_pairs(planar_3r, pairs) == {
        ("base_link", "link_2"): 4,
        ("base_link", "link_3"): 6,
        ("link_1", "link_3"): 6,
    }
    assert pairs == sorted(pairs)
    assert all(k - j >= 2 for (j, _), (k, _) in pairs)
    assert len(set(pairs)) == len(pairs) == 16


def test_allowed_pairs_remove_geometry_pairs(planar_3r):
    rules = SelfCollisionRules(planar_3r, allowed_pairs=[("link_3", "link_1")])
    assert link_pairs(planar_3r, rules.checked_geometry_pairs()) == {
        ("base_link", "link_2"): 4,
        ("base_link", "link_3"): 6,
    }


def test_srdf_pairs_are_allowed_and_unknown_links_warn(planar_3r, tmp_path, caplog):
    path = write(
        tmp_path,
        "p3.srdf",
        """
        <robot name="planar_3r">
          <disable_collisions link1="base_link" link2="link_3" reason="Never"/>
          <disable_collisions link1="link_3" link2="camera_link" reason="Never"/>
        </robot>
        """,
    )
    with caplog.at_level(logging.WARNING):
        rules = SelfCollisionRules(planar_3r, srdf=path)
    assert "camera_link" in caplog.text and "p3.srdf" in caplog.text
    assert link_pairs(planar_3r, rules.checked_geometry_pairs()) == {
        ("base_link", "link_2"): 4,
        ("link_1", "link_3"): 6,
    }


def test_unknown_link_in_allowed_pairs_is_an_error(planar_3r):
    with pytest.raises(RobotModelError, match="unknown link 'link_9'"):
        SelfCollisionRules(planar_3r, allowed_pairs=[("link_1", "link_9")])
    with pytest.raises(RobotModelError, match="two link names"):
        SelfCollisionRules(planar_3r, allowed_pairs=[("link_1",)])


def test_allowed(planar_3r):
    rules = SelfCollisionRules(planar_3r, allowed_pairs=[("base_link", "link_3")])
    assert rules.allowed("link_2", "link_2")  # the same link
    assert rules.allowed("link_1", "link_2")  # adjacent bodies
    assert rules.allowed("base_link", "link_1")  # adjacent (body 0 and 1)
    assert rules.allowed("link_3", "base_link")  # listed, either order
    assert not rules.allowed("link_1", "link_3")
    assert not rules.allowed("base_link", "link_2")
    assert rules.allowed("tool0", "link_3")  # tool0 rides on link_3's body
    with pytest.raises(RobotModelError, match="unknown link 'nope'"):
        rules.allowed("nope", "link_1")


def test_obstacle_geometries_for(planar_3r):
    rules = SelfCollisionRules(planar_3r)
    assert rules.obstacle_geometries_for(0) == [] and rules.obstacle_geometries_for(1) == []
    two = rules.obstacle_geometries_for(2)
    assert [(j, gi) for j, gi, _ in two] == [(0, 0), (0, 1)]
    for _, _, mask in two:
        assert mask.dtype == bool and mask.shape == (2,) and mask.all()
    three = rules.obstacle_geometries_for(3)
    assert [(j, gi) for j, gi, _ in three] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert all(m.shape == (3,) and m.all() for _, _, m in three)
    with pytest.raises(IndexError):
        rules.obstacle_geometries_for(4)


def test_obstacle_geometries_masks_follow_allowed_links():
    # arm6 with the wrist locked: body 3 carries link_3 .. the fingers (11 shapes); allowing
    # (link_1, gripper_base) clears exactly the gripper palm's entry in link_1's masks
    chain = load_robot(ROBOTS / "arm6.urdf", joints=["joint_1", "joint_2", "joint_3"])
    links3 = [g.link for g in chain.bodies[3].collisions]
    assert len(links3) == 11
    rules = SelfCollisionRules(chain, allowed_pairs=[("link_1", "gripper_base")])
    entries = {(j, gi): m for j, gi, m in rules.obstacle_geometries_for(3)}
    assert sorted(entries) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    palm = np.array([ln == "gripper_base" for ln in links3])
    for (j, _gi), mask in entries.items():
        np.testing.assert_array_equal(mask, ~palm if j == 1 else np.ones(11, bool))
    # consistent with the flat pair list
    flat = {(a, b) for a, b in rules.checked_geometry_pairs() if b[0] == 3}
    from_masks = {((j, gi), (3, g)) for (j, gi), m in entries.items() for g in np.flatnonzero(m)}
    assert flat == from_masks


def test_digest():
    chain = load_robot(ROBOTS / "arm6.urdf")
    plain = SelfCollisionRules(chain)
    assert plain.digest() == SelfCollisionRules(chain).digest()
    # arm6.srdf disables two non-adjacent wrist pairs ("Never"): the rules change
    with_srdf = SelfCollisionRules(chain, srdf=ROBOTS / "arm6.srdf")
    assert with_srdf.digest() != plain.digest()
    assert len(with_srdf.checked_geometry_pairs()) < len(plain.checked_geometry_pairs())
    fewer = SelfCollisionRules(chain, allowed_pairs=[("link_1", "gripper_base")])
    assert fewer.digest() != plain.digest()
    assert len(fewer.checked_geometry_pairs()) == len(plain.checked_geometry_pairs()) - 2


@pytest.mark.parametrize(
    "pairs, fragment",
    [
        ([(["link_1"], "link_3")], "must be two link names"),
        ([("link_1", 3)], "must be two link names"),
        ([("link_1",)], "must be two link names"),
        (5, "allowed_pairs must be a list of (link, link) pairs"),
    ],
)
def test_allowed_pairs_of_the_wrong_type_are_errors(planar_3r, pairs, fragment):
    with pytest.raises(RobotModelError) as info:
        SelfCollisionRules(planar_3r, allowed_pairs=pairs)
    assert fragment in str(info.value) and "planar_3r.urdf" in str(info.value)


def test_allowed_with_a_non_string_link_is_an_error(planar_3r):
    rules = SelfCollisionRules(planar_3r)
    with pytest.raises(RobotModelError, match="unknown link"):
        rules.allowed(["link_1"], "link_3")
    assert SelfCollisionRules(planar_3r, allowed_pairs=None).listed == frozenset()


def test_srdf_path_of_the_wrong_type(tmp_path):
    with pytest.raises(RobotModelError, match="an SRDF must be given as a path"):
        parse_srdf(5)


def test_srdf_name_too_long(tmp_path):
    with pytest.raises(RobotModelError, match="SRDF file not found"):
        parse_srdf(tmp_path / ("s" * 5000))


def test_pairs_are_named_and_the_digest_is_stable():
    """The pairs are named tuples that still unpack as ``((j, gi), (k, gk))`` and ``(j, gi, mask)``;
    the digest maps record as ``rules_digest`` stays what it is for the bundled arm."""
    from cspace_planner.collision.selfcollision import EarlierGeometry, GeometryPair, GeometryRef

    chain = load_robot(ROBOTS / "paper_arm.urdf")
    rules = SelfCollisionRules(chain)
    pairs = rules.checked_geometry_pairs()
    assert pairs and all(isinstance(p, GeometryPair) and isinstance(p.first, GeometryRef) for p in pairs)
    assert all(
        p.first.body < p.second.body - 1 and p == ((p.first.body, p.first.index), (p.second.body, p.second.index))
        for p in pairs
    )
    earlier = rules.obstacle_geometries_for(chain.n)
    assert earlier and all(isinstance(e, EarlierGeometry) and e.mask.dtype == bool for e in earlier)
    assert rules.digest() == "4c5c02d4f181526a8ad6cba00b3d53525cdf97a4808f1ff1b15cfd5e22bc6379"
