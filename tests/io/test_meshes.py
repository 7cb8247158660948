"""io.meshes: the one mesh-file reader (both the URDF and the scene loaders use it)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from cspace_planner import load_robot, load_scene
from cspace_planner.errors import RobotModelError, SceneError
from cspace_planner.io.meshes import MeshFileError, MeshProblem, read_mesh_colour_parts, read_mesh_file

TETRA = [
    ((0, 0, 0), (0.1, 0, 0), (0, 0.1, 0)),
    ((0, 0, 0), (0, 0.1, 0), (0, 0, 0.1)),
    ((0, 0, 0), (0, 0, 0.1), (0.1, 0, 0)),
    ((0.1, 0, 0), (0, 0.1, 0), (0, 0, 0.1)),
]


def write_stl(path: Path, triangles) -> Path:
    with open(path, "wb") as fh:
        fh.write(b"\0" * 80 + struct.pack("<I", len(triangles)))
        for t in triangles:
            fh.write(struct.pack("<12fH", 0, 0, 0, *[x for v in t for x in v], 0))
    return path


@pytest.mark.parametrize("merge", ["parts", "whole"])
def test_read_mesh_file_reads_merges_and_scales(tmp_path, merge):
    f = write_stl(tmp_path / "t.stl", TETRA)  # 12 corners written, 4 distinct
    shape = read_mesh_file(f, (2.0, 1.0, 0.5), merge=merge)
    assert shape.faces.shape == (4, 3) and shape.vertices.shape == (4, 3)
    expect = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.1, 0], [0, 0, 0.05]])
    got = sorted(map(tuple, np.round(shape.vertices, 6)))
    assert got == sorted(map(tuple, np.round(expect, 6)))
    assert shape.scale == (2.0, 1.0, 0.5) and shape.source == str(f)


def test_read_mesh_file_non_finite_vertices(tmp_path):
    """Both modes refuse a NaN vertex (trimesh's merging would drop its triangle silently)."""
    f = write_stl(tmp_path / "nan.stl", TETRA + [((float("nan"), 0, 0), (0.1, 0.1, 0.1), (0.2, 0, 0))])
    for merge in ("whole", "parts"):
        with pytest.raises(MeshFileError) as err:
            read_mesh_file(f, merge=merge)
        assert err.value.reason == "non-finite"
    assert read_mesh_file(write_stl(tmp_path / "ok.stl", TETRA), merge="parts").faces.shape == (4, 3)


def test_read_mesh_file_errors(tmp_path):
    (tmp_path / "text.stl").write_text("hello world\n")
    with pytest.raises(MeshFileError) as err:
        read_mesh_file(tmp_path / "text.stl")
    assert err.value.reason == "no triangles"
    with pytest.raises(MeshFileError) as err:
        read_mesh_file(tmp_path / "missing.stl")
    assert err.value.reason == "unreadable" and err.value.detail
    with pytest.raises(ValueError, match="merge"):
        read_mesh_file(tmp_path / "text.stl", merge="all")


def test_urdf_and_scene_meshes_come_from_the_same_reader(tmp_path):
    f = write_stl(tmp_path / "m.stl", TETRA)
    (tmp_path / "r.urdf").write_text(
        '<robot name="r"><link name="base"/><link name="l1"><collision><geometry><mesh filename="m.stl"/>'
        '</geometry></collision></link><joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    (tmp_path / "s.yaml").write_text("obstacles:\n  - name: m\n    mesh: {file: m.stl}\n    pose: {xyz: [1, 0, 0]}\n")
    a = load_robot(tmp_path / "r.urdf").bodies[1].collisions[0].shape
    b = load_scene(tmp_path / "s.yaml").obstacles[0].shape
    c = read_mesh_file(f)
    for s in (a, b):
        assert s.vertices.tobytes() == c.vertices.tobytes() and np.array_equal(s.faces, c.faces)
    (tmp_path / "e.stl").write_text("hello world\n")
    (tmp_path / "r.urdf").write_text((tmp_path / "r.urdf").read_text().replace("m.stl", "e.stl"))
    (tmp_path / "s.yaml").write_text((tmp_path / "s.yaml").read_text().replace("m.stl", "e.stl"))
    with pytest.raises(RobotModelError, match=r"link 'l1' collision: mesh .*e\.stl has no triangles"):
        load_robot(tmp_path / "r.urdf")
    with pytest.raises(SceneError, match=r"s\.yaml:3: obstacle 'm': mesh file .*e\.stl has no triangles"):
        load_scene(tmp_path / "s.yaml")


def test_visual_meshes_are_read_by_colour_through_the_same_checks(tmp_path):
    """The viewer's reader: an STL is one part without a colour, its triangles as the file
    writes them (scaled); a coloured OBJ (with its MTL) keeps its colour; bad files are the same
    MeshFileErrors as for collision meshes."""
    f = write_stl(tmp_path / "m.stl", TETRA)
    [(v, faces, rgb)] = read_mesh_colour_parts(f, (2.0, 1.0, 1.0))
    assert rgb is None and faces.shape == (4, 3)
    expected = np.array([p for t in TETRA for p in t], dtype=float) * (2.0, 1.0, 1.0)
    assert {tuple(np.round(p, 6)) for p in v} == {tuple(np.round(p, 6)) for p in expected}  # STL: float32
    (tmp_path / "c.mtl").write_text("newmtl red\nKd 1.0 0.0 0.0\n")
    (tmp_path / "c.obj").write_text(
        "mtllib c.mtl\nv 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nusemtl red\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n"
    )
    [(_, _, rgb)] = read_mesh_colour_parts(tmp_path / "c.obj")
    np.testing.assert_allclose(rgb, [1.0, 0.0, 0.0], atol=0.01)
    bad = list(TETRA)
    bad[0] = ((float("nan"), 0, 0), (0.1, 0, 0), (0, 0.1, 0))
    with pytest.raises(MeshFileError) as err:
        read_mesh_colour_parts(write_stl(tmp_path / "nan.stl", bad))
    assert err.value.reason is MeshProblem.NON_FINITE
    (tmp_path / "text.stl").write_text("hello world\n")
    with pytest.raises(MeshFileError):
        read_mesh_colour_parts(tmp_path / "text.stl")
