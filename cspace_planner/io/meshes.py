"""The one mesh loader: STL, OBJ, DAE, PLY... files read through trimesh into a mesh ``Shape``.

The URDF reader and every scene format load meshes here; the callers check the scale and
the vertices it returns and name the file in their errors.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from ..model.geometry import Shape


class MeshProblem(StrEnum):
    """Why a mesh file gives no usable triangles."""

    UNREADABLE = "unreadable"  # the reader failed (MeshFileError.detail: its message)
    NON_FINITE = "non-finite"  # a vertex coordinate is NaN or infinite
    NO_TRIANGLES = "no triangles"


class Merge(StrEnum):
    """How the vertices of a mesh file are merged."""

    PARTS = "parts"  # trimesh's own reading: each part's vertices merged as it is loaded
    WHOLE = "whole"  # read unmerged, then merged as one mesh


class MeshFileError(ValueError):
    """A mesh file that gives no usable triangles, for a ``reason`` (a MeshProblem); the caller
    names the file and where it was referred to."""

    def __init__(self, reason: MeshProblem, detail: str = ""):
        super().__init__(detail or reason.value)
        self.reason, self.detail = reason, detail


def read_mesh_file(file, scale=(1.0, 1.0, 1.0), *, merge: Merge = Merge.PARTS) -> Shape:
    """A mesh Shape from a file (STL, OBJ, DAE, PLY, ... through trimesh; a file of several
    meshes is read as one), duplicate vertices merged, vertices multiplied by ``scale``.

    file : path; scale : 3 floats (applied as given: the caller checks them and the result)
    merge : Merge (or its value) — PARTS: trimesh's own reading, each part's vertices merged as
        it is loaded (vertices on texture or normal seams stay apart); WHOLE: read unmerged,
        then merged as one mesh. Either way a vertex that is not finite is MeshFileError
        (NON_FINITE), checked on the file's unmerged vertices (trimesh's merging would
        silently drop it with its triangles).

    MeshFileError for a file trimesh cannot read, or that holds no triangles.
    """
    import warnings

    try:
        merge = Merge(merge)
    except ValueError:
        raise ValueError("merge must be one of %s, got %r" % ([m.value for m in Merge], merge)) from None
    try:
        import trimesh
    except ImportError:  # pragma: no cover - trimesh comes with yourdfpy
        raise MeshFileError(MeshProblem.UNREADABLE, "reading mesh files needs the 'trimesh' package") from None
    whole = merge is Merge.WHOLE
    try:
        # trimesh warns (RuntimeWarning) on overflowing vertex values: the callers' checks report them
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            raw = trimesh.load(str(file), force="mesh", process=False)
            # checked unmerged: merging would silently drop the triangles of non-finite vertices
            vertices = np.asarray(getattr(raw, "vertices", np.zeros((0, 3))), dtype=float)
            if vertices.size and not np.all(np.isfinite(vertices)):
                raise MeshFileError(MeshProblem.NON_FINITE)
            if whole:
                mesh = raw
                if hasattr(mesh, "process"):
                    mesh.process()  # what trimesh.load does by default: merge duplicate vertices
            else:
                mesh = trimesh.load(str(file), force="mesh")  # each part merged as it is read
            if not isinstance(mesh, trimesh.Trimesh):
                raise MeshFileError(MeshProblem.NO_TRIANGLES)
            vertices = np.asarray(mesh.vertices, dtype=float).reshape(-1, 3)
            faces = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    except MeshFileError:
        raise
    except Exception as exc:  # trimesh raises many kinds for bad files
        raise MeshFileError(MeshProblem.UNREADABLE, str(exc)) from None
    if faces.size == 0:
        raise MeshFileError(MeshProblem.NO_TRIANGLES)
    s = np.asarray(scale, dtype=float)
    with np.errstate(all="ignore"):
        scaled = vertices * s
    return Shape.mesh(scaled, faces, source=str(file), scale=s)
