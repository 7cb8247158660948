"""model.geometry: rotations and poses against scipy's Rotation (an independent implementation),
and TWO_PI defined once."""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import ROOT
from scipy.spatial.transform import Rotation

from cspace_planner.model.geometry import (
    TWO_PI,
    invert,
    matrix_to_rpy,
    pose_from_xyz_rpy,
    quaternion_to_matrix,
    rotation_angle,
    rpy_to_matrix,
)


def test_two_pi_is_defined_once():
    defs = [
        str(p.relative_to(ROOT))
        for p in sorted((ROOT / "cspace_planner").rglob("*.py"))
        if re.search(r"^TWO_PI\s*=", p.read_text(), re.M)
    ]
    assert defs == ["cspace_planner/model/geometry.py"]
    assert TWO_PI == 2 * np.pi


@pytest.fixture
def rpys(rng):
    return np.vstack([rng.uniform(-np.pi, np.pi, (200, 3)), [[0, np.pi / 2, 0], [0.3, -np.pi / 2, 1.0]]])


def test_rpy_is_urdfs_fixed_axis_roll_pitch_yaw(rpys):
    """URDF rpy: roll about x, then pitch about y, then yaw about z, all about fixed axes."""
    for rpy in rpys:
        np.testing.assert_allclose(rpy_to_matrix(rpy), Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-12)


def test_matrix_to_rpy_round_trips(rpys):
    for rpy in rpys:
        rot = Rotation.from_euler("xyz", rpy).as_matrix()
        np.testing.assert_allclose(rpy_to_matrix(matrix_to_rpy(rot)), rot, atol=1e-9)


def test_quaternions_are_xyzw(rng):
    for q in rng.normal(size=(200, 4)):
        q /= np.linalg.norm(q)
        np.testing.assert_allclose(quaternion_to_matrix(q), Rotation.from_quat(q).as_matrix(), atol=1e-12)


def test_poses_invert_and_rotation_angles(rng):
    for _ in range(100):
        xyz, rpy = rng.uniform(-2, 2, 3), rng.uniform(-np.pi, np.pi, 3)
        pose = pose_from_xyz_rpy(xyz, rpy)
        np.testing.assert_allclose(pose[:3, 3], xyz, atol=1e-12)
        np.testing.assert_allclose(invert(pose) @ pose, np.eye(4), atol=1e-12)
        np.testing.assert_allclose(invert(pose), np.linalg.inv(pose), atol=1e-12)
    a = Rotation.random(50, random_state=1)
    b = Rotation.random(50, random_state=2)
    expected = (a.inv() * b).magnitude()
    np.testing.assert_allclose(rotation_angle(a.as_matrix(), b.as_matrix()), expected, atol=1e-7)
